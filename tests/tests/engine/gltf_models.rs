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

const W: u32 = 160;
const H: u32 = 120;

/// A sample loaded and spawned into a GPU scene of W x H, as `phong render
/// FILE` does (its camera or a framing one, its lights or the default rig).
fn spawned(rel: &str) -> (phong_engine::gltf::GltfScene, Scene) {
    let path = sample(rel);
    let scene = load_gltf(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut s = Scene::new(W, H);
    scene.spawn(
        &mut s.world,
        &SpawnOptions {
            aspect: W as f64 / H as f64,
            ..Default::default()
        },
    );
    (scene, s)
}

/// Loads a sample, renders it both ways and returns the comparison.
fn render(rel: &str, name: &str) -> phong_tests::Comparison {
    let (w, h) = (W, H);
    let (_, mut s) = spawned(rel);
    let c = s.compare(name);
    let covered = c.reference.covered.iter().filter(|&&x| x).count();
    assert!(
        covered > (w * h / 20) as usize,
        "{name}: the model covers only {covered} pixels"
    );
    c
}

#[test]
// Measured on llvmpipe (Mesa 25.0.7): mean 0.013/255, max 1/255, FLIP 0.0018.
fn box_untextured() {
    render("Box/glTF/Box.gltf", "gltf_box").assert_core_tolerances();
}

#[test]
// Measured: mean 0.013/255, max 1/255, FLIP 0.0021.
fn box_vertex_colors() {
    render(
        "BoxVertexColors/glTF/BoxVertexColors.gltf",
        "gltf_box_vertex_colors",
    )
    .assert_core_tolerances();
}

#[test]
// No NORMAL attribute: flat normals. Measured: mean 0.000/255, max 0/255, FLIP 0.0000.
fn triangle_without_normals() {
    render("Triangle/glTF/Triangle.gltf", "gltf_triangle").assert_core_tolerances();
}

#[test]
// Measured: mean 0.030/255, max 4/255 (minified label textures), FLIP 0.0007.
fn specular_test() {
    // Many small spheres with textured specular: minified maps.
    render("SpecularTest/glTF/SpecularTest.gltf", "gltf_specular_test")
        .assert_within(1.0, 255, 0.05);
}

#[test]
// Measured: mean 0.003/255, max 2/255, FLIP 0.0002.
fn texture_encoding_test() {
    render(
        "TextureEncodingTest/glTF/TextureEncodingTest.gltf",
        "gltf_texture_encoding",
    )
    .assert_within(1.0, 255, 0.05);
}

#[test]
// Measured: mean 0.028/255, max 1/255, FLIP 0.0024.
fn two_sided_plane() {
    render(
        "TwoSidedPlane/glTF/TwoSidedPlane.gltf",
        "gltf_two_sided_plane",
    )
    .assert_within(1.0, 255, 0.05);
}

#[test]
// Measured: mean 0.000/255, max 0/255, FLIP 0.0000 (28% masked: many silhouettes).
fn metal_rough_spheres() {
    render(
        "MetalRoughSpheresNoTextures/glTF/MetalRoughSpheresNoTextures.gltf",
        "gltf_metal_rough_spheres",
    )
    .assert_core_tolerances();
}

#[test]
// The file's first camera. Measured: mean 0.000/255, max 0/255, FLIP 0.0000.
fn cameras_from_the_file() {
    render("Cameras/glTF/Cameras.gltf", "gltf_cameras").assert_core_tolerances();
}

#[test]
// glTF samplers: REPEAT, CLAMP_TO_EDGE and MIRRORED_REPEAT per axis on
// tiled quads (UVs beyond [0, 1]). Minified label textures. Measured on
// llvmpipe: mean 0.053/255, max 9/255, FLIP 0.0021.
fn texture_settings_test() {
    render(
        "TextureSettingsTest/glTF/TextureSettingsTest.gltf",
        "gltf_texture_settings",
    )
    .assert_within(1.0, 255, 0.05);
}

/// A published model from `wild/` rendered on the GPU as `phong render
/// FILE` does (its camera or a framing one, its lights with the viewer
/// exposure, or the default rig), against the reference, and judged as a
/// viewer would: under 5% of the model's pixels saturated (any channel at
/// 254 or more), and its lit surfaces not black (at least half the model's
/// pixels above 8/255 in some channel).
fn wild(rel: &str, name: &str) -> phong_tests::Comparison {
    let (w, h) = (W, H);
    let (scene, mut s) = spawned(&format!("wild/{rel}"));
    if let (Some(e), Some(a)) = (scene.viewer_exposure(), scene.viewer_ambient()) {
        let mut settings = s
            .world
            .resource_mut::<phong_engine::components::SceneSettings>();
        settings.exposure = e;
        settings.ambient = glam::Vec3::splat(a);
    }
    let c = s.compare(name);
    let covered: Vec<&[u8]> = c
        .gpu
        .chunks(4)
        .zip(&c.reference.covered)
        .filter(|(_, cov)| **cov)
        .map(|(p, _)| p)
        .collect();
    assert!(
        covered.len() > (w * h / 20) as usize,
        "{name}: the model covers {} px",
        covered.len()
    );
    let saturated = covered
        .iter()
        .filter(|p| p[..3].iter().any(|&v| v >= 254))
        .count();
    let lit = covered
        .iter()
        .filter(|p| p[..3].iter().any(|&v| v > 8))
        .count();
    let n = covered.len() as f64;
    eprintln!(
        "wild {name}: {:.1}% saturated, {:.1}% lit of {} px",
        100.0 * saturated as f64 / n,
        100.0 * lit as f64 / n,
        covered.len()
    );
    assert!(
        (saturated as f64) < 0.05 * n,
        "{name}: {saturated} of {n} pixels saturated"
    );
    assert!(
        (lit as f64) >= 0.5 * n,
        "{name}: only {lit} of {n} pixels lit"
    );
    c
}

#[test]
// JPEG textures (baseline), metal-rough with textures, emission, default rig.
fn wild_damaged_helmet() {
    wild(
        "DamagedHelmet/glTF-Binary/DamagedHelmet.glb",
        "gltf_wild_damaged_helmet",
    )
    .assert_within(1.0, 255, 0.05);
}

#[test]
// Photometric point and spot lights (1.5 to 180 cd within the lamp's
// 0.5 m): the viewer exposure keeps them from blowing the frame out.
fn wild_lights_punctual_lamp() {
    wild(
        "LightsPunctualLamp/glTF/LightsPunctualLamp.gltf",
        "gltf_wild_lamp",
    )
    .assert_within(1.0, 255, 0.05);
}

#[test]
// A fully metallic cube (metallicFactor absent means 1) under the default
// rig: black in diffuse, it shows its base colour texture through the
// ambient response and its highlights; the emissive logo reads TEXCOORD_1.
fn wild_multi_uv_test() {
    wild("MultiUVTest/glTF/MultiUVTest.gltf", "gltf_wild_multi_uv").assert_within(1.0, 255, 0.05);
}
