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

/// A spot light's cone, with its angles as cosines.
#[derive(Clone, Copy)]
pub enum Cone {
    /// No cone (a cutoff of exactly 180 degrees).
    None,
    /// The lecture's cone: zero outside the cutoff, `s^exponent` inside.
    Exponent {
        /// Cosine of the cutoff half-angle.
        cos_cutoff: f64,
        /// Falloff exponent.
        exponent: f64,
    },
    /// A smoothstep between the outer and inner half-angles.
    Smooth {
        /// Cosine of the outer half-angle (factor 0).
        cos_outer: f64,
        /// Cosine of the inner half-angle (factor 1).
        cos_inner: f64,
    },
}

/// The kind of a light, its directions in world axes.
#[derive(Clone, Copy)]
pub enum Kind {
    /// Light from one direction, no attenuation.
    Directional {
        /// Unit vector towards the light (minus its direction).
        l: DVec3,
    },
    /// Light from a point, in every direction.
    Point,
    /// Light from a point within a cone.
    Spot {
        /// Unit vector the spot points along.
        dir: DVec3,
        /// Its cone.
        cone: Cone,
    },
}

/// A light in camera-relative f64, ready to evaluate.
pub struct ModelLight {
    /// Kind and directions.
    pub kind: Kind,
    /// Position relative to the chosen origin (unused when directional).
    pub pos: DVec3,
    /// Diffuse intensity `i_d`, times the layer weight.
    pub i_d: DVec3,
    /// Specular intensity `i_s`, times the layer weight.
    pub i_s: DVec3,
    /// Constant attenuation coefficient.
    pub kc: f64,
    /// Linear attenuation coefficient.
    pub kl: f64,
    /// Quadratic attenuation coefficient.
    pub kq: f64,
    /// Range radius and window, if ranged.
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
                    // The valid cutoffs are [0, 90] degrees or exactly 180
                    // (`crate::validate::cone`), the "no cone" value.
                    SpotCone::Exponent { cutoff, .. }
                        if crate::validate::is_unbounded_cutoff(cutoff) =>
                    {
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

/// A vector widened to f64.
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

/// Hermite smoothstep of `x` between the edges `e0` and `e1`.
pub fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The largest of a colour's channels.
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
    /// The light has an exponent cone (a hard edge).
    pub exp_cone: bool,
    /// The point is inside the cone (always, without one).
    pub cone_inside: bool,
    /// The light has a hard range (an edge at the radius).
    pub hard: bool,
    /// The point is within the range (always, without one).
    pub in_range: bool,
}

impl Reach {
    /// The light's reach at point `p` with unit normal `n` (the normal
    /// stands in for the direction when `p` is at the light).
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
