//! GPU time of the main view's forward pass, from timestamp queries.
//!
//! Data comes from the device: two timestamps the forward pass writes at
//! its beginning and end into a query set, resolved into a buffer and
//! copied into a mappable one in the same encoder. It goes to the host as
//! milliseconds ([`crate::Renderer::read_gpu_time_ms`]) once the queue has
//! run the frame. Only where the device was created with
//! `wgpu::Features::TIMESTAMP_QUERY` (an adapter that has it:
//! [`crate::GpuContext::headless`] asks for it); without it there is no
//! timer, and a benchmark reports the time to the queue's completion
//! instead, saying so.

use crate::context::GpuContext;

/// Bytes of the two resolved timestamps.
const BYTES: u64 = 2 * std::mem::size_of::<u64>() as u64;

/// The query set and buffers of one timed pass.
pub(crate) struct GpuTimer {
    queries: wgpu::QuerySet,
    resolved: wgpu::Buffer,
    readback: wgpu::Buffer,
    /// Nanoseconds per timestamp tick (the queue's period).
    period_ns: f64,
    /// A timed pass was recorded since the last read.
    recorded: bool,
}

impl GpuTimer {
    /// A timer, or none where the device lacks timestamp queries.
    pub(crate) fn new(ctx: &GpuContext) -> Option<Self> {
        if !ctx
            .device
            .features()
            .contains(wgpu::Features::TIMESTAMP_QUERY)
        {
            return None;
        }
        let queries = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("forward pass timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: 2,
        });
        let buffer = |label, usage| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: BYTES,
                usage,
                mapped_at_creation: false,
            })
        };
        Some(Self {
            queries,
            resolved: buffer(
                "forward pass timestamps, resolved",
                wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            ),
            readback: buffer(
                "forward pass timestamps, read back",
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            ),
            period_ns: ctx.queue.get_timestamp_period() as f64,
            recorded: false,
        })
    }

    /// What the forward pass writes: a timestamp at its beginning and one
    /// at its end.
    pub(crate) fn writes(&self) -> wgpu::RenderPassTimestampWrites<'_> {
        wgpu::RenderPassTimestampWrites {
            query_set: &self.queries,
            beginning_of_pass_write_index: Some(0),
            end_of_pass_write_index: Some(1),
        }
    }

    /// Records, after the timed pass, the resolve and the copy into the
    /// mappable buffer.
    pub(crate) fn resolve(&mut self, encoder: &mut wgpu::CommandEncoder) {
        encoder.resolve_query_set(&self.queries, 0..2, &self.resolved, 0);
        encoder.copy_buffer_to_buffer(&self.resolved, 0, &self.readback, 0, BYTES);
        self.recorded = true;
    }

    /// The last timed pass's GPU time, milliseconds: waits for the queue,
    /// maps the copy and reads it. The host must have submitted the frame
    /// (read before the submit, it finds the previous frame's stamps). None
    /// when no timed pass was recorded since the last read, or the map
    /// failed.
    pub(crate) fn read_ms(&mut self, ctx: &GpuContext) -> Option<f64> {
        if !std::mem::take(&mut self.recorded) {
            return None;
        }
        let slice = self.readback.slice(..);
        let (send, receive) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = send.send(r);
        });
        // A failed wait or map leaves no mapping behind (the next frame's
        // copy needs the buffer unmapped).
        let mapped = ctx.device.poll(wgpu::PollType::wait_indefinitely()).is_ok()
            && receive.recv().is_ok_and(|r| r.is_ok());
        if !mapped {
            self.readback.unmap();
            return None;
        }
        let ticks = {
            let Ok(bytes) = slice.get_mapped_range() else {
                self.readback.unmap();
                return None;
            };
            let word =
                |k: usize| u64::from_le_bytes(bytes[8 * k..8 * k + 8].try_into().expect("8 bytes"));
            word(1).wrapping_sub(word(0))
        };
        self.readback.unmap();
        // Stamps out of order (a wrapped difference) have no time to report.
        (ticks < u64::MAX / 2).then(|| ticks as f64 * self.period_ns / 1e6)
    }
}
