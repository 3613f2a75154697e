//! `KHR_lights_punctual` lights as Phong [`Light`]s: photometric intensity
//! converted with [`PHONG_PER_LUX`], glTF's inverse-square falloff and
//! smooth range and cone, then `extras.phong` overrides (attenuation, cone,
//! range, mobility, layer), checked by `phong_core::validate`.
//!
//! Data comes from the document's lights, as `nodes` meets them, and their
//! `extras` (read by `extras`); the light goes back to `nodes`, as a
//! [`GltfLight`].

use glam::Vec3;
use serde_json::Value;

use phong_core::components::{
    Attenuation, BakeMode, Light, LightKind, LightLayer, LightRange, Mobility, RangeWindow,
    SpotCone,
};

use super::extras::Extras;
use super::loader::{Loader, quoted};
use super::{GltfError, GltfLight};

/// Phong light intensity per lux: a glTF light of illuminance `E` lux
/// (directional) or luminous intensity `I` candela (point, spot; at distance
/// `d` the inverse-square falloff gives `I / d^2` lux) becomes
/// `i_d = i_s = color * intensity * PHONG_PER_LUX`. With 1, a 1 lux light
/// lights a white surface facing it to 1; scale the result with
/// [`SceneSettings::exposure`](phong_core::components::SceneSettings::exposure)
/// or override a light with `extras`.
pub const PHONG_PER_LUX: f32 = 1.0;

impl<'a> Loader<'a> {
    /// A `KHR_lights_punctual` light as a Phong light ([`punctual_light`]),
    /// with `extras.phong` applied and the component's rules checked.
    pub(super) fn light(
        &self,
        l: &gltf::khr_lights_punctual::Light<'_>,
        node_at: &str,
    ) -> Result<GltfLight, GltfError> {
        let at = format!(
            "{node_at}: KHR_lights_punctual light {}{}",
            l.index(),
            quoted(l.name())
        );
        let color = self.colour3(&format!("{at}.color"), l.color())?;
        let intensity = l.intensity();
        if !intensity.is_finite() || intensity < 0.0 {
            return Err(self.invalid(
                format!("{at}.intensity"),
                format!("{intensity} must be finite and >= 0"),
            ));
        }
        let mut light = punctual_light(l, color, intensity);
        let extras = self.phong_extras(l.extras(), &at)?;
        if let Some(m) = &extras {
            let x = Extras {
                loader: self,
                at: format!("{at}.extras.phong"),
                map: m,
            };
            x.apply_light(&mut light)?;
        }
        self.check_light(&light, extras.as_ref(), &at)?;
        let from_extras = extras.is_some();
        Ok(GltfLight {
            gltf_index: l.index(),
            color,
            intensity,
            light,
            from_extras,
        })
    }

    /// The component's rules (`phong_core::validate`), named as this file
    /// names the field: the Phong extras' key where the extras set it, else
    /// the KHR_lights_punctual property.
    fn check_light(
        &self,
        light: &Light,
        extras: Option<&serde_json::Map<String, Value>>,
        at: &str,
    ) -> Result<(), GltfError> {
        if let Err(e) = phong_core::validate::light(light) {
            let set = |key: &str| extras.is_some_and(|m| m.contains_key(key));
            let field = match e.field {
                "kind.cone.cutoff" => "extras.phong.cutoff_deg",
                "kind.cone.exponent" => "extras.phong.exponent",
                "kind.cone.inner" => "spot.innerConeAngle",
                "kind.cone.outer" => "spot.outerConeAngle",
                "attenuation" | "attenuation.constant" => "extras.phong.kc",
                "attenuation.linear" => "extras.phong.kl",
                "attenuation.quadratic" => "extras.phong.kq",
                "range.radius" if set("range") => "extras.phong.range",
                "ambient" => "extras.phong.ambient",
                "diffuse" if set("diffuse") => "extras.phong.diffuse",
                "specular" if set("specular") => "extras.phong.specular",
                "diffuse" | "specular" => "color",
                f => f,
            };
            return Err(self.invalid(format!("{at}.{field}"), format!("{} {}", e.value, e.reason)));
        }
        Ok(())
    }
}

/// The Phong light a `KHR_lights_punctual` light describes: its kind
/// (pointing along -Z), `i_d = i_s = color * intensity * PHONG_PER_LUX`, no
/// ambient, inverse-square attenuation (none for a directional light), its
/// range with a smooth window, enabled and dynamic.
fn punctual_light(l: &gltf::khr_lights_punctual::Light<'_>, color: Vec3, intensity: f32) -> Light {
    use gltf::khr_lights_punctual::Kind;
    let kind = match l.kind() {
        Kind::Directional => LightKind::Directional {
            direction: Vec3::NEG_Z,
        },
        Kind::Point => LightKind::Point,
        Kind::Spot {
            inner_cone_angle,
            outer_cone_angle,
        } => {
            let (inner, outer) = (inner_cone_angle, outer_cone_angle);
            LightKind::Spot {
                direction: Vec3::NEG_Z,
                cone: SpotCone::Smooth { inner, outer },
            }
        }
    };
    let directional = matches!(kind, LightKind::Directional { .. });
    let range = match l.range() {
        Some(r) if !directional => Some(LightRange {
            radius: r,
            window: RangeWindow::Smooth,
        }),
        _ => None,
    };
    let phong = color * intensity * PHONG_PER_LUX;
    Light {
        kind,
        ambient: Vec3::ZERO,
        diffuse: phong,
        specular: phong,
        attenuation: if directional {
            Attenuation::NONE
        } else {
            Attenuation::INVERSE_SQUARE
        },
        range,
        enabled: true,
        mobility: Mobility::Dynamic,
    }
}

impl Extras<'_, '_> {
    /// Applies `extras.phong` of a light: its colours, attenuation, spot
    /// cone, range, mobility and layer, and whether it is enabled.
    fn apply_light(&self, light: &mut Light) -> Result<(), GltfError> {
        self.only(&[
            "ambient",
            "diffuse",
            "specular",
            "kc",
            "kl",
            "kq",
            "cutoff_deg",
            "exponent",
            "range",
            "range_window",
            "mobility",
            "layer",
            "enabled",
        ])?;
        if let Some(c) = self.colour("ambient")? {
            light.ambient = c;
        }
        if let Some(c) = self.colour("diffuse")? {
            light.diffuse = c;
        }
        if let Some(c) = self.colour("specular")? {
            light.specular = c;
        }
        self.light_attenuation(light)?;
        self.light_cone(light)?;
        self.light_range(light)?;
        self.light_mobility(light)?;
        match self.map.get("enabled") {
            None => {}
            Some(Value::Bool(b)) => light.enabled = *b,
            Some(v) => return Err(self.err("enabled", v, "must be true or false")),
        }
        Ok(())
    }

    /// `kc`, `kl`, `kq`: the lecture's attenuation, replacing glTF's inverse
    /// square (not for a directional light).
    fn light_attenuation(&self, light: &mut Light) -> Result<(), GltfError> {
        let directional = matches!(light.kind, LightKind::Directional { .. });
        let (kc, kl, kq) = (self.number("kc")?, self.number("kl")?, self.number("kq")?);
        if kc.is_some() || kl.is_some() || kq.is_some() {
            if directional {
                return Err(self.err(
                    "kc",
                    "attenuation",
                    "a directional light has no attenuation",
                ));
            }
            // Unset coefficients are 0 (the lecture's form, not glTF's
            // inverse square); the rules are checked on the whole light.
            light.attenuation = Attenuation {
                constant: kc.unwrap_or(0.0),
                linear: kl.unwrap_or(0.0),
                quadratic: kq.unwrap_or(0.0),
            };
        }
        Ok(())
    }

    /// `cutoff_deg` and `exponent`: the lecture's spot cone, replacing
    /// glTF's smooth one (only for a spot light).
    fn light_cone(&self, light: &mut Light) -> Result<(), GltfError> {
        let cutoff = self.number("cutoff_deg")?;
        let exponent = self.number("exponent")?;
        if cutoff.is_some() || exponent.is_some() {
            let LightKind::Spot { cone, .. } = &mut light.kind else {
                return Err(self.err("cutoff_deg", "spot cone", "only a spot light has a cone"));
            };
            let Some(cutoff) = cutoff else {
                return Err(self.err("exponent", exponent.unwrap_or(0.0), "needs cutoff_deg too"));
            };
            let exponent = exponent.unwrap_or(0.0);
            *cone = SpotCone::Exponent {
                cutoff: if cutoff == 180.0 {
                    std::f32::consts::PI
                } else {
                    (cutoff as f64).to_radians() as f32
                },
                exponent,
            };
        }
        Ok(())
    }

    /// `range` and `range_window` (not for a directional light).
    fn light_range(&self, light: &mut Light) -> Result<(), GltfError> {
        let directional = matches!(light.kind, LightKind::Directional { .. });
        let window = match self.string("range_window")? {
            None => None,
            Some("hard") => Some(RangeWindow::Hard),
            Some("smooth") => Some(RangeWindow::Smooth),
            Some(s) => return Err(self.err("range_window", s, "must be \"hard\" or \"smooth\"")),
        };
        if let Some(r) = self.number("range")? {
            if directional {
                return Err(self.err("range", r, "a directional light has no range"));
            }
            light.range = Some(LightRange {
                radius: r,
                window: window.unwrap_or(RangeWindow::Smooth),
            });
        } else if let Some(w) = window {
            match &mut light.range {
                Some(range) => range.window = w,
                None => return Err(self.err("range_window", format!("{w:?}"), "needs a range")),
            }
        }
        Ok(())
    }

    /// `mobility` and `layer`: a layer needs a static mobility.
    fn light_mobility(&self, light: &mut Light) -> Result<(), GltfError> {
        let layer = match self.string("layer")? {
            Some("") => return Err(self.err("layer", "\"\"", "must not be empty")),
            // "base" names the base layer, as in scene files.
            Some("base") => Some(LightLayer::Base),
            Some(s) => Some(LightLayer::Group(s.to_string())),
            None => None,
        };
        light.mobility = match self.string("mobility")? {
            None | Some("dynamic") => {
                if layer.is_some() {
                    return Err(self.err(
                        "layer",
                        "layer",
                        "needs mobility static-baked or static-mixed",
                    ));
                }
                Mobility::Dynamic
            }
            Some("static-baked") => Mobility::Static {
                mode: BakeMode::Baked,
                layer: layer.unwrap_or_default(),
            },
            Some("static-mixed") => Mobility::Static {
                mode: BakeMode::Mixed,
                layer: layer.unwrap_or_default(),
            },
            Some(s) => {
                return Err(self.err(
                    "mobility",
                    s,
                    "must be \"dynamic\", \"static-baked\" or \"static-mixed\"",
                ));
            }
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gltf::SpawnOptions;
    use crate::gltf::test_support::*;
    use bevy_ecs::prelude::*;
    use glam::DVec3;
    use phong_core::components::GlobalTransform;
    use serde_json::json;

    #[test]
    fn khr_lights_convert_as_documented() {
        let mut doc = triangle_doc();
        doc["extensionsUsed"] = json!(["KHR_lights_punctual"]);
        doc["extensions"] = json!({"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1, 0.5, 0], "intensity": 10, "range": 4},
            {"type": "spot", "intensity": 2, "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5}},
            {"type": "directional", "intensity": 3}
        ]}});
        let h = std::f64::consts::FRAC_1_SQRT_2;
        doc["nodes"] = json!([
            {"mesh": 0},
            {"translation": [0, 2, 0], "extensions": {"KHR_lights_punctual": {"light": 0}}},
            {"extensions": {"KHR_lights_punctual": {"light": 1}}},
            {"rotation": [-h, 0, 0, h], "extensions": {"KHR_lights_punctual": {"light": 2}}}
        ]);
        doc["scenes"] = json!([{"nodes": [0, 1, 2, 3]}]);
        let scene = load_value(&doc).unwrap();
        let lights: Vec<&GltfLight> = scene
            .nodes
            .iter()
            .filter_map(|n| n.light.as_ref())
            .collect();
        assert_eq!(lights.len(), 3);
        let p = &lights[0].light;
        assert_eq!(p.kind, LightKind::Point);
        assert_eq!(p.diffuse, Vec3::new(10.0, 5.0, 0.0) * PHONG_PER_LUX);
        assert_eq!(p.specular, p.diffuse);
        assert_eq!(p.ambient, Vec3::ZERO);
        assert_eq!(p.attenuation, Attenuation::INVERSE_SQUARE);
        assert_eq!(
            p.range,
            Some(LightRange {
                radius: 4.0,
                window: RangeWindow::Smooth
            })
        );
        match lights[1].light.kind {
            LightKind::Spot { direction, cone } => {
                assert_eq!(direction, Vec3::NEG_Z);
                assert_eq!(
                    cone,
                    SpotCone::Smooth {
                        inner: 0.2,
                        outer: 0.5
                    }
                );
            }
            k => panic!("{k:?}"),
        }
        assert_eq!(lights[1].light.diffuse, Vec3::splat(2.0));
        let d = &lights[2].light;
        assert_eq!(
            d.kind,
            LightKind::Directional {
                direction: Vec3::NEG_Z
            }
        );
        assert_eq!(d.attenuation, Attenuation::NONE);
        assert_eq!(d.diffuse, Vec3::splat(3.0));
        // The directional node is rotated -90 degrees about X: it shines down.
        let mut world = World::new();
        let spawned = scene.spawn(&mut world, &SpawnOptions::default());
        assert!(spawned.default_lights.is_empty());
        assert!(spawned.default_camera.is_some());
        propagate(&mut world);
        let g = world.get::<GlobalTransform>(spawned.lights[2]).unwrap().0;
        assert!((g.transform_vector3(DVec3::NEG_Z) - DVec3::NEG_Y).length() < 1e-6);
    }
}
