//! Lightmap UVs and tessellation: every rectangle one chart, all charts at
//! one texel density, shelf-packed densest into the atlas; each rectangle
//! tessellated into a grid with its TEXCOORD_0 and TEXCOORD_1.
//!
//! Data comes from the named rectangles of [`crate::build`] (and of
//! [`crate::level`]); it goes out as the [`Corridor`](crate::Corridor)'s
//! meshes, charts and texel density, which the glTF writer serialises.

use glam::DVec3;

use crate::{CELL, CHART_GAP, CHART_MARGIN, Corridor, CorridorLight, CorridorMesh, Rect};

/// Shelf-packs charts of `sizes` (metres, along eu and ev) into the atlas
/// at `density` texels per metre. Returns `[x, y, w, h]` texel rectangles
/// and whether each chart is rotated (its eu along the atlas's v), or None
/// if they do not fit.
fn pack_at(sizes: &[[f64; 2]], density: f64, atlas: u32) -> Option<Vec<([u32; 4], bool)>> {
    let texels = |m: f64| ((m * density).ceil() as u32).max(1);
    let boxes: Vec<(u32, u32, bool)> = sizes
        .iter()
        .map(|&[a, b]| {
            let (w, h) = (texels(a), texels(b));
            if h > w { (h, w, true) } else { (w, h, false) }
        })
        .collect();
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by_key(|&i| {
        (
            std::cmp::Reverse(boxes[i].1),
            std::cmp::Reverse(boxes[i].0),
            i,
        )
    });
    let mut out = vec![([0; 4], false); sizes.len()];
    let (mut x, mut y, mut shelf) = (CHART_MARGIN, CHART_MARGIN, 0);
    for i in order {
        let (w, h, rotated) = boxes[i];
        if x + w + CHART_MARGIN > atlas {
            x = CHART_MARGIN;
            y += shelf + CHART_GAP;
            shelf = 0;
        }
        if x + w + CHART_MARGIN > atlas || y + h + CHART_MARGIN > atlas {
            return None;
        }
        out[i] = ([x, y, w, h], rotated);
        x += w + CHART_GAP;
        shelf = shelf.max(h);
    }
    Some(out)
}

/// The densest layout that fits an `atlas`² atlas, trying densities 1%
/// apart.
fn pack(sizes: &[[f64; 2]], atlas: u32) -> (f64, Vec<([u32; 4], bool)>) {
    let area: f64 = sizes.iter().map(|s| s[0] * s[1]).sum();
    let mut density = (atlas as f64) / area.sqrt();
    loop {
        if let Some(layout) = pack_at(sizes, density, atlas) {
            return (density, layout);
        }
        density *= 0.99;
    }
}

/// Appends `r` to `mesh` as a grid of cells of at most [`CELL`] metres,
/// its lightmap chart at `place` in an `atlas`² atlas.
fn tessellate(
    mesh: &mut CorridorMesh,
    r: &Rect,
    chart: usize,
    place: ([u32; 4], bool),
    atlas: u32,
) {
    let cells = |e: DVec3| ((e.length() / CELL - 1e-9).ceil() as u32).max(1);
    let (nu, nv) = (cells(r.eu), cells(r.ev));
    let n = r.normal();
    let ([x, y, w, h], rotated) = place;
    let atlas = atlas as f64;
    let base = mesh.positions.len() as u32;
    for j in 0..=nv {
        for i in 0..=nu {
            let (a, b) = (i as f64 / nu as f64, j as f64 / nv as f64);
            let p = r.o + r.eu * a + r.ev * b;
            let (ta, tb) = if rotated { (b, a) } else { (a, b) };
            mesh.positions.push(p.as_vec3().to_array());
            mesh.normals.push(n.as_vec3().to_array());
            mesh.uv0.push([
                ((p.dot(r.tex_u) - r.off[0]) / r.tile) as f32,
                ((p.dot(r.tex_v) - r.off[1]) / r.tile) as f32,
            ]);
            mesh.uv1.push([
                ((x as f64 + ta * w as f64) / atlas) as f32,
                ((y as f64 + tb * h as f64) / atlas) as f32,
            ]);
            mesh.chart.push(chart);
        }
    }
    let at = |i: u32, j: u32| base + j * (nu + 1) + i;
    for j in 0..nv {
        for i in 0..nu {
            let (v00, v10, v11, v01) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            mesh.indices
                .extend_from_slice(&[v00, v10, v11, v00, v11, v01]);
        }
    }
}

/// Meshes of `parts` (name, material, rectangles: one lightmap chart each,
/// packed densest into an `atlas`² atlas) with `lights`.
pub(crate) fn assemble(
    parts: impl IntoIterator<Item = (&'static str, usize, Vec<Rect>)>,
    lights: Vec<CorridorLight>,
    atlas: u32,
) -> Corridor {
    let parts: Vec<_> = parts.into_iter().collect();
    let sizes: Vec<[f64; 2]> = parts
        .iter()
        .flat_map(|(_, _, rects)| rects.iter().map(|r| [r.eu.length(), r.ev.length()]))
        .collect();
    let (density, layout) = pack(&sizes, atlas);
    let mut meshes = Vec::new();
    let mut chart = 0;
    for (name, material, rects) in parts {
        let mut mesh = CorridorMesh {
            name,
            material,
            ..Default::default()
        };
        for r in &rects {
            tessellate(&mut mesh, r, chart, layout[chart], atlas);
            chart += 1;
        }
        meshes.push(mesh);
    }
    Corridor {
        meshes,
        lights,
        charts: layout.iter().map(|(r, _)| *r).collect(),
        texels_per_metre: density,
    }
}
