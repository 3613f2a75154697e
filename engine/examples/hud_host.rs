//! A host that records the engine's pass and a pass of its own into one
//! command encoder: the scene, then a HUD bar drawn over it, submitted
//! once. The engine never submits: the host does.
//!
//! ```text
//! cargo run -p phong_examples --example hud_host -- [SCENE] [OUT.png]
//! ```

use std::path::PathBuf;

use anyhow::Result;
use bevy_ecs::prelude::{Schedule, World};
use phong_engine::prelude::*;
use phong_tools::overlay::Overlay;

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let scene = PathBuf::from(args.next().unwrap_or("assets/scenes/showcase.ron".into()));
    let out = PathBuf::from(args.next().unwrap_or("hud.png".into()));
    let ctx = GpuContext::headless()?; // stands in for the host's own device
    let (format, size) = (wgpu::TextureFormat::Rgba8UnormSrgb, (640, 360));

    let mut world = World::new();
    let mut schedule = Schedule::default();
    PhongPlugin::new(ctx.clone(), format).build(&mut world, &mut schedule)?;
    load_scene(&scene)?.spawn(&mut world);
    let mut settings = world.resource_mut::<RenderSettings>();
    (settings.width, settings.height) = size;
    let hud = Overlay::new(&ctx.device, format);

    schedule.run(&mut world);
    let target = OffscreenTarget::new(&ctx, size, format);
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    // 1. The engine's forward pass (clears the target, draws the scene).
    world.resource_mut::<Renderer>().record(&mut encoder, &target.view, format, size)?;
    // 2. The host's own pass on top: a bar and a box in the corner.
    let rects = [[16, 320, 624, 344], [16, 16, 96, 40]];
    hud.record(&ctx.device, &mut encoder, &target.view, size, &rects, [0.9, 0.6, 0.1, 1.0]);
    // 3. One submission. wgpu reports errors in the recorded commands here,
    //    to this error scope.
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
    ctx.queue.submit([encoder.finish()]);
    if let Some(e) = pollster::block_on(scope.pop()) {
        anyhow::bail!("the frame's commands were rejected: {e}");
    }
    let rgba8 = target.read_bytes(&ctx)?;
    image::save_buffer(&out, &rgba8, size.0, size.1, image::ExtendedColorType::Rgba8)?;
    println!("{} with a HUD -> {}", scene.display(), out.display());
    Ok(())
}
