//! Automatic shading choice: per object, Gouraud where it is both cheaper
//! than per-fragment Phong and predicted to stay within an error budget,
//! Phong elsewhere.
//!
//! Data comes from each drawable entity's [`Mesh`](crate::components::Mesh), [`PhongMaterial`](crate::components::PhongMaterial) and
//! [`GlobalTransform`](crate::components::GlobalTransform), the enabled
//! [`Light`](crate::components::Light)s and the [`ActiveView`](crate::gather::ActiveView); it
//! goes to the entity as a [`Shading`](crate::components::Shading) component with an [`AutoShaded`]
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

mod prediction;
mod shape;
mod system;

use bevy_ecs::prelude::*;

use crate::components::ShadingMethod;

pub use prediction::gouraud_error_codes;
pub use shape::{FacingGroup, MeshShape};
pub use system::{AutoShadingWork, choose_shading};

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

/// Marks a [`Shading`](crate::components::Shading) the system chose, with what it predicted.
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

    /// The fraction of the chosen objects' pixels shaded with Phong (0
    /// when they cover none).
    pub fn phong_share(&self) -> f64 {
        let all = self.gouraud_pixels + self.phong_pixels;
        if all > 0.0 {
            self.phong_pixels / all
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests;
