//! An object's mesh: its primitive (plane, cube, sphere, cylinder) and its
//! `normals` option, checked into a [`MeshKey`] and a [`NormalsKey`] that
//! build the `MeshData`.
//!
//! Values come from `format`'s `MeshDef` and `NormalsDef`; once every
//! object is checked, [`Builder::meshes`] builds one mesh per distinct pair
//! (objects with the same primitive and option share it), validates it and
//! hands the objects' [`Mesh`]es to [`Builder::build`].

use std::collections::HashMap;
use std::sync::Arc;

use super::{Builder, ObjectParts};
use crate::scene::check::{At, rad};
use crate::scene::format::{MeshDef, NormalsDef, ObjectDef};
use crate::scene::{MAX_PLANE_SUBDIVISIONS, MAX_SPHERE_RINGS, MAX_SPHERE_SEGMENTS, SceneError};
use phong_core::components::{Mesh, MeshData};
use phong_core::mesh;

/// A validated primitive, usable as a sharing key.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub(super) enum MeshKey {
    Plane {
        size: u32,
        subdivisions: u32,
    },
    Cube {
        size: u32,
    },
    Sphere {
        radius: u32,
        segments: u32,
        rings: u32,
    },
    Cylinder {
        radius: u32,
        height: u32,
        segments: u32,
        rings: u32,
    },
}

/// A validated normals option, usable as a sharing key.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub(super) enum NormalsKey {
    Keep,
    Face,
    /// Crease angle in degrees, as f32 bits.
    Averaged {
        crease: u32,
    },
}

impl NormalsKey {
    fn apply(self, data: MeshData) -> MeshData {
        match self {
            NormalsKey::Keep => data,
            NormalsKey::Face => mesh::with_face_normals(&data),
            NormalsKey::Averaged { crease } => {
                mesh::with_averaged_normals(&data, rad(f32::from_bits(crease)))
            }
        }
    }
}

impl MeshKey {
    fn build(self) -> MeshData {
        match self {
            MeshKey::Plane { size, subdivisions } => {
                mesh::plane(f32::from_bits(size), subdivisions)
            }
            MeshKey::Cube { size } => mesh::cube(f32::from_bits(size)),
            MeshKey::Sphere {
                radius,
                segments,
                rings,
            } => mesh::uv_sphere(f32::from_bits(radius), segments, rings),
            MeshKey::Cylinder {
                radius,
                height,
                segments,
                rings,
            } => mesh::cylinder(
                f32::from_bits(radius),
                f32::from_bits(height),
                segments,
                rings,
            ),
        }
    }
}

impl Builder<'_> {
    /// The objects' meshes, in file order: built once per distinct
    /// primitive and normals option, each validated.
    pub(super) fn meshes(
        &self,
        objects: &[ObjectDef],
        object_parts: &[ObjectParts],
    ) -> Result<Vec<Mesh>, SceneError> {
        let mut meshes: HashMap<(MeshKey, NormalsKey), Arc<MeshData>> = HashMap::new();
        let mut object_meshes = Vec::with_capacity(object_parts.len());
        for (o, (key, _, _)) in objects.iter().zip(object_parts) {
            let data = match meshes.get(key) {
                Some(d) => d.clone(),
                None => {
                    let data = key.1.apply(key.0.build());
                    data.validate().map_err(|source| SceneError::Mesh {
                        file: self.file.to_string(),
                        object: o.name.clone(),
                        source,
                    })?;
                    let data = Arc::new(data);
                    meshes.insert(*key, data.clone());
                    data
                }
            };
            object_meshes.push(Mesh(data));
        }
        Ok(object_meshes)
    }

    pub(super) fn mesh(&self, at: &At<'_>, m: MeshDef) -> Result<MeshKey, SceneError> {
        let count = |field: &str, v: u32, lo: u32, hi: u32| {
            if v < lo || v > hi {
                Err(at.err(field, v, format!("must be in {lo}..={hi}")))
            } else {
                Ok(v)
            }
        };
        Ok(match m {
            MeshDef::Plane { size, subdivisions } => MeshKey::Plane {
                size: at.positive("mesh.size", size)?.to_bits(),
                subdivisions: count("mesh.subdivisions", subdivisions, 1, MAX_PLANE_SUBDIVISIONS)?,
            },
            MeshDef::Cube { size } => MeshKey::Cube {
                size: at.positive("mesh.size", size)?.to_bits(),
            },
            MeshDef::Sphere {
                radius,
                segments,
                rings,
            } => MeshKey::Sphere {
                radius: at.positive("mesh.radius", radius)?.to_bits(),
                segments: count("mesh.segments", segments, 3, MAX_SPHERE_SEGMENTS)?,
                rings: count("mesh.rings", rings, 2, MAX_SPHERE_RINGS)?,
            },
            MeshDef::Cylinder {
                radius,
                height,
                segments,
                rings,
            } => MeshKey::Cylinder {
                radius: at.positive("mesh.radius", radius)?.to_bits(),
                height: at.positive("mesh.height", height)?.to_bits(),
                segments: count("mesh.segments", segments, 3, MAX_SPHERE_SEGMENTS)?,
                rings: count("mesh.rings", rings, 1, MAX_PLANE_SUBDIVISIONS)?,
            },
        })
    }

    pub(super) fn normals(&self, at: &At<'_>, n: NormalsDef) -> Result<NormalsKey, SceneError> {
        Ok(match n {
            NormalsDef::Keep => NormalsKey::Keep,
            NormalsDef::Face => NormalsKey::Face,
            NormalsDef::Averaged { crease } => {
                let crease = at.finite32("normals.crease", crease)?;
                if !(crease > 0.0 && crease <= 180.0) {
                    return Err(at.err("normals.crease", crease, "must be in (0, 180] degrees"));
                }
                NormalsKey::Averaged {
                    crease: crease.to_bits(),
                }
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use glam::Vec3;

    use super::*;
    use crate::scene::test_support::*;

    #[test]
    fn rejects_sphere_segments_below_3() {
        assert_invalid(
            &object("mesh: Sphere(radius: 1, segments: 2)"),
            OBJ,
            "mesh.segments",
        );
    }

    #[test]
    fn rejects_sphere_rings_below_2() {
        assert_invalid(
            &object("mesh: Sphere(radius: 1, rings: 1)"),
            OBJ,
            "mesh.rings",
        );
    }

    #[test]
    fn a_cylinder_is_built_and_its_fields_checked() {
        let s = parse(
            "Scene(objects: [(name: \"pillar\", mesh: Cylinder(radius: 0.3, height: 4, segments: 16, rings: 6))])",
        )
        .unwrap();
        let m = &*s.objects[0].mesh.0;
        assert_eq!(m.positions.len(), 17 * 7 + 2 * 18);
        let top = m.positions.iter().map(|p| p[1]).fold(f32::MIN, f32::max);
        assert!((top - 2.0).abs() < 1e-6);
        for (field, text) in [
            ("mesh.radius", "mesh: Cylinder(radius: 0, height: 1)"),
            ("mesh.height", "mesh: Cylinder(radius: 1, height: -1)"),
            (
                "mesh.segments",
                "mesh: Cylinder(radius: 1, height: 1, segments: 2)",
            ),
            (
                "mesh.rings",
                "mesh: Cylinder(radius: 1, height: 1, rings: 0)",
            ),
        ] {
            assert_invalid(&object(text), OBJ, field);
        }
    }

    #[test]
    fn normals_option_is_applied_when_the_mesh_is_built() {
        let s = parse(
            "Scene(objects: [\
             (name: \"keep\", mesh: Cube(size: 1)), \
             (name: \"keep2\", mesh: Cube(size: 1), normals: Keep), \
             (name: \"flat\", mesh: Sphere(radius: 1, segments: 8, rings: 4), normals: Face), \
             (name: \"default\", mesh: Cube(size: 1), normals: Averaged()), \
             (name: \"blobby\", mesh: Cube(size: 1), normals: Averaged(crease: 120)), \
             (name: \"blobby2\", mesh: Cube(size: 1), normals: Averaged(crease: 120.0)), \
             (name: \"max\", mesh: Cube(size: 1), normals: Averaged(crease: 180))])",
        )
        .unwrap();
        let data = |i: usize| &*s.objects[i].mesh.0;
        assert_eq!(*data(0), mesh::cube(1.0));
        assert!(Arc::ptr_eq(&s.objects[0].mesh.0, &s.objects[1].mesh.0));
        assert_eq!(
            *data(2),
            mesh::with_face_normals(&mesh::uv_sphere(1.0, 8, 4))
        );
        assert_eq!(data(2).positions.len(), data(2).indices.len());
        // Averaged() uses the default crease; on a cube that keeps it flat.
        let default = mesh::with_averaged_normals(
            &mesh::cube(1.0),
            mesh::DEFAULT_CREASE_ANGLE_DEGREES.to_radians(),
        );
        assert_eq!(*data(3), default);
        assert_eq!(*data(3), mesh::cube(1.0));
        // Degrees in the file: 120 rounds every cube edge.
        let blobby = mesh::with_averaged_normals(&mesh::cube(1.0), 120f32.to_radians());
        assert_eq!(*data(4), blobby);
        assert_ne!(*data(4), mesh::cube(1.0));
        let n = Vec3::from(data(4).normals[0]);
        assert!(
            (n.abs() - Vec3::splat(1.0 / 3f32.sqrt())).length() < 1e-6,
            "{n}"
        );
        // Same primitive and option: shared; a different option: not.
        assert!(Arc::ptr_eq(&s.objects[4].mesh.0, &s.objects[5].mesh.0));
        assert!(!Arc::ptr_eq(&s.objects[0].mesh.0, &s.objects[3].mesh.0));
        assert!(!Arc::ptr_eq(&s.objects[4].mesh.0, &s.objects[6].mesh.0));
        assert_eq!(data(6).normals, data(4).normals);
    }

    #[test]
    fn rejects_crease_outside_0_180() {
        for crease in ["0", "-0", "-30", "180.5", "1000", "NaN", "inf"] {
            let m = assert_invalid(
                &object(&format!(
                    "mesh: Cube(size: 1), normals: Averaged(crease: {crease})"
                )),
                OBJ,
                "normals.crease",
            );
            assert!(m.contains("finite") || m.contains("(0, 180]"), "{m}");
        }
        // Not a normals option at all: a parse error.
        assert!(matches!(
            parse(&object("mesh: Cube(size: 1), normals: Smooth")),
            Err(SceneError::Parse { .. })
        ));
    }

    #[test]
    fn rejects_size_or_radius_not_positive() {
        assert_invalid(&object("mesh: Plane(size: 0)"), OBJ, "mesh.size");
        assert_invalid(&object("mesh: Cube(size: -1)"), OBJ, "mesh.size");
        assert_invalid(&object("mesh: Sphere(radius: 0)"), OBJ, "mesh.radius");
        assert_invalid(
            &object("mesh: Plane(size: 1, subdivisions: 0)"),
            OBJ,
            "mesh.subdivisions",
        );
    }
}
