//! An agent written against the simulator's contract ([`Behaviour`]), not a script: a cyclist
//! who stops when the car comes within 10 m behind it and rides on when it has gone. It runs
//! in the closed loop (the world steps it from what it sees), in the ego's predictions (the
//! planner's boxes, the follower, the decisions' rollouts: at constant velocity, its declared
//! prediction model, so a rollout does not know it will stop) and in the signals.

use std::sync::Arc;

use reasonable_base::geom::Pose;
use reasonable_episode::decision::DecisionPolicy;
use reasonable_episode::episode::Episode;
use reasonable_episode::scenario::Scenario;
use reasonable_plan::Obstacle;
use reasonable_sim::agent::{
    Agent, AgentSettings, AgentState, Behaviour, Prediction, RoadUser, Surroundings,
};
use reasonable_sim::world::World;
use reasonable_supervisor::Mode;

use crate::episodes::{agent_signal, paper_program};

/// Within this gap behind it (bumper to bumper, along the road), the cyclist stops, m.
const STOP_WITHIN_M: f64 = 10.0;
/// How hard it brakes and how gently it rides off again, m/s².
const BRAKE_MPS2: f64 = 2.0;
const RIDE_OFF_MPS2: f64 = 0.5;

/// Rides straight on at up to `cruise_mps`; brakes to a stop while the ego is behind it in its
/// lane within [`STOP_WITHIN_M`].
#[derive(Debug)]
struct StopsWhenFollowed {
    start: AgentState,
    cruise_mps: f64,
}

impl StopsWhenFollowed {
    fn followed(seen: &Surroundings<'_>) -> bool {
        matches!(seen.nearest_behind_in_lane(), Some((RoadUser::Ego, gap_m)) if gap_m <= STOP_WITHIN_M)
    }
}

impl Behaviour for StopsWhenFollowed {
    fn initial_state(&self) -> AgentState {
        self.start
    }

    fn step(&self, now: &AgentState, seen: &Surroundings<'_>) -> AgentState {
        let dt_s = seen.next_t_s - seen.t_s;
        let speed_mps = if Self::followed(seen) {
            (now.speed_mps - BRAKE_MPS2 * dt_s).max(0.0)
        } else {
            (now.speed_mps + RIDE_OFF_MPS2 * dt_s).min(self.cruise_mps)
        };
        let d_m = 0.5 * (now.speed_mps + speed_mps) * dt_s;
        let forward = now.pose.forward();
        AgentState {
            pose: Pose::new(
                now.pose.x_m + forward.x * d_m,
                now.pose.y_m + forward.y * d_m,
                now.pose.heading_rad,
            ),
            speed_mps,
        }
    }

    fn prediction(&self) -> Prediction<'_> {
        Prediction::ConstantVelocity
    }
}

/// The paper's cyclist, but 20 m ahead of the ego (16.8 m between the bodies) and stopping
/// when followed.
fn stopping_cyclist() -> Agent {
    let settings = AgentSettings {
        y_m: -2.0,
        ..AgentSettings::default()
    };
    let scripted = settings.agent();
    Agent {
        behaviour: Arc::new(StopsWhenFollowed {
            start: scripted.initial_state(),
            cruise_mps: scripted.initial_state().speed_mps,
        }),
        ..scripted
    }
}

#[test]
fn a_cyclist_that_stops_when_followed_runs_in_the_closed_loop_and_the_signals() {
    // The judged decisions (the `reasons` policy) roll their candidates out in the world as
    // predicted: the stopping cyclist is in every one of them.
    let mut scenario = Scenario::default();
    assert_eq!(
        scenario.supervision.decision.policy,
        DecisionPolicy::Reasons
    );
    scenario.time.limit_s = 60.0;
    let mut episode = Episode::with_agents(
        scenario,
        Some(paper_program()),
        Mode::Supervised,
        vec![stopping_cyclist()],
    )
    .expect("valid");
    let (mut steps, mut replans) = (Vec::new(), Vec::new());
    let summary = episode
        .run(|o| {
            steps.push(o.record.clone());
            replans.extend(o.replan.clone());
        })
        .expect("the run ends");
    assert!(!summary.collision, "{summary:?}");
    eprintln!(
        "goal {:?} s, {} replans, least clearance {:?} m, {} steps",
        summary.time_to_goal_s,
        replans.len(),
        summary.agents[0].min_clearance_m,
        steps.len()
    );

    // The world stepped the behaviour: the cyclist rode at 5 km/h, stopped once the car
    // came within 10 m behind it, and braked at its rate while it did.
    let speed = |i: usize| steps[i].agents[0].speed_mps;
    let cruise_mps = 5.0 / 3.6;
    assert!((speed(0) - cruise_mps).abs() < 1e-12);
    let first_brake = (1..steps.len())
        .find(|&i| speed(i) < speed(i - 1))
        .expect("the cyclist brakes");
    let stopped = (first_brake..steps.len())
        .find(|&i| speed(i) == 0.0)
        .expect("the cyclist stops");
    // Braking from 1.39 m/s at 2 m/s² takes 0.7 s: 7 steps.
    assert_eq!(
        stopped - first_brake + 1,
        7,
        "braked from step {first_brake}"
    );
    for i in first_brake..=stopped {
        let drop_mps = speed(i - 1) - speed(i);
        assert!(
            drop_mps <= BRAKE_MPS2 * 0.1 + 1e-12,
            "{drop_mps} at step {i}"
        );
    }

    // The signals measured the same cyclist. A step's record holds the state after the step
    // and the signals of its start (docs/outputs.md), so a step's signals are of the state
    // the step before recorded. The gap (the ego's front to its rear) was under 10 m at the
    // step it first braked, over 10 m at the step before.
    for (before, step) in steps.iter().zip(&steps[1..]) {
        assert_eq!(
            agent_signal(step, "c1", "agent_speed"),
            before.agents[0].speed_mps
        );
    }
    let gap_m = |i: usize| agent_signal(&steps[i], "c1", "gap");
    assert!(
        gap_m(first_brake) <= STOP_WITHIN_M,
        "{}",
        gap_m(first_brake)
    );
    assert!(
        gap_m(first_brake - 1) > STOP_WITHIN_M,
        "{}",
        gap_m(first_brake - 1)
    );
    assert!(gap_m(0) > 16.0);

    // The car went round it (a judged decision), at the passing distance a person expects,
    // and once it had gone by the cyclist rode off again, no faster than its cruise.
    assert!(summary.reached_goal, "{summary:?}");
    let least_m = summary.agents[0].min_clearance_m.expect("measured");
    assert!(least_m >= 1.5, "passed at {least_m} m");
    assert!(
        (stopped..steps.len()).any(|i| speed(i) > 0.0),
        "rides off once passed"
    );
    assert!(
        steps
            .iter()
            .all(|r| r.agents[0].speed_mps <= cruise_mps + 1e-12)
    );

    // The stakeholders judged it: the cyclist's own reason was scored every step, and the
    // run's decision weighed candidates rolled out with it in the world.
    assert!(steps.iter().all(|r| r.stakeholders.len() == 3));
    let decision = replans
        .iter()
        .find_map(|r| r.decision.as_ref())
        .expect("a judged decision");
    assert!(decision.candidates.len() > 1, "{decision:?}");
}

#[test]
fn the_ego_predicts_it_by_its_declared_model_not_by_its_behaviour() {
    let mut world = World::paper();
    world.agents = vec![stopping_cyclist()];
    world.agent_states = vec![world.agents[0].initial_state()];
    // The ego 9 m (bodies) behind it: the true cyclist brakes at the next step.
    let cyclist = world.agent_states[0];
    world.ego.y_m = cyclist.pose.y_m - 3.18 - 9.0;

    // The planner's boxes: one piece at its present velocity over its horizon.
    let obstacles = reasonable_drive::predicted_obstacles(&world);
    let [
        Obstacle::Moving {
            velocity_mps,
            from_s,
            horizon_s,
            ..
        },
    ] = obstacles.as_slice()
    else {
        panic!("one moving box: {obstacles:?}")
    };
    assert_eq!(*velocity_mps, cyclist.velocity_mps());
    assert_eq!((*from_s, *horizon_s), (0.0, 7.0));
    // The follower's (and every view's) prediction: on at constant velocity.
    let ahead = world.agents[0].predicted(&cyclist, world.time_s(), 2.0);
    assert_eq!(ahead, cyclist.predicted(2.0));

    // The rollouts step the world as predicted: there the cyclist rides on; in the true
    // world it brakes.
    let mut predicted = world.as_predicted();
    assert!(predicted.agents[0].script().is_some());
    let input = reasonable_sim::vehicle::Input::default();
    predicted.step(input);
    world.step(input);
    assert!((predicted.agent_states[0].speed_mps - cyclist.speed_mps).abs() < 1e-12);
    assert!((world.agent_states[0].speed_mps - (cyclist.speed_mps - 0.2)).abs() < 1e-12);
    let predicted_y_m = predicted.agent_states[0].pose.y_m;
    assert!((predicted_y_m - (cyclist.pose.y_m + cyclist.speed_mps * 0.1)).abs() < 1e-9);
}
