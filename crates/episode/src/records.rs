//! What a run records: one [`StepRecord`] per control step, one [`ReplanRecord`] (the
//! explanation) per replan, and the [`Summary`] at the end. These are the core's outputs; the
//! public JSON and CSV a user reads are defined from them in `reasonable-format`, and their
//! serde form here is only the store's encoding (versioned there). Everything here is
//! deterministic: wall-clock measurements live in [`StepTiming`], apart.

use serde::{Deserialize, Serialize};

use reasonable_control::MpcStatus;
use reasonable_plan::PlanStatus;
use reasonable_sim::agent::AgentKind;
use reasonable_sim::vehicle::{Input, VehicleState};

use crate::signals::EgoSignals;
use reasonable_supervisor::Mode;
pub use reasonable_supervisor::explanation::{
    BelowThreshold, Explanation, InputValue, NamedValues, StakeholderScore,
};
use reasonable_supervisor::trigger::Decision;

/// What the tracker did at one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverStatus {
    /// No solve: the run's last step (or a run without control).
    Idle,
    /// The MPC's own status (`solved`, `max_iterations`, ...).
    #[serde(untagged)]
    Mpc(MpcStatus),
}

/// The MPC's outcome at one step (deterministic parts).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverRecord {
    pub status: SolverStatus,
    pub iterations: u32,
    /// The safe fallback (brake, hold the steering) was applied instead of the solution.
    pub fallback: bool,
}

/// The reference the tracker followed at one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceRecord {
    /// Which path was followed: 0 = the initial plan, then one more at each new path (a
    /// replan's, a lane change's, a plan made again after a wait).
    pub path: u32,
    pub progress_m: f64,
    pub lateral_error_m: f64,
    pub stop_at_m: f64,
    pub conflict_predicted: bool,
    /// The path `path`, sampled about every metre, `[x_m, y_m]`, at the first step that
    /// follows it (the run's first step, and each step where the path changed); `None` at
    /// the others. Records stored before it was recorded read as `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan: Option<Vec<[f64; 2]>>,
}

/// An agent at one step: who, where (reference point: the middle of its box's rear edge),
/// and how it stands to the ego (the agent signals of the vocabulary).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentRecord {
    pub id: String,
    pub kind: AgentKind,
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub speed_mps: f64,
    #[serde(default)]
    pub signals: NamedValues,
}

/// Everything recorded at one control step: the state at its start, the scores of that
/// state, the trigger's decision, and the input then applied for `dt`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub step: u64,
    pub t_s: f64,
    pub ego: VehicleState,
    /// Every agent, in the scenario's order.
    pub agents: Vec<AgentRecord>,
    /// The input applied from this step to the next (after the actuator's limits).
    pub input: Input,
    pub signals: SignalsRecord,
    /// Empty in a run without stakeholders.
    pub stakeholders: Vec<StakeholderScore>,
    pub decision: Decision,
    pub solver: SolverRecord,
    pub reference: ReferenceRecord,
}

/// The signals as recorded (same names and units as the DSL vocabulary).
pub type SignalsRecord = NamedValues;

impl From<&EgoSignals> for SignalsRecord {
    fn from(s: &EgoSignals) -> Self {
        NamedValues(
            s.named()
                .iter()
                .map(|(n, v)| ((*n).to_owned(), *v))
                .collect(),
        )
    }
}

/// Wall-clock measurements of one step: useful, but not reproducible, so kept apart from
/// [`StepRecord`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepTiming {
    pub step: u64,
    /// Clarabel's own solve time, s.
    pub mpc_solve_s: f64,
    /// A* time when the step replanned, s.
    pub plan_s: Option<f64>,
}

/// How a replan's search went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReplanStatus {
    /// The planner refused the request (see [`PlannerChange::detail`]).
    InvalidRequest,
    /// The decision kept the current plan (nothing was planned for it).
    Kept,
    /// The search's own outcome (`found`, `no_path`, `budget_exhausted`, `start_blocked`).
    #[serde(untagged)]
    Search(PlanStatus),
}

impl ReplanStatus {
    /// The status as written in records: `found`, `no_path`, `budget_exhausted`,
    /// `start_blocked` or `invalid_request`.
    pub fn as_str(self) -> &'static str {
        match self {
            ReplanStatus::InvalidRequest => "invalid_request",
            ReplanStatus::Kept => "kept",
            ReplanStatus::Search(PlanStatus::Found) => "found",
            ReplanStatus::Search(PlanStatus::NoPath) => "no_path",
            ReplanStatus::Search(PlanStatus::BudgetExhausted) => "budget_exhausted",
            ReplanStatus::Search(PlanStatus::StartBlocked) => "start_blocked",
        }
    }
}

/// What the planner was asked to change, and what came of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerChange {
    pub status: ReplanStatus,
    /// Why the planner refused the request, when it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    /// The traffic-rule weight w4 before and after (`null` = infinite: forbidden).
    pub traffic_rule_weight_before: Option<f64>,
    pub traffic_rule_weight_after: Option<f64>,
    /// The VRU's predicted occupancy was made an obstacle.
    pub vru_as_obstacle: bool,
    pub nodes_expanded: u64,
    /// The new path's cost terms (when found).
    pub cost: Option<NamedValues>,
    /// Whether the new path was adopted (else the old one is kept: the safe fallback).
    pub adopted: bool,
}

/// The explanation of one replan: who triggered it, why, and what changed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplanRecord {
    /// 1 for the first replan of the run.
    pub index: u32,
    pub step: u64,
    pub t_s: f64,
    /// Who and why (its fields appear at the top level of the JSON).
    #[serde(flatten)]
    pub reason: Explanation,
    pub planner: PlannerChange,
    /// The path followed before and the one after, sampled about every metre, `[x_m, y_m]`.
    pub old_path: Vec<[f64; 2]>,
    pub new_path: Vec<[f64; 2]>,
    /// Under the `reasons` decision policy: the candidates, their predicted reasons and the
    /// choice (`None` under the paper's policy, and in records written before it existed).
    #[serde(default)]
    pub decision: Option<DecisionRecord>,
}

/// How the supervisor chose its response: every candidate with what its rollout predicts,
/// the rule, and why the chosen one won.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecisionRecord {
    pub objective: crate::decision::Objective,
    /// How far ahead each candidate was predicted, s.
    pub horizon_s: f64,
    pub candidates: Vec<CandidateRecord>,
    /// The chosen candidate's name.
    pub chosen: String,
    /// The choice in one sentence, with why the others were not chosen.
    pub sentence: String,
}

/// One candidate response and what its rollout predicts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateRecord {
    /// `keep`, `follow_back`, `pass_paper`, `pass_1.5m`, `pass_1.5m_20kmh`, `lane_change`.
    pub name: String,
    /// What it does, in words.
    pub description: String,
    /// The planner found its path (a candidate without one is never chosen).
    pub planned: bool,
    /// Per stakeholder: the least predicted score over the horizon, when, and the threshold.
    pub predicted: Vec<PredictedScore>,
    /// Per agent id: the least predicted body clearance, m.
    pub least_clearance_m: NamedValues,
    pub collision: bool,
    pub off_road: bool,
    /// How far along the road the ego gets over the horizon, m.
    pub progress_m: f64,
    /// The deepest predicted intrusion into the oncoming lane, m.
    pub max_oncoming_intrusion_m: f64,
    /// The floors it breaks: `collision`, `off_road`, `no_plan`, or a stakeholder.
    pub floors_broken: Vec<String>,
    /// The rule's value for it (maximin: the least margin to threshold; higher is better).
    pub objective: f64,
    pub chosen: bool,
    /// For a candidate not chosen: why, in words.
    pub why_not: Option<String>,
    /// Its path, sampled about every metre, `[x_m, y_m]` (empty without a plan).
    pub path: Vec<[f64; 2]>,
}

/// A stakeholder's least predicted score along a candidate's rollout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictedScore {
    pub stakeholder: String,
    pub least: f64,
    /// When the least is reached, s (run time).
    pub at_s: f64,
    pub threshold: f64,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// In the goal region and stopped.
    Goal,
    /// The bodies of the ego and the VRU touched.
    Collision,
    /// The scenario's time limit passed first.
    TimeLimit,
    /// Stopped from outside (a cancel).
    Cancelled,
}

/// A replan, briefly (for the summary).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplanBrief {
    pub t_s: f64,
    pub stakeholder: String,
    pub term: String,
    pub score: f64,
    pub threshold: f64,
}

/// The run's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub scenario: String,
    pub mode: Mode,
    pub end: EndReason,
    pub reached_goal: bool,
    /// Simulated time at which the goal was reached, s.
    pub time_to_goal_s: Option<f64>,
    pub collision: bool,
    /// Some body corner left the carriageway at some step.
    pub off_road: bool,
    pub steps: u64,
    pub simulated_s: f64,
    pub replans: Vec<ReplanBrief>,
    /// Each stakeholder's lowest score over the run.
    pub min_score: NamedValues,
    /// Each stakeholder's score at the last step.
    pub final_score: NamedValues,
    /// How far the body went into the oncoming lane at most, m (0 = never).
    pub max_oncoming_intrusion_m: f64,
    /// How long any part of the body was in the oncoming lane, s.
    pub time_in_oncoming_lane_s: f64,
    /// The largest lateral acceleration and jerk, in magnitude, m/s² and m/s³.
    pub max_lateral_accel_mps2: f64,
    pub max_jerk_mps3: f64,
    /// Changes to a free lane of the ego's own direction.
    pub lane_changes: u64,
    /// Paths planned again from where the ego stood after it had waited for a gap in oncoming
    /// traffic (the plan before the wait was timed for agents that have since moved on).
    #[serde(default)]
    pub plan_refreshes: u64,
    /// How close the ego came to each agent, in the scenario's order.
    pub agents: Vec<AgentSummary>,
    /// Steps whose MPC solve failed and used the fallback.
    pub mpc_fallbacks: u64,
    /// The seed of a stochastic run (`[noise]`); `None`: deterministic.
    #[serde(default)]
    pub noise_seed: Option<u64>,
    /// The `KEY=VALUE` settings the run was made with besides its files, in the order
    /// given (set by whoever applied them: [`crate::episode::Episode::record_overrides`]).
    #[serde(default)]
    pub overrides: Vec<(String, String)>,
}

/// How close the ego came to one agent over the run. `None`: not measured (a record from
/// before version 4 of the store holds only the least reference-point distance), or, for the
/// lateral clearance and the time to contact, the situation never arose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentSummary {
    pub id: String,
    pub kind: AgentKind,
    /// The least distance between the two bodies, m, when it was, s, and the ego's speed
    /// then, m/s.
    pub min_clearance_m: Option<f64>,
    pub min_clearance_t_s: Option<f64>,
    pub ego_speed_at_min_clearance_mps: Option<f64>,
    /// The least distance between the bodies while they were alongside (overlapping along the
    /// road), m: the passing distance.
    pub min_clearance_alongside_m: Option<f64>,
    /// The paper's distance at its least, between the reference points, m.
    pub min_ref_distance_m: Option<f64>,
    /// The shortest time to contact, s (never on a collision course within 10 s: `None`).
    pub min_ttc_s: Option<f64>,
}
