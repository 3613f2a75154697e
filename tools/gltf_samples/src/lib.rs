//! Where the tests find the Khronos glTF sample models.
//!
//! The models are authored elsewhere and read in place, never copied into
//! the project: they come from the folder the environment variable
//! `PHONG_GLTF_SAMPLES` names (a relative path is taken from the workspace
//! root), else from `../shared/gltf-samples` beside the workspace. Either
//! layout is accepted: this project's (the models at the top, published
//! ones under `wild/`) or a checkout of Khronos' glTF-Sample-Assets
//! `Models/` folder (every model at the top).
//!
//! A crate whose tests read the models calls [`build_script`] from its
//! `build.rs`: the script sets `cfg(gltf_samples)` when every model the
//! tests use is found, and the resolved folder in the compile-time variable
//! `PHONG_GLTF_SAMPLES_DIR` (empty when not found). Tests that need the
//! models carry `#[cfg_attr(not(gltf_samples), ignore = "...")]`, so cargo
//! lists them as ignored with the reason; `PHONG_REQUIRE_GLTF_SAMPLES=1`
//! (set by CI) turns a missing folder into a build error. At run time a
//! test resolves a file with [`Samples::at`] and [`Samples::file`].

use std::path::{Path, PathBuf};

/// The environment variable naming the samples folder.
pub const ENV_DIR: &str = "PHONG_GLTF_SAMPLES";
/// The environment variable that makes missing samples a build error.
pub const ENV_REQUIRE: &str = "PHONG_REQUIRE_GLTF_SAMPLES";
/// The compile-time variable [`build_script`] sets to the folder found.
pub const ENV_FOUND: &str = "PHONG_GLTF_SAMPLES_DIR";
/// The reason an ignored sample test gives.
pub const IGNORE_REASON: &str = "needs the Khronos sample models: see README";

/// The Khronos sample models the tests read (at the top of either layout).
pub const MODELS: [&str; 14] = [
    "Box",
    "BoxVertexColors",
    "Cameras",
    "Cube",
    "MetalRoughSpheresNoTextures",
    "OrientationTest",
    "SimpleMeshes",
    "SpecularTest",
    "TextureCoordinateTest",
    "TextureEncodingTest",
    "TextureSettingsTest",
    "Triangle",
    "TwoSidedPlane",
    "VertexColorTest",
];

/// Published models (under `wild/` in this project's layout, at the top of
/// a glTF-Sample-Assets checkout).
pub const WILD_MODELS: [&str; 4] = [
    "DamagedHelmet",
    "LightsPunctualLamp",
    "MultiUVTest",
    "NormalTangentTest",
];

/// A samples folder and where its published models are.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Samples {
    /// The folder holding [`MODELS`].
    pub root: PathBuf,
    /// The folder holding [`WILD_MODELS`]: `root/wild`, or `root` itself
    /// in a glTF-Sample-Assets checkout.
    pub wild: PathBuf,
}

impl Samples {
    /// The layout of the folder `root`.
    pub fn at(root: impl AsRef<Path>) -> Self {
        let root = root.as_ref().to_path_buf();
        let wild = root.join("wild");
        let wild = if wild.is_dir() { wild } else { root.clone() };
        Self { root, wild }
    }

    /// The folder of one model, published or not.
    pub fn model(&self, name: &str) -> PathBuf {
        if WILD_MODELS.contains(&name) {
            self.wild.join(name)
        } else {
            self.root.join(name)
        }
    }

    /// A file given as this project's layout names it (`Box/glTF/Box.gltf`,
    /// `wild/DamagedHelmet/glTF-Binary/DamagedHelmet.glb`).
    pub fn file(&self, rel: &str) -> PathBuf {
        match rel.strip_prefix("wild/") {
            Some(rest) => self.wild.join(rest),
            None => self.root.join(rel),
        }
    }

    /// Every model folder the tests read, in [`MODELS`] then
    /// [`WILD_MODELS`] order.
    pub fn all_models(&self) -> Vec<PathBuf> {
        MODELS
            .iter()
            .chain(&WILD_MODELS)
            .map(|m| self.model(m))
            .collect()
    }

    /// The models missing from this folder (none: the tests can run).
    pub fn missing(&self) -> Vec<&'static str> {
        MODELS
            .iter()
            .chain(&WILD_MODELS)
            .copied()
            .filter(|m| !self.model(m).is_dir())
            .collect()
    }
}

/// The folder the samples are looked for in: `dir` (the value of
/// [`ENV_DIR`], relative to `workspace`) or `shared/gltf-samples` beside
/// the workspace.
pub fn candidate(dir: Option<&str>, workspace: &Path) -> PathBuf {
    match dir.filter(|d| !d.is_empty()) {
        Some(d) => workspace.join(d),
        None => match workspace.parent() {
            Some(beside) => beside.join("shared/gltf-samples"),
            None => workspace.join("../shared/gltf-samples"),
        },
    }
}

/// The workspace root (this crate lives in `tools/gltf_samples`), without
/// `..` where the path can be resolved.
pub fn workspace_root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    root.canonicalize().unwrap_or(root)
}

/// What a `build.rs` does: prints cargo's directives (see the module docs).
///
/// # Panics
/// When [`ENV_REQUIRE`] is `1` and the samples are not all there: a build
/// error that names the folder and the models missing.
pub fn build_script() {
    println!("cargo::rustc-check-cfg=cfg(gltf_samples)");
    println!("cargo::rerun-if-env-changed={ENV_DIR}");
    println!("cargo::rerun-if-env-changed={ENV_REQUIRE}");
    let dir = std::env::var(ENV_DIR).ok();
    let folder = candidate(dir.as_deref(), &workspace_root());
    let folder = folder.canonicalize().unwrap_or(folder);
    let samples = Samples::at(&folder);
    let missing = samples.missing();
    let required = std::env::var(ENV_REQUIRE).is_ok_and(|v| v == "1");
    if missing.is_empty() {
        // A model edited in place rebuilds nothing; a folder replaced is
        // seen through its top-level entries.
        println!("cargo::rerun-if-changed={}", folder.display());
        println!("cargo::rustc-cfg=gltf_samples");
        println!("cargo::rustc-env={ENV_FOUND}={}", folder.display());
        return;
    }
    let why = if missing.len() == MODELS.len() + WILD_MODELS.len() {
        format!("{} has none of them", folder.display())
    } else {
        format!("{} lacks {}", folder.display(), missing.join(", "))
    };
    if required {
        panic!(
            "{ENV_REQUIRE}=1 but the Khronos glTF sample models are not all there: {why} \
             (set {ENV_DIR} to this project's gltf-samples folder or to a \
             glTF-Sample-Assets checkout's Models/ folder)"
        );
    }
    println!(
        "cargo::warning=glTF sample-model tests are ignored: {why} (set {ENV_DIR}; see README)"
    );
    println!("cargo::rustc-env={ENV_FOUND}=");
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(name: &str, models: &[&str]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("gltf_samples_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for m in models {
            std::fs::create_dir_all(dir.join(m)).unwrap();
        }
        dir
    }

    #[test]
    fn both_layouts_resolve_every_model() {
        let ours: Vec<String> = MODELS
            .iter()
            .map(|m| m.to_string())
            .chain(WILD_MODELS.iter().map(|m| format!("wild/{m}")))
            .collect();
        let ours_dir = folder("ours", &ours.iter().map(String::as_str).collect::<Vec<_>>());
        let khronos: Vec<&str> = MODELS.iter().chain(&WILD_MODELS).copied().collect();
        let khronos_dir = folder("khronos", &khronos);
        for dir in [&ours_dir, &khronos_dir] {
            let s = Samples::at(dir);
            assert!(
                s.missing().is_empty(),
                "{}: {:?}",
                dir.display(),
                s.missing()
            );
            assert_eq!(s.all_models().len(), 18);
        }
        let s = Samples::at(&ours_dir);
        assert_eq!(
            s.file("wild/DamagedHelmet/x.glb"),
            ours_dir.join("wild/DamagedHelmet/x.glb")
        );
        let k = Samples::at(&khronos_dir);
        assert_eq!(
            k.file("wild/DamagedHelmet/x.glb"),
            khronos_dir.join("DamagedHelmet/x.glb")
        );
        assert_eq!(
            k.file("Box/glTF/Box.gltf"),
            khronos_dir.join("Box/glTF/Box.gltf")
        );
        std::fs::remove_dir_all(&ours_dir).unwrap();
        std::fs::remove_dir_all(&khronos_dir).unwrap();
    }

    #[test]
    fn a_partial_or_absent_folder_names_what_is_missing() {
        let dir = folder("partial", &["Box", "Triangle"]);
        let missing = Samples::at(&dir).missing();
        assert_eq!(missing.len(), 16);
        assert!(missing.contains(&"DamagedHelmet") && !missing.contains(&"Box"));
        assert_eq!(Samples::at(dir.join("absent")).missing().len(), 18);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_variable_wins_and_is_taken_from_the_workspace() {
        let ws = Path::new("/ws");
        assert_eq!(candidate(Some("/abs/m"), ws), PathBuf::from("/abs/m"));
        assert_eq!(candidate(Some("m"), ws), PathBuf::from("/ws/m"));
        assert_eq!(
            candidate(Some(""), ws),
            PathBuf::from("/shared/gltf-samples")
        );
        assert_eq!(candidate(None, ws), PathBuf::from("/shared/gltf-samples"));
    }
}
