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
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use bevy_ecs::entity::Entity;
use bevy_ecs::query::With;
use bevy_ecs::schedule::Schedule;
use bevy_ecs::world::World;
use clap::{Parser, Subcommand};
use glam::{DVec3, Vec3};
use phong_engine::bake::BakeSettings;
use phong_engine::components::{
    BakeMode, Camera, Light, Mobility, RenderSettings, StaticGeometry, Transform,
};
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};
use phong_engine::lightmap::Lightmaps;
use serde_json::{Value, json};

mod charts;
mod demo;
mod fill;
mod objects;
mod script;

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

#[derive(clap::Args, Clone)]
struct FrameArgs {
    /// Frame width.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Frame height.
    #[arg(long, default_value_t = 360)]
    height: u32,
    /// Timed frames along the camera path (after 3 warm-up frames).
    #[arg(long, default_value_t = 40)]
    frames: usize,
}

#[derive(clap::Args, Clone)]
struct DensityArgs {
    /// Texel densities to bake, texels per metre.
    #[arg(long, value_delimiter = ',', default_value = "2,4,8,12,16,24,32")]
    densities: Vec<f64>,
    /// Chart output [default: target/bench/lightmap-density.png].
    #[arg(long)]
    chart: Option<PathBuf>,
}

#[derive(clap::Args, Clone)]
struct SoakArgs {
    /// Frame width.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Frame height.
    #[arg(long, default_value_t = 360)]
    height: u32,
    /// Frames to run.
    #[arg(long, default_value_t = 10_000)]
    frames: usize,
    /// Frames per sample (median frame time and resident memory at its end).
    #[arg(long, default_value_t = 100)]
    every: usize,
    /// JSON report [default: target/bench/soak.json].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Chart output [default: target/bench/soak.png].
    #[arg(long)]
    chart: Option<PathBuf>,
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
        Cmd::Objects(args) => {
            if args.one.is_some() {
                // One count, for the parent run: its JSON on stdout.
                println!("{}", objects::run(&ctx, &args)?);
            } else {
                let r = json!({"machine": machine, "objects": objects::run(&ctx, &args)?});
                write_report(
                    &r,
                    &args
                        .out
                        .clone()
                        .unwrap_or_else(|| default_out("objects.json")),
                )?;
            }
        }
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
        Cmd::Soak(args) => {
            let r = json!({
                "machine": machine,
                "scene": scene.display().to_string(),
                "soak": bench_soak(&ctx, &scene, &args)?,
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
        }
        Cmd::All {
            runs,
            frames,
            density,
            out,
        } => {
            let report = json!({
                "machine": machine,
                "scene": scene.display().to_string(),
                "bake": bench_bake(&scene, runs)?,
                "frames": bench_frames(&ctx, &scene, &frames)?,
                "density": bench_density(&ctx, &scene, &density)?,
            });
            write_report(
                &report,
                &out.unwrap_or_else(|| default_out("lightmaps.json")),
            )?;
        }
    }
    Ok(())
}

/// The adapter and the CPU, for every report.
/// Where a report goes without `--out`: under the workspace's `target/bench/`
/// (never over a tracked file in `docs/`: a published report is refreshed
/// by naming it).
fn default_out(name: &str) -> PathBuf {
    phong_game::repository_root()
        .join("target/bench")
        .join(name)
}

/// Writes a JSON report atomically to `out` (its folder made) and prints it.
fn write_report(report: &Value, out: &Path) -> Result<()> {
    let text = serde_json::to_string_pretty(report)?;
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    phong_engine::files::write_atomic(out, text.as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    println!("{text}");
    eprintln!("wrote {}", out.display());
    Ok(())
}

fn machine(ctx: &GpuContext) -> Value {
    let info = &ctx.adapter_info;
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let days = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() / 86_400) as i64;
    json!({
        "date": charts::civil_date(days),
        "adapter": info.name,
        "driver": format!("{} {}", info.driver, info.driver_info),
        "device_type": format!("{:?}", info.device_type),
        "backend": format!("{:?}", info.backend),
        "cpu": cpu,
        "threads": threads,
        "summary": format!("adapter {} ({} {}), {cpu}, {threads} threads", info.name, info.driver, info.driver_info),
    })
}

/// The scene spawned into a fresh World at `size` (MSAA off), the engine
/// installed (the renderer with `ctx`); the schedule has not run yet.
pub(crate) fn open(
    scene: &Path,
    ctx: Option<&GpuContext>,
    size: (u32, u32),
) -> Result<(World, Schedule, phong_engine::scene::LoadedScene)> {
    let loaded = phong_engine::scene::load_scene(scene)?;
    let mut world = World::new();
    let mut schedule = Schedule::default();
    phong_engine::plugin::install_gpu_or_cpu(
        &mut world,
        &mut schedule,
        ctx,
        wgpu::TextureFormat::Rgba8UnormSrgb,
    )?;
    loaded.spawn(&mut world);
    {
        let mut s = world.resource_mut::<RenderSettings>();
        (s.width, s.height) = size;
        s.msaa = 1;
    }
    Ok((world, schedule, loaded))
}

/// An error naming the scene when it has nothing to bake.
pub(crate) fn require_static_geometry(world: &mut World, scene: &Path) -> Result<()> {
    let statics = world
        .query_filtered::<Entity, With<StaticGeometry>>()
        .iter(world)
        .count();
    if statics == 0 {
        bail!(
            "{}: no static geometry to bake (mark objects or glTF entries `static: true`)",
            scene.display()
        );
    }
    Ok(())
}

/// [`open`] for a bake: the scene must have static geometry; the schedule
/// has run once.
fn load(
    scene: &Path,
    ctx: Option<&GpuContext>,
    size: (u32, u32),
) -> Result<(World, Schedule, phong_engine::scene::LoadedScene)> {
    let (mut world, mut schedule, loaded) = open(scene, ctx, size)?;
    require_static_geometry(&mut world, scene)?;
    schedule.run(&mut world);
    Ok((world, schedule, loaded))
}

fn bake_settings(loaded: &phong_engine::scene::LoadedScene) -> BakeSettings {
    loaded.bake.clone()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn bench_bake(scene: &Path, runs: usize) -> Result<Value> {
    let mut totals = Vec::new();
    let mut passes = Vec::new();
    let mut bakes = Vec::new();
    let mut last = None;
    for run in 0..runs.max(1) {
        let (mut world, _, loaded) = load(scene, None, (64, 64))?;
        let settings = bake_settings(&loaded);
        let start = Instant::now();
        let report = phong_engine::bake::world::bake_world(
            &mut world,
            &settings,
            None,
            &|_, _| {},
            &AtomicBool::new(false),
        )?;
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

/// The camera path: along the corridor's centreline at eye height, looking
/// ahead, `frames` evenly spaced stops.
fn camera_at(t: f64) -> Transform {
    let line = phong_corridor::CENTRELINE;
    let seg: Vec<f64> = line
        .windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .collect();
    let total: f64 = seg.iter().sum();
    // Stay 1 m inside both ends.
    let mut s = 1.0 + t * (total - 2.0);
    let mut k = 0;
    while k + 1 < seg.len() && s > seg[k] {
        s -= seg[k];
        k += 1;
    }
    let (a, b) = (line[k], line[k + 1]);
    let f = (s / seg[k]).clamp(0.0, 1.0);
    let p = DVec3::new(a[0] + (b[0] - a[0]) * f, 1.6, a[1] + (b[1] - a[1]) * f);
    let dir = DVec3::new(b[0] - a[0], -0.15 * seg[k], b[1] - a[1]).normalize();
    Transform::from_translation(p).looking_at(p + dir, DVec3::Y)
}

struct Frames {
    world: World,
    schedule: Schedule,
    target: OffscreenTarget,
    camera: Entity,
}

impl Frames {
    fn new(ctx: &GpuContext, scene: &Path, args: &FrameArgs) -> Result<(Self, BakeSettings)> {
        let size = (args.width, args.height);
        let (mut world, schedule, loaded) = load(scene, Some(ctx), size)?;
        // Our own camera on the path; every other camera inactive.
        for mut c in world.query::<&mut Camera>().iter_mut(&mut world) {
            c.active = false;
        }
        let camera = world
            .spawn((
                Camera::perspective(60f64.to_radians(), 0.05, 200.0),
                camera_at(0.0),
            ))
            .id();
        let target = OffscreenTarget::new(ctx, size, wgpu::TextureFormat::Rgba8UnormSrgb);
        Ok((
            Self {
                world,
                schedule,
                target,
                camera,
            },
            bake_settings(&loaded),
        ))
    }

    fn frame(&mut self, ctx: &GpuContext, t: f64) -> Result<f64> {
        *self
            .world
            .get_mut::<Transform>(self.camera)
            .expect("camera") = camera_at(t);
        host_frame(ctx, &mut self.world, &mut self.schedule, &self.target)
    }

    /// A frame in which nothing moves (the camera is left alone).
    fn frame_idle(&mut self, ctx: &GpuContext) -> Result<f64> {
        host_frame(ctx, &mut self.world, &mut self.schedule, &self.target)
    }

    fn warm_up(&mut self, ctx: &GpuContext) -> Result<()> {
        for k in 0..3 {
            self.frame(ctx, k as f64 * 0.01)?;
        }
        Ok(())
    }
}

/// One host frame, timed: the schedule, the engine's pass recorded and
/// submitted into `target`, the wait for the queue. Seconds.
fn host_frame(
    ctx: &GpuContext,
    world: &mut World,
    schedule: &mut Schedule,
    target: &OffscreenTarget,
) -> Result<f64> {
    let start = Instant::now();
    schedule.run(world);
    world
        .resource_mut::<Renderer>()
        .render(&target.view, target.format, target.size)?;
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| anyhow::anyhow!("device poll: {e}"))?;
    Ok(start.elapsed().as_secs_f64())
}

/// Median and mean of a list of seconds, in milliseconds.
fn stats_ms(times: &mut [f64]) -> Value {
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    json!({"median": median(times) * 1e3, "mean": mean * 1e3})
}

fn bench_frames(ctx: &GpuContext, scene: &Path, args: &FrameArgs) -> Result<Value> {
    let cancel = AtomicBool::new(false);
    // 1. Static lights baked, dynamic lights per fragment.
    let (mut baked, settings) = Frames::new(ctx, scene, args)?;
    phong_engine::bake::world::bake_world(&mut baked.world, &settings, None, &|_, _| {}, &cancel)?;
    let count = |w: &mut World, stat: bool| {
        w.query::<&Light>()
            .iter(w)
            .filter(|l| l.enabled && matches!(l.mobility, Mobility::Static { .. }) == stat)
            .count()
    };
    let statics = count(&mut baked.world, true);
    let dynamics = count(&mut baked.world, false);
    // 2. The same lights, all per fragment (no bake applied).
    let (all, _) = Frames::new(ctx, scene, args)?;
    // 3. Only the dynamic lights, no lightmaps.
    let (mut dynamic, _) = Frames::new(ctx, scene, args)?;
    let static_lights: Vec<Entity> = dynamic
        .world
        .query::<(Entity, &Light)>()
        .iter(&dynamic.world)
        .filter(|(_, l)| matches!(l.mobility, Mobility::Static { .. }))
        .map(|(e, _)| e)
        .collect();
    for e in static_lights {
        dynamic.world.despawn(e);
    }
    // 4. Baked, with the Mixed lamps baked as Baked (no per-fragment
    // specular): the cost of the lightmap path itself.
    let (mut all_baked, _) = Frames::new(ctx, scene, args)?;
    for mut l in all_baked
        .world
        .query::<&mut Light>()
        .iter_mut(&mut all_baked.world)
    {
        if let Mobility::Static { mode, .. } = &mut l.mobility {
            *mode = BakeMode::Baked;
        }
    }
    all_baked.schedule.run(&mut all_baked.world);
    phong_engine::bake::world::bake_world(
        &mut all_baked.world,
        &settings,
        None,
        &|_, _| {},
        &cancel,
    )?;
    // A baked configuration with one renderer setting changed.
    let baked_with = |configure: &dyn Fn(&mut Renderer)| -> Result<Frames> {
        let (mut f, _) = Frames::new(ctx, scene, args)?;
        phong_engine::bake::world::bake_world(&mut f.world, &settings, None, &|_, _| {}, &cancel)?;
        configure(&mut f.world.resource_mut::<Renderer>());
        Ok(f)
    };
    // 5. The opaque draws in entity order (what the renderer did before
    // sorting them by pipeline and front to back).
    let unsorted = baked_with(&|r| {
        r.update_settings(|s| s.opaque_order = phong_engine::gpu::OpaqueOrder::Entity)
    })?;
    // 6. Per-cluster light culling off: every fragment loops over every
    // ranged live light.
    let unculled = baked_with(&|r| {
        r.update_settings(|s| s.light_culling = phong_engine::gpu::LightCulling::Off)
    })?;
    // 7. A loop over every Mixed lamp instead of the default per-texel
    // lookup (the mask's light indices).
    let mixed_loop = baked_with(&|r| {
        r.update_settings(|s| s.mixed_lights = phong_engine::gpu::MixedLights::Loop)
    })?;
    // Interleaved frame by frame along the same path, so drift in the
    // machine's speed hits the configurations alike.
    let mut configs = [
        baked, all, dynamic, all_baked, unsorted, unculled, mixed_loop,
    ];
    for c in configs.iter_mut() {
        c.warm_up(ctx)?;
    }
    let mut times: [Vec<f64>; 7] = Default::default();
    for k in 0..args.frames {
        let t = k as f64 / (args.frames.max(2) - 1) as f64;
        for (c, out) in configs.iter_mut().zip(times.iter_mut()) {
            out.push(c.frame(ctx, t)?);
        }
    }
    let [mut tb, mut ta, mut td, mut tbb, mut tu, mut tc, mut tp] = times;
    let mixed_loop_median = median(&mut tp);
    let unsorted_median = median(&mut tu);
    let unculled_median = median(&mut tc);
    // What a layer weight change costs (a flicker step, a bank switched):
    // the baked configuration at rest mid-corridor, frames alternating
    // between a weight change of one group (the composites redrawn, the
    // light block rewritten) and no change at all.
    let weight_change = {
        use phong_engine::lightmap::{LayerWeight, LightLayers};
        let baked = &mut configs[0];
        baked.frame(ctx, 0.5)?;
        let group = baked
            .world
            .resource::<Lightmaps>()
            .output
            .layers
            .iter()
            .flatten()
            .next()
            .cloned();
        match group {
            None => Value::Null,
            Some(group) => {
                let (mut changed, mut idle, mut block_only) = (Vec::new(), Vec::new(), Vec::new());
                let dynamic_light = baked
                    .world
                    .query::<(Entity, &Light)>()
                    .iter(&baked.world)
                    .find(|(_, l)| l.enabled && l.mobility == Mobility::Dynamic)
                    .map(|(e, _)| e);
                let (composites_before, uploads_before) = {
                    let r = baked.world.resource::<Renderer>();
                    (r.stats().lightmap_composites, r.stats().uploads)
                };
                for k in 0..args.frames {
                    let w = if k % 2 == 0 {
                        LayerWeight::Dimmed(0.5)
                    } else {
                        LayerWeight::On
                    };
                    baked
                        .world
                        .get_resource_or_insert_with(LightLayers::default)
                        .groups
                        .insert(group.clone(), w);
                    changed.push(baked.frame_idle(ctx)?);
                    idle.push(baked.frame_idle(ctx)?);
                    // The same light block rewrite without a composite: a
                    // dynamic light's colour nudged.
                    if let Some(e) = dynamic_light {
                        let mut l = baked.world.get_mut::<Light>(e).expect("light");
                        l.diffuse *= if k % 2 == 0 { 0.999 } else { 1.0 / 0.999 };
                        block_only.push(baked.frame_idle(ctx)?);
                        idle.push(baked.frame_idle(ctx)?);
                    }
                }
                let r = baked.world.resource::<Renderer>();
                let composites = r.stats().lightmap_composites - composites_before;
                let bytes = r.stats().uploads.bytes - uploads_before.bytes;
                let (c, i) = (median(&mut changed), median(&mut idle));
                let b = (!block_only.is_empty()).then(|| median(&mut block_only));
                eprintln!(
                    "layer weight change (group {group}): frame {:.2} ms against {:.2} ms idle: +{:.2} ms ({:.1}% of the idle frame); {} composite passes and {} bytes written over {} changes",
                    c * 1e3,
                    i * 1e3,
                    (c - i) * 1e3,
                    (c - i) / i * 100.0,
                    composites,
                    bytes,
                    args.frames
                );
                if let Some(b) = b {
                    eprintln!(
                        "  of which the composite: +{:.2} ms against a frame rewriting the light block only ({:.2} ms)",
                        (c - b) * 1e3,
                        b * 1e3
                    );
                }
                json!({
                    "group": group,
                    "changed_frame_ms": c * 1e3,
                    "idle_frame_ms": i * 1e3,
                    "cost_ms": (c - i) * 1e3,
                    "light_block_only_frame_ms": b.map(|b| b * 1e3),
                    "composite_passes": composites,
                    "bytes_written": bytes,
                    "changes": args.frames,
                })
            }
        }
    };
    let cluster_stats = configs[0]
        .world
        .resource::<Renderer>()
        .stats()
        .light_clusters;
    if let Some(c) = cluster_stats {
        eprintln!(
            "light clusters (baked, last frame): {} clusters, longest list {}, {} entries, used: {}",
            c.clusters, c.live_max, c.entries, c.used
        );
    }
    let (baked_median, all_median, dyn_median) =
        (median(&mut tb), median(&mut ta), median(&mut td));
    let baked_only_median = median(&mut tbb);
    eprintln!(
        "frames ({}x{}, {} frames): baked {:.2} ms, all per fragment {:.2} ms, dynamic only {:.2} ms, \
         baked with Mixed as Baked {:.2} ms (medians); all/baked {:.2}x, baked/dynamic-only {:.2}x, \
         all/baked-no-mixed {:.2}x, baked-no-mixed/dynamic-only {:.2}x",
        args.width,
        args.height,
        args.frames,
        baked_median * 1e3,
        all_median * 1e3,
        dyn_median * 1e3,
        baked_only_median * 1e3,
        all_median / baked_median,
        baked_median / dyn_median,
        all_median / baked_only_median,
        baked_only_median / dyn_median
    );
    eprintln!(
        "culling: baked frame with culling off {:.2} ms against {:.2} ms with it (Auto): {:.2}x",
        unculled_median * 1e3,
        baked_median * 1e3,
        unculled_median / baked_median
    );
    eprintln!(
        "Mixed lamps: baked frame with the loop over them {:.2} ms against {:.2} ms with the per-texel lookup: {:.2}x",
        mixed_loop_median * 1e3,
        baked_median * 1e3,
        mixed_loop_median / baked_median
    );
    eprintln!(
        "draw order: baked frame with opaque draws in entity order {:.2} ms against {:.2} ms sorted by pipeline and front to back: {:.2}x",
        unsorted_median * 1e3,
        baked_median * 1e3,
        unsorted_median / baked_median
    );
    Ok(json!({
        "width": args.width,
        "height": args.height,
        "frames": args.frames,
        "static_lights": statics,
        "dynamic_lights": dynamics,
        "baked_ms": stats_ms(&mut tb),
        "all_per_fragment_ms": stats_ms(&mut ta),
        "dynamic_only_ms": stats_ms(&mut td),
        "baked_no_mixed_ms": stats_ms(&mut tbb),
        "all_over_baked_no_mixed": all_median / baked_only_median,
        "baked_entity_order_ms": stats_ms(&mut tu),
        "entity_order_over_sorted": unsorted_median / baked_median,
        "baked_unculled_ms": stats_ms(&mut tc),
        "baked_mixed_loop_ms": stats_ms(&mut tp),
        "mixed_loop_over_mixed_loop": mixed_loop_median / baked_median,
        "clusters": cluster_stats.map(|c| json!({
            "clusters": c.clusters,
            "live_max": c.live_max,
            "entries": c.entries,
        })),
        "unculled_over_culled": unculled_median / baked_median,
        "layer_weight_change": weight_change,
        "baked_no_mixed_over_dynamic_only": baked_only_median / dyn_median,
        "all_over_baked": all_median / baked_median,
        "baked_over_dynamic_only": baked_median / dyn_median,
    }))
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
    let report = phong_engine::bake::world::bake_world(
        &mut timed,
        &shadowed,
        None,
        &|_, _| {},
        &AtomicBool::new(false),
    )?;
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
    phong_engine::bake::world::bake_world(
        &mut world,
        &settings,
        None,
        &|_, _| {},
        &AtomicBool::new(false),
    )?;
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

fn bench_density(ctx: &GpuContext, scene: &Path, args: &DensityArgs) -> Result<Value> {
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

/// `soak`: the corridor baked, its `hall_b` lamps flickering (the scene's
/// own pattern) and `hall_a` switching off and on every 2 s, the camera and
/// the flashlight walking the corridor there and back, a fixed 1/60 s per
/// frame; every `every` frames the median frame time and the resident
/// memory are sampled.
fn bench_soak(ctx: &GpuContext, scene: &Path, args: &SoakArgs) -> Result<Value> {
    use bevy_ecs::name::Name;
    use phong_engine::lightmap::{LayerWeight, LightClock, LightLayers};
    if args.frames < 2 * args.every || args.every == 0 {
        bail!("--frames must be at least twice --every (and --every > 0)");
    }
    let frame_args = FrameArgs {
        width: args.width,
        height: args.height,
        frames: args.frames,
    };
    let (mut run, settings) = Frames::new(ctx, scene, &frame_args)?;
    phong_engine::bake::world::bake_world(
        &mut run.world,
        &settings,
        None,
        &|_, _| {},
        &AtomicBool::new(false),
    )?;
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
    Ok(report)
}

/// Resident memory and frame time against the frame number.
fn soak_chart(report: &Value, path: &Path) -> Result<()> {
    use plotters::prelude::*;
    let soak = &report["soak"];
    let samples = soak["samples"].as_array().context("samples")?;
    let series = |key: &str| -> Vec<(f64, f64)> {
        samples
            .iter()
            .map(|p| {
                (
                    p["frame"].as_f64().unwrap_or(0.0),
                    p[key].as_f64().unwrap_or(0.0),
                )
            })
            .collect()
    };
    let x_max = soak["frames"].as_f64().unwrap_or(1.0);
    let title = format!(
        "Corridor soak, {}x{}, {} frames ({})",
        soak["width"],
        soak["height"],
        soak["frames"],
        report["machine"]["summary"].as_str().unwrap_or_default()
    );
    draw_chart(path, (1200, 400), &title, |body| {
        let panels = body.split_evenly((1, 2));
        for (panel, (caption, key, color)) in panels.iter().zip([
            ("resident memory (MiB)", "resident_mib", BLUE),
            ("median frame time per sample (ms)", "median_ms", RED),
        ]) {
            let data = series(key);
            let y_max = data.iter().map(|p| p.1).fold(1e-9, f64::max) * 1.2;
            let mut c = chart_panel(panel, caption, "frame", x_max, y_max)?;
            c.draw_series(LineSeries::new(data, color.stroke_width(2)))?;
        }
        Ok(())
    })
}

/// Draws a chart of `size` pixels: a white page, `title` across the top,
/// `body` drawing the rest; then writes it as PNG atomically. Registers the
/// charts' font first (plotters draws no text without one).
fn draw_chart(
    path: &Path,
    size: (u32, u32),
    title: &str,
    body: impl FnOnce(
        &plotters::drawing::DrawingArea<
            plotters::backend::BitMapBackend<'_>,
            plotters::coord::Shift,
        >,
    ) -> Result<()>,
) -> Result<()> {
    use plotters::prelude::*;
    charts::register_font()?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let mut pixels = vec![0u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
        root.fill(&WHITE)?;
        let (top, rest) = root.split_vertically(40);
        top.draw(&Text::new(
            title.to_string(),
            (10, 12),
            ("sans-serif", 15).into_font(),
        ))?;
        body(&rest)?;
        root.present()?;
    }
    charts::write_png(path, size, pixels)
}

/// One chart panel: a caption, linear axes from 0 to the maxima, the mesh
/// with its x label drawn.
fn chart_panel<'a, 'b>(
    area: &'a plotters::drawing::DrawingArea<
        plotters::backend::BitMapBackend<'b>,
        plotters::coord::Shift,
    >,
    caption: &str,
    x_desc: &str,
    x_max: f64,
    y_max: f64,
) -> Result<
    plotters::chart::ChartContext<
        'a,
        plotters::backend::BitMapBackend<'b>,
        plotters::coord::cartesian::Cartesian2d<
            plotters::coord::types::RangedCoordf64,
            plotters::coord::types::RangedCoordf64,
        >,
    >,
> {
    use plotters::prelude::*;
    let mut c = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(52)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)?;
    c.configure_mesh()
        .x_desc(x_desc)
        .label_style(("sans-serif", 12))
        .draw()?;
    Ok(c)
}
