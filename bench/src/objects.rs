//! `phong-bench objects`: many objects sharing one mesh and ten materials
//! in a grid, N of them (each N in a process of its own, so peak resident
//! memory is that N's), seen whole or a tenth of them: peak memory, and
//! the CPU time of an idle frame, a frame where the camera moves and one
//! where every object moves, split into the schedule (gathering, transform
//! propagation, the renderer's preparation) and recording plus submission,
//! batched and with batching off; against the hand-written renderer's
//! one-draw-per-cube case (`../shared/anchor-raster --cases 4`) with
//! `--anchor`.
//!
//! Data comes from the engine as a host drives it (PhongPlugin in a World
//! and Schedule of the benchmark's own, `Renderer::render` into an
//! offscreen target) and from the anchor's printed table; results go to
//! stdout and a JSON report.

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow, bail};
use bevy_ecs::entity::Entity;
use bevy_ecs::schedule::Schedule;
use bevy_ecs::world::World;
use glam::DVec3;
use phong_engine::components::*;
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};
use phong_engine::plugin::PhongPlugin;
use serde_json::{Value, json};

/// Options of `phong-bench objects`.
#[derive(clap::Args, Clone)]
pub struct ObjectsArgs {
    /// Object counts (each measured in a process of its own; 300 is always
    /// added, the baseline of the memory per object).
    #[arg(long, value_delimiter = ',', default_value = "100,1000,10000,100000")]
    pub counts: Vec<usize>,
    /// Timed frames per kind of frame (after 3 warm-up frames).
    #[arg(long, default_value_t = 10)]
    pub frames: usize,
    /// The anchor-raster binary: its case 4 (one draw per cube) is run at
    /// 1,000 and 10,000 cubes.
    #[arg(long)]
    pub anchor: Option<PathBuf>,
    /// JSON report.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// (Internal) measure this count in this process and print its JSON.
    #[arg(long, hide = true)]
    pub one: Option<usize>,
    /// (Internal, with `--one`) the camera sees a tenth of the grid.
    #[arg(long, hide = true)]
    pub tenth: bool,
}

const SIZE: (u32, u32) = (320, 240);

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The grid's side and spacing for `n` objects.
fn grid(n: usize) -> (usize, f64) {
    ((n as f64).sqrt().ceil() as usize, 0.5)
}

/// Measures one count in this process.
fn measure(ctx: &GpuContext, n: usize, tenth: bool, frames: usize) -> Result<Value> {
    let format = wgpu::TextureFormat::Rgba8UnormSrgb;
    let mut world = World::new();
    let mut schedule = Schedule::default();
    PhongPlugin::new(ctx.clone(), format).build(&mut world, &mut schedule)?;
    {
        let mut s = world.resource_mut::<RenderSettings>();
        (s.width, s.height) = SIZE;
    }
    let (camera, movers) = spawn_grid(&mut world, n, tenth);
    // Resident memory (current, peak) at each stage, MiB: where it grows.
    let mut stages = serde_json::Map::new();
    let mut stage = |name: &str| memory_stage(&mut stages, name);
    stage("spawned");
    let target = OffscreenTarget::new(ctx, SIZE, format);
    // (schedule, record + submit, GPU wait) in ms.
    let frame = |world: &mut World, schedule: &mut Schedule| -> Result<(f64, f64, f64)> {
        let t = phong_engine::frame::render_frame(world, schedule, &target.view, format, SIZE)
            .map_err(|e| anyhow!("render: {e}"))?;
        Ok((ms(t.schedule), ms(t.record_submit), ms(t.gpu_wait)))
    };
    for _ in 0..3 {
        frame(&mut world, &mut schedule)?;
    }
    stage("first_frames");
    let kinds = time_kinds(
        &mut world,
        &mut schedule,
        camera,
        &movers,
        frames,
        &frame,
        &mut stage,
    )?;
    let draws = world.resource::<Renderer>().draws().clone();
    let batched_calls = world.resource::<Renderer>().stats().draw_calls;
    // Before the unbatched frames: their per-draw driver memory is not
    // what the engine costs batched.
    let memory = phong_tools::memory::resident().context("reading resident memory")?;
    let heap = phong_tools::memory::rust_heap();
    // Batching off: the same idle frame, one draw per object.
    world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.batching = false);
    let unbatched_calls = world.resource::<Renderer>().stats().draw_calls;
    let mut rec = Vec::new();
    for _ in 0..frames.max(1) {
        rec.push(frame(&mut world, &mut schedule)?.1);
    }
    Ok(json!({
        "count": n,
        "sees": if tenth { "a tenth" } else { "all" },
        "visible": draws.opaque.len() + draws.blend.len(),
        "culled": draws.culled,
        "draw_calls": batched_calls,
        "peak_resident_bytes": memory.peak,
        "peak_rust_heap_bytes": heap.peak,
        "frames": Value::Object(kinds),
        "unbatched": {"draw_calls": unbatched_calls, "record_submit_ms": median(rec)},
        "resident_mib_current_peak": Value::Object(stages),
    }))
}

/// Resident memory and the Rust heap (current, peak) at the stage `name`,
/// MiB, where the platform reports them: where memory grows.
fn memory_stage(stages: &mut serde_json::Map<String, Value>, name: &str) {
    if let Some(m) = phong_tools::memory::resident() {
        let heap = phong_tools::memory::rust_heap();
        stages.insert(
            name.into(),
            json!([
                m.current as f64 / 1048576.0,
                m.peak as f64 / 1048576.0,
                heap.current as f64 / 1048576.0,
                heap.peak as f64 / 1048576.0
            ]),
        );
    }
}

/// The camera (over the whole grid, or straight down over a tenth of it),
/// a point light at the camera, and `n` cubes in a square grid sharing one
/// mesh and ten materials: the camera and the cubes.
fn spawn_grid(world: &mut World, n: usize, tenth: bool) -> (Entity, Vec<Entity>) {
    let (side, step) = grid(n);
    let extent = side as f64 * step;
    // Whole: far enough to see the grid. A tenth: straight down from the
    // height where a 60-degree, 4:3 view covers a tenth of the grid's area
    // (1.78 h^2 = extent^2 / 10).
    let (camera_at, look_at, up) = if tenth {
        let h = extent * (0.1f64 / 1.78).sqrt();
        (DVec3::new(0.0, h, 0.0), DVec3::ZERO, DVec3::NEG_Z)
    } else {
        (
            DVec3::new(0.0, extent * 0.8 + 2.0, extent * 0.6 + 2.0),
            DVec3::new(0.0, 0.0, -extent * 0.2),
            DVec3::Y,
        )
    };
    let camera = world
        .spawn((
            Camera::perspective(60f64.to_radians(), 0.05, 10.0 * extent + 100.0),
            Transform::from_translation(camera_at).looking_at(look_at, up),
        ))
        .id();
    world.spawn((Light::point(), Transform::from_translation(camera_at)));
    let cube = Mesh::new(phong_engine::mesh::cube(0.3));
    let materials: Vec<PhongMaterial> = (0..10)
        .map(|k| PhongMaterial {
            diffuse: glam::Vec3::new(0.2 + 0.07 * k as f32, 0.5, 0.8 - 0.06 * k as f32),
            specular: glam::Vec3::splat(0.3),
            shininess: 24.0,
            ..Default::default()
        })
        .collect();
    let mut movers = Vec::with_capacity(n);
    for k in 0..n {
        let at = DVec3::new(
            (k % side) as f64 * step - extent / 2.0,
            0.0,
            -((k / side) as f64) * step + extent / 2.0,
        );
        movers.push(
            world
                .spawn((
                    cube.clone(),
                    materials[k % 10].clone(),
                    Transform::from_translation(at),
                ))
                .id(),
        );
    }
    (camera, movers)
}

/// Per kind of frame (idle, camera moving, every object moving), `frames`
/// frames timed by `frame`: the medians of schedule, record + submit and
/// GPU wait (ms); `stage` records memory after each kind.
fn time_kinds(
    world: &mut World,
    schedule: &mut Schedule,
    camera: Entity,
    movers: &[Entity],
    frames: usize,
    frame: &impl Fn(&mut World, &mut Schedule) -> Result<(f64, f64, f64)>,
    stage: &mut impl FnMut(&str),
) -> Result<serde_json::Map<String, Value>> {
    let mut kinds = serde_json::Map::new();
    for kind in ["idle", "camera_moves", "every_object_moves"] {
        let (mut sched, mut rec, mut gpu) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..frames {
            match kind {
                "camera_moves" => {
                    let mut t = world.get_mut::<Transform>(camera).expect("camera");
                    t.translation.x += if i % 2 == 0 { 0.01 } else { -0.01 };
                }
                "every_object_moves" => {
                    let dy = if i % 2 == 0 { 0.01 } else { -0.01 };
                    for &e in movers {
                        world.get_mut::<Transform>(e).expect("object").translation.y += dy;
                    }
                }
                _ => {}
            }
            let (s, r, g) = frame(world, schedule)?;
            sched.push(s);
            rec.push(r);
            gpu.push(g);
        }
        stage(kind);
        let (s, r, g) = (median(sched), median(rec), median(gpu));
        kinds.insert(
            kind.into(),
            json!({"schedule_ms": s, "record_submit_ms": r, "gpu_wait_ms": g, "frame_ms": s + r + g}),
        );
    }
    Ok(kinds)
}

fn ms(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// One row of the anchor's case 4 with one draw per cube: the cube count,
/// its CPU cost of recording and submitting (encode = record + finish, then
/// submit; medians, ms) and its whole frame (median, ms).
struct AnchorRow {
    cubes: usize,
    record_submit_ms: f64,
    frame_ms: f64,
}

/// Runs the anchor's case 4 at 1,000 and 10,000 cubes and reads its CSV.
fn anchor_case4(path: &std::path::Path) -> Result<Vec<AnchorRow>> {
    let csv = std::env::temp_dir().join(format!("phong-anchor-{}.csv", std::process::id()));
    let csv_arg = csv.display().to_string();
    crate::fill::run_anchor(
        path,
        &[
            "--cases",
            "4",
            "--cubes",
            "1000,10000",
            "--frames",
            "30",
            "--csv",
            &csv_arg,
        ],
    )?;
    let text = std::fs::read_to_string(&csv).with_context(|| format!("reading {csv_arg}"))?;
    let _ = std::fs::remove_file(&csv);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| anyhow!("{csv_arg}: no column `{name}`"))
    };
    let (label, encode, submit, frame) = (
        column("label")?,
        column("encode_med_ms")?,
        column("submit_med_ms")?,
        column("frame_med_ms")?,
    );
    let mut out = Vec::new();
    for line in lines {
        let cells = csv_cells(line);
        let Some(text) = cells.get(label).filter(|l| l.contains("1 draw each")) else {
            continue;
        };
        let number = |k: usize| -> Result<f64> {
            cells
                .get(k)
                .and_then(|c| c.parse().ok())
                .ok_or_else(|| anyhow!("{csv_arg}: unreadable row `{line}`"))
        };
        out.push(AnchorRow {
            cubes: text
                .split_whitespace()
                .next()
                .and_then(|c| c.parse().ok())
                .ok_or_else(|| anyhow!("{csv_arg}: unreadable label `{text}`"))?,
            record_submit_ms: number(encode)? + number(submit)?,
            frame_ms: number(frame)?,
        });
    }
    if out.is_empty() {
        bail!("{}: no case 4 rows", path.display());
    }
    Ok(out)
}

/// The cells of one CSV line (quoted cells may hold commas; the anchor
/// writes no escaped quotes).
fn csv_cells(line: &str) -> Vec<String> {
    let mut cells = vec![String::new()];
    let mut quoted = false;
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => cells.push(String::new()),
            c => cells.last_mut().expect("one cell at least").push(c),
        }
    }
    cells
}

/// Runs the benchmark (or, with `--one`, one count in this process).
pub fn run(ctx: &GpuContext, args: &ObjectsArgs) -> Result<Value> {
    if let Some(n) = args.one {
        return measure(ctx, n, args.tenth, args.frames);
    }
    let exe = std::env::current_exe().context("the benchmark's own path")?;
    let mut counts = args.counts.clone();
    if !counts.contains(&300) {
        counts.push(300);
    }
    counts.sort_unstable();
    let mut runs = Vec::new();
    for &n in &counts {
        for tenth in [false, true] {
            runs.push(run_one(&exe, n, tenth, args.frames)?);
        }
    }
    let (per_object, heap_per_object) = memory_per_object(&runs);
    let anchor = match &args.anchor {
        Some(path) => anchor_comparison(path, &runs)?,
        None => Value::Null,
    };
    Ok(json!({
        "size": [SIZE.0, SIZE.1],
        "frames": args.frames,
        "runs": runs,
        "memory_per_object_kib": per_object,
        "rust_heap_per_object_kib": heap_per_object,
        "anchor_case4": anchor,
    }))
}

/// One count in a child process (`objects --one N`): its JSON, printed in
/// one line; a failed process recorded as such.
fn run_one(exe: &std::path::Path, n: usize, tenth: bool, frames: usize) -> Result<Value> {
    let mut cmd = std::process::Command::new(exe);
    cmd.args(["objects", "--one", &n.to_string(), "--frames"])
        .arg(frames.to_string());
    if tenth {
        cmd.arg("--tenth");
    }
    let out = cmd.output().context("running one count")?;
    if !out.status.success() {
        // Recorded, not fatal: lavapipe (Mesa 25.0.7) crashes in its
        // rasteriser with about 65,000 small cubes in view at once.
        let sees = if tenth { "a tenth" } else { "all" };
        println!(
            "objects {n:>6} sees {sees:>7}: the process failed ({})",
            out.status
        );
        return Ok(json!({"count": n, "sees": sees, "failed": out.status.to_string()}));
    }
    let v: Value = serde_json::from_slice(&out.stdout)
        .with_context(|| format!("objects --one {n}: its JSON"))?;
    let f = &v["frames"];
    println!(
        "objects {n:>6} sees {:>7}: peak {:7.1} MiB, {:>5} draws ({:>6} unbatched); idle {:.2} + {:.2} ms, camera moves {:.2} + {:.2} ms, all move {:.2} + {:.2} ms (schedule + record/submit; GPU wait apart); unbatched record/submit {:.2} ms",
        v["sees"].as_str().unwrap_or_default(),
        v["peak_resident_bytes"].as_f64().unwrap_or(0.0) / 1048576.0,
        v["draw_calls"],
        v["unbatched"]["draw_calls"],
        f["idle"]["schedule_ms"].as_f64().unwrap_or(0.0),
        f["idle"]["record_submit_ms"].as_f64().unwrap_or(0.0),
        f["camera_moves"]["schedule_ms"].as_f64().unwrap_or(0.0),
        f["camera_moves"]["record_submit_ms"]
            .as_f64()
            .unwrap_or(0.0),
        f["every_object_moves"]["schedule_ms"]
            .as_f64()
            .unwrap_or(0.0),
        f["every_object_moves"]["record_submit_ms"]
            .as_f64()
            .unwrap_or(0.0),
        v["unbatched"]["record_submit_ms"].as_f64().unwrap_or(0.0),
    );
    Ok(v)
}

/// Memory per object from the peaks at 300 and 10,000 objects seeing all:
/// resident (KiB), and of that the program's own heap; printed.
fn memory_per_object(runs: &[Value]) -> (Value, Value) {
    let peak = |n: usize| {
        runs.iter()
            .find(|v| v["count"] == n && v["sees"] == "all")
            .and_then(|v| v["peak_resident_bytes"].as_f64())
    };
    let heap = |n: usize, sees: &str| {
        runs.iter()
            .find(|v| v["count"] == n && v["sees"] == sees)
            .and_then(|v| v["peak_rust_heap_bytes"].as_f64())
    };
    let per_object = match (peak(300), peak(10_000)) {
        (Some(a), Some(b)) => {
            let kib = (b - a) / 9_700.0 / 1024.0;
            println!(
                "memory per object (peak at 10,000 - at 300) / 9,700: {kib:.2} KiB (goal <= 2 KiB)"
            );
            json!(kib)
        }
        _ => Value::Null,
    };
    // Of that, what the program's Rust code holds (the ECS and the
    // engine's CPU-side data): the rest is the driver's (on lavapipe its
    // rasteriser's per-frame triangle bins, and the GPU buffers).
    let heap_per_object = match (heap(300, "all"), heap(10_000, "all")) {
        (Some(a), Some(b)) => {
            let kib = (b - a) / 9_700.0 / 1024.0;
            println!(
                "  of which the program's own heap (ECS and engine, peak): {kib:.2} KiB per object"
            );
            json!(kib)
        }
        _ => Value::Null,
    };
    (per_object, heap_per_object)
}

/// The engine with batching off against the anchor's one draw per cube,
/// per draw call: record + submit (CPU) divided by draw calls, at the
/// anchor's row of the same count.
fn anchor_comparison(path: &std::path::Path, runs: &[Value]) -> Result<Value> {
    let rows = anchor_case4(path)?;
    let mut out = Vec::new();
    for row in &rows {
        let anchor_per_draw = row.record_submit_ms / row.cubes as f64;
        println!(
            "anchor case 4: {} cubes, one draw each: record + submit {:.2} ms ({:.2} us per draw), frame {:.2} ms",
            row.cubes,
            row.record_submit_ms,
            anchor_per_draw * 1e3,
            row.frame_ms
        );
        let engine = runs
            .iter()
            .find(|v| v["count"] == row.cubes && v["sees"] == "all" && v["failed"].is_null());
        let ratio = engine.and_then(|v| {
            let calls = v["unbatched"]["draw_calls"].as_f64()?;
            let ms = v["unbatched"]["record_submit_ms"].as_f64()?;
            let per_draw = ms / calls;
            println!(
                "  engine unbatched, {} objects: {calls} draws, record + submit {ms:.2} ms ({:.2} us per draw): {:.2}x the anchor per draw (goal <= 2x)",
                row.cubes,
                per_draw * 1e3,
                per_draw / anchor_per_draw
            );
            Some(per_draw / anchor_per_draw)
        });
        out.push(json!({
            "cubes": row.cubes,
            "record_submit_ms": row.record_submit_ms,
            "frame_ms": row.frame_ms,
            "engine_unbatched_per_draw_ratio": ratio,
        }));
    }
    Ok(json!(out))
}
