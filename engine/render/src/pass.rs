//! The forward pass: the frame's draw list (frustum-culled, opaque sorted
//! by pipeline then front to back, blended back to front) and its recording
//! into a command encoder, with the depth buffer (and the multisampled
//! colour target) the pass owns.
//!
//! Data comes from the object manager (prepared objects and their bounds),
//! the mesh, pipeline and lightmap managers and the frame's uniforms; it
//! goes to the host's command encoder and target view. The host submits.

use std::collections::HashMap;

use bevy_ecs::prelude::*;

use phong_core::view::View;

use crate::context::{GpuContext, GpuError};
use crate::lightmaps::Lightmaps;
use crate::lights::FrameUniforms;
use crate::meshes::{GpuMesh, Meshes};
use crate::objects::{DrawSlots, Objects};
use crate::pipelines::{DEPTH_FORMAT, PipelineKey, Pipelines};
use crate::shader::ShaderKey;
use crate::spatial::{Bvh, CullStats};

/// The order of the opaque draws.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum OpaqueOrder {
    /// Grouped by pipeline, front to back within a pipeline (the default).
    #[default]
    PipelineFrontToBack,
    /// Entity order: what the renderer did before sorting, kept to measure
    /// the sort's gain.
    Entity,
    /// Back to front: the worst case for the early depth test, kept to
    /// measure it.
    BackToFront,
}

/// What one frame draws, in order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DrawList {
    /// Opaque and mask objects, grouped by pipeline (fewest state changes),
    /// front to back within a pipeline (the early depth test then rejects
    /// the fragments nearer objects hide), ties by entity.
    pub opaque: Vec<Entity>,
    /// Blend objects, back to front.
    pub blend: Vec<Entity>,
    /// Objects outside the view frustum this frame.
    pub culled: usize,
    /// What culling tested to find them (the bounding volume hierarchy's
    /// nodes and the objects of the leaves the frustum's boundary crosses).
    pub tested: CullStats,
}

impl DrawList {
    /// Every draw in submission order: opaque, then blended.
    pub fn iter(&self) -> impl Iterator<Item = Entity> + '_ {
        self.opaque.iter().chain(&self.blend).copied()
    }

    /// The draw list of the prepared objects (their bounds relative to
    /// `origin`, in `bvh`) seen from `view` (every object, unsorted by
    /// depth, without a view). Costs what the view sees: the hierarchy
    /// hands over the objects in the frustum.
    pub(crate) fn build(
        objects: &Objects,
        bvh: &Bvh,
        view: Option<&View>,
        origin: glam::DVec3,
        order: OpaqueOrder,
    ) -> Self {
        let mut draws = DrawList::default();
        let mut blend = Vec::new();
        let mut opaque = Vec::new();
        let to_relative = view.map_or(glam::DVec3::ZERO, |v| v.camera_position - origin);
        let visible: Vec<Entity> = match view {
            Some(v) => {
                let mut visible = Vec::new();
                draws.tested = bvh.visible(&v.planes, to_relative, &mut visible);
                visible
            }
            None => objects.iter().map(|(e, _)| e).collect(),
        };
        draws.culled = objects.len().saturating_sub(visible.len());
        for e in visible {
            let Some(o) = objects.get(e) else {
                debug_assert!(false, "the hierarchy lists {e}, which is not prepared");
                continue;
            };
            let center = o.sphere.0 - to_relative;
            let mut depth = 0.0;
            if let Some(v) = view {
                depth = -(v.view_from_relative.transform_point3(center)).z;
            }
            if o.key.alpha_blend {
                blend.push((depth, e));
            } else {
                opaque.push(((o.key, o.mirrored), depth, e));
            }
        }
        match order {
            OpaqueOrder::PipelineFrontToBack => {
                opaque = pipeline_front_to_back(&opaque, objects);
            }
            OpaqueOrder::Entity => opaque.sort_by_key(|o| o.2),
            OpaqueOrder::BackToFront => {
                opaque.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.2.cmp(&b.2)))
            }
        }
        draws.opaque = opaque.into_iter().map(|(_, _, e)| e).collect();
        // Back to front: farthest first; ties by entity.
        blend.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        draws.blend = blend.into_iter().map(|(_, e)| e).collect();
        draws
    }
}

/// An opaque draw as [`DrawList::build`] sorts it: its pipeline (shader
/// key and winding), depth and entity.
type OpaqueDraw = ((ShaderKey, bool), f64, Entity);

/// `opaque` in [`OpaqueOrder::PipelineFrontToBack`] order.
fn pipeline_front_to_back(opaque: &[OpaqueDraw], objects: &Objects) -> Vec<OpaqueDraw> {
    // Within a pipeline, objects that can share an instanced
    // draw (same mesh, maps and material) sit together, the
    // groups in the order of their nearest member and each front
    // to back: objects that share nothing stay front to back.
    // A group is known by its nearest depth and its first
    // entity (not by the hash, which holds addresses: the order
    // is the same in every run). Pipelines ranked by their key
    // (few distinct ones), depths as totally ordered integers:
    // one sort of plain integer tuples.
    let distinct: std::collections::HashSet<(ShaderKey, bool)> =
        opaque.iter().map(|o| o.0).collect();
    let mut pipelines: Vec<(ShaderKey, bool)> = distinct.into_iter().collect();
    pipelines.sort_unstable();
    let rank: HashMap<(ShaderKey, bool), u32> = pipelines
        .iter()
        .enumerate()
        .map(|(r, k)| (*k, r as u32))
        .collect();
    let mut groups: HashMap<(u32, u64), (f64, Entity)> = HashMap::new();
    let ranked: Vec<(u32, u64)> = opaque
        .iter()
        .map(|(k, _, e)| (rank[k], objects.get(*e).expect("listed").batch))
        .collect();
    for ((_, d, e), g) in opaque.iter().zip(&ranked) {
        let g = groups.entry(*g).or_insert((*d, *e));
        g.0 = g.0.min(*d);
        g.1 = g.1.min(*e);
    }
    // (pipeline rank, group's nearest depth, group's first
    // entity, depth, entity) and the draw's index.
    type SortKey = (u32, u64, Entity, u64, Entity);
    let mut keyed: Vec<(SortKey, u32)> = opaque
        .iter()
        .zip(&ranked)
        .enumerate()
        .map(|(i, ((_, d, e), g))| {
            let (gd, ge) = groups[g];
            ((g.0, depth_bits(gd), ge, depth_bits(*d), *e), i as u32)
        })
        .collect();
    keyed.sort_unstable();
    keyed.iter().map(|(_, i)| opaque[*i as usize]).collect()
}

/// A depth as an integer of the same order as `f64::total_cmp`.
fn depth_bits(d: f64) -> u64 {
    let b = d.to_bits();
    if b >> 63 == 1 { !b } else { b | 1 << 63 }
}

/// One draw call: a run of the draw list (its instances: instance k of the
/// frame reads draw-list entry k's slot) and what its objects share.
#[derive(Clone, Debug)]
pub(crate) struct Run {
    pub(crate) instances: std::ops::Range<u32>,
    pub(crate) key: ShaderKey,
    pub(crate) mirrored: bool,
    pub(crate) mesh: usize,
    pub(crate) atlas: Option<u32>,
    pub(crate) textures: u32,
    pub(crate) material: u32,
}

/// The draw calls of `draws`: runs of draw-list entries that share
/// pipeline, lightmap atlas, mesh, maps and material are one instanced draw
/// (with `batching`; one entry each without).
pub(crate) fn draw_runs(draws: &DrawList, objects: &Objects, batching: bool) -> Vec<Run> {
    let order: Vec<&crate::objects::GpuObject> = draws
        .iter()
        .map(|e| objects.get(e).expect("listed"))
        .collect();
    let mut runs = Vec::new();
    let mut k = 0;
    while k < order.len() {
        let o = order[k];
        let mut end = k + 1;
        while batching && end < order.len() {
            let b = order[end];
            if (b.key, b.mirrored, b.atlas) != (o.key, o.mirrored, o.atlas)
                || !Objects::batchable(o, b)
            {
                break;
            }
            end += 1;
        }
        runs.push(Run {
            instances: k as u32..end as u32,
            key: o.key,
            mirrored: o.mirrored,
            mesh: o.mesh,
            atlas: o.atlas,
            textures: o.textures,
            material: o.material,
        });
        k = end;
    }
    runs
}

/// Where in its target a view is drawn: a rectangle of pixels (x right,
/// y down from the top-left corner), for a rear-view mirror over the main
/// view or one half of a split screen. The view's size is the viewport's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Viewport {
    /// Left edge, pixels.
    pub x: u32,
    /// Top edge, pixels.
    pub y: u32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

/// The attachments the pass owns for one (size, sample count, format):
/// depth, and the multisampled colour target when MSAA is on (resolved
/// into the host's target).
struct Targets {
    depth: wgpu::TextureView,
    msaa: Option<wgpu::TextureView>,
    /// The frame (count of [`ForwardPass::end_frame`] calls) it was last
    /// used in.
    used: u64,
}

/// What a recorded pass has bound so far: state already set is not set
/// again ([`Bound::draw`]).
#[derive(Default)]
struct Bound {
    pipeline: Option<PipelineKey>,
    /// The object group's texture set and material slot.
    group: Option<(u32, u32)>,
    atlas: Option<Option<u32>>,
    mesh: Option<usize>,
}

impl Bound {
    /// Records run `o` with pipeline `key`, setting only the state that
    /// differs from the last draw's.
    fn draw(
        &mut self,
        pass: &mut wgpu::RenderPass<'_>,
        inputs: &PassInputs<'_>,
        key: PipelineKey,
        o: &Run,
    ) {
        if self.pipeline != Some(key) {
            pass.set_pipeline(inputs.pipelines.get(&key));
            self.pipeline = Some(key);
            // Another pipeline may read other vertex buffers.
            self.mesh = None;
        }
        if self.group != Some((o.textures, o.material)) {
            let (bind_group, offset) = inputs.objects.binding(o.textures, o.material);
            pass.set_bind_group(1, bind_group, &[offset]);
            self.group = Some((o.textures, o.material));
        }
        if self.atlas != Some(o.atlas) {
            pass.set_bind_group(2, inputs.lightmaps.group(o.atlas), &[]);
            self.atlas = Some(o.atlas);
        }
        let m = inputs.meshes.get(o.mesh);
        if self.mesh != Some(o.mesh) {
            set_mesh(pass, m, o);
            self.mesh = Some(o.mesh);
        }
        pass.draw_indexed(0..m.index_count, 0, o.instances.clone());
    }
}

/// Binds mesh `m`'s vertex and index buffers for run `o` (its colours and
/// lightmap UVs only where its permutation reads them).
fn set_mesh(pass: &mut wgpu::RenderPass<'_>, m: &GpuMesh, o: &Run) {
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
    if o.key.lightmap
        && let Some(uv) = &m.lightmap_uv
    {
        pass.set_vertex_buffer(5, uv.slice(..));
    }
    pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
}

/// What recording one view reads.
pub(crate) struct PassInputs<'a> {
    pub(crate) frame: &'a FrameUniforms,
    pub(crate) objects: &'a Objects,
    pub(crate) meshes: &'a Meshes,
    pub(crate) pipelines: &'a Pipelines,
    pub(crate) lightmaps: &'a Lightmaps,
    /// The view's draw calls ([`draw_runs`]).
    pub(crate) runs: &'a [Run],
    /// The view's draw-list slots.
    pub(crate) slots: &'a DrawSlots,
    /// The pass's beginning and end written to a query set (GPU timing).
    pub(crate) timestamps: Option<wgpu::RenderPassTimestampWrites<'a>>,
}

type TargetKey = ((u32, u32), u32, wgpu::TextureFormat);

/// The pass's own state: attachments per target size (views of one frame
/// drawn into targets of one size share them), clear colour, sample count,
/// the viewport background pipelines.
pub(crate) struct ForwardPass {
    targets: HashMap<TargetKey, Targets>,
    backgrounds: HashMap<(wgpu::TextureFormat, u32), wgpu::RenderPipeline>,
    frame: u64,
    pub(crate) background: wgpu::Color,
    pub(crate) samples: u32,
}

/// A viewport's background: a triangle over the viewport (the scissor
/// clips it) whose colour is the pass's blend constant.
const BACKGROUND_WGSL: &str = "
@vertex fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let corner = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(corner * 2.0 - 1.0, 0.0, 1.0);
}
@fragment fn fs() -> @location(0) vec4<f32> {
    return vec4<f32>(1.0);
}
";

impl ForwardPass {
    pub(crate) fn new() -> Self {
        Self {
            targets: HashMap::new(),
            backgrounds: HashMap::new(),
            frame: 0,
            background: wgpu::Color::BLACK,
            samples: 1,
        }
    }

    /// A frame was prepared: attachments no view used in the last frame
    /// are dropped.
    pub(crate) fn end_frame(&mut self) {
        let frame = self.frame;
        self.targets.retain(|_, t| t.used + 1 >= frame);
        self.frame += 1;
    }

    /// Makes the attachments for a target of `size` and `format` at the
    /// current sample count (kept while a view uses them), and the
    /// background pipeline a viewport needs.
    pub(crate) fn ensure_targets(
        &mut self,
        ctx: &GpuContext,
        size: (u32, u32),
        format: wgpu::TextureFormat,
        viewport: bool,
    ) -> Result<(), GpuError> {
        let samples = self.samples;
        let frame = self.frame;
        if viewport && !self.backgrounds.contains_key(&(format, samples)) {
            let pipeline = ctx.scoped("viewport background pipeline", || {
                background_pipeline(&ctx.device, format, samples)
            })?;
            self.backgrounds.insert((format, samples), pipeline);
        }
        if let Some(t) = self.targets.get_mut(&(size, samples, format)) {
            t.used = frame;
            return Ok(());
        }
        let device = &ctx.device;
        let targets = ctx.scoped("target creation", || {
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
                depth: make("depth", DEPTH_FORMAT),
                msaa: (samples > 1).then(|| make("msaa colour", format)),
                used: frame,
            }
        })?;
        self.targets.insert((size, samples, format), targets);
        Ok(())
    }

    /// Records one view's pass into `encoder`: clears the target (only the
    /// viewport, to the background, when there is one; the rest of the
    /// target keeps what earlier passes drew) and the depth buffer, then
    /// draws the list. [`Self::ensure_targets`] and the pipelines for
    /// `format` must be ready.
    ///
    /// With MSAA a viewport pass resolves its whole multisampled target into
    /// the host's: views drawn into viewports of one target must follow
    /// each other, with no pass of the host's between them.
    pub(crate) fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        size: (u32, u32),
        viewport: Option<Viewport>,
        inputs: PassInputs<'_>,
    ) {
        let timestamps = inputs.timestamps.clone();
        let mut pass = self.begin(encoder, target, format, size, viewport, timestamps);
        if let Some(v) = viewport {
            self.clear_viewport(&mut pass, v, format);
        }
        pass.set_bind_group(0, &inputs.frame.bind_group, &[]);
        // The draw list's slots, bound once: a draw's instances are its run
        // of the list (instance k of the frame reads slot k).
        pass.set_vertex_buffer(6, inputs.slots.buffer().slice(..));
        // State already set is not set again: consecutive draws of one mesh,
        // pipeline and material (one draw per object with batching off) cost
        // a draw each.
        let mut bound = Bound::default();
        for o in inputs.runs {
            let key = PipelineKey {
                shader: ShaderKey {
                    lights: inputs.frame.features,
                    debug: inputs.frame.debug,
                    ..o.key
                },
                mirrored: o.mirrored,
                samples: self.samples,
                format,
            };
            bound.draw(&mut pass, &inputs, key, o);
        }
    }

    /// Begins the pass into `target` (through the multisampled target
    /// when MSAA is on), the depth cleared, the colour cleared to the
    /// background unless a `viewport` is drawn (which keeps the rest).
    fn begin<'e>(
        &self,
        encoder: &'e mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        size: (u32, u32),
        viewport: Option<Viewport>,
        timestamps: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) -> wgpu::RenderPass<'e> {
        let targets = &self.targets[&(size, self.samples, format)];
        let (view, resolve) = match &targets.msaa {
            Some(msaa) => (msaa, Some(target)),
            None => (target, None),
        };
        let load = match viewport {
            Some(_) => wgpu::LoadOp::Load,
            None => wgpu::LoadOp::Clear(self.background),
        };
        encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("forward"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: resolve,
                ops: wgpu::Operations {
                    load,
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
            timestamp_writes: timestamps,
            occlusion_query_set: None,
            multiview_mask: None,
        })
    }

    /// Clears viewport `v` (and only it: the scissor) to the background.
    fn clear_viewport(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        v: Viewport,
        format: wgpu::TextureFormat,
    ) {
        let (x, y, w, h) = (v.x as f32, v.y as f32, v.width as f32, v.height as f32);
        pass.set_viewport(x, y, w, h, 0.0, 1.0);
        pass.set_scissor_rect(v.x, v.y, v.width, v.height);
        pass.set_pipeline(&self.backgrounds[&(format, self.samples)]);
        pass.set_blend_constant(self.background);
        pass.draw(0..3, 0..1);
    }
}

/// The viewport background pipeline for a target format and sample count:
/// writes the blend constant, leaves depth alone (the pass cleared it).
fn background_pipeline(
    device: &wgpu::Device,
    format: wgpu::TextureFormat,
    samples: u32,
) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("viewport background"),
        source: wgpu::ShaderSource::Wgsl(BACKGROUND_WGSL.into()),
    });
    let constant = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::Constant,
        dst_factor: wgpu::BlendFactor::Zero,
        operation: wgpu::BlendOperation::Add,
    };
    crate::FullscreenPipeline {
        label: "viewport background",
        module: &module,
        layout: None,
        target: wgpu::ColorTargetState {
            format,
            blend: Some(wgpu::BlendState {
                color: constant,
                alpha: constant,
            }),
            write_mask: wgpu::ColorWrites::ALL,
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(false),
            depth_compare: Some(wgpu::CompareFunction::Always),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        samples,
    }
    .build(device)
}
