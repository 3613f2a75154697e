//! Each material feature on the GPU versus the f64 CPU reference, at the
//! engine core tolerances (see light_types.rs). Textured scenes use smooth
//! 16x16 textures (neighbouring texels within 0.12 of the range), magnified
//! on screen so mip 0 is sampled: mip selection and trilinear blending are
//! implementation-specific, and lavapipe filters with 8-bit weights.

use std::sync::Arc;

use glam::{DVec3, Vec2, Vec3};
use phong_engine::components::*;
use phong_engine::mesh;
use phong_tests::{Scene, build};

/// A lit scene (perspective camera, directional + point light) with a
/// floor and a cube and a sphere in material `m`.
fn scene(m: PhongMaterial) -> Scene {
    let mut s = Scene::new(192, 144);
    let w = &mut s.world;
    w.insert_resource(SceneSettings {
        ambient: Vec3::splat(0.1),
        background: Vec3::new(0.05, 0.05, 0.08),
        ..Default::default()
    });
    build::perspective(
        w,
        DVec3::new(0.3, 1.4, 3.2),
        DVec3::new(0.0, 0.4, 0.0),
        55.0,
    );
    build::plane(w, 6.0, 4, build::material(0.5, 0.2, 8.0));
    w.spawn((
        Mesh::new(mesh::cube(0.8)),
        m.clone(),
        Transform {
            translation: DVec3::new(-0.7, 0.42, 0.0),
            rotation: glam::DQuat::from_rotation_y(0.5),
            scale: DVec3::ONE,
        },
    ));
    build::sphere(w, DVec3::new(0.7, 0.55, 0.2), 0.55, m);
    let mut sun = Light::directional(Vec3::new(-0.3, -1.0, -0.6));
    sun.diffuse = Vec3::splat(0.6);
    sun.specular = Vec3::splat(0.6);
    w.spawn((sun, Transform::default()));
    let mut lamp = Light::point();
    lamp.attenuation = Attenuation {
        constant: 1.0,
        linear: 0.2,
        quadratic: 0.3,
    };
    lamp.diffuse = Vec3::new(0.9, 0.8, 0.6);
    lamp.specular = Vec3::splat(0.8);
    lamp.ambient = Vec3::splat(0.05);
    build::point_light(w, DVec3::new(1.2, 1.6, 1.4), lamp);
    s
}

fn base() -> PhongMaterial {
    PhongMaterial {
        ambient: Vec3::new(0.4, 0.5, 0.6),
        diffuse: Vec3::new(0.7, 0.5, 0.3),
        specular: Vec3::new(0.6, 0.6, 0.5),
        shininess: 32.0,
        ..Default::default()
    }
}

fn tex(seed: u32) -> TextureRef {
    TextureRef::srgb(build::smooth_texture(16, seed))
}

fn check(name: &str, m: PhongMaterial, untextured_float_check: bool) {
    let mut s = scene(m);
    s.compare(name).assert_core_tolerances();
    if untextured_float_check {
        let e = s.max_linear_error();
        assert!(e <= 1e-3, "{name}: Rgba32Float max error {e:.2e} > 1e-3");
    }
}

#[test]
fn colours_and_shininess() {
    check("colours", base(), true);
}

#[test]
fn shininess_zero_and_high() {
    let mut m = base();
    m.shininess = 0.0;
    m.specular = Vec3::splat(0.1);
    check("shininess_0", m, true);
    let mut m = base();
    m.shininess = 128.0;
    check("shininess_128", m, true);
}

#[test]
fn emission() {
    let mut m = base();
    m.emission = Vec3::new(0.3, 0.1, 0.0);
    check("emission", m, true);
}

#[test]
fn diffuse_map() {
    let mut m = base();
    m.diffuse_map = Some(tex(1));
    check("diffuse_map", m, false);
}

#[test]
fn specular_map_and_gloss_from_alpha() {
    let mut m = base();
    m.specular_map = Some(tex(2));
    check("specular_map", m.clone(), false);
    m.gloss_from_specular_alpha = true;
    check("gloss_from_specular_alpha", m, false);
}

#[test]
fn emission_map() {
    let mut m = base();
    m.emission = Vec3::splat(0.4);
    m.emission_map = Some(tex(3));
    check("emission_map", m, false);
}

#[test]
fn ambient_map_replaces_the_diffuse_map_in_the_ambient_term() {
    let mut m = base();
    m.diffuse_map = Some(tex(1));
    m.ambient_map = Some(tex(6));
    check("ambient_map", m.clone(), false);
    // The term it feeds: with the lights' diffuse and specular gone (a
    // glTF metal seen under ambient light only), the frame is
    // c_a * tex_a * A, the ambient map's picture, not the diffuse map's.
    let mut metal = m.clone();
    metal.diffuse = Vec3::ZERO;
    metal.specular = Vec3::ZERO;
    let mut a = scene(metal.clone());
    let with_map = a.compare("ambient_map_only");
    with_map.assert_core_tolerances();
    metal.ambient_map = None;
    let without = scene(metal).reference();
    let differ = with_map
        .reference
        .color
        .iter()
        .zip(&without.color)
        .filter(|(x, y)| (x[0] - y[0]).abs() > 2.0 / 255.0)
        .count();
    assert!(
        differ > 100,
        "the ambient map changes the ambient term ({differ} px differ)"
    );
    let lit = with_map
        .gpu
        .chunks(4)
        .filter(|p| p[..3].iter().any(|&v| v > 8))
        .count();
    assert!(lit > 100, "ambient light shows a diffuse-black material");
}

#[test]
fn linear_texture_and_uv_transform() {
    let mut m = base();
    let mut t = tex(4);
    t.srgb = false;
    t.transform = UvTransform {
        offset: Vec2::new(0.25, -0.1),
        rotation: 30f32.to_radians(),
        scale: Vec2::new(1.5, 0.75),
    };
    m.diffuse_map = Some(t);
    check("linear_uv_transform", m, false);
}

#[test]
fn clamp_and_mirrored_repeat_wrap_modes() {
    // u' = 3u - 1 spans [-1, 2]: a clamped u edge and a mirrored v. A 4x4
    // texture keeps the tripled texel rate magnified on the foreshortened
    // faces (16 texels reach minification there, where mip blending is
    // implementation-specific: 4/255 with repeat wrap too).
    let mut m = base();
    let mut t = TextureRef::srgb(build::smooth_texture(4, 5));
    t.transform = UvTransform {
        offset: Vec2::new(-1.0, -1.0),
        rotation: 0.0,
        scale: Vec2::splat(3.0),
    };
    t.sampler = SamplerSettings {
        wrap_u: WrapMode::ClampToEdge,
        wrap_v: WrapMode::MirroredRepeat,
        ..Default::default()
    };
    m.diffuse_map = Some(t);
    check("wrap_clamp_mirror", m, false);
}

#[test]
fn nearest_magnification() {
    // Nearest filtering jumps at texel boundaries, and a pixel whose sample
    // point lies within rounding of a boundary may pick either texel on the
    // GPU (the mask knows only geometric edges). A ramp whose neighbouring
    // texels differ by 1/255 (linear data) keeps such a pick within the
    // core tolerances while each texel still shows as a flat block.
    let mut rgba8 = Vec::new();
    for y in 0..16u32 {
        for x in 0..16u32 {
            let v = (96 + x + y) as u8;
            rgba8.extend([v, 255 - v, v / 2 + 40, 255]);
        }
    }
    let data = Arc::new(TextureData {
        label: "ramp".into(),
        width: 16,
        height: 16,
        rgba8,
    });
    let mut m = base();
    let mut t = TextureRef::srgb(data);
    t.srgb = false;
    t.sampler = SamplerSettings {
        mag_filter: FilterMode::Nearest,
        ..Default::default()
    };
    m.diffuse_map = Some(t);
    check("nearest_magnification", m, false);
}

#[test]
fn all_maps_together() {
    let mut m = base();
    m.diffuse_map = Some(tex(5));
    m.specular_map = Some(tex(6));
    m.emission = Vec3::splat(0.1);
    m.emission_map = Some(tex(7));
    check("all_maps", m, false);
}

#[test]
fn second_uv_set_and_vertex_colours() {
    let mut s = scene(base());
    let mut data = mesh::plane(1.5, 2);
    // uv1 is uv0 mirrored; vertex colours vary smoothly.
    data.uv1 = Some(data.uv0.iter().map(|uv| [1.0 - uv[0], uv[1]]).collect());
    data.colors = Some(
        data.positions
            .iter()
            .map(|p| [0.5 + p[0] * 0.3, 0.7, 0.5 - p[2] * 0.3, 1.0])
            .collect(),
    );
    let mut m = base();
    let mut t = tex(8);
    t.uv_set = 1;
    m.diffuse_map = Some(t);
    s.world.spawn((
        Mesh(Arc::new(data)),
        m,
        Transform::from_translation(DVec3::new(0.0, 0.01, 1.2)),
    ));
    s.compare("uv1_vertex_colors").assert_core_tolerances();
}

#[test]
fn alpha_mask_discards_below_cutoff() {
    let mut m = base();
    m.diffuse_map = Some(tex(9));
    m.alpha_mode = AlphaMode::Mask { cutoff: 0.8 };
    m.two_sided = true;
    let mut s = scene(m);
    let c = s.compare("alpha_mask");
    c.assert_core_tolerances();
}

#[test]
fn alpha_blend_over_the_opaque_pass() {
    let mut m = base();
    m.alpha = 0.5;
    m.alpha_mode = AlphaMode::Blend;
    check("alpha_blend", m, false);
}

#[test]
fn two_sided_back_faces_are_lit_with_the_flipped_normal() {
    let mut s = scene(base());
    let mut m = base();
    m.two_sided = true;
    // A plane seen from below: only its back face is visible.
    s.world.spawn((
        Mesh::new(mesh::plane(1.0, 1)),
        m,
        Transform {
            translation: DVec3::new(0.0, 1.2, 0.8),
            rotation: glam::DQuat::from_rotation_x(2.6),
            scale: DVec3::ONE,
        },
    ));
    s.compare("two_sided").assert_core_tolerances();
    assert!(s.max_linear_error() <= 1e-3);
}

#[test]
fn exposure_and_tone_mapping() {
    let mut s = scene(base());
    s.world.insert_resource(SceneSettings {
        ambient: Vec3::splat(0.2),
        exposure: 2.5,
        tone_mapping: ToneMapping::Reinhard,
        background: Vec3::ZERO,
    });
    s.compare("tone_mapping").assert_core_tolerances();
    assert!(s.max_linear_error() <= 1e-3);
}

#[test]
fn mirrored_non_uniform_object_keeps_front_faces_and_lighting() {
    let mut s = scene(base());
    s.world.spawn((
        Mesh::new(mesh::uv_sphere(0.3, 32, 16)),
        base(),
        Transform {
            translation: DVec3::new(0.0, 1.2, 0.5),
            rotation: glam::DQuat::IDENTITY,
            scale: DVec3::new(-1.0, 1.5, 1.0),
        },
    ));
    s.compare("mirrored").assert_core_tolerances();
    assert!(s.max_linear_error() <= 1e-3);
}

#[test]
fn msaa_matches_the_reference_inside_surfaces() {
    let mut s = scene(base());
    s.world.resource_mut::<RenderSettings>().msaa = 4;
    // MSAA only changes edge pixels, which the mask skips.
    s.compare("msaa4").assert_core_tolerances();
}
