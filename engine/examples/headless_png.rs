//! A headless host: its own wgpu device (no window), the engine installed
//! as a plugin, one frame of a scene file rendered to a PNG.
//!
//! ```text
//! cargo run -p phong_examples --example headless_png -- [SCENE] [OUT.png]
//! ```

use std::path::PathBuf;

use anyhow::{Context, Result};
use bevy_ecs::prelude::{Schedule, World};
use phong_engine::prelude::*;

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let scene = PathBuf::from(args.next().unwrap_or("assets/scenes/showcase.ron".into()));
    let out = PathBuf::from(args.next().unwrap_or("headless.png".into()));

    // The host's device: any adapter, its own limits (the engine sizes its
    // light buffer from them).
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = pollster::block_on(instance.request_adapter(&Default::default()))
        .context("no GPU adapter (without a GPU, install lavapipe: bash scripts/setup.sh)")?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        required_limits: adapter.limits(),
        ..Default::default()
    }))?;
    let ctx = GpuContext::new(device, queue, adapter.get_info());

    let format = wgpu::TextureFormat::Rgba8UnormSrgb;
    let mut world = World::new();
    let mut schedule = Schedule::default();
    PhongPlugin::new(ctx.clone(), format).build(&mut world, &mut schedule)?;
    let loaded = load_scene(&scene)?;
    loaded.spawn(&mut world);
    let size = match (loaded.render.width, loaded.render.height) {
        (0, _) | (_, 0) => (640, 480),
        (w, h) => (w, h),
    };
    let mut settings = world.resource_mut::<RenderSettings>();
    (settings.width, settings.height) = size;

    schedule.run(&mut world);
    let target = OffscreenTarget::new(&ctx, size, format);
    world.resource_mut::<Renderer>().render(&target.view, format, size)?;
    let rgba8 = target.read_bytes(&ctx)?;
    image::save_buffer(&out, &rgba8, size.0, size.1, image::ExtendedColorType::Rgba8)
        .with_context(|| format!("writing {}", out.display()))?;
    println!("{} -> {} ({}x{})", scene.display(), out.display(), size.0, size.1);
    Ok(())
}
