//! The headless mode's scripted walk: the player turned towards each
//! waypoint in turn and walked, through the same collision as a player.
//!
//! Data comes from the level file's walk (x, z waypoints); it goes out as
//! each frame's [`WalkInput`] to [`Demo::update`](super::Demo::update).

use glam::DVec2;

use crate::walk::{Player, WalkInput};

/// Walks the player through waypoints (x, z): turns towards the next one
/// and walks, through the same collision as a player; the headless mode's
/// scripted camera path.
#[derive(Clone, Debug)]
pub struct Autopilot {
    waypoints: Vec<DVec2>,
    next: usize,
}

impl Autopilot {
    /// A walk through `waypoints` (x, z).
    pub fn new(waypoints: &[[f64; 2]]) -> Self {
        Self {
            waypoints: waypoints.iter().map(|w| DVec2::from_array(*w)).collect(),
            next: 0,
        }
    }

    /// Whether the last waypoint is reached.
    pub fn done(&self) -> bool {
        self.next >= self.waypoints.len()
    }

    /// This frame's input for `player`: heading turned towards the next
    /// waypoint (at most `turn` radians per second), walking forward.
    pub fn input(&mut self, player: &mut Player, seconds: f64, turn: f64) -> WalkInput {
        let here = DVec2::new(player.position.x, player.position.z);
        while let Some(w) = self.waypoints.get(self.next) {
            if here.distance(*w) < 0.3 {
                self.next += 1;
            } else {
                break;
            }
        }
        let Some(w) = self.waypoints.get(self.next) else {
            return WalkInput::default();
        };
        let to = *w - here;
        let want = (-to.x).atan2(-to.y);
        let mut d = (want - player.yaw).rem_euclid(std::f64::consts::TAU);
        if d > std::f64::consts::PI {
            d -= std::f64::consts::TAU;
        }
        let max = turn * seconds;
        player.yaw += d.clamp(-max, max);
        WalkInput {
            forward: if d.abs() < 0.6 { 1.0 } else { 0.2 },
            ..Default::default()
        }
    }
}
