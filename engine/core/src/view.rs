//! The views a frame is rendered from (the main view and any
//! [`ExtraView`]s): which camera, its f64 position, and the camera-relative
//! matrices shared by the GPU pass, gathering and the CPU
//! reference.
//!
//! Data comes from the ECS ([`Camera`] + [`GlobalTransform`]); it goes to
//! [`crate::gather`] (culling, importance, camera-relative light positions),
//! `phong_render` (the view uniform) and `phong_reference`.
//!
//! Camera-relative rendering: every world position is expressed relative to
//! `camera_position` (in f64) before it is narrowed to f32, so a scene 10 km
//! from the origin shades like one at the origin.

use bevy_ecs::prelude::*;
use glam::{DMat4, DVec3, DVec4};

use crate::components::{Camera, ExtraView, GlobalTransform};

/// Everything about the view, in f64.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// The camera entity.
    pub camera: Entity,
    /// The camera component.
    pub projection: Camera,
    /// Camera position in world space.
    pub camera_position: DVec3,
    /// Unit forward (-Z of the camera) in world space.
    pub forward: DVec3,
    /// `view_from_relative`: rotation only (world directions -> view space);
    /// relative positions are world positions minus `camera_position`.
    pub view_from_relative: DMat4,
    /// `clip_from_view` with reversed depth.
    pub clip_from_view: DMat4,
    /// `clip_from_relative = clip_from_view * view_from_relative`.
    pub clip_from_relative: DMat4,
    /// Target width and height in pixels.
    pub size: (u32, u32),
    /// The six frustum planes in camera-relative space (see
    /// [`View::frustum_planes`]), computed once per view.
    pub planes: [DVec4; 6],
}

impl View {
    /// The main view: from the active camera with the lowest entity id that
    /// is not an [`ExtraView`], for a target of `width` x `height` pixels.
    /// `None` when no such camera is active.
    pub fn from_world(world: &mut World, width: u32, height: u32) -> Option<View> {
        let mut query =
            world.query_filtered::<(Entity, &Camera, &GlobalTransform), Without<ExtraView>>();
        let (camera, projection, global) = query
            .iter(world)
            .filter(|(_, c, _)| c.active)
            .min_by_key(|(e, _, _)| *e)
            .map(|(e, c, g)| (e, *c, *g))?;
        Some(Self::new(camera, projection, &global, width, height))
    }

    /// The extra views: one per active camera with an [`ExtraView`], at
    /// its size, in entity order.
    pub fn extras_from_world(world: &mut World) -> Vec<View> {
        let mut query = world.query::<(Entity, &Camera, &GlobalTransform, &ExtraView)>();
        let mut views: Vec<View> = query
            .iter(world)
            .filter(|(_, c, _, _)| c.active)
            .map(|(e, c, g, x)| Self::new(e, *c, g, x.width, x.height))
            .collect();
        views.sort_by_key(|v| v.camera);
        views
    }

    /// Builds the view from explicit parts.
    pub fn new(
        camera: Entity,
        projection: Camera,
        global: &GlobalTransform,
        width: u32,
        height: u32,
    ) -> View {
        let m = global.0.matrix3;
        // Rotation only: scale on a camera is ignored.
        let right = m.x_axis.normalize_or_zero();
        let up = m.y_axis.normalize_or_zero();
        let back = m.z_axis.normalize_or_zero();
        let world_from_view_rot = DMat4::from_cols(
            right.extend(0.0),
            up.extend(0.0),
            back.extend(0.0),
            DVec4::W,
        );
        let view_from_relative = world_from_view_rot.transpose();
        let aspect = width.max(1) as f64 / height.max(1) as f64;
        let clip_from_view = projection.clip_from_view(aspect);
        let clip_from_relative = clip_from_view * view_from_relative;
        View {
            camera,
            projection,
            camera_position: global.translation(),
            forward: -back,
            view_from_relative,
            clip_from_view,
            clip_from_relative,
            size: (width, height),
            planes: planes_of(&clip_from_relative),
        }
    }

    /// The six frustum planes in camera-relative space, each `(n, d)` with
    /// `dot(n, p) + d >= 0` inside and `|n| = 1`.
    pub fn frustum_planes(&self) -> [DVec4; 6] {
        self.planes
    }

    /// Conservative distance from a camera-relative point to the view
    /// frustum: the largest distance outside any plane (0 inside). Never more
    /// than the true distance.
    pub fn distance_to_frustum(&self, relative: DVec3) -> f64 {
        self.planes
            .iter()
            .map(|p| -(p.truncate().dot(relative) + p.w))
            .fold(0.0, f64::max)
    }

    /// Whether a camera-relative sphere may intersect the frustum.
    pub fn sphere_visible(&self, center: DVec3, radius: f64) -> bool {
        self.planes
            .iter()
            .all(|p| p.truncate().dot(center) + p.w >= -radius)
    }
}

/// Frustum planes of a `clip_from_relative` matrix, normalised.
fn planes_of(m: &DMat4) -> [DVec4; 6] {
    let r0 = m.row(0);
    let r1 = m.row(1);
    let r2 = m.row(2);
    let r3 = m.row(3);
    // wgpu clip space: -w <= x, y <= w and 0 <= z <= w.
    let planes = [r3 + r0, r3 - r0, r3 + r1, r3 - r1, r2, r3 - r2];
    planes.map(|p| {
        let len = p.truncate().length();
        if len > 0.0 { p / len } else { p }
    })
}
