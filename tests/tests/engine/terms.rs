//! Tests built to fail when one term of the model is wrong. Each measures a
//! property of the GPU frame (Rgba32Float target, linear values) against a
//! closed form, not against the reference renderer.

use glam::{DVec3, DVec4, Vec3};
use phong_engine::components::*;
use phong_tests::{Scene, build};

const W: u32 = 160;
const H: u32 = 160;

/// Pixel (x, y) of a world point seen by the active camera.
fn project(s: &mut Scene, p: DVec3) -> (f64, f64) {
    s.update();
    let v = phong_engine::view::View::from_world(&mut s.world, s.size.0, s.size.1).unwrap();
    let clip: DVec4 = v.clip_from_relative * (p - v.camera_position).extend(1.0);
    let ndc = clip.truncate() / clip.w;
    (
        (ndc.x * 0.5 + 0.5) * s.size.0 as f64,
        (0.5 - ndc.y * 0.5) * s.size.1 as f64,
    )
}

fn at(img: &[[f32; 4]], x: f64, y: f64) -> [f32; 4] {
    let (x, y) = (x.floor() as usize, y.floor() as usize);
    img[y * W as usize + x]
}

/// Bilinear interpolation between pixel centres (red channel).
fn bilinear(img: &[[f32; 4]], x: f64, y: f64) -> f64 {
    let (fx, fy) = (x - 0.5, y - 0.5);
    let (x0, y0) = (fx.floor(), fy.floor());
    let (tx, ty) = (fx - x0, fy - y0);
    let p = |dx: f64, dy: f64| img[(y0 + dy) as usize * W as usize + (x0 + dx) as usize][0] as f64;
    (p(0.0, 0.0) * (1.0 - tx) + p(1.0, 0.0) * tx) * (1.0 - ty)
        + (p(0.0, 1.0) * (1.0 - tx) + p(1.0, 1.0) * tx) * ty
}

fn argmax(img: &[[f32; 4]]) -> (f64, f64) {
    let (i, _) = img
        .iter()
        .enumerate()
        .max_by(|a, b| a.1[0].total_cmp(&b.1[0]))
        .unwrap();
    ((i % W as usize) as f64 + 0.5, (i / W as usize) as f64 + 0.5)
}

/// A finely subdivided floor lit by one point light, only the given terms.
fn floor_scene(c_d: f32, c_s: f32, light_at: DVec3) -> Scene {
    let mut s = Scene::new(W, H);
    let mut m = build::material(c_d, c_s, 200.0);
    m.ambient = Vec3::ZERO;
    build::plane(&mut s.world, 10.0, 16, m);
    let mut l = Light::point();
    l.diffuse = Vec3::splat(0.9);
    l.specular = Vec3::splat(0.9);
    l.attenuation = Attenuation {
        constant: 1.0,
        linear: 0.05,
        quadratic: 0.0,
    };
    build::point_light(&mut s.world, light_at, l);
    s
}

#[test]
fn moving_only_the_camera_moves_the_highlight_as_reflect_predicts() {
    let light = DVec3::new(0.4, 1.5, -0.3);
    let mirrored = DVec3::new(light.x, -light.y, light.z);
    let mut spec = floor_scene(0.0, 1.0, light);
    let mut diff = floor_scene(1.0, 0.0, light);
    let eyes = [DVec3::new(0.0, 2.0, 3.0), DVec3::new(-1.5, 1.2, 2.5)];
    let surface_points = [DVec3::new(-0.5, 0.0, 0.2), DVec3::new(0.6, 0.0, 0.5)];
    let mut diffuse_seen: Vec<Vec<f64>> = vec![];
    for (k, eye) in eyes.iter().enumerate() {
        for s in [&mut spec, &mut diff] {
            if k == 0 {
                build::perspective(&mut s.world, *eye, DVec3::ZERO, 60.0);
            } else {
                let mut q = s.world.query::<(&Camera, &mut Transform)>();
                let (_, mut t) = q.single_mut(&mut s.world).unwrap();
                *t = Transform::from_translation(*eye).looking_at(DVec3::ZERO, DVec3::Y);
            }
        }
        // The mirror point: where the line from the eye to the mirrored
        // light crosses the floor; there R . V = 1, the peak of (R . V)^n.
        let t = eye.y / (eye.y - mirrored.y);
        let peak = *eye + (mirrored - *eye) * t;
        let predicted = project(&mut spec, peak);
        let img = spec.gpu_linear();
        let found = argmax(&img);
        let err = ((found.0 - predicted.0).powi(2) + (found.1 - predicted.1).powi(2)).sqrt();
        assert!(
            err <= 1.0,
            "eye {k}: highlight at {found:?}, reflect() predicts {predicted:?}"
        );
        let img = diff.gpu_linear();
        diffuse_seen.push(
            surface_points
                .iter()
                .map(|p| {
                    let (x, y) = project(&mut diff, *p);
                    bilinear(&img, x, y)
                })
                .collect(),
        );
    }
    for (a, b) in diffuse_seen[0].iter().zip(&diffuse_seen[1]) {
        assert!(
            (a - b).abs() <= 1.0 / 255.0,
            "diffuse at a fixed surface point changed with the camera: {a} vs {b}"
        );
    }
}

/// Top-down orthographic view of a floor, one point light at height `h`
/// above the origin, diffuse only: pixel = att(d) * spot * h / d.
fn top_down_point(h: f64, light: Light) -> (Scene, Vec<[f32; 4]>) {
    let mut s = Scene::new(W, H);
    build::top_down(&mut s.world, 5.0, 6.0);
    let mut m = build::material(1.0, 0.0, 1.0);
    m.ambient = Vec3::splat(1.0);
    build::plane(&mut s.world, 8.0, 8, m);
    build::point_light(&mut s.world, DVec3::new(0.0, h, 0.0), light);
    let img = s.gpu_linear();
    (s, img)
}

/// Floor point under pixel (x, y) for the top-down camera (6 m tall view).
fn floor_point(x: f64, y: f64) -> DVec3 {
    let scale = 6.0 / H as f64;
    DVec3::new(
        (x - W as f64 / 2.0) * scale,
        0.0,
        (y - H as f64 / 2.0) * scale,
    )
}

#[test]
fn attenuation_along_a_plane_matches_the_formula() {
    let (kc, kl, kq) = (1.0, 0.5, 0.25);
    let h = 0.5;
    let mut l = Light::point();
    l.attenuation = Attenuation {
        constant: kc,
        linear: kl,
        quadratic: kq,
    };
    l.specular = Vec3::ZERO;
    let (_, img) = top_down_point(h, l);
    let y = H as f64 / 2.0 + 0.5;
    let mut checked = 0;
    for x in (W / 2..W - 2).map(|x| x as f64 + 0.5) {
        let p = floor_point(x, y);
        let d = (DVec3::new(0.0, h, 0.0) - p).length();
        let cos = h / d;
        let expect = cos / (kc as f64 + kl as f64 * d + kq as f64 * d * d);
        let got = at(&img, x, y)[0] as f64;
        assert!(
            (got - expect).abs() <= 1e-3,
            "d = {d:.3}: got {got:.5}, 1/(kc + kl d + kq d^2) * cos = {expect:.5}"
        );
        checked += 1;
    }
    assert!(checked > 50);
}

#[test]
fn spot_edge_sits_at_the_cutoff_and_the_exponent_shapes_the_falloff() {
    let h = 1.0;
    for (cutoff_deg, exponent) in [(30.0f64, 0.0f32), (40.0, 4.0), (55.0, 20.0)] {
        let mut l = Light::spot(Vec3::NEG_Y, (cutoff_deg as f32).to_radians(), exponent);
        l.specular = Vec3::ZERO;
        let (_, img) = top_down_point(h, l);
        let edge = h * cutoff_deg.to_radians().tan(); // metres from the axis
        let y = H as f64 / 2.0 + 0.5;
        for x in (W / 2..W).map(|x| x as f64 + 0.5) {
            let p = floor_point(x, y);
            let rho = p.length();
            let d = (DVec3::new(0.0, h, 0.0) - p).length();
            let s = h / d; // cos of the angle to the spot axis
            let got = at(&img, x, y)[0] as f64;
            let pixel = 6.0 / H as f64;
            if rho < edge - pixel {
                let expect = s.powf(exponent as f64) * s; // att = 1, times N.L
                assert!(
                    (got - expect).abs() <= 1e-3,
                    "cutoff {cutoff_deg}, exponent {exponent}, rho {rho:.3}: {got} vs s^e*cos = {expect}"
                );
            } else if rho > edge + pixel {
                assert!(
                    got.abs() <= 1e-6,
                    "lit outside the cone at rho {rho:.3}: {got}"
                );
            }
        }
    }
}

fn emissive_scene(light_scale: f32) -> Vec<[f32; 4]> {
    let mut s = Scene::new(W, H);
    build::top_down(&mut s.world, 5.0, 4.0);
    let mut m = build::material(0.0, 0.0, 8.0);
    m.emission = Vec3::new(0.6, 0.3, 0.1);
    build::sphere(&mut s.world, DVec3::ZERO, 1.5, m);
    let mut l = Light::point();
    l.diffuse = Vec3::splat(light_scale);
    l.specular = Vec3::splat(light_scale);
    l.ambient = Vec3::splat(light_scale);
    build::point_light(&mut s.world, DVec3::new(0.5, 3.0, 0.5), l);
    s.gpu_linear()
}

#[test]
fn emission_is_unchanged_by_lights() {
    let a = emissive_scene(0.0);
    let b = emissive_scene(5.0);
    assert_eq!(a, b);
    assert!(a.iter().any(|p| (p[0] - 0.6).abs() < 1e-6));
}

#[test]
fn ambient_is_not_attenuated() {
    let value = |distance: f64| {
        let mut l = Light::point();
        l.diffuse = Vec3::ZERO;
        l.specular = Vec3::ZERO;
        l.ambient = Vec3::splat(0.3);
        l.attenuation = Attenuation {
            constant: 1.0,
            linear: 1.0,
            quadratic: 10.0,
        };
        let (_, img) = top_down_point(distance, l);
        at(&img, W as f64 / 2.0, H as f64 / 2.0)[0]
    };
    let near = value(0.5);
    let far = value(4.0);
    assert!(
        (near - 0.3).abs() < 1e-6 && (far - 0.3).abs() < 1e-6,
        "{near} {far}"
    );
}

#[test]
fn a_disabled_light_changes_nothing() {
    let render = |with_disabled: bool| {
        let mut s = floor_scene(0.8, 0.5, DVec3::new(0.0, 1.0, 0.0));
        build::perspective(&mut s.world, DVec3::new(0.0, 2.0, 3.0), DVec3::ZERO, 60.0);
        if with_disabled {
            let mut l = Light::point();
            l.enabled = false;
            l.ambient = Vec3::ONE;
            l.diffuse = Vec3::splat(10.0);
            build::point_light(&mut s.world, DVec3::new(0.5, 0.5, 0.5), l);
        }
        s.gpu_linear()
    };
    assert_eq!(render(false), render(true));
}

#[test]
fn beyond_a_hard_range_only_the_lights_ambient_remains() {
    let r = 1.5;
    let mut l = Light::point();
    l.range = Some(LightRange {
        radius: r as f32,
        window: RangeWindow::Hard,
    });
    l.ambient = Vec3::splat(0.2);
    l.specular = Vec3::ZERO;
    let h = 0.5;
    let (_, img) = top_down_point(h, l);
    let mut outside = 0;
    let mut inside = 0;
    for y in (0..H).step_by(7).map(|y| y as f64 + 0.5) {
        for x in (0..W).step_by(7).map(|x| x as f64 + 0.5) {
            let d = (DVec3::new(0.0, h, 0.0) - floor_point(x, y)).length();
            let got = at(&img, x, y)[0];
            if d > r + 0.05 {
                assert!((got - 0.2).abs() < 1e-6, "d = {d}: {got} != ambient 0.2");
                outside += 1;
            } else if d < r - 0.05 {
                assert!(got > 0.2 + 1e-3, "inside the range only ambient at d = {d}");
                inside += 1;
            }
        }
    }
    assert!(outside > 50 && inside > 20);
}

/// The same floor with only one light term on, with and without a map.
fn with_map(c_d: f32, c_s: f32, emission: f32, map: &str) -> Vec<[f32; 4]> {
    let mut s = floor_scene(c_d, c_s, DVec3::new(0.2, 1.0, 0.1));
    build::perspective(&mut s.world, DVec3::new(0.0, 1.5, 2.0), DVec3::ZERO, 60.0);
    let t = TextureRef::srgb(build::smooth_texture(32, 11));
    let mut q = s.world.query::<&mut PhongMaterial>();
    for mut m in q.iter_mut(&mut s.world) {
        m.shininess = 16.0;
        m.emission = Vec3::splat(emission);
        match map {
            "diffuse" => m.diffuse_map = Some(t.clone()),
            "specular" => m.specular_map = Some(t.clone()),
            "emission" => m.emission_map = Some(t.clone()),
            _ => {}
        }
    }
    s.gpu_linear()
}

fn differs(a: &[[f32; 4]], b: &[[f32; 4]]) -> bool {
    a.iter().zip(b).any(|(p, q)| (p[0] - q[0]).abs() > 1e-3)
}

#[test]
fn each_map_modulates_its_own_term_only() {
    // Diffuse map: changes the diffuse term, not specular or emission.
    let none_d = with_map(1.0, 0.0, 0.0, "");
    assert!(differs(&none_d, &with_map(1.0, 0.0, 0.0, "diffuse")));
    let none_s = with_map(0.0, 1.0, 0.0, "");
    assert_eq!(none_s, with_map(0.0, 1.0, 0.0, "diffuse"));
    // Specular map: changes specular only.
    assert!(differs(&none_s, &with_map(0.0, 1.0, 0.0, "specular")));
    assert_eq!(none_d, with_map(1.0, 0.0, 0.0, "specular"));
    // Emission map: changes emission only.
    let none_e = with_map(0.0, 0.0, 0.5, "");
    assert!(differs(&none_e, &with_map(0.0, 0.0, 0.5, "emission")));
    assert_eq!(none_d, with_map(1.0, 0.0, 0.0, "emission"));
}
