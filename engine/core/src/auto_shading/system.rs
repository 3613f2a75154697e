//! The bevy system [`choose_shading`]: per frame, decides which objects to
//! predict again, weighs each one's error and cost, and records the choice.
//!
//! Data comes from the ECS (meshes, materials, transforms, lights, the
//! [`AutoShading`] settings and budgets, the [`ActiveView`]); shapes from
//! [`super::shape`], errors from [`super::prediction`]; the choice goes to
//! each entity as [`Shading`] + [`AutoShaded`], and the work done to the
//! [`AutoShadingWork`] resource.

use std::collections::HashMap;
use std::sync::{Arc, Weak};

use bevy_ecs::prelude::*;
use glam::DVec3;

use super::shape::world_shape;
use super::{AutoShaded, AutoShading, AutoShadingBudget, MeshShape, gouraud_error_codes};
use crate::components::{
    GlobalTransform, Light, Mesh, MeshData, PhongMaterial, Projection, Shading, ShadingMethod,
};
use crate::gather::ActiveView;

/// Shapes of stretched objects as placed, without their translation, per
/// entity: (mesh, linear part's bits, shape).
type StretchedShapes = bevy_ecs::entity::EntityHashMap<(usize, [u64; 9], MeshShape)>;

/// Pixels the sphere `(centre, radius)` covers in `view` (the whole target
/// at most).
fn pixels(view: &crate::view::View, centre: DVec3, radius: f64) -> f64 {
    let (w, h) = (view.size.0 as f64, view.size.1 as f64);
    let relative = centre - view.camera_position;
    let depth = relative.dot(view.forward);
    let screen = w * h;
    let r_px = match view.projection.projection {
        Projection::Perspective { fov_y, .. } => {
            if depth < -radius {
                return 0.0; // wholly behind the camera
            }
            if depth <= radius {
                return screen;
            }
            radius * (h / 2.0) / (depth * (fov_y / 2.0).tan())
        }
        Projection::Orthographic { height, .. } => radius * h / height,
    };
    (std::f64::consts::PI * r_px * r_px).min(screen)
}

/// What the last run of [`choose_shading`] did (a resource it keeps; the
/// benchmarks report it).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AutoShadingWork {
    /// Objects whose Gouraud error was predicted again (a light, the
    /// scene's ambient light or the budget changed, or the object's mesh,
    /// material or transform).
    pub predicted: usize,
    /// Objects whose cost was weighed again against their pixels without
    /// predicting the error again (only the view changed).
    pub costed: usize,
}

/// Chooses each object's method (see the module docs). Predicts every
/// object's error again when a light, the scene's ambient light or the
/// budget changed, and only the objects whose mesh, material or transform
/// changed otherwise; when only the view changed, weighs each object's
/// cost against its pixels again with the error it has.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
pub fn choose_shading(
    mut commands: Commands,
    work: Option<ResMut<AutoShadingWork>>,
    auto: Option<Res<AutoShading>>,
    view: Option<Res<ActiveView>>,
    scene: Option<Res<crate::components::SceneSettings>>,
    lights: Query<(Ref<Light>, Ref<GlobalTransform>)>,
    mut removed_lights: RemovedComponents<Light>,
    objects: Query<(
        Entity,
        Ref<Mesh>,
        Ref<PhongMaterial>,
        Ref<GlobalTransform>,
        Option<&Shading>,
        Option<&AutoShaded>,
        Option<Ref<AutoShadingBudget>>,
    )>,
    marked: Query<(Entity, Has<AutoShadingBudget>), With<AutoShaded>>,
    budgets: Query<(), With<AutoShadingBudget>>,
    mut removed_budgets: RemovedComponents<AutoShadingBudget>,
    mut shapes: Local<HashMap<usize, (Weak<MeshData>, MeshShape)>>,
    mut stretched: Local<StretchedShapes>,
    mut last_ambient: Local<Option<u64>>,
    mut last_auto: Local<Option<AutoShading>>,
    mut skipped: Local<bool>,
) {
    // Objects whose budget went away: theirs is the scene-wide choice now,
    // or none (handed back below).
    let removed_budget = removed_budgets.read().count() > 0;
    if auto.is_none() {
        hand_back_unbudgeted(&mut commands, &marked);
        if budgets.is_empty() {
            *skipped = true;
            return idle(work);
        }
    }
    // The scene-wide settings (the defaults where only budgets exist):
    // their appearing or going away is a change like an edit.
    let scene_wide = auto.as_ref().map(|a| **a);
    let appeared_or_went = std::mem::replace(&mut *last_auto, scene_wide) != scene_wide;
    let settings_changed = appeared_or_went || auto.as_ref().is_some_and(|a| a.is_changed());
    let defaults = scene_wide.unwrap_or_default();
    // Read, so that one removal counts once.
    let removed = removed_lights.read().count() > 0;
    let all_lights = enabled_lights(&lights);
    let ambient = ambient_of(scene.as_deref(), &all_lights);
    let ambient_changed = last_ambient.replace(ambient.to_bits()) != Some(ambient.to_bits());
    let lighting_changed = settings_changed
        || ambient_changed
        || removed
        || lights.iter().any(|(l, g)| l.is_changed() || g.is_changed());
    let view_changed = view.as_ref().is_some_and(|v| v.is_changed());
    let Some(view) = view.as_ref().and_then(|v| v.0.as_ref()) else {
        // No view to cost against: whatever changed meanwhile is predicted
        // when one comes back.
        *skipped = true;
        return idle(work);
    };
    // After a frame skipped (no view, or the choice off), every object is
    // predicted again: the changes of that frame are not seen now.
    let lighting_changed = lighting_changed || std::mem::take(&mut *skipped);
    shapes.retain(|_, (w, _)| w.strong_count() > 0);
    stretched.retain(|e, _| objects.contains(*e));
    let mut frame = Frame {
        done: AutoShadingWork::default(),
        lighting_changed,
        removed_budget,
        view_changed,
        scene_wide,
        defaults,
        lights: &all_lights,
        ambient,
        view,
    };
    for object in &objects {
        frame.choose(object, &mut shapes, &mut stretched, &mut commands);
    }
    record_work(work, frame.done, &mut commands);
}

/// A run that chose nothing: its work is none.
fn idle(work: Option<ResMut<AutoShadingWork>>) {
    if let Some(mut w) = work {
        w.set_if_neq(AutoShadingWork::default());
    }
}

/// Keeps what this run did in the [`AutoShadingWork`] resource (inserted
/// the first time).
fn record_work(
    work: Option<ResMut<AutoShadingWork>>,
    done: AutoShadingWork,
    commands: &mut Commands,
) {
    if let Some(mut w) = work {
        w.set_if_neq(done);
    } else {
        commands.insert_resource(done);
    }
}

/// The choice is off for every object without a budget of its own: hands
/// their chosen methods back.
fn hand_back_unbudgeted(
    commands: &mut Commands,
    marked: &Query<(Entity, Has<AutoShadingBudget>), With<AutoShaded>>,
) {
    for (e, own_budget) in marked {
        if !own_budget {
            commands.entity(e).remove::<(Shading, AutoShaded)>();
        }
    }
}

/// The enabled lights with their world positions.
fn enabled_lights(lights: &Query<(Ref<Light>, Ref<GlobalTransform>)>) -> Vec<(Light, DVec3)> {
    lights
        .iter()
        .filter(|(l, _)| l.enabled)
        .map(|(l, g)| (Light::clone(&l), g.0.translation))
        .collect()
}

/// A = scene ambient + every enabled light's i_a (compared by value: a
/// removed SceneSettings changes it too).
fn ambient_of(scene: Option<&crate::components::SceneSettings>, lights: &[(Light, DVec3)]) -> f64 {
    scene.map_or(0.0, |s| s.ambient.max_element() as f64)
        + lights
            .iter()
            .map(|(l, _)| l.ambient.max_element() as f64)
            .sum::<f64>()
}

/// One object of [`choose_shading`]'s query.
type Object<'w> = (
    Entity,
    Ref<'w, Mesh>,
    Ref<'w, PhongMaterial>,
    Ref<'w, GlobalTransform>,
    Option<&'w Shading>,
    Option<&'w AutoShaded>,
    Option<Ref<'w, AutoShadingBudget>>,
);

/// What one run of [`choose_shading`] weighs every object against: what
/// changed, the settings, the lights and the view.
struct Frame<'a> {
    /// What the run did so far.
    done: AutoShadingWork,
    /// A light, the scene's ambient light or the settings changed (or the
    /// last frame was skipped).
    lighting_changed: bool,
    /// Some object's budget went away.
    removed_budget: bool,
    view_changed: bool,
    scene_wide: Option<AutoShading>,
    defaults: AutoShading,
    lights: &'a [(Light, DVec3)],
    ambient: f64,
    view: &'a crate::view::View,
}

impl Frame<'_> {
    /// Chooses one object's method, predicting its error again where it
    /// may have changed, and records the choice where it differs.
    fn choose(
        &mut self,
        (e, mesh, material, global, shading, chosen, own_budget): Object,
        shapes: &mut HashMap<usize, (Weak<MeshData>, MeshShape)>,
        stretched: &mut StretchedShapes,
        commands: &mut Commands,
    ) {
        if shading.is_some() && chosen.is_none() {
            return; // the host's own choice
        }
        if self.scene_wide.is_none() && own_budget.is_none() {
            return; // not covered (handed back above)
        }
        let auto = self.defaults.with_budget(own_budget.as_deref());
        let budget = auto.max_error_codes;
        let predict = self.lighting_changed
            || self.removed_budget
            || chosen.is_none()
            || own_budget.as_ref().is_some_and(|b| b.is_changed())
            || mesh.is_changed()
            || material.is_changed()
            || global.is_changed();
        if !predict && !self.view_changed {
            return;
        }
        let world = shape_in_world(e, &mesh, &global, shapes, stretched);
        let error = match chosen {
            Some(c) if !predict => {
                self.done.costed += 1;
                c.gouraud_error_codes
            }
            _ => {
                self.done.predicted += 1;
                gouraud_error_codes(&world, &material, self.lights, self.ambient)
            }
        };
        let covered = pixels(self.view, world.centre, world.radius);
        let vertices = mesh.0.positions.len();
        let cost = vertices as f64 * auto.vertex_cost;
        let now = chosen.map_or(ShadingMethod::Phong, |c| c.method);
        let method = with_hysteresis(now, error, budget, cost, covered, &auto);
        let record = AutoShaded {
            method,
            gouraud_error_codes: error,
            pixels: covered,
            vertices,
        };
        if chosen != Some(&record) {
            commands.entity(e).insert((Shading(method), record));
        }
    }
}

/// The object's shape in world space. A uniform scale keeps the mesh's
/// angles: its measured shape scaled; a stretched one is measured as
/// placed. (Measured once per mesh and linear part: a moving light or view
/// re-evaluates it without walking its edges again.)
fn shape_in_world(
    e: Entity,
    mesh: &Mesh,
    global: &GlobalTransform,
    shapes: &mut HashMap<usize, (Weak<MeshData>, MeshShape)>,
    stretched: &mut StretchedShapes,
) -> MeshShape {
    let key = Arc::as_ptr(&mesh.0) as usize;
    let shape = shapes
        .entry(key)
        .or_insert_with(|| (Arc::downgrade(&mesh.0), MeshShape::of(&mesh.0)))
        .1;
    let (scale, least) = global.axis_scales();
    if scale - least <= 1e-6 * scale {
        world_shape(&shape, &global.0, scale)
    } else {
        let linear = global.0.matrix3.to_cols_array().map(f64::to_bits);
        let cached = stretched
            .get(&e)
            .filter(|c| c.0 == key && c.1 == linear)
            .map(|c| c.2);
        let placed = cached.unwrap_or_else(|| {
            let m = glam::DAffine3::from_mat3(global.0.matrix3);
            let measured = MeshShape::transformed(&mesh.0, &m);
            stretched.insert(e, (key, linear, measured));
            measured
        });
        placed.moved_by(global.0.translation)
    }
}

/// The hysteresis: from Gouraud back to Phong only when the error passes
/// the budget or the cost the pixels; to Gouraud only under
/// [`AutoShading::enter`] times both.
fn with_hysteresis(
    now: ShadingMethod,
    error: f64,
    budget: f64,
    cost: f64,
    covered: f64,
    auto: &AutoShading,
) -> ShadingMethod {
    if now == ShadingMethod::Gouraud {
        if error > budget || cost > covered {
            ShadingMethod::Phong
        } else {
            ShadingMethod::Gouraud
        }
    } else if error <= auto.enter * budget && cost <= auto.enter * covered {
        ShadingMethod::Gouraud
    } else {
        ShadingMethod::Phong
    }
}
