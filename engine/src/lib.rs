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

pub mod bake;
pub mod compare;
pub mod components;
pub mod corridor;
pub mod driver;
pub mod files;
pub mod gather;
pub mod gltf;
pub mod gpu;
pub mod lightmap;
pub mod memory;
pub mod mesh;
pub mod plugin;
pub mod reference;
pub mod scene;
pub mod shader;
pub mod texture;
pub mod transform;
pub mod view;
