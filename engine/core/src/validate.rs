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

use glam::{Vec2, Vec3};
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

/// A linear RGB colour: finite, every channel >= 0.
fn colour(field: &'static str, c: Vec3) -> Result<(), Invalid> {
    let a = c.to_array();
    if !a.iter().all(|x| x.is_finite()) {
        return Err(invalid(
            field,
            list(&a),
            "every channel must be a finite number",
        ));
    }
    if a.iter().any(|&x| x < 0.0) {
        return Err(invalid(field, list(&a), "colour channels must be >= 0"));
    }
    Ok(())
}

fn direction(field: &'static str, d: Vec3) -> Result<(), Invalid> {
    let a = d.to_array();
    if !a.iter().all(|x| x.is_finite()) {
        return Err(invalid(
            field,
            list(&a),
            "every component must be a finite number",
        ));
    }
    if d.as_dvec3().length() < MIN_DIRECTION_LENGTH {
        return Err(invalid(
            field,
            list(&a),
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
pub fn light(l: &Light) -> Result<(), Invalid> {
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
    let finite2 = |field, v: Vec2| {
        if v.is_finite() {
            Ok(())
        } else {
            Err(invalid(
                field,
                list(&v.to_array()),
                "every component must be a finite number",
            ))
        }
    };
    finite2(offset, t.transform.offset)?;
    finite(rotation, t.transform.rotation)?;
    finite2(scale, t.transform.scale)?;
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
