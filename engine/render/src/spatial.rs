//! A bounding volume hierarchy over the prepared objects' bounding spheres,
//! so that frustum culling costs what the view sees, not what the scene
//! holds: a subtree whose box is outside a frustum plane is skipped whole,
//! one inside every plane is taken whole (its objects contiguous, untested),
//! and only the objects of leaves the frustum's boundary crosses are tested
//! one by one, exactly as a flat sphere test would test them (the same set
//! comes out).
//!
//! Data comes from the object manager (each object's origin-relative
//! sphere); it goes to the draw lists of the views ([`crate::pass`]). Built
//! top down (median split on the widest axis of the centres); an object
//! that moved refits its leaf and the leaf's ancestors, one that went
//! leaves a hole its leaf skips, one that came waits in a short list tested
//! flat, and the tree is built again when holes and newcomers pass a
//! quarter of it.

use bevy_ecs::entity::EntityHashMap;
use bevy_ecs::prelude::*;
use glam::{DVec3, DVec4};

/// What changed among the drawn objects since the last frame (what
/// `Objects::take_changes` reports): the BVH refits or rebuilds from it.
pub(crate) struct ObjectChanges {
    /// Objects that went (first), and that came.
    pub(crate) removed: Vec<Entity>,
    pub(crate) added: Vec<Entity>,
    pub(crate) moved: Vec<Entity>,
    pub(crate) restyled: bool,
}

impl ObjectChanges {
    /// Whether objects came or went.
    pub(crate) fn came_or_went(&self) -> bool {
        !self.added.is_empty() || !self.removed.is_empty()
    }

    /// Whether the draw lists must be built again.
    pub(crate) fn any(&self) -> bool {
        self.came_or_went() || self.restyled || !self.moved.is_empty()
    }
}

/// Objects per leaf at most.
const LEAF: usize = 8;

#[derive(Clone, Copy, Debug)]
struct Node {
    min: DVec3,
    max: DVec3,
    /// The node's objects: `items[start..end]`.
    start: u32,
    end: u32,
    /// Children (`None` for a leaf).
    children: Option<[u32; 2]>,
    parent: u32,
}

/// What one culling query looked at (for tests and benchmarks).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CullStats {
    /// Hierarchy nodes tested against the frustum.
    pub nodes: usize,
    /// Objects tested one by one (the rest came in or went out with their
    /// subtree).
    pub objects: usize,
}

/// The hierarchy (see the module docs).
#[derive(Default)]
pub(crate) struct Bvh {
    nodes: Vec<Node>,
    /// Object entities in leaf order, with their spheres.
    items: Vec<(Entity, DVec3, f64)>,
    /// Each object's leaf and its place in `items`.
    place: EntityHashMap<(u32, u32)>,
    /// Holes in `items` (objects gone since the build: radius [`HOLE`]).
    holes: usize,
    /// Objects that came since the build, tested one by one, and each
    /// one's place in the list.
    extra: Vec<(Entity, DVec3, f64)>,
    extra_place: EntityHashMap<usize>,
    /// Build again at the next update.
    stale: bool,
}

/// Radius of a hole.
const HOLE: f64 = -1.0;

impl Bvh {
    /// The next update builds again (changes were not followed).
    pub(crate) fn invalidate(&mut self) {
        self.stale = true;
    }

    /// Brings the hierarchy up to date with `changes`: objects that went
    /// become holes, objects that came join the flat list, moved ones
    /// refit their leaf (or their place in the list) to `sphere_of` them;
    /// built again from `all` (every object with its sphere) when asked to,
    /// or when moves, holes and newcomers pass a quarter of it.
    pub(crate) fn update<I: Iterator<Item = (Entity, DVec3, f64)>>(
        &mut self,
        all: impl FnOnce() -> I,
        sphere_of: impl Fn(Entity) -> Option<(DVec3, f64)>,
        changes: &ObjectChanges,
    ) {
        let size = self.items.len() + self.extra.len();
        if self.stale || changes.moved.len() * 4 > size {
            self.build(all());
            return;
        }
        for e in &changes.removed {
            if let Some((_, at)) = self.place.remove(e) {
                self.items[at as usize].2 = HOLE;
                self.holes += 1;
            } else if let Some(k) = self.extra_place.remove(e) {
                self.extra.swap_remove(k);
                if let Some(&(moved, _, _)) = self.extra.get(k) {
                    self.extra_place.insert(moved, k);
                }
            }
        }
        for &e in &changes.added {
            if let Some((c, r)) = sphere_of(e)
                && !self.place.contains_key(&e)
                && !self.extra_place.contains_key(&e)
            {
                self.extra_place.insert(e, self.extra.len());
                self.extra.push((e, c, r));
            }
        }
        for &e in &changes.moved {
            let Some((c, r)) = sphere_of(e) else {
                continue;
            };
            if let Some(&(leaf, at)) = self.place.get(&e) {
                self.items[at as usize] = (e, c, r);
                self.refit(leaf);
            } else if let Some(&k) = self.extra_place.get(&e) {
                self.extra[k] = (e, c, r);
            }
        }
        if (self.holes + self.extra.len()) * 4 > self.items.len().max(64) {
            self.build(all());
        }
    }

    fn build(&mut self, all: impl Iterator<Item = (Entity, DVec3, f64)>) {
        self.stale = false;
        self.holes = 0;
        self.extra.clear();
        self.extra_place.clear();
        self.items.clear();
        self.items.extend(all);
        // Entity order first: the same objects build the same tree.
        self.items.sort_unstable_by_key(|i| i.0);
        self.nodes.clear();
        self.place.clear();
        if self.items.is_empty() {
            return;
        }
        let mut stack = vec![(0u32, self.items.len() as u32, u32::MAX)];
        while let Some((start, end, parent)) = stack.pop() {
            let index = self.nodes.len() as u32;
            if parent != u32::MAX {
                let p = &mut self.nodes[parent as usize];
                match &mut p.children {
                    Some(c) if c[0] == u32::MAX => c[0] = index,
                    Some(c) => c[1] = index,
                    None => unreachable!("only inner nodes have children"),
                }
            }
            let span = &mut self.items[start as usize..end as usize];
            let (min, max) = bounds(span);
            let leaf = span.len() <= LEAF;
            self.nodes.push(Node {
                min,
                max,
                start,
                end,
                children: (!leaf).then_some([u32::MAX; 2]),
                parent,
            });
            if leaf {
                for k in start..end {
                    self.place.insert(self.items[k as usize].0, (index, k));
                }
                continue;
            }
            // Median split of the centres on the widest axis.
            let (cmin, cmax) = span.iter().fold(
                (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
                |(lo, hi), i| (lo.min(i.1), hi.max(i.1)),
            );
            let extent = cmax - cmin;
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            let mid = span.len() / 2;
            span.select_nth_unstable_by(mid, |a, b| {
                a.1[axis].total_cmp(&b.1[axis]).then(a.0.cmp(&b.0))
            });
            let split = start + mid as u32;
            // The second child is popped (and linked) after the first.
            stack.push((split, end, index));
            stack.push((start, split, index));
        }
    }

    fn refit(&mut self, leaf: u32) {
        let mut n = leaf;
        loop {
            let node = self.nodes[n as usize];
            let (min, max) = match node.children {
                None => bounds(&self.items[node.start as usize..node.end as usize]),
                Some([a, b]) => {
                    let (a, b) = (self.nodes[a as usize], self.nodes[b as usize]);
                    (a.min.min(b.min), a.max.max(b.max))
                }
            };
            let node = &mut self.nodes[n as usize];
            if node.min == min && node.max == max && n != leaf {
                return;
            }
            node.min = min;
            node.max = max;
            if node.parent == u32::MAX {
                return;
            }
            n = node.parent;
        }
    }

    /// Pushes onto `out` every object whose sphere, moved by `-offset`
    /// (to camera-relative), is on the inner side of every plane; returns
    /// what it tested.
    pub(crate) fn visible(
        &self,
        planes: &[DVec4; 6],
        offset: DVec3,
        out: &mut Vec<Entity>,
    ) -> CullStats {
        let mut stats = CullStats::default();
        let sphere_in = |c: DVec3, r: f64| {
            let c = c - offset;
            planes.iter().all(|p| p.truncate().dot(c) + p.w >= -r)
        };
        // Newcomers since the build, one by one.
        stats.objects += self.extra.len();
        out.extend(
            self.extra
                .iter()
                .filter(|&&(_, c, r)| sphere_in(c, r))
                .map(|i| i.0),
        );
        let mut stack = if self.nodes.is_empty() {
            Vec::new()
        } else {
            vec![0u32]
        };
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            stats.nodes += 1;
            let (min, max) = (node.min - offset, node.max - offset);
            let mut inside = true;
            let mut outside = false;
            for p in planes {
                let normal = p.truncate();
                // The box's corners farthest along and against the normal.
                let far = DVec3::select(normal.cmpge(DVec3::ZERO), max, min);
                let near = DVec3::select(normal.cmpge(DVec3::ZERO), min, max);
                if normal.dot(far) + p.w < 0.0 {
                    outside = true;
                    break;
                }
                if normal.dot(near) + p.w < 0.0 {
                    inside = false;
                }
            }
            if outside {
                continue;
            }
            let items = &self.items[node.start as usize..node.end as usize];
            if inside {
                out.extend(items.iter().filter(|i| i.2 != HOLE).map(|i| i.0));
                continue;
            }
            match node.children {
                Some([a, b]) => {
                    stack.push(b);
                    stack.push(a);
                }
                None => {
                    stats.objects += items.len();
                    for &(e, c, r) in items {
                        if r != HOLE && sphere_in(c, r) {
                            out.push(e);
                        }
                    }
                }
            }
        }
        stats
    }
}

/// The box round a set of spheres.
fn bounds(items: &[(Entity, DVec3, f64)]) -> (DVec3, DVec3) {
    items.iter().filter(|i| i.2 != HOLE).fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), &(_, c, r)| (lo.min(c - r), hi.max(c + r)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use phong_core::components::{Camera, GlobalTransform, Transform};
    use phong_core::view::View;

    /// A deterministic stream in [0, 1).
    fn random(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    fn entity(k: usize) -> Entity {
        Entity::from_raw_u32(k as u32 + 1).expect("valid index")
    }

    /// What a flat test of every sphere finds.
    fn brute_force(items: &[(Entity, DVec3, f64)], view: &View, offset: DVec3) -> Vec<Entity> {
        let mut v: Vec<Entity> = items
            .iter()
            .filter(|(_, c, r)| view.sphere_visible(*c - offset, *r))
            .map(|i| i.0)
            .collect();
        v.sort();
        v
    }

    fn changes(removed: &[Entity], added: &[Entity], moved: &[Entity]) -> ObjectChanges {
        ObjectChanges {
            removed: removed.to_vec(),
            added: added.to_vec(),
            moved: moved.to_vec(),
            restyled: false,
        }
    }

    fn view_from(eye: DVec3, target: DVec3) -> View {
        let t = Transform::from_translation(eye).looking_at(target, DVec3::Y);
        View::new(
            entity(1_000_000),
            Camera::perspective(50f64.to_radians(), 0.1, 60.0),
            &GlobalTransform(t.to_affine()),
            320,
            240,
        )
    }

    #[test]
    fn culling_finds_exactly_what_a_flat_sphere_test_finds_after_builds_and_refits() {
        let mut seed = 7;
        let mut items: Vec<(Entity, DVec3, f64)> = (0..5000)
            .map(|k| {
                let c = DVec3::new(
                    random(&mut seed) * 200.0 - 100.0,
                    random(&mut seed) * 10.0,
                    random(&mut seed) * 200.0 - 100.0,
                );
                (entity(k), c, 0.1 + random(&mut seed) * 2.0)
            })
            .collect();
        let mut bvh = Bvh::default();
        bvh.invalidate();
        let all = items.clone();
        bvh.update(|| all.into_iter(), |_| None, &changes(&[], &[], &[]));
        for round in 0..40 {
            if round % 4 == 3 {
                // Some objects move (a refit, not a build).
                let moved: Vec<Entity> = (0..50)
                    .map(|_| {
                        let k = (random(&mut seed) * items.len() as f64) as usize;
                        items[k].1 += DVec3::new(random(&mut seed) * 40.0 - 20.0, 0.0, 5.0);
                        items[k].0
                    })
                    .collect();
                let now = items.clone();
                bvh.update(
                    || Vec::new().into_iter(),
                    |e| now.iter().find(|i| i.0 == e).map(|i| (i.1, i.2)),
                    &changes(&[], &[], &moved),
                );
            }
            let eye = DVec3::new(
                random(&mut seed) * 160.0 - 80.0,
                2.0 + random(&mut seed) * 30.0,
                random(&mut seed) * 160.0 - 80.0,
            );
            let target = DVec3::new(random(&mut seed) * 100.0 - 50.0, 0.0, 0.0);
            let view = view_from(eye, target);
            // Spheres are relative to an origin the camera is `offset` from.
            let offset = DVec3::new(3.0, 0.0, -2.0);
            let view = View {
                camera_position: offset,
                ..view
            };
            let shifted: Vec<_> = items
                .iter()
                .map(|&(e, c, r)| (e, c - eye + offset, r))
                .collect();
            let mut bvh_shifted = Bvh::default();
            bvh_shifted.invalidate();
            let s2 = shifted.clone();
            bvh_shifted.update(|| s2.into_iter(), |_| None, &changes(&[], &[], &[]));
            let mut got = Vec::new();
            bvh_shifted.visible(&view.planes, offset, &mut got);
            got.sort();
            assert_eq!(got, brute_force(&shifted, &view, offset), "round {round}");
            // The refitted tree, camera at its eye.
            let mut got = Vec::new();
            bvh.visible(&view.planes, eye, &mut got);
            got.sort();
            assert_eq!(
                got,
                brute_force(&items, &view, eye),
                "refitted, round {round}"
            );
        }
    }

    #[test]
    fn a_view_of_a_tenth_tests_a_fraction_of_the_objects() {
        // 10,000 spheres on a 100 x 100 grid 1 m apart; the camera sees a
        // corner.
        let items: Vec<(Entity, DVec3, f64)> = (0..10_000)
            .map(|k| {
                let c = DVec3::new((k % 100) as f64, 0.0, -((k / 100) as f64));
                (entity(k), c, 0.4)
            })
            .collect();
        let mut bvh = Bvh::default();
        bvh.invalidate();
        let all = items.clone();
        bvh.update(|| all.into_iter(), |_| None, &changes(&[], &[], &[]));
        let view = view_from(DVec3::new(-5.0, 6.0, 5.0), DVec3::new(10.0, 0.0, -10.0));
        let mut got = Vec::new();
        let stats = bvh.visible(&view.planes, view.camera_position, &mut got);
        let expect = brute_force(&items, &view, view.camera_position);
        assert!(
            expect.len() > 500 && expect.len() < 2500,
            "{} visible",
            expect.len()
        );
        assert_eq!(got.len(), expect.len());
        // Only the frustum's boundary is tested one by one.
        assert!(
            stats.objects < expect.len() && stats.nodes < expect.len(),
            "{stats:?} for {} visible",
            expect.len()
        );
    }

    #[test]
    fn objects_coming_and_going_keep_culling_exact_without_a_build_each_frame() {
        let mut seed = 11;
        let mut next = 0usize;
        let mut live: Vec<(Entity, DVec3, f64)> = Vec::new();
        let mut spawn = |seed: &mut u64| {
            next += 1;
            let c = DVec3::new(
                random(seed) * 200.0 - 100.0,
                random(seed) * 10.0,
                random(seed) * 200.0 - 100.0,
            );
            (entity(next), c, 0.1 + random(seed) * 2.0)
        };
        for _ in 0..4000 {
            live.push(spawn(&mut seed));
        }
        let mut bvh = Bvh::default();
        bvh.invalidate();
        let all = live.clone();
        bvh.update(|| all.into_iter(), |_| None, &changes(&[], &[], &[]));
        let mut builds = 0;
        for round in 0..60 {
            // A few go, a few come, a few move: a bullet or a streamed prop.
            let mut removed = Vec::new();
            for _ in 0..5 {
                let k = (random(&mut seed) * live.len() as f64) as usize;
                removed.push(live.swap_remove(k).0);
            }
            let mut added = Vec::new();
            for _ in 0..5 {
                let o = spawn(&mut seed);
                added.push(o.0);
                live.push(o);
            }
            let mut moved = Vec::new();
            for _ in 0..5 {
                let k = (random(&mut seed) * live.len() as f64) as usize;
                live[k].1.x += 3.0;
                moved.push(live[k].0);
            }
            let now = live.clone();
            let before = bvh.nodes.len();
            let all = live.clone();
            bvh.update(
                || all.into_iter(),
                |e| now.iter().find(|i| i.0 == e).map(|i| (i.1, i.2)),
                &changes(&removed, &added, &moved),
            );
            builds += (bvh.holes == 0 && bvh.extra.is_empty() && before > 0) as usize;
            let eye = DVec3::new(random(&mut seed) * 100.0 - 50.0, 20.0, 60.0);
            let view = view_from(eye, DVec3::new(random(&mut seed) * 40.0 - 20.0, 0.0, 0.0));
            let mut got = Vec::new();
            bvh.visible(&view.planes, eye, &mut got);
            got.sort();
            assert_eq!(got, brute_force(&live, &view, eye), "round {round}");
        }
        // Holes and newcomers pass a quarter of 4,000 after 200 frames: no
        // build in these 60.
        assert_eq!(builds, 0);
    }
}
