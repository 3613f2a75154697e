//! What a frame reads from the World besides the camera: the lights (with
//! the ambient light they add) and the drawn entities, validated and
//! prepared as [`Obj`]s, both in entity order.
//!
//! Where the data comes from: every enabled, valid [`Light`] with a
//! [`GlobalTransform`] (static ones scaled by their layer's run-time weight
//! from [`LayerWeights`]), and every entity with [`Mesh`], a valid
//! [`PhongMaterial`] and [`GlobalTransform`], shaded per
//! [`effective_shading`] of the [`RenderSettings`] and its [`Shading`].
//! Where it goes: the shading context (`fragment`) and the passes of
//! `frame`.

use std::sync::Arc;

use bevy_ecs::prelude::*;
use glam::DVec3;
use phong_core::components::{
    GlobalTransform, Light, Mesh, MeshData, PhongMaterial, RenderSettings, Shading, ShadingMethod,
    effective_shading,
};
use phong_core::light_model::{ModelLight, v3};
use phong_core::lightmap::LayerWeights;
use phong_core::view::View;

use crate::image::ReferenceError;
use crate::objects::Obj;
use crate::raster::Screen;
use crate::textures::TextureCache;

/// A drawn entity as read: its mesh, material, transform and effective
/// shading method.
type Drawn = (
    Entity,
    Arc<MeshData>,
    PhongMaterial,
    GlobalTransform,
    ShadingMethod,
);

/// The lights in entity order, camera-relative (`cam`), and the scene's
/// ambient light: `ambient` plus each light's ambient term, both with the
/// light's layer weight.
pub(crate) fn gather_lights(
    world: &mut World,
    mut ambient: DVec3,
    cam: DVec3,
) -> (DVec3, Vec<ModelLight>) {
    let weights = world
        .get_resource::<LayerWeights>()
        .cloned()
        .unwrap_or_default();
    let mut lights = Vec::new();
    let mut light_query = world.query::<(Entity, &Light, &GlobalTransform)>();
    let mut found: Vec<_> = light_query
        .iter(world)
        // Invalid lights (only a host can spawn one: loaders reject them)
        // are not shaded, as light gathering skips them for the GPU.
        .filter(|(_, l, _)| l.enabled && phong_core::validate::light(l).is_ok())
        .map(|(e, l, g)| (e, l.clone(), *g))
        .collect();
    found.sort_by_key(|(e, _, _)| *e);
    for (_, l, g) in &found {
        let w = weights.weight_of(l) as f64;
        ambient += v3(l.ambient) * w;
        lights.push(ModelLight::new(l, g, cam, w));
    }
    (ambient, lights)
}

/// The drawn entities in entity order, prepared for `view` on `screen`
/// (`Some(method)` shades all with `method`); the first invalid mesh is an
/// error.
pub(crate) fn gather_objects(
    world: &mut World,
    method: Option<ShadingMethod>,
    view: &View,
    screen: &Screen,
) -> Result<Vec<Obj>, ReferenceError> {
    let objs = drawn_entities(world, method)?;
    let mut textures = TextureCache::default();
    Ok(objs
        .into_iter()
        .map(|(e, mesh, mat, g, how)| {
            Obj::prepare(e, mesh, how, &mat, &g, view, &mut textures, screen)
        })
        .collect())
}

/// The drawn entities with a valid material, in entity order, each with its
/// effective shading method; every mesh is validated before any is used.
fn drawn_entities(
    world: &mut World,
    method: Option<ShadingMethod>,
) -> Result<Vec<Drawn>, ReferenceError> {
    let render_settings = world
        .get_resource::<RenderSettings>()
        .copied()
        .unwrap_or_default();
    let mut object_query = world.query::<(
        Entity,
        &Mesh,
        &PhongMaterial,
        &GlobalTransform,
        Option<&Shading>,
    )>();
    let mut found: Vec<_> = object_query
        .iter(world)
        // An invalid material (a host's: loaders reject them) is not drawn,
        // as the renderer does not draw it.
        .filter(|(_, _, mat, _, _)| phong_core::validate::material(mat).is_ok())
        .map(|(e, m, mat, g, own)| {
            let how = method.unwrap_or_else(|| effective_shading(&render_settings, own));
            (e, m.0.clone(), mat.clone(), *g, how)
        })
        .collect();
    found.sort_by_key(|(e, ..)| *e);
    let mut objs = Vec::with_capacity(found.len());
    for (e, mesh, mat, g, how) in found {
        phong_core::validate::mesh(&mesh).map_err(|source| ReferenceError::Mesh {
            entity: format!("{e}"),
            source,
        })?;
        objs.push((e, mesh, mat, g, how));
    }
    Ok(objs)
}
