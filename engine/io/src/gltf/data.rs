//! The loaded scene as plain data: [`GltfScene`] and its nodes, primitives,
//! cameras and lights, and the [`Aabb`] of its bounds.
//!
//! Filled in by the loader (`load` and `nodes`, from the file's meshes,
//! materials, cameras and lights); read by [`GltfScene::spawn`] (`spawn`),
//! which puts it into a World, and by the viewer rules (`viewer`).

use std::path::PathBuf;

use glam::{DAffine3, DVec3, Vec3};

use phong_core::components::{Camera, Light, Mesh, PhongMaterial, Transform};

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

    pub(super) fn grow(this: &mut Option<Aabb>, p: DVec3) {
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

impl GltfScene {
    /// Whether any node has a camera.
    pub fn has_camera(&self) -> bool {
        self.nodes.iter().any(|n| n.camera.is_some())
    }

    /// Whether any node has a light.
    pub fn has_lights(&self) -> bool {
        self.nodes.iter().any(|n| n.light.is_some())
    }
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
    /// The Phong light (intensities converted with
    /// [`PHONG_PER_LUX`](super::PHONG_PER_LUX), then `extras.phong` applied).
    pub light: Light,
    /// Whether `extras.phong` set any parameter.
    pub from_extras: bool,
}
