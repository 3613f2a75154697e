//! The script format: what a scene script (RON, `assets/bench/*.ron`)
//! holds, as serde reads it.
//!
//! Text comes from [`super::load()`], which deserializes it into a
//! [`Script`] and checks its values; the runner's steps read it: the
//! camera keys and events go to [`super::actions`] frame by frame, the
//! sampling to the measurements of [`super::measure`].

use std::path::PathBuf;

use glam::{DVec3, Vec3};
use phong_engine::components::ShadingMethod;
use phong_engine::lightmap::LayerWeight;
use serde::Deserialize;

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
    /// Every component finite.
    pub(super) fn finite(&self) -> bool {
        self.0.iter().all(|v| v.is_finite())
    }

    /// As a double-precision vector.
    pub(super) fn dvec3(&self) -> DVec3 {
        DVec3::from(self.0)
    }

    /// As a single-precision vector.
    pub(super) fn vec3(&self) -> Vec3 {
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
    pub(super) fn valid(&self) -> bool {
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

    /// The mesh itself.
    pub(super) fn data(&self) -> phong_engine::components::MeshData {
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
