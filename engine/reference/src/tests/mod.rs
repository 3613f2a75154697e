//! Tests of the whole renderer: small scenes rendered and checked against
//! the model computed by hand, the draw rules and the discontinuity mask,
//! one file per topic. This file holds the helpers they share.
//!
//! Where the data comes from: worlds built here (cameras, meshes from
//! `phong_core::mesh`, materials and lights), with transforms propagated.
//! Where it goes: assertions on the [`ReferenceImage`]s rendered from them.

mod drawing;
mod lighting;
mod mask;
mod shading_methods;

use std::sync::Arc;

use bevy_ecs::prelude::*;
use glam::{DQuat, DVec2, DVec3, DVec4, Vec3};
use phong_core::components::{
    AlphaMode, Attenuation, Camera, Light, LightRange, Mesh, MeshData, PhongMaterial, Projection,
    RangeWindow, RenderSettings, SceneSettings, Shading, ShadingMethod, TextureData, TextureRef,
    Transform, UvTransform,
};
use phong_core::mesh::{MeshError, cube, plane, uv_sphere};
use phong_core::view::View;

use crate::{ReferenceError, ReferenceImage, SPEC_GATE, render_reference};

/// 0.1 as the renderer sees it (an f32 input).
const A01: f64 = 0.1f32 as f64;

fn settings(ambient: f32) -> SceneSettings {
    SceneSettings {
        ambient: Vec3::splat(ambient),
        ..SceneSettings::default()
    }
}

fn world(s: SceneSettings) -> World {
    let mut w = World::new();
    w.insert_resource(s);
    w
}

fn ortho_camera(world: &mut World, eye: DVec3, up: DVec3, height: f64) {
    world.spawn((
        Camera {
            projection: Projection::Orthographic {
                height,
                near: 0.1,
                far: 100.0,
            },
            active: true,
        },
        Transform::from_translation(eye).looking_at(DVec3::ZERO, up),
    ));
}

fn perspective_camera(world: &mut World, eye: DVec3, target: DVec3, up: DVec3) {
    world.spawn((
        Camera::perspective(60f64.to_radians(), 0.1, 100.0),
        Transform::from_translation(eye).looking_at(target, up),
    ));
}

fn render(world: &mut World, w: u32, h: u32) -> ReferenceImage {
    let mut schedule = Schedule::default();
    schedule.add_systems(phong_core::transform::propagate_transforms);
    schedule.run(world);
    render_reference(world, w, h).unwrap()
}

fn material() -> PhongMaterial {
    PhongMaterial {
        ambient: Vec3::new(0.2, 0.3, 0.4),
        diffuse: Vec3::new(0.5, 0.4, 0.3),
        specular: Vec3::new(0.3, 0.25, 0.2),
        shininess: 8.0,
        ..PhongMaterial::default()
    }
}

fn d(v: Vec3) -> DVec3 {
    v.as_dvec3()
}

fn assert_close(got: [f64; 3], want: DVec3, tol: f64, what: &str) {
    let g = DVec3::from(got);
    assert!(
        (g - want).abs().max_element() <= tol,
        "{what}: got {g:?}, want {want:?}"
    );
}

/// World point on the y = 0 plane seen at pixel centre (x, y) by the
/// orthographic camera above the origin with screen-up = -Z.
fn ortho_down_point(x: u32, y: u32, w: u32, h: u32, height: f64) -> DVec3 {
    let half_h = height * 0.5;
    let half_w = half_h * w as f64 / h as f64;
    let xn = 2.0 * (x as f64 + 0.5) / w as f64 - 1.0;
    let yn = 1.0 - 2.0 * (y as f64 + 0.5) / h as f64;
    DVec3::new(xn * half_w, 0.0, -yn * half_h)
}

fn pixel_of(view: &View, p: DVec3) -> (u32, u32) {
    let c = view.clip_from_relative * (p - view.camera_position).extend(1.0);
    let (w, h) = (view.size.0 as f64, view.size.1 as f64);
    let x = (c.x / c.w * 0.5 + 0.5) * w;
    let y = (0.5 - c.y / c.w * 0.5) * h;
    (x as u32, y as u32)
}

pub(crate) fn texture(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 4]) -> Arc<TextureData> {
    let mut rgba8 = Vec::new();
    for y in 0..h {
        for x in 0..w {
            rgba8.extend_from_slice(&f(x, y));
        }
    }
    Arc::new(TextureData {
        label: "test".into(),
        width: w,
        height: h,
        rgba8,
    })
}
