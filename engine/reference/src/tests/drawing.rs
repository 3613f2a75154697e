//! The draw rules: back-face culling and two-sided materials, alpha masks
//! and blending order, a shared edge drawn once, textured frames (sRGB
//! decoding, filtering, mips), and the errors of a frame that cannot be
//! rendered.

use super::*;
use phong_core::texture::srgb_to_linear;

#[test]
fn back_faces_are_culled_unless_two_sided_and_then_lit_with_the_flipped_normal() {
    let build = |two_sided: bool, mirror: bool| {
        let mut w = world(settings(0.1));
        ortho_camera(&mut w, DVec3::new(0.0, -10.0, 0.0), DVec3::Z, 6.0);
        let scale = if mirror {
            DVec3::new(1.0, -1.0, 1.0)
        } else {
            DVec3::ONE
        };
        w.spawn((
            Mesh::new(plane(4.0, 1)),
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
        render(&mut w, 32, 32)
    };
    let one_sided = build(false, false);
    assert!(one_sided.covered.iter().all(|&c| !c), "back face culled");
    let m = material();
    // N flipped to -Y, L = -Y, V = -Y: diff = 1, spec = 1.
    let want = d(m.ambient) * A01 + d(m.diffuse) + d(m.specular);
    for img in [build(true, false), build(false, true)] {
        let i = 16 * 32 + 16;
        assert!(img.covered[i] && !img.mask[i]);
        assert_close(img.color[i], want, 1e-12, "underside");
    }
}

#[test]
fn alpha_mask_discards_below_the_cutoff() {
    let mut w = world(settings(0.5));
    ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
    let mut mesh = plane(4.0, 1);
    // Alpha 0 at x = -2, 1 at x = +2.
    mesh.colors = Some(
        mesh.positions
            .iter()
            .map(|p| [1.0, 1.0, 1.0, if p[0] > 0.0 { 1.0 } else { 0.0 }])
            .collect(),
    );
    w.spawn((
        Mesh::new(mesh),
        PhongMaterial {
            alpha_mode: AlphaMode::Mask { cutoff: 0.5 },
            ..material()
        },
        Transform::default(),
    ));
    let (iw, ih) = (64, 64);
    let img = render(&mut w, iw, ih);
    let (mut kept, mut near_masked) = (0, 0);
    for y in 0..ih {
        for x in 0..iw {
            let i = (y * iw + x) as usize;
            let p = ortho_down_point(x, y, iw, ih, 4.0);
            if p.x < -0.05 {
                assert!(!img.covered[i], "discarded at x = {}", p.x);
            } else if p.x > 0.05 {
                assert!(img.covered[i]);
                kept += 1;
            } else {
                assert!(img.mask[i], "cutoff boundary masked at x = {}", p.x);
                near_masked += 1;
            }
        }
    }
    assert!(kept > 1500 && near_masked > 0);
}

#[test]
fn blended_objects_draw_back_to_front_over_opaque() {
    let mut w = world(settings(1.0));
    ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
    let flat = |c: f32, alpha: f32, mode: AlphaMode| PhongMaterial {
        ambient: Vec3::splat(c),
        diffuse: Vec3::ZERO,
        specular: Vec3::ZERO,
        alpha,
        alpha_mode: mode,
        ..PhongMaterial::default()
    };
    w.spawn((
        Mesh::new(plane(4.0, 1)),
        flat(0.8, 1.0, AlphaMode::Opaque),
        Transform::default(),
    ));
    // Spawned nearest first: the sort must still draw the farther one first.
    w.spawn((
        Mesh::new(plane(2.0, 1)),
        flat(0.1, 0.5, AlphaMode::Blend),
        Transform::from_translation(DVec3::new(0.0, 1.0, 0.0)),
    ));
    w.spawn((
        Mesh::new(plane(2.0, 1)),
        flat(0.6, 0.25, AlphaMode::Blend),
        Transform::from_translation(DVec3::new(0.0, 0.5, 0.0)),
    ));
    let img = render(&mut w, 32, 32);
    let f = |c: f32| c as f64;
    let under = 0.25 * f(0.6) + 0.75 * f(0.8);
    let want = 0.5 * f(0.1) + 0.5 * under;
    let i = 16 * 32 + 16;
    assert!(img.covered[i] && !img.mask[i]);
    assert_close(img.color[i], DVec3::splat(want), 1e-12, "blended");
    assert_close(img.pixel(2, 2), DVec3::splat(f(0.8)), 1e-12, "opaque only");
    // The blended quads' borders are masked.
    assert!(img.mask[8 * 32 + 16] || img.mask[7 * 32 + 16]);
}

#[test]
fn a_pixel_centre_on_a_shared_edge_is_drawn_once() {
    // A blended quad whose diagonal passes exactly through pixel centres
    // (an unrotated camera keeps every coordinate exact): blending twice
    // there would darken the diagonal, missing it would leave a hole.
    let mut w = world(SceneSettings {
        ambient: Vec3::ONE,
        background: Vec3::splat(1.0),
        ..SceneSettings::default()
    });
    w.spawn((
        Camera {
            projection: Projection::Orthographic {
                height: 4.0,
                near: 0.1,
                far: 100.0,
            },
            active: true,
        },
        Transform::from_translation(DVec3::new(0.0, 0.0, 10.0)),
    ));
    // Half a pixel (1/16 m) off the grid: corners at pixel centres.
    let o = 0.0625;
    let mesh = MeshData {
        positions: vec![
            [-1.0 + o, -1.0 + o, 0.0],
            [1.0 + o, -1.0 + o, 0.0],
            [-1.0 + o, 1.0 + o, 0.0],
            [1.0 + o, 1.0 + o, 0.0],
        ],
        normals: vec![[0.0, 0.0, 1.0]; 4],
        uv0: vec![[0.0, 0.0]; 4],
        indices: vec![0, 1, 2, 1, 3, 2],
        ..MeshData::default()
    };
    w.spawn((
        Mesh::new(mesh),
        PhongMaterial {
            ambient: Vec3::ZERO,
            diffuse: Vec3::ZERO,
            specular: Vec3::ZERO,
            alpha: 0.5,
            alpha_mode: AlphaMode::Blend,
            ..PhongMaterial::default()
        },
        Transform::default(),
    ));
    let img = render(&mut w, 32, 32);
    for i in 0..img.color.len() {
        if img.covered[i] && !img.mask[i] {
            assert_close(img.color[i], DVec3::splat(0.5), 0.0, "blended once");
        }
    }
    // The shared edge runs from pixel centre (24.5, 23.5) to (8.5, 7.5):
    // x = y + 1. A pixel drawn twice or not at all would be masked.
    for y in 10..21 {
        let i = y * 32 + y + 1;
        assert!(img.covered[i] && !img.mask[i], "diagonal pixel {}", y + 1);
    }
}

fn textured_plane_image(tex: Arc<TextureData>, srgb: bool, size: u32) -> ReferenceImage {
    let mut w = world(settings(1.0));
    ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
    w.spawn((
        Mesh::new(plane(4.0, 1)),
        PhongMaterial {
            ambient: Vec3::splat(0.5),
            diffuse_map: Some(TextureRef {
                data: tex,
                uv_set: 0,
                transform: UvTransform::default(),
                srgb,
                sampler: Default::default(),
            }),
            ..PhongMaterial::default()
        },
        Transform::default(),
    ));
    render(&mut w, size, size)
}

#[test]
fn textures_decode_srgb_filter_bilinear_and_use_mips() {
    // sRGB decoding.
    let img = textured_plane_image(texture(4, 4, |_, _| [128, 64, 200, 255]), true, 16);
    let lin = DVec3::new(128.0, 64.0, 200.0).map(|c| srgb_to_linear(c / 255.0));
    assert_close(img.pixel(8, 8), 0.5 * lin, 1e-12, "srgb texel");

    // Magnification: a 2 x 1 black/white linear texture, bilinear with
    // repeat. u = px / 64 across the plane.
    let img = textured_plane_image(
        texture(2, 1, |x, _| if x == 0 { [0, 0, 0, 255] } else { [255; 4] }),
        false,
        64,
    );
    for x in [20u32, 32, 40] {
        let u = (x as f64 + 0.5) / 64.0;
        let want = 0.5 * (u * 2.0 - 0.5);
        assert_close(img.pixel(x, 30), DVec3::splat(want), 1e-12, "bilinear");
    }
    // Repeat wrap at u < 0.25: between the wrapped white texel and black.
    let u = 4.5 / 64.0;
    assert_close(
        img.pixel(4, 30),
        DVec3::splat(0.5 * (0.5 - u * 2.0)),
        1e-12,
        "wrap",
    );

    // Minification: a 64 x 64 one-texel checker on 16 x 16 pixels:
    // lambda = 2, levels 1 and 2 are flat 128/255.
    let img = textured_plane_image(
        texture(64, 64, |x, y| {
            if (x + y) % 2 == 0 {
                [0, 0, 0, 255]
            } else {
                [255; 4]
            }
        }),
        false,
        16,
    );
    assert_close(
        img.pixel(8, 8),
        DVec3::splat(0.5 * 128.0 / 255.0),
        1e-12,
        "mip",
    );
}

#[test]
fn errors_name_the_problem() {
    let mut w = world(settings(0.1));
    assert!(matches!(
        render_reference(&mut w, 8, 8),
        Err(ReferenceError::NoCamera)
    ));
    ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
    let mut mesh = plane(1.0, 1);
    mesh.indices.push(0);
    w.spawn((Mesh::new(mesh), material(), Transform::default()));
    let e = render_reference(&mut w, 8, 8).unwrap_err();
    assert!(
        matches!(
            e,
            ReferenceError::Mesh {
                source: MeshError::IndexCount(7),
                ..
            }
        ),
        "{e}"
    );
}
