//! Generates the demo level (glTF 2.0, `level.bin`, PNG textures) with
//! [`phong_corridor::level::generate`]:
//!
//! ```text
//! cargo run -p phong_corridor --example gen_level [-- OUT_DIR]
//! ```
//!
//! `OUT_DIR` defaults to `assets/level/` of the workspace. The output is
//! byte-identical on every run; a test keeps the committed files current.

use std::path::PathBuf;

fn main() {
    let dir = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/level"));
    phong_corridor::level::generate(&dir).expect("generate the level");
    println!("wrote the level into {}", dir.display());
}
