//! Render scale: the engine draws into a texture a fraction of the window's
//! size, and one full-screen triangle samples it (bilinear) into the
//! window's surface, so a software adapter shades fewer fragments and stays
//! playable.
//!
//! Data comes from the host (the window's size and surface format, the
//! scale); the engine renders into [`Upscaler::view`]; [`Upscaler::record`]
//! draws it onto the surface in the same encoder.

/// The upscaling pass and its intermediate target.
pub struct Upscaler {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    target: Option<(wgpu::Texture, wgpu::TextureView, wgpu::BindGroup)>,
    format: wgpu::TextureFormat,
}

const BLIT_WGSL: &str = "
@group(0) @binding(0) var src: texture_2d<f32>;
@group(0) @binding(1) var src_sampler: sampler;
struct Out { @builtin(position) clip: vec4<f32>, @location(0) uv: vec2<f32> }
@vertex fn vs(@builtin(vertex_index) i: u32) -> Out {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return Out(vec4<f32>(uv * vec2<f32>(2.0, -2.0) + vec2<f32>(-1.0, 1.0), 0.0, 1.0), uv);
}
@fragment fn fs(in: Out) -> @location(0) vec4<f32> {
    return textureSampleLevel(src, src_sampler, in.uv, 0.0);
}
";

/// The engine's render size for a window of `window` pixels at `scale`
/// (each axis rounded, at least 1).
pub fn scaled(window: (u32, u32), scale: f32) -> (u32, u32) {
    let s = if scale.is_finite() {
        scale.clamp(0.1, 1.0)
    } else {
        1.0
    };
    (
        ((window.0 as f32 * s).round() as u32).max(1),
        ((window.1 as f32 * s).round() as u32).max(1),
    )
}

impl Upscaler {
    /// The pass for surfaces (and intermediate targets) of `format`.
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("upscale"),
            source: wgpu::ShaderSource::Wgsl(BLIT_WGSL.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("upscale"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("upscale"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = phong_engine::gpu::FullscreenPipeline {
            label: "upscale",
            module: &module,
            layout: Some(&pipeline_layout),
            target: format.into(),
            depth_stencil: None,
            samples: 1,
        }
        .build(device);
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("upscale"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        Self {
            pipeline,
            layout,
            sampler,
            target: None,
            format,
        }
    }

    /// The intermediate target of `size` (made or remade when the size
    /// changes): where the engine renders.
    pub fn view(&mut self, device: &wgpu::Device, size: (u32, u32)) -> &wgpu::TextureView {
        let fits = self
            .target
            .as_ref()
            .is_some_and(|(t, _, _)| (t.width(), t.height()) == size);
        if !fits {
            let texture = device.create_texture(&wgpu::TextureDescriptor {
                label: Some("render-scale target"),
                size: wgpu::Extent3d {
                    width: size.0,
                    height: size.1,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: self.format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                    | wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            });
            let view = texture.create_view(&Default::default());
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("upscale"),
                layout: &self.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(&self.sampler),
                    },
                ],
            });
            self.target = Some((texture, view, group));
        }
        &self.target.as_ref().expect("made above").1
    }

    /// Draws the intermediate target over all of `surface`.
    pub fn record(&self, encoder: &mut wgpu::CommandEncoder, surface: &wgpu::TextureView) {
        let Some((_, _, group)) = &self.target else {
            return;
        };
        let mut pass = phong_engine::gpu::begin_color_pass(
            encoder,
            "upscale",
            surface,
            wgpu::LoadOp::Clear(wgpu::Color::BLACK),
        );
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, group, &[]);
        pass.draw(0..3, 0..1);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn scaled_sizes_round_and_never_reach_zero() {
        assert_eq!(super::scaled((1280, 720), 0.5), (640, 360));
        assert_eq!(super::scaled((1280, 720), 1.0), (1280, 720));
        assert_eq!(super::scaled((1, 1), 0.5), (1, 1));
        assert_eq!(super::scaled((100, 100), f32::NAN), (100, 100));
        assert_eq!(super::scaled((100, 100), 7.0), (100, 100));
    }
}
