//! Pipelines: the bind group layouts every draw shares, one shader module
//! per permutation a scene reaches, and one render pipeline per
//! (permutation, winding, sample count, target format).
//!
//! Data comes from the object manager (the [`ShaderKey`] of each prepared
//! object) and the forward pass (the target's format and sample count); it
//! goes to the forward pass, which binds the pipelines. Nothing is built for
//! a permutation no object uses.

use std::collections::HashMap;

use phong_core::components::{AlphaMode, MeshData, PhongMaterial, ShadingMethod};

use crate::context::{GpuContext, GpuError};
use crate::shader::{ShaderKey, ShaderSources, compose_forward_from};

/// Depth format: 32-bit float with reversed Z (near = 1, far = 0).
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Everything that selects a render pipeline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct PipelineKey {
    /// Shader permutation.
    pub(crate) shader: ShaderKey,
    /// Mirrored object (negative determinant): front faces wind clockwise.
    pub(crate) mirrored: bool,
    /// MSAA samples.
    pub(crate) samples: u32,
    /// Colour target format.
    pub(crate) format: wgpu::TextureFormat,
}

/// Which shader permutation a material on a mesh needs with a method.
pub(crate) fn shader_key(
    material: &PhongMaterial,
    mesh: &MeshData,
    method: ShadingMethod,
) -> ShaderKey {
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
        lightmap: false,
        lights: Default::default(),
        debug: Default::default(),
    }
}

/// The bind group layouts of the forward pass: group 0 the frame (view and
/// lights), group 1 an object (uniform, samplers, maps), group 2 its
/// lightmap.
pub(crate) struct Layouts {
    pub(crate) frame: wgpu::BindGroupLayout,
    pub(crate) object: wgpu::BindGroupLayout,
    pub(crate) lightmap: wgpu::BindGroupLayout,
    pub(crate) pipeline: wgpu::PipelineLayout,
}

impl Layouts {
    pub(crate) fn new(device: &wgpu::Device) -> Self {
        let frame_layout = frame_layout(device);
        let object_layout = object_layout(device);
        let lightmap_layout = lightmap_layout(device);
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("forward"),
            bind_group_layouts: &[
                Some(&frame_layout),
                Some(&object_layout),
                Some(&lightmap_layout),
            ],
            immediate_size: 0,
        });
        Self {
            frame: frame_layout,
            object: object_layout,
            lightmap: lightmap_layout,
            pipeline: pipeline_layout,
        }
    }
}

/// The vertex and fragment stages (what Gouraud and per-fragment shading
/// both read).
const VF: wgpu::ShaderStages = wgpu::ShaderStages::VERTEX_FRAGMENT;

/// A uniform buffer at `binding`, seen by the `visibility` stages.
fn uniform_entry(binding: u32, visibility: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A filterable 2D float texture at `binding`, for the fragment stage.
fn tex_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: true },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

/// A filtering sampler at `binding`, for the fragment stage.
fn sampler_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    }
}

/// A read-only storage buffer at `binding`, for the vertex stage.
fn storage_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// Group 0, the frame: the view, the lights, the light clusters and the
/// Mixed lights' slots.
fn frame_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("frame"),
        entries: &[
            uniform_entry(0, VF),
            uniform_entry(1, VF), // lights: read per vertex by Gouraud shading
            // The light clusters (per-fragment Phong only).
            wgpu::BindGroupLayoutEntry {
                binding: 2,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: true },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            },
            // Each of the bake's Mixed lights' slot in this view's
            // light block (lightmapped objects only).
            uniform_entry(3, VF),
        ],
    })
}

/// Group 1, an object: its material (a dynamic offset into the material
/// buffer), its maps and samplers, and every object's transform.
fn object_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("object"),
        entries: &[
            // The draw's material in the material buffer: a dynamic
            // offset per draw (phong_render::objects).
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: VF,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: std::num::NonZeroU64::new(std::mem::size_of::<
                        phong_core::gpu_data::MaterialUniform,
                    >() as u64),
                },
                count: None,
            },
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
            // 9: every object's transform (the vertex stage's instance
            // transforms, by slot; the draw list's slots arrive as an
            // instance-rate vertex attribute).
            storage_entry(9),
        ],
    })
}

/// Group 2, a lightmap atlas: its composite, its mask, their sampler and
/// each mask channel's Mixed light.
fn lightmap_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("lightmap"),
        entries: &[
            // The atlas's composite (the weighted sum of its layers).
            tex_entry(0),
            // The mask is read per vertex by Gouraud shading.
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: VF,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: true },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 2,
                visibility: VF,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            },
            // The Mixed light of each mask channel, per texel.
            wgpu::BindGroupLayoutEntry {
                binding: 3,
                visibility: VF,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Uint,
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            },
        ],
    })
}

/// The shader modules and pipelines built so far.
pub(crate) struct Pipelines {
    layout: wgpu::PipelineLayout,
    capacity: u32,
    /// Compose shaders with `UNIFORM_INLINING_GUARD` (the adapter's driver
    /// recompiles shaders per draw otherwise; [`crate::driver`]).
    inlining_guard: bool,
    modules: HashMap<ShaderKey, wgpu::ShaderModule>,
    pipelines: HashMap<PipelineKey, wgpu::RenderPipeline>,
    /// The WGSL the modules are composed from.
    sources: ShaderSources,
}

impl Pipelines {
    /// No pipeline yet; shaders for `capacity` lights.
    pub(crate) fn new(layout: wgpu::PipelineLayout, capacity: u32, inlining_guard: bool) -> Self {
        Self {
            layout,
            capacity,
            inlining_guard,
            modules: HashMap::new(),
            pipelines: HashMap::new(),
            sources: ShaderSources::builtin(),
        }
    }

    /// Rebuilds every shader module built so far from `sources`; on any
    /// error (a permutation that does not compose, parse or validate) the
    /// current modules, pipelines and sources are kept and the error comes
    /// back. On success every pipeline is rebuilt from the new modules.
    /// Returns the number of modules rebuilt.
    pub(crate) fn reload(
        &mut self,
        ctx: &GpuContext,
        sources: ShaderSources,
    ) -> Result<usize, GpuError> {
        let mut modules = HashMap::with_capacity(self.modules.len());
        for key in self.modules.keys() {
            modules.insert(*key, self.module(ctx, &sources, key)?);
        }
        // Every pipeline built so far, again from the new modules: an edit
        // that breaks the pipeline interface (an entry point, a binding)
        // fails here too, before anything is replaced.
        let mut pipelines = HashMap::with_capacity(self.pipelines.len());
        for key in self.pipelines.keys() {
            pipelines.insert(*key, self.pipeline(ctx, *key, &modules[&key.shader])?);
        }
        let n = modules.len();
        self.modules = modules;
        self.pipelines = pipelines;
        self.sources = sources;
        Ok(n)
    }

    /// One permutation's module from `sources`, its creation errors caught.
    fn module(
        &self,
        ctx: &GpuContext,
        sources: &ShaderSources,
        key: &ShaderKey,
    ) -> Result<wgpu::ShaderModule, GpuError> {
        let source = compose_forward_from(sources, key, self.capacity, self.inlining_guard)?;
        let device = &ctx.device;
        ctx.scoped("shader creation", || {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("forward"),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            })
        })
    }

    pub(crate) fn inlining_guard(&self) -> bool {
        self.inlining_guard
    }

    /// Switches the guard; what was built with the other setting is dropped.
    pub(crate) fn set_inlining_guard(&mut self, on: bool) {
        if on != self.inlining_guard {
            self.inlining_guard = on;
            self.modules.clear();
            self.pipelines.clear();
        }
    }

    pub(crate) fn count(&self) -> usize {
        self.pipelines.len()
    }

    pub(crate) fn shader_keys(&self) -> Vec<ShaderKey> {
        let mut v: Vec<_> = self.modules.keys().copied().collect();
        v.sort();
        v
    }

    pub(crate) fn contains(&self, key: &PipelineKey) -> bool {
        self.pipelines.contains_key(key)
    }

    /// A built pipeline (panics if [`Self::ensure`] did not build it).
    pub(crate) fn get(&self, key: &PipelineKey) -> &wgpu::RenderPipeline {
        &self.pipelines[key]
    }

    /// Builds the pipeline for `key` (and its shader module) unless built.
    pub(crate) fn ensure(&mut self, ctx: &GpuContext, key: PipelineKey) -> Result<(), GpuError> {
        if self.pipelines.contains_key(&key) {
            return Ok(());
        }
        if !self.modules.contains_key(&key.shader) {
            let module = self.module(ctx, &self.sources, &key.shader)?;
            self.modules.insert(key.shader, module);
        }
        let pipeline = self.pipeline(ctx, key, &self.modules[&key.shader])?;
        self.pipelines.insert(key, pipeline);
        Ok(())
    }

    /// The render pipeline of `key` from its shader `module`.
    fn pipeline(
        &self,
        ctx: &GpuContext,
        key: PipelineKey,
        module: &wgpu::ShaderModule,
    ) -> Result<wgpu::RenderPipeline, GpuError> {
        let attributes = VertexAttributes::new();
        let buffers = attributes.buffers(&key);
        let blend = key.shader.alpha_blend;
        let device = &ctx.device;
        let layout = &self.layout;
        let pipeline = ctx.scoped("pipeline creation", || {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("forward"),
                layout: Some(layout),
                vertex: wgpu::VertexState {
                    module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &buffers,
                },
                primitive: primitive(&key),
                depth_stencil: Some(depth_stencil(blend)),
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
        Ok(pipeline)
    }
}

/// The vertex attributes of the forward pipelines, one per vertex buffer
/// slot (each stream of a mesh in its own buffer), built for each pipeline
/// and borrowed by its buffer layouts ([`VertexAttributes::buffers`]).
struct VertexAttributes {
    /// Slots 0-5: position, normal, the two UV sets, colour and lightmap
    /// UV.
    mesh: [[wgpu::VertexAttribute; 1]; 6],
    /// Slot 6: the draw list's object slots, one per instance (the vertex
    /// stage reads each instance's transform from that slot).
    instance_slot: [wgpu::VertexAttribute; 1],
}

impl VertexAttributes {
    fn new() -> Self {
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
        Self {
            mesh: attrs,
            instance_slot: [attr(6, wgpu::VertexFormat::Uint32)],
        }
    }

    /// The vertex buffer layouts of a pipeline for `key`: a mesh slot the
    /// permutation does not read is `None`, the instance slot last.
    fn buffers(&self, key: &PipelineKey) -> Vec<Option<wgpu::VertexBufferLayout<'_>>> {
        let strides = [12, 12, 8, 8, 16, 8];
        // Slots 0-3 always, 4 with vertex colours, 5 with a lightmap.
        let used = [
            true,
            true,
            true,
            true,
            key.shader.vertex_colors,
            key.shader.lightmap,
        ];
        let mut buffers: Vec<_> = (0..6)
            .map(|i| {
                used[i].then(|| wgpu::VertexBufferLayout {
                    array_stride: strides[i],
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &self.mesh[i],
                })
            })
            .collect();
        buffers.push(Some(wgpu::VertexBufferLayout {
            array_stride: 4,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &self.instance_slot,
        }));
        buffers
    }
}

/// Triangles, front faces clockwise for a mirrored object, back faces
/// culled unless two-sided.
fn primitive(key: &PipelineKey) -> wgpu::PrimitiveState {
    wgpu::PrimitiveState {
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
    }
}

/// Reversed-Z depth testing, writing depth unless the pipeline `blend`s.
fn depth_stencil(blend: bool) -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(!blend),
        // Reversed Z: nearer is greater.
        depth_compare: Some(wgpu::CompareFunction::Greater),
        stencil: Default::default(),
        bias: Default::default(),
    }
}
