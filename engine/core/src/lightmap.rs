//! The run-time side of baked lighting: layer weights (switchable and
//! flickering lamp banks), the bake's data ([`BakeOutput`]: atlases, layers,
//! instances) and the resources that say which lights left the per-fragment
//! loop.
//!
//! Data comes from the World ([`LightLayers`], the host's [`LightClock`]) and
//! from a bake (made by the `phong_bake` crate, which inserts
//! [`Lightmaps`] and a [`Lightmapped`] component on each lightmapped object);
//! it goes to `crate::gather` (which lights leave the per-fragment loop), to
//! the renderer (textures, lightmap UVs) and to the CPU reference.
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
use std::sync::{Arc, Weak};

use bevy_ecs::prelude::*;
use half::f16;

use crate::components::{
    AlphaMode, GlobalTransform, Light, LightLayer, LightmapUv, Mesh, MeshData, Mobility,
    PhongMaterial, StaticGeometry, TextureRef,
};

/// A layer's run-time weight `w_g`.
#[derive(Clone, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize, serde::Serialize))]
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
    /// The entity of each of the bake's Mixed lights, in the order of
    /// [`BakeOutput::mixed`] (what the texels' mask light indices count);
    /// `None` for one not found in the World.
    pub mixed_lights: Vec<Option<Entity>>,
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
    /// A freshly applied bake: not stale, no key check yet.
    pub fn new(
        output: Arc<BakeOutput>,
        mixed: HashMap<Entity, u8>,
        mixed_lights: Vec<Option<Entity>>,
        baked: HashSet<Entity>,
        material_flags: HashMap<Entity, (bool, bool, bool)>,
    ) -> Self {
        Self {
            output,
            mixed,
            mixed_lights,
            baked,
            stale: false,
            material_flags,
            key_checks: 0,
            warned_stale: false,
        }
    }

    /// Records a staleness check's result; true the first time the bake is
    /// found stale (the caller warns once).
    pub fn record_check(&mut self, stale: bool) -> bool {
        self.key_checks += 1;
        let first = stale && !self.warned_stale;
        if first {
            self.warned_stale = true;
        }
        if self.stale != stale {
            self.stale = stale;
        }
        first
    }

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

/// Whether a map of the material tiles the authored lightmap UV set (set 1
/// with a UV transform): the bake then generates its own charts.
pub fn tiles_uv1(m: &PhongMaterial) -> bool {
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

/// The settings of the applied bake (staleness checks recompute the key
/// with them).
#[derive(Resource, Clone, Debug, PartialEq)]
pub struct AppliedBakeSettings(pub BakeSettings);

/// Set by [`notice_static_changes`] when a static light or static object
/// changed this frame; `phong_bake::world::check_bake_staleness` then recomputes the key.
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

/// Inserts the resources the layer-weight and staleness systems use (the
/// systems themselves are scheduled by `phong_engine::plugin`).
pub fn install(world: &mut World) {
    world.init_resource::<LayerWeights>();
    world.init_resource::<StaticChangePending>();
}

/// Settings that affect a bake (all of them are hashed into the key).
#[derive(Clone, Debug, PartialEq)]
pub struct BakeSettings {
    /// Lightmap texel density, texels per metre of surface.
    pub texels_per_metre: f64,
    /// Empty texels kept between charts (at least 2).
    pub gutter_texels: u32,
    /// Largest atlas edge, texels.
    pub max_atlas_size: u32,
    /// Triangles whose normals differ by less than this share a chart
    /// (generated UVs), degrees.
    pub chart_angle_degrees: f64,
    /// Shadow rays per light per texel (1 = hard shadows).
    pub shadow_samples: u32,
    /// Light radius for soft shadows, metres (0 = point light).
    pub light_radius: f64,
    /// Force every shadow ray to report "visible" (tests of the baker
    /// against per-fragment evaluation).
    pub force_visible: bool,
}

impl Default for BakeSettings {
    fn default() -> Self {
        Self {
            texels_per_metre: 16.0,
            gutter_texels: 2,
            max_atlas_size: 4096,
            chart_angle_degrees: 10.0,
            shadow_samples: 1,
            light_radius: 0.0,
            force_visible: false,
        }
    }
}

/// The 256-bit key of a bake: a hash of everything that affects its output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BakeKey(pub [u8; 32]);

impl BakeKey {
    /// Lower-case hex, used as the cache file name.
    pub fn hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// One lightmap layer of one atlas: linear HDR irradiance-like values
/// `E_g = sum_m visibility * D_m` (RGB; values above 1 kept), row-major,
/// `size[0] * size[1]` texels. Alpha is 1 on texels a chart covers (or that
/// dilation filled) and 0 on empty texels.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedLayer {
    /// Index into [`BakeOutput::layers`].
    pub layer: u32,
    /// RGBA16F texels.
    pub texels: Vec<[f16; 4]>,
}

/// One atlas: its layers (only those that reach any of its texels) and the
/// Mixed lights' visibility mask.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedAtlas {
    /// Width and height, texels.
    pub size: [u32; 2],
    /// The layers present in this atlas, in ascending layer order.
    pub layers: Vec<BakedLayer>,
    /// Visibility of the Mixed lights, channel k for the lights assigned to
    /// channel k (0 = shadowed or out of the light's reach, 255 = visible:
    /// the shader skips a Mixed light whose channel reads 0); `None` when no
    /// Mixed light reaches the atlas.
    pub mask: Option<Vec<[u8; 4]>>,
    /// Beside the mask (present exactly when it is): per texel and channel,
    /// which Mixed light the channel holds there, as its index in
    /// [`BakeOutput::mixed`] plus one (0 = none). A fragment evaluates
    /// these (four at most), not every Mixed light.
    pub mask_lights: Option<Vec<[u16; 4]>>,
}

/// One lightmapped object as the bake placed it.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedInstance {
    /// Hash of the object's mesh, transform and material inputs, used to
    /// find the object again in a World (entity ids do not persist).
    pub object_hash: [u8; 32],
    /// Atlas index.
    pub atlas: u32,
    /// Bit g set when layer g reaches this object.
    pub layer_mask: u32,
    /// Atlas-space UV of every vertex of the lightmapped mesh.
    pub uv: Vec<[f32; 2]>,
    /// When the UVs were generated and vertices had to be split at chart
    /// boundaries: for each output vertex, the input vertex it copies, and
    /// the new triangle list. `None` when the mesh's vertices are kept.
    pub remap: Option<(Vec<u32>, Vec<u32>)>,
}

/// A Mixed light's place in the visibility masks.
#[derive(Clone, Debug, PartialEq)]
pub struct MixedChannel {
    /// Hash of the light's inputs (as [`BakedInstance::object_hash`]).
    pub light_hash: [u8; 32],
    /// Mask channel 0..=3, or `None` when more than four Mixed lights
    /// overlapped and this one was demoted to Baked (specular dropped).
    pub channel: Option<u8>,
}

/// Numbers about one bake, reported by the command line and benchmarks.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BakeStats {
    /// Covered texels evaluated (all atlases).
    pub texels: u64,
    /// Shadow rays actually traced.
    pub shadow_rays: u64,
    /// Wall time of the whole bake (UV planning, BVH, texel pass, dilation),
    /// seconds.
    pub seconds: f64,
    /// Wall time of the texel pass alone (positions, lights, shadow rays),
    /// seconds: shadow rays per second are `shadow_rays / trace_seconds`.
    pub trace_seconds: f64,
    /// Triangles in the shadow BVH.
    pub triangles: u64,
    /// Fraction of atlas texels covered by charts, per atlas.
    pub occupancy: Vec<f64>,
}

/// The result of a bake: what the cache stores and the runtime uploads.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeOutput {
    /// The key it was baked for.
    pub key: BakeKey,
    /// Layer names: index 0 is the base layer (`None`), then the named
    /// groups in ascending name order.
    pub layers: Vec<Option<String>>,
    /// The atlases.
    pub atlases: Vec<BakedAtlas>,
    /// The lightmapped objects.
    pub instances: Vec<BakedInstance>,
    /// The Mixed lights.
    pub mixed: Vec<MixedChannel>,
    /// Numbers about the bake (not part of equality-relevant content, but
    /// stored so a cache hit can still report them).
    pub stats: BakeStats,
}
