//! The JSON document's checks: the extensions it requires (all must be
//! [`SUPPORTED_EXTENSIONS`]) or uses (a warning saying what an ignored one
//! loses), the `gltf` crate's validation (every index in range, every enum
//! known) and the glTF version.
//!
//! Data comes from the document `load` parsed; one that passes
//! ([`check_document`]) goes on to the `Loader`, so no later step meets an
//! index out of range.

use super::GltfError;

/// Extensions this importer understands; a file may require any of them.
pub const SUPPORTED_EXTENSIONS: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_materials_specular",
    "KHR_materials_pbrSpecularGlossiness",
    "KHR_materials_emissive_strength",
    "KHR_materials_unlit",
    "KHR_texture_transform",
];

/// Checks the parsed document before anything is read from it: every
/// required extension supported, the `gltf` crate's validation
/// ([`validate_document`]), a warning per ignored optional extension saying
/// what is lost, and glTF 2.x.
pub(super) fn check_document(doc: &gltf::Document, file: &str) -> Result<(), GltfError> {
    let format = |message: String| GltfError::Format {
        file: file.to_string(),
        message,
    };
    let root = doc.as_json();
    for ext in &root.extensions_required {
        if !SUPPORTED_EXTENSIONS.contains(&ext.as_str()) {
            return Err(GltfError::UnsupportedExtension {
                file: file.to_string(),
                extension: ext.clone(),
                supported: SUPPORTED_EXTENSIONS.join(", "),
            });
        }
    }
    validate_document(root).map_err(format)?;
    // One warning per ignored extension per file (extensionsUsed lists
    // each once).
    let mut warned = std::collections::BTreeSet::new();
    for ext in doc.extensions_used() {
        if !SUPPORTED_EXTENSIONS.contains(&ext) && warned.insert(ext) {
            log::warn!(
                "{file}: optional extension {ext} is not supported and is ignored: the model \
                 renders without {}",
                lost_with(ext)
            );
        }
    }
    let version = root.asset.version.as_str();
    if !version.starts_with("2.") {
        return Err(format(format!(
            "asset.version is \"{version}\"; only glTF 2.x is supported"
        )));
    }
    Ok(())
}

/// What a file loses when it uses an optional extension this importer
/// ignores (the warning names it); other extensions: "its effect".
fn lost_with(extension: &str) -> &'static str {
    match extension {
        "KHR_materials_clearcoat" => "the clear-coat layer (the base material is shown)",
        "KHR_materials_transmission" | "KHR_materials_volume" => {
            "transmission (the surface is shown opaque or alpha-blended)"
        }
        "KHR_materials_sheen" => "the sheen layer",
        "KHR_materials_ior" => "the index of refraction (0.04 dielectric specular is used)",
        "KHR_materials_iridescence" => "iridescence",
        "KHR_materials_anisotropy" => "anisotropic highlights",
        "KHR_materials_variants" => "material variants (the default materials are used)",
        "KHR_texture_basisu" | "EXT_texture_webp" | "EXT_texture_avif" => {
            "textures in that format (the file's fallback images, if any, are used)"
        }
        "KHR_mesh_quantization" => "quantized vertex attributes (such meshes fail to load)",
        "KHR_draco_mesh_compression" | "EXT_meshopt_compression" => {
            "compressed meshes (the uncompressed fallback, if any, is used)"
        }
        "EXT_mesh_gpu_instancing" => "instances (each mesh is drawn once)",
        "KHR_animation_pointer" => "animations (the first pose is shown)",
        "KHR_materials_dispersion" => "dispersion",
        _ => "its effect",
    }
}

/// Runs the `gltf` crate's validation (every index in range, every enum
/// known), except for `extensionsRequired`, which is checked by the caller
/// against [`SUPPORTED_EXTENSIONS`].
fn validate_document(root: &gltf::json::Root) -> Result<(), String> {
    use gltf::json::validation::Validate;
    // The crate's own validation indexes `accessors` with a primitive's
    // attribute indices before checking them (found by fuzzing): check
    // those first.
    let accessors = root.accessors.len();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let targets = prim.targets.iter().flatten().flat_map(|t| {
                [&t.positions, &t.normals, &t.tangents]
                    .into_iter()
                    .flatten()
                    .map(|i| i.value())
            });
            let used = prim
                .attributes
                .values()
                .map(|i| i.value())
                .chain(prim.indices.iter().map(|i| i.value()))
                .chain(targets);
            for index in used {
                if index >= accessors {
                    return Err(format!(
                        "invalid glTF: meshes[{m}].primitives[{p}] uses accessor {index}, \
                         but the file has {accessors}"
                    ));
                }
            }
        }
    }
    let mut errors = Vec::new();
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        root.validate(root, gltf::json::Path::new, &mut |path, error| {
            let path = path();
            if !path.as_str().starts_with("extensionsRequired") {
                errors.push(format!("{}: {error}", path.as_str()));
            }
        })
    }));
    if run.is_err() {
        // Last line of defence: a malformed document the crate's validator
        // itself cannot walk.
        return Err("invalid glTF: the document's references are inconsistent".into());
    }
    match errors.len() {
        0 => Ok(()),
        1 => Err(format!("invalid glTF: {}", errors[0])),
        n => Err(format!("invalid glTF: {} (and {} more)", errors[0], n - 1)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gltf::test_support::*;
    use serde_json::json;

    #[test]
    fn required_unsupported_extension_is_an_error() {
        let mut doc = triangle_doc();
        doc["extensionsUsed"] = json!(["KHR_draco_mesh_compression", "KHR_materials_specular"]);
        doc["extensionsRequired"] = json!(["KHR_draco_mesh_compression"]);
        let e = load_err(&doc);
        assert!(e.contains("KHR_draco_mesh_compression"), "{e}");
        // Optional unsupported extensions and supported required ones load.
        doc["extensionsRequired"] = json!(["KHR_materials_specular"]);
        load_value(&doc).unwrap();
    }

    #[test]
    fn ignored_extensions_say_what_is_lost() {
        assert!(lost_with("KHR_materials_clearcoat").contains("clear-coat"));
        assert!(lost_with("KHR_texture_basisu").contains("fallback"));
        assert_eq!(lost_with("EXT_unknown_thing"), "its effect");
        assert!(
            !SUPPORTED_EXTENSIONS
                .iter()
                .any(|e| lost_with(e) != "its effect")
        );
    }
}
