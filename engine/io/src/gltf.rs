//! glTF 2.0 import: `.gltf` (with external or `data:` buffers and images)
//! and `.glb` files into the components of [`phong_core::components`].
//!
//! Data comes from a glTF file on disk ([`load_gltf`]) or from bytes
//! ([`load_gltf_slice`], for tests and fuzzing). The JSON is parsed by the
//! `gltf` crate (without its importer); buffers and images are loaded here:
//! files relative to the `.gltf`, `data:` URIs (base64) and the GLB `BIN`
//! chunk, with every accessor's offsets, stride, count and component type
//! checked against its buffer view and buffer. Images are decoded with
//! [`phong_core::texture::decode_texture`] (under its `image::Limits`).
//!
//! It goes, as a [`GltfScene`] of plain data (nodes with [`Transform`]s,
//! meshes, [`PhongMaterial`]s, [`Camera`]s and [`Light`]s), into a
//! `bevy_ecs` World through [`GltfScene::spawn`], which creates one entity
//! per node (with `ChildOf` links) and one child entity per primitive.
//!
//! Loading is two-phase, as in [`crate::scene`]: everything is loaded and
//! validated first, and only a fully loaded scene can be spawned, so a failed
//! load leaves the World unchanged. Every error names the file and says what
//! is wrong and where. The mapping from glTF's PBR materials and photometric
//! lights onto the Phong model is documented in `docs/gltf.md`.

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use base64::Engine as _;
use bevy_ecs::hierarchy::ChildOf;
use bevy_ecs::name::Name;
use bevy_ecs::prelude::*;
use glam::{DAffine3, DMat3, DQuat, DVec3, Vec2, Vec3};
use gltf::accessor::{DataType, Dimensions};
use serde_json::Value;
use thiserror::Error;

use phong_core::components::{
    AlphaMode, Attenuation, BakeMode, Camera, FilterMode, Light, LightKind, LightLayer, LightRange,
    LightmapUv, Mesh, MeshData, Mobility, PhongMaterial, Projection, RangeWindow, SamplerSettings,
    SceneSettings, SpotCone, TextureData, TextureRef, Transform, UvTransform, WrapMode,
};
use phong_core::mesh::{self, MeshError};
use phong_core::texture::{self, TextureError};

/// Extensions this importer understands; a file may require any of them.
pub const SUPPORTED_EXTENSIONS: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_materials_specular",
    "KHR_materials_pbrSpecularGlossiness",
    "KHR_materials_emissive_strength",
    "KHR_materials_unlit",
    "KHR_texture_transform",
];

/// What a file loses when it uses an optional extension this importer
/// ignores (the warning names it); other extensions: "its effect".
fn lost_with(extension: &str) -> &'static str {
    match extension {
        "KHR_materials_clearcoat" => "the clear-coat layer (the base material is shown)",
        "KHR_materials_transmission" | "KHR_materials_volume" => {
            "transmission (the surface is shown opaque or alpha-blended)"
        }
        "KHR_materials_sheen" => "the sheen layer",
        "KHR_materials_ior" => "the index of refraction (0.04 dielectric specular is used)",
        "KHR_materials_iridescence" => "iridescence",
        "KHR_materials_anisotropy" => "anisotropic highlights",
        "KHR_materials_variants" => "material variants (the default materials are used)",
        "KHR_texture_basisu" | "EXT_texture_webp" | "EXT_texture_avif" => {
            "textures in that format (the file's fallback images, if any, are used)"
        }
        "KHR_mesh_quantization" => "quantized vertex attributes (such meshes fail to load)",
        "KHR_draco_mesh_compression" | "EXT_meshopt_compression" => {
            "compressed meshes (the uncompressed fallback, if any, is used)"
        }
        "EXT_mesh_gpu_instancing" => "instances (each mesh is drawn once)",
        "KHR_animation_pointer" => "animations (the first pose is shown)",
        "KHR_materials_dispersion" => "dispersion",
        _ => "its effect",
    }
}

/// Phong light intensity per lux: a glTF light of illuminance `E` lux
/// (directional) or luminous intensity `I` candela (point, spot; at distance
/// `d` the inverse-square falloff gives `I / d^2` lux) becomes
/// `i_d = i_s = color * intensity * PHONG_PER_LUX`. With 1, a 1 lux light
/// lights a white surface facing it to 1; scale the result with
/// [`SceneSettings::exposure`] or override a light with `extras`.
pub const PHONG_PER_LUX: f32 = 1.0;

/// Largest accepted buffer, bytes (files and `data:` URIs).
pub const MAX_BUFFER_BYTES: u64 = 1 << 30;
/// Largest accepted element count of one accessor.
pub const MAX_ACCESSOR_COUNT: usize = 1 << 22;
/// Deepest accepted node chain: the depth transform propagation follows.
pub use phong_core::transform::MAX_HIERARCHY_DEPTH;
/// Shininess range the roughness conversion is clamped to.
pub const SHININESS_RANGE: (f32, f32) = (1.0, 512.0);
/// Far plane used for a perspective camera without `zfar`, as a multiple of
/// its `znear`.
pub const INFINITE_FAR_FACTOR: f64 = 1.0e6;

// ---------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------

/// Why a glTF file could not be loaded. Every message starts with the file's
/// path.
#[derive(Debug, Error)]
pub enum GltfError {
    /// The file is not a well-formed glTF (GLB structure, UTF-8, JSON syntax
    /// or schema).
    #[error("{file}: {message}")]
    Format {
        /// The glTF file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// The file requires an extension this importer does not support.
    #[error(
        "{file}: extensionsRequired names \"{extension}\", which is not supported (supported: {supported})"
    )]
    UnsupportedExtension {
        /// The glTF file.
        file: String,
        /// The extension name.
        extension: String,
        /// The supported extensions, comma-separated.
        supported: String,
    },
    /// A value is out of range, inconsistent or unsupported.
    #[error("{file}: {at}: {message}")]
    Invalid {
        /// The glTF file.
        file: String,
        /// Where: e.g. `accessor 3 (mesh "m", primitive 0, POSITION)`.
        at: String,
        /// What is wrong.
        message: String,
    },
    /// The glTF file itself is not a regular file, is too large, or
    /// cannot be read.
    #[error("{file}: {source}")]
    File {
        /// The glTF file.
        file: String,
        /// Why.
        source: phong_core::files::FileError,
    },
    /// A buffer or image URI names a file that may not be read: outside the
    /// glTF file's folder, not a regular file, or larger than the limits.
    #[error("{file}: {at}: {source}")]
    Uri {
        /// The glTF file.
        file: String,
        /// The buffer or image, e.g. `buffer 0 (uri "a.bin")`.
        at: String,
        /// Why.
        source: phong_core::files::FileError,
    },
    /// An image could not be decoded (or exceeds the decoder limits).
    #[error("{file}: {at}: {source}")]
    Texture {
        /// The glTF file.
        file: String,
        /// The image, e.g. `image 2 (uri "a.png")`.
        at: String,
        /// The decoder's error.
        source: Box<TextureError>,
    },
    /// A primitive's mesh failed validation.
    #[error("{file}: {at}: {source}")]
    Mesh {
        /// The glTF file.
        file: String,
        /// The primitive, e.g. `mesh 0 "m", primitive 1`.
        at: String,
        /// What is wrong with the mesh.
        source: MeshError,
    },
}

// ---------------------------------------------------------------------------
// Loaded data
// ---------------------------------------------------------------------------

/// An axis-aligned box in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Smallest corner.
    pub min: DVec3,
    /// Largest corner.
    pub max: DVec3,
}

impl Aabb {
    /// Centre of the box.
    pub fn center(&self) -> DVec3 {
        0.5 * (self.min + self.max)
    }

    /// Radius of the sphere through the corners, around [`Aabb::center`].
    pub fn radius(&self) -> f64 {
        0.5 * (self.max - self.min).length()
    }

    fn grow(this: &mut Option<Aabb>, p: DVec3) {
        match this {
            Some(b) => {
                b.min = b.min.min(p);
                b.max = b.max.max(p);
            }
            None => *this = Some(Aabb { min: p, max: p }),
        }
    }
}

/// A loaded glTF scene: plain data, no World involved until
/// [`GltfScene::spawn`].
#[derive(Clone, Debug)]
pub struct GltfScene {
    /// The file it came from (used in messages and for relative URIs).
    pub path: PathBuf,
    /// The nodes of the chosen scene, parents before children (depth-first
    /// pre-order over the scene's root nodes in file order).
    pub nodes: Vec<GltfNode>,
    /// World-space bounding box of every primitive (None without meshes).
    pub bounds: Option<Aabb>,
}

/// One glTF node.
#[derive(Clone, Debug)]
pub struct GltfNode {
    /// Index of the node in the glTF file.
    pub gltf_index: usize,
    /// The node's name, or `node N` when it has none.
    pub name: String,
    /// The parent's position in [`GltfScene::nodes`], if any.
    pub parent: Option<usize>,
    /// Local transform (TRS, or a decomposed matrix; a matrix that cannot
    /// be decomposed keeps only its translation here and its linear part is
    /// baked into the primitives' meshes).
    pub transform: Transform,
    /// `world_from_local` at load time (for bounds and framing).
    pub world_from_local: DAffine3,
    /// The node's mesh primitives, in file order.
    pub primitives: Vec<GltfPrimitive>,
    /// The node's camera, if any.
    pub camera: Option<GltfCamera>,
    /// The node's KHR_lights_punctual light, if any.
    pub light: Option<GltfLight>,
}

/// One mesh primitive: spawned as its own entity, a child of its node.
#[derive(Clone, Debug)]
pub struct GltfPrimitive {
    /// `mesh name/primitive index`.
    pub name: String,
    /// The triangle mesh (shared between nodes instancing the same mesh).
    pub mesh: Mesh,
    /// The Phong material mapped from the glTF material.
    pub material: PhongMaterial,
    /// Index of the glTF material (None: the default material).
    pub material_index: Option<usize>,
    /// Name of the glTF material (None: unnamed or the default material).
    pub material_name: Option<String>,
}

/// A camera of a node.
#[derive(Clone, Debug)]
pub struct GltfCamera {
    /// Index of the camera in the glTF file.
    pub gltf_index: usize,
    /// The camera; only the first camera node in scene order is active.
    pub camera: Camera,
}

/// A light of a node.
#[derive(Clone, Debug)]
pub struct GltfLight {
    /// Index of the light in the KHR_lights_punctual list.
    pub gltf_index: usize,
    /// glTF colour (linear RGB).
    pub color: Vec3,
    /// glTF intensity (candela for point and spot, lux for directional).
    pub intensity: f32,
    /// The Phong light (intensities converted with [`PHONG_PER_LUX`], then
    /// `extras.phong` applied).
    pub light: Light,
    /// Whether `extras.phong` set any parameter.
    pub from_extras: bool,
}

/// What [`GltfScene::spawn`] adds besides the file's content.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpawnOptions {
    /// Spawn a camera framing [`GltfScene::bounds`] when the file has none
    /// (see [`frame_bounds`]).
    pub default_camera: bool,
    /// Spawn the default light rig ([`default_light_rig`]) and set the scene
    /// ambient to [`DEFAULT_RIG_AMBIENT`] when the file has no lights.
    pub default_lights: bool,
    /// Aspect ratio (width / height) the default camera frames for.
    pub aspect: f64,
}

impl Default for SpawnOptions {
    fn default() -> Self {
        Self {
            default_camera: true,
            default_lights: true,
            aspect: 4.0 / 3.0,
        }
    }
}

/// The entities [`GltfScene::spawn`] created.
#[derive(Clone, Debug, Default)]
pub struct SpawnedGltf {
    /// One entity per [`GltfScene::nodes`] entry, same order.
    pub nodes: Vec<Entity>,
    /// The root node entities (no parent).
    pub roots: Vec<Entity>,
    /// Primitive entities (children of their node entities), in node order.
    pub primitives: Vec<Entity>,
    /// Node entities carrying a [`Camera`] from the file.
    pub cameras: Vec<Entity>,
    /// Node entities carrying a [`Light`] from the file.
    pub lights: Vec<Entity>,
    /// The default camera, when one was added.
    pub default_camera: Option<Entity>,
    /// The default light rig, when it was added.
    pub default_lights: Vec<Entity>,
}

impl SpawnedGltf {
    /// Every entity created, in spawn order categories.
    pub fn all(&self) -> impl Iterator<Item = Entity> + '_ {
        self.nodes
            .iter()
            .chain(&self.primitives)
            .chain(&self.default_camera)
            .chain(&self.default_lights)
            .copied()
    }
}

/// The share of the lights' illuminance a viewer adds as scene ambient for
/// files with their own lights ([`GltfScene::viewer_ambient`]).
pub const VIEWER_AMBIENT_SHARE: f32 = 0.05;

/// Vertical field of view of the default camera, radians (45 degrees).
pub const DEFAULT_FOV_Y: f64 = std::f64::consts::FRAC_PI_4;
/// Scene ambient set with the default light rig.
pub const DEFAULT_RIG_AMBIENT: f32 = 0.1;

impl GltfScene {
    /// Whether any node has a camera.
    pub fn has_camera(&self) -> bool {
        self.nodes.iter().any(|n| n.camera.is_some())
    }

    /// Whether any node has a light.
    pub fn has_lights(&self) -> bool {
        self.nodes.iter().any(|n| n.light.is_some())
    }

    /// The exposure a viewer uses for this file's own lights (`None` when
    /// it has none: the default rig needs exposure 1). Photometric lights
    /// (candela, lux) light a model to thousands: the rule scales the
    /// illuminance `E` that the file's enabled lights deliver to the model
    /// to 1, so a white surface facing them shows about 1 before tone
    /// mapping:
    ///
    /// `E = sum_directional i + sum_point,spot i / max(d, r / 2)^2` with `i`
    /// the light's diffuse luminance (`0.2126 R + 0.7152 G + 0.0722 B`,
    /// after [`PHONG_PER_LUX`] and `extras`), `d` the distance from the light
    /// to the centre of the scene's bounds and `r` their radius (a light
    /// inside the model counts as lighting it from its radius: most of the
    /// surface is that far from it), and exposure `= 1 / E`, clamped to
    /// `[1e-6, 1e6]`; 1 when `E` is 0.
    pub fn viewer_exposure(&self) -> Option<f32> {
        self.viewer_illuminance().map(|e| {
            if e > 0.0 && e.is_finite() {
                (1.0 / e).clamp(1e-6, 1e6) as f32
            } else {
                1.0
            }
        })
    }

    /// The scene ambient a viewer adds for this file's own lights (`None`
    /// when it has none: the default rig sets its own): [`VIEWER_AMBIENT_SHARE`]
    /// of the illuminance `E` of [`Self::viewer_exposure`], so surfaces the
    /// lamps do not reach, and metals (whose diffuse is 0), show their base
    /// colour dimly instead of black, as an environment would light them.
    pub fn viewer_ambient(&self) -> Option<f32> {
        self.viewer_illuminance().map(|e| {
            if e.is_finite() {
                (VIEWER_AMBIENT_SHARE as f64 * e) as f32
            } else {
                0.0
            }
        })
    }

    /// `E` of [`Self::viewer_exposure`].
    fn viewer_illuminance(&self) -> Option<f64> {
        let lights: Vec<(&GltfNode, &GltfLight)> = self
            .nodes
            .iter()
            .filter_map(|n| n.light.as_ref().map(|l| (n, l)))
            .collect();
        if lights.is_empty() {
            return None;
        }
        let (centre, radius) = match self.bounds {
            Some(b) if b.radius().is_finite() => (b.center(), b.radius()),
            _ => (DVec3::ZERO, 1.0),
        };
        let floor = radius.max(1e-3);
        let mut e = 0.0f64;
        for (node, l) in lights {
            if !l.light.enabled {
                continue;
            }
            let d = l.light.diffuse.as_dvec3();
            let i = 0.2126 * d.x + 0.7152 * d.y + 0.0722 * d.z;
            e += match l.light.kind {
                LightKind::Directional { .. } => i,
                _ => {
                    let at = node.world_from_local.translation;
                    i / at.distance(centre).max(floor).powi(2)
                }
            };
        }
        Some(e)
    }

    /// Spawns one entity per node (`Transform`, `Name`, `ChildOf` to its
    /// parent, plus `Camera` and/or `Light` when the node has them) and one
    /// child entity per primitive (`Transform::IDENTITY`, `Mesh`,
    /// `PhongMaterial`, `Name`). With `options`, files without cameras or
    /// lights get a default camera and light rig (root entities).
    pub fn spawn(&self, world: &mut World, options: &SpawnOptions) -> SpawnedGltf {
        let mut out = SpawnedGltf::default();
        for node in &self.nodes {
            let mut e = world.spawn((node.transform, Name::new(node.name.clone())));
            match node.parent.and_then(|p| out.nodes.get(p)) {
                Some(&parent) => {
                    e.insert(ChildOf(parent));
                }
                None => out.roots.push(e.id()),
            }
            if let Some(c) = &node.camera {
                e.insert(c.camera);
                out.cameras.push(e.id());
            }
            if let Some(l) = &node.light {
                e.insert(l.light.clone());
                out.lights.push(e.id());
            }
            let id = e.id();
            out.nodes.push(id);
            for p in &node.primitives {
                let child = world
                    .spawn((
                        Transform::IDENTITY,
                        p.mesh.clone(),
                        p.material.clone(),
                        Name::new(p.name.clone()),
                        ChildOf(id),
                    ))
                    .id();
                out.primitives.push(child);
            }
        }
        if options.default_camera && !self.has_camera() {
            let (t, c) = frame_bounds(self.bounds, DEFAULT_FOV_Y, options.aspect);
            out.default_camera = Some(world.spawn((t, c, Name::new("default camera"))).id());
        }
        if options.default_lights && !self.has_lights() {
            for (name, light) in default_light_rig() {
                out.default_lights.push(
                    world
                        .spawn((Transform::IDENTITY, light, Name::new(name)))
                        .id(),
                );
            }
            let mut settings = world
                .get_resource::<SceneSettings>()
                .copied()
                .unwrap_or_default();
            settings.ambient = Vec3::splat(DEFAULT_RIG_AMBIENT);
            world.insert_resource(settings);
        }
        out
    }
}

/// A camera framing `bounds`: it looks at the box centre from the direction
/// `normalize(0, 0.5, 1)` (in front, above), at the distance where the
/// bounding sphere fits both the vertical field of view `fov_y` and the
/// horizontal one for `aspect`; near and far enclose the sphere. No bounds
/// (no meshes) frames the unit sphere at the origin.
pub fn frame_bounds(bounds: Option<Aabb>, fov_y: f64, aspect: f64) -> (Transform, Camera) {
    let (center, radius) = match bounds {
        Some(b) if b.radius() > 1e-9 && b.radius().is_finite() => (b.center(), b.radius()),
        Some(b) if b.center().is_finite() => (b.center(), 1.0),
        _ => (DVec3::ZERO, 1.0),
    };
    let aspect = if aspect.is_finite() && aspect > 0.0 {
        aspect
    } else {
        1.0
    };
    let fov_x = 2.0 * (aspect * (0.5 * fov_y).tan()).atan();
    let half = 0.5 * fov_y.min(fov_x);
    let distance = radius / half.sin();
    let eye = center + DVec3::new(0.0, 0.5, 1.0).normalize() * distance;
    let near = ((distance - radius) * 0.5).max(distance * 1e-4);
    let far = (distance + radius) * 2.0;
    (
        Transform::from_translation(eye).looking_at(center, DVec3::Y),
        Camera::perspective(fov_y, near, far),
    )
}

/// The default light rig: a white key light travelling along
/// `normalize(-0.5, -1, -0.8)` (from above, right, front; i_d = i_s = 0.8)
/// and a fill light along `normalize(0.8, -0.3, -0.5)` (from the left;
/// i_d = 0.3, no specular). Both are dynamic directional lights; the scene
/// ambient is set to [`DEFAULT_RIG_AMBIENT`] alongside them.
pub fn default_light_rig() -> Vec<(&'static str, Light)> {
    let key = Light {
        diffuse: Vec3::splat(0.8),
        specular: Vec3::splat(0.8),
        ..Light::directional(Vec3::new(-0.5, -1.0, -0.8))
    };
    let fill = Light {
        diffuse: Vec3::splat(0.3),
        specular: Vec3::ZERO,
        ..Light::directional(Vec3::new(0.8, -0.3, -0.5))
    };
    vec![("default key light", key), ("default fill light", fill)]
}

/// Reads and loads a `.gltf` or `.glb` file (buffers and images relative to
/// it). Touches no World.
pub fn load_gltf(path: &Path) -> Result<GltfScene, GltfError> {
    load_gltf_with(path, &GltfLoadOptions::default())
}

/// How the loader treats the files a glTF file names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GltfLoadOptions {
    /// Read buffer and image URIs that resolve (after percent-decoding and
    /// following symlinks) outside the folder of the glTF file. Off by
    /// default: a file from elsewhere cannot make the loader read
    /// `../../home/user/.ssh/id_rsa` into a texture.
    pub allow_outside_folder: bool,
}

/// Largest world-space coordinate (metres) a mesh may reach: f64 spacing
/// at 1e12 is 1.2e-4 m, so camera-relative positions (f64, narrowed to f32)
/// keep sub-millimetre precision up to here.
pub const MAX_WORLD_COORDINATE: f64 = 1e12;

/// Largest glTF or GLB file read: the buffer limit plus room for the JSON.
pub const MAX_GLTF_FILE_BYTES: u64 = MAX_BUFFER_BYTES + (64 << 20);
/// Largest image file a URI may name (decoded size is limited separately,
/// by [`phong_core::texture::MAX_TEXTURE_ALLOC`]).
pub const MAX_IMAGE_FILE_BYTES: u64 = phong_core::texture::MAX_TEXTURE_FILE_BYTES;

/// [`load_gltf`] with options. Only a regular file of at most
/// [`MAX_GLTF_FILE_BYTES`] is read.
pub fn load_gltf_with(path: &Path, options: &GltfLoadOptions) -> Result<GltfScene, GltfError> {
    let bytes = phong_core::files::read_regular(path, MAX_GLTF_FILE_BYTES).map_err(|source| {
        GltfError::File {
            file: path.display().to_string(),
            source,
        }
    })?;
    load_gltf_slice_with(&bytes, path, options)
}

/// Loads glTF or GLB bytes as if read from `path` (used in messages and to
/// resolve relative URIs). Touches no World; never panics.
pub fn load_gltf_slice(bytes: &[u8], path: &Path) -> Result<GltfScene, GltfError> {
    load_gltf_slice_with(bytes, path, &GltfLoadOptions::default())
}

/// [`load_gltf_slice`] with options.
pub fn load_gltf_slice_with(
    bytes: &[u8],
    path: &Path,
    options: &GltfLoadOptions,
) -> Result<GltfScene, GltfError> {
    let file = path.display().to_string();
    let format = |message: String| GltfError::Format {
        file: file.clone(),
        message,
    };
    let (json, blob) = if bytes.starts_with(b"glTF") {
        let (json, bin) = parse_glb(bytes).map_err(format)?;
        (json, bin)
    } else {
        (bytes, None)
    };
    if let Err(e) = std::str::from_utf8(json) {
        return Err(format(format!(
            "JSON is not valid UTF-8 (at byte {})",
            e.valid_up_to()
        )));
    }
    let gltf = gltf::Gltf::from_slice_without_validation(json)
        .map_err(|e| format(format!("invalid glTF JSON: {e}")))?;
    let doc = gltf.document;
    let root = doc.as_json();
    for ext in &root.extensions_required {
        if !SUPPORTED_EXTENSIONS.contains(&ext.as_str()) {
            return Err(GltfError::UnsupportedExtension {
                file,
                extension: ext.clone(),
                supported: SUPPORTED_EXTENSIONS.join(", "),
            });
        }
    }
    validate_document(root).map_err(format)?;
    // One warning per ignored extension per file (extensionsUsed lists
    // each once).
    let mut warned = std::collections::BTreeSet::new();
    for ext in doc.extensions_used() {
        if !SUPPORTED_EXTENSIONS.contains(&ext) && warned.insert(ext) {
            log::warn!(
                "{file}: optional extension {ext} is not supported and is ignored: the model \
                 renders without {}",
                lost_with(ext)
            );
        }
    }
    let version = root.asset.version.as_str();
    if !version.starts_with("2.") {
        return Err(format(format!(
            "asset.version is \"{version}\"; only glTF 2.x is supported"
        )));
    }
    let mut loader = Loader {
        file: file.clone(),
        dir: path.parent().map(Path::to_path_buf).unwrap_or_default(),
        doc: &doc,
        buffers: Vec::new(),
        images: HashMap::new(),
        meshes: HashMap::new(),
        materials: HashMap::new(),
        options: *options,
    };
    loader.load_buffers(blob)?;
    let nodes = loader.nodes()?;
    let mut bounds = None;
    for n in &nodes {
        for p in &n.primitives {
            let mut local: Option<Aabb> = None;
            for q in &p.mesh.0.positions {
                Aabb::grow(&mut local, DVec3::from(q.map(f64::from)));
            }
            if let Some(b) = local {
                for k in 0..8 {
                    let c = DVec3::new(
                        if k & 1 == 0 { b.min.x } else { b.max.x },
                        if k & 2 == 0 { b.min.y } else { b.max.y },
                        if k & 4 == 0 { b.min.z } else { b.max.z },
                    );
                    let world = n.world_from_local.transform_point3(c);
                    if !world.is_finite() || world.abs().max_element() > MAX_WORLD_COORDINATE {
                        return Err(GltfError::Invalid {
                            file,
                            at: format!("node \"{}\"", n.name),
                            message: format!(
                                "its mesh reaches world position {world:?} (m), beyond the {MAX_WORLD_COORDINATE:e} m \
                                 the engine renders: positions are f64, narrowed to f32 relative to \
                                 the camera, and f64 spacing there is coarser than 0.1 mm \
                                 (check the node's translation and scale, and its parents')"
                            ),
                        });
                    }
                    Aabb::grow(&mut bounds, world);
                }
            }
        }
    }
    Ok(GltfScene {
        path: path.to_path_buf(),
        nodes,
        bounds,
    })
}

/// Loads a glTF file and spawns it; on any error the World is left
/// unchanged.
pub fn load_gltf_into(
    path: &Path,
    world: &mut World,
    options: &SpawnOptions,
) -> Result<SpawnedGltf, GltfError> {
    Ok(load_gltf(path)?.spawn(world, options))
}

/// Splits a GLB container into its JSON chunk and optional BIN chunk,
/// checking the header's length, every chunk length and the chunk types.
fn parse_glb(bytes: &[u8]) -> Result<(&[u8], Option<Vec<u8>>), String> {
    let u32_at = |at: usize| -> Option<u32> {
        bytes
            .get(at..at.checked_add(4)?)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let (Some(version), Some(length)) = (u32_at(4), u32_at(8)) else {
        return Err(format!(
            "GLB truncated: {} bytes, the header needs 12",
            bytes.len()
        ));
    };
    if version != 2 {
        return Err(format!("GLB version is {version}; only 2 is supported"));
    }
    if length as usize != bytes.len() {
        return Err(format!(
            "GLB header length is {length} bytes but the file has {} bytes",
            bytes.len()
        ));
    }
    let mut chunks = Vec::new();
    let mut at = 12usize;
    while at < bytes.len() {
        let (Some(len), Some(ty)) = (u32_at(at), u32_at(at + 4)) else {
            return Err(format!(
                "GLB truncated: chunk header at byte {at} needs 8 bytes, {} left",
                bytes.len() - at
            ));
        };
        let start = at + 8;
        let end = start
            .checked_add(len as usize)
            .filter(|&e| e <= bytes.len())
            .ok_or_else(|| {
                format!(
                    "GLB chunk {} at byte {at} claims {len} bytes but only {} remain",
                    chunks.len(),
                    bytes.len() - start
                )
            })?;
        chunks.push((ty, &bytes[start..end]));
        at = end;
    }
    const JSON: u32 = 0x4E4F_534A;
    const BIN: u32 = 0x004E_4942;
    let Some(&(JSON, json)) = chunks.first() else {
        return Err("GLB has no JSON chunk first".into());
    };
    let bin = match chunks.get(1) {
        Some(&(BIN, b)) => Some(b.to_vec()),
        Some(&(ty, _)) => {
            log::debug!("GLB chunk 1 has type {ty:#x}, not BIN; ignored");
            None
        }
        None => None,
    };
    Ok((json, bin))
}

/// Runs the `gltf` crate's validation (every index in range, every enum
/// known), except for `extensionsRequired`, which is checked by the caller
/// against [`SUPPORTED_EXTENSIONS`].
fn validate_document(root: &gltf::json::Root) -> Result<(), String> {
    use gltf::json::validation::Validate;
    // The crate's own validation indexes `accessors` with a primitive's
    // attribute indices before checking them (found by fuzzing): check
    // those first.
    let accessors = root.accessors.len();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let targets = prim.targets.iter().flatten().flat_map(|t| {
                [&t.positions, &t.normals, &t.tangents]
                    .into_iter()
                    .flatten()
                    .map(|i| i.value())
            });
            let used = prim
                .attributes
                .values()
                .map(|i| i.value())
                .chain(prim.indices.iter().map(|i| i.value()))
                .chain(targets);
            for index in used {
                if index >= accessors {
                    return Err(format!(
                        "invalid glTF: meshes[{m}].primitives[{p}] uses accessor {index}, \
                         but the file has {accessors}"
                    ));
                }
            }
        }
    }
    let mut errors = Vec::new();
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        root.validate(root, gltf::json::Path::new, &mut |path, error| {
            let path = path();
            if !path.as_str().starts_with("extensionsRequired") {
                errors.push(format!("{}: {error}", path.as_str()));
            }
        })
    }));
    if run.is_err() {
        // Last line of defence: a malformed document the crate's validator
        // itself cannot walk.
        return Err("invalid glTF: the document's references are inconsistent".into());
    }
    match errors.len() {
        0 => Ok(()),
        1 => Err(format!("invalid glTF: {}", errors[0])),
        n => Err(format!("invalid glTF: {} (and {} more)", errors[0], n - 1)),
    }
}

// ---------------------------------------------------------------------------
// Loader
// ---------------------------------------------------------------------------

struct Loader<'a> {
    file: String,
    dir: PathBuf,
    doc: &'a gltf::Document,
    buffers: Vec<Vec<u8>>,
    images: HashMap<usize, Arc<TextureData>>,
    meshes: HashMap<(usize, usize), Arc<MeshData>>,
    materials: HashMap<usize, PhongMaterial>,
    options: GltfLoadOptions,
}

fn quoted(name: Option<&str>) -> String {
    name.map(|n| format!(" \"{n}\"")).unwrap_or_default()
}

fn list(v: &[f32]) -> String {
    let items: Vec<String> = v.iter().map(|x| x.to_string()).collect();
    format!("[{}]", items.join(", "))
}

impl<'a> Loader<'a> {
    fn invalid(&self, at: impl Into<String>, message: impl Into<String>) -> GltfError {
        GltfError::Invalid {
            file: self.file.clone(),
            at: at.into(),
            message: message.into(),
        }
    }

    /// Bytes of a `data:` URI or of a file relative to the glTF file: at
    /// most `limit` bytes; with `whole`, a larger file is an error, without
    /// it only the first `limit` bytes are read (a buffer's `byteLength`).
    fn uri_bytes(
        &self,
        uri: &str,
        at: &str,
        limit: u64,
        whole: bool,
    ) -> Result<Vec<u8>, GltfError> {
        if let Some(rest) = uri.strip_prefix("data:") {
            let Some((header, payload)) = rest.split_once(',') else {
                return Err(self.invalid(at, "data: URI without a ',' before the payload"));
            };
            if !header.ends_with(";base64") {
                return Err(self.invalid(
                    at,
                    format!("data: URI \"data:{header},...\" is not base64-encoded (only ;base64 is supported)"),
                ));
            }
            if payload.len() as u64 / 4 * 3 > MAX_BUFFER_BYTES {
                return Err(self.invalid(
                    at,
                    format!("data: URI larger than {MAX_BUFFER_BYTES} bytes"),
                ));
            }
            return base64::engine::general_purpose::STANDARD
                .decode(payload.trim_end())
                .map_err(|e| self.invalid(at, format!("data: URI is not valid base64: {e}")));
        }
        if uri.contains("://") || uri.starts_with('/') || uri.starts_with('\\') {
            return Err(self.invalid(
                at,
                format!("URI \"{uri}\" is not a relative file path or data: URI"),
            ));
        }
        let uri_error = |source| GltfError::Uri {
            file: self.file.clone(),
            at: at.to_string(),
            source,
        };
        let path =
            phong_core::files::resolve_in_folder(&self.dir, uri, self.options.allow_outside_folder)
                .map_err(uri_error)?;
        if whole {
            phong_core::files::read_regular(&path, limit)
        } else {
            phong_core::files::read_regular_prefix(&path, limit)
        }
        .map_err(uri_error)
    }

    fn load_buffers(&mut self, mut blob: Option<Vec<u8>>) -> Result<(), GltfError> {
        for buffer in self.doc.buffers() {
            let declared = buffer.length();
            let (at, data) = match buffer.source() {
                gltf::buffer::Source::Bin => {
                    let at = format!("buffer {} (GLB BIN chunk)", buffer.index());
                    let Some(bin) = blob.take() else {
                        return Err(self.invalid(
                            at,
                            "refers to the GLB BIN chunk, but the file has none (or it is used twice)",
                        ));
                    };
                    (at, bin)
                }
                gltf::buffer::Source::Uri(uri) => {
                    let shown = if uri.starts_with("data:") {
                        "data:..."
                    } else {
                        uri
                    };
                    let at = format!("buffer {} (uri \"{shown}\")", buffer.index());
                    if declared as u64 > MAX_BUFFER_BYTES {
                        return Err(self.invalid(
                            at,
                            format!("byteLength {declared} is more than {MAX_BUFFER_BYTES}"),
                        ));
                    }
                    let data = self.uri_bytes(uri, &at, declared as u64, false)?;
                    (at, data)
                }
            };
            if data.len() < declared {
                return Err(self.invalid(
                    at,
                    format!(
                        "byteLength is {declared} but only {} bytes were found",
                        data.len()
                    ),
                ));
            }
            let mut data = data;
            data.truncate(declared);
            self.buffers.push(data);
        }
        Ok(())
    }

    /// The bytes of a buffer view, bounds-checked against its buffer.
    fn view_bytes(&self, view: &gltf::buffer::View<'_>, at: &str) -> Result<&[u8], GltfError> {
        let b = view.buffer().index();
        let data = &self.buffers[b];
        let (off, len) = (view.offset(), view.length());
        match off.checked_add(len) {
            Some(end) if end <= data.len() => Ok(&data[off..end]),
            _ => Err(self.invalid(
                at,
                format!(
                    "buffer view {} byte range {off}..{} past buffer {b} of {} bytes",
                    view.index(),
                    off as u128 + len as u128,
                    data.len()
                ),
            )),
        }
    }

    /// Checks that `count` elements of `elem` bytes, `stride` apart, starting
    /// at `offset`, lie inside `bytes` (a buffer view of index `view`).
    #[allow(clippy::too_many_arguments)]
    fn check_range(
        &self,
        bytes: &[u8],
        view: usize,
        offset: usize,
        stride: usize,
        elem: usize,
        count: usize,
        at: &str,
    ) -> Result<(), GltfError> {
        if count == 0 {
            return Ok(());
        }
        let end = stride
            .checked_mul(count - 1)
            .and_then(|x| x.checked_add(offset))
            .and_then(|x| x.checked_add(elem));
        match end {
            Some(end) if end <= bytes.len() => Ok(()),
            _ => Err(self.invalid(
                at,
                format!(
                    "byte range {offset}..{} past buffer view {view} of {} bytes",
                    offset as u128 + stride as u128 * (count as u128 - 1) + elem as u128,
                    bytes.len()
                ),
            )),
        }
    }

    /// Reads an accessor as `count * components` f64 values (normalised
    /// integers mapped to [0, 1] or [-1, 1]), sparse substitution applied.
    fn read_accessor(
        &self,
        acc: &gltf::Accessor<'_>,
        at: &str,
    ) -> Result<(Vec<f64>, usize), GltfError> {
        let count = acc.count();
        let comps = acc.dimensions().multiplicity();
        let ty = acc.data_type();
        let csize = ty.size();
        let elem = comps * csize;
        let normalized = acc.normalized();
        if count > MAX_ACCESSOR_COUNT {
            return Err(self.invalid(
                at,
                format!("count {count} exceeds the limit of {MAX_ACCESSOR_COUNT}"),
            ));
        }
        if matches!(
            acc.dimensions(),
            Dimensions::Mat2 | Dimensions::Mat3 | Dimensions::Mat4
        ) {
            return Err(self.invalid(at, "matrix accessors are not supported here"));
        }
        let mut out = vec![0.0f64; count * comps];
        if let Some(view) = acc.view() {
            let bytes = self.view_bytes(&view, at)?;
            let stride = view.stride().unwrap_or(elem);
            if stride < elem {
                return Err(self.invalid(
                    at,
                    format!(
                        "buffer view {} byteStride {stride} is smaller than the element size {elem}",
                        view.index()
                    ),
                ));
            }
            let offset = acc.offset();
            self.check_range(bytes, view.index(), offset, stride, elem, count, at)?;
            for i in 0..count {
                let base = offset + i * stride;
                for c in 0..comps {
                    let s = base + c * csize;
                    out[i * comps + c] = component(&bytes[s..s + csize], ty, normalized);
                }
            }
        }
        if let Some(sparse) = acc.sparse() {
            let n = sparse.count();
            if n > count {
                return Err(self.invalid(
                    at,
                    format!("sparse count {n} exceeds the accessor count {count}"),
                ));
            }
            let idx = sparse.indices();
            let ity = match idx.index_type() {
                gltf::accessor::sparse::IndexType::U8 => DataType::U8,
                gltf::accessor::sparse::IndexType::U16 => DataType::U16,
                gltf::accessor::sparse::IndexType::U32 => DataType::U32,
            };
            let iview = idx.view();
            let ibytes = self.view_bytes(&iview, at)?;
            let isize = ity.size();
            let sat = format!("{at}, sparse indices");
            self.check_range(ibytes, iview.index(), idx.offset(), isize, isize, n, &sat)?;
            let vals = sparse.values();
            let vview = vals.view();
            let vbytes = self.view_bytes(&vview, at)?;
            let vat = format!("{at}, sparse values");
            self.check_range(vbytes, vview.index(), vals.offset(), elem, elem, n, &vat)?;
            for k in 0..n {
                let s = idx.offset() + k * isize;
                let target = component(&ibytes[s..s + isize], ity, false) as usize;
                if target >= count {
                    return Err(self.invalid(
                        sat,
                        format!("sparse index {target} at {k} is past the accessor count {count}"),
                    ));
                }
                for c in 0..comps {
                    let s = vals.offset() + k * elem + c * csize;
                    out[target * comps + c] = component(&vbytes[s..s + csize], ty, normalized);
                }
            }
        }
        Ok((out, comps))
    }

    /// Reads a vertex attribute of `N` components, checking the allowed
    /// component types (`(type, normalized)`).
    fn attribute<const N: usize>(
        &self,
        acc: &gltf::Accessor<'_>,
        at: &str,
        allowed: &[(DataType, bool)],
    ) -> Result<Vec<[f32; N]>, GltfError> {
        let ty = (acc.data_type(), acc.normalized());
        if !allowed.contains(&ty) {
            let names: Vec<String> = allowed.iter().map(|&t| type_name(t)).collect();
            return Err(self.invalid(
                at,
                format!(
                    "component type {} is not allowed (allowed: {})",
                    type_name(ty),
                    names.join(", ")
                ),
            ));
        }
        let (values, comps) = self.read_accessor(acc, at)?;
        if comps != N {
            return Err(self.invalid(
                at,
                format!("has {comps} components per element, expected {N}"),
            ));
        }
        Ok(values
            .chunks_exact(N)
            .map(|c| std::array::from_fn(|k| c[k] as f32))
            .collect())
    }

    fn accessor_at(acc: &gltf::Accessor<'_>, prim_at: &str, semantic: &str) -> String {
        format!("accessor {} ({prim_at}, {semantic})", acc.index())
    }

    /// Builds (or reuses) the triangle mesh of one primitive.
    fn primitive_mesh(
        &mut self,
        m: &gltf::Mesh<'_>,
        p: &gltf::Primitive<'_>,
    ) -> Result<Option<Arc<MeshData>>, GltfError> {
        if let Some(done) = self.meshes.get(&(m.index(), p.index())) {
            return Ok(Some(done.clone()));
        }
        let prim_at = format!(
            "mesh {}{}, primitive {}",
            m.index(),
            quoted(m.name()),
            p.index()
        );
        use gltf::mesh::Mode;
        let mode = p.mode();
        if matches!(
            mode,
            Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip
        ) {
            return Err(self.invalid(
                prim_at,
                format!("primitive mode {mode:?} is not supported (only triangles, triangle strips and triangle fans)"),
            ));
        }
        let f32_only = [(DataType::F32, false)];
        let uv_types = [
            (DataType::F32, false),
            (DataType::U8, true),
            (DataType::U16, true),
        ];
        let Some(pos) = p.get(&gltf::Semantic::Positions) else {
            log::warn!(
                "{}: {prim_at}: no POSITION attribute; primitive skipped (as the glTF spec recommends)",
                self.file
            );
            return Ok(None);
        };
        let positions: Vec<[f32; 3]> = self.attribute(
            &pos,
            &Self::accessor_at(&pos, &prim_at, "POSITION"),
            &f32_only,
        )?;
        let n = positions.len();
        let check_count = |acc: &gltf::Accessor<'_>, name: &str| {
            if acc.count() != n {
                Err(self.invalid(
                    Self::accessor_at(acc, &prim_at, name),
                    format!("count {} differs from the POSITION count {n}", acc.count()),
                ))
            } else {
                Ok(())
            }
        };
        let normals = match p.get(&gltf::Semantic::Normals) {
            Some(a) => {
                check_count(&a, "NORMAL")?;
                let v: Vec<[f32; 3]> =
                    self.attribute(&a, &Self::accessor_at(&a, &prim_at, "NORMAL"), &f32_only)?;
                Some(
                    v.into_iter()
                        .map(|x| Vec3::from(x).normalize_or_zero().to_array())
                        .collect::<Vec<_>>(),
                )
            }
            None => None,
        };
        let uv = |set: u32| -> Result<Option<Vec<[f32; 2]>>, GltfError> {
            match p.get(&gltf::Semantic::TexCoords(set)) {
                Some(a) => {
                    let name = format!("TEXCOORD_{set}");
                    check_count(&a, &name)?;
                    Ok(Some(self.attribute(
                        &a,
                        &Self::accessor_at(&a, &prim_at, &name),
                        &uv_types,
                    )?))
                }
                None => Ok(None),
            }
        };
        let uv0 = uv(0)?;
        let uv1 = uv(1)?;
        let colors = match p.get(&gltf::Semantic::Colors(0)) {
            Some(a) => {
                check_count(&a, "COLOR_0")?;
                let at = Self::accessor_at(&a, &prim_at, "COLOR_0");
                match a.dimensions() {
                    Dimensions::Vec3 => Some(
                        self.attribute::<3>(&a, &at, &uv_types)?
                            .into_iter()
                            .map(|c| [c[0], c[1], c[2], 1.0])
                            .collect(),
                    ),
                    Dimensions::Vec4 => Some(self.attribute::<4>(&a, &at, &uv_types)?),
                    d => {
                        return Err(self.invalid(at, format!("type {d:?} is not VEC3 or VEC4")));
                    }
                }
            }
            None => None,
        };
        let order: Vec<u32> = match p.indices() {
            Some(a) => {
                let at = Self::accessor_at(&a, &prim_at, "indices");
                let ty = (a.data_type(), a.normalized());
                if !matches!(ty.0, DataType::U8 | DataType::U16 | DataType::U32)
                    || ty.1
                    || a.dimensions() != Dimensions::Scalar
                {
                    return Err(self.invalid(
                        at,
                        format!(
                            "indices must be unnormalized SCALAR u8, u16 or u32, not {:?} {}",
                            a.dimensions(),
                            type_name(ty)
                        ),
                    ));
                }
                let (v, _) = self.read_accessor(&a, &at)?;
                let mut out = Vec::with_capacity(v.len());
                for (k, &i) in v.iter().enumerate() {
                    if i as usize >= n {
                        return Err(self.invalid(
                            at,
                            format!("index {i} at position {k} is past the vertex count {n}"),
                        ));
                    }
                    out.push(i as u32);
                }
                out
            }
            None => {
                if n > u32::MAX as usize {
                    return Err(self.invalid(prim_at, "too many vertices"));
                }
                (0..n as u32).collect()
            }
        };
        let indices = match mode {
            Mode::TriangleStrip => strip_to_list(&order),
            Mode::TriangleFan => fan_to_list(&order),
            _ => order,
        };
        let has_normals = normals.is_some();
        // TEXCOORD_1 is offered as the lightmap layout; the baker checks it
        // (inside [0, 1], no overlaps, gutters) and generates charts when it
        // is not one.
        let lightmap_uv = uv1.as_ref().map(|_| LightmapUv::Uv1);
        let mut data = MeshData {
            positions,
            normals: normals.unwrap_or_else(|| vec![[0.0; 3]; n]),
            uv0: uv0.unwrap_or_else(|| vec![[0.0; 2]; n]),
            uv1,
            lightmap_uv,
            colors,
            indices,
        };
        let mesh_err = |source| GltfError::Mesh {
            file: self.file.clone(),
            at: prim_at.clone(),
            source,
        };
        data.validate().map_err(mesh_err)?;
        if !has_normals {
            data = mesh::with_face_normals(&data);
        }
        let data = Arc::new(data);
        self.meshes.insert((m.index(), p.index()), data.clone());
        Ok(Some(data))
    }

    /// The decoded pixels of an image (cached).
    fn image(&mut self, image: &gltf::Image<'_>) -> Result<Arc<TextureData>, GltfError> {
        if let Some(done) = self.images.get(&image.index()) {
            return Ok(done.clone());
        }
        // `Image::source` unwraps these; check them first (found by fuzzing).
        let json = &self.doc.as_json().images[image.index()];
        let at = format!("image {}{}", image.index(), quoted(image.name()));
        match (&json.buffer_view, &json.uri) {
            (Some(view), _) => {
                if json.mime_type.is_none() {
                    return Err(self.invalid(at, "has a bufferView but no mimeType"));
                }
                if view.value() >= self.doc.views().len() {
                    return Err(
                        self.invalid(at, format!("bufferView {} does not exist", view.value()))
                    );
                }
            }
            (None, None) => return Err(self.invalid(at, "has neither a uri nor a bufferView")),
            (None, Some(_)) => {}
        }
        let (at, label, bytes) = match image.source() {
            gltf::image::Source::View { view, .. } => {
                let at = format!(
                    "image {}{} (buffer view {})",
                    image.index(),
                    quoted(image.name()),
                    view.index()
                );
                let bytes = self.view_bytes(&view, &at)?.to_vec();
                (at, format!("{}#image{}", self.file, image.index()), bytes)
            }
            gltf::image::Source::Uri { uri, .. } => {
                let data = uri.starts_with("data:");
                let shown = if data { "data:..." } else { uri };
                let at = format!(
                    "image {}{} (uri \"{shown}\")",
                    image.index(),
                    quoted(image.name())
                );
                let bytes = self.uri_bytes(uri, &at, MAX_IMAGE_FILE_BYTES, true)?;
                let label = if data {
                    format!("{}#image{}", self.file, image.index())
                } else {
                    self.dir
                        .join(phong_core::files::percent_decode(uri))
                        .display()
                        .to_string()
                };
                (at, label, bytes)
            }
        };
        let tex = texture::decode_texture(&bytes, &label).map_err(|e| GltfError::Texture {
            file: self.file.clone(),
            at,
            source: Box::new(e),
        })?;
        let tex = Arc::new(tex);
        self.images.insert(image.index(), tex.clone());
        Ok(tex)
    }

    /// A texture slot: image, UV set and KHR_texture_transform.
    fn texture_ref(
        &mut self,
        info: &gltf::texture::Info<'_>,
        srgb: bool,
        at: &str,
    ) -> Result<TextureRef, GltfError> {
        self.texture_ref_parts(
            info.texture(),
            info.tex_coord(),
            info.texture_transform(),
            srgb,
            at,
        )
    }

    fn texture_ref_parts(
        &mut self,
        tex: gltf::texture::Texture<'_>,
        tex_coord: u32,
        texture_transform: Option<gltf::texture::TextureTransform<'_>>,
        srgb: bool,
        at: &str,
    ) -> Result<TextureRef, GltfError> {
        let at = format!("{at} (texture {})", tex.index());
        let mut transform = UvTransform::default();
        let mut set = tex_coord;
        if let Some(t) = texture_transform {
            let (o, r, s) = (t.offset(), t.rotation(), t.scale());
            if !o.iter().chain(&s).chain([&r]).all(|x| x.is_finite()) {
                return Err(self.invalid(
                    format!("{at}.extensions.KHR_texture_transform"),
                    "offset, rotation and scale must be finite",
                ));
            }
            transform = UvTransform {
                offset: Vec2::from(o),
                rotation: r,
                scale: Vec2::from(s),
            };
            if let Some(tc) = t.tex_coord() {
                set = tc;
            }
        }
        if set > 1 {
            return Err(self.invalid(
                at,
                format!("texCoord {set} is not supported (only TEXCOORD_0 and TEXCOORD_1)"),
            ));
        }
        let sampler = sampler_settings(&tex.sampler());
        let data = self.image(&tex.source())?;
        Ok(TextureRef {
            data,
            uv_set: set as u8,
            transform,
            srgb,
            sampler,
        })
    }

    fn colour3(&self, at: &str, v: [f32; 3]) -> Result<Vec3, GltfError> {
        if v.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return Err(self.invalid(at, format!("{} must be finite and >= 0", list(&v))));
        }
        Ok(Vec3::from(v))
    }

    fn unit(&self, at: &str, v: f32) -> Result<f32, GltfError> {
        if !(0.0..=1.0).contains(&v) {
            return Err(self.invalid(at, format!("{v} must be in [0, 1]")));
        }
        Ok(v)
    }

    /// Maps a glTF material onto Phong (the table in `docs/gltf.md`).
    fn material(&mut self, mat: &gltf::Material<'_>) -> Result<PhongMaterial, GltfError> {
        let Some(index) = mat.index() else {
            return Ok(PhongMaterial::default());
        };
        if let Some(done) = self.materials.get(&index) {
            return Ok(done.clone());
        }
        let at = format!("material {index}{}", quoted(mat.name()));
        let mut out = PhongMaterial::default();
        let emissive = self.colour3(&format!("{at}.emissiveFactor"), mat.emissive_factor())?;
        let strength = match mat.emissive_strength() {
            Some(s) if !s.is_finite() || s < 0.0 => {
                return Err(self.invalid(
                    format!("{at}.extensions.KHR_materials_emissive_strength.emissiveStrength"),
                    format!("{s} must be finite and >= 0"),
                ));
            }
            Some(s) => s,
            None => 1.0,
        };
        out.emission = emissive * strength;
        if let Some(info) = mat.emissive_texture() {
            out.emission_map =
                Some(self.texture_ref(&info, true, &format!("{at}.emissiveTexture"))?);
        }
        out.alpha_mode = match mat.alpha_mode() {
            gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
            gltf::material::AlphaMode::Mask => AlphaMode::Mask {
                cutoff: self.unit(
                    &format!("{at}.alphaCutoff"),
                    mat.alpha_cutoff().unwrap_or(0.5),
                )?,
            },
            gltf::material::AlphaMode::Blend => AlphaMode::Blend,
        };
        out.two_sided = mat.double_sided();
        if let Some(sg) = mat.pbr_specular_glossiness() {
            let sat = format!("{at}.extensions.KHR_materials_pbrSpecularGlossiness");
            let d = sg.diffuse_factor();
            let rgb = self.colour3(&format!("{sat}.diffuseFactor"), [d[0], d[1], d[2]])?;
            out.alpha = self.unit(&format!("{sat}.diffuseFactor[3]"), d[3])?;
            out.diffuse = rgb;
            out.ambient = rgb;
            out.specular = self.colour3(&format!("{sat}.specularFactor"), sg.specular_factor())?;
            let g = self.unit(&format!("{sat}.glossinessFactor"), sg.glossiness_factor())?;
            out.shininess = roughness_to_shininess(1.0 - g);
            if let Some(info) = sg.diffuse_texture() {
                out.diffuse_map =
                    Some(self.texture_ref(&info, true, &format!("{sat}.diffuseTexture"))?);
            }
            if let Some(info) = sg.specular_glossiness_texture() {
                out.specular_map = Some(self.texture_ref(
                    &info,
                    true,
                    &format!("{sat}.specularGlossinessTexture"),
                )?);
                out.gloss_from_specular_alpha = true;
            }
        } else {
            let pbr = mat.pbr_metallic_roughness();
            let pat = format!("{at}.pbrMetallicRoughness");
            let b = pbr.base_color_factor();
            let base = self.colour3(&format!("{pat}.baseColorFactor"), [b[0], b[1], b[2]])?;
            out.alpha = self.unit(&format!("{pat}.baseColorFactor[3]"), b[3])?;
            let metallic = self.unit(&format!("{pat}.metallicFactor"), pbr.metallic_factor())?;
            let roughness = self.unit(&format!("{pat}.roughnessFactor"), pbr.roughness_factor())?;
            if let Some(info) = pbr.base_color_texture() {
                out.diffuse_map =
                    Some(self.texture_ref(&info, true, &format!("{pat}.baseColorTexture"))?);
            }
            // The dielectric specular colour: 0.04, or KHR_materials_specular.
            let mut dielectric = Vec3::splat(0.04);
            let mut spec_maps = false;
            if let Some(s) = mat.specular() {
                let sat = format!("{at}.extensions.KHR_materials_specular");
                let f = s.specular_factor();
                if !f.is_finite() || f < 0.0 {
                    return Err(self.invalid(
                        format!("{sat}.specularFactor"),
                        format!("{f} must be finite and >= 0"),
                    ));
                }
                let c = self.colour3(
                    &format!("{sat}.specularColorFactor"),
                    s.specular_color_factor(),
                )?;
                dielectric = c * f;
                let colour_tex = match s.specular_color_texture() {
                    Some(info) => Some(self.texture_ref(
                        &info,
                        true,
                        &format!("{sat}.specularColorTexture"),
                    )?),
                    None => None,
                };
                let weight_tex = match s.specular_texture() {
                    Some(info) => {
                        Some(self.texture_ref(&info, false, &format!("{sat}.specularTexture"))?)
                    }
                    None => None,
                };
                out.specular_map = combine_specular_maps(colour_tex, weight_tex, &self.file, &sat);
                spec_maps = out.specular_map.is_some();
            }
            out.diffuse = base * (1.0 - metallic);
            out.specular = dielectric.lerp(base, metallic);
            out.shininess = roughness_to_shininess(roughness);
            // Metals keep their base colour under ambient light (the
            // diffuse colour of a metal is 0; docs/gltf.md).
            out.ambient = base;
            let mut mr = match pbr.metallic_roughness_texture() {
                Some(info) => Some(self.texture_ref(
                    &info,
                    false,
                    &format!("{pat}.metallicRoughnessTexture"),
                )?),
                None => None,
            };
            if spec_maps && mr.is_some() {
                log::warn!(
                    "{}: {pat}.metallicRoughnessTexture: ignored (KHR_materials_specular textures take the specular map)",
                    self.file
                );
                mr = None;
            }
            let occlusion = match mat.occlusion_texture() {
                Some(o) => {
                    let strength =
                        self.unit(&format!("{at}.occlusionTexture.strength"), o.strength())?;
                    let t = self.texture_ref_parts(
                        o.texture(),
                        o.tex_coord(),
                        None,
                        false,
                        &format!("{at}.occlusionTexture"),
                    )?;
                    Some((t, strength))
                }
                None => None,
            };
            // (Unlit materials show the base colour as is: nothing to bake.)
            if !spec_maps && !mat.unlit() && (mr.is_some() || occlusion.is_some()) {
                let inputs = MetalRoughInputs {
                    base_texture: out.diffuse_map.as_ref(),
                    base,
                    dielectric,
                    metallic,
                    roughness,
                    metallic_roughness: mr.as_ref(),
                    occlusion: occlusion.as_ref().map(|(t, s)| (t, *s)),
                };
                match bake_metal_rough(&inputs) {
                    Ok(maps) => {
                        out.diffuse_map = Some(maps.diffuse);
                        out.specular_map = Some(maps.specular);
                        out.ambient_map = Some(maps.ambient);
                        out.gloss_from_specular_alpha = true;
                        out.shininess = maps.n_max;
                        out.diffuse = Vec3::ONE;
                        out.specular = Vec3::ONE;
                        out.ambient = Vec3::ONE;
                    }
                    Err(why) => {
                        log::warn!(
                            "{}: {pat}: {why}; metallic and roughness use the texture's mean, occlusion is ignored",
                            self.file
                        );
                        if let Some(mr) = &mr {
                            let (map, n_max, mean_metallic) =
                                bake_metallic_roughness(mr, base, dielectric, metallic, roughness);
                            out.specular = Vec3::ONE;
                            out.shininess = n_max;
                            out.gloss_from_specular_alpha = true;
                            out.specular_map = Some(map);
                            out.diffuse = base * (1.0 - mean_metallic);
                        }
                    }
                }
            }
        }
        if mat.unlit() {
            // KHR_materials_unlit: the base colour shown as is. A Phong
            // material that is all emission (base colour factor x texture);
            // the base colour texture stays the diffuse map only for its
            // alpha (diffuse, ambient and specular are 0, so no light
            // changes the surface).
            let b = mat.pbr_metallic_roughness().base_color_factor();
            out.emission = Vec3::new(b[0], b[1], b[2]);
            out.emission_map = out.diffuse_map.clone();
            out.ambient = Vec3::ZERO;
            out.diffuse = Vec3::ZERO;
            out.specular = Vec3::ZERO;
            out.specular_map = None;
            out.gloss_from_specular_alpha = false;
        }
        self.material_extras(mat, &at, &mut out)?;
        self.materials.insert(index, out.clone());
        Ok(out)
    }

    /// Applies `extras.phong` of a material.
    fn material_extras(
        &self,
        mat: &gltf::Material<'_>,
        at: &str,
        out: &mut PhongMaterial,
    ) -> Result<(), GltfError> {
        let Some(phong) = self.phong_extras(mat.extras(), at)? else {
            return Ok(());
        };
        let x = Extras {
            loader: self,
            at: format!("{at}.extras.phong"),
            map: &phong,
        };
        x.only(&[
            "ambient",
            "diffuse",
            "specular",
            "shininess",
            "emission",
            "alpha",
        ])?;
        if let Some(c) = x.colour("ambient")? {
            out.ambient = c;
        }
        if let Some(c) = x.colour("diffuse")? {
            out.diffuse = c;
        }
        if let Some(c) = x.colour("specular")? {
            out.specular = c;
        }
        if let Some(c) = x.colour("emission")? {
            out.emission = c;
        }
        if let Some(n) = x.number("shininess")? {
            if n < 0.0 {
                return Err(x.err("shininess", n, "shininess must be >= 0"));
            }
            out.shininess = n;
        }
        if let Some(a) = x.number("alpha")? {
            if !(0.0..=1.0).contains(&a) {
                return Err(x.err("alpha", a, "must be in [0, 1]"));
            }
            out.alpha = a;
        }
        Ok(())
    }

    /// The `phong` object of an `extras` value, if present.
    fn phong_extras(
        &self,
        extras: &gltf::json::Extras,
        at: &str,
    ) -> Result<Option<serde_json::Map<String, Value>>, GltfError> {
        let Some(raw) = extras else {
            return Ok(None);
        };
        let v: Value = serde_json::from_str(raw.get())
            .map_err(|e| self.invalid(format!("{at}.extras"), format!("invalid JSON: {e}")))?;
        match v.get("phong") {
            None => Ok(None),
            Some(Value::Object(m)) => Ok(Some(m.clone())),
            Some(other) => Err(self.invalid(
                format!("{at}.extras.phong"),
                format!("must be an object, not {other}"),
            )),
        }
    }

    fn camera(&self, cam: &gltf::Camera<'_>, node_at: &str) -> Result<Camera, GltfError> {
        let at = format!("{node_at}: camera {}{}", cam.index(), quoted(cam.name()));
        let projection = match cam.projection() {
            gltf::camera::Projection::Perspective(p) => {
                let (fov, near) = (p.yfov() as f64, p.znear() as f64);
                if !(fov > 0.0 && fov < std::f64::consts::PI) {
                    return Err(
                        self.invalid(at, format!("perspective.yfov = {fov}: must be in (0, pi)"))
                    );
                }
                if !(near.is_finite() && near > 0.0) {
                    return Err(
                        self.invalid(at, format!("perspective.znear = {near}: must be > 0"))
                    );
                }
                let far = match p.zfar() {
                    Some(f) => f as f64,
                    None => near * INFINITE_FAR_FACTOR,
                };
                if !(far.is_finite() && far > near) {
                    return Err(self.invalid(
                        at,
                        format!("perspective.zfar = {far}: must be > znear ({near})"),
                    ));
                }
                Projection::Perspective {
                    fov_y: fov,
                    near,
                    far,
                }
            }
            gltf::camera::Projection::Orthographic(o) => {
                let (ymag, near, far) = (o.ymag() as f64, o.znear() as f64, o.zfar() as f64);
                if !(ymag.is_finite() && ymag > 0.0) {
                    return Err(
                        self.invalid(at, format!("orthographic.ymag = {ymag}: must be > 0"))
                    );
                }
                if !(near.is_finite() && near >= 0.0) {
                    return Err(
                        self.invalid(at, format!("orthographic.znear = {near}: must be >= 0"))
                    );
                }
                if !(far.is_finite() && far > near) {
                    return Err(self.invalid(
                        at,
                        format!("orthographic.zfar = {far}: must be > znear ({near})"),
                    ));
                }
                Projection::Orthographic {
                    height: 2.0 * ymag,
                    near,
                    far,
                }
            }
        };
        Ok(Camera {
            projection,
            active: false,
        })
    }

    fn light(
        &self,
        l: &gltf::khr_lights_punctual::Light<'_>,
        node_at: &str,
    ) -> Result<GltfLight, GltfError> {
        let at = format!(
            "{node_at}: KHR_lights_punctual light {}{}",
            l.index(),
            quoted(l.name())
        );
        let color = self.colour3(&format!("{at}.color"), l.color())?;
        let intensity = l.intensity();
        if !intensity.is_finite() || intensity < 0.0 {
            return Err(self.invalid(
                format!("{at}.intensity"),
                format!("{intensity} must be finite and >= 0"),
            ));
        }
        use gltf::khr_lights_punctual::Kind;
        let kind = match l.kind() {
            Kind::Directional => LightKind::Directional {
                direction: Vec3::NEG_Z,
            },
            Kind::Point => LightKind::Point,
            Kind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => {
                let (inner, outer) = (inner_cone_angle, outer_cone_angle);
                LightKind::Spot {
                    direction: Vec3::NEG_Z,
                    cone: SpotCone::Smooth { inner, outer },
                }
            }
        };
        let directional = matches!(kind, LightKind::Directional { .. });
        let range = match l.range() {
            Some(r) if !directional => Some(LightRange {
                radius: r,
                window: RangeWindow::Smooth,
            }),
            _ => None,
        };
        let phong = color * intensity * PHONG_PER_LUX;
        let mut light = Light {
            kind,
            ambient: Vec3::ZERO,
            diffuse: phong,
            specular: phong,
            attenuation: if directional {
                Attenuation::NONE
            } else {
                Attenuation::INVERSE_SQUARE
            },
            range,
            enabled: true,
            mobility: Mobility::Dynamic,
        };
        let extras = self.phong_extras(l.extras(), &at)?;
        if let Some(m) = &extras {
            let x = Extras {
                loader: self,
                at: format!("{at}.extras.phong"),
                map: m,
            };
            x.apply_light(&mut light)?;
        }
        // The component's rules (`phong_core::validate`), named as this file
        // names the field: the Phong extras' key where the extras set it,
        // else the KHR_lights_punctual property.
        if let Err(e) = phong_core::validate::light(&light) {
            let set = |key: &str| extras.as_ref().is_some_and(|m| m.contains_key(key));
            let field = match e.field {
                "kind.cone.cutoff" => "extras.phong.cutoff_deg",
                "kind.cone.exponent" => "extras.phong.exponent",
                "kind.cone.inner" => "spot.innerConeAngle",
                "kind.cone.outer" => "spot.outerConeAngle",
                "attenuation" | "attenuation.constant" => "extras.phong.kc",
                "attenuation.linear" => "extras.phong.kl",
                "attenuation.quadratic" => "extras.phong.kq",
                "range.radius" if set("range") => "extras.phong.range",
                "ambient" => "extras.phong.ambient",
                "diffuse" if set("diffuse") => "extras.phong.diffuse",
                "specular" if set("specular") => "extras.phong.specular",
                "diffuse" | "specular" => "color",
                f => f,
            };
            return Err(self.invalid(format!("{at}.{field}"), format!("{} {}", e.value, e.reason)));
        }
        let from_extras = extras.is_some();
        Ok(GltfLight {
            gltf_index: l.index(),
            color,
            intensity,
            light,
            from_extras,
        })
    }

    /// The nodes of the chosen scene in pre-order, with hierarchy checks.
    fn nodes(&mut self) -> Result<Vec<GltfNode>, GltfError> {
        let doc = self.doc;
        let count = doc.nodes().len();
        // Parents: each node may have at most one.
        let mut parent: Vec<Option<usize>> = vec![None; count];
        for node in doc.nodes() {
            for child in node.children() {
                let c = child.index();
                if c == node.index() {
                    return Err(self.invalid(
                        format!("node {c}{}", quoted(child.name())),
                        "is its own child (cyclic node hierarchy)",
                    ));
                }
                if let Some(p) = parent[c] {
                    return Err(self.invalid(
                        format!("node {c}{}", quoted(child.name())),
                        format!("has two parents (node {p} and node {}); glTF node hierarchies must be trees", node.index()),
                    ));
                }
                parent[c] = Some(node.index());
            }
        }
        // Cycles: walk up from every node; a walk that meets itself is a cycle.
        let mut state = vec![0u8; count]; // 0 unknown, 1 on the current walk, 2 done
        for start in 0..count {
            let mut path = Vec::new();
            let mut at = Some(start);
            while let Some(i) = at {
                match state[i] {
                    2 => break,
                    1 => {
                        return Err(self.invalid(
                            format!("node {i}"),
                            "is its own ancestor (cyclic node hierarchy)",
                        ));
                    }
                    _ => {
                        state[i] = 1;
                        path.push(i);
                        at = parent[i];
                    }
                }
            }
            for i in path {
                state[i] = 2;
            }
        }
        let roots: Vec<usize> = match doc.default_scene().or_else(|| doc.scenes().next()) {
            Some(scene) => {
                let mut r = Vec::new();
                // Listed already (a bitmap, not a search: scenes list
                // 100,000 roots).
                let mut listed = vec![false; count];
                for n in scene.nodes() {
                    if let Some(p) = parent[n.index()] {
                        return Err(self.invalid(
                            format!("scene {}{}", scene.index(), quoted(scene.name())),
                            format!(
                                "lists node {} as a root, but it is a child of node {p}",
                                n.index()
                            ),
                        ));
                    }
                    if std::mem::replace(&mut listed[n.index()], true) {
                        return Err(self.invalid(
                            format!("scene {}{}", scene.index(), quoted(scene.name())),
                            format!("lists node {} twice", n.index()),
                        ));
                    }
                    r.push(n.index());
                }
                r
            }
            None => (0..count).filter(|&i| parent[i].is_none()).collect(),
        };
        let all: Vec<gltf::Node<'_>> = doc.nodes().collect();
        let mut out: Vec<GltfNode> = Vec::with_capacity(count);
        // Depth-first pre-order: (node, parent slot, depth).
        let mut stack: Vec<(usize, Option<usize>, usize)> =
            roots.iter().rev().map(|&r| (r, None, 0)).collect();
        let mut active_camera = false;
        while let Some((i, parent_slot, depth)) = stack.pop() {
            let node = &all[i];
            let at = format!("node {i}{}", quoted(node.name()));
            if depth >= MAX_HIERARCHY_DEPTH {
                return Err(self.invalid(
                    at,
                    format!("node hierarchy deeper than {MAX_HIERARCHY_DEPTH} levels"),
                ));
            }
            let (transform, bake) = self.node_transform(node, &at)?;
            if bake.is_some()
                && (node.children().len() > 0 || node.camera().is_some() || node.light().is_some())
            {
                return Err(self.invalid(
                    at,
                    "matrix is not decomposable into translation, rotation and scale (shear or zero scale); \
                     it can only be baked into the mesh of a node without children, camera or light",
                ));
            }
            let parent_world = parent_slot.map_or(DAffine3::IDENTITY, |p| out[p].world_from_local);
            let world_from_local = parent_world * transform.to_affine();
            let mut primitives =
                Vec::with_capacity(node.mesh().map_or(0, |m| m.primitives().len()));
            if let Some(m) = node.mesh() {
                for p in m.primitives() {
                    let Some(data) = self.primitive_mesh(&m, &p)? else {
                        continue;
                    };
                    let prim_at = format!(
                        "{at}: mesh {}{}, primitive {}",
                        m.index(),
                        quoted(m.name()),
                        p.index()
                    );
                    let data = match &bake {
                        Some(linear) => Arc::new(bake_linear(&data, linear).map_err(|source| {
                            GltfError::Mesh {
                                file: self.file.clone(),
                                at: prim_at.clone(),
                                source,
                            }
                        })?),
                        None => data,
                    };
                    let material = self.material(&p.material())?;
                    let uses_uv1 = [
                        &material.diffuse_map,
                        &material.specular_map,
                        &material.emission_map,
                    ]
                    .iter()
                    .any(|t| t.as_ref().is_some_and(|t| t.uv_set == 1));
                    let data = if uses_uv1 && data.uv1.is_none() {
                        log::warn!(
                            "{}: {prim_at}: material reads TEXCOORD_1, which the primitive lacks; using TEXCOORD_0",
                            self.file
                        );
                        let mut d = (*data).clone();
                        d.uv1 = Some(d.uv0.clone());
                        Arc::new(d)
                    } else {
                        data
                    };
                    primitives.push(GltfPrimitive {
                        name: format!(
                            "{}/primitive {}",
                            m.name()
                                .map_or_else(|| format!("mesh {}", m.index()), str::to_string),
                            p.index()
                        ),
                        mesh: Mesh(data),
                        material,
                        material_index: p.material().index(),
                        material_name: p.material().name().map(str::to_string),
                    });
                }
            }
            let camera = match node.camera() {
                Some(c) => {
                    let mut camera = self.camera(&c, &at)?;
                    camera.active = !active_camera;
                    active_camera = true;
                    Some(GltfCamera {
                        gltf_index: c.index(),
                        camera,
                    })
                }
                None => None,
            };
            let light = match node.light() {
                Some(l) => Some(self.light(&l, &at)?),
                None => None,
            };
            let slot = out.len();
            out.push(GltfNode {
                gltf_index: i,
                name: node
                    .name()
                    .map_or_else(|| format!("node {i}"), str::to_string),
                parent: parent_slot,
                transform,
                world_from_local,
                primitives,
                camera,
                light,
            });
            let children: Vec<usize> = node.children().map(|c| c.index()).collect();
            for &c in children.iter().rev() {
                stack.push((c, Some(slot), depth + 1));
            }
        }
        Ok(out)
    }

    /// The node's local transform; `Some(linear)` when a matrix could not be
    /// decomposed and its linear part must be baked into the mesh.
    fn node_transform(
        &self,
        node: &gltf::Node<'_>,
        at: &str,
    ) -> Result<(Transform, Option<DMat3>), GltfError> {
        match node.transform() {
            gltf::scene::Transform::Decomposed {
                translation,
                rotation,
                scale,
            } => {
                if !translation
                    .iter()
                    .chain(&rotation)
                    .chain(&scale)
                    .all(|x| x.is_finite())
                {
                    return Err(self.invalid(at, "translation, rotation and scale must be finite"));
                }
                let q = DQuat::from_array(rotation.map(f64::from));
                if q.length() < 1e-6 {
                    return Err(self.invalid(
                        at,
                        format!("rotation {} is not a unit quaternion", list(&rotation)),
                    ));
                }
                Ok((
                    Transform {
                        translation: DVec3::from(translation.map(f64::from)),
                        rotation: q.normalize(),
                        scale: DVec3::from(scale.map(f64::from)),
                    },
                    None,
                ))
            }
            gltf::scene::Transform::Matrix { matrix } => {
                let m: Vec<f64> = matrix.iter().flatten().map(|&x| x as f64).collect();
                if m.iter().any(|x| !x.is_finite()) {
                    return Err(self.invalid(at, "matrix must be finite"));
                }
                if m[3] != 0.0 || m[7] != 0.0 || m[11] != 0.0 || m[15] != 1.0 {
                    return Err(self.invalid(
                        at,
                        "matrix is not affine (its bottom row must be 0, 0, 0, 1)",
                    ));
                }
                let linear = DMat3::from_cols(
                    DVec3::new(m[0], m[1], m[2]),
                    DVec3::new(m[4], m[5], m[6]),
                    DVec3::new(m[8], m[9], m[10]),
                );
                let translation = DVec3::new(m[12], m[13], m[14]);
                match decompose(&linear) {
                    Some((rotation, scale)) => Ok((
                        Transform {
                            translation,
                            rotation,
                            scale,
                        },
                        None,
                    )),
                    None => Ok((Transform::from_translation(translation), Some(linear))),
                }
            }
        }
    }
}

/// `linear = R * diag(scale)`, with R a rotation; None when the columns are
/// not orthogonal (shear) or one is (nearly) zero. A negative determinant
/// becomes a negative z scale.
pub fn decompose(linear: &DMat3) -> Option<(DQuat, DVec3)> {
    let cols = [linear.x_axis, linear.y_axis, linear.z_axis];
    let mut s = cols.map(|c| c.length());
    let max = s.iter().cloned().fold(0.0, f64::max);
    if max.is_nan() || max <= 0.0 || s.iter().any(|&x| x <= 1e-9 * max) {
        return None;
    }
    if linear.determinant() < 0.0 {
        s[2] = -s[2];
    }
    let r = DMat3::from_cols(cols[0] / s[0], cols[1] / s[1], cols[2] / s[2]);
    let e = r.transpose() * r - DMat3::IDENTITY;
    let err = e
        .x_axis
        .abs()
        .max(e.y_axis.abs())
        .max(e.z_axis.abs())
        .max_element();
    if err > 1e-4 {
        return None;
    }
    Some((DQuat::from_mat3(&r).normalize(), DVec3::from(s)))
}

/// Applies a linear map to a mesh's positions (and its inverse transpose to
/// the normals), flipping the winding when the determinant is negative so
/// that front faces stay front faces.
fn bake_linear(data: &MeshData, linear: &DMat3) -> Result<MeshData, MeshError> {
    let mut out = data.clone();
    for p in &mut out.positions {
        *p = (*linear * DVec3::from(p.map(f64::from)))
            .as_vec3()
            .to_array();
    }
    let det = linear.determinant();
    // The cofactor matrix is det * inverse-transpose; it also exists for a
    // singular matrix. Scaled by sign(det) it points the right way.
    let cof = DMat3::from_cols(
        linear.y_axis.cross(linear.z_axis),
        linear.z_axis.cross(linear.x_axis),
        linear.x_axis.cross(linear.y_axis),
    ) * det.signum();
    for n in &mut out.normals {
        let v = cof * DVec3::from(n.map(f64::from));
        *n = v.normalize_or_zero().as_vec3().to_array();
    }
    if det < 0.0 {
        for t in out.indices.chunks_exact_mut(3) {
            t.swap(1, 2);
        }
    }
    out.validate()?;
    Ok(out)
}

/// The glTF TRIANGLE_STRIP order as a triangle list:
/// `(v_i, v_{i+1+i%2}, v_{i+2-i%2})`.
fn strip_to_list(v: &[u32]) -> Vec<u32> {
    let mut out = Vec::with_capacity(v.len().saturating_sub(2) * 3);
    for i in 0..v.len().saturating_sub(2) {
        out.extend_from_slice(&[v[i], v[i + 1 + i % 2], v[i + 2 - i % 2]]);
    }
    out
}

/// The glTF TRIANGLE_FAN order as a triangle list: `(v_{i+1}, v_{i+2}, v_0)`.
fn fan_to_list(v: &[u32]) -> Vec<u32> {
    let mut out = Vec::with_capacity(v.len().saturating_sub(2) * 3);
    for i in 0..v.len().saturating_sub(2) {
        out.extend_from_slice(&[v[i + 1], v[i + 2], v[0]]);
    }
    out
}

/// One component (little-endian) as f64; normalised integers follow the
/// glTF formulas (`c / 255`, `max(c / 127, -1)`, ...).
fn component(b: &[u8], ty: DataType, normalized: bool) -> f64 {
    match ty {
        DataType::I8 => {
            let v = b[0] as i8 as f64;
            if normalized { (v / 127.0).max(-1.0) } else { v }
        }
        DataType::U8 => {
            let v = b[0] as f64;
            if normalized { v / 255.0 } else { v }
        }
        DataType::I16 => {
            let v = i16::from_le_bytes([b[0], b[1]]) as f64;
            if normalized {
                (v / 32767.0).max(-1.0)
            } else {
                v
            }
        }
        DataType::U16 => {
            let v = u16::from_le_bytes([b[0], b[1]]) as f64;
            if normalized { v / 65535.0 } else { v }
        }
        DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
    }
}

fn type_name((ty, normalized): (DataType, bool)) -> String {
    let t = match ty {
        DataType::I8 => "i8",
        DataType::U8 => "u8",
        DataType::I16 => "i16",
        DataType::U16 => "u16",
        DataType::U32 => "u32",
        DataType::F32 => "f32",
    };
    if normalized {
        format!("normalized {t}")
    } else {
        t.to_string()
    }
}

/// Phong shininess for a glTF perceptual roughness `r`: the Beckmann to
/// Blinn-Phong equivalence `n_bp = 2 / alpha^2 - 2` with `alpha = r^2`
/// (Walter et al. 2007, "Microfacet Models for Refraction", eq. 30), divided
/// by 4 for the Phong (R.V) lobe, clamped to [`SHININESS_RANGE`].
pub fn roughness_to_shininess(r: f32) -> f32 {
    let alpha = (r.clamp(0.0, 1.0) as f64).powi(2).max(1e-6);
    let n = (2.0 / (alpha * alpha) - 2.0) / 4.0;
    (n as f32).clamp(SHININESS_RANGE.0, SHININESS_RANGE.1)
}

/// What [`bake_metal_rough`] combines.
struct MetalRoughInputs<'a> {
    /// `baseColorTexture` (sRGB), if any.
    base_texture: Option<&'a TextureRef>,
    /// `baseColorFactor.rgb`.
    base: Vec3,
    /// F0 of dielectrics.
    dielectric: Vec3,
    /// `metallicFactor`.
    metallic: f32,
    /// `roughnessFactor`.
    roughness: f32,
    /// `metallicRoughnessTexture` (linear; G roughness, B metallic).
    metallic_roughness: Option<&'a TextureRef>,
    /// `occlusionTexture` (linear, R) and its strength.
    occlusion: Option<(&'a TextureRef, f32)>,
}

/// The three Phong maps of a metal-rough material, per texel.
struct MetalRoughMaps {
    /// sRGB: `base (1 - m)`, alpha = base alpha.
    diffuse: TextureRef,
    /// sRGB: `mix(F0, base, m)`, alpha (linear) = `n(r) / n_max`.
    specular: TextureRef,
    /// sRGB: `base * ao`.
    ambient: TextureRef,
    /// The material's shininess (with `gloss_from_specular_alpha`).
    n_max: f32,
}

/// Bilinear sample of 8-bit texels at `uv` (repeat wrap), channels 0..1
/// (no colour decoding).
fn sample_rgba8(t: &TextureData, uv: Vec2) -> [f32; 4] {
    let (w, h) = (t.width as i64, t.height as i64);
    let x = uv.x * t.width as f32 - 0.5;
    let y = uv.y * t.height as f32 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let texel = |i: i64, j: i64| {
        let (i, j) = (i.rem_euclid(w) as usize, j.rem_euclid(h) as usize);
        let k = 4 * (j * t.width as usize + i);
        [0, 1, 2, 3].map(|c| t.rgba8[k + c] as f32 / 255.0)
    };
    let (x0, y0) = (x0 as i64, y0 as i64);
    let (a, b, c, d) = (
        texel(x0, y0),
        texel(x0 + 1, y0),
        texel(x0, y0 + 1),
        texel(x0 + 1, y0 + 1),
    );
    [0, 1, 2, 3].map(|k| {
        let top = a[k] + (b[k] - a[k]) * fx;
        let bottom = c[k] + (d[k] - c[k]) * fx;
        top + (bottom - top) * fy
    })
}

/// Derives the diffuse, specular and ambient maps of a metal-rough material
/// per texel (docs/gltf.md, "Metals"), on the grid of the base colour
/// texture (else the metallic-roughness texture, else the occlusion
/// texture); the other textures are sampled bilinearly at its texel centres.
/// All the textures must read the same UV set with the same transform (the
/// baked maps replace them in one slot layout); otherwise `Err` says why.
fn bake_metal_rough(i: &MetalRoughInputs<'_>) -> Result<MetalRoughMaps, String> {
    let grid = i
        .base_texture
        .or(i.metallic_roughness)
        .or(i.occlusion.map(|(t, _)| t))
        .ok_or("no texture to bake")?;
    for (name, t) in [
        ("metallicRoughnessTexture", i.metallic_roughness),
        ("occlusionTexture", i.occlusion.map(|(t, _)| t)),
    ] {
        if let Some(t) = t
            && (t.uv_set != grid.uv_set || t.transform != grid.transform)
        {
            return Err(format!(
                "{name} reads another UV set or transform than the base colour texture, so they cannot be combined per texel"
            ));
        }
    }
    let (w, h) = (grid.data.width, grid.data.height);
    let same = |t: &TextureRef| t.data.width == w && t.data.height == h;
    let at = |t: &TextureRef, k: usize, uv: Vec2| -> [f32; 4] {
        if same(t) {
            [0, 1, 2, 3].map(|c| t.data.rgba8[4 * k + c] as f32 / 255.0)
        } else {
            sample_rgba8(&t.data, uv)
        }
    };
    let to_linear: Vec<f32> = (0..256)
        .map(|c| texture::srgb_to_linear(c as f64 / 255.0) as f32)
        .collect();
    let decode = |v: f32| {
        // Exact for the grid's own texels (v = c / 255), interpolated in
        // between.
        let x = v.clamp(0.0, 1.0) * 255.0;
        let (lo, f) = (x.floor() as usize, x.fract());
        let hi = (lo + 1).min(255);
        to_linear[lo] + (to_linear[hi] - to_linear[lo]) * f
    };
    let encode = |v: f32| texture::linear_to_srgb8(v.clamp(0.0, 1.0) as f64);
    let n = (w * h) as usize;
    let mut shininess = Vec::with_capacity(n);
    let mut texels = Vec::with_capacity(n);
    for k in 0..n {
        let uv = Vec2::new(
            ((k % w as usize) as f32 + 0.5) / w as f32,
            ((k / w as usize) as f32 + 0.5) / h as f32,
        );
        let (base, alpha) = match i.base_texture {
            Some(t) => {
                let s = at(t, k, uv);
                (
                    i.base * Vec3::new(decode(s[0]), decode(s[1]), decode(s[2])),
                    s[3],
                )
            }
            None => (i.base, 1.0),
        };
        let (rough, metal) = match i.metallic_roughness {
            Some(t) => {
                let s = at(t, k, uv);
                (i.roughness * s[1], i.metallic * s[2])
            }
            None => (i.roughness, i.metallic),
        };
        let ao = match i.occlusion {
            Some((t, strength)) => 1.0 + strength * (at(t, k, uv)[0] - 1.0),
            None => 1.0,
        };
        shininess.push(roughness_to_shininess(rough));
        texels.push((base, alpha, metal, ao));
    }
    let n_max = shininess.iter().copied().fold(SHININESS_RANGE.0, f32::max);
    let mut diffuse = Vec::with_capacity(4 * n);
    let mut specular = Vec::with_capacity(4 * n);
    let mut ambient = Vec::with_capacity(4 * n);
    for ((base, alpha, metal, ao), nt) in texels.into_iter().zip(shininess) {
        let d = base * (1.0 - metal);
        let s = i.dielectric.lerp(base, metal);
        let a = base * ao;
        diffuse.extend_from_slice(&[
            encode(d.x),
            encode(d.y),
            encode(d.z),
            (alpha * 255.0).round() as u8,
        ]);
        specular.extend_from_slice(&[
            encode(s.x),
            encode(s.y),
            encode(s.z),
            (nt / n_max * 255.0).round() as u8,
        ]);
        ambient.extend_from_slice(&[encode(a.x), encode(a.y), encode(a.z), 255]);
    }
    let map = |rgba8: Vec<u8>, what: &str| TextureRef {
        data: Arc::new(TextureData {
            label: format!("{} ({what})", grid.data.label),
            width: w,
            height: h,
            rgba8,
        }),
        uv_set: grid.uv_set,
        transform: grid.transform,
        srgb: true,
        sampler: grid.sampler,
    };
    Ok(MetalRoughMaps {
        diffuse: map(diffuse, "metal-rough diffuse"),
        specular: map(specular, "metal-rough specular"),
        ambient: map(ambient, "metal-rough ambient"),
        n_max,
    })
}

/// Bakes a metallic-roughness texture (G = roughness, B = metallic, linear)
/// into a linear specular map: rgb = `mix(dielectric, base, metallic)`,
/// alpha = `n(roughness) / n_max`. Returns the map, `n_max` (the material's
/// shininess, used with `gloss_from_specular_alpha`) and the mean metallic
/// (which scales the diffuse colour).
fn bake_metallic_roughness(
    mr: &TextureRef,
    base: Vec3,
    dielectric: Vec3,
    metallic: f32,
    roughness: f32,
) -> (TextureRef, f32, f32) {
    let src = &mr.data;
    let texels = src.rgba8.chunks_exact(4);
    let n: Vec<f32> = texels
        .clone()
        .map(|t| roughness_to_shininess(roughness * t[1] as f32 / 255.0))
        .collect();
    let n_max = n.iter().cloned().fold(SHININESS_RANGE.0, f32::max);
    let mut rgba = Vec::with_capacity(src.rgba8.len());
    let mut metal_sum = 0.0f64;
    for (t, &nt) in texels.zip(&n) {
        let m = metallic * t[2] as f32 / 255.0;
        metal_sum += m as f64;
        let c = dielectric.lerp(base, m).clamp(Vec3::ZERO, Vec3::ONE) * 255.0;
        rgba.extend_from_slice(&[
            c.x.round() as u8,
            c.y.round() as u8,
            c.z.round() as u8,
            (nt / n_max * 255.0).round() as u8,
        ]);
    }
    let mean = (metal_sum / n.len().max(1) as f64) as f32;
    let data = TextureData {
        label: format!("{} (metallic-roughness as specular)", src.label),
        width: src.width,
        height: src.height,
        rgba8: rgba,
    };
    (
        TextureRef {
            data: Arc::new(data),
            uv_set: mr.uv_set,
            transform: mr.transform,
            srgb: false,
            sampler: mr.sampler,
        },
        n_max,
        mean,
    )
}

/// A glTF sampler as [`SamplerSettings`]: `wrapS`/`wrapT` REPEAT (10497),
/// MIRRORED_REPEAT (33648), CLAMP_TO_EDGE (33071); `magFilter` NEAREST
/// (9728) / LINEAR (9729); `minFilter` NEAREST / LINEAR (within a level;
/// the engine always builds mip chains, so levels keep the default linear
/// blend) or `*_MIPMAP_*` (9984..9987: filter within a level, then between
/// levels). Missing filters take the defaults (linear).
fn sampler_settings(s: &gltf::texture::Sampler<'_>) -> SamplerSettings {
    use gltf::texture::{MagFilter, MinFilter, WrappingMode};
    let wrap = |w: WrappingMode| match w {
        WrappingMode::Repeat => WrapMode::Repeat,
        WrappingMode::MirroredRepeat => WrapMode::MirroredRepeat,
        WrappingMode::ClampToEdge => WrapMode::ClampToEdge,
    };
    let d = SamplerSettings::default();
    let mag_filter = match s.mag_filter() {
        Some(MagFilter::Nearest) => FilterMode::Nearest,
        Some(MagFilter::Linear) => FilterMode::Linear,
        None => d.mag_filter,
    };
    use FilterMode::{Linear, Nearest};
    let (min_filter, mipmap_filter) = match s.min_filter() {
        Some(MinFilter::Nearest) => (Nearest, d.mipmap_filter),
        Some(MinFilter::Linear) => (Linear, d.mipmap_filter),
        Some(MinFilter::NearestMipmapNearest) => (Nearest, Nearest),
        Some(MinFilter::LinearMipmapNearest) => (Linear, Nearest),
        Some(MinFilter::NearestMipmapLinear) => (Nearest, Linear),
        Some(MinFilter::LinearMipmapLinear) => (Linear, Linear),
        None => (d.min_filter, d.mipmap_filter),
    };
    SamplerSettings {
        wrap_u: wrap(s.wrap_s()),
        wrap_v: wrap(s.wrap_t()),
        mag_filter,
        min_filter,
        mipmap_filter,
    }
}

/// The specular map of KHR_materials_specular: the colour texture (sRGB),
/// the weight texture's alpha turned into a linear grey map, or both baked
/// into one sRGB map when they share size, UV set and transform.
fn combine_specular_maps(
    colour: Option<TextureRef>,
    weight: Option<TextureRef>,
    file: &str,
    at: &str,
) -> Option<TextureRef> {
    let alpha_to_grey = |w: &TextureRef| -> Vec<u8> {
        w.data
            .rgba8
            .chunks_exact(4)
            .flat_map(|t| [t[3], t[3], t[3], 255])
            .collect()
    };
    match (colour, weight) {
        (None, None) => None,
        (Some(c), None) => Some(c),
        (None, Some(w)) => {
            let data = TextureData {
                label: format!("{} (alpha as specular weight)", w.data.label),
                width: w.data.width,
                height: w.data.height,
                rgba8: alpha_to_grey(&w),
            };
            Some(TextureRef {
                data: Arc::new(data),
                srgb: false,
                ..w
            })
        }
        (Some(c), Some(w)) => {
            let same = c.data.width == w.data.width
                && c.data.height == w.data.height
                && c.uv_set == w.uv_set
                && c.transform == w.transform;
            if !same {
                log::warn!(
                    "{file}: {at}: specularTexture ignored (its size, UV set or transform differs from specularColorTexture)"
                );
                return Some(c);
            }
            let rgba = c
                .data
                .rgba8
                .chunks_exact(4)
                .zip(w.data.rgba8.chunks_exact(4))
                .flat_map(|(ct, wt)| {
                    let a = wt[3] as f64 / 255.0;
                    let enc = |v: u8| {
                        texture::linear_to_srgb8(texture::srgb_to_linear(v as f64 / 255.0) * a)
                    };
                    [enc(ct[0]), enc(ct[1]), enc(ct[2]), 255]
                })
                .collect();
            let data = TextureData {
                label: format!("{} x {}.a", c.data.label, w.data.label),
                width: c.data.width,
                height: c.data.height,
                rgba8: rgba,
            };
            Some(TextureRef {
                data: Arc::new(data),
                ..c
            })
        }
    }
}

// ---------------------------------------------------------------------------
// extras.phong
// ---------------------------------------------------------------------------

struct Extras<'l, 'a> {
    loader: &'l Loader<'a>,
    at: String,
    map: &'l serde_json::Map<String, Value>,
}

impl Extras<'_, '_> {
    fn err(&self, field: &str, value: impl fmt::Display, reason: &str) -> GltfError {
        self.loader
            .invalid(format!("{}.{field}", self.at), format!("{value}: {reason}"))
    }

    fn only(&self, fields: &[&str]) -> Result<(), GltfError> {
        for k in self.map.keys() {
            if !fields.contains(&k.as_str()) {
                return Err(self.err(
                    k,
                    "unknown field",
                    &format!("expected one of {}", fields.join(", ")),
                ));
            }
        }
        Ok(())
    }

    fn number(&self, field: &str) -> Result<Option<f32>, GltfError> {
        match self.map.get(field) {
            None => Ok(None),
            Some(v) => match v.as_f64().map(|x| x as f32) {
                Some(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(self.err(field, v, "must be a finite number")),
            },
        }
    }

    fn colour(&self, field: &str) -> Result<Option<Vec3>, GltfError> {
        let Some(v) = self.map.get(field) else {
            return Ok(None);
        };
        let nums: Option<Vec<f32>> = v.as_array().filter(|a| a.len() == 3).map(|a| {
            a.iter()
                .filter_map(|x| x.as_f64().map(|x| x as f32))
                .collect()
        });
        match nums {
            Some(n) if n.len() == 3 && n.iter().all(|x| x.is_finite()) => {
                if n.iter().any(|&x| x < 0.0) {
                    return Err(self.err(field, v, "colour channels must be >= 0"));
                }
                Ok(Some(Vec3::new(n[0], n[1], n[2])))
            }
            _ => Err(self.err(field, v, "must be 3 finite numbers")),
        }
    }

    fn string(&self, field: &str) -> Result<Option<&str>, GltfError> {
        match self.map.get(field) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s)),
            Some(v) => Err(self.err(field, v, "must be a string")),
        }
    }

    fn apply_light(&self, light: &mut Light) -> Result<(), GltfError> {
        self.only(&[
            "ambient",
            "diffuse",
            "specular",
            "kc",
            "kl",
            "kq",
            "cutoff_deg",
            "exponent",
            "range",
            "range_window",
            "mobility",
            "layer",
            "enabled",
        ])?;
        if let Some(c) = self.colour("ambient")? {
            light.ambient = c;
        }
        if let Some(c) = self.colour("diffuse")? {
            light.diffuse = c;
        }
        if let Some(c) = self.colour("specular")? {
            light.specular = c;
        }
        let directional = matches!(light.kind, LightKind::Directional { .. });
        let (kc, kl, kq) = (self.number("kc")?, self.number("kl")?, self.number("kq")?);
        if kc.is_some() || kl.is_some() || kq.is_some() {
            if directional {
                return Err(self.err(
                    "kc",
                    "attenuation",
                    "a directional light has no attenuation",
                ));
            }
            // Unset coefficients are 0 (the lecture's form, not glTF's
            // inverse square); the rules are checked on the whole light.
            light.attenuation = Attenuation {
                constant: kc.unwrap_or(0.0),
                linear: kl.unwrap_or(0.0),
                quadratic: kq.unwrap_or(0.0),
            };
        }
        let cutoff = self.number("cutoff_deg")?;
        let exponent = self.number("exponent")?;
        if cutoff.is_some() || exponent.is_some() {
            let LightKind::Spot { cone, .. } = &mut light.kind else {
                return Err(self.err("cutoff_deg", "spot cone", "only a spot light has a cone"));
            };
            let Some(cutoff) = cutoff else {
                return Err(self.err("exponent", exponent.unwrap_or(0.0), "needs cutoff_deg too"));
            };
            let exponent = exponent.unwrap_or(0.0);
            *cone = SpotCone::Exponent {
                cutoff: if cutoff == 180.0 {
                    std::f32::consts::PI
                } else {
                    (cutoff as f64).to_radians() as f32
                },
                exponent,
            };
        }
        let window = match self.string("range_window")? {
            None => None,
            Some("hard") => Some(RangeWindow::Hard),
            Some("smooth") => Some(RangeWindow::Smooth),
            Some(s) => return Err(self.err("range_window", s, "must be \"hard\" or \"smooth\"")),
        };
        if let Some(r) = self.number("range")? {
            if directional {
                return Err(self.err("range", r, "a directional light has no range"));
            }
            light.range = Some(LightRange {
                radius: r,
                window: window.unwrap_or(RangeWindow::Smooth),
            });
        } else if let Some(w) = window {
            match &mut light.range {
                Some(range) => range.window = w,
                None => return Err(self.err("range_window", format!("{w:?}"), "needs a range")),
            }
        }
        let layer = match self.string("layer")? {
            Some("") => return Err(self.err("layer", "\"\"", "must not be empty")),
            // "base" names the base layer, as in scene files.
            Some("base") => Some(LightLayer::Base),
            Some(s) => Some(LightLayer::Group(s.to_string())),
            None => None,
        };
        light.mobility = match self.string("mobility")? {
            None | Some("dynamic") => {
                if layer.is_some() {
                    return Err(self.err(
                        "layer",
                        "layer",
                        "needs mobility static-baked or static-mixed",
                    ));
                }
                Mobility::Dynamic
            }
            Some("static-baked") => Mobility::Static {
                mode: BakeMode::Baked,
                layer: layer.unwrap_or_default(),
            },
            Some("static-mixed") => Mobility::Static {
                mode: BakeMode::Mixed,
                layer: layer.unwrap_or_default(),
            },
            Some(s) => {
                return Err(self.err(
                    "mobility",
                    s,
                    "must be \"dynamic\", \"static-baked\" or \"static-mixed\"",
                ));
            }
        };
        match self.map.get("enabled") {
            None => {}
            Some(Value::Bool(b)) => light.enabled = *b,
            Some(v) => return Err(self.err("enabled", v, "must be true or false")),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use phong_core::components::GlobalTransform;
    use serde_json::json;

    /// The Khronos sample models (`phong_gltf_samples`: found by the build
    /// script; the tests that read them are ignored without them).
    fn samples() -> phong_gltf_samples::Samples {
        phong_gltf_samples::Samples::at(env!("PHONG_GLTF_SAMPLES_DIR"))
    }

    fn sample(model: &str, variant: &str, file: &str) -> GltfScene {
        let p = samples().model(model).join(variant).join(file);
        load_gltf(&p).unwrap_or_else(|e| panic!("{e}"))
    }

    fn material_of(scene: &GltfScene, index: usize) -> &PhongMaterial {
        scene
            .nodes
            .iter()
            .flat_map(|n| &n.primitives)
            .find(|p| p.material_index == Some(index))
            .map(|p| &p.material)
            .unwrap_or_else(|| panic!("no primitive uses material {index}"))
    }

    /// A one-triangle document: positions (f32 vec3) and u16 indices in a
    /// base64 data URI, one node with the mesh.
    fn triangle_doc() -> Value {
        let mut bin = Vec::new();
        for p in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
            for c in p {
                bin.extend_from_slice(&c.to_le_bytes());
            }
        }
        for i in [0u16, 1, 2, 0] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
        let uri = format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&bin)
        );
        json!({
            "asset": {"version": "2.0"},
            "buffers": [{"byteLength": bin.len(), "uri": uri}],
            "bufferViews": [
                {"buffer": 0, "byteOffset": 0, "byteLength": 36},
                {"buffer": 0, "byteOffset": 36, "byteLength": 6}
            ],
            "accessors": [
                {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                 "min": [0, 0, 0], "max": [1, 1, 0]},
                {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}
            ],
            "meshes": [{"name": "tri", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
            "nodes": [{"name": "n", "mesh": 0}],
            "scenes": [{"nodes": [0]}],
            "scene": 0
        })
    }

    const FILE: &str = "virtual/test.gltf";

    fn load_value(v: &Value) -> Result<GltfScene, GltfError> {
        load_gltf_slice(v.to_string().as_bytes(), Path::new(FILE))
    }

    fn load_err(v: &Value) -> String {
        let e = load_value(v).expect_err("load should fail").to_string();
        assert!(
            e.starts_with(FILE),
            "error does not start with the file: {e}"
        );
        e
    }

    fn propagate(world: &mut World) {
        let mut schedule = Schedule::default();
        schedule.add_systems(phong_core::transform::propagate_transforms);
        schedule.run(world);
    }

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn all_sample_models_load_and_spawn() {
        let mut models = 0;
        let mut files = 0;
        // The Khronos samples and, in wild/, published models (JPEG
        // textures, metals, photometric lamps).
        let dirs = samples().all_models();
        for dir in dirs {
            assert!(dir.join("metadata.json").exists(), "{}", dir.display());
            models += 1;
            for variant in ["glTF", "glTF-Binary", "glTF-Embedded"] {
                let Ok(entries) = std::fs::read_dir(dir.join(variant)) else {
                    continue;
                };
                for e in entries {
                    let p = e.unwrap().path();
                    let ext = p.extension().and_then(|x| x.to_str());
                    if !matches!(ext, Some("gltf" | "glb")) {
                        continue;
                    }
                    let scene = load_gltf(&p).unwrap_or_else(|e| panic!("{e}"));
                    let prims: usize = scene.nodes.iter().map(|n| n.primitives.len()).sum();
                    assert!(prims > 0, "{}: no primitives", p.display());
                    assert!(scene.bounds.is_some(), "{}", p.display());
                    for n in &scene.nodes {
                        for q in &n.primitives {
                            q.mesh.0.validate().unwrap();
                        }
                    }
                    let mut world = World::new();
                    let spawned = scene.spawn(&mut world, &SpawnOptions::default());
                    assert_eq!(spawned.nodes.len(), scene.nodes.len());
                    assert_eq!(spawned.primitives.len(), prims);
                    let mut named = world.query::<&Name>();
                    assert_eq!(named.iter(&world).count(), spawned.all().count());
                    assert!(spawned.default_camera.is_some() || !spawned.cameras.is_empty());
                    let mut q = world.query::<(&Mesh, &PhongMaterial, &ChildOf)>();
                    assert_eq!(q.iter(&world).count(), prims);
                    propagate(&mut world);
                    files += 1;
                }
            }
        }
        assert_eq!(models, 18, "expected the 14 sample models and 4 in wild/");
        assert!(files >= 31, "only {files} sample files found");
    }

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn triangle_without_normals_gets_face_normals() {
        for variant in ["glTF", "glTF-Embedded"] {
            let scene = sample("Triangle", variant, "Triangle.gltf");
            let mesh = &scene.nodes[0].primitives[0].mesh.0;
            assert_eq!(mesh.positions.len(), 3);
            assert_eq!(mesh.normals.len(), 3);
            for n in &mesh.normals {
                assert!((Vec3::from(*n) - Vec3::Z).length() < 1e-6, "{n:?}");
            }
        }
    }

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn cameras_sample_has_perspective_and_orthographic() {
        let scene = sample("Cameras", "glTF", "Cameras.gltf");
        let cams: Vec<&Camera> = scene
            .nodes
            .iter()
            .filter_map(|n| n.camera.as_ref().map(|c| &c.camera))
            .collect();
        assert_eq!(cams.len(), 2);
        assert!(cams[0].active && !cams[1].active);
        match cams[0].projection {
            Projection::Perspective { fov_y, near, far } => {
                assert!((fov_y - 0.7).abs() < 1e-6);
                assert!((near - 0.01).abs() < 1e-9);
                assert_eq!(far, 100.0);
            }
            p => panic!("first camera: {p:?}"),
        }
        match cams[1].projection {
            Projection::Orthographic { height, near, far } => {
                assert_eq!(height, 2.0);
                assert!((near - 0.01).abs() < 1e-9);
                assert_eq!(far, 100.0);
            }
            p => panic!("second camera: {p:?}"),
        }
        let mut world = World::new();
        let spawned = scene.spawn(&mut world, &SpawnOptions::default());
        assert_eq!(spawned.cameras.len(), 2);
        assert!(spawned.default_camera.is_none());
    }

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn specular_test_maps_khr_materials_specular() {
        for (variant, file) in [
            ("glTF", "SpecularTest.gltf"),
            ("glTF-Binary", "SpecularTest.glb"),
        ] {
            let scene = sample("SpecularTest", variant, file);
            // specularFactor 0 and 1 (colour factor 1, base black, dielectric).
            assert_eq!(material_of(&scene, 1).specular, Vec3::ZERO);
            assert_eq!(material_of(&scene, 5).specular, Vec3::ONE);
            let m = material_of(&scene, 4);
            assert!((m.specular - Vec3::splat(0.520996)).length() < 1e-6);
            // Yellow colour factor.
            assert!((material_of(&scene, 17).specular - Vec3::new(1.0, 1.0, 0.0)).length() < 1e-6);
            // specularTexture (alpha, linear) -> linear grey specular map.
            let st = material_of(&scene, 6).specular_map.as_ref().unwrap();
            assert!(!st.srgb);
            assert!(
                st.data
                    .rgba8
                    .chunks_exact(4)
                    .all(|t| t[0] == t[1] && t[1] == t[2])
            );
            // specularColorTexture -> sRGB specular map.
            let ct = material_of(&scene, 18).specular_map.as_ref().unwrap();
            assert!(ct.srgb);
            // Roughness 0 -> the largest shininess; metallic 0 -> diffuse = base.
            assert_eq!(material_of(&scene, 5).shininess, SHININESS_RANGE.1);
            assert_eq!(material_of(&scene, 5).diffuse, Vec3::ZERO);
        }
    }

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn texture_encoding_test_has_srgb_and_linear_textures() {
        let scene = sample("TextureEncodingTest", "glTF", "TextureEncodingTest.gltf");
        // Base colour textures (materials 1-3) and emissive ones (5-7): sRGB.
        for i in 1..=3 {
            assert!(material_of(&scene, i).diffuse_map.as_ref().unwrap().srgb);
        }
        for i in 5..=7 {
            assert!(material_of(&scene, i).emission_map.as_ref().unwrap().srgb);
        }
        // Metallic-roughness textures (9-11): linear data, combined per
        // texel into diffuse, specular (shininess in alpha) and ambient maps.
        for i in 9..=11 {
            let m = material_of(&scene, i);
            assert!(
                m.specular_map.is_some() && m.ambient_map.is_some(),
                "material {i}"
            );
            assert!(m.gloss_from_specular_alpha);
            assert_eq!(
                (m.diffuse, m.specular, m.ambient),
                (Vec3::ONE, Vec3::ONE, Vec3::ONE)
            );
        }
        // 0_136_255.png: roughness 136/255, metallic 1 -> specular = base
        // colour (white), no diffuse, ambient = base colour.
        let m = material_of(&scene, 9);
        let texel = |map: &Option<TextureRef>| map.as_ref().unwrap().data.rgba8[..4].to_vec();
        assert_eq!(texel(&m.specular_map), [255, 255, 255, 255]);
        assert_eq!(texel(&m.diffuse_map)[..3], [0, 0, 0]);
        assert_eq!(texel(&m.ambient_map), [255, 255, 255, 255]);
        assert!((m.shininess - roughness_to_shininess(136.0 / 255.0)).abs() < 1e-3);
        // Mask + double-sided.
        let m = material_of(&scene, 12);
        assert!(m.two_sided);
        assert_eq!(m.alpha_mode, AlphaMode::Mask { cutoff: 0.5 });
        // Non-uniform node scale survives.
        assert!(
            scene
                .nodes
                .iter()
                .any(|n| n.transform.scale == DVec3::new(12.0, 3.0, 1.0))
        );
    }

    #[test]
    fn negative_scale_keeps_its_determinant_sign() {
        let mut doc = triangle_doc();
        doc["nodes"] = json!([
            {"name": "mirror", "scale": [-1, 2, 1], "children": [1]},
            {"name": "m", "mesh": 0, "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -3, 0, 5, 0, 0, 1]}
        ]);
        let scene = load_value(&doc).unwrap();
        let m = &scene.nodes[1];
        assert!((m.transform.scale - DVec3::new(1.0, 1.0, -3.0)).length() < 1e-9);
        assert_eq!(m.transform.translation, DVec3::new(5.0, 0.0, 0.0));
        let mut world = World::new();
        let spawned = scene.spawn(&mut world, &SpawnOptions::default());
        propagate(&mut world);
        let det = |e: Entity| {
            world
                .get::<GlobalTransform>(e)
                .unwrap()
                .0
                .matrix3
                .determinant()
        };
        assert!(det(spawned.nodes[0]) < 0.0);
        // Two mirrors: positive again, and the matrix child alone is negative.
        assert!(det(spawned.nodes[1]) > 0.0);
        assert!((det(spawned.primitives[0]) - 6.0).abs() < 1e-9);
        let g = world.get::<GlobalTransform>(spawned.nodes[1]).unwrap().0;
        assert!((g.translation - DVec3::new(-5.0, 0.0, 0.0)).length() < 1e-9);
    }

    #[test]
    fn shear_matrix_is_baked_into_a_leaf_mesh_and_rejected_with_children() {
        let mut doc = triangle_doc();
        // x' = x + y (shear), mirrored in z.
        doc["nodes"] =
            json!([{"mesh": 0, "matrix": [1, 0, 0, 0, 1, 1, 0, 0, 0, 0, -1, 0, 0, 0, 2, 1]}]);
        let scene = load_value(&doc).unwrap();
        let n = &scene.nodes[0];
        assert_eq!(
            n.transform,
            Transform::from_translation(DVec3::new(0.0, 0.0, 2.0))
        );
        let mesh = &n.primitives[0].mesh.0;
        assert_eq!(mesh.positions[2], [1.0, 1.0, 0.0]);
        // The mirror flipped the winding; normals still face the mirrored +Z.
        assert_eq!(&mesh.indices[..3], &[0, 2, 1]);
        for v in &mesh.normals {
            assert!((Vec3::from(*v) - Vec3::NEG_Z).length() < 1e-6, "{v:?}");
        }
        doc["nodes"][0]["children"] = json!([1]);
        doc["nodes"]
            .as_array_mut()
            .unwrap()
            .push(json!({"name": "child"}));
        let e = load_err(&doc);
        assert!(
            e.contains("node 0") && e.contains("not decomposable"),
            "{e}"
        );
    }

    #[test]
    fn required_unsupported_extension_is_an_error() {
        let mut doc = triangle_doc();
        doc["extensionsUsed"] = json!(["KHR_draco_mesh_compression", "KHR_materials_specular"]);
        doc["extensionsRequired"] = json!(["KHR_draco_mesh_compression"]);
        let e = load_err(&doc);
        assert!(e.contains("KHR_draco_mesh_compression"), "{e}");
        // Optional unsupported extensions and supported required ones load.
        doc["extensionsRequired"] = json!(["KHR_materials_specular"]);
        load_value(&doc).unwrap();
    }

    #[test]
    fn failed_load_leaves_the_world_unchanged() {
        let mut world = World::new();
        world.spawn(Transform::IDENTITY);
        let before = world.entities().count_spawned();
        let dir = std::env::temp_dir().join(format!("gltf_test_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = dir.join("NoSuchFile.gltf");
        assert!(load_gltf_into(&missing, &mut world, &SpawnOptions::default()).is_err());
        // A file that fails late: the mesh is fine, the second camera is not.
        let path = dir.join("late_failure.gltf");
        let mut doc = triangle_doc();
        doc["cameras"] =
            json!([{"type": "perspective", "perspective": {"yfov": 4.0, "znear": 0.1}}]);
        doc["nodes"] = json!([{"mesh": 0}, {"camera": 0}]);
        doc["scenes"] = json!([{"nodes": [0, 1]}]);
        std::fs::write(&path, doc.to_string()).unwrap();
        let e = load_gltf_into(&path, &mut world, &SpawnOptions::default()).unwrap_err();
        assert!(e.to_string().contains("yfov"), "{e}");
        assert_eq!(world.entities().count_spawned(), before);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn khr_lights_convert_as_documented() {
        let mut doc = triangle_doc();
        doc["extensionsUsed"] = json!(["KHR_lights_punctual"]);
        doc["extensions"] = json!({"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1, 0.5, 0], "intensity": 10, "range": 4},
            {"type": "spot", "intensity": 2, "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5}},
            {"type": "directional", "intensity": 3}
        ]}});
        let h = std::f64::consts::FRAC_1_SQRT_2;
        doc["nodes"] = json!([
            {"mesh": 0},
            {"translation": [0, 2, 0], "extensions": {"KHR_lights_punctual": {"light": 0}}},
            {"extensions": {"KHR_lights_punctual": {"light": 1}}},
            {"rotation": [-h, 0, 0, h], "extensions": {"KHR_lights_punctual": {"light": 2}}}
        ]);
        doc["scenes"] = json!([{"nodes": [0, 1, 2, 3]}]);
        let scene = load_value(&doc).unwrap();
        let lights: Vec<&GltfLight> = scene
            .nodes
            .iter()
            .filter_map(|n| n.light.as_ref())
            .collect();
        assert_eq!(lights.len(), 3);
        let p = &lights[0].light;
        assert_eq!(p.kind, LightKind::Point);
        assert_eq!(p.diffuse, Vec3::new(10.0, 5.0, 0.0) * PHONG_PER_LUX);
        assert_eq!(p.specular, p.diffuse);
        assert_eq!(p.ambient, Vec3::ZERO);
        assert_eq!(p.attenuation, Attenuation::INVERSE_SQUARE);
        assert_eq!(
            p.range,
            Some(LightRange {
                radius: 4.0,
                window: RangeWindow::Smooth
            })
        );
        match lights[1].light.kind {
            LightKind::Spot { direction, cone } => {
                assert_eq!(direction, Vec3::NEG_Z);
                assert_eq!(
                    cone,
                    SpotCone::Smooth {
                        inner: 0.2,
                        outer: 0.5
                    }
                );
            }
            k => panic!("{k:?}"),
        }
        assert_eq!(lights[1].light.diffuse, Vec3::splat(2.0));
        let d = &lights[2].light;
        assert_eq!(
            d.kind,
            LightKind::Directional {
                direction: Vec3::NEG_Z
            }
        );
        assert_eq!(d.attenuation, Attenuation::NONE);
        assert_eq!(d.diffuse, Vec3::splat(3.0));
        // The directional node is rotated -90 degrees about X: it shines down.
        let mut world = World::new();
        let spawned = scene.spawn(&mut world, &SpawnOptions::default());
        assert!(spawned.default_lights.is_empty());
        assert!(spawned.default_camera.is_some());
        propagate(&mut world);
        let g = world.get::<GlobalTransform>(spawned.lights[2]).unwrap().0;
        assert!((g.transform_vector3(DVec3::NEG_Z) - DVec3::NEG_Y).length() < 1e-6);
    }

    #[test]
    fn extras_override_light_and_material_parameters() {
        let mut doc = triangle_doc();
        doc["extensions"] = json!({"KHR_lights_punctual": {"lights": [
            {"type": "spot", "intensity": 5, "spot": {}, "extras": {"phong": {
                "ambient": [0.1, 0.1, 0.1], "diffuse": [0.5, 0.6, 0.7], "specular": [1, 1, 1],
                "kc": 1, "kl": 0.1, "kq": 0.01, "cutoff_deg": 30, "exponent": 8,
                "range": 5, "range_window": "hard", "mobility": "static-mixed", "layer": "lamps"}}}
        ]}});
        doc["materials"] = json!([{
            "pbrMetallicRoughness": {"baseColorFactor": [1, 0, 0, 1]},
            "extras": {"phong": {"ambient": [0.2, 0.2, 0.2], "diffuse": [0.3, 0.4, 0.5],
                                 "specular": [0.9, 0.9, 0.9], "shininess": 32, "emission": [0, 0, 1]}}
        }]);
        doc["meshes"][0]["primitives"][0]["material"] = json!(0);
        doc["nodes"] = json!([{"mesh": 0}, {"extensions": {"KHR_lights_punctual": {"light": 0}}}]);
        doc["scenes"] = json!([{"nodes": [0, 1]}]);
        let scene = load_value(&doc).unwrap();
        let l = scene.nodes[1].light.as_ref().unwrap();
        assert!(l.from_extras);
        let l = &l.light;
        assert_eq!(l.ambient, Vec3::splat(0.1));
        assert_eq!(l.diffuse, Vec3::new(0.5, 0.6, 0.7));
        assert_eq!(l.specular, Vec3::ONE);
        assert_eq!(
            l.attenuation,
            Attenuation {
                constant: 1.0,
                linear: 0.1,
                quadratic: 0.01
            }
        );
        match l.kind {
            LightKind::Spot {
                cone: SpotCone::Exponent { cutoff, exponent },
                ..
            } => {
                assert!((cutoff - 30f32.to_radians()).abs() < 1e-6);
                assert_eq!(exponent, 8.0);
            }
            k => panic!("{k:?}"),
        }
        assert_eq!(
            l.range,
            Some(LightRange {
                radius: 5.0,
                window: RangeWindow::Hard
            })
        );
        assert_eq!(
            l.mobility,
            Mobility::Static {
                mode: BakeMode::Mixed,
                layer: LightLayer::Group("lamps".into())
            }
        );
        let m = &scene.nodes[0].primitives[0].material;
        assert_eq!(m.ambient, Vec3::splat(0.2));
        assert_eq!(m.diffuse, Vec3::new(0.3, 0.4, 0.5));
        assert_eq!(m.specular, Vec3::splat(0.9));
        assert_eq!(m.shininess, 32.0);
        assert_eq!(m.emission, Vec3::Z);
        // Invalid extras name the field.
        for (light, field) in [
            (json!({"kc": -1}), "extras.phong.kc"),
            (json!({"kc": 0, "kl": 0, "kq": 0}), "extras.phong.kc"),
            (json!({"cutoff_deg": 100}), "extras.phong.cutoff_deg"),
            (
                json!({"cutoff_deg": 30, "exponent": -1}),
                "extras.phong.exponent",
            ),
            (json!({"range": 0}), "extras.phong.range"),
            (json!({"diffuse": [1, -1, 0]}), "extras.phong.diffuse"),
            (json!({"mobility": "sometimes"}), "extras.phong.mobility"),
            (json!({"colour": [1, 1, 1]}), "extras.phong.colour"),
        ] {
            let mut bad = doc.clone();
            bad["extensions"]["KHR_lights_punctual"]["lights"][0]["extras"]["phong"] = light;
            let e = load_err(&bad);
            assert!(e.contains(field), "want {field}: {e}");
        }
        let mut bad = doc.clone();
        bad["materials"][0]["extras"]["phong"] = json!({"shininess": -2});
        let e = load_err(&bad);
        assert!(e.contains("extras.phong.shininess"), "{e}");
    }

    #[test]
    fn metallic_roughness_factors_map_as_documented() {
        let mut doc = triangle_doc();
        doc["materials"] = json!([{
            "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.4, 0.2, 0.5], "metallicFactor": 0.25,
                                     "roughnessFactor": 0.5},
            "emissiveFactor": [1, 0.5, 0],
            "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4}},
            "alphaMode": "BLEND", "doubleSided": true
        }]);
        doc["meshes"][0]["primitives"][0]["material"] = json!(0);
        let scene = load_value(&doc).unwrap();
        let m = &scene.nodes[0].primitives[0].material;
        let base = Vec3::new(0.8, 0.4, 0.2);
        assert!((m.diffuse - base * 0.75).length() < 1e-6);
        // Ambient: the base colour, so metals show under ambient light.
        assert_eq!(m.ambient, base);
        assert!((m.specular - Vec3::splat(0.04).lerp(base, 0.25)).length() < 1e-6);
        assert_eq!(m.shininess, 7.5); // (2 / 0.25^2 - 2) / 4
        assert_eq!(m.alpha, 0.5);
        assert_eq!(m.alpha_mode, AlphaMode::Blend);
        assert!(m.two_sided);
        assert_eq!(m.emission, Vec3::new(4.0, 2.0, 0.0));
        assert_eq!(roughness_to_shininess(1.0), 1.0);
        assert_eq!(roughness_to_shininess(0.0), 512.0);
    }

    #[test]
    fn metal_rough_maps_are_derived_per_texel() {
        let tex = |w: u32, texels: &[[u8; 4]], srgb: bool| TextureRef {
            data: Arc::new(TextureData {
                label: "t".into(),
                width: w,
                height: texels.len() as u32 / w,
                rgba8: texels.concat(),
            }),
            srgb,
            ..TextureRef::srgb(Arc::new(TextureData {
                label: String::new(),
                width: 1,
                height: 1,
                rgba8: vec![255; 4],
            }))
        };
        // Two texels: a red dielectric and a green metal, half occluded.
        let base = tex(2, &[[255, 0, 0, 255], [0, 255, 0, 128]], true);
        let mr = tex(2, &[[0, 255, 0, 255], [0, 0, 255, 255]], false);
        let ao = tex(2, &[[255, 0, 0, 255], [128, 0, 0, 255]], false);
        let inputs = MetalRoughInputs {
            base_texture: Some(&base),
            base: Vec3::ONE,
            dielectric: Vec3::splat(0.04),
            metallic: 1.0,
            roughness: 1.0,
            metallic_roughness: Some(&mr),
            occlusion: Some((&ao, 1.0)),
        };
        let maps = bake_metal_rough(&inputs).unwrap();
        let px = |t: &TextureRef, k: usize| t.data.rgba8[4 * k..4 * k + 4].to_vec();
        let s = |v: f64| texture::linear_to_srgb8(v);
        // Texel 0: m = 0, r = 1: diffuse = base, specular = F0, ambient = base.
        assert_eq!(px(&maps.diffuse, 0), [255, 0, 0, 255]);
        assert_eq!(px(&maps.specular, 0)[..3], [s(0.04); 3]);
        assert_eq!(px(&maps.ambient, 0), [255, 0, 0, 255]);
        // Texel 1: m = 1, r = 0: no diffuse, specular = base, ambient =
        // base * ao (128/255), alpha kept, gloss = 1 (the sharpest texel).
        assert_eq!(px(&maps.diffuse, 1), [0, 0, 0, 128]);
        assert_eq!(px(&maps.specular, 1), [0, 255, 0, 255]);
        assert_eq!(px(&maps.ambient, 1)[..3], [0, s(128.0 / 255.0), 0]);
        assert_eq!(maps.n_max, roughness_to_shininess(0.0));
        assert_eq!(
            px(&maps.specular, 0)[3],
            (roughness_to_shininess(1.0) / maps.n_max * 255.0).round() as u8
        );
        // Another UV set cannot be combined per texel.
        let mut other = mr.clone();
        other.uv_set = 1;
        let inputs = MetalRoughInputs {
            metallic_roughness: Some(&other),
            ..inputs
        };
        assert!(bake_metal_rough(&inputs).is_err());
    }

    #[test]
    fn unlit_materials_are_all_emission() {
        let mut doc = triangle_doc();
        doc["extensionsUsed"] = json!(["KHR_materials_unlit"]);
        doc["materials"] = json!([{
            "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.4, 0.2, 0.5], "metallicFactor": 1.0},
            "alphaMode": "BLEND",
            "extensions": {"KHR_materials_unlit": {}}
        }]);
        doc["meshes"][0]["primitives"][0]["material"] = json!(0);
        let scene = load_value(&doc).unwrap();
        let m = &scene.nodes[0].primitives[0].material;
        assert_eq!(m.emission, Vec3::new(0.8, 0.4, 0.2));
        assert_eq!(
            (m.ambient, m.diffuse, m.specular),
            (Vec3::ZERO, Vec3::ZERO, Vec3::ZERO)
        );
        assert_eq!(m.alpha, 0.5);
        assert!(m.specular_map.is_none());
    }

    #[test]
    fn ignored_extensions_say_what_is_lost() {
        assert!(lost_with("KHR_materials_clearcoat").contains("clear-coat"));
        assert!(lost_with("KHR_texture_basisu").contains("fallback"));
        assert_eq!(lost_with("EXT_unknown_thing"), "its effect");
        assert!(
            !SUPPORTED_EXTENSIONS
                .iter()
                .any(|e| lost_with(e) != "its effect")
        );
    }

    #[test]
    fn meshes_beyond_the_renderable_range_are_errors_naming_the_node() {
        for t in [1e38f64, -2e12] {
            let mut doc = triangle_doc();
            doc["nodes"][0]["translation"] = json!([t, 0.0, 0.0]);
            doc["nodes"][0]["name"] = json!("far");
            let e = load_value(&doc).unwrap_err().to_string();
            assert!(e.contains("node \"far\"") && e.contains("beyond"), "{e}");
        }
        // Parent and child scales multiply past the range: caught the same way.
        let mut doc = triangle_doc();
        doc["nodes"] = json!([{"children": [1], "scale": [1e30, 1e30, 1e30]},
                              {"mesh": 0, "scale": [1e30, 1e30, 1e30], "name": "huge"}]);
        doc["scenes"] = json!([{"nodes": [0]}]);
        let e = load_value(&doc).unwrap_err().to_string();
        assert!(e.contains("node \"huge\""), "{e}");
        // 10 km from the origin is fine.
        let mut doc = triangle_doc();
        doc["nodes"][0]["translation"] = json!([1e4, 0.0, -1e4]);
        load_value(&doc).unwrap();
    }

    #[test]
    fn strips_and_fans_become_lists_and_lines_are_rejected() {
        let mut doc = triangle_doc();
        // 3 vertices as a strip or fan: one triangle either way.
        for mode in [5, 6] {
            doc["meshes"][0]["primitives"][0]["mode"] = json!(mode);
            let scene = load_value(&doc).unwrap();
            assert_eq!(scene.nodes[0].primitives[0].mesh.0.indices.len(), 3);
        }
        assert_eq!(
            strip_to_list(&[0, 1, 2, 3, 4]),
            vec![0, 1, 2, 1, 3, 2, 2, 3, 4]
        );
        assert_eq!(fan_to_list(&[0, 1, 2, 3]), vec![1, 2, 0, 2, 3, 0]);
        for mode in [0, 1, 2, 3] {
            doc["meshes"][0]["primitives"][0]["mode"] = json!(mode);
            let e = load_err(&doc);
            assert!(
                e.contains("mesh 0 \"tri\", primitive 0") && e.contains("not supported"),
                "{e}"
            );
        }
    }

    #[test]
    fn bad_input_gives_located_errors() {
        let doc = triangle_doc();
        type Edit = Box<dyn Fn(&mut Value)>;
        let cases: Vec<(Edit, &str)> = vec![
            (
                Box::new(|d| d["accessors"][0]["count"] = json!(40)),
                "accessor 0 (mesh 0 \"tri\", primitive 0, POSITION): byte range 0..480 past buffer view 0 of 36 bytes",
            ),
            (
                Box::new(|d| d["bufferViews"][0]["byteLength"] = json!(400)),
                "buffer view 0 byte range 0..400 past buffer 0",
            ),
            (
                Box::new(|d| d["accessors"][0]["componentType"] = json!(5123)),
                "component type u16 is not allowed",
            ),
            (
                Box::new(|d| d["buffers"][0]["byteLength"] = json!(100)),
                "byteLength is 100",
            ),
            (
                Box::new(|d| d["buffers"][0]["uri"] = json!("missing.bin")),
                "missing.bin",
            ),
            (
                Box::new(|d| d["nodes"] = json!([{"mesh": 0, "children": [1]}, {"children": [0]}])),
                "cyclic",
            ),
            (
                Box::new(|d| d["nodes"] = json!([{"mesh": 0, "children": [0]}])),
                "cyclic",
            ),
            (
                Box::new(|d| {
                    d["nodes"] = json!([{"children": [2]}, {"children": [2]}, {"mesh": 0}])
                }),
                "two parents",
            ),
            (
                Box::new(|d| {
                    d["materials"] =
                        json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 3}}}]);
                    d["meshes"][0]["primitives"][0]["material"] = json!(0);
                }),
                "baseColorTexture.index: Index out of bounds",
            ),
            (
                Box::new(|d| d["meshes"][0]["primitives"][0]["indices"] = json!(7)),
                "meshes[0].primitives[0] uses accessor 7, but the file has 2",
            ),
            (
                Box::new(|d| {
                    d["images"] = json!([{"uri": "data:image/png;base64,iVBORw0KGgo="}]);
                    d["textures"] = json!([{"source": 0}]);
                    d["materials"] =
                        json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]);
                    d["meshes"][0]["primitives"][0]["material"] = json!(0);
                }),
                "image 0",
            ),
        ];
        for (edit, want) in cases {
            let mut d = doc.clone();
            edit(&mut d);
            let e = load_err(&d);
            assert!(e.contains(want), "want {want:?} in: {e}");
        }
        // Out-of-range index: the buffer holds 0, 1, 2; write 9 instead.
        let mut d = doc.clone();
        let mut bin = Vec::new();
        for c in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
            bin.extend_from_slice(&c.to_le_bytes());
        }
        for i in [0u16, 1, 9, 0] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
        d["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&bin)
        ));
        let e = load_err(&d);
        assert!(
            e.contains("index 9 at position 2 is past the vertex count 3"),
            "{e}"
        );
        // NaN position.
        bin[0..4].copy_from_slice(&f32::NAN.to_le_bytes());
        bin[40..42].copy_from_slice(&2u16.to_le_bytes());
        d["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(&bin)
        ));
        let e = load_err(&d);
        assert!(e.contains("non-finite") && e.contains("positions"), "{e}");
        // Invalid UTF-8 and invalid JSON.
        let e = load_gltf_slice(b"{\"asset\": \"\xff\"}", Path::new(FILE)).unwrap_err();
        assert!(
            e.to_string().starts_with(FILE) && e.to_string().contains("UTF-8"),
            "{e}"
        );
        let e = load_gltf_slice(b"{\"asset\": ", Path::new(FILE)).unwrap_err();
        assert!(e.to_string().contains("invalid glTF JSON"), "{e}");
    }

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn broken_glb_files_are_errors() {
        let glb = std::fs::read(samples().file("Box/glTF-Binary/Box.glb")).unwrap();
        let path = Path::new("virtual/box.glb");
        load_gltf_slice(&glb, path).unwrap();
        for cut in [5, 12, 16, 30, glb.len() / 2, glb.len() - 1] {
            let e = load_gltf_slice(&glb[..cut], path).unwrap_err().to_string();
            assert!(e.starts_with("virtual/box.glb: GLB"), "{cut}: {e}");
        }
        // Wrong total length field.
        let mut bad = glb.clone();
        bad[8..12].copy_from_slice(&((glb.len() + 4) as u32).to_le_bytes());
        let e = load_gltf_slice(&bad, path).unwrap_err().to_string();
        assert!(e.contains("header length"), "{e}");
        // A chunk length past the end: fix the header, enlarge chunk 0.
        let mut bad = glb.clone();
        bad[12..16].copy_from_slice(&(u32::MAX - 8).to_le_bytes());
        let e = load_gltf_slice(&bad, path).unwrap_err().to_string();
        assert!(e.contains("chunk 0"), "{e}");
        // The BIN chunk dropped: the buffer has nothing to refer to.
        let json_len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
        let mut short = glb[..20 + json_len].to_vec();
        let n = short.len() as u32;
        short[8..12].copy_from_slice(&n.to_le_bytes());
        let e = load_gltf_slice(&short, path).unwrap_err().to_string();
        assert!(e.contains("BIN chunk"), "{e}");
    }

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn default_camera_frames_the_bounds() {
        let scene = sample("Box", "glTF", "Box.gltf");
        let b = scene.bounds.unwrap();
        let (t, c) = frame_bounds(Some(b), DEFAULT_FOV_Y, 1.0);
        let d = (t.translation - b.center()).length();
        assert!((d - b.radius() / (DEFAULT_FOV_Y / 2.0).sin()).abs() < 1e-9);
        let forward = t.rotation * DVec3::NEG_Z;
        assert!((forward - (b.center() - t.translation).normalize()).length() < 1e-9);
        let Projection::Perspective { near, far, .. } = c.projection else {
            panic!()
        };
        assert!(near < d - b.radius() && far > d + b.radius());
        let mut world = World::new();
        let s = scene.spawn(
            &mut world,
            &SpawnOptions {
                default_camera: false,
                default_lights: false,
                aspect: 1.0,
            },
        );
        assert!(s.default_camera.is_none() && s.default_lights.is_empty());
        let s = scene.spawn(&mut world, &SpawnOptions::default());
        assert_eq!(s.default_lights.len(), 2);
        assert_eq!(
            world.resource::<SceneSettings>().ambient,
            Vec3::splat(DEFAULT_RIG_AMBIENT)
        );
    }

    #[test]
    fn texcoord_1_is_offered_as_the_lightmap_layout() {
        let corridor =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/corridor/corridor.gltf");
        let scene = load_gltf(&corridor).unwrap_or_else(|e| panic!("{e}"));
        let prims: Vec<_> = scene.nodes.iter().flat_map(|n| &n.primitives).collect();
        assert!(!prims.is_empty());
        for p in prims {
            let m = &p.mesh.0;
            assert!(m.uv1.is_some(), "{}", p.name);
            assert_eq!(m.lightmap_uv, Some(LightmapUv::Uv1), "{}", p.name);
            m.validate().unwrap();
        }
        // Without TEXCOORD_1 there is no lightmap layout (the baker
        // generates one).
        let scene = load_value(&triangle_doc()).unwrap();
        let m = &scene.nodes[0].primitives[0].mesh.0;
        assert_eq!((m.uv1.is_none(), m.lightmap_uv.is_none()), (true, true));
    }

    #[test]
    fn odd_documents_are_errors_not_panics() {
        let doc = triangle_doc();
        let edits: Vec<Value> = vec![
            json!({"nodes": [{"extensions": {"KHR_lights_punctual": {"light": 0}}}]}),
            json!({"extensions": {"KHR_lights_punctual": {"lights": [{"type": "spot"}]}}}),
            json!({"extensions": {"KHR_lights_punctual": {"lights": [{"type": "area"}]}}}),
            json!({"cameras": [{"type": "perspective"}], "nodes": [{"camera": 0}]}),
            json!({"cameras": [{"type": "fisheye"}]}),
            json!({"scene": 3}),
            json!({"scenes": [{"nodes": [0, 0]}]}),
            json!({"accessors": [{"componentType": 5126, "count": 100000000, "type": "VEC3"}]}),
            json!({"accessors": [{"bufferView": 0, "byteOffset": 4294967295u64, "componentType": 5126, "count": 3, "type": "VEC3"}]}),
            json!({"bufferViews": [{"buffer": 0, "byteOffset": 18446744073709551615u64, "byteLength": 36}]}),
            json!({"buffers": [{"byteLength": 42, "uri": "data:application/octet-stream;base64,@@@"}]}),
            json!({"buffers": [{"byteLength": 42, "uri": "/etc/passwd"}]}),
            json!({"buffers": [{"byteLength": 42}]}),
            json!({"asset": {"version": "1.0"}}),
        ];
        for edit in edits {
            let mut d = doc.clone();
            for (k, v) in edit.as_object().unwrap() {
                d[k] = v.clone();
            }
            let e = load_err(&d);
            assert!(!e.is_empty());
        }
    }
}
