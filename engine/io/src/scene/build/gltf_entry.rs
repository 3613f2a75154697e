//! glTF entries: one `gltf` item of a scene, its transform, chosen camera,
//! material overrides (by glTF material name) and light overrides (by node
//! name), checked, then the file loaded and the names found in it.
//!
//! Values come from `format`'s `GltfDef`; the file is read with the
//! importer of [`crate::gltf`] (paths relative to the scene file). The
//! entry goes to [`Builder::build`] as a [`SceneGltf`], spawned later by
//! `spawn`.

use std::collections::HashMap;
use std::path::Path;

use super::{Builder, PendingMaterial};
use crate::gltf::{self as gltf_import, GltfScene};
use crate::scene::check::At;
use crate::scene::format::{GltfDef, LightDef, LightKindDef, LightOverrideDef, NamedMap};
use crate::scene::{GltfLightOverride, GltfMaterialOverride, SceneError, SceneGltf};
use phong_core::components::{Light, LightKind};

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

/// A light override checked before its file is read: the node's name,
/// whether the glTF light keeps its own kind, and the new light.
type PendingLight = (String, bool, Light);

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

impl Builder<'_> {
    /// Validates one glTF entry, loads the file and resolves its overrides.
    pub(super) fn gltf(
        &self,
        index: usize,
        g: GltfDef,
        materials: &[PendingMaterial],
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
        let material_overrides = material_overrides(&at, &g.materials, materials, material_index)?;
        let light_overrides = self.light_overrides(&at, g.lights)?;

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
        check_material_overrides(&at, &scene, &material_overrides)?;
        let lights = resolve_light_overrides(&at, &scene, light_overrides)?;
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

    /// Checks each light override's node name (not empty, not given twice)
    /// and its values, as a scene light's; the glTF light's own kind is
    /// kept where the override gives none.
    fn light_overrides(
        &self,
        at: &At<'_>,
        overrides: NamedMap<LightOverrideDef>,
    ) -> Result<Vec<PendingLight>, SceneError> {
        let mut light_overrides: Vec<(String, bool, Light)> = Vec::new();
        for (name, l) in overrides.0 {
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
            let (_, light) = self.light(at, &def).map_err(|e| prefix_field(e, &field))?;
            light_overrides.push((name, keep_kind, light));
        }
        Ok(light_overrides)
    }
}

/// Checks each material override: a glTF material name (not empty, not
/// given twice) mapped to a scene material's name.
fn material_overrides(
    at: &At<'_>,
    overrides: &NamedMap<String>,
    materials: &[PendingMaterial],
    material_index: &HashMap<String, usize>,
) -> Result<Vec<GltfMaterialOverride>, SceneError> {
    let mut material_overrides = Vec::new();
    for (gm, sm) in &overrides.0 {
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
    Ok(material_overrides)
}

/// Checks that every overridden material is used by a primitive of the
/// loaded file.
fn check_material_overrides(
    at: &At<'_>,
    scene: &GltfScene,
    overrides: &[GltfMaterialOverride],
) -> Result<(), SceneError> {
    for o in overrides {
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
    Ok(())
}

/// Finds each light override's node in the loaded file and gives the
/// light the node's own kind where the override keeps it.
fn resolve_light_overrides(
    at: &At<'_>,
    scene: &GltfScene,
    light_overrides: Vec<PendingLight>,
) -> Result<Vec<GltfLightOverride>, SceneError> {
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
    Ok(lights)
}

#[cfg(test)]
mod tests {
    use bevy_ecs::hierarchy::ChildOf;
    use bevy_ecs::name::Name;
    use bevy_ecs::prelude::*;
    use glam::{DVec3, Vec3};

    use super::*;
    use crate::gltf::GltfError;
    use crate::scene::test_support::*;
    use crate::scene::{load_into, load_scene};
    use phong_core::components::{Camera, PhongMaterial, SceneSettings, Transform};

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
}
