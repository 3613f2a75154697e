//! Static lighting: lightmap UVs, the shadowed CPU baker, its cache, and
//! the data the runtime samples.
//!
//! Data path: static objects ([`phong_core::components::Mesh`] +
//! [`phong_core::components::GlobalTransform`] + a static mobility) and static
//! lights come from the ECS World. [`uv`] plans lightmap atlases (the mesh's
//! own second UV set when it is a valid layout, generated charts otherwise),
//! [`bvh`] builds the shadow-ray acceleration structure over the static
//! geometry, the baker evaluates `docs/lighting-model.md` per texel, and
//! [`cache`] stores the result under a key that hashes every input. The
//! runtime (`phong_core::lightmap`) uploads the layers and tells the forward pass
//! which lights left the per-fragment loop.

#![deny(missing_docs)]

pub mod baker;
pub mod bvh;
pub mod cache;
pub mod raster;
pub mod uv;
pub mod world;

pub use phong_core::lightmap::{
    BakeKey, BakeOutput, BakeSettings, BakeStats, BakedAtlas, BakedInstance, BakedLayer,
    MixedChannel,
};

/// Bumped whenever the baker's output for the same input changes; part of
/// every cache key.
pub const BAKER_VERSION: u32 = 2;
