//! The `bake` subcommand and the lightmap bake both subcommands run: the
//! scene's bake settings with the command line's overrides, the bake with a
//! progress bar (or a line every 10%) that Ctrl-C cancels, and the lines
//! that report it.
//!
//! Data comes from the scene file (its static geometry, lights and bake
//! settings), the command line's lightmap arguments and the lightmap cache;
//! it goes into the World (the applied `Lightmaps`), into the cache, and to
//! stdout and stderr (progress, the report).

use std::io::IsTerminal;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use bevy_ecs::query::With;
use bevy_ecs::system::RunSystemOnce;
use bevy_ecs::world::World;
use indicatif::{ProgressBar, ProgressStyle};
use phong_engine::bake::BakeSettings;
use phong_engine::bake::baker::BakeError;
use phong_engine::bake::cache::BakeCache;
use phong_engine::bake::world::BakeReport;
use phong_engine::components::StaticGeometry;
use phong_engine::lightmap::{BakeStats, Lightmaps};
use phong_game::cli::LightmapArgs;

use super::render_cmd::is_gltf;
use super::{Cancelled, EXIT_CANCELLED};

/// Whether the World holds static geometry (something to bake).
pub(super) fn has_static_geometry(world: &mut World) -> bool {
    let mut q = world.query_filtered::<(), With<StaticGeometry>>();
    q.iter(world).next().is_some()
}

/// World transforms, as the engine's schedule would compute them (the bake
/// reads `GlobalTransform`).
pub(super) fn propagate(world: &mut World) -> Result<()> {
    world
        .run_system_once(phong_engine::transform::propagate_transforms)
        .map_err(|e| anyhow!("propagating transforms: {e}"))
}

/// The scene's bake settings with the command line's overrides.
pub(super) fn bake_settings(scene: &BakeSettings, args: &LightmapArgs) -> BakeSettings {
    BakeSettings {
        texels_per_metre: args.density.unwrap_or(scene.texels_per_metre),
        ..scene.clone()
    }
}

/// Set by Ctrl-C while a bake runs; the baker polls it.
static CANCEL: AtomicBool = AtomicBool::new(false);

/// Whether a bake is running (Ctrl-C cancels it; otherwise it quits).
static BAKING: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C handler once: it cancels a running bake, else
/// quits.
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
pub(super) fn bake_lightmaps(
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

/// The first 16 hex digits of the bake's key.
fn short_key(report: &BakeReport) -> String {
    report.key.hex()[..16].to_string()
}

/// The bake's cache file, or `(none)`.
fn cache_path(report: &BakeReport) -> String {
    report
        .path
        .as_ref()
        .map_or_else(|| "(none)".into(), |p| p.display().to_string())
}

/// What `render` says about its lightmaps.
pub(super) fn one_line(report: &BakeReport) -> String {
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

/// `bytes` in MiB, or KiB below one MiB.
fn mib(bytes: u64) -> String {
    if bytes >= 1 << 20 {
        format!("{:.1} MiB", bytes as f64 / (1u64 << 20) as f64)
    } else {
        format!("{:.1} KiB", bytes as f64 / 1024.0)
    }
}

/// The `bake` subcommand: bakes `scene_path`'s lightmaps into the cache
/// (or finds them there; `force`: baked again) and prints what was baked.
pub(super) fn bake(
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
        remove_cached(&mut world, &settings, &cache)?;
    }
    let report = bake_lightmaps(&mut world, &settings, &cache)?;
    print_bake(scene_path, &world, &report);
    Ok(())
}

/// `--force`: removes the cache file of the World's bake, if there is one.
fn remove_cached(world: &mut World, settings: &BakeSettings, cache: &BakeCache) -> Result<()> {
    let key = phong_engine::bake::world::collect(world, settings)
        .scene
        .key;
    let path = cache.path_for(&key);
    match std::fs::remove_file(&path) {
        Ok(()) => println!("--force: removed {}", path.display()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("removing {}", path.display())),
    }
    Ok(())
}

/// What `bake` prints: where the lightmaps came from, their key, atlases
/// and objects, the work done, their memory and the cache file.
fn print_bake(scene_path: &Path, world: &World, report: &BakeReport) {
    let s = &report.stats;
    if report.from_cache {
        println!(
            "cache hit: {} loaded without baking (numbers below are the stored bake's)",
            scene_path.display()
        );
    } else {
        println!("baked {}", scene_path.display());
    }
    println!("key:          {}...", short_key(report));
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
    print_work(s);
    let memory = lm.memory_per_layer();
    let total: u64 = memory.iter().map(|(_, b)| b).sum();
    let parts: Vec<String> = memory
        .iter()
        .map(|(name, bytes)| format!("{name} {}", mib(*bytes)))
        .collect();
    println!("memory:       {} (total {})", parts.join(", "), mib(total));
    println!("cache file:   {}", cache_path(report));
}

/// The bake's work: texels, shadow rays, triangles, time and throughput.
fn print_work(s: &BakeStats) {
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
}
