//! Fuzzes the glTF loader with arbitrary bytes as a .glb or .gltf file.
//! Any panic is a bug: every crash found is fixed and kept as an ordinary
//! test in tests/tests/engine/gltf_broken.rs or in engine/io/src/gltf/
//! (the tests of the step it broke).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("/nonexistent/fuzz.glb");
    let _ = phong_engine::gltf::load_gltf_slice(data, path);
});
