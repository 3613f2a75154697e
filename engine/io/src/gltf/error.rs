//! [`GltfError`]: why a glTF file could not be loaded.
//!
//! Every loading step (`load`, `glb`, `document`, `buffers`, `accessors`,
//! `meshes`, `textures`, `materials`, `nodes`, `cameras`, `lights`,
//! `extras`) reports through it, most through `Loader::invalid`; it goes to
//! the caller of [`load_gltf`](super::load_gltf) and its siblings. Every
//! message starts with the file's path and says what is wrong and where.

use thiserror::Error;

use phong_core::mesh::MeshError;
use phong_core::texture::TextureError;

/// Why a glTF file could not be loaded. Every message starts with the file's
/// path.
#[derive(Debug, Error)]
pub enum GltfError {
    /// The file is not a well-formed glTF (GLB structure, UTF-8, JSON syntax
    /// or schema).
    #[error("{file}: {message}")]
    Format {
        /// The glTF file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// The file requires an extension this importer does not support.
    #[error(
        "{file}: extensionsRequired names \"{extension}\", which is not supported (supported: {supported})"
    )]
    UnsupportedExtension {
        /// The glTF file.
        file: String,
        /// The extension name.
        extension: String,
        /// The supported extensions, comma-separated.
        supported: String,
    },
    /// A value is out of range, inconsistent or unsupported.
    #[error("{file}: {at}: {message}")]
    Invalid {
        /// The glTF file.
        file: String,
        /// Where: e.g. `accessor 3 (mesh "m", primitive 0, POSITION)`.
        at: String,
        /// What is wrong.
        message: String,
    },
    /// The glTF file itself is not a regular file, is too large, or
    /// cannot be read.
    #[error("{file}: {source}")]
    File {
        /// The glTF file.
        file: String,
        /// Why.
        source: phong_core::files::FileError,
    },
    /// A buffer or image URI names a file that may not be read: outside the
    /// glTF file's folder, not a regular file, or larger than the limits.
    #[error("{file}: {at}: {source}")]
    Uri {
        /// The glTF file.
        file: String,
        /// The buffer or image, e.g. `buffer 0 (uri "a.bin")`.
        at: String,
        /// Why.
        source: phong_core::files::FileError,
    },
    /// An image could not be decoded (or exceeds the decoder limits).
    #[error("{file}: {at}: {source}")]
    Texture {
        /// The glTF file.
        file: String,
        /// The image, e.g. `image 2 (uri "a.png")`.
        at: String,
        /// The decoder's error.
        source: Box<TextureError>,
    },
    /// A primitive's mesh failed validation.
    #[error("{file}: {at}: {source}")]
    Mesh {
        /// The glTF file.
        file: String,
        /// The primitive, e.g. `mesh 0 "m", primitive 1`.
        at: String,
        /// What is wrong with the mesh.
        source: MeshError,
    },
}

#[cfg(test)]
mod tests {
    use crate::gltf::load_gltf_slice;
    use crate::gltf::test_support::*;
    use base64::Engine as _;
    use serde_json::{Value, json};
    use std::path::Path;

    #[test]
    fn bad_input_gives_located_errors() {
        let doc = triangle_doc();
        type Edit = Box<dyn Fn(&mut Value)>;
        let cases: Vec<(Edit, &str)> = vec![
            (
                Box::new(|d| d["accessors"][0]["count"] = json!(40)),
                "accessor 0 (mesh 0 \"tri\", primitive 0, POSITION): byte range 0..480 past buffer view 0 of 36 bytes",
            ),
            (
                Box::new(|d| d["bufferViews"][0]["byteLength"] = json!(400)),
                "buffer view 0 byte range 0..400 past buffer 0",
            ),
            (
                Box::new(|d| d["accessors"][0]["componentType"] = json!(5123)),
                "component type u16 is not allowed",
            ),
            (
                Box::new(|d| d["buffers"][0]["byteLength"] = json!(100)),
                "byteLength is 100",
            ),
            (
                Box::new(|d| d["buffers"][0]["uri"] = json!("missing.bin")),
                "missing.bin",
            ),
            (
                Box::new(|d| d["nodes"] = json!([{"mesh": 0, "children": [1]}, {"children": [0]}])),
                "cyclic",
            ),
            (
                Box::new(|d| d["nodes"] = json!([{"mesh": 0, "children": [0]}])),
                "cyclic",
            ),
            (
                Box::new(|d| {
                    d["nodes"] = json!([{"children": [2]}, {"children": [2]}, {"mesh": 0}])
                }),
                "two parents",
            ),
            (
                Box::new(|d| {
                    d["materials"] =
                        json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 3}}}]);
                    d["meshes"][0]["primitives"][0]["material"] = json!(0);
                }),
                "baseColorTexture.index: Index out of bounds",
            ),
            (
                Box::new(|d| d["meshes"][0]["primitives"][0]["indices"] = json!(7)),
                "meshes[0].primitives[0] uses accessor 7, but the file has 2",
            ),
            (
                Box::new(|d| {
                    d["images"] = json!([{"uri": "data:image/png;base64,iVBORw0KGgo="}]);
                    d["textures"] = json!([{"source": 0}]);
                    d["materials"] =
                        json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]);
                    d["meshes"][0]["primitives"][0]["material"] = json!(0);
                }),
                "image 0",
            ),
        ];
        for (edit, want) in cases {
            let mut d = doc.clone();
            edit(&mut d);
            let e = load_err(&d);
            assert!(e.contains(want), "want {want:?} in: {e}");
        }
        // Out-of-range index: the buffer holds 0, 1, 2; write 9 instead.
        let mut d = doc.clone();
        let mut bin = Vec::new();
        for c in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
            bin.extend_from_slice(&c.to_le_bytes());
        }
        for i in [0u16, 1, 9, 0] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
        d["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&bin)
        ));
        let e = load_err(&d);
        assert!(
            e.contains("index 9 at position 2 is past the vertex count 3"),
            "{e}"
        );
        // NaN position.
        bin[0..4].copy_from_slice(&f32::NAN.to_le_bytes());
        bin[40..42].copy_from_slice(&2u16.to_le_bytes());
        d["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&bin)
        ));
        let e = load_err(&d);
        assert!(e.contains("non-finite") && e.contains("positions"), "{e}");
        // Invalid UTF-8 and invalid JSON.
        let e = load_gltf_slice(b"{\"asset\": \"\xff\"}", Path::new(FILE)).unwrap_err();
        assert!(
            e.to_string().starts_with(FILE) && e.to_string().contains("UTF-8"),
            "{e}"
        );
        let e = load_gltf_slice(b"{\"asset\": ", Path::new(FILE)).unwrap_err();
        assert!(e.to_string().contains("invalid glTF JSON"), "{e}");
    }
}
