//! Prepared objects: a drawn entity's mesh, material and transform turned
//! into what the frame rasterises and shades ([`Obj`]): camera-relative
//! positions and normals, screen triangles, the material in f64 with its
//! texture slots ([`PMat`]), and the surface at a pixel of one of its
//! triangles ([`Obj::surface`]).
//!
//! Where the data comes from: the `Mesh`, `PhongMaterial` and
//! `GlobalTransform` of each drawn entity, gathered by `frame`, and the
//! camera's `View`. Where it goes: the frame's passes and `fragment`, which
//! fills in each object's [`Lighting`] once the lights are known.

use std::sync::Arc;

use bevy_ecs::prelude::*;
use glam::{DMat3, DVec2, DVec3, DVec4};
use phong_core::components::{AlphaMode, GlobalTransform, MeshData, PhongMaterial, ShadingMethod};
use phong_core::light_model::v3;
use phong_core::transform::normal_from_local;
use phong_core::view::View;

use crate::raster::{Screen, Tri, clip_near_far};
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
        let ndc_from_pixel = screen.ndc_from_pixel();
        let tris = mesh
            .indices
            .chunks_exact(3)
            .map(|t| {
                let idx = [t[0], t[1], t[2]];
                let c = idx.map(|i| clip[i as usize]);
                let poly4 = clip_near_far(c);
                if poly4.len() < 3 {
                    return None;
                }
                let mut poly = [DVec2::ZERO; 5];
                let npoly = poly4.len().min(5);
                for (k, v) in poly4.iter().take(5).enumerate() {
                    poly[k] = screen.to_pixel(*v);
                }
                let mut area = 0.0;
                for k in 0..npoly {
                    let (a, b) = (poly[k], poly[(k + 1) % npoly]);
                    area += a.x * b.y - b.x * a.y;
                }
                if area == 0.0 || !area.is_finite() {
                    return None;
                }
                // Pixel y points down: counter-clockwise in NDC is a negative
                // pixel-space area.
                let ccw = area < 0.0;
                let front = ccw != mirrored;
                if !front && !material.two_sided {
                    return None;
                }
                let m = DMat3::from_cols(
                    DVec3::new(c[0].x, c[0].y, c[0].w),
                    DVec3::new(c[1].x, c[1].y, c[1].w),
                    DVec3::new(c[2].x, c[2].y, c[2].w),
                );
                if m.determinant() == 0.0 {
                    return None;
                }
                let a = m.inverse() * ndc_from_pixel;
                let rows = [a.row(0), a.row(1), a.row(2)];
                let lp = idx.map(|i| DVec3::from(mesh.positions[i as usize].map(f64::from)));
                let face_local = (lp[1] - lp[0]).cross(lp[2] - lp[0]).normalize_or_zero();
                let mut face = (normal_matrix * face_local).normalize_or_zero();
                if !front {
                    face = -face;
                }
                let (mut lo, mut hi) =
                    (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
                for p in &poly[..npoly] {
                    lo = lo.min(*p);
                    hi = hi.max(*p);
                }
                let clampi = |v: f64, lo: f64, hi: f64| v.clamp(lo, hi) as i64;
                Some(Tri {
                    idx,
                    rows,
                    z: DVec3::new(c[0].z, c[1].z, c[2].z),
                    w: DVec3::new(c[0].w, c[1].w, c[2].w),
                    face,
                    back: !front,
                    poly,
                    npoly,
                    x0: clampi((lo.x - 0.5).ceil(), 0.0, screen.w),
                    x1: clampi((hi.x - 0.5).floor(), -1.0, screen.w - 1.0),
                    y0: clampi((lo.y - 0.5).ceil(), 0.0, screen.h),
                    y1: clampi((hi.y - 0.5).floor(), -1.0, screen.h - 1.0),
                })
            })
            .collect();
        let (centre, _) = mesh.bounding_sphere();
        let centre = affine.transform_point3(DVec3::from(centre.map(f64::from))) - cam;
        let mat = PMat {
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
        };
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
        let vcol = match &self.mesh.colors {
            Some(c) => {
                let v = t.idx.map(|i| DVec4::from(c[i as usize].map(f64::from)));
                v[0] * b.x + v[1] * b.y + v[2] * b.z
            }
            None => DVec4::ONE,
        };
        let tex_d = self.sample(&self.mat.diffuse, t, &bs) * vcol;
        let alpha = self.mat.alpha * tex_d.w;
        let m = &self.mat;
        if alpha_only {
            return Surface {
                p: DVec3::ZERO,
                n: DVec3::ZERO,
                v: DVec3::ZERO,
                c_a: DVec3::ZERO,
                c_d: DVec3::ZERO,
                c_s: DVec3::ZERO,
                emission: DVec3::ZERO,
                shininess: 0.0,
                alpha,
                short_normal: false,
            };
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
}
