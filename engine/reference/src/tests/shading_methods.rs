//! Gouraud and flat shading against Phong and the model by hand: constant
//! values per triangle, the provoking vertex, perspective-correct sums,
//! two-sided back faces, and the shading override and per-object choice.

use std::collections::HashMap;

use super::*;
use crate::frame::render_frame;

/// Propagates transforms and renders with `method` forced (or not),
/// with the (object, triangle) of each pixel.
fn render_ids(
    world: &mut World,
    w: u32,
    h: u32,
    method: Option<ShadingMethod>,
) -> (ReferenceImage, Vec<(u32, u32)>) {
    let mut schedule = Schedule::default();
    schedule.add_systems(phong_core::transform::propagate_transforms);
    schedule.run(world);
    render_frame(world, w, h, method).unwrap()
}

fn shiny() -> PhongMaterial {
    PhongMaterial {
        shininess: 32.0,
        ..material()
    }
}

/// `(D, S)` of one point light without range or cone, by hand.
fn point_sums(
    light: DVec3,
    (kc, kl, kq): (f64, f64, f64),
    p: DVec3,
    n: DVec3,
    v: DVec3,
    shininess: f64,
) -> (f64, f64) {
    let to = light - p;
    let dist = to.length();
    let l = to / dist;
    let att = 1.0 / (kc + kl * dist + kq * dist * dist);
    let ndl = n.dot(l);
    let r = 2.0 * ndl * n - l;
    let spec = if ndl > SPEC_GATE {
        r.dot(v).max(0.0).powf(shininess)
    } else {
        0.0
    };
    (att * ndl.max(0.0), att * spec)
}

#[test]
fn flat_shading_is_constant_per_triangle_and_differs_from_phong() {
    let mut w = world(settings(0.1));
    perspective_camera(&mut w, DVec3::new(0.0, 1.0, 3.5), DVec3::ZERO, DVec3::Y);
    w.spawn((
        Mesh::new(uv_sphere(1.0, 12, 8)),
        shiny(),
        Transform {
            rotation: DQuat::from_rotation_y(0.2),
            ..Transform::default()
        },
    ));
    w.spawn((
        Light {
            attenuation: Attenuation {
                constant: 1.0,
                linear: 0.2,
                quadratic: 0.05,
            },
            ..Light::point()
        },
        Transform::from_translation(DVec3::new(1.5, 2.0, 2.0)),
    ));
    w.spawn((
        Light::directional(Vec3::new(-0.3, -1.0, -0.2)),
        Transform::default(),
    ));
    let (iw, ih) = (128u32, 128u32);
    let (flat, ids) = render_ids(&mut w, iw, ih, Some(ShadingMethod::Flat));
    let (phong, _) = render_ids(&mut w, iw, ih, Some(ShadingMethod::Phong));
    let mut seen: HashMap<(u32, u32), (DVec3, u32)> = HashMap::new();
    let mut differ = 0;
    for (i, &id) in ids.iter().enumerate() {
        if !flat.covered[i] || flat.mask[i] {
            continue;
        }
        let c = DVec3::from(flat.color[i]);
        let e = seen.entry(id).or_insert((c, 0));
        assert_close(flat.color[i], e.0, 1e-12, "one value per triangle");
        e.1 += 1;
        if !phong.mask[i] && (c - DVec3::from(phong.color[i])).abs().max_element() > 0.02 {
            differ += 1;
        }
    }
    let multi = seen.values().filter(|(_, n)| *n >= 3).count();
    assert!(
        multi > 30,
        "triangles with several unmasked pixels: {multi}"
    );
    assert!(differ > 200, "flat differs from Phong at {differ} pixels");
    // Every pixel next to another triangle's pixel is masked.
    for y in 0..ih as usize {
        for x in 0..iw as usize - 1 {
            let (i, j) = (y * iw as usize + x, y * iw as usize + x + 1);
            if flat.covered[i] && flat.covered[j] && ids[i] != ids[j] {
                assert!(flat.mask[i] && flat.mask[j], "flat edge at {x},{y}");
            }
        }
    }
}

#[test]
fn flat_shading_evaluates_the_first_vertex() {
    // One triangle, CCW seen from +Y; a point light near vertex 2 and
    // linear attenuation, so that every vertex sees a different value.
    let build = |indices: Vec<u32>| {
        let mut w = world(settings(0.1));
        ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
        let mesh = MeshData {
            positions: vec![[-1.0, 0.0, -1.0], [-1.0, 0.0, 1.0], [1.0, 0.0, -1.0]],
            // Tilted vertex normals: flat shading must not use them.
            normals: vec![[0.5, 1.0, 0.0], [0.0, 1.0, 0.5], [-0.5, 1.0, 0.0]],
            uv0: vec![[0.0, 0.0]; 3],
            indices,
            ..MeshData::default()
        };
        w.spawn((Mesh::new(mesh), shiny(), Transform::default()));
        w.spawn((
            Light {
                attenuation: Attenuation {
                    constant: 1.0,
                    linear: 1.0,
                    quadratic: 0.0,
                },
                ..Light::point()
            },
            Transform::from_translation(DVec3::new(0.8, 0.7, -0.8)),
        ));
        render_ids(&mut w, 32, 32, Some(ShadingMethod::Flat)).0
    };
    let m = shiny();
    let light = DVec3::new(0.8, 0.7, -0.8);
    let at = |p: DVec3| {
        // Orthographic: V = -forward = +Y; N = the face normal +Y.
        let (dd, ss) = point_sums(light, (1.0, 1.0, 0.0), p, DVec3::Y, DVec3::Y, 32.0);
        d(m.ambient) * A01 + d(m.diffuse) * dd + d(m.specular) * ss
    };
    let want0 = at(DVec3::new(-1.0, 0.0, -1.0));
    let want2 = at(DVec3::new(1.0, 0.0, -1.0));
    assert!((want0 - want2).abs().max_element() > 0.05);
    for (indices, want) in [(vec![0, 1, 2], want0), (vec![2, 0, 1], want2)] {
        let img = build(indices);
        let mut checked = 0;
        for i in 0..img.color.len() {
            if img.covered[i] && !img.mask[i] {
                assert_close(img.color[i], want, 1e-12, "provoking vertex");
                checked += 1;
            }
        }
        assert!(checked > 40, "{checked}");
    }
}

#[test]
fn gouraud_misses_a_highlight_between_the_vertices() {
    let mut w = world(settings(0.1));
    ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 6.0);
    w.spawn((Mesh::new(plane(4.0, 1)), shiny(), Transform::default()));
    let light = DVec3::new(0.0, 0.5, 0.0);
    w.spawn((Light::point(), Transform::from_translation(light)));
    let (gouraud, _) = render_ids(&mut w, 64, 64, Some(ShadingMethod::Gouraud));
    let (phong, _) = render_ids(&mut w, 64, 64, Some(ShadingMethod::Phong));
    let (g, p) = (
        DVec3::from(gouraud.pixel(32, 32)),
        DVec3::from(phong.pixel(32, 32)),
    );
    assert!(
        (g * 3.0).cmplt(p).all(),
        "Gouraud {g:?} is much darker than Phong {p:?}"
    );
    // All four corners see the same light: Gouraud is their value
    // everywhere.
    let m = shiny();
    let (dd, ss) = point_sums(
        light,
        (1.0, 0.0, 0.0),
        DVec3::new(2.0, 0.0, 2.0),
        DVec3::Y,
        DVec3::Y,
        32.0,
    );
    let want = d(m.ambient) * A01 + d(m.diffuse) * dd + d(m.specular) * ss;
    assert_close(gouraud.pixel(32, 32), want, 1e-12, "corner value");
    assert_close(gouraud.pixel(24, 40), want, 1e-12, "corner value");
}

#[test]
fn gouraud_equals_phong_where_the_lighting_is_affine() {
    let mut w = world(SceneSettings {
        exposure: 0.9,
        ..settings(0.2)
    });
    perspective_camera(
        &mut w,
        DVec3::new(1.0, 3.0, 4.0),
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::Y,
    );
    let mut mesh = plane(4.0, 3);
    mesh.colors = Some(
        mesh.positions
            .iter()
            .map(|p| [0.5 + p[0] * 0.1, 0.7, 0.5 - p[2] * 0.1, 1.0])
            .collect(),
    );
    let tex = texture(4, 4, |x, y| {
        [40 * x as u8 + 60, 200, 50 * y as u8 + 30, 255]
    });
    w.spawn((
        Mesh::new(mesh),
        PhongMaterial {
            specular: Vec3::ZERO,
            emission: Vec3::new(0.05, 0.0, 0.1),
            diffuse_map: Some(TextureRef {
                data: tex,
                uv_set: 0,
                transform: UvTransform::default(),
                srgb: true,
                sampler: Default::default(),
            }),
            ..material()
        },
        Transform::default(),
    ));
    w.spawn((
        Light {
            ambient: Vec3::splat(0.1),
            diffuse: Vec3::new(0.9, 0.8, 0.7),
            ..Light::directional(Vec3::new(0.3, -1.0, 0.5))
        },
        Transform::default(),
    ));
    let (gouraud, _) = render_ids(&mut w, 96, 96, Some(ShadingMethod::Gouraud));
    let (phong, _) = render_ids(&mut w, 96, 96, Some(ShadingMethod::Phong));
    let mut checked = 0;
    for i in 0..phong.color.len() {
        assert_eq!(gouraud.covered[i], phong.covered[i]);
        if phong.covered[i] && !phong.mask[i] && !gouraud.mask[i] {
            assert_close(
                gouraud.color[i],
                DVec3::from(phong.color[i]),
                1e-12,
                "affine",
            );
            checked += 1;
        }
    }
    assert!(checked > 2000, "{checked}");
}

#[test]
fn gouraud_interpolates_vertex_sums_perspective_correctly() {
    let mut w = world(settings(0.1));
    let eye = DVec3::new(0.5, 2.0, 3.0);
    perspective_camera(&mut w, eye, DVec3::ZERO, DVec3::Y);
    let m = PhongMaterial {
        shininess: 3.0,
        ..material()
    };
    w.spawn((Mesh::new(plane(4.0, 1)), m.clone(), Transform::default()));
    let light = DVec3::new(0.3, 0.6, -0.4);
    let att = (0.5, 0.5, 0.25);
    w.spawn((
        Light {
            attenuation: Attenuation {
                constant: att.0 as f32,
                linear: att.1 as f32,
                quadratic: att.2 as f32,
            },
            ..Light::point()
        },
        Transform::from_translation(light),
    ));
    let (iw, ih) = (64u32, 64u32);
    let (img, _) = render_ids(&mut w, iw, ih, Some(ShadingMethod::Gouraud));
    let view = View::from_world(&mut w, iw, ih).unwrap();
    let corners = [
        DVec3::new(-2.0, 0.0, -2.0),
        DVec3::new(2.0, 0.0, -2.0),
        DVec3::new(-2.0, 0.0, 2.0),
        DVec3::new(2.0, 0.0, 2.0),
    ];
    let sums = corners.map(|p| point_sums(light, att, p, DVec3::Y, (eye - p).normalize(), 3.0));
    let inv = view.clip_from_relative.inverse();
    let mut checked = 0;
    for y in (0..ih).step_by(3) {
        for x in (0..iw).step_by(3) {
            let i = (y * iw + x) as usize;
            if !img.covered[i] || img.mask[i] {
                continue;
            }
            let xn = 2.0 * (x as f64 + 0.5) / iw as f64 - 1.0;
            let yn = 1.0 - 2.0 * (y as f64 + 0.5) / ih as f64;
            let a = inv * DVec4::new(xn, yn, 1.0, 1.0);
            let b = inv * DVec4::new(xn, yn, 0.5, 1.0);
            let (a, b) = (a.truncate() / a.w, b.truncate() / b.w);
            let t = (-view.camera_position.y - a.y) / (b.y - a.y);
            let p = a + (b - a) * t + view.camera_position;
            // World barycentrics in triangle (0, 2, 1) or (1, 2, 3).
            let (u, v) = ((p.x + 2.0) / 4.0, (p.z + 2.0) / 4.0);
            let weights = if u + v <= 1.0 {
                [1.0 - u - v, u, v, 0.0]
            } else {
                [0.0, 1.0 - v, 1.0 - u, u + v - 1.0]
            };
            let (mut dd, mut ss) = (0.0, 0.0);
            for (wk, (dk, sk)) in weights.iter().zip(sums) {
                dd += wk * dk;
                ss += wk * sk;
            }
            let want = d(m.ambient) * A01 + d(m.diffuse) * dd + d(m.specular) * ss;
            assert_close(img.color[i], want, 1e-9, "perspective-correct sums");
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked}");
}

#[test]
fn shading_override_and_per_object_shading_are_honoured() {
    let mut w = world(settings(0.1));
    perspective_camera(&mut w, DVec3::new(0.0, 0.5, 4.5), DVec3::ZERO, DVec3::Y);
    w.insert_resource(RenderSettings {
        shading: ShadingMethod::Gouraud,
        ..RenderSettings::default()
    });
    // Left sphere: its own Shading(Flat); right: the settings' Gouraud.
    let left = w
        .spawn((
            Mesh::new(uv_sphere(1.0, 12, 8)),
            shiny(),
            Shading(ShadingMethod::Flat),
            Transform::from_translation(DVec3::new(-1.5, 0.0, 0.0)),
        ))
        .id();
    w.spawn((
        Mesh::new(uv_sphere(1.0, 12, 8)),
        shiny(),
        Transform::from_translation(DVec3::new(1.5, 0.0, 0.0)),
    ));
    w.spawn((
        Light::point(),
        Transform::from_translation(DVec3::new(0.0, 1.5, 2.5)),
    ));
    let (iw, ih) = (192u32, 128u32);
    let forced = |w: &mut World, m: ShadingMethod| render_ids(w, iw, ih, Some(m)).0;
    let flat = forced(&mut w, ShadingMethod::Flat);
    let gouraud = forced(&mut w, ShadingMethod::Gouraud);
    let phong = forced(&mut w, ShadingMethod::Phong);
    let own = render_ids(&mut w, iw, ih, None).0;
    let (mut left_differs, mut right_differs) = (0, 0);
    for y in 0..ih {
        for x in 0..iw {
            let i = (y * iw + x) as usize;
            let (want, other) = if x < iw / 2 {
                (&flat, &gouraud)
            } else {
                (&gouraud, &phong)
            };
            assert_eq!(own.color[i], want.color[i], "pixel {x},{y}");
            assert_eq!(own.mask[i], want.mask[i], "mask {x},{y}");
            let dc = (DVec3::from(want.color[i]) - DVec3::from(other.color[i]))
                .abs()
                .max_element();
            if !want.mask[i] && !other.mask[i] && dc > 0.01 {
                if x < iw / 2 {
                    left_differs += 1;
                } else {
                    right_differs += 1;
                }
            }
        }
    }
    assert!(
        left_differs > 50 && right_differs > 50,
        "{left_differs} {right_differs}"
    );
    // The settings' override beats both.
    w.resource_mut::<RenderSettings>().shading_override = Some(ShadingMethod::Phong);
    assert_eq!(render_ids(&mut w, iw, ih, None).0, phong);
    // Without settings or components: Phong.
    w.resource_mut::<RenderSettings>().shading_override = None;
    assert_ne!(render_ids(&mut w, iw, ih, None).0, phong);
    w.remove_resource::<RenderSettings>();
    w.entity_mut(left).remove::<Shading>();
    assert_eq!(render_ids(&mut w, iw, ih, None).0, phong);
    assert_eq!(render_reference(&mut w, iw, ih).unwrap(), phong);
}

#[test]
fn gouraud_and_flat_light_two_sided_back_faces_with_the_back_side() {
    let build = |two_sided: bool, mirror: bool, method: ShadingMethod| {
        let mut w = world(settings(0.1));
        ortho_camera(&mut w, DVec3::new(0.0, -10.0, 0.0), DVec3::Z, 6.0);
        let scale = if mirror {
            DVec3::new(1.0, -1.0, 1.0)
        } else {
            DVec3::ONE
        };
        w.spawn((
            Mesh::new(plane(4.0, 2)),
            PhongMaterial {
                two_sided,
                ..material()
            },
            Transform {
                scale,
                ..Transform::default()
            },
        ));
        // Travels up: lights the underside.
        w.spawn((Light::directional(Vec3::Y), Transform::default()));
        render_ids(&mut w, 32, 32, Some(method)).0
    };
    let m = material();
    // N = -Y on the underside, L = -Y, V = -Y: diff = 1, spec = 1.
    let want = d(m.ambient) * A01 + d(m.diffuse) + d(m.specular);
    for method in [ShadingMethod::Gouraud, ShadingMethod::Flat] {
        assert!(build(false, false, method).covered.iter().all(|&c| !c));
        for img in [build(true, false, method), build(false, true, method)] {
            let mut checked = 0;
            for i in 0..img.color.len() {
                if img.covered[i] && !img.mask[i] {
                    assert_close(img.color[i], want, 1e-12, "underside");
                    checked += 1;
                }
            }
            assert!(checked > 50, "{method:?}: {checked}");
        }
    }
}
