//! What the glTF tests share: the Khronos sample models, a one-triangle
//! document to edit, and loading it from memory.
//!
//! Used by the `tests` module of each step's file (`load`, `meshes`,
//! `materials`, `nodes`, ...); compiled only for tests.

use std::path::Path;

use base64::Engine as _;
use bevy_ecs::prelude::*;
use serde_json::{Value, json};

use phong_core::components::PhongMaterial;

use super::{GltfError, GltfScene, load_gltf, load_gltf_slice};

/// The Khronos sample models (`phong_gltf_samples`: found by the build
/// script; the tests that read them are ignored without them).
pub(super) fn samples() -> phong_gltf_samples::Samples {
    phong_gltf_samples::Samples::at(env!("PHONG_GLTF_SAMPLES_DIR"))
}

pub(super) fn sample(model: &str, variant: &str, file: &str) -> GltfScene {
    let p = samples().model(model).join(variant).join(file);
    load_gltf(&p).unwrap_or_else(|e| panic!("{e}"))
}

pub(super) fn material_of(scene: &GltfScene, index: usize) -> &PhongMaterial {
    scene
        .nodes
        .iter()
        .flat_map(|n| &n.primitives)
        .find(|p| p.material_index == Some(index))
        .map(|p| &p.material)
        .unwrap_or_else(|| panic!("no primitive uses material {index}"))
}

/// A one-triangle document: positions (f32 vec3) and u16 indices in a
/// base64 data URI, one node with the mesh.
pub(super) fn triangle_doc() -> Value {
    let mut bin = Vec::new();
    for p in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    for i in [0u16, 1, 2, 0] {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    );
    json!({
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": bin.len(), "uri": uri}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 6}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
             "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}
        ],
        "meshes": [{"name": "tri", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "nodes": [{"name": "n", "mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0
    })
}

pub(super) const FILE: &str = "virtual/test.gltf";

pub(super) fn load_value(v: &Value) -> Result<GltfScene, GltfError> {
    load_gltf_slice(v.to_string().as_bytes(), Path::new(FILE))
}

pub(super) fn load_err(v: &Value) -> String {
    let e = load_value(v).expect_err("load should fail").to_string();
    assert!(
        e.starts_with(FILE),
        "error does not start with the file: {e}"
    );
    e
}

pub(super) fn propagate(world: &mut World) {
    let mut schedule = Schedule::default();
    schedule.add_systems(phong_core::transform::propagate_transforms);
    schedule.run(world);
}
