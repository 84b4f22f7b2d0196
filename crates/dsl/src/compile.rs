//! IR to instructions: slots for constants, signals, lets, timers and terms; constant
//! folding through [`exec`] itself, so folded and evaluated results cannot differ.
//!
//! Built for a list of agents: a stakeholder bound to agents becomes one instance per
//! matching agent (its own parameters, lets, timers and terms; its agent signals that
//! agent's), and an aggregate is unrolled over the matching agents.

use std::collections::HashMap;

use crate::ast::{AccumulatorKind, LogicOp};
use crate::ir::*;
use crate::program::*;
use crate::units::Unit;
use crate::vocab::{AgentSelector, SignalId, SignalScope, ValueType, Vocabulary};

struct Builder<'v> {
    vocab: &'v Vocabulary,
    agents: &'v [AgentRef],
    instrs: Vec<Instr>,
    init: Vec<f64>,
    is_const: Vec<bool>,
    consts: HashMap<u64, Slot>,
    signal_slots: HashMap<(SignalId, Option<u32>), Slot>,
    loads: Vec<LoadSignal>,
}

/// Slots of one stakeholder instance's named things, and whose agent signals are read.
#[derive(Clone)]
struct Scope {
    params: Vec<Slot>,
    lets: Vec<Slot>,
    accs: Vec<Slot>,
    /// The bound agent, or inside an aggregate the agent being read.
    agent: Option<u32>,
}

impl Builder<'_> {
    fn alloc(&mut self, init: f64, is_const: bool) -> Slot {
        self.init.push(init);
        self.is_const.push(is_const);
        // Programs are at most 1 MiB of text; fewer slots than bytes, far below u32::MAX.
        Slot::try_from(self.init.len() - 1).unwrap_or(Slot::MAX)
    }

    fn constant(&mut self, v: f64) -> Slot {
        let key = v.to_bits();
        if let Some(&slot) = self.consts.get(&key) {
            return slot;
        }
        let slot = self.alloc(v, true);
        self.consts.insert(key, slot);
        slot
    }

    /// The slot of signal `id`; an agent signal's for agent `agent` (the checker makes sure
    /// there is one; without, it is not a number).
    fn signal(&mut self, id: SignalId, agent: Option<u32>) -> Slot {
        let spec = self.vocab.spec(id);
        let agent = match spec.map(|s| s.scope) {
            Some(SignalScope::Agent) => match agent {
                Some(a) => Some(a),
                None => return self.constant(f64::NAN),
            },
            _ => None,
        };
        if let Some(&slot) = self.signal_slots.get(&(id, agent)) {
            return slot;
        }
        let slot = self.alloc(f64::NAN, false);
        let is_bool = spec.is_some_and(|s| s.ty == ValueType::Bool);
        self.loads.push(LoadSignal {
            id,
            agent,
            slot,
            is_bool,
        });
        self.signal_slots.insert((id, agent), slot);
        slot
    }

    /// The agents `selector` matches, by index.
    fn matching(&self, selector: &AgentSelector) -> Vec<u32> {
        self.agents
            .iter()
            .enumerate()
            .filter(|(_, a)| selector.matches(&a.kind))
            .filter_map(|(i, _)| u32::try_from(i).ok())
            .collect()
    }

    /// `body` for each matching agent, combined by `op`.
    fn aggregate(&mut self, op: AggOp, selector: &AgentSelector, body: &TExpr, sc: &Scope) -> Slot {
        let agents = self.matching(selector);
        let mut acc: Option<Slot> = None;
        for agent in agents {
            let inner = Scope {
                agent: Some(agent),
                ..sc.clone()
            };
            let mut v = self.expr(body, &inner);
            if op == AggOp::Count {
                let (one, zero) = (self.constant(1.0), self.constant(0.0));
                v = self.emit(&[v, one, zero], |dst| Instr::Select {
                    dst,
                    c: v,
                    a: one,
                    b: zero,
                });
            }
            acc = Some(match acc {
                None => v,
                Some(a) => {
                    let b = v;
                    match op {
                        AggOp::Any => self.emit(&[a, b], |dst| Instr::Or { dst, a, b }),
                        AggOp::All => self.emit(&[a, b], |dst| Instr::And { dst, a, b }),
                        AggOp::Count => self.emit(&[a, b], |dst| Instr::Arith {
                            op: crate::ast::ArithOp::Add,
                            dst,
                            a,
                            b,
                        }),
                        AggOp::Min => self.emit(&[a, b], |dst| Instr::Min { dst, a, b }),
                        AggOp::Max => self.emit(&[a, b], |dst| Instr::Max { dst, a, b }),
                    }
                }
            });
        }
        acc.unwrap_or_else(|| {
            self.constant(match op {
                AggOp::Any | AggOp::Count => 0.0,
                AggOp::All => 1.0,
                AggOp::Min => f64::INFINITY,
                AggOp::Max => f64::NEG_INFINITY,
            })
        })
    }

    fn c(&self, slot: Slot) -> bool {
        self.is_const.get(slot as usize).copied().unwrap_or(false)
    }

    /// Emits `make(dst)`, or folds it when every input is constant.
    fn emit(&mut self, inputs: &[Slot], make: impl Fn(Slot) -> Instr) -> Slot {
        if inputs.iter().all(|&i| self.c(i)) {
            let dst = self.alloc(f64::NAN, true);
            exec(&make(dst), &mut self.init, 0.0);
            let v = self.init[dst as usize];
            // Reuse an equal constant if there is one (the fresh slot stays unused).
            return match self.consts.get(&v.to_bits()) {
                Some(&slot) => slot,
                None => {
                    self.consts.insert(v.to_bits(), dst);
                    dst
                }
            };
        }
        let dst = self.alloc(f64::NAN, false);
        self.instrs.push(make(dst));
        dst
    }

    fn expr(&mut self, e: &TExpr, sc: &Scope) -> Slot {
        match &e.ex {
            Ex::Const(v) => self.constant(*v),
            Ex::Sym(Sym::Signal(id)) => self.signal(*id, sc.agent),
            Ex::Sym(Sym::Param(i)) => sc.params[*i],
            Ex::Sym(Sym::Let(i)) => sc.lets[*i],
            Ex::Sym(Sym::Acc(i)) => sc.accs[*i],
            Ex::Neg(a) => {
                let a = self.expr(a, sc);
                self.emit(&[a], |dst| Instr::Neg { dst, a })
            }
            Ex::Not(a) => {
                let a = self.expr(a, sc);
                self.emit(&[a], |dst| Instr::Not { dst, a })
            }
            Ex::Arith(first, rest) => {
                let mut acc = self.expr(first, sc);
                for (op, x) in rest {
                    let b = self.expr(x, sc);
                    let (op, a) = (*op, acc);
                    acc = self.emit(&[a, b], |dst| Instr::Arith { op, dst, a, b });
                }
                acc
            }
            Ex::Cmp(op, a, b) => {
                let (a, b, op) = (self.expr(a, sc), self.expr(b, sc), *op);
                self.emit(&[a, b], |dst| Instr::Cmp { op, dst, a, b })
            }
            Ex::Logic(op, es) => {
                let mut it = es.iter();
                let Some(first) = it.next() else {
                    return self.constant(f64::NAN);
                };
                let mut acc = self.expr(first, sc);
                for x in it {
                    let b = self.expr(x, sc);
                    let a = acc;
                    acc = match op {
                        LogicOp::And => self.emit(&[a, b], |dst| Instr::And { dst, a, b }),
                        LogicOp::Or => self.emit(&[a, b], |dst| Instr::Or { dst, a, b }),
                    };
                }
                acc
            }
            Ex::If(c, a, b) => {
                let c = self.expr(c, sc);
                if self.c(c) {
                    // Only the branch taken is compiled.
                    let cv = self.init[c as usize];
                    return if cv != 0.0 {
                        self.expr(a, sc)
                    } else {
                        self.expr(b, sc)
                    };
                }
                let (a, b) = (self.expr(a, sc), self.expr(b, sc));
                if a == b {
                    return a;
                }
                self.emit(&[c, a, b], |dst| Instr::Select { dst, c, a, b })
            }
            Ex::Call(f, es) => {
                let args: Vec<Slot> = es.iter().map(|x| self.expr(x, sc)).collect();
                let Some((&first, rest)) = args.split_first() else {
                    return self.constant(f64::NAN);
                };
                match f {
                    Func::Exp => self.emit(&[first], |dst| Instr::Exp { dst, a: first }),
                    Func::Abs => self.emit(&[first], |dst| Instr::Abs { dst, a: first }),
                    Func::Sqrt => self.emit(&[first], |dst| Instr::Sqrt { dst, a: first }),
                    Func::Ln => self.emit(&[first], |dst| Instr::Ln { dst, a: first }),
                    Func::Tan => self.emit(&[first], |dst| Instr::Tan { dst, a: first }),
                    Func::Sigmoid => self.emit(&[first], |dst| Instr::Sigmoid { dst, a: first }),
                    Func::Previous | Func::Rate => {
                        let last = self.alloc(f64::NAN, false);
                        let seen = self.alloc(0.0, false);
                        let x = first;
                        if *f == Func::Previous {
                            self.emit(&[x], |dst| Instr::Previous { dst, x, last, seen })
                        } else {
                            self.emit(&[x], |dst| Instr::Rate { dst, x, last, seen })
                        }
                    }
                    Func::Highest => self.emit(&[first], |dst| Instr::Highest { dst, x: first }),
                    Func::Lowest => self.emit(&[first], |dst| Instr::Lowest { dst, x: first }),
                    Func::Pow => {
                        let Some(&p) = rest.first() else {
                            return self.constant(f64::NAN);
                        };
                        self.emit(&[first, p], |dst| Instr::Pow { dst, a: first, p })
                    }
                    Func::Min | Func::Max => {
                        let mut acc = first;
                        for &b in rest {
                            let a = acc;
                            acc = if *f == Func::Min {
                                self.emit(&[a, b], |dst| Instr::Min { dst, a, b })
                            } else {
                                self.emit(&[a, b], |dst| Instr::Max { dst, a, b })
                            };
                        }
                        acc
                    }
                    Func::Clamp => {
                        let (lo, hi) = match rest {
                            [lo, hi, ..] => (*lo, *hi),
                            _ => return self.constant(f64::NAN),
                        };
                        self.emit(&[first, lo, hi], |dst| Instr::Clamp {
                            dst,
                            x: first,
                            lo,
                            hi,
                        })
                    }
                }
            }
            Ex::Decay {
                below,
                x,
                threshold,
                rate,
            } => {
                let x = self.expr(x, sc);
                let th = self.expr(threshold, sc);
                let k = self.expr(rate, sc);
                let below = *below;
                self.emit(&[x, th, k], |dst| Instr::Decay {
                    below,
                    dst,
                    x,
                    th,
                    k,
                })
            }
            Ex::Aggregate { op, selector, body } => self.aggregate(*op, selector, body, sc),
        }
    }
}

/// One stakeholder as evaluated: a declaration, for a bound one with its agent.
struct Instance<'a> {
    st: &'a IrStakeholder,
    agent: Option<u32>,
}

/// Which instances to build.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Instances<'a> {
    /// For these agents: a bound stakeholder once per matching agent.
    For(&'a [AgentRef]),
    /// Every stakeholder once, a bound one without an agent (its agent signals not numbers).
    Declarations,
}

/// Builds the program. `source_names` gives each stakeholder's file name.
pub(crate) fn build(
    stakeholders: &[IrStakeholder],
    source_names: &[String],
    vocab: &Vocabulary,
    instances: Instances<'_>,
) -> Compiled {
    let agents = match instances {
        Instances::For(agents) => agents,
        Instances::Declarations => &[],
    };
    let mut b = Builder {
        vocab,
        agents,
        instrs: Vec::new(),
        init: Vec::new(),
        is_const: Vec::new(),
        consts: HashMap::new(),
        signal_slots: HashMap::new(),
        loads: Vec::new(),
    };
    // Every ego signal read anywhere (lets, timers, terms, templates) gets a slot up front,
    // in vocabulary order, so the loads are sequential and explanations always have values;
    // agent signals get theirs as each instance and aggregate is built.
    let mut used: Vec<SignalId> = Vec::new();
    let mut used_by_agent: Vec<SignalId> = Vec::new();
    for st in stakeholders {
        let mut note = |s: Sym| {
            if let Sym::Signal(id) = s {
                match vocab.spec(id).map(|s| s.scope) {
                    Some(SignalScope::Agent) => used_by_agent.push(id),
                    _ => used.push(id),
                }
            }
        };
        for l in &st.lets {
            l.expr.visit_syms(&mut note);
        }
        for a in &st.accs {
            a.cond.visit_syms(&mut note);
        }
        for t in &st.terms {
            t.expr.visit_syms(&mut note);
            for p in t.explain.iter().flatten() {
                if let Piece::Value {
                    what: ValueRef::Sym(s),
                    ..
                } = p
                {
                    note(*s);
                }
            }
        }
    }
    used.sort_unstable();
    used.dedup();
    for &id in &used {
        b.signal(id, None);
    }
    used.extend(used_by_agent);
    used.sort_unstable();
    used.dedup();

    let instances: Vec<Instance<'_>> = stakeholders
        .iter()
        .flat_map(|st| match (&st.binding, instances) {
            (None, _) | (Some(_), Instances::Declarations) => vec![Instance { st, agent: None }],
            (Some((_, selector)), Instances::For(_)) => b
                .matching(selector)
                .into_iter()
                .map(|agent| Instance {
                    st,
                    agent: Some(agent),
                })
                .collect(),
        })
        .collect();
    let mut plans = Vec::with_capacity(instances.len());
    let mut info = Vec::with_capacity(instances.len());
    for Instance { st, agent } in instances {
        let agent_ref = agent.and_then(|a| agents.get(a as usize));
        let params: Vec<Slot> = st.params.iter().map(|p| b.alloc(p.value, true)).collect();
        let accs: Vec<Slot> = st.accs.iter().map(|_| b.alloc(0.0, false)).collect();
        let mut sc = Scope {
            params,
            lets: vec![0; st.lets.len()],
            accs,
            agent,
        };
        for node in &st.order {
            match *node {
                Node::Let(i) => {
                    let slot = b.expr(&st.lets[i].expr, &sc);
                    sc.lets[i] = slot;
                }
                Node::Acc(i) => {
                    let a = &st.accs[i];
                    let cond = b.expr(&a.cond, &sc);
                    b.instrs.push(Instr::Accumulate {
                        acc: sc.accs[i],
                        cond,
                        resetting: a.kind == AccumulatorKind::Resetting,
                    });
                }
            }
        }
        let term_slots: Vec<Slot> = st.terms.iter().map(|t| b.expr(&t.expr, &sc)).collect();
        let slot_of = |s: Sym, b: &mut Builder<'_>| match s {
            Sym::Signal(id) => b.signal(id, agent),
            Sym::Param(i) => sc.params[i],
            Sym::Let(i) => sc.lets[i],
            Sym::Acc(i) => sc.accs[i],
        };
        let mut templates = Vec::with_capacity(st.terms.len());
        for t in &st.terms {
            templates.push(t.explain.as_ref().map(|pieces| {
                pieces
                    .iter()
                    .map(|p| match p {
                        Piece::Text(s) => CPiece::Text(s.clone()),
                        Piece::AgentId => {
                            CPiece::Text(agent_ref.map(|a| a.id.clone()).unwrap_or_default())
                        }
                        Piece::AgentKind => {
                            CPiece::Text(agent_ref.map(|a| a.kind.clone()).unwrap_or_default())
                        }
                        Piece::Value {
                            what,
                            ty,
                            decimals,
                            display,
                        } => {
                            let (slot, clamp) = match what {
                                ValueRef::Sym(s) => (slot_of(*s, &mut b), false),
                                ValueRef::Term(i) => (term_slots[*i], true),
                            };
                            CPiece::Value {
                                slot,
                                ty: ty.value_type(),
                                clamp,
                                decimals: *decimals,
                                display: display.as_ref().map(|d| (d.label.clone(), d.scale)),
                            }
                        }
                    })
                    .collect()
            }));
        }
        let terms = st
            .terms
            .iter()
            .enumerate()
            .map(|(i, t)| TermInfo {
                name: t.name.clone(),
                title: t.title.clone(),
                weight: st.weights.get(i).copied().unwrap_or(1.0),
                inputs: term_inputs(st, &t.expr)
                    .into_iter()
                    .map(|s| {
                        let (name, kind, ty) = describe_sym(st, vocab, s);
                        InputInfo {
                            name,
                            kind,
                            ty,
                            slot: slot_of(s, &mut b),
                        }
                    })
                    .collect(),
                has_explanation: t.explain.is_some(),
            })
            .collect();
        let (name, title) = match agent_ref {
            Some(a) => (
                format!("{}[{}]", st.name, a.id),
                format!("{} {}", st.title, a.id),
            ),
            None => (st.name.clone(), st.title.clone()),
        };
        info.push(StakeholderInfo {
            name,
            title,
            declared_as: st.name.clone(),
            agent: agent_ref.cloned(),
            binding: st.binding.as_ref().map(|(word, _)| word.clone()),
            description: st.description.clone(),
            threshold: st.threshold,
            file: source_names.get(st.source).cloned().unwrap_or_default(),
            rule: st.combination.rule,
            combination: st.combination.clone(),
            terms,
            accumulators: st
                .accs
                .iter()
                .map(|a| AccumulatorInfo {
                    name: a.name.clone(),
                    kind: a.kind,
                })
                .collect(),
            params: st
                .params
                .iter()
                .map(|p| {
                    let ty = p.ty.value_type();
                    ParamInfo {
                        name: p.name.clone(),
                        value: p.value,
                        ty,
                        display: param_display(
                            p.value,
                            ty,
                            p.display
                                .as_ref()
                                .map(|d| (d.label.clone(), d.scale))
                                .as_ref(),
                        ),
                    }
                })
                .collect(),
        });
        let mut groups = Vec::new();
        let mut group_slots = vec![None; st.combination.group_count()];
        let inputs = group_inputs(&mut b, &st.combination, &term_slots, &mut groups);
        for g in &groups {
            if let Some(slot) = group_slots.get_mut(g.group) {
                *slot = Some((g.raw, g.clamped));
            }
        }
        plans.push(ScorePlan {
            rule: st.combination.rule,
            inputs,
            groups,
            group_slots,
            term_slots,
            acc_slots: sc.accs,
            templates,
        });
    }
    // Agent by agent, each in vocabulary order: the frame's rows are read in sequence.
    b.loads.sort_by_key(|l| (l.agent, l.id));
    let signals = used
        .iter()
        .filter_map(|&id| {
            vocab.spec(id).map(|s| UsedSignal {
                id,
                name: s.name.clone(),
                ty: s.ty,
            })
        })
        .collect();
    Compiled {
        instrs: b.instrs,
        loads: b.loads,
        init: b.init,
        plans,
        info,
        signals,
    }
}

/// The inputs of rule `c`; its nested rules go to `groups` first (children before parents,
/// the order they are combined in), each with a raw and a clamped slot of its own.
fn group_inputs(
    b: &mut Builder<'_>,
    c: &Combination,
    term_slots: &[Slot],
    groups: &mut Vec<GroupPlan>,
) -> Vec<GroupInput> {
    c.parts
        .iter()
        .map(|p| match &p.of {
            Combined::Term(i) => {
                // A term's published value is its own slot, clamped as it is read.
                let slot = term_slots.get(*i).copied().unwrap_or(0);
                GroupInput {
                    raw: slot,
                    clamped: slot,
                    weight: p.weight,
                }
            }
            Combined::Group(inner) => {
                let inputs = group_inputs(b, inner, term_slots, groups);
                let raw = b.alloc(f64::NAN, false);
                let clamped = b.alloc(0.0, false);
                groups.push(GroupPlan {
                    rule: inner.rule,
                    group: inner.group,
                    inputs,
                    raw,
                    clamped,
                });
                GroupInput {
                    raw,
                    clamped,
                    weight: p.weight,
                }
            }
        })
        .collect()
}

/// What a term reads, transitively through lets and timer conditions, first-read first.
fn term_inputs(st: &IrStakeholder, e: &TExpr) -> Vec<Sym> {
    let mut out = Vec::new();
    let mut seen = std::collections::HashSet::new();
    // What an aggregate reads is each agent's, not one value: not an input.
    let syms_of = |e: &TExpr| {
        let mut v = Vec::new();
        e.visit_syms_outside_aggregates(&mut |s| v.push(s));
        v
    };
    // An explicit stack: let chains can be long.
    let mut stack: Vec<Sym> = syms_of(e);
    stack.reverse();
    while let Some(s) = stack.pop() {
        if !seen.insert(s) {
            continue;
        }
        out.push(s);
        let children = match s {
            Sym::Let(i) => st.lets.get(i).map(|l| syms_of(&l.expr)),
            Sym::Acc(i) => st.accs.get(i).map(|a| syms_of(&a.cond)),
            _ => None,
        };
        if let Some(mut c) = children {
            c.reverse();
            stack.extend(c);
        }
    }
    out
}

fn describe_sym(st: &IrStakeholder, vocab: &Vocabulary, s: Sym) -> (String, InputKind, ValueType) {
    match s {
        Sym::Signal(id) => match vocab.spec(id) {
            Some(sp) => (sp.name.clone(), InputKind::Signal, sp.ty),
            None => (String::new(), InputKind::Signal, ValueType::Bool),
        },
        Sym::Param(i) => st.params.get(i).map_or_else(
            || (String::new(), InputKind::Param, ValueType::Bool),
            |p| (p.name.clone(), InputKind::Param, p.ty.value_type()),
        ),
        Sym::Let(i) => st.lets.get(i).map_or_else(
            || (String::new(), InputKind::Let, ValueType::Bool),
            |l| (l.name.clone(), InputKind::Let, l.expr.ty.value_type()),
        ),
        Sym::Acc(i) => (
            st.accs.get(i).map(|a| a.name.clone()).unwrap_or_default(),
            InputKind::Accumulator,
            ValueType::Number(Unit::SECOND),
        ),
    }
}
