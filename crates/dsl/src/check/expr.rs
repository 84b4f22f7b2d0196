//! Expressions: literals with units, names (what a declaration may read), arithmetic with
//! dimensional analysis, comparisons, logic and `if`.

use super::*;

impl Checker<'_, '_, '_> {
    pub(super) fn expr(&mut self, e: &ast::Expr) -> TExpr {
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

    pub(super) fn number(&mut self, value: f64, unit: Option<&ast::UnitText>, span: Span) -> TExpr {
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

    pub(super) fn name(&mut self, n: &str, span: Span) -> TExpr {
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
                    if self.let_reads_agent.get(i).copied().unwrap_or(false) {
                        if self.in_aggregate {
                            return self.bound_value_in_aggregate(n, "let", span);
                        }
                        self.reads_agent = true;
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
                Decl::Acc(_) if self.in_aggregate && self.mode != Mode::Param => {
                    self.bound_value_in_aggregate(n, "timer", span)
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
            let spec = self.vocab.spec(id);
            if spec.is_some_and(|s| s.scope == SignalScope::Agent) && !self.in_aggregate {
                if !self.bound {
                    return self.agent_signal_outside(n, span);
                }
                self.reads_agent = true;
            }
            let ty = match spec.map(|s| s.ty) {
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
        if let Some(whose) = self.others.whose(n, &self.stakeholder) {
            self.sink
                .error("E0209", span, whose)
                .label(format!("not a name of `{}`", self.stakeholder))
                .hint(format!(
                    "a stakeholder reads only its own names and the signals; to use the same \
                     quantity in `{}`, declare it there too",
                    self.stakeholder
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
        let synonym = words::signal_synonym(n)
            .filter(|s| self.vocab.id(s).is_some())
            .map(|s| format!("did you mean `{s}`?"));
        let hint = synonym
            .or_else(|| reasonable_base::text::did_you_mean(n, candidates.iter().copied()))
            .or_else(|| {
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

    pub(super) fn not_constant(&mut self, n: &str, what: &str, span: Span) -> TExpr {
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

    pub(super) fn want_num(&mut self, t: &TExpr, context: &str) -> bool {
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

    pub(super) fn want_bool(&mut self, t: &TExpr, context: &str) -> bool {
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

    pub(super) fn arith(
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

    pub(super) fn compare(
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
}

/// "write the unit" when `e` is a bare number next to a quantity with a unit.
pub(super) fn literal_hint(e: &ast::Expr, other: Ty) -> Option<String> {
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
pub(super) fn unify(a: Ty, b: Ty) -> Option<Ty> {
    match (a, b) {
        (Ty::Error, _) | (_, Ty::Error) => Some(Ty::Error),
        (Ty::Zero, Ty::Zero) => Some(Ty::Zero),
        (Ty::Zero, Ty::Num(u)) | (Ty::Num(u), Ty::Zero) => Some(Ty::Num(u)),
        (Ty::Num(x), Ty::Num(y)) if x == y => Some(Ty::Num(x)),
        (Ty::Bool, Ty::Bool) => Some(Ty::Bool),
        _ => None,
    }
}
