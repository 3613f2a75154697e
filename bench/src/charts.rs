//! `phong-bench chart`: charts from the scene scripts' reports.
//!
//! Reads the JSON reports `phong-bench run` wrote (default `target/bench/`)
//! and draws, as PNG and SVG (default into `docs/bench/`):
//! - `accuracy-vs-time`: from `tessellation.json`, each stretch of the sweep
//!   (a shading method at one tessellation) as a point, its median frame
//!   time against its error from per-fragment Phong (FLIP mean), one series
//!   per method, the Pareto front (no other point both faster and more
//!   accurate) drawn through the points on it, the automatic shading
//!   choice's stretches ("auto segments") marked apart;
//! - `lights-vs-time`: from `many_lights.json`, the median frame time against
//!   the number of lights, without ranges (every light per fragment) and with
//!   them (culled per screen cluster);
//! - `texel-density`: from `texel_density.json`, per density the scene was
//!   baked at (an event of the script), the lightmapped frame's error
//!   against the per-fragment evaluation of the same lights (visibility
//!   forced to 1), the bake's time and the lightmaps' memory;
//! - `light-layout`: from `light_layout.json`, the median frame time
//!   against the light count with the light block as an array of structs
//!   and as a structure of arrays;
//! - `distance-skip`: from `distance_skip.json`, each threshold of the
//!   distance skip as a point: the frame time it saves beside no skip
//!   against the error it costs (largest, and FLIP mean);
//! - `uniform-strategies`: from `uniform_strategies.json`, per situation
//!   (nothing changes, one light moves, the camera moves) a bar per light
//!   upload strategy: bytes written per frame and the CPU time of
//!   prepare/upload and record/submit;
//! - `light-switching`: from `light_switching.json`, per way of switching
//!   lights (enabled ones only, or every one with an active flag) the
//!   median frame time against the fraction switched on, and the bytes a
//!   switch writes;
//! - `objects`: from `phong-bench objects`' report, the CPU time of a frame
//!   (schedule and record/submit) idle, with the camera moving and with
//!   every object moving, and the peak memory (the process's, and the
//!   program's own heap), against the object count, all objects in view.
//!
//! Captions name the adapter, driver and date of the reports.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use serde_json::Value;

/// The command line of `chart`.
#[derive(clap::Args, Clone, Debug)]
pub struct ChartArgs {
    /// Where the reports of `phong-bench run` are.
    #[arg(long, default_value = "target/bench")]
    pub reports: PathBuf,
    /// Where the charts go (`docs/bench` to refresh the published ones).
    #[arg(long, default_value = "target/bench")]
    pub out: PathBuf,
    /// The report of `phong-bench objects` (frame time and memory against
    /// object count).
    #[arg(long, default_value = "docs/bench/objects.json")]
    pub objects: PathBuf,
}

/// One labelled stretch of a report: its frames' median time and the
/// accuracy of its sampled frame.
#[derive(Clone, Debug)]
struct Stretch {
    label: String,
    median_ms: f64,
    flip: Option<f64>,
    /// Largest absolute error of the sampled frame, codes of 255.
    max_abs: Option<f64>,
}

fn read(path: &Path) -> Result<Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a report", path.display()))
}

/// The labelled stretches of a report, in order of first appearance.
fn stretches(report: &Value) -> Vec<Stretch> {
    let mut order = Vec::new();
    let mut times: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut acc: BTreeMap<String, (f64, f64)> = BTreeMap::new();
    for f in report["per_frame"].as_array().into_iter().flatten() {
        let Some(label) = f["label"].as_str() else {
            continue;
        };
        if !times.contains_key(label) {
            order.push(label.to_string());
        }
        times
            .entry(label.into())
            .or_default()
            .push(f["frame_ms"].as_f64().unwrap_or(0.0));
        let a = &f["accuracy"];
        if let (Some(flip), Some(max)) = (a["flip_mean"].as_f64(), a["max_abs_255"].as_f64()) {
            acc.entry(label.into()).or_insert((flip, max));
        }
    }
    order
        .into_iter()
        .map(|label| {
            let mut t = times.remove(&label).unwrap_or_default();
            t.sort_by(f64::total_cmp);
            let median_ms = t.get(t.len() / 2).copied().unwrap_or(0.0);
            let a = acc.get(&label).copied();
            Stretch {
                label,
                median_ms,
                flip: a.map(|a| a.0),
                max_abs: a.map(|a| a.1),
            }
        })
        .collect()
}

/// The median of a per-frame column over each labelled stretch.
fn stretch_medians(report: &Value, key: &str) -> BTreeMap<String, f64> {
    let mut by: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for f in report["per_frame"].as_array().into_iter().flatten() {
        if let (Some(label), Some(v)) = (f["label"].as_str(), f[key].as_f64()) {
            by.entry(label.into()).or_default().push(v);
        }
    }
    by.into_iter()
        .map(|(k, mut v)| {
            v.sort_by(f64::total_cmp);
            (k, v[v.len() / 2])
        })
        .collect()
}

/// "adapter (driver), CPU, date" for captions: the date the run recorded
/// (`machine.date`), never the file's modification time (a checkout or a
/// copy moves that).
fn provenance(report: &Value) -> String {
    let date = report["machine"]["date"]
        .as_str()
        .unwrap_or("date not recorded");
    let m = &report["machine"];
    let adapter = m["adapter"].as_str().unwrap_or("unknown adapter");
    // The driver without the adapter's name and a repeated compiler note:
    // "llvmpipe Mesa 25.0.7 (LLVM 15.0.6)" -> "Mesa 25.0.7".
    let driver = m["driver"].as_str().unwrap_or_default();
    let first = adapter.split_whitespace().next().unwrap_or_default();
    let driver = driver
        .strip_prefix(first)
        .unwrap_or(driver)
        .split(" (")
        .next()
        .unwrap_or_default()
        .trim();
    format!(
        "{adapter}, {driver}, {}, {} threads, {date}",
        m["cpu"].as_str().unwrap_or("unknown CPU"),
        m["threads"]
    )
}

/// Days since 1970-01-01 as YYYY-MM-DD (proleptic Gregorian).
pub(crate) fn civil_date(days: i64) -> String {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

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

/// Registers the charts' font (plotters draws no text without one).
pub fn register_font() -> Result<()> {
    use plotters::style::FontStyle;
    plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        epaint_default_fonts::UBUNTU_LIGHT,
    )
    .map_err(|_| anyhow!("the chart font does not load"))
}

/// Writes RGB8 `pixels` of `size` as a PNG at `path`, atomically.
pub fn write_png(path: &Path, size: (u32, u32), pixels: Vec<u8>) -> Result<()> {
    let png = image::RgbImage::from_raw(size.0, size.1, pixels).context("chart buffer size")?;
    let mut bytes = Vec::new();
    png.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )?;
    phong_engine::files::write_atomic(path, &bytes)
        .with_context(|| format!("writing {}", path.display()))
}

/// Draws `body` into a PNG and an SVG of `size` at `stem`.png/.svg.
fn both(
    stem: &Path,
    size: (u32, u32),
    body: &dyn Fn(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
    svg_body: &dyn Fn(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    if let Some(dir) = stem.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let mut pixels = vec![0u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
        root.fill(&WHITE)?;
        body(&root)?;
        root.present()?;
    }
    let png_path = stem.with_extension("png");
    write_png(&png_path, size, pixels)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)?;
        svg_body(&root)?;
        root.present()?;
    }
    let svg_path = stem.with_extension("svg");
    phong_engine::files::write_atomic(&svg_path, svg.as_bytes())
        .with_context(|| format!("writing {}", svg_path.display()))?;
    eprintln!("wrote {} and {}", png_path.display(), svg_path.display());
    Ok(())
}

const METHODS: [(&str, &str, RGBColor); 3] = [
    ("flat", "flat", RGBColor(200, 120, 0)),
    ("gouraud", "Gouraud", RGBColor(0, 130, 60)),
    ("phong", "Phong (per fragment)", RGBColor(30, 70, 200)),
];

/// Writes `caption` in a strip at the top of `root` (30 pixels a line,
/// 18 more per extra line: words wrap where the line would pass the
/// area's width) and returns the area below it. Every chart's caption.
fn captioned<DB>(root: &DrawingArea<DB, Shift>, caption: &str) -> Result<DrawingArea<DB, Shift>>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let font = ("sans-serif", 15).into_font();
    let style = TextStyle::from(font.clone());
    let room = root.dim_in_pixel().0.saturating_sub(20);
    let mut lines: Vec<String> = Vec::new();
    for word in caption.split(' ') {
        let joined = match lines.last() {
            Some(line) => format!("{line} {word}"),
            None => word.to_string(),
        };
        let width = root
            .estimate_text_size(&joined, &style)
            .map_err(|e| anyhow!("{e}"))?
            .0;
        match lines.last_mut() {
            Some(line) if width <= room => *line = joined,
            _ => lines.push(word.to_string()),
        }
    }
    let (top, rest) = root.split_vertically(12 + 18 * lines.len().max(1) as i32);
    for (k, line) in lines.into_iter().enumerate() {
        top.draw(&Text::new(line, (10, 8 + 18 * k as i32), font.clone()))
            .map_err(|e| anyhow!("{e}"))?;
    }
    Ok(rest)
}

/// A panel with linear axes over `x` and `y`, its mesh drawn with the
/// axis descriptions (the side-by-side panels of charts 3, 4 and 5).
fn linear_panel<'a, DB>(
    area: &'a DrawingArea<DB, Shift>,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    x_desc: &str,
    y_desc: &str,
) -> Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
{
    let mut c = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x, y)
        .map_err(|e| anyhow!("{e}"))?;
    c.configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    Ok(c)
}

/// A series drawn as a line through its points, with a legend entry.
fn line_with_points<DB, X, Y>(
    c: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    data: Vec<(f64, f64)>,
    name: &str,
    color: RGBColor,
) -> Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    c.draw_series(LineSeries::new(data.clone(), color.stroke_width(2)))
        .map_err(|e| anyhow!("{e}"))?
        .label(name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
    c.draw_series(data.iter().map(|&p| Circle::new(p, 3, color.filled())))
        .map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// The legend box, in a corner.
fn legend<'a, DB, X, Y>(
    c: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    at: SeriesLabelPosition,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    c.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .position(at)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Chart 1: error against frame time per method and tessellation.
fn accuracy_chart<DB: DrawingBackend>(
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
    let is_auto = |p: &(String, f64, f64)| p.0.split_whitespace().next() == Some("auto");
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
    legend(&mut c, SeriesLabelPosition::UpperRight)?;
    Ok(())
}

/// Chart 2: frame time against the number of lights, log2 light axis.
/// The many-lights sweep's series: (label key, legend, colour).
const LIGHT_SERIES: [(&str, &str, RGBColor); 3] = [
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
const LAYOUT_SERIES: [(&str, &str, RGBColor); 2] = [
    (
        "ArrayOfStructs",
        "array of structs (default)",
        RGBColor(30, 70, 200),
    ),
    ("StructOfArrays", "structure of arrays", RED),
];

/// Frame time against the number of lights (log2 axis), a series per
/// label key ("key N" labels; `extra_lights` the scene's own, added to N).
fn lights_chart<DB: DrawingBackend>(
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
fn skip_chart<DB: DrawingBackend>(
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
fn uniform_chart<DB: DrawingBackend>(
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
fn switching_chart<DB: DrawingBackend>(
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

/// Chart 3: lightmap texel density against the lightmapped frame's error
/// (mean and 99th percentile of the lit interior against the per-fragment
/// evaluation of the same lights, visibility forced to 1), the bake's time
/// and the lightmaps' memory. `points` carry `texels_per_metre`,
/// `error_mean`, `error_p99`, `bake_seconds`, `memory_bytes`.
fn density_chart<DB: DrawingBackend>(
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
fn density_points(report: &Value) -> Vec<Value> {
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

/// Chart 6: CPU time and memory against object count (log axes).
fn objects_chart<DB: DrawingBackend>(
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
    let count = |r: &Value| r["count"].as_f64().unwrap_or(1.0);
    let x_range = (
        runs.iter().map(|r| count(r)).fold(f64::MAX, f64::min) * 0.7,
        runs.iter().map(|r| count(r)).fold(1.0, f64::max) * 1.4,
    );
    let rest = captioned(root, caption)?;
    let panels = rest.split_evenly((1, 2));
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
    let mut c = ChartBuilder::on(&panels[0])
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
    // Memory: the process's peak and the program's own heap.
    let mib = |r: &Value, k: &str| r[k].as_f64().unwrap_or(0.0) / 1_048_576.0;
    let y_max = runs
        .iter()
        .map(|r| mib(r, "peak_resident_bytes"))
        .fold(1.0, f64::max)
        * 2.0;
    let mut c = ChartBuilder::on(&panels[1])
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

/// A chart drawn from one script's report.
#[derive(Clone, Copy)]
enum ScriptChart {
    Accuracy,
    Lights,
    Layout,
    Density,
    Skip,
    Uniforms,
    Switching,
}

/// A script chart: the script (its report is `<script>.json`), the chart's
/// file stem and size, the chart, and its caption's own words (`{}` and
/// `{}` take the report's width and height).
type ScriptChartSpec = (
    &'static str,
    &'static str,
    (u32, u32),
    ScriptChart,
    &'static str,
);

/// Every script chart.
const SCRIPT_CHARTS: [ScriptChartSpec; 7] = [
    (
        "tessellation",
        "accuracy-vs-time",
        (1100, 620),
        ScriptChart::Accuracy,
        "Sphere and pillar at 8 to 256 segments (labels), {}x{}: error against frame time per method.",
    ),
    (
        "many_lights",
        "lights-vs-time",
        (1100, 620),
        ScriptChart::Lights,
        "Point lights at {}x{}: frame time against light count.",
    ),
    (
        "light_layout",
        "light-layout",
        (1100, 620),
        ScriptChart::Layout,
        "The light block as an array of structs or a structure of arrays ({}x{}, point lights, no range).",
    ),
    (
        "texel_density",
        "texel-density",
        (1200, 440),
        ScriptChart::Density,
        "Corridor lightmaps ({}x{}): texel density against error, bake time, memory.",
    ),
    (
        "distance_skip",
        "distance-skip",
        (1200, 520),
        ScriptChart::Skip,
        "Distance skip at thresholds t (128 falling-off point lights, {}x{}): error against time saved.",
    ),
    (
        "uniform_strategies",
        "uniform-strategies",
        (1200, 520),
        ScriptChart::Uniforms,
        "Light upload strategies (64 lights, {}x{}).",
    ),
    (
        "light_switching",
        "light-switching",
        (1200, 520),
        ScriptChart::Switching,
        "Switching lights: left out, or sent with an active flag ({}x{}).",
    ),
];

impl ScriptChart {
    fn draw<DB: DrawingBackend>(
        self,
        root: &DrawingArea<DB, Shift>,
        report: &Value,
        caption: &str,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        match self {
            Self::Accuracy => accuracy_chart(root, &stretches(report), caption),
            Self::Lights => {
                // The scene's own lights beside the ones the script adds.
                let scene_lights = report["per_frame"][0]["lights"]
                    .as_object()
                    .map_or(0, |m| {
                        m.values().filter_map(Value::as_u64).sum::<u64>() as usize
                    })
                    .saturating_sub(1);
                let s = stretches(report);
                lights_chart(root, &s, scene_lights, &LIGHT_SERIES, caption)
            }
            Self::Layout => lights_chart(root, &stretches(report), 3, &LAYOUT_SERIES, caption),
            Self::Density => density_chart(root, &density_points(report), caption),
            Self::Skip => skip_chart(root, &stretches(report), caption),
            Self::Uniforms => uniform_chart(root, report, caption),
            Self::Switching => switching_chart(root, report, caption),
        }
    }
}

/// Draws every chart whose report is there; an absent report is named and
/// skipped, a broken one is an error.
pub fn run(args: &ChartArgs) -> Result<()> {
    register_font()?;
    let mut drawn = 0;
    for (script, stem, size, chart, words) in SCRIPT_CHARTS {
        let path = args.reports.join(format!("{script}.json"));
        if !path.exists() {
            eprintln!(
                "{}: not there (phong-bench run assets/bench/{script}.ron)",
                path.display()
            );
            continue;
        }
        let report = read(&path)?;
        let words = words
            .replacen("{}", &report["size"][0].to_string(), 1)
            .replacen("{}", &report["size"][1].to_string(), 1);
        let caption = format!("{words} {}", provenance(&report));
        both(
            &args.out.join(stem),
            size,
            &|root| chart.draw(root, &report, &caption),
            &|root| chart.draw(root, &report, &caption),
        )?;
        drawn += 1;
    }
    if args.objects.exists() {
        let report = read(&args.objects)?;
        let caption = format!(
            "Many objects (one mesh, ten materials, 320x240, all in view). {}",
            provenance(&report)
        );
        both(
            &args.out.join("objects"),
            (1200, 520),
            &|root| objects_chart(root, &report, &caption),
            &|root| objects_chart(root, &report, &caption),
        )?;
        drawn += 1;
    } else {
        eprintln!(
            "{}: not there (phong-bench objects --out {})",
            args.objects.display(),
            args.objects.display()
        );
    }
    if drawn == 0 {
        return Err(anyhow!(
            "no report to chart in {} (run `phong-bench run assets/bench/*.ron` first)",
            args.reports.display()
        ));
    }
    Ok(())
}
