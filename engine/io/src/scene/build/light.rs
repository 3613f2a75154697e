//! A light: its kind (directional, point or spot with its cone), colours,
//! attenuation, range, mobility and placement, converted to a [`Light`]
//! and checked with the component's rules.
//!
//! Values come from `format`'s `LightDef` (a scene light, or a glTF light
//! override filled in as one); they go to [`Builder::build`] and
//! `Builder::gltf` as the light's transform and component.

use glam::Vec3;

use super::Builder;
use crate::scene::check::{At, list, rad};
use crate::scene::format::{
    BakeModeDef, ConeDef, LayerDef, LightDef, LightKindDef, MobilityDef, WindowDef,
};
use crate::scene::{BASE_LAYER_NAME, SceneError};
use phong_core::components::{
    Attenuation, BakeMode, Light, LightKind, LightLayer, LightRange, Mobility, RangeWindow,
    SpotCone, Transform,
};
use phong_core::validate;

impl Builder<'_> {
    pub(super) fn light(
        &self,
        at: &At<'_>,
        l: &LightDef,
    ) -> Result<(Transform, Light), SceneError> {
        // The file's values become the component as written (angles in
        // radians); the component's rules are `phong_core::validate`'s,
        // checked once it is whole.
        let kind = light_kind(at, &l.kind)?;
        let a = &l.attenuation;
        let attenuation = Attenuation {
            constant: a.kc,
            linear: a.kl,
            quadratic: a.kq,
        };
        let range = l.range.as_ref().map(|r| LightRange {
            radius: r.radius,
            window: match r.window {
                WindowDef::Hard => RangeWindow::Hard,
                WindowDef::Smooth => RangeWindow::Smooth,
            },
        });
        let mobility = light_mobility(at, &l.mobility)?;
        let transform = placement(at, l)?;
        let light = Light {
            kind,
            ambient: Vec3::from_array(l.ambient.0.0),
            diffuse: Vec3::from_array(l.diffuse.0),
            specular: Vec3::from_array(l.specular.0),
            attenuation,
            range,
            enabled: l.enabled,
            mobility,
        };
        validate::light(&light).map_err(|e| at.invalid(e))?;
        Ok((transform, light))
    }
}

/// The light's kind: directions normalised, cone angles in radians (a
/// cutoff of 180 degrees is exactly pi).
fn light_kind(at: &At<'_>, k: &LightKindDef) -> Result<LightKind, SceneError> {
    Ok(match k {
        LightKindDef::Directional { direction } => LightKind::Directional {
            direction: at.direction("kind.direction", *direction)?,
        },
        LightKindDef::Point => LightKind::Point,
        LightKindDef::Spot { direction, cone } => {
            let direction = at.direction("kind.direction", *direction)?;
            let cone = match *cone {
                ConeDef::Exponent { cutoff, exponent } => SpotCone::Exponent {
                    cutoff: if cutoff == 180.0 {
                        std::f32::consts::PI
                    } else {
                        rad(cutoff)
                    },
                    exponent,
                },
                ConeDef::Smooth { inner, outer } => SpotCone::Smooth {
                    inner: rad(inner),
                    outer: rad(outer),
                },
            };
            LightKind::Spot { direction, cone }
        }
    })
}

/// The light's mobility: dynamic, or static with its bake mode and layer
/// (a group's name not empty and not the base layer's).
fn light_mobility(at: &At<'_>, m: &MobilityDef) -> Result<Mobility, SceneError> {
    Ok(match m {
        MobilityDef::Dynamic => Mobility::Dynamic,
        MobilityDef::Static { mode, layer } => Mobility::Static {
            mode: match mode {
                BakeModeDef::Baked => BakeMode::Baked,
                BakeModeDef::Mixed => BakeMode::Mixed,
            },
            layer: match layer {
                LayerDef::Base => LightLayer::Base,
                LayerDef::Group(g) => {
                    at.name_ok("mobility.layer", g)?;
                    if g == BASE_LAYER_NAME {
                        return Err(at.err(
                            "mobility.layer",
                            format!("Group(\"{g}\")"),
                            "\"base\" is the base layer: write `layer: Base`",
                        ));
                    }
                    LightLayer::Group(g.clone())
                }
            },
        },
    })
}

/// Where the light sits: `transform`, or `position` (not both), else the
/// identity.
fn placement(at: &At<'_>, l: &LightDef) -> Result<Transform, SceneError> {
    Ok(match (&l.transform, l.position) {
        (Some(_), Some(p)) => {
            return Err(at.err(
                "position",
                list(&p.0),
                "give either position or transform, not both",
            ));
        }
        (Some(t), None) => at.transform("transform", t)?,
        (None, Some(p)) => Transform::from_translation(at.vec64("position", p)?),
        (None, None) => Transform::IDENTITY,
    })
}

#[cfg(test)]
mod tests {
    use glam::DVec3;

    use super::*;
    use crate::scene::test_support::*;

    #[test]
    fn light_fields_convert() {
        let s = parse(&light(
            "kind: Spot(direction: [0, -2, 0], cone: Smooth(inner: 10, outer: 20)), \
             attenuation: (kq: 1, kc: 0), range: (radius: 4, window: Smooth), enabled: false, \
             mobility: Static(mode: Mixed, layer: Group(\"bank\")), position: [1, 2, 3]",
        ))
        .unwrap();
        let l = &s.lights[0];
        assert_eq!(l.transform.translation, DVec3::new(1.0, 2.0, 3.0));
        let LightKind::Spot { direction, cone } = l.light.kind else {
            panic!()
        };
        assert_eq!(direction, Vec3::new(0.0, -1.0, 0.0));
        let SpotCone::Smooth { inner, outer } = cone else {
            panic!()
        };
        assert!(
            (inner - 10f32.to_radians()).abs() < 1e-7 && (outer - 20f32.to_radians()).abs() < 1e-7
        );
        assert_eq!(l.light.attenuation, Attenuation::INVERSE_SQUARE);
        assert_eq!(
            l.light.range,
            Some(LightRange {
                radius: 4.0,
                window: RangeWindow::Smooth
            })
        );
        assert!(!l.light.enabled);
        assert_eq!(
            l.light.mobility,
            Mobility::Static {
                mode: BakeMode::Mixed,
                layer: LightLayer::Group("bank".into())
            }
        );
    }

    #[test]
    fn spot_cutoff_round_trips_degrees_to_radians() {
        for deg in [0.0f32, 12.5, 30.0, 45.0, 89.9, 90.0] {
            let s = parse(&spot(&format!("Exponent(cutoff: {deg}, exponent: 2)"))).unwrap();
            let LightKind::Spot {
                cone: SpotCone::Exponent { cutoff, exponent },
                ..
            } = s.lights[0].light.kind
            else {
                panic!()
            };
            assert_eq!(exponent, 2.0);
            assert!((cutoff - deg.to_radians()).abs() <= 1e-7, "{deg}: {cutoff}");
            assert!((cutoff.to_degrees() - deg).abs() <= 1e-4, "{deg}: {cutoff}");
        }
        let s = parse(&spot("Exponent(cutoff: 180)")).unwrap();
        assert_eq!(
            s.lights[0].light.kind,
            LightKind::Spot {
                direction: Vec3::NEG_Y,
                cone: SpotCone::Exponent {
                    cutoff: std::f32::consts::PI,
                    exponent: 0.0
                }
            }
        );
    }

    #[test]
    fn rejects_negative_attenuation_coefficient() {
        let m = assert_invalid(
            &light("kind: Point, attenuation: (kc: -1)"),
            LIGHT,
            "attenuation.kc",
        );
        assert_eq!(
            m,
            format!("{FILE}: light \"lamp\": attenuation.kc = -1: coefficients must be >= 0")
        );
        assert_invalid(
            &light("kind: Point, attenuation: (kq: -0.5)"),
            LIGHT,
            "attenuation.kq",
        );
    }

    #[test]
    fn rejects_all_attenuation_coefficients_zero() {
        assert_invalid(
            &light("kind: Point, attenuation: (kc: 0, kl: 0, kq: 0)"),
            LIGHT,
            "attenuation",
        );
        assert!(parse(&light("kind: Point, attenuation: (kc: 0, kl: 0, kq: 1)")).is_ok());
    }

    #[test]
    fn rejects_spot_cutoff_outside_0_90_and_not_180() {
        for bad in ["90.5", "-1", "120", "179.9", "180.1"] {
            assert_invalid(
                &spot(&format!("Exponent(cutoff: {bad})")),
                LIGHT,
                "kind.cone.cutoff",
            );
        }
    }

    #[test]
    fn rejects_negative_spot_exponent() {
        assert_invalid(
            &spot("Exponent(cutoff: 30, exponent: -1)"),
            LIGHT,
            "kind.cone.exponent",
        );
    }

    #[test]
    fn rejects_smooth_cone_inner_not_below_outer() {
        assert_invalid(
            &spot("Smooth(inner: 30, outer: 30)"),
            LIGHT,
            "kind.cone.inner",
        );
        assert_invalid(
            &spot("Smooth(inner: 40, outer: 30)"),
            LIGHT,
            "kind.cone.inner",
        );
    }

    #[test]
    fn rejects_smooth_cone_outer_above_90() {
        assert_invalid(
            &spot("Smooth(inner: 10, outer: 91)"),
            LIGHT,
            "kind.cone.outer",
        );
    }

    #[test]
    fn rejects_range_not_positive() {
        assert_invalid(
            &light("kind: Point, range: (radius: 0)"),
            LIGHT,
            "range.radius",
        );
        assert_invalid(
            &light("kind: Point, range: Some((radius: -2))"),
            LIGHT,
            "range.radius",
        );
    }

    #[test]
    fn rejects_zero_length_light_direction() {
        assert_invalid(
            &light("kind: Directional(direction: [0, 0, 0])"),
            LIGHT,
            "kind.direction",
        );
    }

    #[test]
    fn rejects_zero_length_spot_direction() {
        assert_invalid(
            &light("kind: Spot(direction: [0, 0, 0], cone: Exponent(cutoff: 30))"),
            LIGHT,
            "kind.direction",
        );
    }
}
