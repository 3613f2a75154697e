//! A host's own pass for the examples and tests: solid rectangles drawn over
//! the engine's frame in the same command encoder (a stand-in for a HUD).
//!
//! Data comes from the caller (rectangles in pixels, an RGBA colour); it goes
//! into the host's encoder as one render pass that loads the target and
//! draws on top, so whatever the engine recorded before it stays beneath.

/// Draws solid rectangles over a target: one pipeline, built once per
/// target format.
pub struct Overlay {
    pipeline: wgpu::RenderPipeline,
}

const SHADER: &str = r#"
struct Rect { min_max: vec4<f32>, color: vec4<f32> };
@group(0) @binding(0) var<uniform> rect: Rect;

// Two triangles covering the rectangle, given in clip space.
@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let corner = array<vec2<f32>, 6>(
        vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(0.0, 1.0),
        vec2(0.0, 1.0), vec2(1.0, 0.0), vec2(1.0, 1.0),
    )[i];
    return vec4(mix(rect.min_max.xy, rect.min_max.zw, corner), 0.0, 1.0);
}

@fragment
fn fs() -> @location(0) vec4<f32> {
    return rect.color;
}
"#;

impl Overlay {
    /// The overlay's pipeline for targets of `format`.
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("overlay"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let pipeline = phong_engine::gpu::FullscreenPipeline {
            label: "overlay",
            module: &module,
            layout: None,
            target: format.into(),
            depth_stencil: None,
            samples: 1,
        }
        .build(device);
        Self { pipeline }
    }

    /// Records one pass over `target` (of `size` pixels) drawing each
    /// rectangle `[x0, y0, x1, y1]` (pixels, y down) in `color` (the
    /// target's own encoding: linear for an sRGB target).
    pub fn record(
        &self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        size: (u32, u32),
        rects: &[[u32; 4]],
        color: [f32; 4],
    ) {
        let (w, h) = (size.0 as f32, size.1 as f32);
        let groups: Vec<wgpu::BindGroup> = rects
            .iter()
            .map(|r| {
                let clip = |x: u32, y: u32| [x as f32 / w * 2.0 - 1.0, 1.0 - y as f32 / h * 2.0];
                let [x0, y0] = clip(r[0], r[1]);
                let [x1, y1] = clip(r[2], r[3]);
                let data: [f32; 8] = [x0, y0, x1, y1, color[0], color[1], color[2], color[3]];
                let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
                let buffer = wgpu::util::DeviceExt::create_buffer_init(
                    device,
                    &wgpu::util::BufferInitDescriptor {
                        label: Some("overlay rect"),
                        contents: &bytes,
                        usage: wgpu::BufferUsages::UNIFORM,
                    },
                );
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("overlay rect"),
                    layout: &self.pipeline.get_bind_group_layout(0),
                    entries: &[wgpu::BindGroupEntry {
                        binding: 0,
                        resource: buffer.as_entire_binding(),
                    }],
                })
            })
            .collect();
        let mut pass =
            phong_engine::gpu::begin_color_pass(encoder, "overlay", target, wgpu::LoadOp::Load);
        pass.set_pipeline(&self.pipeline);
        for g in &groups {
            pass.set_bind_group(0, g, &[]);
            pass.draw(0..6, 0..1);
        }
    }
}
