//! AST to IR: names, types and units, definition cycles, the score line and explanation
//! templates. Every problem is reported (one error per mistake: an invalid sub-expression
//! gets type `Error`, which is accepted everywhere after its one report).

use std::collections::{BTreeSet, HashMap, HashSet, VecDeque};

use crate::ast::{self, AccumulatorKind, ArithOp, CmpOp, ExprKind, Ident, Item, Span};
use crate::diag::DiagSink;
use crate::ir::*;
use crate::units::{self, Unit};
use crate::vocab::{ValueType, Vocabulary};

/// Default τ when a stakeholder has no `threshold` line (the paper's Table I).
pub const DEFAULT_THRESHOLD: f64 = 0.7;

const FUNCTIONS: &[&str] = &["exp", "abs", "min", "max", "clamp", "decay"];
const RULES: &[&str] = &["product", "min", "geomean", "mean"];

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

/// Checks one stakeholder block. `None` when it has errors.
pub(crate) fn check_stakeholder(
    decl: &ast::StakeholderDecl,
    source: usize,
    vocab: &Vocabulary,
    sink: &mut DiagSink<'_>,
) -> Option<IrStakeholder> {
    let errors_before = sink.out.iter().filter(|d| d.is_error()).count();
    let mut c = Checker {
        errors_at_start: errors_before,
        vocab,
        sink,
        stakeholder: decl.name.name.clone(),
        decls: HashMap::new(),
        param_ty: Vec::new(),
        param_val: Vec::new(),
        let_ty: Vec::new(),
        let_reads_acc: Vec::new(),
        used: HashSet::new(),
        mode: Mode::Let,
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
    fn pos(&self, at: usize) -> String {
        let (l, c) = reasonable_base::text::line_col(self.sink.text, at);
        format!("{l}:{c}")
    }

    fn declare(&mut self, name: &Ident, d: Decl) {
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

    fn stakeholder_block(
        &mut self,
        decl: &ast::StakeholderDecl,
        source: usize,
    ) -> Option<IrStakeholder> {
        let mut description: Option<(String, Span)> = None;
        let mut threshold: Option<(f64, Span)> = None;
        let mut score: Option<(&Ident, &[ast::ScoreArg], Span)> = None;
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
                Item::Score { rule, args, span } => {
                    if let Some((_, _, prev)) = &score {
                        let at = self.pos(prev.start);
                        self.sink
                            .error("E0104", *span, "`score` is given twice")
                            .label("second score")
                            .hint(format!("the first one is at {at}; keep one"));
                    } else {
                        score = Some((rule, args.as_slice(), *span));
                    }
                }
            }
        }

        // Pass 2: parameters and lets in dependency order.
        self.param_ty = vec![Ty::Error; params.len()];
        self.param_val = vec![f64::NAN; params.len()];
        self.let_ty = vec![Ty::Error; lets.len()];
        self.let_reads_acc = vec![None; lets.len()];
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
                let t = self.expr(l.value);
                self.let_ty[i] = t.ty;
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
        let (rule, weights) = self.score_line(score, &terms, decl);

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
            description: description.map(|d| d.0),
            threshold: threshold.map_or(DEFAULT_THRESHOLD, |t| t.0),
            source,
            params,
            lets,
            accs: acc_ir,
            terms: term_ir,
            order,
            rule,
            weights,
        })
    }

    fn report_cycles(&mut self, defs: &[&ParamAst<'_>], adj: &[Vec<usize>], cyclic: &[usize]) {
        if cyclic.is_empty() {
            return;
        }
        let in_set: Vec<bool> = {
            let mut v = vec![false; adj.len()];
            for &c in cyclic {
                v[c] = true;
            }
            v
        };
        for comp in strongly_connected(adj, &in_set) {
            let self_loop = comp.len() == 1 && adj[comp[0]].contains(&comp[0]);
            if comp.len() < 2 && !self_loop {
                continue;
            }
            // Report at the member written first.
            let Some(&start) = comp.iter().min_by_key(|&&n| defs[n].name.span.start) else {
                continue;
            };
            let name = &defs[start].name;
            if self_loop {
                self.sink
                    .error(
                        "E0205",
                        name.span,
                        format!("`{}` is defined in terms of itself", name.name),
                    )
                    .label("refers to itself")
                    .hint(
                        "a definition cannot read its own value; for a quantity that builds up \
                         over time use a `timer`",
                    );
                continue;
            }
            let path = cycle_path(adj, &comp, start);
            let mut names: Vec<&str> = path.iter().map(|&n| defs[n].name.name.as_str()).collect();
            if names.len() > 8 {
                let last = names[names.len() - 1];
                names.truncate(6);
                names.push("…");
                names.push(last);
            }
            self.sink
                .error(
                    "E0205",
                    name.span,
                    format!(
                        "`{}` is defined in terms of itself (a cycle of {} definitions)",
                        name.name,
                        comp.len()
                    ),
                )
                .label(format!("cycle: {}", names.join(" → ")))
                .hint("break the cycle: one of these must be computed without the others");
        }
    }

    // ---- expressions --------------------------------------------------------------------

    fn expr(&mut self, e: &ast::Expr) -> TExpr {
        let span = e.span;
        match &e.kind {
            ExprKind::Paren(inner) => {
                let mut t = self.expr(inner);
                t.span = span;
                t
            }
            ExprKind::Number { value, unit } => self.number(*value, unit.as_ref(), span),
            ExprKind::Bool(b) => TExpr::new(Ex::Const(if *b { 1.0 } else { 0.0 }), Ty::Bool, span),
            ExprKind::Name(n) => self.name(n, span),
            ExprKind::Neg { count, operand } => {
                let t = self.expr(operand);
                if !self.want_num(&t, "`-` applies to numbers") {
                    return TExpr::error(span);
                }
                let ty = t.ty;
                if count % 2 == 0 {
                    TExpr { span, ..t }
                } else {
                    TExpr::new(Ex::Neg(Box::new(t)), ty, span)
                }
            }
            ExprKind::Not { count, operand } => {
                let t = self.expr(operand);
                if !self.want_bool(&t, "`not` applies to yes/no values") {
                    return TExpr::error(span);
                }
                if count % 2 == 0 {
                    TExpr { span, ..t }
                } else {
                    TExpr::new(Ex::Not(Box::new(t)), Ty::Bool, span)
                }
            }
            ExprKind::Arith { first, rest } => self.arith(first, rest, span),
            ExprKind::Compare {
                op,
                op_span,
                lhs,
                rhs,
            } => self.compare(*op, *op_span, lhs, rhs, span),
            ExprKind::Logic { op, operands } => {
                let mut ts = Vec::with_capacity(operands.len());
                let mut ok = true;
                let word = match op {
                    ast::LogicOp::And => "`and`",
                    ast::LogicOp::Or => "`or`",
                };
                for o in operands {
                    let t = self.expr(o);
                    ok &= self.want_bool(&t, &format!("{word} combines yes/no values"));
                    ts.push(t);
                }
                if !ok {
                    return TExpr::error(span);
                }
                TExpr::new(Ex::Logic(*op, ts), Ty::Bool, span)
            }
            ExprKind::If {
                cond,
                then,
                otherwise,
            } => {
                let c = self.expr(cond);
                let c_ok = self.want_bool(&c, "the condition of `if` must be yes/no");
                let a = self.expr(then);
                let b = self.expr(otherwise);
                let ty = match unify(a.ty, b.ty) {
                    Some(ty) => ty,
                    None => {
                        self.sink
                            .error(
                                "E0301",
                                b.span,
                                format!(
                                    "the branches of `if` differ: `then` gives {}, `else` gives {}",
                                    a.ty.describe(),
                                    b.ty.describe()
                                ),
                            )
                            .label(format!("this is {}", b.ty.describe()))
                            .maybe_hint(
                                literal_hint(otherwise, a.ty).or_else(|| literal_hint(then, b.ty)),
                            );
                        Ty::Error
                    }
                };
                if !c_ok {
                    return TExpr::error(span);
                }
                TExpr::new(Ex::If(Box::new(c), Box::new(a), Box::new(b)), ty, span)
            }
            ExprKind::Call { func, args } => self.call(func, args, span),
        }
    }

    fn number(&mut self, value: f64, unit: Option<&ast::UnitText>, span: Span) -> TExpr {
        if !value.is_finite() {
            self.sink
                .error("E0210", span, "this number is too large")
                .label("not a finite number");
            return TExpr::error(span);
        }
        let Some(u) = unit else {
            let ty = if value == 0.0 {
                Ty::Zero
            } else {
                Ty::Num(Unit::DIMENSIONLESS)
            };
            return TExpr::new(Ex::Const(value), ty, span);
        };
        match units::parse_unit(&u.text) {
            Ok(p) => TExpr::new(Ex::Const(value * p.scale), Ty::Num(p.unit), span),
            Err(ue) => {
                let s = Span::new(u.span.start + ue.start, u.span.start + ue.end);
                let word = &u.text[ue.start.min(u.text.len())..ue.end.min(u.text.len())];
                let mut hint = ue.hint;
                if self.decls.contains_key(word) || self.vocab.id(word).is_some() {
                    hint = Some(format!("to multiply by `{word}`, write `* {word}`"));
                }
                self.sink
                    .error("E0204", s, ue.message)
                    .label("not a unit")
                    .maybe_hint(hint);
                TExpr::error(span)
            }
        }
    }

    fn name(&mut self, n: &str, span: Span) -> TExpr {
        if let Some(&(d, _)) = self.decls.get(n) {
            self.used.insert(d);
            return match d {
                Decl::Param(i) => TExpr::new(
                    Ex::Sym(Sym::Param(i)),
                    self.param_ty.get(i).copied().unwrap_or(Ty::Error),
                    span,
                ),
                Decl::Let(i) => {
                    if self.mode == Mode::Param {
                        return self.not_constant(n, "a `let`", span);
                    }
                    if self.mode == Mode::Condition
                        && let Some(acc) = self.let_reads_acc.get(i).cloned().flatten()
                    {
                        self.sink
                            .error(
                                "E0207",
                                span,
                                format!(
                                    "a timer's condition cannot read a timer, and `{n}` reads \
                                     timer `{acc}`"
                                ),
                            )
                            .label(format!("reads `{acc}`"))
                            .hint(
                                "all timers advance together at the start of each step, so \
                                 their conditions may only read signals, parameters and lets \
                                 of those",
                            );
                        return TExpr::error(span);
                    }
                    TExpr::new(
                        Ex::Sym(Sym::Let(i)),
                        self.let_ty.get(i).copied().unwrap_or(Ty::Error),
                        span,
                    )
                }
                Decl::Acc(i) => match self.mode {
                    Mode::Param => self.not_constant(n, "a timer", span),
                    Mode::Condition => {
                        self.sink
                            .error(
                                "E0207",
                                span,
                                format!("a timer's condition cannot read timer `{n}`"),
                            )
                            .label("a timer")
                            .hint(
                                "all timers advance together at the start of each step, so \
                                 their conditions may only read signals, parameters and lets \
                                 of those",
                            );
                        TExpr::error(span)
                    }
                    _ => TExpr::new(Ex::Sym(Sym::Acc(i)), Ty::Num(Unit::SECOND), span),
                },
                Decl::Term(_) => {
                    self.sink
                        .error(
                            "E0208",
                            span,
                            format!("`{n}` is a reason term and cannot be used in an expression"),
                        )
                        .label("a reason term")
                        .hint(
                            "terms are combined only in `score = ...`; to share a value between \
                             terms, compute it in a `let`",
                        );
                    TExpr::error(span)
                }
            };
        }
        if let Some(id) = self.vocab.id(n) {
            if self.mode == Mode::Param {
                return self.not_constant(n, "a signal", span);
            }
            let ty = match self.vocab.spec(id).map(|s| s.ty) {
                Some(ValueType::Bool) => Ty::Bool,
                Some(ValueType::Number(u)) => Ty::Num(u),
                None => Ty::Error,
            };
            return TExpr::new(Ex::Sym(Sym::Signal(id)), ty, span);
        }
        if units::is_unit_word(n) {
            self.sink
                .error("E0111", span, format!("`{n}` is a unit, not a value"))
                .label("a unit on its own")
                .hint(format!(
                    "write the unit right after a number, without spaces inside: `2 m/s`, \
                     `0.2 /{n}`"
                ));
            return TExpr::error(span);
        }
        let candidates: Vec<&str> = self
            .decls
            .iter()
            .filter(|(_, (d, _))| !matches!(d, Decl::Term(_)))
            .map(|(k, _)| k.as_str())
            .chain(self.vocab.names())
            .collect();
        let hint =
            reasonable_base::text::did_you_mean(n, candidates.iter().copied()).or_else(|| {
                units::parse_unit(n)
                    .err()
                    .and_then(|e| e.hint)
                    .filter(|h| h.starts_with("write"))
                    .map(|h| format!("if this is a unit, {h}, right after the number"))
            });
        self.sink
            .error("E0201", span, format!("unknown name `{n}`"))
            .label(format!(
                "not a signal, nor a parameter, let or timer of `{}`",
                self.stakeholder
            ))
            .maybe_hint(hint);
        TExpr::error(span)
    }

    fn not_constant(&mut self, n: &str, what: &str, span: Span) -> TExpr {
        self.sink
            .error(
                "E0206",
                span,
                format!("a parameter must be a constant, but `{n}` is {what}"),
            )
            .label("changes from step to step")
            .hint("use `let` for values computed from signals");
        TExpr::error(span)
    }

    fn want_num(&mut self, t: &TExpr, context: &str) -> bool {
        if t.ty == Ty::Bool {
            self.sink
                .error(
                    "E0303",
                    t.span,
                    format!("expected a number, found a yes/no value ({context})"),
                )
                .label("a yes/no value")
                .hint("to turn a condition into a number write `if cond then 1 else 0`");
            return false;
        }
        t.ty != Ty::Error
    }

    fn want_bool(&mut self, t: &TExpr, context: &str) -> bool {
        match t.ty {
            Ty::Bool => true,
            Ty::Error => false,
            other => {
                self.sink
                    .error(
                        "E0303",
                        t.span,
                        format!(
                            "expected a yes/no value, found {} ({context})",
                            other.describe()
                        ),
                    )
                    .label("a number")
                    .hint("compare it to get a yes/no value, e.g. `vru_distance < 8 m`");
                false
            }
        }
    }

    fn arith(
        &mut self,
        first: &ast::Expr,
        rest: &[(ArithOp, Span, ast::Expr)],
        span: Span,
    ) -> TExpr {
        let f = self.expr(first);
        let mut ok = self.want_num(&f, "arithmetic applies to numbers");
        let mut acc = f.ty;
        let mut out = Vec::with_capacity(rest.len());
        for (op, op_span, operand) in rest {
            let t = self.expr(operand);
            ok &= self.want_num(&t, "arithmetic applies to numbers");
            if ok {
                acc = match op {
                    ArithOp::Add | ArithOp::Sub => match unify(acc, t.ty) {
                        Some(ty) => ty,
                        None => {
                            let verb = if *op == ArithOp::Add {
                                "add"
                            } else {
                                "subtract"
                            };
                            let (a, b) = (acc.describe(), t.ty.describe());
                            let hint = literal_hint(operand, acc).or_else(|| {
                                if rest.len() == 1 {
                                    literal_hint(first, t.ty)
                                } else {
                                    None
                                }
                            });
                            self.sink
                                .error(
                                    "E0301",
                                    *op_span,
                                    format!(
                                        "unit mismatch: cannot {verb} {b} {} {a}",
                                        if *op == ArithOp::Add { "to" } else { "from" }
                                    ),
                                )
                                .label(format!("left is {a}, right is {b}"))
                                .maybe_hint(hint);
                            ok = false;
                            Ty::Error
                        }
                    },
                    ArithOp::Mul | ArithOp::Div => match (acc.unit(), t.ty.unit()) {
                        (Some(a), Some(b)) => {
                            let u = if *op == ArithOp::Mul { a * b } else { a / b };
                            Ty::Num(u)
                        }
                        _ => Ty::Error,
                    },
                };
            }
            out.push((*op, t));
        }
        if !ok {
            return TExpr::error(span);
        }
        TExpr::new(Ex::Arith(Box::new(f), out), acc, span)
    }

    fn compare(
        &mut self,
        op: CmpOp,
        op_span: Span,
        lhs: &ast::Expr,
        rhs: &ast::Expr,
        span: Span,
    ) -> TExpr {
        let a = self.expr(lhs);
        let b = self.expr(rhs);
        if a.ty == Ty::Error || b.ty == Ty::Error {
            return TExpr::error(span);
        }
        let bools = a.ty == Ty::Bool || b.ty == Ty::Bool;
        if bools && !(matches!(op, CmpOp::Eq | CmpOp::Ne) && a.ty == b.ty) {
            let sym = op.symbol();
            self.sink
                .error(
                    "E0303",
                    op_span,
                    format!(
                        "cannot compare {} with {} using `{sym}`",
                        a.ty.describe(),
                        b.ty.describe()
                    ),
                )
                .label("yes/no values are compared only with `==` or `!=`")
                .hint("use the condition directly: `if behind_vru then ...`, or `not behind_vru`");
            return TExpr::error(span);
        }
        if unify(a.ty, b.ty).is_none() {
            let hint = literal_hint(rhs, a.ty).or_else(|| literal_hint(lhs, b.ty));
            self.sink
                .error(
                    "E0301",
                    op_span,
                    format!(
                        "unit mismatch: cannot compare {} with {}",
                        a.ty.describe(),
                        b.ty.describe()
                    ),
                )
                .label(format!(
                    "left is {}, right is {}",
                    a.ty.describe(),
                    b.ty.describe()
                ))
                .maybe_hint(hint);
            return TExpr::error(span);
        }
        TExpr::new(Ex::Cmp(op, Box::new(a), Box::new(b)), Ty::Bool, span)
    }

    fn call(&mut self, func: &Ident, args: &[ast::Arg], span: Span) -> TExpr {
        let name = func.name.as_str();
        if !FUNCTIONS.contains(&name) {
            for a in args {
                self.expr(&a.value);
            }
            let hint = if self.decls.contains_key(name) || self.vocab.id(name).is_some() {
                Some(format!(
                    "`{name}` is a value, not a function; to multiply write `{name} * (...)`"
                ))
            } else {
                reasonable_base::text::did_you_mean(name, FUNCTIONS.iter().copied())
                    .map(|h| format!("{h} The functions are: {}", FUNCTIONS.join(", ")))
            }
            .or_else(|| Some(format!("the functions are: {}", FUNCTIONS.join(", "))));
            self.sink
                .error("E0202", func.span, format!("unknown function `{name}`"))
                .label("not a function")
                .maybe_hint(hint);
            return TExpr::error(span);
        }
        if name == "decay" {
            return self.decay(func, args, span);
        }
        let mut ts = Vec::with_capacity(args.len());
        let mut ok = true;
        for a in args {
            if let Some(n) = &a.name {
                self.sink
                    .error(
                        "E0203",
                        n.span,
                        format!("`{name}` takes no named arguments"),
                    )
                    .label("named argument")
                    .hint(format!(
                        "write `{name}(a, b)`; only `decay` names its arguments"
                    ));
                ok = false;
            }
            let t = self.expr(&a.value);
            ok &= self.want_num(&t, &format!("`{name}` takes numbers"));
            ts.push(t);
        }
        let (min_args, max_args, usage) = match name {
            "exp" => (1, 1, "`exp(x)`, with x a plain number".to_string()),
            "abs" => (1, 1, "`abs(x)`".to_string()),
            "clamp" => (3, 3, "`clamp(x, low, high)`, all in one unit".to_string()),
            _ => (
                2,
                usize::MAX,
                format!("`{name}(a, b, ...)` with at least two values in one unit"),
            ),
        };
        if ts.len() < min_args || ts.len() > max_args {
            let want = if min_args == max_args {
                format!(
                    "{min_args} argument{}",
                    if min_args == 1 { "" } else { "s" }
                )
            } else {
                format!("at least {min_args} arguments")
            };
            self.sink
                .error(
                    "E0203",
                    func.span,
                    format!("`{name}` takes {want}, found {}", ts.len()),
                )
                .label(format!(
                    "called with {} argument{}",
                    ts.len(),
                    if ts.len() == 1 { "" } else { "s" }
                ))
                .hint(format!("write {usage}"));
            return TExpr::error(span);
        }
        if !ok {
            return TExpr::error(span);
        }
        let f = match name {
            "exp" => Func::Exp,
            "abs" => Func::Abs,
            "clamp" => Func::Clamp,
            "min" => Func::Min,
            _ => Func::Max,
        };
        if f == Func::Exp {
            if let Some(u) = ts[0].ty.unit()
                && !u.is_dimensionless()
            {
                let desc = ts[0].ty.describe();
                let inv = u.inverse();
                self.sink
                    .error(
                        "E0302",
                        ts[0].span,
                        format!("`exp` needs a plain number, but this is {desc}"),
                    )
                    .label(desc.clone())
                    .hint(format!(
                        "multiply by a rate in {inv} first, e.g. `exp(k * x)` with \
                         `param k = 0.2 {}`",
                        if inv.to_string().starts_with("1/") {
                            inv.to_string()[1..].to_string()
                        } else {
                            inv.to_string()
                        }
                    ));
                return TExpr::error(span);
            }
            return TExpr::new(Ex::Call(f, ts), Ty::Num(Unit::DIMENSIONLESS), span);
        }
        if f == Func::Abs {
            let ty = ts[0].ty;
            return TExpr::new(Ex::Call(f, ts), ty, span);
        }
        // min, max, clamp: one unit for all.
        let mut ty = ts[0].ty;
        for t in &ts[1..] {
            match unify(ty, t.ty) {
                Some(u) => ty = u,
                None => {
                    self.sink
                        .error(
                            "E0301",
                            t.span,
                            format!(
                                "unit mismatch: the arguments of `{name}` must share a unit; \
                                 this is {}, the first is {}",
                                t.ty.describe(),
                                ts[0].ty.describe()
                            ),
                        )
                        .label(t.ty.describe());
                    return TExpr::error(span);
                }
            }
        }
        TExpr::new(Ex::Call(f, ts), ty, span)
    }

    fn decay(&mut self, func: &Ident, args: &[ast::Arg], span: Span) -> TExpr {
        const USAGE: &str = "write `decay(value, above: threshold, rate: k)` (1 up to the \
                             threshold, exp(-k * excess) beyond) or `decay(value, below: \
                             threshold, rate: k)`";
        let mut x: Option<TExpr> = None;
        let mut th: Option<(bool, TExpr)> = None;
        let mut rate: Option<TExpr> = None;
        let mut ok = true;
        for a in args {
            let t = self.expr(&a.value);
            match &a.name {
                None if x.is_none() && th.is_none() && rate.is_none() => x = Some(t),
                None => {
                    self.sink
                        .error(
                            "E0203",
                            a.value.span,
                            "`decay` takes one value, then named arguments",
                        )
                        .label("unnamed argument")
                        .hint(USAGE);
                    ok = false;
                }
                Some(n) => match n.name.as_str() {
                    "above" | "below" if th.is_none() => th = Some((n.name == "below", t)),
                    "rate" if rate.is_none() => rate = Some(t),
                    "above" | "below" | "rate" => {
                        self.sink
                            .error(
                                "E0203",
                                n.span,
                                format!("`decay` is given `{}` twice", n.name),
                            )
                            .label("repeated")
                            .hint(USAGE);
                        ok = false;
                    }
                    other => {
                        let hint =
                            reasonable_base::text::did_you_mean(other, ["above", "below", "rate"])
                                .map(|h| format!("{h} {USAGE}"))
                                .unwrap_or_else(|| USAGE.to_string());
                        self.sink
                            .error(
                                "E0203",
                                n.span,
                                format!("`decay` has no argument named `{other}`"),
                            )
                            .label("unknown argument")
                            .hint(hint);
                        ok = false;
                    }
                },
            }
        }
        let (Some(x), Some((below, th)), Some(rate)) = (x, th, rate) else {
            if ok {
                self.sink
                    .error(
                        "E0203",
                        func.span,
                        "`decay` needs a value, a threshold (`above:` or `below:`) and a `rate:`",
                    )
                    .label("incomplete")
                    .hint(USAGE);
            }
            return TExpr::error(span);
        };
        for t in [&x, &th, &rate] {
            ok &= self.want_num(t, "`decay` takes numbers");
        }
        if !ok {
            return TExpr::error(span);
        }
        let side = if below { "below" } else { "above" };
        if unify(x.ty, th.ty).is_none() {
            self.sink
                .error(
                    "E0301",
                    th.span,
                    format!(
                        "unit mismatch: the threshold of `decay` must have the unit of its value \
                         ({}), found {}",
                        x.ty.describe(),
                        th.ty.describe()
                    ),
                )
                .label(format!("`{side}:` is {}", th.ty.describe()));
            return TExpr::error(span);
        }
        let xu = x.ty.unit().unwrap_or(Unit::DIMENSIONLESS);
        let want = xu.inverse();
        let ru = rate.ty.unit().unwrap_or(Unit::DIMENSIONLESS);
        if rate.ty != Ty::Zero && ru != want {
            self.sink
                .error(
                    "E0305",
                    rate.span,
                    format!(
                        "the rate of `decay` must be in {want} (the inverse of the value's unit, \
                         {}), found {}",
                        x.ty.describe(),
                        rate.ty.describe()
                    ),
                )
                .label(rate.ty.describe())
                .hint(format!(
                    "rate × excess must be a plain number; declare e.g. `param k = 0.2 {}`",
                    if want.to_string().starts_with("1/") {
                        want.to_string()[1..].to_string()
                    } else {
                        want.to_string()
                    }
                ));
            return TExpr::error(span);
        }
        if let Some(k) = rate.const_value(&self.param_val)
            && k < 0.0
        {
            self.sink
                .error(
                    "E0306",
                    rate.span,
                    format!(
                        "the rate of `decay` is negative ({}): the term would grow above 1",
                        units::format_number(k, None)
                    ),
                )
                .label("negative rate")
                .hint(format!(
                    "use a positive rate; to penalise the other side use `{}:`",
                    if below { "above" } else { "below" }
                ));
            return TExpr::error(span);
        }
        TExpr::new(
            Ex::Decay {
                below,
                x: Box::new(x),
                threshold: Box::new(th),
                rate: Box::new(rate),
            },
            Ty::Num(Unit::DIMENSIONLESS),
            span,
        )
    }

    // ---- explanation templates ----------------------------------------------------------

    fn template(&mut self, text: &ast::Text, params: &[Option<IrParam>]) -> Vec<Piece> {
        let s = text.value.as_str();
        let mut pieces = Vec::new();
        let mut lit = String::new();
        let mut i = 0;
        let bytes = s.as_bytes();
        while i < bytes.len() {
            let c = bytes[i];
            if c == b'{' && bytes.get(i + 1) == Some(&b'{') {
                lit.push('{');
                i += 2;
                continue;
            }
            if c == b'}' && bytes.get(i + 1) == Some(&b'}') {
                lit.push('}');
                i += 2;
                continue;
            }
            if c == b'}' {
                self.sink
                    .error(
                        "E0401",
                        text.sub_span(i, i + 1),
                        "unmatched `}` in an explanation",
                    )
                    .label("no `{` before it")
                    .hint("write `}}` for a literal brace");
                i += 1;
                continue;
            }
            if c != b'{' {
                let ch_len = s[i..].chars().next().map_or(1, char::len_utf8);
                lit.push_str(&s[i..i + ch_len]);
                i += ch_len;
                continue;
            }
            let Some(close) = s[i + 1..].find('}').map(|k| i + 1 + k) else {
                self.sink
                    .error(
                        "E0401",
                        text.sub_span(i, i + 1),
                        "unclosed `{` in an explanation",
                    )
                    .label("placeholder starts here")
                    .hint("write `{name}` to insert a value, `{{` for a literal brace");
                break;
            };
            let inner = &s[i + 1..close];
            let span = text.sub_span(i, close + 1);
            if !lit.is_empty() {
                pieces.push(Piece::Text(std::mem::take(&mut lit)));
            }
            if let Some(p) = self.placeholder(inner, span, params) {
                pieces.push(p);
            }
            i = close + 1;
        }
        if !lit.is_empty() {
            pieces.push(Piece::Text(lit));
        }
        pieces
    }

    fn placeholder(
        &mut self,
        inner: &str,
        span: Span,
        params: &[Option<IrParam>],
    ) -> Option<Piece> {
        let (name, spec) = match inner.split_once(':') {
            Some((n, s)) => (n.trim(), Some(s.trim())),
            None => (inner.trim(), None),
        };
        let (what, ty, mut display) = if let Some(&(d, _)) = self.decls.get(name) {
            self.used.insert(d);
            match d {
                Decl::Param(i) => (
                    ValueRef::Sym(Sym::Param(i)),
                    self.param_ty.get(i).copied().unwrap_or(Ty::Error),
                    params
                        .get(i)
                        .and_then(|p| p.as_ref())
                        .and_then(|p| p.display.clone()),
                ),
                Decl::Let(i) => (
                    ValueRef::Sym(Sym::Let(i)),
                    self.let_ty.get(i).copied().unwrap_or(Ty::Error),
                    None,
                ),
                Decl::Acc(i) => (ValueRef::Sym(Sym::Acc(i)), Ty::Num(Unit::SECOND), None),
                Decl::Term(i) => (ValueRef::Term(i), Ty::Num(Unit::DIMENSIONLESS), None),
            }
        } else if let Some(id) = self.vocab.id(name) {
            let ty = match self.vocab.spec(id).map(|s| s.ty) {
                Some(ValueType::Bool) => Ty::Bool,
                Some(ValueType::Number(u)) => Ty::Num(u),
                None => Ty::Error,
            };
            (ValueRef::Sym(Sym::Signal(id)), ty, None)
        } else {
            let candidates: Vec<&str> = self
                .decls
                .keys()
                .map(String::as_str)
                .chain(self.vocab.names())
                .collect();
            let hint = if name.is_empty() {
                Some("write a name between the braces, e.g. `{t_behind}`".to_string())
            } else {
                reasonable_base::text::did_you_mean(name, candidates.iter().copied())
            };
            self.sink
                .error(
                    "E0401",
                    span,
                    format!("unknown name `{name}` in an explanation"),
                )
                .label("not a signal, parameter, let, timer or term of this stakeholder")
                .maybe_hint(hint);
            return None;
        };
        let mut decimals = None;
        if let Some(spec) = spec {
            let mut rest = spec;
            if let Some(r) = rest.strip_prefix('.') {
                let n = r.find(|c: char| !c.is_ascii_digit()).unwrap_or(r.len());
                match r[..n].parse::<usize>() {
                    Ok(d) if d <= 9 => decimals = Some(d),
                    _ => {
                        self.sink
                            .error(
                                "E0401",
                                span,
                                "a precision is written `.N` with N from 0 to 9",
                            )
                            .label("bad precision")
                            .hint("e.g. `{t_behind:.1}` or `{ego_speed:.0 km/h}`");
                        return None;
                    }
                }
                rest = r[n..].trim_start();
            }
            if !rest.is_empty() {
                match units::parse_unit(rest) {
                    Ok(p) if ty.unit() == Some(p.unit) => {
                        display = Some(DisplayUnit {
                            label: rest.to_string(),
                            scale: p.scale,
                        })
                    }
                    Ok(p) => {
                        self.sink
                            .error(
                                "E0401",
                                span,
                                format!(
                                    "`{name}` is {}, it cannot be shown in {rest} ({})",
                                    ty.describe(),
                                    p.unit.describe()
                                ),
                            )
                            .label("unit mismatch");
                        return None;
                    }
                    Err(e) => {
                        self.sink
                            .error("E0401", span, format!("{} in an explanation", e.message))
                            .label("bad unit")
                            .maybe_hint(e.hint);
                        return None;
                    }
                }
            }
        }
        Some(Piece::Value {
            what,
            ty,
            decimals,
            display,
        })
    }

    // ---- the score line -----------------------------------------------------------------

    fn score_line(
        &mut self,
        score: Option<(&Ident, &[ast::ScoreArg], Span)>,
        terms: &[TermAst<'_>],
        decl: &ast::StakeholderDecl,
    ) -> (CombinationRule, Vec<f64>) {
        let mut weights = vec![1.0; terms.len()];
        if terms.is_empty() {
            self.sink
                .error(
                    "E0106",
                    decl.header_span,
                    format!("stakeholder `{}` has no reason terms", self.stakeholder),
                )
                .label("no `reason` in this block")
                .hint("add one, e.g. `reason comfort \"comfort\" = decay(t_close, above: t_th, rate: k)`");
            return (CombinationRule::Product, weights);
        }
        let term_list = terms
            .iter()
            .map(|t| t.name.name.as_str())
            .collect::<Vec<_>>()
            .join(", ");
        let Some((rule_id, args, _span)) = score else {
            self.sink
                .error(
                    "E0105",
                    decl.header_span,
                    format!("stakeholder `{}` has no `score` line", self.stakeholder),
                )
                .label("how do its terms combine?")
                .hint(format!("add e.g. `score = product({term_list})`"));
            return (CombinationRule::Product, weights);
        };
        let rule = match rule_id.name.as_str() {
            "product" => Some(CombinationRule::Product),
            "min" => Some(CombinationRule::Min),
            "geomean" => Some(CombinationRule::GeometricMean),
            "mean" => Some(CombinationRule::ArithmeticMean),
            other => {
                let hint = reasonable_base::text::did_you_mean(other, RULES.iter().copied())
                    .map(|h| format!("{h} The rules are: product, min, geomean, mean"))
                    .unwrap_or_else(|| "the rules are: product, min, geomean, mean".to_string());
                self.sink
                    .error(
                        "E0109",
                        rule_id.span,
                        format!("unknown combination rule `{other}`"),
                    )
                    .label("not a rule")
                    .hint(hint);
                None
            }
        };
        let weighted = matches!(
            rule,
            Some(CombinationRule::GeometricMean | CombinationRule::ArithmeticMean)
        );
        let mut listed = vec![false; terms.len()];
        for a in args {
            let idx = terms.iter().position(|t| t.name.name == a.term.name);
            match idx {
                Some(i) if listed[i] => {
                    self.sink
                        .error(
                            "E0108",
                            a.term.span,
                            format!("term `{}` is listed twice in the score", a.term.name),
                        )
                        .label("again")
                        .hint("list each term once; use a weight with `geomean` or `mean`");
                }
                Some(i) => {
                    listed[i] = true;
                    if let Some((w, wspan)) = a.weight {
                        if rule.is_some() && !weighted {
                            self.sink
                                .error(
                                    "E0110",
                                    wspan,
                                    format!("`{}` takes no weights", rule_id.name),
                                )
                                .label("weight")
                                .hint("weights apply to `geomean` and `mean`");
                        } else if !(w.is_finite() && w > 0.0) {
                            self.sink
                                .error(
                                    "E0110",
                                    wspan,
                                    format!(
                                        "a weight must be a positive number, found {}",
                                        units::format_number(w, None)
                                    ),
                                )
                                .label("not positive");
                        } else {
                            weights[i] = w;
                        }
                    }
                }
                None => {
                    let hint = match self.decls.get(&a.term.name) {
                        Some(&(d, _)) => Some(format!(
                            "`{}` is a {}; only `reason` terms are combined in the score",
                            a.term.name,
                            d.kind_name()
                        )),
                        None => reasonable_base::text::did_you_mean(
                            &a.term.name,
                            terms.iter().map(|t| t.name.name.as_str()),
                        ),
                    };
                    self.sink
                        .error(
                            "E0108",
                            a.term.span,
                            format!(
                                "unknown reason term `{}` in the score of `{}`",
                                a.term.name, self.stakeholder
                            ),
                        )
                        .label("not a term")
                        .maybe_hint(hint);
                }
            }
        }
        for (i, t) in terms.iter().enumerate() {
            if !listed[i] {
                self.sink
                    .error(
                        "E0107",
                        t.name.span,
                        format!("reason term `{}` is not used in the score", t.name.name),
                    )
                    .label("never combined")
                    .hint(format!(
                        "add it to the score, e.g. `score = {}({term_list})`, or remove it",
                        rule.map_or("product", CombinationRule::keyword)
                    ));
            }
        }
        let rule = rule.unwrap_or(CombinationRule::Product);
        if weighted {
            let total: f64 = weights.iter().sum();
            if total > 0.0 {
                for w in &mut weights {
                    *w /= total;
                }
            }
        }
        (rule, weights)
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

/// "write the unit" when `e` is a bare number next to a quantity with a unit.
fn literal_hint(e: &ast::Expr, other: Ty) -> Option<String> {
    let ExprKind::Number { value, unit: None } = &e.kind else {
        return None;
    };
    let u = other.unit()?;
    if u.is_dimensionless() {
        return None;
    }
    Some(format!(
        "give the number a unit: `{} {u}`",
        units::format_number(*value, None)
    ))
}

/// The common type of two operands of `+`, `-`, a comparison or `if`'s branches.
fn unify(a: Ty, b: Ty) -> Option<Ty> {
    match (a, b) {
        (Ty::Error, _) | (_, Ty::Error) => Some(Ty::Error),
        (Ty::Zero, Ty::Zero) => Some(Ty::Zero),
        (Ty::Zero, Ty::Num(u)) | (Ty::Num(u), Ty::Zero) => Some(Ty::Num(u)),
        (Ty::Num(x), Ty::Num(y)) if x == y => Some(Ty::Num(x)),
        (Ty::Bool, Ty::Bool) => Some(Ty::Bool),
        _ => None,
    }
}

fn sorted_decls(decls: &HashMap<String, (Decl, Span)>) -> Vec<(&String, &(Decl, Span))> {
    let mut v: Vec<_> = decls.iter().collect();
    v.sort_by_key(|(_, (_, s))| s.start);
    v
}

/// Every name an expression mentions (not function names or named-argument labels).
fn collect_names(e: &ast::Expr, out: &mut Vec<String>) {
    match &e.kind {
        ExprKind::Number { .. } | ExprKind::Bool(_) => {}
        ExprKind::Name(n) => out.push(n.clone()),
        ExprKind::Call { args, .. } => {
            for a in args {
                collect_names(&a.value, out);
            }
        }
        ExprKind::Neg { operand, .. } | ExprKind::Not { operand, .. } => {
            collect_names(operand, out)
        }
        ExprKind::Paren(inner) => collect_names(inner, out),
        ExprKind::Arith { first, rest } => {
            collect_names(first, out);
            for (_, _, x) in rest {
                collect_names(x, out);
            }
        }
        ExprKind::Compare { lhs, rhs, .. } => {
            collect_names(lhs, out);
            collect_names(rhs, out);
        }
        ExprKind::Logic { operands, .. } => {
            for o in operands {
                collect_names(o, out);
            }
        }
        ExprKind::If {
            cond,
            then,
            otherwise,
        } => {
            collect_names(cond, out);
            collect_names(then, out);
            collect_names(otherwise, out);
        }
    }
}

/// Kahn's algorithm, lowest index first among the ready nodes (deterministic). `adj[n]` lists
/// what `n` depends on. Returns the order and the nodes left over (on or behind a cycle).
fn topo_order(adj: &[Vec<usize>]) -> (Vec<usize>, Vec<usize>) {
    let n = adj.len();
    let mut pending: Vec<usize> = adj.iter().map(Vec::len).collect();
    let mut dependents: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (node, deps) in adj.iter().enumerate() {
        for &d in deps {
            dependents[d].push(node);
        }
    }
    let mut ready: BTreeSet<usize> = (0..n).filter(|&i| pending[i] == 0).collect();
    let mut order = Vec::with_capacity(n);
    while let Some(node) = ready.pop_first() {
        order.push(node);
        for &m in &dependents[node] {
            pending[m] -= 1;
            if pending[m] == 0 {
                ready.insert(m);
            }
        }
    }
    let left = (0..n).filter(|&i| pending[i] > 0).collect();
    (order, left)
}

/// Tarjan's strongly connected components over the nodes in `in_set`, iteratively (a chain
/// of thousands of definitions must not exhaust the stack).
fn strongly_connected(adj: &[Vec<usize>], in_set: &[bool]) -> Vec<Vec<usize>> {
    let n = adj.len();
    let mut index = vec![usize::MAX; n];
    let mut low = vec![0; n];
    let mut on_stack = vec![false; n];
    let mut stack = Vec::new();
    let mut out = Vec::new();
    let mut next = 0;
    for root in 0..n {
        if !in_set[root] || index[root] != usize::MAX {
            continue;
        }
        // (node, position in its adjacency list)
        let mut work = vec![(root, 0usize)];
        index[root] = next;
        low[root] = next;
        next += 1;
        stack.push(root);
        on_stack[root] = true;
        while let Some(&mut (v, ref mut pos)) = work.last_mut() {
            if *pos < adj[v].len() {
                let w = adj[v][*pos];
                *pos += 1;
                if !in_set[w] {
                    continue;
                }
                if index[w] == usize::MAX {
                    index[w] = next;
                    low[w] = next;
                    next += 1;
                    stack.push(w);
                    on_stack[w] = true;
                    work.push((w, 0));
                } else if on_stack[w] {
                    low[v] = low[v].min(index[w]);
                }
            } else {
                work.pop();
                if let Some(&(parent, _)) = work.last() {
                    low[parent] = low[parent].min(low[v]);
                }
                if low[v] == index[v] {
                    let mut comp = Vec::new();
                    while let Some(w) = stack.pop() {
                        on_stack[w] = false;
                        comp.push(w);
                        if w == v {
                            break;
                        }
                    }
                    comp.sort_unstable();
                    out.push(comp);
                }
            }
        }
    }
    out.sort();
    out
}

/// A shortest cycle through `start` inside one component: start → ... → start.
fn cycle_path(adj: &[Vec<usize>], comp: &[usize], start: usize) -> Vec<usize> {
    let in_comp = |x: usize| comp.binary_search(&x).is_ok();
    let mut parent: HashMap<usize, usize> = HashMap::new();
    let mut queue = VecDeque::from([start]);
    while let Some(v) = queue.pop_front() {
        for &w in &adj[v] {
            if !in_comp(w) {
                continue;
            }
            if w == start {
                // Walk the BFS parents back from v to start, then turn it around.
                let mut path = Vec::new();
                let mut cur = v;
                while cur != start {
                    path.push(cur);
                    cur = parent.get(&cur).copied().unwrap_or(start);
                }
                path.push(start);
                path.reverse();
                path.push(start);
                return path;
            }
            if let std::collections::hash_map::Entry::Vacant(e) = parent.entry(w) {
                e.insert(v);
                queue.push_back(w);
            }
        }
    }
    vec![start, start]
}

/// Lets and timers in an order where each comes after what it reads. Lets are already
/// acyclic and timer conditions read no timers, so this always succeeds.
fn eval_order(lets: &[IrLet], accs: &[IrAcc]) -> Vec<Node> {
    let nl = lets.len();
    let mut adj: Vec<Vec<usize>> = Vec::with_capacity(nl + accs.len());
    let deps_of = |e: &TExpr| {
        let mut d = Vec::new();
        e.visit_syms(&mut |s| match s {
            Sym::Let(i) => d.push(i),
            Sym::Acc(j) => d.push(nl + j),
            _ => {}
        });
        d.sort_unstable();
        d.dedup();
        d
    };
    for l in lets {
        adj.push(deps_of(&l.expr));
    }
    for a in accs {
        adj.push(deps_of(&a.cond));
    }
    let (order, _) = topo_order(&adj);
    order
        .into_iter()
        .map(|n| {
            if n < nl {
                Node::Let(n)
            } else {
                Node::Acc(n - nl)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topo_and_cycles() {
        // 0 <- 1 <- 2, and 3 <-> 4, 5 depends on 4.
        let adj = vec![vec![], vec![0], vec![1], vec![4], vec![3], vec![4]];
        let (order, left) = topo_order(&adj);
        assert_eq!(order, vec![0, 1, 2]);
        assert_eq!(left, vec![3, 4, 5]);
        let mut in_set = vec![false; 6];
        for l in left {
            in_set[l] = true;
        }
        let comps = strongly_connected(&adj, &in_set);
        assert!(comps.contains(&vec![3, 4]));
        assert!(comps.contains(&vec![5]));
        assert_eq!(cycle_path(&adj, &[3, 4], 3), vec![3, 4, 3]);
    }

    #[test]
    fn long_cycle_path_in_order() {
        // 0 -> 1 -> 2 -> 0 (each depends on the next).
        let adj = vec![vec![1], vec![2], vec![0]];
        assert_eq!(cycle_path(&adj, &[0, 1, 2], 0), vec![0, 1, 2, 0]);
    }

    #[test]
    fn deep_chain_does_not_overflow() {
        let n = 200_000;
        let mut adj: Vec<Vec<usize>> = (0..n).map(|i| vec![(i + 1) % n]).collect();
        adj[n - 1] = vec![0];
        let in_set = vec![true; n];
        let comps = strongly_connected(&adj, &in_set);
        assert_eq!(comps.len(), 1);
        assert_eq!(comps[0].len(), n);
    }
}
