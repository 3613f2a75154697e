use bevy_ecs::prelude::*;
use phong_engine::prelude::*;

/// A host's frames around the engine: the device, the target and the loop
/// are the host's; the engine records into the host's encoder.
pub fn run_host(
    (device, queue, adapter): (wgpu::Device, wgpu::Queue, &wgpu::Adapter),
    (view, format, size): (&wgpu::TextureView, wgpu::TextureFormat, (u32, u32)),
    scene: &std::path::Path,
    frames: usize,
) -> anyhow::Result<()> {
    let ctx = GpuContext::new(device, queue, adapter.get_info());
    let mut world = World::new();
    let mut schedule = Schedule::default();
    PhongPlugin::new(ctx.clone(), format).build(&mut world, &mut schedule)?;
    load_scene(scene)?.spawn(&mut world);
    for _ in 0..frames {
        schedule.run(&mut world); // transforms -> view -> gather lights -> GPU uploads
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        world.resource_mut::<Renderer>().record(&mut encoder, view, format, size)?;
        // ... the host's HUD or post pass into the same encoder ...
        ctx.queue.submit([encoder.finish()]);
        world.clear_trackers(); // once a frame, as bevy's App does: removals are read once
    }
    Ok(())
}

// ---- the README's snippet ends here (a test keeps the two equal) ----

/// The README's embedding snippet as a program: a device of its own (no
/// window), a texture as the target, three frames of a scene file.
///
/// ```text
/// cargo run -p phong_examples --example readme_embed -- [SCENE]
/// ```
fn main() -> anyhow::Result<()> {
    let scene = std::env::args().nth(1).unwrap_or("assets/scenes/showcase.ron".into());
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter =
        pollster::block_on(instance.request_adapter(&Default::default())).map_err(|e| {
            anyhow::anyhow!(
                "no GPU adapter ({e}); without a GPU, install lavapipe: bash scripts/setup.sh"
            )
        })?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        required_limits: adapter.limits(),
        ..Default::default()
    }))?;
    let (format, size) = (wgpu::TextureFormat::Rgba8UnormSrgb, (320, 240));
    let target = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("host target"),
        size: wgpu::Extent3d { width: size.0, height: size.1, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        view_formats: &[],
    });
    let view = target.create_view(&Default::default());
    run_host((device, queue, &adapter), (&view, format, size), scene.as_ref(), 3)?;
    println!("{scene}: 3 frames recorded into the host's encoder");
    Ok(())
}
