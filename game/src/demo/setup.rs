//! Building the demo from a scene: the engine installed into a new World,
//! the scene spawned, the player put at the active camera, the walls built
//! from the level's triangles, the flashlight, patrols and fittings found,
//! and the lightmaps loaded or their bake started.
//!
//! Data comes from the scene file, the level file ([`DemoLevel`]) and the
//! host's edit; it goes into a new [`Demo`].

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use bevy_ecs::name::Name;
use bevy_ecs::prelude::{Entity, World};
use bevy_ecs::schedule::Schedule;
use bevy_ecs::system::RunSystemOnce;
use glam::DVec3;
use phong_engine::bake::BakeSettings;
use phong_engine::bake::cache::BakeCache;
use phong_engine::components::{Camera, GlobalTransform, Mesh, RenderSettings};
use phong_engine::gpu::GpuContext;
use phong_engine::plugin::PhongPlugin;

use crate::walk::{Body, Player, WalkSettings, Walls};

use super::place::{fitting_parts, patrols};
use super::{BakeStatus, Demo, DemoLevel};

impl Demo {
    /// Loads `scene`, installs the engine on `ctx` for targets of
    /// `format`, finds the camera, flashlight and patrol lights, builds the
    /// walls, and loads the lightmaps from `cache` or starts baking them
    /// on a worker thread (every light live until the bake lands).
    pub fn new(
        ctx: &GpuContext,
        format: wgpu::TextureFormat,
        scene: &Path,
        cache: &Path,
        size: (u32, u32),
    ) -> Result<Self> {
        Self::new_with(ctx, format, scene, cache, size, |_, _| {})
    }

    /// [`Demo::new`] with `edit` run on the spawned World and the scene's
    /// bake settings before anything is baked (tests: a lower lightmap
    /// density, lamps removed, visibility forced to 1).
    pub fn new_with(
        ctx: &GpuContext,
        format: wgpu::TextureFormat,
        scene: &Path,
        cache: &Path,
        size: (u32, u32),
        edit: impl FnOnce(&mut World, &mut BakeSettings),
    ) -> Result<Self> {
        let level = DemoLevel::load(scene)?;
        Self::new_with_level(ctx, format, scene, level, cache, size, edit)
    }

    /// [`Demo::new_with`] with `level` in place of the scene's level file
    /// (a host that builds its walk, bank, patrols and fittings itself).
    /// A patrol's light or a fitting's mesh the scene lacks is an error
    /// naming the level file, the field and the name.
    pub fn new_with_level(
        ctx: &GpuContext,
        format: wgpu::TextureFormat,
        scene: &Path,
        level: DemoLevel,
        cache: &Path,
        size: (u32, u32),
        edit: impl FnOnce(&mut World, &mut BakeSettings),
    ) -> Result<Self> {
        let loaded = phong_engine::scene::load_scene(scene)?;
        let mut bake = loaded.bake.clone();
        let mut world = World::new();
        let mut schedule = Schedule::default();
        PhongPlugin::new(ctx.clone(), format).build(&mut world, &mut schedule)?;
        loaded.spawn(&mut world);
        {
            let mut s = world.resource_mut::<RenderSettings>();
            (s.width, s.height) = size;
        }
        edit(&mut world, &mut bake);
        world
            .run_system_once(phong_engine::transform::propagate_transforms)
            .map_err(|e| anyhow!("propagating transforms: {e}"))?;
        let body = Body::default();
        let (camera, player) = player_at_camera(&mut world, &body)
            .with_context(|| format!("{}: no active camera", scene.display()))?;
        let walls = Walls::from_triangles(&level_triangles(&mut world), 0.0, &body);
        let flashlight = named(&mut world, "flashlight");
        let patrols = patrols(&mut world, &level, scene)?;
        let fittings = fitting_parts(&mut world, &level, scene)?;
        let mut demo = Self {
            world,
            schedule,
            player,
            body,
            walk: WalkSettings::default(),
            walls,
            camera,
            rear: None,
            flashlight,
            patrols,
            fittings,
            seconds: 0.0,
            baked: None,
            baked_on: true,
            pending: None,
            status: BakeStatus::None,
            cache: BakeCache::new(cache),
            bake_settings: bake.clone(),
            scene: scene.to_path_buf(),
            level,
            auto_settings: loaded.auto_shading.unwrap_or_default(),
        };
        demo.start_bake(&bake)?;
        demo.place();
        Ok(demo)
    }
}

/// The player's start: the active camera's position and heading.
fn player_at_camera(world: &mut World, body: &Body) -> Option<(Entity, Player)> {
    let mut q = world.query::<(Entity, &Camera, &GlobalTransform)>();
    let (e, _, g) = q.iter(world).find(|(_, c, _)| c.active)?;
    let eye = g.translation();
    let forward = g.0.transform_vector3(DVec3::NEG_Z);
    let yaw = (-forward.x).atan2(-forward.z);
    let feet = eye - DVec3::Y * body.eye_height;
    Some((e, Player::new(feet, yaw)))
}

/// The triangles of every mesh in the World, world space: the level the
/// player collides with (static geometry and the props present when the
/// demo starts).
pub fn level_triangles(world: &mut World) -> Vec<[DVec3; 3]> {
    let mut q = world.query::<(&Mesh, &GlobalTransform)>();
    let mut out = Vec::new();
    for (mesh, g) in q.iter(world) {
        let m = &mesh.0;
        let p = |i: u32| {
            g.0.transform_point3(glam::Vec3::from_array(m.positions[i as usize]).as_dvec3())
        };
        for t in m.indices.chunks_exact(3) {
            out.push([p(t[0]), p(t[1]), p(t[2])]);
        }
    }
    out
}

pub(super) fn named(world: &mut World, name: &str) -> Option<Entity> {
    let mut q = world.query::<(Entity, &Name)>();
    q.iter(world)
        .find(|(_, n)| n.as_str() == name)
        .map(|(e, _)| e)
}
