//! Spawning: [`LoadedScene::spawn`] puts a loaded scene into a `bevy_ecs`
//! World and returns the entities it made ([`SpawnedScene`]).
//!
//! Data comes from a [`LoadedScene`] (every value already valid, so nothing
//! here fails); it goes into the World as the components of
//! `phong_core::components`, the `ChildOf` hierarchy and the scene's
//! resources, and each glTF entry through `GltfScene::spawn` with its
//! material, light and camera overrides applied.

use std::collections::HashMap;

use bevy_ecs::hierarchy::ChildOf;
use bevy_ecs::name::Name;
use bevy_ecs::prelude::*;

use super::loaded::{LoadedScene, SceneGltf};
use crate::gltf::{SpawnOptions, SpawnedGltf};
use phong_core::auto_shading::AutoShading;
use phong_core::components::{Camera, Shading, StaticGeometry};

/// The entities spawned for one glTF entry.
#[derive(Clone, Debug)]
pub struct SpawnedSceneGltf {
    /// The parent entity of the file's roots (when the entry has a
    /// `transform`).
    pub root: Option<Entity>,
    /// The chosen camera's node entity, if the entry chose one.
    pub camera: Option<Entity>,
    /// What [`GltfScene::spawn`] created.
    ///
    /// [`GltfScene::spawn`]: crate::gltf::GltfScene::spawn
    pub spawned: SpawnedGltf,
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
    ///
    /// [`SceneSettings`]: phong_core::components::SceneSettings
    /// [`RenderSettings`]: phong_core::components::RenderSettings
    /// [`LightLayers`]: phong_core::lightmap::LightLayers
    /// [`GltfScene::spawn`]: crate::gltf::GltfScene::spawn
    pub fn spawn(&self, world: &mut World) -> SpawnedScene {
        let gltf_camera = self.gltf.iter().any(|g| g.camera.is_some());
        let mut scene_camera = self.camera.camera;
        scene_camera.active &= !gltf_camera;
        let camera = world
            .spawn((self.camera.transform, scene_camera, Name::new("camera")))
            .id();
        let mut by_name = HashMap::new();
        let objects = self.spawn_objects(world, &mut by_name);
        let lights = self.spawn_lights(world, &mut by_name);
        self.link_parents(world, &by_name);
        let options = SpawnOptions {
            default_camera: false,
            default_lights: false,
            aspect: self.render.width as f64 / self.render.height.max(1) as f64,
        };
        let gltf = self.gltf.iter().map(|g| g.spawn(world, &options)).collect();
        self.insert_resources(world);
        SpawnedScene {
            camera,
            objects,
            lights,
            by_name,
            gltf,
        }
    }

    /// Spawns every object with its optional components, named in
    /// `by_name`.
    fn spawn_objects(
        &self,
        world: &mut World,
        by_name: &mut HashMap<String, Entity>,
    ) -> Vec<Entity> {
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
        objects
    }

    /// Spawns every light, named in `by_name`.
    fn spawn_lights(
        &self,
        world: &mut World,
        by_name: &mut HashMap<String, Entity>,
    ) -> Vec<Entity> {
        let mut lights = Vec::with_capacity(self.lights.len());
        for l in &self.lights {
            let e = world
                .spawn((l.transform, l.light.clone(), Name::new(l.name.clone())))
                .id();
            by_name.insert(l.name.clone(), e);
            lights.push(e);
        }
        lights
    }

    /// Gives every object and light with a parent its `ChildOf`.
    fn link_parents(&self, world: &mut World, by_name: &HashMap<String, Entity>) {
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
    }

    /// Inserts the scene's resources, replacing existing ones (removing an
    /// automatic choice a previous scene left when this one has none).
    fn insert_resources(&self, world: &mut World) {
        world.insert_resource(self.settings);
        world.insert_resource(self.render);
        world.insert_resource(self.light_layers.clone());
        match self.auto_shading {
            Some(auto) => world.insert_resource(auto),
            None => {
                world.remove_resource::<AutoShading>();
            }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::SceneError;
    use crate::scene::test_support::*;
    use phong_core::components::Mesh;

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
}
