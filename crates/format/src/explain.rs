//! "Why (not)?" at a step of a run (`GET /v1/runs/{id}/explain`), and the scoring of a
//! trajectory from any planner (`POST /v1/evaluate`).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use reasonable_episode::offline::{Evaluated, WouldReplan};
use reasonable_episode::records::{NamedValues, ReplanRecord};
use reasonable_supervisor::explain::Explain;

use crate::records::{DecisionView, ExplanationView, ReplanView, ScoreView};

/// One stakeholder at the explained step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StakeholderStateView {
    pub name: String,
    pub title: String,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub score: f64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub threshold: f64,
    /// `score - threshold`: above (positive) or below (negative) the threshold.
    #[serde(deserialize_with = "crate::number_or_null")]
    pub margin: f64,
    pub below: bool,
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub terms: NamedValues,
    /// Timers, s.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub accumulators: NamedValues,
    /// If the signals stayed as they are: when the score would first drop below its
    /// threshold, s (`null`: not within the horizon, or already below).
    pub would_cross_at_s: Option<f64>,
}

/// Why no replan happened although the run went on: the stakeholder nearest its threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct WhyNotView {
    pub nearest: String,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub margin: f64,
    pub would_cross_at_s: Option<f64>,
}

/// The explanation of a run at one time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ExplainView {
    pub run: u64,
    /// The time asked about, s.
    #[serde(deserialize_with = "crate::number_or_null")]
    pub requested_t_s: f64,
    /// The recorded step nearest to it.
    pub step: u64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub t_s: f64,
    /// The trigger's decision then (as in the step records).
    pub decision: DecisionView,
    pub stakeholders: Vec<StakeholderStateView>,
    /// Present when every score was at or above its threshold.
    pub why_not: Option<WhyNotView>,
    /// How far ahead crossings were projected, s.
    #[serde(deserialize_with = "crate::number_or_null")]
    pub horizon_s: f64,
    /// One plain-language sentence.
    pub sentence: String,
    /// The replan made at this step, if one was.
    pub replan: Option<ReplanView>,
}

impl ExplainView {
    pub fn new(
        run: u64,
        requested_t_s: f64,
        e: &Explain,
        replan: Option<&ReplanRecord>,
    ) -> ExplainView {
        ExplainView {
            run,
            requested_t_s,
            step: e.step,
            t_s: e.t_s,
            decision: e.decision.into(),
            stakeholders: e
                .stakeholders
                .iter()
                .map(|s| StakeholderStateView {
                    name: s.name.clone(),
                    title: s.title.clone(),
                    score: s.score,
                    threshold: s.threshold,
                    margin: s.margin,
                    below: s.below,
                    terms: s.terms.clone(),
                    accumulators: s.accumulators.clone(),
                    would_cross_at_s: s.would_cross_at_s,
                })
                .collect(),
            why_not: e.why_not.as_ref().map(|w| WhyNotView {
                nearest: w.nearest.clone(),
                margin: w.margin,
                would_cross_at_s: w.would_cross_at_s,
            }),
            horizon_s: e.horizon_s,
            sentence: e.sentence.clone(),
            replan: replan.map(ReplanView::from),
        }
    }
}

/// One evaluated instant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EvaluatedStepView {
    pub step: u64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub t_s: f64,
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub signals: NamedValues,
    pub stakeholders: Vec<ScoreView>,
    /// What the supervisor would decide (as in the step records).
    pub decision: DecisionView,
}

/// Where a replan would have been triggered, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct WouldReplanView {
    pub step: u64,
    #[serde(deserialize_with = "crate::number_or_null")]
    pub t_s: f64,
    /// Who and why (its fields appear at the top level).
    #[serde(flatten)]
    pub reason: ExplanationView,
}

impl From<&WouldReplan> for WouldReplanView {
    fn from(r: &WouldReplan) -> WouldReplanView {
        WouldReplanView {
            step: r.step,
            t_s: r.t_s,
            reason: (&r.explanation).into(),
        }
    }
}

/// Every instant's scores and where a replan would trigger.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EvaluationView {
    pub steps: Vec<EvaluatedStepView>,
    pub replans: Vec<WouldReplanView>,
    /// Each stakeholder's lowest score.
    #[schema(value_type = std::collections::HashMap<String, f64>)]
    pub min_score: NamedValues,
    /// Plain-language remarks, e.g. that the paper's scenario or stakeholders were used.
    pub notes: Vec<String>,
}

impl EvaluationView {
    pub fn new(e: &Evaluated, notes: Vec<String>) -> EvaluationView {
        EvaluationView {
            steps: e
                .steps
                .iter()
                .map(|s| EvaluatedStepView {
                    step: s.step,
                    t_s: s.t_s,
                    signals: s.signals.clone(),
                    stakeholders: s.stakeholders.iter().map(ScoreView::from).collect(),
                    decision: s.decision.into(),
                })
                .collect(),
            replans: e.replans.iter().map(WouldReplanView::from).collect(),
            min_score: e.min_score.clone(),
            notes,
        }
    }
}
