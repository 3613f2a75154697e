//! The discontinuity mask's geometry and records: the fragment stack each
//! pixel keeps ([`Layer`]), the vertex-sharing test of two triangles, and
//! the clipping and distances of the edge segments that mark pixels near
//! creases, seams and silhouettes.
//!
//! Where the data comes from: the fragments `fragment` shades and the
//! triangles of prepared objects (`objects`). Where it goes: the mask pass
//! of `frame`, which fills [`crate::ReferenceImage::mask`].

use glam::{DVec2, DVec4};

/// One fragment in a pixel's stack (opaque first, then blended ones in draw
/// order), for the discontinuity mask.
#[derive(Clone, Debug)]
pub(crate) struct Layer {
    pub(crate) obj: u32,
    pub(crate) tri: u32,
    pub(crate) back: bool,
    pub(crate) bits: Vec<u64>,
}

/// Whether two triangles share at least one vertex index.
pub(crate) fn share_vertex(a: [u32; 3], b: [u32; 3]) -> bool {
    a.iter().any(|i| b.contains(i))
}

/// Clips a clip-space segment to `0 <= z <= w`.
pub(crate) fn clip_segment(a: DVec4, b: DVec4) -> Option<(DVec4, DVec4)> {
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
pub(crate) fn segment_row_span(a: DVec2, b: DVec2, y: f64, r: f64) -> Option<(f64, f64)> {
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
