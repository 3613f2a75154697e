//! The run's report: the summary over the recorded rows (medians, the
//! audit of what the engine skipped, per-label medians, the worst sampled
//! errors), and the JSON and CSV files.
//!
//! Rows come from [`super::measure`], one per recorded frame;
//! [`super::run_script`] puts the summary and the rows into the report and
//! hands it to [`write()`], which writes `<out-dir>/<script name>.json` and
//! `.csv`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use phong_engine::components::{Light, Mobility};
use phong_engine::gpu::Renderer;
use serde_json::{Value, json};

use super::run::Run;

/// The summary of the recorded `rows`: the medians of the phase times, the
/// bytes uploaded and the draws, the [`audit`], per label its frames and
/// median frame, and the worst accuracy of the sampled frames.
pub(super) fn summary(run: &mut Run, rows: &[Value]) -> serde_json::Map<String, Value> {
    let col = |k: &str| -> Vec<f64> { rows.iter().filter_map(|r| r[k].as_f64()).collect() };
    let mut summary = serde_json::Map::new();
    for k in [
        "transforms_ms",
        "gather_ms",
        "prepare_upload_ms",
        "record_submit_ms",
        "queue_wait_ms",
        "gpu_ms",
        "frame_ms",
        "upload_bytes",
        "draw_calls",
    ] {
        let values = col(k);
        // No GPU time without timestamp queries: left out, not 0.
        if !values.is_empty() || k != "gpu_ms" {
            summary.insert(format!("median_{k}"), json!(median(values)));
        }
    }
    summary.insert("audit".into(), audit(run, rows));
    add_by_label(&mut summary, rows);
    add_worst(&mut summary, rows);
    summary
}

/// Per label (a script's stretches, such as Phong against the automatic
/// choice): frames and the median frame, in the order the labels first
/// appear.
fn add_by_label(summary: &mut serde_json::Map<String, Value>, rows: &[Value]) {
    let mut labels: Vec<&str> = Vec::new();
    for r in rows {
        if let Some(l) = r["label"].as_str()
            && !labels.contains(&l)
        {
            labels.push(l);
        }
    }
    if !labels.is_empty() {
        let by_label: serde_json::Map<String, Value> = labels
            .iter()
            .map(|&l| {
                let of = |k: &str| -> Vec<f64> {
                    rows.iter()
                        .filter(|r| r["label"].as_str() == Some(l))
                        .filter_map(|r| r[k].as_f64())
                        .collect()
                };
                let frames = of("frame_ms");
                (
                    l.to_string(),
                    json!({
                        "frames": frames.len(),
                        "median_frame_ms": median(frames),
                        "median_queue_wait_ms": median(of("queue_wait_ms")),
                        "median_gpu_ms": Some(of("gpu_ms")).filter(|v| !v.is_empty()).map(median),
                    }),
                )
            })
            .collect();
        summary.insert("by_label".into(), Value::Object(by_label));
    }
}

/// The worst error of the sampled frames, when any was sampled.
fn add_worst(summary: &mut serde_json::Map<String, Value>, rows: &[Value]) {
    let sampled: Vec<&Value> = rows.iter().filter_map(|r| r.get("accuracy")).collect();
    if !sampled.is_empty() {
        let worst = |k: &str| {
            sampled
                .iter()
                .filter_map(|a| a[k].as_f64())
                .fold(0.0, f64::max)
        };
        summary.insert("worst_mean_abs_255".into(), json!(worst("mean_abs_255")));
        summary.insert("worst_max_abs_255".into(), json!(worst("max_abs_255")));
        summary.insert("worst_flip_mean".into(), json!(worst("flip_mean")));
    }
}

/// Writes `report` as `<out_dir>/<name>.json` and `.csv`; returns their
/// paths.
pub(super) fn write(out_dir: &Path, name: &str, report: &Value) -> Result<(PathBuf, PathBuf)> {
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let json_path = out_dir.join(format!("{name}.json"));
    phong_engine::files::write_atomic(&json_path, serde_json::to_string_pretty(report)?.as_bytes())
        .with_context(|| format!("writing {}", json_path.display()))?;
    let csv_path = out_dir.join(format!("{name}.csv"));
    phong_engine::files::write_atomic(&csv_path, csv(report).as_bytes())
        .with_context(|| format!("writing {}", csv_path.display()))?;
    Ok((json_path, csv_path))
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// What the engine skipped over the run, and what that saved where it can
/// be counted: objects culled (and the draws batching saved), lights the
/// view's culling left out of the block, lights the bake took out of the
/// per-fragment loop, the light lists clusters kept short, the pipelines
/// built (the permutations a scene does not need are never built), and the
/// bytes uploaded beside what rewriting every object and light each frame
/// would write.
fn audit(run: &mut Run, rows: &[Value]) -> Value {
    let sum = |k: &str| rows.iter().filter_map(|r| r[k].as_f64()).sum::<f64>();
    let drawn = sum("objects_drawn");
    let culled = sum("objects_culled");
    let calls = sum("draw_calls");
    let block = |k: &str| {
        rows.iter()
            .filter_map(|r| r["light_block"][k].as_f64())
            .sum::<f64>()
    };
    let frames = rows.len().max(1) as f64;
    // Writing every object's transform and every light each frame instead
    // of what changed.
    let object_bytes = std::mem::size_of::<phong_engine::gpu_data::ObjectTransform>() as f64;
    let light_bytes = std::mem::size_of::<phong_engine::gather::GpuLight>() as f64;
    let full = (drawn + culled) * object_bytes + block("in_block") * light_bytes;
    let uploaded = sum("upload_bytes");
    let baked = run
        .world
        .get_resource::<phong_engine::lightmap::Lightmaps>()
        .is_some();
    let static_lights = run
        .world
        .query::<&Light>()
        .iter(&run.world)
        .filter(|l| l.enabled && matches!(l.mobility, Mobility::Static { .. }))
        .count();
    let r = run.world.resource::<Renderer>();
    let clusters = r.stats().light_clusters.map(|c| {
        json!({
            "clusters": c.clusters,
            "used_by_the_fragments": c.used,
            "longest_list": c.live_max,
            "mean_list": c.entries as f64 / c.clusters.max(1) as f64,
        })
    });
    json!({
        "objects_culled_fraction": culled / (drawn + culled).max(1.0),
        "objects_per_draw_call": drawn / calls.max(1.0),
        "lights_culled_by_range_per_frame": block("culled_by_range") / frames,
        "lights_dropped_for_capacity_per_frame": block("dropped_for_capacity") / frames,
        "lights_cut_by_distance_skip_per_frame": block("cut_by_distance_skip") / frames,
        "static_lights_baked_out_of_the_fragment_loop": if baked {
            static_lights.saturating_sub((block("mixed") / frames).round() as usize)
        } else {
            0
        },
        "light_clusters_last_frame": clusters,
        "pipelines_built": r.stats().pipelines,
        // Everything the engine wrote (light clusters, view data, composites
        // included) beside what writing every object's transform and the
        // whole light block each frame alone would have been.
        "upload_bytes": uploaded,
        "object_and_light_bytes_if_rewritten_each_frame": full,
    })
}

/// One CSV row per frame; accuracy columns empty where not sampled.
fn csv(report: &Value) -> String {
    let columns = [
        "frame",
        "transforms_ms",
        "gather_ms",
        "prepare_upload_ms",
        "record_submit_ms",
        "queue_wait_ms",
        "gpu_ms",
        "frame_ms",
        "upload_bytes",
        "upload_writes",
        "draw_calls",
        "objects_drawn",
        "objects_culled",
    ];
    let mut out = columns.join(",");
    out.push_str(",lights,mean_abs_255,max_abs_255,flip_mean\n");
    for r in report["per_frame"].as_array().into_iter().flatten() {
        let cells: Vec<String> = columns
            .iter()
            .map(|c| match &r[*c] {
                Value::Null => String::new(),
                v => v.to_string(),
            })
            .collect();
        out.push_str(&cells.join(","));
        let lights: Vec<String> = r["lights"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        out.push_str(&format!(",{}", lights.join(" ")));
        for k in ["mean_abs_255", "max_abs_255", "flip_mean"] {
            let v = &r["accuracy"][k];
            out.push(',');
            if !v.is_null() {
                out.push_str(&v.to_string());
            }
        }
        out.push('\n');
    }
    out
}
