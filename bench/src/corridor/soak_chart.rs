//! The soak chart: resident memory and frame time against the frame number,
//! two panels under one title, drawn with plotters into a PNG.
//!
//! The samples come from the soak report ([`super::soak`]) with its
//! `machine` block; the PNG goes to `--chart` (default
//! `target/bench/soak.png`).

use std::path::Path;

use anyhow::{Context, Result};
use serde_json::Value;

use crate::charts;

/// Resident memory and frame time against the frame number.
pub(crate) fn soak_chart(report: &Value, path: &Path) -> Result<()> {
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
