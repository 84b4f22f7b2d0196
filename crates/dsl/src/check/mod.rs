//! AST to IR: names, types and units, definition cycles, the score line and explanation
//! templates. Every problem is reported (one error per mistake: an invalid sub-expression
//! gets type `Error`, which is accepted everywhere after its one report).
//!
//! One pass per file: this one drives a stakeholder block (declarations, then parameters,
//! lets, timers, terms and the score, in dependency order); [`expr`] types expressions,
//! [`calls`] the built-in functions and `decay`, [`agents`] bindings (`for each cyclist`) and
//! aggregates over agents (`any(cyclists: ...)`), [`templates`] the explanation templates,
//! [`scores`] the score line, [`graph`] the dependency graph (cycles, evaluation order).

mod agents;
mod calls;
mod expr;
mod graph;
mod scores;
mod templates;

use expr::unify;
use graph::{collect_names, eval_order, topo_order};

use std::collections::{BTreeSet, HashMap, HashSet, VecDeque};

use crate::ast::{self, AccumulatorKind, ArithOp, CmpOp, ExprKind, Ident, Item, Span};
use crate::diag::DiagSink;
use crate::ir::*;
use crate::units::{self, Unit};
use crate::vocab::{SignalScope, ValueType, Vocabulary};
use crate::words;

/// Default τ when a stakeholder has no `threshold` line (the paper's Table I).
pub const DEFAULT_THRESHOLD: f64 = 0.7;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Decl {
    Param(usize),
    Let(usize),
    Acc(usize),
    Term(usize),
}

impl Decl {
    fn kind_name(self) -> &'static str {
        match self {
            Decl::Param(_) => "parameter",
            Decl::Let(_) => "let",
            Decl::Acc(_) => "timer",
            Decl::Term(_) => "reason term",
        }
    }
}

/// What an expression being checked may read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Parameters are constants: literals and other parameters only.
    Param,
    Let,
    /// A timer's condition: anything but timers, since all timers advance together.
    Condition,
    Term,
}

/// The names every stakeholder declares, so that reading another's can be told apart from a
/// typo: name → (stakeholder, what it is there), in the order written.
#[derive(Debug, Default)]
pub(crate) struct OtherNames {
    names: HashMap<String, Vec<(String, &'static str)>>,
}

impl OtherNames {
    pub(crate) fn of<'f>(files: impl Iterator<Item = &'f ast::File>) -> Self {
        let mut names: HashMap<String, Vec<(String, &'static str)>> = HashMap::new();
        for st in files.flat_map(|f| &f.stakeholders) {
            for item in &st.items {
                let (name, kind) = match item {
                    Item::Param { name, .. } => (name, "parameter"),
                    Item::Let { name, .. } => (name, "let"),
                    Item::Accumulator {
                        name,
                        kind: AccumulatorKind::Cumulative,
                        ..
                    } => (name, "timer"),
                    Item::Accumulator { name, .. } => (name, "streak"),
                    Item::Reason { name, .. } => (name, "reason term"),
                    _ => continue,
                };
                names
                    .entry(name.name.clone())
                    .or_default()
                    .push((st.name.name.clone(), kind));
            }
        }
        OtherNames { names }
    }

    /// "`t_close` is a timer of stakeholder `cyclist`" when `name` is declared by some
    /// stakeholder other than `reader`.
    pub(crate) fn whose(&self, name: &str, reader: &str) -> Option<String> {
        let owners: Vec<&(String, &str)> = self
            .names
            .get(name)?
            .iter()
            .filter(|(st, _)| st != reader)
            .collect();
        let ((first, kind), rest) = owners.split_first()?;
        Some(if rest.is_empty() {
            format!("`{name}` is a {kind} of stakeholder `{first}`")
        } else {
            let all: Vec<String> = owners.iter().map(|(st, _)| format!("`{st}`")).collect();
            format!("`{name}` is declared by stakeholders {}", all.join(", "))
        })
    }
}

/// Checks one stakeholder block. `None` when it has errors.
pub(crate) fn check_stakeholder(
    decl: &ast::StakeholderDecl,
    source: usize,
    vocab: &Vocabulary,
    others: &OtherNames,
    sink: &mut DiagSink<'_>,
) -> Option<IrStakeholder> {
    let errors_before = sink.out.iter().filter(|d| d.is_error()).count();
    let mut c = Checker {
        errors_at_start: errors_before,
        vocab,
        others,
        sink,
        stakeholder: decl.name.name.clone(),
        decls: HashMap::new(),
        param_ty: Vec::new(),
        param_val: Vec::new(),
        let_ty: Vec::new(),
        let_reads_acc: Vec::new(),
        used: HashSet::new(),
        mode: Mode::Let,
        bound: decl.binding.is_some(),
        in_aggregate: false,
        reads_agent: false,
        let_reads_agent: Vec::new(),
    };
    let st = c.stakeholder_block(decl, source);
    let errors_after = c.sink.out.iter().filter(|d| d.is_error()).count();
    if errors_after > errors_before {
        None
    } else {
        st
    }
}

struct Checker<'c, 's, 'a> {
    /// Errors in the file before this stakeholder was checked.
    errors_at_start: usize,
    vocab: &'c Vocabulary,
    others: &'c OtherNames,
    sink: &'s mut DiagSink<'a>,
    stakeholder: String,
    decls: HashMap<String, (Decl, Span)>,
    param_ty: Vec<Ty>,
    param_val: Vec<f64>,
    let_ty: Vec<Ty>,
    /// For each let, a timer it reads (directly or through other lets), if any.
    let_reads_acc: Vec<Option<String>>,
    used: HashSet<Decl>,
    mode: Mode,
    /// The stakeholder is bound to agents (`for each cyclist`): agent signals are its agent's.
    bound: bool,
    /// Checking an aggregate's body: agent signals are each iterated agent's.
    in_aggregate: bool,
    /// The expression being checked reads an agent signal outside any aggregate (directly or
    /// through a let): its value is the bound agent's.
    reads_agent: bool,
    /// For each let, whether it reads the bound agent's signals.
    let_reads_agent: Vec<bool>,
}

struct ParamAst<'d> {
    name: &'d Ident,
    value: &'d ast::Expr,
}

struct AccAst<'d> {
    name: &'d Ident,
    kind: AccumulatorKind,
    cond: &'d ast::Expr,
}

struct TermAst<'d> {
    name: &'d Ident,
    title: &'d ast::Text,
    value: &'d ast::Expr,
    explain: Option<&'d ast::Text>,
}

impl Checker<'_, '_, '_> {
    pub(super) fn pos(&self, at: usize) -> String {
        let (l, c) = reasonable_base::text::line_col(self.sink.text, at);
        format!("{l}:{c}")
    }

    pub(super) fn declare(&mut self, name: &Ident, d: Decl) {
        if units::is_unit_word(&name.name) {
            self.sink
                .error(
                    "E0111",
                    name.span,
                    format!("`{}` is a unit and cannot be used as a name", name.name),
                )
                .label("reserved for the unit")
                .hint(format!(
                    "choose another name, e.g. `{}_value`; the unit words are: {}",
                    name.name,
                    units::UNIT_WORDS
                        .iter()
                        .map(|(w, _, _)| *w)
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
        }
        if self.vocab.id(&name.name).is_some() {
            self.sink
                .error(
                    "E0102",
                    name.span,
                    format!("`{}` is already the name of a signal", name.name),
                )
                .label(format!("this {} would hide the signal", d.kind_name()))
                .hint("choose another name; signals are listed in docs/dsl.md");
            return;
        }
        if let Some(&(prev, prev_span)) = self.decls.get(&name.name) {
            let at = self.pos(prev_span.start);
            self.sink
                .error(
                    "E0102",
                    name.span,
                    format!(
                        "`{}` is declared twice in stakeholder `{}`",
                        name.name, self.stakeholder
                    ),
                )
                .label(format!("second declaration, as a {}", d.kind_name()))
                .hint(format!(
                    "the first declaration (a {}) is at {at}; rename one of them",
                    prev.kind_name()
                ));
            return;
        }
        self.decls.insert(name.name.clone(), (d, name.span));
    }

    pub(super) fn stakeholder_block(
        &mut self,
        decl: &ast::StakeholderDecl,
        source: usize,
    ) -> Option<IrStakeholder> {
        let mut description: Option<(String, Span)> = None;
        let mut threshold: Option<(f64, Span)> = None;
        let mut score: Option<(&ast::ScoreGroup, Span)> = None;
        let mut params = Vec::new();
        let mut lets: Vec<ParamAst<'_>> = Vec::new();
        let mut accs = Vec::new();
        let mut terms = Vec::new();

        if decl.title.value.trim().is_empty() {
            self.sink
                .error("E0112", decl.title.span, "the stakeholder's title is empty")
                .label("explanations use this title")
                .hint("write who this is, e.g. `stakeholder driver \"the driver\" { ... }`");
        }

        let binding = self.binding(decl);

        // Pass 1: declarations and settings.
        for item in &decl.items {
            match item {
                Item::Description(t) => {
                    if let Some((_, prev)) = &description {
                        let at = self.pos(prev.start);
                        self.sink
                            .error("E0104", t.span, "`description` is given twice")
                            .label("second description")
                            .hint(format!("the first one is at {at}; keep one"));
                    } else {
                        description = Some((t.value.clone(), t.span));
                    }
                }
                Item::Threshold { value, span } => {
                    if let Some((_, prev)) = &threshold {
                        let at = self.pos(prev.start);
                        self.sink
                            .error("E0104", *span, "`threshold` is given twice")
                            .label("second threshold")
                            .hint(format!("the first one is at {at}; keep one"));
                    } else if !(0.0..=1.0).contains(value) {
                        self.sink
                            .error(
                                "E0103",
                                *span,
                                format!(
                                    "the threshold must be between 0 and 1, found {}",
                                    units::format_number(*value, None)
                                ),
                            )
                            .label("out of range")
                            .hint(
                                "scores are in [0, 1]; a replan is triggered when a score \
                                 falls below the threshold (the paper uses 0.7)",
                            );
                        threshold = Some((DEFAULT_THRESHOLD, *span));
                    } else {
                        threshold = Some((*value, *span));
                    }
                }
                Item::Param { name, value } => {
                    self.declare(name, Decl::Param(params.len()));
                    params.push(ParamAst { name, value });
                }
                Item::Let { name, value } => {
                    self.declare(name, Decl::Let(lets.len()));
                    lets.push(ParamAst { name, value });
                }
                Item::Accumulator {
                    kind,
                    name,
                    condition,
                } => {
                    self.declare(name, Decl::Acc(accs.len()));
                    accs.push(AccAst {
                        name,
                        kind: *kind,
                        cond: condition,
                    });
                }
                Item::Reason {
                    name,
                    title,
                    value,
                    explain,
                } => {
                    if title.value.trim().is_empty() {
                        self.sink
                            .error("E0112", title.span, "the term's title is empty")
                            .label("explanations use this title")
                            .hint("e.g. `reason efficiency \"time efficiency\" = ...`");
                    }
                    self.declare(name, Decl::Term(terms.len()));
                    terms.push(TermAst {
                        name,
                        title,
                        value,
                        explain: explain.as_ref(),
                    });
                }
                Item::Score { group, span } => {
                    if let Some((_, prev)) = &score {
                        let at = self.pos(prev.start);
                        self.sink
                            .error("E0104", *span, "`score` is given twice")
                            .label("second score")
                            .hint(format!("the first one is at {at}; keep one"));
                    } else {
                        score = Some((group, *span));
                    }
                }
            }
        }

        // Pass 2: parameters and lets in dependency order.
        self.param_ty = vec![Ty::Error; params.len()];
        self.param_val = vec![f64::NAN; params.len()];
        self.let_ty = vec![Ty::Error; lets.len()];
        self.let_reads_acc = vec![None; lets.len()];
        self.let_reads_agent = vec![false; lets.len()];
        let np = params.len();
        let defs: Vec<&ParamAst<'_>> = params.iter().chain(lets.iter()).collect();
        let node_of = |d: Decl| match d {
            Decl::Param(i) => Some(i),
            Decl::Let(i) => Some(np + i),
            _ => None,
        };
        let mut adj: Vec<Vec<usize>> = Vec::with_capacity(defs.len());
        for d in &defs {
            let mut names = Vec::new();
            collect_names(d.value, &mut names);
            let mut deps: Vec<usize> = Vec::new();
            for n in &names {
                if let Some(&(d, _)) = self.decls.get(n.as_str()) {
                    // Counted as used even if the reader turns out to be on a cycle.
                    self.used.insert(d);
                    deps.extend(node_of(d));
                }
            }
            deps.sort_unstable();
            deps.dedup();
            adj.push(deps);
        }
        let (order, cyclic) = topo_order(&adj);
        self.report_cycles(&defs, &adj, &cyclic);
        let mut let_ir: Vec<Option<IrLet>> = vec![None; lets.len()];
        let mut param_ir: Vec<Option<IrParam>> = vec![None; params.len()];
        for node in order {
            if node < np {
                let p = &params[node];
                self.mode = Mode::Param;
                let t = self.expr(p.value);
                let value = t.const_value(&self.param_val).unwrap_or(f64::NAN);
                if t.ty != Ty::Error && !value.is_finite() {
                    self.sink
                        .error(
                            "E0210",
                            p.value.span,
                            format!("parameter `{}` is not a finite number", p.name.name),
                        )
                        .label(format!("evaluates to {value}"));
                }
                self.param_ty[node] = t.ty;
                self.param_val[node] = value;
                param_ir[node] = Some(IrParam {
                    name: p.name.name.clone(),
                    ty: t.ty,
                    value,
                    display: display_unit_of(p.value),
                });
            } else {
                let i = node - np;
                let l = &lets[i];
                self.mode = Mode::Let;
                self.reads_agent = false;
                let t = self.expr(l.value);
                self.let_ty[i] = t.ty;
                self.let_reads_agent[i] = self.reads_agent;
                let mut reads = None;
                t.visit_syms(&mut |s| {
                    if reads.is_some() {
                        return;
                    }
                    match s {
                        Sym::Acc(j) => reads = accs.get(j).map(|a| a.name.name.clone()),
                        Sym::Let(k) => reads = self.let_reads_acc.get(k).cloned().flatten(),
                        _ => {}
                    }
                });
                self.let_reads_acc[i] = reads;
                let_ir[i] = Some(IrLet {
                    name: l.name.name.clone(),
                    expr: t,
                });
            }
        }

        // Pass 3: timers.
        let mut acc_ir = Vec::with_capacity(accs.len());
        for a in &accs {
            self.mode = Mode::Condition;
            let t = self.expr(a.cond);
            if !matches!(t.ty, Ty::Bool | Ty::Error) {
                let kw = match a.kind {
                    AccumulatorKind::Cumulative => "timer",
                    AccumulatorKind::Resetting => "streak",
                };
                self.sink
                    .error(
                        "E0303",
                        a.cond.span,
                        format!(
                            "the condition of {kw} `{}` must be yes/no, found {}",
                            a.name.name,
                            t.ty.describe()
                        ),
                    )
                    .label("not a condition")
                    .hint(format!(
                        "a {kw} counts the time while its condition holds, e.g. \
                         `{kw} {} while vru_distance < 8 m`",
                        a.name.name
                    ));
            }
            acc_ir.push(IrAcc {
                name: a.name.name.clone(),
                kind: a.kind,
                cond: t,
            });
        }

        // Pass 4: terms.
        let mut term_ir = Vec::with_capacity(terms.len());
        for t in &terms {
            self.mode = Mode::Term;
            let e = self.expr(t.value);
            match e.ty {
                Ty::Num(u) if !u.is_dimensionless() => {
                    self.sink
                        .error(
                            "E0304",
                            t.value.span,
                            format!(
                                "reason term `{}` must be a plain number in [0, 1], found {}",
                                t.name.name,
                                e.ty.describe()
                            ),
                        )
                        .label("has a unit")
                        .hint(
                            "a term is a score; shape it with `decay(...)` or `exp(k * x)` \
                             with a rate `k` in the inverse unit",
                        );
                }
                Ty::Bool => {
                    self.sink
                        .error(
                            "E0304",
                            t.value.span,
                            format!(
                                "reason term `{}` must be a number in [0, 1], found a yes/no value",
                                t.name.name
                            ),
                        )
                        .label("a condition, not a score")
                        .hint("write `if condition then 1 else 0`");
                }
                _ => {}
            }
            term_ir.push(IrTerm {
                name: t.name.name.clone(),
                title: t.title.value.clone(),
                expr: e,
                explain: None,
            });
        }

        // Pass 5: explanation templates (they may name any term).
        for (i, t) in terms.iter().enumerate() {
            if let Some(text) = t.explain {
                let pieces = self.template(text, &param_ir);
                term_ir[i].explain = Some(pieces);
            }
        }

        // Pass 6: the score.
        let scores::ScoreLine {
            combination,
            weights,
        } = self.score_line(score, &terms, decl);

        // Pass 7: never-used declarations (not worth saying while there are errors: the
        // use may be in the part that failed).
        let errors_now = self.sink.out.iter().filter(|d| d.is_error()).count();
        for (name, &(d, span)) in sorted_decls(&self.decls) {
            if errors_now > self.errors_at_start {
                break;
            }
            if matches!(d, Decl::Term(_)) || self.used.contains(&d) {
                continue;
            }
            self.sink
                .warning(
                    "W0002",
                    span,
                    format!("{} `{name}` is never used", d.kind_name()),
                )
                .label("declared here")
                .hint("remove it, or use it in a term or an explanation");
        }

        let params: Vec<IrParam> = param_ir.into_iter().flatten().collect();
        let lets: Vec<IrLet> = let_ir.into_iter().flatten().collect();
        if params.len() != np || lets.len() != self.let_ty.len() {
            return None;
        }
        let order = eval_order(&lets, &acc_ir);
        Some(IrStakeholder {
            name: decl.name.name.clone(),
            title: decl.title.value.clone(),
            binding,
            description: description.map(|d| d.0),
            threshold: threshold.map_or(DEFAULT_THRESHOLD, |t| t.0),
            source,
            params,
            lets,
            accs: acc_ir,
            terms: term_ir,
            order,
            combination,
            weights,
        })
    }
}

/// `Some(unit)` when a parameter is a literal written in a unit that is not SI (km/h, deg):
/// explanations then show it as written.
fn display_unit_of(e: &ast::Expr) -> Option<DisplayUnit> {
    let inner = match &e.kind {
        ExprKind::Paren(i) => i.as_ref(),
        _ => e,
    };
    if let ExprKind::Number { unit: Some(u), .. } = &inner.kind
        && let Ok(p) = units::parse_unit(&u.text)
        && (p.scale - 1.0).abs() > 1e-12
    {
        return Some(DisplayUnit {
            label: u.text.clone(),
            scale: p.scale,
        });
    }
    None
}

fn sorted_decls(decls: &HashMap<String, (Decl, Span)>) -> Vec<(&String, &(Decl, Span))> {
    let mut v: Vec<_> = decls.iter().collect();
    v.sort_by_key(|(_, (_, s))| s.start);
    v
}
