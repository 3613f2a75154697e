//! The frame's shading context ([`Ctx`]): the lights, ambient light,
//! exposure and tone mapping of the scene, with which it shades a prepared
//! object's fragment (its output colour, alpha and mask [`Layer`]) and
//! computes an object's per-vertex (Gouraud) or per-triangle (flat) light
//! sums.
//!
//! Where the data comes from: the lights that `scene` gathers from the
//! World, the settings and view that `frame` reads, and the fragment's
//! surface from `objects`. Where it goes: the frame's pixel buffer (colour,
//! blending, layers for `mask`).

use glam::DVec3;
use phong_core::components::{SceneSettings, ShadingMethod, ToneMapping};
use phong_core::light_model::ModelLight;
use phong_core::view::View;
use rayon::prelude::*;

use crate::objects::{Lighting, Obj};
use crate::pixels::Layer;
use crate::raster::Tri;
use crate::shading::{BitLayout, light_sums, shade};

/// Everything shading needs.
pub(crate) struct Ctx {
    lights: Vec<ModelLight>,
    ambient: DVec3,
    exposure: f64,
    tone: ToneMapping,
    pub(crate) ortho_v: Option<DVec3>,
    /// The camera's forward direction (camera-relative space).
    forward: DVec3,
    pub(crate) layout: BitLayout,
}

impl Ctx {
    /// The context of a frame: its `lights`, its `ambient` light, the
    /// exposure and tone mapping of `settings`, and the view vector rule of
    /// `view` (`-forward` everywhere for orthographic views).
    pub(crate) fn new(
        lights: Vec<ModelLight>,
        ambient: DVec3,
        settings: &SceneSettings,
        view: &View,
    ) -> Ctx {
        Ctx {
            layout: BitLayout {
                words: lights.len().div_ceil(64),
            },
            lights,
            ambient,
            exposure: settings.exposure as f64,
            tone: settings.tone_mapping,
            ortho_v: view.projection.is_orthographic().then_some(-view.forward),
            forward: view.forward,
        }
    }

    fn output(&self, i_tot: DVec3) -> DVec3 {
        let c = i_tot * self.exposure;
        let c = match self.tone {
            ToneMapping::None => c,
            ToneMapping::Reinhard => {
                let c = c.max(DVec3::ZERO);
                c / (DVec3::ONE + c)
            }
        };
        c.clamp(DVec3::ZERO, DVec3::ONE)
    }

    /// The view vector of Gouraud and flat shading at camera-relative `p`:
    /// `-forward` for orthographic views and at the eye.
    fn vertex_view(&self, p: DVec3) -> DVec3 {
        match self.ortho_v {
            Some(v) => v,
            None => (-p).try_normalize().unwrap_or(-self.forward),
        }
    }

    /// The per-vertex (Gouraud) or per-triangle (flat) light-only sums of an
    /// object, with the material's shininess n.
    pub(crate) fn light_object(&self, o: &Obj) -> Lighting {
        let n = o.mat.shininess;
        match o.method {
            ShadingMethod::Phong => Lighting::Phong,
            ShadingMethod::Gouraud => Lighting::Gouraud(
                (0..o.pos.len())
                    .into_par_iter()
                    .map(|i| {
                        let p = o.pos[i];
                        let v = self.vertex_view(p);
                        let nv = if o.nrm[i] == DVec3::ZERO { v } else { o.nrm[i] };
                        let front = light_sums(&self.lights, p, nv, v, n);
                        let back = if o.two_sided {
                            light_sums(&self.lights, p, -nv, v, n)
                        } else {
                            [DVec3::ZERO; 2]
                        };
                        [front, back]
                    })
                    .collect(),
            ),
            ShadingMethod::Flat => Lighting::Flat(
                o.tris
                    .par_iter()
                    .map(|t| {
                        let Some(t) = t else {
                            return [DVec3::ZERO; 2];
                        };
                        // The provoking vertex: the first in index order.
                        let p = o.pos[t.idx[0] as usize];
                        let v = self.vertex_view(p);
                        let nf = if t.face == DVec3::ZERO { v } else { t.face };
                        light_sums(&self.lights, p, nf, v, n)
                    })
                    .collect(),
            ),
        }
    }

    /// Shades a fragment: the output colour, its alpha, its layer, and
    /// whether its normal is ill-conditioned.
    pub(crate) fn fragment(
        &self,
        o: &Obj,
        oi: u32,
        ti: u32,
        t: &Tri,
        px: f64,
        py: f64,
    ) -> (DVec3, f64, Layer, bool) {
        let s = o.surface(t, px, py, self.ortho_v, false);
        let mut bits = vec![0u64; self.layout.len()];
        let sums = match &o.lighting {
            Lighting::Phong => None,
            Lighting::Gouraud(per_vertex) => {
                let b = t.bary(px, py);
                let side = t.back as usize;
                let [a0, a1, a2] = t.idx.map(|i| per_vertex[i as usize][side]);
                Some([0, 1].map(|k| a0[k] * b.x + a1[k] * b.y + a2[k] * b.z))
            }
            Lighting::Flat(per_tri) => Some(per_tri[ti as usize]),
        };
        if let Some([dsum, ssum]) = sums {
            // Lighting per vertex / triangle: no per-pixel lighting states,
            // and the interpolated normal is not used.
            let i_tot = s.emission + s.c_a * self.ambient + s.c_d * dsum + s.c_s * ssum;
            let layer = Layer {
                obj: oi,
                tri: ti,
                back: t.back,
                bits,
            };
            return (self.output(i_tot), s.alpha, layer, false);
        }
        let i_tot = shade(
            &self.lights,
            self.ambient,
            self.exposure,
            &s,
            self.layout,
            Some(&mut bits),
        );
        let layer = Layer {
            obj: oi,
            tri: ti,
            back: t.back,
            bits,
        };
        (self.output(i_tot), s.alpha, layer, s.short_normal)
    }
}
