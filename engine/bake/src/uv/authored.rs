//! Authored lightmap layouts: validating an instance's own lightmap UVs,
//! grouping valid layouts into shared UV spaces, and the texel tests of a
//! space.
//!
//! Input: the [`UvInstance`]s (their authored UVs) and the planner's
//! [`Params`]. Output: per instance an [`Authored`] layout (its UV
//! triangles, charts and areas) or the [`GenerateReason`] it was rejected
//! for, and the [`Space`]s with their texel sides; the packer places each
//! space as one rectangle and [`super::plan_atlases`] maps its `[0, 1]²`
//! square there (rules in the module docs of [`super`]).

use glam::DVec2;

use super::geometry::{TriGrid, UnionFind, bounds, tris_overlap};
use super::{EMPTY, GenerateReason, Params, UvInstance, UvSource};
use crate::raster::{Coverage, for_each_texel};

/// An instance's authored UV triangles and their charts.
pub(super) struct Authored {
    /// UV triangles (UV units).
    tris: Vec<[DVec2; 3]>,
    /// Chart of every triangle.
    chart: Vec<u32>,
    pub(super) charts: u32,
    pub(super) world: f64,
    pub(super) uv: f64,
}

/// A group of authored instances sharing one UV space.
pub(super) struct Space {
    pub(super) members: Vec<usize>,
    pub(super) world: f64,
    pub(super) uv: f64,
    /// Side in texels (clamped).
    pub(super) side: u32,
    /// Side before rounding and clamping.
    pub(super) exact: f64,
}

/// The texel side of a UV space (see the module docs) and the unclamped
/// value.
fn space_side(world: f64, uv: f64, p: &Params) -> (u32, f64) {
    let exact = (world / uv).sqrt() * p.tpm;
    let side = if !exact.is_finite() || exact >= p.max_side as f64 {
        p.max_side
    } else {
        (((exact / 4.0 - 1e-6).ceil() as u32) * 4).clamp(8.min(p.max_side), p.max_side)
    };
    (side, if exact.is_finite() { exact } else { f64::MAX })
}

/// Validates an instance's authored UVs on their own.
fn authored_layout(inst: &UvInstance, p: &Params) -> Result<Authored, GenerateReason> {
    let uvs = inst.authored.ok_or(GenerateReason::Missing)?;
    if uvs.len() != inst.positions.len() {
        return Err(GenerateReason::WrongLength);
    }
    if inst.tiled_by_material {
        return Err(GenerateReason::TiledByMaterial);
    }
    let inside = |v: f32| v.is_finite() && (0.0..=1.0).contains(&v);
    if !inst
        .indices
        .iter()
        .all(|&i| inside(uvs[i as usize][0]) && inside(uvs[i as usize][1]))
    {
        return Err(GenerateReason::OutsideUnitSquare);
    }
    let uv_at = |i: u32| {
        let [u, v] = uvs[i as usize];
        DVec2::new(u as f64, v as f64)
    };
    let mut tris = Vec::with_capacity(inst.indices.len() / 3);
    let (mut world, mut uv) = (0.0, 0.0);
    for t in inst.indices.chunks_exact(3) {
        let q = [t[0], t[1], t[2]].map(uv_at);
        let w = [t[0], t[1], t[2]].map(|i| inst.positions[i as usize]);
        let wa = 0.5 * (w[1] - w[0]).cross(w[2] - w[0]).length();
        if wa.is_finite() {
            world += wa;
        }
        uv += 0.5 * (q[1] - q[0]).perp_dot(q[2] - q[0]).abs();
        tris.push(q);
    }
    if uv <= 0.0 {
        return Err(GenerateReason::Degenerate);
    }
    // Charts: triangles sharing a UV edge (bit-identical endpoints).
    let key = |i: u32| {
        let [u, v] = uvs[i as usize];
        ((u + 0.0).to_bits(), (v + 0.0).to_bits())
    };
    let mut edges = Vec::with_capacity(inst.indices.len());
    for (t, c) in inst.indices.chunks_exact(3).enumerate() {
        for k in 0..3 {
            let (a, b) = (key(c[k]), key(c[(k + 1) % 3]));
            if a != b {
                edges.push((a.min(b), a.max(b), t as u32));
            }
        }
    }
    edges.sort_unstable();
    let mut uf = UnionFind::new(tris.len());
    for w in edges.windows(2) {
        if (w[0].0, w[0].1) == (w[1].0, w[1].1) {
            uf.union(w[0].2, w[1].2);
        }
    }
    let (chart, charts) = uf.labels();
    let layout = Authored {
        tris,
        chart,
        charts,
        world,
        uv,
    };
    let (side, _) = space_side(world, uv, p);
    if geometric_overlap(&layout.tris, 1e-3 / side as f64) {
        return Err(GenerateReason::Overlapping);
    }
    check_texels(&[&layout], side, p.gutter)?;
    Ok(layout)
}

/// Whether any two triangles overlap with positive area (beyond `tol`).
fn geometric_overlap(tris: &[[DVec2; 3]], tol: f64) -> bool {
    if tris.is_empty() {
        return false;
    }
    let (lo, hi) = bounds(tris.iter().flatten().copied());
    let res = ((tris.len() as f64).sqrt().ceil() as usize).clamp(1, 256);
    let mut grid = TriGrid::new(lo, hi, res);
    for (t, tri) in tris.iter().enumerate() {
        let (a, b) = bounds(tri.iter().copied());
        if grid.any(a, b, |o| tris_overlap(tri, &tris[o as usize], tol)) {
            return true;
        }
        grid.insert(t as u32, a, b);
    }
    false
}

/// The texel tests of one UV space at `side` texels: no texel centre in two
/// triangles, and at least `gutter` empty texels between the conservative
/// texels of different charts.
fn check_texels(layouts: &[&Authored], side: u32, gutter: u32) -> Result<(), GenerateReason> {
    let n = side as usize;
    let size = [side, side];
    let s = side as f64;
    let mut centre = vec![false; n * n];
    let mut owner = vec![EMPTY; if gutter > 0 { n * n } else { 0 }];
    let mut base = 0u32;
    for l in layouts {
        for (t, tri) in l.tris.iter().enumerate() {
            let tt = tri.map(|q| q * s);
            let mut clash = false;
            for_each_texel(tt, size, Coverage::Centre, |x, y| {
                let i = y as usize * n + x as usize;
                clash |= centre[i];
                centre[i] = true;
            });
            if clash {
                return Err(GenerateReason::Overlapping);
            }
            if gutter > 0 {
                let c = base + l.chart[t];
                let mut touch = false;
                for_each_texel(tt, size, Coverage::Conservative, |x, y| {
                    let i = y as usize * n + x as usize;
                    touch |= owner[i] != EMPTY && owner[i] != c;
                    owner[i] = c;
                });
                if touch {
                    return Err(GenerateReason::GutterTooSmall);
                }
            }
        }
        base += l.charts;
    }
    if gutter == 0 {
        return Ok(());
    }
    // Only texels on a chart's boundary can be the closest to another chart.
    let r = gutter as i64;
    let at = |x: i64, y: i64| {
        if x < 0 || y < 0 || x >= n as i64 || y >= n as i64 {
            EMPTY
        } else {
            owner[y as usize * n + x as usize]
        }
    };
    for y in 0..n as i64 {
        for x in 0..n as i64 {
            let c = at(x, y);
            if c == EMPTY {
                continue;
            }
            let interior = (-1..=1).all(|dy| (-1..=1).all(|dx| at(x + dx, y + dy) == c));
            if interior {
                continue;
            }
            for dy in -r..=r {
                for dx in -r..=r {
                    let o = at(x + dx, y + dy);
                    if o != EMPTY && o != c {
                        return Err(GenerateReason::GutterTooSmall);
                    }
                }
            }
        }
    }
    Ok(())
}

/// Every instance's authored layout, or why it gets generated charts
/// (logged: a missing set at `info`, any other reason at `warn`).
pub(super) fn authored_layouts(
    instances: &[UvInstance],
    p: &Params,
) -> (Vec<Option<Authored>>, Vec<UvSource>) {
    let mut layouts: Vec<Option<Authored>> = Vec::with_capacity(instances.len());
    let mut source = Vec::with_capacity(instances.len());
    for (i, inst) in instances.iter().enumerate() {
        match authored_layout(inst, p) {
            Ok(l) => {
                layouts.push(Some(l));
                source.push(UvSource::Authored);
            }
            Err(reason) => {
                if reason == GenerateReason::Missing {
                    log::info!("lightmap instance {i}: {reason}; generating charts");
                } else {
                    log::warn!("lightmap instance {i}: {reason}; generating charts");
                }
                layouts.push(None);
                source.push(UvSource::Generated(reason));
            }
        }
    }
    (layouts, source)
}

/// Groups the valid layouts greedily, in input order, into shared UV
/// spaces (see the module docs); the spaces and each instance's space.
pub(super) fn group_spaces(
    layouts: &[Option<Authored>],
    p: &Params,
) -> (Vec<Space>, Vec<Option<usize>>) {
    let mut spaces: Vec<Space> = Vec::new();
    let mut space_of: Vec<Option<usize>> = vec![None; layouts.len()];
    for i in 0..layouts.len() {
        let Some(l) = &layouts[i] else {
            continue;
        };
        match joinable_space(&spaces, layouts, l, p) {
            Some((s, side, exact)) => {
                let space = &mut spaces[s];
                space.members.push(i);
                space.world += l.world;
                space.uv += l.uv;
                space.side = side;
                space.exact = exact;
                space_of[i] = Some(s);
            }
            None => {
                let (side, exact) = space_side(l.world, l.uv, p);
                space_of[i] = Some(spaces.len());
                spaces.push(Space {
                    members: vec![i],
                    world: l.world,
                    uv: l.uv,
                    side,
                    exact,
                });
            }
        }
    }
    (spaces, space_of)
}

/// The first space layout `l` can join (their layouts together still pass
/// the texel tests at the joint resolution), with the joint side and its
/// unclamped value.
fn joinable_space(
    spaces: &[Space],
    layouts: &[Option<Authored>],
    l: &Authored,
    p: &Params,
) -> Option<(usize, u32, f64)> {
    for (s, space) in spaces.iter().enumerate() {
        // Layouts whose areas add up to more than the square overlap.
        if space.uv + l.uv > 1.0 + 1e-6 {
            continue;
        }
        let (side, exact) = space_side(space.world + l.world, space.uv + l.uv, p);
        // The newcomer first: a clash with it shows early.
        let mut members: Vec<&Authored> = vec![l];
        members.extend(
            space
                .members
                .iter()
                .map(|&m| layouts[m].as_ref().expect("space member")),
        );
        if check_texels(&members, side, p.gutter).is_ok() {
            return Some((s, side, exact));
        }
    }
    None
}

/// Warns about every space scaled down to fit the largest atlas.
pub(super) fn warn_scaled_spaces(spaces: &[Space]) {
    for (s, space) in spaces.iter().enumerate() {
        if space.exact > space.side as f64 {
            log::warn!(
                "lightmap UV space {s} (instances {:?}) needs {:.0} texels a side; scaled down to {}",
                space.members,
                space.exact,
                space.side
            );
        }
    }
}
