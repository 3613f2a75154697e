//! Chart 5, the light block's uploads: `uniform-strategies` (per
//! situation a bar per upload strategy: bytes written per frame, CPU time
//! of prepare/upload and record/submit) and `light-switching` (per way of
//! switching lights, the frame time against the fraction switched on, and
//! the bytes a switch writes).
//!
//! Data comes from the per-frame rows of `uniform_strategies.json` and
//! `light_switching.json` (medians per stretch, [`super::reports`]); the
//! charts are drawn onto the area [`super::draw::both`] hands
//! [`super::ScriptChart::draw`].

use std::collections::BTreeMap;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use super::draw::{captioned, legend, line_with_points, linear_panel};
use super::reports::stretch_medians;

/// The uniform strategies' script: (label key, legend) per strategy.
const STRATEGIES: [(&str, &str, RGBColor); 3] = [
    (
        "Changed",
        "only what changed (default)",
        RGBColor(30, 70, 200),
    ),
    (
        "WholeEveryFrame",
        "whole block every frame",
        RGBColor(0, 130, 60),
    ),
    (
        "PerLightEveryFrame",
        "each light its own write, every frame",
        RED,
    ),
];

/// The uniform strategies' situations: (label key, axis name).
const SITUATIONS: [(&str, &str); 3] = [
    ("idle", "nothing changes"),
    ("one_light", "one light moves"),
    ("camera", "the camera moves"),
];

/// Chart 5: per situation, a bar per light upload strategy: bytes written
/// per frame, and the CPU time of prepare/upload plus record/submit.
pub(super) fn uniform_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    report: &Value,
    caption: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let bytes = stretch_medians(report, "upload_bytes");
    let prepare = stretch_medians(report, "prepare_upload_ms");
    let record = stretch_medians(report, "record_submit_ms");
    let rest = captioned(root, caption)?;
    let panels = rest.split_evenly((1, 2));
    let value = |panel: usize, label: &str| -> f64 {
        if panel == 0 {
            bytes.get(label).copied().unwrap_or(0.0) / 1024.0
        } else {
            prepare.get(label).copied().unwrap_or(0.0) + record.get(label).copied().unwrap_or(0.0)
        }
    };
    for (panel, y_desc) in [
        "KiB written to the GPU per frame (median)",
        "CPU ms: prepare/upload + record/submit (median)",
    ]
    .into_iter()
    .enumerate()
    {
        let y_max = SITUATIONS
            .iter()
            .flat_map(|(sit, _)| {
                STRATEGIES
                    .iter()
                    .map(move |(st, _, _)| format!("{st} {sit}"))
            })
            .map(|l| value(panel, &l))
            .fold(0.01, f64::max)
            * 1.25;
        let mut c = ChartBuilder::on(&panels[panel])
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5..SITUATIONS.len() as f64 - 0.5, 0.0..y_max)
            .map_err(|e| anyhow!("{e}"))?;
        c.configure_mesh()
            .disable_x_mesh()
            .x_labels(SITUATIONS.len())
            .x_label_formatter(&|v| {
                SITUATIONS
                    .get(v.round() as usize)
                    .filter(|_| (v - v.round()).abs() < 0.01)
                    .map_or(String::new(), |s| s.1.to_string())
            })
            .y_desc(y_desc)
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        for (k, (st, name, color)) in STRATEGIES.into_iter().enumerate() {
            let x0 = |i: usize| i as f64 - 0.36 + k as f64 * 0.24;
            c.draw_series(SITUATIONS.iter().enumerate().map(|(i, (sit, _))| {
                let v = value(panel, &format!("{st} {sit}"));
                Rectangle::new([(x0(i), 0.0), (x0(i) + 0.22, v)], color.filled())
            }))
            .map_err(|e| anyhow!("{e}"))?
            .label(name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()));
        }
        legend(&mut c, SeriesLabelPosition::UpperLeft)?;
    }
    Ok(())
}

/// The light switching script's modes: (label key, legend).
const SWITCHING: [(&str, &str, RGBColor); 2] = [
    (
        "EnabledOnly",
        "enabled lights only (default)",
        RGBColor(30, 70, 200),
    ),
    ("ActiveFlag", "every light, with an active flag", RED),
];

/// Chart 5, the switching half: per mode, the median frame time against
/// the fraction of the lights switched on, and the bytes written on the
/// frame the fraction changes to that value.
pub(super) fn switching_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    report: &Value,
    caption: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let times = stretch_medians(report, "frame_ms");
    // The first frame of each stretch is the one the switch happens on.
    let mut switch_bytes: BTreeMap<String, f64> = BTreeMap::new();
    for f in report["per_frame"].as_array().into_iter().flatten() {
        if let Some(label) = f["label"].as_str() {
            switch_bytes
                .entry(label.into())
                .or_insert(f["upload_bytes"].as_f64().unwrap_or(0.0));
        }
    }
    let series = |m: &BTreeMap<String, f64>, mode: &str, skip_first: bool| -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = m
            .iter()
            .filter_map(|(label, &y)| {
                let (key, frac) = label.split_once(' ')?;
                let frac: f64 = frac.parse().ok()?;
                (key == mode && !(skip_first && frac == 1.0)).then_some((frac, y))
            })
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v
    };
    let rest = captioned(root, caption)?;
    let panels = rest.split_evenly((1, 2));
    let panel_data = [
        (&times, "median frame time (ms)", false, 1.0),
        (
            &switch_bytes,
            "KiB written on the frame of the switch",
            true,
            1.0 / 1024.0,
        ),
    ];
    for (i, (data, y_desc, skip_first, scale)) in panel_data.into_iter().enumerate() {
        let all: Vec<Vec<(f64, f64)>> = SWITCHING
            .iter()
            .map(|(mode, _, _)| {
                series(data, mode, skip_first)
                    .into_iter()
                    .map(|(x, y)| (x, y * scale))
                    .collect()
            })
            .collect();
        let y_max = all.iter().flatten().map(|p| p.1).fold(0.01, f64::max) * 1.2;
        let mut c = linear_panel(
            &panels[i],
            0.0..1.05,
            0.0..y_max,
            "fraction of the 64 added lights switched on",
            y_desc,
        )?;
        for ((_, name, color), data) in SWITCHING.into_iter().zip(all) {
            line_with_points(&mut c, data, name, color)?;
        }
        legend(&mut c, SeriesLabelPosition::UpperLeft)?;
    }
    Ok(())
}
