//! Generates the small deterministic textures under `assets/textures/` that
//! the example scenes use:
//!
//! ```text
//! cargo run -p phong_corridor --example gen_textures
//! ```
//!
//! Every texture is 64x64 RGBA8, tiles seamlessly, and is smooth: texels
//! that are neighbours (wrapping around the edges) differ by at most 31 of
//! 255 in every channel, so that bilinear filtering and mip selection change
//! GPU and CPU samples only slightly. The generator checks that before
//! writing. Output is a pure function of the code (no randomness).

use std::f64::consts::TAU;
use std::path::Path;

use image::ImageEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use phong_corridor::textures::{hash, largest_step, mix, render, smoothstep};

/// A texel generator: (x, y) -> RGBA in 0..=255.
type Generator = fn(u32, u32) -> [f64; 4];

const N: u32 = 64;
/// Largest allowed difference between neighbouring texels, per channel.
const MAX_STEP: i32 = 31;

/// Smooth value noise in [0, 1) with a lattice of `cell` texels, periodic
/// over the texture (N must be a multiple of `cell`).
fn noise(x: f64, y: f64, cell: f64) -> f64 {
    let period = (N as f64 / cell) as i64;
    let (gx, gy) = (x / cell, y / cell);
    let (ix, iy) = (gx.floor() as i64, gy.floor() as i64);
    let (fx, fy) = (gx - ix as f64, gy - iy as f64);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let h = |i: i64, j: i64| hash(i.rem_euclid(period), j.rem_euclid(period));
    let a = h(ix, iy) + (h(ix + 1, iy) - h(ix, iy)) * s(fx);
    let b = h(ix, iy + 1) + (h(ix + 1, iy + 1) - h(ix, iy + 1)) * s(fx);
    a + (b - a) * s(fy)
}

/// Distance (texels) from texel centre (x, y) to the nearest mortar joint of
/// a running-bond brick pattern: rows of 16, bricks of 32, odd rows offset.
fn brick_joint_distance(x: u32, y: u32) -> f64 {
    let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
    let row = (y / 16) as f64;
    let yr = fy.rem_euclid(16.0);
    let dh = yr.min(16.0 - yr);
    let xr = (fx + 16.0 * (row % 2.0)).rem_euclid(32.0);
    let dv = xr.min(32.0 - xr);
    dh.min(dv)
}

/// Mortar weight: 1 in the joint, 0 inside a brick, smooth in between.
fn mortar(x: u32, y: u32) -> f64 {
    1.0 - smoothstep(0.5, 5.5, brick_joint_distance(x, y))
}

fn bricks_diffuse(x: u32, y: u32) -> [f64; 4] {
    let brick = [165.0, 78.0, 58.0, 255.0];
    let joint = [168.0, 160.0, 148.0, 255.0];
    let n = noise(x as f64, y as f64, 8.0) - 0.5;
    let c = mix(brick, joint, mortar(x, y));
    [c[0] + 24.0 * n, c[1] + 14.0 * n, c[2] + 10.0 * n, 255.0]
}

/// Specular colour in rgb, gloss (shininess scale) in alpha: bricks fairly
/// glossy, mortar dull.
fn bricks_specular(x: u32, y: u32) -> [f64; 4] {
    let brick = [120.0, 115.0, 110.0, 180.0];
    let joint = [60.0, 60.0, 60.0, 96.0];
    let n = noise(x as f64 + 3.0, y as f64 + 5.0, 16.0) - 0.5;
    let c = mix(brick, joint, mortar(x, y));
    [
        c[0] + 20.0 * n,
        c[1] + 20.0 * n,
        c[2] + 20.0 * n,
        c[3] + 30.0 * n,
    ]
}

/// Horizontal planks, 16 texels high, with a wavy grain and dark joints.
fn planks_diffuse(x: u32, y: u32) -> [f64; 4] {
    let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
    let plank = (y / 16) as f64;
    let yr = fy.rem_euclid(16.0);
    let joint = 1.0 - smoothstep(0.5, 5.5, yr.min(16.0 - yr));
    let phase = hash(plank as i64, 7);
    let grain =
        0.5 + 0.5 * (TAU * (2.0 * fx / N as f64 + phase + 0.15 * (TAU * fy / 16.0).sin())).sin();
    let wood = mix(
        [150.0, 102.0, 62.0, 255.0],
        [182.0, 132.0, 84.0, 255.0],
        grain,
    );
    let tone = 12.0 * (hash(plank as i64, 3) - 0.5);
    let wood = [wood[0] + tone, wood[1] + tone, wood[2] + 0.6 * tone, 255.0];
    mix(wood, [96.0, 64.0, 40.0, 255.0], joint)
}

/// A soft grid of glowing spots (emission map).
fn glow_emission(x: u32, y: u32) -> [f64; 4] {
    let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
    let f = 0.5 + 0.5 * (TAU * fx / 32.0).cos() * (TAU * fy / 32.0).cos();
    [255.0 * f, 170.0 * f, 70.0 * f, 255.0]
}

/// A smooth two-tone checker of 16-texel squares.
fn checker_smooth(x: u32, y: u32) -> [f64; 4] {
    let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
    let s = (TAU * fx / 32.0).sin() * (TAU * fy / 32.0).sin();
    let t = (0.5 + 1.5 * s).clamp(0.0, 1.0);
    mix(
        [112.0, 112.0, 124.0, 255.0],
        [204.0, 204.0, 192.0, 255.0],
        t,
    )
}

/// Panics (this is a generator, run by hand) if two neighbouring texels,
/// wrapping around, differ by more than [`MAX_STEP`] in any channel.
fn check_smooth(name: &str, px: &[u8]) {
    let worst = largest_step(px, N, 4);
    assert!(
        worst <= MAX_STEP,
        "{name}: neighbouring texels differ by {worst} > {MAX_STEP}"
    );
    println!("{name}: largest neighbour step {worst}/255");
}

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/textures");
    std::fs::create_dir_all(&dir).expect("create assets/textures");
    let textures: [(&str, Generator); 5] = [
        ("bricks_diffuse.png", bricks_diffuse),
        ("bricks_specular.png", bricks_specular),
        ("planks_diffuse.png", planks_diffuse),
        ("glow_emission.png", glow_emission),
        ("checker_smooth.png", checker_smooth),
    ];
    for (name, f) in textures {
        let px = render(f, N);
        check_smooth(name, &px);
        let mut png = Vec::new();
        PngEncoder::new_with_quality(&mut png, CompressionType::Best, FilterType::Adaptive)
            .write_image(&px, N, N, image::ExtendedColorType::Rgba8)
            .expect("encode png");
        let path = dir.join(name);
        std::fs::write(&path, &png).expect("write png");
        println!("wrote {} ({} bytes)", path.display(), png.len());
    }
}
