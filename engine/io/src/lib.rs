//! # phong_io
//!
//! Scenes from files: the engine's RON scene format and the glTF 2.0
//! loader. Both read bounded, checked input and produce `phong_core`
//! components (or a clear error naming the file and the field); neither
//! touches the GPU.

#![deny(missing_docs)]

pub mod gltf;
pub mod scene;
