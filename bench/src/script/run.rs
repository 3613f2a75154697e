//! The runner's state: a loaded script's World, Schedule and offscreen
//! target, the entities the timeline names, and one timed frame.
//!
//! [`Run::new`] opens the scene file with [`crate::open`] (the engine's
//! plugin installed into the runner's own Schedule), adds the systems that
//! stamp the instants between the engine's sets, and places the script's
//! camera. [`super::actions`] changes the World before each frame,
//! [`Run::frame`] runs and times it, [`super::measure`] reads what it did.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{Result, anyhow};
use bevy_ecs::component::Component;
use bevy_ecs::name::Name;
use bevy_ecs::prelude::{Entity, IntoScheduleConfigs, ResMut, Resource, Schedule, With, World};
use glam::DVec3;
use phong_engine::components::{Camera, Light, Transform};
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};
use phong_engine::lightmap::{LightClock, LightLayers};
use phong_engine::plugin::EngineSet;

use super::format::{CameraKey, Script};

/// The camera at frame `f`: the keys interpolated (held before the first
/// and after the last).
pub(super) fn camera_at(keys: &[CameraKey], f: usize) -> Option<Transform> {
    let first = keys.first()?;
    let mut a = first;
    let mut b = first;
    for k in keys {
        if k.frame <= f {
            a = k;
            b = k;
        } else {
            b = k;
            break;
        }
    }
    let t = if b.frame > a.frame {
        ((f - a.frame.min(f)) as f64 / (b.frame - a.frame) as f64).clamp(0.0, 1.0)
    } else {
        0.0
    };
    // a + (b - a) t, not glam's lerp (a (1 - t) + b t): a camera held
    // between two equal keys stays bit for bit where it is, so a still
    // view writes nothing.
    let mix = |a: DVec3, b: DVec3| a + (b - a) * t;
    let p = mix(a.position.dvec3(), b.position.dvec3());
    let at = mix(a.look_at.dvec3(), b.look_at.dvec3());
    Some(Transform::from_translation(p).looking_at(at, DVec3::Y))
}

/// The instants the runner's systems take between the engine's sets.
#[derive(Resource, Default)]
struct Stamps([Option<Instant>; 4]);

fn stamp<const K: usize>(mut s: ResMut<Stamps>) {
    s.0[K] = Some(Instant::now());
}

/// Milliseconds from stamp `a` to stamp `b`.
fn between(s: &Stamps, a: usize, b: usize) -> f64 {
    match (s.0[a], s.0[b]) {
        (Some(x), Some(y)) => y.saturating_duration_since(x).as_secs_f64() * 1e3,
        _ => 0.0,
    }
}

/// A loaded script, ready to run.
pub(super) struct Run {
    pub(super) world: World,
    pub(super) schedule: Schedule,
    pub(super) target: OffscreenTarget,
    pub(super) camera: Entity,
    pub(super) lights: std::collections::HashMap<String, Entity>,
    pub(super) objects: std::collections::HashMap<String, Entity>,
    /// Lights the script added.
    pub(super) added: Vec<Entity>,
    /// Objects the script added.
    pub(super) added_objects: Vec<Entity>,
    /// The current label.
    pub(super) label: Option<String>,
    /// The scene's bake settings (a `Rebake` changes the density only).
    pub(super) bake: phong_engine::lightmap::BakeSettings,
    /// The last `Rebake`'s report, until its frame's row takes it.
    pub(super) rebaked: Option<serde_json::Value>,
    /// A `Rebake` with visibility forced to 1 is applied: sampled frames
    /// also measure the lightmap against the same lights per fragment.
    pub(super) lightmap_error: bool,
    /// The renderer times the forward pass with timestamp queries.
    pub(super) gpu_timed: bool,
}

impl Run {
    /// Opens `scene` at `size` for `script`: the engine installed, the
    /// phase stamps added, the script's camera placed, the scene's lights
    /// and objects found by name, one frame scheduled (and the static
    /// lights baked when the script asks).
    pub(super) fn new(
        ctx: &GpuContext,
        script: &Script,
        scene: &Path,
        size: (u32, u32),
    ) -> Result<Self> {
        let (mut world, mut schedule, loaded) = crate::open(scene, Some(ctx), size)?;
        if script.bake {
            crate::require_static_geometry(&mut world, scene)?;
        }
        // The forward pass's GPU time where the device has timestamp
        // queries (else the report says the queue wait stands in for it).
        let gpu_timed = world.resource_mut::<Renderer>().set_gpu_timing(true);
        install_stamps(&mut world, &mut schedule);
        if world.get_resource::<LightClock>().is_none() {
            world.insert_resource(LightClock::default());
        }
        if world.get_resource::<LightLayers>().is_none() {
            world.insert_resource(LightLayers::default());
        }
        let camera = script_camera(&mut world, script, scene, &loaded)?;
        let lights = named::<Light>(&mut world);
        let objects = named::<phong_engine::components::Mesh>(&mut world);
        schedule.run(&mut world);
        if script.bake {
            phong_engine::bake::world::bake_world_now(&mut world, &loaded.bake)?;
        }
        let target = OffscreenTarget::new(ctx, size, wgpu::TextureFormat::Rgba8UnormSrgb);
        Ok(Self {
            world,
            schedule,
            target,
            camera,
            lights,
            objects,
            added: Vec::new(),
            added_objects: Vec::new(),
            label: None,
            bake: loaded.bake.clone(),
            rebaked: None,
            lightmap_error: false,
            gpu_timed,
        })
    }

    /// One frame: (transforms, gather, prepare, record + submit, queue
    /// wait) in ms, and the forward pass's GPU time where it is timed. The
    /// World's removal trackers are cleared after it, as bevy's App does
    /// each frame.
    pub(super) fn frame(&mut self, ctx: &GpuContext) -> Result<([f64; 5], Option<f64>)> {
        let start = Instant::now();
        self.schedule.run(&mut self.world);
        let scheduled = Instant::now();
        self.world.resource_mut::<Renderer>().render(
            &self.target.view,
            self.target.format,
            self.target.size,
        )?;
        let submitted = Instant::now();
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| anyhow!("waiting for the queue: {e}"))?;
        let done = Instant::now();
        let s = self.world.resource::<Stamps>();
        // The schedule's own work outside the sets (few systems) counts
        // with prepare.
        let transforms = between(s, 0, 1);
        let gather = between(s, 1, 2);
        let total = (scheduled - start).as_secs_f64() * 1e3;
        let gpu = self.world.resource_mut::<Renderer>().read_gpu_time_ms();
        self.world.clear_trackers();
        Ok((
            [
                transforms,
                gather,
                (total - transforms - gather).max(0.0),
                (submitted - scheduled).as_secs_f64() * 1e3,
                (done - submitted).as_secs_f64() * 1e3,
            ],
            gpu,
        ))
    }
}

/// Adds the systems that stamp the instants between the engine's sets.
fn install_stamps(world: &mut World, schedule: &mut Schedule) {
    world.init_resource::<Stamps>();
    schedule.add_systems((
        stamp::<0>.before(EngineSet::Transforms),
        stamp::<1>
            .after(EngineSet::Transforms)
            .before(EngineSet::Gather),
        stamp::<2>
            .after(EngineSet::Gather)
            .before(EngineSet::Prepare),
        stamp::<3>.after(EngineSet::Prepare),
    ));
}

/// The script's camera (the scene's when it gives no key): with keys, a
/// camera of its own at the first key, every scene camera made inactive.
fn script_camera(
    world: &mut World,
    script: &Script,
    scene: &Path,
    loaded: &phong_engine::scene::LoadedScene,
) -> Result<Entity> {
    Ok(if script.camera.is_empty() {
        let mut q = world.query::<(Entity, &Camera)>();
        q.iter(world)
            .find(|(_, c)| c.active)
            .map(|(e, _)| e)
            .ok_or_else(|| {
                anyhow!(
                    "{}: no active camera, and the script gives no camera key",
                    scene.display()
                )
            })?
    } else {
        for mut c in world.query::<&mut Camera>().iter_mut(world) {
            c.active = false;
        }
        let fov = loaded_fov(loaded);
        world
            .spawn((
                Camera::perspective(fov, 0.05, 500.0),
                camera_at(&script.camera, 0).expect("a key"),
            ))
            .id()
    })
}

/// The named entities with a `C`, by name.
fn named<C: Component>(world: &mut World) -> HashMap<String, Entity> {
    world
        .query_filtered::<(Entity, &Name), With<C>>()
        .iter(world)
        .map(|(e, n)| (n.as_str().to_string(), e))
        .collect()
}

/// The field of view of the scene's camera, radians (60 degrees when it
/// is orthographic).
fn loaded_fov(loaded: &phong_engine::scene::LoadedScene) -> f64 {
    match loaded.camera.camera.projection {
        phong_engine::components::Projection::Perspective { fov_y, .. } => fov_y,
        _ => 60f64.to_radians(),
    }
}
