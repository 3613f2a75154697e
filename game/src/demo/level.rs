//! The demo's level file: what the demo reads beside a scene (the
//! headless walk, the lamp bank, the patrols and the fittings).
//!
//! Data comes from `assets/demo/<scene file name>` (RON, every field
//! optional, the file too), found from the scene's path; it goes to
//! [`Demo::new_with_level`](super::Demo::new_with_level), which finds the
//! named lights and meshes in the World, and to the headless walk.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};

/// What the demo reads with a scene, from the file of the same name in the
/// `demo` folder beside the scene's folder (`assets/scenes/level.ron` ->
/// `assets/demo/level.ron`; every field optional, the file too): the
/// headless walk, the lamp bank the bank key switches, and the lights that
/// patrol.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemoLevel {
    /// Waypoints (x, z, metres) of the scripted walk, from the player's
    /// start (the active camera).
    pub walk: Vec<[f64; 2]>,
    /// The light layer (a group of the scene's `light_layers`) the bank key
    /// switches.
    pub bank: Option<String>,
    /// Lights that move back and forth.
    pub patrols: Vec<PatrolPath>,
    /// Lamp fittings whose emission follows a light layer's weight (a
    /// bank switched off goes dark, a flickering lamp's fitting flickers).
    pub fittings: Vec<Fitting>,
}

/// Emissive geometry that follows a light layer: every primitive of the
/// named glTF mesh has its material's emission scaled by the layer's
/// weight each frame.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fitting {
    /// The glTF mesh's name.
    pub mesh: String,
    /// A group of the scene's `light_layers`.
    pub layer: String,
}

/// A patrol: the named light moves from where the scene puts it to `to`
/// and back.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatrolPath {
    /// The light's name.
    pub light: String,
    /// The far end, world space, metres.
    pub to: [f64; 3],
    /// Seconds for one way.
    pub seconds: f64,
}

impl DemoLevel {
    /// The level file of `scene`: `../demo/<file name>` from its folder.
    pub fn path(scene: &Path) -> PathBuf {
        let name = scene.file_name().unwrap_or_default();
        // The folder above the scene's, lexically (`..` only where the
        // scene's folder is the current one).
        let up = match scene.parent() {
            Some(d) if !d.as_os_str().is_empty() => {
                d.parent().map_or(d.join(".."), Path::to_path_buf)
            }
            _ => PathBuf::from(".."),
        };
        up.join("demo").join(name)
    }

    /// Reads the level file of `scene` (none: nothing to walk, no bank, no
    /// patrol). Errors name the file and the field.
    pub fn load(scene: &Path) -> Result<Self> {
        let path = Self::path(scene);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Self::default()),
            Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        };
        let level: Self = ron::from_str(&text).map_err(|e| anyhow!("{}:{e}", path.display()))?;
        for p in &level.patrols {
            let finite = p.to.iter().all(|v| v.is_finite());
            if !(finite && p.seconds.is_finite() && p.seconds > 0.0) {
                return Err(anyhow!(
                    "{}: patrol of {:?}: `to` must be finite and `seconds` positive",
                    path.display(),
                    p.light
                ));
            }
        }
        if let Some(w) = level.walk.iter().find(|w| !w.iter().all(|v| v.is_finite())) {
            return Err(anyhow!(
                "{}: walk: waypoint {w:?} is not finite",
                path.display()
            ));
        }
        Ok(level)
    }
}
