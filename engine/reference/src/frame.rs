//! The frame: [`render_reference`] and its passes. It gathers the lights
//! and drawn entities of the World, prepares the objects, rasterises the
//! opaque and alpha-masked ones (visibility first, then one shading per
//! pixel), blends the blended ones back to front, and builds the
//! discontinuity mask.
//!
//! Where the data comes from: the ECS World (the active camera, lights,
//! drawn entities and settings; see the crate docs). Where it goes: a
//! [`ReferenceImage`], and for tests the nearest opaque (object, triangle)
//! of each pixel.

use std::collections::HashMap;

use bevy_ecs::prelude::*;
use glam::{DVec2, DVec3};
use phong_core::components::{
    AlphaMode, GlobalTransform, Light, Mesh, PhongMaterial, RenderSettings, SceneSettings, Shading,
    ShadingMethod, effective_shading,
};
use phong_core::light_model::{ModelLight, v3};
use phong_core::lightmap::LayerWeights;
use phong_core::view::View;
use rayon::prelude::*;

use crate::fragment::Ctx;
use crate::image::{ReferenceError, ReferenceImage};
use crate::mask::{Layer, clip_segment, distance_to_segment, segment_row_span, share_vertex};
use crate::objects::Obj;
use crate::raster::{Screen, raster};
use crate::shading::BitLayout;
use crate::textures::TextureCache;
use crate::{ALPHA_EPS, EDGE_RADIUS};

/// Rows per parallel band.
const BAND: usize = 4;
/// "No object / triangle".
const NONE: u32 = u32::MAX;

/// One pixel of the frame: its nearest opaque fragment, its colour so far,
/// its fragment stack and whether it is already masked.
#[derive(Clone)]
pub(crate) struct Px {
    pub(crate) depth: f64,
    pub(crate) obj: u32,
    pub(crate) tri: u32,
    /// Largest depth of an alpha-masked fragment near its cutoff.
    pub(crate) cut_depth: f64,
    pub(crate) color: DVec3,
    pub(crate) layers: Vec<Layer>,
    pub(crate) marked: bool,
}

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

/// Renders the world on the CPU in f64 (see the module docs for what is read
/// and the conventions). `width` and `height` must be non-zero. Each object
/// is shaded with [`effective_shading`] of the [`RenderSettings`] resource
/// (default if absent) and its [`Shading`] component.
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
    let render_settings = world
        .get_resource::<RenderSettings>()
        .copied()
        .unwrap_or_default();
    let cam = view.camera_position;
    let weights = world
        .get_resource::<LayerWeights>()
        .cloned()
        .unwrap_or_default();

    // Lights (static ones scaled by their layer's run-time weight).
    let mut ambient = v3(settings.ambient);
    let mut lights = Vec::new();
    let mut light_query = world.query::<(Entity, &Light, &GlobalTransform)>();
    let mut found: Vec<_> = light_query
        .iter(world)
        // Invalid lights (only a host can spawn one: loaders reject them)
        // are not shaded, as light gathering skips them for the GPU.
        .filter(|(_, l, _)| l.enabled && phong_core::validate::light(l).is_ok())
        .map(|(e, l, g)| (e, l.clone(), *g))
        .collect();
    found.sort_by_key(|(e, _, _)| *e);
    for (_, l, g) in &found {
        let w = weights.weight_of(l) as f64;
        ambient += v3(l.ambient) * w;
        lights.push(ModelLight::new(l, g, cam, w));
    }

    // Objects, in entity order.
    let screen = Screen {
        w: width as f64,
        h: height as f64,
    };
    let mut object_query = world.query::<(
        Entity,
        &Mesh,
        &PhongMaterial,
        &GlobalTransform,
        Option<&Shading>,
    )>();
    let mut found: Vec<_> = object_query
        .iter(world)
        // An invalid material (a host's: loaders reject them) is not drawn,
        // as the renderer does not draw it.
        .filter(|(_, _, mat, _, _)| phong_core::validate::material(mat).is_ok())
        .map(|(e, m, mat, g, own)| {
            let how = method.unwrap_or_else(|| effective_shading(&render_settings, own));
            (e, m.0.clone(), mat.clone(), *g, how)
        })
        .collect();
    found.sort_by_key(|(e, ..)| *e);
    let mut textures = TextureCache::default();
    let mut objs = Vec::with_capacity(found.len());
    for (e, mesh, mat, g, how) in found {
        phong_core::validate::mesh(&mesh).map_err(|source| ReferenceError::Mesh {
            entity: format!("{e}"),
            source,
        })?;
        objs.push((e, mesh, mat, g, how));
    }
    let mut objs: Vec<Obj> = objs
        .into_iter()
        .map(|(e, mesh, mat, g, how)| {
            Obj::prepare(e, mesh, how, &mat, &g, &view, &mut textures, &screen)
        })
        .collect();

    let ctx = Ctx {
        layout: BitLayout {
            words: lights.len().div_ceil(64),
        },
        lights,
        ambient,
        exposure: settings.exposure as f64,
        tone: settings.tone_mapping,
        ortho_v: view.projection.is_orthographic().then_some(-view.forward),
        forward: view.forward,
    };
    for o in &mut objs {
        o.lighting = ctx.light_object(o);
    }

    let (w, h) = (width as usize, height as usize);
    let bands = h.div_ceil(BAND);
    let background = v3(settings.background).clamp(DVec3::ZERO, DVec3::ONE);
    let mut px = vec![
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

    // Opaque and masked objects: visibility.
    let opaque: Vec<usize> = (0..objs.len())
        .filter(|&i| objs[i].mat.mode != AlphaMode::Blend)
        .collect();
    let bins = bin(&objs, &opaque, bands);
    px.par_chunks_mut(BAND * w)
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

    // Opaque shading.
    px.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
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

    // Blended objects, back to front.
    let mut blend: Vec<usize> = (0..objs.len())
        .filter(|&i| objs[i].mat.mode == AlphaMode::Blend)
        .collect();
    blend.sort_by(|&a, &b| {
        objs[b]
            .sort_depth
            .total_cmp(&objs[a].sort_depth)
            .then(objs[a].entity.cmp(&objs[b].entity))
    });
    for &oi in &blend {
        let bins = bin(&objs, &[oi], bands);
        let o = &objs[oi];
        px.par_chunks_mut(BAND * w)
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

    // Discontinuity edges: drawn edges not shared, with the same facing, by
    // exactly two drawn triangles of the object; every drawn edge of a
    // flat-shaded object (its lighting is constant per triangle).
    let mut segments: Vec<(u32, DVec2, DVec2)> = Vec::new();
    for (oi, o) in objs.iter().enumerate() {
        let mut edges: HashMap<(u32, u32), (u32, bool, bool)> = HashMap::new();
        let every_edge = o.method == ShadingMethod::Flat;
        for t in o.tris.iter().flatten() {
            // A vertex without a normal falls back to the face normal, which
            // differs between neighbours: such triangles share no edge.
            let flat = every_edge || t.idx.iter().any(|&i| o.nrm[i as usize] == DVec3::ZERO);
            for k in 0..3 {
                let (a, b) = (t.idx[k], t.idx[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                let e = edges.entry(key).or_insert((0, t.back, true));
                e.0 += 1;
                if e.1 != t.back || flat {
                    e.2 = false;
                }
            }
        }
        for (&(a, b), &(count, _, same_facing)) in &edges {
            if count == 2 && same_facing {
                continue;
            }
            let ca = view.clip_from_relative * o.pos[a as usize].extend(1.0);
            let cb = view.clip_from_relative * o.pos[b as usize].extend(1.0);
            let Some((ca, cb)) = clip_segment(ca, cb) else {
                continue;
            };
            let (pa, pb) = (screen.to_pixel(ca), screen.to_pixel(cb));
            if pa.is_finite() && pb.is_finite() {
                segments.push((oi as u32, pa, pb));
            }
        }
    }
    px.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let pyf = y as f64 + 0.5;
        for &(oi, a, b) in &segments {
            let Some((xa, xb)) = segment_row_span(a, b, pyf, EDGE_RADIUS) else {
                continue;
            };
            let x0 = (xa - 0.5).ceil().clamp(0.0, w as f64) as usize;
            let x1 = ((xb - 0.5).floor().clamp(-1.0, w as f64 - 1.0) + 1.0) as usize;
            for (x, p) in row.iter_mut().enumerate().take(x1).skip(x0) {
                if p.marked || !p.layers.iter().any(|l| l.obj == oi) {
                    continue;
                }
                if distance_to_segment(DVec2::new(x as f64 + 0.5, pyf), a, b) <= EDGE_RADIUS {
                    p.marked = true;
                }
            }
        }
    });

    // Pairs of 8-neighbours with different fragment stacks.
    let layout = ctx.layout;
    let compatible = |a: &[Layer], b: &[Layer]| -> bool {
        a.len() == b.len()
            && a.iter().zip(b).all(|(x, y)| {
                x.obj == y.obj
                    && x.back == y.back
                    && (x.tri == y.tri || {
                        let o = &objs[x.obj as usize];
                        if o.method == ShadingMethod::Flat {
                            return false;
                        }
                        let tx = o.tris[x.tri as usize].as_ref().unwrap().idx;
                        let ty = o.tris[y.tri as usize].as_ref().unwrap().idx;
                        share_vertex(tx, ty)
                    })
                    && !layout.differ(&x.bits, &y.bits)
            })
    };
    let mask: Vec<bool> = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let p = &px[i];
            if p.marked {
                return true;
            }
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    let (nx, ny) = (x + dx, y + dy);
                    if (dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64
                    {
                        continue;
                    }
                    let q = &px[ny as usize * w + nx as usize];
                    if !compatible(&p.layers, &q.layers) {
                        return true;
                    }
                }
            }
            false
        })
        .collect();

    let image = ReferenceImage {
        width,
        height,
        color: px.iter().map(|p| p.color.to_array()).collect(),
        covered: px.iter().map(|p| !p.layers.is_empty()).collect(),
        mask,
    };
    Ok((image, px.iter().map(|p| (p.obj, p.tri)).collect()))
}
