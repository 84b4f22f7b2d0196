//! The supervisor's side of the stakeholder program: feeding it each step's signals, reading
//! every score, and attributing a misalignment to a stakeholder and a term. Used only through
//! [`crate::Supervisor`], the one decision path.

use reasonable_dsl::{CombinationRule, Evaluation, Evaluator, Program, SignalFrame};

use crate::explanation::{BelowThreshold, Explanation, InputValue, NamedValues, StakeholderScore};
use crate::rule::is_misaligned;

/// A compiled stakeholder program being evaluated step by step, with the per-stakeholder
/// history the explanations need.
#[derive(Debug, Clone)]
pub(crate) struct Reasons {
    program: Program,
    evaluator: Evaluator,
    previous_scores: Vec<f64>,
    /// When each stakeholder's current decline started, s.
    falling_since_s: Vec<Option<f64>>,
    min_scores: Vec<f64>,
}

impl Reasons {
    pub(crate) fn new(program: Program) -> Self {
        let n = program.stakeholders().len();
        let evaluator = program.evaluator();
        Self {
            program,
            evaluator,
            previous_scores: vec![f64::NAN; n],
            falling_since_s: vec![None; n],
            min_scores: vec![f64::INFINITY; n],
        }
    }

    pub(crate) fn program(&self) -> &Program {
        &self.program
    }

    pub(crate) fn evaluation(&self) -> &Evaluation {
        self.evaluator.evaluation()
    }

    /// The evaluator, to resume it from recorded timers.
    pub(crate) fn evaluator(&self) -> &Evaluator {
        &self.evaluator
    }

    pub(crate) fn evaluator_mut(&mut self) -> &mut Evaluator {
        &mut self.evaluator
    }

    /// Evaluates every stakeholder on the signals of the step at `t_s` (no allocation).
    pub(crate) fn step(&mut self, frame: &SignalFrame, t_s: f64, dt_s: f64) {
        let evaluation = self.evaluator.step(frame, dt_s);
        for (i, prev) in self.previous_scores.iter_mut().enumerate() {
            let score = evaluation.score(i);
            if score < *prev {
                // A decline started at the previous step unless one was already under way.
                self.falling_since_s[i].get_or_insert(t_s - dt_s);
            } else {
                self.falling_since_s[i] = None;
            }
            *prev = score;
            self.min_scores[i] = self.min_scores[i].min(score);
        }
    }

    /// `(score, threshold)` of every stakeholder at the last step.
    pub(crate) fn scores_and_thresholds(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        let ev = self.evaluator.evaluation();
        self.program
            .stakeholders()
            .iter()
            .enumerate()
            .map(move |(i, s)| (ev.score(i), s.threshold))
    }

    /// Every stakeholder's score, terms and timers at the last step (for the step record).
    pub(crate) fn record(&self) -> Vec<StakeholderScore> {
        let ev = self.evaluator.evaluation();
        self.program
            .stakeholders()
            .iter()
            .enumerate()
            .map(|(i, s)| StakeholderScore {
                name: s.name.clone(),
                score: ev.score(i),
                threshold: s.threshold,
                terms: NamedValues(
                    s.terms
                        .iter()
                        .enumerate()
                        .map(|(t, term)| (term.name.clone(), ev.term(i, t)))
                        .collect(),
                ),
                accumulators: NamedValues(
                    ev.accumulators(i).map(|(n, v)| (n.to_owned(), v)).collect(),
                ),
            })
            .collect()
    }

    pub(crate) fn scores(&self) -> NamedValues {
        let ev = self.evaluator.evaluation();
        NamedValues(
            self.program
                .stakeholders()
                .iter()
                .enumerate()
                .map(|(i, s)| (s.name.clone(), ev.score(i)))
                .collect(),
        )
    }

    pub(crate) fn min_scores(&self) -> NamedValues {
        NamedValues(
            self.program
                .stakeholders()
                .iter()
                .zip(&self.min_scores)
                .map(|(s, m)| (s.name.clone(), if m.is_finite() { *m } else { f64::NAN }))
                .collect(),
        )
    }

    /// Who is responsible for a misalignment at the last step: the misaligned stakeholder
    /// furthest below its threshold (ties: the first declared; a NaN score counts as furthest)
    /// and, within it, the term that pulls its score down most. `None` when none is
    /// misaligned.
    pub(crate) fn blame(&self) -> Option<Blame> {
        let ev = self.evaluator.evaluation();
        let stakeholders = self.program.stakeholders();
        let mut best: Option<(usize, f64)> = None;
        for (i, s) in stakeholders.iter().enumerate() {
            let score = ev.score(i);
            if !is_misaligned(score, s.threshold) {
                continue;
            }
            let deficit = if score.is_nan() {
                f64::INFINITY
            } else {
                s.threshold - score
            };
            if best.is_none_or(|(_, d)| deficit > d) {
                best = Some((i, deficit));
            }
        }
        let (s, _) = best?;
        let info = &stakeholders[s];
        let term = (0..info.terms.len())
            .map(|t| (t, shortfall(info.rule, ev.term(s, t), info.terms[t].weight)))
            .fold(None::<(usize, f64)>, |acc, (t, f)| match acc {
                Some((_, best_f)) if best_f >= f => acc,
                _ => Some((t, f)),
            })
            .map_or(0, |(t, _)| t);
        Some(Blame {
            stakeholder: s,
            term,
        })
    }

    /// The explanation of a misalignment at the last step, attributed by [`Self::blame`].
    pub(crate) fn explain(&self, blame: Blame, t_s: f64) -> Explanation {
        let ev = self.evaluator.evaluation();
        let stakeholders = self.program.stakeholders();
        let info = &stakeholders[blame.stakeholder];
        let term = &info.terms[blame.term];
        let score = ev.score(blame.stakeholder);
        let term_value = ev.term(blame.stakeholder, blame.term);
        let because = self.program.explain_term(blame.stakeholder, blame.term, ev);
        let inputs: Vec<InputValue> = ev
            .input_values(blame.stakeholder, blame.term)
            .map(|v| InputValue {
                name: v.name.to_owned(),
                value: v.value,
                unit: v.unit().to_string(),
            })
            .collect();
        let detail = because.unwrap_or_else(|| {
            ev.input_values(blame.stakeholder, blame.term)
                .map(|v| format!("{} = {}", v.name, v.display()))
                .collect::<Vec<_>>()
                .join(", ")
        });
        let threshold = info.threshold;
        let who = possessive(&info.title);
        let score_text = below_text(score, threshold);
        let because = if info.terms.len() == 1 {
            format!(
                "{who} {} fell to {score_text} (threshold {threshold:.2}): {detail}",
                term.title
            )
        } else {
            format!(
                "{who} score fell to {score_text} (threshold {threshold:.2}), driven by {} at \
                 {term_value:.2}: {detail}",
                term.title
            )
        };
        let sentence = replanned_because(t_s, &because);
        let also_below = stakeholders
            .iter()
            .enumerate()
            .filter(|&(i, s)| i != blame.stakeholder && is_misaligned(ev.score(i), s.threshold))
            .map(|(i, s)| BelowThreshold {
                stakeholder: s.name.clone(),
                score: ev.score(i),
                threshold: s.threshold,
            })
            .collect();
        Explanation {
            stakeholder: info.name.clone(),
            stakeholder_title: info.title.clone(),
            term: term.name.clone(),
            term_title: term.title.clone(),
            score,
            threshold: info.threshold,
            term_value,
            inputs,
            falling_since_s: self.falling_since_s[blame.stakeholder],
            also_below,
            scores: self.scores(),
            sentence,
        }
    }
}

/// Which stakeholder and term a misalignment is attributed to (indices into the program).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Blame {
    pub(crate) stakeholder: usize,
    pub(crate) term: usize,
}

/// How much a term with value `value` (in [0, 1]) and normalised weight `weight` pulls its
/// stakeholder's score down under `rule`; the largest is the one to blame.
fn shortfall(rule: CombinationRule, value: f64, weight: f64) -> f64 {
    match rule {
        // log of the factor: the term whose removal would raise the product most.
        CombinationRule::Product => -value.max(f64::MIN_POSITIVE).ln(),
        CombinationRule::GeometricMean => -weight * value.max(f64::MIN_POSITIVE).ln(),
        // Only the minimum matters; the lowest term is the binding one.
        CombinationRule::Min => 1.0 - value,
        CombinationRule::ArithmeticMean => weight * (1.0 - value),
    }
}

/// The one sentence that says a replan happened and why: "Replanned at 11.7 s because ...".
pub(crate) fn replanned_because(t_s: f64, because: &str) -> String {
    format!("Replanned at {t_s:.1} s because {because}.")
}

/// A score below its threshold, with enough decimals to show that it is below (0.698 is
/// "0.698", not "0.70", against 0.70).
pub(crate) fn below_text(score: f64, threshold: f64) -> String {
    let two = format!("{score:.2}");
    if is_misaligned(score, threshold) && two >= format!("{threshold:.2}") {
        format!("{score:.3}")
    } else {
        two
    }
}

/// "the driver" -> "the driver's"; "the road users" -> "the road users'".
fn possessive(title: &str) -> String {
    if title.ends_with('s') {
        format!("{title}'")
    } else {
        format!("{title}'s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shortfall_ranks_terms_as_their_rule_combines_them() {
        // Product: 0.5 * 0.9 -> blaming 0.5 (raising it to 1 gains most).
        assert!(
            shortfall(CombinationRule::Product, 0.5, 1.0)
                > shortfall(CombinationRule::Product, 0.9, 1.0)
        );
        // Weighted geometric mean: a heavier weight can outweigh a lower value.
        let light = shortfall(CombinationRule::GeometricMean, 0.6, 0.1);
        let heavy = shortfall(CombinationRule::GeometricMean, 0.8, 0.9);
        assert!(heavy > light);
        assert_eq!(
            shortfall(CombinationRule::Product, 0.0, 1.0),
            -f64::MIN_POSITIVE.ln()
        );
        assert_eq!(possessive("the driver"), "the driver's");
        assert_eq!(below_text(0.698, 0.7), "0.698");
        assert_eq!(below_text(0.69, 0.7), "0.69");
        assert_eq!(below_text(0.2, 0.7), "0.20");
        assert_eq!(possessive("the road users"), "the road users'");
    }
}
