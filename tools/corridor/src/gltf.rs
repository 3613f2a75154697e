//! The glTF writer: the binary buffer with its views and accessors, the
//! materials and lights with their `extras.phong`, meshes and nodes, the
//! document, and JSON written with sorted keys (the same bytes every run).
//!
//! Data comes from a [`Corridor`](crate::Corridor) (meshes, lights, charts)
//! and the document's parts (textures, samplers, materials, camera); it
//! goes out as the `.gltf` text and the `.bin` bytes of [`crate::files`]
//! (and of [`crate::level`]).

use glam::{DQuat, DVec3};
use serde_json::{Value, json};

use crate::{Corridor, CorridorLight, LIGHTMAP_SIZE, TEXTURE_FILES};

/// The binary buffer with its buffer views and accessors.
#[derive(Default)]
pub(crate) struct Bin {
    bytes: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Bin {
    pub(crate) fn view(&mut self, data: &[u8], target: u32) -> usize {
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
        self.views.push(json!({
            "buffer": 0,
            "byteOffset": self.bytes.len(),
            "byteLength": data.len(),
            "target": target,
        }));
        self.bytes.extend_from_slice(data);
        self.views.len() - 1
    }

    /// A float VECn accessor (with min and max when `bounds`).
    pub(crate) fn floats<const N: usize>(&mut self, data: &[[f32; N]], bounds: bool) -> usize {
        let bytes: Vec<u8> = data
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let view = self.view(&bytes, 34962);
        let mut acc = json!({
            "bufferView": view,
            "componentType": 5126,
            "count": data.len(),
            "type": format!("VEC{N}"),
        });
        if bounds {
            let min: Vec<f64> = (0..N)
                .map(|k| data.iter().map(|v| v[k]).fold(f32::INFINITY, f32::min) as f64)
                .collect();
            let max: Vec<f64> = (0..N)
                .map(|k| data.iter().map(|v| v[k]).fold(f32::NEG_INFINITY, f32::max) as f64)
                .collect();
            acc["min"] = json!(min);
            acc["max"] = json!(max);
        }
        self.accessors.push(acc);
        self.accessors.len() - 1
    }

    /// An index accessor: u16 when every index fits (65535 is reserved).
    pub(crate) fn indices(&mut self, data: &[u32]) -> usize {
        let small = data.iter().all(|&i| i < 65535);
        let bytes: Vec<u8> = if small {
            data.iter()
                .flat_map(|&i| (i as u16).to_le_bytes())
                .collect()
        } else {
            data.iter().flat_map(|&i| i.to_le_bytes()).collect()
        };
        let view = self.view(&bytes, 34963);
        self.accessors.push(json!({
            "bufferView": view,
            "componentType": if small { 5123 } else { 5125 },
            "count": data.len(),
            "type": "SCALAR",
        }));
        self.accessors.len() - 1
    }
}

/// glTF's approximate roughness for a Phong shininess.
pub(crate) fn roughness(shininess: f64) -> f64 {
    (2.0 / (shininess + 2.0)).sqrt()
}

fn materials() -> Vec<Value> {
    let textured = |name: &str, diffuse_tex: usize, shininess: f64| {
        json!({
            "name": name,
            "pbrMetallicRoughness": {
                "baseColorTexture": { "index": diffuse_tex, "texCoord": 0 },
                "baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": roughness(shininess),
            },
            "extensions": {
                "KHR_materials_specular": {
                    "specularColorTexture": { "index": diffuse_tex + 1, "texCoord": 0 },
                    "specularColorFactor": [1.0, 1.0, 1.0],
                },
            },
            "extras": { "phong": {
                "ambient": [1.0, 1.0, 1.0],
                "diffuse": [1.0, 1.0, 1.0],
                "specular": [1.0, 1.0, 1.0],
                "shininess": shininess,
                "emission": [0.0, 0.0, 0.0],
            } },
        })
    };
    let frame = [0.24, 0.26, 0.3];
    let lamp = [1.0, 0.95, 0.85];
    vec![
        textured("floor", 0, 64.0),
        textured("wall", 2, 16.0),
        textured("ceiling", 4, 8.0),
        json!({
            "name": "door_frame",
            "pbrMetallicRoughness": {
                "baseColorFactor": [frame[0], frame[1], frame[2], 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": roughness(32.0),
            },
            "extras": { "phong": {
                "ambient": frame,
                "diffuse": frame,
                "specular": [0.6, 0.6, 0.6],
                "shininess": 32.0,
                "emission": [0.0, 0.0, 0.0],
            } },
        }),
        json!({
            "name": "lamp_panel",
            "pbrMetallicRoughness": {
                "baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0,
            },
            "emissiveFactor": lamp,
            "extras": { "phong": {
                "ambient": [0.0, 0.0, 0.0],
                "diffuse": [0.2, 0.2, 0.2],
                "specular": [0.0, 0.0, 0.0],
                "shininess": 1.0,
                "emission": lamp,
            } },
        }),
    ]
}

pub(crate) fn light_json(l: &CorridorLight) -> Value {
    let peak = l.diffuse.iter().copied().fold(0.0, f64::max);
    let mut phong = json!({
        "ambient": l.ambient,
        "diffuse": l.diffuse,
        "specular": l.specular,
        "kc": l.attenuation[0],
        "kl": l.attenuation[1],
        "kq": l.attenuation[2],
        "range": l.range,
        "range_window": l.range_window,
        "mobility": l.mobility,
    });
    // Layers belong to static lights only.
    if l.mobility != "dynamic" {
        phong["layer"] = json!(l.layer);
    }
    let mut light = json!({
        "name": l.name,
        "type": "point",
        "color": l.diffuse.map(|c| c / peak),
        "intensity": peak,
        "range": l.range,
    });
    if let Some((_, cutoff_deg, exponent)) = l.spot {
        phong["cutoff_deg"] = json!(cutoff_deg);
        phong["exponent"] = json!(exponent);
        let outer = cutoff_deg.to_radians();
        light["type"] = json!("spot");
        light["spot"] = json!({ "innerConeAngle": 0.75 * outer, "outerConeAngle": outer });
    }
    light["extras"] = json!({ "phong": phong });
    light
}

/// glTF meshes (one primitive each, every vertex attribute) and nodes: one
/// node per mesh, then one per light (spots rotated from -z to their
/// direction).
pub(crate) fn meshes_and_nodes(c: &Corridor, bin: &mut Bin) -> (Vec<Value>, Vec<Value>) {
    let mut meshes = Vec::new();
    let mut nodes = Vec::new();
    for m in &c.meshes {
        let position = bin.floats(&m.positions, true);
        let normal = bin.floats(&m.normals, false);
        let uv0 = bin.floats(&m.uv0, false);
        let uv1 = bin.floats(&m.uv1, false);
        let indices = bin.indices(&m.indices);
        meshes.push(json!({
            "name": m.name,
            "primitives": [{
                "attributes": {
                    "POSITION": position,
                    "NORMAL": normal,
                    "TEXCOORD_0": uv0,
                    "TEXCOORD_1": uv1,
                },
                "indices": indices,
                "material": m.material,
                "mode": 4,
            }],
        }));
        nodes.push(json!({ "name": m.name, "mesh": meshes.len() - 1 }));
    }
    for (i, l) in c.lights.iter().enumerate() {
        let p = l.position;
        let mut node = json!({
            "name": l.name,
            "translation": [p.x, p.y, p.z],
            "extensions": { "KHR_lights_punctual": { "light": i } },
        });
        if let Some((dir, _, _)) = l.spot {
            let q = DQuat::from_rotation_arc(DVec3::NEG_Z, dir);
            // `+ 0.0` turns -0.0 into 0.0.
            node["rotation"] = json!([q.x + 0.0, q.y + 0.0, q.z + 0.0, q.w + 0.0]);
        }
        nodes.push(node);
    }
    (meshes, nodes)
}

/// What differs between the generated documents: the generator's name,
/// the scene's, the lightmap atlas, the texture files and their samplers,
/// the materials, the entrance camera's position and the buffer's file.
pub(crate) struct DocumentParts<'a> {
    pub(crate) generator: &'a str,
    pub(crate) scene: &'a str,
    pub(crate) lightmap_size: u32,
    /// PNG files in image order, each with its sampler index.
    pub(crate) textures: Vec<(&'a str, usize)>,
    pub(crate) samplers: Vec<Value>,
    pub(crate) materials: Vec<Value>,
    pub(crate) camera: [f64; 3],
    pub(crate) buffer: &'a str,
}

/// The trilinear, repeating sampler.
pub(crate) fn trilinear() -> Value {
    json!({ "magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497 })
}

/// The glTF document of `c` and its binary buffer.
pub(crate) fn document_of(c: &Corridor, parts: DocumentParts) -> (Value, Vec<u8>) {
    let mut bin = Bin::default();
    let (meshes, mut nodes) = meshes_and_nodes(c, &mut bin);
    nodes.push(json!({
        "name": "entrance_camera",
        "camera": 0,
        "translation": parts.camera,
    }));
    let images: Vec<Value> = parts
        .textures
        .iter()
        .map(|(f, _)| json!({ "uri": f, "mimeType": "image/png" }))
        .collect();
    let textures: Vec<Value> = parts
        .textures
        .iter()
        .enumerate()
        .map(|(i, (_, sampler))| json!({ "sampler": sampler, "source": i }))
        .collect();
    let doc = json!({
        "asset": { "version": "2.0", "generator": parts.generator },
        "extensionsUsed": ["KHR_lights_punctual", "KHR_materials_specular"],
        "extensions": { "KHR_lights_punctual": {
            "lights": c.lights.iter().map(light_json).collect::<Vec<_>>(),
        } },
        "scene": 0,
        "scenes": [{
            "name": parts.scene,
            "nodes": (0..nodes.len()).collect::<Vec<_>>(),
            "extras": { "phong": {
                "lightmap_size": parts.lightmap_size,
                "lightmap_texcoord": 1,
            } },
        }],
        "nodes": nodes,
        "meshes": meshes,
        "materials": parts.materials,
        "textures": textures,
        "images": images,
        "samplers": parts.samplers,
        "cameras": [{
            "name": "entrance",
            "type": "perspective",
            "perspective": { "yfov": std::f64::consts::FRAC_PI_3, "znear": 0.05, "zfar": 200.0 },
        }],
        "accessors": bin.accessors,
        "bufferViews": bin.views,
        "buffers": [{ "uri": parts.buffer, "byteLength": bin.bytes.len() }],
    });
    (doc, bin.bytes)
}

/// The corridor's glTF document and its binary buffer.
pub(super) fn document(c: &Corridor) -> (Value, Vec<u8>) {
    document_of(
        c,
        DocumentParts {
            generator: "phong_corridor gen_corridor (tools/corridor/src/lib.rs)",
            scene: "corridor",
            lightmap_size: LIGHTMAP_SIZE,
            textures: TEXTURE_FILES.iter().map(|f| (*f, 0)).collect(),
            samplers: vec![trilinear()],
            materials: materials(),
            camera: [0.0, 1.7, -0.6],
            buffer: "corridor.bin",
        },
    )
}

/// Writes `v` as JSON with sorted keys, two-space indentation, and arrays
/// of scalars on one line: the same bytes whatever map type serde_json uses.
pub(crate) fn write_json(v: &Value, indent: usize, out: &mut String) {
    let pad = |n: usize| " ".repeat(n);
    match v {
        Value::Object(map) if !map.is_empty() => {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort();
            out.push_str("{\n");
            for (i, k) in keys.iter().enumerate() {
                out.push_str(&pad(indent + 2));
                out.push_str(&Value::String((*k).clone()).to_string());
                out.push_str(": ");
                write_json(&map[k.as_str()], indent + 2, out);
                out.push_str(if i + 1 < keys.len() { ",\n" } else { "\n" });
            }
            out.push_str(&pad(indent));
            out.push('}');
        }
        Value::Array(items) if items.iter().any(|x| x.is_object() || x.is_array()) => {
            out.push_str("[\n");
            for (i, x) in items.iter().enumerate() {
                out.push_str(&pad(indent + 2));
                write_json(x, indent + 2, out);
                out.push_str(if i + 1 < items.len() { ",\n" } else { "\n" });
            }
            out.push_str(&pad(indent));
            out.push(']');
        }
        Value::Array(items) => {
            let parts: Vec<String> = items.iter().map(Value::to_string).collect();
            out.push('[');
            out.push_str(&parts.join(", "));
            out.push(']');
        }
        scalar => out.push_str(&scalar.to_string()),
    }
}
