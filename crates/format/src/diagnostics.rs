//! Diagnostics, setting errors and the check report: what `reasonable check --format json`
//! prints and what `POST /v1/stakeholders/check` (and every problem with a file) answers.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use reasonable_base::settings::SettingError;
use reasonable_base::text::{Diagnostic, Severity, Source};
use reasonable_dsl::{AccumulatorKind, Compilation, InputKind, Program, SourceFiles, ValueType};

/// A byte range in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct SpanView {
    pub start: usize,
    pub end: usize,
}

/// How serious a diagnostic is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SeverityView {
    Error,
    Warning,
}

/// One finding about one place in one file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DiagnosticView {
    #[schema(example = "error")]
    pub severity: SeverityView,
    /// Stable code: `E…` for the DSL (docs/dsl.md), `S…` for scenario files.
    #[schema(example = "E0201")]
    pub code: String,
    pub message: String,
    pub file: String,
    /// 1-based.
    pub line: usize,
    /// 1-based, in characters.
    pub column: usize,
    pub span: SpanView,
    /// A short note about the marked span.
    pub label: String,
    /// How to fix it ("did you mean …?").
    pub hint: Option<String>,
    /// The diagnostic as `reasonable check` prints it, with the source line and a caret.
    pub rendered: Option<String>,
}

impl From<&Diagnostic> for DiagnosticView {
    fn from(d: &Diagnostic) -> DiagnosticView {
        DiagnosticView {
            severity: match d.severity {
                Severity::Error => SeverityView::Error,
                Severity::Warning => SeverityView::Warning,
            },
            code: d.code.clone(),
            message: d.message.clone(),
            file: d.file.clone(),
            line: d.line,
            column: d.column,
            span: SpanView {
                start: d.span.start,
                end: d.span.end,
            },
            label: d.label.clone(),
            hint: d.hint.clone(),
            rendered: None,
        }
    }
}

impl DiagnosticView {
    /// With the rendering against the files it points into.
    pub fn rendered(d: &Diagnostic, sources: &[Source]) -> DiagnosticView {
        DiagnosticView {
            rendered: Some(d.render(sources)),
            ..DiagnosticView::from(d)
        }
    }
}

/// An invalid field or setting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SettingErrorView {
    /// Dotted key, e.g. `pace` or `time.dt_s`.
    pub key: String,
    pub message: String,
    /// The allowed range or values, in words.
    pub allowed: Option<String>,
}

impl From<&SettingError> for SettingErrorView {
    fn from(e: &SettingError) -> SettingErrorView {
        SettingErrorView {
            key: e.key.clone(),
            message: e.message.clone(),
            allowed: e.allowed.clone(),
        }
    }
}

/// Something a reason term reads (directly, or through lets and timer conditions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TermInputView {
    pub name: String,
    /// `signal`, `param`, `let` or `accumulator`.
    #[schema(example = "signal")]
    pub kind: String,
    /// The SI unit (`m`, `m/s`, `1` for a number without one), or `bool`.
    #[schema(example = "m")]
    pub unit: String,
}

/// A reason term.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TermView {
    pub name: String,
    /// E.g. "time efficiency".
    pub title: String,
    /// Normalised weight in the score (1 for `product` and `min`).
    #[serde(deserialize_with = "crate::number_or_null")]
    pub weight: f64,
    pub inputs: Vec<TermInputView>,
    /// The term has an explanation template.
    pub has_explanation: bool,
}

/// A timer of a stakeholder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct AccumulatorView {
    pub name: String,
    /// `timer` (cumulative, never resets) or `streak` (resets when its condition stops).
    #[schema(example = "timer")]
    pub kind: String,
}

/// A parameter of a stakeholder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ParamView {
    pub name: String,
    /// In SI units.
    #[serde(deserialize_with = "crate::number_or_null")]
    pub value: f64,
    /// As explanations show it, e.g. "12 m".
    pub display: String,
}

/// A stakeholder found in the files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StakeholderView {
    pub name: String,
    pub title: String,
    /// Bound to agents (`for each cyclist`): the kind, and the run has one instance per
    /// matching agent, named `name[agent id]`.
    #[schema(example = "cyclist")]
    pub for_each: Option<String>,
    pub description: Option<String>,
    /// τ: a score below it means the behaviour no longer tracks this stakeholder's reasons.
    #[serde(deserialize_with = "crate::number_or_null")]
    pub threshold: f64,
    /// The file it was declared in.
    pub file: String,
    /// How the terms combine: `product`, `min`, `geomean` or `mean`.
    #[schema(example = "product")]
    pub rule: String,
    /// The reason terms, in declaration order.
    pub terms: Vec<TermView>,
    pub accumulators: Vec<AccumulatorView>,
    pub params: Vec<ParamView>,
}

/// Every stakeholder of `program` as declared, in declaration order (a bound one once).
fn stakeholder_views(program: &Program) -> Vec<StakeholderView> {
    let unit = |ty: ValueType| match ty {
        ValueType::Bool => "bool".to_owned(),
        ValueType::Number(u) => u.to_string(),
    };
    program
        .declarations()
        .iter()
        .map(|s| StakeholderView {
            name: s.name.clone(),
            title: s.title.clone(),
            for_each: s.binding.clone(),
            description: s.description.clone(),
            threshold: s.threshold,
            file: s.file.clone(),
            rule: s.rule.keyword().to_owned(),
            terms: s
                .terms
                .iter()
                .map(|t| TermView {
                    name: t.name.clone(),
                    title: t.title.clone(),
                    weight: t.weight,
                    inputs: t
                        .inputs
                        .iter()
                        .map(|i| TermInputView {
                            name: i.name.clone(),
                            kind: match i.kind {
                                InputKind::Signal => "signal",
                                InputKind::Param => "param",
                                InputKind::Let => "let",
                                InputKind::Accumulator => "accumulator",
                            }
                            .to_owned(),
                            unit: unit(i.ty),
                        })
                        .collect(),
                    has_explanation: t.has_explanation,
                })
                .collect(),
            accumulators: s
                .accumulators
                .iter()
                .map(|a| AccumulatorView {
                    name: a.name.clone(),
                    kind: match a.kind {
                        AccumulatorKind::Cumulative => "timer",
                        AccumulatorKind::Resetting => "streak",
                    }
                    .to_owned(),
                })
                .collect(),
            params: s
                .params
                .iter()
                .map(|p| ParamView {
                    name: p.name.clone(),
                    value: p.value,
                    display: p.display.clone(),
                })
                .collect(),
        })
        .collect()
}

/// The outcome of a check: every diagnostic, and the stakeholders when it compiles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CheckReport {
    /// No error (warnings allowed).
    pub ok: bool,
    pub errors: usize,
    pub warnings: usize,
    pub diagnostics: Vec<DiagnosticView>,
    /// Files that could not be read at all (the command line; always empty over HTTP).
    pub io_errors: Vec<String>,
    /// Empty when there is an error.
    pub stakeholders: Vec<StakeholderView>,
}

impl CheckReport {
    /// The report on `files`, whose compiled ones gave `compilation`.
    pub fn new(files: &SourceFiles, compilation: &Compilation) -> CheckReport {
        let all = files.all_sources();
        let diagnostics: Vec<DiagnosticView> = files
            .diagnostics(compilation)
            .map(|d| DiagnosticView::rendered(d, &all))
            .collect();
        let errors = diagnostics
            .iter()
            .filter(|d| d.severity == SeverityView::Error)
            .count();
        let ok = files.is_ok(compilation);
        CheckReport {
            ok,
            errors: errors + files.io_errors.len(),
            warnings: diagnostics.len() - errors,
            diagnostics,
            io_errors: files.io_errors.clone(),
            stakeholders: match (&compilation.program, ok) {
                (Some(program), true) => stakeholder_views(program),
                _ => Vec::new(),
            },
        }
    }
}
