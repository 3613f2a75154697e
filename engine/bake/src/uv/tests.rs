//! Tests of the UV planner: whole plans (authored layouts, generated
//! charts, packing) checked against an independent validator.

use super::geometry::{UnionFind, bounds};
use super::*;

fn settings() -> BakeSettings {
    BakeSettings::default()
}

/// An owned mesh for building [`UvInstance`]s.
struct TestMesh {
    positions: Vec<DVec3>,
    indices: Vec<u32>,
    uv: Option<Vec<[f32; 2]>>,
}

impl TestMesh {
    fn instance(&self) -> UvInstance<'_> {
        UvInstance {
            positions: self.positions.clone(),
            indices: &self.indices,
            authored: self.uv.as_deref(),
            tiled_by_material: false,
        }
    }

    fn moved(&self, by: DVec3) -> UvInstance<'_> {
        let mut i = self.instance();
        for p in &mut i.positions {
            *p += by;
        }
        i
    }
}

/// A `w x h` metre quad in the xz plane facing +y, with UVs.
fn quad(w: f64, h: f64, uv: Option<[[f32; 2]; 4]>) -> TestMesh {
    TestMesh {
        positions: vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(w, 0.0, 0.0),
            DVec3::new(w, 0.0, -h),
            DVec3::new(0.0, 0.0, -h),
        ],
        indices: vec![0, 1, 2, 0, 2, 3],
        uv: uv.map(|u| u.to_vec()),
    }
}

/// A unit cube; `welded`: 8 shared vertices, else 4 per face.
fn cube(welded: bool) -> TestMesh {
    let corners: Vec<DVec3> = (0..8)
        .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
        .collect();
    // Faces as corner indices, counter-clockwise seen from outside.
    let faces = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    if welded {
        positions = corners.clone();
    }
    for f in faces {
        let q: [u32; 4] = if welded {
            f.map(|c| c as u32)
        } else {
            let base = positions.len() as u32;
            positions.extend(f.iter().map(|&c| corners[c]));
            [base, base + 1, base + 2, base + 3]
        };
        indices.extend_from_slice(&[q[0], q[1], q[2], q[0], q[2], q[3]]);
    }
    TestMesh {
        positions,
        indices,
        uv: None,
    }
}

/// A welded UV sphere of radius `r` (poles single vertices).
fn sphere(r: f64, seg: u32, rings: u32) -> TestMesh {
    let mut positions = vec![DVec3::new(0.0, r, 0.0)];
    for j in 1..rings {
        let th = std::f64::consts::PI * j as f64 / rings as f64;
        for i in 0..seg {
            let ph = std::f64::consts::TAU * i as f64 / seg as f64;
            positions.push(DVec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()) * r);
        }
    }
    positions.push(DVec3::new(0.0, -r, 0.0));
    let south = positions.len() as u32 - 1;
    let at = |j: u32, i: u32| 1 + (j - 1) * seg + i % seg;
    let mut indices = Vec::new();
    for i in 0..seg {
        indices.extend_from_slice(&[0, at(1, i + 1), at(1, i)]);
        indices.extend_from_slice(&[south, at(rings - 1, i), at(rings - 1, i + 1)]);
    }
    for j in 1..rings - 1 {
        for i in 0..seg {
            let (a, b, c, d) = (at(j, i), at(j, i + 1), at(j + 1, i + 1), at(j + 1, i));
            indices.extend_from_slice(&[a, b, c, a, c, d]);
        }
    }
    TestMesh {
        positions,
        indices,
        uv: None,
    }
}

/// The output triangle list of an instance.
fn out_indices<'a>(p: &'a PlannedInstance, inst: &'a UvInstance) -> &'a [u32] {
    match &p.remap {
        Some((_, new)) => new,
        None => inst.indices,
    }
}

/// Checks a plan independently of the planner: every texel centre
/// claimed at most once, at least `gutter` empty texels between the
/// conservative texels of different charts (charts = triangles
/// connected through bit-identical UV points) and to every atlas edge,
/// texel counts and occupancy as reported, remaps consistent.
fn check_plan(plan: &AtlasPlan, instances: &[UvInstance], gutter: u32) {
    assert_eq!(plan.instances.len(), instances.len());
    assert_eq!(plan.occupancy.len(), plan.atlases.len());
    let mut centre: Vec<Vec<u32>> = plan
        .atlases
        .iter()
        .map(|a| vec![0; (a[0] * a[1]) as usize])
        .collect();
    let mut owner: Vec<Vec<u32>> = plan
        .atlases
        .iter()
        .map(|a| vec![EMPTY; (a[0] * a[1]) as usize])
        .collect();
    let mut covered = vec![0u64; plan.atlases.len()];
    let mut chart_base = 0u32;
    for (i, (p, inst)) in plan.instances.iter().zip(instances).enumerate() {
        let idx = out_indices(p, inst);
        assert_eq!(idx.len(), inst.indices.len() / 3 * 3);
        if let Some((remap, new)) = &p.remap {
            assert_eq!(remap.len(), p.uv.len());
            assert!(remap.iter().all(|&r| (r as usize) < inst.positions.len()));
            assert!(new.iter().all(|&v| (v as usize) < p.uv.len()));
            for (k, &v) in new.iter().enumerate() {
                assert_eq!(
                    remap[v as usize], inst.indices[k],
                    "instance {i} corner {k}"
                );
            }
        } else {
            assert_eq!(p.uv.len(), inst.positions.len());
        }
        if idx.is_empty() {
            continue;
        }
        let a = p.atlas as usize;
        let [w, h] = plan.atlases[a];
        let s = w as f64;
        // Charts by shared UV points.
        let key = |v: u32| {
            let [x, y] = p.uv[v as usize];
            (x.to_bits(), y.to_bits())
        };
        let mut keys: Vec<((u32, u32), u32)> = idx
            .iter()
            .enumerate()
            .map(|(k, &v)| (key(v), (k / 3) as u32))
            .collect();
        keys.sort_unstable();
        let mut uf = UnionFind::new(idx.len() / 3);
        for w in keys.windows(2) {
            if w[0].0 == w[1].0 {
                uf.union(w[0].1, w[1].1);
            }
        }
        let (label, count) = uf.labels();
        let mut texels = 0u64;
        for (t, c) in idx.chunks_exact(3).enumerate() {
            let tri = [c[0], c[1], c[2]].map(|v| {
                let [x, y] = p.uv[v as usize];
                DVec2::new(x as f64, y as f64) * s
            });
            for_each_texel(tri, [w, h], Coverage::Centre, |x, y| {
                centre[a][(y * w + x) as usize] += 1;
                texels += 1;
            });
            let chart = chart_base + label[t];
            for_each_texel(tri, [w, h], Coverage::Conservative, |x, y| {
                let o = &mut owner[a][(y * w + x) as usize];
                assert!(
                    *o == EMPTY || *o == chart,
                    "instance {i}: texel ({x}, {y}) in two charts"
                );
                *o = chart;
            });
        }
        assert_eq!(texels, p.texels, "instance {i} texel count");
        covered[a] += texels;
        chart_base += count;
    }
    for (a, &[w, h]) in plan.atlases.iter().enumerate() {
        assert!(
            centre[a].iter().all(|&c| c <= 1),
            "atlas {a}: a texel centre claimed twice"
        );
        let occ = covered[a] as f64 / (w as f64 * h as f64);
        assert!((occ - plan.occupancy[a]).abs() < 1e-12);
        let g = gutter as i64;
        let own = |x: i64, y: i64| owner[a][(y * w as i64 + x) as usize];
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let c = own(x, y);
                if c == EMPTY {
                    continue;
                }
                assert!(
                    x >= g && y >= g && x < w as i64 - g && y < h as i64 - g,
                    "atlas {a}: texel ({x}, {y}) within the border gutter"
                );
                for dy in -g..=g {
                    for dx in -g..=g {
                        let o = own(x + dx, y + dy);
                        assert!(
                            o == EMPTY || o == c,
                            "atlas {a}: charts {c} and {o} closer than {gutter} empty texels at ({x}, {y})"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn cube_charts_do_not_overlap_and_keep_the_gutter() {
    for welded in [false, true] {
        let mesh = cube(welded);
        let inst = [mesh.instance()];
        let plan = plan_atlases(&inst, &settings());
        check_plan(&plan, &inst, 2);
        let p = &plan.instances[0];
        assert_eq!(p.source, UvSource::Generated(GenerateReason::Missing));
        assert_eq!(p.charts, 6);
        // 16 x 16 texels a face.
        assert_eq!(p.texels, 6 * 256);
        assert_eq!(plan.atlases, vec![[64, 64]]);
        if welded {
            let (remap, _) = p.remap.as_ref().expect("welded corners are split");
            assert_eq!(remap.len(), 24);
        } else {
            assert!(p.remap.is_none());
        }
    }
}

#[test]
fn texel_density_of_a_quad() {
    let mesh = quad(2.0, 1.0, None);
    let inst = [mesh.instance()];
    let plan = plan_atlases(&inst, &settings());
    check_plan(&plan, &inst, 2);
    let p = &plan.instances[0];
    assert_eq!(p.charts, 1);
    assert_eq!(p.texels, 32 * 16);
    assert_eq!(plan.atlases, vec![[64, 64]]);
    let (lo, hi) = bounds(
        p.uv.iter()
            .map(|&[u, v]| DVec2::new(u as f64, v as f64) * 64.0),
    );
    let e = hi - lo;
    assert!(
        (e.x - 32.0).abs() < 1e-3 && (e.y - 16.0).abs() < 1e-3,
        "{e}"
    );
    // Placed at the gutter from the border, on whole texels.
    assert_eq!(lo, DVec2::new(2.0, 2.0));
}

#[test]
fn sphere_gets_several_charts_and_a_valid_remap() {
    let mesh = sphere(3.0, 32, 16);
    let inst = [mesh.instance()];
    let plan = plan_atlases(&inst, &settings());
    check_plan(&plan, &inst, 2);
    let p = &plan.instances[0];
    assert!(p.charts > 10, "{} charts", p.charts);
    let (remap, new) = p.remap.as_ref().expect("split vertices");
    assert!(remap.len() > mesh.positions.len());
    assert_eq!(new.len(), mesh.indices.len());
    for (k, &v) in new.iter().enumerate() {
        let out = inst[0].positions[remap[v as usize] as usize];
        assert_eq!(out, inst[0].positions[mesh.indices[k] as usize]);
    }
    // Total texels close to the sphere's area in texels.
    let area = 4.0 * std::f64::consts::PI * 9.0 * 256.0;
    assert!(
        (p.texels as f64) > 0.8 * area && (p.texels as f64) < 1.3 * area,
        "{}",
        p.texels
    );
}

#[test]
fn authored_uvs_are_checked() {
    let good = [[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]];
    let s = settings();
    let source = |mesh: &TestMesh, tiled: bool| {
        let mut i = mesh.instance();
        i.tiled_by_material = tiled;
        let inst = [i];
        let plan = plan_atlases(&inst, &s);
        check_plan(&plan, &inst, 2);
        plan.instances[0].source
    };
    let made = UvSource::Generated;
    assert_eq!(
        source(&quad(1.0, 1.0, Some(good)), false),
        UvSource::Authored
    );
    assert_eq!(
        source(&quad(1.0, 1.0, None), false),
        made(GenerateReason::Missing)
    );
    assert_eq!(
        source(&quad(1.0, 1.0, Some(good)), true),
        made(GenerateReason::TiledByMaterial)
    );
    let mut outside = good;
    outside[2] = [1.2, 0.9];
    assert_eq!(
        source(&quad(1.0, 1.0, Some(outside)), false),
        made(GenerateReason::OutsideUnitSquare)
    );
    // Both triangles on the same UV triangle.
    let folded = [[0.1, 0.1], [0.9, 0.1], [0.1, 0.9], [0.9, 0.1]];
    assert_eq!(
        source(&quad(1.0, 1.0, Some(folded)), false),
        made(GenerateReason::Overlapping)
    );
    let mut short = quad(1.0, 1.0, Some(good));
    short.uv.as_mut().unwrap().pop();
    assert_eq!(source(&short, false), made(GenerateReason::WrongLength));
    let flat = [[0.5, 0.5]; 4];
    assert_eq!(
        source(&quad(1.0, 1.0, Some(flat)), false),
        made(GenerateReason::Degenerate)
    );
    // Two charts (separate quads) 0.88 texels apart at the resolution
    // in use (world 2 m², UV 0.28: sqrt(7.14) * 16 = 42.8, so 44
    // texels), then 8.8 texels apart.
    let two = |gap: f32| {
        let mut m = quad(1.0, 1.0, None);
        let other: Vec<DVec3> = m.positions.iter().map(|&p| p + DVec3::X * 5.0).collect();
        m.positions.extend(other);
        m.indices.extend_from_slice(&[4, 5, 6, 4, 6, 7]);
        let (a0, a1) = (0.05f32, 0.4f32);
        let (b0, b1) = (a1 + gap, a1 + gap + 0.35);
        m.uv = Some(vec![
            [a0, 0.05],
            [a1, 0.05],
            [a1, 0.45],
            [a0, 0.45],
            [b0, 0.05],
            [b1, 0.05],
            [b1, 0.45],
            [b0, 0.45],
        ]);
        m
    };
    assert_eq!(
        source(&two(0.02), false),
        made(GenerateReason::GutterTooSmall)
    );
    assert_eq!(source(&two(0.2), false), UvSource::Authored);
}

#[test]
fn instances_of_one_mesh_get_their_own_spaces() {
    let mesh = quad(
        1.0,
        1.0,
        Some([[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]]),
    );
    let inst = [mesh.instance(), mesh.moved(DVec3::new(0.0, 3.0, 0.0))];
    let plan = plan_atlases(&inst, &settings());
    check_plan(&plan, &inst, 2);
    let [a, b] = [&plan.instances[0], &plan.instances[1]];
    assert_eq!(
        (a.source, b.source),
        (UvSource::Authored, UvSource::Authored)
    );
    assert_eq!((a.space, b.space), (Some(0), Some(1)));
    assert_ne!(a.uv, b.uv);
    // Side: sqrt(1 / 0.64) * 16 = 20 texels; 0.8 of it covered.
    assert_eq!(a.texels, 16 * 16);
}

fn corridor_instances(c: &phong_corridor::Corridor, authored: bool) -> Vec<UvInstance<'_>> {
    c.meshes
        .iter()
        .map(|m| UvInstance {
            positions: m
                .positions
                .iter()
                .map(|p| DVec3::from(p.map(f64::from)))
                .collect(),
            indices: &m.indices,
            authored: authored.then_some(m.uv1.as_slice()),
            tiled_by_material: false,
        })
        .collect()
}

#[test]
fn corridor_authored_layout_is_one_space() {
    let c = phong_corridor::build();
    let inst = corridor_instances(&c, true);
    let plan = plan_atlases(&inst, &settings());
    check_plan(&plan, &inst, 2);
    for (p, m) in plan.instances.iter().zip(&c.meshes) {
        assert_eq!(p.source, UvSource::Authored, "{}", m.name);
        assert_eq!(p.space, Some(0), "{}", m.name);
        assert_eq!(p.atlas, 0);
        assert!(p.remap.is_none());
    }
    assert_eq!(plan.atlases.len(), 1);
    println!(
        "corridor, authored UVs: atlases {:?}, occupancy {:?}, texels {}",
        plan.atlases,
        plan.occupancy,
        plan.instances.iter().map(|p| p.texels).sum::<u64>()
    );
    assert!(plan.occupancy[0] > 0.4);
}

#[test]
fn corridor_generated_charts_pack_densely() {
    let c = phong_corridor::build();
    let inst = corridor_instances(&c, false);
    let plan = plan_atlases(&inst, &settings());
    check_plan(&plan, &inst, 2);
    for p in &plan.instances {
        assert_eq!(p.source, UvSource::Generated(GenerateReason::Missing));
    }
    println!(
        "corridor, generated UVs: atlases {:?}, occupancy {:?}, charts {}, texels {}",
        plan.atlases,
        plan.occupancy,
        plan.instances.iter().map(|p| p.charts).sum::<u32>(),
        plan.instances.iter().map(|p| p.texels).sum::<u64>()
    );
    assert_eq!(plan.atlases.len(), 1);
    assert!(plan.occupancy[0] >= 0.5, "occupancy {:?}", plan.occupancy);
    // Deterministic.
    assert_eq!(plan, plan_atlases(&inst, &settings()));
}

#[test]
fn planning_is_deterministic() {
    let meshes = [sphere(0.7, 24, 12), cube(true), quad(3.0, 0.5, None)];
    let inst: Vec<UvInstance> = meshes.iter().map(|m| m.instance()).collect();
    let a = plan_atlases(&inst, &settings());
    let b = plan_atlases(&inst, &settings());
    assert_eq!(a, b);
    check_plan(&a, &inst, 2);
}

#[test]
fn too_much_for_one_atlas_opens_more_and_scales_the_oversized() {
    let s = BakeSettings {
        max_atlas_size: 128,
        ..settings()
    };
    // Each 5 m x 5 m quad is 80² texels: one per 128² atlas.
    let mesh = quad(5.0, 5.0, None);
    let inst: Vec<UvInstance> = (0..3)
        .map(|k| mesh.moved(DVec3::new(0.0, k as f64, 0.0)))
        .collect();
    let plan = plan_atlases(&inst, &s);
    check_plan(&plan, &inst, 2);
    assert_eq!(plan.atlases, vec![[128, 128]; 3]);
    let atlases: Vec<u32> = plan.instances.iter().map(|p| p.atlas).collect();
    assert_eq!(atlases, vec![0, 1, 2]);
    // A 20 m quad (320 texels) does not fit 128 at all: scaled.
    let big = quad(20.0, 20.0, None);
    let inst = [big.instance()];
    let plan = plan_atlases(&inst, &s);
    check_plan(&plan, &inst, 2);
    assert_eq!(plan.atlases, vec![[128, 128]]);
    assert!(plan.instances[0].scale < 0.4);
}

#[test]
fn spiral_ramp_charts_never_overlap() {
    // A helical ramp with a gentle pitch: every normal is within the
    // chart angle, but a flat projection would overlap itself.
    let (turns, steps, r0, r1, pitch) = (2.0, 96, 1.0, 2.0, 0.3);
    let mut positions = Vec::new();
    for k in 0..=steps {
        let a = std::f64::consts::TAU * turns * k as f64 / steps as f64;
        let y = pitch * a / std::f64::consts::TAU;
        for r in [r0, r1] {
            positions.push(DVec3::new(r * a.cos(), y, r * a.sin()));
        }
    }
    let mut indices = Vec::new();
    for k in 0..steps as u32 {
        let (a, b, c, d) = (2 * k, 2 * k + 1, 2 * k + 3, 2 * k + 2);
        indices.extend_from_slice(&[a, c, b, a, d, c]);
    }
    let mesh = TestMesh {
        positions,
        indices,
        uv: None,
    };
    let inst = [mesh.instance()];
    let plan = plan_atlases(&inst, &settings());
    check_plan(&plan, &inst, 2);
    assert!(plan.instances[0].charts >= 2);
}
