//! Chart 3, `texel-density`: per density the scene was baked at, the
//! lightmapped frame's error against the per-fragment evaluation of the
//! same lights (visibility forced to 1), the bake's time and the
//! lightmaps' memory.
//!
//! Data comes from `texel_density.json` (its `Rebake` rows, through
//! `density_points`) or from `phong-bench density`, which hands its own
//! points to [`density`]; the chart goes to PNG and SVG through
//! [`super::draw::both`].

use std::path::Path;

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use super::draw::{both, captioned, legend, line_with_points, linear_panel, register_font};

/// Chart 3: lightmap texel density against the lightmapped frame's error
/// (mean and 99th percentile of the lit interior against the per-fragment
/// evaluation of the same lights, visibility forced to 1), the bake's time
/// and the lightmaps' memory. `points` carry `texels_per_metre`,
/// `error_mean`, `error_p99`, `bake_seconds`, `memory_bytes`.
pub(super) fn density_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    points: &[Value],
    caption: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let get = |p: &Value, k: &str| p[k].as_f64().unwrap_or(0.0);
    let x_max = points
        .iter()
        .map(|p| get(p, "texels_per_metre"))
        .fold(1.0, f64::max)
        * 1.05;
    let rest = captioned(root, caption)?;
    let panels = rest.split_evenly((1, 3));
    type Lines = Vec<(&'static str, &'static str, RGBColor)>;
    let sides: [(&str, Lines, f64); 3] = [
        (
            "error against per-fragment (codes of 255)",
            vec![
                ("error_mean", "mean over the lit interior", BLUE),
                ("error_p99", "99th percentile", RED),
            ],
            1.0,
        ),
        (
            "bake time (s)",
            vec![("bake_seconds", "whole bake, shadows traced", BLACK)],
            1.0,
        ),
        (
            "lightmap memory (MiB)",
            vec![(
                "memory_bytes",
                "every layer and the masks",
                RGBColor(0, 130, 60),
            )],
            1.0 / 1_048_576.0,
        ),
    ];
    for (panel, (y_desc, lines, scale)) in panels.iter().zip(sides) {
        let y_max = lines
            .iter()
            .flat_map(|(k, _, _)| points.iter().map(move |p| get(p, k) * scale))
            .fold(1e-9, f64::max)
            * 1.2;
        let mut c = linear_panel(panel, 0.0..x_max, 0.0..y_max, "texels per metre", y_desc)?;
        for (k, name, color) in lines {
            let data = points
                .iter()
                .map(|p| (get(p, "texels_per_metre"), get(p, k) * scale))
                .collect();
            line_with_points(&mut c, data, name, color)?;
        }
        legend(&mut c, SeriesLabelPosition::UpperLeft)?;
    }
    Ok(())
}

/// Draws chart 3 from density points as `stem`.png and `stem`.svg.
pub fn density(points: &[Value], stem: &Path, caption: &str) -> Result<()> {
    register_font()?;
    both(
        stem,
        (1200, 440),
        &|root| density_chart(root, points, caption),
        &|root| density_chart(root, points, caption),
    )
}

/// The density points of a texel-density script's report: per stretch,
/// the bake of its first frame and the lit-interior error of its sampled
/// frame.
pub(super) fn density_points(report: &Value) -> Vec<Value> {
    let mut out: Vec<Value> = Vec::new();
    for f in report["per_frame"].as_array().into_iter().flatten() {
        let (Some(bake), Some(err)) = (
            f.get("bake").filter(|b| b.is_object()),
            f["accuracy"]
                .get("lightmap_error")
                .filter(|e| e.is_object()),
        ) else {
            continue;
        };
        out.push(serde_json::json!({
            "texels_per_metre": bake["texels_per_metre"],
            "bake_seconds": bake["seconds"],
            "memory_bytes": bake["memory_bytes"],
            "error_mean": err["mean"],
            "error_p99": err["p99"],
        }));
    }
    out
}
