//! One evaluation step of the paper's three stakeholders (policymaker, cyclist, driver) for
//! the paper's one cyclist, and for ten cyclists (ten bound cyclist instances, the driver's
//! aggregates over ten): copy the signals in, run the compiled instructions, combine the
//! terms into scores. Target: ten bound instances in at most 2 µs a step.
//!
//! Run: `cargo bench --bench reasons_eval -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use reasonable_base::text::Source;
use reasonable_dsl::{AgentRef, Evaluator, SignalFrame, Vocabulary, compile};

fn sources() -> Vec<Source> {
    vec![
        Source::new(
            "policymaker.reasons",
            include_str!("../stakeholders/policymaker.reasons"),
        ),
        Source::new(
            "cyclist.reasons",
            include_str!("../stakeholders/cyclist.reasons"),
        ),
        Source::new(
            "driver.reasons",
            include_str!("../stakeholders/driver.reasons"),
        ),
    ]
}

/// The paper's stakeholders built for `n` cyclists (`cyclist[c1]` .. `cyclist[cn]`, and the
/// driver's aggregate over all of them), with two frames alternated so that both branches of
/// every term are taken: following closely at 6 m (timers run, exponentials computed) and
/// passing, ahead, in the oncoming lane.
fn world(vocab: &Vocabulary, sources: &[Source], n: usize) -> (Evaluator, [SignalFrame; 2]) {
    let agents: Vec<AgentRef> = (1..=n)
        .map(|i| AgentRef {
            id: format!("c{i}"),
            kind: "cyclist".into(),
        })
        .collect();
    let program = compile(sources, vocab)
        .program
        .expect("paper stakeholders compile")
        .with_agents(&agents);
    let id = |name| vocab.id(name).expect("a signal");
    let frame = |d: f64, gap: f64, offset: f64| {
        let mut f = SignalFrame::with_agents(vocab, n);
        f.set(id("lateral_offset"), offset);
        f.set(id("ego_speed"), 1.5);
        for a in 0..n {
            let spread = a as f64;
            f.set_agent(a, id("ref_distance"), d + spread);
            f.set_agent(a, id("ref_gap"), gap + spread);
            f.set_agent(a, id("agent_speed"), 1.39);
            for (name, v) in [("oncoming", 0.0), ("crossing", 0.0), ("following", 1.0)] {
                f.set_agent(a, id(name), v);
            }
        }
        f
    };
    (
        program.evaluator(),
        [frame(6.0, 6.0, 1.0), frame(3.0, -3.0, -0.8)],
    )
}

fn bench(c: &mut Criterion) {
    let vocab = Vocabulary::standard();
    let sources = sources();
    for (name, n) in [("paper_step", 1), ("ten_cyclists_step", 10)] {
        let (mut ev, frames) = world(&vocab, &sources, n);
        let mut k = 0u64;
        c.bench_function(&format!("reasons_eval/{name}"), |b| {
            b.iter(|| {
                k += 1;
                let frame = &frames[usize::from(k.is_multiple_of(2))];
                let e = ev.step(black_box(frame), black_box(0.1));
                black_box(e.score(0) + e.score(1))
            })
        });
    }
    c.bench_function("reasons_eval/compile_paper", |b| {
        b.iter(|| compile(black_box(&sources), &vocab).program.is_some())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
