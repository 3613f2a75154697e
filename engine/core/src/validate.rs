//! One set of rules for the components that reach the lighting model:
//! what makes a [`Light`], a [`PhongMaterial`] or a [`MeshData`] valid.
//!
//! Data comes from the loaders (`phong_io`'s scene format and glTF, which
//! reject a file whose component breaks a rule, naming the file and the
//! field in their own terms) and from components a host spawns itself,
//! which light gathering ([`crate::gather`]), the renderer and the CPU
//! reference check with the same functions: an invalid light or material is
//! skipped (one warning naming the entity and the field), so the GPU frame
//! and the reference agree on every light and material they show.
//!
//! Angles are checked in radians and reported in degrees; fields are named
//! by their path in the component (`kind.cone.cutoff`,
//! `attenuation.quadratic`).
//!
//! ```
//! use phong_core::components::{Light, LightKind, SpotCone};
//! use phong_core::validate;
//! let mut spot = Light::point();
//! spot.kind = LightKind::Spot {
//!     direction: glam::Vec3::NEG_Y,
//!     cone: SpotCone::Exponent { cutoff: 100f32.to_radians(), exponent: 2.0 },
//! };
//! let e = validate::light(&spot).unwrap_err();
//! assert_eq!(e.field, "kind.cone.cutoff");
//! assert!(validate::light(&Light::point()).is_ok());
//! ```

use std::f32::consts::{FRAC_PI_2, PI};
use std::fmt;

use glam::Vec3;
use thiserror::Error;

use crate::components::MeshData;
use crate::components::{
    AlphaMode, Attenuation, Light, LightKind, PhongMaterial, SpotCone, TextureRef,
};
use crate::mesh::MeshError;

/// Directions shorter than this are degenerate (no direction at all).
pub const MIN_DIRECTION_LENGTH: f64 = 1e-6;

/// A broken rule: the field (its path in the component), the value found
/// and the rule.
#[derive(Clone, Debug, PartialEq, Error)]
#[error("`{field}` is {value}: {reason}")]
pub struct Invalid {
    /// Path of the field in the component, e.g. `kind.cone.cutoff`.
    pub field: &'static str,
    /// The value found, as text (angles in degrees).
    pub value: String,
    /// The rule it breaks.
    pub reason: String,
}

fn invalid(field: &'static str, value: impl fmt::Display, reason: impl Into<String>) -> Invalid {
    Invalid {
        field,
        value: value.to_string(),
        reason: reason.into(),
    }
}

fn list(v: &[f32]) -> String {
    let parts: Vec<String> = v.iter().map(|x| x.to_string()).collect();
    format!("[{}]", parts.join(", "))
}

fn degrees(radians: f32) -> String {
    format!("{} degrees", (radians as f64).to_degrees() as f32)
}

fn finite(field: &'static str, v: f32) -> Result<f32, Invalid> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(field, v, "must be a finite number"))
    }
}

fn non_negative(field: &'static str, v: f32, reason: &str) -> Result<f32, Invalid> {
    if finite(field, v)? < 0.0 {
        return Err(invalid(field, v, reason));
    }
    Ok(v)
}

fn unit_interval(field: &'static str, v: f32) -> Result<f32, Invalid> {
    if !(0.0..=1.0).contains(&finite(field, v)?) {
        return Err(invalid(field, v, "must be in [0, 1]"));
    }
    Ok(v)
}

/// Every element of `a` finite, else the rule names what they are.
fn all_finite(field: &'static str, a: &[f32], what: &str) -> Result<(), Invalid> {
    if a.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(invalid(
            field,
            list(a),
            format!("every {what} must be a finite number"),
        ))
    }
}

/// A linear RGB colour: finite, every channel >= 0.
fn colour(field: &'static str, c: Vec3) -> Result<(), Invalid> {
    all_finite(field, &c.to_array(), "channel")?;
    if c.min_element() < 0.0 {
        return Err(invalid(
            field,
            list(&c.to_array()),
            "colour channels must be >= 0",
        ));
    }
    Ok(())
}

/// A direction: finite and not zero-length.
fn direction(field: &'static str, d: Vec3) -> Result<(), Invalid> {
    all_finite(field, &d.to_array(), "component")?;
    if d.as_dvec3().length() < MIN_DIRECTION_LENGTH {
        return Err(invalid(
            field,
            list(&d.to_array()),
            "direction must not be zero-length",
        ));
    }
    Ok(())
}

/// Whether an exponent cone's cutoff means "no cone" (exactly 180
/// degrees). The packer and the reference both ask this, so they agree.
pub fn is_unbounded_cutoff(cutoff: f32) -> bool {
    cutoff == PI
}

/// Checks a spot cone: an exponent cone's cutoff in [0, 90] degrees or
/// exactly 180 (no cone), its exponent >= 0; a smooth cone's angles with
/// 0 <= inner < outer <= 90 degrees.
pub fn cone(c: &SpotCone) -> Result<(), Invalid> {
    match *c {
        SpotCone::Exponent { cutoff, exponent } => {
            let f = "kind.cone.cutoff";
            if !cutoff.is_finite() {
                return Err(invalid(f, cutoff, "must be a finite number"));
            }
            if !((0.0..=FRAC_PI_2).contains(&cutoff) || is_unbounded_cutoff(cutoff)) {
                return Err(invalid(
                    f,
                    degrees(cutoff),
                    "cutoff must be in [0, 90] degrees or exactly 180",
                ));
            }
            non_negative("kind.cone.exponent", exponent, "exponent must be >= 0")?;
        }
        SpotCone::Smooth { inner, outer } => {
            if finite("kind.cone.inner", inner)? < 0.0 {
                return Err(invalid(
                    "kind.cone.inner",
                    degrees(inner),
                    "inner angle must be >= 0",
                ));
            }
            if finite("kind.cone.outer", outer)? > FRAC_PI_2 {
                return Err(invalid(
                    "kind.cone.outer",
                    degrees(outer),
                    "outer angle must be <= 90 degrees",
                ));
            }
            if inner >= outer {
                return Err(invalid(
                    "kind.cone.inner",
                    degrees(inner),
                    format!("inner angle must be < outer ({})", degrees(outer)),
                ));
            }
        }
    }
    Ok(())
}

/// Checks attenuation coefficients: finite, >= 0, not all zero.
pub fn attenuation(a: &Attenuation) -> Result<(), Invalid> {
    let rule = "coefficients must be >= 0";
    non_negative("attenuation.constant", a.constant, rule)?;
    non_negative("attenuation.linear", a.linear, rule)?;
    non_negative("attenuation.quadratic", a.quadratic, rule)?;
    if a.constant == 0.0 && a.linear == 0.0 && a.quadratic == 0.0 {
        return Err(invalid(
            "attenuation",
            "(constant: 0, linear: 0, quadratic: 0)",
            "at least one coefficient must be > 0",
        ));
    }
    Ok(())
}

/// Checks a light: its direction (directional and spot), cone, colours,
/// attenuation and range (point and spot only, radius > 0).
///
/// Light gathering asks this of every light at every rebuild, so a valid
/// light is accepted by straight-line comparisons (`passes_quickly`);
/// only a light that fails them is checked rule by rule for the error.
pub fn light(l: &Light) -> Result<(), Invalid> {
    if passes_quickly(l) {
        return Ok(());
    }
    light_rule_by_rule(l)
}

/// The rules of [`light`] as one predicate, without building an error. It
/// may turn down a valid light at a boundary (a direction barely longer than
/// [`MIN_DIRECTION_LENGTH`], colours whose sum overflows), which
/// [`light_rule_by_rule`] then accepts; it never accepts an invalid one (a
/// test holds it to that at every rule's edges).
fn passes_quickly(l: &Light) -> bool {
    // NaN fails every comparison below, and `is_finite` on the sums.
    let colour = |c: Vec3| c.is_finite() && c.cmpge(Vec3::ZERO).all();
    let a = &l.attenuation;
    let att = Vec3::new(a.constant, a.linear, a.quadratic);
    let direction = |d: Vec3| {
        d.is_finite() && d.as_dvec3().length_squared() >= (2.0 * MIN_DIRECTION_LENGTH).powi(2)
    };
    let kind = match l.kind {
        LightKind::Point => true,
        LightKind::Directional { direction: d } => direction(d) && l.range.is_none(),
        LightKind::Spot { direction: d, cone } => {
            direction(d)
                && match cone {
                    SpotCone::Exponent { cutoff, exponent } => {
                        ((0.0..=FRAC_PI_2).contains(&cutoff) || cutoff == PI)
                            && exponent.is_finite()
                            && exponent >= 0.0
                    }
                    SpotCone::Smooth { inner, outer } => {
                        inner >= 0.0 && inner < outer && outer <= FRAC_PI_2
                    }
                }
        }
    };
    let range = l
        .range
        .is_none_or(|r| r.radius.is_finite() && r.radius > 0.0);
    kind && range
        && colour(l.ambient)
        && colour(l.diffuse)
        && colour(l.specular)
        && colour(att)
        && att.max_element() > 0.0
}

/// [`light`]'s rules one by one, returning the first broken.
fn light_rule_by_rule(l: &Light) -> Result<(), Invalid> {
    match &l.kind {
        LightKind::Directional { direction: d } => direction("kind.direction", *d)?,
        LightKind::Point => {}
        LightKind::Spot {
            direction: d,
            cone: c,
        } => {
            direction("kind.direction", *d)?;
            cone(c)?;
        }
    }
    colour("ambient", l.ambient)?;
    colour("diffuse", l.diffuse)?;
    colour("specular", l.specular)?;
    attenuation(&l.attenuation)?;
    if let Some(r) = &l.range {
        if matches!(l.kind, LightKind::Directional { .. }) {
            return Err(invalid(
                "range",
                format!("(radius: {})", r.radius),
                "a directional light has no range",
            ));
        }
        if finite("range.radius", r.radius)? <= 0.0 {
            return Err(invalid("range.radius", r.radius, "must be > 0"));
        }
    }
    Ok(())
}

fn texture(fields: [&'static str; 4], t: &Option<TextureRef>) -> Result<(), Invalid> {
    let Some(t) = t else { return Ok(()) };
    let [uv_set, offset, rotation, scale] = fields;
    if t.uv_set > 1 {
        return Err(invalid(uv_set, t.uv_set, "must be 0 or 1"));
    }
    all_finite(offset, &t.transform.offset.to_array(), "component")?;
    finite(rotation, t.transform.rotation)?;
    all_finite(scale, &t.transform.scale.to_array(), "component")?;
    Ok(())
}

/// Checks a material: colours finite and >= 0, shininess >= 0, alpha and a
/// mask's cutoff in [0, 1], each map on UV set 0 or 1 with a finite
/// transform.
pub fn material(m: &PhongMaterial) -> Result<(), Invalid> {
    colour("ambient", m.ambient)?;
    colour("diffuse", m.diffuse)?;
    colour("specular", m.specular)?;
    non_negative("shininess", m.shininess, "shininess must be >= 0")?;
    colour("emission", m.emission)?;
    unit_interval("alpha", m.alpha)?;
    if let AlphaMode::Mask { cutoff } = m.alpha_mode {
        unit_interval("alpha_mode.cutoff", cutoff)?;
    }
    macro_rules! map {
        ($name:literal, $field:expr) => {
            texture(
                [
                    concat!($name, ".uv_set"),
                    concat!($name, ".transform.offset"),
                    concat!($name, ".transform.rotation"),
                    concat!($name, ".transform.scale"),
                ],
                $field,
            )?
        };
    }
    map!("diffuse_map", &m.diffuse_map);
    map!("specular_map", &m.specular_map);
    map!("emission_map", &m.emission_map);
    map!("ambient_map", &m.ambient_map);
    Ok(())
}

/// Checks a mesh: attribute lengths, index count and range, finite values
/// ([`MeshData::validate`]).
pub fn mesh(m: &MeshData) -> Result<(), MeshError> {
    m.validate()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::{LightRange, RangeWindow};

    /// Lights at every rule's edges: valid, invalid and boundary values.
    fn edge_lights() -> Vec<Light> {
        let values = [
            0.0,
            -0.0,
            1e-7,
            -1e-7,
            0.5,
            1.0,
            FRAC_PI_2,
            FRAC_PI_2 + 1e-6,
            PI,
            PI - 1e-6,
            3e38,
            -1.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        let mut out = Vec::new();
        for &v in &values {
            let mut colour = Light::point();
            colour.diffuse = Vec3::new(1.0, v, 1.0);
            colour.ambient = Vec3::splat(v);
            out.push(colour);
            for i in 0..3 {
                let mut att = Light::point();
                let mut a = [0.0, 0.0, 0.0];
                a[i] = v;
                (
                    att.attenuation.constant,
                    att.attenuation.linear,
                    att.attenuation.quadratic,
                ) = (a[0], a[1], a[2]);
                out.push(att);
            }
            for &w in &values {
                for cone in [
                    SpotCone::Exponent {
                        cutoff: v,
                        exponent: w,
                    },
                    SpotCone::Smooth { inner: v, outer: w },
                ] {
                    let mut spot = Light::point();
                    spot.kind = LightKind::Spot {
                        direction: Vec3::new(0.0, v, w),
                        cone,
                    };
                    out.push(spot.clone());
                    spot.kind = LightKind::Spot {
                        direction: Vec3::NEG_Y,
                        cone,
                    };
                    out.push(spot);
                }
                let mut dir = Light::directional(Vec3::new(v, w, 0.0));
                out.push(dir.clone());
                dir.range = Some(LightRange {
                    radius: 1.0,
                    window: RangeWindow::Hard,
                });
                out.push(dir);
            }
            let mut ranged = Light::point();
            ranged.range = Some(LightRange {
                radius: v,
                window: RangeWindow::Smooth,
            });
            out.push(ranged);
        }
        let mut tiny = Light::directional(Vec3::new(0.0, 1.5e-6, 0.0));
        out.push(tiny.clone());
        tiny.kind = LightKind::Directional {
            direction: Vec3::new(0.0, 0.9e-6, 0.0),
        };
        out.push(tiny);
        out
    }

    #[test]
    fn the_quick_check_never_accepts_an_invalid_light() {
        let lights = edge_lights();
        let (mut valid, mut quick) = (0, 0);
        for l in &lights {
            let rules = light_rule_by_rule(l);
            if passes_quickly(l) {
                quick += 1;
                assert!(
                    rules.is_ok(),
                    "quick check accepted {l:?}: {}",
                    rules.unwrap_err()
                );
            }
            valid += rules.is_ok() as usize;
            assert_eq!(light(l).is_ok(), rules.is_ok(), "{l:?}");
        }
        // Both outcomes occur, and the quick check takes nearly every valid light.
        assert!(
            valid > 100 && valid < lights.len(),
            "{valid} of {}",
            lights.len()
        );
        assert!(quick + 10 >= valid, "quick {quick}, valid {valid}");
    }
}
