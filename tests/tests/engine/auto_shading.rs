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
// 15.0), 64: 6 (7.4), 96: 4 (4.9), 128: 3 (3.7). The prediction bounds the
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
fn an_object_s_own_budget_chooses_for_it_alone_and_its_removal_hands_it_back() {
    use phong_engine::auto_shading::AutoShadingBudget;
    let (mut s, dense, coarse, _) = two_spheres();
    // No scene-wide choice: only the object with a budget is chosen for,
    // with the budget's own limit (and the default vertex cost of 4: its
    // 8,385 vertices cost more than its pixels, so Phong).
    s.world.entity_mut(dense).insert(AutoShadingBudget {
        max_error_codes: 8.0,
    });
    s.update();
    assert_eq!(chosen(&s, dense).unwrap().method, ShadingMethod::Phong);
    assert!(chosen(&s, coarse).is_none() && s.world.get::<Shading>(coarse).is_none());
    // With the scene-wide costs of a GPU it goes Gouraud; a budget under
    // its predicted error keeps it on Phong though the scene's allows it.
    s.world.insert_resource(gpu_costs());
    s.update();
    let d = chosen(&s, dense).unwrap();
    assert_eq!(d.method, ShadingMethod::Gouraud, "{d:?}");
    assert!(
        chosen(&s, coarse).is_some(),
        "the scene-wide choice covers it"
    );
    s.world.entity_mut(dense).insert(AutoShadingBudget {
        max_error_codes: d.gouraud_error_codes * 0.5,
    });
    s.update();
    assert_eq!(chosen(&s, dense).unwrap().method, ShadingMethod::Phong);
    // The scene-wide choice off: the budgeted object stays chosen for,
    // the other is handed back; its budget removed, it is handed back too.
    s.world.remove_resource::<AutoShading>();
    s.update();
    assert!(chosen(&s, dense).is_some());
    assert!(chosen(&s, coarse).is_none() && s.world.get::<Shading>(coarse).is_none());
    s.world.entity_mut(dense).remove::<AutoShadingBudget>();
    s.update();
    assert!(chosen(&s, dense).is_none() && s.world.get::<Shading>(dense).is_none());
}

#[test]
fn a_view_move_weighs_the_cost_again_and_predicts_nothing_again() {
    use phong_engine::auto_shading::AutoShadingWork;
    let (mut s, dense, coarse, light) = two_spheres();
    s.world.insert_resource(gpu_costs());
    s.update();
    let work = |s: &Scene| *s.world.resource::<AutoShadingWork>();
    assert_eq!(work(&s).predicted, 2, "{:?}", work(&s));
    let before = (chosen(&s, dense).unwrap(), chosen(&s, coarse).unwrap());
    // The camera backs away: both objects cover fewer pixels, their
    // errors are what they were, nothing is predicted again.
    let camera = s
        .world
        .query_filtered::<bevy_ecs::entity::Entity, bevy_ecs::query::With<Camera>>()
        .single(&s.world)
        .unwrap();
    s.world.get_mut::<Transform>(camera).unwrap().translation.z += 2.0;
    s.update();
    assert_eq!(
        work(&s),
        AutoShadingWork {
            predicted: 0,
            costed: 2
        }
    );
    let after = (chosen(&s, dense).unwrap(), chosen(&s, coarse).unwrap());
    assert!(after.0.pixels < before.0.pixels && after.1.pixels < before.1.pixels);
    assert_eq!(
        (after.0.gouraud_error_codes, after.1.gouraud_error_codes),
        (before.0.gouraud_error_codes, before.1.gouraud_error_codes)
    );
    // The light moves: both predicted again; the room's ambient light
    // changes: again, and the error with it.
    s.world.get_mut::<Transform>(light).unwrap().translation.x += 0.5;
    s.update();
    assert_eq!(work(&s).predicted, 2, "{:?}", work(&s));
    let moved = chosen(&s, dense).unwrap().gouraud_error_codes;
    s.world.resource_mut::<SceneSettings>().ambient = glam::Vec3::splat(0.2);
    s.update();
    assert_eq!(work(&s).predicted, 2, "{:?}", work(&s));
    assert_ne!(chosen(&s, dense).unwrap().gouraud_error_codes, moved);
    // A frame without an active view: the light moved then is predicted
    // when the view comes back.
    s.world.get_mut::<Camera>(camera).unwrap().active = false;
    s.world.get_mut::<Transform>(light).unwrap().translation.x -= 0.5;
    s.update();
    assert_eq!(work(&s), AutoShadingWork::default());
    s.world.get_mut::<Camera>(camera).unwrap().active = true;
    s.update();
    assert_eq!(work(&s).predicted, 2, "{:?}", work(&s));
    // A light removed counts once.
    s.world.despawn(light);
    s.update();
    assert_eq!(work(&s).predicted, 2, "{:?}", work(&s));
    s.world.get_mut::<Transform>(camera).unwrap().translation.z += 0.5;
    s.update();
    assert_eq!(
        work(&s),
        AutoShadingWork {
            predicted: 0,
            costed: 2
        }
    );
    // Idle: nothing.
    s.update();
    assert_eq!(work(&s), AutoShadingWork::default());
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

/// The shipped scene `assets/scenes/<name>.ron` at 320x240, its own
/// cameras off, and a camera of the test's (`fov_deg`, `near`, `far`)
/// placed by [`look`].
fn shipped_scene(
    name: &str,
    fov_deg: f64,
    near: f64,
    far: f64,
) -> (Scene, bevy_ecs::entity::Entity) {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../assets/scenes/{name}.ron"));
    let loaded = phong_engine::scene::load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut s = Scene::new(320, 240);
    loaded.spawn(&mut s.world);
    for mut c in s.world.query::<&mut Camera>().iter_mut(&mut s.world) {
        c.active = false;
    }
    let camera = s
        .world
        .spawn((
            Camera::perspective(fov_deg.to_radians(), near, far),
            Transform::IDENTITY,
        ))
        .id();
    (s, camera)
}

/// Puts `camera` at `eye` looking at `at`.
fn look(s: &mut Scene, camera: bevy_ecs::entity::Entity, eye: [f64; 3], at: [f64; 3]) {
    *s.world.get_mut::<Transform>(camera).unwrap() =
        Transform::from_translation(DVec3::from(eye)).looking_at(DVec3::from(at), DVec3::Y);
}

/// The corridor walk's poses under `budget`: asserts it at each, returns
/// the fraction of object pixels on Gouraud at each.
fn corridor_walk(budget: f64) -> Vec<f64> {
    let (mut s, camera) = shipped_scene("corridor", 60.0, 0.05, 200.0);
    let (w, h) = s.size;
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
        look(&mut s, camera, eye, at);
        s.update();
        let (mut on_gouraud, mut all) = (0.0, 0.0);
        for a in s.world.query::<&AutoShaded>().iter(&s.world) {
            all += a.pixels;
            if a.method == ShadingMethod::Gouraud {
                on_gouraud += a.pixels;
            }
        }
        fractions.push(on_gouraud / all.max(1.0));
        let phong = phong_engine::reference::render_reference_with(
            &mut s.world,
            w,
            h,
            Some(ShadingMethod::Phong),
        )
        .expect("reference");
        let diff = chosen_against(&mut s, &phong);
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

/// The CPU reference of the methods the objects have now against `phong`
/// (the per-fragment Phong reference of the same frame), on the pixels its
/// mask keeps.
fn chosen_against(
    s: &mut Scene,
    phong: &phong_engine::reference::ReferenceImage,
) -> phong_tools::compare::ImageDiff {
    let (w, h) = s.size;
    let chosen = phong_engine::reference::render_reference(&mut s.world, w, h).expect("reference");
    phong_tools::compare::compare_rgba8(
        (w, h),
        &phong.to_srgb8(),
        &chosen.to_srgb8(),
        Some(&phong.mask),
    )
}

/// Gouraud's largest error against per-fragment Phong on the CPU, in 8-bit
/// codes, of `object` alone (every other object on Phong), beside what the
/// choice predicted for it (under a budget that accepts anything).
fn measured_and_predicted(
    s: &mut Scene,
    object: bevy_ecs::entity::Entity,
    others: &[bevy_ecs::entity::Entity],
    phong: &phong_engine::reference::ReferenceImage,
) -> (u8, f64) {
    for &o in others {
        s.world.entity_mut(o).insert(Shading(ShadingMethod::Phong));
    }
    s.world.insert_resource(AutoShading {
        max_error_codes: 1e9,
        enter: 1.0,
        vertex_cost: 0.0,
    });
    s.update();
    let predicted = chosen(s, object).expect("chosen").gouraud_error_codes;
    assert_eq!(chosen(s, object).unwrap().method, ShadingMethod::Gouraud);
    let diff = chosen_against(s, phong);
    s.world.remove_resource::<AutoShading>();
    for &o in others {
        s.world.entity_mut(o).remove::<Shading>();
    }
    s.update();
    (diff.max_abs, predicted)
}

/// [`measured_and_predicted`] for the scene's one object `object` against
/// its own per-fragment Phong reference, asserting that the prediction
/// bounds the measurement (to a code: the reference rounds to 8 bits);
/// prints both under `what`.
fn prediction_bounds(s: &mut Scene, object: bevy_ecs::entity::Entity, what: &str) -> (u8, f64) {
    let (w, h) = s.size;
    s.update();
    let phong = phong_engine::reference::render_reference_with(
        &mut s.world,
        w,
        h,
        Some(ShadingMethod::Phong),
    )
    .expect("reference");
    let (measured, predicted) = measured_and_predicted(s, object, &[], &phong);
    eprintln!("auto shading, {what}: measured {measured} codes, predicted {predicted:.2}");
    assert!(
        measured as f64 <= predicted + 1.0,
        "{what}: measured {measured}, predicted {predicted:.2}"
    );
    (measured, predicted)
}

#[test]
// A hard range ends a light in a step that vertices cannot interpolate:
// a floor under a lamp whose range sphere crosses it, on the CPU (Gouraud
// against per-fragment Phong). Measured: 6, 11, 22 and 9 codes (the last
// on a fine floor the fall-off alone would put at 1.7); predicted 8.9,
// 20.3, 81.6, 15.8. A smooth window over the same reach: 1 code or less.
fn a_hard_range_s_cut_is_predicted_and_a_smooth_window_is_not_a_cut() {
    for (subdivisions, height, radius, window) in [
        (24u32, 2.6, 6.0f32, RangeWindow::Hard),
        (24, 1.0, 3.0, RangeWindow::Hard),
        (12, 0.5, 3.0, RangeWindow::Hard),
        (48, 1.0, 3.0, RangeWindow::Hard),
        (24, 2.6, 6.0, RangeWindow::Smooth),
        (48, 1.0, 3.0, RangeWindow::Smooth),
    ] {
        let mut s = Scene::new(320, 240);
        build::top_down(&mut s.world, 10.0, 12.0);
        let stone = PhongMaterial {
            ambient: glam::Vec3::ONE,
            ..build::material(0.55, 0.0, 8.0)
        };
        let floor = build::plane(&mut s.world, 12.0, subdivisions, stone);
        s.world.resource_mut::<SceneSettings>().ambient = glam::Vec3::splat(0.08);
        let mut lamp = Light::point();
        lamp.diffuse = glam::Vec3::splat(0.45);
        lamp.specular = glam::Vec3::ZERO;
        lamp.attenuation = Attenuation {
            constant: 1.0,
            linear: 0.2,
            quadratic: 0.15,
        };
        lamp.range = Some(LightRange { radius, window });
        build::point_light(&mut s.world, DVec3::new(0.3, height, 0.2), lamp);
        let (measured, predicted) = prediction_bounds(
            &mut s,
            floor,
            &format!(
                "range {radius} m ({window:?}) over a floor of {subdivisions} bands, lamp {height} m up"
            ),
        );
        if window == RangeWindow::Hard {
            // The cut is a real failure of Gouraud: over the default budget
            // where it measures over 8 codes, and predicted so.
            assert!(predicted > 8.0, "predicted {predicted:.2}");
        } else {
            // A window many edges wide is no cut: measured and predicted
            // within the budget (predicted 2.4 and 3.9).
            assert!(measured <= 1, "smooth window: {measured} codes");
            assert!(predicted < 5.6, "smooth window predicted {predicted:.2}");
        }
    }
}

/// The props scene (assets/scenes/props.ron) at 320x240, its lamps'
/// ranges ending in `window`: the scene, its camera (placed by [`look`])
/// and its objects by name.
fn props(
    window: RangeWindow,
) -> (
    Scene,
    bevy_ecs::entity::Entity,
    Vec<(String, bevy_ecs::entity::Entity)>,
) {
    let (mut s, camera) = shipped_scene("props", 55.0, 0.1, 60.0);
    for mut l in s.world.query::<&mut Light>().iter_mut(&mut s.world) {
        if let Some(r) = &mut l.range {
            r.window = window;
        }
    }
    let mut objects: Vec<(String, bevy_ecs::entity::Entity)> = s
        .world
        .query_filtered::<(bevy_ecs::entity::Entity, &bevy_ecs::name::Name), With<Mesh>>()
        .iter(&s.world)
        .map(|(e, n)| (n.as_str().to_string(), e))
        .collect();
    objects.sort();
    (s, camera, objects)
}

/// The props script's camera path (assets/bench/props.ron): its two keys
/// and the pose half way.
const PROPS_POSES: [([f64; 3], [f64; 3]); 3] = [
    ([0.0, 3.2, 8.5], [0.0, 0.8, 0.0]),
    ([3.25, 2.9, 7.0], [0.0, 0.85, 0.0]),
    ([6.5, 2.6, 5.5], [0.0, 0.9, 0.0]),
];

use bevy_ecs::query::With;

#[test]
// Each object of the props scene alone on Gouraud against per-fragment
// Phong (CPU), at three poses of the script's path: the prediction bounds
// the measured error of every one (measured at most 2 codes: pillars 3.9
// and 5.1 predicted, statues 3.6 and 5.1, crates 24 to 27, the floor 17:
// the windows of its 16 lamps, each on top of its ambient term).
// Under the default budget the pillars (the objects with the most pixels
// after the floor) go Gouraud and the frame of the chosen methods stays
// within the budget against Phong everywhere. With hard ranges instead,
// every object is crossed by some lamp's range and stays Phong.
fn on_the_props_scene_the_prediction_bounds_each_object_and_the_choice_holds() {
    let (mut s, camera, objects) = props(RangeWindow::Smooth);
    let (w, h) = s.size;
    for (eye, at) in PROPS_POSES {
        look(&mut s, camera, eye, at);
        s.update();
        let phong = phong_engine::reference::render_reference_with(
            &mut s.world,
            w,
            h,
            Some(ShadingMethod::Phong),
        )
        .expect("reference");
        for (name, e) in &objects {
            let others: Vec<_> = objects.iter().map(|o| o.1).filter(|o| o != e).collect();
            let (measured, predicted) = measured_and_predicted(&mut s, *e, &others, &phong);
            eprintln!(
                "auto shading, props at {eye:?}: {name} measured {measured} codes, predicted {predicted:.2}"
            );
            assert!(
                measured as f64 <= predicted + 1.0,
                "{name} at {eye:?}: measured {measured}, predicted {predicted:.2}"
            );
        }
        // The default budget's choice, and its frame against Phong.
        s.world.insert_resource(AutoShading::default());
        s.update();
        for (name, e) in &objects {
            let c = chosen(&s, *e).expect("chosen");
            // Every pillar is within the error a switch needs (0.7 of the
            // budget); those whose pixels outweigh their vertices' cost
            // (at this small size the far ones do not) go Gouraud.
            if name.starts_with("pillar") {
                let auto = AutoShading::default();
                assert!(
                    c.gouraud_error_codes <= auto.enter * auto.max_error_codes,
                    "{name} at {eye:?}: {c:?}"
                );
                if c.pixels * auto.enter >= 2.0 * c.vertices as f64 * auto.vertex_cost {
                    assert_eq!(c.method, ShadingMethod::Gouraud, "{name} at {eye:?}: {c:?}");
                }
            }
        }
        let on_gouraud: Vec<&str> = objects
            .iter()
            .filter(|(_, e)| chosen(&s, *e).unwrap().method == ShadingMethod::Gouraud)
            .map(|(n, _)| n.as_str())
            .collect();
        assert!(
            on_gouraud
                .iter()
                .filter(|n| n.starts_with("pillar"))
                .count()
                >= 2,
            "at {eye:?}: {on_gouraud:?}"
        );
        let diff = chosen_against(&mut s, &phong);
        eprintln!(
            "auto shading, props at {eye:?}: the chosen methods against Phong max {} codes, FLIP {:.4}",
            diff.max_abs, diff.flip_mean
        );
        assert!(diff.max_abs <= 8 && diff.flip_mean <= 0.01, "{diff:?}");
        s.world.remove_resource::<AutoShading>();
        s.update();
    }
    let (mut hard, camera, objects) = props(RangeWindow::Hard);
    let (eye, at) = PROPS_POSES[0];
    look(&mut hard, camera, eye, at);
    hard.world.insert_resource(AutoShading::default());
    hard.update();
    for (name, e) in &objects {
        let c = chosen(&hard, *e).expect("chosen");
        assert_eq!(
            c.method,
            ShadingMethod::Phong,
            "{name} under hard ranges: {c:?}"
        );
        assert!(
            c.gouraud_error_codes > 8.0,
            "{name} under hard ranges: {c:?}"
        );
    }
}

#[test]
// A pillar's terminator: a cylinder beside one lamp (1.26 m from its axis),
// a dim room (ambient 0.05), seen side on so the shadow line runs down the
// middle; each density alone on Gouraud against per-fragment Phong (CPU).
// The terminator term counts only the side's edges: measured 21, 18, 11
// and 3 codes at 12, 24, 48 and 96 segments, predicted 58, 32, 17, 9.2.
fn a_pillar_s_terminator_is_bounded_at_every_density() {
    for segments in [12u32, 24, 48, 96] {
        let mut s = Scene::new(320, 240);
        build::perspective(
            &mut s.world,
            DVec3::new(2.6, 1.0, 1.6),
            DVec3::new(0.0, 1.0, 0.0),
            50.0,
        );
        let plaster = PhongMaterial {
            ambient: glam::Vec3::ONE,
            ..build::material(0.8, 0.1, 12.0)
        };
        let pillar = s
            .world
            .spawn((
                Mesh::new(mesh::cylinder(0.35, 2.0, segments, 8)),
                plaster,
                Transform::from_translation(DVec3::new(0.0, 1.0, 0.0)),
            ))
            .id();
        s.world.resource_mut::<SceneSettings>().ambient = glam::Vec3::splat(0.05);
        let mut lamp = Light::point();
        lamp.diffuse = glam::Vec3::splat(0.8);
        lamp.specular = glam::Vec3::splat(0.5);
        build::point_light(&mut s.world, DVec3::new(1.2, 1.3, -0.4), lamp);
        prediction_bounds(
            &mut s,
            pillar,
            &format!("a pillar of {segments} segments beside a lamp"),
        );
    }
}
