//! Known driver problems, recognised from the adapter's [`wgpu::AdapterInfo`]
//! (which the host hands over inside its [`GpuContext`](crate::GpuContext)).
//!
//! The renderer checks the adapter once when it is created
//! ([`Renderer::new`](crate::Renderer::new)) and logs one warning per
//! process naming the cause and the fix; hosts and tools can ask
//! [`known_issue`] themselves to show it (the command line prints it with
//! the adapter).
//!
//! The one problem known today: lavapipe (Mesa's software Vulkan driver,
//! adapter name `llvmpipe`) before Mesa 23.1 "inlines" uniform-buffer values
//! that a shader branches or loops on: at every draw after a pipeline or
//! descriptor-set bind it clones the shader, substitutes the current values,
//! compiles the copy with LLVM and binds it, and never frees it. Our forward
//! shader loops on the light counts in its light uniform buffer, so every
//! draw costs a compile (milliseconds) and about 0.85 MB that is never given
//! back. Mesa 23.1 keeps the inlined variants in a per-shader cache (the
//! first release with `lvp_shader::inlines`), so memory stays flat. Debian 12
//! ships Mesa 22.3.6; its bookworm-backports suite ships 25.0.7.

/// Lavapipe releases from this (major, minor) on cache their inlined
/// uniform variants instead of compiling and leaking one per draw.
pub const LAVAPIPE_INLINE_FIX: (u32, u32) = (23, 1);

/// A problem of the adapter's driver that a user should fix.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DriverIssue {
    /// The driver as reported, e.g. "llvmpipe, Mesa 22.3.6".
    pub driver: String,
    /// What goes wrong and why.
    pub cause: String,
    /// What to do about it.
    pub fix: String,
}

impl std::fmt::Display for DriverIssue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {} Fix: {}", self.driver, self.cause, self.fix)
    }
}

/// The Mesa version in a driver-info string such as
/// "Mesa 22.3.6 (LLVM 15.0.6)" or "Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)":
/// (major, minor, patch), patch 0 when absent.
pub fn mesa_version(driver_info: &str) -> Option<(u32, u32, u32)> {
    let rest = &driver_info[driver_info.find("Mesa ")? + "Mesa ".len()..];
    let version: String = rest
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.')
        .collect();
    let mut parts = version.split('.').map(|p| p.parse::<u32>());
    let major = parts.next()?.ok()?;
    let minor = parts.next()?.ok()?;
    let patch = match parts.next() {
        Some(p) => p.ok()?,
        None => 0,
    };
    Some((major, minor, patch))
}

/// Whether the adapter is Mesa's lavapipe (it reports itself as llvmpipe,
/// device type Cpu).
pub fn is_lavapipe(info: &wgpu::AdapterInfo) -> bool {
    info.driver.eq_ignore_ascii_case("llvmpipe") || info.name.starts_with("llvmpipe")
}

/// The known problem of this adapter's driver, if it has one.
pub fn known_issue(info: &wgpu::AdapterInfo) -> Option<DriverIssue> {
    if !is_lavapipe(info) {
        return None;
    }
    let (major, minor, patch) = mesa_version(&info.driver_info)?;
    if (major, minor) >= LAVAPIPE_INLINE_FIX {
        return None;
    }
    let (fix_major, fix_minor) = LAVAPIPE_INLINE_FIX;
    Some(DriverIssue {
        driver: format!("llvmpipe, Mesa {major}.{minor}.{patch}"),
        cause: format!(
            "lavapipe before Mesa {fix_major}.{fix_minor} compiles a new copy of a shader at \
             every draw whose shader branches on uniform-buffer values (uniform inlining) and \
             never frees it: about 0.85 MB and a few milliseconds per draw, so memory grows \
             every frame and frame times are inflated."
        ),
        fix: format!(
            "install lavapipe from Mesa {fix_major}.{fix_minor} or later; on Debian 12: \
             `bash scripts/setup.sh` (its scripts/install-lavapipe.sh adds bookworm-backports \
             to the machine's Debian source, then runs \
             `apt-get install -t bookworm-backports mesa-vulkan-drivers libvulkan1`)."
        ),
    })
}

/// Whether shaders for this adapter need `UNIFORM_INLINING_GUARD`: lavapipe
/// before [`LAVAPIPE_INLINE_FIX`]. Every other driver compiles the plain
/// shaders, so the guard costs them nothing.
pub fn needs_inlining_guard(info: &wgpu::AdapterInfo) -> bool {
    known_issue(info).is_some()
}

/// Logs [`known_issue`] as a warning, once per process (the first adapter
/// with a problem is reported; later renderers stay quiet).
pub fn warn_once(info: &wgpu::AdapterInfo) {
    static WARNED: std::sync::Once = std::sync::Once::new();
    if let Some(issue) = known_issue(info) {
        WARNED.call_once(|| log::warn!("{issue}"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(
        name: &str,
        driver: &str,
        driver_info: &str,
        device_type: wgpu::DeviceType,
    ) -> wgpu::AdapterInfo {
        wgpu::AdapterInfo {
            name: name.into(),
            driver: driver.into(),
            driver_info: driver_info.into(),
            ..wgpu::AdapterInfo::new(device_type, wgpu::Backend::Vulkan)
        }
    }

    fn lavapipe(driver_info: &str) -> wgpu::AdapterInfo {
        info(
            "llvmpipe (LLVM 15.0.6, 256 bits)",
            "llvmpipe",
            driver_info,
            wgpu::DeviceType::Cpu,
        )
    }

    #[test]
    fn mesa_versions_parse_from_driver_info() {
        assert_eq!(mesa_version("Mesa 22.3.6 (LLVM 15.0.6)"), Some((22, 3, 6)));
        assert_eq!(
            mesa_version("Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)"),
            Some((25, 0, 7))
        );
        assert_eq!(mesa_version("Mesa 23.1"), Some((23, 1, 0)));
        assert_eq!(
            mesa_version("Mesa 24.2.0-devel (git-abc)"),
            Some((24, 2, 0))
        );
        assert_eq!(mesa_version("535.104.05"), None);
        assert_eq!(mesa_version("Mesa"), None);
        assert_eq!(mesa_version("Mesa x.y"), None);
        assert_eq!(mesa_version(""), None);
    }

    #[test]
    fn debian_12_lavapipe_is_flagged_with_the_fix() {
        let issue = known_issue(&lavapipe("Mesa 22.3.6 (LLVM 15.0.6)")).expect("affected");
        assert_eq!(issue.driver, "llvmpipe, Mesa 22.3.6");
        let text = issue.to_string();
        for needle in [
            "23.1",
            "bookworm-backports",
            "mesa-vulkan-drivers",
            "uniform",
        ] {
            assert!(text.contains(needle), "{needle} missing from: {text}");
        }
        assert!(known_issue(&lavapipe("Mesa 23.0.4 (LLVM 15.0.6)")).is_some());
        assert!(known_issue(&lavapipe("Mesa 21.2.6 (LLVM 12.0.1)")).is_some());
    }

    #[test]
    fn fixed_lavapipe_and_other_drivers_are_not_flagged() {
        assert_eq!(known_issue(&lavapipe("Mesa 23.1.0 (LLVM 15.0.6)")), None);
        assert_eq!(
            known_issue(&lavapipe("Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)")),
            None
        );
        // A hardware Mesa driver of an old release is not lavapipe.
        let radv = info(
            "AMD Radeon RX 6600 (RADV NAVI23)",
            "radv",
            "Mesa 22.3.6",
            wgpu::DeviceType::DiscreteGpu,
        );
        assert_eq!(known_issue(&radv), None);
        let nvidia = info(
            "NVIDIA H100",
            "NVIDIA",
            "535.104.05",
            wgpu::DeviceType::DiscreteGpu,
        );
        assert_eq!(known_issue(&nvidia), None);
        // Lavapipe whose version cannot be read: not flagged (no guess).
        assert_eq!(known_issue(&lavapipe("unknown")), None);
    }
}
