//! `frames`: frame time along the corridor for its lighting configurations
//! in one run, interleaved frame by frame: baked plus dynamic lights, every
//! light per fragment, dynamic lights only, Mixed lamps baked as Baked, and
//! the baked frame with one renderer setting changed (draw order, light
//! culling, the Mixed lamps' loop); then the cost of a layer weight change.
//!
//! Each configuration is a [`Frames`] walked along the camera path; the
//! medians and their ratios go back to `main` as the report's `frames`.

use std::path::Path;

use anyhow::Result;
use bevy_ecs::entity::Entity;
use bevy_ecs::world::World;
use phong_engine::bake::BakeSettings;
use phong_engine::components::{BakeMode, Light, Mobility};
use phong_engine::gpu::{ClusterStats, GpuContext, Renderer};
use phong_engine::lightmap::{LayerWeight, LightLayers, Lightmaps};
use serde_json::{Value, json};

use super::walk::Frames;
use super::{median, stats_ms};

#[derive(clap::Args, Clone)]
/// The `frames` arguments (also the frame size of `soak`).
pub(crate) struct FrameArgs {
    /// Frame width.
    #[arg(long, default_value_t = 640)]
    pub(crate) width: u32,
    /// Frame height.
    #[arg(long, default_value_t = 360)]
    pub(crate) height: u32,
    /// Timed frames along the camera path (after 3 warm-up frames).
    #[arg(long, default_value_t = 40)]
    pub(crate) frames: usize,
}

/// `frames`: the configurations' frame times (medians, means, ratios),
/// their light counts and clusters, the cost of a layer weight change.
pub(crate) fn bench_frames(ctx: &GpuContext, scene: &Path, args: &FrameArgs) -> Result<Value> {
    let (mut configs, statics, dynamics) = configurations(ctx, scene, args)?;
    let times = time_interleaved(ctx, &mut configs, args.frames)?;
    let [mut tb, mut ta, mut td, mut tbb, mut tu, mut tc, mut tp] = times;
    let mixed_loop_median = median(&mut tp);
    let unsorted_median = median(&mut tu);
    let unculled_median = median(&mut tc);
    let weight_change = weight_change(ctx, &mut configs[0], args.frames)?;
    let cluster_stats = cluster_stats(&configs[0]);
    let (baked_median, all_median, dyn_median) =
        (median(&mut tb), median(&mut ta), median(&mut td));
    let baked_only_median = median(&mut tbb);
    print_medians(
        args,
        &Medians {
            baked_median,
            all_median,
            dyn_median,
            baked_only_median,
            unsorted_median,
            unculled_median,
            mixed_loop_median,
        },
    );
    Ok(json!({
        "width": args.width,
        "height": args.height,
        "frames": args.frames,
        "static_lights": statics,
        "dynamic_lights": dynamics,
        "baked_ms": stats_ms(&mut tb),
        "all_per_fragment_ms": stats_ms(&mut ta),
        "dynamic_only_ms": stats_ms(&mut td),
        "baked_no_mixed_ms": stats_ms(&mut tbb),
        "all_over_baked_no_mixed": all_median / baked_only_median,
        "baked_entity_order_ms": stats_ms(&mut tu),
        "entity_order_over_sorted": unsorted_median / baked_median,
        "baked_unculled_ms": stats_ms(&mut tc),
        "baked_mixed_loop_ms": stats_ms(&mut tp),
        "mixed_loop_over_mixed_loop": mixed_loop_median / baked_median,
        "clusters": cluster_stats.map(|c| json!({
            "clusters": c.clusters,
            "live_max": c.live_max,
            "entries": c.entries,
        })),
        "unculled_over_culled": unculled_median / baked_median,
        "layer_weight_change": weight_change,
        "baked_no_mixed_over_dynamic_only": baked_only_median / dyn_median,
        "all_over_baked": all_median / baked_median,
        "baked_over_dynamic_only": baked_median / dyn_median,
    }))
}

/// The seven configurations, in the order their times are reported
/// (baked, all per fragment, dynamic only, Mixed as Baked, entity order,
/// culling off, the Mixed lamps' loop), and the baked one's enabled static
/// and dynamic lights.
fn configurations(
    ctx: &GpuContext,
    scene: &Path,
    args: &FrameArgs,
) -> Result<([Frames; 7], usize, usize)> {
    // 1. Static lights baked, dynamic lights per fragment.
    let (mut baked, settings) = Frames::new(ctx, scene, args)?;
    phong_engine::bake::world::bake_world_now(&mut baked.world, &settings)?;
    let count = |w: &mut World, stat: bool| {
        w.query::<&Light>()
            .iter(w)
            .filter(|l| l.enabled && matches!(l.mobility, Mobility::Static { .. }) == stat)
            .count()
    };
    let statics = count(&mut baked.world, true);
    let dynamics = count(&mut baked.world, false);
    // 2. The same lights, all per fragment (no bake applied).
    let (all, _) = Frames::new(ctx, scene, args)?;
    // 3. Only the dynamic lights, no lightmaps.
    let dynamic = dynamic_only(ctx, scene, args)?;
    // 4. Baked, with the Mixed lamps baked as Baked (no per-fragment
    // specular): the cost of the lightmap path itself.
    let all_baked = mixed_as_baked(ctx, scene, args, &settings)?;
    // A baked configuration with one renderer setting changed.
    let baked_with = |configure: &dyn Fn(&mut Renderer)| -> Result<Frames> {
        let (mut f, _) = Frames::new(ctx, scene, args)?;
        phong_engine::bake::world::bake_world_now(&mut f.world, &settings)?;
        configure(&mut f.world.resource_mut::<Renderer>());
        Ok(f)
    };
    // 5. The opaque draws in entity order (what the renderer did before
    // sorting them by pipeline and front to back).
    let unsorted = baked_with(&|r| {
        r.update_settings(|s| s.opaque_order = phong_engine::gpu::OpaqueOrder::Entity)
    })?;
    // 6. Per-cluster light culling off: every fragment loops over every
    // ranged live light.
    let unculled = baked_with(&|r| {
        r.update_settings(|s| s.light_culling = phong_engine::gpu::LightCulling::Off)
    })?;
    // 7. A loop over every Mixed lamp instead of the default per-texel
    // lookup (the mask's light indices).
    let mixed_loop = baked_with(&|r| {
        r.update_settings(|s| s.mixed_lights = phong_engine::gpu::MixedLights::Loop)
    })?;
    Ok((
        [
            baked, all, dynamic, all_baked, unsorted, unculled, mixed_loop,
        ],
        statics,
        dynamics,
    ))
}

/// Configuration 3: the scene with its static lights despawned.
fn dynamic_only(ctx: &GpuContext, scene: &Path, args: &FrameArgs) -> Result<Frames> {
    let (mut dynamic, _) = Frames::new(ctx, scene, args)?;
    let static_lights: Vec<Entity> = dynamic
        .world
        .query::<(Entity, &Light)>()
        .iter(&dynamic.world)
        .filter(|(_, l)| matches!(l.mobility, Mobility::Static { .. }))
        .map(|(e, _)| e)
        .collect();
    for e in static_lights {
        dynamic.world.despawn(e);
    }
    Ok(dynamic)
}

/// Configuration 4: every static light's mode set to Baked, then baked.
fn mixed_as_baked(
    ctx: &GpuContext,
    scene: &Path,
    args: &FrameArgs,
    settings: &BakeSettings,
) -> Result<Frames> {
    let (mut all_baked, _) = Frames::new(ctx, scene, args)?;
    for mut l in all_baked
        .world
        .query::<&mut Light>()
        .iter_mut(&mut all_baked.world)
    {
        if let Mobility::Static { mode, .. } = &mut l.mobility {
            *mode = BakeMode::Baked;
        }
    }
    all_baked.schedule.run(&mut all_baked.world);
    phong_engine::bake::world::bake_world_now(&mut all_baked.world, settings)?;
    Ok(all_baked)
}

/// Interleaved frame by frame along the same path, so drift in the
/// machine's speed hits the configurations alike: each warmed up, then
/// `frames` stops, every configuration timed at each. Seconds, per
/// configuration.
fn time_interleaved(
    ctx: &GpuContext,
    configs: &mut [Frames; 7],
    frames: usize,
) -> Result<[Vec<f64>; 7]> {
    for c in configs.iter_mut() {
        c.warm_up(ctx)?;
    }
    let mut times: [Vec<f64>; 7] = Default::default();
    for k in 0..frames {
        let t = k as f64 / (frames.max(2) - 1) as f64;
        for (c, out) in configs.iter_mut().zip(times.iter_mut()) {
            out.push(c.frame(ctx, t)?);
        }
    }
    Ok(times)
}

/// What a layer weight change costs (a flicker step, a bank switched):
/// the baked configuration at rest mid-corridor, frames alternating
/// between a weight change of one group (the composites redrawn, the
/// light block rewritten) and no change at all. Null when the bake has no
/// layer group.
fn weight_change(ctx: &GpuContext, baked: &mut Frames, frames: usize) -> Result<Value> {
    baked.frame(ctx, 0.5)?;
    let group = baked
        .world
        .resource::<Lightmaps>()
        .output
        .layers
        .iter()
        .flatten()
        .next()
        .cloned();
    match group {
        None => Ok(Value::Null),
        Some(group) => weight_change_of(ctx, baked, &group, frames),
    }
}

/// The frame times of [`weight_change`], seconds: frames after a weight
/// change, idle frames, and frames rewriting the light block only (a
/// dynamic light's colour nudged; none without a dynamic light).
struct WeightTimes {
    changed: Vec<f64>,
    idle: Vec<f64>,
    block_only: Vec<f64>,
}

/// [`weight_change`] of `group`: the alternation timed, the composite
/// passes and bytes it wrote, printed and as JSON.
fn weight_change_of(
    ctx: &GpuContext,
    baked: &mut Frames,
    group: &str,
    frames: usize,
) -> Result<Value> {
    let dynamic_light = baked
        .world
        .query::<(Entity, &Light)>()
        .iter(&baked.world)
        .find(|(_, l)| l.enabled && l.mobility == Mobility::Dynamic)
        .map(|(e, _)| e);
    let (composites_before, uploads_before) = {
        let r = baked.world.resource::<Renderer>();
        (r.stats().lightmap_composites, r.stats().uploads)
    };
    let WeightTimes {
        mut changed,
        mut idle,
        mut block_only,
    } = alternate_weights(ctx, baked, group, dynamic_light, frames)?;
    let r = baked.world.resource::<Renderer>();
    let composites = r.stats().lightmap_composites - composites_before;
    let bytes = r.stats().uploads.bytes - uploads_before.bytes;
    let (c, i) = (median(&mut changed), median(&mut idle));
    let b = (!block_only.is_empty()).then(|| median(&mut block_only));
    eprintln!(
        "layer weight change (group {group}): frame {:.2} ms against {:.2} ms idle: +{:.2} ms ({:.1}% of the idle frame); {} composite passes and {} bytes written over {} changes",
        c * 1e3,
        i * 1e3,
        (c - i) * 1e3,
        (c - i) / i * 100.0,
        composites,
        bytes,
        frames
    );
    if let Some(b) = b {
        eprintln!(
            "  of which the composite: +{:.2} ms against a frame rewriting the light block only ({:.2} ms)",
            (c - b) * 1e3,
            b * 1e3
        );
    }
    Ok(json!({
        "group": group,
        "changed_frame_ms": c * 1e3,
        "idle_frame_ms": i * 1e3,
        "cost_ms": (c - i) * 1e3,
        "light_block_only_frame_ms": b.map(|b| b * 1e3),
        "composite_passes": composites,
        "bytes_written": bytes,
        "changes": frames,
    }))
}

/// The alternation of [`weight_change`]: `frames` weight changes of
/// `group`, each followed by an idle frame, and with `dynamic_light` a
/// light block rewrite and another idle frame.
fn alternate_weights(
    ctx: &GpuContext,
    baked: &mut Frames,
    group: &str,
    dynamic_light: Option<Entity>,
    frames: usize,
) -> Result<WeightTimes> {
    let (mut changed, mut idle, mut block_only) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..frames {
        let w = if k % 2 == 0 {
            LayerWeight::Dimmed(0.5)
        } else {
            LayerWeight::On
        };
        baked
            .world
            .get_resource_or_insert_with(LightLayers::default)
            .groups
            .insert(group.to_owned(), w);
        changed.push(baked.frame_idle(ctx)?);
        idle.push(baked.frame_idle(ctx)?);
        // The same light block rewrite without a composite: a
        // dynamic light's colour nudged.
        if let Some(e) = dynamic_light {
            let mut l = baked.world.get_mut::<Light>(e).expect("light");
            l.diffuse *= if k % 2 == 0 { 0.999 } else { 1.0 / 0.999 };
            block_only.push(baked.frame_idle(ctx)?);
            idle.push(baked.frame_idle(ctx)?);
        }
    }
    Ok(WeightTimes {
        changed,
        idle,
        block_only,
    })
}

/// The baked configuration's light clusters in its last frame, printed.
fn cluster_stats(baked: &Frames) -> Option<ClusterStats> {
    let cluster_stats = baked.world.resource::<Renderer>().stats().light_clusters;
    if let Some(c) = cluster_stats {
        eprintln!(
            "light clusters (baked, last frame): {} clusters, longest list {}, {} entries, used: {}",
            c.clusters, c.live_max, c.entries, c.used
        );
    }
    cluster_stats
}

/// The medians (seconds) of the configurations [`print_medians`] compares.
struct Medians {
    baked_median: f64,
    all_median: f64,
    dyn_median: f64,
    baked_only_median: f64,
    unsorted_median: f64,
    unculled_median: f64,
    mixed_loop_median: f64,
}

/// The medians and their ratios, one line per comparison.
fn print_medians(args: &FrameArgs, m: &Medians) {
    let &Medians {
        baked_median,
        all_median,
        dyn_median,
        baked_only_median,
        unsorted_median,
        unculled_median,
        mixed_loop_median,
    } = m;
    eprintln!(
        "frames ({}x{}, {} frames): baked {:.2} ms, all per fragment {:.2} ms, dynamic only {:.2} ms, \
         baked with Mixed as Baked {:.2} ms (medians); all/baked {:.2}x, baked/dynamic-only {:.2}x, \
         all/baked-no-mixed {:.2}x, baked-no-mixed/dynamic-only {:.2}x",
        args.width,
        args.height,
        args.frames,
        baked_median * 1e3,
        all_median * 1e3,
        dyn_median * 1e3,
        baked_only_median * 1e3,
        all_median / baked_median,
        baked_median / dyn_median,
        all_median / baked_only_median,
        baked_only_median / dyn_median
    );
    eprintln!(
        "culling: baked frame with culling off {:.2} ms against {:.2} ms with it (Auto): {:.2}x",
        unculled_median * 1e3,
        baked_median * 1e3,
        unculled_median / baked_median
    );
    eprintln!(
        "Mixed lamps: baked frame with the loop over them {:.2} ms against {:.2} ms with the per-texel lookup: {:.2}x",
        mixed_loop_median * 1e3,
        baked_median * 1e3,
        mixed_loop_median / baked_median
    );
    eprintln!(
        "draw order: baked frame with opaque draws in entity order {:.2} ms against {:.2} ms sorted by pipeline and front to back: {:.2}x",
        unsorted_median * 1e3,
        baked_median * 1e3,
        unsorted_median / baked_median
    );
}
