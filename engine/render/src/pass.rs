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
use crate::meshes::Meshes;
use crate::objects::Objects;
use crate::pipelines::{DEPTH_FORMAT, PipelineKey, Pipelines};
use crate::shader::ShaderKey;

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
}

impl DrawList {
    /// Every draw in submission order: opaque, then blended.
    pub fn iter(&self) -> impl Iterator<Item = Entity> + '_ {
        self.opaque.iter().chain(&self.blend).copied()
    }

    /// The draw list of the prepared objects (their bounds relative to
    /// `origin`) seen from `view` (every object, unsorted by depth, without
    /// a view).
    pub(crate) fn build(
        objects: &Objects,
        view: Option<&View>,
        origin: glam::DVec3,
        order: OpaqueOrder,
    ) -> Self {
        let mut draws = DrawList::default();
        let mut blend = Vec::new();
        let mut opaque = Vec::new();
        let to_relative = view.map_or(glam::DVec3::ZERO, |v| v.camera_position - origin);
        for (&e, o) in &objects.map {
            let center = o.sphere.0 - to_relative;
            let mut depth = 0.0;
            if let Some(v) = view {
                if !v.sphere_visible(center, o.sphere.1) {
                    draws.culled += 1;
                    continue;
                }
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
                // Within a pipeline, objects that can share an instanced
                // draw (same mesh, maps and material) sit together, the
                // groups in the order of their nearest member and each front
                // to back: objects that share nothing stay front to back.
                // A group is known by its nearest depth and its first
                // entity (not by the hash, which holds addresses: the order
                // is the same in every run). Keys computed once, then one
                // sort of plain tuples.
                let mut groups: HashMap<((ShaderKey, bool), u64), (f64, Entity)> = HashMap::new();
                let batches: Vec<u64> = opaque
                    .iter()
                    .map(|(_, _, e)| objects.map[e].batch)
                    .collect();
                for ((k, d, e), b) in opaque.iter().zip(&batches) {
                    let g = groups.entry((*k, *b)).or_insert((*d, *e));
                    g.0 = g.0.min(*d);
                    g.1 = g.1.min(*e);
                }
                // (pipeline, group's nearest depth, group's first entity),
                // depth, entity.
                type Keyed = (((ShaderKey, bool), f64, Entity), f64, Entity);
                let mut keyed: Vec<Keyed> = opaque
                    .iter()
                    .zip(&batches)
                    .map(|((k, d, e), b)| {
                        let g = groups[&(*k, *b)];
                        ((*k, g.0, g.1), *d, *e)
                    })
                    .collect();
                keyed.sort_by(|a, b| {
                    (a.0.0)
                        .cmp(&b.0.0)
                        .then(a.0.1.total_cmp(&b.0.1))
                        .then(a.0.2.cmp(&b.0.2))
                        .then(a.1.total_cmp(&b.1))
                        .then(a.2.cmp(&b.2))
                });
                opaque = keyed
                    .into_iter()
                    .map(|((k, _, _), d, e)| (k, d, e))
                    .collect();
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

/// The draw calls of `draws`: runs of draw-list entries that share
/// pipeline, lightmap atlas, mesh, maps and material are one instanced draw
/// (with `batching`; one entry each without). Instance index k is draw-list
/// entry k: the vertex stage reads its slot.
pub(crate) fn draw_runs(
    draws: &DrawList,
    objects: &Objects,
    batching: bool,
) -> Vec<std::ops::Range<usize>> {
    let order: Vec<&crate::objects::GpuObject> = draws.iter().map(|e| &objects.map[&e]).collect();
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
        runs.push(k..end);
        k = end;
    }
    runs
}

/// The attachments the pass owns: depth, and the multisampled colour
/// target when MSAA is on (resolved into the host's target).
struct Targets {
    size: (u32, u32),
    samples: u32,
    format: wgpu::TextureFormat,
    depth: wgpu::TextureView,
    msaa: Option<wgpu::TextureView>,
}

/// What recording one frame reads.
pub(crate) struct PassInputs<'a> {
    pub(crate) frame: &'a FrameUniforms,
    pub(crate) objects: &'a Objects,
    pub(crate) meshes: &'a Meshes,
    pub(crate) pipelines: &'a Pipelines,
    pub(crate) lightmaps: &'a Lightmaps,
    /// The draw list in drawing order and its draw calls ([`draw_runs`]).
    pub(crate) runs: (&'a [Entity], &'a [std::ops::Range<usize>]),
}

/// The pass's own state: attachments, clear colour, sample count.
pub(crate) struct ForwardPass {
    targets: Option<Targets>,
    pub(crate) background: wgpu::Color,
    pub(crate) samples: u32,
}

impl ForwardPass {
    pub(crate) fn new() -> Self {
        Self {
            targets: None,
            background: wgpu::Color::BLACK,
            samples: 1,
        }
    }

    /// Makes the attachments match the target (size, format) and the
    /// sample count; they are recreated only when one of those changes.
    pub(crate) fn ensure_targets(
        &mut self,
        ctx: &GpuContext,
        size: (u32, u32),
        format: wgpu::TextureFormat,
    ) -> Result<(), GpuError> {
        let samples = self.samples;
        if self
            .targets
            .as_ref()
            .is_some_and(|t| t.size == size && t.samples == samples && t.format == format)
        {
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
                size,
                samples,
                format,
                depth: make("depth", DEPTH_FORMAT),
                msaa: (samples > 1).then(|| make("msaa colour", format)),
            }
        })?;
        self.targets = Some(targets);
        Ok(())
    }

    /// Records the pass into `encoder`: clears the target and the depth
    /// buffer, then draws the list. [`Self::ensure_targets`] and the
    /// pipelines for `format` must be ready.
    pub(crate) fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        inputs: PassInputs<'_>,
    ) {
        let targets = self.targets.as_ref().expect("ensure_targets ran first");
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
        pass.set_bind_group(0, &inputs.frame.bind_group, &[]);
        let (order, runs) = inputs.runs;
        for run in runs {
            let o = &inputs.objects.map[&order[run.start]];
            let instances = 0..run.len() as u32;
            let m = inputs.meshes.get(o.mesh);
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
            pass.set_pipeline(inputs.pipelines.get(&key));
            let (group, offset) = inputs.objects.binding(o);
            pass.set_bind_group(1, group, &[offset]);
            pass.set_bind_group(2, inputs.lightmaps.group(o.atlas), &[]);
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
            // The run's object slots, one per instance.
            let slots = inputs.objects.draw_slots();
            pass.set_vertex_buffer(6, slots.slice(run.start as u64 * 4..run.end as u64 * 4));
            pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..m.index_count, 0, instances);
        }
    }
}
