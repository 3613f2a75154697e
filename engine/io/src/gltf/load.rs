//! The entry points: a `.gltf` or `.glb` file ([`load_gltf`],
//! [`load_gltf_with`]) or its bytes ([`load_gltf_slice`],
//! [`load_gltf_slice_with`]) into a [`GltfScene`].
//!
//! Data comes from the file (read with `phong_core::files`, at most
//! [`MAX_GLTF_FILE_BYTES`]) or the caller's bytes; the GLB container is split
//! by `glb`, the JSON checked by `document`, and a `Loader` reads the
//! buffers and the nodes (with their meshes, materials, cameras and lights).
//! Here the world-space bounds are gathered, and every mesh checked to stay
//! within [`MAX_WORLD_COORDINATE`]. The result goes to the caller as plain
//! data, spawned later by [`GltfScene::spawn`]; no World is touched.

use std::collections::HashMap;
use std::path::Path;

use glam::DVec3;

use super::document::check_document;
use super::glb::parse_glb;
use super::loader::Loader;
use super::{Aabb, GltfError, GltfNode, GltfScene, MAX_BUFFER_BYTES};

/// Reads and loads a `.gltf` or `.glb` file (buffers and images relative to
/// it). Touches no World.
pub fn load_gltf(path: &Path) -> Result<GltfScene, GltfError> {
    load_gltf_with(path, &GltfLoadOptions::default())
}

/// How the loader treats the files a glTF file names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GltfLoadOptions {
    /// Read buffer and image URIs that resolve (after percent-decoding and
    /// following symlinks) outside the folder of the glTF file. Off by
    /// default: a file from elsewhere cannot make the loader read
    /// `../../home/user/.ssh/id_rsa` into a texture.
    pub allow_outside_folder: bool,
}

/// Largest world-space coordinate (metres) a mesh may reach: f64 spacing
/// at 1e12 is 1.2e-4 m, so camera-relative positions (f64, narrowed to f32)
/// keep sub-millimetre precision up to here.
pub const MAX_WORLD_COORDINATE: f64 = 1e12;

/// Largest glTF or GLB file read: the buffer limit plus room for the JSON.
pub const MAX_GLTF_FILE_BYTES: u64 = MAX_BUFFER_BYTES + (64 << 20);

/// [`load_gltf`] with options. Only a regular file of at most
/// [`MAX_GLTF_FILE_BYTES`] is read.
pub fn load_gltf_with(path: &Path, options: &GltfLoadOptions) -> Result<GltfScene, GltfError> {
    let bytes = phong_core::files::read_regular(path, MAX_GLTF_FILE_BYTES).map_err(|source| {
        GltfError::File {
            file: path.display().to_string(),
            source,
        }
    })?;
    load_gltf_slice_with(&bytes, path, options)
}

/// Loads glTF or GLB bytes as if read from `path` (used in messages and to
/// resolve relative URIs). Touches no World; never panics.
pub fn load_gltf_slice(bytes: &[u8], path: &Path) -> Result<GltfScene, GltfError> {
    load_gltf_slice_with(bytes, path, &GltfLoadOptions::default())
}

/// [`load_gltf_slice`] with options.
pub fn load_gltf_slice_with(
    bytes: &[u8],
    path: &Path,
    options: &GltfLoadOptions,
) -> Result<GltfScene, GltfError> {
    let file = path.display().to_string();
    let (doc, blob) = parse_document(bytes, &file)?;
    check_document(&doc, &file)?;
    let mut loader = Loader {
        file: file.clone(),
        dir: path.parent().map(Path::to_path_buf).unwrap_or_default(),
        doc: &doc,
        buffers: Vec::new(),
        images: HashMap::new(),
        meshes: HashMap::new(),
        materials: HashMap::new(),
        options: *options,
    };
    loader.load_buffers(blob)?;
    let nodes = loader.nodes()?;
    let bounds = world_bounds(&nodes, &file)?;
    Ok(GltfScene {
        path: path.to_path_buf(),
        nodes,
        bounds,
    })
}

/// The parsed document and the GLB `BIN` chunk, if any: the GLB container
/// split (`glb`), the JSON checked to be UTF-8 and parsed by the `gltf`
/// crate (without its validation, which `document` runs).
fn parse_document(
    bytes: &[u8],
    file: &str,
) -> Result<(gltf::Document, Option<Vec<u8>>), GltfError> {
    let format = |message: String| GltfError::Format {
        file: file.to_string(),
        message,
    };
    let (json, blob) = if bytes.starts_with(b"glTF") {
        let (json, bin) = parse_glb(bytes).map_err(format)?;
        (json, bin)
    } else {
        (bytes, None)
    };
    if let Err(e) = std::str::from_utf8(json) {
        return Err(format(format!(
            "JSON is not valid UTF-8 (at byte {})",
            e.valid_up_to()
        )));
    }
    let gltf = gltf::Gltf::from_slice_without_validation(json)
        .map_err(|e| format(format!("invalid glTF JSON: {e}")))?;
    let doc = gltf.document;
    Ok((doc, blob))
}

/// The world-space bounds of every primitive (the corners of its local box
/// under its node's `world_from_local`); an error names the node whose mesh
/// reaches beyond [`MAX_WORLD_COORDINATE`].
fn world_bounds(nodes: &[GltfNode], file: &str) -> Result<Option<Aabb>, GltfError> {
    let mut bounds = None;
    for n in nodes {
        for p in &n.primitives {
            let mut local: Option<Aabb> = None;
            for q in &p.mesh.0.positions {
                Aabb::grow(&mut local, DVec3::from(q.map(f64::from)));
            }
            if let Some(b) = local {
                for k in 0..8 {
                    let c = DVec3::new(
                        if k & 1 == 0 { b.min.x } else { b.max.x },
                        if k & 2 == 0 { b.min.y } else { b.max.y },
                        if k & 4 == 0 { b.min.z } else { b.max.z },
                    );
                    let world = n.world_from_local.transform_point3(c);
                    if !world.is_finite() || world.abs().max_element() > MAX_WORLD_COORDINATE {
                        return Err(GltfError::Invalid {
                            file: file.to_string(),
                            at: format!("node \"{}\"", n.name),
                            message: format!(
                                "its mesh reaches world position {world:?} (m), beyond the {MAX_WORLD_COORDINATE:e} m \
                                 the engine renders: positions are f64, narrowed to f32 relative to \
                                 the camera, and f64 spacing there is coarser than 0.1 mm \
                                 (check the node's translation and scale, and its parents')"
                            ),
                        });
                    }
                    Aabb::grow(&mut bounds, world);
                }
            }
        }
    }
    Ok(bounds)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gltf::SpawnOptions;
    use crate::gltf::test_support::*;
    use bevy_ecs::hierarchy::ChildOf;
    use bevy_ecs::name::Name;
    use bevy_ecs::prelude::*;
    use phong_core::components::{Mesh, PhongMaterial};
    use serde_json::{Value, json};

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn all_sample_models_load_and_spawn() {
        let mut models = 0;
        let mut files = 0;
        // The Khronos samples and, in wild/, published models (JPEG
        // textures, metals, photometric lamps).
        let dirs = samples().all_models();
        for dir in dirs {
            assert!(dir.join("metadata.json").exists(), "{}", dir.display());
            models += 1;
            for variant in ["glTF", "glTF-Binary", "glTF-Embedded"] {
                let Ok(entries) = std::fs::read_dir(dir.join(variant)) else {
                    continue;
                };
                for e in entries {
                    let p = e.unwrap().path();
                    let ext = p.extension().and_then(|x| x.to_str());
                    if !matches!(ext, Some("gltf" | "glb")) {
                        continue;
                    }
                    let scene = load_gltf(&p).unwrap_or_else(|e| panic!("{e}"));
                    let prims: usize = scene.nodes.iter().map(|n| n.primitives.len()).sum();
                    assert!(prims > 0, "{}: no primitives", p.display());
                    assert!(scene.bounds.is_some(), "{}", p.display());
                    for n in &scene.nodes {
                        for q in &n.primitives {
                            q.mesh.0.validate().unwrap();
                        }
                    }
                    let mut world = World::new();
                    let spawned = scene.spawn(&mut world, &SpawnOptions::default());
                    assert_eq!(spawned.nodes.len(), scene.nodes.len());
                    assert_eq!(spawned.primitives.len(), prims);
                    let mut named = world.query::<&Name>();
                    assert_eq!(named.iter(&world).count(), spawned.all().count());
                    assert!(spawned.default_camera.is_some() || !spawned.cameras.is_empty());
                    let mut q = world.query::<(&Mesh, &PhongMaterial, &ChildOf)>();
                    assert_eq!(q.iter(&world).count(), prims);
                    propagate(&mut world);
                    files += 1;
                }
            }
        }
        assert_eq!(models, 18, "expected the 14 sample models and 4 in wild/");
        assert!(files >= 31, "only {files} sample files found");
    }

    #[test]
    fn meshes_beyond_the_renderable_range_are_errors_naming_the_node() {
        for t in [1e38f64, -2e12] {
            let mut doc = triangle_doc();
            doc["nodes"][0]["translation"] = json!([t, 0.0, 0.0]);
            doc["nodes"][0]["name"] = json!("far");
            let e = load_value(&doc).unwrap_err().to_string();
            assert!(e.contains("node \"far\"") && e.contains("beyond"), "{e}");
        }
        // Parent and child scales multiply past the range: caught the same way.
        let mut doc = triangle_doc();
        doc["nodes"] = json!([{"children": [1], "scale": [1e30, 1e30, 1e30]},
                              {"mesh": 0, "scale": [1e30, 1e30, 1e30], "name": "huge"}]);
        doc["scenes"] = json!([{"nodes": [0]}]);
        let e = load_value(&doc).unwrap_err().to_string();
        assert!(e.contains("node \"huge\""), "{e}");
        // 10 km from the origin is fine.
        let mut doc = triangle_doc();
        doc["nodes"][0]["translation"] = json!([1e4, 0.0, -1e4]);
        load_value(&doc).unwrap();
    }

    #[test]
    fn odd_documents_are_errors_not_panics() {
        let doc = triangle_doc();
        let edits: Vec<Value> = vec![
            json!({"nodes": [{"extensions": {"KHR_lights_punctual": {"light": 0}}}]}),
            json!({"extensions": {"KHR_lights_punctual": {"lights": [{"type": "spot"}]}}}),
            json!({"extensions": {"KHR_lights_punctual": {"lights": [{"type": "area"}]}}}),
            json!({"cameras": [{"type": "perspective"}], "nodes": [{"camera": 0}]}),
            json!({"cameras": [{"type": "fisheye"}]}),
            json!({"scene": 3}),
            json!({"scenes": [{"nodes": [0, 0]}]}),
            json!({"accessors": [{"componentType": 5126, "count": 100000000, "type": "VEC3"}]}),
            json!({"accessors": [{"bufferView": 0, "byteOffset": 4294967295u64, "componentType": 5126, "count": 3, "type": "VEC3"}]}),
            json!({"bufferViews": [{"buffer": 0, "byteOffset": 18446744073709551615u64, "byteLength": 36}]}),
            json!({"buffers": [{"byteLength": 42, "uri": "data:application/octet-stream;base64,@@@"}]}),
            json!({"buffers": [{"byteLength": 42, "uri": "/etc/passwd"}]}),
            json!({"buffers": [{"byteLength": 42}]}),
            json!({"asset": {"version": "1.0"}}),
        ];
        for edit in edits {
            let mut d = doc.clone();
            for (k, v) in edit.as_object().unwrap() {
                d[k] = v.clone();
            }
            let e = load_err(&d);
            assert!(!e.is_empty());
        }
    }
}
