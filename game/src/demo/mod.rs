//! The corridor demo as a host of the engine: a scene file spawned into the
//! host's World, the player ([`crate::walk`]) driving the active camera,
//! the flashlight following the view, patrol lights moving, and the
//! toggles a player uses (shading method, baked against every light live,
//! flashlight, lamp bank).
//!
//! Data comes from the scene file (geometry, materials, lights, layers), from
//! the demo's level file ([`DemoLevel`]: walk, lamp bank, patrols), and
//! from the lightmap cache, or from a bake that runs on a worker thread
//! while the corridor is lit live; each frame's input comes from the window
//! ([`crate::window`]) or from the scripted walk of `--headless`
//! ([`Autopilot`]). Data goes into the World's components and resources
//! (camera and light transforms, `Light::enabled`, `LightLayers`,
//! `RenderSettings::shading_override`, the bake's `Lightmaps`); the engine's
//! systems and `Renderer::record` turn them into the frame in the host's
//! encoder. The demo uses only the engine's public API.
//!
//! This module holds the [`Demo`] itself and its frame (`update`, `pose`,
//! `record`); its parts, each an `impl Demo` or the types it uses:
//!
//! - `level`: the level file ([`DemoLevel`]: walk, bank, patrols, fittings);
//! - `setup`: building the demo from a scene (the constructors, the
//!   player's start, the walls' triangles);
//! - `place`: patrols and fittings, and placing camera and lights each frame;
//! - `bake`: the lightmaps, from the cache or a bake on a worker thread;
//! - `toggles`: the keys' switches (shading method, debug view, flashlight,
//!   lamp bank, shader reload);
//! - `rear`: the rear-view camera and its strip;
//! - `readout`: what the HUD reads (light statistics, the crosshair's pick);
//! - `autopilot`: the headless mode's scripted walk.

mod autopilot;
mod bake;
mod level;
mod place;
mod readout;
mod rear;
mod setup;
mod toggles;

pub use autopilot::Autopilot;
pub use bake::BakeStatus;
pub use level::{DemoLevel, Fitting, PatrolPath};
pub use readout::LightStats;
pub use rear::rear_viewport;
pub use setup::level_triangles;
pub use toggles::ShadingMode;

use bake::PendingBake;
use place::{FittingPart, Patrol};

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Result;
use bevy_ecs::change_detection::DetectChangesMut;
use bevy_ecs::prelude::{Entity, World};
use bevy_ecs::schedule::Schedule;
use phong_engine::auto_shading::AutoShading;
use phong_engine::bake::BakeSettings;
use phong_engine::bake::cache::BakeCache;
use phong_engine::bake::world::CollectedScene;
use phong_engine::components::{ExtraView, RenderSettings};
use phong_engine::gpu::Renderer;
use phong_engine::lightmap::BakeOutput;

use crate::walk::{Body, Player, WalkInput, WalkSettings, Walls};

/// The demo's scene file, relative to the repository root: the generated
/// demo level (`assets/level/`, from `phong_corridor::level`). The
/// benchmark corridor (`assets/scenes/corridor.ron`) plays too.
pub const DEMO_SCENE: &str = "assets/scenes/level.ron";

/// The demo's lightmap cache, relative to the repository root.
pub const DEMO_CACHE: &str = ".phong-cache/lightmaps";

/// [`DEMO_SCENE`] in the repository the demo runs from
/// ([`crate::repository_root`]), whatever the current directory.
pub fn demo_scene() -> PathBuf {
    crate::repository_root().join(DEMO_SCENE)
}

/// [`DEMO_CACHE`] in the repository the demo runs from.
pub fn demo_cache() -> PathBuf {
    crate::repository_root().join(DEMO_CACHE)
}

/// The demo: World, Schedule, player and toggles.
pub struct Demo {
    /// The host's World (the engine installed, the scene spawned).
    pub world: World,
    /// The host's Schedule (the engine's systems).
    pub schedule: Schedule,
    /// The player.
    pub player: Player,
    /// The player's body.
    pub body: Body,
    /// Walking speeds.
    pub walk: WalkSettings,
    /// The level's walls (from its static geometry).
    pub walls: Walls,
    camera: Entity,
    /// The rear-view camera (an extra view drawn into a strip at the top
    /// of the frame) while it is on.
    rear: Option<Entity>,
    flashlight: Option<Entity>,
    patrols: Vec<Patrol>,
    fittings: Vec<FittingPart>,
    /// Seconds since the start (drives patrols and flicker).
    seconds: f64,
    /// The applied bake, kept to switch baked lighting back on.
    baked: Option<(CollectedScene, Arc<BakeOutput>, BakeSettings)>,
    baked_on: bool,
    pending: Option<PendingBake>,
    status: BakeStatus,
    cache: BakeCache,
    /// The scene's bake settings (after the constructor's edit).
    bake_settings: BakeSettings,
    /// The scene file.
    pub scene: PathBuf,
    /// The level file's walk, bank and patrols.
    level: DemoLevel,
    /// The automatic choice's settings the `M` cycle turns on: the scene's
    /// own (`render: (shading: Auto(...))`) or the engine's defaults.
    auto_settings: AutoShading,
}

impl Demo {
    /// One frame of simulation: the player steps, lights follow, the
    /// engine's schedule runs (its uploads included). `seconds` is the
    /// frame's duration.
    pub fn update(&mut self, input: &WalkInput, seconds: f64) {
        self.poll_bake();
        self.player
            .step(input, seconds, &self.walls, &self.body, &self.walk);
        if seconds.is_finite() && seconds > 0.0 {
            self.seconds += seconds.min(self.walk.max_frame_seconds);
        }
        self.place();
        self.schedule.run(&mut self.world);
        // As bevy's App does each frame: removal events (a despawned light
        // or mesh) are kept for one more frame, then dropped.
        self.world.clear_trackers();
    }

    /// Puts the player at `player` and the clock at `seconds` (a scripted
    /// path's pose); the next `update` places camera and lights there.
    pub fn pose(&mut self, player: Player, seconds: f64) {
        self.player = player;
        if seconds.is_finite() {
            self.seconds = seconds.max(0.0);
        }
    }

    /// Records the frame into the host's encoder and target (of `size`;
    /// a new size is prepared first).
    pub fn record(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        size: (u32, u32),
    ) -> Result<()> {
        // A target of a new size (a resized window): the views and their
        // draw lists are prepared again for it before recording.
        let settings = *self.world.resource::<RenderSettings>();
        let mut resized = false;
        if (settings.width, settings.height) != size {
            let mut s = self.world.resource_mut::<RenderSettings>();
            (s.width, s.height) = size;
            resized = true;
        }
        let mirror = rear_viewport(size);
        if let Some(rear) = self.rear
            && let Some(mut v) = self.world.get_mut::<ExtraView>(rear)
        {
            let want = ExtraView {
                width: mirror.width,
                height: mirror.height,
            };
            resized |= *v != want;
            v.set_if_neq(want);
        }
        if resized {
            self.schedule.run(&mut self.world);
        }
        let mut renderer = self.world.resource_mut::<Renderer>();
        renderer.record(encoder, target, format, size)?;
        if let Some(rear) = self.rear {
            renderer.record_view(encoder, rear, target, format, size, Some(mirror))?;
        }
        Ok(())
    }
}
