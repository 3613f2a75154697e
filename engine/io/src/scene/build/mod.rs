//! Building: [`Builder::build`] turns the file's serde types into a
//! [`LoadedScene`], stage by stage (scene-wide items, materials, objects and
//! lights in one namespace, parents, meshes, textures, glTF entries, light
//! layers, shading per object).
//!
//! Data comes from a `format::SceneDef` (as written); every value is checked
//! (with `check::At`) before anything is built, textures and glTF files are
//! read last, and the result goes to the entry points of `scene` as a
//! [`LoadedScene`] or the first [`SceneError`].
//!
//! The stages of the items live beside this file: `settings` (camera,
//! settings, render and shading), `material` (materials and texture maps),
//! `mesh` (primitives and normals), `light`, `bake` (lightmaps and light
//! layers) and `gltf_entry` (glTF files and their overrides).

mod bake;
mod gltf_entry;
mod light;
mod material;
mod mesh;
mod settings;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::check::At;
use super::format::SceneDef;
use super::{LoadedScene, MAX_HIERARCHY_DEPTH, SceneError, SceneLight, SceneMaterial, SceneObject};
use crate::gltf::GltfLoadOptions;
use material::MapSpec;
use mesh::{MeshKey, NormalsKey};
use phong_core::auto_shading::AutoShadingBudget;
use phong_core::components::{Mesh, MeshData, PhongMaterial, TextureData, TextureRef};
use phong_core::texture;
use settings::ShadingChoice;

/// Builds a [`LoadedScene`] from the file's serde types: holds the scene
/// file's label (for errors), its folder (for relative paths) and the
/// options for the glTF files it names.
pub(super) struct Builder<'a> {
    pub(super) file: &'a str,
    pub(super) dir: PathBuf,
    pub(super) gltf: GltfLoadOptions,
}

impl Builder<'_> {
    fn at(&self, item: String) -> At<'_> {
        At {
            file: self.file,
            item,
        }
    }

    fn item_at(&self, kind: &str, index: usize, name: &str) -> At<'_> {
        self.at(if name.is_empty() {
            format!("{kind} #{index}")
        } else {
            format!("{kind} \"{name}\"")
        })
    }

    pub(super) fn build(&self, mut def: SceneDef, file: &Path) -> Result<LoadedScene, SceneError> {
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
}

#[cfg(test)]
mod tests {
    use crate::scene::MAX_HIERARCHY_DEPTH;
    use crate::scene::test_support::*;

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
}
