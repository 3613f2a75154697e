//! Geometry helpers of the UV planner: bounding boxes, the exact
//! triangle overlap test, a uniform grid of triangles by bounding box,
//! and a deterministic union-find.
//!
//! Used by the authored-layout checks ([`super::authored`]), the chart
//! flood fill ([`super::charts`]), chart pieces and splits; they hold no
//! planner state of their own.

use glam::DVec2;

use super::EMPTY;

/// Bounding box of points (`(+inf, -inf)` when empty).
pub(super) fn bounds(points: impl IntoIterator<Item = DVec2>) -> (DVec2, DVec2) {
    points
        .into_iter()
        .fold((DVec2::INFINITY, DVec2::NEG_INFINITY), |(lo, hi), q| {
            (lo.min(q), hi.max(q))
        })
}

/// Whether two triangles overlap with positive area: no separating axis
/// among the six edge normals, intervals overlapping by more than `tol`.
/// Triangles thinner than `tol` overlap nothing.
pub(super) fn tris_overlap(a: &[DVec2; 3], b: &[DVec2; 3], tol: f64) -> bool {
    for t in [a, b] {
        let area2 = (t[1] - t[0]).perp_dot(t[2] - t[0]).abs();
        let longest = (t[1] - t[0])
            .length()
            .max((t[2] - t[1]).length())
            .max((t[0] - t[2]).length());
        if area2 <= tol * longest || area2.is_nan() {
            return false;
        }
    }
    for t in [a, b] {
        for k in 0..3 {
            let e = t[(k + 1) % 3] - t[k];
            let len = e.length();
            if len <= 0.0 || len.is_nan() {
                continue;
            }
            let n = e.perp() / len;
            let range = |s: &[DVec2; 3]| {
                s.iter()
                    .map(|q| q.dot(n))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        (lo.min(v), hi.max(v))
                    })
            };
            let (alo, ahi) = range(a);
            let (blo, bhi) = range(b);
            if ahi <= blo + tol || bhi <= alo + tol {
                return false;
            }
        }
    }
    true
}

/// A uniform grid of triangle ids by bounding box.
pub(super) struct TriGrid {
    lo: DVec2,
    scale: DVec2,
    res: usize,
    cells: Vec<Vec<u32>>,
}

impl TriGrid {
    pub(super) fn new(lo: DVec2, hi: DVec2, res: usize) -> Self {
        let size = (hi - lo).max(DVec2::splat(1e-300));
        Self {
            lo,
            scale: DVec2::splat(res as f64) / size,
            res,
            cells: vec![Vec::new(); res * res],
        }
    }

    fn range(&self, a: DVec2, b: DVec2) -> (usize, usize, usize, usize) {
        let cell = |v: f64| {
            if v.is_nan() || v <= 0.0 {
                0
            } else {
                (v as usize).min(self.res - 1)
            }
        };
        let lo = (a - self.lo) * self.scale;
        let hi = (b - self.lo) * self.scale;
        (cell(lo.x), cell(hi.x), cell(lo.y), cell(hi.y))
    }

    pub(super) fn insert(&mut self, id: u32, a: DVec2, b: DVec2) {
        let (x0, x1, y0, y1) = self.range(a, b);
        for y in y0..=y1 {
            for x in x0..=x1 {
                self.cells[y * self.res + x].push(id);
            }
        }
    }

    /// Whether `f` is true for any triangle in the cells `[a, b]` touches.
    pub(super) fn any(&self, a: DVec2, b: DVec2, mut f: impl FnMut(u32) -> bool) -> bool {
        let (x0, x1, y0, y1) = self.range(a, b);
        for y in y0..=y1 {
            for x in x0..=x1 {
                if self.cells[y * self.res + x].iter().any(|&id| f(id)) {
                    return true;
                }
            }
        }
        false
    }
}

/// Union-find over `0..n` with deterministic labels.
pub(super) struct UnionFind(Vec<u32>);

impl UnionFind {
    pub(super) fn new(n: usize) -> Self {
        Self((0..n as u32).collect())
    }

    fn find(&mut self, mut x: u32) -> u32 {
        while self.0[x as usize] != x {
            let up = self.0[self.0[x as usize] as usize];
            self.0[x as usize] = up;
            x = up;
        }
        x
    }

    pub(super) fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.0[hi as usize] = lo;
        }
    }

    /// Component label of every element (numbered by first element) and
    /// the component count.
    pub(super) fn labels(&mut self) -> (Vec<u32>, u32) {
        let n = self.0.len();
        let mut label_of_root = vec![EMPTY; n];
        let mut labels = Vec::with_capacity(n);
        let mut count = 0;
        for x in 0..n as u32 {
            let r = self.find(x) as usize;
            if label_of_root[r] == EMPTY {
                label_of_root[r] = count;
                count += 1;
            }
            labels.push(label_of_root[r]);
        }
        (labels, count)
    }
}
