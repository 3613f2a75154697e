//! `density`: texel density against error, bake time and memory. At each
//! density the scene is baked for real (time, memory) and again with
//! visibility forced to 1, whose lightmapped frame is compared with the
//! CPU reference's per-fragment evaluation of the same lights.
//!
//! The densities come from `--densities` plus the scene's own; the points
//! go to the chart ([`crate::charts::density`]) and back to `main` as the
//! report's `density`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use glam::Vec3;
use phong_engine::bake::BakeSettings;
use phong_engine::components::{BakeMode, Light, Mobility};
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};
use phong_engine::lightmap::Lightmaps;
use serde_json::{Value, json};

use super::{bake_settings, load};
use crate::charts;
use crate::report::{default_out, machine};

#[derive(clap::Args, Clone)]
/// The `density` arguments.
pub(crate) struct DensityArgs {
    /// Texel densities to bake, texels per metre.
    #[arg(long, value_delimiter = ',', default_value = "2,4,8,12,16,24,32")]
    pub(crate) densities: Vec<f64>,
    /// Chart output [default: target/bench/lightmap-density.png].
    #[arg(long)]
    pub(crate) chart: Option<PathBuf>,
}

/// One density: bake with visibility forced to 1, render the lightmapped
/// frame, compare with the per-fragment evaluation of the same lights (Baked
/// lights' specular removed) by the CPU reference.
fn density_point(ctx: &GpuContext, scene: &Path, density: f64, size: (u32, u32)) -> Result<Value> {
    // Bake time and memory: the real, shadowed bake.
    let (mut timed, _, loaded) = load(scene, None, size)?;
    let shadowed = BakeSettings {
        texels_per_metre: density,
        ..bake_settings(&loaded)
    };
    let start = Instant::now();
    let report = phong_engine::bake::world::bake_world_now(&mut timed, &shadowed)?;
    let bake_seconds = start.elapsed().as_secs_f64();
    let lm = timed.resource::<Lightmaps>();
    let memory: u64 = lm.memory_per_layer().iter().map(|(_, b)| b).sum();
    let sizes: Vec<[u32; 2]> = lm.output.atlases.iter().map(|a| a.size).collect();
    drop(timed);
    // Error: the same density with visibility forced to 1, against the
    // per-fragment evaluation of the same lights.
    let (mut world, mut schedule, _) = load(scene, Some(ctx), size)?;
    let settings = BakeSettings {
        force_visible: true,
        ..shadowed
    };
    phong_engine::bake::world::bake_world_now(&mut world, &settings)?;
    schedule.run(&mut world);
    let target = OffscreenTarget::new(ctx, size, wgpu::TextureFormat::Rgba8UnormSrgb);
    world
        .resource_mut::<Renderer>()
        .render(&target.view, target.format, size)?;
    let frame = target.read_bytes(ctx)?;
    // The truth: every light per fragment, Baked lights without specular.
    for mut l in world.query::<&mut Light>().iter_mut(&mut world) {
        if matches!(
            l.mobility,
            Mobility::Static {
                mode: BakeMode::Baked,
                ..
            }
        ) {
            l.specular = Vec3::ZERO;
        }
    }
    schedule.run(&mut world);
    let reference = phong_engine::reference::render_reference(&mut world, size.0, size.1)?;
    let e = phong_tools::compare::lit_interior_error(&frame, &reference)
        .context("no lit pixels in the density view")?;
    eprintln!(
        "density {density}: atlases {sizes:?}, {:.2} MiB, bake {bake_seconds:.3} s, error mean {:.3}/255 p99 {}/255 max {}/255",
        memory as f64 / (1 << 20) as f64,
        e.mean,
        e.p99,
        e.max
    );
    Ok(json!({
        "texels_per_metre": density,
        "atlases": sizes,
        "texels": report.stats.texels,
        "shadow_rays": report.stats.shadow_rays,
        "memory_bytes": memory,
        "bake_seconds": bake_seconds,
        "error_mean": e.mean,
        "error_p99": e.p99,
        "error_max": e.max,
        "pixels": e.pixels,
    }))
}

/// `density`: one point per density (the scene's own among them), and the
/// chart of them.
pub(crate) fn bench_density(ctx: &GpuContext, scene: &Path, args: &DensityArgs) -> Result<Value> {
    // The scene's own (shipped) density is always one of the points.
    let shipped = phong_engine::scene::load_scene(scene)?
        .bake
        .texels_per_metre;
    let mut densities = args.densities.clone();
    if !densities.contains(&shipped) {
        densities.push(shipped);
    }
    densities.sort_by(f64::total_cmp);
    let mut points = Vec::new();
    for &d in &densities {
        let mut p = density_point(ctx, scene, d, (320, 240))?;
        p["shipped"] = json!(d == shipped);
        points.push(p);
    }
    let caption = format!(
        "Corridor lightmaps (320x240): texel density against error, bake time, memory. {}",
        machine(ctx)["summary"].as_str().unwrap_or_default()
    );
    let chart = args
        .chart
        .clone()
        .unwrap_or_else(|| default_out("lightmap-density.png"));
    charts::density(&points, &chart.with_extension(""), &caption)?;
    Ok(json!({ "view": [320, 240], "points": points, "chart": chart.display().to_string() }))
}
