//! One generated chart's planar layout: its triangles over compacted
//! vertices, rotated so its minimum-area bounding box is axis-aligned.
//!
//! Data comes from the flood fill in [`super::charts`] (projected
//! triangles of one chart) and from the slab splits in [`super::split`];
//! a [`Piece`] goes on to [`super::generated`], which scales it to texels
//! and places it in the atlas.

use glam::DVec2;

use super::EMPTY;
use super::geometry::bounds;

/// A final chart: a connected set of triangles with planar coordinates
/// (metres, min-area-box aligned, min corner at the origin).
#[derive(Clone, Debug)]
pub(super) struct Piece {
    /// Input triangle indices.
    pub(super) tri_ids: Vec<u32>,
    /// The triangles over `verts` (piece-local indices).
    pub(super) tris: Vec<[u32; 3]>,
    /// Input vertex of every piece vertex.
    pub(super) verts: Vec<u32>,
    /// Planar coordinates of every piece vertex, metres.
    pub(super) coords: Vec<DVec2>,
    /// Size of the bounding box, metres.
    pub(super) extent: DVec2,
}

/// A piece from a subset of triangles over source vertices: compacts the
/// vertices (first-use order) and aligns its minimum-area box.
pub(super) fn build_piece(
    tri_ids: Vec<u32>,
    tris: Vec<[u32; 3]>,
    src_verts: &[u32],
    src: &[DVec2],
) -> Piece {
    let mut map = vec![EMPTY; src.len()];
    let mut verts = Vec::new();
    let mut coords = Vec::new();
    let tris: Vec<[u32; 3]> = tris
        .iter()
        .map(|t| {
            t.map(|l| {
                let slot = &mut map[l as usize];
                if *slot == EMPTY {
                    *slot = verts.len() as u32;
                    verts.push(src_verts[l as usize]);
                    coords.push(src[l as usize]);
                }
                *slot
            })
        })
        .collect();
    let d = min_area_direction(&coords);
    let perp = d.perp();
    let mut coords: Vec<DVec2> = coords
        .iter()
        .map(|&c| DVec2::new(c.dot(d), c.dot(perp)))
        .collect();
    let (lo, hi) = bounds(coords.iter().copied());
    let mut extent = hi - lo;
    for c in &mut coords {
        *c -= lo;
    }
    if extent.y > extent.x {
        // A quarter turn (proper rotation): x' = y, y' = extent.x - x.
        for c in &mut coords {
            *c = DVec2::new(c.y, extent.x - c.x);
        }
        extent = DVec2::new(extent.y, extent.x);
    }
    Piece {
        tri_ids,
        tris,
        verts,
        coords,
        extent,
    }
}

/// The direction (unit) along which the points' bounding box has minimum
/// area: x itself, or a convex hull edge; ties keep the earliest.
fn min_area_direction(points: &[DVec2]) -> DVec2 {
    let hull = convex_hull(points);
    let area = |d: DVec2| {
        let perp = d.perp();
        let (lo, hi) = bounds(hull.iter().map(|&q| DVec2::new(q.dot(d), q.dot(perp))));
        let e = hi - lo;
        e.x * e.y
    };
    let mut best = (area(DVec2::X), DVec2::X);
    for i in 0..hull.len() {
        let e = hull[(i + 1) % hull.len()] - hull[i];
        let len = e.length();
        if len <= 0.0 || len.is_nan() {
            continue;
        }
        let d = e / len;
        let a = area(d);
        if a < best.0 * (1.0 - 1e-9) {
            best = (a, d);
        }
    }
    best.1
}

/// Convex hull (Andrew's monotone chain), counter-clockwise, no
/// duplicates; fewer than 3 points are returned as they are (deduplicated).
fn convex_hull(points: &[DVec2]) -> Vec<DVec2> {
    let mut pts: Vec<DVec2> = points.to_vec();
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut hull: Vec<DVec2> = Vec::with_capacity(pts.len() * 2);
    let n = pts.len();
    for pass in 0..2 {
        let start = hull.len();
        for k in 0..n {
            let q = if pass == 0 { pts[k] } else { pts[n - 1 - k] };
            while hull.len() >= start + 2 {
                let a = hull[hull.len() - 2];
                let b = hull[hull.len() - 1];
                if (b - a).perp_dot(q - a) <= 0.0 {
                    hull.pop();
                } else {
                    break;
                }
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}
