//! The corridor's geometry: its planar rectangles (floor and ceiling over
//! the U-shaped plan, the walls along its outline, the door frames, the
//! lamp panels) and where along the centreline the lamps hang.
//!
//! Data comes from the plan's constants in the crate root
//! ([`CENTRELINE`](crate::CENTRELINE), [`WIDTH`](crate::WIDTH),
//! [`HEIGHT`](crate::HEIGHT), the lamp and frame spacing); the rectangles
//! go to [`crate::build`], which tessellates and packs them (`uv`), and the
//! lamp positions to the lights (`lights`).

use glam::DVec3;

use crate::{
    CENTRELINE, FRAME_DEPTH, HEIGHT, JAMB, LAMP_COUNT, LAMP_SPACING, LINTEL, PANEL_SIZE, PANEL_Y,
    TILE, WIDTH,
};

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
pub(super) fn floor_rects() -> [[f64; 4]; 5] {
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

pub(super) fn floor_and_ceiling() -> (Vec<Rect>, Vec<Rect>) {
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

pub(super) fn walls() -> Vec<Rect> {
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
pub(super) fn door_frame(s: f64) -> Vec<Rect> {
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

pub(super) fn lamp_positions() -> Vec<(f64, DVec3)> {
    (0..LAMP_COUNT)
        .map(|k| {
            let s = LAMP_SPACING * (k as f64 + 0.5);
            let (p, _) = centreline_at(s);
            (s, p)
        })
        .collect()
}

pub(super) fn lamp_panels() -> Vec<Rect> {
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
