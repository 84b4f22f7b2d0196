//! The paper's experiment end to end (issue 3's "must show"), with the paper's reason
//! parameters unchanged (Table I, k = 0.2, τ = 0.7), plus golden files of both runs.
//!
//! Golden files live in `tests/data/golden/`; after a deliberate change, bless them with
//! `BLESS=1 cargo test --test it closed_loop` and review the diff.

use std::path::Path;

use reasonable_control::MpcStatus;
use reasonable_episode::defaults;
use reasonable_episode::records::{EndReason, ReplanStatus, SolverStatus, StepRecord};
use reasonable_format::records::{ReplanView, SummaryView};
use reasonable_format::table::steps_csv;
use reasonable_plan::PlanStatus;
use reasonable_supervisor::Mode;
use reasonable_supervisor::trigger::{Decision, HeldBack};

use crate::episodes::{Run, agent_signal, paper_program, run, signal};

/// The paper's experiment (the embedded scenario and stakeholders).
fn paper_run(mode: Mode) -> Run {
    run_with(defaults::SCENARIO_TOML, mode)
}

/// A scenario (TOML) with the paper's stakeholders, run to its end.
fn run_with(scenario_toml: &str, mode: Mode) -> Run {
    run("test.toml", scenario_toml, paper_program(), mode)
}

/// The ego is behind the paper's cyclist (its rear axle behind the cyclist's rear wheel).
fn behind_cyclist(r: &StepRecord) -> bool {
    agent_signal(r, "c1", "ref_gap") > 0.0
}

fn score(r: &StepRecord, stakeholder: &str) -> f64 {
    r.stakeholders
        .iter()
        .find(|s| s.name == stakeholder)
        .unwrap_or_else(|| panic!("{stakeholder} evaluated"))
        .score
}

/// Stop-and-go episodes behind the VRU: the speed falls below 0.3 m/s, then rises above
/// the cyclist's 1.39 m/s + 0.5 m/s again.
fn stop_and_go_cycles(steps: &[StepRecord]) -> usize {
    let (mut cycles, mut stopped) = (0, false);
    for r in steps.iter().filter(|r| behind_cyclist(r)) {
        let v = r.ego.speed_mps;
        if v < 0.3 {
            stopped = true;
        } else if stopped && v > 5.0 / 3.6 + 0.5 {
            cycles += 1;
            stopped = false;
        }
    }
    cycles
}

#[test]
fn baseline_follows_the_cyclist_with_stop_and_go_and_never_leaves_its_lane() {
    let run = paper_run(Mode::Baseline);
    let s = &run.summary;
    assert_eq!(s.end, EndReason::Goal);
    assert!(!s.collision && !s.off_road);
    assert!(run.replans.is_empty() && s.replans.is_empty());
    // The policymaker's score is 1.0 at every step: the body never crosses the centre line.
    for r in &run.steps {
        assert_eq!(score(r, "policymaker"), 1.0, "at t = {}", r.t_s);
        assert!(signal(r, "lateral_offset") > 0.0);
    }
    assert_eq!(s.max_oncoming_intrusion_m, 0.0);
    let cycles = stop_and_go_cycles(&run.steps);
    assert!(
        cycles >= 3,
        "stop-and-go behind the cyclist: {cycles} cycles"
    );
    // The paper: about 35 s.
    let t_goal = s.time_to_goal_s.expect("reached the goal");
    assert!((t_goal - 35.0).abs() <= 4.0, "goal at {t_goal} s");
    // The driver's score falls below 0.1 before the goal is reached.
    let first_below = run
        .steps
        .iter()
        .find(|r| score(r, "driver") < 0.1)
        .expect("driver < 0.1");
    assert!(
        first_below.t_s < t_goal,
        "driver below 0.1 at {} s",
        first_below.t_s
    );
    // Baseline never acts on the scores: below-threshold steps are held back, and the
    // terminal step says the run ended.
    assert!(run.steps.iter().all(|r| r.decision != Decision::Replan));
    let last = run.steps.last().expect("steps");
    assert_eq!(
        last.decision,
        Decision::Held {
            because: HeldBack::RunEnded
        }
    );
    assert_eq!(last.solver.status, SolverStatus::Idle);
}

#[test]
fn supervised_replans_for_the_driver_overtakes_and_every_score_recovers() {
    let run = paper_run(Mode::Supervised);
    let s = &run.summary;
    assert_eq!(s.end, EndReason::Goal);
    assert!(!s.collision && !s.off_road);
    // The first replan: the driver, at about 11.5 s.
    let first = run.replans.first().expect("a replan");
    assert_eq!(first.reason.stakeholder, "driver");
    assert_eq!(first.reason.term, "efficiency");
    assert!((first.t_s - 11.5).abs() <= 1.0, "replan at {} s", first.t_s);
    assert!(first.reason.score < first.reason.threshold && first.reason.threshold == 0.7);
    assert!(
        first.planner.adopted && first.planner.status == ReplanStatus::Search(PlanStatus::Found)
    );
    assert_eq!(
        first.planner.traffic_rule_weight_before, None,
        "forbidden before"
    );
    assert_eq!(first.planner.traffic_rule_weight_after, Some(2.0));
    assert!(
        first
            .reason
            .sentence
            .starts_with("Replanned at 11.7 s because the driver's time efficiency")
    );
    assert_eq!(s.replans.len(), run.replans.len());
    // It enters the oncoming lane, passes the cyclist, and returns to its lane.
    let entered = run
        .steps
        .iter()
        .position(|r| signal(r, "in_oncoming_lane") > 0.5)
        .expect("enters");
    let passed = run
        .steps
        .iter()
        .position(|r| !behind_cyclist(r))
        .expect("passes");
    let back = run.steps[passed..]
        .iter()
        .position(|r| signal(r, "lateral_offset") > 0.0)
        .map(|i| i + passed)
        .expect("returns to its lane");
    assert!(
        entered
            > run
                .steps
                .iter()
                .position(|r| r.decision == Decision::Replan)
                .expect("replan step")
    );
    assert!(entered < passed && passed < back);
    assert!(
        run.steps[back..]
            .iter()
            .all(|r| signal(r, "lateral_offset") > 0.0),
        "stays in its lane"
    );
    assert!(s.max_oncoming_intrusion_m > 0.0 && s.max_oncoming_intrusion_m < 2.0);
    // The paper: about 18 s.
    let t_goal = s.time_to_goal_s.expect("reached the goal");
    assert!((t_goal - 18.0).abs() <= 2.0, "goal at {t_goal} s");
    // During the pass the cyclist's and the policymaker's scores dip ...
    assert!(s.min_score.get("cyclist[c1]").expect("cyclist") < 1.0);
    assert!(s.min_score.get("policymaker").expect("policymaker") < 1.0);
    // ... and after it every score returns to 1.0 and stays there.
    let recovered = run
        .steps
        .iter()
        .position(|r| r.stakeholders.iter().all(|st| st.score == 1.0) && r.step as usize > back)
        .expect("every score back at 1");
    for r in &run.steps[recovered..] {
        assert!(
            r.stakeholders.iter().all(|st| st.score == 1.0),
            "at t = {}",
            r.t_s
        );
    }
    for name in ["policymaker", "cyclist[c1]", "driver"] {
        assert_eq!(s.final_score.get(name), Some(1.0), "{name}");
    }
}

/// The paper's scenario with the MPC horizon set to `steps` (the file has 13).
fn with_horizon(steps: usize) -> String {
    let line = "horizon_steps = 13\n";
    assert!(
        defaults::SCENARIO_TOML.contains(line),
        "the scenario sets the horizon"
    );
    defaults::SCENARIO_TOML.replace(line, &format!("horizon_steps = {steps}\n"))
}

/// A longer horizon must not make the supervised run worse (issue 10: at N = 50 the MPC,
/// linearised after the replan about its solution for the old path, drifted 3 m off the new
/// one and hit the cyclist). Every horizon reaches the goal without collision or leaving the
/// road, passes at least as wide as N = 26 (less 2 cm: the passes differ by millimetres), and
/// stays within 10 cm of the path: the pass itself leaves only ~0.5 m of body clearance, and
/// every horizon tracks to under 3 cm (the failure was 3 m).
#[test]
fn supervised_runs_at_longer_horizons_pass_as_safely() {
    const CLEARANCE_TOLERANCE_M: f64 = 0.02;
    const LATERAL_ERROR_BOUND_M: f64 = 0.1;
    let least_clearance_m = |run: &Run| {
        run.summary
            .agents
            .iter()
            .find(|a| a.id == "c1")
            .and_then(|a| a.min_clearance_m)
            .expect("the cyclist's clearance measured")
    };
    let at_26 = least_clearance_m(&run_with(&with_horizon(26), Mode::Supervised));
    for steps in [13, 26, 50] {
        let run = run_with(&with_horizon(steps), Mode::Supervised);
        let s = &run.summary;
        assert_eq!(s.end, EndReason::Goal, "N = {steps}");
        assert!(s.reached_goal && !s.collision && !s.off_road, "N = {steps}");
        assert_eq!(s.mpc_fallbacks, 0, "N = {steps}");
        let clearance_m = least_clearance_m(&run);
        assert!(
            clearance_m >= at_26 - CLEARANCE_TOLERANCE_M,
            "N = {steps}: {clearance_m} m, N = 26: {at_26} m"
        );
        // The final record has no reference (NaN).
        let worst = run
            .steps
            .iter()
            .filter(|r| r.reference.lateral_error_m.is_finite())
            .max_by(|a, b| {
                a.reference
                    .lateral_error_m
                    .abs()
                    .total_cmp(&b.reference.lateral_error_m.abs())
            })
            .expect("steps");
        assert!(
            worst.reference.lateral_error_m.abs() <= LATERAL_ERROR_BOUND_M,
            "N = {steps}: {} m off the path at {} s",
            worst.reference.lateral_error_m,
            worst.t_s
        );
    }
}

#[test]
fn runs_are_deterministic_to_the_byte() {
    let a = paper_run(Mode::Supervised);
    let b = paper_run(Mode::Supervised);
    assert_eq!(steps_csv(&a.steps), steps_csv(&b.steps));
    assert_eq!(
        serde_json::to_string(&a.replans.iter().map(ReplanView::from).collect::<Vec<_>>())
            .expect("json"),
        serde_json::to_string(&b.replans.iter().map(ReplanView::from).collect::<Vec<_>>())
            .expect("json")
    );
}

/// Compares `actual` with the golden file, or rewrites it under `BLESS=1`.
fn golden(name: &str, actual: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/golden")
        .join(name);
    if std::env::var_os("BLESS").is_some() {
        std::fs::write(&path, actual).expect("golden file written");
        return;
    }
    let expected = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (run with BLESS=1 to create it)", path.display()));
    if expected != actual {
        let line = expected
            .lines()
            .zip(actual.lines())
            .position(|(e, a)| e != a)
            .map_or_else(|| "the length".to_owned(), |i| format!("line {}", i + 1));
        panic!(
            "{} differs from this run at {line}; if the change is intended, BLESS=1",
            path.display()
        );
    }
}

/// The run's files as `reasonable run` writes them (the public format).
fn golden_files(tag: &str, run: &Run) {
    let mut summary = serde_json::to_string_pretty(&SummaryView::from(&run.summary)).expect("json");
    summary.push('\n');
    golden(&format!("{tag}.summary.json"), &summary);
    let replans: String = run
        .replans
        .iter()
        .map(|r| serde_json::to_string(&ReplanView::from(r)).expect("json") + "\n")
        .collect();
    golden(&format!("{tag}.replans.jsonl"), &replans);
    // Every 10th step (1 s) keeps the file reviewable; the determinism test covers all.
    let sampled: Vec<StepRecord> = run
        .steps
        .iter()
        .filter(|r| r.step % 10 == 0)
        .cloned()
        .collect();
    golden(&format!("{tag}.steps.csv"), &steps_csv(&sampled));
}

#[test]
fn golden_baseline() {
    golden_files("baseline", &paper_run(Mode::Baseline));
}

#[test]
fn golden_supervised() {
    golden_files("supervised", &paper_run(Mode::Supervised));
}

#[test]
fn a_planner_that_finds_nothing_is_recorded_and_the_old_path_kept() {
    // A budget too small for any search: the initial plan falls back to the straight path to
    // the goal, the replan fails and says so, and the car keeps following safely.
    // The paper's single response (the judged policy keeps the plan instead: its own test).
    let run = run_with(
        "[planner]\nmax_expansions = 3\n[supervision.decision]\npolicy = \"paper\"\n",
        Mode::Supervised,
    );
    let first = run.replans.first().expect("the trigger still fires");
    assert_eq!(first.reason.stakeholder, "driver");
    assert_eq!(
        first.planner.status,
        ReplanStatus::Search(PlanStatus::BudgetExhausted)
    );
    assert!(!first.planner.adopted && first.new_path.is_empty());
    assert!(
        first
            .reason
            .sentence
            .ends_with("The planner found no new path (budget_exhausted); the old one was kept.")
    );
    // A failed replan is tried again every `min_interval_s` (2 s) while the driver stays
    // below, within the budget of 10; each failure keeps the old path and says so (near the
    // goal, 3 expansions finally suffice).
    assert!(run.replans.len() > 1 && run.replans.len() <= 10);
    for (a, b) in run.replans.iter().zip(&run.replans[1..]) {
        assert!(!a.planner.adopted && a.new_path.is_empty());
        assert!(b.t_s - a.t_s >= 2.0 - 1e-9, "{} then {}", a.t_s, b.t_s);
    }
    let s = &run.summary;
    assert!(s.reached_goal && !s.collision);
    assert_eq!(s.max_oncoming_intrusion_m, 0.0);
}

#[test]
fn a_failing_solver_brakes_and_is_recorded_every_step() {
    let run = run_with(
        "[time]\nlimit_s = 5.0\n[mpc]\nmax_iterations = 1\n",
        Mode::Baseline,
    );
    let s = &run.summary;
    assert_eq!(s.end, EndReason::TimeLimit);
    assert!(!s.collision);
    assert_eq!(
        s.mpc_fallbacks,
        run.steps.len() as u64 - 1,
        "every control step fell back"
    );
    for r in &run.steps[..run.steps.len() - 1] {
        assert_eq!(r.solver.status, SolverStatus::Mpc(MpcStatus::MaxIterations));
        assert!(r.solver.fallback);
        assert!(
            r.input.accel_mps2 <= 0.0,
            "the fallback brakes: {:?}",
            r.input
        );
    }
    let last = run.steps.last().expect("steps");
    assert!(
        last.ego.speed_mps.abs() < 1e-9,
        "stopped: {}",
        last.ego.speed_mps
    );
}
