//! The toggles a player uses: the shading method ([`ShadingMode`]), the
//! debug view, the flashlight, the lamp bank, and the shaders' hot reload.
//!
//! Data comes from the keys ([`crate::controls`]) and the scene's settings;
//! it goes into the World's `RenderSettings`, `AutoShading`, `Light`,
//! `LightLayers` and the `Renderer`'s settings and pipelines.

use std::path::Path;

use anyhow::Result;
use phong_engine::auto_shading::{AutoShaded, AutoShading, ChoiceSummary};
use phong_engine::components::{Light, RenderSettings, ShadingMethod};
use phong_engine::gpu::Renderer;
use phong_engine::lightmap::{LayerWeight, LightLayers};

use super::{Demo, DemoLevel};

/// What the `M` key cycles through: one method for every object, or the
/// automatic choice per object; also `phong render --shading`'s values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ShadingMode {
    /// Every object flat.
    Flat,
    /// Every object Gouraud.
    Gouraud,
    /// Every object Phong.
    Phong,
    /// Gouraud or Phong per object (`phong_engine::auto_shading`).
    Auto,
}

impl ShadingMode {
    /// The one method of this mode (`None`: the automatic choice).
    pub fn method(self) -> Option<ShadingMethod> {
        match self {
            Self::Flat => Some(ShadingMethod::Flat),
            Self::Gouraud => Some(ShadingMethod::Gouraud),
            Self::Phong => Some(ShadingMethod::Phong),
            Self::Auto => None,
        }
    }
}

impl From<ShadingMethod> for ShadingMode {
    fn from(m: ShadingMethod) -> Self {
        match m {
            ShadingMethod::Flat => Self::Flat,
            ShadingMethod::Gouraud => Self::Gouraud,
            ShadingMethod::Phong => Self::Phong,
        }
    }
}

impl Demo {
    /// The shading every object uses now: the override's method, the
    /// automatic choice while it is on, else the scene's default method.
    pub fn method(&self) -> ShadingMode {
        let s = self.world.resource::<RenderSettings>();
        match s.shading_override {
            Some(m) => m.into(),
            None if self.world.contains_resource::<AutoShading>() => ShadingMode::Auto,
            None => s.shading.into(),
        }
    }

    /// Flat -> Gouraud -> Phong -> automatic -> Flat. The automatic choice
    /// leaves the objects' own methods (a scene's per-object `shading`)
    /// alone, as it does in any host.
    pub fn cycle_method(&mut self) -> ShadingMode {
        let next = match self.method() {
            ShadingMode::Flat => ShadingMode::Gouraud,
            ShadingMode::Gouraud => ShadingMode::Phong,
            ShadingMode::Phong => ShadingMode::Auto,
            ShadingMode::Auto => ShadingMode::Flat,
        };
        match next.method() {
            Some(m) => {
                self.world.remove_resource::<AutoShading>();
                self.world.resource_mut::<RenderSettings>().shading_override = Some(m);
            }
            None => {
                self.world.insert_resource(self.auto_settings);
                self.world.resource_mut::<RenderSettings>().shading_override = None;
            }
        }
        next
    }

    /// The toggles' state in one line, as the window and the headless
    /// replay log it after a key press.
    pub fn toggles(&self) -> String {
        format!(
            "method {:?}, baked lighting {}, flashlight {}, lamp bank {}",
            self.method(),
            self.baked_lighting(),
            self.flashlight(),
            self.bank()
        )
    }

    /// Under the automatic choice, what it chose: objects and the shaded
    /// pixels (bounding spheres in the view) on each method; `None` while
    /// another mode is on.
    pub fn auto_choice(&self) -> Option<ChoiceSummary> {
        if self.method() != ShadingMode::Auto {
            return None;
        }
        // (No entity has been chosen for yet: the component is unknown.)
        let Some(mut q) = self.world.try_query::<&AutoShaded>() else {
            return Some(ChoiceSummary::default());
        };
        Some(ChoiceSummary::of(q.iter(&self.world)))
    }

    /// The debug view in use.
    pub fn debug_view(&self) -> phong_engine::gpu::DebugView {
        self.world.resource::<Renderer>().settings().debug_view
    }

    /// Off -> lightmap only -> normals -> UV charts -> light ranges -> off.
    pub fn cycle_debug_view(&mut self) -> phong_engine::gpu::DebugView {
        use phong_engine::gpu::DebugView;
        let all = DebugView::ALL;
        let i = all
            .iter()
            .position(|v| *v == self.debug_view())
            .unwrap_or(0);
        let next = all[(i + 1) % all.len()];
        self.world
            .resource_mut::<Renderer>()
            .update_settings(|s| s.debug_view = next);
        next
    }

    /// Rebuilds the engine's shaders from the shader files in `dir` (hot
    /// reload: [`phong_engine::gpu::ShaderSources::from_dir`]); on an error the last good pipelines stay and
    /// the error comes back.
    pub fn reload_shaders(&mut self, dir: &Path) -> Result<usize> {
        let sources = phong_engine::gpu::ShaderSources::from_dir(dir)?;
        Ok(self
            .world
            .resource_mut::<Renderer>()
            .reload_shaders(sources)?)
    }

    /// Whether the flashlight is on (false without one).
    pub fn flashlight(&self) -> bool {
        self.flashlight
            .and_then(|f| self.world.get::<Light>(f))
            .is_some_and(|l| l.enabled)
    }

    /// Switches the flashlight.
    pub fn set_flashlight(&mut self, on: bool) {
        if let Some(mut l) = self.flashlight.and_then(|f| self.world.get_mut::<Light>(f)) {
            l.enabled = on;
        }
    }

    /// The level file's walk, bank and patrols.
    pub fn level(&self) -> &DemoLevel {
        &self.level
    }

    /// Whether the lamp bank ([`DemoLevel::bank`]) is on (false without
    /// one).
    pub fn bank(&self) -> bool {
        self.level.bank.as_ref().is_some_and(|b| {
            self.world
                .resource::<LightLayers>()
                .groups
                .get(b)
                .is_none_or(|w| *w != LayerWeight::Off)
        })
    }

    /// Switches the lamp bank (a layer weight: no rebake, no per-fragment
    /// cost); nothing without one.
    pub fn set_bank(&mut self, on: bool) {
        let Some(bank) = self.level.bank.clone() else {
            return;
        };
        let w = if on {
            LayerWeight::On
        } else {
            LayerWeight::Off
        };
        self.world
            .resource_mut::<LightLayers>()
            .groups
            .insert(bank, w);
    }
}
