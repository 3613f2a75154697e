//! Several views per frame: extra views ([`ExtraView`]) recorded beside the
//! main view into one encoder, into targets of their own or viewports of
//! one, each culled against its own frustum and with its own light
//! selection. Each view of a two-view frame must equal the same view
//! rendered alone: if views shared a buffer, the writes queued for the
//! second would land before either pass runs and show in the first.

use bevy_ecs::prelude::*;
use glam::{DVec3, Vec3};
use phong_engine::components::*;
use phong_engine::gpu::{GpuError, LightCulling, OffscreenTarget, Renderer, Viewport};
use phong_engine::plugin::PhongPlugin;
use phong_tests::{SRGB, Scene, build, gpu, output_dir, save_png};

/// Lights per side of the scene; more than [`CAPACITY`], so each view
/// keeps a selection of its own.
const LIGHTS_PER_SIDE: usize = 10;
/// The light block's capacity in these tests.
const CAPACITY: u32 = 6;

/// Where the cameras stand: the main one looks at the left sphere, the
/// other at the right one (they see neither the other's sphere nor its
/// lights).
const LEFT: DVec3 = DVec3::new(-6.0, 0.0, 0.0);
const RIGHT: DVec3 = DVec3::new(6.0, 0.0, 0.0);

/// An empty scene at `size` with the light capacity of these tests and
/// every ranged light culled per cluster (so the clusters are per view
/// too).
fn scene(size: (u32, u32), msaa: u32) -> Scene {
    let ctx = gpu();
    let mut world = World::new();
    world.insert_resource(RenderSettings {
        width: size.0,
        height: size.1,
        msaa,
        ..Default::default()
    });
    world.insert_resource(SceneSettings {
        background: Vec3::new(0.05, 0.1, 0.3),
        ambient: Vec3::splat(0.02),
        ..Default::default()
    });
    let mut schedule = Schedule::default();
    PhongPlugin::new(ctx.clone(), SRGB)
        .with_light_capacity(CAPACITY)
        .build(&mut world, &mut schedule)
        .expect("install");
    world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.light_culling = LightCulling::Always);
    Scene {
        world,
        schedule,
        ctx,
        size,
    }
}

/// A floor, a sphere on each side, ranged lights of several colours round
/// each sphere.
fn props(world: &mut World) {
    build::plane(world, 40.0, 8, build::material(0.6, 0.2, 16.0));
    for (side, centre) in [(0, LEFT), (1, RIGHT)] {
        build::sphere(
            world,
            centre + DVec3::Y,
            1.0,
            build::material(0.7, 0.5, 32.0),
        );
        for k in 0..LIGHTS_PER_SIDE {
            let a = k as f64 / LIGHTS_PER_SIDE as f64 * std::f64::consts::TAU;
            let colour = Vec3::new(
                0.3 + 0.7 * ((k + side) % 3 == 0) as u32 as f32,
                0.3 + 0.7 * ((k + side) % 3 == 1) as u32 as f32,
                0.3 + 0.7 * ((k + side) % 3 == 2) as u32 as f32,
            ) * (0.3 + 0.1 * k as f32);
            build::point_light(
                world,
                centre + DVec3::new(2.0 * a.cos(), 0.6 + 0.15 * k as f64, 2.0 * a.sin()),
                Light {
                    diffuse: colour,
                    specular: colour,
                    range: Some(LightRange {
                        radius: 1.5,
                        window: RangeWindow::Smooth,
                    }),
                    ..Light::point()
                },
            );
        }
    }
}

/// A camera looking at `at` from the front, with an [`ExtraView`] of
/// `extra` pixels when given.
fn camera(world: &mut World, at: DVec3, extra: Option<(u32, u32)>) -> Entity {
    let e = build::perspective(world, at + DVec3::new(0.0, 2.5, 5.0), at + DVec3::Y, 50.0);
    if let Some((width, height)) = extra {
        world.entity_mut(e).insert(ExtraView { width, height });
    }
    e
}

/// Renders the main view alone (its own World).
fn alone(at: DVec3, size: (u32, u32), msaa: u32) -> Vec<u8> {
    let mut s = scene(size, msaa);
    props(&mut s.world);
    camera(&mut s.world, at, None);
    s.gpu_srgb8()
}

/// Pixels where `a` and `b` differ, and the largest difference.
fn differences(a: &[u8], b: &[u8]) -> (usize, u8) {
    let mut n = 0;
    let mut max = 0;
    for (p, q) in a.chunks(4).zip(b.chunks(4)) {
        let d = (0..3).map(|c| p[c].abs_diff(q[c])).max().unwrap_or(0);
        n += (d > 0) as usize;
        max = max.max(d);
    }
    (n, max)
}

/// The view of the other camera, drawn against an origin at the main
/// camera rather than its own, may differ from rendering it alone by
/// float rounding (one 8-bit code at a few pixels, where a sum of f32
/// positions rounds the other way); a view drawn with another view's data
/// differs everywhere.
fn assert_alike(name: &str, size: (u32, u32), got: &[u8], want: &[u8]) {
    let (n, max) = differences(got, want);
    let dir = output_dir(name);
    save_png(&dir.join("actual.png"), size, got);
    save_png(&dir.join("expected.png"), size, want);
    let total = (size.0 * size.1) as usize;
    assert!(
        max <= 1 && n * 200 <= total,
        "{name}: {n} of {total} pixels differ, by up to {max}/255; images in {}",
        dir.display()
    );
}

#[test]
fn two_views_in_one_encoder_equal_each_view_rendered_alone() {
    let size = (160, 120);
    let mut s = scene(size, 1);
    props(&mut s.world);
    camera(&mut s.world, LEFT, None);
    let other = camera(&mut s.world, RIGHT, Some(size));
    s.update();
    let targets = [0, 1].map(|_| OffscreenTarget::new(&s.ctx, size, SRGB));
    let mut encoder = s.ctx.device.create_command_encoder(&Default::default());
    {
        let mut r = s.world.resource_mut::<Renderer>();
        assert_eq!(r.stats().views, 2);
        r.record(&mut encoder, &targets[0].view, SRGB, size)
            .expect("main view");
        r.record_view(&mut encoder, other, &targets[1].view, SRGB, size, None)
            .expect("extra view");
    }
    s.ctx.queue.submit([encoder.finish()]);
    let [main, extra] = targets.map(|t| t.read_bytes(&s.ctx).expect("read back"));
    // Each view kept its own selection: neither sees the other's lights.
    let gathered = s.world.resource::<phong_engine::gather::GatheredLights>();
    let extra_lights = s.world.resource::<phong_engine::gather::ExtraViewLights>();
    let theirs = extra_lights.get(other).expect("extra view's lights");
    assert_eq!(gathered.lights.len(), CAPACITY as usize);
    assert_eq!(theirs.lights.len(), CAPACITY as usize);
    assert!(
        gathered
            .entities
            .iter()
            .all(|e| !theirs.entities.contains(e)),
        "the two views select disjoint lights"
    );
    // The views differ (a test of the comparison itself).
    let (n, _) = differences(&main, &extra);
    assert!(n * 4 > (size.0 * size.1) as usize, "views alike: {n}");
    let (n, max) = differences(&main, &alone(LEFT, size, 1));
    assert_eq!((n, max), (0, 0), "main view against it alone");
    assert_alike("views/extra", size, &extra, &alone(RIGHT, size, 1));
}

#[test]
fn a_viewport_view_draws_its_rectangle_only_and_clears_it_to_the_background() {
    for msaa in [1, 4] {
        let size = (160, 120);
        let mirror = Viewport {
            x: 88,
            y: 8,
            width: 64,
            height: 48,
        };
        let mut s = scene(size, msaa);
        props(&mut s.world);
        camera(&mut s.world, LEFT, None);
        let other = camera(&mut s.world, RIGHT, Some((mirror.width, mirror.height)));
        s.update();
        let target = OffscreenTarget::new(&s.ctx, size, SRGB);
        let mut encoder = s.ctx.device.create_command_encoder(&Default::default());
        {
            let mut r = s.world.resource_mut::<Renderer>();
            r.record(&mut encoder, &target.view, SRGB, size)
                .expect("main view");
            r.record_view(&mut encoder, other, &target.view, SRGB, size, Some(mirror))
                .expect("mirror");
        }
        s.ctx.queue.submit([encoder.finish()]);
        let frame = target.read_bytes(&s.ctx).expect("read back");
        // Outside the mirror: the main view, untouched.
        let main = alone(LEFT, size, msaa);
        let inside = |x: u32, y: u32| {
            (mirror.x..mirror.x + mirror.width).contains(&x)
                && (mirror.y..mirror.y + mirror.height).contains(&y)
        };
        let mut outside_diff = 0;
        let mut cut = Vec::new();
        for y in 0..size.1 {
            for x in 0..size.0 {
                let i = ((y * size.0 + x) * 4) as usize;
                if inside(x, y) {
                    cut.extend_from_slice(&frame[i..i + 4]);
                } else if frame[i..i + 3] != main[i..i + 3] {
                    outside_diff += 1;
                }
            }
        }
        assert_eq!(
            outside_diff, 0,
            "msaa {msaa}: the main view outside the mirror"
        );
        // Inside: the other camera's view at the mirror's size, alone.
        // (Its top rows are the background, its floor lit by the lights
        // culled per cluster: a cluster looked up at target pixels instead
        // of view pixels shows.)
        let want = alone(RIGHT, (mirror.width, mirror.height), msaa);
        // The background the viewport's clear draws, in the mirror.
        let background = cut
            .chunks(4)
            .filter(|p| p[..3] == want[..3] && p[2] > p[0])
            .count();
        assert!(
            background * 8 > cut.len() / 4,
            "the mirror shows the background ({background} pixels)"
        );
        assert_alike(
            &format!("views/mirror-msaa{msaa}"),
            (mirror.width, mirror.height),
            &cut,
            &want,
        );
        save_png(
            &output_dir("views/mirror").join(format!("frame-msaa{msaa}.png")),
            size,
            &frame,
        );
    }
}

#[test]
fn each_view_draws_what_its_own_frustum_holds() {
    let mut s = scene((160, 120), 1);
    props(&mut s.world);
    camera(&mut s.world, LEFT, None);
    let other = camera(&mut s.world, RIGHT, Some((80, 60)));
    s.update();
    let spheres: Vec<(Entity, f64)> = s
        .world
        .query::<(Entity, &Transform, &Mesh)>()
        .iter(&s.world)
        .filter(|(_, t, _)| t.translation.y > 0.5)
        .map(|(e, t, _)| (e, t.translation.x))
        .collect();
    assert_eq!(spheres.len(), 2);
    let left = spheres.iter().find(|s| s.1 < 0.0).unwrap().0;
    let right = spheres.iter().find(|s| s.1 > 0.0).unwrap().0;
    let r = s.world.resource::<Renderer>();
    let main: Vec<Entity> = r.draws().iter().collect();
    let theirs: Vec<Entity> = r.view_draws(other).expect("extra view").iter().collect();
    assert!(main.contains(&left) && !main.contains(&right));
    assert!(theirs.contains(&right) && !theirs.contains(&left));
    assert_eq!(r.draws().culled, 1);
    assert_eq!(r.view_draws(other).unwrap().culled, 1);
    // An idle frame writes nothing for either view.
    let before = r.stats().uploads;
    s.update();
    assert_eq!(s.world.resource::<Renderer>().stats().uploads, before);
    // The extra view gone (the camera no longer has one): its data goes.
    s.world.entity_mut(other).remove::<ExtraView>();
    s.update();
    let r = s.world.resource::<Renderer>();
    assert_eq!(r.stats().views, 1);
    assert!(r.view_draws(other).is_none());
}

#[test]
fn recording_a_view_checks_camera_viewport_and_size() {
    let size = (160, 120);
    let mut s = scene(size, 1);
    props(&mut s.world);
    let main = camera(&mut s.world, LEFT, None);
    let other = camera(&mut s.world, RIGHT, Some((80, 60)));
    let stranger = s.world.spawn(Transform::default()).id();
    s.update();
    let target = OffscreenTarget::new(&s.ctx, size, SRGB);
    let mut encoder = s.ctx.device.create_command_encoder(&Default::default());
    let mut r = s.world.resource_mut::<Renderer>();
    let mut record =
        |camera, viewport| r.record_view(&mut encoder, camera, &target.view, SRGB, size, viewport);
    assert!(matches!(
        record(stranger, None),
        Err(GpuError::UnknownView(e)) if e == stranger
    ));
    let at = |x, y, width, height| {
        Some(Viewport {
            x,
            y,
            width,
            height,
        })
    };
    assert!(matches!(
        record(other, at(100, 0, 80, 60)),
        Err(GpuError::Viewport { .. })
    ));
    assert!(matches!(
        record(other, at(0, 0, 0, 60)),
        Err(GpuError::Viewport { .. })
    ));
    // Not the size the extra view was prepared for.
    assert!(matches!(
        record(other, None),
        Err(GpuError::TargetSize {
            got: (160, 120),
            want: (80, 60)
        })
    ));
    record(other, at(80, 60, 80, 60)).expect("fits");
    record(main, None).expect("the main view by its camera");
    let message = GpuError::UnknownView(stranger).to_string();
    assert!(message.contains("ExtraView"), "{message}");
}

#[test]
fn a_split_screen_draws_each_half_as_its_view_alone_and_the_viewport_does_not_stick() {
    let half = (80, 120);
    let size = (160, 120);
    let mut s = scene(half, 1);
    props(&mut s.world);
    camera(&mut s.world, LEFT, None);
    let other = camera(&mut s.world, RIGHT, Some(half));
    s.update();
    let main_camera = s
        .world
        .resource::<phong_engine::gather::ActiveView>()
        .0
        .expect("a main view")
        .camera;
    let target = OffscreenTarget::new(&s.ctx, size, SRGB);
    let side = |x| {
        Some(Viewport {
            x,
            y: 0,
            width: half.0,
            height: half.1,
        })
    };
    let mut encoder = s.ctx.device.create_command_encoder(&Default::default());
    {
        let mut r = s.world.resource_mut::<Renderer>();
        // The main view on the right, the other on the left.
        r.record_view(
            &mut encoder,
            main_camera,
            &target.view,
            SRGB,
            size,
            side(80),
        )
        .expect("right half");
        r.record_view(&mut encoder, other, &target.view, SRGB, size, side(0))
            .expect("left half");
    }
    s.ctx.queue.submit([encoder.finish()]);
    let frame = target.read_bytes(&s.ctx).expect("read back");
    let cut = |x0: u32| -> Vec<u8> {
        (0..half.1)
            .flat_map(|y| {
                let i = ((y * size.0 + x0) * 4) as usize;
                frame[i..i + half.0 as usize * 4].to_vec()
            })
            .collect()
    };
    let (right, left) = (cut(80), cut(0));
    let main_alone = alone(LEFT, half, 1);
    assert_eq!(
        differences(&right, &main_alone),
        (0, 0),
        "the main view's half"
    );
    assert_alike("views/split-left", half, &left, &alone(RIGHT, half, 1));
    // The main view into a whole target of its own next frame: its
    // viewport's origin is gone with the viewport.
    s.update();
    let whole = OffscreenTarget::new(&s.ctx, half, SRGB);
    let mut encoder = s.ctx.device.create_command_encoder(&Default::default());
    s.world
        .resource_mut::<Renderer>()
        .record(&mut encoder, &whole.view, SRGB, half)
        .expect("whole target");
    s.ctx.queue.submit([encoder.finish()]);
    assert_eq!(
        differences(&whole.read_bytes(&s.ctx).unwrap(), &main_alone),
        (0, 0)
    );
}
