//! Picking: what lies under a pixel of the active view (the object and its
//! material, the light nearest the ray), for editors and debug tools such
//! as the demo's crosshair panel.
//!
//! Data comes from the World: [`View`] (the active camera), the meshes with
//! their [`GlobalTransform`], and [`Light`]s. It goes back to the caller as
//! entities and world-space hit points; nothing is cached and nothing runs
//! per frame unless a host calls it. Cost: one ray against every triangle
//! of the meshes whose bounding sphere the ray meets.

use bevy_ecs::prelude::*;
use glam::{DVec3, DVec4, Vec3};

use crate::components::{GlobalTransform, Light, LightKind, Mesh};
use crate::view::View;

/// A ray in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Start, world space.
    pub origin: DVec3,
    /// Unit direction.
    pub direction: DVec3,
}

/// A surface hit by a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceHit {
    /// The mesh entity (its `PhongMaterial` is the material under the ray).
    pub entity: Entity,
    /// Distance along the ray, metres.
    pub distance: f64,
    /// Hit point, world space.
    pub point: DVec3,
    /// Geometric normal at the hit, world space, facing the ray's origin.
    pub normal: DVec3,
}

/// A light picked near a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightHit {
    /// The light entity.
    pub entity: Entity,
    /// Angle between the ray and the direction to the light, radians.
    pub angle: f64,
    /// Distance to the light, metres.
    pub distance: f64,
}

impl View {
    /// The world-space ray through a point of the target, in pixels from
    /// the top-left corner (the centre of the target is the crosshair).
    pub fn ray_through(&self, pixel: (f64, f64)) -> Ray {
        let (w, h) = (self.size.0.max(1) as f64, self.size.1.max(1) as f64);
        let ndc_x = 2.0 * pixel.0 / w - 1.0;
        let ndc_y = 1.0 - 2.0 * pixel.1 / h;
        let relative_from_clip = self.clip_from_relative.inverse();
        // Reversed depth: 1 is the near plane, 0.5 somewhere in front.
        let unproject = |z: f64| {
            let p: DVec4 = relative_from_clip * DVec4::new(ndc_x, ndc_y, z, 1.0);
            p.truncate() / p.w
        };
        let (near, mid) = (unproject(1.0), unproject(0.5));
        let direction = (mid - near).normalize_or(self.forward);
        let origin = if self.projection.is_orthographic() {
            self.camera_position + near
        } else {
            self.camera_position
        };
        Ray { origin, direction }
    }
}

/// Möller-Trumbore: distance along `ray` to triangle `t`, if hit in front.
fn ray_triangle(ray: &Ray, t: [DVec3; 3]) -> Option<f64> {
    let e1 = t[1] - t[0];
    let e2 = t[2] - t[0];
    let p = ray.direction.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let s = ray.origin - t[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = ray.direction.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let d = e2.dot(q) * inv;
    (d > 1e-9).then_some(d)
}

/// The nearest mesh surface `ray` hits within `max_distance`.
pub fn pick_surface(world: &mut World, ray: &Ray, max_distance: f64) -> Option<SurfaceHit> {
    let mut best: Option<SurfaceHit> = None;
    let mut query = world.query::<(Entity, &Mesh, &GlobalTransform)>();
    for (entity, mesh, global) in query.iter(world) {
        let m = &mesh.0;
        if m.positions.is_empty() {
            continue;
        }
        let world_pos = |i: u32| {
            global
                .0
                .transform_point3(Vec3::from_array(m.positions[i as usize]).as_dvec3())
        };
        // Bounding sphere of the transformed vertices (centre: their mean).
        let points: Vec<DVec3> = (0..m.positions.len() as u32).map(world_pos).collect();
        let centre = points.iter().copied().sum::<DVec3>() / points.len() as f64;
        let radius = points
            .iter()
            .map(|p| p.distance(centre))
            .fold(0.0, f64::max);
        let to_centre = centre - ray.origin;
        let along = to_centre.dot(ray.direction);
        let limit = best.map_or(max_distance, |b| b.distance);
        if (to_centre - ray.direction * along).length() > radius || along - radius > limit {
            continue;
        }
        for t in m.indices.chunks_exact(3) {
            let tri = [
                points[t[0] as usize],
                points[t[1] as usize],
                points[t[2] as usize],
            ];
            if let Some(d) = ray_triangle(ray, tri)
                && d <= best.map_or(max_distance, |b| b.distance)
            {
                let mut normal = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize_or_zero();
                if normal.dot(ray.direction) > 0.0 {
                    normal = -normal;
                }
                best = Some(SurfaceHit {
                    entity,
                    distance: d,
                    point: ray.origin + ray.direction * d,
                    normal,
                });
            }
        }
    }
    best
}

/// The point or spot light closest in angle to `ray`, within `max_angle`
/// radians, in front of the ray and nearer than `occluder_distance` (a
/// light behind the surface under the ray is not picked). Directional
/// lights have no position and are never picked. Disabled lights are
/// picked too (an editor must be able to switch one back on).
pub fn pick_light(
    world: &mut World,
    ray: &Ray,
    max_angle: f64,
    occluder_distance: f64,
) -> Option<LightHit> {
    let mut query = world.query::<(Entity, &Light, &GlobalTransform)>();
    query
        .iter(world)
        .filter(|(_, l, _)| !matches!(l.kind, LightKind::Directional { .. }))
        .filter_map(|(entity, _, g)| {
            let to = g.translation() - ray.origin;
            let distance = to.length();
            if distance <= 1e-9 || distance > occluder_distance {
                return None;
            }
            let angle = (to.dot(ray.direction) / distance).clamp(-1.0, 1.0).acos();
            (angle <= max_angle).then_some(LightHit {
                entity,
                angle,
                distance,
            })
        })
        .min_by(|a, b| a.angle.total_cmp(&b.angle))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::{Camera, MeshData, Transform};
    use crate::transform::propagate_transforms;
    use bevy_ecs::system::RunSystemOnce;

    fn quad(z: f32) -> MeshData {
        MeshData {
            positions: vec![
                [-1.0, -1.0, z],
                [1.0, -1.0, z],
                [1.0, 1.0, z],
                [-1.0, 1.0, z],
            ],
            normals: vec![[0.0, 0.0, 1.0]; 4],
            uv0: vec![[0.0, 0.0]; 4],
            indices: vec![0, 1, 2, 0, 2, 3],
            ..Default::default()
        }
    }

    fn world_with_camera() -> World {
        let mut w = World::new();
        w.spawn((
            Camera::perspective(60f64.to_radians(), 0.1, 100.0),
            Transform::from_translation(DVec3::new(0.0, 0.0, 5.0)),
        ));
        w
    }

    fn view(w: &mut World) -> View {
        w.run_system_once(propagate_transforms).unwrap();
        View::from_world(w, 200, 100).unwrap()
    }

    #[test]
    fn the_centre_ray_is_the_camera_forward_and_corners_spread() {
        let mut w = world_with_camera();
        let v = view(&mut w);
        let r = v.ray_through((100.0, 50.0));
        assert!(r.origin.distance(DVec3::new(0.0, 0.0, 5.0)) < 1e-9);
        assert!(r.direction.distance(DVec3::NEG_Z) < 1e-9);
        // The top-left pixel looks up and left, at half the vertical fov.
        let c = v.ray_through((100.0, 0.0));
        assert!((c.direction.y.atan2(-c.direction.z) - 30f64.to_radians()).abs() < 1e-9);
        assert!(v.ray_through((0.0, 50.0)).direction.x < 0.0);
    }

    #[test]
    fn the_nearest_surface_wins_and_misses_are_none() {
        let mut w = world_with_camera();
        let far = w.spawn((Mesh::new(quad(-2.0)), Transform::default())).id();
        let near = w.spawn((Mesh::new(quad(0.0)), Transform::default())).id();
        let v = view(&mut w);
        let hit = pick_surface(&mut w, &v.ray_through((100.0, 50.0)), 100.0).unwrap();
        assert_eq!(hit.entity, near);
        assert!((hit.distance - 5.0).abs() < 1e-9);
        assert!(hit.normal.distance(DVec3::Z) < 1e-9);
        // Moved out of the way: the far quad is under the crosshair.
        w.get_mut::<Transform>(near).unwrap().translation.x = 5.0;
        let v = view(&mut w);
        let hit = pick_surface(&mut w, &v.ray_through((100.0, 50.0)), 100.0).unwrap();
        assert_eq!(hit.entity, far);
        // A ray past every quad, and one shorter than the distance.
        assert!(pick_surface(&mut w, &v.ray_through((199.0, 0.0)), 100.0).is_none());
        assert!(pick_surface(&mut w, &v.ray_through((100.0, 50.0)), 6.0).is_none());
    }

    #[test]
    fn the_light_nearest_the_ray_in_angle_is_picked_unless_occluded() {
        let mut w = world_with_camera();
        let on_axis = w
            .spawn((
                Light::point(),
                Transform::from_translation(DVec3::new(0.1, 0.0, -1.0)),
            ))
            .id();
        w.spawn((
            Light::point(),
            Transform::from_translation(DVec3::new(2.0, 0.0, 0.0)),
        ));
        w.spawn((Light::directional(glam::Vec3::NEG_Z), Transform::default()));
        let v = view(&mut w);
        let ray = v.ray_through((100.0, 50.0));
        let hit = pick_light(&mut w, &ray, 0.2, f64::INFINITY).unwrap();
        assert_eq!(hit.entity, on_axis);
        assert!((hit.distance - (0.01f64 + 36.0).sqrt()).abs() < 1e-9);
        // Behind a surface 3 m away: not picked.
        assert!(pick_light(&mut w, &ray, 0.2, 3.0).is_none());
        // Outside the angle: not picked.
        assert!(pick_light(&mut w, &ray, 0.001, f64::INFINITY).is_none());
    }
}
