//! Where the reports go and what every report carries: the default path
//! under the workspace's `target/bench/`, the atomic JSON write, and the
//! `machine` block (date, adapter, driver, CPU).
//!
//! The adapter comes from the [`GpuContext`] `main` opened; the reports
//! come from the benchmarks, through `main`'s dispatch, to disk and stdout.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use phong_engine::gpu::GpuContext;
use serde_json::{Value, json};

/// Where a report goes without `--out`: under the workspace's `target/bench/`
/// (never over a tracked file in `docs/`: a published report is refreshed
/// by naming it).
pub(crate) fn default_out(name: &str) -> PathBuf {
    phong_game::repository_root()
        .join("target/bench")
        .join(name)
}

/// Writes a JSON report atomically to `out` (its folder made) and prints it.
pub(crate) fn write_report(report: &Value, out: &Path) -> Result<()> {
    let text = serde_json::to_string_pretty(report)?;
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    phong_engine::files::write_atomic(out, text.as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    println!("{text}");
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// The adapter and the CPU, for every report.
pub(crate) fn machine(ctx: &GpuContext) -> Value {
    let info = &ctx.adapter_info;
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let days = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() / 86_400) as i64;
    json!({
        "date": crate::charts::civil_date(days),
        "adapter": info.name,
        "driver": format!("{} {}", info.driver, info.driver_info),
        "device_type": format!("{:?}", info.device_type),
        "backend": format!("{:?}", info.backend),
        "cpu": cpu,
        "threads": threads,
        "summary": format!("adapter {} ({} {}), {cpu}, {threads} threads", info.name, info.driver, info.driver_info),
    })
}
