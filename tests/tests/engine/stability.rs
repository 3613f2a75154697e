//! The stability suite: each method tested exactly where it is known to
//! fail, with numbers (printed as `stability <case>: ...`, collected in
//! docs/stability.md) and images under target/test-output/.

use glam::{DMat3, DQuat, DVec3, Vec3};
use phong_engine::components::*;
use phong_engine::mesh;
use phong_engine::reference::render_reference_with;
use phong_tests::{Scene, build, output_dir, save_png};

/// Mean absolute linear error over pixels that are covered in `b` and
/// unmasked in both, red channel of a GPU float frame against a reference.
fn mean_err(gpu: &[[f32; 4]], r: &phong_engine::reference::ReferenceImage) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (i, g) in gpu.iter().enumerate() {
        if r.covered[i] && !r.mask[i] {
            sum += (0..3)
                .map(|c| (g[c] as f64 - r.color[i][c]).abs())
                .sum::<f64>()
                / 3.0;
            n += 1;
        }
    }
    sum / n.max(1) as f64
}

fn assert_finite(name: &str, img: &[[f32; 4]]) {
    let bad = img
        .iter()
        .filter(|p| p.iter().any(|c| !c.is_finite()))
        .count();
    assert_eq!(bad, 0, "{name}: {bad} NaN or Inf pixels");
}

fn gouraud_sphere(segments: u32) -> Scene {
    let mut s = Scene::new(160, 160);
    build::perspective(&mut s.world, DVec3::new(0.0, 0.0, 3.0), DVec3::ZERO, 45.0);
    s.world.spawn((
        Mesh::new(mesh::uv_sphere(1.0, segments, segments / 2)),
        build::material(0.5, 0.8, 64.0),
        Transform::default(),
    ));
    let mut l = Light::point();
    l.attenuation = Attenuation {
        constant: 1.0,
        linear: 0.0,
        quadratic: 0.5,
    };
    build::point_light(&mut s.world, DVec3::new(0.6, 0.7, 1.6), l);
    s
}

#[test]
fn gouraud_highlight_error_falls_with_tessellation() {
    let mut errs = vec![];
    for seg in [8u32, 16, 32, 64] {
        let mut s = gouraud_sphere(seg);
        s.world.resource_mut::<RenderSettings>().shading_override = Some(ShadingMethod::Gouraud);
        let gpu = s.gpu_linear();
        assert_finite("gouraud", &gpu);
        s.update();
        let phong =
            render_reference_with(&mut s.world, 160, 160, Some(ShadingMethod::Phong)).unwrap();
        let e = mean_err(&gpu, &phong);
        save_png(
            &output_dir(&format!("gouraud_sphere_{seg}")).join("phong_reference.png"),
            (160, 160),
            &phong.to_srgb8(),
        );
        eprintln!("stability gouraud_sphere_{seg}: mean error vs per-fragment Phong {e:.5}");
        errs.push(e);
        // The GPU implements Gouraud itself right.
        s.compare(&format!("gouraud_sphere_{seg}"))
            .assert_core_tolerances();
    }
    assert!(
        errs[3] <= errs[0] / 4.0,
        "errors {errs:?}: 64 segments not 4x better than 8"
    );
    assert!(
        errs[0] > 0.005,
        "8 segments should visibly miss the highlight: {errs:?}"
    );
}

#[test]
fn gouraud_misses_a_close_light_on_a_large_quad() {
    let mut s = Scene::new(128, 128);
    build::top_down(&mut s.world, 3.0, 4.0);
    build::plane(&mut s.world, 4.0, 1, build::material(0.9, 0.0, 1.0));
    let mut l = Light::point();
    l.attenuation = Attenuation {
        constant: 0.0,
        linear: 0.0,
        quadratic: 1.0,
    };
    l.diffuse = Vec3::splat(0.2);
    build::point_light(&mut s.world, DVec3::new(0.0, 0.3, 0.0), l);
    let centre = 64 * 128 + 64;
    let phong = s.gpu_linear();
    s.compare("quad_close_light_phong").assert_core_tolerances();
    s.world.resource_mut::<RenderSettings>().shading_override = Some(ShadingMethod::Gouraud);
    let gouraud = s.gpu_linear();
    s.compare("quad_close_light_gouraud")
        .assert_core_tolerances();
    eprintln!(
        "stability quad_close_light: centre Phong {:.4}, Gouraud {:.4}",
        phong[centre][0], gouraud[centre][0]
    );
    assert!(phong[centre][0] > 0.99, "Phong shows the bright spot");
    assert!(gouraud[centre][0] < 0.05, "Gouraud misses it entirely");
}

#[test]
fn cube_normals_blobby_versus_creased() {
    let face = mesh::cube(1.0);
    let mut stripped = face.clone();
    for n in &mut stripped.normals {
        *n = [0.0; 3];
    }
    let creased = mesh::with_averaged_normals(&stripped, 60f32.to_radians());
    let blobby = mesh::with_averaged_normals(&stripped, 180f32.to_radians());
    let render = |m: &MeshData, name: &str| {
        let mut s = Scene::new(128, 128);
        build::perspective(&mut s.world, DVec3::new(1.6, 1.4, 2.2), DVec3::ZERO, 45.0);
        s.world.spawn((
            Mesh::new(m.clone()),
            build::material(0.7, 0.5, 32.0),
            Transform::default(),
        ));
        let mut l = Light::point();
        l.attenuation = Attenuation {
            constant: 1.0,
            linear: 0.2,
            quadratic: 0.0,
        };
        build::point_light(&mut s.world, DVec3::new(1.5, 2.0, 1.0), l);
        let gpu = s.gpu_linear();
        s.compare(name);
        (s, gpu)
    };
    let (mut reference_scene, _) = render(&face, "cube_face_normals");
    reference_scene.update();
    let truth =
        phong_engine::reference::render_reference(&mut reference_scene.world, 128, 128).unwrap();
    let (_, c) = render(&creased, "cube_creased");
    let (_, b) = render(&blobby, "cube_blobby");
    let (ec, eb) = (mean_err(&c, &truth), mean_err(&b, &truth));
    eprintln!("stability cube: creased {ec:.5}, blobby {eb:.5} (mean error vs face normals)");
    assert!(
        ec < 1e-3,
        "creased cube should equal the face-normal cube: {ec}"
    );
    assert!(eb > 0.02, "blobby normals should be measurably wrong: {eb}");
}

#[test]
fn non_uniform_scale_needs_the_normal_matrix() {
    let scale = DVec3::new(1.0, 3.0, 1.0);
    let setup = |normals_by_model_matrix: bool| {
        let mut s = Scene::new(96, 160);
        build::perspective(&mut s.world, DVec3::new(0.0, 0.0, 8.0), DVec3::ZERO, 50.0);
        let mut m = mesh::uv_sphere(1.0, 48, 24);
        if normals_by_model_matrix {
            // Wrong on purpose: local normals n' = M^T M n, so the engine's
            // normal matrix (M^-1)^T turns them into M n, i.e. the normals
            // are transformed by the model matrix.
            let mm = DMat3::from_diagonal(scale);
            for n in &mut m.normals {
                let v = mm.transpose() * mm * DVec3::from(n.map(f64::from));
                *n = v.normalize().as_vec3().to_array();
            }
        }
        s.world.spawn((
            Mesh::new(m),
            build::material(0.6, 0.6, 32.0),
            Transform {
                translation: DVec3::ZERO,
                rotation: DQuat::IDENTITY,
                scale,
            },
        ));
        let mut l = Light::directional(Vec3::new(-1.0, -0.5, -1.0));
        l.diffuse = Vec3::splat(0.8);
        s.world.spawn((l, Transform::default()));
        s
    };
    let mut right = setup(false);
    let gpu_right = right.gpu_linear();
    right.update();
    let truth = phong_engine::reference::render_reference(&mut right.world, 96, 160).unwrap();
    right
        .compare("nonuniform_normal_matrix")
        .assert_core_tolerances();
    let mut wrong = setup(true);
    let gpu_wrong = wrong.gpu_linear();
    let _ = wrong.compare("nonuniform_model_matrix");
    let (er, ew) = (mean_err(&gpu_right, &truth), mean_err(&gpu_wrong, &truth));
    eprintln!("stability nonuniform_scale: normal matrix {er:.5}, model matrix {ew:.5}");
    assert!(
        er < 1e-3 && ew > 0.02,
        "normal matrix {er}, model matrix {ew}"
    );
}

/// One numeric edge case: no NaN or Inf anywhere, core tolerances against
/// the reference.
fn edge_case(
    name: &str,
    light: Light,
    light_at: DVec3,
    material: PhongMaterial,
    mesh_data: MeshData,
    offset: DVec3,
) {
    let mut s = Scene::new(128, 128);
    build::perspective(
        &mut s.world,
        offset + DVec3::new(0.0, 1.5, 2.0),
        offset,
        55.0,
    );
    s.world.spawn((
        Mesh::new(mesh_data),
        material,
        Transform::from_translation(offset),
    ));
    s.world
        .spawn((light, Transform::from_translation(offset + light_at)));
    for method in ShadingMethod::ALL {
        s.world.resource_mut::<RenderSettings>().shading_override = Some(method);
        let img = s.gpu_linear();
        assert_finite(name, &img);
        let c = s.compare(&format!("edge_{name}_{method:?}"));
        assert!(
            c.reference
                .color
                .iter()
                .all(|p| p.iter().all(|v| v.is_finite())),
            "{name}: reference has non-finite pixels"
        );
        eprintln!(
            "stability edge {name} {method:?}: mean {:.3}/255, max {}/255, FLIP {:.4}",
            c.diff.mean_abs, c.diff.max_abs, c.diff.flip_mean
        );
        c.assert_core_tolerances();
    }
}

fn floor() -> MeshData {
    mesh::plane(3.0, 6)
}

#[test]
fn light_exactly_on_the_surface() {
    let mut l = Light::point();
    l.attenuation = Attenuation {
        constant: 1.0,
        linear: 1.0,
        quadratic: 0.0,
    };
    // A vertex of the subdivided floor is at the origin: d = 0 there.
    edge_case(
        "light_on_surface",
        l,
        DVec3::ZERO,
        build::material(0.8, 0.5, 16.0),
        floor(),
        DVec3::ZERO,
    );
}

#[test]
fn shininess_zero() {
    let l = Light::point();
    edge_case(
        "shininess_0",
        l,
        DVec3::new(0.3, 0.8, 0.2),
        build::material(0.5, 0.3, 0.0),
        floor(),
        DVec3::ZERO,
    );
}

#[test]
fn zero_length_interpolated_normal() {
    // Two vertex normals opposite: the interpolated normal crosses zero.
    let mut m = mesh::plane(2.0, 1);
    m.normals = vec![
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
    ];
    let mut mat = build::material(0.8, 0.4, 8.0);
    mat.ambient = Vec3::splat(0.2);
    let mut l = Light::directional(Vec3::new(0.2, -1.0, -0.3));
    l.ambient = Vec3::splat(0.1);
    edge_case("zero_normal", l, DVec3::ZERO, mat, m, DVec3::ZERO);
}

#[test]
fn light_from_behind_leaks_no_specular() {
    let mut l = Light::point();
    l.specular = Vec3::splat(5.0);
    // Below the floor: N.L < 0 everywhere, so neither diffuse nor specular.
    edge_case(
        "light_behind",
        l.clone(),
        DVec3::new(0.0, -0.5, 0.5),
        build::material(0.8, 1.0, 4.0),
        floor(),
        DVec3::ZERO,
    );
    let mut s = Scene::new(64, 64);
    build::perspective(&mut s.world, DVec3::new(0.0, 1.5, 2.0), DVec3::ZERO, 55.0);
    s.world.spawn((
        Mesh::new(floor()),
        build::material(0.8, 1.0, 4.0),
        Transform::default(),
    ));
    s.world
        .spawn((l, Transform::from_translation(DVec3::new(0.0, -0.5, 0.5))));
    let img = s.gpu_linear();
    assert!(
        img.iter().all(|p| p[0] == 0.0),
        "light from behind lit the floor"
    );
}

#[test]
fn spot_cutoffs_0_90_180_and_exponent_0() {
    for (cutoff, exponent) in [(0.0f32, 1.0f32), (90.0, 2.0), (180.0, 1.0), (40.0, 0.0)] {
        let l = Light::spot(Vec3::new(0.0, -1.0, -0.2), cutoff.to_radians(), exponent);
        edge_case(
            &format!("spot_{cutoff}_{exponent}"),
            l,
            DVec3::new(0.0, 1.0, 0.0),
            build::material(0.8, 0.3, 16.0),
            floor(),
            DVec3::ZERO,
        );
    }
}

#[test]
fn huge_kq_and_inverse_square_near_zero() {
    let mut l = Light::point();
    l.attenuation = Attenuation {
        constant: 0.0,
        linear: 0.0,
        quadratic: 1e6,
    };
    edge_case(
        "huge_kq",
        l,
        DVec3::new(0.0, 0.05, 0.0),
        build::material(0.8, 0.3, 16.0),
        floor(),
        DVec3::ZERO,
    );
    let mut l = Light::point();
    l.attenuation = Attenuation::INVERSE_SQUARE;
    edge_case(
        "inverse_square_d_near_0",
        l,
        DVec3::new(0.1, 1e-4, 0.1),
        build::material(0.8, 0.3, 16.0),
        floor(),
        DVec3::ZERO,
    );
}

#[test]
fn grazing_light() {
    let mut l = Light::directional(Vec3::new(1.0, -1e-3, 0.2));
    l.diffuse = Vec3::splat(50.0);
    l.specular = Vec3::splat(50.0);
    edge_case(
        "grazing",
        l,
        DVec3::ZERO,
        build::material(0.8, 0.5, 8.0),
        floor(),
        DVec3::ZERO,
    );
}

#[test]
fn scene_ten_kilometres_from_the_origin() {
    let mut l = Light::point();
    l.attenuation = Attenuation {
        constant: 1.0,
        linear: 0.3,
        quadratic: 0.3,
    };
    let far = DVec3::new(10_000.0, 20.0, -10_000.0);
    // 16 x 8: the flat-shaded frame masks every triangle edge, a finer
    // sphere leaves nothing of it compared.
    edge_case(
        "ten_km",
        l,
        DVec3::new(0.4, 0.6, 0.3),
        build::material(0.8, 0.6, 32.0),
        mesh::uv_sphere(0.5, 16, 8),
        far,
    );
    // And the same image as at the origin.
    let render = |offset: DVec3| {
        let mut s = Scene::new(96, 96);
        build::perspective(
            &mut s.world,
            offset + DVec3::new(0.0, 1.0, 2.0),
            offset,
            55.0,
        );
        s.world.spawn((
            Mesh::new(mesh::uv_sphere(0.5, 32, 16)),
            build::material(0.8, 0.6, 32.0),
            Transform::from_translation(offset),
        ));
        s.world.spawn((
            Light::point(),
            Transform::from_translation(offset + DVec3::new(0.4, 0.6, 0.3)),
        ));
        s.gpu_srgb8()
    };
    let (a, b) = (render(DVec3::ZERO), render(far));
    let diff = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| x.abs_diff(**y) > 1)
        .count();
    assert!(
        diff <= a.len() / 500,
        "{diff} channels differ by more than 1/255 at 10 km"
    );
    let dir = output_dir("ten_km_vs_origin");
    save_png(&dir.join("origin.png"), (96, 96), &a);
    save_png(&dir.join("ten_km.png"), (96, 96), &b);
}
