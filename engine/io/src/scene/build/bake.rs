//! The baked-lighting settings: `lightmaps` (checked with the baker's
//! rules into [`BakeSettings`]) and `light_layers` (the run-time weight of
//! each lightmap layer, into [`LightLayers`]).
//!
//! Values come from `format`'s `LightmapsDef` and `LayerWeightDef`; the
//! layers' names are checked against the groups of the scene's static
//! lights and its glTF files' once those are loaded. They go to
//! [`Builder::build`] as [`LoadedScene::bake`](crate::scene::LoadedScene::bake)
//! and `light_layers`.

use std::collections::{BTreeMap, BTreeSet};

use super::Builder;
use crate::scene::format::{LayerWeightDef, LightmapsDef, NamedMap};
use crate::scene::{
    BASE_LAYER_NAME, MAX_ATLAS_SIZE, MAX_SHADOW_SAMPLES, MIN_ATLAS_SIZE, SceneError, SceneGltf,
};
use phong_core::components::{Light, LightLayer, Mobility, Transform};
use phong_core::lightmap::{BakeSettings, LayerWeight, LightLayers};

impl Builder<'_> {
    /// Validates `lightmaps` with the baker's rules.
    pub(super) fn lightmaps(&self, l: &LightmapsDef) -> Result<BakeSettings, SceneError> {
        let at = self.at("lightmaps".into());
        let texels_per_metre = at.finite64("texels_per_metre", l.texels_per_metre)?;
        if texels_per_metre <= 0.0 {
            return Err(at.err("texels_per_metre", texels_per_metre, "must be > 0"));
        }
        if l.gutter_texels < 2 {
            return Err(at.err("gutter_texels", l.gutter_texels, "must be at least 2"));
        }
        if !(MIN_ATLAS_SIZE..=MAX_ATLAS_SIZE).contains(&l.max_atlas_size) {
            return Err(at.err(
                "max_atlas_size",
                l.max_atlas_size,
                format!("must be in {MIN_ATLAS_SIZE}..={MAX_ATLAS_SIZE}"),
            ));
        }
        let chart_angle_degrees = at.finite64("chart_angle_degrees", l.chart_angle_degrees)?;
        if !(0.0..90.0).contains(&chart_angle_degrees) {
            return Err(at.err(
                "chart_angle_degrees",
                chart_angle_degrees,
                "must be in [0, 90) degrees",
            ));
        }
        if !(1..=MAX_SHADOW_SAMPLES).contains(&l.shadow_samples) {
            return Err(at.err(
                "shadow_samples",
                l.shadow_samples,
                format!("must be in 1..={MAX_SHADOW_SAMPLES}"),
            ));
        }
        let light_radius = at.finite64("light_radius", l.light_radius)?;
        if light_radius < 0.0 {
            return Err(at.err("light_radius", light_radius, "must be >= 0"));
        }
        Ok(BakeSettings {
            texels_per_metre,
            gutter_texels: l.gutter_texels,
            max_atlas_size: l.max_atlas_size,
            chart_angle_degrees,
            shadow_samples: l.shadow_samples,
            light_radius,
            force_visible: false,
        })
    }

    /// Validates the names and values of `light_layers` (whether the groups
    /// exist is checked by [`Self::light_layers`] once the glTF files are
    /// loaded).
    pub(super) fn light_layer_weights(
        &self,
        layers: &NamedMap<LayerWeightDef>,
    ) -> Result<Vec<(String, LayerWeight)>, SceneError> {
        let mut out: Vec<(String, LayerWeight)> = Vec::with_capacity(layers.0.len());
        for (i, (name, def)) in layers.0.iter().enumerate() {
            let at = self.item_at("light_layer", i, name);
            at.name_ok("name", name)?;
            if out.iter().any(|(n, _)| n == name) {
                return Err(at.err("name", format!("\"{name}\""), "duplicate light layer name"));
            }
            let weight = def.weight();
            if let Err(reason) = weight.validate() {
                let (field, value) = match def {
                    LayerWeightDef::Dimmed(w) => ("Dimmed", format!("Dimmed({w})")),
                    LayerWeightDef::Flicker { pattern, rate_hz } => {
                        let pattern_ok = LayerWeight::Flicker {
                            pattern: pattern.clone(),
                            rate_hz: 1.0,
                        }
                        .validate()
                        .is_ok();
                        if pattern_ok {
                            ("Flicker.rate_hz", rate_hz.to_string())
                        } else {
                            ("Flicker.pattern", format!("{pattern:?}"))
                        }
                    }
                    LayerWeightDef::On | LayerWeightDef::Off => ("name", format!("\"{name}\"")),
                };
                return Err(at.err(field, value, reason));
            }
            out.push((name.clone(), weight));
        }
        Ok(out)
    }

    /// Builds [`LightLayers`]: `"base"` is the base layer; every other name
    /// must be the group of some static light (of the scene or its glTF
    /// files, after overrides), so a typo is an error rather than a silent
    /// no-op.
    pub(super) fn light_layers(
        &self,
        weights: Vec<(String, LayerWeight)>,
        lights: &[(Transform, Light)],
        gltf: &[SceneGltf],
    ) -> Result<LightLayers, SceneError> {
        let mut used: BTreeSet<&str> = BTreeSet::new();
        let gltf_lights = gltf.iter().flat_map(|g| {
            g.scene.nodes.iter().enumerate().filter_map(move |(i, n)| {
                match g.lights.iter().find(|o| o.node == i) {
                    Some(o) => Some(&o.light),
                    None => n.light.as_ref().map(|l| &l.light),
                }
            })
        });
        for l in lights.iter().map(|(_, l)| l).chain(gltf_lights) {
            if let Mobility::Static {
                layer: LightLayer::Group(g),
                ..
            } = &l.mobility
            {
                used.insert(g);
            }
        }
        let mut out = LightLayers {
            base: LayerWeight::On,
            groups: BTreeMap::new(),
        };
        for (i, (name, weight)) in weights.into_iter().enumerate() {
            if name == BASE_LAYER_NAME {
                out.base = weight;
                continue;
            }
            if !used.contains(name.as_str()) {
                let at = self.item_at("light_layer", i, &name);
                let known: Vec<String> = used.iter().map(|g| format!("\"{g}\"")).collect();
                let reason = if known.is_empty() {
                    "no static light uses this group (no static light has a Group layer)".into()
                } else {
                    format!(
                        "no static light uses this group (groups in use: {}, and \"{BASE_LAYER_NAME}\")",
                        known.join(", ")
                    )
                };
                return Err(at.err("name", format!("\"{name}\""), reason));
            }
            out.groups.insert(name, weight);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use bevy_ecs::prelude::*;

    use super::*;
    use crate::scene::load_scene;
    use crate::scene::test_support::*;
    use phong_core::components::StaticGeometry;

    #[test]
    fn lightmaps_default_to_the_bake_defaults() {
        let s = parse("Scene()").unwrap();
        assert_eq!(s.bake, BakeSettings::default());
        let s = parse("Scene(lightmaps: ())").unwrap();
        assert_eq!(s.bake, BakeSettings::default());
        let s = parse("Scene(lightmaps: Lightmaps(texels_per_metre: 8))").unwrap();
        assert_eq!(
            s.bake,
            BakeSettings {
                texels_per_metre: 8.0,
                ..BakeSettings::default()
            }
        );
    }

    #[test]
    fn lightmaps_fields_are_read() {
        let s = parse(
            "Scene(lightmaps: (texels_per_metre: 12.5, gutter_texels: 3, max_atlas_size: 1024, \
             chart_angle_degrees: 30, shadow_samples: 16, light_radius: 0.05))",
        )
        .unwrap();
        assert_eq!(
            s.bake,
            BakeSettings {
                texels_per_metre: 12.5,
                gutter_texels: 3,
                max_atlas_size: 1024,
                chart_angle_degrees: 30.0,
                shadow_samples: 16,
                light_radius: 0.05,
                force_visible: false,
            }
        );
        // Edges of the valid ranges.
        let s = parse(
            "Scene(lightmaps: (gutter_texels: 2, max_atlas_size: 64, chart_angle_degrees: 0, \
             shadow_samples: 256, light_radius: 0))",
        )
        .unwrap();
        assert_eq!((s.bake.max_atlas_size, s.bake.shadow_samples), (64, 256));
        parse("Scene(lightmaps: (max_atlas_size: 16384, chart_angle_degrees: 89.9))").unwrap();
    }

    #[test]
    fn bad_lightmaps_fields_name_the_field() {
        let lm = |f: &str| format!("Scene(lightmaps: ({f}))");
        for (fields, field) in [
            ("texels_per_metre: 0", "texels_per_metre"),
            ("texels_per_metre: -4", "texels_per_metre"),
            ("texels_per_metre: inf", "texels_per_metre"),
            ("texels_per_metre: NaN", "texels_per_metre"),
            ("gutter_texels: 1", "gutter_texels"),
            ("gutter_texels: 0", "gutter_texels"),
            ("max_atlas_size: 32", "max_atlas_size"),
            ("max_atlas_size: 16385", "max_atlas_size"),
            ("chart_angle_degrees: 90", "chart_angle_degrees"),
            ("chart_angle_degrees: -1", "chart_angle_degrees"),
            ("shadow_samples: 0", "shadow_samples"),
            ("shadow_samples: 257", "shadow_samples"),
            ("light_radius: -0.5", "light_radius"),
            ("light_radius: inf", "light_radius"),
        ] {
            assert_invalid(&lm(fields), "lightmaps", field);
        }
        let m = assert_invalid(&lm("gutter_texels: 1"), "lightmaps", "gutter_texels");
        assert!(m.ends_with("gutter_texels = 1: must be at least 2"), "{m}");
        // Unknown fields and wrong types are parse errors.
        for bad in [
            "texel_density: 4",
            "gutter_texels: -2",
            "shadow_samples: 1.5",
        ] {
            let e = parse(&lm(bad)).unwrap_err();
            assert!(matches!(e, SceneError::Parse { .. }), "{bad}: {e}");
        }
    }

    /// A scene with static lights in the groups "hall_a" and "hall_b" (and
    /// one on the base layer), and `light_layers: { layers }`.
    fn layered(layers: &str) -> String {
        format!(
            "Scene(lights: [\
             (name: \"a\", kind: Point, mobility: Static(layer: Group(\"hall_a\"))), \
             (name: \"b\", kind: Point, mobility: Static(mode: Mixed, layer: Group(\"hall_b\"))), \
             (name: \"c\", kind: Point, mobility: Static()), \
             (name: \"d\", kind: Point)], \
             light_layers: {{ {layers} }})"
        )
    }

    #[test]
    fn light_layers_are_read_and_inserted_as_a_resource() {
        let s = parse(&layered(
            "\"hall_a\": On, \"hall_b\": Flicker(pattern: \"mmamammmmammamamaaamammma\", \
             rate_hz: 10.0), \"base\": Dimmed(0.5)",
        ))
        .unwrap();
        let want = LightLayers {
            base: LayerWeight::Dimmed(0.5),
            groups: BTreeMap::from([
                ("hall_a".to_string(), LayerWeight::On),
                (
                    "hall_b".to_string(),
                    LayerWeight::Flicker {
                        pattern: "mmamammmmammamamaaamammma".into(),
                        rate_hz: 10.0,
                    },
                ),
            ]),
        };
        assert_eq!(s.light_layers, want);
        let mut world = World::new();
        s.spawn(&mut world);
        assert_eq!(*world.resource::<LightLayers>(), want);
        // Off, and the default rate.
        let s = parse(&layered(
            "\"hall_a\": Off, \"hall_b\": Flicker(pattern: \"az\")",
        ))
        .unwrap();
        assert_eq!(s.light_layers.groups["hall_a"], LayerWeight::Off);
        assert_eq!(
            s.light_layers.groups["hall_b"],
            LayerWeight::Flicker {
                pattern: "az".into(),
                rate_hz: 10.0
            }
        );
        assert_eq!(s.light_layers.base, LayerWeight::On);
        // None given: every layer on, still inserted.
        let s = parse("Scene()").unwrap();
        assert_eq!(s.light_layers, LightLayers::default());
        let mut world = World::new();
        s.spawn(&mut world);
        assert_eq!(*world.resource::<LightLayers>(), LightLayers::default());
    }

    #[test]
    fn bad_light_layers_name_the_layer_and_field() {
        let m = assert_invalid(
            &layered("\"hall_b\": Flicker(pattern: \"mmA\")"),
            "light_layer \"hall_b\"",
            "Flicker.pattern",
        );
        assert!(m.contains("a..z"), "{m}");
        assert_invalid(
            &layered("\"hall_b\": Flicker(pattern: \"\")"),
            "light_layer \"hall_b\"",
            "Flicker.pattern",
        );
        for rate in ["0", "-2", "inf", "NaN"] {
            assert_invalid(
                &layered(&format!(
                    "\"hall_b\": Flicker(pattern: \"am\", rate_hz: {rate})"
                )),
                "light_layer \"hall_b\"",
                "Flicker.rate_hz",
            );
        }
        assert_invalid(
            &layered("\"hall_a\": Dimmed(-0.5)"),
            "light_layer \"hall_a\"",
            "Dimmed",
        );
        assert_invalid(
            &layered("\"base\": Dimmed(inf)"),
            "light_layer \"base\"",
            "Dimmed",
        );
        assert_invalid(&layered("\"\": On"), "light_layer #0", "name");
        let m = assert_invalid(
            &layered("\"hall_a\": On, \"hall_a\": Off"),
            "light_layer \"hall_a\"",
            "name",
        );
        assert!(m.contains("duplicate"), "{m}");
        // A group no static light uses: most likely a typo.
        let m = assert_invalid(
            &layered("\"hall_c\": Off"),
            "light_layer \"hall_c\"",
            "name",
        );
        assert!(
            m.contains("no static light uses this group") && m.contains("\"hall_a\", \"hall_b\""),
            "{m}"
        );
        // A dynamic light's layer does not count (it has none), nor does a
        // scene without groups.
        assert_invalid(
            "Scene(lights: [(name: \"d\", kind: Point)], light_layers: { \"lamps\": Off })",
            "light_layer \"lamps\"",
            "name",
        );
        // "base" is the base layer, not a group name.
        let m = assert_invalid(
            &light("kind: Point, mobility: Static(layer: Group(\"base\"))"),
            LIGHT,
            "mobility.layer",
        );
        assert!(m.contains("layer: Base"), "{m}");
        // Unknown variants are parse errors.
        let e = parse(&layered("\"hall_a\": Blink")).unwrap_err();
        assert!(matches!(e, SceneError::Parse { .. }), "{e}");
        let e = parse(&layered("\"hall_a\": Flicker(pattern: \"am\", speed: 2)")).unwrap_err();
        assert!(matches!(e, SceneError::Parse { .. }), "{e}");
    }

    #[test]
    fn light_layers_see_gltf_groups_and_overrides() {
        // The corridor's lamps are on the base layer and in the groups
        // "hall_a" and "hall_b" (glTF extras).
        let text = "Scene(gltf: [(path: \"../corridor/corridor.gltf\")], \
                    light_layers: { \"hall_a\": Dimmed(2), \"hall_b\": Off, \"base\": Off })";
        let s = parse_in_scenes(text).unwrap();
        assert_eq!(s.light_layers.groups["hall_a"], LayerWeight::Dimmed(2.0));
        assert_eq!(s.light_layers.groups["hall_b"], LayerWeight::Off);
        // glTF files name the base layer "base" too.
        assert_eq!(s.light_layers.base, LayerWeight::Off);
        assert_eq!(s.light_layers.groups.len(), 2);
        // An override moving a lamp to a new group makes that group usable.
        let text = "Scene(gltf: [(path: \"../corridor/corridor.gltf\", lights: { \
                    \"lamp_00\": (mobility: Static(layer: Group(\"night\"))) })], \
                    light_layers: { \"night\": Off })";
        let s = parse_in_scenes(text).unwrap();
        assert_eq!(s.light_layers.groups["night"], LayerWeight::Off);
        let text = "Scene(gltf: [(path: \"../corridor/corridor.gltf\")], \
                    light_layers: { \"hall_z\": Off })";
        let e = parse_in_scenes(text).unwrap_err();
        let SceneError::Invalid { item, field, .. } = &e else {
            panic!("{e}")
        };
        assert_eq!(
            (item.as_str(), field.as_str()),
            ("light_layer \"hall_z\"", "name")
        );
    }

    #[test]
    fn corridor_scene_is_static_with_lightmaps_and_layers() {
        let s = load_scene(&scenes_dir().join("corridor.ron")).unwrap_or_else(|e| panic!("{e}"));
        assert!(s.gltf[0].is_static);
        let crate_obj = s.objects.iter().find(|o| o.name == "crate").unwrap();
        assert!(!crate_obj.is_static, "the crate stays dynamic");
        assert!(s.bake.texels_per_metre > 0.0);
        assert_eq!(s.light_layers.groups.get("hall_a"), Some(&LayerWeight::On));
        assert!(matches!(
            s.light_layers.groups.get("hall_b"),
            Some(LayerWeight::Flicker { .. })
        ));
        let mut world = World::new();
        let spawned = s.spawn(&mut world);
        let mut q = world.query_filtered::<Entity, With<StaticGeometry>>();
        assert_eq!(
            q.iter(&world).count(),
            spawned.gltf[0].spawned.primitives.len()
        );
        assert!(
            world
                .get::<StaticGeometry>(spawned.entity("crate").unwrap())
                .is_none()
        );
    }
}
