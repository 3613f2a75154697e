//! The light manager of one view: the light block's uniform buffer (header
//! plus `capacity` lights), the light clusters' storage buffer, the Mixed
//! lights' slots in the block, and the view's bind group (group 0: the view
//! uniform, the lights, the clusters, the slots), each written only when its
//! bytes change. Every view of a frame has its own (one view's writes never
//! reach another's draws).
//!
//! Data comes from [`GatheredLights`] (gathered on the CPU by
//! `phong_core::gather` for this view, versioned), the view uniform and the
//! view; it goes to every draw's group 0 in this view. The capacity follows from the device's
//! uniform binding size ([`phong_core::gather::capacity_for_binding_size`]).
//! The clusters ([`crate::clusters`]) are rebuilt when the culled lights or
//! the view change, and only while the block holds enough ranged live
//! lights for culling to pay ([`CULL_FROM`]).

use phong_core::gather::{GatheredLights, GpuLight, LIGHT_HEADER_SIZE, LIGHT_STRIDE, LightHeader};
use phong_core::gpu_data::ViewUniform;
use phong_core::view::View;

use crate::context::GpuContext;
use crate::shader::LightFeatures;
use crate::upload::Uploader;

/// Fewest ranged live lights for clustering to pay ([`LightCulling::Auto`]):
/// on lavapipe a fragment's cluster lookup costs about what five light
/// evaluations do (`phong-bench fill --range 0.4`: 4 ranged lights 28.0 ms
/// culled against 26.4 unculled, 16 lights 29.8 against 47.8).
pub(crate) const CULL_FROM: u32 = 8;

/// Under [`LightCulling::Auto`], the clusters are used only when their
/// lists hold at most this fraction of the ranged live lights on average
/// (over the clusters that list any): a listed light costs a fragment about
/// twice a looped one (its index and fields are fetched per fragment, where
/// the full loop's are the same for every fragment), so clusters that cut
/// little cost time. Measured on lavapipe with 130 ranged lights
/// (`phong-bench run assets/bench/distance_skip.ron`, one run): lists at
/// 0.47 of the lights took 248 ms against 187 for the full loop, at 0.27
/// 172 ms.
pub(crate) const CLUSTERS_PAY_BELOW: f64 = 0.4;

/// When the renderer culls lights per screen cluster.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LightCulling {
    /// From `CULL_FROM` (8) ranged live lights; below, the full loop, which
    /// is faster there.
    #[default]
    Auto,
    /// Whenever there are ranged live lights (for tests and measurements).
    Always,
    /// Never: every fragment loops over every light (for measurements).
    Off,
}

/// How a lightmapped fragment finds the Mixed lights that reach it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MixedLights {
    /// The four at most a texel's mask channels name (the light indices the
    /// bake stores beside the mask): the cost does not grow with the number
    /// of Mixed lights. The default: on the corridor (9 Mixed lamps) it
    /// costs what the loop does on lavapipe (28.07 against 28.14 ms), and
    /// it bounds the work where lamps are many.
    #[default]
    PerTexel,
    /// A loop over every Mixed light, each skipped where its mask channel
    /// reads 0 (kept to measure against: its light loads are uniform, the
    /// per-texel ones gather, which a software rasteriser pays for).
    Loop,
}

/// How the light block reaches its uniform buffer: the lecture's uniform
/// strategies, kept so they can be measured against each other (`phong-bench
/// run assets/bench/uniform_strategies.ron`). All three leave the same bytes
/// in the buffer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize, serde::Serialize))]
pub enum LightUpload {
    /// Only what changed since the last write: the header when it
    /// differs, and each run of lights whose bytes differ (runs fewer than
    /// [`MERGE_GAP`] lights apart are written as one). An idle frame writes
    /// nothing. The default.
    #[default]
    Changed,
    /// The header and every light in one write, every frame.
    WholeEveryFrame,
    /// The header, then each light in a write of its own, every frame (the
    /// per-light uniform updates of a classic renderer).
    PerLightEveryFrame,
}

/// How the light block is laid out in its uniform buffer: the lecture's
/// array of structs, or a structure of arrays (a permutation kept for the
/// experiment: `phong-bench run assets/bench/light_layout.ron`). Both hold
/// the same bytes per light and shade the same frame (tested).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize, serde::Serialize))]
pub enum LightLayout {
    /// One 96-byte struct per light (WGSL `array<Light, N>`). The default.
    #[default]
    ArrayOfStructs,
    /// Each of a light's six 16-byte rows in an array of its own, so a
    /// field of consecutive lights is contiguous ([`soa_bytes`]). Written
    /// whole when the block changes, whatever the [`LightUpload`].
    StructOfArrays,
}

/// The structure-of-arrays image of a light block for a buffer of
/// `capacity` lights: the header, then for each of the six 16-byte rows of
/// [`GpuLight`] an array of `capacity` rows, the first `count` written
/// (`(offset, bytes)` pairs, one per array, after the header at 0).
pub fn soa_bytes(gathered: &GatheredLights, capacity: usize) -> Vec<(u64, Vec<u8>)> {
    const ROW: usize = 16;
    let mut out = vec![(0, bytemuck::bytes_of(&gathered.header).to_vec())];
    for r in 0..LIGHT_STRIDE / ROW {
        let mut bytes = Vec::with_capacity(gathered.lights.len() * ROW);
        for l in &gathered.lights {
            bytes.extend_from_slice(&bytemuck::bytes_of(l)[r * ROW..(r + 1) * ROW]);
        }
        out.push(((LIGHT_HEADER_SIZE + r * capacity * ROW) as u64, bytes));
    }
    out
}

/// Under [`LightUpload::Changed`], changed runs of lights closer than this
/// are written as one (a write has a fixed cost: staging and a copy).
pub const MERGE_GAP: usize = 4;

/// Initial size of the cluster buffer, bytes (it grows by doubling).
const INITIAL_CLUSTER_BYTES: u64 = 64 * 1024;

/// The frame's uniforms on the GPU.
pub(crate) struct FrameUniforms {
    view_buffer: wgpu::Buffer,
    light_buffer: wgpu::Buffer,
    cluster_buffer: wgpu::Buffer,
    /// The light-block slot of each of the bake's Mixed lights (WGSL
    /// `mixed_slots`).
    mixed_slots: wgpu::Buffer,
    /// What `mixed_slots` holds.
    slots_written: Vec<u32>,
    /// The [`GatheredLights::version`] and bake the slot table was made
    /// for.
    pub(crate) slots_for: Option<(u64, usize)>,
    layout: wgpu::BindGroupLayout,
    pub(crate) bind_group: wgpu::BindGroup,
    /// What the view buffer holds.
    view: Option<ViewUniform>,
    /// The [`GatheredLights::version`] the light buffer holds.
    light_version: u64,
    /// How the light block is written.
    upload: LightUpload,
    /// How the light block is laid out.
    light_layout: LightLayout,
    /// Lights the light buffer holds room for.
    capacity: usize,
    /// What the light buffer holds (header, lights), for
    /// [`LightUpload::Changed`]; `None` when unknown.
    written: Option<(LightHeader, Vec<GpuLight>)>,
    /// What the clusters were built from: the culled lights' spheres (and
    /// which ranges they came from) and the view. An intensity change (a
    /// layer weight, a colour) leaves them as they are.
    clusters_for: Option<(Vec<u32>, View)>,
    /// What the last cluster build holds (`None`: none built, or culling
    /// not in use this frame).
    pub(crate) cluster_stats: Option<crate::clusters::ClusterStats>,
    /// Whether the fragments use the last build (it cut enough, or culling
    /// is `Always`); its buffer is written only then.
    clusters_used: bool,
    /// When to cull ranged live lights per cluster.
    culling: LightCulling,
    /// How lightmapped fragments find their Mixed lights.
    pub(crate) mixed_lights: MixedLights,
    /// The light kinds the buffer holds (noted when it is written).
    block_features: LightFeatures,
    /// This frame's permutation features: the block's, and the renderer's
    /// choices (culling, the Mixed lookup). Selects the light loop's code.
    pub(crate) features: LightFeatures,
    /// The debug view every draw uses.
    pub(crate) debug: crate::shader::DebugView,
}

/// What the clusters are built from: the ranged live lights' range in the
/// block, and each one's position, range and range mode (the clusters are
/// built again only when these or the view change).
fn cluster_inputs(gathered: &GatheredLights, ranged_live: &std::ops::Range<u32>) -> Vec<u32> {
    let mut inputs = vec![ranged_live.start, ranged_live.end];
    for l in gathered
        .lights
        .get(ranged_live.start as usize..ranged_live.end as usize)
        .unwrap_or(&[])
    {
        inputs.extend(l.position.map(f32::to_bits));
        inputs.extend([l.range.to_bits(), l.range_mode]);
    }
    inputs
}

fn frame_bind_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    buffers: [&wgpu::Buffer; 4],
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("frame"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: buffers[0].as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: buffers[1].as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: buffers[2].as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: buffers[3].as_entire_binding(),
            },
        ],
    })
}

fn cluster_buffer(device: &wgpu::Device, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("light clusters"),
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl FrameUniforms {
    pub(crate) fn new(ctx: &GpuContext, layout: &wgpu::BindGroupLayout, capacity: u32) -> Self {
        let device = &ctx.device;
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
        let cluster_buffer = cluster_buffer(device, INITIAL_CLUSTER_BYTES);
        let mixed_slots = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("mixed light slots"),
            size: phong_core::gpu_data::MAX_MIXED_LIGHTS as u64 * 4,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = frame_bind_group(
            device,
            layout,
            [&view_buffer, &light_buffer, &cluster_buffer, &mixed_slots],
        );
        Self {
            view_buffer,
            light_buffer,
            cluster_buffer,
            mixed_slots,
            slots_written: Vec::new(),
            slots_for: None,
            layout: layout.clone(),
            bind_group,
            view: None,
            light_version: 0,
            upload: LightUpload::default(),
            light_layout: LightLayout::default(),
            capacity: capacity as usize,
            written: None,
            clusters_for: None,
            cluster_stats: None,
            culling: LightCulling::Auto,
            clusters_used: false,
            mixed_lights: MixedLights::default(),
            block_features: LightFeatures::default(),
            features: LightFeatures::default(),
            debug: Default::default(),
        }
    }

    /// Sets when to cull per cluster; a change rebuilds the clusters at the
    /// next frame (a build Auto declined was never written to the buffer).
    pub(crate) fn set_culling(&mut self, culling: LightCulling) {
        if self.culling != culling {
            self.culling = culling;
            self.clusters_for = None;
        }
    }

    /// When it culls per cluster.
    pub(crate) fn culling(&self) -> LightCulling {
        self.culling
    }

    /// Sets how the light block is written (the next write starts from
    /// nothing known).
    pub(crate) fn set_light_upload(&mut self, upload: LightUpload) {
        self.upload = upload;
        self.written = None;
    }

    /// How the light block is written.
    pub(crate) fn light_upload(&self) -> LightUpload {
        self.upload
    }

    /// Sets how the light block is laid out (the next frame writes it
    /// whole in that layout).
    pub(crate) fn set_light_layout(&mut self, layout: LightLayout) {
        if self.light_layout != layout {
            self.light_layout = layout;
            self.written = None;
            // No gathered version matches: the next frame writes.
            self.light_version = u64::MAX;
        }
    }

    /// How the light block is laid out.
    pub(crate) fn light_layout(&self) -> LightLayout {
        self.light_layout
    }

    /// Writes the light block by the chosen strategy.
    fn upload_lights(&mut self, ctx: &GpuContext, up: &mut Uploader, gathered: &GatheredLights) {
        let (queue, buffer) = (&ctx.queue, &self.light_buffer);
        let light_offset = |i: usize| (LIGHT_HEADER_SIZE + i * LIGHT_STRIDE) as u64;
        if self.light_layout == LightLayout::StructOfArrays {
            for (offset, bytes) in soa_bytes(gathered, self.capacity) {
                up.write_buffer(queue, buffer, offset, &bytes);
            }
            return;
        }
        match self.upload {
            LightUpload::WholeEveryFrame => up.write_buffer(queue, buffer, 0, &gathered.bytes()),
            LightUpload::PerLightEveryFrame => {
                up.write_buffer(queue, buffer, 0, bytemuck::bytes_of(&gathered.header));
                for (i, l) in gathered.lights.iter().enumerate() {
                    up.write_buffer(queue, buffer, light_offset(i), bytemuck::bytes_of(l));
                }
            }
            LightUpload::Changed => {
                let Some((header, lights)) = &mut self.written else {
                    up.write_buffer(queue, buffer, 0, &gathered.bytes());
                    self.written = Some((gathered.header, gathered.lights.clone()));
                    return;
                };
                if *header != gathered.header {
                    up.write_buffer(queue, buffer, 0, bytemuck::bytes_of(&gathered.header));
                    *header = gathered.header;
                }
                let new = &gathered.lights;
                let differs = |i: usize| lights.get(i) != Some(&new[i]);
                let mut i = 0;
                while i < new.len() {
                    if !differs(i) {
                        i += 1;
                        continue;
                    }
                    // A run of changed lights, gaps under MERGE_GAP included.
                    let start = i;
                    let mut end = i + 1;
                    let mut k = end;
                    while k < new.len() && k < end + MERGE_GAP {
                        if differs(k) {
                            end = k + 1;
                        }
                        k += 1;
                    }
                    up.write_buffer(
                        queue,
                        buffer,
                        light_offset(start),
                        bytemuck::cast_slice(&new[start..end]),
                    );
                    i = end;
                }
                lights.clear();
                lights.extend_from_slice(new);
            }
        }
    }

    /// What the view buffer holds.
    pub(crate) fn view_uniform(&self) -> Option<ViewUniform> {
        self.view
    }

    /// Writes the view uniform when it differs from what the buffer holds.
    pub(crate) fn write_view(&mut self, ctx: &GpuContext, up: &mut Uploader, view: ViewUniform) {
        if self.view != Some(view) {
            up.write_buffer(&ctx.queue, &self.view_buffer, 0, bytemuck::bytes_of(&view));
            self.view = Some(view);
        }
    }

    /// Writes the light-block slot of each of the bake's Mixed lights
    /// ([`phong_core::gpu_data::NO_SLOT`] for one not in this view's block)
    /// when it changed.
    pub(crate) fn set_mixed_slots(&mut self, ctx: &GpuContext, up: &mut Uploader, slots: &[u32]) {
        let slots = &slots[..slots
            .len()
            .min(phong_core::gpu_data::MAX_MIXED_LIGHTS as usize)];
        if self.slots_written == slots {
            return;
        }
        if !slots.is_empty() {
            up.write_buffer(
                &ctx.queue,
                &self.mixed_slots,
                0,
                bytemuck::cast_slice(slots),
            );
        }
        self.slots_written = slots.to_vec();
    }

    /// Writes the light block (header + count * stride) when its version
    /// moved, notes which light kinds it holds, and rebuilds the clusters
    /// when the block or the view changed and the block has ranged live
    /// lights to cull.
    pub(crate) fn write_lights(
        &mut self,
        ctx: &GpuContext,
        up: &mut Uploader,
        gathered: &GatheredLights,
        view: Option<&View>,
    ) {
        let block_changed = self.write_block(ctx, up, gathered);
        let h = &gathered.header;
        let ranged_live = h.unranged_count..h.dynamic_count;
        let cull = view.is_some() && self.culls(&ranged_live);
        self.features = LightFeatures {
            clustered: false,
            mixed_by_texel: self.mixed_lights == MixedLights::PerTexel,
            soa: self.light_layout == LightLayout::StructOfArrays,
            ..self.block_features
        };
        let Some(view) = view.filter(|_| cull) else {
            self.cluster_stats = None;
            self.clusters_for = None;
            self.clusters_used = false;
            return;
        };
        // Nothing to look at when neither the block nor the view moved.
        if !block_changed && self.clusters_for.as_ref().is_some_and(|(_, at)| at == view) {
            self.features.clustered = self.clusters_used;
            return;
        }
        let inputs = cluster_inputs(gathered, &ranged_live);
        if self
            .clusters_for
            .as_ref()
            .is_some_and(|(i, at)| *i == inputs && at == view)
        {
            self.features.clustered = self.clusters_used;
            return;
        }
        let data = crate::clusters::build(
            view,
            &gathered.lights,
            ranged_live.start as usize..ranged_live.end as usize,
        );
        self.judge_clusters(&data, ranged_live.len(), inputs, view);
        if !self.clusters_used {
            return;
        }
        self.write_clusters(ctx, up, &data);
    }

    /// Writes the light block when its version moved (or every frame, as
    /// [`LightUpload`] says) and notes which light kinds it holds; returns
    /// whether the block changed.
    fn write_block(
        &mut self,
        ctx: &GpuContext,
        up: &mut Uploader,
        gathered: &GatheredLights,
    ) -> bool {
        let block_changed = gathered.version != self.light_version;
        let every_frame =
            self.upload != LightUpload::Changed && self.light_layout == LightLayout::ArrayOfStructs;
        if block_changed || every_frame {
            self.upload_lights(ctx, up, gathered);
        }
        if block_changed {
            self.light_version = gathered.version;
            self.block_features = LightFeatures::of(&gathered.lights, gathered.header.mixed_count);
        }
        block_changed
    }

    /// Whether to cull the `ranged_live` lights of the block per cluster:
    /// culling pays from CULL_FROM ranged live lights; below, the full
    /// loop is faster.
    fn culls(&self, ranged_live: &std::ops::Range<u32>) -> bool {
        match self.culling {
            LightCulling::Auto => ranged_live.len() >= CULL_FROM as usize,
            LightCulling::Always => !ranged_live.is_empty(),
            LightCulling::Off => false,
        }
    }

    /// Whether the clusters `data` (of `ranged_live` lights) are used: they
    /// are when culling is forced or they cut enough; their statistics and
    /// what they were built from (`inputs`, `view`) are kept.
    fn judge_clusters(&mut self, data: &[u32], ranged_live: usize, inputs: Vec<u32>, view: &View) {
        let mut stats = crate::clusters::ClusterStats::of(data);
        self.clusters_used = self.culling == LightCulling::Always
            || stats.entries as f64
                <= CLUSTERS_PAY_BELOW * stats.occupied as f64 * ranged_live as f64;
        stats.used = self.clusters_used;
        self.cluster_stats = Some(stats);
        self.clusters_for = Some((inputs, *view));
        self.features.clustered = self.clusters_used;
    }

    /// Writes the clusters `data`, the cluster buffer grown (and the frame
    /// bind group made again) when they do not fit.
    fn write_clusters(&mut self, ctx: &GpuContext, up: &mut Uploader, data: &[u32]) {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        if bytes.len() as u64 > self.cluster_buffer.size() {
            let size = (bytes.len() as u64).next_power_of_two();
            self.cluster_buffer = cluster_buffer(&ctx.device, size);
            self.bind_group = frame_bind_group(
                &ctx.device,
                &self.layout,
                [
                    &self.view_buffer,
                    &self.light_buffer,
                    &self.cluster_buffer,
                    &self.mixed_slots,
                ],
            );
        }
        up.write_buffer(&ctx.queue, &self.cluster_buffer, 0, bytes);
    }
}
