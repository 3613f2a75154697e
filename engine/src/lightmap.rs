//! The run-time side of baked lighting: layer weights (switchable and
//! flickering lamp banks), collecting bake inputs from the World, applying a
//! bake (cached or fresh) to it, and noticing when it goes stale.
//!
//! Data comes from the World: objects with [`StaticGeometry`], static
//! [`Light`]s, the [`LightLayers`] resource and the host's [`LightClock`].
//! It goes to [`crate::bake`] (a [`BakeScene`]), and back as the
//! [`Lightmaps`] resource plus a [`Lightmapped`] component on each
//! lightmapped object, which `crate::gather` (which lights leave the
//! per-fragment loop) and `crate::gpu` (textures, lightmap UVs) read.
//!
//! The rules (`docs/lighting-model.md`, "Static lights and lightmaps"):
//! - a lightmapped object takes the diffuse light of every baked static
//!   light from its layers `sum_g w_g E_g`, evaluates Mixed lights' specular
//!   per fragment times their mask channel, and every other light per
//!   fragment (dynamic lights, and static lights the bake does not contain,
//!   e.g. added since);
//! - an object without a lightmap (dynamic, or blended) is lit by every light
//!   per fragment, static ones scaled by their layer's weight;
//! - a static light's ambient counts in `A` times its layer's weight.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Weak};

use bevy_ecs::prelude::*;
use glam::DVec3;

use crate::bake::baker::{BakeError, BakeLight, BakeObject, BakeScene, Progress, bake};
use crate::bake::cache::{BakeCache, KeyHasher};
use crate::bake::{BakeKey, BakeOutput, BakeSettings, BakeStats};
use crate::components::{
    AlphaMode, BakeMode, GlobalTransform, Light, LightKind, LightLayer, LightmapUv, Mesh, MeshData,
    Mobility, PhongMaterial, RangeWindow, SpotCone, StaticGeometry, TextureRef,
};

/// A layer's run-time weight `w_g`.
#[derive(Clone, Debug, PartialEq, Default)]
pub enum LayerWeight {
    /// 1: as baked.
    #[default]
    On,
    /// 0: switched off.
    Off,
    /// A constant weight (0..; above 1 brightens).
    Dimmed(f32),
    /// Quake-style light style: one letter per step, `a` = 0, `m` = 1,
    /// `z` = 25/12, stepping `rate_hz` times per second of [`LightClock`].
    Flicker {
        /// Letters `a`..=`z`.
        pattern: String,
        /// Steps per second.
        rate_hz: f32,
    },
}

impl LayerWeight {
    /// The weight at `seconds` of the light clock.
    pub fn at(&self, seconds: f64) -> f32 {
        match self {
            LayerWeight::On => 1.0,
            LayerWeight::Off => 0.0,
            LayerWeight::Dimmed(w) => w.max(0.0),
            LayerWeight::Flicker { pattern, rate_hz } => {
                let steps = pattern.as_bytes();
                if steps.is_empty() {
                    return 1.0;
                }
                let i = (seconds * *rate_hz as f64).floor().max(0.0) as u64 % steps.len() as u64;
                let c = steps[i as usize].clamp(b'a', b'z');
                (c - b'a') as f32 / (b'm' - b'a') as f32
            }
        }
    }

    /// Checks a flicker pattern (letters `a`..=`z`, a positive finite rate).
    pub fn validate(&self) -> Result<(), String> {
        match self {
            LayerWeight::Dimmed(w) if !(w.is_finite() && *w >= 0.0) => {
                Err(format!("weight {w} must be a non-negative number"))
            }
            LayerWeight::Flicker { pattern, rate_hz } => {
                if pattern.is_empty() || !pattern.bytes().all(|c| c.is_ascii_lowercase()) {
                    Err(format!(
                        "pattern {pattern:?} must be one or more letters a..z"
                    ))
                } else if !(rate_hz.is_finite() && *rate_hz > 0.0) {
                    Err(format!("rate_hz {rate_hz} must be a positive number"))
                } else {
                    Ok(())
                }
            }
            _ => Ok(()),
        }
    }
}

/// The hosts's control over layers: a weight per named group (groups not
/// listed are on) and for the base layer.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct LightLayers {
    /// The base layer's weight.
    pub base: LayerWeight,
    /// Named groups' weights.
    pub groups: BTreeMap<String, LayerWeight>,
}

/// Seconds of the clock flicker patterns read (the host advances it; a
/// fixed-step benchmark advances it by its frame time).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct LightClock {
    /// Seconds.
    pub seconds: f64,
}

/// The resolved weights this frame (written by [`resolve_layer_weights`]
/// only when a value changes, so a steady layer costs nothing).
#[derive(Resource, Clone, Debug, PartialEq)]
pub struct LayerWeights {
    /// Base layer.
    pub base: f32,
    /// Named groups (groups not listed: 1).
    pub groups: BTreeMap<String, f32>,
}

impl Default for LayerWeights {
    fn default() -> Self {
        Self {
            base: 1.0,
            groups: BTreeMap::new(),
        }
    }
}

impl LayerWeights {
    /// The weight of a layer.
    pub fn of_layer(&self, layer: &LightLayer) -> f32 {
        match layer {
            LightLayer::Base => self.base,
            LightLayer::Group(g) => self.groups.get(g).copied().unwrap_or(1.0),
        }
    }

    /// The weight that scales a light's intensities (1 for dynamic lights).
    pub fn weight_of(&self, light: &Light) -> f32 {
        match &light.mobility {
            Mobility::Dynamic => 1.0,
            Mobility::Static { layer, .. } => self.of_layer(layer),
        }
    }

    /// The weight of a layer by its bake name (`None` = base).
    pub fn of_name(&self, name: Option<&str>) -> f32 {
        match name {
            None => self.base,
            Some(g) => self.groups.get(g).copied().unwrap_or(1.0),
        }
    }
}

/// Resolves [`LightLayers`] at [`LightClock`] into [`LayerWeights`].
pub fn resolve_layer_weights(
    layers: Option<Res<LightLayers>>,
    clock: Option<Res<LightClock>>,
    mut out: ResMut<LayerWeights>,
) {
    let Some(layers) = layers else { return };
    let t = clock.map_or(0.0, |c| c.seconds);
    let resolved = LayerWeights {
        base: layers.base.at(t),
        groups: layers
            .groups
            .iter()
            .map(|(k, w)| (k.clone(), w.at(t)))
            .collect(),
    };
    out.set_if_neq(resolved);
}

/// The applied bake.
#[derive(Resource, Clone, Debug)]
pub struct Lightmaps {
    /// The bake (shared with the GPU upload).
    pub output: Arc<BakeOutput>,
    /// Mixed lights with a mask channel.
    pub mixed: HashMap<Entity, u8>,
    /// Every static light the bake contains (its diffuse is in a layer).
    pub baked: HashSet<Entity>,
    /// Static lights or geometry changed since the bake.
    pub stale: bool,
    /// What the bake read of each static object's material
    /// ([`material_flags`]), to tell a relevant material change from an
    /// animated colour.
    pub material_flags: HashMap<Entity, (bool, bool, bool)>,
    /// Times the key was recomputed to check staleness (tests and
    /// profiling: it hashes all static geometry, so it must not happen on
    /// frames where nothing static changed).
    pub key_checks: u64,
    warned_stale: bool,
}

impl Lightmaps {
    /// GPU bytes per layer (over every atlas that carries it; `"base"` for
    /// the base layer), then the Mixed lights' masks as
    /// `("mixed-light masks", bytes)`.
    pub fn memory_per_layer(&self) -> Vec<(String, u64)> {
        let mut out = Vec::new();
        for (g, name) in self.output.layers.iter().enumerate() {
            let bytes: u64 = self
                .output
                .atlases
                .iter()
                .filter(|a| a.layers.iter().any(|l| l.layer == g as u32))
                .map(|a| a.size[0] as u64 * a.size[1] as u64 * 8)
                .sum();
            out.push((name.clone().unwrap_or_else(|| "base".into()), bytes));
        }
        let mask: u64 = self
            .output
            .atlases
            .iter()
            .filter(|a| a.mask.is_some())
            .map(|a| a.size[0] as u64 * a.size[1] as u64 * 4)
            .sum();
        out.push(("mixed-light masks".into(), mask));
        out
    }
}

/// A lightmapped object: its atlas, the layers that reach it and the mesh
/// the renderer draws in place of [`Mesh`] (the same vertices, split where
/// generated charts needed it, with the atlas UVs as the lightmap set).
#[derive(Component, Clone, Debug)]
pub struct Lightmapped {
    /// Atlas index in [`Lightmaps::output`].
    pub atlas: u32,
    /// Bit g: layer g reaches this object.
    pub layer_mask: u32,
    /// The mesh with lightmap UVs.
    pub mesh: Arc<MeshData>,
    /// The object's [`Mesh`] it was made from: if the object's mesh is
    /// replaced, the renderer draws the new one without a lightmap (and the
    /// bake is stale).
    pub source: Weak<MeshData>,
}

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

fn tiles_uv1(m: &PhongMaterial) -> bool {
    let tiles = |t: &Option<TextureRef>| {
        t.as_ref().is_some_and(|t| {
            t.uv_set == 1 && t.transform != crate::components::UvTransform::default()
        })
    };
    tiles(&m.diffuse_map)
        || tiles(&m.specular_map)
        || tiles(&m.emission_map)
        || tiles(&m.ambient_map)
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

/// Collects the bake inputs of a World (transforms must be propagated) and
/// their key under `settings`. Objects and lights are ordered by their
/// content hash, so spawn order does not change the bake.
pub fn collect(world: &mut World, settings: &BakeSettings) -> CollectedScene {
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
        let mut h = KeyHasher::new("phong static object");
        h.vec3s(&data.positions);
        h.vec3s(&data.normals);
        h.u32s(&data.indices);
        match &authored {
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
        let normal_from_local = crate::transform::normal_from_local(&g.0);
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
            h.finish(),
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

    let mut lights = Vec::new();
    let mut group_names = std::collections::BTreeSet::new();
    let mut ql = world.query::<(Entity, &Light, &GlobalTransform)>();
    for (e, l, g) in ql.iter(world) {
        let Mobility::Static { mode, layer } = &l.mobility else {
            continue;
        };
        if !l.enabled {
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
    let layer_of = |l: &LightLayer| match l {
        LightLayer::Base => 0,
        LightLayer::Group(n) => layers
            .iter()
            .position(|x| x.as_deref() == Some(n))
            .unwrap_or(0) as u32,
    };

    let mut key = KeyHasher::new("phong bake");
    hash_settings(&mut key, settings);
    key.u64(objects.len() as u64);
    for o in &objects {
        key.bytes(&o.0);
    }
    key.u64(lights.len() as u64);
    for l in &lights {
        key.bytes(&l.0);
    }
    let scene = BakeScene {
        key: key.finish_key(),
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
    let mixed = collected
        .scene
        .lights
        .iter()
        .zip(&collected.lights)
        .filter(|(l, _)| l.mixed)
        .zip(&output.mixed)
        .filter(|((l, _), m)| l.hash == m.light_hash)
        .filter_map(|((_, &e), m)| Some((e, m.channel?)))
        .collect();
    let material_flags = collected
        .objects
        .iter()
        .zip(&collected.scene.objects)
        .map(|(&e, o)| (e, (o.receives, o.casts, o.tiled_by_material)))
        .collect();
    world.insert_resource(Lightmaps {
        output,
        mixed,
        baked: collected.lights.iter().copied().collect(),
        stale: false,
        material_flags,
        key_checks: 0,
        warned_stale: false,
    });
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

/// The settings of the applied bake (staleness checks recompute the key
/// with them).
#[derive(Resource, Clone, Debug, PartialEq)]
pub struct AppliedBakeSettings(pub BakeSettings);

/// Set by [`notice_static_changes`] when a static light or static object
/// changed this frame; [`check_bake_staleness`] then recomputes the key.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StaticChangePending(pub bool);

/// Notices changes that may invalidate the bake: a static light, or a light
/// the bake contains (its parameters, mobility, transform, enabling,
/// removal), a static object's mesh or transform, a static object's
/// material where it changes what the bake reads (receives, casts, tiles
/// its lightmap UVs: animating a colour does not count), static geometry
/// added or removed. Other dynamic lights and objects, and layer weights,
/// are not looked at.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
pub fn notice_static_changes(
    lights: Query<(Entity, Ref<Light>, Ref<GlobalTransform>)>,
    objects: Query<
        (),
        (
            With<StaticGeometry>,
            Or<(
                Changed<Mesh>,
                Changed<GlobalTransform>,
                Added<StaticGeometry>,
            )>,
        ),
    >,
    materials: Query<
        (Entity, &Mesh, &PhongMaterial),
        (With<StaticGeometry>, Changed<PhongMaterial>),
    >,
    mut removed_static: RemovedComponents<StaticGeometry>,
    mut removed_lights: RemovedComponents<Light>,
    lightmaps: Option<Res<Lightmaps>>,
    mut pending: ResMut<StaticChangePending>,
) {
    let removed_static = removed_static.read().count() > 0;
    let removed: Vec<Entity> = removed_lights.read().collect();
    let Some(lm) = lightmaps else { return };
    if lm.is_added() {
        return;
    }
    let relevant = |e: Entity, l: &Light| {
        matches!(l.mobility, Mobility::Static { .. }) || lm.baked.contains(&e)
    };
    let light_changed = lights
        .iter()
        .any(|(e, l, g)| (l.is_changed() || g.is_changed()) && relevant(e, &l));
    let baked_light_removed = removed.iter().any(|e| lm.baked.contains(e));
    let material_changed = materials
        .iter()
        .any(|(e, mesh, m)| lm.material_flags.get(&e) != Some(&material_flags(&mesh.0, Some(m))));
    if light_changed
        || baked_light_removed
        || removed_static
        || material_changed
        || !objects.is_empty()
    {
        pending.0 = true;
    }
}

/// What the bake reads of an object's material: (receives a lightmap,
/// casts shadows, a map tiles its authored lightmap UVs).
pub fn material_flags(mesh: &MeshData, material: Option<&PhongMaterial>) -> (bool, bool, bool) {
    let blended = material.is_some_and(|m| matches!(m.alpha_mode, AlphaMode::Blend));
    let receives = material.is_some() && !blended;
    let tiled =
        matches!(mesh.lightmap_uv, Some(LightmapUv::Uv1)) && material.is_some_and(tiles_uv1);
    (receives, !blended, tiled)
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
    lm.key_checks += 1;
    let stale = key != lm.output.key;
    if stale && !lm.warned_stale {
        log::warn!(
            "static lights or static geometry changed since the lightmaps were baked: they are \
             stale until the scene is baked again (`phong bake`); warned once"
        );
        lm.warned_stale = true;
    }
    if lm.stale != stale {
        lm.stale = stale;
    }
}

/// Inserts the resources the layer-weight and staleness systems use (the
/// systems themselves are scheduled by [`crate::plugin::install_cpu`]).
pub fn install(world: &mut World) {
    world.init_resource::<LayerWeights>();
    world.init_resource::<StaticChangePending>();
}
