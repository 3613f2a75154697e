//! Lightmap UVs: validating authored layouts, generating charts, and
//! packing everything into atlases.
//!
//! Input: one [`UvInstance`] per static object (world-space positions,
//! triangles, the mesh's authored lightmap UVs if any). Output: an
//! [`AtlasPlan`]: atlas sizes, and per instance its atlas, the atlas-space
//! UV of every vertex (after splitting, if generated charts had to split
//! vertices) and its covered texel count.
//!
//! Conventions (as in [`super::raster`]): atlas UV (0, 0) is the top-left
//! corner of texel (0, 0); texel `(x, y)` covers `[x, x + 1] x [y, y + 1]`
//! in texel units; `uv = texel_coordinate / atlas_size`.
//!
//! # Authored UVs
//!
//! An instance's authored UVs are used when all of these hold (checked in
//! this order; the first failure is the [`GenerateReason`]):
//! one UV per vertex; no material map samples the set with a tiling
//! transform; every referenced UV finite and inside `[0, 1]`; non-zero
//! total UV area; no two UV triangles overlap (an exact separating-axis
//! test with a 1/1000-texel tolerance, and the texel-centre test: no
//! texel centre inside two triangles at the resolution in use); and
//! charts (connected components of UV triangles sharing a UV edge, i.e.
//! both endpoints bit-identical) keep the gutter at the resolution in
//! use: between the conservative texels of two different charts at least
//! `gutter_texels` empty texels (Chebyshev distance > `gutter_texels`),
//! the same rule the packer guarantees for generated charts. A rejected
//! layout is logged once per instance with `log::warn!` naming the
//! reason (a mesh without lightmap UVs only at `log::info!`: that is the
//! normal case, not a defect).
//!
//! Several instances may share one UV space (a level exported with one
//! lightmap layout over several meshes). Valid instances are grouped
//! greedily in input order: an instance joins the first space whose
//! layout, together with its own, still passes the overlap and gutter
//! tests at the joint resolution, else it opens a new space (a second
//! instance of the same mesh overlaps the first and gets its own; a space
//! whose UV area plus the newcomer's exceeds 1 is skipped untested). A
//! space's resolution (the "resolution in use") is
//! `sqrt(world area / UV area) * texels_per_metre` over all its triangles,
//! rounded up to a multiple of 4, at least 8, and at most the largest side
//! that fits the largest atlas with its gutters (then the space is scaled
//! down, with a warning). The space's `[0, 1]²` square becomes one
//! `side x side` rectangle of the atlas, placed at an integer texel offset.
//!
//! # Generated UVs
//!
//! Charts are grown by flood fill (breadth first, triangles in index
//! order as seeds) across edges shared by position (vertices welded by
//! exact position, so split-normal meshes still connect), accepting
//! triangles whose face normal is within `chart_angle_degrees` of the
//! chart's first triangle; zero-area triangles join any chart that reaches
//! them. The chart is projected onto the plane of its area-weighted
//! average normal; a second flood fill keeps only triangles that are not
//! flipped and do not overlap one already kept in that projection (the
//! rest seed later charts), so a chart never overlaps itself even on a
//! spiral. Each chart is then rotated so its minimum-area bounding box
//! (over the convex hull's edge directions) is axis-aligned with the
//! longer side along x, and split recursively into the two or three
//! slabs along x or y (by triangle centroid, cuts between distinct
//! centroid rows) that most reduce the summed padded box area
//! `(w + g + 1)(h + g + 1)`, when that saves at least 10%: an L- or
//! U-shaped floor becomes rectangles instead of one mostly empty box,
//! while a disc or a square stays whole. Charts are scaled by
//! `texels_per_metre`; a chart of `e` texels gets a `ceil(e)` texel
//! rectangle (at least 1) with the chart centred in it. Vertices used by
//! more than one chart are duplicated; the [`PlannedInstance::remap`]
//! says which input vertex each output vertex copies, and the triangle
//! order is kept.
//!
//! # Packing, gutters and borders
//!
//! Every space and chart is one content rectangle of `w x h` texels (its
//! triangles lie within it). With `g = gutter_texels`, each is packed as a
//! `(w + g) x (h + g)` footprint into the region `[g, S) x [g, S)` of an
//! `S x S` atlas, content at the footprint's top-left. So there are at
//! least `g` empty texels between the contents of any two rectangles and
//! between any content and every atlas edge (conservative coverage of a
//! chart never leaves its rectangle). Packing is a skyline bottom-left
//! packer (lowest top edge, then leftmost), rectangles sorted by height,
//! then width, descending, then input order. The atlas is the smallest
//! power-of-two square from 64 up to `max_atlas_size` (and
//! `max_atlas_size` itself if it is not a power of two) that fits
//! everything. When nothing fits, instances are assigned first-fit in
//! input order to atlases of the largest size (an instance, or a shared
//! space, never spans atlases), and each atlas is then shrunk to the
//! smallest size that fits its contents. An instance whose generated
//! charts do not fit the largest atlas alone is scaled down until they do
//! (warned). Everything is deterministic: no hash-map iteration, ties
//! broken by index.

use std::fmt;

use glam::{DVec2, DVec3};

use super::BakeSettings;
use super::raster::{Coverage, for_each_texel};

/// The split of a mesh's vertices: output vertex -> input vertex, and the
/// new triangle list.
type Remap = (Vec<u32>, Vec<u32>);

/// Marks an empty texel or an unassigned triangle.
const EMPTY: u32 = u32::MAX;
/// A split must reduce the summed padded box area below this fraction of
/// the parent's.
const SPLIT_GAIN: f64 = 0.9;

/// One static object to lightmap.
#[derive(Clone, Debug, PartialEq)]
pub struct UvInstance<'a> {
    /// World-space positions, one per mesh vertex.
    pub positions: Vec<DVec3>,
    /// Triangle list (every index must be < `positions.len()`).
    pub indices: &'a [u32],
    /// The mesh's authored lightmap UVs (its second UV set, or a set of its
    /// own), one per vertex, if any.
    pub authored: Option<&'a [[f32; 2]]>,
    /// True when a material map samples the same UV set with a tiling
    /// transform or the set repeats outside `[0, 1]` (then it is a texture
    /// layout, not a lightmap layout).
    pub tiled_by_material: bool,
}

/// The atlases and every instance's place in them.
#[derive(Clone, Debug, PartialEq)]
pub struct AtlasPlan {
    /// Width and height of every atlas, texels (square powers of two, see
    /// the module docs).
    pub atlases: Vec<[u32; 2]>,
    /// One per input instance, in input order.
    pub instances: Vec<PlannedInstance>,
    /// Fraction of each atlas's texels whose centre some triangle covers.
    pub occupancy: Vec<f64>,
}

/// One instance's lightmap placement. `atlas`, `uv` and `remap` have the
/// meaning of the same fields of [`super::BakedInstance`].
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedInstance {
    /// Atlas index (0 for an instance without triangles, also when there
    /// are no atlases).
    pub atlas: u32,
    /// Where the UVs came from.
    pub source: UvSource,
    /// Atlas-space UV of every output vertex: the input vertices when
    /// `remap` is `None` (unused vertices get (0, 0)), else the vertices
    /// `remap` lists.
    pub uv: Vec<[f32; 2]>,
    /// When vertices had to be split at chart boundaries: for each output
    /// vertex the input vertex it copies, and the new triangle list (same
    /// triangle order as the input). `None` when the input vertices and
    /// triangles are kept.
    pub remap: Option<(Vec<u32>, Vec<u32>)>,
    /// Atlas texels whose centre this instance's triangles cover.
    pub texels: u64,
    /// For authored UVs, the index of the shared UV space (in order of
    /// creation); `None` for generated UVs.
    pub space: Option<u32>,
    /// Number of charts: generated charts, or the authored layout's UV
    /// charts.
    pub charts: u32,
    /// Texel density actually used over the requested one: 1 unless the
    /// instance (or its space) was scaled down to fit the largest atlas;
    /// for a space, its side over the unclamped side.
    pub scale: f64,
}

/// Where an instance's lightmap UVs came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UvSource {
    /// The mesh's own lightmap UVs, used as authored (placed in the atlas
    /// with their UV space).
    Authored,
    /// Charts generated by [`plan_atlases`], for the given reason.
    Generated(GenerateReason),
}

/// Why an instance's authored UVs were not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GenerateReason {
    /// The mesh has no lightmap UVs.
    Missing,
    /// The authored set does not have one UV per vertex.
    WrongLength,
    /// A referenced UV is outside `[0, 1]` or not finite.
    OutsideUnitSquare,
    /// The UV triangles have no area at all (nothing to lightmap).
    Degenerate,
    /// Two UV triangles overlap (or one texel centre is inside two).
    Overlapping,
    /// A material map samples the set as a tiling texture layout.
    TiledByMaterial,
    /// Two charts are closer than `gutter_texels` empty texels at the
    /// resolution in use.
    GutterTooSmall,
}

impl fmt::Display for GenerateReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Missing => "the mesh has no lightmap UVs",
            Self::WrongLength => "the lightmap UV set does not have one UV per vertex",
            Self::OutsideUnitSquare => "lightmap UVs outside [0, 1]",
            Self::Degenerate => "the lightmap UV triangles have no area",
            Self::Overlapping => "lightmap UV triangles overlap",
            Self::TiledByMaterial => "a material tiles the lightmap UV set",
            Self::GutterTooSmall => "lightmap UV charts are closer than the gutter",
        })
    }
}

/// Plans lightmap atlases for `instances` under `settings` (see the module
/// docs for every rule). Deterministic: the same input gives the same
/// output, bit for bit.
///
/// # Panics
/// If an index is out of range, or `texels_per_metre` is not positive and
/// finite.
pub fn plan_atlases(instances: &[UvInstance], settings: &BakeSettings) -> AtlasPlan {
    let p = Params::new(settings);
    for (i, inst) in instances.iter().enumerate() {
        let n = inst.positions.len();
        assert!(
            inst.indices.iter().all(|&v| (v as usize) < n),
            "lightmap instance {i}: vertex index out of range ({n} vertices)"
        );
    }

    // 1. Authored layouts and their spaces.
    let mut layouts: Vec<Option<Authored>> = Vec::with_capacity(instances.len());
    let mut source = Vec::with_capacity(instances.len());
    for (i, inst) in instances.iter().enumerate() {
        match authored_layout(inst, &p) {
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
    let mut spaces: Vec<Space> = Vec::new();
    let mut space_of: Vec<Option<usize>> = vec![None; instances.len()];
    for i in 0..instances.len() {
        let Some(l) = &layouts[i] else {
            continue;
        };
        let mut joined = None;
        for (s, space) in spaces.iter().enumerate() {
            // Layouts whose areas add up to more than the square overlap.
            if space.uv + l.uv > 1.0 + 1e-6 {
                continue;
            }
            let (side, exact) = space_side(space.world + l.world, space.uv + l.uv, &p);
            // The newcomer first: a clash with it shows early.
            let mut members: Vec<&Authored> = vec![l];
            members.extend(
                space
                    .members
                    .iter()
                    .map(|&m| layouts[m].as_ref().expect("space member")),
            );
            if check_texels(&members, side, p.gutter).is_ok() {
                joined = Some((s, side, exact));
                break;
            }
        }
        match joined {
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
                let (side, exact) = space_side(l.world, l.uv, &p);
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

    // 2. Generated charts.
    let mut generated: Vec<Option<Generated>> = Vec::with_capacity(instances.len());
    for (i, inst) in instances.iter().enumerate() {
        if layouts[i].is_some() {
            generated.push(None);
        } else {
            let pieces = generate_pieces(inst, &p);
            generated.push(Some(Generated::new(pieces, 1.0, &p)));
        }
    }

    // 3. Packing groups, in order of their first instance.
    let mut groups: Vec<Group> = Vec::new();
    let mut group_of_space = vec![usize::MAX; spaces.len()];
    for i in 0..instances.len() {
        if let Some(s) = space_of[i] {
            if group_of_space[s] == usize::MAX {
                group_of_space[s] = groups.len();
                groups.push(Group {
                    kind: GroupKind::Space(s),
                    rects: vec![[spaces[s].side; 2]],
                });
            }
        } else {
            groups.push(Group {
                kind: GroupKind::Generated(i),
                rects: generated[i].as_ref().expect("generated").rects.clone(),
            });
        }
    }
    let mut sizes = p.sizes.clone();
    for group in &mut groups {
        let GroupKind::Generated(i) = group.kind else {
            continue;
        };
        let max = *sizes.last().expect("sizes");
        if pack_sorted(&group.rects, max, p.gutter).is_some() {
            continue;
        }
        let g = generated[i].take().expect("generated");
        let fitted = fit_generated(g, max, &p);
        log::warn!(
            "lightmap instance {i}: its charts do not fit a {max}² atlas; texel density scaled by {:.3}",
            fitted.scale
        );
        group.rects = fitted.rects.clone();
        generated[i] = Some(fitted);
        // Pathological: many tiny charts that fit no atlas at any scale.
        while pack_sorted(&group.rects, *sizes.last().expect("sizes"), p.gutter).is_none() {
            let last = *sizes.last().expect("sizes");
            let next = last
                .checked_next_power_of_two()
                .filter(|&n| n > last)
                .unwrap_or(last * 2);
            log::warn!("lightmap instance {i}: charts need an atlas larger than {last}");
            sizes.push(next);
        }
    }
    let packing = pack_groups(&groups, &sizes, p.gutter);

    // 4. Final UVs and coverage.
    let mut planned = Vec::with_capacity(instances.len());
    let mut covered = vec![0u64; packing.atlases.len()];
    let mut placement: Vec<Option<(u32, Vec<[u32; 2]>)>> = vec![None; instances.len()];
    for (gi, group) in groups.iter().enumerate() {
        let (atlas, ref pos) = packing.placed[gi];
        match group.kind {
            GroupKind::Space(s) => {
                for &m in &spaces[s].members {
                    placement[m] = Some((atlas, pos.clone()));
                }
            }
            GroupKind::Generated(i) => placement[i] = Some((atlas, pos.clone())),
        }
    }
    for (i, inst) in instances.iter().enumerate() {
        let (atlas, pos) = placement[i].take().expect("every instance is placed");
        let size = packing.atlases.get(atlas as usize).copied().unwrap_or(1);
        let s = size as f64;
        let mut out = match (&layouts[i], space_of[i]) {
            (Some(l), Some(sp)) => {
                let space = &spaces[sp];
                let side = space.side as f64;
                let origin = DVec2::new(pos[0][0] as f64, pos[0][1] as f64);
                let uv: Vec<[f32; 2]> = inst
                    .authored
                    .expect("authored")
                    .iter()
                    .map(|&[u, v]| {
                        let t = origin + DVec2::new(u as f64, v as f64) * side;
                        [(t.x / s) as f32, (t.y / s) as f32]
                    })
                    .collect();
                PlannedInstance {
                    atlas,
                    source: source[i],
                    uv,
                    remap: None,
                    texels: 0,
                    space: Some(sp as u32),
                    charts: l.charts,
                    scale: side / space.exact.max(side),
                }
            }
            _ => {
                let g = generated[i].as_ref().expect("generated");
                let (uv, remap) = g.output(inst, &pos, s);
                PlannedInstance {
                    atlas,
                    source: source[i],
                    uv,
                    remap,
                    texels: 0,
                    space: None,
                    charts: g.pieces.len() as u32,
                    scale: g.scale,
                }
            }
        };
        if let Some(&size) = packing.atlases.get(atlas as usize) {
            out.texels = count_texels(&out, inst.indices, size);
            covered[atlas as usize] += out.texels;
        }
        planned.push(out);
    }
    let occupancy = packing
        .atlases
        .iter()
        .zip(&covered)
        .map(|(&s, &c)| c as f64 / (s as f64 * s as f64))
        .collect();
    AtlasPlan {
        atlases: packing.atlases.iter().map(|&s| [s, s]).collect(),
        instances: planned,
        occupancy,
    }
}

/// Centre-covered texels of an instance's triangles at its final UVs.
fn count_texels(inst: &PlannedInstance, indices: &[u32], size: u32) -> u64 {
    let idx = match &inst.remap {
        Some((_, new)) => new.as_slice(),
        None => indices,
    };
    let s = size as f64;
    let mut n = 0u64;
    for t in idx.chunks_exact(3) {
        let tri = [t[0], t[1], t[2]].map(|v| {
            let [u, w] = inst.uv[v as usize];
            DVec2::new(u as f64, w as f64) * s
        });
        for_each_texel(tri, [size, size], Coverage::Centre, |_, _| n += 1);
    }
    n
}

/// Settings in the form the planner uses.
struct Params {
    tpm: f64,
    gutter: u32,
    cos_angle: f64,
    /// Candidate atlas sizes, ascending.
    sizes: Vec<u32>,
    /// Largest space side that fits the largest atlas with its gutters.
    max_side: u32,
}

impl Params {
    fn new(s: &BakeSettings) -> Self {
        assert!(
            s.texels_per_metre.is_finite() && s.texels_per_metre > 0.0,
            "texels_per_metre must be positive, got {}",
            s.texels_per_metre
        );
        let max = s.max_atlas_size.max(1);
        let mut sizes = Vec::new();
        let mut n = 64u32;
        while n <= max {
            sizes.push(n);
            n = match n.checked_mul(2) {
                Some(n) => n,
                None => break,
            };
        }
        if sizes.last() != Some(&max) {
            sizes.push(max);
        }
        let gutter = s.gutter_texels;
        let max_side = (max.saturating_sub(gutter.saturating_mul(2)) / 4 * 4).max(4);
        Self {
            tpm: s.texels_per_metre,
            gutter,
            cos_angle: s.chart_angle_degrees.to_radians().cos(),
            sizes,
            max_side,
        }
    }
}

// ---------------------------------------------------------------------------
// Authored layouts

/// An instance's authored UV triangles and their charts.
struct Authored {
    /// UV triangles (UV units).
    tris: Vec<[DVec2; 3]>,
    /// Chart of every triangle.
    chart: Vec<u32>,
    charts: u32,
    world: f64,
    uv: f64,
}

/// A group of authored instances sharing one UV space.
struct Space {
    members: Vec<usize>,
    world: f64,
    uv: f64,
    /// Side in texels (clamped).
    side: u32,
    /// Side before rounding and clamping.
    exact: f64,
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

// ---------------------------------------------------------------------------
// Generated charts

/// A final chart: a connected set of triangles with planar coordinates
/// (metres, min-area-box aligned, min corner at the origin).
#[derive(Clone, Debug)]
struct Piece {
    /// Input triangle indices.
    tri_ids: Vec<u32>,
    /// The triangles over `verts` (piece-local indices).
    tris: Vec<[u32; 3]>,
    /// Input vertex of every piece vertex.
    verts: Vec<u32>,
    /// Planar coordinates of every piece vertex, metres.
    coords: Vec<DVec2>,
    /// Size of the bounding box, metres.
    extent: DVec2,
}

/// An instance's generated charts at a texel scale.
struct Generated {
    pieces: Vec<Piece>,
    /// Density factor (1 unless scaled down to fit).
    scale: f64,
    /// Content rectangle of every piece, texels.
    rects: Vec<[u32; 2]>,
    /// Texel coordinates of every piece vertex within its rectangle.
    local: Vec<Vec<DVec2>>,
}

impl Generated {
    fn new(pieces: Vec<Piece>, scale: f64, p: &Params) -> Self {
        let density = p.tpm * scale;
        let mut rects = Vec::with_capacity(pieces.len());
        let mut local = Vec::with_capacity(pieces.len());
        for piece in &pieces {
            let e = piece.extent * density;
            let dim = |v: f64| ((v - 1e-6).ceil().min(u32::MAX as f64 / 4.0) as u32).max(1);
            let (w, h) = (dim(e.x), dim(e.y));
            let room = DVec2::new(w as f64, h as f64);
            // Shrink (by rounding amounts only) so the chart fits its box.
            let fit = |r: f64, v: f64| if v > r { r / v } else { 1.0 };
            let f = fit(room.x, e.x).min(fit(room.y, e.y));
            let offset = (room - e * f) * 0.5;
            local.push(
                piece
                    .coords
                    .iter()
                    .map(|&c| (c * (density * f) + offset).clamp(DVec2::ZERO, room))
                    .collect(),
            );
            rects.push([w, h]);
        }
        Self {
            pieces,
            scale,
            rects,
            local,
        }
    }

    /// Output UVs (and the remap when vertices are split) for the pieces
    /// placed at `pos` in an atlas of `size` texels.
    fn output(
        &self,
        inst: &UvInstance,
        pos: &[[u32; 2]],
        size: f64,
    ) -> (Vec<[f32; 2]>, Option<Remap>) {
        let nv = inst.positions.len();
        let uv_of = |k: usize, l: usize| {
            let o = DVec2::new(pos[k][0] as f64, pos[k][1] as f64);
            let t = (o + self.local[k][l]) / size;
            [t.x as f32, t.y as f32]
        };
        let mut uses = vec![0u32; nv];
        for piece in &self.pieces {
            for &v in &piece.verts {
                uses[v as usize] += 1;
            }
        }
        if uses.iter().all(|&u| u <= 1) {
            let mut uv = vec![[0.0f32; 2]; nv];
            for (k, piece) in self.pieces.iter().enumerate() {
                for (l, &v) in piece.verts.iter().enumerate() {
                    uv[v as usize] = uv_of(k, l);
                }
            }
            return (uv, None);
        }
        let mut uv = Vec::new();
        let mut remap = Vec::new();
        let mut indices = vec![0u32; inst.indices.len() / 3 * 3];
        for (k, piece) in self.pieces.iter().enumerate() {
            let base = remap.len() as u32;
            for (l, &v) in piece.verts.iter().enumerate() {
                remap.push(v);
                uv.push(uv_of(k, l));
            }
            for (&t, tri) in piece.tri_ids.iter().zip(&piece.tris) {
                for c in 0..3 {
                    indices[t as usize * 3 + c] = base + tri[c];
                }
            }
        }
        (uv, Some((remap, indices)))
    }
}

/// Scales an instance's charts down until they fit one `max`² atlas.
fn fit_generated(g: Generated, max: u32, p: &Params) -> Generated {
    let bin = max.saturating_sub(p.gutter) as f64;
    let area: f64 = g
        .pieces
        .iter()
        .map(|c| {
            let e = c.extent * p.tpm * g.scale;
            (e.x + p.gutter as f64 + 1.0) * (e.y + p.gutter as f64 + 1.0)
        })
        .sum();
    let mut scale = g.scale * (bin * bin * 0.8 / area).sqrt().min(0.95);
    let pieces = g.pieces;
    for _ in 0..200 {
        let next = Generated::new(pieces.clone(), scale, p);
        if pack_sorted(&next.rects, max, p.gutter).is_some() {
            return next;
        }
        scale *= 0.9;
    }
    Generated::new(pieces, scale, p)
}

/// Generates an instance's charts (see the module docs).
fn generate_pieces(inst: &UvInstance, p: &Params) -> Vec<Piece> {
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

/// A piece from a subset of triangles over source vertices: compacts the
/// vertices (first-use order) and aligns its minimum-area box.
fn build_piece(tri_ids: Vec<u32>, tris: Vec<[u32; 3]>, src_verts: &[u32], src: &[DVec2]) -> Piece {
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

/// Padded texel area of a box of `extent` metres.
fn padded_cost(extent: DVec2, p: &Params) -> f64 {
    let g = p.gutter as f64 + 1.0;
    (extent.x * p.tpm + g) * (extent.y * p.tpm + g)
}

/// Most candidate cut positions considered per axis.
const MAX_CUTS: usize = 128;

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
    let tri_box = |t: usize| bounds(piece.tris[t].iter().map(|&l| piece.coords[l as usize]));
    // (cost, order, slab boundaries in `order`)
    let mut best: Option<(f64, Vec<usize>, Vec<usize>)> = None;
    for axis in [0, 1] {
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| {
            centroid[a][axis]
                .total_cmp(&centroid[b][axis])
                .then(a.cmp(&b))
        });
        // Cuts only between distinct centroid values (rows of a grid stay
        // together), at most MAX_CUTS of them, evenly chosen.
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
        if cuts.is_empty() {
            continue;
        }
        // Block k spans order[edges[k]..edges[k + 1]].
        let mut edges = Vec::with_capacity(cuts.len() + 2);
        edges.push(0);
        edges.extend_from_slice(&cuts);
        edges.push(n);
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
        let c = |a: usize, b: usize| cost[a * (blocks + 1) + b];
        let mut consider = |total: f64, slabs: Vec<usize>| {
            if best.as_ref().is_none_or(|(c, _, _)| total < *c) {
                best = Some((total, order.clone(), slabs));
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

// ---------------------------------------------------------------------------
// Packing

/// What a packing group holds.
#[derive(Clone, Copy, Debug)]
enum GroupKind {
    Space(usize),
    Generated(usize),
}

/// Rectangles that must share one atlas: a UV space, or one instance's
/// generated charts.
struct Group {
    kind: GroupKind,
    rects: Vec<[u32; 2]>,
}

/// Result of packing groups: atlas sizes, and per group its atlas and the
/// content position of each of its rectangles.
struct Packing {
    atlases: Vec<u32>,
    placed: Vec<(u32, Vec<[u32; 2]>)>,
}

/// A skyline bottom-left packer over a `width x height` bin.
#[derive(Clone, Debug)]
struct Skyline {
    width: u32,
    height: u32,
    /// `(x, y, w)`: the skyline is at height `y` over `[x, x + w)`;
    /// contiguous, ascending x, covering the whole width.
    segs: Vec<(u32, u32, u32)>,
}

impl Skyline {
    fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            segs: vec![(0, 0, width)],
        }
    }

    /// Places a `w x h` rectangle at the lowest top edge (then leftmost)
    /// position; `None` if it fits nowhere.
    fn insert(&mut self, w: u32, h: u32) -> Option<[u32; 2]> {
        if w == 0 || h == 0 {
            return Some([0, 0]);
        }
        let mut best: Option<(u32, u32, usize)> = None;
        for i in 0..self.segs.len() {
            let x = self.segs[i].0;
            if x.checked_add(w).is_none_or(|e| e > self.width) {
                break;
            }
            let mut y = 0;
            let mut covered = 0u32;
            let mut j = i;
            while covered < w {
                y = y.max(self.segs[j].1);
                covered += self.segs[j].2;
                j += 1;
            }
            if y.checked_add(h).is_none_or(|t| t > self.height) {
                continue;
            }
            if best.is_none_or(|(top, bx, _)| (y + h, x) < (top, bx)) {
                best = Some((y + h, x, i));
            }
        }
        let (top, x, i) = best?;
        let end = x + w;
        // Replace the segments under [x, end) with one at `top`.
        let mut j = i;
        while j < self.segs.len() && self.segs[j].0 < end {
            j += 1;
        }
        let last = self.segs[j - 1];
        let tail = (last.0 + last.2 > end).then(|| (end, last.1, last.0 + last.2 - end));
        self.segs
            .splice(i..j, std::iter::once((x, top, w)).chain(tail));
        // Merge equal neighbours.
        let mut merged: Vec<(u32, u32, u32)> = Vec::with_capacity(self.segs.len());
        for &s in &self.segs {
            match merged.last_mut() {
                Some(m) if m.1 == s.1 => m.2 += s.2,
                _ => merged.push(s),
            }
        }
        self.segs = merged;
        Some([x, top - h])
    }
}

/// Rectangle indices in packing order: height, then width, descending,
/// then index.
fn packing_order(rects: &[[u32; 2]]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..rects.len()).collect();
    order.sort_by_key(|&i| {
        (
            std::cmp::Reverse(rects[i][1]),
            std::cmp::Reverse(rects[i][0]),
            i,
        )
    });
    order
}

/// Inserts content rectangles (padded by the gutter) into a skyline, in
/// packing order; returns the content positions in input order.
fn insert_all(sky: &mut Skyline, rects: &[[u32; 2]], gutter: u32) -> Option<Vec<[u32; 2]>> {
    let mut pos = vec![[0u32; 2]; rects.len()];
    for i in packing_order(rects) {
        let [w, h] = rects[i];
        let at = sky.insert(w.checked_add(gutter)?, h.checked_add(gutter)?)?;
        pos[i] = [at[0] + gutter, at[1] + gutter];
    }
    Some(pos)
}

/// Packs content rectangles into one `size`² atlas; content positions.
fn pack_sorted(rects: &[[u32; 2]], size: u32, gutter: u32) -> Option<Vec<[u32; 2]>> {
    let bin = size.checked_sub(gutter)?;
    insert_all(&mut Skyline::new(bin, bin), rects, gutter)
}

/// Packs the groups into atlases (see the module docs).
fn pack_groups(groups: &[Group], sizes: &[u32], gutter: u32) -> Packing {
    let split = |all: &[[u32; 2]]| {
        let mut at = 0;
        groups
            .iter()
            .map(|g| {
                let v = all[at..at + g.rects.len()].to_vec();
                at += g.rects.len();
                v
            })
            .collect::<Vec<_>>()
    };
    let all: Vec<[u32; 2]> = groups
        .iter()
        .flat_map(|g| g.rects.iter().copied())
        .collect();
    if all.is_empty() {
        return Packing {
            atlases: Vec::new(),
            placed: groups.iter().map(|_| (0, Vec::new())).collect(),
        };
    }
    for &size in sizes {
        if let Some(pos) = pack_sorted(&all, size, gutter) {
            return Packing {
                atlases: vec![size],
                placed: split(&pos).into_iter().map(|p| (0, p)).collect(),
            };
        }
    }
    // Several atlases of the largest size, first fit in group order.
    let max = *sizes.last().expect("sizes");
    let bin = max - gutter;
    let footprint = |r: &[[u32; 2]]| -> u64 {
        r.iter()
            .map(|&[w, h]| (w + gutter) as u64 * (h + gutter) as u64)
            .sum()
    };
    struct Open {
        sky: Skyline,
        area: u64,
        groups: Vec<usize>,
    }
    let mut open: Vec<Open> = Vec::new();
    let mut placed: Vec<(u32, Vec<[u32; 2]>)> = Vec::with_capacity(groups.len());
    for (gi, g) in groups.iter().enumerate() {
        let area = footprint(&g.rects);
        let mut done = None;
        for (a, o) in open.iter_mut().enumerate() {
            if o.area + area > bin as u64 * bin as u64 {
                continue;
            }
            let mut sky = o.sky.clone();
            if let Some(pos) = insert_all(&mut sky, &g.rects, gutter) {
                o.sky = sky;
                o.area += area;
                o.groups.push(gi);
                done = Some((a as u32, pos));
                break;
            }
        }
        let entry = match done {
            Some(d) => d,
            None => {
                let mut sky = Skyline::new(bin, bin);
                let pos = insert_all(&mut sky, &g.rects, gutter)
                    .expect("every group fits the largest atlas alone");
                open.push(Open {
                    sky,
                    area,
                    groups: vec![gi],
                });
                ((open.len() - 1) as u32, pos)
            }
        };
        placed.push(entry);
    }
    // Shrink each atlas to the smallest size that holds its groups.
    let mut atlases = Vec::with_capacity(open.len());
    for (a, o) in open.iter().enumerate() {
        let rects: Vec<[u32; 2]> = o
            .groups
            .iter()
            .flat_map(|&g| groups[g].rects.iter().copied())
            .collect();
        let mut size = max;
        for &s in sizes {
            if let Some(pos) = pack_sorted(&rects, s, gutter) {
                let mut at = 0;
                for &g in &o.groups {
                    let n = groups[g].rects.len();
                    placed[g] = (a as u32, pos[at..at + n].to_vec());
                    at += n;
                }
                size = s;
                break;
            }
        }
        atlases.push(size);
    }
    Packing { atlases, placed }
}

// ---------------------------------------------------------------------------
// Geometry helpers

/// Bounding box of points (`(+inf, -inf)` when empty).
fn bounds(points: impl IntoIterator<Item = DVec2>) -> (DVec2, DVec2) {
    points
        .into_iter()
        .fold((DVec2::INFINITY, DVec2::NEG_INFINITY), |(lo, hi), q| {
            (lo.min(q), hi.max(q))
        })
}

/// Whether two triangles overlap with positive area: no separating axis
/// among the six edge normals, intervals overlapping by more than `tol`.
/// Triangles thinner than `tol` overlap nothing.
fn tris_overlap(a: &[DVec2; 3], b: &[DVec2; 3], tol: f64) -> bool {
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
struct TriGrid {
    lo: DVec2,
    scale: DVec2,
    res: usize,
    cells: Vec<Vec<u32>>,
}

impl TriGrid {
    fn new(lo: DVec2, hi: DVec2, res: usize) -> Self {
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

    fn insert(&mut self, id: u32, a: DVec2, b: DVec2) {
        let (x0, x1, y0, y1) = self.range(a, b);
        for y in y0..=y1 {
            for x in x0..=x1 {
                self.cells[y * self.res + x].push(id);
            }
        }
    }

    /// Whether `f` is true for any triangle in the cells `[a, b]` touches.
    fn any(&self, a: DVec2, b: DVec2, mut f: impl FnMut(u32) -> bool) -> bool {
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
struct UnionFind(Vec<u32>);

impl UnionFind {
    fn new(n: usize) -> Self {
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

    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.0[hi as usize] = lo;
        }
    }

    /// Component label of every element (numbered by first element) and
    /// the component count.
    fn labels(&mut self) -> (Vec<u32>, u32) {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> BakeSettings {
        BakeSettings::default()
    }

    /// An owned mesh for building [`UvInstance`]s.
    struct TestMesh {
        positions: Vec<DVec3>,
        indices: Vec<u32>,
        uv: Option<Vec<[f32; 2]>>,
    }

    impl TestMesh {
        fn instance(&self) -> UvInstance<'_> {
            UvInstance {
                positions: self.positions.clone(),
                indices: &self.indices,
                authored: self.uv.as_deref(),
                tiled_by_material: false,
            }
        }

        fn moved(&self, by: DVec3) -> UvInstance<'_> {
            let mut i = self.instance();
            for p in &mut i.positions {
                *p += by;
            }
            i
        }
    }

    /// A `w x h` metre quad in the xz plane facing +y, with UVs.
    fn quad(w: f64, h: f64, uv: Option<[[f32; 2]; 4]>) -> TestMesh {
        TestMesh {
            positions: vec![
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(w, 0.0, 0.0),
                DVec3::new(w, 0.0, -h),
                DVec3::new(0.0, 0.0, -h),
            ],
            indices: vec![0, 1, 2, 0, 2, 3],
            uv: uv.map(|u| u.to_vec()),
        }
    }

    /// A unit cube; `welded`: 8 shared vertices, else 4 per face.
    fn cube(welded: bool) -> TestMesh {
        let corners: Vec<DVec3> = (0..8)
            .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
            .collect();
        // Faces as corner indices, counter-clockwise seen from outside.
        let faces = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let mut positions = Vec::new();
        let mut indices = Vec::new();
        if welded {
            positions = corners.clone();
        }
        for f in faces {
            let q: [u32; 4] = if welded {
                f.map(|c| c as u32)
            } else {
                let base = positions.len() as u32;
                positions.extend(f.iter().map(|&c| corners[c]));
                [base, base + 1, base + 2, base + 3]
            };
            indices.extend_from_slice(&[q[0], q[1], q[2], q[0], q[2], q[3]]);
        }
        TestMesh {
            positions,
            indices,
            uv: None,
        }
    }

    /// A welded UV sphere of radius `r` (poles single vertices).
    fn sphere(r: f64, seg: u32, rings: u32) -> TestMesh {
        let mut positions = vec![DVec3::new(0.0, r, 0.0)];
        for j in 1..rings {
            let th = std::f64::consts::PI * j as f64 / rings as f64;
            for i in 0..seg {
                let ph = std::f64::consts::TAU * i as f64 / seg as f64;
                positions.push(DVec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()) * r);
            }
        }
        positions.push(DVec3::new(0.0, -r, 0.0));
        let south = positions.len() as u32 - 1;
        let at = |j: u32, i: u32| 1 + (j - 1) * seg + i % seg;
        let mut indices = Vec::new();
        for i in 0..seg {
            indices.extend_from_slice(&[0, at(1, i + 1), at(1, i)]);
            indices.extend_from_slice(&[south, at(rings - 1, i), at(rings - 1, i + 1)]);
        }
        for j in 1..rings - 1 {
            for i in 0..seg {
                let (a, b, c, d) = (at(j, i), at(j, i + 1), at(j + 1, i + 1), at(j + 1, i));
                indices.extend_from_slice(&[a, b, c, a, c, d]);
            }
        }
        TestMesh {
            positions,
            indices,
            uv: None,
        }
    }

    /// The output triangle list of an instance.
    fn out_indices<'a>(p: &'a PlannedInstance, inst: &'a UvInstance) -> &'a [u32] {
        match &p.remap {
            Some((_, new)) => new,
            None => inst.indices,
        }
    }

    /// Checks a plan independently of the planner: every texel centre
    /// claimed at most once, at least `gutter` empty texels between the
    /// conservative texels of different charts (charts = triangles
    /// connected through bit-identical UV points) and to every atlas edge,
    /// texel counts and occupancy as reported, remaps consistent.
    fn check_plan(plan: &AtlasPlan, instances: &[UvInstance], gutter: u32) {
        assert_eq!(plan.instances.len(), instances.len());
        assert_eq!(plan.occupancy.len(), plan.atlases.len());
        let mut centre: Vec<Vec<u32>> = plan
            .atlases
            .iter()
            .map(|a| vec![0; (a[0] * a[1]) as usize])
            .collect();
        let mut owner: Vec<Vec<u32>> = plan
            .atlases
            .iter()
            .map(|a| vec![EMPTY; (a[0] * a[1]) as usize])
            .collect();
        let mut covered = vec![0u64; plan.atlases.len()];
        let mut chart_base = 0u32;
        for (i, (p, inst)) in plan.instances.iter().zip(instances).enumerate() {
            let idx = out_indices(p, inst);
            assert_eq!(idx.len(), inst.indices.len() / 3 * 3);
            if let Some((remap, new)) = &p.remap {
                assert_eq!(remap.len(), p.uv.len());
                assert!(remap.iter().all(|&r| (r as usize) < inst.positions.len()));
                assert!(new.iter().all(|&v| (v as usize) < p.uv.len()));
                for (k, &v) in new.iter().enumerate() {
                    assert_eq!(
                        remap[v as usize], inst.indices[k],
                        "instance {i} corner {k}"
                    );
                }
            } else {
                assert_eq!(p.uv.len(), inst.positions.len());
            }
            if idx.is_empty() {
                continue;
            }
            let a = p.atlas as usize;
            let [w, h] = plan.atlases[a];
            let s = w as f64;
            // Charts by shared UV points.
            let key = |v: u32| {
                let [x, y] = p.uv[v as usize];
                (x.to_bits(), y.to_bits())
            };
            let mut keys: Vec<((u32, u32), u32)> = idx
                .iter()
                .enumerate()
                .map(|(k, &v)| (key(v), (k / 3) as u32))
                .collect();
            keys.sort_unstable();
            let mut uf = UnionFind::new(idx.len() / 3);
            for w in keys.windows(2) {
                if w[0].0 == w[1].0 {
                    uf.union(w[0].1, w[1].1);
                }
            }
            let (label, count) = uf.labels();
            let mut texels = 0u64;
            for (t, c) in idx.chunks_exact(3).enumerate() {
                let tri = [c[0], c[1], c[2]].map(|v| {
                    let [x, y] = p.uv[v as usize];
                    DVec2::new(x as f64, y as f64) * s
                });
                for_each_texel(tri, [w, h], Coverage::Centre, |x, y| {
                    centre[a][(y * w + x) as usize] += 1;
                    texels += 1;
                });
                let chart = chart_base + label[t];
                for_each_texel(tri, [w, h], Coverage::Conservative, |x, y| {
                    let o = &mut owner[a][(y * w + x) as usize];
                    assert!(
                        *o == EMPTY || *o == chart,
                        "instance {i}: texel ({x}, {y}) in two charts"
                    );
                    *o = chart;
                });
            }
            assert_eq!(texels, p.texels, "instance {i} texel count");
            covered[a] += texels;
            chart_base += count;
        }
        for (a, &[w, h]) in plan.atlases.iter().enumerate() {
            assert!(
                centre[a].iter().all(|&c| c <= 1),
                "atlas {a}: a texel centre claimed twice"
            );
            let occ = covered[a] as f64 / (w as f64 * h as f64);
            assert!((occ - plan.occupancy[a]).abs() < 1e-12);
            let g = gutter as i64;
            let own = |x: i64, y: i64| owner[a][(y * w as i64 + x) as usize];
            for y in 0..h as i64 {
                for x in 0..w as i64 {
                    let c = own(x, y);
                    if c == EMPTY {
                        continue;
                    }
                    assert!(
                        x >= g && y >= g && x < w as i64 - g && y < h as i64 - g,
                        "atlas {a}: texel ({x}, {y}) within the border gutter"
                    );
                    for dy in -g..=g {
                        for dx in -g..=g {
                            let o = own(x + dx, y + dy);
                            assert!(
                                o == EMPTY || o == c,
                                "atlas {a}: charts {c} and {o} closer than {gutter} empty texels at ({x}, {y})"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn cube_charts_do_not_overlap_and_keep_the_gutter() {
        for welded in [false, true] {
            let mesh = cube(welded);
            let inst = [mesh.instance()];
            let plan = plan_atlases(&inst, &settings());
            check_plan(&plan, &inst, 2);
            let p = &plan.instances[0];
            assert_eq!(p.source, UvSource::Generated(GenerateReason::Missing));
            assert_eq!(p.charts, 6);
            // 16 x 16 texels a face.
            assert_eq!(p.texels, 6 * 256);
            assert_eq!(plan.atlases, vec![[64, 64]]);
            if welded {
                let (remap, _) = p.remap.as_ref().expect("welded corners are split");
                assert_eq!(remap.len(), 24);
            } else {
                assert!(p.remap.is_none());
            }
        }
    }

    #[test]
    fn texel_density_of_a_quad() {
        let mesh = quad(2.0, 1.0, None);
        let inst = [mesh.instance()];
        let plan = plan_atlases(&inst, &settings());
        check_plan(&plan, &inst, 2);
        let p = &plan.instances[0];
        assert_eq!(p.charts, 1);
        assert_eq!(p.texels, 32 * 16);
        assert_eq!(plan.atlases, vec![[64, 64]]);
        let (lo, hi) = bounds(
            p.uv.iter()
                .map(|&[u, v]| DVec2::new(u as f64, v as f64) * 64.0),
        );
        let e = hi - lo;
        assert!(
            (e.x - 32.0).abs() < 1e-3 && (e.y - 16.0).abs() < 1e-3,
            "{e}"
        );
        // Placed at the gutter from the border, on whole texels.
        assert_eq!(lo, DVec2::new(2.0, 2.0));
    }

    #[test]
    fn sphere_gets_several_charts_and_a_valid_remap() {
        let mesh = sphere(3.0, 32, 16);
        let inst = [mesh.instance()];
        let plan = plan_atlases(&inst, &settings());
        check_plan(&plan, &inst, 2);
        let p = &plan.instances[0];
        assert!(p.charts > 10, "{} charts", p.charts);
        let (remap, new) = p.remap.as_ref().expect("split vertices");
        assert!(remap.len() > mesh.positions.len());
        assert_eq!(new.len(), mesh.indices.len());
        for (k, &v) in new.iter().enumerate() {
            let out = inst[0].positions[remap[v as usize] as usize];
            assert_eq!(out, inst[0].positions[mesh.indices[k] as usize]);
        }
        // Total texels close to the sphere's area in texels.
        let area = 4.0 * std::f64::consts::PI * 9.0 * 256.0;
        assert!(
            (p.texels as f64) > 0.8 * area && (p.texels as f64) < 1.3 * area,
            "{}",
            p.texels
        );
    }

    #[test]
    fn authored_uvs_are_checked() {
        let good = [[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]];
        let s = settings();
        let source = |mesh: &TestMesh, tiled: bool| {
            let mut i = mesh.instance();
            i.tiled_by_material = tiled;
            let inst = [i];
            let plan = plan_atlases(&inst, &s);
            check_plan(&plan, &inst, 2);
            plan.instances[0].source
        };
        let made = UvSource::Generated;
        assert_eq!(
            source(&quad(1.0, 1.0, Some(good)), false),
            UvSource::Authored
        );
        assert_eq!(
            source(&quad(1.0, 1.0, None), false),
            made(GenerateReason::Missing)
        );
        assert_eq!(
            source(&quad(1.0, 1.0, Some(good)), true),
            made(GenerateReason::TiledByMaterial)
        );
        let mut outside = good;
        outside[2] = [1.2, 0.9];
        assert_eq!(
            source(&quad(1.0, 1.0, Some(outside)), false),
            made(GenerateReason::OutsideUnitSquare)
        );
        // Both triangles on the same UV triangle.
        let folded = [[0.1, 0.1], [0.9, 0.1], [0.1, 0.9], [0.9, 0.1]];
        assert_eq!(
            source(&quad(1.0, 1.0, Some(folded)), false),
            made(GenerateReason::Overlapping)
        );
        let mut short = quad(1.0, 1.0, Some(good));
        short.uv.as_mut().unwrap().pop();
        assert_eq!(source(&short, false), made(GenerateReason::WrongLength));
        let flat = [[0.5, 0.5]; 4];
        assert_eq!(
            source(&quad(1.0, 1.0, Some(flat)), false),
            made(GenerateReason::Degenerate)
        );
        // Two charts (separate quads) 0.88 texels apart at the resolution
        // in use (world 2 m², UV 0.28: sqrt(7.14) * 16 = 42.8, so 44
        // texels), then 8.8 texels apart.
        let two = |gap: f32| {
            let mut m = quad(1.0, 1.0, None);
            let other: Vec<DVec3> = m.positions.iter().map(|&p| p + DVec3::X * 5.0).collect();
            m.positions.extend(other);
            m.indices.extend_from_slice(&[4, 5, 6, 4, 6, 7]);
            let (a0, a1) = (0.05f32, 0.4f32);
            let (b0, b1) = (a1 + gap, a1 + gap + 0.35);
            m.uv = Some(vec![
                [a0, 0.05],
                [a1, 0.05],
                [a1, 0.45],
                [a0, 0.45],
                [b0, 0.05],
                [b1, 0.05],
                [b1, 0.45],
                [b0, 0.45],
            ]);
            m
        };
        assert_eq!(
            source(&two(0.02), false),
            made(GenerateReason::GutterTooSmall)
        );
        assert_eq!(source(&two(0.2), false), UvSource::Authored);
    }

    #[test]
    fn instances_of_one_mesh_get_their_own_spaces() {
        let mesh = quad(
            1.0,
            1.0,
            Some([[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]]),
        );
        let inst = [mesh.instance(), mesh.moved(DVec3::new(0.0, 3.0, 0.0))];
        let plan = plan_atlases(&inst, &settings());
        check_plan(&plan, &inst, 2);
        let [a, b] = [&plan.instances[0], &plan.instances[1]];
        assert_eq!(
            (a.source, b.source),
            (UvSource::Authored, UvSource::Authored)
        );
        assert_eq!((a.space, b.space), (Some(0), Some(1)));
        assert_ne!(a.uv, b.uv);
        // Side: sqrt(1 / 0.64) * 16 = 20 texels; 0.8 of it covered.
        assert_eq!(a.texels, 16 * 16);
    }

    fn corridor_instances(c: &phong_corridor::Corridor, authored: bool) -> Vec<UvInstance<'_>> {
        c.meshes
            .iter()
            .map(|m| UvInstance {
                positions: m
                    .positions
                    .iter()
                    .map(|p| DVec3::from(p.map(f64::from)))
                    .collect(),
                indices: &m.indices,
                authored: authored.then_some(m.uv1.as_slice()),
                tiled_by_material: false,
            })
            .collect()
    }

    #[test]
    fn corridor_authored_layout_is_one_space() {
        let c = phong_corridor::build();
        let inst = corridor_instances(&c, true);
        let plan = plan_atlases(&inst, &settings());
        check_plan(&plan, &inst, 2);
        for (p, m) in plan.instances.iter().zip(&c.meshes) {
            assert_eq!(p.source, UvSource::Authored, "{}", m.name);
            assert_eq!(p.space, Some(0), "{}", m.name);
            assert_eq!(p.atlas, 0);
            assert!(p.remap.is_none());
        }
        assert_eq!(plan.atlases.len(), 1);
        println!(
            "corridor, authored UVs: atlases {:?}, occupancy {:?}, texels {}",
            plan.atlases,
            plan.occupancy,
            plan.instances.iter().map(|p| p.texels).sum::<u64>()
        );
        assert!(plan.occupancy[0] > 0.4);
    }

    #[test]
    fn corridor_generated_charts_pack_densely() {
        let c = phong_corridor::build();
        let inst = corridor_instances(&c, false);
        let plan = plan_atlases(&inst, &settings());
        check_plan(&plan, &inst, 2);
        for p in &plan.instances {
            assert_eq!(p.source, UvSource::Generated(GenerateReason::Missing));
        }
        println!(
            "corridor, generated UVs: atlases {:?}, occupancy {:?}, charts {}, texels {}",
            plan.atlases,
            plan.occupancy,
            plan.instances.iter().map(|p| p.charts).sum::<u32>(),
            plan.instances.iter().map(|p| p.texels).sum::<u64>()
        );
        assert_eq!(plan.atlases.len(), 1);
        assert!(plan.occupancy[0] >= 0.5, "occupancy {:?}", plan.occupancy);
        // Deterministic.
        assert_eq!(plan, plan_atlases(&inst, &settings()));
    }

    #[test]
    fn planning_is_deterministic() {
        let meshes = [sphere(0.7, 24, 12), cube(true), quad(3.0, 0.5, None)];
        let inst: Vec<UvInstance> = meshes.iter().map(|m| m.instance()).collect();
        let a = plan_atlases(&inst, &settings());
        let b = plan_atlases(&inst, &settings());
        assert_eq!(a, b);
        check_plan(&a, &inst, 2);
    }

    #[test]
    fn too_much_for_one_atlas_opens_more_and_scales_the_oversized() {
        let s = BakeSettings {
            max_atlas_size: 128,
            ..settings()
        };
        // Each 5 m x 5 m quad is 80² texels: one per 128² atlas.
        let mesh = quad(5.0, 5.0, None);
        let inst: Vec<UvInstance> = (0..3)
            .map(|k| mesh.moved(DVec3::new(0.0, k as f64, 0.0)))
            .collect();
        let plan = plan_atlases(&inst, &s);
        check_plan(&plan, &inst, 2);
        assert_eq!(plan.atlases, vec![[128, 128]; 3]);
        let atlases: Vec<u32> = plan.instances.iter().map(|p| p.atlas).collect();
        assert_eq!(atlases, vec![0, 1, 2]);
        // A 20 m quad (320 texels) does not fit 128 at all: scaled.
        let big = quad(20.0, 20.0, None);
        let inst = [big.instance()];
        let plan = plan_atlases(&inst, &s);
        check_plan(&plan, &inst, 2);
        assert_eq!(plan.atlases, vec![[128, 128]]);
        assert!(plan.instances[0].scale < 0.4);
    }

    #[test]
    fn spiral_ramp_charts_never_overlap() {
        // A helical ramp with a gentle pitch: every normal is within the
        // chart angle, but a flat projection would overlap itself.
        let (turns, steps, r0, r1, pitch) = (2.0, 96, 1.0, 2.0, 0.3);
        let mut positions = Vec::new();
        for k in 0..=steps {
            let a = std::f64::consts::TAU * turns * k as f64 / steps as f64;
            let y = pitch * a / std::f64::consts::TAU;
            for r in [r0, r1] {
                positions.push(DVec3::new(r * a.cos(), y, r * a.sin()));
            }
        }
        let mut indices = Vec::new();
        for k in 0..steps as u32 {
            let (a, b, c, d) = (2 * k, 2 * k + 1, 2 * k + 3, 2 * k + 2);
            indices.extend_from_slice(&[a, c, b, a, d, c]);
        }
        let mesh = TestMesh {
            positions,
            indices,
            uv: None,
        };
        let inst = [mesh.instance()];
        let plan = plan_atlases(&inst, &settings());
        check_plan(&plan, &inst, 2);
        assert!(plan.instances[0].charts >= 2);
    }
}
