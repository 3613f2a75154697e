//! The forward renderer (a resource) and its change-detected preparation
//! system: one small manager per kind of GPU data (meshes, textures,
//! objects, lightmaps, the frame's view and lights), the pipelines, and the
//! forward pass that records into a host's command encoder.
//!
//! Data comes from the World through [`prepare_gpu`] (components, the
//! active view, gathered lights, lightmaps); it goes to the host's encoder
//! and target view through [`Renderer::record`] (the host submits), or
//! [`Renderer::render`], which records into an encoder of its own and
//! submits it.

use std::collections::HashMap;
use std::sync::{Arc, Weak};

use bevy_ecs::prelude::*;
use glam::DVec3;

use phong_core::components::{
    GlobalTransform, Mesh, PhongMaterial, RenderSettings, SceneSettings, Shading, ShadingMethod,
    StaticGeometry, ToneMapping, effective_shading,
};
use phong_core::gather::{ActiveView, GatheredLights, capacity_for_binding_size};
use phong_core::gpu_data::{TONE_MAP_NONE, TONE_MAP_REINHARD, ViewUniform};
use phong_core::lightmap::{Lightmapped, Lightmaps};

use crate::clusters::ClusterStats;
use crate::context::{GpuContext, GpuError};
use crate::lightmaps::{CompositePass, Lightmaps as GpuLightmaps, NO_SLOT};
use crate::lights::{FrameUniforms, LightCulling, MixedLights};
use crate::meshes::Meshes;
use crate::objects::{Objects, Stores};
use crate::pass::{DrawList, ForwardPass, OpaqueOrder, PassInputs};
use crate::pipelines::{Layouts, PipelineKey, Pipelines};
use crate::shader::{DebugView, ShaderKey, ShaderSources};
use crate::textures::Textures;
use crate::upload::{UploadStats, Uploader};

/// How far the camera may go from the origin object data is relative to
/// before the origin moves to it (every object then written once): at 256 m
/// an f32 position is still good to 31 µm.
pub const REBASE_DISTANCE: f64 = 256.0;

/// The forward renderer (a resource): GPU copies of everything the scene
/// uses, the pipelines its materials reach, and the draw list.
#[derive(Resource)]
pub struct Renderer {
    ctx: GpuContext,
    color_format: wgpu::TextureFormat,
    capacity: u32,
    frame: FrameUniforms,
    meshes: Meshes,
    textures: Textures,
    objects: Objects,
    lightmaps: GpuLightmaps,
    pipelines: Pipelines,
    pass: ForwardPass,
    target_size_hint: (u32, u32),
    /// This frame's draw list.
    pub draws: DrawList,
    opaque_order: OpaqueOrder,
    /// What object data is relative to (the camera's position when it was
    /// last rebased); none before the first view.
    origin: Option<DVec3>,
    /// Instanced draws for runs of alike objects.
    batching: bool,
    /// The draw list in drawing order and its draw calls (runs of it),
    /// computed at the first recording after the list or an object's
    /// pipeline changed.
    runs: Option<(Vec<Entity>, Vec<std::ops::Range<usize>>)>,
    /// The [`GatheredLights::version`] the Mixed lights' slot table was
    /// made for.
    mixed_slots_version: Option<u64>,
    /// The draw list must be rebuilt at the next preparation.
    draws_dirty: bool,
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
                frame: FrameUniforms::new(c, &layouts.frame, capacity),
                meshes: Meshes::default(),
                textures: Textures::new(&c.device),
                objects: Objects::new(&ctx.device, layouts.object),
                lightmaps: GpuLightmaps::new(c, layouts.lightmap),
                pipelines: Pipelines::new(
                    layouts.pipeline,
                    capacity,
                    crate::driver::needs_inlining_guard(&c.adapter_info),
                ),
                pass: ForwardPass::new(),
                target_size_hint: (0, 0),
                draws: DrawList::default(),
                opaque_order: OpaqueOrder::default(),
                origin: None,
                batching: true,
                runs: None,
                mixed_slots_version: None,
                draws_dirty: false,
                uploader: Uploader::default(),
                error: None,
                ctx: c.clone(),
            }
        })
    }

    /// The light capacity of this device's UBO.
    pub fn light_capacity(&self) -> u32 {
        self.capacity
    }

    /// Bind groups of the prepared objects: one per distinct texture set
    /// (maps and samplers), shared by every object that uses it; object
    /// data lives in one shared buffer.
    pub fn object_bind_groups(&self) -> usize {
        self.objects.bind_groups()
    }

    /// The colour format pipelines are prepared for.
    pub fn color_format(&self) -> wgpu::TextureFormat {
        self.color_format
    }

    /// Whether shaders are composed with the uniform-inlining guard.
    pub fn inlining_guard(&self) -> bool {
        self.pipelines.inlining_guard()
    }

    /// Turns the uniform-inlining guard on or off (by default it is on
    /// exactly for the drivers [`crate::driver::needs_inlining_guard`]
    /// names). Shaders and pipelines built with the other setting are
    /// dropped and built again on demand. For measuring the guard; a host
    /// needs no call.
    pub fn set_inlining_guard(&mut self, on: bool) {
        self.pipelines.set_inlining_guard(on);
    }

    /// The draw calls the current draw list records: one per run of alike
    /// objects with batching on, one per object without.
    pub fn draw_calls(&self) -> usize {
        match &self.runs {
            Some((_, runs)) => runs.len(),
            None => crate::pass::draw_runs(&self.draws, &self.objects, self.batching).len(),
        }
    }

    /// Whether objects that share pipeline, mesh, maps and material (runs
    /// of the draw list) are drawn as one instanced draw (the default) or
    /// one draw each (to measure batching, or to compare against it).
    pub fn set_batching(&mut self, on: bool) {
        if on != self.batching {
            self.batching = on;
            self.runs = None;
        }
    }

    /// Sets the order of the opaque draws (by default grouped by pipeline
    /// and front to back; [`OpaqueOrder::Entity`] exists to measure that
    /// sort). Takes effect at the next preparation. A host needs no call.
    pub fn set_opaque_order(&mut self, order: OpaqueOrder) {
        if order != self.opaque_order {
            self.opaque_order = order;
            self.draws_dirty = true;
        }
    }

    /// When to cull lights per screen cluster: [`LightCulling::Auto`] (the
    /// default: where it pays), `Always` or `Off` (every fragment loops over
    /// every light, skipping by range in the loop). For tests and
    /// measurements; a host needs no call.
    pub fn set_light_culling(&mut self, culling: LightCulling) {
        self.frame.culling = culling;
    }

    /// Hot reload: rebuilds every shader permutation in use from `sources`
    /// (e.g. [`ShaderSources::from_dir`] on the engine's `shaders/` folder
    /// after an edit). If any permutation fails to compose or compile, the
    /// error comes back naming it with the compiler's message, and the
    /// current shaders and pipelines stay in use; otherwise every pipeline
    /// is rebuilt from the new shaders before this returns. Returns the
    /// number of permutations rebuilt. Permutations first used later are
    /// built from the new sources too.
    pub fn reload_shaders(&mut self, sources: ShaderSources) -> Result<usize, GpuError> {
        self.pipelines.reload(&self.ctx, sources)
    }

    /// What the forward pass writes: the lit frame ([`DebugView::Off`], the
    /// default) or a debug view (baked light only, normals, lightmap UV
    /// charts, light ranges). Takes effect at the next frame; a view's
    /// pipelines are built the first time it is used.
    pub fn set_debug_view(&mut self, view: DebugView) {
        self.frame.debug = view;
    }

    /// The debug view in use.
    pub fn debug_view(&self) -> DebugView {
        self.frame.debug
    }

    /// How lightmapped fragments find their Mixed lights: the four at most
    /// each texel names ([`MixedLights::PerTexel`], the default) or a loop
    /// over them ([`MixedLights::Loop`]). Both evaluate the same lights;
    /// for measuring them. A host needs no call.
    pub fn set_mixed_lights(&mut self, mode: MixedLights) {
        self.frame.mixed_lights = mode;
    }

    /// What this frame's light clusters hold (`None` when no light is
    /// culled per cluster: no ranged live or Mixed light, or culling off).
    pub fn light_cluster_stats(&self) -> Option<ClusterStats> {
        self.frame.cluster_stats
    }

    /// Upload totals (every GPU write of the engine goes through them).
    pub fn upload_stats(&self) -> UploadStats {
        self.uploader.stats()
    }

    /// Number of pipelines built so far (one per reachable permutation).
    pub fn pipeline_count(&self) -> usize {
        self.pipelines.count()
    }

    /// Lightmap composite passes recorded so far: one per atlas each time
    /// a layer weight or the applied bake changed (an idle frame adds
    /// none).
    pub fn lightmap_composites(&self) -> u64 {
        self.lightmaps.composite_passes()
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

    /// Records the prepared frame into the host's `encoder`, drawing into
    /// `target` (a view of a texture of `size` pixels and format `format`,
    /// owned by the host). The host finishes and submits the encoder, and
    /// may record its own passes before or after this one (a HUD, a post
    /// effect).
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
        let composites = self.ready(format, size)?;
        self.encode(encoder, target, format, &composites);
        Ok(())
    }

    /// Records the forward pass ([`Self::ready`] ran for this target).
    fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        composites: &[CompositePass],
    ) {
        self.lightmaps.record_composites(encoder, composites);
        self.pass.record(
            encoder,
            target,
            format,
            PassInputs {
                frame: &self.frame,
                objects: &self.objects,
                meshes: &self.meshes,
                pipelines: &self.pipelines,
                lightmaps: &self.lightmaps,
                runs: self.runs.as_ref().map_or((&[], &[]), |(o, r)| (o, r)),
            },
        );
    }

    /// Renders the prepared frame into `target` with an encoder of its own
    /// and submits it: [`Self::record`] for hosts that have nothing else to
    /// put in the frame. wgpu's errors from recording and submission come
    /// back typed too.
    pub fn render(
        &mut self,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        size: (u32, u32),
    ) -> Result<(), GpuError> {
        let composites = self.ready(format, size)?;
        let ctx = &self.ctx;
        ctx.scoped("forward pass", || {
            let mut encoder = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("forward"),
                });
            self.encode(&mut encoder, target, format, &composites);
            ctx.queue.submit([encoder.finish()]);
        })
    }

    /// Reports a pending preparation error, checks the target's size,
    /// makes the attachments and the pipelines of this target's format, and
    /// hands out the lightmap composite passes due.
    fn ready(
        &mut self,
        format: wgpu::TextureFormat,
        size: (u32, u32),
    ) -> Result<Vec<CompositePass>, GpuError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let want = self.target_size_hint;
        if want != (0, 0) && want != size {
            return Err(GpuError::TargetSize { got: size, want });
        }
        self.pass.ensure_targets(&self.ctx, size, format)?;
        // Preparation built every pipeline for the renderer's own format and
        // sample count; a host rendering to another format, or a sample-count
        // change, gets the missing pipelines built here, once.
        if self.runs.is_none() {
            let order: Vec<Entity> = self.draws.iter().collect();
            let runs = crate::pass::draw_runs(&self.draws, &self.objects, self.batching);
            self.runs = Some((order, runs));
        }
        let (order, runs) = self.runs.as_ref().expect("computed above");
        // One pipeline per draw call (a run shares its pipeline).
        for run in runs {
            let o = &self.objects.map[&order[run.start]];
            let key = PipelineKey {
                shader: ShaderKey {
                    lights: self.frame.features,
                    debug: self.frame.debug,
                    ..o.key
                },
                mirrored: o.mirrored,
                samples: self.pass.samples,
                format,
            };
            if !self.pipelines.contains(&key) {
                self.pipelines.ensure(&self.ctx, key)?;
            }
        }
        Ok(self.lightmaps.take_pending())
    }

    /// Builds every method's pipeline of a prepared object, so switching
    /// methods at run time never stalls on pipeline creation.
    fn ensure_pipelines(&mut self, key: ShaderKey, mirrored: bool) -> Result<(), GpuError> {
        for method in ShadingMethod::ALL {
            self.pipelines.ensure(
                &self.ctx,
                PipelineKey {
                    shader: ShaderKey {
                        method,
                        lights: self.frame.features,
                        debug: self.frame.debug,
                        ..key
                    },
                    mirrored,
                    samples: self.pass.samples,
                    format: self.color_format,
                },
            )?;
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

/// The change-detected preparation system: uploads the view uniform, the
/// light block, and each object whose mesh, material or transform changed
/// (all objects once when the camera has gone far enough to move the
/// origin they are relative to), builds pipelines for new permutations,
/// drops despawned objects, and builds the frustum-culled draw list (when
/// the view or an object changed).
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
    mut removed_shading: RemovedComponents<Shading>,
) {
    let r = &mut *renderer;
    // Lightmap atlases: uploaded once per applied bake.
    let bake = lightmaps.as_ref().map(|l| &l.output);
    let same_bake = r.lightmaps.sync(&r.ctx, &mut r.uploader, bake);
    let unlit: Vec<Entity> = removed_lightmap
        .read()
        .chain(removed_static.read())
        .collect();
    let settings_changed = render_settings.as_ref().is_some_and(|s| s.is_changed());
    let settings = render_settings.map(|s| *s).unwrap_or_default();
    if settings.msaa != r.pass.samples {
        r.pass.samples = settings.msaa.max(1);
    }
    r.target_size_hint = (settings.width, settings.height);
    let scene = scene.map(|s| *s).unwrap_or_default();
    r.pass.background = wgpu::Color {
        r: scene.background.x.clamp(0.0, 1.0) as f64,
        g: scene.background.y.clamp(0.0, 1.0) as f64,
        b: scene.background.z.clamp(0.0, 1.0) as f64,
        a: 1.0,
    };
    // Objects are drawn relative to an origin near the camera, moved only
    // when the camera has gone [`REBASE_DISTANCE`] from it: a camera move
    // rewrites the view uniform, not every object.
    let mut rebased = false;
    if let Some(v) = view.0.as_ref() {
        let far = r
            .origin
            .is_none_or(|o| o.distance(v.camera_position) > REBASE_DISTANCE);
        if far {
            r.origin = Some(v.camera_position);
            rebased = true;
        }
    }
    let origin = r.origin.unwrap_or(DVec3::ZERO);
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
            origin_to_camera: (v.camera_position - origin).as_vec3().to_array(),
            _pad2: 0.0,
        };
        r.frame.write_view(&r.ctx, &mut r.uploader, uniform);
    }
    r.frame
        .write_lights(&r.ctx, &mut r.uploader, &gathered, view.0.as_ref());
    // Where each of the bake's Mixed lights sits in the light block (the
    // texels name them by their number in the bake): when the block or the
    // bake changed.
    if let Some(lm) = lightmaps.as_ref()
        && (!same_bake || r.mixed_slots_version != Some(gathered.version))
    {
        let h = &gathered.header;
        let start = h.dynamic_count as usize;
        let end = (h.dynamic_count + h.mixed_count) as usize;
        let slot_of: HashMap<Entity, u32> = gathered
            .entities
            .get(start..end)
            .unwrap_or(&[])
            .iter()
            .enumerate()
            .map(|(k, &e)| (e, (start + k) as u32))
            .collect();
        let slots: Vec<u32> = lm
            .mixed_lights
            .iter()
            .map(|e| e.and_then(|e| slot_of.get(&e).copied()).unwrap_or(NO_SLOT))
            .collect();
        r.lightmaps.set_mixed_slots(&r.ctx, &mut r.uploader, &slots);
        r.mixed_slots_version = Some(gathered.version);
    }
    // The composites follow the layer weights (redrawn at the next
    // recording only when a weight or the bake changed).
    r.lightmaps
        .set_weights(&r.ctx, &mut r.uploader, &gathered.header.layer_weights);
    // Whether the set of objects, their bounds or the view changed: only
    // then are the draw list and the GPU caches revisited.
    let mut changed = view.is_changed() || std::mem::take(&mut r.draws_dirty);
    for e in removed_mesh.read().chain(removed_material.read()) {
        changed |= r.objects.remove(e);
    }
    let Some(v) = view.0.as_ref() else {
        if changed {
            r.draws = DrawList::build(&r.objects, None, origin, r.opaque_order);
            r.runs = None;
            let order: Vec<Entity> = r.draws.iter().collect();
            r.objects
                .write_draws(&r.ctx, &mut r.uploader, order.into_iter());
        }
        return;
    };
    // An idle frame costs each object a few change-tick comparisons: no
    // lookup, no upload. (A removed `Shading` re-evaluates every method.)
    let settings_changed = settings_changed || removed_shading.read().count() > 0;
    for (entity, mesh, material, global, shading, lightmapped, is_static) in &objects {
        // A method switch changes only which (prebuilt) pipeline draws it.
        if settings_changed || shading.as_ref().is_some_and(|s| s.is_changed()) {
            let method = effective_shading(&settings, shading.as_deref());
            if let Some(o) = r.objects.map.get_mut(&entity)
                && o.key.method != method
            {
                o.key.method = method;
                r.runs = None;
            }
        }
        // A view change alone re-prepares nothing (objects are
        // origin-relative); a rebase re-prepares every object once. A new
        // object is a changed one (its components were added).
        let stale = rebased
            || !same_bake
            || mesh.is_changed()
            || material.is_changed()
            || global.is_changed()
            || lightmapped.as_ref().is_some_and(|l| l.is_changed())
            || (!unlit.is_empty() && unlit.contains(&entity));
        if !stale {
            continue;
        }
        let method = effective_shading(&settings, shading.as_deref());
        changed = true;
        // A lightmap only for static objects of the applied bake, drawn
        // with the mesh it was baked for, whose atlas is on the GPU.
        let lightmap = lightmapped.as_deref().filter(|l| {
            is_static
                && Weak::as_ptr(&l.source) == Arc::as_ptr(&mesh.0)
                && r.lightmaps.has_atlas(l.atlas)
        });
        let prepared = r.objects.prepare(
            Stores {
                ctx: &r.ctx,
                uploader: &mut r.uploader,
                meshes: &mut r.meshes,
                textures: &mut r.textures,
            },
            entity,
            &mesh,
            &material,
            &global,
            origin,
            method,
            global.is_changed(),
            lightmap,
        );
        if let Some((key, mirrored)) = prepared
            && let Err(e) = r.ensure_pipelines(key, mirrored)
            && r.error.is_none()
        {
            r.error = Some(e);
        }
    }
    r.objects.flush(&r.ctx, &mut r.uploader);
    if !changed {
        return;
    }
    // Forget GPU copies whose source data is gone.
    r.meshes.sweep();
    r.textures.sweep();
    r.draws = DrawList::build(&r.objects, Some(v), origin, r.opaque_order);
    r.runs = None;
    let order: Vec<Entity> = r.draws.iter().collect();
    r.objects
        .write_draws(&r.ctx, &mut r.uploader, order.into_iter());
}
