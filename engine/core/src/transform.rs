//! Transform propagation: [`Transform`] + the `ChildOf` hierarchy ->
//! [`GlobalTransform`] (`world_from_local`, f64).
//!
//! Data comes from the host or the scene loader; it goes to gathering
//! ([`crate::gather`]), the GPU object uniforms (`phong_render`) and the CPU
//! reference. Only changed subtrees are rewritten, so change detection
//! downstream sees exactly the objects that moved.

use bevy_ecs::hierarchy::{ChildOf, Children};
use bevy_ecs::prelude::*;

use crate::components::{GlobalTransform, Transform};

/// Root entities (no parent) as [`propagate_transforms`] reads them.
pub type RootQuery = (Entity, Ref<'static, Transform>, Option<&'static Children>);
/// Child entities as [`propagate_transforms`] reads them.
pub type NodeQuery = (
    Ref<'static, Transform>,
    Ref<'static, ChildOf>,
    Option<&'static Children>,
);

/// Recomputes [`GlobalTransform`] for every entity whose own or any
/// ancestor's [`Transform`] (or parent link) changed. A host with its own
/// propagation can leave this system out and write `GlobalTransform` itself.
pub fn propagate_transforms(
    roots: Query<RootQuery, Without<ChildOf>>,
    nodes: Query<NodeQuery>,
    mut globals: Query<&mut GlobalTransform>,
) {
    for (entity, transform, children) in &roots {
        let changed = transform.is_changed();
        if !changed && children.is_none() {
            // The common case: an unmoved leaf costs one tick comparison.
            continue;
        }
        let world_from_local = transform.to_affine();
        if changed {
            set_if_different(&mut globals, entity, world_from_local);
        }
        if let Some(children) = children {
            for &child in children {
                propagate(child, world_from_local, changed, &nodes, &mut globals, 0);
            }
        }
    }
}

/// Deeper than this the hierarchy is treated as cyclic or broken.
/// Deepest hierarchy propagation follows (levels below the root); the
/// loaders reject deeper files, so only a host's own hierarchy can reach it.
pub const MAX_HIERARCHY_DEPTH: usize = 256;

fn propagate(
    entity: Entity,
    world_from_parent: glam::DAffine3,
    parent_changed: bool,
    nodes: &Query<NodeQuery>,
    globals: &mut Query<&mut GlobalTransform>,
    depth: usize,
) {
    if depth > MAX_HIERARCHY_DEPTH {
        log::warn!("transform hierarchy deeper than {MAX_HIERARCHY_DEPTH}: not propagated further");
        return;
    }
    let Ok((transform, child_of, children)) = nodes.get(entity) else {
        return;
    };
    let changed = parent_changed || transform.is_changed() || child_of.is_changed();
    let world_from_local = world_from_parent * transform.to_affine();
    if changed {
        set_if_different(globals, entity, world_from_local);
    }
    if let Some(children) = children {
        for &child in children {
            propagate(child, world_from_local, changed, nodes, globals, depth + 1);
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
