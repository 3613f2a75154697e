//! Bakes a World: collects the inputs of every static object and light
//! (ordered by content hash, keyed by every input), bakes or loads them from
//! the cache, and applies the result to the World as the [`Lightmaps`]
//! resource and a [`Lightmapped`] component per object; then notices when
//! that bake goes stale.
//!
//! Data comes from the World (transforms propagated) and goes back to it;
//! the renderer and the CPU reference read what [`apply`] inserts.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use bevy_ecs::prelude::*;
use glam::DVec3;

use crate::baker::{BakeError, BakeLight, BakeObject, BakeScene, Progress, bake};
use crate::cache::{BakeCache, KeyHasher};
use phong_core::components::{
    BakeMode, GlobalTransform, Light, LightKind, LightLayer, LightmapUv, Mesh, MeshData, Mobility,
    PhongMaterial, RangeWindow, SpotCone, StaticGeometry,
};
use phong_core::lightmap::{
    AppliedBakeSettings, BakeKey, BakeOutput, BakeSettings, BakeStats, LayerWeights, Lightmapped,
    Lightmaps, StaticChangePending, material_flags,
};

/// The bake inputs of a World, with the entities they came from.
pub struct CollectedScene {
    /// The plain-data scene.
    pub scene: BakeScene,
    /// Entity of each [`BakeScene::objects`] entry.
    pub objects: Vec<Entity>,
    /// Entity of each [`BakeScene::lights`] entry.
    pub lights: Vec<Entity>,
    /// Mesh of each object.
    meshes: Vec<Arc<MeshData>>,
}

fn hash_settings(h: &mut KeyHasher, s: &BakeSettings) {
    h.f64(s.texels_per_metre);
    h.u32(s.gutter_texels);
    h.u32(s.max_atlas_size);
    h.f64(s.chart_angle_degrees);
    h.u32(s.shadow_samples);
    h.f64(s.light_radius);
    h.u32(s.force_visible as u32);
}

fn hash_affine(h: &mut KeyHasher, g: &GlobalTransform) {
    for v in g.0.to_cols_array() {
        h.f64(v);
    }
}

fn hash_light(l: &Light, g: &GlobalTransform) -> [u8; 32] {
    let mut h = KeyHasher::new("phong static light");
    match l.kind {
        LightKind::Directional { direction } => {
            h.u32(0);
            h.f32s(&direction.to_array());
        }
        LightKind::Point => {
            h.u32(1);
        }
        LightKind::Spot { direction, cone } => {
            h.u32(2);
            h.f32s(&direction.to_array());
            match cone {
                SpotCone::Exponent { cutoff, exponent } => {
                    h.u32(0);
                    h.f32s(&[cutoff, exponent]);
                }
                SpotCone::Smooth { inner, outer } => {
                    h.u32(1);
                    h.f32s(&[inner, outer]);
                }
            }
        }
    }
    h.f32s(&l.diffuse.to_array());
    let a = l.attenuation;
    h.f32s(&[a.constant, a.linear, a.quadratic]);
    match l.range {
        None => {
            h.u32(0);
        }
        Some(r) => {
            h.u32(match r.window {
                RangeWindow::Hard => 1,
                RangeWindow::Smooth => 2,
            });
            h.f32(r.radius);
        }
    }
    if let Mobility::Static { mode, layer } = &l.mobility {
        h.u32(matches!(mode, BakeMode::Mixed) as u32);
        match layer {
            LightLayer::Base => {
                h.u32(0);
            }
            LightLayer::Group(g) => {
                h.u32(1);
                h.str(g);
            }
        }
    }
    hash_affine(&mut h, g);
    h.finish()
}

/// A collected static object: its content hash, entity, mesh, and the
/// object as the baker sees it (its hash field not yet set).
type ObjectEntry = ([u8; 32], Entity, Arc<MeshData>, BakeObject);

/// A collected static light: its content hash, entity, the light, its
/// transform, its bake mode and its layer.
type LightEntry = (
    [u8; 32],
    Entity,
    Light,
    GlobalTransform,
    BakeMode,
    LightLayer,
);

/// Collects the bake inputs of a World (transforms must be propagated) and
/// their key under `settings`. Objects and lights are ordered by their
/// content hash, so spawn order does not change the bake.
pub fn collect(world: &mut World, settings: &BakeSettings) -> CollectedScene {
    let objects = collect_objects(world);
    let (lights, layers) = collect_lights(world);
    let layer_of = |l: &LightLayer| match l {
        LightLayer::Base => 0,
        LightLayer::Group(n) => layers
            .iter()
            .position(|x| x.as_deref() == Some(n))
            .unwrap_or(0) as u32,
    };
    let scene = BakeScene {
        key: scene_key(settings, &objects, &lights),
        objects: objects
            .iter()
            .map(|(h, _, _, o)| BakeObject {
                hash: *h,
                ..o.clone()
            })
            .collect(),
        lights: lights
            .iter()
            .map(|(h, _, l, g, mode, layer)| BakeLight {
                hash: *h,
                light: l.clone(),
                global: *g,
                layer: layer_of(layer),
                mixed: matches!(mode, BakeMode::Mixed),
            })
            .collect(),
        layers: layers.clone(),
    };
    CollectedScene {
        scene,
        objects: objects.iter().map(|o| o.1).collect(),
        lights: lights.iter().map(|l| l.1).collect(),
        meshes: objects.into_iter().map(|o| o.2).collect(),
    }
}

/// Every valid static object in world space, ordered by content hash
/// (then entity index).
fn collect_objects(world: &mut World) -> Vec<ObjectEntry> {
    let mut objects = Vec::new();
    let mut q = world.query_filtered::<(Entity, &Mesh, &GlobalTransform, Option<&PhongMaterial>), With<StaticGeometry>>();
    for (e, mesh, g, material) in q.iter(world) {
        let data = &mesh.0;
        if let Err(err) = data.validate() {
            // The renderer does not draw it either (and logs it).
            log::warn!("static object {e} is not baked: {err}");
            continue;
        }
        let (receives, casts, tiled) = material_flags(data, material);
        let authored: Option<Vec<[f32; 2]>> = match &data.lightmap_uv {
            Some(LightmapUv::Uv1) => data.uv1.clone(),
            Some(LightmapUv::Own(v)) => Some(v.clone()),
            None => None,
        };
        let hash = hash_object(data, authored.as_deref(), (receives, casts, tiled), g);
        let normal_from_local = phong_core::transform::normal_from_local(&g.0);
        let positions = data
            .positions
            .iter()
            .map(|p| g.0.transform_point3(DVec3::from(p.map(f64::from))))
            .collect();
        let normals = data
            .normals
            .iter()
            .map(|n| (normal_from_local * DVec3::from(n.map(f64::from))).normalize_or_zero())
            .collect();
        objects.push((
            hash,
            e,
            data.clone(),
            BakeObject {
                hash: [0; 32],
                positions,
                normals,
                indices: data.indices.clone(),
                authored_uv: authored,
                tiled_by_material: tiled,
                receives,
                casts,
            },
        ));
    }
    objects.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.index_u32().cmp(&b.1.index_u32())));
    objects
}

/// The content hash of a static object: its mesh, authored lightmap UVs,
/// material flags `(receives, casts, tiled)` and transform.
fn hash_object(
    data: &MeshData,
    authored: Option<&[[f32; 2]]>,
    (receives, casts, tiled): (bool, bool, bool),
    g: &GlobalTransform,
) -> [u8; 32] {
    let mut h = KeyHasher::new("phong static object");
    h.vec3s(&data.positions);
    h.vec3s(&data.normals);
    h.u32s(&data.indices);
    match authored {
        Some(uv) => {
            h.u32(1);
            h.vec2s(uv);
        }
        None => {
            h.u32(0);
        }
    }
    h.u32(receives as u32);
    h.u32(casts as u32);
    h.u32(tiled as u32);
    hash_affine(&mut h, g);
    h.finish()
}

/// Every enabled, valid static light, ordered by content hash (then
/// entity index), and the layer names: the base layer, then the groups by
/// name.
fn collect_lights(world: &mut World) -> (Vec<LightEntry>, Vec<Option<String>>) {
    let mut lights = Vec::new();
    let mut group_names = std::collections::BTreeSet::new();
    let mut ql = world.query::<(Entity, &Light, &GlobalTransform)>();
    for (e, l, g) in ql.iter(world) {
        let Mobility::Static { mode, layer } = &l.mobility else {
            continue;
        };
        // Invalid lights are shaded nowhere (`phong_core::validate`).
        if !l.enabled || phong_core::validate::light(l).is_err() {
            continue;
        }
        if let LightLayer::Group(name) = layer {
            group_names.insert(name.clone());
        }
        lights.push((hash_light(l, g), e, l.clone(), *g, *mode, layer.clone()));
    }
    lights.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.index_u32().cmp(&b.1.index_u32())));
    let mut layers: Vec<Option<String>> = vec![None];
    layers.extend(group_names.into_iter().map(Some));
    (lights, layers)
}

/// The bake key: the settings and every object's and light's content
/// hash, in order.
fn scene_key(settings: &BakeSettings, objects: &[ObjectEntry], lights: &[LightEntry]) -> BakeKey {
    let mut key = KeyHasher::new("phong bake");
    hash_settings(&mut key, settings);
    key.u64(objects.len() as u64);
    for o in objects {
        key.bytes(&o.0);
    }
    key.u64(lights.len() as u64);
    for l in lights {
        key.bytes(&l.0);
    }
    key.finish_key()
}

/// The mesh a lightmapped object draws: its vertices (split by the remap
/// when charts needed it) with the atlas UVs as lightmap set.
fn lightmapped_mesh(
    source: &MeshData,
    uv: &[[f32; 2]],
    remap: Option<&(Vec<u32>, Vec<u32>)>,
) -> MeshData {
    let mut m = match remap {
        None => source.clone(),
        Some((map, indices)) => {
            let pick = |v: &[[f32; 3]]| map.iter().map(|&i| v[i as usize]).collect::<Vec<_>>();
            let pick2 = |v: &[[f32; 2]]| map.iter().map(|&i| v[i as usize]).collect::<Vec<_>>();
            MeshData {
                positions: pick(&source.positions),
                normals: pick(&source.normals),
                uv0: pick2(&source.uv0),
                uv1: source.uv1.as_ref().map(|u| pick2(u)),
                lightmap_uv: None,
                colors: source
                    .colors
                    .as_ref()
                    .map(|c| map.iter().map(|&i| c[i as usize]).collect()),
                indices: indices.clone(),
            }
        }
    };
    m.lightmap_uv = Some(LightmapUv::Own(uv.to_vec()));
    m
}

/// What applying a bake found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ApplyReport {
    /// Objects that got a lightmap.
    pub lightmapped: usize,
    /// Bake instances no object matched (the World changed).
    pub unmatched: usize,
}

/// Applies a bake to the World it was collected from: [`Lightmapped`] on
/// every matched object, and the [`Lightmaps`] resource.
pub fn apply(
    world: &mut World,
    collected: &CollectedScene,
    output: Arc<BakeOutput>,
) -> ApplyReport {
    let mut by_hash: HashMap<[u8; 32], Vec<usize>> = HashMap::new();
    for (i, o) in collected.scene.objects.iter().enumerate() {
        by_hash.entry(o.hash).or_default().push(i);
    }
    for v in by_hash.values_mut() {
        v.reverse();
    }
    // Forget lightmaps of an earlier bake.
    let old: Vec<Entity> = world
        .query_filtered::<Entity, With<Lightmapped>>()
        .iter(world)
        .collect();
    for e in old {
        world.entity_mut(e).remove::<Lightmapped>();
    }
    let mut report = ApplyReport::default();
    for inst in &output.instances {
        let Some(i) = by_hash.get_mut(&inst.object_hash).and_then(|v| v.pop()) else {
            report.unmatched += 1;
            continue;
        };
        let mesh = lightmapped_mesh(&collected.meshes[i], &inst.uv, inst.remap.as_ref());
        world.entity_mut(collected.objects[i]).insert(Lightmapped {
            atlas: inst.atlas,
            layer_mask: inst.layer_mask,
            mesh: Arc::new(mesh),
            source: Arc::downgrade(&collected.meshes[i]),
        });
        report.lightmapped += 1;
    }
    // The bake's Mixed lights are the collected Mixed lights in the same
    // order (same key, same sort), so identical lights map one to one.
    let matched: Vec<Option<(Entity, Option<u8>)>> = collected
        .scene
        .lights
        .iter()
        .zip(&collected.lights)
        .filter(|(l, _)| l.mixed)
        .zip(&output.mixed)
        .map(|((l, &e), m)| (l.hash == m.light_hash).then_some((e, m.channel)))
        .collect();
    let mixed = matched
        .iter()
        .flatten()
        .filter_map(|&(e, c)| Some((e, c?)))
        .collect();
    let mut mixed_lights: Vec<Option<Entity>> = matched.iter().map(|m| m.map(|(e, _)| e)).collect();
    mixed_lights.resize(output.mixed.len(), None);
    let material_flags = collected
        .objects
        .iter()
        .zip(&collected.scene.objects)
        .map(|(&e, o)| (e, (o.receives, o.casts, o.tiled_by_material)))
        .collect();
    world.insert_resource(Lightmaps::new(
        output,
        mixed,
        mixed_lights,
        collected.lights.iter().copied().collect(),
        material_flags,
    ));
    world.init_resource::<LayerWeights>();
    report
}

/// How [`bake_world`] got its lightmaps.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeReport {
    /// The key.
    pub key: BakeKey,
    /// Loaded from the cache (no texel was baked).
    pub from_cache: bool,
    /// The cache file, when a cache is used.
    pub path: Option<PathBuf>,
    /// Numbers of the bake (as stored, for a cache hit).
    pub stats: BakeStats,
    /// What applying it found.
    pub applied: ApplyReport,
}

/// [`bake_world`] with the default run: no cache, no progress report, never
/// cancelled (tools, tests and benchmarks that bake what they measure).
pub fn bake_world_now(world: &mut World, settings: &BakeSettings) -> Result<BakeReport, BakeError> {
    bake_world(world, settings, None, &|_, _| {}, &AtomicBool::new(false))
}

/// Bakes on demand: collects the inputs, loads the bake from `cache` when
/// its key is there (a corrupted entry is discarded and rebaked), otherwise
/// bakes (parallel, cancellable) and stores it atomically; then applies it.
pub fn bake_world(
    world: &mut World,
    settings: &BakeSettings,
    cache: Option<&BakeCache>,
    progress: Progress<'_>,
    cancel: &AtomicBool,
) -> Result<BakeReport, BakeError> {
    let collected = collect(world, settings);
    let key = collected.scene.key;
    let cached = match cache {
        Some(c) => c.load(&key)?,
        None => None,
    };
    let (output, from_cache) = match cached {
        Some(out) => (out, true),
        None => (bake(&collected.scene, settings, progress, cancel)?, false),
    };
    let path = match cache {
        Some(c) if !from_cache => Some(c.store(&output)?),
        Some(c) => Some(c.path_for(&key)),
        None => None,
    };
    let stats = output.stats.clone();
    let applied = apply(world, &collected, Arc::new(output));
    world.insert_resource(AppliedBakeSettings(settings.clone()));
    Ok(BakeReport {
        key,
        from_cache,
        path,
        stats,
        applied,
    })
}

/// Recomputes the bake key when [`StaticChangePending`] is set and marks
/// [`Lightmaps::stale`] (warning once) when it no longer matches the bake.
pub fn check_bake_staleness(world: &mut World) {
    if !world
        .get_resource::<StaticChangePending>()
        .is_some_and(|p| p.0)
    {
        return;
    }
    world.resource_mut::<StaticChangePending>().0 = false;
    let Some(settings) = world
        .get_resource::<AppliedBakeSettings>()
        .map(|s| s.0.clone())
    else {
        return;
    };
    let key = collect(world, &settings).scene.key;
    let Some(mut lm) = world.get_resource_mut::<Lightmaps>() else {
        return;
    };
    let stale = key != lm.output.key;
    if lm.record_check(stale) {
        log::warn!(
            "static lights or static geometry changed since the lightmaps were baked: they are \
             stale until the scene is baked again (`phong bake`); warned once"
        );
    }
}
