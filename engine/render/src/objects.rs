//! The object manager: per drawable entity, its slot in one shared object
//! buffer (transform and normal matrix, 112 bytes, read per instance by the
//! vertex stage through the draw list's slot array), its material's slot in
//! a shared material buffer (materials deduplicated by content: objects with
//! equal material bytes share one, bound with a dynamic offset), the bind
//! group of its texture set (one per distinct set of maps and samplers,
//! shared by every object that uses it), the mesh and permutation it draws
//! with, and its bounds for culling and sorting. Changed slots are written
//! once per frame, adjacent ones in one write. Objects that share mesh, maps
//! and material draw as one instanced draw ([`Objects::batchable`]).
//!
//! Data comes from each entity's [`Mesh`], [`PhongMaterial`],
//! [`GlobalTransform`] and [`Lightmapped`] (change-detected by
//! `prepare_gpu`); it goes to the forward pass as the draw list's objects.
//! Meshes, textures and lightmap groups are shared through their managers.

use std::collections::HashMap;
use std::num::NonZeroU64;

use bevy_ecs::entity::{EntityHashMap, EntityHashSet};
use bevy_ecs::prelude::*;
use glam::DVec3;

use phong_core::components::{GlobalTransform, Mesh, PhongMaterial, ShadingMethod, TextureRef};
use phong_core::gpu_data::{MaterialUniform, ObjectTransform};
use phong_core::lightmap::Lightmapped;

use crate::context::GpuContext;
use crate::meshes::Meshes;
use crate::pipelines::shader_key;
use crate::shader::ShaderKey;
use crate::spatial::ObjectChanges;
use crate::textures::{SlotBinding, Textures};
use crate::upload::Uploader;

/// One prepared object.
pub(crate) struct GpuObject {
    /// The entity it draws (its slot in the object buffer is its index in
    /// [`Objects`]' slot list).
    entity: Entity,
    /// Its material's slot in the material buffer.
    pub(crate) material: u32,
    pub(crate) mesh: usize,
    pub(crate) key: ShaderKey,
    /// Atlas index when lightmapped.
    pub(crate) atlas: Option<u32>,
    pub(crate) mirrored: bool,
    /// Its texture set's number (the set's maps and samplers are kept once,
    /// with the bind group every object that has the same set shares).
    pub(crate) textures: u32,
    /// Hash of what an instanced draw shares (mesh, maps, material): groups
    /// batch candidates in the draw list's order.
    pub(crate) batch: u64,
    /// Origin-relative bounding sphere centre and radius (the draw list
    /// culls and sorts with it; a camera move changes nothing here).
    pub(crate) sphere: (DVec3, f64),
}

/// The managers an object's preparation shares data with.
pub(crate) struct Stores<'a> {
    pub(crate) ctx: &'a GpuContext,
    pub(crate) uploader: &'a mut Uploader,
    pub(crate) meshes: &'a mut Meshes,
    pub(crate) textures: &'a mut Textures,
}

/// The maps and samplers of an object's four texture slots: the key of
/// the bind group it shares with every object that has the same.
pub(crate) type TextureSet = [Option<SlotBinding>; 4];

/// A texture set, its bind group and how many objects use it.
struct SharedGroup {
    set: TextureSet,
    group: wgpu::BindGroup,
    users: u32,
}

/// The size of one object's data in the shared buffer (WGSL's
/// `array<ObjectTransform>` stride).
const OBJECT_SIZE: u64 = std::mem::size_of::<ObjectTransform>() as u64;
/// The size of one material's data.
const MATERIAL_SIZE: u64 = std::mem::size_of::<MaterialUniform>() as u64;
/// Bytes from one material slot to the next: every device's dynamic-offset
/// alignment divides 256 (WebGPU's largest).
const MATERIAL_SLOT: u64 = 256;
/// Slots of a new object buffer.
const FIRST_CAPACITY: u32 = 64;
/// Slots of a new material buffer.
const FIRST_MATERIALS: u32 = 16;

/// A material's bytes: the key it is shared by.
type MaterialKey = [u32; MATERIAL_SIZE as usize / 4];

/// The deduplicated materials: one slot per distinct material, with its
/// users; a slot is written once, when its material first appears.
struct Materials {
    buffer: wgpu::Buffer,
    capacity: u32,
    slots: HashMap<MaterialKey, (u32, u32)>,
    /// Each slot's key (`None`: free).
    keys: Vec<Option<MaterialKey>>,
    free: Vec<u32>,
    /// Slots to write at the next flush.
    dirty: Vec<u32>,
}

/// Every prepared object.
pub(crate) struct Objects {
    layout: wgpu::BindGroupLayout,
    /// Each entity's slot.
    index: EntityHashMap<u32>,
    /// Each slot's object (`None`: free): the objects, densely, in the
    /// order of their data in the object buffer.
    slots: Vec<Option<GpuObject>>,
    /// Entities warned about for an invalid material.
    warned: EntityHashSet,
    /// Most slots: what the device can bind as one storage buffer.
    max_slots: u32,
    /// Warned that objects past `max_slots` are not drawn.
    warned_full: bool,
    /// Every object's data, `stride` bytes apart (the GPU holds the only
    /// copy: objects are written from their components when these change,
    /// and a grown buffer starts as a GPU copy of the old one).
    buffer: wgpu::Buffer,
    stride: u64,
    capacity: u32,
    /// Slots never used yet start at `next`; freed ones are reused first.
    next: u32,
    free: Vec<u32>,
    /// Slots whose bytes changed since the last flush, and their bytes,
    /// in the order they were prepared (a slot freed since is skipped, a
    /// slot written twice keeps its last bytes).
    dirty: Vec<(u32, ObjectTransform)>,
    /// The buffer it replaced (grown) this frame, copied into it at the
    /// next flush.
    grown_from: Option<(wgpu::Buffer, u64)>,
    materials: Materials,
    /// Texture sets by number (`None`: free), and each set's number.
    groups: Vec<Option<SharedGroup>>,
    group_of: HashMap<TextureSet, u32>,
    free_groups: Vec<u32>,
    /// Objects that came, and that went, since [`Objects::take_changes`].
    added: Vec<Entity>,
    removed: Vec<Entity>,
    /// Objects whose bounds changed since then.
    moved: Vec<Entity>,
    /// An object's drawing (pipeline, mesh, maps, material, atlas)
    /// changed since then.
    restyled: bool,
}

/// One view's draw list as object slots in drawing order (instance index
/// -> slot): an instance-rate vertex buffer, its capacity and its CPU copy.
pub(crate) struct DrawSlots {
    buffer: wgpu::Buffer,
    capacity: u32,
    slots: Vec<u32>,
}

impl DrawSlots {
    pub(crate) fn new(device: &wgpu::Device) -> Self {
        Self {
            buffer: draw_buffer(device, FIRST_CAPACITY),
            capacity: FIRST_CAPACITY,
            slots: Vec::new(),
        }
    }

    /// Writes the slots of `order` (a draw list, in drawing order) where
    /// they differ from the last list: the instance index of draw-list entry
    /// k reads slot `order[k]`'s transform.
    pub(crate) fn write(
        &mut self,
        ctx: &GpuContext,
        uploader: &mut Uploader,
        objects: &Objects,
        order: impl Iterator<Item = Entity>,
    ) {
        let slots: Vec<u32> = order.map(|e| objects.index[&e]).collect();
        if slots == self.slots {
            return;
        }
        let mut regrouped = false;
        if slots.len() as u32 > self.capacity {
            while (self.capacity as usize) < slots.len() {
                self.capacity *= 2;
            }
            self.buffer = draw_buffer(&ctx.device, self.capacity);
            regrouped = true;
        }
        // The changed span only (a new buffer: all of it).
        let same = if regrouped {
            0
        } else {
            slots
                .iter()
                .zip(&self.slots)
                .take_while(|(a, b)| a == b)
                .count()
        };
        let end = if regrouped || slots.len() != self.slots.len() {
            slots.len()
        } else {
            slots.len()
                - slots
                    .iter()
                    .rev()
                    .zip(self.slots.iter().rev())
                    .take_while(|(a, b)| a == b)
                    .count()
        };
        if end > same {
            uploader.write_buffer(
                &ctx.queue,
                &self.buffer,
                same as u64 * 4,
                bytemuck::cast_slice(&slots[same..end]),
            );
        }
        self.slots = slots;
    }

    /// The buffer (a draw binds the span of its run).
    pub(crate) fn buffer(&self) -> &wgpu::Buffer {
        &self.buffer
    }
}

impl Objects {
    pub(crate) fn new(device: &wgpu::Device, layout: wgpu::BindGroupLayout) -> Self {
        let align = device.limits().min_uniform_buffer_offset_alignment as u64;
        assert!(
            MATERIAL_SLOT.is_multiple_of(align) && MATERIAL_SLOT >= MATERIAL_SIZE,
            "dynamic offset alignment {align}"
        );
        let stride = OBJECT_SIZE;
        Self {
            layout,
            index: EntityHashMap::default(),
            slots: Vec::new(),
            warned: EntityHashSet::default(),
            warned_full: false,
            max_slots: {
                let l = device.limits();
                let bytes = l.max_storage_buffer_binding_size.min(l.max_buffer_size);
                (bytes / OBJECT_SIZE).min(u32::MAX as u64) as u32
            },
            buffer: object_buffer(device, FIRST_CAPACITY, stride),
            stride,
            capacity: FIRST_CAPACITY,
            next: 0,
            free: Vec::new(),
            dirty: Vec::new(),
            grown_from: None,
            materials: Materials {
                buffer: material_buffer(device, FIRST_MATERIALS),
                capacity: FIRST_MATERIALS,
                slots: HashMap::new(),
                keys: Vec::new(),
                free: Vec::new(),
                dirty: Vec::new(),
            },
            groups: Vec::new(),
            group_of: HashMap::new(),
            free_groups: Vec::new(),
            added: Vec::new(),
            removed: Vec::new(),
            moved: Vec::new(),
            restyled: false,
        }
    }

    /// Whether `b` can join the instanced draw `a` heads: same mesh, maps
    /// and material (the caller checks pipeline and lightmap atlas).
    pub(crate) fn batchable(a: &GpuObject, b: &GpuObject) -> bool {
        a.batch == b.batch
            && a.mesh == b.mesh
            && a.textures == b.textures
            && a.material == b.material
    }

    /// The material slot of `material`'s bytes: shared with every object
    /// that has the same, a new one (written at the next flush, the buffer
    /// grown when full) otherwise.
    fn acquire_material(
        &mut self,
        device: &wgpu::Device,
        store: &Textures,
        bytes: &MaterialUniform,
    ) -> u32 {
        let key: MaterialKey = bytemuck::cast(*bytes);
        let m = &mut self.materials;
        if let Some((slot, users)) = m.slots.get_mut(&key) {
            *users += 1;
            return *slot;
        }
        let slot = match m.free.pop() {
            Some(slot) => slot,
            None => {
                m.keys.push(None);
                m.keys.len() as u32 - 1
            }
        };
        m.keys[slot as usize] = Some(key);
        m.slots.insert(key, (slot, 1));
        m.dirty.push(slot);
        if m.keys.len() as u32 > m.capacity {
            m.capacity *= 2;
            m.buffer = material_buffer(device, m.capacity);
            // Every live material again, into the new buffer.
            m.dirty = (0..m.keys.len() as u32).collect();
            self.rebind_all(device, store);
        }
        slot
    }

    fn release_material(&mut self, slot: u32) {
        let m = &mut self.materials;
        let Some(key) = m.keys[slot as usize] else {
            return;
        };
        let users = &mut m.slots.get_mut(&key).expect("a live slot has its key").1;
        *users -= 1;
        if *users == 0 {
            m.slots.remove(&key);
            m.keys[slot as usize] = None;
            m.free.push(slot);
        }
    }

    /// Distinct materials on the GPU (each shared by its users).
    pub(crate) fn material_count(&self) -> usize {
        self.materials.slots.len()
    }

    fn rebind_all(&mut self, device: &wgpu::Device, store: &Textures) {
        for k in 0..self.groups.len() {
            if let Some(set) = self.groups[k].as_ref().map(|g| g.set) {
                let group = self.bind(device, store, &set);
                self.groups[k].as_mut().expect("listed").group = group;
            }
        }
    }

    /// The bind group of a texture set (by number) and the dynamic offset
    /// of a material slot (what an object draws with).
    pub(crate) fn binding(&self, textures: u32, material: u32) -> (&wgpu::BindGroup, u32) {
        (
            &self.groups[textures as usize]
                .as_ref()
                .expect("a drawn object's set is live")
                .group,
            (material as u64 * MATERIAL_SLOT) as u32,
        )
    }

    /// Texture sets with a bind group (each shared by its users).
    pub(crate) fn bind_groups(&self) -> usize {
        self.group_of.len()
    }

    /// `entity`'s prepared object.
    pub(crate) fn get(&self, entity: Entity) -> Option<&GpuObject> {
        let slot = *self.index.get(&entity)?;
        self.slots[slot as usize].as_ref()
    }

    /// `entity`'s prepared object, to change what it draws with.
    pub(crate) fn get_mut(&mut self, entity: Entity) -> Option<&mut GpuObject> {
        let slot = *self.index.get(&entity)?;
        self.slots[slot as usize].as_mut()
    }

    /// Every prepared object with its entity, in slot order.
    pub(crate) fn iter(&self) -> impl Iterator<Item = (Entity, &GpuObject)> {
        self.slots.iter().flatten().map(|o| (o.entity, o))
    }

    /// How many objects are prepared.
    pub(crate) fn len(&self) -> usize {
        self.index.len()
    }

    /// What changed for the draw lists since the last call: whether
    /// objects came or went, which moved (their bounds changed), and
    /// whether an object's drawing changed (pipeline, mesh, maps, material,
    /// atlas). A transform change that keeps the bounds is none of these.
    pub(crate) fn take_changes(&mut self) -> ObjectChanges {
        ObjectChanges {
            removed: std::mem::take(&mut self.removed),
            added: std::mem::take(&mut self.added),
            moved: std::mem::take(&mut self.moved),
            restyled: std::mem::take(&mut self.restyled),
        }
    }

    /// Forgets `entity`'s object: its slot is free for the next object,
    /// its texture set's group dropped with its last user. Writes nothing.
    pub(crate) fn remove(&mut self, entity: Entity) -> bool {
        let Some(slot) = self.index.remove(&entity) else {
            return false;
        };
        let o = self.slots[slot as usize]
            .take()
            .expect("an indexed slot is live");
        self.removed.push(entity);
        self.free.push(slot);
        self.release(o.textures);
        self.release_material(o.material);
        true
    }

    fn release(&mut self, number: u32) {
        let g = self.groups[number as usize]
            .as_mut()
            .expect("a used set is live");
        g.users -= 1;
        if g.users == 0 {
            let set = g.set;
            self.groups[number as usize] = None;
            self.group_of.remove(&set);
            self.free_groups.push(number);
        }
    }

    /// The number of texture set `set`, with one more user (its bind group
    /// made with its first).
    fn acquire(&mut self, device: &wgpu::Device, store: &Textures, set: &TextureSet) -> u32 {
        if let Some(&number) = self.group_of.get(set) {
            self.groups[number as usize]
                .as_mut()
                .expect("a numbered set is live")
                .users += 1;
            return number;
        }
        let group = self.bind(device, store, set);
        let shared = Some(SharedGroup {
            set: *set,
            group,
            users: 1,
        });
        let number = match self.free_groups.pop() {
            Some(n) => {
                self.groups[n as usize] = shared;
                n
            }
            None => {
                self.groups.push(shared);
                self.groups.len() as u32 - 1
            }
        };
        self.group_of.insert(*set, number);
        number
    }

    /// The texture set of number `number`.
    fn set(&self, number: u32) -> &TextureSet {
        &self.groups[number as usize]
            .as_ref()
            .expect("a used set is live")
            .set
    }

    /// A slot for a new object, the buffer grown (and every group rebuilt
    /// on the new one) when full; none past what the device can bind.
    fn allocate(&mut self, device: &wgpu::Device, store: &Textures) -> Option<u32> {
        if let Some(slot) = self.free.pop() {
            return Some(slot);
        }
        if self.next == self.max_slots {
            return None;
        }
        if self.next == self.capacity {
            self.capacity = (self.capacity * 2).min(self.max_slots);
            let old = std::mem::replace(
                &mut self.buffer,
                object_buffer(device, self.capacity, self.stride),
            );
            // What the old buffer held before this frame (nothing is
            // written before the flush); the first buffer of a frame that
            // grew several times is the one to copy.
            if self.grown_from.is_none() {
                self.grown_from = Some((old, self.next as u64 * self.stride));
            }
            self.rebind_all(device, store);
        }
        self.next += 1;
        self.slots.push(None);
        Some(self.next - 1)
    }

    /// Writes the slots changed since the last call: runs of adjacent slots
    /// in one write each (the whole buffer once after it grew).
    pub(crate) fn flush(&mut self, ctx: &GpuContext, uploader: &mut Uploader) {
        let m = &mut self.materials;
        m.dirty.sort_unstable();
        m.dirty.dedup();
        for slot in std::mem::take(&mut m.dirty) {
            if let Some(key) = &m.keys[slot as usize] {
                uploader.write_buffer(
                    &ctx.queue,
                    &m.buffer,
                    slot as u64 * MATERIAL_SLOT,
                    bytemuck::cast_slice(key),
                );
            }
        }
        if let Some((old, bytes)) = self.grown_from.take()
            && bytes > 0
        {
            // A GPU copy, submitted now: writes queued from here on land
            // after it.
            let mut encoder = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("object buffer growth"),
                });
            encoder.copy_buffer_to_buffer(&old, 0, &self.buffer, 0, bytes);
            ctx.queue.submit([encoder.finish()]);
        }
        let mut dirty = std::mem::take(&mut self.dirty);
        // In slot order (usually already: objects are prepared in storage
        // order), the last write of a slot kept, freed slots dropped.
        dirty.sort_by_key(|(slot, _)| *slot);
        let mut kept: Vec<(u32, ObjectTransform)> = Vec::with_capacity(dirty.len());
        for (slot, data) in dirty {
            if self.slots[slot as usize].is_none() {
                continue;
            }
            match kept.last_mut() {
                Some(last) if last.0 == slot => last.1 = data,
                _ => kept.push((slot, data)),
            }
        }
        let mut slots = kept.into_iter().peekable();
        let mut bytes = Vec::new();
        while let Some((first, data)) = slots.next() {
            bytes.clear();
            bytes.extend_from_slice(bytemuck::bytes_of(&data));
            let mut last = first;
            while let Some((_, next)) = slots.next_if(|(s, _)| *s == last + 1) {
                bytes.extend_from_slice(bytemuck::bytes_of(&next));
                last += 1;
            }
            uploader.write_buffer(&ctx.queue, &self.buffer, first as u64 * self.stride, &bytes);
        }
    }

    fn bind(
        &self,
        device: &wgpu::Device,
        store: &Textures,
        textures: &TextureSet,
    ) -> wgpu::BindGroup {
        let view = |slot: usize| store.view(textures[slot]);
        let sampler = |slot: usize| wgpu::BindingResource::Sampler(store.sampler(textures[slot]));
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("object"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &self.materials.buffer,
                        offset: 0,
                        size: NonZeroU64::new(MATERIAL_SIZE),
                    }),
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
                wgpu::BindGroupEntry {
                    binding: 9,
                    resource: self.buffer.as_entire_binding(),
                },
            ],
        })
    }

    /// Prepares what changed of one object (its mesh and maps uploaded on
    /// first use, its slot's bytes marked for [`Objects::flush`] when it is
    /// new or `write_transform` says its transform or the origin changed,
    /// its texture set's group when its maps changed) and returns
    /// the pipeline it needs, `None` when it is not drawn (invalid mesh
    /// data).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn prepare(
        &mut self,
        gpu: Stores<'_>,
        entity: Entity,
        mesh: &Mesh,
        material: &PhongMaterial,
        global: &GlobalTransform,
        origin: DVec3,
        method: ShadingMethod,
        write_transform: bool,
        lightmap: Option<&Lightmapped>,
    ) -> Option<(ShaderKey, bool)> {
        let Stores {
            ctx,
            uploader,
            meshes,
            textures: store,
        } = gpu;
        if !self.accept_material(entity, material) {
            return None;
        }
        // A lightmapped object draws its lightmap mesh (same vertices, or
        // split at generated chart boundaries, plus the atlas UVs).
        let drawn = lightmap.map_or(&mesh.0, |l| &l.mesh);
        let Some(mesh_id) = meshes.upload(ctx, uploader, drawn) else {
            // Invalid mesh data: logged once per mesh, not drawn.
            self.remove(entity);
            return None;
        };
        let textures = upload_maps(ctx, uploader, store, material);
        let mut key = shader_key(material, drawn, method);
        let mirrored = global.0.matrix3.determinant() < 0.0;
        let material_bytes = MaterialUniform::new(material);
        // The atlas's composite holds every layer's weighted sum (a layer
        // that does not reach the object is zero on its charts).
        key.lightmap = lightmap.is_some();
        let existing = self.index.get(&entity).copied();
        let old = existing.map(|slot| self.take_slot(slot));
        let old_style = old.as_ref().map(|(_, o)| (o.sphere, self.style(o)));
        let (slot, set_number, material_slot) = match old {
            Some((slot, o)) => {
                let (set_number, material_slot) =
                    self.rebind(&o, &ctx.device, store, &textures, &material_bytes);
                (slot, set_number, material_slot)
            }
            None => self.admit(entity, &ctx.device, store, &textures, &material_bytes)?,
        };
        // The normal matrix needs an inverse: only when the transform or
        // the origin moved, or the object is new.
        if write_transform || existing.is_none() {
            self.mark_transform(slot, global, origin);
        }
        let sphere = bounds(meshes.get(mesh_id).sphere, global, origin);
        let style = (
            key,
            mirrored,
            mesh_id,
            lightmap.map(|l| l.atlas),
            material_slot,
            textures,
        );
        self.note_change(entity, old_style, sphere, style);
        self.slots[slot as usize] = Some(GpuObject {
            entity,
            batch: batch_hash(mesh_id, set_number, material_slot),
            material: material_slot,
            mesh: mesh_id,
            key,
            atlas: lightmap.map(|l| l.atlas),
            mirrored,
            textures: set_number,
            sphere,
        });
        Some((key, mirrored))
    }

    /// Whether `material` is valid; an invalid one (only a host can spawn
    /// one: loaders reject them) is not drawn, as the CPU reference does
    /// not draw it: warned once, its object removed.
    fn accept_material(&mut self, entity: Entity, material: &PhongMaterial) -> bool {
        if let Err(e) = phong_core::validate::material(material) {
            if self.warned.insert(entity) {
                log::warn!("object {entity} is not drawn: its material's {e}; warned once");
            }
            self.remove(entity);
            return false;
        }
        true
    }

    /// Takes the prepared object out of `slot` (put back, prepared again,
    /// by [`Objects::prepare`]).
    fn take_slot(&mut self, slot: u32) -> (u32, GpuObject) {
        let o = self.slots[slot as usize].take();
        (slot, o.expect("an indexed slot is live"))
    }

    /// Marks `slot`'s transform (relative to `origin`) and normal matrix
    /// for the next [`Objects::flush`].
    fn mark_transform(&mut self, slot: u32, global: &GlobalTransform, origin: DVec3) {
        let normal_from_local = ObjectTransform::pack_normal_matrix(global);
        self.dirty.push((
            slot,
            ObjectTransform::new(global, origin, normal_from_local),
        ));
    }

    /// What of a prepared object decides how it is drawn (see [`Style`]).
    fn style(&self, o: &GpuObject) -> Style {
        (
            o.key,
            o.mirrored,
            o.mesh,
            o.atlas,
            o.material,
            *self.set(o.textures),
        )
    }

    /// The texture set and material slot of a prepared object for its new
    /// maps and material bytes: its own kept when they are the same, new
    /// ones acquired (and the old released) when they changed.
    fn rebind(
        &mut self,
        o: &GpuObject,
        device: &wgpu::Device,
        store: &Textures,
        textures: &TextureSet,
        material_bytes: &MaterialUniform,
    ) -> (u32, u32) {
        let set_number = if self.set(o.textures) != textures {
            let new = self.acquire(device, store, textures);
            self.release(o.textures);
            new
        } else {
            o.textures
        };
        let same = self.materials.keys[o.material as usize]
            == Some(bytemuck::cast::<_, MaterialKey>(*material_bytes));
        let material_slot = if same {
            o.material
        } else {
            let new = self.acquire_material(device, store, material_bytes);
            self.release_material(o.material);
            new
        };
        (set_number, material_slot)
    }

    /// A new object's slot, texture set and material slot; `None` (warned
    /// once) when the object buffer is as large as the device can bind.
    fn admit(
        &mut self,
        entity: Entity,
        device: &wgpu::Device,
        store: &Textures,
        textures: &TextureSet,
        material_bytes: &MaterialUniform,
    ) -> Option<(u32, u32, u32)> {
        let Some(slot) = self.allocate(device, store) else {
            if !std::mem::replace(&mut self.warned_full, true) {
                log::warn!(
                    "more than {} objects (the device's largest storage binding): the rest are not drawn (warned once)",
                    self.max_slots
                );
            }
            return None;
        };
        let set_number = self.acquire(device, store, textures);
        let material_slot = self.acquire_material(device, store, material_bytes);
        self.index.insert(entity, slot);
        Some((slot, set_number, material_slot))
    }

    /// Records what this preparation changed for [`Objects::take_changes`]:
    /// a new object came, an object whose bounds changed moved, one whose
    /// [`Style`] changed was restyled.
    fn note_change(
        &mut self,
        entity: Entity,
        old: Option<((DVec3, f64), Style)>,
        sphere: (DVec3, f64),
        style: Style,
    ) {
        match old {
            None => self.added.push(entity),
            Some((old_sphere, old_style)) => {
                if old_sphere != sphere {
                    self.moved.push(entity);
                }
                self.restyled |= old_style != style;
            }
        }
    }
}

/// An object buffer of `capacity` slots `stride` bytes apart (storage for
/// the vertex stage's instances).
fn object_buffer(device: &wgpu::Device, capacity: u32, stride: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("objects"),
        size: capacity as u64 * stride,
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

/// A draw-slot buffer of `capacity` u32s (an instance-rate vertex buffer).
fn draw_buffer(device: &wgpu::Device, capacity: u32) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("draw slots"),
        size: capacity as u64 * 4,
        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// What decides how a prepared object is drawn: its permutation, winding,
/// mesh, atlas, material slot and texture set (a change restyles the draw
/// lists).
type Style = (ShaderKey, bool, usize, Option<u32>, u32, TextureSet);

/// The origin-relative bounding sphere of a mesh's local `sphere` (centre,
/// radius) under `global`.
fn bounds(sphere: ([f32; 3], f32), global: &GlobalTransform, origin: DVec3) -> (DVec3, f64) {
    let (c, r) = sphere;
    let center = global.0.transform_point3(DVec3::from(c.map(f64::from))) - origin;
    (center, r as f64 * global.axis_scales().0)
}

/// The texture set of `material`'s four maps, each uploaded (and its
/// sampler made) on first use.
fn upload_maps(
    ctx: &GpuContext,
    uploader: &mut Uploader,
    store: &mut Textures,
    material: &PhongMaterial,
) -> TextureSet {
    let mut slot = |t: &Option<TextureRef>| {
        t.as_ref().map(|t| {
            store.ensure_sampler(&ctx.device, t.sampler);
            (store.upload(ctx, uploader, t), t.sampler)
        })
    };
    [
        slot(&material.diffuse_map),
        slot(&material.specular_map),
        slot(&material.emission_map),
        slot(&material.ambient_map),
    ]
}

/// Hash of what an instanced draw shares.
fn batch_hash(mesh: usize, textures: u32, material: u32) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    mesh.hash(&mut h);
    textures.hash(&mut h);
    material.hash(&mut h);
    h.finish()
}

/// A material buffer of `capacity` slots (a uniform at dynamic offsets).
fn material_buffer(device: &wgpu::Device, capacity: u32) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("materials"),
        size: capacity as u64 * MATERIAL_SLOT,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}
