//! The frame's pixel buffer: per pixel ([`Px`]) the nearest opaque
//! fragment and its depth, the colour so far, the stack of fragments drawn
//! there ([`Layer`]) and whether the pixel is already masked.
//!
//! Where the data comes from: the passes of `frame` (depth tests in
//! `raster`, colours and layers from `fragment`). Where it goes: the mask
//! passes of `mask`, which compare the stacks of neighbouring pixels, and
//! the [`crate::ReferenceImage`] the frame returns.

use glam::DVec3;

/// "No object / triangle".
pub(crate) const NONE: u32 = u32::MAX;

/// One fragment in a pixel's stack (opaque first, then blended ones in draw
/// order), for the discontinuity mask.
#[derive(Clone, Debug)]
pub(crate) struct Layer {
    pub(crate) obj: u32,
    pub(crate) tri: u32,
    pub(crate) back: bool,
    pub(crate) bits: Vec<u64>,
}

/// One pixel of the frame: its nearest opaque fragment, its colour so far,
/// its fragment stack and whether it is already masked.
#[derive(Clone)]
pub(crate) struct Px {
    pub(crate) depth: f64,
    pub(crate) obj: u32,
    pub(crate) tri: u32,
    /// Largest depth of an alpha-masked fragment near its cutoff.
    pub(crate) cut_depth: f64,
    pub(crate) color: DVec3,
    pub(crate) layers: Vec<Layer>,
    pub(crate) marked: bool,
}
