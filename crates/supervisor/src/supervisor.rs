//! The one decision path: a step's signals -> every stakeholder's reasons -> the trigger ->
//! who is to blame -> the explanation. The closed loop, offline scoring, `reasonable eval`
//! and the explain endpoint ([`crate::explain`]) all ask [`Supervisor`], so "why did it
//! (not) replan?" has one answer everywhere.

use serde::{Deserialize, Serialize};

use reasonable_dsl::{Evaluation, Evaluator, Program, SignalFrame};

use crate::explanation::{Explanation, NamedValues, StakeholderScore};
use crate::reasons::Reasons;
use crate::rule::is_misaligned;
use crate::trigger::{Decision, HeldBack, ReplanPolicy, Trigger};

/// Whether the supervisor may replan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Scores below their thresholds trigger replans.
    Supervised,
    /// The paper's baseline controller: scores are evaluated and recorded, never acted on.
    Baseline,
}

impl Mode {
    pub const ALL: [Mode; 2] = [Mode::Supervised, Mode::Baseline];

    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Supervised => "supervised",
            Mode::Baseline => "baseline",
        }
    }

    /// The mode named `text` (`supervised` or `baseline`).
    pub fn parse(text: &str) -> Option<Mode> {
        Mode::ALL.into_iter().find(|m| m.as_str() == text)
    }
}

/// What the supervisor concluded at one step.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Every score is at or above its threshold.
    Aligned,
    /// Replan now, because of this (the stakeholder and term to blame, and the sentence).
    Replan(Box<Explanation>),
    /// A score is below its threshold, but no replan is made, for this reason.
    Held(HeldBack),
}

impl Verdict {
    /// The decision as recorded in a step.
    pub fn decision(&self) -> Decision {
        match self {
            Verdict::Aligned => Decision::Aligned,
            Verdict::Replan(_) => Decision::Replan,
            Verdict::Held(because) => Decision::Held { because: *because },
        }
    }
}

/// The supervisor of one run: the stakeholders' compiled reasons with their history, and the
/// trigger with its policy.
#[derive(Debug, Clone)]
pub struct Supervisor {
    reasons: Reasons,
    trigger: Trigger,
    mode: Mode,
    /// A response chosen by its predicted reasons is under way: a disarmed trigger is
    /// holding because the prediction still holds.
    response_under_way: bool,
}

impl Supervisor {
    /// `program` must have been compiled against the vocabulary its frames are filled in.
    pub fn new(program: Program, policy: ReplanPolicy, mode: Mode) -> Self {
        Self {
            reasons: Reasons::new(program),
            trigger: Trigger::new(policy),
            mode,
            response_under_way: false,
        }
    }

    pub fn program(&self) -> &Program {
        self.reasons.program()
    }

    /// Replans decided so far.
    pub fn replans(&self) -> u32 {
        self.trigger.replans()
    }

    /// Evaluates every stakeholder on the signals of the step at `t_s` (which lasted `dt_s`)
    /// and decides: aligned, replan (with the explanation), or held back and why.
    pub fn step(&mut self, frame: &SignalFrame, t_s: f64, dt_s: f64) -> Verdict {
        self.reasons.step(frame, t_s, dt_s);
        let misaligned = self.any_misaligned();
        let decision = match self.mode {
            Mode::Supervised => self.trigger.update(t_s, misaligned),
            Mode::Baseline if misaligned => Decision::Held {
                because: HeldBack::SupervisionOff,
            },
            Mode::Baseline => Decision::Aligned,
        };
        match decision {
            Decision::Aligned => {
                self.response_under_way = false;
                Verdict::Aligned
            }
            Decision::Held {
                because: HeldBack::Disarmed,
            } if self.response_under_way => Verdict::Held(HeldBack::AsPredicted),
            Decision::Held { because } => Verdict::Held(because),
            // The trigger fires only when some stakeholder is misaligned, and `blame` finds
            // the one furthest below (a NaN score first), so there is always one to blame.
            Decision::Replan => match self.reasons.blame() {
                Some(blame) => Verdict::Replan(Box::new(self.reasons.explain(blame, t_s))),
                None => Verdict::Aligned,
            },
        }
    }

    /// The replan the last [`Verdict::Replan`] asked for found no path: ask again after the
    /// policy's minimum interval while the misalignment lasts.
    pub fn replan_failed(&mut self) {
        self.trigger.replan_failed();
    }

    /// A response chosen by its predicted reasons was adopted (or the current plan kept):
    /// until the run departs from its prediction, holding is for that reason.
    pub fn response_under_way(&mut self) {
        self.response_under_way = true;
    }

    /// The run departed from the response's prediction: a new decision may fire.
    pub fn rearm(&mut self) {
        self.response_under_way = false;
        self.trigger.rearm();
    }

    /// The stakeholders' evaluator, timers and all (a rollout continues from a clone).
    pub fn evaluator(&self) -> &Evaluator {
        self.reasons.evaluator()
    }

    /// The step at which the run ends (goal, collision or time limit): evaluated like any
    /// other, but nothing is replanned.
    pub fn final_step(&mut self, frame: &SignalFrame, t_s: f64, dt_s: f64) -> Verdict {
        self.reasons.step(frame, t_s, dt_s);
        if self.any_misaligned() {
            Verdict::Held(HeldBack::RunEnded)
        } else {
            Verdict::Aligned
        }
    }

    /// The decision recorded when a run stops on the scores as they are: aligned, or held
    /// back because the run ended.
    pub fn decision_at_end(&self) -> Decision {
        if self.any_misaligned() {
            Decision::Held {
                because: HeldBack::RunEnded,
            }
        } else {
            Decision::Aligned
        }
    }

    fn any_misaligned(&self) -> bool {
        self.reasons
            .scores_and_thresholds()
            .any(|(score, threshold)| is_misaligned(score, threshold))
    }

    /// The last step's evaluation (scores, terms, timers, the values terms read).
    pub fn evaluation(&self) -> &Evaluation {
        self.reasons.evaluation()
    }

    /// Every stakeholder's score, terms and timers at the last step (for the step record).
    pub fn record(&self) -> Vec<StakeholderScore> {
        self.reasons.record()
    }

    /// Every stakeholder's score at the last step.
    pub fn scores(&self) -> NamedValues {
        self.reasons.scores()
    }

    /// Every stakeholder's lowest score so far (NaN before the first step).
    pub fn min_scores(&self) -> NamedValues {
        self.reasons.min_scores()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use reasonable_dsl::{AgentRef, Vocabulary, compile};

    /// The paper's stakeholders for the paper's one cyclist, `c1`.
    fn paper(mode: Mode) -> (Supervisor, Vocabulary) {
        let vocabulary = Vocabulary::standard();
        let program = compile(&crate::paper::stakeholder_sources(), &vocabulary)
            .program
            .expect("the paper's stakeholders compile")
            .with_agents(&[AgentRef {
                id: "c1".into(),
                kind: "cyclist".into(),
            }]);
        (
            Supervisor::new(program, ReplanPolicy::default(), mode),
            vocabulary,
        )
    }

    /// Following the cyclist at 9.7 m: the driver's t_behind grows by dt each step.
    fn following(vocabulary: &Vocabulary) -> SignalFrame {
        let mut frame = SignalFrame::with_agents(vocabulary, 1);
        let id = |name| vocabulary.id(name).expect("a signal");
        for (name, value) in [
            ("ref_distance", 9.7),
            ("ref_gap", 9.7),
            ("same_direction", 1.0),
            ("following", 1.0),
        ] {
            frame.set_agent(0, id(name), value);
        }
        frame.set(id("lateral_offset"), 1.0);
        frame
    }

    #[test]
    fn the_rule_counts_nan_and_only_strictly_lower_scores() {
        assert!(is_misaligned(0.69, 0.7));
        assert!(!is_misaligned(0.7, 0.7));
        assert!(is_misaligned(f64::NAN, 0.7));
    }

    #[test]
    fn one_path_decides_replans_and_holds_and_explains_the_replan() {
        let (mut supervised, vocabulary) = paper(Mode::Supervised);
        let (mut baseline, _) = paper(Mode::Baseline);
        let frame = following(&vocabulary);
        let mut replans = Vec::new();
        let mut held_by_baseline = 0;
        for k in 0..150 {
            let t_s = f64::from(k) * 0.1;
            if let Verdict::Replan(why) = supervised.step(&frame, t_s, 0.1) {
                replans.push((t_s, why));
            }
            match baseline.step(&frame, t_s, 0.1) {
                Verdict::Replan(_) => panic!("a baseline never replans"),
                Verdict::Held(HeldBack::SupervisionOff) => held_by_baseline += 1,
                _ => {}
            }
        }
        // t_behind = (k + 1) 0.1 s passes 11.783 s at k = 117: one replan, then disarmed.
        assert_eq!(replans.len(), 1);
        let (t_s, why) = &replans[0];
        assert!((t_s - 11.7).abs() < 1e-9, "{t_s}");
        assert_eq!(why.stakeholder, "driver");
        assert_eq!(why.term, "efficiency");
        assert_eq!(held_by_baseline, 150 - 117);
        assert_eq!(
            supervised.decision_at_end(),
            Decision::Held {
                because: HeldBack::RunEnded
            }
        );
    }
}
