//! Measuring a frame: the row a recorded frame gets (phase times, bytes
//! and writes uploaded, draws, objects drawn and culled, lights by kind,
//! the light block, the automatic shading choice) and, on sampled frames,
//! its error against the CPU reference.
//!
//! Everything is read from the runner's World and renderer after
//! [`Run::frame`]; the rows go to [`super::report`], which sums them up
//! and writes the JSON and CSV.

use anyhow::Result;
use bevy_ecs::name::Name;
use bevy_ecs::prelude::{Entity, World};
use glam::Vec3;
use phong_engine::components::{Light, LightKind, Mobility, RenderSettings, ShadingMethod};
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};
use serde_json::{Value, json};

use super::run::Run;

impl Run {
    /// Runs and measures recorded frame `f`: its row of the report, without
    /// accuracy.
    pub(super) fn frame_row(&mut self, ctx: &GpuContext, f: usize) -> Result<Value> {
        let before = self.world.resource::<Renderer>().stats().uploads;
        let ([transforms, gather, prepare, record, wait], gpu) = self.frame(ctx)?;
        let after = self.world.resource::<Renderer>().stats().uploads;
        let (draw_calls, drawn, culled) = {
            let r = self.world.resource::<Renderer>();
            let d = r.draws();
            (
                r.stats().draw_calls,
                d.opaque.len() + d.blend.len(),
                d.culled,
            )
        };
        Ok(json!({
            "frame": f,
            "label": self.label,
            "transforms_ms": transforms,
            "gather_ms": gather,
            "prepare_upload_ms": prepare,
            "record_submit_ms": record,
            "queue_wait_ms": wait,
            "gpu_ms": gpu,
            "frame_ms": transforms + gather + prepare + record + wait,
            "upload_bytes": after.bytes - before.bytes,
            "upload_writes": after.writes - before.writes,
            "draw_calls": draw_calls,
            "objects_drawn": drawn,
            "objects_culled": culled,
            "lights": self.lights_by_kind(),
            "light_block": self.light_block(),
            "light_clusters": self.world.resource::<Renderer>().stats().light_clusters.map(|c| json!({
                "used": c.used,
                "mean_list_where_any": c.entries as f64 / c.occupied.max(1) as f64,
                "longest_list": c.live_max,
            })),
            "auto_shading": self.auto_shading(),
            "bake": self.rebaked.take(),
        }))
    }

    /// The frame as it stands against the CPU reference at `size`: the
    /// engine renders it again at that size, then one untimed frame at the
    /// run's size puts its caches back (the next recorded frame is not
    /// charged for the detour).
    pub(super) fn accuracy(&mut self, ctx: &GpuContext, size: (u32, u32)) -> Result<Value> {
        let format = wgpu::TextureFormat::Rgba8UnormSrgb;
        let full = self.target.size;
        let small = OffscreenTarget::new(ctx, size, format);
        let set_size = |world: &mut World, (w, h): (u32, u32)| {
            let mut s = world.resource_mut::<RenderSettings>();
            (s.width, s.height) = (w, h);
        };
        set_size(&mut self.world, size);
        self.schedule.run(&mut self.world);
        self.world
            .resource_mut::<Renderer>()
            .render(&small.view, format, size)?;
        let gpu = small.read_bytes(ctx)?;
        // Against per-fragment Phong (the lighting model: what a cheaper
        // method gives up), and against the reference of the methods the
        // frame used (what the GPU gets wrong).
        let phong = phong_engine::reference::render_reference_with(
            &mut self.world,
            size.0,
            size.1,
            Some(ShadingMethod::Phong),
        )?;
        let same = phong_engine::reference::render_reference(&mut self.world, size.0, size.1)?;
        let lightmap_error = if self.lightmap_error {
            self.lightmap_error(&gpu, size)?
        } else {
            Value::Null
        };
        set_size(&mut self.world, full);
        self.frame(ctx)?;
        let diff = |r: &phong_engine::reference::ReferenceImage| {
            phong_tools::compare::compare_rgba8(size, &r.to_srgb8(), &gpu, Some(&r.mask))
        };
        let (a, b) = (diff(&phong), diff(&same));
        // What the methods themselves give up (both on the CPU, so neither
        // the GPU nor a bake enters).
        let m = phong_tools::compare::compare_rgba8(
            size,
            &phong.to_srgb8(),
            &same.to_srgb8(),
            Some(&phong.mask),
        );
        Ok(json!({
            "size": [size.0, size.1],
            "mean_abs_255": a.mean_abs,
            "max_abs_255": a.max_abs,
            "flip_mean": a.flip_mean,
            "compared_pixels": a.compared,
            "same_method": {
                "mean_abs_255": b.mean_abs,
                "max_abs_255": b.max_abs,
                "flip_mean": b.flip_mean,
                "compared_pixels": b.compared,
            },
            "methods_vs_phong": {
                "mean_abs_255": m.mean_abs,
                "max_abs_255": m.max_abs,
                "flip_mean": m.flip_mean,
            },
            "lightmap_error": lightmap_error,
        }))
    }

    /// Under a bake with visibility forced to 1: the lightmapped frame
    /// against the reference of the same lights per fragment with the
    /// Baked lights' specular removed (a bake keeps no specular), on the
    /// lit interior (`phong_tools::compare::lit_interior_error`), in codes
    /// of 255. What is left is the lightmap's sampling: its texel density.
    fn lightmap_error(&mut self, gpu: &[u8], size: (u32, u32)) -> Result<Value> {
        use phong_engine::components::BakeMode;
        let mut kept = Vec::new();
        for (e, mut l) in self
            .world
            .query::<(Entity, &mut Light)>()
            .iter_mut(&mut self.world)
        {
            if matches!(
                l.mobility,
                Mobility::Static {
                    mode: BakeMode::Baked,
                    ..
                }
            ) {
                kept.push((e, l.specular));
                l.specular = Vec3::ZERO;
            }
        }
        let reference = phong_engine::reference::render_reference(&mut self.world, size.0, size.1);
        for (e, specular) in kept {
            self.world.get_mut::<Light>(e).expect("a light").specular = specular;
        }
        let e = phong_tools::compare::lit_interior_error(gpu, &reference?);
        Ok(e.map_or(
            Value::Null,
            |e| json!({ "mean": e.mean, "p99": e.p99, "max": e.max, "pixels": e.pixels }),
        ))
    }

    /// Under the automatic choice: the objects on each method and the
    /// fraction of the pixels they cover (bounding spheres in the view, an
    /// estimate) shaded with the cheaper one.
    fn auto_shading(&mut self) -> Value {
        use phong_engine::auto_shading::{AutoShaded, AutoShading, ChoiceSummary};
        if self.world.get_resource::<AutoShading>().is_none() {
            return Value::Null;
        }
        let mut objects = Vec::new();
        let mut chosen = Vec::new();
        for (a, name) in self
            .world
            .query::<(&AutoShaded, Option<&Name>)>()
            .iter(&self.world)
        {
            objects.push(json!({
                "name": name.map(|n| n.as_str().to_string()),
                "method": format!("{:?}", a.method),
                "predicted_gouraud_error_codes": a.gouraud_error_codes,
                "pixels": a.pixels,
                "vertices": a.vertices,
            }));
            chosen.push(*a);
        }
        let summary = ChoiceSummary::of(&chosen);
        // A script's `Method` forces one method over the choice (the
        // choice still runs, and is reported, but the frame used that one).
        let forced = self
            .world
            .resource::<RenderSettings>()
            .shading_override
            .map(|m| format!("{m:?}"));
        let work = self
            .world
            .get_resource::<phong_engine::auto_shading::AutoShadingWork>()
            .copied()
            .unwrap_or_default();
        json!({
            "gouraud_objects": summary.gouraud_objects,
            "phong_objects": summary.phong_objects,
            "predicted_again": work.predicted,
            "costed_again": work.costed,
            "cheaper_pixel_fraction": summary.gouraud_share(),
            "forced_method": forced,
            "objects": objects,
        })
    }

    /// What the frame's light block holds and what gathering left out.
    fn light_block(&self) -> Value {
        let Some(g) = self
            .world
            .get_resource::<phong_engine::prelude::GatheredLights>()
        else {
            return Value::Null;
        };
        let h = &g.header;
        json!({
            "in_block": h.count,
            "live": h.dynamic_count,
            "static": h.static_count,
            "mixed": h.mixed_count,
            "culled_by_range": g.culled,
            "cut_by_distance_skip": g.cut,
            "dropped_for_capacity": g.dropped,
        })
    }

    /// Enabled lights by kind and mobility.
    fn lights_by_kind(&mut self) -> Value {
        let mut counts = std::collections::BTreeMap::<String, usize>::new();
        for l in self.world.query::<&Light>().iter(&self.world) {
            if !l.enabled {
                continue;
            }
            let kind = match l.kind {
                LightKind::Directional { .. } => "directional",
                LightKind::Point => "point",
                LightKind::Spot { .. } => "spot",
            };
            let mobility = match l.mobility {
                Mobility::Dynamic => "dynamic",
                Mobility::Static { .. } => "static",
            };
            *counts.entry(format!("{kind}_{mobility}")).or_default() += 1;
        }
        json!(counts)
    }
}
