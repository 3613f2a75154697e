//! Shadow-ray throughput of [`phong_engine::bake::bvh::Bvh`] on the
//! corridor demo's geometry:
//!
//! ```text
//! cargo run --release -p phong_engine --example bvh_bench [-- THREADS]
//! ```
//!
//! Builds the BVH over every triangle of [`phong_corridor::build`]
//! (its meshes are in world space), puts a grid of sample points on every
//! triangle (offset 1 mm along the face normal, as a baker's texels would
//! be), and traces one shadow ray from each point to every static lamp in
//! range that lies in front of the surface. The rays are generated first;
//! only tracing is timed. Prints rays per second for
//! `occluded`, `occluded_hinted` (one hint per light, kept across the
//! neighbouring triangles of a chunk, as a baker keeps one per light per
//! row of texels) and `intersect`, on THREADS rayon threads (default 2) and
//! on one.

use std::time::Instant;

use glam::Vec3;
use phong_engine::bake::bvh::Bvh;
use rayon::prelude::*;

/// Sample points per triangle edge: `N * (N + 1) / 2` points per triangle.
const N: usize = 4;
/// Triangles per parallel work item (neighbours in mesh order).
const CHUNK: usize = 32;
/// Offset of a sample point along the face normal, metres.
const OFFSET: f32 = 1e-3;
/// Timed repetitions; the best is reported.
const REPS: usize = 7;

struct Lamp {
    position: Vec3,
    range: f32,
}

/// One triangle's sample points and face normal.
fn samples(t: &[Vec3; 3]) -> (Vec3, Vec<Vec3>) {
    let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
    let mut points = Vec::new();
    for i in 0..N {
        for j in 0..N - i {
            let a = (i as f32 + 1.0 / 3.0) / N as f32;
            let b = (j as f32 + 1.0 / 3.0) / N as f32;
            points.push(t[0] + a * (t[1] - t[0]) + b * (t[2] - t[0]) + n * OFFSET);
        }
    }
    (n, points)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    Occluded,
    Hinted,
    Intersect,
}

/// One shadow ray: origin, direction (to the light, so t_max = 1), t_min
/// and the light's index (for its hint).
struct ShadowRay {
    origin: Vec3,
    dir: Vec3,
    t_min: f32,
    light: usize,
}

/// The shadow rays of `CHUNK` neighbouring triangles, in sample order.
fn shadow_rays(chunk: &[[Vec3; 3]], lamps: &[Lamp]) -> Vec<ShadowRay> {
    let mut rays = Vec::new();
    for t in chunk {
        let (n, points) = samples(t);
        for p in points {
            for (light, lamp) in lamps.iter().enumerate() {
                let dir = lamp.position - p;
                let dist = dir.length();
                // A baker skips lights out of range or behind the surface.
                if dist >= lamp.range || dir.dot(n) <= 0.0 {
                    continue;
                }
                rays.push(ShadowRay {
                    origin: p,
                    dir,
                    t_min: 1e-4 / dist,
                    light,
                });
            }
        }
    }
    rays
}

/// Traces every shadow ray once; returns (rays, occluded rays).
fn trace(bvh: &Bvh, chunks: &[Vec<ShadowRay>], lights: usize, mode: Mode) -> (u64, u64) {
    chunks
        .par_iter()
        .map(|rays| {
            // One hint per light for a run of neighbouring texels.
            let mut hints = vec![u32::MAX; lights];
            let mut blocked = 0u64;
            for r in rays {
                let hit = match mode {
                    Mode::Occluded => bvh.occluded(r.origin, r.dir, r.t_min, 1.0),
                    Mode::Hinted => {
                        bvh.occluded_hinted(r.origin, r.dir, r.t_min, 1.0, &mut hints[r.light])
                    }
                    Mode::Intersect => bvh.intersect(r.origin, r.dir, r.t_min, 1.0).is_some(),
                };
                blocked += hit as u64;
            }
            (rays.len() as u64, blocked)
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
}

fn main() {
    let threads: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("THREADS must be a number"))
        .unwrap_or(2);
    let corridor = phong_corridor::build();
    let tris: Vec<[Vec3; 3]> = corridor
        .meshes
        .iter()
        .flat_map(|m| {
            m.indices
                .as_chunks::<3>()
                .0
                .iter()
                .map(|i| i.map(|k| Vec3::from_array(m.positions[k as usize])))
        })
        .collect();
    let lamps: Vec<Lamp> = corridor
        .lights
        .iter()
        .filter(|l| l.mobility != "dynamic")
        .map(|l| Lamp {
            position: l.position.as_vec3(),
            range: l.range as f32,
        })
        .collect();

    let chunks: Vec<Vec<ShadowRay>> = tris.chunks(CHUNK).map(|c| shadow_rays(c, &lamps)).collect();
    println!(
        "corridor: {} triangles, {} static lamps, {} shadow rays from {} points per triangle",
        tris.len(),
        lamps.len(),
        chunks.iter().map(Vec::len).sum::<usize>(),
        N * (N + 1) / 2
    );
    // The same rays against the corridor as generated and with every
    // triangle split in four (the triangle count of a finer bake mesh).
    let split: Vec<[Vec3; 3]> = tris.iter().flat_map(subdivide).collect();
    for (name, geometry) in [("as generated", &tris), ("split in 4", &split)] {
        run(name, geometry, &chunks, lamps.len(), threads);
    }
}

/// Midpoint subdivision into four triangles of the same orientation.
fn subdivide(t: &[Vec3; 3]) -> [[Vec3; 3]; 4] {
    let [a, b, c] = *t;
    let (ab, bc, ca) = ((a + b) * 0.5, (b + c) * 0.5, (c + a) * 0.5);
    [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
}

/// Builds over `tris` and times every query mode on `threads` and on one.
fn run(name: &str, tris: &[[Vec3; 3]], chunks: &[Vec<ShadowRay>], lights: usize, threads: usize) {
    let mut build_best = f64::INFINITY;
    let mut bvh = Bvh::build(tris);
    for _ in 0..5 {
        let start = Instant::now();
        bvh = Bvh::build(tris);
        build_best = build_best.min(start.elapsed().as_secs_f64());
    }
    println!(
        "{name}: {} triangles; BVH {} nodes (4-wide), built in {:.2} ms (best of 5, 1 thread)",
        bvh.triangle_count(),
        bvh.node_count(),
        build_best * 1e3
    );
    let mut reference = None;
    for n in [threads, 1] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("rayon pool");
        for mode in [Mode::Occluded, Mode::Hinted, Mode::Intersect] {
            let mut best = f64::INFINITY;
            let mut result = (0, 0);
            for _ in 0..REPS {
                let start = Instant::now();
                result = pool.install(|| trace(&bvh, chunks, lights, mode));
                best = best.min(start.elapsed().as_secs_f64());
            }
            // Every mode must agree on which rays are blocked.
            match reference {
                None => reference = Some(result),
                Some(r) => assert_eq!(r, result, "{mode:?} disagrees"),
            }
            println!(
                "  {:>9}, {n} thread(s): {:>6.2} M rays/s ({:.1}% occluded, {:.1} ms)",
                format!("{mode:?}"),
                result.0 as f64 / best / 1e6,
                100.0 * result.1 as f64 / result.0 as f64,
                best * 1e3
            );
        }
    }
}
