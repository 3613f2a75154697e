//! glTF materials as Phong materials: metallic-roughness,
//! `KHR_materials_pbrSpecularGlossiness`, `KHR_materials_specular`,
//! emission, alpha and `KHR_materials_unlit`, then `extras.phong`
//! overrides (the table in `docs/gltf.md`).
//!
//! Data comes from the document's materials, with their textures from
//! `textures` (and, for metal-rough textures, per-texel maps from
//! `metal_rough`); each material is mapped once and goes, as a
//! [`PhongMaterial`], to the primitives `nodes` builds.

use std::sync::Arc;

use glam::Vec3;

use phong_core::components::{AlphaMode, PhongMaterial, TextureData, TextureRef};
use phong_core::texture;

use super::GltfError;
use super::extras::Extras;
use super::loader::{Loader, quoted};
use super::metal_rough::{MetalRoughInputs, bake_metal_rough, bake_metallic_roughness};

/// Shininess range the roughness conversion is clamped to.
pub const SHININESS_RANGE: (f32, f32) = (1.0, 512.0);

impl<'a> Loader<'a> {
    /// Maps a glTF material onto Phong (the table in `docs/gltf.md`).
    pub(super) fn material(
        &mut self,
        mat: &gltf::Material<'_>,
    ) -> Result<PhongMaterial, GltfError> {
        let Some(index) = mat.index() else {
            return Ok(PhongMaterial::default());
        };
        if let Some(done) = self.materials.get(&index) {
            return Ok(done.clone());
        }
        let at = format!("material {index}{}", quoted(mat.name()));
        let mut out = PhongMaterial::default();
        self.emission(mat, &at, &mut out)?;
        out.alpha_mode = self.alpha_mode(mat, &at)?;
        out.two_sided = mat.double_sided();
        if let Some(sg) = mat.pbr_specular_glossiness() {
            self.specular_glossiness(&sg, &at, &mut out)?;
        } else {
            self.metallic_roughness(mat, &at, &mut out)?;
        }
        if mat.unlit() {
            unlit(mat, &mut out);
        }
        self.material_extras(mat, &at, &mut out)?;
        self.materials.insert(index, out.clone());
        Ok(out)
    }

    /// The emission: `emissiveFactor` times
    /// `KHR_materials_emissive_strength`, and the emissive texture.
    fn emission(
        &mut self,
        mat: &gltf::Material<'_>,
        at: &str,
        out: &mut PhongMaterial,
    ) -> Result<(), GltfError> {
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
        Ok(())
    }

    /// `alphaMode`, with `alphaCutoff` (default 0.5) for MASK.
    fn alpha_mode(&self, mat: &gltf::Material<'_>, at: &str) -> Result<AlphaMode, GltfError> {
        Ok(match mat.alpha_mode() {
            gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
            gltf::material::AlphaMode::Mask => AlphaMode::Mask {
                cutoff: self.unit(
                    &format!("{at}.alphaCutoff"),
                    mat.alpha_cutoff().unwrap_or(0.5),
                )?,
            },
            gltf::material::AlphaMode::Blend => AlphaMode::Blend,
        })
    }

    /// `KHR_materials_pbrSpecularGlossiness`: the diffuse and specular
    /// colours as they are, glossiness as shininess, and their textures.
    fn specular_glossiness(
        &mut self,
        sg: &gltf::material::PbrSpecularGlossiness<'_>,
        at: &str,
        out: &mut PhongMaterial,
    ) -> Result<(), GltfError> {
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
            out.specular_map =
                Some(self.texture_ref(&info, true, &format!("{sat}.specularGlossinessTexture"))?);
            out.gloss_from_specular_alpha = true;
        }
        Ok(())
    }

    /// `pbrMetallicRoughness` (with `KHR_materials_specular`): diffuse
    /// `base (1 - metallic)`, specular `mix(F0, base, metallic)`, ambient
    /// `base`, roughness as shininess; metallic-roughness and occlusion
    /// textures become per-texel maps ([`Self::apply_metal_rough`]).
    fn metallic_roughness(
        &mut self,
        mat: &gltf::Material<'_>,
        at: &str,
        out: &mut PhongMaterial,
    ) -> Result<(), GltfError> {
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
            dielectric = self.khr_specular(&s, at, out)?;
            spec_maps = out.specular_map.is_some();
        }
        out.diffuse = base * (1.0 - metallic);
        out.specular = dielectric.lerp(base, metallic);
        out.shininess = roughness_to_shininess(roughness);
        // Metals keep their base colour under ambient light (the
        // diffuse colour of a metal is 0; docs/gltf.md).
        out.ambient = base;
        let mut mr = match pbr.metallic_roughness_texture() {
            Some(info) => {
                Some(self.texture_ref(&info, false, &format!("{pat}.metallicRoughnessTexture"))?)
            }
            None => None,
        };
        if spec_maps && mr.is_some() {
            log::warn!(
                "{}: {pat}.metallicRoughnessTexture: ignored (KHR_materials_specular textures take the specular map)",
                self.file
            );
            mr = None;
        }
        let occlusion = self.occlusion(mat, at)?;
        // (Unlit materials show the base colour as is: nothing to bake.)
        if !spec_maps && !mat.unlit() && (mr.is_some() || occlusion.is_some()) {
            let base_texture = out.diffuse_map.clone();
            let inputs = MetalRoughInputs {
                base_texture: base_texture.as_ref(),
                base,
                dielectric,
                metallic,
                roughness,
                metallic_roughness: mr.as_ref(),
                occlusion: occlusion.as_ref().map(|(t, s)| (t, *s)),
            };
            self.apply_metal_rough(&inputs, &pat, out);
        }
        Ok(())
    }

    /// `KHR_materials_specular`: returns the dielectric specular colour
    /// (`specularColorFactor * specularFactor`) and sets the specular map
    /// from its textures ([`combine_specular_maps`]).
    fn khr_specular(
        &mut self,
        s: &gltf::material::Specular<'_>,
        at: &str,
        out: &mut PhongMaterial,
    ) -> Result<Vec3, GltfError> {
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
        let dielectric = c * f;
        let colour_tex = match s.specular_color_texture() {
            Some(info) => {
                Some(self.texture_ref(&info, true, &format!("{sat}.specularColorTexture"))?)
            }
            None => None,
        };
        let weight_tex = match s.specular_texture() {
            Some(info) => {
                Some(self.texture_ref(&info, false, &format!("{sat}.specularTexture"))?)
            }
            None => None,
        };
        out.specular_map = combine_specular_maps(colour_tex, weight_tex, &self.file, &sat);
        Ok(dielectric)
    }

    /// `occlusionTexture` and its strength, if the material has one.
    fn occlusion(
        &mut self,
        mat: &gltf::Material<'_>,
        at: &str,
    ) -> Result<Option<(TextureRef, f32)>, GltfError> {
        Ok(match mat.occlusion_texture() {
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
        })
    }

    /// Replaces the material's maps with the per-texel ones of
    /// [`bake_metal_rough`]; when the textures cannot be combined, the
    /// metallic-roughness texture alone becomes the specular map
    /// ([`bake_metallic_roughness`]) and occlusion is ignored.
    fn apply_metal_rough(&self, inputs: &MetalRoughInputs<'_>, pat: &str, out: &mut PhongMaterial) {
        match bake_metal_rough(inputs) {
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
                if let Some(mr) = inputs.metallic_roughness {
                    let (map, n_max, mean_metallic) = bake_metallic_roughness(
                        mr,
                        inputs.base,
                        inputs.dielectric,
                        inputs.metallic,
                        inputs.roughness,
                    );
                    out.specular = Vec3::ONE;
                    out.shininess = n_max;
                    out.gloss_from_specular_alpha = true;
                    out.specular_map = Some(map);
                    out.diffuse = inputs.base * (1.0 - mean_metallic);
                }
            }
        }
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
}

/// KHR_materials_unlit: the base colour shown as is. A Phong material that
/// is all emission (base colour factor x texture); the base colour texture
/// stays the diffuse map only for its alpha (diffuse, ambient and specular
/// are 0, so no light changes the surface).
fn unlit(mat: &gltf::Material<'_>, out: &mut PhongMaterial) {
    let b = mat.pbr_metallic_roughness().base_color_factor();
    out.emission = Vec3::new(b[0], b[1], b[2]);
    out.emission_map = out.diffuse_map.clone();
    out.ambient = Vec3::ZERO;
    out.diffuse = Vec3::ZERO;
    out.specular = Vec3::ZERO;
    out.specular_map = None;
    out.gloss_from_specular_alpha = false;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gltf::test_support::*;
    use glam::DVec3;
    use serde_json::json;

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
}
