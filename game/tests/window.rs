//! The real demo in a window, under an Xvfb of the test's own: an input
//! script walks, turns, switches the method and takes a screenshot through
//! the demo's key (a copy of the presented frame), which must equal the
//! headless replay of the same script; a sequence of resizes (down to one
//! pixel and back) survives and renders. Without Xvfb these tests fail with
//! the package to install; they never skip.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn phong() -> Command {
    Command::new(env!("CARGO_BIN_EXE_phong"))
}

/// The demo's own level (its main scene).
fn scene() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes/level.ron")
}

fn fresh_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../target/test-output/window")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// An X server of this test's own, stopped when dropped.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Self {
        let found = Command::new("sh").args(["-c", "command -v Xvfb"]).output();
        assert!(
            found.is_ok_and(|o| o.status.success()),
            "Xvfb is missing: install the `xvfb` package (apt-get install xvfb xdotool x11-apps)"
        );
        // A display number no other server holds: tests of this process
        // take turns from a counter, other processes start elsewhere, and
        // a server that exits at once (the number was taken) means the next.
        static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let base = 100 + (std::process::id() % 97) * 13;
        loop {
            let k = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            assert!(k < 200, "no display number free for Xvfb");
            let n = base + k;
            if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists()
                || Path::new(&format!("/tmp/.X{n}-lock")).exists()
            {
                continue;
            }
            let child = Command::new("Xvfb")
                .arg(format!(":{n}"))
                .args(["-screen", "0", "1024x768x24", "-nolisten", "tcp"])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect("starting Xvfb");
            let socket = format!("/tmp/.X11-unix/X{n}");
            let start = Instant::now();
            let mut child = child;
            while start.elapsed() < Duration::from_secs(10) {
                if child.try_wait().ok().flatten().is_some() {
                    break; // lost the number to another server
                }
                // The socket appears before the server takes clients:
                // ready once a client (xdotool) gets an answer.
                let display = format!(":{n}");
                if Path::new(&socket).exists()
                    && xdotool(&display, &["getdisplaygeometry"]).is_some()
                {
                    return Self { child, display };
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn xdotool(display: &str, args: &[&str]) -> Option<String> {
    let o = Command::new("xdotool")
        .env("DISPLAY", display)
        .args(args)
        .output();
    let o = o.expect("xdotool is missing: install the `xdotool` package (apt-get install xdotool)");
    o.status
        .success()
        .then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// Waits for the demo's window (its title starts with "phong") and
/// returns its id, or what the demo said when it exited first.
fn try_window_id(
    display: &str,
    demo: &mut Child,
    log: Option<&std::sync::Mutex<String>>,
) -> Result<String, String> {
    let start = Instant::now();
    loop {
        if let Some(id) = xdotool(display, &["search", "--name", "^phong"])
            && let Some(first) = id.lines().next()
        {
            return Ok(first.to_string());
        }
        if let Ok(Some(status)) = demo.try_wait() {
            // What it said, when its stderr is piped and not yet taken.
            let mut said = String::new();
            if let Some(mut e) = demo.stderr.take() {
                use std::io::Read;
                let _ = e.read_to_string(&mut said);
            } else if let Some(log) = log {
                // Read on a thread: give it the last lines.
                std::thread::sleep(Duration::from_millis(300));
                said = log.lock().unwrap().clone();
            }
            return Err(format!(
                "the demo exited before its window appeared: {status}\n{said}"
            ));
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no demo window after 120 s"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Runs the windowed demo from `make` to its end: its output, the demo
/// started again (three times at most) when it could not open the display
/// (see [`spawn_with_window`]).
fn output_windowed(make: impl Fn() -> Command) -> std::process::Output {
    for _ in 0..2 {
        let o = make().output().expect("running the demo");
        if o.status.success() || !String::from_utf8_lossy(&o.stderr).contains("opening the display")
        {
            return o;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    make().output().expect("running the demo")
}

/// Starts the demo from `make` (stderr piped; read into a log with
/// `log`) and waits for its window: (demo, log, window id). The X server
/// sometimes refuses a client right after it first answered one, with
/// four tests' servers and demos starting at once on two cores; a demo
/// that could not open the display is started again, three times at most.
fn spawn_with_window(
    display: &str,
    make: impl Fn() -> Command,
    log: bool,
) -> (
    Child,
    Option<std::sync::Arc<std::sync::Mutex<String>>>,
    String,
) {
    let mut last = String::new();
    for _ in 0..3 {
        let mut demo = make().spawn().expect("starting the demo");
        let l = log.then(|| log_of(&mut demo));
        match try_window_id(display, &mut demo, l.as_deref()) {
            Ok(id) => return (demo, l, id),
            Err(e) if e.contains("opening the display") => {
                last = e;
                std::thread::sleep(Duration::from_millis(500));
            }
            Err(e) => panic!("{e}"),
        }
    }
    panic!("{last}");
}

/// The demo on `display` (none: headless) at `size`, replaying `script`,
/// with the demo level and a cache in `dir`.
fn demo_cmd(display: Option<&str>, dir: &Path, size: (u32, u32), script: &Path) -> Command {
    let mut c = phong();
    match display {
        Some(d) => c.env("DISPLAY", d),
        None => c.env_remove("DISPLAY").arg("--headless"),
    };
    c.args([
        "--width",
        &size.0.to_string(),
        "--height",
        &size.1.to_string(),
    ])
    .arg("--input-script")
    .arg(script)
    .arg("--scene")
    .arg(scene())
    .arg("--cache")
    .arg(dir.join("cache"));
    c
}

/// Waits (20 s at most) for the demo to exit after its window closed.
fn wait_exit(demo: &mut Child) {
    let start = Instant::now();
    while demo.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(20) {
            let _ = demo.kill();
            panic!("the demo did not exit after its window closed");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

const SCRIPT: &str = "\
# walk 1 s, turn right, switch to Gouraud (Phong -> automatic -> flat ->
# Gouraud), the rear view on, screenshot, quit
0 down W
60 up W
61 look 120 -20
62 press M
62 press M
62 press M
63 press C
64 press F12
65 press Q
";

#[test]
fn a_scripted_window_screenshot_equals_the_headless_replay() {
    let x = Xvfb::start();
    let dir = fresh_dir("scripted");
    let script = dir.join("walk.txt");
    std::fs::write(&script, SCRIPT).unwrap();
    // Headless first (it bakes into the shared cache).
    let o = demo_cmd(None, &dir, (200, 120), &script)
        .arg("--out")
        .arg(dir.join("headless"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = output_windowed(|| {
        let mut c = demo_cmd(Some(&x.display), &dir, (200, 120), &script);
        c.arg("--screenshots").arg(dir.join("window"));
        c
    });
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("(the presented frame)"),
        "the screenshot copies the surface: {stdout}"
    );
    let load = |p: PathBuf| {
        image::open(&p)
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
            .to_rgba8()
    };
    let window = load(dir.join("window/screenshot-001.png"));
    let headless = load(dir.join("headless/screenshot-001.png"));
    assert_eq!(window.dimensions(), (200, 120));
    let d = phong_tools::compare::compare_images(&headless, &window).unwrap();
    // Same device kind, same World, same pose: the engine's core tolerance.
    assert!(
        d.max_abs <= 1,
        "window vs headless: max {}/255, mean {:.3}",
        d.max_abs,
        d.mean_abs
    );
}

#[test]
fn resizes_down_to_one_pixel_and_back_survive_and_render() {
    let x = Xvfb::start();
    let dir = fresh_dir("resize");
    let script = dir.join("idle.txt");
    // Idle long enough for the resizes, then a screenshot and quit.
    std::fs::write(
        &script,
        "0 down W\n1 up W\n100000 press F12\n100001 press Q\n",
    )
    .unwrap();
    let (mut demo, _, id) = spawn_with_window(
        &x.display,
        || {
            let mut c = demo_cmd(Some(&x.display), &dir, (160, 100), &script);
            c.arg("--screenshots")
                .arg(&dir)
                .stdout(Stdio::piped())
                .stderr(Stdio::piped());
            c
        },
        false,
    );
    for (w, h) in [(320, 200), (1, 1), (64, 1), (1, 64), (240, 150)] {
        xdotool(
            &x.display,
            &["windowsize", &id, &w.to_string(), &h.to_string()],
        );
        std::thread::sleep(Duration::from_millis(400));
        if let Some(status) = demo.try_wait().unwrap() {
            let o = demo.wait_with_output().unwrap();
            panic!(
                "the demo exited ({status}) after a resize to {w}x{h}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
    }
    // Still rendering: the title (updated twice a second from drawn frames)
    // reports the last size.
    let start = Instant::now();
    loop {
        let title = xdotool(&x.display, &["getwindowname", &id]).unwrap_or_default();
        if title.contains("240x150") {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "title after resizes: {title}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    // Unmapped (minimised without a window manager) and mapped again.
    xdotool(&x.display, &["windowunmap", &id]);
    std::thread::sleep(Duration::from_millis(400));
    xdotool(&x.display, &["windowmap", &id]);
    std::thread::sleep(Duration::from_millis(400));
    assert!(
        demo.try_wait().unwrap().is_none(),
        "the demo died after an unmap"
    );
    // The window destroyed under it ends the demo cleanly.
    xdotool(&x.display, &["windowclose", &id]);
    wait_exit(&mut demo);
    let o = demo.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Reads a child's stderr on a thread, line by line, into a shared log.
fn log_of(child: &mut Child) -> std::sync::Arc<std::sync::Mutex<String>> {
    use std::io::BufRead;
    let log = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let stderr = child.stderr.take().expect("piped stderr");
    let sink = log.clone();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            let mut l = sink.lock().unwrap();
            l.push_str(&line);
            l.push('\n');
        }
    });
    log
}

fn wait_for(log: &std::sync::Mutex<String>, text: &str, demo: &mut Child) {
    let start = Instant::now();
    while !log.lock().unwrap().contains(text) {
        if let Ok(Some(status)) = demo.try_wait() {
            panic!(
                "the demo exited ({status}) before `{text}`: {}",
                log.lock().unwrap()
            );
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no `{text}` after 60 s: {}",
            log.lock().unwrap()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn an_edited_shader_reloads_live_and_a_broken_edit_keeps_the_last_good_pipelines() {
    let x = Xvfb::start();
    let dir = fresh_dir("hot-reload");
    let shaders = dir.join("shaders");
    std::fs::create_dir_all(&shaders).unwrap();
    let shipped = phong_engine::gpu::ShaderSources::source_dir();
    for f in phong_engine::gpu::ShaderSources::file_names() {
        std::fs::copy(shipped.join(f), shaders.join(f)).unwrap();
    }
    let script = dir.join("idle.txt");
    std::fs::write(&script, "0 down W\n1 up W\n100000 press Q\n").unwrap();
    let (mut demo, log, id) = spawn_with_window(
        &x.display,
        || {
            let mut c = demo_cmd(Some(&x.display), &dir, (160, 100), &script);
            c.arg("--shaders")
                .arg(&shaders)
                .stdout(Stdio::null())
                .stderr(Stdio::piped());
            c
        },
        true,
    );
    let log = log.expect("logged");
    wait_for(&log, "controls:", &mut demo);
    std::thread::sleep(Duration::from_millis(800));
    let forward = shaders.join("forward.wgsl");
    let good = std::fs::read_to_string(&forward).unwrap();
    // A valid edit (mtime moves on): rebuilt.
    std::thread::sleep(Duration::from_millis(1100));
    std::fs::write(&forward, format!("{good}\n// edited\n")).unwrap();
    wait_for(&log, "shaders reloaded", &mut demo);
    // A broken edit: refused, the demo keeps running.
    std::thread::sleep(Duration::from_millis(1100));
    std::fs::write(&forward, format!("{good}\nfn broken( {{\n")).unwrap();
    wait_for(&log, "shader reload failed", &mut demo);
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        demo.try_wait().unwrap().is_none(),
        "the demo runs on after a broken edit"
    );
    xdotool(&x.display, &["windowclose", &id]);
    wait_exit(&mut demo);
}

#[test]
fn a_half_render_scale_fills_the_window_with_a_softer_frame() {
    let x = Xvfb::start();
    let dir = fresh_dir("render-scale");
    let script = dir.join("walk.txt");
    std::fs::write(&script, SCRIPT).unwrap();
    let shot = |scale: &str, out: &str| {
        let o = output_windowed(|| {
            let mut c = demo_cmd(Some(&x.display), &dir, (200, 120), &script);
            c.args(["--render-scale", scale, "--screenshots"])
                .arg(dir.join(out));
            c
        });
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        image::open(dir.join(out).join("screenshot-001.png"))
            .unwrap()
            .to_rgba8()
    };
    let full = shot("1", "full");
    let half = shot("0.5", "half");
    assert_eq!(half.dimensions(), (200, 120), "upscaled to the window");
    assert_ne!(full, half);
    let d = phong_tools::compare::compare_images(&full, &half).unwrap();
    // Same view at half the resolution: close on average, never black.
    assert!(d.mean_abs < 12.0, "mean {:.2}/255", d.mean_abs);
    let lit = half
        .pixels()
        .filter(|p| p.0[..3].iter().any(|&c| c > 30))
        .count();
    assert!(lit > 200 * 120 / 2, "{lit} lit pixels");
}

#[test]
fn the_m_key_reaches_the_automatic_choice_in_an_input_script() {
    // Headless (no X server needed): the replay logs each toggle and what
    // the HUD's shading line shows at each screenshot.
    let dir = fresh_dir("auto-by-key");
    let script = dir.join("m.txt");
    std::fs::write(
        &script,
        "0 press M\n2 press F12\n3 press M\n4 press F12\n5 press Q\n",
    )
    .unwrap();
    let o = demo_cmd(None, &dir, (160, 100), &script)
        .arg("--out")
        .arg(dir.join("shots"))
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{log}");
    let at = |needle: &str| {
        log.find(needle)
            .unwrap_or_else(|| panic!("{needle:?} not in:\n{log}"))
    };
    let auto = at("CycleMethod: method Auto,");
    let first = at("screenshot-001.png: shading: automatic: Gouraud ");
    let flat = at("CycleMethod: method Flat,");
    let second = at("screenshot-002.png: shading: Flat");
    assert!(auto < first && first < flat && flat < second, "{log}");
}
