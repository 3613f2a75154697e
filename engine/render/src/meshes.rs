//! The mesh manager: one set of vertex and index buffers per distinct
//! [`MeshData`] however many objects draw it, validated before upload.
//!
//! Data comes from [`phong_core::components::Mesh`] components (and the
//! lightmapped meshes of [`phong_core::lightmap::Lightmapped`]), keyed by
//! the `Arc`'s address; it goes to the forward pass as vertex and index
//! buffers. A copy is dropped once its source data is gone.

use std::collections::HashMap;
use std::sync::{Arc, Weak};

use phong_core::components::{LightmapUv, MeshData};

use crate::context::GpuContext;
use crate::upload::Uploader;

/// A mesh on the GPU: one buffer per attribute (absent ones omitted) and the
/// indices.
pub(crate) struct GpuMesh {
    source: Weak<MeshData>,
    pub(crate) positions: wgpu::Buffer,
    pub(crate) normals: wgpu::Buffer,
    pub(crate) uv0: wgpu::Buffer,
    pub(crate) uv1: Option<wgpu::Buffer>,
    pub(crate) lightmap_uv: Option<wgpu::Buffer>,
    pub(crate) colors: Option<wgpu::Buffer>,
    pub(crate) indices: wgpu::Buffer,
    pub(crate) index_count: u32,
    /// Local bounding sphere (centre, radius).
    pub(crate) sphere: ([f32; 3], f32),
}

/// Every uploaded mesh, and the meshes found invalid (logged once, never
/// drawn).
#[derive(Default)]
pub(crate) struct Meshes {
    map: HashMap<usize, GpuMesh>,
    invalid: HashMap<usize, Weak<MeshData>>,
}

impl Meshes {
    /// Uploads (and first validates) a mesh the first time it is seen;
    /// `None` when its data is invalid.
    pub(crate) fn upload(
        &mut self,
        ctx: &GpuContext,
        uploader: &mut Uploader,
        mesh: &Arc<MeshData>,
    ) -> Option<usize> {
        let id = Arc::as_ptr(mesh) as usize;
        if self
            .map
            .get(&id)
            .is_some_and(|m| m.source.strong_count() > 0)
        {
            return Some(id);
        }
        if self.invalid.get(&id).is_some_and(|w| w.strong_count() > 0) {
            return None;
        }
        if let Err(e) = phong_core::validate::mesh(mesh) {
            log::error!("mesh not drawn: {e}");
            self.invalid.insert(id, Arc::downgrade(mesh));
            return None;
        }
        let device = &ctx.device;
        let queue = &ctx.queue;
        let mut make = |label: &str, usage: wgpu::BufferUsages, bytes: &[u8]| {
            // Buffers are at least 4 bytes and a multiple of 4.
            let size = (bytes.len().max(4) as u64).next_multiple_of(4);
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            uploader.write_buffer(queue, &buffer, 0, bytes);
            buffer
        };
        let v = wgpu::BufferUsages::VERTEX;
        let gpu = GpuMesh {
            source: Arc::downgrade(mesh),
            positions: make("positions", v, bytemuck::cast_slice(&mesh.positions)),
            normals: make("normals", v, bytemuck::cast_slice(&mesh.normals)),
            uv0: make("uv0", v, bytemuck::cast_slice(&mesh.uv0)),
            uv1: mesh
                .uv1
                .as_ref()
                .map(|uv| make("uv1", v, bytemuck::cast_slice(uv))),
            lightmap_uv: match &mesh.lightmap_uv {
                Some(LightmapUv::Own(uv)) => Some(make("lightmap uv", v, bytemuck::cast_slice(uv))),
                Some(LightmapUv::Uv1) => mesh
                    .uv1
                    .as_ref()
                    .map(|uv| make("lightmap uv", v, bytemuck::cast_slice(uv))),
                None => None,
            },
            colors: mesh
                .colors
                .as_ref()
                .map(|c| make("colors", v, bytemuck::cast_slice(c))),
            indices: make(
                "indices",
                wgpu::BufferUsages::INDEX,
                bytemuck::cast_slice(&mesh.indices),
            ),
            index_count: mesh.indices.len() as u32,
            sphere: mesh.bounding_sphere(),
        };
        self.map.insert(id, gpu);
        Some(id)
    }

    /// An uploaded mesh by id.
    pub(crate) fn get(&self, id: usize) -> &GpuMesh {
        &self.map[&id]
    }

    /// Forgets copies whose source data is gone.
    pub(crate) fn sweep(&mut self) {
        self.map.retain(|_, m| m.source.strong_count() > 0);
        self.invalid.retain(|_, m| m.strong_count() > 0);
    }
}
