//! Range warnings: interval arithmetic over the signal ranges in the vocabulary, narrowed in
//! each branch of an `if` by its condition, flags reason terms that can leave [0, 1] (the
//! paper's printed VRU safety formula `1 / exp(k2 * (d - d_th))` for `d <= d_th` is one).
//!
//! Sound but not exact: a flagged term may in fact stay in range (intervals forget how
//! operands are related), an unflagged one never leaves it, NaN aside (NaN becomes 0 at run
//! time). Work is bounded: lets are re-derived under narrowed conditions at most
//! [`LET_DEPTH`] deep and within [`BUDGET`] node visits; past that the un-narrowed (wider)
//! interval is used, which is still sound.

use std::collections::HashMap;

use crate::ast::{ArithOp, CmpOp, LogicOp, Span};
use crate::diag::DiagSink;
use crate::ir::*;
use crate::vocab::Vocabulary;
use crate::{ops, units};

const LET_DEPTH: usize = 16;
const BUDGET: usize = 200_000;
/// Rounding slack when comparing against 0 and 1.
const EPS: f64 = 1e-9;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Iv {
    pub lo: f64,
    pub hi: f64,
}

impl Iv {
    fn new(lo: f64, hi: f64) -> Iv {
        // NaN bounds (∞ - ∞, 0 · ∞ in exotic spots) widen to the whole line.
        Iv {
            lo: if lo.is_nan() { f64::NEG_INFINITY } else { lo },
            hi: if hi.is_nan() { f64::INFINITY } else { hi },
        }
    }

    fn point(v: f64) -> Iv {
        Iv::new(v, v)
    }

    const BOOL: Iv = Iv { lo: 0.0, hi: 1.0 };

    fn union(self, o: Iv) -> Iv {
        Iv::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }

    fn intersect(self, o: Iv) -> Option<Iv> {
        let lo = self.lo.max(o.lo);
        let hi = self.hi.min(o.hi);
        (lo <= hi).then_some(Iv { lo, hi })
    }
}

fn mul_end(a: f64, b: f64) -> f64 {
    // 0 · ∞ = 0 at interval endpoints.
    if a == 0.0 || b == 0.0 { 0.0 } else { a * b }
}

fn mul(a: Iv, b: Iv) -> Iv {
    let c = [
        mul_end(a.lo, b.lo),
        mul_end(a.lo, b.hi),
        mul_end(a.hi, b.lo),
        mul_end(a.hi, b.hi),
    ];
    Iv::new(
        c.iter().copied().fold(f64::INFINITY, f64::min),
        c.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    )
}

fn arith(op: ArithOp, a: Iv, b: Iv) -> Iv {
    match op {
        ArithOp::Add => Iv::new(a.lo + b.lo, a.hi + b.hi),
        ArithOp::Sub => Iv::new(a.lo - b.hi, a.hi - b.lo),
        ArithOp::Mul => mul(a, b),
        ArithOp::Div => {
            if b.lo <= 0.0 && b.hi >= 0.0 {
                Iv::new(f64::NEG_INFINITY, f64::INFINITY)
            } else {
                mul(a, Iv::new(1.0 / b.hi, 1.0 / b.lo))
            }
        }
    }
}

/// `x^p` for a constant `p` (a point; anything wider is not bounded here).
fn pow(x: Iv, p: Iv) -> Iv {
    let whole_line = Iv::new(f64::NEG_INFINITY, f64::INFINITY);
    if p.lo != p.hi {
        return whole_line;
    }
    let p = p.lo;
    if p == 0.0 {
        return Iv::point(1.0);
    }
    let whole = p.fract() == 0.0;
    // A fractional power is NaN below 0: keep the part in the domain.
    let x = if whole {
        x
    } else {
        Iv::new(x.lo.max(0.0), x.hi.max(0.0))
    };
    let (a, b) = (x.lo.powf(p), x.hi.powf(p));
    let ends = Iv::new(a.min(b), a.max(b));
    let straddles = x.lo < 0.0 && x.hi > 0.0;
    if p > 0.0 {
        // Monotone on each side of 0; an even power dips to 0 in between.
        return if straddles {
            ends.union(Iv::point(0.0))
        } else {
            ends
        };
    }
    // A negative power has a pole at 0 (and -0.0 gives -∞ for odd powers).
    if x.lo <= 0.0 && x.hi >= 0.0 {
        let even = whole && (p / 2.0).fract() == 0.0;
        return if even || !whole {
            Iv::new(0.0, f64::INFINITY)
        } else {
            whole_line
        };
    }
    ends
}

/// `tan` is increasing between its poles at π/2 + kπ; an interval that reaches one is
/// unbounded.
fn tan(x: Iv) -> Iv {
    use std::f64::consts::{FRAC_PI_2, PI};
    let whole_line = Iv::new(f64::NEG_INFINITY, f64::INFINITY);
    if !(x.lo.is_finite() && x.hi.is_finite()) || x.hi - x.lo >= PI {
        return whole_line;
    }
    let next_pole = FRAC_PI_2 + ((x.lo - FRAC_PI_2) / PI).ceil() * PI;
    // A margin for the rounding of π: near a pole, say unbounded rather than guess.
    if next_pole <= x.hi + 1e-9 || (x.lo - next_pole + PI).abs() < 1e-9 {
        return whole_line;
    }
    Iv::new(x.lo.tan(), x.hi.tan())
}

fn compare(op: CmpOp, a: Iv, b: Iv) -> Iv {
    let (t, f) = match op {
        CmpOp::Lt => (a.hi < b.lo, a.lo >= b.hi),
        CmpOp::Le => (a.hi <= b.lo, a.lo > b.hi),
        CmpOp::Gt => (a.lo > b.hi, a.hi <= b.lo),
        CmpOp::Ge => (a.lo >= b.hi, a.hi < b.lo),
        CmpOp::Eq => (
            a.lo == a.hi && b.lo == b.hi && a.lo == b.lo,
            a.hi < b.lo || b.hi < a.lo,
        ),
        CmpOp::Ne => (
            a.hi < b.lo || b.hi < a.lo,
            a.lo == a.hi && b.lo == b.hi && a.lo == b.lo,
        ),
    };
    if t {
        Iv::point(1.0)
    } else if f {
        Iv::point(0.0)
    } else {
        Iv::BOOL
    }
}

fn negate(op: CmpOp) -> CmpOp {
    match op {
        CmpOp::Lt => CmpOp::Ge,
        CmpOp::Le => CmpOp::Gt,
        CmpOp::Gt => CmpOp::Le,
        CmpOp::Ge => CmpOp::Lt,
        CmpOp::Eq => CmpOp::Ne,
        CmpOp::Ne => CmpOp::Eq,
    }
}

/// `a op b` seen from `b`: `b mirror(op) a`.
fn mirror(op: CmpOp) -> CmpOp {
    match op {
        CmpOp::Lt => CmpOp::Gt,
        CmpOp::Le => CmpOp::Ge,
        CmpOp::Gt => CmpOp::Lt,
        CmpOp::Ge => CmpOp::Le,
        other => other,
    }
}

/// Where `x` must lie for `x op other` to hold.
fn allowed(op: CmpOp, other: Iv) -> Option<Iv> {
    let inf = f64::INFINITY;
    // Strict comparisons leave the bound out (one float further), so that the guard in
    // `if v > 0 m/s then d / v else ...` is seen to keep the divisor off 0.
    match op {
        CmpOp::Lt => Some(Iv::new(-inf, other.hi.next_down())),
        CmpOp::Le => Some(Iv::new(-inf, other.hi)),
        CmpOp::Gt => Some(Iv::new(other.lo.next_up(), inf)),
        CmpOp::Ge => Some(Iv::new(other.lo, inf)),
        CmpOp::Eq => Some(other),
        CmpOp::Ne => None,
    }
}

struct Analyzer<'a> {
    st: &'a IrStakeholder,
    vocab: &'a Vocabulary,
    base_lets: Vec<Option<Iv>>,
    /// Narrowed symbols in the current branch (intersected with everything above).
    env: Vec<(Sym, Iv)>,
    memo: HashMap<usize, Option<Iv>>,
    budget: usize,
    let_depth: usize,
    /// Divisors whose range holds 0, where first seen (the widest context comes first).
    zero_divisors: Vec<(Span, Iv)>,
}

impl Analyzer<'_> {
    fn sym(&mut self, s: Sym) -> Option<Iv> {
        let base = match s {
            Sym::Signal(id) => self
                .vocab
                .spec(id)
                .map_or(Iv::new(f64::NEG_INFINITY, f64::INFINITY), |sp| {
                    Iv::new(sp.min, sp.max)
                }),
            Sym::Param(i) => Iv::point(self.st.params.get(i).map_or(f64::NAN, |p| p.value)),
            Sym::Acc(_) => Iv::new(0.0, f64::INFINITY),
            Sym::Let(i) => self.let_value(i)?,
        };
        match self.env.iter().rev().find(|(k, _)| *k == s) {
            Some((_, iv)) => base.intersect(*iv),
            None => Some(base),
        }
    }

    fn let_value(&mut self, i: usize) -> Option<Iv> {
        let base = self.base_lets.get(i).copied().flatten();
        if self.env.is_empty() || self.let_depth >= LET_DEPTH || self.budget == 0 {
            return base;
        }
        if let Some(v) = self.memo.get(&i) {
            return *v;
        }
        let expr = &self.st.lets.get(i)?.expr;
        self.let_depth += 1;
        let v = self.eval(expr);
        self.let_depth -= 1;
        self.memo.insert(i, v);
        v
    }

    fn eval(&mut self, e: &TExpr) -> Option<Iv> {
        self.budget = self.budget.saturating_sub(1);
        Some(match &e.ex {
            Ex::Const(v) => Iv::point(*v),
            Ex::Sym(s) => self.sym(*s)?,
            Ex::Neg(a) => {
                let a = self.eval(a)?;
                Iv::new(-a.hi, -a.lo)
            }
            Ex::Not(a) => {
                let a = self.eval(a)?;
                Iv::new(1.0 - a.hi, 1.0 - a.lo)
            }
            Ex::Arith(first, rest) => {
                let mut acc = self.eval(first)?;
                for (op, x) in rest {
                    let v = self.eval(x)?;
                    if *op == ArithOp::Div
                        && v.lo <= 0.0
                        && v.hi >= 0.0
                        && !self.zero_divisors.iter().any(|(s, _)| *s == x.span)
                    {
                        self.zero_divisors.push((x.span, v));
                    }
                    acc = arith(*op, acc, v);
                }
                acc
            }
            Ex::Cmp(op, a, b) => {
                let (a, b) = (self.eval(a)?, self.eval(b)?);
                compare(*op, a, b)
            }
            Ex::Logic(op, es) => {
                let mut lo = if *op == LogicOp::And { 1.0 } else { 0.0 };
                let mut hi = lo;
                for x in es {
                    let v = self.eval(x)?;
                    if *op == LogicOp::And {
                        lo = f64::min(lo, v.lo);
                        hi = f64::min(hi, v.hi);
                    } else {
                        lo = f64::max(lo, v.lo);
                        hi = f64::max(hi, v.hi);
                    }
                }
                Iv::new(lo, hi)
            }
            Ex::If(c, a, b) => {
                let cv = self.eval(c)?;
                let then = if cv.hi > 0.0 {
                    self.branch(c, true, a)
                } else {
                    None
                };
                let otherwise = if cv.lo < 1.0 {
                    self.branch(c, false, b)
                } else {
                    None
                };
                match (then, otherwise) {
                    (Some(x), Some(y)) => x.union(y),
                    (Some(x), None) | (None, Some(x)) => x,
                    (None, None) => return None,
                }
            }
            Ex::Call(f, es) if f.is_stateful() => {
                // Their argument is computed every step, under no branch's condition, and
                // they report earlier steps' values: the un-narrowed range.
                let env = std::mem::take(&mut self.env);
                let memo = std::mem::take(&mut self.memo);
                let x = es.first().and_then(|x| self.eval(x));
                self.env = env;
                self.memo = memo;
                let x = x?;
                match f {
                    // The rate of a changing value is unbounded (any dt); of a constant, 0.
                    Func::Rate if x.lo == x.hi => Iv::point(0.0),
                    Func::Rate => Iv::new(f64::NEG_INFINITY, f64::INFINITY),
                    _ => x,
                }
            }
            Ex::Call(f, es) => {
                let mut vals = Vec::with_capacity(es.len());
                for x in es {
                    vals.push(self.eval(x)?);
                }
                let (&first, rest) = vals.split_first()?;
                match f {
                    Func::Exp => Iv::new(first.lo.exp(), first.hi.exp()),
                    Func::Abs => {
                        if first.lo >= 0.0 {
                            first
                        } else if first.hi <= 0.0 {
                            Iv::new(-first.hi, -first.lo)
                        } else {
                            Iv::new(0.0, (-first.lo).max(first.hi))
                        }
                    }
                    Func::Min => rest
                        .iter()
                        .fold(first, |a, b| Iv::new(a.lo.min(b.lo), a.hi.min(b.hi))),
                    Func::Max => rest
                        .iter()
                        .fold(first, |a, b| Iv::new(a.lo.max(b.lo), a.hi.max(b.hi))),
                    Func::Clamp => {
                        let lo = *rest.first()?;
                        let hi = *rest.get(1)?;
                        // max(lo, min(x, hi)) bounds, lower bound winning as at run time.
                        let m = Iv::new(first.lo.min(hi.lo), first.hi.min(hi.hi));
                        Iv::new(m.lo.max(lo.lo), m.hi.max(lo.hi))
                    }
                    // Below 0 these are NaN, which the analysis leaves aside (as it does for
                    // missing signals): only the part of the interval in the domain counts.
                    Func::Sqrt => Iv::new(first.lo.max(0.0).sqrt(), first.hi.max(0.0).sqrt()),
                    // ln(0) = -∞: an interval reaching 0 is unbounded below.
                    Func::Ln => Iv::new(first.lo.max(0.0).ln(), first.hi.max(0.0).ln()),
                    Func::Pow => pow(first, *rest.first()?),
                    Func::Tan => tan(first),
                    Func::Sigmoid => Iv::new(ops::sigmoid(first.lo), ops::sigmoid(first.hi)),
                    Func::Previous | Func::Rate | Func::Highest | Func::Lowest => first,
                }
            }
            // Over no agent an aggregate is false, true, 0, +inf or -inf.
            Ex::Aggregate { op, body, .. } => {
                let b = self.eval(body)?;
                match op {
                    AggOp::Any => Iv::new(0.0, b.hi),
                    AggOp::All => Iv::new(b.lo, 1.0),
                    AggOp::Count => Iv::new(0.0, f64::INFINITY),
                    AggOp::Min => Iv::new(b.lo, f64::INFINITY),
                    AggOp::Max => Iv::new(f64::NEG_INFINITY, b.hi),
                }
            }
            Ex::Decay {
                below,
                x,
                threshold,
                rate,
            } => {
                let (x, th, k) = (self.eval(x)?, self.eval(threshold)?, self.eval(rate)?);
                let excess = if *below {
                    Iv::new((th.lo - x.hi).max(0.0), (th.hi - x.lo).max(0.0))
                } else {
                    Iv::new((x.lo - th.hi).max(0.0), (x.hi - th.lo).max(0.0))
                };
                let ke = mul(k, excess);
                Iv::new((-ke.hi).exp(), (-ke.lo).exp())
            }
        })
    }

    /// The interval of `e` when `cond` is `truth`; `None` when that cannot happen.
    fn branch(&mut self, cond: &TExpr, truth: bool, e: &TExpr) -> Option<Iv> {
        let mut cons = Vec::new();
        self.constraints(cond, truth, &mut cons, 0);
        let mark = self.env.len();
        let saved = std::mem::take(&mut self.memo);
        let mut feasible = true;
        for (s, iv) in cons {
            match self.sym(s).and_then(|cur| cur.intersect(iv)) {
                Some(n) => self.env.push((s, n)),
                None => {
                    feasible = false;
                    break;
                }
            }
            // Later lookups must see the narrowed value.
            self.memo.clear();
        }
        let out = if feasible { self.eval(e) } else { None };
        self.env.truncate(mark);
        self.memo = saved;
        out
    }

    fn constraints(&mut self, c: &TExpr, truth: bool, out: &mut Vec<(Sym, Iv)>, depth: usize) {
        if depth > LET_DEPTH {
            return;
        }
        match &c.ex {
            Ex::Cmp(op, a, b) => {
                let op = if truth { *op } else { negate(*op) };
                if let Ex::Sym(s) = a.ex
                    && let Some(bv) = self.eval(b)
                    && let Some(iv) = allowed(op, bv)
                {
                    out.push((s, iv));
                }
                if let Ex::Sym(s) = b.ex
                    && let Some(av) = self.eval(a)
                    && let Some(iv) = allowed(mirror(op), av)
                {
                    out.push((s, iv));
                }
            }
            Ex::Logic(LogicOp::And, es) if truth => {
                for x in es {
                    self.constraints(x, true, out, depth + 1);
                }
            }
            Ex::Logic(LogicOp::Or, es) if !truth => {
                for x in es {
                    self.constraints(x, false, out, depth + 1);
                }
            }
            Ex::Not(x) => self.constraints(x, !truth, out, depth + 1),
            Ex::Sym(s) if c.ty == Ty::Bool => {
                out.push((*s, Iv::point(if truth { 1.0 } else { 0.0 })));
                if let Sym::Let(i) = s
                    && let Some(l) = self.st.lets.get(*i)
                {
                    self.constraints(&l.expr, truth, out, depth + 1);
                }
            }
            _ => {}
        }
    }
}

/// Warns (W0001) about every term of `st` that can leave [0, 1].
pub(crate) fn warn_ranges(st: &IrStakeholder, vocab: &Vocabulary, sink: &mut DiagSink<'_>) {
    let mut a = Analyzer {
        st,
        vocab,
        base_lets: vec![None; st.lets.len()],
        env: Vec::new(),
        memo: HashMap::new(),
        budget: BUDGET,
        let_depth: 0,
        zero_divisors: Vec::new(),
    };
    for node in &st.order {
        match node {
            Node::Let(i) => {
                let v = a.eval(&st.lets[*i].expr);
                a.base_lets[*i] = v;
            }
            // Only for its divisions: a condition's range says nothing about [0, 1].
            Node::Acc(i) => {
                a.eval(&st.accs[*i].cond);
            }
        }
    }
    for term in &st.terms {
        let Some(iv) = a.eval(&term.expr) else {
            continue;
        };
        let above = iv.hi > 1.0 + EPS;
        let below = iv.lo < -EPS;
        if !(above || below) {
            continue;
        }
        let range = format!(
            "[{}, {}]",
            units::format_number(iv.lo, None),
            units::format_number(iv.hi, None)
        );
        let message = match (above, below) {
            (true, false) => format!(
                "reason term `{}` can exceed 1 (up to {})",
                term.name,
                units::format_number(iv.hi, None)
            ),
            (false, true) => format!(
                "reason term `{}` can fall below 0 (down to {})",
                term.name,
                units::format_number(iv.lo, None)
            ),
            _ => format!("reason term `{}` can leave [0, 1]", term.name),
        };
        let hint = if above {
            "scores are clamped to [0, 1] at run time, so this cannot be read as intended; a \
             term should fall from 1 towards 0 as things get worse. `exp(x)` exceeds 1 when \
             x > 0: check the sign of the exponent, e.g. `exp(k * (d - d_th))` for d <= d_th, \
             or use `decay(d, below: d_th, rate: k)`"
        } else {
            "scores are clamped to [0, 1] at run time, so negative values all read as 0"
        };
        sink.warning("W0001", term.expr.span, message)
            .label(format!("takes values in {range} over the signals' ranges"))
            .hint(hint);
    }
    warn_zero_divisors(&a.zero_divisors, sink);
}

/// W0003: a division whose divisor's range holds 0 (∞ or NaN at run time, and a NaN term
/// counts as 0).
fn warn_zero_divisors(divisors: &[(Span, Iv)], sink: &mut DiagSink<'_>) {
    for (span, iv) in divisors {
        let range = format!(
            "[{}, {}]",
            units::format_number(iv.lo, None),
            units::format_number(iv.hi, None)
        );
        let text = sink.text.get(span.start..span.end).unwrap_or("x");
        // `(a / b)` reads better without its parentheses inside `max(...)`.
        let divisor = text
            .strip_prefix('(')
            .and_then(|t| t.strip_suffix(')'))
            .unwrap_or(text)
            .to_string();
        let message = if iv.lo == 0.0 && iv.hi == 0.0 {
            "division by zero".to_string()
        } else {
            format!("the divisor `{text}` can be 0")
        };
        sink.warning("W0003", *span, message)
            .label(format!("takes values in {range} over the signals' ranges"))
            .hint(format!(
                "dividing by 0 gives ∞ or NaN (a term that is NaN counts as 0); keep the divisor \
                 away from 0, e.g. `max({divisor}, small)` with `small` a positive constant in \
                 its unit, or guard the division: `if {divisor} > small then ... / {divisor} \
                 else ...`"
            ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interval_arithmetic_edges() {
        let inf = f64::INFINITY;
        // [0, ∞) · [0.2, 0.2] = [0, ∞)
        let p = mul(Iv::new(0.0, inf), Iv::point(0.2));
        assert_eq!((p.lo, p.hi), (0.0, inf));
        // Division by an interval holding 0 is unbounded.
        let d = arith(ArithOp::Div, Iv::point(1.0), Iv::new(-1.0, 1.0));
        assert_eq!((d.lo, d.hi), (-inf, inf));
        // ∞ - ∞ widens instead of producing NaN.
        let s = arith(ArithOp::Sub, Iv::new(0.0, inf), Iv::new(0.0, inf));
        assert_eq!((s.lo, s.hi), (-inf, inf));
        assert_eq!(
            compare(CmpOp::Lt, Iv::new(0.0, 1.0), Iv::point(2.0)),
            Iv::point(1.0)
        );
        assert_eq!(
            compare(CmpOp::Gt, Iv::new(0.0, 1.0), Iv::point(2.0)),
            Iv::point(0.0)
        );
    }
}
