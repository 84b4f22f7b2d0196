//! Decisions judged by predicted reasons (`[supervision.decision] policy = "reasons"`), against
//! what a person expects: a response that does not serve the reason it answers is not
//! chosen, nothing better keeps the plan and says so, oncoming traffic is waited for, a
//! passing-clearance stakeholder keeps every pass at 1.5 m, and the rule never chooses worse
//! than keeping the plan or a predicted collision.

use proptest::prelude::*;
use reasonable_base::text::Source;
use reasonable_dsl::{Program, Vocabulary, compile};
use reasonable_episode::defaults;
use reasonable_episode::records::{CandidateRecord, DecisionRecord, EndReason};
use reasonable_supervisor::Mode;

use crate::episodes::{Run, agent_signal, run, signal};
use crate::support::repo;

/// The paper's stakeholders and, from stakeholders/examples/, the named ones.
fn program_with(examples: &[&str], extra: &[(&str, &str)]) -> Program {
    let mut sources = defaults::stakeholder_sources();
    for name in examples {
        let path = repo()
            .join("stakeholders/examples")
            .join(format!("{name}.reasons"));
        let text = std::fs::read_to_string(&path).expect("the example file");
        sources.push(Source::new(path.display().to_string(), text));
    }
    for (name, text) in extra {
        sources.push(Source::new(*name, *text));
    }
    let c = compile(&sources, &Vocabulary::standard());
    assert!(!c.has_errors(), "{}", c.render(&sources));
    c.program.expect("compiles")
}

/// A scenario file with the `reasons` decision policy added.
fn with_reasons_policy(file: &str, more: &str) -> String {
    let text = std::fs::read_to_string(repo().join("scenarios").join(file)).expect("the file");
    let text = text.replace("\npolicy = \"paper\"", "\npolicy = \"reasons\"");
    if text.contains("policy = \"reasons\"") {
        format!("{text}\n{more}")
    } else {
        format!("{text}\n[supervision.decision]\npolicy = \"reasons\"\n{more}")
    }
}

fn decisions(run: &Run) -> Vec<&DecisionRecord> {
    run.replans
        .iter()
        .filter_map(|r| r.decision.as_ref())
        .collect()
}

fn candidate<'a>(d: &'a DecisionRecord, name: &str) -> &'a CandidateRecord {
    d.candidates
        .iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("candidate {name}"))
}

fn chosen(d: &DecisionRecord) -> &CandidateRecord {
    candidate(d, &d.chosen)
}

fn predicted_least(c: &CandidateRecord, stakeholder: &str) -> f64 {
    c.predicted
        .iter()
        .find(|p| p.stakeholder == stakeholder)
        .map(|p| p.least)
        .unwrap_or_else(|| panic!("{stakeholder} predicted for {}", c.name))
}

/// The least body clearance to `id` while alongside it (the pass), if there was one.
fn pass_clearance(run: &Run, id: &str) -> Option<f64> {
    run.steps
        .iter()
        .filter(|r| agent_signal(r, id, "alongside") > 0.5)
        .map(|r| agent_signal(r, id, "clearance"))
        .reduce(f64::min)
}

#[test]
fn the_paper_run_judged_by_its_reasons_passes_wider_than_the_paper_and_explains_why() {
    let text = with_reasons_policy("cyclist_overtake.toml", "");
    let run = run("paper", &text, program_with(&[], &[]), Mode::Supervised);
    assert_eq!(run.summary.end, EndReason::Goal);
    let first = decisions(&run)[0];
    assert_eq!(run.replans[0].reason.stakeholder, "driver");
    // Every candidate is there, planned, with a prediction for every stakeholder.
    for name in ["keep", "follow_back", "pass_paper", "pass_1m"] {
        assert!(candidate(first, name).planned, "{name}");
        assert_eq!(candidate(first, name).predicted.len(), 3, "{name}");
    }
    // Keeping the plan leaves the driver to decay, as the paper's equations say: about
    // e^(-0.2 (21.7 - 10)) = 0.09 at the horizon.
    assert!(predicted_least(candidate(first, "keep"), "driver") < 0.15);
    // The paper's pass is predicted to bring the cyclist to 0.29, as it does in the paper's
    // run; a wider one serves the cyclist better and is chosen.
    let paper_pass = candidate(first, "pass_paper");
    assert!((predicted_least(paper_pass, "cyclist[c1]") - 0.29).abs() < 0.02);
    let c = chosen(first);
    assert!(
        c.name.starts_with("pass_") && c.name != "pass_paper",
        "{}",
        c.name
    );
    assert!(predicted_least(c, "cyclist[c1]") > predicted_least(paper_pass, "cyclist[c1]"));
    // Maximin: no candidate has a higher least margin than the chosen one.
    for other in &first.candidates {
        assert!(other.objective <= c.objective + 1e-9, "{}", other.name);
    }
    assert!(
        first.sentence.starts_with("Chose to overtake"),
        "{}",
        first.sentence
    );
    assert!(
        first
            .sentence
            .contains("Not chosen: to keep the current plan (the driver's score would fall to")
    );
    // What was predicted is what happened: the pass leaves at least a metre between bodies,
    // within the tracking predictor's tolerance against the MPC (0.3 m; the unit tests of
    // episode/decide.rs).
    let clearance = pass_clearance(&run, "c1").expect("a pass");
    assert!(clearance >= 1.0, "{clearance}");
    assert!((clearance - c.least_clearance_m.get("c1").expect("predicted")).abs() < 0.3);
}

#[test]
fn a_trigger_by_the_cyclists_safety_never_chooses_less_cyclist_safety_than_keeping() {
    // The cyclist starts 5 m ahead: its safety is below its threshold from the first step.
    let text =
        with_reasons_policy("cyclist_overtake.toml", "").replace("y_m = -12.3", "y_m = -17.0");
    let run = run("close", &text, program_with(&[], &[]), Mode::Supervised);
    let by_cyclist: Vec<_> = run
        .replans
        .iter()
        .filter(|r| r.reason.stakeholder == "cyclist[c1]")
        .filter_map(|r| r.decision.as_ref())
        .collect();
    assert!(!by_cyclist.is_empty(), "the cyclist's safety triggers");
    for d in by_cyclist {
        let keep = predicted_least(candidate(d, "keep"), "cyclist[c1]");
        let chosen = predicted_least(chosen(d), "cyclist[c1]");
        assert!(chosen >= keep - 1e-9, "{}: {chosen} < {keep}", d.chosen);
    }
    assert_ne!(run.summary.end, EndReason::Collision);
}

#[test]
fn a_stakeholder_no_candidate_can_help_keeps_the_plan_and_says_so() {
    let grumpy = "stakeholder grumpy \"a grumpy bystander\" {\n\
        reason mood \"mood\" = 0.5\n\
            explain \"nothing the car does pleases them\"\n\
        score = product(mood)\n}\n";
    let text = with_reasons_policy("cyclist_overtake.toml", "");
    let program = program_with(&[], &[("grumpy.reasons", grumpy)]);
    let run = run("grumpy", &text, program, Mode::Supervised);
    let first = &run.replans[0];
    assert_eq!(first.reason.stakeholder, "grumpy");
    assert!(first.t_s < 0.05, "at the first step");
    let d = first.decision.as_ref().expect("a decision");
    assert_eq!(d.chosen, "keep");
    assert!(
        d.sentence.starts_with("Kept the current plan"),
        "{}",
        d.sentence
    );
    assert!(!first.planner.adopted);
    // Every candidate is predicted to leave the bystander where they are.
    for c in &d.candidates {
        assert!(
            (predicted_least(c, "grumpy") - 0.5).abs() < 1e-12,
            "{}",
            c.name
        );
    }
    // The car does not swerve for them: it is in its lane until the driver has a reason.
    let until = run.replans.get(1).map_or(f64::INFINITY, |r| r.t_s);
    assert!(
        run.steps
            .iter()
            .filter(|r| r.t_s < until)
            .all(|r| signal(r, "in_oncoming_lane") < 0.5)
    );
}

/// A pedestrian at the kerb who wants the car to stop for them: the longer it comes on
/// towards them without stopping (while they are on its side of the road), the lower their
/// score. Keeping the plan drives on past them; only stopping helps.
const KERB: &str = "stakeholder kerb \"a pedestrian at the kerb\" for each pedestrian {\n\
    threshold 0.9\n\
    param k = 0.3 /s\n\
    let approaching = ahead and lateral_clearance < 3 m and gap < 40 m and ego_speed > 0.5 m/s\n\
    streak t_approach while approaching\n\
    reason let_cross \"let me cross\" = decay(t_approach, above: 0.5 s, rate: k)\n\
        explain \"the car came on towards them for {t_approach} without stopping\"\n\
    score = product(let_cross)\n}\n";

const KERB_SCENARIO: &str = "[scenario]\nname = \"kerb\"\n\
    [time]\nlimit_s = 40.0\n\
    [[agents]]\nid = \"p1\"\nkind = \"pedestrian\"\nx_m = 5.0\ny_m = 10.0\n\
    heading_deg = 180.0\nmotion = \"route\"\n\
    route = [{ x_m = 5.0, y_m = 10.0, t_s = 6.0 }, { x_m = -5.5, y_m = 10.0, speed_kmh = 5.0 }]\n";

#[test]
fn a_pedestrian_who_asks_the_car_to_stop_gets_the_wait_candidate_and_the_car_stops() {
    let program = program_with(&[], &[("kerb.reasons", KERB)]);
    let run = run("kerb", KERB_SCENARIO, program, Mode::Supervised);
    let first = &run.replans[0];
    assert_eq!(first.reason.stakeholder, "kerb[p1]");
    let d = first.decision.as_ref().expect("a decision");
    assert_eq!(d.chosen, "wait", "{}", d.sentence);
    assert!(first.planner.adopted);
    assert!(
        d.sentence
            .starts_with("Chose to stop on the current path as soon as it can, wait 5 s"),
        "{}",
        d.sentence
    );
    // Keeping the plan drives on towards them: predicted lower, and said so.
    let keep = candidate(d, "keep");
    let wait = candidate(d, "wait");
    assert!(predicted_least(wait, "kerb[p1]") > predicted_least(keep, "kerb[p1]") + 0.05);
    assert!(
        keep.why_not
            .as_deref()
            .is_some_and(|w| w.starts_with("a pedestrian at the kerb p1's score would fall to")),
        "{:?}",
        keep.why_not
    );
    // And it is what happens: the car stops well before the pedestrian, within the 3 m/s²
    // the profile plans (8.3 m/s comes to rest in 11.6 m), stays stopped for the 5 s, and
    // reaches its goal once they have crossed (they wait at the kerb until 6 s).
    let after: Vec<_> = run.steps.iter().filter(|r| r.t_s > first.t_s).collect();
    let stopped: Vec<_> = after.iter().filter(|r| r.ego.speed_mps < 0.1).collect();
    let stop = stopped.first().expect("the car stops");
    assert!(
        stop.ego.y_m < 10.0 - 4.0,
        "stopped at y = {} m",
        stop.ego.y_m
    );
    assert!(stop.ego.y_m - after[0].ego.y_m < 11.6 + 1.0);
    let held_s = stopped
        .windows(2)
        .take_while(|w| w[1].step == w[0].step + 1)
        .count() as f64
        * 0.1;
    assert!(held_s >= 4.9, "stopped for {held_s} s");
    assert_eq!(run.summary.end, EndReason::Goal);
}

#[test]
fn judged_passes_slow_for_their_bends_and_turn_gently() {
    // The reference keeps v²|κ| at or under 3 m/s² (speed_profile.max_lateral_accel_mps2);
    // the MPC's corrections on the merges add up to about 1 m/s² (measured 2.6 to 4.0).
    // Before the limit these passes turned at 5.5 to 9 m/s². The paper's experiment keeps the
    // paper's tracker (`inf`): here it runs with the default.
    const MAX_LATERAL_ACCEL_MPS2: f64 = 4.5;
    for (file, examples) in [
        ("cyclist_overtake.toml", &[][..]),
        ("fast_cyclist.toml", &[]),
        ("two_cyclists.toml", &[]),
        ("two_lanes.toml", &[]),
        ("oncoming_car.toml", &["oncoming_driver"]),
    ] {
        let text = with_reasons_policy(file, "").replace("max_lateral_accel_mps2 = inf", "");
        let run = run(file, &text, program_with(examples, &[]), Mode::Supervised);
        assert_eq!(run.summary.end, EndReason::Goal, "{file}");
        let c1 = pass_clearance(&run, "c1")
            .unwrap_or_else(|| panic!("{file}: the car passes the cyclist"));
        assert!(c1 >= 1.0, "{file}: passed at {c1} m");
        let lateral = run.summary.max_lateral_accel_mps2;
        assert!(lateral <= MAX_LATERAL_ACCEL_MPS2, "{file}: {lateral} m/s²");
    }
}

#[test]
fn with_an_oncoming_car_the_judged_car_waits_then_passes_after_the_gap() {
    let text = with_reasons_policy("oncoming_car.toml", "");
    let run = run(
        "oncoming",
        &text,
        program_with(&["oncoming_driver"], &[]),
        Mode::Supervised,
    );
    assert_eq!(run.summary.end, EndReason::Goal);
    for r in &run.steps {
        if signal(r, "in_oncoming_lane") > 0.5 {
            let gap = agent_signal(r, "car1", "clearance");
            assert!(
                gap > 30.0 || agent_signal(r, "car1", "ref_gap") < 0.0,
                "at {} s: {gap} m",
                r.t_s
            );
        }
    }
    // It passed the cyclist in the end.
    let last = run.steps.last().expect("steps");
    assert!(agent_signal(last, "c1", "ref_gap") < 0.0);
}

#[test]
fn with_the_passing_clearance_stakeholder_every_pass_keeps_one_and_a_half_metres() {
    for file in [
        "cyclist_overtake.toml",
        "two_cyclists.toml",
        "fast_cyclist.toml",
    ] {
        let text = with_reasons_policy(file, "");
        let program = program_with(&["passing_clearance"], &[]);
        let run = run(file, &text, program, Mode::Supervised);
        assert_ne!(run.summary.end, EndReason::Collision, "{file}");
        let passes: Vec<(String, f64)> = run
            .summary
            .agents
            .iter()
            .filter_map(|a| pass_clearance(&run, &a.id).map(|c| (a.id.clone(), c)))
            .collect();
        assert!(!passes.is_empty(), "{file}: the car passes");
        for (id, c) in passes {
            assert!(c >= 1.5, "{file}: {id} passed at {c} m");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]

    /// Over random worlds (where the cyclist starts, how fast it rides, the driver's
    /// patience), no decision is predicted worse than keeping the plan, and none chosen is
    /// predicted to collide.
    #[test]
    fn no_decision_is_worse_than_keeping_the_plan_or_predicted_to_collide(
        ahead_m in 5.0..14.0f64,
        speed_kmh in 3.0..15.0f64,
        patience_s in 4.0..12.0f64,
    ) {
        // The cyclist's own keys, after `[[agents]]` (the ego has a `speed_kmh` too).
        let text = with_reasons_policy("cyclist_overtake.toml", "");
        let (ego, agents) = text.split_once("[[agents]]").expect("an agent");
        let agents = agents
            .replacen("y_m = -12.3", &format!("y_m = {:.2}", -22.0 + ahead_m), 1)
            .replacen("speed_kmh = 5.0", &format!("speed_kmh = {speed_kmh:.2}"), 1);
        let text = format!("{ego}[[agents]]{agents}");
        let driver = std::fs::read_to_string(repo().join("stakeholders/driver.reasons"))
            .expect("the driver")
            .replace("param t_th = 10 s", &format!("param t_th = {patience_s:.2} s"));
        let mut sources: Vec<Source> = defaults::stakeholder_sources()
            .into_iter()
            .filter(|s| !s.name.contains("driver"))
            .collect();
        sources.push(Source::new("driver.reasons", driver));
        let program = compile(&sources, &Vocabulary::standard()).program.expect("compiles");
        let run = run("random", &text, program, Mode::Supervised);
        for d in decisions(&run) {
            let keep = candidate(d, "keep");
            let chosen = chosen(d);
            prop_assert!(chosen.objective >= keep.objective - 1e-9, "{} < keep", d.chosen);
            prop_assert!(!chosen.collision || keep.collision, "{} collides", d.chosen);
        }
    }
}
