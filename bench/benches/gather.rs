//! Light gathering cost: 16, 256 and 10,000 lights, every light changed
//! versus nothing changed. Reported per light (criterion throughput =
//! elements). Run: `cargo bench -p phong_bench --bench gather`.
//! "all changed" includes marking every light changed (one write per light).

use bevy_ecs::prelude::*;
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::{DVec3, Vec3};
use phong_engine::components::{Attenuation, Camera, Light, LightRange, RangeWindow, Transform};
use phong_engine::gather::{GatheredLights, gather_lights};

fn scene(n: usize, capacity: u32) -> (World, Schedule) {
    let mut world = World::new();
    let mut schedule = Schedule::default();
    phong_engine::plugin::install_cpu(&mut world, &mut schedule, capacity);
    world.spawn((
        Camera::perspective(60f64.to_radians(), 0.1, 200.0),
        Transform::from_translation(DVec3::new(0.0, 2.0, 10.0)).looking_at(DVec3::ZERO, DVec3::Y),
    ));
    for i in 0..n {
        let x = (i % 100) as f64 - 50.0;
        let z = -((i / 100) as f64);
        let mut l = Light::point();
        l.diffuse = Vec3::splat(0.5 + (i % 7) as f32 * 0.1);
        l.attenuation = Attenuation::INVERSE_SQUARE;
        if i % 2 == 0 {
            l.range = Some(LightRange {
                radius: 8.0,
                window: RangeWindow::Smooth,
            });
        }
        world.spawn((l, Transform::from_translation(DVec3::new(x, 1.0, z))));
    }
    schedule.run(&mut world);
    // Measure the gathering system alone (transform propagation and the
    // GPU upload are not part of it).
    let mut gather = Schedule::default();
    gather.add_systems(gather_lights);
    gather.run(&mut world);
    (world, gather)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("gather_lights");
    for &n in &[16usize, 256, 10_000] {
        group.throughput(Throughput::Elements(n as u64));
        // Capacity large enough for all: the rebuild without selection.
        let (mut world, mut schedule) = scene(n, n as u32);
        let mut lights = world.query::<&mut Light>();
        group.bench_with_input(BenchmarkId::new("all_changed", n), &n, |b, _| {
            b.iter(|| {
                for mut l in lights.iter_mut(&mut world) {
                    l.set_changed();
                }
                schedule.run(&mut world);
            })
        });
        let version = world.resource::<GatheredLights>().version;
        group.bench_with_input(BenchmarkId::new("none_changed", n), &n, |b, _| {
            b.iter(|| schedule.run(&mut world))
        });
        assert_eq!(
            world.resource::<GatheredLights>().version,
            version,
            "nothing changed must not repack"
        );
    }
    // 10,000 lights into a 682-light UBO (lavapipe's 64 KiB binding): the
    // rebuild including importance selection.
    let (mut world, mut schedule) = scene(10_000, 682);
    group.throughput(Throughput::Elements(10_000));
    let mut lights = world.query::<&mut Light>();
    group.bench_function("all_changed_over_capacity/10000", |b| {
        b.iter(|| {
            for mut l in lights.iter_mut(&mut world) {
                l.set_changed();
            }
            schedule.run(&mut world);
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
