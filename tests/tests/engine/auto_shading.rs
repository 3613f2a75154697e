//! The automatic shading choice (`phong_core::auto_shading`): Gouraud where
//! it is cheaper and predicted within the budget (8 codes), Phong elsewhere;
//! the frame it gives held against per-fragment Phong on the CPU; its
//! hysteresis; the host's own choice and turning it off.

use bevy_ecs::change_detection::DetectChanges;
use glam::DVec3;
use phong_engine::auto_shading::{AutoShaded, AutoShading};
use phong_engine::components::*;
use phong_engine::mesh;
use phong_tests::{Scene, build};

/// A dense matte sphere and a coarse glossy one under one point light.
fn two_spheres() -> (
    Scene,
    bevy_ecs::entity::Entity,
    bevy_ecs::entity::Entity,
    bevy_ecs::entity::Entity,
) {
    let mut s = Scene::new(320, 240);
    build::perspective(
        &mut s.world,
        DVec3::new(-0.2, 1.0, 2.6),
        DVec3::new(-0.2, 0.7, 0.0),
        55.0,
    );
    let matte = PhongMaterial {
        ambient: glam::Vec3::ONE,
        ..build::material(0.7, 0.05, 8.0)
    };
    let glossy = PhongMaterial {
        ambient: glam::Vec3::ONE,
        ..build::material(0.5, 0.9, 64.0)
    };
    let dense = s
        .world
        .spawn((
            Mesh::new(mesh::uv_sphere(0.8, 128, 64)),
            matte,
            Transform::from_translation(DVec3::new(-1.0, 0.8, 0.0)),
        ))
        .id();
    let coarse = s
        .world
        .spawn((
            Mesh::new(mesh::uv_sphere(0.6, 8, 4)),
            glossy,
            Transform::from_translation(DVec3::new(1.2, 0.6, 0.0)),
        ))
        .id();
    let mut lamp = Light::point();
    lamp.diffuse = glam::Vec3::splat(0.7);
    lamp.specular = glam::Vec3::splat(0.7);
    let light = build::point_light(&mut s.world, DVec3::new(0.0, 3.0, 3.0), lamp);
    // A room's ambient light: the terminator is not on black.
    s.world.resource_mut::<SceneSettings>().ambient = glam::Vec3::splat(0.1);
    (s, dense, coarse, light)
}

/// The budget's defaults with a vertex costing one fragment (a GPU's
/// ratio; lavapipe's default of 4 keeps this 8,385-vertex sphere on Phong
/// at 320x240, tested below).
fn gpu_costs() -> AutoShading {
    AutoShading {
        vertex_cost: 1.0,
        ..AutoShading::default()
    }
}

fn chosen(s: &Scene, e: bevy_ecs::entity::Entity) -> Option<AutoShaded> {
    s.world.get::<AutoShaded>(e).copied()
}

#[test]
fn the_dense_matte_sphere_goes_gouraud_within_the_budget_against_phong() {
    let (mut s, dense, coarse, _) = two_spheres();
    s.world.insert_resource(gpu_costs());
    let gpu = s.gpu_srgb8();
    let (d, c) = (
        chosen(&s, dense).expect("chosen"),
        chosen(&s, coarse).expect("chosen"),
    );
    eprintln!("auto shading: dense {d:?}, coarse {c:?}");
    assert_eq!(d.method, ShadingMethod::Gouraud, "{d:?}");
    assert_eq!(c.method, ShadingMethod::Phong, "{c:?}");
    assert_eq!(
        s.world.get::<Shading>(dense),
        Some(&Shading(ShadingMethod::Gouraud))
    );
    // The frame against per-fragment Phong on the CPU: within the budget
    // (max 8 codes) and FLIP mean 0.01 on the pixels the mask keeps.
    let (w, h) = (320, 240);
    let phong = phong_engine::reference::render_reference_with(
        &mut s.world,
        w,
        h,
        Some(ShadingMethod::Phong),
    )
    .expect("reference");
    let diff =
        phong_tools::compare::compare_rgba8((w, h), &phong.to_srgb8(), &gpu, Some(&phong.mask));
    eprintln!(
        "accuracy auto_shading vs per-fragment Phong: mean {:.3}/255, max {}/255, FLIP {:.5} (predicted at most {:.2} codes on the Gouraud sphere)",
        diff.mean_abs, diff.max_abs, diff.flip_mean, d.gouraud_error_codes
    );
    assert!(diff.max_abs <= 8 && diff.flip_mean <= 0.01, "{diff:?}");
    assert!(
        d.gouraud_error_codes <= 8.0
            && (diff.max_abs as f64) <= d.gouraud_error_codes.max(2.0) + 2.0
    );
    // And the GPU shades the chosen methods as the reference does.
    s.compare("auto_shading").assert_core_tolerances();
    // Where a vertex costs four fragments, its 8,385 vertices cost more
    // than the ~15,700 pixels it covers: Phong.
    s.world.insert_resource(AutoShading::default());
    s.update();
    let d = chosen(&s, dense).unwrap();
    assert_eq!(d.method, ShadingMethod::Phong, "{d:?}");
}

#[test]
// Measured Gouraud against per-fragment Phong on the dense sphere's scene
// (max error, 8-bit codes) beside the prediction: 32 segments 11 (predicted
// 16.5), 64: 6 (8.7), 96: 4 (5.9), 128: 3 (4.5). The prediction bounds the
// error at every density.
fn the_prediction_bounds_the_measured_error() {
    for segments in [32u32, 64, 96, 128] {
        let (mut s, dense, coarse, _) = two_spheres();
        s.world
            .entity_mut(dense)
            .insert(Mesh::new(mesh::uv_sphere(0.8, segments, segments / 2)));
        s.world
            .entity_mut(coarse)
            .insert(Shading(ShadingMethod::Phong));
        // Any error and any cost accepted: Gouraud whatever the prediction.
        s.world.insert_resource(AutoShading {
            max_error_codes: 1e9,
            enter: 1.0,
            vertex_cost: 0.0,
        });
        let gpu = s.gpu_srgb8();
        let d = chosen(&s, dense).unwrap();
        assert_eq!(d.method, ShadingMethod::Gouraud);
        let phong = phong_engine::reference::render_reference_with(
            &mut s.world,
            320,
            240,
            Some(ShadingMethod::Phong),
        )
        .expect("reference");
        let diff = phong_tools::compare::compare_rgba8(
            (320, 240),
            &phong.to_srgb8(),
            &gpu,
            Some(&phong.mask),
        );
        eprintln!(
            "auto shading {segments} segments: predicted {:.2} codes, measured max {} (mean {:.3}, FLIP {:.4})",
            d.gouraud_error_codes, diff.max_abs, diff.mean_abs, diff.flip_mean
        );
        assert!(
            diff.max_abs as f64 <= d.gouraud_error_codes + 1.0,
            "{segments} segments: measured {} codes, predicted {:.2}",
            diff.max_abs,
            d.gouraud_error_codes
        );
    }
}

#[test]
fn a_light_moving_about_the_threshold_does_not_flip_the_method() {
    let (mut s, dense, _, light) = two_spheres();
    s.world.insert_resource(gpu_costs());
    // The light comes nearer the dense sphere step by step until Gouraud
    // is predicted over the budget there.
    let target = DVec3::new(-1.0, 0.8, 0.0);
    let start = DVec3::new(0.0, 3.0, 3.0);
    let at = |k: usize| start + (target - start) * (k as f64 / 40.0) * 0.97;
    let mut switched = None;
    for k in 0..40 {
        s.world.get_mut::<Transform>(light).unwrap().translation = at(k);
        s.update();
        if chosen(&s, dense).unwrap().method == ShadingMethod::Phong {
            switched = Some(k);
            break;
        }
    }
    let k = switched.expect("a light at the surface pushes Gouraud over the budget");
    assert!(k > 0, "Gouraud from the start");
    // Back and forth across that step: it stays Phong (it would need to
    // fall under 0.7 of the budget to go back).
    let before = chosen(&s, dense).unwrap().gouraud_error_codes;
    for i in 0..10 {
        s.world.get_mut::<Transform>(light).unwrap().translation =
            at(if i % 2 == 0 { k - 1 } else { k });
        s.update();
        let now = chosen(&s, dense).unwrap();
        assert_eq!(
            now.method,
            ShadingMethod::Phong,
            "flipped at {i}: {now:?} (switched at {before:.2} codes)"
        );
    }
    // Far away again: Gouraud.
    s.world.get_mut::<Transform>(light).unwrap().translation = start;
    s.update();
    assert_eq!(chosen(&s, dense).unwrap().method, ShadingMethod::Gouraud);
}

#[test]
fn the_host_s_own_method_stays_and_turning_it_off_hands_objects_back() {
    let (mut s, dense, coarse, _) = two_spheres();
    s.world
        .entity_mut(coarse)
        .insert(Shading(ShadingMethod::Flat));
    s.world.insert_resource(AutoShading::default());
    s.update();
    assert_eq!(
        s.world.get::<Shading>(coarse),
        Some(&Shading(ShadingMethod::Flat))
    );
    assert!(chosen(&s, coarse).is_none());
    assert!(chosen(&s, dense).is_some());
    s.world.remove_resource::<AutoShading>();
    s.update();
    assert!(chosen(&s, dense).is_none() && s.world.get::<Shading>(dense).is_none());
    assert_eq!(
        s.world.get::<Shading>(coarse),
        Some(&Shading(ShadingMethod::Flat))
    );
}

#[test]
fn an_idle_frame_evaluates_nothing_again() {
    let (mut s, dense, _, _) = two_spheres();
    s.world.insert_resource(AutoShading::default());
    s.update();
    s.update();
    let tick = s
        .world
        .entity(dense)
        .get_ref::<AutoShaded>()
        .unwrap()
        .last_changed();
    s.update();
    assert_eq!(
        s.world
            .entity(dense)
            .get_ref::<AutoShaded>()
            .unwrap()
            .last_changed(),
        tick
    );
}

#[test]
// Along the corridor walk's camera path (assets/bench/corridor_walk.ron),
// the methods the choice makes against per-fragment Phong, both on the CPU
// (so neither the GPU nor a bake enters): within the budget at every pose,
// with the default budget (8 codes: the corridor's walls, one mesh facing
// every way under lamps 1.25 m apart, stay Phong) and with a loose one
// (32 codes) under which an object does go Gouraud (a small one, about 1%
// of the object pixels at two poses; measured 24 codes).
fn the_budget_holds_along_the_corridor_walk() {
    for budget in [8.0, 32.0] {
        let fractions = corridor_walk(budget);
        eprintln!(
            "auto shading along the corridor, budget {budget}: object pixels on Gouraud {fractions:?}"
        );
        if budget > 8.0 {
            assert!(
                fractions.iter().any(|&f| f > 0.005),
                "nothing went Gouraud: {fractions:?}"
            );
        }
    }
}

/// The corridor walk's poses under `budget`: asserts it at each, returns
/// the fraction of object pixels on Gouraud at each.
fn corridor_walk(budget: f64) -> Vec<f64> {
    let path =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes/corridor.ron");
    let loaded = phong_engine::scene::load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
    let (w, h) = (320, 240);
    let mut s = Scene::new(w, h);
    loaded.spawn(&mut s.world);
    for mut c in s.world.query::<&mut Camera>().iter_mut(&mut s.world) {
        c.active = false;
    }
    let camera = s
        .world
        .spawn((
            Camera::perspective(60f64.to_radians(), 0.05, 200.0),
            Transform::IDENTITY,
        ))
        .id();
    s.world.insert_resource(AutoShading {
        max_error_codes: budget,
        ..AutoShading::default()
    });
    // The walk's keys: entrance, before the first corner, the far hall,
    // after the second corner.
    let poses = [
        ([0.0, 1.6, -1.0], [0.0, 1.3, -8.0]),
        ([0.0, 1.6, -18.0], [4.0, 1.3, -20.0]),
        ([3.0, 1.6, -20.0], [10.0, 1.3, -20.0]),
        ([10.0, 1.6, -7.0], [10.0, 1.3, 0.0]),
    ];
    let mut fractions = Vec::new();
    for (eye, at) in poses {
        *s.world.get_mut::<Transform>(camera).unwrap() =
            Transform::from_translation(DVec3::from(eye)).looking_at(DVec3::from(at), DVec3::Y);
        s.update();
        let (mut on_gouraud, mut all) = (0.0, 0.0);
        for a in s.world.query::<&AutoShaded>().iter(&s.world) {
            all += a.pixels;
            if a.method == ShadingMethod::Gouraud {
                on_gouraud += a.pixels;
            }
        }
        fractions.push(on_gouraud / all.max(1.0));
        let chosen =
            phong_engine::reference::render_reference(&mut s.world, w, h).expect("reference");
        let phong = phong_engine::reference::render_reference_with(
            &mut s.world,
            w,
            h,
            Some(ShadingMethod::Phong),
        )
        .expect("reference");
        let diff = phong_tools::compare::compare_rgba8(
            (w, h),
            &phong.to_srgb8(),
            &chosen.to_srgb8(),
            Some(&phong.mask),
        );
        eprintln!(
            "auto shading along the corridor, budget {budget}, at {eye:?}: {:.0}% of object pixels on Gouraud, max {} codes, FLIP {:.4}",
            100.0 * on_gouraud / all.max(1.0),
            diff.max_abs,
            diff.flip_mean
        );
        assert!(diff.max_abs as f64 <= budget, "at {eye:?}: {diff:?}");
        if budget <= 8.0 {
            assert!(diff.flip_mean <= 0.01, "at {eye:?}: {diff:?}");
        }
    }
    fractions
}
