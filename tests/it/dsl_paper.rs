//! Golden tests: the three paper stakeholders (stakeholders/*.reasons) evaluate as the paper's
//! equations 2-6 with Table I's parameters and k1..k4 = 0.2, on both sides of every case.
//!
//! Reference answers are the closed forms, e.g. e^(-0.2 · 1.78); tolerance 1e-12 (the
//! evaluator computes the same IEEE operations, the margin only absorbs the order of
//! operations). The paper's rounded figures are checked with their own tolerance (±0.005).

use reasonable_base::text::Source;
use reasonable_dsl::{
    AgentRef, Evaluation, Evaluator, Program, SignalFrame, SignalScope, Vocabulary, compile,
    source_from_bytes,
};
use reasonable_supervisor::is_misaligned;

const TOL: f64 = 1e-12;

fn program() -> (Program, Vocabulary) {
    let vocab = Vocabulary::standard();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/stakeholders");
    let sources: Vec<Source> = ["policymaker", "cyclist", "driver"]
        .iter()
        .map(|n| {
            let path = format!("{dir}/{n}.reasons");
            let bytes = std::fs::read(&path).expect("stakeholder file present");
            source_from_bytes(&path, &bytes).expect("valid UTF-8")
        })
        .collect();
    let c = compile(&sources, &vocab);
    assert!(c.diagnostics.is_empty(), "{}", c.render(&sources));
    // The paper's one cyclist, `c1`: the cyclist's reasons are its instance `cyclist[c1]`.
    let program = c.program.expect("compiles").with_agents(&[AgentRef {
        id: "c1".into(),
        kind: "cyclist".into(),
    }]);
    (program, vocab)
}

/// The paper's world has one agent, the cyclist: agent signals are its row.
fn frame(vocab: &Vocabulary) -> SignalFrame {
    SignalFrame::with_agents(vocab, 1)
}

fn set(frame: &mut SignalFrame, vocab: &Vocabulary, name: &str, v: f64) {
    let id = vocab.id(name).expect("a signal");
    match vocab.spec(id).map(|s| s.scope) {
        Some(SignalScope::Agent) => frame.set_agent(0, id, v),
        _ => frame.set(id, v),
    }
}

struct World {
    program: Program,
    vocab: Vocabulary,
    ev: Evaluator,
    frame: SignalFrame,
}

impl World {
    fn new() -> Self {
        let (program, vocab) = program();
        let ev = program.evaluator();
        let mut frame = frame(&vocab);
        // A neutral world: in lane, the cyclist riding the car's way far ahead, nothing else
        // matters.
        for (k, v) in [
            ("lateral_offset", 1.0),
            ("ref_distance", 30.0),
            ("ref_gap", 30.0),
            ("same_direction", 1.0),
        ] {
            set(&mut frame, &vocab, k, v);
        }
        World {
            program,
            vocab,
            ev,
            frame,
        }
    }

    fn set(&mut self, name: &str, v: f64) -> &mut Self {
        set(&mut self.frame, &self.vocab, name, v);
        self
    }

    fn timer(&mut self, stakeholder: &str, name: &str, v: f64) -> &mut Self {
        self.ev
            .set_accumulator(stakeholder, name, v)
            .expect("timer exists");
        self
    }

    /// A step of zero length: reads the timers as set, without advancing them.
    fn look(&mut self) -> &Evaluation {
        self.ev.step(&self.frame, 0.0)
    }

    fn idx(&self, s: &str) -> usize {
        self.program.stakeholder_index(s).expect("stakeholder")
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= TOL
}

#[test]
fn the_three_stakeholders_are_there_with_titles_and_thresholds() {
    let (p, _) = program();
    let names: Vec<(&str, &str, f64)> = p
        .stakeholders()
        .iter()
        .map(|s| (s.name.as_str(), s.title.as_str(), s.threshold))
        .collect();
    assert_eq!(
        names,
        vec![
            ("policymaker", "the road policymaker", 0.7),
            ("cyclist[c1]", "the cyclist c1", 0.7),
            ("driver", "the driver", 0.7)
        ]
    );
    let titles: Vec<Vec<&str>> = p
        .stakeholders()
        .iter()
        .map(|s| s.terms.iter().map(|t| t.title.as_str()).collect())
        .collect();
    assert_eq!(
        titles,
        vec![
            vec!["lane compliance"],
            vec!["safety", "comfort"],
            vec!["time efficiency"]
        ]
    );
}

#[test]
fn driver_eq6() {
    let mut w = World::new();
    let d = w.idx("driver");
    // Following closely (behind, 10 m < 12 m) for 11.78 s: e^(-0.2 · 1.78) = 0.7005, the
    // paper's crossing of τ = 0.7 (±0.005).
    w.set("ref_distance", 10.0).set("ref_gap", 1.0);
    w.timer("driver", "t_behind", 11.78);
    let e = w.look();
    assert!(close(e.score(d), (-0.2f64 * 1.78).exp()), "{}", e.score(d));
    assert!((e.score(d) - 0.70).abs() <= 0.005);
    // Exactly at the time threshold and below it: 1.
    w.timer("driver", "t_behind", 10.0);
    assert_eq!(w.look().score(d), 1.0);
    w.timer("driver", "t_behind", 9.9);
    assert_eq!(w.look().score(d), 1.0);
    // Beyond 12 m: 1 whatever the timer.
    w.timer("driver", "t_behind", 30.0);
    w.set("ref_distance", 12.5);
    assert_eq!(w.look().score(d), 1.0);
    // Within 12 m but ahead of the cyclist (passed it): not following, 1.
    w.set("ref_distance", 5.0).set("ref_gap", -1.0);
    assert_eq!(w.look().score(d), 1.0);
    // Back behind: the timer kept its value (never resets), e^(-0.2 · 20).
    w.set("ref_gap", 1.0);
    assert!(close(w.look().score(d), (-4.0f64).exp()));
}

#[test]
fn driver_timer_accumulates_at_the_step_and_crosses_tau_after_about_11_8_s() {
    let mut w = World::new();
    let d = w.idx("driver");
    w.set("ref_distance", 9.7).set("ref_gap", 1.0);
    let threshold = w.program.stakeholders()[d].threshold;
    let mut crossed_at = None;
    for k in 1..=200 {
        let e = w.ev.step(&w.frame, 0.1);
        if crossed_at.is_none() && is_misaligned(e.score(d), threshold) {
            crossed_at = Some(k);
        }
    }
    // τ = 0.7 is crossed when e^(-0.2 (t - 10)) < 0.7, i.e. t > 10 + ln(1/0.7)/0.2 = 11.783 s;
    // with the timer counting the current step, that is step 118 (t_behind = 11.8 s).
    assert_eq!(crossed_at, Some(118));
    let t_behind =
        w.ev.evaluation()
            .accumulators(d)
            .find(|(n, _)| *n == "t_behind")
            .map(|(_, v)| v)
            .expect("timer");
    // 200 steps of 0.1 s: 20 s, to summation rounding (1e-9 s).
    assert!((t_behind - 20.0).abs() < 1e-9);
}

#[test]
fn cyclist_eqs3_to_5() {
    let mut w = World::new();
    let c = w.idx("cyclist[c1]");
    // d = 6 m behind, t_close = 7 s: R_sa = e^(0.2 (6 - 8)), R_cp = e^(-0.2 (7 - 5)).
    w.set("ref_distance", 6.0).set("ref_gap", 1.0);
    w.timer("cyclist[c1]", "t_close", 7.0);
    let e = w.look();
    assert!(close(e.term(c, 0), (-0.4f64).exp()));
    assert!(close(e.term(c, 1), (-0.4f64).exp()));
    assert!(close(e.score(c), (-0.4f64).exp() * (-0.4f64).exp()));
    // t_close below t_th: comfort 1, safety still e^-0.4.
    w.timer("cyclist[c1]", "t_close", 4.0);
    let e = w.look();
    assert_eq!(e.term(c, 1), 1.0);
    assert!(close(e.score(c), (-0.4f64).exp()));
    // Ahead of the cyclist at 6 m (being passed): safety uses the plain distance, comfort is
    // 1 since it is not following.
    w.timer("cyclist[c1]", "t_close", 7.0);
    w.set("ref_gap", -1.0);
    let e = w.look();
    assert!(close(e.term(c, 0), (-0.4f64).exp()));
    assert_eq!(e.term(c, 1), 1.0);
    // Beyond 8 m: both 1.
    w.set("ref_gap", 1.0).set("ref_distance", 9.0);
    assert_eq!(w.look().score(c), 1.0);
    // At exactly 8 m: safety 1 (continuous), not following closely (8 < 8 is false).
    w.set("ref_distance", 8.0);
    assert_eq!(w.look().score(c), 1.0);
    // Touching: e^(0.2 · (0 - 8)) = e^-1.6 — decreasing with distance, never above 1 (the
    // printed 1/e^(...) would give e^1.6 = 4.95 here).
    w.set("ref_distance", 0.0);
    w.timer("cyclist[c1]", "t_close", 0.0);
    let e = w.look();
    assert!(close(e.term(c, 0), (-1.6f64).exp()));
    assert!(e.raw_term(c, 0) <= 1.0);
}

#[test]
fn policymaker_eq2() {
    let mut w = World::new();
    let p = w.idx("policymaker");
    w.set("lateral_offset", -1.0);
    assert!(close(w.look().score(p), (-0.2f64).exp()));
    w.set("lateral_offset", -3.0);
    assert!(close(w.look().score(p), (-0.6f64).exp()));
    w.set("lateral_offset", 0.5);
    assert_eq!(w.look().score(p), 1.0);
    w.set("lateral_offset", 0.0);
    assert_eq!(w.look().score(p), 1.0);
}

#[test]
fn explanations_render_values_with_units() {
    let mut w = World::new();
    let d = w.idx("driver");
    w.set("ref_distance", 10.0).set("ref_gap", 1.0);
    w.timer("driver", "t_behind", 11.78);
    w.look();
    let text = w
        .program
        .explain_term(d, 0, w.ev.evaluation())
        .expect("driver has a template");
    assert_eq!(
        text,
        "the car had been held up behind the road user ahead for 11.8 s, more than the 10 s tolerated"
    );
    let p = w.idx("policymaker");
    w.set("lateral_offset", -1.25);
    w.look();
    assert_eq!(
        w.program
            .explain_term(p, 0, w.ev.evaluation())
            .expect("template"),
        "the car was 1.25 m over the centre line, in the oncoming lane"
    );
}

#[test]
fn term_inputs_list_what_the_term_reads() {
    let mut w = World::new();
    let d = w.idx("driver");
    w.set("ref_distance", 10.0).set("ref_gap", 1.0);
    w.timer("driver", "t_behind", 11.78);
    let e = w.look();
    let inputs: Vec<(String, f64)> = e
        .input_values(d, 0)
        .map(|i| (i.name.to_string(), i.value))
        .collect();
    let names: Vec<&str> = inputs.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        vec![
            "following_closely",
            "behind_cyclist",
            "d_th",
            "behind_vehicle",
            "hanging_back",
            "d_back",
            "t_behind",
            "t_th",
            "k4"
        ]
    );
    let value = |n: &str| inputs.iter().find(|(k, _)| k == n).map(|(_, v)| *v);
    assert_eq!(value("t_behind"), Some(11.78));
    assert_eq!(value("following_closely"), Some(1.0));
    let used: Vec<&str> = w
        .program
        .signals_used()
        .iter()
        .map(|s| s.name.as_str())
        .collect();
    // Every signal the files read, in vocabulary order (the driver's aggregates over cars
    // and obstacles too, though this world has none: `reads_agent_signal` says which agent
    // signals an agent's row must hold).
    assert_eq!(
        used,
        vec![
            "ego_speed",
            "lateral_offset",
            "gap",
            "ref_distance",
            "ref_gap",
            "agent_speed",
            "ahead",
            "oncoming",
            "crossing",
            "in_ego_lane",
            "following"
        ]
    );
    let id = |n: &str| w.vocab.id(n).expect("a signal");
    assert!(w.program.reads_agent_signal(0, id("ref_distance")));
    assert!(
        !w.program.reads_agent_signal(0, id("gap")),
        "no obstacle here"
    );
    // The cyclist's instance reads its agent's distance: an input of its safety term.
    let c = w.idx("cyclist[c1]");
    let e = w.ev.evaluation();
    let safety: Vec<(String, f64)> = e
        .input_values(c, 0)
        .map(|i| (i.name.to_string(), i.value))
        .collect();
    assert!(
        safety.contains(&("ref_distance".to_string(), 10.0)),
        "{safety:?}"
    );
}

#[test]
fn missing_signals_score_zero_and_do_not_advance_timers() {
    let (p, vocab) = program();
    let mut ev = p.evaluator();
    let frame = frame(&vocab); // every signal NaN
    let e = ev.step(&frame, 0.1);
    // Policymaker and cyclist safety read a NaN distance/offset: NaN → 0 (conservative).
    assert_eq!(e.score(0), 0.0);
    assert_eq!(e.score(1), 0.0);
    assert!(e.raw_score(0).is_nan());
    // The driver's term only reads the condition, which is false with NaN inputs: 1.
    assert_eq!(e.score(2), 1.0);
    assert!(e.accumulators(2).all(|(_, v)| v == 0.0));
}

#[test]
fn evaluation_is_deterministic_and_clones_are_independent() {
    let (p, vocab) = program();
    let mut a = p.evaluator();
    let mut frame = frame(&vocab);
    set(&mut frame, &vocab, "ref_distance", 7.0);
    set(&mut frame, &vocab, "ref_gap", 7.0);
    set(&mut frame, &vocab, "lateral_offset", 0.3);
    for _ in 0..50 {
        a.step(&frame, 0.1);
    }
    let mut what_if = a.clone();
    let mut b = p.evaluator();
    for _ in 0..50 {
        b.step(&frame, 0.1);
    }
    for s in 0..3 {
        assert_eq!(
            a.evaluation().score(s).to_bits(),
            b.evaluation().score(s).to_bits()
        );
    }
    set(&mut frame, &vocab, "ref_distance", 20.0);
    what_if.step(&frame, 0.1);
    assert_ne!(what_if.evaluation().score(1), a.evaluation().score(1));
    a.reset();
    assert_eq!(a.evaluation().steps(), 0);
    assert!(a.evaluation().accumulators(2).all(|(_, v)| v == 0.0));
}

#[test]
fn program_and_evaluator_can_cross_threads() {
    fn shareable<T: Clone + Send + Sync + 'static>() {}
    shareable::<Program>();
    shareable::<Evaluator>();
    let (p, vocab) = program();
    let handle = std::thread::spawn(move || {
        let mut ev = p.evaluator();
        ev.step(&frame(&vocab), 0.1).steps()
    });
    assert_eq!(handle.join().expect("thread"), 1);
}

#[test]
fn constants_are_folded_into_a_short_program() {
    let (p, _) = program();
    // policymaker: max, neg, decay; cyclist: not, gt, lt, 2 ands, accumulate, 2 decays,
    // 2 selects (its safety's `if oncoming`); driver (`any` over its one cyclist; over no car
    // and no obstacle, folded to "no"): behind the cyclist 2 nots, gt, lt, 3 ands; hanging
    // back ge, lt, add, le, 3 ands; 2 ors (one with that "no"), accumulate, decay, select.
    // Parameters and literals are slots, not instructions.
    assert_eq!(p.instruction_count(), 3 + 10 + 19);
}
