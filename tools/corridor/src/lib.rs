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

mod geometry;
mod gltf;
mod lights;
pub mod textures;
mod uv;

pub(crate) use geometry::Rect;
pub(crate) use gltf::{DocumentParts, document_of, roughness, trilinear, write_json};
pub(crate) use lights::dynamic_light;
pub(crate) use textures::{Generator, hash, joints_in, mix, noise_in, png_in, smoothstep};
pub(crate) use uv::assemble;

use geometry::{door_frame, floor_and_ceiling, lamp_panels, walls};
use gltf::document;
use lights::lights;
use textures::{GENERATORS, png};

use glam::DVec3;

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
mod tests;
