//! Shared drawing: the chart font, writing a chart as PNG and SVG, and
//! the pieces every chart is built of (the wrapped caption, a panel with
//! linear axes, a series as a line through points, the legend box).
//!
//! The chart modules ([`super::accuracy`], [`super::lights`],
//! [`super::uploads`], [`super::density`](mod@super::density),
//! [`super::objects`]) draw with these onto the areas [`both`] hands them;
//! the files go where the caller names (`docs/bench/` for the published
//! charts).

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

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
pub(super) fn both(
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

/// Writes `caption` in a strip at the top of `root` (30 pixels a line,
/// 18 more per extra line: words wrap where the line would pass the
/// area's width) and returns the area below it. Every chart's caption.
pub(super) fn captioned<DB>(
    root: &DrawingArea<DB, Shift>,
    caption: &str,
) -> Result<DrawingArea<DB, Shift>>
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
pub(super) fn linear_panel<'a, DB>(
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
pub(super) fn line_with_points<DB, X, Y>(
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
pub(super) fn legend<'a, DB, X, Y>(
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
