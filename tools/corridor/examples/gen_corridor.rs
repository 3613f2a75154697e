//! Generates the corridor demo asset (glTF 2.0, `corridor.bin`, PNG
//! textures) with [`phong_corridor::generate`]:
//!
//! ```text
//! cargo run -p phong_corridor --example gen_corridor [-- OUT_DIR]
//! ```
//!
//! `OUT_DIR` defaults to `assets/corridor/` of the workspace. The output is
//! byte-identical on every run; a test keeps the committed files current.

use std::path::PathBuf;

fn main() {
    let dir = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/corridor"));
    phong_corridor::generate(&dir).expect("generate the corridor");
    println!("wrote the corridor into {}", dir.display());
}
