//! The light manager: the light block's uniform buffer (header plus
//! `capacity` lights) and the frame's bind group (group 0: the view uniform
//! and the lights), each written only when its bytes change.
//!
//! Data comes from [`GatheredLights`] (gathered on the CPU by
//! `phong_core::gather`, versioned) and the view uniform; it goes to every
//! draw's group 0. The capacity follows from the device's uniform binding
//! size ([`phong_core::gather::capacity_for_binding_size`]).

use phong_core::gather::{GatheredLights, LIGHT_HEADER_SIZE, LIGHT_STRIDE};
use phong_core::gpu_data::ViewUniform;

use crate::context::GpuContext;
use crate::shader::LightFeatures;
use crate::upload::Uploader;

/// The frame's uniforms on the GPU.
pub(crate) struct FrameUniforms {
    view_buffer: wgpu::Buffer,
    light_buffer: wgpu::Buffer,
    pub(crate) bind_group: wgpu::BindGroup,
    /// What the view buffer holds.
    view: Option<ViewUniform>,
    /// The [`GatheredLights::version`] the light buffer holds.
    light_version: u64,
    /// The light kinds the buffer holds: selects the light loop's code.
    pub(crate) features: LightFeatures,
}

impl FrameUniforms {
    pub(crate) fn new(ctx: &GpuContext, layout: &wgpu::BindGroupLayout, capacity: u32) -> Self {
        let device = &ctx.device;
        let view_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("view"),
            size: std::mem::size_of::<ViewUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let light_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("lights"),
            size: (LIGHT_HEADER_SIZE + capacity as usize * LIGHT_STRIDE) as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("frame"),
            layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: view_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: light_buffer.as_entire_binding(),
                },
            ],
        });
        Self {
            view_buffer,
            light_buffer,
            bind_group,
            view: None,
            light_version: 0,
            features: LightFeatures::default(),
        }
    }

    /// Writes the view uniform when it differs from what the buffer holds.
    pub(crate) fn write_view(&mut self, ctx: &GpuContext, up: &mut Uploader, view: ViewUniform) {
        if self.view != Some(view) {
            up.write_buffer(&ctx.queue, &self.view_buffer, 0, bytemuck::bytes_of(&view));
            self.view = Some(view);
        }
    }

    /// Writes the light block (header + count * stride) when its version
    /// moved, and notes which light kinds it holds.
    pub(crate) fn write_lights(
        &mut self,
        ctx: &GpuContext,
        up: &mut Uploader,
        gathered: &GatheredLights,
    ) {
        if gathered.version != self.light_version {
            up.write_buffer(&ctx.queue, &self.light_buffer, 0, &gathered.bytes());
            self.light_version = gathered.version;
            self.features = LightFeatures::of(&gathered.lights, gathered.header.mixed_count);
        }
    }
}
