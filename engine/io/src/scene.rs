//! Scene files: a RON format describing a camera, scene and render settings,
//! named Phong materials, objects built from the primitives of
//! [`phong_core::mesh`], and lights, with a parent hierarchy.
//!
//! Data comes from `.ron` files (the format is documented in
//! `docs/scene-format.md`; examples live in `assets/scenes/`). It goes, as a
//! [`LoadedScene`], into a `bevy_ecs` World through [`LoadedScene::spawn`],
//! which creates the components of [`phong_core::components`] and the `ChildOf`
//! hierarchy that [`phong_core::transform`] propagates.
//!
//! Loading is two-phase: [`load_scene`] parses, validates every value,
//! builds and validates meshes and decodes textures without touching any
//! World; only a fully valid scene can be spawned, so a failed load leaves
//! the World unchanged. Files use degrees for angles; the components use
//! radians. Every error names the scene file, the item (camera, settings,
//! render, material, object or light, by name) and the field path.
//!
//! Baked lighting: objects and glTF entries marked `static` are spawned with
//! [`StaticGeometry`]; the `lightmaps` settings become
//! [`LoadedScene::bake`] (what `phong_bake::world::bake_world` bakes with) and
//! `light_layers` the [`LightLayers`] resource [`LoadedScene::spawn`]
//! inserts.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use bevy_ecs::hierarchy::ChildOf;
use bevy_ecs::name::Name;
use bevy_ecs::prelude::*;
use glam::{DQuat, DVec3, Vec2, Vec3};
use serde::Deserialize;
use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
use thiserror::Error;

use crate::gltf::{
    self as gltf_import, GltfError, GltfLoadOptions, GltfScene, SpawnOptions, SpawnedGltf,
};
use phong_core::auto_shading::{AutoShading, AutoShadingBudget};
use phong_core::components::Light;
use phong_core::components::{
    AlphaMode, Attenuation, BakeMode, Camera, LightKind, LightLayer, LightRange, Mesh, MeshData,
    Mobility, PhongMaterial, Projection, RangeWindow, RenderSettings, SceneSettings, Shading,
    ShadingMethod, SpotCone, StaticGeometry, TextureData, TextureRef, ToneMapping, Transform,
    UvTransform,
};
use phong_core::lightmap::BakeSettings;
use phong_core::lightmap::{LayerWeight, LightLayers};
use phong_core::mesh::{self, MeshError};
use phong_core::texture::{self, TextureError};
use phong_core::validate;

/// Largest accepted render width or height, pixels.
pub const MAX_RENDER_EDGE: u32 = 16384;
/// Largest accepted plane subdivision count (per side).
pub const MAX_PLANE_SUBDIVISIONS: u32 = 1024;
/// Largest accepted sphere segment count.
pub const MAX_SPHERE_SEGMENTS: u32 = 1024;
/// Largest accepted sphere ring count.
pub const MAX_SPHERE_RINGS: u32 = 1024;
/// Deepest accepted parent chain: the depth transform propagation follows.
pub use phong_core::transform::MAX_HIERARCHY_DEPTH;
/// Smallest accepted `lightmaps.max_atlas_size` (as the baker).
pub const MIN_ATLAS_SIZE: u32 = 64;
/// Largest accepted `lightmaps.max_atlas_size` (as the baker).
pub const MAX_ATLAS_SIZE: u32 = 16384;
/// Largest accepted `lightmaps.shadow_samples` (as the baker).
pub const MAX_SHADOW_SAMPLES: u32 = 256;

use phong_core::validate::MIN_DIRECTION_LENGTH;

// ---------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------

/// Why a scene file could not be loaded. Every message starts with the scene
/// file's path.
#[derive(Debug, Error)]
pub enum SceneError {
    /// The scene file could not be read.
    #[error("{file}: cannot read scene file: {source}")]
    Io {
        /// The scene file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid RON for the scene format (syntax, unknown or
    /// missing field, wrong type).
    #[error("{file}:{line}:{column}: {message}")]
    Parse {
        /// The scene file.
        file: String,
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{file}: {item}: {field} = {value}: {reason}")]
    Invalid {
        /// The scene file.
        file: String,
        /// The item holding the value: `camera`, `settings`, `render`,
        /// `material "name"`, `object "name"` or `light "name"`.
        item: String,
        /// Field path inside the item, e.g. `attenuation.kc`.
        field: String,
        /// The offending value as written.
        value: String,
        /// What is required.
        reason: String,
    },
    /// A material's texture could not be read or decoded.
    #[error("{file}: material \"{material}\": {field}.path = \"{path}\": {source}")]
    Texture {
        /// The scene file.
        file: String,
        /// The material name.
        material: String,
        /// The slot: `diffuse_map`, `specular_map`, `emission_map` or
        /// `ambient_map`.
        field: &'static str,
        /// The texture path as written in the scene file.
        path: String,
        /// The decoder's error (names the resolved path).
        source: Box<TextureError>,
    },
    /// A referenced glTF file could not be loaded.
    #[error("{file}: {item}: path = \"{path}\": {source}")]
    Gltf {
        /// The scene file.
        file: String,
        /// The entry: `gltf "path"` (or `gltf #N` when the path is empty).
        item: String,
        /// The glTF path as written in the scene file.
        path: String,
        /// The importer's error (names the resolved path).
        source: Box<GltfError>,
    },
    /// A generated mesh failed validation.
    #[error("{file}: object \"{object}\": mesh: {source}")]
    Mesh {
        /// The scene file.
        file: String,
        /// The object name.
        object: String,
        /// What is wrong with the mesh.
        source: MeshError,
    },
}

// ---------------------------------------------------------------------------
// The loaded (validated) scene
// ---------------------------------------------------------------------------

/// A validated scene: every value checked, meshes built, textures decoded.
/// Nothing here refers to a World until [`LoadedScene::spawn`].
#[derive(Clone, Debug)]
pub struct LoadedScene {
    /// The scene file it came from.
    pub path: PathBuf,
    /// The camera.
    pub camera: SceneCamera,
    /// Scene-wide lighting settings.
    pub settings: SceneSettings,
    /// Output settings.
    pub render: RenderSettings,
    /// Named materials, in file order (textures loaded).
    pub materials: Vec<SceneMaterial>,
    /// Objects, in file order.
    pub objects: Vec<SceneObject>,
    /// Lights, in file order.
    pub lights: Vec<SceneLight>,
    /// Referenced glTF files, in file order (loaded, overrides resolved).
    pub gltf: Vec<SceneGltf>,
    /// Lightmap bake settings (`lightmaps`; [`BakeSettings::default`] for
    /// fields the file leaves out).
    pub bake: BakeSettings,
    /// Run-time weights of the lightmap layers (`light_layers`; every layer
    /// on when the file has none), inserted as a resource by
    /// [`LoadedScene::spawn`].
    pub light_layers: LightLayers,
    /// The scene-wide automatic shading choice (`render: (shading:
    /// Auto(...))`, or `shading_override: Some(Auto(...))`), inserted as a
    /// resource by [`LoadedScene::spawn`]; `None` removes one left there.
    pub auto_shading: Option<AutoShading>,
}

/// A glTF file referenced by the scene, loaded, with its overrides.
#[derive(Clone, Debug)]
pub struct SceneGltf {
    /// The path as written in the scene file (relative to it).
    pub path: String,
    /// The loaded file.
    pub scene: GltfScene,
    /// The transform of a parent entity for the file's root nodes, if any.
    pub transform: Option<Transform>,
    /// The node (index into [`GltfScene::nodes`]) whose camera becomes the
    /// active one, if the entry chose one.
    pub camera: Option<usize>,
    /// Material overrides, in file order.
    pub materials: Vec<GltfMaterialOverride>,
    /// Light overrides, in file order.
    pub lights: Vec<GltfLightOverride>,
    /// Every mesh primitive the file spawns is static geometry
    /// ([`StaticGeometry`]).
    pub is_static: bool,
}

/// Replaces the material of every primitive whose glTF material has a name.
#[derive(Clone, Debug)]
pub struct GltfMaterialOverride {
    /// The glTF material name.
    pub gltf_material: String,
    /// The scene material's name.
    pub scene_material: String,
    /// The scene material (textures loaded).
    pub material: PhongMaterial,
}

/// Replaces the light of one glTF node.
#[derive(Clone, Debug)]
pub struct GltfLightOverride {
    /// The node's name.
    pub name: String,
    /// The node (index into [`GltfScene::nodes`]).
    pub node: usize,
    /// The new light.
    pub light: Light,
}

/// The entities spawned for one glTF entry.
#[derive(Clone, Debug)]
pub struct SpawnedSceneGltf {
    /// The parent entity of the file's roots (when the entry has a
    /// `transform`).
    pub root: Option<Entity>,
    /// The chosen camera's node entity, if the entry chose one.
    pub camera: Option<Entity>,
    /// What [`GltfScene::spawn`] created.
    pub spawned: SpawnedGltf,
}

/// The scene's camera.
#[derive(Clone, Debug)]
pub struct SceneCamera {
    /// Its transform (world space; the camera has no parent).
    pub transform: Transform,
    /// Projection and active flag.
    pub camera: Camera,
}

/// A named material.
#[derive(Clone, Debug)]
pub struct SceneMaterial {
    /// Its name in the file.
    pub name: String,
    /// The material, textures loaded.
    pub material: PhongMaterial,
}

/// An object: a mesh with a material and a transform.
#[derive(Clone, Debug)]
pub struct SceneObject {
    /// Unique name (objects and lights share one namespace).
    pub name: String,
    /// Local transform (relative to the parent, if any).
    pub transform: Transform,
    /// The mesh (identical primitives with the same `normals` option share
    /// one `MeshData`).
    pub mesh: Mesh,
    /// The material (the default material when the file names none).
    pub material: PhongMaterial,
    /// The material's name in the file, if one was named.
    pub material_name: Option<String>,
    /// The parent's name (an object or light), if any.
    pub parent: Option<String>,
    /// The object's own shading method (else the render settings' default).
    pub shading: Option<ShadingMethod>,
    /// The object's own budget for the automatic choice (`shading:
    /// Some(Auto(max_error_codes: ...))`), spawned as its component.
    pub auto_budget: Option<AutoShadingBudget>,
    /// Static geometry: spawned with [`StaticGeometry`] (lightmapped, casts
    /// baked shadows).
    pub is_static: bool,
}

/// A light.
#[derive(Clone, Debug)]
pub struct SceneLight {
    /// Unique name (objects and lights share one namespace).
    pub name: String,
    /// Local transform (relative to the parent, if any).
    pub transform: Transform,
    /// The light, angles in radians, directions unit length.
    pub light: Light,
    /// The parent's name (an object or light), if any.
    pub parent: Option<String>,
}

/// The entities [`LoadedScene::spawn`] created.
#[derive(Clone, Debug)]
pub struct SpawnedScene {
    /// The camera entity.
    pub camera: Entity,
    /// Object entities, in file order.
    pub objects: Vec<Entity>,
    /// Light entities, in file order.
    pub lights: Vec<Entity>,
    /// Every object and light entity by name.
    pub by_name: HashMap<String, Entity>,
    /// One per glTF entry, in file order.
    pub gltf: Vec<SpawnedSceneGltf>,
}

impl SpawnedScene {
    /// The entity of the object or light with this name.
    pub fn entity(&self, name: &str) -> Option<Entity> {
        self.by_name.get(name).copied()
    }
}

impl LoadedScene {
    /// Spawns the camera (`Transform`, `Camera`), every object (`Transform`,
    /// `Mesh`, `PhongMaterial`, `Name`, `ChildOf`, and [`StaticGeometry`]
    /// when static) and light (`Transform`, `Light`, `Name`, `ChildOf`), and
    /// inserts the [`SceneSettings`], [`RenderSettings`] and [`LightLayers`]
    /// resources (replacing existing ones).
    ///
    /// Each glTF entry is spawned with [`GltfScene::spawn`] (no default
    /// camera or lights), its roots parented to an entity with the entry's
    /// transform when it has one, then its material and light overrides are
    /// applied. When an entry chose a camera, that camera is the only active
    /// one (the scene's own camera is spawned inactive); the cameras of other
    /// entries are always made inactive.
    pub fn spawn(&self, world: &mut World) -> SpawnedScene {
        let gltf_camera = self.gltf.iter().any(|g| g.camera.is_some());
        let mut scene_camera = self.camera.camera;
        scene_camera.active &= !gltf_camera;
        let camera = world
            .spawn((self.camera.transform, scene_camera, Name::new("camera")))
            .id();
        let mut by_name = HashMap::new();
        let mut objects = Vec::with_capacity(self.objects.len());
        for o in &self.objects {
            let e = world
                .spawn((
                    o.transform,
                    o.mesh.clone(),
                    o.material.clone(),
                    Name::new(o.name.clone()),
                ))
                .id();
            if let Some(method) = o.shading {
                world.entity_mut(e).insert(Shading(method));
            }
            if let Some(budget) = o.auto_budget {
                world.entity_mut(e).insert(budget);
            }
            if o.is_static {
                world.entity_mut(e).insert(StaticGeometry);
            }
            by_name.insert(o.name.clone(), e);
            objects.push(e);
        }
        let mut lights = Vec::with_capacity(self.lights.len());
        for l in &self.lights {
            let e = world
                .spawn((l.transform, l.light.clone(), Name::new(l.name.clone())))
                .id();
            by_name.insert(l.name.clone(), e);
            lights.push(e);
        }
        // Parents after every entity exists. Names were validated on load;
        // a caller who edited the fields gets a warning, not a panic.
        let links = self
            .objects
            .iter()
            .map(|o| (&o.name, &o.parent))
            .chain(self.lights.iter().map(|l| (&l.name, &l.parent)));
        for (name, parent) in links {
            let Some(parent) = parent else { continue };
            match (by_name.get(name), by_name.get(parent)) {
                (Some(&child), Some(&p)) if child != p => {
                    world.entity_mut(child).insert(ChildOf(p));
                }
                _ => {
                    log::warn!("scene: \"{name}\": parent \"{parent}\" not found; left unparented")
                }
            }
        }
        let options = SpawnOptions {
            default_camera: false,
            default_lights: false,
            aspect: self.render.width as f64 / self.render.height.max(1) as f64,
        };
        let gltf = self.gltf.iter().map(|g| g.spawn(world, &options)).collect();
        world.insert_resource(self.settings);
        world.insert_resource(self.render);
        world.insert_resource(self.light_layers.clone());
        match self.auto_shading {
            Some(auto) => world.insert_resource(auto),
            None => {
                world.remove_resource::<AutoShading>();
            }
        }
        SpawnedScene {
            camera,
            objects,
            lights,
            by_name,
            gltf,
        }
    }
}

impl SceneGltf {
    fn spawn(&self, world: &mut World, options: &SpawnOptions) -> SpawnedSceneGltf {
        let spawned = self.scene.spawn(world, options);
        if self.is_static {
            for &e in &spawned.primitives {
                world.entity_mut(e).insert(StaticGeometry);
            }
        }
        let root = self.transform.map(|t| {
            let root = world.spawn((t, Name::new(self.path.clone()))).id();
            for &r in &spawned.roots {
                world.entity_mut(r).insert(ChildOf(root));
            }
            root
        });
        // Primitive entities are in node order, like the primitives.
        let primitives = self.scene.nodes.iter().flat_map(|n| &n.primitives);
        for (p, &e) in primitives.zip(&spawned.primitives) {
            let Some(name) = &p.material_name else {
                continue;
            };
            if let Some(o) = self.materials.iter().find(|o| &o.gltf_material == name) {
                world.entity_mut(e).insert(o.material.clone());
            }
        }
        for o in &self.lights {
            match spawned.nodes.get(o.node) {
                Some(&e) => {
                    world.entity_mut(e).insert(o.light.clone());
                }
                None => log::warn!("scene: glTF light \"{}\" not found; not overridden", o.name),
            }
        }
        for (i, n) in self.scene.nodes.iter().enumerate() {
            if n.camera.is_none() {
                continue;
            }
            if let Some(mut c) = spawned
                .nodes
                .get(i)
                .and_then(|&e| world.get_mut::<Camera>(e))
            {
                c.active = self.camera == Some(i);
            }
        }
        SpawnedSceneGltf {
            root,
            camera: self.camera.and_then(|i| spawned.nodes.get(i).copied()),
            spawned,
        }
    }
}

/// Reads, parses and validates a scene file, builds its meshes and loads
/// its textures (paths relative to the scene file). Touches no World.
pub fn load_scene(path: &Path) -> Result<LoadedScene, SceneError> {
    load_scene_with(path, &GltfLoadOptions::default())
}

/// [`load_scene`], with the options for the glTF files the scene names
/// (their own URIs; the scene's paths are always relative to the scene).
pub fn load_scene_with(path: &Path, gltf: &GltfLoadOptions) -> Result<LoadedScene, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
        file: path.display().to_string(),
        source,
    })?;
    parse_scene_str_with(&text, path, gltf)
}

/// Parses and validates scene text as if read from `file` (used in error
/// messages and to resolve texture paths).
pub fn parse_scene_str(text: &str, file: &Path) -> Result<LoadedScene, SceneError> {
    parse_scene_str_with(text, file, &GltfLoadOptions::default())
}

/// [`parse_scene_str`] with glTF options.
pub fn parse_scene_str_with(
    text: &str,
    file: &Path,
    gltf: &GltfLoadOptions,
) -> Result<LoadedScene, SceneError> {
    let file_label = file.display().to_string();
    let options =
        ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME);
    let def: SceneDef = options.from_str(text).map_err(|e| SceneError::Parse {
        file: file_label.clone(),
        line: e.span.start.line,
        column: e.span.start.col,
        message: e.code.to_string(),
    })?;
    Builder {
        file: &file_label,
        dir: file.parent().map(Path::to_path_buf).unwrap_or_default(),
        gltf: *gltf,
    }
    .build(def, file)
}

/// Loads a scene and spawns it; on any error the World is left unchanged.
pub fn load_into(path: &Path, world: &mut World) -> Result<SpawnedScene, SceneError> {
    Ok(load_scene(path)?.spawn(world))
}

// ---------------------------------------------------------------------------
// File format (serde)
// ---------------------------------------------------------------------------

/// A fixed-length list written as `[a, b, c]`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Arr<T, const N: usize>([T; N]);

impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Deserialize<'de> for Arr<T, N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T, const N: usize>(PhantomData<T>);
        impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Visitor<'de> for V<T, N> {
            type Value = Arr<T, N>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "a list of {N} numbers `[...]`")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut out = [T::default(); N];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                if seq.next_element::<de::IgnoredAny>()?.is_some() {
                    return Err(de::Error::invalid_length(N + 1, &self));
                }
                Ok(Arr(out))
            }
        }
        d.deserialize_seq(V::<T, N>(PhantomData))
    }
}

type F3 = Arr<f32, 3>;
type D3 = Arr<f64, 3>;

/// A map `{ "name": value }` kept in file order, duplicates preserved (so
/// that validation can name them).
#[derive(Debug)]
struct NamedMap<T>(Vec<(String, T)>);

impl<T> Default for NamedMap<T> {
    fn default() -> Self {
        Self(Vec::new())
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for NamedMap<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for V<T> {
            type Value = NamedMap<T>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a map { \"name\": (...) }")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, T>()? {
                    out.push((k, v));
                }
                Ok(NamedMap(out))
            }
        }
        d.deserialize_map(V(PhantomData))
    }
}

fn yes() -> bool {
    true
}
fn ones() -> F3 {
    Arr([1.0; 3])
}
fn up_y() -> D3 {
    Arr([0.0, 1.0, 0.0])
}
fn d_fov() -> f64 {
    60.0
}
fn d_near() -> f64 {
    0.1
}
fn d_far() -> f64 {
    100.0
}
fn d_one_u32() -> u32 {
    1
}
fn d_segments() -> u32 {
    32
}
fn d_rings() -> u32 {
    16
}
fn d_crease() -> f32 {
    mesh::DEFAULT_CREASE_ANGLE_DEGREES
}
fn d_cutoff() -> f32 {
    0.5
}
fn d_flicker_rate() -> f32 {
    10.0
}

#[derive(Deserialize)]
#[serde(rename = "Scene", deny_unknown_fields)]
struct SceneDef {
    #[serde(default)]
    camera: CameraDef,
    #[serde(default)]
    settings: SettingsDef,
    #[serde(default)]
    render: RenderDef,
    #[serde(default)]
    materials: NamedMap<MaterialDef>,
    #[serde(default)]
    objects: Vec<ObjectDef>,
    #[serde(default)]
    lights: Vec<LightDef>,
    #[serde(default)]
    gltf: Vec<GltfDef>,
    #[serde(default)]
    lightmaps: LightmapsDef,
    #[serde(default)]
    light_layers: NamedMap<LayerWeightDef>,
}

/// `lightmaps: (...)`: the bake settings, every field optional with the
/// value of [`BakeSettings::default`].
#[derive(Deserialize)]
#[serde(rename = "Lightmaps", deny_unknown_fields, default)]
struct LightmapsDef {
    texels_per_metre: f64,
    gutter_texels: u32,
    max_atlas_size: u32,
    chart_angle_degrees: f64,
    shadow_samples: u32,
    light_radius: f64,
}

impl Default for LightmapsDef {
    fn default() -> Self {
        let d = BakeSettings::default();
        Self {
            texels_per_metre: d.texels_per_metre,
            gutter_texels: d.gutter_texels,
            max_atlas_size: d.max_atlas_size,
            chart_angle_degrees: d.chart_angle_degrees,
            shadow_samples: d.shadow_samples,
            light_radius: d.light_radius,
        }
    }
}

/// A layer's weight in `light_layers`.
#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
enum LayerWeightDef {
    On,
    Off,
    Dimmed(f32),
    Flicker {
        pattern: String,
        #[serde(default = "d_flicker_rate")]
        rate_hz: f32,
    },
}

impl LayerWeightDef {
    fn weight(&self) -> LayerWeight {
        match self {
            LayerWeightDef::On => LayerWeight::On,
            LayerWeightDef::Off => LayerWeight::Off,
            LayerWeightDef::Dimmed(w) => LayerWeight::Dimmed(*w),
            LayerWeightDef::Flicker { pattern, rate_hz } => LayerWeight::Flicker {
                pattern: pattern.clone(),
                rate_hz: *rate_hz,
            },
        }
    }
}

/// The name in `light_layers` of the base layer.
pub const BASE_LAYER_NAME: &str = "base";

#[derive(Deserialize)]
#[serde(rename = "Gltf", deny_unknown_fields)]
struct GltfDef {
    path: String,
    #[serde(default)]
    transform: Option<TransformDef>,
    #[serde(default)]
    camera: Option<String>,
    #[serde(default)]
    materials: NamedMap<String>,
    #[serde(default)]
    lights: NamedMap<LightOverrideDef>,
    #[serde(default, rename = "static")]
    is_static: bool,
}

/// A light override: the fields of [`LightDef`] except name, position,
/// transform and parent; `kind` defaults to the glTF light's own kind.
#[derive(Deserialize)]
#[serde(rename = "Light", deny_unknown_fields)]
struct LightOverrideDef {
    #[serde(default)]
    kind: Option<LightKindDef>,
    #[serde(default)]
    ambient: F3Zero,
    #[serde(default = "ones")]
    diffuse: F3,
    #[serde(default = "ones")]
    specular: F3,
    #[serde(default)]
    attenuation: AttenuationDef,
    #[serde(default)]
    range: Option<RangeDef>,
    #[serde(default = "yes")]
    enabled: bool,
    #[serde(default)]
    mobility: MobilityDef,
}

#[derive(Deserialize)]
#[serde(rename = "Camera", deny_unknown_fields, default)]
struct CameraDef {
    position: Option<D3>,
    look_at: Option<D3>,
    up: Option<D3>,
    transform: Option<TransformDef>,
    projection: ProjectionDef,
    active: bool,
}

impl Default for CameraDef {
    fn default() -> Self {
        Self {
            position: None,
            look_at: None,
            up: None,
            transform: None,
            projection: ProjectionDef::default(),
            active: true,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
enum ProjectionDef {
    Perspective {
        #[serde(default = "d_fov")]
        fov_y: f64,
        #[serde(default = "d_near")]
        near: f64,
        #[serde(default = "d_far")]
        far: f64,
    },
    Orthographic {
        height: f64,
        #[serde(default = "d_near")]
        near: f64,
        #[serde(default = "d_far")]
        far: f64,
    },
}

impl Default for ProjectionDef {
    fn default() -> Self {
        Self::Perspective {
            fov_y: d_fov(),
            near: d_near(),
            far: d_far(),
        }
    }
}

#[derive(Deserialize)]
#[serde(rename = "Transform", deny_unknown_fields, default)]
struct TransformDef {
    translation: D3,
    rotation: RotationDef,
    scale: D3,
}

impl Default for TransformDef {
    fn default() -> Self {
        Self {
            translation: Arr([0.0; 3]),
            rotation: RotationDef::Euler(0.0, 0.0, 0.0),
            scale: Arr([1.0; 3]),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
enum RotationDef {
    /// Degrees about the parent's X, then Y, then Z axes.
    Euler(f64, f64, f64),
    /// Local -Z towards `target` (parent space), local +Y towards `up`.
    LookAt {
        target: D3,
        #[serde(default = "up_y")]
        up: D3,
    },
    /// A quaternion (x, y, z, w), normalised on load.
    Quat(f64, f64, f64, f64),
}

#[derive(Deserialize)]
#[serde(rename = "Settings", deny_unknown_fields, default)]
struct SettingsDef {
    ambient: F3,
    exposure: f32,
    background: F3,
    tone_mapping: ToneMappingDef,
}

impl Default for SettingsDef {
    fn default() -> Self {
        Self {
            ambient: Arr([0.0; 3]),
            exposure: 1.0,
            background: Arr([0.0; 3]),
            tone_mapping: ToneMappingDef::None,
        }
    }
}

#[derive(Deserialize, Default)]
enum ToneMappingDef {
    #[default]
    None,
    Reinhard,
}

#[derive(Deserialize)]
#[serde(rename = "Render", deny_unknown_fields, default)]
struct RenderDef {
    width: u32,
    height: u32,
    shading: ShadingDef,
    shading_override: Option<ShadingDef>,
    msaa: u32,
}

impl Default for RenderDef {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            shading: ShadingDef::Phong,
            shading_override: None,
            msaa: 1,
        }
    }
}

#[derive(Deserialize, Default, Clone, Copy)]
enum ShadingDef {
    Flat,
    Gouraud,
    #[default]
    Phong,
    /// The automatic choice (`phong_core::auto_shading`); a field left out
    /// takes the engine's default.
    Auto {
        #[serde(default)]
        max_error_codes: Option<f64>,
        #[serde(default)]
        enter: Option<f64>,
        #[serde(default)]
        vertex_cost: Option<f64>,
    },
}

/// A validated `shading` value: a method, or the automatic choice.
#[derive(Clone, Copy)]
enum ShadingChoice {
    Method(ShadingMethod),
    Auto(AutoShading),
}

#[derive(Deserialize)]
#[serde(rename = "Material", deny_unknown_fields, default)]
struct MaterialDef {
    ambient: F3,
    diffuse: F3,
    specular: F3,
    shininess: f32,
    emission: F3,
    alpha: f32,
    alpha_mode: AlphaModeDef,
    diffuse_map: Option<MapDef>,
    specular_map: Option<MapDef>,
    emission_map: Option<MapDef>,
    ambient_map: Option<MapDef>,
    gloss_from_specular_alpha: bool,
    two_sided: bool,
}

impl Default for MaterialDef {
    fn default() -> Self {
        let d = PhongMaterial::default();
        Self {
            ambient: Arr(d.ambient.to_array()),
            diffuse: Arr(d.diffuse.to_array()),
            specular: Arr(d.specular.to_array()),
            shininess: d.shininess,
            emission: Arr(d.emission.to_array()),
            alpha: d.alpha,
            alpha_mode: AlphaModeDef::Opaque,
            diffuse_map: None,
            specular_map: None,
            emission_map: None,
            ambient_map: None,
            gloss_from_specular_alpha: d.gloss_from_specular_alpha,
            two_sided: d.two_sided,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
enum AlphaModeDef {
    Opaque,
    Mask {
        #[serde(default = "d_cutoff")]
        cutoff: f32,
    },
    Blend,
}

#[derive(Deserialize)]
#[serde(rename = "Map", deny_unknown_fields)]
struct MapDef {
    path: String,
    #[serde(default)]
    uv_set: u32,
    #[serde(default)]
    transform: UvTransformDef,
    #[serde(default = "yes")]
    srgb: bool,
    #[serde(default)]
    sampler: SamplerDef,
}

/// A map's sampler; every field optional (repeat wrap, linear filters).
#[derive(Deserialize, Default)]
#[serde(rename = "Sampler", deny_unknown_fields, default)]
struct SamplerDef {
    wrap_u: WrapDef,
    wrap_v: WrapDef,
    mag_filter: FilterDef,
    min_filter: FilterDef,
    mipmap_filter: FilterDef,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename = "WrapMode")]
enum WrapDef {
    #[default]
    Repeat,
    MirroredRepeat,
    ClampToEdge,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename = "FilterMode")]
enum FilterDef {
    Nearest,
    #[default]
    Linear,
}

impl SamplerDef {
    fn settings(&self) -> phong_core::components::SamplerSettings {
        use phong_core::components::{FilterMode, WrapMode};
        let wrap = |w: WrapDef| match w {
            WrapDef::Repeat => WrapMode::Repeat,
            WrapDef::MirroredRepeat => WrapMode::MirroredRepeat,
            WrapDef::ClampToEdge => WrapMode::ClampToEdge,
        };
        let filter = |f: FilterDef| match f {
            FilterDef::Nearest => FilterMode::Nearest,
            FilterDef::Linear => FilterMode::Linear,
        };
        phong_core::components::SamplerSettings {
            wrap_u: wrap(self.wrap_u),
            wrap_v: wrap(self.wrap_v),
            mag_filter: filter(self.mag_filter),
            min_filter: filter(self.min_filter),
            mipmap_filter: filter(self.mipmap_filter),
        }
    }
}

#[derive(Deserialize)]
#[serde(rename = "UvTransform", deny_unknown_fields, default)]
struct UvTransformDef {
    offset: Arr<f32, 2>,
    rotation: f32,
    scale: Arr<f32, 2>,
}

impl Default for UvTransformDef {
    fn default() -> Self {
        Self {
            offset: Arr([0.0; 2]),
            rotation: 0.0,
            scale: Arr([1.0; 2]),
        }
    }
}

#[derive(Deserialize)]
#[serde(rename = "Object", deny_unknown_fields)]
struct ObjectDef {
    name: String,
    mesh: MeshDef,
    #[serde(default)]
    material: Option<String>,
    #[serde(default)]
    transform: TransformDef,
    #[serde(default)]
    parent: Option<String>,
    #[serde(default)]
    normals: NormalsDef,
    #[serde(default)]
    shading: Option<ShadingDef>,
    #[serde(default, rename = "static")]
    is_static: bool,
}

/// How an object's mesh gets its normals.
#[derive(Deserialize, Clone, Copy, Default)]
#[serde(deny_unknown_fields)]
enum NormalsDef {
    /// The primitive's own normals.
    #[default]
    Keep,
    /// [`mesh::with_face_normals`].
    Face,
    /// [`mesh::with_averaged_normals`], crease in degrees.
    Averaged {
        #[serde(default = "d_crease")]
        crease: f32,
    },
}

#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
enum MeshDef {
    Plane {
        size: f32,
        #[serde(default = "d_one_u32")]
        subdivisions: u32,
    },
    Cube {
        size: f32,
    },
    Sphere {
        radius: f32,
        #[serde(default = "d_segments")]
        segments: u32,
        #[serde(default = "d_rings")]
        rings: u32,
    },
    Cylinder {
        radius: f32,
        height: f32,
        #[serde(default = "d_segments")]
        segments: u32,
        #[serde(default = "d_one_u32")]
        rings: u32,
    },
}

#[derive(Deserialize)]
#[serde(rename = "Light", deny_unknown_fields)]
struct LightDef {
    name: String,
    kind: LightKindDef,
    #[serde(default)]
    ambient: F3Zero,
    #[serde(default = "ones")]
    diffuse: F3,
    #[serde(default = "ones")]
    specular: F3,
    #[serde(default)]
    attenuation: AttenuationDef,
    #[serde(default)]
    range: Option<RangeDef>,
    #[serde(default = "yes")]
    enabled: bool,
    #[serde(default)]
    mobility: MobilityDef,
    #[serde(default)]
    position: Option<D3>,
    #[serde(default)]
    transform: Option<TransformDef>,
    #[serde(default)]
    parent: Option<String>,
}

/// `[f32; 3]` defaulting to zero.
#[derive(Deserialize, Clone, Copy)]
#[serde(transparent)]
struct F3Zero(F3);

impl Default for F3Zero {
    fn default() -> Self {
        Self(Arr([0.0; 3]))
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
enum LightKindDef {
    Directional { direction: F3 },
    Point,
    Spot { direction: F3, cone: ConeDef },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
enum ConeDef {
    Exponent {
        cutoff: f32,
        #[serde(default)]
        exponent: f32,
    },
    Smooth {
        inner: f32,
        outer: f32,
    },
}

#[derive(Deserialize)]
#[serde(rename = "Attenuation", deny_unknown_fields, default)]
struct AttenuationDef {
    kc: f32,
    kl: f32,
    kq: f32,
}

impl Default for AttenuationDef {
    fn default() -> Self {
        Self {
            kc: 1.0,
            kl: 0.0,
            kq: 0.0,
        }
    }
}

#[derive(Deserialize)]
#[serde(rename = "Range", deny_unknown_fields)]
struct RangeDef {
    radius: f32,
    #[serde(default)]
    window: WindowDef,
}

#[derive(Deserialize, Default)]
enum WindowDef {
    #[default]
    Hard,
    Smooth,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
enum MobilityDef {
    #[default]
    Dynamic,
    Static {
        #[serde(default)]
        mode: BakeModeDef,
        #[serde(default)]
        layer: LayerDef,
    },
}

#[derive(Deserialize, Default)]
enum BakeModeDef {
    #[default]
    Baked,
    Mixed,
}

#[derive(Deserialize, Default)]
enum LayerDef {
    #[default]
    Base,
    Group(String),
}

// ---------------------------------------------------------------------------
// Validation and building
// ---------------------------------------------------------------------------

/// Formats a list of numbers as written in files: `[1, 0.5, -2]`.
fn list<T: fmt::Display>(v: &[T]) -> String {
    let parts: Vec<String> = v.iter().map(|x| x.to_string()).collect();
    format!("[{}]", parts.join(", "))
}

/// Degrees to radians for an f32 angle, via f64.
fn rad(deg: f32) -> f32 {
    (deg as f64).to_radians() as f32
}

/// Names the item values belong to, for error messages.
struct At<'a> {
    file: &'a str,
    item: String,
}

impl At<'_> {
    fn err(&self, field: &str, value: impl fmt::Display, reason: impl Into<String>) -> SceneError {
        SceneError::Invalid {
            file: self.file.to_string(),
            item: self.item.clone(),
            field: field.to_string(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// A broken component rule, named as the scene format names the field.
    fn invalid(&self, e: validate::Invalid) -> SceneError {
        let field = match e.field {
            "attenuation.constant" => "attenuation.kc",
            "attenuation.linear" => "attenuation.kl",
            "attenuation.quadratic" => "attenuation.kq",
            f => f,
        };
        let value = match e.field {
            "attenuation" => "(kc: 0, kl: 0, kq: 0)".to_string(),
            _ => e.value,
        };
        self.err(field, value, e.reason)
    }

    fn finite32(&self, field: &str, v: f32) -> Result<f32, SceneError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(field, v, "must be a finite number"))
        }
    }

    fn finite64(&self, field: &str, v: f64) -> Result<f64, SceneError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(field, v, "must be a finite number"))
        }
    }

    fn vec32<const N: usize>(&self, field: &str, v: Arr<f32, N>) -> Result<[f32; N], SceneError> {
        if v.0.iter().all(|x| x.is_finite()) {
            Ok(v.0)
        } else {
            Err(self.err(field, list(&v.0), "every component must be a finite number"))
        }
    }

    fn vec64(&self, field: &str, v: D3) -> Result<DVec3, SceneError> {
        if v.0.iter().all(|x| x.is_finite()) {
            Ok(DVec3::from_array(v.0))
        } else {
            Err(self.err(field, list(&v.0), "every component must be a finite number"))
        }
    }

    /// A linear RGB colour: finite, every channel >= 0.
    fn colour(&self, field: &str, v: F3) -> Result<Vec3, SceneError> {
        let c = self.vec32(field, v)?;
        if c.iter().any(|&x| x < 0.0) {
            return Err(self.err(field, list(&c), "colour channels must be >= 0"));
        }
        Ok(Vec3::from_array(c))
    }

    /// A finite value > 0.
    fn positive(&self, field: &str, v: f32) -> Result<f32, SceneError> {
        let v = self.finite32(field, v)?;
        if v <= 0.0 {
            return Err(self.err(field, v, "must be > 0"));
        }
        Ok(v)
    }

    /// A direction: finite and not zero-length; returned normalised.
    fn direction(&self, field: &str, v: F3) -> Result<Vec3, SceneError> {
        let d = self.vec32(field, v)?;
        let d64 = DVec3::new(d[0] as f64, d[1] as f64, d[2] as f64);
        if d64.length() < MIN_DIRECTION_LENGTH {
            return Err(self.err(field, list(&d), "direction must not be zero-length"));
        }
        Ok((d64 / d64.length()).as_vec3())
    }

    fn name_ok(&self, field: &str, name: &str) -> Result<(), SceneError> {
        if name.is_empty() {
            return Err(self.err(field, "\"\"", "must not be empty"));
        }
        Ok(())
    }

    /// A transform; `field` is the path of the transform itself.
    fn transform(&self, field: &str, t: &TransformDef) -> Result<Transform, SceneError> {
        let translation = self.vec64(&format!("{field}.translation"), t.translation)?;
        let scale = self.vec64(&format!("{field}.scale"), t.scale)?;
        if scale.to_array().contains(&0.0) {
            return Err(self.err(
                &format!("{field}.scale"),
                list(&t.scale.0),
                "scale components must be non-zero",
            ));
        }
        let rotation = self.rotation(&format!("{field}.rotation"), &t.rotation, translation)?;
        Ok(Transform {
            translation,
            rotation,
            scale,
        })
    }

    fn rotation(&self, field: &str, r: &RotationDef, from: DVec3) -> Result<DQuat, SceneError> {
        match *r {
            RotationDef::Euler(x, y, z) => {
                let [x, y, z] = self
                    .vec64(field, Arr([x, y, z]))
                    .map_err(|_| {
                        self.err(
                            field,
                            format!("Euler({x}, {y}, {z})"),
                            "every angle must be a finite number",
                        )
                    })?
                    .to_array();
                Ok(DQuat::from_rotation_z(z.to_radians())
                    * DQuat::from_rotation_y(y.to_radians())
                    * DQuat::from_rotation_x(x.to_radians()))
            }
            RotationDef::Quat(x, y, z, w) => {
                let q = [x, y, z, w];
                let shown = format!("Quat({x}, {y}, {z}, {w})");
                if !q.iter().all(|v| v.is_finite()) {
                    return Err(self.err(field, shown, "every component must be a finite number"));
                }
                let q = DQuat::from_xyzw(x, y, z, w);
                if q.length() < MIN_DIRECTION_LENGTH {
                    return Err(self.err(field, shown, "quaternion must not be zero-length"));
                }
                Ok(q.normalize())
            }
            RotationDef::LookAt { target, up } => {
                let target_v = self.vec64(&format!("{field}.target"), target)?;
                let up_v = self.vec64(&format!("{field}.up"), up)?;
                self.look_at(
                    &format!("{field}.target"),
                    &format!("{field}.up"),
                    from,
                    target_v,
                    target,
                    up_v,
                    up,
                )
            }
        }
    }

    /// The rotation of [`Transform::looking_at`], with the degenerate cases
    /// rejected instead of patched.
    #[allow(clippy::too_many_arguments)]
    fn look_at(
        &self,
        target_field: &str,
        up_field: &str,
        from: DVec3,
        target: DVec3,
        target_raw: D3,
        up: DVec3,
        up_raw: D3,
    ) -> Result<DQuat, SceneError> {
        let forward = target - from;
        if forward.length() < MIN_DIRECTION_LENGTH {
            return Err(self.err(
                target_field,
                list(&target_raw.0),
                "look-at target must differ from the position",
            ));
        }
        if up.length() < MIN_DIRECTION_LENGTH {
            return Err(self.err(up_field, list(&up_raw.0), "up must not be zero-length"));
        }
        if forward.normalize().cross(up.normalize()).length() < MIN_DIRECTION_LENGTH {
            return Err(self.err(
                up_field,
                list(&up_raw.0),
                "up must not be parallel to the viewing direction",
            ));
        }
        Ok(Transform::from_translation(from)
            .looking_at(target, up)
            .rotation)
    }

    fn map(&self, field: &'static str, m: &MapDef) -> Result<MapSpec, SceneError> {
        if m.path.is_empty() {
            return Err(self.err(&format!("{field}.path"), "\"\"", "must not be empty"));
        }
        if m.uv_set > 1 {
            return Err(self.err(&format!("{field}.uv_set"), m.uv_set, "must be 0 or 1"));
        }
        let offset = self.vec32(&format!("{field}.transform.offset"), m.transform.offset)?;
        let rotation =
            self.finite32(&format!("{field}.transform.rotation"), m.transform.rotation)?;
        let scale = self.vec32(&format!("{field}.transform.scale"), m.transform.scale)?;
        Ok(MapSpec {
            field,
            path: m.path.clone(),
            uv_set: m.uv_set as u8,
            transform: UvTransform {
                offset: Vec2::from_array(offset),
                rotation: rad(rotation),
                scale: Vec2::from_array(scale),
            },
            srgb: m.srgb,
            sampler: m.sampler.settings(),
        })
    }
}

/// Puts `prefix.` in front of an invalid-value error's field path.
fn prefix_field(e: SceneError, prefix: &str) -> SceneError {
    match e {
        SceneError::Invalid {
            file,
            item,
            field,
            value,
            reason,
        } => SceneError::Invalid {
            file,
            item,
            field: format!("{prefix}.{field}"),
            value,
            reason,
        },
        e => e,
    }
}

/// The node whose camera has this node name or glTF camera name.
fn find_camera(scene: &GltfScene, resolved: &Path, name: &str) -> Option<usize> {
    let by_node = scene
        .nodes
        .iter()
        .position(|n| n.camera.is_some() && n.name == name);
    if by_node.is_some() {
        return by_node;
    }
    // Camera names are not kept by the importer: read them from the JSON.
    let doc = ::gltf::Gltf::open(resolved).ok()?;
    let indices: Vec<usize> = doc
        .cameras()
        .filter(|c| c.name() == Some(name))
        .map(|c| c.index())
        .collect();
    scene.nodes.iter().position(|n| {
        n.camera
            .as_ref()
            .is_some_and(|c| indices.contains(&c.gltf_index))
    })
}

/// A validated texture slot, not yet loaded.
struct MapSpec {
    field: &'static str,
    path: String,
    uv_set: u8,
    transform: UvTransform,
    srgb: bool,
    sampler: phong_core::components::SamplerSettings,
}

/// A validated primitive, usable as a sharing key.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
enum MeshKey {
    Plane {
        size: u32,
        subdivisions: u32,
    },
    Cube {
        size: u32,
    },
    Sphere {
        radius: u32,
        segments: u32,
        rings: u32,
    },
    Cylinder {
        radius: u32,
        height: u32,
        segments: u32,
        rings: u32,
    },
}

/// A validated normals option, usable as a sharing key.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
enum NormalsKey {
    Keep,
    Face,
    /// Crease angle in degrees, as f32 bits.
    Averaged {
        crease: u32,
    },
}

impl NormalsKey {
    fn apply(self, data: MeshData) -> MeshData {
        match self {
            NormalsKey::Keep => data,
            NormalsKey::Face => mesh::with_face_normals(&data),
            NormalsKey::Averaged { crease } => {
                mesh::with_averaged_normals(&data, rad(f32::from_bits(crease)))
            }
        }
    }
}

impl MeshKey {
    fn build(self) -> MeshData {
        match self {
            MeshKey::Plane { size, subdivisions } => {
                mesh::plane(f32::from_bits(size), subdivisions)
            }
            MeshKey::Cube { size } => mesh::cube(f32::from_bits(size)),
            MeshKey::Sphere {
                radius,
                segments,
                rings,
            } => mesh::uv_sphere(f32::from_bits(radius), segments, rings),
            MeshKey::Cylinder {
                radius,
                height,
                segments,
                rings,
            } => mesh::cylinder(
                f32::from_bits(radius),
                f32::from_bits(height),
                segments,
                rings,
            ),
        }
    }
}

struct Builder<'a> {
    file: &'a str,
    dir: PathBuf,
    gltf: GltfLoadOptions,
}

impl Builder<'_> {
    fn at(&self, item: String) -> At<'_> {
        At {
            file: self.file,
            item,
        }
    }

    fn build(&self, mut def: SceneDef, file: &Path) -> Result<LoadedScene, SceneError> {
        let gltf_defs = std::mem::take(&mut def.gltf);
        let camera = self.camera(&def.camera)?;
        let settings = self.settings(&def.settings)?;
        let (render, auto_shading, auto_override) = self.render(&def.render)?;
        let bake = self.lightmaps(&def.lightmaps)?;
        let layer_weights = self.light_layer_weights(&def.light_layers)?;

        // Materials: values first, textures after everything validates.
        let mut materials: Vec<(String, PhongMaterial, Vec<MapSpec>)> = Vec::new();
        let mut material_index: HashMap<String, usize> = HashMap::new();
        for (i, (name, m)) in def.materials.0.iter().enumerate() {
            let at = self.at(if name.is_empty() {
                format!("material #{i}")
            } else {
                format!("material \"{name}\"")
            });
            at.name_ok("name", name)?;
            if material_index.contains_key(name) {
                return Err(at.err("name", format!("\"{name}\""), "duplicate material name"));
            }
            let (material, maps) = self.material(&at, m)?;
            material_index.insert(name.clone(), materials.len());
            materials.push((name.clone(), material, maps));
        }

        // Objects and lights share one namespace.
        #[derive(Clone, Copy)]
        enum Node {
            Object(usize),
            Light(usize),
        }
        let mut names: HashMap<String, Node> = HashMap::new();
        let mut object_parts = Vec::new();
        for (i, o) in def.objects.iter().enumerate() {
            let at = self.item_at("object", i, &o.name);
            at.name_ok("name", &o.name)?;
            if let Some(prev) = names.get(&o.name) {
                return Err(at.err(
                    "name",
                    format!("\"{}\"", o.name),
                    duplicate(prev_kind(*prev)),
                ));
            }
            names.insert(o.name.clone(), Node::Object(i));
            let key = (self.mesh(&at, o.mesh)?, self.normals(&at, o.normals)?);
            let transform = at.transform("transform", &o.transform)?;
            let material = match &o.material {
                None => None,
                Some(m) => match material_index.get(m) {
                    Some(&k) => Some(k),
                    None => {
                        return Err(at.err(
                            "material",
                            format!("\"{m}\""),
                            "no material has this name",
                        ));
                    }
                },
            };
            object_parts.push((key, transform, material));
        }
        fn prev_kind(n: Node) -> &'static str {
            match n {
                Node::Object(_) => "an object",
                Node::Light(_) => "a light",
            }
        }
        fn duplicate(kind: &str) -> String {
            format!("duplicate name (already used by {kind})")
        }

        let mut lights = Vec::new();
        for (i, l) in def.lights.iter().enumerate() {
            let at = self.item_at("light", i, &l.name);
            at.name_ok("name", &l.name)?;
            if let Some(prev) = names.get(&l.name) {
                return Err(at.err(
                    "name",
                    format!("\"{}\"", l.name),
                    duplicate(prev_kind(*prev)),
                ));
            }
            names.insert(l.name.clone(), Node::Light(i));
            lights.push(self.light(&at, l)?);
        }

        // Parents: known names, no cycles, bounded depth.
        let parent_of = |n: Node| -> Option<&String> {
            match n {
                Node::Object(i) => def.objects[i].parent.as_ref(),
                Node::Light(i) => def.lights[i].parent.as_ref(),
            }
        };
        let nodes = (0..def.objects.len())
            .map(|i| (Node::Object(i), &def.objects[i].name, "object"))
            .chain((0..def.lights.len()).map(|i| (Node::Light(i), &def.lights[i].name, "light")));
        for (node, name, kind) in nodes {
            let Some(parent) = parent_of(node) else {
                continue;
            };
            let at = self.at(format!("{kind} \"{name}\""));
            let shown = format!("\"{parent}\"");
            if !names.contains_key(parent) {
                return Err(at.err("parent", shown, "no object or light has this name"));
            }
            let mut chain = vec![name.as_str()];
            let mut cur = parent;
            loop {
                chain.push(cur.as_str());
                if cur == name {
                    return Err(at.err(
                        "parent",
                        shown,
                        format!("parent cycle: {}", chain.join(" -> ")),
                    ));
                }
                if chain[1..chain.len() - 1].contains(&cur.as_str()) {
                    // A cycle above this node, not through it: reported when
                    // one of its members is visited.
                    break;
                }
                if chain.len() > MAX_HIERARCHY_DEPTH + 1 {
                    return Err(at.err(
                        "parent",
                        shown,
                        format!("parent chain deeper than {MAX_HIERARCHY_DEPTH}"),
                    ));
                }
                // Every parent name on the chain is known: checked above for
                // the first, and for the rest when their own node is visited
                // (an unknown one ends the walk here and errors there).
                match names.get(cur).and_then(|&n| parent_of(n)) {
                    Some(next) if names.contains_key(next) => cur = next,
                    _ => break,
                }
            }
        }

        // Meshes (shared per distinct primitive and normals option),
        // validated.
        let mut meshes: HashMap<(MeshKey, NormalsKey), Arc<MeshData>> = HashMap::new();
        let mut object_meshes = Vec::with_capacity(object_parts.len());
        for (o, (key, _, _)) in def.objects.iter().zip(&object_parts) {
            let data = match meshes.get(key) {
                Some(d) => d.clone(),
                None => {
                    let data = key.1.apply(key.0.build());
                    data.validate().map_err(|source| SceneError::Mesh {
                        file: self.file.to_string(),
                        object: o.name.clone(),
                        source,
                    })?;
                    let data = Arc::new(data);
                    meshes.insert(*key, data.clone());
                    data
                }
            };
            object_meshes.push(Mesh(data));
        }

        // Textures, relative to the scene file; one decode per file.
        let mut cache: HashMap<PathBuf, Arc<TextureData>> = HashMap::new();
        for (name, material, maps) in &mut materials {
            for spec in maps.drain(..) {
                let resolved = self.dir.join(&spec.path);
                let key = std::fs::canonicalize(&resolved).unwrap_or_else(|_| resolved.clone());
                let data = match cache.get(&key) {
                    Some(d) => d.clone(),
                    None => {
                        let d = Arc::new(texture::load_texture(&resolved).map_err(|source| {
                            SceneError::Texture {
                                file: self.file.to_string(),
                                material: name.clone(),
                                field: spec.field,
                                path: spec.path.clone(),
                                source: Box::new(source),
                            }
                        })?);
                        cache.insert(key, d.clone());
                        d
                    }
                };
                let tex = Some(TextureRef {
                    data,
                    uv_set: spec.uv_set,
                    transform: spec.transform,
                    srgb: spec.srgb,
                    sampler: spec.sampler,
                });
                match spec.field {
                    "diffuse_map" => material.diffuse_map = tex,
                    "specular_map" => material.specular_map = tex,
                    "ambient_map" => material.ambient_map = tex,
                    _ => material.emission_map = tex,
                }
            }
        }

        // glTF files last: every scene value is valid by now.
        let mut gltf = Vec::with_capacity(gltf_defs.len());
        let mut camera_chosen_by: Option<String> = None;
        for (i, g) in gltf_defs.into_iter().enumerate() {
            let entry = self.gltf(i, g, &materials, &material_index, &mut camera_chosen_by)?;
            gltf.push(entry);
        }
        let light_layers = self.light_layers(layer_weights, &lights, &gltf)?;
        // Shading per object: its own method, its own budget for the
        // automatic choice, or the scene's (an override clears both).
        let object_shading = def
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let at = self.item_at("object", i, &o.name);
                match (auto_override, o.shading) {
                    (true, _) | (_, None) => Ok((None, None)),
                    (false, Some(d)) => Ok(match self.shading(&at, "shading", d, false)? {
                        ShadingChoice::Method(m) => (Some(m), None),
                        ShadingChoice::Auto(a) => (
                            None,
                            Some(AutoShadingBudget {
                                max_error_codes: a.max_error_codes,
                            }),
                        ),
                    }),
                }
            })
            .collect::<Result<Vec<_>, SceneError>>()?;

        let objects = def
            .objects
            .iter()
            .zip(object_parts)
            .zip(object_meshes)
            .zip(object_shading)
            .map(
                |(((o, (_, transform, material)), mesh), (shading, auto_budget))| SceneObject {
                    name: o.name.clone(),
                    transform,
                    mesh,
                    material: material.map(|k| materials[k].1.clone()).unwrap_or_default(),
                    material_name: o.material.clone(),
                    parent: o.parent.clone(),
                    shading,
                    auto_budget,
                    is_static: o.is_static,
                },
            )
            .collect();
        let lights = def
            .lights
            .iter()
            .zip(lights)
            .map(|(l, (transform, light))| SceneLight {
                name: l.name.clone(),
                transform,
                light,
                parent: l.parent.clone(),
            })
            .collect();
        Ok(LoadedScene {
            path: file.to_path_buf(),
            camera,
            settings,
            render,
            materials: materials
                .into_iter()
                .map(|(name, material, _)| SceneMaterial { name, material })
                .collect(),
            objects,
            lights,
            gltf,
            bake,
            light_layers,
            auto_shading,
        })
    }

    /// Validates `lightmaps` with the baker's rules.
    fn lightmaps(&self, l: &LightmapsDef) -> Result<BakeSettings, SceneError> {
        let at = self.at("lightmaps".into());
        let texels_per_metre = at.finite64("texels_per_metre", l.texels_per_metre)?;
        if texels_per_metre <= 0.0 {
            return Err(at.err("texels_per_metre", texels_per_metre, "must be > 0"));
        }
        if l.gutter_texels < 2 {
            return Err(at.err("gutter_texels", l.gutter_texels, "must be at least 2"));
        }
        if !(MIN_ATLAS_SIZE..=MAX_ATLAS_SIZE).contains(&l.max_atlas_size) {
            return Err(at.err(
                "max_atlas_size",
                l.max_atlas_size,
                format!("must be in {MIN_ATLAS_SIZE}..={MAX_ATLAS_SIZE}"),
            ));
        }
        let chart_angle_degrees = at.finite64("chart_angle_degrees", l.chart_angle_degrees)?;
        if !(0.0..90.0).contains(&chart_angle_degrees) {
            return Err(at.err(
                "chart_angle_degrees",
                chart_angle_degrees,
                "must be in [0, 90) degrees",
            ));
        }
        if !(1..=MAX_SHADOW_SAMPLES).contains(&l.shadow_samples) {
            return Err(at.err(
                "shadow_samples",
                l.shadow_samples,
                format!("must be in 1..={MAX_SHADOW_SAMPLES}"),
            ));
        }
        let light_radius = at.finite64("light_radius", l.light_radius)?;
        if light_radius < 0.0 {
            return Err(at.err("light_radius", light_radius, "must be >= 0"));
        }
        Ok(BakeSettings {
            texels_per_metre,
            gutter_texels: l.gutter_texels,
            max_atlas_size: l.max_atlas_size,
            chart_angle_degrees,
            shadow_samples: l.shadow_samples,
            light_radius,
            force_visible: false,
        })
    }

    /// Validates the names and values of `light_layers` (whether the groups
    /// exist is checked by [`Self::light_layers`] once the glTF files are
    /// loaded).
    fn light_layer_weights(
        &self,
        layers: &NamedMap<LayerWeightDef>,
    ) -> Result<Vec<(String, LayerWeight)>, SceneError> {
        let mut out: Vec<(String, LayerWeight)> = Vec::with_capacity(layers.0.len());
        for (i, (name, def)) in layers.0.iter().enumerate() {
            let at = self.item_at("light_layer", i, name);
            at.name_ok("name", name)?;
            if out.iter().any(|(n, _)| n == name) {
                return Err(at.err("name", format!("\"{name}\""), "duplicate light layer name"));
            }
            let weight = def.weight();
            if let Err(reason) = weight.validate() {
                let (field, value) = match def {
                    LayerWeightDef::Dimmed(w) => ("Dimmed", format!("Dimmed({w})")),
                    LayerWeightDef::Flicker { pattern, rate_hz } => {
                        let pattern_ok = LayerWeight::Flicker {
                            pattern: pattern.clone(),
                            rate_hz: 1.0,
                        }
                        .validate()
                        .is_ok();
                        if pattern_ok {
                            ("Flicker.rate_hz", rate_hz.to_string())
                        } else {
                            ("Flicker.pattern", format!("{pattern:?}"))
                        }
                    }
                    LayerWeightDef::On | LayerWeightDef::Off => ("name", format!("\"{name}\"")),
                };
                return Err(at.err(field, value, reason));
            }
            out.push((name.clone(), weight));
        }
        Ok(out)
    }

    /// Builds [`LightLayers`]: `"base"` is the base layer; every other name
    /// must be the group of some static light (of the scene or its glTF
    /// files, after overrides), so a typo is an error rather than a silent
    /// no-op.
    fn light_layers(
        &self,
        weights: Vec<(String, LayerWeight)>,
        lights: &[(Transform, Light)],
        gltf: &[SceneGltf],
    ) -> Result<LightLayers, SceneError> {
        let mut used: BTreeSet<&str> = BTreeSet::new();
        let gltf_lights = gltf.iter().flat_map(|g| {
            g.scene.nodes.iter().enumerate().filter_map(move |(i, n)| {
                match g.lights.iter().find(|o| o.node == i) {
                    Some(o) => Some(&o.light),
                    None => n.light.as_ref().map(|l| &l.light),
                }
            })
        });
        for l in lights.iter().map(|(_, l)| l).chain(gltf_lights) {
            if let Mobility::Static {
                layer: LightLayer::Group(g),
                ..
            } = &l.mobility
            {
                used.insert(g);
            }
        }
        let mut out = LightLayers {
            base: LayerWeight::On,
            groups: BTreeMap::new(),
        };
        for (i, (name, weight)) in weights.into_iter().enumerate() {
            if name == BASE_LAYER_NAME {
                out.base = weight;
                continue;
            }
            if !used.contains(name.as_str()) {
                let at = self.item_at("light_layer", i, &name);
                let known: Vec<String> = used.iter().map(|g| format!("\"{g}\"")).collect();
                let reason = if known.is_empty() {
                    "no static light uses this group (no static light has a Group layer)".into()
                } else {
                    format!(
                        "no static light uses this group (groups in use: {}, and \"{BASE_LAYER_NAME}\")",
                        known.join(", ")
                    )
                };
                return Err(at.err("name", format!("\"{name}\""), reason));
            }
            out.groups.insert(name, weight);
        }
        Ok(out)
    }

    /// Validates one glTF entry, loads the file and resolves its overrides.
    fn gltf(
        &self,
        index: usize,
        g: GltfDef,
        materials: &[(String, PhongMaterial, Vec<MapSpec>)],
        material_index: &HashMap<String, usize>,
        camera_chosen_by: &mut Option<String>,
    ) -> Result<SceneGltf, SceneError> {
        let at = self.item_at("gltf", index, &g.path);
        at.name_ok("path", &g.path)?;
        let transform = match &g.transform {
            Some(t) => Some(at.transform("transform", t)?),
            None => None,
        };
        if let Some(c) = &g.camera {
            at.name_ok("camera", c)?;
            if let Some(prev) = camera_chosen_by {
                return Err(at.err(
                    "camera",
                    format!("\"{c}\""),
                    format!("only one glTF entry may choose the camera ({prev} already does)"),
                ));
            }
            *camera_chosen_by = Some(at.item.clone());
        }
        // Scene-side names and light values first: no file needed.
        let mut material_overrides = Vec::new();
        for (gm, sm) in &g.materials.0 {
            let field = format!("materials.\"{gm}\"");
            if gm.is_empty() {
                return Err(at.err("materials", "\"\"", "glTF material name must not be empty"));
            }
            if material_overrides
                .iter()
                .any(|o: &GltfMaterialOverride| &o.gltf_material == gm)
            {
                return Err(at.err(&field, format!("\"{sm}\""), "duplicate glTF material name"));
            }
            let Some(&k) = material_index.get(sm) else {
                return Err(at.err(
                    &field,
                    format!("\"{sm}\""),
                    "no scene material has this name",
                ));
            };
            material_overrides.push(GltfMaterialOverride {
                gltf_material: gm.clone(),
                scene_material: sm.clone(),
                material: materials[k].1.clone(),
            });
        }
        let mut light_overrides: Vec<(String, bool, Light)> = Vec::new();
        for (name, l) in g.lights.0 {
            let field = format!("lights.\"{name}\"");
            if name.is_empty() {
                return Err(at.err("lights", "\"\"", "glTF light node name must not be empty"));
            }
            if light_overrides.iter().any(|(n, _, _)| *n == name) {
                return Err(at.err(&field, "(...)", "duplicate glTF light node name"));
            }
            let keep_kind = l.kind.is_none();
            let def = LightDef {
                name: name.clone(),
                kind: l.kind.unwrap_or(LightKindDef::Point),
                ambient: l.ambient,
                diffuse: l.diffuse,
                specular: l.specular,
                attenuation: l.attenuation,
                range: l.range,
                enabled: l.enabled,
                mobility: l.mobility,
                position: None,
                transform: None,
                parent: None,
            };
            let (_, light) = self.light(&at, &def).map_err(|e| prefix_field(e, &field))?;
            light_overrides.push((name, keep_kind, light));
        }

        let resolved = self.dir.join(&g.path);
        let scene = gltf_import::load_gltf_with(&resolved, &self.gltf).map_err(|source| {
            SceneError::Gltf {
                file: self.file.to_string(),
                item: at.item.clone(),
                path: g.path.clone(),
                source: Box::new(source),
            }
        })?;

        let camera = match &g.camera {
            None => None,
            Some(c) => Some(find_camera(&scene, &resolved, c).ok_or_else(|| {
                at.err(
                    "camera",
                    format!("\"{c}\""),
                    "no camera node or camera in the glTF file has this name",
                )
            })?),
        };
        for o in &material_overrides {
            let known = scene
                .nodes
                .iter()
                .flat_map(|n| &n.primitives)
                .any(|p| p.material_name.as_deref() == Some(o.gltf_material.as_str()));
            if !known {
                return Err(at.err(
                    &format!("materials.\"{}\"", o.gltf_material),
                    format!("\"{}\"", o.scene_material),
                    format!(
                        "no primitive in the glTF file uses a material named \"{}\"",
                        o.gltf_material
                    ),
                ));
            }
        }
        let mut lights = Vec::with_capacity(light_overrides.len());
        for (name, keep_kind, mut light) in light_overrides {
            let field = format!("lights.\"{name}\"");
            let found = scene
                .nodes
                .iter()
                .enumerate()
                .find_map(|(i, n)| match &n.light {
                    Some(l) if n.name == name => Some((i, l)),
                    _ => None,
                });
            let Some((node, original)) = found else {
                return Err(at.err(
                    &field,
                    "(...)",
                    "no node with a light in the glTF file has this name",
                ));
            };
            if keep_kind {
                light.kind = original.light.kind;
                if matches!(light.kind, LightKind::Directional { .. }) && light.range.is_some() {
                    return Err(at.err(
                        &format!("{field}.range"),
                        "(...)",
                        "a directional light has no range",
                    ));
                }
            }
            lights.push(GltfLightOverride { name, node, light });
        }
        Ok(SceneGltf {
            path: g.path,
            scene,
            transform,
            camera,
            materials: material_overrides,
            lights,
            is_static: g.is_static,
        })
    }

    fn item_at(&self, kind: &str, index: usize, name: &str) -> At<'_> {
        self.at(if name.is_empty() {
            format!("{kind} #{index}")
        } else {
            format!("{kind} \"{name}\"")
        })
    }

    fn camera(&self, c: &CameraDef) -> Result<SceneCamera, SceneError> {
        let at = self.at("camera".into());
        let transform = match &c.transform {
            Some(t) => {
                if c.position.is_some() || c.look_at.is_some() || c.up.is_some() {
                    return Err(at.err(
                        "transform",
                        "(...)",
                        "give either transform or position/look_at/up, not both",
                    ));
                }
                at.transform("transform", t)?
            }
            None => {
                let position = match c.position {
                    Some(p) => at.vec64("position", p)?,
                    None => DVec3::ZERO,
                };
                let mut t = Transform::from_translation(position);
                match c.look_at {
                    Some(target) => {
                        let target_v = at.vec64("look_at", target)?;
                        let up = c.up.unwrap_or(up_y());
                        let up_v = at.vec64("up", up)?;
                        t.rotation =
                            at.look_at("look_at", "up", position, target_v, target, up_v, up)?;
                    }
                    None => {
                        if let Some(up) = c.up {
                            return Err(at.err("up", list(&up.0), "up needs look_at"));
                        }
                    }
                }
                t
            }
        };
        let projection = match c.projection {
            ProjectionDef::Perspective { fov_y, near, far } => {
                let fov_y = at.finite64("projection.fov_y", fov_y)?;
                let near = at.finite64("projection.near", near)?;
                let far = at.finite64("projection.far", far)?;
                if !(fov_y > 0.0 && fov_y < 180.0) {
                    return Err(at.err("projection.fov_y", fov_y, "must be in (0, 180) degrees"));
                }
                if near <= 0.0 {
                    return Err(at.err(
                        "projection.near",
                        near,
                        "must be > 0 for a perspective camera",
                    ));
                }
                if far <= near {
                    return Err(at.err("projection.far", far, format!("must be > near ({near})")));
                }
                Projection::Perspective {
                    fov_y: fov_y.to_radians(),
                    near,
                    far,
                }
            }
            ProjectionDef::Orthographic { height, near, far } => {
                let height = at.finite64("projection.height", height)?;
                let near = at.finite64("projection.near", near)?;
                let far = at.finite64("projection.far", far)?;
                if height <= 0.0 {
                    return Err(at.err("projection.height", height, "must be > 0"));
                }
                if far <= near {
                    return Err(at.err("projection.far", far, format!("must be > near ({near})")));
                }
                Projection::Orthographic { height, near, far }
            }
        };
        Ok(SceneCamera {
            transform,
            camera: Camera {
                projection,
                active: c.active,
            },
        })
    }

    fn settings(&self, s: &SettingsDef) -> Result<SceneSettings, SceneError> {
        let at = self.at("settings".into());
        let ambient = at.colour("ambient", s.ambient)?;
        let exposure = at.finite32("exposure", s.exposure)?;
        if exposure <= 0.0 {
            return Err(at.err("exposure", exposure, "must be > 0"));
        }
        let background = at.colour("background", s.background)?;
        Ok(SceneSettings {
            ambient,
            exposure,
            background,
            tone_mapping: match s.tone_mapping {
                ToneMappingDef::None => ToneMapping::None,
                ToneMappingDef::Reinhard => ToneMapping::Reinhard,
            },
        })
    }

    /// A `shading` value checked: the automatic choice's fields in range
    /// (per object only its budget may be given: the rest is the scene's).
    fn shading(
        &self,
        at: &At<'_>,
        field: &str,
        d: ShadingDef,
        scene_wide: bool,
    ) -> Result<ShadingChoice, SceneError> {
        let (max_error_codes, enter, vertex_cost) = match d {
            ShadingDef::Flat => return Ok(ShadingChoice::Method(ShadingMethod::Flat)),
            ShadingDef::Gouraud => return Ok(ShadingChoice::Method(ShadingMethod::Gouraud)),
            ShadingDef::Phong => return Ok(ShadingChoice::Method(ShadingMethod::Phong)),
            ShadingDef::Auto {
                max_error_codes,
                enter,
                vertex_cost,
            } => (max_error_codes, enter, vertex_cost),
        };
        let defaults = AutoShading::default();
        let mut auto = defaults;
        if !scene_wide {
            for (name, v) in [("enter", enter), ("vertex_cost", vertex_cost)] {
                if let Some(v) = v {
                    return Err(at.err(
                        &format!("{field}.Auto.{name}"),
                        v,
                        "only max_error_codes can be set per object (the rest is the scene's, in render.shading)",
                    ));
                }
            }
        }
        let check = |name: &str, v: Option<f64>, default: f64, ok: fn(f64) -> bool, rule: &str| {
            let v = v.unwrap_or(default);
            if v.is_finite() && ok(v) {
                Ok(v)
            } else {
                Err(at.err(&format!("{field}.Auto.{name}"), v, rule))
            }
        };
        auto.max_error_codes = check(
            "max_error_codes",
            max_error_codes,
            defaults.max_error_codes,
            |v| v > 0.0,
            "must be > 0 (8-bit sRGB codes)",
        )?;
        auto.enter = check(
            "enter",
            enter,
            defaults.enter,
            |v| v > 0.0 && v <= 1.0,
            "must be in (0, 1]",
        )?;
        auto.vertex_cost = check(
            "vertex_cost",
            vertex_cost,
            defaults.vertex_cost,
            |v| v > 0.0,
            "must be > 0",
        )?;
        Ok(ShadingChoice::Auto(auto))
    }

    /// The render settings, the scene-wide automatic choice (from `shading`
    /// or `shading_override`) and whether it overrides the objects' own.
    fn render(
        &self,
        r: &RenderDef,
    ) -> Result<(RenderSettings, Option<AutoShading>, bool), SceneError> {
        let at = self.at("render".into());
        for (field, v) in [("width", r.width), ("height", r.height)] {
            if v == 0 || v > MAX_RENDER_EDGE {
                return Err(at.err(field, v, format!("must be in 1..={MAX_RENDER_EDGE}")));
            }
        }
        if r.msaa != 1 && r.msaa != 4 {
            return Err(at.err("msaa", r.msaa, "must be 1 or 4"));
        }
        let (shading, mut auto) = match self.shading(&at, "shading", r.shading, true)? {
            ShadingChoice::Method(m) => (m, None),
            // Objects are Phong until the first view is weighed.
            ShadingChoice::Auto(a) => (ShadingMethod::Phong, Some(a)),
        };
        let shading_override = match r.shading_override {
            None => None,
            Some(d) => match self.shading(&at, "shading_override", d, true)? {
                ShadingChoice::Method(m) => Some(m),
                ShadingChoice::Auto(a) => {
                    auto = Some(a);
                    None
                }
            },
        };
        let overrides = matches!(r.shading_override, Some(ShadingDef::Auto { .. }));
        Ok((
            RenderSettings {
                width: r.width,
                height: r.height,
                shading,
                shading_override,
                msaa: r.msaa,
            },
            auto,
            overrides,
        ))
    }

    fn material(
        &self,
        at: &At<'_>,
        m: &MaterialDef,
    ) -> Result<(PhongMaterial, Vec<MapSpec>), SceneError> {
        let alpha_mode = match m.alpha_mode {
            AlphaModeDef::Opaque => AlphaMode::Opaque,
            AlphaModeDef::Mask { cutoff } => AlphaMode::Mask { cutoff },
            AlphaModeDef::Blend => AlphaMode::Blend,
        };
        let mut maps = Vec::new();
        for (field, map) in [
            ("diffuse_map", &m.diffuse_map),
            ("specular_map", &m.specular_map),
            ("emission_map", &m.emission_map),
            ("ambient_map", &m.ambient_map),
        ] {
            if let Some(map) = map {
                maps.push(at.map(field, map)?);
            }
        }
        let material = PhongMaterial {
            ambient: Vec3::from_array(m.ambient.0),
            diffuse: Vec3::from_array(m.diffuse.0),
            specular: Vec3::from_array(m.specular.0),
            shininess: m.shininess,
            emission: Vec3::from_array(m.emission.0),
            alpha: m.alpha,
            alpha_mode,
            diffuse_map: None,
            specular_map: None,
            emission_map: None,
            ambient_map: None,
            gloss_from_specular_alpha: m.gloss_from_specular_alpha,
            two_sided: m.two_sided,
        };
        // The maps are checked by `At::map` as they are resolved.
        validate::material(&material).map_err(|e| at.invalid(e))?;
        Ok((material, maps))
    }

    fn mesh(&self, at: &At<'_>, m: MeshDef) -> Result<MeshKey, SceneError> {
        let count = |field: &str, v: u32, lo: u32, hi: u32| {
            if v < lo || v > hi {
                Err(at.err(field, v, format!("must be in {lo}..={hi}")))
            } else {
                Ok(v)
            }
        };
        Ok(match m {
            MeshDef::Plane { size, subdivisions } => MeshKey::Plane {
                size: at.positive("mesh.size", size)?.to_bits(),
                subdivisions: count("mesh.subdivisions", subdivisions, 1, MAX_PLANE_SUBDIVISIONS)?,
            },
            MeshDef::Cube { size } => MeshKey::Cube {
                size: at.positive("mesh.size", size)?.to_bits(),
            },
            MeshDef::Sphere {
                radius,
                segments,
                rings,
            } => MeshKey::Sphere {
                radius: at.positive("mesh.radius", radius)?.to_bits(),
                segments: count("mesh.segments", segments, 3, MAX_SPHERE_SEGMENTS)?,
                rings: count("mesh.rings", rings, 2, MAX_SPHERE_RINGS)?,
            },
            MeshDef::Cylinder {
                radius,
                height,
                segments,
                rings,
            } => MeshKey::Cylinder {
                radius: at.positive("mesh.radius", radius)?.to_bits(),
                height: at.positive("mesh.height", height)?.to_bits(),
                segments: count("mesh.segments", segments, 3, MAX_SPHERE_SEGMENTS)?,
                rings: count("mesh.rings", rings, 1, MAX_PLANE_SUBDIVISIONS)?,
            },
        })
    }

    fn normals(&self, at: &At<'_>, n: NormalsDef) -> Result<NormalsKey, SceneError> {
        Ok(match n {
            NormalsDef::Keep => NormalsKey::Keep,
            NormalsDef::Face => NormalsKey::Face,
            NormalsDef::Averaged { crease } => {
                let crease = at.finite32("normals.crease", crease)?;
                if !(crease > 0.0 && crease <= 180.0) {
                    return Err(at.err("normals.crease", crease, "must be in (0, 180] degrees"));
                }
                NormalsKey::Averaged {
                    crease: crease.to_bits(),
                }
            }
        })
    }

    fn light(&self, at: &At<'_>, l: &LightDef) -> Result<(Transform, Light), SceneError> {
        // The file's values become the component as written (angles in
        // radians); the component's rules are `phong_core::validate`'s,
        // checked once it is whole.
        let kind = match &l.kind {
            LightKindDef::Directional { direction } => LightKind::Directional {
                direction: at.direction("kind.direction", *direction)?,
            },
            LightKindDef::Point => LightKind::Point,
            LightKindDef::Spot { direction, cone } => {
                let direction = at.direction("kind.direction", *direction)?;
                let cone = match *cone {
                    ConeDef::Exponent { cutoff, exponent } => SpotCone::Exponent {
                        cutoff: if cutoff == 180.0 {
                            std::f32::consts::PI
                        } else {
                            rad(cutoff)
                        },
                        exponent,
                    },
                    ConeDef::Smooth { inner, outer } => SpotCone::Smooth {
                        inner: rad(inner),
                        outer: rad(outer),
                    },
                };
                LightKind::Spot { direction, cone }
            }
        };
        let a = &l.attenuation;
        let attenuation = Attenuation {
            constant: a.kc,
            linear: a.kl,
            quadratic: a.kq,
        };
        let range = l.range.as_ref().map(|r| LightRange {
            radius: r.radius,
            window: match r.window {
                WindowDef::Hard => RangeWindow::Hard,
                WindowDef::Smooth => RangeWindow::Smooth,
            },
        });
        let mobility = match &l.mobility {
            MobilityDef::Dynamic => Mobility::Dynamic,
            MobilityDef::Static { mode, layer } => Mobility::Static {
                mode: match mode {
                    BakeModeDef::Baked => BakeMode::Baked,
                    BakeModeDef::Mixed => BakeMode::Mixed,
                },
                layer: match layer {
                    LayerDef::Base => LightLayer::Base,
                    LayerDef::Group(g) => {
                        at.name_ok("mobility.layer", g)?;
                        if g == BASE_LAYER_NAME {
                            return Err(at.err(
                                "mobility.layer",
                                format!("Group(\"{g}\")"),
                                "\"base\" is the base layer: write `layer: Base`",
                            ));
                        }
                        LightLayer::Group(g.clone())
                    }
                },
            },
        };
        let transform = match (&l.transform, l.position) {
            (Some(_), Some(p)) => {
                return Err(at.err(
                    "position",
                    list(&p.0),
                    "give either position or transform, not both",
                ));
            }
            (Some(t), None) => at.transform("transform", t)?,
            (None, Some(p)) => Transform::from_translation(at.vec64("position", p)?),
            (None, None) => Transform::IDENTITY,
        };
        let light = Light {
            kind,
            ambient: Vec3::from_array(l.ambient.0.0),
            diffuse: Vec3::from_array(l.diffuse.0),
            specular: Vec3::from_array(l.specular.0),
            attenuation,
            range,
            enabled: l.enabled,
            mobility,
        };
        validate::light(&light).map_err(|e| at.invalid(e))?;
        Ok((transform, light))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The label of scenes parsed from strings in these tests.
    const FILE: &str = "virtual/test_scene.ron";

    fn scenes_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes")
    }

    fn parse(text: &str) -> Result<LoadedScene, SceneError> {
        parse_scene_str(text, Path::new(FILE))
    }

    /// Asserts that `text` is rejected as an invalid value of `item`'s
    /// `field`, and that the message names the file, the item and the field.
    #[track_caller]
    fn assert_invalid(text: &str, want_item: &str, want_field: &str) -> String {
        let e = match parse(text) {
            Ok(_) => panic!("accepted an invalid scene:\n{text}"),
            Err(e) => e,
        };
        let msg = e.to_string();
        match &e {
            SceneError::Invalid {
                file, item, field, ..
            } => {
                assert_eq!(file, FILE, "{msg}");
                assert_eq!(item, want_item, "{msg}");
                assert_eq!(field, want_field, "{msg}");
            }
            other => panic!("expected an invalid-value error, got: {other}"),
        }
        assert!(
            msg.starts_with(&format!("{FILE}: {want_item}: {want_field} = ")),
            "{msg}"
        );
        msg
    }

    fn light(fields: &str) -> String {
        format!("Scene(lights: [(name: \"lamp\", {fields})])")
    }
    fn spot(cone: &str) -> String {
        light(&format!("kind: Spot(direction: [0, -1, 0], cone: {cone})"))
    }
    fn material(fields: &str) -> String {
        format!(
            "Scene(materials: {{ \"mat\": ({fields}) }}, \
             objects: [(name: \"obj\", mesh: Cube(size: 1), material: \"mat\")])"
        )
    }
    fn object(fields: &str) -> String {
        format!("Scene(objects: [(name: \"obj\", {fields})])")
    }
    fn camera(fields: &str) -> String {
        format!("Scene(camera: ({fields}))")
    }

    const LIGHT: &str = "light \"lamp\"";
    const MAT: &str = "material \"mat\"";
    const OBJ: &str = "object \"obj\"";

    #[test]
    fn every_shipped_scene_loads_and_spawns() {
        let mut paths: Vec<PathBuf> = std::fs::read_dir(scenes_dir())
            .expect("assets/scenes exists")
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "ron"))
            .collect();
        paths.sort();
        let names: Vec<_> = paths
            .iter()
            .map(|p| p.file_name().unwrap().to_owned())
            .collect();
        for want in [
            "showcase.ron",
            "lights.ron",
            "textures.ron",
            "corridor.ron",
            "level.ron",
        ] {
            assert!(names.iter().any(|n| n == want), "missing {want}");
        }
        for path in &paths {
            let scene = load_scene(path).unwrap_or_else(|e| panic!("{e}"));
            let gltf_nodes = || scene.gltf.iter().flat_map(|g| &g.scene.nodes);
            let gltf_primitives: usize = gltf_nodes().map(|n| n.primitives.len()).sum();
            let gltf_lights = gltf_nodes().filter(|n| n.light.is_some()).count();
            assert!(
                !scene.objects.is_empty() && scene.lights.len() + gltf_lights > 0,
                "{}",
                path.display()
            );
            assert_eq!((scene.render.width, scene.render.height), (320, 240));
            let mut world = World::new();
            let spawned = scene.spawn(&mut world);
            let mut objects = world.query::<(&Transform, &Mesh, &PhongMaterial)>();
            assert_eq!(
                objects.iter(&world).count(),
                scene.objects.len() + gltf_primitives
            );
            let mut lights = world.query::<(&Transform, &Light)>();
            assert_eq!(
                lights.iter(&world).count(),
                scene.lights.len() + gltf_lights
            );
            // Exactly one active camera.
            let mut cameras = world.query::<&Camera>();
            assert_eq!(
                cameras.iter(&world).filter(|c| c.active).count(),
                1,
                "{}",
                path.display()
            );
            assert!(world.get::<Camera>(spawned.camera).is_some());
            assert!(world.contains_resource::<SceneSettings>());
            assert_eq!(*world.resource::<RenderSettings>(), scene.render);
            for o in &scene.objects {
                let e = spawned.entity(&o.name).unwrap();
                let parent = world.get::<ChildOf>(e).map(|c| c.0);
                assert_eq!(
                    parent,
                    o.parent.as_ref().map(|p| spawned.entity(p).unwrap())
                );
            }
        }
    }

    // --- glTF references ---------------------------------------------------

    /// A scene in assets/scenes/ referencing the corridor with `fields`.
    fn corridor(fields: &str) -> String {
        format!(
            "Scene(materials: {{ \"brass\": (diffuse: [0.6, 0.45, 0.2]) }}, \
             gltf: [(path: \"../corridor/corridor.gltf\", {fields})])"
        )
    }
    fn parse_in_scenes(text: &str) -> Result<LoadedScene, SceneError> {
        parse_scene_str(text, &scenes_dir().join("virtual.ron"))
    }
    const CORRIDOR: &str = "gltf \"../corridor/corridor.gltf\"";

    /// Like `assert_invalid`, for scenes resolved in assets/scenes/.
    #[track_caller]
    fn assert_gltf_invalid(text: &str, want_field: &str) -> String {
        let file = scenes_dir().join("virtual.ron");
        let e = match parse_in_scenes(text) {
            Ok(_) => panic!("accepted an invalid scene:\n{text}"),
            Err(e) => e,
        };
        let msg = e.to_string();
        let SceneError::Invalid { item, field, .. } = &e else {
            panic!("expected an invalid-value error, got: {msg}")
        };
        assert_eq!(
            (item.as_str(), field.as_str()),
            (CORRIDOR, want_field),
            "{msg}"
        );
        assert!(
            msg.starts_with(&format!("{}: {CORRIDOR}: {want_field} = ", file.display())),
            "{msg}"
        );
        msg
    }

    #[test]
    fn corridor_scene_spawns_with_the_gltf_camera_active() {
        let s = load_scene(&scenes_dir().join("corridor.ron")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.gltf.len(), 1);
        let g = &s.gltf[0];
        assert_eq!(g.scene.nodes[g.camera.unwrap()].name, "entrance_camera");
        // The file asks for an active camera of its own.
        assert!(s.camera.camera.active);
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        let sg = &spawned.gltf[0];
        let gltf_cam = sg.camera.unwrap();
        assert_eq!(
            world.get::<Name>(gltf_cam).map(|n| n.as_str()),
            Some("entrance_camera")
        );
        assert!(world.get::<Camera>(gltf_cam).unwrap().active);
        assert!(!world.get::<Camera>(spawned.camera).unwrap().active);
        let mut cameras = world.query::<(Entity, &Camera)>();
        let active: Vec<Entity> = cameras
            .iter(&world)
            .filter(|(_, c)| c.active)
            .map(|(e, _)| e)
            .collect();
        assert_eq!(active, vec![gltf_cam]);
        // No default camera or light rig was added.
        assert!(sg.spawned.default_camera.is_none() && sg.spawned.default_lights.is_empty());
        // Without `camera`, the scene's camera is the active one.
        let s = parse_in_scenes(&corridor("materials: {}")).unwrap();
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        assert!(world.get::<Camera>(spawned.camera).unwrap().active);
        for &e in &spawned.gltf[0].spawned.cameras {
            assert!(!world.get::<Camera>(e).unwrap().active);
        }
    }

    #[test]
    fn camera_may_be_named_by_gltf_camera_name() {
        let s = parse_in_scenes(&corridor("camera: Some(\"entrance\")")).unwrap();
        let g = &s.gltf[0];
        assert_eq!(g.scene.nodes[g.camera.unwrap()].name, "entrance_camera");
    }

    #[test]
    fn material_override_replaces_only_the_named_gltf_material() {
        let s = parse_in_scenes(&corridor("materials: { \"door_frame\": \"brass\" }")).unwrap();
        let brass = s.materials[0].material.clone();
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        let g = &s.gltf[0];
        let prims: Vec<_> = g.scene.nodes.iter().flat_map(|n| &n.primitives).collect();
        assert_eq!(prims.len(), spawned.gltf[0].spawned.primitives.len());
        let (mut replaced, mut kept) = (0, 0);
        for (p, &e) in prims.iter().zip(&spawned.gltf[0].spawned.primitives) {
            let got = world.get::<PhongMaterial>(e).unwrap();
            if p.material_name.as_deref() == Some("door_frame") {
                assert_eq!(*got, brass, "{}", p.name);
                replaced += 1;
            } else {
                assert_eq!(*got, p.material, "{}", p.name);
                assert_ne!(*got, brass, "{}", p.name);
                kept += 1;
            }
        }
        assert!(replaced > 0 && kept > 0, "{replaced} {kept}");
    }

    #[test]
    fn light_override_changes_only_that_light() {
        let s = parse_in_scenes(&corridor(
            "lights: { \"flashlight\": (diffuse: [1, 0.7, 0.4], specular: [0.5, 0.5, 0.5], \
             attenuation: (kq: 0.01)) }",
        ))
        .unwrap();
        let g = &s.gltf[0];
        let node = g
            .scene
            .nodes
            .iter()
            .position(|n| n.name == "flashlight")
            .unwrap();
        let original = g.scene.nodes[node].light.as_ref().unwrap().light.clone();
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        let nodes = &spawned.gltf[0].spawned.nodes;
        let got = world.get::<Light>(nodes[node]).unwrap();
        assert_eq!(got.diffuse, Vec3::new(1.0, 0.7, 0.4));
        assert_eq!(got.specular, Vec3::splat(0.5));
        assert_eq!(got.attenuation.quadratic, 0.01);
        // The kind (spot direction and cone) is kept from the file.
        assert_eq!(got.kind, original.kind);
        assert!(matches!(got.kind, LightKind::Spot { .. }));
        assert_ne!(*got, original);
        for (i, n) in g.scene.nodes.iter().enumerate() {
            if i != node
                && let Some(l) = &n.light
            {
                assert_eq!(world.get::<Light>(nodes[i]), Some(&l.light), "{}", n.name);
            }
        }
        // An explicit kind replaces the file's.
        let s = parse_in_scenes(&corridor(
            "lights: { \"patrol_red\": (kind: Point, enabled: false) }",
        ))
        .unwrap();
        assert_eq!(s.gltf[0].lights[0].light.kind, LightKind::Point);
        assert!(!s.gltf[0].lights[0].light.enabled);
    }

    #[test]
    fn gltf_transform_places_the_roots_under_one_parent() {
        let s = parse_in_scenes(&corridor("transform: (translation: [5, 0, 0])")).unwrap();
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        let sg = &spawned.gltf[0];
        let root = sg.root.unwrap();
        assert_eq!(
            world.get::<Transform>(root).unwrap().translation,
            DVec3::new(5.0, 0.0, 0.0)
        );
        assert!(!sg.spawned.roots.is_empty());
        for &r in &sg.spawned.roots {
            assert_eq!(world.get::<ChildOf>(r).map(|c| c.0), Some(root));
        }
        let s = parse_in_scenes(&corridor("materials: {}")).unwrap();
        let spawned = s.spawn(&mut World::new());
        assert!(spawned.gltf[0].root.is_none());
    }

    #[test]
    fn unknown_gltf_names_are_errors_naming_file_entry_and_field() {
        let m = assert_gltf_invalid(&corridor("camera: \"nobody\""), "camera");
        assert!(m.contains("\"nobody\""), "{m}");
        // A node without a camera is not a camera.
        assert_gltf_invalid(&corridor("camera: \"floor\""), "camera");
        let m = assert_gltf_invalid(
            &corridor("materials: { \"marble\": \"brass\" }"),
            "materials.\"marble\"",
        );
        assert!(m.contains("glTF"), "{m}");
        let m = assert_gltf_invalid(
            &corridor("materials: { \"floor\": \"gold\" }"),
            "materials.\"floor\"",
        );
        assert!(
            m.contains("\"gold\"") && m.contains("scene material"),
            "{m}"
        );
        assert_gltf_invalid(
            &corridor("lights: { \"lamp_99\": (diffuse: [1, 1, 1]) }"),
            "lights.\"lamp_99\"",
        );
        // A node without a light is not a light.
        assert_gltf_invalid(&corridor("lights: { \"floor\": () }"), "lights.\"floor\"");
        // Light values are validated like the scene's lights.
        assert_gltf_invalid(
            &corridor("lights: { \"flashlight\": (diffuse: [1, -1, 1]) }"),
            "lights.\"flashlight\".diffuse",
        );
        assert_gltf_invalid(
            &corridor("lights: { \"flashlight\": (attenuation: (kc: 0)) }"),
            "lights.\"flashlight\".attenuation",
        );
        assert_gltf_invalid(
            &corridor("materials: { \"floor\": \"brass\", \"floor\": \"brass\" }"),
            "materials.\"floor\"",
        );
        assert_gltf_invalid(
            &corridor("transform: (scale: [0, 1, 1])"),
            "transform.scale",
        );
        // Only one entry may choose the camera.
        let text = "Scene(gltf: [(path: \"../corridor/corridor.gltf\", camera: \"entrance\"), \
                    (path: \"../corridor/corridor.gltf\", camera: \"entrance\")])";
        assert_gltf_invalid(text, "camera");
        // Name, position, transform and parent are not light override fields.
        assert!(matches!(
            parse_in_scenes(&corridor("lights: { \"flashlight\": (name: \"x\") }")),
            Err(SceneError::Parse { .. })
        ));
        assert!(matches!(
            parse_in_scenes(&corridor(
                "lights: { \"flashlight\": (position: [0, 0, 0]) }"
            )),
            Err(SceneError::Parse { .. })
        ));
    }

    #[test]
    fn missing_gltf_file_names_file_entry_and_path() {
        let dir = temp_dir("missing_gltf");
        let path = dir.join("scene.ron");
        let text = "Scene(objects: [(name: \"a\", mesh: Cube(size: 1))], \
                    gltf: [(path: \"no_such/model.gltf\", camera: \"cam\")])";
        std::fs::write(&path, text).unwrap();
        let mut world = World::new();
        world.spawn(Transform::IDENTITY);
        let before = world.entity_count();
        let e = load_into(&path, &mut world).unwrap_err();
        let msg = e.to_string();
        let SceneError::Gltf {
            ref item,
            path: ref p,
            ref source,
            ..
        } = e
        else {
            panic!("{msg}")
        };
        assert_eq!(item, "gltf \"no_such/model.gltf\"");
        assert_eq!(p, "no_such/model.gltf");
        assert!(matches!(**source, GltfError::File { .. }), "{msg}");
        assert!(
            msg.starts_with(&format!(
                "{}: gltf \"no_such/model.gltf\": path = \"no_such/model.gltf\": ",
                path.display()
            )),
            "{msg}"
        );
        assert!(msg.contains("model.gltf"), "{msg}");
        // A failed load leaves the World unchanged.
        assert_eq!(world.entity_count(), before);
        assert!(!world.contains_resource::<SceneSettings>());
        // An empty path is an invalid value.
        let e = parse("Scene(gltf: [(path: \"\")])").unwrap_err();
        assert!(
            e.to_string()
                .starts_with(&format!("{FILE}: gltf #0: path = ")),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn showcase_has_what_the_readme_promises() {
        let s = load_scene(&scenes_dir().join("showcase.ron")).unwrap();
        let kinds: Vec<_> = s.lights.iter().map(|l| l.light.kind).collect();
        assert!(
            kinds
                .iter()
                .any(|k| matches!(k, LightKind::Directional { .. }))
        );
        assert!(kinds.iter().any(|k| matches!(k, LightKind::Point)));
        assert!(kinds.iter().any(|k| matches!(k, LightKind::Spot { .. })));
        assert!(s.objects.iter().any(|o| o.parent.is_some()));
        assert!(s.objects.iter().any(|o| o.material.emission != Vec3::ZERO));
        let floor = s.objects.iter().find(|o| o.name == "floor").unwrap();
        assert!(floor.material.diffuse_map.is_some());
        assert!(
            s.objects
                .iter()
                .any(|o| o.material.diffuse_map.is_some() && o.material.specular_map.is_some())
        );
        // The spot is aimed with LookAt: its world direction points at the cube.
        let spot = s.lights.iter().find(|l| l.name == "spot").unwrap();
        let LightKind::Spot { direction, .. } = spot.light.kind else {
            unreachable!()
        };
        let world_dir = spot.transform.rotation * direction.as_dvec3();
        let to_cube = (DVec3::new(-1.7, 0.6, -0.2) - spot.transform.translation).normalize();
        assert!(world_dir.dot(to_cube) > 0.9999, "{world_dir} vs {to_cube}");
    }

    #[test]
    fn textures_scene_uses_uv_transform_and_uv_set_1() {
        let s = load_scene(&scenes_dir().join("textures.ron")).unwrap();
        let maps: Vec<&TextureRef> = s
            .materials
            .iter()
            .flat_map(|m| {
                [
                    &m.material.diffuse_map,
                    &m.material.specular_map,
                    &m.material.emission_map,
                ]
            })
            .flatten()
            .collect();
        assert!(maps.iter().any(|t| t.uv_set == 1));
        assert!(maps.iter().any(|t| t.transform.rotation != 0.0));
        assert!(maps.iter().any(|t| !t.srgb));
        let m = &s
            .materials
            .iter()
            .find(|m| m.name == "checker_floor")
            .unwrap()
            .material;
        let t = m.diffuse_map.as_ref().unwrap().transform;
        assert!((t.rotation - 30f32.to_radians()).abs() < 1e-6);
        assert_eq!(t.offset, Vec2::new(0.25, 0.0));
        assert_eq!(t.scale, Vec2::splat(3.0));
    }

    #[test]
    fn shading_methods_per_object_and_override() {
        let text = "Scene(render: (shading: Gouraud, shading_override: Some(Flat)), \
                    objects: [(name: \"a\", mesh: Cube(size: 1.0), shading: Phong), \
                    (name: \"b\", mesh: Cube(size: 1.0))])";
        let s = parse_scene_str(text, &scenes_dir().join("methods.ron")).unwrap();
        assert_eq!(s.render.shading, ShadingMethod::Gouraud);
        assert_eq!(s.render.shading_override, Some(ShadingMethod::Flat));
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        let a = spawned.entity("a").unwrap();
        let b = spawned.entity("b").unwrap();
        assert_eq!(
            world.get::<Shading>(a),
            Some(&Shading(ShadingMethod::Phong))
        );
        assert_eq!(world.get::<Shading>(b), None);
    }

    #[test]
    fn the_automatic_choice_scene_wide_per_object_and_as_override() {
        use phong_core::auto_shading::{AutoShading, AutoShadingBudget};
        let text = "Scene(render: (shading: Auto(max_error_codes: 6.0, vertex_cost: 2.0)), \
                    objects: [(name: \"a\", mesh: Cube(size: 1.0), shading: Some(Phong)), \
                    (name: \"b\", mesh: Cube(size: 1.0), shading: Auto(max_error_codes: 3.0)), \
                    (name: \"c\", mesh: Cube(size: 1.0))])";
        let s = parse_scene_str(text, &scenes_dir().join("auto.ron")).unwrap();
        let auto = AutoShading {
            max_error_codes: 6.0,
            vertex_cost: 2.0,
            ..AutoShading::default()
        };
        assert_eq!(s.auto_shading, Some(auto));
        assert_eq!(s.render.shading, ShadingMethod::Phong);
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        assert_eq!(world.get_resource::<AutoShading>(), Some(&auto));
        let [a, b, c] = ["a", "b", "c"].map(|n| spawned.entity(n).unwrap());
        assert_eq!(
            world.get::<Shading>(a),
            Some(&Shading(ShadingMethod::Phong))
        );
        assert_eq!(
            world.get::<AutoShadingBudget>(b),
            Some(&AutoShadingBudget {
                max_error_codes: 3.0
            })
        );
        assert_eq!(world.get::<Shading>(b), None);
        assert_eq!(world.get::<Shading>(c), None);
        assert_eq!(world.get::<AutoShadingBudget>(c), None);

        // Per object alone (the scene default stays Phong), all defaults.
        let text = "Scene(objects: [(name: \"b\", mesh: Cube(size: 1.0), shading: Some(Auto()))])";
        let s = parse_scene_str(text, &scenes_dir().join("auto.ron")).unwrap();
        assert_eq!(s.auto_shading, None);
        assert_eq!(
            s.objects[0].auto_budget,
            Some(AutoShadingBudget {
                max_error_codes: AutoShading::default().max_error_codes
            })
        );
        // A second scene spawned into the same world takes the resource away.
        s.spawn(&mut world);
        assert_eq!(world.get_resource::<AutoShading>(), None);

        // The override: every object automatic, their own methods dropped.
        let text = "Scene(render: (shading_override: Some(Auto())), \
                    objects: [(name: \"a\", mesh: Cube(size: 1.0), shading: Some(Flat))])";
        let s = parse_scene_str(text, &scenes_dir().join("auto.ron")).unwrap();
        assert_eq!(s.auto_shading, Some(AutoShading::default()));
        assert_eq!(s.render.shading_override, None);
        assert_eq!(s.objects[0].shading, None);

        // Bad values name the item and the field.
        for (text, needle) in [
            (
                "Scene(render: (shading: Auto(max_error_codes: -1.0)))",
                "render: shading.Auto.max_error_codes = -1: must be > 0",
            ),
            (
                "Scene(render: (shading: Auto(enter: 1.5)))",
                "shading.Auto.enter = 1.5: must be in (0, 1]",
            ),
            (
                "Scene(objects: [(name: \"o\", mesh: Cube(size: 1.0), shading: Some(Auto(enter: 0.5)))])",
                "object \"o\": shading.Auto.enter = 0.5: only max_error_codes can be set per object",
            ),
        ] {
            let e = parse_scene_str(text, &scenes_dir().join("auto.ron"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{e}");
        }
    }

    #[test]
    fn the_readme_example_loads() {
        let doc = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md");
        let doc = std::fs::read_to_string(doc).unwrap();
        let start = doc.find("```ron\n").expect("a ron block") + "```ron\n".len();
        let len = doc[start..].find("```").unwrap();
        // Resolved as if it sat in assets/scenes/, like the shipped scenes.
        let s = parse_scene_str(
            &doc[start..start + len],
            &scenes_dir().join("doc_example.ron"),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.objects.len(), 4);
        assert_eq!(s.lights.len(), 3);
        assert_eq!(s.settings.tone_mapping, ToneMapping::Reinhard);
    }

    #[test]
    fn struct_names_are_optional() {
        let s = parse(
            "Scene(camera: Camera(transform: Transform(translation: [0, 0, 1])), \
             settings: Settings(exposure: 2), render: Render(msaa: 4), \
             materials: { \"m\": Material(alpha_mode: Blend) }, \
             objects: [Object(name: \"o\", mesh: Cube(size: 1), material: \"m\")], \
             lights: [Light(name: \"l\", kind: Point, attenuation: Attenuation(kl: 1), \
                            range: Range(radius: 2), mobility: Static()) ])",
        )
        .unwrap();
        assert_eq!(s.settings.exposure, 2.0);
        assert_eq!(s.render.msaa, 4);
        assert_eq!(s.objects[0].material.alpha_mode, AlphaMode::Blend);
        assert_eq!(
            s.lights[0].light.mobility,
            Mobility::Static {
                mode: BakeMode::Baked,
                layer: LightLayer::Base
            }
        );
        assert!(parse("Scene(render: Camera(msaa: 4))").is_err());
    }

    #[test]
    fn defaults_fill_an_almost_empty_scene() {
        let s = parse("Scene(objects: [(name: \"a\", mesh: Cube(size: 1))], lights: [(name: \"l\", kind: Point)])")
            .unwrap();
        assert_eq!(s.render, RenderSettings::default());
        assert_eq!(s.settings, SceneSettings::default());
        assert_eq!(s.objects[0].material, PhongMaterial::default());
        assert_eq!(s.objects[0].transform, Transform::IDENTITY);
        assert_eq!(s.lights[0].light, Light::point());
        assert_eq!(
            s.camera.camera.projection,
            Projection::Perspective {
                fov_y: 60f64.to_radians(),
                near: 0.1,
                far: 100.0
            }
        );
        // The struct name is optional; `Some(..)` and the bare value both work.
        let s = parse(
            "Scene(objects: [(name: \"a\", mesh: Cube(size: 1)), \
             (name: \"b\", mesh: Cube(size: 1), parent: Some(\"a\")), \
             (name: \"c\", mesh: Cube(size: 1), parent: \"b\")])",
        )
        .unwrap();
        assert_eq!(s.objects[2].parent.as_deref(), Some("b"));
        assert_eq!(s.objects[1].parent.as_deref(), Some("a"));
        // Identical primitives share one MeshData.
        assert!(Arc::ptr_eq(&s.objects[0].mesh.0, &s.objects[1].mesh.0));
    }

    #[test]
    fn light_fields_convert() {
        let s = parse(&light(
            "kind: Spot(direction: [0, -2, 0], cone: Smooth(inner: 10, outer: 20)), \
             attenuation: (kq: 1, kc: 0), range: (radius: 4, window: Smooth), enabled: false, \
             mobility: Static(mode: Mixed, layer: Group(\"bank\")), position: [1, 2, 3]",
        ))
        .unwrap();
        let l = &s.lights[0];
        assert_eq!(l.transform.translation, DVec3::new(1.0, 2.0, 3.0));
        let LightKind::Spot { direction, cone } = l.light.kind else {
            panic!()
        };
        assert_eq!(direction, Vec3::new(0.0, -1.0, 0.0));
        let SpotCone::Smooth { inner, outer } = cone else {
            panic!()
        };
        assert!(
            (inner - 10f32.to_radians()).abs() < 1e-7 && (outer - 20f32.to_radians()).abs() < 1e-7
        );
        assert_eq!(l.light.attenuation, Attenuation::INVERSE_SQUARE);
        assert_eq!(
            l.light.range,
            Some(LightRange {
                radius: 4.0,
                window: RangeWindow::Smooth
            })
        );
        assert!(!l.light.enabled);
        assert_eq!(
            l.light.mobility,
            Mobility::Static {
                mode: BakeMode::Mixed,
                layer: LightLayer::Group("bank".into())
            }
        );
    }

    #[test]
    fn spot_cutoff_round_trips_degrees_to_radians() {
        for deg in [0.0f32, 12.5, 30.0, 45.0, 89.9, 90.0] {
            let s = parse(&spot(&format!("Exponent(cutoff: {deg}, exponent: 2)"))).unwrap();
            let LightKind::Spot {
                cone: SpotCone::Exponent { cutoff, exponent },
                ..
            } = s.lights[0].light.kind
            else {
                panic!()
            };
            assert_eq!(exponent, 2.0);
            assert!((cutoff - deg.to_radians()).abs() <= 1e-7, "{deg}: {cutoff}");
            assert!((cutoff.to_degrees() - deg).abs() <= 1e-4, "{deg}: {cutoff}");
        }
        let s = parse(&spot("Exponent(cutoff: 180)")).unwrap();
        assert_eq!(
            s.lights[0].light.kind,
            LightKind::Spot {
                direction: Vec3::NEG_Y,
                cone: SpotCone::Exponent {
                    cutoff: std::f32::consts::PI,
                    exponent: 0.0
                }
            }
        );
    }

    #[test]
    fn euler_and_look_at_rotations() {
        let s = parse(&object(
            "mesh: Cube(size: 1), transform: (translation: [1, 0, 0], rotation: Euler(90, 0, 0), scale: [2, 2, 2])",
        ))
        .unwrap();
        let t = s.objects[0].transform;
        assert!((t.rotation * DVec3::Y - DVec3::Z).length() < 1e-12);
        assert_eq!(t.scale, DVec3::splat(2.0));
        // X first, then Y, about the parent's axes: +Y -> +Z -> +X.
        let s = parse(&object(
            "mesh: Cube(size: 1), transform: (rotation: Euler(90, 90, 0))",
        ))
        .unwrap();
        assert!((s.objects[0].transform.rotation * DVec3::Y - DVec3::X).length() < 1e-12);
        let s = parse(&camera("position: [0, 0, 5], look_at: [0, 0, 0]")).unwrap();
        let fwd = s.camera.transform.rotation * DVec3::NEG_Z;
        assert!((fwd - DVec3::NEG_Z).length() < 1e-12);
        assert_eq!(s.camera.transform.translation, DVec3::new(0.0, 0.0, 5.0));
    }

    #[test]
    fn parse_errors_carry_line_and_column() {
        let text = "Scene(\n  render: (width: 320, colour: 3),\n)";
        let e = parse(text).unwrap_err();
        let SceneError::Parse { ref file, line, .. } = e else {
            panic!("{e}")
        };
        assert_eq!(file, FILE);
        assert_eq!(line, 2, "{e}");
        assert!(e.to_string().starts_with(&format!("{FILE}:2:")), "{e}");
        assert!(e.to_string().contains("colour"), "{e}");
        // Unknown fields inside enum variants are rejected too.
        let e = parse(&spot("Exponent(cutoff: 30, sharpness: 2)")).unwrap_err();
        assert!(matches!(e, SceneError::Parse { .. }), "{e}");
        assert!(matches!(
            parse("Scene(").unwrap_err(),
            SceneError::Parse { .. }
        ));
        let e = load_scene(Path::new("no/such/scene.ron")).unwrap_err();
        assert!(e.to_string().starts_with("no/such/scene.ron: "), "{e}");
    }

    // --- one test per invalid input -------------------------------------

    #[test]
    fn rejects_non_finite_numbers() {
        let m = assert_invalid(
            &light("kind: Point, diffuse: [1, inf, 1]"),
            LIGHT,
            "diffuse",
        );
        assert!(m.contains("finite"), "{m}");
        assert_invalid(
            &light("kind: Point, position: [0, NaN, 0]"),
            LIGHT,
            "position",
        );
        assert_invalid(
            &light("kind: Point, attenuation: (kl: 1e999)"),
            LIGHT,
            "attenuation.kl",
        );
        assert_invalid(
            &object("mesh: Cube(size: 1), transform: (translation: [1e400, 0, 0])"),
            OBJ,
            "transform.translation",
        );
        assert_invalid(&object("mesh: Sphere(radius: NaN)"), OBJ, "mesh.radius");
        assert_invalid(&material("shininess: inf"), MAT, "shininess");
        assert_invalid(
            &camera("projection: Perspective(fov_y: NaN)"),
            "camera",
            "projection.fov_y",
        );
        assert_invalid("Scene(settings: (exposure: inf))", "settings", "exposure");
        assert_invalid(
            &material("diffuse_map: (path: \"x.png\", transform: (rotation: inf))"),
            MAT,
            "diffuse_map.transform.rotation",
        );
    }

    #[test]
    fn rejects_negative_attenuation_coefficient() {
        let m = assert_invalid(
            &light("kind: Point, attenuation: (kc: -1)"),
            LIGHT,
            "attenuation.kc",
        );
        assert_eq!(
            m,
            format!("{FILE}: light \"lamp\": attenuation.kc = -1: coefficients must be >= 0")
        );
        assert_invalid(
            &light("kind: Point, attenuation: (kq: -0.5)"),
            LIGHT,
            "attenuation.kq",
        );
    }

    #[test]
    fn rejects_all_attenuation_coefficients_zero() {
        assert_invalid(
            &light("kind: Point, attenuation: (kc: 0, kl: 0, kq: 0)"),
            LIGHT,
            "attenuation",
        );
        assert!(parse(&light("kind: Point, attenuation: (kc: 0, kl: 0, kq: 1)")).is_ok());
    }

    #[test]
    fn rejects_spot_cutoff_outside_0_90_and_not_180() {
        for bad in ["90.5", "-1", "120", "179.9", "180.1"] {
            assert_invalid(
                &spot(&format!("Exponent(cutoff: {bad})")),
                LIGHT,
                "kind.cone.cutoff",
            );
        }
    }

    #[test]
    fn rejects_negative_spot_exponent() {
        assert_invalid(
            &spot("Exponent(cutoff: 30, exponent: -1)"),
            LIGHT,
            "kind.cone.exponent",
        );
    }

    #[test]
    fn rejects_negative_shininess() {
        assert_invalid(&material("shininess: -1"), MAT, "shininess");
        assert!(parse(&material("shininess: 0")).is_ok());
    }

    #[test]
    fn rejects_smooth_cone_inner_not_below_outer() {
        assert_invalid(
            &spot("Smooth(inner: 30, outer: 30)"),
            LIGHT,
            "kind.cone.inner",
        );
        assert_invalid(
            &spot("Smooth(inner: 40, outer: 30)"),
            LIGHT,
            "kind.cone.inner",
        );
    }

    #[test]
    fn rejects_smooth_cone_outer_above_90() {
        assert_invalid(
            &spot("Smooth(inner: 10, outer: 91)"),
            LIGHT,
            "kind.cone.outer",
        );
    }

    #[test]
    fn rejects_range_not_positive() {
        assert_invalid(
            &light("kind: Point, range: (radius: 0)"),
            LIGHT,
            "range.radius",
        );
        assert_invalid(
            &light("kind: Point, range: Some((radius: -2))"),
            LIGHT,
            "range.radius",
        );
    }

    #[test]
    fn rejects_zero_length_light_direction() {
        assert_invalid(
            &light("kind: Directional(direction: [0, 0, 0])"),
            LIGHT,
            "kind.direction",
        );
    }

    #[test]
    fn rejects_zero_length_spot_direction() {
        assert_invalid(
            &light("kind: Spot(direction: [0, 0, 0], cone: Exponent(cutoff: 30))"),
            LIGHT,
            "kind.direction",
        );
    }

    #[test]
    fn rejects_alpha_outside_0_1() {
        assert_invalid(&material("alpha: 1.5"), MAT, "alpha");
        assert_invalid(&material("alpha: -0.1"), MAT, "alpha");
    }

    #[test]
    fn rejects_alpha_cutoff_outside_0_1() {
        assert_invalid(
            &material("alpha_mode: Mask(cutoff: 2)"),
            MAT,
            "alpha_mode.cutoff",
        );
        assert_invalid(
            &material("alpha_mode: Mask(cutoff: -0.5)"),
            MAT,
            "alpha_mode.cutoff",
        );
    }

    #[test]
    fn rejects_exposure_not_positive() {
        assert_invalid("Scene(settings: (exposure: 0))", "settings", "exposure");
        assert_invalid("Scene(settings: (exposure: -1))", "settings", "exposure");
    }

    #[test]
    fn rejects_negative_colours() {
        assert_invalid(&material("diffuse: [0.5, -0.1, 0.5]"), MAT, "diffuse");
        assert_invalid(&material("emission: [-1, 0, 0]"), MAT, "emission");
        assert_invalid(
            &light("kind: Point, specular: [0, 0, -1]"),
            LIGHT,
            "specular",
        );
        assert_invalid(
            "Scene(settings: (ambient: [-0.1, 0, 0]))",
            "settings",
            "ambient",
        );
        assert_invalid(
            "Scene(settings: (background: [0, 0, -1]))",
            "settings",
            "background",
        );
    }

    #[test]
    fn rejects_fov_outside_0_180() {
        for bad in ["0", "180", "-10", "200"] {
            assert_invalid(
                &camera(&format!("projection: Perspective(fov_y: {bad})")),
                "camera",
                "projection.fov_y",
            );
        }
    }

    #[test]
    fn rejects_perspective_near_not_positive() {
        assert_invalid(
            &camera("projection: Perspective(near: 0)"),
            "camera",
            "projection.near",
        );
        // Orthographic cameras may have a negative near plane.
        assert!(
            parse(&camera(
                "projection: Orthographic(height: 4, near: -1, far: 10)"
            ))
            .is_ok()
        );
    }

    #[test]
    fn rejects_far_not_beyond_near() {
        assert_invalid(
            &camera("projection: Perspective(near: 1, far: 1)"),
            "camera",
            "projection.far",
        );
        assert_invalid(
            &camera("projection: Orthographic(height: 2, near: 5, far: 1)"),
            "camera",
            "projection.far",
        );
        assert_invalid(
            &camera("projection: Orthographic(height: 0)"),
            "camera",
            "projection.height",
        );
    }

    #[test]
    fn rejects_render_size_zero_or_too_large() {
        assert_invalid("Scene(render: (width: 0))", "render", "width");
        assert_invalid("Scene(render: (height: 16385))", "render", "height");
        assert!(parse("Scene(render: (width: 16384, height: 1))").is_ok());
    }

    #[test]
    fn rejects_msaa_not_1_or_4() {
        assert_invalid("Scene(render: (msaa: 2))", "render", "msaa");
        assert_invalid("Scene(render: (msaa: 0))", "render", "msaa");
    }

    #[test]
    fn rejects_uv_set_not_0_or_1() {
        assert_invalid(
            &material("specular_map: (path: \"x.png\", uv_set: 2)"),
            MAT,
            "specular_map.uv_set",
        );
    }

    #[test]
    fn rejects_sphere_segments_below_3() {
        assert_invalid(
            &object("mesh: Sphere(radius: 1, segments: 2)"),
            OBJ,
            "mesh.segments",
        );
    }

    #[test]
    fn rejects_sphere_rings_below_2() {
        assert_invalid(
            &object("mesh: Sphere(radius: 1, rings: 1)"),
            OBJ,
            "mesh.rings",
        );
    }

    #[test]
    fn a_cylinder_is_built_and_its_fields_checked() {
        let s = parse(
            "Scene(objects: [(name: \"pillar\", mesh: Cylinder(radius: 0.3, height: 4, segments: 16, rings: 6))])",
        )
        .unwrap();
        let m = &*s.objects[0].mesh.0;
        assert_eq!(m.positions.len(), 17 * 7 + 2 * 18);
        let top = m.positions.iter().map(|p| p[1]).fold(f32::MIN, f32::max);
        assert!((top - 2.0).abs() < 1e-6);
        for (field, text) in [
            ("mesh.radius", "mesh: Cylinder(radius: 0, height: 1)"),
            ("mesh.height", "mesh: Cylinder(radius: 1, height: -1)"),
            (
                "mesh.segments",
                "mesh: Cylinder(radius: 1, height: 1, segments: 2)",
            ),
            (
                "mesh.rings",
                "mesh: Cylinder(radius: 1, height: 1, rings: 0)",
            ),
        ] {
            assert_invalid(&object(text), OBJ, field);
        }
    }

    #[test]
    fn normals_option_is_applied_when_the_mesh_is_built() {
        let s = parse(
            "Scene(objects: [\
             (name: \"keep\", mesh: Cube(size: 1)), \
             (name: \"keep2\", mesh: Cube(size: 1), normals: Keep), \
             (name: \"flat\", mesh: Sphere(radius: 1, segments: 8, rings: 4), normals: Face), \
             (name: \"default\", mesh: Cube(size: 1), normals: Averaged()), \
             (name: \"blobby\", mesh: Cube(size: 1), normals: Averaged(crease: 120)), \
             (name: \"blobby2\", mesh: Cube(size: 1), normals: Averaged(crease: 120.0)), \
             (name: \"max\", mesh: Cube(size: 1), normals: Averaged(crease: 180))])",
        )
        .unwrap();
        let data = |i: usize| &*s.objects[i].mesh.0;
        assert_eq!(*data(0), mesh::cube(1.0));
        assert!(Arc::ptr_eq(&s.objects[0].mesh.0, &s.objects[1].mesh.0));
        assert_eq!(
            *data(2),
            mesh::with_face_normals(&mesh::uv_sphere(1.0, 8, 4))
        );
        assert_eq!(data(2).positions.len(), data(2).indices.len());
        // Averaged() uses the default crease; on a cube that keeps it flat.
        let default = mesh::with_averaged_normals(
            &mesh::cube(1.0),
            mesh::DEFAULT_CREASE_ANGLE_DEGREES.to_radians(),
        );
        assert_eq!(*data(3), default);
        assert_eq!(*data(3), mesh::cube(1.0));
        // Degrees in the file: 120 rounds every cube edge.
        let blobby = mesh::with_averaged_normals(&mesh::cube(1.0), 120f32.to_radians());
        assert_eq!(*data(4), blobby);
        assert_ne!(*data(4), mesh::cube(1.0));
        let n = Vec3::from(data(4).normals[0]);
        assert!(
            (n.abs() - Vec3::splat(1.0 / 3f32.sqrt())).length() < 1e-6,
            "{n}"
        );
        // Same primitive and option: shared; a different option: not.
        assert!(Arc::ptr_eq(&s.objects[4].mesh.0, &s.objects[5].mesh.0));
        assert!(!Arc::ptr_eq(&s.objects[0].mesh.0, &s.objects[3].mesh.0));
        assert!(!Arc::ptr_eq(&s.objects[4].mesh.0, &s.objects[6].mesh.0));
        assert_eq!(data(6).normals, data(4).normals);
    }

    #[test]
    fn rejects_crease_outside_0_180() {
        for crease in ["0", "-0", "-30", "180.5", "1000", "NaN", "inf"] {
            let m = assert_invalid(
                &object(&format!(
                    "mesh: Cube(size: 1), normals: Averaged(crease: {crease})"
                )),
                OBJ,
                "normals.crease",
            );
            assert!(m.contains("finite") || m.contains("(0, 180]"), "{m}");
        }
        // Not a normals option at all: a parse error.
        assert!(matches!(
            parse(&object("mesh: Cube(size: 1), normals: Smooth")),
            Err(SceneError::Parse { .. })
        ));
    }

    #[test]
    fn rejects_size_or_radius_not_positive() {
        assert_invalid(&object("mesh: Plane(size: 0)"), OBJ, "mesh.size");
        assert_invalid(&object("mesh: Cube(size: -1)"), OBJ, "mesh.size");
        assert_invalid(&object("mesh: Sphere(radius: 0)"), OBJ, "mesh.radius");
        assert_invalid(
            &object("mesh: Plane(size: 1, subdivisions: 0)"),
            OBJ,
            "mesh.subdivisions",
        );
    }

    #[test]
    fn rejects_unknown_parent() {
        let m = assert_invalid(
            &object("mesh: Cube(size: 1), parent: \"nobody\""),
            OBJ,
            "parent",
        );
        assert!(m.contains("\"nobody\""), "{m}");
        assert_invalid(&light("kind: Point, parent: \"nobody\""), LIGHT, "parent");
    }

    #[test]
    fn rejects_duplicate_names() {
        let text = "Scene(objects: [(name: \"obj\", mesh: Cube(size: 1)), (name: \"obj\", mesh: Cube(size: 2))])";
        assert_invalid(text, OBJ, "name");
        let text = "Scene(objects: [(name: \"lamp\", mesh: Cube(size: 1))], lights: [(name: \"lamp\", kind: Point)])";
        assert_invalid(text, LIGHT, "name");
        let text = "Scene(materials: { \"mat\": (), \"mat\": (shininess: 2) })";
        assert_invalid(text, MAT, "name");
    }

    #[test]
    fn rejects_unknown_material() {
        let m = assert_invalid(
            &object("mesh: Cube(size: 1), material: \"gold\""),
            OBJ,
            "material",
        );
        assert!(m.contains("\"gold\""), "{m}");
    }

    #[test]
    fn rejects_parent_cycles() {
        let text = "Scene(objects: [\
            (name: \"a\", mesh: Cube(size: 1), parent: \"c\"), \
            (name: \"b\", mesh: Cube(size: 1), parent: \"a\"), \
            (name: \"c\", mesh: Cube(size: 1), parent: \"b\")])";
        let m = assert_invalid(text, "object \"a\"", "parent");
        assert!(m.contains("cycle: a -> c -> b -> a"), "{m}");
        assert_invalid(
            &object("mesh: Cube(size: 1), parent: \"obj\""),
            OBJ,
            "parent",
        );
        let text = "Scene(objects: [(name: \"o\", mesh: Cube(size: 1), parent: \"l\")], \
                    lights: [(name: \"l\", kind: Point, parent: \"o\")])";
        assert_invalid(text, "object \"o\"", "parent");
        // A cycle above a node is reported on a member of the cycle.
        let text = "Scene(objects: [\
            (name: \"leaf\", mesh: Cube(size: 1), parent: \"x\"), \
            (name: \"x\", mesh: Cube(size: 1), parent: \"y\"), \
            (name: \"y\", mesh: Cube(size: 1), parent: \"x\")])";
        let m = assert_invalid(text, "object \"x\"", "parent");
        assert!(m.contains("cycle: x -> y -> x"), "{m}");
    }

    #[test]
    fn rejects_hierarchies_deeper_than_propagation_follows() {
        let deep = |n: usize| {
            let mut objects = vec!["(name: \"o0\", mesh: Cube(size: 1))".to_string()];
            for i in 1..=n {
                objects.push(format!(
                    "(name: \"o{i}\", mesh: Cube(size: 1), parent: \"o{}\")",
                    i - 1
                ));
            }
            format!("Scene(objects: [{}])", objects.join(", "))
        };
        assert!(parse(&deep(MAX_HIERARCHY_DEPTH)).is_ok());
        let m = assert_invalid(
            &deep(MAX_HIERARCHY_DEPTH + 1),
            &format!("object \"o{}\"", MAX_HIERARCHY_DEPTH + 1),
            "parent",
        );
        assert!(m.contains("deeper"), "{m}");
    }

    #[test]
    fn rejects_other_degenerate_values() {
        assert_invalid(
            &object("mesh: Cube(size: 1), transform: (scale: [1, 0, 1])"),
            OBJ,
            "transform.scale",
        );
        assert_invalid(
            &object("mesh: Cube(size: 1), transform: (rotation: Quat(0, 0, 0, 0))"),
            OBJ,
            "transform.rotation",
        );
        assert_invalid(
            &camera("position: [1, 2, 3], look_at: [1, 2, 3]"),
            "camera",
            "look_at",
        );
        assert_invalid(
            &camera("position: [0, 5, 0], look_at: [0, 0, 0]"),
            "camera",
            "up",
        );
        assert_invalid(
            &light(
                "kind: Point, transform: (translation: [0, 1, 0], rotation: LookAt(target: [0, 1, 0]))",
            ),
            LIGHT,
            "transform.rotation.target",
        );
        assert_invalid(
            &light("kind: Directional(direction: [0, -1, 0]), range: (radius: 3)"),
            LIGHT,
            "range",
        );
        assert_invalid(
            &light("kind: Point, mobility: Static(layer: Group(\"\"))"),
            LIGHT,
            "mobility.layer",
        );
        assert_invalid(
            &material("diffuse_map: (path: \"\")"),
            MAT,
            "diffuse_map.path",
        );
        assert_invalid(
            "Scene(objects: [(name: \"\", mesh: Cube(size: 1))])",
            "object #0",
            "name",
        );
        assert_invalid(
            &object("mesh: Sphere(radius: 1, segments: 100000)"),
            OBJ,
            "mesh.segments",
        );
    }

    // --- textures ---------------------------------------------------------

    fn temp_dir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("phong_scene_{tag}_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn missing_texture_names_file_material_field_and_path() {
        let file = Path::new("virtual/dir/scene.ron");
        let text = material("emission_map: (path: \"no_such/missing.png\")");
        let e = parse_scene_str(&text, file).unwrap_err();
        let msg = e.to_string();
        let SceneError::Texture {
            field,
            ref path,
            ref material,
            ..
        } = e
        else {
            panic!("{msg}")
        };
        assert_eq!(
            (field, path.as_str(), material.as_str()),
            ("emission_map", "no_such/missing.png", "mat")
        );
        assert!(
            msg.starts_with("virtual/dir/scene.ron: material \"mat\": emission_map.path = \"no_such/missing.png\": "),
            "{msg}"
        );
        // The resolved path (relative to the scene file) is named too.
        let resolved = Path::new("virtual/dir").join("no_such/missing.png");
        assert!(msg.contains(&resolved.display().to_string()), "{msg}");
    }

    #[test]
    fn undecodable_texture_names_the_path() {
        let dir = temp_dir("garbage");
        std::fs::write(
            dir.join("garbage.png"),
            b"this is not a png at all \x00\x01\x02",
        )
        .unwrap();
        let file = dir.join("scene.ron");
        let e =
            parse_scene_str(&material("diffuse_map: (path: \"garbage.png\")"), &file).unwrap_err();
        let msg = e.to_string();
        assert!(
            matches!(
                e,
                SceneError::Texture {
                    field: "diffuse_map",
                    ..
                }
            ),
            "{msg}"
        );
        assert!(
            msg.starts_with(&format!(
                "{}: material \"mat\": diffuse_map",
                file.display()
            )),
            "{msg}"
        );
        assert!(msg.contains("garbage.png"), "{msg}");
        assert!(msg.contains("decode"), "{msg}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn same_texture_file_is_decoded_once() {
        let file = scenes_dir().join("virtual.ron");
        let text = "Scene(materials: { \
            \"a\": (diffuse_map: (path: \"../textures/bricks_diffuse.png\")), \
            \"b\": (emission_map: (path: \"../textures/../textures/bricks_diffuse.png\", srgb: false)), \
            \"c\": (diffuse_map: (path: \"../textures/planks_diffuse.png\")) })";
        let s = parse_scene_str(text, &file).unwrap();
        let a = s.materials[0].material.diffuse_map.as_ref().unwrap();
        let b = s.materials[1].material.emission_map.as_ref().unwrap();
        let c = s.materials[2].material.diffuse_map.as_ref().unwrap();
        assert!(Arc::ptr_eq(&a.data, &b.data));
        assert!(!Arc::ptr_eq(&a.data, &c.data));
        assert!(a.srgb && !b.srgb);
        assert_eq!((a.data.width, a.data.height), (64, 64));
    }

    #[test]
    fn ambient_maps_load_into_their_slot() {
        let file = scenes_dir().join("virtual.ron");
        let text = "Scene(materials: { \"m\": (ambient_map: (path: \"../textures/bricks_diffuse.png\", uv_set: 1)) })";
        let s = parse_scene_str(text, &file).unwrap();
        let m = &s.materials[0].material;
        let a = m.ambient_map.as_ref().expect("ambient map");
        assert_eq!(a.uv_set, 1);
        assert!(m.diffuse_map.is_none() && m.emission_map.is_none());
        let e = parse_scene_str(
            "Scene(materials: { \"m\": (ambient_map: (path: \"no_such.png\")) })",
            &file,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("ambient_map.path = \"no_such.png\""), "{e}");
    }

    #[test]
    fn failed_load_leaves_the_world_unchanged() {
        let dir = temp_dir("failed_load");
        let path = dir.join("broken.ron");
        // Valid up to a texture that does not exist: every other part of the
        // scene validates before the load fails.
        let text = "Scene(materials: { \"m\": (diffuse_map: (path: \"missing.png\")) }, \
            objects: [(name: \"a\", mesh: Cube(size: 1), material: \"m\")], \
            lights: [(name: \"l\", kind: Point)])";
        std::fs::write(&path, text).unwrap();
        let mut world = World::new();
        world.spawn(Transform::IDENTITY);
        let before = world.entity_count();
        let e = load_into(&path, &mut world).unwrap_err();
        assert!(matches!(e, SceneError::Texture { .. }), "{e}");
        assert_eq!(world.entity_count(), before);
        assert!(!world.contains_resource::<SceneSettings>());
        assert!(!world.contains_resource::<RenderSettings>());
        // The same scene without the texture spawns.
        std::fs::write(
            &path,
            text.replace("diffuse_map: (path: \"missing.png\")", ""),
        )
        .unwrap();
        let spawned = load_into(&path, &mut world).unwrap();
        assert!(world.entity_count() >= before + 3);
        assert!(world.get::<Light>(spawned.entity("l").unwrap()).is_some());
        let _ = std::fs::remove_dir_all(&dir);
    }

    // --- static geometry, lightmaps and light layers -------------------------

    #[test]
    fn static_objects_are_spawned_with_static_geometry() {
        let s = parse(
            "Scene(objects: [(name: \"floor\", mesh: Plane(size: 4), static: true), \
             (name: \"ball\", mesh: Sphere(radius: 0.5)), \
             (name: \"box\", mesh: Cube(size: 1), static: false)])",
        )
        .unwrap();
        let flags: Vec<bool> = s.objects.iter().map(|o| o.is_static).collect();
        assert_eq!(flags, [true, false, false]);
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        for (name, want) in [("floor", true), ("ball", false), ("box", false)] {
            let e = spawned.entity(name).unwrap();
            assert_eq!(world.get::<StaticGeometry>(e).is_some(), want, "{name}");
        }
        // Not a bool: a type error with the position.
        let e =
            parse("Scene(objects: [(name: \"f\", mesh: Cube(size: 1), static: 1)])").unwrap_err();
        assert!(matches!(e, SceneError::Parse { .. }), "{e}");
        assert!(e.to_string().starts_with(FILE), "{e}");
    }

    #[test]
    fn static_gltf_entries_mark_every_mesh_entity() {
        for is_static in [false, true] {
            let s = parse_in_scenes(&corridor(&format!("static: {is_static}"))).unwrap();
            assert_eq!(s.gltf[0].is_static, is_static);
            let mut world = World::new();
            let spawned = s.spawn(&mut world);
            let sg = &spawned.gltf[0].spawned;
            assert!(!sg.primitives.is_empty());
            for &e in &sg.primitives {
                assert_eq!(world.get::<StaticGeometry>(e).is_some(), is_static);
                assert!(world.get::<Mesh>(e).is_some());
            }
            // Node entities (lights, camera) are not geometry.
            for &e in &sg.nodes {
                assert!(world.get::<StaticGeometry>(e).is_none());
            }
            let mut q = world.query_filtered::<Entity, With<StaticGeometry>>();
            let n = q.iter(&world).count();
            assert_eq!(n, if is_static { sg.primitives.len() } else { 0 });
        }
        // The default is dynamic.
        let s = parse_in_scenes(&corridor("materials: {}")).unwrap();
        assert!(!s.gltf[0].is_static);
    }

    #[test]
    fn lightmaps_default_to_the_bake_defaults() {
        let s = parse("Scene()").unwrap();
        assert_eq!(s.bake, BakeSettings::default());
        let s = parse("Scene(lightmaps: ())").unwrap();
        assert_eq!(s.bake, BakeSettings::default());
        let s = parse("Scene(lightmaps: Lightmaps(texels_per_metre: 8))").unwrap();
        assert_eq!(
            s.bake,
            BakeSettings {
                texels_per_metre: 8.0,
                ..BakeSettings::default()
            }
        );
    }

    #[test]
    fn lightmaps_fields_are_read() {
        let s = parse(
            "Scene(lightmaps: (texels_per_metre: 12.5, gutter_texels: 3, max_atlas_size: 1024, \
             chart_angle_degrees: 30, shadow_samples: 16, light_radius: 0.05))",
        )
        .unwrap();
        assert_eq!(
            s.bake,
            BakeSettings {
                texels_per_metre: 12.5,
                gutter_texels: 3,
                max_atlas_size: 1024,
                chart_angle_degrees: 30.0,
                shadow_samples: 16,
                light_radius: 0.05,
                force_visible: false,
            }
        );
        // Edges of the valid ranges.
        let s = parse(
            "Scene(lightmaps: (gutter_texels: 2, max_atlas_size: 64, chart_angle_degrees: 0, \
             shadow_samples: 256, light_radius: 0))",
        )
        .unwrap();
        assert_eq!((s.bake.max_atlas_size, s.bake.shadow_samples), (64, 256));
        parse("Scene(lightmaps: (max_atlas_size: 16384, chart_angle_degrees: 89.9))").unwrap();
    }

    #[test]
    fn bad_lightmaps_fields_name_the_field() {
        let lm = |f: &str| format!("Scene(lightmaps: ({f}))");
        for (fields, field) in [
            ("texels_per_metre: 0", "texels_per_metre"),
            ("texels_per_metre: -4", "texels_per_metre"),
            ("texels_per_metre: inf", "texels_per_metre"),
            ("texels_per_metre: NaN", "texels_per_metre"),
            ("gutter_texels: 1", "gutter_texels"),
            ("gutter_texels: 0", "gutter_texels"),
            ("max_atlas_size: 32", "max_atlas_size"),
            ("max_atlas_size: 16385", "max_atlas_size"),
            ("chart_angle_degrees: 90", "chart_angle_degrees"),
            ("chart_angle_degrees: -1", "chart_angle_degrees"),
            ("shadow_samples: 0", "shadow_samples"),
            ("shadow_samples: 257", "shadow_samples"),
            ("light_radius: -0.5", "light_radius"),
            ("light_radius: inf", "light_radius"),
        ] {
            assert_invalid(&lm(fields), "lightmaps", field);
        }
        let m = assert_invalid(&lm("gutter_texels: 1"), "lightmaps", "gutter_texels");
        assert!(m.ends_with("gutter_texels = 1: must be at least 2"), "{m}");
        // Unknown fields and wrong types are parse errors.
        for bad in [
            "texel_density: 4",
            "gutter_texels: -2",
            "shadow_samples: 1.5",
        ] {
            let e = parse(&lm(bad)).unwrap_err();
            assert!(matches!(e, SceneError::Parse { .. }), "{bad}: {e}");
        }
    }

    /// A scene with static lights in the groups "hall_a" and "hall_b" (and
    /// one on the base layer), and `light_layers: { layers }`.
    fn layered(layers: &str) -> String {
        format!(
            "Scene(lights: [\
             (name: \"a\", kind: Point, mobility: Static(layer: Group(\"hall_a\"))), \
             (name: \"b\", kind: Point, mobility: Static(mode: Mixed, layer: Group(\"hall_b\"))), \
             (name: \"c\", kind: Point, mobility: Static()), \
             (name: \"d\", kind: Point)], \
             light_layers: {{ {layers} }})"
        )
    }

    #[test]
    fn light_layers_are_read_and_inserted_as_a_resource() {
        let s = parse(&layered(
            "\"hall_a\": On, \"hall_b\": Flicker(pattern: \"mmamammmmammamamaaamammma\", \
             rate_hz: 10.0), \"base\": Dimmed(0.5)",
        ))
        .unwrap();
        let want = LightLayers {
            base: LayerWeight::Dimmed(0.5),
            groups: BTreeMap::from([
                ("hall_a".to_string(), LayerWeight::On),
                (
                    "hall_b".to_string(),
                    LayerWeight::Flicker {
                        pattern: "mmamammmmammamamaaamammma".into(),
                        rate_hz: 10.0,
                    },
                ),
            ]),
        };
        assert_eq!(s.light_layers, want);
        let mut world = World::new();
        s.spawn(&mut world);
        assert_eq!(*world.resource::<LightLayers>(), want);
        // Off, and the default rate.
        let s = parse(&layered(
            "\"hall_a\": Off, \"hall_b\": Flicker(pattern: \"az\")",
        ))
        .unwrap();
        assert_eq!(s.light_layers.groups["hall_a"], LayerWeight::Off);
        assert_eq!(
            s.light_layers.groups["hall_b"],
            LayerWeight::Flicker {
                pattern: "az".into(),
                rate_hz: 10.0
            }
        );
        assert_eq!(s.light_layers.base, LayerWeight::On);
        // None given: every layer on, still inserted.
        let s = parse("Scene()").unwrap();
        assert_eq!(s.light_layers, LightLayers::default());
        let mut world = World::new();
        s.spawn(&mut world);
        assert_eq!(*world.resource::<LightLayers>(), LightLayers::default());
    }

    #[test]
    fn bad_light_layers_name_the_layer_and_field() {
        let m = assert_invalid(
            &layered("\"hall_b\": Flicker(pattern: \"mmA\")"),
            "light_layer \"hall_b\"",
            "Flicker.pattern",
        );
        assert!(m.contains("a..z"), "{m}");
        assert_invalid(
            &layered("\"hall_b\": Flicker(pattern: \"\")"),
            "light_layer \"hall_b\"",
            "Flicker.pattern",
        );
        for rate in ["0", "-2", "inf", "NaN"] {
            assert_invalid(
                &layered(&format!(
                    "\"hall_b\": Flicker(pattern: \"am\", rate_hz: {rate})"
                )),
                "light_layer \"hall_b\"",
                "Flicker.rate_hz",
            );
        }
        assert_invalid(
            &layered("\"hall_a\": Dimmed(-0.5)"),
            "light_layer \"hall_a\"",
            "Dimmed",
        );
        assert_invalid(
            &layered("\"base\": Dimmed(inf)"),
            "light_layer \"base\"",
            "Dimmed",
        );
        assert_invalid(&layered("\"\": On"), "light_layer #0", "name");
        let m = assert_invalid(
            &layered("\"hall_a\": On, \"hall_a\": Off"),
            "light_layer \"hall_a\"",
            "name",
        );
        assert!(m.contains("duplicate"), "{m}");
        // A group no static light uses: most likely a typo.
        let m = assert_invalid(
            &layered("\"hall_c\": Off"),
            "light_layer \"hall_c\"",
            "name",
        );
        assert!(
            m.contains("no static light uses this group") && m.contains("\"hall_a\", \"hall_b\""),
            "{m}"
        );
        // A dynamic light's layer does not count (it has none), nor does a
        // scene without groups.
        assert_invalid(
            "Scene(lights: [(name: \"d\", kind: Point)], light_layers: { \"lamps\": Off })",
            "light_layer \"lamps\"",
            "name",
        );
        // "base" is the base layer, not a group name.
        let m = assert_invalid(
            &light("kind: Point, mobility: Static(layer: Group(\"base\"))"),
            LIGHT,
            "mobility.layer",
        );
        assert!(m.contains("layer: Base"), "{m}");
        // Unknown variants are parse errors.
        let e = parse(&layered("\"hall_a\": Blink")).unwrap_err();
        assert!(matches!(e, SceneError::Parse { .. }), "{e}");
        let e = parse(&layered("\"hall_a\": Flicker(pattern: \"am\", speed: 2)")).unwrap_err();
        assert!(matches!(e, SceneError::Parse { .. }), "{e}");
    }

    #[test]
    fn light_layers_see_gltf_groups_and_overrides() {
        // The corridor's lamps are on the base layer and in the groups
        // "hall_a" and "hall_b" (glTF extras).
        let text = "Scene(gltf: [(path: \"../corridor/corridor.gltf\")], \
                    light_layers: { \"hall_a\": Dimmed(2), \"hall_b\": Off, \"base\": Off })";
        let s = parse_in_scenes(text).unwrap();
        assert_eq!(s.light_layers.groups["hall_a"], LayerWeight::Dimmed(2.0));
        assert_eq!(s.light_layers.groups["hall_b"], LayerWeight::Off);
        // glTF files name the base layer "base" too.
        assert_eq!(s.light_layers.base, LayerWeight::Off);
        assert_eq!(s.light_layers.groups.len(), 2);
        // An override moving a lamp to a new group makes that group usable.
        let text = "Scene(gltf: [(path: \"../corridor/corridor.gltf\", lights: { \
                    \"lamp_00\": (mobility: Static(layer: Group(\"night\"))) })], \
                    light_layers: { \"night\": Off })";
        let s = parse_in_scenes(text).unwrap();
        assert_eq!(s.light_layers.groups["night"], LayerWeight::Off);
        let text = "Scene(gltf: [(path: \"../corridor/corridor.gltf\")], \
                    light_layers: { \"hall_z\": Off })";
        let e = parse_in_scenes(text).unwrap_err();
        let SceneError::Invalid { item, field, .. } = &e else {
            panic!("{e}")
        };
        assert_eq!(
            (item.as_str(), field.as_str()),
            ("light_layer \"hall_z\"", "name")
        );
    }

    #[test]
    fn corridor_scene_is_static_with_lightmaps_and_layers() {
        let s = load_scene(&scenes_dir().join("corridor.ron")).unwrap_or_else(|e| panic!("{e}"));
        assert!(s.gltf[0].is_static);
        let crate_obj = s.objects.iter().find(|o| o.name == "crate").unwrap();
        assert!(!crate_obj.is_static, "the crate stays dynamic");
        assert!(s.bake.texels_per_metre > 0.0);
        assert_eq!(s.light_layers.groups.get("hall_a"), Some(&LayerWeight::On));
        assert!(matches!(
            s.light_layers.groups.get("hall_b"),
            Some(LayerWeight::Flicker { .. })
        ));
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        let mut q = world.query_filtered::<Entity, With<StaticGeometry>>();
        assert_eq!(
            q.iter(&world).count(),
            spawned.gltf[0].spawned.primitives.len()
        );
        assert!(
            world
                .get::<StaticGeometry>(spawned.entity("crate").unwrap())
                .is_none()
        );
    }

    #[test]
    fn arbitrary_bytes_never_panic() {
        // Truncations of a real scene and a few hostile inputs.
        let text = std::fs::read_to_string(scenes_dir().join("showcase.ron")).unwrap();
        let file = scenes_dir().join("showcase.ron");
        for cut in (0..text.len()).step_by(97) {
            if text.is_char_boundary(cut) {
                let _ = parse_scene_str(&text[..cut], &file);
            }
        }
        for hostile in [
            "",
            "Scene(objects: [(name: \"a\", mesh: Plane(size: 1, subdivisions: 4294967295))])",
            "Scene(render: (width: -1))",
            "Scene(materials: [1, 2])",
            &"[".repeat(10000),
        ] {
            assert!(parse(hostile).is_err(), "{hostile:.60}");
        }
    }
}
