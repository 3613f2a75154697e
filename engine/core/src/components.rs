//! Plain ECS data: transforms, cameras, meshes, Phong materials, lights and
//! scene settings.
//!
//! Where the data comes from: a host spawns these components directly, or the
//! scene loader (`phong_io::scene`) spawns them from a RON file. Where it goes:
//! [`crate::transform`] propagates transforms, [`crate::gather`] packs lights,
//! `phong_render` uploads meshes, materials and textures, and
//! `phong_reference` renders the same data on the CPU. Nothing in this
//! module knows about wgpu.
//!
//! Units and conventions follow `docs/lighting-model.md`: right-handed, y up,
//! metres, angles in radians in code, colours in linear RGB.

use std::sync::Arc;

use bevy_ecs::prelude::*;
use glam::{DAffine3, DQuat, DVec3, Mat3, Vec2, Vec3};

/// Local transform of an entity relative to its parent (or the world when it
/// has no [`ChildOf`]). Stored in f64 so that
/// scenes far from the origin keep millimetre precision.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(GlobalTransform)]
pub struct Transform {
    /// Position in the parent's space, metres.
    pub translation: DVec3,
    /// Orientation in the parent's space.
    pub rotation: DQuat,
    /// Per-axis scale; negative values mirror.
    pub scale: DVec3,
}

impl Default for Transform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Transform {
    /// The identity transform.
    pub const IDENTITY: Self = Self {
        translation: DVec3::ZERO,
        rotation: DQuat::IDENTITY,
        scale: DVec3::ONE,
    };

    /// A pure translation.
    pub fn from_translation(translation: DVec3) -> Self {
        Self {
            translation,
            ..Self::IDENTITY
        }
    }

    /// Returns this transform rotated so that its local -Z looks at `target`
    /// with `up` as the approximate up direction (the camera convention).
    pub fn looking_at(mut self, target: DVec3, up: DVec3) -> Self {
        let forward = (target - self.translation).normalize_or_zero();
        if forward == DVec3::ZERO {
            return self;
        }
        let mut right = forward.cross(up);
        if right.length_squared() < 1e-12 {
            right = forward.any_orthonormal_vector();
        }
        let right = right.normalize();
        let up = right.cross(forward);
        self.rotation = DQuat::from_mat3(&glam::DMat3::from_cols(right, up, -forward));
        self
    }

    /// The affine matrix `parent_from_local`.
    pub fn to_affine(&self) -> DAffine3 {
        DAffine3::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }
}

/// World transform (`world_from_local`) computed by
/// [`crate::transform::propagate_transforms`] from [`Transform`] and the
/// parent chain. A host with its own propagation may write it directly.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct GlobalTransform(pub DAffine3);

impl Default for GlobalTransform {
    fn default() -> Self {
        Self(DAffine3::IDENTITY)
    }
}

impl GlobalTransform {
    /// World-space position of the local origin.
    pub fn translation(&self) -> DVec3 {
        self.0.translation
    }

    /// The largest and the smallest length of the transformed unit axes:
    /// how much the transform stretches local space at most and at least
    /// (a bounding sphere's radius scales by the first; equal: uniform).
    pub fn axis_scales(&self) -> (f64, f64) {
        let m = self.0.matrix3;
        let l = [m.x_axis.length(), m.y_axis.length(), m.z_axis.length()];
        (l[0].max(l[1]).max(l[2]), l[0].min(l[1]).min(l[2]))
    }
}

/// Projection of a [`Camera`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Perspective projection.
    Perspective {
        /// Vertical field of view, radians, in (0, pi).
        fov_y: f64,
        /// Near plane distance, metres, > 0.
        near: f64,
        /// Far plane distance, metres, > near.
        far: f64,
    },
    /// Orthographic projection.
    Orthographic {
        /// Height of the view volume, metres, > 0 (width follows the aspect).
        height: f64,
        /// Near plane distance, metres (may be negative).
        near: f64,
        /// Far plane distance, metres, > near.
        far: f64,
    },
}

/// A camera: looks down its local -Z with local +Y up. The entity's
/// [`GlobalTransform`] places it; the main view is the active camera with
/// the lowest entity id that is not an [`ExtraView`].
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(Transform)]
pub struct Camera {
    /// The projection.
    pub projection: Projection,
    /// Only active cameras render.
    pub active: bool,
}

/// Makes an active camera a view of its own beside the main view (a
/// rear-view mirror, the second player's half of a split screen): the
/// renderer keeps its own view data, light block (its own selection when the
/// lights exceed the capacity) and frustum-culled draw list for it, and the
/// host records it into a target, or a viewport of one, of `width` x
/// `height` pixels (`Renderer::record_view`). A camera with an
/// `ExtraView` is never the main view; an inactive one is not prepared.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct ExtraView {
    /// Width of its target or viewport, pixels.
    pub width: u32,
    /// Height of its target or viewport, pixels.
    pub height: u32,
}

impl Camera {
    /// A perspective camera with the given vertical field of view (radians).
    pub fn perspective(fov_y: f64, near: f64, far: f64) -> Self {
        Self {
            projection: Projection::Perspective { fov_y, near, far },
            active: true,
        }
    }

    /// `clip_from_view` for a target of the given aspect ratio (width /
    /// height). Depth is reversed (near maps to 1, far to 0) for precision
    /// with a float depth buffer; x and y follow wgpu's clip space.
    pub fn clip_from_view(&self, aspect: f64) -> glam::DMat4 {
        use glam::{DMat4, DVec4};
        match self.projection {
            Projection::Perspective { fov_y, near, far } => {
                let fy = 1.0 / (0.5 * fov_y).tan();
                let (n, f) = (near, far);
                // z_ndc = n (f - dist) / (dist (f - n)), dist = -z_view.
                DMat4::from_cols(
                    DVec4::new(fy / aspect, 0.0, 0.0, 0.0),
                    DVec4::new(0.0, fy, 0.0, 0.0),
                    DVec4::new(0.0, 0.0, n / (f - n), -1.0),
                    DVec4::new(0.0, 0.0, n * f / (f - n), 0.0),
                )
            }
            Projection::Orthographic { height, near, far } => {
                let h = height * 0.5;
                let w = h * aspect;
                let (n, f) = (near, far);
                // z_ndc = (dist - f) / (n - f), dist = -z_view.
                DMat4::from_cols(
                    DVec4::new(1.0 / w, 0.0, 0.0, 0.0),
                    DVec4::new(0.0, 1.0 / h, 0.0, 0.0),
                    DVec4::new(0.0, 0.0, 1.0 / (f - n), 0.0),
                    DVec4::new(0.0, 0.0, f / (f - n), 1.0),
                )
            }
        }
    }

    /// Whether the projection is orthographic (V is then `-forward`).
    pub fn is_orthographic(&self) -> bool {
        matches!(self.projection, Projection::Orthographic { .. })
    }
}

/// Vertex data of a triangle mesh. Shared between entities through
/// [`Mesh`]; the GPU side uploads each distinct `MeshData` once.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshData {
    /// Positions in local space.
    pub positions: Vec<[f32; 3]>,
    /// Unit normals in local space, one per position.
    pub normals: Vec<[f32; 3]>,
    /// First UV set, one per position (texture space: (0,0) top-left).
    pub uv0: Vec<[f32; 2]>,
    /// Optional second UV set.
    pub uv1: Option<Vec<[f32; 2]>>,
    /// Where the lightmap UVs come from, if the mesh has any.
    pub lightmap_uv: Option<LightmapUv>,
    /// Optional linear RGBA vertex colours.
    pub colors: Option<Vec<[f32; 4]>>,
    /// Triangle list, counter-clockwise front faces.
    pub indices: Vec<u32>,
}

/// The source of a mesh's lightmap UVs.
#[derive(Clone, Debug, PartialEq)]
pub enum LightmapUv {
    /// The lightmap uses the second UV set.
    Uv1,
    /// A UV set of its own, one per position.
    Own(Vec<[f32; 2]>),
}

/// Marks an object as static geometry: it never moves, casts shadows in
/// the bake (unless its material blends) and, with a [`PhongMaterial`] that
/// does not blend, receives a lightmap. Objects without it are dynamic: lit
/// by every light per fragment, casting no baked shadow.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StaticGeometry;

/// A mesh component: a shared handle to [`MeshData`].
#[derive(Component, Clone, Debug)]
#[require(Transform)]
pub struct Mesh(pub Arc<MeshData>);

impl Mesh {
    /// Wraps mesh data in a new handle.
    pub fn new(data: MeshData) -> Self {
        Self(Arc::new(data))
    }
}

/// Decoded texture pixels: 8-bit RGBA, rows top to bottom. The colour space
/// of the values is chosen per use by [`TextureRef::srgb`].
#[derive(Clone, Debug, PartialEq)]
pub struct TextureData {
    /// Where the pixels came from (a file path or a generator name), for
    /// error messages and labels.
    pub label: String,
    /// Width in texels, > 0.
    pub width: u32,
    /// Height in texels, > 0.
    pub height: u32,
    /// `width * height * 4` bytes.
    pub rgba8: Vec<u8>,
}

/// A UV transform as in glTF's `KHR_texture_transform`:
/// `uv' = offset + rotate(rotation) * (scale * uv)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UvTransform {
    /// Translation in UV units.
    pub offset: Vec2,
    /// Rotation in radians (counter-clockwise in UV space, as in glTF).
    pub rotation: f32,
    /// Per-axis scale.
    pub scale: Vec2,
}

impl Default for UvTransform {
    fn default() -> Self {
        Self {
            offset: Vec2::ZERO,
            rotation: 0.0,
            scale: Vec2::ONE,
        }
    }
}

impl UvTransform {
    /// The transform as a 3x3 matrix acting on `(u, v, 1)`:
    /// translation * rotation * scale, with KHR_texture_transform's rotation
    /// `[[cos, sin], [-sin, cos]]` (columns).
    pub fn to_mat3(&self) -> Mat3 {
        let (s, c) = self.rotation.sin_cos();
        let t = Mat3::from_cols(Vec3::X, Vec3::Y, self.offset.extend(1.0));
        let r = Mat3::from_cols(Vec3::new(c, -s, 0.0), Vec3::new(s, c, 0.0), Vec3::Z);
        let sc = Mat3::from_diagonal(self.scale.extend(1.0));
        t * r * sc
    }

    /// Applies the transform to one UV.
    pub fn apply(&self, uv: Vec2) -> Vec2 {
        self.to_mat3().transform_point2(uv)
    }
}

/// How texture coordinates outside [0, 1] are mapped back into the texture
/// (glTF `wrapS`/`wrapT`; WebGPU address modes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum WrapMode {
    /// The texture tiles: `u - floor(u)`.
    #[default]
    Repeat,
    /// The texture tiles, every other copy mirrored.
    MirroredRepeat,
    /// Coordinates are clamped to the edge texels.
    ClampToEdge,
}

/// How texels (or mip levels) are combined into one sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum FilterMode {
    /// The texel (level) nearest to the sample point.
    Nearest,
    /// Bilinear between texels (linear between levels).
    #[default]
    Linear,
}

/// Per-texture sampler settings, as a glTF sampler. The default is repeat
/// wrap with linear filtering everywhere (trilinear).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct SamplerSettings {
    /// Wrap along u (glTF `wrapS`).
    pub wrap_u: WrapMode,
    /// Wrap along v (glTF `wrapT`).
    pub wrap_v: WrapMode,
    /// Filter when the texture is magnified (level-of-detail <= 0).
    pub mag_filter: FilterMode,
    /// Filter when the texture is minified (level-of-detail > 0).
    pub min_filter: FilterMode,
    /// Filter between mip levels.
    pub mipmap_filter: FilterMode,
}

/// A texture bound to one material slot.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureRef {
    /// The texels (shared: one upload per distinct data and colour space).
    pub data: Arc<TextureData>,
    /// Which UV set the slot reads: 0 or 1.
    pub uv_set: u8,
    /// UV transform applied before sampling.
    pub transform: UvTransform,
    /// true: texels are sRGB-encoded (decoded before filtering); false:
    /// linear data.
    pub srgb: bool,
    /// Wrap modes and filters.
    pub sampler: SamplerSettings,
}

impl TextureRef {
    /// An sRGB texture on UV set 0 with no transform.
    pub fn srgb(data: Arc<TextureData>) -> Self {
        Self {
            data,
            uv_set: 0,
            transform: UvTransform::default(),
            srgb: true,
            sampler: SamplerSettings::default(),
        }
    }
}

/// How a material's alpha is used.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum AlphaMode {
    /// Alpha is ignored.
    #[default]
    Opaque,
    /// Fragments with alpha below the cutoff are discarded, the rest opaque.
    Mask {
        /// Alpha cutoff in [0, 1].
        cutoff: f32,
    },
    /// Sorted, blended ("over") after the opaque pass.
    Blend,
}

/// The Phong material of `docs/lighting-model.md`: colours, shininess,
/// emission, alpha, and diffuse/specular/emission maps.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct PhongMaterial {
    /// Ambient reflectance c_a (linear RGB).
    pub ambient: Vec3,
    /// Diffuse reflectance c_d (linear RGB).
    pub diffuse: Vec3,
    /// Specular reflectance c_s (linear RGB).
    pub specular: Vec3,
    /// Shininess n >= 0 (usually 0 to 128).
    pub shininess: f32,
    /// Emitted radiance (lights only this surface).
    pub emission: Vec3,
    /// Material alpha in [0, 1].
    pub alpha: f32,
    /// How alpha is used.
    pub alpha_mode: AlphaMode,
    /// Diffuse map (rgba; modulates c_a and c_d and alpha).
    pub diffuse_map: Option<TextureRef>,
    /// Specular map (rgb modulates c_s; alpha may scale shininess).
    pub specular_map: Option<TextureRef>,
    /// Emission map (modulates emission).
    pub emission_map: Option<TextureRef>,
    /// Ambient map (rgb modulates c_a in place of the diffuse map; an
    /// extension of the lecture's model, as MTL's `map_Ka`): lets a glTF
    /// metal, black in diffuse, show its base colour under ambient light,
    /// and carries ambient occlusion.
    pub ambient_map: Option<TextureRef>,
    /// n' = n * specular_map.a when set.
    pub gloss_from_specular_alpha: bool,
    /// Back faces are lit with the flipped normal and not culled.
    pub two_sided: bool,
}

impl Default for PhongMaterial {
    fn default() -> Self {
        Self {
            ambient: Vec3::splat(1.0),
            diffuse: Vec3::splat(0.8),
            specular: Vec3::splat(0.5),
            shininess: 32.0,
            emission: Vec3::ZERO,
            alpha: 1.0,
            alpha_mode: AlphaMode::Opaque,
            diffuse_map: None,
            specular_map: None,
            emission_map: None,
            ambient_map: None,
            gloss_from_specular_alpha: false,
            two_sided: false,
        }
    }
}

/// Cone shape of a spot light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SpotCone {
    /// The lecture's cone: hard cutoff angle, falloff `s^exponent` inside.
    Exponent {
        /// Cutoff half-angle in radians, in [0, pi/2] or exactly pi.
        cutoff: f32,
        /// Falloff exponent >= 0.
        exponent: f32,
    },
    /// glTF's cone: smoothstep from the outer to the inner half-angle.
    Smooth {
        /// Inner half-angle, radians, < outer.
        inner: f32,
        /// Outer half-angle, radians, <= pi/2.
        outer: f32,
    },
}

/// What kind of light, with the parameters that depend on it. Directions are
/// in the light entity's local space (rotated by its world transform), unit
/// length, pointing where the light travels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    /// Parallel light travelling along `direction`.
    Directional {
        /// Travel direction.
        direction: Vec3,
    },
    /// Omnidirectional light at the entity's position.
    Point,
    /// Cone light at the entity's position.
    Spot {
        /// Cone axis (travel direction).
        direction: Vec3,
        /// Cone shape.
        cone: SpotCone,
    },
}

/// Distance attenuation `1 / (kc + kl d + kq d^2)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Attenuation {
    /// Constant coefficient kc >= 0.
    pub constant: f32,
    /// Linear coefficient kl >= 0.
    pub linear: f32,
    /// Quadratic coefficient kq >= 0.
    pub quadratic: f32,
}

impl Attenuation {
    /// No attenuation (kc = 1).
    pub const NONE: Self = Self {
        constant: 1.0,
        linear: 0.0,
        quadratic: 0.0,
    };
    /// Physical inverse-square falloff (kq = 1), as glTF lights.
    pub const INVERSE_SQUARE: Self = Self {
        constant: 0.0,
        linear: 0.0,
        quadratic: 1.0,
    };
}

/// How a light's range ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RangeWindow {
    /// Nothing beyond the range, full light inside (the lecture's skip).
    Hard,
    /// glTF's window `clamp(1 - (d/r)^4, 0, 1)^2`.
    Smooth,
}

/// A light's range (point and spot lights).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightRange {
    /// Radius r > 0, metres.
    pub radius: f32,
    /// Window shape.
    pub window: RangeWindow,
}

/// How a static light reaches the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BakeMode {
    /// Diffuse (with shadows) baked; specular dropped.
    Baked,
    /// Diffuse baked; specular evaluated per fragment under a baked mask.
    Mixed,
}

/// Which lightmap layer a static light is baked into.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub enum LightLayer {
    /// The base layer.
    #[default]
    Base,
    /// A named, switchable group (a bank of lamps).
    Group(String),
}

/// Dynamic or static. Until lightmaps are baked, static lights are shaded
/// like dynamic ones but packed in their own contiguous range.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub enum Mobility {
    /// Evaluated per fragment every frame.
    #[default]
    Dynamic,
    /// Meant to be baked.
    Static {
        /// Baked or mixed.
        mode: BakeMode,
        /// The lightmap layer.
        layer: LightLayer,
    },
}

/// A light with every parameter of the lighting model. Position (and the
/// rotation of `direction`) come from the entity's [`GlobalTransform`].
#[derive(Component, Clone, Debug, PartialEq)]
#[require(Transform)]
pub struct Light {
    /// Kind and kind-specific parameters.
    pub kind: LightKind,
    /// Ambient intensity i_a (added to A, never attenuated).
    pub ambient: Vec3,
    /// Diffuse intensity i_d.
    pub diffuse: Vec3,
    /// Specular intensity i_s.
    pub specular: Vec3,
    /// Distance attenuation (point and spot).
    pub attenuation: Attenuation,
    /// Optional range (point and spot).
    pub range: Option<LightRange>,
    /// Disabled lights contribute nothing, ambient included.
    pub enabled: bool,
    /// Dynamic or static.
    pub mobility: Mobility,
}

impl Light {
    /// A white point light with no attenuation.
    pub fn point() -> Self {
        Self {
            kind: LightKind::Point,
            ambient: Vec3::ZERO,
            diffuse: Vec3::ONE,
            specular: Vec3::ONE,
            attenuation: Attenuation::NONE,
            range: None,
            enabled: true,
            mobility: Mobility::Dynamic,
        }
    }

    /// A white directional light travelling along `direction`.
    pub fn directional(direction: Vec3) -> Self {
        Self {
            kind: LightKind::Directional {
                direction: direction.normalize_or_zero(),
            },
            ..Self::point()
        }
    }

    /// A white spot light with the lecture's cone.
    pub fn spot(direction: Vec3, cutoff: f32, exponent: f32) -> Self {
        Self {
            kind: LightKind::Spot {
                direction: direction.normalize_or_zero(),
                cone: SpotCone::Exponent { cutoff, exponent },
            },
            ..Self::point()
        }
    }
}

/// Tone mapping applied after exposure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ToneMapping {
    /// None: clamp to [0, 1].
    #[default]
    None,
    /// Reinhard per channel, `c / (1 + c)`.
    Reinhard,
}

/// Scene-wide lighting settings (a resource).
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct SceneSettings {
    /// Scene ambient, added to the lights' ambient in A.
    pub ambient: Vec3,
    /// Exposure multiplier on the final linear colour.
    pub exposure: f32,
    /// Background (clear) colour, linear RGB.
    pub background: Vec3,
    /// Tone mapping.
    pub tone_mapping: ToneMapping,
}

impl Default for SceneSettings {
    fn default() -> Self {
        Self {
            ambient: Vec3::ZERO,
            exposure: 1.0,
            background: Vec3::ZERO,
            tone_mapping: ToneMapping::None,
        }
    }
}

/// How lighting is evaluated over a triangle (`docs/lighting-model.md`,
/// "Shading methods"). The maps are sampled per fragment in every method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize, serde::Serialize))]
pub enum ShadingMethod {
    /// One lighting value per triangle, evaluated at its provoking vertex
    /// (WebGPU: the FIRST vertex) with the triangle's face normal.
    Flat,
    /// Light-only sums D and S per vertex (material shininess n),
    /// interpolated, combined with the maps per fragment.
    Gouraud,
    /// Per-fragment Phong shading (the accuracy reference).
    #[default]
    Phong,
}

impl ShadingMethod {
    /// All methods.
    pub const ALL: [ShadingMethod; 3] = [Self::Flat, Self::Gouraud, Self::Phong];
}

/// Per-object choice of shading method (objects without it use
/// [`RenderSettings::shading`]); [`RenderSettings::shading_override`] beats
/// both.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shading(pub ShadingMethod);

/// The method an object is shaded with: the global override, else its own
/// [`Shading`], else the default in [`RenderSettings`].
pub fn effective_shading(settings: &RenderSettings, own: Option<&Shading>) -> ShadingMethod {
    settings
        .shading_override
        .or(own.map(|s| s.0))
        .unwrap_or(settings.shading)
}

/// Output settings for a render (a resource the host or scene file sets).
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct RenderSettings {
    /// Target width in pixels.
    pub width: u32,
    /// Target height in pixels.
    pub height: u32,
    /// Shading method of objects without a [`Shading`] component.
    pub shading: ShadingMethod,
    /// When set, every object is shaded with this method (switchable at run
    /// time: the pipelines of all methods are built when objects appear).
    pub shading_override: Option<ShadingMethod>,
    /// MSAA sample count: 1 or 4.
    pub msaa: u32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            shading: ShadingMethod::Phong,
            shading_override: None,
            msaa: 1,
        }
    }
}
