//! The f64 light model of `docs/lighting-model.md`, per light: attenuation,
//! the range window, the spot cone, and the diffuse and specular terms with
//! the specular gate. The CPU reference renderer and the lightmap baker
//! both evaluate lights through this module, so the two cannot drift; the
//! WGSL shaders compute the same function in f32.
//!
//! Data comes from [`Light`] components with their [`GlobalTransform`];
//! positions are taken relative to an origin the caller picks (the camera for
//! the reference, the scene's centre for the baker) to keep f64 precision.

use glam::DVec3;

use crate::components::{GlobalTransform, Light, LightKind, RangeWindow, SpotCone};

/// Specular gate of the model: highlights only where `dot(N, L) > SPEC_GATE`.
pub const SPEC_GATE: f64 = 1e-4;
/// Floor of the attenuation denominator `kc + kl d + kq d^2`.
pub const ATTENUATION_FLOOR: f64 = 1e-4;

#[derive(Clone, Copy)]
pub enum Cone {
    None,
    Exponent { cos_cutoff: f64, exponent: f64 },
    Smooth { cos_outer: f64, cos_inner: f64 },
}

#[derive(Clone, Copy)]
pub enum Kind {
    /// `l` = unit vector towards the light (-direction).
    Directional {
        l: DVec3,
    },
    Point,
    Spot {
        dir: DVec3,
        cone: Cone,
    },
}

/// A light in camera-relative f64, ready to evaluate.
pub struct ModelLight {
    pub kind: Kind,
    pub pos: DVec3,
    pub i_d: DVec3,
    pub i_s: DVec3,
    pub kc: f64,
    pub kl: f64,
    pub kq: f64,
    pub range: Option<(f64, RangeWindow)>,
}

impl ModelLight {
    /// The light in f64 relative to `origin`, its intensities scaled by
    /// `weight` (its layer's run-time weight; 1 for dynamic lights).
    pub fn new(l: &Light, g: &GlobalTransform, origin: DVec3, weight: f64) -> ModelLight {
        let rotate = |d: glam::Vec3| (g.0.matrix3 * v3(d)).normalize_or_zero();
        let kind = match l.kind {
            LightKind::Directional { direction } => Kind::Directional {
                l: -rotate(direction),
            },
            LightKind::Point => Kind::Point,
            LightKind::Spot { direction, cone } => Kind::Spot {
                dir: rotate(direction),
                cone: match cone {
                    // The valid cutoffs are [0, 90] degrees or exactly 180:
                    // anything past 90 is the "no cone" value.
                    SpotCone::Exponent { cutoff, .. } if cutoff > std::f32::consts::FRAC_PI_2 => {
                        Cone::None
                    }
                    SpotCone::Exponent { cutoff, exponent } => Cone::Exponent {
                        cos_cutoff: (cutoff as f64).cos(),
                        exponent: exponent as f64,
                    },
                    SpotCone::Smooth { inner, outer } => Cone::Smooth {
                        cos_outer: (outer as f64).cos(),
                        cos_inner: (inner as f64).cos(),
                    },
                },
            },
        };
        ModelLight {
            kind,
            pos: g.translation() - origin,
            i_d: v3(l.diffuse) * weight,
            i_s: v3(l.specular) * weight,
            kc: l.attenuation.constant as f64,
            kl: l.attenuation.linear as f64,
            kq: l.attenuation.quadratic as f64,
            range: l.range.map(|r| (r.radius as f64, r.window)),
        }
    }
}

/// One light of the model in f64, for the baker: the same evaluation the
/// reference renderer uses, so the two cannot drift.
pub struct LightEval(ModelLight);

impl LightEval {
    /// The light relative to `origin` (positions passed later are relative
    /// to the same origin).
    pub fn new(l: &Light, g: &GlobalTransform, origin: DVec3) -> Self {
        Self(ModelLight::new(l, g, origin, 1.0))
    }

    /// `att * win * spot * max(N.L, 0)` at `p` with unit normal `n`: `D_m`
    /// is this times `i_d`, and `S_m` is zero wherever this is (the
    /// specular gate needs `N.L > 0`).
    pub fn diffuse_factor(&self, p: DVec3, n: DVec3) -> f64 {
        let g = Reach::new(&self.0, p, n);
        if g.dark() {
            return 0.0;
        }
        let (diff, _, _) = g.terms(n, n, 0.0);
        g.base * g.spot * diff
    }

    /// The diffuse intensity `i_d`.
    pub fn diffuse_intensity(&self) -> DVec3 {
        self.0.i_d
    }

    /// The light's position (point and spot) or `None` (directional).
    pub fn position(&self) -> Option<DVec3> {
        match self.0.kind {
            Kind::Directional { .. } => None,
            _ => Some(self.0.pos),
        }
    }

    /// The unit vector towards a directional light.
    pub fn towards_directional(&self) -> Option<DVec3> {
        match self.0.kind {
            Kind::Directional { l } => Some(l),
            _ => None,
        }
    }
}

pub fn v3(v: glam::Vec3) -> DVec3 {
    v.as_dvec3()
}

/// `x^e` for `x >= 0` with `x^0 := 1` (so `0^0 = 1`).
pub fn pow0(x: f64, e: f64) -> f64 {
    if e == 0.0 {
        1.0
    } else if x <= 0.0 {
        0.0
    } else {
        x.powf(e)
    }
}

pub fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

pub fn max_channel(v: DVec3) -> f64 {
    v.x.max(v.y).max(v.z)
}

/// The geometry of one light at a point: everything but the normal's
/// terms.
pub struct Reach {
    /// Unit vector towards the light.
    pub l: DVec3,
    /// Attenuation times the range window.
    pub base: f64,
    /// The cone factor (1 without a cone).
    pub spot: f64,
    /// The exponent cone's factor as if inside the cone.
    pub cone_value: f64,
    pub exp_cone: bool,
    pub cone_inside: bool,
    pub hard: bool,
    pub in_range: bool,
}

impl Reach {
    pub fn new(light: &ModelLight, p: DVec3, n: DVec3) -> Reach {
        let (l, d) = match light.kind {
            Kind::Directional { l } => (l, None),
            _ => {
                let to = light.pos - p;
                let d = to.length();
                if d == 0.0 {
                    (n, Some(0.0))
                } else {
                    (to / d, Some(d))
                }
            }
        };
        let att = match d {
            Some(d) => 1.0 / (light.kc + light.kl * d + light.kq * d * d).max(ATTENUATION_FLOOR),
            None => 1.0,
        };
        let (win, in_range, hard) = match (d, light.range) {
            (Some(d), Some((r, RangeWindow::Smooth))) => {
                let q = d / r;
                let w = (1.0 - q * q * q * q).clamp(0.0, 1.0);
                (w * w, true, false)
            }
            (Some(d), Some((r, RangeWindow::Hard))) => (1.0, d <= r, true),
            _ => (1.0, true, false),
        };
        let (spot, cone_inside, cone_value, exp_cone) = match light.kind {
            Kind::Spot { dir, cone } => {
                let sdot = dir.dot(-l).min(1.0);
                match cone {
                    Cone::None => (1.0, true, 1.0, false),
                    Cone::Exponent {
                        cos_cutoff,
                        exponent,
                    } => {
                        let value = pow0(sdot.max(0.0), exponent);
                        let inside = sdot > cos_cutoff;
                        (if inside { value } else { 0.0 }, inside, value, true)
                    }
                    Cone::Smooth {
                        cos_outer,
                        cos_inner,
                    } => (smoothstep(cos_outer, cos_inner, sdot), true, 1.0, false),
                }
            }
            _ => (1.0, true, 1.0, false),
        };
        Reach {
            l,
            base: att * win,
            spot,
            cone_value,
            exp_cone,
            cone_inside,
            hard,
            in_range,
        }
    }

    /// Whether the light contributes nothing here.
    pub fn dark(&self) -> bool {
        !self.in_range || self.spot == 0.0 || self.base == 0.0
    }

    /// `(max(N.L, 0), spec_raw, gate open)` for unit `n`, `v`.
    pub fn terms(&self, n: DVec3, v: DVec3, shininess: f64) -> (f64, f64, bool) {
        let ndl = n.dot(self.l);
        let diff = ndl.max(0.0);
        let r = 2.0 * ndl * n - self.l;
        let spec_raw = pow0(r.dot(v).max(0.0), shininess);
        (diff, spec_raw, ndl > SPEC_GATE)
    }
}
