//! `phong-bench demo`: the corridor demo's frame along its scripted walk
//! (`phong --headless`'s path), for each shading method, baked lighting
//! against every light live, the flashlight on; against the hand-written
//! renderer's "lightmap + 4 dynamic lights" case
//! (`../shared/anchor-raster --cases 3`), measured in the same run.
//!
//! Data comes from the demo (`phong_game::demo::Demo`, a host of the
//! plugin like any other) and the anchor's printed table; results go to
//! stdout and a JSON report.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, anyhow, bail};
use phong_engine::components::ShadingMethod;
use phong_engine::gpu::{GpuContext, OffscreenTarget};
use phong_game::demo::{BakeStatus, Demo};
use serde_json::{Value, json};

/// Options of `phong-bench demo`.
#[derive(clap::Args, Clone)]
pub struct DemoArgs {
    /// Frame width.
    #[arg(long, default_value_t = 1280)]
    pub width: u32,
    /// Frame height.
    #[arg(long, default_value_t = 720)]
    pub height: u32,
    /// Timed frames per configuration, spread along the walk (after 3
    /// warm-up frames).
    #[arg(long, default_value_t = 24)]
    pub frames: usize,
    /// The anchor-raster binary: its case 3 is run after the demo's frames
    /// and the baked Phong frame is divided by its "lightmap + 4 dyn" row.
    #[arg(long)]
    pub anchor: Option<PathBuf>,
    /// JSON report.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Lightmap cache directory.
    #[arg(long, default_value = ".phong-cache/lightmaps")]
    pub cache: PathBuf,
}

/// The anchor's case-3 medians: (lightmap only, lightmap + 4 dynamic).
fn anchor_case3(path: &std::path::Path, frames: usize) -> Result<(f64, f64)> {
    let text = crate::fill::run_anchor(
        path,
        &["--cases", "3", "--frames", &frames.max(10).to_string()],
    )?;
    let median = |label: &str| -> Result<f64> {
        let row = text
            .lines()
            .find(|l| l.starts_with("| 3 |") && l.contains(label))
            .ok_or_else(|| anyhow!("{}: no case 3 row `{label}`", path.display()))?;
        row.split('|')
            .map(str::trim)
            .nth(3)
            .and_then(|c| c.parse().ok())
            .ok_or_else(|| anyhow!("unreadable row `{row}`"))
    };
    Ok((median("lightmap only")?, median("lightmap + 4 dyn")?))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs the benchmark.
pub fn run(ctx: &GpuContext, scene: &std::path::Path, args: &DemoArgs) -> Result<Value> {
    let size = (args.width, args.height);
    let format = wgpu::TextureFormat::Rgba8UnormSrgb;
    let mut demo = Demo::new(ctx, format, scene, &args.cache, size)?;
    demo.finish_bake();
    if !matches!(demo.bake_status(), BakeStatus::Ready { .. }) {
        bail!("the demo's lightmaps: {:?}", demo.bake_status());
    }
    demo.set_flashlight(true);
    let walk = phong_game::headless::scripted_walk(&demo);
    let target = OffscreenTarget::new(ctx, size, format);
    let configs: Vec<(ShadingMethod, bool)> = ShadingMethod::ALL
        .into_iter()
        .flat_map(|m| [(m, true), (m, false)])
        .collect();
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); configs.len()];
    // One frame as a host runs it: schedule, record, submit, wait.
    let frame = |demo: &mut Demo| -> Result<()> {
        demo.update(&Default::default(), 0.0);
        let mut e = ctx.device.create_command_encoder(&Default::default());
        demo.record(&mut e, &target.view, format, size)?;
        ctx.queue.submit([e.finish()]);
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| anyhow!("waiting for the GPU: {e}"))?;
        Ok(())
    };
    let poses = args.frames.max(1) + 3;
    for k in 0..poses {
        let (player, seconds) = walk[k * (walk.len() - 1) / (poses - 1).max(1)];
        // Interleaved: each pose in every configuration, so drift in the
        // machine's speed hits them alike.
        for (c, (method, baked)) in configs.iter().enumerate() {
            demo.world
                .resource_mut::<phong_engine::components::RenderSettings>()
                .shading_override = Some(*method);
            if demo.baked_lighting() != *baked {
                demo.set_baked_lighting(*baked);
                // The switch's one-off uploads are not part of a frame.
                frame(&mut demo)?;
            }
            demo.pose(player, seconds);
            let start = Instant::now();
            frame(&mut demo)?;
            if k >= 3 {
                times[c].push(start.elapsed().as_secs_f64() * 1e3);
            }
        }
    }
    let (rows, baked_phong) = report_rows(size, &configs, &mut times);
    let anchor = match &args.anchor {
        Some(path) => anchor_row(path, baked_phong)?,
        None => Value::Null,
    };
    Ok(json!({
        "scene": scene.display().to_string(),
        "width": size.0,
        "height": size.1,
        "frames": args.frames,
        "flashlight": true,
        "configurations": rows,
        "anchor": anchor,
    }))
}

/// The configurations' medians, printed and as report rows, with the baked
/// Phong frame's median (what the anchor is held against).
fn report_rows(
    size: (u32, u32),
    configs: &[(ShadingMethod, bool)],
    times: &mut [Vec<f64>],
) -> (Vec<Value>, f64) {
    let mut rows = Vec::new();
    let mut baked_phong = 0.0;
    for ((method, baked), t) in configs.iter().zip(times.iter_mut()) {
        let m = median(t);
        if *method == ShadingMethod::Phong && *baked {
            baked_phong = m;
        }
        println!(
            "demo {}x{} {method:?} {}: median {m:.2} ms",
            size.0,
            size.1,
            if *baked { "baked" } else { "every light live" }
        );
        rows.push(json!({"method": format!("{method:?}"), "baked": baked, "median_ms": m}));
    }
    (rows, baked_phong)
}

/// The hand-written renderer's case 3 beside the baked Phong frame.
fn anchor_row(path: &std::path::Path, baked_phong: f64) -> Result<Value> {
    let (lm, lm4) = anchor_case3(path, 60)?;
    println!(
        "anchor case 3: lightmap only {lm:.2} ms, lightmap + 4 dyn {lm4:.2} ms; baked Phong / anchor lightmap + 4 dyn = {:.2}x (goal <= 1.5x)",
        baked_phong / lm4
    );
    Ok(
        json!({"lightmap_only_ms": lm, "lightmap_4_dynamic_ms": lm4, "baked_phong_over_anchor": baked_phong / lm4}),
    )
}
