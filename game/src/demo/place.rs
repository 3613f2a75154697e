//! Patrols and fittings, and placing what moves each frame: the camera and
//! rear view at the player's eye, the flashlight at the hip, the patrol
//! lights along their paths, the fittings' emission by their layer's
//! weight, and the light clock.
//!
//! Data comes from the level file's patrols and fittings (found in the
//! World once, at setup), the player and the demo's clock; it goes into the
//! World's `Transform`s, `PhongMaterial::emission` and `LightClock`,
//! written only where a value changed.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use bevy_ecs::change_detection::DetectChangesMut;
use bevy_ecs::name::Name;
use bevy_ecs::prelude::{Entity, World};
use glam::{DQuat, DVec3, Vec3};
use phong_engine::components::{PhongMaterial, Transform};
use phong_engine::lightmap::{LightClock, LightLayers};

use super::setup::named;
use super::{Demo, DemoLevel};

/// A patrol light's back-and-forth path.
#[derive(Clone, Copy, Debug)]
pub(super) struct Patrol {
    entity: Entity,
    from: DVec3,
    to: DVec3,
    /// Seconds for one way.
    seconds: f64,
}

/// A fitting's primitive with its emission as loaded.
#[derive(Clone, Copy, Debug)]
pub(super) struct FittingPart {
    entity: Entity,
    emission: Vec3,
    layer: usize,
}

/// The patrol lights of `level`, each found by name in the World, from
/// where the scene puts it to its path's far end.
pub(super) fn patrols(world: &mut World, level: &DemoLevel, scene: &Path) -> Result<Vec<Patrol>> {
    let mut patrols = Vec::new();
    for path in &level.patrols {
        let e = named(world, &path.light).with_context(|| {
            format!(
                "{}: patrols: no light named {:?} in {}",
                DemoLevel::path(scene).display(),
                path.light,
                scene.display()
            )
        })?;
        let to = DVec3::from_array(path.to);
        let from = world.get::<Transform>(e).map_or(to, |t| t.translation);
        patrols.push(Patrol {
            entity: e,
            from,
            to,
            seconds: path.seconds,
        });
    }
    Ok(patrols)
}

/// The primitives of every fitting's mesh (glTF primitives are named
/// `<mesh>/primitive <k>`), each with its loaded emission.
pub(super) fn fitting_parts(
    world: &mut World,
    level: &DemoLevel,
    scene: &Path,
) -> Result<Vec<FittingPart>> {
    let mut out = Vec::new();
    let mut q = world.query::<(Entity, &Name, &PhongMaterial)>();
    for (layer, f) in level.fittings.iter().enumerate() {
        let prefix = format!("{}/primitive ", f.mesh);
        let before = out.len();
        for (e, n, m) in q.iter(world) {
            if n.as_str().starts_with(&prefix) {
                out.push(FittingPart {
                    entity: e,
                    emission: m.emission,
                    layer,
                });
            }
        }
        if out.len() == before {
            return Err(anyhow!(
                "{}: fittings: no mesh named {:?} in {}",
                DemoLevel::path(scene).display(),
                f.mesh,
                scene.display()
            ));
        }
    }
    Ok(out)
}

impl Demo {
    /// The camera, flashlight and patrol lights placed for the current
    /// player and time.
    pub(super) fn place(&mut self) {
        // Written only where a value changed: a still player and a paused
        // clock leave the engine's change detection nothing to do.
        let eye = self.player.eye(&self.body);
        if let Some(mut t) = self.world.get_mut::<Transform>(self.camera) {
            t.set_if_neq(eye);
        }
        if let Some(rear) = self.rear
            && let Some(mut t) = self.world.get_mut::<Transform>(rear)
        {
            // Where the player stands, looking back.
            t.set_if_neq(Transform {
                rotation: eye.rotation * DQuat::from_rotation_y(std::f64::consts::PI),
                ..eye
            });
        }
        if let Some(f) = self.flashlight
            && let Some(mut t) = self.world.get_mut::<Transform>(f)
        {
            // Held at the right hip, pointing where the player looks.
            let right = eye.rotation * DVec3::X;
            let held = Transform {
                translation: eye.translation + right * 0.2 - DVec3::Y * 0.25,
                rotation: eye.rotation,
                scale: t.scale,
            };
            t.set_if_neq(held);
        }
        for p in &self.patrols {
            let phase = (self.seconds / p.seconds).rem_euclid(2.0);
            let s = if phase < 1.0 { phase } else { 2.0 - phase };
            if let Some(mut t) = self.world.get_mut::<Transform>(p.entity) {
                let at = Transform {
                    translation: p.from.lerp(p.to, s),
                    ..*t
                };
                t.set_if_neq(at);
            }
        }
        let weights: Vec<f32> = {
            let layers = self.world.resource::<LightLayers>();
            self.level
                .fittings
                .iter()
                .map(|f| {
                    layers
                        .groups
                        .get(&f.layer)
                        .map_or(1.0, |w| w.at(self.seconds))
                })
                .collect()
        };
        for part in &self.fittings {
            if let Some(mut m) = self.world.get_mut::<PhongMaterial>(part.entity) {
                let emission = part.emission * weights[part.layer];
                if m.emission != emission {
                    m.emission = emission;
                }
            }
        }
        match self.world.get_resource_mut::<LightClock>() {
            Some(mut c) => {
                c.set_if_neq(LightClock {
                    seconds: self.seconds,
                });
            }
            None => {
                self.world.insert_resource(LightClock {
                    seconds: self.seconds,
                });
            }
        }
    }
}
