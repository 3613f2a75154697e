//! The timeline applied: before each frame, the events of that frame (a
//! light moved or switched, objects or lights added, the shading method,
//! the light block's upload, a rebake...), then the camera and the light
//! clock at that frame.
//!
//! Events come from the [`Script`] ([`super::format`]); they change the
//! runner's World ([`Run`]) and its renderer's settings, which the next
//! [`Run::frame`] draws. Lights and objects are found by their scene names
//! (the maps [`Run::new`] built); an unknown name fails with the event's
//! index and the names there are.

use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use bevy_ecs::name::Name;
use bevy_ecs::prelude::Entity;
use glam::{DVec3, Vec3};
use phong_engine::components::{Light, Mobility, RenderSettings, Transform};
use phong_engine::gpu::Renderer;
use phong_engine::lightmap::{LightClock, LightLayers};
use serde_json::json;

use super::format::{Action, Script, Triple};
use super::run::{Run, camera_at};

impl Run {
    /// Applies the events of frame `f` and the camera and clock at `f`.
    pub(super) fn set_frame(&mut self, script: &Script, f: usize, frame_time: f64) -> Result<()> {
        for (k, e) in script
            .events
            .iter()
            .enumerate()
            .filter(|(_, e)| e.frame == f)
        {
            self.apply(k, &e.action)?;
        }
        if let Some(t) = camera_at(&script.camera, f) {
            *self
                .world
                .get_mut::<Transform>(self.camera)
                .expect("camera") = t;
        }
        self.world.resource_mut::<LightClock>().seconds = f as f64 * frame_time;
        Ok(())
    }

    /// Applies event `k`'s action: each family of actions is a step of
    /// its own.
    fn apply(&mut self, k: usize, action: &Action) -> Result<()> {
        match action {
            Action::MoveLight { .. }
            | Action::Enable { .. }
            | Action::Toggle { .. }
            | Action::Colour { .. }
            | Action::Layer { .. } => self.light_event(k, action),
            Action::AddPointLights { .. }
            | Action::ClearAddedLights
            | Action::EnableAddedLights(_) => {
                self.added_lights_event(action);
                Ok(())
            }
            Action::Mesh { .. }
            | Action::AddObjects { .. }
            | Action::ClearAddedObjects
            | Action::Static(_) => self.object_event(k, action),
            Action::Method(_)
            | Action::ClearMethod
            | Action::AutoShading(_)
            | Action::LightUpload(_)
            | Action::LightLayout(_)
            | Action::LightSwitching(_)
            | Action::DistanceSkip(_) => {
                self.setting_event(action);
                Ok(())
            }
            Action::Label(text) => {
                self.label = Some(text.clone());
                Ok(())
            }
            Action::Rebake {
                texels_per_metre,
                force_visible,
            } => self.rebake(k, *texels_per_metre, *force_visible),
        }
    }

    /// A scene light moved, switched or recoloured, or a layer's weight.
    fn light_event(&mut self, k: usize, action: &Action) -> Result<()> {
        match action {
            Action::MoveLight { light, to } => {
                let e = self.light(light, k)?;
                self.world
                    .get_mut::<Transform>(e)
                    .ok_or_else(|| anyhow!("events[{k}]: `{light}` has no transform"))?
                    .translation = to.dvec3();
            }
            Action::Enable { light, on } => {
                let e = self.light(light, k)?;
                self.world.get_mut::<Light>(e).expect("a light").enabled = *on;
            }
            Action::Toggle { light } => {
                let e = self.light(light, k)?;
                let mut l = self.world.get_mut::<Light>(e).expect("a light");
                l.enabled = !l.enabled;
            }
            Action::Colour {
                light,
                diffuse,
                specular,
            } => {
                let e = self.light(light, k)?;
                let mut l = self.world.get_mut::<Light>(e).expect("a light");
                l.diffuse = diffuse.vec3();
                l.specular = specular.vec3();
            }
            Action::Layer { layer, weight } => {
                let mut layers = self.world.resource_mut::<LightLayers>();
                if layer == "base" {
                    layers.base = weight.clone();
                } else {
                    layers.groups.insert(layer.clone(), weight.clone());
                }
            }
            _ => unreachable!("not a light event: {action:?}"),
        }
        Ok(())
    }

    /// Lights the script adds: added, removed, or a fraction switched on.
    fn added_lights_event(&mut self, action: &Action) {
        match action {
            Action::AddPointLights {
                count,
                centre,
                extent,
                range,
                intensity,
                attenuation,
                seed,
                baked,
            } => {
                let mut rng = SplitMix(*seed);
                let i = intensity.unwrap_or(0.6);
                let k = attenuation
                    .as_ref()
                    .map_or(Vec3::new(1.0, 0.0, 0.5), Triple::vec3);
                for _ in 0..*count {
                    let u = DVec3::new(rng.unit(), rng.unit(), rng.unit()) * 2.0 - 1.0;
                    let at = centre.dvec3() + u * extent.dvec3();
                    let mut light = Light::point();
                    light.diffuse = Vec3::splat(i);
                    light.specular = Vec3::splat(i);
                    light.attenuation = phong_engine::components::Attenuation {
                        constant: k.x,
                        linear: k.y,
                        quadratic: k.z,
                    };
                    light.range = range.map(|r| phong_engine::components::LightRange {
                        radius: r,
                        window: phong_engine::components::RangeWindow::Hard,
                    });
                    if *baked {
                        light.mobility = Mobility::Static {
                            mode: phong_engine::components::BakeMode::Baked,
                            layer: phong_engine::components::LightLayer::Base,
                        };
                    }
                    let e = self
                        .world
                        .spawn((light, Transform::from_translation(at)))
                        .id();
                    self.added.push(e);
                }
            }
            Action::ClearAddedLights => {
                for e in self.added.drain(..) {
                    self.world.despawn(e);
                }
            }
            Action::EnableAddedLights(fraction) => {
                for (i, &e) in self.added.iter().enumerate() {
                    let on = ((i + 1) as f64 * fraction).floor() > (i as f64 * fraction).floor();
                    let mut l = self.world.get_mut::<Light>(e).expect("a light");
                    if l.enabled != on {
                        l.enabled = on;
                    }
                }
            }
            _ => unreachable!("not an added-lights event: {action:?}"),
        }
    }

    /// Objects: a new mesh, objects added or removed, made static.
    fn object_event(&mut self, k: usize, action: &Action) -> Result<()> {
        match action {
            Action::Mesh { object, mesh } => {
                let e = self.object(k, object)?;
                self.world
                    .entity_mut(e)
                    .insert(phong_engine::components::Mesh::new(mesh.data()));
            }
            Action::AddObjects {
                count,
                mesh,
                centre,
                spacing,
                materials,
                name,
            } => {
                let shared = phong_engine::components::Mesh::new(mesh.data());
                let side = (*count as f64).sqrt().ceil() as usize;
                let half = (side as f64 - 1.0) * spacing / 2.0;
                let levels = grey_levels(*materials);
                for i in 0..*count {
                    let at = centre.dvec3()
                        + DVec3::new(
                            (i % side) as f64 * spacing - half,
                            0.0,
                            (i / side) as f64 * spacing - half,
                        );
                    let e = self
                        .world
                        .spawn((
                            shared.clone(),
                            levels[i % levels.len()].clone(),
                            Transform::from_translation(at),
                        ))
                        .id();
                    self.added_objects.push(e);
                    if let Some(n) = name {
                        self.name_added_object(k, n, *count, i, e)?;
                    }
                }
            }
            Action::ClearAddedObjects => {
                for e in self.added_objects.drain(..) {
                    self.world.despawn(e);
                }
                self.objects
                    .retain(|_, e| self.world.get_entity(*e).is_ok());
            }
            Action::Static(object) => {
                let e = self.object(k, object)?;
                self.world
                    .entity_mut(e)
                    .insert(phong_engine::components::StaticGeometry);
            }
            _ => unreachable!("not an object event: {action:?}"),
        }
        Ok(())
    }

    /// Names added object `i` of `count` after `name` (`name` alone when
    /// there is one), refusing a name already there.
    fn name_added_object(
        &mut self,
        k: usize,
        name: &str,
        count: usize,
        i: usize,
        e: Entity,
    ) -> Result<()> {
        let n = if count == 1 {
            name.to_string()
        } else {
            format!("{name}_{i}")
        };
        if self.objects.contains_key(&n) {
            bail!("events[{k}]: an object named `{n}` is already there");
        }
        self.world.entity_mut(e).insert(Name::new(n.clone()));
        self.objects.insert(n, e);
        Ok(())
    }

    /// Shading and the renderer's settings: the method, the automatic
    /// choice, the light block's upload, layout and switching, the skip.
    fn setting_event(&mut self, action: &Action) {
        match action {
            Action::Method(m) => {
                self.world.resource_mut::<RenderSettings>().shading_override = Some(*m);
            }
            Action::ClearMethod => {
                self.world.resource_mut::<RenderSettings>().shading_override = None;
            }
            Action::AutoShading(Some(b)) => {
                self.world
                    .insert_resource(phong_engine::auto_shading::AutoShading {
                        max_error_codes: b.max_error_codes,
                        enter: b.enter,
                        vertex_cost: b.vertex_cost,
                    });
            }
            Action::AutoShading(None) => {
                self.world
                    .remove_resource::<phong_engine::auto_shading::AutoShading>();
            }
            Action::LightUpload(u) => {
                self.world
                    .resource_mut::<Renderer>()
                    .update_settings(|s| s.light_upload = *u);
            }
            Action::LightLayout(l) => {
                self.world
                    .resource_mut::<Renderer>()
                    .update_settings(|s| s.light_layout = *l);
            }
            Action::LightSwitching(sw) => {
                self.world.insert_resource(*sw);
            }
            Action::DistanceSkip(Some(threshold)) => {
                self.world
                    .insert_resource(phong_engine::gather::LightCutoff {
                        threshold: *threshold,
                    });
            }
            Action::DistanceSkip(None) => {
                self.world
                    .remove_resource::<phong_engine::gather::LightCutoff>();
            }
            _ => unreachable!("not a setting event: {action:?}"),
        }
    }

    /// Bakes the static lights again at `texels_per_metre`, timed, keeping
    /// the report for this frame's row; with `force_visible`, bakes again
    /// with every shadow ray reaching (see [`Action::Rebake`]).
    fn rebake(&mut self, k: usize, texels_per_metre: f64, force_visible: bool) -> Result<()> {
        let settings = phong_engine::lightmap::BakeSettings {
            texels_per_metre,
            ..self.bake.clone()
        };
        // Lights or objects this frame's events added have no
        // GlobalTransform yet: place them before the bake reads
        // them (the schedule runs after the events).
        use bevy_ecs::system::RunSystemOnce;
        self.world
            .run_system_once(phong_engine::transform::propagate_transforms)
            .map_err(|e| anyhow!("events[{k}]: propagating transforms: {e}"))?;
        let start = Instant::now();
        let report = phong_engine::bake::world::bake_world_now(&mut self.world, &settings)
            .with_context(|| format!("events[{k}]: baking"))?;
        let seconds = start.elapsed().as_secs_f64();
        let lm = self.world.resource::<phong_engine::lightmap::Lightmaps>();
        let memory: u64 = lm.memory_per_layer().iter().map(|(_, b)| b).sum();
        let atlases: Vec<[u32; 2]> = lm.output.atlases.iter().map(|a| a.size).collect();
        self.rebaked = Some(json!({
            "texels_per_metre": texels_per_metre,
            "seconds": seconds,
            "memory_bytes": memory,
            "atlases": atlases,
            "texels": report.stats.texels,
            "shadow_rays": report.stats.shadow_rays,
            "force_visible": force_visible,
        }));
        if force_visible {
            let visible = phong_engine::lightmap::BakeSettings {
                force_visible: true,
                ..settings
            };
            phong_engine::bake::world::bake_world_now(&mut self.world, &visible)
                .with_context(|| format!("events[{k}]: baking"))?;
        }
        self.lightmap_error = force_visible;
        Ok(())
    }

    /// The scene light `name` that event `k` names.
    fn light(&self, name: &str, k: usize) -> Result<Entity> {
        self.lights.get(name).copied().ok_or_else(|| {
            let mut known: Vec<&str> = self.lights.keys().map(String::as_str).collect();
            known.sort_unstable();
            anyhow!("events[{k}]: no light named `{name}` in the scene (its lights: {known:?})")
        })
    }

    /// The scene object `name` that event `k` names.
    fn object(&self, k: usize, name: &str) -> Result<Entity> {
        self.objects.get(name).copied().ok_or_else(|| {
            let mut known: Vec<&str> = self.objects.keys().map(String::as_str).collect();
            known.sort_unstable();
            anyhow!("events[{k}]: no object named `{name}` in the scene (its objects: {known:?})")
        })
    }
}

/// `materials` grey levels, darkest first (the materials of `AddObjects`).
fn grey_levels(materials: usize) -> Vec<phong_engine::components::PhongMaterial> {
    (0..materials)
        .map(|m| phong_engine::components::PhongMaterial {
            diffuse: Vec3::splat(0.2 + 0.6 * m as f32 / materials as f32),
            specular: Vec3::splat(0.3),
            shininess: 24.0,
            ..Default::default()
        })
        .collect()
}

/// SplitMix64: deterministic positions from a seed.
struct SplitMix(u64);

impl SplitMix {
    /// In [0, 1).
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}
