//! Automatic shading choice: per object, Gouraud where it is both cheaper
//! than per-fragment Phong and predicted to stay within an error budget,
//! Phong elsewhere.
//!
//! Data comes from each drawable entity's [`Mesh`], [`PhongMaterial`] and
//! [`GlobalTransform`], the enabled [`Light`]s and the [`ActiveView`]; it
//! goes to the entity as a [`Shading`] component with an [`AutoShaded`]
//! marker (the renderer and the CPU reference read `Shading` as they read a
//! host's own). An entity that carries a `Shading` without the marker is the
//! host's choice and is never touched. The choice applies to every object
//! without a `Shading` of its own while an [`AutoShading`] resource exists
//! (the scene-wide default), and to each object that carries an
//! [`AutoShadingBudget`] (its own budget, with or without the resource);
//! removing the resource, or an object's budget, hands the objects it
//! covered back to the default method.
//!
//! **The prediction.** Gouraud evaluates the lights at the vertices and
//! interpolates; per-fragment Phong evaluates them at every fragment. The
//! error of linear interpolation across an edge of length `e` is at most
//! `e^2 / 8` times the second derivative of what is interpolated. Per light
//! reaching the object's bounding sphere (nearest distance `d`, attenuation
//! there `a`):
//! - diffuse, relative to its own value: `theta^2 / 8` from the normals
//!   turning by `theta` across an edge, plus `c e^2 / (8 d^2)` from the
//!   light's direction and fall-off changing along it (`c` from 1, `N.L`
//!   alone, to 6 for an inverse-square fall-off: the second derivative of
//!   `1/d^2` is `6/d^4`; weighted by the attenuation's terms at `d`); in 8-bit sRGB a relative
//!   error `r` of a value `v <= 1` moves the code by at most
//!   `255 * 0.44 * r * v^(1/2.4)` (the slope of the sRGB curve times `v`);
//! - specular: the highlight `(R.V)^n` has curvature `n` at its peak, and
//!   `R` turns by up to `2 theta + e / d` across an edge, so the error is the
//!   peak `c_s i_s a` times `min(1, n (2 theta + e/d)^2 / 8)`, in sRGB on
//!   top of the least the pixel holds, its ambient term `c_a A` (the curve
//!   is steepest on black);
//! - at the terminator `max(N.L, 0)` has a kink that no second derivative
//!   bounds: interpolating across it misses by up to a quarter of the
//!   change of `N.L` across an edge, times `c_d i_d a`, on the dark side, in
//!   sRGB on top of the pixel's ambient term. Along an edge `N.L` changes by
//!   the normals' turn plus `N.dL`, and `dL = -(dp - (dp.L) L) / dist`: on
//!   an edge where `N.L` changes sign, `|N.L|` is at most that change, so
//!   the change is at most `(theta_k + tilt / d) / (1 - e_k / d)` (and never
//!   more than `theta_k + e_k / d`), over the edges along which `N.L` can
//!   change sign at all: those whose normals turn or tilt out of the edge's
//!   plane (`tilt`, the largest `|N.(b - a)|`; about `e theta / 2` on a
//!   smooth curved surface). A flat face with its face normal has none: its
//!   `N.L` keeps the sign of the light's height above it. Counted only
//!   where the object's normals, within their spread of their mean, can
//!   face both towards and away from the light: never on a floor under a
//!   lamp;
//! - a hard range cuts a light off at `r`: a triangle across that sphere
//!   interpolates from a vertex inside (at least `r - e` away) to one
//!   outside and misses by up to the light's whole value there, `(c_d i_d
//!   N.L + c_s i_s) a(r - e)`, with `N.L` bounded from the normals' axis and
//!   spread, in sRGB on top of the ambient term (counted where the sphere
//!   crosses the bounding box). The smooth window `w = (1 - (s/r)^4)^2`
//!   adds `2 a' w' + a w'' + a w' / s` to the fall-off's second derivative
//!   along the surface (largest at the range, `32 a / r^2`): its largest
//!   over the distances the object spans, times `e^2 / 8`, summed over the
//!   lights and added to the highlight's error in sRGB on top of the
//!   ambient term (where a window ends the pixel may hold little else);
//! - a spot light's cone edge is a fall-off of its own: the diffuse term
//!   adds `(e / d)^2 / (8 w^2)` for a cone edge `w` radians wide (smooth
//!   cones: outer minus inner; exponent cones: `1 / sqrt(exponent)`).
//!
//! The diffuse errors of the lights add up (as relative errors of their
//! sum); a highlight, a terminator and a hard range's cut are each one
//! light's, at places of their own on the object: the largest counts. `theta` and `e` are the mesh's largest
//! normal turn and edge over its edges (computed once per mesh), `e` scaled
//! by the transform's largest axis.
//!
//! **The cost.** Gouraud's lights cost per vertex, Phong's per covered
//! pixel: Gouraud is chosen only where the mesh's vertices, times
//! [`AutoShading::vertex_cost`], are fewer than the pixels the object's
//! bounding sphere covers in the active view.
//!
//! **Hysteresis.** An object switches to Gouraud when its predicted error
//! is under [`AutoShading::enter`] times the budget and its vertex cost
//! under the same fraction of its pixels, and back to Phong only when the
//! error passes the budget or the cost its pixels: a flashlight sweeping
//! past does not make it flip at every step.
//!
//! **When.** The error is predicted again only when a light, the scene's
//! ambient light or the budget changed, or the object's own mesh, material
//! or transform; a view move weighs the cost against the new pixels with
//! the error the object has ([`AutoShadingWork`] counts both).
//!
//! Flat shading is not chosen: this engine evaluates it per fragment (at
//! the triangle's first vertex, with the face normal, which needs the
//! triangle), so it costs what Phong costs with more error.

use std::collections::HashMap;
use std::sync::{Arc, Weak};

use bevy_ecs::prelude::*;
use glam::DVec3;

use crate::components::{
    GlobalTransform, Light, LightKind, Mesh, MeshData, PhongMaterial, Projection, RangeWindow,
    Shading, ShadingMethod, SpotCone,
};
use crate::gather::ActiveView;

/// Turns the automatic choice on (a resource the host inserts), with its
/// budget.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct AutoShading {
    /// The largest predicted error allowed, in 8-bit sRGB codes.
    pub max_error_codes: f64,
    /// The fraction of the budget (and of the pixels, for the cost) under
    /// which an object switches to the cheaper method.
    pub enter: f64,
    /// How many fragments' lighting one vertex's costs (measured on
    /// lavapipe: a 256-segment sphere costs the same shaded either way when
    /// its vertices are about a quarter of its pixels).
    pub vertex_cost: f64,
}

impl Default for AutoShading {
    fn default() -> Self {
        Self {
            max_error_codes: 8.0,
            enter: 0.7,
            vertex_cost: 4.0,
        }
    }
}

impl AutoShading {
    /// These settings with the budget of one object.
    pub fn with_budget(self, budget: Option<&AutoShadingBudget>) -> Self {
        match budget {
            Some(b) => Self {
                max_error_codes: b.max_error_codes,
                ..self
            },
            None => self,
        }
    }
}

/// One object chosen automatically with a budget of its own (a scene file's
/// `shading: Some(Auto(...))`): applies whether or not the scene-wide
/// [`AutoShading`] resource exists, whose other settings (or their
/// defaults) it shares. A `Shading` the host put on the entity still wins.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct AutoShadingBudget {
    /// The largest predicted error allowed for this object, in 8-bit sRGB
    /// codes.
    pub max_error_codes: f64,
}

/// Marks a [`Shading`] the system chose, with what it predicted.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct AutoShaded {
    /// The method chosen.
    pub method: ShadingMethod,
    /// Predicted largest error of Gouraud shading, 8-bit sRGB codes.
    pub gouraud_error_codes: f64,
    /// Pixels the object's bounding sphere covers in the active view.
    pub pixels: f64,
    /// The mesh's vertices.
    pub vertices: usize,
}

/// The automatic choice summed over the objects it chose for: how many on
/// each method and the pixels they cover (their bounding spheres in the
/// view: an estimate, what the choice weighs). For reports and HUDs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ChoiceSummary {
    /// Objects shaded with Gouraud.
    pub gouraud_objects: usize,
    /// Objects shaded with Phong.
    pub phong_objects: usize,
    /// Pixels the Gouraud objects cover.
    pub gouraud_pixels: f64,
    /// Pixels the Phong objects cover.
    pub phong_pixels: f64,
}

impl ChoiceSummary {
    /// The summary of these choices (each entity's [`AutoShaded`]).
    pub fn of<'a>(chosen: impl IntoIterator<Item = &'a AutoShaded>) -> Self {
        let mut s = Self::default();
        for a in chosen {
            if a.method == ShadingMethod::Gouraud {
                s.gouraud_objects += 1;
                s.gouraud_pixels += a.pixels;
            } else {
                s.phong_objects += 1;
                s.phong_pixels += a.pixels;
            }
        }
        s
    }

    /// The fraction of the chosen objects' pixels shaded with Gouraud (0
    /// when they cover none).
    pub fn gouraud_share(&self) -> f64 {
        let all = self.gouraud_pixels + self.phong_pixels;
        if all > 0.0 {
            self.gouraud_pixels / all
        } else {
            0.0
        }
    }
}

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
    fn can_face(&self, at: Option<DVec3>, to: DVec3) -> bool {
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
        let mut turn = 0.0f64;
        let mut edge = 0.0f64;
        let (mut kink_turn, mut kink_tilt, mut kink_edge) = (0.0f64, 0.0f64, 0.0f64);
        let mut facing = [FacingGroup::EMPTY; 7];
        const AXES: [DVec3; 6] = [
            DVec3::X,
            DVec3::NEG_X,
            DVec3::Y,
            DVec3::NEG_Y,
            DVec3::Z,
            DVec3::NEG_Z,
        ];
        for t in mesh.indices.chunks_exact(3) {
            let normals = [n(t[0]), n(t[1]), n(t[2])].map(|v| v.normalize_or_zero());
            let lean = normals[0] + normals[1] + normals[2];
            let group = if normals.contains(&DVec3::ZERO) || lean == DVec3::ZERO {
                6
            } else {
                (0..6)
                    .max_by(|&i, &j| lean.dot(AXES[i]).total_cmp(&lean.dot(AXES[j])))
                    .expect("six axes")
            };
            let g = &mut facing[group];
            g.used = true;
            if group < 6 {
                g.axis = AXES[group];
                for v in normals {
                    g.spread = g.spread.max(v.dot(g.axis).clamp(-1.0, 1.0).acos());
                }
            } else {
                g.spread = std::f64::consts::PI;
            }
            for &i in t {
                g.min = g.min.min(p(i));
                g.max = g.max.max(p(i));
            }
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                g.edge = g.edge.max(p(a).distance(p(b)));
            }
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                let along = p(b) - p(a);
                let length = along.length();
                edge = edge.max(length);
                let (na, nb) = (n(a), n(b));
                let len = na.length() * nb.length();
                // A zero normal falls back to the face normal per fragment:
                // no vertex value to interpolate, treated as a full turn.
                let cos = if len > 0.0 { na.dot(nb) / len } else { -1.0 };
                let this_turn = cos.clamp(-1.0, 1.0).acos();
                turn = turn.max(this_turn);
                let tilt = na
                    .normalize_or_zero()
                    .dot(along)
                    .abs()
                    .max(nb.normalize_or_zero().dot(along).abs());
                // Rounding of a flat face's positions and normals: below
                // 1e-6 of the edge, no tilt.
                if this_turn > 1e-6 || tilt > 1e-6 * length {
                    kink_turn = kink_turn.max(this_turn);
                    kink_tilt = kink_tilt.max(tilt);
                    kink_edge = kink_edge.max(length);
                }
            }
        }
        let (lo, hi) = (0..mesh.positions.len() as u32).fold(
            (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)),
            |(lo, hi), i| (lo.min(p(i)), hi.max(p(i))),
        );
        let centre = if mesh.positions.is_empty() {
            DVec3::ZERO
        } else {
            (lo + hi) / 2.0
        };
        let radius =
            (0..mesh.positions.len() as u32).fold(0.0f64, |r, i| r.max(p(i).distance(centre)));
        let sum: DVec3 = (0..mesh.normals.len() as u32)
            .map(|i| n(i).normalize_or_zero())
            .sum();
        let axis = sum.normalize_or_zero();
        let spread = if axis == DVec3::ZERO {
            std::f64::consts::PI
        } else {
            (0..mesh.normals.len() as u32).fold(0.0f64, |a, i| {
                a.max(n(i).normalize_or_zero().dot(axis).clamp(-1.0, 1.0).acos())
            })
        };
        let (min, max) = if mesh.positions.is_empty() {
            (DVec3::ZERO, DVec3::ZERO)
        } else {
            (lo, hi)
        };
        Self {
            normal_turn: turn,
            edge,
            centre,
            radius,
            min,
            max,
            normal_axis: axis,
            normal_spread: spread,
            kink_turn,
            kink_tilt,
            kink_edge,
            facing,
        }
    }
}

/// `shape` in world space under `world_from_local` (largest axis scale
/// `scale`): the box around the transformed corners, the normal axis by the
/// inverse transpose (the spread kept: an estimate under shear).
fn world_shape(shape: &MeshShape, world_from_local: &glam::DAffine3, scale: f64) -> MeshShape {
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

/// Shapes of stretched objects as placed, without their translation, per
/// entity: (mesh, linear part's bits, shape).
type StretchedShapes = bevy_ecs::entity::EntityHashMap<(usize, [u64; 9], MeshShape)>;

impl MeshShape {
    /// The same shape moved by `offset`.
    fn moved_by(self, offset: DVec3) -> Self {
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

/// The sRGB encoding of a linear value in [0, 1].
fn srgb(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// The predicted largest error of Gouraud shading against per-fragment
/// Phong, in 8-bit sRGB codes, for an object of `shape` (edge already in
/// world units, `centre` and `radius` in world space) with `material` under
/// `lights` (each with its world position) and the ambient light `ambient`
/// (`A`, the largest channel).
pub fn gouraud_error_codes(
    shape: &MeshShape,
    material: &PhongMaterial,
    lights: &[(Light, DVec3)],
    ambient: f64,
) -> f64 {
    let max3 = |v: glam::Vec3| v.max_element().max(0.0) as f64;
    let (c_d, c_s) = (max3(material.diffuse), max3(material.specular));
    let n = (material.shininess as f64).max(1.0);
    let theta = shape.normal_turn;
    let e = shape.edge;
    let corners: [DVec3; 8] = std::array::from_fn(|k| {
        DVec3::new(
            if k & 1 == 0 { shape.min.x } else { shape.max.x },
            if k & 2 == 0 { shape.min.y } else { shape.max.y },
            if k & 4 == 0 { shape.min.z } else { shape.max.z },
        )
    });
    let half_pi = std::f64::consts::FRAC_PI_2;
    let spread = shape.normal_spread;
    let mut diffuse_value = 0.0;
    let mut diffuse_codes = 0.0;
    let mut specular = 0.0;
    // The smooth windows' bends, absolute (see below).
    let mut window = 0.0;
    // One light's error at a place of its own on the object: the largest
    // of a terminator's kink and a hard range's step.
    let mut local = 0.0f64;
    for (light, at) in lights {
        if !light.enabled {
            continue;
        }
        // The longest edge among the triangles that can face this light
        // (all of them under a two-sided material, which lights its back
        // faces too); none can: the light adds nothing to the object in
        // either method.
        let e = if material.two_sided {
            e
        } else {
            let (from, to) = match light.kind {
                LightKind::Directional { direction } => (None, -direction.as_dvec3()),
                _ => (Some(*at), DVec3::ZERO),
            };
            let facing = shape
                .facing
                .iter()
                .filter(|g| g.can_face(from, to))
                .map(|g| g.edge)
                .reduce(f64::max);
            match facing {
                Some(edge) => edge,
                None => continue,
            }
        };
        let k = light.attenuation;
        let (kc, kl, kq) = (k.constant as f64, k.linear as f64, k.quadratic as f64);
        let attenuation_at = |d: f64| (1.0 / (kc + kl * d + kq * d * d).max(1e-4)).min(1e4);
        // `curvature`: the second derivative of the light's fall-off along
        // the surface, relative, times d^2: 1 from N.L alone, up to 6 from
        // the inverse square.
        let (d, att, curvature) = match light.kind {
            LightKind::Directional { .. } => (f64::INFINITY, 1.0, 0.0),
            _ => {
                // The nearest point of the bounding box (world axes).
                let d = (*at - at.clamp(shape.min, shape.max)).length().max(1e-3);
                if let Some(r) = light.range
                    && d > r.radius as f64
                {
                    continue;
                }
                let denominator = (kc + kl * d + kq * d * d).max(1e-4);
                let curvature = 1.0 + (2.0 * kl * d + 6.0 * kq * d * d) / denominator;
                (d, attenuation_at(d), curvature)
            }
        };
        let step = if d.is_finite() { e / d } else { 0.0 };
        let mut relative = theta * theta / 8.0 + curvature * step * step / 8.0;
        if let LightKind::Spot { cone, .. } = light.kind {
            let width = match cone {
                SpotCone::Smooth { inner, outer } => (outer - inner).max(1e-3) as f64,
                SpotCone::Exponent { exponent, .. } => 1.0 / (exponent as f64).max(1.0).sqrt(),
            };
            relative += step * step / (8.0 * width * width);
        }
        let value = c_d * max3(light.diffuse) * att;
        diffuse_value += value;
        diffuse_codes += relative * value;
        // The directions to the light from the object (from its bounding
        // box's corners), as angles from the normals' axis.
        let angles: Vec<f64> = if d.is_finite() {
            corners
                .iter()
                .map(|c| {
                    let to = (*at - *c).normalize_or_zero();
                    to.dot(shape.normal_axis).clamp(-1.0, 1.0).acos()
                })
                .collect()
        } else if let LightKind::Directional { direction } = light.kind {
            let to = -direction.as_dvec3().normalize_or_zero();
            vec![to.dot(shape.normal_axis).clamp(-1.0, 1.0).acos()]
        } else {
            vec![half_pi]
        };
        if let Some(range) = light.range
            && d.is_finite()
        {
            let r = range.radius as f64;
            // The farthest point of the bounding box.
            let far = corners.iter().fold(0.0f64, |f, c| f.max(at.distance(*c)));
            match range.window {
                // The window `w = (1 - (s/r)^4)^2` adds `2 a' w' + a w''
                // + a w' s''` to the second derivative of the fall-off
                // `a w` along the surface (`s''`, the distance's own bend,
                // at most `1 / s`): its largest over the distances the
                // object spans, `d` to the nearer of its far corner and
                // `r` (64 samples of a smooth function), times `e^2 / 8`,
                // an absolute error that sits where the window ends and the
                // pixel may hold no more than its ambient term.
                RangeWindow::Smooth => {
                    let end = far.min(r).max(d);
                    let bend = (0..=64).fold(0.0f64, |b, i| {
                        let s = d + (end - d) * i as f64 / 64.0;
                        let x = s / r;
                        let w1 = -8.0 * x.powi(3) * (1.0 - x.powi(4)) / r;
                        let w2 = (-24.0 * x * x + 56.0 * x.powi(6)) / (r * r);
                        let a = attenuation_at(s);
                        let a1 = (kl + 2.0 * kq * s) * a * a;
                        b.max(2.0 * a1 * w1.abs() + a * w2.abs() + a * w1.abs() / s)
                    });
                    window += c_d * max3(light.diffuse) * bend * e * e / 8.0;
                }
                // A hard range cuts the light off at r: a triangle across
                // that sphere interpolates from a vertex inside (at least
                // r - e away) to one outside, missing by up to the light's
                // whole value there.
                RangeWindow::Hard => {
                    if far > r {
                        let reach = d.max(r - e);
                        let n_dot_l = if shape.normal_axis == DVec3::ZERO {
                            1.0
                        } else {
                            // Over the object, N.L <= cos(angle to the axis
                            // minus the spread), and the cosine of the angle
                            // to the axis at a distance from `reach` to `r`
                            // (where the cut is) is at most the light's
                            // height above the object along the axis over
                            // that distance: over `reach` for a light above,
                            // over `r` for one below.
                            let height = corners
                                .iter()
                                .fold(f64::MIN, |h, c| h.max(shape.normal_axis.dot(*at - *c)));
                            let over = if height >= 0.0 { reach } else { r };
                            let angle = (height / over).clamp(-1.0, 1.0).acos();
                            (angle - spread).max(0.0).cos().max(0.0)
                        };
                        let lit = if n_dot_l > 0.0 { 1.0 } else { 0.0 };
                        let cut = (c_d * max3(light.diffuse) * n_dot_l
                            + c_s * max3(light.specular) * lit)
                            * attenuation_at(reach);
                        local = local.max(cut);
                    }
                }
            }
        }
        // The kink only where some normal can face away from the light and
        // some towards it: every normal lies within the spread of the
        // normals' axis, so none can unless the directions to the light
        // come within the spread of the axis's great circle.
        let all_facing = angles.iter().all(|&a| a < half_pi - spread);
        let all_away = angles.iter().all(|&a| a > half_pi + spread);
        let crosses = shape.normal_axis == DVec3::ZERO || !(all_facing || all_away);
        if crosses && shape.kink_edge > 0.0 {
            // Across an edge, N.L changes by the normal's turn plus N.dL,
            // and dL = -(dp - (dp.L) L) / dist: N.dL is at most
            // (|N.dp| + |dp| |N.L|) / d, where |N.dp| is the edge's tilt
            // (over cos(turn / 2) for the interpolated normal) and |N.L|,
            // on an edge where N.L changes sign, at most its change. So
            // the change is at most (turn + tilt / d) / (1 - e / d), and
            // never more than turn + e / d.
            let turn = shape.kink_turn;
            let edge = shape.kink_edge;
            let mut change = turn + if d.is_finite() { edge / d } else { 0.0 };
            if edge < d && turn < std::f64::consts::PI {
                let tilt = shape.kink_tilt / (turn / 2.0).cos();
                let tilt_step = if d.is_finite() { tilt / d } else { 0.0 };
                change = change.min((turn + tilt_step) / (1.0 - edge / d));
            }
            local = local.max(value * change.min(2.0) / 4.0);
        }
        let turn = 2.0 * theta + step;
        specular = f64::max(
            specular,
            c_s * max3(light.specular) * att * (n * turn * turn / 8.0).min(1.0),
        );
    }
    // Relative diffuse error r of a value v: 255 * 0.44 * r * v^(1/2.4) at
    // most; the lights' errors add up (as relative errors of their sum).
    let v = diffuse_value.min(1.0);
    let relative = if diffuse_value > 0.0 {
        diffuse_codes / diffuse_value
    } else {
        0.0
    };
    let floor = (max3(material.ambient) * ambient).min(1.0);
    let on_floor = |x: f64| 255.0 * (srgb(floor + x) - srgb(floor));
    (255.0 * 0.44 * relative * v.powf(1.0 / 2.4) + on_floor(specular + window)).max(on_floor(local))
}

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
    let idle = |work: Option<ResMut<AutoShadingWork>>| {
        if let Some(mut w) = work {
            w.set_if_neq(AutoShadingWork::default());
        }
    };
    // Objects whose budget went away: theirs is the scene-wide choice now,
    // or none (handed back below).
    let removed_budget = removed_budgets.read().count() > 0;
    if auto.is_none() {
        // Off for every object without a budget of its own: hand their
        // chosen methods back.
        for (e, own_budget) in &marked {
            if !own_budget {
                commands.entity(e).remove::<(Shading, AutoShaded)>();
            }
        }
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
    let all_lights: Vec<(Light, DVec3)> = lights
        .iter()
        .filter(|(l, _)| l.enabled)
        .map(|(l, g)| (Light::clone(&l), g.0.translation))
        .collect();
    // A = scene ambient + every enabled light's i_a (compared by value: a
    // removed SceneSettings changes it too).
    let ambient = scene
        .as_ref()
        .map_or(0.0, |s| s.ambient.max_element() as f64)
        + all_lights
            .iter()
            .map(|(l, _)| l.ambient.max_element() as f64)
            .sum::<f64>();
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
    let mut done = AutoShadingWork::default();
    shapes.retain(|_, (w, _)| w.strong_count() > 0);
    stretched.retain(|e, _| objects.contains(*e));
    for (e, mesh, material, global, shading, chosen, own_budget) in &objects {
        if shading.is_some() && chosen.is_none() {
            continue; // the host's own choice
        }
        if scene_wide.is_none() && own_budget.is_none() {
            continue; // not covered (handed back above)
        }
        let auto = defaults.with_budget(own_budget.as_deref());
        let budget = auto.max_error_codes;
        let predict = lighting_changed
            || removed_budget
            || chosen.is_none()
            || own_budget.as_ref().is_some_and(|b| b.is_changed())
            || mesh.is_changed()
            || material.is_changed()
            || global.is_changed();
        if !predict && !view_changed {
            continue;
        }
        let key = Arc::as_ptr(&mesh.0) as usize;
        let shape = shapes
            .entry(key)
            .or_insert_with(|| (Arc::downgrade(&mesh.0), MeshShape::of(&mesh.0)))
            .1;
        let (scale, least) = global.axis_scales();
        // A uniform scale keeps the mesh's angles: its measured shape
        // scaled; a stretched one is measured as placed.
        // (Measured once per mesh and linear part: a moving light or view
        // re-evaluates it without walking its edges again.)
        let world = if scale - least <= 1e-6 * scale {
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
        };
        let error = match chosen {
            Some(c) if !predict => {
                done.costed += 1;
                c.gouraud_error_codes
            }
            _ => {
                done.predicted += 1;
                gouraud_error_codes(&world, &material, &all_lights, ambient)
            }
        };
        let covered = pixels(view, world.centre, world.radius);
        let vertices = mesh.0.positions.len();
        let cost = vertices as f64 * auto.vertex_cost;
        let now = chosen.map_or(ShadingMethod::Phong, |c| c.method);
        let method = if now == ShadingMethod::Gouraud {
            if error > budget || cost > covered {
                ShadingMethod::Phong
            } else {
                ShadingMethod::Gouraud
            }
        } else if error <= auto.enter * budget && cost <= auto.enter * covered {
            ShadingMethod::Gouraud
        } else {
            ShadingMethod::Phong
        };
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
    if let Some(mut w) = work {
        w.set_if_neq(done);
    } else {
        commands.insert_resource(done);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh;

    fn material(specular: f32, shininess: f32) -> PhongMaterial {
        PhongMaterial {
            diffuse: glam::Vec3::splat(0.7),
            specular: glam::Vec3::splat(specular),
            shininess,
            ..Default::default()
        }
    }

    fn at_distance(shape: MeshShape, d: f64) -> (MeshShape, Vec<(Light, DVec3)>) {
        let light = Light::point();
        (
            shape,
            vec![(light, shape.centre + DVec3::Y * (shape.radius + d))],
        )
    }

    #[test]
    fn a_sphere_s_shape_is_its_tessellation() {
        let coarse = MeshShape::of(&mesh::uv_sphere(1.0, 8, 4));
        let fine = MeshShape::of(&mesh::uv_sphere(1.0, 64, 32));
        // 8 segments, 4 rings: 45 degrees between neighbouring normals
        // around and along, more across a quad's diagonal; 64 x 32: about
        // 5.6 degrees, 8 across the diagonal.
        assert!((0.78..1.1).contains(&coarse.normal_turn), "{coarse:?}");
        assert!(
            (0.09..0.16).contains(&fine.normal_turn) && fine.edge < 0.15,
            "{fine:?}"
        );
        assert!((coarse.radius - 1.0).abs() < 1e-6, "{coarse:?}");
        // A cube's faces are flat: no turn across an edge of one face.
        assert_eq!(MeshShape::of(&mesh::cube(1.0)).normal_turn, 0.0);
    }

    #[test]
    fn the_error_falls_with_tessellation_and_distance_and_rises_with_gloss() {
        let err = |segments: u32, d: f64, spec: f32, n: f32| {
            let (s, l) = at_distance(
                MeshShape::of(&mesh::uv_sphere(0.5, segments, segments / 2)),
                d,
            );
            gouraud_error_codes(&s, &material(spec, n), &l, 0.0)
        };
        assert!(err(64, 2.0, 0.1, 8.0) < err(16, 2.0, 0.1, 8.0));
        assert!(err(64, 8.0, 0.1, 8.0) < err(64, 1.0, 0.1, 8.0));
        assert!(err(64, 2.0, 0.9, 128.0) > err(64, 2.0, 0.1, 8.0));
        // A dense matte sphere under a distant light in a lit room: within
        // 8 codes (on black its terminator is not); a coarse glossy one
        // under a near light: far outside.
        let lit_room = |segments: u32, d: f64| {
            let (s, l) = at_distance(
                MeshShape::of(&mesh::uv_sphere(0.5, segments, segments / 2)),
                d,
            );
            gouraud_error_codes(&s, &material(0.05, 8.0), &l, 0.1)
        };
        assert!(lit_room(128, 4.0) < 8.0, "{}", lit_room(128, 4.0));
        assert!(err(128, 4.0, 0.05, 8.0) > lit_room(128, 4.0));
        assert!(err(8, 0.5, 0.9, 64.0) > 40.0, "{}", err(8, 0.5, 0.9, 64.0));
    }

    #[test]
    fn a_floor_under_a_lamp_has_no_terminator_and_a_sphere_has_one() {
        let floor = MeshShape::of(&mesh::plane(4.0, 8));
        assert_eq!(floor.normal_spread, 0.0);
        let above = vec![(Light::point(), DVec3::new(0.0, 2.0, 0.0))];
        let m = material(0.0, 8.0);
        let flat = gouraud_error_codes(&floor, &m, &above, 0.1);
        // Distance 2 m above the floor (not 0 from its bounding sphere):
        // the fall-off term alone, a code or two.
        assert!(flat < 3.0, "{flat}");
        let ball = MeshShape::of(&mesh::uv_sphere(2.0, 8, 4));
        assert!(ball.normal_spread > 3.0);
        assert!(gouraud_error_codes(&ball, &m, &above, 0.1) > flat);
    }

    #[test]
    fn only_curved_edges_can_carry_a_terminator() {
        // A cube's faces are flat with their face normals: no edge along
        // which N.L can change sign.
        let cube = MeshShape::of(&mesh::cube(0.8));
        assert_eq!(
            (cube.kink_turn, cube.kink_tilt, cube.kink_edge),
            (0.0, 0.0, 0.0)
        );
        assert_eq!(MeshShape::of(&mesh::plane(12.0, 24)).kink_edge, 0.0);
        // A pillar: the side's edges (its quads' diagonal, 0.254 m), not
        // the caps' flat fans (0.35 m from rim to centre).
        let pillar = MeshShape::of(&mesh::cylinder(0.35, 4.0, 48, 16));
        let side =
            (0.25f64.powi(2) + (2.0 * 0.35 * (std::f64::consts::PI / 48.0).sin()).powi(2)).sqrt();
        assert!((pillar.edge - 0.35).abs() < 1e-6, "{pillar:?}");
        assert!((pillar.kink_edge - side).abs() < 1e-6, "{pillar:?}");
        assert!((pillar.kink_turn - std::f64::consts::TAU / 48.0).abs() < 1e-6);
        // On a circle of radius R an edge of length e leaves its normals'
        // plane by e sin(turn / 2): the around edge, 0.046 m x 0.065.
        let around = 2.0 * 0.35 * (std::f64::consts::PI / 48.0).sin();
        let tilt = around * (std::f64::consts::PI / 48.0).sin();
        assert!((pillar.kink_tilt - tilt).abs() < 1e-6, "{pillar:?} {tilt}");
    }

    #[test]
    fn a_light_counts_only_the_triangles_that_can_face_it() {
        // A pillar 4 m tall: its top cap (+Y, the 0.35 m fan edges) cannot
        // face a lamp beside it below the top, nor the bottom cap (-Y); the
        // side's groups (+-X, +-Z) can, with their 0.254 m edges.
        let pillar = MeshShape::of(&mesh::cylinder(0.35, 4.0, 48, 16));
        let at = DVec3::new(1.5, 0.6, 0.0);
        let beside = Some(at);
        let [px, nx, py, ny, pz, nz, zero] = pillar.facing;
        assert!(!zero.used);
        assert!((py.edge - 0.35).abs() < 1e-6 && py.spread < 1e-6, "{py:?}");
        assert!(!py.can_face(beside, DVec3::ZERO) && !ny.can_face(beside, DVec3::ZERO));
        assert!(py.can_face(Some(DVec3::new(0.0, 3.0, 0.0)), DVec3::ZERO));
        for side in [px, nx, pz, nz] {
            assert!(
                side.edge < 0.26 && side.can_face(beside, DVec3::ZERO),
                "{side:?}"
            );
        }
        // The prediction with the lamp beside uses the side's edges; a
        // two-sided material lights the caps' back faces, so their longer
        // edges count and the error is larger.
        let m = material(0.1, 12.0);
        let lamp = vec![(Light::point(), at)];
        let one_sided = gouraud_error_codes(&pillar, &m, &lamp, 0.05);
        let two_sided = PhongMaterial {
            two_sided: true,
            ..m.clone()
        };
        let both = gouraud_error_codes(&pillar, &two_sided, &lamp, 0.05);
        assert!(both > one_sided, "{both} vs {one_sided}");
        // A directional light from below faces only the bottom cap and
        // the sides.
        assert!(ny.can_face(None, DVec3::NEG_Y) && !py.can_face(None, DVec3::NEG_Y));
    }

    #[test]
    fn a_flat_box_has_no_terminator_term_and_a_hard_range_has_a_cut() {
        // One lamp beside a crate: its faces face both ways, but flat
        // faces carry no kink, so the error is the fall-off's alone.
        let crate_ = MeshShape::of(&mesh::cube(0.8));
        let m = material(0.0, 8.0);
        let lamp = |range: Option<(f32, crate::components::RangeWindow)>| {
            let mut l = Light::point();
            l.range =
                range.map(|(radius, window)| crate::components::LightRange { radius, window });
            vec![(l, DVec3::new(2.0, 0.0, 0.0))]
        };
        let plain = gouraud_error_codes(&crate_, &m, &lamp(None), 0.1);
        let mut sphere_like = crate_;
        sphere_like.kink_turn = 0.3;
        sphere_like.kink_edge = crate_.edge;
        assert!(
            gouraud_error_codes(&sphere_like, &m, &lamp(None), 0.1) > plain,
            "the kink counts only with curved edges"
        );
        // A hard range through the box (1.6 to 2.4 m away): the cut, far
        // over the fall-off's error; wholly inside (r = 10): no cut; a
        // smooth window ending there bends the light as steeply as a cut
        // across these 1.1 m faces (its error, on top of the ambient term,
        // is no smaller: the floor test in tests/ has a window many edges
        // wide).
        use crate::components::RangeWindow::{Hard, Smooth};
        let cut = gouraud_error_codes(&crate_, &m, &lamp(Some((2.0, Hard))), 0.1);
        assert!(cut > plain + 10.0, "{cut} vs {plain}");
        let inside = gouraud_error_codes(&crate_, &m, &lamp(Some((10.0, Hard))), 0.1);
        assert!((inside - plain).abs() < 1e-9, "{inside} vs {plain}");
        let smooth = gouraud_error_codes(&crate_, &m, &lamp(Some((2.0, Smooth))), 0.1);
        assert!(smooth > plain + 10.0, "{plain} {smooth} {cut}");
    }

    #[test]
    fn lights_out_of_range_or_disabled_add_nothing() {
        let shape = MeshShape::of(&mesh::uv_sphere(0.5, 8, 4));
        let mut far = Light::point();
        far.range = Some(crate::components::LightRange {
            radius: 1.0,
            window: crate::components::RangeWindow::Hard,
        });
        let mut off = Light::point();
        off.enabled = false;
        let m = material(0.9, 64.0);
        let lights = vec![
            (far, DVec3::new(0.0, 5.0, 0.0)),
            (off, DVec3::new(0.0, 1.0, 0.0)),
        ];
        assert_eq!(gouraud_error_codes(&shape, &m, &lights, 0.02), 0.0);
    }
}
