//! The plugin as a host sees it: the host's own device (a downlevel one
//! included), the host's encoder shared with a pass of its own, Worlds that
//! share nothing, and a host's own transform propagation.

use bevy_ecs::prelude::*;
use glam::{DVec3, Vec3};
use phong_engine::gather::{
    LIGHT_HEADER_SIZE, LIGHT_STRIDE, LightCapacity, capacity_for_binding_size,
};
use phong_engine::plugin::{EngineSet, PhongPlugin};
use phong_engine::prelude::*;
use phong_tests::{build, gpu};
use phong_tools::overlay::Overlay;

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const SIZE: (u32, u32) = (128, 96);

/// A host's World: the plugin on `ctx`, a sphere on a floor, one light.
fn host_world(ctx: &GpuContext, light_colour: Vec3) -> (World, Schedule) {
    let mut world = World::new();
    world.insert_resource(RenderSettings {
        width: SIZE.0,
        height: SIZE.1,
        ..Default::default()
    });
    let mut schedule = Schedule::default();
    PhongPlugin::new(ctx.clone(), FORMAT)
        .build(&mut world, &mut schedule)
        .expect("plugin");
    build::perspective(
        &mut world,
        DVec3::new(0.0, 2.0, 4.0),
        DVec3::new(0.0, 0.4, 0.0),
        50.0,
    );
    build::plane(&mut world, 6.0, 2, build::material(0.8, 0.2, 8.0));
    build::sphere(
        &mut world,
        DVec3::new(0.0, 0.6, 0.0),
        0.6,
        build::material(0.7, 0.5, 32.0),
    );
    let mut l = Light::point();
    l.diffuse = light_colour;
    l.specular = light_colour;
    build::point_light(&mut world, DVec3::new(1.0, 2.5, 1.5), l);
    (world, schedule)
}

/// Runs the schedule, records the engine's pass (and `after`, the host's
/// own) into one encoder, submits once, reads the frame back.
fn frame(
    ctx: &GpuContext,
    world: &mut World,
    schedule: &mut Schedule,
    after: impl FnOnce(&mut wgpu::CommandEncoder, &wgpu::TextureView),
) -> Vec<u8> {
    schedule.run(world);
    let target = OffscreenTarget::new(ctx, SIZE, FORMAT);
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    world
        .resource_mut::<Renderer>()
        .record(&mut encoder, &target.view, FORMAT, SIZE)
        .expect("record");
    after(&mut encoder, &target.view);
    ctx.queue.submit([encoder.finish()]);
    target.read_bytes(ctx).expect("read back")
}

#[test]
fn the_engine_and_a_host_pass_share_one_encoder() {
    let ctx = gpu();
    let (mut world, mut schedule) = host_world(&ctx, Vec3::ONE);
    let engine_only = frame(&ctx, &mut world, &mut schedule, |_, _| {});
    // The same frame with the host's HUD bar recorded after the engine's
    // pass, in the same encoder.
    let overlay = Overlay::new(&ctx.device, FORMAT);
    let bar = [8, 80, 120, 92];
    let with_hud = frame(&ctx, &mut world, &mut schedule, |encoder, view| {
        overlay.record(
            &ctx.device,
            encoder,
            view,
            SIZE,
            &[bar],
            [1.0, 0.0, 1.0, 1.0],
        );
    });
    let mut lit = 0;
    for y in 0..SIZE.1 {
        for x in 0..SIZE.0 {
            let i = ((y * SIZE.0 + x) * 4) as usize;
            let inside = x >= bar[0] && x < bar[2] && y >= bar[1] && y < bar[3];
            if inside {
                assert_eq!(
                    &with_hud[i..i + 4],
                    &[255, 0, 255, 255],
                    "HUD pixel ({x}, {y})"
                );
            } else {
                assert_eq!(
                    &with_hud[i..i + 4],
                    &engine_only[i..i + 4],
                    "engine pixel ({x}, {y})"
                );
                lit += (engine_only[i] > 40) as usize;
            }
        }
    }
    assert!(
        lit > 1000,
        "the engine drew the lit scene ({lit} lit pixels)"
    );
}

#[test]
fn two_worlds_with_the_plugin_share_no_state() {
    let ctx = gpu();
    let (mut red, mut red_schedule) = host_world(&ctx, Vec3::new(1.0, 0.0, 0.0));
    let (mut green, mut green_schedule) = host_world(&ctx, Vec3::new(0.0, 1.0, 0.0));
    let r1 = frame(&ctx, &mut red, &mut red_schedule, |_, _| {});
    let g1 = frame(&ctx, &mut green, &mut green_schedule, |_, _| {});
    // Changing one World leaves the other's frame and uploads as they were.
    let writes = red.resource::<Renderer>().stats().uploads;
    let mut q = green.query::<&mut Light>();
    for mut l in q.iter_mut(&mut green) {
        l.diffuse = Vec3::new(0.0, 0.0, 1.0);
    }
    let b1 = frame(&ctx, &mut green, &mut green_schedule, |_, _| {});
    let r2 = frame(&ctx, &mut red, &mut red_schedule, |_, _| {});
    assert_eq!(r1, r2, "the red World's frame is its own");
    assert_eq!(red.resource::<Renderer>().stats().uploads, writes);
    assert_ne!(g1, b1);
    let channel_sum = |f: &[u8], c: usize| f.chunks(4).map(|p| p[c] as u64).sum::<u64>();
    assert!(channel_sum(&r1, 0) > 4 * channel_sum(&r1, 1), "red lit red");
    assert!(
        channel_sum(&g1, 1) > 4 * channel_sum(&g1, 0),
        "green lit green"
    );
    assert!(channel_sum(&b1, 2) > 4 * channel_sum(&b1, 1), "then blue");
}

/// A device a host created with WebGL2-class limits: a 16 KiB uniform
/// binding.
fn downlevel_device() -> GpuContext {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY),
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapter = pollster::block_on(instance.request_adapter(&Default::default()))
        .expect("an adapter (without a GPU, install Mesa's lavapipe: bash scripts/setup.sh)");
    let limits = wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits());
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("downlevel host"),
        required_limits: limits,
        ..Default::default()
    }))
    .expect("a downlevel device");
    GpuContext::new(device, queue, adapter.get_info())
}

#[test]
fn a_downlevel_device_gets_the_capacity_that_fits_and_keeps_the_most_important_lights() {
    let ctx = downlevel_device();
    let binding = ctx.device.limits().max_uniform_buffer_binding_size;
    assert_eq!(binding, 16 << 10);
    let capacity = capacity_for_binding_size(binding);
    assert!(LIGHT_HEADER_SIZE + capacity as usize * LIGHT_STRIDE <= 16 << 10);
    let (mut world, mut schedule) = host_world(&ctx, Vec3::ONE);
    assert_eq!(world.resource::<Renderer>().light_capacity(), capacity);
    assert_eq!(world.resource::<LightCapacity>().0, capacity);
    // More lights than fit: a bright ring close to the sphere (the
    // important ones) and dim far-away ones.
    let extra = 8;
    let mut spawned = Vec::new();
    for i in 0..capacity as usize + extra - 1 {
        let near = i < capacity as usize - 1;
        let a = i as f64 * 0.7;
        let (radius, power) = if near { (2.0, 0.5) } else { (40.0, 0.05) };
        let mut l = Light::point();
        l.diffuse = Vec3::splat(power);
        let at = DVec3::new(radius * a.cos(), 1.5, radius * a.sin());
        spawned.push((build::point_light(&mut world, at, l), near));
    }
    let frame = frame(&ctx, &mut world, &mut schedule, |_, _| {});
    let gathered = world.resource::<GatheredLights>();
    assert_eq!(gathered.lights.len(), capacity as usize);
    assert_eq!(gathered.dropped, extra);
    for (e, near) in spawned {
        if near {
            assert!(gathered.entities.contains(&e), "a near light was dropped");
        }
    }
    assert!(frame.chunks(4).any(|p| p[0] > 40), "the frame is lit");
}

#[test]
fn a_host_may_run_its_own_transform_propagation() {
    #[derive(Resource, Default)]
    struct Propagated(u32);
    type RootsChanged = (Changed<Transform>, Without<bevy_ecs::hierarchy::ChildOf>);
    // The host's propagation: roots only (a host that has no hierarchy),
    // counting its runs.
    fn host_propagation(
        mut count: ResMut<Propagated>,
        mut q: Query<(&Transform, &mut GlobalTransform), RootsChanged>,
    ) {
        count.0 += 1;
        for (t, mut g) in &mut q {
            *g = GlobalTransform(t.to_affine());
        }
    }
    let mut world = World::new();
    world.init_resource::<Propagated>();
    let mut schedule = Schedule::default();
    PhongPlugin::cpu_only()
        .without_transform_propagation()
        .build(&mut world, &mut schedule)
        .unwrap();
    schedule.add_systems(host_propagation.in_set(EngineSet::Transforms));
    let e = world
        .spawn((
            Transform::from_translation(DVec3::new(1.0, 2.0, 3.0)),
            GlobalTransform::default(),
        ))
        .id();
    let child = world
        .spawn((
            Transform::from_translation(DVec3::new(0.0, 1.0, 0.0)),
            GlobalTransform::default(),
            bevy_ecs::hierarchy::ChildOf(e),
        ))
        .id();
    schedule.run(&mut world);
    assert_eq!(world.resource::<Propagated>().0, 1);
    let g = world.get::<GlobalTransform>(e).unwrap();
    assert_eq!(g.translation(), DVec3::new(1.0, 2.0, 3.0));
    // The engine's propagation did not run: it would have placed the child
    // at (1, 3, 3); the host's leaves it where it was spawned.
    let g = world.get::<GlobalTransform>(child).unwrap();
    assert_eq!(g.translation(), DVec3::ZERO);
}

#[test]
fn the_forward_pass_is_timed_where_the_device_has_timestamps_and_only_there() {
    let ctx = gpu();
    let (mut world, mut schedule) = host_world(&ctx, Vec3::ONE);
    let untimed = frame(&ctx, &mut world, &mut schedule, |_, _| {});
    assert_eq!(world.resource_mut::<Renderer>().read_gpu_time_ms(), None);
    let has = ctx
        .device
        .features()
        .contains(wgpu::Features::TIMESTAMP_QUERY);
    // lavapipe has timestamp queries, and the headless device asks for them.
    if ctx.adapter_info.name.contains("llvmpipe") {
        assert!(has, "the headless device on lavapipe has no timestamps");
    }
    assert_eq!(world.resource_mut::<Renderer>().set_gpu_timing(true), has);
    let timed = frame(&ctx, &mut world, &mut schedule, |_, _| {});
    assert_eq!(timed, untimed, "timing changes the frame");
    let ms = world.resource_mut::<Renderer>().read_gpu_time_ms();
    if has {
        let ms = ms.expect("a time for the recorded pass");
        assert!(ms.is_finite() && ms > 0.0 && ms < 60_000.0, "{ms} ms");
        eprintln!("forward pass GPU time at {SIZE:?}: {ms:.3} ms");
    } else {
        assert_eq!(ms, None);
    }
    // Read once per recorded pass; off again, nothing.
    assert_eq!(world.resource_mut::<Renderer>().read_gpu_time_ms(), None);
    assert!(!world.resource_mut::<Renderer>().set_gpu_timing(false));
    frame(&ctx, &mut world, &mut schedule, |_, _| {});
    assert_eq!(world.resource_mut::<Renderer>().read_gpu_time_ms(), None);
    // A host's device without the feature: no timer, frames as before.
    let plain = downlevel_device();
    let (mut world, mut schedule) = host_world(&plain, Vec3::ONE);
    assert!(!world.resource_mut::<Renderer>().set_gpu_timing(true));
    frame(&plain, &mut world, &mut schedule, |_, _| {});
    assert_eq!(world.resource_mut::<Renderer>().read_gpu_time_ms(), None);
}
