//! The demo level: a deterministic generator for `assets/level/` (glTF 2.0
//! JSON, one binary buffer, PNG textures), the walkable level of the
//! corridor demo (`phong_game`). The benchmark corridor ([`crate::build`])
//! stays as it is; this is the level built beside it.
//!
//! ```text
//! cargo run -p phong_corridor --example gen_level [-- OUT_DIR]
//! ```
//!
//! The plan is painted on a grid of [`GRID`]-metre cells, each either solid
//! or open with its own floor and ceiling height: a U of 3 m halls (31.5 m
//! north from the entrance, 15 m east, 25.5 m back south), a lounge off the
//! first hall behind a doorway and a glass window, a court between the legs
//! with six pillars, a doorway from each hall and a window onto the last,
//! a store room off the cross hall, and three alcoves along the last hall.
//! Floors and ceilings are the open cells merged into rectangles; walls are
//! the faces between an open cell and a solid or differently-sized
//! neighbour, merged along their line. So a doorway is an open cell with a
//! lower ceiling (its lintel is the wall strip above it, its jambs the faces
//! to the solid cells beside it) and a window one with a raised floor (the
//! sill) and a lower ceiling, with a glass pane inside.
//!
//! Materials: a two-tone tiled floor with a specular map (polished tiles,
//! matte grout), painted walls (a glossy dado under satin paint), ceiling
//! panels, brushed-metal trim of high shininess (skirting, door and window
//! frames, sills), alpha-blended double-sided glass, emissive lamp fittings
//! and emissive arrow signs. Every map is [`TEX`]² (the sign's 256²): the
//! engine builds the mip chains.
//!
//! Lights (`KHR_lights_punctual`): 38 static lamps, down-pointing
//! spots 4 m apart in the halls and in grids in the rooms, so that pools of
//! light and the dark between them show; the court's lamps are the `court`
//! layer (a bank the player switches), one hall lamp the `flicker` layer;
//! one lamp in three is Mixed (live specular highlights), never more than
//! four reaching one point. Dynamic: the flashlight and a patrol light in
//! the court, far enough from every wall that its missing shadows do not
//! show through one.
//!
//! Output is a pure function of this code (see the crate docs); a test
//! checks two runs give identical bytes and that the committed files equal
//! a fresh generation.

use std::io;
use std::path::Path;

use glam::DVec3;
use serde_json::{Value, json};

use crate::{
    Corridor, CorridorLight, DocumentParts, Generator, Rect, assemble, document_of, dynamic_light,
    hash, joints_in, mix, noise_in, png_in, roughness, smoothstep, trilinear, write_json,
};

/// Edge of a plan cell, metres.
pub const GRID: f64 = 0.5;
/// Ceiling height of the halls and rooms, metres.
pub const HEIGHT: f64 = 3.0;
/// Edge of the lightmap atlas the TEXCOORD_1 layout is packed for, texels.
pub const LIGHTMAP_SIZE: u32 = 1024;
/// Edge of the floor, wall and ceiling maps, texels.
pub const TEX: u32 = 512;
/// Edge of the sign's emission map, texels.
const SIGN_TEX: u32 = 256;
/// The walk through the level (x, z, metres), entrance first: up the first
/// hall, into the lounge towards its plinth and round it, up to the court and across
/// it between the pillars, up the last hall, back west along the cross hall
/// past the store room's door, and down the first hall to the court's
/// door (a loop: no about-turn faces a wall). Every leg is a straight line
/// through open floor at least 0.45 m from any wall or pillar.
pub const WALK: [[f64; 2]; 16] = [
    [0.0, -1.5],
    [0.0, -9.75],
    [-3.0, -9.75],
    [-4.0, -12.0],
    [-7.0, -12.0],
    [-7.5, -7.0],
    [-4.0, -7.0],
    [-3.0, -9.75],
    [0.0, -9.75],
    [0.0, -21.25],
    [3.0, -21.25],
    [3.0, -19.25],
    [15.0, -19.25],
    [15.0, -31.5],
    [0.0, -31.5],
    [0.0, -23.5],
];

/// Where the level's scene (`assets/scenes/level.ron`) stands its plinth
/// (x, z): a lamp hangs over it, the walk passes it.
pub const PLINTH: [f64; 2] = [-5.5, -9.5];

/// Plan origin (west, north corner) and size in cells.
const X0: f64 = -10.0;
const Z0: f64 = -40.0;
const NX: usize = 64;
const NZ: usize = 84;
/// Height of the doorways and of the window heads.
const DOOR_Y: f64 = 2.4;
/// Window sill height.
const SILL_Y: f64 = 1.0;
/// Alcove ceiling.
const ALCOVE_Y: f64 = 2.6;
/// Skirting height.
const SKIRTING: f64 = 0.12;
/// Lamp light and panel heights.
const LAMP_Y: f64 = 2.9;
const PANEL_Y: f64 = 2.98;
const PANEL_SIZE: f64 = 0.4;
/// Metres per repeat of the floor and ceiling maps, and of the wall map
/// (once per wall height vertically).
const FLOOR_TILE: f64 = 2.0;
const WALL_TILE: f64 = 3.0;

const MAT_FLOOR: usize = 0;
const MAT_WALL: usize = 1;
const MAT_CEILING: usize = 2;
const MAT_TRIM: usize = 3;
const MAT_LAMP: usize = 4;
const MAT_SIGN: usize = 5;
const MAT_GLASS: usize = 6;

/// The meshes of lamp fittings that belong to a switchable or flickering
/// layer: (mesh, layer). Every other fitting is in the mesh `lamp_panels`.
pub const FITTINGS: [(&str, &str); 2] = [
    ("court_lamp_panels", "court"),
    ("flicker_lamp_panel", "flicker"),
];

/// The texture files, in glTF image order.
pub const TEXTURE_FILES: [&str; 7] = [
    "floor_diffuse.png",
    "floor_specular.png",
    "wall_diffuse.png",
    "wall_specular.png",
    "ceiling_diffuse.png",
    "ceiling_specular.png",
    "sign_emission.png",
];

/// What an open cell is: room space, a doorway or a window.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Space,
    Door,
    Window,
}

/// An open cell: floor and ceiling heights.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Cell {
    floor: f64,
    ceiling: f64,
    kind: Kind,
}

/// The plan: `NX` x `NZ` cells, None where solid.
struct Plan {
    cells: Vec<Option<Cell>>,
}

/// Cell index of a coordinate on the grid (exact: every plan coordinate is
/// a multiple of [`GRID`]).
fn cell_x(x: f64) -> usize {
    ((x - X0) / GRID) as usize
}
fn cell_z(z: f64) -> usize {
    ((z - Z0) / GRID) as usize
}

impl Plan {
    fn get(&self, i: i64, j: i64) -> Option<Cell> {
        if i < 0 || j < 0 || i >= NX as i64 || j >= NZ as i64 {
            return None;
        }
        self.cells[j as usize * NX + i as usize]
    }

    /// Fills the rectangle `[x0, x1] x [z0, z1]` (metres) with `cell`
    /// (None carves solid).
    fn paint(&mut self, [x0, x1, z0, z1]: [f64; 4], cell: Option<Cell>) {
        for j in cell_z(z0)..cell_z(z1) {
            for i in cell_x(x0)..cell_x(x1) {
                self.cells[j * NX + i] = cell;
            }
        }
    }
}

const fn open(floor: f64, ceiling: f64, kind: Kind) -> Option<Cell> {
    Some(Cell {
        floor,
        ceiling,
        kind,
    })
}
const SPACE: Option<Cell> = open(0.0, HEIGHT, Kind::Space);
const DOOR: Option<Cell> = open(0.0, DOOR_Y, Kind::Door);
const WINDOW: Option<Cell> = open(SILL_Y, DOOR_Y, Kind::Window);
const ALCOVE: Option<Cell> = open(0.0, ALCOVE_Y, Kind::Space);

/// The six pillars of the court, `[x0, x1, z0, z1]`.
const PILLARS: [[f64; 4]; 6] = [
    [4.5, 5.0, -26.0, -25.5],
    [10.0, 10.5, -26.0, -25.5],
    [4.5, 5.0, -21.5, -21.0],
    [10.0, 10.5, -21.5, -21.0],
    [4.5, 5.0, -17.0, -16.5],
    [10.0, 10.5, -17.0, -16.5],
];

/// Windows: the open cells and the glass pane's line (x or z) in them.
const WINDOWS: [([f64; 4], bool); 2] = [
    // Lounge onto the first hall (a pane along z at x = -1.75).
    ([-2.0, -1.5, -7.5, -5.0], true),
    // Court onto the last hall (along z at x = 13.25).
    ([13.0, 13.5, -26.0, -23.0], true),
];

fn plan() -> Plan {
    let mut p = Plan {
        cells: vec![None; NX * NZ],
    };
    // Halls: first (north), cross (east), last (south).
    p.paint([-1.5, 1.5, -30.0, 0.0], SPACE);
    p.paint([-1.5, 16.5, -33.0, -30.0], SPACE);
    p.paint([13.5, 16.5, -30.0, -6.0], SPACE);
    // Lounge west of the first hall, doorway and window.
    p.paint([-9.0, -2.0, -14.0, -4.5], SPACE);
    p.paint([-2.0, -1.5, -10.5, -9.0], DOOR);
    // Court between the legs, a doorway from each hall.
    p.paint([2.0, 13.0, -28.0, -14.0], SPACE);
    p.paint([1.5, 2.0, -22.0, -20.5], DOOR);
    p.paint([13.0, 13.5, -20.0, -18.5], DOOR);
    for r in PILLARS {
        p.paint(r, None);
    }
    // Store room north of the cross hall.
    p.paint([3.0, 12.5, -39.0, -33.5], SPACE);
    p.paint([7.0, 8.5, -33.5, -33.0], DOOR);
    // Alcoves along the last hall's east wall.
    for z in [-12.0, -18.0, -26.0] {
        p.paint([16.5, 17.5, z, z + 2.0], ALCOVE);
    }
    for (r, _) in WINDOWS {
        p.paint(r, WINDOW);
    }
    p
}

/// Floor and ceiling rectangles of the plan: open cells with the same
/// height and material merged greedily into rectangles (row runs extended
/// over the following rows).
fn horizontal(p: &Plan, up: bool) -> Vec<(usize, Rect)> {
    let key = |c: Cell| -> (u64, usize) {
        if up {
            let m = if c.kind == Kind::Window {
                MAT_TRIM
            } else {
                MAT_FLOOR
            };
            (c.floor.to_bits(), m)
        } else {
            let m = if c.kind == Kind::Space {
                MAT_CEILING
            } else {
                MAT_TRIM
            };
            (c.ceiling.to_bits(), m)
        }
    };
    let mut done = vec![false; NX * NZ];
    let mut out = Vec::new();
    for j in 0..NZ {
        for i in 0..NX {
            let Some(c) = p.cells[j * NX + i] else {
                continue;
            };
            if done[j * NX + i] {
                continue;
            }
            let k = key(c);
            let same = |i: usize, j: usize, done: &[bool]| {
                !done[j * NX + i] && p.cells[j * NX + i].is_some_and(|c| key(c) == k)
            };
            let mut i1 = i + 1;
            while i1 < NX && same(i1, j, &done) {
                i1 += 1;
            }
            let mut j1 = j + 1;
            while j1 < NZ && (i..i1).all(|x| same(x, j1, &done)) {
                j1 += 1;
            }
            for jj in j..j1 {
                for ii in i..i1 {
                    done[jj * NX + ii] = true;
                }
            }
            let y = f64::from_bits(k.0);
            let o = DVec3::new(X0 + i as f64 * GRID, y, Z0 + j as f64 * GRID);
            let eu = DVec3::X * ((i1 - i) as f64 * GRID);
            let ev = DVec3::Z * ((j1 - j) as f64 * GRID);
            let normal = if up { DVec3::Y } else { DVec3::NEG_Y };
            let r = Rect::facing(o, eu, ev, normal).textured(
                DVec3::X,
                DVec3::Z,
                [0.0, 0.0],
                FLOOR_TILE,
            );
            out.push((k.1, r));
        }
    }
    out
}

/// One wall strip on a cell edge, before merging: the edge's line, its
/// position along the line (cells), facing, height range and material.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Strip {
    /// Edge along x (a z = const line) or along z.
    along_x: bool,
    /// The line's coordinate, in cell edges.
    line: usize,
    /// Start along the line, in cells.
    at: usize,
    /// Faces +axis (towards growing z for an along-x edge, x otherwise).
    positive: bool,
    y0: f64,
    y1: f64,
    material: usize,
}

/// The vertical faces of an open cell towards one neighbour: the whole
/// height against solid, the part the neighbour's floor rises above or its
/// ceiling drops below otherwise, with skirting at the floor.
fn strips_towards(a: Cell, b: Option<Cell>, mut push: impl FnMut(f64, f64, usize)) {
    let jamb = a.kind != Kind::Space;
    let mut wall = |y0: f64, y1: f64, trim: bool| {
        if y1 <= y0 {
            return;
        }
        if trim {
            push(y0, y1, MAT_TRIM);
        } else if y0 == 0.0 {
            push(0.0, SKIRTING, MAT_TRIM);
            push(SKIRTING, y1, MAT_WALL);
        } else {
            push(y0, y1, MAT_WALL);
        }
    };
    match b {
        None => wall(a.floor, a.ceiling, jamb),
        Some(b) => {
            wall(a.floor, b.floor.min(a.ceiling), false);
            // The lintel over a doorway or window is part of its frame.
            wall(b.ceiling.max(a.floor), a.ceiling, b.kind != Kind::Space);
        }
    }
}

/// Every wall rectangle of the plan with its material: strips merged along
/// their line where they continue with the same heights and material.
fn walls(p: &Plan) -> Vec<(usize, Rect)> {
    let mut strips = Vec::new();
    for j in 0..NZ as i64 {
        for i in 0..NX as i64 {
            let Some(a) = p.get(i, j) else { continue };
            // (neighbour offset, along_x, line, at, positive): the strip on
            // the edge towards the neighbour faces back into this cell.
            for (di, dj) in [(0i64, -1i64), (0, 1), (-1, 0), (1, 0)] {
                let b = p.get(i + di, j + dj);
                if b == Some(a) {
                    continue;
                }
                let (along_x, line, at, positive) = if dj != 0 {
                    (true, (j + dj.max(0)) as usize, i as usize, dj < 0)
                } else {
                    (false, (i + di.max(0)) as usize, j as usize, di < 0)
                };
                strips_towards(a, b, |y0, y1, material| {
                    strips.push(Strip {
                        along_x,
                        line,
                        at,
                        positive,
                        y0,
                        y1,
                        material,
                    })
                });
            }
        }
    }
    // Merge runs: sort by line, then position, and join neighbours.
    strips.sort_by(|a, b| {
        (a.along_x, a.line, a.positive, a.material)
            .cmp(&(b.along_x, b.line, b.positive, b.material))
            .then(a.y0.total_cmp(&b.y0))
            .then(a.y1.total_cmp(&b.y1))
            .then(a.at.cmp(&b.at))
    });
    let mut out = Vec::new();
    let mut k = 0;
    while k < strips.len() {
        let s = strips[k];
        let mut end = s.at + 1;
        let mut n = k + 1;
        while n < strips.len() {
            let t = strips[n];
            let same = (t.along_x, t.line, t.positive, t.material, t.y0, t.y1)
                == (s.along_x, s.line, s.positive, s.material, s.y0, s.y1);
            if !same || t.at != end {
                break;
            }
            end += 1;
            n += 1;
        }
        k = n;
        let len = (end - s.at) as f64 * GRID;
        let (o, along, normal) = if s.along_x {
            let z = Z0 + s.line as f64 * GRID;
            let x = X0 + s.at as f64 * GRID;
            let n = if s.positive { DVec3::Z } else { DVec3::NEG_Z };
            (DVec3::new(x, s.y0, z), DVec3::X * len, n)
        } else {
            let x = X0 + s.line as f64 * GRID;
            let z = Z0 + s.at as f64 * GRID;
            let n = if s.positive { DVec3::X } else { DVec3::NEG_X };
            (DVec3::new(x, s.y0, z), DVec3::Z * len, n)
        };
        let tex_u = DVec3::Y.cross(normal);
        let r = Rect::facing(o, along, DVec3::Y * (s.y1 - s.y0), normal).textured(
            tex_u,
            DVec3::NEG_Y,
            [0.0, -HEIGHT],
            WALL_TILE,
        );
        out.push((s.material, r));
    }
    out
}

/// A static lamp: position, layer, Mixed, and colour (i_d; i_s is 1.5 of
/// it, i_a 0.0004 of it: ambient is summed over every light unattenuated,
/// so 38 lamps give the level an ambient of about 0.02).
struct Lamp {
    at: [f64; 2],
    y: f64,
    layer: &'static str,
    mixed: bool,
    colour: [f64; 3],
}

/// The halls' centreline (x, z), entrance first.
const CENTRELINE: [[f64; 2]; 4] = [[0.0, 0.0], [0.0, -31.5], [15.0, -31.5], [15.0, -6.0]];

/// The level's static lamps: the halls' first, then the rooms' and the
/// alcoves'.
fn lamps() -> Vec<Lamp> {
    let mut out = Vec::new();
    hall_lamps(&mut out);
    room_lamps(&mut out);
    out
}

/// Lamp colours (i_d).
const WARM: [f64; 3] = [1.9, 1.7, 1.4];
const COOL: [f64; 3] = [1.45, 1.6, 1.9];
const AMBER: [f64; 3] = [1.95, 1.4, 0.8];

/// The point `s` metres along the [`CENTRELINE`] (x, z), or `None` past
/// its end.
fn along_centreline(s: f64) -> Option<[f64; 2]> {
    let mut left = s;
    let mut at = None;
    for w in CENTRELINE.windows(2) {
        let len = (w[1][0] - w[0][0]).abs() + (w[1][1] - w[0][1]).abs();
        if left <= len {
            let t = left / len;
            at = Some([
                w[0][0] + (w[1][0] - w[0][0]) * t,
                w[0][1] + (w[1][1] - w[0][1]) * t,
            ]);
            break;
        }
        left -= len;
    }
    at
}

/// Appends the halls' lamps.
fn hall_lamps(out: &mut Vec<Lamp>) {
    // Halls: one every 4 m of centreline from 2 m, every third Mixed, one
    // in the last hall flickering.
    let mut s = 2.0;
    let mut k = 0;
    while let Some(at) = along_centreline(s) {
        out.push(Lamp {
            at,
            y: LAMP_Y,
            layer: if k == 15 { "flicker" } else { "base" },
            mixed: k % 3 == 1,
            colour: if s < 31.5 { WARM } else { COOL },
        });
        s += 4.0;
        k += 1;
    }
}

/// Appends the rooms' lamps (lounge, court, store room) and the alcoves'.
fn room_lamps(out: &mut Vec<Lamp>) {
    // One lamp of each room is Mixed; the court's are the switchable bank.
    let mut room = |at: &[[f64; 2]], layer: &'static str, mixed: usize, colour| {
        for (n, &at) in at.iter().enumerate() {
            out.push(Lamp {
                at,
                y: LAMP_Y,
                layer,
                mixed: n == mixed,
                colour,
            });
        }
    };
    // Lounge: 2 x 2, and one over the plinth the scene stands at
    // (-5.5, -9.5) (`PLINTH`).
    room(
        &[
            [-7.0, -7.0],
            [-4.0, -7.0],
            [-7.0, -11.5],
            [-4.0, -11.5],
            PLINTH,
        ],
        "base",
        1,
        AMBER,
    );
    // Court: 2 rows of 4 between the pillars.
    room(
        &[
            [3.25, -23.5],
            [6.25, -23.5],
            [8.75, -23.5],
            [11.75, -23.5],
            [3.25, -18.75],
            [6.25, -18.75],
            [8.75, -18.75],
            [11.75, -18.75],
        ],
        "court",
        2,
        COOL,
    );
    // Store room: 2 x 2.
    room(
        &[[5.0, -35.5], [10.5, -35.5], [5.0, -37.5], [10.5, -37.5]],
        "base",
        3,
        WARM,
    );
    // Alcoves: one small lamp each under the lowered ceiling.
    for z in [-11.0, -17.0, -25.0] {
        out.push(Lamp {
            at: [17.0, z],
            y: ALCOVE_Y - 0.1,
            layer: "base",
            mixed: false,
            colour: AMBER,
        });
    }
}

fn lights(lamps: &[Lamp]) -> Vec<CorridorLight> {
    let mut lights: Vec<CorridorLight> = lamps
        .iter()
        .enumerate()
        .map(|(k, l)| CorridorLight {
            name: format!("lamp_{k:02}"),
            position: DVec3::new(l.at[0], l.y, l.at[1]),
            // Down-lights: a soft-edged cone, so pools with dark between.
            // (Wide-beam Mixed lamps would show their reflections in the
            // tiles, which a down-light's cone does not reach, but their
            // masks cover the halls: docs/demo.md.)
            spot: Some((DVec3::NEG_Y, 60.0, 8.0)),
            ambient: l.colour.map(|c| 0.0004 * c),
            diffuse: l.colour,
            specular: l.colour.map(|c| 1.5 * c),
            attenuation: [1.0, 0.09, 0.12],
            range: 6.0,
            range_window: "smooth",
            mobility: if l.mixed {
                "static-mixed"
            } else {
                "static-baked"
            },
            layer: l.layer,
        })
        .collect();

    lights.push(dynamic_light(
        "flashlight",
        DVec3::new(0.0, 1.5, -1.0),
        // A soft edge: cos(25 deg)^40 = 2% of the centre.
        Some((DVec3::new(0.0, -0.12, -1.0).normalize(), 25.0, 40.0)),
        [0.8, 0.72, 0.6],
        [1.0, 0.045, 0.0075],
        18.0,
        "hard",
    ));
    // Walks the court's middle aisle (x = 7.5, z in [-24.5, -17.5]); 3 m of
    // range keep it 4.5 m and more from the halls beyond the walls.
    lights.push(dynamic_light(
        "patrol",
        DVec3::new(7.5, 1.4, -24.5),
        None,
        [1.0, 0.5, 0.15],
        [1.0, 0.7, 1.2],
        3.0,
        "smooth",
    ));
    lights
}

/// The fittings of the lamps of `layer`.
fn lamp_panels(lamps: &[Lamp], layer: &str) -> Vec<Rect> {
    lamps
        .iter()
        .filter(|l| l.layer == layer)
        .map(|l| {
            let half = PANEL_SIZE / 2.0;
            let y = l.y + (PANEL_Y - LAMP_Y);
            let o = DVec3::new(l.at[0] - half, y, l.at[1] - half);
            let r = Rect::facing(
                o,
                DVec3::X * PANEL_SIZE,
                DVec3::Z * PANEL_SIZE,
                DVec3::NEG_Y,
            );
            let (tu, tv, off) = (r.tex_u, r.tex_v, r.off);
            r.textured(tu, tv, off, PANEL_SIZE)
        })
        .collect()
}

/// Arrow signs, `(centre, facing, right)`: 0.5 m squares 2 cm in front of a
/// wall at 2.05 to 2.55 m, the arrow pointing along `right` (the walk's
/// direction).
fn signs() -> Vec<Rect> {
    let at = [
        // First hall's west wall by the lounge door, pointing north.
        (DVec3::new(-1.48, 2.3, -12.0), DVec3::X, DVec3::NEG_Z),
        // First hall's east wall by the court door, pointing north.
        (DVec3::new(1.48, 2.3, -19.5), DVec3::NEG_X, DVec3::NEG_Z),
        // End of the cross hall, pointing south into the last hall.
        (DVec3::new(16.48, 2.3, -31.5), DVec3::NEG_X, DVec3::Z),
        // Alcove back walls, pointing south.
        (DVec3::new(17.48, 1.5, -11.0), DVec3::NEG_X, DVec3::Z),
        (DVec3::new(17.48, 1.5, -17.0), DVec3::NEG_X, DVec3::Z),
        (DVec3::new(17.48, 1.5, -25.0), DVec3::NEG_X, DVec3::Z),
    ];
    at.into_iter()
        .map(|(c, normal, right)| {
            let o = c - right * 0.25 - DVec3::Y * 0.25;
            let r = Rect::facing(o, right * 0.5, DVec3::Y * 0.5, normal);
            // Texture u along `right`, v down: the arrow points to +u.
            r.textured(right, DVec3::NEG_Y, [o.dot(right), -(o.y + 0.5)], 0.5)
        })
        .collect()
}

/// The glass panes: one per window, in the middle of its cells, from sill
/// to head.
fn glass() -> Vec<Rect> {
    WINDOWS
        .iter()
        .map(|&([x0, x1, z0, z1], along_z)| {
            let (o, along) = if along_z {
                (
                    DVec3::new((x0 + x1) / 2.0, SILL_Y, z0),
                    DVec3::Z * (z1 - z0),
                )
            } else {
                (
                    DVec3::new(x0, SILL_Y, (z0 + z1) / 2.0),
                    DVec3::X * (x1 - x0),
                )
            };
            let normal = DVec3::Y.cross(along).normalize();
            Rect::facing(o, along, DVec3::Y * (DOOR_Y - SILL_Y), normal)
        })
        .collect()
}

/// Builds the level in memory.
pub fn build() -> Corridor {
    let p = plan();
    let lamps = lamps();
    let mut by_material: [Vec<Rect>; 4] = Default::default();
    for (m, r) in horizontal(&p, true)
        .into_iter()
        .chain(walls(&p))
        .chain(horizontal(&p, false))
    {
        by_material[m].push(r);
    }
    let [floor, walls, ceiling, trim] = by_material;
    // The fittings of each layer are a mesh of their own, so that a host can
    // dim them with their layer (`FITTINGS`).
    let parts: [(&'static str, usize, Vec<Rect>); 9] = [
        ("floor", MAT_FLOOR, floor),
        ("walls", MAT_WALL, walls),
        ("ceiling", MAT_CEILING, ceiling),
        ("trim", MAT_TRIM, trim),
        ("lamp_panels", MAT_LAMP, lamp_panels(&lamps, "base")),
        ("court_lamp_panels", MAT_LAMP, lamp_panels(&lamps, "court")),
        (
            "flicker_lamp_panel",
            MAT_LAMP,
            lamp_panels(&lamps, "flicker"),
        ),
        ("signs", MAT_SIGN, signs()),
        ("glass", MAT_GLASS, glass()),
    ];
    assemble(parts, lights(&lamps), LIGHTMAP_SIZE)
}

/// Whether the point (x, z) is over open floor at least `clearance` metres
/// from every solid cell and window (the walkable part of the plan).
pub fn walkable(x: f64, z: f64, clearance: f64) -> bool {
    let p = plan();
    let lo = |v: f64, v0: f64| ((v - clearance - v0) / GRID).floor() as i64;
    let hi = |v: f64, v0: f64| ((v + clearance - v0) / GRID).ceil() as i64;
    for j in lo(z, Z0)..hi(z, Z0) {
        for i in lo(x, X0)..hi(x, X0) {
            // The cell's nearest point to (x, z).
            let (cx0, cz0) = (X0 + i as f64 * GRID, Z0 + j as f64 * GRID);
            let nx = x.clamp(cx0, cx0 + GRID);
            let nz = z.clamp(cz0, cz0 + GRID);
            let near = (nx - x).hypot(nz - z) < clearance;
            let inside = x >= cx0 && x < cx0 + GRID && z >= cz0 && z < cz0 + GRID;
            let blocked = p.get(i, j).is_none_or(|c| c.floor > 0.0);
            if blocked && (near || inside) {
                return false;
            }
        }
    }
    true
}

// ---------------------------------------------------------------- textures

/// Distance (texels) from (x, y) to the nearest grout line of square tiles
/// of `t` texels, and the tile.
fn tiles(x: u32, y: u32, t: f64) -> (f64, (i64, i64)) {
    joints_in(TEX, x, y, t, t, 0.0)
}

/// 0.5 m tiles (128 texels), cream and slate in a checkerboard, each with
/// its own tone and a faint cloud; dark grout 1.5 cm wide.
fn floor_diffuse(x: u32, y: u32) -> [f64; 3] {
    let (d, (i, j)) = tiles(x, y, 128.0);
    let tone = 10.0 * (hash(i, j + 7) - 0.5);
    let cloud =
        14.0 * (noise_in(TEX, x, y, 32, 11) - 0.5) + 6.0 * (noise_in(TEX, x, y, 8, 12) - 0.5);
    let base = if (i + j).rem_euclid(2) == 0 {
        [206.0, 198.0, 180.0]
    } else {
        [72.0, 86.0, 92.0]
    };
    let tile = base.map(|c| c + tone + cloud);
    mix(tile, [58.0, 55.0, 52.0], 1.0 - smoothstep(1.0, 5.0, d))
}

/// Polished tiles (a little wear), matte grout.
fn floor_specular(x: u32, y: u32) -> [f64; 3] {
    let (d, _) = tiles(x, y, 128.0);
    let v = 200.0 + 40.0 * (noise_in(TEX, x, y, 64, 13) - 0.5);
    mix([v, v, v], [18.0, 18.0, 18.0], 1.0 - smoothstep(1.0, 6.0, d))
}

/// Texture row of a wall height (v = 0 at the ceiling, 1 at the floor).
fn wall_row(y: u32) -> f64 {
    (y as f64 + 0.5) / TEX as f64 * HEIGHT
}

/// Paint over the wall's height: cream above 1.0 m, a dark line, a teal
/// dado below (back to cream under the skirting, so the map wraps
/// smoothly).
fn wall_paint(depth: f64) -> ([f64; 3], f64) {
    let cream = [214.0, 205.0, 186.0];
    let teal = [58.0, 100.0, 104.0];
    let line = [70.0, 62.0, 56.0];
    // depth: metres below the ceiling.
    let dado = smoothstep(1.96, 2.0, depth) * (1.0 - smoothstep(2.94, 2.98, depth));
    let rail = smoothstep(1.9, 1.92, depth) * (1.0 - smoothstep(1.96, 1.98, depth));
    let c = mix(mix(cream, teal, dado), line, rail);
    (c, dado)
}

fn wall_diffuse(x: u32, y: u32) -> [f64; 3] {
    let (c, _) = wall_paint(wall_row(y));
    let n = 10.0 * (noise_in(TEX, x, y, 16, 14) - 0.5) + 5.0 * (noise_in(TEX, x, y, 4, 15) - 0.5);
    c.map(|v| v + n)
}

/// Satin paint above, gloss paint on the dado.
fn wall_specular(x: u32, y: u32) -> [f64; 3] {
    let (_, dado) = wall_paint(wall_row(y));
    let v = 50.0 + 90.0 * dado + 16.0 * (noise_in(TEX, x, y, 32, 16) - 0.5);
    [v, v, v]
}

/// 0.5 m ceiling panels (128 texels) in a light metal grid, speckled.
fn ceiling_diffuse(x: u32, y: u32) -> [f64; 3] {
    let (d, _) = tiles(x, y, 128.0);
    let n = 8.0 * (noise_in(TEX, x, y, 2, 17) - 0.5) + 8.0 * (noise_in(TEX, x, y, 32, 18) - 0.5);
    let panel = [220.0 + n, 218.0 + n, 212.0 + n];
    mix(panel, [160.0, 164.0, 170.0], 1.0 - smoothstep(2.0, 5.0, d))
}

/// Matte panels, glossy grid.
fn ceiling_specular(x: u32, y: u32) -> [f64; 3] {
    let (d, _) = tiles(x, y, 128.0);
    let v = 16.0 + 8.0 * (noise_in(TEX, x, y, 16, 19) - 0.5);
    mix(
        [v, v, v],
        [110.0, 110.0, 112.0],
        1.0 - smoothstep(2.0, 6.0, d),
    )
}

/// A glowing green sign with a white arrow pointing to +u, a dark rim.
fn sign_emission(x: u32, y: u32) -> [f64; 3] {
    let s = SIGN_TEX as f64;
    let (u, v) = ((x as f64 + 0.5) / s, (y as f64 + 0.5) / s);
    // Distance outside the arrow (negative inside), in sign units: a shaft
    // and a head, both convex pieces.
    let shaft = (0.22 - u).max(u - 0.62).max((v - 0.5).abs() - 0.09);
    let head = (0.5 - u).max((v - 0.5).abs() + 0.9 * (u - 0.5) - 0.27);
    let arrow = shaft.min(head);
    let white = 1.0 - smoothstep(-0.004, 0.004, arrow);
    let edge = (u.min(1.0 - u)).min(v.min(1.0 - v));
    let rim = 1.0 - smoothstep(0.03, 0.045, edge);
    let green = [30.0, 170.0, 80.0];
    mix(
        mix(green, [235.0, 255.0, 235.0], white),
        [8.0, 30.0, 16.0],
        rim,
    )
}

const GENERATORS: [(Generator, u32); 7] = [
    (floor_diffuse, TEX),
    (floor_specular, TEX),
    (wall_diffuse, TEX),
    (wall_specular, TEX),
    (ceiling_diffuse, TEX),
    (ceiling_specular, TEX),
    (sign_emission, SIGN_TEX),
];

/// Largest allowed neighbour step: the tile and paint edges are a few
/// texels wide at 512 texels (the engine's mips filter them); the sign's
/// arrow edge is two texels.
const MAX_STEP: [i32; 7] = [64, 64, 64, 64, 48, 48, 160];

// -------------------------------------------------------------------- glTF

fn materials() -> Vec<Value> {
    let phong = |diffuse: [f64; 3], specular: [f64; 3], shininess: f64, emission: [f64; 3]| {
        json!({
            "ambient": diffuse,
            "diffuse": diffuse,
            "specular": specular,
            "shininess": shininess,
            "emission": emission,
        })
    };
    let textured = |name: &str, tex: usize, shininess: f64| {
        json!({
            "name": name,
            "pbrMetallicRoughness": {
                "baseColorTexture": { "index": tex, "texCoord": 0 },
                "baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": roughness(shininess),
            },
            "extensions": {
                "KHR_materials_specular": {
                    "specularColorTexture": { "index": tex + 1, "texCoord": 0 },
                    "specularColorFactor": [1.0, 1.0, 1.0],
                },
            },
            "extras": { "phong": phong([1.0; 3], [1.0; 3], shininess, [0.0; 3]) },
        })
    };
    let trim = [0.32, 0.33, 0.35];
    let lamp = [1.0, 0.94, 0.82];
    let glass = [0.55, 0.7, 0.72];
    vec![
        textured("floor", 0, 96.0),
        textured("wall", 2, 24.0),
        textured("ceiling", 4, 8.0),
        json!({
            "name": "trim",
            "pbrMetallicRoughness": {
                "baseColorFactor": [trim[0], trim[1], trim[2], 1.0],
                "metallicFactor": 1.0,
                "roughnessFactor": roughness(128.0),
            },
            "extras": { "phong": phong(trim, [0.95, 0.95, 0.92], 128.0, [0.0; 3]) },
        }),
        json!({
            "name": "lamp_panel",
            "pbrMetallicRoughness": {
                "baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0,
            },
            "emissiveFactor": lamp,
            "extras": { "phong": phong([0.2; 3], [0.0; 3], 1.0, lamp) },
        }),
        json!({
            "name": "sign",
            "pbrMetallicRoughness": {
                "baseColorFactor": [0.1, 0.1, 0.1, 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": 1.0,
            },
            "emissiveTexture": { "index": 6, "texCoord": 0 },
            "emissiveFactor": [1.0, 1.0, 1.0],
            "extras": { "phong": phong([0.1; 3], [0.0; 3], 1.0, [1.0; 3]) },
        }),
        json!({
            "name": "glass",
            "alphaMode": "BLEND",
            "doubleSided": true,
            "pbrMetallicRoughness": {
                "baseColorFactor": [glass[0], glass[1], glass[2], 0.22],
                "metallicFactor": 0.0,
                "roughnessFactor": roughness(200.0),
            },
            "extras": { "phong": phong(glass, [1.0; 3], 200.0, [0.0; 3]) },
        }),
    ]
}

fn document(c: &Corridor) -> (Value, Vec<u8>) {
    // Specular maps are sampled from the nearer mip level only (sampler 1):
    // their contrast is low, so the step between levels does not show,
    // and on lavapipe the one bilinear fetch instead of two takes the
    // baked frame from 1.56x to 1.43x of the hand-written renderer's
    // (docs/demo.md). Colour and emission maps blend levels.
    let nearer_mip =
        json!({ "magFilter": 9729, "minFilter": 9985, "wrapS": 10497, "wrapT": 10497 });
    document_of(
        c,
        DocumentParts {
            generator: "phong_corridor gen_level (tools/corridor/src/level.rs)",
            scene: "level",
            lightmap_size: LIGHTMAP_SIZE,
            textures: TEXTURE_FILES
                .iter()
                .map(|f| (*f, usize::from(f.ends_with("_specular.png"))))
                .collect(),
            samplers: vec![trilinear(), nearer_mip],
            materials: materials(),
            camera: [0.0, 1.7, -1.0],
            buffer: "level.bin",
        },
    )
}

/// Every output file's name and bytes.
pub fn files() -> io::Result<Vec<(String, Vec<u8>)>> {
    let level = build();
    let (doc, bin) = document(&level);
    let mut text = String::new();
    write_json(&doc, 0, &mut text);
    text.push('\n');
    let mut files = vec![
        ("level.gltf".to_string(), text.into_bytes()),
        ("level.bin".to_string(), bin),
    ];
    for ((name, (f, tex)), step) in TEXTURE_FILES.iter().zip(GENERATORS).zip(MAX_STEP) {
        files.push((name.to_string(), png_in(name, f, tex, step)?));
    }
    Ok(files)
}

/// Writes `level.gltf`, `level.bin` and the PNG textures into `out_dir`
/// (created if missing).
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
    use crate::tests::{
        check_charts, check_document, check_generation, check_geometry, check_mixed_overlap,
    };

    #[test]
    fn level_generation_is_byte_identical_and_matches_committed_assets() {
        check_generation("level", generate, 2 + TEXTURE_FILES.len(), 8 << 20);
    }

    #[test]
    fn level_lightmap_charts_are_inside_and_apart() {
        let c = build();
        check_charts(&c, LIGHTMAP_SIZE);
        // A 5 cm lightmap texel or finer (the benchmark corridor's is 6 cm).
        assert!(c.texels_per_metre > 19.0, "density {}", c.texels_per_metre);
    }

    #[test]
    fn level_geometry_is_consistent_and_covers_the_plan() {
        let c = build();
        check_geometry(&c, HEIGHT);
        // The merged floors cover every open cell once (windows' sills are
        // trim, at sill height).
        let p = plan();
        let open = p.cells.iter().filter(|c| c.is_some()).count() as f64;
        let area = |rects: &[(usize, Rect)]| -> f64 {
            rects.iter().map(|(_, r)| r.eu.cross(r.ev).length()).sum()
        };
        let floors = horizontal(&p, true);
        let ceilings = horizontal(&p, false);
        assert_eq!(area(&floors), open * GRID * GRID);
        assert_eq!(area(&ceilings), open * GRID * GRID);
        // Every wall faces into open space: a point 1 cm in front of its
        // centre is over an open cell, between that cell's floor and
        // ceiling.
        for (_, r) in walls(&p) {
            let q = r.o + (r.eu + r.ev) / 2.0 + r.normal() * 0.01;
            let cell = p
                .get(
                    ((q.x - X0) / GRID).floor() as i64,
                    ((q.z - Z0) / GRID).floor() as i64,
                )
                .unwrap_or_else(|| panic!("wall at {q} faces a solid cell"));
            assert!(q.y > cell.floor && q.y < cell.ceiling, "wall at {q}");
        }
        // The pillars are solid and surrounded by open floor.
        for [x0, x1, z0, z1] in PILLARS {
            let (x, z) = ((x0 + x1) / 2.0, (z0 + z1) / 2.0);
            assert!(!walkable(x, z, 0.0));
            assert!(walkable(x - 0.9, z, 0.3) && walkable(x + 0.9, z, 0.3));
        }
    }

    #[test]
    fn level_lights_follow_the_brief() {
        let c = build();
        let statics = c.lights.iter().filter(|l| l.mobility != "dynamic");
        assert!(statics.count() >= 36);
        let dynamic: Vec<_> = c
            .lights
            .iter()
            .filter(|l| l.mobility == "dynamic")
            .collect();
        assert!(
            dynamic
                .iter()
                .any(|l| l.name == "flashlight" && l.spot.is_some())
        );
        assert!(dynamic.iter().any(|l| l.name == "patrol"));
        // Every lamp of a switchable or flickering layer has its fitting in
        // that layer's mesh (a quad: 4 vertices).
        for (mesh, layer) in FITTINGS {
            let lamps = c.lights.iter().filter(|l| l.layer == layer).count();
            let m = c.meshes.iter().find(|m| m.name == mesh).unwrap();
            assert!(lamps > 0, "{layer}");
            assert_eq!(m.positions.len(), 4 * lamps, "{mesh}");
        }
        check_mixed_overlap(&c);
        // Pools of light: on the floor of the first hall, midway between two
        // lamps, their diffuse sum (spot factor, attenuation, Lambert) is
        // under half of that under a lamp (with its neighbours).
        let hall: Vec<_> = c
            .lights
            .iter()
            .filter(|l| l.position.x == 0.0 && l.mobility != "dynamic")
            .collect();
        let floor_at = |z: f64| -> f64 {
            hall.iter()
                .map(|l| {
                    let to = DVec3::new(0.0, 0.0, z) - l.position;
                    let d = to.length();
                    let (dir, cutoff, exponent) = l.spot.unwrap();
                    let cos = to.dot(dir) / d;
                    if cos < cutoff.to_radians().cos() {
                        return 0.0;
                    }
                    let [kc, kl, kq] = l.attenuation;
                    cos.powf(exponent) * cos / (kc + kl * d + kq * d * d)
                })
                .sum()
        };
        let (under, between) = (floor_at(-10.0), floor_at(-12.0));
        assert!(
            between < 0.5 * under,
            "floor {between} between lamps, {under} under one"
        );
        let files = files().unwrap();
        check_document(&files[0].1, &c);
        // The patrol's range ends 0.5 m short of every wall of the court.
        let patrol = dynamic.iter().find(|l| l.name == "patrol").unwrap();
        for z in [-24.5, -17.5] {
            assert!(walkable(patrol.position.x, z, patrol.range - 0.5));
        }
    }

    #[test]
    fn level_walk_stays_on_open_floor() {
        for leg in WALK.windows(2) {
            let (a, b) = (leg[0], leg[1]);
            let steps = ((b[0] - a[0]).abs() + (b[1] - a[1]).abs()) / 0.1;
            for k in 0..=steps.ceil() as usize {
                let t = (k as f64 / steps.ceil().max(1.0)).min(1.0);
                let (x, z) = (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t);
                assert!(
                    walkable(x, z, 0.45),
                    "walk leg {a:?} -> {b:?} at ({x}, {z})"
                );
                // Clear of the scene's 0.8 m plinth too.
                let (dx, dz) = ((x - PLINTH[0]).abs() - 0.4, (z - PLINTH[1]).abs() - 0.4);
                assert!(dx.max(dz) > 0.45, "walk leg {a:?} -> {b:?} at the plinth");
            }
        }
    }
}
