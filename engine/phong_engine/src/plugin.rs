//! The public entry point for hosts: [`PhongPlugin`] installs the engine's
//! resources and systems into the host's own `World` and `Schedule`.
//!
//! A host owns the event loop, the window and the wgpu device; it lends the
//! engine a [`GpuContext`] (its device and queue), runs its schedule each
//! frame, then records the engine's pass into its own command encoder
//! ([`Renderer::record`]) and submits:
//!
//! ```no_run
//! use bevy_ecs::prelude::*;
//! use phong_engine::prelude::*;
//! # fn host_device() -> GpuContext { GpuContext::headless().unwrap() }
//! let ctx = host_device(); // GpuContext::new(device, queue, adapter_info)
//! let format = wgpu::TextureFormat::Rgba8UnormSrgb;
//! let mut world = World::new();
//! let mut schedule = Schedule::default();
//! PhongPlugin::new(ctx.clone(), format).build(&mut world, &mut schedule).unwrap();
//! // ... spawn a camera, meshes with materials, lights ...
//! schedule.run(&mut world);
//! let target = OffscreenTarget::new(&ctx, (320, 240), format);
//! let mut encoder = ctx.device.create_command_encoder(&Default::default());
//! world
//!     .resource_mut::<Renderer>()
//!     .record(&mut encoder, &target.view, format, (320, 240))
//!     .unwrap();
//! // ... the host's own passes (a HUD) into the same encoder ...
//! ctx.queue.submit([encoder.finish()]);
//! ```
//!
//! # The contract
//! - **Resources.** The plugin inserts [`LightCapacity`], [`GatheredLights`],
//!   [`ActiveView`], the layer-weight and bake-staleness resources, and
//!   [`SceneSettings`] and [`RenderSettings`] unless the host inserted its
//!   own; with a device, also the [`Renderer`] and the [`GpuContext`]. All
//!   state lives in the World: two Worlds with the plugin share nothing.
//! - **Systems**, in [`EngineSet`]s chained in this order:
//!   [`EngineSet::Transforms`] (change-detected transform propagation,
//!   counted in [`PropagationStats`], unless
//!   [`PhongPlugin::without_transform_propagation`]: the host then runs its
//!   own there), [`EngineSet::Gather`] (active view, the automatic shading
//!   choice when the host inserted an
//!   [`AutoShading`](phong_core::auto_shading::AutoShading), layer weights,
//!   bake staleness, light gathering; CPU only) and [`EngineSet::Prepare`] (GPU
//!   uploads and the draw list). A host orders its own systems against
//!   these sets, e.g. moving the camera `.before(EngineSet::Transforms)`.
//! - **Light capacity**: what the device's uniform binding holds (a
//!   downlevel 16 KiB binding holds fewer lights than a desktop GPU's
//!   64 KiB), or less with [`PhongPlugin::with_light_capacity`]. A scene
//!   with more lights keeps the most important ones for the view (and warns
//!   once); their ambient still counts.
//! - **Rendering** records into the host's encoder and target view; the host
//!   submits. Errors of preparation and of the engine's own GPU object
//!   creation come back from [`Renderer::record`] typed; errors wgpu finds
//!   in the recorded commands reach the host when it finishes and submits
//!   the encoder (its error scope, else its uncaptured-error handler). The
//!   engine owns its depth buffer. [`Renderer::render`] records into an
//!   encoder of its own and submits it, for hosts with nothing else to draw.
//! - **Views.** The main view is the first active camera (lowest entity
//!   id) without an [`ExtraView`](phong_core::components::ExtraView), at [`RenderSettings`]' size; every active
//!   camera with an [`ExtraView`](phong_core::components::ExtraView) is a view of its own at that size (a
//!   rear-view mirror, a split screen), with its own light block, light
//!   selection and frustum-culled draw list ([`ExtraViews`],
//!   [`ExtraViewLights`]). Object data, meshes, textures and pipelines are
//!   shared by every view. The host records each view once per frame with
//!   [`Renderer::record_view`] (the main view also with
//!   [`Renderer::record`]), into a target of its own or a
//!   [`phong_render::Viewport`] of one, into one encoder.

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::SystemSet;

use phong_bake::world::check_bake_staleness;
use phong_core::components::{RenderSettings, SceneSettings};
use phong_core::gather::{
    ActiveView, ExtraViewLights, ExtraViews, GatheredLights, LightCapacity, gather_lights,
    update_active_view,
};
use phong_core::lightmap::{notice_static_changes, resolve_layer_weights};
use phong_core::transform::{PropagationStats, propagate_transforms};
use phong_render::{GpuContext, GpuError, Renderer, prepare_gpu};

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

/// The engine as a plugin: what to install into a host's World and
/// Schedule ([`PhongPlugin::build`]).
#[derive(Clone, Debug)]
pub struct PhongPlugin {
    /// The host's device and queue; `None` installs the CPU side only (for
    /// tools that render with the CPU reference or bake).
    pub gpu: Option<GpuContext>,
    /// The colour format of the targets the host renders into (pipelines
    /// are built for it as objects appear; another format at render time
    /// builds its pipelines then).
    pub color_format: wgpu::TextureFormat,
    /// At most this many lights in the light buffer; `None`: what the
    /// device's uniform binding holds (unbounded without a device).
    pub light_capacity: Option<u32>,
    /// Install the engine's transform propagation (default). A host with
    /// its own sets this to false and runs its propagation in
    /// [`EngineSet::Transforms`].
    pub transform_propagation: bool,
}

impl PhongPlugin {
    /// The plugin on the host's device, for targets of `color_format`.
    pub fn new(gpu: GpuContext, color_format: wgpu::TextureFormat) -> Self {
        Self {
            gpu: Some(gpu),
            color_format,
            light_capacity: None,
            transform_propagation: true,
        }
    }

    /// The CPU side only: transforms, the view, light gathering and the
    /// bake's resources, no renderer.
    pub fn cpu_only() -> Self {
        Self {
            gpu: None,
            color_format: wgpu::TextureFormat::Rgba8UnormSrgb,
            light_capacity: None,
            transform_propagation: true,
        }
    }

    /// At most `capacity` lights in the light buffer (never more than the
    /// device holds).
    pub fn with_light_capacity(mut self, capacity: u32) -> Self {
        self.light_capacity = Some(capacity);
        self
    }

    /// Leaves transform propagation to the host.
    pub fn without_transform_propagation(mut self) -> Self {
        self.transform_propagation = false;
        self
    }

    /// Installs the resources and systems into `world` and `schedule`.
    /// Fails only when the renderer cannot be created on the device.
    pub fn build(self, world: &mut World, schedule: &mut Schedule) -> Result<(), GpuError> {
        let renderer = match &self.gpu {
            Some(ctx) => Some(Renderer::with_capacity(
                ctx.clone(),
                self.color_format,
                self.light_capacity,
            )?),
            None => None,
        };
        let capacity = renderer.as_ref().map_or(
            self.light_capacity.unwrap_or(u32::MAX),
            Renderer::light_capacity,
        );
        world.insert_resource(LightCapacity(capacity));
        world.init_resource::<GatheredLights>();
        world.init_resource::<ActiveView>();
        world.init_resource::<ExtraViews>();
        world.init_resource::<ExtraViewLights>();
        if !world.contains_resource::<SceneSettings>() {
            world.init_resource::<SceneSettings>();
        }
        if !world.contains_resource::<RenderSettings>() {
            world.init_resource::<RenderSettings>();
        }
        schedule
            .configure_sets((EngineSet::Transforms, EngineSet::Gather, EngineSet::Prepare).chain());
        if self.transform_propagation {
            world.init_resource::<PropagationStats>();
            schedule.add_systems(propagate_transforms.in_set(EngineSet::Transforms));
        }
        phong_core::lightmap::install(world);
        schedule.add_systems(
            (
                update_active_view,
                phong_core::auto_shading::choose_shading,
                resolve_layer_weights,
                notice_static_changes,
                check_bake_staleness,
                gather_lights,
            )
                .chain()
                .in_set(EngineSet::Gather),
        );
        if let (Some(renderer), Some(ctx)) = (renderer, self.gpu) {
            world.insert_resource(renderer);
            world.insert_resource(ctx);
            schedule.add_systems(prepare_gpu.in_set(EngineSet::Prepare));
        }
        Ok(())
    }
}

/// Installs the CPU side only with a given light capacity: for tools and
/// tests that need no device (`PhongPlugin::cpu_only()` with a capacity).
pub fn install_cpu(world: &mut World, schedule: &mut Schedule, light_capacity: u32) {
    PhongPlugin::cpu_only()
        .with_light_capacity(light_capacity)
        .build(world, schedule)
        .expect("no device, nothing can fail");
}

/// Installs everything on `ctx` for targets of `color_format`:
/// `PhongPlugin::new(ctx, color_format).build(world, schedule)`.
pub fn install(
    world: &mut World,
    schedule: &mut Schedule,
    ctx: GpuContext,
    color_format: wgpu::TextureFormat,
) -> Result<(), GpuError> {
    PhongPlugin::new(ctx, color_format).build(world, schedule)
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
