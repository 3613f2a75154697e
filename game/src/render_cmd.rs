//! The `render` subcommand: a scene file (or a glTF file, as a viewer
//! would show it) rendered to a PNG on the GPU or by the f64 CPU
//! reference, one frame or `--frames N` timed.
//!
//! Data comes from the command line ([`RenderOptions`], the lightmap
//! arguments), the scene or glTF file and the lightmap cache (or a bake,
//! [`super::bake_cmd`]); it goes to the PNG file, and to stdout and
//! stderr: the lightmaps' line, the automatic choice's picks, the frame
//! times and memory.

use std::path::Path;

use anyhow::{Result, bail};
use bevy_ecs::query::With;
use bevy_ecs::schedule::Schedule;
use bevy_ecs::world::World;
use phong_engine::bake::cache::BakeCache;
use phong_engine::components::{RenderSettings, SceneSettings, Shading};
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};
use phong_game::cli::{Guard, LightmapArgs};
use phong_game::demo::ShadingMode;

use super::bake_cmd::{bake_lightmaps, bake_settings, has_static_geometry, one_line, propagate};
use super::{RenderOptions, save};

/// Whether `path` names a glTF file (`.gltf` or `.glb`).
pub(super) fn is_gltf(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"))
}

/// Renders `scene_path` to `out`: the scene or glTF file loaded and
/// spawned, the command line's overrides applied, static lighting loaded or
/// baked, one frame (or `--frames N`) on the GPU or the CPU reference.
pub(super) fn render(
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
    let loaded = load(scene_path, &gltf)?;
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
    spawn(&loaded, &mut world, width, height, exposure);
    override_settings(&mut world, width, height, msaa, shading, exposure)?;
    if shading == Some(ShadingMode::Auto) {
        automatic_everywhere(&mut world);
    }
    if ctx.is_some() && inlining_guard != Guard::Auto {
        world
            .resource_mut::<Renderer>()
            .update_settings(|s| s.inlining_guard = inlining_guard == Guard::On);
    }
    static_lighting(&loaded, &mut world, reference, lightmaps)?;
    schedule.run(&mut world);
    let settings = *world.resource::<RenderSettings>();
    let size = (settings.width, settings.height);
    let pixels = match &ctx {
        Some(ctx) => gpu_frame(&mut world, &mut schedule, ctx, size, frames)?,
        None => reference_frame(&mut world, size, mask)?,
    };
    save(out, size, pixels)?;
    print_auto_choices(&mut world);
    println!("wrote {}", out.display());
    Ok(())
}

/// A scene file, or a glTF file rendered as a viewer would.
enum Loaded {
    Scene(Box<phong_engine::scene::LoadedScene>),
    Gltf(Box<phong_engine::gltf::GltfScene>),
}

/// Loads `scene_path`: a .gltf/.glb file is rendered directly, as a viewer
/// would: its first camera (or one framing the scene) and its lights (or
/// the default rig).
fn load(scene_path: &Path, gltf: &phong_engine::gltf::GltfLoadOptions) -> Result<Loaded> {
    let is_gltf = is_gltf(scene_path);
    let loaded = if is_gltf {
        Loaded::Gltf(Box::new(phong_engine::gltf::load_gltf_with(
            scene_path, gltf,
        )?))
    } else {
        Loaded::Scene(Box::new(phong_engine::scene::load_scene_with(
            scene_path, gltf,
        )?))
    };
    Ok(loaded)
}

/// Spawns the loaded file into `world`: a glTF file framed for the
/// requested size, with the viewer's exposure and ambient for its own
/// lights (unless `--exposure` overrides).
fn spawn(
    loaded: &Loaded,
    world: &mut World,
    width: Option<u32>,
    height: Option<u32>,
    exposure: Option<f32>,
) {
    match loaded {
        Loaded::Scene(scene) => {
            scene.spawn(world);
        }
        Loaded::Gltf(gltf) => {
            let w = width.unwrap_or(RenderSettings::default().width);
            let h = height.unwrap_or(RenderSettings::default().height);
            gltf.spawn(
                world,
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
}

/// The command line's overrides of exposure, size, MSAA and shading,
/// checked.
fn override_settings(
    world: &mut World,
    width: Option<u32>,
    height: Option<u32>,
    msaa: Option<u32>,
    shading: Option<ShadingMode>,
    exposure: Option<f32>,
) -> Result<()> {
    if let Some(e) = exposure {
        world.resource_mut::<SceneSettings>().exposure = e;
    }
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
        s.shading_override = m.method();
    }
    if s.width == 0 || s.height == 0 || s.width > 16384 || s.height > 16384 {
        bail!("size {}x{} must be within 1..=16384", s.width, s.height);
    }
    Ok(())
}

/// Static lighting: loaded from the cache, or baked now.
fn static_lighting(
    loaded: &Loaded,
    world: &mut World,
    reference: bool,
    lightmaps: Option<&LightmapArgs>,
) -> Result<()> {
    if let Loaded::Scene(scene) = loaded
        && has_static_geometry(world)
    {
        match lightmaps {
            Some(args) => {
                propagate(world)?;
                let settings = bake_settings(&scene.bake, args);
                let cache = BakeCache::new(&args.cache);
                let report = bake_lightmaps(world, &settings, &cache)?;
                println!("{}", one_line(&report));
            }
            None if reference => {
                eprintln!("lightmaps: not used by the reference (every light per fragment)")
            }
            None => eprintln!("lightmaps: off (--no-lightmaps): every light per fragment"),
        }
    }
    Ok(())
}

/// The frame (or `--frames N` of them) on the GPU, read back as RGBA8.
fn gpu_frame(
    world: &mut World,
    schedule: &mut Schedule,
    ctx: &GpuContext,
    size: (u32, u32),
    frames: u32,
) -> Result<Vec<u8>> {
    let target = OffscreenTarget::new(ctx, size, wgpu::TextureFormat::Rgba8UnormSrgb);
    if frames > 1 {
        render_frames(world, schedule, ctx, &target, frames)?;
    } else {
        world
            .resource_mut::<Renderer>()
            .render(&target.view, target.format, size)?;
    }
    eprintln!("rendered on {}", ctx.describe());
    Ok(target.read_bytes(ctx)?)
}

/// The frame from the f64 CPU reference as sRGB8 (its coverage mask
/// written to `mask` first when asked).
fn reference_frame(world: &mut World, size: (u32, u32), mask: Option<&Path>) -> Result<Vec<u8>> {
    let img = phong_engine::reference::render_reference(world, size.0, size.1)?;
    if let Some(mask_path) = mask {
        save(mask_path, size, img.mask_rgba8())?;
    }
    eprintln!("rendered with the f64 CPU reference");
    Ok(img.to_srgb8())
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
        100.0 * summary.phong_share(),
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
    for _ in 0..frames {
        let t = phong_engine::frame::render_frame(
            world,
            schedule,
            &target.view,
            target.format,
            target.size,
        )?;
        times.push(t.total().as_secs_f64() * 1e3);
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
