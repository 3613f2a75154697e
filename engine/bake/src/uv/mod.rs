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
//!
//! # Modules
//!
//! This file holds the public types, [`plan_atlases`] and the settings in
//! the planner's form; the steps live in private submodules: `authored`
//! (validating authored layouts, grouping them into shared spaces),
//! `charts` (growing generated charts by flood fill), `piece` (a chart's
//! planar layout and minimum-area box), `split` (splitting a chart into
//! slabs), `generated` (a chart set's texel rectangles and output UVs),
//! `pack` (the skyline packer and atlases) and `geometry` (bounding boxes,
//! triangle overlap, a triangle grid and union-find).

mod authored;
mod charts;
mod generated;
mod geometry;
mod pack;
mod piece;
mod split;

use std::fmt;

use glam::{DVec2, DVec3};

use super::BakeSettings;
use super::raster::{Coverage, for_each_texel};
use authored::{Authored, Space, authored_layouts, group_spaces, warn_scaled_spaces};
use generated::{Generated, fit_oversized, generate_charts};
use pack::{Group, GroupKind, Packing, Placed, pack_groups, packing_groups};

/// Marks an empty texel or an unassigned triangle.
const EMPTY: u32 = u32::MAX;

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
    check_indices(instances);

    // 1. Authored layouts and their spaces.
    let (layouts, source) = authored_layouts(instances, &p);
    let (spaces, space_of) = group_spaces(&layouts, &p);
    warn_scaled_spaces(&spaces);

    // 2. Generated charts.
    let mut generated = generate_charts(instances, &layouts, &p);

    // 3. Packing groups, in order of their first instance.
    let mut groups = packing_groups(&spaces, &space_of, &generated);
    let sizes = fit_oversized(&mut groups, &mut generated, &p);
    let packing = pack_groups(&groups, &sizes, p.gutter);

    // 4. Final UVs and coverage.
    let layouts = Layouts {
        layouts,
        source,
        spaces,
        space_of,
        generated,
    };
    let placement = placements(&groups, &layouts.spaces, &packing, instances.len());
    layouts.plan(instances, placement, &packing)
}

/// Asserts that every instance's triangles index its own vertices.
fn check_indices(instances: &[UvInstance]) {
    for (i, inst) in instances.iter().enumerate() {
        let n = inst.positions.len();
        assert!(
            inst.indices.iter().all(|&v| (v as usize) < n),
            "lightmap instance {i}: vertex index out of range ({n} vertices)"
        );
    }
}

/// Where each instance's packed rectangles went: its atlas and the content
/// position of each rectangle (the members of a space share its one).
fn placements(
    groups: &[Group],
    spaces: &[Space],
    packing: &Packing,
    n: usize,
) -> Vec<Option<Placed>> {
    let mut placement: Vec<Option<Placed>> = vec![None; n];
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
    placement
}

/// Every instance's layout once steps 1 to 3 of [`plan_atlases`] are done,
/// indexed by instance: the authored layout and its space, or the
/// generated charts.
struct Layouts {
    layouts: Vec<Option<Authored>>,
    source: Vec<UvSource>,
    spaces: Vec<Space>,
    space_of: Vec<Option<usize>>,
    generated: Vec<Option<Generated>>,
}

impl Layouts {
    /// Step 4: every instance's final UVs and covered texels at its
    /// placement, and the occupancy of every atlas.
    fn plan(
        &self,
        instances: &[UvInstance],
        mut placement: Vec<Option<Placed>>,
        packing: &Packing,
    ) -> AtlasPlan {
        let mut planned = Vec::with_capacity(instances.len());
        let mut covered = vec![0u64; packing.atlases.len()];
        for (i, inst) in instances.iter().enumerate() {
            let (atlas, pos) = placement[i].take().expect("every instance is placed");
            let size = packing.atlases.get(atlas as usize).copied().unwrap_or(1);
            let mut out = self.instance(i, inst, atlas, &pos, size as f64);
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

    /// Instance `i` placed in `atlas` (of `s` texels a side) with its
    /// rectangles' content at `pos`; texels not counted yet.
    fn instance(
        &self,
        i: usize,
        inst: &UvInstance,
        atlas: u32,
        pos: &[[u32; 2]],
        s: f64,
    ) -> PlannedInstance {
        match (&self.layouts[i], self.space_of[i]) {
            (Some(l), Some(sp)) => {
                let space = &self.spaces[sp];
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
                    source: self.source[i],
                    uv,
                    remap: None,
                    texels: 0,
                    space: Some(sp as u32),
                    charts: l.charts,
                    scale: side / space.exact.max(side),
                }
            }
            _ => {
                let g = self.generated[i].as_ref().expect("generated");
                let (uv, remap) = g.output(inst, pos, s);
                PlannedInstance {
                    atlas,
                    source: self.source[i],
                    uv,
                    remap,
                    texels: 0,
                    space: None,
                    charts: g.pieces.len() as u32,
                    scale: g.scale,
                }
            }
        }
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

#[cfg(test)]
mod tests;
