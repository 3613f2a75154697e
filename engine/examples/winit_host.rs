//! A winit host: its own event loop, window, device and surface; the engine
//! is a plugin drawn into each surface frame. Resizing reconfigures the
//! surface, a minimised (zero-size) window draws nothing, closing exits.
//! `cargo run -p phong_examples --example winit_host -- [SCENE]`

use bevy_ecs::prelude::{Schedule, World};
use phong_engine::prelude::*;
use std::sync::Arc;
use winit::{application::ApplicationHandler, dpi::PhysicalSize, event::WindowEvent};
use winit::{event_loop::ActiveEventLoop, event_loop::EventLoop, window::Window, window::WindowId};

struct Gpu {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    ctx: GpuContext,
}

/// The host's device (WebGPU's default limits: the engine sizes its light
/// buffer from them) and a surface for `window`.
fn gpu(el: &ActiveEventLoop, window: Arc<Window>) -> Gpu {
    let display = Box::new(el.owned_display_handle());
    let desc = wgpu::InstanceDescriptor::new_with_display_handle_from_env(display);
    let instance = wgpu::Instance::new(desc);
    let surface = instance.create_surface(window.clone()).unwrap();
    let adapter = wgpu::util::initialize_adapter_from_env_or_default(&instance, Some(&surface));
    let adapter = pollster::block_on(adapter)
        .expect("no GPU adapter (without a GPU, install lavapipe: bash scripts/setup.sh)");
    let (device, queue) = pollster::block_on(adapter.request_device(&Default::default())).unwrap();
    let mut config = surface.get_default_config(&adapter, 1, 1).unwrap();
    config.format = config.format.add_srgb_suffix(); // the engine writes linear light
    let ctx = GpuContext::new(device, queue, adapter.get_info());
    Gpu { window, surface, config, ctx }
}

/// The host: the World and Schedule (the scene spawned), the GPU once resumed.
struct Host(World, Schedule, Option<Gpu>);

impl Host {
    /// Fits the surface and the engine's view to the window's size.
    fn fit(&mut self, size: PhysicalSize<u32>) {
        let Some(g) = self.2.as_mut() else { return };
        (g.config.width, g.config.height) = (size.width, size.height);
        if size.width == 0 || size.height == 0 {
            return; // minimised: nothing to configure or draw until restored
        }
        g.surface.configure(&g.ctx.device, &g.config);
        let mut settings = self.0.resource_mut::<RenderSettings>();
        (settings.width, settings.height) = (size.width, size.height);
        g.window.request_redraw();
    }
}

impl ApplicationHandler for Host {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.2.is_none() {
            let g = gpu(el, Arc::new(el.create_window(Window::default_attributes()).unwrap()));
            let plugin = PhongPlugin::new(g.ctx.clone(), g.config.format);
            plugin.build(&mut self.0, &mut self.1).unwrap();
            let size = g.window.inner_size();
            self.2 = Some(g);
            self.fit(size);
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        let Host(world, schedule, Some(g)) = self else { return };
        match event {
            WindowEvent::CloseRequested => el.exit(),
            WindowEvent::Resized(size) => self.fit(size),
            WindowEvent::RedrawRequested if g.config.width > 0 && g.config.height > 0 => {
                schedule.run(world);
                use wgpu::CurrentSurfaceTexture::{Suboptimal, Success};
                let (Success(frame) | Suboptimal(frame)) = g.surface.get_current_texture() else {
                    return g.surface.configure(&g.ctx.device, &g.config); // try the next frame
                };
                let view = frame.texture.create_view(&Default::default());
                let mut encoder = g.ctx.device.create_command_encoder(&Default::default());
                let (size, format) = ((g.config.width, g.config.height), g.config.format);
                let mut renderer = world.resource_mut::<Renderer>();
                renderer.record(&mut encoder, &view, format, size).unwrap();
                g.ctx.queue.submit([encoder.finish()]);
                g.ctx.queue.present(frame);
                world.clear_trackers(); // this frame's removals were read
                g.window.request_redraw();
            }
            _ => {}
        }
    }
}

fn main() {
    let scene = std::env::args().nth(1).unwrap_or("assets/scenes/showcase.ron".into());
    let mut world = World::new();
    load_scene(scene.as_ref()).expect("the scene file").spawn(&mut world);
    let event_loop = EventLoop::new().expect("no display: run under Xvfb, or use headless_png");
    event_loop.run_app(&mut Host(world, Schedule::default(), None)).unwrap();
}
