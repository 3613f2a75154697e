//! Real glTF files authored elsewhere (`../shared/gltf-samples/`, read in
//! place) rendered on the GPU and by the CPU reference. Magnified or
//! untextured models are held to the engine core tolerances; where textures
//! are minified (mip selection and trilinear blending are implementation-
//! specific), to FLIP mean <= 0.05. The measured errors are printed
//! (`accuracy gltf_*`) and recorded in the README.

use std::path::PathBuf;

use phong_engine::gltf::{SpawnOptions, load_gltf};
use phong_tests::Scene;

fn sample(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/gltf-samples")
        .join(rel)
}

/// Loads a sample, renders it both ways and returns the comparison.
fn render(rel: &str, name: &str) -> phong_tests::Comparison {
    let path = sample(rel);
    let scene = load_gltf(&path).unwrap_or_else(|e| panic!("{e}"));
    let (w, h) = (160, 120);
    let mut s = Scene::new(w, h);
    scene.spawn(
        &mut s.world,
        &SpawnOptions {
            aspect: w as f64 / h as f64,
            ..Default::default()
        },
    );
    let c = s.compare(name);
    let covered = c.reference.covered.iter().filter(|&&x| x).count();
    assert!(
        covered > (w * h / 20) as usize,
        "{name}: the model covers only {covered} pixels"
    );
    c
}

#[test]
fn box_untextured() {
    render("Box/glTF/Box.gltf", "gltf_box").assert_core_tolerances();
}

#[test]
fn box_vertex_colors() {
    render(
        "BoxVertexColors/glTF/BoxVertexColors.gltf",
        "gltf_box_vertex_colors",
    )
    .assert_core_tolerances();
}

#[test]
fn triangle_without_normals() {
    render("Triangle/glTF/Triangle.gltf", "gltf_triangle").assert_core_tolerances();
}

#[test]
fn specular_test() {
    // Many small spheres with textured specular: minified maps.
    render("SpecularTest/glTF/SpecularTest.gltf", "gltf_specular_test")
        .assert_within(1.0, 255, 0.05);
}

#[test]
fn texture_encoding_test() {
    render(
        "TextureEncodingTest/glTF/TextureEncodingTest.gltf",
        "gltf_texture_encoding",
    )
    .assert_within(1.0, 255, 0.05);
}

#[test]
fn two_sided_plane() {
    render(
        "TwoSidedPlane/glTF/TwoSidedPlane.gltf",
        "gltf_two_sided_plane",
    )
    .assert_within(1.0, 255, 0.05);
}

#[test]
fn metal_rough_spheres() {
    render(
        "MetalRoughSpheresNoTextures/glTF/MetalRoughSpheresNoTextures.gltf",
        "gltf_metal_rough_spheres",
    )
    .assert_core_tolerances();
}

#[test]
fn cameras_from_the_file() {
    render("Cameras/glTF/Cameras.gltf", "gltf_cameras").assert_core_tolerances();
}
