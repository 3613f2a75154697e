//! glTF cameras as [`Camera`]s: perspective (with or without `zfar`) and
//! orthographic projections, checked.
//!
//! Data comes from the document's cameras, as `nodes` meets them; the
//! camera goes back to `nodes`, which marks the first one in scene order
//! active and puts it into a [`GltfCamera`](super::GltfCamera).

use phong_core::components::{Camera, Projection};

use super::GltfError;
use super::loader::{Loader, quoted};

/// Far plane used for a perspective camera without `zfar`, as a multiple of
/// its `znear`.
pub const INFINITE_FAR_FACTOR: f64 = 1.0e6;

impl<'a> Loader<'a> {
    pub(super) fn camera(
        &self,
        cam: &gltf::Camera<'_>,
        node_at: &str,
    ) -> Result<Camera, GltfError> {
        let at = format!("{node_at}: camera {}{}", cam.index(), quoted(cam.name()));
        let projection = match cam.projection() {
            gltf::camera::Projection::Perspective(p) => {
                let (fov, near) = (p.yfov() as f64, p.znear() as f64);
                if !(fov > 0.0 && fov < std::f64::consts::PI) {
                    return Err(
                        self.invalid(at, format!("perspective.yfov = {fov}: must be in (0, pi)"))
                    );
                }
                if !(near.is_finite() && near > 0.0) {
                    return Err(
                        self.invalid(at, format!("perspective.znear = {near}: must be > 0"))
                    );
                }
                let far = match p.zfar() {
                    Some(f) => f as f64,
                    None => near * INFINITE_FAR_FACTOR,
                };
                if !(far.is_finite() && far > near) {
                    return Err(self.invalid(
                        at,
                        format!("perspective.zfar = {far}: must be > znear ({near})"),
                    ));
                }
                Projection::Perspective {
                    fov_y: fov,
                    near,
                    far,
                }
            }
            gltf::camera::Projection::Orthographic(o) => {
                let (ymag, near, far) = (o.ymag() as f64, o.znear() as f64, o.zfar() as f64);
                if !(ymag.is_finite() && ymag > 0.0) {
                    return Err(
                        self.invalid(at, format!("orthographic.ymag = {ymag}: must be > 0"))
                    );
                }
                if !(near.is_finite() && near >= 0.0) {
                    return Err(
                        self.invalid(at, format!("orthographic.znear = {near}: must be >= 0"))
                    );
                }
                if !(far.is_finite() && far > near) {
                    return Err(self.invalid(
                        at,
                        format!("orthographic.zfar = {far}: must be > znear ({near})"),
                    ));
                }
                Projection::Orthographic {
                    height: 2.0 * ymag,
                    near,
                    far,
                }
            }
        };
        Ok(Camera {
            projection,
            active: false,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gltf::SpawnOptions;
    use crate::gltf::test_support::*;
    use bevy_ecs::prelude::*;

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn cameras_sample_has_perspective_and_orthographic() {
        let scene = sample("Cameras", "glTF", "Cameras.gltf");
        let cams: Vec<&Camera> = scene
            .nodes
            .iter()
            .filter_map(|n| n.camera.as_ref().map(|c| &c.camera))
            .collect();
        assert_eq!(cams.len(), 2);
        assert!(cams[0].active && !cams[1].active);
        match cams[0].projection {
            Projection::Perspective { fov_y, near, far } => {
                assert!((fov_y - 0.7).abs() < 1e-6);
                assert!((near - 0.01).abs() < 1e-9);
                assert_eq!(far, 100.0);
            }
            p => panic!("first camera: {p:?}"),
        }
        match cams[1].projection {
            Projection::Orthographic { height, near, far } => {
                assert_eq!(height, 2.0);
                assert!((near - 0.01).abs() < 1e-9);
                assert_eq!(far, 100.0);
            }
            p => panic!("second camera: {p:?}"),
        }
        let mut world = World::new();
        let spawned = scene.spawn(&mut world, &SpawnOptions::default());
        assert_eq!(spawned.cameras.len(), 2);
        assert!(spawned.default_camera.is_none());
    }
}
