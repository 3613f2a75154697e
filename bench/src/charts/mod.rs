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
//!
//! # Modules
//!
//! This file holds the command line of `chart`, the table of script charts
//! and [`run`], which draws every chart whose report is there; the steps
//! live in private submodules: `reports` (reading reports, their labelled
//! stretches, the captions' provenance), `draw` (the font, PNG and SVG
//! output, captions, panels, series and legends), and one module per chart
//! family: `accuracy`, `lights` (light count, layout, distance skip),
//! `uploads` (upload strategies, light switching), `density` and
//! `objects`.

mod accuracy;
mod density;
mod draw;
mod lights;
mod objects;
mod reports;
mod uploads;

use std::path::PathBuf;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use accuracy::accuracy_chart;
pub use density::density;
use density::{density_chart, density_points};
use draw::both;
pub use draw::{register_font, write_png};
use lights::{LAYOUT_SERIES, LIGHT_SERIES, lights_chart, skip_chart};
use objects::objects_chart;
pub(crate) use reports::civil_date;
use reports::{provenance, read, stretches};
use uploads::{switching_chart, uniform_chart};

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
