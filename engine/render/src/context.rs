//! The device and queue a host lends the engine, and the engine's typed GPU
//! errors.
//!
//! Data comes from the host (its `Device`, `Queue` and adapter info) or from
//! [`GpuContext::headless`] for the command line and tests; every manager of
//! the renderer creates its GPU objects through it, inside the error scopes
//! of [`GpuContext::scoped`].

use bevy_ecs::prelude::*;
use thiserror::Error;

use crate::shader::ShaderError;

/// GPU errors, typed.
#[derive(Debug, Error)]
pub enum GpuError {
    /// No adapter: on a machine without a GPU, lavapipe is missing.
    #[error(
        "no GPU adapter found ({0}). On a machine without a GPU install Mesa's software Vulkan \
         driver (lavapipe, Mesa 23.1 or later): `bash scripts/setup.sh`, or on Debian 12 with \
         bookworm-backports configured \
         `apt-get install -t bookworm-backports mesa-vulkan-drivers libvulkan1`"
    )]
    NoAdapter(String),
    /// The device could not be created.
    #[error("cannot create a wgpu device: {0}")]
    Device(String),
    /// A validation or out-of-memory error caught by an error scope.
    #[error("wgpu error during {during}: {message}")]
    Wgpu {
        /// What the engine was doing.
        during: &'static str,
        /// wgpu's message.
        message: String,
    },
    /// A shader permutation did not compose.
    #[error(transparent)]
    Shader(#[from] ShaderError),
    /// The target does not have the size the view was set up for.
    #[error("target is {got:?} but RenderSettings say {want:?}")]
    TargetSize {
        /// Target size.
        got: (u32, u32),
        /// Configured size.
        want: (u32, u32),
    },
    /// [`crate::Renderer::record_view`] named a camera that is not a
    /// prepared view this frame.
    #[error(
        "camera {0} is not a view this frame: the main view is the first active camera \
         without an ExtraView, an extra view is an active camera with one"
    )]
    UnknownView(bevy_ecs::entity::Entity),
    /// A viewport that does not fit its target.
    #[error(
        "viewport {viewport:?} (x, y, width, height) is empty or does not fit a {target:?} target"
    )]
    Viewport {
        /// The viewport: x, y, width, height.
        viewport: [u32; 4],
        /// The target's size.
        target: (u32, u32),
    },
    /// Reading a frame back failed.
    #[error("read-back failed: {0}")]
    Readback(String),
}

/// The device and queue a host lends the engine (a resource). Cloning is
/// cheap: wgpu handles are reference counted.
#[derive(Resource, Clone, Debug)]
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter's name, driver and type, for reports.
    pub adapter_info: wgpu::AdapterInfo,
}

impl GpuContext {
    /// Wraps a host's device and queue.
    pub fn new(device: wgpu::Device, queue: wgpu::Queue, adapter_info: wgpu::AdapterInfo) -> Self {
        Self {
            device,
            queue,
            adapter_info,
        }
    }

    /// Creates a device with no window (for the command line and tests).
    /// Limits are the adapter's own, so the light UBO gets the full uniform
    /// binding size; timestamp queries are enabled where the adapter has
    /// them.
    pub fn headless() -> Result<Self, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY),
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let adapter_info = adapter.get_info();
        // Timestamp queries where the adapter has them: benchmarks read the
        // forward pass's GPU time (`Renderer::set_gpu_timing`).
        let timestamps = adapter.features() & wgpu::Features::TIMESTAMP_QUERY;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("phong_engine"),
            required_features: timestamps,
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        Ok(Self {
            device,
            queue,
            adapter_info,
        })
    }

    /// The known problem of this adapter's driver, if any
    /// ([`crate::driver::known_issue`]).
    pub fn driver_issue(&self) -> Option<crate::driver::DriverIssue> {
        crate::driver::known_issue(&self.adapter_info)
    }

    /// "name (driver, type)" for reports.
    pub fn describe(&self) -> String {
        let i = &self.adapter_info;
        format!(
            "{} ({} {}, {:?}, {:?})",
            i.name, i.driver, i.driver_info, i.device_type, i.backend
        )
    }

    /// Runs `f` inside validation and out-of-memory error scopes and returns
    /// the first error as a typed error.
    pub fn scoped<T>(&self, during: &'static str, f: impl FnOnce() -> T) -> Result<T, GpuError> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let value = f();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
        match v.or(o) {
            Some(e) => Err(GpuError::Wgpu {
                during,
                message: e.to_string(),
            }),
            None => Ok(value),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_adapter_names_the_package_to_install() {
        let e = GpuError::NoAdapter("no suitable adapter".into()).to_string();
        for needle in [
            "bash scripts/setup.sh",
            "apt-get install -t bookworm-backports mesa-vulkan-drivers libvulkan1",
        ] {
            assert!(e.contains(needle), "{needle} missing from: {e}");
        }
    }
}
