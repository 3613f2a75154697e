//! The texel pass: for every covered lightmap texel, the world position and
//! normal of the triangle covering it, then every static light of the
//! lighting model (`docs/lighting-model.md`, the same evaluation as the
//! reference renderer) times its visibility along a shadow ray through the
//! [`Bvh`] of the static geometry.
//!
//! Data comes from a [`BakeScene`] (plain data collected from the World by
//! `phong_core::lightmap`), goes out as a [`BakeOutput`] (to the cache and the
//! GPU). The pass is parallel over atlas rows (rayon) and deterministic:
//! every texel is a pure function of the scene, so the thread count never
//! changes a byte.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use glam::{DVec2, DVec3, Vec3};
use half::f16;
use rayon::prelude::*;

use super::bvh::Bvh;
use super::raster::{Coverage, closest_point_barycentric, for_each_texel};
use super::uv::{AtlasPlan, UvInstance, plan_atlases};
use super::{
    BakeKey, BakeOutput, BakeSettings, BakeStats, BakedAtlas, BakedInstance, BakedLayer,
    MixedChannel,
};
use phong_core::components::{GlobalTransform, Light, LightKind};
use phong_core::light_model::LightEval;

/// Why a bake stopped.
#[derive(Debug, thiserror::Error)]
pub enum BakeError {
    /// The cancel flag was raised (Ctrl-C); nothing was written.
    #[error("bake cancelled")]
    Cancelled,
    /// Invalid bake settings.
    #[error("invalid bake setting `{field}`: {reason}")]
    Settings {
        /// The setting.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// More layers than the shader's layer mask holds.
    #[error("{0} lightmap layers: at most {MAX_LAYERS} (base + named groups) are supported")]
    TooManyLayers(usize),
    /// The cache could not be written.
    #[error(transparent)]
    Cache(#[from] super::cache::CacheError),
}

/// Most lightmap layers (base + groups): one bit each in a `u32` mask, and
/// the light block's weight array.
pub const MAX_LAYERS: usize = 32;

/// One static object as the baker sees it (world space, f64).
#[derive(Clone, Debug)]
pub struct BakeObject {
    /// Identity hash of the object's inputs.
    pub hash: [u8; 32],
    /// World positions, one per vertex.
    pub positions: Vec<DVec3>,
    /// World unit normals, one per vertex (through the normal matrix).
    pub normals: Vec<DVec3>,
    /// Triangle list.
    pub indices: Vec<u32>,
    /// Authored lightmap UVs, one per vertex, if the mesh has them.
    pub authored_uv: Option<Vec<[f32; 2]>>,
    /// A material map tiles the authored UV set.
    pub tiled_by_material: bool,
    /// Receives a lightmap (has a non-blended material).
    pub receives: bool,
    /// Casts baked shadows.
    pub casts: bool,
}

/// One static light as the baker sees it.
#[derive(Clone, Debug)]
pub struct BakeLight {
    /// Identity hash of the light's inputs.
    pub hash: [u8; 32],
    /// The light component.
    pub light: Light,
    /// Its world transform.
    pub global: GlobalTransform,
    /// Index into [`BakeScene::layers`].
    pub layer: u32,
    /// Mixed (specular kept per fragment under the mask) or Baked.
    pub mixed: bool,
}

/// Everything a bake reads.
#[derive(Clone, Debug)]
pub struct BakeScene {
    /// The key of these inputs with the settings.
    pub key: BakeKey,
    /// Static objects, in a stable order.
    pub objects: Vec<BakeObject>,
    /// Enabled static lights, in a stable order.
    pub lights: Vec<BakeLight>,
    /// Layer names: index 0 the base layer, then groups by name.
    pub layers: Vec<Option<String>>,
}

/// Progress callback: `(texels done, texels total)`, called from worker
/// threads.
pub type Progress<'a> = &'a (dyn Fn(u64, u64) + Sync);

/// Where a texel samples its surface.
#[derive(Clone, Copy, Debug)]
struct TexelSample {
    /// Position relative to the bake origin.
    p: DVec3,
    /// Unit shading normal.
    n: DVec3,
    /// Unit geometric normal (face, oriented like the shading normal).
    ng: DVec3,
    /// Index into the atlas's instance list.
    instance: u32,
}

/// Relative offset of a shadow ray's origin along the geometric normal,
/// metres per metre of distance from the bake origin, plus an absolute part.
const RAY_OFFSET_ABS: f64 = 1e-3;
const RAY_OFFSET_REL: f64 = 1e-6;
/// Shadow rays ignore hits nearer than this (metres) to their offset
/// origin (the BVH's advice for an origin 1 mm off its surface).
const RAY_T_MIN: f32 = 1e-4;

/// Bakes a scene.
pub fn bake(
    scene: &BakeScene,
    settings: &BakeSettings,
    progress: Progress<'_>,
    cancel: &AtomicBool,
) -> Result<BakeOutput, BakeError> {
    check_settings(settings)?;
    if scene.layers.len() > MAX_LAYERS {
        return Err(BakeError::TooManyLayers(scene.layers.len()));
    }
    let started = Instant::now();
    // Everything is evaluated relative to the centre of the static
    // geometry, so f32 shadow rays keep their precision far from the
    // world origin.
    let origin = bounds_centre(scene);
    let (receivers, plan) = plan_receivers(scene, settings);
    let triangles = shadow_triangles(scene, origin);
    let bvh = Bvh::build(&triangles);

    let lights: Vec<LightEval> = scene
        .lights
        .iter()
        .map(|l| LightEval::new(&l.light, &l.global, origin))
        .collect();
    let reach: Vec<Option<f64>> = scene.lights.iter().map(influence_radius).collect();
    let channels = assign_channels(scene, &lights, &reach);
    let mixed_ids = mixed_ids(scene);

    // Every atlas's texel samples first, so progress knows the total.
    let per_atlas = atlas_samples(scene, &receivers, &plan, origin);
    let counters = Counters {
        progress,
        total: per_atlas
            .iter()
            .map(|(_, s)| s.iter().filter(|t| t.is_some()).count() as u64)
            .sum(),
        done: AtomicU64::new(0),
        rays: AtomicU64::new(0),
    };
    let ctx = TexelContext {
        lights: &lights,
        scene,
        reach: &reach,
        channels: &channels,
        mixed_ids: &mixed_ids,
        bvh: &bvh,
        settings,
        layers: scene.layers.len(),
    };
    let baked = bake_atlases(&ctx, &plan, &receivers, &per_atlas, &counters, cancel)?;
    let seconds = started.elapsed().as_secs_f64();
    Ok(BakeOutput {
        key: scene.key,
        layers: scene.layers.clone(),
        atlases: baked.atlases,
        instances: baked.instances,
        mixed: scene
            .lights
            .iter()
            .zip(&channels)
            .filter(|(l, _)| l.mixed)
            .map(|(l, &c)| MixedChannel {
                light_hash: l.hash,
                channel: c,
            })
            .collect(),
        stats: BakeStats {
            texels: counters.total,
            shadow_rays: counters.rays.load(Ordering::Relaxed),
            seconds,
            trace_seconds: baked.trace_seconds,
            triangles: triangles.len() as u64,
            occupancy: plan.occupancy.clone(),
        },
    })
}

/// The receiving objects (indices into [`BakeScene::objects`]) and their
/// atlas plan, in that order.
fn plan_receivers(scene: &BakeScene, settings: &BakeSettings) -> (Vec<usize>, AtlasPlan) {
    let receivers: Vec<usize> = (0..scene.objects.len())
        .filter(|&i| scene.objects[i].receives)
        .collect();
    let uv_inputs: Vec<UvInstance> = receivers
        .iter()
        .map(|&i| {
            let o = &scene.objects[i];
            UvInstance {
                positions: o.positions.clone(),
                indices: &o.indices,
                authored: o.authored_uv.as_deref(),
                tiled_by_material: o.tiled_by_material,
            }
        })
        .collect();
    let plan = plan_atlases(&uv_inputs, settings);
    (receivers, plan)
}

/// Shadow geometry: every casting object's triangles, relative to
/// `origin`.
fn shadow_triangles(scene: &BakeScene, origin: DVec3) -> Vec<[Vec3; 3]> {
    let mut triangles = Vec::new();
    for o in scene.objects.iter().filter(|o| o.casts) {
        for t in o.indices.chunks_exact(3) {
            let v = |k: usize| (o.positions[t[k] as usize] - origin).as_vec3();
            triangles.push([v(0), v(1), v(2)]);
        }
    }
    triangles
}

/// Each Mixed light's number in the bake's Mixed list, plus one (what a
/// texel's light indices hold; 0 = no light on that channel).
fn mixed_ids(scene: &BakeScene) -> Vec<u16> {
    let mut next = 0u16;
    scene
        .lights
        .iter()
        .map(|l| {
            if l.mixed {
                next = next.saturating_add(1);
                next
            } else {
                0
            }
        })
        .collect()
}

/// Every atlas's member instances (indices into the plan) and texel
/// samples.
fn atlas_samples(
    scene: &BakeScene,
    receivers: &[usize],
    plan: &AtlasPlan,
    origin: DVec3,
) -> Vec<(Vec<usize>, Vec<Option<TexelSample>>)> {
    (0..plan.atlases.len())
        .map(|a| {
            let members: Vec<usize> = (0..plan.instances.len())
                .filter(|&k| plan.instances[k].atlas == a as u32)
                .collect();
            let samples = texel_samples(scene, receivers, plan, &members, plan.atlases[a], origin);
            (members, samples)
        })
        .collect()
}

/// Progress of a bake, shared by the worker threads: the callback, the
/// covered texels in all, those done, and the shadow rays traced.
struct Counters<'a> {
    progress: Progress<'a>,
    total: u64,
    done: AtomicU64,
    rays: AtomicU64,
}

/// The baked atlases, their instances (in receiver order) and the time
/// spent tracing.
struct BakedAtlases {
    atlases: Vec<BakedAtlas>,
    instances: Vec<BakedInstance>,
    trace_seconds: f64,
}

/// Traces and assembles every atlas in turn; stops with
/// [`BakeError::Cancelled`] after the atlas during which `cancel` was
/// raised.
fn bake_atlases(
    ctx: &TexelContext,
    plan: &AtlasPlan,
    receivers: &[usize],
    per_atlas: &[(Vec<usize>, Vec<Option<TexelSample>>)],
    counters: &Counters,
    cancel: &AtomicBool,
) -> Result<BakedAtlases, BakeError> {
    let scene = ctx.scene;
    let mut atlases = Vec::with_capacity(plan.atlases.len());
    let mut instances: Vec<Option<BakedInstance>> = vec![None; receivers.len()];
    let mut trace_seconds = 0.0;
    for (a, (&size, (members, samples))) in plan.atlases.iter().zip(per_atlas).enumerate() {
        let pass = Instant::now();
        let rows = trace_rows(ctx, size, samples, counters, cancel);
        trace_seconds += pass.elapsed().as_secs_f64();
        if cancel.load(Ordering::Relaxed) {
            return Err(BakeError::Cancelled);
        }
        let (atlas, masks) = assemble_atlas(
            size,
            &rows,
            samples,
            scene.layers.len(),
            ctx.settings.gutter_texels,
            members.len(),
        );
        for (slot, &k) in members.iter().enumerate() {
            let p = &plan.instances[k];
            instances[k] = Some(BakedInstance {
                object_hash: scene.objects[receivers[k]].hash,
                atlas: a as u32,
                layer_mask: masks[slot],
                uv: p.uv.clone(),
                remap: p.remap.clone(),
            });
        }
        atlases.push(atlas);
    }
    Ok(BakedAtlases {
        atlases,
        instances: instances.into_iter().flatten().collect(),
        trace_seconds,
    })
}

/// Traces one atlas's rows in parallel (rayon), reporting progress; once
/// `cancel` is raised the remaining rows stay empty.
fn trace_rows(
    ctx: &TexelContext,
    size: [u32; 2],
    samples: &[Option<TexelSample>],
    counters: &Counters,
    cancel: &AtomicBool,
) -> Vec<Row> {
    let width = size[0] as usize;
    (0..size[1] as usize)
        .into_par_iter()
        .map(|y| {
            if cancel.load(Ordering::Relaxed) {
                return Row::default();
            }
            let row = ctx.row(y, &samples[y * width..(y + 1) * width], &counters.rays);
            let n = row.covered;
            let d = counters.done.fetch_add(n, Ordering::Relaxed) + n;
            if n > 0 {
                (counters.progress)(d, counters.total);
            }
            row
        })
        .collect()
}

fn check_settings(s: &BakeSettings) -> Result<(), BakeError> {
    let bad = |field, reason: &str| {
        Err(BakeError::Settings {
            field,
            reason: reason.to_string(),
        })
    };
    if !(s.texels_per_metre.is_finite() && s.texels_per_metre > 0.0) {
        return bad("texels_per_metre", "must be a positive number");
    }
    if s.gutter_texels < 2 {
        return bad("gutter_texels", "must be at least 2");
    }
    if !(64..=16384).contains(&s.max_atlas_size) {
        return bad("max_atlas_size", "must be in 64..=16384");
    }
    if !(s.chart_angle_degrees.is_finite() && (0.0..90.0).contains(&s.chart_angle_degrees)) {
        return bad("chart_angle_degrees", "must be in [0, 90)");
    }
    if !(1..=256).contains(&s.shadow_samples) {
        return bad("shadow_samples", "must be in 1..=256");
    }
    if !(s.light_radius.is_finite() && s.light_radius >= 0.0) {
        return bad("light_radius", "must be a non-negative number");
    }
    Ok(())
}

fn bounds_centre(scene: &BakeScene) -> DVec3 {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for p in scene.objects.iter().flat_map(|o| &o.positions) {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    if lo.x <= hi.x {
        (lo + hi) * 0.5
    } else {
        DVec3::ZERO
    }
}

/// The distance beyond which a light contributes no diffuse light, if
/// bounded (a range); `None` = unbounded.
fn influence_radius(l: &BakeLight) -> Option<f64> {
    match (l.light.kind, l.light.range) {
        (LightKind::Directional { .. }, _) | (_, None) => None,
        (_, Some(r)) => Some(r.radius as f64),
    }
}

/// Mask channels for the Mixed lights: the lowest channel no already
/// assigned overlapping Mixed light uses (Unity's shadowmask rule); a fifth
/// overlapping light gets `None` and is baked like a Baked light.
fn assign_channels(
    scene: &BakeScene,
    lights: &[LightEval],
    reach: &[Option<f64>],
) -> Vec<Option<u8>> {
    let mut out: Vec<Option<u8>> = vec![None; scene.lights.len()];
    let overlap = |a: usize, b: usize| match (
        reach[a],
        reach[b],
        lights[a].position(),
        lights[b].position(),
    ) {
        (Some(ra), Some(rb), Some(pa), Some(pb)) => pa.distance(pb) < ra + rb,
        _ => true,
    };
    for m in 0..scene.lights.len() {
        if !scene.lights[m].mixed {
            continue;
        }
        let mut used = [false; 4];
        for (k, assigned) in out.iter().enumerate().take(m) {
            if let Some(c) = *assigned
                && overlap(m, k)
            {
                used[c as usize] = true;
            }
        }
        out[m] = used.iter().position(|u| !u).map(|c| c as u8);
        if out[m].is_none() {
            log::warn!(
                "more than four Mixed lights overlap at static light #{m}: it is baked without \
                 its per-fragment specular (shadow masks hold four channels)"
            );
        }
    }
    out
}

/// Samples of one atlas: for each texel, the surface it shows. Texels whose
/// centre lies inside a triangle take that triangle; texels a triangle only
/// touches (conservative coverage) take the closest point of the nearest
/// touching triangle, so chart edges are never extrapolated (no leaks) and
/// never left black.
fn texel_samples(
    scene: &BakeScene,
    receivers: &[usize],
    plan: &AtlasPlan,
    members: &[usize],
    size: [u32; 2],
    origin: DVec3,
) -> Vec<Option<TexelSample>> {
    let (w, h) = (size[0] as usize, size[1] as usize);
    // (distance in texels, slot, triangle, barycentrics)
    let mut best: Vec<Option<(f64, u32, u32, glam::DVec3)>> = vec![None; w * h];
    let dims = DVec2::new(size[0] as f64, size[1] as f64);
    for (slot, &k) in members.iter().enumerate() {
        let p = &plan.instances[k];
        let indices: &[u32] = match &p.remap {
            Some((_, idx)) => idx,
            None => &scene.objects[receivers[k]].indices,
        };
        for (t, tri) in indices.chunks_exact(3).enumerate() {
            let uv = |j: usize| {
                DVec2::new(
                    p.uv[tri[j] as usize][0] as f64,
                    p.uv[tri[j] as usize][1] as f64,
                ) * dims
            };
            let q = [uv(0), uv(1), uv(2)];
            for_each_texel(q, size, Coverage::Conservative, |x, y| {
                let c = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let b = closest_point_barycentric(q, c);
                let at = q[0] * b.x + q[1] * b.y + q[2] * b.z;
                let d = at.distance(c);
                let cell = &mut best[y as usize * w + x as usize];
                if cell.is_none_or(|(bd, ..)| d < bd) {
                    *cell = Some((d, slot as u32, t as u32, b));
                }
            });
        }
    }
    best.into_iter()
        .map(|cell| {
            let (_, slot, t, b) = cell?;
            let k = members[slot as usize];
            let p = &plan.instances[k];
            let o = &scene.objects[receivers[k]];
            let vertex = |j: usize| -> usize {
                let i = match &p.remap {
                    Some((_, idx)) => idx[t as usize * 3 + j],
                    None => o.indices[t as usize * 3 + j],
                } as usize;
                match &p.remap {
                    Some((remap, _)) => remap[i] as usize,
                    None => i,
                }
            };
            let (i0, i1, i2) = (vertex(0), vertex(1), vertex(2));
            let pos = o.positions[i0] * b.x + o.positions[i1] * b.y + o.positions[i2] * b.z;
            let face = (o.positions[i1] - o.positions[i0])
                .cross(o.positions[i2] - o.positions[i0])
                .normalize_or_zero();
            let n = (o.normals[i0] * b.x + o.normals[i1] * b.y + o.normals[i2] * b.z)
                .normalize_or_zero();
            let n = if n == DVec3::ZERO { face } else { n };
            // The geometric normal on the shading normal's side (a mirrored
            // object winds the other way).
            let ng = if face.dot(n) < 0.0 { -face } else { face };
            let ng = if ng == DVec3::ZERO { n } else { ng };
            Some(TexelSample {
                p: pos - origin,
                n,
                ng,
                instance: slot,
            })
        })
        .collect()
}

/// One row's results: per texel, per layer RGB (f32) and the mask.
#[derive(Default)]
struct Row {
    /// `width * layers` RGB values, texel-major: `values[x * layers + g]`.
    values: Vec<[f32; 3]>,
    masks: Vec<[u8; 4]>,
    /// Per texel and mask channel, the Mixed light there (its number in
    /// the bake's Mixed list plus one; 0 = none).
    mask_lights: Vec<[u16; 4]>,
    covered: u64,
}

struct TexelContext<'a> {
    lights: &'a [LightEval],
    scene: &'a BakeScene,
    reach: &'a [Option<f64>],
    channels: &'a [Option<u8>],
    mixed_ids: &'a [u16],
    bvh: &'a Bvh,
    settings: &'a BakeSettings,
    layers: usize,
}

impl TexelContext<'_> {
    fn row(&self, y: usize, samples: &[Option<TexelSample>], rays: &AtomicU64) -> Row {
        let mut row = Row {
            values: vec![[0.0; 3]; samples.len() * self.layers],
            masks: vec![[0; 4]; samples.len()],
            mask_lights: vec![[0; 4]; samples.len()],
            covered: 0,
        };
        // The lights that can reach any texel of the row: range spheres
        // against the box of the row's sample positions.
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for s in samples.iter().flatten() {
            lo = lo.min(s.p);
            hi = hi.max(s.p);
        }
        if lo.x > hi.x {
            return row;
        }
        let candidates: Vec<usize> = (0..self.lights.len())
            .filter(|&m| match (self.reach[m], self.lights[m].position()) {
                (Some(r), Some(lp)) => lp.clamp(lo, hi).distance_squared(lp) <= r * r,
                _ => true,
            })
            .collect();
        // The triangle that last blocked each light: neighbouring texels are
        // usually shadowed by the same one.
        let mut hints = vec![u32::MAX; self.lights.len()];
        let mut traced = 0u64;
        let mut sums = vec![DVec3::ZERO; self.layers];
        let width = samples.len() as u64;
        for (x, s) in samples.iter().enumerate() {
            let Some(s) = s else { continue };
            row.covered += 1;
            sums.fill(DVec3::ZERO);
            for &m in &candidates {
                let light = &self.lights[m];
                if let (Some(r), Some(lp)) = (self.reach[m], light.position())
                    && lp.distance_squared(s.p) > r * r
                {
                    continue;
                }
                let k = light.diffuse_factor(s.p, s.n);
                if k == 0.0 {
                    // Neither D_m nor S_m here: no ray, and a Mixed light's
                    // mask channel stays 0 (the shader skips it).
                    continue;
                }
                let d = light.diffuse_intensity() * k;
                let vis = if self.settings.force_visible {
                    1.0
                } else {
                    let seed = y as u64 * width + x as u64;
                    let (v, n) = self.visibility(light, s, seed, &mut hints[m]);
                    traced += n;
                    v
                };
                let info = &self.scene.lights[m];
                sums[info.layer as usize] += d * vis;
                if info.mixed
                    && let Some(c) = self.channels[m]
                {
                    row.masks[x][c as usize] = (vis * 255.0).round().clamp(0.0, 255.0) as u8;
                    row.mask_lights[x][c as usize] = self.mixed_ids[m];
                }
            }
            for (g, v) in sums.iter().enumerate() {
                row.values[x * self.layers + g] = v.as_vec3().to_array();
            }
        }
        rays.fetch_add(traced, Ordering::Relaxed);
        row
    }

    /// Fraction of the light visible from a texel and the rays traced.
    fn visibility(
        &self,
        light: &LightEval,
        s: &TexelSample,
        seed: u64,
        hint: &mut u32,
    ) -> (f64, u64) {
        let offset = RAY_OFFSET_ABS + RAY_OFFSET_REL * s.p.abs().max_element();
        // Leave the surface on the side the light is on.
        let target_dir = match light.position() {
            Some(lp) => lp - s.p,
            None => light.towards_directional().unwrap_or(s.n),
        };
        let side = if s.ng.dot(target_dir) >= 0.0 {
            s.ng
        } else {
            -s.ng
        };
        let o = s.p + side * offset;
        let origin = o.as_vec3();
        let samples = match (light.position(), self.settings.light_radius > 0.0) {
            (Some(_), true) => self.settings.shadow_samples,
            _ => 1,
        };
        let mut visible = 0u32;
        for k in 0..samples {
            let blocked = match light.position() {
                Some(lp) => {
                    let lp = if samples > 1 {
                        lp + sphere_point(k, samples, seed) * self.settings.light_radius
                    } else {
                        lp
                    };
                    let dir = (lp - o).as_vec3();
                    // t in units of |dir|: stop just short of the light.
                    self.bvh.occluded_hinted(
                        origin,
                        dir,
                        RAY_T_MIN / dir.length(),
                        1.0 - 1e-5,
                        hint,
                    )
                }
                None => {
                    let dir = light.towards_directional().unwrap_or(s.n).as_vec3();
                    self.bvh
                        .occluded_hinted(origin, dir, RAY_T_MIN, f32::INFINITY, hint)
                }
            };
            if !blocked {
                visible += 1;
            }
        }
        (visible as f64 / samples as f64, samples as u64)
    }
}

/// Deterministic, stratified point `k` of `n` in the unit ball (a Fibonacci
/// spiral on shells, rotated per texel by `seed`).
fn sphere_point(k: u32, n: u32, seed: u64) -> DVec3 {
    let golden = 2.399_963_229_728_653_f64; // pi * (3 - sqrt 5)
    let rot = (seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64 / (1u64 << 53) as f64;
    let t = (k as f64 + 0.5) / n as f64;
    let z = 1.0 - 2.0 * t;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = golden * k as f64 + rot * std::f64::consts::TAU;
    // Radius so points fill the ball evenly.
    let shell = t.cbrt();
    DVec3::new(r * phi.cos(), r * phi.sin(), z) * shell
}

/// Builds one atlas from its rows: covered texels, dilation into the
/// gutters, the layers that carry any light, and the layer mask of each
/// member instance.
fn assemble_atlas(
    size: [u32; 2],
    rows: &[Row],
    samples: &[Option<TexelSample>],
    layers: usize,
    gutter: u32,
    members: usize,
) -> (BakedAtlas, Vec<u32>) {
    let (w, h) = (size[0] as usize, size[1] as usize);
    let lit = lit_layers(rows, samples, w, layers, members);
    let covered: Vec<bool> = samples.iter().map(|s| s.is_some()).collect();
    let mut out_layers = Vec::new();
    for g in (0..layers).filter(|&g| lit.present[g]) {
        out_layers.push(baked_layer(g, rows, &covered, [w, h], layers, gutter));
    }
    let mask = lit.any_mask.then(|| {
        let mut m: Vec<[u8; 4]> = vec![[0; 4]; w * h];
        for (y, row) in rows.iter().enumerate() {
            m[y * w..(y + 1) * w].copy_from_slice(&row.masks);
        }
        dilate_mask(&m, &covered, w, h, gutter)
    });
    let mask_lights = lit.any_mask.then(|| {
        let mut m: Vec<[u16; 4]> = vec![[0; 4]; w * h];
        for (y, row) in rows.iter().enumerate() {
            m[y * w..(y + 1) * w].copy_from_slice(&row.mask_lights);
        }
        dilate_ids(&m, &covered, w, h, gutter)
    });
    (
        BakedAtlas {
            size,
            layers: out_layers,
            mask,
            mask_lights,
        },
        lit.masks_of,
    )
}

/// What an atlas's covered texels hold: the layer mask of each member
/// instance, the layers lit anywhere, and whether any mask is non-zero.
struct LitLayers {
    masks_of: Vec<u32>,
    present: Vec<bool>,
    any_mask: bool,
}

/// Scans an atlas's rows for the layers that carry light, per member
/// instance and in all, and for any non-zero shadow mask.
fn lit_layers(
    rows: &[Row],
    samples: &[Option<TexelSample>],
    w: usize,
    layers: usize,
    members: usize,
) -> LitLayers {
    let mut masks_of = vec![0u32; members];
    let mut present = vec![false; layers];
    let mut any_mask = false;
    for (y, row) in rows.iter().enumerate() {
        for x in 0..w {
            let Some(s) = &samples[y * w + x] else {
                continue;
            };
            for (g, seen) in present.iter_mut().enumerate() {
                let v = row.values[x * layers + g];
                if v.iter().any(|&c| c > 0.0) {
                    masks_of[s.instance as usize] |= 1 << g;
                    *seen = true;
                }
            }
            if row.masks[x] != [0; 4] {
                any_mask = true;
            }
        }
    }
    LitLayers {
        masks_of,
        present,
        any_mask,
    }
}

/// Layer `g` of an atlas of `w x h` texels: its covered texels, dilated
/// into the gutters, as RGBA16F with alpha 1 where filled.
fn baked_layer(
    g: usize,
    rows: &[Row],
    covered: &[bool],
    [w, h]: [usize; 2],
    layers: usize,
    gutter: u32,
) -> BakedLayer {
    let mut rgb: Vec<[f32; 3]> = vec![[0.0; 3]; w * h];
    for (y, row) in rows.iter().enumerate() {
        for x in 0..w {
            if covered[y * w + x] {
                rgb[y * w + x] = row.values[x * layers + g];
            }
        }
    }
    let (rgb, filled) = dilate(&rgb, covered, w, h, gutter);
    BakedLayer {
        layer: g as u32,
        texels: rgb
            .iter()
            .zip(&filled)
            .map(|(c, &f)| {
                // Beyond f16's range a texel would become infinite (and
                // a weight of 0 would make it NaN): clamp to the largest
                // finite half.
                let h = |x: f32| f16::from_f32(x.clamp(0.0, f16::MAX.to_f32()));
                [
                    h(c[0]),
                    h(c[1]),
                    h(c[2]),
                    f16::from_f32(if f { 1.0 } else { 0.0 }),
                ]
            })
            .collect(),
    }
}

/// Gutter dilation, `passes` times: each empty texel with filled
/// 8-neighbours gets `fill(their values)` and counts as filled from the next
/// pass on. Deterministic: each pass reads only the previous pass.
fn dilate_by<T: Copy>(
    values: &[T],
    covered: &[bool],
    w: usize,
    h: usize,
    passes: u32,
    fill: impl Fn(&mut dyn Iterator<Item = T>) -> Option<T>,
) -> (Vec<T>, Vec<bool>) {
    let mut v = values.to_vec();
    let mut f = covered.to_vec();
    for _ in 0..passes {
        let (pv, pf) = (v.clone(), f.clone());
        for y in 0..h {
            for x in 0..w {
                if pf[y * w + x] {
                    continue;
                }
                let mut filled = NEIGHBOURS.iter().filter_map(|&(dx, dy)| {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        return None;
                    }
                    let i = ny as usize * w + nx as usize;
                    pf[i].then(|| pv[i])
                });
                if let Some(value) = fill(&mut filled) {
                    v[y * w + x] = value;
                    f[y * w + x] = true;
                }
            }
        }
    }
    (v, f)
}

/// Fills empty texels next to filled ones with the mean of their filled
/// 8-neighbours (so bilinear filtering at chart borders never reads an
/// empty texel).
fn dilate(
    values: &[[f32; 3]],
    covered: &[bool],
    w: usize,
    h: usize,
    passes: u32,
) -> (Vec<[f32; 3]>, Vec<bool>) {
    dilate_by(values, covered, w, h, passes, |filled| {
        let (sum, n) = filled.fold((Vec3::ZERO, 0), |(s, n), c| {
            (s + Vec3::from_array(c), n + 1)
        });
        (n > 0).then(|| (sum / n as f32).to_array())
    })
}

fn dilate_mask(
    values: &[[u8; 4]],
    covered: &[bool],
    w: usize,
    h: usize,
    passes: u32,
) -> Vec<[u8; 4]> {
    let as_f: Vec<[f32; 3]> = values
        .iter()
        .map(|m| [m[0] as f32, m[1] as f32, m[2] as f32])
        .collect();
    let alpha: Vec<[f32; 3]> = values.iter().map(|m| [m[3] as f32, 0.0, 0.0]).collect();
    let (rgb, _) = dilate(&as_f, covered, w, h, passes);
    let (a, _) = dilate(&alpha, covered, w, h, passes);
    rgb.iter()
        .zip(&a)
        .map(|(c, a)| {
            let q = |x: f32| x.round().clamp(0.0, 255.0) as u8;
            [q(c[0]), q(c[1]), q(c[2]), q(a[0])]
        })
        .collect()
}

/// Fills empty texels next to filled ones with the light indices of the
/// first filled 8-neighbour (indices do not average), as [`dilate`] fills
/// the values beside them.
fn dilate_ids(
    values: &[[u16; 4]],
    covered: &[bool],
    w: usize,
    h: usize,
    passes: u32,
) -> Vec<[u16; 4]> {
    dilate_by(values, covered, w, h, passes, |filled| filled.next()).0
}

const NEIGHBOURS: [(i64, i64); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];
