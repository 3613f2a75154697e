//! The camera path along the corridor and a configuration walked along it:
//! a World and Schedule with the scene loaded, our own camera on the path,
//! an offscreen target, frames timed one by one.
//!
//! The path comes from the corridor's centreline
//! ([`phong_corridor::CENTRELINE`]); the frame times go to the frames and
//! soak benchmarks ([`super::frames`], [`super::soak`]).

use std::path::Path;

use anyhow::Result;
use bevy_ecs::entity::Entity;
use bevy_ecs::schedule::Schedule;
use bevy_ecs::world::World;
use glam::DVec3;
use phong_engine::bake::BakeSettings;
use phong_engine::components::{Camera, Transform};
use phong_engine::gpu::{GpuContext, OffscreenTarget};

use super::{FrameArgs, bake_settings, load};
use crate::host::host_frame;

/// The camera path: along the corridor's centreline at eye height, looking
/// ahead, `frames` evenly spaced stops.
pub(super) fn camera_at(t: f64) -> Transform {
    let line = phong_corridor::CENTRELINE;
    let seg: Vec<f64> = line
        .windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .collect();
    let total: f64 = seg.iter().sum();
    // Stay 1 m inside both ends.
    let mut s = 1.0 + t * (total - 2.0);
    let mut k = 0;
    while k + 1 < seg.len() && s > seg[k] {
        s -= seg[k];
        k += 1;
    }
    let (a, b) = (line[k], line[k + 1]);
    let f = (s / seg[k]).clamp(0.0, 1.0);
    let p = DVec3::new(a[0] + (b[0] - a[0]) * f, 1.6, a[1] + (b[1] - a[1]) * f);
    let dir = DVec3::new(b[0] - a[0], -0.15 * seg[k], b[1] - a[1]).normalize();
    Transform::from_translation(p).looking_at(p + dir, DVec3::Y)
}

/// One configuration walked along the camera path: its World and
/// Schedule, the offscreen target it renders into, our camera.
pub(super) struct Frames {
    pub(super) world: World,
    pub(super) schedule: Schedule,
    target: OffscreenTarget,
    camera: Entity,
}

impl Frames {
    /// The scene loaded at the frame size, our camera on the path (every
    /// other camera inactive); with the scene's bake settings.
    pub(super) fn new(
        ctx: &GpuContext,
        scene: &Path,
        args: &FrameArgs,
    ) -> Result<(Self, BakeSettings)> {
        let size = (args.width, args.height);
        let (mut world, schedule, loaded) = load(scene, Some(ctx), size)?;
        // Our own camera on the path; every other camera inactive.
        for mut c in world.query::<&mut Camera>().iter_mut(&mut world) {
            c.active = false;
        }
        let camera = world
            .spawn((
                Camera::perspective(60f64.to_radians(), 0.05, 200.0),
                camera_at(0.0),
            ))
            .id();
        let target = OffscreenTarget::new(ctx, size, wgpu::TextureFormat::Rgba8UnormSrgb);
        Ok((
            Self {
                world,
                schedule,
                target,
                camera,
            },
            bake_settings(&loaded),
        ))
    }

    /// A frame with the camera at `t` along the path (0 to 1), timed.
    pub(super) fn frame(&mut self, ctx: &GpuContext, t: f64) -> Result<f64> {
        *self
            .world
            .get_mut::<Transform>(self.camera)
            .expect("camera") = camera_at(t);
        host_frame(ctx, &mut self.world, &mut self.schedule, &self.target)
    }

    /// A frame in which nothing moves (the camera is left alone).
    pub(super) fn frame_idle(&mut self, ctx: &GpuContext) -> Result<f64> {
        host_frame(ctx, &mut self.world, &mut self.schedule, &self.target)
    }

    /// Three untimed frames at the start of the path.
    pub(super) fn warm_up(&mut self, ctx: &GpuContext) -> Result<()> {
        for k in 0..3 {
            self.frame(ctx, k as f64 * 0.01)?;
        }
        Ok(())
    }
}
