//! The forward renderer (a resource) and its change-detected preparation
//! system: one small manager per kind of GPU data (meshes, textures,
//! objects, lightmaps, the frame's view and lights), the pipelines, and the
//! forward pass that records into a host's command encoder.
//!
//! Data comes from the World through [`prepare_gpu`] (components, the
//! main view and the extra views, each view's gathered lights, lightmaps);
//! it goes to the host's encoder and targets through [`Renderer::record`]
//! (the main view) and [`Renderer::record_view`] (any view, into a target
//! or a viewport of one; the host submits), or [`Renderer::render`], which
//! records the main view into an encoder of its own and submits it.
//!
//! Object data (transforms, materials, meshes, textures, pipelines) is
//! shared by every view; each view has its own uniforms (view, light block,
//! clusters, Mixed-light slots), draw list and draw-list slots, so views
//! recorded into one encoder never overwrite each other's data.

use std::collections::HashMap;
use std::sync::{Arc, Weak};

use bevy_ecs::prelude::*;
use glam::DVec3;
use phong_core::view::View;

use phong_core::components::{
    GlobalTransform, Mesh, PhongMaterial, RenderSettings, SceneSettings, Shading, ShadingMethod,
    StaticGeometry, ToneMapping, effective_shading,
};
use phong_core::gather::{
    ActiveView, ExtraViewLights, ExtraViews, GatheredLights, capacity_for_binding_size,
};
use phong_core::gpu_data::{TONE_MAP_NONE, TONE_MAP_REINHARD, ViewUniform};
use phong_core::lightmap::{Lightmapped, Lightmaps};

use crate::clusters::ClusterStats;
use crate::context::{GpuContext, GpuError};
use crate::lightmaps::{CompositePass, Lightmaps as GpuLightmaps};
use crate::lights::{FrameUniforms, LightCulling, LightLayout, LightUpload, MixedLights};
use crate::meshes::Meshes;
use crate::objects::{DrawSlots, Objects, Stores};
use crate::pass::{DrawList, ForwardPass, OpaqueOrder, PassInputs, Viewport};
use crate::pipelines::{Layouts, PipelineKey, Pipelines};
use crate::shader::{DebugView, ShaderKey, ShaderSources};
use crate::spatial::ObjectChanges;
use crate::textures::Textures;
use crate::upload::{UploadStats, Uploader};
use phong_core::gpu_data::NO_SLOT;

/// How far the camera may go from the origin object data is relative to
/// before the origin moves to it (every object then written once): at 256 m
/// an f32 position is still good to 31 µm.
pub const REBASE_DISTANCE: f64 = 256.0;

/// The draw list's draw calls (runs of it).
type Runs = Vec<crate::pass::Run>;

/// One view's own GPU data.
struct ViewData {
    /// Its camera: `None` for the main view (whichever camera that is).
    camera: Option<Entity>,
    /// The view it was last prepared for.
    view: Option<View>,
    /// Its uniforms: view, light block, clusters, Mixed-light slots.
    frame: FrameUniforms,
    /// Its frustum-culled draw list.
    draws: DrawList,
    /// The draw list's draw calls, computed at the first recording after
    /// the list or an object's pipeline changed.
    runs: Option<Runs>,
    /// The draw list as object slots (the instance-rate vertex buffer).
    slots: DrawSlots,
    /// The viewport origin its view uniform holds (set when it is
    /// recorded).
    viewport_origin: [f32; 2],
}

impl ViewData {
    fn new(
        ctx: &GpuContext,
        layout: &wgpu::BindGroupLayout,
        capacity: u32,
        camera: Option<Entity>,
    ) -> Self {
        Self {
            camera,
            view: None,
            frame: FrameUniforms::new(ctx, layout, capacity),
            draws: DrawList::default(),
            runs: None,
            slots: DrawSlots::new(&ctx.device),
            viewport_origin: [0.0; 2],
        }
    }
}

/// The forward renderer (a resource): GPU copies of everything the scene
/// uses, the pipelines its materials reach, and each view's uniforms and
/// draw list.
#[derive(Resource)]
pub struct Renderer {
    ctx: GpuContext,
    color_format: wgpu::TextureFormat,
    capacity: u32,
    frame_layout: wgpu::BindGroupLayout,
    /// The main view first, then the extra views in entity order.
    views: Vec<ViewData>,
    meshes: Meshes,
    textures: Textures,
    objects: Objects,
    /// The objects' bounds, for culling each view.
    bvh: crate::spatial::Bvh,
    lightmaps: GpuLightmaps,
    pipelines: Pipelines,
    pass: ForwardPass,
    target_size_hint: (u32, u32),
    opaque_order: OpaqueOrder,
    /// What object data is relative to (the camera's position when it was
    /// last rebased); none before the first view.
    origin: Option<DVec3>,
    /// Instanced draws for runs of alike objects.
    batching: bool,
    /// The draw lists must be rebuilt at the next preparation.
    draws_dirty: bool,
    uploader: Uploader,
    error: Option<GpuError>,
    /// Timestamps around the main view's forward pass, when asked for.
    timer: Option<crate::timing::GpuTimer>,
}

/// The renderer's switches ([`Renderer::settings`],
/// [`Renderer::update_settings`]). Every default is what a host wants; the
/// other values exist to measure one strategy against another, or to look
/// (the debug views).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RendererSettings {
    /// Objects that share pipeline, mesh, maps and material (runs of the
    /// draw list) drawn as one instanced draw (the default) or one draw
    /// each.
    pub batching: bool,
    /// The order of the opaque draws (by default grouped by pipeline and
    /// front to back; [`OpaqueOrder::Entity`] exists to measure that sort).
    pub opaque_order: OpaqueOrder,
    /// When to cull lights per screen cluster: [`LightCulling::Auto`] (the
    /// default: where it pays), `Always`, or `Off` (every fragment loops
    /// over every light, skipping by range in the loop).
    pub light_culling: LightCulling,
    /// What the forward pass writes: the lit frame ([`DebugView::Off`], the
    /// default) or a debug view (baked light only, normals, lightmap UV
    /// charts, light ranges); a view's pipelines are built the first time
    /// it is used.
    pub debug_view: DebugView,
    /// How lightmapped fragments find their Mixed lights: the four at most
    /// each texel names ([`MixedLights::PerTexel`], the default) or a loop
    /// over them; both evaluate the same lights.
    pub mixed_lights: MixedLights,
    /// How the light block is written ([`LightUpload::Changed`], the
    /// default: only what changed; or the whole block, or each light
    /// apart, every frame).
    pub light_upload: LightUpload,
    /// How the light block is laid out ([`LightLayout::ArrayOfStructs`],
    /// the default, or a structure of arrays).
    pub light_layout: LightLayout,
    /// Shaders composed with the uniform-inlining guard: by default on
    /// exactly for the drivers [`crate::driver::needs_inlining_guard`]
    /// names. Changing it drops the shaders and pipelines built with the
    /// other setting (built again on demand).
    pub inlining_guard: bool,
}

/// What the renderer holds and did ([`Renderer::stats`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RendererStats {
    /// The draw calls the main view's draw list records: one per run of
    /// alike objects with batching on, one per object without.
    pub draw_calls: usize,
    /// Views prepared this frame: the main view and the extra views.
    pub views: usize,
    /// Bind groups of the prepared objects: one per distinct texture set
    /// (maps and samplers), shared by every object that uses it; object
    /// data lives in one shared buffer.
    pub object_bind_groups: usize,
    /// Distinct materials on the GPU: one slot each in the material
    /// buffer, shared by every object whose material has the same bytes.
    pub materials: usize,
    /// Render pipelines built so far (each permutation in use).
    pub pipelines: usize,
    /// Upload totals: every GPU write of the engine goes through them.
    pub uploads: UploadStats,
    /// Lightmap composite passes recorded so far: one per atlas each time
    /// a layer weight or the bake changed, none on an idle frame.
    pub lightmap_composites: u64,
    /// What the main view's light clusters hold this frame (`None` when
    /// none were built: too few ranged live lights, or culling off; built
    /// but not used when they cut too little, [`ClusterStats::used`]).
    pub light_clusters: Option<ClusterStats>,
}

impl Renderer {
    /// Creates the renderer for a colour format; the light capacity follows
    /// from the device's `max_uniform_buffer_binding_size`.
    ///
    /// An adapter with a known driver problem ([`crate::driver::known_issue`])
    /// is reported once per process as a warning naming the cause and the fix.
    pub fn new(ctx: GpuContext, color_format: wgpu::TextureFormat) -> Result<Self, GpuError> {
        Self::with_capacity(ctx, color_format, None)
    }

    /// [`Self::new`] with at most `light_capacity` lights in the uniform
    /// buffer (at least 1, never more than the device's binding size holds).
    pub fn with_capacity(
        ctx: GpuContext,
        color_format: wgpu::TextureFormat,
        light_capacity: Option<u32>,
    ) -> Result<Self, GpuError> {
        crate::driver::warn_once(&ctx.adapter_info);
        let fits = capacity_for_binding_size(ctx.device.limits().max_uniform_buffer_binding_size);
        let capacity = light_capacity.map_or(fits, |c| c.clamp(1, fits));
        let c = &ctx;
        ctx.scoped("renderer creation", || {
            let layouts = Layouts::new(&c.device);
            Self {
                color_format,
                capacity,
                views: vec![ViewData::new(c, &layouts.frame, capacity, None)],
                frame_layout: layouts.frame.clone(),
                meshes: Meshes::default(),
                textures: Textures::new(&c.device),
                objects: Objects::new(&ctx.device, layouts.object),
                bvh: Default::default(),
                lightmaps: GpuLightmaps::new(c, layouts.lightmap),
                pipelines: Pipelines::new(
                    layouts.pipeline,
                    capacity,
                    crate::driver::needs_inlining_guard(&c.adapter_info),
                ),
                pass: ForwardPass::new(),
                target_size_hint: (0, 0),
                opaque_order: OpaqueOrder::default(),
                origin: None,
                batching: true,
                draws_dirty: false,
                uploader: Uploader::default(),
                error: None,
                timer: None,
                ctx: c.clone(),
            }
        })
    }

    /// The light capacity of this device's UBO.
    pub fn light_capacity(&self) -> u32 {
        self.capacity
    }

    /// The renderer's switches, as they are now. The defaults are what a
    /// host wants; the others exist to measure the engine's strategies
    /// against each other (and the debug views, for looking).
    pub fn settings(&self) -> RendererSettings {
        let main = &self.views[0].frame;
        RendererSettings {
            batching: self.batching,
            opaque_order: self.opaque_order,
            light_culling: main.culling(),
            debug_view: main.debug,
            mixed_lights: main.mixed_lights,
            light_upload: main.light_upload(),
            light_layout: main.light_layout(),
            inlining_guard: self.pipelines.inlining_guard(),
        }
    }

    /// Changes the switches: `edit` gets the current ones
    /// (`renderer.update_settings(|s| s.batching = false)`); each that
    /// changed takes effect at the next preparation (the draw lists, the
    /// light blocks or the shaders built again as it needs), one that did
    /// not costs nothing.
    pub fn update_settings(&mut self, edit: impl FnOnce(&mut RendererSettings)) {
        let old = self.settings();
        let mut new = old;
        edit(&mut new);
        if new.batching != old.batching {
            self.batching = new.batching;
            for v in &mut self.views {
                v.runs = None;
            }
        }
        if new.opaque_order != old.opaque_order {
            self.opaque_order = new.opaque_order;
            self.draws_dirty = true;
        }
        if new.inlining_guard != old.inlining_guard {
            self.pipelines.set_inlining_guard(new.inlining_guard);
        }
        for v in &mut self.views {
            v.frame.set_culling(new.light_culling);
            v.frame.debug = new.debug_view;
            v.frame.mixed_lights = new.mixed_lights;
            v.frame.set_light_upload(new.light_upload);
            v.frame.set_light_layout(new.light_layout);
        }
    }

    /// What the renderer holds and did, in one value: draw calls, views,
    /// GPU objects and upload totals (for tests, benchmarks and HUDs).
    pub fn stats(&self) -> RendererStats {
        let v = &self.views[0];
        let draw_calls = match &v.runs {
            Some(runs) => runs.len(),
            None => crate::pass::draw_runs(&v.draws, &self.objects, self.batching).len(),
        };
        RendererStats {
            draw_calls,
            views: self.views.len(),
            object_bind_groups: self.objects.bind_groups(),
            materials: self.objects.material_count(),
            pipelines: self.pipelines.count(),
            uploads: self.uploader.stats(),
            lightmap_composites: self.lightmaps.composite_passes(),
            light_clusters: v.frame.cluster_stats,
        }
    }

    /// The colour format pipelines are prepared for.
    pub fn color_format(&self) -> wgpu::TextureFormat {
        self.color_format
    }

    /// The main view's draw list (this frame's, once prepared).
    pub fn draws(&self) -> &DrawList {
        &self.views[0].draws
    }

    /// The draw list of the extra view of `camera` (`None` when it has no
    /// active [`phong_core::components::ExtraView`]).
    pub fn view_draws(&self, camera: Entity) -> Option<&DrawList> {
        self.views
            .iter()
            .find(|v| v.camera == Some(camera))
            .map(|v| &v.draws)
    }

    /// Hot reload: rebuilds every shader permutation in use from `sources`
    /// (e.g. [`ShaderSources::from_dir`] on the engine's `shaders/` folder
    /// after an edit). If any permutation fails to compose or compile, the
    /// error comes back naming it with the compiler's message, and the
    /// current shaders and pipelines stay in use; otherwise every pipeline
    /// is rebuilt from the new shaders before this returns (the lightmap
    /// composite too, and every atlas composited again). Returns the number
    /// of shader modules rebuilt: the forward permutations plus the
    /// composite. Permutations first used later are built from the new
    /// sources too.
    pub fn reload_shaders(&mut self, sources: ShaderSources) -> Result<usize, GpuError> {
        // The composite first: a broken one leaves the forward pass as is.
        let composite = self
            .lightmaps
            .build_composite(&self.ctx, &sources.composite)?;
        let n = self.pipelines.reload(&self.ctx, sources)?;
        self.lightmaps.set_composite_pipeline(composite);
        Ok(n + 1)
    }

    /// Reads back the composite of lightmap atlas `atlas` (the weighted sum
    /// of its layers the forward pass samples) as linear RGBA, rows top to
    /// bottom; `None` when that atlas is not on the GPU. For tests and
    /// debug views.
    pub fn read_lightmap_composite(&self, atlas: u32) -> Result<Option<Vec<[f32; 4]>>, GpuError> {
        let Some(texture) = self.lightmaps.composite_texture(atlas) else {
            return Ok(None);
        };
        let size = (texture.width(), texture.height());
        let bytes = crate::target::read_texture(&self.ctx, texture, texture.format(), size)?;
        let halves: &[[half::f16; 4]] = bytemuck::cast_slice(&bytes);
        Ok(Some(
            halves.iter().map(|t| t.map(half::f16::to_f32)).collect(),
        ))
    }

    /// The shader permutations built so far.
    pub fn built_shader_keys(&self) -> Vec<ShaderKey> {
        self.pipelines.shader_keys()
    }

    /// Records the prepared main view into the host's `encoder`, drawing
    /// into the whole of `target` (a view of a texture of `size` pixels and
    /// format `format`, owned by the host). The host finishes and submits
    /// the encoder, and may record its own passes before or after this one
    /// (a HUD, a post effect).
    ///
    /// Errors from preparation, and wgpu validation errors while the engine
    /// creates attachments or pipelines, come back typed. Errors wgpu finds
    /// in the recorded commands are reported when the host finishes the
    /// encoder and submits it: to the host's error scope around that call,
    /// or else to its `Device::on_uncaptured_error` handler. The engine owns
    /// its depth buffer (reversed-Z `Depth32Float`, cleared each pass); a
    /// host cannot pass its own.
    pub fn record(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        size: (u32, u32),
    ) -> Result<(), GpuError> {
        self.record_index(0, encoder, target, format, size, None)
    }

    /// Records the prepared view of `camera` (the main view's camera or an
    /// [`phong_core::components::ExtraView`]'s) into the host's `encoder`:
    /// into the whole of `target` (a texture of `target_size` pixels), or
    /// only into `viewport` of it, which is cleared to the background first
    /// while the rest of the target keeps what was drawn there (a rear-view
    /// mirror over the main view, one half of a split screen). The view's
    /// size (the viewport's, or else the target's) must be the one it was
    /// prepared for: [`RenderSettings`]' for the main view, the
    /// `ExtraView`'s for an extra view. Record each view at most once per
    /// frame, every view of a frame into one encoder or several submitted
    /// in order. With MSAA, views drawn into viewports of one target must
    /// be recorded one after the other. Errors as [`Self::record`]'s.
    #[allow(clippy::too_many_arguments)]
    pub fn record_view(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        camera: Entity,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        target_size: (u32, u32),
        viewport: Option<Viewport>,
    ) -> Result<(), GpuError> {
        let index = self
            .views
            .iter()
            .position(|v| v.view.is_some_and(|view| view.camera == camera))
            .ok_or(GpuError::UnknownView(camera))?;
        if let Some(v) = viewport
            && (v.width == 0
                || v.height == 0
                || v.x as u64 + v.width as u64 > target_size.0 as u64
                || v.y as u64 + v.height as u64 > target_size.1 as u64)
        {
            return Err(GpuError::Viewport {
                viewport: [v.x, v.y, v.width, v.height],
                target: target_size,
            });
        }
        self.record_index(index, encoder, target, format, target_size, viewport)
    }

    /// Records view `index` (its viewport origin written first when it
    /// moved: the fragment stage finds its light cluster from view pixels).
    fn record_index(
        &mut self,
        index: usize,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        target_size: (u32, u32),
        viewport: Option<Viewport>,
    ) -> Result<(), GpuError> {
        let composites = self.ready(index, format, target_size, viewport)?;
        self.set_viewport_origin(index, viewport);
        self.lightmaps.record_composites(encoder, &composites);
        let v = &self.views[index];
        let timer = self.timer.as_mut().filter(|_| index == 0);
        self.pass.record(
            encoder,
            target,
            format,
            target_size,
            viewport,
            PassInputs {
                frame: &v.frame,
                objects: &self.objects,
                meshes: &self.meshes,
                pipelines: &self.pipelines,
                lightmaps: &self.lightmaps,
                runs: v.runs.as_deref().unwrap_or(&[]),
                slots: &v.slots,
                timestamps: timer.as_ref().map(|t| t.writes()),
            },
        );
        if let Some(t) = timer {
            t.resolve(encoder);
        }
        Ok(())
    }

    fn set_viewport_origin(&mut self, index: usize, viewport: Option<Viewport>) {
        let origin = viewport.map_or([0.0; 2], |v| [v.x as f32, v.y as f32]);
        let data = &mut self.views[index];
        if data.viewport_origin != origin {
            data.viewport_origin = origin;
            if let Some(mut uniform) = data.frame.view_uniform() {
                uniform.viewport_origin = origin;
                data.frame
                    .write_view(&self.ctx, &mut self.uploader, uniform);
            }
        }
    }

    /// Times the main view's forward pass on the GPU from now on (`true`)
    /// or stops (`false`), with timestamp queries written at the pass's
    /// beginning and end. Returns whether the timer runs: only where the
    /// device has `wgpu::Features::TIMESTAMP_QUERY` (a host asks for it
    /// when it creates the device; [`GpuContext::headless`] does where the
    /// adapter has it). Read each frame's time with
    /// [`Self::read_gpu_time_ms`].
    pub fn set_gpu_timing(&mut self, on: bool) -> bool {
        self.timer = if on {
            self.timer
                .take()
                .or_else(|| crate::timing::GpuTimer::new(&self.ctx))
        } else {
            None
        };
        self.timer.is_some()
    }

    /// The GPU time of the main view's forward pass last recorded, in
    /// milliseconds, once the host has submitted it (call it after the
    /// submit: before, it reads the previous frame's stamps): waits for the
    /// queue, then reads the timestamps back. None without the timer
    /// ([`Self::set_gpu_timing`]) or when no pass was recorded since the
    /// last read. The lightmap composites (their own passes, when a layer
    /// weight changed) are not in it.
    pub fn read_gpu_time_ms(&mut self) -> Option<f64> {
        let ctx = self.ctx.clone();
        self.timer.as_mut()?.read_ms(&ctx)
    }

    /// Renders the prepared main view into `target` with an encoder of its
    /// own and submits it: [`Self::record`] for hosts that have nothing else
    /// to put in the frame. wgpu's errors from recording and submission come
    /// back typed too.
    pub fn render(
        &mut self,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        size: (u32, u32),
    ) -> Result<(), GpuError> {
        let ctx = self.ctx.clone();
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("forward"),
            });
        self.record_index(0, &mut encoder, target, format, size, None)?;
        // wgpu reports errors in the recorded commands at finish and submit.
        ctx.scoped("forward pass", || ctx.queue.submit([encoder.finish()]))?;
        Ok(())
    }

    /// Reports a pending preparation error, checks the view's size, makes
    /// the attachments and the pipelines of this target's format, and hands
    /// out the lightmap composite passes due (to the first view recorded
    /// after them).
    fn ready(
        &mut self,
        index: usize,
        format: wgpu::TextureFormat,
        size: (u32, u32),
        viewport: Option<Viewport>,
    ) -> Result<Vec<CompositePass>, GpuError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let got = viewport.map_or(size, |v| (v.width, v.height));
        // The main view takes any size until RenderSettings name one; an
        // extra view's is its ExtraView's (an empty one fits no target).
        let (want, any) = match self.views[index].camera {
            None => (self.target_size_hint, self.target_size_hint == (0, 0)),
            Some(_) => (self.views[index].view.map_or((0, 0), |v| v.size), false),
        };
        if !any && want != got {
            return Err(GpuError::TargetSize { got, want });
        }
        self.pass
            .ensure_targets(&self.ctx, size, format, viewport.is_some())?;
        // Preparation built every pipeline for the renderer's own format and
        // sample count; a host rendering to another format, or a sample-count
        // change, gets the missing pipelines built here, once.
        let v = &mut self.views[index];
        if v.runs.is_none() {
            v.runs = Some(crate::pass::draw_runs(
                &v.draws,
                &self.objects,
                self.batching,
            ));
        }
        let runs = v.runs.as_ref().expect("computed above");
        // One pipeline per draw call (a run shares its pipeline); a key
        // like the last one's is known to be there.
        let mut last = None;
        for o in runs {
            let key = PipelineKey {
                shader: ShaderKey {
                    lights: v.frame.features,
                    debug: v.frame.debug,
                    ..o.key
                },
                mirrored: o.mirrored,
                samples: self.pass.samples,
                format,
            };
            if last == Some(key) {
                continue;
            }
            if !self.pipelines.contains(&key) {
                self.pipelines.ensure(&self.ctx, key)?;
            }
            last = Some(key);
        }
        Ok(self.lightmaps.take_pending())
    }

    /// Builds view `index`'s draw list for `view` (prepared at `origin`)
    /// and writes its slots. The main view without a camera while extra
    /// views exist draws nothing (no one can record it usefully); with no
    /// view at all it lists every object, unsorted by depth.
    fn rebuild_draws(&mut self, index: usize, view: Option<View>, origin: DVec3) {
        let draws = if view.is_none() && self.views.len() > 1 {
            DrawList::default()
        } else {
            DrawList::build(
                &self.objects,
                &self.bvh,
                view.as_ref(),
                origin,
                self.opaque_order,
            )
        };
        let data = &mut self.views[index];
        data.view = view;
        data.draws = draws;
        data.runs = None;
        let order: Vec<Entity> = data.draws.iter().collect();
        data.slots.write(
            &self.ctx,
            &mut self.uploader,
            &self.objects,
            order.into_iter(),
        );
    }

    /// Builds every method's pipeline of a prepared object for every
    /// view's light features, so switching methods at run time never stalls
    /// on pipeline creation.
    fn ensure_pipelines(&mut self, key: ShaderKey, mirrored: bool) -> Result<(), GpuError> {
        let mut seen = Vec::with_capacity(self.views.len());
        for v in 0..self.views.len() {
            let (lights, debug) = (self.views[v].frame.features, self.views[v].frame.debug);
            if seen.contains(&(lights, debug)) {
                continue;
            }
            seen.push((lights, debug));
            for method in ShadingMethod::ALL {
                self.pipelines.ensure(
                    &self.ctx,
                    PipelineKey {
                        shader: ShaderKey {
                            method,
                            lights,
                            debug,
                            ..key
                        },
                        mirrored,
                        samples: self.pass.samples,
                        format: self.color_format,
                    },
                )?;
            }
        }
        Ok(())
    }
}

/// What [`prepare_gpu`] reads of each drawable object.
pub type ObjectQuery = (
    Entity,
    Ref<'static, Mesh>,
    Ref<'static, PhongMaterial>,
    Ref<'static, GlobalTransform>,
    Option<Ref<'static, Shading>>,
    Option<Ref<'static, Lightmapped>>,
    Has<StaticGeometry>,
);

/// The change-detected preparation system: uploads each view's uniform and
/// light block (the main view's and every extra view's), and each object
/// whose mesh, material or transform changed (all objects once when the
/// camera has gone far enough to move the origin they are relative to),
/// builds pipelines for new permutations, drops despawned objects, and
/// builds each view's frustum-culled draw list (when that view or an object
/// changed).
#[allow(clippy::too_many_arguments)]
pub fn prepare_gpu(
    mut renderer: ResMut<Renderer>,
    view: Res<ActiveView>,
    extras: Option<Res<ExtraViews>>,
    scene: Option<Res<SceneSettings>>,
    render_settings: Option<Res<RenderSettings>>,
    gathered: Res<GatheredLights>,
    extra_lights: Option<Res<ExtraViewLights>>,
    objects: Query<ObjectQuery>,
    lightmaps: Option<Res<Lightmaps>>,
    mut removed_mesh: RemovedComponents<Mesh>,
    mut removed_material: RemovedComponents<PhongMaterial>,
    mut removed_lightmap: RemovedComponents<Lightmapped>,
    mut removed_static: RemovedComponents<StaticGeometry>,
    mut removed_shading: RemovedComponents<Shading>,
) {
    let r = &mut *renderer;
    r.pass.end_frame();
    // Lightmap atlases: uploaded once per applied bake.
    let bake = lightmaps.as_ref().map(|l| &l.output);
    let same_bake = r.lightmaps.sync(&r.ctx, &mut r.uploader, bake);
    let unlit: Vec<Entity> = removed_lightmap
        .read()
        .chain(removed_static.read())
        .collect();
    let settings_changed = render_settings.as_ref().is_some_and(|s| s.is_changed());
    let settings = render_settings.map(|s| *s).unwrap_or_default();
    r.apply_render_settings(&settings);
    let scene = scene.map(|s| *s).unwrap_or_default();
    r.pass.background = background(&scene);
    // This frame's views: the main one first, then the extra views (their
    // data kept by camera; a view gone drops its data).
    let extra_views: &[View] = extras.as_ref().map_or(&[], |e| &e.0);
    r.match_views(extra_views);
    let current: Vec<Option<View>> = std::iter::once(view.0)
        .chain(extra_views.iter().copied().map(Some))
        .collect();
    let rebased = r.rebase(&current);
    let origin = r.origin.unwrap_or(DVec3::ZERO);
    let no_lights = GatheredLights::default();
    for (index, v) in current.iter().enumerate() {
        let lights = view_lights(index, v, &gathered, extra_lights.as_deref(), &no_lights);
        if let Some(v) = v.as_ref() {
            r.write_view_uniform(index, v, &scene, origin);
        }
        r.write_view_lights(index, v.as_ref(), lights, lightmaps.as_deref(), same_bake);
    }
    // The composites follow the layer weights (redrawn at the next
    // recording only when a weight or the bake changed).
    r.lightmaps
        .set_weights(&r.ctx, &mut r.uploader, &gathered.header.layer_weights);
    // Whether the set of objects or their bounds changed: only then are the
    // draw lists and the GPU caches revisited.
    let redo_lists = std::mem::take(&mut r.draws_dirty);
    for e in removed_mesh.read().chain(removed_material.read()) {
        r.objects.remove(e);
    }
    if current.iter().all(Option::is_none) {
        r.refresh_without_view(redo_lists, view.is_changed(), origin);
        return;
    }
    // An idle frame costs each object a few change-tick comparisons: no
    // lookup, no upload. (A removed `Shading` re-evaluates every method.)
    let settings_changed = settings_changed || removed_shading.read().count() > 0;
    let frame = ObjectFrame {
        settings: &settings,
        settings_changed,
        origin,
        rebased,
        same_bake,
        unlit: &unlit,
    };
    r.prepare_objects(&objects, &frame);
    let changes = r.settle_objects();
    // Each view's draw list: when an object's bounds or drawing, or that
    // view, changed (a transform that keeps the bounds changes no list).
    r.rebuild_changed_draws(&current, redo_lists || changes.any(), origin);
}

/// The lights of view `index`: the gathered ones for the main view, an
/// extra view's own (`none` when it has none yet).
fn view_lights<'a>(
    index: usize,
    v: &Option<View>,
    gathered: &'a GatheredLights,
    extra_lights: Option<&'a ExtraViewLights>,
    none: &'a GatheredLights,
) -> &'a GatheredLights {
    match index {
        0 => gathered,
        _ => extra_lights
            .and_then(|l| l.get(v.expect("extra views have one").camera))
            .unwrap_or(none),
    }
}

/// The clear colour of the forward pass: the scene's background, clamped
/// to [0, 1].
fn background(scene: &SceneSettings) -> wgpu::Color {
    wgpu::Color {
        r: scene.background.x.clamp(0.0, 1.0) as f64,
        g: scene.background.y.clamp(0.0, 1.0) as f64,
        b: scene.background.z.clamp(0.0, 1.0) as f64,
        a: 1.0,
    }
}

/// The view uniform of `v` for `scene`'s exposure and tone mapping, with
/// the camera's position relative to `origin` and the view's viewport
/// origin.
fn view_uniform(
    v: &View,
    scene: &SceneSettings,
    viewport_origin: [f32; 2],
    origin: DVec3,
) -> ViewUniform {
    ViewUniform {
        clip_from_relative: v.clip_from_relative.as_mat4().to_cols_array_2d(),
        forward: v.forward.as_vec3().to_array(),
        orthographic: v.projection.is_orthographic() as u32,
        exposure: scene.exposure,
        tone_mapping: match scene.tone_mapping {
            ToneMapping::None => TONE_MAP_NONE,
            ToneMapping::Reinhard => TONE_MAP_REINHARD,
        },
        viewport_origin,
        origin_to_camera: (v.camera_position - origin).as_vec3().to_array(),
        _pad2: 0.0,
    }
}

/// What this frame's object preparation goes by
/// ([`Renderer::prepare_objects`]).
struct ObjectFrame<'a> {
    /// The render settings (the scene-wide shading method).
    settings: &'a RenderSettings,
    /// The settings changed or a `Shading` was removed: every object's
    /// method is evaluated again.
    settings_changed: bool,
    /// What object data is relative to.
    origin: DVec3,
    /// The origin moved this frame: every object is prepared again.
    rebased: bool,
    /// The applied bake is the one the objects were prepared with.
    same_bake: bool,
    /// Objects that lost their lightmap or their static marker this frame.
    unlit: &'a [Entity],
}

/// The steps of [`prepare_gpu`], in the order it takes them.
impl Renderer {
    /// Takes the host's sample count (at least 1) and target size from the
    /// render settings.
    fn apply_render_settings(&mut self, settings: &RenderSettings) {
        if settings.msaa != self.pass.samples {
            self.pass.samples = settings.msaa.max(1);
        }
        self.target_size_hint = (settings.width, settings.height);
    }

    /// Makes the views after the main one this frame's extra views, in
    /// their order: a view kept by camera keeps its data, a new one gets
    /// data with the main view's switches, a view gone drops its data.
    fn match_views(&mut self, extra_views: &[View]) {
        if self.views.len() != 1 + extra_views.len()
            || self.views[1..]
                .iter()
                .zip(extra_views)
                .any(|(d, v)| d.camera != Some(v.camera))
        {
            let mut old: Vec<ViewData> = self.views.drain(1..).collect();
            for v in extra_views {
                let data = match old.iter().position(|d| d.camera == Some(v.camera)) {
                    Some(k) => old.swap_remove(k),
                    None => {
                        let mut d = ViewData::new(
                            &self.ctx,
                            &self.frame_layout,
                            self.capacity,
                            Some(v.camera),
                        );
                        let main = &self.views[0].frame;
                        d.frame.set_culling(main.culling());
                        d.frame.set_light_upload(main.light_upload());
                        d.frame.set_light_layout(main.light_layout());
                        (d.frame.mixed_lights, d.frame.debug) = (main.mixed_lights, main.debug);
                        d
                    }
                };
                self.views.push(data);
            }
        }
    }

    /// Objects are drawn relative to an origin near the (main, else first)
    /// camera, moved only when that camera has gone [`REBASE_DISTANCE`]
    /// from it: a camera move rewrites the view uniforms, not every object.
    /// Returns whether the origin moved.
    fn rebase(&mut self, current: &[Option<View>]) -> bool {
        let mut rebased = false;
        if let Some(v) = current.iter().flatten().next() {
            let far = self
                .origin
                .is_none_or(|o| o.distance(v.camera_position) > REBASE_DISTANCE);
            if far {
                self.origin = Some(v.camera_position);
                rebased = true;
            }
        }
        rebased
    }

    /// Writes view `index`'s view uniform for `v`.
    fn write_view_uniform(&mut self, index: usize, v: &View, scene: &SceneSettings, origin: DVec3) {
        let data = &mut self.views[index];
        let uniform = view_uniform(v, scene, data.viewport_origin, origin);
        data.frame
            .write_view(&self.ctx, &mut self.uploader, uniform);
    }

    /// Writes view `index`'s light block from `lights`, and where each of
    /// the bake's Mixed lights sits in it (the texels name them by their
    /// number in the bake): when the block or the bake changed.
    fn write_view_lights(
        &mut self,
        index: usize,
        v: Option<&View>,
        lights: &GatheredLights,
        lightmaps: Option<&Lightmaps>,
        same_bake: bool,
    ) {
        let data = &mut self.views[index];
        data.frame
            .write_lights(&self.ctx, &mut self.uploader, lights, v);
        if let Some(lm) = lightmaps {
            let made_for = (lights.version, Arc::as_ptr(&lm.output) as usize);
            if !same_bake || data.frame.slots_for != Some(made_for) {
                data.frame
                    .set_mixed_slots(&self.ctx, &mut self.uploader, &mixed_slots(lights, lm));
                data.frame.slots_for = Some(made_for);
            }
        }
    }

    /// With no view at all: the bounds dropped when objects changed, and
    /// the main view's list rebuilt (every object, unsorted by depth) when
    /// they, the active view or the switches did.
    fn refresh_without_view(&mut self, redo_lists: bool, view_changed: bool, origin: DVec3) {
        let changes = self.objects.take_changes();
        if changes.any() {
            self.bvh.invalidate();
        }
        if redo_lists || changes.any() || view_changed {
            // No view: every object, unsorted by depth.
            self.rebuild_draws(0, None, origin);
        }
    }

    /// Brings each object's method up to date, and prepares each object
    /// whose data is stale (building its pipelines); an error is kept for
    /// the next recording.
    fn prepare_objects(&mut self, objects: &Query<ObjectQuery>, f: &ObjectFrame) {
        for (entity, mesh, material, global, shading, lightmapped, is_static) in objects {
            // A method switch changes only which (prebuilt) pipeline draws it.
            if f.settings_changed || shading.as_ref().is_some_and(|s| s.is_changed()) {
                let method = effective_shading(f.settings, shading.as_deref());
                self.set_method(entity, method);
            }
            // A view change alone re-prepares nothing (objects are
            // origin-relative); a rebase re-prepares every object once. A new
            // object is a changed one (its components were added).
            let stale = f.rebased
                || !f.same_bake
                || mesh.is_changed()
                || material.is_changed()
                || global.is_changed()
                || lightmapped.as_ref().is_some_and(|l| l.is_changed())
                || (!f.unlit.is_empty() && f.unlit.contains(&entity));
            if !stale {
                continue;
            }
            let method = effective_shading(f.settings, shading.as_deref());
            // A lightmap only for static objects of the applied bake, drawn
            // with the mesh it was baked for, whose atlas is on the GPU.
            let lightmap = lightmapped.as_deref().filter(|l| {
                is_static
                    && Weak::as_ptr(&l.source) == Arc::as_ptr(&mesh.0)
                    && self.lightmaps.has_atlas(l.atlas)
            });
            let prepared = self.objects.prepare(
                Stores {
                    ctx: &self.ctx,
                    uploader: &mut self.uploader,
                    meshes: &mut self.meshes,
                    textures: &mut self.textures,
                },
                entity,
                &mesh,
                &material,
                &global,
                f.origin,
                method,
                global.is_changed() || f.rebased,
                lightmap,
            );
            if let Some((key, mirrored)) = prepared
                && let Err(e) = self.ensure_pipelines(key, mirrored)
                && self.error.is_none()
            {
                self.error = Some(e);
            }
        }
    }

    /// Draws a prepared object with `method` (every view's draw calls
    /// computed again when that changes its pipeline).
    fn set_method(&mut self, entity: Entity, method: ShadingMethod) {
        if let Some(o) = self.objects.get_mut(entity)
            && o.key.method != method
        {
            o.key.method = method;
            for v in &mut self.views {
                v.runs = None;
            }
        }
    }

    /// Writes the prepared objects' data, forgets GPU copies whose source
    /// data is gone and brings the bounds hierarchy up to date; returns
    /// what changed.
    fn settle_objects(&mut self) -> ObjectChanges {
        self.objects.flush(&self.ctx, &mut self.uploader);
        let changes = self.objects.take_changes();
        if changes.came_or_went() || changes.restyled {
            // Forget GPU copies whose source data is gone.
            self.meshes.sweep();
            self.textures.sweep();
        }
        // The bounds hierarchy: refitted where objects moved, objects that
        // came or went added and dropped in place (built again when many
        // did).
        if changes.came_or_went() || !changes.moved.is_empty() {
            let objects = &self.objects;
            self.bvh.update(
                || objects.iter().map(|(e, o)| (e, o.sphere.0, o.sphere.1)),
                |e| objects.get(e).map(|o| o.sphere),
                &changes,
            );
        }
        changes
    }

    /// Rebuilds each view's draw list when an object's bounds or drawing
    /// changed (`redo_lists`), or that view did.
    fn rebuild_changed_draws(&mut self, current: &[Option<View>], redo_lists: bool, origin: DVec3) {
        for (index, v) in current.iter().enumerate() {
            if redo_lists || self.views[index].view != *v {
                self.rebuild_draws(index, *v, origin);
            }
        }
    }
}

/// The light-block slot of each of the bake's Mixed lights in `lights`
/// ([`NO_SLOT`] for one not in the block).
fn mixed_slots(lights: &GatheredLights, lm: &Lightmaps) -> Vec<u32> {
    let h = &lights.header;
    let start = h.dynamic_count as usize;
    let end = (h.dynamic_count + h.mixed_count) as usize;
    let slot_of: HashMap<Entity, u32> = lights
        .entities
        .get(start..end)
        .unwrap_or(&[])
        .iter()
        .enumerate()
        .map(|(k, &e)| (e, (start + k) as u32))
        .collect();
    lm.mixed_lights
        .iter()
        .map(|e| e.and_then(|e| slot_of.get(&e).copied()).unwrap_or(NO_SLOT))
        .collect()
}
