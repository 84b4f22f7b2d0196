//! Property tests of evaluation: scores stay in [0, 1] whatever the signals (NaN and ±∞
//! included), timer-driven terms never increase while their condition holds, streaks reset,
//! evaluation is deterministic, and terms the checker does not warn about stay in [0, 1] for
//! signals within the vocabulary's ranges.

use proptest::prelude::*;
use reasonable_base::text::Source;
use reasonable_dsl::{AgentRef, Program, SignalFrame, ValueType, Vocabulary, compile};

/// The agents every program here is built for: two cyclists (two instances of each
/// cyclist-bound stakeholder) and a pedestrian.
fn agents() -> Vec<AgentRef> {
    [("c1", "cyclist"), ("p1", "pedestrian"), ("c2", "cyclist")]
        .iter()
        .map(|(id, kind)| AgentRef {
            id: (*id).into(),
            kind: (*kind).into(),
        })
        .collect()
}

/// Values for every signal of the vocabulary, the ego's then each agent's.
fn values_per_frame() -> usize {
    Vocabulary::standard().len() * (1 + agents().len())
}

fn load(paths: &[&str]) -> Program {
    let vocab = Vocabulary::standard();
    let sources: Vec<Source> = paths
        .iter()
        .map(|p| {
            let path = format!("{}/{p}", env!("CARGO_MANIFEST_DIR"));
            Source::new(p.to_string(), std::fs::read_to_string(path).expect("file"))
        })
        .collect();
    let c = compile(&sources, &vocab);
    assert!(!c.has_errors(), "{}", c.render(&sources));
    c.program.expect("compiles").with_agents(&agents())
}

fn paper() -> Program {
    load(&[
        "stakeholders/policymaker.reasons",
        "stakeholders/cyclist.reasons",
        "stakeholders/driver.reasons",
    ])
}

/// Any value a careless producer could send.
fn wild_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -100.0..100.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => prop_oneof![Just(0.0), Just(-0.0), Just(1e300), Just(-1e300), Just(f64::MIN_POSITIVE)],
    ]
}

fn wild_dt() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => 0.0..1.0f64,
        1 => Just(f64::NAN),
        1 => Just(-0.1),
        1 => Just(f64::INFINITY),
    ]
}

fn frames(n_signals: usize, len: usize) -> impl Strategy<Value = Vec<(Vec<f64>, f64)>> {
    prop::collection::vec(
        (prop::collection::vec(wild_value(), n_signals), wild_dt()),
        1..len,
    )
}

fn frame_from(vocab: &Vocabulary, values: &[f64]) -> SignalFrame {
    let n = agents().len();
    let mut f = SignalFrame::with_agents(vocab, n);
    let mut values = values.iter();
    for row in 0..=n {
        for spec in vocab.signals() {
            let (Some(id), Some(v)) = (vocab.id(&spec.name), values.next()) else {
                continue;
            };
            match row {
                0 => f.set(id, *v),
                agent => f.set_agent(agent - 1, id, *v),
            }
        }
    }
    f
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn scores_and_terms_stay_in_unit_interval(trace in frames(values_per_frame(), 60)) {
        let vocab = Vocabulary::standard();
        for program in [paper(), load(&["tests/data/ok/every_construct.reasons"])] {
            let mut ev = program.evaluator();
            for (values, dt) in &trace {
                let e = ev.step(&frame_from(&vocab, values), *dt);
                for (s, st) in program.stakeholders().iter().enumerate() {
                    let score = e.score(s);
                    prop_assert!((0.0..=1.0).contains(&score), "{} score {score}", st.name);
                    for t in 0..st.terms.len() {
                        let v = e.term(s, t);
                        prop_assert!((0.0..=1.0).contains(&v), "{}.{t} = {v}", st.name);
                    }
                    for (name, v) in e.accumulators(s) {
                        prop_assert!(v.is_finite() && v >= 0.0, "{}.{name} = {v}", st.name);
                    }
                }
            }
        }
    }

    #[test]
    fn timer_driven_terms_never_increase_while_their_condition_holds(
        steps in prop::collection::vec((0.0..20.0f64, any::<bool>(), 0.0..0.5f64, -3.0..3.0f64), 2..120)
    ) {
        let program = paper();
        let vocab = Vocabulary::standard();
        let driver = program.stakeholder_index("driver").expect("driver");
        let cyclist = program.stakeholder_index("cyclist[c1]").expect("cyclist c1");
        let mut ev = program.evaluator();
        // (driver efficiency, cyclist comfort) at the previous step, when its condition held.
        let mut prev: [Option<f64>; 2] = [None, None];
        for (d, behind, dt, offset) in steps {
            // Cyclist c1 at distance d, ahead or behind; the other agents unknown (NaN).
            let mut f = SignalFrame::with_agents(&vocab, agents().len());
            let id = |n: &str| vocab.id(n).expect("signal");
            f.set_agent(0, id("ref_distance"), d);
            f.set_agent(0, id("ref_gap"), if behind { d.max(0.1) } else { -1.0 });
            f.set(id("lateral_offset"), offset);
            let e = ev.step(&f, dt);
            // Conditions as written in the files: behind and within d_th.
            let holds = [behind && d < 12.0, behind && d < 8.0];
            let now = [e.term(driver, 0), e.term(cyclist, 1)];
            for k in 0..2 {
                if holds[k] {
                    if let Some(p) = prev[k] {
                        prop_assert!(now[k] <= p, "term {k} rose from {p} to {} while its condition held", now[k]);
                    }
                    prev[k] = Some(now[k]);
                } else {
                    prev[k] = None;
                }
            }
        }
    }

    #[test]
    fn streaks_reset_and_timers_do_not(steps in prop::collection::vec((any::<bool>(), 0.0..1.0f64), 1..80)) {
        let vocab = Vocabulary::standard();
        let src = Source::new("s.reasons", "stakeholder s \"S\" {\n\
            timer total while in_oncoming_lane\n\
            streak current while in_oncoming_lane\n\
            reason r \"r\" = decay(current, above: 0 s, rate: 1 /s) * decay(total, above: 0 s, rate: 0.01 /s)\n\
            score = product(r)\n}\n");
        let c = compile(std::slice::from_ref(&src), &vocab);
        let program = c.program.expect("compiles");
        let mut ev = program.evaluator();
        let (mut total, mut current) = (0.0f64, 0.0f64);
        for (behind, dt) in steps {
            let mut f = SignalFrame::new(&vocab);
            f.set_by_name(&vocab, "in_oncoming_lane", if behind { 1.0 } else { 0.0 }).expect("signal");
            let e = ev.step(&f, dt);
            if behind {
                total += dt;
                current += dt;
            } else {
                current = 0.0;
            }
            let acc: Vec<f64> = e.accumulators(0).map(|(_, v)| v).collect();
            // Same additions in the same order: exact.
            prop_assert_eq!(acc, vec![total, current]);
            // Terms read the updated value in the same step.
            let expect = (-current).exp() * (-0.01 * total).exp();
            prop_assert!((e.term(0, 0) - expect).abs() < 1e-12);
        }
    }

    #[test]
    fn evaluation_is_bitwise_deterministic(trace in frames(values_per_frame(), 40)) {
        let vocab = Vocabulary::standard();
        let program = paper();
        let run = || {
            let mut ev = program.evaluator();
            let mut out = Vec::new();
            for (values, dt) in &trace {
                let e = ev.step(&frame_from(&vocab, values), *dt);
                for s in 0..program.stakeholders().len() {
                    out.push(e.score(s).to_bits());
                    out.push(e.raw_score(s).to_bits());
                }
            }
            out
        };
        prop_assert_eq!(run(), run());
    }

    #[test]
    fn unwarned_terms_stay_in_range_for_signals_in_their_ranges(
        unit_values in prop::collection::vec(0.0..=1.0f64, values_per_frame()),
        timers in prop::collection::vec(0.0..100.0f64, 4),
    ) {
        // The paper's files and the `ok` example draw no range warning; so for any signals
        // inside the vocabulary's ranges, every raw term must lie in [0, 1].
        let vocab = Vocabulary::standard();
        let program = load(&[
            "stakeholders/policymaker.reasons",
            "stakeholders/cyclist.reasons",
            "stakeholders/driver.reasons",
            "tests/data/ok/every_construct.reasons",
        ]);
        let in_range: Vec<f64> = vocab
            .signals()
            .iter()
            .cycle()
            .zip(&unit_values)
            .map(|(spec, u)| match spec.ty {
                ValueType::Bool => if *u < 0.5 { 0.0 } else { 1.0 },
                ValueType::Number(_) => {
                    let lo = spec.min.max(-1e3);
                    let hi = spec.max.min(1e3);
                    lo + (hi - lo) * u
                }
            })
            .collect();
        let f = frame_from(&vocab, &in_range);
        let mut ev = program.evaluator();
        let mut k = 0;
        for st in program.stakeholders() {
            for a in &st.accumulators {
                ev.set_accumulator(&st.name, &a.name, timers[k % timers.len()]).expect("timer");
                k += 1;
            }
        }
        let e = ev.step(&f, 0.0);
        for (s, st) in program.stakeholders().iter().enumerate() {
            for t in 0..st.terms.len() {
                let v = e.raw_term(s, t);
                prop_assert!((-1e-12..=1.0 + 1e-12).contains(&v), "{}.{} = {v}", st.name, st.terms[t].name);
            }
        }
    }
}
