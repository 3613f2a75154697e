//! A corpus of broken glTF files made here, each of which must give an error
//! that names the file and what is wrong, never a panic, and leave the World
//! unchanged. The files are derived from one small valid asset (a textured
//! triangle, as .gltf + .bin + .png and as .glb), so every case differs from
//! a file that loads by exactly one defect.

use std::path::{Path, PathBuf};

use bevy_ecs::world::World;
use phong_engine::gltf::{SpawnOptions, load_gltf};

fn dir(case: &str) -> PathBuf {
    let d = std::env::temp_dir()
        .join(format!("phong_gltf_broken_{}", std::process::id()))
        .join(case);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn bin(positions: [[f32; 3]; 3], indices: [u16; 3]) -> Vec<u8> {
    let mut b = Vec::new();
    for p in positions {
        for c in p {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    for i in indices {
        b.extend_from_slice(&i.to_le_bytes());
    }
    b.extend_from_slice(&[0, 0]);
    b
}

const TRI: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

fn json(buffer_uri: Option<&str>, image_uri: &str) -> serde_json::Value {
    let mut buffer = serde_json::json!({"byteLength": 44});
    if let Some(u) = buffer_uri {
        buffer["uri"] = u.into();
    }
    serde_json::json!({
        "asset": {"version": "2.0"},
        "buffers": [buffer],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 6}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
             "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0}],
        "images": [{"uri": image_uri}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0
    })
}

fn png() -> Vec<u8> {
    let img = image::RgbaImage::from_pixel(4, 4, image::Rgba([200, 100, 50, 255]));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// Writes `tri.gltf` (+ tri.bin, tex.png) with the given edits; returns its path.
fn gltf_case(
    case: &str,
    edit: impl FnOnce(&mut serde_json::Value, &mut Vec<u8>, &mut Vec<u8>),
) -> PathBuf {
    let d = dir(case);
    let mut j = json(Some("tri.bin"), "tex.png");
    let mut b = bin(TRI, [0, 1, 2]);
    let mut p = png();
    edit(&mut j, &mut b, &mut p);
    std::fs::write(d.join("tri.bin"), &b).unwrap();
    std::fs::write(d.join("tex.png"), &p).unwrap();
    let path = d.join("tri.gltf");
    std::fs::write(&path, serde_json::to_vec_pretty(&j).unwrap()).unwrap();
    path
}

fn glb_bytes() -> Vec<u8> {
    let mut j = json(None, "tex.png");
    // The image must resolve next to the .glb.
    j["images"][0]["uri"] = "tex.png".into();
    let mut js = serde_json::to_vec(&j).unwrap();
    while !js.len().is_multiple_of(4) {
        js.push(b' ');
    }
    let b = bin(TRI, [0, 1, 2]);
    let total = 12 + 8 + js.len() + 8 + b.len();
    let mut out = Vec::new();
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(js.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&js);
    out.extend_from_slice(&(b.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&b);
    out
}

fn glb_case(case: &str, edit: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let d = dir(case);
    let mut g = glb_bytes();
    edit(&mut g);
    std::fs::write(d.join("tex.png"), png()).unwrap();
    let path = d.join("tri.glb");
    std::fs::write(&path, g).unwrap();
    path
}

/// Loads `path` expecting an error whose message names the file and
/// contains one of `what`; the World stays unchanged and nothing panics.
fn expect_error(path: &Path, what: &[&str]) {
    let mut world = World::new();
    let before = world.entities().len();
    let result = std::panic::catch_unwind(|| load_gltf(path));
    let result = result.unwrap_or_else(|_| panic!("{} panicked the loader", path.display()));
    let e = match result {
        Ok(scene) => {
            scene.spawn(&mut world, &SpawnOptions::default());
            panic!("{} loaded although it is broken", path.display())
        }
        Err(e) => e.to_string(),
    };
    assert_eq!(world.entities().len(), before);
    let name = path.file_name().unwrap().to_string_lossy();
    assert!(e.contains(&*name), "error does not name the file: {e}");
    let lower = e.to_lowercase();
    assert!(
        what.iter().any(|w| lower.contains(&w.to_lowercase())),
        "error for {} should mention one of {what:?}: {e}",
        path.display()
    );
}

#[test]
fn the_unbroken_assets_load() {
    let mut world = World::new();
    for path in [
        gltf_case("valid", |_, _, _| {}),
        glb_case("valid_glb", |_| {}),
    ] {
        let scene = load_gltf(&path).unwrap_or_else(|e| panic!("{e}"));
        scene.spawn(&mut world, &SpawnOptions::default());
    }
}

#[test]
fn truncated_glb() {
    expect_error(
        &glb_case("truncated", |g| g.truncate(g.len() - 10)),
        &["truncat", "length", "short", "end"],
    );
}

#[test]
fn wrong_glb_length_fields() {
    expect_error(
        &glb_case("header_length", |g| {
            let n = g.len() as u32 + 100;
            g[8..12].copy_from_slice(&n.to_le_bytes());
        }),
        &["length"],
    );
    expect_error(
        &glb_case("chunk_length", |g| {
            g[12..16].copy_from_slice(&100_000u32.to_le_bytes());
        }),
        &["length", "chunk"],
    );
}

#[test]
fn accessor_past_its_buffer_view() {
    expect_error(
        &gltf_case("accessor_past_view", |j, _, _| {
            j["accessors"][0]["count"] = 30.into()
        }),
        &["accessor", "buffer view", "bufferview"],
    );
}

#[test]
fn index_past_the_vertex_count() {
    expect_error(
        &gltf_case("index_past_count", |_, b, _| {
            b[36 + 4..36 + 6].copy_from_slice(&7u16.to_le_bytes())
        }),
        &["index"],
    );
}

#[test]
fn nan_and_infinite_positions() {
    for (case, v) in [("nan", f32::NAN), ("inf", f32::INFINITY)] {
        expect_error(
            &gltf_case(case, |_, b, _| b[4..8].copy_from_slice(&v.to_le_bytes())),
            &["finite", "nan", "inf"],
        );
    }
}

#[test]
fn missing_bin_and_image_files() {
    expect_error(
        &gltf_case("missing_bin", |j, _, _| {
            j["buffers"][0]["uri"] = "missing.bin".into()
        }),
        &["missing.bin"],
    );
    expect_error(
        &gltf_case("missing_image", |j, _, _| {
            j["images"][0]["uri"] = "missing.png".into()
        }),
        &["missing.png"],
    );
}

#[test]
fn image_header_claiming_100000_squared_pixels() {
    expect_error(
        &gltf_case("huge_image", |_, _, p| {
            // Keep the PNG signature and rewrite IHDR's width and height.
            p[16..20].copy_from_slice(&100_000u32.to_be_bytes());
            p[20..24].copy_from_slice(&100_000u32.to_be_bytes());
        }),
        &["image", "texture", "decode", "limit"],
    );
}

#[test]
fn invalid_utf8_json() {
    let d = dir("bad_utf8");
    let mut bytes = serde_json::to_vec(&json(Some("tri.bin"), "tex.png")).unwrap();
    let at = bytes.iter().position(|&c| c == b'2').unwrap();
    bytes[at] = 0xFF;
    std::fs::write(d.join("tri.bin"), bin(TRI, [0, 1, 2])).unwrap();
    let path = d.join("tri.gltf");
    std::fs::write(&path, bytes).unwrap();
    expect_error(&path, &["utf", "json", "invalid"]);
}

#[test]
fn wrong_index_component_type() {
    expect_error(
        &gltf_case("float_indices", |j, _, _| {
            j["accessors"][1]["componentType"] = 5126.into()
        }),
        &["index", "indices", "component"],
    );
}

#[test]
fn cyclic_node_hierarchy() {
    expect_error(
        &gltf_case("cycle", |j, _, _| {
            j["nodes"] = serde_json::json!([{"children": [1]}, {"children": [0], "mesh": 0}]);
        }),
        &["cycl", "node", "hierarch"],
    );
}

#[test]
fn texture_index_out_of_range() {
    expect_error(
        &gltf_case("texture_index", |j, _, _| {
            j["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["index"] = 5.into();
        }),
        &["texture", "index"],
    );
}

/// Every input the fuzzer (fuzz/fuzz_targets/gltf_loader.rs) crashed on,
/// kept as an ordinary test: each must now be an error, not a panic.
#[test]
fn fuzzer_crashes_stay_fixed() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_regressions");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let bytes = std::fs::read(&path).unwrap();
        let result = std::panic::catch_unwind(|| {
            phong_engine::gltf::load_gltf_slice(&bytes, Path::new("/nonexistent/fuzz.glb")).is_err()
        });
        assert!(
            result.unwrap_or_else(|_| panic!("{} still panics the loader", path.display())),
            "{} loads although the fuzzer found it broken",
            path.display()
        );
        n += 1;
    }
    assert!(n >= 1);
}
