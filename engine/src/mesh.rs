//! Built-in primitives (plane, cube, UV sphere) and mesh validation.
//!
//! Data comes from scene files or hosts; it goes into [`Mesh`] components,
//! from which [`crate::gpu`] builds vertex buffers and [`crate::reference`]
//! rasterises. UVs have (0,0) at the texture's top-left, as in glTF.

use std::f32::consts::PI;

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
}
