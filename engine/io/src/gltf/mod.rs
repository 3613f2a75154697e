//! glTF 2.0 import: `.gltf` (with external or `data:` buffers and images)
//! and `.glb` files into the components of [`phong_core::components`].
//!
//! Data comes from a glTF file on disk ([`load_gltf`]) or from bytes
//! ([`load_gltf_slice`], for tests and fuzzing). The JSON is parsed by the
//! `gltf` crate (without its importer); buffers and images are loaded here:
//! files relative to the `.gltf`, `data:` URIs (base64) and the GLB `BIN`
//! chunk, with every accessor's offsets, stride, count and component type
//! checked against its buffer view and buffer. Images are decoded with
//! [`phong_core::texture::decode_texture`] (under its `image::Limits`).
//!
//! It goes, as a [`GltfScene`] of plain data (nodes with
//! [`Transform`](phong_core::components::Transform)s, meshes,
//! [`PhongMaterial`](phong_core::components::PhongMaterial)s,
//! [`Camera`](phong_core::components::Camera)s and
//! [`Light`](phong_core::components::Light)s), into a `bevy_ecs` World
//! through [`GltfScene::spawn`], which creates one entity per node (with
//! `ChildOf` links) and one child entity per primitive.
//!
//! Loading is two-phase, as in [`crate::scene`]: everything is loaded and
//! validated first, and only a fully loaded scene can be spawned, so a failed
//! load leaves the World unchanged. Every error names the file and says what
//! is wrong and where. The mapping from glTF's PBR materials and photometric
//! lights onto the Phong model is documented in `docs/gltf.md`.
//!
//! One module per step, in the order a load runs through them: `load` (the
//! entry points and the world-space bounds), `glb` (the GLB container),
//! `document` (JSON validation and extensions), `loader` (the state every
//! step shares), `buffers`, `accessors`, `meshes`, `textures`, `materials`
//! (with `metal_rough`, the per-texel baking of metal-rough textures),
//! `nodes`, `cameras`, `lights` and `extras` (`extras.phong`); `data` holds
//! the loaded scene's types, `spawn` puts it into a World, `viewer` says what
//! a viewer adds (exposure, ambient, a default camera and light rig), and
//! `error` is [`GltfError`].

mod accessors;
mod buffers;
mod cameras;
mod data;
mod document;
mod error;
mod extras;
mod glb;
mod lights;
mod load;
mod loader;
mod materials;
mod meshes;
mod metal_rough;
mod nodes;
mod spawn;
mod textures;
mod viewer;

pub use accessors::MAX_ACCESSOR_COUNT;
pub use buffers::MAX_BUFFER_BYTES;
pub use cameras::INFINITE_FAR_FACTOR;
pub use data::{Aabb, GltfCamera, GltfLight, GltfNode, GltfPrimitive, GltfScene};
pub use document::SUPPORTED_EXTENSIONS;
pub use error::GltfError;
pub use lights::PHONG_PER_LUX;
pub use load::{
    GltfLoadOptions, MAX_GLTF_FILE_BYTES, MAX_WORLD_COORDINATE, load_gltf, load_gltf_slice,
    load_gltf_slice_with, load_gltf_with,
};
pub use materials::{SHININESS_RANGE, roughness_to_shininess};
pub use nodes::decompose;
pub use spawn::{SpawnOptions, SpawnedGltf, load_gltf_into};
pub use textures::MAX_IMAGE_FILE_BYTES;
pub use viewer::{
    DEFAULT_FOV_Y, DEFAULT_RIG_AMBIENT, VIEWER_AMBIENT_SHARE, default_light_rig, frame_bounds,
};

/// Deepest accepted node chain: the depth transform propagation follows.
pub use phong_core::transform::MAX_HIERARCHY_DEPTH;

#[cfg(test)]
mod test_support;
