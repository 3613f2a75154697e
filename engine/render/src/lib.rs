//! # phong_render
//!
//! The wgpu side of the engine: the context and its counting uploader,
//! shader composition and permutation keys, one small manager per kind of
//! GPU data (meshes, textures, objects, lightmaps, the frame's view and
//! lights), the pipelines and the forward pass, and offscreen targets with
//! read-back.
//!
//! Data comes from the World as `phong_core` components and resources
//! (gathered lights, the active view, lightmaps) through [`prepare_gpu`]; it
//! goes to the host's command encoder and target view
//! ([`Renderer::record`]). The engine never creates the device for a host:
//! [`GpuContext::headless`] exists for the command line and tests.
//!
//! Module graph (one way): `context` and `upload` at the bottom, with
//! `shader` (composition, permutation keys) and `clusters` (light culling,
//! CPU only) beside them; the managers (`meshes`, `textures`, `lightmaps`,
//! `lights`, `pipelines`) on them; `objects` on the managers; `pass` on all of those; `renderer` on
//! top.

#![deny(missing_docs)]

mod clusters;
mod context;
pub mod driver;
mod fullscreen;
mod lightmaps;
mod lights;
mod meshes;
mod objects;
mod pass;
mod pipelines;
mod renderer;
pub mod shader;
mod spatial;
mod target;
mod textures;
mod timing;
mod upload;

pub use clusters::ClusterStats;
pub use context::{GpuContext, GpuError};
pub use fullscreen::{FullscreenPipeline, begin_color_pass};
pub use lights::{LightCulling, LightLayout, LightUpload, MERGE_GAP, MixedLights, soa_bytes};
pub use pass::{DrawList, OpaqueOrder, Viewport};
pub use pipelines::DEPTH_FORMAT;
pub use renderer::{
    ObjectQuery, REBASE_DISTANCE, Renderer, RendererSettings, RendererStats, prepare_gpu,
};
pub use shader::{DebugView, ShaderSources};
pub use spatial::CullStats;
pub use target::OffscreenTarget;
pub use upload::UploadStats;
