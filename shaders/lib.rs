//! The engine's WGSL sources: every shader the engine compiles is a file in
//! this folder, embedded here at compile time.
//!
//! Data comes from the `.wgsl` files beside this one; it goes to
//! `phong_render` (the forward pass is composed from [`PHONG`] and
//! [`FORWARD`] with a generated constants header and `#ifdef` defs; the
//! lightmap composite is [`COMPOSITE`] as it is) and, for hot reload, to a
//! host that watches [`dir`] and reads [`FILES`] from it again.

use std::path::Path;

/// The shared Phong terms: the light block and `light_terms`.
pub const PHONG: &str = include_str!("phong.wgsl");
/// The forward pass entry points (composed after [`PHONG`]).
pub const FORWARD: &str = include_str!("forward.wgsl");
/// The lightmap composite: the weighted sum of a bake's light layers.
pub const COMPOSITE: &str = include_str!("composite.wgsl");

/// Every shader file, by name, with its built-in source: what hot reload
/// watches and reads.
pub const FILES: [(&str, &str); 3] = [
    ("phong.wgsl", PHONG),
    ("forward.wgsl", FORWARD),
    ("composite.wgsl", COMPOSITE),
];

/// This folder in the source tree (where a host in the workspace finds the
/// files to edit while it runs).
pub fn dir() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_wgsl_file_in_the_folder_is_listed_and_embedded() {
        let mut on_disk: Vec<String> = std::fs::read_dir(dir())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".wgsl"))
            .collect();
        on_disk.sort();
        let mut listed: Vec<String> = FILES.iter().map(|(n, _)| n.to_string()).collect();
        listed.sort();
        assert_eq!(on_disk, listed);
        for (name, source) in FILES {
            assert_eq!(
                std::fs::read_to_string(dir().join(name)).unwrap(),
                source,
                "{name}"
            );
        }
    }
}
