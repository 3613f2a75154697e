//! Static lighting: lightmap UVs, the shadowed CPU baker, its cache, and
//! the data the runtime samples.
//!
//! Data path: static objects ([`crate::components::Mesh`] +
//! [`crate::components::GlobalTransform`] + a static mobility) and static
//! lights come from the ECS World. [`uv`] plans lightmap atlases (the mesh's
//! own second UV set when it is a valid layout, generated charts otherwise),
//! [`bvh`] builds the shadow-ray acceleration structure over the static
//! geometry, the baker evaluates `docs/lighting-model.md` per texel, and
//! [`cache`] stores the result under a key that hashes every input. The
//! runtime (`crate::lightmap`) uploads the layers and tells the forward pass
//! which lights left the per-fragment loop.

pub mod baker;
pub mod bvh;
pub mod cache;
pub mod raster;
pub mod uv;

use half::f16;

/// Bumped whenever the baker's output for the same input changes; part of
/// every cache key.
pub const BAKER_VERSION: u32 = 2;

/// Settings that affect a bake (all of them are hashed into the key).
#[derive(Clone, Debug, PartialEq)]
pub struct BakeSettings {
    /// Lightmap texel density, texels per metre of surface.
    pub texels_per_metre: f64,
    /// Empty texels kept between charts (at least 2).
    pub gutter_texels: u32,
    /// Largest atlas edge, texels.
    pub max_atlas_size: u32,
    /// Triangles whose normals differ by less than this share a chart
    /// (generated UVs), degrees.
    pub chart_angle_degrees: f64,
    /// Shadow rays per light per texel (1 = hard shadows).
    pub shadow_samples: u32,
    /// Light radius for soft shadows, metres (0 = point light).
    pub light_radius: f64,
    /// Force every shadow ray to report "visible" (tests of the baker
    /// against per-fragment evaluation).
    pub force_visible: bool,
}

impl Default for BakeSettings {
    fn default() -> Self {
        Self {
            texels_per_metre: 16.0,
            gutter_texels: 2,
            max_atlas_size: 4096,
            chart_angle_degrees: 10.0,
            shadow_samples: 1,
            light_radius: 0.0,
            force_visible: false,
        }
    }
}

/// The 256-bit key of a bake: a hash of everything that affects its output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BakeKey(pub [u8; 32]);

impl BakeKey {
    /// Lower-case hex, used as the cache file name.
    pub fn hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// One lightmap layer of one atlas: linear HDR irradiance-like values
/// `E_g = sum_m visibility * D_m` (RGB; values above 1 kept), row-major,
/// `size[0] * size[1]` texels. Alpha is 1 on texels a chart covers (or that
/// dilation filled) and 0 on empty texels.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedLayer {
    /// Index into [`BakeOutput::layers`].
    pub layer: u32,
    /// RGBA16F texels.
    pub texels: Vec<[f16; 4]>,
}

/// One atlas: its layers (only those that reach any of its texels) and the
/// Mixed lights' visibility mask.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedAtlas {
    /// Width and height, texels.
    pub size: [u32; 2],
    /// The layers present in this atlas, in ascending layer order.
    pub layers: Vec<BakedLayer>,
    /// Visibility of the Mixed lights, channel k for the lights assigned to
    /// channel k (0 = shadowed or out of the light's reach, 255 = visible:
    /// the shader skips a Mixed light whose channel reads 0); `None` when no
    /// Mixed light reaches the atlas.
    pub mask: Option<Vec<[u8; 4]>>,
}

/// One lightmapped object as the bake placed it.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedInstance {
    /// Hash of the object's mesh, transform and material inputs, used to
    /// find the object again in a World (entity ids do not persist).
    pub object_hash: [u8; 32],
    /// Atlas index.
    pub atlas: u32,
    /// Bit g set when layer g reaches this object.
    pub layer_mask: u32,
    /// Atlas-space UV of every vertex of the lightmapped mesh.
    pub uv: Vec<[f32; 2]>,
    /// When the UVs were generated and vertices had to be split at chart
    /// boundaries: for each output vertex, the input vertex it copies, and
    /// the new triangle list. `None` when the mesh's vertices are kept.
    pub remap: Option<(Vec<u32>, Vec<u32>)>,
}

/// A Mixed light's place in the visibility masks.
#[derive(Clone, Debug, PartialEq)]
pub struct MixedChannel {
    /// Hash of the light's inputs (as [`BakedInstance::object_hash`]).
    pub light_hash: [u8; 32],
    /// Mask channel 0..=3, or `None` when more than four Mixed lights
    /// overlapped and this one was demoted to Baked (specular dropped).
    pub channel: Option<u8>,
}

/// Numbers about one bake, reported by the command line and benchmarks.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BakeStats {
    /// Covered texels evaluated (all atlases).
    pub texels: u64,
    /// Shadow rays actually traced.
    pub shadow_rays: u64,
    /// Wall time of the whole bake (UV planning, BVH, texel pass, dilation),
    /// seconds.
    pub seconds: f64,
    /// Wall time of the texel pass alone (positions, lights, shadow rays),
    /// seconds: shadow rays per second are `shadow_rays / trace_seconds`.
    pub trace_seconds: f64,
    /// Triangles in the shadow BVH.
    pub triangles: u64,
    /// Fraction of atlas texels covered by charts, per atlas.
    pub occupancy: Vec<f64>,
}

/// The result of a bake: what the cache stores and the runtime uploads.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeOutput {
    /// The key it was baked for.
    pub key: BakeKey,
    /// Layer names: index 0 is the base layer (`None`), then the named
    /// groups in ascending name order.
    pub layers: Vec<Option<String>>,
    /// The atlases.
    pub atlases: Vec<BakedAtlas>,
    /// The lightmapped objects.
    pub instances: Vec<BakedInstance>,
    /// The Mixed lights.
    pub mixed: Vec<MixedChannel>,
    /// Numbers about the bake (not part of equality-relevant content, but
    /// stored so a cache hit can still report them).
    pub stats: BakeStats,
}
