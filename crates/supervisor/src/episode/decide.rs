//! The `reasons` decision policy in the closed loop: the candidate responses, their rollouts
//! from a copy of the current state, and the adoption of the one the rule chooses
//! ([`crate::decision`] holds the rule and its settings).
//!
//! A rollout runs the same closed loop the run does (the reference builder, the MPC, the
//! simulator with the agents' declared motion) for `horizon_s`, and evaluates every
//! stakeholder with the run's compiled program, its timers continuing from their current
//! values. It does not replan, change lanes or refresh a plan after a wait: it predicts the
//! candidate as it would be followed from now.

use reasonable_control::reference::{AgentView, OncomingLanes, ReferenceBuilder};
use reasonable_plan::{CostWeights, Obstacle, Path};

use super::{Episode, PlanAttempt, extend_to_goal, predicted_obstacles, sample_path};
use crate::decision::{self, Choice, DecisionSettings, Judged, Predicted};
use crate::records::{
    CandidateRecord, DecisionRecord, Explanation, NamedValues, PlannerChange, PredictedScore,
    ReplanRecord, ReplanStatus,
};
use crate::signals::{SignalWriter, Signals};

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
    /// Whether it changes the path (not `keep` or `follow_back`).
    new_path: bool,
    attempt: Option<PlanAttempt>,
}

/// What a rollout predicts, beyond what the rule reads.
struct Rollout {
    predicted: Predicted,
    least_clearance_m: Vec<f64>,
    max_oncoming_intrusion_m: f64,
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
        let stakeholders: Vec<Judged> = supervisor
            .program()
            .stakeholders()
            .iter()
            .map(|s| Judged {
                name: s.name.clone(),
                threshold: s.threshold,
            })
            .collect();
        let titles: Vec<String> = supervisor
            .program()
            .stakeholders()
            .iter()
            .map(|s| s.title.clone())
            .collect();
        let started = std::time::Instant::now();
        let settings = self.scenario.supervision.decision.clone();
        let old_path = sample_path(&self.path);
        let weights_before = self.weights;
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
        let adopted = chosen.new_path || chosen.name == "follow_back";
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
            vru_as_obstacle: self.path_planned_around_agents,
            nodes_expanded: 0,
            cost: None,
            adopted: false,
        };
        if let Some(c) = chosen {
            if let Some(a) = &c.attempt {
                planner.status = a.status;
                planner.detail = a.detail.clone();
                planner.nodes_expanded = a.expanded;
                planner.cost = a.cost.clone();
            }
            planner.traffic_rule_weight_after = finite(c.weights.traffic_rule);
            planner.vru_as_obstacle = c.planned_around;
            planner.adopted = adopted;
            if adopted {
                if c.new_path
                    && let Some(path) = c.path
                {
                    self.path = path;
                    self.path_index += 1;
                    self.mpc.reset();
                }
                self.path_planned_around_agents = c.planned_around;
                self.weights = c.weights;
                self.reference = c.reference;
                self.reference.reset();
            }
        }
        if let Some(supervisor) = &mut self.supervisor {
            supervisor.response_under_way();
        }
        reason.sentence = format!("{} {sentence}", reason.sentence);
        let index = self.supervisor.as_ref().map_or(0, |s| s.replans());
        let new_path = if adopted {
            sample_path(&self.path)
        } else {
            Vec::new()
        };
        let record = ReplanRecord {
            index,
            step: self.world.step,
            t_s: signals.ego.t,
            reason,
            planner,
            old_path,
            new_path,
            decision: Some(DecisionRecord {
                objective: settings.objective,
                horizon_s: settings.horizon_s,
                candidates: records,
                chosen: chosen_name,
                sentence,
            }),
        };
        self.brief(&record);
        // Wall time of the whole decision (planning and rollouts), for the timings only, as
        // the planner measures its own.
        (record, started.elapsed().as_secs_f64())
    }

    /// The candidates, `keep` first.
    fn candidates(&mut self, settings: &DecisionSettings) -> Vec<Candidate> {
        let speed_max = self.world.model.limits().speed_max_mps();
        let builder =
            |profile, following| ReferenceBuilder::new(profile, following, speed_max).ok();
        let mut out = vec![Candidate {
            name: "keep".to_owned(),
            description: "keep the current plan".to_owned(),
            path: Some(self.path.clone()),
            planned_around: self.path_planned_around_agents,
            weights: self.weights,
            reference: self.reference.clone(),
            new_path: false,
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
                path: Some(self.path.clone()),
                planned_around: self.path_planned_around_agents,
                weights: self.weights,
                reference,
                new_path: false,
                attempt: None,
            });
        }
        let replan_weights = self.planner.settings().replan_weights();
        let around = self.scenario.supervision.agents_as_obstacles_on_replan;
        let predicted = if around {
            predicted_obstacles(&self.world)
        } else {
            super::standing_obstacles(&self.world)
        };
        let paper_clearance = self.planner.settings().passing_clearance_m;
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
        for (name, description, widen_m, speed) in passes {
            let obstacles: Vec<Obstacle> = predicted.iter().map(|o| o.widened(widen_m)).collect();
            let attempt = self.plan_from_here(replan_weights, &obstacles);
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
                .map(|p| extend_to_goal(p, &self.scenario));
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
                attempt: Some(attempt),
            });
        }
        if self.world.road.settings.lanes_each_way > 1 {
            let obstacles = predicted_obstacles(&self.world);
            let attempt = self.plan_from_here(self.weights, &obstacles);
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
                        .map(|p| extend_to_goal(p, &self.scenario)),
                    planned_around: true,
                    weights: self.weights,
                    reference,
                    new_path: true,
                    attempt: Some(attempt),
                });
            }
        }
        out
    }

    /// Follows `path` from a copy of now for the horizon, evaluating every stakeholder.
    fn rollout(&mut self, c: &Candidate, path: &Path, settings: &DecisionSettings) -> Rollout {
        let mut world = self.world.clone();
        let mut reference = c.reference.clone();
        if c.new_path || c.name == "follow_back" {
            reference.reset();
        }
        let mut points = self.reference_points.clone();
        // As adopting it would: a new path starts the tracker cold (it tracked the old one).
        if c.new_path {
            self.rollout_mpc.reset();
        } else {
            self.rollout_mpc.continue_from(&self.mpc);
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
        let (mut collision, mut off_road) = (false, false);
        let y0 = world.ego.y_m;
        let dt_s = world.dt_s;
        let steps = (settings.horizon_s / dt_s).round() as usize;
        let goal = &self.scenario.goal;
        for _ in 0..steps {
            let now_s = world.time_s();
            let views: Vec<AgentView<'_>> = world
                .agents
                .iter()
                .zip(&world.agent_states)
                .map(|(agent, state)| AgentView {
                    agent,
                    state: *state,
                    now_s,
                    planned_around: c.planned_around,
                })
                .collect();
            reference.build(
                path,
                &world.ego,
                &world.model,
                &views,
                &OncomingLanes(world.road.oncoming_lanes()),
                dt_s,
                &mut points,
            );
            drop(views);
            let outcome = self.rollout_mpc.step(&world.ego, world.applied, &points);
            world.step(outcome.input);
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
            off_road |= world.off_road();
            if world.collision() {
                collision = true;
                break;
            }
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
            },
            least_clearance_m,
            max_oncoming_intrusion_m: max_intrusion.max(0.0),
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
                    Some(r) if r.predicted.collision => "it is predicted to collide".to_owned(),
                    Some(r) if r.predicted.off_road => {
                        "it is predicted to leave the road".to_owned()
                    }
                    Some(_) if !j.floors_broken.is_empty() => {
                        format!("it breaks the floor of {}", j.floors_broken.join(", "))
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
fn worst(stakeholders: &[Judged], p: &Predicted) -> Option<usize> {
    (0..stakeholders.len()).min_by(|&a, &b| {
        let m = |i: usize| p.least_score[i] - stakeholders[i].threshold;
        m(a).total_cmp(&m(b))
    })
}

fn finite(w: f64) -> Option<f64> {
    w.is_finite().then_some(w)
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
    let verb = if chosen.name == "keep" {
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
