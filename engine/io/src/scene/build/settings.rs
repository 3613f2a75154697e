//! The scene-wide items: the camera, `settings`, `render` and the `shading`
//! values (a method, or the automatic choice) of render and of objects.
//!
//! Values come from `format`'s `CameraDef`, `SettingsDef`, `RenderDef` and
//! `ShadingDef`; they go, checked, to [`Builder::build`] as the
//! [`SceneCamera`], [`SceneSettings`], [`RenderSettings`] and
//! [`AutoShading`] of the loaded scene, and as each object's own method or
//! budget.

use glam::DVec3;

use super::{Builder, ObjectShading};
use crate::scene::check::{At, list};
use crate::scene::format::{
    CameraDef, ObjectDef, ProjectionDef, RenderDef, SettingsDef, ShadingDef, ToneMappingDef, up_y,
};
use crate::scene::{MAX_RENDER_EDGE, SceneCamera, SceneError};
use phong_core::auto_shading::{AutoShading, AutoShadingBudget};
use phong_core::components::{
    Camera, Projection, RenderSettings, SceneSettings, ShadingMethod, ToneMapping, Transform,
};

/// A validated `shading` value: a method, or the automatic choice.
#[derive(Clone, Copy)]
enum ShadingChoice {
    Method(ShadingMethod),
    Auto(AutoShading),
}

impl Builder<'_> {
    pub(super) fn camera(&self, c: &CameraDef) -> Result<SceneCamera, SceneError> {
        let at = self.at("camera".into());
        let transform = camera_transform(&at, c)?;
        let projection = projection(&at, &c.projection)?;
        Ok(SceneCamera {
            transform,
            camera: Camera {
                projection,
                active: c.active,
            },
        })
    }

    pub(super) fn settings(&self, s: &SettingsDef) -> Result<SceneSettings, SceneError> {
        let at = self.at("settings".into());
        let ambient = at.colour("ambient", s.ambient)?;
        let exposure = at.finite32("exposure", s.exposure)?;
        if exposure <= 0.0 {
            return Err(at.err("exposure", exposure, "must be > 0"));
        }
        let background = at.colour("background", s.background)?;
        Ok(SceneSettings {
            ambient,
            exposure,
            background,
            tone_mapping: match s.tone_mapping {
                ToneMappingDef::None => ToneMapping::None,
                ToneMappingDef::Reinhard => ToneMapping::Reinhard,
            },
        })
    }

    /// A `shading` value checked: the automatic choice's fields in range
    /// (per object only its budget may be given: the rest is the scene's).
    fn shading(
        &self,
        at: &At<'_>,
        field: &str,
        d: ShadingDef,
        scene_wide: bool,
    ) -> Result<ShadingChoice, SceneError> {
        let (max_error_codes, enter, vertex_cost) = match d {
            ShadingDef::Flat => return Ok(ShadingChoice::Method(ShadingMethod::Flat)),
            ShadingDef::Gouraud => return Ok(ShadingChoice::Method(ShadingMethod::Gouraud)),
            ShadingDef::Phong => return Ok(ShadingChoice::Method(ShadingMethod::Phong)),
            ShadingDef::Auto {
                max_error_codes,
                enter,
                vertex_cost,
            } => (max_error_codes, enter, vertex_cost),
        };
        let defaults = AutoShading::default();
        let mut auto = defaults;
        if !scene_wide {
            for (name, v) in [("enter", enter), ("vertex_cost", vertex_cost)] {
                if let Some(v) = v {
                    return Err(at.err(
                        &format!("{field}.Auto.{name}"),
                        v,
                        "only max_error_codes can be set per object (the rest is the scene's, in render.shading)",
                    ));
                }
            }
        }
        let check = |name: &str, v: Option<f64>, default: f64, ok: fn(f64) -> bool, rule: &str| {
            let v = v.unwrap_or(default);
            if v.is_finite() && ok(v) {
                Ok(v)
            } else {
                Err(at.err(&format!("{field}.Auto.{name}"), v, rule))
            }
        };
        auto.max_error_codes = check(
            "max_error_codes",
            max_error_codes,
            defaults.max_error_codes,
            |v| v > 0.0,
            "must be > 0 (8-bit sRGB codes)",
        )?;
        auto.enter = check(
            "enter",
            enter,
            defaults.enter,
            |v| v > 0.0 && v <= 1.0,
            "must be in (0, 1]",
        )?;
        auto.vertex_cost = check(
            "vertex_cost",
            vertex_cost,
            defaults.vertex_cost,
            |v| v > 0.0,
            "must be > 0",
        )?;
        Ok(ShadingChoice::Auto(auto))
    }

    /// The render settings, the scene-wide automatic choice (from `shading`
    /// or `shading_override`) and whether it overrides the objects' own.
    pub(super) fn render(
        &self,
        r: &RenderDef,
    ) -> Result<(RenderSettings, Option<AutoShading>, bool), SceneError> {
        let at = self.at("render".into());
        for (field, v) in [("width", r.width), ("height", r.height)] {
            if v == 0 || v > MAX_RENDER_EDGE {
                return Err(at.err(field, v, format!("must be in 1..={MAX_RENDER_EDGE}")));
            }
        }
        if r.msaa != 1 && r.msaa != 4 {
            return Err(at.err("msaa", r.msaa, "must be 1 or 4"));
        }
        let (shading, mut auto) = match self.shading(&at, "shading", r.shading, true)? {
            ShadingChoice::Method(m) => (m, None),
            // Objects are Phong until the first view is weighed.
            ShadingChoice::Auto(a) => (ShadingMethod::Phong, Some(a)),
        };
        let shading_override = match r.shading_override {
            None => None,
            Some(d) => match self.shading(&at, "shading_override", d, true)? {
                ShadingChoice::Method(m) => Some(m),
                ShadingChoice::Auto(a) => {
                    auto = Some(a);
                    None
                }
            },
        };
        let overrides = matches!(r.shading_override, Some(ShadingDef::Auto { .. }));
        Ok((
            RenderSettings {
                width: r.width,
                height: r.height,
                shading,
                shading_override,
                msaa: r.msaa,
            },
            auto,
            overrides,
        ))
    }
    /// Each object's shading, in file order: its own method, its own budget
    /// for the automatic choice, or the scene's (an override clears both).
    pub(super) fn object_shading(
        &self,
        objects: &[ObjectDef],
        auto_override: bool,
    ) -> Result<Vec<ObjectShading>, SceneError> {
        objects
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let at = self.item_at("object", i, &o.name);
                match (auto_override, o.shading) {
                    (true, _) | (_, None) => Ok((None, None)),
                    (false, Some(d)) => Ok(match self.shading(&at, "shading", d, false)? {
                        ShadingChoice::Method(m) => (Some(m), None),
                        ShadingChoice::Auto(a) => (
                            None,
                            Some(AutoShadingBudget {
                                max_error_codes: a.max_error_codes,
                            }),
                        ),
                    }),
                }
            })
            .collect::<Result<Vec<_>, SceneError>>()
    }
}

/// The camera's transform: `transform`, or `position` turned by `look_at`
/// and `up` (not both).
fn camera_transform(at: &At<'_>, c: &CameraDef) -> Result<Transform, SceneError> {
    Ok(match &c.transform {
        Some(t) => {
            if c.position.is_some() || c.look_at.is_some() || c.up.is_some() {
                return Err(at.err(
                    "transform",
                    "(...)",
                    "give either transform or position/look_at/up, not both",
                ));
            }
            at.transform("transform", t)?
        }
        None => {
            let position = match c.position {
                Some(p) => at.vec64("position", p)?,
                None => DVec3::ZERO,
            };
            let mut t = Transform::from_translation(position);
            match c.look_at {
                Some(target) => {
                    let target_v = at.vec64("look_at", target)?;
                    let up = c.up.unwrap_or(up_y());
                    let up_v = at.vec64("up", up)?;
                    t.rotation =
                        at.look_at("look_at", "up", position, target_v, target, up_v, up)?;
                }
                None => {
                    if let Some(up) = c.up {
                        return Err(at.err("up", list(&up.0), "up needs look_at"));
                    }
                }
            }
            t
        }
    })
}

/// The camera's projection, angles in radians, near and far planes checked.
fn projection(at: &At<'_>, p: &ProjectionDef) -> Result<Projection, SceneError> {
    Ok(match *p {
        ProjectionDef::Perspective { fov_y, near, far } => {
            let fov_y = at.finite64("projection.fov_y", fov_y)?;
            let near = at.finite64("projection.near", near)?;
            let far = at.finite64("projection.far", far)?;
            if !(fov_y > 0.0 && fov_y < 180.0) {
                return Err(at.err("projection.fov_y", fov_y, "must be in (0, 180) degrees"));
            }
            if near <= 0.0 {
                return Err(at.err(
                    "projection.near",
                    near,
                    "must be > 0 for a perspective camera",
                ));
            }
            if far <= near {
                return Err(at.err("projection.far", far, format!("must be > near ({near})")));
            }
            Projection::Perspective {
                fov_y: fov_y.to_radians(),
                near,
                far,
            }
        }
        ProjectionDef::Orthographic { height, near, far } => {
            let height = at.finite64("projection.height", height)?;
            let near = at.finite64("projection.near", near)?;
            let far = at.finite64("projection.far", far)?;
            if height <= 0.0 {
                return Err(at.err("projection.height", height, "must be > 0"));
            }
            if far <= near {
                return Err(at.err("projection.far", far, format!("must be > near ({near})")));
            }
            Projection::Orthographic { height, near, far }
        }
    })
}

#[cfg(test)]
mod tests {
    use bevy_ecs::prelude::*;

    use super::*;
    use crate::scene::parse_scene_str;
    use crate::scene::test_support::*;
    use phong_core::components::Shading;

    #[test]
    fn shading_methods_per_object_and_override() {
        let text = "Scene(render: (shading: Gouraud, shading_override: Some(Flat)), \
                    objects: [(name: \"a\", mesh: Cube(size: 1.0), shading: Phong), \
                    (name: \"b\", mesh: Cube(size: 1.0))])";
        let s = parse_scene_str(text, &scenes_dir().join("methods.ron")).unwrap();
        assert_eq!(s.render.shading, ShadingMethod::Gouraud);
        assert_eq!(s.render.shading_override, Some(ShadingMethod::Flat));
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        let a = spawned.entity("a").unwrap();
        let b = spawned.entity("b").unwrap();
        assert_eq!(
            world.get::<Shading>(a),
            Some(&Shading(ShadingMethod::Phong))
        );
        assert_eq!(world.get::<Shading>(b), None);
    }

    #[test]
    fn the_automatic_choice_scene_wide_per_object_and_as_override() {
        use phong_core::auto_shading::{AutoShading, AutoShadingBudget};
        let text = "Scene(render: (shading: Auto(max_error_codes: 6.0, vertex_cost: 2.0)), \
                    objects: [(name: \"a\", mesh: Cube(size: 1.0), shading: Some(Phong)), \
                    (name: \"b\", mesh: Cube(size: 1.0), shading: Auto(max_error_codes: 3.0)), \
                    (name: \"c\", mesh: Cube(size: 1.0))])";
        let s = parse_scene_str(text, &scenes_dir().join("auto.ron")).unwrap();
        let auto = AutoShading {
            max_error_codes: 6.0,
            vertex_cost: 2.0,
            ..AutoShading::default()
        };
        assert_eq!(s.auto_shading, Some(auto));
        assert_eq!(s.render.shading, ShadingMethod::Phong);
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        assert_eq!(world.get_resource::<AutoShading>(), Some(&auto));
        let [a, b, c] = ["a", "b", "c"].map(|n| spawned.entity(n).unwrap());
        assert_eq!(
            world.get::<Shading>(a),
            Some(&Shading(ShadingMethod::Phong))
        );
        assert_eq!(
            world.get::<AutoShadingBudget>(b),
            Some(&AutoShadingBudget {
                max_error_codes: 3.0
            })
        );
        assert_eq!(world.get::<Shading>(b), None);
        assert_eq!(world.get::<Shading>(c), None);
        assert_eq!(world.get::<AutoShadingBudget>(c), None);

        // Per object alone (the scene default stays Phong), all defaults.
        let text = "Scene(objects: [(name: \"b\", mesh: Cube(size: 1.0), shading: Some(Auto()))])";
        let s = parse_scene_str(text, &scenes_dir().join("auto.ron")).unwrap();
        assert_eq!(s.auto_shading, None);
        assert_eq!(
            s.objects[0].auto_budget,
            Some(AutoShadingBudget {
                max_error_codes: AutoShading::default().max_error_codes
            })
        );
        // A second scene spawned into the same world takes the resource away.
        s.spawn(&mut world);
        assert_eq!(world.get_resource::<AutoShading>(), None);

        // The override: every object automatic, their own methods dropped.
        let text = "Scene(render: (shading_override: Some(Auto())), \
                    objects: [(name: \"a\", mesh: Cube(size: 1.0), shading: Some(Flat))])";
        let s = parse_scene_str(text, &scenes_dir().join("auto.ron")).unwrap();
        assert_eq!(s.auto_shading, Some(AutoShading::default()));
        assert_eq!(s.render.shading_override, None);
        assert_eq!(s.objects[0].shading, None);

        // Bad values name the item and the field.
        for (text, needle) in [
            (
                "Scene(render: (shading: Auto(max_error_codes: -1.0)))",
                "render: shading.Auto.max_error_codes = -1: must be > 0",
            ),
            (
                "Scene(render: (shading: Auto(enter: 1.5)))",
                "shading.Auto.enter = 1.5: must be in (0, 1]",
            ),
            (
                "Scene(objects: [(name: \"o\", mesh: Cube(size: 1.0), shading: Some(Auto(enter: 0.5)))])",
                "object \"o\": shading.Auto.enter = 0.5: only max_error_codes can be set per object",
            ),
        ] {
            let e = parse_scene_str(text, &scenes_dir().join("auto.ron"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{e}");
        }
    }

    #[test]
    fn rejects_exposure_not_positive() {
        assert_invalid("Scene(settings: (exposure: 0))", "settings", "exposure");
        assert_invalid("Scene(settings: (exposure: -1))", "settings", "exposure");
    }

    #[test]
    fn rejects_fov_outside_0_180() {
        for bad in ["0", "180", "-10", "200"] {
            assert_invalid(
                &camera(&format!("projection: Perspective(fov_y: {bad})")),
                "camera",
                "projection.fov_y",
            );
        }
    }

    #[test]
    fn rejects_perspective_near_not_positive() {
        assert_invalid(
            &camera("projection: Perspective(near: 0)"),
            "camera",
            "projection.near",
        );
        // Orthographic cameras may have a negative near plane.
        assert!(
            parse(&camera(
                "projection: Orthographic(height: 4, near: -1, far: 10)"
            ))
            .is_ok()
        );
    }

    #[test]
    fn rejects_far_not_beyond_near() {
        assert_invalid(
            &camera("projection: Perspective(near: 1, far: 1)"),
            "camera",
            "projection.far",
        );
        assert_invalid(
            &camera("projection: Orthographic(height: 2, near: 5, far: 1)"),
            "camera",
            "projection.far",
        );
        assert_invalid(
            &camera("projection: Orthographic(height: 0)"),
            "camera",
            "projection.height",
        );
    }

    #[test]
    fn rejects_render_size_zero_or_too_large() {
        assert_invalid("Scene(render: (width: 0))", "render", "width");
        assert_invalid("Scene(render: (height: 16385))", "render", "height");
        assert!(parse("Scene(render: (width: 16384, height: 1))").is_ok());
    }

    #[test]
    fn rejects_msaa_not_1_or_4() {
        assert_invalid("Scene(render: (msaa: 2))", "render", "msaa");
        assert_invalid("Scene(render: (msaa: 0))", "render", "msaa");
    }
}
