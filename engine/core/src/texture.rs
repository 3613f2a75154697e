//! Texture decoding (under `image::Limits`), sRGB transfer functions, and
//! mip chains generated in linear space.
//!
//! Data comes from image files named by scene files (or from generators in
//! tests); it goes into [`TextureData`] held by materials, then to the GPU
//! upload (`phong_render`) and the CPU reference's sampler, which both use
//! the mip chain built here.

use std::path::Path;

use thiserror::Error;

use crate::components::TextureData;

/// Largest accepted texture edge, texels.
pub const MAX_TEXTURE_EDGE: u32 = 8192;
/// Largest accepted decoder allocation, bytes.
pub const MAX_TEXTURE_ALLOC: u64 = 512 << 20;
/// Largest image file read (only regular files are read).
pub const MAX_TEXTURE_FILE_BYTES: u64 = 256 << 20;

/// A texture that could not be loaded.
#[derive(Debug, Error)]
pub enum TextureError {
    /// The file could not be read: missing, not a regular file, or larger
    /// than [`MAX_TEXTURE_FILE_BYTES`].
    #[error("texture `{path}`: cannot read file: {source}")]
    Io {
        /// The path.
        path: String,
        /// Why.
        source: crate::files::FileError,
    },
    /// The file could not be decoded (or exceeds the limits).
    #[error("texture `{path}`: cannot decode image: {message}")]
    Decode {
        /// The path.
        path: String,
        /// Why.
        message: String,
    },
}

/// Decodes an image file to RGBA8 under [`MAX_TEXTURE_EDGE`] and
/// [`MAX_TEXTURE_ALLOC`], so a header claiming huge dimensions is an error,
/// not an allocation.
pub fn load_texture(path: &Path) -> Result<TextureData, TextureError> {
    let label = path.display().to_string();
    let bytes = crate::files::read_regular(path, MAX_TEXTURE_FILE_BYTES).map_err(|source| {
        TextureError::Io {
            path: label.clone(),
            source,
        }
    })?;
    decode_texture(&bytes, &label)
}

/// Decodes in-memory image bytes (format guessed from the content).
pub fn decode_texture(bytes: &[u8], label: &str) -> Result<TextureData, TextureError> {
    let err = |message: String| TextureError::Decode {
        path: label.to_string(),
        message,
    };
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| err(e.to_string()))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_EDGE);
    limits.max_image_height = Some(MAX_TEXTURE_EDGE);
    limits.max_alloc = Some(MAX_TEXTURE_ALLOC);
    reader.limits(limits);
    let img = reader.decode().map_err(|e| err(e.to_string()))?;
    let rgba = img.to_rgba8();
    let (width, height) = rgba.dimensions();
    if width == 0 || height == 0 {
        return Err(err("image has zero size".into()));
    }
    Ok(TextureData {
        label: label.to_string(),
        width,
        height,
        rgba8: rgba.into_raw(),
    })
}

/// sRGB electro-optical transfer: encoded `[0, 1]` -> linear.
pub fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear `[0, 1]` -> sRGB-encoded.
pub fn linear_to_srgb(c: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Linear `[0, 1]` -> nearest 8-bit sRGB code.
pub fn linear_to_srgb8(c: f64) -> u8 {
    (linear_to_srgb(c) * 255.0).round() as u8
}

/// One level of a mip chain.
#[derive(Clone, Debug, PartialEq)]
pub struct MipLevel {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// RGBA8 in the texture's own encoding.
    pub rgba8: Vec<u8>,
}

/// The full mip chain down to 1x1. Each level is a 2x2 box filter of the
/// previous one (odd edges clamp), done in linear space when `srgb` (decode,
/// average, encode) and directly otherwise. Alpha is always linear.
pub fn mip_chain(tex: &TextureData, srgb: bool) -> Vec<MipLevel> {
    let mut levels = vec![MipLevel {
        width: tex.width,
        height: tex.height,
        rgba8: tex.rgba8.clone(),
    }];
    let decode: Vec<f64> = (0..256)
        .map(|i| {
            let c = i as f64 / 255.0;
            if srgb { srgb_to_linear(c) } else { c }
        })
        .collect();
    while let Some(prev) = levels.last().filter(|l| l.width > 1 || l.height > 1) {
        let w = (prev.width / 2).max(1);
        let h = (prev.height / 2).max(1);
        let mut out = Vec::with_capacity((w * h * 4) as usize);
        for y in 0..h {
            for x in 0..w {
                for c in 0..4 {
                    let mut sum = 0.0;
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let sx = (2 * x + dx).min(prev.width - 1);
                        let sy = (2 * y + dy).min(prev.height - 1);
                        let v = prev.rgba8[((sy * prev.width + sx) * 4 + c) as usize];
                        sum += if c == 3 {
                            v as f64 / 255.0
                        } else {
                            decode[v as usize]
                        };
                    }
                    let avg = sum / 4.0;
                    let enc = if c != 3 && srgb {
                        linear_to_srgb(avg)
                    } else {
                        avg
                    };
                    out.push((enc * 255.0).round().clamp(0.0, 255.0) as u8);
                }
            }
        }
        levels.push(MipLevel {
            width: w,
            height: h,
            rgba8: out,
        });
    }
    levels
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trips_every_code() {
        for i in 0..=255u8 {
            assert_eq!(linear_to_srgb8(srgb_to_linear(i as f64 / 255.0)), i);
        }
    }

    #[test]
    fn mips_average_in_linear_space() {
        // A black/white checker: its sRGB mip is linear 0.5 -> code 188, not 128.
        let tex = TextureData {
            label: "checker".into(),
            width: 2,
            height: 2,
            rgba8: vec![
                0, 0, 0, 255, 255, 255, 255, 255, 255, 255, 255, 255, 0, 0, 0, 255,
            ],
        };
        let srgb = mip_chain(&tex, true);
        assert_eq!(srgb.len(), 2);
        assert_eq!(&srgb[1].rgba8, &[188, 188, 188, 255]);
        let linear = mip_chain(&tex, false);
        assert_eq!(&linear[1].rgba8, &[128, 128, 128, 255]);
    }

    #[test]
    fn huge_header_is_an_error_not_an_allocation() {
        // A PNG header claiming 100000 x 100000 pixels.
        let mut png = Vec::new();
        png.extend_from_slice(b"\x89PNG\r\n\x1a\n");
        let mut ihdr = Vec::new();
        ihdr.extend_from_slice(&100_000u32.to_be_bytes());
        ihdr.extend_from_slice(&100_000u32.to_be_bytes());
        ihdr.extend_from_slice(&[8, 6, 0, 0, 0]);
        png.extend_from_slice(&(ihdr.len() as u32).to_be_bytes());
        png.extend_from_slice(b"IHDR");
        png.extend_from_slice(&ihdr);
        png.extend_from_slice(&[0, 0, 0, 0]);
        let e = decode_texture(&png, "huge.png").unwrap_err();
        assert!(e.to_string().contains("huge.png"), "{e}");
    }
}
