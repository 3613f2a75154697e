//! Spawning a loaded scene: [`GltfScene::spawn`] puts a [`GltfScene`] into a
//! `bevy_ecs` World, and [`load_gltf_into`] loads and spawns in one call.
//!
//! Data comes from a fully loaded [`GltfScene`] (`data`), so a failed load
//! never reaches the World. It goes into the World as one entity per node
//! (`Transform`, `Name`, `ChildOf`, `Camera`, `Light`) and one child entity
//! per primitive (`Mesh`, `PhongMaterial`), plus the default camera and
//! light rig of `viewer` when [`SpawnOptions`] asks for them; the entities
//! come back as [`SpawnedGltf`].

use std::path::Path;

use bevy_ecs::hierarchy::ChildOf;
use bevy_ecs::name::Name;
use bevy_ecs::prelude::*;
use glam::Vec3;

use phong_core::components::{SceneSettings, Transform};

use super::{
    DEFAULT_FOV_Y, DEFAULT_RIG_AMBIENT, GltfError, GltfScene, default_light_rig, frame_bounds,
    load_gltf,
};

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
    /// Node entities carrying a [`Camera`](phong_core::components::Camera)
    /// from the file.
    pub cameras: Vec<Entity>,
    /// Node entities carrying a [`Light`](phong_core::components::Light)
    /// from the file.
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

impl GltfScene {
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

/// Loads a glTF file and spawns it; on any error the World is left
/// unchanged.
pub fn load_gltf_into(
    path: &Path,
    world: &mut World,
    options: &SpawnOptions,
) -> Result<SpawnedGltf, GltfError> {
    Ok(load_gltf(path)?.spawn(world, options))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gltf::test_support::*;
    use serde_json::json;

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
}
