//! The paper's experiment end to end: set-up (initial A* plan, QP build) and every control
//! step of the run (signals, the three stakeholders, trigger, replan, reference, MPC,
//! simulator), for the supervised and the baseline run. The authors' Python implementation
//! takes 25.7 s (supervised) and 60.0 s (baseline) for the same runs on this kind of machine.
//! `supervised_run_judged` is the supervised run under `[supervision.decision] policy =
//! "reasons"`: one decision among six candidates, each rolled out over 10 s (target: the
//! whole run under 150 ms; the decision's own time is the difference to `supervised_run`).
//! `baseline_run_ten_agents` adds nine pedestrians walking along the pavement, each measured
//! and checked every step (target: at most twice `baseline_run`'s time per step).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use reasonable_dsl::{Program, Vocabulary, compile};
use reasonable_supervisor::Mode;
use reasonable_supervisor::decision::DecisionPolicy;
use reasonable_supervisor::defaults;
use reasonable_supervisor::episode::Episode;
use reasonable_supervisor::scenario::Scenario;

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

criterion_group!(benches, closed_loop);
criterion_main!(benches);
