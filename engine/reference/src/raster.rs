//! Rasterising with the GPU pass's conventions: the per-triangle screen
//! setup ([`TriSetup`] builds each [`Tri`]: facing and culling,
//! perspective-correct barycentrics, depth, the pixel box and the
//! top-left-style tie rule on shared edges), homogeneous near/far clipping
//! with reversed depth, the clip-space-to-pixel mapping ([`Screen`]) and the
//! band rasteriser ([`raster`]) with its "greater" depth test.
//!
//! Where the data comes from: the clip-space vertices of prepared objects
//! (`objects`). Where it goes: the frame's passes (`frame`), which visit
//! the pixels each triangle covers.

use glam::{DMat3, DVec2, DVec3, DVec4};

use crate::pixels::Px;

/// Per-triangle screen setup.
#[derive(Clone)]
pub(crate) struct Tri {
    pub(crate) idx: [u32; 3],
    /// `u_k(px, py) = rows[k] . (px, py, 1)`: unnormalised perspective-correct
    /// barycentrics at a pixel position.
    rows: [DVec3; 3],
    /// Clip z and w of the three vertices.
    z: DVec3,
    w: DVec3,
    /// World face normal (flipped on a back face), or zero if degenerate.
    pub(crate) face: DVec3,
    pub(crate) back: bool,
    /// The clipped polygon in pixel coordinates.
    poly: [DVec2; 5],
    npoly: usize,
    /// Inclusive pixel bounding box.
    pub(crate) x0: i64,
    pub(crate) x1: i64,
    pub(crate) y0: i64,
    pub(crate) y1: i64,
}

impl Tri {
    pub(crate) fn bary(&self, px: f64, py: f64) -> DVec3 {
        let q = DVec3::new(px, py, 1.0);
        let u = DVec3::new(
            self.rows[0].dot(q),
            self.rows[1].dot(q),
            self.rows[2].dot(q),
        );
        let s = u.x + u.y + u.z;
        if s != 0.0 {
            u / s
        } else {
            DVec3::splat(1.0 / 3.0)
        }
    }

    pub(crate) fn depth(&self, b: DVec3) -> f64 {
        b.dot(self.z) / b.dot(self.w)
    }

    /// Whether the pixel centre is inside the clipped polygon (tie rule on
    /// edges so that a shared edge belongs to exactly one triangle).
    pub(crate) fn covers(&self, p: DVec2) -> bool {
        let a = self.poly[0];
        for k in 1..self.npoly - 1 {
            let (b, c) = (self.poly[k], self.poly[k + 1]);
            let area = edge(a, b, c);
            if area == 0.0 {
                continue;
            }
            let sigma = area.signum();
            if inside_edge(a, b, p, sigma)
                && inside_edge(b, c, p, sigma)
                && inside_edge(c, a, p, sigma)
            {
                return true;
            }
        }
        false
    }
}

/// What the screen setup of one object's triangles needs: its clip-space
/// vertices, local positions (face normals), normal matrix and facing rule.
pub(crate) struct TriSetup<'a> {
    /// Clip-space position per vertex.
    pub(crate) clip: &'a [DVec4],
    /// Local position per vertex.
    pub(crate) positions: &'a [[f32; 3]],
    pub(crate) normal_matrix: DMat3,
    /// Whether the transform mirrors (flips the winding).
    pub(crate) mirrored: bool,
    /// Whether back faces are drawn.
    pub(crate) two_sided: bool,
    pub(crate) screen: &'a Screen,
    /// [`Screen::ndc_from_pixel`].
    pub(crate) ndc_from_pixel: DMat3,
}

impl TriSetup<'_> {
    /// The screen setup of triangle `idx`, or `None` where it is clipped
    /// away, degenerate or a culled back face.
    pub(crate) fn triangle(&self, idx: [u32; 3]) -> Option<Tri> {
        let c = idx.map(|i| self.clip[i as usize]);
        let (poly, npoly, area) = self.pixel_polygon(c)?;
        // Pixel y points down: counter-clockwise in NDC is a negative
        // pixel-space area.
        let ccw = area < 0.0;
        let front = ccw != self.mirrored;
        if !front && !self.two_sided {
            return None;
        }
        let rows = self.bary_rows(c)?;
        let face = self.face_normal(idx, front);
        let [x0, x1, y0, y1] = self.pixel_box(&poly[..npoly]);
        Some(Tri {
            idx,
            rows,
            z: DVec3::new(c[0].z, c[1].z, c[2].z),
            w: DVec3::new(c[0].w, c[1].w, c[2].w),
            face,
            back: !front,
            poly,
            npoly,
            x0,
            x1,
            y0,
            y1,
        })
    }

    /// The triangle clipped to near and far in pixel coordinates, its
    /// vertex count and its (doubled, signed) area; `None` where fewer than
    /// three vertices remain or the area is zero or not finite.
    fn pixel_polygon(&self, c: [DVec4; 3]) -> Option<([DVec2; 5], usize, f64)> {
        let poly4 = clip_near_far(c);
        if poly4.len() < 3 {
            return None;
        }
        let mut poly = [DVec2::ZERO; 5];
        let npoly = poly4.len().min(5);
        for (k, v) in poly4.iter().take(5).enumerate() {
            poly[k] = self.screen.to_pixel(*v);
        }
        let mut area = 0.0;
        for k in 0..npoly {
            let (a, b) = (poly[k], poly[(k + 1) % npoly]);
            area += a.x * b.y - b.x * a.y;
        }
        if area == 0.0 || !area.is_finite() {
            return None;
        }
        Some((poly, npoly, area))
    }

    /// The rows of [`Tri::bary`] from the clip-space vertices `c`, or
    /// `None` where their `(x, y, w)` matrix is singular.
    fn bary_rows(&self, c: [DVec4; 3]) -> Option<[DVec3; 3]> {
        let m = DMat3::from_cols(
            DVec3::new(c[0].x, c[0].y, c[0].w),
            DVec3::new(c[1].x, c[1].y, c[1].w),
            DVec3::new(c[2].x, c[2].y, c[2].w),
        );
        if m.determinant() == 0.0 {
            return None;
        }
        let a = m.inverse() * self.ndc_from_pixel;
        Some([a.row(0), a.row(1), a.row(2)])
    }

    /// The world face normal of triangle `idx`, flipped on a back face
    /// (zero if degenerate).
    fn face_normal(&self, idx: [u32; 3], front: bool) -> DVec3 {
        let lp = idx.map(|i| DVec3::from(self.positions[i as usize].map(f64::from)));
        let face_local = (lp[1] - lp[0]).cross(lp[2] - lp[0]).normalize_or_zero();
        let mut face = (self.normal_matrix * face_local).normalize_or_zero();
        if !front {
            face = -face;
        }
        face
    }

    /// The inclusive pixel box `[x0, x1, y0, y1]` of the pixel centres the
    /// polygon may cover, clamped to the screen (empty: `x0 > x1` or
    /// `y0 > y1`).
    fn pixel_box(&self, poly: &[DVec2]) -> [i64; 4] {
        let screen = self.screen;
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for p in poly {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let clampi = |v: f64, lo: f64, hi: f64| v.clamp(lo, hi) as i64;
        [
            clampi((lo.x - 0.5).ceil(), 0.0, screen.w),
            clampi((hi.x - 0.5).floor(), -1.0, screen.w - 1.0),
            clampi((lo.y - 0.5).ceil(), 0.0, screen.h),
            clampi((hi.y - 0.5).floor(), -1.0, screen.h - 1.0),
        ]
    }
}

fn edge(a: DVec2, b: DVec2, p: DVec2) -> f64 {
    (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x)
}

/// Edge test with the endpoints in a canonical order, so that the two
/// triangles sharing an edge compute exactly opposite values; a point on the
/// edge belongs to the triangle lying on the positive side of the canonical
/// edge function (a half-plane of edge directions: a top-left-style rule).
fn inside_edge(a: DVec2, b: DVec2, p: DVec2, sigma: f64) -> bool {
    let (c0, c1, flip) = if (a.x, a.y) < (b.x, b.y) {
        (a, b, 1.0)
    } else {
        (b, a, -1.0)
    };
    let e = edge(c0, c1, p) * flip * sigma;
    e > 0.0 || (e == 0.0 && flip * sigma > 0.0)
}

/// A clip-space vertex carrying nothing else (attributes come from the
/// original triangle's barycentrics).
fn lerp4(a: DVec4, b: DVec4, da: f64, db: f64) -> DVec4 {
    // Canonical order so that a shared edge is cut at exactly the same point.
    let (a, b, da, db) = if a.to_array() <= b.to_array() {
        (a, b, da, db)
    } else {
        (b, a, db, da)
    };
    let t = da / (da - db);
    a + (b - a) * t
}

/// Clips a convex polygon against `dist(v) >= 0`.
fn clip_plane(poly: &[DVec4], dist: impl Fn(DVec4) -> f64, out: &mut Vec<DVec4>) {
    out.clear();
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let (da, db) = (dist(a), dist(b));
        if da >= 0.0 {
            out.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            out.push(lerp4(a, b, da, db));
        }
    }
}

/// Near (`z <= w`) and far (`z >= 0`) clipping of a triangle.
fn clip_near_far(tri: [DVec4; 3]) -> Vec<DVec4> {
    let near = |v: DVec4| v.w - v.z;
    let far = |v: DVec4| v.z;
    if tri.iter().all(|&v| near(v) >= 0.0 && far(v) >= 0.0) {
        return tri.to_vec();
    }
    let mut a = Vec::with_capacity(5);
    let mut b = Vec::with_capacity(5);
    clip_plane(&tri, near, &mut a);
    clip_plane(&a, far, &mut b);
    b
}

/// Maps a clip-space position to pixel coordinates.
pub(crate) struct Screen {
    pub(crate) w: f64,
    pub(crate) h: f64,
}

impl Screen {
    pub(crate) fn to_pixel(&self, c: DVec4) -> DVec2 {
        let x = c.x / c.w;
        let y = c.y / c.w;
        DVec2::new((x * 0.5 + 0.5) * self.w, (0.5 - y * 0.5) * self.h)
    }

    /// `(x_ndc, y_ndc, 1)` from `(px, py, 1)`.
    pub(crate) fn ndc_from_pixel(&self) -> DMat3 {
        DMat3::from_cols(
            DVec3::new(2.0 / self.w, 0.0, 0.0),
            DVec3::new(0.0, -2.0 / self.h, 0.0),
            DVec3::new(-1.0, 1.0, 1.0),
        )
    }
}

/// Visits the pixels of one band (`rows`, image rows `y_base..=y_end`,
/// `w` wide) whose centres triangle `t` covers and whose depth test
/// ("greater", ties keep the first) it passes, with `(px, py, z, pixel)`.
pub(crate) fn raster(
    t: &Tri,
    rows: &mut [Px],
    w: usize,
    y_base: i64,
    y_end: i64,
    mut visit: impl FnMut(f64, f64, f64, &mut Px),
) {
    for y in t.y0.max(y_base)..=t.y1.min(y_end) {
        let pyf = y as f64 + 0.5;
        let row = &mut rows[((y - y_base) as usize) * w..][..w];
        for x in t.x0..=t.x1 {
            let pxf = x as f64 + 0.5;
            if !t.covers(DVec2::new(pxf, pyf)) {
                continue;
            }
            let z = t.depth(t.bary(pxf, pyf));
            let p = &mut row[x as usize];
            if z.is_nan() || z <= p.depth {
                continue;
            }
            visit(pxf, pyf, z, p);
        }
    }
}
