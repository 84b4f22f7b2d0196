//! The other road users: cyclists, pedestrians, cars and static obstacles (a parked car, road
//! works). Each is a box with an id and a kind, moving on a script known in closed form:
//! constant velocity, a timed route of waypoints, or standing still. The world places every
//! agent at any time from its script (no accumulated rounding), and a prediction over a
//! horizon is the same function, so prediction and simulation agree.
//!
//! An agent's reference point is the middle of its box's rear edge (a cyclist's rear wheel);
//! the box extends `length_m` ahead of it along the heading.

use serde::{Deserialize, Serialize};

use crate::road::Road;
use reasonable_base::geom::{Point, Pose, Vec2, kmh_to_mps};
use reasonable_base::settings::{SettingError, Validator};

/// What an agent is. Vulnerable road users (cyclists, pedestrians) are what the paper's VRU
/// stakeholder speaks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentKind {
    Cyclist,
    Pedestrian,
    Car,
    /// Something that does not move by itself: a parked car, road works.
    Obstacle,
}

impl AgentKind {
    pub const ALL: [AgentKind; 4] = [
        AgentKind::Cyclist,
        AgentKind::Pedestrian,
        AgentKind::Car,
        AgentKind::Obstacle,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            AgentKind::Cyclist => "cyclist",
            AgentKind::Pedestrian => "pedestrian",
            AgentKind::Car => "car",
            AgentKind::Obstacle => "obstacle",
        }
    }

    /// A cyclist or a pedestrian.
    pub fn is_vulnerable(self) -> bool {
        matches!(self, AgentKind::Cyclist | AgentKind::Pedestrian)
    }

    /// The body box when a scenario gives none, `(width, length)` in metres: the paper's
    /// cyclist; a pedestrian's shoulders and stride; a mid-size car (also a parked one).
    pub fn default_size_m(self) -> (f64, f64) {
        match self {
            AgentKind::Cyclist => (0.45, 1.64),
            AgentKind::Pedestrian => (0.5, 0.5),
            AgentKind::Car | AgentKind::Obstacle => (1.8, 4.5),
        }
    }
}

/// How an agent moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionKind {
    /// Straight ahead at the initial speed, for ever.
    #[default]
    ConstantVelocity,
    /// Through `route`'s waypoints in order, then standing at the last one.
    Route,
    /// Standing at its initial pose.
    Static,
}

/// A point of a route: where, and either when the agent is there or how fast it goes there
/// from the previous point. The same place twice with a later time is a wait.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    pub x_m: f64,
    pub y_m: f64,
    /// Time of arrival since the run's start, s.
    #[serde(default)]
    pub t_s: Option<f64>,
    /// Speed from the previous point, km/h (instead of `t_s`).
    #[serde(default)]
    pub speed_kmh: Option<f64>,
}

/// One agent of a scenario. Defaults: the paper's cyclist, 9.7 m ahead of the ego.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentSettings {
    /// Names the agent in records and explanations; unique in a scenario.
    pub id: String,
    pub kind: AgentKind,
    /// Initial reference point (the middle of the box's rear edge), m.
    pub x_m: f64,
    pub y_m: f64,
    /// Initial heading, degrees (90 = along +y, with the ego's traffic; -90 = oncoming;
    /// 0 or 180 = crossing).
    pub heading_deg: f64,
    /// Speed for `constant_velocity`, km/h.
    pub speed_kmh: f64,
    /// Body box, m; by default the kind's ([`AgentKind::default_size_m`]).
    pub width_m: Option<f64>,
    pub length_m: Option<f64>,
    pub motion: MotionKind,
    /// The waypoints of a `route`, after the initial point.
    pub route: Vec<Waypoint>,
    /// How far ahead the planner and the follower know the agent's motion, s.
    pub prediction_horizon_s: f64,
}

impl Default for AgentSettings {
    fn default() -> Self {
        Self {
            id: "c1".to_owned(),
            kind: AgentKind::Cyclist,
            x_m: 2.0,
            y_m: -12.3,
            heading_deg: 90.0,
            speed_kmh: 5.0,
            width_m: None,
            length_m: None,
            motion: MotionKind::ConstantVelocity,
            route: Vec::new(),
            prediction_horizon_s: 7.0,
        }
    }
}

/// The most waypoints a route may have.
pub const MAX_WAYPOINTS: usize = 100;

impl AgentSettings {
    /// Every problem, keys relative to this agent (`x_m`, `route[2].t_s`, ...).
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        let valid_id = !self.id.is_empty()
            && self.id.len() <= 32
            && self
                .id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !valid_id {
            v.push(
                SettingError::new("id", format!("`{}` is not an agent id", self.id))
                    .with_allowed("1 to 32 letters, digits, `_` or `-`"),
            );
        }
        v.check_range("x_m", self.x_m, -1e5, 1e5);
        v.check_range("y_m", self.y_m, -1e5, 1e5);
        v.check_range("heading_deg", self.heading_deg, -360.0, 360.0);
        v.check_range("speed_kmh", self.speed_kmh, 0.0, 200.0);
        if let Some(w) = self.width_m {
            v.check_range("width_m", w, 0.05, 5.0);
        }
        if let Some(l) = self.length_m {
            v.check_range("length_m", l, 0.05, 25.0);
        }
        v.check_range("prediction_horizon_s", self.prediction_horizon_s, 0.0, 60.0);
        match self.motion {
            MotionKind::Route => {
                v.check_count("route", self.route.len(), 1, MAX_WAYPOINTS);
                self.validate_route(&mut v);
            }
            _ if !self.route.is_empty() => v.push(
                SettingError::new("route", "a route is given but the motion is not `route`")
                    .with_allowed("motion = \"route\", or no route"),
            ),
            _ => {}
        }
        if self.kind == AgentKind::Obstacle && self.moves() {
            v.push(
                SettingError::new("motion", "an obstacle does not move")
                    .with_allowed("motion = \"static\", or speed_kmh = 0"),
            );
        }
        v.finish()
    }

    fn moves(&self) -> bool {
        match self.motion {
            MotionKind::ConstantVelocity => self.speed_kmh > 0.0,
            MotionKind::Route => true,
            MotionKind::Static => false,
        }
    }

    fn validate_route(&self, v: &mut Validator) {
        let (mut x, mut y, mut t) = (self.x_m, self.y_m, 0.0_f64);
        for (i, w) in self.route.iter().enumerate() {
            let key = |k: &str| format!("route[{i}].{k}");
            v.check_range(&key("x_m"), w.x_m, -1e5, 1e5);
            v.check_range(&key("y_m"), w.y_m, -1e5, 1e5);
            let dist = (w.x_m - x).hypot(w.y_m - y);
            match (w.t_s, w.speed_kmh) {
                (Some(at), None) => {
                    if !(at.is_finite() && at > t && at <= 3600.0) {
                        v.push(
                            SettingError::new(key("t_s"), format!("{at} is not after {t}"))
                                .with_allowed(format!("a time after {t} s, at most 3600 s")),
                        );
                    } else {
                        t = at;
                    }
                }
                (None, Some(kmh)) => {
                    if !(kmh.is_finite() && kmh > 0.0 && kmh <= 200.0) {
                        v.push(
                            SettingError::new(key("speed_kmh"), format!("{kmh} is not a speed"))
                                .with_allowed("more than 0, at most 200 km/h"),
                        );
                    } else if dist == 0.0 {
                        v.push(
                            SettingError::new(
                                key("speed_kmh"),
                                "the waypoint is where the agent already is",
                            )
                            .with_allowed("a wait: give `t_s` instead"),
                        );
                    } else {
                        t += dist / kmh_to_mps(kmh);
                    }
                }
                _ => v.push(
                    SettingError::new(key("t_s"), "give either `t_s` or `speed_kmh`")
                        .with_allowed("exactly one of `t_s` (arrival time) and `speed_kmh`"),
                ),
            }
            (x, y) = (w.x_m, w.y_m);
        }
    }

    /// The agent of these (valid) settings.
    pub fn agent(&self) -> Agent {
        let (w, l) = self.kind.default_size_m();
        let heading_rad = self.heading_deg.to_radians();
        let start = Pose::new(self.x_m, self.y_m, heading_rad);
        let motion = match self.motion {
            MotionKind::ConstantVelocity => Motion::ConstantVelocity(AgentState {
                pose: start,
                speed_mps: kmh_to_mps(self.speed_kmh),
            }),
            MotionKind::Static => Motion::ConstantVelocity(AgentState {
                pose: start,
                speed_mps: 0.0,
            }),
            MotionKind::Route => Motion::Route(self.knots(start)),
        };
        Agent {
            id: self.id.clone(),
            kind: self.kind,
            width_m: self.width_m.unwrap_or(w),
            length_m: self.length_m.unwrap_or(l),
            motion,
            prediction_horizon_s: self.prediction_horizon_s,
        }
    }

    /// The route as timed knots from the start; each knot's heading is that of the segment
    /// ending at it (a wait keeps the heading it had).
    fn knots(&self, start: Pose) -> Vec<Knot> {
        let mut knots = vec![Knot {
            t_s: 0.0,
            x_m: start.x_m,
            y_m: start.y_m,
            heading_rad: start.heading_rad,
        }];
        for w in &self.route {
            let last = knots[knots.len() - 1];
            let (dx, dy) = (w.x_m - last.x_m, w.y_m - last.y_m);
            let dist = dx.hypot(dy);
            let t_s = match (w.t_s, w.speed_kmh) {
                (Some(t), _) => t,
                (None, Some(kmh)) => last.t_s + dist / kmh_to_mps(kmh),
                (None, None) => last.t_s,
            };
            let heading_rad = if dist > 0.0 {
                dy.atan2(dx)
            } else {
                last.heading_rad
            };
            knots.push(Knot {
                t_s,
                x_m: w.x_m,
                y_m: w.y_m,
                heading_rad,
            });
        }
        knots
    }
}

/// How an agent is headed relative to a straight road along +y (the ego's traffic).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Travel {
    /// Within 45° of +y: with the ego's traffic.
    WithTraffic,
    /// Within 45° of -y.
    Oncoming,
    /// Across the road.
    Crossing,
}

/// An agent at one instant: reference-point pose and speed along its heading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    pub pose: Pose,
    pub speed_mps: f64,
}

impl AgentState {
    /// Its heading relative to the road where it is (by heading alone, so a parked car has
    /// one too).
    pub fn travel_on(&self, road: &Road) -> Travel {
        // The heading's component along the road's direction.
        let along = road
            .centre_line()
            .project_pose(&self.pose)
            .heading_rad
            .cos();
        if along > std::f64::consts::FRAC_1_SQRT_2 {
            Travel::WithTraffic
        } else if along < -std::f64::consts::FRAC_1_SQRT_2 {
            Travel::Oncoming
        } else {
            Travel::Crossing
        }
    }

    pub fn velocity_mps(&self) -> Vec2 {
        self.pose.forward() * self.speed_mps
    }

    /// Constant-velocity extrapolation `dt_s` ahead.
    pub fn predicted(&self, dt_s: f64) -> AgentState {
        let d = self.velocity_mps() * dt_s;
        AgentState {
            pose: Pose::new(
                self.pose.x_m + d.x,
                self.pose.y_m + d.y,
                self.pose.heading_rad,
            ),
            speed_mps: self.speed_mps,
        }
    }

    /// Corners of a `width_m` × `length_m` box ahead of the reference point: rear-right,
    /// rear-left, front-left, front-right.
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

/// A timed point of a route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Knot {
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    /// The heading of the segment ending here.
    pub heading_rad: f64,
}

/// An agent's script, in closed form.
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    /// From this state, straight on at its speed (0: standing).
    ConstantVelocity(AgentState),
    /// Through the knots, linearly between them, then standing at the last.
    Route(Vec<Knot>),
    /// A constant velocity with random changes of speed and heading ([`Agent::wander`]):
    /// the knots are where the agent truly goes (then on at the last piece's velocity); nobody
    /// knows them in advance, so a prediction extrapolates the state seen now at constant
    /// velocity, as for [`Motion::ConstantVelocity`].
    Perturbed(Vec<Knot>),
}

/// On the straight piece from knot `a` to knot `b` at `t_s` (extrapolated past `b`), at the
/// piece's speed and heading.
fn between(a: Knot, b: Knot, t_s: f64) -> AgentState {
    let f = (t_s - a.t_s) / (b.t_s - a.t_s);
    let (dx, dy) = (b.x_m - a.x_m, b.y_m - a.y_m);
    AgentState {
        pose: Pose::new(a.x_m + dx * f, a.y_m + dy * f, b.heading_rad),
        speed_mps: dx.hypot(dy) / (b.t_s - a.t_s),
    }
}

impl Motion {
    /// Where the script puts the agent at `t_s` (≥ 0).
    pub fn state_at(&self, t_s: f64) -> AgentState {
        match self {
            Motion::ConstantVelocity(start) => start.predicted(t_s),
            Motion::Route(knots) => {
                let next = knots.iter().position(|k| k.t_s > t_s);
                match next {
                    // Still at (or, for t before the start, before) the first knot.
                    Some(0) => {
                        let k = knots[0];
                        AgentState {
                            pose: Pose::new(k.x_m, k.y_m, k.heading_rad),
                            speed_mps: 0.0,
                        }
                    }
                    Some(i) => between(knots[i - 1], knots[i], t_s),
                    None => {
                        let k = knots[knots.len() - 1];
                        AgentState {
                            pose: Pose::new(k.x_m, k.y_m, k.heading_rad),
                            speed_mps: 0.0,
                        }
                    }
                }
            }
            Motion::Perturbed(knots) => {
                // Binary search: a long run has thousands of changes.
                let i = knots
                    .partition_point(|k| k.t_s <= t_s)
                    .clamp(1, knots.len() - 1);
                between(knots[i - 1], knots[i], t_s)
            }
        }
    }

    /// The straight-line pieces of the script from `from_s` on, each `(t_start, t_end, the
    /// state at t_start)`, moving at constant velocity (the last one open-ended). What the
    /// planner needs to know the agent as moving boxes.
    pub fn pieces(&self, from_s: f64) -> Vec<(f64, f64, AgentState)> {
        match self {
            Motion::ConstantVelocity(_) | Motion::Perturbed(_) => {
                vec![(from_s, f64::INFINITY, self.state_at(from_s))]
            }
            Motion::Route(knots) => {
                let mut out = Vec::new();
                let mut t = from_s;
                for k in knots.iter().filter(|k| k.t_s > from_s) {
                    out.push((t, k.t_s, self.state_at(t)));
                    t = k.t_s;
                }
                out.push((t, f64::INFINITY, self.state_at(t)));
                out
            }
        }
    }
}

/// The bounds of random changes of an agent's motion ([`Agent::wander`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wander {
    /// Each change draws a speed uniformly within ± this of the declared one (never below
    /// 0), m/s.
    pub speed_change_mps: f64,
    /// Each change draws a heading uniformly within ± this of the declared one, rad.
    pub heading_jitter_rad: f64,
    /// The time between changes is drawn uniformly from 0.5 to 1.5 times this, s.
    pub mean_interval_s: f64,
}

/// A road user other than the ego.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    pub id: String,
    pub kind: AgentKind,
    pub width_m: f64,
    pub length_m: f64,
    pub motion: Motion,
    pub prediction_horizon_s: f64,
}

impl Agent {
    pub fn state_at(&self, t_s: f64) -> AgentState {
        self.motion.state_at(t_s)
    }

    /// Where the agent will be `ahead_s` after `now_s`, when it is at `now` then. A
    /// constant-velocity agent is extrapolated from `now` (the same arithmetic the world
    /// used to place it); a route is read from its script.
    pub fn predicted(&self, now: &AgentState, now_s: f64, ahead_s: f64) -> AgentState {
        match &self.motion {
            Motion::ConstantVelocity(_) | Motion::Perturbed(_) => now.predicted(ahead_s),
            Motion::Route(_) => self.motion.state_at(now_s + ahead_s),
        }
    }

    /// Gives a moving constant-velocity agent random changes of speed and heading from `t =
    /// 0` to at least `until_s` (a [`Motion::Perturbed`]); any other agent is left as it is
    /// (returns whether it changed). `uniform` draws numbers in [0, 1); three per change, so
    /// that the draws of one change never shift those of the next.
    ///
    /// An agent heading along the road (either way) whose body starts inside a lane keeps its body in
    /// that lane: a heading that would take it out is mirrored about the declared one, or
    /// else the declared heading is kept (which always stays in: every knot is checked with
    /// the body upright as well). A crossing agent is not held to a lane.
    pub fn wander(
        &mut self,
        changes: &Wander,
        road: &Road,
        until_s: f64,
        mut uniform: impl FnMut() -> f64,
    ) -> bool {
        let Motion::ConstantVelocity(start) = self.motion else {
            return false;
        };
        if start.speed_mps <= 0.0 {
            return false;
        }
        let (w, l) = (self.width_m, self.length_m);
        let inside = |lane: (f64, f64), pose: Pose| {
            AgentState {
                pose,
                speed_mps: 0.0,
            }
            .corners(w, l)
            .iter()
            .map(|&c| road.offset_from_centre_m(c))
            .all(|offset_m| offset_m >= lane.0 && offset_m <= lane.1)
        };
        // Held to its lane only when the declared motion keeps to it: along the road.
        let along_road = road
            .centre_line()
            .project_pose(&start.pose)
            .heading_rad
            .sin()
            .abs()
            < 1e-9;
        let lane = match start.travel_on(road) {
            Travel::Crossing => None,
            _ if !along_road => None,
            _ => road
                .lane_offsets_m(road.lane_index(start.pose.position()))
                .filter(|&lane| inside(lane, start.pose)),
        };
        let h0 = start.pose.heading_rad;
        let mut knots = vec![Knot {
            t_s: 0.0,
            x_m: start.pose.x_m,
            y_m: start.pose.y_m,
            heading_rad: h0,
        }];
        let (mut t_s, mut x_m, mut y_m) = (0.0, start.pose.x_m, start.pose.y_m);
        while t_s <= until_s {
            let dt_s = changes.mean_interval_s * (0.5 + uniform());
            let speed_mps =
                (start.speed_mps + changes.speed_change_mps * (2.0 * uniform() - 1.0)).max(0.0);
            let offset_rad = changes.heading_jitter_rad * (2.0 * uniform() - 1.0);
            let end = |h: f64| {
                let d = speed_mps * dt_s;
                (x_m + d * h.cos(), y_m + d * h.sin())
            };
            let fits = |h: f64| {
                let Some(lane) = lane else { return true };
                let (ex, ey) = end(h);
                inside(lane, Pose::new(x_m, y_m, h))
                    && inside(lane, Pose::new(ex, ey, h))
                    && inside(lane, Pose::new(ex, ey, h0))
            };
            let heading_rad = [h0 + offset_rad, h0 - offset_rad]
                .into_iter()
                .find(|&h| fits(h))
                .unwrap_or(h0);
            t_s += dt_s;
            (x_m, y_m) = end(heading_rad);
            knots.push(Knot {
                t_s,
                x_m,
                y_m,
                heading_rad,
            });
        }
        self.motion = Motion::Perturbed(knots);
        true
    }

    pub fn corners(&self, state: &AgentState) -> [Point; 4] {
        state.corners(self.width_m, self.length_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_agent_is_the_papers_cyclist_at_constant_velocity() {
        let a = AgentSettings::default().agent();
        assert_eq!((a.width_m, a.length_m), (0.45, 1.64));
        let s = a.state_at(0.0);
        assert!((s.speed_mps - 1.388_888_9).abs() < 1e-6);
        let later = a.state_at(7.0);
        assert!((later.pose.y_m - (-12.3 + 7.0 * 5.0 / 3.6)).abs() < 1e-9);
        assert!((later.pose.x_m - 2.0).abs() < 1e-9);
        let c = a.corners(&s);
        let min_y = c.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let max_y = c.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        let min_x = c.iter().map(|p| p.x).fold(f64::INFINITY, f64::min);
        assert!((min_y + 12.3).abs() < 1e-9 && (max_y + 12.3 - 1.64).abs() < 1e-9);
        assert!((min_x - 1.775).abs() < 1e-9);
    }

    #[test]
    fn a_pedestrian_waits_at_the_kerb_then_crosses() {
        // On the pavement at x = 5, waits until 3 s, then crosses to x = -5 at 5 km/h.
        let settings = AgentSettings {
            id: "p1".into(),
            kind: AgentKind::Pedestrian,
            x_m: 5.0,
            y_m: 0.0,
            heading_deg: 180.0,
            motion: MotionKind::Route,
            route: vec![
                Waypoint {
                    x_m: 5.0,
                    y_m: 0.0,
                    t_s: Some(3.0),
                    speed_kmh: None,
                },
                Waypoint {
                    x_m: -5.0,
                    y_m: 0.0,
                    t_s: None,
                    speed_kmh: Some(5.0),
                },
            ],
            ..AgentSettings::default()
        };
        assert_eq!(settings.validate(), Ok(()));
        let p = settings.agent();
        assert_eq!(p.state_at(2.0).pose.x_m, 5.0);
        assert_eq!(p.state_at(2.0).speed_mps, 0.0);
        // 10 m at 5 km/h: 7.2 s after the wait.
        let mid = p.state_at(3.0 + 3.6);
        assert!((mid.pose.x_m - 0.0).abs() < 1e-9, "{mid:?}");
        assert!((mid.speed_mps - 5.0 / 3.6).abs() < 1e-12);
        assert!((mid.pose.heading_rad - std::f64::consts::PI).abs() < 1e-12);
        let done = p.state_at(20.0);
        assert_eq!((done.pose.x_m, done.speed_mps), (-5.0, 0.0));
        let pieces = p.motion.pieces(1.0);
        assert_eq!(pieces.len(), 3);
        assert_eq!((pieces[0].0, pieces[0].1), (1.0, 3.0));
        assert_eq!(pieces[0].2.speed_mps, 0.0);
        assert!((pieces[1].1 - 10.2).abs() < 1e-12);
    }

    #[test]
    fn a_wandering_cyclist_keeps_to_its_speed_bounds_and_its_lane() {
        let road = Road::new(crate::road::RoadSettings::default());
        let mut a = AgentSettings::default().agent();
        let changes = Wander {
            speed_change_mps: 1.0,
            heading_jitter_rad: 20_f64.to_radians(),
            mean_interval_s: 1.0,
        };
        // Draws (interval, speed, heading) that always ask for the largest heading change to
        // the left (0.999: about +20° from 90°, towards -x) and alternate the speed's
        // extremes: the cyclist is pushed against its lane's edge all run long.
        let mut i = 0_usize;
        let draws = [0.5, 0.999, 0.999, 0.5, 0.0, 0.999];
        assert!(a.wander(&changes, &road, 60.0, || {
            i += 1;
            draws[(i - 1) % draws.len()]
        }));
        let Motion::Perturbed(knots) = &a.motion else {
            panic!("perturbed")
        };
        assert!(knots.last().expect("knots").t_s > 60.0);
        let v0 = 5.0 / 3.6;
        let mut mirrored = 0;
        for step in 0..=600 {
            let t = f64::from(step) * 0.1;
            let s = a.state_at(t);
            assert!(
                (s.speed_mps - v0).abs() <= 1.0 + 1e-9,
                "{} m/s at {t} s",
                s.speed_mps
            );
            for c in a.corners(&s) {
                assert!((0.0..=4.0).contains(&c.x), "corner at {} m at {t} s", c.x);
            }
            if s.pose.heading_rad < 89_f64.to_radians() {
                mirrored += 1;
            }
            // Continuous: a tenth of a second later it is at most 0.1 s x 2.4 m/s away.
            let later = a.state_at(t + 0.1);
            let moved = (later.pose.x_m - s.pose.x_m).hypot(later.pose.y_m - s.pose.y_m);
            assert!(moved <= 0.1 * (v0 + 1.0) + 1e-9, "{moved} m at {t} s");
        }
        assert!(mirrored > 0, "the edge turned the heading back");
        // Nobody knows the changes in advance: a prediction goes on at constant velocity.
        let now = a.state_at(10.0);
        let ahead = a.predicted(&now, 10.0, 2.0);
        assert_eq!(ahead, now.predicted(2.0));
        // A standing or scripted agent is left alone.
        let mut parked = AgentSettings {
            speed_kmh: 0.0,
            ..AgentSettings::default()
        }
        .agent();
        assert!(!parked.wander(&changes, &road, 60.0, || 0.5));
    }

    #[test]
    fn bad_agents_name_their_keys() {
        let bad = AgentSettings {
            id: "two words".into(),
            kind: AgentKind::Obstacle,
            speed_kmh: 10.0,
            motion: MotionKind::Route,
            route: vec![Waypoint {
                x_m: 2.0,
                y_m: 0.0,
                t_s: None,
                speed_kmh: None,
            }],
            ..AgentSettings::default()
        };
        let keys: Vec<String> = bad
            .validate()
            .expect_err("invalid")
            .into_iter()
            .map(|e| e.key)
            .collect();
        assert_eq!(keys, ["id", "route[0].t_s", "motion"]);
    }
}
