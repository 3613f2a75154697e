//! The corridor benchmarks: bake throughput ([`bake`]), frame times of the
//! lighting configurations ([`frames`]), texel density against error
//! ([`density`]) and the long soak run ([`soak`], its chart in
//! [`soak_chart`](mod@soak_chart)), with what they share: the scene loaded
//! for a bake, the camera path and a configuration walked along it
//! ([`walk`]), medians.
//!
//! Each takes the scene path (`--scene`, the benchmark corridor by
//! default) and its command-line arguments, drives its own World and
//! Schedule, and returns its part of the JSON report to `main`, which
//! writes it.

use std::path::Path;

use anyhow::Result;
use bevy_ecs::schedule::Schedule;
use bevy_ecs::world::World;
use phong_engine::bake::BakeSettings;
use phong_engine::gpu::GpuContext;
use serde_json::{Value, json};

use crate::host::{open, require_static_geometry};

mod bake;
mod density;
mod frames;
mod soak;
mod soak_chart;
mod walk;

pub(crate) use bake::bench_bake;
pub(crate) use density::{DensityArgs, bench_density};
pub(crate) use frames::{FrameArgs, bench_frames};
pub(crate) use soak::{SoakArgs, bench_soak};
pub(crate) use soak_chart::soak_chart;

/// [`open`] for a bake: the scene must have static geometry; the schedule
/// has run once.
fn load(
    scene: &Path,
    ctx: Option<&GpuContext>,
    size: (u32, u32),
) -> Result<(World, Schedule, phong_engine::scene::LoadedScene)> {
    let (mut world, mut schedule, loaded) = open(scene, ctx, size)?;
    require_static_geometry(&mut world, scene)?;
    schedule.run(&mut world);
    Ok((world, schedule, loaded))
}

/// The scene's own bake settings.
fn bake_settings(loaded: &phong_engine::scene::LoadedScene) -> BakeSettings {
    loaded.bake.clone()
}

/// The median of `v` (sorted in place).
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median and mean of a list of seconds, in milliseconds.
fn stats_ms(times: &mut [f64]) -> Value {
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    json!({"median": median(times) * 1e3, "mean": mean * 1e3})
}
