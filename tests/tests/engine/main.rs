//! The engine's integration tests, one binary with a module per area: each
//! renders real frames on the GPU (lavapipe in CI) or loads real files, and
//! holds them against the CPU reference or a closed form.
//!
//! The soak tests are a binary of their own (`tests/tests/soak.rs`): they
//! measure the process's resident memory, which tests running beside them
//! in one process would disturb.

mod auto_shading;
mod batching;
mod change_detection;
mod culling;
mod gltf_broken;
mod gltf_models;
mod light_types;
mod lightmaps;
mod materials;
mod plugin;
mod scenes;
mod setup;
mod shaders;
mod shading_methods;
mod stability;
mod terms;
mod transparency_depth;
mod validation;
mod views;
