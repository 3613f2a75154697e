//! Flat, Gouraud and Phong shading on the GPU, each against its own exact
//! result from the CPU reference (same tolerances as the engine core), and
//! switched at run time without building pipelines.

use glam::{DVec3, Vec3};
use phong_engine::components::*;
use phong_engine::gpu::Renderer;
use phong_engine::mesh;
use phong_tests::{Scene, build};

/// Coarse geometry (large triangles), so that the flat method's masked
/// triangle edges leave most pixels to compare.
fn scene(method: ShadingMethod) -> Scene {
    let mut s = Scene::new(192, 144);
    s.world.resource_mut::<RenderSettings>().shading_override = Some(method);
    let w = &mut s.world;
    w.insert_resource(SceneSettings {
        ambient: Vec3::splat(0.05),
        background: Vec3::new(0.02, 0.02, 0.04),
        ..Default::default()
    });
    build::perspective(
        w,
        DVec3::new(0.0, 1.3, 3.0),
        DVec3::new(0.0, 0.5, 0.0),
        50.0,
    );
    build::plane(w, 5.0, 2, build::material(0.7, 0.4, 16.0));
    let mut ball = build::material(0.6, 0.7, 24.0);
    ball.ambient = Vec3::splat(0.5);
    w.spawn((
        Mesh::new(mesh::uv_sphere(0.7, 12, 6)),
        ball,
        Transform::from_translation(DVec3::new(0.0, 0.7, 0.0)),
    ));
    let mut lamp = Light::point();
    lamp.attenuation = Attenuation {
        constant: 1.0,
        linear: 0.3,
        quadratic: 0.2,
    };
    lamp.diffuse = Vec3::new(1.2, 1.0, 0.8);
    build::point_light(w, DVec3::new(0.9, 1.6, 1.0), lamp);
    let mut sun = Light::directional(Vec3::new(0.5, -1.0, -0.3));
    sun.diffuse = Vec3::splat(0.3);
    w.spawn((sun, Transform::default()));
    s
}

fn check(method: ShadingMethod, name: &str) {
    let mut s = scene(method);
    s.compare(name).assert_core_tolerances();
    let e = s.max_linear_error();
    assert!(e <= 1e-3, "{name}: Rgba32Float max error {e:.2e} > 1e-3");
}

#[test]
fn flat_matches_its_reference() {
    check(ShadingMethod::Flat, "method_flat");
}

#[test]
fn gouraud_matches_its_reference() {
    check(ShadingMethod::Gouraud, "method_gouraud");
}

#[test]
fn phong_matches_its_reference() {
    check(ShadingMethod::Phong, "method_phong");
}

#[test]
fn two_sided_gouraud_and_flat_light_back_faces() {
    for method in [ShadingMethod::Gouraud, ShadingMethod::Flat] {
        let mut s = scene(method);
        let mut m = build::material(0.8, 0.5, 16.0);
        m.two_sided = true;
        s.world.spawn((
            Mesh::new(mesh::plane(1.0, 1)),
            m,
            Transform {
                translation: DVec3::new(-0.9, 1.2, 0.8),
                rotation: glam::DQuat::from_rotation_x(2.6),
                scale: DVec3::ONE,
            },
        ));
        s.compare(&format!("two_sided_{method:?}"))
            .assert_core_tolerances();
    }
}

#[test]
fn flat_on_an_indexed_smooth_mesh_is_faceted_from_the_first_vertex() {
    // A finely tessellated, indexed sphere with smooth normals: flat shading
    // must still give one value per triangle, taken at the first vertex (the
    // reference evaluates exactly there; a last-vertex GPU would differ by
    // far more than the tolerance under this close light).
    let mut s = Scene::new(160, 160);
    s.world.resource_mut::<RenderSettings>().shading_override = Some(ShadingMethod::Flat);
    build::top_down(&mut s.world, 4.0, 2.4);
    s.world.spawn((
        Mesh::new(mesh::uv_sphere(1.0, 10, 6)),
        build::material(0.9, 0.0, 1.0),
        Transform::default(),
    ));
    let mut l = Light::point();
    l.attenuation = Attenuation {
        constant: 0.2,
        linear: 0.0,
        quadratic: 1.0,
    };
    build::point_light(&mut s.world, DVec3::new(0.3, 1.3, 0.2), l);
    let c = s.compare("flat_first_vertex");
    c.assert_core_tolerances();
    // Faceted: few distinct values, one per visible triangle.
    let mut distinct: Vec<u32> = c
        .gpu
        .chunks(4)
        .zip(&c.reference.mask)
        .filter(|(_, m)| !**m)
        .map(|(p, _)| u32::from_le_bytes([p[0], p[1], p[2], 0]))
        .collect();
    distinct.sort();
    distinct.dedup();
    assert!(
        distinct.len() < 80,
        "{} distinct colours: not faceted",
        distinct.len()
    );
}

#[test]
fn switching_methods_at_run_time_builds_no_pipeline() {
    let mut s = scene(ShadingMethod::Phong);
    let phong = s.gpu_srgb8();
    let built = s.world.resource::<Renderer>().stats().pipelines;
    let uploads = s.world.resource::<Renderer>().stats().uploads;
    let mut frames = vec![];
    for method in [
        ShadingMethod::Gouraud,
        ShadingMethod::Flat,
        ShadingMethod::Phong,
    ] {
        s.world.resource_mut::<RenderSettings>().shading_override = Some(method);
        frames.push(s.gpu_srgb8());
        assert_eq!(
            s.world.resource::<Renderer>().stats().pipelines,
            built,
            "switching to {method:?} built a pipeline"
        );
    }
    assert_ne!(frames[0], phong, "Gouraud looks like Phong");
    assert_ne!(frames[1], phong, "Flat looks like Phong");
    assert_eq!(frames[2], phong, "back to Phong gives the same frame");
    assert_eq!(
        s.world.resource::<Renderer>().stats().uploads,
        uploads,
        "a method switch writes nothing"
    );
}

/// The scene without a global method override, and its objects.
fn scene_per_object() -> (Scene, Vec<bevy_ecs::entity::Entity>) {
    let mut s = scene(ShadingMethod::Phong);
    s.world.resource_mut::<RenderSettings>().shading_override = None;
    let mut q = s
        .world
        .query_filtered::<bevy_ecs::entity::Entity, bevy_ecs::query::With<Mesh>>();
    let objects = q.iter(&s.world).collect();
    (s, objects)
}

#[test]
fn per_object_method_with_global_override() {
    let (mut s, objects) = scene_per_object();
    s.world
        .entity_mut(objects[1])
        .insert(Shading(ShadingMethod::Flat));
    s.compare("per_object_method").assert_core_tolerances();
}

#[test]
fn adding_and_removing_an_objects_method_after_the_first_frame_takes_effect() {
    // Preparation skips unchanged objects: a Shading added to one object
    // after a frame, then removed, must still switch its pipeline.
    let (mut s, objects) = scene_per_object();
    let before = s.gpu_srgb8();
    s.world
        .entity_mut(objects[1])
        .insert(Shading(ShadingMethod::Flat));
    let flat = s.gpu_srgb8();
    assert_ne!(flat, before, "the added method did not take effect");
    let (mut fresh, fresh_objects) = scene_per_object();
    fresh
        .world
        .entity_mut(fresh_objects[1])
        .insert(Shading(ShadingMethod::Flat));
    assert_eq!(
        flat,
        fresh.gpu_srgb8(),
        "switched differs from spawned with it"
    );
    s.world.entity_mut(objects[1]).remove::<Shading>();
    assert_eq!(
        s.gpu_srgb8(),
        before,
        "the removed method did not take effect"
    );
}
