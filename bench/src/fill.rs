//! `phong-bench fill`: the fragment cost of the light loop, on a workload any
//! renderer can be held against. The engine shades a plane that fills the
//! view of an orthographic camera looking straight down at it, with a
//! diffuse and a specular map (512x512 with mips, one texel per pixel, so
//! the maps repeat across the quad), white material colours, no emission,
//! no lightmap, tone mapping None, exposure 1, msaa 1, and N unranged point
//! lights (kc 1, kl 0.7, kq 1.8) spread over the quad 0.25 to 0.6 m above
//! it. `--gouraud` shades a 64x36 grid of quads per vertex instead.
//!
//! The workload is the one of `../shared/anchor-raster` (cases 1 and 2): the
//! same quad extent (2 * aspect by 2 metres), the same light placement,
//! colours and intensities, shininess 32 and ambient (0.05, 0.05, 0.06).
//! The engine still evaluates `LIGHTING-MODEL.md` in full (material colours,
//! the specular gate, `pow0`, the attenuation clamp); its frame is the
//! host's frame: schedule run, record, submit, wait for the queue.
//!
//! The scene is built through the public API like any host's: entities with
//! [`Mesh`], [`PhongMaterial`], [`Light`] and [`Camera`] components in a
//! World the plugin was installed into.

use std::sync::Arc;

use anyhow::{Context, Result, anyhow, bail};
use bevy_ecs::entity::Entity;
use bevy_ecs::schedule::Schedule;
use bevy_ecs::world::World;
use glam::{DQuat, DVec3, Vec3};
use phong_engine::components::{
    Attenuation, Camera, Light, Mesh, MeshData, PhongMaterial, Projection, RenderSettings,
    SceneSettings, ShadingMethod, TextureData, TextureRef, ToneMapping, Transform,
};
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};
use phong_engine::plugin::PhongPlugin;
use serde_json::{Value, json};

/// Side of the diffuse and specular maps, texels.
pub const MAP_SIZE: u32 = 512;

/// The command line of `fill`.
#[derive(clap::Args, Clone, Debug)]
pub struct FillArgs {
    /// Light counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "0,1,4,16,64")]
    pub lights: Vec<u32>,
    /// Gouraud shading on a 64x36 grid instead of per-fragment Phong on
    /// one quad.
    #[arg(long)]
    pub gouraud: bool,
    /// Frame width.
    #[arg(long, default_value_t = 1280)]
    pub width: u32,
    /// Frame height.
    #[arg(long, default_value_t = 720)]
    pub height: u32,
    /// Warm-up frames per light count.
    #[arg(long, default_value_t = 10)]
    pub warmup: usize,
    /// Measured frames per light count.
    #[arg(long, default_value_t = 60)]
    pub frames: usize,
    /// Give every light a range of this many metres (hard window): the
    /// culled configuration. Without it the lights are unranged.
    #[arg(long)]
    pub range: Option<f32>,
    /// Write the rendered frame of each light count as PNG into this
    /// folder (to look at what was measured).
    #[arg(long)]
    pub png: Option<std::path::PathBuf>,
    /// The anchor-raster binary (`../shared/anchor-raster`, built as its
    /// README says): each light count is then measured in rounds that
    /// alternate the engine and the anchor on the same workload, and the
    /// line gives the ratio of the medians.
    #[arg(long)]
    pub anchor: Option<std::path::PathBuf>,
    /// Rounds per light count with `--anchor` (the median of the rounds'
    /// medians is reported).
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Turn per-cluster light culling off (every fragment loops over every
    /// light): the configuration culling is measured against.
    #[arg(long)]
    pub no_culling: bool,
    /// Also write the report (JSON, with the adapter) to this file.
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// Overdraw instead: three full-screen quads stacked 5 cm apart, each
    /// light count measured with the opaque draws sorted (the default:
    /// front to back) and back to front.
    #[arg(long)]
    pub overdraw: bool,
}

/// The anchor's median and minimum frame time (ms) on the same workload:
/// its table row for case 1 (Phong) or 2 (Gouraud) at `n` lights.
fn anchor_frame(args: &FillArgs, path: &std::path::Path, n: u32) -> Result<(f64, f64)> {
    let (case, list) = if args.gouraud {
        ("2", "--gouraud-n")
    } else {
        ("1", "--n")
    };
    let text = run_anchor(
        path,
        &[
            "--cases",
            case,
            list,
            &n.to_string(),
            "--frames",
            &args.frames.max(1).to_string(),
            "--warmup",
            &args.warmup.max(1).to_string(),
        ],
    )?;
    // The markdown row: | case | config | frame ms med | frame ms min | ...
    let row = text
        .lines()
        .find(|l| l.starts_with(&format!("| {case} |")) && l.contains(&format!("N={n} ")))
        .ok_or_else(|| anyhow!("{}: no table row for case {case} N={n}", path.display()))?;
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let num = |i: usize| -> Result<f64> {
        cells
            .get(i)
            .and_then(|c| c.parse().ok())
            .ok_or_else(|| anyhow!("{}: unreadable row `{row}`", path.display()))
    };
    Ok((num(3)?, num(4)?))
}

/// Runs the anchor-raster binary with `args`; its standard output (the
/// markdown table).
pub(crate) fn run_anchor(path: &std::path::Path, args: &[&str]) -> Result<String> {
    let out = std::process::Command::new(path)
        .args(args)
        .output()
        .with_context(|| format!("running {}", path.display()))?;
    if !out.status.success() {
        bail!(
            "{} failed: {}",
            path.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn fract(x: f32) -> f32 {
    x - x.floor()
}

/// A small linear congruential generator (the maps' per-texel noise).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / ((1u64 << 24) as f32)
    }
}

/// Bricks with mortar and per-texel noise (sRGB-encoded).
fn diffuse_map() -> TextureData {
    let mut rng = Lcg(1);
    let mut rgba8 = Vec::with_capacity((MAP_SIZE * MAP_SIZE * 4) as usize);
    let enc = |x: f32| phong_engine::texture::linear_to_srgb8(x as f64);
    for y in 0..MAP_SIZE {
        for x in 0..MAP_SIZE {
            let row = y / 32;
            let shift = if row % 2 == 1 { 32 } else { 0 };
            let bx = (x + shift) % 64;
            let mortar = bx < 3 || y % 32 < 3;
            let tint = 0.75 + 0.25 * fract((row * 8 + (x + shift) / 64) as f32 * 0.618);
            let nz = rng.next() * 0.15;
            let c = if mortar {
                [0.35 + nz, 0.35 + nz, 0.33 + nz]
            } else {
                [
                    0.55 * tint + nz,
                    0.22 * tint + nz * 0.5,
                    0.15 * tint + nz * 0.5,
                ]
            };
            rgba8.extend_from_slice(&[enc(c[0]), enc(c[1]), enc(c[2]), 255]);
        }
    }
    TextureData {
        label: "fill diffuse".into(),
        width: MAP_SIZE,
        height: MAP_SIZE,
        rgba8,
    }
}

/// A smooth grey pattern between 0.1 and 0.9 (linear).
fn specular_map() -> TextureData {
    let mut rgba8 = Vec::with_capacity((MAP_SIZE * MAP_SIZE * 4) as usize);
    for y in 0..MAP_SIZE {
        for x in 0..MAP_SIZE {
            let s = 0.5 + 0.5 * (x as f32 * 0.05).sin() * (y as f32 * 0.031).cos();
            let v = ((0.1 + 0.8 * s) * 255.0).round() as u8;
            rgba8.extend_from_slice(&[v, v, v, 255]);
        }
    }
    TextureData {
        label: "fill specular".into(),
        width: MAP_SIZE,
        height: MAP_SIZE,
        rgba8,
    }
}

/// An `nx` by `ny` grid of quads in the XZ plane facing +Y, spanning
/// `half_w` by 1 metre either side of the origin, with gently curved
/// ("pillow") normals so N varies across the surface, and UVs that put one
/// map texel on one pixel at `size`.
fn grid(nx: u32, ny: u32, half_w: f32, size: (u32, u32)) -> MeshData {
    let mut m = MeshData::default();
    for j in 0..=ny {
        for i in 0..=nx {
            let s = i as f32 / nx as f32;
            let t = j as f32 / ny as f32;
            let x = (s * 2.0 - 1.0) * half_w;
            // Screen up is world -Z (the camera looks down with -Z up).
            let z = -(t * 2.0 - 1.0);
            let n = Vec3::new(x * 0.25, 1.0, z * 0.25).normalize();
            m.positions.push([x, 0.0, z]);
            m.normals.push(n.to_array());
            m.uv0.push([
                s * size.0 as f32 / MAP_SIZE as f32,
                (1.0 - t) * size.1 as f32 / MAP_SIZE as f32,
            ]);
        }
    }
    for j in 0..ny {
        for i in 0..nx {
            let a = j * (nx + 1) + i;
            let b = a + 1;
            let c = a + nx + 1;
            let d = c + 1;
            // Counter-clockwise seen from +Y (x right, -z up on screen).
            m.indices.extend_from_slice(&[a, b, d, a, d, c]);
        }
    }
    m
}

/// Light `i` of the anchor's sequence: position over the quad, colour.
fn light_at(i: u32, n: u32, half_w: f32) -> (DVec3, Vec3) {
    let fi = i as f32;
    let x = (fract(0.5 + fi * 0.754_877_7) * 2.0 - 1.0) * half_w * 1.05;
    let y = (fract(0.5 + fi * 0.569_840_3) * 2.0 - 1.0) * 1.05;
    let h = 0.25 + (0.6 - 0.25) * fract(fi * 0.618_034);
    let hue = fract(fi * 0.381_966) * 6.0;
    let col = Vec3::new(
        (hue - 3.0).abs().clamp(0.0, 1.0) * 0.8 + 0.2,
        (2.0 - (hue - 2.0).abs()).clamp(0.0, 1.0) * 0.8 + 0.2,
        (2.0 - (hue - 4.0).abs()).clamp(0.0, 1.0) * 0.8 + 0.2,
    );
    let intensity = 1.6 / (n.max(1) as f32).sqrt();
    (DVec3::new(x as f64, h as f64, -y as f64), col * intensity)
}

/// One fill configuration in a World of its own.
pub struct Fill {
    world: World,
    schedule: Schedule,
    target: OffscreenTarget,
    size: (u32, u32),
    lights: Vec<Entity>,
}

impl Fill {
    /// The quad (or grid) and camera, no light yet.
    pub fn new(ctx: &GpuContext, size: (u32, u32), gouraud: bool, layers: u32) -> Result<Self> {
        let format = wgpu::TextureFormat::Rgba8UnormSrgb;
        let mut world = World::new();
        let mut schedule = Schedule::default();
        PhongPlugin::new(ctx.clone(), format).build(&mut world, &mut schedule)?;
        {
            let mut s = world.resource_mut::<RenderSettings>();
            s.width = size.0;
            s.height = size.1;
            s.msaa = 1;
            s.shading = if gouraud {
                ShadingMethod::Gouraud
            } else {
                ShadingMethod::Phong
            };
        }
        *world.resource_mut::<SceneSettings>() = SceneSettings {
            ambient: Vec3::new(0.05, 0.05, 0.06),
            exposure: 1.0,
            background: Vec3::ZERO,
            tone_mapping: ToneMapping::None,
        };
        let half_w = size.0 as f32 / size.1 as f32;
        let mesh = if gouraud {
            grid(64, 36, half_w, size)
        } else {
            grid(1, 1, half_w, size)
        };
        let mut specular = TextureRef::srgb(Arc::new(specular_map()));
        specular.srgb = false;
        let material = PhongMaterial {
            ambient: Vec3::ONE,
            diffuse: Vec3::ONE,
            specular: Vec3::ONE,
            shininess: 32.0,
            diffuse_map: Some(TextureRef::srgb(Arc::new(diffuse_map()))),
            specular_map: Some(specular),
            ..Default::default()
        };
        let mesh = Mesh::new(mesh);
        for k in 0..layers.max(1) {
            world.spawn((
                mesh.clone(),
                material.clone(),
                Transform::from_translation(DVec3::new(0.0, 0.05 * k as f64, 0.0)),
            ));
        }
        // Straight down at the plane, screen up = world -Z.
        let mut camera = Transform::from_translation(DVec3::new(0.0, 2.5, 0.0));
        camera.rotation = DQuat::from_rotation_x(-std::f64::consts::FRAC_PI_2);
        world.spawn((
            Camera {
                projection: Projection::Orthographic {
                    height: 2.0,
                    near: 0.1,
                    far: 5.0,
                },
                active: true,
            },
            camera,
        ));
        let target = OffscreenTarget::new(ctx, size, format);
        Ok(Self {
            world,
            schedule,
            target,
            size,
            lights: Vec::new(),
        })
    }

    /// Replaces the lights with the first `n` of the sequence (ranged when
    /// `range` is set).
    pub fn set_lights(&mut self, n: u32, range: Option<f32>) {
        for e in self.lights.drain(..) {
            self.world.despawn(e);
        }
        let half_w = self.size.0 as f32 / self.size.1 as f32;
        for i in 0..n {
            let (p, c) = light_at(i, n, half_w);
            let light = Light {
                diffuse: c,
                specular: c,
                attenuation: Attenuation {
                    constant: 1.0,
                    linear: 0.7,
                    quadratic: 1.8,
                },
                range: range.map(|radius| phong_engine::components::LightRange {
                    radius,
                    window: phong_engine::components::RangeWindow::Hard,
                }),
                ..Light::point()
            };
            self.lights.push(
                self.world
                    .spawn((light, Transform::from_translation(p)))
                    .id(),
            );
        }
    }

    /// One host frame: schedule, record, submit, wait. Seconds.
    pub fn frame(&mut self, ctx: &GpuContext) -> Result<f64> {
        crate::host_frame(ctx, &mut self.world, &mut self.schedule, &self.target)
    }

    /// The last frame as RGBA8.
    pub fn read_back(&self, ctx: &GpuContext) -> Result<image::RgbaImage> {
        let px = self.target.read_bytes(ctx)?;
        image::RgbaImage::from_raw(self.size.0, self.size.1, px)
            .ok_or_else(|| anyhow!("read-back size mismatch"))
    }
}

/// Median and minimum of a list of seconds, milliseconds.
fn med_min(times: &mut [f64]) -> (f64, f64) {
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2] * 1e3, times[0] * 1e3)
}

/// Runs the fill benchmark: one line per light count on stdout, the
/// report as JSON.
pub fn run(ctx: &GpuContext, args: &FillArgs) -> Result<Value> {
    let size = (args.width, args.height);
    let method = if args.gouraud {
        "gouraud 64x36 grid"
    } else {
        "phong quad"
    };
    if args.overdraw {
        return overdraw(ctx, args);
    }
    let mut fill = Fill::new(ctx, size, args.gouraud, 1)?;
    fill.world.resource_mut::<Renderer>().update_settings(|s| {
        s.light_culling = if args.no_culling {
            phong_engine::gpu::LightCulling::Off
        } else {
            phong_engine::gpu::LightCulling::Auto
        }
    });
    let mut rows = Vec::new();
    for &n in &args.lights {
        fill.set_lights(n, args.range);
        let timed = time_rounds(ctx, &mut fill, args, n)?;
        let uploaded = fill
            .world
            .resource::<phong_engine::gather::GatheredLights>()
            .lights
            .len();
        print_row(method, size, n, &timed, uploaded);
        if let Some(dir) = &args.png {
            std::fs::create_dir_all(dir)?;
            let path = dir.join(format!(
                "fill-{}-{n}.png",
                if args.gouraud { "gouraud" } else { "phong" }
            ));
            fill.read_back(ctx)?.save(&path)?;
            eprintln!("wrote {}", path.display());
        }
        let anchor = timed.anchor;
        rows.push(json!({
            "lights": n,
            "median_ms": timed.median,
            "min_ms": timed.min,
            "uploaded": uploaded,
            "anchor_median_ms": anchor.map(|a| a.0),
            "anchor_min_ms": anchor.map(|a| a.1),
            "engine_over_anchor": anchor.map(|a| timed.median / a.0),
        }));
    }
    Ok(json!({
        "method": method,
        "width": size.0,
        "height": size.1,
        "range": args.range,
        "culling": !args.no_culling,
        "frames": args.frames,
        "warmup": args.warmup,
        "rows": rows,
    }))
}

/// One light count's times: the median of the rounds' medians and the
/// fastest frame, the anchor's beside them when it runs.
struct Timed {
    median: f64,
    min: f64,
    rounds: usize,
    /// The anchor's (median, min), when `--anchor` names it.
    anchor: Option<(f64, f64)>,
}

/// Times `n` lights in rounds (one without the anchor): warm-up frames,
/// then the timed frames, and the anchor's run after each round.
fn time_rounds(ctx: &GpuContext, fill: &mut Fill, args: &FillArgs, n: u32) -> Result<Timed> {
    let rounds = if args.anchor.is_some() {
        args.rounds.max(1)
    } else {
        1
    };
    let (mut medians, mut mins, mut anchor_medians, mut anchor_mins) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..rounds {
        for _ in 0..args.warmup.max(1) {
            fill.frame(ctx)?;
        }
        let mut times = Vec::with_capacity(args.frames);
        for _ in 0..args.frames.max(1) {
            times.push(fill.frame(ctx)?);
        }
        let (median, min) = med_min(&mut times);
        medians.push(median);
        mins.push(min);
        if let Some(path) = &args.anchor {
            let (m, mn) = anchor_frame(args, path, n)?;
            anchor_medians.push(m);
            anchor_mins.push(mn);
        }
    }
    let mid = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let anchor = (!anchor_medians.is_empty()).then(|| {
        let am = mid(&mut anchor_medians);
        let amin = anchor_mins.iter().copied().fold(f64::MAX, f64::min);
        (am, amin)
    });
    Ok(Timed {
        median: mid(&mut medians),
        min: mins.iter().copied().fold(f64::MAX, f64::min),
        rounds,
        anchor,
    })
}

/// One light count's line on stdout.
fn print_row(method: &str, size: (u32, u32), n: u32, t: &Timed, uploaded: usize) {
    let (median, min, rounds) = (t.median, t.min, t.rounds);
    match t.anchor {
        Some((am, amin)) => println!(
            "fill {method} {}x{} N={n:<4} frame median {median:8.2} ms  min {min:8.2} ms | anchor median {am:8.2} ms  min {amin:8.2} ms | engine/anchor {:.2}x (medians of {rounds} rounds)",
            size.0,
            size.1,
            median / am
        ),
        None => println!(
            "fill {method} {}x{} N={n:<4} frame median {median:8.2} ms  min {min:8.2} ms  (lights uploaded {uploaded})",
            size.0, size.1
        ),
    }
}

/// Three stacked full-screen quads: the frame with the opaque draws sorted
/// front to back against the same frame drawn back to front, alternating
/// in rounds.
fn overdraw(ctx: &GpuContext, args: &FillArgs) -> Result<Value> {
    use phong_engine::gpu::OpaqueOrder;
    let size = (args.width, args.height);
    let mut fill = Fill::new(ctx, size, args.gouraud, 3)?;
    let mut rows = Vec::new();
    for &n in &args.lights {
        fill.set_lights(n, args.range);
        let mut med = [Vec::new(), Vec::new()];
        for _ in 0..args.rounds.max(1) {
            for (k, order) in [OpaqueOrder::PipelineFrontToBack, OpaqueOrder::BackToFront]
                .into_iter()
                .enumerate()
            {
                fill.world
                    .resource_mut::<Renderer>()
                    .update_settings(|s| s.opaque_order = order);
                for _ in 0..args.warmup.max(1) {
                    fill.frame(ctx)?;
                }
                let mut times: Vec<f64> = (0..args.frames.max(1))
                    .map(|_| fill.frame(ctx))
                    .collect::<Result<_>>()?;
                med[k].push(med_min(&mut times).0);
            }
        }
        let mid = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let (sorted, entity) = (mid(&mut med[0]), mid(&mut med[1]));
        println!(
            "overdraw 3 quads {}x{} N={n:<4} front to back (sorted) {sorted:8.2} ms | back to front {entity:8.2} ms | {:.2}x",
            size.0,
            size.1,
            entity / sorted
        );
        rows.push(json!({"lights": n, "sorted_ms": sorted, "back_to_front_ms": entity}));
    }
    Ok(json!({"overdraw_layers": 3, "width": size.0, "height": size.1, "rows": rows}))
}
