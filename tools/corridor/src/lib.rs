//! The corridor demo asset: a deterministic generator for
//! `assets/corridor/` (glTF 2.0 JSON, one binary buffer, PNG textures).
//!
//! ```text
//! cargo run -p phong_corridor --example gen_corridor [-- OUT_DIR]
//! ```
//!
//! The corridor is U-shaped: 2.5 m wide, 3 m tall, 45 m along its
//! centreline (20 m north from the entrance, 10 m east, 15 m back south),
//! closed at both ends, with four door frames. Floor, walls, ceiling, door
//! frames and lamp panels are separate meshes with their own materials.
//! Every vertex has POSITION, NORMAL, TEXCOORD_0 (world-scaled tiling) and
//! TEXCOORD_1, a lightmap layout for a [`LIGHTMAP_SIZE`]² atlas: every planar
//! rectangle is one chart, all charts share one texel density (so a chart's
//! size is proportional to its area) and are shelf-packed with at least
//! [`CHART_GAP`] texels between charts and [`CHART_MARGIN`] to the border.
//!
//! Lights (`KHR_lights_punctual`): 36 static ceiling lamps (base layer and
//! the groups `hall_a`, `hall_b`; every fourth one Mixed) and four dynamic
//! lights (two spots, two points). Each light's `extras.phong` carries the
//! exact parameters of the lighting model (`docs/lighting-model.md`), each
//! material's `extras.phong` its Phong colours and shininess. The glTF
//! intensities are only an approximation for other viewers.
//!
//! Output is a pure function of this code: no randomness, no hash-map
//! order, only IEEE-exact arithmetic (no trigonometry) in the geometry and
//! textures, JSON written with sorted keys. A test checks that two runs give
//! identical bytes and that the committed files equal a fresh generation.

use std::io;
use std::path::Path;

pub mod level;

use glam::{DQuat, DVec3};
use image::ImageEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use serde_json::{Value, json};

/// Corridor width, metres.
pub const WIDTH: f64 = 2.5;
/// Corridor height, metres.
pub const HEIGHT: f64 = 3.0;
/// Edge of the lightmap atlas the TEXCOORD_1 layout is packed for, texels.
pub const LIGHTMAP_SIZE: u32 = 512;
/// Texels between two charts of the lightmap layout.
pub const CHART_GAP: u32 = 4;
/// Texels between a chart and the atlas border.
pub const CHART_MARGIN: u32 = 2;
/// The corridor's centreline on the floor, (x, z): entrance first.
pub const CENTRELINE: [[f64; 2]; 4] = [[0.0, 0.0], [0.0, -20.0], [10.0, -20.0], [10.0, -5.0]];

/// Largest edge of a grid cell of the tessellated rectangles, metres (fine
/// enough for Gouraud shading under lamps 1.25 m apart).
const CELL: f64 = 0.5;
/// Texture edge, texels.
const TEX: u32 = 128;
/// Metres per texture repeat on floor, walls and ceiling.
const TILE: f64 = 2.0;
/// Largest allowed difference between neighbouring texels (1/8 of 255).
const MAX_STEP: i32 = 31;
/// Height of the lamp lights and of the lamp panels.
const LAMP_Y: f64 = 2.8;
const PANEL_Y: f64 = 2.98;
const PANEL_SIZE: f64 = 0.4;
/// Ceiling lamps: one every `LAMP_SPACING` metres of centreline.
const LAMP_COUNT: usize = 36;
const LAMP_SPACING: f64 = 1.25;
/// Door frames at these centreline distances (between two lamps).
const FRAMES_AT: [f64; 4] = [7.5, 15.0, 25.0, 37.5];
const JAMB: f64 = 0.3;
const LINTEL: f64 = 0.4;
const FRAME_DEPTH: f64 = 0.4;

/// Material indices.
const MAT_FLOOR: usize = 0;
const MAT_WALL: usize = 1;
const MAT_CEILING: usize = 2;
const MAT_FRAME: usize = 3;
const MAT_LAMP: usize = 4;

/// The texture files, in glTF image order.
pub const TEXTURE_FILES: [&str; 6] = [
    "floor_diffuse.png",
    "floor_specular.png",
    "wall_diffuse.png",
    "wall_specular.png",
    "ceiling_diffuse.png",
    "ceiling_specular.png",
];

/// A planar rectangle `o + a eu + b ev`, a, b in [0, 1], front face towards
/// `eu x ev`; texture coordinates `((p.tex_u - off_u) / tile, (p.tex_v -
/// off_v) / tile)`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Rect {
    pub(crate) o: DVec3,
    pub(crate) eu: DVec3,
    pub(crate) ev: DVec3,
    pub(crate) tex_u: DVec3,
    pub(crate) tex_v: DVec3,
    pub(crate) off: [f64; 2],
    pub(crate) tile: f64,
}

impl Rect {
    /// A rectangle facing `normal` (eu and ev are swapped if needed).
    pub(crate) fn facing(o: DVec3, eu: DVec3, ev: DVec3, normal: DVec3) -> Self {
        let (eu, ev) = if eu.cross(ev).dot(normal) > 0.0 {
            (eu, ev)
        } else {
            (ev, eu)
        };
        Self {
            o,
            eu,
            ev,
            tex_u: eu.normalize(),
            tex_v: ev.normalize(),
            off: [o.dot(eu.normalize()), o.dot(ev.normalize())],
            tile: 1.0,
        }
    }

    /// World-aligned texture axes and repeat.
    pub(crate) fn textured(mut self, tex_u: DVec3, tex_v: DVec3, off: [f64; 2], tile: f64) -> Self {
        self.tex_u = tex_u;
        self.tex_v = tex_v;
        self.off = off;
        self.tile = tile;
        self
    }

    pub(crate) fn normal(&self) -> DVec3 {
        self.eu.cross(self.ev).normalize()
    }
}

/// One mesh of the corridor, as written to the file.
#[derive(Clone, Debug, Default)]
pub struct CorridorMesh {
    /// Mesh and node name.
    pub name: &'static str,
    /// Material index.
    pub material: usize,
    /// POSITION.
    pub positions: Vec<[f32; 3]>,
    /// NORMAL.
    pub normals: Vec<[f32; 3]>,
    /// TEXCOORD_0.
    pub uv0: Vec<[f32; 2]>,
    /// TEXCOORD_1 (lightmap).
    pub uv1: Vec<[f32; 2]>,
    /// Triangle list, counter-clockwise front faces.
    pub indices: Vec<u32>,
    /// The lightmap chart (index over the whole asset) of every vertex.
    pub chart: Vec<usize>,
}

/// A punctual light with the lighting model's parameters.
#[derive(Clone, Debug)]
pub struct CorridorLight {
    /// Light and node name.
    pub name: String,
    /// Position, metres.
    pub position: DVec3,
    /// Spot: unit travel direction, cutoff (degrees) and exponent.
    pub spot: Option<(DVec3, f64, f64)>,
    /// i_a.
    pub ambient: [f64; 3],
    /// i_d.
    pub diffuse: [f64; 3],
    /// i_s.
    pub specular: [f64; 3],
    /// kc, kl, kq.
    pub attenuation: [f64; 3],
    /// Range, metres.
    pub range: f64,
    /// "hard" or "smooth".
    pub range_window: &'static str,
    /// "static-baked", "static-mixed" or "dynamic".
    pub mobility: &'static str,
    /// "base" or a group name.
    pub layer: &'static str,
}

/// The whole asset before serialisation.
#[derive(Clone, Debug)]
pub struct Corridor {
    /// Floor, walls, ceiling, door frames, lamp panels.
    pub meshes: Vec<CorridorMesh>,
    /// Static lamps first, then dynamic lights.
    pub lights: Vec<CorridorLight>,
    /// Lightmap charts: texel rectangles `[x, y, w, h]` in the atlas.
    pub charts: Vec<[u32; 4]>,
    /// Lightmap texels per metre.
    pub texels_per_metre: f64,
}

/// Position (at floor height) and unit direction of the centreline at
/// distance `s` from the entrance.
fn centreline_at(s: f64) -> (DVec3, DVec3) {
    let mut left = s;
    for w in CENTRELINE.windows(2) {
        let (a, b) = (
            DVec3::new(w[0][0], 0.0, w[0][1]),
            DVec3::new(w[1][0], 0.0, w[1][1]),
        );
        let len = (b - a).length();
        let dir = (b - a) / len;
        if left <= len {
            return (a + dir * left, dir);
        }
        left -= len;
    }
    let n = CENTRELINE.len();
    let (a, b) = (CENTRELINE[n - 2], CENTRELINE[n - 1]);
    let dir = DVec3::new(b[0] - a[0], 0.0, b[1] - a[1]).normalize();
    (DVec3::new(b[0], 0.0, b[1]), dir)
}

/// Floor rectangles `[x0, x1, z0, z1]`: the three legs and the two corners.
fn floor_rects() -> [[f64; 4]; 5] {
    let h = WIDTH / 2.0;
    [
        [-h, h, -20.0 + h, 0.0],
        [-h, h, -20.0 - h, -20.0 + h],
        [h, 10.0 - h, -20.0 - h, -20.0 + h],
        [10.0 - h, 10.0 + h, -20.0 - h, -20.0 + h],
        [10.0 - h, 10.0 + h, -20.0 + h, -5.0],
    ]
}

/// The outline of the floor, (x, z), a closed polygon.
fn outline() -> [[f64; 2]; 8] {
    let h = WIDTH / 2.0;
    [
        [-h, 0.0],
        [-h, -20.0 - h],
        [10.0 + h, -20.0 - h],
        [10.0 + h, -5.0],
        [10.0 - h, -5.0],
        [10.0 - h, -20.0 + h],
        [h, -20.0 + h],
        [h, 0.0],
    ]
}

fn inside_floor(x: f64, z: f64) -> bool {
    floor_rects()
        .iter()
        .any(|r| x > r[0] && x < r[1] && z > r[2] && z < r[3])
}

fn floor_and_ceiling() -> (Vec<Rect>, Vec<Rect>) {
    let mut floor = Vec::new();
    let mut ceiling = Vec::new();
    for [x0, x1, z0, z1] in floor_rects() {
        let eu = DVec3::new(x1 - x0, 0.0, 0.0);
        let ev = DVec3::new(0.0, 0.0, z1 - z0);
        floor.push(
            Rect::facing(DVec3::new(x0, 0.0, z0), eu, ev, DVec3::Y).textured(
                DVec3::X,
                DVec3::Z,
                [0.0, 0.0],
                TILE,
            ),
        );
        ceiling.push(
            Rect::facing(DVec3::new(x0, HEIGHT, z0), eu, ev, DVec3::NEG_Y).textured(
                DVec3::X,
                DVec3::Z,
                [0.0, 0.0],
                TILE,
            ),
        );
    }
    (floor, ceiling)
}

fn walls() -> Vec<Rect> {
    let poly = outline();
    let mut walls = Vec::new();
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let along = DVec3::new(b[0] - a[0], 0.0, b[1] - a[1]);
        let mut normal = DVec3::new(-along.z, 0.0, along.x).normalize();
        let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        if !inside_floor(mid[0] + 0.01 * normal.x, mid[1] + 0.01 * normal.z) {
            normal = -normal;
        }
        let tex_u = DVec3::Y.cross(normal);
        walls.push(
            Rect::facing(
                DVec3::new(a[0], 0.0, a[1]),
                along,
                DVec3::new(0.0, HEIGHT, 0.0),
                normal,
            )
            .textured(tex_u, DVec3::NEG_Y, [0.0, -HEIGHT], TILE),
        );
    }
    walls
}

/// A door frame across the corridor at centreline distance `s`: two jambs
/// against the walls and a lintel under the ceiling, without the faces
/// hidden against walls, floor and ceiling.
fn door_frame(s: f64) -> Vec<Rect> {
    let (c, t) = centreline_at(s);
    let side = DVec3::new(-t.z, 0.0, t.x);
    let h = WIDTH / 2.0;
    let at = |u: f64, y: f64, w: f64| c + side * u + DVec3::Y * y + t * w;
    let open = HEIGHT - LINTEL;
    let (w0, w1) = (-FRAME_DEPTH / 2.0, FRAME_DEPTH / 2.0);
    let mut rects = Vec::new();
    // Front (facing -t) and back (facing +t) faces: jamb, lintel, jamb.
    for (w, normal) in [(w0, -t), (w1, t)] {
        for (u0, u1, y0, y1) in [
            (-h, -h + JAMB, 0.0, open),
            (-h, h, open, HEIGHT),
            (h - JAMB, h, 0.0, open),
        ] {
            let o = at(u0, y0, w);
            rects.push(Rect::facing(
                o,
                at(u1, y0, w) - o,
                at(u0, y1, w) - o,
                normal,
            ));
        }
    }
    // The jambs' inner faces and the lintel's underside.
    let depth = t * FRAME_DEPTH;
    let o = at(-h + JAMB, 0.0, w0);
    rects.push(Rect::facing(o, at(-h + JAMB, open, w0) - o, depth, side));
    let o = at(h - JAMB, 0.0, w0);
    rects.push(Rect::facing(o, at(h - JAMB, open, w0) - o, depth, -side));
    let o = at(-h + JAMB, open, w0);
    rects.push(Rect::facing(
        o,
        at(h - JAMB, open, w0) - o,
        depth,
        DVec3::NEG_Y,
    ));
    rects
}

fn lamp_positions() -> Vec<(f64, DVec3)> {
    (0..LAMP_COUNT)
        .map(|k| {
            let s = LAMP_SPACING * (k as f64 + 0.5);
            let (p, _) = centreline_at(s);
            (s, p)
        })
        .collect()
}

fn lamp_panels() -> Vec<Rect> {
    lamp_positions()
        .into_iter()
        .map(|(_, p)| {
            let half = PANEL_SIZE / 2.0;
            let o = DVec3::new(p.x - half, PANEL_Y, p.z - half);
            Rect::facing(
                o,
                DVec3::X * PANEL_SIZE,
                DVec3::Z * PANEL_SIZE,
                DVec3::NEG_Y,
            )
        })
        .map(|r| {
            let (tu, tv) = (r.tex_u, r.tex_v);
            let off = r.off;
            r.textured(tu, tv, off, PANEL_SIZE)
        })
        .collect()
}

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

fn lights() -> Vec<CorridorLight> {
    let mut lights = Vec::new();
    for (k, (s, p)) in lamp_positions().into_iter().enumerate() {
        // (layer, i_a, i_d, i_s): warm white in the first leg, cool in the
        // second, amber in the third.
        let (layer, ambient, diffuse, specular) = if s < 20.0 {
            (
                "base",
                [0.004, 0.004, 0.0035],
                [0.85, 0.8, 0.7],
                [0.6, 0.56, 0.49],
            )
        } else if s < 30.0 {
            (
                "hall_a",
                [0.0035, 0.004, 0.0045],
                [0.7, 0.78, 0.9],
                [0.49, 0.55, 0.63],
            )
        } else {
            (
                "hall_b",
                [0.0045, 0.0035, 0.0025],
                [0.9, 0.7, 0.45],
                [0.63, 0.49, 0.32],
            )
        };
        lights.push(CorridorLight {
            name: format!("lamp_{k:02}"),
            position: DVec3::new(p.x, LAMP_Y, p.z),
            spot: None,
            ambient,
            diffuse,
            specular,
            attenuation: [1.0, 0.35, 0.44],
            range: 6.0,
            range_window: "smooth",
            mobility: if k % 4 == 2 {
                "static-mixed"
            } else {
                "static-baked"
            },
            layer,
        });
    }

    lights.push(dynamic_light(
        "flashlight",
        DVec3::new(0.0, 1.5, -0.8),
        Some((DVec3::new(0.0, -0.12, -1.0).normalize(), 22.0, 10.0)),
        [1.0, 0.97, 0.9],
        [1.0, 0.045, 0.0075],
        21.0,
        "hard",
    ));
    lights.push(dynamic_light(
        "patrol_red",
        DVec3::new(0.0, 1.2, -20.0),
        None,
        [0.9, 0.12, 0.08],
        [1.0, 0.7, 1.8],
        4.0,
        "hard",
    ));
    lights.push(dynamic_light(
        "patrol_blue",
        DVec3::new(10.0, 1.2, -20.0),
        None,
        [0.1, 0.3, 0.95],
        [1.0, 0.7, 1.8],
        4.0,
        "hard",
    ));
    lights.push(dynamic_light(
        "end_spot",
        DVec3::new(10.0, 2.6, -5.4),
        Some((DVec3::new(0.0, -0.35, -1.0).normalize(), 30.0, 4.0)),
        [0.95, 0.9, 1.0],
        [1.0, 0.14, 0.07],
        16.0,
        "smooth",
    ));
    lights
}

/// A dynamic light: no ambient, `colour` for i_d and i_s, attenuation
/// `att` (kc, kl, kq), `range` metres with its `window`.
pub(crate) fn dynamic_light(
    name: &str,
    position: DVec3,
    spot: Option<(DVec3, f64, f64)>,
    colour: [f64; 3],
    att: [f64; 3],
    range: f64,
    window: &'static str,
) -> CorridorLight {
    CorridorLight {
        name: name.to_string(),
        position,
        spot,
        ambient: [0.0; 3],
        diffuse: colour,
        specular: colour,
        attenuation: att,
        range,
        range_window: window,
        mobility: "dynamic",
        layer: "base",
    }
}

/// Builds the corridor in memory.
pub fn build() -> Corridor {
    let (floor, ceiling) = floor_and_ceiling();
    let frames: Vec<Rect> = FRAMES_AT.iter().flat_map(|&s| door_frame(s)).collect();
    let parts: [(&'static str, usize, Vec<Rect>); 5] = [
        ("floor", MAT_FLOOR, floor),
        ("walls", MAT_WALL, walls()),
        ("ceiling", MAT_CEILING, ceiling),
        ("door_frames", MAT_FRAME, frames),
        ("lamp_panels", MAT_LAMP, lamp_panels()),
    ];
    assemble(parts, lights(), LIGHTMAP_SIZE)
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

// ---------------------------------------------------------------- textures

/// A texel generator: (x, y) -> RGB in 0..=255.
pub(crate) type Generator = fn(u32, u32) -> [f64; 3];

pub(crate) fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

pub(crate) fn mix(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t)
}

/// Deterministic lattice hash in [0, 1).
pub(crate) fn hash(x: i64, y: i64) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1) on a lattice of `cell` texels, periodic
/// over the texture (TEX must be a multiple of `cell`); `seed` picks one of
/// many independent fields.
fn noise(x: u32, y: u32, cell: u32, seed: i64) -> f64 {
    noise_in(TEX, x, y, cell, seed)
}

/// [`noise`] periodic over a `tex`-texel texture.
pub(crate) fn noise_in(tex: u32, x: u32, y: u32, cell: u32, seed: i64) -> f64 {
    let period = (tex / cell) as i64;
    let (gx, gy) = (
        (x as f64 + 0.5) / cell as f64,
        (y as f64 + 0.5) / cell as f64,
    );
    let (ix, iy) = (gx.floor() as i64, gy.floor() as i64);
    let (fx, fy) = (gx - ix as f64, gy - iy as f64);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let h = |i: i64, j: i64| hash(i.rem_euclid(period) + 1000 * seed, j.rem_euclid(period));
    let a = h(ix, iy) + (h(ix + 1, iy) - h(ix, iy)) * s(fx);
    let b = h(ix, iy + 1) + (h(ix + 1, iy + 1) - h(ix, iy + 1)) * s(fx);
    a + (b - a) * s(fy)
}

/// Distance (texels) from texel centre (x, y) to the nearest joint of a
/// grid of `w` x `h` blocks, odd rows offset by `shift`; and the block id.
fn joints(x: u32, y: u32, w: f64, h: f64, shift: f64) -> (f64, (i64, i64)) {
    joints_in(TEX, x, y, w, h, shift)
}

/// [`joints`] in a `tex`-texel texture.
pub(crate) fn joints_in(tex: u32, x: u32, y: u32, w: f64, h: f64, shift: f64) -> (f64, (i64, i64)) {
    let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
    let row = (fy / h).floor();
    let yr = fy - row * h;
    let sx = fx + shift * row.rem_euclid(2.0);
    let col = (sx / w).floor();
    let xr = sx - col * w;
    let d = yr.min(h - yr).min(xr.min(w - xr));
    (d, (col.rem_euclid(tex as f64 / w) as i64, row as i64))
}

/// Square floor tiles of 0.5 m (32 texels) with grout and a tone per tile.
fn floor_diffuse(x: u32, y: u32) -> [f64; 3] {
    let (d, (i, j)) = joints(x, y, 32.0, 32.0, 0.0);
    let tone = 16.0 * (hash(i, j + 40) - 0.5);
    let n = 18.0 * (noise(x, y, 8, 1) - 0.5) + 8.0 * (noise(x, y, 4, 2) - 0.5);
    let tile = [146.0 + tone + n, 140.0 + tone + n, 130.0 + 0.8 * tone + n];
    mix(tile, [84.0, 80.0, 76.0], 1.0 - smoothstep(0.5, 5.0, d))
}

/// Polished tiles, dull grout.
fn floor_specular(x: u32, y: u32) -> [f64; 3] {
    let (d, _) = joints(x, y, 32.0, 32.0, 0.0);
    let n = 24.0 * (noise(x, y, 16, 3) - 0.5);
    let v = 150.0 + n;
    mix([v, v, v], [45.0, 45.0, 45.0], 1.0 - smoothstep(0.5, 7.0, d))
}

/// Painted concrete blocks of 1 m x 0.5 m in running bond.
fn wall_diffuse(x: u32, y: u32) -> [f64; 3] {
    let (d, (i, j)) = joints(x, y, 64.0, 32.0, 32.0);
    let tone = 10.0 * (hash(i, j + 80) - 0.5);
    let n = 14.0 * (noise(x, y, 16, 4) - 0.5) + 6.0 * (noise(x, y, 2, 5) - 0.5);
    let block = [196.0 + tone + n, 186.0 + tone + n, 166.0 + tone + n];
    mix(block, [150.0, 142.0, 128.0], 1.0 - smoothstep(0.5, 4.0, d))
}

/// Satin paint, matte joints.
fn wall_specular(x: u32, y: u32) -> [f64; 3] {
    let (d, _) = joints(x, y, 64.0, 32.0, 32.0);
    let v = 80.0 + 20.0 * (noise(x, y, 8, 6) - 0.5);
    mix([v, v, v], [25.0, 25.0, 25.0], 1.0 - smoothstep(0.5, 4.0, d))
}

/// Acoustic ceiling panels of 1 m in a metal grid, speckled.
fn ceiling_diffuse(x: u32, y: u32) -> [f64; 3] {
    let (d, _) = joints(x, y, 64.0, 64.0, 0.0);
    let n = 8.0 * (noise(x, y, 2, 7) - 0.5) + 8.0 * (noise(x, y, 16, 8) - 0.5);
    let panel = [216.0 + n, 214.0 + n, 208.0 + n];
    mix(panel, [168.0, 170.0, 174.0], 1.0 - smoothstep(1.0, 5.0, d))
}

/// Matte panels, glossy grid.
fn ceiling_specular(x: u32, y: u32) -> [f64; 3] {
    let (d, _) = joints(x, y, 64.0, 64.0, 0.0);
    let v = 20.0 + 8.0 * (noise(x, y, 8, 9) - 0.5);
    mix([v, v, v], [90.0, 90.0, 92.0], 1.0 - smoothstep(1.0, 6.0, d))
}

const GENERATORS: [Generator; 6] = [
    floor_diffuse,
    floor_specular,
    wall_diffuse,
    wall_specular,
    ceiling_diffuse,
    ceiling_specular,
];

fn render(f: Generator, tex: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity((tex * tex * 3) as usize);
    for y in 0..tex {
        for x in 0..tex {
            for c in f(x, y) {
                out.push(c.round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    out
}

/// Largest difference between neighbouring texels (wrapping around) in any
/// channel.
fn largest_step(px: &[u8], tex: u32) -> i32 {
    let at = |x: u32, y: u32, c: u32| px[(((y % tex) * tex + (x % tex)) * 3 + c) as usize] as i32;
    let mut worst = 0;
    for y in 0..tex {
        for x in 0..tex {
            for c in 0..3 {
                let v = at(x, y, c);
                worst = worst
                    .max((v - at(x + 1, y, c)).abs())
                    .max((v - at(x, y + 1, c)).abs());
            }
        }
    }
    worst
}

fn png(name: &str, f: Generator) -> io::Result<Vec<u8>> {
    png_in(name, f, TEX, MAX_STEP)
}

/// A `tex`² PNG of `f`, refused if neighbouring texels differ by more than
/// `max_step` (a generator that aliases).
pub(crate) fn png_in(name: &str, f: Generator, tex: u32, max_step: i32) -> io::Result<Vec<u8>> {
    let px = render(f, tex);
    let step = largest_step(&px, tex);
    if step > max_step {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("{name}: neighbouring texels differ by {step} > {max_step}"),
        ));
    }
    let mut out = Vec::new();
    PngEncoder::new_with_quality(&mut out, CompressionType::Best, FilterType::Adaptive)
        .write_image(&px, tex, tex, image::ExtendedColorType::Rgb8)
        .map_err(io::Error::other)?;
    Ok(out)
}

// -------------------------------------------------------------------- glTF

/// The binary buffer with its buffer views and accessors.
#[derive(Default)]
pub(crate) struct Bin {
    bytes: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Bin {
    pub(crate) fn view(&mut self, data: &[u8], target: u32) -> usize {
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
        self.views.push(json!({
            "buffer": 0,
            "byteOffset": self.bytes.len(),
            "byteLength": data.len(),
            "target": target,
        }));
        self.bytes.extend_from_slice(data);
        self.views.len() - 1
    }

    /// A float VECn accessor (with min and max when `bounds`).
    pub(crate) fn floats<const N: usize>(&mut self, data: &[[f32; N]], bounds: bool) -> usize {
        let bytes: Vec<u8> = data
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let view = self.view(&bytes, 34962);
        let mut acc = json!({
            "bufferView": view,
            "componentType": 5126,
            "count": data.len(),
            "type": format!("VEC{N}"),
        });
        if bounds {
            let min: Vec<f64> = (0..N)
                .map(|k| data.iter().map(|v| v[k]).fold(f32::INFINITY, f32::min) as f64)
                .collect();
            let max: Vec<f64> = (0..N)
                .map(|k| data.iter().map(|v| v[k]).fold(f32::NEG_INFINITY, f32::max) as f64)
                .collect();
            acc["min"] = json!(min);
            acc["max"] = json!(max);
        }
        self.accessors.push(acc);
        self.accessors.len() - 1
    }

    /// An index accessor: u16 when every index fits (65535 is reserved).
    pub(crate) fn indices(&mut self, data: &[u32]) -> usize {
        let small = data.iter().all(|&i| i < 65535);
        let bytes: Vec<u8> = if small {
            data.iter()
                .flat_map(|&i| (i as u16).to_le_bytes())
                .collect()
        } else {
            data.iter().flat_map(|&i| i.to_le_bytes()).collect()
        };
        let view = self.view(&bytes, 34963);
        self.accessors.push(json!({
            "bufferView": view,
            "componentType": if small { 5123 } else { 5125 },
            "count": data.len(),
            "type": "SCALAR",
        }));
        self.accessors.len() - 1
    }
}

/// glTF's approximate roughness for a Phong shininess.
pub(crate) fn roughness(shininess: f64) -> f64 {
    (2.0 / (shininess + 2.0)).sqrt()
}

fn materials() -> Vec<Value> {
    let textured = |name: &str, diffuse_tex: usize, shininess: f64| {
        json!({
            "name": name,
            "pbrMetallicRoughness": {
                "baseColorTexture": { "index": diffuse_tex, "texCoord": 0 },
                "baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": roughness(shininess),
            },
            "extensions": {
                "KHR_materials_specular": {
                    "specularColorTexture": { "index": diffuse_tex + 1, "texCoord": 0 },
                    "specularColorFactor": [1.0, 1.0, 1.0],
                },
            },
            "extras": { "phong": {
                "ambient": [1.0, 1.0, 1.0],
                "diffuse": [1.0, 1.0, 1.0],
                "specular": [1.0, 1.0, 1.0],
                "shininess": shininess,
                "emission": [0.0, 0.0, 0.0],
            } },
        })
    };
    let frame = [0.24, 0.26, 0.3];
    let lamp = [1.0, 0.95, 0.85];
    vec![
        textured("floor", 0, 64.0),
        textured("wall", 2, 16.0),
        textured("ceiling", 4, 8.0),
        json!({
            "name": "door_frame",
            "pbrMetallicRoughness": {
                "baseColorFactor": [frame[0], frame[1], frame[2], 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": roughness(32.0),
            },
            "extras": { "phong": {
                "ambient": frame,
                "diffuse": frame,
                "specular": [0.6, 0.6, 0.6],
                "shininess": 32.0,
                "emission": [0.0, 0.0, 0.0],
            } },
        }),
        json!({
            "name": "lamp_panel",
            "pbrMetallicRoughness": {
                "baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0,
            },
            "emissiveFactor": lamp,
            "extras": { "phong": {
                "ambient": [0.0, 0.0, 0.0],
                "diffuse": [0.2, 0.2, 0.2],
                "specular": [0.0, 0.0, 0.0],
                "shininess": 1.0,
                "emission": lamp,
            } },
        }),
    ]
}

pub(crate) fn light_json(l: &CorridorLight) -> Value {
    let peak = l.diffuse.iter().copied().fold(0.0, f64::max);
    let mut phong = json!({
        "ambient": l.ambient,
        "diffuse": l.diffuse,
        "specular": l.specular,
        "kc": l.attenuation[0],
        "kl": l.attenuation[1],
        "kq": l.attenuation[2],
        "range": l.range,
        "range_window": l.range_window,
        "mobility": l.mobility,
    });
    // Layers belong to static lights only.
    if l.mobility != "dynamic" {
        phong["layer"] = json!(l.layer);
    }
    let mut light = json!({
        "name": l.name,
        "type": "point",
        "color": l.diffuse.map(|c| c / peak),
        "intensity": peak,
        "range": l.range,
    });
    if let Some((_, cutoff_deg, exponent)) = l.spot {
        phong["cutoff_deg"] = json!(cutoff_deg);
        phong["exponent"] = json!(exponent);
        let outer = cutoff_deg.to_radians();
        light["type"] = json!("spot");
        light["spot"] = json!({ "innerConeAngle": 0.75 * outer, "outerConeAngle": outer });
    }
    light["extras"] = json!({ "phong": phong });
    light
}

/// glTF meshes (one primitive each, every vertex attribute) and nodes: one
/// node per mesh, then one per light (spots rotated from -z to their
/// direction).
pub(crate) fn meshes_and_nodes(c: &Corridor, bin: &mut Bin) -> (Vec<Value>, Vec<Value>) {
    let mut meshes = Vec::new();
    let mut nodes = Vec::new();
    for m in &c.meshes {
        let position = bin.floats(&m.positions, true);
        let normal = bin.floats(&m.normals, false);
        let uv0 = bin.floats(&m.uv0, false);
        let uv1 = bin.floats(&m.uv1, false);
        let indices = bin.indices(&m.indices);
        meshes.push(json!({
            "name": m.name,
            "primitives": [{
                "attributes": {
                    "POSITION": position,
                    "NORMAL": normal,
                    "TEXCOORD_0": uv0,
                    "TEXCOORD_1": uv1,
                },
                "indices": indices,
                "material": m.material,
                "mode": 4,
            }],
        }));
        nodes.push(json!({ "name": m.name, "mesh": meshes.len() - 1 }));
    }
    for (i, l) in c.lights.iter().enumerate() {
        let p = l.position;
        let mut node = json!({
            "name": l.name,
            "translation": [p.x, p.y, p.z],
            "extensions": { "KHR_lights_punctual": { "light": i } },
        });
        if let Some((dir, _, _)) = l.spot {
            let q = DQuat::from_rotation_arc(DVec3::NEG_Z, dir);
            // `+ 0.0` turns -0.0 into 0.0.
            node["rotation"] = json!([q.x + 0.0, q.y + 0.0, q.z + 0.0, q.w + 0.0]);
        }
        nodes.push(node);
    }
    (meshes, nodes)
}

/// What differs between the generated documents: the generator's name,
/// the scene's, the lightmap atlas, the texture files and their samplers,
/// the materials, the entrance camera's position and the buffer's file.
pub(crate) struct DocumentParts<'a> {
    pub(crate) generator: &'a str,
    pub(crate) scene: &'a str,
    pub(crate) lightmap_size: u32,
    /// PNG files in image order, each with its sampler index.
    pub(crate) textures: Vec<(&'a str, usize)>,
    pub(crate) samplers: Vec<Value>,
    pub(crate) materials: Vec<Value>,
    pub(crate) camera: [f64; 3],
    pub(crate) buffer: &'a str,
}

/// The trilinear, repeating sampler.
pub(crate) fn trilinear() -> Value {
    json!({ "magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497 })
}

/// The glTF document of `c` and its binary buffer.
pub(crate) fn document_of(c: &Corridor, parts: DocumentParts) -> (Value, Vec<u8>) {
    let mut bin = Bin::default();
    let (meshes, mut nodes) = meshes_and_nodes(c, &mut bin);
    nodes.push(json!({
        "name": "entrance_camera",
        "camera": 0,
        "translation": parts.camera,
    }));
    let images: Vec<Value> = parts
        .textures
        .iter()
        .map(|(f, _)| json!({ "uri": f, "mimeType": "image/png" }))
        .collect();
    let textures: Vec<Value> = parts
        .textures
        .iter()
        .enumerate()
        .map(|(i, (_, sampler))| json!({ "sampler": sampler, "source": i }))
        .collect();
    let doc = json!({
        "asset": { "version": "2.0", "generator": parts.generator },
        "extensionsUsed": ["KHR_lights_punctual", "KHR_materials_specular"],
        "extensions": { "KHR_lights_punctual": {
            "lights": c.lights.iter().map(light_json).collect::<Vec<_>>(),
        } },
        "scene": 0,
        "scenes": [{
            "name": parts.scene,
            "nodes": (0..nodes.len()).collect::<Vec<_>>(),
            "extras": { "phong": {
                "lightmap_size": parts.lightmap_size,
                "lightmap_texcoord": 1,
            } },
        }],
        "nodes": nodes,
        "meshes": meshes,
        "materials": parts.materials,
        "textures": textures,
        "images": images,
        "samplers": parts.samplers,
        "cameras": [{
            "name": "entrance",
            "type": "perspective",
            "perspective": { "yfov": std::f64::consts::FRAC_PI_3, "znear": 0.05, "zfar": 200.0 },
        }],
        "accessors": bin.accessors,
        "bufferViews": bin.views,
        "buffers": [{ "uri": parts.buffer, "byteLength": bin.bytes.len() }],
    });
    (doc, bin.bytes)
}

/// The corridor's glTF document and its binary buffer.
fn document(c: &Corridor) -> (Value, Vec<u8>) {
    document_of(
        c,
        DocumentParts {
            generator: "phong_corridor gen_corridor (tools/corridor/src/lib.rs)",
            scene: "corridor",
            lightmap_size: LIGHTMAP_SIZE,
            textures: TEXTURE_FILES.iter().map(|f| (*f, 0)).collect(),
            samplers: vec![trilinear()],
            materials: materials(),
            camera: [0.0, 1.7, -0.6],
            buffer: "corridor.bin",
        },
    )
}

/// Writes `v` as JSON with sorted keys, two-space indentation, and arrays
/// of scalars on one line: the same bytes whatever map type serde_json uses.
pub(crate) fn write_json(v: &Value, indent: usize, out: &mut String) {
    let pad = |n: usize| " ".repeat(n);
    match v {
        Value::Object(map) if !map.is_empty() => {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort();
            out.push_str("{\n");
            for (i, k) in keys.iter().enumerate() {
                out.push_str(&pad(indent + 2));
                out.push_str(&Value::String((*k).clone()).to_string());
                out.push_str(": ");
                write_json(&map[k.as_str()], indent + 2, out);
                out.push_str(if i + 1 < keys.len() { ",\n" } else { "\n" });
            }
            out.push_str(&pad(indent));
            out.push('}');
        }
        Value::Array(items) if items.iter().any(|x| x.is_object() || x.is_array()) => {
            out.push_str("[\n");
            for (i, x) in items.iter().enumerate() {
                out.push_str(&pad(indent + 2));
                write_json(x, indent + 2, out);
                out.push_str(if i + 1 < items.len() { ",\n" } else { "\n" });
            }
            out.push_str(&pad(indent));
            out.push(']');
        }
        Value::Array(items) => {
            let parts: Vec<String> = items.iter().map(Value::to_string).collect();
            out.push('[');
            out.push_str(&parts.join(", "));
            out.push(']');
        }
        scalar => out.push_str(&scalar.to_string()),
    }
}

/// Every output file's name and bytes.
pub fn files() -> io::Result<Vec<(String, Vec<u8>)>> {
    let corridor = build();
    let (doc, bin) = document(&corridor);
    let mut text = String::new();
    write_json(&doc, 0, &mut text);
    text.push('\n');
    let mut files = vec![
        ("corridor.gltf".to_string(), text.into_bytes()),
        ("corridor.bin".to_string(), bin),
    ];
    for (name, f) in TEXTURE_FILES.iter().zip(GENERATORS) {
        files.push((name.to_string(), png(name, f)?));
    }
    Ok(files)
}

/// Writes `corridor.gltf`, `corridor.bin` and the PNG textures into
/// `out_dir` (created if missing).
pub fn generate(out_dir: &Path) -> io::Result<()> {
    std::fs::create_dir_all(out_dir)?;
    for (name, bytes) in files()? {
        std::fs::write(out_dir.join(name), bytes)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn read_dir_sorted(dir: &Path) -> Vec<(String, Vec<u8>)> {
        let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("read {}: {e}", dir.display()))
            .map(|e| {
                let e = e.unwrap();
                let name = e.file_name().to_string_lossy().into_owned();
                (name, std::fs::read(e.path()).unwrap())
            })
            .collect();
        out.sort();
        out
    }

    /// Two generations into temporary folders are byte-identical, equal
    /// the committed files in `assets/{asset}/`, and total under `limit`
    /// bytes.
    pub(crate) fn check_generation(
        asset: &str,
        generate: fn(&Path) -> io::Result<()>,
        files: usize,
        limit: usize,
    ) {
        let base = std::env::temp_dir().join(format!("phong_{asset}_{}", std::process::id()));
        let (a, b) = (base.join("a"), base.join("b"));
        generate(&a).unwrap();
        generate(&b).unwrap();
        let (fa, fb) = (read_dir_sorted(&a), read_dir_sorted(&b));
        std::fs::remove_dir_all(&base).ok();
        assert_eq!(fa.len(), files);
        for ((na, ba), (nb, bb)) in fa.iter().zip(&fb) {
            assert_eq!(na, nb);
            assert!(ba == bb, "{na} differs between two generations");
        }
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../assets")
            .join(asset);
        let committed = read_dir_sorted(&dir);
        let names = |f: &[(String, Vec<u8>)]| f.iter().map(|x| x.0.clone()).collect::<Vec<_>>();
        assert_eq!(names(&committed), names(&fa), "files in assets/{asset}/");
        for ((name, fresh), (_, old)) in fa.iter().zip(&committed) {
            assert!(
                fresh == old,
                "assets/{asset}/{name} is stale: run `cargo run -p phong_corridor --example gen_{asset}`"
            );
        }
        let total: usize = fa.iter().map(|f| f.1.len()).sum();
        assert!(total < limit, "{asset} asset is {total} bytes");
    }

    #[test]
    fn corridor_generation_is_byte_identical_and_matches_committed_assets() {
        check_generation("corridor", generate, 2 + TEXTURE_FILES.len(), 1 << 20);
    }

    #[test]
    fn corridor_lightmap_charts_are_inside_and_apart() {
        check_charts(&build(), LIGHTMAP_SIZE);
    }

    /// Every triangle inside one chart, every chart inside an `atlas`²
    /// atlas with its margin and 2 texels from every other chart.
    pub(crate) fn check_charts(c: &Corridor, atlas: u32) {
        let size = atlas as f32;
        // Texel bounding box of every chart, from the emitted UV1s.
        let mut boxes = vec![
            [
                f32::INFINITY,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::NEG_INFINITY
            ];
            c.charts.len()
        ];
        for m in &c.meshes {
            for tri in m.indices.chunks(3) {
                let charts: Vec<usize> = tri.iter().map(|&i| m.chart[i as usize]).collect();
                assert!(
                    charts.iter().all(|&ch| ch == charts[0]),
                    "triangle spans charts"
                );
                for &i in tri {
                    let [u, v] = m.uv1[i as usize];
                    assert!(
                        (0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v),
                        "{}: uv1 {u} {v}",
                        m.name
                    );
                    let b = &mut boxes[m.chart[i as usize]];
                    *b = [
                        b[0].min(u * size),
                        b[1].min(v * size),
                        b[2].max(u * size),
                        b[3].max(v * size),
                    ];
                }
            }
        }
        for (i, a) in boxes.iter().enumerate() {
            assert!(a[0] >= 2.0 && a[1] >= 2.0 && a[2] <= size - 2.0 && a[3] <= size - 2.0);
            for b in &boxes[i + 1..] {
                let gap = (b[0] - a[2])
                    .max(a[0] - b[2])
                    .max(b[1] - a[3])
                    .max(a[1] - b[3]);
                assert!(gap >= 2.0, "charts {a:?} and {b:?} are {gap} texels apart");
            }
        }
        // One texel density: a chart's texel area follows its world area.
        assert!(c.texels_per_metre > 10.0, "density {}", c.texels_per_metre);
    }

    #[test]
    fn corridor_geometry_is_consistent() {
        let c = build();
        check_geometry(&c, HEIGHT);
        // Floor area: 45 m of centreline, 2.5 m wide, less the two corners' overlap.
        let floor: f64 = floor_rects()
            .iter()
            .map(|r| (r[1] - r[0]) * (r[3] - r[2]))
            .sum();
        assert_eq!(floor, 112.5);
    }

    /// No degenerate triangle, every winding counter-clockwise about its
    /// normal, every vertex between the floor and `height`.
    pub(crate) fn check_geometry(c: &Corridor, height: f64) {
        for m in &c.meshes {
            for tri in m.indices.chunks(3) {
                let p = [tri[0], tri[1], tri[2]]
                    .map(|i| DVec3::from(m.positions[i as usize].map(f64::from)));
                let face = (p[1] - p[0]).cross(p[2] - p[0]);
                assert!(face.length() > 1e-6, "{}: degenerate triangle", m.name);
                let n = DVec3::from(m.normals[tri[0] as usize].map(f64::from));
                assert!(
                    (face.normalize().dot(n) - 1.0).abs() < 1e-6,
                    "{}: winding",
                    m.name
                );
            }
            for p in &m.positions {
                assert!(p[1] >= 0.0 && p[1] <= height as f32);
            }
        }
    }

    #[test]
    fn corridor_lights_follow_the_brief() {
        let c = build();
        let statics: Vec<_> = c
            .lights
            .iter()
            .filter(|l| l.mobility != "dynamic")
            .collect();
        assert!(statics.len() >= 32);
        assert!(c.lights.len() - statics.len() >= 3);
        for group in ["hall_a", "hall_b"] {
            assert!(c.lights.iter().any(|l| l.layer == group));
        }
        check_mixed_overlap(&c);
        // The document parses, with every light and the camera.
        let files = files().unwrap();
        check_document(&files[0].1, &c);
    }

    /// No vertex is inside more than 4 Mixed lights' ranges (the engine's
    /// per-texel Mixed channels).
    pub(crate) fn check_mixed_overlap(c: &Corridor) {
        let mixed: Vec<_> = c
            .lights
            .iter()
            .filter(|l| l.mobility == "static-mixed")
            .collect();
        for m in &c.meshes {
            for p in &m.positions {
                let p = DVec3::from(p.map(f64::from));
                let n = mixed
                    .iter()
                    .filter(|l| (l.position - p).length() < l.range)
                    .count();
                assert!(n <= 4, "{n} mixed lights overlap at {p}");
            }
        }
    }

    /// The glTF parses with every light, the camera, and one mesh per
    /// generated mesh, each with all four attributes.
    pub(crate) fn check_document(gltf: &[u8], c: &Corridor) {
        let doc = ::gltf::Gltf::from_slice(gltf).unwrap();
        assert_eq!(doc.lights().unwrap().count(), c.lights.len());
        assert_eq!(doc.cameras().count(), 1);
        assert_eq!(doc.meshes().count(), c.meshes.len());
        for mesh in doc.meshes() {
            for prim in mesh.primitives() {
                for sem in [
                    ::gltf::Semantic::Positions,
                    ::gltf::Semantic::Normals,
                    ::gltf::Semantic::TexCoords(0),
                    ::gltf::Semantic::TexCoords(1),
                ] {
                    assert!(prim.get(&sem).is_some());
                }
            }
        }
    }
}
