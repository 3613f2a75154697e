//! `phong-bench`: scripted benchmarks of baked lighting on the corridor. A
//! host like any other: it creates its own device, installs the engine into
//! its own World and Schedule, and drives a fixed camera path with a fixed
//! frame time, so two runs do the same work.
//!
//! - `bake`: bake throughput (shadow rays actually traced per second, texels
//!   per second) at the scene's texel density, median of several runs.
//! - `frames`: frame time along the corridor for three configurations in one
//!   run: static lights baked + dynamic lights; every light per fragment
//!   (same culling, no lightmaps); only the dynamic lights, no lightmaps.
//! - `density`: texel density versus error (lightmapped frame against the
//!   per-fragment evaluation of the same lights, visibility forced to 1)
//!   versus bake time versus memory, with a chart.
//! - `all`: the three in one report, with the density chart.
//! - `soak`: 10,000 frames of the corridor with its lamp banks flickering and
//!   switching and the flashlight walking with the camera; frame time and
//!   resident memory sampled over the run, with a chart.
//!
//! Every report (JSON, with the `machine` block: date, adapter, driver,
//! CPU) and chart goes under the workspace's `target/bench/` unless `--out`
//! (or `--chart`) names a place: refreshing a published report in
//! `docs/bench/` is done by naming it.
//!
//! - `run SCRIPT...`: scene scripts (module [`script`]): a scene plus a
//!   timeline, recorded frame by frame.
//!
//! - `fill`: the fragment cost of the light loop on a full-screen quad with
//!   N point lights (module [`fill`]), the workload of
//!   `../shared/anchor-raster` cases 1 and 2.
//!
//! Absolute times on a software rasteriser (lavapipe) are noise between
//! machines; ratios measured in one run are what the reports compare. Every
//! report names the adapter (name, driver) and the CPU.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::{Parser, Subcommand};
use phong_engine::gpu::GpuContext;
use serde_json::{Value, json};

mod charts;
mod corridor;
mod demo;
mod fill;
mod host;
mod objects;
mod report;
mod script;

use corridor::{
    DensityArgs, FrameArgs, SoakArgs, bench_bake, bench_density, bench_frames, bench_soak,
    soak_chart,
};
use host::host_frame;
pub(crate) use host::{open, require_static_geometry};
use report::{default_out, machine, write_report};

/// Counts this program's own (Rust) allocations: `objects` splits its
/// memory into the engine's and the driver's with it.
#[global_allocator]
static ALLOCATOR: phong_tools::memory::CountingAllocator = phong_tools::memory::CountingAllocator;

#[derive(Parser)]
#[command(
    name = "phong-bench",
    about = "Scripted benchmarks: lightmaps, frames, soak on the corridor; fill (fragment cost)"
)]
struct Cli {
    /// The scene: default the benchmark corridor
    /// (`assets/scenes/corridor.ron`), for `demo` the demo's level
    /// (`assets/scenes/level.ron`).
    #[arg(long, global = true)]
    scene: Option<PathBuf>,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Bake throughput.
    Bake {
        /// Bakes to time (the median is reported).
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// JSON report [default: target/bench/bake.json].
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Frame times of the three lighting configurations.
    Frames {
        #[command(flatten)]
        args: FrameArgs,
        /// JSON report [default: target/bench/frames.json].
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Texel density versus error, bake time and memory (with a chart).
    Density {
        #[command(flatten)]
        args: DensityArgs,
        /// JSON report [default: target/bench/density.json].
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Memory and frame time over a long run of the corridor: its lamps
    /// flickering and switching, the camera and flashlight walking the
    /// corridor (with a chart).
    Soak(SoakArgs),
    /// Fragment cost: a full-screen quad with N point lights (the
    /// workload of `../shared/anchor-raster --cases 1,2`).
    Fill(fill::FillArgs),
    /// The corridor demo's frame along its scripted walk: each shading
    /// method, baked against every light live, flashlight on (against
    /// `../shared/anchor-raster --cases 3` with `--anchor`).
    Demo(demo::DemoArgs),
    /// Many objects sharing one mesh and ten materials: peak memory per
    /// object, and frame CPU time split into schedule and record/submit,
    /// idle, camera moving, every object moving (against
    /// `../shared/anchor-raster --cases 4` with `--anchor`).
    Objects(objects::ObjectsArgs),
    /// Runs scene scripts (`assets/bench/*.ron`): per-frame CPU phases,
    /// queue time, uploads, draws, lights, accuracy on sampled frames
    /// (JSON and CSV under `--out-dir`).
    Run(script::RunArgs),
    /// Charts (PNG and SVG) from the reports of `run`: error against
    /// frame time per method and tessellation, frame time against light
    /// count.
    Chart(charts::ChartArgs),
    /// Everything, written to `--out` and the chart.
    All {
        /// Bakes to time.
        #[arg(long, default_value_t = 3)]
        runs: usize,
        #[command(flatten)]
        frames: FrameArgs,
        #[command(flatten)]
        density: DensityArgs,
        /// JSON report [default: target/bench/lightmaps.json].
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn main() -> Result<()> {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = Cli::parse();
    let scene = cli.scene.clone().unwrap_or_else(|| {
        PathBuf::from(match cli.command {
            Cmd::Demo(_) => phong_game::demo::DEMO_SCENE,
            _ => "assets/scenes/corridor.ron",
        })
    });
    let ctx = GpuContext::headless()?;
    let machine = machine(&ctx);
    eprintln!("{}", machine["summary"].as_str().unwrap_or_default());
    match cli.command {
        Cmd::Bake { runs, out } => {
            let r = json!({
                "machine": machine,
                "scene": scene.display().to_string(),
                "bake": bench_bake(&scene, runs)?,
            });
            write_report(&r, &out.unwrap_or_else(|| default_out("bake.json")))?;
        }
        Cmd::Frames { args, out } => {
            let r = json!({
                "machine": machine,
                "scene": scene.display().to_string(),
                "frames": bench_frames(&ctx, &scene, &args)?,
            });
            write_report(&r, &out.unwrap_or_else(|| default_out("frames.json")))?;
        }
        Cmd::Density { args, out } => {
            let r = json!({
                "machine": machine,
                "scene": scene.display().to_string(),
                "density": bench_density(&ctx, &scene, &args)?,
            });
            write_report(&r, &out.unwrap_or_else(|| default_out("density.json")))?;
        }
        Cmd::Demo(args) => {
            let r = json!({"machine": machine, "demo": demo::run(&ctx, &scene, &args)?});
            write_report(
                &r,
                &args.out.clone().unwrap_or_else(|| default_out("demo.json")),
            )?;
        }
        Cmd::Objects(args) => objects_command(&ctx, machine, &args)?,
        Cmd::Chart(args) => charts::run(&args)?,
        Cmd::Run(args) => {
            for path in &args.scripts {
                script::run_script(&ctx, &machine, path, &args)?;
            }
        }
        Cmd::Fill(args) => {
            let r = json!({"machine": machine, "fill": fill::run(&ctx, &args)?});
            write_report(
                &r,
                &args.out.clone().unwrap_or_else(|| default_out("fill.json")),
            )?;
        }
        Cmd::Soak(args) => soak_command(&ctx, machine, &scene, &args)?,
        Cmd::All {
            runs,
            frames,
            density,
            out,
        } => all_command(&ctx, machine, &scene, runs, &frames, &density, out)?,
    }
    Ok(())
}

/// `objects`: with `--one`, one count's JSON on stdout (for the parent
/// run); else the whole sweep, written as a report.
fn objects_command(ctx: &GpuContext, machine: Value, args: &objects::ObjectsArgs) -> Result<()> {
    if args.one.is_some() {
        // One count, for the parent run: its JSON on stdout.
        println!("{}", objects::run(ctx, args)?);
    } else {
        let r = json!({"machine": machine, "objects": objects::run(ctx, args)?});
        write_report(
            &r,
            &args
                .out
                .clone()
                .unwrap_or_else(|| default_out("objects.json")),
        )?;
    }
    Ok(())
}

/// `soak`: the run's report with its chart.
fn soak_command(ctx: &GpuContext, machine: Value, scene: &Path, args: &SoakArgs) -> Result<()> {
    let r = json!({
        "machine": machine,
        "scene": scene.display().to_string(),
        "soak": bench_soak(ctx, scene, args)?,
    });
    let chart = args
        .chart
        .clone()
        .unwrap_or_else(|| default_out("soak.png"));
    soak_chart(&r, &chart)?;
    write_report(
        &r,
        &args.out.clone().unwrap_or_else(|| default_out("soak.json")),
    )?;
    eprintln!("wrote {}", chart.display());
    Ok(())
}

/// `all`: bake, frames and density in one report.
fn all_command(
    ctx: &GpuContext,
    machine: Value,
    scene: &Path,
    runs: usize,
    frames: &FrameArgs,
    density: &DensityArgs,
    out: Option<PathBuf>,
) -> Result<()> {
    let report = json!({
        "machine": machine,
        "scene": scene.display().to_string(),
        "bake": bench_bake(scene, runs)?,
        "frames": bench_frames(ctx, scene, frames)?,
        "density": bench_density(ctx, scene, density)?,
    });
    write_report(
        &report,
        &out.unwrap_or_else(|| default_out("lightmaps.json")),
    )?;
    Ok(())
}
