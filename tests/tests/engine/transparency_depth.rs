//! Transparency and depth: blended objects are sorted back to front (the
//! image does not depend on spawn order), mask materials are drawn in the
//! opaque pass, opaque materials ignore alpha, and reversed Z with a float
//! depth buffer resolves 1 cm at 1 km with near = 1 cm (where a standard-Z
//! 24-bit buffer cannot).

use glam::{DQuat, DVec3, Vec3};
use phong_engine::components::*;
use phong_engine::mesh;
use phong_tests::{Scene, build};

/// An emissive, unlit quad facing +Z (towards a camera on +Z).
fn quad(
    world: &mut bevy_ecs::world::World,
    at: DVec3,
    size: f32,
    emission: Vec3,
    alpha: f32,
    mode: AlphaMode,
) {
    let m = PhongMaterial {
        ambient: Vec3::ZERO,
        diffuse: Vec3::ZERO,
        specular: Vec3::ZERO,
        emission,
        alpha,
        alpha_mode: mode,
        ..Default::default()
    };
    world.spawn((
        Mesh::new(mesh::plane(size, 1)),
        m,
        Transform {
            translation: at,
            rotation: DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2),
            scale: DVec3::ONE,
        },
    ));
}

fn blended(order: [usize; 3]) -> (Vec<u8>, phong_tests::Comparison) {
    let mut s = Scene::new(128, 128);
    build::perspective(&mut s.world, DVec3::new(0.0, 0.0, 4.0), DVec3::ZERO, 50.0);
    quad(
        &mut s.world,
        DVec3::new(0.0, 0.0, -1.0),
        3.0,
        Vec3::new(0.2, 0.3, 0.9),
        1.0,
        AlphaMode::Opaque,
    );
    let layers = [
        (DVec3::new(-0.3, 0.2, 0.0), Vec3::new(1.0, 0.1, 0.1), 0.5),
        (DVec3::new(0.3, 0.0, 0.5), Vec3::new(0.1, 1.0, 0.1), 0.4),
        (DVec3::new(0.0, -0.3, 1.0), Vec3::new(0.9, 0.9, 0.1), 0.6),
    ];
    for i in order {
        let (at, c, a) = layers[i];
        quad(&mut s.world, at, 1.2, c, a, AlphaMode::Blend);
    }
    let img = s.gpu_srgb8();
    let c = s.compare(&format!("blend_order_{order:?}"));
    (img, c)
}

#[test]
fn blended_image_does_not_depend_on_spawn_order() {
    let (a, ca) = blended([0, 1, 2]);
    ca.assert_core_tolerances();
    for order in [[2, 1, 0], [1, 2, 0], [2, 0, 1]] {
        let (b, _) = blended(order);
        assert!(a == b, "spawn order {order:?} changed the blended image");
    }
}

#[test]
fn opaque_ignores_alpha_and_mask_is_drawn_opaque() {
    let render = |alpha: f32, mode: AlphaMode| {
        let mut s = Scene::new(96, 96);
        build::perspective(&mut s.world, DVec3::new(0.0, 0.0, 3.0), DVec3::ZERO, 50.0);
        quad(
            &mut s.world,
            DVec3::new(0.0, 0.0, -1.0),
            3.0,
            Vec3::new(0.0, 0.0, 1.0),
            1.0,
            AlphaMode::Opaque,
        );
        quad(
            &mut s.world,
            DVec3::ZERO,
            1.0,
            Vec3::new(1.0, 0.5, 0.0),
            alpha,
            mode,
        );
        s.gpu_srgb8()
    };
    let opaque = render(1.0, AlphaMode::Opaque);
    assert_eq!(
        opaque,
        render(0.2, AlphaMode::Opaque),
        "opaque must ignore alpha"
    );
    // Mask above the cutoff: drawn as opaque, no blending.
    assert_eq!(opaque, render(0.7, AlphaMode::Mask { cutoff: 0.5 }));
    // Mask below the cutoff: discarded, the background quad shows.
    let cut = render(0.3, AlphaMode::Mask { cutoff: 0.5 });
    let centre = (48 * 96 + 48) * 4;
    assert_eq!(&cut[centre..centre + 3], &[0, 0, 255]);
}

/// Standard (non-reversed) depth of view distance `d` quantised to 24 bits.
fn standard_z24(d: f64, near: f64, far: f64) -> u32 {
    let z = far * (d - near) / (d * (far - near));
    (z * ((1u32 << 24) - 1) as f64).round() as u32
}

#[test]
fn reversed_float_depth_resolves_one_centimetre_at_one_kilometre() {
    let (near, far) = (0.01, 10_000.0);
    // The same geometry in a standard-Z 24-bit buffer: both quads land on
    // the same depth code, so the result would be decided by draw order.
    assert_eq!(
        standard_z24(1000.0, near, far),
        standard_z24(999.99, near, far),
        "standard Z, 24 bits, cannot separate the quads"
    );
    for nearer_first in [false, true] {
        let mut s = Scene::new(96, 96);
        s.world.spawn((
            Camera::perspective(40f64.to_radians(), near, far),
            Transform::from_translation(DVec3::new(0.0, 0.0, 1000.0))
                .looking_at(DVec3::ZERO, DVec3::Y),
        ));
        let far_quad = (DVec3::ZERO, Vec3::new(1.0, 0.0, 0.0));
        let near_quad = (DVec3::new(0.0, 0.0, 0.01), Vec3::new(0.0, 1.0, 0.0));
        let order = if nearer_first {
            [near_quad, far_quad]
        } else {
            [far_quad, near_quad]
        };
        for (at, c) in order {
            quad(&mut s.world, at, 2000.0, c, 1.0, AlphaMode::Opaque);
        }
        let img = s.gpu_srgb8();
        let wrong = img.chunks(4).filter(|p| p[1] != 255 || p[0] != 0).count();
        assert_eq!(
            wrong, 0,
            "{wrong} pixels show the farther quad (nearer drawn first: {nearer_first})"
        );
    }
}

/// Opaque draws come grouped by pipeline (all of one material permutation,
/// then the next) and front to back within each group, so the early depth
/// test rejects what nearer objects hide; the frame is the same as ever.
#[test]
fn opaque_draws_are_grouped_by_pipeline_and_sorted_front_to_back() {
    let mut s = Scene::new(96, 96);
    let eye = DVec3::new(0.0, 1.0, 6.0);
    build::perspective(&mut s.world, eye, DVec3::new(0.0, 0.5, 0.0), 60.0);
    let textured = PhongMaterial {
        diffuse_map: Some(TextureRef::srgb(build::smooth_texture(16, 3))),
        ..build::material(0.8, 0.2, 8.0)
    };
    let mut depth_of = std::collections::HashMap::new();
    // Spawned far to near, alternating two materials: entity order is
    // neither depth order nor grouped.
    for k in 0..8 {
        let z = -4.0 + k as f64;
        let m = if k % 2 == 0 {
            build::material(0.5, 0.5, 32.0)
        } else {
            textured.clone()
        };
        let e = build::coarse_sphere(
            &mut s.world,
            DVec3::new(0.3 * k as f64 - 1.0, 0.5, z),
            0.3,
            m,
        );
        depth_of.insert(e, eye.z - z);
    }
    build::point_light(&mut s.world, DVec3::new(0.0, 3.0, 2.0), Light::point());
    let gpu = s.gpu_srgb8();
    let order = s
        .world
        .resource::<phong_engine::gpu::Renderer>()
        .draws()
        .opaque
        .clone();
    assert_eq!(order.len(), 8);
    let has_map = |e| {
        s.world
            .get::<PhongMaterial>(e)
            .unwrap()
            .diffuse_map
            .is_some()
    };
    // One switch between the two groups at most.
    let switches = order
        .windows(2)
        .filter(|w| has_map(w[0]) != has_map(w[1]))
        .count();
    assert_eq!(switches, 1, "pipelines interleaved: {order:?}");
    for w in order.windows(2) {
        if has_map(w[0]) == has_map(w[1]) {
            assert!(
                depth_of[&w[0]] < depth_of[&w[1]],
                "not front to back: {order:?}"
            );
        }
    }
    // Draw order changes no pixel of an opaque frame: the reference agrees.
    let c = s.compare("opaque_sorted");
    c.assert_core_tolerances();
    let lit = gpu.chunks(4).filter(|p| p[0] > 0).count();
    assert!(lit > 40, "nothing drawn ({lit} px)");
}
