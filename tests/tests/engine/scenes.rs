//! Every shipped example scene renders on the GPU and matches the CPU
//! reference. These scenes minify their textures on the far floor, where
//! mip selection and trilinear blending are implementation-specific, so the
//! bound is the perceptual one for minified textures (FLIP mean <= 0.05)
//! plus mean <= 1/255; the strict core tolerances are asserted by
//! light_types.rs and materials.rs on magnified textures.

use std::path::PathBuf;

use phong_engine::components::RenderSettings;
use phong_tests::Scene;

fn check(file: &str) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../assets/scenes")
        .join(file);
    let loaded = phong_engine::scene::load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
    let (w, h) = (loaded.render.width, loaded.render.height);
    let mut s = Scene::new(w, h);
    loaded.spawn(&mut s.world);
    assert_eq!(
        *s.world.resource::<RenderSettings>(),
        loaded.render,
        "the scene's render settings are in force"
    );
    let c = s.compare(&format!("scene_{file}"));
    c.assert_within(1.0, 255, 0.05);
    assert!(c.reference.covered.iter().filter(|&&x| x).count() > (w * h / 4) as usize);
}

#[test]
fn showcase() {
    check("showcase.ron");
}

#[test]
fn lights() {
    check("lights.ron");
}

#[test]
fn textures() {
    check("textures.ron");
}
