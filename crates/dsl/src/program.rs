//! The compiled program's shape: a flat list of instructions over `f64` slots and how one
//! runs ([`exec`]), the plans that combine each stakeholder's terms, and what a program
//! tells of itself (stakeholders, terms, timers, parameters, the signals it reads). Built by
//! [`crate::compile`], run by [`crate::eval`].

use crate::ast::{AccumulatorKind, ArithOp, CmpOp};
use crate::ir::{Combination, CombinationRule, IrStakeholder};
use crate::ops;
use crate::units;
use crate::vocab::{SignalId, ValueType, Vocabulary};

pub(crate) type Slot = u32;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Instr {
    Arith {
        op: ArithOp,
        dst: Slot,
        a: Slot,
        b: Slot,
    },
    Cmp {
        op: CmpOp,
        dst: Slot,
        a: Slot,
        b: Slot,
    },
    Neg {
        dst: Slot,
        a: Slot,
    },
    Not {
        dst: Slot,
        a: Slot,
    },
    And {
        dst: Slot,
        a: Slot,
        b: Slot,
    },
    Or {
        dst: Slot,
        a: Slot,
        b: Slot,
    },
    Select {
        dst: Slot,
        c: Slot,
        a: Slot,
        b: Slot,
    },
    Exp {
        dst: Slot,
        a: Slot,
    },
    Abs {
        dst: Slot,
        a: Slot,
    },
    Sqrt {
        dst: Slot,
        a: Slot,
    },
    Ln {
        dst: Slot,
        a: Slot,
    },
    Pow {
        dst: Slot,
        a: Slot,
        p: Slot,
    },
    Tan {
        dst: Slot,
        a: Slot,
    },
    Sigmoid {
        dst: Slot,
        a: Slot,
    },
    Min {
        dst: Slot,
        a: Slot,
        b: Slot,
    },
    Max {
        dst: Slot,
        a: Slot,
        b: Slot,
    },
    Clamp {
        dst: Slot,
        x: Slot,
        lo: Slot,
        hi: Slot,
    },
    Decay {
        below: bool,
        dst: Slot,
        x: Slot,
        th: Slot,
        k: Slot,
    },
    /// `previous(x)`: `last` holds x of the previous step, `seen` is 1 once a step ran.
    Previous {
        dst: Slot,
        x: Slot,
        last: Slot,
        seen: Slot,
    },
    /// `rate(x)`: (x - last) / dt; 0 at the first step; held, with `last`, while dt is 0.
    Rate {
        dst: Slot,
        x: Slot,
        last: Slot,
        seen: Slot,
    },
    /// `highest(x)`, `lowest(x)`: the running extreme, kept in `dst` itself (NaN skipped).
    Highest {
        dst: Slot,
        x: Slot,
    },
    Lowest {
        dst: Slot,
        x: Slot,
    },
    /// `acc += dt` while `cond` holds; a resetting one goes back to 0 when it does not.
    Accumulate {
        acc: Slot,
        cond: Slot,
        resetting: bool,
    },
}

#[inline]
pub(crate) fn s(slot: Slot) -> usize {
    slot as usize
}

/// Runs one instruction. Shared by evaluation and constant folding.
#[inline]
pub(crate) fn exec(ins: &Instr, v: &mut [f64], dt_s: f64) {
    match *ins {
        Instr::Arith { op, dst, a, b } => v[s(dst)] = ops::arith(op, v[s(a)], v[s(b)]),
        Instr::Cmp { op, dst, a, b } => v[s(dst)] = ops::compare(op, v[s(a)], v[s(b)]),
        Instr::Neg { dst, a } => v[s(dst)] = -v[s(a)],
        Instr::Not { dst, a } => v[s(dst)] = ops::not(v[s(a)]),
        Instr::And { dst, a, b } => v[s(dst)] = ops::and(v[s(a)], v[s(b)]),
        Instr::Or { dst, a, b } => v[s(dst)] = ops::or(v[s(a)], v[s(b)]),
        Instr::Select { dst, c, a, b } => v[s(dst)] = ops::select(v[s(c)], v[s(a)], v[s(b)]),
        Instr::Exp { dst, a } => v[s(dst)] = v[s(a)].exp(),
        Instr::Abs { dst, a } => v[s(dst)] = v[s(a)].abs(),
        Instr::Sqrt { dst, a } => v[s(dst)] = v[s(a)].sqrt(),
        Instr::Ln { dst, a } => v[s(dst)] = v[s(a)].ln(),
        Instr::Pow { dst, a, p } => v[s(dst)] = ops::pow(v[s(a)], v[s(p)]),
        Instr::Tan { dst, a } => v[s(dst)] = v[s(a)].tan(),
        Instr::Sigmoid { dst, a } => v[s(dst)] = ops::sigmoid(v[s(a)]),
        Instr::Min { dst, a, b } => v[s(dst)] = ops::min(v[s(a)], v[s(b)]),
        Instr::Max { dst, a, b } => v[s(dst)] = ops::max(v[s(a)], v[s(b)]),
        Instr::Clamp { dst, x, lo, hi } => v[s(dst)] = ops::clamp(v[s(x)], v[s(lo)], v[s(hi)]),
        Instr::Decay {
            below,
            dst,
            x,
            th,
            k,
        } => v[s(dst)] = ops::decay(below, v[s(x)], v[s(th)], v[s(k)]),
        Instr::Previous { dst, x, last, seen } => {
            let cur = v[s(x)];
            v[s(dst)] = if v[s(seen)] != 0.0 { v[s(last)] } else { cur };
            v[s(last)] = cur;
            v[s(seen)] = 1.0;
        }
        Instr::Rate { dst, x, last, seen } => {
            let cur = v[s(x)];
            if v[s(seen)] == 0.0 {
                v[s(dst)] = 0.0;
                v[s(last)] = cur;
                v[s(seen)] = 1.0;
            } else if dt_s > 0.0 {
                v[s(dst)] = (cur - v[s(last)]) / dt_s;
                v[s(last)] = cur;
            }
        }
        // f64::max and min return the other operand for NaN: a missing value is skipped.
        Instr::Highest { dst, x } => v[s(dst)] = v[s(dst)].max(v[s(x)]),
        Instr::Lowest { dst, x } => v[s(dst)] = v[s(dst)].min(v[s(x)]),
        Instr::Accumulate {
            acc,
            cond,
            resetting,
        } => {
            if v[s(cond)] != 0.0 {
                v[s(acc)] += dt_s;
            } else if resetting {
                v[s(acc)] = 0.0;
            }
        }
    }
}

/// What kind of thing a term reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    Signal,
    Param,
    Let,
    Accumulator,
}

/// One thing a term reads (transitively, through lets and timer conditions).
#[derive(Debug, Clone, PartialEq)]
pub struct InputInfo {
    pub name: String,
    pub kind: InputKind,
    pub ty: ValueType,
    pub(crate) slot: Slot,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TermInfo {
    pub name: String,
    /// Human title, e.g. "time efficiency".
    pub title: String,
    /// Effective weight in the score: the product of the term's normalised weights along the
    /// nesting (1 for `product` and `min`; in `mean(a: 2, min(b, c): 1)`, 2/3 for `a` and
    /// 1/3 for `b` and `c`).
    pub weight: f64,
    pub inputs: Vec<InputInfo>,
    pub has_explanation: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct AccumulatorInfo {
    pub name: String,
    pub kind: AccumulatorKind,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ParamInfo {
    pub name: String,
    /// In SI units.
    pub value: f64,
    pub ty: ValueType,
    /// As explanations show it, e.g. "12 m", "30 km/h".
    pub display: String,
}

/// An agent a program is built for ([`Program::with_agents`]): its id and its kind, one of
/// the vocabulary's (`cyclist`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AgentRef {
    pub id: String,
    pub kind: String,
}

/// One stakeholder as evaluated: a declaration, or one instance of a bound declaration.
#[derive(Debug, Clone, PartialEq)]
pub struct StakeholderInfo {
    /// The declared name, or for an instance `name[agent id]` (`cyclist[c1]`).
    pub name: String,
    /// Human title, e.g. "the driver"; an instance's ends with its agent's id ("the cyclist
    /// c1").
    pub title: String,
    /// The declaration's name (`cyclist` for `cyclist[c1]`).
    pub declared_as: String,
    /// The agent of an instance.
    pub agent: Option<AgentRef>,
    /// The word after `for each` (`cyclist`) of a stakeholder bound to agents.
    pub binding: Option<String>,
    pub description: Option<String>,
    /// τ: a score below this means the behaviour no longer tracks this stakeholder's reasons.
    pub threshold: f64,
    /// The source it was declared in ([`Source::name`](reasonable_base::text::Source)).
    pub file: String,
    /// The score line's outer rule (`min` in `min(product(safety, comfort), lane)`); the
    /// same as `combination.rule`.
    pub rule: CombinationRule,
    /// The whole score line, nested rules and normalised weights included.
    pub combination: Combination,
    pub terms: Vec<TermInfo>,
    pub accumulators: Vec<AccumulatorInfo>,
    pub params: Vec<ParamInfo>,
}

/// A signal the program reads.
#[derive(Debug, Clone, PartialEq)]
pub struct UsedSignal {
    pub id: SignalId,
    pub name: String,
    pub ty: ValueType,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum CPiece {
    Text(String),
    Value {
        slot: Slot,
        ty: ValueType,
        /// Terms are shown as published: clamped to [0, 1].
        clamp: bool,
        decimals: Option<usize>,
        display: Option<(String, f64)>,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LoadSignal {
    pub id: SignalId,
    /// An agent signal's agent (its row in the frame).
    pub agent: Option<u32>,
    pub slot: Slot,
    pub is_bool: bool,
}

/// One part of a rule: a term (`raw` and `clamped` are its slot, clamped as read) or a
/// nested rule (its own two slots).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct GroupInput {
    pub raw: Slot,
    pub clamped: Slot,
    pub weight: f64,
}

/// A nested rule, combined into its two slots before the rules that read it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct GroupPlan {
    pub rule: CombinationRule,
    /// Its number in the [`Combination`](crate::Combination).
    pub group: usize,
    pub inputs: Vec<GroupInput>,
    pub raw: Slot,
    pub clamped: Slot,
}

/// Per stakeholder: where its terms and timers are, and how to combine the terms.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ScorePlan {
    /// The outer rule and its parts; the score is their combination.
    pub rule: CombinationRule,
    pub inputs: Vec<GroupInput>,
    /// Nested rules, children before parents; empty for a flat score line.
    pub groups: Vec<GroupPlan>,
    /// By group number: the (raw, clamped) slots of a nested rule (`None` for the outer).
    pub group_slots: Vec<Option<(Slot, Slot)>>,
    pub term_slots: Vec<Slot>,
    pub acc_slots: Vec<Slot>,
    pub templates: Vec<Option<Vec<CPiece>>>,
}

#[derive(Debug)]
pub(crate) struct Compiled {
    pub instrs: Vec<Instr>,
    pub loads: Vec<LoadSignal>,
    pub init: Vec<f64>,
    pub plans: Vec<ScorePlan>,
    pub info: Vec<StakeholderInfo>,
    pub signals: Vec<UsedSignal>,
}

/// What a program is built from, kept to build it again for other agents.
#[derive(Debug)]
pub(crate) struct ProgramSource {
    pub stakeholders: Vec<IrStakeholder>,
    pub source_names: Vec<String>,
    pub vocab: Vocabulary,
    /// Every stakeholder as declared: a bound one once, without an agent.
    pub declarations: Vec<StakeholderInfo>,
}

/// A value as a person reads it: `yes`/`no`, or the number with its unit (or display label).
pub(crate) fn format_value(
    v: f64,
    ty: ValueType,
    decimals: Option<usize>,
    display: Option<&(String, f64)>,
) -> String {
    match (ty, display) {
        (ValueType::Bool, _) => if v != 0.0 { "yes" } else { "no" }.to_string(),
        (ValueType::Number(_), Some((label, scale))) => {
            format!("{} {label}", units::format_number(v / scale, decimals))
        }
        (ValueType::Number(u), None) => {
            let n = units::format_number(v, decimals);
            if u.is_dimensionless() {
                n
            } else {
                format!("{n} {u}")
            }
        }
    }
}

pub(crate) fn param_display(value: f64, ty: ValueType, display: Option<&(String, f64)>) -> String {
    format_value(value, ty, None, display)
}
