//! Shader composition: the workspace's `shaders/*.wgsl` + a generated
//! constants header + `#ifdef` defs from a [`ShaderKey`] -> one WGSL module
//! per permutation.
//!
//! Data comes from the WGSL files (embedded at compile time by the
//! `phong_shaders` crate, or read again from its folder for hot reload) and the Rust
//! constants in [`phong_core::gather`]; it goes to the [`crate::Renderer`]'s pipeline
//! creation and to the naga validation tests, which compose and validate
//! every permutation on the CPU.
//!
//! The preprocessor understands `#ifdef NAME`, `#ifndef NAME`, `#else` and
//! `#endif` on lines of their own, nested. That is all permutations need; the
//! light loop is a count plus a fixed-capacity array, never generated source.

use thiserror::Error;

use phong_core::components::ShadingMethod;
use phong_core::gather::{cone_mode, kind, range_mode};

/// The light kinds and options the frame's light block holds: the light
/// loop carries the code of these only (a scene of unranged point lights
/// compiles no directional, spot or range branch). Each flag becomes a
/// `LIGHTS_*` def. Computed from the uploaded lights whenever the block
/// changes ([`LightFeatures::of`]); a scene that gains a spot light gets the
/// spot permutation built once, then cached.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct LightFeatures {
    /// Some directional light (`LIGHTS_DIRECTIONAL`).
    pub directional: bool,
    /// Some point or spot light (`LIGHTS_POSITIONAL`).
    pub positional: bool,
    /// Some spot light (`LIGHTS_SPOT`).
    pub spot: bool,
    /// Some point or spot light with a range (`LIGHTS_RANGED`).
    pub ranged: bool,
    /// Some Mixed light with a shadow-mask channel (`LIGHTS_MIXED`):
    /// lightmapped surfaces sample the mask and evaluate them.
    pub mixed: bool,
    /// Mixed lights looked up per texel (`LIGHTS_MIXED_BY_TEXEL`: the mask's
    /// light indices name the four at most a texel holds) instead of a loop
    /// over them. Set by the renderer ([`crate::MixedLights`]).
    pub mixed_by_texel: bool,
    /// The ranged live lights are culled per screen cluster
    /// (`LIGHTS_CLUSTERED`): per-fragment Phong loops over the unranged live
    /// lights and its cluster's list (`clusters`). Set by the
    /// renderer, not by [`Self::of`].
    pub clustered: bool,
    /// The block holds disabled lights flagged inactive
    /// (`LIGHTS_ACTIVE_FLAG`: every evaluation tests the flag first;
    /// `phong_core::gather::LightSwitching::ActiveFlag`).
    pub active_flag: bool,
    /// The light block laid out as a structure of arrays (`LIGHTS_SOA`,
    /// [`crate::LightLayout::StructOfArrays`]): set by the renderer, never
    /// by [`Self::of`]; not in [`Self::every`] (its own test covers it).
    pub soa: bool,
}

impl LightFeatures {
    /// Every feature: the light loop of the lighting model in full.
    pub const ALL: Self = Self {
        directional: true,
        positional: true,
        spot: true,
        ranged: true,
        mixed: true,
        mixed_by_texel: true,
        clustered: true,
        active_flag: true,
        soa: false,
    };

    /// What a light block of these lights needs, `mixed_count` of them
    /// Mixed lights with a mask channel.
    pub fn of(lights: &[phong_core::gather::GpuLight], mixed_count: u32) -> Self {
        let mut f = Self {
            mixed: mixed_count > 0,
            ..Self::default()
        };
        for l in lights {
            f.directional |= l.kind == kind::DIRECTIONAL;
            f.positional |= l.kind != kind::DIRECTIONAL;
            f.spot |= l.kind == kind::SPOT;
            f.ranged |= l.kind != kind::DIRECTIONAL && l.range_mode != range_mode::NONE;
            f.active_flag |= l.switched_on == 0;
        }
        f
    }

    /// Every combination (256).
    pub fn every() -> impl Iterator<Item = Self> {
        (0u16..256).map(|b| Self {
            directional: b & 1 != 0,
            positional: b & 2 != 0,
            spot: b & 4 != 0,
            ranged: b & 8 != 0,
            mixed: b & 16 != 0,
            clustered: b & 32 != 0,
            mixed_by_texel: b & 64 != 0,
            active_flag: b & 128 != 0,
            soa: false,
        })
    }

    fn defs(&self) -> impl Iterator<Item = &'static str> {
        [
            (self.directional, "LIGHTS_DIRECTIONAL"),
            (self.positional, "LIGHTS_POSITIONAL"),
            (self.spot, "LIGHTS_SPOT"),
            (self.ranged, "LIGHTS_RANGED"),
            (self.mixed, "LIGHTS_MIXED"),
            (self.mixed && self.mixed_by_texel, "LIGHTS_MIXED_BY_TEXEL"),
            (self.clustered, "LIGHTS_CLUSTERED"),
            (self.active_flag, "LIGHTS_ACTIVE_FLAG"),
            (self.soa, "LIGHTS_SOA"),
        ]
        .into_iter()
        .filter_map(|(on, name)| on.then_some(name))
    }
}

/// A debug view: what the forward pass writes instead of the lit colour
/// (a renderer setting, [`crate::RendererSettings::debug_view`]; each view is
/// its own permutation, built only while in use).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DebugView {
    /// The lit frame.
    #[default]
    Off,
    /// Only the baked light: the lightmap's composite plus the Mixed
    /// lamps' masked specular on lightmapped surfaces (exposure and tone
    /// mapping applied); other surfaces dark grey.
    Lightmap,
    /// The shading normal, `0.5 + 0.5 n` (world axes).
    Normals,
    /// The lightmap UV layout: a checker of 4 x 4 texel blocks tinted by
    /// the UV (charts and their density show); surfaces without a lightmap
    /// show their UV0 in grey.
    UvCharts,
    /// How many live lights' ranges reach each point: dark blue none, then
    /// green, yellow, orange, red for 4 or more (unranged lights count
    /// everywhere), over a grey of the surface's shading.
    LightRanges,
}

impl DebugView {
    /// Every view, `Off` first.
    pub const ALL: [DebugView; 5] = [
        Self::Off,
        Self::Lightmap,
        Self::Normals,
        Self::UvCharts,
        Self::LightRanges,
    ];

    fn def(self) -> Option<&'static str> {
        match self {
            Self::Off => None,
            Self::Lightmap => Some("DEBUG_LIGHTMAP"),
            Self::Normals => Some("DEBUG_NORMALS"),
            Self::UvCharts => Some("DEBUG_UV_CHARTS"),
            Self::LightRanges => Some("DEBUG_LIGHT_RANGES"),
        }
    }
}

/// The material features a pipeline is specialised for. Each flag becomes a
/// `#ifdef` def; a scene only builds the keys its materials reach.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ShaderKey {
    /// Sample the diffuse map.
    pub diffuse_map: bool,
    /// Sample the specular map.
    pub specular_map: bool,
    /// Sample the emission map.
    pub emission_map: bool,
    /// Sample the ambient map (c_a from it instead of the diffuse map).
    pub ambient_map: bool,
    /// Read per-vertex colours.
    pub vertex_colors: bool,
    /// Shininess scaled by the specular map's alpha.
    pub gloss_from_specular_alpha: bool,
    /// Alpha-test against the cutoff.
    pub alpha_mask: bool,
    /// Output alpha for blending.
    pub alpha_blend: bool,
    /// Flip the normal on back faces.
    pub two_sided: bool,
    /// Lightmapped: the baked layers' weighted sum sampled once through the
    /// lightmap UVs (the atlas's composite, whatever the number of layers),
    /// only the live and masked Mixed lights in the per-fragment loop.
    pub lightmap: bool,
    /// Shading method (`FLAT_SHADING`, `GOURAUD_SHADING` or `PHONG_SHADING`).
    pub method: ShadingMethod,
    /// The light kinds of the frame's light block (set by the renderer at
    /// draw time; an object's own key leaves it default).
    pub lights: LightFeatures,
    /// The renderer's debug view (set at draw time like `lights`).
    pub debug: DebugView,
}

impl ShaderKey {
    /// The `#ifdef` names this key defines.
    pub fn defs(&self) -> Vec<&'static str> {
        let mut d = vec![match self.method {
            ShadingMethod::Flat => "FLAT_SHADING",
            ShadingMethod::Gouraud => "GOURAUD_SHADING",
            ShadingMethod::Phong => "PHONG_SHADING",
        }];
        let flags = [
            (self.diffuse_map, "DIFFUSE_MAP"),
            (self.specular_map, "SPECULAR_MAP"),
            (self.emission_map, "EMISSION_MAP"),
            (self.ambient_map, "AMBIENT_MAP"),
            (self.vertex_colors, "VERTEX_COLORS"),
            (self.gloss_from_specular_alpha, "GLOSS_FROM_SPECULAR_ALPHA"),
            (self.alpha_mask, "ALPHA_MASK"),
            (self.alpha_blend, "ALPHA_BLEND"),
            (self.two_sided, "TWO_SIDED"),
            (self.lightmap, "LIGHTMAP"),
        ];
        for (on, name) in flags {
            if on {
                d.push(name);
            }
        }
        d.extend(self.lights.defs());
        if let Some(def) = self.debug.def() {
            d.push("DEBUG_VIEW");
            d.push(def);
        }
        d
    }

    /// Every key a material can reach, for every shading method (mask and
    /// blend are exclusive; gloss needs a specular map), with every light
    /// feature on ([`LightFeatures::every`] covers the light loop's
    /// combinations).
    pub fn all() -> impl Iterator<Item = ShaderKey> {
        ShadingMethod::ALL
            .into_iter()
            .flat_map(|method| Self::all_materials().map(move |k| ShaderKey { method, ..k }))
    }

    /// Every material key with the default (Phong) method, each without a
    /// lightmap and with one.
    fn all_materials() -> impl Iterator<Item = ShaderKey> {
        [false, true]
            .into_iter()
            .flat_map(|lightmap| Self::material_flags().map(move |k| ShaderKey { lightmap, ..k }))
    }

    fn material_flags() -> impl Iterator<Item = ShaderKey> {
        (0u32..512).filter_map(|bits| {
            let b = |i: u32| bits & (1 << i) != 0;
            let key = ShaderKey {
                diffuse_map: b(0),
                specular_map: b(1),
                emission_map: b(2),
                vertex_colors: b(3),
                gloss_from_specular_alpha: b(4),
                alpha_mask: b(5),
                alpha_blend: b(6),
                two_sided: b(7),
                ambient_map: b(8),
                lightmap: false,
                method: ShadingMethod::Phong,
                lights: LightFeatures::ALL,
                debug: DebugView::Off,
            };
            let exclusive_alpha = !(key.alpha_mask && key.alpha_blend);
            let gloss_has_map = key.specular_map || !key.gloss_from_specular_alpha;
            let valid = exclusive_alpha && gloss_has_map;
            valid.then_some(key)
        })
    }
}

/// A shader that could not be composed or validated.
#[derive(Debug, Error)]
pub enum ShaderError {
    /// Unbalanced or unknown preprocessor directive.
    #[error("shader preprocessor: {0}")]
    Preprocess(String),
    /// naga rejected the composed WGSL.
    #[error("shader `{key}` does not parse: {message}")]
    Parse {
        /// The permutation.
        key: String,
        /// naga's message with the source location.
        message: String,
    },
    /// naga's validator rejected the module.
    #[error("shader `{key}` does not validate: {message}")]
    Validate {
        /// The permutation.
        key: String,
        /// naga's message.
        message: String,
    },
    /// A shader source file could not be read.
    #[error("reading shader {path}: {message}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        message: String,
    },
}

/// The generated header: every constant the WGSL shares with Rust.
pub(crate) fn generated_header(max_lights: u32) -> String {
    format!(
        "// Generated by engine/src/shader.rs from the Rust definitions.\n\
         const MAX_LIGHTS: u32 = {max_lights}u;\n\
         const LIGHT_DIRECTIONAL: u32 = {}u;\n\
         const LIGHT_POINT: u32 = {}u;\n\
         const LIGHT_SPOT: u32 = {}u;\n\
         const RANGE_NONE: u32 = {}u;\n\
         const RANGE_HARD: u32 = {}u;\n\
         const RANGE_SMOOTH: u32 = {}u;\n\
         const CONE_NONE: u32 = {}u;\n\
         const CONE_EXPONENT: u32 = {}u;\n\
         const CONE_SMOOTH: u32 = {}u;\n\
         const TONE_MAP_NONE: u32 = {}u;\n\
         const TONE_MAP_REINHARD: u32 = {}u;\n\
         const MIXED_SLOT_ROWS: u32 = {}u;\n",
        kind::DIRECTIONAL,
        kind::POINT,
        kind::SPOT,
        range_mode::NONE,
        range_mode::HARD,
        range_mode::SMOOTH,
        cone_mode::NONE,
        cone_mode::EXPONENT,
        cone_mode::SMOOTH,
        phong_core::gpu_data::TONE_MAP_NONE,
        phong_core::gpu_data::TONE_MAP_REINHARD,
        phong_core::gpu_data::MAX_MIXED_LIGHTS / 4,
    )
}

/// Keeps the lines whose enclosing `#ifdef`s hold for `defs`.
pub(crate) fn preprocess(source: &str, defs: &[&str]) -> Result<String, ShaderError> {
    let mut out = String::with_capacity(source.len());
    // Stack of (this branch active, parent active).
    let mut stack: Vec<(bool, bool)> = Vec::new();
    let active = |s: &Vec<(bool, bool)>| s.last().is_none_or(|&(a, p)| a && p);
    for (no, line) in source.lines().enumerate() {
        let t = line.trim();
        if let Some(name) = t.strip_prefix("#ifdef ") {
            let parent = active(&stack);
            stack.push((defs.contains(&name.trim()), parent));
        } else if let Some(name) = t.strip_prefix("#ifndef ") {
            let parent = active(&stack);
            stack.push((!defs.contains(&name.trim()), parent));
        } else if t == "#else" {
            let top = stack.last_mut().ok_or_else(|| {
                ShaderError::Preprocess(format!("line {}: #else without #ifdef", no + 1))
            })?;
            top.0 = !top.0;
        } else if t == "#endif" {
            stack.pop().ok_or_else(|| {
                ShaderError::Preprocess(format!("line {}: #endif without #ifdef", no + 1))
            })?;
        } else if t.starts_with('#') {
            return Err(ShaderError::Preprocess(format!(
                "line {}: unknown directive `{t}`",
                no + 1
            )));
        } else if active(&stack) {
            out.push_str(line);
            out.push('\n');
        }
    }
    if !stack.is_empty() {
        return Err(ShaderError::Preprocess("unterminated #ifdef".into()));
    }
    Ok(out)
}

/// The WGSL sources the engine builds its shaders from, one per file of the
/// `phong_shaders` crate: the shared lighting module (`phong.wgsl`), the
/// forward pass (`forward.wgsl`) and the lightmap composite
/// (`composite.wgsl`). The engine ships them built in; a host may load
/// edited copies ([`ShaderSources::from_dir`]) and hand them to
/// [`crate::Renderer::reload_shaders`] (hot reload).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ShaderSources {
    /// `phong.wgsl`.
    pub phong: std::sync::Arc<str>,
    /// `forward.wgsl`.
    pub forward: std::sync::Arc<str>,
    /// `composite.wgsl`.
    pub composite: std::sync::Arc<str>,
}

impl Default for ShaderSources {
    fn default() -> Self {
        Self::builtin()
    }
}

impl ShaderSources {
    /// The sources compiled into the engine.
    pub fn builtin() -> Self {
        Self {
            phong: phong_shaders::PHONG.into(),
            forward: phong_shaders::FORWARD.into(),
            composite: phong_shaders::COMPOSITE.into(),
        }
    }

    /// The names of the shader files, each a field of this value: what a
    /// host watches for hot reload.
    pub fn file_names() -> [&'static str; 3] {
        phong_shaders::FILES.map(|(name, _)| name)
    }

    /// The workspace's `shaders/` folder, the files' home in the source
    /// tree (a host built from the workspace watches it; an installed host
    /// names its own copy).
    pub fn source_dir() -> &'static std::path::Path {
        phong_shaders::dir()
    }

    /// Every file of [`phong_shaders::FILES`] read from `dir` (the
    /// workspace's `shaders/` folder, [`phong_shaders::dir`], edited while a
    /// host runs).
    pub fn from_dir(dir: &std::path::Path) -> Result<Self, ShaderError> {
        let read = |name: &str| {
            let path = dir.join(name);
            std::fs::read_to_string(&path)
                .map(std::sync::Arc::<str>::from)
                .map_err(|e| ShaderError::Read {
                    path: path.display().to_string(),
                    message: e.to_string(),
                })
        };
        let [(phong, _), (forward, _), (composite, _)] = phong_shaders::FILES;
        Ok(Self {
            phong: read(phong)?,
            forward: read(forward)?,
            composite: read(composite)?,
        })
    }
}

/// The complete WGSL of the forward pass for one key and light capacity.
pub fn compose_forward(key: &ShaderKey, max_lights: u32) -> Result<String, ShaderError> {
    compose_forward_for_driver(key, max_lights, false)
}

/// [`compose_forward`], with `UNIFORM_INLINING_GUARD` defined when
/// `inlining_guard` is set: the light-loop bounds stop being uniform-only,
/// for the lavapipe releases that compile a shader copy per draw otherwise
/// ([`crate::driver::LAVAPIPE_INLINE_FIX`]).
pub(crate) fn compose_forward_for_driver(
    key: &ShaderKey,
    max_lights: u32,
    inlining_guard: bool,
) -> Result<String, ShaderError> {
    compose_forward_from(&ShaderSources::builtin(), key, max_lights, inlining_guard)
}

/// [`compose_forward_for_driver`] from the given sources.
pub(crate) fn compose_forward_from(
    sources: &ShaderSources,
    key: &ShaderKey,
    max_lights: u32,
    inlining_guard: bool,
) -> Result<String, ShaderError> {
    let mut defs = key.defs();
    if inlining_guard {
        defs.push("UNIFORM_INLINING_GUARD");
    }
    let mut s = generated_header(max_lights);
    s.push_str(&preprocess(&sources.phong, &defs)?);
    s.push_str(&preprocess(&sources.forward, &defs)?);
    Ok(s)
}

/// Parses and validates composed WGSL with naga, returning the module (the
/// tests check every permutation; at run time wgpu validates what it builds).
#[cfg(test)]
pub(crate) fn validate(source: &str, key_name: &str) -> Result<naga::Module, ShaderError> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| ShaderError::Parse {
        key: key_name.to_string(),
        message: e.emit_to_string(source),
    })?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .map_err(|e| ShaderError::Validate {
        key: key_name.to_string(),
        message: e.emit_to_string(source),
    })?;
    Ok(module)
}

#[cfg(test)]
mod tests {
    use super::*;
    use phong_core::gather::{GpuLight, LIGHT_HEADER_SIZE, LIGHT_STRIDE, LightHeader};
    use phong_core::gpu_data::{MaterialUniform, ObjectTransform, ViewUniform};

    #[test]
    fn every_permutation_validates_with_naga() {
        let mut n = 0;
        for key in ShaderKey::all() {
            for cap in [1, 64, 682] {
                let src = compose_forward(&key, cap).unwrap();
                validate(&src, &format!("{key:?}")).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
        assert_eq!(n, 3 * ShaderKey::all().count());
        assert!(ShaderKey::all().count() >= 3 * 64);
    }

    #[test]
    fn every_debug_view_validates_for_every_method_lightmap_and_light_set() {
        let lights = [
            LightFeatures::default(),
            LightFeatures {
                directional: false,
                ..LightFeatures::ALL
            },
        ];
        for debug in DebugView::ALL {
            for method in ShadingMethod::ALL {
                for lightmap in [false, true] {
                    for l in lights {
                        let key = ShaderKey {
                            method,
                            lightmap,
                            lights: l,
                            debug,
                            diffuse_map: true,
                            ..Default::default()
                        };
                        let src = compose_forward(&key, 64).unwrap();
                        validate(&src, &format!("{key:?}")).unwrap_or_else(|e| panic!("{e}"));
                        // A debug view replaces the lit colour; the lit frame
                        // carries no debug code.
                        assert_eq!(src.contains("fn debug_color"), debug != DebugView::Off);
                    }
                }
            }
        }
    }

    #[test]
    fn every_light_feature_combination_validates_and_carries_only_its_code() {
        let materials = [
            ShaderKey::default(),
            ShaderKey {
                diffuse_map: true,
                specular_map: true,
                two_sided: true,
                ..Default::default()
            },
        ];
        for lights in LightFeatures::every() {
            for method in ShadingMethod::ALL {
                for lightmap in [false, true] {
                    for m in materials {
                        let key = ShaderKey {
                            method,
                            lightmap,
                            lights,
                            ..m
                        };
                        let src = compose_forward(&key, 64).unwrap();
                        validate(&src, &format!("{key:?}")).unwrap_or_else(|e| panic!("{e}"));
                        // A permutation reads a light field only for a
                        // feature it has.
                        assert_eq!(src.contains("== LIGHT_SPOT"), lights.spot, "{key:?}");
                        assert_eq!(
                            src.contains("light.range"),
                            lights.positional && lights.ranged,
                            "{key:?}"
                        );
                        assert_eq!(
                            src.contains("light.kind"),
                            lights.spot || (lights.directional && lights.positional),
                            "{key:?}"
                        );
                        assert_eq!(
                            src.contains("light.attenuation"),
                            lights.positional,
                            "{key:?}"
                        );
                        // The mask and the Mixed lights' slots only for a
                        // lightmap with Mixed lights; clusters only with
                        // culling (per-fragment Phong calls them).
                        let mixed = lightmap && lights.mixed;
                        assert_eq!(
                            src.contains("textureSampleLevel(shadow_mask"),
                            mixed,
                            "{key:?}"
                        );
                        assert_eq!(
                            src.contains("mixed_slots.slots["),
                            mixed && lights.mixed_by_texel,
                            "{key:?}"
                        );
                        assert_eq!(
                            src.contains("light_at(i).mask_channel"),
                            mixed && !lights.mixed_by_texel,
                            "{key:?}"
                        );
                        assert_eq!(src.contains("clusters.data["), lights.clustered, "{key:?}");
                        assert_eq!(
                            src.contains("light.switched_on"),
                            lights.active_flag,
                            "{key:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn the_struct_of_arrays_block_validates_and_reads_no_array_of_structs() {
        let bases = [
            LightFeatures::ALL,
            LightFeatures {
                positional: true,
                ..Default::default()
            },
            LightFeatures {
                mixed_by_texel: false,
                clustered: false,
                active_flag: false,
                ..LightFeatures::ALL
            },
        ];
        for base in bases {
            let lights = LightFeatures { soa: true, ..base };
            for method in ShadingMethod::ALL {
                for lightmap in [false, true] {
                    for debug in [DebugView::Off, DebugView::LightRanges] {
                        let key = ShaderKey {
                            method,
                            lightmap,
                            lights,
                            debug,
                            ..Default::default()
                        };
                        let src = compose_forward(&key, 64).unwrap();
                        validate(&src, &format!("{key:?}")).unwrap_or_else(|e| panic!("{e}"));
                        assert!(!src.contains("lights.lights["), "{key:?}");
                        assert!(src.contains("lights.position_kind[i]"), "{key:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn light_features_follow_the_uploaded_lights() {
        let light = |k, r| GpuLight {
            kind: k,
            range_mode: r,
            switched_on: 1,
            ..bytemuck::Zeroable::zeroed()
        };
        assert_eq!(LightFeatures::of(&[], 0), LightFeatures::default());
        let points = LightFeatures::of(&[light(kind::POINT, range_mode::NONE)], 0);
        assert_eq!(
            points,
            LightFeatures {
                positional: true,
                ..Default::default()
            }
        );
        let f = LightFeatures::of(
            &[
                light(kind::DIRECTIONAL, range_mode::HARD),
                light(kind::SPOT, range_mode::SMOOTH),
            ],
            1,
        );
        // Clustering and the Mixed lookup are the renderer's choice, never
        // the block's; the flag test only with a light switched off.
        assert_eq!(
            f,
            LightFeatures {
                clustered: false,
                mixed_by_texel: false,
                active_flag: false,
                ..LightFeatures::ALL
            }
        );
        let off = GpuLight {
            switched_on: 0,
            ..light(kind::POINT, range_mode::NONE)
        };
        assert!(LightFeatures::of(&[off], 0).active_flag);
        // A directional light's range mode is never read.
        let f = LightFeatures::of(&[light(kind::DIRECTIONAL, range_mode::HARD)], 0);
        assert_eq!(
            f,
            LightFeatures {
                directional: true,
                ..Default::default()
            }
        );
    }

    #[test]
    fn every_permutation_validates_with_the_inlining_guard() {
        for key in ShaderKey::all() {
            let src = compose_forward_for_driver(&key, 64, true).unwrap();
            validate(&src, &format!("{key:?} guarded")).unwrap_or_else(|e| panic!("{e}"));
            // Every light-loop bound goes through loop_bound (none is read
            // straight from the block), both entry points set the guard,
            // and the plain source has none.
            assert!(!src.contains("min(lights."), "{key:?}");
            assert_eq!(src.matches("inlining_guard = u32(").count(), 2, "{key:?}");
            let plain = compose_forward(&key, 64).unwrap();
            assert!(!plain.contains("var<private> inlining_guard"), "{key:?}");
            assert!(!plain.contains("vertex_index"), "{key:?}");
        }
    }

    #[test]
    fn preprocessor_nests_and_rejects_unbalanced() {
        let src = "a\n#ifdef X\nb\n#ifdef Y\nc\n#else\nd\n#endif\n#else\ne\n#endif\nf\n";
        assert_eq!(preprocess(src, &["X"]).unwrap(), "a\nb\nd\nf\n");
        assert_eq!(preprocess(src, &["X", "Y"]).unwrap(), "a\nb\nc\nf\n");
        assert_eq!(preprocess(src, &[]).unwrap(), "a\ne\nf\n");
        assert!(preprocess("#ifdef X\n", &[]).is_err());
        assert!(preprocess("#endif\n", &[]).is_err());
        assert!(preprocess("#define X\n", &[]).is_err());
    }

    #[test]
    fn a_material_without_maps_samples_nothing() {
        let src = compose_forward(&ShaderKey::default(), 8).unwrap();
        assert!(!src.contains("textureSample"));
        let src = compose_forward(
            &ShaderKey {
                specular_map: true,
                ..Default::default()
            },
            8,
        )
        .unwrap();
        assert_eq!(src.matches("textureSample").count(), 1);
    }

    /// Members of a WGSL struct as (name, offset), and the struct's span.
    fn reflect(module: &naga::Module, name: &str) -> (Vec<(String, u32)>, u32) {
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("struct {name} not in WGSL"));
        match &ty.inner {
            naga::TypeInner::Struct { members, span } => (
                members
                    .iter()
                    .map(|m| (m.name.clone().unwrap(), m.offset))
                    .collect(),
                *span,
            ),
            _ => panic!("{name} is not a struct"),
        }
    }

    macro_rules! rust_layout {
        ($t:ty, $($field:ident),*) => {
            vec![$((stringify!($field).to_string(), std::mem::offset_of!($t, $field) as u32)),*]
        };
    }

    /// The Rust structs uploaded to the GPU match naga's reflection of the
    /// WGSL member by member: names, offsets and sizes.
    #[test]
    fn rust_layouts_match_naga_reflection() {
        let cap = 7;
        let module = validate(
            &compose_forward(&ShaderKey::default(), cap).unwrap(),
            "default",
        )
        .unwrap();
        let (members, span) = reflect(&module, "Light");
        assert_eq!(
            members,
            rust_layout!(
                GpuLight,
                position,
                kind,
                direction,
                range,
                diffuse,
                range_mode,
                specular,
                cone_mode,
                attenuation,
                spot_exponent,
                cos_outer,
                cos_inner,
                mask_channel,
                switched_on
            )
        );
        assert_eq!(span as usize, LIGHT_STRIDE);
        let (members, span) = reflect(&module, "LightBlock");
        let mut header = rust_layout!(
            LightHeader,
            ambient,
            count,
            dynamic_count,
            static_count,
            mixed_count,
            unranged_count,
            layer_weights
        );
        header.push(("lights".into(), LIGHT_HEADER_SIZE as u32));
        assert_eq!(members, header);
        assert_eq!(
            span as usize,
            LIGHT_HEADER_SIZE + cap as usize * LIGHT_STRIDE
        );

        let (members, span) = reflect(&module, "ViewUniform");
        assert_eq!(
            members,
            rust_layout!(
                ViewUniform,
                clip_from_relative,
                forward,
                orthographic,
                exposure,
                tone_mapping,
                viewport_origin,
                origin_to_camera,
                _pad2
            )
        );
        assert_eq!(span as usize, std::mem::size_of::<ViewUniform>());
        let (members, span) = reflect(&module, "ObjectTransform");
        assert_eq!(
            members,
            rust_layout!(ObjectTransform, world_from_local, normal_from_local)
        );
        assert_eq!(span as usize, std::mem::size_of::<ObjectTransform>());
        let (members, span) = reflect(&module, "MaterialUniform");
        assert_eq!(
            members,
            rust_layout!(
                MaterialUniform,
                ambient,
                shininess,
                diffuse,
                alpha,
                specular,
                alpha_cutoff,
                emission,
                _pad,
                diffuse_uv_u,
                diffuse_uv_v,
                specular_uv_u,
                specular_uv_v,
                emission_uv_u,
                emission_uv_v,
                ambient_uv_u,
                ambient_uv_v
            )
        );
        assert_eq!(span as usize, std::mem::size_of::<MaterialUniform>());

        let clustered = ShaderKey {
            lights: LightFeatures::ALL,
            ..Default::default()
        };
        let module = validate(&compose_forward(&clustered, cap).unwrap(), "clustered").unwrap();
        let (members, span) = reflect(&module, "ClusterHeader");
        use crate::clusters::ClusterHeader;
        assert_eq!(members, rust_layout!(ClusterHeader, grid, depth));
        assert_eq!(span as usize, std::mem::size_of::<ClusterHeader>());

        let composite = validate(phong_shaders::COMPOSITE, "composite").unwrap();
        let (members, span) = reflect(&composite, "Composite");
        use crate::lightmaps::CompositeUniform;
        assert_eq!(
            members,
            rust_layout!(CompositeUniform, weights, count, _pad0, _pad1, _pad2)
        );
        assert_eq!(span as usize, std::mem::size_of::<CompositeUniform>());
    }
}
