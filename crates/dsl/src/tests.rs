//! Whole-pipeline tests of the language's functions, units and score lines: source text in,
//! values or diagnostics out, against reference answers.

use reasonable_base::text::{Diagnostic, Source};

use crate::{Compilation, Evaluator, Program, SignalFrame, Vocabulary, compile};

fn compiled(text: &str) -> Compilation {
    let src = Source::new("t.reasons", text);
    compile(std::slice::from_ref(&src), &Vocabulary::standard())
}

/// One stakeholder `s`, bound to cyclists (so that it reads a cyclist's signals), with these
/// declarations and `score = product(TERMS)`.
fn block(decls: &str, terms: &str) -> String {
    format!("stakeholder s \"S\" for each cyclist {{\n{decls}\nscore = product({terms})\n}}\n")
}

/// The same, not bound to agents.
fn unbound_block(decls: &str, terms: &str) -> String {
    format!("stakeholder s \"S\" {{\n{decls}\nscore = product({terms})\n}}\n")
}

/// The program for one cyclist, `c1` (a bound stakeholder is its one instance).
fn program(text: &str) -> Program {
    let c = compiled(text);
    let src = Source::new("t.reasons", text);
    let rendered = c.render(std::slice::from_ref(&src));
    c.program
        .unwrap_or_else(|| panic!("compiles:\n{rendered}"))
        .with_agents(&agent_refs(&[("c1", "cyclist")]))
}

fn errors(text: &str) -> Vec<Diagnostic> {
    compiled(text)
        .diagnostics
        .into_iter()
        .filter(Diagnostic::is_error)
        .collect()
}

fn codes(text: &str) -> Vec<String> {
    compiled(text)
        .diagnostics
        .into_iter()
        .map(|d| d.code)
        .collect()
}

/// A frame with one agent (`c1`): agent signals are its, the others the ego's.
fn frame(signals: &[(&str, f64)]) -> SignalFrame {
    let vocab = Vocabulary::standard();
    let mut f = SignalFrame::with_agents(&vocab, 1);
    for &(name, v) in signals {
        let id = vocab.id(name).expect("signal");
        match vocab.spec(id).map(|s| s.scope) {
            Some(crate::SignalScope::Agent) => f.set_agent(0, id, v),
            _ => f.set(id, v),
        }
    }
    f
}

/// The raw value of term `r` of a one-term stakeholder after one step of 0.1 s.
fn value_of(decls: &str, signals: &[(&str, f64)]) -> f64 {
    let p = program(&block(decls, "r"));
    let mut ev = p.evaluator();
    ev.step(&frame(signals), 0.1).raw_term(0, 0)
}

fn steps(ev: &mut Evaluator, frames: &[SignalFrame], dt_s: f64) -> Vec<f64> {
    frames
        .iter()
        .map(|f| ev.step(f, dt_s).raw_term(0, 0))
        .collect()
}

// ---- functions ------------------------------------------------------------------------------

#[test]
fn sqrt_halves_the_unit() {
    // sqrt(4 m²) = 2 m exactly (sqrt is correctly rounded).
    assert_eq!(
        value_of("param a = sqrt(4 m^2)\nreason r \"r\" = a / (1 m)", &[]),
        2.0
    );
    // sqrt(v · v) is a speed: |v|.
    let v = value_of(
        "reason r \"r\" = sqrt(ego_speed * ego_speed) / (1 m/s)",
        &[("ego_speed", -3.0)],
    );
    assert_eq!(v, 3.0);
    // Of a negative number: NaN, so the term is unknown (published as 0).
    assert!(value_of("reason r \"r\" = sqrt(-1)", &[]).is_nan());
}

#[test]
fn sqrt_of_an_odd_unit_is_an_error_with_a_hint() {
    let e = errors(&block("reason r \"r\" = sqrt(clearance) / (1 m)", "r"));
    assert_eq!(e.len(), 1, "{e:?}");
    assert_eq!(e[0].code, "E0307");
    assert!(
        e[0].hint
            .as_deref()
            .unwrap_or("")
            .contains("sqrt(x / (1 m))")
    );
}

#[test]
fn ln_pow_tan_sigmoid_reference_values() {
    // Tolerances: one or two ulps of the libm results.
    let ln = value_of(
        "reason r \"r\" = ln(agent_speed / (1 m/s))",
        &[("agent_speed", 2.0)],
    );
    assert!((ln - std::f64::consts::LN_2).abs() < 1e-15, "{ln}");
    assert_eq!(value_of("reason r \"r\" = ln(1)", &[]), 0.0);
    let p = value_of("reason r \"r\" = pow(2, 0.5) / 2", &[]);
    assert!((p - std::f64::consts::SQRT_2 / 2.0).abs() < 1e-15, "{p}");
    // pow of a quantity with a whole exponent: (3 m)² / (9 m²) = 1.
    assert_eq!(value_of("reason r \"r\" = pow(3 m, 2) / (9 m^2)", &[]), 1.0);
    let inv = value_of(
        "reason r \"r\" = pow(ego_speed, -1) * (1 m/s)",
        &[("ego_speed", 4.0)],
    );
    assert_eq!(inv, 0.25);
    let t = value_of("reason r \"r\" = tan(45 deg)", &[]);
    assert!((t - 1.0).abs() < 1e-15, "{t}");
    let t = value_of("reason r \"r\" = tan(ego_steer)", &[("ego_steer", 0.5)]);
    assert!((t - 0.5f64.tan()).abs() < 1e-15, "{t}");
    // sigmoid(0) is exactly one half; far out it saturates without NaN.
    assert_eq!(value_of("reason r \"r\" = sigmoid(0)", &[]), 0.5);
    assert_eq!(
        value_of(
            "reason r \"r\" = sigmoid(ego_accel / (1 m/s^2))",
            &[("ego_accel", 0.0)]
        ),
        0.5
    );
    let s = value_of(
        "reason r \"r\" = sigmoid(-1000 * ego_accel / (1 m/s^2))",
        &[("ego_accel", 1.0)],
    );
    assert_eq!(s, 0.0);
    let s = value_of("reason r \"r\" = sigmoid(2)", &[]);
    assert!((s - 1.0 / (1.0 + (-2.0f64).exp())).abs() < 1e-16, "{s}");
}

#[test]
fn pow_keeps_a_missing_value_missing() {
    // f64::powf(NaN, 0) is 1; a missing signal must not look fine.
    assert!(value_of("reason r \"r\" = pow(ego_accel / (1 m/s^2), 0)", &[]).is_nan());
}

#[test]
fn function_units_are_checked() {
    let cases = [
        ("reason r \"r\" = ln(clearance)", "E0302"),
        ("reason r \"r\" = sigmoid(ego_speed)", "E0302"),
        ("reason r \"r\" = tan(clearance)", "E0302"),
        ("reason r \"r\" = pow(clearance, 0.5) / (1 m)", "E0308"),
        ("reason r \"r\" = pow(2, ego_speed / (1 m/s))", "E0308"),
        ("reason r \"r\" = pow(2, 2 m)", "E0308"),
        ("reason r \"r\" = pow(2)", "E0203"),
    ];
    for (decl, code) in cases {
        let e = errors(&block(decl, "r"));
        assert_eq!(
            e.iter().map(|d| d.code.as_str()).collect::<Vec<_>>(),
            vec![code],
            "{decl}"
        );
    }
    // The unit of the result: pow(d, 2) is an area, so comparing with metres fails.
    let e = errors(&block(
        "reason r \"r\" = if pow(clearance, 2) < 4 m then 1 else 0",
        "r",
    ));
    assert_eq!(e[0].code, "E0301");
    assert!(
        codes(&block(
            "reason r \"r\" = if pow(clearance, 2) < 4 m^2 then 1 else 0",
            "r"
        ))
        .is_empty()
    );
}

#[test]
fn ranges_of_the_new_functions() {
    // sigmoid stays in (0, 1): no range warning.
    assert!(
        codes(&block(
            "reason r \"r\" = sigmoid(ego_accel / (1 m/s^2))",
            "r"
        ))
        .is_empty()
    );
    // ln of [0, ∞) reaches -∞ at 0.
    let c = compiled(&block("reason r \"r\" = ln(clearance / (1 m))", "r"));
    assert_eq!(c.diagnostics.len(), 1);
    assert_eq!(c.diagnostics[0].code, "W0001");
    assert!(
        c.diagnostics[0].label.contains("[-∞, ∞]"),
        "{:?}",
        c.diagnostics[0]
    );
    // tan over a steering range within (-π/2, π/2) is bounded: tan(1) / tan(1) is 1.
    assert!(
        codes(&block(
            "reason r \"r\" = tan(ego_steer) / tan(1 rad) / 2 + 0.5",
            "r"
        ))
        .is_empty()
    );
    // pow: an even power of [-1, 1] rad is in [0, 1].
    assert!(
        codes(&block(
            "reason r \"r\" = pow(ego_steer, 2) / (1 rad^2)",
            "r"
        ))
        .is_empty()
    );
}

// ---- stateful helpers -----------------------------------------------------------------------

fn speeds(values: &[f64]) -> Vec<SignalFrame> {
    values.iter().map(|&v| frame(&[("ego_speed", v)])).collect()
}

#[test]
fn previous_is_the_last_steps_value_and_itself_at_first() {
    let p = program(&block(
        "reason r \"r\" = previous(ego_speed) / (1 m/s)",
        "r",
    ));
    let mut ev = p.evaluator();
    assert_eq!(
        steps(&mut ev, &speeds(&[3.0, 5.0, 4.0]), 0.1),
        vec![3.0, 3.0, 5.0]
    );
    // A step with dt = 0 is still a step.
    assert_eq!(steps(&mut ev, &speeds(&[7.0]), 0.0), vec![4.0]);
    // reset() forgets: the first step again gives the value itself.
    ev.reset();
    assert_eq!(steps(&mut ev, &speeds(&[9.0]), 0.1), vec![9.0]);
    // Of a missing value: NaN at the next step, then the history goes on.
    let mut ev = p.evaluator();
    let got = steps(&mut ev, &speeds(&[1.0, f64::NAN, 2.0, 3.0]), 0.1);
    assert_eq!(got[..2], [1.0, 1.0]);
    assert!(got[2].is_nan());
    assert_eq!(got[3], 2.0);
}

#[test]
fn previous_of_a_condition() {
    let p = program(&block(
        "reason r \"r\" = if previous(following) and not following then 0 else 1",
        "r",
    ));
    let mut ev = p.evaluator();
    let frames: Vec<SignalFrame> = [1.0, 1.0, 0.0, 0.0]
        .iter()
        .map(|&b| frame(&[("following", b)]))
        .collect();
    assert_eq!(steps(&mut ev, &frames, 0.1), vec![1.0, 1.0, 0.0, 1.0]);
}

#[test]
fn rate_of_a_ramp_is_its_slope() {
    // ego_speed ramps 2 m/s per 0.1 s step: the rate is 20 m/s², and the jerk of an
    // acceleration ramping 0.2 m/s² per step is 2 m/s³. Tolerance: rounding of the
    // differences, 1e-9.
    let p = program(&block(
        "let jerk = rate(ego_accel)\nreason r \"r\" = rate(ego_speed) / (1 m/s^2) + 0 * jerk / (1 m/s^3)",
        "r",
    ));
    let mut ev = p.evaluator();
    let ramp: Vec<SignalFrame> = (0..5)
        .map(|i| frame(&[("ego_speed", 2.0 * i as f64), ("ego_accel", 0.2 * i as f64)]))
        .collect();
    let got = steps(&mut ev, &ramp, 0.1);
    assert_eq!(got[0], 0.0, "0 at the first step");
    for v in &got[1..] {
        assert!((v - 20.0).abs() < 1e-9, "{got:?}");
    }
    // The jerk, through the let.
    let jerk = ev
        .evaluation()
        .input_values(0, 0)
        .find(|i| i.name == "jerk")
        .map(|i| i.value)
        .expect("jerk is an input");
    assert!((jerk - 2.0).abs() < 1e-9, "{jerk}");
    // Rate of a ramp 2 m/s per step is 2 m/s per ... second when dt = 1 s.
    let p = program(&block("reason r \"r\" = rate(ego_speed) / (1 m/s^2)", "r"));
    let mut ev = p.evaluator();
    assert_eq!(
        steps(&mut ev, &speeds(&[0.0, 2.0, 4.0]), 1.0),
        vec![0.0, 2.0, 2.0]
    );
}

#[test]
fn rate_holds_while_time_stands_still_and_recovers_from_nan() {
    let p = program(&block("reason r \"r\" = rate(ego_speed) / (1 m/s^2)", "r"));
    let mut ev = p.evaluator();
    assert_eq!(steps(&mut ev, &speeds(&[0.0, 1.0]), 0.5), vec![0.0, 2.0]);
    // dt = 0 (or invalid): the rate and its reference stay; the change counts at the next step.
    assert_eq!(steps(&mut ev, &speeds(&[5.0]), 0.0), vec![2.0]);
    assert_eq!(steps(&mut ev, &speeds(&[5.0]), f64::NAN), vec![2.0]);
    assert_eq!(steps(&mut ev, &speeds(&[2.0]), 0.5), vec![2.0]);
    // A missing value: NaN at that step and the next, then a rate again.
    let got = steps(&mut ev, &speeds(&[f64::NAN, 3.0, 4.0]), 0.5);
    assert!(got[0].is_nan() && got[1].is_nan(), "{got:?}");
    assert_eq!(got[2], 2.0);
    // Its unit is x's per second: a speed's rate compares with an acceleration.
    assert!(
        codes(&block(
            "reason r \"r\" = if rate(ego_speed) > 3 m/s^2 then 0 else 1",
            "r"
        ))
        .is_empty()
    );
    assert_eq!(
        errors(&block(
            "reason r \"r\" = if rate(ego_speed) > 3 m/s then 0 else 1",
            "r"
        ))[0]
            .code,
        "E0301"
    );
}

#[test]
fn highest_and_lowest_run_since_the_start_and_skip_missing_values() {
    let p = program(&block(
        "reason hi \"hi\" = highest(ego_speed) / (1 m/s)\nreason lo \"lo\" = lowest(ego_speed) / (1 m/s)",
        "hi, lo",
    ));
    let mut ev = p.evaluator();
    let mut got = Vec::new();
    for f in speeds(&[f64::NAN, 3.0, 5.0, f64::NAN, 1.0, 4.0]) {
        let e = ev.step(&f, 0.1);
        got.push((e.raw_term(0, 0), e.raw_term(0, 1)));
    }
    assert!(
        got[0].0.is_nan() && got[0].1.is_nan(),
        "NaN until a value is provided"
    );
    assert_eq!(
        got[1..],
        [(3.0, 3.0), (5.0, 3.0), (5.0, 3.0), (5.0, 1.0), (5.0, 1.0)]
    );
    // A clone carries the state on independently.
    let mut what_if = ev.clone();
    assert_eq!(what_if.step(&speeds(&[9.0])[0], 0.1).raw_term(0, 0), 9.0);
    assert_eq!(ev.step(&speeds(&[2.0])[0], 0.1).raw_term(0, 0), 5.0);
}

#[test]
fn stateful_helpers_are_not_constants_and_keep_ranges_sound() {
    let e = errors(&block("param p = previous(2)\nreason r \"r\" = p / 2", "r"));
    assert_eq!(e[0].code, "E0206", "{e:?}");
    // Inside a branch, previous(x) is not narrowed by the branch's condition: x was
    // anything in its range at the last step. lateral_offset is in [-10, 10] m.
    let c = compiled(&block(
        "reason r \"r\" = if lateral_offset > 0 m then previous(lateral_offset) / (10 m) else 1",
        "r",
    ));
    assert_eq!(
        c.diagnostics
            .iter()
            .map(|d| d.code.as_str())
            .collect::<Vec<_>>(),
        vec!["W0001"]
    );
    // The rate of a constant is 0; of a signal, unbounded.
    assert!(codes(&block("reason r \"r\" = 1 + rate(2) * 1 s", "r")).is_empty());
    assert_eq!(
        codes(&block(
            "reason r \"r\" = exp(-rate(clearance) * 1 s/m)",
            "r"
        )),
        vec!["W0001"]
    );
}

// ---- nested combination rules ---------------------------------------------------------------

fn scored(decls: &str, score: &str) -> (Program, Evaluator) {
    let p = program(&format!(
        "stakeholder s \"S\" for each cyclist {{\n{decls}\nscore = {score}\n}}\n"
    ));
    let mut ev = p.evaluator();
    ev.step(&frame(&[]), 0.1);
    (p, ev)
}

#[test]
fn a_rule_of_rules() {
    let (p, ev) = scored(
        "reason safety \"safety\" = 0.5\nreason comfort \"comfort\" = 0.8\nreason lane \"lane\" = 0.9",
        "min(product(safety, comfort), lane)",
    );
    let e = ev.evaluation();
    // min(0.5 · 0.8, 0.9) = 0.4; tolerance: one rounding of the product.
    assert!((e.score(0) - 0.4).abs() < 1e-15, "{}", e.score(0));
    assert_eq!(e.group(0, 0), e.score(0));
    assert!((e.group(0, 1) - 0.4).abs() < 1e-15);
    assert_eq!(e.term(0, 2), 0.9);
    let info = &p.stakeholders()[0];
    assert_eq!(info.rule, crate::CombinationRule::Min);
    assert!(info.combination.is_nested());
    assert_eq!(info.combination.group_count(), 2);
    assert_eq!(info.combination.terms(), vec![0, 1, 2]);
    match &info.combination.parts[0].of {
        crate::Combined::Group(g) => {
            assert_eq!((g.rule, g.group), (crate::CombinationRule::Product, 1));
        }
        other => panic!("{other:?}"),
    }
    assert!(info.terms.iter().all(|t| t.weight == 1.0));
}

#[test]
fn weights_normalise_within_each_rule() {
    let (p, ev) = scored(
        "reason a \"a\" = 0.9\nreason b \"b\" = 0.3\nreason c \"c\" = 0.6",
        "mean(a: 2, min(b, c): 1)",
    );
    // (2 · 0.9 + 1 · min(0.3, 0.6)) / 3 = 0.7; tolerance: roundings of the weights.
    assert!((ev.evaluation().score(0) - 0.7).abs() < 1e-15);
    let w: Vec<f64> = p.stakeholders()[0].terms.iter().map(|t| t.weight).collect();
    for (got, want) in w.iter().zip([2.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0]) {
        assert!((got - want).abs() < 1e-15, "{w:?}");
    }
    // geomean inside product: 0.64^(1/2) · 0.25^(1/2) · 1 = 0.8 · 0.5.
    let (_, ev) = scored(
        "reason a \"a\" = 0.64\nreason b \"b\" = 0.25\nreason c \"c\" = 1",
        "product(geomean(a: 1, b: 1), c)",
    );
    assert!((ev.evaluation().score(0) - 0.4).abs() < 1e-15);
}

#[test]
fn nested_rules_clamp_as_the_flat_ones_do() {
    // A raw term of 1.5 counts as 1 in the published score; raw values keep it.
    let (_, ev) = scored(
        "reason a \"a\" = 1.5\nreason b \"b\" = 0.5\nreason c \"c\" = 0.8",
        "min(product(a, b), c)",
    );
    let e = ev.evaluation();
    assert_eq!(e.score(0), 0.5);
    assert_eq!(e.group(0, 1), 0.5);
    assert_eq!(e.raw_group(0, 1), 0.75);
    assert_eq!(e.raw_score(0), 0.75);
    assert_eq!(e.raw_term(0, 0), 1.5);
    assert_eq!(e.term(0, 0), 1.0);
    // Out of range: 0 and NaN, as for scores.
    assert_eq!(e.group(0, 9), 0.0);
    assert!(e.raw_group(0, 9).is_nan());
    // Before the first step every group reads 0.
    let p = program(
        "stakeholder s \"S\" {\nreason a \"a\" = 1\nreason b \"b\" = 1\nscore = min(product(a), b)\n}\n",
    );
    assert_eq!(p.evaluator().evaluation().group(0, 1), 0.0);
}

#[test]
fn the_score_line_uses_every_term_once_across_the_nesting() {
    let decls = "reason a \"a\" = 1\nreason b \"b\" = 1\nreason c \"c\" = 1\n";
    let score = |line: &str| {
        errors(&format!(
            "stakeholder s \"S\" for each cyclist {{\n{decls}score = {line}\n}}\n"
        ))
        .into_iter()
        .map(|d| d.code)
        .collect::<Vec<_>>()
    };
    assert!(score("min(product(a, b), c)").is_empty());
    assert!(score("mean(a: 2, min(b, c): 1)").is_empty());
    assert!(score("min(product(a, mean(b: 1, c: 3)))").is_empty());
    assert_eq!(score("min(product(a, b), a, c)"), vec!["E0108"]);
    assert_eq!(score("min(product(a, b))"), vec!["E0107"]);
    assert_eq!(score("mean(a: 1, product(b: 2, c): 1)"), vec!["E0110"]);
    assert_eq!(score("min(a, b, c): 1"), vec!["E0004"]);
    assert_eq!(score("min(a, prod(b, c))"), vec!["E0109"]);
    assert_eq!(score("min(a, mean(b: 0, c))"), vec!["E0110"]);
}

// ---- diagnostics for new users --------------------------------------------------------------

#[test]
fn a_named_argument_written_with_equals_gets_the_colon() {
    let e = errors(&block(
        "param k = 0.2 /m\nreason r \"r\" = decay(clearance, below=8 m, rate: k)",
        "r",
    ));
    assert_eq!(e[0].code, "E0004");
    assert_eq!(
        e[0].hint.as_deref(),
        Some("named arguments take a colon: write `below: 8 m`")
    );
    let e = errors("stakeholder s \"S\" {\nreason a \"a\" = 1\nscore = mean(a=2)\n}\n");
    assert_eq!(
        e[0].hint.as_deref(),
        Some("a weight is written with a colon: write `a: 2`")
    );
}

#[test]
fn a_divisor_that_can_be_zero_is_a_warning_unless_guarded() {
    let c = compiled(&block("reason r \"r\" = clamp(1 m / clearance, 0, 1)", "r"));
    assert_eq!(
        c.diagnostics
            .iter()
            .map(|d| d.code.as_str())
            .collect::<Vec<_>>(),
        vec!["W0003"]
    );
    assert_eq!(c.diagnostics[0].message, "the divisor `clearance` can be 0");
    // A strict guard keeps it off 0; `>=` does not.
    assert!(
        codes(&block(
            "reason r \"r\" = if clearance > 0 m then clamp(1 m / clearance, 0, 1) else 0",
            "r"
        ))
        .is_empty()
    );
    assert_eq!(
        codes(&block(
            "reason r \"r\" = if clearance >= 0 m then clamp(1 m / clearance, 0, 1) else 0",
            "r"
        )),
        vec!["W0003"]
    );
    // In a timer's condition too, and a literal 0.
    assert_eq!(
        codes(&block(
            "timer t_fast while ego_speed / agent_speed > 2\nreason r \"r\" = decay(t_fast, above: 1 s, rate: 1 /s)",
            "r"
        )),
        vec!["W0003"]
    );
    let c = compiled(&block(
        "reason r \"r\" = clamp(ego_speed / 0, 0 m/s, 1 m/s) / (1 m/s)",
        "r",
    ));
    assert_eq!(c.diagnostics[0].message, "division by zero");
}

#[test]
fn another_stakeholders_name_says_whose_it_is() {
    let vocab = Vocabulary::standard();
    let sources = [
        Source::new(
            "cyclist.reasons",
            block("timer t_close while clearance < 8 m\nreason comfort \"c\" = decay(t_close, above: 5 s, rate: 0.2 /s)", "comfort")
                .replace("stakeholder s \"S\"", "stakeholder cyclist \"the cyclist\""),
        ),
        Source::new(
            "driver.reasons",
            block("reason r \"r\" = if t_close > 10 s then 0.5 else 1", "r")
                .replace("stakeholder s \"S\"", "stakeholder driver \"the driver\""),
        ),
    ];
    let c = compile(&sources, &vocab);
    let e: Vec<&Diagnostic> = c.diagnostics.iter().filter(|d| d.is_error()).collect();
    assert_eq!(e.len(), 1, "{}", c.render(&sources));
    assert_eq!(e[0].code, "E0209");
    assert_eq!(e[0].file, "driver.reasons");
    assert_eq!(
        e[0].message,
        "`t_close` is a timer of stakeholder `cyclist`"
    );
    assert!(
        e[0].hint
            .as_deref()
            .unwrap_or("")
            .starts_with("a stakeholder reads only its own names and the signals")
    );
}

#[test]
fn common_words_for_signals_suggest_the_signal() {
    for (word, signal) in [
        ("ego_velocity", "ego_speed"),
        ("speed", "ego_speed"),
        ("velocity", "ego_speed"),
        ("distance", "clearance"),
        ("heading", "ego_heading"),
        ("acceleration", "ego_accel"),
    ] {
        let e = errors(&block(
            &format!("reason r \"r\" = if abs({word}) > 0 then 0 else 1"),
            "r",
        ));
        assert_eq!(e[0].code, "E0201", "{word}");
        assert_eq!(
            e[0].hint.as_deref(),
            Some(format!("did you mean `{signal}`?").as_str()),
            "{word}"
        );
    }
}

// ---- agents: bound stakeholders and aggregates -------------------------------------------------

fn agent_refs(agents: &[(&str, &str)]) -> Vec<crate::AgentRef> {
    agents
        .iter()
        .map(|(id, kind)| crate::AgentRef {
            id: (*id).into(),
            kind: (*kind).into(),
        })
        .collect()
}

/// A frame with each agent's signals, in the order of `agents`.
fn agent_frame(per_agent: &[&[(&str, f64)]]) -> SignalFrame {
    let vocab = Vocabulary::standard();
    let mut f = SignalFrame::with_agents(&vocab, per_agent.len());
    for (i, signals) in per_agent.iter().enumerate() {
        for &(name, v) in *signals {
            f.set_agent(i, vocab.id(name).expect("a signal"), v);
        }
    }
    f
}

const ROAD: &[(&str, &str)] = &[("c1", "cyclist"), ("p1", "pedestrian"), ("c2", "cyclist")];

#[test]
fn a_bound_stakeholder_is_one_instance_per_agent_of_its_kind_with_its_own_timer() {
    let text = "stakeholder rider \"the rider\" for each cyclist {\n\
        timer t_near while clearance < 2 m\n\
        reason r \"room\" = decay(t_near, above: 0.25 s, rate: 1 /s)\n\
            explain \"{agent_kind} {agent} had the car near for {t_near}\"\n\
        score = product(r)\n}\n";
    let declared = program(text);
    for (agents, names) in [
        (&ROAD[..0], vec![]),
        (&ROAD[..1], vec!["rider[c1]"]),
        (ROAD, vec!["rider[c1]", "rider[c2]"]),
    ] {
        let p = declared.with_agents(&agent_refs(agents));
        let got: Vec<_> = p.stakeholders().iter().map(|s| s.name.clone()).collect();
        assert_eq!(got, names, "{agents:?}");
    }
    let p = declared.with_agents(&agent_refs(ROAD));
    assert_eq!(p.stakeholders()[1].title, "the rider c2");
    let mut ev = p.evaluator();
    // c1 near for 5 steps of 0.1 s, c2 and the pedestrian far: only c1's timer runs.
    let near = agent_frame(&[
        &[("clearance", 1.0)],
        &[("clearance", 1.0)],
        &[("clearance", 9.0)],
    ]);
    for _ in 0..5 {
        ev.step(&near, 0.1);
    }
    let e = ev.step(&near, 0.1);
    // t_near = 0.6 s: e^(-1 /s · 0.35 s) for c1, 1 for c2.
    assert!((e.raw_term(0, 0) - (-0.35f64).exp()).abs() < 1e-12);
    assert_eq!(e.raw_term(1, 0), 1.0);
    let why = p.explain_term(0, 0, e).expect("an explanation");
    assert_eq!(why, "cyclist c1 had the car near for 0.6 s");
}

#[test]
fn aggregates_over_no_one_and_two_agents_have_the_documented_values() {
    let decls = "let n = count(cyclists: clearance < 2 m)\n\
        let least = min(cyclists: clearance)\n\
        let most = max(cyclists: clearance)\n\
        let some = any(cyclists: clearance < 2 m)\n\
        let every = all(cyclists: clearance < 2 m)\n";
    // Each value read through a term of its own: numbers as they are, yes/no as 1/0.
    let probes = [
        ("n", "n"),
        ("least", "least / (1 m)"),
        ("most", "most / (1 m)"),
        ("some", "if some then 1 else 0"),
        ("every", "if every then 1 else 0"),
    ];
    let check = |agents: &[(&str, &str)], frame: SignalFrame, expected: [f64; 5]| {
        for ((name, term), want) in probes.iter().zip(expected) {
            let text = unbound_block(&format!("{decls}reason v \"v\" = {term}\n"), "v");
            let p = program(&text).with_agents(&agent_refs(agents));
            let got = p.evaluator().step(&frame, 0.1).raw_term(0, 0);
            assert!(
                got == want || (got - want).abs() < 1e-12,
                "{name} over {agents:?}: {got}, expected {want}"
            );
        }
    };
    let inf = f64::INFINITY;
    // No agent: count 0, min +inf, max -inf, any no, all yes.
    check(&[], agent_frame(&[]), [0.0, inf, -inf, 0.0, 1.0]);
    // The pedestrian alone is not a cyclist.
    check(
        &ROAD[1..2],
        agent_frame(&[&[("clearance", 1.0)]]),
        [0.0, inf, -inf, 0.0, 1.0],
    );
    // One cyclist, near.
    check(
        &ROAD[..1],
        agent_frame(&[&[("clearance", 1.5)]]),
        [1.0, 1.5, 1.5, 1.0, 1.0],
    );
    // Two cyclists (and the pedestrian between them, skipped): one near, one far.
    check(
        ROAD,
        agent_frame(&[
            &[("clearance", 1.5)],
            &[("clearance", 0.1)],
            &[("clearance", 7.0)],
        ]),
        [1.0, 1.5, 7.0, 1.0, 0.0],
    );
}
