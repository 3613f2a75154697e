//! Every GPU write goes through the counting uploader: an unchanged frame
//! writes nothing, a light change writes that light's bytes (not the block,
//! not the capacity; the other upload strategies write what they say),
//! moving one of many objects writes that object's
//! bytes only, a despawn writes only what it must, objects outside the
//! frustum are not drawn, objects share one bind group per texture set, and
//! wgpu errors come back typed.

use glam::{DVec3, Vec3};
use phong_engine::components::*;
use phong_engine::gather::{LIGHT_HEADER_SIZE, LIGHT_STRIDE};
use phong_engine::gpu::{GpuError, Renderer, UploadStats};
use phong_tests::{FLOAT, Scene, build};

fn stats(s: &Scene) -> UploadStats {
    s.world.resource::<Renderer>().stats().uploads
}

fn delta(a: UploadStats, b: UploadStats) -> (u64, u64) {
    (b.writes - a.writes, b.bytes - a.bytes)
}

fn scene() -> (
    Scene,
    Vec<bevy_ecs::entity::Entity>,
    bevy_ecs::entity::Entity,
) {
    let mut s = Scene::new(96, 96);
    let cam = build::perspective(&mut s.world, DVec3::new(0.0, 2.0, 4.0), DVec3::ZERO, 60.0);
    build::plane(&mut s.world, 4.0, 2, build::material(0.8, 0.2, 8.0));
    build::sphere(
        &mut s.world,
        DVec3::new(0.0, 0.5, 0.0),
        0.5,
        build::material(0.5, 0.5, 32.0),
    );
    let lights = (0..3)
        .map(|i| build::point_light(&mut s.world, DVec3::new(i as f64, 1.0, 0.0), Light::point()))
        .collect();
    (s, lights, cam)
}

#[test]
fn unchanged_frames_write_nothing() {
    let (mut s, _, _) = scene();
    s.gpu_srgb8();
    let before = stats(&s);
    for _ in 0..3 {
        s.gpu_srgb8();
    }
    assert_eq!(
        delta(before, stats(&s)),
        (0, 0),
        "an unchanged frame wrote to the GPU"
    );
}

#[test]
fn a_light_change_uploads_that_light_not_the_block_or_the_capacity() {
    let (mut s, lights, _) = scene();
    s.gpu_srgb8();
    let before = stats(&s);
    s.world.get_mut::<Light>(lights[1]).unwrap().diffuse = Vec3::new(0.5, 0.2, 0.1);
    s.update();
    let d = delta(before, stats(&s));
    assert_eq!(d, (1, LIGHT_STRIDE as u64));
    let capacity = s.world.resource::<Renderer>().light_capacity() as usize;
    assert!(
        capacity > 3 * 10,
        "capacity {capacity} should dwarf the 3 lights"
    );
}

#[test]
fn despawning_a_light_rewrites_the_block_once_then_nothing() {
    let (mut s, lights, _) = scene();
    s.gpu_srgb8();
    let before = stats(&s);
    s.world.despawn(lights[0]);
    s.update();
    // The header (the count) and the two lights that moved up a slot.
    assert_eq!(
        delta(before, stats(&s)),
        (2, (LIGHT_HEADER_SIZE + 2 * LIGHT_STRIDE) as u64)
    );
    let mid = stats(&s);
    s.update();
    s.update();
    assert_eq!(delta(mid, stats(&s)), (0, 0));
}

#[test]
fn despawning_an_object_writes_nothing_and_stops_drawing_it() {
    let (mut s, _, _) = scene();
    s.gpu_srgb8();
    let drawn = s.world.resource::<Renderer>().draws().opaque.len();
    let victim = *s
        .world
        .resource::<Renderer>()
        .draws()
        .opaque
        .last()
        .unwrap();
    let before = stats(&s);
    s.world.despawn(victim);
    s.update();
    s.update();
    assert_eq!(delta(before, stats(&s)), (0, 0));
    assert_eq!(
        s.world.resource::<Renderer>().draws().opaque.len(),
        drawn - 1
    );
}

#[test]
fn moving_the_camera_rewrites_the_view_and_the_lights_not_the_objects() {
    let (mut s, _, cam) = scene();
    s.gpu_srgb8();
    let before = stats(&s);
    s.world.get_mut::<Transform>(cam).unwrap().translation.x += 0.5;
    s.update();
    // The view uniform (the camera's offset from the objects' origin) and
    // the light block (camera-relative); the objects are relative to an
    // origin that stays put.
    let view = std::mem::size_of::<phong_engine::gpu_data::ViewUniform>() as u64;
    let lights = (3 * LIGHT_STRIDE) as u64;
    assert_eq!(delta(before, stats(&s)), (2, view + lights));
    s.world.get_mut::<Transform>(cam).unwrap().rotation *= glam::DQuat::from_rotation_y(0.1);
    let mid = stats(&s);
    s.update();
    assert_eq!(
        delta(mid, stats(&s)).0,
        1,
        "a rotation rewrites the view uniform only"
    );
    let mid = stats(&s);
    s.update();
    assert_eq!(delta(mid, stats(&s)), (0, 0));
}

#[test]
fn a_camera_gone_far_moves_the_origin_and_rewrites_every_object_once() {
    let (mut s, _, cam) = scene();
    s.gpu_srgb8();
    let far = phong_engine::gpu::REBASE_DISTANCE + 50.0;
    s.world.get_mut::<Transform>(cam).unwrap().translation.x += far;
    let before = stats(&s);
    s.update();
    // The two objects (adjacent slots: one write) and the lights (the
    // header is as it was); the view uniform is as it was (the origin is
    // the camera again, the camera only moved).
    let object = std::mem::size_of::<phong_engine::gpu_data::ObjectTransform>() as u64;
    let lights = (3 * LIGHT_STRIDE) as u64;
    assert_eq!(delta(before, stats(&s)), (2, 2 * object + lights));
    // Back where it was (another rebase), the frame is the reference's.
    s.world.get_mut::<Transform>(cam).unwrap().translation.x -= far;
    s.compare("rebased_origin").assert_core_tolerances();
}

#[test]
fn objects_outside_the_frustum_are_not_drawn() {
    let (mut s, _, _) = scene();
    build::sphere(
        &mut s.world,
        DVec3::new(0.0, 0.5, 20.0),
        0.5,
        build::material(1.0, 0.0, 1.0),
    );
    s.update();
    let r = s.world.resource::<Renderer>();
    assert_eq!(r.draws().culled, 1);
    assert_eq!(r.draws().opaque.len(), 2);
}

#[test]
fn pipelines_are_built_only_for_reachable_permutations() {
    let (mut s, _, _) = scene();
    s.gpu_srgb8();
    // One material permutation (untextured, opaque), in each of the three
    // shading methods; nothing else.
    let keys = s.world.resource::<Renderer>().built_shader_keys();
    assert_eq!(keys.len(), 3, "{keys:?}");
    assert!(
        keys.iter()
            .all(|k| !k.diffuse_map && !k.alpha_blend && !k.two_sided)
    );
}

#[test]
fn wgpu_validation_errors_are_returned_typed() {
    let (mut s, _, _) = scene();
    s.world.resource_mut::<RenderSettings>().msaa = 4;
    s.update();
    // A multisampled Rgba32Float target needs a feature lavapipe's default
    // device does not enable: wgpu reports a validation error.
    let target = phong_engine::gpu::OffscreenTarget::new(&s.ctx, s.size, FLOAT);
    let r = s
        .world
        .resource_mut::<Renderer>()
        .render(&target.view, FLOAT, s.size);
    assert!(matches!(r, Err(GpuError::Wgpu { .. })), "{r:?}");
}

#[test]
fn an_invalid_mesh_is_not_drawn_and_breaks_nothing() {
    let (mut s, _, _) = scene();
    let mut bad = phong_engine::mesh::cube(1.0);
    bad.positions[0][0] = f32::NAN;
    bad.indices.push(10_000);
    s.world.spawn((
        Mesh::new(bad),
        build::material(1.0, 0.0, 1.0),
        Transform::default(),
    ));
    let img = s.gpu_srgb8();
    assert_eq!(s.world.resource::<Renderer>().draws().opaque.len(), 2);
    assert!(img.chunks(4).any(|p| p[0] > 0));
}

/// A grid of `n` spheres (0.2 m, 0.5 m apart) before the camera, material
/// `k % materials` of `materials` distinct colours.
fn grid(n: usize, materials: usize) -> (Scene, Vec<bevy_ecs::entity::Entity>) {
    // Near enough for the front rows to be compared inside their outlines.
    let mut s = Scene::new(192, 192);
    build::perspective(
        &mut s.world,
        DVec3::new(0.0, 2.5, 4.5),
        DVec3::new(0.0, 0.0, -1.5),
        60.0,
    );
    build::point_light(&mut s.world, DVec3::new(0.0, 3.0, 2.0), Light::point());
    let objects = (0..n)
        .map(|k| {
            let at = DVec3::new((k % 10) as f64 * 0.5 - 2.25, 0.0, -((k / 10) as f64) * 0.5);
            let m = build::material(
                0.1 + 0.8 * (k % materials) as f32 / materials as f32,
                0.3,
                16.0,
            );
            build::coarse_sphere(&mut s.world, at, 0.2, m)
        })
        .collect();
    (s, objects)
}

#[test]
fn moving_one_of_many_objects_writes_its_bytes_only() {
    let (mut s, objects) = grid(200, 10);
    s.gpu_srgb8();
    let before = stats(&s);
    // Turned in place: its data changes, its depth (the draw order) not.
    s.world.get_mut::<Transform>(objects[137]).unwrap().rotation =
        glam::DQuat::from_rotation_y(0.5);
    s.update();
    let object = std::mem::size_of::<phong_engine::gpu_data::ObjectTransform>() as u64;
    assert_eq!(delta(before, stats(&s)), (1, object));
    // Despawning one and spawning another (with a mesh and a material
    // already on the GPU) reuses its slot: one write of one object's
    // bytes...
    let mesh = s.world.get::<Mesh>(objects[0]).unwrap().clone();
    let material = s.world.get::<PhongMaterial>(objects[0]).unwrap().clone();
    s.world.despawn(objects[3]);
    s.world.spawn((
        mesh,
        material,
        Transform::from_translation(DVec3::new(3.0, 0.0, 0.0)),
    ));
    let mid = stats(&s);
    s.update();
    // ... and the draw list's slot array from where the list changed (the
    // new object sits elsewhere in it): u32s, fewer than the 200 entries.
    let (writes, bytes) = delta(mid, stats(&s));
    let slots = bytes - object;
    assert!(
        writes == 2 && slots.is_multiple_of(4) && slots < 4 * 200,
        "{writes} writes, {bytes} bytes"
    );
    let mid = stats(&s);
    s.update();
    assert_eq!(delta(mid, stats(&s)), (0, 0));
}

#[test]
fn objects_share_one_bind_group_per_texture_set() {
    // 200 objects, 10 materials without maps: one texture set.
    let (mut s, _) = grid(200, 10);
    s.gpu_srgb8();
    assert_eq!(s.world.resource::<Renderer>().stats().object_bind_groups, 1);
    assert_eq!(s.world.resource::<Renderer>().draws().opaque.len(), 200);
    // Two more sets: a diffuse map, and the same map with another sampler.
    let texture = build::smooth_texture(16, 1);
    let mut ids = Vec::new();
    for (k, nearest) in [(0, false), (1, false), (2, true)] {
        let mut m = build::material(0.5, 0.3, 16.0);
        let mut map = TextureRef::srgb(texture.clone());
        if nearest {
            map.sampler.mag_filter = FilterMode::Nearest;
        }
        m.diffuse_map = Some(map);
        ids.push(build::sphere(
            &mut s.world,
            DVec3::new(k as f64, 1.0, 0.0),
            0.2,
            m,
        ));
    }
    s.gpu_srgb8();
    assert_eq!(s.world.resource::<Renderer>().stats().object_bind_groups, 3);
    // A set's group goes with its last user.
    s.world.despawn(ids[2]);
    s.update();
    assert_eq!(s.world.resource::<Renderer>().stats().object_bind_groups, 2);
}

/// Objects 40..200 of the growth test's grid.
fn spawn_rows_behind(s: &mut Scene) {
    for k in 40..200 {
        let at = DVec3::new((k % 10) as f64 * 0.5 - 2.25, 0.0, -((k / 10) as f64) * 0.5);
        let m = build::material(0.2 + 0.6 * (k % 3) as f32 / 3.0, 0.3, 16.0);
        build::coarse_sphere(&mut s.world, at, 0.2, m);
    }
}

#[test]
fn the_object_buffer_grows_and_every_object_still_renders_right() {
    // 40 objects fit the first buffer; 160 more make it grow twice while
    // the first ones are already on the GPU: the new buffer starts as a GPU
    // copy of the old one (nothing of the first 40 is written again), their
    // groups rebuilt on it.
    let (mut s, _) = grid(40, 4);
    let first = s.gpu_srgb8();
    spawn_rows_behind(&mut s);
    let grown = s.gpu_srgb8();
    // The same 200 objects prepared in one frame (no object on the GPU
    // before the buffer grew): the same image, byte for byte. The
    // reference comparison alone masks the small spheres' silhouettes,
    // most of their pixels at this size.
    let (mut once, _) = grid(40, 4);
    spawn_rows_behind(&mut once);
    assert!(grown == once.gpu_srgb8(), "the grown buffer lost objects");
    // The front rows (the first 40) are lit in both frames.
    let lit = |img: &[u8]| {
        img.chunks(4)
            .filter(|p| p[..3].iter().any(|&c| c > 20))
            .count()
    };
    assert!(
        lit(&first) > 200,
        "the first 40 objects cover {} pixels",
        lit(&first)
    );
    assert!(lit(&grown) > lit(&first));
    s.compare("object_buffer_growth").assert_core_tolerances();
    assert_eq!(s.world.resource::<Renderer>().draws().opaque.len(), 200);
}

#[test]
fn a_camera_move_over_10000_objects_tests_what_it_sees_not_every_object() {
    let mut s = Scene::new(128, 96);
    let cube = Mesh::new(phong_engine::mesh::cube(0.3));
    build::cube_grid(&mut s.world, &cube, 0..10_000, 10);
    // Over one part of the 40 x 40 m field, looking down at it.
    let camera = build::perspective(
        &mut s.world,
        DVec3::new(-15.0, 4.0, 5.0),
        DVec3::new(-15.0, 0.0, 3.0),
        50.0,
    );
    build::point_light(&mut s.world, DVec3::new(-15.0, 5.0, 5.0), Light::point());
    s.update();
    for step in 1..=3 {
        s.world.get_mut::<Transform>(camera).unwrap().translation.x += 0.5 * step as f64;
        s.update();
        let draws = s.world.resource::<Renderer>().draws();
        let drawn = draws.opaque.len();
        assert_eq!(drawn + draws.culled, 10_000);
        assert!((100..3000).contains(&drawn), "{drawn} drawn");
        // Only the objects of leaves the frustum's boundary crosses are
        // tested one by one, and the nodes above them: the work follows
        // what is drawn (about 230 here), not the 10,000 objects.
        let t = draws.tested;
        eprintln!("camera step {step}: {drawn} drawn, tested {t:?}");
        assert!(
            t.objects < 2 * drawn && t.nodes < 2 * drawn && t.objects + t.nodes < 1000,
            "step {step}: {t:?} for {drawn} drawn"
        );
    }
}

#[test]
fn materials_are_shared_by_content_and_written_once() {
    let (mut s, objects) = grid(200, 10);
    s.gpu_srgb8();
    assert_eq!(s.world.resource::<Renderer>().stats().materials, 10);
    // A new colour on one object: one new material, its bytes written once
    // (the object's own slot unchanged).
    let before = stats(&s);
    s.world
        .get_mut::<PhongMaterial>(objects[42])
        .unwrap()
        .diffuse = Vec3::new(0.9, 0.1, 0.1);
    s.update();
    let material = std::mem::size_of::<phong_engine::gpu_data::MaterialUniform>() as u64;
    assert_eq!(delta(before, stats(&s)), (1, material));
    assert_eq!(s.world.resource::<Renderer>().stats().materials, 11);
    // The same colour on another: shared.
    s.world
        .get_mut::<PhongMaterial>(objects[43])
        .unwrap()
        .diffuse = Vec3::new(0.9, 0.1, 0.1);
    s.update();
    assert_eq!(s.world.resource::<Renderer>().stats().materials, 11);
    // Its users gone, a material goes; the image is still the reference's.
    s.world.despawn(objects[42]);
    s.world.despawn(objects[43]);
    s.update();
    assert_eq!(s.world.resource::<Renderer>().stats().materials, 10);
    s.compare("shared_materials").assert_core_tolerances();
}

#[test]
fn moving_one_of_10000_objects_writes_its_bytes_only_and_an_idle_frame_nothing() {
    let mut s = Scene::new(128, 96);
    let cube = Mesh::new(phong_engine::mesh::cube(0.3));
    let objects = build::cube_grid(&mut s.world, &cube, 0..10_000, 10);
    build::cube_field_view(&mut s.world);
    s.update();
    let before = stats(&s);
    s.update();
    assert_eq!(delta(before, stats(&s)), (0, 0), "idle frame");
    // Turned in place: its transform changes, its bounds and the draw
    // order do not.
    s.world
        .get_mut::<Transform>(objects[6789])
        .unwrap()
        .rotation = glam::DQuat::from_rotation_y(0.3);
    let before = stats(&s);
    s.update();
    let object = std::mem::size_of::<phong_engine::gpu_data::ObjectTransform>() as u64;
    assert_eq!(delta(before, stats(&s)), (1, object));
}

/// The lecture's uniform strategies leave the same bytes in the light
/// buffer, so the same frame; what each writes: only the changed light
/// (default), the whole block every frame, or each light in a write of its
/// own every frame.
#[test]
fn the_light_upload_strategies_render_the_same_frame_and_write_what_they_say() {
    use phong_engine::gpu::LightUpload;
    let (mut s, mut lights, _) = scene();
    for i in 0..13 {
        let mut l = Light::point();
        l.diffuse = Vec3::splat(0.05);
        l.specular = Vec3::splat(0.05);
        let at = DVec3::new(i as f64 * 0.3 - 2.0, 0.8, -1.0);
        lights.push(build::point_light(&mut s.world, at, l));
    }
    let n = lights.len() as u64;
    let whole = LIGHT_HEADER_SIZE as u64 + n * LIGHT_STRIDE as u64;
    let mut frames = Vec::new();
    for (mode, moved, idle) in [
        (LightUpload::Changed, (1, LIGHT_STRIDE as u64), (0, 0)),
        (LightUpload::WholeEveryFrame, (1, whole), (1, whole)),
        (
            LightUpload::PerLightEveryFrame,
            (1 + n, whole),
            (1 + n, whole),
        ),
    ] {
        s.world
            .resource_mut::<Renderer>()
            .update_settings(|s| s.light_upload = mode);
        s.gpu_srgb8();
        // One light moves (the same place for every strategy), then a
        // frame where nothing does.
        s.world
            .get_mut::<Transform>(lights[7])
            .unwrap()
            .translation
            .x = 0.9;
        let before = stats(&s);
        frames.push(s.gpu_srgb8());
        assert_eq!(delta(before, stats(&s)), moved, "{mode:?}: a light moved");
        let before = stats(&s);
        s.update();
        assert_eq!(delta(before, stats(&s)), idle, "{mode:?}: idle");
        s.world
            .get_mut::<Transform>(lights[7])
            .unwrap()
            .translation
            .x = 0.5;
        s.gpu_srgb8();
        frames.push(s.gpu_srgb8());
    }
    // Each strategy's frame with the light moved, and with it back, is
    // the same as the others'.
    for k in [2, 4] {
        assert_eq!(frames[k], frames[0], "moved frame {k}");
        assert_eq!(
            frames[k + 1],
            frames[1],
            "frame {} with the light back",
            k + 1
        );
    }
    assert_ne!(frames[0], frames[1], "the light's move shows");
    s.compare("light_upload_per_light").assert_core_tolerances();
}

/// The lecture's two ways to switch lights render the same frame: sending
/// every light with an active flag the shader tests, or sending the enabled
/// ones only. A switch under the flag rewrites that one light; with enabled
/// lights only, the count changes and the lights after it move up a slot.
#[test]
fn switching_lights_by_flag_or_by_leaving_the_block_renders_the_same_frame() {
    use phong_engine::gather::LightSwitching;
    let (mut s, lights, _) = scene();
    s.world.get_mut::<Light>(lights[0]).unwrap().enabled = false;
    let enabled_only = s.gpu_srgb8();
    s.world.insert_resource(LightSwitching::ActiveFlag);
    let flagged = s.gpu_srgb8();
    assert_eq!(
        s.world
            .resource::<phong_engine::gather::GatheredLights>()
            .header
            .count,
        3,
        "the disabled light is sent"
    );
    assert_eq!(flagged, enabled_only, "a flagged light changed the frame");
    s.compare("active_flag").assert_core_tolerances();
    let before = stats(&s);
    s.world.get_mut::<Light>(lights[0]).unwrap().enabled = true;
    s.update();
    assert_eq!(delta(before, stats(&s)), (1, LIGHT_STRIDE as u64));
    s.world.remove_resource::<LightSwitching>();
    s.update();
    let before = stats(&s);
    s.world.get_mut::<Light>(lights[0]).unwrap().enabled = false;
    s.update();
    assert_eq!(
        delta(before, stats(&s)),
        (2, (LIGHT_HEADER_SIZE + 2 * LIGHT_STRIDE) as u64)
    );
    assert_eq!(s.gpu_srgb8(), enabled_only);
}
