//! The rear-view camera: a second view of the level, from where the player
//! stands looking back, drawn into a strip at the top of the frame.
//!
//! Data comes from the player's camera and the frame's size; it goes into
//! an `ExtraView` entity (placed each frame by `place`) and the strip's
//! [`Viewport`] that `Demo::record` and the upscaler use.

use phong_engine::components::{Camera, ExtraView, RenderSettings, Transform};
use phong_engine::gpu::Viewport;

use super::Demo;

/// Where the rear-view camera draws in a target of `size`: a strip 3/10 of
/// its width, 3.5 times as wide as high, centred at the top.
pub fn rear_viewport(size: (u32, u32)) -> Viewport {
    let width = (size.0 * 3 / 10).clamp(1, size.0.max(1));
    let height = ((width as f64 / 3.5) as u32).clamp(1, size.1.max(1));
    Viewport {
        x: (size.0 - width) / 2,
        y: (size.1 / 40).min(size.1 - height),
        width,
        height,
    }
}

impl Demo {
    /// Whether the rear-view camera is on.
    pub fn rear_view(&self) -> bool {
        self.rear.is_some()
    }

    /// Where the rear view is drawn in a window of `window` pixels when the
    /// frame is rendered at `render` pixels and scaled up to it (its strip
    /// in the rendered frame, scaled), or `None` while it is off.
    pub fn rear_strip(&self, render: (u32, u32), window: (u32, u32)) -> Option<Viewport> {
        self.rear?;
        let v = rear_viewport(render);
        let sx = window.0 as f64 / render.0.max(1) as f64;
        let sy = window.1 as f64 / render.1.max(1) as f64;
        let x = (v.x as f64 * sx).round() as u32;
        let y = (v.y as f64 * sy).round() as u32;
        Some(Viewport {
            x,
            y,
            width: ((v.x + v.width) as f64 * sx).round() as u32 - x,
            height: ((v.y + v.height) as f64 * sy).round() as u32 - y,
        })
    }

    /// Switches the rear-view camera: a second view of the level, from
    /// where the player stands looking back, in a strip at the top of the
    /// frame (an extra view of the engine, recorded into a viewport of the
    /// same target after the main view).
    pub fn set_rear_view(&mut self, on: bool) {
        match (on, self.rear) {
            (true, None) => {
                let camera = *self
                    .world
                    .get::<Camera>(self.camera)
                    .expect("the player's camera");
                let size = {
                    let s = self.world.resource::<RenderSettings>();
                    rear_viewport((s.width, s.height))
                };
                let rear = self
                    .world
                    .spawn((
                        camera,
                        Transform::default(),
                        ExtraView {
                            width: size.width,
                            height: size.height,
                        },
                    ))
                    .id();
                self.rear = Some(rear);
                self.place();
            }
            (false, Some(rear)) => {
                self.world.despawn(rear);
                self.rear = None;
            }
            _ => {}
        }
    }
}
