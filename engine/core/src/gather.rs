//! Gathering lights: ECS [`Light`] + [`GlobalTransform`] + the active
//! [`View`] -> the packed light uniform block ([`GatheredLights`]).
//!
//! Where data goes: `phong_render` uploads `header + count * stride` bytes
//! of [`GatheredLights`] into the light UBO when its `version` changes.
//!
//! The steps, each a function below:
//! 1. **change check**: nothing is rebuilt when no light, light transform,
//!    view or scene setting changed and no light was removed;
//! 2. **collect**: enabled lights only; their ambient is summed into A first
//!    (ambient is never culled or dropped);
//! 3. **cull**: a light with a range whose sphere misses the view frustum is
//!    dropped (the lecture's "source too far -> skip");
//! 4. **select**: with more lights than capacity, keep the most important
//!    ([`importance`]) with hysteresis, warn once;
//! 5. **order**: (partition, kind, stable id) so the shader walks
//!    contiguous ranges: dynamic lights first, then static;
//! 6. **pack**: into [`GpuLight`]s, camera-relative, and bump `version` only
//!    when the bytes differ.

use std::collections::HashSet;

use bevy_ecs::prelude::*;
use bytemuck::{Pod, Zeroable};
use glam::{DVec3, Vec3};

use crate::components::{
    GlobalTransform, Light, LightKind, LightRange, Mobility, RangeWindow, SceneSettings, SpotCone,
};
use crate::lightmap::{LayerWeights, Lightmaps};
use crate::view::View;

/// Light kind codes shared with WGSL (emitted into the generated header).
pub mod kind {
    /// Directional light.
    pub const DIRECTIONAL: u32 = 0;
    /// Point light.
    pub const POINT: u32 = 1;
    /// Spot light.
    pub const SPOT: u32 = 2;
}

/// Range window codes shared with WGSL.
pub mod range_mode {
    /// No range.
    pub const NONE: u32 = 0;
    /// Hard cut at the radius.
    pub const HARD: u32 = 1;
    /// glTF's smooth window.
    pub const SMOOTH: u32 = 2;
}

/// Spot cone codes shared with WGSL.
pub mod cone_mode {
    /// No cone (point/directional, or cutoff = 180 degrees).
    pub const NONE: u32 = 0;
    /// The lecture's cutoff + exponent.
    pub const EXPONENT: u32 = 1;
    /// glTF's smoothstep between outer and inner.
    pub const SMOOTH: u32 = 2;
}

/// One light as the shader reads it (WGSL `Light` in `shaders/phong.wgsl`;
/// the layout is checked member by member against naga's reflection of the
/// WGSL in a test, so the two cannot drift).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuLight {
    /// Camera-relative position (point and spot).
    pub position: [f32; 3],
    /// [`kind`] code.
    pub kind: u32,
    /// Unit travel direction (directional and spot), world axes.
    pub direction: [f32; 3],
    /// Range radius (when `range_mode` is not NONE).
    pub range: f32,
    /// Diffuse intensity i_d.
    pub diffuse: [f32; 3],
    /// [`range_mode`] code.
    pub range_mode: u32,
    /// Specular intensity i_s.
    pub specular: [f32; 3],
    /// [`cone_mode`] code.
    pub cone_mode: u32,
    /// kc, kl, kq.
    pub attenuation: [f32; 3],
    /// Spot exponent (EXPONENT cone).
    pub spot_exponent: f32,
    /// cos(cutoff) (EXPONENT) or cos(outer) (SMOOTH).
    pub cos_outer: f32,
    /// cos(inner) (SMOOTH).
    pub cos_inner: f32,
    /// Shadow-mask channel 0..=3 of a Mixed light (read in the mixed range
    /// only).
    pub mask_channel: u32,
    /// 1 for a light to shade; 0 for a disabled light sent flagged
    /// ([`LightSwitching::ActiveFlag`]).
    pub switched_on: u32,
}

/// The header of the light block (WGSL `LightBlock` up to `lights`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct LightHeader {
    /// A = scene ambient + every enabled light's ambient.
    pub ambient: [f32; 3],
    /// Lights uploaded (dynamic + static).
    pub count: u32,
    /// Lights in the live range `[0, dynamic_count)`: dynamic lights, and
    /// static lights the applied bake does not contain.
    pub dynamic_count: u32,
    /// Lights in the static range `[dynamic_count, count)`.
    pub static_count: u32,
    /// The static range starts with this many Mixed lights that have a
    /// shadow-mask channel; the rest of it is in the lightmaps.
    pub mixed_count: u32,
    /// The live range starts with this many lights without a range
    /// (directional lights, unranged point and spot lights); the ranged
    /// live lights follow, up to `dynamic_count` (what the renderer culls
    /// per screen cluster).
    pub unranged_count: u32,
    /// Run-time weight `w_g` of lightmap layer g at `[g / 4][g % 4]`.
    pub layer_weights: [[f32; 4]; 8],
}

/// Byte stride of one [`GpuLight`].
pub const LIGHT_STRIDE: usize = std::mem::size_of::<GpuLight>();
/// Byte size of [`LightHeader`] (offset of the light array).
pub const LIGHT_HEADER_SIZE: usize = std::mem::size_of::<LightHeader>();
/// Upper bound on the capacity whatever the device allows: past this, a
/// forward renderer wants clustering, not a longer loop.
pub const MAX_LIGHT_CAPACITY: u32 = 4096;

/// The number of lights that fit one uniform binding of the given size.
pub fn capacity_for_binding_size(max_uniform_buffer_binding_size: u64) -> u32 {
    let fit = max_uniform_buffer_binding_size.saturating_sub(LIGHT_HEADER_SIZE as u64)
        / LIGHT_STRIDE as u64;
    (fit.min(MAX_LIGHT_CAPACITY as u64) as u32).max(1)
}

/// Light capacity of the light UBO (a resource fixed once per device).
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct LightCapacity(pub u32);

/// The lecture's "source too far -> skip" as a setting (a resource; absent:
/// off): a point or spot light reaches no farther than where its largest
/// possible contribution, `max_channel(i_d + i_s) * w * att(d)` (layer weight
/// w, spot factor and N.L bounded by 1), falls to `threshold`. Gathering
/// gives such a light a hard range there (the shorter of that and its own
/// hard range), so the view's culling, the screen clusters and the shader's
/// range test skip it beyond; a light that never reaches the threshold is
/// left out of the block (its ambient stays). Lights with a smooth window
/// keep it (their contribution already ends at its radius) and directional
/// lights are never cut.
///
/// The error it allows: at most `threshold` per light skipped at a pixel,
/// times the material colour and the exposure (so `threshold = 1/255` with
/// white materials and exposure 1 moves a pixel by at most one code per
/// light skipped there, before sRGB encoding). The CPU reference never
/// applies it: it renders the frame the cut approximates.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct LightCutoff {
    /// The contribution below which a light is skipped (linear, > 0).
    pub threshold: f32,
}

impl LightCutoff {
    /// The distance at which `light`, scaled by `weight`, can contribute at
    /// most the threshold: `Some(0.0)` when it never contributes more,
    /// `None` when its attenuation never falls that far (kl = kq = 0) or
    /// the cut does not apply (directional, smooth window, threshold not
    /// positive and finite).
    pub fn distance(&self, light: &Light, weight: f32) -> Option<f32> {
        let t = self.threshold as f64;
        if !(t > 0.0 && t.is_finite())
            || matches!(light.kind, LightKind::Directional { .. })
            || light.range.is_some_and(|r| r.window == RangeWindow::Smooth)
        {
            return None;
        }
        let peak =
            (light.diffuse + light.specular).max_element().max(0.0) as f64 * weight.max(0.0) as f64;
        let a = light.attenuation;
        let (kc, kl, kq) = (a.constant as f64, a.linear as f64, a.quadratic as f64);
        // att(d) = 1 / max(kc + kl d + kq d^2, 1e-4): solve for peak / t.
        let target = peak / t;
        if target <= kc.max(1e-4) {
            return Some(0.0);
        }
        let c = kc - target;
        let d = if kq > 0.0 {
            (-kl + (kl * kl - 4.0 * kq * c).sqrt()) / (2.0 * kq)
        } else if kl > 0.0 {
            -c / kl
        } else {
            return None;
        };
        Some(d as f32)
    }

    /// `light` as gathering sees it: its range shortened to the cut, or
    /// `None` when it never reaches the threshold.
    pub fn apply(&self, light: &Light, weight: f32) -> Option<Light> {
        let mut out = light.clone();
        match self.distance(light, weight) {
            None => {}
            Some(d) if d <= 0.0 => return None,
            Some(d) => {
                let radius = light.range.map_or(d, |r| r.radius.min(d));
                out.range = Some(LightRange {
                    radius,
                    window: RangeWindow::Hard,
                });
            }
        }
        Some(out)
    }
}

/// The lecture's two ways to switch lights (a resource; absent:
/// [`LightSwitching::EnabledOnly`]).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize, serde::Serialize))]
pub enum LightSwitching {
    /// Only enabled lights are sent: a switched-off light leaves the block
    /// (the lights after it move up a slot) and costs the shader nothing.
    #[default]
    EnabledOnly,
    /// Every live light is sent, a disabled one with [`GpuLight::switched_on`]
    /// 0 (no ambient), and the shader tests the flag before evaluating a
    /// light: a switch rewrites one light, every fragment pays the test and
    /// the loop over the switched-off lights. Disabled static lights a bake
    /// holds stay out of the block either way.
    ActiveFlag,
}

/// The settings of a rebuild beside the lights, the view and the bake:
/// the distance skip and the way switched-off lights are sent (from their
/// resources).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GatherOptions {
    /// The distance skip, if on.
    pub cutoff: Option<LightCutoff>,
    /// How switched-off lights are sent.
    pub switching: LightSwitching,
}

/// The active view for this frame (a resource; `None` without a camera).
/// Written by [`update_active_view`] only when it changes.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct ActiveView(pub Option<View>);

/// The extra views for this frame (a resource): one per active camera with
/// an [`crate::components::ExtraView`], in entity order. Written by
/// [`update_active_view`] only when it changes.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct ExtraViews(pub Vec<View>);

/// Recomputes [`ActiveView`] from the first active camera (not an extra
/// view) and the target size in [`crate::components::RenderSettings`], and
/// [`ExtraViews`] from the extra views' cameras.
pub fn update_active_view(world: &mut World) {
    let (w, h) = world
        .get_resource::<crate::components::RenderSettings>()
        .map(|s| (s.width, s.height))
        .unwrap_or((1, 1));
    let view = View::from_world(world, w, h);
    let extras = View::extras_from_world(world);
    let mut active = world.get_resource_or_insert_with(ActiveView::default);
    active.set_if_neq(ActiveView(view));
    let mut extra = world.get_resource_or_insert_with(ExtraViews::default);
    extra.set_if_neq(ExtraViews(extras));
}

/// The light block of one extra view: gathered like the main view's
/// ([`GatheredLights`]), culled against its own frustum, camera-relative to
/// its own camera, with its own selection when the lights exceed the
/// capacity.
#[derive(Debug)]
pub struct ViewLights {
    /// The view the block was gathered for.
    pub view: View,
    /// Its light block.
    pub lights: GatheredLights,
}

/// The extra views' light blocks (a resource), in [`ExtraViews`] order.
#[derive(Resource, Debug, Default)]
pub struct ExtraViewLights(pub Vec<ViewLights>);

impl ExtraViewLights {
    /// The light block of the extra view of `camera`.
    pub fn get(&self, camera: Entity) -> Option<&GatheredLights> {
        self.0
            .iter()
            .find(|v| v.view.camera == camera)
            .map(|v| &v.lights)
    }
}

/// The packed light block and the state that selection keeps between frames.
#[derive(Resource, Debug, Default)]
pub struct GatheredLights {
    /// The header to upload.
    pub header: LightHeader,
    /// The lights to upload, in shader order.
    pub lights: Vec<GpuLight>,
    /// The entity of each packed light, same order.
    pub entities: Vec<Entity>,
    /// Bumped whenever header or lights change; the uploader compares it.
    pub version: u64,
    /// Lights culled by range this rebuild (the [`LightCutoff`]'s ranges
    /// included).
    pub culled: usize,
    /// Lights the [`LightCutoff`] shortened or left out this rebuild.
    pub cut: usize,
    /// Lights dropped for capacity this rebuild.
    pub dropped: usize,
    /// Full rebuilds run (for tests and benchmarks).
    pub rebuilds: u64,
    /// Enabled lights skipped at the last rebuild because they break a rule
    /// of [`crate::validate::light`] (each warned about once).
    pub invalid: usize,
    kept: HashSet<Entity>,
    options: GatherOptions,
    warned_invalid: HashSet<Entity>,
    warned_over_capacity: bool,
    scratch: Vec<Candidate>,
    order_scratch: Vec<(u64, u32)>,
}

impl GatheredLights {
    /// Byte image of what the GPU needs this frame: header then `count`
    /// lights (never the whole capacity).
    pub fn bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(LIGHT_HEADER_SIZE + self.lights.len() * LIGHT_STRIDE);
        out.extend_from_slice(bytemuck::bytes_of(&self.header));
        out.extend_from_slice(bytemuck::cast_slice(&self.lights));
        out
    }
}

/// Importance bonus of a light kept last rebuild: a newcomer must be this
/// many times more important to displace it, so lights near the boundary do
/// not pop in and out as the camera moves.
pub const HYSTERESIS: f64 = 1.5;

#[derive(Clone, Debug)]
struct Candidate {
    entity: Entity,
    order: u64,
    importance: f64,
    light: GpuLight,
}

/// The selection rule for more lights than capacity: an upper bound on the
/// light's peak contribution anywhere in the view frustum,
/// `luminance(i_d + i_s) * att(d_min) * win(d_min)`, with `d_min` the
/// conservative distance from the light to the frustum
/// ([`View::distance_to_frustum`]) and the spot factor bounded by 1.
/// Directional lights have att = 1.
pub fn importance(light: &Light, relative_position: DVec3, view: Option<&View>) -> f64 {
    let lum = |c: Vec3| (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z) as f64;
    let intensity = lum(light.diffuse) + lum(light.specular);
    if let LightKind::Directional { .. } = light.kind {
        return intensity;
    }
    let d = view.map_or(0.0, |v| v.distance_to_frustum(relative_position));
    let a = light.attenuation;
    let att =
        1.0 / (a.constant as f64 + a.linear as f64 * d + a.quadratic as f64 * d * d).max(1e-4);
    let win = match light.range {
        Some(r) if d > r.radius as f64 => 0.0,
        Some(r) if r.window == RangeWindow::Smooth => (1.0 - (d / r.radius as f64).powi(4))
            .clamp(0.0, 1.0)
            .powi(2),
        _ => 1.0,
    };
    intensity * att * win
}

/// Packs one light, camera-relative.
///
/// `weight` is the light's layer weight (1 for dynamic lights): it scales
/// both intensities, so a dimmed bank of lamps dims on unlightmapped
/// objects too.
pub fn pack_light(
    light: &Light,
    global: &GlobalTransform,
    camera_position: DVec3,
    weight: f32,
) -> GpuLight {
    let rel = (global.translation() - camera_position).as_vec3();
    let world_dir = |d: Vec3| {
        (global.0.matrix3 * d.as_dvec3())
            .normalize_or_zero()
            .as_vec3()
            .to_array()
    };
    let (kind, direction, cone_mode, exponent, cos_outer, cos_inner) = match light.kind {
        LightKind::Directional { direction } => (
            kind::DIRECTIONAL,
            world_dir(direction),
            cone_mode::NONE,
            0.0,
            -1.0,
            -1.0,
        ),
        LightKind::Point => (kind::POINT, [0.0; 3], cone_mode::NONE, 0.0, -1.0, -1.0),
        LightKind::Spot { direction, cone } => {
            let dir = world_dir(direction);
            match cone {
                SpotCone::Exponent { cutoff, exponent }
                    if crate::validate::is_unbounded_cutoff(cutoff) =>
                {
                    (kind::SPOT, dir, cone_mode::NONE, exponent, -1.0, -1.0)
                }
                SpotCone::Exponent { cutoff, exponent } => (
                    kind::SPOT,
                    dir,
                    cone_mode::EXPONENT,
                    exponent,
                    cutoff.cos(),
                    1.0,
                ),
                SpotCone::Smooth { inner, outer } => (
                    kind::SPOT,
                    dir,
                    cone_mode::SMOOTH,
                    0.0,
                    outer.cos(),
                    inner.cos(),
                ),
            }
        }
    };
    let (range, range_mode) = match light.range {
        None => (0.0, range_mode::NONE),
        Some(r) => (
            r.radius,
            match r.window {
                RangeWindow::Hard => range_mode::HARD,
                RangeWindow::Smooth => range_mode::SMOOTH,
            },
        ),
    };
    let a = light.attenuation;
    GpuLight {
        position: rel.to_array(),
        kind,
        direction,
        range,
        diffuse: (light.diffuse * weight).to_array(),
        range_mode,
        specular: (light.specular * weight).to_array(),
        cone_mode,
        attenuation: [a.constant, a.linear, a.quadratic],
        spot_exponent: exponent,
        cos_outer,
        cos_inner,
        mask_channel: 0,
        switched_on: 1,
    }
}

/// Whether a light can reach the view at all (only lights with a range can
/// be culled; the sphere test is conservative).
pub fn reaches_view(light: &Light, relative_position: DVec3, view: Option<&View>) -> bool {
    match (light.kind, light.range, view) {
        (LightKind::Directional { .. }, _, _) | (_, None, _) | (_, _, None) => true,
        (_, Some(r), Some(v)) => v.sphere_visible(relative_position, r.radius as f64),
    }
}

/// The gathering system (see the module docs for its steps).
#[allow(clippy::too_many_arguments)]
pub fn gather_lights(
    lights: Query<(Entity, Ref<Light>, Ref<GlobalTransform>)>,
    mut removed: RemovedComponents<Light>,
    view: Res<ActiveView>,
    settings: Option<Res<SceneSettings>>,
    capacity: Res<LightCapacity>,
    weights: Option<Res<LayerWeights>>,
    lightmaps: Option<Res<Lightmaps>>,
    mut out: ResMut<GatheredLights>,
    extras: Option<Res<ExtraViews>>,
    extra_out: Option<ResMut<ExtraViewLights>>,
    cutoff: Option<Res<LightCutoff>>,
    switching: Option<Res<LightSwitching>>,
) {
    let any_removed = removed.read().count() > 0;
    let options = GatherOptions {
        cutoff: cutoff.map(|c| *c),
        switching: switching.map(|s| *s).unwrap_or_default(),
    };
    let settings_changed = settings.as_ref().is_some_and(|s| s.is_changed());
    // What every view's block depends on besides its view.
    let scene_changed = any_removed
        || settings_changed
        || capacity.is_changed()
        || weights.as_ref().is_some_and(|w| w.is_changed())
        || lightmaps.as_ref().is_some_and(|l| l.is_changed())
        || out.options != options
        || lights
            .iter()
            .any(|(_, l, g)| l.is_changed() || g.is_changed());
    let settings = settings.map(|s| *s).unwrap_or_default();
    let baked = BakedLights {
        weights: weights.as_deref(),
        lightmaps: lightmaps.as_deref(),
    };
    let gather = |view: Option<&View>, out: &mut GatheredLights| {
        rebuild(
            lights
                .iter()
                .map(|(e, l, g)| (e, l.into_inner(), g.into_inner())),
            view,
            &settings,
            capacity.0 as usize,
            &baked,
            options,
            out,
        );
    };
    if out.rebuilds == 0 || scene_changed || view.is_changed() {
        gather(view.0.as_ref(), &mut out);
    }
    // Each extra view's block: kept across frames (its selection has
    // hysteresis), rebuilt when the scene or that view changed.
    let (Some(extras), Some(mut extra_out)) = (extras, extra_out) else {
        return;
    };
    if !extras.is_changed() && !scene_changed {
        return;
    }
    let mut old = std::mem::take(&mut extra_out.0);
    for v in &extras.0 {
        let kept = old
            .iter()
            .position(|o| o.view.camera == v.camera)
            .map(|i| old.swap_remove(i));
        let mut entry = kept.unwrap_or_else(|| ViewLights {
            view: *v,
            lights: GatheredLights::default(),
        });
        if entry.lights.rebuilds == 0 || scene_changed || entry.view != *v {
            entry.view = *v;
            gather(Some(v), &mut entry.lights);
        }
        extra_out.0.push(entry);
    }
}

/// What gathering needs to know of baked lighting: the layer weights and
/// the applied bake (which static lights it contains, the Mixed lights'
/// mask channels).
#[derive(Clone, Copy, Debug, Default)]
pub struct BakedLights<'a> {
    /// Resolved layer weights (all 1 when absent).
    pub weights: Option<&'a LayerWeights>,
    /// The applied bake, if any.
    pub lightmaps: Option<&'a Lightmaps>,
}

impl BakedLights<'_> {
    fn weight(&self, light: &Light) -> f32 {
        self.weights.map_or(1.0, |w| w.weight_of(light))
    }

    /// Partition: 0 live (dynamic, or static but not in the applied bake),
    /// 1 Mixed with a mask channel, 2 in the lightmaps (or static with no
    /// bake applied). A light the bake contains stays out of the live range
    /// even if it has become dynamic since (its diffuse is in the lightmap
    /// until the stale bake is redone; counting it live too would count it
    /// twice).
    fn partition(&self, light: &Light, entity: Entity) -> (u64, u32) {
        match self.lightmaps {
            Some(lm) if lm.baked.contains(&entity) => match lm.mixed.get(&entity) {
                Some(&c) => (1, c as u32),
                None => (2, 0),
            },
            Some(_) => (0, 0),
            None => match light.mobility {
                Mobility::Dynamic => (0, 0),
                Mobility::Static { .. } => (2, 0),
            },
        }
    }

    fn layer_weights(&self) -> [[f32; 4]; 8] {
        let mut out = [[1.0; 4]; 8];
        if let (Some(lm), Some(w)) = (self.lightmaps, self.weights) {
            for (g, name) in lm.output.layers.iter().enumerate().take(32) {
                out[g / 4][g % 4] = w.of_name(name.as_deref());
            }
        }
        out
    }
}

/// One full rebuild from an iterator of lights (used by the system and by
/// benchmarks).
pub fn rebuild<'a>(
    lights: impl Iterator<Item = (Entity, &'a Light, &'a GlobalTransform)>,
    view: Option<&View>,
    settings: &SceneSettings,
    capacity: usize,
    baked: &BakedLights,
    options: GatherOptions,
    out: &mut GatheredLights,
) {
    out.rebuilds += 1;
    out.options = options;
    let camera = view.map_or(DVec3::ZERO, |v| v.camera_position);
    // Importance is only needed when the lights may not fit.
    let may_overflow = lights.size_hint().1.is_none_or(|n| n > capacity);
    let mut collect = Collect {
        view,
        baked,
        options,
        camera,
        may_overflow,
        ambient: settings.ambient,
        cut: 0,
        culled: 0,
        invalid: 0,
    };
    let mut candidates = std::mem::take(&mut out.scratch);
    candidates.clear();
    for (entity, light, global) in lights {
        collect.light(
            entity,
            light,
            global,
            &mut candidates,
            &mut out.warned_invalid,
        );
    }
    let dropped = select(&mut candidates, capacity, out);
    let order = shader_order(&candidates, std::mem::take(&mut out.order_scratch));
    let header = light_header(&order, collect.ambient, baked);
    pack_in_order(&header, &order, &candidates, out);
    out.culled = collect.culled;
    out.cut = collect.cut;
    out.dropped = dropped;
    out.invalid = collect.invalid;
    out.scratch = candidates;
    out.order_scratch = order;
}

/// A rebuild's collect and cull steps: each light either counted and
/// skipped or made a [`Candidate`], its ambient summed on the way.
struct Collect<'v, 'b> {
    view: Option<&'v View>,
    baked: &'b BakedLights<'b>,
    options: GatherOptions,
    camera: DVec3,
    /// Whether the lights may not fit (importance is only needed then).
    may_overflow: bool,
    /// A so far: the scene's ambient plus every collected light's.
    ambient: Vec3,
    cut: usize,
    culled: usize,
    invalid: usize,
}

impl Collect<'_, '_> {
    /// Collects one light into `candidates`, or counts why it is not
    /// there (`warned`: the invalid lights already warned about).
    fn light(
        &mut self,
        entity: Entity,
        light: &Light,
        global: &GlobalTransform,
        candidates: &mut Vec<Candidate>,
        warned: &mut HashSet<Entity>,
    ) {
        let GatherOptions { cutoff, switching } = self.options;
        let (view, baked) = (self.view, self.baked);
        // A disabled light is sent flagged only where the switching asks
        // for it and it is live (not in the applied bake).
        let flagged = !light.enabled
            && switching == LightSwitching::ActiveFlag
            && baked.partition(light, entity).0 == 0;
        if !light.enabled && !flagged {
            return;
        }
        // A light a loader made is valid already; one a host spawned may not
        // be: it is skipped whole (ambient too), as the CPU reference skips it.
        if let Err(e) = crate::validate::light(light) {
            self.invalid += 1;
            if warned.insert(entity) {
                log::warn!("light {entity} is not shaded: {e}; warned once");
            }
            return;
        }
        let weight = baked.weight(light);
        if !flagged {
            self.ambient += light.ambient * weight;
        }
        // The cut light replaces the light from here on.
        let shortened;
        let light = match cutoff {
            Some(c) => match c.apply(light, weight) {
                None => {
                    self.cut += 1;
                    self.culled += 1;
                    return;
                }
                Some(l) => {
                    self.cut += usize::from(l.range != light.range);
                    shortened = l;
                    &shortened
                }
            },
            None => light,
        };
        let rel = global.translation() - self.camera;
        if !reaches_view(light, rel, view) {
            self.culled += 1;
            return;
        }
        let (partition, channel) = baked.partition(light, entity);
        let mut packed = pack_light(light, global, self.camera, weight);
        packed.mask_channel = channel;
        packed.switched_on = u32::from(!flagged);
        candidates.push(Candidate {
            entity,
            order: order_key(partition, light, entity),
            // Over capacity, a flagged light goes first.
            importance: if self.may_overflow && !flagged {
                importance(light, rel, view)
            } else {
                0.0
            },
            light: packed,
        });
    }
}

/// The order step: the candidates' (packing key, index) pairs in shader
/// order, in `order` (the kept scratch, cleared first).
fn shader_order(candidates: &[Candidate], mut order: Vec<(u64, u32)>) -> Vec<(u64, u32)> {
    // Sort small (key, index) pairs, not the 128-byte candidates.
    order.clear();
    order.extend(
        candidates
            .iter()
            .enumerate()
            .map(|(i, c)| (c.order, i as u32)),
    );
    if !order.is_sorted() {
        order.sort_unstable();
    }
    order
}

/// The header of the lights in `order`: the ambient sum and the sizes of
/// the shader's ranges (from the packing keys' top bits).
fn light_header(order: &[(u64, u32)], ambient: Vec3, baked: &BakedLights) -> LightHeader {
    let dynamic_count = order.iter().take_while(|(k, _)| k >> 62 == 0).count() as u32;
    let unranged_count = order.iter().take_while(|(k, _)| k >> 61 == 0).count() as u32;
    let mixed_count = order.iter().filter(|(k, _)| k >> 62 == 1).count() as u32;
    LightHeader {
        ambient: ambient.to_array(),
        count: order.len() as u32,
        dynamic_count,
        static_count: order.len() as u32 - dynamic_count,
        mixed_count,
        unranged_count,
        layer_weights: baked.layer_weights(),
    }
}

/// The pack step: writes the candidates into `out` in shader order, and the
/// header with a new version only when anything differs.
fn pack_in_order(
    header: &LightHeader,
    order: &[(u64, u32)],
    candidates: &[Candidate],
    out: &mut GatheredLights,
) {
    // Write in shader order, noting whether anything differs.
    let mut changed = *header != out.header || out.lights.len() != order.len();
    out.lights.resize(order.len(), GpuLight::zeroed());
    out.entities.clear();
    for (slot, &(_, i)) in out.lights.iter_mut().zip(order) {
        let c = &candidates[i as usize];
        if *slot != c.light {
            *slot = c.light;
            changed = true;
        }
        out.entities.push(c.entity);
    }
    if changed {
        out.header = *header;
        out.version += 1;
    }
}

/// The packing order as one integer: the partition ([`BakedLights`]: live
/// 0, mixed 1, baked 2) in the top two bits, then whether the light has a
/// range (unranged first), then the kind code, then the entity index (the
/// stable id).
fn order_key(partition: u64, light: &Light, entity: Entity) -> u64 {
    let k = match light.kind {
        LightKind::Directional { .. } => kind::DIRECTIONAL,
        LightKind::Point => kind::POINT,
        LightKind::Spot { .. } => kind::SPOT,
    } as u64;
    let ranged =
        (light.range.is_some() && !matches!(light.kind, LightKind::Directional { .. })) as u64;
    (partition << 62) | (ranged << 61) | (k << 32) | entity.index_u32() as u64
}

/// Keeps the `capacity` most important candidates (with the hysteresis
/// bonus for last rebuild's set); returns how many were dropped.
fn select(candidates: &mut Vec<Candidate>, capacity: usize, out: &mut GatheredLights) -> usize {
    if candidates.len() <= capacity {
        out.kept.clear();
        return 0;
    }
    if !out.warned_over_capacity {
        out.warned_over_capacity = true;
        log::warn!(
            "{} lights reach the view but the light buffer holds {capacity}: keeping the most \
             important (their ambient still counts); warned once",
            candidates.len()
        );
    }
    let kept = &out.kept;
    let score = |c: &Candidate| {
        if kept.contains(&c.entity) {
            c.importance * HYSTERESIS
        } else {
            c.importance
        }
    };
    // Partial selection (linear time): the first `capacity` after this are
    // the most important; their order does not matter (packing sorts).
    candidates.select_nth_unstable_by(capacity, |a, b| {
        score(b)
            .total_cmp(&score(a))
            .then_with(|| a.entity.cmp(&b.entity))
    });
    let dropped = candidates.len() - capacity;
    candidates.truncate(capacity);
    out.kept.clear();
    out.kept.extend(candidates.iter().map(|c| c.entity));
    dropped
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::{
        Attenuation, BakeMode, Camera, LightLayer, LightRange, RenderSettings, Transform,
    };

    fn world_with_camera(at: DVec3) -> (World, Schedule, Entity) {
        let mut world = World::new();
        world.insert_resource(RenderSettings::default());
        world.insert_resource(LightCapacity(8));
        world.init_resource::<GatheredLights>();
        let cam = world
            .spawn((
                Camera::perspective(60f64.to_radians(), 0.1, 100.0),
                Transform::from_translation(at).looking_at(at + DVec3::NEG_Z, DVec3::Y),
            ))
            .id();
        let mut schedule = Schedule::default();
        schedule.add_systems(
            (
                crate::transform::propagate_transforms,
                update_active_view,
                gather_lights,
            )
                .chain(),
        );
        (world, schedule, cam)
    }

    fn point_at(p: DVec3, brightness: f32) -> (Light, Transform) {
        let mut l = Light::point();
        l.diffuse = Vec3::splat(brightness);
        l.specular = Vec3::ZERO;
        l.attenuation = Attenuation::INVERSE_SQUARE;
        (l, Transform::from_translation(p))
    }

    /// The contribution bound `peak * att(d)` of a light at distance d.
    fn bound_at(light: &Light, d: f64) -> f64 {
        let a = light.attenuation;
        let q = a.constant as f64 + a.linear as f64 * d + a.quadratic as f64 * d * d;
        (light.diffuse + light.specular).max_element() as f64 / q.max(1e-4)
    }

    #[test]
    fn cutoff_distance_is_where_the_bound_meets_the_threshold() {
        let c = LightCutoff {
            threshold: 1.0 / 255.0,
        };
        let mut l = Light::point();
        l.diffuse = Vec3::new(0.6, 0.2, 0.1);
        l.specular = Vec3::new(0.4, 0.1, 0.0);
        for (kc, kl, kq) in [
            (1.0, 0.7, 1.8),
            (1.0, 0.0, 0.5),
            (0.5, 0.3, 0.0),
            (0.0, 0.0, 1.0),
        ] {
            l.attenuation = Attenuation {
                constant: kc,
                linear: kl,
                quadratic: kq,
            };
            let d = c.distance(&l, 1.0).expect("attenuating") as f64;
            let at = bound_at(&l, d);
            assert!(
                (at - 1.0 / 255.0).abs() < 1e-6,
                "({kc}, {kl}, {kq}): bound {at} at the cut {d}"
            );
            assert!(bound_at(&l, d * 0.99) > 1.0 / 255.0);
            // A layer weight scales the peak: a dimmer light stops sooner.
            assert!(c.distance(&l, 0.5).unwrap() < d as f32);
        }
        // No fall-off: never cut. Below the threshold at its brightest:
        // left out.
        l.attenuation = Attenuation::NONE;
        assert_eq!(c.distance(&l, 1.0), None);
        l.attenuation = Attenuation {
            constant: 1.0,
            linear: 0.0,
            quadratic: 1.0,
        };
        l.diffuse = Vec3::splat(0.001);
        l.specular = Vec3::ZERO;
        assert_eq!(c.distance(&l, 1.0), Some(0.0));
        assert_eq!(c.apply(&l, 1.0), None);
        assert_eq!(c.distance(&l, 0.0), Some(0.0), "a layer switched off");
        // Directional lights and smooth windows are never cut; a hard range
        // shorter than the cut is kept.
        let d = Light::directional(Vec3::NEG_Y);
        assert_eq!(c.apply(&d, 1.0), Some(d));
        let mut smooth = Light::point();
        smooth.attenuation = Attenuation::INVERSE_SQUARE;
        smooth.range = Some(LightRange {
            radius: 50.0,
            window: RangeWindow::Smooth,
        });
        assert_eq!(c.apply(&smooth, 1.0), Some(smooth.clone()));
        let mut hard = smooth.clone();
        hard.range = Some(LightRange {
            radius: 2.0,
            window: RangeWindow::Hard,
        });
        assert_eq!(c.apply(&hard, 1.0), Some(hard.clone()));
        hard.range.as_mut().unwrap().radius = 100.0;
        let cut = c.apply(&hard, 1.0).unwrap().range.unwrap();
        assert!((cut.radius - c.distance(&hard, 1.0).unwrap()).abs() < 1e-6);
        for t in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            assert_eq!(LightCutoff { threshold: t }.distance(&hard, 1.0), None);
        }
    }

    #[test]
    fn cutoff_culls_far_lights_ranges_near_ones_and_goes_away_with_its_resource() {
        let (mut world, mut schedule, _) = world_with_camera(DVec3::ZERO);
        // i = 1, inverse square: the bound falls to 1/100 at d = 10.
        let near = world.spawn(point_at(DVec3::new(0.0, 0.0, -3.0), 1.0)).id();
        let behind = world.spawn(point_at(DVec3::new(0.0, 0.0, 30.0), 1.0)).id();
        let mut sun = Light::directional(Vec3::NEG_Y);
        sun.ambient = Vec3::splat(0.1);
        let sun = world.spawn((sun, Transform::default())).id();
        schedule.run(&mut world);
        assert_eq!(world.resource::<GatheredLights>().header.count, 3);
        world.insert_resource(LightCutoff { threshold: 0.01 });
        schedule.run(&mut world);
        let g = world.resource::<GatheredLights>();
        assert_eq!(g.entities, vec![sun, near], "the light 30 m behind is out");
        assert_eq!((g.culled, g.cut), (1, 2));
        assert_eq!(g.header.unranged_count, 1, "the near light became ranged");
        let ranged = g.lights[1];
        assert_eq!(ranged.range_mode, range_mode::HARD);
        assert!((ranged.range - 10.0).abs() < 1e-4, "{}", ranged.range);
        assert_eq!(g.header.ambient, [0.1; 3], "ambient is never cut");
        world.remove_resource::<LightCutoff>();
        schedule.run(&mut world);
        let g = world.resource::<GatheredLights>();
        assert_eq!(g.entities, vec![sun, near, behind]);
        assert_eq!((g.cut, g.header.unranged_count), (0, 3));
    }

    #[test]
    fn active_flag_sends_disabled_live_lights_flagged_without_their_ambient() {
        let (mut world, mut schedule, _) = world_with_camera(DVec3::ZERO);
        let on = world.spawn(point_at(DVec3::new(0.0, 0.0, -2.0), 1.0)).id();
        let (mut l, t) = point_at(DVec3::new(1.0, 0.0, -2.0), 1.0);
        l.enabled = false;
        l.ambient = Vec3::splat(0.5);
        let off = world.spawn((l, t)).id();
        schedule.run(&mut world);
        assert_eq!(world.resource::<GatheredLights>().entities, vec![on]);
        world.insert_resource(LightSwitching::ActiveFlag);
        schedule.run(&mut world);
        let g = world.resource::<GatheredLights>();
        assert_eq!(g.entities, vec![on, off]);
        assert_eq!(
            g.lights.iter().map(|l| l.switched_on).collect::<Vec<_>>(),
            vec![1, 0]
        );
        assert_eq!(
            g.header.ambient, [0.0; 3],
            "a disabled light adds no ambient"
        );
        // Switching it on changes its flag (and ambient) only.
        let before = g.lights.clone();
        world.get_mut::<Light>(off).unwrap().enabled = true;
        schedule.run(&mut world);
        let g = world.resource::<GatheredLights>();
        assert_eq!(g.lights[0], before[0]);
        assert_eq!((g.lights[1].switched_on, g.header.ambient), (1, [0.5; 3]));
        world.remove_resource::<LightSwitching>();
        world.get_mut::<Light>(off).unwrap().enabled = false;
        schedule.run(&mut world);
        assert_eq!(world.resource::<GatheredLights>().entities, vec![on]);
    }

    #[test]
    fn layout_sizes_are_multiples_of_16() {
        assert_eq!(LIGHT_STRIDE % 16, 0);
        assert_eq!(LIGHT_HEADER_SIZE % 16, 0);
        assert_eq!(
            capacity_for_binding_size(65536),
            ((65536 - LIGHT_HEADER_SIZE) / LIGHT_STRIDE) as u32
        );
        assert_eq!(capacity_for_binding_size(1 << 30), MAX_LIGHT_CAPACITY);
    }

    #[test]
    fn partitions_are_contiguous_and_order_is_stable() {
        let (mut world, mut schedule, _) = world_with_camera(DVec3::ZERO);
        let mut stat = Light::point();
        stat.mobility = Mobility::Static {
            mode: BakeMode::Baked,
            layer: LightLayer::Base,
        };
        let s = world.spawn((stat, Transform::default())).id();
        let d1 = world
            .spawn((Light::spot(Vec3::NEG_Z, 0.5, 1.0), Transform::default()))
            .id();
        let d0 = world
            .spawn((Light::directional(Vec3::NEG_Y), Transform::default()))
            .id();
        let mut off = Light::point();
        off.enabled = false;
        off.ambient = Vec3::ONE;
        world.spawn((off, Transform::default()));
        schedule.run(&mut world);
        let g = world.resource::<GatheredLights>();
        assert_eq!(g.entities, vec![d0, d1, s], "dynamic (by kind) then static");
        assert_eq!(
            (
                g.header.count,
                g.header.dynamic_count,
                g.header.static_count
            ),
            (3, 2, 1)
        );
        assert_eq!(
            g.header.ambient, [0.0; 3],
            "a disabled light adds no ambient"
        );
    }

    #[test]
    fn over_capacity_keeps_brightest_even_with_highest_ids() {
        let (mut world, mut schedule, _) = world_with_camera(DVec3::ZERO);
        let cap = 8;
        let mut dim = vec![];
        for i in 0..cap {
            dim.push(
                world
                    .spawn(point_at(DVec3::new(i as f64 * 0.1, 0.0, -5.0), 0.1))
                    .id(),
            );
        }
        let mut bright = vec![];
        for i in 0..cap {
            bright.push(
                world
                    .spawn(point_at(DVec3::new(i as f64 * 0.1, 0.0, -5.0), 10.0))
                    .id(),
            );
        }
        for e in &dim {
            let mut l = world.get_mut::<Light>(*e).unwrap();
            l.ambient = Vec3::splat(0.01);
        }
        schedule.run(&mut world);
        let g = world.resource::<GatheredLights>();
        let mut kept = g.entities.clone();
        kept.sort();
        bright.sort();
        assert_eq!(kept, bright, "the 8 brightest (highest ids) are kept");
        assert_eq!(g.dropped, cap);
        // Dropped lights still contribute their ambient.
        assert!((g.header.ambient[0] - 0.08).abs() < 1e-6);
    }

    #[test]
    fn kept_set_changes_a_bounded_number_of_times_along_a_path() {
        let (mut world, mut schedule, cam) = world_with_camera(DVec3::ZERO);
        // 16 equal lights along a line, capacity 8: without hysteresis the
        // camera sliding along the line swaps lights nearly every step.
        for i in 0..16 {
            world.spawn(point_at(DVec3::new(i as f64 * 2.0, 0.0, -3.0), 1.0));
        }
        let mut changes = 0;
        let mut last: Option<Vec<Entity>> = None;
        for step in 0..=300 {
            let x = step as f64 * 0.1;
            *world.get_mut::<Transform>(cam).unwrap() =
                Transform::from_translation(DVec3::new(x, 0.0, 0.0))
                    .looking_at(DVec3::new(x, 0.0, -1.0), DVec3::Y);
            schedule.run(&mut world);
            let mut kept = world.resource::<GatheredLights>().entities.clone();
            kept.sort();
            if last.as_ref().is_some_and(|l| *l != kept) {
                changes += 1;
            }
            last = Some(kept);
        }
        // The ideal set changes as the camera passes each of the 16 lights
        // at most a few times; allow two changes per light.
        assert!(changes <= 32, "kept set changed {changes} times");
        assert!(changes > 0, "the path must actually change the set");
    }

    #[test]
    fn hard_range_lights_outside_the_view_are_culled_but_keep_ambient() {
        let (mut world, mut schedule, _) = world_with_camera(DVec3::ZERO);
        let (mut l, t) = point_at(DVec3::new(0.0, 0.0, 50.0), 1.0); // behind the camera
        l.range = Some(LightRange {
            radius: 5.0,
            window: RangeWindow::Hard,
        });
        l.ambient = Vec3::splat(0.25);
        world.spawn((l, t));
        schedule.run(&mut world);
        let g = world.resource::<GatheredLights>();
        assert_eq!(g.header.count, 0);
        assert_eq!(g.culled, 1);
        assert_eq!(g.header.ambient, [0.25; 3]);
    }

    #[test]
    fn nothing_changed_means_no_rebuild_and_despawn_rebuilds() {
        let (mut world, mut schedule, _) = world_with_camera(DVec3::ZERO);
        let e = world.spawn(point_at(DVec3::new(0.0, 0.0, -2.0), 1.0)).id();
        schedule.run(&mut world);
        let (r, v) = {
            let g = world.resource::<GatheredLights>();
            (g.rebuilds, g.version)
        };
        schedule.run(&mut world);
        schedule.run(&mut world);
        let g = world.resource::<GatheredLights>();
        assert_eq!((g.rebuilds, g.version), (r, v));
        world.despawn(e);
        schedule.run(&mut world);
        let g = world.resource::<GatheredLights>();
        assert_eq!(g.header.count, 0);
        assert_eq!(g.version, v + 1);
    }
}
