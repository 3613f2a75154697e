//! Real glTF files authored elsewhere (the Khronos sample models, found
//! by `phong_gltf_samples`: `PHONG_GLTF_SAMPLES` or `../shared/gltf-samples/`,
//! read in place) rendered on the GPU and by the CPU reference. Magnified or
//! untextured models are held to the engine core tolerances; where textures
//! are minified (mip selection and trilinear blending are implementation-
//! specific), to FLIP mean <= 0.05. The measured errors are printed
//! (`accuracy gltf_*`) and recorded in the README.

use std::path::PathBuf;

use phong_engine::gltf::{SpawnOptions, load_gltf};
use phong_tests::Scene;

/// A sample file as this project's layout names it, wherever the build
/// script found the models (`phong_gltf_samples`; without them these tests
/// are ignored).
fn sample(rel: &str) -> PathBuf {
    phong_gltf_samples::Samples::at(env!("PHONG_GLTF_SAMPLES_DIR")).file(rel)
}

const W: u32 = 160;
const H: u32 = 120;

/// A sample loaded and spawned into a GPU scene of `w` x `h`, as `phong render
/// FILE` does (its camera or a framing one, its lights or the default rig).
fn spawned_at(rel: &str, (w, h): (u32, u32)) -> (phong_engine::gltf::GltfScene, Scene) {
    let path = sample(rel);
    let scene = load_gltf(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut s = Scene::new(w, h);
    scene.spawn(
        &mut s.world,
        &SpawnOptions {
            aspect: w as f64 / h as f64,
            ..Default::default()
        },
    );
    (scene, s)
}

/// Loads a sample, renders it both ways and returns the comparison.
fn render(rel: &str, name: &str) -> phong_tests::Comparison {
    render_at(rel, name, (W, H))
}

/// [`render`] at another size (models of many small parts: their insides
/// must be larger than the mask's reach to be compared).
fn render_at(rel: &str, name: &str, (w, h): (u32, u32)) -> phong_tests::Comparison {
    let (_, mut s) = spawned_at(rel, (w, h));
    let c = s.compare(name);
    let covered = c.reference.covered.iter().filter(|&&x| x).count();
    assert!(
        covered > (w * h / 20) as usize,
        "{name}: the model covers only {covered} pixels"
    );
    c
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
// Measured on llvmpipe (Mesa 25.0.7): mean 0.013/255, max 1/255, FLIP 0.0018.
fn box_untextured() {
    render("Box/glTF/Box.gltf", "gltf_box").assert_core_tolerances();
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
// Measured: mean 0.013/255, max 1/255, FLIP 0.0021.
fn box_vertex_colors() {
    render(
        "BoxVertexColors/glTF/BoxVertexColors.gltf",
        "gltf_box_vertex_colors",
    )
    .assert_core_tolerances();
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
// No NORMAL attribute: flat normals. Measured: mean 0.000/255, max 0/255, FLIP 0.0000.
fn triangle_without_normals() {
    render("Triangle/glTF/Triangle.gltf", "gltf_triangle").assert_core_tolerances();
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
// Measured: mean 0.030/255, max 4/255 (minified label textures), FLIP 0.0007.
fn specular_test() {
    // Many small spheres with textured specular: minified maps.
    render("SpecularTest/glTF/SpecularTest.gltf", "gltf_specular_test")
        .assert_within(1.0, 255, 0.05);
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
// Measured: mean 0.003/255, max 2/255, FLIP 0.0002.
fn texture_encoding_test() {
    render(
        "TextureEncodingTest/glTF/TextureEncodingTest.gltf",
        "gltf_texture_encoding",
    )
    .assert_within(1.0, 255, 0.05);
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
// Measured: mean 0.028/255, max 1/255, FLIP 0.0024.
fn two_sided_plane() {
    render(
        "TwoSidedPlane/glTF/TwoSidedPlane.gltf",
        "gltf_two_sided_plane",
    )
    .assert_within(1.0, 255, 0.05);
}

/// Moves the scene's camera to look at its mesh nearest the centre of all
/// meshes, from `radii` of that mesh's radius away along +z.
fn close_up(s: &mut Scene, radii: f64) {
    use glam::DVec3;
    use phong_engine::components::{Camera, GlobalTransform, Mesh, Transform};
    s.update();
    let mut meshes = s.world.query::<(&Mesh, &GlobalTransform)>();
    let spheres: Vec<(DVec3, f64)> = meshes
        .iter(&s.world)
        .map(|(m, g)| {
            let points: Vec<DVec3> =
                m.0.positions
                    .iter()
                    .map(|p| g.0.transform_point3(DVec3::from(p.map(f64::from))))
                    .collect();
            let centre = points.iter().copied().sum::<DVec3>() / points.len() as f64;
            let radius = points
                .iter()
                .map(|p| p.distance(centre))
                .fold(0.0, f64::max);
            (centre, radius)
        })
        .collect();
    let middle = spheres.iter().map(|s| s.0).sum::<DVec3>() / spheres.len() as f64;
    let (centre, radius) = spheres
        .iter()
        .copied()
        .min_by(|a, b| a.0.distance(middle).total_cmp(&b.0.distance(middle)))
        .expect("a mesh");
    let mut cameras = s.world.query::<(&mut Camera, &mut Transform)>();
    for (mut camera, mut t) in cameras.iter_mut(&mut s.world) {
        *camera = Camera::perspective(45f64.to_radians(), radius * 0.1, radius * 100.0);
        *t = Transform::from_translation(centre + DVec3::Z * radius * radii)
            .looking_at(centre, DVec3::Y);
    }
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
// Whole, each sphere is 25 pixels across at 320 x 240 and its ~10,600
// triangles are sub-pixel: the mask (neighbouring pixels on triangles that
// share no vertex) takes every sphere. So the frame compared is one sphere
// close up, among its neighbours.
// Measured: mean 0.028/255, max 1/255, FLIP 0.0012 (6,700 pixels of geometry
// compared).
fn metal_rough_spheres() {
    let name = "gltf_metal_rough_spheres";
    let (_, mut s) = spawned_at(
        "MetalRoughSpheresNoTextures/glTF/MetalRoughSpheresNoTextures.gltf",
        (160, 120),
    );
    close_up(&mut s, 3.0);
    let c = s.compare(name);
    eprintln!(
        "{name}: {} pixels with geometry compared",
        c.compared_geometry()
    );
    c.assert_core_tolerances();
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
// The file's first camera. Measured: mean 0.000/255, max 0/255, FLIP 0.0000.
fn cameras_from_the_file() {
    render("Cameras/glTF/Cameras.gltf", "gltf_cameras").assert_core_tolerances();
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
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
    wild_at(rel, name, (W, H))
}

/// [`wild`] at another size.
fn wild_at(rel: &str, name: &str, (w, h): (u32, u32)) -> phong_tests::Comparison {
    let (scene, mut s) = spawned_at(&format!("wild/{rel}"), (w, h));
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
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
// JPEG textures (baseline), metal-rough with textures, emission, default rig.
fn wild_damaged_helmet() {
    wild(
        "DamagedHelmet/glTF-Binary/DamagedHelmet.glb",
        "gltf_wild_damaged_helmet",
    )
    .assert_within(1.0, 255, 0.05);
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
// Photometric point and spot lights (1.5 to 180 cd within the lamp's
// 0.5 m): the viewer exposure keeps them from blowing the frame out.
fn wild_lights_punctual_lamp() {
    wild_at(
        "LightsPunctualLamp/glTF/LightsPunctualLamp.gltf",
        "gltf_wild_lamp",
        (320, 240),
    )
    .assert_within(1.0, 255, 0.05);
}

#[test]
#[cfg_attr(
    not(gltf_samples),
    ignore = "needs the Khronos sample models: see README"
)]
// A fully metallic cube (metallicFactor absent means 1) under the default
// rig: black in diffuse, it shows its base colour texture through the
// ambient response and its highlights; the emissive logo reads TEXCOORD_1.
fn wild_multi_uv_test() {
    wild("MultiUVTest/glTF/MultiUVTest.gltf", "gltf_wild_multi_uv").assert_within(1.0, 255, 0.05);
}
