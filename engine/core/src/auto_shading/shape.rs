//! What the prediction needs of a mesh: its [`MeshShape`] (largest normal
//! turn and edge, bounding sphere and box, the normals' cone, the edges that
//! can carry a terminator, the triangles grouped by the way they face).
//!
//! Data comes from a [`MeshData`] (measured once per mesh, or as placed for
//! a stretched object); it goes to [`super::system`], which places it in
//! the world ([`world_shape`], [`MeshShape::moved_by`]) and hands it to
//! [`super::prediction`].

use glam::DVec3;

use crate::components::MeshData;

/// What the prediction needs of a mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshShape {
    /// Largest angle between the normals at the ends of an edge, radians.
    pub normal_turn: f64,
    /// Longest edge, local units.
    pub edge: f64,
    /// Centre and radius of the bounding sphere, local units.
    pub centre: DVec3,
    /// Radius.
    pub radius: f64,
    /// The bounding box, local units (the nearest distance of a light).
    pub min: DVec3,
    /// Its far corner.
    pub max: DVec3,
    /// The normals' mean direction (zero when they cancel out) and the
    /// largest angle, radians, of any normal from it: a flat floor's is 0,
    /// a sphere's pi.
    pub normal_axis: DVec3,
    /// That angle.
    pub normal_spread: f64,
    /// Over the edges along which `N.L` can change sign (those whose
    /// normals turn, or tilt out of the plane the edge lies in; never an
    /// edge of a flat face with its face normal): the largest normal turn,
    /// radians.
    pub kink_turn: f64,
    /// Over the same edges: the largest `|N . (b - a)|` of an end's unit
    /// normal `N` and the edge `b - a`, local units (how far the edge
    /// leaves the plane its normals face; about `e theta / 2` on a smooth
    /// curved surface).
    pub kink_tilt: f64,
    /// Over the same edges: the longest, local units (0: no such edge).
    pub kink_edge: f64,
    /// The triangles grouped by the axis (+X, -X, +Y, -Y, +Z, -Z) their
    /// vertex normals lean to most, then a group of triangles with a zero
    /// normal: a light that no triangle of a group can face adds nothing
    /// there in either method, so that group's edges do not count for it
    /// (a pillar's caps, turned away from the lamps beside it).
    pub facing: [FacingGroup; 7],
}

/// Triangles of a mesh that face roughly one way ([`MeshShape::facing`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FacingGroup {
    /// Whether the group holds any triangle.
    pub used: bool,
    /// Its axis (unit; zero for the group of zero normals).
    pub axis: DVec3,
    /// The largest angle of any of its vertex normals from the axis.
    pub spread: f64,
    /// Its longest edge, local units.
    pub edge: f64,
    /// The bounding box of its triangles, local units.
    pub min: DVec3,
    /// Its far corner.
    pub max: DVec3,
}

impl FacingGroup {
    const EMPTY: Self = Self {
        used: false,
        axis: DVec3::ZERO,
        spread: 0.0,
        edge: 0.0,
        min: DVec3::splat(f64::MAX),
        max: DVec3::splat(f64::MIN),
    };

    /// Whether a light at `to` (the direction towards it for a directional
    /// light, `at` none) can reach any of the group's triangles from the
    /// front: unless every direction to it from the group's box corners
    /// lies more than a right angle plus the spread from the axis.
    pub(super) fn can_face(&self, at: Option<DVec3>, to: DVec3) -> bool {
        if !self.used {
            return false;
        }
        if self.axis == DVec3::ZERO {
            return true;
        }
        let limit = std::f64::consts::FRAC_PI_2 + self.spread;
        let away = |d: DVec3| d.normalize_or_zero().dot(self.axis).clamp(-1.0, 1.0).acos() > limit;
        match at {
            None => !away(to),
            Some(at) => !(0..8).all(|k| {
                let corner = DVec3::new(
                    if k & 1 == 0 { self.min.x } else { self.max.x },
                    if k & 2 == 0 { self.min.y } else { self.max.y },
                    if k & 4 == 0 { self.min.z } else { self.max.z },
                );
                away(at - corner)
            }),
        }
    }
}

impl MeshShape {
    /// Measures `mesh` (its triangles' edges; the sphere about its bounding
    /// box's centre through its farthest vertex).
    pub fn of(mesh: &MeshData) -> Self {
        Self::transformed(mesh, &glam::DAffine3::IDENTITY)
    }

    /// Measures `mesh` as `world_from_local` places it: edges and normals
    /// transformed (normals by the inverse transpose), so a stretched mesh
    /// has the edges and the normal turns it shows.
    pub fn transformed(mesh: &MeshData, world_from_local: &glam::DAffine3) -> Self {
        let normal_from_local = world_from_local.matrix3.inverse().transpose();
        let p = |i: u32| {
            world_from_local
                .transform_point3(DVec3::from(mesh.positions[i as usize].map(f64::from)))
        };
        let n = |i: u32| normal_from_local * DVec3::from(mesh.normals[i as usize].map(f64::from));
        let mut edges = EdgeMeasures::default();
        let mut facing = [FacingGroup::EMPTY; 7];
        for t in mesh.indices.chunks_exact(3) {
            let normals = [n(t[0]), n(t[1]), n(t[2])].map(|v| v.normalize_or_zero());
            let group = facing_group(normals);
            facing[group].add_triangle(group, t, normals, &p);
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                edges.add(p(b) - p(a), n(a), n(b));
            }
        }
        let (min, max, centre, radius) = bounds(mesh.positions.len(), &p);
        let (axis, spread) = normal_cone(mesh.normals.len(), &n);
        Self {
            normal_turn: edges.turn,
            edge: edges.edge,
            centre,
            radius,
            min,
            max,
            normal_axis: axis,
            normal_spread: spread,
            kink_turn: edges.kink_turn,
            kink_tilt: edges.kink_tilt,
            kink_edge: edges.kink_edge,
            facing,
        }
    }
}

/// The axes of the first six [`FacingGroup`]s, in order.
const AXES: [DVec3; 6] = [
    DVec3::X,
    DVec3::NEG_X,
    DVec3::Y,
    DVec3::NEG_Y,
    DVec3::Z,
    DVec3::NEG_Z,
];

/// The group of a triangle with these unit vertex normals: the axis they
/// lean to most, or 6 where one is zero or they cancel out.
fn facing_group(normals: [DVec3; 3]) -> usize {
    let lean = normals[0] + normals[1] + normals[2];
    if normals.contains(&DVec3::ZERO) || lean == DVec3::ZERO {
        6
    } else {
        (0..6)
            .max_by(|&i, &j| lean.dot(AXES[i]).total_cmp(&lean.dot(AXES[j])))
            .expect("six axes")
    }
}

impl FacingGroup {
    /// Adds triangle `t` (unit vertex normals `normals`, positions `p`) to
    /// this group, number `group`.
    fn add_triangle(
        &mut self,
        group: usize,
        t: &[u32],
        normals: [DVec3; 3],
        p: &impl Fn(u32) -> DVec3,
    ) {
        self.used = true;
        if group < 6 {
            self.axis = AXES[group];
            for v in normals {
                self.spread = self.spread.max(v.dot(self.axis).clamp(-1.0, 1.0).acos());
            }
        } else {
            self.spread = std::f64::consts::PI;
        }
        for &i in t {
            self.min = self.min.min(p(i));
            self.max = self.max.max(p(i));
        }
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            self.edge = self.edge.max(p(a).distance(p(b)));
        }
    }
}

/// The largest turn and edge over a mesh's edges, and over those along
/// which `N.L` can change sign ([`MeshShape::kink_turn`] and the rest).
#[derive(Default)]
struct EdgeMeasures {
    turn: f64,
    edge: f64,
    kink_turn: f64,
    kink_tilt: f64,
    kink_edge: f64,
}

impl EdgeMeasures {
    /// Measures the edge `along` (end to end) with its ends' normals.
    fn add(&mut self, along: DVec3, na: DVec3, nb: DVec3) {
        let length = along.length();
        self.edge = self.edge.max(length);
        let len = na.length() * nb.length();
        // A zero normal falls back to the face normal per fragment:
        // no vertex value to interpolate, treated as a full turn.
        let cos = if len > 0.0 { na.dot(nb) / len } else { -1.0 };
        let this_turn = cos.clamp(-1.0, 1.0).acos();
        self.turn = self.turn.max(this_turn);
        let tilt = na
            .normalize_or_zero()
            .dot(along)
            .abs()
            .max(nb.normalize_or_zero().dot(along).abs());
        // Rounding of a flat face's positions and normals: below
        // 1e-6 of the edge, no tilt.
        if this_turn > 1e-6 || tilt > 1e-6 * length {
            self.kink_turn = self.kink_turn.max(this_turn);
            self.kink_tilt = self.kink_tilt.max(tilt);
            self.kink_edge = self.kink_edge.max(length);
        }
    }
}

/// The bounding box of `count` positions `p` and the sphere about its
/// centre through the farthest: `(min, max, centre, radius)`, all zero for
/// none.
fn bounds(count: usize, p: &impl Fn(u32) -> DVec3) -> (DVec3, DVec3, DVec3, f64) {
    let (lo, hi) = (0..count as u32).fold(
        (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)),
        |(lo, hi), i| (lo.min(p(i)), hi.max(p(i))),
    );
    let centre = if count == 0 {
        DVec3::ZERO
    } else {
        (lo + hi) / 2.0
    };
    let radius = (0..count as u32).fold(0.0f64, |r, i| r.max(p(i).distance(centre)));
    let (min, max) = if count == 0 {
        (DVec3::ZERO, DVec3::ZERO)
    } else {
        (lo, hi)
    };
    (min, max, centre, radius)
}

/// The mean direction of `count` normals `n` (zero when they cancel out)
/// and the largest angle of any from it (pi without a mean).
fn normal_cone(count: usize, n: &impl Fn(u32) -> DVec3) -> (DVec3, f64) {
    let sum: DVec3 = (0..count as u32).map(|i| n(i).normalize_or_zero()).sum();
    let axis = sum.normalize_or_zero();
    let spread = if axis == DVec3::ZERO {
        std::f64::consts::PI
    } else {
        (0..count as u32).fold(0.0f64, |a, i| {
            a.max(n(i).normalize_or_zero().dot(axis).clamp(-1.0, 1.0).acos())
        })
    };
    (axis, spread)
}

/// `shape` in world space under `world_from_local` (largest axis scale
/// `scale`): the box around the transformed corners, the normal axis by the
/// inverse transpose (the spread kept: an estimate under shear).
pub(super) fn world_shape(
    shape: &MeshShape,
    world_from_local: &glam::DAffine3,
    scale: f64,
) -> MeshShape {
    let (lo, hi) = (shape.min, shape.max);
    let mut min = DVec3::splat(f64::MAX);
    let mut max = DVec3::splat(f64::MIN);
    for k in 0..8 {
        let corner = DVec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        );
        let p = world_from_local.transform_point3(corner);
        min = min.min(p);
        max = max.max(p);
    }
    let normal_from_local = world_from_local.matrix3.inverse().transpose();
    let facing = shape.facing.map(|g| {
        if !g.used {
            return g;
        }
        let mut min = DVec3::splat(f64::MAX);
        let mut max = DVec3::splat(f64::MIN);
        for k in 0..8 {
            let corner = DVec3::new(
                if k & 1 == 0 { g.min.x } else { g.max.x },
                if k & 2 == 0 { g.min.y } else { g.max.y },
                if k & 4 == 0 { g.min.z } else { g.max.z },
            );
            let p = world_from_local.transform_point3(corner);
            min = min.min(p);
            max = max.max(p);
        }
        FacingGroup {
            axis: (normal_from_local * g.axis).normalize_or_zero(),
            edge: g.edge * scale,
            min,
            max,
            ..g
        }
    });
    MeshShape {
        facing,
        normal_turn: shape.normal_turn,
        edge: shape.edge * scale,
        centre: world_from_local.transform_point3(shape.centre),
        radius: shape.radius * scale,
        min,
        max,
        normal_axis: (normal_from_local * shape.normal_axis).normalize_or_zero(),
        normal_spread: shape.normal_spread,
        kink_turn: shape.kink_turn,
        kink_tilt: shape.kink_tilt * scale,
        kink_edge: shape.kink_edge * scale,
    }
}

impl MeshShape {
    /// The same shape moved by `offset`.
    pub(super) fn moved_by(self, offset: DVec3) -> Self {
        Self {
            centre: self.centre + offset,
            min: self.min + offset,
            max: self.max + offset,
            facing: self.facing.map(|g| FacingGroup {
                min: g.min + offset,
                max: g.max + offset,
                ..g
            }),
            ..self
        }
    }
}
