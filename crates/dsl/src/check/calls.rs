//! Calls of the built-in functions (`exp`, `abs`, `min`, `max`, `clamp`, `sqrt`, `ln`, `pow`,
//! `tan`, `sigmoid`) with their units, and `decay`, the paper's piecewise exponential.

use super::*;

impl Checker<'_, '_, '_> {
    pub(super) fn call(&mut self, func: &Ident, args: &[ast::Arg], span: Span) -> TExpr {
        let name = func.name.as_str();
        if Self::is_aggregate(name, args) {
            return self.aggregate(func, args, span);
        }
        let Some(word) = words::function(name) else {
            for a in args {
                self.expr(&a.value);
            }
            let hint = if self.decls.contains_key(name) || self.vocab.id(name).is_some() {
                Some(format!(
                    "`{name}` is a value, not a function; to multiply write `{name} * (...)`"
                ))
            } else {
                reasonable_base::text::did_you_mean(name, words::function_names())
                    .map(|h| format!("{h} The functions are: {}", function_list()))
            }
            .or_else(|| Some(format!("the functions are: {}", function_list())));
            self.sink
                .error("E0202", func.span, format!("unknown function `{name}`"))
                .label("not a function")
                .maybe_hint(hint);
            return TExpr::error(span);
        };
        if name == "decay" {
            return self.decay(func, args, span);
        }
        // Said once, at the helper: what it is given cannot make it a constant.
        if word.func.is_some_and(Func::is_stateful) && self.mode == Mode::Param {
            return self.not_constant(name, "a helper that remembers earlier steps", func.span);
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
            // `previous` of a condition is useful ("was it behind at the last step?").
            if word.func == Some(Func::Previous) {
                ok &= t.ty != Ty::Error;
            } else {
                ok &= self.want_num(&t, &format!("`{name}` takes numbers"));
            }
            ts.push(t);
        }
        let (min_args, max_args, usage) = (word.min_args, word.max_args, word.usage);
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
        let Some(f) = word.func else {
            // Only `decay` has none, and it returned above.
            return TExpr::error(span);
        };
        match f {
            Func::Exp | Func::Ln | Func::Sigmoid => return self.plain_call(f, name, ts, span),
            Func::Previous | Func::Highest | Func::Lowest => {
                let ty = ts[0].ty;
                return TExpr::new(Ex::Call(f, ts), ty, span);
            }
            Func::Rate => {
                let ty = match ts[0].ty {
                    Ty::Num(u) => Ty::Num(u / Unit::SECOND),
                    other => other,
                };
                return TExpr::new(Ex::Call(f, ts), ty, span);
            }
            Func::Abs => {
                let ty = ts[0].ty;
                return TExpr::new(Ex::Call(f, ts), ty, span);
            }
            Func::Sqrt => return self.sqrt(ts, span),
            Func::Tan => {
                if let Some(u) = ts[0].ty.unit()
                    && !(u.is_dimensionless() || u == Unit::RADIAN)
                {
                    let desc = ts[0].ty.describe();
                    self.sink
                        .error(
                            "E0302",
                            ts[0].span,
                            format!("`tan` needs an angle or a plain number, but this is {desc}"),
                        )
                        .label(desc)
                        .hint("e.g. `tan(ego_steer)` or `tan(10 deg)`");
                    return TExpr::error(span);
                }
                return TExpr::new(Ex::Call(f, ts), Ty::Num(Unit::DIMENSIONLESS), span);
            }
            Func::Pow => return self.pow(ts, span),
            Func::Min | Func::Max | Func::Clamp => {}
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

    /// `exp`, `ln`, `sigmoid`: a plain number in, a plain number out.
    fn plain_call(&mut self, f: Func, name: &str, ts: Vec<TExpr>, span: Span) -> TExpr {
        if let Some(u) = ts[0].ty.unit()
            && !u.is_dimensionless()
        {
            let desc = ts[0].ty.describe();
            let inv = u.inverse();
            let hint = if f == Func::Ln {
                // A logarithm of a quantity needs a reference of the same unit, not a rate.
                format!(
                    "divide by a reference value first, e.g. `ln(x / x_ref)` with `param x_ref \
                     = 1 {u}`"
                )
            } else {
                format!(
                    "multiply by a rate in {inv} first, e.g. `{name}(k * x)` with `param k = \
                     0.2 {}`",
                    strip_one(&inv.to_string())
                )
            };
            self.sink
                .error(
                    "E0302",
                    ts[0].span,
                    format!("`{name}` needs a plain number, but this is {desc}"),
                )
                .label(desc.clone())
                .hint(hint);
            return TExpr::error(span);
        }
        TExpr::new(Ex::Call(f, ts), Ty::Num(Unit::DIMENSIONLESS), span)
    }

    /// `sqrt`: half of every exponent of the unit, so only even ones have a root.
    fn sqrt(&mut self, ts: Vec<TExpr>, span: Span) -> TExpr {
        let ty = match ts[0].ty {
            Ty::Num(u) => match u.sqrt() {
                Some(root) => Ty::Num(root),
                None => {
                    let desc = ts[0].ty.describe();
                    self.sink
                        .error(
                            "E0307",
                            ts[0].span,
                            format!("`sqrt` needs a unit with even exponents, but this is {desc}"),
                        )
                        .label(desc)
                        .hint(format!(
                            "only a unit with even exponents has a square root (`sqrt(4 m²)` is \
                             2 m, `sqrt(v * v)` a speed); for {u}, divide by a reference first, \
                             e.g. `sqrt(x / (1 {u}))`"
                        ));
                    return TExpr::error(span);
                }
            },
            other => other,
        };
        TExpr::new(Ex::Call(Func::Sqrt, ts), ty, span)
    }

    /// `pow(x, p)`: `p` a constant plain number; a whole number when `x` has a unit, which the
    /// result has to the `p`.
    fn pow(&mut self, ts: Vec<TExpr>, span: Span) -> TExpr {
        let (x, p) = (&ts[0], &ts[1]);
        if let Some(pu) = p.ty.unit()
            && !pu.is_dimensionless()
        {
            self.sink
                .error(
                    "E0308",
                    p.span,
                    format!(
                        "the exponent of `pow` must be a plain number, found {}",
                        p.ty.describe()
                    ),
                )
                .label(p.ty.describe())
                .hint("write `pow(x, 2)`; the exponent has no unit");
            return TExpr::error(span);
        }
        let Some(pv) = p.const_value(&self.param_val) else {
            self.sink
                .error("E0308", p.span, "the exponent of `pow` must be a constant")
                .label("changes from step to step")
                .hint(
                    "use a number or a `param`, so that the unit of the result is known; for a \
                     plain number x, `exp(p * ln(x))` takes any exponent",
                );
            return TExpr::error(span);
        };
        let xu = x.ty.unit().unwrap_or(Unit::DIMENSIONLESS);
        if xu.is_dimensionless() {
            return TExpr::new(Ex::Call(Func::Pow, ts), Ty::Num(Unit::DIMENSIONLESS), span);
        }
        // Exponents of units are small whole numbers; a bigger power is not a unit anyone means.
        let whole = pv.fract() == 0.0 && pv.abs() <= 32.0;
        if !whole {
            let desc = x.ty.describe();
            self.sink
                .error(
                    "E0308",
                    p.span,
                    format!(
                        "`pow` of {desc} needs a whole-number exponent, found {}",
                        units::format_number(pv, None)
                    ),
                )
                .label("not a whole number")
                .hint(format!(
                    "a fractional power of {xu} has no unit; divide by a reference first, e.g. \
                     `pow(x / (1 {xu}), {})`, or use `sqrt` for a square root",
                    units::format_number(pv, None)
                ));
            return TExpr::error(span);
        }
        let ty = if x.ty == Ty::Zero {
            Ty::Zero
        } else {
            // `whole` bounds it to [-32, 32].
            Ty::Num(xu.pow(pv as i16))
        };
        TExpr::new(Ex::Call(Func::Pow, ts), ty, span)
    }

    pub(super) fn decay(&mut self, func: &Ident, args: &[ast::Arg], span: Span) -> TExpr {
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
}

/// "1/s" → "/s", for a `param k = 0.2 /s` hint.
fn strip_one(unit: &str) -> &str {
    unit.strip_prefix('1').unwrap_or(unit)
}

/// "exp, abs, min, max, clamp, ..., decay".
fn function_list() -> String {
    words::function_names().collect::<Vec<_>>().join(", ")
}
