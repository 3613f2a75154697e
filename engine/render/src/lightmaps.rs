//! The lightmap manager: the applied bake's atlases on the GPU (layers as
//! one RGBA16F array, the Mixed lights' mask), each atlas's composite (the
//! weighted sum of its layers in one RGBA16F texture), and one bind group
//! per atlas.
//!
//! Data comes from the [`phong_core::lightmap::Lightmaps`] resource (a bake
//! applied to the World), uploaded once per bake, and from the layer
//! weights of the gathered light block. When a weight or the bake changes,
//! the composites are redrawn on the GPU (one full-screen triangle per
//! atlas, `shaders/composite.wgsl`), recorded into the host's encoder ahead
//! of the forward pass; an idle frame records and writes nothing. The
//! composite goes to the forward pass as bind group 2, so a fragment samples
//! one texture whatever the number of layers. Objects without a lightmap
//! bind an empty group their shader never reads.

use std::sync::{Arc, Weak};

use bytemuck::{Pod, Zeroable};
use phong_core::lightmap::BakeOutput;

use crate::context::GpuContext;
use crate::upload::Uploader;

/// Format of the layers and of the composite.
const LIGHTMAP_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// Most layers a bake has (the light block's 8 x vec4 weights).
const MAX_LAYERS: usize = 32;

/// The composite pass's uniform (WGSL `Composite` in `composite.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub(crate) struct CompositeUniform {
    /// Weight of array slice s at `[s / 4][s % 4]`.
    pub(crate) weights: [[f32; 4]; 8],
    /// Slices in the atlas's layer array.
    pub(crate) count: u32,
    /// Padding.
    pub(crate) _pad0: u32,
    /// Padding.
    pub(crate) _pad1: u32,
    /// Padding.
    pub(crate) _pad2: u32,
}

/// The applied bake on the GPU.
pub(crate) struct Lightmaps {
    layout: wgpu::BindGroupLayout,
    composite_layout: wgpu::BindGroupLayout,
    composite_pipeline: wgpu::RenderPipeline,
    /// Bilinear, edge-clamped: lightmaps have no mips (their density is
    /// already low) and charts are dilated into their gutters.
    sampler: wgpu::Sampler,
    /// Bound for objects without a lightmap (their shader reads nothing).
    empty: wgpu::BindGroup,
    /// The applied bake's atlases (`None`: larger than the device allows;
    /// its objects are lit per fragment).
    atlases: Vec<Option<GpuAtlas>>,
    /// Which bake the atlases were made from.
    source: Option<Weak<BakeOutput>>,
    /// The layer weights the composites hold once the pending passes are
    /// recorded (`None`: not yet).
    composited: Option<[[f32; 4]; 8]>,
    /// Composite passes handed out for recording so far.
    passes: u64,
}

/// Side of the square tiles a weight change redraws, texels.
const TILE: u32 = 64;

/// A composite pass to record: which atlas, and either the whole atlas
/// (cleared first) or the texel rectangles `[x0, y0, x1, y1)` to redraw
/// (the rest keeps its texels): the tiles that the changed layers light.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct CompositePass {
    atlas: usize,
    rects: Vec<[u32; 4]>,
    whole: bool,
}

impl Lightmaps {
    /// Builds the composite pipeline from an edited `composite.wgsl` (hot
    /// reload), its creation errors caught; nothing changes until
    /// [`Self::set_composite_pipeline`].
    pub(crate) fn build_composite(
        &self,
        ctx: &GpuContext,
        source: &str,
    ) -> Result<wgpu::RenderPipeline, crate::GpuError> {
        ctx.scoped("lightmap composite shader creation", || {
            composite_pipeline(&ctx.device, &self.composite_layout, source)
        })
    }

    /// Puts a pipeline from [`Self::build_composite`] in use; every atlas is
    /// composited again at the next frame, so the edit shows.
    pub(crate) fn set_composite_pipeline(&mut self, pipeline: wgpu::RenderPipeline) {
        self.composite_pipeline = pipeline;
        self.composited = None;
    }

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
        let composite_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("lightmap composite"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let composite_pipeline =
            composite_pipeline(device, &composite_layout, phong_shaders::COMPOSITE);
        let empty = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("no lightmap"),
            ..empty_descriptor()
        });
        let empty_mask = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("no shadow mask"),
            format: wgpu::TextureFormat::Rgba8Unorm,
            ..empty_descriptor()
        });
        let empty_ids = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("no mask lights"),
            format: wgpu::TextureFormat::Rgba16Uint,
            ..empty_descriptor()
        });
        let empty = lightmap_bind_group(
            device,
            &layout,
            [
                &empty.create_view(&Default::default()),
                &empty_mask.create_view(&Default::default()),
                &empty_ids.create_view(&Default::default()),
            ],
            &sampler,
        );
        Self {
            layout,
            composite_layout,
            composite_pipeline,
            sampler,
            empty,
            atlases: Vec::new(),
            source: None,
            composited: None,
            passes: 0,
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

    /// The bind group of an object's atlas, or the empty one.
    pub(crate) fn group(&self, atlas: Option<u32>) -> &wgpu::BindGroup {
        atlas
            .and_then(|a| self.atlases.get(a as usize))
            .and_then(Option::as_ref)
            .map_or(&self.empty, |a| &a.group)
    }

    /// Composite passes recorded so far.
    pub(crate) fn composite_passes(&self) -> u64 {
        self.passes
    }

    /// Writes each atlas's slice weights when the layer weights (`w_g` at
    /// `[g / 4][g % 4]`, as in the light block) differ from those the
    /// composites hold, and marks for redrawing the tiles the changed layers
    /// light (every texel after a new bake).
    pub(crate) fn set_weights(
        &mut self,
        ctx: &GpuContext,
        uploader: &mut Uploader,
        weights: &[[f32; 4]; 8],
    ) {
        if self.composited.as_ref() == Some(weights) {
            return;
        }
        let old = self.composited;
        let weight = |w: &[[f32; 4]; 8], g: u32| w[g as usize / 4][g as usize % 4];
        for atlas in self.atlases.iter_mut().flatten() {
            // The texels whose sum moves: the tiles lit by the layers whose
            // weight changed (all of them after a new bake).
            let whole = old.is_none() || atlas.pending_whole;
            let mut any = whole;
            for (s, &g) in atlas.slice_layers.iter().enumerate() {
                if whole || old.is_some_and(|o| weight(&o, g) == weight(weights, g)) {
                    continue;
                }
                for (d, &lit) in atlas.pending_tiles.iter_mut().zip(&atlas.slice_tiles[s]) {
                    *d |= lit;
                    any |= lit;
                }
            }
            atlas.pending_whole = whole;
            if !any {
                continue;
            }
            let mut u = CompositeUniform::zeroed();
            u.count = atlas.slice_layers.len() as u32;
            for (s, &g) in atlas.slice_layers.iter().enumerate() {
                u.weights[s / 4][s % 4] = weight(weights, g);
            }
            uploader.write_buffer(&ctx.queue, &atlas.weights, 0, bytemuck::bytes_of(&u));
        }
        self.composited = Some(*weights);
    }

    /// The composite passes due (each atlas at most once), handed out for
    /// recording: after this they count as done.
    pub(crate) fn take_pending(&mut self) -> Vec<CompositePass> {
        let mut out = Vec::new();
        for (i, atlas) in self.atlases.iter_mut().enumerate() {
            let Some(a) = atlas else { continue };
            let whole = std::mem::take(&mut a.pending_whole);
            let rects = tile_rects(&a.pending_tiles, a.size);
            a.pending_tiles.iter_mut().for_each(|t| *t = false);
            if whole || !rects.is_empty() {
                out.push(CompositePass {
                    atlas: i,
                    rects: if whole {
                        vec![[0, 0, a.size[0], a.size[1]]]
                    } else {
                        rects
                    },
                    whole,
                });
            }
        }
        self.passes += out.len() as u64;
        out
    }

    /// Records composite passes ([`Self::take_pending`]) into `encoder`:
    /// one triangle per atlas, scissored to the texels that change.
    pub(crate) fn record_composites(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        passes: &[CompositePass],
    ) {
        for p in passes {
            let Some(Some(atlas)) = self.atlases.get(p.atlas) else {
                continue;
            };
            let load = if p.whole {
                wgpu::LoadOp::Clear(wgpu::Color::BLACK)
            } else {
                wgpu::LoadOp::Load
            };
            let mut pass =
                crate::begin_color_pass(encoder, "lightmap composite", &atlas.composite, load);
            pass.set_pipeline(&self.composite_pipeline);
            pass.set_bind_group(0, &atlas.composite_group, &[]);
            for &[x0, y0, x1, y1] in &p.rects {
                pass.set_scissor_rect(x0, y0, x1 - x0, y1 - y0);
                pass.draw(0..3, 0..1);
            }
        }
    }

    /// The composite texture of an atlas (for read-back).
    pub(crate) fn composite_texture(&self, atlas: u32) -> Option<&wgpu::Texture> {
        self.atlases
            .get(atlas as usize)
            .and_then(Option::as_ref)
            .map(|a| &a.composite_texture)
    }

    /// Uploads every atlas of a bake (layers as an RGBA16F array, the
    /// Mixed-light mask as RGBA8) with its composite and bind groups;
    /// `None` drops them. The composites are drawn at the next recording.
    fn upload(&mut self, ctx: &GpuContext, uploader: &mut Uploader, bake: Option<&BakeOutput>) {
        self.atlases.clear();
        self.composited = None;
        let Some(bake) = bake else { return };
        for atlas in &bake.atlases {
            let slices: Vec<&[u8]> = atlas
                .layers
                .iter()
                .take(MAX_LAYERS)
                .map(|l| bytemuck::cast_slice::<[half::f16; 4], u8>(&l.texels))
                .collect();
            let black = vec![0u8; atlas.size[0] as usize * atlas.size[1] as usize * 8];
            let slice_layers: Vec<u32> = atlas
                .layers
                .iter()
                .take(MAX_LAYERS)
                .map(|l| l.layer)
                .collect();
            let slice_tiles = atlas
                .layers
                .iter()
                .take(MAX_LAYERS)
                .map(|l| lit_tiles(&l.texels, atlas.size))
                .collect();
            let slices = if slices.is_empty() {
                vec![&black[..]]
            } else {
                slices
            };
            let mask = atlas
                .mask
                .as_ref()
                .map(|m| bytemuck::cast_slice::<[u8; 4], u8>(m));
            let mask_lights = atlas
                .mask_lights
                .as_ref()
                .filter(|_| mask.is_some())
                .map(|m| bytemuck::cast_slice::<[u16; 4], u8>(m));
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
            let mut gpu = self.upload_atlas(
                ctx,
                atlas.size,
                &slices,
                slice_layers,
                (mask, mask_lights),
                uploader,
            );
            gpu.pending_tiles = vec![false; tile_count(atlas.size)];
            gpu.slice_tiles = slice_tiles;
            self.atlases.push(Some(gpu));
        }
    }

    /// Creates and uploads an atlas's textures (`slices`: RGBA16F bytes per
    /// layer; `mask`: RGBA8 bytes, `None` = no Mixed light reaches it), its
    /// composite target and its bind groups.
    fn upload_atlas(
        &self,
        ctx: &GpuContext,
        size: [u32; 2],
        slices: &[&[u8]],
        slice_layers: Vec<u32>,
        (mask, mask_lights): (Option<&[u8]>, Option<&[u8]>),
        uploader: &mut Uploader,
    ) -> GpuAtlas {
        let device = &ctx.device;
        let layers = upload_layers(ctx, uploader, size, slices);
        let composite_texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("lightmap composite"),
            size: extent(size, 1),
            usage: wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC,
            ..empty_descriptor()
        });
        let mask_texture = upload_mask(ctx, uploader, size, mask);
        let ids_texture = upload_mask_lights(ctx, uploader, size, mask_lights);
        let (weights, composite_group) = self.composite_inputs(device, &layers);
        let composite = composite_texture.create_view(&Default::default());
        let group = lightmap_bind_group(
            device,
            &self.layout,
            [
                &composite,
                &mask_texture.create_view(&Default::default()),
                &ids_texture.create_view(&Default::default()),
            ],
            &self.sampler,
        );
        GpuAtlas {
            size,
            composite_texture,
            composite,
            slice_layers,
            slice_tiles: Vec::new(),
            pending_tiles: Vec::new(),
            pending_whole: false,
            weights,
            composite_group,
            group,
        }
    }

    /// The composite pass's inputs for an atlas's `layers`: its weight
    /// uniform (written when the weights change) and the bind group of the
    /// layers and weights.
    fn composite_inputs(
        &self,
        device: &wgpu::Device,
        layers: &wgpu::Texture,
    ) -> (wgpu::Buffer, wgpu::BindGroup) {
        let weights = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("lightmap composite weights"),
            size: std::mem::size_of::<CompositeUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let array = layers.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let composite_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("lightmap composite"),
            layout: &self.composite_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&array),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: weights.as_entire_binding(),
                },
            ],
        });
        (weights, composite_group)
    }
}

/// Tiles of an atlas of `size` texels (row-major, [`TILE`] texels a side).
fn tile_count(size: [u32; 2]) -> usize {
    (size[0].div_ceil(TILE) * size[1].div_ceil(TILE)) as usize
}

/// Which tiles of a layer hold a texel whose colour is not black.
fn lit_tiles(texels: &[[half::f16; 4]], size: [u32; 2]) -> Vec<bool> {
    let tiles_x = size[0].div_ceil(TILE);
    let mut lit = vec![false; tile_count(size)];
    for (i, t) in texels.iter().enumerate() {
        if t[..3].iter().any(|c| c.to_bits() & 0x7fff != 0) {
            let (x, y) = (i as u32 % size[0], i as u32 / size[0]);
            lit[((y / TILE) * tiles_x + x / TILE) as usize] = true;
        }
    }
    lit
}

/// The marked tiles as rectangles: runs of marked tiles along each tile
/// row, clipped to the atlas.
fn tile_rects(tiles: &[bool], size: [u32; 2]) -> Vec<[u32; 4]> {
    let tiles_x = size[0].div_ceil(TILE);
    let mut out = Vec::new();
    for (ty, row) in tiles.chunks(tiles_x.max(1) as usize).enumerate() {
        let ty = ty as u32;
        let mut x = 0;
        while x < row.len() {
            if !row[x] {
                x += 1;
                continue;
            }
            let start = x;
            while x < row.len() && row[x] {
                x += 1;
            }
            out.push([
                start as u32 * TILE,
                ty * TILE,
                (x as u32 * TILE).min(size[0]),
                ((ty + 1) * TILE).min(size[1]),
            ]);
        }
    }
    out
}

/// The extent of an atlas of `size` texels with `layers` layers.
fn extent(size: [u32; 2], layers: u32) -> wgpu::Extent3d {
    wgpu::Extent3d {
        width: size[0],
        height: size[1],
        depth_or_array_layers: layers,
    }
}

/// The atlas's layers as one RGBA16F array texture, each of `slices`
/// (one layer's bytes) uploaded.
fn upload_layers(
    ctx: &GpuContext,
    uploader: &mut Uploader,
    size: [u32; 2],
    slices: &[&[u8]],
) -> wgpu::Texture {
    let (device, queue) = (&ctx.device, &ctx.queue);
    let layers = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("lightmap layers"),
        size: extent(size, slices.len() as u32),
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        ..empty_descriptor()
    });
    for (i, bytes) in slices.iter().enumerate() {
        uploader.write_texture_layer(queue, &layers, i as u32, size, 8, bytes);
    }
    layers
}

/// The atlas's shadow mask (RGBA8), uploaded; 1 x 1 of none visible
/// without a mask.
fn upload_mask(
    ctx: &GpuContext,
    uploader: &mut Uploader,
    size: [u32; 2],
    mask: Option<&[u8]>,
) -> wgpu::Texture {
    let (device, queue) = (&ctx.device, &ctx.queue);
    let mask_size = if mask.is_some() { size } else { [1, 1] };
    let mask_texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("shadow mask"),
        size: wgpu::Extent3d {
            width: mask_size[0],
            height: mask_size[1],
            depth_or_array_layers: 1,
        },
        format: wgpu::TextureFormat::Rgba8Unorm,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        ..empty_descriptor()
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
    mask_texture
}

/// The Mixed light of each mask channel per texel (RGBA16 unsigned,
/// nearest: indices do not filter), uploaded; 1 x 1 of none without a
/// mask.
fn upload_mask_lights(
    ctx: &GpuContext,
    uploader: &mut Uploader,
    size: [u32; 2],
    mask_lights: Option<&[u8]>,
) -> wgpu::Texture {
    let (device, queue) = (&ctx.device, &ctx.queue);
    let ids_size = if mask_lights.is_some() { size } else { [1, 1] };
    let ids_texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("mask lights"),
        size: wgpu::Extent3d {
            width: ids_size[0],
            height: ids_size[1],
            depth_or_array_layers: 1,
        },
        format: wgpu::TextureFormat::Rgba16Uint,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        ..empty_descriptor()
    });
    let no_ids = [0u8; 8];
    uploader.write_texture_layer(
        queue,
        &ids_texture,
        0,
        ids_size,
        8,
        mask_lights.unwrap_or(&no_ids),
    );
    ids_texture
}

/// A 1x1 RGBA16F texture binding only: the base the atlas textures change.
fn empty_descriptor() -> wgpu::TextureDescriptor<'static> {
    wgpu::TextureDescriptor {
        label: None,
        size: wgpu::Extent3d {
            width: 1,
            height: 1,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: LIGHTMAP_FORMAT,
        usage: wgpu::TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    }
}

/// One atlas on the GPU: the composite the forward pass samples, what the
/// composite pass reads (the layer array through `composite_group`, the
/// slice weights), and the forward pass's bind group (composite, mask,
/// sampler).
struct GpuAtlas {
    size: [u32; 2],
    composite_texture: wgpu::Texture,
    composite: wgpu::TextureView,
    /// The bake layer of each array slice.
    slice_layers: Vec<u32>,
    /// Per slice, which tiles hold a non-black texel: what a change of its
    /// weight redraws.
    slice_tiles: Vec<Vec<bool>>,
    /// Tiles due for redrawing at the next recording.
    pending_tiles: Vec<bool>,
    /// The whole atlas is due (a new bake).
    pending_whole: bool,
    weights: wgpu::Buffer,
    composite_group: wgpu::BindGroup,
    group: wgpu::BindGroup,
}

/// The forward pass's group 2: the composite, the mask, the sampler, the
/// mask's light indices, the Mixed lights' slots.
fn lightmap_bind_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    [composite, mask, ids]: [&wgpu::TextureView; 3],
    sampler: &wgpu::Sampler,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("lightmap"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(composite),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(mask),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(sampler),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: wgpu::BindingResource::TextureView(ids),
            },
        ],
    })
}

/// The lightmap composite's pipeline from its WGSL source.
fn composite_pipeline(
    device: &wgpu::Device,
    composite_layout: &wgpu::BindGroupLayout,
    source: &str,
) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("lightmap composite"),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("lightmap composite"),
        bind_group_layouts: &[Some(composite_layout)],
        immediate_size: 0,
    });
    crate::FullscreenPipeline {
        label: "lightmap composite",
        module: &module,
        layout: Some(&pipeline_layout),
        target: LIGHTMAP_FORMAT.into(),
        depth_stencil: None,
        samples: 1,
    }
    .build(device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use half::f16;

    #[test]
    fn lit_tiles_and_their_rectangles_cover_exactly_the_lit_texels() {
        // 150 x 70 texels: 3 x 2 tiles, the last column and row partial.
        let size = [150, 70];
        let mut texels = vec![[f16::ZERO; 4]; 150 * 70];
        let lit = f16::from_f32(0.5);
        // Lit: texel (10, 10) in tile (0, 0), texel (149, 69) in tile
        // (2, 1), texel (70, 5) in tile (1, 0); alpha alone lights nothing.
        texels[10 * 150 + 10][1] = lit;
        texels[69 * 150 + 149][0] = lit;
        texels[5 * 150 + 70][2] = lit;
        texels[40 * 150 + 20][3] = lit;
        let tiles = lit_tiles(&texels, size);
        assert_eq!(tiles, vec![true, true, false, false, false, true]);
        assert_eq!(
            tile_rects(&tiles, size),
            vec![[0, 0, 128, 64], [128, 64, 150, 70]]
        );
        assert!(tile_rects(&[false; 6], size).is_empty());
        assert_eq!(tile_count(size), 6);
    }
}
