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
//!
//! The loader, in the order a load runs: `format` holds the serde types a
//! file is read into; `build` checks every value (with `check`, which names
//! the item and field of a bad one) and builds the meshes, textures and glTF
//! entries into the types of `loaded`; `spawn` puts a [`LoadedScene`] into a
//! World. `error` holds [`SceneError`]; this module holds the entry points
//! and the limits a file must stay within.
//!
//! [`StaticGeometry`]: phong_core::components::StaticGeometry
//! [`LightLayers`]: phong_core::lightmap::LightLayers

mod build;
mod check;
mod error;
mod format;
mod loaded;
mod spawn;

use std::path::Path;

use bevy_ecs::prelude::*;

use crate::gltf::GltfLoadOptions;
use build::Builder;
use format::SceneDef;

pub use error::SceneError;
pub use loaded::{
    GltfLightOverride, GltfMaterialOverride, LoadedScene, SceneCamera, SceneGltf, SceneLight,
    SceneMaterial, SceneObject,
};
pub use spawn::{SpawnedScene, SpawnedSceneGltf};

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

/// The name in `light_layers` of the base layer.
pub const BASE_LAYER_NAME: &str = "base";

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

#[cfg(test)]
mod test_support;

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use bevy_ecs::hierarchy::ChildOf;
    use glam::{DVec3, Vec3};

    use super::*;
    use crate::scene::test_support::*;
    use phong_core::components::{
        Camera, Light, LightKind, Mesh, PhongMaterial, RenderSettings, SceneSettings, Transform,
    };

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
