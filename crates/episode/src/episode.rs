//! One run of a scenario in the closed loop: simulator, planner, tracker and supervisor,
//! stepped one control period at a time. Synchronous and deterministic: the same scenario,
//! stakeholders and mode give the same records, bit for bit.

use crate::decision::DecisionPolicy;
use crate::noise::Perception;
use crate::records::{
    AgentRecord, AgentSummary, DecisionRecord, EndReason, Explanation, NamedValues, PlannerChange,
    ReferenceRecord, ReplanBrief, ReplanRecord, ReplanStatus, SolverRecord, SolverStatus,
    StepRecord, StepTiming, Summary,
};
use crate::scenario::Scenario;
use crate::signals::{SignalWriter, Signals, agent_refs};
use reasonable_base::settings::SettingError;
use reasonable_control::reference::ReferenceInfo;
use reasonable_control::{Mpc, MpcOutcome};
use reasonable_drive::{
    AttemptStatus, Driver, PlanAttempt, predicted_obstacles, sample_path, standing_obstacles,
};
use reasonable_dsl::Program;
use reasonable_plan::{CostBreakdown, Path};
use reasonable_sim::agent::AgentState;
use reasonable_sim::vehicle::{BicycleModel, Input};
use reasonable_sim::world::World;
use reasonable_supervisor::trigger::Decision;
use reasonable_supervisor::{Mode, Supervisor, Verdict};

mod decide;

/// What one call of [`Episode::step`] produced.
#[derive(Debug, Clone)]
pub struct StepOutcome {
    pub record: StepRecord,
    pub timing: StepTiming,
    /// The explanation, when this step replanned.
    pub replan: Option<ReplanRecord>,
    /// The summary, when the run ended at this step (its record is the terminal state).
    pub end: Option<Summary>,
}

/// Running extremes for the summary.
#[derive(Debug, Clone)]
struct RunStats {
    max_oncoming_intrusion_m: f64,
    time_in_oncoming_lane_s: f64,
    max_lateral_accel_mps2: f64,
    max_jerk_mps3: f64,
    /// One per agent, in the world's order.
    agents: Vec<AgentStats>,
    off_road: bool,
    replans: Vec<ReplanBrief>,
}

/// The running extremes of one agent's measures.
#[derive(Debug, Clone, Copy)]
struct AgentStats {
    min_clearance_m: f64,
    min_clearance_t_s: f64,
    ego_speed_at_min_clearance_mps: f64,
    min_clearance_alongside_m: f64,
    min_ref_distance_m: f64,
    min_ttc_s: f64,
}

impl AgentStats {
    const NONE: AgentStats = AgentStats {
        min_clearance_m: f64::INFINITY,
        min_clearance_t_s: f64::NAN,
        ego_speed_at_min_clearance_mps: f64::NAN,
        min_clearance_alongside_m: f64::INFINITY,
        min_ref_distance_m: f64::INFINITY,
        min_ttc_s: f64::INFINITY,
    };
}

/// A scenario being run.
#[derive(Debug)]
pub struct Episode {
    scenario: Scenario,
    mode: Mode,
    world: World,
    /// The ego's driving stack: its path, reference and tracker.
    driver: Driver,
    /// The index of the path the records last gave the points of (`None`: none yet).
    path_recorded: Option<u32>,
    /// The stakeholders' supervisor, when the run has any.
    supervisor: Option<Supervisor>,
    signal_writer: SignalWriter,
    /// The tracker the `reasons` decision policy rolls candidates out with (a second one, so
    /// that predicting never disturbs the run's own).
    rollout_mpc: Mpc,
    /// What the response under way predicted, under the `reasons` policy.
    watch: Option<decide::Watch>,
    /// What the ego perceives of the agents, in a run with perception noise.
    perception: Option<Perception>,
    /// The overrides the scenario and stakeholders were made with, for the summary.
    overrides: Vec<(String, String)>,
    stats: RunStats,
    ended: bool,
}

impl Episode {
    /// Sets up the world, the planner, the tracker, and plans the initial path (with the
    /// initial weights: the oncoming lane forbidden, moving agents not obstacles, standing ones
    /// are). If that plan
    /// fails, the ego follows a straight path to the goal (the safe fallback) and the status
    /// is kept in the first step's record.
    /// `stakeholders` must be compiled against the standard vocabulary (they are built for the
    /// scenario's agents here); without any the run records no scores and never replans.
    pub fn new(
        scenario: Scenario,
        stakeholders: Option<Program>,
        mode: Mode,
    ) -> Result<Self, Vec<SettingError>> {
        scenario.validate()?;
        let dt_s = scenario.time.dt_s;
        let model = BicycleModel::new(scenario.ego.vehicle.clone(), scenario.ego.limits.clone())?;
        let rollout_mpc = Mpc::new(&scenario.mpc, &model, dt_s)?;
        let mut agents = scenario.agents();
        if let Some(noise) = &scenario.noise {
            // Drawn past the time limit, so that the last step has a true state too.
            noise.apply_to_motion(&mut agents, &scenario.road(), scenario.time.limit_s + 1.0);
        }
        let world = World::new(
            scenario.road(),
            model,
            scenario.ego.initial_state(),
            agents,
            dt_s,
        );
        let perception = scenario
            .noise
            .as_ref()
            .and_then(|n| n.perception(&world.agents));
        let driver = Driver::new(scenario.drive_settings(), &world)?;
        let agent_count = world.agents.len();
        let agents = agent_refs(world.agents.iter().map(|a| (a.id.as_str(), a.kind)));
        let supervisor = stakeholders.map(|program| {
            Supervisor::new(
                program.with_agents(&agents),
                scenario.supervision.policy.clone(),
                mode,
            )
        });
        Ok(Self {
            mode,
            world,
            driver,
            path_recorded: None,
            supervisor,
            signal_writer: SignalWriter::new(agent_count),
            rollout_mpc,
            watch: None,
            perception,
            overrides: Vec::new(),
            stats: RunStats {
                max_oncoming_intrusion_m: 0.0,
                time_in_oncoming_lane_s: 0.0,
                max_lateral_accel_mps2: 0.0,
                max_jerk_mps3: 0.0,
                agents: vec![AgentStats::NONE; agent_count],
                off_road: false,
                replans: Vec::new(),
            },
            ended: false,
            scenario,
        })
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// The stakeholders as evaluated in this run (a bound one once per matching agent:
    /// `cyclist[c1]`).
    pub fn stakeholder_names(&self) -> Vec<String> {
        self.supervisor.as_ref().map_or_else(Vec::new, |s| {
            s.program()
                .stakeholders()
                .iter()
                .map(|st| st.name.clone())
                .collect()
        })
    }

    /// The path being followed now.
    pub fn path(&self) -> &Path {
        self.driver.path()
    }

    /// Records in the summary the `KEY=VALUE` overrides the run was made with (the episode
    /// gets the scenario and stakeholders with them applied already).
    pub fn record_overrides(&mut self, overrides: Vec<(String, String)>) {
        self.overrides = overrides;
    }

    /// The agents as the ego last saw them, in a run with perception noise (the world holds
    /// the true ones).
    pub fn observed_agents(&self) -> Option<&[AgentState]> {
        self.perception.as_ref().map(Perception::observed)
    }

    /// The world as the ego perceives it for this step's decisions, when it perceives with
    /// noise; else the world stays the truth. Returns the signals it decides from.
    fn perceive(&mut self, truth: Signals) -> Signals {
        match &mut self.perception {
            Some(p) => {
                p.perceive(&mut self.world);
                Signals::of(&self.world, &self.scenario.goal)
            }
            None => truth,
        }
    }

    /// The true agents back in the world (before it steps and anything is recorded).
    fn see_truth(&mut self) {
        if let Some(p) = &mut self.perception {
            p.restore(&mut self.world);
        }
    }

    /// Advances one control step. `None` once the run has ended.
    pub fn step(&mut self) -> Option<StepOutcome> {
        if self.ended {
            return None;
        }
        let t_s = self.world.time_s();
        let dt_s = self.world.dt_s;
        // The summary's measures and the end are the truth's; the decisions, what is seen.
        let signals = Signals::of(&self.world, &self.scenario.goal);
        self.observe(&signals);
        let end = self.end_condition();
        let signals = self.perceive(signals);
        self.recheck_response(t_s);
        let frame = self.signal_writer.write(&signals);
        let verdict = match (self.supervisor.as_mut(), end) {
            (Some(supervisor), Some(_)) => supervisor.final_step(frame, t_s, dt_s),
            (Some(supervisor), None) => supervisor.step(frame, t_s, dt_s),
            (None, _) => Verdict::Aligned,
        };
        let decision = verdict.decision();

        if let Some(end) = end {
            self.see_truth();
            let record = self.record(&signals, decision, None, None);
            self.ended = true;
            let summary = self.summary(end, &record);
            return Some(StepOutcome {
                timing: StepTiming {
                    step: record.step,
                    mpc_solve_s: 0.0,
                    plan_s: None,
                },
                record,
                replan: None,
                end: Some(summary),
            });
        }

        let (replan, plan_s) = match verdict {
            Verdict::Replan(why) => {
                let (record, plan_s) = match self.scenario.supervision.decision.policy {
                    DecisionPolicy::Paper => self.replan(&signals, *why),
                    DecisionPolicy::Reasons => self.decide(&signals, *why),
                };
                (Some(record), Some(plan_s))
            }
            _ => (None, None),
        };

        let control = self.driver.control(&self.world, t_s);
        let outcome = control.outcome;
        let info = control.info;
        let record_before_step = self.world.step;
        self.see_truth();
        self.world.step(outcome.input);
        let mut record = self.record(&signals, decision, Some(&outcome), Some(&info));
        record.step = record_before_step;
        record.input = self.world.applied;
        let path_index = self.driver.path_index();
        if self.path_recorded != Some(path_index) {
            // The path changed (or this is the first step): its points, once.
            record.reference.plan = Some(sample_path(self.driver.path()));
            self.path_recorded = Some(path_index);
        }
        Some(StepOutcome {
            timing: StepTiming {
                step: record.step,
                mpc_solve_s: outcome.solve_time_s,
                plan_s,
            },
            record,
            replan,
            end: None,
        })
    }

    /// Runs to the end, handing every outcome to `sink`; returns the summary.
    pub fn run(&mut self, mut sink: impl FnMut(&StepOutcome)) -> Option<Summary> {
        while let Some(outcome) = self.step() {
            sink(&outcome);
            if let Some(summary) = outcome.end {
                return Some(summary);
            }
        }
        None
    }

    /// Ends the run from outside (a cancel): the summary of what was recorded so far.
    pub fn cancel(&mut self) -> Summary {
        let signals = Signals::of(&self.world, &self.scenario.goal);
        let record = self.record(&signals, self.terminal_decision(), None, None);
        self.ended = true;
        self.summary(EndReason::Cancelled, &record)
    }

    /// The decision recorded at the last step: aligned, or held back because the run ended.
    fn terminal_decision(&self) -> Decision {
        self.supervisor
            .as_ref()
            .map_or(Decision::Aligned, Supervisor::decision_at_end)
    }

    fn observe(&mut self, signals: &Signals) {
        let ego = &signals.ego;
        let stats = &mut self.stats;
        stats.max_oncoming_intrusion_m = stats.max_oncoming_intrusion_m.max(-ego.lateral_offset);
        stats.time_in_oncoming_lane_s =
            stats.time_in_oncoming_lane_s.max(ego.time_in_oncoming_lane);
        stats.max_lateral_accel_mps2 = stats
            .max_lateral_accel_mps2
            .max(ego.ego_lateral_accel.abs());
        stats.max_jerk_mps3 = stats.max_jerk_mps3.max(ego.ego_jerk.abs());
        stats.off_road |= self.world.off_road();
        for (a, m) in stats.agents.iter_mut().zip(&signals.agents) {
            if m.clearance < a.min_clearance_m {
                a.min_clearance_m = m.clearance;
                a.min_clearance_t_s = ego.t;
                a.ego_speed_at_min_clearance_mps = ego.ego_speed;
            }
            if m.alongside {
                a.min_clearance_alongside_m = a.min_clearance_alongside_m.min(m.clearance);
            }
            a.min_ref_distance_m = a.min_ref_distance_m.min(m.ref_distance);
            a.min_ttc_s = a.min_ttc_s.min(m.ttc);
        }
    }

    fn end_condition(&self) -> Option<EndReason> {
        let goal = &self.scenario.goal;
        if self.world.collision() {
            Some(EndReason::Collision)
        } else if goal.contains(&self.world.ego.pose())
            && self.world.ego.speed_mps.abs() <= goal.stop_speed_mps
        {
            Some(EndReason::Goal)
        } else if self.world.step >= self.scenario.time.max_steps() {
            Some(EndReason::TimeLimit)
        } else {
            None
        }
    }

    /// Replans from the current state with the replan weights and, if set, the VRU's predicted
    /// occupancy as an obstacle. A failed search keeps the old path (the safe fallback).
    fn replan(&mut self, signals: &Signals, mut reason: Explanation) -> (ReplanRecord, f64) {
        let weights_before = self.driver.weights();
        let weights_after = self.driver.planner_settings().replan_weights();
        let around_agents = self.scenario.supervision.agents_as_obstacles_on_replan;
        let obstacles = if around_agents {
            predicted_obstacles(&self.world)
        } else {
            standing_obstacles(&self.world)
        };
        let old_path = sample_path(self.driver.path());
        let attempt = self
            .driver
            .plan_from_here(&self.world, weights_after, &obstacles);
        let plan_s = attempt.plan_s;
        let mut planner = planner_change(&attempt);
        planner.traffic_rule_weight_before = finite(weights_before.traffic_rule);
        planner.traffic_rule_weight_after = finite(weights_after.traffic_rule);
        planner.vru_as_obstacle = around_agents;
        if let Some(path) = attempt.path {
            let path = self.driver.extended_to_goal(path);
            self.driver.follow(path, around_agents, weights_after);
            planner.adopted = true;
        } else {
            if let Some(supervisor) = &mut self.supervisor {
                supervisor.replan_failed();
            }
            let why = match &planner.detail {
                Some(detail) => format!("{}: {detail}", planner.status.as_str()),
                None => planner.status.as_str().to_owned(),
            };
            reason.sentence = format!(
                "{} The planner found no new path ({why}); the old one was kept.",
                reason.sentence
            );
        }
        let record = self.record_replan(signals, reason, planner, old_path, None);
        (record, plan_s)
    }

    /// The one builder of a replan's record (under either policy): its index and time, and
    /// the path now followed when the response changed it; the summary's brief too.
    fn record_replan(
        &mut self,
        signals: &Signals,
        reason: Explanation,
        planner: PlannerChange,
        old_path: Vec<[f64; 2]>,
        decision: Option<DecisionRecord>,
    ) -> ReplanRecord {
        let new_path = if planner.adopted {
            sample_path(self.driver.path())
        } else {
            Vec::new()
        };
        let record = ReplanRecord {
            index: self.supervisor.as_ref().map_or(0, Supervisor::replans),
            step: self.world.step,
            t_s: signals.ego.t,
            reason,
            planner,
            old_path,
            new_path,
            decision,
        };
        self.stats.replans.push(ReplanBrief {
            t_s: record.t_s,
            stakeholder: record.reason.stakeholder.clone(),
            term: record.reason.term.clone(),
            score: record.reason.score,
            threshold: record.reason.threshold,
        });
        record
    }

    /// Under the `reasons` policy, while a response is under way: a score below what the
    /// response predicted for it, or the prediction's horizon passed, makes a new decision
    /// possible (the trigger still keeps its minimum interval and budget).
    fn recheck_response(&mut self, t_s: f64) {
        let (Some(watch), Some(supervisor)) = (&self.watch, &mut self.supervisor) else {
            return;
        };
        let scores = supervisor.evaluation();
        let n = supervisor.program().stakeholders().len();
        if watch.departed((0..n).map(|i| scores.score(i)), t_s) {
            supervisor.rearm();
            self.watch = None;
        }
    }

    fn record(
        &self,
        signals: &Signals,
        decision: Decision,
        outcome: Option<&MpcOutcome>,
        info: Option<&ReferenceInfo>,
    ) -> StepRecord {
        let solver = match outcome {
            Some(o) => SolverRecord {
                status: SolverStatus::Mpc(o.status),
                iterations: o.iterations,
                fallback: o.fallback_used,
            },
            None => SolverRecord {
                status: SolverStatus::Idle,
                iterations: 0,
                fallback: false,
            },
        };
        let path_index = self.driver.path_index();
        let reference = match info {
            Some(i) => ReferenceRecord {
                path: path_index,
                progress_m: i.progress_m,
                lateral_error_m: i.lateral_error_m,
                stop_at_m: i.stop_at_m,
                conflict_predicted: i.conflict_predicted,
                plan: None,
            },
            None => ReferenceRecord {
                path: path_index,
                progress_m: f64::NAN,
                lateral_error_m: f64::NAN,
                stop_at_m: f64::NAN,
                conflict_predicted: false,
                plan: None,
            },
        };
        StepRecord {
            step: self.world.step,
            t_s: signals.ego.t,
            ego: self.world.ego,
            agents: self
                .world
                .agents
                .iter()
                .zip(&self.world.agent_states)
                .zip(&signals.agents)
                .map(|((a, s), m)| AgentRecord {
                    id: a.id.clone(),
                    kind: a.kind,
                    x_m: s.pose.x_m,
                    y_m: s.pose.y_m,
                    heading_rad: s.pose.heading_rad,
                    speed_mps: s.speed_mps,
                    signals: NamedValues(
                        m.named()
                            .iter()
                            .map(|(n, v)| ((*n).to_owned(), *v))
                            .collect(),
                    ),
                })
                .collect(),
            input: Input::default(),
            signals: (&signals.ego).into(),
            stakeholders: self
                .supervisor
                .as_ref()
                .map(Supervisor::record)
                .unwrap_or_default(),
            decision,
            solver,
            reference,
        }
    }

    fn summary(&self, end: EndReason, last: &StepRecord) -> Summary {
        Summary {
            scenario: self.scenario.scenario.name.clone(),
            mode: self.mode,
            end,
            reached_goal: end == EndReason::Goal,
            time_to_goal_s: (end == EndReason::Goal).then_some(last.t_s),
            collision: end == EndReason::Collision,
            off_road: self.stats.off_road,
            steps: last.step + 1,
            simulated_s: last.t_s,
            replans: self.stats.replans.clone(),
            min_score: self
                .supervisor
                .as_ref()
                .map(Supervisor::min_scores)
                .unwrap_or_default(),
            final_score: self
                .supervisor
                .as_ref()
                .map(Supervisor::scores)
                .unwrap_or_default(),
            max_oncoming_intrusion_m: self.stats.max_oncoming_intrusion_m,
            time_in_oncoming_lane_s: self.stats.time_in_oncoming_lane_s,
            max_lateral_accel_mps2: self.stats.max_lateral_accel_mps2,
            max_jerk_mps3: self.stats.max_jerk_mps3,
            lane_changes: self.driver.lane_changes(),
            plan_refreshes: self.driver.plan_refreshes(),
            agents: self
                .world
                .agents
                .iter()
                .zip(&self.stats.agents)
                .map(|(agent, a)| {
                    let measured = |v: f64| v.is_finite().then_some(v);
                    AgentSummary {
                        id: agent.id.clone(),
                        kind: agent.kind,
                        min_clearance_m: measured(a.min_clearance_m),
                        min_clearance_t_s: measured(a.min_clearance_t_s),
                        ego_speed_at_min_clearance_mps: measured(a.ego_speed_at_min_clearance_mps),
                        min_clearance_alongside_m: measured(a.min_clearance_alongside_m),
                        min_ref_distance_m: measured(a.min_ref_distance_m),
                        min_ttc_s: measured(a.min_ttc_s),
                    }
                })
                .collect(),
            mpc_fallbacks: self.driver.mpc_fallbacks(),
            noise_seed: self.scenario.noise.as_ref().map(|n| n.seed),
            overrides: self.overrides.clone(),
        }
    }
}

/// A planner's search as the records tell it (the weights, the agents as obstacles and the
/// adoption are the caller's to fill in).
fn planner_change(attempt: &PlanAttempt) -> PlannerChange {
    PlannerChange {
        status: match attempt.status {
            AttemptStatus::Search(status) => ReplanStatus::Search(status),
            AttemptStatus::Refused => ReplanStatus::InvalidRequest,
        },
        detail: attempt.detail.clone(),
        traffic_rule_weight_before: None,
        traffic_rule_weight_after: None,
        vru_as_obstacle: false,
        nodes_expanded: attempt.expanded,
        cost: attempt.cost.as_ref().map(cost_values),
        adopted: false,
    }
}

/// The cost terms of a path, by name.
fn cost_values(c: &CostBreakdown) -> NamedValues {
    NamedValues(vec![
        ("length_m".to_owned(), c.length_m),
        ("smoothness_rad".to_owned(), c.smoothness_rad),
        ("clearance".to_owned(), c.clearance),
        ("traffic_rule_m2".to_owned(), c.traffic_rule_m2),
        ("total".to_owned(), c.total),
    ])
}

/// A weight as recorded: `None` for infinite (forbidden).
fn finite(w: f64) -> Option<f64> {
    w.is_finite().then_some(w)
}
