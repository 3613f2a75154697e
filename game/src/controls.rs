//! The demo's controls, shared by the window's keys and the input scripts
//! (`--input-script`): held movement keys become a [`WalkInput`], pressed
//! keys become [`Action`]s on the [`Demo`].
//!
//! An input script is a text file of lines `FRAME COMMAND` (frames counted
//! from 0, in order; `#` starts a comment):
//! - `down KEY` / `up KEY`: hold or release `W`, `A`, `S`, `D` or `Shift`;
//! - `look DX DY`: mouse motion in pixels;
//! - `press KEY`: a toggle key (`M`, `B`, `F`, `L`, `V`, `H`, `R`, `F12`, `Q`).
//!
//! A scripted run advances exactly [`SCRIPT_FRAME_SECONDS`] per frame, so
//! the window and `--headless` replay the same walk to the same pose.

use std::collections::BTreeSet;
use std::path::Path;

use glam::DVec2;

use crate::demo::Demo;
use crate::walk::WalkInput;

/// Simulated duration of one scripted frame, seconds.
pub const SCRIPT_FRAME_SECONDS: f64 = 1.0 / 60.0;

/// A held movement key.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Move {
    /// W.
    Forward,
    /// S.
    Back,
    /// A.
    Left,
    /// D.
    Right,
    /// Shift.
    Run,
}

/// Every key of the demo and what it does, as the window prints them at
/// the start, the HUD lists them (K) and the README's table has them.
pub const KEYS: [(&str, &str); 16] = [
    (
        "W A S D",
        "walk (collision with walls, door frames and props at any frame rate)",
    ),
    ("Shift", "run"),
    ("mouse", "look (click grabs the cursor)"),
    (
        "Escape",
        "release the cursor; open the panel: the light and the material under the crosshair, the scene's ambient, exposure and light-layer weights",
    ),
    (
        "M",
        "shading: flat, Gouraud, Phong, automatic (the HUD shows the pixels on each method)",
    ),
    ("B", "baked lighting on / every light live"),
    ("F", "flashlight"),
    (
        "C",
        "rear-view camera: a second view looking back, in a strip at the top",
    ),
    (
        "L",
        "the lamp bank (a light layer: no rebake, no per-fragment cost)",
    ),
    (
        "V",
        "debug view: off, lightmap only, normals, lightmap UV charts, light ranges",
    ),
    (
        "[ ]",
        "render scale 0.25 to 1 (the frame upscaled to the window)",
    ),
    ("H", "the HUD"),
    ("K", "the list of keys in the HUD"),
    ("R", "rebake a stale bake on a worker thread"),
    (
        "F12",
        "screenshot without the HUD (PNG in screenshots/, path printed)",
    ),
    ("Q", "quit"),
];

/// [`KEYS`] in one line.
pub fn controls_line() -> String {
    KEYS.iter()
        .map(|(k, what)| format!("{k} {what}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A key press that does something once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// M: flat, Gouraud, Phong and the automatic choice in turn.
    CycleMethod,
    /// B: baked lighting against every light live.
    ToggleBaked,
    /// F: the flashlight.
    ToggleFlashlight,
    /// C: the rear-view camera (a second view in a strip at the top).
    ToggleRearView,
    /// L: the lamp bank.
    ToggleBank,
    /// H: the HUD (the host's).
    ToggleHud,
    /// K: the list of keys in the HUD (the host's).
    ToggleKeys,
    /// V: the next debug view (off, lightmap only, normals, UV charts,
    /// light ranges).
    CycleDebugView,
    /// R: rebake a stale bake in the background.
    Rebake,
    /// F12: a screenshot.
    Screenshot,
    /// Q: quit.
    Quit,
}

impl Move {
    /// The key's name in scripts.
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name.to_ascii_uppercase().as_str() {
            "W" => Self::Forward,
            "S" => Self::Back,
            "A" => Self::Left,
            "D" => Self::Right,
            "SHIFT" => Self::Run,
            _ => return None,
        })
    }
}

impl Action {
    /// The key's name in scripts.
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name.to_ascii_uppercase().as_str() {
            "M" => Self::CycleMethod,
            "B" => Self::ToggleBaked,
            "F" => Self::ToggleFlashlight,
            "C" => Self::ToggleRearView,
            "L" => Self::ToggleBank,
            "H" => Self::ToggleHud,
            "K" => Self::ToggleKeys,
            "V" => Self::CycleDebugView,
            "R" => Self::Rebake,
            "F12" => Self::Screenshot,
            "Q" => Self::Quit,
            _ => return None,
        })
    }

    /// Applies a toggle to the demo (screenshot, quit and the HUD are the
    /// host's: they return false here and do nothing).
    pub fn apply(self, demo: &mut Demo) -> bool {
        match self {
            Self::CycleMethod => {
                demo.cycle_method();
            }
            Self::ToggleBaked => {
                let on = !demo.baked_lighting();
                demo.set_baked_lighting(on);
            }
            Self::ToggleFlashlight => {
                let on = !demo.flashlight();
                demo.set_flashlight(on);
            }
            Self::ToggleRearView => {
                let on = !demo.rear_view();
                demo.set_rear_view(on);
            }
            Self::ToggleBank => {
                let on = !demo.bank();
                demo.set_bank(on);
            }
            Self::CycleDebugView => {
                demo.cycle_debug_view();
            }
            Self::Rebake => {
                if let Err(e) = demo.rebake() {
                    log::error!("rebake: {e:#}");
                }
            }
            Self::Screenshot | Self::Quit | Self::ToggleHud | Self::ToggleKeys => return false,
        }
        true
    }
}

/// The movement keys held now.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Held(pub BTreeSet<Move>);

impl Held {
    /// This frame's walk input from the held keys and the mouse motion.
    pub fn input(&self, look: DVec2) -> WalkInput {
        let has = |m| self.0.contains(&m) as i32 as f64;
        WalkInput {
            forward: has(Move::Forward) - has(Move::Back),
            strafe: has(Move::Right) - has(Move::Left),
            run: self.0.contains(&Move::Run),
            look,
        }
    }
}

/// One line of a script.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// Hold a movement key.
    Down(Move),
    /// Release a movement key.
    Up(Move),
    /// Mouse motion, pixels.
    Look(DVec2),
    /// Press a toggle key.
    Press(Action),
}

/// A parsed input script: commands by frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Script {
    commands: Vec<(u64, Command)>,
    next: usize,
    held: Held,
}

/// A script line that does not parse.
#[derive(Debug, thiserror::Error)]
#[error("{file}:{line}: {what}")]
pub struct ScriptError {
    /// The script file.
    pub file: String,
    /// Line number, from 1.
    pub line: usize,
    /// What is wrong.
    pub what: String,
}

impl Script {
    /// Parses a script's text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ScriptError> {
        let mut commands = Vec::new();
        let mut last = 0;
        for (i, raw) in text.lines().enumerate() {
            let err = |what: String| ScriptError {
                file: file.to_string(),
                line: i + 1,
                what,
            };
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let words: Vec<&str> = line.split_whitespace().collect();
            let frame: u64 = words[0]
                .parse()
                .map_err(|_| err(format!("`{}` is not a frame number", words[0])))?;
            if frame < last {
                return Err(err(format!("frame {frame} comes after frame {last}")));
            }
            last = frame;
            let key = |k: usize| words.get(k).copied().unwrap_or("");
            let command = match (key(1), words.len()) {
                ("down" | "up", 3) => {
                    let m = Move::parse(key(2))
                        .ok_or_else(|| err(format!("`{}` is not W, A, S, D or Shift", key(2))))?;
                    if key(1) == "down" {
                        Command::Down(m)
                    } else {
                        Command::Up(m)
                    }
                }
                ("look", 4) => {
                    let v = |k: usize| -> Result<f64, ScriptError> {
                        key(k)
                            .parse::<f64>()
                            .ok()
                            .filter(|v| v.is_finite())
                            .ok_or_else(|| err(format!("`{}` is not a finite number", key(k))))
                    };
                    Command::Look(DVec2::new(v(2)?, v(3)?))
                }
                ("press", 3) => Command::Press(Action::parse(key(2)).ok_or_else(|| {
                    err(format!("`{}` is not M, B, F, L, V, H, R, F12 or Q", key(2)))
                })?),
                _ => {
                    return Err(err(format!(
                        "`{line}`: expected `FRAME down|up KEY`, `FRAME look DX DY` or `FRAME press KEY`"
                    )));
                }
            };
            commands.push((frame, command));
        }
        Ok(Self {
            commands,
            next: 0,
            held: Held::default(),
        })
    }

    /// Reads and parses a script file.
    pub fn load(path: &Path) -> Result<Self, ScriptError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScriptError {
            file: path.display().to_string(),
            line: 0,
            what: format!("cannot read: {e}"),
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The last frame any command names.
    pub fn last_frame(&self) -> u64 {
        self.commands.last().map_or(0, |c| c.0)
    }

    /// Frame `frame`'s walk input and key presses (call once per frame, in
    /// order).
    pub fn frame(&mut self, frame: u64) -> (WalkInput, Vec<Action>) {
        let mut look = DVec2::ZERO;
        let mut presses = Vec::new();
        while let Some(&(f, c)) = self.commands.get(self.next) {
            if f > frame {
                break;
            }
            self.next += 1;
            match c {
                Command::Down(m) => {
                    self.held.0.insert(m);
                }
                Command::Up(m) => {
                    self.held.0.remove(&m);
                }
                Command::Look(d) => look += d,
                Command::Press(a) => presses.push(a),
            }
        }
        (self.held.input(look), presses)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_script_holds_keys_until_released_and_presses_once() {
        let mut s = Script::parse(
            "# walk, turn, toggle\n0 down W\n2 look 10 -4\n2 press M\n3 up w\n5 press F12\n",
            "t",
        )
        .unwrap();
        assert_eq!(s.last_frame(), 5);
        let (i, p) = s.frame(0);
        assert_eq!((i.forward, p.len()), (1.0, 0));
        let (i, _) = s.frame(1);
        assert_eq!((i.forward, i.look), (1.0, DVec2::ZERO));
        let (i, p) = s.frame(2);
        assert_eq!(
            (i.look, p),
            (DVec2::new(10.0, -4.0), vec![Action::CycleMethod])
        );
        let (i, _) = s.frame(3);
        assert_eq!(i.forward, 0.0);
        assert_eq!(s.frame(5).1, vec![Action::Screenshot]);
    }

    #[test]
    fn a_bad_line_names_the_file_and_line() {
        for (text, what) in [
            ("0 down X", "not W, A, S, D"),
            ("x down W", "not a frame number"),
            ("3 down W\n1 up W", "comes after"),
            ("0 look 1 nan", "finite"),
            ("0 jump", "expected"),
        ] {
            let e = Script::parse(text, "walk.txt").unwrap_err().to_string();
            assert!(e.starts_with("walk.txt:"), "{e}");
            assert!(e.contains(what), "{text}: {e}");
        }
    }
}
