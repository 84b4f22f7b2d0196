//! The simulated world: time, the ego on its kinematic bicycle, the other road users (the
//! agents), the road, and the goal. [`World::step`] is deterministic: time is `step × dt`
//! (no accumulated rounding), every agent is placed from its script in closed form, the ego
//! is integrated by RK4.

use serde::{Deserialize, Serialize};

use crate::agent::{Agent, AgentSettings, AgentState};
use crate::road::Road;
use crate::vehicle::{BicycleModel, Input, Saturation, VehicleLimits, VehicleState};
use reasonable_base::body::VehicleGeometry;
use reasonable_base::geom::{Aabb, Point, Pose, convex_polygons_overlap, kmh_to_mps};
use reasonable_base::settings::{SettingError, Validator};

/// The goal: a pose and the region around it where the run may end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoalSettings {
    /// Goal pose of the ego's reference point (rear axle), m and degrees.
    pub x_m: f64,
    pub y_m: f64,
    pub heading_deg: f64,
    /// The goal region: a box of this size centred on the goal and aligned with its heading
    /// (the paper: the car's own 2.0 m x 3.5 m footprint), m.
    pub region_width_m: f64,
    pub region_length_m: f64,
    /// Allowed heading error at the goal, degrees (π/16 = 11.25°).
    pub heading_tolerance_deg: f64,
    /// The run ends once the ego is in the region at or below this speed, m/s.
    pub stop_speed_mps: f64,
}

impl Default for GoalSettings {
    fn default() -> Self {
        Self {
            x_m: 2.0,
            y_m: 22.0,
            heading_deg: 90.0,
            region_width_m: 2.0,
            region_length_m: 3.5,
            heading_tolerance_deg: 11.25,
            stop_speed_mps: 0.14,
        }
    }
}

impl GoalSettings {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("x_m", self.x_m, -1e5, 1e5);
        v.check_range("y_m", self.y_m, -1e5, 1e5);
        v.check_range("heading_deg", self.heading_deg, -360.0, 360.0);
        v.check_range("region_width_m", self.region_width_m, 0.1, 100.0);
        v.check_range("region_length_m", self.region_length_m, 0.1, 100.0);
        v.check_range(
            "heading_tolerance_deg",
            self.heading_tolerance_deg,
            0.0,
            180.0,
        );
        v.check_range("stop_speed_mps", self.stop_speed_mps, 0.0, 10.0);
        v.finish()
    }

    pub fn pose(&self) -> Pose {
        Pose::new(self.x_m, self.y_m, self.heading_deg.to_radians())
    }

    pub fn heading_tolerance_rad(&self) -> f64 {
        self.heading_tolerance_deg.to_radians()
    }

    /// Whether a reference-point pose lies in the goal region with an acceptable heading.
    pub fn contains(&self, pose: &Pose) -> bool {
        let goal = self.pose();
        let d = pose.position() - goal.position();
        d.dot(&goal.forward()).abs() <= self.region_length_m / 2.0
            && d.dot(&goal.left()).abs() <= self.region_width_m / 2.0
            && reasonable_base::geom::angle_diff(pose.heading_rad, goal.heading_rad).abs()
                <= self.heading_tolerance_rad()
    }

    /// The axis-aligned box around the region (exact when the goal heading is a multiple of
    /// 90°, as on a straight road).
    pub fn region_bounds(&self) -> Aabb {
        let goal = self.pose();
        let (hl, hw) = (self.region_length_m / 2.0, self.region_width_m / 2.0);
        let corners =
            [(hl, hw), (hl, -hw), (-hl, hw), (-hl, -hw)].map(|(f, l)| goal.pos_in_world(f, l));
        let xs = corners.map(|p| p.x);
        let ys = corners.map(|p| p.y);
        Aabb {
            min_x_m: xs.iter().copied().fold(f64::INFINITY, f64::min),
            max_x_m: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            min_y_m: ys.iter().copied().fold(f64::INFINITY, f64::min),
            max_y_m: ys.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// The ego: its initial state, its geometry and its limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EgoSettings {
    /// Initial reference point (rear axle), m.
    pub x_m: f64,
    pub y_m: f64,
    /// Initial heading, degrees (90 = along +y).
    pub heading_deg: f64,
    /// Initial speed, km/h. Paper: 5.
    pub speed_kmh: f64,
    pub vehicle: VehicleGeometry,
    pub limits: VehicleLimits,
}

impl Default for EgoSettings {
    fn default() -> Self {
        Self {
            x_m: 2.0,
            y_m: -22.0,
            heading_deg: 90.0,
            speed_kmh: 5.0,
            vehicle: VehicleGeometry::default(),
            limits: VehicleLimits::default(),
        }
    }
}

impl EgoSettings {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("x_m", self.x_m, -1e5, 1e5);
        v.check_range("y_m", self.y_m, -1e5, 1e5);
        v.check_range("heading_deg", self.heading_deg, -360.0, 360.0);
        v.check_range("speed_kmh", self.speed_kmh, -50.0, 200.0);
        v.extend_prefixed("vehicle", self.vehicle.validate().err().unwrap_or_default());
        v.extend_prefixed("limits", self.limits.validate().err().unwrap_or_default());
        v.finish()
    }

    pub fn initial_state(&self) -> VehicleState {
        VehicleState {
            x_m: self.x_m,
            y_m: self.y_m,
            heading_rad: self.heading_deg.to_radians(),
            speed_mps: kmh_to_mps(self.speed_kmh),
        }
    }
}

/// The world at one instant.
#[derive(Debug, Clone)]
pub struct World {
    pub road: Road,
    pub model: BicycleModel,
    pub dt_s: f64,
    /// Steps taken; the time is `step × dt_s`.
    pub step: u64,
    pub ego: VehicleState,
    /// The input applied during the last step (zero before the first).
    pub applied: Input,
    /// The input applied during the step before it (for the ego's jerk).
    pub previous_applied: Input,
    /// How long any part of the ego's body has been in the oncoming lane so far, s.
    pub oncoming_time_s: f64,
    /// The other road users, in the scenario's order.
    pub agents: Vec<Agent>,
    /// Where each agent is now (same order).
    pub agent_states: Vec<AgentState>,
}

impl World {
    pub fn new(
        road: Road,
        model: BicycleModel,
        ego: VehicleState,
        agents: Vec<Agent>,
        dt_s: f64,
    ) -> Self {
        let agent_states = agents.iter().map(|a| a.state_at(0.0)).collect();
        Self {
            road,
            model,
            dt_s,
            step: 0,
            ego,
            applied: Input::default(),
            previous_applied: Input::default(),
            oncoming_time_s: 0.0,
            agents,
            agent_states,
        }
    }

    /// `step × dt_s`, rounded to the nanosecond so that step 117 at 0.1 s reads 11.7, not
    /// 11.700000000000001 (the rounding is far below any time scale in the model).
    pub fn time_s(&self) -> f64 {
        (self.step as f64 * self.dt_s * 1e9).round() / 1e9
    }

    /// Applies `wanted` through the actuator limits for one step; returns what was clamped.
    pub fn step(&mut self, wanted: Input) -> Saturation {
        if self.in_oncoming_lane() {
            self.oncoming_time_s += self.dt_s;
        }
        let (input, saturation) = self.model.saturate(wanted, self.applied, self.dt_s);
        self.ego = self.model.step(&self.ego, input, self.dt_s);
        self.previous_applied = self.applied;
        self.applied = input;
        self.step += 1;
        let t_s = self.time_s();
        for (state, agent) in self.agent_states.iter_mut().zip(&self.agents) {
            *state = agent.state_at(t_s);
        }
        saturation
    }

    pub fn ego_corners(&self) -> [Point; 4] {
        self.model.body_corners(&self.ego)
    }

    /// Agent `i`'s body box now.
    pub fn agent_corners(&self, i: usize) -> [Point; 4] {
        self.agents[i].corners(&self.agent_states[i])
    }

    /// The first agent whose body the ego's touches or overlaps (the exact boxes, not the
    /// conservative circles).
    pub fn collided_agent(&self) -> Option<usize> {
        let ego = self.ego_corners();
        (0..self.agents.len()).find(|&i| convex_polygons_overlap(&ego, &self.agent_corners(i)))
    }

    pub fn collision(&self) -> bool {
        self.collided_agent().is_some()
    }

    /// Some corner of the ego's body is off the carriageway.
    pub fn off_road(&self) -> bool {
        self.ego_corners().iter().any(|&c| self.road.is_off_road(c))
    }

    /// Some part of the ego's body is over the centre line.
    pub fn in_oncoming_lane(&self) -> bool {
        self.ego_corners()
            .iter()
            .any(|&c| self.road.offset_from_centre_m(c) < 0.0)
    }
}

impl World {
    /// The paper's experiment at its start (every setting at its default), for tests and
    /// benchmarks of the layers above.
    pub fn paper() -> World {
        let model = BicycleModel::new(VehicleGeometry::default(), VehicleLimits::default())
            .expect("the paper's vehicle is valid");
        World::new(
            Road::new(crate::road::RoadSettings::default()),
            model,
            EgoSettings::default().initial_state(),
            vec![AgentSettings::default().agent()],
            0.1,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_world() -> World {
        World::paper()
    }

    #[test]
    fn goal_region_is_the_cars_box_around_the_goal() {
        let goal = GoalSettings::default();
        let b = goal.region_bounds();
        assert!((b.min_x_m - 1.0).abs() < 1e-12 && (b.max_x_m - 3.0).abs() < 1e-12);
        assert!((b.min_y_m - 20.25).abs() < 1e-12 && (b.max_y_m - 23.75).abs() < 1e-12);
        let up = std::f64::consts::FRAC_PI_2;
        assert!(goal.contains(&Pose::new(2.9, 20.3, up + 0.19)));
        assert!(!goal.contains(&Pose::new(2.0, 20.2, up)));
        assert!(!goal.contains(&Pose::new(2.0, 22.0, up + 0.2)));
    }

    #[test]
    fn stepping_is_deterministic_and_moves_both_road_users() {
        let mut a = paper_world();
        let mut b = paper_world();
        for _ in 0..50 {
            a.step(Input {
                accel_mps2: 0.5,
                steer_rad: 0.01,
            });
            b.step(Input {
                accel_mps2: 0.5,
                steer_rad: 0.01,
            });
        }
        assert_eq!(a.ego, b.ego);
        assert!((a.time_s() - 5.0).abs() < 1e-12);
        assert!((a.agent_states[0].pose.y_m - (-12.3 + 5.0 * 5.0 / 3.6)).abs() < 1e-9);
        assert!(a.ego.y_m > -22.0 + 5.0 * 5.0 / 3.6);
    }

    #[test]
    fn collision_uses_the_exact_boxes() {
        let mut w = paper_world();
        assert!(!w.collision());
        // Front bumper 3.18 m ahead of the rear axle: touching at a 3.18 m gap.
        w.ego.y_m = w.agent_states[0].pose.y_m - 3.19;
        assert!(!w.collision());
        w.ego.y_m = w.agent_states[0].pose.y_m - 3.17;
        assert!(w.collision());
        assert!(!w.off_road());
        w.ego.x_m = 3.1;
        assert!(w.off_road());
    }
}
