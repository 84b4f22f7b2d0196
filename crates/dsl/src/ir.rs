//! The checked form of a stakeholder: names resolved to indices, units resolved to SI
//! constants, every expression typed. Produced by `check`, read by `interval` (warnings) and
//! `compile` (the evaluator's instructions).

use crate::ast::{AccumulatorKind, ArithOp, CmpOp, LogicOp, Span};
use crate::ops;
use crate::units::Unit;
use crate::vocab::{AgentSelector, SignalId, ValueType};

/// The type of an expression.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Ty {
    Bool,
    Num(Unit),
    /// A bare literal `0`: zero in any unit, so `lateral_offset > 0` needs no unit.
    Zero,
    /// Already reported; accepted everywhere so one mistake gives one error.
    Error,
}

impl Ty {
    pub(crate) fn describe(self) -> String {
        match self {
            Ty::Bool => "a yes/no value (bool)".to_string(),
            Ty::Num(u) => u.describe(),
            Ty::Zero => "zero".to_string(),
            Ty::Error => "an invalid value".to_string(),
        }
    }

    /// The unit of a number (a bare zero counts as dimensionless).
    pub(crate) fn unit(self) -> Option<Unit> {
        match self {
            Ty::Num(u) => Some(u),
            Ty::Zero => Some(Unit::DIMENSIONLESS),
            _ => None,
        }
    }

    pub(crate) fn value_type(self) -> ValueType {
        match self {
            Ty::Bool => ValueType::Bool,
            Ty::Num(u) => ValueType::Number(u),
            Ty::Zero | Ty::Error => ValueType::Number(Unit::DIMENSIONLESS),
        }
    }
}

/// Something a name refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum Sym {
    Signal(SignalId),
    Param(usize),
    Let(usize),
    Acc(usize),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Func {
    Exp,
    Abs,
    Min,
    Max,
    Clamp,
    Sqrt,
    Ln,
    /// `pow(x, p)`: the checker makes sure `p` is a constant.
    Pow,
    Tan,
    Sigmoid,
    /// The stateful helpers: their value depends on earlier steps (state kept in slots).
    Previous,
    Rate,
    Highest,
    Lowest,
}

impl Func {
    /// Remembers earlier steps, so it is never a constant, even of a constant.
    pub(crate) fn is_stateful(self) -> bool {
        matches!(
            self,
            Func::Previous | Func::Rate | Func::Highest | Func::Lowest
        )
    }
}

/// How an aggregate combines its body over the agents it ranges over; over none it is
/// false, true, 0, +infinity and -infinity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum AggOp {
    Any,
    All,
    Count,
    Min,
    Max,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Ex {
    Const(f64),
    Sym(Sym),
    Neg(Box<TExpr>),
    Not(Box<TExpr>),
    Arith(Box<TExpr>, Vec<(ArithOp, TExpr)>),
    Cmp(CmpOp, Box<TExpr>, Box<TExpr>),
    Logic(LogicOp, Vec<TExpr>),
    If(Box<TExpr>, Box<TExpr>, Box<TExpr>),
    Call(Func, Vec<TExpr>),
    Decay {
        below: bool,
        x: Box<TExpr>,
        threshold: Box<TExpr>,
        rate: Box<TExpr>,
    },
    /// `any(cyclists: following)`: the body for each agent the selector matches, its agent
    /// signals read from that agent.
    Aggregate {
        op: AggOp,
        selector: AgentSelector,
        body: Box<TExpr>,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TExpr {
    pub ex: Ex,
    pub ty: Ty,
    pub span: Span,
}

impl TExpr {
    pub(crate) fn new(ex: Ex, ty: Ty, span: Span) -> Self {
        TExpr { ex, ty, span }
    }

    pub(crate) fn error(span: Span) -> Self {
        TExpr::new(Ex::Const(f64::NAN), Ty::Error, span)
    }

    /// Calls `f` on every symbol read, in reading order, aggregate bodies included
    /// (recursion bounded by the parser's nesting limit).
    pub(crate) fn visit_syms(&self, f: &mut dyn FnMut(Sym)) {
        self.visit(f, true);
    }

    /// Like [`Self::visit_syms`], without the signals read inside aggregates (each agent's,
    /// not one value).
    pub(crate) fn visit_syms_outside_aggregates(&self, f: &mut dyn FnMut(Sym)) {
        self.visit(f, false);
    }

    fn visit(&self, f: &mut dyn FnMut(Sym), into_aggregates: bool) {
        let go = |e: &TExpr, f: &mut dyn FnMut(Sym)| e.visit(f, into_aggregates);
        match &self.ex {
            Ex::Const(_) => {}
            Ex::Sym(s) => f(*s),
            Ex::Neg(a) | Ex::Not(a) => go(a, f),
            Ex::Arith(first, rest) => {
                go(first, f);
                for (_, e) in rest {
                    go(e, f);
                }
            }
            Ex::Cmp(_, a, b) => {
                go(a, f);
                go(b, f);
            }
            Ex::Logic(_, es) | Ex::Call(_, es) => {
                for e in es {
                    go(e, f);
                }
            }
            Ex::If(c, a, b) => {
                go(c, f);
                go(a, f);
                go(b, f);
            }
            Ex::Decay {
                x, threshold, rate, ..
            } => {
                go(x, f);
                go(threshold, f);
                go(rate, f);
            }
            Ex::Aggregate { body, .. } => {
                if into_aggregates {
                    go(body, f);
                } else {
                    body.visit(
                        &mut |s| {
                            if !matches!(s, Sym::Signal(_)) {
                                f(s)
                            }
                        },
                        true,
                    );
                }
            }
        }
    }

    /// The value when the expression reads only constants and parameters.
    pub(crate) fn const_value(&self, params: &[f64]) -> Option<f64> {
        Some(match &self.ex {
            Ex::Const(v) => *v,
            Ex::Sym(Sym::Param(i)) => *params.get(*i)?,
            Ex::Sym(_) | Ex::Aggregate { .. } => return None,
            Ex::Neg(a) => -a.const_value(params)?,
            Ex::Not(a) => ops::not(a.const_value(params)?),
            Ex::Arith(first, rest) => {
                let mut acc = first.const_value(params)?;
                for (op, e) in rest {
                    acc = ops::arith(*op, acc, e.const_value(params)?);
                }
                acc
            }
            Ex::Cmp(op, a, b) => ops::compare(*op, a.const_value(params)?, b.const_value(params)?),
            Ex::Logic(op, es) => {
                let (first, rest) = es.split_first()?;
                let mut acc = first.const_value(params)?;
                for e in rest {
                    let v = e.const_value(params)?;
                    acc = match op {
                        LogicOp::And => ops::and(acc, v),
                        LogicOp::Or => ops::or(acc, v),
                    };
                }
                acc
            }
            Ex::If(c, a, b) => ops::select(
                c.const_value(params)?,
                a.const_value(params)?,
                b.const_value(params)?,
            ),
            Ex::Call(func, _) if func.is_stateful() => return None,
            Ex::Call(func, es) => {
                let vals: Option<Vec<f64>> = es.iter().map(|e| e.const_value(params)).collect();
                let vals = vals?;
                let (&first, rest) = vals.split_first()?;
                match func {
                    Func::Exp => first.exp(),
                    Func::Abs => first.abs(),
                    Func::Min => rest.iter().fold(first, |a, &b| ops::min(a, b)),
                    Func::Max => rest.iter().fold(first, |a, &b| ops::max(a, b)),
                    Func::Clamp => ops::clamp(first, *rest.first()?, *rest.get(1)?),
                    Func::Sqrt => first.sqrt(),
                    Func::Ln => first.ln(),
                    Func::Pow => ops::pow(first, *rest.first()?),
                    Func::Tan => first.tan(),
                    Func::Sigmoid => ops::sigmoid(first),
                    Func::Previous | Func::Rate | Func::Highest | Func::Lowest => return None,
                }
            }
            Ex::Decay {
                below,
                x,
                threshold,
                rate,
            } => ops::decay(
                *below,
                x.const_value(params)?,
                threshold.const_value(params)?,
                rate.const_value(params)?,
            ),
        })
    }
}

/// How to show a value in explanations when not in SI (a parameter written `30 km/h`, or a
/// placeholder `{v:km/h}`): `shown = value_si / scale`, followed by `label`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DisplayUnit {
    pub label: String,
    pub scale: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct IrParam {
    pub name: String,
    pub ty: Ty,
    pub value: f64,
    pub display: Option<DisplayUnit>,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct IrLet {
    pub name: String,
    pub expr: TExpr,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct IrAcc {
    pub name: String,
    pub kind: AccumulatorKind,
    pub cond: TExpr,
}

/// What a template placeholder shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum ValueRef {
    Sym(Sym),
    Term(usize),
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Piece {
    Text(String),
    /// `{agent}`: the id of a bound stakeholder's agent.
    AgentId,
    /// `{agent_kind}`: its kind.
    AgentKind,
    Value {
        what: ValueRef,
        ty: Ty,
        decimals: Option<usize>,
        display: Option<DisplayUnit>,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct IrTerm {
    pub name: String,
    pub title: String,
    pub expr: TExpr,
    pub explain: Option<Vec<Piece>>,
}

/// How a stakeholder's terms combine into its score.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CombinationRule {
    /// Π t_i (the paper's R_VRU = R_sa · R_cp).
    Product,
    /// min_i t_i.
    Min,
    /// Π t_i^(w_i / Σw).
    GeometricMean,
    /// Σ w_i t_i / Σw.
    ArithmeticMean,
}

impl CombinationRule {
    pub fn keyword(self) -> &'static str {
        match self {
            CombinationRule::Product => "product",
            CombinationRule::Min => "min",
            CombinationRule::GeometricMean => "geomean",
            CombinationRule::ArithmeticMean => "mean",
        }
    }
}

/// How a stakeholder's terms combine into its score: a rule over parts, each a term or a
/// nested rule (`min(product(safety, comfort), lane)`). Every term appears exactly once.
#[derive(Debug, Clone, PartialEq)]
pub struct Combination {
    pub rule: CombinationRule,
    /// This rule's number: 0 for the score line's outer rule, then the nested ones in the
    /// order they are written ([`Evaluation::group`](crate::Evaluation::group) reads its
    /// value).
    pub group: usize,
    pub parts: Vec<CombinationPart>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct CombinationPart {
    /// Normalised within this rule (the weights of a `geomean` or `mean` sum to 1); 1 for
    /// `product` and `min`.
    pub weight: f64,
    pub of: Combined,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Combined {
    /// A term, by its index in the stakeholder's terms.
    Term(usize),
    Group(Combination),
}

impl Combination {
    /// How many rules there are, this one and every nested one.
    pub fn group_count(&self) -> usize {
        1 + self
            .parts
            .iter()
            .map(|p| match &p.of {
                Combined::Term(_) => 0,
                Combined::Group(g) => g.group_count(),
            })
            .sum::<usize>()
    }

    /// True when some part is itself a rule.
    pub fn is_nested(&self) -> bool {
        self.parts
            .iter()
            .any(|p| matches!(p.of, Combined::Group(_)))
    }

    /// The terms under this rule, at any depth, in the order written.
    pub fn terms(&self) -> Vec<usize> {
        let mut out = Vec::new();
        self.collect_terms(&mut out);
        out
    }

    fn collect_terms(&self, out: &mut Vec<usize>) {
        for p in &self.parts {
            match &p.of {
                Combined::Term(t) => out.push(*t),
                Combined::Group(g) => g.collect_terms(out),
            }
        }
    }
}

/// A node evaluated each step, in dependency order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Node {
    Let(usize),
    Acc(usize),
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct IrStakeholder {
    pub name: String,
    pub title: String,
    /// `for each <word>`: one instance per agent the selector matches.
    pub binding: Option<(String, AgentSelector)>,
    pub description: Option<String>,
    pub threshold: f64,
    pub source: usize,
    pub params: Vec<IrParam>,
    pub lets: Vec<IrLet>,
    pub accs: Vec<IrAcc>,
    pub terms: Vec<IrTerm>,
    /// Lets and accumulators in an order where each comes after everything it reads.
    pub order: Vec<Node>,
    pub combination: Combination,
    /// One weight per term (declaration order): its effective weight, the product of its
    /// normalised weights along the nesting.
    pub weights: Vec<f64>,
}
