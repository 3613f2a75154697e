//! The README's set-up line as a user meets it: `scripts/install-lavapipe.sh`
//! run on fake apt source files (deb822 and classic, as root and through
//! sudo, twice for idempotence) in dry-run mode, by the shell test beside
//! it (`tests/setup/test-install-lavapipe.sh`), which prints one line per
//! check and `N passed, M failed`.

#[test]
fn the_driver_set_up_handles_both_source_formats_with_and_without_sudo() {
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("setup/test-install-lavapipe.sh");
    let out = std::process::Command::new("bash")
        .arg(&script)
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", script.display()));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{}\n{stdout}\n{stderr}",
        script.display()
    );
    assert!(
        stdout.lines().any(|l| l.ends_with(" passed, 0 failed")),
        "{stdout}"
    );
}
