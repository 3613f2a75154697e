//! Soak tests: every long-running path of a host, run many times in one
//! process, must hold its resident memory flat. Each test records the
//! process's resident memory after a warm-up (caches, pipelines and the
//! allocator's pools filled) and at the end, and allows 16 MiB between them:
//! generous enough that allocator noise never fails a run, tight enough to
//! catch 0.1 MB per frame over 1,800 frames (180 MB), and three orders of
//! magnitude below the 0.85 MB per draw that lavapipe before Mesa 23.1 leaks
//! (see `phong_engine::driver`).
//!
//! The tests share the process, so they take a lock and run one at a time:
//! another test's allocations would otherwise move the numbers.

use std::sync::Mutex;

use bevy_ecs::prelude::*;
use glam::{DVec3, Vec3};
use phong_engine::bake::BakeSettings;
use phong_engine::components::*;
use phong_engine::gltf::{SpawnOptions, load_gltf};
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};
use phong_engine::lightmap::{LayerWeight, LightClock, LightLayers, Lightmaps};
use phong_engine::mesh;
use phong_tests::{SRGB, Scene, build, gpu};
use phong_tools::memory;

/// Allowed growth between the warm-up mark and the end.
const ALLOWED_GROWTH: u64 = 16 << 20;

static SERIAL: Mutex<()> = Mutex::new(());

fn resident_now() -> u64 {
    memory::resident()
        .expect("resident memory is readable on Linux (/proc/self/status)")
        .current
}

/// Runs `step(i)` for `i in 0..iterations`, marks resident memory after
/// `warm_up` iterations and asserts the end is within [`ALLOWED_GROWTH`].
fn soak(name: &str, iterations: usize, warm_up: usize, mut step: impl FnMut(usize)) {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let ctx = gpu();
    let start = resident_now();
    let mut mark = start;
    let mut samples = Vec::new();
    for i in 0..iterations {
        step(i);
        if i + 1 == warm_up {
            mark = resident_now();
        }
        if (i + 1) % (iterations / 10).max(1) == 0 {
            samples.push(memory::mib(resident_now()));
        }
    }
    let end = resident_now();
    let growth = end.saturating_sub(mark);
    let samples: Vec<String> = samples.iter().map(|m| format!("{m:.0}")).collect();
    eprintln!(
        "soak {name}: {iterations} iterations on {}: resident {:.1} MiB at start, {:.1} MiB after {warm_up}, \
         {:.1} MiB at the end (+{:.2} MiB); every 10%: {} MiB",
        ctx.describe(),
        memory::mib(start),
        memory::mib(mark),
        memory::mib(end),
        memory::mib(growth),
        samples.join(", "),
    );
    let driver = ctx.driver_issue().map_or_else(String::new, |issue| {
        format!("\nknown driver problem: {issue}")
    });
    assert!(
        growth <= ALLOWED_GROWTH,
        "{name}: resident memory grew {:.1} MiB from iteration {warm_up} to {iterations} \
         (allowed {:.0} MiB) on {}{driver}",
        memory::mib(growth),
        memory::mib(ALLOWED_GROWTH),
        ctx.describe(),
    );
}

fn render_frame(scene: &mut Scene, target: &OffscreenTarget) {
    scene.update();
    scene
        .world
        .resource_mut::<Renderer>()
        .render(&target.view, target.format, target.size)
        .expect("render");
    wait(&scene.ctx);
}

fn wait(ctx: &GpuContext) {
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("device poll");
}

fn static_block(world: &mut World, x: f64, z: f64, size: f64) {
    world.spawn((
        Mesh::new(mesh::cube(1.0)),
        build::material(0.7, 0.3, 32.0),
        Transform {
            translation: DVec3::new(x, size * 0.5, z),
            scale: DVec3::splat(size),
            ..Default::default()
        },
        StaticGeometry,
    ));
}

fn baked_lamp(world: &mut World, at: DVec3, mode: BakeMode, layer: LightLayer) {
    world.spawn((
        Light {
            diffuse: Vec3::splat(0.8),
            specular: Vec3::splat(0.5),
            attenuation: Attenuation {
                constant: 1.0,
                linear: 0.2,
                quadratic: 0.2,
            },
            mobility: Mobility::Static { mode, layer },
            ..Light::point()
        },
        Transform::from_translation(at),
    ));
}

/// A small lit room: a static floor and three static blocks lit by three
/// baked lamps (one Mixed, one in a flickering group), a dynamic sphere, and
/// three dynamic lights (two points and a spot) that the caller moves.
fn lit_room(width: u32, height: u32) -> (Scene, Vec<Entity>) {
    let mut s = Scene::new(width, height);
    let w = &mut s.world;
    build::perspective(
        w,
        DVec3::new(0.0, 3.0, 6.0),
        DVec3::new(0.0, 0.5, 0.0),
        55.0,
    );
    w.spawn((
        Mesh::new(mesh::plane(8.0, 8)),
        build::material(0.8, 0.2, 16.0),
        Transform::default(),
        StaticGeometry,
    ));
    static_block(w, -1.5, -1.0, 1.0);
    static_block(w, 1.5, -0.5, 0.8);
    static_block(w, 0.0, -2.5, 1.2);
    baked_lamp(
        w,
        DVec3::new(-2.0, 2.5, 0.0),
        BakeMode::Baked,
        LightLayer::Base,
    );
    baked_lamp(
        w,
        DVec3::new(2.0, 2.5, 0.0),
        BakeMode::Mixed,
        LightLayer::Base,
    );
    baked_lamp(
        w,
        DVec3::new(0.0, 2.5, -2.0),
        BakeMode::Baked,
        LightLayer::Group("flicker".into()),
    );
    let mut layers = LightLayers::default();
    layers.groups.insert(
        "flicker".into(),
        LayerWeight::Flicker {
            pattern: "mmamammmmammamamaaamammma".into(),
            rate_hz: 10.0,
        },
    );
    w.insert_resource(layers);
    w.init_resource::<LightClock>();
    build::sphere(
        w,
        DVec3::new(0.0, 0.6, 1.0),
        0.5,
        build::material(0.5, 0.8, 64.0),
    );
    let point = |c: Vec3| Light {
        diffuse: c,
        specular: c,
        attenuation: Attenuation {
            constant: 1.0,
            linear: 0.3,
            quadratic: 0.3,
        },
        ..Light::point()
    };
    let movers = vec![
        build::point_light(
            w,
            DVec3::new(1.0, 1.0, 1.0),
            point(Vec3::new(1.0, 0.4, 0.2)),
        ),
        build::point_light(
            w,
            DVec3::new(-1.0, 1.0, 1.0),
            point(Vec3::new(0.2, 0.5, 1.0)),
        ),
        build::point_light(
            w,
            DVec3::new(0.0, 2.0, 3.0),
            Light {
                diffuse: Vec3::splat(1.0),
                specular: Vec3::splat(1.0),
                ..Light::spot(Vec3::new(0.0, -0.5, -1.0), 25f32.to_radians(), 8.0)
            },
        ),
    ];
    s.update();
    phong_engine::bake::world::bake_world_now(
        &mut s.world,
        &BakeSettings {
            texels_per_metre: 8.0,
            ..Default::default()
        },
    )
    .expect("bake");
    (s, movers)
}

/// Moves the dynamic lights and advances the flicker clock: frame `i`.
fn animate(world: &mut World, movers: &[Entity], i: usize) {
    let t = i as f64 / 60.0;
    for (k, &e) in movers.iter().enumerate() {
        let phase = t * (1.0 + k as f64 * 0.3) + k as f64 * 2.1;
        let at = DVec3::new(
            2.0 * phase.cos(),
            1.0 + 0.5 * (phase * 0.7).sin(),
            2.0 * phase.sin(),
        );
        *world.get_mut::<Transform>(e).expect("light transform") = Transform::from_translation(at);
    }
    world.resource_mut::<LightClock>().seconds = t;
}

#[test]
fn two_thousand_frames_with_moving_lights_hold_memory_flat() {
    let (mut s, movers) = lit_room(160, 120);
    assert!(
        !s.world.resource::<Lightmaps>().output.atlases.is_empty(),
        "the soak scene is lightmapped"
    );
    let target = OffscreenTarget::new(&s.ctx, s.size, SRGB);
    let mut uploaded_before = 0;
    let mut frames_with_uploads = 0;
    soak("frames", 2000, 200, |i| {
        animate(&mut s.world, &movers, i);
        render_frame(&mut s, &target);
        let bytes = s.world.resource::<Renderer>().stats().uploads.bytes;
        if bytes > uploaded_before {
            frames_with_uploads += 1;
        }
        uploaded_before = bytes;
    });
    // The work is real: the moving lights are uploaded every frame.
    assert!(
        frames_with_uploads >= 1990,
        "only {frames_with_uploads} of 2000 frames uploaded the moved lights"
    );
}

#[test]
fn baking_fifty_times_holds_memory_flat() {
    let (mut s, _) = lit_room(64, 48);
    let settings = BakeSettings {
        texels_per_metre: 8.0,
        ..Default::default()
    };
    let target = OffscreenTarget::new(&s.ctx, s.size, SRGB);
    let mut texels = Vec::new();
    soak("bake", 50, 5, |_| {
        let report =
            phong_engine::bake::world::bake_world_now(&mut s.world, &settings).expect("bake");
        texels.push(report.stats.texels);
        // As a host would: the new lightmaps are uploaded and drawn (wgpu
        // frees the replaced atlases once the queue has moved on).
        render_frame(&mut s, &target);
    });
    assert!(
        texels[0] > 0 && texels.iter().all(|&t| t == texels[0]),
        "{texels:?}"
    );
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
fn loading_spawning_and_despawning_gltf_two_hundred_times_holds_memory_flat() {
    let path = phong_gltf_samples::Samples::at(env!("PHONG_GLTF_SAMPLES_DIR"))
        .file("TextureSettingsTest/glTF/TextureSettingsTest.gltf");
    let (w, h) = (160, 120);
    let mut s = Scene::new(w, h);
    let target = OffscreenTarget::new(&s.ctx, s.size, SRGB);
    // Entities after the first round (the engine may add its own on the
    // first frame); every later round must end with the same count.
    let mut after_first = None;
    soak("gltf", 200, 20, |_| {
        let scene = load_gltf(&path).unwrap_or_else(|e| panic!("{e}"));
        let spawned = scene.spawn(
            &mut s.world,
            &SpawnOptions {
                aspect: w as f64 / h as f64,
                ..Default::default()
            },
        );
        render_frame(&mut s, &target);
        let draws = s.world.resource::<Renderer>().draws().opaque.len()
            + s.world.resource::<Renderer>().draws().blend.len();
        assert!(draws > 0, "the model is drawn");
        for e in spawned.all() {
            s.world.despawn(e);
        }
        // A frame with nothing in it lets the renderer drop the model's
        // GPU copies.
        render_frame(&mut s, &target);
        let count = s.world.entities().count_spawned();
        assert_eq!(
            *after_first.get_or_insert(count),
            count,
            "everything despawned"
        );
    });
}

#[test]
fn resizing_the_target_two_hundred_times_holds_memory_flat() {
    let (mut s, movers) = lit_room(160, 120);
    let sizes = [
        (160, 120),
        (128, 128),
        (320, 240),
        (97, 61),
        (200, 150),
        (64, 64),
    ];
    soak("resize", 200, 20, |i| {
        let size = sizes[i % sizes.len()];
        {
            let mut r = s.world.resource_mut::<RenderSettings>();
            r.width = size.0;
            r.height = size.1;
        }
        s.size = size;
        animate(&mut s.world, &movers, i);
        let target = OffscreenTarget::new(&s.ctx, size, SRGB);
        render_frame(&mut s, &target);
    });
}

/// The shader guard against per-draw recompiles (on by default only for
/// lavapipe before Mesa 23.1) changes no pixel: the lit room, lightmapped,
/// with dynamic lights, in every shading method, renders the same bytes
/// with and without it on the driver at hand.
#[test]
fn the_inlining_guard_changes_no_pixel() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let (mut s, movers) = lit_room(160, 120);
    animate(&mut s.world, &movers, 17);
    for method in ShadingMethod::ALL {
        s.world.resource_mut::<RenderSettings>().shading_override = Some(method);
        let mut frames = Vec::new();
        for guard in [false, true] {
            s.world
                .resource_mut::<Renderer>()
                .update_settings(|s| s.inlining_guard = guard);
            assert_eq!(
                s.world.resource::<Renderer>().settings().inlining_guard,
                guard
            );
            frames.push(s.gpu_srgb8());
        }
        let lit = frames[0].chunks(4).filter(|p| p[..3] != [0, 0, 0]).count();
        assert!(
            lit > frames[0].len() / 4 / 4,
            "{method:?}: a quarter of the frame is lit"
        );
        assert!(
            frames[0] == frames[1],
            "{method:?}: the guard changed pixels"
        );
    }
}

/// The memory an object costs is its data: 3,000 objects (one mesh, ten
/// materials, rendered) add less than 12 KiB each over 300 (4.8 KiB here on
/// lavapipe, all in view: its rasteriser's bins of the drawn triangles
/// included; `phong-bench objects` 2.9 KiB at 10,000, docs/benchmarks.md, "Many
/// objects"; 18.2 KiB before objects shared one buffer, bind groups per
/// texture set and instanced draws: the bound catches that design coming
/// back, with room for allocator noise).
#[test]
fn an_object_costs_its_data_not_an_allocation_per_object() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut s = Scene::new(160, 120);
    build::cube_field_view(&mut s.world);
    let target = OffscreenTarget::new(&s.ctx, (160, 120), SRGB);
    let cube = Mesh::new(mesh::cube(0.2));
    build::cube_grid(&mut s.world, &cube, 0..300, 10);
    for _ in 0..3 {
        render_frame(&mut s, &target);
    }
    let at_300 = resident_now();
    build::cube_grid(&mut s.world, &cube, 300..3_300, 10);
    for _ in 0..3 {
        render_frame(&mut s, &target);
    }
    let per_object = resident_now().saturating_sub(at_300) as f64 / 3_000.0;
    eprintln!(
        "objects: {:.2} KiB resident per object (300 -> 3,300)",
        per_object / 1024.0
    );
    assert!(
        per_object < 12.0 * 1024.0,
        "{:.1} KiB of resident memory per object",
        per_object / 1024.0
    );
    assert_eq!(s.world.resource::<Renderer>().stats().draw_calls, 10);
}
