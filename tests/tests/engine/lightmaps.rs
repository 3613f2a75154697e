//! Baked lighting on the GPU: lightmapped frames against the per-fragment
//! evaluation of the same lights (the CPU reference), shadows without leaks,
//! masked Mixed highlights, UV seams, switchable layers, and the bake's
//! determinism, cache and staleness rules.
//!
//! The scenes are small (a 4 m floor, a wall or two) so even fine texel
//! densities bake in well under a second.

use std::sync::atomic::AtomicBool;

use bevy_ecs::prelude::*;
use glam::{DVec3, Vec3};
use phong_engine::bake::BakeSettings;
use phong_engine::bake::cache::BakeCache;
use phong_engine::bake::world::BakeReport;
use phong_engine::components::*;
use phong_engine::lightmap::{LayerWeight, LightLayers, Lightmaps};
use phong_engine::mesh;
use phong_tests::{Scene, build, output_dir, save_png};

const W: u32 = 160;
const H: u32 = 120;

fn bake(scene: &mut Scene, settings: &BakeSettings) -> BakeReport {
    scene.update();
    let report =
        phong_engine::bake::world::bake_world_now(&mut scene.world, settings).expect("bake");
    scene.update();
    report
}

fn static_light(mode: BakeMode, layer: LightLayer, diffuse: f32, specular: f32) -> Light {
    Light {
        diffuse: Vec3::splat(diffuse),
        specular: Vec3::splat(specular),
        ambient: Vec3::ZERO,
        attenuation: Attenuation {
            constant: 0.25,
            linear: 0.0,
            quadratic: 1.0,
        },
        mobility: Mobility::Static { mode, layer },
        ..Light::point()
    }
}

fn floor(world: &mut World, size: f32, m: PhongMaterial) -> Entity {
    world
        .spawn((
            Mesh::new(mesh::plane(size, 8)),
            m,
            Transform::default(),
            StaticGeometry,
        ))
        .id()
}

/// Despawns every camera and looks from `eye` at `target` instead.
/// A 4 m matte floor seen from 2.2 m up and 2.6 m back, no light yet.
fn floor_scene() -> Scene {
    let mut s = Scene::new(W, H);
    build::perspective(
        &mut s.world,
        DVec3::new(0.0, 2.2, 2.6),
        DVec3::new(0.0, 0.0, -0.2),
        55.0,
    );
    floor(&mut s.world, 4.0, build::material(0.8, 0.0, 8.0));
    s
}

fn replace_camera(world: &mut World, eye: DVec3, target: DVec3, fov_deg: f64) {
    let cameras: Vec<Entity> = world
        .query_filtered::<Entity, With<Camera>>()
        .iter(world)
        .collect();
    for e in cameras {
        world.despawn(e);
    }
    build::perspective(world, eye, target, fov_deg);
}

/// The `n`-th static object in query order.
fn static_object(world: &mut World, n: usize) -> Entity {
    world
        .query_filtered::<Entity, With<StaticGeometry>>()
        .iter(world)
        .nth(n)
        .expect("static object")
}

/// A box of `size` with its bottom on the floor at `(x, z)` (static).
fn block(world: &mut World, centre_xz: [f64; 2], size: DVec3) -> Entity {
    world
        .spawn((
            Mesh::new(mesh::cube(1.0)),
            build::material(0.6, 0.0, 1.0),
            Transform {
                translation: DVec3::new(centre_xz[0], size.y * 0.5, centre_xz[1]),
                scale: size,
                ..Default::default()
            },
            StaticGeometry,
        ))
        .id()
}

/// The lightmap tolerance against the per-fragment evaluation: mean <=
/// 1/255 and 99th percentile <= 4/255 on lit interior pixels (the issue's
/// bound; the chosen densities keep the interpolation error far below it,
/// see `interpolation_bound`). Saves both frames under
/// `target/test-output/<name>/` and prints the numbers.
fn assert_matches_per_fragment(
    name: &str,
    gpu: &[u8],
    reference: &phong_engine::reference::ReferenceImage,
) {
    let size = (reference.width, reference.height);
    let dir = output_dir(name);
    save_png(&dir.join("actual.png"), size, gpu);
    save_png(&dir.join("reference.png"), size, &reference.to_srgb8());
    let e = phong_tools::compare::lit_interior_error(gpu, reference)
        .unwrap_or_else(|| panic!("{name}: no lit interior pixels"));
    let (mean, p99, max, n) = (e.mean, e.p99, e.max, e.pixels);
    eprintln!("accuracy {name}: mean {mean:.3}/255, p99 {p99}/255, max {max}/255 over {n} px");
    assert!(
        mean <= 1.0 && p99 <= 4,
        "{name}: mean {mean:.3}/255 p99 {p99}/255; images in {}",
        dir.display()
    );
}

/// The lightmap's sampling error bound for the floor under a point light:
/// bilinear interpolation of E between texel centres errs by at most
/// `h^2 |E''| / 8` for texel size `h`. E(r) here is the diffuse term on the
/// floor at distance r from the foot of the light (checked numerically
/// along the floor, its largest |E''| is at r = 0).
fn interpolation_bound(light: &Light, height: f64, c_d: f64, texel: f64) -> (f64, f64) {
    let a = light.attenuation;
    let e = |r: f64| {
        let d2 = r * r + height * height;
        let d = d2.sqrt();
        let att = 1.0 / (a.constant as f64 + a.linear as f64 * d + a.quadratic as f64 * d2);
        light.diffuse.x as f64 * att * height / d
    };
    let step = 1e-3;
    let max_e2 = (0..4000)
        .map(|k| {
            let r = k as f64 * 1e-3;
            ((e(r + step) - 2.0 * e(r) + e(r - step)) / (step * step)).abs()
        })
        .fold(0.0, f64::max);
    (max_e2, texel * texel * max_e2 * c_d / 8.0)
}

fn light_half_metre_scene(mode: BakeMode) -> (Scene, Entity) {
    let mut s = Scene::new(W, H);
    build::perspective(
        &mut s.world,
        DVec3::new(0.0, 2.2, 2.6),
        DVec3::new(0.0, 0.0, -0.2),
        55.0,
    );
    floor(&mut s.world, 4.0, build::material(0.8, 0.4, 24.0));
    let light = build::point_light(
        &mut s.world,
        DVec3::new(0.3, 0.5, -0.2),
        static_light(mode, LightLayer::Base, 0.35, 0.5),
    );
    (s, light)
}

/// 32 texels per metre: h = 3.125 cm.
const FINE_DENSITY: f64 = 32.0;

#[test]
fn baked_light_matches_per_fragment_diffuse_once_without_specular() {
    let (mut s, light) = light_half_metre_scene(BakeMode::Baked);
    let l = s.world.get::<Light>(light).unwrap().clone();
    let (e2, bound) = interpolation_bound(&l, 0.5, 0.8, 1.0 / FINE_DENSITY);
    // Stated: |E''| max and the linear error bound it gives at this density.
    eprintln!(
        "lightmap bound: h = {:.4} m, |E''|max = {e2:.2} /m^2, h^2 |E''| c_d / 8 = {bound:.2e} (linear)",
        1.0 / FINE_DENSITY
    );
    assert!(
        bound < 1.0 / 255.0,
        "the chosen density cannot meet the tolerance"
    );
    let settings = BakeSettings {
        texels_per_metre: FINE_DENSITY,
        force_visible: true,
        ..Default::default()
    };
    let report = bake(&mut s, &settings);
    assert_eq!(report.applied.lightmapped, 1);
    let gpu = s.gpu_srgb8();
    // The truth: the same light per fragment with its specular removed.
    s.world.get_mut::<Light>(light).unwrap().specular = Vec3::ZERO;
    let reference = s.reference();
    assert_matches_per_fragment("lightmap_baked_vs_per_fragment", &gpu, &reference);
    // Counted once: with the specular kept in the truth, the highlight
    // would be missing; with the diffuse counted twice the frame would be
    // far brighter. Both show up as large errors, so a tight mean is the
    // single-count check.
}

#[test]
fn mixed_light_keeps_its_specular_per_fragment() {
    let (mut s, _) = light_half_metre_scene(BakeMode::Mixed);
    let settings = BakeSettings {
        texels_per_metre: FINE_DENSITY,
        force_visible: true,
        ..Default::default()
    };
    bake(&mut s, &settings);
    let gpu = s.gpu_srgb8();
    let reference = s.reference();
    assert_matches_per_fragment("lightmap_mixed_vs_per_fragment", &gpu, &reference);
}

/// A wall (1 m tall, 10 cm thick) between a lamp 0.5 m high and the floor
/// behind it; an L of two walls whose corner faces away from the lamp.
fn walls_scene(mode: BakeMode) -> Scene {
    let mut s = Scene::new(128, 128);
    build::top_down(&mut s.world, 6.0, 4.0);
    floor(&mut s.world, 4.0, build::material(0.8, 0.6, 16.0));
    // Straight wall at x = -0.5, z in [-1.9, -0.1].
    block(&mut s.world, [-0.5, -1.0], DVec3::new(0.1, 1.0, 1.8));
    // L corner: walls along x = 0.6 (z in [0.3, 1.5]) and z = 0.3 (x in [0.6, 1.8]).
    block(&mut s.world, [0.6, 0.9], DVec3::new(0.1, 1.0, 1.3));
    block(&mut s.world, [1.2, 0.3], DVec3::new(1.3, 1.0, 0.1));
    build::point_light(
        &mut s.world,
        DVec3::new(-0.3, 0.5, 0.0),
        static_light(mode, LightLayer::Base, 0.6, 1.0),
    );
    s
}

/// Pixel of world (x, z) in the 128 px top-down view of 4 m.
fn px(x: f64, z: f64) -> (u32, u32) {
    (
        ((x + 2.0) / 4.0 * 128.0) as u32,
        ((z + 2.0) / 4.0 * 128.0) as u32,
    )
}

fn max_code(img: &[u8], x: u32, y: u32, w: u32) -> u8 {
    let i = ((y * w + x) * 4) as usize;
    img[i].max(img[i + 1]).max(img[i + 2])
}

#[test]
fn walls_shadow_the_floor_without_leaks_under_walls_or_through_corners() {
    let mut s = walls_scene(BakeMode::Baked);
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: 32.0,
            ..Default::default()
        },
    );
    let gpu = s.gpu_srgb8();
    let reference = s.reference(); // unshadowed: shows the light would reach
    let dir = output_dir("lightmap_wall_shadows");
    save_png(&dir.join("actual.png"), (128, 128), &gpu);
    save_png(
        &dir.join("unshadowed.png"),
        (128, 128),
        &reference.to_srgb8(),
    );
    let r8 = reference.to_srgb8();
    let light = DVec3::new(-0.3, 0.5, 0.0);
    // The walls as boxes (min, max), shrunk by 3 cm: a floor point whose
    // segment to the lamp crosses a shrunk box is shadowed with a margin of
    // about a texel or more, so the oracle needs no tolerance.
    let walls = [
        (DVec3::new(-0.55, 0.0, -1.9), DVec3::new(-0.45, 1.0, -0.1)),
        (DVec3::new(0.55, 0.0, 0.25), DVec3::new(0.65, 1.0, 1.55)),
        (DVec3::new(0.55, 0.0, 0.25), DVec3::new(1.85, 1.0, 0.35)),
    ];
    let shrink = 0.03;
    let crosses = |p: DVec3, (lo, hi): (DVec3, DVec3)| {
        let (lo, hi) = (lo + DVec3::splat(shrink), hi - DVec3::splat(shrink));
        let d = light - p;
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for k in 0..3 {
            if d[k].abs() < 1e-12 {
                if p[k] < lo[k] || p[k] > hi[k] {
                    return false;
                }
                continue;
            }
            let (a, b) = ((lo[k] - p[k]) / d[k], (hi[k] - p[k]) / d[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        t0 <= t1
    };
    let near_wall = |p: DVec3| {
        walls.iter().any(|(lo, hi)| {
            p.x > lo.x - 0.02 && p.x < hi.x + 0.02 && p.z > lo.z - 0.02 && p.z < hi.z + 0.02
        })
    };
    let mut checked = 0;
    let mut in_corner = 0;
    for y in 2..126 {
        for x in 2..126 {
            let p = DVec3::new(
                (x as f64 + 0.5) / 128.0 * 4.0 - 2.0,
                0.0,
                (y as f64 + 0.5) / 128.0 * 4.0 - 2.0,
            );
            if near_wall(p) || !walls.iter().any(|&b| crosses(p, b)) {
                continue;
            }
            assert!(
                max_code(&r8, x, y, 128) > 8,
                "the unshadowed frame is dark at ({:.2}, {:.2}): the test would prove nothing",
                p.x,
                p.z
            );
            let v = max_code(&gpu, x, y, 128);
            assert!(
                v <= 1,
                "light leaks at world ({:.2}, {:.2}) px ({x}, {y}): {v}/255 (unshadowed {}); images in {}",
                p.x,
                p.z,
                max_code(&r8, x, y, 128),
                dir.display()
            );
            checked += 1;
            // Inside the L, within 15 cm of its inner corner (0.65, 0.35).
            if (p.x - 0.65) < 0.15 && (p.z - 0.35) < 0.15 && p.x > 0.65 && p.z > 0.35 {
                in_corner += 1;
            }
        }
    }
    assert!(
        in_corner >= 4,
        "the corner was not checked ({in_corner} px)"
    );
    assert!(checked > 500, "only {checked} shadowed pixels checked");
    // The lit side next to the straight wall stays lit (no acne).
    let (lx, ly) = px(-0.3, -1.0);
    assert!(
        max_code(&gpu, lx, ly, 128) > 40,
        "lit floor went dark: shadow acne?"
    );
}

#[test]
fn mixed_highlight_does_not_appear_inside_its_baked_shadow() {
    let mut s = walls_scene(BakeMode::Mixed);
    // Look along the floor from beyond the corner, towards the lamp, so the
    // shadowed floor behind the L would carry the highlight.
    replace_camera(
        &mut s.world,
        DVec3::new(1.7, 0.6, 1.7),
        DVec3::new(1.0, 0.0, 0.9),
        60.0,
    );
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: 32.0,
            ..Default::default()
        },
    );
    let gpu = s.gpu_srgb8();
    let reference = s.reference();
    let dir = output_dir("lightmap_mixed_shadow");
    save_png(&dir.join("actual.png"), (128, 128), &gpu);
    save_png(
        &dir.join("unshadowed.png"),
        (128, 128),
        &reference.to_srgb8(),
    );
    // Where the unshadowed frame is bright (the highlight and diffuse on the
    // floor inside the L), the shadowed frame must be dark.
    let r8 = reference.to_srgb8();
    let mut bright = 0;
    for y in 70..128 {
        for x in 0..128 {
            if max_code(&r8, x, y, 128) > 60 {
                bright += 1;
                let v = max_code(&gpu, x, y, 128);
                assert!(
                    v <= 2,
                    "highlight in the baked shadow at px ({x}, {y}): {v}/255; images in {}",
                    dir.display()
                );
            }
        }
    }
    assert!(
        bright > 50,
        "the view does not see the shadowed highlight ({bright} px)"
    );
}

/// A floor whose two halves are separate charts (authored UVs place them
/// far apart in the atlas): the lit floor is continuous across the seam.
#[test]
fn a_uv_seam_leaves_no_visible_step() {
    let mut s = Scene::new(W, H);
    build::top_down(&mut s.world, 4.0, 3.0);
    let mut m = MeshData::default();
    // Two 2 m x 2 m quads meeting at x = 0 with their own vertices.
    for (k, (x0, u0)) in [(-2.0f32, 0.02f32), (0.0, 0.52)].into_iter().enumerate() {
        let base = (k * 4) as u32;
        for (dx, dz) in [(0.0f32, -2.0f32), (2.0, -2.0), (2.0, 2.0), (0.0, 2.0)] {
            m.positions.push([x0 + dx, 0.0, dz * 0.5 + 0.0]);
            m.normals.push([0.0, 1.0, 0.0]);
            m.uv0.push([dx * 0.5, dz * 0.25 + 0.5]);
        }
        let uv = [[u0, 0.02], [u0 + 0.46, 0.02], [u0 + 0.46, 0.48], [u0, 0.48]];
        m.uv1.get_or_insert_with(Vec::new).extend(uv);
        m.indices
            .extend([base, base + 3, base + 2, base, base + 2, base + 1]);
    }
    m.lightmap_uv = Some(LightmapUv::Uv1);
    s.world.spawn((
        Mesh::new(m),
        build::material(0.8, 0.0, 1.0),
        Transform::default(),
        StaticGeometry,
    ));
    build::point_light(
        &mut s.world,
        DVec3::new(0.0, 0.5, 0.0),
        static_light(BakeMode::Baked, LightLayer::Base, 0.35, 0.0),
    );
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: FINE_DENSITY,
            force_visible: true,
            ..Default::default()
        },
    );
    let gpu = s.gpu_srgb8();
    let reference = s.reference();
    let dir = output_dir("lightmap_uv_seam");
    save_png(&dir.join("actual.png"), (W, H), &gpu);
    save_png(&dir.join("reference.png"), (W, H), &reference.to_srgb8());
    let r8 = reference.to_srgb8();
    // The seam runs down the middle column pair; compare the step across it
    // with the reference's (the function is smooth there).
    let (a, b) = (W / 2 - 1, W / 2);
    let mut worst = 0i32;
    for y in 10..H - 10 {
        for c in 0..3 {
            let step = |img: &[u8]| {
                img[((y * W + b) * 4 + c) as usize] as i32
                    - img[((y * W + a) * 4 + c) as usize] as i32
            };
            worst = worst.max((step(&gpu) - step(&r8)).abs());
        }
    }
    eprintln!("accuracy lightmap seam: largest step difference {worst}/255");
    assert!(
        worst <= 4,
        "step across the seam differs by {worst}/255; images in {}",
        dir.display()
    );
}

#[test]
fn switching_a_group_to_zero_removes_exactly_its_light() {
    let mut s = floor_scene();
    build::point_light(
        &mut s.world,
        DVec3::new(-0.8, 0.6, -0.3),
        static_light(BakeMode::Baked, LightLayer::Base, 0.3, 0.0),
    );
    let bank = build::point_light(
        &mut s.world,
        DVec3::new(0.8, 0.6, -0.3),
        static_light(BakeMode::Baked, LightLayer::Group("bank".into()), 0.3, 0.0),
    );
    let settings = BakeSettings {
        texels_per_metre: FINE_DENSITY,
        force_visible: true,
        ..Default::default()
    };
    let report = bake(&mut s, &settings);
    let both = s.gpu_srgb8();
    s.world.insert_resource(LightLayers {
        groups: [("bank".to_string(), LayerWeight::Off)].into(),
        ..Default::default()
    });
    let off = s.gpu_srgb8();
    assert!(
        !s.world.resource::<Lightmaps>().stale,
        "a weight change marked the bake stale"
    );
    assert_eq!(s.world.resource::<Lightmaps>().output.key, report.key);
    // The truth with the bank removed.
    s.world.get_mut::<Light>(bank).unwrap().enabled = false;
    let reference = s.reference();
    assert_matches_per_fragment("lightmap_group_off", &off, &reference);
    // And the bank did contribute before.
    let differs = both
        .iter()
        .zip(&off)
        .filter(|(a, b)| a.abs_diff(**b) > 8)
        .count();
    assert!(
        differs > 1000,
        "the group's light was not visible ({differs} px)"
    );
}

#[test]
fn flickering_group_follows_its_pattern() {
    let w = LayerWeight::Flicker {
        pattern: "mmamz".into(),
        rate_hz: 10.0,
    };
    assert!(w.validate().is_ok());
    assert_eq!(w.at(0.0), 1.0);
    assert_eq!(w.at(0.25), 0.0);
    assert_eq!(w.at(0.45), 25.0 / 12.0);
    assert_eq!(w.at(0.55), 1.0); // wraps
    assert!(
        LayerWeight::Flicker {
            pattern: "aZ".into(),
            rate_hz: 1.0
        }
        .validate()
        .is_err()
    );
}

#[test]
fn dynamic_objects_are_lit_by_every_light_per_fragment() {
    let (mut s, _) = light_half_metre_scene(BakeMode::Baked);
    // A dynamic red sphere: no lightmap, so the Baked light lights it per
    // fragment, specular included (the white highlight).
    let red = PhongMaterial {
        diffuse: Vec3::new(0.7, 0.0, 0.0),
        specular: Vec3::splat(0.8),
        shininess: 16.0,
        ambient: Vec3::ZERO,
        ..Default::default()
    };
    build::sphere(&mut s.world, DVec3::new(0.3, 0.3, -0.95), 0.3, red);
    // Closer, so the sphere fills much of the frame.
    replace_camera(
        &mut s.world,
        DVec3::new(0.3, 1.0, 0.4),
        DVec3::new(0.3, 0.3, -0.95),
        50.0,
    );
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: 16.0,
            ..Default::default()
        },
    );
    let gpu = s.gpu_srgb8();
    let reference = s.reference();
    let r8 = reference.to_srgb8();
    let dir = output_dir("lightmap_dynamic_object");
    save_png(&dir.join("actual.png"), (W, H), &gpu);
    save_png(&dir.join("reference.png"), (W, H), &reference.to_srgb8());
    // Sphere pixels: red differs from green (the floor is grey).
    let (mut n, mut highlight, mut worst) = (0, 0, 0);
    for i in 0..(W * H) as usize {
        if !reference.covered[i] || reference.mask[i] || r8[i * 4] == r8[i * 4 + 1] {
            continue;
        }
        n += 1;
        if r8[i * 4 + 1] > 30 {
            highlight += 1;
        }
        for c in 0..3 {
            worst = worst.max(r8[i * 4 + c].abs_diff(gpu[i * 4 + c]));
        }
    }
    let reds = (0..(W * H) as usize)
        .filter(|&i| r8[i * 4] != r8[i * 4 + 1])
        .count();
    let masked = (0..(W * H) as usize).filter(|&i| reference.mask[i]).count();
    assert!(
        n > 200 && highlight > 5,
        "sphere {n} px, highlight {highlight} px (red {reds}, masked {masked})"
    );
    assert!(
        worst <= 2,
        "dynamic sphere differs by {worst}/255; images in {}",
        dir.display()
    );
}

fn determinism_scene() -> Scene {
    let mut s = walls_scene(BakeMode::Mixed);
    build::point_light(
        &mut s.world,
        DVec3::new(1.0, 0.7, -1.0),
        static_light(BakeMode::Baked, LightLayer::Group("g".into()), 0.4, 0.2),
    );
    s
}

fn encoded_without_timing(mut out: phong_engine::bake::BakeOutput) -> Vec<u8> {
    out.stats.seconds = 0.0;
    out.stats.trace_seconds = 0.0;
    phong_engine::bake::cache::encode(&out)
}

#[test]
fn two_bakes_give_identical_bytes_whatever_the_thread_count() {
    let settings = BakeSettings {
        texels_per_metre: 24.0,
        shadow_samples: 8,
        light_radius: 0.1,
        ..Default::default()
    };
    let run = |threads: usize| {
        let mut s = determinism_scene();
        s.update();
        let collected = phong_engine::bake::world::collect(&mut s.world, &settings);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            phong_engine::bake::baker::bake(
                &collected.scene,
                &settings,
                &|_, _| {},
                &AtomicBool::new(false),
            )
            .unwrap()
        })
    };
    let a = encoded_without_timing(run(2));
    let b = encoded_without_timing(run(2));
    let c = encoded_without_timing(run(1));
    assert_eq!(a, b, "two bakes differ");
    assert_eq!(a, c, "one thread and two threads differ");
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("phong-lightmap-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn the_cache_hits_and_a_corrupted_entry_is_rebaked() {
    let dir = temp_dir("cache");
    let cache = BakeCache::new(&dir);
    let settings = BakeSettings {
        texels_per_metre: 16.0,
        ..Default::default()
    };
    let run = |s: &mut Scene| {
        s.update();
        phong_engine::bake::world::bake_world(
            &mut s.world,
            &settings,
            Some(&cache),
            &|_, _| {},
            &AtomicBool::new(false),
        )
        .expect("bake")
    };
    let mut s = determinism_scene();
    let first = run(&mut s);
    assert!(!first.from_cache);
    let path = first.path.clone().unwrap();
    assert!(path.exists());
    let bytes = std::fs::read(&path).unwrap();
    // A second run of the same scene (a fresh World) does not bake again.
    let mut s2 = determinism_scene();
    let second = run(&mut s2);
    assert!(second.from_cache, "the unchanged scene was baked again");
    assert_eq!(second.key, first.key);
    // Truncated, then bytes flipped in the middle: rebaked, never a crash,
    // and the rewritten entry is whole again.
    for damage in 0..2 {
        let mut broken = bytes.clone();
        if damage == 0 {
            broken.truncate(bytes.len() / 2);
        } else {
            let mid = bytes.len() / 2;
            broken[mid] ^= 0x5a;
        }
        std::fs::write(&path, &broken).unwrap();
        let mut s3 = determinism_scene();
        let third = run(&mut s3);
        assert!(!third.from_cache, "a damaged cache entry was used");
        assert_eq!(std::fs::read(&path).unwrap().len(), bytes.len());
    }
    // No temporary files are left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_cancelled_bake_writes_nothing() {
    let dir = temp_dir("cancel");
    let cache = BakeCache::new(&dir);
    let mut s = determinism_scene();
    s.update();
    let cancel = AtomicBool::new(true);
    let r = phong_engine::bake::world::bake_world(
        &mut s.world,
        &BakeSettings::default(),
        Some(&cache),
        &|_, _| {},
        &cancel,
    );
    assert!(matches!(
        r,
        Err(phong_engine::bake::baker::BakeError::Cancelled)
    ));
    assert!(!s.world.contains_resource::<Lightmaps>());
    let files = std::fs::read_dir(&dir).map(|d| d.count()).unwrap_or(0);
    assert_eq!(files, 0, "a cancelled bake left files");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn only_static_changes_make_the_bake_stale() {
    let mut s = determinism_scene();
    let dynamic_light = build::point_light(&mut s.world, DVec3::new(0.0, 1.0, 1.0), Light::point());
    let dynamic_object = build::sphere(
        &mut s.world,
        DVec3::new(0.0, 0.3, 1.0),
        0.2,
        build::material(0.5, 0.5, 8.0),
    );
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: 8.0,
            ..Default::default()
        },
    );
    let stale = |s: &mut Scene| {
        s.update();
        s.world.resource::<Lightmaps>().stale
    };
    assert!(!stale(&mut s));
    s.world
        .get_mut::<Transform>(dynamic_light)
        .unwrap()
        .translation
        .x += 0.5;
    assert!(!stale(&mut s), "moving a dynamic light made the bake stale");
    s.world
        .get_mut::<Transform>(dynamic_object)
        .unwrap()
        .translation
        .x += 0.5;
    assert!(
        !stale(&mut s),
        "moving a dynamic object made the bake stale"
    );
    s.world.insert_resource(LightLayers {
        groups: [("g".to_string(), LayerWeight::Dimmed(0.3))].into(),
        ..Default::default()
    });
    assert!(!stale(&mut s), "a group weight made the bake stale");
    // A base-layer static light moves: stale.
    let base = s
        .world
        .query::<(Entity, &Light)>()
        .iter(&s.world)
        .find(|(_, l)| {
            matches!(
                &l.mobility,
                Mobility::Static {
                    layer: LightLayer::Base,
                    ..
                }
            )
        })
        .map(|(e, _)| e)
        .unwrap();
    s.world.get_mut::<Transform>(base).unwrap().translation.x += 0.1;
    assert!(
        stale(&mut s),
        "moving a base-layer static light did not mark the bake stale"
    );
    s.world.get_mut::<Transform>(base).unwrap().translation.x -= 0.1;
    assert!(
        !stale(&mut s),
        "undoing the change should make the bake fresh again"
    );
    // Static geometry changes: stale.
    let wall = static_object(&mut s.world, 1);
    s.world.get_mut::<Transform>(wall).unwrap().translation.z += 0.2;
    assert!(stale(&mut s));
}

#[test]
fn a_static_light_added_after_the_bake_is_lit_live_not_lost() {
    let (mut s, _) = light_half_metre_scene(BakeMode::Baked);
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: FINE_DENSITY,
            force_visible: true,
            ..Default::default()
        },
    );
    let extra = build::point_light(
        &mut s.world,
        DVec3::new(-1.0, 0.8, -0.5),
        static_light(BakeMode::Baked, LightLayer::Base, 0.3, 0.0),
    );
    let gpu = s.gpu_srgb8();
    assert!(s.world.resource::<Lightmaps>().stale);
    // Truth: the baked light without specular, the new one per fragment.
    for (e, mut l) in s
        .world
        .query::<(Entity, &mut Light)>()
        .iter_mut(&mut s.world)
    {
        if e != extra {
            l.specular = Vec3::ZERO;
        }
    }
    let reference = s.reference();
    assert_matches_per_fragment("lightmap_light_added_after_bake", &gpu, &reference);
}

/// Bytes of one atlas's composite weights (WGSL `Composite` in
/// shaders/composite.wgsl: 8 x vec4 weights, count, padding).
const COMPOSITE_WEIGHTS_BYTES: u64 = 8 * 16 + 16;

#[test]
fn a_weight_change_writes_the_light_block_and_the_composite_weights_only() {
    let mut s = determinism_scene();
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: 8.0,
            ..Default::default()
        },
    );
    s.gpu_srgb8();
    let renderer = |s: &Scene| {
        let r = s.world.resource::<phong_engine::gpu::Renderer>();
        (r.stats().uploads, r.stats().lightmap_composites)
    };
    let atlases = s.world.resource::<Lightmaps>().output.atlases.len() as u64;
    assert!(atlases >= 1);
    let before = renderer(&s);
    s.gpu_srgb8();
    assert_eq!(
        renderer(&s),
        before,
        "a frame with no change uploaded or composited something"
    );
    s.world.insert_resource(LightLayers {
        groups: [("g".to_string(), LayerWeight::Dimmed(0.25))].into(),
        ..Default::default()
    });
    s.gpu_srgb8();
    let after = renderer(&s);
    let gathered = s.world.resource::<phong_engine::gather::GatheredLights>();
    let (header, stride) = (
        phong_engine::gather::LIGHT_HEADER_SIZE as u64,
        phong_engine::gather::LIGHT_STRIDE as u64,
    );
    let lights = gathered.lights.len() as u64;
    // The light block's header (the layer weights) and the lights of the
    // dimmed layer (their intensities, in one or more runs), and each
    // atlas's weights: nothing else.
    let light_writes = after.0.writes - before.0.writes - atlases;
    let light_bytes = after.0.bytes - before.0.bytes - atlases * COMPOSITE_WEIGHTS_BYTES;
    assert!(
        (2..=1 + lights).contains(&light_writes),
        "{light_writes} light block writes"
    );
    assert!(
        light_bytes > header
            && light_bytes <= header + lights * stride
            && (light_bytes - header).is_multiple_of(stride),
        "{light_bytes} light block bytes"
    );
    assert_eq!(after.1 - before.1, atlases, "one composite pass per atlas");
    // And the next idle frame neither writes nor composites.
    s.gpu_srgb8();
    assert_eq!(renderer(&s), after);
    assert!(!s.world.resource::<Lightmaps>().stale);
}

/// The composite the fragment samples is the weighted sum of the bake's
/// layers, texel by texel, within 1/255 (it is stored as RGBA16F: 11
/// significant bits, so about 1/1000 at the brightest texels here).
#[test]
fn the_composite_equals_the_weighted_sum_of_the_layers() {
    let mut s = floor_scene();
    for (k, x) in [-0.8, 0.0, 0.8].into_iter().enumerate() {
        let layer = if k == 0 {
            LightLayer::Base
        } else {
            LightLayer::Group(format!("bank{k}"))
        };
        build::point_light(
            &mut s.world,
            DVec3::new(x, 0.6, -0.3),
            static_light(BakeMode::Baked, layer, 0.4, 0.0),
        );
    }
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: 8.0,
            ..Default::default()
        },
    );
    for weights in [(1.0, 1.0, 1.0), (0.5, 0.0, 2.0), (0.0, 0.25, 1.0)] {
        s.world.insert_resource(LightLayers {
            base: LayerWeight::Dimmed(weights.0),
            groups: [
                ("bank1".to_string(), LayerWeight::Dimmed(weights.1)),
                ("bank2".to_string(), LayerWeight::Dimmed(weights.2)),
            ]
            .into(),
        });
        s.gpu_srgb8();
        let lm = s.world.resource::<Lightmaps>();
        let w = s.world.resource::<phong_engine::lightmap::LayerWeights>();
        let r = s.world.resource::<phong_engine::gpu::Renderer>();
        let mut worst = 0f32;
        let mut brightest = 0f32;
        for (a, atlas) in lm.output.atlases.iter().enumerate() {
            let gpu = r
                .read_lightmap_composite(a as u32)
                .unwrap()
                .expect("atlas on the GPU");
            assert_eq!(gpu.len(), (atlas.size[0] * atlas.size[1]) as usize);
            for (t, texel) in gpu.iter().enumerate() {
                for (c, &value) in texel.iter().take(3).enumerate() {
                    let sum: f32 = atlas
                        .layers
                        .iter()
                        .map(|l| {
                            w.of_name(lm.output.layers[l.layer as usize].as_deref())
                                * l.texels[t][c].to_f32()
                        })
                        .sum();
                    worst = worst.max((value - sum).abs());
                    brightest = brightest.max(sum);
                }
            }
        }
        eprintln!(
            "accuracy composite {weights:?}: worst {:.5} (x255 = {:.3}), brightest texel {brightest:.3}",
            worst,
            worst * 255.0
        );
        assert!(brightest > 0.05, "the layers are dark");
        assert!(
            worst <= 1.0 / 255.0,
            "composite off by {worst} at weights {weights:?}"
        );
    }
}

/// Five groups reach one floor (Quake allowed four light styles per
/// surface): the fragment still samples one composite. Same answer.
#[test]
fn more_than_four_layers_on_one_object_sample_one_composite_and_match() {
    let mut s = floor_scene();
    for k in 0..5 {
        let x = -1.2 + 0.6 * k as f64;
        build::point_light(
            &mut s.world,
            DVec3::new(x, 0.7, -0.3),
            static_light(
                BakeMode::Baked,
                LightLayer::Group(format!("bank{k}")),
                0.12,
                0.0,
            ),
        );
    }
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: FINE_DENSITY,
            force_visible: true,
            ..Default::default()
        },
    );
    let lm = s.world.resource::<Lightmaps>();
    assert_eq!(lm.output.layers.len(), 6, "base + five groups");
    let gpu = s.gpu_srgb8();
    let keys = s
        .world
        .resource::<phong_engine::gpu::Renderer>()
        .built_shader_keys();
    assert!(
        keys.iter().any(|k| k.lightmap),
        "the lightmapped permutation was not used"
    );
    let reference = s.reference();
    assert_matches_per_fragment("lightmap_five_layers", &gpu, &reference);
}

/// The lightmap is sampled per fragment in every shading method: with only
/// Baked lights (nothing per vertex or per triangle left to evaluate),
/// flat, Gouraud and Phong frames of a lightmapped floor are the same.
#[test]
fn every_shading_method_samples_the_lightmap_per_fragment() {
    let frame = |method: ShadingMethod| {
        let (mut s, _) = light_half_metre_scene(BakeMode::Baked);
        s.world.resource_mut::<RenderSettings>().shading = method;
        bake(
            &mut s,
            &BakeSettings {
                texels_per_metre: 16.0,
                ..Default::default()
            },
        );
        s.gpu_srgb8()
    };
    let phong = frame(ShadingMethod::Phong);
    let lit = phong.chunks(4).filter(|p| p[0] > 8).count();
    assert!(lit > 5000, "the floor is not lit ({lit} px)");
    for method in [ShadingMethod::Flat, ShadingMethod::Gouraud] {
        let other = frame(method);
        let worst = phong
            .iter()
            .zip(&other)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(worst <= 1, "{method:?} differs from Phong by {worst}/255");
    }
}

#[test]
fn a_baked_light_turned_dynamic_is_not_counted_twice_and_marks_the_bake_stale() {
    let (mut s, light) = light_half_metre_scene(BakeMode::Baked);
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: 16.0,
            ..Default::default()
        },
    );
    let before = s.gpu_srgb8();
    s.world.get_mut::<Light>(light).unwrap().mobility = Mobility::Dynamic;
    let after = s.gpu_srgb8();
    assert!(s.world.resource::<Lightmaps>().stale);
    let worst = before
        .iter()
        .zip(&after)
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap();
    assert!(
        worst <= 1,
        "the light now counts twice (frame changed by {worst}/255)"
    );
}

#[test]
fn only_relevant_changes_recompute_the_bake_key() {
    let mut s = determinism_scene();
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: 8.0,
            ..Default::default()
        },
    );
    let checks = |s: &mut Scene| {
        s.update();
        s.world.resource::<Lightmaps>().key_checks
    };
    let base = checks(&mut s);
    // Short-lived dynamic lights and an animated colour on a static object.
    for k in 0..3 {
        let flash = build::point_light(&mut s.world, DVec3::new(0.0, 1.0, 0.0), Light::point());
        checks(&mut s);
        s.world.despawn(flash);
        let wall = static_object(&mut s.world, 1);
        s.world.get_mut::<PhongMaterial>(wall).unwrap().diffuse = Vec3::splat(0.1 * k as f32);
        checks(&mut s);
    }
    assert_eq!(
        checks(&mut s),
        base,
        "the key was recomputed for irrelevant changes"
    );
    // A material change the bake reads (blending: it stops casting) does.
    let wall = static_object(&mut s.world, 1);
    s.world.get_mut::<PhongMaterial>(wall).unwrap().alpha_mode = AlphaMode::Blend;
    assert_eq!(checks(&mut s), base + 1);
    assert!(s.world.resource::<Lightmaps>().stale);
}

#[test]
fn a_static_object_with_a_new_mesh_is_lit_per_fragment_until_rebaked() {
    let (mut s, _) = light_half_metre_scene(BakeMode::Baked);
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: 16.0,
            ..Default::default()
        },
    );
    let floor = static_object(&mut s.world, 0);
    *s.world.get_mut::<Mesh>(floor).unwrap() = Mesh::new(mesh::plane(3.0, 6));
    let gpu = s.gpu_srgb8();
    assert!(s.world.resource::<Lightmaps>().stale);
    // Not lightmapped any more: every light per fragment, specular included.
    let reference = s.reference();
    assert_matches_per_fragment("lightmap_new_mesh", &gpu, &reference);
}

/// Mixed lamps with ranges, some overlapping (different mask channels):
/// each texel names, per mask channel, the Mixed light it holds there, and
/// a lightmapped fragment evaluates those (four at most), not every Mixed
/// light. The names agree with the bake's channels, and the frame matches
/// the per-fragment reference.
#[test]
fn mixed_lights_come_from_the_texels_light_indices() {
    let mut s = Scene::new(128, 96);
    build::perspective(
        &mut s.world,
        DVec3::new(0.0, 1.6, 2.4),
        DVec3::new(0.0, 0.0, -0.6),
        60.0,
    );
    floor(&mut s.world, 5.0, build::material(0.6, 0.8, 24.0));
    for k in 0..6 {
        let mut l = static_light(BakeMode::Mixed, LightLayer::Base, 0.3, 0.8);
        l.range = Some(LightRange {
            radius: 0.9,
            window: RangeWindow::Smooth,
        });
        let x = -1.5 + 0.6 * k as f64;
        build::point_light(
            &mut s.world,
            DVec3::new(x, 0.4, -0.4 - 0.2 * (k % 2) as f64),
            l,
        );
    }
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: FINE_DENSITY,
            force_visible: true,
            ..Default::default()
        },
    );
    let lm = s.world.resource::<Lightmaps>();
    let out = &lm.output;
    let atlas = &out.atlases[0];
    let (mask, ids) = (
        atlas.mask.as_ref().unwrap(),
        atlas.mask_lights.as_ref().unwrap(),
    );
    let mut named = std::collections::BTreeSet::new();
    for (m, i) in mask.iter().zip(ids) {
        for c in 0..4 {
            if i[c] > 0 {
                let light = &out.mixed[i[c] as usize - 1];
                assert_eq!(
                    light.channel,
                    Some(c as u8),
                    "texel names a light of another channel"
                );
                named.insert(i[c]);
            }
            // A visible channel always names its light.
            assert!(
                m[c] == 0 || i[c] > 0,
                "channel {c} visible but names no light"
            );
        }
    }
    assert!(named.len() >= 3, "texels name {} Mixed lights", named.len());
    use phong_engine::gpu::{MixedLights, Renderer};
    s.world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.mixed_lights = MixedLights::PerTexel);
    let gpu = s.gpu_srgb8();
    let keys = s.world.resource::<Renderer>().built_shader_keys();
    assert!(
        keys.iter()
            .any(|k| k.lightmap && k.lights.mixed && k.lights.mixed_by_texel),
        "the per-texel Mixed permutation was not used: {keys:?}"
    );
    let reference = s.reference();
    assert_matches_per_fragment("lightmap_mixed_texel_lights", &gpu, &reference);
    // The loop over every Mixed light gives the same frame.
    s.world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.mixed_lights = MixedLights::Loop);
    let looped = s.gpu_srgb8();
    let worst = phong_tools::compare::compare_rgba8((128, 96), &looped, &gpu, None).max_abs;
    eprintln!("accuracy mixed per texel against the loop: max {worst}/255");
    // Both evaluate the same lights (0/255 measured); 1/255 allows a
    // different summation order only.
    assert!(
        worst <= 1,
        "the per-texel lookup differs from the loop by {worst}/255"
    );
}

#[test]
fn an_edited_composite_shader_reloads_and_a_broken_one_keeps_the_last_good() {
    use phong_engine::gpu::{Renderer, ShaderSources};
    let mut s = floor_scene();
    build::point_light(
        &mut s.world,
        DVec3::new(0.0, 1.0, 0.0),
        static_light(BakeMode::Baked, LightLayer::Base, 0.8, 0.0),
    );
    bake(
        &mut s,
        &BakeSettings {
            texels_per_metre: 8.0,
            ..Default::default()
        },
    );
    let lit = s.gpu_srgb8();
    let builtin = ShaderSources::builtin();
    // The composite halves the baked light: every lit floor pixel darkens.
    let marker = "    return vec4<f32>(e, 1.0);";
    assert!(
        builtin.composite.contains(marker),
        "the composite's output line"
    );
    let halved = ShaderSources {
        composite: builtin
            .composite
            .replace(marker, "    return vec4<f32>(0.5 * e, 1.0);")
            .into(),
        ..builtin.clone()
    };
    s.world
        .resource_mut::<Renderer>()
        .reload_shaders(halved)
        .unwrap();
    let dimmed = s.gpu_srgb8();
    let darker = lit
        .chunks_exact(4)
        .zip(dimmed.chunks_exact(4))
        .filter(|(a, b)| b[1] + 4 < a[1])
        .count();
    assert!(
        darker > (W * H / 4) as usize,
        "only {darker} pixels darkened"
    );
    // A broken composite: refused naming it, the frame as it was.
    let broken = ShaderSources {
        composite: format!("{}\nfn broken( {{", builtin.composite).into(),
        ..builtin.clone()
    };
    let e = s
        .world
        .resource_mut::<Renderer>()
        .reload_shaders(broken)
        .unwrap_err()
        .to_string();
    assert!(e.contains("composite"), "{e}");
    assert_eq!(s.gpu_srgb8(), dimmed);
    // The built-in sources: the first frame exactly.
    s.world
        .resource_mut::<Renderer>()
        .reload_shaders(builtin)
        .unwrap();
    assert_eq!(s.gpu_srgb8(), lit);
}
