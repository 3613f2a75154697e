//! The discontinuity mask (see the crate docs for what it marks): the
//! edge pass, which marks pixels near drawn triangle edges that are not
//! shared like a smooth surface's (creases, seams, silhouettes, every edge
//! of a flat-shaded object), and the neighbour pass, which marks both
//! pixels of every 8-neighbour pair whose fragment stacks differ.
//!
//! Where the data comes from: the prepared objects (`objects`) and the
//! frame's pixels with their fragment stacks (`pixels`, filled by
//! `frame`). Where it goes: [`crate::ReferenceImage::mask`].

use std::collections::HashMap;

use glam::{DVec2, DVec3, DVec4};
use phong_core::components::ShadingMethod;
use phong_core::view::View;
use rayon::prelude::*;

use crate::EDGE_RADIUS;
use crate::objects::Obj;
use crate::pixels::{Layer, Px};
use crate::raster::Screen;
use crate::shading::BitLayout;

/// A discontinuity edge in pixel coordinates, with the index of its object.
type Segment = (u32, DVec2, DVec2);

/// Discontinuity edges: drawn edges not shared, with the same facing, by
/// exactly two drawn triangles of the object; every drawn edge of a
/// flat-shaded object (its lighting is constant per triangle).
pub(crate) fn edge_segments(objs: &[Obj], view: &View, screen: &Screen) -> Vec<Segment> {
    let mut segments: Vec<(u32, DVec2, DVec2)> = Vec::new();
    for (oi, o) in objs.iter().enumerate() {
        for (&(a, b), &(count, _, same_facing)) in &edge_uses(o) {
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
    segments
}

/// Each drawn edge of `o` (by vertex indices, lower first) with how many
/// drawn triangles use it, the facing of the first, and whether all of
/// them share that facing and may join smoothly.
fn edge_uses(o: &Obj) -> HashMap<(u32, u32), (u32, bool, bool)> {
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
    edges
}

/// Marks every pixel (of a `w`-wide buffer) within [`EDGE_RADIUS`] of a
/// segment where the segment's object drew a fragment.
pub(crate) fn mark_edges(px: &mut [Px], w: usize, segments: &[Segment]) {
    px.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let pyf = y as f64 + 0.5;
        for &(oi, a, b) in segments {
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
}

/// The mask of a `w` by `h` frame: marked pixels, and both pixels of every
/// pair of 8-neighbours with different fragment stacks.
pub(crate) fn neighbour_mask(
    objs: &[Obj],
    layout: BitLayout,
    px: &[Px],
    w: usize,
    h: usize,
) -> Vec<bool> {
    (0..w * h)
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
                    if !compatible(objs, layout, &p.layers, &q.layers) {
                        return true;
                    }
                }
            }
            false
        })
        .collect()
}

/// Whether two fragment stacks join continuously: as many fragments, each
/// pair of the same object and facing, of one triangle or two that share a
/// vertex (never for flat shading), with the same relevant lighting states.
fn compatible(objs: &[Obj], layout: BitLayout, a: &[Layer], b: &[Layer]) -> bool {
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
}

/// Whether two triangles share at least one vertex index.
fn share_vertex(a: [u32; 3], b: [u32; 3]) -> bool {
    a.iter().any(|i| b.contains(i))
}

/// Clips a clip-space segment to `0 <= z <= w`.
fn clip_segment(a: DVec4, b: DVec4) -> Option<(DVec4, DVec4)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for dist in [|v: DVec4| v.w - v.z, |v: DVec4| v.z] {
        let (da, db) = (dist(a), dist(b));
        if da < 0.0 && db < 0.0 {
            return None;
        }
        if da < 0.0 {
            t0 = t0.max(da / (da - db));
        } else if db < 0.0 {
            t1 = t1.min(da / (da - db));
        }
    }
    if t0 > t1 {
        return None;
    }
    Some((a + (b - a) * t0, a + (b - a) * t1))
}

/// The x range of points within `r` of segment `ab` on the row `y` (a
/// superset), or `None`.
fn segment_row_span(a: DVec2, b: DVec2, y: f64, r: f64) -> Option<(f64, f64)> {
    if y < a.y.min(b.y) - r || y > a.y.max(b.y) + r {
        return None;
    }
    let dy = b.y - a.y;
    let (xa, xb) = if dy.abs() < 1e-12 {
        (a.x.min(b.x), a.x.max(b.x))
    } else {
        let t0 = ((y - r - a.y) / dy).clamp(0.0, 1.0);
        let t1 = ((y + r - a.y) / dy).clamp(0.0, 1.0);
        let (x0, x1) = (a.x + (b.x - a.x) * t0, a.x + (b.x - a.x) * t1);
        (x0.min(x1), x0.max(x1))
    };
    Some((xa - r, xb + r))
}

pub(crate) fn distance_to_segment(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).length()
}
