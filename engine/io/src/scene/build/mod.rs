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
//! `names` (the namespace of objects and lights, and their parents), `mesh`
//! (primitives and normals), `light`, `bake` (lightmaps and light layers)
//! and `gltf_entry` (glTF files and their overrides).

mod bake;
mod gltf_entry;
mod light;
mod material;
mod mesh;
mod names;
mod settings;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::check::At;
use super::format::{LightDef, ObjectDef, SceneDef};
use super::{LoadedScene, SceneError, SceneLight, SceneMaterial, SceneObject};
use crate::gltf::GltfLoadOptions;
use material::MapSpec;
use mesh::{MeshKey, NormalsKey};
use names::Node;
use phong_core::auto_shading::AutoShadingBudget;
use phong_core::components::{Light, Mesh, PhongMaterial, ShadingMethod, Transform};

/// Builds a [`LoadedScene`] from the file's serde types: holds the scene
/// file's label (for errors), its folder (for relative paths) and the
/// options for the glTF files it names.
pub(super) struct Builder<'a> {
    pub(super) file: &'a str,
    pub(super) dir: PathBuf,
    pub(super) gltf: GltfLoadOptions,
}

/// A material as checked: its name, the material (no maps yet) and the
/// maps still to load.
type PendingMaterial = (String, PhongMaterial, Vec<MapSpec>);

/// An object's checked parts: its mesh key (primitive and normals), its
/// transform and the index of its material, if it names one.
type ObjectParts = ((MeshKey, NormalsKey), Transform, Option<usize>);

/// An object's shading: its own method, or its own budget for the
/// automatic choice (neither: the scene's).
type ObjectShading = (Option<ShadingMethod>, Option<AutoShadingBudget>);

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
        let (mut materials, material_index) = self.materials(&def.materials)?;

        // Objects and lights share one namespace.
        let mut names: HashMap<String, Node> = HashMap::new();
        let object_parts = self.object_parts(&def.objects, &mut names, &material_index)?;
        let lights = self.lights(&def.lights, &mut names)?;

        // Parents: known names, no cycles, bounded depth.
        self.check_parents(&def.objects, &def.lights, &names)?;

        // Meshes (shared per distinct primitive and normals option),
        // validated.
        let object_meshes = self.meshes(&def.objects, &object_parts)?;

        // Textures, relative to the scene file; one decode per file.
        self.load_textures(&mut materials)?;

        // glTF files last: every scene value is valid by now.
        let mut gltf = Vec::with_capacity(gltf_defs.len());
        let mut camera_chosen_by: Option<String> = None;
        for (i, g) in gltf_defs.into_iter().enumerate() {
            let entry = self.gltf(i, g, &materials, &material_index, &mut camera_chosen_by)?;
            gltf.push(entry);
        }
        let light_layers = self.light_layers(layer_weights, &lights, &gltf)?;
        let object_shading = self.object_shading(&def.objects, auto_override)?;

        let objects = scene_objects(
            &def.objects,
            object_parts,
            object_meshes,
            object_shading,
            &materials,
        );
        let lights = scene_lights(&def.lights, lights);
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

    /// Checks each object's name (claimed in `names`), mesh, normals,
    /// transform and material name, in file order.
    fn object_parts(
        &self,
        objects: &[ObjectDef],
        names: &mut HashMap<String, Node>,
        material_index: &HashMap<String, usize>,
    ) -> Result<Vec<ObjectParts>, SceneError> {
        let mut object_parts = Vec::new();
        for (i, o) in objects.iter().enumerate() {
            let at = self.item_at("object", i, &o.name);
            names::claim(&at, names, &o.name, Node::Object(i))?;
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
        Ok(object_parts)
    }

    /// Checks each light's name (claimed in `names`) and values, in file
    /// order.
    fn lights(
        &self,
        lights: &[LightDef],
        names: &mut HashMap<String, Node>,
    ) -> Result<Vec<(Transform, Light)>, SceneError> {
        let mut out = Vec::new();
        for (i, l) in lights.iter().enumerate() {
            let at = self.item_at("light", i, &l.name);
            names::claim(&at, names, &l.name, Node::Light(i))?;
            out.push(self.light(&at, l)?);
        }
        Ok(out)
    }
}

/// The scene's objects: each object's file values with its checked parts,
/// mesh and shading, and its material (the default when it names none).
fn scene_objects(
    objects: &[ObjectDef],
    parts: Vec<ObjectParts>,
    meshes: Vec<Mesh>,
    shading: Vec<ObjectShading>,
    materials: &[PendingMaterial],
) -> Vec<SceneObject> {
    objects
        .iter()
        .zip(parts)
        .zip(meshes)
        .zip(shading)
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
        .collect()
}

/// The scene's lights: each light's name and parent with its checked
/// transform and component.
fn scene_lights(lights: &[LightDef], built: Vec<(Transform, Light)>) -> Vec<SceneLight> {
    lights
        .iter()
        .zip(built)
        .map(|(l, (transform, light))| SceneLight {
            name: l.name.clone(),
            transform,
            light,
            parent: l.parent.clone(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use crate::scene::test_support::*;

    #[test]
    fn rejects_unknown_material() {
        let m = assert_invalid(
            &object("mesh: Cube(size: 1), material: \"gold\""),
            OBJ,
            "material",
        );
        assert!(m.contains("\"gold\""), "{m}");
    }
}
