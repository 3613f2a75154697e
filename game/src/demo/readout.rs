//! What the HUD and the pick key read from the demo: lights by how they
//! reach the frame ([`LightStats`]) and the entities under the crosshair.
//!
//! Data comes from the World after the last `update` (the `Lightmaps` and
//! `GatheredLights` resources, the view and its meshes and lights); it goes
//! to [`crate::hud`] and the window's log.

use bevy_ecs::prelude::Entity;
use phong_engine::components::RenderSettings;

use super::Demo;

/// Lights by how they reach the frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LightStats {
    /// Static lights in the applied bake (their diffuse in a lightmap).
    pub baked: usize,
    /// Of those, Mixed lights (specular per fragment under their mask).
    pub mixed: usize,
    /// Lights evaluated in full per fragment this frame (with a bake, the
    /// dynamic lights and static ones the bake lacks; without, all).
    pub live: usize,
    /// Enabled lights the gather culled for this view (out of range of it).
    pub culled: usize,
}

impl Demo {
    /// Lights by how they reach this frame (after the last `update`).
    pub fn light_stats(&self) -> LightStats {
        let lightmaps = self
            .world
            .get_resource::<phong_engine::lightmap::Lightmaps>();
        let gathered = self
            .world
            .get_resource::<phong_engine::gather::GatheredLights>();
        LightStats {
            baked: lightmaps.map_or(0, |l| l.baked.len()),
            mixed: lightmaps.map_or(0, |l| l.mixed.len()),
            // With a bake, the live range; without, every light in the
            // block is evaluated per fragment.
            live: gathered.map_or(0, |g| {
                if lightmaps.is_some() {
                    g.header.dynamic_count as usize
                } else {
                    g.header.count as usize
                }
            }),
            culled: gathered.map_or(0, |g| g.culled),
        }
    }

    /// The entities under the crosshair (the centre of the view): the
    /// nearest surface's object, and the light within 4 degrees of the ray
    /// (in front of that surface).
    pub fn pick_under_crosshair(&mut self) -> (Option<Entity>, Option<Entity>) {
        let s = *self.world.resource::<RenderSettings>();
        let Some(view) = phong_engine::view::View::from_world(&mut self.world, s.width, s.height)
        else {
            return (None, None);
        };
        let ray = view.ray_through((s.width as f64 / 2.0, s.height as f64 / 2.0));
        let surface = phong_engine::pick::pick_surface(&mut self.world, &ray, 1e4);
        let limit = surface.map_or(f64::INFINITY, |h| h.distance + 1e-3);
        let light = phong_engine::pick::pick_light(&mut self.world, &ray, 4f64.to_radians(), limit);
        (light.map(|l| l.entity), surface.map(|h| h.entity))
    }
}
