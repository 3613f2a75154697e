//! A corpus of broken glTF files made here, each of which must give an error
//! that names the file and what is wrong, never a panic, and leave the World
//! unchanged. The files are derived from one small valid asset (a textured
//! triangle, as .gltf + .bin + .png and as .glb), so every case differs from
//! a file that loads by exactly one defect.

use std::path::{Path, PathBuf};

use bevy_ecs::world::World;
use phong_engine::gltf::{GltfLoadOptions, SpawnOptions, load_gltf, load_gltf_with};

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
fn a_scene_listing_a_node_twice_or_a_child_as_a_root() {
    expect_error(
        &gltf_case("root_twice", |j, _, _| {
            j["scenes"][0]["nodes"] = serde_json::json!([0, 0]);
        }),
        &["scene 0", "node 0", "twice"],
    );
    expect_error(
        &gltf_case("child_root", |j, _, _| {
            j["nodes"] = serde_json::json!([{"children": [1]}, {"mesh": 0}]);
            j["scenes"][0]["nodes"] = serde_json::json!([0, 1]);
        }),
        &["scene 0", "node 1", "child of node 0"],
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
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz_regressions");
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

// ---------------------------------------------------------------------------
// File access: only regular files, capped reads, confined to the folder.

/// Like [`expect_error`], and the URI (or file) named in the error.
fn expect_refused(path: &Path, uri: &str, what: &[&str]) {
    expect_error(path, what);
    let e = load_gltf(path).unwrap_err().to_string();
    assert!(e.contains(uri), "the error should name {uri}: {e}");
}

#[test]
fn a_buffer_symlinked_to_a_device_file_is_refused_at_once() {
    let path = gltf_case("dev_zero_link", |j, _, _| {
        j["buffers"][0]["uri"] = "zero.bin".into();
        j["buffers"][0]["byteLength"] = (1u64 << 29).into();
    });
    std::os::unix::fs::symlink("/dev/zero", path.with_file_name("zero.bin")).unwrap();
    // The link leads out of the folder, and to a device.
    expect_refused(&path, "zero.bin", &["outside the folder"]);
    let allowed = GltfLoadOptions {
        allow_outside_folder: true,
    };
    let e = load_gltf_with(&path, &allowed).unwrap_err().to_string();
    assert!(
        e.contains("zero.bin") && e.contains("character device"),
        "{e}"
    );
}

#[test]
fn uris_that_leave_the_folder_are_refused_unless_allowed() {
    for (case, uri) in [
        ("dotdot_dev", "../../../../../../dev/urandom"),
        ("dotdot_encoded", "%2e%2e/outside.bin"),
        ("dotdot_plain", "../outside.bin"),
    ] {
        let path = gltf_case(case, |j, _, _| j["buffers"][0]["uri"] = uri.into());
        std::fs::write(
            path.parent().unwrap().parent().unwrap().join("outside.bin"),
            bin(TRI, [0, 1, 2]),
        )
        .unwrap();
        expect_refused(&path, "outside the folder", &["--allow-outside-folder"]);
        let allowed = GltfLoadOptions {
            allow_outside_folder: true,
        };
        let r = load_gltf_with(&path, &allowed);
        if uri.contains("dev") {
            // Allowed out of the folder, still not a regular file.
            let e = r.unwrap_err().to_string();
            assert!(e.contains("not a regular file"), "{e}");
        } else {
            r.unwrap_or_else(|e| panic!("{uri} allowed: {e}"));
        }
    }
}

#[test]
fn a_symlink_inside_the_folder_to_a_file_outside_is_refused() {
    let path = gltf_case("symlink_out", |j, _, _| {
        j["images"][0]["uri"] = "tex_link.png".into()
    });
    let outside = path.parent().unwrap().parent().unwrap().join("outside.png");
    std::fs::write(&outside, png()).unwrap();
    std::os::unix::fs::symlink(&outside, path.with_file_name("tex_link.png")).unwrap();
    expect_refused(&path, "tex_link.png", &["outside the folder"]);
}

#[test]
fn a_fifo_and_a_directory_are_refused_without_blocking() {
    let fifo = gltf_case("fifo", |j, _, _| j["images"][0]["uri"] = "pipe.png".into());
    let status = std::process::Command::new("mkfifo")
        .arg(fifo.with_file_name("pipe.png"))
        .status()
        .expect("mkfifo (coreutils)");
    assert!(status.success());
    expect_refused(&fifo, "pipe.png", &["FIFO"]);
    let dir_case = gltf_case("directory", |j, _, _| j["buffers"][0]["uri"] = "sub".into());
    std::fs::create_dir_all(dir_case.with_file_name("sub")).unwrap();
    expect_refused(&dir_case, "sub", &["directory"]);
}

#[test]
fn a_glb_that_is_a_symlink_to_a_device_file_is_refused() {
    let d = dir("glb_dev");
    let path = d.join("model.glb");
    let _ = std::fs::remove_file(&path);
    std::os::unix::fs::symlink("/dev/zero", &path).unwrap();
    expect_error(&path, &["not a regular file"]);
}

#[test]
fn a_buffer_file_longer_than_its_byte_length_reads_only_the_declared_bytes() {
    // glTF allows a file longer than byteLength; the loader reads the
    // declared bytes and no more.
    let path = gltf_case("long_bin", |_, b, _| {
        b.extend(std::iter::repeat_n(9u8, 1 << 20))
    });
    let scene = load_gltf(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(scene.nodes.len(), 1);
}
