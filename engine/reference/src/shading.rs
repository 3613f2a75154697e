//! The lighting terms of the model at one surface point: the full `I_tot`
//! of Phong shading ([`shade`]) with the discrete lighting states it
//! records for the mask ([`BitLayout`]), and the light-only sums of
//! Gouraud and flat shading ([`light_sums`]).
//!
//! Where the data comes from: the frame's camera-relative `ModelLight`s and
//! a [`Surface`] that `objects` builds from a fragment's interpolated
//! attributes and texture samples. Where it goes: the fragment's colour and
//! state bits (`fragment`), whose bits `mask` compares between neighbouring
//! pixels.

use glam::DVec3;
use phong_core::light_model::{ModelLight, Reach, max_channel};

use crate::JUMP_EPS;

/// Bit sets per pixel layer: for each light, (state, relevant) for the
/// exponent cone, the hard range and the specular gate.
#[derive(Clone, Copy)]
pub(crate) struct BitLayout {
    pub(crate) words: usize,
}

impl BitLayout {
    const SETS: usize = 6;
    pub(crate) fn len(self) -> usize {
        self.words * Self::SETS
    }
    fn set(self, bits: &mut [u64], set: usize, light: usize) {
        bits[set * self.words + light / 64] |= 1u64 << (light % 64);
    }
    /// Whether two layers' discrete states differ where either says the
    /// difference matters.
    pub(crate) fn differ(self, a: &[u64], b: &[u64]) -> bool {
        let w = self.words;
        (0..3).any(|cat| {
            (0..w).any(|k| {
                let s = (2 * cat) * w + k;
                let r = (2 * cat + 1) * w + k;
                (a[s] ^ b[s]) & (a[r] | b[r]) != 0
            })
        })
    }
}

/// The lit surface point.
pub(crate) struct Surface {
    pub(crate) p: DVec3,
    pub(crate) n: DVec3,
    pub(crate) v: DVec3,
    pub(crate) c_a: DVec3,
    pub(crate) c_d: DVec3,
    pub(crate) c_s: DVec3,
    pub(crate) emission: DVec3,
    pub(crate) shininess: f64,
    pub(crate) alpha: f64,
    pub(crate) short_normal: bool,
}

impl Surface {
    /// A surface of which only `alpha` is meaningful (alpha-cutoff tests).
    pub(crate) fn alpha_only(alpha: f64) -> Surface {
        Surface {
            p: DVec3::ZERO,
            n: DVec3::ZERO,
            v: DVec3::ZERO,
            c_a: DVec3::ZERO,
            c_d: DVec3::ZERO,
            c_s: DVec3::ZERO,
            emission: DVec3::ZERO,
            shininess: 0.0,
            alpha,
            short_normal: false,
        }
    }
}

/// `I_tot` of the model at a surface point; records the discrete states in
/// `bits` (when given).
pub(crate) fn shade(
    lights: &[ModelLight],
    ambient: DVec3,
    exposure: f64,
    s: &Surface,
    layout: BitLayout,
    mut bits: Option<&mut [u64]>,
) -> DVec3 {
    let mut total = s.emission + s.c_a * ambient;
    let relevant = |jump: f64| (exposure.abs() * jump) > JUMP_EPS;
    for (m, light) in lights.iter().enumerate() {
        let g = Reach::new(light, s.p, s.n);
        if g.dark() {
            // No light here. Only the states are recorded: wherever a state
            // flips, the pixel on the lit side decides whether it matters.
            if let Some(bits) = bits.as_deref_mut() {
                if g.exp_cone && g.cone_inside {
                    layout.set(bits, 0, m);
                }
                if g.hard && g.in_range {
                    layout.set(bits, 2, m);
                }
            }
            continue;
        }
        let (diff, spec_raw, spec_on) = g.terms(s.n, s.v, s.shininess);
        let spec = if spec_on { spec_raw } else { 0.0 };
        let (base, spot) = (g.base, g.spot);
        let k = base * spot;
        let dcol = s.c_d * light.i_d * diff;
        let scol = s.c_s * light.i_s * spec;
        total += k * (dcol + scol);
        if let Some(bits) = bits.as_deref_mut() {
            if g.exp_cone {
                if g.cone_inside {
                    layout.set(bits, 0, m);
                }
                if relevant(base * g.cone_value * max_channel(dcol + scol)) {
                    layout.set(bits, 1, m);
                }
            }
            if g.hard {
                if g.in_range {
                    layout.set(bits, 2, m);
                }
                if relevant(base * spot * max_channel(dcol + scol)) {
                    layout.set(bits, 3, m);
                }
            }
            if spec_on {
                layout.set(bits, 4, m);
            }
            let jump = k * max_channel(s.c_s * light.i_s) * spec_raw;
            if relevant(jump) {
                layout.set(bits, 5, m);
            }
        }
    }
    total
}

/// The light-only sums `(D, S) = (sum_m D_m, sum_m S_m)` of the model at `p`
/// with unit normal `n`, unit view vector `v` and shininess `n_shininess`
/// (Gouraud and flat shading: per vertex / per triangle).
pub(crate) fn light_sums(
    lights: &[ModelLight],
    p: DVec3,
    n: DVec3,
    v: DVec3,
    shininess: f64,
) -> [DVec3; 2] {
    let (mut dsum, mut ssum) = (DVec3::ZERO, DVec3::ZERO);
    for light in lights {
        let g = Reach::new(light, p, n);
        if g.dark() {
            continue;
        }
        let (diff, spec_raw, spec_on) = g.terms(n, v, shininess);
        let spec = if spec_on { spec_raw } else { 0.0 };
        let k = g.base * g.spot;
        dsum += k * (light.i_d * diff);
        ssum += k * (light.i_s * spec);
    }
    [dsum, ssum]
}
