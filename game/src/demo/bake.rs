//! The demo's lightmaps: loaded from the cache, or baked on a worker
//! thread while every light is live, then applied; baked lighting switched
//! on and off; a rebake of the World as it is now.
//!
//! Data comes from the World's static geometry and lights (collected for
//! the bake) and from the lightmap cache; it goes into the World (objects
//! `Lightmapped`, the `Lightmaps` and `AppliedBakeSettings` resources), into
//! the cache (a finished bake is stored) and into [`BakeStatus`] for the HUD.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;

use anyhow::{Context, Result};
use bevy_ecs::prelude::{Entity, With};
use phong_engine::bake::BakeSettings;
use phong_engine::bake::baker::BakeError;
use phong_engine::bake::world::{CollectedScene, apply, collect};
use phong_engine::components::StaticGeometry;
use phong_engine::lightmap::{BakeOutput, Lightmapped};

use super::Demo;

/// Where the lightmaps stand.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BakeStatus {
    /// No static geometry: nothing to bake.
    None,
    /// Baking on a worker thread: texels done and total; every light is
    /// live until the bake lands.
    Baking {
        /// Texels done.
        done: u64,
        /// Texels in all.
        total: u64,
    },
    /// Applied (from the cache or a bake of this run).
    Ready {
        /// Loaded from the cache.
        from_cache: bool,
    },
    /// The bake failed; every light stays live.
    Failed,
}

/// A bake running on a worker thread.
pub(super) struct PendingBake {
    progress: Arc<(AtomicU64, AtomicU64)>,
    cancel: Arc<AtomicBool>,
    settings: BakeSettings,
    thread: Option<JoinHandle<(CollectedScene, Result<BakeOutput, BakeError>)>>,
}

impl Demo {
    /// Loads the bake from the cache, or starts baking it on a worker
    /// thread.
    pub(super) fn start_bake(&mut self, settings: &BakeSettings) -> Result<()> {
        let any_static = self
            .world
            .query_filtered::<(), With<StaticGeometry>>()
            .iter(&self.world)
            .next()
            .is_some();
        if !any_static {
            self.status = BakeStatus::None;
            return Ok(());
        }
        let collected = collect(&mut self.world, settings);
        if let Some(output) = self.cache.load(&collected.scene.key)? {
            let output = Arc::new(output);
            self.baked = Some((collected, output, settings.clone()));
            self.apply_baked();
            self.status = BakeStatus::Ready { from_cache: true };
            return Ok(());
        }
        let progress = Arc::new((AtomicU64::new(0), AtomicU64::new(0)));
        let cancel = Arc::new(AtomicBool::new(false));
        let (p, c, s) = (progress.clone(), cancel.clone(), settings.clone());
        let thread = std::thread::Builder::new()
            .name("bake".into())
            .spawn(move || {
                let report = |done: u64, total: u64| {
                    p.0.fetch_max(done, Ordering::Relaxed);
                    p.1.store(total, Ordering::Relaxed);
                };
                let out = phong_engine::bake::baker::bake(&collected.scene, &s, &report, &c);
                (collected, out)
            })
            .context("starting the bake thread")?;
        self.pending = Some(PendingBake {
            progress,
            cancel,
            settings: settings.clone(),
            thread: Some(thread),
        });
        self.status = BakeStatus::Baking { done: 0, total: 0 };
        Ok(())
    }

    /// Applies a finished bake (stored in the cache first).
    pub(super) fn poll_bake(&mut self) {
        let Some(pending) = &mut self.pending else {
            return;
        };
        let done = pending.thread.as_ref().is_some_and(|t| t.is_finished());
        if !done {
            self.status = BakeStatus::Baking {
                done: pending.progress.0.load(Ordering::Relaxed),
                total: pending.progress.1.load(Ordering::Relaxed),
            };
            return;
        }
        let thread = pending.thread.take().expect("checked above");
        let settings = pending.settings.clone();
        self.pending = None;
        match thread.join() {
            Ok((collected, Ok(output))) => {
                if let Err(e) = self.cache.store(&output) {
                    log::warn!("the bake could not be cached: {e}");
                }
                self.baked = Some((collected, Arc::new(output), settings));
                if self.baked_on {
                    self.apply_baked();
                }
                self.status = BakeStatus::Ready { from_cache: false };
            }
            Ok((_, Err(e))) => {
                log::error!("the bake failed: {e}");
                self.status = BakeStatus::Failed;
            }
            Err(_) => {
                log::error!("the bake thread panicked");
                self.status = BakeStatus::Failed;
            }
        }
    }

    /// Waits for a running bake (headless runs and tests).
    pub fn finish_bake(&mut self) {
        if let Some(t) = self.pending.as_ref().and_then(|p| p.thread.as_ref()) {
            while !t.is_finished() {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
        }
        self.poll_bake();
    }

    /// The lightmaps' state.
    pub fn bake_status(&self) -> BakeStatus {
        self.status
    }

    /// Whether baked lighting is on (when a bake exists).
    pub fn baked_lighting(&self) -> bool {
        self.baked_on
    }

    /// Baked lighting on (static lights from the lightmaps) or off (every
    /// light per fragment).
    pub fn set_baked_lighting(&mut self, on: bool) {
        self.baked_on = on;
        match (&self.baked, on) {
            (Some(_), true) => self.apply_baked(),
            (Some(_), false) => {
                let objects: Vec<Entity> = self
                    .world
                    .query_filtered::<Entity, With<Lightmapped>>()
                    .iter(&self.world)
                    .collect();
                for e in objects {
                    self.world.entity_mut(e).remove::<Lightmapped>();
                }
                self.world
                    .remove_resource::<phong_engine::lightmap::Lightmaps>();
            }
            (None, _) => {}
        }
    }

    /// Applies the kept bake to the World (objects lightmapped, the
    /// `Lightmaps` resource and the settings the staleness check compares
    /// against).
    pub(super) fn apply_baked(&mut self) {
        if let Some((collected, output, settings)) = &self.baked {
            apply(&mut self.world, collected, output.clone());
            self.world
                .insert_resource(phong_engine::lightmap::AppliedBakeSettings(
                    settings.clone(),
                ));
        }
    }

    /// Whether the applied bake no longer matches the World (a baked light
    /// or static object was edited).
    pub fn bake_stale(&self) -> bool {
        self.world
            .get_resource::<phong_engine::lightmap::Lightmaps>()
            .is_some_and(|l| l.stale)
    }

    /// Bakes the World as it is now on a worker thread (the frame stays
    /// interactive, the old lightmaps stay until the new ones land). No-op
    /// while a bake runs.
    pub fn rebake(&mut self) -> Result<()> {
        if self.pending.is_some() {
            return Ok(());
        }
        let settings = self
            .world
            .get_resource::<phong_engine::lightmap::AppliedBakeSettings>()
            .map(|s| s.0.clone())
            .unwrap_or_else(|| self.bake_settings.clone());
        self.start_bake(&settings)
    }
}

impl Drop for Demo {
    fn drop(&mut self) {
        if let Some(p) = &mut self.pending {
            p.cancel.store(true, Ordering::Relaxed);
            if let Some(t) = p.thread.take() {
                let _ = t.join();
            }
        }
    }
}
