//! The demo in a window: winit's event loop, a wgpu surface, keyboard and
//! mouse input turned into [`WalkInput`] and toggles of the [`Demo`].
//!
//! Data comes from winit (key state, raw mouse motion, resizes, the
//! surface's frames); it goes to the [`Demo`] (one `update` per frame with
//! the frame's measured duration) and to the surface (the engine's pass
//! recorded into this host's encoder, then presented). The window title
//! shows frame time, shading method, lights and the bake's progress.

use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result, anyhow};
use glam::DVec2;
use phong_engine::gpu::GpuContext;
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{DeviceEvent, DeviceId, ElementState, KeyEvent, MouseButton, WindowEvent};
use winit::event_loop::{ActiveEventLoop, EventLoop};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::window::{CursorGrabMode, Window, WindowId};

use crate::demo::{BakeStatus, Demo};
use crate::walk::WalkInput;

/// How to start the window.
#[derive(Clone, Debug)]
pub struct WindowOptions {
    /// The scene file.
    pub scene: PathBuf,
    /// The lightmap cache directory.
    pub cache: PathBuf,
    /// Initial window size, pixels.
    pub size: (u32, u32),
    /// Where screenshots go.
    pub screenshots: PathBuf,
}

/// The controls, as the README lists them.
pub const CONTROLS: &str = "WASD walk, Shift run, mouse look (click to grab the cursor, Escape \
releases it), M cycle shading method, B baked lighting / every light live, F flashlight, \
L lamp bank, F12 screenshot, Q quit";

/// Whether a display is reachable (X11 is the backend built in).
pub fn display_available() -> bool {
    std::env::var_os("DISPLAY").is_some_and(|d| !d.is_empty())
}

struct Gpu {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    ctx: GpuContext,
}

fn gpu(el: &ActiveEventLoop, size: (u32, u32)) -> Result<Gpu> {
    let attrs = Window::default_attributes()
        .with_title("phong: corridor")
        .with_inner_size(PhysicalSize::new(size.0, size.1));
    let window = Arc::new(el.create_window(attrs).context("creating the window")?);
    let display = Box::new(el.owned_display_handle());
    let desc = wgpu::InstanceDescriptor::new_with_display_handle_from_env(display);
    let instance = wgpu::Instance::new(desc);
    let surface = instance
        .create_surface(window.clone())
        .context("creating the window's surface")?;
    let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
        &instance,
        Some(&surface),
    ))
    .map_err(|e| {
        anyhow!(
            "no GPU adapter for the window ({e}); without a GPU install Mesa's lavapipe: \
             sudo bash scripts/install-lavapipe.sh"
        )
    })?;
    let limits = adapter.limits();
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("phong demo"),
        required_limits: limits,
        ..Default::default()
    }))
    .context("requesting the device")?;
    let inner = window.inner_size();
    let mut config = surface
        .get_default_config(&adapter, inner.width.max(1), inner.height.max(1))
        .context("the surface supports no configuration with this adapter")?;
    config.format = config.format.add_srgb_suffix(); // the engine writes linear light
    config.present_mode = wgpu::PresentMode::AutoVsync;
    (config.width, config.height) = (inner.width, inner.height);
    let ctx = GpuContext::new(device, queue, adapter.get_info());
    Ok(Gpu {
        window,
        surface,
        config,
        ctx,
    })
}

struct App {
    options: WindowOptions,
    gpu: Option<Gpu>,
    demo: Option<Demo>,
    keys: HashSet<KeyCode>,
    look: DVec2,
    grabbed: bool,
    last: Option<Instant>,
    /// Frame times of the last half second, for the title.
    frame_ms: Vec<f64>,
    title_at: Instant,
    shots: u32,
    error: Option<anyhow::Error>,
}

impl App {
    fn fail(&mut self, el: &ActiveEventLoop, e: anyhow::Error) {
        self.error = Some(e);
        el.exit();
    }

    fn grab(&mut self, on: bool) {
        let Some(g) = &self.gpu else { return };
        let ok = if on {
            g.window
                .set_cursor_grab(CursorGrabMode::Locked)
                .or_else(|_| g.window.set_cursor_grab(CursorGrabMode::Confined))
                .is_ok()
        } else {
            g.window.set_cursor_grab(CursorGrabMode::None).is_ok()
        };
        g.window.set_cursor_visible(!on);
        self.grabbed = on && ok;
    }

    fn fit(&mut self, size: PhysicalSize<u32>) {
        let Some(g) = self.gpu.as_mut() else { return };
        (g.config.width, g.config.height) = (size.width, size.height);
        if size.width > 0 && size.height > 0 {
            g.surface.configure(&g.ctx.device, &g.config);
            g.window.request_redraw();
        }
    }

    fn key(&mut self, el: &ActiveEventLoop, code: KeyCode, pressed: bool) {
        if !pressed {
            self.keys.remove(&code);
            return;
        }
        let repeat = !self.keys.insert(code);
        if repeat {
            return;
        }
        let Some(demo) = self.demo.as_mut() else {
            return;
        };
        match code {
            KeyCode::Escape => self.grab(false),
            KeyCode::KeyQ => el.exit(),
            KeyCode::KeyM => {
                let m = demo.cycle_method();
                eprintln!("shading: {m:?}");
            }
            KeyCode::KeyB => {
                let on = !demo.baked_lighting();
                demo.set_baked_lighting(on);
                eprintln!(
                    "baked lighting: {}",
                    if on { "on" } else { "off (every light live)" }
                );
            }
            KeyCode::KeyF => {
                let on = !demo.flashlight();
                demo.set_flashlight(on);
            }
            KeyCode::KeyL => {
                let on = !demo.bank();
                demo.set_bank(on);
            }
            KeyCode::F12 => {
                if let Err(e) = self.screenshot() {
                    eprintln!("screenshot failed: {e:#}");
                }
            }
            _ => {}
        }
    }

    fn screenshot(&mut self) -> Result<()> {
        let (Some(g), Some(demo)) = (&self.gpu, self.demo.as_mut()) else {
            return Ok(());
        };
        let size = (g.config.width.max(1), g.config.height.max(1));
        self.shots += 1;
        std::fs::create_dir_all(&self.options.screenshots)?;
        let path = self
            .options
            .screenshots
            .join(format!("screenshot-{:03}.png", self.shots));
        crate::headless::capture(&g.ctx, demo, size, &path)?;
        println!("screenshot: {}", path.display());
        Ok(())
    }

    fn input(&mut self) -> WalkInput {
        let down = |k: KeyCode| self.keys.contains(&k);
        let axis = |pos: KeyCode, neg: KeyCode| down(pos) as i32 as f64 - down(neg) as i32 as f64;
        let look = std::mem::take(&mut self.look);
        WalkInput {
            forward: axis(KeyCode::KeyW, KeyCode::KeyS),
            strafe: axis(KeyCode::KeyD, KeyCode::KeyA),
            run: down(KeyCode::ShiftLeft) || down(KeyCode::ShiftRight),
            look: if self.grabbed { look } else { DVec2::ZERO },
        }
    }

    fn redraw(&mut self) -> Result<()> {
        let now = Instant::now();
        let dt = self.last.map_or(0.0, |t| (now - t).as_secs_f64());
        self.last = Some(now);
        let input = self.input();
        let (Some(g), Some(demo)) = (self.gpu.as_mut(), self.demo.as_mut()) else {
            return Ok(());
        };
        if g.config.width == 0 || g.config.height == 0 {
            return Ok(()); // minimised: nothing to draw until restored
        }
        demo.update(&input, dt);
        use wgpu::CurrentSurfaceTexture as S;
        let frame = match g.surface.get_current_texture() {
            S::Success(f) | S::Suboptimal(f) => f,
            S::Timeout | S::Occluded => {
                g.window.request_redraw();
                return Ok(());
            }
            _ => {
                // Lost or outdated: configure again and try the next frame.
                g.surface.configure(&g.ctx.device, &g.config);
                g.window.request_redraw();
                return Ok(());
            }
        };
        let view = frame.texture.create_view(&Default::default());
        let mut encoder = g.ctx.device.create_command_encoder(&Default::default());
        let size = (g.config.width, g.config.height);
        demo.record(&mut encoder, &view, g.config.format, size)?;
        g.ctx.queue.submit([encoder.finish()]);
        g.window.pre_present_notify();
        g.ctx.queue.present(frame);
        self.frame_ms.push(dt * 1e3);
        if now.duration_since(self.title_at).as_secs_f64() >= 0.5 {
            self.title_at = now;
            let mut ms = std::mem::take(&mut self.frame_ms);
            ms.sort_by(f64::total_cmp);
            let median = ms.get(ms.len() / 2).copied().unwrap_or(0.0);
            let (s, m, d) = demo.light_counts();
            let bake = match demo.bake_status() {
                BakeStatus::None => "no static geometry".to_string(),
                BakeStatus::Baking { done, total } => format!(
                    "baking {:.0}% (lit live until it lands)",
                    100.0 * done as f64 / total.max(1) as f64
                ),
                BakeStatus::Ready { .. } if demo.baked_lighting() => "baked".into(),
                BakeStatus::Ready { .. } => "every light live".into(),
                BakeStatus::Failed => "bake failed: every light live".into(),
            };
            g.window.set_title(&format!(
                "phong: {median:.1} ms ({:.0} fps) | {:?} | {s} static ({m} Mixed), {d} dynamic | {bake} | {}x{} | {}",
                1e3 / median.max(1e-3),
                demo.method(),
                size.0,
                size.1,
                g.ctx.describe(),
            ));
        }
        g.window.request_redraw();
        Ok(())
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.gpu.is_some() {
            return;
        }
        let result = gpu(el, self.options.size).and_then(|g| {
            let size = (g.config.width.max(1), g.config.height.max(1));
            let demo = Demo::new(
                &g.ctx,
                g.config.format,
                &self.options.scene,
                &self.options.cache,
                size,
            )?;
            Ok((g, demo))
        });
        match result {
            Ok((g, demo)) => {
                let size = g.window.inner_size();
                eprintln!("window on {}", g.ctx.describe());
                eprintln!("controls: {CONTROLS}");
                self.gpu = Some(g);
                self.demo = Some(demo);
                self.fit(size);
                self.grab(true);
            }
            Err(e) => self.fail(el, e),
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => el.exit(),
            WindowEvent::Resized(size) => self.fit(size),
            WindowEvent::Focused(false) => {
                self.keys.clear();
                self.grab(false);
            }
            WindowEvent::MouseInput {
                state: ElementState::Pressed,
                button: MouseButton::Left,
                ..
            } => self.grab(true),
            WindowEvent::KeyboardInput {
                event:
                    KeyEvent {
                        physical_key: PhysicalKey::Code(code),
                        state,
                        ..
                    },
                ..
            } => self.key(el, code, state == ElementState::Pressed),
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.redraw() {
                    self.fail(el, e);
                }
            }
            _ => {}
        }
    }

    fn device_event(&mut self, _: &ActiveEventLoop, _: DeviceId, event: DeviceEvent) {
        if let DeviceEvent::MouseMotion { delta } = event
            && self.grabbed
        {
            self.look += DVec2::new(delta.0, delta.1);
        }
    }
}

/// Runs the demo in a window until it is closed.
pub fn run(options: WindowOptions) -> Result<()> {
    let event_loop = EventLoop::new().context("opening the display")?;
    let mut app = App {
        options,
        gpu: None,
        demo: None,
        keys: HashSet::new(),
        look: DVec2::ZERO,
        grabbed: false,
        last: None,
        frame_ms: Vec::new(),
        title_at: Instant::now(),
        shots: 0,
        error: None,
    };
    event_loop.run_app(&mut app).context("the event loop")?;
    // The demo (and its bake thread) before the device.
    app.demo = None;
    app.gpu = None;
    match app.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
