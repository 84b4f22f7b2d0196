//! Decisions that answer to reasons: when the trigger fires, candidate responses are rolled
//! out over a horizon (by [`crate::episode`]) and each is judged by every stakeholder's
//! predicted scores; this module holds the settings, the rule that chooses, and the sentence
//! that explains the choice. Pure: predictions in, a choice out.
//!
//! The rule: hard floors first (no collision, no leaving the road, any stakeholder floors the
//! scenario declares), then an objective over the predicted least scores: by default the
//! least margin to threshold over all stakeholders is maximised (maximin, ties broken by the
//! next-least margin, then by progress); a lexicographic priority order and weights are the
//! alternatives. Keeping the current plan wins every tie, so a response is adopted only when
//! the reasons predict it is better.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use reasonable_base::settings::{SettingError, Validator};

use reasonable_supervisor::is_misaligned;

/// Which response the supervisor makes when the trigger fires.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DecisionPolicy {
    /// The paper's single response: replan with the oncoming lane opened and the agents'
    /// predicted motion as obstacles, adopted without further judgement (the paper's
    /// experiment, `scenarios/cyclist_overtake.toml`, names it).
    Paper,
    /// Candidate responses, each predicted over `horizon_s` and judged by every stakeholder.
    #[default]
    Reasons,
}

/// What rolls a candidate out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Predictor {
    /// A pure-pursuit path tracker on the reference's speed profile
    /// ([`reasonable_control::PathTracker`]), checked against the MPC's closed loop; about
    /// a microsecond a step against the MPC's ~150 µs.
    #[default]
    Tracking,
    /// The run's own closed loop: a second MPC, exact but about 10 ms per candidate.
    Mpc,
}

/// How candidates that meet the floors are compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// The least predicted margin (score minus threshold) over all stakeholders, highest
    /// first; ties by the next-least margin, and so on (leximin), then by progress.
    #[default]
    Maximin,
    /// The margins of `priority`'s stakeholders in that order, then the rest by maximin.
    Lexicographic,
    /// The weighted mean of the predicted least scores (`weights`; unlisted stakeholders
    /// weigh 1).
    Weighted,
}

/// `[supervision.decision]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecisionSettings {
    pub policy: DecisionPolicy,
    /// What predicts each candidate's closed loop.
    pub predictor: Predictor,
    /// How far ahead each candidate is rolled out, s.
    pub horizon_s: f64,
    /// The body clearances of the overtaking candidates, m: the agents' predicted boxes are
    /// widened by each across the road for the planner.
    pub pass_clearances_m: Vec<f64>,
    /// Cruise speeds of the overtaking candidates, km/h; empty: the scenario's only.
    pub pass_speeds_kmh: Vec<f64>,
    /// The "follow further back" candidate keeps this much more room behind the agent
    /// ahead than `following.longitudinal_margin_m`, m.
    pub follow_gap_extra_m: f64,
    /// The `wait` candidate stops on the current path as soon as it can and stays stopped
    /// this long, s, then goes on with the plan; 0: no such candidate.
    pub wait_s: f64,
    pub objective: Objective,
    /// For `lexicographic`: stakeholders by priority, a declared name (`cyclist`: every
    /// instance) or an instance (`cyclist[c1]`).
    pub priority: Vec<String>,
    /// For `weighted`: a weight per stakeholder (declared name or instance).
    pub weights: BTreeMap<String, f64>,
    /// Hard floors: a candidate whose predicted least score for the stakeholder (declared
    /// name or instance) falls below its floor is not chosen while another meets every
    /// floor.
    pub floors: BTreeMap<String, f64>,
    /// While a response is under way, a score this far below what the chosen candidate
    /// predicted for it makes a new decision.
    pub recheck_tolerance: f64,
    /// A floor of comfort, off unless set: a candidate predicted to turn the car harder than
    /// this, m/s² (`|v² tan δ / L|`), is chosen only if every candidate breaks a floor.
    pub max_lateral_accel_mps2: Option<f64>,
    /// A candidate whose rolled-out body comes closer than this to the carriageway's edge,
    /// m, counts as predicted to leave the road: a wide pass along the far edge that the
    /// prediction keeps on the road by centimetres can leave it under the real tracker (it
    /// did with perception noise). Not larger: the paper's own merge back into the lane
    /// sweeps the body's corner to 0.2 m of the near edge.
    pub road_edge_margin_m: f64,
    /// A candidate whose rolled-out body comes closer than this to an agent's body, m,
    /// counts as predicted to collide: the tracking predictor is good to 0.3 m of clearance
    /// (checked against the MPC), and with perception noise a pass predicted at 0.06 m was
    /// chosen. The paper's own pass keeps 0.5 m.
    pub collision_margin_m: f64,
}

impl Default for DecisionSettings {
    fn default() -> Self {
        Self {
            policy: DecisionPolicy::Reasons,
            predictor: Predictor::Tracking,
            horizon_s: 10.0,
            pass_clearances_m: vec![1.0, 1.5, 2.0],
            pass_speeds_kmh: Vec::new(),
            follow_gap_extra_m: 6.0,
            wait_s: 5.0,
            objective: Objective::Maximin,
            priority: Vec::new(),
            weights: BTreeMap::new(),
            floors: BTreeMap::new(),
            recheck_tolerance: 0.05,
            max_lateral_accel_mps2: None,
            road_edge_margin_m: 0.1,
            collision_margin_m: 0.3,
        }
    }
}

impl DecisionSettings {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("horizon_s", self.horizon_s, 0.5, 60.0);
        v.check_count("pass_clearances_m", self.pass_clearances_m.len(), 0, 8);
        for c in &self.pass_clearances_m {
            v.check_range("pass_clearances_m", *c, 0.0, 5.0);
        }
        v.check_count("pass_speeds_kmh", self.pass_speeds_kmh.len(), 0, 4);
        for s in &self.pass_speeds_kmh {
            v.check_range("pass_speeds_kmh", *s, 1.0, 200.0);
        }
        v.check_range("follow_gap_extra_m", self.follow_gap_extra_m, 0.0, 50.0);
        v.check_range("wait_s", self.wait_s, 0.0, 60.0);
        for w in self.weights.values() {
            v.check_range("weights", *w, 0.0, 1e6);
        }
        for f in self.floors.values() {
            v.check_range("floors", *f, 0.0, 1.0);
        }
        v.check_range("recheck_tolerance", self.recheck_tolerance, 0.0, 1.0);
        v.check_range("road_edge_margin_m", self.road_edge_margin_m, 0.0, 5.0);
        v.check_range("collision_margin_m", self.collision_margin_m, 0.0, 5.0);
        if let Some(a) = self.max_lateral_accel_mps2 {
            v.check_range("max_lateral_accel_mps2", a, 0.1, 100.0);
        }
        v.finish()
    }
}

/// Whether a setting's stakeholder key names this instance: the instance (`cyclist[c1]`)
/// or its declaration (`cyclist`).
pub(crate) fn names(key: &str, instance: &str) -> bool {
    key == instance
        || instance
            .strip_prefix(key)
            .is_some_and(|rest| rest.starts_with('['))
}

/// One stakeholder as the rule sees it.
#[derive(Debug, Clone)]
pub(crate) struct Judged {
    pub name: String,
    pub threshold: f64,
}

/// What a candidate's rollout predicts.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Predicted {
    /// Per stakeholder, in the program's order: the least score over the horizon and when.
    pub least_score: Vec<f64>,
    pub least_score_t_s: Vec<f64>,
    pub collision: bool,
    pub off_road: bool,
    /// How far the ego gets along the road over the horizon, m.
    pub progress_m: f64,
    /// The largest lateral acceleration over the horizon, m/s².
    pub max_lateral_accel_mps2: f64,
}

/// How one candidate fares under the rule.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Judgement {
    /// The floors it breaks: `collision`, `off_road`, or a stakeholder's name.
    pub floors_broken: Vec<String>,
    /// The objective's value (higher is better); for maximin the least margin.
    pub objective: f64,
}

/// The rule's choice: an index into the candidates, and how each fared.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Choice {
    pub chosen: usize,
    pub judgements: Vec<Judgement>,
}

/// The floor a candidate breaks by turning harder than `max_lateral_accel_mps2`.
pub(crate) const LATERAL_ACCEL_FLOOR: &str = "lateral_accel";

/// Margins are compared to this tolerance: closer is a tie, and the next-least margin
/// decides. Predicted scores are good to about 0.02 against the MPC's closed loop (the
/// tracking predictor's check); a difference of a hundredth in one stakeholder's margin is
/// no reason to prefer a candidate that serves another stakeholder worse (with an always-
/// late driver at 0.06, a 0.001 better driver margin chose a 0.6 m pass over a 1.6 m one).
const TIE: f64 = 0.01;

/// A candidate predicted worse than keeping the plan by more than this is never chosen over
/// it (within the same floors), whatever the tie-breaks say.
const WORSE_THAN_KEEP: f64 = 1e-9;

/// Chooses among `candidates` (index `keep` is keeping the current plan; `None` for a
/// candidate that could not be planned). The keep candidate wins every tie.
pub(crate) fn choose(
    settings: &DecisionSettings,
    stakeholders: &[Judged],
    candidates: &[Option<Predicted>],
    keep: usize,
) -> Choice {
    let judgements: Vec<Judgement> = candidates
        .iter()
        .map(|c| match c {
            Some(p) => judge(settings, stakeholders, p),
            None => Judgement {
                floors_broken: vec!["no_plan".to_owned()],
                objective: f64::NEG_INFINITY,
            },
        })
        .collect();
    let key = |i: usize| -> (u8, usize) {
        let j = &judgements[i];
        let hard = j
            .floors_broken
            .iter()
            .any(|f| f == "collision" || f == "off_road" || f == "no_plan");
        (u8::from(hard), j.floors_broken.len())
    };
    let mut chosen = keep;
    for i in 0..candidates.len() {
        if i == keep || candidates[i].is_none() {
            continue;
        }
        if key(i) == key(keep)
            && judgements[i].objective < judgements[keep].objective - WORSE_THAN_KEEP
        {
            continue;
        }
        let better = match key(i).cmp(&key(chosen)) {
            std::cmp::Ordering::Less => true,
            std::cmp::Ordering::Greater => false,
            std::cmp::Ordering::Equal => {
                match (candidates[i].as_ref(), candidates[chosen].as_ref()) {
                    (Some(a), Some(b)) => {
                        compare(settings, stakeholders, a, b) == std::cmp::Ordering::Greater
                    }
                    (Some(_), None) => true,
                    _ => false,
                }
            }
        };
        if better {
            chosen = i;
        }
    }
    Choice { chosen, judgements }
}

fn judge(settings: &DecisionSettings, stakeholders: &[Judged], p: &Predicted) -> Judgement {
    let mut floors_broken = Vec::new();
    if p.collision {
        floors_broken.push("collision".to_owned());
    }
    if p.off_road {
        floors_broken.push("off_road".to_owned());
    }
    if settings
        .max_lateral_accel_mps2
        .is_some_and(|max| p.max_lateral_accel_mps2 > max)
    {
        floors_broken.push(LATERAL_ACCEL_FLOOR.to_owned());
    }
    for (s, least) in stakeholders.iter().zip(&p.least_score) {
        let floor = settings
            .floors
            .iter()
            .filter(|(k, _)| names(k, &s.name))
            .map(|(_, f)| *f)
            .fold(f64::NEG_INFINITY, f64::max);
        if is_misaligned(*least, floor) && floor.is_finite() {
            floors_broken.push(s.name.clone());
        }
    }
    Judgement {
        floors_broken,
        objective: objective_value(settings, stakeholders, p),
    }
}

fn margins(stakeholders: &[Judged], p: &Predicted) -> Vec<f64> {
    stakeholders
        .iter()
        .zip(&p.least_score)
        .map(|(s, least)| {
            if least.is_nan() {
                f64::NEG_INFINITY
            } else {
                least - s.threshold
            }
        })
        .collect()
}

fn objective_value(settings: &DecisionSettings, stakeholders: &[Judged], p: &Predicted) -> f64 {
    match settings.objective {
        Objective::Maximin | Objective::Lexicographic => margins(stakeholders, p)
            .into_iter()
            .fold(f64::INFINITY, f64::min),
        Objective::Weighted => weighted(settings, stakeholders, p),
    }
}

fn weighted(settings: &DecisionSettings, stakeholders: &[Judged], p: &Predicted) -> f64 {
    let (mut sum, mut total) = (0.0, 0.0);
    for (s, least) in stakeholders.iter().zip(&p.least_score) {
        let w = settings
            .weights
            .iter()
            .find(|(k, _)| names(k, &s.name))
            .map_or(1.0, |(_, w)| *w);
        sum += w * if least.is_nan() { 0.0 } else { *least };
        total += w;
    }
    if total > 0.0 { sum / total } else { 0.0 }
}

/// Whether `a` is better than, as good as, or worse than `b` under the objective.
fn compare(
    settings: &DecisionSettings,
    stakeholders: &[Judged],
    a: &Predicted,
    b: &Predicted,
) -> std::cmp::Ordering {
    use std::cmp::Ordering;
    let lexi = |x: &[f64], y: &[f64]| -> Ordering {
        for (u, v) in x.iter().zip(y) {
            if (u - v).abs() > TIE || u.is_infinite() != v.is_infinite() {
                return u.partial_cmp(v).unwrap_or(Ordering::Equal);
            }
        }
        Ordering::Equal
    };
    let sorted = |p: &Predicted| {
        let mut m = margins(stakeholders, p);
        m.sort_by(f64::total_cmp);
        m
    };
    let by_objective = match settings.objective {
        Objective::Maximin => lexi(&sorted(a), &sorted(b)),
        Objective::Lexicographic => {
            let ordered = |p: &Predicted| {
                let m = margins(stakeholders, p);
                let mut out = Vec::new();
                for key in &settings.priority {
                    // A declaration with several instances counts by its worst one.
                    let worst = stakeholders
                        .iter()
                        .zip(&m)
                        .filter(|(s, _)| names(key, &s.name))
                        .map(|(_, v)| *v)
                        .fold(f64::INFINITY, f64::min);
                    out.push(worst);
                }
                out
            };
            lexi(&ordered(a), &ordered(b)).then_with(|| lexi(&sorted(a), &sorted(b)))
        }
        Objective::Weighted => {
            let (x, y) = (
                weighted(settings, stakeholders, a),
                weighted(settings, stakeholders, b),
            );
            if (x - y).abs() > TIE {
                x.total_cmp(&y)
            } else {
                Ordering::Equal
            }
        }
    };
    by_objective.then_with(|| {
        if (a.progress_m - b.progress_m).abs() > 0.5 {
            a.progress_m.total_cmp(&b.progress_m)
        } else {
            Ordering::Equal
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn judged() -> Vec<Judged> {
        ["policymaker", "cyclist[c1]", "driver"]
            .iter()
            .map(|n| Judged {
                name: (*n).to_owned(),
                threshold: 0.7,
            })
            .collect()
    }

    fn predicted(least: [f64; 3], progress_m: f64) -> Option<Predicted> {
        Some(Predicted {
            least_score: least.to_vec(),
            least_score_t_s: vec![0.0; 3],
            collision: false,
            off_road: false,
            progress_m,
            max_lateral_accel_mps2: 1.0,
        })
    }

    fn colliding(least: [f64; 3], progress_m: f64) -> Option<Predicted> {
        predicted(least, progress_m).map(|p| Predicted {
            collision: true,
            ..p
        })
    }

    #[test]
    fn maximin_takes_the_best_worst_margin_and_keep_wins_ties() {
        let s = DecisionSettings::default();
        let keep = predicted([1.0, 1.0, 0.1], 20.0);
        let close_pass = predicted([0.8, 0.3, 1.0], 60.0);
        let wide_pass = predicted([0.6, 0.5, 1.0], 60.0);
        let c = choose(&s, &judged(), &[keep.clone(), close_pass, wide_pass], 0);
        assert_eq!(c.chosen, 2);
        assert!((c.judgements[2].objective - (0.5 - 0.7)).abs() < 1e-12);
        // Nothing better than keeping: keep.
        let same = predicted([1.0, 1.0, 0.1], 20.0);
        let worse = predicted([0.05, 1.0, 1.0], 80.0);
        assert_eq!(choose(&s, &judged(), &[keep, same, worse], 0).chosen, 0);
    }

    #[test]
    fn floors_come_before_the_objective_and_a_collision_before_everything() {
        let mut s = DecisionSettings::default();
        s.floors.insert("cyclist".to_owned(), 0.4);
        let keep = predicted([1.0, 1.0, 0.1], 20.0);
        let close_pass = predicted([0.9, 0.35, 1.0], 60.0); // breaks the cyclist's floor
        let crash = colliding([1.0, 1.0, 1.0], 60.0);
        let c = choose(&s, &judged(), &[keep, close_pass, crash], 0);
        assert_eq!(c.chosen, 0);
        assert_eq!(c.judgements[1].floors_broken, ["cyclist[c1]"]);
        assert_eq!(c.judgements[2].floors_broken, ["collision"]);
        // A keep that collides loses to anything that does not.
        let keep = colliding([1.0, 1.0, 1.0], 20.0);
        let c = choose(
            &s,
            &judged(),
            &[keep, predicted([0.9, 0.35, 1.0], 60.0), None],
            0,
        );
        assert_eq!(c.chosen, 1);
        assert_eq!(c.judgements[2].floors_broken, ["no_plan"]);
    }

    #[test]
    fn a_pass_harder_than_the_comfort_floor_loses_to_a_gentler_one() {
        let s = DecisionSettings {
            max_lateral_accel_mps2: Some(3.5),
            ..DecisionSettings::default()
        };
        let keep = predicted([1.0, 1.0, 0.1], 20.0);
        // The harsh pass serves everyone better, but turns at 7 m/s².
        let harsh = predicted([0.9, 0.9, 0.9], 60.0).map(|p| Predicted {
            max_lateral_accel_mps2: 7.0,
            ..p
        });
        let gentle = predicted([0.8, 0.8, 0.8], 50.0).map(|p| Predicted {
            max_lateral_accel_mps2: 2.0,
            ..p
        });
        let c = choose(&s, &judged(), &[keep, harsh.clone(), gentle], 0);
        assert_eq!(c.chosen, 2);
        assert_eq!(c.judgements[1].floors_broken, [LATERAL_ACCEL_FLOOR]);
        // When every candidate breaks the floor, the objective decides.
        let keep = predicted([1.0, 1.0, 0.1], 20.0).map(|p| Predicted {
            max_lateral_accel_mps2: 4.0,
            ..p
        });
        assert_eq!(choose(&s, &judged(), &[keep, harsh], 0).chosen, 1);
    }

    #[test]
    fn lexicographic_and_weighted_follow_their_declarations() {
        let mut s = DecisionSettings {
            objective: Objective::Lexicographic,
            priority: vec!["cyclist".to_owned()],
            ..DecisionSettings::default()
        };
        let keep = predicted([1.0, 0.9, 0.1], 20.0);
        let pass = predicted([0.9, 0.6, 0.9], 60.0);
        assert_eq!(
            choose(&s, &judged(), &[keep.clone(), pass.clone()], 0).chosen,
            0
        );
        s.objective = Objective::Weighted;
        s.weights.insert("driver".to_owned(), 3.0);
        // keep: (1 + 0.9 + 3 * 0.1) / 5 = 0.44; pass: (0.9 + 0.6 + 2.7) / 5 = 0.84.
        let c = choose(&s, &judged(), &[keep, pass], 0);
        assert_eq!(c.chosen, 1);
        assert!((c.judgements[1].objective - 0.84).abs() < 1e-12);
    }

    #[test]
    fn setting_keys_name_a_declaration_or_an_instance() {
        assert!(names("cyclist", "cyclist[c1]"));
        assert!(names("cyclist[c1]", "cyclist[c1]"));
        assert!(!names("cyclist", "cyclists"));
        assert!(!names("cyclist[c2]", "cyclist[c1]"));
    }
}
