//! When to replan: the paper's rule `min_i R_i < τ_i` (written once, as
//! [`crate::is_misaligned`]) plus the anti-thrashing policy.
//!
//! A trigger fires when any stakeholder's score is below its threshold while the trigger is
//! armed and the minimum interval since the last replan has passed. After firing it is
//! disarmed; it re-arms only once *every* score is back at or above its threshold (the
//! paper: one replan per misalignment episode), or when the replan found no path: then it
//! tries again once the minimum interval has passed (the world may have opened a way, e.g.
//! oncoming traffic has gone by), within the run's budget.

use serde::{Deserialize, Serialize};

use reasonable_base::settings::{SettingError, Validator};

/// The replan policy: anti-thrashing rules on top of the threshold test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplanPolicy {
    /// Minimum time between two replans, s. A trigger condition inside it is recorded as
    /// held back, not fired.
    pub min_interval_s: f64,
    /// At most this many replans in a run (0 = no replans at all, scores are still recorded).
    pub max_replans: u32,
}

impl Default for ReplanPolicy {
    fn default() -> Self {
        Self {
            min_interval_s: 2.0,
            max_replans: 10,
        }
    }
}

impl ReplanPolicy {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("min_interval_s", self.min_interval_s, 0.0, 1e4);
        v.check_count("max_replans", self.max_replans as usize, 0, 1000);
        v.finish()
    }
}

/// Why a step with a score below its threshold did not replan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeldBack {
    /// Already replanned for this misalignment; waiting for every score to recover.
    Disarmed,
    /// Inside `min_interval_s` of the last replan.
    TooSoon,
    /// `max_replans` reached.
    MaxReplans,
    /// The run is a baseline: supervision never replans.
    SupervisionOff,
    /// The run ended at this step (goal, collision or time limit): nothing is replanned.
    RunEnded,
    /// Under the `reasons` decision policy: the response under way predicted this (every
    /// score at or above what its rollout said, within its horizon), so no new decision.
    AsPredicted,
}

/// The trigger's decision for one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "decision")]
pub enum Decision {
    /// Every score is at or above its threshold.
    Aligned,
    /// Some score is below its threshold and a replan fires now.
    Replan,
    /// Some score is below its threshold but the policy holds the replan back.
    Held { because: HeldBack },
}

/// The trigger's state across steps.
#[derive(Debug, Clone)]
pub(crate) struct Trigger {
    policy: ReplanPolicy,
    armed: bool,
    last_replan_t_s: Option<f64>,
    replans: u32,
}

impl Trigger {
    pub(crate) fn new(policy: ReplanPolicy) -> Self {
        Self {
            policy,
            armed: true,
            last_replan_t_s: None,
            replans: 0,
        }
    }

    pub(crate) fn replans(&self) -> u32 {
        self.replans
    }

    /// Decides for the step at `t_s`, given whether any stakeholder is misaligned there
    /// ([`crate::is_misaligned`]).
    pub(crate) fn update(&mut self, t_s: f64, misaligned: bool) -> Decision {
        if !misaligned {
            self.armed = true;
            return Decision::Aligned;
        }
        if !self.armed {
            return Decision::Held {
                because: HeldBack::Disarmed,
            };
        }
        if self.replans >= self.policy.max_replans {
            return Decision::Held {
                because: HeldBack::MaxReplans,
            };
        }
        if let Some(last) = self.last_replan_t_s
            && t_s - last < self.policy.min_interval_s
        {
            return Decision::Held {
                because: HeldBack::TooSoon,
            };
        }
        self.armed = false;
        self.last_replan_t_s = Some(t_s);
        self.replans += 1;
        Decision::Replan
    }

    /// The last replan found no path (the old one was kept): try again after the minimum
    /// interval while the misalignment lasts.
    pub(crate) fn replan_failed(&mut self) {
        self.armed = true;
    }

    /// The run departed from what the last decision predicted: a new decision may fire
    /// (after the minimum interval, within the budget).
    pub(crate) fn rearm(&mut self) {
        self.armed = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::is_misaligned;

    fn decide(trigger: &mut Trigger, t_s: f64, scores: &[f64]) -> Decision {
        trigger.update(t_s, scores.iter().any(|&s| is_misaligned(s, 0.7)))
    }

    #[test]
    fn fires_once_then_rearms_only_when_every_score_recovers() {
        let mut trigger = Trigger::new(ReplanPolicy {
            min_interval_s: 0.0,
            max_replans: 10,
        });
        assert_eq!(
            decide(&mut trigger, 0.0, &[1.0, 0.9, 0.7]),
            Decision::Aligned
        );
        assert_eq!(
            decide(&mut trigger, 0.1, &[1.0, 0.9, 0.69]),
            Decision::Replan
        );
        assert!(!trigger.armed);
        // Still below, and another stakeholder drops too: no second replan.
        assert_eq!(
            decide(&mut trigger, 0.2, &[0.5, 0.9, 0.69]),
            Decision::Held {
                because: HeldBack::Disarmed
            }
        );
        // One recovers but another is still below: still disarmed.
        assert_eq!(
            decide(&mut trigger, 0.3, &[0.5, 0.9, 1.0]),
            Decision::Held {
                because: HeldBack::Disarmed
            }
        );
        assert_eq!(
            decide(&mut trigger, 0.4, &[0.7, 0.9, 1.0]),
            Decision::Aligned
        );
        assert!(trigger.armed);
        assert_eq!(
            decide(&mut trigger, 0.5, &[0.1, 1.0, 1.0]),
            Decision::Replan
        );
        assert_eq!(trigger.replans(), 2);
    }

    #[test]
    fn minimum_interval_and_budget_hold_replans_back() {
        let mut trigger = Trigger::new(ReplanPolicy {
            min_interval_s: 2.0,
            max_replans: 2,
        });
        assert_eq!(decide(&mut trigger, 1.0, &[0.1]), Decision::Replan);
        assert_eq!(decide(&mut trigger, 1.1, &[1.0]), Decision::Aligned);
        assert_eq!(
            decide(&mut trigger, 2.9, &[0.1]),
            Decision::Held {
                because: HeldBack::TooSoon
            }
        );
        assert_eq!(decide(&mut trigger, 3.0, &[0.1]), Decision::Replan);
        assert_eq!(decide(&mut trigger, 3.1, &[1.0]), Decision::Aligned);
        assert_eq!(
            decide(&mut trigger, 9.0, &[0.1]),
            Decision::Held {
                because: HeldBack::MaxReplans
            }
        );
    }

    #[test]
    fn a_failed_replan_is_tried_again_after_the_interval() {
        let mut trigger = Trigger::new(ReplanPolicy {
            min_interval_s: 2.0,
            max_replans: 3,
        });
        assert_eq!(decide(&mut trigger, 1.0, &[0.1]), Decision::Replan);
        trigger.replan_failed();
        assert_eq!(
            decide(&mut trigger, 2.0, &[0.1]),
            Decision::Held {
                because: HeldBack::TooSoon
            }
        );
        assert_eq!(decide(&mut trigger, 3.0, &[0.1]), Decision::Replan);
        // Adopted this time: disarmed until every score recovers.
        assert_eq!(
            decide(&mut trigger, 5.5, &[0.1]),
            Decision::Held {
                because: HeldBack::Disarmed
            }
        );
    }

    #[test]
    fn nan_scores_count_as_misaligned() {
        let mut trigger = Trigger::new(ReplanPolicy::default());
        assert_eq!(decide(&mut trigger, 0.0, &[f64::NAN]), Decision::Replan);
    }
}
