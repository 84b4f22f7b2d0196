//! The signal vocabulary's values, computed from the world each step.
//!
//! The names and units are the DSL's standard vocabulary (docs/dsl.md); this module is the
//! one place that knows how the simulator produces each of them.

use reasonable_base::geom::Point;
use reasonable_dsl::{SignalFrame, SignalId, Vocabulary};
use reasonable_sim::agent::AgentState;
use reasonable_sim::road::Road;
use reasonable_sim::vehicle::{Input, VehicleState};
use reasonable_sim::world::{GoalSettings, World};

/// How many signals the simulator provides.
pub(crate) const SIGNAL_COUNT: usize = 15;

/// Every standard signal at one instant, SI units. Booleans are kept as `bool` here and
/// become 0/1 in the DSL's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Signals {
    pub t: f64,
    pub ego_x: f64,
    pub ego_y: f64,
    pub ego_speed: f64,
    pub ego_accel: f64,
    pub ego_steer: f64,
    pub ego_heading: f64,
    /// The paper's d_veh: lateral displacement of the ego's body edge nearest the centre line
    /// (its left edge when driving in its lane) from the centre line, positive on its own side.
    pub lateral_offset: f64,
    pub in_oncoming_lane: bool,
    pub vru_distance: f64,
    pub vru_gap: f64,
    pub vru_lateral_distance: f64,
    pub behind_vru: bool,
    pub vru_speed: f64,
    pub goal_distance: f64,
}

impl Signals {
    /// The signals of `world` now.
    pub fn of(world: &World, goal: &GoalSettings) -> Self {
        Self::from_state(
            world.time_s(),
            &world.ego,
            world.applied,
            &world.ego_corners(),
            world
                .agents
                .iter()
                .position(|a| a.kind.is_vulnerable())
                .map(|i| &world.agent_states[i]),
            &world.road,
            goal,
        )
    }

    /// The signals of one instant given explicitly (for trajectories from elsewhere).
    /// `ego_corners` is the ego's body box. The road runs along +y, so "longitudinal" is y.
    pub fn from_state(
        t_s: f64,
        ego: &VehicleState,
        applied: Input,
        ego_corners: &[Point; 4],
        vru: Option<&AgentState>,
        road: &Road,
        goal: &GoalSettings,
    ) -> Self {
        // The body's lowest x is its edge nearest the centre line whatever the heading.
        let min_body_x = ego_corners
            .iter()
            .map(|c| c.x)
            .fold(f64::INFINITY, f64::min);
        let lateral_offset = road.offset_from_centre_m(min_body_x);
        let ego_pos = ego.pose().position();
        let nan = AgentState {
            pose: reasonable_base::geom::Pose::new(f64::NAN, f64::NAN, f64::NAN),
            speed_mps: f64::NAN,
        };
        let vru = vru.unwrap_or(&nan);
        let vru_pos = vru.pose.position();
        let vru_gap = vru_pos.y - ego_pos.y;
        Signals {
            t: t_s,
            ego_x: ego.x_m,
            ego_y: ego.y_m,
            ego_speed: ego.speed_mps,
            ego_accel: applied.accel_mps2,
            ego_steer: applied.steer_rad,
            ego_heading: ego.heading_rad,
            lateral_offset,
            in_oncoming_lane: lateral_offset < 0.0,
            vru_distance: (vru_pos - ego_pos).norm(),
            vru_gap,
            vru_lateral_distance: (vru_pos.x - ego_pos.x).abs(),
            behind_vru: vru_gap > 0.0,
            vru_speed: vru.speed_mps,
            goal_distance: (goal.pose().position() - ego_pos).norm(),
        }
    }

    /// The signal names, in the order of [`Self::named`].
    pub fn names() -> [&'static str; SIGNAL_COUNT] {
        Signals::of_nothing().named().map(|(n, _)| n)
    }

    /// Every signal at NaN ("not provided").
    fn of_nothing() -> Self {
        Signals {
            t: f64::NAN,
            ego_x: f64::NAN,
            ego_y: f64::NAN,
            ego_speed: f64::NAN,
            ego_accel: f64::NAN,
            ego_steer: f64::NAN,
            ego_heading: f64::NAN,
            lateral_offset: f64::NAN,
            in_oncoming_lane: false,
            vru_distance: f64::NAN,
            vru_gap: f64::NAN,
            vru_lateral_distance: f64::NAN,
            behind_vru: false,
            vru_speed: f64::NAN,
            goal_distance: f64::NAN,
        }
    }

    /// `(name, value)` for every signal, in vocabulary order, booleans as 0/1.
    pub fn named(&self) -> [(&'static str, f64); SIGNAL_COUNT] {
        let b = |x: bool| if x { 1.0 } else { 0.0 };
        [
            ("t", self.t),
            ("ego_x", self.ego_x),
            ("ego_y", self.ego_y),
            ("ego_speed", self.ego_speed),
            ("ego_accel", self.ego_accel),
            ("ego_steer", self.ego_steer),
            ("ego_heading", self.ego_heading),
            ("lateral_offset", self.lateral_offset),
            ("in_oncoming_lane", b(self.in_oncoming_lane)),
            ("vru_distance", self.vru_distance),
            ("vru_gap", self.vru_gap),
            ("vru_lateral_distance", self.vru_lateral_distance),
            ("behind_vru", b(self.behind_vru)),
            ("vru_speed", self.vru_speed),
            ("goal_distance", self.goal_distance),
        ]
    }
}

/// Writes [`Signals`] into a frame of the standard vocabulary, the frame the
/// [`crate::Supervisor`] reads; the ids are looked up once, so a step allocates nothing.
#[derive(Debug, Clone)]
pub(crate) struct SignalWriter {
    frame: SignalFrame,
    ids: [Option<SignalId>; SIGNAL_COUNT],
}

impl Default for SignalWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl SignalWriter {
    pub(crate) fn new() -> Self {
        let vocabulary = Vocabulary::standard();
        Self {
            frame: SignalFrame::new(&vocabulary),
            ids: Signals::names().map(|name| vocabulary.id(name)),
        }
    }

    /// The frame holding `signals`.
    pub(crate) fn write(&mut self, signals: &Signals) -> &SignalFrame {
        for (id, (_, value)) in self.ids.iter().zip(signals.named()) {
            if let Some(id) = id {
                self.frame.set(*id, value);
            }
        }
        &self.frame
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_world() -> World {
        World::paper()
    }

    #[test]
    fn initial_signals_match_the_paper_setup() {
        let w = paper_world();
        let s = Signals::of(&w, &GoalSettings::default());
        assert_eq!(s.t, 0.0);
        // Left edge of a 2 m wide car centred at x = 2: 1 m from the centre line.
        assert!((s.lateral_offset - 1.0).abs() < 1e-9);
        assert!(!s.in_oncoming_lane);
        assert!((s.vru_distance - 9.7).abs() < 1e-9);
        assert!((s.vru_gap - 9.7).abs() < 1e-9 && s.behind_vru);
        assert!(s.vru_lateral_distance.abs() < 1e-9);
        assert!((s.goal_distance - 44.0).abs() < 1e-9);
        assert!((s.ego_speed - 5.0 / 3.6).abs() < 1e-12);
    }

    #[test]
    fn lateral_offset_goes_negative_as_soon_as_the_body_crosses_the_centre_line() {
        let mut w = paper_world();
        w.ego.x_m = 0.9;
        let s = Signals::of(&w, &GoalSettings::default());
        assert!((s.lateral_offset + 0.1).abs() < 1e-9 && s.in_oncoming_lane);
        w.ego.y_m = w.agent_states[0].pose.y_m + 0.5;
        let s = Signals::of(&w, &GoalSettings::default());
        assert!(!s.behind_vru && s.vru_gap < 0.0);
        assert!((s.vru_lateral_distance - 1.1).abs() < 1e-9);
    }
}
