//! The counting uploader: the one path for every byte the engine writes to
//! the GPU.
//!
//! Data comes from the managers (mesh, texture, object, lightmap and light
//! data); it goes to the host's queue. The totals let tests assert that an
//! unchanged frame writes nothing and that moving one object writes only its
//! bytes.

/// The one path for every GPU write; counts writes and bytes.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct UploadStats {
    /// Number of write calls.
    pub writes: u64,
    /// Bytes written.
    pub bytes: u64,
}

/// Counting uploader: buffer and texture writes go through here only.
#[derive(Debug, Default)]
pub(crate) struct Uploader {
    stats: UploadStats,
}

impl Uploader {
    /// Writes `data` into `buffer` at `offset`.
    pub(crate) fn write_buffer(
        &mut self,
        queue: &wgpu::Queue,
        buffer: &wgpu::Buffer,
        offset: u64,
        data: &[u8],
    ) {
        if data.is_empty() {
            return;
        }
        queue.write_buffer(buffer, offset, data);
        self.stats.writes += 1;
        self.stats.bytes += data.len() as u64;
    }

    /// Writes one RGBA8 mip level.
    pub(crate) fn write_texture_level(
        &mut self,
        queue: &wgpu::Queue,
        texture: &wgpu::Texture,
        level: u32,
        width: u32,
        height: u32,
        rgba8: &[u8],
    ) {
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: level,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            rgba8,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * width),
                rows_per_image: Some(height),
            },
            wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
        );
        self.stats.writes += 1;
        self.stats.bytes += rgba8.len() as u64;
    }

    /// Writes one array layer (mip 0) of `size` texels of
    /// `bytes_per_texel` bytes each.
    pub(crate) fn write_texture_layer(
        &mut self,
        queue: &wgpu::Queue,
        texture: &wgpu::Texture,
        layer: u32,
        size: [u32; 2],
        bytes_per_texel: u32,
        data: &[u8],
    ) {
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d {
                    x: 0,
                    y: 0,
                    z: layer,
                },
                aspect: wgpu::TextureAspect::All,
            },
            data,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(bytes_per_texel * size[0]),
                rows_per_image: Some(size[1]),
            },
            wgpu::Extent3d {
                width: size[0],
                height: size[1],
                depth_or_array_layers: 1,
            },
        );
        self.stats.writes += 1;
        self.stats.bytes += data.len() as u64;
    }

    /// Totals since creation.
    pub(crate) fn stats(&self) -> UploadStats {
        self.stats
    }
}
