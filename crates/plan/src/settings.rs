//! The planner's settings, its cost weights (the paper's w1..w4, eq. 7) and the timing model
//! that turns path arc length into an estimated arrival time for moving obstacles.

use serde::{Deserialize, Serialize};

use reasonable_base::settings::{SettingError, Validator, number_or_inf};

/// Settings of the A* motion-primitive planner. Every field has a documented default (the
/// paper's experiment, docs/paper.md) and unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerSettings {
    /// Arc length of every motion primitive, metres. Default 5.0.
    pub primitive_length_m: f64,
    /// Constant front-wheel steering angle of each primitive, radians; one primitive per
    /// angle, in this order (the order breaks ties between equal-cost children). Default
    /// `[0, 0.1, -0.1, 0.2, -0.2, 0.3, -0.3, 0.4, -0.4]`.
    pub steering_angles_rad: Vec<f64>,
    /// Target spacing of the samples along a primitive, metres. Collisions, costs and goal
    /// membership are evaluated at the samples, and the samples are the output path's points.
    /// The actual spacing is `primitive_length_m / ceil(primitive_length_m /
    /// sample_spacing_m)`, so it divides the primitive evenly. Default 0.25.
    pub sample_spacing_m: f64,
    /// Side of a closed-set cell in x and y, metres. Default 0.5.
    pub grid_resolution_m: f64,
    /// Number of heading cells of the closed set over a full turn. Default 72 (5° each).
    pub heading_bins: usize,
    /// Node expansions allowed before the search gives up with `BudgetExhausted`.
    /// Default 50 000.
    pub max_expansions: usize,
    /// Cost weights of the initial plan (the oncoming lane forbidden: `traffic_rule = inf`).
    /// A replan passes its own weights in the request; see [`Self::replan_weights`].
    pub weights: CostWeights,
    /// The traffic-rule weight w4 a replan uses, so the traffic-rule regions become passable
    /// at a cost. Default 2.0 (per square metre: see [`CostWeights::traffic_rule`]).
    pub replan_traffic_rule_weight: f64,
    /// Clearance below which `1 / clearance` stops growing, metres. Keeps the clearance cost
    /// finite when a collision circle touches an inflated obstacle. Default 0.1.
    pub clearance_floor_m: f64,
    /// A path sample at estimated time t is checked against a moving obstacle's predicted
    /// box over [t - margin, t + margin] with `margin = min(time_margin_s,
    /// time_margin_per_s * t)`: the arrival-time estimate is exact at the start and grows
    /// uncertain with time. Cap, seconds. Default 0.5.
    pub time_margin_s: f64,
    /// Growth of the time margin per second of estimated time (dimensionless). Default 0.25,
    /// so the margin reaches its 0.5 s cap 2 s ahead. Without the growth an ego close behind
    /// the cyclist would collide with where the cyclist was half a second ago on its first
    /// metre and could never plan a pass.
    pub time_margin_per_s: f64,
    /// Room a path must leave across the road between the ego's collision circles and every
    /// obstacle, metres: obstacles are widened by it on each side (not along the road, so
    /// following stays possible). The body clearance of a pass is at least this. Default 0
    /// (the paper's planner); 1.5 is the passing distance many traffic codes set in towns.
    pub passing_clearance_m: f64,
    /// How much tighter than the goal's heading tolerance a path must arrive, degrees: a path
    /// that enters the goal region at the edge of the tolerance ends mid-turn, and the
    /// tracker's last fraction of a degree then leaves the car stopped askew, outside the
    /// tolerance, in the lane (docs/paper.md, "Arriving at the goal"). Default 4; the paper's
    /// planner, 0, is what its experiment states (a margin makes the merge after a pass
    /// sharper, which the paper's tracker, at full speed through the bend, follows worse).
    pub goal_heading_margin_deg: f64,
    /// How far inside the goal region's edges a path must arrive, metres, for the same
    /// reason: a path that ends on the region's edge leaves the car stopped a tracking error
    /// outside it. Default 0.25; 0 in the paper's experiment.
    pub goal_margin_m: f64,
}

impl Default for PlannerSettings {
    fn default() -> Self {
        Self {
            primitive_length_m: 5.0,
            steering_angles_rad: vec![0.0, 0.1, -0.1, 0.2, -0.2, 0.3, -0.3, 0.4, -0.4],
            sample_spacing_m: 0.25,
            grid_resolution_m: 0.5,
            heading_bins: 72,
            max_expansions: 50_000,
            weights: CostWeights::default(),
            replan_traffic_rule_weight: 2.0,
            clearance_floor_m: 0.1,
            time_margin_s: 0.5,
            time_margin_per_s: 0.25,
            passing_clearance_m: 0.0,
            goal_heading_margin_deg: 4.0,
            goal_margin_m: 0.25,
        }
    }
}

/// Largest steering angle a primitive may use, radians: keeps `tan δ` finite and the arcs
/// within what a road vehicle can steer.
pub const MAX_PRIMITIVE_STEERING_RAD: f64 = 1.2;

impl PlannerSettings {
    /// Every invalid setting, each with its key.
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("primitive_length_m", self.primitive_length_m, 0.1, 50.0);
        v.check_count("steering_angles_rad", self.steering_angles_rad.len(), 1, 64);
        for (i, angle) in self.steering_angles_rad.iter().enumerate() {
            v.check_range(
                &format!("steering_angles_rad[{i}]"),
                *angle,
                -MAX_PRIMITIVE_STEERING_RAD,
                MAX_PRIMITIVE_STEERING_RAD,
            );
            if self.steering_angles_rad[..i].contains(angle) {
                v.push(
                    SettingError::new(
                        format!("steering_angles_rad[{i}]"),
                        format!("{angle} appears twice"),
                    )
                    .with_allowed("distinct angles"),
                );
            }
        }
        if self.sample_spacing_m.is_finite()
            && self.primitive_length_m.is_finite()
            && self.sample_spacing_m > self.primitive_length_m
        {
            v.push(
                SettingError::new(
                    "sample_spacing_m",
                    format!(
                        "{} is longer than primitive_length_m ({})",
                        self.sample_spacing_m, self.primitive_length_m
                    ),
                )
                .with_allowed("0.01 ..= primitive_length_m"),
            );
        }
        v.check_range("sample_spacing_m", self.sample_spacing_m, 0.01, 50.0);
        if self.primitive_length_m.is_finite()
            && self.sample_spacing_m.is_finite()
            && self.sample_spacing_m > 0.0
            && self.primitive_length_m / self.sample_spacing_m > 10_000.0
        {
            v.push(
                SettingError::new("sample_spacing_m", "more than 10000 samples per primitive")
                    .with_allowed("primitive_length_m / sample_spacing_m <= 10000"),
            );
        }
        v.check_range("grid_resolution_m", self.grid_resolution_m, 0.01, 10.0);
        v.check_count("heading_bins", self.heading_bins, 4, 3600);
        v.check_count("max_expansions", self.max_expansions, 1, 100_000_000);
        v.extend_prefixed("weights", self.weights.validate().err().unwrap_or_default());
        v.check_non_negative(
            "replan_traffic_rule_weight",
            self.replan_traffic_rule_weight,
        );
        v.check_range("clearance_floor_m", self.clearance_floor_m, 1e-4, 10.0);
        v.check_range("time_margin_s", self.time_margin_s, 0.0, 60.0);
        v.check_range("time_margin_per_s", self.time_margin_per_s, 0.0, 10.0);
        v.check_range("passing_clearance_m", self.passing_clearance_m, 0.0, 10.0);
        v.check_range(
            "goal_heading_margin_deg",
            self.goal_heading_margin_deg,
            0.0,
            90.0,
        );
        v.check_range("goal_margin_m", self.goal_margin_m, 0.0, 100.0);
        v.finish()
    }

    /// The time margin (seconds) around an estimated arrival time `time_s`.
    pub fn time_margin_at(&self, time_s: f64) -> f64 {
        (self.time_margin_per_s * time_s.max(0.0)).min(self.time_margin_s)
    }

    /// The weights of a replan: the initial weights with w4 lowered to
    /// `replan_traffic_rule_weight`.
    pub fn replan_weights(&self) -> CostWeights {
        CostWeights {
            traffic_rule: self.replan_traffic_rule_weight,
            ..self.weights
        }
    }
}

/// The weights of the paper's path cost (eq. 7):
/// `J = w1 J_length + w2 J_smoothness + w3 J_obstacle_clearance + w4 J_traffic_rule`.
/// See [`super::CostBreakdown`] for how each J accrues along a path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostWeights {
    /// w1, per metre of path. Default 1.0.
    pub length: f64,
    /// w2, per radian of heading change. Default 5.0 (the authors' `5 |Δψ|`).
    pub smoothness: f64,
    /// w3, on `∫ ds / clearance` (dimensionless). Default 0.02, so a 5 m primitive at
    /// clearance d costs `0.1 / d`, the authors' edge cost.
    pub clearance: f64,
    /// w4, on `∫ intrusion depth ds` (square metres). `inf` (TOML `inf`, JSON `"inf"`) means
    /// the traffic-rule regions are forbidden: the search never enters them. Default `inf`.
    #[serde(with = "number_or_inf")]
    pub traffic_rule: f64,
}

impl Default for CostWeights {
    fn default() -> Self {
        Self {
            length: 1.0,
            smoothness: 5.0,
            clearance: 0.02,
            traffic_rule: f64::INFINITY,
        }
    }
}

impl CostWeights {
    /// w1..w3 finite and >= 0; w4 >= 0 or +inf.
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_non_negative("length", self.length);
        v.check_non_negative("smoothness", self.smoothness);
        v.check_non_negative("clearance", self.clearance);
        if self.traffic_rule.is_nan() || self.traffic_rule < 0.0 {
            v.push(
                SettingError::new(
                    "traffic_rule",
                    format!("{} must be a number >= 0 or inf", self.traffic_rule),
                )
                .with_allowed("0 ..= inf"),
            );
        }
        v.finish()
    }

    /// True when w4 forbids the traffic-rule regions.
    pub fn traffic_rule_forbidden(&self) -> bool {
        self.traffic_rule == f64::INFINITY
    }
}

/// Estimates when the ego reaches a point of the path, for checks against moving obstacles:
/// from the start speed it accelerates (or decelerates) at `acceleration_mps2` to
/// `cruise_speed_mps` and then holds it. And how much slower a bend is: the tracker slows
/// for bends to keep `v² |κ|` at or under `max_lateral_accel_mps2`, so the search counts a
/// bend's length at the time it takes ([`TimingModel::bend_factor`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimingModel {
    /// Magnitude of the speed change towards the cruise speed, m/s². Default 1.0.
    pub acceleration_mps2: f64,
    /// Speed held once reached, m/s. Default 8.333 (30 km/h, the ego's speed limit).
    pub cruise_speed_mps: f64,
    /// The lateral acceleration the tracker keeps to in bends, m/s²; default `inf` (it does
    /// not slow for them, as in the paper).
    #[serde(with = "number_or_inf")]
    pub max_lateral_accel_mps2: f64,
}

impl Default for TimingModel {
    fn default() -> Self {
        Self {
            acceleration_mps2: 1.0,
            cruise_speed_mps: 30.0 / 3.6,
            max_lateral_accel_mps2: f64::INFINITY,
        }
    }
}

impl TimingModel {
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("acceleration_mps2", self.acceleration_mps2, 0.0, 20.0);
        v.check_range("cruise_speed_mps", self.cruise_speed_mps, 0.01, 100.0);
        v.check_range_or_inf(
            "max_lateral_accel_mps2",
            self.max_lateral_accel_mps2,
            0.1,
            100.0,
        );
        v.finish()
    }

    /// How many times longer a stretch of curvature `curvature_per_m` takes than at the
    /// cruise speed: `max(1, v_cruise / √(a / |κ|))`; 1 with no limit. A search that
    /// weighs length by it prefers the gentle arcs the car can take at speed to the sharp
    /// ones it must slow for.
    pub fn bend_factor(&self, curvature_per_m: f64) -> f64 {
        let a = self.max_lateral_accel_mps2;
        if !a.is_finite() || curvature_per_m == 0.0 {
            return 1.0;
        }
        (self.cruise_speed_mps / (a / curvature_per_m.abs()).sqrt()).max(1.0)
    }

    /// Estimated time to cover `s_m` metres of path, seconds, starting at `start_speed_mps`
    /// (negative speeds count as 0: the estimate is for driving forward along the path).
    /// Infinite when the model never moves (start speed 0 and no acceleration).
    pub fn time_at(&self, start_speed_mps: f64, s_m: f64) -> f64 {
        let v0 = start_speed_mps.max(0.0);
        let vc = self.cruise_speed_mps;
        let a = self.acceleration_mps2;
        if s_m <= 0.0 {
            return 0.0;
        }
        if a <= 0.0 || v0 == vc {
            return if v0 > 0.0 { s_m / v0 } else { f64::INFINITY };
        }
        // Distance covered while the speed changes from v0 to vc at |a|.
        let s_change = (vc * vc - v0 * v0).abs() / (2.0 * a);
        let t_change = (vc - v0).abs() / a;
        if s_m >= s_change {
            return t_change + (s_m - s_change) / vc;
        }
        if v0 < vc {
            // s = v0 t + a t²/2, the positive root.
            (-v0 + (v0 * v0 + 2.0 * a * s_m).sqrt()) / a
        } else {
            // s = v0 t - a t²/2, the first root (the speed stays above vc there).
            (v0 - (v0 * v0 - 2.0 * a * s_m).max(0.0).sqrt()) / a
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bend_counts_at_the_time_it_takes_at_the_speed_it_allows() {
        let m = TimingModel {
            cruise_speed_mps: 30.0 / 3.6,
            max_lateral_accel_mps2: 3.0,
            ..TimingModel::default()
        };
        // Radius 10 m: √(3 · 10) = 5.48 m/s, so 8.33 / 5.48 = 1.52 times as long.
        assert!((m.bend_factor(0.1) - (30.0 / 3.6) / 30.0_f64.sqrt()).abs() < 1e-12);
        assert_eq!(m.bend_factor(-0.1), m.bend_factor(0.1));
        // A bend of radius 30 m is taken at 9.5 m/s, above the cruise speed: no slower.
        assert_eq!(m.bend_factor(1.0 / 30.0), 1.0);
        assert_eq!(m.bend_factor(0.0), 1.0);
        assert_eq!(TimingModel::default().bend_factor(0.15), 1.0);
    }

    #[test]
    fn defaults_are_valid_and_match_the_paper() {
        let s = PlannerSettings::default();
        assert_eq!(s.validate(), Ok(()));
        assert_eq!(s.steering_angles_rad.len(), 9);
        assert!(s.weights.traffic_rule_forbidden());
        assert_eq!(s.replan_weights().traffic_rule, 2.0);
        assert_eq!(s.replan_weights().length, s.weights.length);
    }

    #[test]
    fn time_margin_grows_to_its_cap() {
        let s = PlannerSettings::default();
        assert_eq!(s.time_margin_at(0.0), 0.0);
        assert!((s.time_margin_at(1.0) - 0.25).abs() < 1e-15);
        assert_eq!(s.time_margin_at(2.0), 0.5);
        assert_eq!(s.time_margin_at(30.0), 0.5);
        assert_eq!(s.time_margin_at(f64::INFINITY), 0.5);
    }

    #[test]
    fn validation_reports_every_error_with_its_key() {
        let s = PlannerSettings {
            primitive_length_m: 0.0,
            steering_angles_rad: vec![0.1, 0.1, 2.0],
            heading_bins: 1,
            weights: CostWeights {
                length: -1.0,
                traffic_rule: f64::NAN,
                ..CostWeights::default()
            },
            ..PlannerSettings::default()
        };
        let keys: Vec<String> = s
            .validate()
            .expect_err("invalid settings")
            .into_iter()
            .map(|e| e.key)
            .collect();
        for key in [
            "primitive_length_m",
            "steering_angles_rad[1]",
            "steering_angles_rad[2]",
            "sample_spacing_m",
            "heading_bins",
            "weights.length",
            "weights.traffic_rule",
        ] {
            assert!(keys.iter().any(|k| k == key), "missing {key} in {keys:?}");
        }
    }

    #[test]
    fn traffic_rule_weight_reads_inf_from_toml_and_json() {
        let toml_text = "weights = { traffic_rule = inf }\nmax_expansions = 10\n";
        let s: PlannerSettings = toml::from_str(toml_text).expect("valid toml");
        assert!(s.weights.traffic_rule_forbidden());
        assert_eq!(s.max_expansions, 10);
        let w: CostWeights =
            serde_json::from_str(r#"{"traffic_rule": "inf", "length": 2}"#).expect("json");
        assert!(w.traffic_rule_forbidden());
        assert_eq!(w.length, 2.0);
        let json = serde_json::to_string(&CostWeights::default()).expect("serialize");
        assert!(json.contains(r#""traffic_rule":"inf""#), "{json}");
        let back: CostWeights = serde_json::from_str(&json).expect("round trip");
        assert_eq!(back, CostWeights::default());
        // A limit that is off reads and writes the same way.
        let timing: TimingModel =
            serde_json::from_str(r#"{"max_lateral_accel_mps2": "inf"}"#).expect("json");
        assert_eq!(timing, TimingModel::default());
        let json = serde_json::to_string(&timing).expect("serialize");
        assert!(json.contains(r#""max_lateral_accel_mps2":"inf""#), "{json}");
        let finite: CostWeights = toml::from_str("traffic_rule = 2").expect("integer weight");
        assert_eq!(finite.traffic_rule, 2.0);
        assert!(serde_json::from_str::<CostWeights>(r#"{"traffic_rule": "lots"}"#).is_err());
        assert!(toml::from_str::<PlannerSettings>("unknown_key = 1").is_err());
    }

    #[test]
    fn timing_model_matches_constant_acceleration_kinematics() {
        let m = TimingModel {
            acceleration_mps2: 1.0,
            cruise_speed_mps: 5.0,
            max_lateral_accel_mps2: f64::INFINITY,
        };
        // Accelerating from 1 m/s: s = t + t²/2; at t = 2 s, s = 4 m.
        assert!((m.time_at(1.0, 4.0) - 2.0).abs() < 1e-12);
        // Reaches 5 m/s after 4 s and 12 m, then cruises: 22 m at t = 4 + 10/5 = 6 s.
        assert!((m.time_at(1.0, 12.0) - 4.0).abs() < 1e-12);
        assert!((m.time_at(1.0, 22.0) - 6.0).abs() < 1e-12);
        // Decelerating from 7 m/s to 5 m/s takes 2 s over 12 m; 7t - t²/2 = 6.5 at t = 1.
        assert!((m.time_at(7.0, 6.5) - 1.0).abs() < 1e-12);
        assert!((m.time_at(7.0, 17.0) - 3.0).abs() < 1e-12);
        // Negative speed counts as standing still; no acceleration and no speed never arrives.
        assert!((m.time_at(-1.0, 0.5) - 1.0).abs() < 1e-12);
        let still = TimingModel {
            acceleration_mps2: 0.0,
            ..m
        };
        assert_eq!(still.time_at(0.0, 1.0), f64::INFINITY);
        assert!((still.time_at(2.0, 1.0) - 0.5).abs() < 1e-12);
        assert_eq!(m.time_at(3.0, 0.0), 0.0);
    }
}
