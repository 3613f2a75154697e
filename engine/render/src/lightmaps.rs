//! The lightmap manager: the applied bake's atlases on the GPU (layers as
//! one RGBA16F array, the Mixed lights' mask) and one bind group per
//! (atlas, set of layers an object samples).
//!
//! Data comes from the [`phong_core::lightmap::Lightmaps`] resource (a bake
//! applied to the World), uploaded once per bake; it goes to the forward
//! pass as bind group 2. Objects without a lightmap bind an empty group
//! their shader never reads.

use std::collections::HashMap;
use std::sync::{Arc, Weak};

use phong_core::lightmap::BakeOutput;

use crate::context::GpuContext;
use crate::upload::Uploader;

/// The applied bake on the GPU.
pub(crate) struct Lightmaps {
    layout: wgpu::BindGroupLayout,
    /// Bilinear, edge-clamped: lightmaps have no mips (their density is
    /// already low) and charts are dilated into their gutters.
    sampler: wgpu::Sampler,
    /// Bound for objects without a lightmap (their shader reads nothing).
    empty: wgpu::BindGroup,
    /// The applied bake's atlases (`None`: larger than the device allows;
    /// its objects are lit per fragment).
    atlases: Vec<Option<GpuAtlas>>,
    /// One bind group per (atlas, set of layers an object samples).
    groups: HashMap<(u32, u32), wgpu::BindGroup>,
    /// Which bake the atlases were made from.
    source: Option<Weak<BakeOutput>>,
}

impl Lightmaps {
    pub(crate) fn new(ctx: &GpuContext, layout: wgpu::BindGroupLayout) -> Self {
        let device = &ctx.device;
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("lightmap"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let empty = upload_atlas(
            device,
            &ctx.queue,
            [1, 1],
            &[&[0u8; 8][..]],
            None,
            &mut Uploader::default(),
        );
        let empty = lightmap_bind_group(device, &layout, &empty, &sampler, &[]);
        Self {
            layout,
            sampler,
            empty,
            atlases: Vec::new(),
            groups: HashMap::new(),
            source: None,
        }
    }

    /// Uploads `bake` unless it is the one on the GPU already (`None`
    /// drops the atlases); returns whether it was already there.
    pub(crate) fn sync(
        &mut self,
        ctx: &GpuContext,
        uploader: &mut Uploader,
        bake: Option<&Arc<BakeOutput>>,
    ) -> bool {
        let same = match (bake, &self.source) {
            (Some(b), Some(w)) => w.as_ptr() == Arc::as_ptr(b),
            (None, None) => true,
            _ => false,
        };
        if !same {
            self.upload(ctx, uploader, bake.map(|b| &**b));
            self.source = bake.map(Arc::downgrade);
        }
        same
    }

    /// Whether atlas `atlas` of the applied bake is on the GPU.
    pub(crate) fn has_atlas(&self, atlas: u32) -> bool {
        self.atlases
            .get(atlas as usize)
            .is_some_and(Option::is_some)
    }

    /// The bind group of an object's (atlas, layer set), or the empty one.
    pub(crate) fn group(&self, atlas: Option<(u32, u32)>) -> &wgpu::BindGroup {
        atlas
            .and_then(|a| self.groups.get(&a))
            .unwrap_or(&self.empty)
    }

    /// Makes one bind group per atlas of a bake (layers as an RGBA16F array,
    /// the Mixed-light mask as RGBA8); `None` drops them.
    fn upload(&mut self, ctx: &GpuContext, uploader: &mut Uploader, bake: Option<&BakeOutput>) {
        self.groups.clear();
        self.atlases.clear();
        let Some(bake) = bake else { return };
        for atlas in &bake.atlases {
            let slices: Vec<&[u8]> = atlas
                .layers
                .iter()
                .map(|l| bytemuck::cast_slice::<[half::f16; 4], u8>(&l.texels))
                .collect();
            let black = vec![0u8; atlas.size[0] as usize * atlas.size[1] as usize * 8];
            let slices = if slices.is_empty() {
                vec![&black[..]]
            } else {
                slices
            };
            let mask = atlas
                .mask
                .as_ref()
                .map(|m| bytemuck::cast_slice::<[u8; 4], u8>(m));
            let max = ctx.device.limits().max_texture_dimension_2d;
            if atlas.size[0] > max || atlas.size[1] > max {
                log::error!(
                    "lightmap atlas of {}x{} texels exceeds this device's {max}: its objects are \
                     lit per fragment (bake with a smaller max_atlas_size)",
                    atlas.size[0],
                    atlas.size[1]
                );
                self.atlases.push(None);
                continue;
            }
            let gpu = upload_atlas(&ctx.device, &ctx.queue, atlas.size, &slices, mask, uploader);
            self.atlases.push(Some(gpu));
        }
    }

    /// The bind group of an atlas for an object sampling the layer set
    /// `bits` (made once per distinct pair).
    pub(crate) fn ensure_group(
        &mut self,
        device: &wgpu::Device,
        atlas: u32,
        bits: u32,
        slices: &[u32],
    ) {
        if self.groups.contains_key(&(atlas, bits)) {
            return;
        }
        let Some(Some(gpu)) = self.atlases.get(atlas as usize) else {
            return;
        };
        let group = lightmap_bind_group(device, &self.layout, gpu, &self.sampler, slices);
        self.groups.insert((atlas, bits), group);
    }
}

/// One atlas on the GPU: its layers as one RGBA16F array, a
/// single-layer view of each slice (what the unrolled slots bind), and the
/// Mixed lights' mask.
struct GpuAtlas {
    array: wgpu::TextureView,
    slices: Vec<wgpu::TextureView>,
    mask: wgpu::TextureView,
}

/// Creates and uploads an atlas's textures (`slices`: RGBA16F bytes per
/// layer; `mask`: RGBA8 bytes, `None` = no Mixed light reaches it).
fn upload_atlas(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    size: [u32; 2],
    slices: &[&[u8]],
    mask: Option<&[u8]>,
    uploader: &mut Uploader,
) -> GpuAtlas {
    let layers = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("lightmap layers"),
        size: wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: slices.len() as u32,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba16Float,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    for (i, bytes) in slices.iter().enumerate() {
        uploader.write_texture_layer(queue, &layers, i as u32, size, 8, bytes);
    }
    let mask_size = if mask.is_some() { size } else { [1, 1] };
    let mask_texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("shadow mask"),
        size: wgpu::Extent3d {
            width: mask_size[0],
            height: mask_size[1],
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8Unorm,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    // No mask: no Mixed light reaches the atlas (the shader skips them all).
    let none_visible = [0u8; 4];
    uploader.write_texture_layer(
        queue,
        &mask_texture,
        0,
        mask_size,
        4,
        mask.unwrap_or(&none_visible),
    );
    GpuAtlas {
        array: layers.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        }),
        slices: (0..slices.len() as u32)
            .map(|i| {
                layers.create_view(&wgpu::TextureViewDescriptor {
                    dimension: Some(wgpu::TextureViewDimension::D2),
                    base_array_layer: i,
                    array_layer_count: Some(1),
                    ..Default::default()
                })
            })
            .collect(),
        mask: mask_texture.create_view(&Default::default()),
    }
}

/// Binds an atlas for one set of layers: the array (looped path), the
/// mask, the sampler, and the slices of the first four layers in `slots`
/// (unrolled path; unused slots bind slice 0, never sampled).
fn lightmap_bind_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    atlas: &GpuAtlas,
    sampler: &wgpu::Sampler,
    slots: &[u32],
) -> wgpu::BindGroup {
    let slot = |k: usize| {
        let slice = slots.get(k).copied().unwrap_or(0) as usize;
        wgpu::BindingResource::TextureView(&atlas.slices[slice.min(atlas.slices.len() - 1)])
    };
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("lightmap"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(&atlas.array),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(&atlas.mask),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(sampler),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: slot(0),
            },
            wgpu::BindGroupEntry {
                binding: 4,
                resource: slot(1),
            },
            wgpu::BindGroupEntry {
                binding: 5,
                resource: slot(2),
            },
            wgpu::BindGroupEntry {
                binding: 6,
                resource: slot(3),
            },
        ],
    })
}
