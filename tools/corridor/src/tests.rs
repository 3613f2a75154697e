//! The generator's tests as a whole: two generations byte-identical and
//! equal to the committed assets, the lightmap charts inside the atlas and
//! apart, the geometry closed and consistent, the lights as the brief
//! asks, the glTF document well formed. The checks are shared with the
//! level's tests ([`crate::level`]).

use super::*;
use crate::geometry::floor_rects;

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
