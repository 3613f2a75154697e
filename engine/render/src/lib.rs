//! # phong_render
//!
//! The wgpu side of the engine: the context and its counting uploader,
//! shader composition and permutation keys, the GPU copies of meshes,
//! textures, objects, lightmaps and lights, the pipelines and the forward
//! pass, and offscreen targets with read-back.
//!
//! Data comes from the World as `phong_core` components and resources
//! (gathered lights, the active view, lightmaps); it goes to the host's
//! command encoder and target view.

pub mod driver;
pub mod gpu;
pub mod shader;
