//! The loader's state and the checks every loading step shares.
//!
//! A `Loader` is made by `load` for one file: it holds the parsed document,
//! the buffers (`buffers`) and caches of decoded images (`textures`), built
//! meshes (`meshes`) and mapped materials (`materials`), so that nodes
//! instancing the same mesh or material share one copy. Its methods live
//! with the step they serve; here are the shared ones: located errors
//! (`invalid`), colour and `[0, 1]` checks, and how names and lists are
//! quoted in messages.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

use glam::Vec3;

use phong_core::components::{MeshData, PhongMaterial, TextureData};

use super::{GltfError, GltfLoadOptions};

/// The state of one file's load (see the module doc).
pub(super) struct Loader<'a> {
    pub(super) file: String,
    pub(super) dir: PathBuf,
    pub(super) doc: &'a gltf::Document,
    pub(super) buffers: Vec<Vec<u8>>,
    pub(super) images: HashMap<usize, Arc<TextureData>>,
    pub(super) meshes: HashMap<(usize, usize), Arc<MeshData>>,
    pub(super) materials: HashMap<usize, PhongMaterial>,
    pub(super) options: GltfLoadOptions,
}

pub(super) fn quoted(name: Option<&str>) -> String {
    name.map(|n| format!(" \"{n}\"")).unwrap_or_default()
}

pub(super) fn list(v: &[f32]) -> String {
    let items: Vec<String> = v.iter().map(|x| x.to_string()).collect();
    format!("[{}]", items.join(", "))
}

impl<'a> Loader<'a> {
    pub(super) fn invalid(&self, at: impl Into<String>, message: impl Into<String>) -> GltfError {
        GltfError::Invalid {
            file: self.file.clone(),
            at: at.into(),
            message: message.into(),
        }
    }

    pub(super) fn colour3(&self, at: &str, v: [f32; 3]) -> Result<Vec3, GltfError> {
        if v.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return Err(self.invalid(at, format!("{} must be finite and >= 0", list(&v))));
        }
        Ok(Vec3::from(v))
    }

    pub(super) fn unit(&self, at: &str, v: f32) -> Result<f32, GltfError> {
        if !(0.0..=1.0).contains(&v) {
            return Err(self.invalid(at, format!("{v} must be in [0, 1]")));
        }
        Ok(v)
    }
}
