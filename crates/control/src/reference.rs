//! The tracker's reference: where along the global path the ego should be at each of the
//! MPC's future steps, and the collision avoidance that makes the ego follow the VRU.
//!
//! Each step the builder projects the ego onto the path and lays out `horizon` reference
//! points with a speed profile that accelerates from the current speed towards the cruise
//! speed and brakes to a stop at the path's end or at a *stop point*. It also slows for
//! bends (`max_lateral_accel_mps2`): on a piece of the path of curvature
//! κ the reference is at most √(a / |κ|), and it brakes for the bend beforehand at
//! `decel_mps2`, so that a tracker that follows it turns at about `a` or less.
//!
//! A *hold* (the decision's `wait` candidate) brakes to a stop on the path as soon as the
//! planned deceleration allows, stays stopped for a while, then lets the path go on as before.
//!
//! Collision avoidance while following (the paper: "when the ego vehicle approaches the
//! cyclist and a potential collision risk arises, the controller ... reduc[es] the ego
//! vehicle's speed"): the nominal profile is checked `lookahead_s` ahead against every
//! agent's predicted motion, time step by time step. At the first predicted conflict (a
//! collision circle within its radius of an agent's box grown by the margins) the reference
//! is cut `cut_margin_m` before the conflict point. The stop point is latched: it may move
//! back (a nearer conflict) but not forward while a conflict is still predicted, and is
//! released once the prediction clears. The latch is what produces the paper's stop-and-go:
//! the ego brakes to the stop point, waits while the agent pulls away, then accelerates
//! again; a stop point that crept forward with the agent would instead settle into smooth
//! close following. The same holds for a pedestrian crossing the path: the ego stops before
//! the crossing and goes once it is clear.
//!
//! Oncoming traffic (a gap check): when the path ahead enters the oncoming lane, the nominal
//! profile is followed `oncoming_lookahead_s` ahead through it; if any oncoming agent's body
//! would come within `oncoming_clearance_m` of the ego's while any part of the ego is in the
//! oncoming lane, the reference is cut before the lane: the ego waits in its own lane for
//! the gap. Once in the oncoming lane it does not stop there.

use serde::{Deserialize, Serialize};

use crate::mpc::ReferencePoint;
use reasonable_base::geom::{
    Aabb, Point, convex_polygons_distance, distance_to_convex_polygon, kmh_to_mps,
};
use reasonable_base::settings::{SettingError, Validator, number_or_inf};
use reasonable_plan::Path;
use reasonable_sim::agent::{Agent, AgentState, Travel};
use reasonable_sim::road::Road;
use reasonable_sim::vehicle::{BicycleModel, VehicleState};
use reasonable_sim::world::World;

/// The speed profile laid along the path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeedProfileSettings {
    /// Desired speed along the path, km/h (also capped by the vehicle's limit).
    pub cruise_speed_kmh: f64,
    /// Acceleration of the reference from the current speed, m/s².
    pub accel_mps2: f64,
    /// Deceleration the reference plans to stop at a stop point or the path's end, m/s².
    pub decel_mps2: f64,
    /// The reference slows for bends so that `v² |κ|` stays at or under this, m/s²; `inf`
    /// (TOML `inf`, JSON `"inf"`): it keeps the cruise speed through them, as the paper's
    /// tracker does.
    #[serde(with = "number_or_inf")]
    pub max_lateral_accel_mps2: f64,
}

impl Default for SpeedProfileSettings {
    fn default() -> Self {
        Self {
            cruise_speed_kmh: 30.0,
            accel_mps2: 1.5,
            decel_mps2: 3.0,
            max_lateral_accel_mps2: 3.0,
        }
    }
}

impl SpeedProfileSettings {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("cruise_speed_kmh", self.cruise_speed_kmh, 0.1, 200.0);
        v.check_range("accel_mps2", self.accel_mps2, 0.05, 20.0);
        v.check_range("decel_mps2", self.decel_mps2, 0.05, 20.0);
        v.check_range_or_inf(
            "max_lateral_accel_mps2",
            self.max_lateral_accel_mps2,
            0.1,
            100.0,
        );
        v.finish()
    }
}

/// Collision avoidance while following the VRU.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FollowingSettings {
    /// Whether to check the reference against the VRU's prediction at all.
    pub enabled: bool,
    /// How far ahead the nominal profile is checked, s.
    pub lookahead_s: f64,
    /// Safety margin added ahead of and behind the VRU's box, m.
    pub longitudinal_margin_m: f64,
    /// Safety margin added beside the VRU's box, m.
    pub lateral_margin_m: f64,
    /// The reference is cut this far (along the path) before the conflict point, m.
    /// The authors cut about 3 m before.
    pub cut_margin_m: f64,
    /// How far ahead a path into the oncoming lane is checked against oncoming traffic, s.
    pub oncoming_lookahead_s: f64,
    /// The least distance between the ego's body and an oncoming agent's while the ego is in
    /// the oncoming lane, m; a smaller gap is waited out in the own lane.
    pub oncoming_clearance_m: f64,
}

impl Default for FollowingSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            lookahead_s: 2.0,
            longitudinal_margin_m: 6.0,
            lateral_margin_m: 0.0,
            cut_margin_m: 0.5,
            oncoming_lookahead_s: 8.0,
            oncoming_clearance_m: 30.0,
        }
    }
}

impl FollowingSettings {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("lookahead_s", self.lookahead_s, 0.0, 30.0);
        v.check_range(
            "longitudinal_margin_m",
            self.longitudinal_margin_m,
            0.0,
            50.0,
        );
        v.check_range("lateral_margin_m", self.lateral_margin_m, 0.0, 10.0);
        v.check_range("cut_margin_m", self.cut_margin_m, 0.0, 50.0);
        v.check_range("oncoming_lookahead_s", self.oncoming_lookahead_s, 0.0, 60.0);
        v.check_range(
            "oncoming_clearance_m",
            self.oncoming_clearance_m,
            0.0,
            500.0,
        );
        v.finish()
    }
}

/// An agent as the reference builder sees it: its script and where it is now.
#[derive(Debug, Clone, Copy)]
pub struct AgentView<'a> {
    pub agent: &'a Agent,
    /// The road it is on (its direction of travel is read against it).
    pub road: &'a Road,
    pub state: AgentState,
    /// The time now, s (scripts are read at now + ahead).
    pub now_s: f64,
    /// The path was planned around this agent's predicted occupancy (after a replan). Then
    /// the check uses the bare box, as the planner did, and the following margins do not
    /// apply: they keep the ego back on a path that ignores the agent, and would otherwise
    /// stop a planned pass alongside it.
    pub planned_around: bool,
}

impl<'a> AgentView<'a> {
    /// Every agent of `world` as it stands now.
    pub fn all_in(world: &'a World, planned_around: bool) -> Vec<AgentView<'a>> {
        let now_s = world.time_s();
        world
            .agents
            .iter()
            .zip(&world.agent_states)
            .map(|(agent, state)| AgentView {
                agent,
                road: &world.road,
                state: *state,
                now_s,
                planned_around,
            })
            .collect()
    }

    fn predicted(&self, ahead_s: f64) -> AgentState {
        self.agent.predicted(&self.state, self.now_s, ahead_s)
    }
}

/// What the reference builder needs of the road: the oncoming lanes.
#[derive(Debug, Clone, Copy)]
pub struct OncomingLanes(pub Aabb);

/// What the builder did this step (recorded per step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceInfo {
    /// The ego's projection onto the path, m of arc length.
    pub progress_m: f64,
    /// Signed lateral distance of the ego from the path, m (positive to its left).
    pub lateral_error_m: f64,
    /// Where the reference stops, m of arc length (the path's end unless cut).
    pub stop_at_m: f64,
    /// A conflict with an agent (following, crossing, or an oncoming gap too small) was
    /// predicted this step.
    pub conflict_predicted: bool,
    /// Time ahead of the predicted conflict, s (when predicted).
    pub conflict_in_s: Option<f64>,
    /// Which agent (index into the views given), when a conflict was predicted.
    pub conflict_with: Option<usize>,
    /// The conflict is an oncoming agent: the ego waits for a gap before the oncoming lane.
    pub waiting_for_gap: bool,
}

/// Builds the MPC reference each step; keeps the progress hint and the latched stop point.
#[derive(Debug, Clone)]
pub struct ReferenceBuilder {
    profile: SpeedProfileSettings,
    following: FollowingSettings,
    cruise_mps: f64,
    progress_hint_m: Option<f64>,
    latched_stop_m: Option<f64>,
    hold: Option<Hold>,
}

/// A stop on the path for a while (see [`ReferenceBuilder::hold`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Hold {
    /// Where it stops, m of arc length: fixed at the first step of the hold.
    stop_at_m: Option<f64>,
    /// How much longer it stays stopped once stopped, s.
    remaining_s: f64,
}

/// Below this speed the ego counts as stopped for a hold, m/s.
const HOLD_STOPPED_MPS: f64 = 0.1;

impl ReferenceBuilder {
    /// `speed_max_mps` caps the cruise speed (the vehicle's limit).
    pub fn new(
        profile: SpeedProfileSettings,
        following: FollowingSettings,
        speed_max_mps: f64,
    ) -> Result<Self, Vec<SettingError>> {
        let mut v = Validator::new();
        v.extend_prefixed(
            "speed_profile",
            profile.validate().err().unwrap_or_default(),
        );
        v.extend_prefixed("following", following.validate().err().unwrap_or_default());
        v.finish()?;
        let cruise_mps = kmh_to_mps(profile.cruise_speed_kmh).min(speed_max_mps);
        Ok(Self {
            profile,
            following,
            cruise_mps,
            progress_hint_m: None,
            latched_stop_m: None,
            hold: None,
        })
    }

    /// Forgets progress and the stop latch (after a new path); a hold stays.
    pub fn reset(&mut self) {
        self.progress_hint_m = None;
        self.latched_stop_m = None;
    }

    /// From the next step: brake to a stop on the path as soon as `decel_mps2` allows, stay
    /// stopped for `wait_s` (counted from standstill, one `dt_s` per [`Self::build`]), then
    /// go on. Nearer stops (a conflict, the path's end) still win.
    pub fn hold(&mut self, wait_s: f64) {
        self.hold = Some(Hold {
            stop_at_m: None,
            remaining_s: wait_s.max(0.0),
        });
    }

    /// Whether a hold is under way.
    pub fn holding(&self) -> bool {
        self.hold.is_some()
    }

    /// Writes `out.len()` reference points (for predicted states 1..=N, `dt_s` apart).
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        &mut self,
        path: &Path,
        ego: &VehicleState,
        model: &BicycleModel,
        agents: &[AgentView<'_>],
        oncoming: &OncomingLanes,
        dt_s: f64,
        out: &mut [ReferencePoint],
    ) -> ReferenceInfo {
        let projection = path.project(ego.pose().position(), self.progress_hint_m);
        let s0 = projection.s_m;
        self.progress_hint_m = Some(s0);
        let v0 = ego.speed_mps.max(0.0);
        let path_end_m = path.length_m();

        let (conflict, waiting_for_gap) = if self.following.enabled {
            let ahead = self.first_conflict(path, s0, v0, model, agents, dt_s);
            let gap = self.oncoming_conflict(path, ego, s0, v0, model, agents, oncoming, dt_s);
            // The nearer stop wins.
            match (ahead, gap) {
                (Some(a), Some(g)) if g.0 < a.0 => (Some(g), true),
                (Some(a), _) => (Some(a), false),
                (None, Some(g)) => (Some(g), true),
                (None, None) => (None, false),
            }
        } else {
            (None, false)
        };
        match conflict {
            Some((conflict_s_m, _, _)) => {
                let cut = (conflict_s_m - self.following.cut_margin_m).max(0.0);
                self.latched_stop_m = Some(self.latched_stop_m.map_or(cut, |s| s.min(cut)));
            }
            None => self.latched_stop_m = None,
        }
        let mut stop_at_m = self
            .latched_stop_m
            .map_or(path_end_m, |s| s.min(path_end_m));
        if let Some(hold) = &mut self.hold {
            let at = *hold
                .stop_at_m
                .get_or_insert(s0 + v0 * v0 / (2.0 * self.profile.decel_mps2));
            stop_at_m = stop_at_m.min(at);
            if v0 < HOLD_STOPPED_MPS {
                hold.remaining_s -= dt_s;
            }
            if hold.remaining_s <= 0.0 {
                self.hold = None;
            }
        }

        let (mut s, mut v) = (s0, v0);
        for point in out.iter_mut() {
            v = self.next_speed(path, s, v, stop_at_m, dt_s);
            s = if s < stop_at_m {
                (s + v * dt_s).min(stop_at_m)
            } else {
                s
            };
            if s >= stop_at_m {
                v = 0.0;
            }
            let p = path.sample_at(s);
            *point = ReferencePoint {
                x_m: p.x_m,
                y_m: p.y_m,
                heading_rad: p.heading_rad,
                speed_mps: v,
            };
        }
        ReferenceInfo {
            progress_m: s0,
            lateral_error_m: projection.lateral_error_m,
            stop_at_m,
            conflict_predicted: conflict.is_some(),
            conflict_in_s: conflict.map(|(_, t, _)| t),
            conflict_with: conflict.map(|(_, _, i)| i),
            waiting_for_gap,
        }
    }

    /// The profile's speed one step on from `s_m`: accelerate towards cruise, but no faster
    /// than allows stopping by `stop_at_m`, or taking the bends ahead, at the planned
    /// deceleration.
    fn next_speed(&self, path: &Path, s_m: f64, v_mps: f64, stop_at_m: f64, dt_s: f64) -> f64 {
        let decel = self.profile.decel_mps2;
        let stoppable = (2.0 * decel * (stop_at_m - s_m).max(0.0)).sqrt();
        let v = (v_mps + self.profile.accel_mps2 * dt_s)
            .min(self.cruise_mps)
            .min(stoppable);
        let a = self.profile.max_lateral_accel_mps2;
        if a.is_finite() {
            // Where this speed is held: the step's end (the limit only falls towards a bend,
            // so a slower speed, which ends the step nearer, keeps to it as well).
            v.min(bend_speed_mps(
                path,
                s_m + v * dt_s,
                a,
                decel,
                self.cruise_mps,
            ))
        } else {
            v
        }
    }

    /// The first time step of the nominal (uncut) profile at which the ego would be in
    /// conflict with an agent ahead of it: `(arc length, time ahead, agent)`.
    fn first_conflict(
        &self,
        path: &Path,
        s0_m: f64,
        v0_mps: f64,
        model: &BicycleModel,
        agents: &[AgentView<'_>],
        dt_s: f64,
    ) -> Option<(f64, f64, usize)> {
        if agents.is_empty() {
            return None;
        }
        let steps = (self.following.lookahead_s / dt_s).round() as usize;
        let path_end_m = path.length_m();
        let (mut s, mut v) = (s0_m, v0_mps);
        for k in 1..=steps {
            v = self.next_speed(path, s, v, path_end_m, dt_s);
            s = (s + v * dt_s).min(path_end_m);
            let t_ahead_s = k as f64 * dt_s;
            let p = path.sample_at(s);
            let ego = VehicleState {
                x_m: p.x_m,
                y_m: p.y_m,
                heading_rad: p.heading_rad,
                speed_mps: v,
            };
            let circles = model.collision_circles(&ego);
            for (i, view) in agents.iter().enumerate() {
                let then = view.predicted(t_ahead_s);
                // Only an agent ahead of the ego is one it could run into; one beside or
                // behind is left to the planner.
                let ahead_m =
                    (then.pose.position() - ego.pose().position()).dot(&ego.pose().forward());
                if ahead_m <= 0.0 {
                    continue;
                }
                let grown = grown_box(&then, view, &self.following);
                if circles
                    .centres()
                    .iter()
                    .any(|&c| distance_to_convex_polygon(c, &grown) < circles.radius_m)
                {
                    return Some((s, t_ahead_s, i));
                }
            }
        }
        None
    }

    /// A path into the oncoming lane with oncoming traffic too close while the ego would be
    /// there: `(arc length of the lane's entry, time ahead of the meeting, agent)`. `None`
    /// when the ego is already in the oncoming lane (it does not stop there) or no oncoming
    /// agent is near.
    #[allow(clippy::too_many_arguments)]
    fn oncoming_conflict(
        &self,
        path: &Path,
        ego: &VehicleState,
        s0_m: f64,
        v0_mps: f64,
        model: &BicycleModel,
        agents: &[AgentView<'_>],
        oncoming: &OncomingLanes,
        dt_s: f64,
    ) -> Option<(f64, f64, usize)> {
        let geometry = model.geometry();
        let in_lane = |state: &VehicleState| {
            geometry.intrusion_depth_m(&state.pose(), &oncoming.0) > ONCOMING_TOLERANCE_M
        };
        let oncoming_agents: Vec<usize> = (0..agents.len())
            .filter(|&i| agents[i].state.travel_on(agents[i].road) == Travel::Oncoming)
            .collect();
        if oncoming_agents.is_empty() || in_lane(ego) {
            return None;
        }
        let steps = (self.following.oncoming_lookahead_s / dt_s).round() as usize;
        let path_end_m = path.length_m();
        let (mut s, mut v) = (s0_m, v0_mps);
        let mut entry_m = None;
        for k in 1..=steps {
            v = self.next_speed(path, s, v, path_end_m, dt_s);
            s = (s + v * dt_s).min(path_end_m);
            let p = path.sample_at(s);
            let state = VehicleState {
                x_m: p.x_m,
                y_m: p.y_m,
                heading_rad: p.heading_rad,
                speed_mps: v,
            };
            if !in_lane(&state) {
                if entry_m.is_some() {
                    // Back in its own lane: the pass is over.
                    return None;
                }
                continue;
            }
            let entry = *entry_m.get_or_insert(s);
            let body = geometry.body_corners(&state.pose());
            let t_ahead_s = k as f64 * dt_s;
            for &i in &oncoming_agents {
                let view = &agents[i];
                let then = view.predicted(t_ahead_s);
                let theirs = view.agent.corners(&then);
                if convex_polygons_distance(&body, &theirs) < self.following.oncoming_clearance_m {
                    return Some((entry, t_ahead_s, i));
                }
            }
            if s >= path_end_m {
                break;
            }
        }
        None
    }
}

/// The highest speed at `s_m` from which every bend of `path` within braking reach (from
/// `cruise_mps` at `decel_mps2`) can be entered at `v² |κ| <= max_lateral_accel_mps2`,
/// m/s: `min over bends ahead of √(a/|κ| + 2 d · distance to the bend)`, the bend under the
/// ego counting at distance 0.
fn bend_speed_mps(
    path: &Path,
    s_m: f64,
    max_lateral_accel_mps2: f64,
    decel_mps2: f64,
    cruise_mps: f64,
) -> f64 {
    let reach_m = cruise_mps * cruise_mps / (2.0 * decel_mps2);
    let segments = path.segments();
    let first = segments.partition_point(|seg| seg.start_s_m + seg.length_m <= s_m);
    segments[first..]
        .iter()
        .take_while(|seg| seg.start_s_m <= s_m + reach_m)
        .filter(|seg| seg.curvature_per_m.abs() > 1e-9)
        .map(|seg| {
            let ahead_m = (seg.start_s_m - s_m).max(0.0);
            (max_lateral_accel_mps2 / seg.curvature_per_m.abs() + 2.0 * decel_mps2 * ahead_m).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// A body over the centre line by less than this is not "in the oncoming lane", m (the
/// planner's own tolerance for the traffic-rule region).
const ONCOMING_TOLERANCE_M: f64 = 1e-6;

/// The agent's box at `state`, grown by the following margins unless the path was planned
/// around it: ahead of and behind it along the road by the longitudinal margin, beside it by
/// the lateral one. For an agent moving along the road (with the traffic or against it) that
/// is along its own heading; for one crossing it, along the road all the same.
fn grown_box(
    state: &AgentState,
    view: &AgentView<'_>,
    following: &FollowingSettings,
) -> [Point; 4] {
    let p = &state.pose;
    let (width_m, length_m) = (view.agent.width_m, view.agent.length_m);
    let (lateral_m, longitudinal_m) = if view.planned_around {
        (0.0, 0.0)
    } else {
        (following.lateral_margin_m, following.longitudinal_margin_m)
    };
    if state.travel_on(view.road) != Travel::Crossing || view.planned_around {
        let half_w = width_m / 2.0 + lateral_m;
        let back = -longitudinal_m;
        let front = length_m + longitudinal_m;
        return [
            p.pos_in_world(back, -half_w),
            p.pos_in_world(front, -half_w),
            p.pos_in_world(front, half_w),
            p.pos_in_world(back, half_w),
        ];
    }
    let corners = state.corners(width_m, length_m);
    let min_x = corners.iter().map(|c| c.x).fold(f64::INFINITY, f64::min) - lateral_m;
    let max_x = corners
        .iter()
        .map(|c| c.x)
        .fold(f64::NEG_INFINITY, f64::max)
        + lateral_m;
    let min_y = corners.iter().map(|c| c.y).fold(f64::INFINITY, f64::min) - longitudinal_m;
    let max_y = corners
        .iter()
        .map(|c| c.y)
        .fold(f64::NEG_INFINITY, f64::max)
        + longitudinal_m;
    [
        Point::new(min_x, min_y),
        Point::new(max_x, min_y),
        Point::new(max_x, max_y),
        Point::new(min_x, max_y),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use reasonable_base::body::VehicleGeometry;
    use reasonable_base::geom::Point;
    use reasonable_sim::agent::AgentSettings;
    use reasonable_sim::vehicle::VehicleLimits;

    const DT_S: f64 = 0.1;
    const N: usize = 13;

    fn model() -> BicycleModel {
        BicycleModel::new(VehicleGeometry::default(), VehicleLimits::default()).expect("paper car")
    }

    fn lane() -> Path {
        Path::straight(Point::new(2.0, -22.0), Point::new(2.0, 22.0), 0.25).expect("a path")
    }

    fn builder() -> ReferenceBuilder {
        ReferenceBuilder::new(
            SpeedProfileSettings::default(),
            FollowingSettings::default(),
            30.0 / 3.6,
        )
        .expect("valid settings")
    }

    fn ego(y_m: f64, speed_mps: f64) -> VehicleState {
        VehicleState {
            x_m: 2.0,
            y_m,
            heading_rad: std::f64::consts::FRAC_PI_2,
            speed_mps,
        }
    }

    /// The paper's cyclist with its rear wheel at (x, y), at 5 km/h along the road.
    fn cyclist(x_m: f64, y_m: f64) -> Agent {
        AgentSettings {
            x_m,
            y_m,
            ..AgentSettings::default()
        }
        .agent()
    }

    fn view<'a>(agent: &'a Agent, road: &'a Road, planned_around: bool) -> [AgentView<'a>; 1] {
        [AgentView {
            agent,
            road,
            state: agent.state_at(0.0),
            now_s: 0.0,
            planned_around,
        }]
    }

    /// The paper's road.
    fn road() -> Road {
        Road::new(reasonable_sim::road::RoadSettings::default())
    }

    /// The paper's oncoming lanes.
    fn oncoming() -> OncomingLanes {
        OncomingLanes(Aabb {
            min_x_m: -4.0,
            max_x_m: 0.0,
            min_y_m: -1e4,
            max_y_m: 1e4,
        })
    }

    fn zero() -> [ReferencePoint; N] {
        [ReferencePoint {
            x_m: 0.0,
            y_m: 0.0,
            heading_rad: 0.0,
            speed_mps: 0.0,
        }; N]
    }

    #[test]
    fn free_road_profile_accelerates_to_cruise_and_stops_at_the_path_end() {
        let (path, m) = (lane(), model());
        let mut b = builder();
        let mut out = zero();
        let info = b.build(
            &path,
            &ego(-22.0, 1.0),
            &m,
            &[],
            &oncoming(),
            DT_S,
            &mut out,
        );
        assert!(!info.conflict_predicted && info.stop_at_m == path.length_m());
        // 1.5 m/s² from 1 m/s: +0.15 m/s per step, each point ahead of the previous.
        for (k, p) in out.iter().enumerate() {
            assert!(
                (p.speed_mps - (1.0 + 0.15 * (k + 1) as f64)).abs() < 1e-12,
                "{k}: {p:?}"
            );
            assert!((p.x_m - 2.0).abs() < 1e-12);
        }
        assert!(out.windows(2).all(|w| w[1].y_m > w[0].y_m));
        // 1 m before the end at 3 m/s: brakes within sqrt(2 · 3 · room) and ends at rest.
        let mut b = builder();
        let info = b.build(&path, &ego(21.0, 3.0), &m, &[], &oncoming(), DT_S, &mut out);
        assert!((info.progress_m - 43.0).abs() < 1e-9);
        let last = out[N - 1];
        assert!(
            (last.y_m - 22.0).abs() < 1e-9 && last.speed_mps == 0.0,
            "{last:?}"
        );
        assert!(out[0].speed_mps <= (2.0 * 3.0 * 1.0f64).sqrt() + 1e-12);
    }

    #[test]
    fn a_conflict_cuts_the_reference_and_the_stop_point_is_latched_until_it_clears() {
        let (path, m) = (lane(), model());
        let mut b = builder();
        let mut out = zero();
        // The cyclist 12 m ahead of the rear axle; the ego faster than it: conflict ahead.
        let first = b.build(
            &path,
            &ego(0.0, 3.0),
            &m,
            &view(&cyclist(2.0, 12.0), &road(), false),
            &oncoming(),
            DT_S,
            &mut out,
        );
        assert!(first.conflict_predicted);
        assert!(first.stop_at_m > first.progress_m && first.stop_at_m < path.length_m());
        assert!(out.iter().all(|p| p.y_m <= -22.0 + first.stop_at_m + 1e-9));
        // A moment later the cyclist has moved on but the conflict remains: the stop point
        // may not move forward with it (that would be smooth close following).
        let again = b.build(
            &path,
            &ego(0.2, 2.5),
            &m,
            &view(&cyclist(2.0, 12.3), &road(), false),
            &oncoming(),
            DT_S,
            &mut out,
        );
        assert!(again.conflict_predicted);
        assert_eq!(again.stop_at_m, first.stop_at_m);
        // Once the cyclist is far enough ahead the prediction clears and the latch is released.
        let clear = b.build(
            &path,
            &ego(0.3, 0.0),
            &m,
            &view(&cyclist(2.0, 25.0), &road(), false),
            &oncoming(),
            DT_S,
            &mut out,
        );
        assert!(!clear.conflict_predicted);
        assert_eq!(clear.stop_at_m, path.length_m());
    }

    #[test]
    fn a_vru_behind_or_planned_around_is_not_a_following_conflict() {
        let (path, m) = (lane(), model());
        let mut out = zero();
        // Behind the ego: not something it can run into.
        let info = builder().build(
            &path,
            &ego(0.0, 3.0),
            &m,
            &view(&cyclist(2.0, -3.0), &road(), false),
            &oncoming(),
            DT_S,
            &mut out,
        );
        assert!(!info.conflict_predicted);
        // Beside the path, 2 m to the left of the ego's line, 3 m ahead: the 6 m margin ahead
        // and behind covers it longitudinally, the circles (1.414 m) do not reach it.
        let beside = cyclist(-0.1, 3.0);
        let info = builder().build(
            &path,
            &ego(0.0, 3.0),
            &m,
            &view(&beside, &road(), false),
            &oncoming(),
            DT_S,
            &mut out,
        );
        assert!(!info.conflict_predicted);
        // Directly ahead within the margin, on a path planned around it: only the bare box
        // counts, and the ego may come closer than the following margin.
        let ahead = cyclist(2.0, 8.0);
        let info = builder().build(
            &path,
            &ego(0.0, 1.4),
            &m,
            &view(&ahead, &road(), true),
            &oncoming(),
            DT_S,
            &mut out,
        );
        assert!(!info.conflict_predicted, "{info:?}");
        let info = builder().build(
            &path,
            &ego(0.0, 1.4),
            &m,
            &view(&cyclist(2.0, 8.0), &road(), false),
            &oncoming(),
            DT_S,
            &mut out,
        );
        assert!(info.conflict_predicted);
    }

    /// Follows the reference perfectly for `steps`: each step the ego is where the first
    /// reference point was. Returns (arc length, speed, curvature there) per step.
    fn follow(
        b: &mut ReferenceBuilder,
        path: &Path,
        speed_mps: f64,
        steps: usize,
    ) -> Vec<(f64, f64, f64)> {
        let m = model();
        let start = path.start();
        let mut ego = VehicleState {
            x_m: start.x_m,
            y_m: start.y_m,
            heading_rad: start.heading_rad,
            speed_mps,
        };
        let mut out = zero();
        let mut trace = Vec::new();
        for _ in 0..steps {
            let info = b.build(path, &ego, &m, &[], &oncoming(), DT_S, &mut out);
            let p = path.sample_at(info.progress_m);
            trace.push((info.progress_m, ego.speed_mps, p.curvature_per_m));
            let r = out[0];
            ego = VehicleState {
                x_m: r.x_m,
                y_m: r.y_m,
                heading_rad: r.heading_rad,
                speed_mps: r.speed_mps,
            };
        }
        trace
    }

    /// 20 m straight, a bend of radius 10 m for 15 m, then 30 m straight.
    fn bend() -> Path {
        let start = reasonable_base::geom::Pose::new(2.0, -22.0, std::f64::consts::FRAC_PI_2);
        Path::from_arcs(start, &[(0.0, 20.0), (0.1, 15.0), (0.0, 30.0)], 0.25).expect("a path")
    }

    #[test]
    fn with_a_lateral_acceleration_limit_the_reference_slows_before_a_bend_and_not_on_straights() {
        let path = bend();
        let mut limited = ReferenceBuilder::new(
            SpeedProfileSettings {
                max_lateral_accel_mps2: 2.0,
                ..SpeedProfileSettings::default()
            },
            FollowingSettings::default(),
            30.0 / 3.6,
        )
        .expect("valid");
        let trace = follow(&mut limited, &path, 30.0 / 3.6, 150);
        // In the bend (κ = 0.1 /m): v ≤ √(2 / 0.1) = 4.47 m/s, so v² κ ≤ 2 m/s².
        let in_bend: Vec<_> = trace.iter().filter(|t| t.2 > 0.05).collect();
        assert!(!in_bend.is_empty());
        for (s, v, k) in &in_bend {
            assert!(v * v * k <= 2.0 + 1e-9, "at {s} m: {v} m/s");
        }
        // It brakes for it at the planned 3 m/s² (0.3 m/s a step; within 2 %, the limit being
        // read at the end of each 0.1 s step) and gets back to 30 km/h on the straight after.
        for w in trace.windows(2).filter(|w| w[1].0 < 20.0) {
            assert!(w[0].1 - w[1].1 <= 1.02 * 3.0 * DT_S, "{w:?}");
        }
        assert!(
            trace
                .iter()
                .any(|t| t.0 > 40.0 && (t.1 - 30.0 / 3.6).abs() < 1e-9)
        );
        // At 30 km/h on the first straight, until braking reach of the bend (8.33² - 4.47²)
        // / (2 · 3) = 8.2 m before it.
        assert!(
            trace
                .iter()
                .filter(|t| t.0 < 20.0 - 8.3)
                .all(|t| (t.1 - 30.0 / 3.6).abs() < 1e-9)
        );
        // With no limit it keeps the cruise speed through the bend: 6.9 m/s².
        let mut free = ReferenceBuilder::new(
            SpeedProfileSettings {
                max_lateral_accel_mps2: f64::INFINITY,
                ..SpeedProfileSettings::default()
            },
            FollowingSettings::default(),
            30.0 / 3.6,
        )
        .expect("valid");
        let trace = follow(&mut free, &path, 30.0 / 3.6, 100);
        let worst = trace.iter().map(|t| t.1 * t.1 * t.2).fold(0.0, f64::max);
        assert!(
            (worst - (30.0_f64 / 3.6).powi(2) * 0.1).abs() < 1e-9,
            "{worst}"
        );
    }

    #[test]
    fn a_hold_stops_as_soon_as_it_can_waits_then_goes_on() {
        let path = lane();
        let mut b = builder();
        b.hold(2.0);
        assert!(b.holding());
        let trace = follow(&mut b, &path, 6.0, 100);
        // It stops within 6² / (2 · 3) = 6 m of where the hold began.
        let stopped: Vec<usize> = (0..trace.len()).filter(|&i| trace[i].1 < 1e-9).collect();
        let first = stopped[0];
        assert!(trace[first].0 <= 6.0 + 1e-6, "{:?}", trace[first]);
        // It stays stopped 2 s (20 steps), then moves on and the hold is over.
        let run = stopped.windows(2).take_while(|w| w[1] == w[0] + 1).count() + 1;
        assert!((20..=22).contains(&run), "{run} steps stopped");
        assert!(trace.last().expect("steps").1 > 1.0);
        assert!(!b.holding());
        // A reset (a new path) does not end it.
        let mut b = builder();
        b.hold(1.0);
        b.reset();
        assert!(b.holding());
    }

    #[test]
    fn bad_settings_are_reported_with_their_keys() {
        let errors = ReferenceBuilder::new(
            SpeedProfileSettings {
                accel_mps2: 0.0,
                ..SpeedProfileSettings::default()
            },
            FollowingSettings {
                lookahead_s: -1.0,
                ..FollowingSettings::default()
            },
            8.0,
        )
        .expect_err("invalid");
        let keys: Vec<_> = errors.iter().map(|e| e.key.as_str()).collect();
        assert_eq!(keys, ["speed_profile.accel_mps2", "following.lookahead_s"]);
    }
}
