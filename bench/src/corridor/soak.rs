//! `soak`: thousands of frames of the corridor baked, its lamp banks
//! flickering and switching and the flashlight walking with the camera;
//! the median frame time and the resident memory sampled over the run.
//!
//! The run is one [`Frames`] walked there and back along the camera path;
//! the samples go back to `main` as the report's `soak`, and from there to
//! the chart ([`super::soak_chart`](mod@super::soak_chart)).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use bevy_ecs::entity::Entity;
use bevy_ecs::name::Name;
use phong_engine::components::{Light, Transform};
use phong_engine::gpu::GpuContext;
use phong_engine::lightmap::{LayerWeight, LightClock, LightLayers};
use serde_json::{Value, json};

use super::FrameArgs;
use super::median;
use super::walk::{Frames, camera_at};

#[derive(clap::Args, Clone)]
/// The `soak` arguments.
pub(crate) struct SoakArgs {
    /// Frame width.
    #[arg(long, default_value_t = 640)]
    pub(crate) width: u32,
    /// Frame height.
    #[arg(long, default_value_t = 360)]
    pub(crate) height: u32,
    /// Frames to run.
    #[arg(long, default_value_t = 10_000)]
    pub(crate) frames: usize,
    /// Frames per sample (median frame time and resident memory at its end).
    #[arg(long, default_value_t = 100)]
    pub(crate) every: usize,
    /// JSON report [default: target/bench/soak.json].
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Chart output [default: target/bench/soak.png].
    #[arg(long)]
    pub(crate) chart: Option<PathBuf>,
}

/// `soak`: the corridor baked, its `hall_b` lamps flickering (the scene's
/// own pattern) and `hall_a` switching off and on every 2 s, the camera and
/// the flashlight walking the corridor there and back, a fixed 1/60 s per
/// frame; every `every` frames the median frame time and the resident
/// memory are sampled.
pub(crate) fn bench_soak(ctx: &GpuContext, scene: &Path, args: &SoakArgs) -> Result<Value> {
    if args.frames < 2 * args.every || args.every == 0 {
        bail!("--frames must be at least twice --every (and --every > 0)");
    }
    let (mut run, flashlight) = soak_run(ctx, scene, args)?;
    let (samples, all, started) = walk_and_sample(ctx, &mut run, flashlight, args)?;
    Ok(soak_report(args, samples, all, started))
}

/// The run: the corridor baked at the soak's frame size, `hall_a` set
/// flickering off and on, the light clock installed; with the flashlight.
fn soak_run(ctx: &GpuContext, scene: &Path, args: &SoakArgs) -> Result<(Frames, Entity)> {
    let frame_args = FrameArgs {
        width: args.width,
        height: args.height,
        frames: args.frames,
    };
    let (mut run, settings) = Frames::new(ctx, scene, &frame_args)?;
    phong_engine::bake::world::bake_world_now(&mut run.world, &settings)?;
    let flashlight = run
        .world
        .query::<(Entity, &Name, &Light)>()
        .iter(&run.world)
        .find(|(_, n, _)| n.as_str() == "flashlight")
        .map(|(e, _, _)| e)
        .context("the soak scene has no light named \"flashlight\"")?;
    {
        let mut layers = run.world.get_resource_or_insert_with(LightLayers::default);
        layers.groups.insert(
            "hall_a".into(),
            LayerWeight::Flicker {
                pattern: "mmmmmmmmmmaaaaaaaaaa".into(),
                rate_hz: 5.0,
            },
        );
    }
    run.world.get_resource_or_insert_with(LightClock::default);
    Ok((run, flashlight))
}

/// The walk there and back once over the run, the flashlight on the camera,
/// the clock at 1/60 s per frame: the samples (every `every` frames) and
/// every frame time, seconds; and when the walk started.
fn walk_and_sample(
    ctx: &GpuContext,
    run: &mut Frames,
    flashlight: Entity,
    args: &SoakArgs,
) -> Result<(Vec<Value>, Vec<f64>, Instant)> {
    let mut samples = Vec::new();
    let mut window = Vec::with_capacity(args.every);
    let mut all = Vec::with_capacity(args.frames);
    let started = Instant::now();
    for k in 0..args.frames {
        // Walk there and back once over the run.
        let phase = k as f64 / (args.frames - 1) as f64;
        let t = 1.0 - (2.0 * phase - 1.0).abs();
        let pose = camera_at(t);
        *run.world
            .get_mut::<Transform>(flashlight)
            .context("flashlight transform")? = pose;
        run.world.resource_mut::<LightClock>().seconds = k as f64 / 60.0;
        let dt = run.frame(ctx, t)?;
        window.push(dt);
        all.push(dt);
        if window.len() == args.every {
            let resident = phong_tools::memory::resident().map_or(0, |m| m.current);
            let median_ms = median(&mut window) * 1e3;
            samples.push(json!({
                "frame": k + 1,
                "resident_mib": phong_tools::memory::mib(resident),
                "median_ms": median_ms,
            }));
            if samples.len() % 10 == 0 {
                eprintln!(
                    "soak: frame {}: {median_ms:.2} ms, resident {:.1} MiB",
                    k + 1,
                    phong_tools::memory::mib(resident)
                );
            }
            window.clear();
        }
    }
    Ok((samples, all, started))
}

/// The report of the run started at `started`: medians of the whole run and
/// of the first and last samples, resident memory and its growth, printed.
fn soak_report(args: &SoakArgs, samples: Vec<Value>, mut all: Vec<f64>, started: Instant) -> Value {
    let get = |i: usize, key: &str| samples[i][key].as_f64().unwrap_or(0.0);
    let last = samples.len() - 1;
    let peak = phong_tools::memory::resident().map_or(0, |m| m.peak);
    let growth = get(last, "resident_mib") - get(0, "resident_mib");
    let report = json!({
        "width": args.width,
        "height": args.height,
        "frames": args.frames,
        "every": args.every,
        "seconds": started.elapsed().as_secs_f64(),
        "median_ms": median(&mut all) * 1e3,
        "first_sample_median_ms": get(0, "median_ms"),
        "last_sample_median_ms": get(last, "median_ms"),
        "resident_first_sample_mib": get(0, "resident_mib"),
        "resident_last_sample_mib": get(last, "resident_mib"),
        "resident_growth_mib": growth,
        "peak_resident_mib": phong_tools::memory::mib(peak),
        "samples": samples,
    });
    eprintln!(
        "soak ({}x{}, {} frames): median {:.2} ms (first {} frames {:.2}, last {:.2}); resident {:.1} -> {:.1} MiB ({growth:+.1}), peak {:.1} MiB",
        args.width,
        args.height,
        args.frames,
        report["median_ms"].as_f64().unwrap_or(0.0),
        args.every,
        get(0, "median_ms"),
        get(last, "median_ms"),
        get(0, "resident_mib"),
        get(last, "resident_mib"),
        phong_tools::memory::mib(peak),
    );
    report
}
