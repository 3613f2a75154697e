//! `phong`: the corridor demo (once it exists) and the engine's command line.
//!
//! Subcommands are hosts of the engine like any other: they create a wgpu
//! device, install the engine into their own World and Schedule, and render.
//! - `render SCENE --out frame.png [--width W --height H] [--msaa N] [--shading M] [--reference]`
//! - `compare A.png B.png`

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use bevy_ecs::schedule::Schedule;
use bevy_ecs::world::World;
use clap::{Parser, Subcommand};
use phong_engine::components::{RenderSettings, ShadingMethod};
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};

#[derive(Parser)]
#[command(
    name = "phong",
    version,
    about = "Phong lighting engine: demo and command line"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

/// Shading methods on the command line.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Method {
    Flat,
    Gouraud,
    Phong,
}

impl From<Method> for ShadingMethod {
    fn from(m: Method) -> Self {
        match m {
            Method::Flat => ShadingMethod::Flat,
            Method::Gouraud => ShadingMethod::Gouraud,
            Method::Phong => ShadingMethod::Phong,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene file headless (no window) to a PNG.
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
        /// Shade every object with this method (overrides the scene).
        #[arg(long, value_enum)]
        shading: Option<Method>,
        /// Render with the f64 CPU reference renderer instead of the GPU.
        #[arg(long)]
        reference: bool,
        /// Also write the reference's discontinuity mask to this PNG.
        #[arg(long, requires = "reference")]
        mask: Option<PathBuf>,
    },
    /// Compare two PNGs: mean/max absolute error (8-bit), PSNR, FLIP mean.
    Compare {
        /// Reference image.
        a: PathBuf,
        /// Test image.
        b: PathBuf,
    },
}

fn main() -> Result<()> {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = Cli::parse();
    match cli.command {
        None => {
            println!(
                "The corridor demo is not built yet. Render a scene headless instead:\n  \
                 cargo run --release -p phong_game -- render assets/scenes/showcase.ron --out frame.png\n\
                 Run `phong --help` for every command."
            );
            Ok(())
        }
        Some(Command::Render {
            scene,
            out,
            width,
            height,
            msaa,
            shading,
            reference,
            mask,
        }) => render(
            &scene,
            &out,
            RenderOptions {
                width,
                height,
                msaa,
                shading: shading.map(Into::into),
            },
            reference,
            mask.as_deref(),
        ),
        Some(Command::Compare { a, b }) => compare(&a, &b),
    }
}

/// Command-line overrides of the scene's render settings.
struct RenderOptions {
    width: Option<u32>,
    height: Option<u32>,
    msaa: Option<u32>,
    shading: Option<ShadingMethod>,
}

fn render(
    scene_path: &Path,
    out: &Path,
    options: RenderOptions,
    reference: bool,
    mask: Option<&Path>,
) -> Result<()> {
    let RenderOptions {
        width,
        height,
        msaa,
        shading,
    } = options;
    // A .gltf/.glb file is rendered directly, as a viewer would: its first
    // camera (or one framing the scene) and its lights (or the default rig).
    let is_gltf = scene_path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"));
    enum Loaded {
        Scene(Box<phong_engine::scene::LoadedScene>),
        Gltf(Box<phong_engine::gltf::GltfScene>),
    }
    let loaded = if is_gltf {
        Loaded::Gltf(Box::new(phong_engine::gltf::load_gltf(scene_path)?))
    } else {
        Loaded::Scene(Box::new(phong_engine::scene::load_scene(scene_path)?))
    };
    let mut world = World::new();
    let mut schedule = Schedule::default();
    let ctx = if reference {
        None
    } else {
        Some(GpuContext::headless()?)
    };
    match &ctx {
        Some(ctx) => phong_engine::plugin::install(
            &mut world,
            &mut schedule,
            ctx.clone(),
            wgpu::TextureFormat::Rgba8UnormSrgb,
        )?,
        None => phong_engine::plugin::install_cpu(&mut world, &mut schedule, u32::MAX),
    }
    match &loaded {
        Loaded::Scene(scene) => {
            scene.spawn(&mut world);
        }
        Loaded::Gltf(gltf) => {
            let w = width.unwrap_or(RenderSettings::default().width);
            let h = height.unwrap_or(RenderSettings::default().height);
            gltf.spawn(
                &mut world,
                &phong_engine::gltf::SpawnOptions {
                    aspect: w.max(1) as f64 / h.max(1) as f64,
                    ..Default::default()
                },
            );
        }
    }
    {
        let mut s = world.resource_mut::<RenderSettings>();
        if let Some(w) = width {
            s.width = w;
        }
        if let Some(h) = height {
            s.height = h;
        }
        if let Some(m) = msaa {
            if m != 1 && m != 4 {
                bail!("--msaa must be 1 or 4, got {m}");
            }
            s.msaa = m;
        }
        if shading.is_some() {
            s.shading_override = shading;
        }
        if s.width == 0 || s.height == 0 || s.width > 16384 || s.height > 16384 {
            bail!("size {}x{} must be within 1..=16384", s.width, s.height);
        }
    }
    schedule.run(&mut world);
    let settings = *world.resource::<RenderSettings>();
    let size = (settings.width, settings.height);
    let pixels = match &ctx {
        Some(ctx) => {
            let target = OffscreenTarget::new(ctx, size, wgpu::TextureFormat::Rgba8UnormSrgb);
            world
                .resource_mut::<Renderer>()
                .render(&target.view, target.format, size)?;
            eprintln!("rendered on {}", ctx.describe());
            target.read_bytes(ctx)?
        }
        None => {
            let img = phong_engine::reference::render_reference(&mut world, size.0, size.1)?;
            if let Some(mask_path) = mask {
                save(mask_path, size, img.mask_rgba8())?;
            }
            eprintln!("rendered with the f64 CPU reference");
            img.to_srgb8()
        }
    };
    save(out, size, pixels)?;
    println!("wrote {}", out.display());
    Ok(())
}

/// Writes a PNG atomically (temporary file, then rename).
fn save(path: &Path, size: (u32, u32), rgba8: Vec<u8>) -> Result<()> {
    let img = image::RgbaImage::from_raw(size.0, size.1, rgba8).context("pixel buffer size")?;
    let tmp = path.with_extension("png.tmp");
    img.save_with_format(&tmp, image::ImageFormat::Png)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

fn compare(a: &Path, b: &Path) -> Result<()> {
    let load = |p: &Path| -> Result<image::RgbaImage> {
        Ok(image::open(p)
            .with_context(|| format!("reading {}", p.display()))?
            .to_rgba8())
    };
    let d = phong_engine::compare::compare_images(&load(a)?, &load(b)?)?;
    println!("mean abs error: {:.4} / 255", d.mean_abs);
    println!("max abs error:  {} / 255", d.max_abs);
    println!("PSNR:           {:.2} dB", d.psnr);
    println!("FLIP mean:      {:.5}", d.flip_mean);
    Ok(())
}
