//! An instance's generated charts at a texel scale: the content rectangle
//! of every chart, the texel coordinates of its vertices, the output UVs
//! (and vertex remap) once the rectangles are placed, and the scaling down
//! of charts that do not fit the largest atlas.
//!
//! Data comes from the [`Piece`]s of [`super::charts`], for every instance
//! without a usable authored layout; the rectangles go to the packer
//! ([`super::pack`]) and, with the positions it returns, the UVs and remap
//! go into the instance's [`PlannedInstance`](super::PlannedInstance).

use glam::DVec2;

use super::authored::Authored;
use super::charts::generate_pieces;
use super::pack::{Group, GroupKind, pack_sorted};
use super::piece::Piece;
use super::{Params, UvInstance};

/// The split of a mesh's vertices: output vertex -> input vertex, and the
/// new triangle list.
type Remap = (Vec<u32>, Vec<u32>);

/// An instance's generated charts at a texel scale.
pub(super) struct Generated {
    pub(super) pieces: Vec<Piece>,
    /// Density factor (1 unless scaled down to fit).
    pub(super) scale: f64,
    /// Content rectangle of every piece, texels.
    pub(super) rects: Vec<[u32; 2]>,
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
    pub(super) fn output(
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

/// Generated charts at full density for every instance without a usable
/// authored layout (`None` for the others).
pub(super) fn generate_charts(
    instances: &[UvInstance],
    layouts: &[Option<Authored>],
    p: &Params,
) -> Vec<Option<Generated>> {
    let mut generated: Vec<Option<Generated>> = Vec::with_capacity(instances.len());
    for (i, inst) in instances.iter().enumerate() {
        if layouts[i].is_some() {
            generated.push(None);
        } else {
            let pieces = generate_pieces(inst, p);
            generated.push(Some(Generated::new(pieces, 1.0, p)));
        }
    }
    generated
}

/// Scales down (warned) every instance whose charts do not fit the largest
/// atlas alone, updating its group's rectangles; returns the candidate
/// atlas sizes, grown beyond the largest only when charts fit no atlas at
/// any scale.
pub(super) fn fit_oversized(
    groups: &mut [Group],
    generated: &mut [Option<Generated>],
    p: &Params,
) -> Vec<u32> {
    let mut sizes = p.sizes.clone();
    for group in groups {
        let GroupKind::Generated(i) = group.kind else {
            continue;
        };
        let max = *sizes.last().expect("sizes");
        if pack_sorted(&group.rects, max, p.gutter).is_some() {
            continue;
        }
        let g = generated[i].take().expect("generated");
        let fitted = fit_generated(g, max, p);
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
    sizes
}
