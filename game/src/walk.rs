//! First-person walking with collision: the demo's player.
//!
//! Data comes from the level's static triangles (world space, metres, y
//! up): [`Walls::from_triangles`] keeps what stands between the player's
//! knees and head (the body slab) and projects it onto the floor plane as
//! 2D segments, so walls, pillars and door jambs block the player and a
//! floor, a lintel or a ceiling lamp does not. [`Player::step`] moves a
//! circle of the body's radius through those segments. Data goes to the
//! host's camera transform ([`Player::eye`]).
//!
//! Collision cannot be tunnelled through at any frame rate: a frame's
//! motion is split into sub-steps no longer than a quarter of the body
//! radius, each sub-step pushes the circle out of every segment it
//! overlaps, and a sub-step whose path still crosses a segment is undone.
//! Movement is frame-rate independent: without walls, the distance walked
//! is speed x time whatever the frame times (a frame longer than
//! [`WalkSettings::max_frame_seconds`] counts as that long: a hitch never
//! teleports the player).

use std::collections::HashMap;

use glam::{DQuat, DVec2, DVec3};
use phong_engine::components::Transform;

/// The player's body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// Radius of the circle that collides with walls, metres.
    pub radius: f64,
    /// Eye height above the floor, metres.
    pub eye_height: f64,
    /// Obstacles lower than this above the floor are stepped over (kerbs,
    /// skirting), metres.
    pub step_height: f64,
    /// Obstacles higher than this above the floor pass over the head
    /// (lintels, lamps), metres.
    pub head_height: f64,
}

impl Default for Body {
    fn default() -> Self {
        Self {
            radius: 0.3,
            eye_height: 1.65,
            step_height: 0.3,
            head_height: 1.85,
        }
    }
}

/// Speeds and limits of walking.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WalkSettings {
    /// Walking speed, m/s.
    pub walk_speed: f64,
    /// Running speed, m/s.
    pub run_speed: f64,
    /// Mouse look, radians per pixel of mouse motion.
    pub look_radians_per_pixel: f64,
    /// Longest frame the simulation takes at face value, seconds.
    pub max_frame_seconds: f64,
}

impl Default for WalkSettings {
    fn default() -> Self {
        Self {
            walk_speed: 2.0,
            run_speed: 4.5,
            look_radians_per_pixel: 0.0025,
            max_frame_seconds: 0.25,
        }
    }
}

/// One frame's input.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WalkInput {
    /// Forward (+1) or back (-1), in between for an analogue stick.
    pub forward: f64,
    /// Right (+1) or left (-1).
    pub strafe: f64,
    /// Run instead of walk.
    pub run: bool,
    /// Mouse motion this frame, pixels (x right, y down).
    pub look: DVec2,
}

/// A wall segment on the floor plane (x, z).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    a: DVec2,
    b: DVec2,
}

impl Segment {
    fn closest(&self, p: DVec2) -> DVec2 {
        let ab = self.b - self.a;
        let len2 = ab.length_squared();
        let t = if len2 > 0.0 {
            ((p - self.a).dot(ab) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        self.a + ab * t
    }
}

/// Edge of a grid cell of the segment index, metres.
const CELL: f64 = 1.0;

/// The level's walls, as segments on the floor plane with a grid index.
#[derive(Clone, Debug, Default)]
pub struct Walls {
    segments: Vec<Segment>,
    cells: HashMap<(i32, i32), Vec<u32>>,
}

fn cell_of(v: f64) -> i32 {
    (v / CELL)
        .floor()
        .clamp(i32::MIN as f64 / 2.0, i32::MAX as f64 / 2.0) as i32
}

/// The part of a polygon where `keep(y)` holds, the boundary found by
/// linear interpolation (one Sutherland-Hodgman step against `y = bound`).
fn clip_y(poly: &[DVec3], bound: f64, above: bool) -> Vec<DVec3> {
    let inside = |p: &DVec3| if above { p.y >= bound } else { p.y <= bound };
    let mut out = Vec::with_capacity(poly.len() + 1);
    for (i, p) in poly.iter().enumerate() {
        let q = &poly[(i + 1) % poly.len()];
        let (pin, qin) = (inside(p), inside(q));
        if pin {
            out.push(*p);
        }
        if pin != qin {
            let t = (bound - p.y) / (q.y - p.y);
            out.push(*p + (*q - *p) * t);
        }
    }
    out
}

impl Walls {
    /// The walls of a level: every triangle part between `floor_y +
    /// body.step_height` and `floor_y + body.head_height`, projected onto
    /// the floor plane (a vertical wall becomes a segment, a slanted or
    /// horizontal one the outline of its footprint). Non-finite triangles
    /// are skipped.
    pub fn from_triangles(triangles: &[[DVec3; 3]], floor_y: f64, body: &Body) -> Self {
        let (lo, hi) = (floor_y + body.step_height, floor_y + body.head_height);
        let mut walls = Walls::default();
        for t in triangles {
            if !t.iter().all(|p| p.is_finite()) {
                continue;
            }
            let (min_y, max_y) = t
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.y), b.max(p.y))
                });
            if max_y < lo || min_y > hi {
                continue;
            }
            let poly = clip_y(&clip_y(t, lo, true), hi, false);
            let flat: Vec<DVec2> = poly.iter().map(|p| DVec2::new(p.x, p.z)).collect();
            for (i, a) in flat.iter().enumerate() {
                let b = flat[(i + 1) % flat.len()];
                if a.distance_squared(b) > 1e-12 {
                    walls.add(Segment { a: *a, b });
                }
            }
        }
        walls
    }

    fn add(&mut self, s: Segment) {
        let id = self.segments.len() as u32;
        self.segments.push(s);
        let (lo, hi) = (s.a.min(s.b), s.a.max(s.b));
        for x in cell_of(lo.x)..=cell_of(hi.x) {
            for z in cell_of(lo.y)..=cell_of(hi.y) {
                self.cells.entry((x, z)).or_default().push(id);
            }
        }
    }

    /// Number of wall segments.
    pub fn len(&self) -> usize {
        self.segments.len()
    }

    /// Whether the level has no walls.
    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }

    /// Segments whose cells lie within `reach` of `p` (each once).
    fn near(&self, p: DVec2, reach: f64, out: &mut Vec<u32>) {
        out.clear();
        for x in cell_of(p.x - reach)..=cell_of(p.x + reach) {
            for z in cell_of(p.y - reach)..=cell_of(p.y + reach) {
                if let Some(ids) = self.cells.get(&(x, z)) {
                    out.extend_from_slice(ids);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
    }

    /// Distance from `p` (x, z) to the nearest wall; infinite with no wall
    /// within `reach`.
    pub fn distance(&self, p: DVec2, reach: f64) -> f64 {
        let mut ids = Vec::new();
        self.near(p, reach, &mut ids);
        ids.iter()
            .map(|&i| self.segments[i as usize].closest(p).distance(p))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether the straight path from `a` to `b` (x, z) crosses or touches
    /// a wall segment.
    pub fn crosses(&self, a: DVec2, b: DVec2) -> bool {
        let mut ids = Vec::new();
        self.near((a + b) * 0.5, a.distance(b) * 0.5 + CELL, &mut ids);
        ids.iter().any(|&i| {
            let s = self.segments[i as usize];
            segments_intersect(a, b, s.a, s.b)
        })
    }

    /// `p` pushed out of every wall closer than `radius`; `from` (where the
    /// sub-step started, outside every wall) decides the side when `p`
    /// lies exactly on a segment.
    fn resolve(&self, from: DVec2, mut p: DVec2, radius: f64, ids: &mut Vec<u32>) -> DVec2 {
        for _ in 0..8 {
            self.near(p, radius + 1e-3, ids);
            let mut moved = false;
            for &i in ids.iter() {
                let s = self.segments[i as usize];
                let q = s.closest(p);
                let d = p.distance(q);
                if d >= radius {
                    continue;
                }
                let normal = if d > 1e-9 {
                    (p - q) / d
                } else {
                    // On the segment: away from it, towards where we came from.
                    let along = (s.b - s.a).normalize_or_zero();
                    let n = DVec2::new(-along.y, along.x);
                    if n.dot(from - q) >= 0.0 { n } else { -n }
                };
                p = q + normal * radius;
                moved = true;
            }
            if !moved {
                break;
            }
        }
        p
    }
}

/// Whether segments `p1 p2` and `q1 q2` intersect (touching counts).
fn segments_intersect(p1: DVec2, p2: DVec2, q1: DVec2, q2: DVec2) -> bool {
    let cross = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let d1 = cross(q1, q2, p1);
    let d2 = cross(q1, q2, p2);
    let d3 = cross(p1, p2, q1);
    let d4 = cross(p1, p2, q2);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |a: DVec2, b: DVec2, p: DVec2, d: f64| {
        d == 0.0
            && p.x >= a.x.min(b.x)
            && p.x <= a.x.max(b.x)
            && p.y >= a.y.min(b.y)
            && p.y <= a.y.max(b.y)
    };
    on(q1, q2, p1, d1) || on(q1, q2, p2, d2) || on(p1, p2, q1, d3) || on(p1, p2, q2, d4)
}

/// The player: feet position and view angles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Player {
    /// Feet position, world space, metres.
    pub position: DVec3,
    /// Heading, radians: 0 looks along -z, positive turns left (towards -x).
    pub yaw: f64,
    /// Pitch, radians: positive looks up; kept within +-85 degrees.
    pub pitch: f64,
}

/// Largest pitch, radians (85 degrees).
const MAX_PITCH: f64 = 85.0 * std::f64::consts::PI / 180.0;

impl Player {
    /// A player standing at `position` looking along `yaw`.
    pub fn new(position: DVec3, yaw: f64) -> Self {
        Self {
            position,
            yaw,
            pitch: 0.0,
        }
    }

    /// The view's orientation (camera looks along its local -z).
    pub fn rotation(&self) -> DQuat {
        DQuat::from_rotation_y(self.yaw) * DQuat::from_rotation_x(self.pitch)
    }

    /// Unit view direction.
    pub fn forward(&self) -> DVec3 {
        self.rotation() * DVec3::NEG_Z
    }

    /// The camera transform at the eye.
    pub fn eye(&self, body: &Body) -> Transform {
        Transform {
            translation: self.position + DVec3::Y * body.eye_height,
            rotation: self.rotation(),
            scale: DVec3::ONE,
        }
    }

    /// One frame: look, then walk for `seconds` (clamped to
    /// `[0, max_frame_seconds]`; non-finite counts as 0) through `walls`.
    pub fn step(
        &mut self,
        input: &WalkInput,
        seconds: f64,
        walls: &Walls,
        body: &Body,
        settings: &WalkSettings,
    ) {
        let dt = if seconds.is_finite() {
            seconds.clamp(0.0, settings.max_frame_seconds)
        } else {
            0.0
        };
        if input.look.is_finite() {
            self.yaw -= input.look.x * settings.look_radians_per_pixel;
            self.yaw = self.yaw.rem_euclid(std::f64::consts::TAU);
            self.pitch = (self.pitch - input.look.y * settings.look_radians_per_pixel)
                .clamp(-MAX_PITCH, MAX_PITCH);
        }
        let (s, c) = self.yaw.sin_cos();
        // Heading on the floor: forward (-sin, -cos), right (cos, -sin) in (x, z).
        let forward = DVec2::new(-s, -c);
        let right = DVec2::new(c, -s);
        let mut wish = forward * finite_or_zero(input.forward).clamp(-1.0, 1.0)
            + right * finite_or_zero(input.strafe).clamp(-1.0, 1.0);
        if wish.length_squared() > 1.0 {
            wish = wish.normalize();
        }
        let speed = if input.run {
            settings.run_speed
        } else {
            settings.walk_speed
        };
        let delta = wish * speed * dt;
        let length = delta.length();
        if length == 0.0 {
            return;
        }
        let steps = (length / (body.radius * 0.25)).ceil().max(1.0) as usize;
        let mut p = DVec2::new(self.position.x, self.position.z);
        let mut ids = Vec::new();
        for _ in 0..steps {
            let target = p + delta / steps as f64;
            let next = walls.resolve(p, target, body.radius, &mut ids);
            // Never through a wall: a sub-step whose path still crosses one
            // (a corner the push-out could not settle) is undone.
            if !walls.crosses(p, next) {
                p = next;
            }
        }
        self.position.x = p.x;
        self.position.z = p.y;
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 x 2 m room (walls from x, z = -1 to 1), 3 m tall, as triangles.
    fn room() -> Vec<[DVec3; 3]> {
        let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
        let mut t = Vec::new();
        for i in 0..4 {
            let (ax, az) = corners[i];
            let (bx, bz) = corners[(i + 1) % 4];
            let (a0, b0) = (DVec3::new(ax, 0.0, az), DVec3::new(bx, 0.0, bz));
            let (a1, b1) = (a0 + DVec3::Y * 3.0, b0 + DVec3::Y * 3.0);
            t.push([a0, b0, b1]);
            t.push([a0, b1, a1]);
        }
        // A floor and a ceiling: not walls.
        t.push([
            DVec3::new(-1.0, 0.0, -1.0),
            DVec3::new(1.0, 0.0, -1.0),
            DVec3::new(1.0, 0.0, 1.0),
        ]);
        t.push([
            DVec3::new(-1.0, 3.0, -1.0),
            DVec3::new(1.0, 3.0, -1.0),
            DVec3::new(1.0, 3.0, 1.0),
        ]);
        t
    }

    #[test]
    fn floor_and_ceiling_are_not_walls_and_walls_are() {
        let walls = Walls::from_triangles(&room(), 0.0, &Body::default());
        // Each wall quad: two triangles, each clipped to a rectangle whose
        // projection is a segment (its edges overlap).
        assert!(!walls.is_empty());
        assert!((walls.distance(DVec2::ZERO, 2.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn walking_into_a_wall_stops_at_the_body_radius() {
        let body = Body::default();
        let walls = Walls::from_triangles(&room(), 0.0, &body);
        let mut p = Player::new(DVec3::ZERO, 0.0);
        let input = WalkInput {
            forward: 1.0,
            ..Default::default()
        };
        for _ in 0..100 {
            p.step(&input, 1.0 / 60.0, &walls, &body, &WalkSettings::default());
        }
        // Looking along -z: stopped 0.3 m before the wall at z = -1.
        assert!(
            (p.position.z - (-1.0 + body.radius)).abs() < 1e-9,
            "{:?}",
            p.position
        );
        assert!(p.position.x.abs() < 1e-9);
    }

    #[test]
    fn walking_is_frame_rate_independent() {
        let body = Body::default();
        let walls = Walls::default();
        let input = WalkInput {
            forward: 1.0,
            strafe: 0.5,
            ..Default::default()
        };
        let walk = |fps: u32| {
            let mut p = Player::new(DVec3::ZERO, 0.3);
            for _ in 0..(2 * fps) {
                p.step(
                    &input,
                    1.0 / fps as f64,
                    &walls,
                    &body,
                    &WalkSettings::default(),
                );
            }
            p.position
        };
        let (a, b) = (walk(15), walk(240));
        assert!(a.distance(b) < 1e-9, "{a} vs {b}");
        assert!((a.length() - 2.0 * 2.0).abs() < 1e-9, "{a}");
    }

    #[test]
    fn look_turns_and_pitch_stays_clamped() {
        let mut p = Player::new(DVec3::ZERO, 0.0);
        let input = WalkInput {
            look: DVec2::new(0.0, -1e6),
            ..Default::default()
        };
        p.step(
            &input,
            0.0,
            &Walls::default(),
            &Body::default(),
            &WalkSettings::default(),
        );
        assert!((p.pitch - MAX_PITCH).abs() < 1e-12);
        assert!(p.forward().y > 0.99);
        let nan = WalkInput {
            look: DVec2::new(f64::NAN, 0.0),
            forward: f64::NAN,
            ..Default::default()
        };
        p.step(
            &nan,
            f64::NAN,
            &Walls::default(),
            &Body::default(),
            &WalkSettings::default(),
        );
        assert!(p.position.is_finite() && p.yaw.is_finite());
    }

    #[test]
    fn segment_intersection() {
        let (a, b) = (DVec2::new(0.0, 0.0), DVec2::new(2.0, 0.0));
        assert!(segments_intersect(
            a,
            b,
            DVec2::new(1.0, -1.0),
            DVec2::new(1.0, 1.0)
        ));
        assert!(!segments_intersect(
            a,
            b,
            DVec2::new(3.0, -1.0),
            DVec2::new(3.0, 1.0)
        ));
        assert!(segments_intersect(
            a,
            b,
            DVec2::new(2.0, 0.0),
            DVec2::new(3.0, 1.0)
        ));
    }
}
