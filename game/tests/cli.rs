//! The command line as a user runs it: `render` on the GPU and with
//! `--reference`, then `compare` on the two PNGs, and clear errors for bad
//! input.

use std::path::PathBuf;
use std::process::Command;

fn phong() -> Command {
    Command::new(env!("CARGO_BIN_EXE_phong"))
}

fn scene(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../assets/scenes")
        .join(name)
}

fn out_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/test-output/cli");
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn render_gpu_and_reference_then_compare() {
    let dir = out_dir();
    let gpu = dir.join("lights_gpu.png");
    let reference = dir.join("lights_ref.png");
    for (out, extra) in [(&gpu, None), (&reference, Some("--reference"))] {
        let mut c = phong();
        c.arg("render")
            .arg(scene("lights.ron"))
            .arg("--out")
            .arg(out)
            .args(["--width", "160", "--height", "120"]);
        if let Some(e) = extra {
            c.arg(e);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let img = image::open(out).unwrap();
        assert_eq!((img.width(), img.height()), (160, 120));
    }
    let o = phong()
        .arg("compare")
        .arg(&reference)
        .arg(&gpu)
        .output()
        .unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for key in ["mean abs error", "max abs error", "PSNR", "FLIP mean"] {
        assert!(text.contains(key), "compare output lacks {key}: {text}");
    }
    let flip: f64 = text
        .lines()
        .find(|l| l.starts_with("FLIP mean"))
        .and_then(|l| l.split(':').nth(1))
        .and_then(|v| v.trim().parse().ok())
        .unwrap();
    assert!(flip < 0.05, "GPU and reference renders differ: FLIP {flip}");
}

#[test]
fn a_bad_scene_is_a_clear_error_not_a_panic() {
    let dir = out_dir();
    let bad = dir.join("bad.ron");
    std::fs::write(
        &bad,
        "Scene(lights: [(name: \"lamp\", kind: Point, attenuation: (kc: -1.0))])",
    )
    .unwrap();
    let o = phong()
        .arg("render")
        .arg(&bad)
        .arg("--out")
        .arg(dir.join("never.png"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.ron") && err.contains("lamp") && err.contains("kc"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(!dir.join("never.png").exists());
}
