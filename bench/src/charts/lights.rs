//! Charts 2 and 4, the light-count sweeps: `lights-vs-time` and
//! `light-layout` (median frame time against the light count, a series per
//! way of lighting or of laying out the light block) and `distance-skip`
//! (the skip's error against the frame time it saves, a point per
//! threshold).
//!
//! Data comes from the [`Stretch`]es of `many_lights.json`,
//! `light_layout.json` and `distance_skip.json` ([`super::reports`]); the
//! charts are drawn onto the area [`super::draw::both`] hands
//! [`super::ScriptChart::draw`].

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::draw::{captioned, legend, line_with_points, linear_panel};
use super::reports::Stretch;

/// The many-lights sweep's series: (label key, legend, colour).
pub(super) const LIGHT_SERIES: [(&str, &str, RGBColor); 3] = [
    ("unranged", "no range: every light per fragment", RED),
    (
        "ranged",
        "1.5 m hard range: culled per screen cluster",
        BLUE,
    ),
    (
        "baked",
        "static, baked: one lightmap sample (the scene's 3 per fragment)",
        RGBColor(20, 140, 60),
    ),
];

/// The light layout script's series.
pub(super) const LAYOUT_SERIES: [(&str, &str, RGBColor); 2] = [
    (
        "ArrayOfStructs",
        "array of structs (default)",
        RGBColor(30, 70, 200),
    ),
    ("StructOfArrays", "structure of arrays", RED),
];

/// Frame time against the number of lights (log2 axis), a series per
/// label key ("key N" labels; `extra_lights` the scene's own, added to N).
pub(super) fn lights_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    stretches: &[Stretch],
    extra_lights: usize,
    series: &[(&str, &str, RGBColor)],
    caption: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let parse = |s: &Stretch| -> Option<(String, f64, f64)> {
        let mut w = s.label.split_whitespace();
        let kind = w.next()?.to_string();
        let n: f64 = w.next()?.parse().ok()?;
        Some((kind, (n + extra_lights as f64).log2(), s.median_ms))
    };
    let points: Vec<(String, f64, f64)> = stretches.iter().filter_map(parse).collect();
    let x_max = points.iter().map(|p| p.1).fold(1.0, f64::max) + 0.5;
    let y_max = points.iter().map(|p| p.2).fold(1.0, f64::max) * 1.1;
    let rest = captioned(root, caption)?;
    let mut c = ChartBuilder::on(&rest)
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(1.5..x_max, 0.0..y_max)
        .map_err(|e| anyhow!("{e}"))?;
    c.configure_mesh()
        .x_desc("lights in the scene (log scale)")
        .y_desc("median frame time (ms)")
        .x_label_formatter(&|v| format!("{:.0}", 2f64.powf(*v)))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for &(key, name, color) in series {
        let mine: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.0 == key)
            .map(|p| (p.1, p.2))
            .collect();
        line_with_points(&mut c, mine, name, color)?;
    }
    legend(&mut c, SeriesLabelPosition::UpperLeft)?;
    Ok(())
}

/// Chart 4: the distance skip's error against the frame time it saves
/// (beside the stretch labelled "skip off"), a point per threshold, the
/// largest error and the FLIP mean side by side.
pub(super) fn skip_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    stretches: &[Stretch],
    caption: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let base = stretches
        .iter()
        .find(|s| s.label == "skip off")
        .map(|s| s.median_ms)
        .ok_or_else(|| anyhow!("the sweep has no stretch labelled `skip off`"))?;
    // (threshold, time saved %, max error, FLIP mean)
    let points: Vec<(String, f64, f64, f64)> = stretches
        .iter()
        .filter(|s| s.label != "skip off")
        .filter_map(|s| {
            let t = s.label.strip_prefix("skip ")?.to_string();
            Some((t, 100.0 * (1.0 - s.median_ms / base), s.max_abs?, s.flip?))
        })
        .collect();
    let x_lo = points.iter().map(|p| p.1).fold(0.0, f64::min) - 5.0;
    let x_hi = points.iter().map(|p| p.1).fold(10.0, f64::max) + 8.0;
    let rest = captioned(root, caption)?;
    let panels = rest.split_evenly((1, 2));
    let sides = [
        (
            "largest error (codes of 255)",
            "largest |GPU - reference| over the frame",
            RED,
        ),
        (
            "FLIP mean",
            "mean perceptual error (FLIP)",
            RGBColor(30, 70, 200),
        ),
    ];
    for (i, (y_desc, name, color)) in sides.into_iter().enumerate() {
        let y = |p: &(String, f64, f64, f64)| if i == 0 { p.2 } else { p.3 };
        let y_max = points.iter().map(y).fold(1e-3, f64::max) * 1.15;
        let mut c = linear_panel(
            &panels[i],
            x_lo..x_hi,
            0.0..y_max,
            "frame time saved against no skip (%)",
            y_desc,
        )?;
        line_with_points(
            &mut c,
            points.iter().map(|p| (p.1, y(p))).collect(),
            name,
            color,
        )?;
        // Each point's threshold beside it.
        c.draw_series(points.iter().enumerate().map(|(k, p)| {
            // Alternately above and below: neighbours crowd at small t.
            EmptyElement::at((p.1, y(p)))
                + Text::new(
                    format!("t = {}", p.0),
                    (6, if k % 2 == 0 { -16 } else { 4 }),
                    ("sans-serif", 11).into_font().color(&color),
                )
        }))
        .map_err(|e| anyhow!("{e}"))?;
        legend(&mut c, SeriesLabelPosition::UpperLeft)?;
    }
    Ok(())
}
