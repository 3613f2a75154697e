//! Built-in primitives (plane, cube, UV sphere) and mesh validation.
//!
//! Data comes from scene files or hosts; it goes into [`Mesh`](crate::components::Mesh) components,
//! from which `phong_render` builds vertex buffers and `phong_reference`
//! rasterises. UVs have (0,0) at the texture's top-left, as in glTF.
//!
//! Normal generation (the lighting model's "Normals" rules): [`face_normal`]
//! is the normal of one counter-clockwise triangle, [`with_face_normals`]
//! gives a mesh the flat look, [`with_averaged_normals`] smooths it, with
//! corner-angle weighting and a crease angle that keeps sharp edges sharp.
//! Degenerate triangles never produce NaN.

use std::collections::HashMap;
use std::f32::consts::PI;

use glam::{DVec3, Vec3};
use thiserror::Error;

use crate::components::{LightmapUv, MeshData};

/// A mesh that cannot be drawn, with the offending field.
#[derive(Debug, Error, PartialEq)]
pub enum MeshError {
    /// An attribute has a different length than `positions`.
    #[error(
        "mesh attribute `{attribute}` has {len} entries, expected {expected} (one per position)"
    )]
    AttributeLength {
        /// Attribute name.
        attribute: &'static str,
        /// Its length.
        len: usize,
        /// The position count.
        expected: usize,
    },
    /// Index count is not a multiple of three.
    #[error("mesh `indices` has {0} entries, not a multiple of 3")]
    IndexCount(usize),
    /// An index points past the vertex count.
    #[error("mesh index {index} at position {at} is past the vertex count {count}")]
    IndexOutOfRange {
        /// The index value.
        index: u32,
        /// Where in the index list.
        at: usize,
        /// Vertex count.
        count: usize,
    },
    /// A non-finite value.
    #[error("mesh attribute `{attribute}` has a non-finite value at vertex {at}")]
    NonFinite {
        /// Attribute name.
        attribute: &'static str,
        /// Vertex index.
        at: usize,
    },
    /// No triangles.
    #[error("mesh has no triangles")]
    Empty,
}

impl MeshData {
    /// Checks lengths, index range and finiteness of every attribute.
    pub fn validate(&self) -> Result<(), MeshError> {
        let n = self.positions.len();
        let check_len = |attribute, len| {
            if len != n {
                Err(MeshError::AttributeLength {
                    attribute,
                    len,
                    expected: n,
                })
            } else {
                Ok(())
            }
        };
        check_len("normals", self.normals.len())?;
        check_len("uv0", self.uv0.len())?;
        if let Some(uv1) = &self.uv1 {
            check_len("uv1", uv1.len())?;
        }
        if let Some(LightmapUv::Own(uv)) = &self.lightmap_uv {
            check_len("lightmap_uv", uv.len())?;
        }
        if matches!(self.lightmap_uv, Some(LightmapUv::Uv1)) && self.uv1.is_none() {
            return Err(MeshError::AttributeLength {
                attribute: "uv1",
                len: 0,
                expected: n,
            });
        }
        if let Some(c) = &self.colors {
            check_len("colors", c.len())?;
        }
        if self.indices.is_empty() {
            return Err(MeshError::Empty);
        }
        if !self.indices.len().is_multiple_of(3) {
            return Err(MeshError::IndexCount(self.indices.len()));
        }
        if let Some((at, &index)) = self
            .indices
            .iter()
            .enumerate()
            .find(|&(_, &i)| i as usize >= n)
        {
            return Err(MeshError::IndexOutOfRange {
                index,
                at,
                count: n,
            });
        }
        fn finite<const K: usize>(
            attribute: &'static str,
            v: &[[f32; K]],
        ) -> Result<(), MeshError> {
            match v.iter().position(|a| a.iter().any(|x| !x.is_finite())) {
                Some(at) => Err(MeshError::NonFinite { attribute, at }),
                None => Ok(()),
            }
        }
        finite("positions", &self.positions)?;
        finite("normals", &self.normals)?;
        finite("uv0", &self.uv0)?;
        if let Some(uv1) = &self.uv1 {
            finite("uv1", uv1)?;
        }
        if let Some(c) = &self.colors {
            finite("colors", c)?;
        }
        Ok(())
    }

    /// Centre and radius of a sphere enclosing every position (local space).
    pub fn bounding_sphere(&self) -> ([f32; 3], f32) {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if self.positions.is_empty() {
            return ([0.0; 3], 0.0);
        }
        let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
        let r = self
            .positions
            .iter()
            .map(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt())
            .fold(0.0, f32::max);
        (c, r)
    }
}

/// A square plane in the XZ plane facing +Y, `size` metres on a side,
/// split into `subdivisions` x `subdivisions` quads (at least 1). UV (0,0)
/// is at (-x, -z).
pub fn plane(size: f32, subdivisions: u32) -> MeshData {
    let n = subdivisions.max(1);
    let mut m = MeshData::default();
    for j in 0..=n {
        for i in 0..=n {
            let u = i as f32 / n as f32;
            let v = j as f32 / n as f32;
            m.positions.push([(u - 0.5) * size, 0.0, (v - 0.5) * size]);
            m.normals.push([0.0, 1.0, 0.0]);
            m.uv0.push([u, v]);
        }
    }
    let row = n + 1;
    for j in 0..n {
        for i in 0..n {
            let a = j * row + i;
            let b = a + 1;
            let c = a + row;
            let d = c + 1;
            // Counter-clockwise seen from +Y.
            m.indices.extend_from_slice(&[a, c, b, b, c, d]);
        }
    }
    m
}

/// An axis-aligned cube of edge `size` centred on the origin, with face
/// normals (24 vertices) and a full 0..1 UV square per face.
pub fn cube(size: f32) -> MeshData {
    let h = size * 0.5;
    let mut m = MeshData::default();
    // (normal, u axis, v axis): u x v ... chosen so faces wind CCW outward.
    let faces: [([f32; 3], [f32; 3], [f32; 3]); 6] = [
        ([1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]),
        ([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]),
        ([0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]),
        ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]),
        ([0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]),
    ];
    for (nrm, u, v) in faces {
        let base = m.positions.len() as u32;
        for (su, sv) in [(-1.0f32, -1.0f32), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let p = [0, 1, 2].map(|k| (nrm[k] + su * u[k] + sv * v[k]) * h);
            m.positions.push(p);
            m.normals.push(nrm);
            m.uv0.push([(su + 1.0) * 0.5, (sv + 1.0) * 0.5]);
        }
        // Corners go (-,-), (+,-), (+,+), (-,+) in (u, v); v points down the
        // texture, so u x v = -normal and the CCW-outward order is reversed.
        m.indices
            .extend_from_slice(&[base, base + 2, base + 1, base, base + 3, base + 2]);
    }
    m
}

/// A UV sphere of `radius` with `segments` around the Y axis (>= 3) and
/// `rings` from pole to pole (>= 2). The seam at u = 0/1 duplicates vertices.
pub fn uv_sphere(radius: f32, segments: u32, rings: u32) -> MeshData {
    let segments = segments.max(3);
    let rings = rings.max(2);
    let mut m = MeshData::default();
    for r in 0..=rings {
        let v = r as f32 / rings as f32;
        let theta = v * PI; // from +Y (v = 0) to -Y (v = 1)
        for s in 0..=segments {
            let u = s as f32 / segments as f32;
            let phi = u * 2.0 * PI;
            let n = [
                theta.sin() * phi.cos(),
                theta.cos(),
                -theta.sin() * phi.sin(),
            ];
            m.positions.push(n.map(|x| x * radius));
            m.normals.push(n);
            m.uv0.push([u, v]);
        }
    }
    let row = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let a = r * row + s;
            let b = a + 1;
            let c = a + row;
            let d = c + 1;
            if r != 0 {
                m.indices.extend_from_slice(&[a, c, b]);
            }
            if r != rings - 1 {
                m.indices.extend_from_slice(&[b, c, d]);
            }
        }
    }
    m
}

/// A capped cylinder of `radius` and `height` along the Y axis, centred on
/// the origin: `segments` around (>= 3) and `rings` bands along the height
/// (>= 1) on the side, whose normals point straight out (smooth around,
/// the seam at u = 0/1 duplicated), and a flat disc at each end with its
/// own vertices (normals +Y and -Y: the rims stay sharp). Side UVs: u
/// around, v from the top down; cap UVs: the disc mapped onto the unit
/// square.
pub fn cylinder(radius: f32, height: f32, segments: u32, rings: u32) -> MeshData {
    let segments = segments.max(3);
    let rings = rings.max(1);
    let h = height * 0.5;
    let mut m = MeshData::default();
    let around = |s: u32| {
        let u = s as f32 / segments as f32;
        let phi = u * 2.0 * PI;
        (u, phi.cos(), -phi.sin())
    };
    for r in 0..=rings {
        let v = r as f32 / rings as f32;
        let y = h - v * height;
        for s in 0..=segments {
            let (u, x, z) = around(s);
            m.positions.push([x * radius, y, z * radius]);
            m.normals.push([x, 0.0, z]);
            m.uv0.push([u, v]);
        }
    }
    let row = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let a = r * row + s;
            let (b, c) = (a + 1, a + row);
            m.indices.extend_from_slice(&[a, c, b, b, c, c + 1]);
        }
    }
    // The caps: a centre and a rim each, fanned (counter-clockwise seen
    // from outside).
    for (y, ny) in [(h, 1.0f32), (-h, -1.0)] {
        let centre = m.positions.len() as u32;
        m.positions.push([0.0, y, 0.0]);
        m.normals.push([0.0, ny, 0.0]);
        m.uv0.push([0.5, 0.5]);
        for s in 0..=segments {
            let (_, x, z) = around(s);
            m.positions.push([x * radius, y, z * radius]);
            m.normals.push([0.0, ny, 0.0]);
            m.uv0.push([0.5 + 0.5 * x, 0.5 + 0.5 * z * ny]);
        }
        for s in 0..segments {
            let (a, b) = (centre + 1 + s, centre + 2 + s);
            if ny > 0.0 {
                m.indices.extend_from_slice(&[centre, a, b]);
            } else {
                m.indices.extend_from_slice(&[centre, b, a]);
            }
        }
    }
    m
}

// ---------------------------------------------------------------------------
// Normal generation
// ---------------------------------------------------------------------------

/// The default crease angle of [`with_averaged_normals`], in degrees (scene
/// files' `normals: Averaged()`): where two faces meet at a larger angle
/// than this, the edge stays sharp.
pub const DEFAULT_CREASE_ANGLE_DEGREES: f32 = 60.0;

/// A triangle whose height is at most this fraction of its scale (the larger
/// of its longest edge and its largest coordinate magnitude, so about 8 to 16
/// f32 ulps of its coordinates) has zero area.
const DEGENERATE_RELATIVE_HEIGHT: f64 = 1e-6;

/// Positions closer than this fraction of the mesh's largest coordinate
/// magnitude (per axis) are welded by [`with_averaged_normals`].
const WELD_RELATIVE_TOLERANCE: f64 = 1e-6;

/// The unit normal `normalize(cross(b - a, c - a))` of the triangle
/// `(a, b, c)`, which faces the side from which the corners run
/// counter-clockwise (the front face).
///
/// Returns `None` for a degenerate triangle: one whose height is at most a
/// millionth of the larger of its longest edge and its largest coordinate
/// magnitude (collinear or coincident corners, or rounding noise at f32
/// precision), and one with a non-finite corner. The cross product is taken in
/// f64, so tiny and huge (but finite) triangles keep their normal; the result
/// is never NaN.
pub fn face_normal(a: Vec3, b: Vec3, c: Vec3) -> Option<Vec3> {
    face_normal_f64(a.as_dvec3(), b.as_dvec3(), c.as_dvec3()).map(|n| n.as_vec3() + Vec3::ZERO)
}

fn face_normal_f64(a: DVec3, b: DVec3, c: DVec3) -> Option<DVec3> {
    let cross = (b - a).cross(c - a);
    let longest = (b - a).length().max((c - a).length()).max((c - b).length());
    let magnitude = a.abs().max(b.abs()).max(c.abs()).max_element();
    // |cross| = longest edge * height.
    let len = cross.length();
    let limit = DEGENERATE_RELATIVE_HEIGHT * longest.max(magnitude) * longest;
    // Written so that NaN and infinity fail the test.
    if len.is_finite() && len > limit {
        // `+ 0.0` turns -0.0 into +0.0, so equal normals have equal bits.
        Some(cross / len + DVec3::ZERO)
    } else {
        None
    }
}

/// The interior angle at `a` of the triangle `(a, b, c)`, radians.
fn corner_angle(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (e1, e2) = (b - a, c - a);
    e1.cross(e2).length().atan2(e1.dot(e2))
}

/// Copies every attribute except normals at the vertex indices `src`.
fn gather(mesh: &MeshData, src: &[u32]) -> MeshData {
    fn pick<T: Copy>(v: &[T], src: &[u32]) -> Vec<T> {
        src.iter().map(|&i| v[i as usize]).collect()
    }
    MeshData {
        positions: pick(&mesh.positions, src),
        normals: Vec::new(),
        uv0: pick(&mesh.uv0, src),
        uv1: mesh.uv1.as_ref().map(|v| pick(v, src)),
        lightmap_uv: mesh.lightmap_uv.as_ref().map(|l| match l {
            LightmapUv::Uv1 => LightmapUv::Uv1,
            LightmapUv::Own(v) => LightmapUv::Own(pick(v, src)),
        }),
        colors: mesh.colors.as_ref().map(|v| pick(v, src)),
        indices: Vec::new(),
    }
}

/// The mesh with flat shading: every triangle gets three vertices of its
/// own, all carrying its [`face_normal`]; positions, `uv0`, `uv1`, own
/// lightmap UVs and colours are copied per corner, and the indices become
/// `0, 1, 2, ...`. A degenerate triangle gets the zero normal (it covers no
/// pixels, and the shaders replace a zero normal by the face normal, then by
/// V), never NaN.
///
/// The input's normals are not read (they may be empty or zero). Trailing
/// indices that do not make a whole triangle are dropped.
///
/// # Panics
/// If an index is out of range or an attribute other than `normals` has
/// fewer entries than `positions`; meshes that pass [`MeshData::validate`]
/// never do.
pub fn with_face_normals(mesh: &MeshData) -> MeshData {
    let corners = &mesh.indices[..mesh.indices.len() / 3 * 3];
    let mut out = gather(mesh, corners);
    out.normals = corners
        .chunks_exact(3)
        .flat_map(|t| {
            let p = [0, 1, 2].map(|k| Vec3::from(mesh.positions[t[k] as usize]));
            [face_normal(p[0], p[1], p[2])
                .unwrap_or(Vec3::ZERO)
                .to_array(); 3]
        })
        .collect();
    out.indices = (0..corners.len() as u32).collect();
    out
}

/// Welds positions: returns, per vertex, the smallest vertex index of its
/// group. Finite positions within [`WELD_RELATIVE_TOLERANCE`] times the
/// largest coordinate magnitude of each other (on every axis) join one
/// group, transitively; non-finite positions stay alone.
fn weld_positions(positions: &[[f32; 3]]) -> Vec<u32> {
    let magnitude = positions
        .iter()
        .flatten()
        .filter(|x| x.is_finite())
        .fold(0.0f32, |m, x| m.max(x.abs()));
    // Never zero: with every position at the origin all of them weld.
    let tol = (magnitude as f64 * WELD_RELATIVE_TOLERANCE).max(f64::MIN_POSITIVE);
    let mut root: Vec<u32> = (0..positions.len() as u32).collect();
    fn find(root: &mut [u32], mut i: u32) -> u32 {
        while root[i as usize] != i {
            let up = root[root[i as usize] as usize];
            root[i as usize] = up;
            i = up;
        }
        i
    }
    let pos = |i: u32| Vec3::from(positions[i as usize]).as_dvec3();
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    for i in 0..positions.len() as u32 {
        let p = pos(i);
        if !p.is_finite() {
            continue;
        }
        let cell = (p / tol).floor().to_array().map(|x| x as i64);
        let mut seen_exactly = false;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let key = [cell[0] + dx, cell[1] + dy, cell[2] + dz];
                    let Some(list) = grid.get(&key) else {
                        continue;
                    };
                    for &j in list {
                        let q = pos(j);
                        if (p - q).abs().max_element() <= tol {
                            seen_exactly |= p == q;
                            let (a, b) = (find(&mut root, i), find(&mut root, j));
                            root[a.max(b) as usize] = a.min(b);
                        }
                    }
                }
            }
        }
        // A position already in the grid adds nothing to later searches.
        if !seen_exactly {
            grid.entry(cell).or_default().push(i);
        }
    }
    (0..positions.len() as u32)
        .map(|i| find(&mut root, i))
        .collect()
}

/// The mesh with smooth normals, edges sharper than the crease angle kept
/// sharp (the lighting model's "Normals" rules).
///
/// Vertices are welded by position: positions equal within a millionth of
/// the mesh's largest coordinate magnitude on every axis count as one (so
/// rounding differences at a UV seam or a pole still join; exactly equal
/// positions always do). The normal of each triangle corner is the
/// normalised sum, over the triangles around its welded position whose face
/// normal is within `crease_angle_radians` of this triangle's face normal
/// (the triangle itself always included), of their face normals weighted by
/// their corner angle at that position. Angle weighting makes the result
/// independent of how a face is split into triangles. Degenerate triangles
/// (see [`face_normal`]; also those with two corners welded together)
/// contribute nothing and get the zero normal themselves. Where the sum
/// cancels out (opposite faces within the crease), the corner takes its own
/// face normal. No normal is ever NaN.
///
/// A crease of pi or more smooths every edge; zero, a negative or a NaN
/// crease keeps every edge sharp (only coplanar neighbours with bitwise equal
/// face normals still join). [`DEFAULT_CREASE_ANGLE_DEGREES`] is the
/// customary value.
///
/// Corners that end up with the same original vertex and the same normal
/// share one output vertex, so UV seams and other attributes (`uv0`, `uv1`,
/// own lightmap UVs, colours) are preserved and the mesh stays indexed; a
/// sharp edge splits its vertices. Output vertices follow the order of the
/// original vertices they come from (a vertex split by a crease is
/// duplicated in place), so a mesh whose normals were already these comes
/// out unchanged; vertices no triangle uses are dropped. The input's normals
/// are not read, and trailing indices that do not make a whole triangle are
/// dropped.
///
/// # Panics
/// As [`with_face_normals`].
pub fn with_averaged_normals(mesh: &MeshData, crease_angle_radians: f32) -> MeshData {
    let n = mesh.positions.len();
    let tris: Vec<[u32; 3]> = mesh
        .indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .collect();
    let weld = weld_positions(&mesh.positions);
    let faces = face_normals_and_angles(mesh, &tris, &weld);
    let around = corners_around(n, &tris, &faces, &weld);

    let crease = if crease_angle_radians > 0.0 {
        crease_angle_radians as f64
    } else {
        0.0
    };
    let smooth_all = crease >= std::f64::consts::PI;
    let cos_crease = crease.cos();

    let normals = corner_normals(n, &tris, &faces, &weld, &around, smooth_all, cos_crease);
    vertices_in_order(mesh, &normals)
}

/// One non-degenerate triangle's face normal and its corner angles; `None`
/// for a degenerate one ([`with_averaged_normals`]'s first step).
type FaceAngles = Option<(DVec3, [f64; 3])>;

/// Face normal and corner angles of every non-degenerate triangle.
fn face_normals_and_angles(mesh: &MeshData, tris: &[[u32; 3]], weld: &[u32]) -> Vec<FaceAngles> {
    let pos = |i: u32| Vec3::from(mesh.positions[i as usize]).as_dvec3();
    tris.iter()
        .map(|t| {
            let w = t.map(|i| weld[i as usize]);
            if w[0] == w[1] || w[1] == w[2] || w[0] == w[2] {
                return None;
            }
            let [a, b, c] = t.map(pos);
            face_normal_f64(a, b, c).map(|nrm| {
                let angles = [
                    corner_angle(a, b, c),
                    corner_angle(b, c, a),
                    corner_angle(c, a, b),
                ];
                (nrm, angles)
            })
        })
        .collect()
}

/// The corners (triangle, corner) of non-degenerate triangles around each
/// welded position.
fn corners_around(
    n: usize,
    tris: &[[u32; 3]],
    faces: &[FaceAngles],
    weld: &[u32],
) -> Vec<Vec<(u32, u8)>> {
    let mut around: Vec<Vec<(u32, u8)>> = vec![Vec::new(); n];
    for (t, tri) in tris.iter().enumerate() {
        if faces[t].is_some() {
            for (k, &i) in tri.iter().enumerate() {
                around[weld[i as usize] as usize].push((t as u32, k as u8));
            }
        }
    }
    around
}

/// Each corner's normal, as one of the distinct normals of its original
/// vertex ([`corner_normals`]'s result).
struct CornerNormals {
    /// Per original vertex, its distinct normals.
    variants: Vec<Vec<[f32; 3]>>,
    /// Per corner (in index order), its original vertex and the slot of
    /// its normal in `variants`.
    corner_variant: Vec<(u32, usize)>,
}

/// Each corner's normal, as one of the distinct normals of its original
/// vertex.
fn corner_normals(
    n: usize,
    tris: &[[u32; 3]],
    faces: &[FaceAngles],
    weld: &[u32],
    around: &[Vec<(u32, u8)>],
    smooth_all: bool,
    cos_crease: f64,
) -> CornerNormals {
    let mut variants: Vec<Vec<[f32; 3]>> = vec![Vec::new(); n];
    let mut corner_variant: Vec<(u32, usize)> = Vec::with_capacity(tris.len() * 3);
    for (t, tri) in tris.iter().enumerate() {
        for &i in tri {
            let normal = match faces[t] {
                None => Vec3::ZERO,
                Some((own, _)) => {
                    let mut sum = DVec3::ZERO;
                    let mut weight = 0.0;
                    for &(u, k) in &around[weld[i as usize] as usize] {
                        let (other, angles) = faces[u as usize].expect("listed as non-degenerate");
                        if u as usize == t || smooth_all || own.dot(other) >= cos_crease {
                            sum += other * angles[k as usize];
                            weight += angles[k as usize];
                        }
                    }
                    let len = sum.length();
                    let nrm = if len > 1e-6 * weight { sum / len } else { own };
                    nrm.as_vec3() + Vec3::ZERO
                }
            };
            let normal = normal.to_array();
            let list = &mut variants[i as usize];
            let bits = |v: &[f32; 3]| v.map(f32::to_bits);
            let slot = match list.iter().position(|v| bits(v) == bits(&normal)) {
                Some(s) => s,
                None => {
                    list.push(normal);
                    list.len() - 1
                }
            };
            corner_variant.push((i, slot));
        }
    }
    CornerNormals {
        variants,
        corner_variant,
    }
}

/// Output vertices in the order of the original ones: each original
/// vertex once per distinct normal, and the triangles re-indexed to them.
fn vertices_in_order(mesh: &MeshData, corners: &CornerNormals) -> MeshData {
    let CornerNormals {
        variants,
        corner_variant,
    } = corners;
    let n = variants.len();
    let mut first = vec![0u32; n];
    let mut src = Vec::new();
    let mut normals = Vec::new();
    for (i, list) in variants.iter().enumerate() {
        first[i] = src.len() as u32;
        for v in list {
            src.push(i as u32);
            normals.push(*v);
        }
    }
    let mut out = gather(mesh, &src);
    out.normals = normals;
    out.indices = corner_variant
        .iter()
        .map(|&(i, slot)| first[i as usize] + slot as u32)
        .collect();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    /// Every triangle's geometric normal (CCW) agrees with its vertex normals.
    fn assert_outward(m: &MeshData) {
        m.validate().unwrap();
        for t in m.indices.chunks(3) {
            let p: Vec<Vec3> = t
                .iter()
                .map(|&i| Vec3::from(m.positions[i as usize]))
                .collect();
            let face = (p[1] - p[0]).cross(p[2] - p[0]);
            if face.length() < 1e-9 {
                continue;
            }
            let n: Vec3 = t.iter().map(|&i| Vec3::from(m.normals[i as usize])).sum();
            assert!(face.dot(n) > 0.0, "triangle {t:?} winds inward");
        }
    }

    #[test]
    fn primitives_wind_counter_clockwise_outward() {
        assert_outward(&plane(2.0, 3));
        assert_outward(&cube(1.0));
        assert_outward(&uv_sphere(1.0, 16, 8));
        assert_outward(&cylinder(0.5, 3.0, 12, 4));
        assert_outward(&cylinder(2.0, 0.1, 3, 1));
    }

    #[test]
    fn cylinder_is_closed_with_radial_sides_and_flat_caps() {
        let (r, h, segments, rings) = (0.4f32, 3.0f32, 24u32, 5u32);
        let m = cylinder(r, h, segments, rings);
        let side = ((segments + 1) * (rings + 1)) as usize;
        assert_eq!(m.positions.len(), side + 2 * (segments as usize + 2));
        assert_eq!(
            m.indices.len(),
            3 * (2 * segments * rings + 2 * segments) as usize
        );
        for (k, (p, n)) in m.positions.iter().zip(&m.normals).enumerate() {
            let (p, n) = (Vec3::from(*p), Vec3::from(*n));
            assert!((n.length() - 1.0).abs() < 1e-6, "vertex {k}");
            assert!(p.y.abs() <= h / 2.0 + 1e-6, "vertex {k} at {p}");
            if k < side {
                // On the side: at the radius, the normal straight out.
                assert!((p.with_y(0.0).length() - r).abs() < 1e-5, "vertex {k}");
                assert!((n - p.with_y(0.0) / r).length() < 1e-5, "vertex {k}");
            } else {
                assert_eq!(n.abs(), Vec3::Y, "cap vertex {k}");
                assert!((p.y.abs() - h / 2.0).abs() < 1e-6, "cap vertex {k}");
            }
        }
        // Closed: the side's area plus two discs, within the polygons'
        // shortfall from the circle.
        let area: f32 = m
            .indices
            .chunks(3)
            .map(|t| {
                let p: Vec<Vec3> = t
                    .iter()
                    .map(|&i| Vec3::from(m.positions[i as usize]))
                    .collect();
                0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length()
            })
            .sum();
        let exact = 2.0 * PI * r * h + 2.0 * PI * r * r;
        assert!(
            area < exact && area > 0.98 * exact,
            "{area} against {exact}"
        );
    }

    #[test]
    fn sphere_normals_are_unit_and_radial() {
        let m = uv_sphere(2.0, 12, 6);
        for (p, n) in m.positions.iter().zip(&m.normals) {
            let (p, n) = (Vec3::from(*p), Vec3::from(*n));
            assert!((n.length() - 1.0).abs() < 1e-5);
            assert!((p - n * 2.0).length() < 1e-5);
        }
    }

    #[test]
    fn validation_names_the_problem() {
        let mut m = cube(1.0);
        m.indices.push(999);
        m.indices.push(0);
        m.indices.push(1);
        assert!(matches!(
            m.validate(),
            Err(MeshError::IndexOutOfRange { index: 999, .. })
        ));
        let mut m = cube(1.0);
        m.positions[3][1] = f32::NAN;
        assert_eq!(
            m.validate(),
            Err(MeshError::NonFinite {
                attribute: "positions",
                at: 3
            })
        );
    }

    // --- normal generation ------------------------------------------------

    /// The normal each corner (entry of `indices`) ends up with.
    fn corner_normals(m: &MeshData) -> Vec<Vec3> {
        m.indices
            .iter()
            .map(|&i| Vec3::from(m.normals[i as usize]))
            .collect()
    }

    fn assert_finite(m: &MeshData) {
        m.validate().unwrap();
        assert!(m.normals.iter().flatten().all(|x| x.is_finite()));
    }

    fn stripped(mut m: MeshData) -> MeshData {
        m.normals.iter_mut().for_each(|n| *n = [0.0; 3]);
        m
    }

    fn crease(degrees: f32) -> f32 {
        degrees.to_radians()
    }

    #[test]
    fn face_normal_follows_the_winding_and_rejects_degenerate_triangles() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        assert_eq!(face_normal(a, b, c), Some(Vec3::Z));
        assert_eq!(face_normal(a, c, b), Some(-Vec3::Z));
        // Relative threshold: the size of the triangle does not matter...
        for s in [1e-30f32, 1e-6, 1e6, 1e30] {
            let n = face_normal(a * s, b * s, c * s).unwrap();
            assert!((n - Vec3::Z).length() < 1e-6, "scale {s}: {n}");
        }
        // ...nor, for a well-shaped triangle, where it is.
        let off = Vec3::new(1e3, -2e3, 5e2);
        let n = face_normal(a + off, b + off, c + off).unwrap();
        assert!((n - Vec3::Z).length() < 1e-3, "{n}");
        // Zero area: coincident or collinear corners, or a sliver whose
        // height is rounding noise.
        assert_eq!(face_normal(a, a, c), None);
        assert_eq!(face_normal(b, b, b), None);
        assert_eq!(face_normal(a, b, b * 2.0), None);
        assert_eq!(face_normal(a, b * 3.0, Vec3::new(1.0, 1e-8, 0.0)), None);
        assert_eq!(face_normal(a, b, Vec3::new(0.5, 1e-8, 0.0) * 1e20), None);
        // A triangle one ulp tall at 10 km is noise too.
        let far = Vec3::splat(1e4);
        assert_eq!(
            face_normal(far, far + Vec3::X * 1e-3, far + Vec3::Y * 1e-3),
            None
        );
        // Non-finite corners.
        assert_eq!(face_normal(a, b, Vec3::new(f32::NAN, 0.0, 0.0)), None);
        assert_eq!(face_normal(a, b, Vec3::new(0.0, f32::INFINITY, 0.0)), None);
        // No negative zeros: equal normals compare equal bit for bit.
        let n = face_normal(Vec3::ZERO, Vec3::X, Vec3::new(0.0, 0.0, -1.0)).unwrap();
        assert_eq!(
            n.to_array().map(f32::to_bits),
            Vec3::Y.to_array().map(f32::to_bits)
        );
    }

    #[test]
    fn face_normals_are_constant_per_triangle_and_copy_attributes() {
        let mut m = uv_sphere(1.0, 12, 6);
        let corners = m.indices.len();
        m.uv1 = Some(m.uv0.iter().map(|uv| [uv[1], uv[0]]).collect());
        m.lightmap_uv = Some(LightmapUv::Own(
            m.uv0.iter().map(|uv| [uv[0] * 0.5, uv[1]]).collect(),
        ));
        m.colors = Some(
            m.positions
                .iter()
                .map(|p| [p[0], p[1], p[2], 1.0])
                .collect(),
        );
        let f = with_face_normals(&m);
        assert_finite(&f);
        assert_eq!(f.positions.len(), corners);
        assert_eq!(f.indices, (0..corners as u32).collect::<Vec<_>>());
        let Some(LightmapUv::Own(lm_in)) = &m.lightmap_uv else {
            unreachable!()
        };
        let Some(LightmapUv::Own(lm_out)) = &f.lightmap_uv else {
            panic!("own lightmap UVs lost")
        };
        for (c, &i) in m.indices.iter().enumerate() {
            let i = i as usize;
            assert_eq!(f.positions[c], m.positions[i]);
            assert_eq!(f.uv0[c], m.uv0[i]);
            assert_eq!(f.uv1.as_ref().unwrap()[c], m.uv1.as_ref().unwrap()[i]);
            assert_eq!(lm_out[c], lm_in[i]);
            assert_eq!(f.colors.as_ref().unwrap()[c], m.colors.as_ref().unwrap()[i]);
        }
        for t in f.indices.chunks(3) {
            let p = [0, 1, 2].map(|k| Vec3::from(f.positions[t[k] as usize]));
            let want = face_normal(p[0], p[1], p[2]).expect("no degenerate sphere triangle");
            for &i in t {
                assert_eq!(Vec3::from(f.normals[i as usize]), want);
            }
            // Flat, not smooth: the sphere's own normals differ from it.
            assert!((Vec3::from(m.normals[m.indices[0] as usize]) - want).length() > 0.0);
            assert!(want.dot(p[0] + p[1] + p[2]) > 0.0, "points outward");
        }
        assert_outward(&f);
        // A Uv1 lightmap reference stays one.
        let mut m = cube(1.0);
        m.uv1 = Some(m.uv0.clone());
        m.lightmap_uv = Some(LightmapUv::Uv1);
        assert_eq!(with_face_normals(&m).lightmap_uv, Some(LightmapUv::Uv1));
        // Normals are not read: an empty normal list is fine.
        let mut m = cube(1.0);
        m.normals.clear();
        assert_finite(&with_face_normals(&m));
    }

    #[test]
    fn averaged_cube_with_default_crease_keeps_its_face_normals() {
        let c = cube(1.0);
        let m = with_averaged_normals(&stripped(c.clone()), crease(DEFAULT_CREASE_ANGLE_DEGREES));
        assert_eq!(m.positions.len(), 24);
        // Exactly the cube: same vertices in the same order, same normals.
        assert_eq!(m, c);
        // Just below 90 degrees every edge is still sharp.
        assert_eq!(with_averaged_normals(&c, crease(89.0)), c);
    }

    #[test]
    fn averaged_cube_above_90_degrees_is_blobby() {
        for degrees in [91.0, 120.0, 180.0] {
            let c = cube(2.0);
            let m = with_averaged_normals(&stripped(c.clone()), crease(degrees));
            assert_finite(&m);
            assert_eq!(m.positions.len(), 24, "crease {degrees}");
            let mut distinct = Vec::new();
            for (p, n) in m.positions.iter().zip(&m.normals) {
                // Angle weighting: each face meets the corner at 90 degrees
                // whether one or two of its triangles touch it (area or
                // plain averaging would tilt towards the split face).
                let want = Vec3::from(*p).signum() / 3f32.sqrt();
                let n = Vec3::from(*n);
                assert!((n - want).length() < 1e-6, "crease {degrees}: {n} at {p:?}");
                if !distinct.contains(&n.to_array().map(f32::to_bits)) {
                    distinct.push(n.to_array().map(f32::to_bits));
                }
            }
            assert_eq!(distinct.len(), 8, "crease {degrees}");
            // Seams preserved: the UVs are the cube's, vertex for vertex.
            assert_eq!(m.uv0, c.uv0);
            assert_eq!(m.indices, c.indices);
        }
    }

    #[test]
    fn averaged_normals_restore_a_stripped_sphere() {
        let s = uv_sphere(1.5, 32, 16);
        let m = with_averaged_normals(&stripped(s.clone()), crease(DEFAULT_CREASE_ANGLE_DEGREES));
        assert_finite(&m);
        // Still indexed, seam and poles included: one vertex per original
        // one in use (each pole row has one vertex no triangle uses).
        let mut used: Vec<u32> = s.indices.clone();
        used.sort_unstable();
        used.dedup();
        assert_eq!(used.len(), s.positions.len() - 2);
        assert_eq!(m.positions.len(), used.len());
        let uv: Vec<[f32; 2]> = used.iter().map(|&i| s.uv0[i as usize]).collect();
        assert_eq!(m.uv0, uv);
        for (p, n) in m.positions.iter().zip(&m.normals) {
            let radial = Vec3::from(*p).normalize();
            let n = Vec3::from(*n);
            assert!((n - radial).length() < 1e-2, "{n} at {p:?}");
        }
        // Welding is by position: the un-welded flat sphere smooths back too
        // (its vertices stay separate, but their normals agree again).
        let flat = with_face_normals(&s);
        let m = with_averaged_normals(&flat, crease(DEFAULT_CREASE_ANGLE_DEGREES));
        assert_eq!(m.positions.len(), flat.positions.len());
        for (p, n) in m.positions.iter().zip(&m.normals) {
            assert!((Vec3::from(*n) - Vec3::from(*p).normalize()).length() < 1e-2);
        }
    }

    #[test]
    fn a_sharp_edge_splits_vertices_and_a_soft_one_does_not() {
        // Two triangles meeting at 80 degrees along the shared edge (0, 1):
        // their face normals are 100 degrees apart.
        let (s, c) = (80f32.to_radians().sin(), 80f32.to_radians().cos());
        let m = MeshData {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.5, 1.0, 0.0],
                [0.5, c, s],
            ],
            normals: vec![[0.0; 3]; 4],
            uv0: vec![[0.0; 2]; 4],
            indices: vec![0, 1, 2, 1, 0, 3],
            ..MeshData::default()
        };
        let sharp = with_averaged_normals(&m, crease(60.0));
        assert_eq!(sharp.positions.len(), 6);
        let n = corner_normals(&sharp);
        assert!((n[0] - Vec3::Z).length() < 1e-6);
        assert!((n[1] - n[2]).length() < 1e-6 && (n[0] - n[1]).length() < 1e-6);
        assert!((n[3] - n[4]).length() < 1e-6 && (n[3] - n[5]).length() < 1e-6);
        assert!(n[0].dot(n[3]) < 0.0);
        let soft = with_averaged_normals(&m, crease(120.0));
        assert_eq!(soft.positions.len(), 4);
        assert_eq!(soft.indices, m.indices);
        let n = corner_normals(&soft);
        assert!((n[0] - n[4]).length() < 1e-6 && (n[1] - n[3]).length() < 1e-6);
    }

    #[test]
    fn degenerate_triangles_change_nothing_and_never_give_nan() {
        let base = stripped(uv_sphere(1.0, 8, 4));
        let triangles = base.indices.len();
        let mut m = base.clone();
        let (a, b, c) = (m.indices[4], m.indices[5], m.indices[6]);
        let (pa, pb) = (
            Vec3::from(m.positions[a as usize]),
            Vec3::from(m.positions[b as usize]),
        );
        let mid = m.positions.len() as u32;
        m.positions.push(((pa + pb) * 0.5).to_array());
        let twin = mid + 1;
        m.positions.push(m.positions[a as usize]);
        for _ in 0..2 {
            m.normals.push([0.0; 3]);
            m.uv0.push([0.5; 2]);
        }
        // Zero area (collinear), coincident vertices (shared index and a
        // twin at the same position), and a single repeated vertex.
        m.indices
            .extend_from_slice(&[a, mid, b, a, a, c, twin, a, c, b, b, b]);
        assert_eq!(face_normal(pa, (pa + pb) * 0.5, pb), None);

        let f = with_face_normals(&m);
        assert_finite(&f);
        assert_eq!(
            corner_normals(&f)[..triangles],
            corner_normals(&with_face_normals(&base))[..]
        );
        assert!(
            corner_normals(&f)[triangles..]
                .iter()
                .all(|n| *n == Vec3::ZERO)
        );

        for degrees in [DEFAULT_CREASE_ANGLE_DEGREES, 180.0] {
            let with = with_averaged_normals(&m, crease(degrees));
            let without = with_averaged_normals(&base, crease(degrees));
            assert_finite(&with);
            let (nw, nb) = (corner_normals(&with), corner_normals(&without));
            assert_eq!(nw[..triangles], nb[..]);
            assert!(nw[triangles..].iter().all(|n| *n == Vec3::ZERO));
            // The degenerate corners add zero-normal vertices, nothing else.
            for (c, &i) in with.indices[..triangles].iter().enumerate() {
                assert_eq!(
                    with.positions[i as usize],
                    without.positions[without.indices[c] as usize]
                );
            }
        }

        // A mesh of degenerate triangles only.
        let mut d = base.clone();
        d.indices = vec![a, a, b, a, mid.min(b), b];
        let avg = with_averaged_normals(&d, crease(60.0));
        assert!(avg.normals.iter().flatten().all(|x| *x == 0.0));
    }

    #[test]
    fn opposite_faces_within_the_crease_fall_back_to_the_face_normal() {
        // A double-sided sheet: two triangles on the same corners, opposite
        // windings; with crease 180 their normals cancel.
        let m = MeshData {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            normals: Vec::new(),
            uv0: vec![[0.0; 2]; 3],
            indices: vec![0, 1, 2, 0, 2, 1],
            ..MeshData::default()
        };
        let out = with_averaged_normals(&m, crease(180.0));
        assert_finite(&out);
        let n = corner_normals(&out);
        assert!(n[..3].iter().all(|n| (*n - Vec3::Z).length() < 1e-6));
        assert!(n[3..].iter().all(|n| (*n + Vec3::Z).length() < 1e-6));
    }

    #[test]
    fn averaged_normals_are_weighted_by_corner_angle_not_area() {
        // A fan around the origin: a small triangle facing +Z with a 90
        // degree corner there, and a large one facing +X with a 45 degree
        // corner there.
        let m = MeshData {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 5.0, 0.0],
                [0.0, 5.0, 5.0],
            ],
            normals: vec![[0.0; 3]; 5],
            uv0: vec![[0.0; 2]; 5],
            indices: vec![0, 1, 2, 0, 3, 4],
            ..MeshData::default()
        };
        assert_eq!(
            face_normal(Vec3::ZERO, Vec3::Y * 5.0, Vec3::new(0.0, 5.0, 5.0)),
            Some(Vec3::X)
        );
        let out = with_averaged_normals(&m, crease(180.0));
        let n = corner_normals(&out);
        assert_eq!(n[0], n[3], "the origin is one vertex");
        let angle = (Vec3::Z * 90f32.to_radians() + Vec3::X * 45f32.to_radians()).normalize();
        let area = (Vec3::Z * 0.5 + Vec3::X * 12.5).normalize();
        let plain = (Vec3::Z + Vec3::X).normalize();
        assert!((n[0] - angle).length() < 1e-6, "{} vs {angle}", n[0]);
        assert!((angle - area).length() > 0.5 && (angle - plain).length() > 0.2);
        // Elsewhere the two triangles do not meet.
        assert!((n[1] - Vec3::Z).length() < 1e-6 && (n[4] - Vec3::X).length() < 1e-6);
    }

    #[test]
    fn averaged_normals_keep_attributes_and_weld_near_equal_positions() {
        let mut m = stripped(cube(1.0));
        m.colors = Some((0..24).map(|i| [i as f32, 0.0, 0.0, 1.0]).collect());
        m.uv1 = Some(m.uv0.iter().map(|uv| [uv[1], uv[0]]).collect());
        m.lightmap_uv = Some(LightmapUv::Own(
            m.uv0.iter().map(|uv| [uv[0], 0.25]).collect(),
        ));
        // Move one corner by a rounding error: it still welds.
        m.positions[0][0] += 1e-7;
        let out = with_averaged_normals(&m, crease(180.0));
        assert_finite(&out);
        assert_eq!(out.positions.len(), 24);
        assert_eq!(out.colors, m.colors);
        assert_eq!(out.uv1, m.uv1);
        assert_eq!(out.lightmap_uv, m.lightmap_uv);
        let want = Vec3::from(m.positions[0]).signum() / 3f32.sqrt();
        assert!((Vec3::from(out.normals[0]) - want).length() < 1e-5);
        // Unused vertices are dropped.
        let mut m = cube(1.0);
        m.positions.push([9.0; 3]);
        m.normals.push([0.0; 3]);
        m.uv0.push([0.0; 2]);
        assert_eq!(with_averaged_normals(&m, crease(60.0)), cube(1.0));
    }
}
