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

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;

use anyhow::{Context, Result, anyhow};
use bevy_ecs::change_detection::DetectChangesMut;
use bevy_ecs::name::Name;
use bevy_ecs::prelude::{Entity, With, World};
use bevy_ecs::schedule::Schedule;
use bevy_ecs::system::RunSystemOnce;
use glam::{DQuat, DVec2, DVec3, Vec3};
use phong_engine::auto_shading::{AutoShaded, AutoShading, ChoiceSummary};
use phong_engine::bake::BakeSettings;
use phong_engine::bake::baker::BakeError;
use phong_engine::bake::cache::BakeCache;
use phong_engine::bake::world::{CollectedScene, apply, collect};
use phong_engine::components::{
    Camera, ExtraView, GlobalTransform, Light, Mesh, PhongMaterial, RenderSettings, ShadingMethod,
    StaticGeometry, Transform,
};
use phong_engine::gpu::{GpuContext, Renderer, Viewport};
use phong_engine::lightmap::{BakeOutput, LayerWeight, LightClock, LightLayers, Lightmapped};
use phong_engine::plugin::PhongPlugin;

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

/// What the demo reads with a scene, from the file of the same name in the
/// `demo` folder beside the scene's folder (`assets/scenes/level.ron` ->
/// `assets/demo/level.ron`; every field optional, the file too): the
/// headless walk, the lamp bank the bank key switches, and the lights that
/// patrol.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemoLevel {
    /// Waypoints (x, z, metres) of the scripted walk, from the player's
    /// start (the active camera).
    pub walk: Vec<[f64; 2]>,
    /// The light layer (a group of the scene's `light_layers`) the bank key
    /// switches.
    pub bank: Option<String>,
    /// Lights that move back and forth.
    pub patrols: Vec<PatrolPath>,
    /// Lamp fittings whose emission follows a light layer's weight (a
    /// bank switched off goes dark, a flickering lamp's fitting flickers).
    pub fittings: Vec<Fitting>,
}

/// Emissive geometry that follows a light layer: every primitive of the
/// named glTF mesh has its material's emission scaled by the layer's
/// weight each frame.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fitting {
    /// The glTF mesh's name.
    pub mesh: String,
    /// A group of the scene's `light_layers`.
    pub layer: String,
}

/// A fitting's primitive with its emission as loaded.
#[derive(Clone, Copy, Debug)]
struct FittingPart {
    entity: Entity,
    emission: Vec3,
    layer: usize,
}

/// A patrol: the named light moves from where the scene puts it to `to`
/// and back.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatrolPath {
    /// The light's name.
    pub light: String,
    /// The far end, world space, metres.
    pub to: [f64; 3],
    /// Seconds for one way.
    pub seconds: f64,
}

impl DemoLevel {
    /// The level file of `scene`: `../demo/<file name>` from its folder.
    pub fn path(scene: &Path) -> PathBuf {
        let name = scene.file_name().unwrap_or_default();
        // The folder above the scene's, lexically (`..` only where the
        // scene's folder is the current one).
        let up = match scene.parent() {
            Some(d) if !d.as_os_str().is_empty() => {
                d.parent().map_or(d.join(".."), Path::to_path_buf)
            }
            _ => PathBuf::from(".."),
        };
        up.join("demo").join(name)
    }

    /// Reads the level file of `scene` (none: nothing to walk, no bank, no
    /// patrol). Errors name the file and the field.
    pub fn load(scene: &Path) -> Result<Self> {
        let path = Self::path(scene);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Self::default()),
            Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        };
        let level: Self = ron::from_str(&text).map_err(|e| anyhow!("{}:{e}", path.display()))?;
        for p in &level.patrols {
            let finite = p.to.iter().all(|v| v.is_finite());
            if !(finite && p.seconds.is_finite() && p.seconds > 0.0) {
                return Err(anyhow!(
                    "{}: patrol of {:?}: `to` must be finite and `seconds` positive",
                    path.display(),
                    p.light
                ));
            }
        }
        if let Some(w) = level.walk.iter().find(|w| !w.iter().all(|v| v.is_finite())) {
            return Err(anyhow!(
                "{}: walk: waypoint {w:?} is not finite",
                path.display()
            ));
        }
        Ok(level)
    }
}

/// A patrol light's back-and-forth path.
#[derive(Clone, Copy, Debug)]
struct Patrol {
    entity: Entity,
    from: DVec3,
    to: DVec3,
    /// Seconds for one way.
    seconds: f64,
}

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

/// Lights by how they reach the frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LightStats {
    /// Static lights in the applied bake (their diffuse in a lightmap).
    pub baked: usize,
    /// Of those, Mixed lights (specular per fragment under their mask).
    pub mixed: usize,
    /// Lights evaluated in full per fragment this frame (with a bake, the
    /// dynamic lights and static ones the bake lacks; without, all).
    pub live: usize,
    /// Enabled lights the gather culled for this view (out of range of it).
    pub culled: usize,
}

/// A bake running on a worker thread.
struct PendingBake {
    progress: Arc<(AtomicU64, AtomicU64)>,
    cancel: Arc<AtomicBool>,
    settings: BakeSettings,
    thread: Option<JoinHandle<(CollectedScene, Result<BakeOutput, BakeError>)>>,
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

/// What the `M` key cycles through: one method for every object, or the
/// automatic choice per object.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShadingMode {
    /// Every object flat.
    Flat,
    /// Every object Gouraud.
    Gouraud,
    /// Every object Phong.
    Phong,
    /// Gouraud or Phong per object (`phong_engine::auto_shading`).
    Auto,
}

impl ShadingMode {
    /// The one method of this mode (`None`: the automatic choice).
    pub fn method(self) -> Option<ShadingMethod> {
        match self {
            Self::Flat => Some(ShadingMethod::Flat),
            Self::Gouraud => Some(ShadingMethod::Gouraud),
            Self::Phong => Some(ShadingMethod::Phong),
            Self::Auto => None,
        }
    }
}

impl From<ShadingMethod> for ShadingMode {
    fn from(m: ShadingMethod) -> Self {
        match m {
            ShadingMethod::Flat => Self::Flat,
            ShadingMethod::Gouraud => Self::Gouraud,
            ShadingMethod::Phong => Self::Phong,
        }
    }
}

/// Where the rear-view camera draws in a target of `size`: a strip 3/10 of
/// its width, 3.5 times as wide as high, centred at the top.
pub fn rear_viewport(size: (u32, u32)) -> Viewport {
    let width = (size.0 * 3 / 10).clamp(1, size.0.max(1));
    let height = ((width as f64 / 3.5) as u32).clamp(1, size.1.max(1));
    Viewport {
        x: (size.0 - width) / 2,
        y: (size.1 / 40).min(size.1 - height),
        width,
        height,
    }
}

/// The player's start: the active camera's position and heading.
fn player_at_camera(world: &mut World, body: &Body) -> Option<(Entity, Player)> {
    let mut q = world.query::<(Entity, &Camera, &GlobalTransform)>();
    let (e, _, g) = q.iter(world).find(|(_, c, _)| c.active)?;
    let eye = g.translation();
    let forward = g.0.transform_vector3(DVec3::NEG_Z);
    let yaw = (-forward.x).atan2(-forward.z);
    let feet = eye - DVec3::Y * body.eye_height;
    Some((e, Player::new(feet, yaw)))
}

/// The triangles of every mesh in the World, world space: the level the
/// player collides with (static geometry and the props present when the
/// demo starts).
pub fn level_triangles(world: &mut World) -> Vec<[DVec3; 3]> {
    let mut q = world.query::<(&Mesh, &GlobalTransform)>();
    let mut out = Vec::new();
    for (mesh, g) in q.iter(world) {
        let m = &mesh.0;
        let p = |i: u32| {
            g.0.transform_point3(glam::Vec3::from_array(m.positions[i as usize]).as_dvec3())
        };
        for t in m.indices.chunks_exact(3) {
            out.push([p(t[0]), p(t[1]), p(t[2])]);
        }
    }
    out
}

/// The primitives of every fitting's mesh (glTF primitives are named
/// `<mesh>/primitive <k>`), each with its loaded emission.
fn fitting_parts(world: &mut World, level: &DemoLevel, scene: &Path) -> Result<Vec<FittingPart>> {
    let mut out = Vec::new();
    let mut q = world.query::<(Entity, &Name, &PhongMaterial)>();
    for (layer, f) in level.fittings.iter().enumerate() {
        let prefix = format!("{}/primitive ", f.mesh);
        let before = out.len();
        for (e, n, m) in q.iter(world) {
            if n.as_str().starts_with(&prefix) {
                out.push(FittingPart {
                    entity: e,
                    emission: m.emission,
                    layer,
                });
            }
        }
        if out.len() == before {
            return Err(anyhow!(
                "{}: fittings: no mesh named {:?} in {}",
                DemoLevel::path(scene).display(),
                f.mesh,
                scene.display()
            ));
        }
    }
    Ok(out)
}

fn named(world: &mut World, name: &str) -> Option<Entity> {
    let mut q = world.query::<(Entity, &Name)>();
    q.iter(world)
        .find(|(_, n)| n.as_str() == name)
        .map(|(e, _)| e)
}

impl Demo {
    /// Loads `scene`, installs the engine on `ctx` for targets of
    /// `format`, finds the camera, flashlight and patrol lights, builds the
    /// walls, and loads the lightmaps from `cache` or starts baking them
    /// on a worker thread (every light live until the bake lands).
    pub fn new(
        ctx: &GpuContext,
        format: wgpu::TextureFormat,
        scene: &Path,
        cache: &Path,
        size: (u32, u32),
    ) -> Result<Self> {
        Self::new_with(ctx, format, scene, cache, size, |_, _| {})
    }

    /// [`Demo::new`] with `edit` run on the spawned World and the scene's
    /// bake settings before anything is baked (tests: a lower lightmap
    /// density, lamps removed, visibility forced to 1).
    pub fn new_with(
        ctx: &GpuContext,
        format: wgpu::TextureFormat,
        scene: &Path,
        cache: &Path,
        size: (u32, u32),
        edit: impl FnOnce(&mut World, &mut BakeSettings),
    ) -> Result<Self> {
        let level = DemoLevel::load(scene)?;
        Self::new_with_level(ctx, format, scene, level, cache, size, edit)
    }

    /// [`Demo::new_with`] with `level` in place of the scene's level file
    /// (a host that builds its walk, bank, patrols and fittings itself).
    /// A patrol's light or a fitting's mesh the scene lacks is an error
    /// naming the level file, the field and the name.
    pub fn new_with_level(
        ctx: &GpuContext,
        format: wgpu::TextureFormat,
        scene: &Path,
        level: DemoLevel,
        cache: &Path,
        size: (u32, u32),
        edit: impl FnOnce(&mut World, &mut BakeSettings),
    ) -> Result<Self> {
        let loaded = phong_engine::scene::load_scene(scene)?;
        let mut bake = loaded.bake.clone();
        let mut world = World::new();
        let mut schedule = Schedule::default();
        PhongPlugin::new(ctx.clone(), format).build(&mut world, &mut schedule)?;
        loaded.spawn(&mut world);
        {
            let mut s = world.resource_mut::<RenderSettings>();
            (s.width, s.height) = size;
        }
        edit(&mut world, &mut bake);
        world
            .run_system_once(phong_engine::transform::propagate_transforms)
            .map_err(|e| anyhow!("propagating transforms: {e}"))?;
        let body = Body::default();
        let (camera, player) = player_at_camera(&mut world, &body)
            .with_context(|| format!("{}: no active camera", scene.display()))?;
        let walls = Walls::from_triangles(&level_triangles(&mut world), 0.0, &body);
        let flashlight = named(&mut world, "flashlight");
        let mut patrols = Vec::new();
        for path in &level.patrols {
            let e = named(&mut world, &path.light).with_context(|| {
                format!(
                    "{}: patrols: no light named {:?} in {}",
                    DemoLevel::path(scene).display(),
                    path.light,
                    scene.display()
                )
            })?;
            let to = DVec3::from_array(path.to);
            let from = world.get::<Transform>(e).map_or(to, |t| t.translation);
            patrols.push(Patrol {
                entity: e,
                from,
                to,
                seconds: path.seconds,
            });
        }
        let fittings = fitting_parts(&mut world, &level, scene)?;
        let mut demo = Self {
            world,
            schedule,
            player,
            body,
            walk: WalkSettings::default(),
            walls,
            camera,
            rear: None,
            flashlight,
            patrols,
            fittings,
            seconds: 0.0,
            baked: None,
            baked_on: true,
            pending: None,
            status: BakeStatus::None,
            cache: BakeCache::new(cache),
            bake_settings: bake.clone(),
            scene: scene.to_path_buf(),
            level,
            auto_settings: loaded.auto_shading.unwrap_or_default(),
        };
        demo.start_bake(&bake)?;
        demo.place();
        Ok(demo)
    }

    /// Loads the bake from the cache, or starts baking it on a worker
    /// thread.
    fn start_bake(&mut self, settings: &BakeSettings) -> Result<()> {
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
    fn poll_bake(&mut self) {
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

    /// The camera, flashlight and patrol lights placed for the current
    /// player and time.
    fn place(&mut self) {
        // Written only where a value changed: a still player and a paused
        // clock leave the engine's change detection nothing to do.
        let eye = self.player.eye(&self.body);
        if let Some(mut t) = self.world.get_mut::<Transform>(self.camera) {
            t.set_if_neq(eye);
        }
        if let Some(rear) = self.rear
            && let Some(mut t) = self.world.get_mut::<Transform>(rear)
        {
            // Where the player stands, looking back.
            t.set_if_neq(Transform {
                rotation: eye.rotation * DQuat::from_rotation_y(std::f64::consts::PI),
                ..eye
            });
        }
        if let Some(f) = self.flashlight
            && let Some(mut t) = self.world.get_mut::<Transform>(f)
        {
            // Held at the right hip, pointing where the player looks.
            let right = eye.rotation * DVec3::X;
            let held = Transform {
                translation: eye.translation + right * 0.2 - DVec3::Y * 0.25,
                rotation: eye.rotation,
                scale: t.scale,
            };
            t.set_if_neq(held);
        }
        for p in &self.patrols {
            let phase = (self.seconds / p.seconds).rem_euclid(2.0);
            let s = if phase < 1.0 { phase } else { 2.0 - phase };
            if let Some(mut t) = self.world.get_mut::<Transform>(p.entity) {
                let at = Transform {
                    translation: p.from.lerp(p.to, s),
                    ..*t
                };
                t.set_if_neq(at);
            }
        }
        let weights: Vec<f32> = {
            let layers = self.world.resource::<LightLayers>();
            self.level
                .fittings
                .iter()
                .map(|f| {
                    layers
                        .groups
                        .get(&f.layer)
                        .map_or(1.0, |w| w.at(self.seconds))
                })
                .collect()
        };
        for part in &self.fittings {
            if let Some(mut m) = self.world.get_mut::<PhongMaterial>(part.entity) {
                let emission = part.emission * weights[part.layer];
                if m.emission != emission {
                    m.emission = emission;
                }
            }
        }
        match self.world.get_resource_mut::<LightClock>() {
            Some(mut c) => {
                c.set_if_neq(LightClock {
                    seconds: self.seconds,
                });
            }
            None => {
                self.world.insert_resource(LightClock {
                    seconds: self.seconds,
                });
            }
        }
    }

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

    /// Whether the rear-view camera is on.
    pub fn rear_view(&self) -> bool {
        self.rear.is_some()
    }

    /// Where the rear view is drawn in a window of `window` pixels when the
    /// frame is rendered at `render` pixels and scaled up to it (its strip
    /// in the rendered frame, scaled), or `None` while it is off.
    pub fn rear_strip(&self, render: (u32, u32), window: (u32, u32)) -> Option<Viewport> {
        self.rear?;
        let v = rear_viewport(render);
        let sx = window.0 as f64 / render.0.max(1) as f64;
        let sy = window.1 as f64 / render.1.max(1) as f64;
        let x = (v.x as f64 * sx).round() as u32;
        let y = (v.y as f64 * sy).round() as u32;
        Some(Viewport {
            x,
            y,
            width: ((v.x + v.width) as f64 * sx).round() as u32 - x,
            height: ((v.y + v.height) as f64 * sy).round() as u32 - y,
        })
    }

    /// Switches the rear-view camera: a second view of the level, from
    /// where the player stands looking back, in a strip at the top of the
    /// frame (an extra view of the engine, recorded into a viewport of the
    /// same target after the main view).
    pub fn set_rear_view(&mut self, on: bool) {
        match (on, self.rear) {
            (true, None) => {
                let camera = *self
                    .world
                    .get::<Camera>(self.camera)
                    .expect("the player's camera");
                let size = {
                    let s = self.world.resource::<RenderSettings>();
                    rear_viewport((s.width, s.height))
                };
                let rear = self
                    .world
                    .spawn((
                        camera,
                        Transform::default(),
                        ExtraView {
                            width: size.width,
                            height: size.height,
                        },
                    ))
                    .id();
                self.rear = Some(rear);
                self.place();
            }
            (false, Some(rear)) => {
                self.world.despawn(rear);
                self.rear = None;
            }
            _ => {}
        }
    }

    /// The shading every object uses now: the override's method, the
    /// automatic choice while it is on, else the scene's default method.
    pub fn method(&self) -> ShadingMode {
        let s = self.world.resource::<RenderSettings>();
        match s.shading_override {
            Some(m) => m.into(),
            None if self.world.contains_resource::<AutoShading>() => ShadingMode::Auto,
            None => s.shading.into(),
        }
    }

    /// Flat -> Gouraud -> Phong -> automatic -> Flat. The automatic choice
    /// leaves the objects' own methods (a scene's per-object `shading`)
    /// alone, as it does in any host.
    pub fn cycle_method(&mut self) -> ShadingMode {
        let next = match self.method() {
            ShadingMode::Flat => ShadingMode::Gouraud,
            ShadingMode::Gouraud => ShadingMode::Phong,
            ShadingMode::Phong => ShadingMode::Auto,
            ShadingMode::Auto => ShadingMode::Flat,
        };
        match next.method() {
            Some(m) => {
                self.world.remove_resource::<AutoShading>();
                self.world.resource_mut::<RenderSettings>().shading_override = Some(m);
            }
            None => {
                self.world.insert_resource(self.auto_settings);
                self.world.resource_mut::<RenderSettings>().shading_override = None;
            }
        }
        next
    }

    /// The toggles' state in one line, as the window and the headless
    /// replay log it after a key press.
    pub fn toggles(&self) -> String {
        format!(
            "method {:?}, baked lighting {}, flashlight {}, lamp bank {}",
            self.method(),
            self.baked_lighting(),
            self.flashlight(),
            self.bank()
        )
    }

    /// Under the automatic choice, what it chose: objects and the shaded
    /// pixels (bounding spheres in the view) on each method; `None` while
    /// another mode is on.
    pub fn auto_choice(&self) -> Option<ChoiceSummary> {
        if self.method() != ShadingMode::Auto {
            return None;
        }
        // (No entity has been chosen for yet: the component is unknown.)
        let Some(mut q) = self.world.try_query::<&AutoShaded>() else {
            return Some(ChoiceSummary::default());
        };
        Some(ChoiceSummary::of(q.iter(&self.world)))
    }

    /// The debug view in use.
    pub fn debug_view(&self) -> phong_engine::gpu::DebugView {
        self.world.resource::<Renderer>().settings().debug_view
    }

    /// Off -> lightmap only -> normals -> UV charts -> light ranges -> off.
    pub fn cycle_debug_view(&mut self) -> phong_engine::gpu::DebugView {
        use phong_engine::gpu::DebugView;
        let all = DebugView::ALL;
        let i = all
            .iter()
            .position(|v| *v == self.debug_view())
            .unwrap_or(0);
        let next = all[(i + 1) % all.len()];
        self.world
            .resource_mut::<Renderer>()
            .update_settings(|s| s.debug_view = next);
        next
    }

    /// Rebuilds the engine's shaders from the shader files in `dir` (hot
    /// reload: [`phong_engine::gpu::ShaderSources::from_dir`]); on an error the last good pipelines stay and
    /// the error comes back.
    pub fn reload_shaders(&mut self, dir: &Path) -> Result<usize> {
        let sources = phong_engine::gpu::ShaderSources::from_dir(dir)?;
        Ok(self
            .world
            .resource_mut::<Renderer>()
            .reload_shaders(sources)?)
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
    fn apply_baked(&mut self) {
        if let Some((collected, output, settings)) = &self.baked {
            apply(&mut self.world, collected, output.clone());
            self.world
                .insert_resource(phong_engine::lightmap::AppliedBakeSettings(
                    settings.clone(),
                ));
        }
    }

    /// Whether the flashlight is on (false without one).
    pub fn flashlight(&self) -> bool {
        self.flashlight
            .and_then(|f| self.world.get::<Light>(f))
            .is_some_and(|l| l.enabled)
    }

    /// Switches the flashlight.
    pub fn set_flashlight(&mut self, on: bool) {
        if let Some(mut l) = self.flashlight.and_then(|f| self.world.get_mut::<Light>(f)) {
            l.enabled = on;
        }
    }

    /// The level file's walk, bank and patrols.
    pub fn level(&self) -> &DemoLevel {
        &self.level
    }

    /// Whether the lamp bank ([`DemoLevel::bank`]) is on (false without
    /// one).
    pub fn bank(&self) -> bool {
        self.level.bank.as_ref().is_some_and(|b| {
            self.world
                .resource::<LightLayers>()
                .groups
                .get(b)
                .is_none_or(|w| *w != LayerWeight::Off)
        })
    }

    /// Switches the lamp bank (a layer weight: no rebake, no per-fragment
    /// cost); nothing without one.
    pub fn set_bank(&mut self, on: bool) {
        let Some(bank) = self.level.bank.clone() else {
            return;
        };
        let w = if on {
            LayerWeight::On
        } else {
            LayerWeight::Off
        };
        self.world
            .resource_mut::<LightLayers>()
            .groups
            .insert(bank, w);
    }

    /// Lights by how they reach this frame (after the last `update`).
    pub fn light_stats(&self) -> LightStats {
        let lightmaps = self
            .world
            .get_resource::<phong_engine::lightmap::Lightmaps>();
        let gathered = self
            .world
            .get_resource::<phong_engine::gather::GatheredLights>();
        LightStats {
            baked: lightmaps.map_or(0, |l| l.baked.len()),
            mixed: lightmaps.map_or(0, |l| l.mixed.len()),
            // With a bake, the live range; without, every light in the
            // block is evaluated per fragment.
            live: gathered.map_or(0, |g| {
                if lightmaps.is_some() {
                    g.header.dynamic_count as usize
                } else {
                    g.header.count as usize
                }
            }),
            culled: gathered.map_or(0, |g| g.culled),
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

    /// The entities under the crosshair (the centre of the view): the
    /// nearest surface's object, and the light within 4 degrees of the ray
    /// (in front of that surface).
    pub fn pick_under_crosshair(&mut self) -> (Option<Entity>, Option<Entity>) {
        let s = *self.world.resource::<RenderSettings>();
        let Some(view) = phong_engine::view::View::from_world(&mut self.world, s.width, s.height)
        else {
            return (None, None);
        };
        let ray = view.ray_through((s.width as f64 / 2.0, s.height as f64 / 2.0));
        let surface = phong_engine::pick::pick_surface(&mut self.world, &ray, 1e4);
        let limit = surface.map_or(f64::INFINITY, |h| h.distance + 1e-3);
        let light = phong_engine::pick::pick_light(&mut self.world, &ray, 4f64.to_radians(), limit);
        (light.map(|l| l.entity), surface.map(|h| h.entity))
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

/// Walks the player through waypoints (x, z): turns towards the next one
/// and walks, through the same collision as a player; the headless mode's
/// scripted camera path.
#[derive(Clone, Debug)]
pub struct Autopilot {
    waypoints: Vec<DVec2>,
    next: usize,
}

impl Autopilot {
    /// A walk through `waypoints` (x, z).
    pub fn new(waypoints: &[[f64; 2]]) -> Self {
        Self {
            waypoints: waypoints.iter().map(|w| DVec2::from_array(*w)).collect(),
            next: 0,
        }
    }

    /// Whether the last waypoint is reached.
    pub fn done(&self) -> bool {
        self.next >= self.waypoints.len()
    }

    /// This frame's input for `player`: heading turned towards the next
    /// waypoint (at most `turn` radians per second), walking forward.
    pub fn input(&mut self, player: &mut Player, seconds: f64, turn: f64) -> WalkInput {
        let here = DVec2::new(player.position.x, player.position.z);
        while let Some(w) = self.waypoints.get(self.next) {
            if here.distance(*w) < 0.3 {
                self.next += 1;
            } else {
                break;
            }
        }
        let Some(w) = self.waypoints.get(self.next) else {
            return WalkInput::default();
        };
        let to = *w - here;
        let want = (-to.x).atan2(-to.y);
        let mut d = (want - player.yaw).rem_euclid(std::f64::consts::TAU);
        if d > std::f64::consts::PI {
            d -= std::f64::consts::TAU;
        }
        let max = turn * seconds;
        player.yaw += d.clamp(-max, max);
        WalkInput {
            forward: if d.abs() < 0.6 { 1.0 } else { 0.2 },
            ..Default::default()
        }
    }
}
