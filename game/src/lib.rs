//! The corridor demo, a host of the Phong engine: first-person walking with
//! collision ([`walk`]), the demo's World, toggles and bake ([`demo`]), keys
//! and input scripts ([`controls`]), the
//! HUD ([`hud`]), the window ([`window`]) and the headless mode ([`headless`]). The `phong`
//! binary (`src/main.rs`) starts the window, or runs the command line's
//! subcommands.

pub mod cli;
pub mod controls;
pub mod demo;
pub mod headless;
pub mod hud;
pub mod upscale;
pub mod walk;
pub mod window;

use std::path::{Path, PathBuf};

/// The repository the demo reads its assets from, wherever it is started:
/// the workspace it was built in when that still exists, else the nearest
/// folder above the executable that holds `assets/scenes/`, else the
/// current directory. The demo's default scene and cache resolve against
/// it; paths given on the command line stay relative to the current
/// directory, as a shell user expects.
pub fn repository_root() -> PathBuf {
    let built_in = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let has_assets = |d: &Path| d.join("assets/scenes").is_dir();
    if has_assets(&built_in) {
        return built_in.canonicalize().unwrap_or(built_in);
    }
    std::env::current_exe()
        .ok()
        .and_then(|exe| {
            exe.ancestors()
                .skip(1)
                .find(|d| has_assets(d))
                .map(Path::to_path_buf)
        })
        .unwrap_or_else(|| PathBuf::from("."))
}
