//! `phong`: the corridor demo (no subcommand: a window, or `--headless`
//! frames; `phong_game::window`, `phong_game::headless`) and the engine's
//! command line.
//!
//! Subcommands are hosts of the engine like any other: they create a wgpu
//! device, install the engine into their own World and Schedule, and render.
//! - `render SCENE --out frame.png [--width W --height H] [--msaa N] [--shading M] [--reference]
//!   [--no-lightmaps] [--cache DIR] [--density D]` (bakes static lighting on demand)
//! - `bake SCENE [--cache DIR] [--force] [--density D]`
//! - `render SCENE --frames N` (N frames, camera still: median frame time, peak memory)
//! - `compare A.png B.png`
//! - `adapter` (the adapter wgpu picks and known problems of its driver)
//!
//! The subcommands live beside this file: `render` in `render_cmd`, `bake`
//! (and the bake `render` runs on demand) in `bake_cmd`; this file parses
//! the command line, runs the demo, `compare` and `adapter`, and turns an
//! error into the exit status.

mod bake_cmd;
mod render_cmd;

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Parser;
use phong_engine::gpu::GpuContext;
use phong_game::cli::{Cli, Command, DemoArgs, Guard};
use phong_game::demo::ShadingMode;

use bake_cmd::bake;
use render_cmd::render;

/// Exit status of a bake cancelled with Ctrl-C (128 + SIGINT).
const EXIT_CANCELLED: u8 = 130;

/// A bake stopped by Ctrl-C (nothing was written).
#[derive(Debug)]
struct Cancelled;

impl std::fmt::Display for Cancelled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("bake cancelled: nothing written")
    }
}

impl std::error::Error for Cancelled {}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<NoDisplay>().is_some() => {
            eprintln!("{e}");
            ExitCode::from(EXIT_NO_DISPLAY)
        }
        Err(e) if e.downcast_ref::<Cancelled>().is_some() => {
            eprintln!("{e}");
            ExitCode::from(EXIT_CANCELLED)
        }
        Err(e) => {
            eprintln!("{}", error_report(&e));
            ExitCode::FAILURE
        }
    }
}

/// "Error: ..." and each cause on a "Caused by:" line, skipping causes
/// whose text the message before them already contains (the library's
/// messages are self-contained and also keep their cause as `source`).
fn error_report(e: &anyhow::Error) -> String {
    let mut out = format!("Error: {e}");
    let mut shown = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !shown.contains(&text) {
            out.push_str(&format!("\n\nCaused by:\n    {text}"));
            shown.push('\n');
            shown.push_str(&text);
        }
    }
    out
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        None => demo(&cli.demo),
        Some(Command::Render {
            scene,
            out,
            width,
            height,
            msaa,
            shading,
            exposure,
            reference,
            mask,
            no_lightmaps,
            frames,
            inlining_guard,
            lightmaps,
            access,
        }) => render(
            &scene,
            &out,
            RenderOptions {
                width,
                height,
                msaa,
                shading,
                exposure,
                frames,
                inlining_guard,
                gltf: access.gltf(),
            },
            reference,
            mask.as_deref(),
            (!no_lightmaps && !reference).then_some(&lightmaps),
        ),
        Some(Command::Bake {
            scene,
            lightmaps,
            force,
            access,
        }) => bake(&scene, &lightmaps, force, &access.gltf()),
        Some(Command::Compare { a, b }) => compare(&a, &b),
        Some(Command::Adapter) => adapter(),
    }
}

/// The one line a user without a display reads.
const NO_DISPLAY: &str = "no display (DISPLAY is not set): run the demo headless, writing PNG frames: \
cargo run --release -p phong_game -- --headless --frames 60 --out frames";

/// Exit status when the window cannot open for want of a display.
const EXIT_NO_DISPLAY: u8 = 2;

/// No display to open a window on.
#[derive(Debug)]
struct NoDisplay;

impl std::fmt::Display for NoDisplay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(NO_DISPLAY)
    }
}

impl std::error::Error for NoDisplay {}

fn demo(args: &DemoArgs) -> Result<()> {
    let size = (args.width, args.height);
    let scene = args
        .scene
        .clone()
        .unwrap_or_else(phong_game::demo::demo_scene);
    let cache = args
        .cache
        .clone()
        .unwrap_or_else(phong_game::demo::demo_cache);
    let script = match &args.input_script {
        Some(path) => Some(phong_game::controls::Script::load(path)?),
        None => None,
    };
    if args.headless
        && let Some(script) = script
    {
        let written = phong_game::headless::run_script(
            &phong_game::headless::HeadlessOptions {
                scene: scene.clone(),
                cache: cache.clone(),
                frames: 1,
                out: args.out.clone(),
                size,
            },
            script,
        )?;
        for p in &written {
            println!("screenshot: {}", p.display());
        }
        return Ok(());
    }
    if args.headless {
        let written = phong_game::headless::run(&phong_game::headless::HeadlessOptions {
            scene: scene.clone(),
            cache: cache.clone(),
            frames: args.frames,
            out: args.out.clone(),
            size,
        })?;
        println!(
            "wrote {} frames to {} ({}x{})",
            written.len(),
            args.out.display(),
            size.0,
            size.1
        );
        return Ok(());
    }
    if !phong_game::window::display_available() {
        return Err(NoDisplay.into());
    }
    phong_game::window::run(phong_game::window::WindowOptions {
        scene,
        cache,
        size,
        screenshots: args.screenshots.clone(),
        script,
        shaders: args.shaders.clone().or_else(|| {
            let d = phong_engine::gpu::ShaderSources::source_dir();
            d.join("forward.wgsl").exists().then(|| d.to_path_buf())
        }),
        render_scale: args.render_scale,
    })
}

fn adapter() -> Result<()> {
    let ctx = GpuContext::headless()?;
    println!("adapter: {}", ctx.describe());
    match ctx.driver_issue() {
        Some(issue) => println!("driver problem: {issue}"),
        None => println!("driver problems: none known"),
    }
    Ok(())
}

/// Command-line overrides of the scene's render settings.
struct RenderOptions {
    width: Option<u32>,
    height: Option<u32>,
    msaa: Option<u32>,
    shading: Option<ShadingMode>,
    /// Exposure override.
    exposure: Option<f32>,
    /// Frames to render (1: a single frame, no timing report).
    frames: u32,
    /// The uniform-inlining guard setting.
    inlining_guard: Guard,
    /// glTF file access.
    gltf: phong_engine::gltf::GltfLoadOptions,
}

/// Writes a PNG atomically (temporary file, then rename).
fn save(path: &Path, size: (u32, u32), rgba8: Vec<u8>) -> Result<()> {
    phong_game::headless::save_png(path, size, rgba8)
}

fn compare(a: &Path, b: &Path) -> Result<()> {
    let load = |p: &Path| -> Result<image::RgbaImage> {
        Ok(image::open(p)
            .with_context(|| format!("reading {}", p.display()))?
            .to_rgba8())
    };
    let d = phong_tools::compare::compare_images(&load(a)?, &load(b)?)?;
    println!("mean abs error: {:.4} / 255", d.mean_abs);
    println!("max abs error:  {} / 255", d.max_abs);
    println!("PSNR:           {:.2} dB", d.psnr);
    println!("FLIP mean:      {:.5}", d.flip_mean);
    Ok(())
}
