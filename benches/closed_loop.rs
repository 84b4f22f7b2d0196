//! The paper's experiment end to end: set-up (initial A* plan, QP build) and every control
//! step of the run (signals, the three stakeholders, trigger, replan, reference, MPC,
//! simulator), for the supervised and the baseline run. The authors' Python implementation
//! takes 25.7 s (supervised) and 60.0 s (baseline) for the same runs on this kind of machine.
//! `supervised_run_judged` is the supervised run under `[supervision.decision] policy =
//! "reasons"` (the default policy; the paper's experiment names `paper`) with the default
//! reference, which slows for bends (the paper's experiment keeps the paper's tracker): one
//! decision among six candidates, each rolled out over 10 s by the tracking predictor
//! (target: the whole run under 150 ms).
//! `decision/paper_trigger_9_candidates` is one decision alone: the paper's scenario under the
//! `reasons` policy with two pass speeds (keep, follow_back, pass_paper and three clearances
//! at 20 and 30 km/h: nine candidates, each predicted over 10 s), stepped to the step before
//! the trigger outside the timing, then the one step that decides (its MPC step, about
//! 0.2 ms, included; target: at most 20 ms, goal 5 ms).
//! `baseline_run_ten_agents` adds nine pedestrians walking along the pavement, each measured
//! and checked every step (target: at most twice `baseline_run`'s time per step).

use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use reasonable_control::reference::SpeedProfileSettings;
use reasonable_dsl::{Program, Vocabulary, compile};
use reasonable_episode::decision::DecisionPolicy;
use reasonable_episode::defaults;
use reasonable_episode::episode::Episode;
use reasonable_episode::scenario::Scenario;
use reasonable_supervisor::Mode;

fn program() -> Program {
    compile(&defaults::stakeholder_sources(), &Vocabulary::standard())
        .program
        .expect("the paper's stakeholders compile")
}

fn run(program: &Program, mode: Mode) -> u64 {
    run_with(program, mode, DecisionPolicy::Paper)
}

fn run_with(program: &Program, mode: Mode, policy: DecisionPolicy) -> u64 {
    let mut scenario = defaults::scenario().expect("the embedded scenario parses");
    scenario.supervision.decision.policy = policy;
    if policy == DecisionPolicy::Reasons {
        judged_defaults(&mut scenario);
    }
    let mut episode = Episode::new(scenario, Some(program.clone()), mode).expect("valid");
    let mut steps = 0;
    let summary = episode.run(|_| steps += 1).expect("the run ends");
    assert!(summary.reached_goal);
    steps
}

/// The paper's scenario with nine more agents: pedestrians walking along the far pavement.
fn ten_agents(program: &Program) -> u64 {
    let mut toml = defaults::SCENARIO_TOML.to_owned();
    for i in 0..9 {
        toml.push_str(&format!(
            "\n[[agents]]\nid = \"p{i}\"\nkind = \"pedestrian\"\nx_m = -5.5\ny_m = {}\n\
             heading_deg = 90.0\nspeed_kmh = 4.0\n",
            -20.0 + 5.0 * f64::from(i)
        ));
    }
    let scenario = Scenario::parse("ten_agents", &toml).expect("the scenario parses");
    let mut episode = Episode::new(scenario, Some(program.clone()), Mode::Baseline).expect("valid");
    let mut steps = 0;
    episode.run(|_| steps += 1).expect("the run ends");
    steps
}

fn closed_loop(c: &mut Criterion) {
    let program = program();
    let mut group = c.benchmark_group("closed_loop");
    group.sample_size(20);
    group.bench_function("supervised_run", |b| {
        b.iter(|| black_box(run(&program, Mode::Supervised)))
    });
    group.bench_function("supervised_run_judged", |b| {
        b.iter(|| {
            black_box(run_with(
                &program,
                Mode::Supervised,
                DecisionPolicy::Reasons,
            ))
        })
    });
    group.bench_function("baseline_run", |b| {
        b.iter(|| black_box(run(&program, Mode::Baseline)))
    });
    group.bench_function("baseline_run_ten_agents", |b| {
        b.iter(|| black_box(ten_agents(&program)))
    });
    group.finish();
}

/// What a scenario that names neither has: the judged policy, and a reference that slows for
/// bends (the paper's experiment keeps the paper's tracker, which does not).
fn judged_defaults(scenario: &mut Scenario) {
    scenario.supervision.decision.policy = DecisionPolicy::Reasons;
    scenario.speed_profile.max_lateral_accel_mps2 =
        SpeedProfileSettings::default().max_lateral_accel_mps2;
}

/// The paper's scenario judged by its reasons, with two pass speeds (nine candidates).
fn judged_scenario() -> Scenario {
    let mut scenario = defaults::scenario().expect("the embedded scenario parses");
    judged_defaults(&mut scenario);
    scenario.supervision.decision.pass_speeds_kmh = vec![20.0, 30.0];
    scenario
}

/// An episode stepped to just before its first decision (at `trigger_step`).
fn before_the_trigger(program: &Program, trigger_step: u64) -> Episode {
    let mut episode =
        Episode::new(judged_scenario(), Some(program.clone()), Mode::Supervised).expect("valid");
    for _ in 0..trigger_step {
        let outcome = episode.step().expect("not ended before the trigger");
        assert!(outcome.replan.is_none(), "the trigger came early");
    }
    episode
}

fn decision(c: &mut Criterion) {
    let program = program();
    // Where the trigger fires, found once (the run is deterministic).
    let mut episode =
        Episode::new(judged_scenario(), Some(program.clone()), Mode::Supervised).expect("valid");
    let (trigger_step, candidates) = std::iter::from_fn(|| episode.step())
        .find_map(|o| {
            let d = o.replan?.decision?;
            Some((o.record.step, d.candidates.len()))
        })
        .expect("the run decides");
    assert!(candidates >= 8, "{candidates} candidates");
    let mut group = c.benchmark_group("decision");
    group.sample_size(20);
    group.bench_function("paper_trigger_9_candidates", |b| {
        b.iter_batched(
            || before_the_trigger(&program, trigger_step),
            |mut episode| {
                let outcome = episode.step().expect("the deciding step");
                assert!(outcome.replan.is_some());
                black_box(outcome)
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group!(benches, closed_loop, decision);
criterion_main!(benches);
