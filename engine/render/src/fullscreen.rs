//! Full-screen passes: one triangle over the target (or the viewport and
//! scissor a pass sets), drawn with `draw(0..3, 0..1)`. One builder for
//! their pipelines, used by the lightmap composite, the viewport
//! background and the hosts' own passes (the demo's upscaler, the tools'
//! overlay).
//!
//! [`begin_color_pass`] begins such a pass on one colour target, for the
//! same users.
//!
//! Data comes from the caller's shader module (entry points `vs`, which
//! makes the triangle from `@builtin(vertex_index)`, and `fs`) and target
//! description; it goes to the caller as a render pipeline.

/// What a full-screen pipeline differs in.
#[derive(Clone, Debug)]
pub struct FullscreenPipeline<'a> {
    /// Debug label.
    pub label: &'a str,
    /// The shader, with entry points `vs` and `fs`.
    pub module: &'a wgpu::ShaderModule,
    /// Its bind group layouts (`None`: derived from the shader).
    pub layout: Option<&'a wgpu::PipelineLayout>,
    /// The colour target: format, blending, write mask.
    pub target: wgpu::ColorTargetState,
    /// The depth attachment it runs with, if the pass has one.
    pub depth_stencil: Option<wgpu::DepthStencilState>,
    /// MSAA samples of the pass.
    pub samples: u32,
}

impl FullscreenPipeline<'_> {
    /// Builds the pipeline on `device`.
    pub fn build(&self, device: &wgpu::Device) -> wgpu::RenderPipeline {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(self.label),
            layout: self.layout,
            vertex: wgpu::VertexState {
                module: self.module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: self.depth_stencil.clone(),
            multisample: wgpu::MultisampleState {
                count: self.samples.max(1),
                ..Default::default()
            },
            fragment: Some(wgpu::FragmentState {
                module: self.module,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(self.target.clone())],
            }),
            multiview_mask: None,
            cache: None,
        })
    }
}

/// Begins a pass over one colour target, as full-screen passes use it: no
/// depth, the target `load`ed (cleared or kept) and stored. The caller sets
/// its pipeline, bind groups and scissor, and draws.
pub fn begin_color_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    load: wgpu::LoadOp<wgpu::Color>,
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load,
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}
