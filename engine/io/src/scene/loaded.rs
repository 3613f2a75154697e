//! The loaded scene: a [`LoadedScene`] and the validated items it holds
//! (camera, materials, objects, lights, glTF entries with their overrides).
//!
//! `build` makes them from the file's serde types once every value is
//! checked, meshes are built and textures decoded; they go to `spawn`
//! ([`LoadedScene::spawn`]), or to a host that reads or edits them first.
//! Nothing here refers to a World.

use std::path::PathBuf;

use crate::gltf::GltfScene;
use phong_core::auto_shading::{AutoShading, AutoShadingBudget};
use phong_core::components::{
    Camera, Light, Mesh, PhongMaterial, RenderSettings, SceneSettings, ShadingMethod, Transform,
};
use phong_core::lightmap::{BakeSettings, LightLayers};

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
    ///
    /// [`StaticGeometry`]: phong_core::components::StaticGeometry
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
    ///
    /// [`StaticGeometry`]: phong_core::components::StaticGeometry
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
