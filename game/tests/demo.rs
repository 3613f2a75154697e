//! The demo's toggles on the GPU (headless, lavapipe in CI): switching the
//! shading method changes the frame and switching back restores it exactly;
//! switching the lamp bank off equals removing its lamps; with visibility
//! forced to 1, baked lighting and every light live agree by the lightmap
//! rule (lit pixels: mean <= 1/255, 99th percentile <= 4/255).

use std::path::PathBuf;

use bevy_ecs::name::Name;
use bevy_ecs::prelude::{Entity, World};
use glam::Vec3;
use phong_engine::components::{
    BakeMode, Light, LightLayer, Mobility, PhongMaterial, ShadingMethod,
};
use phong_engine::gpu::GpuContext;
use phong_game::demo::{BakeStatus, Demo, ShadingMode};
use phong_game::headless::render_rgba8;

const SIZE: (u32, u32) = (160, 96);

fn corridor() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes/corridor.ron")
}

fn cache() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/test-output/demo/cache")
}

fn out(name: &str, rgba: &[u8]) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/test-output/demo");
    std::fs::create_dir_all(&dir).unwrap();
    phong_game::headless::save_png(&dir.join(name), SIZE, rgba.to_vec()).unwrap();
}

fn ctx() -> GpuContext {
    GpuContext::headless().expect("no GPU adapter: install Mesa's lavapipe (bash scripts/setup.sh)")
}

fn level() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes/level.ron")
}

fn demo(
    ctx: &GpuContext,
    edit: impl FnOnce(&mut World, &mut phong_engine::bake::BakeSettings),
) -> Demo {
    let mut d = demo_of(ctx, &corridor(), edit);
    // Mid-corridor, looking down the first hall past a door frame.
    d.player.position = glam::DVec3::new(0.3, 0.0, -3.0);
    d
}

/// The demo of `scene` with its bake landed.
fn demo_of(
    ctx: &GpuContext,
    scene: &std::path::Path,
    edit: impl FnOnce(&mut World, &mut phong_engine::bake::BakeSettings),
) -> Demo {
    let mut d = Demo::new_with(
        ctx,
        wgpu::TextureFormat::Rgba8UnormSrgb,
        scene,
        &cache(),
        SIZE,
        edit,
    )
    .unwrap();
    d.finish_bake();
    assert!(
        matches!(d.bake_status(), BakeStatus::Ready { .. }),
        "{:?}",
        d.bake_status()
    );
    d
}

/// The demo level at a low lightmap density (6 texels per metre: a small
/// bake for the suite), standing at the south end of the court looking north
/// over its bank of lamps.
fn level_demo(ctx: &GpuContext, edit: impl FnOnce(&mut World)) -> Demo {
    let mut d = demo_of(ctx, &level(), |w, bake| {
        bake.texels_per_metre = 6.0;
        edit(w);
    });
    d.player.position = glam::DVec3::new(7.5, 0.0, -14.5);
    d.player.yaw = 0.0;
    d
}

/// Channel differences over the RGB of two frames.
fn diffs(a: &[u8], b: &[u8]) -> Vec<u8> {
    a.chunks_exact(4)
        .zip(b.chunks_exact(4))
        .flat_map(|(p, q)| (0..3).map(move |c| p[c].abs_diff(q[c])))
        .collect()
}

fn mean(d: &[u8]) -> f64 {
    d.iter().map(|&v| v as f64).sum::<f64>() / d.len() as f64
}

#[test]
fn switching_the_method_changes_the_frame_and_switching_back_restores_it() {
    let ctx = ctx();
    let mut d = demo(&ctx, |_, _| {});
    assert_eq!(d.method(), ShadingMode::Phong);
    assert_eq!(d.auto_choice(), None);
    let phong = render_rgba8(&ctx, &mut d, SIZE).unwrap();
    // Phong -> the automatic choice: each object chose for; the frame is
    // Phong's exactly where every object kept Phong, else it differs.
    assert_eq!(d.cycle_method(), ShadingMode::Auto);
    let auto = render_rgba8(&ctx, &mut d, SIZE).unwrap();
    out("method-Auto.png", &auto);
    let choice = d.auto_choice().expect("under the automatic choice");
    eprintln!("demo under the automatic choice: {choice:?}");
    assert!(
        choice.gouraud_objects + choice.phong_objects > 0,
        "{choice:?}"
    );
    assert_eq!(choice.gouraud_objects == 0, auto == phong, "{choice:?}");
    let mut frames = vec![(ShadingMethod::Phong, phong.clone())];
    for expected in [ShadingMethod::Flat, ShadingMethod::Gouraud] {
        assert_eq!(d.cycle_method(), expected.into());
        frames.push((expected, render_rgba8(&ctx, &mut d, SIZE).unwrap()));
    }
    for (m, f) in &frames {
        out(&format!("method-{m:?}.png"), f);
    }
    // Each method shades differently (flat facets, interpolated vertex
    // light, per-fragment highlights) ...
    for i in 0..3 {
        for j in i + 1..3 {
            let m = mean(&diffs(&frames[i].1, &frames[j].1));
            assert!(
                m > 0.2,
                "{:?} and {:?} differ by only {m:.3}/255",
                frames[i].0,
                frames[j].0
            );
        }
    }
    // ... a method switched to live renders what a demo started with it
    // renders ...
    let mut fresh = demo(&ctx, |w, _| {
        w.resource_mut::<phong_engine::components::RenderSettings>()
            .shading_override = Some(ShadingMethod::Gouraud);
    });
    assert_eq!(render_rgba8(&ctx, &mut fresh, SIZE).unwrap(), frames[2].1);
    // ... and back at Phong, the first frame comes back exactly.
    assert_eq!(d.cycle_method(), ShadingMode::Phong);
    assert_eq!(d.auto_choice(), None);
    assert_eq!(render_rgba8(&ctx, &mut d, SIZE).unwrap(), phong);
}

fn bank_lights(world: &mut World, bank: &str) -> Vec<Entity> {
    world
        .query::<(Entity, &Light)>()
        .iter(world)
        .filter(|(_, l)| {
            matches!(&l.mobility, Mobility::Static { layer: LightLayer::Group(g), .. } if g == bank)
        })
        .map(|(e, _)| e)
        .collect()
}

#[test]
fn switching_the_lamp_bank_off_equals_removing_its_lamps() {
    let ctx = ctx();
    let mut switched = level_demo(&ctx, |_| {});
    assert_eq!(switched.level().bank.as_deref(), Some("court"));
    assert!(switched.bank());
    let on = render_rgba8(&ctx, &mut switched, SIZE).unwrap();
    switched.set_bank(false);
    assert!(!switched.bank());
    let off = render_rgba8(&ctx, &mut switched, SIZE).unwrap();
    let mut removed = level_demo(&ctx, |w| {
        let lamps = bank_lights(w, "court");
        assert_eq!(lamps.len(), 8, "the level's court bank");
        for e in lamps {
            w.despawn(e);
        }
        // ... and their fittings dark (switched off, they follow the bank).
        let mut q = w.query::<(&Name, &mut PhongMaterial)>();
        for (n, mut m) in q.iter_mut(w) {
            if n.as_str().starts_with("court_lamp_panels/") {
                m.emission = Vec3::ZERO;
            }
        }
    });
    let without = render_rgba8(&ctx, &mut removed, SIZE).unwrap();
    out("bank-on.png", &on);
    out("bank-off.png", &off);
    out("bank-removed.png", &without);
    assert!(
        mean(&diffs(&on, &off)) > 0.5,
        "the bank lights part of the view"
    );
    // Equal up to the composite's half-float rounding (1/255).
    let d = diffs(&off, &without);
    let max = d.iter().copied().max().unwrap();
    assert!(
        max <= 1,
        "bank off vs lamps removed: max {max}/255, mean {:.3}",
        mean(&d)
    );
}

#[test]
fn with_visibility_forced_to_one_baked_and_every_light_live_agree() {
    let ctx = ctx();
    let mut d = demo(&ctx, |w, bake| {
        bake.force_visible = true;
        // What the lightmap keeps of a Baked lamp: its diffuse; drop its
        // specular so the live frame computes the same function.
        for mut l in w.query::<&mut Light>().iter_mut(w) {
            if matches!(
                l.mobility,
                Mobility::Static {
                    mode: BakeMode::Baked,
                    ..
                }
            ) {
                l.specular = Vec3::ZERO;
            }
        }
    });
    let baked = render_rgba8(&ctx, &mut d, SIZE).unwrap();
    let in_bake = d.light_stats();
    assert_eq!((in_bake.baked, in_bake.live), (36, 4), "{in_bake:?}");
    d.set_baked_lighting(false);
    assert!(!d.baked_lighting());
    let live = render_rgba8(&ctx, &mut d, SIZE).unwrap();
    // Every light is live now: the comparison below is baked against
    // per fragment, not a frame against itself.
    let all_live = d.light_stats();
    assert_eq!((all_live.baked, all_live.live), (0, 40), "{all_live:?}");
    d.set_baked_lighting(true);
    let again = render_rgba8(&ctx, &mut d, SIZE).unwrap();
    out("baked.png", &baked);
    out("live.png", &live);
    assert_eq!(
        again, baked,
        "baked lighting switched back on renders as before"
    );
    // Lit pixels (the corridor has no background in view, but skip black).
    let lit: Vec<u8> = baked
        .chunks_exact(4)
        .zip(live.chunks_exact(4))
        .filter(|(p, _)| p[..3].iter().any(|&c| c > 8))
        .flat_map(|(p, q)| (0..3).map(move |c| p[c].abs_diff(q[c])))
        .collect();
    assert!(lit.len() > (SIZE.0 * SIZE.1) as usize, "lit pixels");
    let mut sorted = lit.clone();
    sorted.sort_unstable();
    let p99 = sorted[sorted.len() * 99 / 100];
    let m = mean(&lit);
    eprintln!(
        "baked vs live: mean {m:.3}/255, p99 {p99}/255, max {}/255",
        sorted[sorted.len() - 1]
    );
    assert!(m <= 1.0 && p99 <= 4, "mean {m:.3}/255, p99 {p99}/255");
}

/// The demo's frame with the HUD painted over it (no window: empty egui
/// input), RGBA8.
fn frame_with_hud(ctx: &GpuContext, d: &mut Demo, hud: &mut phong_game::hud::Hud) -> Vec<u8> {
    let format = wgpu::TextureFormat::Rgba8UnormSrgb;
    let target = phong_engine::gpu::OffscreenTarget::new(ctx, SIZE, format);
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    d.update(&Default::default(), 0.0);
    d.record(&mut encoder, &target.view, format, SIZE).unwrap();
    let input = egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(SIZE.0 as f32, SIZE.1 as f32),
        )),
        ..Default::default()
    };
    let host = phong_game::hud::HostStats {
        adapter: ctx.describe(),
        window: SIZE,
        render_scale: 1.0,
        shader_error: None,
    };
    let out = hud.run(input, d, &host);
    hud.paint(ctx, &mut encoder, &target.view, SIZE, out);
    ctx.queue.submit([encoder.finish()]);
    target.read_bytes(ctx).unwrap()
}

#[test]
fn the_hud_draws_over_the_frame_and_an_open_panel_writes_nothing() {
    let ctx = ctx();
    let mut d = demo(&ctx, |_, _| {});
    let plain = render_rgba8(&ctx, &mut d, SIZE).unwrap();
    let mut hud = phong_game::hud::Hud::new(&ctx, wgpu::TextureFormat::Rgba8UnormSrgb);
    // What the crosshair sees from here: the corridor's geometry and, far
    // down the hall within 4 degrees, a ceiling lamp.
    let (light, object) = d.pick_under_crosshair();
    assert!(object.is_some(), "a surface under the crosshair");
    hud.editing = Some((light, object));
    // egui lays out over two passes; the third frame is settled.
    let mut with_hud = Vec::new();
    for _ in 0..3 {
        with_hud = frame_with_hud(&ctx, &mut d, &mut hud);
    }
    out("hud.png", &with_hud);
    let changed = plain
        .chunks_exact(4)
        .zip(with_hud.chunks_exact(4))
        .filter(|(a, b)| a != b)
        .count();
    let total = (SIZE.0 * SIZE.1) as usize;
    assert!(
        changed > total / 20,
        "the HUD covers part of the frame ({changed} px)"
    );
    assert!(changed < total, "and leaves some of the scene visible");
    // An open panel nobody touches writes no component and no scene-wide
    // value (its Scene section: ambient, exposure, layer weights): the idle
    // frame uploads nothing.
    let ticks = |d: &Demo| {
        use bevy_ecs::change_detection::DetectChanges;
        (
            d.world
                .get_resource_ref::<phong_engine::components::SceneSettings>()
                .unwrap()
                .last_changed(),
            d.world
                .get_resource_ref::<phong_engine::lightmap::LightLayers>()
                .unwrap()
                .last_changed(),
        )
    };
    let (settings_tick, layers_tick) = ticks(&d);
    let before = d
        .world
        .resource::<phong_engine::gpu::Renderer>()
        .stats()
        .uploads;
    frame_with_hud(&ctx, &mut d, &mut hud);
    assert_eq!(ticks(&d), (settings_tick, layers_tick));
    let after = d
        .world
        .resource::<phong_engine::gpu::Renderer>()
        .stats()
        .uploads;
    assert_eq!(
        before, after,
        "an idle frame with the panel open uploads nothing"
    );
}

#[test]
fn editing_a_baked_lamp_marks_the_bake_stale_and_a_rebake_clears_it() {
    let ctx = ctx();
    let mut d = demo(&ctx, |_, bake| bake.texels_per_metre = 6.0);
    d.update(&Default::default(), 0.0);
    assert!(!d.bake_stale());
    let lamp = d
        .world
        .query::<(Entity, &Light)>()
        .iter(&d.world)
        .find(|(_, l)| {
            matches!(
                l.mobility,
                Mobility::Static {
                    mode: BakeMode::Baked,
                    ..
                }
            )
        })
        .map(|(e, _)| e)
        .unwrap();
    d.world.get_mut::<Light>(lamp).unwrap().diffuse *= 0.5;
    d.update(&Default::default(), 0.0);
    assert!(d.bake_stale(), "an edited baked lamp makes the bake stale");
    d.rebake().unwrap();
    assert!(matches!(
        d.bake_status(),
        BakeStatus::Baking { .. } | BakeStatus::Ready { .. }
    ));
    d.finish_bake();
    d.update(&Default::default(), 0.0);
    assert!(matches!(d.bake_status(), BakeStatus::Ready { .. }));
    assert!(!d.bake_stale(), "the new bake matches the World");
}

/// The emissions of the primitives of the glTF mesh `mesh`.
fn emissions(world: &mut World, mesh: &str) -> Vec<Vec3> {
    let prefix = format!("{mesh}/primitive ");
    world
        .query::<(&Name, &PhongMaterial)>()
        .iter(world)
        .filter(|(n, _)| n.as_str().starts_with(&prefix))
        .map(|(_, m)| m.emission)
        .collect()
}

#[test]
fn lamp_fittings_follow_their_layers() {
    let ctx = ctx();
    let mut d = level_demo(&ctx, |_| {});
    let lit = emissions(&mut d.world, "flicker_lamp_panel");
    assert!(!lit.is_empty() && lit.iter().all(|e| e.max_element() > 0.5));
    // The level's flicker pattern "mma..." at 10 steps per second: off
    // from 0.2 s to 0.3 s, as baked (m) before.
    d.update(&Default::default(), 0.25);
    assert!(
        emissions(&mut d.world, "flicker_lamp_panel")
            .iter()
            .all(|e| *e == Vec3::ZERO)
    );
    d.update(&Default::default(), 0.1);
    assert_eq!(emissions(&mut d.world, "flicker_lamp_panel"), lit);
    // The court's fittings go dark with the bank and come back with it.
    let court = emissions(&mut d.world, "court_lamp_panels");
    d.set_bank(false);
    d.update(&Default::default(), 0.0);
    assert!(
        emissions(&mut d.world, "court_lamp_panels")
            .iter()
            .all(|e| *e == Vec3::ZERO)
    );
    d.set_bank(true);
    d.update(&Default::default(), 0.0);
    assert_eq!(emissions(&mut d.world, "court_lamp_panels"), court);
}

#[test]
fn a_level_naming_a_light_or_mesh_the_scene_lacks_is_an_error_naming_it() {
    let ctx = ctx();
    let scene = level();
    let good = phong_game::demo::DemoLevel::load(&scene).unwrap();
    let mut bad_patrol = good.clone();
    bad_patrol.patrols[0].light = "no_such_light".into();
    let mut bad_fitting = good.clone();
    bad_fitting.fittings[0].mesh = "no_such_mesh".into();
    for (level, field, name) in [
        (bad_patrol, "patrols", "no_such_light"),
        (bad_fitting, "fittings", "no_such_mesh"),
    ] {
        let e = Demo::new_with_level(
            &ctx,
            wgpu::TextureFormat::Rgba8UnormSrgb,
            &scene,
            level,
            &cache(),
            SIZE,
            |_, bake| bake.texels_per_metre = 6.0,
        )
        .err()
        .expect("an error");
        let e = format!("{e:#}");
        assert!(
            e.contains("demo/level.ron") && e.contains(field) && e.contains(name),
            "{e}"
        );
    }
}

#[test]
fn the_rear_view_shows_what_is_behind_in_its_strip_and_leaves_the_rest() {
    let ctx = ctx();
    let mut d = level_demo(&ctx, |_| {});
    let size = (320, 192);
    let plain = render_rgba8(&ctx, &mut d, size).unwrap();
    phong_game::controls::Action::parse("C")
        .expect("C is the rear-view key")
        .apply(&mut d);
    assert!(d.rear_view());
    let with = render_rgba8(&ctx, &mut d, size).unwrap();
    let strip = phong_game::demo::rear_viewport(size);
    let inside = |i: usize| {
        let (x, y) = ((i as u32) % size.0, (i as u32) / size.0);
        (strip.x..strip.x + strip.width).contains(&x)
            && (strip.y..strip.y + strip.height).contains(&y)
    };
    let (mut same_outside, mut differ_inside, mut total_inside) = (true, 0, 0);
    for (i, (p, q)) in plain.chunks_exact(4).zip(with.chunks_exact(4)).enumerate() {
        if inside(i) {
            total_inside += 1;
            differ_inside += (p[..3] != q[..3]) as usize;
        } else {
            same_outside &= p[..3] == q[..3];
        }
    }
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/test-output/demo");
    std::fs::create_dir_all(&dir).unwrap();
    phong_game::headless::save_png(&dir.join("rear-view.png"), size, with.clone()).unwrap();
    assert!(same_outside, "the main view outside the strip is untouched");
    assert!(
        differ_inside * 2 > total_inside,
        "the strip shows another view: {differ_inside} of {total_inside} pixels differ"
    );
    // Off again: the frame is the first one exactly.
    phong_game::controls::Action::parse("C")
        .unwrap()
        .apply(&mut d);
    assert!(!d.rear_view());
    assert_eq!(render_rgba8(&ctx, &mut d, size).unwrap(), plain);
}
