//! The frame: [`render_reference`] and its passes. It gathers the lights
//! and drawn entities of the World (`scene`), prepares the objects,
//! rasterises the opaque and alpha-masked ones (visibility first, then one
//! shading per pixel), blends the blended ones back to front, and builds
//! the discontinuity mask (`mask`).
//!
//! Where the data comes from: the ECS World (the active camera, lights,
//! drawn entities and settings; see the crate docs). Where it goes: a
//! [`ReferenceImage`], and for tests the nearest opaque (object, triangle)
//! of each pixel.

use bevy_ecs::prelude::*;
use glam::DVec3;
use phong_core::components::{AlphaMode, SceneSettings, ShadingMethod};
use phong_core::light_model::v3;
use phong_core::view::View;
use rayon::prelude::*;

use crate::ALPHA_EPS;
use crate::fragment::Ctx;
use crate::image::{ReferenceError, ReferenceImage};
use crate::mask::{edge_segments, mark_edges, neighbour_mask};
use crate::objects::Obj;
use crate::pixels::{NONE, Px};
use crate::raster::{Screen, raster};
use crate::scene::{gather_lights, gather_objects};

/// Rows per parallel band.
const BAND: usize = 4;

/// Triangles (object, triangle) overlapping each band of rows, in draw order.
fn bin(objs: &[Obj], order: &[usize], bands: usize) -> Vec<Vec<(u32, u32)>> {
    let mut bins = vec![Vec::new(); bands];
    for &oi in order {
        for (ti, t) in objs[oi].tris.iter().enumerate() {
            let Some(t) = t else { continue };
            if t.x0 > t.x1 || t.y0 > t.y1 {
                continue;
            }
            let (b0, b1) = (t.y0 as usize / BAND, t.y1 as usize / BAND);
            for band in &mut bins[b0..=b1] {
                band.push((oi as u32, ti as u32));
            }
        }
    }
    bins
}

/// Renders the world on the CPU in f64 (see the crate docs for what is read
/// and the conventions). `width` and `height` must be non-zero. Each object
/// is shaded with [`effective_shading`] of the [`RenderSettings`] resource
/// (default if absent) and its [`Shading`] component.
///
/// [`effective_shading`]: phong_core::components::effective_shading
/// [`RenderSettings`]: phong_core::components::RenderSettings
/// [`Shading`]: phong_core::components::Shading
pub fn render_reference(
    world: &mut World,
    width: u32,
    height: u32,
) -> Result<ReferenceImage, ReferenceError> {
    render_reference_with(world, width, height, None)
}

/// [`render_reference`], with `Some(method)` shading every object with
/// `method` (whatever the settings and components say).
pub fn render_reference_with(
    world: &mut World,
    width: u32,
    height: u32,
    method: Option<ShadingMethod>,
) -> Result<ReferenceImage, ReferenceError> {
    render_frame(world, width, height, method).map(|(img, _)| img)
}

/// The renderer; also returns the (object, triangle) of the nearest opaque
/// fragment of each pixel (`NONE` where there is none), for tests.
pub(crate) fn render_frame(
    world: &mut World,
    width: u32,
    height: u32,
    method: Option<ShadingMethod>,
) -> Result<(ReferenceImage, Vec<(u32, u32)>), ReferenceError> {
    let view = View::from_world(world, width, height).ok_or(ReferenceError::NoCamera)?;
    let settings = world
        .get_resource::<SceneSettings>()
        .copied()
        .unwrap_or_default();
    // Lights (static ones scaled by their layer's run-time weight).
    let (ambient, lights) = gather_lights(world, v3(settings.ambient), view.camera_position);
    // Objects, in entity order.
    let screen = Screen {
        w: width as f64,
        h: height as f64,
    };
    let mut objs = gather_objects(world, method, &view, &screen)?;
    let ctx = Ctx::new(lights, ambient, &settings, &view);
    for o in &mut objs {
        o.lighting = ctx.light_object(o);
    }

    let mut frame = Frame::new(width, height, &settings);
    frame.draw_opaque(&objs, &ctx);
    frame.shade_opaque(&objs, &ctx);
    frame.draw_blended(&objs, &ctx);
    let (w, h) = (frame.w, frame.h);
    mark_edges(&mut frame.px, w, &edge_segments(&objs, &view, &screen));
    let mask = neighbour_mask(&objs, ctx.layout, &frame.px, w, h);
    Ok(frame.finish(width, height, mask))
}

/// The frame's pixels, row-major, `w` by `h`, drawn in bands of [`BAND`]
/// rows in parallel.
struct Frame {
    px: Vec<Px>,
    w: usize,
    h: usize,
    bands: usize,
}

impl Frame {
    /// Every pixel empty: the clamped background colour, no fragment.
    fn new(width: u32, height: u32, settings: &SceneSettings) -> Frame {
        let (w, h) = (width as usize, height as usize);
        let bands = h.div_ceil(BAND);
        let background = v3(settings.background).clamp(DVec3::ZERO, DVec3::ONE);
        let px = vec![
            Px {
                depth: 0.0,
                obj: NONE,
                tri: NONE,
                cut_depth: f64::NEG_INFINITY,
                color: background,
                layers: Vec::new(),
                marked: false,
            };
            w * h
        ];
        Frame { px, w, h, bands }
    }

    /// Opaque and masked objects: visibility (the nearest fragment that
    /// passes its alpha cutoff), and the depth of fragments near the cutoff.
    fn draw_opaque(&mut self, objs: &[Obj], ctx: &Ctx) {
        let w = self.w;
        let opaque: Vec<usize> = (0..objs.len())
            .filter(|&i| objs[i].mat.mode != AlphaMode::Blend)
            .collect();
        let bins = bin(objs, &opaque, self.bands);
        self.px
            .par_chunks_mut(BAND * w)
            .zip(bins.par_iter())
            .enumerate()
            .for_each(|(band, (rows, list))| {
                let y_base = (band * BAND) as i64;
                let y_end = y_base + (rows.len() / w) as i64 - 1;
                for &(oi, ti) in list {
                    let o = &objs[oi as usize];
                    let t = o.tris[ti as usize].as_ref().unwrap();
                    let cutoff = match o.mat.mode {
                        AlphaMode::Mask { cutoff } => Some(cutoff as f64),
                        _ => None,
                    };
                    raster(t, rows, w, y_base, y_end, |pxf, pyf, z, p| {
                        if let Some(cutoff) = cutoff {
                            let alpha = o.surface(t, pxf, pyf, ctx.ortho_v, true).alpha;
                            if (alpha - cutoff).abs() < ALPHA_EPS {
                                p.cut_depth = p.cut_depth.max(z);
                            }
                            if alpha < cutoff {
                                return;
                            }
                        }
                        p.depth = z;
                        p.obj = oi;
                        p.tri = ti;
                    });
                }
            });
    }

    /// Opaque shading: one fragment per pixel, its first layer; pixels whose
    /// near-cutoff fragment is not hidden are masked.
    fn shade_opaque(&mut self, objs: &[Obj], ctx: &Ctx) {
        self.px
            .par_chunks_mut(self.w)
            .enumerate()
            .for_each(|(y, row)| {
                for (x, p) in row.iter_mut().enumerate() {
                    if p.cut_depth > f64::NEG_INFINITY && p.cut_depth >= p.depth {
                        p.marked = true;
                    }
                    if p.obj == NONE {
                        continue;
                    }
                    let o = &objs[p.obj as usize];
                    let t = o.tris[p.tri as usize].as_ref().unwrap();
                    let (c, _, layer, short) =
                        ctx.fragment(o, p.obj, p.tri, t, x as f64 + 0.5, y as f64 + 0.5);
                    p.color = c;
                    p.layers.push(layer);
                    p.marked |= short;
                }
            });
    }

    /// Blended objects, back to front (ties in entity order), each blended
    /// over the pixels it covers in front of the opaque depth.
    fn draw_blended(&mut self, objs: &[Obj], ctx: &Ctx) {
        let w = self.w;
        for oi in blend_order(objs) {
            let bins = bin(objs, &[oi], self.bands);
            let o = &objs[oi];
            self.px
                .par_chunks_mut(BAND * w)
                .zip(bins.par_iter())
                .enumerate()
                .for_each(|(band, (rows, list))| {
                    let y_base = (band * BAND) as i64;
                    let y_end = y_base + (rows.len() / w) as i64 - 1;
                    for &(_, ti) in list {
                        let t = o.tris[ti as usize].as_ref().unwrap();
                        raster(t, rows, w, y_base, y_end, |pxf, pyf, _, p| {
                            let (src, alpha, layer, short) =
                                ctx.fragment(o, oi as u32, ti, t, pxf, pyf);
                            let a = alpha.clamp(0.0, 1.0);
                            p.color = src * a + p.color * (1.0 - a);
                            p.layers.push(layer);
                            p.marked |= short;
                        });
                    }
                });
        }
    }

    /// The image with its `mask`, and the nearest opaque (object, triangle)
    /// of each pixel.
    fn finish(self, width: u32, height: u32, mask: Vec<bool>) -> (ReferenceImage, Vec<(u32, u32)>) {
        let px = self.px;
        let image = ReferenceImage {
            width,
            height,
            color: px.iter().map(|p| p.color.to_array()).collect(),
            covered: px.iter().map(|p| !p.layers.is_empty()).collect(),
            mask,
        };
        (image, px.iter().map(|p| (p.obj, p.tri)).collect())
    }
}

/// The blended objects, back to front: farther view depth first, ties in
/// entity order.
fn blend_order(objs: &[Obj]) -> Vec<usize> {
    let mut blend: Vec<usize> = (0..objs.len())
        .filter(|&i| objs[i].mat.mode == AlphaMode::Blend)
        .collect();
    blend.sort_by(|&a, &b| {
        objs[b]
            .sort_depth
            .total_cmp(&objs[a].sort_depth)
            .then(objs[a].entity.cmp(&objs[b].entity))
    });
    blend
}
