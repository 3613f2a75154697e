//! The texture manager: one GPU texture (with mips) per distinct
//! [`TextureData`] and colour space, one sampler per distinct
//! [`SamplerSettings`], and the placeholder bound in unused slots.
//!
//! Data comes from the maps of [`phong_core::components::PhongMaterial`]s,
//! keyed by the data's `Arc` address and its colour space; it goes to the
//! object manager's bind groups. A copy is dropped once its source data is
//! gone.

use std::collections::HashMap;
use std::sync::{Arc, Weak};

use phong_core::components::{FilterMode, SamplerSettings, TextureData, TextureRef, WrapMode};

use crate::context::GpuContext;
use crate::upload::Uploader;

/// A texture's identity: its data's address and whether it is sRGB.
pub(crate) type TextureKey = (usize, bool);

/// A bound map: its texture's key and its sampler.
pub(crate) type SlotBinding = (TextureKey, SamplerSettings);

struct GpuTexture {
    source: Weak<TextureData>,
    view: wgpu::TextureView,
}

/// Every uploaded texture and sampler.
pub(crate) struct Textures {
    map: HashMap<TextureKey, GpuTexture>,
    /// One sampler per distinct setting (the default one is created first:
    /// it is bound in unused slots).
    samplers: HashMap<SamplerSettings, wgpu::Sampler>,
    /// Bound in unused texture slots; never sampled (the permutation
    /// without a map has no sampling code).
    white: wgpu::TextureView,
}

impl Textures {
    pub(crate) fn new(device: &wgpu::Device) -> Self {
        let default = SamplerSettings::default();
        let white = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("unused slot"),
            size: wgpu::Extent3d {
                width: 1,
                height: 1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        Self {
            map: HashMap::new(),
            samplers: HashMap::from([(default, create_sampler(device, &default))]),
            white: white.create_view(&Default::default()),
        }
    }

    /// Uploads a map's texture (with its mip chain) the first time it is
    /// seen; returns its key.
    pub(crate) fn upload(
        &mut self,
        ctx: &GpuContext,
        uploader: &mut Uploader,
        t: &TextureRef,
    ) -> TextureKey {
        let key = (Arc::as_ptr(&t.data) as usize, t.srgb);
        if self
            .map
            .get(&key)
            .is_some_and(|g| g.source.strong_count() > 0)
        {
            return key;
        }
        let levels = phong_core::texture::mip_chain(&t.data, t.srgb);
        let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(&t.data.label),
            size: wgpu::Extent3d {
                width: t.data.width,
                height: t.data.height,
                depth_or_array_layers: 1,
            },
            mip_level_count: levels.len() as u32,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: if t.srgb {
                wgpu::TextureFormat::Rgba8UnormSrgb
            } else {
                wgpu::TextureFormat::Rgba8Unorm
            },
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        for (i, l) in levels.iter().enumerate() {
            uploader
                .write_texture_level(&ctx.queue, &texture, i as u32, l.width, l.height, &l.rgba8);
        }
        self.map.insert(
            key,
            GpuTexture {
                source: Arc::downgrade(&t.data),
                view: texture.create_view(&Default::default()),
            },
        );
        key
    }

    /// The sampler for `settings`, created on first use.
    pub(crate) fn ensure_sampler(&mut self, device: &wgpu::Device, settings: SamplerSettings) {
        self.samplers
            .entry(settings)
            .or_insert_with(|| create_sampler(device, &settings));
    }

    /// The view bound for a slot (the placeholder when the slot is empty).
    pub(crate) fn view(&self, slot: Option<SlotBinding>) -> &wgpu::TextureView {
        slot.and_then(|(k, _)| self.map.get(&k))
            .map_or(&self.white, |t| &t.view)
    }

    /// The sampler bound for a slot (the default one when it is empty).
    pub(crate) fn sampler(&self, slot: Option<SlotBinding>) -> &wgpu::Sampler {
        let settings = slot.map_or_else(SamplerSettings::default, |(_, s)| s);
        &self.samplers[&settings]
    }

    /// Forgets copies whose source data is gone.
    pub(crate) fn sweep(&mut self) {
        self.map.retain(|_, t| t.source.strong_count() > 0);
    }
}

/// A wgpu sampler for `s` (the same settings on both axes of a 2D map;
/// `w` repeats).
fn create_sampler(device: &wgpu::Device, s: &SamplerSettings) -> wgpu::Sampler {
    let address = |w: WrapMode| match w {
        WrapMode::Repeat => wgpu::AddressMode::Repeat,
        WrapMode::MirroredRepeat => wgpu::AddressMode::MirrorRepeat,
        WrapMode::ClampToEdge => wgpu::AddressMode::ClampToEdge,
    };
    let filter = |f: FilterMode| match f {
        FilterMode::Nearest => wgpu::FilterMode::Nearest,
        FilterMode::Linear => wgpu::FilterMode::Linear,
    };
    device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("material"),
        address_mode_u: address(s.wrap_u),
        address_mode_v: address(s.wrap_v),
        address_mode_w: wgpu::AddressMode::Repeat,
        mag_filter: filter(s.mag_filter),
        min_filter: filter(s.min_filter),
        mipmap_filter: match s.mipmap_filter {
            FilterMode::Nearest => wgpu::MipmapFilterMode::Nearest,
            FilterMode::Linear => wgpu::MipmapFilterMode::Linear,
        },
        ..Default::default()
    })
}
