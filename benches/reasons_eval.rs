//! One evaluation step of the paper's three stakeholders (policymaker, cyclist, driver):
//! copy 3 signals in, run the compiled instructions, combine 4 terms into 3 scores.
//!
//! Run: `cargo bench --bench reasons_eval -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use reasonable_base::text::Source;
use reasonable_dsl::{SignalFrame, Vocabulary, compile};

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

fn bench(c: &mut Criterion) {
    let vocab = Vocabulary::standard();
    let sources = sources();
    let program = compile(&sources, &vocab)
        .program
        .expect("paper stakeholders compile");
    // Two frames alternated so that both branches of every term are taken: following closely
    // at 6 m (timers run, exponentials computed) and passing, ahead, in the oncoming lane.
    let mut following = SignalFrame::new(&vocab);
    let mut passing = SignalFrame::new(&vocab);
    for (f, d, behind, offset) in [
        (&mut following, 6.0, 1.0, 1.0),
        (&mut passing, 3.0, 0.0, -0.8),
    ] {
        f.set_by_name(&vocab, "vru_distance", d).expect("signal");
        f.set_by_name(&vocab, "behind_vru", behind).expect("signal");
        f.set_by_name(&vocab, "lateral_offset", offset)
            .expect("signal");
    }
    let mut ev = program.evaluator();
    let mut k = 0u64;
    c.bench_function("reasons_eval/paper_step", |b| {
        b.iter(|| {
            k += 1;
            let frame = if k.is_multiple_of(2) {
                &following
            } else {
                &passing
            };
            let e = ev.step(black_box(frame), black_box(0.1));
            black_box(e.score(0) + e.score(1) + e.score(2))
        })
    });
    c.bench_function("reasons_eval/compile_paper", |b| {
        b.iter(|| compile(black_box(&sources), &vocab).program.is_some())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
