//! Generated charts: welding vertices by position, growing charts by flood
//! fill within the normal cone, projecting each onto its plane without
//! flips or overlaps, and splitting it where that saves packing area.
//!
//! Input: a [`UvInstance`] (world positions and triangles) and the
//! planner's [`Params`]. Output: the instance's [`Piece`]s, split by
//! [`super::split`], which [`super::generated`] scales to texel rectangles
//! (rules in the module docs of [`super`]).

use glam::{DVec2, DVec3};

use super::geometry::{TriGrid, bounds, tris_overlap};
use super::piece::{Piece, build_piece};
use super::split::split_chart;
use super::{EMPTY, Params, UvInstance};

/// Generates an instance's charts (see the module docs).
pub(super) fn generate_pieces(inst: &UvInstance, p: &Params) -> Vec<Piece> {
    let nv = inst.positions.len();
    let pos: Vec<DVec3> = inst
        .positions
        .iter()
        .map(|&q| if q.is_finite() { q } else { DVec3::ZERO })
        .collect();
    let tris: Vec<[u32; 3]> = inst
        .indices
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let nt = tris.len();
    if nt == 0 {
        return Vec::new();
    }
    let weld = weld_by_position(&pos);
    let (face, degenerate) = face_normals(&tris, &pos);
    let normal: Vec<DVec3> = face.iter().map(|n| n.normalize_or_zero()).collect();
    // Adjacency through welded edges.
    let adj = adjacency(&tris, &weld);

    // Flood fill.
    let mut seeds: Vec<u32> = (0..nt as u32)
        .filter(|&t| !degenerate[t as usize])
        .collect();
    seeds.extend((0..nt as u32).filter(|&t| degenerate[t as usize]));
    let mut seed_pos = vec![0usize; nt];
    for (k, &t) in seeds.iter().enumerate() {
        seed_pos[t as usize] = k;
    }
    let mut fill = FloodFill {
        pos,
        tris,
        face,
        normal,
        degenerate,
        adj,
        assigned: vec![false; nt],
        cand_stamp: vec![0u32; nt],
        seen_stamp: vec![0u32; nt],
        stamp: 0u32,
        local_of: vec![EMPTY; nv],
    };
    let mut cursor = 0usize;
    let mut pieces = Vec::new();
    loop {
        while cursor < seeds.len() && fill.assigned[seeds[cursor] as usize] {
            cursor += 1;
        }
        if cursor == seeds.len() {
            break;
        }
        let s = seeds[cursor];
        fill.stamp += 1;
        let cand = fill.normal_cone(s, p.cos_angle);
        let plane = fill.plane(s, &cand);
        let kept = fill.keep(s, &cand, &plane);
        for &t in &cand {
            if !fill.assigned[t as usize] {
                cursor = cursor.min(seed_pos[t as usize]);
            }
        }
        let chart = fill.chart(kept, &plane);
        pieces.extend(split_chart(chart, &weld, p));
    }
    pieces
}

/// Weld ids by exact position (`-0.0` as `0.0`): vertices at the same
/// point share an id; ids ascend with the sorted positions.
fn weld_by_position(pos: &[DVec3]) -> Vec<u32> {
    let nv = pos.len();
    let key = |v: u32| {
        let q = pos[v as usize];
        [
            (q.x + 0.0).to_bits(),
            (q.y + 0.0).to_bits(),
            (q.z + 0.0).to_bits(),
        ]
    };
    let mut order: Vec<u32> = (0..nv as u32).collect();
    order.sort_unstable_by_key(|&v| (key(v), v));
    let mut weld = vec![0u32; nv];
    let mut id = 0u32;
    for (k, &v) in order.iter().enumerate() {
        if k > 0 && key(order[k - 1]) != key(v) {
            id += 1;
        }
        weld[v as usize] = id;
    }
    weld
}

/// Face normals (unnormalised: twice the area) and whether each triangle
/// is degenerate (no area relative to its longest edge, or not finite).
fn face_normals(tris: &[[u32; 3]], pos: &[DVec3]) -> (Vec<DVec3>, Vec<bool>) {
    let face: Vec<DVec3> = tris
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| pos[v as usize]);
            (b - a).cross(c - a)
        })
        .collect();
    let degenerate: Vec<bool> = tris
        .iter()
        .zip(&face)
        .map(|(t, n)| {
            let [a, b, c] = t.map(|v| pos[v as usize]);
            let longest = (b - a)
                .length_squared()
                .max((c - b).length_squared())
                .max((a - c).length_squared());
            n.length() <= 1e-10 * longest || !n.is_finite()
        })
        .collect();
    (face, degenerate)
}

/// A chart's projection plane: a right-handed tangent basis of its normal,
/// the bounds of its candidates in that projection, and the overlap
/// tolerance there.
struct Plane {
    bt: DVec3,
    bb: DVec3,
    lo: DVec2,
    hi: DVec2,
    tol: f64,
}

/// The flood fill over one instance's triangles: the mesh it reads, and
/// the per-triangle state that persists from chart to chart (stamps mark
/// the current chart's candidates and visits).
struct FloodFill {
    pos: Vec<DVec3>,
    tris: Vec<[u32; 3]>,
    face: Vec<DVec3>,
    normal: Vec<DVec3>,
    degenerate: Vec<bool>,
    adj: Vec<Vec<u32>>,
    assigned: Vec<bool>,
    cand_stamp: Vec<u32>,
    seen_stamp: Vec<u32>,
    stamp: u32,
    /// Chart-local index of every input vertex while a chart is built.
    local_of: Vec<u32>,
}

impl FloodFill {
    /// Vertex `v` projected on the basis `(t, b)`.
    fn proj(&self, v: u32, t: DVec3, b: DVec3) -> DVec2 {
        let q = self.pos[v as usize];
        DVec2::new(q.dot(t), q.dot(b))
    }

    /// Pass 1: the unassigned triangles reachable from seed `s` within the
    /// normal cone (degenerate ones join any chart), breadth first, stamped
    /// as candidates.
    fn normal_cone(&mut self, s: u32, cos_angle: f64) -> Vec<u32> {
        let n0 = self.normal[s as usize];
        let seed_degenerate = self.degenerate[s as usize];
        let mut cand = vec![s];
        self.cand_stamp[s as usize] = self.stamp;
        let mut head = 0;
        while head < cand.len() {
            let t = cand[head];
            head += 1;
            for &u in &self.adj[t as usize] {
                let ui = u as usize;
                if self.assigned[ui] || self.cand_stamp[ui] == self.stamp {
                    continue;
                }
                if self.degenerate[ui] || (!seed_degenerate && self.normal[ui].dot(n0) >= cos_angle)
                {
                    self.cand_stamp[ui] = self.stamp;
                    cand.push(u);
                }
            }
        }
        cand
    }

    /// The projection plane of the candidates of seed `s`: their
    /// area-weighted average normal (the seed's, or +z, when that is zero).
    fn plane(&self, s: u32, cand: &[u32]) -> Plane {
        let n0 = self.normal[s as usize];
        let sum: DVec3 = cand.iter().map(|&t| self.face[t as usize]).sum();
        let mut n = sum.normalize_or_zero();
        if n == DVec3::ZERO {
            n = if n0 == DVec3::ZERO { DVec3::Z } else { n0 };
        }
        let (mut bt, mut bb) = n.any_orthonormal_pair();
        if bt.cross(bb).dot(n) < 0.0 {
            std::mem::swap(&mut bt, &mut bb);
        }
        let pts: Vec<DVec2> = cand
            .iter()
            .flat_map(|&t| self.tris[t as usize].map(|v| self.proj(v, bt, bb)))
            .collect();
        let (lo, hi) = bounds(pts.iter().copied());
        let magnitude = cand
            .iter()
            .flat_map(|&t| self.tris[t as usize].map(|v| self.pos[v as usize].abs().max_element()))
            .fold(0.0f64, f64::max);
        let tol = 1e-6 * ((hi - lo).length() + magnitude) + 1e-12;
        Plane {
            bt,
            bb,
            lo,
            hi,
            tol,
        }
    }

    /// Pass 2: from seed `s`, breadth first over the candidates, keeps
    /// (and assigns) what neither flips nor overlaps a triangle already
    /// kept in the projection.
    fn keep(&mut self, s: u32, cand: &[u32], plane: &Plane) -> Vec<u32> {
        let (bt, bb, tol) = (plane.bt, plane.bb, plane.tol);
        let res = ((cand.len() as f64).sqrt().ceil() as usize).clamp(1, 256);
        let mut grid = TriGrid::new(plane.lo, plane.hi, res);
        let mut kept: Vec<u32> = Vec::new();
        let mut kept_tris: Vec<[DVec2; 3]> = Vec::new();
        let mut queue = vec![s];
        self.seen_stamp[s as usize] = self.stamp;
        let mut head = 0;
        while head < queue.len() {
            let t = queue[head];
            head += 1;
            let q = self.tris[t as usize].map(|v| self.proj(v, bt, bb));
            let (a, b) = bounds(q.iter().copied());
            if t != s {
                let area2 = (q[1] - q[0]).perp_dot(q[2] - q[0]);
                let flipped = !self.degenerate[t as usize] && area2 <= 0.0;
                if flipped || grid.any(a, b, |o| tris_overlap(&q, &kept_tris[o as usize], tol)) {
                    continue;
                }
            }
            grid.insert(kept.len() as u32, a, b);
            kept.push(t);
            kept_tris.push(q);
            self.assigned[t as usize] = true;
            for &u in &self.adj[t as usize] {
                let ui = u as usize;
                if self.cand_stamp[ui] == self.stamp && self.seen_stamp[ui] != self.stamp {
                    self.seen_stamp[ui] = self.stamp;
                    queue.push(u);
                }
            }
        }
        kept
    }

    /// The kept triangles as a piece: chart-local vertices in first-use
    /// order, projected on the plane.
    fn chart(&mut self, kept: Vec<u32>, plane: &Plane) -> Piece {
        let mut verts = Vec::new();
        let mut ltris = Vec::with_capacity(kept.len());
        for &t in &kept {
            let local_of = &mut self.local_of;
            let lt = self.tris[t as usize].map(|v| {
                let slot = &mut local_of[v as usize];
                if *slot == EMPTY {
                    *slot = verts.len() as u32;
                    verts.push(v);
                }
                *slot
            });
            ltris.push(lt);
        }
        for &v in &verts {
            self.local_of[v as usize] = EMPTY;
        }
        let coords: Vec<DVec2> = verts
            .iter()
            .map(|&v| self.proj(v, plane.bt, plane.bb))
            .collect();
        build_piece(kept, ltris, &verts, &coords)
    }
}

/// Triangle neighbours through edges shared by welded position, sorted.
fn adjacency(tris: &[[u32; 3]], weld: &[u32]) -> Vec<Vec<u32>> {
    let mut edges = Vec::with_capacity(tris.len() * 3);
    for (t, tri) in tris.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (weld[tri[k] as usize], weld[tri[(k + 1) % 3] as usize]);
            if a != b {
                edges.push((a.min(b), a.max(b), t as u32));
            }
        }
    }
    edges.sort_unstable();
    let mut adj = vec![Vec::new(); tris.len()];
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && (edges[j].0, edges[j].1) == (edges[i].0, edges[i].1) {
            j += 1;
        }
        for x in i..j {
            for y in i..j {
                if edges[x].2 != edges[y].2 {
                    adj[edges[x].2 as usize].push(edges[y].2);
                }
            }
        }
        i = j;
    }
    for a in &mut adj {
        a.sort_unstable();
        a.dedup();
    }
    adj
}
