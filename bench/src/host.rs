//! The bench's host: a scene opened into a fresh World with the engine
//! installed, and one timed host frame (schedule, record and submit, the
//! wait for the queue).
//!
//! The scene comes from its RON file (`--scene`); the World and Schedule
//! go to every benchmark that drives frames: the corridor benchmarks
//! ([`crate::corridor`]), the scene scripts ([`crate::script`]) and the
//! fill quad ([`crate::fill`]).

use std::path::Path;

use anyhow::{Result, bail};
use bevy_ecs::entity::Entity;
use bevy_ecs::query::With;
use bevy_ecs::schedule::Schedule;
use bevy_ecs::world::World;
use phong_engine::components::{RenderSettings, StaticGeometry};
use phong_engine::gpu::{GpuContext, OffscreenTarget};

/// The scene spawned into a fresh World at `size` (MSAA off), the engine
/// installed (the renderer with `ctx`); the schedule has not run yet.
pub(crate) fn open(
    scene: &Path,
    ctx: Option<&GpuContext>,
    size: (u32, u32),
) -> Result<(World, Schedule, phong_engine::scene::LoadedScene)> {
    let loaded = phong_engine::scene::load_scene(scene)?;
    let mut world = World::new();
    let mut schedule = Schedule::default();
    phong_engine::plugin::install_gpu_or_cpu(
        &mut world,
        &mut schedule,
        ctx,
        wgpu::TextureFormat::Rgba8UnormSrgb,
    )?;
    loaded.spawn(&mut world);
    {
        let mut s = world.resource_mut::<RenderSettings>();
        (s.width, s.height) = size;
        s.msaa = 1;
    }
    Ok((world, schedule, loaded))
}

/// An error naming the scene when it has nothing to bake.
pub(crate) fn require_static_geometry(world: &mut World, scene: &Path) -> Result<()> {
    let statics = world
        .query_filtered::<Entity, With<StaticGeometry>>()
        .iter(world)
        .count();
    if statics == 0 {
        bail!(
            "{}: no static geometry to bake (mark objects or glTF entries `static: true`)",
            scene.display()
        );
    }
    Ok(())
}

/// One host frame, timed ([`phong_engine::frame::render_frame`]: the
/// schedule, the engine's pass into `target`, the trackers cleared, the
/// wait for the queue). Seconds.
pub(crate) fn host_frame(
    _ctx: &GpuContext,
    world: &mut World,
    schedule: &mut Schedule,
    target: &OffscreenTarget,
) -> Result<f64> {
    let t = phong_engine::frame::render_frame(
        world,
        schedule,
        &target.view,
        target.format,
        target.size,
    )?;
    Ok(t.total().as_secs_f64())
}
