//! Helpers of the scene loader's unit tests: scene text around one item
//! (a light, spot, material, object, camera or glTF entry), parsing a
//! string as a scene file, and the assertion that an error names the file,
//! the item and the field.
//!
//! The text comes from each test; the helpers pass it to
//! `parse_scene_str` as `FILE` (or as a file in `assets/scenes/`, so that
//! relative paths reach the shipped assets) and hand back the result.

use std::path::{Path, PathBuf};

use super::{LoadedScene, SceneError, parse_scene_str};

/// The label of scenes parsed from strings in these tests.
pub(super) const FILE: &str = "virtual/test_scene.ron";

pub(super) fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes")
}

pub(super) fn parse(text: &str) -> Result<LoadedScene, SceneError> {
    parse_scene_str(text, Path::new(FILE))
}

/// Asserts that `text` is rejected as an invalid value of `item`'s
/// `field`, and that the message names the file, the item and the field.
#[track_caller]
pub(super) fn assert_invalid(text: &str, want_item: &str, want_field: &str) -> String {
    let e = match parse(text) {
        Ok(_) => panic!("accepted an invalid scene:\n{text}"),
        Err(e) => e,
    };
    let msg = e.to_string();
    match &e {
        SceneError::Invalid {
            file, item, field, ..
        } => {
            assert_eq!(file, FILE, "{msg}");
            assert_eq!(item, want_item, "{msg}");
            assert_eq!(field, want_field, "{msg}");
        }
        other => panic!("expected an invalid-value error, got: {other}"),
    }
    assert!(
        msg.starts_with(&format!("{FILE}: {want_item}: {want_field} = ")),
        "{msg}"
    );
    msg
}

pub(super) fn light(fields: &str) -> String {
    format!("Scene(lights: [(name: \"lamp\", {fields})])")
}

pub(super) fn spot(cone: &str) -> String {
    light(&format!("kind: Spot(direction: [0, -1, 0], cone: {cone})"))
}

pub(super) fn material(fields: &str) -> String {
    format!(
        "Scene(materials: {{ \"mat\": ({fields}) }}, \
         objects: [(name: \"obj\", mesh: Cube(size: 1), material: \"mat\")])"
    )
}

pub(super) fn object(fields: &str) -> String {
    format!("Scene(objects: [(name: \"obj\", {fields})])")
}

pub(super) fn camera(fields: &str) -> String {
    format!("Scene(camera: ({fields}))")
}

pub(super) const LIGHT: &str = "light \"lamp\"";

pub(super) const MAT: &str = "material \"mat\"";

pub(super) const OBJ: &str = "object \"obj\"";

/// A scene in assets/scenes/ referencing the corridor with `fields`.
pub(super) fn corridor(fields: &str) -> String {
    format!(
        "Scene(materials: {{ \"brass\": (diffuse: [0.6, 0.45, 0.2]) }}, \
         gltf: [(path: \"../corridor/corridor.gltf\", {fields})])"
    )
}

pub(super) fn parse_in_scenes(text: &str) -> Result<LoadedScene, SceneError> {
    parse_scene_str(text, &scenes_dir().join("virtual.ron"))
}

pub(super) const CORRIDOR: &str = "gltf \"../corridor/corridor.gltf\"";

/// Like `assert_invalid`, for scenes resolved in assets/scenes/.
#[track_caller]
pub(super) fn assert_gltf_invalid(text: &str, want_field: &str) -> String {
    let file = scenes_dir().join("virtual.ron");
    let e = match parse_in_scenes(text) {
        Ok(_) => panic!("accepted an invalid scene:\n{text}"),
        Err(e) => e,
    };
    let msg = e.to_string();
    let SceneError::Invalid { item, field, .. } = &e else {
        panic!("expected an invalid-value error, got: {msg}")
    };
    assert_eq!(
        (item.as_str(), field.as_str()),
        (CORRIDOR, want_field),
        "{msg}"
    );
    assert!(
        msg.starts_with(&format!("{}: {CORRIDOR}: {want_field} = ", file.display())),
        "{msg}"
    );
    msg
}

pub(super) fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("phong_scene_{tag}_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
