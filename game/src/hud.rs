//! The demo's HUD and editing panel (egui, painted by egui-wgpu into the
//! host's encoder after the engine's pass, onto the same target).
//!
//! Data comes from the [`Demo`] (light statistics, bake state, the shading
//! method, the entities under the crosshair) and from the host (frame
//! times, adapter, resolution and render scale); edits go back into the
//! World's `Light` and `PhongMaterial` components, written only when a
//! value changed, so the engine's change detection uploads exactly what was
//! edited. Input comes as an `egui::RawInput` (from egui-winit in the
//! window, empty in tests).

use std::collections::VecDeque;

use bevy_ecs::prelude::Entity;
use egui::{Color32, FontData, FontDefinitions, FontFamily};
use phong_engine::components::{Light, LightKind, PhongMaterial, SpotCone};
use phong_engine::gpu::GpuContext;

use crate::demo::{BakeStatus, Demo, LightStats};

/// Frame times kept for the history graph.
const HISTORY: usize = 120;

/// What the host knows of the frame.
#[derive(Clone, Debug, Default)]
pub struct HostStats {
    /// The adapter and backend, in words.
    pub adapter: String,
    /// Window size, pixels.
    pub window: (u32, u32),
    /// Render scale (the engine's frame is this fraction of the window on
    /// each axis, upscaled).
    pub render_scale: f32,
    /// WGSL hot reload: the last error, if the last edit did not compile.
    pub shader_error: Option<String>,
}

/// The HUD: an egui context, its renderer, the frame-time history and the
/// picked entities.
pub struct Hud {
    ctx: egui::Context,
    renderer: egui_wgpu::Renderer,
    history: VecDeque<f32>,
    /// Statistics overlay shown.
    pub visible: bool,
    /// The list of keys shown (K).
    pub keys: bool,
    /// The editing panel for these entities (light, object), when open.
    pub editing: Option<(Option<Entity>, Option<Entity>)>,
}

/// egui's fonts from `epaint_default_fonts` (egui's own `default_fonts`
/// feature does not resolve from this registry).
fn fonts() -> FontDefinitions {
    let mut f = FontDefinitions::empty();
    for (name, bytes) in [
        ("ubuntu", epaint_default_fonts::UBUNTU_LIGHT),
        ("hack", epaint_default_fonts::HACK_REGULAR),
    ] {
        f.font_data.insert(
            name.into(),
            std::sync::Arc::new(FontData::from_static(bytes)),
        );
    }
    f.families.insert(
        FontFamily::Proportional,
        vec!["ubuntu".into(), "hack".into()],
    );
    f.families
        .insert(FontFamily::Monospace, vec!["hack".into(), "ubuntu".into()]);
    f
}

impl Hud {
    /// A HUD painting onto targets of `format`.
    pub fn new(ctx: &GpuContext, format: wgpu::TextureFormat) -> Self {
        let egui_ctx = egui::Context::default();
        egui_ctx.set_fonts(fonts());
        let renderer = egui_wgpu::Renderer::new(&ctx.device, format, Default::default());
        Self {
            ctx: egui_ctx,
            renderer,
            history: VecDeque::with_capacity(HISTORY),
            visible: true,
            keys: false,
            editing: None,
        }
    }

    /// The egui context (egui-winit's input state is built on it).
    pub fn context(&self) -> &egui::Context {
        &self.ctx
    }

    /// Adds a frame time to the history.
    pub fn push_frame_ms(&mut self, ms: f32) {
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        if ms.is_finite() {
            self.history.push_back(ms);
        }
    }

    /// Median of the history, ms.
    pub fn median_ms(&self) -> f32 {
        let mut v: Vec<f32> = self.history.iter().copied().collect();
        v.sort_by(f32::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    }

    /// Builds this frame's UI from `input`, applies the panel's edits to
    /// the demo's World, and returns what to paint.
    pub fn run(
        &mut self,
        input: egui::RawInput,
        demo: &mut Demo,
        host: &HostStats,
    ) -> egui::FullOutput {
        let ctx = self.ctx.clone();
        let stats = demo.light_stats();
        let median = self.median_ms();
        let history: Vec<f32> = self.history.iter().copied().collect();
        let visible = self.visible;
        let mut keys = self.keys;
        let mut editing = self.editing;
        let rendered = {
            let s = demo
                .world
                .resource::<phong_engine::components::RenderSettings>();
            (s.width, s.height)
        };
        let rear = demo.rear_strip(rendered, host.window);
        let out = ctx.run_pass(input, |ctx| {
            if let Some(v) = rear {
                // A frame round the rear view's strip (the engine draws the
                // view into the rendered frame; the frame is the host's).
                let ppp = ctx.pixels_per_point();
                let rect = egui::Rect::from_min_size(
                    egui::pos2(v.x as f32 / ppp, v.y as f32 / ppp),
                    egui::vec2(v.width as f32 / ppp, v.height as f32 / ppp),
                );
                ctx.layer_painter(egui::LayerId::background()).rect_stroke(
                    rect.expand(1.0),
                    3.0,
                    egui::Stroke::new(2.0, Color32::from_gray(20)),
                    egui::StrokeKind::Outside,
                );
            }
            if visible {
                stats_window(ctx, demo, host, &stats, median, &history);
            }
            if keys {
                egui::Window::new("keys (K)")
                    .open(&mut keys)
                    .default_pos([10.0, 330.0])
                    .resizable(false)
                    .show(ctx, |ui| {
                        egui::Grid::new("keys").striped(true).show(ui, |ui| {
                            for (key, what) in crate::controls::KEYS {
                                ui.label(key);
                                ui.label(what);
                                ui.end_row();
                            }
                        });
                    });
            }
            if let Some((light, object)) = editing {
                let mut open = true;
                egui::Window::new("Under the crosshair")
                    .open(&mut open)
                    .default_pos([host.window.0 as f32 - 330.0, 10.0])
                    .default_width(300.0)
                    .show(ctx, |ui| {
                        egui::ScrollArea::vertical().show(ui, |ui| {
                            edit_panel(ui, demo, light, object);
                        });
                    });
                if !open {
                    editing = None;
                }
            }
        });
        self.editing = editing;
        self.keys = keys;
        out
    }

    /// Paints `output` onto `target` (loaded, not cleared) in `encoder`.
    pub fn paint(
        &mut self,
        gpu: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        size: (u32, u32),
        output: egui::FullOutput,
    ) {
        let ppp = output.pixels_per_point;
        let mut output = output;
        let mut textures = std::mem::take(&mut output.textures_delta);
        let primitives = self.ctx.tessellate(output.shapes, ppp);
        for (id, deltas) in &textures.set {
            for delta in deltas {
                self.renderer
                    .update_texture(&gpu.device, &gpu.queue, *id, delta);
            }
        }
        let screen = egui_wgpu::ScreenDescriptor {
            size_in_pixels: [size.0, size.1],
            pixels_per_point: ppp,
        };
        let extra =
            self.renderer
                .update_buffers(&gpu.device, &gpu.queue, encoder, &primitives, &screen);
        if !extra.is_empty() {
            gpu.queue.submit(extra);
        }
        {
            let pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("hud"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target,
                    resolve_target: None,
                    depth_slice: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Load,
                        store: wgpu::StoreOp::Store,
                    },
                })],
                ..Default::default()
            });
            let mut pass = pass.forget_lifetime();
            self.renderer.render(&mut pass, &primitives, &screen);
        }
        for id in &textures.free {
            self.renderer.free_texture(id);
        }
        textures.clear();
    }
}

fn stats_window(
    ctx: &egui::Context,
    demo: &Demo,
    host: &HostStats,
    stats: &LightStats,
    median: f32,
    history: &[f32],
) {
    egui::Window::new("phong")
        .default_pos([10.0, 10.0])
        .resizable(false)
        .collapsible(true)
        .show(ctx, |ui| {
            ui.label(format!(
                "{median:.1} ms  {:.0} fps",
                1000.0 / median.max(1e-3)
            ));
            frame_graph(ui, history);
            ui.label(format!(
                "lights: {} baked ({} Mixed), {} live, {} culled",
                stats.baked, stats.mixed, stats.live, stats.culled
            ));
            ui.label(shading_line(demo.method(), demo.auto_choice()));
            let bake = match demo.bake_status() {
                BakeStatus::None => "no static geometry".to_string(),
                BakeStatus::Baking { done, total } => format!(
                    "baking {:.0}% (lit live until it lands)",
                    100.0 * done as f64 / total.max(1) as f64
                ),
                BakeStatus::Ready { .. } if !demo.baked_lighting() => "every light live".into(),
                BakeStatus::Ready { from_cache } => {
                    format!("baked{}", if from_cache { " (cache)" } else { "" })
                }
                BakeStatus::Failed => "bake failed: every light live".into(),
            };
            ui.label(format!("lightmaps: {bake}"));
            if demo.bake_stale() {
                ui.colored_label(
                    Color32::from_rgb(255, 170, 60),
                    "bake stale: a baked light or static object changed (R rebakes)",
                );
            }
            ui.label(format!(
                "{}x{} at render scale {:.2} ({}x{})",
                host.window.0,
                host.window.1,
                host.render_scale,
                ((host.window.0 as f32 * host.render_scale).round() as u32).max(1),
                ((host.window.1 as f32 * host.render_scale).round() as u32).max(1),
            ));
            ui.label(format!("debug view: {:?} (V)", demo.debug_view()));
            ui.label(&host.adapter);
            if let Some(e) = &host.shader_error {
                ui.colored_label(
                    Color32::from_rgb(255, 90, 90),
                    format!("shader reload failed (last good pipelines kept):\n{e}"),
                );
            }
        });
}

/// Frame times as a line, 0 to twice the median high.
fn frame_graph(ui: &mut egui::Ui, history: &[f32]) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(220.0, 40.0), egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, Color32::from_black_alpha(120));
    if history.len() < 2 {
        return;
    }
    let mut sorted = history.to_vec();
    sorted.sort_by(f32::total_cmp);
    let top = (sorted[sorted.len() / 2] * 2.0).max(1.0);
    let points: Vec<egui::Pos2> = history
        .iter()
        .enumerate()
        .map(|(i, &ms)| {
            let x = rect.left() + rect.width() * i as f32 / (HISTORY - 1) as f32;
            let y = rect.bottom() - rect.height() * (ms / top).min(1.0);
            egui::pos2(x, y)
        })
        .collect();
    painter.add(egui::Shape::line(
        points,
        egui::Stroke::new(1.5, Color32::from_rgb(120, 220, 120)),
    ));
}

fn rgb(ui: &mut egui::Ui, label: &str, v: &mut glam::Vec3) {
    ui.horizontal(|ui| {
        let mut a = v.to_array();
        ui.label(label);
        for (c, name) in a.iter_mut().zip(["r", "g", "b"]) {
            ui.add(
                egui::DragValue::new(c)
                    .speed(0.005)
                    .range(0.0..=4.0)
                    .prefix(name),
            );
        }
        *v = glam::Vec3::from_array(a);
    });
}

fn number(
    ui: &mut egui::Ui,
    label: &str,
    v: &mut f32,
    range: std::ops::RangeInclusive<f32>,
    speed: f64,
) {
    ui.horizontal(|ui| {
        ui.label(label);
        ui.add(egui::DragValue::new(v).speed(speed).range(range));
    });
}

/// The lecture's light parameters, edited on a copy written back only when
/// changed.
pub fn edit_light(ui: &mut egui::Ui, light: &mut Light) {
    ui.checkbox(&mut light.enabled, "enabled");
    rgb(ui, "ambient", &mut light.ambient);
    rgb(ui, "diffuse", &mut light.diffuse);
    rgb(ui, "specular", &mut light.specular);
    let a = &mut light.attenuation;
    number(ui, "kc", &mut a.constant, 0.0..=10.0, 0.01);
    number(ui, "kl", &mut a.linear, 0.0..=10.0, 0.005);
    number(ui, "kq", &mut a.quadratic, 0.0..=10.0, 0.005);
    if let LightKind::Spot { cone, .. } = &mut light.kind {
        match cone {
            SpotCone::Exponent { cutoff, exponent } => {
                let mut deg = cutoff.to_degrees();
                number(ui, "cutoff (deg)", &mut deg, 0.0..=90.0, 0.2);
                *cutoff = deg.to_radians();
                number(ui, "exponent", exponent, 0.0..=256.0, 0.1);
            }
            SpotCone::Smooth { inner, outer } => {
                let (mut i, mut o) = (inner.to_degrees(), outer.to_degrees());
                number(ui, "inner (deg)", &mut i, 0.0..=89.0, 0.2);
                number(ui, "outer (deg)", &mut o, 0.1..=90.0, 0.2);
                *outer = o.to_radians();
                *inner = i.min(o - 0.05).max(0.0).to_radians();
            }
        }
    }
    if let Some(r) = &mut light.range {
        number(ui, "range (m)", &mut r.radius, 0.01..=1000.0, 0.05);
    }
}

/// The lecture's material parameters.
pub fn edit_material(ui: &mut egui::Ui, m: &mut PhongMaterial) {
    rgb(ui, "ambient", &mut m.ambient);
    rgb(ui, "diffuse", &mut m.diffuse);
    rgb(ui, "specular", &mut m.specular);
    number(ui, "shininess", &mut m.shininess, 0.0..=512.0, 0.5);
    rgb(ui, "emission", &mut m.emission);
}

fn edit_panel(ui: &mut egui::Ui, demo: &mut Demo, light: Option<Entity>, object: Option<Entity>) {
    let world = &mut demo.world;
    ui.heading("Light");
    match light.and_then(|e| world.get::<Light>(e).cloned().map(|l| (e, l))) {
        Some((e, before)) => {
            let name = world
                .get::<bevy_ecs::name::Name>(e)
                .map_or_else(|| format!("{e:?}"), |n| n.to_string());
            ui.label(format!("{name} ({:?})", before.mobility));
            let mut l = before.clone();
            edit_light(ui, &mut l);
            if l != before {
                *world.get_mut::<Light>(e).expect("checked") = l;
            }
        }
        None => {
            ui.label("none near the crosshair");
        }
    }
    ui.separator();
    ui.heading("Material");
    edit_object_material(ui, world, object);
    ui.separator();
    ui.heading("Scene");
    edit_scene(ui, world);
}

/// The scene-wide values: ambient, exposure and each light layer's weight,
/// each written back only when changed (a layer's weight change redraws
/// only the lightmap tiles that layer lights).
pub fn edit_scene(ui: &mut egui::Ui, world: &mut bevy_ecs::world::World) {
    use phong_engine::components::SceneSettings;
    use phong_engine::lightmap::LightLayers;
    if let Some(before) = world.get_resource::<SceneSettings>().copied() {
        let mut s = before;
        rgb(ui, "ambient", &mut s.ambient);
        number(ui, "exposure", &mut s.exposure, 0.0..=64.0, 0.01);
        if s != before {
            *world.resource_mut::<SceneSettings>() = s;
        }
    }
    if let Some(before) = world.get_resource::<LightLayers>().cloned() {
        let mut layers = before.clone();
        layer_weight(ui, "base layer", &mut layers.base);
        for (name, w) in &mut layers.groups {
            layer_weight(ui, name, w);
        }
        if layers != before {
            *world.resource_mut::<LightLayers>() = layers;
        }
    }
}

/// A light layer's weight as a number (a flicker shows its pattern; an
/// edit makes it steady).
fn layer_weight(ui: &mut egui::Ui, label: &str, w: &mut phong_engine::lightmap::LayerWeight) {
    use phong_engine::lightmap::LayerWeight;
    let mut v = match w {
        LayerWeight::On => 1.0,
        LayerWeight::Off => 0.0,
        LayerWeight::Dimmed(v) => *v,
        LayerWeight::Flicker { .. } => w.at(0.0),
    };
    let before = v;
    ui.horizontal(|ui| {
        ui.label(label);
        ui.add(egui::DragValue::new(&mut v).speed(0.01).range(0.0..=4.0));
        if let LayerWeight::Flicker { pattern, .. } = w {
            ui.label(format!("flicker \"{pattern}\""));
        }
    });
    if v != before {
        *w = match v {
            0.0 => LayerWeight::Off,
            1.0 => LayerWeight::On,
            v => LayerWeight::Dimmed(v),
        };
    }
}

/// The material of the object under the crosshair.
fn edit_object_material(
    ui: &mut egui::Ui,
    world: &mut bevy_ecs::world::World,
    object: Option<Entity>,
) {
    match object.and_then(|e| world.get::<PhongMaterial>(e).cloned().map(|m| (e, m))) {
        Some((e, before)) => {
            let name = world
                .get::<bevy_ecs::name::Name>(e)
                .map_or_else(|| format!("{e:?}"), |n| n.to_string());
            ui.label(name);
            let mut m = before.clone();
            edit_material(ui, &mut m);
            if m != before {
                *world.get_mut::<PhongMaterial>(e).expect("checked") = m;
            }
        }
        None => {
            ui.label("no surface under the crosshair");
        }
    }
}

/// The HUD's shading line: the mode and, under the automatic choice, the
/// share of the shaded pixels on each method (bounding spheres in the view,
/// what the choice weighs) with the objects on each.
pub fn shading_line(
    mode: crate::demo::ShadingMode,
    choice: Option<phong_engine::auto_shading::ChoiceSummary>,
) -> String {
    match choice {
        Some(c) => format!(
            "shading: automatic: Gouraud {:.0}% of pixels ({} objects), Phong {:.0}% ({})",
            100.0 * c.gouraud_share(),
            c.gouraud_objects,
            100.0 * c.phong_share(),
            c.phong_objects
        ),
        None => format!("shading: {mode:?}"),
    }
}
