//! The object manager: per drawable entity, its uniform buffer (transform,
//! normal matrix, material), its bind group (uniform, samplers, maps), the
//! mesh and permutation it draws with, and its bounds for culling and
//! sorting.
//!
//! Data comes from each entity's [`Mesh`], [`PhongMaterial`],
//! [`GlobalTransform`] and [`Lightmapped`] (change-detected by
//! `prepare_gpu`); it goes to the forward pass as the draw list's objects.
//! Meshes, textures and lightmap groups are shared through their managers.

use std::collections::{HashMap, HashSet};

use bevy_ecs::prelude::*;
use glam::DVec3;

use phong_core::components::{GlobalTransform, Mesh, PhongMaterial, ShadingMethod, TextureRef};
use phong_core::gpu_data::ObjectUniform;
use phong_core::lightmap::Lightmapped;
use phong_core::view::View;

use crate::context::GpuContext;
use crate::meshes::Meshes;
use crate::pipelines::shader_key;
use crate::shader::ShaderKey;
use crate::textures::{SlotBinding, Textures};
use crate::upload::Uploader;

/// One prepared object.
pub(crate) struct GpuObject {
    uniform: wgpu::Buffer,
    written: ObjectUniform,
    pub(crate) bind_group: wgpu::BindGroup,
    pub(crate) mesh: usize,
    pub(crate) key: ShaderKey,
    /// Atlas index when lightmapped.
    pub(crate) atlas: Option<u32>,
    pub(crate) mirrored: bool,
    /// Per slot: the texture key and the sampler settings.
    textures: [Option<SlotBinding>; 4],
    /// Camera-relative bounding sphere centre and radius.
    pub(crate) sphere: (DVec3, f64),
    /// View-space depth of the centre (for back-to-front sorting).
    pub(crate) view_depth: f64,
}

/// The managers an object's preparation shares data with.
pub(crate) struct Stores<'a> {
    pub(crate) ctx: &'a GpuContext,
    pub(crate) uploader: &'a mut Uploader,
    pub(crate) meshes: &'a mut Meshes,
    pub(crate) textures: &'a mut Textures,
}

/// Every prepared object.
pub(crate) struct Objects {
    layout: wgpu::BindGroupLayout,
    pub(crate) map: HashMap<Entity, GpuObject>,
    /// Entities warned about for an invalid material.
    warned: HashSet<Entity>,
}

impl Objects {
    pub(crate) fn new(layout: wgpu::BindGroupLayout) -> Self {
        Self {
            layout,
            map: HashMap::new(),
            warned: HashSet::new(),
        }
    }

    fn bind(
        &self,
        device: &wgpu::Device,
        store: &Textures,
        uniform: &wgpu::Buffer,
        textures: &[Option<SlotBinding>; 4],
    ) -> wgpu::BindGroup {
        let view = |slot: usize| store.view(textures[slot]);
        let sampler = |slot: usize| wgpu::BindingResource::Sampler(store.sampler(textures[slot]));
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("object"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: sampler(0),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: sampler(1),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: sampler(2),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: wgpu::BindingResource::TextureView(view(0)),
                },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: wgpu::BindingResource::TextureView(view(1)),
                },
                wgpu::BindGroupEntry {
                    binding: 6,
                    resource: wgpu::BindingResource::TextureView(view(2)),
                },
                wgpu::BindGroupEntry {
                    binding: 7,
                    resource: sampler(3),
                },
                wgpu::BindGroupEntry {
                    binding: 8,
                    resource: wgpu::BindingResource::TextureView(view(3)),
                },
            ],
        })
    }

    /// Uploads what changed of one object (its mesh and maps on first use,
    /// its uniform when the bytes differ, a new bind group when its maps
    /// changed) and returns the pipeline it needs, `None` when it is not
    /// drawn (invalid mesh data).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn prepare(
        &mut self,
        gpu: Stores<'_>,
        entity: Entity,
        mesh: &Mesh,
        material: &PhongMaterial,
        global: &GlobalTransform,
        view: &View,
        method: ShadingMethod,
        transform_changed: bool,
        lightmap: Option<&Lightmapped>,
    ) -> Option<(ShaderKey, bool)> {
        let Stores {
            ctx,
            uploader,
            meshes,
            textures: store,
        } = gpu;
        // An invalid material (only a host can spawn one: loaders reject
        // them) is not drawn, as the CPU reference does not draw it.
        if let Err(e) = phong_core::validate::material(material) {
            if self.warned.insert(entity) {
                log::warn!("object {entity} is not drawn: its material's {e}; warned once");
            }
            self.map.remove(&entity);
            return None;
        }
        // A lightmapped object draws its lightmap mesh (same vertices, or
        // split at generated chart boundaries, plus the atlas UVs).
        let drawn = lightmap.map_or(&mesh.0, |l| &l.mesh);
        let Some(mesh_id) = meshes.upload(ctx, uploader, drawn) else {
            // Invalid mesh data: logged once per mesh, not drawn.
            self.map.remove(&entity);
            return None;
        };
        let mut slot = |t: &Option<TextureRef>| {
            t.as_ref().map(|t| {
                store.ensure_sampler(&ctx.device, t.sampler);
                (store.upload(ctx, uploader, t), t.sampler)
            })
        };
        let textures = [
            slot(&material.diffuse_map),
            slot(&material.specular_map),
            slot(&material.emission_map),
            slot(&material.ambient_map),
        ];
        let mut key = shader_key(material, drawn, method);
        let mirrored = global.0.matrix3.determinant() < 0.0;
        // The normal matrix needs an inverse: only when the transform moved.
        let normal_from_local = match self.map.get(&entity) {
            Some(o) if !transform_changed => o.written.normal_from_local,
            _ => ObjectUniform::pack_normal_matrix(global),
        };
        let uniform = ObjectUniform::new(global, view.camera_position, material, normal_from_local);
        // The atlas's composite holds every layer's weighted sum (a layer
        // that does not reach the object is zero on its charts).
        key.lightmap = lightmap.is_some();
        let needs_bind = match self.map.get(&entity) {
            Some(o) => o.textures != textures,
            None => true,
        };
        let previous = self.map.get(&entity).map(|o| o.written);
        let (buffer, bind_group) = match self.map.remove(&entity) {
            Some(o) if !needs_bind => (o.uniform, o.bind_group),
            old => {
                let buffer = old.map(|o| o.uniform).unwrap_or_else(|| {
                    ctx.device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("object"),
                        size: std::mem::size_of::<ObjectUniform>() as u64,
                        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    })
                });
                let bg = self.bind(&ctx.device, store, &buffer, &textures);
                (buffer, bg)
            }
        };
        // A change that leaves the packed bytes equal (e.g. a camera
        // rotation: transforms are relative to the camera's position only)
        // writes nothing.
        if previous != Some(uniform) {
            uploader.write_buffer(&ctx.queue, &buffer, 0, bytemuck::bytes_of(&uniform));
        }
        let (c, r) = meshes.get(mesh_id).sphere;
        let center =
            global.0.transform_point3(DVec3::from(c.map(f64::from))) - view.camera_position;
        let m = global.0.matrix3;
        let scale = m
            .x_axis
            .length()
            .max(m.y_axis.length())
            .max(m.z_axis.length());
        let view_depth = -(view.view_from_relative.transform_point3(center)).z;
        self.map.insert(
            entity,
            GpuObject {
                uniform: buffer,
                written: uniform,
                bind_group,
                mesh: mesh_id,
                key,
                atlas: lightmap.map(|l| l.atlas),
                mirrored,
                textures,
                sphere: (center, r as f64 * scale),
                view_depth,
            },
        );
        Some((key, mirrored))
    }
}
