//! Image comparison: mean and max absolute error (8-bit), PSNR and FLIP
//! mean (NVIDIA's perceptual metric via `nv-flip`), optionally skipping
//! masked pixels.
//!
//! Data comes from GPU read-backs, reference images or PNG files; it goes
//! to tests (as assertions) and to the `compare` command (as a report).

use thiserror::Error;

/// Error statistics over lit interior pixels (see [`lit_interior_error`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LitError {
    /// Mean absolute channel error, 8-bit codes.
    pub mean: f64,
    /// 99th percentile of the absolute channel error, 8-bit codes.
    pub p99: u8,
    /// Largest absolute channel error, 8-bit codes.
    pub max: u8,
    /// Pixels compared.
    pub pixels: usize,
}

/// Compares an sRGB8 frame with a reference on its lit interior pixels:
/// pixels whose 3x3 neighbourhood is covered and unmasked in the reference
/// (no silhouettes, no discontinuities) and whose reference colour is above
/// 8/255 in some channel (lit). `None` when no pixel qualifies. The lightmap
/// tests and the density benchmark measure this.
pub fn lit_interior_error(
    frame_rgba8: &[u8],
    reference: &phong_engine::reference::ReferenceImage,
) -> Option<LitError> {
    let r8 = reference.to_srgb8();
    let mut errors = Vec::new();
    let (w, h) = (reference.width as i64, reference.height as i64);
    let ok = |x: i64, y: i64| {
        x >= 0 && y >= 0 && x < w && y < h && {
            let j = (y * w + x) as usize;
            reference.covered[j] && !reference.mask[j]
        }
    };
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let interior = (-1..=1).all(|dy| (-1..=1).all(|dx| ok(x + dx, y + dy)));
            let lit = r8[i * 4..i * 4 + 3].iter().any(|&c| c > 8);
            if interior && lit {
                for c in 0..3 {
                    errors.push(r8[i * 4 + c].abs_diff(frame_rgba8[i * 4 + c]));
                }
            }
        }
    }
    if errors.is_empty() {
        return None;
    }
    let mean = errors.iter().map(|&e| e as f64).sum::<f64>() / errors.len() as f64;
    let pixels = errors.len() / 3;
    errors.sort_unstable();
    Some(LitError {
        mean,
        p99: errors[(errors.len() * 99 / 100).min(errors.len() - 1)],
        max: errors[errors.len() - 1],
        pixels,
    })
}

/// Comparison results over the unmasked pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageDiff {
    /// Mean absolute error per channel, in 8-bit codes.
    pub mean_abs: f64,
    /// Largest absolute error of any channel, in 8-bit codes.
    pub max_abs: u8,
    /// Peak signal-to-noise ratio, dB (infinite for identical images).
    pub psnr: f64,
    /// FLIP mean over the whole image, masked pixels taken from the
    /// reference (so they contribute no error).
    pub flip_mean: f64,
    /// Pixels compared.
    pub compared: usize,
    /// Index of the pixel with the largest error (row-major).
    pub worst: usize,
    /// Pixels skipped by the mask.
    pub masked: usize,
}

/// Images that cannot be compared.
#[derive(Debug, Error)]
pub enum CompareError {
    /// Different sizes.
    #[error("images differ in size: {a:?} vs {b:?}")]
    Size {
        /// First size.
        a: (u32, u32),
        /// Second size.
        b: (u32, u32),
    },
}

/// Compares two RGBA8 images (alpha ignored). `mask[i] == true` skips pixel
/// `i`.
pub fn compare_rgba8(
    size: (u32, u32),
    reference: &[u8],
    test: &[u8],
    mask: Option<&[bool]>,
) -> ImageDiff {
    let n = (size.0 * size.1) as usize;
    assert_eq!(reference.len(), n * 4, "reference is not {size:?} RGBA8");
    assert_eq!(test.len(), n * 4, "test image is not {size:?} RGBA8");
    let mut sum = 0u64;
    let mut sq = 0u64;
    let mut max = 0u8;
    let mut compared = 0;
    let mut worst = 0;
    let mut ref_rgb = Vec::with_capacity(n * 3);
    let mut test_rgb = Vec::with_capacity(n * 3);
    for i in 0..n {
        let skip = mask.is_some_and(|m| m[i]);
        for c in 0..3 {
            let r = reference[i * 4 + c];
            let t = test[i * 4 + c];
            ref_rgb.push(r);
            test_rgb.push(if skip { r } else { t });
            if !skip {
                let d = r.abs_diff(t);
                sum += d as u64;
                sq += (d as u64) * (d as u64);
                if d > max {
                    max = d;
                    worst = i;
                }
            }
        }
        if !skip {
            compared += 1;
        }
    }
    let channels = (compared * 3).max(1) as f64;
    let mse = sq as f64 / channels;
    let psnr = if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    };
    let flip_mean = if n == 0 {
        0.0
    } else {
        let r = nv_flip::FlipImageRgb8::with_data(size.0, size.1, &ref_rgb);
        let t = nv_flip::FlipImageRgb8::with_data(size.0, size.1, &test_rgb);
        let map = nv_flip::flip(r, t, nv_flip::DEFAULT_PIXELS_PER_DEGREE);
        nv_flip::FlipPool::from_image(&map).mean() as f64
    };
    ImageDiff {
        mean_abs: sum as f64 / channels,
        max_abs: max,
        psnr,
        flip_mean,
        compared,
        worst,
        masked: n - compared,
    }
}

/// Compares two images of possibly different sizes, as the `compare`
/// command does.
pub fn compare_images(
    a: &image::RgbaImage,
    b: &image::RgbaImage,
) -> Result<ImageDiff, CompareError> {
    if a.dimensions() != b.dimensions() {
        return Err(CompareError::Size {
            a: a.dimensions(),
            b: b.dimensions(),
        });
    }
    Ok(compare_rgba8(a.dimensions(), a.as_raw(), b.as_raw(), None))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_images_have_zero_error_and_masks_skip() {
        let a = vec![10u8, 20, 30, 255, 40, 50, 60, 255];
        let d = compare_rgba8((2, 1), &a, &a, None);
        assert_eq!((d.mean_abs, d.max_abs, d.compared), (0.0, 0, 2));
        assert!(d.psnr.is_infinite());
        assert!(d.flip_mean.abs() < 1e-6);
        let mut b = a.clone();
        b[4] = 140; // pixel 1 red differs by 100
        let d = compare_rgba8((2, 1), &a, &b, None);
        assert_eq!(d.max_abs, 100);
        assert!((d.mean_abs - 100.0 / 6.0).abs() < 1e-9);
        assert!(d.flip_mean > 0.0);
        let d = compare_rgba8((2, 1), &a, &b, Some(&[false, true]));
        assert_eq!((d.max_abs, d.compared, d.masked), (0, 1, 1));
    }
}
