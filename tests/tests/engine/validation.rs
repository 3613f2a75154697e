//! Components a host spawns itself, checked by the same rules the loaders
//! apply (`phong_core::validate`): an invalid light or material is shown
//! neither by the GPU nor by the CPU reference, and every valid light a host
//! can spawn is shaded alike by both.

use glam::{DVec3, Vec3};
use phong_engine::components::*;
use phong_engine::gather::GatheredLights;
use phong_engine::validate;
use phong_tests::{Scene, build};

/// A sphere on a floor lit by one valid point light.
fn lit_scene() -> Scene {
    let mut s = Scene::new(160, 120);
    let w = &mut s.world;
    w.insert_resource(SceneSettings {
        ambient: Vec3::splat(0.03),
        ..Default::default()
    });
    build::perspective(
        w,
        DVec3::new(0.0, 2.0, 4.0),
        DVec3::new(0.0, 0.4, 0.0),
        50.0,
    );
    build::plane(w, 6.0, 4, build::material(0.7, 0.3, 16.0));
    build::sphere(
        w,
        DVec3::new(0.0, 0.6, 0.0),
        0.6,
        build::material(0.6, 0.5, 32.0),
    );
    let mut key = Light::point();
    key.diffuse = Vec3::new(1.0, 0.9, 0.8);
    key.ambient = Vec3::splat(0.05);
    build::point_light(w, DVec3::new(1.5, 2.5, 1.5), key);
    s
}

/// Spawns `bad` beside the valid light and checks that it breaks the rule
/// on `field`, is skipped by gathering, and changes neither the GPU frame
/// nor the reference.
fn not_shown(name: &str, bad: Light, field: &str) {
    let e = validate::light(&bad).expect_err("the light must be invalid");
    assert_eq!(e.field, field, "{e}");
    assert!(e.to_string().contains(field), "{e}");

    let mut clean = lit_scene();
    let gpu_clean = clean.gpu_linear();
    let ref_clean = clean.reference();

    let mut with_bad = lit_scene();
    build::point_light(&mut with_bad.world, DVec3::new(-0.8, 1.5, 1.0), bad);
    let gpu = with_bad.gpu_linear();
    let gathered = with_bad.world.resource::<GatheredLights>();
    assert_eq!(gathered.invalid, 1, "{name}: the invalid light is counted");
    assert_eq!(
        gathered.lights.len(),
        1,
        "{name}: only the valid light is packed"
    );
    assert!(
        gpu.iter().flatten().all(|c| c.is_finite()),
        "{name}: finite frame"
    );
    assert_eq!(gpu, gpu_clean, "{name}: the GPU frame shows no trace of it");
    let reference = with_bad.reference();
    assert_eq!(
        reference.color, ref_clean.color,
        "{name}: nor does the reference"
    );
    with_bad.compare(name).assert_core_tolerances();
}

#[test]
fn a_spot_light_with_a_100_degree_cutoff_is_not_shown() {
    let mut l = Light::point();
    l.kind = LightKind::Spot {
        direction: Vec3::NEG_Y,
        cone: SpotCone::Exponent {
            cutoff: 100f32.to_radians(),
            exponent: 2.0,
        },
    };
    l.diffuse = Vec3::splat(2.0);
    not_shown("invalid-spot-100", l, "kind.cone.cutoff");
}

#[test]
fn a_light_with_a_negative_kq_is_not_shown() {
    let mut l = Light::point();
    l.attenuation.quadratic = -0.5;
    l.diffuse = Vec3::splat(2.0);
    not_shown("invalid-negative-kq", l, "attenuation.quadratic");
}

#[test]
fn a_light_with_a_nan_colour_is_not_shown() {
    let mut l = Light::point();
    l.diffuse = Vec3::new(1.0, f32::NAN, 1.0);
    not_shown("invalid-nan-colour", l, "diffuse");
}

#[test]
fn an_object_with_an_invalid_material_is_drawn_by_neither() {
    let mut clean = lit_scene();
    let gpu_clean = clean.gpu_linear();
    let ref_clean = clean.reference();
    let mut s = lit_scene();
    let mut bad = build::material(0.5, 0.5, 8.0);
    bad.shininess = -3.0;
    assert_eq!(validate::material(&bad).unwrap_err().field, "shininess");
    build::sphere(&mut s.world, DVec3::new(-1.2, 0.4, 0.5), 0.4, bad);
    assert_eq!(s.gpu_linear(), gpu_clean);
    assert_eq!(s.reference().color, ref_clean.color);
}

/// The cone values where the packer and the reference used to disagree
/// (any cutoff past 90 degrees): every valid one is shaded alike, and the
/// 180-degree "no cone" equals a point light.
#[test]
fn valid_spot_cones_a_host_spawns_shade_alike() {
    for (name, cutoff) in [
        ("host-spot-90", std::f32::consts::FRAC_PI_2),
        ("host-spot-180", std::f32::consts::PI),
        ("host-spot-0", 0.0),
    ] {
        let mut s = lit_scene();
        let mut l = Light::point();
        l.kind = LightKind::Spot {
            direction: Vec3::new(0.3, -1.0, -0.2),
            cone: SpotCone::Exponent {
                cutoff,
                exponent: 4.0,
            },
        };
        l.diffuse = Vec3::new(0.6, 0.7, 1.0);
        assert!(validate::light(&l).is_ok(), "{name}");
        build::point_light(&mut s.world, DVec3::new(-0.8, 2.0, 1.0), l);
        s.compare(name).assert_core_tolerances();
        assert!(s.max_linear_error() <= 1e-3, "{name}");
    }
}
