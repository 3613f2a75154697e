//! Metal-rough textures as Phong maps: the base colour, metallic-roughness
//! and occlusion textures combined per texel into diffuse, specular (with
//! shininess in alpha) and ambient maps (docs/gltf.md, "Metals"), or, when
//! they cannot be combined, the metallic-roughness texture alone as a
//! specular map.
//!
//! Data comes from `materials` (the decoded textures of `textures` and the
//! material's factors); the baked maps go back to `materials`, into the
//! [`PhongMaterial`](phong_core::components::PhongMaterial).

use std::sync::Arc;

use glam::{Vec2, Vec3};

use phong_core::components::{TextureData, TextureRef};
use phong_core::texture;

use super::{SHININESS_RANGE, roughness_to_shininess};

/// What [`bake_metal_rough`] combines.
pub(super) struct MetalRoughInputs<'a> {
    /// `baseColorTexture` (sRGB), if any.
    pub(super) base_texture: Option<&'a TextureRef>,
    /// `baseColorFactor.rgb`.
    pub(super) base: Vec3,
    /// F0 of dielectrics.
    pub(super) dielectric: Vec3,
    /// `metallicFactor`.
    pub(super) metallic: f32,
    /// `roughnessFactor`.
    pub(super) roughness: f32,
    /// `metallicRoughnessTexture` (linear; G roughness, B metallic).
    pub(super) metallic_roughness: Option<&'a TextureRef>,
    /// `occlusionTexture` (linear, R) and its strength.
    pub(super) occlusion: Option<(&'a TextureRef, f32)>,
}

/// The three Phong maps of a metal-rough material, per texel.
pub(super) struct MetalRoughMaps {
    /// sRGB: `base (1 - m)`, alpha = base alpha.
    pub(super) diffuse: TextureRef,
    /// sRGB: `mix(F0, base, m)`, alpha (linear) = `n(r) / n_max`.
    pub(super) specular: TextureRef,
    /// sRGB: `base * ao`.
    pub(super) ambient: TextureRef,
    /// The material's shininess (with `gloss_from_specular_alpha`).
    pub(super) n_max: f32,
}

/// Bilinear sample of 8-bit texels at `uv` (repeat wrap), channels 0..1
/// (no colour decoding).
fn sample_rgba8(t: &TextureData, uv: Vec2) -> [f32; 4] {
    let (w, h) = (t.width as i64, t.height as i64);
    let x = uv.x * t.width as f32 - 0.5;
    let y = uv.y * t.height as f32 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let texel = |i: i64, j: i64| {
        let (i, j) = (i.rem_euclid(w) as usize, j.rem_euclid(h) as usize);
        let k = 4 * (j * t.width as usize + i);
        [0, 1, 2, 3].map(|c| t.rgba8[k + c] as f32 / 255.0)
    };
    let (x0, y0) = (x0 as i64, y0 as i64);
    let (a, b, c, d) = (
        texel(x0, y0),
        texel(x0 + 1, y0),
        texel(x0, y0 + 1),
        texel(x0 + 1, y0 + 1),
    );
    [0, 1, 2, 3].map(|k| {
        let top = a[k] + (b[k] - a[k]) * fx;
        let bottom = c[k] + (d[k] - c[k]) * fx;
        top + (bottom - top) * fy
    })
}

/// Derives the diffuse, specular and ambient maps of a metal-rough material
/// per texel (docs/gltf.md, "Metals"), on the grid of the base colour
/// texture (else the metallic-roughness texture, else the occlusion
/// texture); the other textures are sampled bilinearly at its texel centres.
/// All the textures must read the same UV set with the same transform (the
/// baked maps replace them in one slot layout); otherwise `Err` says why.
pub(super) fn bake_metal_rough(i: &MetalRoughInputs<'_>) -> Result<MetalRoughMaps, String> {
    let grid = bake_grid(i)?;
    let (w, h) = (grid.data.width, grid.data.height);
    let (shininess, texels) = sample_texels(i, w, h);
    let n_max = shininess.iter().copied().fold(SHININESS_RANGE.0, f32::max);
    let (diffuse, specular, ambient) = encode_maps(i.dielectric, texels, shininess, n_max);
    let map = |rgba8: Vec<u8>, what: &str| TextureRef {
        data: Arc::new(TextureData {
            label: format!("{} ({what})", grid.data.label),
            width: w,
            height: h,
            rgba8,
        }),
        uv_set: grid.uv_set,
        transform: grid.transform,
        srgb: true,
        sampler: grid.sampler,
    };
    Ok(MetalRoughMaps {
        diffuse: map(diffuse, "metal-rough diffuse"),
        specular: map(specular, "metal-rough specular"),
        ambient: map(ambient, "metal-rough ambient"),
        n_max,
    })
}

/// The texture whose texel grid the maps are baked on: the base colour
/// texture, else the metallic-roughness texture, else the occlusion texture;
/// `Err` when another one reads another UV set or transform.
fn bake_grid<'a>(i: &MetalRoughInputs<'a>) -> Result<&'a TextureRef, String> {
    let grid = i
        .base_texture
        .or(i.metallic_roughness)
        .or(i.occlusion.map(|(t, _)| t))
        .ok_or("no texture to bake")?;
    for (name, t) in [
        ("metallicRoughnessTexture", i.metallic_roughness),
        ("occlusionTexture", i.occlusion.map(|(t, _)| t)),
    ] {
        if let Some(t) = t
            && (t.uv_set != grid.uv_set || t.transform != grid.transform)
        {
            return Err(format!(
                "{name} reads another UV set or transform than the base colour texture, so they cannot be combined per texel"
            ));
        }
    }
    Ok(grid)
}

/// One texel of the grid: its linear base colour, alpha, metallic and
/// occlusion.
type Texel = (Vec3, f32, f32, f32);

/// The inputs at each texel centre of the `w x h` grid (a texture of the
/// grid's size is read texel by texel, another one sampled bilinearly): each
/// texel's shininess, and the [`Texel`].
fn sample_texels(i: &MetalRoughInputs<'_>, w: u32, h: u32) -> (Vec<f32>, Vec<Texel>) {
    let same = |t: &TextureRef| t.data.width == w && t.data.height == h;
    let at = |t: &TextureRef, k: usize, uv: Vec2| -> [f32; 4] {
        if same(t) {
            [0, 1, 2, 3].map(|c| t.data.rgba8[4 * k + c] as f32 / 255.0)
        } else {
            sample_rgba8(&t.data, uv)
        }
    };
    let to_linear: Vec<f32> = (0..256)
        .map(|c| texture::srgb_to_linear(c as f64 / 255.0) as f32)
        .collect();
    let decode = |v: f32| {
        // Exact for the grid's own texels (v = c / 255), interpolated in
        // between.
        let x = v.clamp(0.0, 1.0) * 255.0;
        let (lo, f) = (x.floor() as usize, x.fract());
        let hi = (lo + 1).min(255);
        to_linear[lo] + (to_linear[hi] - to_linear[lo]) * f
    };
    let n = (w * h) as usize;
    let mut shininess = Vec::with_capacity(n);
    let mut texels = Vec::with_capacity(n);
    for k in 0..n {
        let uv = Vec2::new(
            ((k % w as usize) as f32 + 0.5) / w as f32,
            ((k / w as usize) as f32 + 0.5) / h as f32,
        );
        let (base, alpha) = match i.base_texture {
            Some(t) => {
                let s = at(t, k, uv);
                (
                    i.base * Vec3::new(decode(s[0]), decode(s[1]), decode(s[2])),
                    s[3],
                )
            }
            None => (i.base, 1.0),
        };
        let (rough, metal) = match i.metallic_roughness {
            Some(t) => {
                let s = at(t, k, uv);
                (i.roughness * s[1], i.metallic * s[2])
            }
            None => (i.roughness, i.metallic),
        };
        let ao = match i.occlusion {
            Some((t, strength)) => 1.0 + strength * (at(t, k, uv)[0] - 1.0),
            None => 1.0,
        };
        shininess.push(roughness_to_shininess(rough));
        texels.push((base, alpha, metal, ao));
    }
    (shininess, texels)
}

/// The texels as the RGBA8 bytes of the sRGB diffuse (`base (1 - m)`, base
/// alpha), specular (`mix(F0, base, m)`, alpha `n / n_max`) and ambient
/// (`base * ao`) maps.
fn encode_maps(
    dielectric: Vec3,
    texels: Vec<Texel>,
    shininess: Vec<f32>,
    n_max: f32,
) -> (Vec<u8>, Vec<u8>, Vec<u8>) {
    let encode = |v: f32| texture::linear_to_srgb8(v.clamp(0.0, 1.0) as f64);
    let n = texels.len();
    let mut diffuse = Vec::with_capacity(4 * n);
    let mut specular = Vec::with_capacity(4 * n);
    let mut ambient = Vec::with_capacity(4 * n);
    for ((base, alpha, metal, ao), nt) in texels.into_iter().zip(shininess) {
        let d = base * (1.0 - metal);
        let s = dielectric.lerp(base, metal);
        let a = base * ao;
        diffuse.extend_from_slice(&[
            encode(d.x),
            encode(d.y),
            encode(d.z),
            (alpha * 255.0).round() as u8,
        ]);
        specular.extend_from_slice(&[
            encode(s.x),
            encode(s.y),
            encode(s.z),
            (nt / n_max * 255.0).round() as u8,
        ]);
        ambient.extend_from_slice(&[encode(a.x), encode(a.y), encode(a.z), 255]);
    }
    (diffuse, specular, ambient)
}

/// Bakes a metallic-roughness texture (G = roughness, B = metallic, linear)
/// into a linear specular map: rgb = `mix(dielectric, base, metallic)`,
/// alpha = `n(roughness) / n_max`. Returns the map, `n_max` (the material's
/// shininess, used with `gloss_from_specular_alpha`) and the mean metallic
/// (which scales the diffuse colour).
pub(super) fn bake_metallic_roughness(
    mr: &TextureRef,
    base: Vec3,
    dielectric: Vec3,
    metallic: f32,
    roughness: f32,
) -> (TextureRef, f32, f32) {
    let src = &mr.data;
    let texels = src.rgba8.chunks_exact(4);
    let n: Vec<f32> = texels
        .clone()
        .map(|t| roughness_to_shininess(roughness * t[1] as f32 / 255.0))
        .collect();
    let n_max = n.iter().cloned().fold(SHININESS_RANGE.0, f32::max);
    let mut rgba = Vec::with_capacity(src.rgba8.len());
    let mut metal_sum = 0.0f64;
    for (t, &nt) in texels.zip(&n) {
        let m = metallic * t[2] as f32 / 255.0;
        metal_sum += m as f64;
        let c = dielectric.lerp(base, m).clamp(Vec3::ZERO, Vec3::ONE) * 255.0;
        rgba.extend_from_slice(&[
            c.x.round() as u8,
            c.y.round() as u8,
            c.z.round() as u8,
            (nt / n_max * 255.0).round() as u8,
        ]);
    }
    let mean = (metal_sum / n.len().max(1) as f64) as f32;
    let data = TextureData {
        label: format!("{} (metallic-roughness as specular)", src.label),
        width: src.width,
        height: src.height,
        rgba8: rgba,
    };
    (
        TextureRef {
            data: Arc::new(data),
            uv_set: mr.uv_set,
            transform: mr.transform,
            srgb: false,
            sampler: mr.sampler,
        },
        n_max,
        mean,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metal_rough_maps_are_derived_per_texel() {
        let tex = |w: u32, texels: &[[u8; 4]], srgb: bool| TextureRef {
            data: Arc::new(TextureData {
                label: "t".into(),
                width: w,
                height: texels.len() as u32 / w,
                rgba8: texels.concat(),
            }),
            srgb,
            ..TextureRef::srgb(Arc::new(TextureData {
                label: String::new(),
                width: 1,
                height: 1,
                rgba8: vec![255; 4],
            }))
        };
        // Two texels: a red dielectric and a green metal, half occluded.
        let base = tex(2, &[[255, 0, 0, 255], [0, 255, 0, 128]], true);
        let mr = tex(2, &[[0, 255, 0, 255], [0, 0, 255, 255]], false);
        let ao = tex(2, &[[255, 0, 0, 255], [128, 0, 0, 255]], false);
        let inputs = MetalRoughInputs {
            base_texture: Some(&base),
            base: Vec3::ONE,
            dielectric: Vec3::splat(0.04),
            metallic: 1.0,
            roughness: 1.0,
            metallic_roughness: Some(&mr),
            occlusion: Some((&ao, 1.0)),
        };
        let maps = bake_metal_rough(&inputs).unwrap();
        let px = |t: &TextureRef, k: usize| t.data.rgba8[4 * k..4 * k + 4].to_vec();
        let s = |v: f64| texture::linear_to_srgb8(v);
        // Texel 0: m = 0, r = 1: diffuse = base, specular = F0, ambient = base.
        assert_eq!(px(&maps.diffuse, 0), [255, 0, 0, 255]);
        assert_eq!(px(&maps.specular, 0)[..3], [s(0.04); 3]);
        assert_eq!(px(&maps.ambient, 0), [255, 0, 0, 255]);
        // Texel 1: m = 1, r = 0: no diffuse, specular = base, ambient =
        // base * ao (128/255), alpha kept, gloss = 1 (the sharpest texel).
        assert_eq!(px(&maps.diffuse, 1), [0, 0, 0, 128]);
        assert_eq!(px(&maps.specular, 1), [0, 255, 0, 255]);
        assert_eq!(px(&maps.ambient, 1)[..3], [0, s(128.0 / 255.0), 0]);
        assert_eq!(maps.n_max, roughness_to_shininess(0.0));
        assert_eq!(
            px(&maps.specular, 0)[3],
            (roughness_to_shininess(1.0) / maps.n_max * 255.0).round() as u8
        );
        // Another UV set cannot be combined per texel.
        let mut other = mr.clone();
        other.uv_set = 1;
        let inputs = MetalRoughInputs {
            metallic_roughness: Some(&other),
            ..inputs
        };
        assert!(bake_metal_rough(&inputs).is_err());
    }
}
