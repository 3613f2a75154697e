//! What a viewer adds to a glTF file: the exposure and ambient for the
//! file's own lights ([`GltfScene::viewer_exposure`],
//! [`GltfScene::viewer_ambient`]), and a camera framing the bounds
//! ([`frame_bounds`]) and a light rig ([`default_light_rig`]) for files
//! without their own.
//!
//! Data comes from a loaded [`GltfScene`] (its lights and bounds); the
//! camera and rig go into the World through [`GltfScene::spawn`] (`spawn`),
//! the exposure and ambient to the host's `SceneSettings`.

use glam::{DVec3, Vec3};

use phong_core::components::{Camera, Light, LightKind, Transform};

use super::{Aabb, GltfLight, GltfNode, GltfScene};

/// The share of the lights' illuminance a viewer adds as scene ambient for
/// files with their own lights ([`GltfScene::viewer_ambient`]).
pub const VIEWER_AMBIENT_SHARE: f32 = 0.05;

/// Vertical field of view of the default camera, radians (45 degrees).
pub const DEFAULT_FOV_Y: f64 = std::f64::consts::FRAC_PI_4;

/// Scene ambient set with the default light rig.
pub const DEFAULT_RIG_AMBIENT: f32 = 0.1;

impl GltfScene {
    /// The exposure a viewer uses for this file's own lights (`None` when
    /// it has none: the default rig needs exposure 1). Photometric lights
    /// (candela, lux) light a model to thousands: the rule scales the
    /// illuminance `E` that the file's enabled lights deliver to the model
    /// to 1, so a white surface facing them shows about 1 before tone
    /// mapping:
    ///
    /// `E = sum_directional i + sum_point,spot i / max(d, r / 2)^2` with `i`
    /// the light's diffuse luminance (`0.2126 R + 0.7152 G + 0.0722 B`,
    /// after [`PHONG_PER_LUX`](super::PHONG_PER_LUX) and `extras`), `d` the
    /// distance from the light to the centre of the scene's bounds and `r`
    /// their radius (a light inside the model counts as lighting it from its
    /// radius: most of the surface is that far from it), and exposure
    /// `= 1 / E`, clamped to `[1e-6, 1e6]`; 1 when `E` is 0.
    pub fn viewer_exposure(&self) -> Option<f32> {
        self.viewer_illuminance().map(|e| {
            if e > 0.0 && e.is_finite() {
                (1.0 / e).clamp(1e-6, 1e6) as f32
            } else {
                1.0
            }
        })
    }

    /// The scene ambient a viewer adds for this file's own lights (`None`
    /// when it has none: the default rig sets its own): [`VIEWER_AMBIENT_SHARE`]
    /// of the illuminance `E` of [`Self::viewer_exposure`], so surfaces the
    /// lamps do not reach, and metals (whose diffuse is 0), show their base
    /// colour dimly instead of black, as an environment would light them.
    pub fn viewer_ambient(&self) -> Option<f32> {
        self.viewer_illuminance().map(|e| {
            if e.is_finite() {
                (VIEWER_AMBIENT_SHARE as f64 * e) as f32
            } else {
                0.0
            }
        })
    }

    /// `E` of [`Self::viewer_exposure`].
    fn viewer_illuminance(&self) -> Option<f64> {
        let lights: Vec<(&GltfNode, &GltfLight)> = self
            .nodes
            .iter()
            .filter_map(|n| n.light.as_ref().map(|l| (n, l)))
            .collect();
        if lights.is_empty() {
            return None;
        }
        let (centre, radius) = match self.bounds {
            Some(b) if b.radius().is_finite() => (b.center(), b.radius()),
            _ => (DVec3::ZERO, 1.0),
        };
        let floor = radius.max(1e-3);
        let mut e = 0.0f64;
        for (node, l) in lights {
            if !l.light.enabled {
                continue;
            }
            let d = l.light.diffuse.as_dvec3();
            let i = 0.2126 * d.x + 0.7152 * d.y + 0.0722 * d.z;
            e += match l.light.kind {
                LightKind::Directional { .. } => i,
                _ => {
                    let at = node.world_from_local.translation;
                    i / at.distance(centre).max(floor).powi(2)
                }
            };
        }
        Some(e)
    }
}

/// A camera framing `bounds`: it looks at the box centre from the direction
/// `normalize(0, 0.5, 1)` (in front, above), at the distance where the
/// bounding sphere fits both the vertical field of view `fov_y` and the
/// horizontal one for `aspect`; near and far enclose the sphere. No bounds
/// (no meshes) frames the unit sphere at the origin.
pub fn frame_bounds(bounds: Option<Aabb>, fov_y: f64, aspect: f64) -> (Transform, Camera) {
    let (center, radius) = match bounds {
        Some(b) if b.radius() > 1e-9 && b.radius().is_finite() => (b.center(), b.radius()),
        Some(b) if b.center().is_finite() => (b.center(), 1.0),
        _ => (DVec3::ZERO, 1.0),
    };
    let aspect = if aspect.is_finite() && aspect > 0.0 {
        aspect
    } else {
        1.0
    };
    let fov_x = 2.0 * (aspect * (0.5 * fov_y).tan()).atan();
    let half = 0.5 * fov_y.min(fov_x);
    let distance = radius / half.sin();
    let eye = center + DVec3::new(0.0, 0.5, 1.0).normalize() * distance;
    let near = ((distance - radius) * 0.5).max(distance * 1e-4);
    let far = (distance + radius) * 2.0;
    (
        Transform::from_translation(eye).looking_at(center, DVec3::Y),
        Camera::perspective(fov_y, near, far),
    )
}

/// The default light rig: a white key light travelling along
/// `normalize(-0.5, -1, -0.8)` (from above, right, front; i_d = i_s = 0.8)
/// and a fill light along `normalize(0.8, -0.3, -0.5)` (from the left;
/// i_d = 0.3, no specular). Both are dynamic directional lights; the scene
/// ambient is set to [`DEFAULT_RIG_AMBIENT`] alongside them.
pub fn default_light_rig() -> Vec<(&'static str, Light)> {
    let key = Light {
        diffuse: Vec3::splat(0.8),
        specular: Vec3::splat(0.8),
        ..Light::directional(Vec3::new(-0.5, -1.0, -0.8))
    };
    let fill = Light {
        diffuse: Vec3::splat(0.3),
        specular: Vec3::ZERO,
        ..Light::directional(Vec3::new(0.8, -0.3, -0.5))
    };
    vec![("default key light", key), ("default fill light", fill)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gltf::SpawnOptions;
    use crate::gltf::test_support::*;
    use bevy_ecs::prelude::*;
    use phong_core::components::{Projection, SceneSettings};

    #[test]
    #[cfg_attr(
        not(gltf_samples),
        ignore = "needs the Khronos sample models: see README"
    )]
    fn default_camera_frames_the_bounds() {
        let scene = sample("Box", "glTF", "Box.gltf");
        let b = scene.bounds.unwrap();
        let (t, c) = frame_bounds(Some(b), DEFAULT_FOV_Y, 1.0);
        let d = (t.translation - b.center()).length();
        assert!((d - b.radius() / (DEFAULT_FOV_Y / 2.0).sin()).abs() < 1e-9);
        let forward = t.rotation * DVec3::NEG_Z;
        assert!((forward - (b.center() - t.translation).normalize()).length() < 1e-9);
        let Projection::Perspective { near, far, .. } = c.projection else {
            panic!()
        };
        assert!(near < d - b.radius() && far > d + b.radius());
        let mut world = World::new();
        let s = scene.spawn(
            &mut world,
            &SpawnOptions {
                default_camera: false,
                default_lights: false,
                aspect: 1.0,
            },
        );
        assert!(s.default_camera.is_none() && s.default_lights.is_empty());
        let s = scene.spawn(&mut world, &SpawnOptions::default());
        assert_eq!(s.default_lights.len(), 2);
        assert_eq!(
            world.resource::<SceneSettings>().ambient,
            Vec3::splat(DEFAULT_RIG_AMBIENT)
        );
    }
}
