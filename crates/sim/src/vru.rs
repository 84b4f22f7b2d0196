//! The vulnerable road user (the paper's cyclist): a box moving at constant velocity.
//!
//! Its reference point is the rear wheel, taken as the middle of the box's rear edge; the
//! box extends `length_m` ahead of it along the heading.

use serde::{Deserialize, Serialize};

use reasonable_base::geom::{Point, Pose, Vec2};
use reasonable_base::settings::{SettingError, Validator};

/// How the VRU moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VruMotion {
    /// Straight ahead at the initial speed, for ever.
    ConstantVelocity,
}

/// The VRU's initial state, size and motion. Defaults are the paper's cyclist.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VruSettings {
    /// What the VRU is, in words for explanations ("cyclist", "pedestrian").
    pub kind: String,
    /// Initial rear-wheel position, m.
    pub x_m: f64,
    pub y_m: f64,
    /// Initial heading, degrees (90 = along +y).
    pub heading_deg: f64,
    /// Speed, km/h. Paper: 5.
    pub speed_kmh: f64,
    /// Body box, m. Paper: 0.45 wide, 1.64 long.
    pub width_m: f64,
    pub length_m: f64,
    pub motion: VruMotion,
    /// How far ahead the planner and the collision-avoidance check predict the VRU, s.
    pub prediction_horizon_s: f64,
}

impl Default for VruSettings {
    fn default() -> Self {
        Self {
            kind: "cyclist".to_owned(),
            x_m: 2.0,
            y_m: -12.3,
            heading_deg: 90.0,
            speed_kmh: 5.0,
            width_m: 0.45,
            length_m: 1.64,
            motion: VruMotion::ConstantVelocity,
            prediction_horizon_s: 7.0,
        }
    }
}

impl VruSettings {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        if self.kind.trim().is_empty() {
            v.push(SettingError::new("kind", "must not be empty").with_allowed("a word"));
        }
        v.check_range("x_m", self.x_m, -1e5, 1e5);
        v.check_range("y_m", self.y_m, -1e5, 1e5);
        v.check_range("heading_deg", self.heading_deg, -360.0, 360.0);
        v.check_range("speed_kmh", self.speed_kmh, 0.0, 60.0);
        v.check_range("width_m", self.width_m, 0.05, 5.0);
        v.check_range("length_m", self.length_m, 0.05, 20.0);
        v.check_range("prediction_horizon_s", self.prediction_horizon_s, 0.0, 60.0);
        v.finish()
    }

    pub fn initial_state(&self) -> VruState {
        VruState {
            pose: Pose::new(self.x_m, self.y_m, self.heading_deg.to_radians()),
            speed_mps: reasonable_base::geom::kmh_to_mps(self.speed_kmh),
        }
    }
}

/// The VRU at one instant: rear-wheel pose and speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VruState {
    pub pose: Pose,
    pub speed_mps: f64,
}

impl VruState {
    pub fn velocity_mps(&self) -> Vec2 {
        self.pose.forward() * self.speed_mps
    }

    /// Constant-velocity prediction `dt_s` ahead. The world places the VRU with this from
    /// its initial state at the current time (no accumulated rounding), so prediction and
    /// simulation agree.
    pub fn predicted(&self, dt_s: f64) -> VruState {
        let d = self.velocity_mps() * dt_s;
        VruState {
            pose: Pose::new(
                self.pose.x_m + d.x,
                self.pose.y_m + d.y,
                self.pose.heading_rad,
            ),
            speed_mps: self.speed_mps,
        }
    }

    /// Corners of the body box: rear-right, rear-left, front-left, front-right.
    pub fn corners(&self, width_m: f64, length_m: f64) -> [Point; 4] {
        let p = &self.pose;
        let half_w = width_m / 2.0;
        [
            p.pos_in_world(0.0, -half_w),
            p.pos_in_world(0.0, half_w),
            p.pos_in_world(length_m, half_w),
            p.pos_in_world(length_m, -half_w),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cyclist_moves_at_constant_velocity() {
        let s = VruSettings::default().initial_state();
        assert!((s.speed_mps - 1.388_888_9).abs() < 1e-6);
        let later = s.predicted(7.0);
        assert!((later.pose.y_m - (-12.3 + 7.0 * 5.0 / 3.6)).abs() < 1e-9);
        assert!((later.pose.x_m - 2.0).abs() < 1e-9);
    }

    #[test]
    fn body_box_extends_ahead_of_the_rear_wheel() {
        let s = VruSettings::default().initial_state();
        let c = s.corners(0.45, 1.64);
        let min_y = c.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let max_y = c.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        let min_x = c.iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
        assert!((min_y + 12.3).abs() < 1e-9 && (max_y + 12.3 - 1.64).abs() < 1e-9);
        assert!((min_x - 1.775).abs() < 1e-9);
    }
}
