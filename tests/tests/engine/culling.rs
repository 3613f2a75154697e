//! Per-cluster light culling: a fragment loops over the unranged live
//! lights and its screen cluster's ranged ones. Culling never removes a
//! light from a pixel it reaches: frames with culling equal frames without
//! it and the CPU reference, with lights centred on the rays of tile
//! corners, a light whose range touches the view frustum only at a corner,
//! and lights spread through the depth slices.

use glam::{DMat4, DVec3, DVec4, Vec3};
use phong_engine::components::*;
use phong_engine::gpu::{LightCulling, Renderer};
use phong_engine::view::View;
use phong_tests::{Scene, build};
use phong_tools::compare::compare_rgba8;

const W: u32 = 160;
const H: u32 = 120;
/// The engine's tile size (phong_render::clusters), pixels.
const TILE: u32 = 32;

/// Where the ray through pixel (x, y) meets the floor y = 0.
fn floor_point(view: &View, x: f64, y: f64) -> Option<DVec3> {
    let ndc = (2.0 * x / W as f64 - 1.0, 1.0 - 2.0 * y / H as f64);
    let inv: DMat4 = view.clip_from_relative.inverse();
    let at = |z: f64| {
        let p = inv * DVec4::new(ndc.0, ndc.1, z, 1.0);
        p.truncate() / p.w
    };
    // Reversed Z: 1 near, 0 far (at infinity for the ray direction).
    let (a, b) = (at(1.0), at(0.5));
    let dir = (b - a).normalize();
    let origin = a + view.camera_position;
    (dir.y < -1e-6).then(|| origin + dir * (-origin.y / dir.y))
}

fn ranged(diffuse: Vec3, radius: f32) -> Light {
    Light {
        diffuse,
        specular: diffuse,
        attenuation: Attenuation {
            constant: 1.0,
            linear: 0.0,
            quadratic: 0.0,
        },
        range: Some(LightRange {
            radius,
            window: RangeWindow::Hard,
        }),
        ..Light::point()
    }
}

fn scene() -> (Scene, bevy_ecs::entity::Entity) {
    let mut s = Scene::new(W, H);
    build::perspective(
        &mut s.world,
        DVec3::new(0.0, 3.0, 3.0),
        DVec3::new(0.0, 0.0, -0.5),
        60.0,
    );
    build::plane(&mut s.world, 40.0, 8, build::material(0.7, 0.4, 16.0));
    // An unranged light lights everything a little.
    build::point_light(
        &mut s.world,
        DVec3::new(0.0, 4.0, 0.0),
        Light {
            diffuse: Vec3::splat(0.15),
            specular: Vec3::splat(0.1),
            ..Light::point()
        },
    );
    s.update();
    let view = s
        .world
        .resource::<phong_engine::gather::ActiveView>()
        .0
        .expect("a view");
    // On the rays of tile corners: the light's disc straddles four tiles.
    let mut k = 0;
    for ty in 1..H / TILE {
        for tx in 1..W / TILE {
            let p = floor_point(&view, (tx * TILE) as f64, (ty * TILE) as f64).expect("floor");
            let hue = Vec3::new((k % 3) as f32, ((k + 1) % 3) as f32, ((k + 2) % 3) as f32) * 0.4;
            build::point_light(
                &mut s.world,
                p + DVec3::Y * 0.08,
                ranged(hue + Vec3::splat(0.1), 0.3),
            );
            k += 1;
        }
    }
    // Through the depth: lights along the view at many distances.
    for i in 0..24 {
        let y = 2.0 + (H as f64 - 4.0) * i as f64 / 23.0;
        let x = 10.0 + (W as f64 - 20.0) * ((i * 7) % 24) as f64 / 23.0;
        if let Some(p) = floor_point(&view, x, y) {
            build::point_light(
                &mut s.world,
                p + DVec3::Y * 0.2,
                ranged(Vec3::new(0.3, 0.25, 0.1), 0.45),
            );
        }
    }
    // Outside the frustum beyond its bottom-left corner: only the rim of
    // its range reaches into the view, at the corner.
    let corner = floor_point(&view, 0.0, H as f64).expect("floor");
    let outward =
        (corner - floor_point(&view, W as f64 * 0.5, H as f64 * 0.5).unwrap()).normalize();
    let corner = build::point_light(
        &mut s.world,
        corner + outward * 0.35 + DVec3::Y * 0.05,
        ranged(Vec3::new(0.0, 0.6, 0.6), 0.5),
    );
    (s, corner)
}

#[test]
fn culled_frames_equal_unculled_frames_and_the_reference() {
    let (mut s, _) = scene();
    // Enough ranged lights for the default (Auto) to cull.
    let culled = s.gpu_srgb8();
    let stats = s.world.resource::<Renderer>().stats().light_clusters;
    let stats = stats.expect("the lights were not culled per cluster");
    eprintln!("clusters: {stats:?}");
    assert!(stats.used && stats.live_max >= 1 && stats.entries > 0);
    let features = s
        .world
        .resource::<phong_engine::gather::GatheredLights>()
        .header;
    assert!(
        features.dynamic_count > features.unranged_count + 20,
        "not enough ranged lights"
    );
    let c = s.compare("culling_on");
    c.assert_core_tolerances();
    s.world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.light_culling = LightCulling::Off);
    let unculled = s.gpu_srgb8();
    let worst = compare_rgba8((W, H), &unculled, &culled, None).max_abs;
    eprintln!("accuracy culling: culled against unculled frame, max {worst}/255");
    // The culled loop adds the same lights in the same order, minus exact
    // zeros: 0/255 is expected, 1/255 allows a different rounding only.
    assert!(worst <= 1, "culling changed a pixel by {worst}/255");
    // The ranged lights light the floor (the test sees them).
    s.world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.light_culling = LightCulling::Always);
    let lit = culled.chunks(4).filter(|p| p[1] > 40).count();
    assert!(lit > 2000, "the ranged lights are not visible ({lit} px)");
}

/// The corner light alone: what it lights at the frame's edge is there
/// with culling on.
#[test]
fn a_range_touching_the_frustum_only_at_a_corner_still_lights_it() {
    let (mut s, corner) = scene();
    // Keep only the corner light and the floor.
    let lights: Vec<_> = s
        .world
        .query_filtered::<bevy_ecs::entity::Entity, bevy_ecs::query::With<Light>>()
        .iter(&s.world)
        .collect();
    for e in lights {
        if e != corner {
            s.world.despawn(e);
        }
    }
    // One ranged light: below the Auto threshold, so culling is forced.
    s.world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.light_culling = LightCulling::Always);
    let culled = s.gpu_srgb8();
    assert!(
        s.world
            .resource::<Renderer>()
            .stats()
            .light_clusters
            .is_some_and(|c| c.used)
    );
    let lit = culled.chunks(4).filter(|p| p[2] > 0).count();
    assert!(
        lit > 0 && lit < (W * H / 10) as usize,
        "corner light lights {lit} px"
    );
    s.world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.light_culling = LightCulling::Off);
    assert_eq!(s.gpu_srgb8(), culled, "culling changed the corner");
    s.compare("culling_corner").assert_core_tolerances();
}

/// A floor under a grid of unranged lights that fall off (kc 1, kl 0.7,
/// kq 1.8), with or without the distance skip.
fn cutoff_scene(lights: usize) -> Scene {
    let mut s = Scene::new(W, H);
    build::perspective(
        &mut s.world,
        DVec3::new(0.0, 6.0, 5.0),
        DVec3::new(0.0, 0.0, -1.0),
        60.0,
    );
    build::plane(&mut s.world, 24.0, 8, build::material(0.8, 0.5, 16.0));
    let side = (lights as f64).sqrt().ceil() as usize;
    for i in 0..lights {
        let at = DVec3::new(
            (i % side) as f64 * 2.0 - side as f64 + 1.0,
            0.3,
            (i / side) as f64 * 2.0 - side as f64 + 1.0,
        );
        let hue = Vec3::new(0.5, 0.3 + 0.1 * (i % 3) as f32, 0.2 + 0.1 * (i % 4) as f32);
        build::point_light(
            &mut s.world,
            at,
            Light {
                diffuse: hue,
                specular: hue * 0.5,
                attenuation: Attenuation {
                    constant: 1.0,
                    linear: 0.7,
                    quadratic: 1.8,
                },
                ..Light::point()
            },
        );
    }
    s
}

/// The lecture's distance skip: with a contribution threshold t, every
/// light becomes ranged where its bound `peak * att(d)` meets t, the
/// clusters cull it beyond, and the frame stays within t per light skipped
/// (times the material colour, at most 0.8) of the reference, which never
/// skips. Linear values, so sRGB's steep dark end does not blur the bound.
#[test]
fn the_distance_skip_stays_within_its_threshold_per_light_skipped() {
    for (lights, threshold) in [(1usize, 1.0f32 / 64.0), (36, 1.0 / 32.0)] {
        let mut s = cutoff_scene(lights);
        let exact = s.max_linear_error();
        assert!(exact < 2e-3, "{lights} lights without the skip: {exact}");
        s.world
            .insert_resource(phong_engine::gather::LightCutoff { threshold });
        let err = s.max_linear_error();
        let g = s.world.resource::<phong_engine::gather::GatheredLights>();
        assert_eq!(g.cut, lights, "every light was given its cut range");
        assert_eq!(g.header.unranged_count, 0);
        // The shader skipped something the reference did not.
        assert!(
            err > 1e-4,
            "{lights} lights: the skip changed nothing ({err})"
        );
        let bound = lights as f64 * threshold as f64 * 0.8 + 2e-3;
        eprintln!(
            "accuracy distance skip: {lights} lights at t = {threshold}: max linear error {err:.5} (bound {bound:.5}), {} lights in the block",
            g.header.count
        );
        assert!(err <= bound, "{lights} lights: {err} over {bound}");
        if lights > 1 {
            // Culled per cluster: a fragment loops over a few lights, not 36.
            let stats = s
                .world
                .resource::<Renderer>()
                .stats()
                .light_clusters
                .expect("the cut lights were not culled per cluster");
            assert!(
                stats.used && stats.entries < stats.clusters * lights as u32 / 2,
                "clusters hold {stats:?}"
            );
        }
        // Without the resource, the frame is exact again.
        s.world
            .remove_resource::<phong_engine::gather::LightCutoff>();
        assert!(s.max_linear_error() < 2e-3);
    }
}

/// Clusters that list every light in every cluster cut nothing and cost a
/// fetch per listed light: the default (Auto) builds them, sees that, and
/// keeps the full loop; the frame is the same either way.
#[test]
fn clusters_that_cut_nothing_are_not_used() {
    let mut s = cutoff_scene(16);
    // Cut ranges of about 24 m: every light reaches the whole view.
    s.world
        .insert_resource(phong_engine::gather::LightCutoff { threshold: 1e-3 });
    let looped = s.gpu_srgb8();
    let stats = s
        .world
        .resource::<Renderer>()
        .stats()
        .light_clusters
        .expect("16 ranged lights: clusters are built");
    assert!(
        !stats.used,
        "clusters listing every light were used: {stats:?}"
    );
    assert!(stats.entries > stats.occupied * 15, "{stats:?}");
    s.world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.light_culling = LightCulling::Always);
    let clustered = s.gpu_srgb8();
    assert!(
        s.world
            .resource::<Renderer>()
            .stats()
            .light_clusters
            .is_some_and(|c| c.used)
    );
    let worst = compare_rgba8((W, H), &looped, &clustered, None).max_abs;
    assert!(worst <= 1, "the two loops differ by {worst}/255");
}

/// The light block laid out as a structure of arrays (the experiment's
/// permutation) shades the same frame as the array of structs, per
/// fragment with clusters and per vertex, and follows a light that moves.
#[test]
fn the_struct_of_arrays_layout_shades_the_same_frame() {
    use phong_engine::gpu::LightLayout;
    let (mut s, corner) = scene();
    build::point_light(
        &mut s.world,
        DVec3::new(1.0, 2.0, -1.0),
        Light {
            diffuse: Vec3::new(0.3, 0.2, 0.1),
            ..Light::spot(Vec3::NEG_Y, 0.5, 8.0)
        },
    );
    s.world.spawn((
        Light {
            diffuse: Vec3::splat(0.1),
            specular: Vec3::splat(0.05),
            ..Light::directional(Vec3::new(0.3, -1.0, -0.2))
        },
        Transform::default(),
    ));
    for method in [ShadingMethod::Phong, ShadingMethod::Gouraud] {
        s.world.resource_mut::<RenderSettings>().shading_override = Some(method);
        let set = |s: &mut Scene, l| {
            s.world
                .resource_mut::<Renderer>()
                .update_settings(|s| s.light_layout = l)
        };
        set(&mut s, LightLayout::ArrayOfStructs);
        let aos = s.gpu_srgb8();
        set(&mut s, LightLayout::StructOfArrays);
        let soa = s.gpu_srgb8();
        assert_eq!(aos, soa, "{method:?}: the layouts differ");
        // A light moves under the structure of arrays: rewritten, the
        // frame is the array of structs' frame of the same lights.
        s.world.get_mut::<Transform>(corner).unwrap().translation.x += 0.4;
        let moved = s.gpu_srgb8();
        set(&mut s, LightLayout::ArrayOfStructs);
        assert_eq!(s.gpu_srgb8(), moved, "{method:?}: after the move");
        s.world.get_mut::<Transform>(corner).unwrap().translation.x -= 0.4;
    }
    s.world.resource_mut::<RenderSettings>().shading_override = None;
    s.world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.light_layout = LightLayout::StructOfArrays);
    s.compare("light_layout_soa").assert_core_tolerances();
}
