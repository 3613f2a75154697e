//! The corridor's lights: the static ceiling lamps (base layer and the
//! groups `hall_a`, `hall_b`; every fourth one Mixed) and the four dynamic
//! lights, with the lighting model's exact parameters.
//!
//! Data comes from the lamp positions along the centreline (`geometry`);
//! the lights go into the [`Corridor`](crate::Corridor) and from there to
//! the glTF writer's `KHR_lights_punctual`.

use glam::DVec3;

use crate::geometry::lamp_positions;
use crate::{CorridorLight, LAMP_Y};

/// The corridor's lights: the ceiling lamps in centreline order, then the
/// dynamic lights.
pub(super) fn lights() -> Vec<CorridorLight> {
    let mut lights = Vec::new();
    for (k, (s, p)) in lamp_positions().into_iter().enumerate() {
        lights.push(lamp(k, s, p));
    }
    push_dynamic_lights(&mut lights);
    lights
}

/// Ceiling lamp `k`, at centreline distance `s` above `p`: its layer and
/// colours by the leg it hangs in, every fourth one Mixed.
fn lamp(k: usize, s: f64, p: DVec3) -> CorridorLight {
    // (layer, i_a, i_d, i_s): warm white in the first leg, cool in the
    // second, amber in the third.
    let (layer, ambient, diffuse, specular) = if s < 20.0 {
        (
            "base",
            [0.004, 0.004, 0.0035],
            [0.85, 0.8, 0.7],
            [0.6, 0.56, 0.49],
        )
    } else if s < 30.0 {
        (
            "hall_a",
            [0.0035, 0.004, 0.0045],
            [0.7, 0.78, 0.9],
            [0.49, 0.55, 0.63],
        )
    } else {
        (
            "hall_b",
            [0.0045, 0.0035, 0.0025],
            [0.9, 0.7, 0.45],
            [0.63, 0.49, 0.32],
        )
    };
    CorridorLight {
        name: format!("lamp_{k:02}"),
        position: DVec3::new(p.x, LAMP_Y, p.z),
        spot: None,
        ambient,
        diffuse,
        specular,
        attenuation: [1.0, 0.35, 0.44],
        range: 6.0,
        range_window: "smooth",
        mobility: if k % 4 == 2 {
            "static-mixed"
        } else {
            "static-baked"
        },
        layer,
    }
}

/// Appends the four dynamic lights: the flashlight, the two patrols and
/// the spot at the far end.
fn push_dynamic_lights(lights: &mut Vec<CorridorLight>) {
    lights.push(dynamic_light(
        "flashlight",
        DVec3::new(0.0, 1.5, -0.8),
        Some((DVec3::new(0.0, -0.12, -1.0).normalize(), 22.0, 10.0)),
        [1.0, 0.97, 0.9],
        [1.0, 0.045, 0.0075],
        21.0,
        "hard",
    ));
    lights.push(dynamic_light(
        "patrol_red",
        DVec3::new(0.0, 1.2, -20.0),
        None,
        [0.9, 0.12, 0.08],
        [1.0, 0.7, 1.8],
        4.0,
        "hard",
    ));
    lights.push(dynamic_light(
        "patrol_blue",
        DVec3::new(10.0, 1.2, -20.0),
        None,
        [0.1, 0.3, 0.95],
        [1.0, 0.7, 1.8],
        4.0,
        "hard",
    ));
    lights.push(dynamic_light(
        "end_spot",
        DVec3::new(10.0, 2.6, -5.4),
        Some((DVec3::new(0.0, -0.35, -1.0).normalize(), 30.0, 4.0)),
        [0.95, 0.9, 1.0],
        [1.0, 0.14, 0.07],
        16.0,
        "smooth",
    ));
}

/// A dynamic light: no ambient, `colour` for i_d and i_s, attenuation
/// `att` (kc, kl, kq), `range` metres with its `window`.
pub(crate) fn dynamic_light(
    name: &str,
    position: DVec3,
    spot: Option<(DVec3, f64, f64)>,
    colour: [f64; 3],
    att: [f64; 3],
    range: f64,
    window: &'static str,
) -> CorridorLight {
    CorridorLight {
        name: name.to_string(),
        position,
        spot,
        ambient: [0.0; 3],
        diffuse: colour,
        specular: colour,
        attenuation: att,
        range,
        range_window: window,
        mobility: "dynamic",
        layer: "base",
    }
}
