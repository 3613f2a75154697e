//! The public entry point for hosts: install the engine's resources and
//! systems into the host's own `World` and `Schedule`.
//!
//! A host owns the event loop, the window and the wgpu device; it passes a
//! [`GpuContext`] in, runs its schedule each frame, then calls
//! [`Renderer::render`] with its own target view:
//!
//! ```no_run
//! use bevy_ecs::prelude::*;
//! use phong_engine::{gpu::{GpuContext, Renderer}, plugin};
//! let ctx = GpuContext::headless().unwrap(); // or the host's device and queue
//! let mut world = World::new();
//! let mut schedule = Schedule::default();
//! plugin::install(&mut world, &mut schedule, ctx, wgpu::TextureFormat::Rgba8UnormSrgb).unwrap();
//! // ... spawn cameras, meshes, materials, lights ...
//! schedule.run(&mut world);
//! // world.resource_mut::<Renderer>().render(&target_view, format, (w, h)).unwrap();
//! ```

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::SystemSet;

use phong_bake::world::check_bake_staleness;
use phong_core::components::{RenderSettings, SceneSettings};
use phong_core::gather::{
    ActiveView, GatheredLights, LightCapacity, gather_lights, update_active_view,
};
use phong_core::lightmap::{notice_static_changes, resolve_layer_weights};
use phong_core::transform::propagate_transforms;
use phong_render::gpu::{GpuContext, GpuError, Renderer, prepare_gpu};

/// The engine's systems, in order. A host may order its own systems
/// against these sets (e.g. move the camera before [`EngineSet::Transforms`]).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EngineSet {
    /// Transform propagation (a host may replace it with its own).
    Transforms,
    /// Active view and light gathering (CPU only).
    Gather,
    /// GPU uploads and the draw list.
    Prepare,
}

/// Installs the CPU side only (transforms, view, light gathering) with a
/// given light capacity: for tools and tests that need no device.
pub fn install_cpu(world: &mut World, schedule: &mut Schedule, light_capacity: u32) {
    world.insert_resource(LightCapacity(light_capacity));
    world.init_resource::<GatheredLights>();
    world.init_resource::<ActiveView>();
    if !world.contains_resource::<SceneSettings>() {
        world.init_resource::<SceneSettings>();
    }
    if !world.contains_resource::<RenderSettings>() {
        world.init_resource::<RenderSettings>();
    }
    schedule.configure_sets((EngineSet::Transforms, EngineSet::Gather, EngineSet::Prepare).chain());
    schedule.add_systems(propagate_transforms.in_set(EngineSet::Transforms));
    phong_core::lightmap::install(world);
    schedule.add_systems(
        (
            update_active_view,
            resolve_layer_weights,
            notice_static_changes,
            check_bake_staleness,
            gather_lights,
        )
            .chain()
            .in_set(EngineSet::Gather),
    );
}

/// Installs everything: the CPU side plus the [`Renderer`] for targets of
/// `color_format`, with the light capacity the device allows.
pub fn install(
    world: &mut World,
    schedule: &mut Schedule,
    ctx: GpuContext,
    color_format: wgpu::TextureFormat,
) -> Result<(), GpuError> {
    let renderer = Renderer::new(ctx.clone(), color_format)?;
    install_cpu(world, schedule, renderer.light_capacity());
    world.insert_resource(renderer);
    world.insert_resource(ctx);
    schedule.add_systems(prepare_gpu.in_set(EngineSet::Prepare));
    Ok(())
}

/// [`install`] with a device, [`install_cpu`] (unbounded light capacity)
/// without one: for command-line tools that render either on the GPU or
/// with the CPU reference.
pub fn install_gpu_or_cpu(
    world: &mut World,
    schedule: &mut Schedule,
    ctx: Option<&GpuContext>,
    color_format: wgpu::TextureFormat,
) -> Result<(), GpuError> {
    match ctx {
        Some(ctx) => install(world, schedule, ctx.clone(), color_format),
        None => {
            install_cpu(world, schedule, u32::MAX);
            Ok(())
        }
    }
}
