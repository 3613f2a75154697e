//! Splitting a generated chart into two or three slabs along one of its
//! axes when that saves enough padded box area, so an L- or U-shaped chart
//! becomes rectangles instead of one mostly empty box.
//!
//! Data comes from [`super::charts`] (each chart right after its flood
//! fill); the split is applied again to each child, depth first, and the
//! final [`Piece`]s (rebuilt by [`super::piece::build_piece`]) go back to
//! it in order.

use glam::DVec2;

use super::Params;
use super::geometry::{UnionFind, bounds};
use super::piece::{Piece, build_piece};

/// A split must reduce the summed padded box area below this fraction of
/// the parent's.
const SPLIT_GAIN: f64 = 0.9;

/// Padded texel area of a box of `extent` metres.
fn padded_cost(extent: DVec2, p: &Params) -> f64 {
    let g = p.gutter as f64 + 1.0;
    (extent.x * p.tpm + g) * (extent.y * p.tpm + g)
}

/// Most candidate cut positions considered per axis.
const MAX_CUTS: usize = 128;

/// Splits a chart recursively, depth first, while a split saves packing
/// area; the final pieces in order.
pub(super) fn split_chart(chart: Piece, weld: &[u32], p: &Params) -> Vec<Piece> {
    let mut stack = vec![chart];
    let mut done = Vec::new();
    while let Some(piece) = stack.pop() {
        match try_split(&piece, weld, p) {
            Some(children) => stack.extend(children.into_iter().rev()),
            None => done.push(piece),
        }
    }
    done
}

/// A split candidate: its summed padded cost, the triangles in axis order,
/// and the slab boundaries in that order.
type Slabs = (f64, Vec<usize>, Vec<usize>);

/// Splits a piece into two or three slabs along one of its axes (by
/// triangle centroid) when that saves enough padded box area; the slabs'
/// connected components become pieces. Three slabs let a U-shaped chart
/// lose its hole in one step, where no single cut helps.
fn try_split(piece: &Piece, weld: &[u32], p: &Params) -> Option<Vec<Piece>> {
    let n = piece.tris.len();
    if n < 2 {
        return None;
    }
    let parent = padded_cost(piece.extent, p);
    let centroid: Vec<DVec2> = piece
        .tris
        .iter()
        .map(|t| t.iter().map(|&l| piece.coords[l as usize]).sum::<DVec2>() / 3.0)
        .collect();
    // (cost, order, slab boundaries in `order`)
    let mut best: Option<Slabs> = None;
    for axis in [0, 1] {
        consider_axis(piece, &centroid, axis, p, &mut best);
    }
    let (cost, order, slabs) = best?;
    if cost >= SPLIT_GAIN * parent || cost.is_nan() {
        return None;
    }
    let mut children = Vec::new();
    for w in slabs.windows(2) {
        let mut part: Vec<usize> = order[w[0]..w[1]].to_vec();
        part.sort_unstable();
        for comp in components(piece, &part, weld) {
            let ids = comp.iter().map(|&t| piece.tri_ids[t]).collect();
            let tris = comp.iter().map(|&t| piece.tris[t]).collect();
            children.push(build_piece(ids, tris, &piece.verts, &piece.coords));
        }
    }
    Some(children)
}

/// Every two- and three-slab split along `axis`, each replacing `best`
/// when strictly cheaper.
fn consider_axis(
    piece: &Piece,
    centroid: &[DVec2],
    axis: usize,
    p: &Params,
    best: &mut Option<Slabs>,
) {
    let n = piece.tris.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        centroid[a][axis]
            .total_cmp(&centroid[b][axis])
            .then(a.cmp(&b))
    });
    let cuts = candidate_cuts(centroid, &order, axis);
    if cuts.is_empty() {
        return;
    }
    // Block k spans order[edges[k]..edges[k + 1]].
    let mut edges = Vec::with_capacity(cuts.len() + 2);
    edges.push(0);
    edges.extend_from_slice(&cuts);
    edges.push(n);
    let blocks = edges.len() - 1;
    let cost = block_costs(piece, &order, &edges, p);
    let c = |a: usize, b: usize| cost[a * (blocks + 1) + b];
    let mut consider = |total: f64, slabs: Vec<usize>| {
        if best.as_ref().is_none_or(|(c, _, _)| total < *c) {
            *best = Some((total, order.clone(), slabs));
        }
    };
    for (c1, &e1) in edges.iter().enumerate().take(blocks).skip(1) {
        consider(c(0, c1) + c(c1, blocks), vec![0, e1, n]);
    }
    for c1 in 1..blocks {
        for c2 in c1 + 1..blocks {
            let total = c(0, c1) + c(c1, c2) + c(c2, blocks);
            consider(total, vec![0, edges[c1], edges[c2], n]);
        }
    }
}

/// Cuts only between distinct centroid values (rows of a grid stay
/// together), at most MAX_CUTS of them, evenly chosen: positions in
/// `order`.
fn candidate_cuts(centroid: &[DVec2], order: &[usize], axis: usize) -> Vec<usize> {
    let n = order.len();
    let mut cuts: Vec<usize> = (1..n)
        .filter(|&i| centroid[order[i - 1]][axis] < centroid[order[i]][axis])
        .collect();
    if cuts.len() > MAX_CUTS {
        let all = cuts;
        cuts = (0..MAX_CUTS)
            .map(|k| all[k * all.len() / MAX_CUTS])
            .collect();
        cuts.dedup();
    }
    cuts
}

/// The padded cost of every run of blocks: `cost[a * (blocks + 1) + b]`
/// for blocks `a..b` (b exclusive), block k spanning
/// `order[edges[k]..edges[k + 1]]`.
fn block_costs(piece: &Piece, order: &[usize], edges: &[usize], p: &Params) -> Vec<f64> {
    let tri_box = |t: usize| bounds(piece.tris[t].iter().map(|&l| piece.coords[l as usize]));
    let blocks = edges.len() - 1;
    let block_box: Vec<(DVec2, DVec2)> = (0..blocks)
        .map(|k| {
            order[edges[k]..edges[k + 1]]
                .iter()
                .map(|&t| tri_box(t))
                .fold(
                    (DVec2::INFINITY, DVec2::NEG_INFINITY),
                    |(lo, hi), (a, b)| (lo.min(a), hi.max(b)),
                )
        })
        .collect();
    // cost[a][b]: padded cost of blocks a..b (b exclusive).
    let mut cost = vec![0.0f64; (blocks + 1) * (blocks + 1)];
    for a in 0..blocks {
        let (mut lo, mut hi) = (DVec2::INFINITY, DVec2::NEG_INFINITY);
        for b in a + 1..=blocks {
            lo = lo.min(block_box[b - 1].0);
            hi = hi.max(block_box[b - 1].1);
            cost[a * (blocks + 1) + b] = padded_cost(hi - lo, p);
        }
    }
    cost
}

/// Connected components (through welded edges) of a subset of a piece's
/// triangles, each in ascending order, ordered by their first triangle.
fn components(piece: &Piece, subset: &[usize], weld: &[u32]) -> Vec<Vec<usize>> {
    let w = |l: u32| weld[piece.verts[l as usize] as usize];
    let mut edges = Vec::with_capacity(subset.len() * 3);
    for (k, &t) in subset.iter().enumerate() {
        let tri = piece.tris[t];
        for e in 0..3 {
            let (a, b) = (w(tri[e]), w(tri[(e + 1) % 3]));
            if a != b {
                edges.push((a.min(b), a.max(b), k as u32));
            }
        }
    }
    edges.sort_unstable();
    let mut uf = UnionFind::new(subset.len());
    for e in edges.windows(2) {
        if (e[0].0, e[0].1) == (e[1].0, e[1].1) {
            uf.union(e[0].2, e[1].2);
        }
    }
    let (label, count) = uf.labels();
    let mut out = vec![Vec::new(); count as usize];
    for (k, &t) in subset.iter().enumerate() {
        out[label[k] as usize].push(t);
    }
    out
}
