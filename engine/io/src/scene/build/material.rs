//! Materials and their texture maps: a material's values checked against
//! the component's rules, each map's path, UV set, transform and sampler
//! checked into a [`MapSpec`], loaded only once the whole scene validates.
//!
//! Values come from `format`'s `MaterialDef` and `MapDef`; they go to
//! [`Builder::build`] as the [`PhongMaterial`] of a `SceneMaterial` and the
//! maps it still has to load, which [`Builder::load_textures`] reads
//! (relative to the scene file, one decode per file) into their slots.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

use glam::{Vec2, Vec3};

use super::{Builder, PendingMaterial};
use crate::scene::SceneError;
use crate::scene::check::{At, rad};
use crate::scene::format::{AlphaModeDef, MapDef, MaterialDef, NamedMap};
use phong_core::components::{AlphaMode, PhongMaterial, TextureData, TextureRef, UvTransform};
use phong_core::texture;
use phong_core::validate;

/// A validated texture slot, not yet loaded.
pub(super) struct MapSpec {
    field: &'static str,
    path: String,
    uv_set: u8,
    transform: UvTransform,
    srgb: bool,
    sampler: phong_core::components::SamplerSettings,
}

impl At<'_> {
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

impl Builder<'_> {
    /// Checks every material's name (not empty, not used twice) and values,
    /// in file order; returns them with the index of each name.
    pub(super) fn materials(
        &self,
        defs: &NamedMap<MaterialDef>,
    ) -> Result<(Vec<PendingMaterial>, HashMap<String, usize>), SceneError> {
        let mut materials: Vec<(String, PhongMaterial, Vec<MapSpec>)> = Vec::new();
        let mut material_index: HashMap<String, usize> = HashMap::new();
        for (i, (name, m)) in defs.0.iter().enumerate() {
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
        Ok((materials, material_index))
    }

    /// Loads every material's maps into their slots (paths relative to the
    /// scene file; a file named twice is decoded once).
    pub(super) fn load_textures(
        &self,
        materials: &mut [PendingMaterial],
    ) -> Result<(), SceneError> {
        let mut cache: HashMap<PathBuf, Arc<TextureData>> = HashMap::new();
        for (name, material, maps) in materials {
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
        Ok(())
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
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::sync::Arc;

    use super::*;
    use crate::scene::test_support::*;
    use crate::scene::{load_scene, parse_scene_str};
    use phong_core::components::TextureRef;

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
    fn rejects_negative_shininess() {
        assert_invalid(&material("shininess: -1"), MAT, "shininess");
        assert!(parse(&material("shininess: 0")).is_ok());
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
    fn rejects_uv_set_not_0_or_1() {
        assert_invalid(
            &material("specular_map: (path: \"x.png\", uv_set: 2)"),
            MAT,
            "specular_map.uv_set",
        );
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
}
