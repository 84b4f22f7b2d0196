//! The compiled program and its evaluation.
//!
//! A program is a flat list of instructions over `f64` slots (constants, signal copies, lets,
//! timers, terms), in dependency order. One step: copy the used signals from the frame into
//! their slots, run the instructions once (timers advance where their instruction stands,
//! which is after their condition and before anything that reads them), then combine each
//! stakeholder's terms. No allocation, no lookups by name, no branches that depend on the
//! history beyond the timers' values: the same frames and steps give the same bits.

use std::sync::Arc;

use crate::ir::{CombinationRule, IrStakeholder};
use crate::ops;
use crate::units::Unit;
use crate::vocab::{SignalFrame, SignalId, ValueType, Vocabulary};
use reasonable_base::text::did_you_mean;

use crate::program::*;

/// A compiled set of stakeholders, built for a list of agents (none from [`crate::compile`];
/// [`Program::with_agents`] for a scenario's). Immutable and cheap to clone (shared inside).
#[derive(Debug, Clone)]
pub struct Program {
    inner: Arc<Compiled>,
    pub(crate) source: Arc<ProgramSource>,
    pub(crate) agents: Arc<[AgentRef]>,
}

impl Program {
    pub(crate) fn new(
        stakeholders: Vec<IrStakeholder>,
        source_names: Vec<String>,
        vocab: Vocabulary,
    ) -> Self {
        use crate::compile::{Instances, build};
        let declarations = build(
            &stakeholders,
            &source_names,
            &vocab,
            Instances::Declarations,
        )
        .info;
        let inner = build(&stakeholders, &source_names, &vocab, Instances::For(&[]));
        let source = ProgramSource {
            stakeholders,
            source_names,
            vocab,
            declarations,
        };
        Program {
            inner: Arc::new(inner),
            source: Arc::new(source),
            agents: Arc::from(Vec::new()),
        }
    }

    /// A program of `source`'s stakeholders, built for `agents`.
    pub(crate) fn from_source(source: ProgramSource, agents: &[AgentRef]) -> Program {
        let inner = crate::compile::build(
            &source.stakeholders,
            &source.source_names,
            &source.vocab,
            crate::compile::Instances::For(agents),
        );
        Program {
            inner: Arc::new(inner),
            source: Arc::new(source),
            agents: Arc::from(agents.to_vec()),
        }
    }

    /// The same stakeholders for these agents (a frame then has one row per agent, in this
    /// order): one instance of each bound stakeholder per matching agent, and every aggregate
    /// over them.
    pub fn with_agents(&self, agents: &[AgentRef]) -> Program {
        let s = &self.source;
        let inner = crate::compile::build(
            &s.stakeholders,
            &s.source_names,
            &s.vocab,
            crate::compile::Instances::For(agents),
        );
        Program {
            inner: Arc::new(inner),
            source: Arc::clone(&self.source),
            agents: Arc::from(agents.to_vec()),
        }
    }

    /// The agents the program is built for.
    pub fn agents(&self) -> &[AgentRef] {
        &self.agents
    }

    /// Every stakeholder as declared, in the order of the sources and of the blocks in each:
    /// a bound one once, as if for an agent with no signals (for reports of what a file
    /// declares).
    pub fn declarations(&self) -> &[StakeholderInfo] {
        &self.source.declarations
    }

    /// Every stakeholder as evaluated, in the order of the declarations (a bound one's
    /// instances in the agents' order).
    pub fn stakeholders(&self) -> &[StakeholderInfo] {
        &self.inner.info
    }

    pub fn stakeholder_index(&self, name: &str) -> Option<usize> {
        self.inner.info.iter().position(|s| s.name == name)
    }

    /// Every signal the stakeholders' text reads, in vocabulary order, whatever agents the
    /// program is built for ([`Self::reads_agent_signal`] tells an agent's row which of the
    /// agent signals it must hold).
    pub fn signals_used(&self) -> &[UsedSignal] {
        &self.inner.signals
    }

    /// Whether the program reads agent signal `id` of the agent in row `agent` of the frame
    /// (the agents it was built for, [`Self::with_agents`]): an aggregate over cyclists reads
    /// no car's signals.
    pub fn reads_agent_signal(&self, agent: usize, id: SignalId) -> bool {
        self.inner
            .loads
            .iter()
            .any(|l| l.id == id && l.agent.is_some_and(|a| a as usize == agent))
    }

    /// Number of instructions run per step (after constant folding).
    pub fn instruction_count(&self) -> usize {
        self.inner.instrs.len()
    }

    /// A fresh evaluator: timers at 0, no step taken yet.
    pub fn evaluator(&self) -> Evaluator {
        Evaluator {
            eval: Evaluation {
                program: Arc::clone(&self.inner),
                slots: self.inner.init.clone(),
                raw_scores: vec![f64::NAN; self.inner.plans.len()],
                scores: vec![0.0; self.inner.plans.len()],
                steps: 0,
                dt_s: 0.0,
            },
        }
    }

    /// The term's explanation template filled with the values of `ev`'s last step, e.g.
    /// "the car had been held up behind the road user ahead for 11.8 s, more than the 10 s
    /// tolerated". `None` when the term has no `explain`, the indices are out of range, or
    /// `ev` comes from another program.
    pub fn explain_term(&self, stakeholder: usize, term: usize, ev: &Evaluation) -> Option<String> {
        if !Arc::ptr_eq(&self.inner, &ev.program) {
            return None;
        }
        let pieces = self
            .inner
            .plans
            .get(stakeholder)?
            .templates
            .get(term)?
            .as_ref()?;
        let mut out = String::new();
        for p in pieces {
            match p {
                CPiece::Text(t) => out.push_str(t),
                CPiece::Value {
                    slot,
                    ty,
                    clamp,
                    decimals,
                    display,
                } => {
                    let mut v = ev.slots.get(s(*slot)).copied().unwrap_or(f64::NAN);
                    if *clamp {
                        v = ops::clamp01(v);
                    }
                    out.push_str(&format_value(v, *ty, *decimals, display.as_ref()));
                }
            }
        }
        Some(out)
    }
}

/// Errors of [`Evaluator::set_accumulator`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    #[error("unknown stakeholder `{name}`{hint}")]
    UnknownStakeholder { name: String, hint: String },
    #[error("stakeholder `{stakeholder}` has no timer `{name}`{hint}")]
    UnknownAccumulator {
        stakeholder: String,
        name: String,
        hint: String,
    },
    #[error("a timer value must be a finite number of seconds >= 0, got {value_s}")]
    BadValue { value_s: f64 },
}

/// Runs a program step by step. `Clone` makes an independent "what if" copy.
#[derive(Debug, Clone)]
pub struct Evaluator {
    eval: Evaluation,
}

impl Evaluator {
    /// Advances one step of `dt_s` seconds with this frame's signals and returns the result.
    /// A non-finite or negative `dt_s` counts as 0 (timers do not move). Allocation-free.
    pub fn step(&mut self, frame: &SignalFrame, dt_s: f64) -> &Evaluation {
        let dt = if dt_s.is_finite() && dt_s > 0.0 {
            dt_s
        } else {
            0.0
        };
        let Evaluation {
            program,
            slots,
            raw_scores,
            scores,
            steps,
            dt_s: last_dt,
        } = &mut self.eval;
        for l in &program.loads {
            let v = match l.agent {
                None => frame.get(l.id),
                Some(a) => frame.get_agent(a as usize, l.id),
            };
            slots[s(l.slot)] = if l.is_bool { ops::truthy(v) } else { v };
        }
        for ins in &program.instrs {
            exec(ins, slots, dt);
        }
        for (i, plan) in program.plans.iter().enumerate() {
            let (raw, score) = combine(plan, slots);
            raw_scores[i] = raw;
            scores[i] = score;
        }
        *steps += 1;
        *last_dt = dt;
        &self.eval
    }

    /// The result of the last step.
    pub fn evaluation(&self) -> &Evaluation {
        &self.eval
    }

    /// Sets a timer (e.g. to replay from a recorded state); takes effect from the next step.
    pub fn set_accumulator(
        &mut self,
        stakeholder: &str,
        name: &str,
        value_s: f64,
    ) -> Result<(), EvalError> {
        if !(value_s.is_finite() && value_s >= 0.0) {
            return Err(EvalError::BadValue { value_s });
        }
        let p = &self.eval.program;
        let Some(si) = p.info.iter().position(|s| s.name == stakeholder) else {
            let hint = did_you_mean(stakeholder, p.info.iter().map(|s| s.name.as_str()))
                .map(|h| format!("; {h}"))
                .unwrap_or_default();
            return Err(EvalError::UnknownStakeholder {
                name: stakeholder.to_string(),
                hint,
            });
        };
        let info = &p.info[si];
        let Some(ai) = info.accumulators.iter().position(|a| a.name == name) else {
            let hint = did_you_mean(name, info.accumulators.iter().map(|a| a.name.as_str()))
                .map(|h| format!("; {h}"))
                .unwrap_or_default();
            return Err(EvalError::UnknownAccumulator {
                stakeholder: stakeholder.to_string(),
                name: name.to_string(),
                hint,
            });
        };
        let slot = p.plans[si].acc_slots[ai];
        self.eval.slots[s(slot)] = value_s;
        Ok(())
    }

    /// Back to the fresh state: timers at 0, no step taken.
    pub fn reset(&mut self) {
        let e = &mut self.eval;
        e.slots.copy_from_slice(&e.program.init);
        e.raw_scores.fill(f64::NAN);
        e.scores.fill(0.0);
        e.steps = 0;
        e.dt_s = 0.0;
    }
}

/// (raw, published) score of one stakeholder: nested rules first, into their slots, then
/// the outer rule.
#[inline]
fn combine(plan: &ScorePlan, slots: &mut [f64]) -> (f64, f64) {
    for g in &plan.groups {
        let (raw, clamped) = apply(g.rule, &g.inputs, slots);
        slots[s(g.raw)] = raw;
        slots[s(g.clamped)] = clamped;
    }
    apply(plan.rule, &plan.inputs, slots)
}

/// A rule over its parts: the raw values combined as they are, and the clamped ones (each
/// part clamped to [0, 1], NaN → 0; the result clamped again).
#[inline]
fn apply(rule: CombinationRule, inputs: &[GroupInput], slots: &[f64]) -> (f64, f64) {
    let parts = inputs
        .iter()
        .map(|i| (slots[s(i.raw)], ops::clamp01(slots[s(i.clamped)]), i.weight));
    let (raw, score) = match rule {
        CombinationRule::Product => parts.fold((1.0, 1.0), |(r, c), (v, cv, _)| (r * v, c * cv)),
        CombinationRule::Min => parts.fold((f64::INFINITY, f64::INFINITY), |(r, c), (v, cv, _)| {
            (ops::min(r, v), ops::min(c, cv))
        }),
        CombinationRule::GeometricMean => parts.fold((1.0, 1.0), |(r, c), (v, cv, w)| {
            (r * v.powf(w), c * cv.powf(w))
        }),
        CombinationRule::ArithmeticMean => {
            parts.fold((0.0, 0.0), |(r, c), (v, cv, w)| (r + w * v, c + w * cv))
        }
    };
    (raw, ops::clamp01(score))
}

/// Read-only view of the last step.
#[derive(Debug, Clone)]
pub struct Evaluation {
    program: Arc<Compiled>,
    slots: Vec<f64>,
    raw_scores: Vec<f64>,
    scores: Vec<f64>,
    steps: u64,
    dt_s: f64,
}

impl Evaluation {
    /// The stakeholder's score in [0, 1]: its terms clamped to [0, 1] (NaN → 0), combined,
    /// clamped again. 0 before the first step and for an index out of range.
    pub fn score(&self, stakeholder: usize) -> f64 {
        self.scores.get(stakeholder).copied().unwrap_or(0.0)
    }

    /// The combination of the unclamped terms (may be outside [0, 1] or NaN); for diagnosis.
    pub fn raw_score(&self, stakeholder: usize) -> f64 {
        self.raw_scores
            .get(stakeholder)
            .copied()
            .unwrap_or(f64::NAN)
    }

    /// The value of rule `group` of the stakeholder's [`Combination`](crate::Combination) in
    /// [0, 1], as it enters the rule around it: group 0 is the score itself, a nested rule
    /// (`product(safety, comfort)` in `min(product(safety, comfort), lane)`) its own
    /// combination of its clamped parts, clamped. 0 before the first step and out of range.
    pub fn group(&self, stakeholder: usize, group: usize) -> f64 {
        if group == 0 {
            return self.score(stakeholder);
        }
        self.group_slot(stakeholder, group)
            .map_or(0.0, |(_, clamped)| ops::clamp01(self.slots[s(clamped)]))
    }

    /// A rule's combination of the unclamped values (group 0: [`raw_score`](Self::raw_score)).
    pub fn raw_group(&self, stakeholder: usize, group: usize) -> f64 {
        if group == 0 {
            return self.raw_score(stakeholder);
        }
        self.group_slot(stakeholder, group)
            .map_or(f64::NAN, |(raw, _)| self.slots[s(raw)])
    }

    fn group_slot(&self, stakeholder: usize, group: usize) -> Option<(Slot, Slot)> {
        *self
            .program
            .plans
            .get(stakeholder)?
            .group_slots
            .get(group)?
    }

    /// A term's value in [0, 1] (clamped as it enters the score; NaN → 0).
    pub fn term(&self, stakeholder: usize, term: usize) -> f64 {
        ops::clamp01(self.raw_term(stakeholder, term))
    }

    /// A term's value as computed, before clamping.
    pub fn raw_term(&self, stakeholder: usize, term: usize) -> f64 {
        self.program
            .plans
            .get(stakeholder)
            .and_then(|p| p.term_slots.get(term))
            .and_then(|&slot| self.slots.get(s(slot)))
            .copied()
            .unwrap_or(f64::NAN)
    }

    /// What the term read this step (signals, parameters, lets, timers; transitively), with
    /// values in SI and their types: the raw material for explanations.
    pub fn input_values(
        &self,
        stakeholder: usize,
        term: usize,
    ) -> impl Iterator<Item = InputValue<'_>> {
        self.program
            .info
            .get(stakeholder)
            .and_then(|i| i.terms.get(term))
            .into_iter()
            .flat_map(|t| t.inputs.iter())
            .map(|i| InputValue {
                name: &i.name,
                kind: i.kind,
                value: self.slots.get(s(i.slot)).copied().unwrap_or(f64::NAN),
                ty: i.ty,
            })
    }

    /// The stakeholder's timers and their values in seconds.
    pub fn accumulators(&self, stakeholder: usize) -> impl Iterator<Item = (&str, f64)> {
        let info = self.program.info.get(stakeholder);
        let plan = self.program.plans.get(stakeholder);
        info.into_iter()
            .zip(plan)
            .flat_map(|(i, p)| i.accumulators.iter().zip(&p.acc_slots))
            .map(|(a, &slot)| {
                (
                    a.name.as_str(),
                    self.slots.get(s(slot)).copied().unwrap_or(f64::NAN),
                )
            })
    }

    /// Steps taken since the evaluator was created or reset.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The time step the last step actually applied (0 if the given one was invalid).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
}

/// One input of a term at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputValue<'a> {
    pub name: &'a str,
    pub kind: InputKind,
    /// SI units; bools are 0 or 1; NaN when a signal was not provided.
    pub value: f64,
    pub ty: ValueType,
}

impl InputValue<'_> {
    /// The unit of a number (dimensionless for bools).
    pub fn unit(&self) -> Unit {
        match self.ty {
            ValueType::Number(u) => u,
            ValueType::Bool => Unit::DIMENSIONLESS,
        }
    }

    /// "12 m", "11.8 s", "yes".
    pub fn display(&self) -> String {
        format_value(self.value, self.ty, None, None)
    }
}
