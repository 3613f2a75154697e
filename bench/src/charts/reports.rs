//! Reading the reports charts are drawn from: the JSON files of
//! `phong-bench run` and `phong-bench objects`, their labelled stretches,
//! per-stretch medians, and the provenance line every caption ends with.
//!
//! Data comes from the report files [`super::run`] names; the stretches and
//! medians go to the chart modules, the provenance to the captions.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use serde_json::Value;

/// One labelled stretch of a report: its frames' median time and the
/// accuracy of its sampled frame.
#[derive(Clone, Debug)]
pub(super) struct Stretch {
    pub(super) label: String,
    pub(super) median_ms: f64,
    pub(super) flip: Option<f64>,
    /// Largest absolute error of the sampled frame, codes of 255.
    pub(super) max_abs: Option<f64>,
}

pub(super) fn read(path: &Path) -> Result<Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a report", path.display()))
}

/// The labelled stretches of a report, in order of first appearance.
pub(super) fn stretches(report: &Value) -> Vec<Stretch> {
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
pub(super) fn stretch_medians(report: &Value, key: &str) -> BTreeMap<String, f64> {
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
pub(super) fn provenance(report: &Value) -> String {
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
