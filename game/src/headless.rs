//! The demo without a window: the scripted walk rendered to numbered PNG
//! frames (`phong --headless`), an input script replayed as the window
//! would (`--headless --input-script`), and the offscreen capture a window
//! without a copyable surface uses for its screenshots.
//!
//! Data comes from the [`Demo`] (its World after an `update`); frames go
//! through an offscreen target of the host's device to PNG files, each
//! written to a temporary name and renamed, so a file that exists is whole.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use phong_engine::gpu::{GpuContext, OffscreenTarget};

use crate::controls::{Action, SCRIPT_FRAME_SECONDS, Script};
use crate::demo::{Autopilot, BakeStatus, Demo};
use crate::walk::{Player, WalkInput};

/// Simulation step of the scripted walk, seconds.
pub const WALK_STEP: f64 = 1.0 / 60.0;
/// How fast the scripted walk turns, radians per second.
const TURN: f64 = 2.5;
/// Longest scripted walk, seconds (a level whose path is blocked ends it).
const MAX_WALK_SECONDS: f64 = 120.0;

/// Options of `phong --headless`.
#[derive(Clone, Debug)]
pub struct HeadlessOptions {
    /// The scene file.
    pub scene: PathBuf,
    /// The lightmap cache directory.
    pub cache: PathBuf,
    /// Frames to write.
    pub frames: u32,
    /// Output directory.
    pub out: PathBuf,
    /// Frame size, pixels.
    pub size: (u32, u32),
}

/// The scripted walk from the player's start: the player and the time at
/// every simulation step, until the last waypoint.
pub fn scripted_walk(demo: &Demo) -> Vec<(Player, f64)> {
    let mut player = demo.player;
    let mut pilot = Autopilot::new(&demo.level().walk);
    let mut out = vec![(player, 0.0)];
    let mut t = 0.0;
    while !pilot.done() && t < MAX_WALK_SECONDS {
        let input = pilot.input(&mut player, WALK_STEP, TURN);
        player.step(&input, WALK_STEP, &demo.walls, &demo.body, &demo.walk);
        t += WALK_STEP;
        out.push((player, t));
    }
    out
}

/// Writes an RGBA8 image as a PNG, atomically.
pub fn save_png(path: &Path, size: (u32, u32), rgba8: Vec<u8>) -> Result<()> {
    let img = image::RgbaImage::from_raw(size.0, size.1, rgba8).context("pixel buffer size")?;
    let tmp = path.with_extension("png.tmp");
    img.save_with_format(&tmp, image::ImageFormat::Png)
        .with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

/// Renders the demo's current state at `size` offscreen and writes it to
/// `path` (a screenshot: the same World, camera and lights as the window's
/// frame).
pub fn capture(ctx: &GpuContext, demo: &mut Demo, size: (u32, u32), path: &Path) -> Result<()> {
    let rgba8 = render_rgba8(ctx, demo, size)?;
    save_png(path, size, rgba8)
}

/// The demo's current state rendered offscreen at `size`, RGBA8 sRGB.
pub fn render_rgba8(ctx: &GpuContext, demo: &mut Demo, size: (u32, u32)) -> Result<Vec<u8>> {
    let format = wgpu::TextureFormat::Rgba8UnormSrgb;
    let target = OffscreenTarget::new(ctx, size, format);
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    demo.update(&WalkInput::default(), 0.0);
    demo.record(&mut encoder, &target.view, format, size)?;
    ctx.queue.submit([encoder.finish()]);
    Ok(target.read_bytes(ctx)?)
}

/// `phong --headless`: the scripted walk, `frames` frames spread evenly
/// over it, written as `DIR/frame-0000.png`, ...
pub fn run(options: &HeadlessOptions) -> Result<Vec<PathBuf>> {
    if options.frames == 0 {
        bail!("--frames must be at least 1");
    }
    let (ctx, mut demo) = start(options)?;
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("creating {}", options.out.display()))?;
    let walk = scripted_walk(&demo);
    let mut written = Vec::new();
    for k in 0..options.frames {
        let i = if options.frames == 1 {
            0
        } else {
            (k as usize * (walk.len() - 1)) / (options.frames as usize - 1)
        };
        let (player, seconds) = walk[i];
        demo.pose(player, seconds);
        let path = options.out.join(format!("frame-{k:04}.png"));
        capture(&ctx, &mut demo, options.size, &path)?;
        written.push(path);
    }
    Ok(written)
}

/// `phong --headless --input-script`: the script replayed frame by frame as
/// the window replays it (same fixed frame time, same order of toggles and
/// updates); each screenshot press writes `DIR/screenshot-001.png`, ...
pub fn run_script(options: &HeadlessOptions, mut script: Script) -> Result<Vec<PathBuf>> {
    let (ctx, mut demo) = start(options)?;
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("creating {}", options.out.display()))?;
    let mut written = Vec::new();
    for frame in 0..=script.last_frame() {
        let (input, presses) = script.frame(frame);
        let mut shot = false;
        let mut quit = false;
        for a in presses {
            match a {
                Action::Screenshot => shot = true,
                Action::Quit => quit = true,
                a => {
                    a.apply(&mut demo);
                    eprintln!("{a:?}: {}", demo.toggles());
                }
            }
        }
        demo.update(&input, SCRIPT_FRAME_SECONDS);
        if shot {
            let path = options
                .out
                .join(format!("screenshot-{:03}.png", written.len() + 1));
            capture(&ctx, &mut demo, options.size, &path)?;
            // What the HUD's shading line shows in this frame.
            eprintln!(
                "{}: {}",
                path.display(),
                crate::hud::shading_line(demo.method(), demo.auto_choice())
            );
            written.push(path);
        }
        if quit {
            break;
        }
    }
    Ok(written)
}

/// A headless device and the demo on it, its bake finished.
fn start(options: &HeadlessOptions) -> Result<(GpuContext, Demo)> {
    let ctx = GpuContext::headless()?;
    eprintln!("headless on {}", ctx.describe());
    let format = wgpu::TextureFormat::Rgba8UnormSrgb;
    let mut demo = Demo::new(&ctx, format, &options.scene, &options.cache, options.size)?;
    if let BakeStatus::Baking { .. } = demo.bake_status() {
        eprintln!("baking the lightmaps (cached for the next run)...");
        demo.finish_bake();
    }
    match demo.bake_status() {
        BakeStatus::Ready { from_cache } => eprintln!(
            "lightmaps: {}",
            if from_cache {
                "from the cache"
            } else {
                "baked"
            }
        ),
        BakeStatus::Failed => eprintln!("lightmaps: the bake failed; every light live"),
        _ => {}
    }
    Ok((ctx, demo))
}
