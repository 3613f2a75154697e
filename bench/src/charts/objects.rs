//! Chart 6, `objects`: the CPU time of a frame (schedule and
//! record/submit) idle, with the camera moving and with every object
//! moving, and the peak memory (the process's, and the program's own
//! heap), against the object count, all objects in view (log axes).
//!
//! Data comes from the report of `phong-bench objects` (its runs that see
//! every object); the chart is drawn onto the area [`super::draw::both`]
//! hands it in [`super::run`].

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use super::draw::{captioned, legend, line_with_points};

/// Chart 6: CPU time and memory against object count (log axes).
pub(super) fn objects_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    report: &Value,
    caption: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let runs: Vec<&Value> = report["objects"]["runs"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|r| r["sees"] == "all" && r["failed"].is_null())
        .collect();
    let x_range = (
        runs.iter().map(|r| count(r)).fold(f64::MAX, f64::min) * 0.7,
        runs.iter().map(|r| count(r)).fold(1.0, f64::max) * 1.4,
    );
    let rest = captioned(root, caption)?;
    let panels = rest.split_evenly((1, 2));
    cpu_panel(&panels[0], &runs, x_range)?;
    memory_panel(&panels[1], &runs, x_range)?;
    Ok(())
}

/// A run's object count.
fn count(r: &Value) -> f64 {
    r["count"].as_f64().unwrap_or(1.0)
}

/// The left panel: CPU time (schedule + record/submit) per kind of frame.
fn cpu_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[&Value],
    x_range: (f64, f64),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    // CPU time: schedule + record/submit, per kind of frame.
    let kinds = [
        ("idle", "nothing changes", BLUE),
        ("camera_moves", "the camera moves", RGBColor(0, 130, 60)),
        ("every_object_moves", "every object moves", RED),
    ];
    let ms = |r: &Value, k: &str| {
        r["frames"][k]["schedule_ms"].as_f64().unwrap_or(0.0)
            + r["frames"][k]["record_submit_ms"].as_f64().unwrap_or(0.0)
    };
    let y_max = runs
        .iter()
        .flat_map(|r| kinds.iter().map(move |k| ms(r, k.0)))
        .fold(1.0, f64::max)
        * 2.0;
    let mut c = ChartBuilder::on(area)
        .caption(
            "CPU time of a frame (schedule + record and submit)",
            ("sans-serif", 14),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (x_range.0..x_range.1).log_scale(),
            (0.01..y_max).log_scale(),
        )
        .map_err(|e| anyhow!("{e}"))?;
    c.configure_mesh()
        .x_desc("objects (log scale)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_desc("CPU ms per frame (log scale)")
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for (key, name, color) in kinds {
        let data: Vec<(f64, f64)> = runs
            .iter()
            .map(|r| (count(r), ms(r, key).max(0.01)))
            .collect();
        line_with_points(&mut c, data, name, color)?;
    }
    legend(&mut c, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}

/// The right panel: the process's peak memory and the program's own heap.
fn memory_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[&Value],
    x_range: (f64, f64),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    // Memory: the process's peak and the program's own heap.
    let mib = |r: &Value, k: &str| r[k].as_f64().unwrap_or(0.0) / 1_048_576.0;
    let y_max = runs
        .iter()
        .map(|r| mib(r, "peak_resident_bytes"))
        .fold(1.0, f64::max)
        * 2.0;
    let mut c = ChartBuilder::on(area)
        .caption("peak memory", ("sans-serif", 14))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((x_range.0..x_range.1).log_scale(), (0.5..y_max).log_scale())
        .map_err(|e| anyhow!("{e}"))?;
    c.configure_mesh()
        .x_desc("objects (log scale)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_desc("MiB (log scale)")
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for (key, name, color) in [
        (
            "peak_resident_bytes",
            "resident, the whole process (the driver included)",
            BLACK,
        ),
        (
            "peak_rust_heap_bytes",
            "the program's own heap (ECS and engine)",
            RGBColor(200, 120, 0),
        ),
    ] {
        let data: Vec<(f64, f64)> = runs
            .iter()
            .filter(|r| !r[key].is_null())
            .map(|r| (count(r), mib(r, key).max(0.5)))
            .collect();
        line_with_points(&mut c, data, name, color)?;
    }
    legend(&mut c, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}
