//! "Why (not)?" at any recorded step: every stakeholder's state and, when no replan happened,
//! which stakeholder is nearest its threshold, by how much, and when it would cross if nothing
//! changed. Works from what a step recorded alone ([`RecordedStep`]: its signals, scores and
//! timers), so it answers for stored runs as well as live ones. The decision is the one the
//! [`crate::Supervisor`] recorded; the states and projections use its rule and its reasons.

use reasonable_dsl::{AgentRef, Program, SignalFrame, StakeholderInfo, Vocabulary};

use crate::explanation::{Explanation, NamedValues, StakeholderScore};
use crate::reasons::{Reasons, below_text, replanned_because};
use crate::rule::is_misaligned;
use crate::trigger::{Decision, HeldBack};

/// What one step recorded that an explanation reads: its time and decision, the agents the
/// program was built for, the signals (the standard vocabulary's names; anything else is
/// ignored) and every stakeholder's score, terms and timers.
#[derive(Debug, Clone, Copy)]
pub struct RecordedStep<'a> {
    pub step: u64,
    pub t_s: f64,
    pub decision: Decision,
    /// The run's agents in the recorded order (the program is built for them).
    pub agents: &'a [AgentRef],
    pub signals: &'a NamedValues,
    /// Each agent's signals, in the order of `agents`.
    pub agent_signals: &'a [&'a NamedValues],
    pub stakeholders: &'a [StakeholderScore],
}

/// One stakeholder at the explained step.
#[derive(Debug, Clone, PartialEq)]
pub struct StakeholderState {
    pub name: String,
    pub title: String,
    pub score: f64,
    pub threshold: f64,
    /// `score - threshold`: how far above (positive) or below (negative) its threshold.
    pub margin: f64,
    pub below: bool,
    pub terms: NamedValues,
    pub accumulators: NamedValues,
    /// If the signals stayed as they are: when the score would first drop below its
    /// threshold, s (None: not within the projection horizon, or already below).
    pub would_cross_at_s: Option<f64>,
}

/// Why no replan happened at a step where every score was aligned.
#[derive(Debug, Clone, PartialEq)]
pub struct WhyNot {
    /// The stakeholder nearest its threshold.
    pub nearest: String,
    pub margin: f64,
    pub would_cross_at_s: Option<f64>,
}

/// The explanation of one recorded step.
#[derive(Debug, Clone, PartialEq)]
pub struct Explain {
    pub step: u64,
    pub t_s: f64,
    pub decision: Decision,
    pub stakeholders: Vec<StakeholderState>,
    /// Present when every score was at or above its threshold.
    pub why_not: Option<WhyNot>,
    /// How far ahead crossings were projected, s.
    pub horizon_s: f64,
    /// One plain-language sentence.
    pub sentence: String,
}

/// Explains `record`, a step of a run of `program` with time step `dt_s`, projecting "if
/// nothing changed" up to `horizon_s` ahead: the record's signals are held (time runs on) and
/// its timers keep counting from their recorded values, through the supervisor's own
/// reasons. `replan` is the replan recorded at this step, if there was one: its sentence is
/// the answer.
pub fn explain_step(
    program: &Program,
    record: &RecordedStep<'_>,
    replan: Option<&Explanation>,
    dt_s: f64,
    horizon_s: f64,
) -> Explain {
    let program = &program.with_agents(record.agents);
    let stakeholders = program.stakeholders();
    let crossings = project_crossings(program, record, dt_s, horizon_s);
    let states: Vec<StakeholderState> = stakeholders
        .iter()
        .enumerate()
        .map(|(i, info)| {
            let recorded = recorded_score(record, info);
            let score = recorded.map_or(f64::NAN, |s| s.score);
            StakeholderState {
                name: info.name.clone(),
                title: info.title.clone(),
                score,
                threshold: info.threshold,
                margin: score - info.threshold,
                below: is_misaligned(score, info.threshold),
                terms: recorded.map(|s| s.terms.clone()).unwrap_or_default(),
                accumulators: recorded.map(|s| s.accumulators.clone()).unwrap_or_default(),
                would_cross_at_s: crossings.get(i).copied().flatten(),
            }
        })
        .collect();
    let t = record.t_s;
    let why_not = if states.iter().all(|s| !s.below) {
        states
            .iter()
            // Equal margins (all at 1.0, say) go to the one that would cross first.
            .min_by(|a, b| {
                let cross = |s: &StakeholderState| s.would_cross_at_s.unwrap_or(f64::INFINITY);
                if (a.margin - b.margin).abs() <= 1e-9 {
                    cross(a).total_cmp(&cross(b))
                } else {
                    a.margin.total_cmp(&b.margin)
                }
            })
            .map(|s| WhyNot {
                nearest: s.name.clone(),
                margin: s.margin,
                would_cross_at_s: s.would_cross_at_s,
            })
    } else {
        None
    };
    let sentence = match replan {
        Some(why) => why.sentence.clone(),
        None => sentence(t, &record.decision, &states, why_not.as_ref(), horizon_s),
    };
    Explain {
        step: record.step,
        t_s: t,
        decision: record.decision,
        stakeholders: states,
        why_not,
        horizon_s,
        sentence,
    }
}

/// The record's score of `info`. A record from before stakeholders were bound to agents names
/// a bound one as declared (`cyclist` for today's `cyclist[c1]`).
fn recorded_score<'r>(
    record: &RecordedStep<'r>,
    info: &StakeholderInfo,
) -> Option<&'r StakeholderScore> {
    record
        .stakeholders
        .iter()
        .find(|s| s.name == info.name)
        .or_else(|| {
            info.agent.as_ref()?;
            record
                .stakeholders
                .iter()
                .find(|s| s.name == info.declared_as)
        })
}

/// Per stakeholder (program order): the first projected time its score is below its
/// threshold, for those at or above it now.
fn project_crossings(
    program: &Program,
    record: &RecordedStep<'_>,
    dt_s: f64,
    horizon_s: f64,
) -> Vec<Option<f64>> {
    let stakeholders = program.stakeholders();
    let mut result = vec![None; stakeholders.len()];
    if !(dt_s.is_finite() && dt_s > 0.0 && horizon_s.is_finite() && horizon_s > 0.0) {
        return result;
    }
    let vocabulary = Vocabulary::standard();
    let mut frame = SignalFrame::with_agents(&vocabulary, record.agents.len());
    // Recorded signals are the standard vocabulary's; anything else is ignored.
    for (name, value) in record.signals.iter() {
        let _ = frame.set_by_name(&vocabulary, name, value);
    }
    for (i, signals) in record.agent_signals.iter().enumerate() {
        for (name, value) in signals.iter() {
            if let Some(id) = vocabulary.id(name) {
                frame.set_agent(i, id, value);
            }
        }
    }
    let mut reasons = Reasons::new(program.clone());
    for info in stakeholders {
        for (name, value) in recorded_score(record, info)
            .iter()
            .flat_map(|s| s.accumulators.iter())
        {
            let _ = reasons
                .evaluator_mut()
                .set_accumulator(&info.name, name, value);
        }
    }
    let t_id = vocabulary.id("t");
    let pending: Vec<bool> = stakeholders
        .iter()
        .map(|info| {
            recorded_score(record, info).is_some_and(|s| !is_misaligned(s.score, info.threshold))
        })
        .collect();
    let steps = (horizon_s / dt_s).ceil() as u64;
    for k in 1..=steps {
        let t = record.t_s + k as f64 * dt_s;
        if let Some(id) = t_id {
            frame.set(id, t);
        }
        reasons.step(&frame, t, dt_s);
        let ev = reasons.evaluation();
        for (i, info) in stakeholders.iter().enumerate() {
            if pending[i] && result[i].is_none() && is_misaligned(ev.score(i), info.threshold) {
                result[i] = Some(t);
            }
        }
        if (0..stakeholders.len()).all(|i| !pending[i] || result[i].is_some()) {
            break;
        }
    }
    result
}

fn sentence(
    t_s: f64,
    decision: &Decision,
    states: &[StakeholderState],
    why_not: Option<&WhyNot>,
    horizon_s: f64,
) -> String {
    let title = |name: &str| {
        states
            .iter()
            .find(|s| s.name == name)
            .map_or(name, |s| s.title.as_str())
            .to_owned()
    };
    let below: Vec<String> = states
        .iter()
        .filter(|s| s.below)
        .map(|s| {
            format!(
                "{} at {} (threshold {:.2})",
                s.title,
                below_text(s.score, s.threshold),
                s.threshold
            )
        })
        .collect();
    match (decision, why_not) {
        // A replan's own sentence is its record's; this is what a step says without it.
        (Decision::Replan, _) => replanned_because(
            t_s,
            &format!(
                "{} fell below {}",
                below.join(", "),
                if below.len() == 1 {
                    "its threshold"
                } else {
                    "their thresholds"
                }
            ),
        ),
        (Decision::Held { because }, _) => {
            let why = match because {
                HeldBack::Disarmed => {
                    "the supervisor already replanned for this misalignment and waits for every \
                     score to recover before it replans again"
                }
                HeldBack::TooSoon => "the minimum interval since the last replan has not passed",
                HeldBack::MaxReplans => "the run's replan budget is used up",
                HeldBack::SupervisionOff => "this is a baseline run: supervision never replans",
                HeldBack::RunEnded => "the run ended at this step",
                HeldBack::AsPredicted => {
                    "the response under way predicted this, and every score is at or above \
                     what its rollout said (see the last replan's decision)"
                }
            };
            format!(
                "No replan at {t_s:.1} s although {} {} below threshold: {why}.",
                below.join(", "),
                if below.len() == 1 { "is" } else { "are" }
            )
        }
        (Decision::Aligned, Some(w)) => {
            let when = match w.would_cross_at_s {
                Some(c) => format!("if nothing changed it would cross at {c:.1} s"),
                None => format!("if nothing changed it would not cross within {horizon_s:.0} s"),
            };
            format!(
                "No replan at {t_s:.1} s: every score is at or above its threshold. {} is nearest, \
                 {:.2} above it; {when}.",
                capitalise(&title(&w.nearest)),
                w.margin
            )
        }
        (Decision::Aligned, None) => {
            format!("No replan at {t_s:.1} s: no stakeholder is evaluated.")
        }
    }
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
        .unwrap_or_default()
}
