//! Texel rasterisation of lightmap triangles.
//!
//! Coordinates are in **texel units** of an atlas of `size[0] x size[1]`
//! texels: texel `(x, y)` covers the square `[x, x + 1] x [y, y + 1]`, its
//! centre is `(x + 0.5, y + 0.5)`, and atlas UV `uv` is at `uv * size`.
//! Both windings are accepted everywhere.
//!
//! [`for_each_texel`] visits the texels a triangle covers, either by
//! texel centre ([`Coverage::Centre`], what a GPU rasteriser at the
//! atlas's resolution would produce) or conservatively
//! ([`Coverage::Conservative`], every texel the triangle overlaps with
//! positive area). The baker evaluates centre texels at their centre and
//! conservative-only texels (centre outside the triangle) at the point of
//! the triangle closest to the centre, [`closest_point_barycentric`], so
//! no surface position is ever extrapolated beyond its triangle (which is
//! what makes light leak through wall corners).

use glam::{DVec2, DVec3};

/// Which texels of a triangle [`for_each_texel`] visits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Coverage {
    /// Texels whose centre `(x + 0.5, y + 0.5)` is inside the triangle. A
    /// centre exactly on an edge or vertex belongs to the triangle that
    /// contains the point moved by an infinitesimal `(ε, ε²)` (a top-left
    /// style rule), so triangles that share an edge or vertex exactly
    /// (bit-identical coordinates) never both claim, or both miss, a
    /// centre: a mesh tiling a region covers each of its texel centres
    /// exactly once. Degenerate (zero-area) triangles cover nothing.
    Centre,
    /// Texels whose square overlaps the triangle with positive area (exact
    /// separating-axis test: the two box axes and the three edge normals);
    /// an edge lying exactly on a texel boundary does not reach the texel
    /// beyond it. Always a superset of [`Coverage::Centre`]. Degenerate
    /// (zero-area) triangles cover nothing (they overlap no square with
    /// positive area, and no fragment is ever rasterised from them).
    Conservative,
}

/// One triangle edge prepared for exact-as-possible, symmetric evaluation.
///
/// The edge function of the directed edge `from -> to` is
/// `cross(to - from, p - from)`, positive on the triangle's side once the
/// triangle is oriented counter-clockwise (positive signed area). It is
/// computed from the lexicographically smaller endpoint so that two
/// triangles sharing the edge (traversing it in opposite directions) get
/// exactly opposite values, whatever the rounding.
#[derive(Clone, Copy, Debug)]
struct Edge {
    lo: DVec2,
    d: DVec2,
    /// +1 when the triangle traverses the edge lo -> hi, -1 otherwise.
    sign: f64,
    /// Whether a point exactly on the edge belongs to this triangle.
    owns_ties: bool,
}

impl Edge {
    fn new(from: DVec2, to: DVec2) -> Self {
        let forward = (from.x, from.y) <= (to.x, to.y);
        let (lo, hi) = if forward { (from, to) } else { (to, from) };
        // Perturbing a tie point by (ε, ε²) moves it to the inside iff the
        // directed edge points up (dy < 0), or exactly along +x.
        let dir = to - from;
        Self {
            lo,
            d: hi - lo,
            sign: if forward { 1.0 } else { -1.0 },
            owns_ties: dir.y < 0.0 || (dir.y == 0.0 && dir.x > 0.0),
        }
    }

    /// The edge function at `p` (positive inside).
    fn eval(&self, p: DVec2) -> f64 {
        self.sign * self.d.perp_dot(p - self.lo)
    }

    /// Whether `p` is on the inner side, ties resolved by the tie rule.
    fn inside(&self, p: DVec2) -> bool {
        let e = self.eval(p);
        e > 0.0 || (e == 0.0 && self.owns_ties)
    }
}

/// A non-degenerate triangle oriented counter-clockwise, with its edges.
struct Prepared {
    v: [DVec2; 3],
    edges: [Edge; 3],
    area2: f64,
    min: DVec2,
    max: DVec2,
}

impl Prepared {
    fn new(tri: [DVec2; 3]) -> Option<Self> {
        if !tri.iter().all(|p| p.is_finite()) {
            return None;
        }
        let [a, mut b, mut c] = tri;
        let mut area2 = (b - a).perp_dot(c - a);
        if area2 == 0.0 || !area2.is_finite() {
            return None;
        }
        if area2 < 0.0 {
            std::mem::swap(&mut b, &mut c);
            area2 = -area2;
        }
        let v = [a, b, c];
        Some(Self {
            v,
            edges: [Edge::new(a, b), Edge::new(b, c), Edge::new(c, a)],
            area2,
            min: a.min(b).min(c),
            max: a.max(b).max(c),
        })
    }

    fn contains(&self, p: DVec2) -> bool {
        self.edges.iter().all(|e| e.inside(p))
    }

    /// Positive-area overlap with the texel square at `(x, y)`.
    fn overlaps_texel(&self, x: f64, y: f64) -> bool {
        if !(x < self.max.x && x + 1.0 > self.min.x && y < self.max.y && y + 1.0 > self.min.y) {
            return false;
        }
        for e in &self.edges {
            // The true direction of the edge as the triangle traverses it.
            let dir = e.d * e.sign;
            // E(p) = dir.x * p.y - dir.y * p.x + const: pick the corners that
            // maximise and minimise it.
            let (x_hi, x_lo) = if -dir.y > 0.0 {
                (x + 1.0, x)
            } else {
                (x, x + 1.0)
            };
            let (y_hi, y_lo) = if dir.x > 0.0 {
                (y + 1.0, y)
            } else {
                (y, y + 1.0)
            };
            let e_max = e.eval(DVec2::new(x_hi, y_hi));
            let e_min = e.eval(DVec2::new(x_lo, y_lo));
            if e_max <= 0.0 || e_min >= self.area2 {
                return false;
            }
        }
        true
    }

    /// The x extent of the triangle within the horizontal strip
    /// `[y0, y1]` (`y0 == y1` for a line), or `None` if it misses it.
    fn span(&self, y0: f64, y1: f64) -> Option<(f64, f64)> {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        let mut add = |x: f64| {
            lo = lo.min(x);
            hi = hi.max(x);
        };
        for i in 0..3 {
            let a = self.v[i];
            let b = self.v[(i + 1) % 3];
            if a.y >= y0 && a.y <= y1 {
                add(a.x);
            }
            let (ylo, yhi) = (a.y.min(b.y), a.y.max(b.y));
            if a.y != b.y {
                for yb in [y0, y1] {
                    if yb >= ylo && yb <= yhi {
                        add(a.x + (yb - a.y) * (b.x - a.x) / (b.y - a.y));
                    }
                }
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

/// Clamps a floating texel coordinate to `[0, n]` as an integer.
fn clamp_index(v: f64, n: u32) -> u32 {
    if v.is_nan() || v <= 0.0 {
        0
    } else if v >= n as f64 {
        n
    } else {
        v as u32
    }
}

/// Calls `f(x, y)` for every texel of a `size[0] x size[1]` atlas that the
/// triangle `tri` (texel units, either winding) covers under `coverage`,
/// row by row, left to right. Texels outside the atlas are skipped;
/// non-finite or degenerate triangles cover nothing. Cost is proportional
/// to the covered texels plus a few per row, also for long thin triangles.
pub fn for_each_texel(
    tri: [DVec2; 3],
    size: [u32; 2],
    coverage: Coverage,
    mut f: impl FnMut(u32, u32),
) {
    let Some(t) = Prepared::new(tri) else {
        return;
    };
    let (w, h) = (size[0], size[1]);
    if w == 0 || h == 0 {
        return;
    }
    match coverage {
        Coverage::Centre => {
            let y_begin = clamp_index((t.min.y - 0.5).floor(), h);
            let y_end = clamp_index((t.max.y + 0.5).ceil(), h);
            for y in y_begin..y_end {
                let yc = y as f64 + 0.5;
                let Some((lo, hi)) = t.span(yc, yc) else {
                    continue;
                };
                // A margin of a texel either side absorbs the rounding of the
                // span; the exact test decides.
                let x_begin = clamp_index((lo - 0.5).floor() - 1.0, w);
                let x_end = clamp_index((hi + 0.5).ceil() + 1.0, w);
                for x in x_begin..x_end {
                    if t.contains(DVec2::new(x as f64 + 0.5, yc)) {
                        f(x, y);
                    }
                }
            }
        }
        Coverage::Conservative => {
            let y_begin = clamp_index(t.min.y.floor(), h);
            let y_end = clamp_index(t.max.y.ceil(), h);
            for y in y_begin..y_end {
                let (y0, y1) = (y as f64, y as f64 + 1.0);
                let Some((lo, hi)) = t.span(y0, y1) else {
                    continue;
                };
                let x_begin = clamp_index(lo.floor() - 1.0, w);
                let x_end = clamp_index(hi.ceil() + 1.0, w);
                for x in x_begin..x_end {
                    if t.overlaps_texel(x as f64, y0) {
                        f(x, y);
                    }
                }
            }
        }
    }
}

/// Barycentric coordinates `(λa, λb, λc)` (weights of `tri[0]`, `tri[1]`,
/// `tri[2]`, summing to 1, all >= 0) of the point of the triangle closest
/// to `p`. For `p` inside the triangle these are `p`'s own barycentrics;
/// outside, the closest point lies on an edge or a vertex, so one or two
/// weights are 0 and the surface point `Σ λ_i P_i` never leaves the
/// triangle. Degenerate triangles (a segment or a point) give the closest
/// point of that segment or point. Ties between two edges go to the
/// earlier edge (`ab`, then `bc`, then `ca`).
pub fn closest_point_barycentric(tri: [DVec2; 3], p: DVec2) -> DVec3 {
    let [a, b, c] = tri;
    let area2 = (b - a).perp_dot(c - a);
    if area2 != 0.0 && area2.is_finite() {
        let la = (c - b).perp_dot(p - b) / area2;
        let lb = (a - c).perp_dot(p - c) / area2;
        let lc = (b - a).perp_dot(p - a) / area2;
        if la >= 0.0 && lb >= 0.0 && lc >= 0.0 {
            let sum = la + lb + lc;
            return DVec3::new(la, lb, lc) / sum;
        }
    }
    // Outside (or degenerate): the nearest point of the three edges.
    let mut best = (f64::INFINITY, DVec3::new(1.0, 0.0, 0.0));
    for (i, j) in [(0usize, 1usize), (1, 2), (2, 0)] {
        let (u, v) = (tri[i], tri[j]);
        let d = v - u;
        let len2 = d.length_squared();
        let s = if len2 > 0.0 {
            ((p - u).dot(d) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = u + d * s;
        let dist2 = (p - q).length_squared();
        if dist2 < best.0 {
            let mut w = [0.0; 3];
            w[i] = 1.0 - s;
            w[j] = s;
            best = (dist2, DVec3::from_array(w));
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (64-bit LCG), values in [0, 1).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn collect(tri: [DVec2; 3], size: [u32; 2], coverage: Coverage) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for_each_texel(tri, size, coverage, |x, y| out.push((x, y)));
        out
    }

    /// Area of the triangle clipped to the texel square (Sutherland-Hodgman).
    fn clipped_area(tri: [DVec2; 3], x: f64, y: f64) -> f64 {
        let mut poly: Vec<DVec2> = tri.to_vec();
        // Keep the side where `inside(p) >= 0`.
        let planes: [(DVec2, f64); 4] = [
            (DVec2::X, -x),
            (-DVec2::X, x + 1.0),
            (DVec2::Y, -y),
            (-DVec2::Y, y + 1.0),
        ];
        for (n, k) in planes {
            let mut out = Vec::new();
            for i in 0..poly.len() {
                let a = poly[i];
                let b = poly[(i + 1) % poly.len()];
                let (da, db) = (n.dot(a) + k, n.dot(b) + k);
                if da >= 0.0 {
                    out.push(a);
                }
                if (da >= 0.0) != (db >= 0.0) {
                    out.push(a + (b - a) * (da / (da - db)));
                }
            }
            poly = out;
            if poly.is_empty() {
                return 0.0;
            }
        }
        let mut area2 = 0.0;
        for i in 0..poly.len() {
            area2 += poly[i].perp_dot(poly[(i + 1) % poly.len()]);
        }
        area2.abs() / 2.0
    }

    /// A grid of `n x n` cells over `[0, extent]²`, interior vertices
    /// jittered, each cell split along an alternating diagonal, every other
    /// triangle wound clockwise.
    fn tiling(n: usize, extent: f64, jitter: f64, seed: u64) -> Vec<[DVec2; 3]> {
        let mut rng = Lcg(seed);
        let cell = extent / n as f64;
        let mut v = vec![DVec2::ZERO; (n + 1) * (n + 1)];
        for j in 0..=n {
            for i in 0..=n {
                let mut p = DVec2::new(i as f64 * cell, j as f64 * cell);
                if i > 0 && i < n && j > 0 && j < n {
                    p += DVec2::new(rng.next() - 0.5, rng.next() - 0.5) * (cell * jitter);
                }
                v[j * (n + 1) + i] = p;
            }
        }
        let at = |i: usize, j: usize| v[j * (n + 1) + i];
        let mut tris = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                let pair = if (i + j) % 2 == 0 {
                    [[a, b, c], [a, c, d]]
                } else {
                    [[a, b, d], [b, c, d]]
                };
                for (k, mut t) in pair.into_iter().enumerate() {
                    if (i + j + k) % 2 == 1 {
                        t.swap(1, 2);
                    }
                    tris.push(t);
                }
            }
        }
        tris
    }

    fn counts(tris: &[[DVec2; 3]], size: [u32; 2], coverage: Coverage) -> Vec<u32> {
        let mut count = vec![0u32; (size[0] * size[1]) as usize];
        for &t in tris {
            for_each_texel(t, size, coverage, |x, y| {
                count[(y * size[0] + x) as usize] += 1
            });
        }
        count
    }

    #[test]
    fn centre_coverage_of_a_tiling_covers_every_texel_once() {
        // Integer vertices (diagonals through texel centres: ties), and
        // jittered irregular ones, and a tiling that ends mid-texel.
        let cases = [
            (16, 16.0, 0.0, 1u64),
            (7, 16.0, 0.4, 2),
            (23, 16.0, 0.35, 3),
            (5, 16.0, 0.3, 4),
        ];
        for (n, extent, jitter, seed) in cases {
            let tris = tiling(n, extent, jitter, seed);
            let count = counts(&tris, [16, 16], Coverage::Centre);
            assert!(
                count.iter().all(|&c| c == 1),
                "n {n} jitter {jitter}: counts {count:?}"
            );
        }
        // A tiling larger than the atlas: clipped, still once each.
        let tris: Vec<_> = tiling(9, 20.0, 0.4, 5)
            .into_iter()
            .map(|t| t.map(|p| p - DVec2::splat(2.0)))
            .collect();
        let count = counts(&tris, [16, 16], Coverage::Centre);
        assert!(count.iter().all(|&c| c == 1));
        // A fan around a vertex sitting exactly on a texel centre.
        let centre = DVec2::new(4.5, 4.5);
        let ring: Vec<DVec2> = (0..8)
            .map(|k| {
                let corners = [
                    (0.0, 0.0),
                    (4.5, 0.0),
                    (9.0, 0.0),
                    (9.0, 4.5),
                    (9.0, 9.0),
                    (4.5, 9.0),
                    (0.0, 9.0),
                    (0.0, 4.5),
                ];
                DVec2::new(corners[k].0, corners[k].1)
            })
            .collect();
        let fan: Vec<_> = (0..8)
            .map(|k| [centre, ring[k], ring[(k + 1) % 8]])
            .collect();
        let count = counts(&fan, [9, 9], Coverage::Centre);
        assert!(count.iter().all(|&c| c == 1), "{count:?}");
    }

    #[test]
    fn conservative_coverage_is_exact_and_a_superset() {
        let mut tris = tiling(7, 16.0, 0.4, 11);
        let mut rng = Lcg(12);
        for _ in 0..200 {
            let c = DVec2::new(rng.next() * 20.0 - 2.0, rng.next() * 20.0 - 2.0);
            let s = 0.05 + rng.next() * 6.0;
            tris.push([
                c,
                c + DVec2::new(rng.next() - 0.5, rng.next() - 0.5) * s,
                c + DVec2::new(rng.next() - 0.5, rng.next() - 0.5) * s,
            ]);
        }
        // Thin slivers and edges exactly on texel boundaries.
        tris.push([
            DVec2::new(0.3, 0.2),
            DVec2::new(15.7, 0.25),
            DVec2::new(15.2, 0.28),
        ]);
        tris.push([
            DVec2::new(2.0, 2.0),
            DVec2::new(6.0, 2.0),
            DVec2::new(2.0, 5.0),
        ]);
        tris.push([
            DVec2::new(1.0, 9.0),
            DVec2::new(1.0, 13.0),
            DVec2::new(1.2, 9.0),
        ]);
        let size = [16u32, 16u32];
        for (k, &t) in tris.iter().enumerate() {
            let cons = collect(t, size, Coverage::Conservative);
            let centre = collect(t, size, Coverage::Centre);
            for p in &centre {
                assert!(
                    cons.contains(p),
                    "triangle {k}: centre texel {p:?} not conservative"
                );
            }
            for y in 0..size[1] {
                for x in 0..size[0] {
                    let area = clipped_area(t, x as f64, y as f64);
                    let inside = cons.contains(&(x, y));
                    // The clip is inexact near zero; only decide clear cases.
                    if area > 1e-9 {
                        assert!(
                            inside,
                            "triangle {k} {t:?}: texel ({x}, {y}) area {area} missed"
                        );
                    } else if area == 0.0 {
                        assert!(!inside, "triangle {k} {t:?}: texel ({x}, {y}) has no area");
                    }
                }
            }
        }
        // The right-angle triangle with edges on texel lines: exactly the
        // texels of its closed region minus those only touched.
        let t = [
            DVec2::new(2.0, 2.0),
            DVec2::new(6.0, 2.0),
            DVec2::new(2.0, 6.0),
        ];
        let cons = collect(t, size, Coverage::Conservative);
        assert!(!cons.contains(&(1, 2)) && !cons.contains(&(2, 1)));
        assert!(cons.contains(&(2, 2)) && cons.contains(&(5, 2)) && cons.contains(&(3, 4)));
        // The diagonal (6,2)-(2,6) only touches texels with x + y = 8 (such
        // as (4, 4)) at a corner: they are out.
        assert!(!cons.contains(&(4, 4)));
        assert_eq!(cons.len(), 4 + 3 + 2 + 1);
    }

    #[test]
    fn small_and_thin_triangles() {
        let size = [32, 32];
        // Inside one texel, missing its centre.
        let t = [
            DVec2::new(3.1, 5.1),
            DVec2::new(3.3, 5.1),
            DVec2::new(3.1, 5.4),
        ];
        assert!(collect(t, size, Coverage::Centre).is_empty());
        assert_eq!(collect(t, size, Coverage::Conservative), vec![(3, 5)]);
        // Containing a centre.
        let t = [
            DVec2::new(3.4, 5.4),
            DVec2::new(3.7, 5.4),
            DVec2::new(3.4, 5.7),
        ];
        assert_eq!(collect(t, size, Coverage::Centre), vec![(3, 5)]);
        // A long sliver along a row: no centres, a run of texels.
        let t = [
            DVec2::new(1.1, 7.7),
            DVec2::new(20.9, 7.8),
            DVec2::new(1.1, 7.75),
        ];
        assert!(collect(t, size, Coverage::Centre).is_empty());
        let cons = collect(t, size, Coverage::Conservative);
        assert_eq!(cons, (1..21).map(|x| (x, 7)).collect::<Vec<_>>());
        // A long diagonal sliver: each row visits only a few texels.
        let t = [
            DVec2::new(0.0, 0.0),
            DVec2::new(31.9, 32.0),
            DVec2::new(32.0, 31.9),
        ];
        let cons = collect(t, size, Coverage::Conservative);
        assert!(cons.len() < 32 * 3 && cons.len() >= 32);
        // Degenerate triangles cover nothing.
        for t in [
            [
                DVec2::new(1.0, 1.0),
                DVec2::new(5.0, 5.0),
                DVec2::new(3.0, 3.0),
            ],
            [DVec2::splat(2.5); 3],
            [
                DVec2::new(f64::NAN, 1.0),
                DVec2::new(5.0, 5.0),
                DVec2::new(3.0, 1.0),
            ],
        ] {
            assert!(collect(t, size, Coverage::Centre).is_empty());
            assert!(collect(t, size, Coverage::Conservative).is_empty());
        }
        // Both windings give the same texels.
        let t = [
            DVec2::new(1.3, 2.2),
            DVec2::new(9.1, 4.4),
            DVec2::new(3.3, 11.7),
        ];
        let r = [t[0], t[2], t[1]];
        for c in [Coverage::Centre, Coverage::Conservative] {
            assert_eq!(collect(t, size, c), collect(r, size, c));
        }
        // Far outside the atlas: nothing, no overflow.
        let t = [
            DVec2::new(-1e12, -5.0),
            DVec2::new(-1e11, -4.0),
            DVec2::new(-1e12, -3.0),
        ];
        assert!(collect(t, size, Coverage::Conservative).is_empty());
        let t = [
            DVec2::new(-1e9, -1e9),
            DVec2::new(1e9, -1e9),
            DVec2::new(0.0, 1e9),
        ];
        assert_eq!(collect(t, size, Coverage::Centre).len(), 32 * 32);
    }

    #[test]
    fn closest_point_matches_brute_force() {
        let mut rng = Lcg(99);
        for k in 0..300 {
            let mut tri = [DVec2::ZERO; 3];
            for p in &mut tri {
                *p = DVec2::new(rng.next() * 10.0, rng.next() * 10.0);
            }
            if k % 10 == 0 {
                // Degenerate: collinear.
                tri[2] = tri[0] + (tri[1] - tri[0]) * 0.3;
            }
            let p = DVec2::new(rng.next() * 16.0 - 3.0, rng.next() * 16.0 - 3.0);
            let w = closest_point_barycentric(tri, p);
            assert!(w.min_element() >= 0.0 && (w.element_sum() - 1.0).abs() < 1e-12);
            let q = tri[0] * w.x + tri[1] * w.y + tri[2] * w.z;
            let d = (q - p).length();
            // Brute force over a barycentric grid.
            let n = 200;
            let mut best = f64::INFINITY;
            for i in 0..=n {
                for j in 0..=(n - i) {
                    let (a, b) = (i as f64 / n as f64, j as f64 / n as f64);
                    let s = tri[0] * (1.0 - a - b) + tri[1] * a + tri[2] * b;
                    best = best.min((s - p).length());
                }
            }
            assert!(d <= best + 1e-9, "case {k}: {d} > brute force {best}");
            assert!(d >= best - 0.1, "case {k}: {d} vs brute force {best}");
        }
        // Inside: the point's own barycentrics.
        let tri = [
            DVec2::new(0.0, 0.0),
            DVec2::new(4.0, 0.0),
            DVec2::new(0.0, 4.0),
        ];
        let w = closest_point_barycentric(tri, DVec2::new(1.0, 2.0));
        assert!((w - DVec3::new(0.25, 0.25, 0.5)).length() < 1e-12);
        // Beyond a vertex and beyond an edge.
        let w = closest_point_barycentric(tri, DVec2::new(-1.0, -1.0));
        assert_eq!(w, DVec3::new(1.0, 0.0, 0.0));
        let w = closest_point_barycentric(tri, DVec2::new(2.0, -3.0));
        assert!((w - DVec3::new(0.5, 0.5, 0.0)).length() < 1e-12);
    }
}
