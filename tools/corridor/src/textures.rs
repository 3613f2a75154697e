//! The corridor's textures: texel generators (floor tiles, wall blocks,
//! ceiling panels; diffuse and specular each) from integer hashes, rendered
//! to PNGs whose neighbouring texels differ by at most `MAX_STEP`.
//!
//! Data comes from nothing but the texel coordinates (no randomness, no
//! floating-point functions that differ between platforms); the PNG bytes
//! go to [`crate::files`], in [`TEXTURE_FILES`](crate::TEXTURE_FILES)
//! order. The level ([`crate::level`]) reuses the helpers.

use std::io;

use image::ImageEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};

use crate::{MAX_STEP, TEX};

/// A texel generator: (x, y) -> RGB in 0..=255.
pub(crate) type Generator = fn(u32, u32) -> [f64; 3];

/// Hermite step from 0 at `e0` to 1 at `e1`.
pub fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// `a` to `b` by `t`, channel by channel (RGB or RGBA).
pub fn mix<const C: usize>(a: [f64; C], b: [f64; C], t: f64) -> [f64; C] {
    std::array::from_fn(|k| a[k] + (b[k] - a[k]) * t)
}

/// Deterministic lattice hash in `[0, 1)`.
pub fn hash(x: i64, y: i64) -> f64 {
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

pub(super) const GENERATORS: [Generator; 6] = [
    floor_diffuse,
    floor_specular,
    wall_diffuse,
    wall_specular,
    ceiling_diffuse,
    ceiling_specular,
];

/// The texels of `f` over a `tex`² texture, rounded to 8 bits, row by row
/// (C channels a texel: RGB or RGBA).
pub fn render<const C: usize>(f: fn(u32, u32) -> [f64; C], tex: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity((tex * tex) as usize * C);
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
/// of the `channels` of a `tex`² texture from [`render`].
pub fn largest_step(px: &[u8], tex: u32, channels: u32) -> i32 {
    let at =
        |x: u32, y: u32, c: u32| px[(((y % tex) * tex + (x % tex)) * channels + c) as usize] as i32;
    let mut worst = 0;
    for y in 0..tex {
        for x in 0..tex {
            for c in 0..channels {
                let v = at(x, y, c);
                worst = worst
                    .max((v - at(x + 1, y, c)).abs())
                    .max((v - at(x, y + 1, c)).abs());
            }
        }
    }
    worst
}

pub(super) fn png(name: &str, f: Generator) -> io::Result<Vec<u8>> {
    png_in(name, f, TEX, MAX_STEP)
}

/// A `tex`² PNG of `f`, refused if neighbouring texels differ by more than
/// `max_step` (a generator that aliases).
pub(crate) fn png_in(name: &str, f: Generator, tex: u32, max_step: i32) -> io::Result<Vec<u8>> {
    let px = render(f, tex);
    let step = largest_step(&px, tex, 3);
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
