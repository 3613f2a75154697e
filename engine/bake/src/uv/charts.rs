//! Generated charts: welding vertices by position, growing charts by flood
//! fill within the normal cone, projecting each onto its plane without
//! flips or overlaps, and splitting it where that saves packing area.
//!
//! Input: a [`UvInstance`] (world positions and triangles) and the
//! planner's [`Params`]. Output: the instance's [`Piece`]s, which
//! [`super::generated`] scales to texel rectangles (rules in the module
//! docs of [`super`]).

use glam::{DVec2, DVec3};

use super::geometry::{TriGrid, bounds, tris_overlap};
use super::piece::{Piece, build_piece};
use super::split::try_split;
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

    // Weld by exact position.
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

    // Face normals.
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
    let mut assigned = vec![false; nt];
    let mut cand_stamp = vec![0u32; nt];
    let mut seen_stamp = vec![0u32; nt];
    let mut stamp = 0u32;
    let mut cursor = 0usize;
    let mut local_of = vec![EMPTY; nv];
    let mut pieces = Vec::new();
    let proj = |v: u32, t: DVec3, b: DVec3| {
        let q = pos[v as usize];
        DVec2::new(q.dot(t), q.dot(b))
    };
    loop {
        while cursor < seeds.len() && assigned[seeds[cursor] as usize] {
            cursor += 1;
        }
        if cursor == seeds.len() {
            break;
        }
        let s = seeds[cursor];
        stamp += 1;
        // Pass 1: the normal cone.
        let n0 = normal[s as usize];
        let seed_degenerate = degenerate[s as usize];
        let mut cand = vec![s];
        cand_stamp[s as usize] = stamp;
        let mut head = 0;
        while head < cand.len() {
            let t = cand[head];
            head += 1;
            for &u in &adj[t as usize] {
                let ui = u as usize;
                if assigned[ui] || cand_stamp[ui] == stamp {
                    continue;
                }
                if degenerate[ui] || (!seed_degenerate && normal[ui].dot(n0) >= p.cos_angle) {
                    cand_stamp[ui] = stamp;
                    cand.push(u);
                }
            }
        }
        // The projection plane.
        let sum: DVec3 = cand.iter().map(|&t| face[t as usize]).sum();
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
            .flat_map(|&t| tris[t as usize].map(|v| proj(v, bt, bb)))
            .collect();
        let (lo, hi) = bounds(pts.iter().copied());
        let magnitude = cand
            .iter()
            .flat_map(|&t| tris[t as usize].map(|v| pos[v as usize].abs().max_element()))
            .fold(0.0f64, f64::max);
        let tol = 1e-6 * ((hi - lo).length() + magnitude) + 1e-12;
        // Pass 2: keep what neither flips nor overlaps in the projection.
        let res = ((cand.len() as f64).sqrt().ceil() as usize).clamp(1, 256);
        let mut grid = TriGrid::new(lo, hi, res);
        let mut kept: Vec<u32> = Vec::new();
        let mut kept_tris: Vec<[DVec2; 3]> = Vec::new();
        let mut queue = vec![s];
        seen_stamp[s as usize] = stamp;
        let mut head = 0;
        while head < queue.len() {
            let t = queue[head];
            head += 1;
            let q = tris[t as usize].map(|v| proj(v, bt, bb));
            let (a, b) = bounds(q.iter().copied());
            if t != s {
                let area2 = (q[1] - q[0]).perp_dot(q[2] - q[0]);
                let flipped = !degenerate[t as usize] && area2 <= 0.0;
                if flipped || grid.any(a, b, |o| tris_overlap(&q, &kept_tris[o as usize], tol)) {
                    continue;
                }
            }
            grid.insert(kept.len() as u32, a, b);
            kept.push(t);
            kept_tris.push(q);
            assigned[t as usize] = true;
            for &u in &adj[t as usize] {
                let ui = u as usize;
                if cand_stamp[ui] == stamp && seen_stamp[ui] != stamp {
                    seen_stamp[ui] = stamp;
                    queue.push(u);
                }
            }
        }
        for &t in &cand {
            if !assigned[t as usize] {
                cursor = cursor.min(seed_pos[t as usize]);
            }
        }
        // Chart-local vertices in first-use order.
        let mut verts = Vec::new();
        let mut coords = Vec::new();
        let mut ltris = Vec::with_capacity(kept.len());
        for &t in &kept {
            let lt = tris[t as usize].map(|v| {
                let slot = &mut local_of[v as usize];
                if *slot == EMPTY {
                    *slot = verts.len() as u32;
                    verts.push(v);
                    coords.push(proj(v, bt, bb));
                }
                *slot
            });
            ltris.push(lt);
        }
        for &v in &verts {
            local_of[v as usize] = EMPTY;
        }
        let chart = build_piece(kept, ltris, &verts, &coords);
        // Split where it saves packing area.
        let mut stack = vec![chart];
        let mut done = Vec::new();
        while let Some(piece) = stack.pop() {
            match try_split(&piece, &weld, p) {
                Some(children) => stack.extend(children.into_iter().rev()),
                None => done.push(piece),
            }
        }
        pieces.extend(done);
    }
    pieces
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
