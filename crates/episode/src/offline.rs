//! Planner-agnostic supervision: score a trajectory that came from somewhere else (another
//! planner, a recording) and say where the supervisor would have triggered a replan, and why.
//! The same signals, stakeholders and trigger policy as the closed loop, without the loop.

use crate::records::{Explanation, NamedValues, StakeholderScore};
use crate::scenario::Scenario;
use crate::signals::{EgoInstant, SignalWriter, Signals, agent_refs};
use reasonable_base::geom::{Point, Pose};
use reasonable_dsl::Program;
use reasonable_sim::agent::AgentState;
use reasonable_sim::vehicle::{BicycleModel, Input, VehicleState};
use reasonable_supervisor::trigger::Decision;
use reasonable_supervisor::{Mode, Supervisor, Verdict};

/// The most points one call accepts.
pub const MAX_POINTS: usize = 100_000;

/// The ego at one instant (reference point = rear axle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoSample {
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub speed_mps: f64,
    pub accel_mps2: f64,
    pub steer_rad: f64,
}

/// An agent at one instant (reference point = the middle of its box's rear edge, a cyclist's
/// rear wheel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentSample {
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub speed_mps: f64,
}

/// One instant of an external trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryPoint {
    /// Time since the trajectory's start, s; strictly increasing.
    pub t_s: f64,
    pub ego: EgoSample,
    /// Every agent of the scenario, in the scenario's order (their bodies are the
    /// scenario's).
    pub agents: Vec<AgentSample>,
}

/// One evaluated instant.
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluatedStep {
    pub step: u64,
    pub t_s: f64,
    pub signals: NamedValues,
    pub stakeholders: Vec<StakeholderScore>,
    /// What the supervisor would decide here.
    pub decision: Decision,
}

/// Where a replan would have been triggered, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct WouldReplan {
    pub step: u64,
    pub t_s: f64,
    pub explanation: Explanation,
}

/// The whole evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluated {
    pub steps: Vec<EvaluatedStep>,
    pub replans: Vec<WouldReplan>,
    pub min_score: NamedValues,
}

/// Scores `points` with `program`, using `scenario` for the road, the ego's body, the agents'
/// bodies and the goal (signals), and its replan policy (where a replan would trigger).
/// `Err` names the first bad point.
pub fn evaluate_trajectory(
    program: &Program,
    scenario: &Scenario,
    points: &[TrajectoryPoint],
) -> Result<Evaluated, String> {
    let agents = scenario.agents();
    validate(points, agents.len())?;
    let model = BicycleModel::new(scenario.ego.vehicle.clone(), scenario.ego.limits.clone())
        .map_err(|e| format!("invalid vehicle: {}", join(&e)))?;
    let road = scenario.road();
    let mut supervisor = Supervisor::new(
        program.with_agents(&agent_refs(agents.iter().map(|a| (a.id.as_str(), a.kind)))),
        scenario.supervision.policy.clone(),
        Mode::Supervised,
    );
    let mut writer = SignalWriter::new(agents.len());
    let mut previous_applied = Input::default();
    let mut oncoming_time_s = 0.0;
    let mut previous_in_oncoming_lane = false;
    let mut steps = Vec::with_capacity(points.len());
    let mut replans = Vec::new();
    for (i, p) in points.iter().enumerate() {
        // The step that led here; the first point uses the next interval (or the scenario's).
        let dt_s = match i {
            0 => points
                .get(1)
                .map_or(scenario.time.dt_s, |next| next.t_s - p.t_s),
            _ => p.t_s - points[i - 1].t_s,
        };
        let ego = VehicleState {
            x_m: p.ego.x_m,
            y_m: p.ego.y_m,
            heading_rad: p.ego.heading_rad,
            speed_mps: p.ego.speed_mps,
        };
        let applied = Input {
            accel_mps2: p.ego.accel_mps2,
            steer_rad: p.ego.steer_rad,
        };
        if previous_in_oncoming_lane {
            oncoming_time_s += dt_s;
        }
        let states: Vec<(AgentState, [Point; 4])> = agents
            .iter()
            .zip(&p.agents)
            .map(|(agent, a)| {
                let state = AgentState {
                    pose: Pose::new(a.x_m, a.y_m, a.heading_rad),
                    speed_mps: a.speed_mps,
                };
                (state, agent.corners(&state))
            })
            .collect();
        let signals = Signals::of_state(
            &EgoInstant {
                t_s: p.t_s,
                state: &ego,
                applied,
                previous_applied,
                dt_s,
                corners: &model.body_corners(&ego),
                oncoming_time_s,
            },
            &model,
            &states,
            &road,
            &scenario.goal,
        );
        previous_applied = applied;
        previous_in_oncoming_lane = signals.ego.in_oncoming_lane;
        let verdict = supervisor.step(writer.write(&signals), p.t_s, dt_s);
        let decision = verdict.decision();
        if let Verdict::Replan(explanation) = verdict {
            replans.push(WouldReplan {
                step: i as u64,
                t_s: p.t_s,
                explanation: *explanation,
            });
        }
        steps.push(EvaluatedStep {
            step: i as u64,
            t_s: p.t_s,
            signals: (&signals.ego).into(),
            stakeholders: supervisor.record(),
            decision,
        });
    }
    Ok(Evaluated {
        steps,
        replans,
        min_score: supervisor.min_scores(),
    })
}

fn validate(points: &[TrajectoryPoint], agents: usize) -> Result<(), String> {
    if points.is_empty() {
        return Err("the trajectory has no points".to_owned());
    }
    if points.len() > MAX_POINTS {
        return Err(format!(
            "the trajectory has {} points; at most {MAX_POINTS} are accepted",
            points.len()
        ));
    }
    for (i, p) in points.iter().enumerate() {
        if p.agents.len() != agents {
            return Err(format!(
                "point {i} (t_s = {}) has {} agent states; the scenario has {agents} agents \
                 (one state for each, in the scenario's order)",
                p.t_s,
                p.agents.len()
            ));
        }
        let ego = [
            p.t_s,
            p.ego.x_m,
            p.ego.y_m,
            p.ego.heading_rad,
            p.ego.speed_mps,
            p.ego.accel_mps2,
            p.ego.steer_rad,
        ];
        let agent_values = p
            .agents
            .iter()
            .flat_map(|a| [a.x_m, a.y_m, a.heading_rad, a.speed_mps]);
        if !ego.into_iter().chain(agent_values).all(f64::is_finite) {
            return Err(format!(
                "point {i} (t_s = {}) has a value that is not a finite number",
                p.t_s
            ));
        }
        if i > 0 && p.t_s <= points[i - 1].t_s {
            return Err(format!(
                "point {i}: t_s = {} does not increase (the previous point has t_s = {})",
                p.t_s,
                points[i - 1].t_s
            ));
        }
    }
    Ok(())
}

fn join(errors: &[reasonable_base::settings::SettingError]) -> String {
    errors
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::defaults;
    use reasonable_dsl::{Vocabulary, compile};

    fn paper_program() -> Program {
        compile(&defaults::stakeholder_sources(), &Vocabulary::standard())
            .program
            .expect("the paper's stakeholders compile")
    }

    /// The ego following the cyclist at a constant 9.7 m, both at 5 km/h, for `seconds`.
    fn following(seconds: f64) -> Vec<TrajectoryPoint> {
        let v = 5.0 / 3.6;
        let n = (seconds / 0.1).round() as usize;
        (0..n)
            .map(|k| {
                let t = k as f64 * 0.1;
                TrajectoryPoint {
                    t_s: t,
                    ego: EgoSample {
                        x_m: 2.0,
                        y_m: -22.0 + v * t,
                        heading_rad: std::f64::consts::FRAC_PI_2,
                        speed_mps: v,
                        accel_mps2: 0.0,
                        steer_rad: 0.0,
                    },
                    agents: vec![AgentSample {
                        x_m: 2.0,
                        y_m: -12.3 + v * t,
                        heading_rad: std::f64::consts::FRAC_PI_2,
                        speed_mps: v,
                    }],
                }
            })
            .collect()
    }

    #[test]
    fn following_within_12_m_triggers_the_driver_after_11_8_s() {
        let scenario = Scenario::default();
        let out = evaluate_trajectory(&paper_program(), &scenario, &following(20.0))
            .expect("a valid trajectory");
        assert_eq!(out.steps.len(), 200);
        assert_eq!(
            out.replans.len(),
            1,
            "one trigger: it re-arms only after recovery"
        );
        let r = &out.replans[0];
        assert_eq!(r.explanation.stakeholder, "driver");
        // t_behind counts dt at every step from t = 0: at step k it is (k + 1) * 0.1 s, and
        // e^(-0.2 (t_behind - 10)) < 0.7 once t_behind > 11.783 s, i.e. at k = 117.
        assert!((r.t_s - 11.7).abs() < 1e-9, "{}", r.t_s);
        assert!(r.explanation.score < 0.7 && r.explanation.score > 0.69);
        assert!(
            r.explanation
                .sentence
                .contains("held up behind the road user ahead for 11.8 s"),
            "{}",
            r.explanation.sentence
        );
        // The cyclist is never closer than 8 m: its score stays 1.
        assert_eq!(out.min_score.get("cyclist[c1]"), Some(1.0));
    }

    #[test]
    fn bad_trajectories_are_refused_with_the_point() {
        let scenario = Scenario::default();
        let program = paper_program();
        assert!(evaluate_trajectory(&program, &scenario, &[]).is_err());
        let mut points = following(1.0);
        points[3].t_s = points[2].t_s;
        let e = evaluate_trajectory(&program, &scenario, &points).expect_err("t_s repeats");
        assert!(e.starts_with("point 3"), "{e}");
        let mut points = following(1.0);
        points[5].ego.speed_mps = f64::NAN;
        let e = evaluate_trajectory(&program, &scenario, &points).expect_err("NaN");
        assert!(e.starts_with("point 5"), "{e}");
    }
}
