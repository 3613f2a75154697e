//! `extras.phong`: the Phong parameters a glTF material or light may set
//! in its `extras`, read as checked numbers, colours and strings, with
//! errors naming the field.
//!
//! Data comes from an object's `extras` JSON; the values go to `materials`
//! (`Loader::material_extras`) and `lights` (`Extras::apply_light`), which
//! apply them over the mapped parameters.

use std::fmt;

use glam::Vec3;
use serde_json::Value;

use super::GltfError;
use super::loader::Loader;

impl<'a> Loader<'a> {
    /// The `phong` object of an `extras` value, if present.
    pub(super) fn phong_extras(
        &self,
        extras: &gltf::json::Extras,
        at: &str,
    ) -> Result<Option<serde_json::Map<String, Value>>, GltfError> {
        let Some(raw) = extras else {
            return Ok(None);
        };
        let v: Value = serde_json::from_str(raw.get())
            .map_err(|e| self.invalid(format!("{at}.extras"), format!("invalid JSON: {e}")))?;
        match v.get("phong") {
            None => Ok(None),
            Some(Value::Object(m)) => Ok(Some(m.clone())),
            Some(other) => Err(self.invalid(
                format!("{at}.extras.phong"),
                format!("must be an object, not {other}"),
            )),
        }
    }
}

/// The `extras.phong` object of one material or light, with where it is
/// (for messages).
pub(super) struct Extras<'l, 'a> {
    pub(super) loader: &'l Loader<'a>,
    pub(super) at: String,
    pub(super) map: &'l serde_json::Map<String, Value>,
}

impl Extras<'_, '_> {
    pub(super) fn err(&self, field: &str, value: impl fmt::Display, reason: &str) -> GltfError {
        self.loader
            .invalid(format!("{}.{field}", self.at), format!("{value}: {reason}"))
    }

    pub(super) fn only(&self, fields: &[&str]) -> Result<(), GltfError> {
        for k in self.map.keys() {
            if !fields.contains(&k.as_str()) {
                return Err(self.err(
                    k,
                    "unknown field",
                    &format!("expected one of {}", fields.join(", ")),
                ));
            }
        }
        Ok(())
    }

    pub(super) fn number(&self, field: &str) -> Result<Option<f32>, GltfError> {
        match self.map.get(field) {
            None => Ok(None),
            Some(v) => match v.as_f64().map(|x| x as f32) {
                Some(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(self.err(field, v, "must be a finite number")),
            },
        }
    }

    pub(super) fn colour(&self, field: &str) -> Result<Option<Vec3>, GltfError> {
        let Some(v) = self.map.get(field) else {
            return Ok(None);
        };
        let nums: Option<Vec<f32>> = v.as_array().filter(|a| a.len() == 3).map(|a| {
            a.iter()
                .filter_map(|x| x.as_f64().map(|x| x as f32))
                .collect()
        });
        match nums {
            Some(n) if n.len() == 3 && n.iter().all(|x| x.is_finite()) => {
                if n.iter().any(|&x| x < 0.0) {
                    return Err(self.err(field, v, "colour channels must be >= 0"));
                }
                Ok(Some(Vec3::new(n[0], n[1], n[2])))
            }
            _ => Err(self.err(field, v, "must be 3 finite numbers")),
        }
    }

    pub(super) fn string(&self, field: &str) -> Result<Option<&str>, GltfError> {
        match self.map.get(field) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s)),
            Some(v) => Err(self.err(field, v, "must be a string")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gltf::test_support::*;
    use phong_core::components::{
        Attenuation, BakeMode, LightKind, LightLayer, LightRange, Mobility, RangeWindow, SpotCone,
    };
    use serde_json::json;

    #[test]
    fn extras_override_light_and_material_parameters() {
        let mut doc = triangle_doc();
        doc["extensions"] = json!({"KHR_lights_punctual": {"lights": [
            {"type": "spot", "intensity": 5, "spot": {}, "extras": {"phong": {
                "ambient": [0.1, 0.1, 0.1], "diffuse": [0.5, 0.6, 0.7], "specular": [1, 1, 1],
                "kc": 1, "kl": 0.1, "kq": 0.01, "cutoff_deg": 30, "exponent": 8,
                "range": 5, "range_window": "hard", "mobility": "static-mixed", "layer": "lamps"}}}
        ]}});
        doc["materials"] = json!([{
            "pbrMetallicRoughness": {"baseColorFactor": [1, 0, 0, 1]},
            "extras": {"phong": {"ambient": [0.2, 0.2, 0.2], "diffuse": [0.3, 0.4, 0.5],
                                 "specular": [0.9, 0.9, 0.9], "shininess": 32, "emission": [0, 0, 1]}}
        }]);
        doc["meshes"][0]["primitives"][0]["material"] = json!(0);
        doc["nodes"] = json!([{"mesh": 0}, {"extensions": {"KHR_lights_punctual": {"light": 0}}}]);
        doc["scenes"] = json!([{"nodes": [0, 1]}]);
        let scene = load_value(&doc).unwrap();
        let l = scene.nodes[1].light.as_ref().unwrap();
        assert!(l.from_extras);
        let l = &l.light;
        assert_eq!(l.ambient, Vec3::splat(0.1));
        assert_eq!(l.diffuse, Vec3::new(0.5, 0.6, 0.7));
        assert_eq!(l.specular, Vec3::ONE);
        assert_eq!(
            l.attenuation,
            Attenuation {
                constant: 1.0,
                linear: 0.1,
                quadratic: 0.01
            }
        );
        match l.kind {
            LightKind::Spot {
                cone: SpotCone::Exponent { cutoff, exponent },
                ..
            } => {
                assert!((cutoff - 30f32.to_radians()).abs() < 1e-6);
                assert_eq!(exponent, 8.0);
            }
            k => panic!("{k:?}"),
        }
        assert_eq!(
            l.range,
            Some(LightRange {
                radius: 5.0,
                window: RangeWindow::Hard
            })
        );
        assert_eq!(
            l.mobility,
            Mobility::Static {
                mode: BakeMode::Mixed,
                layer: LightLayer::Group("lamps".into())
            }
        );
        let m = &scene.nodes[0].primitives[0].material;
        assert_eq!(m.ambient, Vec3::splat(0.2));
        assert_eq!(m.diffuse, Vec3::new(0.3, 0.4, 0.5));
        assert_eq!(m.specular, Vec3::splat(0.9));
        assert_eq!(m.shininess, 32.0);
        assert_eq!(m.emission, Vec3::Z);
        // Invalid extras name the field.
        for (light, field) in [
            (json!({"kc": -1}), "extras.phong.kc"),
            (json!({"kc": 0, "kl": 0, "kq": 0}), "extras.phong.kc"),
            (json!({"cutoff_deg": 100}), "extras.phong.cutoff_deg"),
            (
                json!({"cutoff_deg": 30, "exponent": -1}),
                "extras.phong.exponent",
            ),
            (json!({"range": 0}), "extras.phong.range"),
            (json!({"diffuse": [1, -1, 0]}), "extras.phong.diffuse"),
            (json!({"mobility": "sometimes"}), "extras.phong.mobility"),
            (json!({"colour": [1, 1, 1]}), "extras.phong.colour"),
        ] {
            let mut bad = doc.clone();
            bad["extensions"]["KHR_lights_punctual"]["lights"][0]["extras"]["phong"] = light;
            let e = load_err(&bad);
            assert!(e.contains(field), "want {field}: {e}");
        }
        let mut bad = doc.clone();
        bad["materials"][0]["extras"]["phong"] = json!({"shininess": -2});
        let e = load_err(&bad);
        assert!(e.contains("extras.phong.shininess"), "{e}");
    }
}
