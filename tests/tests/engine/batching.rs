//! Automatic batching: runs of the draw list that share pipeline, mesh,
//! maps and material are one instanced draw, the instance transforms read
//! through the draw list's slot array. Batched and unbatched frames are
//! equal byte for byte and agree with the CPU reference; different
//! materials, maps, meshes or blend modes are never merged; a moved object
//! moves in the batched frame too.

use glam::DVec3;
use phong_engine::components::*;
use phong_engine::gpu::Renderer;
use phong_tests::{Scene, build};

/// `n` objects in a grid sharing one cube mesh, `materials` materials
/// (`k % materials`), lit by two point lights.
fn shared_mesh_grid(n: usize, materials: usize) -> (Scene, Vec<bevy_ecs::entity::Entity>) {
    // Near enough for the cubes' faces to be compared inside their edges.
    let mut s = Scene::new(256, 192);
    build::perspective(
        &mut s.world,
        DVec3::new(0.0, 3.0, 4.0),
        DVec3::new(0.0, 0.0, -1.5),
        60.0,
    );
    build::point_light(&mut s.world, DVec3::new(-2.0, 3.0, 1.0), Light::point());
    build::point_light(&mut s.world, DVec3::new(2.0, 2.0, -3.0), Light::point());
    let mesh = Mesh::new(phong_engine::mesh::cube(0.3));
    let objects = (0..n)
        .map(|k| {
            let at = DVec3::new((k % 12) as f64 * 0.5 - 2.75, 0.0, -((k / 12) as f64) * 0.5);
            let m = build::material(
                0.15 + 0.7 * (k % materials) as f32 / materials as f32,
                0.4,
                24.0,
            );
            s.world
                .spawn((
                    mesh.clone(),
                    m,
                    Transform {
                        translation: at,
                        rotation: glam::DQuat::from_rotation_y(0.3 * k as f64),
                        scale: DVec3::ONE,
                    },
                ))
                .id()
        })
        .collect();
    (s, objects)
}

fn draw_calls(s: &Scene) -> usize {
    s.world.resource::<Renderer>().stats().draw_calls
}

fn set_batching(s: &mut Scene, on: bool) {
    s.world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.batching = on);
}

#[test]
fn batched_and_unbatched_frames_are_equal_and_match_the_reference() {
    let (mut s, _) = shared_mesh_grid(96, 4);
    let batched = s.gpu_srgb8();
    // One draw per material: each material's objects sit together.
    assert_eq!(draw_calls(&s), 4);
    set_batching(&mut s, false);
    let unbatched = s.gpu_srgb8();
    assert_eq!(draw_calls(&s), 96);
    assert!(batched == unbatched, "batching changed the frame");
    set_batching(&mut s, true);
    s.compare("batching_grid").assert_core_tolerances();
}

#[test]
fn a_moved_instance_moves_in_the_batched_frame() {
    let (mut s, objects) = shared_mesh_grid(48, 2);
    s.gpu_srgb8();
    s.world
        .get_mut::<Transform>(objects[17])
        .unwrap()
        .translation
        .y += 0.6;
    let moved = s.gpu_srgb8();
    set_batching(&mut s, false);
    assert!(moved == s.gpu_srgb8(), "the batched frame lags the move");
    set_batching(&mut s, true);
    s.compare("batching_moved").assert_core_tolerances();
}

#[test]
fn different_materials_maps_meshes_and_blending_are_never_merged() {
    let (mut s, _) = shared_mesh_grid(24, 1);
    s.gpu_srgb8();
    assert_eq!(draw_calls(&s), 1, "24 alike objects, one draw");
    let mesh = Mesh::new(phong_engine::mesh::cube(0.3));
    let other_mesh = Mesh::new(phong_engine::mesh::cube(0.3));
    let base = build::material(0.15, 0.4, 24.0);
    let mapped = PhongMaterial {
        diffuse_map: Some(TextureRef::srgb(build::smooth_texture(16, 2))),
        ..base.clone()
    };
    let blended = PhongMaterial {
        alpha: 0.5,
        alpha_mode: AlphaMode::Blend,
        ..base.clone()
    };
    let shinier = PhongMaterial {
        shininess: 25.0,
        ..base.clone()
    };
    // The grid's own material on another mesh; the grid's mesh with a
    // map, with blending (two, one behind the other), with another
    // shininess.
    for (k, (mesh, m)) in [
        (other_mesh, base.clone()),
        (mesh.clone(), mapped),
        (mesh.clone(), blended.clone()),
        (mesh.clone(), blended),
        (mesh, shinier),
    ]
    .into_iter()
    .enumerate()
    {
        s.world.spawn((
            mesh,
            m,
            Transform::from_translation(DVec3::new(
                k as f64 * 0.6 - 1.2,
                1.0,
                0.5 - 0.1 * k as f64,
            )),
        ));
    }
    let batched = s.gpu_srgb8();
    // The grid, the other mesh, the mapped one, the shinier one: a draw
    // each; the two blended ones, alike and next to each other in the
    // back-to-front order, one instanced draw (instances rasterise in
    // order, the farther first).
    assert_eq!(draw_calls(&s), 5);
    set_batching(&mut s, false);
    assert!(batched == s.gpu_srgb8());
    set_batching(&mut s, true);
    s.compare("batching_mixed").assert_core_tolerances();
}

#[test]
fn ten_thousand_objects_match_the_reference_in_four_draws() {
    // 10,000 small cubes of 4 materials on one mesh, seen from low over
    // the near edge of the field (the near cubes large enough to be
    // compared inside their edges, the far rows down to a pixel): the core
    // tolerances hold, in one draw per material and pipeline.
    let mut s = Scene::new(320, 240);
    build::perspective(
        &mut s.world,
        DVec3::new(0.0, 2.5, 13.5),
        DVec3::new(0.0, 0.0, 4.0),
        60.0,
    );
    build::point_light(&mut s.world, DVec3::new(0.0, 4.0, 8.0), Light::point());
    let mesh = Mesh::new(phong_engine::mesh::cube(0.3));
    build::cube_grid(&mut s.world, &mesh, 0..10_000, 4);
    s.compare("batching_10000").assert_core_tolerances();
    let r = s.world.resource::<Renderer>();
    assert_eq!(r.draws().opaque.len() + r.draws().culled, 10_000);
    assert!(
        r.draws().opaque.len() > 7_000,
        "{} cubes in view",
        r.draws().opaque.len()
    );
    assert_eq!(r.stats().draw_calls, 4);
}
