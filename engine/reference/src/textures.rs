//! Texture sampling in f64: mip chains decoded to linear values
//! ([`Mips`]), the WebGPU filters and address modes, and the material slots
//! that sample them ([`SlotTex`], shared through [`TextureCache`]).
//!
//! Where the data comes from: a material's `TextureRef`s, their
//! `TextureData` mip chain from `phong_core::texture::mip_chain`, decoded
//! once per data and colour space. Where it goes: a fragment's surface
//! (`objects`), sampled at its UV with the level of detail of its
//! screen-space UV derivatives.

use std::collections::HashMap;
use std::sync::Arc;

use glam::{DMat3, DVec2, DVec4};
use phong_core::components::{FilterMode, SamplerSettings, TextureData, TextureRef, WrapMode};
use phong_core::texture::{mip_chain, srgb_to_linear};

/// One mip level decoded to linear f64 RGBA.
struct Level {
    w: usize,
    h: usize,
    texels: Vec<DVec4>,
}

/// A mip chain decoded to linear values.
pub(crate) struct Mips {
    levels: Vec<Level>,
}

impl Mips {
    pub(crate) fn new(data: &TextureData, srgb: bool) -> Self {
        let lut: Vec<f64> = (0..256)
            .map(|i| {
                let c = i as f64 / 255.0;
                if srgb { srgb_to_linear(c) } else { c }
            })
            .collect();
        let levels = mip_chain(data, srgb)
            .into_iter()
            .map(|l| Level {
                w: l.width as usize,
                h: l.height as usize,
                texels: l
                    .rgba8
                    .chunks_exact(4)
                    .map(|c| {
                        DVec4::new(
                            lut[c[0] as usize],
                            lut[c[1] as usize],
                            lut[c[2] as usize],
                            c[3] as f64 / 255.0,
                        )
                    })
                    .collect(),
            })
            .collect();
        Mips { levels }
    }

    /// One filtered sample of one level, texel centres at `(i + 0.5) / w`:
    /// `Linear` is bilinear between the four texels around the point,
    /// `Nearest` the texel containing it (`floor(u * w)`); texel indices
    /// outside the level are wrapped per axis.
    fn filtered(
        &self,
        level: usize,
        uv: DVec2,
        filter: FilterMode,
        wrap_u: WrapMode,
        wrap_v: WrapMode,
    ) -> DVec4 {
        let l = &self.levels[level];
        let t = |i: usize, j: usize| l.texels[j * l.w + i];
        match filter {
            FilterMode::Nearest => {
                let i = wrap_index((uv.x * l.w as f64).floor(), l.w, wrap_u);
                let j = wrap_index((uv.y * l.h as f64).floor(), l.h, wrap_v);
                t(i, j)
            }
            FilterMode::Linear => {
                let x = uv.x * l.w as f64 - 0.5;
                let y = uv.y * l.h as f64 - 0.5;
                let (x0, y0) = (x.floor(), y.floor());
                let (fx, fy) = (x - x0, y - y0);
                let (i0, i1) = (
                    wrap_index(x0, l.w, wrap_u),
                    wrap_index(x0 + 1.0, l.w, wrap_u),
                );
                let (j0, j1) = (
                    wrap_index(y0, l.h, wrap_v),
                    wrap_index(y0 + 1.0, l.h, wrap_v),
                );
                let top = t(i0, j0) * (1.0 - fx) + t(i1, j0) * fx;
                let bottom = t(i0, j1) * (1.0 - fx) + t(i1, j1) * fx;
                top * (1.0 - fy) + bottom * fy
            }
        }
    }

    /// Filtered sample with the level of detail `lambda` from the
    /// screen-space UV derivatives (`d(uv)/dx`, `d(uv)/dy`, one pixel
    /// apart). `lambda <= 0` magnifies (level 0, `mag_filter`); otherwise
    /// `min_filter` within a level, and levels chosen by `mipmap_filter`:
    /// `Linear` blends `floor(lambda)` and the next, `Nearest` takes
    /// `floor(lambda + 0.5)`; both clamp to the last level.
    pub(crate) fn sample(
        &self,
        uv: DVec2,
        duv_dx: DVec2,
        duv_dy: DVec2,
        s: &SamplerSettings,
    ) -> DVec4 {
        let size = DVec2::new(self.levels[0].w as f64, self.levels[0].h as f64);
        let rho = (duv_dx * size).length().max((duv_dy * size).length());
        let lambda = rho.log2();
        let at = |level: usize, filter| self.filtered(level, uv, filter, s.wrap_u, s.wrap_v);
        if lambda.is_nan() || lambda <= 0.0 {
            return at(0, s.mag_filter);
        }
        let f = s.min_filter;
        let last = (self.levels.len() - 1) as f64;
        if s.mipmap_filter == FilterMode::Nearest {
            return at((lambda + 0.5).floor().min(last) as usize, f);
        }
        if lambda >= last {
            return at(self.levels.len() - 1, f);
        }
        let l0 = lambda.floor();
        let t = lambda - l0;
        let a = at(l0 as usize, f);
        if t == 0.0 {
            return a;
        }
        let b = at(l0 as usize + 1, f);
        a * (1.0 - t) + b * t
    }
}

/// Wraps an integer texel coordinate `i` (as f64) into `[0, n)` per the
/// Vulkan/WebGPU address modes: repeat `i mod n`; mirrored repeat
/// `(n - 1) - mirror((i mod 2n) - n)` with `mirror(a) = a >= 0 ? a : -(1 + a)`,
/// i.e. `0..n` forwards then `n..2n` backwards; clamp-to-edge `clamp(i, 0, n - 1)`.
fn wrap_index(i: f64, n: usize, mode: WrapMode) -> usize {
    let nf = n as f64;
    match mode {
        WrapMode::Repeat => {
            let r = i.rem_euclid(nf);
            // rem_euclid of a huge value may round to n.
            if r >= nf { 0 } else { r as usize }
        }
        WrapMode::MirroredRepeat => {
            let r = i.rem_euclid(2.0 * nf);
            let r = if r >= 2.0 * nf { 0.0 } else { r };
            if r < nf {
                r as usize
            } else {
                (2.0 * nf - 1.0 - r) as usize
            }
        }
        WrapMode::ClampToEdge => {
            if i.is_nan() {
                0
            } else {
                i.clamp(0.0, nf - 1.0) as usize
            }
        }
    }
}

/// A texture slot ready to sample.
pub(crate) struct SlotTex {
    pub(crate) mips: Arc<Mips>,
    pub(crate) uv_set: u8,
    /// `(u, v, 1)` -> transformed UV (KHR_texture_transform).
    pub(crate) transform: DMat3,
    pub(crate) sampler: SamplerSettings,
}

/// Decoded mip chains shared by every slot that uses the same data and
/// colour space.
#[derive(Default)]
pub(crate) struct TextureCache(HashMap<(usize, bool), Arc<Mips>>);

impl TextureCache {
    pub(crate) fn slot(&mut self, t: &Option<TextureRef>) -> Option<SlotTex> {
        let t = t.as_ref()?;
        let key = (Arc::as_ptr(&t.data) as usize, t.srgb);
        let mips = self
            .0
            .entry(key)
            .or_insert_with(|| Arc::new(Mips::new(&t.data, t.srgb)))
            .clone();
        let m = t.transform.to_mat3().to_cols_array().map(|x| x as f64);
        Some(SlotTex {
            mips,
            uv_set: t.uv_set,
            transform: DMat3::from_cols_array(&m),
            sampler: t.sampler,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests::texture;

    /// A linear 4 x 1 ramp 0, 40, 120, 200 (/255) for the sampler tests.
    fn ramp() -> Mips {
        const V: [u8; 4] = [0, 40, 120, 200];
        Mips::new(
            &texture(4, 1, |x, _| {
                let v = V[x as usize];
                [v, v, v, 255]
            }),
            false,
        )
    }

    #[test]
    fn wrap_modes_map_texel_indices() {
        use WrapMode::*;
        let w = |i: f64, m| wrap_index(i, 4, m);
        // Repeat: i mod 4.
        assert_eq!(
            [-5.0, -1.0, 0.0, 3.0, 4.0, 9.0].map(|i| w(i, Repeat)),
            [3, 3, 0, 3, 0, 1]
        );
        // Mirrored repeat: 0 1 2 3 | 3 2 1 0 | 0 1 ...; -1 mirrors to 0.
        assert_eq!(
            [-8.0, -5.0, -2.0, -1.0, 0.0, 3.0, 4.0, 5.0, 7.0, 8.0, 9.0]
                .map(|i| w(i, MirroredRepeat)),
            [0, 3, 1, 0, 0, 3, 3, 2, 0, 0, 1]
        );
        // Clamp to edge.
        assert_eq!(
            [-3.0, -1.0, 0.0, 2.0, 4.0, 1e30].map(|i| w(i, ClampToEdge)),
            [0, 0, 0, 2, 3, 3]
        );
        assert_eq!(w(f64::NAN, ClampToEdge), 0);
    }

    #[test]
    fn samplers_wrap_and_filter_by_hand() {
        use FilterMode::*;
        use WrapMode::*;
        let m = ramp();
        let at = |u: f64, f, wrap| m.filtered(0, DVec2::new(u, 0.5), f, wrap, Repeat).x * 255.0;
        let close = |got: f64, want: f64, what: &str| {
            assert!((got - want).abs() < 1e-9, "{what}: {got} != {want}");
        };
        // Linear at u = 1.1: x = 3.9 -> texels 3 and 4 (wrapped), weight 0.9.
        close(
            at(1.1, Linear, Repeat),
            200.0 * 0.1 + 0.0 * 0.9,
            "repeat 1.1",
        );
        close(
            at(1.1, Linear, MirroredRepeat),
            200.0,
            "mirror 1.1 (4 -> 3)",
        );
        close(at(1.1, Linear, ClampToEdge), 200.0, "clamp 1.1");
        // u = -0.1: x = -0.9 -> texels -1 and 0, weight 0.1.
        close(
            at(-0.1, Linear, Repeat),
            200.0 * 0.9,
            "repeat -0.1 (-1 -> 3)",
        );
        close(
            at(-0.1, Linear, MirroredRepeat),
            0.0,
            "mirror -0.1 (-1 -> 0)",
        );
        close(at(-0.1, Linear, ClampToEdge), 0.0, "clamp -0.1");
        // u = 1.3: x = 4.7 -> texels 4 and 5, weight 0.7.
        close(
            at(1.3, Linear, Repeat),
            0.0 * 0.3 + 40.0 * 0.7,
            "repeat 1.3",
        );
        close(
            at(1.3, Linear, MirroredRepeat),
            200.0 * 0.3 + 120.0 * 0.7,
            "mirror 1.3 (5 -> 2)",
        );
        close(at(1.3, Linear, ClampToEdge), 200.0, "clamp 1.3");
        // v wraps independently of u.
        let v = m.filtered(
            0,
            DVec2::new(0.3, -7.3),
            Linear,
            ClampToEdge,
            MirroredRepeat,
        );
        close(
            v.x * 255.0,
            at(0.3, Linear, Repeat),
            "v wrap of a 1-texel height",
        );

        // Nearest: the texel containing u, floor(4 u).
        close(at(0.3, Nearest, Repeat), 40.0, "nearest 0.3");
        close(at(0.49, Nearest, Repeat), 40.0, "nearest 0.49");
        close(at(0.51, Nearest, Repeat), 120.0, "nearest 0.51");
        close(at(-0.1, Nearest, Repeat), 200.0, "nearest repeat -0.1");
        close(
            at(-0.1, Nearest, MirroredRepeat),
            0.0,
            "nearest mirror -0.1",
        );
        close(
            at(1.3, Nearest, MirroredRepeat),
            120.0,
            "nearest mirror 1.3 (5 -> 2)",
        );
        close(at(1.3, Nearest, ClampToEdge), 200.0, "nearest clamp 1.3");
    }

    #[test]
    fn samplers_pick_mag_min_and_mip_filters() {
        use FilterMode::*;
        let m = ramp();
        let uv = DVec2::new(0.3, 0.5);
        // rho = 4 * |du/dx|: lambda = log2(rho).
        let d = |lambda: f64| DVec2::new(2f64.powf(lambda) / 4.0, 0.0);
        let s = |mag, min, mip| SamplerSettings {
            mag_filter: mag,
            min_filter: min,
            mipmap_filter: mip,
            ..Default::default()
        };
        let f = |level, filter| m.filtered(level, uv, filter, WrapMode::Repeat, WrapMode::Repeat);
        // Magnified (lambda = -1): mag filter on level 0.
        let mag = m.sample(uv, d(-1.0), DVec2::ZERO, &s(Nearest, Linear, Linear));
        assert_eq!(mag, f(0, Nearest));
        assert_eq!(mag.x * 255.0, 40.0);
        let mag = m.sample(uv, d(-1.0), DVec2::ZERO, &s(Linear, Nearest, Nearest));
        assert_eq!(mag, f(0, Linear));
        // Minified (lambda = 0.25): min filter; linear mips blend 0 and 1,
        // nearest mips take floor(0.25 + 0.5) = level 0.
        let lin = m.sample(uv, d(0.25), DVec2::ZERO, &s(Linear, Nearest, Linear));
        let want = f(0, Nearest) * 0.75 + f(1, Nearest) * 0.25;
        assert!((lin - want).abs().max_element() < 1e-12, "{lin} != {want}");
        let near = m.sample(uv, d(0.25), DVec2::ZERO, &s(Linear, Nearest, Nearest));
        assert_eq!(near, f(0, Nearest));
        // lambda = 1.4 -> level 1; 1.6 -> level 2 (the last, 1 x 1).
        let near = m.sample(uv, d(1.4), DVec2::ZERO, &s(Nearest, Linear, Nearest));
        assert_eq!(near, f(1, Linear));
        let near = m.sample(uv, d(1.6), DVec2::ZERO, &s(Nearest, Linear, Nearest));
        assert_eq!(near, f(2, Linear));
        // Beyond the chain: the last level.
        let near = m.sample(uv, d(5.0), DVec2::ZERO, &s(Nearest, Linear, Nearest));
        assert_eq!(near, f(2, Linear));
        // Default settings: unchanged trilinear.
        let tri = m.sample(uv, d(0.5), DVec2::ZERO, &SamplerSettings::default());
        let want = f(0, Linear) * 0.5 + f(1, Linear) * 0.5;
        assert!((tri - want).abs().max_element() < 1e-12, "{tri} != {want}");
    }
}
