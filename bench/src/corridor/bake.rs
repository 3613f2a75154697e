//! `bake`: bake throughput on the corridor, shadow rays actually traced per
//! second and texels per second at the scene's own texel density, the
//! median of several runs.
//!
//! Each run loads the scene without a device and bakes it on the CPU; the
//! report (`bake` in the JSON) goes back to `main`.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use phong_engine::components::{Light, Mobility};
use phong_engine::lightmap::Lightmaps;
use serde_json::{Value, json};

use super::{bake_settings, load, median};

/// `bake`: the median bake of `runs` (at least one), its counts and
/// throughput, the lightmaps' memory per layer.
pub(crate) fn bench_bake(scene: &Path, runs: usize) -> Result<Value> {
    let mut totals = Vec::new();
    let mut passes = Vec::new();
    let mut bakes = Vec::new();
    let mut last = None;
    for run in 0..runs.max(1) {
        let (mut world, _, loaded) = load(scene, None, (64, 64))?;
        let settings = bake_settings(&loaded);
        let start = Instant::now();
        let report = phong_engine::bake::world::bake_world_now(&mut world, &settings)?;
        let total = start.elapsed().as_secs_f64();
        let s = &report.stats;
        eprintln!(
            "bake run {run}: {} texels, {} shadow rays, texel pass {:.3} s, bake {:.3} s, with collection {total:.3} s: {:.2} M rays/s, {:.2} M texels/s",
            s.texels,
            s.shadow_rays,
            s.trace_seconds,
            s.seconds,
            s.shadow_rays as f64 / s.trace_seconds / 1e6,
            s.texels as f64 / s.trace_seconds / 1e6
        );
        totals.push(total);
        passes.push(s.trace_seconds);
        bakes.push(s.seconds);
        let lm = world.resource::<Lightmaps>();
        last = Some((
            report,
            settings,
            lm.memory_per_layer(),
            lm.output.atlases.iter().map(|a| a.size).collect::<Vec<_>>(),
        ));
    }
    let (report, settings, memory, sizes) = last.expect("one run");
    let pass = median(&mut passes);
    let total = median(&mut totals);
    let s = &report.stats;
    let (collected_lights, static_lights) = {
        let (mut world, _, _) = load(scene, None, (64, 64))?;
        let lights: Vec<Light> = world.query::<&Light>().iter(&world).cloned().collect();
        let statics = lights
            .iter()
            .filter(|l| matches!(l.mobility, Mobility::Static { .. }))
            .count();
        (lights.len(), statics)
    };
    Ok(json!({
        "texels_per_metre": settings.texels_per_metre,
        "lights": collected_lights,
        "static_lights": static_lights,
        "triangles": s.triangles,
        "atlases": sizes,
        "occupancy": s.occupancy,
        "texels": s.texels,
        "shadow_rays": s.shadow_rays,
        "texel_pass_seconds_median": pass,
        "bake_seconds_median": median(&mut bakes),
        "with_collection_seconds_median": total,
        "shadow_rays_per_second": s.shadow_rays as f64 / pass,
        "texels_per_second": s.texels as f64 / pass,
        "memory_bytes_per_layer": memory.iter().map(|(n, b)| json!({"layer": n, "bytes": b})).collect::<Vec<_>>(),
        "runs": runs,
    }))
}
