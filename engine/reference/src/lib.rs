//! CPU reference renderer (f64): the accuracy oracle that GPU frames are
//! compared against.
//!
//! Where the data comes from: the ECS [`World`]: the active camera (through
//! [`View::from_world`]), every entity with [`Mesh`], [`PhongMaterial`] and
//! [`GlobalTransform`], every enabled [`Light`] with a [`GlobalTransform`],
//! and the [`SceneSettings`] resource. Transforms are read as they are (the
//! caller runs propagation first). Where it goes: a [`ReferenceImage`] of
//! final linear colours, a coverage map and a discontinuity mask, used by the
//! image tests (and written to PNG for debugging with
//! [`ReferenceImage::to_srgb8`] and [`ReferenceImage::mask_rgba8`]).
//!
//! The renderer follows the lighting model of `docs/lighting-model.md`
//! directly, in f64 throughout; it shares no code with the shaders. It
//! rasterises with the same conventions as the GPU pass: homogeneous near/far
//! clipping with reversed depth, pixel centres at `(i + 0.5, j + 0.5)`, a
//! top-left-style tie rule on shared edges, depth test "greater" (ties keep
//! the first fragment drawn), perspective-correct interpolation, back-face
//! culling by NDC winding (flipped for mirrored transforms), opaque and
//! alpha-masked objects in entity order, then blended objects sorted back to
//! front.
//!
//! ## Shading methods
//! Each object is shaded with [`effective_shading`] of the [`RenderSettings`]
//! resource and its [`Shading`] component ([`render_reference_with`] can
//! force one method for all). Phong evaluates the model per fragment.
//! Gouraud evaluates the light-only sums `D = sum_m D_m` and `S = sum_m S_m`
//! at each vertex (vertex normal, the material's shininess n, both sides for
//! two-sided materials) and interpolates them perspective-correctly; flat
//! evaluates them once per triangle at its first vertex (index order, the
//! WebGPU provoking vertex) with the face normal. Both then combine them per
//! fragment with the maps: `emission*tex_e + c_a'*A + c_d'*D + c_s'*S`.
//!
//! ## The discontinuity mask
//! A GPU rasteriser snaps vertices to a sub-pixel grid, so a pixel centre that
//! lies within a fraction of a pixel of a place where the shaded function is
//! discontinuous may land on either side. [`ReferenceImage::mask`] marks the
//! pixels that comparisons must skip:
//! - both pixels of every 8-neighbour pair whose fragment stacks differ: a
//!   different number of fragments (geometry vs background, blended
//!   coverage), a different object or facing, two triangles of one object
//!   that share no vertex (self-occlusion, interpenetration), or a different
//!   discrete lighting state (inside/outside an exponent spot cone, inside or
//!   beyond a hard range, either side of the specular gate `N.L > 1e-4`)
//!   where that state changes the colour by more than [`JUMP_EPS`] (Phong
//!   only: Gouraud and flat lighting has no per-pixel states);
//! - every pixel within [`EDGE_RADIUS`] pixels of a drawn triangle edge that
//!   is not shared (by vertex indices, with the same facing) with exactly one
//!   other drawn triangle of the same object: creases, UV seams, silhouettes
//!   and mesh borders, where attributes need not be continuous; for
//!   flat-shaded objects, every drawn triangle edge;
//! - pixels where an alpha-masked fragment lies within [`ALPHA_EPS`] of its
//!   cutoff and is not hidden by nearer geometry, and pixels where the
//!   interpolated normal is almost zero (its direction is ill-conditioned;
//!   Phong only).
//!
//! [`World`]: bevy_ecs::world::World
//! [`View::from_world`]: phong_core::view::View::from_world
//! [`Mesh`]: phong_core::components::Mesh
//! [`PhongMaterial`]: phong_core::components::PhongMaterial
//! [`GlobalTransform`]: phong_core::components::GlobalTransform
//! [`Light`]: phong_core::components::Light
//! [`SceneSettings`]: phong_core::components::SceneSettings
//! [`RenderSettings`]: phong_core::components::RenderSettings
//! [`Shading`]: phong_core::components::Shading
//! [`effective_shading`]: phong_core::components::effective_shading

#![deny(missing_docs)]

mod fragment;
mod frame;
mod image;
mod mask;
mod objects;
mod pixels;
mod raster;
mod scene;
mod shading;
#[cfg(test)]
mod tests;
mod textures;

pub use frame::{render_reference, render_reference_with};
pub use image::{ReferenceError, ReferenceImage};
pub use phong_core::light_model::{ATTENUATION_FLOOR, SPEC_GATE};

/// A discrete lighting state (cone, hard range, specular gate) enters the
/// mask only where flipping it changes a channel of the exposed colour by more
/// than this.
pub const JUMP_EPS: f64 = 1.0 / 2048.0;
/// Alpha-masked fragments this close to their cutoff are masked (GPU texture
/// filtering is not exact).
pub const ALPHA_EPS: f64 = 2.0 / 255.0;
/// Pixels whose centre is within this many pixels of a discontinuity edge are
/// masked (more than the sqrt(2) reach of an 8-neighbour pair).
pub const EDGE_RADIUS: f64 = 1.5;
