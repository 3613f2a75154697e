//! `phong-bench run SCRIPT...`: scene scripts and their runner.
//!
//! A script (RON, `assets/bench/*.ron`) names a scene file and a timeline:
//! frame-indexed camera keys (positions and look-at points interpolated
//! linearly between keys), events at given frames (a light moved, toggled,
//! enabled or disabled, its colours changed, a light layer's weight set, the
//! shading method switched), a fixed frame time (the light clock that
//! drives flickering layers advances by it each frame), the resolution,
//! the frame count and the warm-up frames, and optionally accuracy samples.
//! Nothing in a run reads the wall clock to decide what to draw, so two runs
//! do the same work and render the same frames.
//!
//! The runner is a host like any other: it loads the scene into its own
//! World, installs the engine's systems into its own Schedule with the
//! plugin, renders into its own offscreen target. It times each phase with
//! systems of its own placed between the engine's sets (transforms, gather,
//! prepare), then the record and submit of the frame, then the wait for the
//! queue to finish it (the adapter's GPU time is not read: the wait is
//! labelled as such in the report). Per frame it records the bytes and
//! writes the engine uploaded, the draw calls, the objects drawn and culled,
//! the enabled lights by kind and mobility, and on sampled frames the error
//! against the CPU reference (rendered at a reduced resolution: mean and
//! max absolute error on the pixels its mask keeps, FLIP mean): against
//! per-fragment Phong, what a cheaper method gives up, and against the
//! reference of the methods the frame used, what the GPU gets wrong. The
//! reference has no shadows: baked shadows count as differences. Results go
//! to `<out-dir>/<script name>.json` and `.csv` (default `target/bench/`),
//! with the adapter, driver, CPU, thread count and build profile.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use bevy_ecs::name::Name;
use bevy_ecs::prelude::{Entity, IntoScheduleConfigs, ResMut, Resource, Schedule, With, World};
use glam::{DVec3, Vec3};
use phong_engine::components::{
    Camera, Light, LightKind, Mobility, RenderSettings, ShadingMethod, Transform,
};
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};
use phong_engine::lightmap::{LayerWeight, LightClock, LightLayers};
use phong_engine::plugin::EngineSet;
use serde::Deserialize;
use serde_json::{Value, json};

/// A scene script.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Script {
    /// The scene file, relative to the script's folder.
    pub scene: PathBuf,
    /// Frame width and height in pixels.
    #[serde(default = "default_size")]
    pub size: (u32, u32),
    /// Frames recorded.
    pub frames: usize,
    /// Frames rendered first at the timeline's frame 0, not recorded.
    #[serde(default = "default_warmup")]
    pub warmup: usize,
    /// Seconds from one frame to the next on the light clock.
    #[serde(default = "default_frame_time")]
    pub frame_time: f64,
    /// Bake the scene's static lights before the run (in memory; not
    /// timed).
    #[serde(default)]
    pub bake: bool,
    /// Camera keys (at least one when the scene's camera is not to be
    /// used as it is).
    #[serde(default)]
    pub camera: Vec<CameraKey>,
    /// Events, applied before the frame they name is run.
    #[serde(default)]
    pub events: Vec<Event>,
    /// Accuracy against the CPU reference on sampled frames.
    #[serde(default)]
    pub accuracy: Option<Sampling>,
}

fn default_size() -> (u32, u32) {
    (640, 360)
}

fn default_warmup() -> usize {
    3
}

fn default_frame_time() -> f64 {
    1.0 / 60.0
}

/// Three numbers, written `[x, y, z]` as in scene files (RON reads a
/// fixed-size array as a tuple otherwise).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(try_from = "Vec<f64>")]
pub struct Triple(pub [f64; 3]);

impl TryFrom<Vec<f64>> for Triple {
    type Error = String;

    fn try_from(v: Vec<f64>) -> Result<Self, String> {
        match v[..] {
            [x, y, z] => Ok(Self([x, y, z])),
            _ => Err(format!("expected [x, y, z], found {} numbers", v.len())),
        }
    }
}

impl Triple {
    fn finite(&self) -> bool {
        self.0.iter().all(|v| v.is_finite())
    }

    fn dvec3(&self) -> DVec3 {
        DVec3::from(self.0)
    }

    fn vec3(&self) -> Vec3 {
        self.dvec3().as_vec3()
    }
}

/// Where the camera is at a frame.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraKey {
    /// The frame of the key.
    pub frame: usize,
    /// The eye, world space (metres).
    pub position: Triple,
    /// The point looked at.
    pub look_at: Triple,
}

/// An event of the timeline.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Event {
    /// The frame it happens at (before that frame is run).
    pub frame: usize,
    /// What happens.
    pub action: Action,
}

/// What an event does. Lights are named as in the scene (its own lights'
/// names, glTF lights' node names).
#[derive(Clone, Debug, Deserialize)]
pub enum Action {
    /// Moves a light to a world position.
    MoveLight {
        /// The light's name.
        light: String,
        /// The new position.
        to: Triple,
    },
    /// Switches a light on or off.
    Enable {
        /// The light's name.
        light: String,
        /// On or off.
        on: bool,
    },
    /// Flips a light on or off.
    Toggle {
        /// The light's name.
        light: String,
    },
    /// Changes a light's diffuse and specular intensities.
    Colour {
        /// The light's name.
        light: String,
        /// The new i_d.
        diffuse: Triple,
        /// The new i_s.
        specular: Triple,
    },
    /// Sets a light layer's weight (the base layer is `"base"`).
    Layer {
        /// The layer's name.
        layer: String,
        /// Its new weight.
        weight: LayerWeight,
    },
    /// Shades every object with one method from here on.
    Method(ShadingMethod),
    /// Gives a named object another mesh (a tessellation sweep).
    Mesh {
        /// The object's name.
        object: String,
        /// The new mesh.
        mesh: MeshSpec,
    },
    /// Adds `count` point lights (i_d = i_s = `intensity`, default 0.6;
    /// attenuation `[kc, kl, kq]`, default `[1, 0, 0.5]`) at positions
    /// drawn from `seed` inside the box `centre +- extent`, with a hard
    /// range when `range` is set (a light-count sweep); dynamic, or static
    /// and baked into the base layer with `baked: true` (lightmapped at
    /// the next `Rebake`).
    AddPointLights {
        /// How many.
        count: usize,
        /// The box's centre.
        centre: Triple,
        /// The box's half sizes.
        extent: Triple,
        /// Hard range, metres.
        #[serde(default)]
        range: Option<f32>,
        /// i_d and i_s (grey).
        #[serde(default)]
        intensity: Option<f32>,
        /// kc, kl, kq.
        #[serde(default)]
        attenuation: Option<Triple>,
        /// Seed of the positions (same seed, same lights).
        seed: u64,
        /// Static lights baked into the base layer (default: dynamic).
        #[serde(default)]
        baked: bool,
    },
    /// Makes the named scene object static geometry (lightmapped and
    /// casting baked shadows from the next `Rebake` on).
    Static(String),
    /// Removes every light an `AddPointLights` added.
    ClearAddedLights,
    /// Adds `count` objects of one mesh in a square grid `spacing` apart on
    /// the plane y = `centre.y`, centred on `centre`, object k with the
    /// k % `materials`-th of `materials` grey levels (a many-objects
    /// sweep: they share the mesh, and one material per level); named
    /// `name` (one object) or `name_k` when a name is given, so later
    /// events (`Mesh`, `Static`) can name them.
    AddObjects {
        /// How many.
        count: usize,
        /// Their mesh.
        mesh: MeshSpec,
        /// The grid's centre.
        centre: Triple,
        /// Metres between neighbours.
        spacing: f64,
        /// Distinct materials.
        materials: usize,
        /// Their name (default: unnamed).
        #[serde(default)]
        name: Option<String>,
    },
    /// Removes every object an `AddObjects` added.
    ClearAddedObjects,
    /// Labels the frames from here on (reports and charts group frames by
    /// label: one stretch of a sweep).
    Label(String),
    /// Drops a `Method` override: objects are shaded by their own or the
    /// automatic choice again.
    ClearMethod,
    /// Turns the automatic shading choice on with a budget, or off (`None`).
    AutoShading(Option<Budget>),
    /// How the light block is written from here on (the lecture's uniform
    /// strategies: `Changed`, `WholeEveryFrame`, `PerLightEveryFrame`;
    /// `phong_engine::gpu::LightUpload`).
    LightUpload(phong_engine::gpu::LightUpload),
    /// Bakes the static lights again at a texel density (the scene's other
    /// bake settings kept), timed, and reports the bake's time and memory
    /// in that frame's row. With `force_visible`, the bake is then redone
    /// with every shadow ray counted as reaching (the time and memory stay
    /// the real bake's) and sampled frames also measure the lightmap
    /// against the same lights per fragment (`accuracy.lightmap_error`): a
    /// texel-density sweep.
    Rebake {
        /// Texels per metre.
        texels_per_metre: f64,
        /// Visibility forced to 1 in the applied bake.
        #[serde(default)]
        force_visible: bool,
    },
    /// How the light block is laid out from here on (`ArrayOfStructs`, the
    /// default, or `StructOfArrays`; `phong_engine::gpu::LightLayout`).
    LightLayout(phong_engine::gpu::LightLayout),
    /// How switched-off lights reach the shader from here on: left out
    /// (`EnabledOnly`, the default) or sent with an active flag the shader
    /// tests (`ActiveFlag`; `phong_engine::gather::LightSwitching`).
    LightSwitching(phong_engine::gather::LightSwitching),
    /// Enables `fraction` of the lights `AddPointLights` added, spread
    /// evenly through them (added light i is on when `floor((i + 1) f) >
    /// floor(i f)`: halving the fraction switches off every other one that
    /// was on), and disables the rest.
    EnableAddedLights(f64),
    /// Skips lights beyond where they contribute less than a threshold
    /// (`phong_engine::gather::LightCutoff`, linear), or stops skipping
    /// (`None`).
    DistanceSkip(Option<f32>),
}

/// The automatic shading choice's budget in a script (see
/// `phong_engine::auto_shading::AutoShading`).
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Budget {
    /// Largest predicted error, 8-bit codes.
    #[serde(default = "default_budget")]
    pub max_error_codes: f64,
    /// Fraction of the budget and of the pixels under which an object
    /// switches to Gouraud.
    #[serde(default = "default_enter")]
    pub enter: f64,
    /// Fragments one vertex's lighting costs.
    #[serde(default = "default_vertex_cost")]
    pub vertex_cost: f64,
}

fn default_budget() -> f64 {
    8.0
}

fn default_enter() -> f64 {
    0.7
}

fn default_vertex_cost() -> f64 {
    4.0
}

impl MeshSpec {
    /// Positive finite sizes, 3 to 1024 segments, 2 to 512 rings (a
    /// cylinder's bands: 1 to 1024).
    fn valid(&self) -> bool {
        match self {
            MeshSpec::Sphere {
                radius,
                segments,
                rings,
            } => {
                radius.is_finite()
                    && *radius > 0.0
                    && (3..=1024).contains(segments)
                    && (2..=512).contains(rings)
            }
            MeshSpec::Cube { size } => size.is_finite() && *size > 0.0,
            MeshSpec::Cylinder {
                radius,
                height,
                segments,
                rings,
            } => {
                [radius, height].iter().all(|v| v.is_finite() && **v > 0.0)
                    && (3..=1024).contains(segments)
                    && (1..=1024).contains(rings)
            }
        }
    }

    fn data(&self) -> phong_engine::components::MeshData {
        match self {
            MeshSpec::Sphere {
                radius,
                segments,
                rings,
            } => phong_engine::mesh::uv_sphere(*radius, *segments, *rings),
            MeshSpec::Cube { size } => phong_engine::mesh::cube(*size),
            MeshSpec::Cylinder {
                radius,
                height,
                segments,
                rings,
            } => phong_engine::mesh::cylinder(*radius, *height, *segments, *rings),
        }
    }
}

/// A mesh in a script.
#[derive(Clone, Debug, Deserialize)]
pub enum MeshSpec {
    /// A UV sphere.
    Sphere {
        /// Radius, metres.
        radius: f32,
        /// Segments around.
        segments: u32,
        /// Rings from pole to pole.
        rings: u32,
    },
    /// A cube.
    Cube {
        /// Edge, metres.
        size: f32,
    },
    /// A capped cylinder along Y (a pillar).
    Cylinder {
        /// Radius, metres.
        radius: f32,
        /// Height, metres.
        height: f32,
        /// Segments around.
        segments: u32,
        /// Bands along the height.
        rings: u32,
    },
}

/// Which frames are compared against the CPU reference, and at what size.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sampling {
    /// Every this many frames (frame 0 included).
    pub every: usize,
    /// The reference's size as a fraction of the frame's (it is rendered on
    /// the CPU: a quarter of the width keeps a sampled frame short).
    pub scale: f64,
}

/// The command line of `run`.
#[derive(clap::Args, Clone, Debug)]
pub struct RunArgs {
    /// Scene scripts (RON).
    #[arg(required = true)]
    pub scripts: Vec<PathBuf>,
    /// Frames recorded, instead of each script's count (the accuracy
    /// sampling keeps its spacing, at least frame 0 is sampled).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Frame size `WxH`, instead of each script's.
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Where the JSON and CSV reports go.
    #[arg(long, default_value = "target/bench")]
    pub out_dir: PathBuf,
}

fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text
        .split_once('x')
        .ok_or_else(|| format!("`{text}`: expected WIDTHxHEIGHT"))?;
    let px = |s: &str| {
        s.parse::<u32>()
            .ok()
            .filter(|&v| (1..=8192).contains(&v))
            .ok_or_else(|| format!("`{text}`: {s} is not a size from 1 to 8192"))
    };
    Ok((px(w)?, px(h)?))
}

/// Reads and checks a script.
pub fn load(path: &Path) -> Result<Script> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let script: Script = ron::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let fail = |field: &str, why: String| anyhow!("{}: `{field}`: {why}", path.display());
    if script.frames == 0 {
        return Err(fail("frames", "must be at least 1".into()));
    }
    if script.size.0 == 0 || script.size.1 == 0 || script.size.0 > 8192 || script.size.1 > 8192 {
        return Err(fail(
            "size",
            format!("{:?} is not 1 to 8192 pixels a side", script.size),
        ));
    }
    if !(script.frame_time.is_finite() && script.frame_time > 0.0) {
        return Err(fail(
            "frame_time",
            format!("{} must be a positive number", script.frame_time),
        ));
    }
    for (k, key) in script.camera.iter().enumerate() {
        let finite = key.position.finite() && key.look_at.finite();
        if !finite || key.position == key.look_at {
            return Err(fail(
                &format!("camera[{k}]"),
                "position and look_at must be finite and apart".into(),
            ));
        }
        if k > 0 && key.frame <= script.camera[k - 1].frame {
            return Err(fail(
                &format!("camera[{k}].frame"),
                "keys must be in frame order".into(),
            ));
        }
    }
    for (k, e) in script.events.iter().enumerate() {
        let bad = match &e.action {
            Action::MoveLight { to, .. } => !to.finite(),
            Action::Colour {
                diffuse, specular, ..
            } => {
                !(diffuse.finite() && specular.finite())
                    || diffuse.0.iter().chain(&specular.0).any(|v| *v < 0.0)
            }
            Action::Layer { weight, .. } => weight.validate().is_err(),
            Action::Mesh { mesh, .. } => !mesh.valid(),
            Action::AutoShading(Some(b)) => {
                !(b.max_error_codes.is_finite()
                    && b.max_error_codes > 0.0
                    && b.enter > 0.0
                    && b.enter <= 1.0
                    && b.vertex_cost.is_finite()
                    && b.vertex_cost >= 0.0)
            }
            Action::AddObjects {
                count,
                mesh,
                centre,
                spacing,
                materials,
                name,
            } => {
                *count == 0
                    || *count > 200_000
                    || *materials == 0
                    || !centre.finite()
                    || !(spacing.is_finite() && *spacing > 0.0)
                    || !mesh.valid()
                    || name.as_ref().is_some_and(|n| n.trim().is_empty())
            }
            Action::AddPointLights {
                count,
                centre,
                extent,
                range,
                intensity,
                attenuation,
                ..
            } => {
                *count == 0
                    || *count > 4096
                    || !centre.finite()
                    || !extent.finite()
                    || extent.0.iter().any(|v| *v < 0.0)
                    || range.is_some_and(|r| !(r.is_finite() && r > 0.0))
                    || intensity.is_some_and(|i| !(i.is_finite() && i >= 0.0))
                    || attenuation.as_ref().is_some_and(|k| {
                        !k.finite() || k.0.iter().any(|v| *v < 0.0) || k.0.iter().all(|v| *v == 0.0)
                    })
            }
            Action::DistanceSkip(Some(t)) => !(t.is_finite() && *t > 0.0),
            Action::EnableAddedLights(f) => !(0.0..=1.0).contains(f),
            Action::Rebake {
                texels_per_metre, ..
            } => !(texels_per_metre.is_finite() && (0.5..=256.0).contains(texels_per_metre)),
            _ => false,
        };
        if bad {
            return Err(fail(
                &format!("events[{k}].action"),
                format!("{:?} has a value out of range", e.action),
            ));
        }
    }
    if let Some(s) = &script.accuracy
        && (s.every == 0 || !(s.scale > 0.0 && s.scale <= 1.0))
    {
        return Err(fail(
            "accuracy",
            "every must be at least 1 and scale in (0, 1]".into(),
        ));
    }
    Ok(script)
}

/// The camera at frame `f`: the keys interpolated (held before the first
/// and after the last).
fn camera_at(keys: &[CameraKey], f: usize) -> Option<Transform> {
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
struct Run {
    world: World,
    schedule: Schedule,
    target: OffscreenTarget,
    camera: Entity,
    lights: std::collections::HashMap<String, Entity>,
    objects: std::collections::HashMap<String, Entity>,
    /// Lights the script added.
    added: Vec<Entity>,
    /// Objects the script added.
    added_objects: Vec<Entity>,
    /// The current label.
    label: Option<String>,
    /// The scene's bake settings (a `Rebake` changes the density only).
    bake: phong_engine::lightmap::BakeSettings,
    /// The last `Rebake`'s report, until its frame's row takes it.
    rebaked: Option<serde_json::Value>,
    /// A `Rebake` with visibility forced to 1 is applied: sampled frames
    /// also measure the lightmap against the same lights per fragment.
    lightmap_error: bool,
    /// The renderer times the forward pass with timestamp queries.
    gpu_timed: bool,
}

impl Run {
    fn new(ctx: &GpuContext, script: &Script, scene: &Path, size: (u32, u32)) -> Result<Self> {
        let (mut world, mut schedule, loaded) = crate::open(scene, Some(ctx), size)?;
        if script.bake {
            crate::require_static_geometry(&mut world, scene)?;
        }
        // The forward pass's GPU time where the device has timestamp
        // queries (else the report says the queue wait stands in for it).
        let gpu_timed = world.resource_mut::<Renderer>().set_gpu_timing(true);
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
        if world.get_resource::<LightClock>().is_none() {
            world.insert_resource(LightClock::default());
        }
        if world.get_resource::<LightLayers>().is_none() {
            world.insert_resource(LightLayers::default());
        }
        // The script's camera (the scene's when it gives no key).
        let camera = if script.camera.is_empty() {
            let mut q = world.query::<(Entity, &Camera)>();
            q.iter(&world)
                .find(|(_, c)| c.active)
                .map(|(e, _)| e)
                .ok_or_else(|| {
                    anyhow!(
                        "{}: no active camera, and the script gives no camera key",
                        scene.display()
                    )
                })?
        } else {
            for mut c in world.query::<&mut Camera>().iter_mut(&mut world) {
                c.active = false;
            }
            let fov = loaded_fov(&loaded);
            world
                .spawn((
                    Camera::perspective(fov, 0.05, 500.0),
                    camera_at(&script.camera, 0).expect("a key"),
                ))
                .id()
        };
        let lights = world
            .query_filtered::<(Entity, &Name), With<Light>>()
            .iter(&world)
            .map(|(e, n)| (n.as_str().to_string(), e))
            .collect();
        let objects = world
            .query_filtered::<(Entity, &Name), With<phong_engine::components::Mesh>>()
            .iter(&world)
            .map(|(e, n)| (n.as_str().to_string(), e))
            .collect();
        schedule.run(&mut world);
        if script.bake {
            let cancel = std::sync::atomic::AtomicBool::new(false);
            phong_engine::bake::world::bake_world(
                &mut world,
                &loaded.bake,
                None,
                &|_, _| {},
                &cancel,
            )?;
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

    fn light(&self, name: &str, k: usize) -> Result<Entity> {
        self.lights.get(name).copied().ok_or_else(|| {
            let mut known: Vec<&str> = self.lights.keys().map(String::as_str).collect();
            known.sort_unstable();
            anyhow!("events[{k}]: no light named `{name}` in the scene (its lights: {known:?})")
        })
    }

    /// Applies the events of frame `f` and the camera and clock at `f`.
    fn set_frame(&mut self, script: &Script, f: usize, frame_time: f64) -> Result<()> {
        for (k, e) in script
            .events
            .iter()
            .enumerate()
            .filter(|(_, e)| e.frame == f)
        {
            match &e.action {
                Action::MoveLight { light, to } => {
                    let e = self.light(light, k)?;
                    self.world
                        .get_mut::<Transform>(e)
                        .ok_or_else(|| anyhow!("events[{k}]: `{light}` has no transform"))?
                        .translation = to.dvec3();
                }
                Action::Enable { light, on } => {
                    let e = self.light(light, k)?;
                    self.world.get_mut::<Light>(e).expect("a light").enabled = *on;
                }
                Action::Toggle { light } => {
                    let e = self.light(light, k)?;
                    let mut l = self.world.get_mut::<Light>(e).expect("a light");
                    l.enabled = !l.enabled;
                }
                Action::Colour {
                    light,
                    diffuse,
                    specular,
                } => {
                    let e = self.light(light, k)?;
                    let mut l = self.world.get_mut::<Light>(e).expect("a light");
                    l.diffuse = diffuse.vec3();
                    l.specular = specular.vec3();
                }
                Action::Layer { layer, weight } => {
                    let mut layers = self.world.resource_mut::<LightLayers>();
                    if layer == "base" {
                        layers.base = weight.clone();
                    } else {
                        layers.groups.insert(layer.clone(), weight.clone());
                    }
                }
                Action::Method(m) => {
                    self.world.resource_mut::<RenderSettings>().shading_override = Some(*m);
                }
                Action::Mesh { object, mesh } => {
                    let e = self.object(k, object)?;
                    self.world
                        .entity_mut(e)
                        .insert(phong_engine::components::Mesh::new(mesh.data()));
                }
                Action::AddObjects {
                    count,
                    mesh,
                    centre,
                    spacing,
                    materials,
                    name,
                } => {
                    let shared = phong_engine::components::Mesh::new(mesh.data());
                    let side = (*count as f64).sqrt().ceil() as usize;
                    let half = (side as f64 - 1.0) * spacing / 2.0;
                    let levels: Vec<phong_engine::components::PhongMaterial> = (0..*materials)
                        .map(|m| phong_engine::components::PhongMaterial {
                            diffuse: Vec3::splat(0.2 + 0.6 * m as f32 / *materials as f32),
                            specular: Vec3::splat(0.3),
                            shininess: 24.0,
                            ..Default::default()
                        })
                        .collect();
                    for i in 0..*count {
                        let at = centre.dvec3()
                            + DVec3::new(
                                (i % side) as f64 * spacing - half,
                                0.0,
                                (i / side) as f64 * spacing - half,
                            );
                        let e = self
                            .world
                            .spawn((
                                shared.clone(),
                                levels[i % levels.len()].clone(),
                                Transform::from_translation(at),
                            ))
                            .id();
                        self.added_objects.push(e);
                        if let Some(n) = name {
                            let n = if *count == 1 {
                                n.clone()
                            } else {
                                format!("{n}_{i}")
                            };
                            if self.objects.contains_key(&n) {
                                bail!("events[{k}]: an object named `{n}` is already there");
                            }
                            self.world.entity_mut(e).insert(Name::new(n.clone()));
                            self.objects.insert(n, e);
                        }
                    }
                }
                Action::ClearAddedObjects => {
                    for e in self.added_objects.drain(..) {
                        self.world.despawn(e);
                    }
                    self.objects
                        .retain(|_, e| self.world.get_entity(*e).is_ok());
                }
                Action::AddPointLights {
                    count,
                    centre,
                    extent,
                    range,
                    intensity,
                    attenuation,
                    seed,
                    baked,
                } => {
                    let mut rng = SplitMix(*seed);
                    let i = intensity.unwrap_or(0.6);
                    let k = attenuation
                        .as_ref()
                        .map_or(Vec3::new(1.0, 0.0, 0.5), Triple::vec3);
                    for _ in 0..*count {
                        let u = DVec3::new(rng.unit(), rng.unit(), rng.unit()) * 2.0 - 1.0;
                        let at = centre.dvec3() + u * extent.dvec3();
                        let mut light = Light::point();
                        light.diffuse = Vec3::splat(i);
                        light.specular = Vec3::splat(i);
                        light.attenuation = phong_engine::components::Attenuation {
                            constant: k.x,
                            linear: k.y,
                            quadratic: k.z,
                        };
                        light.range = range.map(|r| phong_engine::components::LightRange {
                            radius: r,
                            window: phong_engine::components::RangeWindow::Hard,
                        });
                        if *baked {
                            light.mobility = Mobility::Static {
                                mode: phong_engine::components::BakeMode::Baked,
                                layer: phong_engine::components::LightLayer::Base,
                            };
                        }
                        let e = self
                            .world
                            .spawn((light, Transform::from_translation(at)))
                            .id();
                        self.added.push(e);
                    }
                }
                Action::Static(object) => {
                    let e = self.object(k, object)?;
                    self.world
                        .entity_mut(e)
                        .insert(phong_engine::components::StaticGeometry);
                }
                Action::ClearAddedLights => {
                    for e in self.added.drain(..) {
                        self.world.despawn(e);
                    }
                }
                Action::Label(text) => self.label = Some(text.clone()),
                Action::ClearMethod => {
                    self.world.resource_mut::<RenderSettings>().shading_override = None;
                }
                Action::AutoShading(Some(b)) => {
                    self.world
                        .insert_resource(phong_engine::auto_shading::AutoShading {
                            max_error_codes: b.max_error_codes,
                            enter: b.enter,
                            vertex_cost: b.vertex_cost,
                        });
                }
                Action::AutoShading(None) => {
                    self.world
                        .remove_resource::<phong_engine::auto_shading::AutoShading>();
                }
                Action::LightUpload(u) => {
                    self.world
                        .resource_mut::<Renderer>()
                        .update_settings(|s| s.light_upload = *u);
                }
                Action::Rebake {
                    texels_per_metre,
                    force_visible,
                } => {
                    let settings = phong_engine::lightmap::BakeSettings {
                        texels_per_metre: *texels_per_metre,
                        ..self.bake.clone()
                    };
                    // Lights or objects this frame's events added have no
                    // GlobalTransform yet: place them before the bake reads
                    // them (the schedule runs after the events).
                    use bevy_ecs::system::RunSystemOnce;
                    self.world
                        .run_system_once(phong_engine::transform::propagate_transforms)
                        .map_err(|e| anyhow!("events[{k}]: propagating transforms: {e}"))?;
                    let cancel = std::sync::atomic::AtomicBool::new(false);
                    let start = Instant::now();
                    let report = phong_engine::bake::world::bake_world(
                        &mut self.world,
                        &settings,
                        None,
                        &|_, _| {},
                        &cancel,
                    )
                    .with_context(|| format!("events[{k}]: baking"))?;
                    let seconds = start.elapsed().as_secs_f64();
                    let lm = self.world.resource::<phong_engine::lightmap::Lightmaps>();
                    let memory: u64 = lm.memory_per_layer().iter().map(|(_, b)| b).sum();
                    let atlases: Vec<[u32; 2]> = lm.output.atlases.iter().map(|a| a.size).collect();
                    self.rebaked = Some(json!({
                        "texels_per_metre": texels_per_metre,
                        "seconds": seconds,
                        "memory_bytes": memory,
                        "atlases": atlases,
                        "texels": report.stats.texels,
                        "shadow_rays": report.stats.shadow_rays,
                        "force_visible": force_visible,
                    }));
                    if *force_visible {
                        let visible = phong_engine::lightmap::BakeSettings {
                            force_visible: true,
                            ..settings
                        };
                        phong_engine::bake::world::bake_world(
                            &mut self.world,
                            &visible,
                            None,
                            &|_, _| {},
                            &cancel,
                        )
                        .with_context(|| format!("events[{k}]: baking"))?;
                    }
                    self.lightmap_error = *force_visible;
                }
                Action::LightLayout(l) => {
                    self.world
                        .resource_mut::<Renderer>()
                        .update_settings(|s| s.light_layout = *l);
                }
                Action::LightSwitching(sw) => {
                    self.world.insert_resource(*sw);
                }
                Action::EnableAddedLights(fraction) => {
                    for (i, &e) in self.added.iter().enumerate() {
                        let on =
                            ((i + 1) as f64 * fraction).floor() > (i as f64 * fraction).floor();
                        let mut l = self.world.get_mut::<Light>(e).expect("a light");
                        if l.enabled != on {
                            l.enabled = on;
                        }
                    }
                }
                Action::DistanceSkip(Some(threshold)) => {
                    self.world
                        .insert_resource(phong_engine::gather::LightCutoff {
                            threshold: *threshold,
                        });
                }
                Action::DistanceSkip(None) => {
                    self.world
                        .remove_resource::<phong_engine::gather::LightCutoff>();
                }
            }
        }
        if let Some(t) = camera_at(&script.camera, f) {
            *self
                .world
                .get_mut::<Transform>(self.camera)
                .expect("camera") = t;
        }
        self.world.resource_mut::<LightClock>().seconds = f as f64 * frame_time;
        Ok(())
    }

    /// The scene object `name` that event `k` names.
    fn object(&self, k: usize, name: &str) -> Result<Entity> {
        self.objects.get(name).copied().ok_or_else(|| {
            let mut known: Vec<&str> = self.objects.keys().map(String::as_str).collect();
            known.sort_unstable();
            anyhow!("events[{k}]: no object named `{name}` in the scene (its objects: {known:?})")
        })
    }

    /// One frame: (transforms, gather, prepare, record + submit, queue
    /// wait) in ms, and the forward pass's GPU time where it is timed. The
    /// World's removal trackers are cleared after it, as bevy's App does
    /// each frame.
    fn frame(&mut self, ctx: &GpuContext) -> Result<([f64; 5], Option<f64>)> {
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

    /// The frame as it stands against the CPU reference at `size`: the
    /// engine renders it again at that size, then one untimed frame at the
    /// run's size puts its caches back (the next recorded frame is not
    /// charged for the detour).
    fn accuracy(&mut self, ctx: &GpuContext, size: (u32, u32)) -> Result<Value> {
        let format = wgpu::TextureFormat::Rgba8UnormSrgb;
        let full = self.target.size;
        let small = OffscreenTarget::new(ctx, size, format);
        let set_size = |world: &mut World, (w, h): (u32, u32)| {
            let mut s = world.resource_mut::<RenderSettings>();
            (s.width, s.height) = (w, h);
        };
        set_size(&mut self.world, size);
        self.schedule.run(&mut self.world);
        self.world
            .resource_mut::<Renderer>()
            .render(&small.view, format, size)?;
        let gpu = small.read_bytes(ctx)?;
        // Against per-fragment Phong (the lighting model: what a cheaper
        // method gives up), and against the reference of the methods the
        // frame used (what the GPU gets wrong).
        let phong = phong_engine::reference::render_reference_with(
            &mut self.world,
            size.0,
            size.1,
            Some(ShadingMethod::Phong),
        )?;
        let same = phong_engine::reference::render_reference(&mut self.world, size.0, size.1)?;
        let lightmap_error = if self.lightmap_error {
            self.lightmap_error(&gpu, size)?
        } else {
            Value::Null
        };
        set_size(&mut self.world, full);
        self.frame(ctx)?;
        let diff = |r: &phong_engine::reference::ReferenceImage| {
            phong_tools::compare::compare_rgba8(size, &r.to_srgb8(), &gpu, Some(&r.mask))
        };
        let (a, b) = (diff(&phong), diff(&same));
        // What the methods themselves give up (both on the CPU, so neither
        // the GPU nor a bake enters).
        let m = phong_tools::compare::compare_rgba8(
            size,
            &phong.to_srgb8(),
            &same.to_srgb8(),
            Some(&phong.mask),
        );
        Ok(json!({
            "size": [size.0, size.1],
            "mean_abs_255": a.mean_abs,
            "max_abs_255": a.max_abs,
            "flip_mean": a.flip_mean,
            "compared_pixels": a.compared,
            "same_method": {
                "mean_abs_255": b.mean_abs,
                "max_abs_255": b.max_abs,
                "flip_mean": b.flip_mean,
                "compared_pixels": b.compared,
            },
            "methods_vs_phong": {
                "mean_abs_255": m.mean_abs,
                "max_abs_255": m.max_abs,
                "flip_mean": m.flip_mean,
            },
            "lightmap_error": lightmap_error,
        }))
    }

    /// Under a bake with visibility forced to 1: the lightmapped frame
    /// against the reference of the same lights per fragment with the
    /// Baked lights' specular removed (a bake keeps no specular), on the
    /// lit interior (`phong_tools::compare::lit_interior_error`), in codes
    /// of 255. What is left is the lightmap's sampling: its texel density.
    fn lightmap_error(&mut self, gpu: &[u8], size: (u32, u32)) -> Result<Value> {
        use phong_engine::components::BakeMode;
        let mut kept = Vec::new();
        for (e, mut l) in self
            .world
            .query::<(Entity, &mut Light)>()
            .iter_mut(&mut self.world)
        {
            if matches!(
                l.mobility,
                Mobility::Static {
                    mode: BakeMode::Baked,
                    ..
                }
            ) {
                kept.push((e, l.specular));
                l.specular = Vec3::ZERO;
            }
        }
        let reference = phong_engine::reference::render_reference(&mut self.world, size.0, size.1);
        for (e, specular) in kept {
            self.world.get_mut::<Light>(e).expect("a light").specular = specular;
        }
        let e = phong_tools::compare::lit_interior_error(gpu, &reference?);
        Ok(e.map_or(
            Value::Null,
            |e| json!({ "mean": e.mean, "p99": e.p99, "max": e.max, "pixels": e.pixels }),
        ))
    }

    /// Under the automatic choice: the objects on each method and the
    /// fraction of the pixels they cover (bounding spheres in the view, an
    /// estimate) shaded with the cheaper one.
    fn auto_shading(&mut self) -> Value {
        use phong_engine::auto_shading::{AutoShaded, AutoShading, ChoiceSummary};
        if self.world.get_resource::<AutoShading>().is_none() {
            return Value::Null;
        }
        let mut objects = Vec::new();
        let mut chosen = Vec::new();
        for (a, name) in self
            .world
            .query::<(&AutoShaded, Option<&Name>)>()
            .iter(&self.world)
        {
            objects.push(json!({
                "name": name.map(|n| n.as_str().to_string()),
                "method": format!("{:?}", a.method),
                "predicted_gouraud_error_codes": a.gouraud_error_codes,
                "pixels": a.pixels,
                "vertices": a.vertices,
            }));
            chosen.push(*a);
        }
        let summary = ChoiceSummary::of(&chosen);
        // A script's `Method` forces one method over the choice (the
        // choice still runs, and is reported, but the frame used that one).
        let forced = self
            .world
            .resource::<RenderSettings>()
            .shading_override
            .map(|m| format!("{m:?}"));
        let work = self
            .world
            .get_resource::<phong_engine::auto_shading::AutoShadingWork>()
            .copied()
            .unwrap_or_default();
        json!({
            "gouraud_objects": summary.gouraud_objects,
            "phong_objects": summary.phong_objects,
            "predicted_again": work.predicted,
            "costed_again": work.costed,
            "cheaper_pixel_fraction": summary.gouraud_share(),
            "forced_method": forced,
            "objects": objects,
        })
    }

    /// What the frame's light block holds and what gathering left out.
    fn light_block(&self) -> Value {
        let Some(g) = self
            .world
            .get_resource::<phong_engine::prelude::GatheredLights>()
        else {
            return Value::Null;
        };
        let h = &g.header;
        json!({
            "in_block": h.count,
            "live": h.dynamic_count,
            "static": h.static_count,
            "mixed": h.mixed_count,
            "culled_by_range": g.culled,
            "cut_by_distance_skip": g.cut,
            "dropped_for_capacity": g.dropped,
        })
    }

    /// Enabled lights by kind and mobility.
    fn lights_by_kind(&mut self) -> Value {
        let mut counts = std::collections::BTreeMap::<String, usize>::new();
        for l in self.world.query::<&Light>().iter(&self.world) {
            if !l.enabled {
                continue;
            }
            let kind = match l.kind {
                LightKind::Directional { .. } => "directional",
                LightKind::Point => "point",
                LightKind::Spot { .. } => "spot",
            };
            let mobility = match l.mobility {
                Mobility::Dynamic => "dynamic",
                Mobility::Static { .. } => "static",
            };
            *counts.entry(format!("{kind}_{mobility}")).or_default() += 1;
        }
        json!(counts)
    }
}

/// SplitMix64: deterministic positions from a seed.
struct SplitMix(u64);

impl SplitMix {
    /// In [0, 1).
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The field of view of the scene's camera, radians (60 degrees when it
/// is orthographic).
fn loaded_fov(loaded: &phong_engine::scene::LoadedScene) -> f64 {
    match loaded.camera.camera.projection {
        phong_engine::components::Projection::Perspective { fov_y, .. } => fov_y,
        _ => 60f64.to_radians(),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs one script; returns its report (also written as JSON and CSV).
pub fn run_script(ctx: &GpuContext, machine: &Value, path: &Path, args: &RunArgs) -> Result<Value> {
    let mut script = load(path)?;
    if let Some(f) = args.frames {
        if f == 0 {
            bail!("--frames must be at least 1");
        }
        script.frames = f;
    }
    let size = args.size.unwrap_or(script.size);
    let scene = path
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join(&script.scene);
    let mut run = Run::new(ctx, &script, &scene, size)
        .with_context(|| format!("{}: setting up {}", path.display(), scene.display()))?;
    let ft = script.frame_time;
    run.set_frame(&script, 0, ft)
        .with_context(|| path.display().to_string())?;
    for _ in 0..script.warmup {
        run.frame(ctx)?;
    }
    let mut rows = Vec::with_capacity(script.frames);
    for f in 0..script.frames {
        if f > 0 {
            run.set_frame(&script, f, ft)
                .with_context(|| path.display().to_string())?;
        }
        let before = run.world.resource::<Renderer>().stats().uploads;
        let ([transforms, gather, prepare, record, wait], gpu) = run.frame(ctx)?;
        let after = run.world.resource::<Renderer>().stats().uploads;
        let (draw_calls, drawn, culled) = {
            let r = run.world.resource::<Renderer>();
            let d = r.draws();
            (
                r.stats().draw_calls,
                d.opaque.len() + d.blend.len(),
                d.culled,
            )
        };
        let mut row = json!({
            "frame": f,
            "label": run.label,
            "transforms_ms": transforms,
            "gather_ms": gather,
            "prepare_upload_ms": prepare,
            "record_submit_ms": record,
            "queue_wait_ms": wait,
            "gpu_ms": gpu,
            "frame_ms": transforms + gather + prepare + record + wait,
            "upload_bytes": after.bytes - before.bytes,
            "upload_writes": after.writes - before.writes,
            "draw_calls": draw_calls,
            "objects_drawn": drawn,
            "objects_culled": culled,
            "lights": run.lights_by_kind(),
            "light_block": run.light_block(),
            "light_clusters": run.world.resource::<Renderer>().stats().light_clusters.map(|c| json!({
                "used": c.used,
                "mean_list_where_any": c.entries as f64 / c.occupied.max(1) as f64,
                "longest_list": c.live_max,
            })),
            "auto_shading": run.auto_shading(),
            "bake": run.rebaked.take(),
        });
        if let Some(s) = &script.accuracy
            && f % s.every == 0
        {
            let small = (
                ((size.0 as f64 * s.scale).round() as u32).max(1),
                ((size.1 as f64 * s.scale).round() as u32).max(1),
            );
            row["accuracy"] = run.accuracy(ctx, small)?;
        }
        rows.push(row);
    }
    let col = |k: &str| -> Vec<f64> { rows.iter().filter_map(|r| r[k].as_f64()).collect() };
    let mut summary = serde_json::Map::new();
    for k in [
        "transforms_ms",
        "gather_ms",
        "prepare_upload_ms",
        "record_submit_ms",
        "queue_wait_ms",
        "gpu_ms",
        "frame_ms",
        "upload_bytes",
        "draw_calls",
    ] {
        let values = col(k);
        // No GPU time without timestamp queries: left out, not 0.
        if !values.is_empty() || k != "gpu_ms" {
            summary.insert(format!("median_{k}"), json!(median(values)));
        }
    }
    summary.insert("audit".into(), audit(&mut run, &rows));
    // Per label (a script's stretches, such as Phong against the
    // automatic choice): frames and the median frame, in the order the
    // labels first appear.
    let mut labels: Vec<&str> = Vec::new();
    for r in &rows {
        if let Some(l) = r["label"].as_str()
            && !labels.contains(&l)
        {
            labels.push(l);
        }
    }
    if !labels.is_empty() {
        let by_label: serde_json::Map<String, Value> = labels
            .iter()
            .map(|&l| {
                let of = |k: &str| -> Vec<f64> {
                    rows.iter()
                        .filter(|r| r["label"].as_str() == Some(l))
                        .filter_map(|r| r[k].as_f64())
                        .collect()
                };
                let frames = of("frame_ms");
                (
                    l.to_string(),
                    json!({
                        "frames": frames.len(),
                        "median_frame_ms": median(frames),
                        "median_queue_wait_ms": median(of("queue_wait_ms")),
                        "median_gpu_ms": Some(of("gpu_ms")).filter(|v| !v.is_empty()).map(median),
                    }),
                )
            })
            .collect();
        summary.insert("by_label".into(), Value::Object(by_label));
    }
    let sampled: Vec<&Value> = rows.iter().filter_map(|r| r.get("accuracy")).collect();
    if !sampled.is_empty() {
        let worst = |k: &str| {
            sampled
                .iter()
                .filter_map(|a| a[k].as_f64())
                .fold(0.0, f64::max)
        };
        summary.insert("worst_mean_abs_255".into(), json!(worst("mean_abs_255")));
        summary.insert("worst_max_abs_255".into(), json!(worst("max_abs_255")));
        summary.insert("worst_flip_mean".into(), json!(worst("flip_mean")));
    }
    let name = path
        .file_stem()
        .map_or_else(|| "script".into(), |s| s.to_string_lossy().into_owned());
    let report = json!({
        "machine": machine,
        "build_profile": if cfg!(debug_assertions) { "debug" } else { "release" },
        "script": path.display().to_string(),
        "scene": scene.display().to_string(),
        "size": [size.0, size.1],
        "frames": script.frames,
        "warmup": script.warmup,
        "frame_time_s": ft,
        "gpu_time": if run.gpu_timed {
            "gpu_ms: timestamp queries at the beginning and end of the main view's forward pass (lightmap composites, their own passes, not included); queue_wait_ms: the time from submit to the queue's completion"
        } else {
            "not read (the device has no timestamp queries): gpu_ms is null, queue_wait_ms (the time from submit to the queue's completion) stands in for it"
        },
        "accuracy_reference": "accuracy: the GPU frame against the CPU reference of per-fragment Phong with every light per fragment and no shadows (a cheaper method's error, and baked shadows, count as differences); accuracy.same_method: against the reference of the methods the frame used",
        "summary": summary,
        "per_frame": rows,
    });
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("creating {}", args.out_dir.display()))?;
    let json_path = args.out_dir.join(format!("{name}.json"));
    phong_engine::files::write_atomic(
        &json_path,
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )
    .with_context(|| format!("writing {}", json_path.display()))?;
    let csv_path = args.out_dir.join(format!("{name}.csv"));
    phong_engine::files::write_atomic(&csv_path, csv(&report).as_bytes())
        .with_context(|| format!("writing {}", csv_path.display()))?;
    eprintln!(
        "{}: {} frames at {}x{}, median frame {:.2} ms; wrote {} and {}",
        path.display(),
        script.frames,
        size.0,
        size.1,
        summary["median_frame_ms"].as_f64().unwrap_or(0.0),
        json_path.display(),
        csv_path.display()
    );
    Ok(report)
}

/// What the engine skipped over the run, and what that saved where it can
/// be counted: objects culled (and the draws batching saved), lights the
/// view's culling left out of the block, lights the bake took out of the
/// per-fragment loop, the light lists clusters kept short, the pipelines
/// built (the permutations a scene does not need are never built), and the
/// bytes uploaded beside what rewriting every object and light each frame
/// would write.
fn audit(run: &mut Run, rows: &[Value]) -> Value {
    let sum = |k: &str| rows.iter().filter_map(|r| r[k].as_f64()).sum::<f64>();
    let drawn = sum("objects_drawn");
    let culled = sum("objects_culled");
    let calls = sum("draw_calls");
    let block = |k: &str| {
        rows.iter()
            .filter_map(|r| r["light_block"][k].as_f64())
            .sum::<f64>()
    };
    let frames = rows.len().max(1) as f64;
    // Writing every object's transform and every light each frame instead
    // of what changed.
    let object_bytes = std::mem::size_of::<phong_engine::gpu_data::ObjectTransform>() as f64;
    let light_bytes = std::mem::size_of::<phong_engine::gather::GpuLight>() as f64;
    let full = (drawn + culled) * object_bytes + block("in_block") * light_bytes;
    let uploaded = sum("upload_bytes");
    let baked = run
        .world
        .get_resource::<phong_engine::lightmap::Lightmaps>()
        .is_some();
    let static_lights = run
        .world
        .query::<&Light>()
        .iter(&run.world)
        .filter(|l| l.enabled && matches!(l.mobility, Mobility::Static { .. }))
        .count();
    let r = run.world.resource::<Renderer>();
    let clusters = r.stats().light_clusters.map(|c| {
        json!({
            "clusters": c.clusters,
            "used_by_the_fragments": c.used,
            "longest_list": c.live_max,
            "mean_list": c.entries as f64 / c.clusters.max(1) as f64,
        })
    });
    json!({
        "objects_culled_fraction": culled / (drawn + culled).max(1.0),
        "objects_per_draw_call": drawn / calls.max(1.0),
        "lights_culled_by_range_per_frame": block("culled_by_range") / frames,
        "lights_dropped_for_capacity_per_frame": block("dropped_for_capacity") / frames,
        "lights_cut_by_distance_skip_per_frame": block("cut_by_distance_skip") / frames,
        "static_lights_baked_out_of_the_fragment_loop": if baked {
            static_lights.saturating_sub((block("mixed") / frames).round() as usize)
        } else {
            0
        },
        "light_clusters_last_frame": clusters,
        "pipelines_built": r.stats().pipelines,
        // Everything the engine wrote (light clusters, view data, composites
        // included) beside what writing every object's transform and the
        // whole light block each frame alone would have been.
        "upload_bytes": uploaded,
        "object_and_light_bytes_if_rewritten_each_frame": full,
    })
}

/// One CSV row per frame; accuracy columns empty where not sampled.
fn csv(report: &Value) -> String {
    let columns = [
        "frame",
        "transforms_ms",
        "gather_ms",
        "prepare_upload_ms",
        "record_submit_ms",
        "queue_wait_ms",
        "gpu_ms",
        "frame_ms",
        "upload_bytes",
        "upload_writes",
        "draw_calls",
        "objects_drawn",
        "objects_culled",
    ];
    let mut out = columns.join(",");
    out.push_str(",lights,mean_abs_255,max_abs_255,flip_mean\n");
    for r in report["per_frame"].as_array().into_iter().flatten() {
        let cells: Vec<String> = columns
            .iter()
            .map(|c| match &r[*c] {
                Value::Null => String::new(),
                v => v.to_string(),
            })
            .collect();
        out.push_str(&cells.join(","));
        let lights: Vec<String> = r["lights"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        out.push_str(&format!(",{}", lights.join(" ")));
        for k in ["mean_abs_255", "max_abs_255", "flip_mean"] {
            let v = &r["accuracy"][k];
            out.push(',');
            if !v.is_null() {
                out.push_str(&v.to_string());
            }
        }
        out.push('\n');
    }
    out
}
