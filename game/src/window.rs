//! The demo in a window: winit's event loop, a wgpu surface, keyboard and
//! mouse input turned into [`WalkInput`] and toggles of the [`Demo`].
//!
//! Data comes from winit (key state, raw mouse motion, resizes, the
//! surface's frames); it goes to the [`Demo`] (one `update` per frame with
//! the frame's measured duration) and to the surface (the engine's pass
//! recorded into this host's encoder, then presented). The window title
//! shows frame time, shading method, lights and the bake's progress.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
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

use crate::controls::{Action, Held, Move, SCRIPT_FRAME_SECONDS, Script};
use crate::demo::Demo;
use crate::hud::{HostStats, Hud};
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
    /// An input script replayed frame by frame (fixed frame time, the bake
    /// awaited before the first frame), for tests and recordings.
    pub script: Option<Script>,
    /// The engine's `shaders/` folder, watched for edits (hot reload).
    pub shaders: Option<PathBuf>,
    /// Initial render scale (0.25 to 1).
    pub render_scale: f32,
}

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

impl Gpu {
    /// Configures the surface for `config`; an error (a window already
    /// destroyed, a surface the adapter can no longer present to) comes
    /// back instead of reaching wgpu's fatal default handler.
    fn configure(&self) -> Result<()> {
        let scope = self
            .ctx
            .device
            .push_error_scope(wgpu::ErrorFilter::Validation);
        self.surface.configure(&self.ctx.device, &self.config);
        match pollster::block_on(scope.pop()) {
            None => Ok(()),
            Some(e) => Err(anyhow!("the window's surface cannot be configured: {e}")),
        }
    }

    /// The surface's next frame; `None` when there is none to draw this
    /// time (timed out, occluded, or lost and configured again; the next
    /// redraw asked for). `lost_since` is when the surface could not be
    /// configured.
    fn acquire(
        &self,
        lost_since: &mut Option<Instant>,
        now: Instant,
    ) -> Result<Option<wgpu::SurfaceTexture>> {
        use wgpu::CurrentSurfaceTexture as S;
        let frame = match self.surface.get_current_texture() {
            S::Success(f) | S::Suboptimal(f) => f,
            S::Timeout | S::Occluded => {
                self.window.request_redraw();
                return Ok(None);
            }
            _ => {
                // Lost or outdated: configure again and try the next frame.
                // A surface that cannot be configured is given two seconds
                // for the window's own end (a destroyed window reports
                // Destroyed after its last redraw) before it is an error.
                if let Err(e) = self.configure() {
                    let since = *lost_since.get_or_insert(now);
                    if now.duration_since(since).as_secs_f64() > 2.0 {
                        return Err(e);
                    }
                } else {
                    *lost_since = None;
                }
                self.window.request_redraw();
                return Ok(None);
            }
        };
        Ok(Some(frame))
    }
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
             bash scripts/setup.sh"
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
    // Screenshots copy the presented frame itself when the surface allows.
    if surface
        .get_capabilities(&adapter)
        .usages
        .contains(wgpu::TextureUsages::COPY_SRC)
    {
        config.usage |= wgpu::TextureUsages::COPY_SRC;
    }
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
    held: Held,
    look: DVec2,
    /// Frames drawn (the script's clock).
    frame: u64,
    /// A screenshot asked for, taken from the next drawn frame.
    shot_pending: bool,
    /// Since when the surface could not be configured.
    lost_since: Option<Instant>,
    hud: Option<Hud>,
    egui_input: Option<egui_winit::State>,
    /// The adapter and backend in words (for the HUD, made once).
    adapter: String,
    upscaler: Option<crate::upscale::Upscaler>,
    render_scale: f32,
    /// Watched shader files' modification times, and when last looked at.
    shader_stamp: Option<Vec<Option<std::time::SystemTime>>>,
    shader_checked: Instant,
    shader_error: Option<String>,
    grabbed: bool,
    last: Option<Instant>,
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

    fn fit(&mut self, size: PhysicalSize<u32>) -> Result<()> {
        let Some(g) = self.gpu.as_mut() else {
            return Ok(());
        };
        (g.config.width, g.config.height) = (size.width, size.height);
        if size.width > 0 && size.height > 0 {
            g.configure()?;
            g.window.request_redraw();
        }
        Ok(())
    }

    fn key(&mut self, el: &ActiveEventLoop, code: KeyCode, pressed: bool) {
        if let Some(m) = movement(code) {
            if pressed {
                self.held.0.insert(m);
            } else {
                self.held.0.remove(&m);
            }
        }
        if !pressed {
            self.keys.remove(&code);
            return;
        }
        if !self.keys.insert(code) {
            return; // auto-repeat
        }
        if matches!(code, KeyCode::BracketLeft | KeyCode::BracketRight) {
            let step = if code == KeyCode::BracketLeft {
                -0.25
            } else {
                0.25
            };
            self.render_scale = (self.render_scale + step).clamp(0.25, 1.0);
            eprintln!("render scale {:.2}", self.render_scale);
            return;
        }
        if code == KeyCode::Escape {
            self.grab(false);
            if let (Some(demo), Some(hud)) = (self.demo.as_mut(), self.hud.as_mut()) {
                hud.editing = Some(demo.pick_under_crosshair());
            }
        } else if let Some(a) = action(code) {
            self.act(el, a);
        }
    }

    fn act(&mut self, el: &ActiveEventLoop, a: Action) {
        let Some(demo) = self.demo.as_mut() else {
            return;
        };
        match a {
            Action::Quit => el.exit(),
            Action::Screenshot => self.shot_pending = true,
            Action::ToggleHud => {
                if let Some(h) = self.hud.as_mut() {
                    h.visible = !h.visible;
                }
            }
            Action::ToggleKeys => {
                if let Some(h) = self.hud.as_mut() {
                    h.keys = !h.keys;
                }
            }
            a => {
                a.apply(demo);
                eprintln!("{a:?}: {}", demo.toggles());
            }
        }
    }

    /// Hot reload: twice a second, looks at the shader files' modification
    /// times; after a change, rebuilds the engine's pipelines from them (a
    /// broken edit keeps the last good ones, its error shown in the HUD).
    fn watch_shaders(&mut self, now: Instant) {
        let (Some(dir), Some(demo)) = (self.options.shaders.clone(), self.demo.as_mut()) else {
            return;
        };
        if now.duration_since(self.shader_checked).as_secs_f64() < 0.5 {
            return;
        }
        self.shader_checked = now;
        let stamp: Vec<_> = phong_engine::gpu::ShaderSources::file_names()
            .iter()
            .map(|f| {
                std::fs::metadata(dir.join(f))
                    .and_then(|m| m.modified())
                    .ok()
            })
            .collect();
        let changed = self.shader_stamp.as_ref().is_some_and(|s| *s != stamp);
        self.shader_stamp = Some(stamp);
        if !changed {
            return;
        }
        match demo.reload_shaders(&dir) {
            Ok(n) => {
                eprintln!("shaders reloaded from {} ({n} permutations)", dir.display());
                self.shader_error = None;
            }
            Err(e) => {
                eprintln!("shader reload failed (the last good pipelines stay): {e:#}");
                self.shader_error = Some(format!("{e:#}"));
            }
        }
    }

    /// This frame's walk input and duration: the held keys and the mouse
    /// (while grabbed) over the measured time, or the script's frame (its
    /// key presses acted on) at its fixed frame time; `None` once the
    /// script has ended (the event loop told to exit).
    fn frame_input(&mut self, el: &ActiveEventLoop, measured: f64) -> Option<(WalkInput, f64)> {
        let look = std::mem::take(&mut self.look);
        let look = if self.grabbed { look } else { DVec2::ZERO };
        let mut input = self.held.input(look);
        let mut dt = measured;
        if let Some(script) = self.options.script.as_mut() {
            let (scripted, presses) = script.frame(self.frame);
            let done = self.frame > script.last_frame();
            input = scripted;
            dt = SCRIPT_FRAME_SECONDS;
            for a in presses {
                self.act(el, a);
            }
            if done {
                el.exit();
                return None;
            }
        }
        Some((input, dt))
    }

    fn redraw(&mut self, el: &ActiveEventLoop) -> Result<()> {
        let now = Instant::now();
        self.watch_shaders(now);
        let measured = self.last.map_or(0.0, |t| (now - t).as_secs_f64());
        self.last = Some(now);
        let Some((input, dt)) = self.frame_input(el, measured) else {
            return Ok(());
        };
        self.frame += 1;
        let (Some(g), Some(demo)) = (self.gpu.as_mut(), self.demo.as_mut()) else {
            return Ok(());
        };
        if g.config.width == 0 || g.config.height == 0 {
            return Ok(()); // minimised: nothing to draw until restored
        }
        demo.update(&input, dt);
        let Some(frame) = g.acquire(&mut self.lost_since, now)? else {
            return Ok(());
        };
        let view = frame.texture.create_view(&Default::default());
        let mut encoder = g.ctx.device.create_command_encoder(&Default::default());
        let size = (g.config.width, g.config.height);
        // At a render scale below 1 the engine draws a smaller frame that
        // the upscaler stretches over the surface.
        let render_size = crate::upscale::scaled(size, self.render_scale);
        match self.upscaler.as_mut() {
            Some(up) if render_size != size => {
                let small = up.view(&g.ctx.device, render_size);
                demo.record(&mut encoder, small, g.config.format, render_size)?;
                up.record(&mut encoder, &view);
            }
            _ => demo.record(&mut encoder, &view, g.config.format, size)?,
        }
        // The screenshot is the scene: copied before the HUD is drawn.
        let shot = std::mem::take(&mut self.shot_pending);
        let readback = (shot && g.config.usage.contains(wgpu::TextureUsages::COPY_SRC))
            .then(|| Readback::record(&g.ctx, &mut encoder, &frame.texture));
        if let (Some(hud), Some(input)) = (self.hud.as_mut(), self.egui_input.as_mut()) {
            hud.push_frame_ms((measured * 1e3) as f32);
            let host = HostStats {
                adapter: self.adapter.clone(),
                window: size,
                render_scale: self.render_scale,
                shader_error: self.shader_error.clone(),
            };
            if !paint_hud(hud, input, &host, g, demo, &mut encoder, &view) {
                el.exit();
                return Ok(());
            }
        }
        g.ctx.queue.submit([encoder.finish()]);
        if shot {
            self.shots += 1;
            save_screenshot(
                &self.options.screenshots,
                self.shots,
                g,
                demo,
                size,
                readback,
            );
        }
        g.window.pre_present_notify();
        g.ctx.queue.present(frame);
        if now.duration_since(self.title_at).as_secs_f64() >= 0.5 {
            self.title_at = now;
            set_title(g, self.hud.as_ref(), measured, demo, size);
        }
        g.window.request_redraw();
        Ok(())
    }
}

/// Runs and paints the HUD over the frame in `view` (after the scene);
/// false when the window is gone under it (winit panics reading the size
/// of a window destroyed under it, an X client killing it: that ends the
/// demo, cleanly).
fn paint_hud(
    hud: &mut Hud,
    input: &mut egui_winit::State,
    host: &HostStats,
    g: &Gpu,
    demo: &mut Demo,
    encoder: &mut wgpu::CommandEncoder,
    view: &wgpu::TextureView,
) -> bool {
    let size = (g.config.width, g.config.height);
    let window = &g.window;
    let Ok(raw) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        input.take_egui_input(window)
    })) else {
        eprintln!("the window is gone: exiting");
        return false;
    };
    let mut out = hud.run(raw, demo, host);
    input.handle_platform_output(&g.window, std::mem::take(&mut out.platform_output));
    hud.paint(&g.ctx, encoder, view, size, out);
    true
}

/// Saves screenshot number `n` into `dir`: the presented frame copied by
/// `readback`, or (a surface that cannot be copied) the scene rendered
/// offscreen; the outcome is printed.
fn save_screenshot(
    dir: &Path,
    n: u32,
    g: &Gpu,
    demo: &mut Demo,
    size: (u32, u32),
    readback: Option<Readback>,
) {
    let path = dir.join(format!("screenshot-{n:03}.png"));
    let source = if readback.is_some() {
        "the presented frame"
    } else {
        "rendered offscreen: the surface cannot be copied"
    };
    let saved = std::fs::create_dir_all(dir)
        .map_err(anyhow::Error::from)
        .and_then(|()| match readback {
            Some(r) => r.save(&g.ctx, g.config.format, &path),
            None => crate::headless::capture(&g.ctx, demo, size, &path),
        });
    match saved {
        Ok(()) => println!("screenshot: {} ({source})", path.display()),
        Err(e) => eprintln!("screenshot failed: {e:#}"),
    }
}

/// The window title: frame time (the HUD's median, else this frame's),
/// shading method and size.
fn set_title(g: &Gpu, hud: Option<&Hud>, measured: f64, demo: &Demo, size: (u32, u32)) {
    let ms = hud.map_or(measured as f32 * 1e3, |h| h.median_ms());
    g.window.set_title(&format!(
        "phong: {ms:.1} ms | {:?} | {}x{}",
        demo.method(),
        size.0,
        size.1
    ));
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
            Ok((g, mut demo)) => {
                if self.options.script.is_some() {
                    demo.finish_bake();
                }
                let size = g.window.inner_size();
                self.adapter = g.ctx.describe();
                eprintln!("window on {}", self.adapter);
                eprintln!("controls: {}", crate::controls::controls_line());
                let hud = Hud::new(&g.ctx, g.config.format);
                let input = egui_winit::State::new(
                    hud.context().clone(),
                    egui::ViewportId::ROOT,
                    &g.window,
                    Some(g.window.scale_factor() as f32),
                    None,
                    Some(g.ctx.device.limits().max_texture_dimension_2d as usize),
                );
                self.hud = Some(hud);
                self.egui_input = Some(input);
                self.upscaler = Some(crate::upscale::Upscaler::new(
                    &g.ctx.device,
                    g.config.format,
                ));
                self.render_scale = self.options.render_scale.clamp(0.25, 1.0);
                self.gpu = Some(g);
                self.demo = Some(demo);
                if let Err(e) = self.fit(size) {
                    return self.fail(el, e);
                }
                self.grab(true);
            }
            Err(e) => self.fail(el, e),
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        // With the cursor free, egui sees input first (the panel's sliders);
        // what it consumes does not reach the demo.
        if let (Some(g), Some(input)) = (self.gpu.as_ref(), self.egui_input.as_mut()) {
            let response = input.on_window_event(&g.window, &event);
            let pointer_or_key = matches!(
                event,
                WindowEvent::MouseInput { .. }
                    | WindowEvent::KeyboardInput { .. }
                    | WindowEvent::MouseWheel { .. }
            );
            if response.consumed && !self.grabbed && pointer_or_key {
                return;
            }
        }
        match event {
            WindowEvent::CloseRequested | WindowEvent::Destroyed => el.exit(),
            WindowEvent::Resized(size) => {
                if let Err(e) = self.fit(size) {
                    self.fail(el, e);
                }
            }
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
                if let Err(e) = self.redraw(el) {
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

/// The movement a key holds.
fn movement(code: KeyCode) -> Option<Move> {
    Some(match code {
        KeyCode::KeyW => Move::Forward,
        KeyCode::KeyS => Move::Back,
        KeyCode::KeyA => Move::Left,
        KeyCode::KeyD => Move::Right,
        KeyCode::ShiftLeft | KeyCode::ShiftRight => Move::Run,
        _ => return None,
    })
}

/// The action a key press triggers.
fn action(code: KeyCode) -> Option<Action> {
    Some(match code {
        KeyCode::KeyM => Action::CycleMethod,
        KeyCode::KeyB => Action::ToggleBaked,
        KeyCode::KeyF => Action::ToggleFlashlight,
        KeyCode::KeyC => Action::ToggleRearView,
        KeyCode::KeyL => Action::ToggleBank,
        KeyCode::KeyV => Action::CycleDebugView,
        KeyCode::KeyH => Action::ToggleHud,
        KeyCode::KeyK => Action::ToggleKeys,
        KeyCode::KeyR => Action::Rebake,
        KeyCode::F12 => Action::Screenshot,
        KeyCode::KeyQ => Action::Quit,
        _ => return None,
    })
}

/// A copy of the surface's frame on its way to a PNG.
struct Readback {
    buffer: wgpu::Buffer,
    size: (u32, u32),
    row: u32,
}

impl Readback {
    /// Copies `texture` (4 bytes per texel) into a mappable buffer.
    fn record(
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        texture: &wgpu::Texture,
    ) -> Self {
        let size = (texture.width(), texture.height());
        let row = (size.0 * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("screenshot"),
            size: row as u64 * size.1 as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        encoder.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(size.1),
                },
            },
            wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            },
        );
        Self { buffer, size, row }
    }

    /// Waits for the copy and writes the PNG (BGRA surfaces swizzled).
    fn save(self, ctx: &GpuContext, format: wgpu::TextureFormat, path: &Path) -> Result<()> {
        let slice = self.buffer.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| anyhow!("waiting for the screenshot copy: {e}"))?;
        let bgra = matches!(
            format,
            wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
        );
        let data = slice
            .get_mapped_range()
            .map_err(|e| anyhow!("reading the screenshot copy: {e}"))?;
        let mut rgba = Vec::with_capacity((self.size.0 * self.size.1 * 4) as usize);
        for y in 0..self.size.1 {
            let start = (y * self.row) as usize;
            for px in data[start..start + (self.size.0 * 4) as usize].chunks_exact(4) {
                if bgra {
                    rgba.extend_from_slice(&[px[2], px[1], px[0], 255]);
                } else {
                    rgba.extend_from_slice(&[px[0], px[1], px[2], 255]);
                }
            }
        }
        drop(data);
        crate::headless::save_png(path, self.size, rgba)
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
        held: Held::default(),
        look: DVec2::ZERO,
        frame: 0,
        shot_pending: false,
        lost_since: None,
        hud: None,
        egui_input: None,
        adapter: String::new(),
        upscaler: None,
        render_scale: 1.0,
        shader_stamp: None,
        shader_checked: Instant::now(),
        shader_error: None,
        grabbed: false,
        last: None,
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
