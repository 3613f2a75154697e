//! Loading a script: the RON text read into a [`Script`] and every value
//! checked before anything runs.
//!
//! Data comes from the script file [`super::run_script`] names; a value out
//! of range is refused with the file and the field named (`events[3].action`),
//! so a broken script fails before its scene is opened.

use std::path::Path;

use anyhow::{Context, Result, anyhow};

use super::format::{Action, Script};

/// Reads and checks a script.
pub fn load(path: &Path) -> Result<Script> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let script: Script = ron::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let fail = |field: &str, why: String| anyhow!("{}: `{field}`: {why}", path.display());
    check_settings(&script, &fail)?;
    check_camera(&script, &fail)?;
    check_events(&script, &fail)?;
    if let Some(s) = &script.accuracy
        && (s.every == 0 || !(s.scale > 0.0 && s.scale <= 1.0))
    {
        return Err(fail(
            "accuracy",
            "every must be at least 1 and scale in (0, 1]".into(),
        ));
    }
    Ok(script)
}

/// What a failed check says: the field, and why.
type Fail<'a> = dyn Fn(&str, String) -> anyhow::Error + 'a;

/// The frame count, the size and the frame time.
fn check_settings(script: &Script, fail: &Fail<'_>) -> Result<()> {
    if script.frames == 0 {
        return Err(fail("frames", "must be at least 1".into()));
    }
    if script.size.0 == 0 || script.size.1 == 0 || script.size.0 > 8192 || script.size.1 > 8192 {
        return Err(fail(
            "size",
            format!("{:?} is not 1 to 8192 pixels a side", script.size),
        ));
    }
    if !(script.frame_time.is_finite() && script.frame_time > 0.0) {
        return Err(fail(
            "frame_time",
            format!("{} must be a positive number", script.frame_time),
        ));
    }
    Ok(())
}

/// Camera keys: finite, eye apart from the point looked at, in frame order.
fn check_camera(script: &Script, fail: &Fail<'_>) -> Result<()> {
    for (k, key) in script.camera.iter().enumerate() {
        let finite = key.position.finite() && key.look_at.finite();
        if !finite || key.position == key.look_at {
            return Err(fail(
                &format!("camera[{k}]"),
                "position and look_at must be finite and apart".into(),
            ));
        }
        if k > 0 && key.frame <= script.camera[k - 1].frame {
            return Err(fail(
                &format!("camera[{k}].frame"),
                "keys must be in frame order".into(),
            ));
        }
    }
    Ok(())
}

/// Every event's values in range.
fn check_events(script: &Script, fail: &Fail<'_>) -> Result<()> {
    for (k, e) in script.events.iter().enumerate() {
        if out_of_range(&e.action) {
            return Err(fail(
                &format!("events[{k}].action"),
                format!("{:?} has a value out of range", e.action),
            ));
        }
    }
    Ok(())
}

/// True when an action has a value out of range (a light's colour below 0,
/// a count of 0, a density outside 0.5 to 256 texels per metre...).
fn out_of_range(action: &Action) -> bool {
    match action {
        Action::MoveLight { to, .. } => !to.finite(),
        Action::Colour {
            diffuse, specular, ..
        } => {
            !(diffuse.finite() && specular.finite())
                || diffuse.0.iter().chain(&specular.0).any(|v| *v < 0.0)
        }
        Action::Layer { weight, .. } => weight.validate().is_err(),
        Action::Mesh { mesh, .. } => !mesh.valid(),
        Action::AutoShading(Some(b)) => {
            !(b.max_error_codes.is_finite()
                && b.max_error_codes > 0.0
                && b.enter > 0.0
                && b.enter <= 1.0
                && b.vertex_cost.is_finite()
                && b.vertex_cost >= 0.0)
        }
        Action::AddObjects {
            count,
            mesh,
            centre,
            spacing,
            materials,
            name,
        } => {
            *count == 0
                || *count > 200_000
                || *materials == 0
                || !centre.finite()
                || !(spacing.is_finite() && *spacing > 0.0)
                || !mesh.valid()
                || name.as_ref().is_some_and(|n| n.trim().is_empty())
        }
        Action::AddPointLights {
            count,
            centre,
            extent,
            range,
            intensity,
            attenuation,
            ..
        } => {
            *count == 0
                || *count > 4096
                || !centre.finite()
                || !extent.finite()
                || extent.0.iter().any(|v| *v < 0.0)
                || range.is_some_and(|r| !(r.is_finite() && r > 0.0))
                || intensity.is_some_and(|i| !(i.is_finite() && i >= 0.0))
                || attenuation.as_ref().is_some_and(|k| {
                    !k.finite() || k.0.iter().any(|v| *v < 0.0) || k.0.iter().all(|v| *v == 0.0)
                })
        }
        Action::DistanceSkip(Some(t)) => !(t.is_finite() && *t > 0.0),
        Action::EnableAddedLights(f) => !(0.0..=1.0).contains(f),
        Action::Rebake {
            texels_per_metre, ..
        } => !(texels_per_metre.is_finite() && (0.5..=256.0).contains(texels_per_metre)),
        _ => false,
    }
}
