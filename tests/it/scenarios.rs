//! The scenario library (`scenarios/*.toml`), each run supervised and baseline with the
//! paper's stakeholders, against what a person would expect of the car: no collision, room
//! between the bodies, waiting for oncoming traffic and crossing pedestrians, passing a parked
//! car, changing to a free lane, and who replans and why. Not goldens: the expectations are
//! stated as a person would state them.

use reasonable_base::text::Source;
use reasonable_dsl::{Program, Vocabulary, compile};
use reasonable_episode::records::{EndReason, StepRecord};
use reasonable_supervisor::Mode;

use crate::episodes::{Run, agent_signal, paper_program, run, signal};
use crate::support::repo;

fn run_file(file: &str, mode: Mode) -> Run {
    run_program(file, paper_program(), mode)
}

fn run_program(file: &str, program: Program, mode: Mode) -> Run {
    let text = std::fs::read_to_string(repo().join("scenarios").join(file)).expect("the file");
    run(file, &text, program, mode)
}

fn timer(r: &StepRecord, stakeholder: &str, name: &str) -> f64 {
    r.stakeholders
        .iter()
        .find(|s| s.name == stakeholder)
        .and_then(|s| s.accumulators.get(name))
        .unwrap_or_else(|| panic!("{stakeholder}'s timer {name}"))
}

fn score(r: &StepRecord, stakeholder: &str) -> f64 {
    r.stakeholders
        .iter()
        .find(|s| s.name == stakeholder)
        .map(|s| s.score)
        .unwrap_or_else(|| panic!("{stakeholder}'s score"))
}

fn in_oncoming_lane(r: &StepRecord) -> bool {
    signal(r, "in_oncoming_lane") > 0.5
}

/// What holds in every run of the library: no collision, never off the road, bodies never
/// within `min_clearance_m` of each other.
fn sound(run: &Run, min_clearance_m: f64, what: &str) {
    let s = &run.summary;
    assert!(
        !s.collision && s.end != EndReason::Collision,
        "{what}: a collision"
    );
    assert!(!s.off_road, "{what}: left the road");
    for a in &s.agents {
        let c = a.min_clearance_m.expect("measured");
        assert!(
            c >= min_clearance_m,
            "{what}: {} {} came within {c} m",
            a.kind.as_str(),
            a.id
        );
    }
}

#[test]
fn the_oncoming_car_is_waited_for_then_the_cyclist_is_passed() {
    let run = run_file("oncoming_car.toml", Mode::Supervised);
    sound(&run, 0.3, "oncoming car, supervised");
    assert_eq!(run.summary.end, EndReason::Goal);
    // Never in the oncoming lane while the oncoming car is within 30 m of the ego's body.
    for r in &run.steps {
        let car_m = agent_signal(r, "car1", "clearance");
        assert!(
            !(in_oncoming_lane(r) && car_m < 30.0),
            "in the oncoming lane at {} s with the car {car_m} m away",
            r.t_s
        );
    }
    // The driver's patience ran out while the car was still coming, yet the pass came after
    // it had gone by: the ego was first in the oncoming lane once the car was behind it.
    let first = run
        .steps
        .iter()
        .find(|r| in_oncoming_lane(r))
        .expect("the ego overtakes");
    assert!(
        agent_signal(first, "car1", "ref_gap") < 0.0,
        "at {} s",
        first.t_s
    );
    assert!(
        run.replans[0].t_s < first.t_s - 5.0,
        "the ego waited for the gap"
    );
    // ... and it did pass the cyclist.
    let last = run.steps.last().expect("steps");
    assert!(
        agent_signal(last, "c1", "ref_gap") < 0.0,
        "ahead of the cyclist at the end"
    );

    let baseline = run_file("oncoming_car.toml", Mode::Baseline);
    sound(&baseline, 0.3, "oncoming car, baseline");
    assert!(baseline.steps.iter().all(|r| !in_oncoming_lane(r)));
}

#[test]
fn a_parked_car_is_passed_across_the_empty_oncoming_lane_when_the_driver_has_waited() {
    let run = run_file("parked_car.toml", Mode::Supervised);
    sound(&run, 0.3, "parked car, supervised");
    assert_eq!(run.summary.end, EndReason::Goal);
    assert_eq!(run.replans[0].reason.stakeholder, "driver");
    assert!(run.summary.max_oncoming_intrusion_m > 0.5);
    // The baseline never crosses the centre line: it waits behind the parked car, stopped,
    // until the time runs out.
    let baseline = run_file("parked_car.toml", Mode::Baseline);
    sound(&baseline, 0.3, "parked car, baseline");
    assert_eq!(baseline.summary.end, EndReason::TimeLimit);
    assert_eq!(baseline.summary.max_oncoming_intrusion_m, 0.0);
    let last = baseline.steps.last().expect("steps");
    assert!(last.ego.speed_mps.abs() < 0.1);
    assert!(agent_signal(last, "parked", "gap") > 1.0);
}

#[test]
fn two_cyclists_are_two_stakeholders_with_their_own_timers() {
    let run = run_file("two_cyclists.toml", Mode::Supervised);
    sound(&run, 0.3, "two cyclists, supervised");
    assert_eq!(run.summary.end, EndReason::Goal);
    let names: Vec<&str> = run.steps[0]
        .stakeholders
        .iter()
        .map(|s| s.name.as_str())
        .collect();
    assert_eq!(
        names,
        ["policymaker", "cyclist[c1]", "cyclist[c2]", "driver"]
    );
    // Both are passed: the ego ends ahead of both.
    let last = run.steps.last().expect("steps");
    for id in ["c1", "c2"] {
        assert!(agent_signal(last, id, "ref_gap") < 0.0, "{id} passed");
    }
    let baseline = run_file("two_cyclists.toml", Mode::Baseline);
    sound(&baseline, 0.3, "two cyclists, baseline");
    assert!(baseline.steps.iter().all(|r| !in_oncoming_lane(r)));
}

/// One stakeholder bound to cyclists, read by two of them: each has its own timer, and the
/// replan's explanation names the cyclist whose reasons fell.
#[test]
fn a_cyclist_bound_stakeholder_scores_each_cyclist_and_names_the_one_that_replans() {
    let rider = Source::new(
        "rider.reasons",
        "stakeholder rider \"the rider\" for each cyclist {\n\
         \x20   param near = 12 m\n\
         \x20   timer t_near while same_direction and ref_gap > 0 m and ref_distance < near\n\
         \x20   reason patience \"patience\" = decay(t_near, above: 3 s, rate: 0.5 /s)\n\
         \x20       explain \"cyclist {agent} had the car within {near} behind for {t_near}\"\n\
         \x20   score = product(patience)\n\
         }\n",
    );
    let program = compile(&[rider], &Vocabulary::standard())
        .program
        .expect("compiles");
    let run = run_program("two_cyclists.toml", program, Mode::Supervised);
    // The ego starts 9.7 m behind c1 and 15.7 m behind c2: c1's timer runs, c2's does not.
    let before = run
        .steps
        .iter()
        .find(|r| r.t_s >= 3.0)
        .expect("a step at 3 s");
    assert!(timer(before, "rider[c1]", "t_near") > 2.9);
    assert_eq!(timer(before, "rider[c2]", "t_near"), 0.0);
    assert_eq!(score(before, "rider[c2]"), 1.0);
    let first = &run.replans[0];
    assert_eq!(first.reason.stakeholder, "rider[c1]");
    assert!(
        first.reason.sentence.contains("the rider c1")
            && first.reason.sentence.contains("cyclist c1 had the car"),
        "{}",
        first.reason.sentence
    );
}

#[test]
fn a_crossing_pedestrian_is_waited_for_and_nobody_is_followed() {
    for mode in [Mode::Supervised, Mode::Baseline] {
        let run = run_file("pedestrian_crossing.toml", mode);
        let what = format!("pedestrian crossing, {}", mode.as_str());
        sound(&run, 1.0, &what);
        assert_eq!(run.summary.end, EndReason::Goal, "{what}");
        assert!(run.replans.is_empty(), "{what}");
        // While the pedestrian is in the ego's lane the car keeps 2 m away, slowed right down.
        let crossing: Vec<&StepRecord> = run
            .steps
            .iter()
            .filter(|r| agent_signal(r, "p1", "in_ego_lane") > 0.5)
            .collect();
        assert!(
            !crossing.is_empty(),
            "{what}: the pedestrian crosses the lane"
        );
        for r in &crossing {
            assert!(
                agent_signal(r, "p1", "clearance") > 2.0,
                "{what} at {} s",
                r.t_s
            );
        }
        let slowest = crossing
            .iter()
            .map(|r| r.ego.speed_mps)
            .fold(f64::INFINITY, f64::min);
        assert!(slowest < 2.0, "{what}: slowest {slowest} m/s");
        // Waiting for someone to cross is not following them.
        assert!(
            run.steps
                .iter()
                .all(|r| timer(r, "driver", "t_behind") == 0.0)
        );
    }
}

#[test]
fn an_oncoming_cyclist_is_neither_followed_nor_a_reason_to_replan() {
    for mode in [Mode::Supervised, Mode::Baseline] {
        let run = run_file("oncoming_cyclist.toml", mode);
        let what = format!("oncoming cyclist, {}", mode.as_str());
        sound(&run, 1.0, &what);
        assert_eq!(run.summary.end, EndReason::Goal, "{what}");
        assert!(run.replans.is_empty(), "{what}");
        for r in &run.steps {
            assert_eq!(agent_signal(r, "c1", "following"), 0.0);
            assert_eq!(score(r, "cyclist[c1]"), 1.0, "{what} at {} s", r.t_s);
            assert_eq!(timer(r, "driver", "t_behind"), 0.0);
        }
    }
}

#[test]
fn on_two_lanes_each_way_even_the_baseline_changes_lane_and_never_crosses_the_centre() {
    for mode in [Mode::Baseline, Mode::Supervised] {
        let run = run_file("two_lanes.toml", mode);
        let what = format!("two lanes, {}", mode.as_str());
        // The scenario asks the planner to leave 1.5 m across the road.
        sound(&run, 1.5, &what);
        assert_eq!(run.summary.end, EndReason::Goal, "{what}");
        assert!(run.summary.lane_changes >= 1, "{what}");
        assert_eq!(run.summary.max_oncoming_intrusion_m, 0.0, "{what}");
        assert!(run.summary.time_to_goal_s.expect("goal") < 15.0, "{what}");
    }
}

#[test]
fn a_fast_cyclist_on_a_long_road_is_passed_within_the_speed_limit() {
    let supervised = run_file("fast_cyclist.toml", Mode::Supervised);
    let baseline = run_file("fast_cyclist.toml", Mode::Baseline);
    for (run, what) in [(&supervised, "supervised"), (&baseline, "baseline")] {
        sound(run, 0.3, what);
        assert_eq!(run.summary.end, EndReason::Goal, "{what}");
        // 30 km/h on this road: never above it (1 cm/s of tracking tolerance).
        for r in &run.steps {
            assert!(
                signal(r, "speed_over_limit") < 0.01,
                "{what} at {} s",
                r.t_s
            );
        }
    }
    assert_eq!(supervised.replans[0].reason.stakeholder, "driver");
    let (s, b) = (
        supervised.summary.time_to_goal_s.expect("goal"),
        baseline.summary.time_to_goal_s.expect("goal"),
    );
    assert!(s < b, "the pass saves time: {s} s against {b} s");
}

#[test]
fn every_scenario_file_runs_both_ways_without_a_collision() {
    let dir = repo().join("scenarios");
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .expect("scenarios/")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 8, "{files:?}");
    for file in &files {
        for mode in [Mode::Supervised, Mode::Baseline] {
            let run = run_file(file, mode);
            sound(&run, 0.3, &format!("{file}, {}", mode.as_str()));
        }
    }
}

/// The paper's experiment with the cyclist at `speed_kmh` and the planner's goal margins.
fn paper_with(speed_kmh: f64, heading_margin_deg: f64, margin_m: f64) -> Run {
    let text =
        std::fs::read_to_string(repo().join("scenarios/cyclist_overtake.toml")).expect("the file");
    let (head, tail) = text
        .rsplit_once("speed_kmh = 5.0")
        .expect("the cyclist's speed");
    let text = format!("{head}speed_kmh = {speed_kmh}{tail}")
        .replace(
            "goal_heading_margin_deg = 0.0",
            &format!("goal_heading_margin_deg = {heading_margin_deg}"),
        )
        .replace(
            "goal_margin_m = 0.0",
            &format!("goal_margin_m = {margin_m}"),
        );
    run(
        "cyclist_overtake.toml",
        &text,
        paper_program(),
        Mode::Supervised,
    )
}

#[test]
fn with_goal_margins_the_car_arrives_straight_after_a_late_pass_and_nobody_runs_into_it() {
    // Sweeping the cyclist's speed found runs where the pass ended in the goal region with
    // the car turned 11.4 degrees from the lane (the tolerance is 11.25): it stopped there,
    // askew and short of the goal, and the cyclist rode into it.
    for speed_kmh in [5.5, 6.0, 6.5] {
        let run = paper_with(speed_kmh, 4.0, 0.25);
        let what = format!("cyclist at {speed_kmh} km/h");
        assert!(run.summary.reached_goal, "{what}: {:?}", run.summary.end);
        // The paper's unjudged pass leaves 0.26 to 0.5 m here; a passing distance is the
        // judged policy's business (decisions.rs), not this test's.
        sound(&run, 0.2, &what);
        let last = run.steps.last().expect("steps");
        assert!(
            (last.ego.heading_rad.to_degrees() - 90.0).abs() <= 7.25 + 0.5,
            "{what}: arrived at {} degrees",
            last.ego.heading_rad.to_degrees()
        );
    }
    // Without the margins (the paper's planner, the default) the path ends at the edge of the
    // tolerance.
    let edge = paper_with(6.0, 0.0, 0.0);
    assert_eq!(edge.summary.end, EndReason::Collision);
    let stopped = edge
        .steps
        .iter()
        .rev()
        .find(|r| r.ego.speed_mps.abs() < 0.05)
        .expect("stopped before the collision");
    assert!((stopped.ego.heading_rad.to_degrees() - 90.0).abs() > 11.25);
}
