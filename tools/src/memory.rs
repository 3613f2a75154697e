//! The process's resident memory, for hosts that watch their own cost (the
//! command line's `render --frames`, the soak tests and `phong-bench soak`).
//!
//! Read from the kernel (`/proc/self/status`: `VmRSS` and `VmHWM`) at each
//! call; nothing is cached. Resident memory counts everything the process
//! touches, the driver's allocations included: on a software driver such as
//! lavapipe, that is where GPU memory lives too.

/// Resident memory of this process, bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ResidentMemory {
    /// Resident now (`VmRSS`).
    pub current: u64,
    /// The most ever resident (`VmHWM`, the high-water mark).
    pub peak: u64,
}

/// This process's resident memory, or `None` where the kernel does not
/// report it (not Linux).
pub fn resident() -> Option<ResidentMemory> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    parse_status(&status)
}

/// `VmRSS` and `VmHWM` from the text of a `/proc/PID/status` file.
pub fn parse_status(status: &str) -> Option<ResidentMemory> {
    let field = |name: &str| -> Option<u64> {
        let line = status.lines().find(|l| l.starts_with(name))?;
        let mut words = line[name.len()..].split_whitespace();
        let value: u64 = words.next()?.parse().ok()?;
        match words.next() {
            Some("kB") => Some(value * 1024),
            _ => None,
        }
    };
    Some(ResidentMemory {
        current: field("VmRSS:")?,
        peak: field("VmHWM:")?,
    })
}

/// Bytes as MiB, for reports.
pub fn mib(bytes: u64) -> f64 {
    bytes as f64 / (1u64 << 20) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_fields_parse_in_bytes() {
        let text = "Name:\tphong\nVmPeak:\t  900 kB\nVmHWM:\t  2048 kB\nVmRSS:\t  1024 kB\n";
        assert_eq!(
            parse_status(text),
            Some(ResidentMemory {
                current: 1 << 20,
                peak: 2 << 20
            })
        );
        assert_eq!(parse_status("VmRSS:\t1 kB\n"), None, "no VmHWM");
        assert_eq!(parse_status("VmRSS:\tx kB\nVmHWM:\t1 kB\n"), None);
    }

    #[test]
    fn this_process_reports_its_memory_on_linux() {
        // Unit tests run in parallel threads, so other tests' allocations
        // make any before/after delta unreliable here; the soak tests
        // (tests/tests/soak.rs, serialised) measure deltas.
        let m = resident();
        #[cfg(target_os = "linux")]
        {
            let m = m.expect("Linux has /proc/self/status");
            assert!(m.current > 0 && m.peak >= m.current, "{m:?}");
        }
        #[cfg(not(target_os = "linux"))]
        assert_eq!(m, None);
    }
}
