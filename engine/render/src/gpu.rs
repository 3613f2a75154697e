//! The GPU side: device context, the counting uploader, GPU copies of
//! meshes, textures, object and view uniforms, pipelines, and the forward
//! pass.
//!
//! Data comes from the ECS (through [`prepare_gpu`], a change-detected
//! system) and from [`GatheredLights`]; it goes to a host-provided target
//! view ([`Renderer::render`]) or to an [`OffscreenTarget`] that is read back
//! for PNGs and tests. The engine never creates the device for a host:
//! [`GpuContext::headless`] exists for the command line and tests.
//!
//! Every byte written to the GPU goes through [`Uploader`], which counts
//! writes and bytes, so tests can assert that an unchanged frame writes
//! nothing.

use std::collections::HashMap;
use std::sync::{Arc, Weak};

use bevy_ecs::prelude::*;
use bytemuck::{Pod, Zeroable};
use glam::{DMat3, DVec3, Mat4};
use thiserror::Error;

use crate::shader::{LOOPED_LAYERS, ShaderError, ShaderKey, UNROLLED_LAYERS};
use phong_core::components::{
    AlphaMode, FilterMode, GlobalTransform, LightmapUv, Mesh, MeshData, PhongMaterial,
    RenderSettings, SamplerSettings, SceneSettings, Shading, ShadingMethod, StaticGeometry,
    TextureData, TextureRef, ToneMapping, WrapMode, effective_shading,
};
use phong_core::gather::{ActiveView, GatheredLights, LIGHT_HEADER_SIZE, LIGHT_STRIDE};
use phong_core::lightmap::{Lightmapped, Lightmaps};
use phong_core::view::View;

/// Tone-mapping code for none (shared with WGSL).
pub const TONE_MAP_NONE: u32 = 0;
/// Tone-mapping code for Reinhard (shared with WGSL).
pub const TONE_MAP_REINHARD: u32 = 1;
/// Depth format: 32-bit float with reversed Z (near = 1, far = 0).
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// GPU errors, typed.
#[derive(Debug, Error)]
pub enum GpuError {
    /// No adapter: on a machine without a GPU, lavapipe is missing.
    #[error(
        "no GPU adapter found ({0}). On a machine without a GPU install Mesa's software Vulkan \
         driver: `apt-get install mesa-vulkan-drivers libvulkan1` (lavapipe)"
    )]
    NoAdapter(String),
    /// The device could not be created.
    #[error("cannot create a wgpu device: {0}")]
    Device(String),
    /// A validation or out-of-memory error caught by an error scope.
    #[error("wgpu error during {during}: {message}")]
    Wgpu {
        /// What the engine was doing.
        during: &'static str,
        /// wgpu's message.
        message: String,
    },
    /// A shader permutation did not compose.
    #[error(transparent)]
    Shader(#[from] ShaderError),
    /// The target does not have the size the view was set up for.
    #[error("target is {got:?} but RenderSettings say {want:?}")]
    TargetSize {
        /// Target size.
        got: (u32, u32),
        /// Configured size.
        want: (u32, u32),
    },
    /// Reading a frame back failed.
    #[error("read-back failed: {0}")]
    Readback(String),
}

/// The device and queue a host lends the engine (a resource). Cloning is
/// cheap: wgpu handles are reference counted.
#[derive(Resource, Clone, Debug)]
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter's name, driver and type, for reports.
    pub adapter_info: wgpu::AdapterInfo,
}

impl GpuContext {
    /// Wraps a host's device and queue.
    pub fn new(device: wgpu::Device, queue: wgpu::Queue, adapter_info: wgpu::AdapterInfo) -> Self {
        Self {
            device,
            queue,
            adapter_info,
        }
    }

    /// Creates a device with no window (for the command line and tests).
    /// Limits are the adapter's own, so the light UBO gets the full uniform
    /// binding size.
    pub fn headless() -> Result<Self, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY),
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let adapter_info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("phong_engine"),
            required_features: wgpu::Features::empty(),
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        Ok(Self {
            device,
            queue,
            adapter_info,
        })
    }

    /// The known problem of this adapter's driver, if any
    /// ([`crate::driver::known_issue`]).
    pub fn driver_issue(&self) -> Option<crate::driver::DriverIssue> {
        crate::driver::known_issue(&self.adapter_info)
    }

    /// "name (driver, type)" for reports.
    pub fn describe(&self) -> String {
        let i = &self.adapter_info;
        format!(
            "{} ({} {}, {:?}, {:?})",
            i.name, i.driver, i.driver_info, i.device_type, i.backend
        )
    }

    /// Runs `f` inside validation and out-of-memory error scopes and returns
    /// the first error as a typed error.
    pub fn scoped<T>(&self, during: &'static str, f: impl FnOnce() -> T) -> Result<T, GpuError> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let value = f();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
        match v.or(o) {
            Some(e) => Err(GpuError::Wgpu {
                during,
                message: e.to_string(),
            }),
            None => Ok(value),
        }
    }
}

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
pub struct Uploader {
    stats: UploadStats,
}

impl Uploader {
    /// Writes `data` into `buffer` at `offset`.
    pub fn write_buffer(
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
    pub fn write_texture_level(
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
    pub fn write_texture_layer(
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
    pub fn stats(&self) -> UploadStats {
        self.stats
    }
}

/// The view uniform (WGSL `ViewUniform`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ViewUniform {
    /// `clip_from_relative`, relative = world - camera position.
    pub clip_from_relative: [[f32; 4]; 4],
    /// Camera forward, world axes.
    pub forward: [f32; 3],
    /// 1 for an orthographic camera.
    pub orthographic: u32,
    /// Exposure.
    pub exposure: f32,
    /// Tone-mapping code.
    pub tone_mapping: u32,
    /// Padding.
    pub _pad: [f32; 2],
}

/// Per-object uniform (WGSL `ObjectUniform`): camera-relative transform,
/// normal matrix and material parameters.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ObjectUniform {
    /// Camera-relative `world_from_local`.
    pub world_from_local: [[f32; 4]; 4],
    /// Normal matrix, three columns padded to vec4.
    pub normal_from_local: [[f32; 4]; 3],
    /// c_a.
    pub ambient: [f32; 3],
    /// n.
    pub shininess: f32,
    /// c_d.
    pub diffuse: [f32; 3],
    /// Material alpha.
    pub alpha: f32,
    /// c_s.
    pub specular: [f32; 3],
    /// Mask cutoff.
    pub alpha_cutoff: f32,
    /// Emission.
    pub emission: [f32; 3],
    /// Padding.
    pub _pad: f32,
    /// Diffuse map UV transform row 0 (w = UV set).
    pub diffuse_uv_u: [f32; 4],
    /// Diffuse map UV transform row 1.
    pub diffuse_uv_v: [f32; 4],
    /// Specular map UV transform row 0 (w = UV set).
    pub specular_uv_u: [f32; 4],
    /// Specular map UV transform row 1.
    pub specular_uv_v: [f32; 4],
    /// Emission map UV transform row 0 (w = UV set).
    pub emission_uv_u: [f32; 4],
    /// Emission map UV transform row 1.
    pub emission_uv_v: [f32; 4],
    /// Ambient map UV transform row 0 (w = UV set).
    pub ambient_uv_u: [f32; 4],
    /// Ambient map UV transform row 1.
    pub ambient_uv_v: [f32; 4],
    /// Bit g: lightmap layer g reaches this object.
    pub lightmap_layers: u32,
    /// Bit g: the object's atlas has an array slice for layer g.
    pub atlas_layers: u32,
    /// Padding.
    pub _pad2: [u32; 2],
    /// Layer g of each unrolled lightmap slot (the weight index; the slot's
    /// texture is bound in the lightmap bind group).
    pub lightmap_slot_layer: [u32; 4],
}

fn uv_rows(map: &Option<TextureRef>) -> ([f32; 4], [f32; 4]) {
    match map {
        None => ([1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]),
        Some(t) => {
            let m = t.transform.to_mat3();
            let set = if t.uv_set == 1 { 1.0 } else { 0.0 };
            (
                [m.x_axis.x, m.y_axis.x, m.z_axis.x, set],
                [m.x_axis.y, m.y_axis.y, m.z_axis.y, 0.0],
            )
        }
    }
}

impl ObjectUniform {
    /// The packed normal matrix of a world transform
    /// ([`phong_core::transform::normal_from_local`]), columns padded to vec4.
    pub fn pack_normal_matrix(global: &GlobalTransform) -> [[f32; 4]; 3] {
        let n: DMat3 = phong_core::transform::normal_from_local(&global.0);
        let col = |v: DVec3| [v.x as f32, v.y as f32, v.z as f32, 0.0];
        [col(n.x_axis), col(n.y_axis), col(n.z_axis)]
    }

    /// Packs an object: `world_from_local` made camera-relative in f64, then
    /// narrowed; `normal_from_local` from [`Self::pack_normal_matrix`]
    /// (computed only when the transform changes).
    pub fn new(
        global: &GlobalTransform,
        camera_position: DVec3,
        m: &PhongMaterial,
        normal_from_local: [[f32; 4]; 3],
    ) -> Self {
        let mut rel = global.0;
        rel.translation -= camera_position;
        let world_from_local = Mat4::from(rel.as_affine3a()).to_cols_array_2d();
        let (du, dv) = uv_rows(&m.diffuse_map);
        let (su, sv) = uv_rows(&m.specular_map);
        let (eu, ev) = uv_rows(&m.emission_map);
        let (au, av) = uv_rows(&m.ambient_map);
        Self {
            world_from_local,
            normal_from_local,
            ambient: m.ambient.to_array(),
            shininess: m.shininess,
            diffuse: m.diffuse.to_array(),
            alpha: m.alpha,
            specular: m.specular.to_array(),
            alpha_cutoff: match m.alpha_mode {
                AlphaMode::Mask { cutoff } => cutoff,
                _ => 0.0,
            },
            emission: m.emission.to_array(),
            _pad: 0.0,
            diffuse_uv_u: du,
            diffuse_uv_v: dv,
            specular_uv_u: su,
            specular_uv_v: sv,
            emission_uv_u: eu,
            emission_uv_v: ev,
            ambient_uv_u: au,
            ambient_uv_v: av,
            lightmap_layers: 0,
            atlas_layers: 0,
            _pad2: [0; 2],
            lightmap_slot_layer: [0; 4],
        }
    }
}

/// Everything that selects a render pipeline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PipelineKey {
    /// Shader permutation.
    pub shader: ShaderKey,
    /// Mirrored object (negative determinant): front faces wind clockwise.
    pub mirrored: bool,
    /// MSAA samples.
    pub samples: u32,
    /// Colour target format.
    pub format: wgpu::TextureFormat,
}

/// Which shader permutation a material on a mesh needs with a method.
pub fn shader_key(material: &PhongMaterial, mesh: &MeshData, method: ShadingMethod) -> ShaderKey {
    ShaderKey {
        method,
        diffuse_map: material.diffuse_map.is_some(),
        specular_map: material.specular_map.is_some(),
        ambient_map: material.ambient_map.is_some(),
        emission_map: material.emission_map.is_some(),
        vertex_colors: mesh.colors.is_some(),
        gloss_from_specular_alpha: material.gloss_from_specular_alpha
            && material.specular_map.is_some(),
        alpha_mask: matches!(material.alpha_mode, AlphaMode::Mask { .. }),
        alpha_blend: matches!(material.alpha_mode, AlphaMode::Blend),
        two_sided: material.two_sided,
        lightmap: None,
    }
}

struct GpuMesh {
    _source: Weak<MeshData>,
    positions: wgpu::Buffer,
    normals: wgpu::Buffer,
    uv0: wgpu::Buffer,
    uv1: Option<wgpu::Buffer>,
    lightmap_uv: Option<wgpu::Buffer>,
    colors: Option<wgpu::Buffer>,
    indices: wgpu::Buffer,
    index_count: u32,
    sphere: ([f32; 3], f32),
}

struct GpuTexture {
    source: Weak<TextureData>,
    view: wgpu::TextureView,
}

/// A bound map: its texture's key in `Renderer::textures` and its sampler.
type SlotBinding = ((usize, bool), SamplerSettings);

struct GpuObject {
    uniform: wgpu::Buffer,
    written: ObjectUniform,
    bind_group: wgpu::BindGroup,
    mesh: usize,
    key: ShaderKey,
    /// Atlas index and sampled layer set when lightmapped.
    atlas: Option<(u32, u32)>,
    mirrored: bool,
    /// Per slot: the texture key and the sampler settings.
    textures: [Option<SlotBinding>; 4],
    /// Camera-relative bounding sphere centre and radius.
    sphere: (DVec3, f64),
    /// View-space depth of the centre (for back-to-front sorting).
    view_depth: f64,
}

struct Targets {
    size: (u32, u32),
    samples: u32,
    format: wgpu::TextureFormat,
    depth: wgpu::TextureView,
    msaa: Option<wgpu::TextureView>,
}

/// What one frame draws, in order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DrawList {
    /// Opaque and mask objects, in entity order.
    pub opaque: Vec<Entity>,
    /// Blend objects, back to front.
    pub blend: Vec<Entity>,
    /// Objects outside the view frustum this frame.
    pub culled: usize,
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

/// The forward renderer (a resource): GPU copies of everything the scene
/// uses, the pipelines its materials reach, and the draw list.
#[derive(Resource)]
pub struct Renderer {
    ctx: GpuContext,
    color_format: wgpu::TextureFormat,
    capacity: u32,
    view_buffer: wgpu::Buffer,
    light_buffer: wgpu::Buffer,
    frame_bind_group: wgpu::BindGroup,
    object_layout: wgpu::BindGroupLayout,
    lightmap_layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    /// Bound for objects without a lightmap (their shader reads nothing).
    no_lightmap: wgpu::BindGroup,
    /// Bilinear, edge-clamped: lightmaps have no mips (their density is
    /// already low) and charts are dilated into their gutters.
    lightmap_sampler: wgpu::Sampler,
    /// The applied bake's atlases (`None`: larger than the device allows;
    /// its objects are lit per fragment).
    lightmap_atlases: Vec<Option<GpuAtlas>>,
    /// One bind group per (atlas, set of layers an object samples).
    lightmap_groups: HashMap<(u32, u32), wgpu::BindGroup>,
    /// Which bake the groups were made from.
    lightmap_source: Option<Weak<phong_core::lightmap::BakeOutput>>,
    /// One sampler per distinct setting (the default one is created first:
    /// it is bound in unused slots).
    samplers: HashMap<SamplerSettings, wgpu::Sampler>,
    white: wgpu::TextureView,
    modules: HashMap<ShaderKey, wgpu::ShaderModule>,
    pipelines: HashMap<PipelineKey, wgpu::RenderPipeline>,
    /// Compose shaders with `UNIFORM_INLINING_GUARD` (the adapter's driver
    /// recompiles shaders per draw otherwise; [`crate::driver`]).
    inlining_guard: bool,
    meshes: HashMap<usize, GpuMesh>,
    invalid_meshes: HashMap<usize, Weak<MeshData>>,
    textures: HashMap<(usize, bool), GpuTexture>,
    objects: HashMap<Entity, GpuObject>,
    targets: Option<Targets>,
    light_version: u64,
    view_uniform: Option<ViewUniform>,
    background: wgpu::Color,
    samples: u32,
    target_size_hint: (u32, u32),
    /// This frame's draw list.
    pub draws: DrawList,
    uploader: Uploader,
    error: Option<GpuError>,
}

impl Renderer {
    /// Creates the renderer for a colour format; the light capacity follows
    /// from the device's `max_uniform_buffer_binding_size`.
    ///
    /// An adapter with a known driver problem ([`crate::driver::known_issue`])
    /// is reported once per process as a warning naming the cause and the fix.
    pub fn new(ctx: GpuContext, color_format: wgpu::TextureFormat) -> Result<Self, GpuError> {
        crate::driver::warn_once(&ctx.adapter_info);
        let limits = ctx.device.limits();
        let capacity =
            phong_core::gather::capacity_for_binding_size(limits.max_uniform_buffer_binding_size);
        let device = &ctx.device;
        ctx.scoped("renderer creation", || {
            let uniform_entry = |binding, visibility| wgpu::BindGroupLayoutEntry {
                binding,
                visibility,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            };
            let vf = wgpu::ShaderStages::VERTEX_FRAGMENT;
            let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("frame"),
                entries: &[
                    uniform_entry(0, vf),
                    uniform_entry(1, vf), // lights: read per vertex by Gouraud shading
                ],
            });
            let tex_entry = |binding| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: true },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            };
            let sampler_entry = |binding| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            };
            let object_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("object"),
                entries: &[
                    uniform_entry(0, vf),
                    // 1, 2, 3: diffuse, specular and emission samplers;
                    // 4, 5, 6: the three maps; 7, 8: the ambient map's
                    // sampler and map.
                    sampler_entry(1),
                    sampler_entry(2),
                    sampler_entry(3),
                    tex_entry(4),
                    tex_entry(5),
                    tex_entry(6),
                    sampler_entry(7),
                    tex_entry(8),
                ],
            });
            let lightmap_layout =
                device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                    label: Some("lightmap"),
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
                        // The mask is read per vertex by Gouraud shading.
                        wgpu::BindGroupLayoutEntry {
                            binding: 1,
                            visibility: vf,
                            ty: wgpu::BindingType::Texture {
                                sample_type: wgpu::TextureSampleType::Float { filterable: true },
                                view_dimension: wgpu::TextureViewDimension::D2,
                                multisampled: false,
                            },
                            count: None,
                        },
                        wgpu::BindGroupLayoutEntry {
                            binding: 2,
                            visibility: vf,
                            ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                            count: None,
                        },
                        // 3-6: the unrolled slots' slices.
                        tex_entry(3),
                        tex_entry(4),
                        tex_entry(5),
                        tex_entry(6),
                    ],
                });
            let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("forward"),
                bind_group_layouts: &[
                    Some(&frame_layout),
                    Some(&object_layout),
                    Some(&lightmap_layout),
                ],
                immediate_size: 0,
            });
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
            let frame_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("frame"),
                layout: &frame_layout,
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
            let default = SamplerSettings::default();
            let samplers = HashMap::from([(default, create_sampler(device, &default))]);
            // Bound in unused texture slots; never sampled (the permutation
            // without a map has no sampling code).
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
            let lightmap_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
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
            let no_lightmap =
                lightmap_bind_group(device, &lightmap_layout, &empty, &lightmap_sampler, &[]);
            Self {
                color_format,
                capacity,
                view_buffer,
                light_buffer,
                frame_bind_group,
                object_layout,
                lightmap_layout,
                pipeline_layout,
                no_lightmap,
                lightmap_sampler,
                lightmap_atlases: Vec::new(),
                lightmap_groups: HashMap::new(),
                lightmap_source: None,
                samplers,
                white: white.create_view(&Default::default()),
                modules: HashMap::new(),
                pipelines: HashMap::new(),
                meshes: HashMap::new(),
                invalid_meshes: HashMap::new(),
                textures: HashMap::new(),
                objects: HashMap::new(),
                targets: None,
                light_version: 0,
                view_uniform: None,
                background: wgpu::Color::BLACK,
                samples: 1,
                target_size_hint: (0, 0),
                draws: DrawList::default(),
                uploader: Uploader::default(),
                inlining_guard: crate::driver::needs_inlining_guard(&ctx.adapter_info),
                error: None,
                ctx: ctx.clone(),
            }
        })
    }

    /// The light capacity of this device's UBO.
    pub fn light_capacity(&self) -> u32 {
        self.capacity
    }

    /// Whether shaders are composed with the uniform-inlining guard.
    pub fn inlining_guard(&self) -> bool {
        self.inlining_guard
    }

    /// Turns the uniform-inlining guard on or off (by default it is on
    /// exactly for the drivers [`crate::driver::needs_inlining_guard`]
    /// names). Shaders and pipelines built with the other setting are
    /// dropped and built again on demand. For measuring the guard; a host
    /// needs no call.
    pub fn set_inlining_guard(&mut self, on: bool) {
        if on != self.inlining_guard {
            self.inlining_guard = on;
            self.modules.clear();
            self.pipelines.clear();
        }
    }

    /// Upload totals (every GPU write of the engine goes through them).
    pub fn upload_stats(&self) -> UploadStats {
        self.uploader.stats()
    }

    /// Number of pipelines built so far (one per reachable permutation).
    pub fn pipeline_count(&self) -> usize {
        self.pipelines.len()
    }

    /// The shader permutations built so far.
    pub fn built_shader_keys(&self) -> Vec<ShaderKey> {
        let mut v: Vec<_> = self.modules.keys().copied().collect();
        v.sort();
        v
    }

    fn ensure_pipeline(&mut self, key: PipelineKey) -> Result<(), GpuError> {
        if self.pipelines.contains_key(&key) {
            return Ok(());
        }
        if !self.modules.contains_key(&key.shader) {
            let source = crate::shader::compose_forward_for_driver(
                &key.shader,
                self.capacity,
                self.inlining_guard,
            )?;
            let device = &self.ctx.device;
            let module = self.ctx.scoped("shader creation", || {
                device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some("forward"),
                    source: wgpu::ShaderSource::Wgsl(source.into()),
                })
            })?;
            self.modules.insert(key.shader, module);
        }
        let module = &self.modules[&key.shader];
        let attr = |location, format| wgpu::VertexAttribute {
            format,
            offset: 0,
            shader_location: location,
        };
        let attrs = [
            [attr(0, wgpu::VertexFormat::Float32x3)],
            [attr(1, wgpu::VertexFormat::Float32x3)],
            [attr(2, wgpu::VertexFormat::Float32x2)],
            [attr(3, wgpu::VertexFormat::Float32x2)],
            [attr(4, wgpu::VertexFormat::Float32x4)],
            [attr(5, wgpu::VertexFormat::Float32x2)],
        ];
        let strides = [12, 12, 8, 8, 16, 8];
        // Slots 0-3 always, 4 with vertex colours, 5 with a lightmap.
        let used = [
            true,
            true,
            true,
            true,
            key.shader.vertex_colors,
            key.shader.lightmap.is_some(),
        ];
        let n = if key.shader.lightmap.is_some() {
            6
        } else {
            4 + used[4] as usize
        };
        let buffers: Vec<_> = (0..n)
            .map(|i| {
                used[i].then(|| wgpu::VertexBufferLayout {
                    array_stride: strides[i],
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attrs[i],
                })
            })
            .collect();
        let blend = key.shader.alpha_blend;
        let device = &self.ctx.device;
        let layout = &self.pipeline_layout;
        let pipeline = self.ctx.scoped("pipeline creation", || {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("forward"),
                layout: Some(layout),
                vertex: wgpu::VertexState {
                    module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    front_face: if key.mirrored {
                        wgpu::FrontFace::Cw
                    } else {
                        wgpu::FrontFace::Ccw
                    },
                    cull_mode: if key.shader.two_sided {
                        None
                    } else {
                        Some(wgpu::Face::Back)
                    },
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(!blend),
                    // Reversed Z: nearer is greater.
                    depth_compare: Some(wgpu::CompareFunction::Greater),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: key.samples,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: key.format,
                        // "Over": c = a*src + (1-a)*dst.
                        blend: blend.then_some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        })?;
        self.pipelines.insert(key, pipeline);
        Ok(())
    }

    /// Uploads (and first validates) a mesh the first time it is seen;
    /// `None` when its data is invalid.
    fn upload_mesh(&mut self, mesh: &Arc<MeshData>) -> Option<usize> {
        let id = Arc::as_ptr(mesh) as usize;
        if self
            .meshes
            .get(&id)
            .is_some_and(|m| m._source.strong_count() > 0)
        {
            return Some(id);
        }
        if self
            .invalid_meshes
            .get(&id)
            .is_some_and(|w| w.strong_count() > 0)
        {
            return None;
        }
        if let Err(e) = mesh.validate() {
            log::error!("mesh not drawn: {e}");
            self.invalid_meshes.insert(id, Arc::downgrade(mesh));
            return None;
        }
        let device = &self.ctx.device;
        let queue = &self.ctx.queue;
        let mut make = |label: &str, usage: wgpu::BufferUsages, bytes: &[u8]| {
            // Buffers are at least 4 bytes and a multiple of 4.
            let size = (bytes.len().max(4) as u64).next_multiple_of(4);
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.uploader.write_buffer(queue, &buffer, 0, bytes);
            buffer
        };
        let v = wgpu::BufferUsages::VERTEX;
        let gpu = GpuMesh {
            _source: Arc::downgrade(mesh),
            positions: make("positions", v, bytemuck::cast_slice(&mesh.positions)),
            normals: make("normals", v, bytemuck::cast_slice(&mesh.normals)),
            uv0: make("uv0", v, bytemuck::cast_slice(&mesh.uv0)),
            uv1: mesh
                .uv1
                .as_ref()
                .map(|uv| make("uv1", v, bytemuck::cast_slice(uv))),
            lightmap_uv: match &mesh.lightmap_uv {
                Some(LightmapUv::Own(uv)) => Some(make("lightmap uv", v, bytemuck::cast_slice(uv))),
                Some(LightmapUv::Uv1) => mesh
                    .uv1
                    .as_ref()
                    .map(|uv| make("lightmap uv", v, bytemuck::cast_slice(uv))),
                None => None,
            },
            colors: mesh
                .colors
                .as_ref()
                .map(|c| make("colors", v, bytemuck::cast_slice(c))),
            indices: make(
                "indices",
                wgpu::BufferUsages::INDEX,
                bytemuck::cast_slice(&mesh.indices),
            ),
            index_count: mesh.indices.len() as u32,
            sphere: mesh.bounding_sphere(),
        };
        self.meshes.insert(id, gpu);
        Some(id)
    }

    fn upload_texture(&mut self, t: &TextureRef) -> (usize, bool) {
        let key = (Arc::as_ptr(&t.data) as usize, t.srgb);
        if self
            .textures
            .get(&key)
            .is_some_and(|g| g.source.strong_count() > 0)
        {
            return key;
        }
        let levels = phong_core::texture::mip_chain(&t.data, t.srgb);
        let texture = self.ctx.device.create_texture(&wgpu::TextureDescriptor {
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
            self.uploader.write_texture_level(
                &self.ctx.queue,
                &texture,
                i as u32,
                l.width,
                l.height,
                &l.rgba8,
            );
        }
        self.textures.insert(
            key,
            GpuTexture {
                source: Arc::downgrade(&t.data),
                view: texture.create_view(&Default::default()),
            },
        );
        key
    }

    /// The sampler for `settings`, created on first use.
    fn ensure_sampler(&mut self, settings: SamplerSettings) {
        let device = &self.ctx.device;
        self.samplers
            .entry(settings)
            .or_insert_with(|| create_sampler(device, &settings));
    }

    fn bind_object(
        &self,
        uniform: &wgpu::Buffer,
        textures: &[Option<SlotBinding>; 4],
    ) -> wgpu::BindGroup {
        let view = |slot: usize| {
            textures[slot]
                .and_then(|(k, _)| self.textures.get(&k))
                .map_or(&self.white, |t| &t.view)
        };
        let sampler = |slot: usize| {
            let settings = textures[slot].map_or_else(SamplerSettings::default, |(_, s)| s);
            wgpu::BindingResource::Sampler(&self.samplers[&settings])
        };
        self.ctx
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("object"),
                layout: &self.object_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: uniform.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: sampler(0),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: sampler(1),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: sampler(2),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: wgpu::BindingResource::TextureView(view(0)),
                    },
                    wgpu::BindGroupEntry {
                        binding: 5,
                        resource: wgpu::BindingResource::TextureView(view(1)),
                    },
                    wgpu::BindGroupEntry {
                        binding: 6,
                        resource: wgpu::BindingResource::TextureView(view(2)),
                    },
                    wgpu::BindGroupEntry {
                        binding: 7,
                        resource: sampler(3),
                    },
                    wgpu::BindGroupEntry {
                        binding: 8,
                        resource: wgpu::BindingResource::TextureView(view(3)),
                    },
                ],
            })
    }

    #[allow(clippy::too_many_arguments)]
    fn prepare_object(
        &mut self,
        entity: Entity,
        mesh: &Mesh,
        material: &PhongMaterial,
        global: &GlobalTransform,
        view: &View,
        method: ShadingMethod,
        transform_changed: bool,
        lightmap: Option<(&Lightmapped, u32)>,
    ) -> Result<(), GpuError> {
        // A lightmapped object draws its lightmap mesh (same vertices, or
        // split at generated chart boundaries, plus the atlas UVs).
        let drawn = lightmap.map_or(&mesh.0, |(l, _)| &l.mesh);
        let Some(mesh_id) = self.upload_mesh(drawn) else {
            // Invalid mesh data: logged once per mesh, not drawn.
            self.objects.remove(&entity);
            return Ok(());
        };
        let mut slot = |t: &Option<TextureRef>| {
            t.as_ref().map(|t| {
                self.ensure_sampler(t.sampler);
                (self.upload_texture(t), t.sampler)
            })
        };
        let textures = [
            slot(&material.diffuse_map),
            slot(&material.specular_map),
            slot(&material.emission_map),
            slot(&material.ambient_map),
        ];
        let mut key = shader_key(material, drawn, method);
        let layers = lightmap.map(|(l, atlas_layers)| l.layer_mask & atlas_layers);
        let mirrored = global.0.matrix3.determinant() < 0.0;
        // The normal matrix needs an inverse: only when the transform moved.
        let normal_from_local = match self.objects.get(&entity) {
            Some(o) if !transform_changed => o.written.normal_from_local,
            _ => ObjectUniform::pack_normal_matrix(global),
        };
        let mut uniform =
            ObjectUniform::new(global, view.camera_position, material, normal_from_local);
        if let (Some((_, atlas_layers)), Some(bits)) = (lightmap, layers) {
            uniform.lightmap_layers = bits;
            uniform.atlas_layers = atlas_layers;
            let n = bits.count_ones() as u8;
            let mut slices = Vec::new();
            for (slot, g) in (0..32).filter(|g| bits & (1 << g) != 0).take(4).enumerate() {
                uniform.lightmap_slot_layer[slot] = g;
                slices.push((atlas_layers & ((1 << g) - 1)).count_ones());
            }
            key.lightmap = Some(if n <= UNROLLED_LAYERS {
                n
            } else {
                LOOPED_LAYERS
            });
            if let Some((l, _)) = lightmap {
                self.ensure_lightmap_group(l.atlas, bits, &slices);
            }
        }
        let needs_bind = match self.objects.get(&entity) {
            Some(o) => o.textures != textures,
            None => true,
        };
        let previous = self.objects.get(&entity).map(|o| o.written);
        let (buffer, bind_group) = match self.objects.remove(&entity) {
            Some(o) if !needs_bind => (o.uniform, o.bind_group),
            old => {
                let buffer = old.map(|o| o.uniform).unwrap_or_else(|| {
                    self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("object"),
                        size: std::mem::size_of::<ObjectUniform>() as u64,
                        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    })
                });
                let bg = self.bind_object(&buffer, &textures);
                (buffer, bg)
            }
        };
        // A change that leaves the packed bytes equal (e.g. a camera
        // rotation: transforms are relative to the camera's position only)
        // writes nothing.
        if previous != Some(uniform) {
            self.uploader
                .write_buffer(&self.ctx.queue, &buffer, 0, bytemuck::bytes_of(&uniform));
        }
        let (c, r) = self.meshes[&mesh_id].sphere;
        let center =
            global.0.transform_point3(DVec3::from(c.map(f64::from))) - view.camera_position;
        let m = global.0.matrix3;
        let scale = m
            .x_axis
            .length()
            .max(m.y_axis.length())
            .max(m.z_axis.length());
        let view_depth = -(view.view_from_relative.transform_point3(center)).z;
        self.objects.insert(
            entity,
            GpuObject {
                uniform: buffer,
                written: uniform,
                bind_group,
                mesh: mesh_id,
                key,
                atlas: lightmap.map(|(l, _)| (l.atlas, layers.unwrap_or(0))),
                mirrored,
                textures,
                sphere: (center, r as f64 * scale),
                view_depth,
            },
        );
        // Every method's pipeline is built now, so switching methods at run
        // time never stalls on pipeline creation.
        for method in ShadingMethod::ALL {
            self.ensure_pipeline(PipelineKey {
                shader: ShaderKey { method, ..key },
                mirrored,
                samples: self.samples,
                format: self.color_format,
            })?;
        }
        Ok(())
    }

    /// Makes one bind group per atlas of a bake (layers as an RGBA16F array,
    /// the Mixed-light mask as RGBA8); `None` drops them.
    fn upload_lightmaps(&mut self, bake: Option<&phong_core::lightmap::BakeOutput>) {
        self.lightmap_groups.clear();
        self.lightmap_atlases.clear();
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
            let max = self.ctx.device.limits().max_texture_dimension_2d;
            if atlas.size[0] > max || atlas.size[1] > max {
                log::error!(
                    "lightmap atlas of {}x{} texels exceeds this device's {max}: its objects are \
                     lit per fragment (bake with a smaller max_atlas_size)",
                    atlas.size[0],
                    atlas.size[1]
                );
                self.lightmap_atlases.push(None);
                continue;
            }
            let gpu = upload_atlas(
                &self.ctx.device,
                &self.ctx.queue,
                atlas.size,
                &slices,
                mask,
                &mut self.uploader,
            );
            self.lightmap_atlases.push(Some(gpu));
        }
    }

    /// The bind group of an atlas for an object sampling the layer set
    /// `bits` (made once per distinct pair).
    fn ensure_lightmap_group(&mut self, atlas: u32, bits: u32, slices: &[u32]) {
        if self.lightmap_groups.contains_key(&(atlas, bits)) {
            return;
        }
        let Some(Some(gpu)) = self.lightmap_atlases.get(atlas as usize) else {
            return;
        };
        let group = lightmap_bind_group(
            &self.ctx.device,
            &self.lightmap_layout,
            gpu,
            &self.lightmap_sampler,
            slices,
        );
        self.lightmap_groups.insert((atlas, bits), group);
    }

    fn build_draw_list(&mut self, view: Option<&View>) {
        let mut draws = DrawList::default();
        let mut blend = Vec::new();
        for (&e, o) in &self.objects {
            if let Some(v) = view
                && !v.sphere_visible(o.sphere.0, o.sphere.1)
            {
                draws.culled += 1;
                continue;
            }
            if o.key.alpha_blend {
                blend.push((o.view_depth, e));
            } else {
                draws.opaque.push(e);
            }
        }
        draws.opaque.sort();
        // Back to front: farthest first; ties by entity.
        blend.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        draws.blend = blend.into_iter().map(|(_, e)| e).collect();
        self.draws = draws;
    }

    /// Renders the prepared frame into `target` (a view of a texture of
    /// `size` pixels and format `format`, owned by the host). Errors from
    /// preparation and from wgpu validation come back typed.
    pub fn render(
        &mut self,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        size: (u32, u32),
    ) -> Result<(), GpuError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let want = self.target_size_hint;
        if want != (0, 0) && want != size {
            return Err(GpuError::TargetSize { got: size, want });
        }
        let samples = self.samples;
        if !self
            .targets
            .as_ref()
            .is_some_and(|t| t.size == size && t.samples == samples && t.format == format)
        {
            self.targets = Some(self.create_targets(size, samples, format)?);
        }
        // Preparation built every pipeline for the renderer's own format and
        // sample count; a host rendering to another format, or a sample-count
        // change, gets the missing pipelines built here, once.
        for i in 0..self.draws.opaque.len() + self.draws.blend.len() {
            let e = if i < self.draws.opaque.len() {
                self.draws.opaque[i]
            } else {
                self.draws.blend[i - self.draws.opaque.len()]
            };
            let o = &self.objects[&e];
            let key = PipelineKey {
                shader: o.key,
                mirrored: o.mirrored,
                samples,
                format,
            };
            if !self.pipelines.contains_key(&key) {
                self.ensure_pipeline(key)?;
            }
        }
        let targets = self.targets.as_ref().expect("targets created above");
        let ctx = &self.ctx;
        ctx.scoped("forward pass", || {
            let mut encoder = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("forward"),
                });
            {
                let (view, resolve) = match &targets.msaa {
                    Some(msaa) => (msaa, Some(target)),
                    None => (target, None),
                };
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("forward"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view,
                        depth_slice: None,
                        resolve_target: resolve,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(self.background),
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &targets.depth,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(0.0),
                            store: wgpu::StoreOp::Discard,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_bind_group(0, &self.frame_bind_group, &[]);
                for e in self.draws.opaque.iter().chain(&self.draws.blend) {
                    let o = &self.objects[e];
                    let m = &self.meshes[&o.mesh];
                    let key = PipelineKey {
                        shader: o.key,
                        mirrored: o.mirrored,
                        samples,
                        format,
                    };
                    pass.set_pipeline(&self.pipelines[&key]);
                    pass.set_bind_group(1, &o.bind_group, &[]);
                    let lightmap = o
                        .atlas
                        .and_then(|a| self.lightmap_groups.get(&a))
                        .unwrap_or(&self.no_lightmap);
                    pass.set_bind_group(2, lightmap, &[]);
                    pass.set_vertex_buffer(0, m.positions.slice(..));
                    pass.set_vertex_buffer(1, m.normals.slice(..));
                    pass.set_vertex_buffer(2, m.uv0.slice(..));
                    // A mesh without uv1 reads uv0 for maps on UV set 1.
                    pass.set_vertex_buffer(3, m.uv1.as_ref().unwrap_or(&m.uv0).slice(..));
                    if o.key.vertex_colors
                        && let Some(c) = &m.colors
                    {
                        pass.set_vertex_buffer(4, c.slice(..));
                    }
                    if o.key.lightmap.is_some()
                        && let Some(uv) = &m.lightmap_uv
                    {
                        pass.set_vertex_buffer(5, uv.slice(..));
                    }
                    pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..m.index_count, 0, 0..1);
                }
            }
            ctx.queue.submit([encoder.finish()]);
        })
    }

    fn create_targets(
        &self,
        size: (u32, u32),
        samples: u32,
        format: wgpu::TextureFormat,
    ) -> Result<Targets, GpuError> {
        let device = &self.ctx.device;
        self.ctx.scoped("target creation", || {
            let extent = wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            };
            let make = |label, format| {
                device
                    .create_texture(&wgpu::TextureDescriptor {
                        label: Some(label),
                        size: extent,
                        mip_level_count: 1,
                        sample_count: samples,
                        dimension: wgpu::TextureDimension::D2,
                        format,
                        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                        view_formats: &[],
                    })
                    .create_view(&Default::default())
            };
            Targets {
                size,
                samples,
                format,
                depth: make("depth", DEPTH_FORMAT),
                msaa: (samples > 1).then(|| make("msaa colour", format)),
            }
        })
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

/// What [`prepare_gpu`] reads of each drawable object.
pub type ObjectQuery = (
    Entity,
    Ref<'static, Mesh>,
    Ref<'static, PhongMaterial>,
    Ref<'static, GlobalTransform>,
    Option<&'static Shading>,
    Option<Ref<'static, Lightmapped>>,
    Has<StaticGeometry>,
);

/// The change-detected preparation system: uploads the view uniform, the
/// light block, and each object whose mesh, material or transform changed
/// (all objects when the camera moved: their transforms are camera-relative),
/// builds pipelines for new permutations, drops despawned objects, and
/// builds the frustum-culled draw list.
#[allow(clippy::too_many_arguments)]
pub fn prepare_gpu(
    mut renderer: ResMut<Renderer>,
    view: Res<ActiveView>,
    scene: Option<Res<SceneSettings>>,
    render_settings: Option<Res<RenderSettings>>,
    gathered: Res<GatheredLights>,
    objects: Query<ObjectQuery>,
    lightmaps: Option<Res<Lightmaps>>,
    mut removed_mesh: RemovedComponents<Mesh>,
    mut removed_material: RemovedComponents<PhongMaterial>,
    mut removed_lightmap: RemovedComponents<Lightmapped>,
    mut removed_static: RemovedComponents<StaticGeometry>,
) {
    let r = &mut *renderer;
    // Lightmap atlases: uploaded once per applied bake.
    let bake = lightmaps.as_ref().map(|l| &l.output);
    let same_bake = match (bake, &r.lightmap_source) {
        (Some(b), Some(w)) => w.as_ptr() == Arc::as_ptr(b),
        (None, None) => true,
        _ => false,
    };
    if !same_bake {
        r.upload_lightmaps(bake.map(|b| &**b));
        r.lightmap_source = bake.map(Arc::downgrade);
    }
    let atlas_layers = |atlas: u32| -> u32 {
        bake.and_then(|b| b.atlases.get(atlas as usize))
            .map_or(0, |a| a.layers.iter().fold(0, |m, l| m | (1 << l.layer)))
    };
    let unlit: Vec<Entity> = removed_lightmap
        .read()
        .chain(removed_static.read())
        .collect();
    let settings = render_settings.map(|s| *s).unwrap_or_default();
    if settings.msaa != r.samples {
        r.samples = settings.msaa.max(1);
    }
    r.target_size_hint = (settings.width, settings.height);
    let scene = scene.map(|s| *s).unwrap_or_default();
    r.background = wgpu::Color {
        r: scene.background.x.clamp(0.0, 1.0) as f64,
        g: scene.background.y.clamp(0.0, 1.0) as f64,
        b: scene.background.z.clamp(0.0, 1.0) as f64,
        a: 1.0,
    };
    // View uniform.
    if let Some(v) = view.0.as_ref() {
        let uniform = ViewUniform {
            clip_from_relative: v.clip_from_relative.as_mat4().to_cols_array_2d(),
            forward: v.forward.as_vec3().to_array(),
            orthographic: v.projection.is_orthographic() as u32,
            exposure: scene.exposure,
            tone_mapping: match scene.tone_mapping {
                ToneMapping::None => TONE_MAP_NONE,
                ToneMapping::Reinhard => TONE_MAP_REINHARD,
            },
            _pad: [0.0; 2],
        };
        if r.view_uniform != Some(uniform) {
            r.uploader.write_buffer(
                &r.ctx.queue,
                &r.view_buffer,
                0,
                bytemuck::bytes_of(&uniform),
            );
            r.view_uniform = Some(uniform);
        }
    }
    // Lights: header + count * stride, only when the block changed.
    if gathered.version != r.light_version {
        let bytes = gathered.bytes();
        r.uploader
            .write_buffer(&r.ctx.queue, &r.light_buffer, 0, &bytes);
        r.light_version = gathered.version;
    }
    // Whether the set of objects, their bounds or the view changed: only
    // then are the draw list and the GPU caches revisited.
    let mut changed = view.is_changed();
    for e in removed_mesh.read().chain(removed_material.read()) {
        changed |= r.objects.remove(&e).is_some();
    }
    let Some(v) = view.0.as_ref() else {
        if changed {
            r.build_draw_list(None);
        }
        return;
    };
    let view_changed = view.is_changed();
    for (entity, mesh, material, global, shading, lightmapped, is_static) in &objects {
        let method = effective_shading(&settings, shading);
        // A method switch changes only which (prebuilt) pipeline draws it.
        if let Some(o) = r.objects.get_mut(&entity) {
            o.key.method = method;
        }
        let stale = view_changed
            || !same_bake
            || mesh.is_changed()
            || material.is_changed()
            || global.is_changed()
            || lightmapped.as_ref().is_some_and(|l| l.is_changed())
            || unlit.contains(&entity)
            || !r.objects.contains_key(&entity);
        if !stale {
            continue;
        }
        changed = true;
        let transform_changed = global.is_changed();
        if let Err(e) = r.prepare_object(
            entity,
            &mesh,
            &material,
            &global,
            v,
            method,
            transform_changed,
            // A lightmap only for static objects of the applied bake, drawn
            // with the mesh it was baked for, whose atlas is on the GPU.
            lightmapped
                .as_deref()
                .filter(|l| {
                    is_static
                        && Weak::as_ptr(&l.source) == Arc::as_ptr(&mesh.0)
                        && r.lightmap_atlases
                            .get(l.atlas as usize)
                            .is_some_and(Option::is_some)
                })
                .map(|l| (l, atlas_layers(l.atlas))),
        ) && r.error.is_none()
        {
            r.error = Some(e);
        }
    }
    if !changed {
        return;
    }
    // Forget GPU copies whose source data is gone.
    r.meshes.retain(|_, m| m._source.strong_count() > 0);
    r.invalid_meshes.retain(|_, m| m.strong_count() > 0);
    r.textures.retain(|_, t| t.source.strong_count() > 0);
    r.build_draw_list(Some(v));
}

/// An offscreen colour target that can be read back (no window needed).
pub struct OffscreenTarget {
    /// The texture.
    pub texture: wgpu::Texture,
    /// Its view (pass to [`Renderer::render`]).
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
        let bpp = self.format.block_copy_size(None).ok_or_else(|| {
            GpuError::Readback(format!("format {:?} cannot be copied", self.format))
        })?;
        let (w, h) = self.size;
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
                    texture: &self.texture,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_adapter_names_the_package_to_install() {
        let e = GpuError::NoAdapter("no suitable adapter".into()).to_string();
        assert!(
            e.contains("mesa-vulkan-drivers") && e.contains("libvulkan1"),
            "{e}"
        );
    }

    #[test]
    fn object_uniform_is_camera_relative_in_f64() {
        // 10 km from the origin, 1 mm from the camera: the relative offset
        // survives the narrowing to f32 exactly.
        let far = DVec3::new(10_000.0, 0.0, -10_000.0);
        let global = GlobalTransform(glam::DAffine3::from_translation(
            far + DVec3::new(0.001, 0.0, 0.0),
        ));
        let n = ObjectUniform::pack_normal_matrix(&global);
        let u = ObjectUniform::new(&global, far, &PhongMaterial::default(), n);
        assert!((u.world_from_local[3][0] - 0.001).abs() < 1e-9);
        assert_eq!(u.world_from_local[3][2], 0.0);
    }
}
