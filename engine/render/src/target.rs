//! An offscreen colour target with read-back: frames rendered without a
//! window, for PNGs, tests and benchmarks.
//!
//! Data comes from the forward pass (the target's view is passed like any
//! host target); it goes back to the CPU as tightly packed rows.

use crate::context::{GpuContext, GpuError};

/// An offscreen colour target that can be read back (no window needed).
pub struct OffscreenTarget {
    /// The texture.
    pub texture: wgpu::Texture,
    /// Its view (pass to [`crate::Renderer::render`]).
    pub view: wgpu::TextureView,
    /// Its format: `Rgba8UnormSrgb` or `Rgba32Float`.
    pub format: wgpu::TextureFormat,
    /// Size in pixels.
    pub size: (u32, u32),
}

impl OffscreenTarget {
    /// Creates a target of `size` and `format`.
    pub fn new(ctx: &GpuContext, size: (u32, u32), format: wgpu::TextureFormat) -> Self {
        let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("offscreen"),
            size: wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        Self {
            texture,
            view,
            format,
            size,
        }
    }

    /// Reads the texture back as tightly packed rows (top to bottom).
    pub fn read_bytes(&self, ctx: &GpuContext) -> Result<Vec<u8>, GpuError> {
        read_texture(ctx, &self.texture, self.format, self.size)
    }

    /// Reads an `Rgba32Float` target as linear RGBA floats.
    pub fn read_rgba32f(&self, ctx: &GpuContext) -> Result<Vec<[f32; 4]>, GpuError> {
        if self.format != wgpu::TextureFormat::Rgba32Float {
            return Err(GpuError::Readback(format!(
                "{:?} is not Rgba32Float",
                self.format
            )));
        }
        let bytes = self.read_bytes(ctx)?;
        Ok(bytemuck::cast_slice::<u8, [f32; 4]>(&bytes).to_vec())
    }
}

/// Reads mip 0 of a 2D texture of `size` texels back as tightly packed rows
/// (top to bottom).
pub(crate) fn read_texture(
    ctx: &GpuContext,
    texture: &wgpu::Texture,
    format: wgpu::TextureFormat,
    size: (u32, u32),
) -> Result<Vec<u8>, GpuError> {
    let bpp = format
        .block_copy_size(None)
        .ok_or_else(|| GpuError::Readback(format!("format {format:?} cannot be copied")))?;
    let (w, h) = size;
    let row = w * bpp;
    let padded = row.next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("read-back"),
        size: (padded * h) as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    ctx.scoped("read-back copy", || {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        ctx.queue.submit([encoder.finish()]);
    })?;
    let slice = buffer.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    rx.recv()
        .map_err(|e| GpuError::Readback(e.to_string()))?
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    let data = slice
        .get_mapped_range()
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    let mut out = Vec::with_capacity((row * h) as usize);
    for y in 0..h as usize {
        let start = y * padded as usize;
        out.extend_from_slice(&data[start..start + row as usize]);
    }
    drop(data);
    buffer.unmap();
    Ok(out)
}
