//! Chart 1, `accuracy-vs-time`: each stretch of the tessellation sweep (a
//! shading method at one tessellation) as a point, its median frame time
//! against its error from per-fragment Phong (FLIP mean), one series per
//! method, the Pareto front through the methods' points, the automatic
//! choice's stretches marked apart.
//!
//! Data comes from the [`Stretch`]es of `tessellation.json`
//! ([`super::reports`]); the chart is drawn onto the area
//! [`super::draw::both`] hands [`super::ScriptChart::draw`].

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::draw::{captioned, legend};
use super::reports::Stretch;

/// The points no other point beats on both time and error, by time.
fn pareto(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut sorted: Vec<(f64, f64)> = points.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut front: Vec<(f64, f64)> = Vec::new();
    for p in sorted {
        if front.last().is_none_or(|l| p.1 < l.1) {
            front.push(p);
        }
    }
    front
}

const METHODS: [(&str, &str, RGBColor); 3] = [
    ("flat", "flat", RGBColor(200, 120, 0)),
    ("gouraud", "Gouraud", RGBColor(0, 130, 60)),
    ("phong", "Phong (per fragment)", RGBColor(30, 70, 200)),
];

/// Chart 1: error against frame time per method and tessellation.
pub(super) fn accuracy_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    stretches: &[Stretch],
    caption: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let points: Vec<(String, f64, f64)> = stretches
        .iter()
        .filter_map(|s| Some((s.label.clone(), s.median_ms, s.flip?)))
        .collect();
    let x_max = points.iter().map(|p| p.1).fold(1.0, f64::max) * 1.1;
    let y_max = points.iter().map(|p| p.2).fold(1e-3, f64::max) * 1.15;
    let rest = captioned(root, caption)?;
    let mut c = ChartBuilder::on(&rest)
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(|e| anyhow!("{e}"))?;
    c.configure_mesh()
        .x_desc("median frame time (ms)")
        .y_desc("error vs per-fragment Phong (FLIP mean)")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    // The methods' points make the front; the automatic choice (a chooser
    // among them, not a method) is marked beside it.
    let front = pareto(
        &points
            .iter()
            .filter(|p| !is_auto(p))
            .map(|p| (p.1, p.2))
            .collect::<Vec<_>>(),
    );
    c.draw_series(LineSeries::new(
        front.clone(),
        ShapeStyle::from(&BLACK.mix(0.6)).stroke_width(1),
    ))
    .map_err(|e| anyhow!("{e}"))?
    .label("Pareto front (nothing both faster and more accurate)")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.mix(0.6)));
    draw_methods(&mut c, &points)?;
    draw_auto(&mut c, &points)?;
    legend(&mut c, SeriesLabelPosition::UpperRight)?;
    Ok(())
}

/// A point of the automatic choice (label "auto N"), not of a method.
fn is_auto(p: &(String, f64, f64)) -> bool {
    p.0.split_whitespace().next() == Some("auto")
}

/// The methods' points, a series per method, each with its tessellation
/// (segments) beside it.
fn draw_methods<DB: DrawingBackend>(
    c: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    points: &[(String, f64, f64)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for (key, name, color) in METHODS {
        let mine: Vec<&(String, f64, f64)> = points
            .iter()
            .filter(|p| p.0.split_whitespace().next() == Some(key))
            .collect();
        c.draw_series(
            mine.iter()
                .map(|p| Circle::new((p.1, p.2), 4, color.filled())),
        )
        .map_err(|e| anyhow!("{e}"))?
        .label(name)
        .legend(move |(x, y)| Circle::new((x + 8, y), 4, color.filled()));
        // Each point's tessellation (segments) beside it.
        c.draw_series(mine.iter().map(|p| {
            EmptyElement::at((p.1, p.2))
                + Text::new(
                    p.0.split_whitespace().nth(1).unwrap_or("").to_string(),
                    (7, -14),
                    ("sans-serif", 12).into_font().color(&color),
                )
        }))
        .map_err(|e| anyhow!("{e}"))?;
    }
    Ok(())
}

/// The automatic choice's points, marked apart, with their labels.
fn draw_auto<DB: DrawingBackend>(
    c: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    points: &[(String, f64, f64)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let auto: Vec<&(String, f64, f64)> = points.iter().filter(|p| is_auto(p)).collect();
    if !auto.is_empty() {
        let purple = RGBColor(140, 40, 160);
        c.draw_series(auto.iter().map(|p| {
            TriangleMarker::new((p.1, p.2), 7, ShapeStyle::from(&purple).stroke_width(2))
        }))
        .map_err(|e| anyhow!("{e}"))?
        .label("automatic choice per object (budget 8/255)")
        .legend(move |(x, y)| {
            TriangleMarker::new((x + 8, y), 6, ShapeStyle::from(&purple).stroke_width(2))
        });
        c.draw_series(auto.iter().map(|p| {
            EmptyElement::at((p.1, p.2))
                + Text::new(
                    p.0.split_whitespace().nth(1).unwrap_or("").to_string(),
                    (7, 4),
                    ("sans-serif", 12).into_font().color(&purple),
                )
        }))
        .map_err(|e| anyhow!("{e}"))?;
    }
    Ok(())
}
