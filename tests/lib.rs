//! Test harness for integration tests that render real frames: a shared
//! headless GPU context (lavapipe in CI), scene setup through the engine's
//! plugin exactly as a host would, GPU read-back in sRGB8 and Rgba32Float,
//! the CPU reference, and comparisons that write `actual.png`,
//! `reference.png`, `mask.png` and `difference.png` under
//! `target/test-output/<name>/` when they fail.
//!
//! GPU tests never skip: without an adapter [`gpu`] panics with the name of
//! the package to install.

use std::path::PathBuf;
use std::sync::OnceLock;

use bevy_ecs::prelude::*;
use phong_engine::components::RenderSettings;
use phong_engine::gpu::{GpuContext, OffscreenTarget, Renderer};
use phong_engine::reference::{ReferenceImage, render_reference};
use phong_tools::compare::{ImageDiff, compare_rgba8};

/// The shared GPU context. Panics (fails the test) when no adapter exists,
/// naming the missing package.
pub fn gpu() -> GpuContext {
    static CTX: OnceLock<GpuContext> = OnceLock::new();
    CTX.get_or_init(|| {
        GpuContext::headless()
            .unwrap_or_else(|e| panic!("GPU tests need a wgpu adapter and never skip: {e}"))
    })
    .clone()
}

/// sRGB 8-bit colour target.
pub const SRGB: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// Linear float target for numeric tests.
pub const FLOAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;

/// A scene installed in a World + Schedule through the engine plugin.
pub struct Scene {
    /// The world (spawn into it).
    pub world: World,
    /// The host's schedule with the engine's systems.
    pub schedule: Schedule,
    /// The device.
    pub ctx: GpuContext,
    /// Target size.
    pub size: (u32, u32),
}

impl Scene {
    /// An empty scene rendering at `width` x `height`.
    pub fn new(width: u32, height: u32) -> Self {
        let ctx = gpu();
        let mut world = World::new();
        world.insert_resource(RenderSettings {
            width,
            height,
            ..Default::default()
        });
        let mut schedule = Schedule::default();
        phong_engine::plugin::install(&mut world, &mut schedule, ctx.clone(), SRGB)
            .expect("install engine");
        Self {
            world,
            schedule,
            ctx,
            size: (width, height),
        }
    }

    /// Runs the schedule once (propagate, gather, prepare).
    pub fn update(&mut self) {
        self.schedule.run(&mut self.world);
        // As a host does each frame (bevy's App does it).
        self.world.clear_trackers();
    }

    fn render_into(&mut self, format: wgpu::TextureFormat) -> OffscreenTarget {
        self.update();
        let target = OffscreenTarget::new(&self.ctx, self.size, format);
        self.world
            .resource_mut::<Renderer>()
            .render(&target.view, format, self.size)
            .expect("render");
        target
    }

    /// Renders on the GPU to an sRGB target and reads back RGBA8.
    pub fn gpu_srgb8(&mut self) -> Vec<u8> {
        let t = self.render_into(SRGB);
        t.read_bytes(&self.ctx).expect("read back")
    }

    /// Renders on the GPU to an Rgba32Float target (linear values).
    pub fn gpu_linear(&mut self) -> Vec<[f32; 4]> {
        let t = self.render_into(FLOAT);
        t.read_rgba32f(&self.ctx).expect("read back")
    }

    /// Renders with the CPU reference (after a schedule run).
    pub fn reference(&mut self) -> ReferenceImage {
        self.update();
        render_reference(&mut self.world, self.size.0, self.size.1).expect("reference render")
    }

    /// GPU (sRGB8) versus reference on unmasked pixels; writes images under
    /// `target/test-output/<name>/` for inspection.
    pub fn compare(&mut self, name: &str) -> Comparison {
        let gpu = self.gpu_srgb8();
        let reference = self.reference();
        let ref8 = reference.to_srgb8();
        let diff = compare_rgba8(self.size, &ref8, &gpu, Some(&reference.mask));
        let c = Comparison {
            name: name.to_string(),
            size: self.size,
            diff,
            gpu,
            reference,
        };
        c.write_images();
        eprintln!(
            "accuracy {name}: mean {:.3}/255, max {}/255, FLIP {:.5}, masked {:.1}%",
            c.diff.mean_abs,
            c.diff.max_abs,
            c.diff.flip_mean,
            100.0 * c.diff.masked as f64 / (self.size.0 * self.size.1) as f64
        );
        c
    }

    /// Max absolute difference of linear values (Rgba32Float target vs the
    /// f64 reference) over unmasked pixels.
    pub fn max_linear_error(&mut self) -> f64 {
        let gpu = self.gpu_linear();
        let reference = self.reference();
        let mut max = 0.0f64;
        let mut worst = 0;
        for (i, (g, r)) in gpu.iter().zip(&reference.color).enumerate() {
            for (gc, rc) in g.iter().zip(r) {
                assert!(gc.is_finite(), "non-finite GPU value at pixel {i}");
                let e = (*gc as f64 - rc).abs();
                if !reference.mask[i] && e > max {
                    max = e;
                    worst = i;
                }
            }
        }
        if max > 1e-3 {
            let (x, y) = (worst as u32 % self.size.0, worst as u32 / self.size.0);
            eprintln!(
                "largest linear error {max:.2e} at pixel ({x}, {y}): GPU {:?}, reference {:?}",
                gpu[worst], reference.color[worst]
            );
        }
        max
    }
}

/// A GPU-versus-reference comparison.
pub struct Comparison {
    /// Test name.
    pub name: String,
    /// Image size.
    pub size: (u32, u32),
    /// The numbers.
    pub diff: ImageDiff,
    /// GPU RGBA8.
    pub gpu: Vec<u8>,
    /// The reference.
    pub reference: ReferenceImage,
}

/// Where a test's images go.
pub fn output_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../target/test-output")
        .join(name);
    std::fs::create_dir_all(&dir).expect("create test output dir");
    dir
}

/// Saves RGBA8 pixels as PNG.
pub fn save_png(path: &std::path::Path, size: (u32, u32), rgba8: &[u8]) {
    image::RgbaImage::from_raw(size.0, size.1, rgba8.to_vec())
        .expect("size")
        .save(path)
        .expect("save png");
}

impl Comparison {
    fn write_images(&self) {
        let dir = output_dir(&self.name);
        save_png(&dir.join("actual.png"), self.size, &self.gpu);
        let r = self.reference.to_srgb8();
        save_png(&dir.join("reference.png"), self.size, &r);
        save_png(
            &dir.join("mask.png"),
            self.size,
            &self.reference.mask_rgba8(),
        );
        let d: Vec<u8> = r
            .chunks(4)
            .zip(self.gpu.chunks(4))
            .flat_map(|(a, b)| {
                let e = (0..3).map(|c| a[c].abs_diff(b[c])).max().unwrap_or(0);
                let v = (e as u32 * 32).min(255) as u8;
                [v, v, v, 255]
            })
            .collect();
        save_png(&dir.join("difference.png"), self.size, &d);
    }

    /// Pixels with geometry in the reference that the comparison does not
    /// mask.
    pub fn compared_geometry(&self) -> usize {
        self.reference
            .covered
            .iter()
            .zip(&self.reference.mask)
            .filter(|&(&c, &m)| c && !m)
            .count()
    }

    /// Asserts the engine core tolerances: mean <= 0.5/255, max <= 2/255,
    /// FLIP mean <= 0.01, and that a meaningful share of pixels (of all, and
    /// of those with geometry) is compared.
    pub fn assert_core_tolerances(&self) {
        self.assert_within(0.5, 2, 0.01);
    }

    /// Asserts explicit tolerances (8-bit codes; FLIP mean).
    pub fn assert_within(&self, mean: f64, max: u8, flip: f64) {
        let d = &self.diff;
        let total = (self.size.0 * self.size.1) as usize;
        assert!(
            d.compared * 2 > total,
            "{}: only {} of {} pixels compared (mask too wide?)",
            self.name,
            d.compared,
            total
        );
        // Where the reference drew something, enough of it is compared: a
        // mask that swallows the geometry (objects a few pixels across,
        // every pixel near an edge) would make the comparison vacuous.
        let covered = self.reference.covered.iter().filter(|&&c| c).count();
        let compared_geometry = self.compared_geometry();
        assert!(
            covered < 64 || (compared_geometry * 10 >= covered && compared_geometry >= 32),
            "{}: only {compared_geometry} of the {covered} pixels with geometry compared (objects \
             too small on screen for the mask?); images in {}",
            self.name,
            output_dir(&self.name).display()
        );
        assert!(
            d.mean_abs <= mean && d.max_abs <= max && d.flip_mean <= flip,
            "{}: mean {:.3}/255 (<= {mean}), max {}/255 (<= {max}) at pixel ({}, {}), FLIP {:.4} \
             (<= {flip}); images in {}",
            self.name,
            d.mean_abs,
            d.max_abs,
            d.worst as u32 % self.size.0,
            d.worst as u32 / self.size.0,
            d.flip_mean,
            output_dir(&self.name).display()
        );
    }
}

/// Scene-building shorthands for tests.
pub mod build {
    use bevy_ecs::prelude::*;
    use glam::{DVec3, Vec3};
    use phong_engine::components::*;
    use phong_engine::mesh;
    use std::sync::Arc;

    /// A perspective camera at `eye` looking at `target` (y up).
    pub fn perspective(world: &mut World, eye: DVec3, target: DVec3, fov_deg: f64) -> Entity {
        let up = if (target - eye).normalize().abs().y > 0.99 {
            DVec3::NEG_Z
        } else {
            DVec3::Y
        };
        world
            .spawn((
                Camera::perspective(fov_deg.to_radians(), 0.05, 100.0),
                Transform::from_translation(eye).looking_at(target, up),
            ))
            .id()
    }

    /// An orthographic camera straight above the origin at `height`,
    /// looking down, image top = -Z, covering `extent` metres vertically.
    pub fn top_down(world: &mut World, height: f64, extent: f64) -> Entity {
        world
            .spawn((
                Camera {
                    projection: Projection::Orthographic {
                        height: extent,
                        near: 0.01,
                        far: height * 4.0,
                    },
                    active: true,
                },
                Transform::from_translation(DVec3::new(0.0, height, 0.0))
                    .looking_at(DVec3::ZERO, DVec3::NEG_Z),
            ))
            .id()
    }

    /// A material with the given colours and shininess, no maps, no ambient.
    pub fn material(diffuse: f32, specular: f32, shininess: f32) -> PhongMaterial {
        PhongMaterial {
            ambient: Vec3::ZERO,
            diffuse: Vec3::splat(diffuse),
            specular: Vec3::splat(specular),
            shininess,
            ..Default::default()
        }
    }

    /// A plane of `size` metres at y = 0 facing +Y.
    pub fn plane(world: &mut World, size: f32, subdivisions: u32, m: PhongMaterial) -> Entity {
        world
            .spawn((
                Mesh::new(mesh::plane(size, subdivisions)),
                m,
                Transform::default(),
            ))
            .id()
    }

    /// A UV sphere at `at`.
    pub fn sphere(world: &mut World, at: DVec3, radius: f32, m: PhongMaterial) -> Entity {
        world
            .spawn((
                Mesh::new(mesh::uv_sphere(radius, 48, 24)),
                m,
                Transform::from_translation(at),
            ))
            .id()
    }

    /// A sphere of 16 segments and 8 rings: for spheres a few dozen pixels
    /// across, whose triangles must stay larger than a pixel for the
    /// reference's mask to leave their insides compared (neighbouring
    /// pixels on triangles that share no vertex are masked).
    pub fn coarse_sphere(world: &mut World, at: DVec3, radius: f32, m: PhongMaterial) -> Entity {
        world
            .spawn((
                Mesh::new(mesh::uv_sphere(radius, 16, 8)),
                m,
                Transform::from_translation(at),
            ))
            .id()
    }

    /// The camera and light of a field of cubes ([`cube_grid`]) seen
    /// whole from above at 10,000 cubes.
    pub fn cube_field_view(world: &mut World) {
        perspective(
            world,
            DVec3::new(0.0, 30.0, 30.0),
            DVec3::new(0.0, 0.0, -10.0),
            60.0,
        );
        point_light(world, DVec3::new(0.0, 10.0, 0.0), Light::point());
    }

    /// Cubes `range` of a grid 100 wide and 0.4 m apart, all of `mesh`,
    /// cube k with the k % `materials`-th of `materials` grey levels.
    pub fn cube_grid(
        world: &mut World,
        mesh: &Mesh,
        range: std::ops::Range<usize>,
        materials: usize,
    ) -> Vec<Entity> {
        range
            .map(|k| {
                let at = DVec3::new(
                    (k % 100) as f64 * 0.4 - 20.0,
                    0.0,
                    -((k / 100) as f64) * 0.4 + 10.0,
                );
                let m = material(
                    0.1 + 0.8 * (k % materials) as f32 / materials as f32,
                    0.3,
                    16.0,
                );
                world
                    .spawn((mesh.clone(), m, Transform::from_translation(at)))
                    .id()
            })
            .collect()
    }

    /// A point light at `at`.
    pub fn point_light(world: &mut World, at: DVec3, light: Light) -> Entity {
        world.spawn((light, Transform::from_translation(at))).id()
    }

    /// A smooth procedural RGBA texture: neighbouring texels differ by at
    /// most `1/8` of the range (the GPU filters with 8-bit weights).
    pub fn smooth_texture(size: u32, seed: u32) -> Arc<TextureData> {
        let mut rgba8 = Vec::with_capacity((size * size * 4) as usize);
        // One period per texture: neighbours differ by at most amp * 2 pi / size.
        let amp = (0.12 * size as f32 / std::f32::consts::TAU).min(0.4);
        for y in 0..size {
            for x in 0..size {
                let fx = x as f32 / size as f32 * std::f32::consts::TAU;
                let fy = y as f32 / size as f32 * std::f32::consts::TAU;
                let s = seed as f32;
                let r = 0.5 + amp * (fx + s).sin();
                let g = 0.5 + amp * (fy + 2.0 * s).cos();
                let b = 0.5 + 0.5 * amp * (fx + fy + s).sin();
                let a = 0.6 + amp * (fx - fy).cos().abs();
                rgba8.extend([r, g, b, a].map(|v| (v * 255.0).round() as u8));
            }
        }
        Arc::new(TextureData {
            label: format!("smooth{seed}"),
            width: size,
            height: size,
            rgba8,
        })
    }
}
