//! Mesh primitives as triangle meshes: each glTF primitive's attributes and
//! indices become one [`MeshData`] (strips and fans as lists, face normals
//! where the file has none), validated, and shared between the nodes that
//! instance it.
//!
//! Data comes from the accessors (`accessors`); the meshes go to `nodes`,
//! which bakes undecomposable node matrices into them and puts each into a
//! [`GltfPrimitive`](super::GltfPrimitive).

use std::sync::Arc;

use glam::Vec3;
use gltf::accessor::{DataType, Dimensions};

use phong_core::components::{LightmapUv, MeshData};
use phong_core::mesh;

use super::GltfError;
use super::accessors::type_name;
use super::loader::{Loader, quoted};

/// The component types POSITION and NORMAL may have.
const F32_ONLY: [(DataType, bool); 1] = [(DataType::F32, false)];
/// The component types TEXCOORD_n and COLOR_0 may have: f32, or normalized
/// u8 or u16.
const UV_TYPES: [(DataType, bool); 3] = [
    (DataType::F32, false),
    (DataType::U8, true),
    (DataType::U16, true),
];

impl<'a> Loader<'a> {
    /// Builds (or reuses) the triangle mesh of one primitive.
    pub(super) fn primitive_mesh(
        &mut self,
        m: &gltf::Mesh<'_>,
        p: &gltf::Primitive<'_>,
    ) -> Result<Option<Arc<MeshData>>, GltfError> {
        if let Some(done) = self.meshes.get(&(m.index(), p.index())) {
            return Ok(Some(done.clone()));
        }
        let prim_at = format!(
            "mesh {}{}, primitive {}",
            m.index(),
            quoted(m.name()),
            p.index()
        );
        use gltf::mesh::Mode;
        let mode = p.mode();
        if matches!(
            mode,
            Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip
        ) {
            return Err(self.invalid(
                prim_at,
                format!("primitive mode {mode:?} is not supported (only triangles, triangle strips and triangle fans)"),
            ));
        }
        let Some(positions) = self.positions(p, &prim_at)? else {
            return Ok(None);
        };
        let n = positions.len();
        let normals = self.normals(p, &prim_at, n)?;
        let uv0 = self.uv(p, &prim_at, n, 0)?;
        let uv1 = self.uv(p, &prim_at, n, 1)?;
        let colors = self.colors(p, &prim_at, n)?;
        let order = self.vertex_order(p, &prim_at, n)?;
        let indices = match mode {
            Mode::TriangleStrip => strip_to_list(&order),
            Mode::TriangleFan => fan_to_list(&order),
            _ => order,
        };
        let has_normals = normals.is_some();
        // TEXCOORD_1 is offered as the lightmap layout; the baker checks it
        // (inside [0, 1], no overlaps, gutters) and generates charts when it
        // is not one.
        let lightmap_uv = uv1.as_ref().map(|_| LightmapUv::Uv1);
        let mut data = MeshData {
            positions,
            normals: normals.unwrap_or_else(|| vec![[0.0; 3]; n]),
            uv0: uv0.unwrap_or_else(|| vec![[0.0; 2]; n]),
            uv1,
            lightmap_uv,
            colors,
            indices,
        };
        let mesh_err = |source| GltfError::Mesh {
            file: self.file.clone(),
            at: prim_at.clone(),
            source,
        };
        data.validate().map_err(mesh_err)?;
        if !has_normals {
            data = mesh::with_face_normals(&data);
        }
        let data = Arc::new(data);
        self.meshes.insert((m.index(), p.index()), data.clone());
        Ok(Some(data))
    }

    /// POSITION; `None`, with a warning, when the primitive has none.
    fn positions(
        &self,
        p: &gltf::Primitive<'_>,
        prim_at: &str,
    ) -> Result<Option<Vec<[f32; 3]>>, GltfError> {
        let Some(pos) = p.get(&gltf::Semantic::Positions) else {
            log::warn!(
                "{}: {prim_at}: no POSITION attribute; primitive skipped (as the glTF spec recommends)",
                self.file
            );
            return Ok(None);
        };
        let positions: Vec<[f32; 3]> = self.attribute(
            &pos,
            &Self::accessor_at(&pos, prim_at, "POSITION"),
            &F32_ONLY,
        )?;
        Ok(Some(positions))
    }

    /// Checks that an attribute has the POSITION count `n`.
    fn check_count(
        &self,
        acc: &gltf::Accessor<'_>,
        prim_at: &str,
        n: usize,
        name: &str,
    ) -> Result<(), GltfError> {
        if acc.count() != n {
            Err(self.invalid(
                Self::accessor_at(acc, prim_at, name),
                format!("count {} differs from the POSITION count {n}", acc.count()),
            ))
        } else {
            Ok(())
        }
    }

    /// NORMAL, normalised, if the primitive has normals.
    fn normals(
        &self,
        p: &gltf::Primitive<'_>,
        prim_at: &str,
        n: usize,
    ) -> Result<Option<Vec<[f32; 3]>>, GltfError> {
        Ok(match p.get(&gltf::Semantic::Normals) {
            Some(a) => {
                self.check_count(&a, prim_at, n, "NORMAL")?;
                let v: Vec<[f32; 3]> =
                    self.attribute(&a, &Self::accessor_at(&a, prim_at, "NORMAL"), &F32_ONLY)?;
                Some(
                    v.into_iter()
                        .map(|x| Vec3::from(x).normalize_or_zero().to_array())
                        .collect::<Vec<_>>(),
                )
            }
            None => None,
        })
    }

    /// TEXCOORD_`set`, if the primitive has it.
    fn uv(
        &self,
        p: &gltf::Primitive<'_>,
        prim_at: &str,
        n: usize,
        set: u32,
    ) -> Result<Option<Vec<[f32; 2]>>, GltfError> {
        match p.get(&gltf::Semantic::TexCoords(set)) {
            Some(a) => {
                let name = format!("TEXCOORD_{set}");
                self.check_count(&a, prim_at, n, &name)?;
                Ok(Some(self.attribute(
                    &a,
                    &Self::accessor_at(&a, prim_at, &name),
                    &UV_TYPES,
                )?))
            }
            None => Ok(None),
        }
    }

    /// COLOR_0 (VEC3, given alpha 1, or VEC4), if the primitive has it.
    fn colors(
        &self,
        p: &gltf::Primitive<'_>,
        prim_at: &str,
        n: usize,
    ) -> Result<Option<Vec<[f32; 4]>>, GltfError> {
        Ok(match p.get(&gltf::Semantic::Colors(0)) {
            Some(a) => {
                self.check_count(&a, prim_at, n, "COLOR_0")?;
                let at = Self::accessor_at(&a, prim_at, "COLOR_0");
                match a.dimensions() {
                    Dimensions::Vec3 => Some(
                        self.attribute::<3>(&a, &at, &UV_TYPES)?
                            .into_iter()
                            .map(|c| [c[0], c[1], c[2], 1.0])
                            .collect(),
                    ),
                    Dimensions::Vec4 => Some(self.attribute::<4>(&a, &at, &UV_TYPES)?),
                    d => {
                        return Err(self.invalid(at, format!("type {d:?} is not VEC3 or VEC4")));
                    }
                }
            }
            None => None,
        })
    }

    /// The vertex order: the indices, each checked against the vertex count
    /// `n`, or `0..n` without them.
    fn vertex_order(
        &self,
        p: &gltf::Primitive<'_>,
        prim_at: &str,
        n: usize,
    ) -> Result<Vec<u32>, GltfError> {
        Ok(match p.indices() {
            Some(a) => {
                let at = Self::accessor_at(&a, prim_at, "indices");
                let ty = (a.data_type(), a.normalized());
                if !matches!(ty.0, DataType::U8 | DataType::U16 | DataType::U32)
                    || ty.1
                    || a.dimensions() != Dimensions::Scalar
                {
                    return Err(self.invalid(
                        at,
                        format!(
                            "indices must be unnormalized SCALAR u8, u16 or u32, not {:?} {}",
                            a.dimensions(),
                            type_name(ty)
                        ),
                    ));
                }
                let (v, _) = self.read_accessor(&a, &at)?;
                let mut out = Vec::with_capacity(v.len());
                for (k, &i) in v.iter().enumerate() {
                    if i as usize >= n {
                        return Err(self.invalid(
                            at,
                            format!("index {i} at position {k} is past the vertex count {n}"),
                        ));
                    }
                    out.push(i as u32);
                }
                out
            }
            None => {
                if n > u32::MAX as usize {
                    return Err(self.invalid(prim_at, "too many vertices"));
                }
                (0..n as u32).collect()
            }
        })
    }
}

/// The glTF TRIANGLE_STRIP order as a triangle list:
/// `(v_i, v_{i+1+i%2}, v_{i+2-i%2})`.
fn strip_to_list(v: &[u32]) -> Vec<u32> {
    let mut out = Vec::with_capacity(v.len().saturating_sub(2) * 3);
    for i in 0..v.len().saturating_sub(2) {
        out.extend_from_slice(&[v[i], v[i + 1 + i % 2], v[i + 2 - i % 2]]);
    }
    out
}

/// The glTF TRIANGLE_FAN order as a triangle list: `(v_{i+1}, v_{i+2}, v_0)`.
fn fan_to_list(v: &[u32]) -> Vec<u32> {
    let mut out = Vec::with_capacity(v.len().saturating_sub(2) * 3);
    for i in 0..v.len().saturating_sub(2) {
        out.extend_from_slice(&[v[i + 1], v[i + 2], v[0]]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gltf::load_gltf;
    use crate::gltf::test_support::*;
    use serde_json::json;
    use std::path::Path;

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn triangle_without_normals_gets_face_normals() {
        for variant in ["glTF", "glTF-Embedded"] {
            let scene = sample("Triangle", variant, "Triangle.gltf");
            let mesh = &scene.nodes[0].primitives[0].mesh.0;
            assert_eq!(mesh.positions.len(), 3);
            assert_eq!(mesh.normals.len(), 3);
            for n in &mesh.normals {
                assert!((Vec3::from(*n) - Vec3::Z).length() < 1e-6, "{n:?}");
            }
        }
    }

    #[test]
    fn strips_and_fans_become_lists_and_lines_are_rejected() {
        let mut doc = triangle_doc();
        // 3 vertices as a strip or fan: one triangle either way.
        for mode in [5, 6] {
            doc["meshes"][0]["primitives"][0]["mode"] = json!(mode);
            let scene = load_value(&doc).unwrap();
            assert_eq!(scene.nodes[0].primitives[0].mesh.0.indices.len(), 3);
        }
        assert_eq!(
            strip_to_list(&[0, 1, 2, 3, 4]),
            vec![0, 1, 2, 1, 3, 2, 2, 3, 4]
        );
        assert_eq!(fan_to_list(&[0, 1, 2, 3]), vec![1, 2, 0, 2, 3, 0]);
        for mode in [0, 1, 2, 3] {
            doc["meshes"][0]["primitives"][0]["mode"] = json!(mode);
            let e = load_err(&doc);
            assert!(
                e.contains("mesh 0 \"tri\", primitive 0") && e.contains("not supported"),
                "{e}"
            );
        }
    }

    #[test]
    fn texcoord_1_is_offered_as_the_lightmap_layout() {
        let corridor =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/corridor/corridor.gltf");
        let scene = load_gltf(&corridor).unwrap_or_else(|e| panic!("{e}"));
        let prims: Vec<_> = scene.nodes.iter().flat_map(|n| &n.primitives).collect();
        assert!(!prims.is_empty());
        for p in prims {
            let m = &p.mesh.0;
            assert!(m.uv1.is_some(), "{}", p.name);
            assert_eq!(m.lightmap_uv, Some(LightmapUv::Uv1), "{}", p.name);
            m.validate().unwrap();
        }
        // Without TEXCOORD_1 there is no lightmap layout (the baker
        // generates one).
        let scene = load_value(&triangle_doc()).unwrap();
        let m = &scene.nodes[0].primitives[0].mesh.0;
        assert_eq!((m.uv1.is_none(), m.lightmap_uv.is_none()), (true, true));
    }
}
