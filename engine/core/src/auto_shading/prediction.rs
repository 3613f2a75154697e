//! The prediction: the largest error of Gouraud shading against
//! per-fragment Phong, in 8-bit sRGB codes (the terms are listed in the
//! [module docs](super)).
//!
//! Data comes from an object's world-space [`MeshShape`], its
//! [`PhongMaterial`] and the enabled lights with their positions; the
//! number goes to [`super::system`], which weighs it against the budget.

use glam::DVec3;

use super::MeshShape;
use crate::components::{Light, LightKind, PhongMaterial, RangeWindow, SpotCone};

/// The sRGB encoding of a linear value in [0, 1].
fn srgb(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// The predicted largest error of Gouraud shading against per-fragment
/// Phong, in 8-bit sRGB codes, for an object of `shape` (edge already in
/// world units, `centre` and `radius` in world space) with `material` under
/// `lights` (each with its world position) and the ambient light `ambient`
/// (`A`, the largest channel).
pub fn gouraud_error_codes(
    shape: &MeshShape,
    material: &PhongMaterial,
    lights: &[(Light, DVec3)],
    ambient: f64,
) -> f64 {
    let object = Object::new(shape, material);
    let mut errors = Errors::default();
    for (light, at) in lights {
        if !light.enabled {
            continue;
        }
        object.add_light(light, at, &mut errors);
    }
    errors.codes(material, ambient)
}

/// The largest channel of `v`, at least 0.
fn max3(v: glam::Vec3) -> f64 {
    v.max_element().max(0.0) as f64
}

/// The errors summed over the lights so far, before sRGB.
#[derive(Default)]
struct Errors {
    /// The lights' diffuse values at the object.
    diffuse_value: f64,
    /// Their relative diffuse errors, each times its value.
    diffuse_codes: f64,
    /// The largest highlight error.
    specular: f64,
    /// The smooth windows' bends, absolute (see [`Object::window_bend`]).
    window: f64,
    /// One light's error at a place of its own on the object: the largest
    /// of a terminator's kink and a hard range's step.
    local: f64,
}

impl Errors {
    /// The errors in 8-bit sRGB codes, on top of the pixel's ambient term.
    fn codes(&self, material: &PhongMaterial, ambient: f64) -> f64 {
        // Relative diffuse error r of a value v: 255 * 0.44 * r * v^(1/2.4) at
        // most; the lights' errors add up (as relative errors of their sum).
        let v = self.diffuse_value.min(1.0);
        let relative = if self.diffuse_value > 0.0 {
            self.diffuse_codes / self.diffuse_value
        } else {
            0.0
        };
        let floor = (max3(material.ambient) * ambient).min(1.0);
        let on_floor = |x: f64| 255.0 * (srgb(floor + x) - srgb(floor));
        (255.0 * 0.44 * relative * v.powf(1.0 / 2.4) + on_floor(self.specular + self.window))
            .max(on_floor(self.local))
    }
}

/// A light's attenuation coefficients.
struct Attenuation {
    kc: f64,
    kl: f64,
    kq: f64,
}

impl Attenuation {
    fn of(light: &Light) -> Self {
        let k = light.attenuation;
        Self {
            kc: k.constant as f64,
            kl: k.linear as f64,
            kq: k.quadratic as f64,
        }
    }

    /// The attenuation at distance `d`.
    fn at(&self, d: f64) -> f64 {
        (1.0 / (self.kc + self.kl * d + self.kq * d * d).max(1e-4)).min(1e4)
    }
}

/// What every light's terms read of the object: its shape and material.
struct Object<'a> {
    shape: &'a MeshShape,
    two_sided: bool,
    c_d: f64,
    c_s: f64,
    n: f64,
    theta: f64,
    e: f64,
    corners: [DVec3; 8],
    spread: f64,
}

impl<'a> Object<'a> {
    fn new(shape: &'a MeshShape, material: &PhongMaterial) -> Self {
        let (c_d, c_s) = (max3(material.diffuse), max3(material.specular));
        let n = (material.shininess as f64).max(1.0);
        let theta = shape.normal_turn;
        let e = shape.edge;
        let corners: [DVec3; 8] = std::array::from_fn(|k| {
            DVec3::new(
                if k & 1 == 0 { shape.min.x } else { shape.max.x },
                if k & 2 == 0 { shape.min.y } else { shape.max.y },
                if k & 4 == 0 { shape.min.z } else { shape.max.z },
            )
        });
        let spread = shape.normal_spread;
        Self {
            shape,
            two_sided: material.two_sided,
            c_d,
            c_s,
            n,
            theta,
            e,
            corners,
            spread,
        }
    }

    /// Adds one enabled light at `at` to `errors`, term by term.
    fn add_light(&self, light: &Light, at: &DVec3, errors: &mut Errors) {
        let Some(e) = self.facing_edge(light, at) else {
            return;
        };
        let attenuation = Attenuation::of(light);
        let Some((d, att, curvature)) = self.falloff(light, at, &attenuation) else {
            return;
        };
        let step = if d.is_finite() { e / d } else { 0.0 };
        let mut relative = diffuse_relative(self.theta, curvature, step);
        if let LightKind::Spot { cone, .. } = light.kind {
            relative += cone_edge_relative(cone, step);
        }
        let value = self.c_d * max3(light.diffuse) * att;
        errors.diffuse_value += value;
        errors.diffuse_codes += relative * value;
        let angles = self.angles_to(light, at, d);
        if let Some(range) = light.range
            && d.is_finite()
        {
            let r = range.radius as f64;
            // The farthest point of the bounding box.
            let far = self
                .corners
                .iter()
                .fold(0.0f64, |f, c| f.max(at.distance(*c)));
            match range.window {
                RangeWindow::Smooth => {
                    errors.window += self.window_bend(light, &attenuation, d, far, r, e);
                }
                RangeWindow::Hard => {
                    if far > r {
                        let cut = self.hard_cut(light, at, &attenuation, d, r, e);
                        errors.local = errors.local.max(cut);
                    }
                }
            }
        }
        if let Some(kink) = self.terminator(&angles, d, value) {
            errors.local = errors.local.max(kink);
        }
        errors.specular = f64::max(errors.specular, self.highlight(light, att, step));
    }

    /// The longest edge among the triangles that can face this light (all
    /// of them under a two-sided material, which lights its back faces
    /// too); none can (`None`): the light adds nothing to the object in
    /// either method.
    fn facing_edge(&self, light: &Light, at: &DVec3) -> Option<f64> {
        if self.two_sided {
            Some(self.e)
        } else {
            let (from, to) = match light.kind {
                LightKind::Directional { direction } => (None, -direction.as_dvec3()),
                _ => (Some(*at), DVec3::ZERO),
            };
            self.shape
                .facing
                .iter()
                .filter(|g| g.can_face(from, to))
                .map(|g| g.edge)
                .reduce(f64::max)
        }
    }

    /// The light's nearest distance `d` to the object, its attenuation
    /// there and `curvature`: the second derivative of the light's fall-off
    /// along the surface, relative, times d^2: 1 from N.L alone, up to 6
    /// from the inverse square. `None`: out of the light's range.
    fn falloff(
        &self,
        light: &Light,
        at: &DVec3,
        attenuation: &Attenuation,
    ) -> Option<(f64, f64, f64)> {
        let Attenuation { kc, kl, kq } = *attenuation;
        Some(match light.kind {
            LightKind::Directional { .. } => (f64::INFINITY, 1.0, 0.0),
            _ => {
                let shape = self.shape;
                // The nearest point of the bounding box (world axes).
                let d = (*at - at.clamp(shape.min, shape.max)).length().max(1e-3);
                if let Some(r) = light.range
                    && d > r.radius as f64
                {
                    return None;
                }
                let denominator = (kc + kl * d + kq * d * d).max(1e-4);
                let curvature = 1.0 + (2.0 * kl * d + 6.0 * kq * d * d) / denominator;
                (d, attenuation.at(d), curvature)
            }
        })
    }

    /// The directions to the light from the object (from its bounding
    /// box's corners), as angles from the normals' axis.
    fn angles_to(&self, light: &Light, at: &DVec3, d: f64) -> Vec<f64> {
        let axis = self.shape.normal_axis;
        if d.is_finite() {
            self.corners
                .iter()
                .map(|c| {
                    let to = (*at - *c).normalize_or_zero();
                    to.dot(axis).clamp(-1.0, 1.0).acos()
                })
                .collect()
        } else if let LightKind::Directional { direction } = light.kind {
            let to = -direction.as_dvec3().normalize_or_zero();
            vec![to.dot(axis).clamp(-1.0, 1.0).acos()]
        } else {
            vec![std::f64::consts::FRAC_PI_2]
        }
    }

    /// The smooth window's term. The window `w = (1 - (s/r)^4)^2` adds
    /// `2 a' w' + a w'' + a w' s''` to the second derivative of the
    /// fall-off `a w` along the surface (`s''`, the distance's own bend, at
    /// most `1 / s`): its largest over the distances the object spans, `d`
    /// to the nearer of its far corner and `r` (64 samples of a smooth
    /// function), times `e^2 / 8`, an absolute error that sits where the
    /// window ends and the pixel may hold no more than its ambient term.
    fn window_bend(
        &self,
        light: &Light,
        attenuation: &Attenuation,
        d: f64,
        far: f64,
        r: f64,
        e: f64,
    ) -> f64 {
        let Attenuation { kl, kq, .. } = *attenuation;
        let end = far.min(r).max(d);
        let bend = (0..=64).fold(0.0f64, |b, i| {
            let s = d + (end - d) * i as f64 / 64.0;
            let x = s / r;
            let w1 = -8.0 * x.powi(3) * (1.0 - x.powi(4)) / r;
            let w2 = (-24.0 * x * x + 56.0 * x.powi(6)) / (r * r);
            let a = attenuation.at(s);
            let a1 = (kl + 2.0 * kq * s) * a * a;
            b.max(2.0 * a1 * w1.abs() + a * w2.abs() + a * w1.abs() / s)
        });
        self.c_d * max3(light.diffuse) * bend * e * e / 8.0
    }

    /// A hard range's cut: it cuts the light off at r, and a triangle
    /// across that sphere interpolates from a vertex inside (at least r - e
    /// away) to one outside, missing by up to the light's whole value
    /// there.
    fn hard_cut(
        &self,
        light: &Light,
        at: &DVec3,
        attenuation: &Attenuation,
        d: f64,
        r: f64,
        e: f64,
    ) -> f64 {
        let shape = self.shape;
        let reach = d.max(r - e);
        let n_dot_l = if shape.normal_axis == DVec3::ZERO {
            1.0
        } else {
            // Over the object, N.L <= cos(angle to the axis
            // minus the spread), and the cosine of the angle
            // to the axis at a distance from `reach` to `r`
            // (where the cut is) is at most the light's
            // height above the object along the axis over
            // that distance: over `reach` for a light above,
            // over `r` for one below.
            let height = self
                .corners
                .iter()
                .fold(f64::MIN, |h, c| h.max(shape.normal_axis.dot(*at - *c)));
            let over = if height >= 0.0 { reach } else { r };
            let angle = (height / over).clamp(-1.0, 1.0).acos();
            (angle - self.spread).max(0.0).cos().max(0.0)
        };
        let lit = if n_dot_l > 0.0 { 1.0 } else { 0.0 };
        (self.c_d * max3(light.diffuse) * n_dot_l + self.c_s * max3(light.specular) * lit)
            * attenuation.at(reach)
    }

    /// The terminator's kink, for a light at nearest distance `d` (`angles`
    /// from [`Self::angles_to`], `value` its diffuse value): `None` unless
    /// some normal can face away from the light and some towards it (every
    /// normal lies within the spread of the normals' axis, so none can
    /// unless the directions to the light come within the spread of the
    /// axis's great circle) and the mesh has an edge that can carry it.
    fn terminator(&self, angles: &[f64], d: f64, value: f64) -> Option<f64> {
        let shape = self.shape;
        let half_pi = std::f64::consts::FRAC_PI_2;
        let spread = self.spread;
        let all_facing = angles.iter().all(|&a| a < half_pi - spread);
        let all_away = angles.iter().all(|&a| a > half_pi + spread);
        let crosses = shape.normal_axis == DVec3::ZERO || !(all_facing || all_away);
        if !(crosses && shape.kink_edge > 0.0) {
            return None;
        }
        // Across an edge, N.L changes by the normal's turn plus N.dL,
        // and dL = -(dp - (dp.L) L) / dist: N.dL is at most
        // (|N.dp| + |dp| |N.L|) / d, where |N.dp| is the edge's tilt
        // (over cos(turn / 2) for the interpolated normal) and |N.L|,
        // on an edge where N.L changes sign, at most its change. So
        // the change is at most (turn + tilt / d) / (1 - e / d), and
        // never more than turn + e / d.
        let turn = shape.kink_turn;
        let edge = shape.kink_edge;
        let mut change = turn + if d.is_finite() { edge / d } else { 0.0 };
        if edge < d && turn < std::f64::consts::PI {
            let tilt = shape.kink_tilt / (turn / 2.0).cos();
            let tilt_step = if d.is_finite() { tilt / d } else { 0.0 };
            change = change.min((turn + tilt_step) / (1.0 - edge / d));
        }
        Some(value * change.min(2.0) / 4.0)
    }

    /// The highlight's error: its peak `c_s i_s a` times `min(1, n (2 theta
    /// + e/d)^2 / 8)` (`step`: `e / d`).
    fn highlight(&self, light: &Light, att: f64, step: f64) -> f64 {
        let turn = 2.0 * self.theta + step;
        self.c_s * max3(light.specular) * att * (self.n * turn * turn / 8.0).min(1.0)
    }
}

/// The diffuse error relative to its own value: `theta^2 / 8` from the
/// normals turning across an edge, plus `c e^2 / (8 d^2)` from the light's
/// direction and fall-off changing along it (`step`: `e / d`).
fn diffuse_relative(theta: f64, curvature: f64, step: f64) -> f64 {
    theta * theta / 8.0 + curvature * step * step / 8.0
}

/// A spot light's cone edge, a fall-off of its own: `(e / d)^2 / (8 w^2)`
/// for a cone edge `w` radians wide (smooth cones: outer minus inner;
/// exponent cones: `1 / sqrt(exponent)`).
fn cone_edge_relative(cone: SpotCone, step: f64) -> f64 {
    let width = match cone {
        SpotCone::Smooth { inner, outer } => (outer - inner).max(1e-3) as f64,
        SpotCone::Exponent { exponent, .. } => 1.0 / (exponent as f64).max(1.0).sqrt(),
    };
    step * step / (8.0 * width * width)
}
