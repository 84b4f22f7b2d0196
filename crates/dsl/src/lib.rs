//! The stakeholder-reasons language: `.reasons` files declare stakeholders, their reason
//! terms and how the terms combine into a score in [0, 1] (docs/dsl.md is the reference).
//!
//! One-way pipeline, parse once and evaluate many times:
//!
//! ```text
//! Source --source::prescan--> chunks --parser (pest)--> ast --check--> ir
//!        --interval (warnings)--> compile --> Program --evaluator()--> Evaluator::step
//! ```
//!
//! `dsl` knows nothing of the simulator, planner or HTTP: it reads [`SignalFrame`]s filled by
//! whoever drives it. pest types never leave `parser`.
//!
//! ```
//! use reasonable_base::text::Source;
//! use reasonable_dsl::{AgentRef, SignalFrame, Vocabulary, compile};
//!
//! let vocab = Vocabulary::standard();
//! let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../stakeholders/cyclist.reasons"))?;
//! let sources = vec![Source::new("cyclist.reasons", text)];
//! let compilation = compile(&sources, &vocab);
//! eprint!("{}", compilation.render(&sources));                 // every diagnostic
//! let declared = compilation.program.expect("no errors");       // Some iff no error
//!
//! // One instance of a bound stakeholder per agent: `cyclist[c1]`.
//! let agents = [AgentRef { id: "c1".into(), kind: "cyclist".into() }];
//! let program = declared.with_agents(&agents);
//! assert_eq!(program.stakeholders()[0].name, "cyclist[c1]");
//!
//! let mut ev = program.evaluator();                             // timers at 0
//! let mut frame = SignalFrame::with_agents(&vocab, agents.len()); // every signal NaN
//! let signal = |name| vocab.id(name).expect("a signal");
//! frame.set_agent(0, signal("ref_distance"), 6.0);              // metres, SI
//! frame.set_agent(0, signal("ref_gap"), 6.0);
//! frame.set_agent(0, signal("same_direction"), 1.0);
//! let e = ev.step(&frame, 0.1);
//! let score = e.score(0);                                       // in [0, 1]
//! assert!((score - (-0.2_f64 * 2.0).exp()).abs() < 1e-12);      // safety e^(-0.2 /m · 2 m)
//! for input in e.input_values(0, 0) { /* name, kind, value (SI), type */ }
//! let why = program.explain_term(0, 0, e);                      // Some("the car came within 6 m ...")
//! assert!(why.expect("explained").contains("within 6 m of cyclist c1"));
//! let _what_if = ev.clone();                                    // an independent copy
//! # Ok::<(), std::io::Error>(())
//! ```

mod ast;
mod check;
mod compile;
mod diag;
mod eval;
mod interval;
mod ir;
mod ops;
mod overrides;
mod parser;
mod program;
mod source;
mod units;
mod vocab;
mod words;

#[cfg(test)]
mod tests;

pub use ast::AccumulatorKind;
pub use check::DEFAULT_THRESHOLD;
pub use eval::{EvalError, Evaluation, Evaluator, InputValue, Program};
pub use ir::{Combination, CombinationPart, CombinationRule, Combined};
pub use overrides::{OverrideError, OverridePart, ParamOverride};
pub use program::{
    AccumulatorInfo, AgentRef, InputInfo, InputKind, ParamInfo, StakeholderInfo, TermInfo,
    UsedSignal,
};
pub use source::{
    MAX_NESTING, MAX_SOURCE_BYTES, RejectedSource, SourceFiles, check_source_size,
    source_from_bytes,
};
pub use units::{Unit, format_number, format_quantity};
pub use vocab::{
    AgentSelector, SignalFrame, SignalId, SignalScope, SignalSpec, ValueType, Vocabulary,
    VocabularyError,
};

use std::collections::HashMap;

use reasonable_base::text::{Diagnostic, Source, line_col, render_all};

use crate::diag::DiagSink;

/// The result of [`compile`]: a program when there is no error, and every diagnostic.
#[derive(Debug, Clone)]
pub struct Compilation {
    /// `Some` iff `diagnostics` holds no error (warnings allowed).
    pub program: Option<Program>,
    /// Sorted by source, then position.
    pub diagnostics: Vec<Diagnostic>,
}

impl Compilation {
    pub fn has_errors(&self) -> bool {
        self.diagnostics.iter().any(Diagnostic::is_error)
    }

    pub fn error_count(&self) -> usize {
        self.diagnostics.iter().filter(|d| d.is_error()).count()
    }

    pub fn warning_count(&self) -> usize {
        self.diagnostics.len() - self.error_count()
    }

    /// Every diagnostic, rendered against `sources`.
    pub fn render(&self, sources: &[Source]) -> String {
        render_all(&self.diagnostics, sources)
    }
}

/// Compiles every source into one program. Stakeholder names are unique across all sources.
/// Never panics on any input; all problems become diagnostics.
pub fn compile(sources: &[Source], vocabulary: &Vocabulary) -> Compilation {
    let mut diagnostics = Vec::new();
    let mut checked = Vec::new();
    // Parse every file first: checking one stakeholder needs the others' names, to say that
    // a name belongs to another stakeholder rather than that it is unknown.
    let mut parsed = Vec::with_capacity(sources.len());
    for (index, src) in sources.iter().enumerate() {
        if let Some(d) = source::size_error(&src.name, src.text.len()) {
            parsed.push(Err(d));
            continue;
        }
        let mut sink = DiagSink::new(&src.name, &src.text);
        let file = parser::parse_file(&mut sink);
        parsed.push(Ok((index, sink, file)));
    }
    let others = check::OtherNames::of(
        parsed
            .iter()
            .filter_map(|p| p.as_ref().ok())
            .map(|(_, _, f)| f),
    );
    // Name → "file:line:col" of its first declaration.
    let mut seen: HashMap<String, String> = HashMap::new();
    for p in parsed {
        let (index, mut sink, file) = match p {
            Ok(p) => p,
            Err(d) => {
                diagnostics.push(d);
                continue;
            }
        };
        let src = &sources[index];
        if !sink.has_errors() && file.stakeholders.is_empty() {
            sink.error(
                "E0005",
                ast::Span::new(0, 0),
                "the file declares no stakeholder",
            )
            .label("empty")
            .hint(
                "a file holds one or more blocks like\n\
                 stakeholder driver \"the driver\" {\n    \
                 reason efficiency \"time efficiency\" = 1\n    \
                 score = product(efficiency)\n}",
            );
        }
        for decl in &file.stakeholders {
            let name = &decl.name.name;
            let here = {
                let (l, c) = line_col(&src.text, decl.name.span.start);
                format!("{}:{l}:{c}", src.name)
            };
            let duplicate = match seen.get(name) {
                Some(first) => {
                    sink.error(
                        "E0101",
                        decl.name.span,
                        format!("stakeholder `{name}` is declared twice"),
                    )
                    .label("second declaration")
                    .hint(format!(
                        "the first is at {first}; stakeholder names must be unique across all \
                         files"
                    ));
                    true
                }
                None => {
                    seen.insert(name.clone(), here);
                    false
                }
            };
            let ir = check::check_stakeholder(decl, index, vocabulary, &others, &mut sink);
            if let Some(ir) = ir
                && !duplicate
            {
                interval::warn_ranges(&ir, vocabulary, &mut sink);
                checked.push(ir);
            }
        }
        let mut out = sink.out;
        out.sort_by(|a, b| {
            (a.span.start, a.severity, &a.code).cmp(&(b.span.start, b.severity, &b.code))
        });
        diagnostics.extend(out);
    }
    let has_errors = diagnostics.iter().any(Diagnostic::is_error);
    let program = if has_errors {
        None
    } else {
        let source_names: Vec<String> = sources.iter().map(|s| s.name.clone()).collect();
        Some(Program::new(checked, source_names, vocabulary.clone()))
    };
    Compilation {
        program,
        diagnostics,
    }
}
