//! The model by hand: directional, point, spot and hard-range lights on
//! simple planes, the specular gate at a light on the surface, and a
//! four-light scene's sanity (finite, in range, partly masked).

use super::*;
use crate::shading::{BitLayout, Surface, shade};
use phong_core::light_model::{Kind, ModelLight, pow0};

#[test]
fn orthographic_plane_under_directional_light_matches_hand_computation() {
    let mut w = world(settings(0.1));
    ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 6.0);
    w.spawn((Mesh::new(plane(4.0, 2)), material(), Transform::default()));
    let dir = Vec3::new(0.3, -1.0, 0.5);
    w.spawn((
        Light {
            ambient: Vec3::splat(0.05),
            diffuse: Vec3::new(0.9, 0.8, 0.7),
            ..Light::directional(dir)
        },
        Transform::default(),
    ));
    let img = render(&mut w, 64, 48);
    let m = material();
    let l = -d(dir.normalize()).normalize();
    let ndl = l.y; // N = +Y
    let r = 2.0 * ndl * DVec3::Y - l;
    let spec = r.dot(DVec3::Y).powf(8.0); // V = +Y
    let want = d(m.ambient) * (A01 + 0.05f32 as f64)
        + d(m.diffuse) * d(Vec3::new(0.9, 0.8, 0.7)) * ndl
        + d(m.specular) * spec;
    let covered = img.covered.iter().filter(|&&c| c).count();
    assert_eq!(covered, 32 * 32, "the plane covers 32 x 32 pixels");
    let mut checked = 0;
    for i in 0..img.color.len() {
        if img.covered[i] && !img.mask[i] {
            assert_close(img.color[i], want, 1e-12, "lit plane");
            checked += 1;
        } else if !img.covered[i] && !img.mask[i] {
            assert_close(img.color[i], DVec3::ZERO, 0.0, "background");
        }
    }
    // Pixels within a pixel of the plane's border (x in 16..48, y in
    // 8..40) are masked, those 2 px inside are not: the internal edges of
    // the subdivided plane are continuous.
    for y in 0..48u32 {
        for x in 0..64u32 {
            let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
            let inside = (cx - 16.0).min(48.0 - cx).min(cy - 8.0).min(40.0 - cy);
            let i = (y * 64 + x) as usize;
            if inside.abs() <= 1.0 {
                assert!(img.mask[i], "border pixel {x},{y} masked");
            } else if inside >= 2.0 {
                assert!(!img.mask[i], "interior pixel {x},{y} not masked");
            }
        }
    }
    assert!(checked >= 28 * 28, "{checked}");
}

#[test]
fn point_light_attenuation_matches_hand_computation() {
    let mut w = world(settings(0.1));
    perspective_camera(
        &mut w,
        DVec3::new(0.0, 10.0, 0.0),
        DVec3::ZERO,
        DVec3::NEG_Z,
    );
    w.spawn((Mesh::new(plane(20.0, 3)), material(), Transform::default()));
    let pos = DVec3::new(0.0, 2.0, 0.0);
    let (kc, kl, kq) = (0.5, 0.25, 1.0);
    w.spawn((
        Light {
            attenuation: Attenuation {
                constant: kc as f32,
                linear: kl as f32,
                quadratic: kq as f32,
            },
            ..Light::point()
        },
        Transform::from_translation(pos),
    ));
    let img = render(&mut w, 65, 65);
    let view = View::from_world(&mut w, 65, 65).unwrap();
    let m = material();
    // Directly under the light: d = 2, N.L = 1, R = N = V: spec = 1.
    let att = 1.0 / (kc + kl * 2.0 + kq * 4.0);
    let want = d(m.ambient) * A01 + att * (d(m.diffuse) + d(m.specular));
    let i = 32 * 65 + 32;
    assert!(img.covered[i] && !img.mask[i]);
    assert_close(img.color[i], want, 1e-9, "under the light");
    // Elsewhere: intersect the pixel's ray with the plane by hand.
    let inv = view.clip_from_relative.inverse();
    for (x, y) in [(5u32, 9u32), (50, 20), (12, 60), (40, 33)] {
        let xn = 2.0 * (x as f64 + 0.5) / 65.0 - 1.0;
        let yn = 1.0 - 2.0 * (y as f64 + 0.5) / 65.0;
        let a = inv * DVec4::new(xn, yn, 1.0, 1.0);
        let b = inv * DVec4::new(xn, yn, 0.5, 1.0);
        let (a, b) = (a.truncate() / a.w, b.truncate() / b.w);
        let t = (-10.0 - a.y) / (b.y - a.y);
        let p = a + (b - a) * t + view.camera_position;
        let to = pos - p;
        let dist = to.length();
        let l = to / dist;
        let v = (view.camera_position - p).normalize();
        let r = 2.0 * l.y * DVec3::Y - l;
        let att = 1.0 / (kc + kl * dist + kq * dist * dist);
        let want = d(m.ambient) * A01
            + att * (d(m.diffuse) * l.y + d(m.specular) * r.dot(v).max(0.0).powf(8.0));
        let i = (y * 65 + x) as usize;
        assert!(img.covered[i] && !img.mask[i]);
        assert_close(img.color[i], want, 1e-9, "off-centre pixel");
    }
}

#[test]
fn hard_range_leaves_only_ambient_beyond_the_radius() {
    let mut w = world(settings(0.1));
    ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 8.0);
    w.spawn((Mesh::new(plane(8.0, 4)), material(), Transform::default()));
    let r = 2.0;
    w.spawn((
        Light {
            range: Some(LightRange {
                radius: r as f32,
                window: RangeWindow::Hard,
            }),
            ..Light::point()
        },
        Transform::from_translation(DVec3::new(0.0, 1.0, 0.0)),
    ));
    let (iw, ih) = (96, 96);
    let img = render(&mut w, iw, ih);
    let ambient = d(material().ambient) * A01;
    let (mut outside, mut inside, mut ring_masked) = (0, 0, 0);
    for y in 0..ih {
        for x in 0..iw {
            let i = (y * iw + x) as usize;
            let p = ortho_down_point(x, y, iw, ih, 8.0);
            let dist = (p - DVec3::Y).length();
            if (dist - r).abs() < 0.02 && img.mask[i] {
                ring_masked += 1;
            }
            if img.mask[i] || !img.covered[i] {
                continue;
            }
            if dist > r + 0.02 {
                assert_close(img.color[i], ambient, 1e-12, "beyond the range");
                outside += 1;
            } else if dist < r - 0.02 {
                let c = DVec3::from(img.color[i]);
                assert!(c.x > ambient.x + 0.01, "inside the range is lit: {c:?}");
                inside += 1;
            }
        }
    }
    assert!(outside > 1000 && inside > 500, "{outside} {inside}");
    assert!(
        ring_masked > 20,
        "the range boundary is masked: {ring_masked}"
    );
}

#[test]
fn light_on_the_surface_with_shininess_zero_gives_no_nan() {
    let mut w = world(settings(0.1));
    perspective_camera(&mut w, DVec3::new(0.0, 5.0, 0.0), DVec3::ZERO, DVec3::NEG_Z);
    w.spawn((
        Mesh::new(plane(10.0, 2)),
        PhongMaterial {
            shininess: 0.0,
            ..material()
        },
        Transform::default(),
    ));
    w.spawn((Light::point(), Transform::default()));
    let img = render(&mut w, 33, 33);
    assert!(img.color.iter().flatten().all(|c| c.is_finite()));
    // Away from the light, N.L = 0: no diffuse, and the gate keeps the
    // n = 0 highlight (0^0 = 1) off.
    let ambient = d(material().ambient) * A01;
    assert_close(img.pixel(3, 5), ambient, 1e-12, "in the light's plane");

    // Exactly at the light (d == 0): L = N, so diffuse and specular are
    // full (spec = 0^0... = 1 with n = 0).
    let light = ModelLight {
        kind: Kind::Point,
        pos: DVec3::new(1.0, 2.0, 3.0),
        i_d: DVec3::ONE,
        i_s: DVec3::ONE,
        kc: 1.0,
        kl: 0.0,
        kq: 0.0,
        range: None,
    };
    let s = Surface {
        p: light.pos,
        n: DVec3::Y,
        v: DVec3::X,
        c_a: DVec3::splat(0.1),
        c_d: DVec3::splat(0.5),
        c_s: DVec3::splat(0.25),
        emission: DVec3::ZERO,
        shininess: 0.0,
        alpha: 1.0,
        short_normal: false,
    };
    let layout = BitLayout { words: 1 };
    let got = shade(&[light], DVec3::ONE, 1.0, &s, layout, None);
    assert_close(
        got.to_array(),
        DVec3::splat(0.1 + 0.5 + 0.25),
        1e-15,
        "d = 0",
    );
    assert_eq!(pow0(0.0, 0.0), 1.0);
    assert_eq!(pow0(0.0, 2.0), 0.0);
}

#[test]
fn exponent_spot_cone_is_hard_and_its_edge_is_masked() {
    let mut w = world(settings(0.1));
    ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 8.0);
    w.spawn((Mesh::new(plane(8.0, 2)), material(), Transform::default()));
    let cutoff = 30f64.to_radians();
    w.spawn((
        Light {
            specular: Vec3::ZERO,
            ..Light::spot(Vec3::NEG_Y, cutoff as f32, 2.0)
        },
        Transform::from_translation(DVec3::new(0.0, 2.0, 0.0)),
    ));
    let (iw, ih) = (80, 80);
    let img = render(&mut w, iw, ih);
    let m = material();
    let ambient = d(m.ambient) * A01;
    let (mut inside, mut edge_masked) = (0, 0);
    for y in 0..ih {
        for x in 0..iw {
            let i = (y * iw + x) as usize;
            let p = ortho_down_point(x, y, iw, ih, 8.0);
            let l = (DVec3::new(0.0, 2.0, 0.0) - p).normalize();
            let s = l.y; // dot(spot_dir, -L) with spot_dir = -Y
            let edge = (s.acos() - cutoff).abs() < 0.01;
            if edge && img.mask[i] {
                edge_masked += 1;
            }
            if img.mask[i] || edge {
                continue;
            }
            let want = if s > cutoff.cos() {
                inside += 1;
                ambient + d(m.diffuse) * s * s * l.y
            } else {
                ambient
            };
            assert_close(img.color[i], want, 1e-9, "spot");
        }
    }
    assert!(inside > 200 && edge_masked > 10, "{inside} {edge_masked}");
}

#[test]
fn sphere_and_plane_with_four_lights_at_320x240() {
    let mut w = world(settings(0.05));
    perspective_camera(
        &mut w,
        DVec3::new(0.0, 2.0, 5.0),
        DVec3::new(0.0, 0.5, 0.0),
        DVec3::Y,
    );
    w.spawn((
        Mesh::new(uv_sphere(1.0, 32, 16)),
        material(),
        Transform {
            translation: DVec3::new(0.0, 1.0, 0.0),
            rotation: DQuat::from_rotation_y(0.3),
            scale: DVec3::ONE,
        },
    ));
    w.spawn((Mesh::new(plane(10.0, 4)), material(), Transform::default()));
    w.spawn((
        Light::directional(Vec3::new(-0.3, -1.0, -0.2)),
        Transform::default(),
    ));
    w.spawn((
        Light {
            attenuation: Attenuation::INVERSE_SQUARE,
            diffuse: Vec3::splat(4.0),
            ..Light::point()
        },
        Transform::from_translation(DVec3::new(2.0, 2.0, 1.0)),
    ));
    w.spawn((
        Light::spot(Vec3::new(0.0, -1.0, -0.3), 25f32.to_radians(), 4.0),
        Transform::from_translation(DVec3::new(-1.5, 3.0, 1.0)),
    ));
    w.spawn((
        Light {
            range: Some(LightRange {
                radius: 3.0,
                window: RangeWindow::Hard,
            }),
            ..Light::point()
        },
        Transform::from_translation(DVec3::new(1.0, 0.5, 2.0)),
    ));
    let mut schedule = Schedule::default();
    schedule.add_systems(phong_core::transform::propagate_transforms);
    schedule.run(&mut w);
    let start = std::time::Instant::now();
    let img = render_reference(&mut w, 320, 240).unwrap();
    let elapsed = start.elapsed();
    eprintln!(
        "reference 320x240, sphere 32x16 + plane, 4 lights: {:?}, masked {:.3}",
        elapsed,
        img.masked_fraction()
    );
    assert!(
        img.color
            .iter()
            .flatten()
            .all(|c| c.is_finite() && (0.0..=1.0).contains(c))
    );
    let covered = img.covered.iter().filter(|&&c| c).count() as f64 / img.covered.len() as f64;
    assert!(covered > 0.5, "covered {covered}");
    let f = img.masked_fraction();
    assert!(f > 0.005 && f < 0.25, "masked fraction {f}");
    assert_eq!(img.to_srgb8().len(), 320 * 240 * 4);
    assert_eq!(img.mask_rgba8().len(), 320 * 240 * 4);
    if std::env::var_os("REFERENCE_PNG").is_some() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target");
        image::save_buffer(
            dir.join("reference.png"),
            &img.to_srgb8(),
            320,
            240,
            image::ColorType::Rgba8,
        )
        .unwrap();
        image::save_buffer(
            dir.join("reference_mask.png"),
            &img.mask_rgba8(),
            320,
            240,
            image::ColorType::Rgba8,
        )
        .unwrap();
    }
}
