//! The process's resident memory, for hosts that watch their own cost (the
//! command line's `render --frames`, the soak tests and `phong-bench soak`).
//!
//! Read from the kernel (`/proc/self/status`: `VmRSS` and `VmHWM`) at each
//! call; nothing is cached. Resident memory counts everything the process
//! touches, the driver's allocations included: on a software driver such as
//! lavapipe, that is where GPU memory lives too. [`CountingAllocator`]
//! tells a binary's own Rust allocations apart from the rest.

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

/// A global allocator that counts the bytes a Rust program holds (its
/// own allocations: the ECS, the engine's CPU-side data; not the driver's,
/// which allocate through C's `malloc`), now and at most, on top of the
/// system allocator. A binary installs it with
/// `#[global_allocator] static A: CountingAllocator = CountingAllocator;`
/// and reads [`rust_heap`]; the cost is two relaxed atomic operations per
/// allocation.
pub struct CountingAllocator;

static HELD: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
static MOST: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

fn held_grew(by: usize) {
    use std::sync::atomic::Ordering::Relaxed;
    let now = HELD.fetch_add(by, Relaxed) + by;
    MOST.fetch_max(now, Relaxed);
}

fn held_shrank(by: usize) {
    HELD.fetch_sub(by, std::sync::atomic::Ordering::Relaxed);
}

// SAFETY: every call is forwarded to the system allocator unchanged; the
// counters only observe sizes.
unsafe impl std::alloc::GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { std::alloc::System.alloc(layout) };
        if !p.is_null() {
            held_grew(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: std::alloc::Layout) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { std::alloc::System.alloc_zeroed(layout) };
        if !p.is_null() {
            held_grew(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: the caller's contract, passed on.
        unsafe { std::alloc::System.dealloc(ptr, layout) };
        held_shrank(layout.size());
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller's contract, passed on.
        let p = unsafe { std::alloc::System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            if new_size >= layout.size() {
                held_grew(new_size - layout.size());
            } else {
                held_shrank(layout.size() - new_size);
            }
        }
        p
    }
}

/// Bytes the program's Rust code holds now and at most so far, when the
/// binary installed [`CountingAllocator`] (zeros otherwise).
pub fn rust_heap() -> ResidentMemory {
    use std::sync::atomic::Ordering::Relaxed;
    ResidentMemory {
        current: HELD.load(Relaxed) as u64,
        peak: MOST.load(Relaxed) as u64,
    }
}

/// Bytes as MiB, for reports.
pub fn mib(bytes: u64) -> f64 {
    bytes as f64 / (1u64 << 20) as f64
}

#[cfg(test)]
#[global_allocator]
static COUNTED: CountingAllocator = CountingAllocator;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_counting_allocator_follows_allocations_and_their_peak() {
        // 64 MiB against whatever the other tests of this binary hold at
        // the same time (a few KiB).
        const SIZE: usize = 64 << 20;
        let before = rust_heap();
        let mut block = vec![0u8; SIZE];
        block[SIZE - 1] = 1;
        let held = rust_heap();
        let grew = held.current as i64 - before.current as i64;
        assert!(
            (SIZE as i64 - (1 << 20)..SIZE as i64 + (1 << 20)).contains(&grew),
            "{grew}"
        );
        assert!(held.peak >= held.current);
        block.resize(SIZE * 2, 0);
        assert!(rust_heap().current >= held.current + SIZE as u64 - (1 << 20));
        drop(block);
        let after = rust_heap();
        assert!(after.current < held.current, "{after:?} after freeing");
        assert!(after.peak >= before.current + 2 * SIZE as u64 - (1 << 20));
    }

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
