//! The signal vocabulary's values, computed from the world each step: the ego's, and for every
//! agent how it stands to the ego ([`AgentMeasures`]).
//!
//! The names and units are the DSL's standard vocabulary (docs/dsl.md); this module is the
//! one place that knows how the simulator produces each of them.

use reasonable_base::geom::Point;
use reasonable_dsl::{AgentRef, SignalFrame, SignalId, Vocabulary};
use reasonable_sim::agent::{AgentKind, AgentState};
use reasonable_sim::road::Road;
use reasonable_sim::vehicle::{BicycleModel, Input, VehicleState};
use reasonable_sim::world::{GoalSettings, World};

use crate::measure::{AgentMeasures, EgoBody};

/// How many ego signals the simulator provides.
const EGO_SIGNALS: usize = 16;
/// How many signals it provides for each agent.
const AGENT_SIGNALS: usize = 17;

/// The agents as the reasons know them (by id and kind), in the world's order: what a
/// program is built for ([`reasonable_dsl::Program::with_agents`]) so that its frame's agent
/// rows are these.
pub(crate) fn agent_refs<'a>(agents: impl Iterator<Item = (&'a str, AgentKind)>) -> Vec<AgentRef> {
    agents
        .map(|(id, kind)| AgentRef {
            id: id.to_owned(),
            kind: kind.as_str().to_owned(),
        })
        .collect()
}

/// The ego's signals at one instant, SI units. Booleans are kept as `bool` here and become
/// 0/1 in the DSL's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoSignals {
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
    pub goal_distance: f64,
    /// Change of the applied acceleration over the last step, m/s³.
    pub ego_jerk: f64,
    /// v times the yaw rate, m/s², positive to the left.
    pub ego_lateral_accel: f64,
    /// The kinematic bicycle's heading rate, rad/s.
    pub ego_yaw_rate: f64,
    pub time_in_oncoming_lane: f64,
    /// The road's lane numbering ([`Road::lane_index`]).
    pub lane_index: f64,
    pub speed_over_limit: f64,
}

/// Every standard signal at one instant: the ego's, and every agent's in the world's order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Signals {
    pub ego: EgoSignals,
    pub agents: Vec<AgentMeasures>,
}

/// The ego at one instant, as [`Signals::of_state`] needs it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct EgoInstant<'a> {
    pub t_s: f64,
    pub state: &'a VehicleState,
    /// The input applied during the last step and the one before it.
    pub applied: Input,
    pub previous_applied: Input,
    pub dt_s: f64,
    pub corners: &'a [Point; 4],
    pub oncoming_time_s: f64,
}

impl Signals {
    /// The signals of `world` now.
    pub(crate) fn of(world: &World, goal: &GoalSettings) -> Self {
        let corners = world.ego_corners();
        let agents: Vec<(AgentState, [Point; 4])> = (0..world.agents.len())
            .map(|i| (world.agent_states[i], world.agent_corners(i)))
            .collect();
        Self::of_state(
            &EgoInstant {
                t_s: world.time_s(),
                state: &world.ego,
                applied: world.applied,
                previous_applied: world.previous_applied,
                dt_s: world.dt_s,
                corners: &corners,
                oncoming_time_s: world.oncoming_time_s,
            },
            &world.model,
            &agents,
            &world.road,
            goal,
        )
    }

    /// The signals of one instant given explicitly (also for trajectories from elsewhere):
    /// the ego, and each agent's state with its body box, on `road`.
    pub(crate) fn of_state(
        ego: &EgoInstant<'_>,
        model: &BicycleModel,
        agents: &[(AgentState, [Point; 4])],
        road: &Road,
        goal: &GoalSettings,
    ) -> Self {
        let s = ego.state;
        // The body's corner nearest the centre line (or furthest over it), whatever the heading.
        let lateral_offset = ego
            .corners
            .iter()
            .map(|&c| road.offset_from_centre_m(c))
            .fold(f64::INFINITY, f64::min);
        let position = s.pose().position();
        let beta = model.slip_angle_rad(ego.applied.steer_rad);
        let yaw_rate =
            s.speed_mps * beta.cos() * ego.applied.steer_rad.tan() / model.geometry().wheelbase_m;
        let jerk = if ego.dt_s > 0.0 {
            (ego.applied.accel_mps2 - ego.previous_applied.accel_mps2) / ego.dt_s
        } else {
            0.0
        };
        let lane = road.lane_index(position);
        let body = EgoBody {
            corners: ego.corners,
            reference: position,
            velocity_mps: s.pose().forward() * s.speed_mps,
            lane_offsets_m: road.lane_offsets_m(lane),
        };
        Signals {
            ego: EgoSignals {
                t: ego.t_s,
                ego_x: s.x_m,
                ego_y: s.y_m,
                ego_speed: s.speed_mps,
                ego_accel: ego.applied.accel_mps2,
                ego_steer: ego.applied.steer_rad,
                ego_heading: s.heading_rad,
                lateral_offset,
                in_oncoming_lane: lateral_offset < 0.0,
                goal_distance: (goal.pose().position() - position).norm(),
                ego_jerk: jerk,
                ego_lateral_accel: s.speed_mps * yaw_rate,
                ego_yaw_rate: yaw_rate,
                time_in_oncoming_lane: ego.oncoming_time_s,
                lane_index: f64::from(lane),
                speed_over_limit: (s.speed_mps - road.speed_limit_mps()).max(0.0),
            },
            agents: agents
                .iter()
                .map(|(state, corners)| AgentMeasures::of(&body, state, corners, road))
                .collect(),
        }
    }
}

impl EgoSignals {
    /// `(name, value)` for every ego signal, in vocabulary order, booleans as 0/1.
    pub fn named(&self) -> [(&'static str, f64); EGO_SIGNALS] {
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
            ("goal_distance", self.goal_distance),
            ("ego_jerk", self.ego_jerk),
            ("ego_lateral_accel", self.ego_lateral_accel),
            ("ego_yaw_rate", self.ego_yaw_rate),
            ("time_in_oncoming_lane", self.time_in_oncoming_lane),
            ("lane_index", self.lane_index),
            ("speed_over_limit", self.speed_over_limit),
        ]
    }
}

impl AgentMeasures {
    /// `(name, value)` for every agent signal, in vocabulary order, booleans as 0/1.
    pub fn named(&self) -> [(&'static str, f64); AGENT_SIGNALS] {
        let b = |x: bool| if x { 1.0 } else { 0.0 };
        [
            ("clearance", self.clearance),
            ("lateral_clearance", self.lateral_clearance),
            ("gap", self.gap),
            ("ref_distance", self.ref_distance),
            ("ref_gap", self.ref_gap),
            ("relative_speed", self.relative_speed),
            ("ttc", self.ttc),
            ("agent_speed", self.agent_speed),
            ("ahead", b(self.ahead)),
            ("behind", b(self.behind)),
            ("alongside", b(self.alongside)),
            ("same_direction", b(self.same_direction)),
            ("oncoming", b(self.oncoming)),
            ("crossing", b(self.crossing)),
            ("on_road", b(self.on_road)),
            ("in_ego_lane", b(self.in_ego_lane)),
            ("following", b(self.following)),
        ]
    }
}

/// Writes [`Signals`] into a frame of the standard vocabulary, the frame the
/// [`crate::Supervisor`] reads; the ids are looked up once, and a frame for this many agents
/// is kept, so a step allocates nothing.
#[derive(Debug, Clone)]
pub(crate) struct SignalWriter {
    frame: SignalFrame,
    ego_ids: [Option<SignalId>; EGO_SIGNALS],
    agent_ids: [Option<SignalId>; AGENT_SIGNALS],
}

impl SignalWriter {
    pub(crate) fn new(agents: usize) -> Self {
        let vocabulary = Vocabulary::standard();
        let nothing = Signals {
            ego: EgoSignals {
                t: 0.0,
                ego_x: 0.0,
                ego_y: 0.0,
                ego_speed: 0.0,
                ego_accel: 0.0,
                ego_steer: 0.0,
                ego_heading: 0.0,
                lateral_offset: 0.0,
                in_oncoming_lane: false,
                goal_distance: 0.0,
                ego_jerk: 0.0,
                ego_lateral_accel: 0.0,
                ego_yaw_rate: 0.0,
                time_in_oncoming_lane: 0.0,
                lane_index: 0.0,
                speed_over_limit: 0.0,
            },
            agents: Vec::new(),
        };
        Self {
            frame: SignalFrame::with_agents(&vocabulary, agents),
            ego_ids: nothing.ego.named().map(|(name, _)| vocabulary.id(name)),
            agent_ids: AgentMeasures::none()
                .named()
                .map(|(name, _)| vocabulary.id(name)),
        }
    }

    /// The frame holding `signals`.
    pub(crate) fn write(&mut self, signals: &Signals) -> &SignalFrame {
        for (id, (_, value)) in self.ego_ids.iter().zip(signals.ego.named()) {
            if let Some(id) = id {
                self.frame.set(*id, value);
            }
        }
        for (agent, measures) in signals.agents.iter().enumerate() {
            for (id, (_, value)) in self.agent_ids.iter().zip(measures.named()) {
                if let Some(id) = id {
                    self.frame.set_agent(agent, *id, value);
                }
            }
        }
        &self.frame
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn initial_signals_match_the_paper_setup() {
        let w = World::paper();
        let s = Signals::of(&w, &GoalSettings::default());
        let e = &s.ego;
        assert_eq!(e.t, 0.0);
        // Left edge of a 2 m wide car centred at x = 2: 1 m from the centre line.
        assert!((e.lateral_offset - 1.0).abs() < 1e-9);
        assert!(!e.in_oncoming_lane);
        assert!((e.goal_distance - 44.0).abs() < 1e-9);
        assert!((e.ego_speed - 5.0 / 3.6).abs() < 1e-12);
        assert_eq!(
            (e.lane_index, e.speed_over_limit, e.ego_jerk),
            (1.0, 0.0, 0.0)
        );
        let c = &s.agents[0];
        assert!((c.ref_distance - 9.7).abs() < 1e-9);
        assert!(c.following && c.ahead);
    }

    #[test]
    fn lateral_offset_goes_negative_as_soon_as_the_body_crosses_the_centre_line() {
        let mut w = World::paper();
        w.ego.x_m = 0.9;
        let s = Signals::of(&w, &GoalSettings::default());
        assert!((s.ego.lateral_offset + 0.1).abs() < 1e-9 && s.ego.in_oncoming_lane);
        // The lane is the reference point's (the rear axle, still on its own side).
        assert_eq!(s.ego.lane_index, 1.0);
        w.ego.x_m = -0.5;
        assert_eq!(
            Signals::of(&w, &GoalSettings::default()).ego.lane_index,
            -1.0
        );
        w.ego.x_m = 0.9;
        w.ego.y_m = w.agent_states[0].pose.y_m + 0.5;
        let s = Signals::of(&w, &GoalSettings::default());
        assert!(!s.agents[0].following && s.agents[0].alongside);
    }

    #[test]
    fn the_writer_fills_every_signal_of_the_vocabulary() {
        let w = World::paper();
        let s = Signals::of(&w, &GoalSettings::default());
        let mut writer = SignalWriter::new(1);
        assert!(writer.ego_ids.iter().all(Option::is_some));
        assert!(writer.agent_ids.iter().all(Option::is_some));
        let v = Vocabulary::standard();
        let frame = writer.write(&s);
        let id = |n: &str| v.id(n).expect("a signal");
        assert!((frame.get_agent(0, id("ref_distance")) - 9.7).abs() < 1e-9);
        assert_eq!(frame.get_agent(0, id("following")), 1.0);
        assert_eq!(frame.get(id("lane_index")), 1.0);
    }
}
