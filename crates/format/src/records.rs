//! What a run records, as users read it: a [`StepView`] per control step (`steps.jsonl`, the
//! SSE `step` event, `GET /v1/runs/{id}/steps`), a [`ReplanView`] per replan
//! (`replans.jsonl`, the `replan` event, `GET /v1/runs/{id}/replans`) and the [`SummaryView`]
//! (`summary.json`, the run's `summary`).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use reasonable_control::MpcStatus;
use reasonable_episode::decision::Objective;
use reasonable_episode::records::{
    DecisionRecord, EndReason, Explanation, NamedValues, ReplanRecord, ReplanStatus, SolverStatus,
    StakeholderScore, StepRecord, Summary,
};
use reasonable_plan::PlanStatus;
use reasonable_sim::agent::AgentKind;
use reasonable_supervisor::Mode;
use reasonable_supervisor::trigger::{Decision, HeldBack};

/// `supervised` (scores below their thresholds trigger replans) or `baseline` (scores are
/// recorded, never acted on: the paper's baseline controller).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ModeView {
    Supervised,
    Baseline,
}

impl From<Mode> for ModeView {
    fn from(m: Mode) -> ModeView {
        match m {
            Mode::Supervised => ModeView::Supervised,
            Mode::Baseline => ModeView::Baseline,
        }
    }
}

impl From<ModeView> for Mode {
    fn from(m: ModeView) -> Mode {
        match m {
            ModeView::Supervised => Mode::Supervised,
            ModeView::Baseline => Mode::Baseline,
        }
    }
}

/// A pose and speed (the ego's reference point: its rear axle).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EgoView {
    #[serde(deserialize_with = "crate::number_or_null")]
    pub x_m: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub y_m: f64,
    /// Counter-clockwise from +x.
    #[serde(deserialize_with = "crate::number_or_null")]
    pub heading_rad: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub speed_mps: f64,
}

/// What an agent is: `cyclist`, `pedestrian`, `car` or `obstacle` (a parked car, road works).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum AgentKindView {
    Cyclist,
    Pedestrian,
    Car,
    Obstacle,
}

impl AgentKindView {
    /// As written in records: `cyclist`, `pedestrian`, `car` or `obstacle`.
    pub fn as_str(self) -> &'static str {
        match self {
            AgentKindView::Cyclist => "cyclist",
            AgentKindView::Pedestrian => "pedestrian",
            AgentKindView::Car => "car",
            AgentKindView::Obstacle => "obstacle",
        }
    }
}

impl From<AgentKind> for AgentKindView {
    fn from(k: AgentKind) -> AgentKindView {
        match k {
            AgentKind::Cyclist => AgentKindView::Cyclist,
            AgentKind::Pedestrian => AgentKindView::Pedestrian,
            AgentKind::Car => AgentKindView::Car,
            AgentKind::Obstacle => AgentKindView::Obstacle,
        }
    }
}

/// An agent at one step (reference point: the middle of its box's rear edge, a cyclist's
/// rear wheel).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct AgentStateView {
    #[schema(example = "c1")]
    pub id: String,
    pub kind: AgentKindView,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub x_m: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub y_m: f64,
    /// Counter-clockwise from +x.
    #[serde(deserialize_with = "crate::number_or_null")]
    pub heading_rad: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub speed_mps: f64,
    /// How it stands to the ego: the agent signals of the vocabulary (docs/dsl.md), e.g.
    /// `clearance` (between the bodies, m), `ref_distance` (between the reference points, m),
    /// `ttc` (s, `null`: no collision course within 10 s), `following` (0/1).
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub signals: NamedValues,
}

/// The input applied from this step to the next.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct InputView {
    #[serde(deserialize_with = "crate::number_or_null")]
    pub accel_mps2: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub steer_rad: f64,
}

/// One stakeholder's evaluation at one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ScoreView {
    pub name: String,
    /// In [0, 1].
    #[serde(deserialize_with = "crate::number_or_null")]
    pub score: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub threshold: f64,
    /// Every reason term, in declaration order.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub terms: NamedValues,
    /// Every accumulator (timer), s.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub accumulators: NamedValues,
}

impl From<&StakeholderScore> for ScoreView {
    fn from(s: &StakeholderScore) -> ScoreView {
        ScoreView {
            name: s.name.clone(),
            score: s.score,
            threshold: s.threshold,
            terms: s.terms.clone(),
            accumulators: s.accumulators.clone(),
        }
    }
}

/// How the tracker's solve went: `idle` (no solve: the run's last step), `solved`,
/// `almost_solved` (the QP's input is used), or a failure for which the fallback (brake,
/// hold the steering) was applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SolverStatusView {
    Idle,
    Solved,
    AlmostSolved,
    MaxIterations,
    MaxTime,
    Infeasible,
    Unbounded,
    InsufficientProgress,
    NumericalError,
    InvalidReference,
    InvalidState,
    UpdateRejected,
}

impl SolverStatusView {
    /// As written in `steps.csv`.
    pub fn as_str(self) -> &'static str {
        match self {
            SolverStatusView::Idle => "idle",
            SolverStatusView::Solved => "solved",
            SolverStatusView::AlmostSolved => "almost_solved",
            SolverStatusView::MaxIterations => "max_iterations",
            SolverStatusView::MaxTime => "max_time",
            SolverStatusView::Infeasible => "infeasible",
            SolverStatusView::Unbounded => "unbounded",
            SolverStatusView::InsufficientProgress => "insufficient_progress",
            SolverStatusView::NumericalError => "numerical_error",
            SolverStatusView::InvalidReference => "invalid_reference",
            SolverStatusView::InvalidState => "invalid_state",
            SolverStatusView::UpdateRejected => "update_rejected",
        }
    }
}

impl From<SolverStatus> for SolverStatusView {
    fn from(s: SolverStatus) -> SolverStatusView {
        match s {
            SolverStatus::Idle => SolverStatusView::Idle,
            SolverStatus::Mpc(m) => match m {
                MpcStatus::Solved => SolverStatusView::Solved,
                MpcStatus::AlmostSolved => SolverStatusView::AlmostSolved,
                MpcStatus::MaxIterations => SolverStatusView::MaxIterations,
                MpcStatus::MaxTime => SolverStatusView::MaxTime,
                MpcStatus::Infeasible => SolverStatusView::Infeasible,
                MpcStatus::Unbounded => SolverStatusView::Unbounded,
                MpcStatus::InsufficientProgress => SolverStatusView::InsufficientProgress,
                MpcStatus::NumericalError => SolverStatusView::NumericalError,
                MpcStatus::InvalidReference => SolverStatusView::InvalidReference,
                MpcStatus::InvalidState => SolverStatusView::InvalidState,
                MpcStatus::UpdateRejected => SolverStatusView::UpdateRejected,
            },
        }
    }
}

/// The tracker's solve at one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SolverView {
    pub status: SolverStatusView,
    pub iterations: u32,
    /// The safe fallback (brake, hold the steering) was applied.
    pub fallback: bool,
}

/// The reference the tracker followed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ReferenceView {
    /// Which path was followed: 0 = the initial plan, then one more at each new path (a
    /// replan's, a lane change's, a plan made again after a wait).
    pub path: u32,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub progress_m: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub lateral_error_m: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub stop_at_m: f64,
    pub conflict_predicted: bool,
    /// The path `path`, sampled about every metre, `[x_m, y_m]`: given at the first step
    /// that follows it (the run's first step and each step where the path changed), left
    /// out at the others. The plan in force at a step is the last one given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<Vec<[f64; 2]>>,
}

/// The trigger's decision at one step: `aligned` (every score at or above its threshold),
/// `replan`, or `held:<why>` (a score is below its threshold but no replan is made:
/// `held:disarmed`, already replanned for this misalignment; `held:too_soon`, inside the
/// minimum interval; `held:max_replans`, the budget is used up; `held:supervision_off`, a
/// baseline run; `held:run_ended`, the run ended at this step; `held:as_predicted`, under the
/// `reasons` decision policy the response under way predicted this).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub enum DecisionView {
    #[serde(rename = "aligned")]
    Aligned,
    #[serde(rename = "replan")]
    Replan,
    #[serde(rename = "held:disarmed")]
    HeldDisarmed,
    #[serde(rename = "held:too_soon")]
    HeldTooSoon,
    #[serde(rename = "held:max_replans")]
    HeldMaxReplans,
    #[serde(rename = "held:supervision_off")]
    HeldSupervisionOff,
    #[serde(rename = "held:run_ended")]
    HeldRunEnded,
    #[serde(rename = "held:as_predicted")]
    HeldAsPredicted,
}

impl DecisionView {
    /// As written in records: `aligned`, `replan`, or `held:<why>`.
    pub fn as_str(self) -> &'static str {
        match self {
            DecisionView::Aligned => "aligned",
            DecisionView::Replan => "replan",
            DecisionView::HeldDisarmed => "held:disarmed",
            DecisionView::HeldTooSoon => "held:too_soon",
            DecisionView::HeldMaxReplans => "held:max_replans",
            DecisionView::HeldSupervisionOff => "held:supervision_off",
            DecisionView::HeldRunEnded => "held:run_ended",
            DecisionView::HeldAsPredicted => "held:as_predicted",
        }
    }
}

impl From<Decision> for DecisionView {
    fn from(d: Decision) -> DecisionView {
        match d {
            Decision::Aligned => DecisionView::Aligned,
            Decision::Replan => DecisionView::Replan,
            Decision::Held { because } => match because {
                HeldBack::Disarmed => DecisionView::HeldDisarmed,
                HeldBack::TooSoon => DecisionView::HeldTooSoon,
                HeldBack::MaxReplans => DecisionView::HeldMaxReplans,
                HeldBack::SupervisionOff => DecisionView::HeldSupervisionOff,
                HeldBack::RunEnded => DecisionView::HeldRunEnded,
                HeldBack::AsPredicted => DecisionView::HeldAsPredicted,
            },
        }
    }
}

/// One control step: the state at its start, every stakeholder's score and terms, the
/// trigger's decision, and the input then applied.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StepView {
    pub step: u64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub t_s: f64,
    pub ego: EgoView,
    /// Every agent, in the scenario's order.
    pub agents: Vec<AgentStateView>,
    pub input: InputView,
    /// The signals of the DSL vocabulary, with their units in the names' docs (docs/dsl.md).
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub signals: NamedValues,
    pub stakeholders: Vec<ScoreView>,
    #[schema(example = "aligned")]
    pub decision: DecisionView,
    pub solver: SolverView,
    pub reference: ReferenceView,
}

impl From<&StepRecord> for StepView {
    fn from(r: &StepRecord) -> StepView {
        StepView {
            step: r.step,
            t_s: r.t_s,
            ego: EgoView {
                x_m: r.ego.x_m,
                y_m: r.ego.y_m,
                heading_rad: r.ego.heading_rad,
                speed_mps: r.ego.speed_mps,
            },
            agents: r
                .agents
                .iter()
                .map(|a| AgentStateView {
                    id: a.id.clone(),
                    kind: a.kind.into(),
                    x_m: a.x_m,
                    y_m: a.y_m,
                    heading_rad: a.heading_rad,
                    speed_mps: a.speed_mps,
                    signals: a.signals.clone(),
                })
                .collect(),
            input: InputView {
                accel_mps2: r.input.accel_mps2,
                steer_rad: r.input.steer_rad,
            },
            signals: r.signals.clone(),
            stakeholders: r.stakeholders.iter().map(ScoreView::from).collect(),
            decision: r.decision.into(),
            solver: SolverView {
                status: r.solver.status.into(),
                iterations: r.solver.iterations,
                fallback: r.solver.fallback,
            },
            reference: ReferenceView {
                path: r.reference.path,
                progress_m: r.reference.progress_m,
                lateral_error_m: r.reference.lateral_error_m,
                stop_at_m: r.reference.stop_at_m,
                conflict_predicted: r.reference.conflict_predicted,
                plan: r.reference.plan.clone(),
            },
        }
    }
}

/// A value a reason term read, with its unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct InputValueView {
    pub name: String,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub value: f64,
    pub unit: String,
}

/// Another stakeholder below its threshold at the moment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct BelowView {
    pub stakeholder: String,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub score: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub threshold: f64,
}

/// How a replan's search went: `found`, `no_path`, `budget_exhausted`, `start_blocked`, or
/// `invalid_request` (the planner refused the request; `detail` says why).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ReplanStatusView {
    Found,
    NoPath,
    BudgetExhausted,
    StartBlocked,
    InvalidRequest,
    /// The decision kept the current plan; nothing was planned for it.
    Kept,
}

impl From<ReplanStatus> for ReplanStatusView {
    fn from(s: ReplanStatus) -> ReplanStatusView {
        match s {
            ReplanStatus::InvalidRequest => ReplanStatusView::InvalidRequest,
            ReplanStatus::Kept => ReplanStatusView::Kept,
            ReplanStatus::Search(PlanStatus::Found) => ReplanStatusView::Found,
            ReplanStatus::Search(PlanStatus::NoPath) => ReplanStatusView::NoPath,
            ReplanStatus::Search(PlanStatus::BudgetExhausted) => ReplanStatusView::BudgetExhausted,
            ReplanStatus::Search(PlanStatus::StartBlocked) => ReplanStatusView::StartBlocked,
        }
    }
}

/// What the planner was asked to change and what came of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlannerChangeView {
    pub status: ReplanStatusView,
    /// Why the planner refused the request (only with `invalid_request`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    /// The traffic-rule weight w4 before and after (`null` = infinite: the oncoming lane
    /// forbidden).
    pub traffic_rule_weight_before: Option<f64>,
    pub traffic_rule_weight_after: Option<f64>,
    /// The VRU's predicted occupancy was made an obstacle.
    pub vru_as_obstacle: bool,
    pub nodes_expanded: u64,
    /// The new path's cost terms, when one was found.
    #[schema(value_type = Option<std::collections::HashMap<String, f64>>)]
    pub cost: Option<NamedValues>,
    /// The new path was adopted (else the old one is kept: the safe fallback).
    pub adopted: bool,
}

/// Who and why: the stakeholder and reason term responsible for a misalignment, the values
/// that drove it, and one plain-language sentence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ExplanationView {
    /// The stakeholder whose score fell below its threshold.
    #[schema(example = "driver")]
    pub stakeholder: String,
    pub stakeholder_title: String,
    /// The reason term responsible.
    #[schema(example = "efficiency")]
    pub term: String,
    pub term_title: String,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub score: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub threshold: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub term_value: f64,
    /// The signals, accumulators, lets and parameters the term read.
    pub inputs: Vec<InputValueView>,
    /// Since when the score had been falling, s (`null`: it dropped at once).
    pub falling_since_s: Option<f64>,
    /// The other stakeholders below their thresholds then.
    pub also_below: Vec<BelowView>,
    /// Every stakeholder's score then.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub scores: NamedValues,
    /// One plain-language sentence.
    pub sentence: String,
}

impl From<&Explanation> for ExplanationView {
    fn from(e: &Explanation) -> ExplanationView {
        ExplanationView {
            stakeholder: e.stakeholder.clone(),
            stakeholder_title: e.stakeholder_title.clone(),
            term: e.term.clone(),
            term_title: e.term_title.clone(),
            score: e.score,
            threshold: e.threshold,
            term_value: e.term_value,
            inputs: e
                .inputs
                .iter()
                .map(|i| InputValueView {
                    name: i.name.clone(),
                    value: i.value,
                    unit: i.unit.clone(),
                })
                .collect(),
            falling_since_s: e.falling_since_s,
            also_below: e
                .also_below
                .iter()
                .map(|b| BelowView {
                    stakeholder: b.stakeholder.clone(),
                    score: b.score,
                    threshold: b.threshold,
                })
                .collect(),
            scores: e.scores.clone(),
            sentence: e.sentence.clone(),
        }
    }
}

/// Why the supervisor replanned: who, which reason, the numbers, and what changed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ReplanView {
    /// 1 for the run's first replan.
    pub index: u32,
    pub step: u64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub t_s: f64,
    /// Who and why (its fields appear at the top level).
    #[serde(flatten)]
    pub reason: ExplanationView,
    pub planner: PlannerChangeView,
    /// The path followed before and after, sampled about every metre, `[x_m, y_m]`.
    pub old_path: Vec<[f64; 2]>,
    pub new_path: Vec<[f64; 2]>,
    /// Under the `reasons` decision policy: every candidate with its predicted reasons, and
    /// why the chosen one won (`null` under the paper's policy).
    pub decision: Option<ChoiceView>,
}

/// How the supervisor chose its response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ChoiceView {
    pub objective: ObjectiveView,
    /// How far ahead each candidate was predicted, s.
    #[serde(deserialize_with = "crate::number_or_null")]
    pub horizon_s: f64,
    pub candidates: Vec<CandidateView>,
    /// The chosen candidate's name.
    pub chosen: String,
    /// The choice in one sentence, with why the others were not chosen.
    pub sentence: String,
}

/// The decision rule's objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ObjectiveView {
    Maximin,
    Lexicographic,
    Weighted,
}

/// One candidate response and what its rollout predicts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CandidateView {
    /// `keep`, `follow_back`, `pass_paper`, `pass_1.5m`, `pass_1.5m_20kmh`, `lane_change`.
    pub name: String,
    pub description: String,
    /// The planner found its path.
    pub planned: bool,
    /// Per stakeholder: the least predicted score over the horizon, when, and the threshold.
    pub predicted: Vec<PredictedScoreView>,
    /// Per agent id: the least predicted body clearance, m (`null` without a rollout).
    #[schema(value_type = std::collections::HashMap<String, Option<f64>>)]
    pub least_clearance_m: NamedValues,
    pub collision: bool,
    pub off_road: bool,
    /// How far along the road the ego gets over the horizon, m (`null` without a rollout).
    pub progress_m: Option<f64>,
    /// The deepest predicted intrusion into the oncoming lane, m.
    pub max_oncoming_intrusion_m: Option<f64>,
    /// The floors it breaks: `collision`, `off_road`, `no_plan`, or a stakeholder.
    pub floors_broken: Vec<String>,
    /// The rule's value (maximin: the least margin to threshold; higher is better; `null`
    /// without a rollout).
    pub objective: Option<f64>,
    pub chosen: bool,
    /// For a candidate not chosen: why.
    pub why_not: Option<String>,
    /// Its path, sampled about every metre, `[x_m, y_m]`.
    pub path: Vec<[f64; 2]>,
}

/// A stakeholder's least predicted score along a candidate's rollout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PredictedScoreView {
    pub stakeholder: String,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub least: f64,
    /// When, s (run time).
    #[serde(deserialize_with = "crate::number_or_null")]
    pub at_s: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub threshold: f64,
}

impl From<&DecisionRecord> for ChoiceView {
    fn from(d: &DecisionRecord) -> ChoiceView {
        let finite = |v: f64| v.is_finite().then_some(v);
        ChoiceView {
            objective: match d.objective {
                Objective::Maximin => ObjectiveView::Maximin,
                Objective::Lexicographic => ObjectiveView::Lexicographic,
                Objective::Weighted => ObjectiveView::Weighted,
            },
            horizon_s: d.horizon_s,
            candidates: d
                .candidates
                .iter()
                .map(|c| CandidateView {
                    name: c.name.clone(),
                    description: c.description.clone(),
                    planned: c.planned,
                    predicted: c
                        .predicted
                        .iter()
                        .map(|p| PredictedScoreView {
                            stakeholder: p.stakeholder.clone(),
                            least: p.least,
                            at_s: p.at_s,
                            threshold: p.threshold,
                        })
                        .collect(),
                    least_clearance_m: c.least_clearance_m.clone(),
                    collision: c.collision,
                    off_road: c.off_road,
                    progress_m: finite(c.progress_m),
                    max_oncoming_intrusion_m: finite(c.max_oncoming_intrusion_m),
                    floors_broken: c.floors_broken.clone(),
                    objective: finite(c.objective),
                    chosen: c.chosen,
                    why_not: c.why_not.clone(),
                    path: c.path.clone(),
                })
                .collect(),
            chosen: d.chosen.clone(),
            sentence: d.sentence.clone(),
        }
    }
}

impl From<&ReplanRecord> for ReplanView {
    fn from(r: &ReplanRecord) -> ReplanView {
        ReplanView {
            index: r.index,
            step: r.step,
            t_s: r.t_s,
            reason: (&r.reason).into(),
            planner: PlannerChangeView {
                status: r.planner.status.into(),
                detail: r.planner.detail.clone(),
                traffic_rule_weight_before: r.planner.traffic_rule_weight_before,
                traffic_rule_weight_after: r.planner.traffic_rule_weight_after,
                vru_as_obstacle: r.planner.vru_as_obstacle,
                nodes_expanded: r.planner.nodes_expanded,
                cost: r.planner.cost.clone(),
                adopted: r.planner.adopted,
            },
            old_path: r.old_path.clone(),
            new_path: r.new_path.clone(),
            decision: r.decision.as_ref().map(ChoiceView::from),
        }
    }
}

/// A replan, briefly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ReplanBriefView {
    #[serde(deserialize_with = "crate::number_or_null")]
    pub t_s: f64,
    pub stakeholder: String,
    pub term: String,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub score: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub threshold: f64,
}

/// How a run ended: `goal` (in the goal region and stopped), `collision`, `time_limit`, or
/// `cancelled` (stopped from outside).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum EndReasonView {
    Goal,
    Collision,
    TimeLimit,
    Cancelled,
}

impl From<EndReason> for EndReasonView {
    fn from(e: EndReason) -> EndReasonView {
        match e {
            EndReason::Goal => EndReasonView::Goal,
            EndReason::Collision => EndReasonView::Collision,
            EndReason::TimeLimit => EndReasonView::TimeLimit,
            EndReason::Cancelled => EndReasonView::Cancelled,
        }
    }
}

/// A run's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SummaryView {
    pub scenario: String,
    pub mode: ModeView,
    #[schema(example = "goal")]
    pub end: EndReasonView,
    pub reached_goal: bool,
    /// Simulated time at which the goal was reached, s.
    pub time_to_goal_s: Option<f64>,
    pub collision: bool,
    /// Some body corner left the carriageway.
    pub off_road: bool,
    pub steps: u64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub simulated_s: f64,
    pub replans: Vec<ReplanBriefView>,
    /// Each stakeholder's lowest score.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub min_score: NamedValues,
    /// Each stakeholder's score at the last step.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub final_score: NamedValues,
    /// How far the body went into the oncoming lane, m (0 = never).
    #[serde(deserialize_with = "crate::number_or_null")]
    pub max_oncoming_intrusion_m: f64,
    /// How long any part of the body was in the oncoming lane, s.
    #[serde(deserialize_with = "crate::number_or_null")]
    pub time_in_oncoming_lane_s: f64,
    /// The largest lateral acceleration in magnitude (speed times yaw rate), m/s².
    #[serde(deserialize_with = "crate::number_or_null")]
    pub max_lateral_accel_mps2: f64,
    /// The largest change of the applied acceleration in magnitude, m/s³.
    #[serde(deserialize_with = "crate::number_or_null")]
    pub max_jerk_mps3: f64,
    /// Changes to a free lane of the ego's own direction.
    pub lane_changes: u64,
    /// Paths planned again after the ego waited for a gap in oncoming traffic (the plan
    /// before the wait was timed for agents that have since moved on).
    pub plan_refreshes: u64,
    /// How close the ego came to each agent, in the scenario's order.
    pub agents: Vec<AgentSummaryView>,
    /// Steps whose tracker solve failed and used the fallback.
    pub mpc_fallbacks: u64,
    /// The `KEY=VALUE` settings the run was made with besides its files (`run --set`, a
    /// sweep's point, `overrides` of `POST /v1/runs`), in the order given; left out when none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub overrides: Vec<OverrideView>,
    /// The seed of a stochastic run (the scenario's `[noise]`, after overrides); left out
    /// when the run is deterministic.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_seed: Option<u64>,
}

/// One setting given outside the files: a scenario key or a stakeholder's `param` or
/// `threshold`, and its value as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OverrideView {
    #[schema(example = "driver.t_th")]
    pub key: String,
    #[schema(example = "8 s")]
    pub value: String,
}

/// How close the ego came to one agent over the run: what a safety engineer checks first.
/// `null`: not measured (a run stored by an older build keeps only the least reference-point
/// distance) or, for the lateral clearance and the time to contact, the situation never arose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct AgentSummaryView {
    #[schema(example = "c1")]
    pub id: String,
    pub kind: AgentKindView,
    /// The least distance between the two bodies, m; when it was, s; the ego's speed then,
    /// m/s.
    pub min_clearance_m: Option<f64>,
    pub min_clearance_t_s: Option<f64>,
    pub ego_speed_at_min_clearance_mps: Option<f64>,
    /// The least distance between the bodies while they were alongside (overlapping along
    /// the road), m: the passing distance the rules speak of.
    pub min_clearance_alongside_m: Option<f64>,
    /// The paper's distance at its least: between the reference points (rear axle, rear
    /// wheel), m.
    pub min_ref_distance_m: Option<f64>,
    /// The shortest time to contact at constant velocities, s (`null`: never on a collision
    /// course within 10 s).
    pub min_ttc_s: Option<f64>,
}

impl From<&Summary> for SummaryView {
    fn from(s: &Summary) -> SummaryView {
        SummaryView {
            scenario: s.scenario.clone(),
            mode: s.mode.into(),
            end: s.end.into(),
            reached_goal: s.reached_goal,
            time_to_goal_s: s.time_to_goal_s,
            collision: s.collision,
            off_road: s.off_road,
            steps: s.steps,
            simulated_s: s.simulated_s,
            replans: s
                .replans
                .iter()
                .map(|r| ReplanBriefView {
                    t_s: r.t_s,
                    stakeholder: r.stakeholder.clone(),
                    term: r.term.clone(),
                    score: r.score,
                    threshold: r.threshold,
                })
                .collect(),
            min_score: s.min_score.clone(),
            final_score: s.final_score.clone(),
            max_oncoming_intrusion_m: s.max_oncoming_intrusion_m,
            time_in_oncoming_lane_s: s.time_in_oncoming_lane_s,
            max_lateral_accel_mps2: s.max_lateral_accel_mps2,
            max_jerk_mps3: s.max_jerk_mps3,
            lane_changes: s.lane_changes,
            plan_refreshes: s.plan_refreshes,
            agents: s
                .agents
                .iter()
                .map(|a| AgentSummaryView {
                    id: a.id.clone(),
                    kind: a.kind.into(),
                    min_clearance_m: a.min_clearance_m,
                    min_clearance_t_s: a.min_clearance_t_s,
                    ego_speed_at_min_clearance_mps: a.ego_speed_at_min_clearance_mps,
                    min_clearance_alongside_m: a.min_clearance_alongside_m,
                    min_ref_distance_m: a.min_ref_distance_m,
                    min_ttc_s: a.min_ttc_s,
                })
                .collect(),
            mpc_fallbacks: s.mpc_fallbacks,
            overrides: s
                .overrides
                .iter()
                .map(|(key, value)| OverrideView {
                    key: key.clone(),
                    value: value.clone(),
                })
                .collect(),
            noise_seed: s.noise_seed,
        }
    }
}
