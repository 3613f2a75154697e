//! The renderer's outputs: [`ReferenceImage`] (final linear colours, the
//! coverage map and the discontinuity mask, with their RGBA8 conversions
//! for debugging PNGs) and [`ReferenceError`] (why a frame could not be
//! rendered).
//!
//! Where the data comes from: the frame's pixel buffer (`frame`): one
//! colour, coverage flag and mask flag per pixel. Where it goes: the image
//! tests, which hold GPU frames against it, and PNG writers.

use phong_core::mesh::MeshError;
use phong_core::texture::linear_to_srgb8;

/// The result of [`render_reference`](crate::render_reference).
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Final linear RGB per pixel, row-major top to bottom: exposure applied,
    /// tone mapped, clamped to `[0, 1]`. Background pixels hold
    /// `SceneSettings.background` (clamped, no exposure).
    pub color: Vec<[f64; 3]>,
    /// true where comparisons must skip the pixel (within 1 pixel of a
    /// discontinuity of the shaded function; see the module docs).
    pub mask: Vec<bool>,
    /// true where some geometry was drawn (not background).
    pub covered: Vec<bool>,
}

impl ReferenceImage {
    /// The colours as RGBA8 (sRGB-encoded through
    /// [`phong_core::texture::linear_to_srgb8`], alpha 255), row-major.
    pub fn to_srgb8(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.color.len() * 4);
        for c in &self.color {
            out.extend_from_slice(&[
                linear_to_srgb8(c[0]),
                linear_to_srgb8(c[1]),
                linear_to_srgb8(c[2]),
                255,
            ]);
        }
        out
    }

    /// The mask as RGBA8: white where masked, black elsewhere (for debugging
    /// PNGs).
    pub fn mask_rgba8(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.mask.len() * 4);
        for &m in &self.mask {
            let v = if m { 255 } else { 0 };
            out.extend_from_slice(&[v, v, v, 255]);
        }
        out
    }

    /// The fraction of all pixels that are masked.
    pub fn masked_fraction(&self) -> f64 {
        if self.mask.is_empty() {
            return 0.0;
        }
        self.mask.iter().filter(|&&m| m).count() as f64 / self.mask.len() as f64
    }

    /// The colour of pixel `(x, y)` (x right, y down).
    pub fn pixel(&self, x: u32, y: u32) -> [f64; 3] {
        self.color[(y * self.width + x) as usize]
    }
}

/// Why a reference frame could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// No active camera with a `GlobalTransform`.
    #[error("no active camera with a GlobalTransform in the world")]
    NoCamera,
    /// A drawn entity's mesh failed validation.
    #[error("mesh of entity {entity}: {source}")]
    Mesh {
        /// The entity, as text.
        entity: String,
        /// What is wrong with the mesh.
        source: MeshError,
    },
}
