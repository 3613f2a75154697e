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
//! and the engine's crates re-exported under one name.

pub use phong_bake as bake;
pub use phong_core::{
    components, files, gather, light_model, lightmap, mesh, texture, transform, view,
};
pub use phong_io::{gltf, scene};
pub use phong_reference as reference;
pub use phong_render::{driver, gpu, shader};

pub mod plugin;
