//! Each light type rendered on the GPU (lavapipe in CI) and by the f64 CPU
//! reference, compared on unmasked pixels at the engine core tolerances:
//! mean <= 0.5/255, max <= 2/255 (8-bit sRGB), FLIP mean <= 0.01, and in the
//! Rgba32Float target max absolute error <= 1e-3 (untextured scenes).

use glam::{DVec3, Vec3};
use phong_engine::components::*;
use phong_tests::{Scene, build};

/// A sphere on a floor seen in perspective, lit by `light` at `at`.
fn scene_with(light: Light, at: DVec3) -> Scene {
    let mut s = Scene::new(192, 144);
    let w = &mut s.world;
    w.insert_resource(SceneSettings {
        ambient: Vec3::splat(0.03),
        background: Vec3::new(0.02, 0.03, 0.05),
        ..Default::default()
    });
    build::perspective(
        w,
        DVec3::new(0.0, 1.6, 4.0),
        DVec3::new(0.0, 0.5, 0.0),
        50.0,
    );
    let mut floor = build::material(0.7, 0.3, 16.0);
    floor.ambient = Vec3::splat(0.5);
    build::plane(w, 8.0, 8, floor);
    let mut ball = build::material(0.6, 0.6, 48.0);
    ball.ambient = Vec3::splat(0.4);
    ball.diffuse = Vec3::new(0.8, 0.3, 0.2);
    build::sphere(w, DVec3::new(0.0, 0.6, 0.0), 0.6, ball);
    build::point_light(w, at, light);
    s
}

fn check(name: &str, light: Light, at: DVec3) {
    let mut s = scene_with(light, at);
    let c = s.compare(name);
    c.assert_core_tolerances();
    let e = s.max_linear_error();
    assert!(e <= 1e-3, "{name}: Rgba32Float max error {e:.2e} > 1e-3");
    // The light must actually light something, or the test proves nothing.
    let lit = c.reference.color.iter().filter(|p| p[0] > 0.2).count();
    assert!(lit > 500, "{name}: only {lit} lit pixels");
}

#[test]
fn directional_light() {
    let mut l = Light::directional(Vec3::new(-0.4, -1.0, -0.5));
    l.diffuse = Vec3::splat(0.9);
    l.specular = Vec3::splat(0.7);
    check("directional", l, DVec3::ZERO);
}

#[test]
fn point_light_with_attenuation() {
    let mut l = Light::point();
    l.attenuation = Attenuation {
        constant: 0.5,
        linear: 0.3,
        quadratic: 0.2,
    };
    l.diffuse = Vec3::new(1.5, 1.4, 1.2);
    check("point", l, DVec3::new(1.0, 1.8, 1.0));
}

#[test]
fn point_light_inverse_square_smooth_range() {
    let mut l = Light::point();
    l.attenuation = Attenuation::INVERSE_SQUARE;
    l.diffuse = Vec3::splat(4.0);
    l.specular = Vec3::splat(2.0);
    l.range = Some(LightRange {
        radius: 3.0,
        window: RangeWindow::Smooth,
    });
    check("point_smooth_range", l, DVec3::new(-0.8, 1.5, 0.8));
}

#[test]
fn spot_light_exponent_cone() {
    let mut l = Light::spot(Vec3::new(0.0, -1.0, -0.3), 30f32.to_radians(), 8.0);
    l.diffuse = Vec3::splat(1.2);
    check("spot_exponent", l, DVec3::new(0.0, 3.0, 1.0));
}

#[test]
fn spot_light_smooth_cone() {
    let mut l = Light::spot(Vec3::new(0.2, -1.0, -0.2), 0.0, 0.0);
    l.kind = LightKind::Spot {
        direction: Vec3::new(0.2, -1.0, -0.2).normalize(),
        cone: SpotCone::Smooth {
            inner: 15f32.to_radians(),
            outer: 35f32.to_radians(),
        },
    };
    l.diffuse = Vec3::splat(1.2);
    check("spot_smooth", l, DVec3::new(-0.5, 3.0, 0.8));
}

#[test]
fn spot_light_with_hard_range() {
    let mut l = Light::spot(Vec3::new(0.0, -1.0, 0.0), 60f32.to_radians(), 1.0);
    l.range = Some(LightRange {
        radius: 2.6,
        window: RangeWindow::Hard,
    });
    l.attenuation = Attenuation {
        constant: 1.0,
        linear: 0.1,
        quadratic: 0.0,
    };
    l.ambient = Vec3::splat(0.05);
    check("spot_hard_range", l, DVec3::new(0.3, 2.5, 0.3));
}

#[test]
fn orthographic_camera_uses_constant_view_vector() {
    let mut s = Scene::new(128, 128);
    let w = &mut s.world;
    build::top_down(w, 5.0, 3.0);
    build::sphere(w, DVec3::ZERO, 1.0, build::material(0.5, 0.8, 24.0));
    let mut l = Light::directional(Vec3::new(0.3, -1.0, -0.4));
    l.specular = Vec3::splat(0.9);
    w.spawn((l, Transform::default()));
    let c = s.compare("orthographic");
    c.assert_core_tolerances();
    assert!(s.max_linear_error() <= 1e-3);
}

#[test]
fn many_lights_of_mixed_kinds_and_mobility() {
    let mut s = scene_with(Light::directional(Vec3::NEG_Y), DVec3::ZERO);
    for i in 0..24 {
        let a = i as f64 / 24.0 * std::f64::consts::TAU;
        let mut l = Light::point();
        l.diffuse = Vec3::new(0.2, 0.15, 0.1) * (1.0 + (i % 3) as f32);
        l.specular = Vec3::splat(0.1);
        l.attenuation = Attenuation {
            constant: 1.0,
            linear: 0.5,
            quadratic: 0.5,
        };
        if i % 2 == 0 {
            l.mobility = Mobility::Static {
                mode: BakeMode::Baked,
                layer: LightLayer::Base,
            };
        }
        build::point_light(
            &mut s.world,
            DVec3::new(2.0 * a.cos(), 0.3 + (i % 4) as f64 * 0.4, 2.0 * a.sin()),
            l,
        );
    }
    s.compare("many_lights").assert_core_tolerances();
    assert!(s.max_linear_error() <= 1e-3);
}
