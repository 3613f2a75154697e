//! The `phong` command line's definition (clap): the demo's options and
//! the subcommands. The binary (`src/main.rs`) parses it and runs what it
//! names; the documentation test checks every documented command against
//! it.
//!
//! Data comes from the command line's arguments; it goes to `main.rs`.

use std::path::PathBuf;

use crate::demo::ShadingMode;
use clap::{Parser, Subcommand};

/// Where baked lightmaps are cached unless `--cache` says otherwise
/// (relative to the current directory).
pub const DEFAULT_CACHE: &str = ".phong-cache/lightmaps";

#[derive(Parser)]
#[command(
    name = "phong",
    version,
    about = "Phong lighting engine: demo and command line"
)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Cli {
    /// A subcommand; none runs the demo.
    #[command(subcommand)]
    pub command: Option<Command>,
    /// The demo's options.
    #[command(flatten)]
    pub demo: DemoArgs,
}

/// The demo (no subcommand): a window, or `--headless` frames.
#[derive(clap::Args)]
pub struct DemoArgs {
    /// Render the scripted walk to PNG frames instead of opening a window.
    #[arg(long)]
    pub headless: bool,
    /// Frames to write (headless).
    #[arg(
        long,
        default_value_t = 60,
        requires = "headless",
        conflicts_with = "input_script"
    )]
    pub frames: u32,
    /// Output directory of the frames (headless).
    #[arg(long, default_value = "frames", requires = "headless")]
    pub out: PathBuf,
    /// Frame (headless) or initial window width, pixels.
    #[arg(long, default_value_t = 1280, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub width: u32,
    /// Frame (headless) or initial window height, pixels.
    #[arg(long, default_value_t = 720, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub height: u32,
    /// The demo's scene file [default: the repository's
    /// assets/scenes/level.ron, wherever the demo is started].
    #[arg(long, value_name = "FILE")]
    pub scene: Option<PathBuf>,
    /// Lightmap cache directory [default: the repository's
    /// .phong-cache/lightmaps].
    #[arg(long, value_name = "DIR")]
    pub cache: Option<PathBuf>,
    /// Where the screenshot key writes (window).
    #[arg(long, default_value = "screenshots")]
    pub screenshots: PathBuf,
    /// Replay an input script (`FRAME down|up KEY`, `FRAME look DX DY`,
    /// `FRAME press KEY` lines) at a fixed 60 frames per simulated second:
    /// in the window, or with `--headless` (its screenshots written to
    /// `--out`).
    #[arg(long, value_name = "FILE")]
    pub input_script: Option<PathBuf>,
    /// The engine's WGSL folder, watched for edits: a saved change rebuilds
    /// the pipelines (hot reload). Default: the workspace's `shaders/` when
    /// it exists (a demo built from the repository, wherever it is started).
    #[arg(long, value_name = "DIR")]
    pub shaders: Option<PathBuf>,
    /// Render scale of the window, 0.25 to 1 (`[` and `]` change it).
    #[arg(long, default_value_t = 1.0, value_parser = parse_scale)]
    pub render_scale: f32,
}

pub fn parse_scale(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|e| format!("{e}"))?;
    if (0.25..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} must be within 0.25..=1"))
    }
}

/// `--inlining-guard`.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Guard {
    /// On where the driver needs it (lavapipe before Mesa 23.1).
    Auto,
    /// Always on.
    On,
    /// Always off.
    Off,
}

/// File access options shared by `bake` and `render`.
#[derive(clap::Args)]
pub struct AccessArgs {
    /// Let glTF files read buffer and image URIs that resolve outside their
    /// own folder (after `../`, percent-decoding and symlinks); refused by
    /// default.
    #[arg(long)]
    pub allow_outside_folder: bool,
}

impl AccessArgs {
    pub fn gltf(&self) -> phong_engine::gltf::GltfLoadOptions {
        phong_engine::gltf::GltfLoadOptions {
            allow_outside_folder: self.allow_outside_folder,
        }
    }
}

/// Lightmap options shared by `bake` and `render`.
#[derive(clap::Args)]
pub struct LightmapArgs {
    /// Lightmap cache directory.
    #[arg(long, value_name = "DIR", default_value = DEFAULT_CACHE)]
    pub cache: PathBuf,
    /// Lightmap density, texels per metre (overrides the scene's
    /// `lightmaps.texels_per_metre`).
    #[arg(long, value_name = "TEXELS_PER_METRE", value_parser = parse_density)]
    pub density: Option<f64>,
}

pub fn parse_exposure(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be a positive number"))
    }
}

pub fn parse_density(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be a positive number"))
    }
}

#[derive(Subcommand)]
pub enum Command {
    /// Bake the static lights of a scene file into lightmaps (cached; a
    /// later `bake` or `render` with the same inputs loads them).
    Bake {
        /// Scene file (.ron) with static geometry (`static: true`).
        scene: PathBuf,
        #[command(flatten)]
        lightmaps: LightmapArgs,
        /// Bake again even when the cache holds this bake (its entry is
        /// removed first).
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        access: AccessArgs,
    },
    /// Render a scene file headless (no window) to a PNG (static lights
    /// from lightmaps, baked on demand or loaded from the cache).
    Render {
        /// Scene file (.ron) or glTF file (.gltf, .glb).
        scene: PathBuf,
        /// Output PNG.
        #[arg(long, default_value = "frame.png")]
        out: PathBuf,
        /// Width in pixels (default: the scene's render settings).
        #[arg(long)]
        width: Option<u32>,
        /// Height in pixels (default: the scene's render settings).
        #[arg(long)]
        height: Option<u32>,
        /// MSAA samples, 1 or 4 (default: the scene's render settings).
        #[arg(long)]
        msaa: Option<u32>,
        /// Shade every object with this method (overrides the scene); `auto`
        /// lets the automatic choice pick per object and prints what it
        /// chose.
        #[arg(long, value_enum)]
        shading: Option<ShadingMode>,
        /// Exposure (overrides the scene's; for a glTF file, the rule of
        /// docs/gltf.md picks one for the file's own lights).
        #[arg(long, value_parser = parse_exposure)]
        exposure: Option<f32>,
        /// Render with the f64 CPU reference renderer instead of the GPU.
        #[arg(long)]
        reference: bool,
        /// Also write the reference's discontinuity mask to this PNG.
        #[arg(long, requires = "reference")]
        mask: Option<PathBuf>,
        /// Do not bake or load lightmaps: every light is evaluated per
        /// fragment.
        #[arg(long)]
        no_lightmaps: bool,
        /// Render this many frames (same scene, camera still), then print
        /// the median frame time and the peak resident memory; the PNG is
        /// the last frame. GPU only.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..), conflicts_with = "reference")]
        frames: u32,
        /// The shader guard against lavapipe's per-draw recompiles before
        /// Mesa 23.1: `auto` uses it exactly on those drivers; `on`/`off`
        /// force it (to measure it).
        #[arg(long, value_enum, default_value_t = Guard::Auto)]
        inlining_guard: Guard,
        #[command(flatten)]
        lightmaps: LightmapArgs,
        #[command(flatten)]
        access: AccessArgs,
    },
    /// Print the adapter wgpu picks (name, driver, Mesa version) and any
    /// known problem of its driver.
    Adapter,
    /// Compare two PNGs: mean/max absolute error (8-bit), PSNR, FLIP mean.
    Compare {
        /// Reference image.
        a: PathBuf,
        /// Test image.
        b: PathBuf,
    },
}
