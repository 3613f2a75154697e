//! Prepared objects: a drawn entity's mesh, material and transform turned
//! into what the frame rasterises and shades ([`Obj`]): camera-relative
//! positions and normals, screen triangles, the material in f64 with its
//! texture slots ([`PMat`]), and the surface at a pixel of one of its
//! triangles ([`Obj::surface`]).
//!
//! Where the data comes from: the `Mesh`, `PhongMaterial` and
//! `GlobalTransform` of each drawn entity, gathered by `scene`, and the
//! camera's `View`. Where it goes: the frame's passes and `fragment`, which
//! fills in each object's [`Lighting`] once the lights are known.

use std::sync::Arc;

use bevy_ecs::prelude::*;
use glam::{DVec2, DVec3, DVec4};
use phong_core::components::{AlphaMode, GlobalTransform, MeshData, PhongMaterial, ShadingMethod};
use phong_core::light_model::v3;
use phong_core::transform::normal_from_local;
use phong_core::view::View;

use crate::raster::{Screen, Tri, TriSetup};
use crate::shading::Surface;
use crate::textures::{SlotTex, TextureCache};

/// Interpolated normals shorter than this are ill-conditioned: masked.
const SHORT_NORMAL: f64 = 1e-3;

/// A material in f64 with its texture slots.
pub(crate) struct PMat {
    c_a: DVec3,
    c_d: DVec3,
    c_s: DVec3,
    emission: DVec3,
    pub(crate) shininess: f64,
    alpha: f64,
    pub(crate) mode: AlphaMode,
    diffuse: Option<SlotTex>,
    specular: Option<SlotTex>,
    emissive: Option<SlotTex>,
    /// The ambient map (c_a from it instead of the diffuse map).
    ambient: Option<SlotTex>,
    gloss_from_specular_alpha: bool,
}

impl PMat {
    /// `material` in f64, its texture slots decoded through `textures`.
    fn new(material: &PhongMaterial, textures: &mut TextureCache) -> PMat {
        PMat {
            c_a: v3(material.ambient),
            c_d: v3(material.diffuse),
            c_s: v3(material.specular),
            emission: v3(material.emission),
            shininess: material.shininess as f64,
            alpha: material.alpha as f64,
            mode: material.alpha_mode,
            diffuse: textures.slot(&material.diffuse_map),
            specular: textures.slot(&material.specular_map),
            emissive: textures.slot(&material.emission_map),
            ambient: textures.slot(&material.ambient_map),
            gloss_from_specular_alpha: material.gloss_from_specular_alpha,
        }
    }

    fn textured(&self) -> bool {
        self.diffuse.is_some()
            || self.specular.is_some()
            || self.emissive.is_some()
            || self.ambient.is_some()
    }
}

/// Light-only sums `[D, S]` per vertex or triangle (Gouraud, flat).
pub(crate) type Sums = [DVec3; 2];

/// How an object's lighting is evaluated.
pub(crate) enum Lighting {
    /// Per fragment.
    Phong,
    /// Per vertex, `[front, back]` sums (back only for two-sided materials),
    /// interpolated.
    Gouraud(Vec<[Sums; 2]>),
    /// Per drawn triangle, at its first vertex with the face normal (facing
    /// already applied), constant over the triangle.
    Flat(Vec<Sums>),
}

/// An entity ready to rasterise.
pub(crate) struct Obj {
    pub(crate) entity: Entity,
    mesh: Arc<MeshData>,
    pub(crate) mat: PMat,
    /// The effective shading method.
    pub(crate) method: ShadingMethod,
    /// Filled by [`Ctx::light_object`](crate::fragment::Ctx::light_object)
    /// once the lights are known.
    pub(crate) lighting: Lighting,
    pub(crate) two_sided: bool,
    pub(crate) pos: Vec<DVec3>,
    pub(crate) nrm: Vec<DVec3>,
    /// Drawn triangles (`None`: culled, degenerate or clipped away).
    pub(crate) tris: Vec<Option<Tri>>,
    /// View depth of the bounding sphere's centre (blend sorting).
    pub(crate) sort_depth: f64,
}

impl Obj {
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn prepare(
        entity: Entity,
        mesh: Arc<MeshData>,
        method: ShadingMethod,
        material: &PhongMaterial,
        global: &GlobalTransform,
        view: &View,
        textures: &mut TextureCache,
        screen: &Screen,
    ) -> Obj {
        let affine = global.0;
        let normal_matrix = normal_from_local(&affine);
        let mirrored = affine.matrix3.determinant() < 0.0;
        let cam = view.camera_position;
        let pos: Vec<DVec3> = mesh
            .positions
            .iter()
            .map(|p| affine.transform_point3(DVec3::from(p.map(f64::from))) - cam)
            .collect();
        let nrm: Vec<DVec3> = mesh
            .normals
            .iter()
            .map(|n| (normal_matrix * DVec3::from(n.map(f64::from))).normalize_or_zero())
            .collect();
        let clip: Vec<DVec4> = pos
            .iter()
            .map(|p| view.clip_from_relative * p.extend(1.0))
            .collect();
        let setup = TriSetup {
            clip: &clip,
            positions: &mesh.positions,
            normal_matrix,
            mirrored,
            two_sided: material.two_sided,
            screen,
            ndc_from_pixel: screen.ndc_from_pixel(),
        };
        let tris = mesh
            .indices
            .chunks_exact(3)
            .map(|t| setup.triangle([t[0], t[1], t[2]]))
            .collect();
        let (centre, _) = mesh.bounding_sphere();
        let centre = affine.transform_point3(DVec3::from(centre.map(f64::from))) - cam;
        let mat = PMat::new(material, textures);
        Obj {
            entity,
            mesh,
            mat,
            method,
            lighting: Lighting::Phong,
            two_sided: material.two_sided,
            pos,
            nrm,
            tris,
            sort_depth: centre.dot(view.forward),
        }
    }

    fn uv(&self, set: u8, idx: [u32; 3], b: DVec3) -> DVec2 {
        let uvs = match (&self.mesh.uv1, set) {
            (Some(uv1), 1) => uv1,
            _ => &self.mesh.uv0,
        };
        let t = idx.map(|i| DVec2::from(uvs[i as usize].map(f64::from)));
        t[0] * b.x + t[1] * b.y + t[2] * b.z
    }

    fn sample(&self, slot: &Option<SlotTex>, t: &Tri, bs: &[DVec3; 3]) -> DVec4 {
        let Some(slot) = slot else {
            return DVec4::ONE;
        };
        let uv = bs.map(|b| {
            let uv = self.uv(slot.uv_set, t.idx, b);
            (slot.transform * uv.extend(1.0)).truncate()
        });
        slot.mips
            .sample(uv[0], uv[1] - uv[0], uv[2] - uv[0], &slot.sampler)
    }

    /// The surface at pixel position `(px, py)` of triangle `t`. With
    /// `alpha_only`, only `alpha` is meaningful.
    pub(crate) fn surface(
        &self,
        t: &Tri,
        px: f64,
        py: f64,
        ortho_v: Option<DVec3>,
        alpha_only: bool,
    ) -> Surface {
        let b = t.bary(px, py);
        let bs = if self.mat.textured() {
            [b, t.bary(px + 1.0, py), t.bary(px, py + 1.0)]
        } else {
            [b; 3]
        };
        let vcol = self.vertex_colour(t, b);
        let tex_d = self.sample(&self.mat.diffuse, t, &bs) * vcol;
        let alpha = self.mat.alpha * tex_d.w;
        let m = &self.mat;
        if alpha_only {
            return Surface::alpha_only(alpha);
        }
        let tex_s = self.sample(&m.specular, t, &bs);
        let tex_e = self.sample(&m.emissive, t, &bs);
        let tex_a = match &m.ambient {
            Some(_) => self.sample(&m.ambient, t, &bs).truncate() * vcol.truncate(),
            None => tex_d.truncate(),
        };
        let [i0, i1, i2] = t.idx.map(|i| i as usize);
        let p = self.pos[i0] * b.x + self.pos[i1] * b.y + self.pos[i2] * b.z;
        let v = match ortho_v {
            Some(v) => v,
            None => (-p).normalize_or_zero(),
        };
        let (n, short_normal) = self.normal(t, b, v);
        Surface {
            p,
            n,
            v,
            c_a: m.c_a * tex_a,
            c_d: m.c_d * tex_d.truncate(),
            c_s: m.c_s * tex_s.truncate(),
            emission: m.emission * tex_e.truncate(),
            shininess: if m.gloss_from_specular_alpha {
                m.shininess * tex_s.w
            } else {
                m.shininess
            },
            alpha,
            short_normal,
        }
    }

    /// The interpolated vertex colour at barycentrics `b` (white without
    /// vertex colours).
    fn vertex_colour(&self, t: &Tri, b: DVec3) -> DVec4 {
        match &self.mesh.colors {
            Some(c) => {
                let v = t.idx.map(|i| DVec4::from(c[i as usize].map(f64::from)));
                v[0] * b.x + v[1] * b.y + v[2] * b.z
            }
            None => DVec4::ONE,
        }
    }

    /// The unit shading normal at barycentrics `b` (flipped on a back face;
    /// the face normal, else the view vector `v`, where it vanishes), and
    /// whether the interpolated normal was ill-conditioned.
    fn normal(&self, t: &Tri, b: DVec3, v: DVec3) -> (DVec3, bool) {
        let [i0, i1, i2] = t.idx.map(|i| i as usize);
        let mut n = self.nrm[i0] * b.x + self.nrm[i1] * b.y + self.nrm[i2] * b.z;
        if t.back {
            n = -n;
        }
        let len = n.length();
        // Exactly zero (a vertex without a normal) is the consistent face
        // normal fallback; merely short is ill-conditioned.
        let short_normal = len > 0.0 && len < SHORT_NORMAL;
        let n = if len > 0.0 && len.is_finite() {
            n / len
        } else if t.face != DVec3::ZERO {
            t.face
        } else {
            v
        };
        (n, short_normal)
    }
}
