//! The file format: the serde types a scene file is read into, with the
//! defaults of every field a file may leave out.
//!
//! Data comes from RON text (`parse_scene_str_with` reads it into a
//! [`SceneDef`]; the format is documented in `docs/scene-format.md`). The
//! values are as written (degrees, unchecked numbers, names as strings); they
//! go to `build`, which checks and converts them. `deny_unknown_fields`
//! everywhere, so a misspelt field is a parse error with its position.

use std::fmt;
use std::marker::PhantomData;

use serde::Deserialize;
use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};

use phong_core::components::PhongMaterial;
use phong_core::lightmap::{BakeSettings, LayerWeight};
use phong_core::mesh;

/// A fixed-length list written as `[a, b, c]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Arr<T, const N: usize>(pub(super) [T; N]);

impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Deserialize<'de> for Arr<T, N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T, const N: usize>(PhantomData<T>);
        impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Visitor<'de> for V<T, N> {
            type Value = Arr<T, N>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "a list of {N} numbers `[...]`")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                let mut out = [T::default(); N];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                if seq.next_element::<de::IgnoredAny>()?.is_some() {
                    return Err(de::Error::invalid_length(N + 1, &self));
                }
                Ok(Arr(out))
            }
        }
        d.deserialize_seq(V::<T, N>(PhantomData))
    }
}

pub(super) type F3 = Arr<f32, 3>;
pub(super) type D3 = Arr<f64, 3>;

/// A map `{ "name": value }` kept in file order, duplicates preserved (so
/// that validation can name them).
#[derive(Debug)]
pub(super) struct NamedMap<T>(pub(super) Vec<(String, T)>);

impl<T> Default for NamedMap<T> {
    fn default() -> Self {
        Self(Vec::new())
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for NamedMap<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for V<T> {
            type Value = NamedMap<T>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a map { \"name\": (...) }")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, T>()? {
                    out.push((k, v));
                }
                Ok(NamedMap(out))
            }
        }
        d.deserialize_map(V(PhantomData))
    }
}

fn yes() -> bool {
    true
}
fn ones() -> F3 {
    Arr([1.0; 3])
}
pub(super) fn up_y() -> D3 {
    Arr([0.0, 1.0, 0.0])
}
fn d_fov() -> f64 {
    60.0
}
fn d_near() -> f64 {
    0.1
}
fn d_far() -> f64 {
    100.0
}
fn d_one_u32() -> u32 {
    1
}
fn d_segments() -> u32 {
    32
}
fn d_rings() -> u32 {
    16
}
fn d_crease() -> f32 {
    mesh::DEFAULT_CREASE_ANGLE_DEGREES
}
fn d_cutoff() -> f32 {
    0.5
}
fn d_flicker_rate() -> f32 {
    10.0
}

#[derive(Deserialize)]
#[serde(rename = "Scene", deny_unknown_fields)]
pub(super) struct SceneDef {
    #[serde(default)]
    pub(super) camera: CameraDef,
    #[serde(default)]
    pub(super) settings: SettingsDef,
    #[serde(default)]
    pub(super) render: RenderDef,
    #[serde(default)]
    pub(super) materials: NamedMap<MaterialDef>,
    #[serde(default)]
    pub(super) objects: Vec<ObjectDef>,
    #[serde(default)]
    pub(super) lights: Vec<LightDef>,
    #[serde(default)]
    pub(super) gltf: Vec<GltfDef>,
    #[serde(default)]
    pub(super) lightmaps: LightmapsDef,
    #[serde(default)]
    pub(super) light_layers: NamedMap<LayerWeightDef>,
}

/// `lightmaps: (...)`: the bake settings, every field optional with the
/// value of [`BakeSettings::default`].
#[derive(Deserialize)]
#[serde(rename = "Lightmaps", deny_unknown_fields, default)]
pub(super) struct LightmapsDef {
    pub(super) texels_per_metre: f64,
    pub(super) gutter_texels: u32,
    pub(super) max_atlas_size: u32,
    pub(super) chart_angle_degrees: f64,
    pub(super) shadow_samples: u32,
    pub(super) light_radius: f64,
}

impl Default for LightmapsDef {
    fn default() -> Self {
        let d = BakeSettings::default();
        Self {
            texels_per_metre: d.texels_per_metre,
            gutter_texels: d.gutter_texels,
            max_atlas_size: d.max_atlas_size,
            chart_angle_degrees: d.chart_angle_degrees,
            shadow_samples: d.shadow_samples,
            light_radius: d.light_radius,
        }
    }
}

/// A layer's weight in `light_layers`.
#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(super) enum LayerWeightDef {
    On,
    Off,
    Dimmed(f32),
    Flicker {
        pattern: String,
        #[serde(default = "d_flicker_rate")]
        rate_hz: f32,
    },
}

impl LayerWeightDef {
    pub(super) fn weight(&self) -> LayerWeight {
        match self {
            LayerWeightDef::On => LayerWeight::On,
            LayerWeightDef::Off => LayerWeight::Off,
            LayerWeightDef::Dimmed(w) => LayerWeight::Dimmed(*w),
            LayerWeightDef::Flicker { pattern, rate_hz } => LayerWeight::Flicker {
                pattern: pattern.clone(),
                rate_hz: *rate_hz,
            },
        }
    }
}

#[derive(Deserialize)]
#[serde(rename = "Gltf", deny_unknown_fields)]
pub(super) struct GltfDef {
    pub(super) path: String,
    #[serde(default)]
    pub(super) transform: Option<TransformDef>,
    #[serde(default)]
    pub(super) camera: Option<String>,
    #[serde(default)]
    pub(super) materials: NamedMap<String>,
    #[serde(default)]
    pub(super) lights: NamedMap<LightOverrideDef>,
    #[serde(default, rename = "static")]
    pub(super) is_static: bool,
}

/// A light override: the fields of [`LightDef`] except name, position,
/// transform and parent; `kind` defaults to the glTF light's own kind.
#[derive(Deserialize)]
#[serde(rename = "Light", deny_unknown_fields)]
pub(super) struct LightOverrideDef {
    #[serde(default)]
    pub(super) kind: Option<LightKindDef>,
    #[serde(default)]
    pub(super) ambient: F3Zero,
    #[serde(default = "ones")]
    pub(super) diffuse: F3,
    #[serde(default = "ones")]
    pub(super) specular: F3,
    #[serde(default)]
    pub(super) attenuation: AttenuationDef,
    #[serde(default)]
    pub(super) range: Option<RangeDef>,
    #[serde(default = "yes")]
    pub(super) enabled: bool,
    #[serde(default)]
    pub(super) mobility: MobilityDef,
}

#[derive(Deserialize)]
#[serde(rename = "Camera", deny_unknown_fields, default)]
pub(super) struct CameraDef {
    pub(super) position: Option<D3>,
    pub(super) look_at: Option<D3>,
    pub(super) up: Option<D3>,
    pub(super) transform: Option<TransformDef>,
    pub(super) projection: ProjectionDef,
    pub(super) active: bool,
}

impl Default for CameraDef {
    fn default() -> Self {
        Self {
            position: None,
            look_at: None,
            up: None,
            transform: None,
            projection: ProjectionDef::default(),
            active: true,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) enum ProjectionDef {
    Perspective {
        #[serde(default = "d_fov")]
        fov_y: f64,
        #[serde(default = "d_near")]
        near: f64,
        #[serde(default = "d_far")]
        far: f64,
    },
    Orthographic {
        height: f64,
        #[serde(default = "d_near")]
        near: f64,
        #[serde(default = "d_far")]
        far: f64,
    },
}

impl Default for ProjectionDef {
    fn default() -> Self {
        Self::Perspective {
            fov_y: d_fov(),
            near: d_near(),
            far: d_far(),
        }
    }
}

#[derive(Deserialize)]
#[serde(rename = "Transform", deny_unknown_fields, default)]
pub(super) struct TransformDef {
    pub(super) translation: D3,
    pub(super) rotation: RotationDef,
    pub(super) scale: D3,
}

impl Default for TransformDef {
    fn default() -> Self {
        Self {
            translation: Arr([0.0; 3]),
            rotation: RotationDef::Euler(0.0, 0.0, 0.0),
            scale: Arr([1.0; 3]),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) enum RotationDef {
    /// Degrees about the parent's X, then Y, then Z axes.
    Euler(f64, f64, f64),
    /// Local -Z towards `target` (parent space), local +Y towards `up`.
    LookAt {
        target: D3,
        #[serde(default = "up_y")]
        up: D3,
    },
    /// A quaternion (x, y, z, w), normalised on load.
    Quat(f64, f64, f64, f64),
}

#[derive(Deserialize)]
#[serde(rename = "Settings", deny_unknown_fields, default)]
pub(super) struct SettingsDef {
    pub(super) ambient: F3,
    pub(super) exposure: f32,
    pub(super) background: F3,
    pub(super) tone_mapping: ToneMappingDef,
}

impl Default for SettingsDef {
    fn default() -> Self {
        Self {
            ambient: Arr([0.0; 3]),
            exposure: 1.0,
            background: Arr([0.0; 3]),
            tone_mapping: ToneMappingDef::None,
        }
    }
}

#[derive(Deserialize, Default)]
pub(super) enum ToneMappingDef {
    #[default]
    None,
    Reinhard,
}

#[derive(Deserialize)]
#[serde(rename = "Render", deny_unknown_fields, default)]
pub(super) struct RenderDef {
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) shading: ShadingDef,
    pub(super) shading_override: Option<ShadingDef>,
    pub(super) msaa: u32,
}

impl Default for RenderDef {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            shading: ShadingDef::Phong,
            shading_override: None,
            msaa: 1,
        }
    }
}

#[derive(Deserialize, Default, Clone, Copy)]
pub(super) enum ShadingDef {
    Flat,
    Gouraud,
    #[default]
    Phong,
    /// The automatic choice (`phong_core::auto_shading`); a field left out
    /// takes the engine's default.
    Auto {
        #[serde(default)]
        max_error_codes: Option<f64>,
        #[serde(default)]
        enter: Option<f64>,
        #[serde(default)]
        vertex_cost: Option<f64>,
    },
}

#[derive(Deserialize)]
#[serde(rename = "Material", deny_unknown_fields, default)]
pub(super) struct MaterialDef {
    pub(super) ambient: F3,
    pub(super) diffuse: F3,
    pub(super) specular: F3,
    pub(super) shininess: f32,
    pub(super) emission: F3,
    pub(super) alpha: f32,
    pub(super) alpha_mode: AlphaModeDef,
    pub(super) diffuse_map: Option<MapDef>,
    pub(super) specular_map: Option<MapDef>,
    pub(super) emission_map: Option<MapDef>,
    pub(super) ambient_map: Option<MapDef>,
    pub(super) gloss_from_specular_alpha: bool,
    pub(super) two_sided: bool,
}

impl Default for MaterialDef {
    fn default() -> Self {
        let d = PhongMaterial::default();
        Self {
            ambient: Arr(d.ambient.to_array()),
            diffuse: Arr(d.diffuse.to_array()),
            specular: Arr(d.specular.to_array()),
            shininess: d.shininess,
            emission: Arr(d.emission.to_array()),
            alpha: d.alpha,
            alpha_mode: AlphaModeDef::Opaque,
            diffuse_map: None,
            specular_map: None,
            emission_map: None,
            ambient_map: None,
            gloss_from_specular_alpha: d.gloss_from_specular_alpha,
            two_sided: d.two_sided,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) enum AlphaModeDef {
    Opaque,
    Mask {
        #[serde(default = "d_cutoff")]
        cutoff: f32,
    },
    Blend,
}

#[derive(Deserialize)]
#[serde(rename = "Map", deny_unknown_fields)]
pub(super) struct MapDef {
    pub(super) path: String,
    #[serde(default)]
    pub(super) uv_set: u32,
    #[serde(default)]
    pub(super) transform: UvTransformDef,
    #[serde(default = "yes")]
    pub(super) srgb: bool,
    #[serde(default)]
    pub(super) sampler: SamplerDef,
}

/// A map's sampler; every field optional (repeat wrap, linear filters).
#[derive(Deserialize, Default)]
#[serde(rename = "Sampler", deny_unknown_fields, default)]
pub(super) struct SamplerDef {
    pub(super) wrap_u: WrapDef,
    pub(super) wrap_v: WrapDef,
    pub(super) mag_filter: FilterDef,
    pub(super) min_filter: FilterDef,
    pub(super) mipmap_filter: FilterDef,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename = "WrapMode")]
pub(super) enum WrapDef {
    #[default]
    Repeat,
    MirroredRepeat,
    ClampToEdge,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename = "FilterMode")]
pub(super) enum FilterDef {
    Nearest,
    #[default]
    Linear,
}

impl SamplerDef {
    pub(super) fn settings(&self) -> phong_core::components::SamplerSettings {
        use phong_core::components::{FilterMode, WrapMode};
        let wrap = |w: WrapDef| match w {
            WrapDef::Repeat => WrapMode::Repeat,
            WrapDef::MirroredRepeat => WrapMode::MirroredRepeat,
            WrapDef::ClampToEdge => WrapMode::ClampToEdge,
        };
        let filter = |f: FilterDef| match f {
            FilterDef::Nearest => FilterMode::Nearest,
            FilterDef::Linear => FilterMode::Linear,
        };
        phong_core::components::SamplerSettings {
            wrap_u: wrap(self.wrap_u),
            wrap_v: wrap(self.wrap_v),
            mag_filter: filter(self.mag_filter),
            min_filter: filter(self.min_filter),
            mipmap_filter: filter(self.mipmap_filter),
        }
    }
}

#[derive(Deserialize)]
#[serde(rename = "UvTransform", deny_unknown_fields, default)]
pub(super) struct UvTransformDef {
    pub(super) offset: Arr<f32, 2>,
    pub(super) rotation: f32,
    pub(super) scale: Arr<f32, 2>,
}

impl Default for UvTransformDef {
    fn default() -> Self {
        Self {
            offset: Arr([0.0; 2]),
            rotation: 0.0,
            scale: Arr([1.0; 2]),
        }
    }
}

#[derive(Deserialize)]
#[serde(rename = "Object", deny_unknown_fields)]
pub(super) struct ObjectDef {
    pub(super) name: String,
    pub(super) mesh: MeshDef,
    #[serde(default)]
    pub(super) material: Option<String>,
    #[serde(default)]
    pub(super) transform: TransformDef,
    #[serde(default)]
    pub(super) parent: Option<String>,
    #[serde(default)]
    pub(super) normals: NormalsDef,
    #[serde(default)]
    pub(super) shading: Option<ShadingDef>,
    #[serde(default, rename = "static")]
    pub(super) is_static: bool,
}

/// How an object's mesh gets its normals.
#[derive(Deserialize, Clone, Copy, Default)]
#[serde(deny_unknown_fields)]
pub(super) enum NormalsDef {
    /// The primitive's own normals.
    #[default]
    Keep,
    /// [`mesh::with_face_normals`].
    Face,
    /// [`mesh::with_averaged_normals`], crease in degrees.
    Averaged {
        #[serde(default = "d_crease")]
        crease: f32,
    },
}

#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub(super) enum MeshDef {
    Plane {
        size: f32,
        #[serde(default = "d_one_u32")]
        subdivisions: u32,
    },
    Cube {
        size: f32,
    },
    Sphere {
        radius: f32,
        #[serde(default = "d_segments")]
        segments: u32,
        #[serde(default = "d_rings")]
        rings: u32,
    },
    Cylinder {
        radius: f32,
        height: f32,
        #[serde(default = "d_segments")]
        segments: u32,
        #[serde(default = "d_one_u32")]
        rings: u32,
    },
}

#[derive(Deserialize)]
#[serde(rename = "Light", deny_unknown_fields)]
pub(super) struct LightDef {
    pub(super) name: String,
    pub(super) kind: LightKindDef,
    #[serde(default)]
    pub(super) ambient: F3Zero,
    #[serde(default = "ones")]
    pub(super) diffuse: F3,
    #[serde(default = "ones")]
    pub(super) specular: F3,
    #[serde(default)]
    pub(super) attenuation: AttenuationDef,
    #[serde(default)]
    pub(super) range: Option<RangeDef>,
    #[serde(default = "yes")]
    pub(super) enabled: bool,
    #[serde(default)]
    pub(super) mobility: MobilityDef,
    #[serde(default)]
    pub(super) position: Option<D3>,
    #[serde(default)]
    pub(super) transform: Option<TransformDef>,
    #[serde(default)]
    pub(super) parent: Option<String>,
}

/// `[f32; 3]` defaulting to zero.
#[derive(Deserialize, Clone, Copy)]
#[serde(transparent)]
pub(super) struct F3Zero(pub(super) F3);

impl Default for F3Zero {
    fn default() -> Self {
        Self(Arr([0.0; 3]))
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) enum LightKindDef {
    Directional { direction: F3 },
    Point,
    Spot { direction: F3, cone: ConeDef },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) enum ConeDef {
    Exponent {
        cutoff: f32,
        #[serde(default)]
        exponent: f32,
    },
    Smooth {
        inner: f32,
        outer: f32,
    },
}

#[derive(Deserialize)]
#[serde(rename = "Attenuation", deny_unknown_fields, default)]
pub(super) struct AttenuationDef {
    pub(super) kc: f32,
    pub(super) kl: f32,
    pub(super) kq: f32,
}

impl Default for AttenuationDef {
    fn default() -> Self {
        Self {
            kc: 1.0,
            kl: 0.0,
            kq: 0.0,
        }
    }
}

#[derive(Deserialize)]
#[serde(rename = "Range", deny_unknown_fields)]
pub(super) struct RangeDef {
    pub(super) radius: f32,
    #[serde(default)]
    pub(super) window: WindowDef,
}

#[derive(Deserialize, Default)]
pub(super) enum WindowDef {
    #[default]
    Hard,
    Smooth,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) enum MobilityDef {
    #[default]
    Dynamic,
    Static {
        #[serde(default)]
        mode: BakeModeDef,
        #[serde(default)]
        layer: LayerDef,
    },
}

#[derive(Deserialize, Default)]
pub(super) enum BakeModeDef {
    #[default]
    Baked,
    Mixed,
}

#[derive(Deserialize, Default)]
pub(super) enum LayerDef {
    #[default]
    Base,
    Group(String),
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::sync::Arc;

    use crate::scene::parse_scene_str;
    use crate::scene::test_support::*;
    use phong_core::components::{
        AlphaMode, BakeMode, Light, LightLayer, Mobility, PhongMaterial, Projection,
        RenderSettings, SceneSettings, ToneMapping, Transform,
    };

    #[test]
    fn the_readme_example_loads() {
        let doc = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md");
        let doc = std::fs::read_to_string(doc).unwrap();
        let start = doc.find("```ron\n").expect("a ron block") + "```ron\n".len();
        let len = doc[start..].find("```").unwrap();
        // Resolved as if it sat in assets/scenes/, like the shipped scenes.
        let s = parse_scene_str(
            &doc[start..start + len],
            &scenes_dir().join("doc_example.ron"),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.objects.len(), 4);
        assert_eq!(s.lights.len(), 3);
        assert_eq!(s.settings.tone_mapping, ToneMapping::Reinhard);
    }

    #[test]
    fn struct_names_are_optional() {
        let s = parse(
            "Scene(camera: Camera(transform: Transform(translation: [0, 0, 1])), \
             settings: Settings(exposure: 2), render: Render(msaa: 4), \
             materials: { \"m\": Material(alpha_mode: Blend) }, \
             objects: [Object(name: \"o\", mesh: Cube(size: 1), material: \"m\")], \
             lights: [Light(name: \"l\", kind: Point, attenuation: Attenuation(kl: 1), \
                            range: Range(radius: 2), mobility: Static()) ])",
        )
        .unwrap();
        assert_eq!(s.settings.exposure, 2.0);
        assert_eq!(s.render.msaa, 4);
        assert_eq!(s.objects[0].material.alpha_mode, AlphaMode::Blend);
        assert_eq!(
            s.lights[0].light.mobility,
            Mobility::Static {
                mode: BakeMode::Baked,
                layer: LightLayer::Base
            }
        );
        assert!(parse("Scene(render: Camera(msaa: 4))").is_err());
    }

    #[test]
    fn defaults_fill_an_almost_empty_scene() {
        let s = parse("Scene(objects: [(name: \"a\", mesh: Cube(size: 1))], lights: [(name: \"l\", kind: Point)])")
            .unwrap();
        assert_eq!(s.render, RenderSettings::default());
        assert_eq!(s.settings, SceneSettings::default());
        assert_eq!(s.objects[0].material, PhongMaterial::default());
        assert_eq!(s.objects[0].transform, Transform::IDENTITY);
        assert_eq!(s.lights[0].light, Light::point());
        assert_eq!(
            s.camera.camera.projection,
            Projection::Perspective {
                fov_y: 60f64.to_radians(),
                near: 0.1,
                far: 100.0
            }
        );
        // The struct name is optional; `Some(..)` and the bare value both work.
        let s = parse(
            "Scene(objects: [(name: \"a\", mesh: Cube(size: 1)), \
             (name: \"b\", mesh: Cube(size: 1), parent: Some(\"a\")), \
             (name: \"c\", mesh: Cube(size: 1), parent: \"b\")])",
        )
        .unwrap();
        assert_eq!(s.objects[2].parent.as_deref(), Some("b"));
        assert_eq!(s.objects[1].parent.as_deref(), Some("a"));
        // Identical primitives share one MeshData.
        assert!(Arc::ptr_eq(&s.objects[0].mesh.0, &s.objects[1].mesh.0));
    }
}
