//! Every shipped scene script (`assets/bench/*.ron`) runs through
//! `phong-bench run` for a few frames at 64x64 and writes a report whose
//! numbers are there and sane; a broken script is refused with its file
//! and field named.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn out_dir(name: &str) -> PathBuf {
    let dir = root().join("target/test-output/bench-scripts").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("test output folder");
    dir
}

fn bench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_phong-bench"))
        .current_dir(root())
        .env("RUST_LOG", "error")
        .args(args)
        .output()
        .expect("running phong-bench")
}

/// Runs one shipped script for `frames` frames at `size` into the test
/// output folder `dir` and returns its JSON report.
fn run_script(name: &str, frames: &str, size: &str, dir: &str) -> serde_json::Value {
    let dir = out_dir(dir);
    let script = root().join(format!("assets/bench/{name}.ron"));
    let out = bench(&[
        "run",
        &script.display().to_string(),
        "--frames",
        frames,
        "--size",
        size,
        "--out-dir",
        &dir.display().to_string(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.join(format!("{name}.json"))).expect("report");
    serde_json::from_str(&text).expect("JSON")
}

/// Runs the script file `path`, its report into `dir`.
fn run_file(path: &Path, dir: &Path) -> std::process::Output {
    bench(&[
        "run",
        &path.display().to_string(),
        "--out-dir",
        &dir.display().to_string(),
    ])
}

fn scripts() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("assets/bench"))
        .expect("assets/bench")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_shipped_script_runs_and_reports() {
    let scripts = scripts();
    assert!(!scripts.is_empty(), "no script in assets/bench");
    let dir = out_dir("all");
    let mut args = vec!["run".to_string()];
    args.extend(scripts.iter().map(|p| p.display().to_string()));
    args.extend(["--frames", "3", "--size", "64x64", "--out-dir"].map(String::from));
    args.push(dir.display().to_string());
    let out = bench(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        out.status.success(),
        "phong-bench run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    for script in &scripts {
        let name = script.file_stem().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(dir.join(format!("{name}.json"))).expect("JSON report");
        let report: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
        assert_eq!(report["size"], serde_json::json!([64, 64]), "{name}");
        assert!(
            report["machine"]["adapter"].is_string(),
            "{name}: no adapter"
        );
        let audit = &report["summary"]["audit"];
        assert!(
            audit["pipelines_built"].as_u64().unwrap_or(0) > 0,
            "{name}: audit {audit}"
        );
        let full = audit["object_and_light_bytes_if_rewritten_each_frame"]
            .as_f64()
            .unwrap_or(f64::NAN);
        assert!(full.is_finite() && full > 0.0, "{name}: audit {audit}");
        let frames = report["per_frame"].as_array().expect("per_frame");
        assert_eq!(frames.len(), 3, "{name}");
        // GPU time from timestamp queries where the device has them (on
        // lavapipe it does), else null and said so.
        let timed = report["gpu_time"]
            .as_str()
            .is_some_and(|t| t.starts_with("gpu_ms: timestamp queries"));
        if report["machine"]["adapter"]
            .as_str()
            .is_some_and(|a| a.contains("llvmpipe"))
        {
            assert!(timed, "{name}: {}", report["gpu_time"]);
        }
        for f in frames {
            let gpu = &f["gpu_ms"];
            if timed {
                let ms = gpu.as_f64().unwrap_or(-1.0);
                assert!(ms.is_finite() && ms > 0.0, "{name}: gpu_ms {gpu}");
            } else {
                assert!(gpu.is_null(), "{name}: gpu_ms {gpu}");
            }
        }
        for (k, f) in frames.iter().enumerate() {
            assert_eq!(f["frame"], k, "{name}");
            for key in [
                "transforms_ms",
                "gather_ms",
                "prepare_upload_ms",
                "record_submit_ms",
                "queue_wait_ms",
            ] {
                let v = f[key].as_f64().unwrap_or(-1.0);
                assert!(v.is_finite() && v >= 0.0, "{name} frame {k}: {key} = {v}");
            }
            assert!(
                f["draw_calls"].as_u64().unwrap_or(0) > 0,
                "{name} frame {k}: no draw"
            );
            assert!(
                f["lights"].as_object().is_some_and(|l| !l.is_empty()),
                "{name}: no light"
            );
        }
        // Frame 0 is sampled against the reference where the script asks.
        if let Some(a) = frames[0].get("accuracy") {
            let flip = a["flip_mean"].as_f64().expect("FLIP");
            assert!((0.0..=1.0).contains(&flip), "{name}: FLIP {flip}");
            assert!(
                a["compared_pixels"].as_u64().unwrap_or(0) > 0,
                "{name}: nothing compared"
            );
        }
        let csv = std::fs::read_to_string(dir.join(format!("{name}.csv"))).expect("CSV report");
        assert_eq!(csv.lines().count(), 4, "{name}: header and 3 rows");
    }
    // The charts draw from these reports (one stretch each at 3 frames).
    let charts = dir.join("charts");
    let out = bench(&[
        "chart",
        "--reports",
        &dir.display().to_string(),
        "--out",
        &charts.display().to_string(),
        "--objects",
        &root().join("docs/bench/objects.json").display().to_string(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (stem, size) in [
        ("accuracy-vs-time", (1100, 620)),
        ("lights-vs-time", (1100, 620)),
        ("distance-skip", (1200, 520)),
        ("texel-density", (1200, 440)),
        ("light-layout", (1100, 620)),
        ("uniform-strategies", (1200, 520)),
        ("light-switching", (1200, 520)),
        ("objects", (1200, 520)),
    ] {
        let png = image::open(charts.join(format!("{stem}.png")))
            .expect("a PNG chart")
            .to_rgb8();
        assert_eq!((png.width(), png.height()), size, "{stem}");
        // The caption (the adapter's name makes it long) stays inside the
        // chart: its strip's outer 3 columns are white on both sides.
        for y in 0..28 {
            for x in (0..3).chain(size.0 - 3..size.0) {
                assert_eq!(png.get_pixel(x, y).0, [255; 3], "{stem}: ink at ({x}, {y})");
            }
        }
        let svg = std::fs::read_to_string(charts.join(format!("{stem}.svg"))).expect("SVG");
        assert!(
            svg.starts_with("<svg") && svg.contains("<text"),
            "{stem}.svg has no text"
        );
    }
}

#[test]
fn two_runs_of_a_script_do_the_same_work() {
    let run = |dir: &str| {
        let v = run_script("corridor_walk", "4", "64x64", dir);
        v["per_frame"]
            .as_array()
            .expect("frames")
            .iter()
            .map(|f| {
                (
                    f["upload_bytes"].clone(),
                    f["draw_calls"].clone(),
                    f["objects_drawn"].clone(),
                    f["lights"].clone(),
                    f["accuracy"].clone(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run("determinism_a"), run("determinism_b"));
}

#[test]
fn a_broken_script_is_refused_with_its_file_and_field() {
    let dir = out_dir("broken");
    let cases = [
        ("frames: 0", "`frames`"),
        ("frames: 2, frame_time: -1.0", "`frame_time`"),
        (
            "frames: 2, camera: [(frame: 0, position: [0.0, 1.0], look_at: [0.0, 0.0, 0.0])]",
            "expected [x, y, z]",
        ),
        (
            "frames: 2, events: [(frame: 0, action: Toggle(light: \"no_such_lamp\"))]",
            "no light named `no_such_lamp`",
        ),
        (
            "frames: 2, accuracy: Some((every: 0, scale: 0.5))",
            "`accuracy`",
        ),
        ("frames: 2, colour: 3", "colour"),
        (
            "frames: 2, events: [(frame: 0, action: AddObjects(count: 1, mesh: Cube(size: 1.0), centre: [0.0, 0.5, 0.0], spacing: 1.0, materials: 1, name: Some(\"crate\")))]",
            "an object named `crate` is already there",
        ),
        // A bake asked of a scene with nothing static (the sphere's).
        (
            "scene: \"tessellation\", frames: 2, bake: true",
            "no static geometry to bake",
        ),
    ];
    for (k, (fields, expected)) in cases.iter().enumerate() {
        let path = dir.join(format!("broken_{k}.ron"));
        let (name, fields) = match fields.strip_prefix("scene: \"") {
            Some(rest) => rest.split_once("\", ").expect("scene, fields"),
            None => ("corridor", *fields),
        };
        let scene = root().join(format!("assets/scenes/{name}.ron"));
        std::fs::write(
            &path,
            format!(
                "Script(scene: {:?}, size: (64, 64), {fields})",
                scene.display().to_string()
            ),
        )
        .expect("write script");
        let out = run_file(&path, &dir);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{fields}: accepted");
        assert!(
            err.contains(&path.display().to_string()) && err.contains(expected),
            "{fields}: the error does not name the file and `{expected}`:\n{err}"
        );
        assert!(!err.contains("panicked"), "{fields}: panicked:\n{err}");
    }
}

/// The uniform strategies' idle stretch (the camera held between two equal
/// keys, nothing moving) writes nothing under the default strategy, and
/// the whole block every frame under the other two.
#[test]
fn an_idle_stretch_writes_nothing_and_the_other_strategies_what_they_say() {
    let report = run_script("uniform_strategies", "90", "32x32", "uniforms");
    let frames = report["per_frame"].as_array().expect("frames");
    let block = 160 + 64 * 96;
    for f in frames {
        let (label, k) = (
            f["label"].as_str().unwrap_or(""),
            f["frame"].as_u64().unwrap(),
        );
        // The first frame of a stretch carries its switch; the frame after
        // a sampled one, none (the detour's settle frame ran before it).
        if k % 10 == 0 {
            continue;
        }
        let bytes = f["upload_bytes"].as_u64().unwrap();
        let writes = f["upload_writes"].as_u64().unwrap();
        match label {
            "Changed idle" => assert_eq!((writes, bytes), (0, 0), "frame {k}"),
            "Changed one_light" => assert_eq!((writes, bytes), (1, 96), "frame {k}"),
            "WholeEveryFrame idle" => assert_eq!((writes, bytes), (1, block), "frame {k}"),
            "PerLightEveryFrame idle" => assert_eq!((writes, bytes), (65, block), "frame {k}"),
            _ => {}
        }
    }
}

#[test]
fn the_props_script_alternates_phong_and_the_choice_and_reports_each() {
    // Frames 0-4 Phong forced over the choice, 5-9 the chosen methods,
    // 10-11 Phong again.
    let report = run_script("props", "12", "64x64", "props");
    let by_label = &report["summary"]["by_label"];
    assert_eq!(by_label["phong"]["frames"], 7, "{by_label}");
    assert_eq!(by_label["auto"]["frames"], 5, "{by_label}");
    for label in ["phong", "auto"] {
        let ms = by_label[label]["median_frame_ms"].as_f64().unwrap_or(-1.0);
        assert!(ms.is_finite() && ms > 0.0, "{label}: {ms}");
    }
    for f in report["per_frame"].as_array().expect("per_frame") {
        let k = f["frame"].as_u64().unwrap();
        let forced = &f["auto_shading"]["forced_method"];
        if (5..10).contains(&k) {
            assert_eq!(f["label"], "auto");
            assert!(forced.is_null(), "frame {k}: {forced}");
        } else {
            assert_eq!(f["label"], "phong");
            assert_eq!(forced, "Phong", "frame {k}");
        }
        assert_eq!(
            f["auto_shading"]["objects"].as_array().map(Vec::len),
            Some(21),
            "frame {k}: every object chosen"
        );
    }
}

#[test]
fn lights_a_script_adds_are_baked_where_they_are() {
    // Four baked lights added and baked in the same frame, the floor and
    // the ball made static: out of the fragment loop, and the lightmap
    // (visibility forced to 1) matches the same lights per fragment, which
    // it would not if the bake saw them before they were placed (at the
    // origin, under the floor).
    let dir = out_dir("baked_lights");
    let path = dir.join("baked.ron");
    let scene = root().join("assets/scenes/tessellation.ron");
    std::fs::write(
        &path,
        format!(
            "Script(scene: {:?}, size: (96, 72), frames: 2, events: [\
             (frame: 0, action: Static(\"floor\")), (frame: 0, action: Static(\"ball\")), \
             (frame: 0, action: AddPointLights(count: 4, centre: [0.0, 1.5, 0.0], extent: [2.0, 0.5, 2.0], seed: 3, baked: true)), \
             (frame: 0, action: Rebake(texels_per_metre: 8.0, force_visible: true))], \
             accuracy: Some((every: 1, scale: 1.0)))",
            scene.display().to_string()
        ),
    )
    .expect("write script");
    let out = run_file(&path, &dir);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("baked.json")).expect("report"))
            .expect("JSON");
    let f = &report["per_frame"][0];
    assert_eq!(f["light_block"]["static"], 4, "{}", f["light_block"]);
    assert_eq!(f["light_block"]["live"], 3, "{}", f["light_block"]);
    assert_eq!(f["lights"]["point_static"], 4, "{}", f["lights"]);
    let lm = &f["accuracy"]["lightmap_error"];
    eprintln!("baked lights added by the script: lightmap error {lm}");
    // Codes of 8-bit sRGB: measured mean 0.16, max 5 (8 texels/m); the
    // lights baked before they were placed: mean 29, max 75.
    let mean = lm["mean"].as_f64().expect("lightmap error");
    assert!(
        mean < 1.0 && lm["max"].as_f64().unwrap_or(255.0) <= 8.0,
        "lightmap against the same lights: {lm}"
    );
}
