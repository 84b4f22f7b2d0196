//! The `reasons` decision policy in the closed loop: the candidate responses, their rollouts
//! from a copy of the current state, and the adoption of the one the rule chooses
//! ([`crate::decision`] holds the rule and its settings).
//!
//! A rollout runs the run's closed loop (the reference builder, the simulator with the
//! agents' declared motion) for `horizon_s` with a predictor in the MPC's place: by default
//! the cheap path tracker ([`PathTracker`], checked against the MPC's closed loop in the
//! tests below), or with `predictor = "mpc"` a second MPC. It evaluates every stakeholder
//! with the run's compiled program, its timers continuing from their current values. It
//! does not replan, change lanes or refresh a plan after a wait: it predicts the candidate as
//! it would be followed from now.

use reasonable_control::PathTracker;
use reasonable_control::reference::{AgentView, OncomingLanes, ReferenceBuilder};
use reasonable_drive::{
    Adoption, PlanAttempt, predicted_obstacles, sample_path, standing_obstacles,
};
use reasonable_plan::{CostWeights, Obstacle, Path};
use reasonable_sim::agent::{AgentKind, Travel};

use super::{Episode, finite, planner_change};
use crate::decision::{
    self, Choice, DecisionSettings, Judged, LATERAL_ACCEL_FLOOR, Predicted, Predictor,
};
use crate::records::{
    CandidateRecord, DecisionRecord, Explanation, NamedValues, PlannerChange, PredictedScore,
    ReplanRecord, ReplanStatus,
};
use crate::signals::{SignalWriter, Signals};

/// The candidate that keeps the current plan (always the first).
const KEEP: &str = "keep";

/// One candidate response.
struct Candidate {
    name: String,
    description: String,
    /// The path it follows (the current one for `keep` and `follow_back`).
    path: Option<Path>,
    planned_around: bool,
    weights: CostWeights,
    /// The reference builder it is followed with (its speed profile and following gap).
    reference: ReferenceBuilder,
    /// Whether it changes the path (not `keep`, `follow_back` or `wait`).
    new_path: bool,
    /// Whether its reference starts afresh (progress and stop latch forgotten) when it is
    /// rolled out and adopted: a new path or a new speed profile; `keep` and `wait` go on
    /// from the current one.
    fresh_reference: bool,
    attempt: Option<PlanAttempt>,
}

/// What a rollout predicts, beyond what the rule reads.
struct Rollout {
    predicted: Predicted,
    least_clearance_m: Vec<f64>,
    max_oncoming_intrusion_m: f64,
    /// The ego's predicted states, one per step (for the predictor's check).
    #[cfg(test)]
    trajectory: Vec<reasonable_sim::vehicle::VehicleState>,
}

/// What the chosen candidate predicted, to notice when the run departs from it.
#[derive(Debug, Clone)]
pub(super) struct Watch {
    least_score: Vec<f64>,
    until_t_s: f64,
    tolerance: f64,
}

impl Watch {
    /// Whether `scores` (now, at `t_s`) depart from the prediction: a score more than the
    /// tolerance below its predicted least, or the prediction's horizon has passed.
    pub(super) fn departed(&self, scores: impl Iterator<Item = f64>, t_s: f64) -> bool {
        t_s > self.until_t_s
            || scores
                .zip(&self.least_score)
                .any(|(s, least)| s.is_nan() || s < least - self.tolerance)
    }
}

impl Episode {
    /// Decides the response to a misalignment by the reasons it serves: builds the
    /// candidates, predicts each, lets the rule choose, adopts the choice and explains it.
    pub(super) fn decide(
        &mut self,
        signals: &Signals,
        mut reason: Explanation,
    ) -> (ReplanRecord, f64) {
        // Only a supervisor's verdict leads here; without one there is nothing to judge by.
        let Some(supervisor) = self.supervisor.as_ref() else {
            return self.replan(signals, reason);
        };
        let stakeholders = judged(supervisor.program());
        let titles: Vec<String> = supervisor
            .program()
            .stakeholders()
            .iter()
            .map(|s| s.title.clone())
            .collect();
        let started = std::time::Instant::now();
        let settings = self.scenario.supervision.decision.clone();
        let old_path = sample_path(self.driver.path());
        let weights_before = self.driver.weights();
        let candidates = self.candidates(&settings);
        let rollouts: Vec<Option<Rollout>> = candidates
            .iter()
            .map(|c| c.path.as_ref().map(|p| self.rollout(c, p, &settings)))
            .collect();
        let predictions: Vec<Option<Predicted>> = rollouts
            .iter()
            .map(|r| r.as_ref().map(|r| r.predicted.clone()))
            .collect();
        let choice = decision::choose(&settings, &stakeholders, &predictions, 0);
        let records =
            self.candidate_records(&candidates, &rollouts, &choice, &stakeholders, &titles);
        let sentence = choice_sentence(&records, &choice, &titles, &stakeholders);
        let chosen = &candidates[choice.chosen];
        let chosen_name = chosen.name.clone();

        // Adopt.
        let adopted = chosen.name != KEEP;
        if let Some(r) = &rollouts[choice.chosen] {
            self.watch = Some(Watch {
                least_score: r.predicted.least_score.clone(),
                until_t_s: signals.ego.t + settings.horizon_s,
                tolerance: settings.recheck_tolerance,
            });
        }
        let chosen = candidates.into_iter().nth(choice.chosen);
        let mut planner = PlannerChange {
            status: ReplanStatus::Kept,
            detail: None,
            traffic_rule_weight_before: finite(weights_before.traffic_rule),
            traffic_rule_weight_after: finite(weights_before.traffic_rule),
            vru_as_obstacle: self.driver.planned_around_agents(),
            nodes_expanded: 0,
            cost: None,
            adopted: false,
        };
        if let Some(c) = chosen {
            if let Some(a) = &c.attempt {
                let searched = planner_change(a);
                planner.status = searched.status;
                planner.detail = searched.detail;
                planner.nodes_expanded = searched.nodes_expanded;
                planner.cost = searched.cost;
            }
            planner.traffic_rule_weight_after = finite(c.weights.traffic_rule);
            planner.vru_as_obstacle = c.planned_around;
            planner.adopted = adopted;
            if adopted {
                self.driver.adopt(Adoption {
                    path: c.path.filter(|_| c.new_path),
                    planned_around_agents: c.planned_around,
                    weights: c.weights,
                    reference: c.reference,
                    fresh_reference: c.fresh_reference,
                });
            }
        }
        if let Some(supervisor) = &mut self.supervisor {
            supervisor.response_under_way();
        }
        reason.sentence = format!("{} {sentence}", reason.sentence);
        let decision = DecisionRecord {
            objective: settings.objective,
            horizon_s: settings.horizon_s,
            candidates: records,
            chosen: chosen_name,
            sentence,
        };
        let record = self.record_replan(signals, reason, planner, old_path, Some(decision));
        // Wall time of the whole decision (planning and rollouts), for the timings only, as
        // the planner measures its own.
        (record, started.elapsed().as_secs_f64())
    }

    /// The candidates, `keep` first.
    fn candidates(&mut self, settings: &DecisionSettings) -> Vec<Candidate> {
        let speed_max = self.world.model.limits().speed_max_mps();
        let current = self.driver.path().clone();
        let builder =
            |profile, following| ReferenceBuilder::new(profile, following, speed_max).ok();
        let mut out = vec![Candidate {
            name: KEEP.to_owned(),
            description: "keep the current plan".to_owned(),
            path: Some(current.clone()),
            planned_around: self.driver.planned_around_agents(),
            weights: self.driver.weights(),
            reference: self.driver.reference().clone(),
            new_path: false,
            fresh_reference: false,
            attempt: None,
        }];
        let mut following = self.scenario.following.clone();
        following.longitudinal_margin_m += settings.follow_gap_extra_m;
        if let Some(reference) = builder(self.scenario.speed_profile.clone(), following) {
            out.push(Candidate {
                name: "follow_back".to_owned(),
                description: format!(
                    "stay on the current path, {} m further back from whoever is ahead",
                    settings.follow_gap_extra_m
                ),
                path: Some(current.clone()),
                planned_around: self.driver.planned_around_agents(),
                weights: self.driver.weights(),
                reference,
                new_path: false,
                fresh_reference: true,
                attempt: None,
            });
        }
        if settings.wait_s > 0.0 && self.someone_to_wait_for() {
            let mut reference = self.driver.reference().clone();
            reference.hold(settings.wait_s);
            out.push(Candidate {
                name: "wait".to_owned(),
                description: format!(
                    "stop on the current path as soon as it can, wait {} s, then go on with it",
                    settings.wait_s
                ),
                path: Some(current.clone()),
                planned_around: self.driver.planned_around_agents(),
                weights: self.driver.weights(),
                reference,
                new_path: false,
                fresh_reference: false,
                attempt: None,
            });
        }
        let replan_weights = self.driver.planner_settings().replan_weights();
        let around = self.scenario.supervision.agents_as_obstacles_on_replan;
        let predicted = if around {
            predicted_obstacles(&self.world)
        } else {
            standing_obstacles(&self.world)
        };
        let paper_clearance = self.driver.planner_settings().passing_clearance_m;
        let mut passes: Vec<(String, String, f64, Option<f64>)> = vec![(
            "pass_paper".to_owned(),
            "overtake through the oncoming lane as the paper's planner does".to_owned(),
            0.0,
            None,
        )];
        let speeds: Vec<Option<f64>> = if settings.pass_speeds_kmh.is_empty() {
            vec![None]
        } else {
            settings.pass_speeds_kmh.iter().map(|s| Some(*s)).collect()
        };
        for c in &settings.pass_clearances_m {
            for v in &speeds {
                let (name, description) = match v {
                    None => (
                        format!("pass_{c}m"),
                        format!("overtake through the oncoming lane leaving {c} m to every agent"),
                    ),
                    Some(v) => (
                        format!("pass_{c}m_{v}kmh"),
                        format!(
                            "overtake through the oncoming lane leaving {c} m to every agent, at up to {v} km/h"
                        ),
                    ),
                };
                passes.push((name, description, (c - paper_clearance).max(0.0), *v));
            }
        }
        let mut seen: Vec<Vec<[f64; 2]>> = Vec::new();
        // One search per widening: the speeds of one clearance share its path (the planner
        // times its obstacles with the scenario's speed profile, not the candidate's).
        let mut searched: Vec<(f64, PlanAttempt)> = Vec::new();
        for (name, description, widen_m, speed) in passes {
            let attempt = match searched.iter().find(|(w, _)| *w == widen_m) {
                Some((_, a)) => a.clone(),
                None => {
                    let obstacles: Vec<Obstacle> =
                        predicted.iter().map(|o| o.widened(widen_m)).collect();
                    let a = self
                        .driver
                        .plan_from_here(&self.world, replan_weights, &obstacles);
                    searched.push((widen_m, a.clone()));
                    a
                }
            };
            let mut profile = self.scenario.speed_profile.clone();
            if let Some(v) = speed {
                profile.cruise_speed_kmh = v;
            }
            let Some(reference) = builder(profile, self.scenario.following.clone()) else {
                continue;
            };
            let path = attempt
                .path
                .clone()
                .map(|p| self.driver.extended_to_goal(p));
            // Distinct responses only: a clearance that gives the same path as a smaller
            // one (nothing to pass, or the road's width) is the same candidate.
            if let Some(p) = &path {
                let samples = sample_path(p);
                if speed.is_none() && seen.contains(&samples) {
                    continue;
                }
                seen.push(samples);
            }
            out.push(Candidate {
                name,
                description,
                path,
                planned_around: around,
                weights: replan_weights,
                reference,
                new_path: true,
                fresh_reference: true,
                attempt: Some(attempt),
            });
        }
        if self.world.road.settings.lanes_each_way > 1 {
            let obstacles = predicted_obstacles(&self.world);
            let attempt =
                self.driver
                    .plan_from_here(&self.world, self.driver.weights(), &obstacles);
            if let Some(reference) = builder(
                self.scenario.speed_profile.clone(),
                self.scenario.following.clone(),
            ) {
                out.push(Candidate {
                    name: "lane_change".to_owned(),
                    description: "change to a free lane of the own direction".to_owned(),
                    path: attempt
                        .path
                        .clone()
                        .map(|p| self.driver.extended_to_goal(p)),
                    planned_around: true,
                    weights: self.driver.weights(),
                    reference,
                    new_path: true,
                    fresh_reference: true,
                    attempt: Some(attempt),
                });
            }
        }
        out
    }

    /// Whether anyone ahead is one a car stops and waits for: a pedestrian, or a road user
    /// coming the other way or crossing. Behind a cyclist or a car riding the ego's way the
    /// choice is to follow or pass; a stop there would only fall further behind (and the
    /// paper's driver counts only time spent following closely, so it would cost them
    /// nothing within the horizon).
    fn someone_to_wait_for(&self) -> bool {
        let ego = self.world.ego.pose();
        self.world
            .agents
            .iter()
            .zip(&self.world.agent_states)
            .any(|(agent, state)| {
                let ahead = (state.pose.position() - ego.position()).dot(&ego.forward()) > 0.0;
                ahead
                    && (agent.kind == AgentKind::Pedestrian
                        || matches!(
                            state.travel_on(&self.world.road),
                            Travel::Oncoming | Travel::Crossing
                        ))
            })
    }

    /// Follows `path` from a copy of now for the horizon, evaluating every stakeholder.
    fn rollout(&mut self, c: &Candidate, path: &Path, settings: &DecisionSettings) -> Rollout {
        let mut world = self.world.clone();
        let mut reference = c.reference.clone();
        if c.fresh_reference {
            reference.reset();
        }
        let mut points = self.driver.reference_points().to_vec();
        // As adopting it would: a new path starts the tracker cold (it tracked the old one).
        if settings.predictor == Predictor::Mpc {
            if c.new_path {
                self.rollout_mpc.reset();
            } else {
                self.rollout_mpc.continue_from(self.driver.mpc());
            }
        }
        let mut evaluator = self.supervisor.as_ref().map(|s| s.evaluator().clone());
        let n_stakeholders = self
            .supervisor
            .as_ref()
            .map_or(0, |s| s.program().stakeholders().len());
        let mut writer = SignalWriter::new(world.agents.len());
        let mut least_score = vec![f64::INFINITY; n_stakeholders];
        let mut least_score_t_s = vec![f64::NAN; n_stakeholders];
        let mut least_clearance_m = vec![f64::INFINITY; world.agents.len()];
        let mut max_intrusion = 0.0_f64;
        let mut max_lateral_accel_mps2 = 0.0_f64;
        let (mut collision, mut off_road) = (false, false);
        let y0 = world.ego.y_m;
        let dt_s = world.dt_s;
        let tracker = PathTracker::for_mpc(&self.scenario.mpc.weights, world.model.limits());
        let wheelbase_m = world.model.geometry().wheelbase_m;
        #[cfg(test)]
        let mut trajectory = Vec::new();
        let steps = (settings.horizon_s / dt_s).round() as usize;
        let goal = &self.scenario.goal;
        for _ in 0..steps {
            let views = AgentView::all_in(&world, c.planned_around);
            let info = reference.build(
                path,
                &world.ego,
                &world.model,
                &views,
                &OncomingLanes(world.road.oncoming_lanes()),
                dt_s,
                &mut points,
            );
            drop(views);
            let input = match settings.predictor {
                Predictor::Tracking => tracker.input(
                    path,
                    info.progress_m,
                    &world.ego,
                    wheelbase_m,
                    &points,
                    dt_s,
                ),
                Predictor::Mpc => {
                    self.rollout_mpc
                        .step(&world.ego, world.applied, &points)
                        .input
                }
            };
            world.step(input);
            #[cfg(test)]
            trajectory.push(world.ego);
            let signals = Signals::of(&world, goal);
            if let Some(ev) = evaluator.as_mut() {
                let e = ev.step(writer.write(&signals), dt_s);
                for (i, least) in least_score.iter_mut().enumerate() {
                    let s = e.score(i);
                    if s < *least || s.is_nan() {
                        *least = if s.is_nan() { 0.0 } else { s };
                        least_score_t_s[i] = signals.ego.t;
                    }
                }
            }
            for (least, m) in least_clearance_m.iter_mut().zip(&signals.agents) {
                *least = least.min(m.clearance);
            }
            max_intrusion = max_intrusion.max(-signals.ego.lateral_offset);
            max_lateral_accel_mps2 =
                max_lateral_accel_mps2.max(signals.ego.ego_lateral_accel.abs());
            off_road |= world
                .ego_corners()
                .iter()
                .any(|&c| world.road.inside_edge_m(c) < settings.road_edge_margin_m);
            if world.collision() {
                collision = true;
                break;
            }
            // Within the predictor's tolerance of contact is a predicted collision too; the
            // rollout goes on, to predict the rest.
            collision |= signals
                .agents
                .iter()
                .any(|m| m.clearance < settings.collision_margin_m);
            if goal.contains(&world.ego.pose()) && world.ego.speed_mps.abs() <= goal.stop_speed_mps
            {
                break;
            }
        }
        // A stakeholder whose score never dropped during the rollout keeps today's.
        if let Some(s) = self.supervisor.as_ref() {
            let ev = s.evaluation();
            for (i, least) in least_score.iter_mut().enumerate() {
                if !least.is_finite() {
                    *least = ev.score(i);
                    least_score_t_s[i] = world.time_s();
                }
            }
        }
        Rollout {
            predicted: Predicted {
                least_score,
                least_score_t_s,
                collision,
                off_road,
                progress_m: world.ego.y_m - y0,
                max_lateral_accel_mps2,
            },
            least_clearance_m,
            max_oncoming_intrusion_m: max_intrusion.max(0.0),
            #[cfg(test)]
            trajectory,
        }
    }

    fn candidate_records(
        &self,
        candidates: &[Candidate],
        rollouts: &[Option<Rollout>],
        choice: &Choice,
        stakeholders: &[Judged],
        titles: &[String],
    ) -> Vec<CandidateRecord> {
        let chosen_description = candidates[choice.chosen].description.clone();
        let max_lateral_accel_mps2 = self.scenario.supervision.decision.max_lateral_accel_mps2;
        candidates
            .iter()
            .zip(rollouts)
            .zip(&choice.judgements)
            .enumerate()
            .map(|(i, ((c, r), j))| {
                let predicted = r.as_ref().map_or_else(Vec::new, |r| {
                    stakeholders
                        .iter()
                        .enumerate()
                        .map(|(s, st)| PredictedScore {
                            stakeholder: st.name.clone(),
                            least: r.predicted.least_score[s],
                            at_s: r.predicted.least_score_t_s[s],
                            threshold: st.threshold,
                        })
                        .collect()
                });
                let why_not = (i != choice.chosen).then(|| match r {
                    None => "the planner found no path for it".to_owned(),
                    Some(r) if r.predicted.collision => format!(
                        "it is predicted to collide, or to come within {} m of a road user",
                        self.scenario.supervision.decision.collision_margin_m
                    ),
                    Some(r) if r.predicted.off_road => {
                        format!(
                            "it is predicted to leave the road, or to come within {} m of its edge",
                            self.scenario.supervision.decision.road_edge_margin_m
                        )
                    }
                    Some(r) if !j.floors_broken.is_empty() => {
                        let mut parts = Vec::new();
                        if j.floors_broken.iter().any(|f| f == LATERAL_ACCEL_FLOOR) {
                            parts.push(format!(
                                "it would turn the car at {:.1} m/s², above the comfort floor of {} m/s²",
                                r.predicted.max_lateral_accel_mps2,
                                max_lateral_accel_mps2.unwrap_or(f64::INFINITY)
                            ));
                        }
                        let others: Vec<&str> = j
                            .floors_broken
                            .iter()
                            .map(String::as_str)
                            .filter(|f| *f != LATERAL_ACCEL_FLOOR)
                            .collect();
                        if !others.is_empty() {
                            parts.push(format!("it breaks the floor of {}", others.join(", ")));
                        }
                        parts.join("; ")
                    }
                    Some(r) => {
                        let worst = worst(stakeholders, &r.predicted);
                        match worst {
                            Some(w)
                                if choice.judgements[choice.chosen].objective - j.objective
                                    > 1e-6 =>
                            {
                                format!(
                                    "{}'s score would fall to {:.2}",
                                    titles[w], r.predicted.least_score[w]
                                )
                            }
                            _ => format!(
                                "it is predicted to do no better than to {chosen_description}"
                            ),
                        }
                    }
                });
                CandidateRecord {
                    name: c.name.clone(),
                    description: c.description.clone(),
                    planned: c.path.is_some(),
                    predicted,
                    least_clearance_m: NamedValues(
                        self.world
                            .agents
                            .iter()
                            .enumerate()
                            .map(|(a, agent)| {
                                (
                                    agent.id.clone(),
                                    r.as_ref().map_or(f64::NAN, |r| r.least_clearance_m[a]),
                                )
                            })
                            .collect(),
                    ),
                    collision: r.as_ref().is_some_and(|r| r.predicted.collision),
                    off_road: r.as_ref().is_some_and(|r| r.predicted.off_road),
                    progress_m: r.as_ref().map_or(f64::NAN, |r| r.predicted.progress_m),
                    max_oncoming_intrusion_m: r
                        .as_ref()
                        .map_or(f64::NAN, |r| r.max_oncoming_intrusion_m),
                    floors_broken: j.floors_broken.clone(),
                    objective: j.objective,
                    chosen: i == choice.chosen,
                    why_not,
                    path: c.path.as_ref().map_or_else(Vec::new, sample_path),
                }
            })
            .collect()
    }
}

/// The stakeholder with the least margin to threshold in a prediction.
/// The stakeholder instances a decision judges by, in the program's order.
fn judged(program: &reasonable_dsl::Program) -> Vec<Judged> {
    program
        .stakeholders()
        .iter()
        .map(|s| Judged {
            name: s.name.clone(),
            threshold: s.threshold,
        })
        .collect()
}

fn worst(stakeholders: &[Judged], p: &Predicted) -> Option<usize> {
    (0..stakeholders.len()).min_by(|&a, &b| {
        let m = |i: usize| p.least_score[i] - stakeholders[i].threshold;
        m(a).total_cmp(&m(b))
    })
}

/// "Chose to overtake ... : every predicted score stays at or above its threshold (the least,
/// the cyclist c1's, 0.74). Not chosen: keeping the current plan (the driver's score would
/// fall to 0.09), ..."
fn choice_sentence(
    records: &[CandidateRecord],
    choice: &Choice,
    titles: &[String],
    stakeholders: &[Judged],
) -> String {
    let chosen = &records[choice.chosen];
    let verb = if chosen.name == KEEP {
        "Kept the current plan".to_owned()
    } else {
        format!("Chose to {}", chosen.description)
    };
    let quality = match chosen
        .predicted
        .iter()
        .enumerate()
        .min_by(|(_, a), (_, b)| (a.least - a.threshold).total_cmp(&(b.least - b.threshold)))
    {
        Some((i, least)) if least.least >= least.threshold => format!(
            "every predicted score stays at or above its threshold (the least, {}'s, {:.2} at {:.1} s)",
            titles[i], least.least, least.at_s
        ),
        Some((i, least)) => format!(
            "the best predicted outcome of {} candidates: the least margin is {}'s, {:.2} against {} at {:.1} s",
            records.len(),
            titles[i],
            least.least,
            stakeholders[i].threshold,
            least.at_s
        ),
        None => "no stakeholder to judge by".to_owned(),
    };
    let not_chosen: Vec<String> = records
        .iter()
        .filter(|r| !r.chosen)
        .map(|r| {
            format!(
                "to {} ({})",
                r.description,
                r.why_not.clone().unwrap_or_default()
            )
        })
        .collect();
    if not_chosen.is_empty() {
        format!("{verb}: {quality}.")
    } else {
        format!("{verb}: {quality}. Not chosen: {}.", not_chosen.join("; "))
    }
}

#[cfg(test)]
mod tests {
    //! The tracking predictor against the MPC's closed loop, candidate by candidate, from the
    //! state of every decision of the paper's and the oncoming-car scenario.

    use super::*;
    use crate::decision::DecisionPolicy;
    use crate::scenario::Scenario;
    use reasonable_base::text::Source;
    use reasonable_dsl::{Program, Vocabulary, compile};
    use reasonable_supervisor::Mode;

    /// Tolerances of the tracking predictor against the MPC, per candidate over the 10 s
    /// horizon: the largest distance between the two predicted rear-axle positions at the
    /// same step, m; the least body clearance to each agent, m; each stakeholder's least
    /// score. Measured (2026-12-20, every decision of the three scenarios below): positions
    /// within 0.86 m (2.77 m, for the widest pass with the oncoming car, before the
    /// reference slowed for bends), clearances within 0.23 m, scores within 0.017. The rule
    /// reads the clearances (through the stakeholders) and the scores.
    const POSITION_TOLERANCE_M: f64 = 1.0;
    const CLEARANCE_TOLERANCE_M: f64 = 0.3;
    const SCORE_TOLERANCE: f64 = 0.03;

    fn repo_file(path: &str) -> String {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        std::fs::read_to_string(root.join(path)).expect("a file of the repository")
    }

    fn program(examples: &[&str]) -> Program {
        let mut sources = crate::defaults::stakeholder_sources();
        for e in examples {
            let path = format!("stakeholders/examples/{e}.reasons");
            sources.push(Source::new(path.clone(), repo_file(&path)));
        }
        compile(&sources, &Vocabulary::standard())
            .program
            .expect("the stakeholders compile")
    }

    fn judged(file: &str) -> Scenario {
        let mut scenario =
            Scenario::parse(file, &repo_file(&format!("scenarios/{file}"))).expect("parses");
        scenario.supervision.decision.policy = DecisionPolicy::Reasons;
        scenario
    }

    /// The steps at which a run under the default predictor decides.
    fn decision_steps(scenario: &Scenario, program: &Program) -> Vec<u64> {
        let mut episode =
            Episode::new(scenario.clone(), Some(program.clone()), Mode::Supervised).expect("valid");
        let mut steps = Vec::new();
        while let Some(o) = episode.step() {
            if o.replan.as_ref().is_some_and(|r| r.decision.is_some()) {
                steps.push(o.record.step);
            }
        }
        steps
    }

    /// How far the tracking predictor is from the MPC for one candidate.
    #[derive(Debug)]
    struct Gap {
        candidate: String,
        position_m: f64,
        clearance_m: f64,
        score: f64,
    }

    /// From the state just before `step`'s decision: every candidate rolled out by both
    /// predictors; the gaps and each predictor's choice.
    fn compare(scenario: &Scenario, program: &Program, step: u64) -> (Vec<Gap>, Chosen) {
        let mut episode =
            Episode::new(scenario.clone(), Some(program.clone()), Mode::Supervised).expect("valid");
        for _ in 0..step {
            episode.step().expect("not ended");
        }
        let stakeholders =
            super::judged(episode.supervisor.as_ref().expect("supervised").program());
        let mut settings = scenario.supervision.decision.clone();
        let candidates = episode.candidates(&settings);
        let mut gaps = Vec::new();
        let mut predicted = [Vec::new(), Vec::new()];
        for c in &candidates {
            let Some(path) = &c.path else {
                predicted[0].push(None);
                predicted[1].push(None);
                continue;
            };
            settings.predictor = Predictor::Tracking;
            let t = episode.rollout(c, path, &settings);
            settings.predictor = Predictor::Mpc;
            let m = episode.rollout(c, path, &settings);
            assert_eq!(
                t.predicted.collision, m.predicted.collision,
                "step {step}, {}: collision",
                c.name
            );
            // Leaving the road is not compared alone: passes skirt the far edge, where a few
            // centimetres decide it; what it changes is the choice, checked below.
            if t.predicted.off_road != m.predicted.off_road {
                println!("step {step}, {}: off the road differs", c.name);
            }
            let position_m = t
                .trajectory
                .iter()
                .zip(&m.trajectory)
                .map(|(a, b)| (a.x_m - b.x_m).hypot(a.y_m - b.y_m))
                .fold(0.0, f64::max);
            let clearance_m = t
                .least_clearance_m
                .iter()
                .zip(&m.least_clearance_m)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let score = t
                .predicted
                .least_score
                .iter()
                .zip(&m.predicted.least_score)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            gaps.push(Gap {
                candidate: c.name.clone(),
                position_m,
                clearance_m,
                score,
            });
            predicted[0].push(Some(t.predicted));
            predicted[1].push(Some(m.predicted));
        }
        let by_tracking = decision::choose(&settings, &stakeholders, &predicted[0], 0);
        let by_mpc = decision::choose(&settings, &stakeholders, &predicted[1], 0);
        let judged_by_mpc = |i: usize| &by_mpc.judgements[i];
        (
            gaps,
            Chosen {
                tracking: candidates[by_tracking.chosen].name.clone(),
                mpc: candidates[by_mpc.chosen].name.clone(),
                floors_broken: judged_by_mpc(by_tracking.chosen).floors_broken.len(),
                floors_broken_best: judged_by_mpc(by_mpc.chosen).floors_broken.len(),
                objective: judged_by_mpc(by_tracking.chosen).objective,
                objective_best: judged_by_mpc(by_mpc.chosen).objective,
            },
        )
    }

    /// The choice on each predictor's predictions, and how the tracking predictor's choice
    /// fares on the MPC's.
    #[derive(Debug)]
    struct Chosen {
        tracking: String,
        mpc: String,
        floors_broken: usize,
        floors_broken_best: usize,
        objective: f64,
        objective_best: f64,
    }

    fn check(file: &str, program: &Program) {
        let scenario = judged(file);
        let steps = decision_steps(&scenario, program);
        assert!(!steps.is_empty(), "{file} decides");
        for step in steps {
            let (gaps, chosen) = compare(&scenario, program, step);
            assert!(gaps.len() >= 2, "{file}, step {step}: {gaps:?}");
            for g in &gaps {
                println!(
                    "{file} step {step} {:<12} position {:.3} m, clearance {:.3} m, score {:.3}",
                    g.candidate, g.position_m, g.clearance_m, g.score
                );
            }
            for g in &gaps {
                assert!(
                    g.position_m <= POSITION_TOLERANCE_M,
                    "{file}, step {step}: {g:?}"
                );
                assert!(
                    g.clearance_m <= CLEARANCE_TOLERANCE_M,
                    "{file}, step {step}: {g:?}"
                );
                assert!(g.score <= SCORE_TOLERANCE, "{file}, step {step}: {g:?}");
            }
            println!(
                "{file} step {step} chosen: {} by the tracking predictor, {} by the MPC",
                chosen.tracking, chosen.mpc
            );
            // What the tracking predictor chooses is, by the MPC's own prediction, as good
            // as the MPC's choice to the score tolerance (a near tie may go either way).
            assert!(
                chosen.floors_broken <= chosen.floors_broken_best
                    && chosen.objective >= chosen.objective_best - SCORE_TOLERANCE,
                "{file}, step {step}: {chosen:?}"
            );
        }
    }

    #[test]
    fn the_tracking_predictor_follows_the_mpc_in_the_papers_scenario() {
        check("cyclist_overtake.toml", &program(&[]));
    }

    #[test]
    fn the_tracking_predictor_follows_the_mpc_with_an_oncoming_car() {
        check("oncoming_car.toml", &program(&["oncoming_driver"]));
    }

    #[test]
    fn the_tracking_predictor_follows_the_mpc_slowing_for_bends_past_two_cyclists() {
        // The default reference (which slows for bends; the paper's experiment does not).
        check("two_cyclists.toml", &program(&[]));
    }
}
