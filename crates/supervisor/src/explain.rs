//! "Why (not)?" at any recorded step: every stakeholder's state and, when no replan happened,
//! which stakeholder is nearest its threshold, by how much, and when it would cross if nothing
//! changed. Works from a [`StepRecord`] alone (its signals and timers), so it answers for
//! stored runs as well as live ones. The decision is the one the [`Supervisor`] recorded; the
//! states and projections use its rule and its reasons.

use reasonable_dsl::{Program, SignalFrame, StakeholderInfo, Vocabulary};

use crate::reasons::{Reasons, below_text};
use crate::records::{Explanation, NamedValues, StakeholderScore, StepRecord};
use crate::signals::agent_refs;
use crate::supervisor::is_misaligned;
use crate::trigger::{Decision, HeldBack};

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
    record: &StepRecord,
    replan: Option<&Explanation>,
    dt_s: f64,
    horizon_s: f64,
) -> Explain {
    let program = &program.with_agents(&agent_refs(
        record.agents.iter().map(|a| (a.id.as_str(), a.kind)),
    ));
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
    record: &'r StepRecord,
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
    record: &StepRecord,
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
    for (i, agent) in record.agents.iter().enumerate() {
        for (name, value) in agent.signals.iter() {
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
        (Decision::Replan, _) => format!(
            "Replanned at {t_s:.1} s: {} below threshold.",
            below.join(", ")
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::defaults;
    use crate::episode::Episode;
    use crate::supervisor::Mode;
    use reasonable_dsl::compile;

    fn paper_run(mode: Mode) -> (Program, Vec<StepRecord>) {
        let program = compile(&defaults::stakeholder_sources(), &Vocabulary::standard())
            .program
            .expect("the paper's stakeholders compile");
        let scenario = defaults::scenario().expect("the embedded scenario parses");
        let mut episode = Episode::new(scenario, Some(program.clone()), mode).expect("valid");
        let mut records = Vec::new();
        episode.run(|o| records.push(o.record.clone()));
        (program, records)
    }

    #[test]
    fn before_the_trigger_the_driver_is_nearest_and_projected_to_cross_on_time() {
        let (program, records) = paper_run(Mode::Supervised);
        let at_8 = records
            .iter()
            .find(|r| (r.t_s - 8.0).abs() < 1e-9)
            .expect("a step at 8 s");
        let e = explain_step(&program, at_8, None, 0.1, 30.0);
        let w = e.why_not.as_ref().expect("every score aligned at 8 s");
        assert_eq!(w.nearest, "driver");
        assert!(
            (w.margin - 0.3).abs() < 1e-12,
            "driver at 1.0 against 0.7: {}",
            w.margin
        );
        // Following is frozen, t_behind = 8.1 s keeps counting: it passes 11.783 s after
        // 37 more steps, at 11.7 s, the time the run really replanned.
        let cross = w.would_cross_at_s.expect("the driver would cross");
        assert!((cross - 11.7).abs() < 1e-9, "{cross}");
        assert!(
            e.sentence.contains("The driver is nearest, 0.30 above it"),
            "{}",
            e.sentence
        );
        let replan = records
            .iter()
            .find(|r| r.decision == Decision::Replan)
            .expect("a replan");
        assert!((replan.t_s - cross).abs() < 1e-9);
    }

    #[test]
    fn after_the_trigger_the_explanation_says_the_supervisor_is_disarmed() {
        let (program, records) = paper_run(Mode::Supervised);
        let held = records
            .iter()
            .find(|r| {
                matches!(
                    r.decision,
                    Decision::Held {
                        because: HeldBack::Disarmed
                    }
                )
            })
            .expect("a held step after the replan");
        let e = explain_step(&program, held, None, 0.1, 30.0);
        assert!(e.why_not.is_none());
        assert!(
            e.sentence.contains("waits for every score to recover"),
            "{}",
            e.sentence
        );
        let (program, records) = paper_run(Mode::Baseline);
        let late = records
            .iter()
            .rev()
            .find(|r| r.t_s < 20.0)
            .expect("a step before 20 s");
        let e = explain_step(&program, late, None, 0.1, 30.0);
        assert!(e.sentence.contains("baseline run"), "{}", e.sentence);
        assert!(e.stakeholders.iter().any(|s| s.name == "driver" && s.below));
    }
}
