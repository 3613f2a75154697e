//! The command line as a user runs it: `render` on the GPU and with
//! `--reference`, then `compare` on the two PNGs, clear errors for bad
//! input, and lightmaps: `bake` (cache hits, damaged cache entries, Ctrl-C)
//! and `render` baking on demand.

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

// --- lightmaps -----------------------------------------------------------

/// A fresh directory for one test (removed first), the binary's working
/// directory there so the default cache `.phong-cache/lightmaps` lands in
/// it.
fn fresh_dir(name: &str) -> PathBuf {
    let d = out_dir().join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small static scene: a floor and a box that shadows it, a static baked
/// point light and a dynamic one; `extra` is added to the top level.
fn static_scene(extra: &str) -> String {
    format!(
        "Scene(
            camera: (position: [0, 3, 4], look_at: [0, 0, 0]),
            render: (width: 96, height: 72),
            materials: {{ \"grey\": (diffuse: [0.7, 0.7, 0.7]) }},
            objects: [
                (name: \"floor\", mesh: Plane(size: 4), material: \"grey\", static: true),
                (name: \"box\", mesh: Cube(size: 0.5), material: \"grey\", static: true,
                 transform: (translation: [0, 0.25, 0])),
                (name: \"ball\", mesh: Sphere(radius: 0.3), material: \"grey\",
                 transform: (translation: [1, 0.3, 1])),
            ],
            lights: [
                (name: \"lamp\", kind: Point, position: [0.5, 2, 0.3],
                 attenuation: (kc: 1, kl: 0.1, kq: 0.05),
                 mobility: Static(mode: Baked)),
                (name: \"torch\", kind: Point, position: [-1, 1, 1], diffuse: [0.2, 0.2, 0.3]),
            ],
            {extra}
        )"
    )
}

fn run_in(dir: &std::path::Path, args: &[&str]) -> (bool, String, String) {
    let o = phong().current_dir(dir).args(args).output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn cache_files(dir: &std::path::Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir.join(".phong-cache/lightmaps")) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = entries
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "lightmap"))
        .collect();
    v.sort();
    v
}

#[test]
fn bake_then_cache_hit_then_rebake_after_truncation() {
    let dir = fresh_dir("bake_twice");
    std::fs::write(dir.join("room.ron"), static_scene("")).unwrap();
    let (ok, out, err) = run_in(&dir, &["bake", "room.ron"]);
    assert!(ok, "{out}\n{err}");
    assert!(out.starts_with("baked room.ron"), "{out}");
    for key in [
        "key:",
        "atlases:",
        "texels:",
        "shadow rays:",
        "M shadow rays/s",
        "M texels/s",
        "memory:",
        "base",
        "cache file:",
    ] {
        assert!(out.contains(key), "bake output lacks {key:?}:\n{out}");
    }
    // Not a terminal: progress is a line every 10%, ending at 100%.
    assert!(err.contains("100%"), "{err}");
    let files = cache_files(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let name = files[0].file_name().unwrap().to_str().unwrap().to_string();
    assert!(out.contains(&name), "{out}");

    // The same inputs: loaded, not baked.
    let (ok, out, err) = run_in(&dir, &["bake", "room.ron"]);
    assert!(ok, "{out}\n{err}");
    assert!(out.starts_with("cache hit"), "{out}");
    assert!(!err.contains('%'), "a cache hit bakes nothing: {err}");

    // A damaged entry is discarded and rebaked, not a crash.
    let bytes = std::fs::read(&files[0]).unwrap();
    std::fs::write(&files[0], &bytes[..bytes.len() / 2]).unwrap();
    let (ok, out, err) = run_in(&dir, &["bake", "room.ron"]);
    assert!(ok, "{out}\n{err}");
    assert!(out.starts_with("baked room.ron"), "{out}");
    assert!(!err.contains("panicked"), "{err}");
    // Stored again, whole (only the recorded seconds differ).
    assert_eq!(std::fs::read(&files[0]).unwrap().len(), bytes.len());
    let (ok, out, _) = run_in(&dir, &["bake", "room.ron"]);
    assert!(ok && out.starts_with("cache hit"), "{out}");

    // --force bakes again; another density is another entry.
    let (ok, out, err) = run_in(&dir, &["bake", "room.ron", "--force"]);
    assert!(ok, "{out}\n{err}");
    assert!(
        out.contains("--force: removed") && out.contains("\nbaked room.ron"),
        "{out}"
    );
    let (ok, out, err) = run_in(
        &dir,
        &["bake", "room.ron", "--density", "8", "--cache", "elsewhere"],
    );
    assert!(ok && out.starts_with("baked"), "{out}\n{err}");
    assert!(dir.join("elsewhere").read_dir().unwrap().count() == 1);
    let (ok, _, err) = run_in(&dir, &["bake", "room.ron", "--density", "0"]);
    assert!(!ok && err.contains("density"), "{err}");
}

#[test]
fn bake_with_a_bad_lightmaps_field_names_the_file_and_field() {
    let dir = fresh_dir("bake_bad");
    std::fs::write(
        dir.join("bad_lightmaps.ron"),
        static_scene("lightmaps: (texels_per_metre: 8, gutter_texels: 1),"),
    )
    .unwrap();
    let (ok, out, err) = run_in(&dir, &["bake", "bad_lightmaps.ron"]);
    assert!(!ok, "{out}");
    assert!(
        err.contains("bad_lightmaps.ron")
            && err.contains("lightmaps")
            && err.contains("gutter_texels"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(cache_files(&dir).is_empty());
    // A scene with nothing static has nothing to bake.
    std::fs::write(
        dir.join("dynamic.ron"),
        "Scene(objects: [(name: \"f\", mesh: Plane(size: 1))])",
    )
    .unwrap();
    let (ok, _, err) = run_in(&dir, &["bake", "dynamic.ron"]);
    assert!(
        !ok && err.contains("dynamic.ron") && err.contains("static"),
        "{err}"
    );
}

#[test]
fn render_of_a_static_scene_bakes_on_demand() {
    let dir = fresh_dir("render_static");
    std::fs::write(dir.join("room.ron"), static_scene("")).unwrap();
    let render = |extra: &[&str]| {
        let mut args = vec!["render", "room.ron", "--out", "frame.png"];
        args.extend_from_slice(extra);
        let _ = std::fs::remove_file(dir.join("frame.png"));
        let r = run_in(&dir, &args);
        assert!(r.0, "{}\n{}", r.1, r.2);
        let img = image::open(dir.join("frame.png")).unwrap();
        assert_eq!((img.width(), img.height()), (96, 72));
        r
    };
    let (_, out, _) = render(&[]);
    assert!(out.contains("lightmaps: baked"), "{out}");
    assert_eq!(cache_files(&dir).len(), 1);
    let (_, out, _) = render(&[]);
    assert!(out.contains("lightmaps: cache hit"), "{out}");
    let (_, out, err) = render(&["--no-lightmaps"]);
    assert!(
        !out.contains("lightmaps: baked") && !out.contains("cache hit"),
        "{out}"
    );
    assert!(err.contains("--no-lightmaps"), "{err}");
}

/// Ctrl-C during a bake: exit status 130, the message, and no cache entry.
#[cfg(unix)]
#[test]
fn ctrl_c_cancels_a_bake_and_writes_nothing() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let dir = fresh_dir("bake_cancel");
    // Dense and soft-shadowed, so the bake lasts long enough to interrupt.
    std::fs::write(
        dir.join("slow.ron"),
        static_scene(
            "lightmaps: (texels_per_metre: 200, shadow_samples: 256, light_radius: 0.2, \
             max_atlas_size: 2048),",
        ),
    )
    .unwrap();
    let mut child = phong()
        .current_dir(&dir)
        .args(["bake", "slow.ron"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut seen = String::new();
    loop {
        let mut line = String::new();
        if err.read_line(&mut line).unwrap() == 0 {
            panic!("the bake ended before it could be interrupted: {seen}");
        }
        seen.push_str(&line);
        if line.contains("10%") {
            break;
        }
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{seen}{rest}");
    assert!(rest.contains("bake cancelled: nothing written"), "{rest}");
    assert!(cache_files(&dir).is_empty());
}

#[test]
fn render_frames_reports_the_median_frame_time_and_peak_memory() {
    let out = out_dir().join("frames.png");
    let o = phong()
        .arg("render")
        .arg(scene("lights.ron"))
        .arg("--out")
        .arg(&out)
        .args(["--width", "64", "--height", "48", "--frames", "5"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let number_after = |line: &str, key: &str| -> f64 {
        let rest = &line[line.find(key).unwrap_or_else(|| panic!("{key} in {line}")) + key.len()..];
        rest.split_whitespace()
            .next()
            .and_then(|w| w.parse().ok())
            .unwrap_or_else(|| panic!("a number after {key} in {line}"))
    };
    let frames = stdout
        .lines()
        .find(|l| l.starts_with("frames: 5 at 64x48"))
        .unwrap_or_else(|| panic!("no frames line: {stdout}"));
    assert!(number_after(frames, "median ") > 0.0, "{frames}");
    let memory = stdout
        .lines()
        .find(|l| l.starts_with("memory: peak resident"))
        .unwrap_or_else(|| panic!("no memory line: {stdout}"));
    assert!(number_after(memory, "peak resident ") > 1.0, "{memory}");
    assert!(stdout.contains("uniform-inlining guard: "), "{stdout}");
    assert_eq!(
        image::open(&out).unwrap().width(),
        64,
        "the last frame is written"
    );
    // --frames needs at least one frame and the GPU.
    for bad in [["--frames", "0"], ["--frames", "2"]] {
        let mut c = phong();
        c.arg("render").arg(scene("lights.ron")).args(bad);
        if bad[1] == "2" {
            c.arg("--reference");
        }
        let o = c.output().unwrap();
        assert!(!o.status.success(), "{bad:?} must be refused");
    }
}

#[test]
fn adapter_names_the_driver() {
    let o = phong().arg("adapter").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.starts_with("adapter: "), "{text}");
    assert!(text.contains("driver problem"), "{text}");
}

#[test]
fn an_error_chain_prints_each_cause_once_and_outside_uris_need_the_flag() {
    let dir = fresh_dir("outside_uri");
    let asset = dir.join("asset");
    std::fs::create_dir_all(&asset).unwrap();
    // A triangle whose buffer lies beside its folder, not in it.
    let mut bin = Vec::new();
    for p in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    std::fs::write(dir.join("tri.bin"), &bin).unwrap();
    let gltf = r#"{"asset": {"version": "2.0"},
        "buffers": [{"byteLength": 36, "uri": "../tri.bin"}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [0, 0, 0], "max": [1, 1, 0]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0}"#;
    std::fs::write(asset.join("tri.gltf"), gltf).unwrap();
    let out = dir.join("tri.png");
    let run = |extra: &[&str]| {
        phong()
            .arg("render")
            .arg(asset.join("tri.gltf"))
            .arg("--out")
            .arg(&out)
            .args(["--width", "64", "--height", "48"])
            .args(extra)
            .output()
            .unwrap()
    };
    let o = run(&[]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("../tri.bin") && err.contains("--allow-outside-folder"),
        "{err}"
    );
    // Every line of the report is said once.
    let lines: Vec<&str> = err
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    for (i, l) in lines.iter().enumerate() {
        let dup = lines[..i].iter().any(|p| p.contains(l) || l.contains(p))
            && !l.starts_with("Caused by");
        assert!(!dup, "repeated in the error report: {l}\n{err}");
    }
    let o = run(&["--allow-outside-folder"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn the_demo_without_a_display_says_how_to_run_headless() {
    let o = phong()
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(err.contains("--headless --frames"), "{err}");
}

#[test]
fn the_headless_demo_walks_the_corridor_into_numbered_frames() {
    let dir = fresh_dir("headless");
    let frames = dir.join("frames");
    let o = phong()
        .current_dir(&dir)
        .arg("--headless")
        .args(["--frames", "3", "--width", "96", "--height", "64", "--out"])
        .arg(&frames)
        .arg("--scene")
        .arg(scene("corridor.ron"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let images: Vec<image::RgbaImage> = (0..3)
        .map(|k| {
            image::open(frames.join(format!("frame-{k:04}.png")))
                .unwrap()
                .to_rgba8()
        })
        .collect();
    for (k, img) in images.iter().enumerate() {
        assert_eq!(img.dimensions(), (96, 64));
        let lit = img
            .pixels()
            .filter(|p| p.0[..3].iter().any(|&c| c > 40))
            .count();
        assert!(lit > 96 * 64 / 4, "frame {k}: only {lit} lit pixels");
    }
    // The camera walks: frames along the path differ.
    assert_ne!(images[0], images[1]);
    assert_ne!(images[1], images[2]);
    // The bake is cached beside the run: a second run loads it.
    let o = phong()
        .current_dir(&dir)
        .arg("--headless")
        .args(["--frames", "1", "--width", "32", "--height", "32", "--out"])
        .arg(&frames)
        .arg("--scene")
        .arg(scene("corridor.ron"))
        .output()
        .unwrap();
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("lightmaps: from the cache"));
}

/// Two spheres under a lamp: a dense matte one (smooth: Gouraud's error is
/// small there) and a coarse glossy one (its highlight would be lost).
/// `shading` goes into the render settings.
fn two_spheres(shading: &str) -> String {
    format!(
        "Scene(
            camera: (position: [-0.2, 1.0, 2.6], look_at: [-0.2, 0.7, 0.0],
                     projection: Perspective(fov_y: 55.0, near: 0.1, far: 40.0)),
            render: (width: 320, height: 240, {shading}),
            materials: {{
                \"matte\": (ambient: [1, 1, 1], diffuse: [0.7, 0.7, 0.7], specular: [0.05, 0.05, 0.05], shininess: 8.0),
                \"glossy\": (ambient: [1, 1, 1], diffuse: [0.5, 0.5, 0.5], specular: [0.9, 0.9, 0.9], shininess: 64.0),
            }},
            objects: [
                (name: \"dense\", mesh: Sphere(radius: 0.8, segments: 128, rings: 64), material: \"matte\",
                 transform: (translation: [-1.0, 0.8, 0.0])),
                (name: \"coarse\", mesh: Sphere(radius: 0.6, segments: 8, rings: 4), material: \"glossy\",
                 transform: (translation: [1.2, 0.6, 0.0]), shading: Flat),
            ],
            lights: [(name: \"lamp\", kind: Point, position: [0, 3, 3], diffuse: [0.7, 0.7, 0.7], specular: [0.7, 0.7, 0.7])],
        )"
    )
}

/// The lines `render` prints about the automatic choice.
fn choices(stdout: &str) -> Vec<&str> {
    stdout
        .lines()
        .filter(|l| l.starts_with("shading: automatic") || l.starts_with("  "))
        .collect()
}

#[test]
fn render_with_the_automatic_choice_from_the_flag_or_the_scene_prints_what_it_chose() {
    let dir = fresh_dir("auto_shading");
    // The scene's own choice: a budget and a GPU's vertex cost; the coarse
    // sphere keeps the Flat the file gives it.
    let file = dir.join("auto.ron");
    std::fs::write(
        &file,
        two_spheres("shading: Auto(max_error_codes: 40.0, vertex_cost: 1.0)"),
    )
    .unwrap();
    let (ok, out, err) = run_in(&dir, &["render", "auto.ron", "--out", "auto.png"]);
    assert!(ok, "{err}");
    let lines = choices(&out);
    assert!(
        lines[0].starts_with("shading: automatic (budget 40 codes): 1 objects Gouraud, 0 Phong; 100.0% of their pixels Gouraud"),
        "{out}"
    );
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("  dense: Gouraud (predicted Gouraud error")),
        "{out}"
    );
    assert!(
        !lines.iter().any(|l| l.contains("coarse")),
        "the file's Flat stays: {out}"
    );
    // `--shading auto` on a Phong scene: every object chosen for (the
    // file's Flat overridden), with the default costs of a software
    // rasteriser (4 fragments a vertex: the dense sphere stays on Phong).
    std::fs::write(&file, two_spheres("shading: Phong")).unwrap();
    let (ok, out, err) = run_in(
        &dir,
        &[
            "render",
            "auto.ron",
            "--out",
            "auto.png",
            "--shading",
            "auto",
        ],
    );
    assert!(ok, "{err}");
    let lines = choices(&out);
    assert!(
        lines[0].starts_with("shading: automatic (budget 8 codes): 0 objects Gouraud, 2 Phong; 0.0% of their pixels Gouraud, 100.0% Phong"),
        "{out}"
    );
    assert!(
        lines.iter().any(|l| l.starts_with("  coarse: Phong")),
        "{out}"
    );
    assert!(
        lines.iter().any(|l| l.starts_with("  dense: Phong")),
        "{out}"
    );
    // The reference renders the same choice.
    let (ok, out, err) = run_in(
        &dir,
        &[
            "render",
            "auto.ron",
            "--out",
            "ref.png",
            "--shading",
            "auto",
            "--reference",
        ],
    );
    assert!(ok, "{err}");
    assert!(
        choices(&out)[0].contains("0 objects Gouraud, 2 Phong"),
        "{out}"
    );
    // Without the choice, nothing is printed about it.
    let (ok, out, _) = run_in(&dir, &["render", "auto.ron", "--out", "auto.png"]);
    assert!(ok && choices(&out).is_empty(), "{out}");
}

#[test]
fn the_demo_started_elsewhere_finds_its_level_and_cache_in_the_repository() {
    // No --scene, no --cache, started in an empty folder: the level comes
    // from the repository, and nothing is written beside the user.
    let dir = fresh_dir("elsewhere");
    let o = phong()
        .current_dir(&dir)
        .arg("--headless")
        .args([
            "--frames", "1", "--width", "64", "--height", "48", "--out", "frames",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("frames/frame-0000.png").exists());
    let written: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(written, ["frames"], "only the frames asked for");
    assert_eq!(
        phong_game::demo::demo_scene(),
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../assets/scenes/level.ron")
            .canonicalize()
            .unwrap()
    );
    assert!(phong_game::demo::demo_cache().starts_with(phong_game::repository_root()));
}
