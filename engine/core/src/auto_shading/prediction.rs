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
    let max3 = |v: glam::Vec3| v.max_element().max(0.0) as f64;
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
    let half_pi = std::f64::consts::FRAC_PI_2;
    let spread = shape.normal_spread;
    let mut diffuse_value = 0.0;
    let mut diffuse_codes = 0.0;
    let mut specular = 0.0;
    // The smooth windows' bends, absolute (see below).
    let mut window = 0.0;
    // One light's error at a place of its own on the object: the largest
    // of a terminator's kink and a hard range's step.
    let mut local = 0.0f64;
    for (light, at) in lights {
        if !light.enabled {
            continue;
        }
        // The longest edge among the triangles that can face this light
        // (all of them under a two-sided material, which lights its back
        // faces too); none can: the light adds nothing to the object in
        // either method.
        let e = if material.two_sided {
            e
        } else {
            let (from, to) = match light.kind {
                LightKind::Directional { direction } => (None, -direction.as_dvec3()),
                _ => (Some(*at), DVec3::ZERO),
            };
            let facing = shape
                .facing
                .iter()
                .filter(|g| g.can_face(from, to))
                .map(|g| g.edge)
                .reduce(f64::max);
            match facing {
                Some(edge) => edge,
                None => continue,
            }
        };
        let k = light.attenuation;
        let (kc, kl, kq) = (k.constant as f64, k.linear as f64, k.quadratic as f64);
        let attenuation_at = |d: f64| (1.0 / (kc + kl * d + kq * d * d).max(1e-4)).min(1e4);
        // `curvature`: the second derivative of the light's fall-off along
        // the surface, relative, times d^2: 1 from N.L alone, up to 6 from
        // the inverse square.
        let (d, att, curvature) = match light.kind {
            LightKind::Directional { .. } => (f64::INFINITY, 1.0, 0.0),
            _ => {
                // The nearest point of the bounding box (world axes).
                let d = (*at - at.clamp(shape.min, shape.max)).length().max(1e-3);
                if let Some(r) = light.range
                    && d > r.radius as f64
                {
                    continue;
                }
                let denominator = (kc + kl * d + kq * d * d).max(1e-4);
                let curvature = 1.0 + (2.0 * kl * d + 6.0 * kq * d * d) / denominator;
                (d, attenuation_at(d), curvature)
            }
        };
        let step = if d.is_finite() { e / d } else { 0.0 };
        let mut relative = theta * theta / 8.0 + curvature * step * step / 8.0;
        if let LightKind::Spot { cone, .. } = light.kind {
            let width = match cone {
                SpotCone::Smooth { inner, outer } => (outer - inner).max(1e-3) as f64,
                SpotCone::Exponent { exponent, .. } => 1.0 / (exponent as f64).max(1.0).sqrt(),
            };
            relative += step * step / (8.0 * width * width);
        }
        let value = c_d * max3(light.diffuse) * att;
        diffuse_value += value;
        diffuse_codes += relative * value;
        // The directions to the light from the object (from its bounding
        // box's corners), as angles from the normals' axis.
        let angles: Vec<f64> = if d.is_finite() {
            corners
                .iter()
                .map(|c| {
                    let to = (*at - *c).normalize_or_zero();
                    to.dot(shape.normal_axis).clamp(-1.0, 1.0).acos()
                })
                .collect()
        } else if let LightKind::Directional { direction } = light.kind {
            let to = -direction.as_dvec3().normalize_or_zero();
            vec![to.dot(shape.normal_axis).clamp(-1.0, 1.0).acos()]
        } else {
            vec![half_pi]
        };
        if let Some(range) = light.range
            && d.is_finite()
        {
            let r = range.radius as f64;
            // The farthest point of the bounding box.
            let far = corners.iter().fold(0.0f64, |f, c| f.max(at.distance(*c)));
            match range.window {
                // The window `w = (1 - (s/r)^4)^2` adds `2 a' w' + a w''
                // + a w' s''` to the second derivative of the fall-off
                // `a w` along the surface (`s''`, the distance's own bend,
                // at most `1 / s`): its largest over the distances the
                // object spans, `d` to the nearer of its far corner and
                // `r` (64 samples of a smooth function), times `e^2 / 8`,
                // an absolute error that sits where the window ends and the
                // pixel may hold no more than its ambient term.
                RangeWindow::Smooth => {
                    let end = far.min(r).max(d);
                    let bend = (0..=64).fold(0.0f64, |b, i| {
                        let s = d + (end - d) * i as f64 / 64.0;
                        let x = s / r;
                        let w1 = -8.0 * x.powi(3) * (1.0 - x.powi(4)) / r;
                        let w2 = (-24.0 * x * x + 56.0 * x.powi(6)) / (r * r);
                        let a = attenuation_at(s);
                        let a1 = (kl + 2.0 * kq * s) * a * a;
                        b.max(2.0 * a1 * w1.abs() + a * w2.abs() + a * w1.abs() / s)
                    });
                    window += c_d * max3(light.diffuse) * bend * e * e / 8.0;
                }
                // A hard range cuts the light off at r: a triangle across
                // that sphere interpolates from a vertex inside (at least
                // r - e away) to one outside, missing by up to the light's
                // whole value there.
                RangeWindow::Hard => {
                    if far > r {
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
                            let height = corners
                                .iter()
                                .fold(f64::MIN, |h, c| h.max(shape.normal_axis.dot(*at - *c)));
                            let over = if height >= 0.0 { reach } else { r };
                            let angle = (height / over).clamp(-1.0, 1.0).acos();
                            (angle - spread).max(0.0).cos().max(0.0)
                        };
                        let lit = if n_dot_l > 0.0 { 1.0 } else { 0.0 };
                        let cut = (c_d * max3(light.diffuse) * n_dot_l
                            + c_s * max3(light.specular) * lit)
                            * attenuation_at(reach);
                        local = local.max(cut);
                    }
                }
            }
        }
        // The kink only where some normal can face away from the light and
        // some towards it: every normal lies within the spread of the
        // normals' axis, so none can unless the directions to the light
        // come within the spread of the axis's great circle.
        let all_facing = angles.iter().all(|&a| a < half_pi - spread);
        let all_away = angles.iter().all(|&a| a > half_pi + spread);
        let crosses = shape.normal_axis == DVec3::ZERO || !(all_facing || all_away);
        if crosses && shape.kink_edge > 0.0 {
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
            local = local.max(value * change.min(2.0) / 4.0);
        }
        let turn = 2.0 * theta + step;
        specular = f64::max(
            specular,
            c_s * max3(light.specular) * att * (n * turn * turn / 8.0).min(1.0),
        );
    }
    // Relative diffuse error r of a value v: 255 * 0.44 * r * v^(1/2.4) at
    // most; the lights' errors add up (as relative errors of their sum).
    let v = diffuse_value.min(1.0);
    let relative = if diffuse_value > 0.0 {
        diffuse_codes / diffuse_value
    } else {
        0.0
    };
    let floor = (max3(material.ambient) * ambient).min(1.0);
    let on_floor = |x: f64| 255.0 * (srgb(floor + x) - srgb(floor));
    (255.0 * 0.44 * relative * v.powf(1.0 / 2.4) + on_floor(specular + window)).max(on_floor(local))
}
