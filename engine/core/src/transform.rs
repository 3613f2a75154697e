//! Transform propagation: [`Transform`] + the `ChildOf` hierarchy ->
//! [`GlobalTransform`] (`world_from_local`, f64).
//!
//! Data comes from the host or the scene loader; it goes to gathering
//! ([`crate::gather`]), the GPU object uniforms (`phong_render`) and the CPU
//! reference. Propagation is change-detected: it starts from the entities
//! whose [`Transform`] or parent link changed (or that lost their parent)
//! and rewrites their subtrees only, so an idle frame visits no entity and
//! change detection downstream sees exactly the objects that moved.

use bevy_ecs::entity::EntityHashSet;
use bevy_ecs::hierarchy::{ChildOf, Children};
use bevy_ecs::prelude::*;

use crate::components::{GlobalTransform, Transform};

/// What [`propagate_transforms`] did (a resource; optional: the system
/// counts only when the host or a test inserted it).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PropagationStats {
    /// Entities whose `GlobalTransform` was recomputed, all runs together.
    pub visited: u64,
    /// Runs that found something to propagate.
    pub runs: u64,
}

/// Deepest hierarchy propagation follows (levels below the root); the
/// loaders reject deeper files, so only a host's own hierarchy can reach it
/// (deeper is treated as cyclic or broken).
pub const MAX_HIERARCHY_DEPTH: usize = 256;

/// Entities whose own placement changed, as [`propagate_transforms`]
/// finds them.
pub type MovedFilter = Or<(Changed<Transform>, Changed<ChildOf>)>;

/// Recomputes [`GlobalTransform`] for every entity whose own or any
/// ancestor's [`Transform`] (or parent link) changed, and for entities that
/// lost their parent. Each changed subtree is walked once, from its topmost
/// changed entity; an unchanged one is not visited. A host with its own
/// propagation can leave this system out and write `GlobalTransform` itself.
pub fn propagate_transforms(
    moved: Query<Entity, MovedFilter>,
    mut orphaned: RemovedComponents<ChildOf>,
    parents: Query<&ChildOf>,
    nodes: Query<(&Transform, Option<&Children>)>,
    mut globals: Query<&mut GlobalTransform>,
    stats: Option<ResMut<PropagationStats>>,
) {
    let mut dirty: EntityHashSet = moved.iter().collect();
    dirty.extend(orphaned.read().filter(|&e| nodes.contains(e)));
    if dirty.is_empty() {
        return;
    }
    let mut visited = 0u64;
    for &entity in &dirty {
        // A changed ancestor's walk covers this subtree.
        let mut parent = parents.get(entity).ok().map(|c| c.parent());
        let mut depth = 0;
        let mut covered = false;
        while let Some(p) = parent {
            if dirty.contains(&p) || depth > MAX_HIERARCHY_DEPTH {
                covered = true;
                break;
            }
            parent = parents.get(p).ok().map(|c| c.parent());
            depth += 1;
        }
        if covered {
            continue;
        }
        // No ancestor changed: the parent's GlobalTransform is current.
        let world_from_parent = parents
            .get(entity)
            .ok()
            .and_then(|c| globals.get(c.parent()).ok())
            .map_or(glam::DAffine3::IDENTITY, |g| g.0);
        propagate(
            entity,
            world_from_parent,
            &nodes,
            &mut globals,
            depth,
            &mut visited,
        );
    }
    if let Some(mut stats) = stats {
        stats.visited += visited;
        stats.runs += 1;
    }
}

fn propagate(
    entity: Entity,
    world_from_parent: glam::DAffine3,
    nodes: &Query<(&Transform, Option<&Children>)>,
    globals: &mut Query<&mut GlobalTransform>,
    depth: usize,
    visited: &mut u64,
) {
    if depth > MAX_HIERARCHY_DEPTH {
        log::warn!("transform hierarchy deeper than {MAX_HIERARCHY_DEPTH}: not propagated further");
        return;
    }
    let Ok((transform, children)) = nodes.get(entity) else {
        return;
    };
    *visited += 1;
    let world_from_local = world_from_parent * transform.to_affine();
    set_if_different(globals, entity, world_from_local);
    if let Some(children) = children {
        for &child in children {
            propagate(child, world_from_local, nodes, globals, depth + 1, visited);
        }
    }
}

fn set_if_different(
    globals: &mut Query<&mut GlobalTransform>,
    entity: Entity,
    value: glam::DAffine3,
) {
    if let Ok(mut global) = globals.get_mut(entity) {
        // Only mark changed when the value really changed.
        global.set_if_neq(GlobalTransform(value));
    }
}

/// The normal matrix `transpose(inverse(mat3(world_from_local)))`. For a
/// uniform scale it is the rotation scaled by 1/s (no inverse needed); the
/// caller renormalises transformed normals either way.
pub fn normal_from_local(world_from_local: &glam::DAffine3) -> glam::DMat3 {
    let m = world_from_local.matrix3;
    let (sx, sy, sz) = (m.x_axis.length(), m.y_axis.length(), m.z_axis.length());
    let orthogonal = m.x_axis.dot(m.y_axis).abs() < 1e-12 * sx * sy
        && m.y_axis.dot(m.z_axis).abs() < 1e-12 * sy * sz
        && m.x_axis.dot(m.z_axis).abs() < 1e-12 * sx * sz;
    let uniform = (sx - sy).abs() <= 1e-12 * sx && (sx - sz).abs() <= 1e-12 * sx;
    if orthogonal && uniform && sx > 0.0 && m.determinant() > 0.0 {
        // Rotation times uniform scale: the normal matrix is m / s^2.
        m * (1.0 / (sx * sx))
    } else {
        m.inverse().transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DQuat, DVec3};

    #[test]
    fn child_composes_with_parent_and_only_changed_are_written() {
        let mut world = World::new();
        let parent = world
            .spawn(Transform::from_translation(DVec3::new(1.0, 0.0, 0.0)))
            .id();
        let child = world
            .spawn((
                Transform {
                    translation: DVec3::new(0.0, 2.0, 0.0),
                    rotation: DQuat::IDENTITY,
                    scale: DVec3::splat(2.0),
                },
                ChildOf(parent),
            ))
            .id();
        let mut schedule = Schedule::default();
        schedule.add_systems(propagate_transforms);
        schedule.run(&mut world);
        let g = world.get::<GlobalTransform>(child).unwrap();
        assert_eq!(g.translation(), DVec3::new(1.0, 2.0, 0.0));
        world.clear_trackers();
        schedule.run(&mut world);
        let mut q = world.query_filtered::<Entity, Changed<GlobalTransform>>();
        assert_eq!(
            q.iter(&world).count(),
            0,
            "nothing moved, nothing rewritten"
        );
        world.get_mut::<Transform>(parent).unwrap().translation.x = 5.0;
        schedule.run(&mut world);
        assert_eq!(
            world.get::<GlobalTransform>(child).unwrap().translation(),
            DVec3::new(5.0, 2.0, 0.0)
        );
    }

    /// A root with `n` children, each with one grandchild (a glTF node and
    /// its primitive), propagated once; the stats reset.
    fn forest(n: usize) -> (World, Schedule, Entity, Vec<Entity>) {
        let mut world = World::new();
        world.init_resource::<PropagationStats>();
        let root = world
            .spawn(Transform::from_translation(DVec3::new(0.0, 1.0, 0.0)))
            .id();
        let nodes: Vec<Entity> = (0..n)
            .map(|i| {
                let node = world
                    .spawn((
                        Transform::from_translation(DVec3::new(i as f64, 0.0, 0.0)),
                        ChildOf(root),
                    ))
                    .id();
                world.spawn((Transform::default(), ChildOf(node)));
                node
            })
            .collect();
        let mut schedule = Schedule::default();
        schedule.add_systems(propagate_transforms);
        schedule.run(&mut world);
        assert_eq!(
            world.resource::<PropagationStats>().visited,
            1 + 2 * n as u64
        );
        *world.resource_mut::<PropagationStats>() = PropagationStats::default();
        (world, schedule, root, nodes)
    }

    fn visited(world: &World) -> u64 {
        world.resource::<PropagationStats>().visited
    }

    #[test]
    fn an_idle_frame_visits_nothing_and_a_move_visits_its_subtree_only() {
        let (mut world, mut schedule, root, nodes) = forest(1000);
        schedule.run(&mut world);
        assert_eq!(visited(&world), 0, "idle frame");
        // One node of a thousand: it and its primitive.
        world
            .get_mut::<Transform>(nodes[500])
            .unwrap()
            .translation
            .z = 3.0;
        schedule.run(&mut world);
        assert_eq!(visited(&world), 2);
        let child = world.get::<Children>(nodes[500]).unwrap()[0];
        assert_eq!(
            world.get::<GlobalTransform>(child).unwrap().translation(),
            DVec3::new(500.0, 1.0, 3.0)
        );
        // The root and one of its nodes in the same frame: one walk.
        world.get_mut::<Transform>(root).unwrap().translation.y = 2.0;
        world.get_mut::<Transform>(nodes[7]).unwrap().translation.z = 1.0;
        schedule.run(&mut world);
        assert_eq!(visited(&world), 2 + 2001);
        assert_eq!(
            world.get::<GlobalTransform>(child).unwrap().translation(),
            DVec3::new(500.0, 2.0, 3.0)
        );
        let seventh = world.get::<Children>(nodes[7]).unwrap()[0];
        assert_eq!(
            world.get::<GlobalTransform>(seventh).unwrap().translation(),
            DVec3::new(7.0, 2.0, 1.0)
        );
    }

    #[test]
    fn reparenting_and_orphaning_rewrite_the_moved_subtree() {
        let (mut world, mut schedule, _root, nodes) = forest(3);
        let leaf = world.get::<Children>(nodes[0]).unwrap()[0];
        // Under another node: placed relative to it.
        world.entity_mut(leaf).insert(ChildOf(nodes[2]));
        schedule.run(&mut world);
        assert_eq!(visited(&world), 1);
        assert_eq!(
            world.get::<GlobalTransform>(leaf).unwrap().translation(),
            DVec3::new(2.0, 1.0, 0.0)
        );
        // No parent: its own transform is its placement.
        world.entity_mut(nodes[2]).remove::<ChildOf>();
        schedule.run(&mut world);
        assert_eq!(visited(&world), 1 + 3);
        assert_eq!(
            world.get::<GlobalTransform>(leaf).unwrap().translation(),
            DVec3::new(2.0, 0.0, 0.0)
        );
    }

    #[test]
    fn normal_matrix_matches_inverse_transpose() {
        for t in [
            Transform {
                translation: DVec3::ONE,
                rotation: DQuat::from_rotation_y(0.7),
                scale: DVec3::splat(3.0),
            },
            Transform {
                translation: DVec3::ONE,
                rotation: DQuat::from_rotation_x(0.3),
                scale: DVec3::new(1.0, 3.0, -1.0),
            },
        ] {
            let a = t.to_affine();
            let n = normal_from_local(&a);
            let expect = a.matrix3.inverse().transpose();
            assert!(n.abs_diff_eq(expect, 1e-12), "{n:?} vs {expect:?}");
        }
    }
}
