//! One frame as a host without passes of its own drives it: the engine's
//! schedule, the engine's pass rendered into the host's target and
//! submitted, the World's removal trackers cleared, the wait for the GPU.
//!
//! Data comes from the host's World and Schedule (the plugin installed)
//! and its target view; it goes to the target and to [`FrameTimes`]. Hosts
//! that record their own passes into the same encoder use
//! [`Renderer::record`] instead, and clear the trackers themselves
//! ([`World::clear_trackers`]).

use std::time::{Duration, Instant};

use bevy_ecs::schedule::Schedule;
use bevy_ecs::world::World;
use phong_render::{GpuContext, GpuError, Renderer};

/// How long each phase of one frame took.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameTimes {
    /// The engine's systems (transforms, view, lights, GPU uploads).
    pub schedule: Duration,
    /// Recording the forward pass and submitting it.
    pub record_submit: Duration,
    /// Waiting for the GPU to finish the frame.
    pub gpu_wait: Duration,
}

impl FrameTimes {
    /// The whole frame.
    pub fn total(&self) -> Duration {
        self.schedule + self.record_submit + self.gpu_wait
    }
}

/// Runs one frame into `view` (of `format` and `size`) and waits for the
/// GPU: the frame is on the target when this returns. Errors are the
/// renderer's, or the wait's.
pub fn render_frame(
    world: &mut World,
    schedule: &mut Schedule,
    view: &wgpu::TextureView,
    format: wgpu::TextureFormat,
    size: (u32, u32),
) -> Result<FrameTimes, GpuError> {
    let start = Instant::now();
    schedule.run(world);
    let scheduled = Instant::now();
    world
        .resource_mut::<Renderer>()
        .render(view, format, size)?;
    world.clear_trackers();
    let submitted = Instant::now();
    world
        .resource::<GpuContext>()
        .device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| GpuError::Wgpu {
            during: "waiting for the GPU",
            message: e.to_string(),
        })?;
    Ok(FrameTimes {
        schedule: scheduled - start,
        record_submit: submitted - scheduled,
        gpu_wait: submitted.elapsed(),
    })
}
