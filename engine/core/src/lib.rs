//! # phong_core
//!
//! The engine's data and the rules on it, with no GPU in sight: the
//! components a host spawns, transform propagation, the view, meshes and
//! normals, colour and textures, light layers and the bake's data, the f64
//! light model that the baker and the reference both evaluate, validation,
//! and light gathering (select, order, pack) into the GPU-visible structs.
//!
//! Data comes from the host's `bevy_ecs` World; it goes to the renderer
//! (`phong_render`), the CPU reference (`phong_reference`) and the baker
//! (`phong_bake`), which all depend on this crate and on nothing above it.

#![deny(missing_docs)]

pub mod auto_shading;
pub mod components;
pub mod files;
pub mod gather;
pub mod gpu_data;
pub mod light_model;
pub mod lightmap;
pub mod mesh;
pub mod pick;
pub mod texture;
pub mod transform;
pub mod validate;
pub mod view;
