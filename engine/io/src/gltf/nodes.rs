//! The node hierarchy: parents (one each, no cycles), the chosen scene's
//! roots, depth-first pre-order, and each node's transform (TRS or a
//! matrix, decomposed where it can be and baked into the mesh where not).
//!
//! Data comes from the document's nodes and scenes; each node gathers its
//! primitives (`meshes`, `materials`), camera (`cameras`) and light
//! (`lights`), and the list goes, as [`GltfNode`]s, to `load`, which puts it
//! into the [`GltfScene`](super::GltfScene).

use std::sync::Arc;

use glam::{DAffine3, DMat3, DQuat, DVec3};

use phong_core::components::{Mesh, MeshData, Transform};
use phong_core::mesh::MeshError;

use super::loader::{Loader, list, quoted};
use super::{GltfCamera, GltfError, GltfNode, GltfPrimitive, MAX_HIERARCHY_DEPTH};

impl<'a> Loader<'a> {
    /// The nodes of the chosen scene in pre-order, with hierarchy checks.
    pub(super) fn nodes(&mut self) -> Result<Vec<GltfNode>, GltfError> {
        let doc = self.doc;
        let count = doc.nodes().len();
        let parent = self.parents()?;
        self.check_acyclic(&parent)?;
        let roots = self.scene_roots(&parent)?;
        let all: Vec<gltf::Node<'_>> = doc.nodes().collect();
        let mut out: Vec<GltfNode> = Vec::with_capacity(count);
        // Depth-first pre-order: (node, parent slot, depth).
        let mut stack: Vec<(usize, Option<usize>, usize)> =
            roots.iter().rev().map(|&r| (r, None, 0)).collect();
        let mut active_camera = false;
        while let Some((i, parent_slot, depth)) = stack.pop() {
            let node = &all[i];
            let parent_world = parent_slot.map_or(DAffine3::IDENTITY, |p| out[p].world_from_local);
            let gltf_node =
                self.node(node, parent_slot, parent_world, depth, &mut active_camera)?;
            let slot = out.len();
            out.push(gltf_node);
            let children: Vec<usize> = node.children().map(|c| c.index()).collect();
            for &c in children.iter().rev() {
                stack.push((c, Some(slot), depth + 1));
            }
        }
        Ok(out)
    }

    /// Each node's parent: a node may have at most one, and may not be its
    /// own child.
    fn parents(&self) -> Result<Vec<Option<usize>>, GltfError> {
        let doc = self.doc;
        let count = doc.nodes().len();
        // Parents: each node may have at most one.
        let mut parent: Vec<Option<usize>> = vec![None; count];
        for node in doc.nodes() {
            for child in node.children() {
                let c = child.index();
                if c == node.index() {
                    return Err(self.invalid(
                        format!("node {c}{}", quoted(child.name())),
                        "is its own child (cyclic node hierarchy)",
                    ));
                }
                if let Some(p) = parent[c] {
                    return Err(self.invalid(
                        format!("node {c}{}", quoted(child.name())),
                        format!("has two parents (node {p} and node {}); glTF node hierarchies must be trees", node.index()),
                    ));
                }
                parent[c] = Some(node.index());
            }
        }
        Ok(parent)
    }

    /// Checks that the parent links have no cycle.
    fn check_acyclic(&self, parent: &[Option<usize>]) -> Result<(), GltfError> {
        let count = parent.len();
        // Cycles: walk up from every node; a walk that meets itself is a cycle.
        let mut state = vec![0u8; count]; // 0 unknown, 1 on the current walk, 2 done
        for start in 0..count {
            let mut path = Vec::new();
            let mut at = Some(start);
            while let Some(i) = at {
                match state[i] {
                    2 => break,
                    1 => {
                        return Err(self.invalid(
                            format!("node {i}"),
                            "is its own ancestor (cyclic node hierarchy)",
                        ));
                    }
                    _ => {
                        state[i] = 1;
                        path.push(i);
                        at = parent[i];
                    }
                }
            }
            for i in path {
                state[i] = 2;
            }
        }
        Ok(())
    }

    /// The root nodes of the chosen scene (the default scene, else the
    /// first; without scenes, every node without a parent): each without a
    /// parent and listed once.
    fn scene_roots(&self, parent: &[Option<usize>]) -> Result<Vec<usize>, GltfError> {
        let doc = self.doc;
        let count = parent.len();
        let roots: Vec<usize> = match doc.default_scene().or_else(|| doc.scenes().next()) {
            Some(scene) => {
                let mut r = Vec::new();
                // Listed already (a bitmap, not a search: scenes list
                // 100,000 roots).
                let mut listed = vec![false; count];
                for n in scene.nodes() {
                    if let Some(p) = parent[n.index()] {
                        return Err(self.invalid(
                            format!("scene {}{}", scene.index(), quoted(scene.name())),
                            format!(
                                "lists node {} as a root, but it is a child of node {p}",
                                n.index()
                            ),
                        ));
                    }
                    if std::mem::replace(&mut listed[n.index()], true) {
                        return Err(self.invalid(
                            format!("scene {}{}", scene.index(), quoted(scene.name())),
                            format!("lists node {} twice", n.index()),
                        ));
                    }
                    r.push(n.index());
                }
                r
            }
            None => (0..count).filter(|&i| parent[i].is_none()).collect(),
        };
        Ok(roots)
    }

    /// One node, `depth` levels below its scene's root: its transform (under
    /// `parent_world`), primitives, camera (active if it is the first one,
    /// which `active_camera` records) and light.
    fn node(
        &mut self,
        node: &gltf::Node<'_>,
        parent_slot: Option<usize>,
        parent_world: DAffine3,
        depth: usize,
        active_camera: &mut bool,
    ) -> Result<GltfNode, GltfError> {
        let i = node.index();
        let at = format!("node {i}{}", quoted(node.name()));
        if depth >= MAX_HIERARCHY_DEPTH {
            return Err(self.invalid(
                at,
                format!("node hierarchy deeper than {MAX_HIERARCHY_DEPTH} levels"),
            ));
        }
        let (transform, bake) = self.node_transform(node, &at)?;
        if bake.is_some()
            && (node.children().len() > 0 || node.camera().is_some() || node.light().is_some())
        {
            return Err(self.invalid(
                at,
                "matrix is not decomposable into translation, rotation and scale (shear or zero scale); \
                 it can only be baked into the mesh of a node without children, camera or light",
            ));
        }
        let world_from_local = parent_world * transform.to_affine();
        let primitives = self.node_primitives(node, &at, bake.as_ref())?;
        let camera = match node.camera() {
            Some(c) => {
                let mut camera = self.camera(&c, &at)?;
                camera.active = !*active_camera;
                *active_camera = true;
                Some(GltfCamera {
                    gltf_index: c.index(),
                    camera,
                })
            }
            None => None,
        };
        let light = match node.light() {
            Some(l) => Some(self.light(&l, &at)?),
            None => None,
        };
        Ok(GltfNode {
            gltf_index: i,
            name: node
                .name()
                .map_or_else(|| format!("node {i}"), str::to_string),
            parent: parent_slot,
            transform,
            world_from_local,
            primitives,
            camera,
            light,
        })
    }

    /// The node's mesh primitives, in file order (a primitive without
    /// positions is skipped).
    fn node_primitives(
        &mut self,
        node: &gltf::Node<'_>,
        at: &str,
        bake: Option<&DMat3>,
    ) -> Result<Vec<GltfPrimitive>, GltfError> {
        let mut primitives = Vec::with_capacity(node.mesh().map_or(0, |m| m.primitives().len()));
        if let Some(m) = node.mesh() {
            for p in m.primitives() {
                if let Some(primitive) = self.primitive(&m, &p, at, bake)? {
                    primitives.push(primitive);
                }
            }
        }
        Ok(primitives)
    }

    /// One primitive of a node's mesh: its mesh (with `bake`, the node's
    /// undecomposable matrix, applied, and TEXCOORD_0 standing in for a
    /// missing TEXCOORD_1 that the material reads) and its material.
    fn primitive(
        &mut self,
        m: &gltf::Mesh<'_>,
        p: &gltf::Primitive<'_>,
        at: &str,
        bake: Option<&DMat3>,
    ) -> Result<Option<GltfPrimitive>, GltfError> {
        let Some(data) = self.primitive_mesh(m, p)? else {
            return Ok(None);
        };
        let prim_at = format!(
            "{at}: mesh {}{}, primitive {}",
            m.index(),
            quoted(m.name()),
            p.index()
        );
        let data = match bake {
            Some(linear) => {
                Arc::new(
                    bake_linear(&data, linear).map_err(|source| GltfError::Mesh {
                        file: self.file.clone(),
                        at: prim_at.clone(),
                        source,
                    })?,
                )
            }
            None => data,
        };
        let material = self.material(&p.material())?;
        let uses_uv1 = [
            &material.diffuse_map,
            &material.specular_map,
            &material.emission_map,
        ]
        .iter()
        .any(|t| t.as_ref().is_some_and(|t| t.uv_set == 1));
        let data = if uses_uv1 && data.uv1.is_none() {
            log::warn!(
                "{}: {prim_at}: material reads TEXCOORD_1, which the primitive lacks; using TEXCOORD_0",
                self.file
            );
            let mut d = (*data).clone();
            d.uv1 = Some(d.uv0.clone());
            Arc::new(d)
        } else {
            data
        };
        Ok(Some(GltfPrimitive {
            name: format!(
                "{}/primitive {}",
                m.name()
                    .map_or_else(|| format!("mesh {}", m.index()), str::to_string),
                p.index()
            ),
            mesh: Mesh(data),
            material,
            material_index: p.material().index(),
            material_name: p.material().name().map(str::to_string),
        }))
    }

    /// The node's local transform; `Some(linear)` when a matrix could not be
    /// decomposed and its linear part must be baked into the mesh.
    fn node_transform(
        &self,
        node: &gltf::Node<'_>,
        at: &str,
    ) -> Result<(Transform, Option<DMat3>), GltfError> {
        match node.transform() {
            gltf::scene::Transform::Decomposed {
                translation,
                rotation,
                scale,
            } => {
                if !translation
                    .iter()
                    .chain(&rotation)
                    .chain(&scale)
                    .all(|x| x.is_finite())
                {
                    return Err(self.invalid(at, "translation, rotation and scale must be finite"));
                }
                let q = DQuat::from_array(rotation.map(f64::from));
                if q.length() < 1e-6 {
                    return Err(self.invalid(
                        at,
                        format!("rotation {} is not a unit quaternion", list(&rotation)),
                    ));
                }
                Ok((
                    Transform {
                        translation: DVec3::from(translation.map(f64::from)),
                        rotation: q.normalize(),
                        scale: DVec3::from(scale.map(f64::from)),
                    },
                    None,
                ))
            }
            gltf::scene::Transform::Matrix { matrix } => {
                let m: Vec<f64> = matrix.iter().flatten().map(|&x| x as f64).collect();
                if m.iter().any(|x| !x.is_finite()) {
                    return Err(self.invalid(at, "matrix must be finite"));
                }
                if m[3] != 0.0 || m[7] != 0.0 || m[11] != 0.0 || m[15] != 1.0 {
                    return Err(self.invalid(
                        at,
                        "matrix is not affine (its bottom row must be 0, 0, 0, 1)",
                    ));
                }
                let linear = DMat3::from_cols(
                    DVec3::new(m[0], m[1], m[2]),
                    DVec3::new(m[4], m[5], m[6]),
                    DVec3::new(m[8], m[9], m[10]),
                );
                let translation = DVec3::new(m[12], m[13], m[14]);
                match decompose(&linear) {
                    Some((rotation, scale)) => Ok((
                        Transform {
                            translation,
                            rotation,
                            scale,
                        },
                        None,
                    )),
                    None => Ok((Transform::from_translation(translation), Some(linear))),
                }
            }
        }
    }
}

/// `linear = R * diag(scale)`, with R a rotation; None when the columns are
/// not orthogonal (shear) or one is (nearly) zero. A negative determinant
/// becomes a negative z scale.
pub fn decompose(linear: &DMat3) -> Option<(DQuat, DVec3)> {
    let cols = [linear.x_axis, linear.y_axis, linear.z_axis];
    let mut s = cols.map(|c| c.length());
    let max = s.iter().cloned().fold(0.0, f64::max);
    if max.is_nan() || max <= 0.0 || s.iter().any(|&x| x <= 1e-9 * max) {
        return None;
    }
    if linear.determinant() < 0.0 {
        s[2] = -s[2];
    }
    let r = DMat3::from_cols(cols[0] / s[0], cols[1] / s[1], cols[2] / s[2]);
    let e = r.transpose() * r - DMat3::IDENTITY;
    let err = e
        .x_axis
        .abs()
        .max(e.y_axis.abs())
        .max(e.z_axis.abs())
        .max_element();
    if err > 1e-4 {
        return None;
    }
    Some((DQuat::from_mat3(&r).normalize(), DVec3::from(s)))
}

/// Applies a linear map to a mesh's positions (and its inverse transpose to
/// the normals), flipping the winding when the determinant is negative so
/// that front faces stay front faces.
fn bake_linear(data: &MeshData, linear: &DMat3) -> Result<MeshData, MeshError> {
    let mut out = data.clone();
    for p in &mut out.positions {
        *p = (*linear * DVec3::from(p.map(f64::from)))
            .as_vec3()
            .to_array();
    }
    let det = linear.determinant();
    // The cofactor matrix is det * inverse-transpose; it also exists for a
    // singular matrix. Scaled by sign(det) it points the right way.
    let cof = DMat3::from_cols(
        linear.y_axis.cross(linear.z_axis),
        linear.z_axis.cross(linear.x_axis),
        linear.x_axis.cross(linear.y_axis),
    ) * det.signum();
    for n in &mut out.normals {
        let v = cof * DVec3::from(n.map(f64::from));
        *n = v.normalize_or_zero().as_vec3().to_array();
    }
    if det < 0.0 {
        for t in out.indices.chunks_exact_mut(3) {
            t.swap(1, 2);
        }
    }
    out.validate()?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gltf::SpawnOptions;
    use crate::gltf::test_support::*;
    use bevy_ecs::prelude::*;
    use glam::Vec3;
    use phong_core::components::GlobalTransform;
    use serde_json::json;

    #[test]
    fn negative_scale_keeps_its_determinant_sign() {
        let mut doc = triangle_doc();
        doc["nodes"] = json!([
            {"name": "mirror", "scale": [-1, 2, 1], "children": [1]},
            {"name": "m", "mesh": 0, "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -3, 0, 5, 0, 0, 1]}
        ]);
        let scene = load_value(&doc).unwrap();
        let m = &scene.nodes[1];
        assert!((m.transform.scale - DVec3::new(1.0, 1.0, -3.0)).length() < 1e-9);
        assert_eq!(m.transform.translation, DVec3::new(5.0, 0.0, 0.0));
        let mut world = World::new();
        let spawned = scene.spawn(&mut world, &SpawnOptions::default());
        propagate(&mut world);
        let det = |e: Entity| {
            world
                .get::<GlobalTransform>(e)
                .unwrap()
                .0
                .matrix3
                .determinant()
        };
        assert!(det(spawned.nodes[0]) < 0.0);
        // Two mirrors: positive again, and the matrix child alone is negative.
        assert!(det(spawned.nodes[1]) > 0.0);
        assert!((det(spawned.primitives[0]) - 6.0).abs() < 1e-9);
        let g = world.get::<GlobalTransform>(spawned.nodes[1]).unwrap().0;
        assert!((g.translation - DVec3::new(-5.0, 0.0, 0.0)).length() < 1e-9);
    }

    #[test]
    fn shear_matrix_is_baked_into_a_leaf_mesh_and_rejected_with_children() {
        let mut doc = triangle_doc();
        // x' = x + y (shear), mirrored in z.
        doc["nodes"] =
            json!([{"mesh": 0, "matrix": [1, 0, 0, 0, 1, 1, 0, 0, 0, 0, -1, 0, 0, 0, 2, 1]}]);
        let scene = load_value(&doc).unwrap();
        let n = &scene.nodes[0];
        assert_eq!(
            n.transform,
            Transform::from_translation(DVec3::new(0.0, 0.0, 2.0))
        );
        let mesh = &n.primitives[0].mesh.0;
        assert_eq!(mesh.positions[2], [1.0, 1.0, 0.0]);
        // The mirror flipped the winding; normals still face the mirrored +Z.
        assert_eq!(&mesh.indices[..3], &[0, 2, 1]);
        for v in &mesh.normals {
            assert!((Vec3::from(*v) - Vec3::NEG_Z).length() < 1e-6, "{v:?}");
        }
        doc["nodes"][0]["children"] = json!([1]);
        doc["nodes"]
            .as_array_mut()
            .unwrap()
            .push(json!({"name": "child"}));
        let e = load_err(&doc);
        assert!(
            e.contains("node 0") && e.contains("not decomposable"),
            "{e}"
        );
    }
}
