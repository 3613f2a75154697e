//! `phong-bench run SCRIPT...`: scene scripts and their runner.
//!
//! A script (RON, `assets/bench/*.ron`) names a scene file and a timeline:
//! frame-indexed camera keys (positions and look-at points interpolated
//! linearly between keys), events at given frames (a light moved, toggled,
//! enabled or disabled, its colours changed, a light layer's weight set, the
//! shading method switched), a fixed frame time (the light clock that
//! drives flickering layers advances by it each frame), the resolution,
//! the frame count and the warm-up frames, and optionally accuracy samples.
//! Nothing in a run reads the wall clock to decide what to draw, so two runs
//! do the same work and render the same frames.
//!
//! The runner is a host like any other: it loads the scene into its own
//! World, installs the engine's systems into its own Schedule with the
//! plugin, renders into its own offscreen target. It times each phase with
//! systems of its own placed between the engine's sets (transforms, gather,
//! prepare), then the record and submit of the frame, then the wait for the
//! queue to finish it (the adapter's GPU time is not read: the wait is
//! labelled as such in the report). Per frame it records the bytes and
//! writes the engine uploaded, the draw calls, the objects drawn and culled,
//! the enabled lights by kind and mobility, and on sampled frames the error
//! against the CPU reference (rendered at a reduced resolution: mean and
//! max absolute error on the pixels its mask keeps, FLIP mean): against
//! per-fragment Phong, what a cheaper method gives up, and against the
//! reference of the methods the frame used, what the GPU gets wrong. The
//! reference has no shadows: baked shadows count as differences. Results go
//! to `<out-dir>/<script name>.json` and `.csv` (default `target/bench/`),
//! with the adapter, driver, CPU, thread count and build profile.
//!
//! # Modules
//!
//! This file holds the command line of `run` and [`run_script`], which
//! drives one script from its file to its report; the steps live in
//! private submodules: `format` (the script's types, as serde reads them),
//! `load` (reading and checking a script), `run` (the runner's World,
//! Schedule and target, and one timed frame), `actions` (the events and
//! camera applied before each frame), `measure` (a frame's row and its
//! accuracy against the reference) and `report` (the summary, the JSON and
//! the CSV).

mod actions;
mod format;
mod load;
mod measure;
mod report;
mod run;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use phong_engine::gpu::GpuContext;
use serde_json::{Value, json};

pub use format::Script;
pub use load::load;
use run::Run;

/// The command line of `run`.
#[derive(clap::Args, Clone, Debug)]
pub struct RunArgs {
    /// Scene scripts (RON).
    #[arg(required = true)]
    pub scripts: Vec<PathBuf>,
    /// Frames recorded, instead of each script's count (the accuracy
    /// sampling keeps its spacing, at least frame 0 is sampled).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Frame size `WxH`, instead of each script's.
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Where the JSON and CSV reports go.
    #[arg(long, default_value = "target/bench")]
    pub out_dir: PathBuf,
}

fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text
        .split_once('x')
        .ok_or_else(|| format!("`{text}`: expected WIDTHxHEIGHT"))?;
    let px = |s: &str| {
        s.parse::<u32>()
            .ok()
            .filter(|&v| (1..=8192).contains(&v))
            .ok_or_else(|| format!("`{text}`: {s} is not a size from 1 to 8192"))
    };
    Ok((px(w)?, px(h)?))
}

/// Runs one script; returns its report (also written as JSON and CSV).
pub fn run_script(ctx: &GpuContext, machine: &Value, path: &Path, args: &RunArgs) -> Result<Value> {
    let mut script = load(path)?;
    if let Some(f) = args.frames {
        if f == 0 {
            bail!("--frames must be at least 1");
        }
        script.frames = f;
    }
    let size = args.size.unwrap_or(script.size);
    let scene = path
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join(&script.scene);
    let mut run = Run::new(ctx, &script, &scene, size)
        .with_context(|| format!("{}: setting up {}", path.display(), scene.display()))?;
    let ft = script.frame_time;
    run.set_frame(&script, 0, ft)
        .with_context(|| path.display().to_string())?;
    for _ in 0..script.warmup {
        run.frame(ctx)?;
    }
    let rows = record(ctx, &mut run, &script, path, size)?;
    let summary = report::summary(&mut run, &rows);
    let name = path
        .file_stem()
        .map_or_else(|| "script".into(), |s| s.to_string_lossy().into_owned());
    let report = json!({
        "machine": machine,
        "build_profile": if cfg!(debug_assertions) { "debug" } else { "release" },
        "script": path.display().to_string(),
        "scene": scene.display().to_string(),
        "size": [size.0, size.1],
        "frames": script.frames,
        "warmup": script.warmup,
        "frame_time_s": ft,
        "gpu_time": if run.gpu_timed {
            "gpu_ms: timestamp queries at the beginning and end of the main view's forward pass (lightmap composites, their own passes, not included); queue_wait_ms: the time from submit to the queue's completion"
        } else {
            "not read (the device has no timestamp queries): gpu_ms is null, queue_wait_ms (the time from submit to the queue's completion) stands in for it"
        },
        "accuracy_reference": "accuracy: the GPU frame against the CPU reference of per-fragment Phong with every light per fragment and no shadows (a cheaper method's error, and baked shadows, count as differences); accuracy.same_method: against the reference of the methods the frame used",
        "summary": summary,
        "per_frame": rows,
    });
    let (json_path, csv_path) = report::write(&args.out_dir, &name, &report)?;
    eprintln!(
        "{}: {} frames at {}x{}, median frame {:.2} ms; wrote {} and {}",
        path.display(),
        script.frames,
        size.0,
        size.1,
        summary["median_frame_ms"].as_f64().unwrap_or(0.0),
        json_path.display(),
        csv_path.display()
    );
    Ok(report)
}

/// The recorded frames of `script`, each after its events: their rows, the
/// sampled ones with their accuracy at the sampling's scale of `size`.
fn record(
    ctx: &GpuContext,
    run: &mut Run,
    script: &Script,
    path: &Path,
    size: (u32, u32),
) -> Result<Vec<Value>> {
    let ft = script.frame_time;
    let mut rows = Vec::with_capacity(script.frames);
    for f in 0..script.frames {
        if f > 0 {
            run.set_frame(script, f, ft)
                .with_context(|| path.display().to_string())?;
        }
        let mut row = run.frame_row(ctx, f)?;
        if let Some(s) = &script.accuracy
            && f % s.every == 0
        {
            let small = (
                ((size.0 as f64 * s.scale).round() as u32).max(1),
                ((size.1 as f64 * s.scale).round() as u32).max(1),
            );
            row["accuracy"] = run.accuracy(ctx, small)?;
        }
        rows.push(row);
    }
    Ok(rows)
}
