//! [`SceneError`]: why a scene file could not be loaded.
//!
//! The errors are made where a value is read: the entry points of
//! `scene` make the read and parse errors, `check::At` the invalid-value
//! ones (file, item, field path, value, reason) and `build` those of
//! textures, glTF files and meshes. They go to the caller of `load_scene`,
//! every message starting with the scene file's path.

use thiserror::Error;

use crate::gltf::GltfError;
use phong_core::mesh::MeshError;
use phong_core::texture::TextureError;

/// Why a scene file could not be loaded. Every message starts with the scene
/// file's path.
#[derive(Debug, Error)]
pub enum SceneError {
    /// The scene file could not be read.
    #[error("{file}: cannot read scene file: {source}")]
    Io {
        /// The scene file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid RON for the scene format (syntax, unknown or
    /// missing field, wrong type).
    #[error("{file}:{line}:{column}: {message}")]
    Parse {
        /// The scene file.
        file: String,
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{file}: {item}: {field} = {value}: {reason}")]
    Invalid {
        /// The scene file.
        file: String,
        /// The item holding the value: `camera`, `settings`, `render`,
        /// `material "name"`, `object "name"` or `light "name"`.
        item: String,
        /// Field path inside the item, e.g. `attenuation.kc`.
        field: String,
        /// The offending value as written.
        value: String,
        /// What is required.
        reason: String,
    },
    /// A material's texture could not be read or decoded.
    #[error("{file}: material \"{material}\": {field}.path = \"{path}\": {source}")]
    Texture {
        /// The scene file.
        file: String,
        /// The material name.
        material: String,
        /// The slot: `diffuse_map`, `specular_map`, `emission_map` or
        /// `ambient_map`.
        field: &'static str,
        /// The texture path as written in the scene file.
        path: String,
        /// The decoder's error (names the resolved path).
        source: Box<TextureError>,
    },
    /// A referenced glTF file could not be loaded.
    #[error("{file}: {item}: path = \"{path}\": {source}")]
    Gltf {
        /// The scene file.
        file: String,
        /// The entry: `gltf "path"` (or `gltf #N` when the path is empty).
        item: String,
        /// The glTF path as written in the scene file.
        path: String,
        /// The importer's error (names the resolved path).
        source: Box<GltfError>,
    },
    /// A generated mesh failed validation.
    #[error("{file}: object \"{object}\": mesh: {source}")]
    Mesh {
        /// The scene file.
        file: String,
        /// The object name.
        object: String,
        /// What is wrong with the mesh.
        source: MeshError,
    },
}
