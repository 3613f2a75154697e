//! Checks of single values: [`At`] names the item a value belongs to and
//! turns a bad value into a [`SceneError::Invalid`] naming file, item and
//! field; its methods check numbers, colours, directions, names and
//! transforms.
//!
//! Values come from the serde types of `format`, as written; they go back
//! to `build` checked and converted (degrees to radians, rotations to
//! quaternions, directions normalised), or as the error.

use std::fmt;

use glam::{DQuat, DVec3, Vec3};

use super::SceneError;
use super::format::{Arr, D3, F3, RotationDef, TransformDef};
use phong_core::components::Transform;
use phong_core::validate;
use phong_core::validate::MIN_DIRECTION_LENGTH;

/// Formats a list of numbers as written in files: `[1, 0.5, -2]`.
pub(super) fn list<T: fmt::Display>(v: &[T]) -> String {
    let parts: Vec<String> = v.iter().map(|x| x.to_string()).collect();
    format!("[{}]", parts.join(", "))
}

/// Degrees to radians for an f32 angle, via f64.
pub(super) fn rad(deg: f32) -> f32 {
    (deg as f64).to_radians() as f32
}

/// Names the item values belong to, for error messages.
pub(super) struct At<'a> {
    pub(super) file: &'a str,
    pub(super) item: String,
}

impl At<'_> {
    pub(super) fn err(
        &self,
        field: &str,
        value: impl fmt::Display,
        reason: impl Into<String>,
    ) -> SceneError {
        SceneError::Invalid {
            file: self.file.to_string(),
            item: self.item.clone(),
            field: field.to_string(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// A broken component rule, named as the scene format names the field.
    pub(super) fn invalid(&self, e: validate::Invalid) -> SceneError {
        let field = match e.field {
            "attenuation.constant" => "attenuation.kc",
            "attenuation.linear" => "attenuation.kl",
            "attenuation.quadratic" => "attenuation.kq",
            f => f,
        };
        let value = match e.field {
            "attenuation" => "(kc: 0, kl: 0, kq: 0)".to_string(),
            _ => e.value,
        };
        self.err(field, value, e.reason)
    }

    pub(super) fn finite32(&self, field: &str, v: f32) -> Result<f32, SceneError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(field, v, "must be a finite number"))
        }
    }

    pub(super) fn finite64(&self, field: &str, v: f64) -> Result<f64, SceneError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(field, v, "must be a finite number"))
        }
    }

    pub(super) fn vec32<const N: usize>(
        &self,
        field: &str,
        v: Arr<f32, N>,
    ) -> Result<[f32; N], SceneError> {
        if v.0.iter().all(|x| x.is_finite()) {
            Ok(v.0)
        } else {
            Err(self.err(field, list(&v.0), "every component must be a finite number"))
        }
    }

    pub(super) fn vec64(&self, field: &str, v: D3) -> Result<DVec3, SceneError> {
        if v.0.iter().all(|x| x.is_finite()) {
            Ok(DVec3::from_array(v.0))
        } else {
            Err(self.err(field, list(&v.0), "every component must be a finite number"))
        }
    }

    /// A linear RGB colour: finite, every channel >= 0.
    pub(super) fn colour(&self, field: &str, v: F3) -> Result<Vec3, SceneError> {
        let c = self.vec32(field, v)?;
        if c.iter().any(|&x| x < 0.0) {
            return Err(self.err(field, list(&c), "colour channels must be >= 0"));
        }
        Ok(Vec3::from_array(c))
    }

    /// A finite value > 0.
    pub(super) fn positive(&self, field: &str, v: f32) -> Result<f32, SceneError> {
        let v = self.finite32(field, v)?;
        if v <= 0.0 {
            return Err(self.err(field, v, "must be > 0"));
        }
        Ok(v)
    }

    /// A direction: finite and not zero-length; returned normalised.
    pub(super) fn direction(&self, field: &str, v: F3) -> Result<Vec3, SceneError> {
        let d = self.vec32(field, v)?;
        let d64 = DVec3::new(d[0] as f64, d[1] as f64, d[2] as f64);
        if d64.length() < MIN_DIRECTION_LENGTH {
            return Err(self.err(field, list(&d), "direction must not be zero-length"));
        }
        Ok((d64 / d64.length()).as_vec3())
    }

    pub(super) fn name_ok(&self, field: &str, name: &str) -> Result<(), SceneError> {
        if name.is_empty() {
            return Err(self.err(field, "\"\"", "must not be empty"));
        }
        Ok(())
    }

    /// A transform; `field` is the path of the transform itself.
    pub(super) fn transform(&self, field: &str, t: &TransformDef) -> Result<Transform, SceneError> {
        let translation = self.vec64(&format!("{field}.translation"), t.translation)?;
        let scale = self.vec64(&format!("{field}.scale"), t.scale)?;
        if scale.to_array().contains(&0.0) {
            return Err(self.err(
                &format!("{field}.scale"),
                list(&t.scale.0),
                "scale components must be non-zero",
            ));
        }
        let rotation = self.rotation(&format!("{field}.rotation"), &t.rotation, translation)?;
        Ok(Transform {
            translation,
            rotation,
            scale,
        })
    }

    pub(super) fn rotation(
        &self,
        field: &str,
        r: &RotationDef,
        from: DVec3,
    ) -> Result<DQuat, SceneError> {
        match *r {
            RotationDef::Euler(x, y, z) => {
                let [x, y, z] = self
                    .vec64(field, Arr([x, y, z]))
                    .map_err(|_| {
                        self.err(
                            field,
                            format!("Euler({x}, {y}, {z})"),
                            "every angle must be a finite number",
                        )
                    })?
                    .to_array();
                Ok(DQuat::from_rotation_z(z.to_radians())
                    * DQuat::from_rotation_y(y.to_radians())
                    * DQuat::from_rotation_x(x.to_radians()))
            }
            RotationDef::Quat(x, y, z, w) => {
                let q = [x, y, z, w];
                let shown = format!("Quat({x}, {y}, {z}, {w})");
                if !q.iter().all(|v| v.is_finite()) {
                    return Err(self.err(field, shown, "every component must be a finite number"));
                }
                let q = DQuat::from_xyzw(x, y, z, w);
                if q.length() < MIN_DIRECTION_LENGTH {
                    return Err(self.err(field, shown, "quaternion must not be zero-length"));
                }
                Ok(q.normalize())
            }
            RotationDef::LookAt { target, up } => {
                let target_v = self.vec64(&format!("{field}.target"), target)?;
                let up_v = self.vec64(&format!("{field}.up"), up)?;
                self.look_at(
                    &format!("{field}.target"),
                    &format!("{field}.up"),
                    from,
                    target_v,
                    target,
                    up_v,
                    up,
                )
            }
        }
    }

    /// The rotation of [`Transform::looking_at`], with the degenerate cases
    /// rejected instead of patched.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn look_at(
        &self,
        target_field: &str,
        up_field: &str,
        from: DVec3,
        target: DVec3,
        target_raw: D3,
        up: DVec3,
        up_raw: D3,
    ) -> Result<DQuat, SceneError> {
        let forward = target - from;
        if forward.length() < MIN_DIRECTION_LENGTH {
            return Err(self.err(
                target_field,
                list(&target_raw.0),
                "look-at target must differ from the position",
            ));
        }
        if up.length() < MIN_DIRECTION_LENGTH {
            return Err(self.err(up_field, list(&up_raw.0), "up must not be zero-length"));
        }
        if forward.normalize().cross(up.normalize()).length() < MIN_DIRECTION_LENGTH {
            return Err(self.err(
                up_field,
                list(&up_raw.0),
                "up must not be parallel to the viewing direction",
            ));
        }
        Ok(Transform::from_translation(from)
            .looking_at(target, up)
            .rotation)
    }
}

#[cfg(test)]
mod tests {
    use glam::DVec3;

    use crate::scene::test_support::*;

    #[test]
    fn euler_and_look_at_rotations() {
        let s = parse(&object(
            "mesh: Cube(size: 1), transform: (translation: [1, 0, 0], rotation: Euler(90, 0, 0), scale: [2, 2, 2])",
        ))
        .unwrap();
        let t = s.objects[0].transform;
        assert!((t.rotation * DVec3::Y - DVec3::Z).length() < 1e-12);
        assert_eq!(t.scale, DVec3::splat(2.0));
        // X first, then Y, about the parent's axes: +Y -> +Z -> +X.
        let s = parse(&object(
            "mesh: Cube(size: 1), transform: (rotation: Euler(90, 90, 0))",
        ))
        .unwrap();
        assert!((s.objects[0].transform.rotation * DVec3::Y - DVec3::X).length() < 1e-12);
        let s = parse(&camera("position: [0, 0, 5], look_at: [0, 0, 0]")).unwrap();
        let fwd = s.camera.transform.rotation * DVec3::NEG_Z;
        assert!((fwd - DVec3::NEG_Z).length() < 1e-12);
        assert_eq!(s.camera.transform.translation, DVec3::new(0.0, 0.0, 5.0));
    }

    #[test]
    fn rejects_non_finite_numbers() {
        let m = assert_invalid(
            &light("kind: Point, diffuse: [1, inf, 1]"),
            LIGHT,
            "diffuse",
        );
        assert!(m.contains("finite"), "{m}");
        assert_invalid(
            &light("kind: Point, position: [0, NaN, 0]"),
            LIGHT,
            "position",
        );
        assert_invalid(
            &light("kind: Point, attenuation: (kl: 1e999)"),
            LIGHT,
            "attenuation.kl",
        );
        assert_invalid(
            &object("mesh: Cube(size: 1), transform: (translation: [1e400, 0, 0])"),
            OBJ,
            "transform.translation",
        );
        assert_invalid(&object("mesh: Sphere(radius: NaN)"), OBJ, "mesh.radius");
        assert_invalid(&material("shininess: inf"), MAT, "shininess");
        assert_invalid(
            &camera("projection: Perspective(fov_y: NaN)"),
            "camera",
            "projection.fov_y",
        );
        assert_invalid("Scene(settings: (exposure: inf))", "settings", "exposure");
        assert_invalid(
            &material("diffuse_map: (path: \"x.png\", transform: (rotation: inf))"),
            MAT,
            "diffuse_map.transform.rotation",
        );
    }

    #[test]
    fn rejects_negative_colours() {
        assert_invalid(&material("diffuse: [0.5, -0.1, 0.5]"), MAT, "diffuse");
        assert_invalid(&material("emission: [-1, 0, 0]"), MAT, "emission");
        assert_invalid(
            &light("kind: Point, specular: [0, 0, -1]"),
            LIGHT,
            "specular",
        );
        assert_invalid(
            "Scene(settings: (ambient: [-0.1, 0, 0]))",
            "settings",
            "ambient",
        );
        assert_invalid(
            "Scene(settings: (background: [0, 0, -1]))",
            "settings",
            "background",
        );
    }

    #[test]
    fn rejects_other_degenerate_values() {
        assert_invalid(
            &object("mesh: Cube(size: 1), transform: (scale: [1, 0, 1])"),
            OBJ,
            "transform.scale",
        );
        assert_invalid(
            &object("mesh: Cube(size: 1), transform: (rotation: Quat(0, 0, 0, 0))"),
            OBJ,
            "transform.rotation",
        );
        assert_invalid(
            &camera("position: [1, 2, 3], look_at: [1, 2, 3]"),
            "camera",
            "look_at",
        );
        assert_invalid(
            &camera("position: [0, 5, 0], look_at: [0, 0, 0]"),
            "camera",
            "up",
        );
        assert_invalid(
            &light(
                "kind: Point, transform: (translation: [0, 1, 0], rotation: LookAt(target: [0, 1, 0]))",
            ),
            LIGHT,
            "transform.rotation.target",
        );
        assert_invalid(
            &light("kind: Directional(direction: [0, -1, 0]), range: (radius: 3)"),
            LIGHT,
            "range",
        );
        assert_invalid(
            &light("kind: Point, mobility: Static(layer: Group(\"\"))"),
            LIGHT,
            "mobility.layer",
        );
        assert_invalid(
            &material("diffuse_map: (path: \"\")"),
            MAT,
            "diffuse_map.path",
        );
        assert_invalid(
            "Scene(objects: [(name: \"\", mesh: Cube(size: 1))])",
            "object #0",
            "name",
        );
        assert_invalid(
            &object("mesh: Sphere(radius: 1, segments: 100000)"),
            OBJ,
            "mesh.segments",
        );
    }
}
