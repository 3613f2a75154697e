//! The structs the shaders read, laid out byte for byte as their WGSL
//! counterparts (`shaders/forward.wgsl`), with the codes they
//! carry: the view uniform, each object's transform and each material's
//! parameters. The light block's
//! structs are in [`crate::gather`], which packs them.
//!
//! Data comes from the active [`crate::view::View`], each object's
//! [`GlobalTransform`] and [`PhongMaterial`]; it goes to the renderer, which
//! uploads the bytes unchanged. Layout tests (`phong_render::shader`) hold
//! the Rust sizes and offsets against naga's reflection of the WGSL.

use bytemuck::{Pod, Zeroable};
use glam::{DMat3, DVec3, Mat4};

use crate::components::{AlphaMode, GlobalTransform, PhongMaterial, TextureRef};

/// Most Mixed lights whose light-block slots the shader can look up (a
/// uniform of `MAX_MIXED_LIGHTS / 4` vec4s, WGSL `MixedSlots`); Mixed lights
/// past it keep their baked diffuse but lose their per-fragment specular.
pub const MAX_MIXED_LIGHTS: u32 = 1024;
/// Slot-table value of a Mixed light not in the light block this frame.
pub const NO_SLOT: u32 = u32::MAX;

/// Tone-mapping code for none (shared with WGSL).
pub const TONE_MAP_NONE: u32 = 0;
/// Tone-mapping code for Reinhard (shared with WGSL).
pub const TONE_MAP_REINHARD: u32 = 1;

/// The view uniform (WGSL `ViewUniform`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ViewUniform {
    /// `clip_from_relative`, relative = world - camera position.
    pub clip_from_relative: [[f32; 4]; 4],
    /// Camera forward, world axes.
    pub forward: [f32; 3],
    /// 1 for an orthographic camera.
    pub orthographic: u32,
    /// Exposure.
    pub exposure: f32,
    /// Tone-mapping code.
    pub tone_mapping: u32,
    /// The view's top-left pixel in its target (a viewport's origin; 0 for
    /// a whole target): fragment positions minus this are view pixels.
    pub viewport_origin: [f32; 2],
    /// The camera's position relative to the renderer's origin (objects'
    /// transforms are origin-relative; the vertex stage subtracts this to
    /// make them camera-relative).
    pub origin_to_camera: [f32; 3],
    /// Padding.
    pub _pad2: f32,
}

/// An object's placement (WGSL `ObjectTransform`, one per object in the
/// object buffer, read per instance by the vertex stage): origin-relative
/// transform (the renderer's origin, near the camera and moved rarely) and
/// normal matrix.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ObjectTransform {
    /// Origin-relative `world_from_local`.
    pub world_from_local: [[f32; 4]; 4],
    /// Normal matrix, three columns padded to vec4.
    pub normal_from_local: [[f32; 4]; 3],
}

/// A material's parameters (WGSL `MaterialUniform`, one per distinct
/// material in the material buffer, shared by every object with the same
/// bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct MaterialUniform {
    /// c_a.
    pub ambient: [f32; 3],
    /// n.
    pub shininess: f32,
    /// c_d.
    pub diffuse: [f32; 3],
    /// Material alpha.
    pub alpha: f32,
    /// c_s.
    pub specular: [f32; 3],
    /// Mask cutoff.
    pub alpha_cutoff: f32,
    /// Emission.
    pub emission: [f32; 3],
    /// Padding.
    pub _pad: f32,
    /// Diffuse map UV transform row 0 (w = UV set).
    pub diffuse_uv_u: [f32; 4],
    /// Diffuse map UV transform row 1.
    pub diffuse_uv_v: [f32; 4],
    /// Specular map UV transform row 0 (w = UV set).
    pub specular_uv_u: [f32; 4],
    /// Specular map UV transform row 1.
    pub specular_uv_v: [f32; 4],
    /// Emission map UV transform row 0 (w = UV set).
    pub emission_uv_u: [f32; 4],
    /// Emission map UV transform row 1.
    pub emission_uv_v: [f32; 4],
    /// Ambient map UV transform row 0 (w = UV set).
    pub ambient_uv_u: [f32; 4],
    /// Ambient map UV transform row 1.
    pub ambient_uv_v: [f32; 4],
}

fn uv_rows(map: &Option<TextureRef>) -> ([f32; 4], [f32; 4]) {
    match map {
        None => ([1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]),
        Some(t) => {
            let m = t.transform.to_mat3();
            let set = if t.uv_set == 1 { 1.0 } else { 0.0 };
            (
                [m.x_axis.x, m.y_axis.x, m.z_axis.x, set],
                [m.x_axis.y, m.y_axis.y, m.z_axis.y, 0.0],
            )
        }
    }
}

impl ObjectTransform {
    /// The packed normal matrix of a world transform
    /// ([`crate::transform::normal_from_local`]), columns padded to vec4.
    pub fn pack_normal_matrix(global: &GlobalTransform) -> [[f32; 4]; 3] {
        let n: DMat3 = crate::transform::normal_from_local(&global.0);
        let col = |v: DVec3| [v.x as f32, v.y as f32, v.z as f32, 0.0];
        [col(n.x_axis), col(n.y_axis), col(n.z_axis)]
    }

    /// Packs a placement: `world_from_local` made relative to `origin` in
    /// f64, then narrowed; `normal_from_local` from
    /// [`Self::pack_normal_matrix`] (computed only when the transform
    /// changes).
    pub fn new(global: &GlobalTransform, origin: DVec3, normal_from_local: [[f32; 4]; 3]) -> Self {
        let mut rel = global.0;
        rel.translation -= origin;
        Self {
            world_from_local: Mat4::from(rel.as_affine3a()).to_cols_array_2d(),
            normal_from_local,
        }
    }
}

impl MaterialUniform {
    /// Packs a material.
    pub fn new(m: &PhongMaterial) -> Self {
        let (du, dv) = uv_rows(&m.diffuse_map);
        let (su, sv) = uv_rows(&m.specular_map);
        let (eu, ev) = uv_rows(&m.emission_map);
        let (au, av) = uv_rows(&m.ambient_map);
        Self {
            ambient: m.ambient.to_array(),
            shininess: m.shininess,
            diffuse: m.diffuse.to_array(),
            alpha: m.alpha,
            specular: m.specular.to_array(),
            alpha_cutoff: match m.alpha_mode {
                AlphaMode::Mask { cutoff } => cutoff,
                _ => 0.0,
            },
            emission: m.emission.to_array(),
            _pad: 0.0,
            diffuse_uv_u: du,
            diffuse_uv_v: dv,
            specular_uv_u: su,
            specular_uv_v: sv,
            emission_uv_u: eu,
            emission_uv_v: ev,
            ambient_uv_u: au,
            ambient_uv_v: av,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn object_transform_is_origin_relative_in_f64() {
        // 10 km from the origin, 1 mm from the camera: the relative offset
        // survives the narrowing to f32 exactly.
        let far = DVec3::new(10_000.0, 0.0, -10_000.0);
        let global = GlobalTransform(glam::DAffine3::from_translation(
            far + DVec3::new(0.001, 0.0, 0.0),
        ));
        let n = ObjectTransform::pack_normal_matrix(&global);
        let u = ObjectTransform::new(&global, far, n);
        assert!((u.world_from_local[3][0] - 0.001).abs() < 1e-9);
        assert_eq!(u.world_from_local[3][2], 0.0);
    }
}
