//! # phong_engine
//!
//! An ECS lighting subsystem implementing the Phong lighting model of
//! `docs/lighting-model.md`: plain components in a `bevy_ecs` World, a
//! system that gathers lights into one uniform buffer, a wgpu forward pass
//! that shades every fragment with multitextured Phong, and an f64 CPU
//! reference renderer that computes the same function for tests.
//!
//! The engine is a library: it never owns the event loop, the window or the
//! wgpu device. A host passes in its `Device`, `Queue` and a target view and
//! installs the engine's systems into its own `World` and `Schedule`
//! (see [`plugin`]).
//!
//! This crate is the facade hosts depend on: the [`plugin`], a [`prelude`],
//! and the engine's crates re-exported under one name. The crates, each
//! with one job and one-way dependencies (`docs/architecture.md`):
//!
//! | module here | crate | job |
//! |---|---|---|
//! | [`auto_shading`], [`components`], [`transform`], [`view`], [`mesh`], [`texture`], [`files`], [`gather`], [`gpu_data`], [`light_model`], [`lightmap`], [`validate`] | `phong_core` | the data and its rules, no GPU |
//! | [`gpu`] (with [`shader`], [`driver`]) | `phong_render` | wgpu: uploads, managers, pipelines, the forward pass |
//! | [`reference`](mod@reference) | `phong_reference` | the f64 CPU renderer |
//! | [`scene`], [`gltf`] | `phong_io` | the RON scene format and glTF, producing components |
//! | [`bake`] | `phong_bake` | lightmap UVs, BVH, baker, cache |
//!
//! ```no_run
//! use bevy_ecs::prelude::*;
//! use phong_engine::prelude::*;
//! let ctx = GpuContext::headless()?; // a host passes its own device and queue
//! let mut world = World::new();
//! let mut schedule = Schedule::default();
//! PhongPlugin::new(ctx, wgpu::TextureFormat::Rgba8UnormSrgb).build(&mut world, &mut schedule)?;
//! let scene = load_scene(std::path::Path::new("assets/scenes/showcase.ron"))?;
//! scene.spawn(&mut world);
//! schedule.run(&mut world);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![deny(missing_docs)]

pub use phong_bake as bake;
pub use phong_core::{
    auto_shading, components, files, gather, gpu_data, light_model, lightmap, mesh, pick, texture,
    transform, validate, view,
};
pub use phong_io::{gltf, scene};
pub use phong_reference as reference;
pub use phong_render as gpu;
pub use phong_render::{driver, shader};

pub mod frame;
pub mod plugin;

/// What a host needs in scope: the plugin and its system sets, the
/// components, the renderer and its context, the loaders and the bake.
pub mod prelude {
    pub use crate::frame::{FrameTimes, render_frame};
    pub use crate::plugin::{EngineSet, PhongPlugin};
    pub use phong_bake::world::{BakeReport, bake_world, bake_world_now};
    pub use phong_core::components::*;
    pub use phong_core::gather::{GatheredLights, LightCutoff, LightSwitching};
    pub use phong_core::lightmap::{BakeSettings, LayerWeight, LightClock, LightLayers, Lightmaps};
    pub use phong_io::gltf::{GltfLoadOptions, SpawnOptions, load_gltf};
    pub use phong_io::scene::{LoadedScene, load_scene};
    pub use phong_reference::{ReferenceImage, render_reference};
    pub use phong_render::{GpuContext, GpuError, OffscreenTarget, Renderer, Viewport};
}
