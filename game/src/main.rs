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

use std::io::IsTerminal;
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use bevy_ecs::query::With;
use bevy_ecs::schedule::Schedule;
use bevy_ecs::system::RunSystemOnce;
use bevy_ecs::world::World;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use phong_engine::bake::BakeSettings;
use phong_engine::bake::baker::BakeError;
use phong_engine::bake::cache::BakeCache;
use phong_engine::bake::world::BakeReport;
use phong_engine::components::{RenderSettings, SceneSettings, Shading, StaticGeometry};
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};
use phong_engine::lightmap::Lightmaps;
use phong_game::cli::{Cli, Command, DemoArgs, Guard, LightmapArgs, Method};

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
    shading: Option<Method>,
    /// Exposure override.
    exposure: Option<f32>,
    /// Frames to render (1: a single frame, no timing report).
    frames: u32,
    /// The uniform-inlining guard setting.
    inlining_guard: Guard,
    /// glTF file access.
    gltf: phong_engine::gltf::GltfLoadOptions,
}

fn is_gltf(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"))
}

fn render(
    scene_path: &Path,
    out: &Path,
    options: RenderOptions,
    reference: bool,
    mask: Option<&Path>,
    lightmaps: Option<&LightmapArgs>,
) -> Result<()> {
    let RenderOptions {
        width,
        height,
        msaa,
        shading,
        exposure,
        frames,
        inlining_guard,
        gltf,
    } = options;
    // A .gltf/.glb file is rendered directly, as a viewer would: its first
    // camera (or one framing the scene) and its lights (or the default rig).
    let is_gltf = is_gltf(scene_path);
    enum Loaded {
        Scene(Box<phong_engine::scene::LoadedScene>),
        Gltf(Box<phong_engine::gltf::GltfScene>),
    }
    let loaded = if is_gltf {
        Loaded::Gltf(Box::new(phong_engine::gltf::load_gltf_with(
            scene_path, &gltf,
        )?))
    } else {
        Loaded::Scene(Box::new(phong_engine::scene::load_scene_with(
            scene_path, &gltf,
        )?))
    };
    let mut world = World::new();
    let mut schedule = Schedule::default();
    let ctx = if reference {
        None
    } else {
        Some(GpuContext::headless()?)
    };
    phong_engine::plugin::install_gpu_or_cpu(
        &mut world,
        &mut schedule,
        ctx.as_ref(),
        wgpu::TextureFormat::Rgba8UnormSrgb,
    )?;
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
            if let (Some(e), Some(a)) = (gltf.viewer_exposure(), gltf.viewer_ambient()) {
                let mut settings = world.resource_mut::<SceneSettings>();
                settings.ambient = glam::Vec3::splat(a);
                if exposure.is_none() {
                    settings.exposure = e;
                    eprintln!(
                        "exposure: {e:.3e}, ambient {a:.3e} for the file's own lights (rules in docs/gltf.md; --exposure overrides)"
                    );
                }
            }
        }
    }
    if let Some(e) = exposure {
        world.resource_mut::<SceneSettings>().exposure = e;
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
        if let Some(m) = shading {
            s.shading_override = m.fixed();
        }
        if s.width == 0 || s.height == 0 || s.width > 16384 || s.height > 16384 {
            bail!("size {}x{} must be within 1..=16384", s.width, s.height);
        }
    }
    if shading == Some(Method::Auto) {
        automatic_everywhere(&mut world);
    }
    if ctx.is_some() && inlining_guard != Guard::Auto {
        world
            .resource_mut::<Renderer>()
            .update_settings(|s| s.inlining_guard = inlining_guard == Guard::On);
    }
    // Static lighting: loaded from the cache, or baked now.
    if let Loaded::Scene(scene) = &loaded
        && has_static_geometry(&mut world)
    {
        match lightmaps {
            Some(args) => {
                propagate(&mut world)?;
                let settings = bake_settings(&scene.bake, args);
                let cache = BakeCache::new(&args.cache);
                let report = bake_lightmaps(&mut world, &settings, &cache)?;
                println!("{}", one_line(&report));
            }
            None if reference => {
                eprintln!("lightmaps: not used by the reference (every light per fragment)")
            }
            None => eprintln!("lightmaps: off (--no-lightmaps): every light per fragment"),
        }
    }
    schedule.run(&mut world);
    let settings = *world.resource::<RenderSettings>();
    let size = (settings.width, settings.height);
    let pixels = match &ctx {
        Some(ctx) => {
            let target = OffscreenTarget::new(ctx, size, wgpu::TextureFormat::Rgba8UnormSrgb);
            if frames > 1 {
                render_frames(&mut world, &mut schedule, ctx, &target, frames)?;
            } else {
                world
                    .resource_mut::<Renderer>()
                    .render(&target.view, target.format, size)?;
            }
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
    print_auto_choices(&mut world);
    println!("wrote {}", out.display());
    Ok(())
}

/// `--shading auto`: the automatic choice for every object (the scene's
/// settings when it has them): the objects' own methods are dropped, as
/// any other `--shading` overrides them.
fn automatic_everywhere(world: &mut World) {
    use phong_engine::auto_shading::{AutoShaded, AutoShading};
    if !world.contains_resource::<AutoShading>() {
        world.insert_resource(AutoShading::default());
    }
    let own: Vec<_> = world
        .query_filtered::<bevy_ecs::entity::Entity, (With<Shading>, bevy_ecs::query::Without<AutoShaded>)>()
        .iter(world)
        .collect();
    for e in own {
        world.entity_mut(e).remove::<Shading>();
    }
}

/// What the automatic choice picked, when it ran: one line per object and
/// the share of the objects' pixels on each method.
fn print_auto_choices(world: &mut World) {
    use phong_engine::auto_shading::{AutoShaded, AutoShading, ChoiceSummary};
    let budget = world
        .get_resource::<AutoShading>()
        .map_or("per object".to_string(), |a| {
            format!("{} codes", a.max_error_codes)
        });
    let mut rows: Vec<(String, AutoShaded)> = world
        .query::<(&AutoShaded, Option<&bevy_ecs::name::Name>)>()
        .iter(world)
        .map(|(a, n)| (n.map_or_else(|| "(unnamed)".into(), |n| n.to_string()), *a))
        .collect();
    if rows.is_empty() && !world.contains_resource::<AutoShading>() {
        return;
    }
    rows.sort_by(|a, b| a.0.cmp(&b.0));
    let summary = ChoiceSummary::of(rows.iter().map(|(_, a)| a));
    println!(
        "shading: automatic (budget {budget}): {} objects Gouraud, {} Phong; {:.1}% of their pixels Gouraud, {:.1}% Phong (bounding spheres in the view)",
        summary.gouraud_objects,
        summary.phong_objects,
        100.0 * summary.gouraud_share(),
        if rows.is_empty() {
            0.0
        } else {
            100.0 * (1.0 - summary.gouraud_share())
        },
    );
    for (name, a) in rows {
        println!(
            "  {name}: {:?} (predicted Gouraud error {:.2} codes, {:.0} pixels, {} vertices)",
            a.method, a.gouraud_error_codes, a.pixels, a.vertices
        );
    }
}

/// `render --frames N`: N frames as a host's loop runs them (schedule, render,
/// wait for the queue), the camera still; prints the median frame time and
/// the peak resident memory. The first frame (pipelines built, everything
/// uploaded) is reported apart from the median.
fn render_frames(
    world: &mut World,
    schedule: &mut Schedule,
    ctx: &GpuContext,
    target: &OffscreenTarget,
    frames: u32,
) -> Result<()> {
    let mut times = Vec::with_capacity(frames as usize);
    let start_memory = phong_tools::memory::resident();
    for k in 0..frames {
        let start = Instant::now();
        if k > 0 {
            schedule.run(world);
        }
        world
            .resource_mut::<Renderer>()
            .render(&target.view, target.format, target.size)?;
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| anyhow!("waiting for the GPU: {e}"))?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
    }
    let first = times[0];
    let mut rest = times[1..].to_vec();
    rest.sort_by(f64::total_cmp);
    let median = rest[rest.len() / 2];
    println!(
        "frames: {frames} at {}x{}: median {median:.2} ms (fastest {:.2}, slowest {:.2}; first frame {first:.2} ms)",
        target.size.0,
        target.size.1,
        rest[0],
        rest[rest.len() - 1],
    );
    match (start_memory, phong_tools::memory::resident()) {
        (Some(before), Some(after)) => println!(
            "memory: peak resident {:.1} MiB; resident {:.1} MiB before the first frame, {:.1} MiB after frame {frames}",
            phong_tools::memory::mib(after.peak),
            phong_tools::memory::mib(before.current),
            phong_tools::memory::mib(after.current),
        ),
        _ => println!("memory: not reported on this platform"),
    }
    let guard = world.resource::<Renderer>().settings().inlining_guard;
    println!(
        "uniform-inlining guard: {}",
        if guard { "on" } else { "off" }
    );
    if let Some(issue) = ctx.driver_issue() {
        println!("warning: the driver has a known problem: {issue}");
    }
    Ok(())
}

fn has_static_geometry(world: &mut World) -> bool {
    let mut q = world.query_filtered::<(), With<StaticGeometry>>();
    q.iter(world).next().is_some()
}

/// World transforms, as the engine's schedule would compute them (the bake
/// reads `GlobalTransform`).
fn propagate(world: &mut World) -> Result<()> {
    world
        .run_system_once(phong_engine::transform::propagate_transforms)
        .map_err(|e| anyhow!("propagating transforms: {e}"))
}

/// The scene's bake settings with the command line's overrides.
fn bake_settings(scene: &BakeSettings, args: &LightmapArgs) -> BakeSettings {
    BakeSettings {
        texels_per_metre: args.density.unwrap_or(scene.texels_per_metre),
        ..scene.clone()
    }
}

/// Set by Ctrl-C while a bake runs; the baker polls it.
static CANCEL: AtomicBool = AtomicBool::new(false);
/// Whether a bake is running (Ctrl-C cancels it; otherwise it quits).
static BAKING: AtomicBool = AtomicBool::new(false);

fn install_ctrl_c() -> Result<()> {
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    let mut result = Ok(());
    INSTALLED.call_once(|| {
        result = ctrlc::set_handler(|| {
            if BAKING.load(Ordering::SeqCst) && !CANCEL.swap(true, Ordering::SeqCst) {
                eprintln!("\nCtrl-C: cancelling the bake (press again to quit at once)");
            } else {
                std::process::exit(EXIT_CANCELLED as i32);
            }
        });
    });
    result.context("installing the Ctrl-C handler")
}

/// Bake progress: an indicatif bar when stderr is a terminal, else a line
/// every 10%.
struct BakeProgress {
    bar: Option<ProgressBar>,
    started: Instant,
    /// Highest `done` seen (workers report out of order).
    done: AtomicU64,
    /// The next tenth to report as a line.
    next_tenth: AtomicU64,
}

impl BakeProgress {
    fn new() -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::new(0);
            let style = ProgressStyle::with_template(
                "baking {wide_bar} {human_pos}/{human_len} texels, {per_sec:0} texels/s, ETA {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            bar
        });
        Self {
            bar,
            started: Instant::now(),
            done: AtomicU64::new(0),
            next_tenth: AtomicU64::new(1),
        }
    }

    fn update(&self, done: u64, total: u64) {
        let done = self.done.fetch_max(done, Ordering::Relaxed).max(done);
        if let Some(bar) = &self.bar {
            if bar.length() != Some(total) {
                bar.set_length(total);
            }
            bar.set_position(done);
            return;
        }
        if total == 0 {
            return;
        }
        let tenth = done * 10 / total;
        let mut next = self.next_tenth.load(Ordering::Relaxed);
        while tenth >= next {
            match self.next_tenth.compare_exchange(
                next,
                tenth + 1,
                Ordering::Relaxed,
                Ordering::Relaxed,
            ) {
                Ok(_) => {
                    let secs = self.started.elapsed().as_secs_f64();
                    let eta = secs * total.saturating_sub(done) as f64 / done.max(1) as f64;
                    eprintln!(
                        "baking: {:3}% ({done}/{total} texels, {secs:.1} s, ETA {eta:.1} s)",
                        tenth.min(10) * 10
                    );
                    break;
                }
                Err(n) => next = n,
            }
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// Loads the World's lightmaps from `cache` or bakes them (with progress;
/// Ctrl-C cancels), and applies them.
fn bake_lightmaps(
    world: &mut World,
    settings: &BakeSettings,
    cache: &BakeCache,
) -> Result<BakeReport> {
    install_ctrl_c()?;
    CANCEL.store(false, Ordering::SeqCst);
    BAKING.store(true, Ordering::SeqCst);
    let progress = BakeProgress::new();
    let result = phong_engine::bake::world::bake_world(
        world,
        settings,
        Some(cache),
        &|done, total| progress.update(done, total),
        &CANCEL,
    );
    BAKING.store(false, Ordering::SeqCst);
    progress.finish();
    match result {
        Err(BakeError::Cancelled) => Err(Cancelled.into()),
        r => r.context("baking lightmaps"),
    }
}

fn short_key(report: &BakeReport) -> String {
    report.key.hex()[..16].to_string()
}

fn cache_path(report: &BakeReport) -> String {
    report
        .path
        .as_ref()
        .map_or_else(|| "(none)".into(), |p| p.display().to_string())
}

/// What `render` says about its lightmaps.
fn one_line(report: &BakeReport) -> String {
    let s = &report.stats;
    if report.from_cache {
        format!(
            "lightmaps: cache hit (key {}), no bake: {}",
            short_key(report),
            cache_path(report)
        )
    } else {
        format!(
            "lightmaps: baked {} texels in {:.2} s (key {}), cached in {}",
            s.texels,
            s.seconds,
            short_key(report),
            cache_path(report)
        )
    }
}

fn mib(bytes: u64) -> String {
    if bytes >= 1 << 20 {
        format!("{:.1} MiB", bytes as f64 / (1u64 << 20) as f64)
    } else {
        format!("{:.1} KiB", bytes as f64 / 1024.0)
    }
}

fn bake(
    scene_path: &Path,
    args: &LightmapArgs,
    force: bool,
    gltf: &phong_engine::gltf::GltfLoadOptions,
) -> Result<()> {
    if is_gltf(scene_path) {
        bail!(
            "{}: `bake` takes a scene file (.ron): reference the glTF file from a scene with \
             `gltf: [(path: \"...\", static: true)]` (docs/scene-format.md)",
            scene_path.display()
        );
    }
    let scene = phong_engine::scene::load_scene_with(scene_path, gltf)?;
    let mut world = World::new();
    scene.spawn(&mut world);
    if !has_static_geometry(&mut world) {
        bail!(
            "{}: no static geometry to bake: mark objects or glTF entries `static: true` \
             (docs/scene-format.md)",
            scene_path.display()
        );
    }
    propagate(&mut world)?;
    let settings = bake_settings(&scene.bake, args);
    let cache = BakeCache::new(&args.cache);
    if force {
        let key = phong_engine::bake::world::collect(&mut world, &settings)
            .scene
            .key;
        let path = cache.path_for(&key);
        match std::fs::remove_file(&path) {
            Ok(()) => println!("--force: removed {}", path.display()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e).with_context(|| format!("removing {}", path.display())),
        }
    }
    let report = bake_lightmaps(&mut world, &settings, &cache)?;
    let s = &report.stats;
    if report.from_cache {
        println!(
            "cache hit: {} loaded without baking (numbers below are the stored bake's)",
            scene_path.display()
        );
    } else {
        println!("baked {}", scene_path.display());
    }
    println!("key:          {}...", short_key(&report));
    let lm = world.resource::<Lightmaps>();
    let atlases: Vec<String> = lm
        .output
        .atlases
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let occupancy = s.occupancy.get(i).copied().unwrap_or(0.0);
            format!(
                "{}x{} ({:.1}% occupied)",
                a.size[0],
                a.size[1],
                occupancy * 100.0
            )
        })
        .collect();
    println!(
        "atlases:      {}: {}",
        atlases.len(),
        if atlases.is_empty() {
            "none".into()
        } else {
            atlases.join(", ")
        }
    );
    println!(
        "objects:      {} lightmapped{}",
        report.applied.lightmapped,
        if report.applied.unmatched > 0 {
            format!(
                ", {} bake instances matched no object",
                report.applied.unmatched
            )
        } else {
            String::new()
        }
    );
    println!("texels:       {}", s.texels);
    println!("shadow rays:  {}", s.shadow_rays);
    println!("triangles:    {} (shadow BVH)", s.triangles);
    println!(
        "time:         {:.3} s (texel pass {:.3} s)",
        s.seconds, s.trace_seconds
    );
    let per_sec = |n: u64| {
        if s.trace_seconds > 0.0 {
            format!("{:.2}", n as f64 / s.trace_seconds / 1e6)
        } else {
            "-".into()
        }
    };
    println!(
        "throughput:   {} M shadow rays/s, {} M texels/s (texel pass)",
        per_sec(s.shadow_rays),
        per_sec(s.texels)
    );
    let memory = lm.memory_per_layer();
    let total: u64 = memory.iter().map(|(_, b)| b).sum();
    let parts: Vec<String> = memory
        .iter()
        .map(|(name, bytes)| format!("{name} {}", mib(*bytes)))
        .collect();
    println!("memory:       {} (total {})", parts.join(", "), mib(total));
    println!("cache file:   {}", cache_path(&report));
    Ok(())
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
