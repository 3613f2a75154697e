//! Collision in the demo level and the benchmark corridor (headless, CPU
//! only, simulated frame times): walking straight into a wall, a pillar, a
//! door frame and a window at 15 and at 240 frames per second, and through
//! a one-second hitch, keeps the player inside and out of the geometry; the
//! scripted walks reach their ends.

use bevy_ecs::system::RunSystemOnce;
use bevy_ecs::world::World;
use std::path::PathBuf;

use glam::{DVec2, DVec3};
use phong_game::demo::{Autopilot, DemoLevel, level_triangles};
use phong_game::walk::{Body, Player, WalkInput, WalkSettings, Walls};

fn scene_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../assets/scenes")
        .join(name)
}

/// The corridor's triangles (world space, the crate included), from its
/// scene file.
fn corridor_triangles() -> Vec<[DVec3; 3]> {
    scene_triangles("corridor.ron")
}

/// A scene's triangles, world space.
fn scene_triangles(name: &str) -> Vec<[DVec3; 3]> {
    let scene = phong_engine::scene::load_scene(&scene_path(name)).expect(name);
    let mut world = World::new();
    scene.spawn(&mut world);
    world
        .run_system_once(phong_engine::transform::propagate_transforms)
        .unwrap();
    level_triangles(&mut world)
}

/// A square pillar, `half` metres from its axis to each face, floor to
/// ceiling, as triangles.
fn pillar(centre: DVec2, half: f64) -> Vec<[DVec3; 3]> {
    let c = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
    let at = |i: usize, y: f64| {
        DVec3::new(
            centre.x + c[i % 4].0 * half,
            y,
            centre.y + c[i % 4].1 * half,
        )
    };
    (0..4)
        .flat_map(|i| {
            [
                [at(i, 0.0), at(i + 1, 0.0), at(i + 1, 3.0)],
                [at(i, 0.0), at(i + 1, 3.0), at(i, 3.0)],
            ]
        })
        .collect()
}

/// Distance from (x, z) to the corridor's centreline polyline.
fn off_centreline(p: DVec2) -> f64 {
    phong_corridor::CENTRELINE
        .windows(2)
        .map(|w| {
            let (a, b) = (DVec2::from_array(w[0]), DVec2::from_array(w[1]));
            let t = ((p - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
            p.distance(a + (b - a) * t)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Whether the body's centre is on the corridor's floor (within half its
/// width of the centreline); with the radius kept from every wall, the
/// whole body is inside. (Not `width / 2 - radius`: at the inner corner of
/// a turn a body touching the corner's edge stands farther than that from
/// both halls' centrelines.)
fn in_corridor(p: DVec2) -> bool {
    off_centreline(p) <= phong_corridor::WIDTH / 2.0
}

/// Whether the body's centre is over the level's open floor.
fn in_level(p: DVec2) -> bool {
    phong_corridor::level::walkable(p.x, p.y, 0.0)
}

/// Walks `player` with `input` through `frames` (their durations) in the
/// corridor; see [`walk_checked_in`].
fn walk_checked(walls: &Walls, player: Player, input: WalkInput, frames: &[f64]) -> Player {
    walk_checked_in(walls, player, input, frames, in_corridor)
}

/// Walks `player` with `input` through `frames` (their durations), checking
/// after every frame that it is no closer than its radius to a wall, never
/// crossed one, and is `inside`. Returns the final player.
fn walk_checked_in(
    walls: &Walls,
    mut player: Player,
    input: WalkInput,
    frames: &[f64],
    inside: fn(DVec2) -> bool,
) -> Player {
    let body = Body::default();
    let settings = WalkSettings::default();
    let flat = |p: &Player| DVec2::new(p.position.x, p.position.z);
    for (k, &dt) in frames.iter().enumerate() {
        let before = flat(&player);
        player.step(&input, dt, walls, &body, &settings);
        let after = flat(&player);
        let d = walls.distance(after, 2.0);
        assert!(
            d >= body.radius - 1e-6,
            "frame {k}: {d} m from a wall at {after}"
        );
        assert!(
            !walls.crosses(before, after),
            "frame {k}: walked through a wall {before} -> {after}"
        );
        assert!(inside(after), "frame {k}: {after} is outside");
    }
    player
}

/// 3 seconds of frames at `fps`; with `hitch`, one frame of a second in the
/// middle.
fn frames(fps: f64, hitch: bool) -> Vec<f64> {
    let mut f = vec![1.0 / fps; (3.0 * fps) as usize];
    if hitch {
        let mid = f.len() / 2;
        f[mid] = 1.0;
    }
    f
}

fn run_input() -> WalkInput {
    WalkInput {
        forward: 1.0,
        run: true,
        ..Default::default()
    }
}

#[test]
fn walking_into_the_end_wall_stops_at_it() {
    let walls = Walls::from_triangles(&corridor_triangles(), 0.0, &Body::default());
    assert!(walls.len() > 100, "{} wall segments", walls.len());
    for fps in [15.0, 240.0] {
        for hitch in [false, true] {
            // From the entrance, facing the closed start of the corridor (+z).
            let start = Player::new(DVec3::new(0.0, 0.0, -1.5), std::f64::consts::PI);
            let end = walk_checked(&walls, start, run_input(), &frames(fps, hitch));
            // Stopped against the end wall at z = 0 (a radius away).
            assert!(
                (end.position.z + Body::default().radius).abs() < 1e-3,
                "{fps} fps, hitch {hitch}: stopped at {}",
                end.position
            );
        }
    }
}

#[test]
fn walking_into_a_side_wall_at_an_angle_slides_along_it() {
    let walls = Walls::from_triangles(&corridor_triangles(), 0.0, &Body::default());
    for fps in [15.0, 240.0] {
        for hitch in [false, true] {
            // Heading 30 degrees right of -z into the east wall (x = 1.25).
            let start = Player::new(DVec3::new(0.0, 0.0, -1.0), -30f64.to_radians());
            let end = walk_checked(&walls, start, run_input(), &frames(fps, hitch));
            assert!(end.position.x > 0.9, "{fps} fps: {}", end.position);
        }
    }
}

#[test]
fn a_pillar_blocks_the_way() {
    let mut triangles = corridor_triangles();
    triangles.extend(pillar(DVec2::new(0.0, -12.0), 0.25));
    let walls = Walls::from_triangles(&triangles, 0.0, &Body::default());
    for fps in [15.0, 240.0] {
        for hitch in [false, true] {
            let start = Player::new(DVec3::new(0.0, 0.0, -9.0), 0.0);
            let end = walk_checked(&walls, start, run_input(), &frames(fps, hitch));
            // Head-on at the pillar's centre: stopped before its face.
            assert!(
                (end.position.z - (-12.0 + 0.25 + 0.3)).abs() < 1e-3,
                "{fps} fps, hitch {hitch}: {}",
                end.position
            );
        }
    }
}

#[test]
fn a_door_frame_jamb_turns_a_walk_along_the_wall_into_the_doorway() {
    let walls = Walls::from_triangles(&corridor_triangles(), 0.0, &Body::default());
    for fps in [15.0, 240.0] {
        for hitch in [false, true] {
            // Along the east wall (x = 0.9) into the frame at z = -7.5,
            // whose jamb spans x 0.95..1.25 and z -7.7..-7.3: the body
            // meets the jamb's corner and slides round it through the
            // doorway (checked every frame: never in the jamb), ending a
            // radius clear of the jamb's inner face.
            let start = Player::new(DVec3::new(0.9, 0.0, -5.0), 0.0);
            let end = walk_checked(&walls, start, run_input(), &frames(fps, hitch));
            assert!(
                end.position.z < -7.7,
                "{fps} fps, hitch {hitch}: stuck at {}",
                end.position
            );
            assert!(
                end.position.x <= 0.95 - 0.3 + 1e-6,
                "{fps} fps, hitch {hitch}: {}",
                end.position
            );
        }
    }
}

#[test]
fn the_scripted_walk_reaches_its_end_inside_the_corridor() {
    let body = Body::default();
    let walls = Walls::from_triangles(&corridor_triangles(), 0.0, &body);
    let player = Player::new(DVec3::new(0.0, 0.0, -0.6), 0.0);
    let level = DemoLevel::load(&scene_path("corridor.ron")).unwrap();
    scripted_walk(&walls, player, &level.walk, in_corridor);
}

/// Follows `walk` with the autopilot, checked every step; asserts it ends
/// at the last waypoint within a minute.
fn scripted_walk(walls: &Walls, mut player: Player, walk: &[[f64; 2]], inside: fn(DVec2) -> bool) {
    assert!(walk.len() >= 2, "a walk of {} waypoints", walk.len());
    let mut pilot = Autopilot::new(walk);
    let step = phong_game::headless::WALK_STEP;
    let mut t = 0.0;
    while !pilot.done() {
        assert!(t < 120.0, "stuck at {} after {t} s", player.position);
        let input = pilot.input(&mut player, step, 2.5);
        player = walk_checked_in(walls, player, input, &[step], inside);
        t += step;
    }
    let last = walk[walk.len() - 1];
    assert!(
        DVec2::new(player.position.x, player.position.z).distance(DVec2::from_array(last)) < 0.3
    );
}

fn level_walls() -> Walls {
    Walls::from_triangles(&scene_triangles("level.ron"), 0.0, &Body::default())
}

#[test]
fn the_level_walk_is_the_generators_and_reaches_its_end_on_open_floor() {
    let level = DemoLevel::load(&scene_path("level.ron")).unwrap();
    assert_eq!(level.walk, phong_corridor::level::WALK.to_vec());
    assert_eq!(level.bank.as_deref(), Some("court"));
    let fittings: Vec<(&str, &str)> = level
        .fittings
        .iter()
        .map(|f| (f.mesh.as_str(), f.layer.as_str()))
        .collect();
    assert_eq!(fittings, phong_corridor::level::FITTINGS.to_vec());
    let start = Player::new(DVec3::new(0.0, 0.0, -1.0), 0.0);
    scripted_walk(&level_walls(), start, &level.walk, in_level);
}

#[test]
fn a_court_pillar_blocks_the_way() {
    let walls = level_walls();
    for fps in [15.0, 240.0] {
        for hitch in [false, true] {
            // North (-z) at the pillar x 4.5..5, z -21.5..-21, head-on.
            let start = Player::new(DVec3::new(4.75, 0.0, -18.5), 0.0);
            let end = walk_checked_in(&walls, start, run_input(), &frames(fps, hitch), in_level);
            assert!(
                (end.position.z - (-21.0 + 0.3)).abs() < 1e-3,
                "{fps} fps, hitch {hitch}: {}",
                end.position
            );
        }
    }
}

#[test]
fn the_lounge_window_stops_the_player_and_its_doorway_lets_it_through() {
    let walls = level_walls();
    for fps in [15.0, 240.0] {
        for hitch in [false, true] {
            // West (yaw +90 degrees) at the window's sill (x = -1.5).
            let start = Player::new(DVec3::new(0.0, 0.0, -6.25), std::f64::consts::FRAC_PI_2);
            let end = walk_checked_in(&walls, start, run_input(), &frames(fps, hitch), in_level);
            assert!(
                (end.position.x - (-1.5 + 0.3)).abs() < 1e-3,
                "{fps} fps, hitch {hitch}: {}",
                end.position
            );
            // West through the doorway (z -10.5..-9) into the lounge.
            let start = Player::new(DVec3::new(0.0, 0.0, -9.75), std::f64::consts::FRAC_PI_2);
            let end = walk_checked_in(&walls, start, run_input(), &frames(fps, hitch), in_level);
            assert!(
                end.position.x < -3.0,
                "{fps} fps, hitch {hitch}: {}",
                end.position
            );
        }
    }
}

#[test]
fn a_level_file_with_a_bad_field_is_an_error_naming_the_file() {
    let base = std::env::temp_dir().join(format!("phong_level_file_{}", std::process::id()));
    let dir = base.join("demo");
    std::fs::create_dir_all(&dir).unwrap();
    let scene = base.join("scenes/s.ron");
    // No file: nothing to walk, no bank, no patrol.
    assert_eq!(DemoLevel::load(&scene).unwrap(), DemoLevel::default());
    for (text, field) in [
        ("(walk: [(0.0, 1.0)], bnak: None)", "bnak"),
        (
            "(patrols: [(light: \"p\", to: (0.0, 0.0, 0.0), seconds: 0.0)])",
            "seconds",
        ),
        ("(walk: [(0.0, NaN)])", "walk"),
    ] {
        std::fs::write(dir.join("s.ron"), text).unwrap();
        let e = format!("{:#}", DemoLevel::load(&scene).unwrap_err());
        assert!(e.contains("demo/s.ron") && e.contains(field), "{text}: {e}");
    }
    std::fs::remove_dir_all(&base).ok();
}
