//! The ego vehicle: the paper's kinematic bicycle model, its actuator limits and its shape.
//!
//! Continuous model (paper, Sec. "Controller"), with `l_r` the distance from the rear axle
//! to the modelled reference point and `L` the wheelbase:
//!
//! ```text
//! ẋ = v cos(θ + β)    ẏ = v sin(θ + β)    θ̇ = v cos β tan δ / L    v̇ = a
//! β = arctan(l_r / L · tan δ)
//! ```
//!
//! The paper prints `θ̇ = (v / L) sin β`, which is identically 0 for the rear-axle reference
//! (`l_r = 0`) and so cannot be meant; the standard form is `θ̇ = (v / l_r) sin β`, which
//! equals `v cos β tan δ / L` and stays defined at `l_r = 0`. We use the latter. With
//! `l_r = 0` (the experiment's rear-axle reference) `β = 0` and the model is exactly the one
//! whose discretisation the paper's `A_d`, `B_d`, `d_d` linearise.

use serde::{Deserialize, Serialize};

use reasonable_base::body::{CollisionCircles, VehicleGeometry};
use reasonable_base::geom::{Point, Pose, kmh_to_mps, wrap_angle};
use reasonable_base::settings::{SettingError, Validator};

/// Actuator and speed limits, in the units engineers quote them in; the `*_rad`/`*_mps`
/// accessors give SI values.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleLimits {
    /// Strongest deceleration, m/s² (negative). Default -10.
    pub accel_min_mps2: f64,
    /// Strongest acceleration, m/s². Default 2.
    pub accel_max_mps2: f64,
    /// Largest steering angle magnitude `|δ|`, degrees, in (0, 80]. Default 45.
    pub steer_max_deg: f64,
    /// Largest steering rate `|δ̇|`, degrees per second. Default 30 (3° per 0.1 s step).
    pub steer_rate_max_deg_per_s: f64,
    /// Lowest speed (reverse is negative), km/h. Default -5.
    pub speed_min_kmh: f64,
    /// Highest speed, km/h. Default 30.
    pub speed_max_kmh: f64,
}

impl Default for VehicleLimits {
    fn default() -> Self {
        Self {
            accel_min_mps2: -10.0,
            accel_max_mps2: 2.0,
            steer_max_deg: 45.0,
            steer_rate_max_deg_per_s: 30.0,
            speed_min_kmh: -5.0,
            speed_max_kmh: 30.0,
        }
    }
}

impl VehicleLimits {
    /// Every problem, keys relative to this struct. Standing still must be allowed
    /// (`accel_min <= 0 <= accel_max`, `speed_min <= 0 <= speed_max`), since braking to a
    /// stop is every controller's fallback.
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_range("accel_min_mps2", self.accel_min_mps2, -100.0, 0.0);
        v.check_range("accel_max_mps2", self.accel_max_mps2, 0.0, 100.0);
        if self.accel_min_mps2 == 0.0 && self.accel_max_mps2 == 0.0 {
            v.push(
                SettingError::new("accel_max_mps2", "the acceleration range is empty")
                    .with_allowed("accel_min_mps2 < accel_max_mps2"),
            );
        }
        // Beyond ~80° tan δ explodes and the kinematic model is meaningless.
        v.check_range("steer_max_deg", self.steer_max_deg, 1e-3, 80.0);
        v.check_range(
            "steer_rate_max_deg_per_s",
            self.steer_rate_max_deg_per_s,
            1e-3,
            3600.0,
        );
        v.check_range("speed_min_kmh", self.speed_min_kmh, -500.0, 0.0);
        v.check_range("speed_max_kmh", self.speed_max_kmh, 0.0, 500.0);
        if self.speed_min_kmh == 0.0 && self.speed_max_kmh == 0.0 {
            v.push(
                SettingError::new("speed_max_kmh", "the speed range is empty")
                    .with_allowed("speed_min_kmh < speed_max_kmh"),
            );
        }
        v.finish()
    }

    pub fn steer_max_rad(&self) -> f64 {
        self.steer_max_deg.to_radians()
    }

    pub fn steer_rate_max_rad_per_s(&self) -> f64 {
        self.steer_rate_max_deg_per_s.to_radians()
    }

    /// The largest steering change within one step of `dt_s` seconds, rad.
    pub fn steer_step_max_rad(&self, dt_s: f64) -> f64 {
        self.steer_rate_max_rad_per_s() * dt_s
    }

    pub fn speed_min_mps(&self) -> f64 {
        kmh_to_mps(self.speed_min_kmh)
    }

    pub fn speed_max_mps(&self) -> f64 {
        kmh_to_mps(self.speed_max_kmh)
    }
}

/// The state of the bicycle model at its reference point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleState {
    /// Reference point, world frame, m.
    pub x_m: f64,
    pub y_m: f64,
    /// Heading θ of the vehicle body, rad, counter-clockwise from +x, wrapped to (-π, π] by
    /// [`BicycleModel::step`].
    pub heading_rad: f64,
    /// Signed speed of the reference point, m/s (negative when reversing).
    pub speed_mps: f64,
}

impl VehicleState {
    pub fn pose(&self) -> Pose {
        Pose::new(self.x_m, self.y_m, self.heading_rad)
    }

    pub fn is_finite(&self) -> bool {
        self.x_m.is_finite()
            && self.y_m.is_finite()
            && self.heading_rad.is_finite()
            && self.speed_mps.is_finite()
    }
}

/// The control input, held constant over one step (zero-order hold).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Input {
    /// Longitudinal acceleration, m/s².
    pub accel_mps2: f64,
    /// Front-wheel steering angle δ, rad (positive turns left).
    pub steer_rad: f64,
}

/// Which side of a limit a value was clamped to, if any.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Clamp {
    #[default]
    None,
    Lower,
    Upper,
}

impl Clamp {
    pub fn is_active(self) -> bool {
        self != Clamp::None
    }
}

/// What the actuator had to change in a wanted input (see [`BicycleModel::saturate`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Saturation {
    pub accel: Clamp,
    /// The steering-angle limit `|δ| <= steer_max`.
    pub steer: Clamp,
    /// The steering-rate limit `|δ - δ_previous| <= steer_rate_max · dt`.
    pub steer_rate: Clamp,
    /// A wanted component was NaN or infinite and was replaced (see `saturate`).
    pub non_finite: bool,
}

impl Saturation {
    pub fn any(&self) -> bool {
        self.accel.is_active()
            || self.steer.is_active()
            || self.steer_rate.is_active()
            || self.non_finite
    }
}

/// Clamps `value` into `[lo, hi]` and says which side was hit (`lo <= hi` assumed).
fn clamp_report(value: f64, lo: f64, hi: f64) -> (f64, Clamp) {
    if value < lo {
        (lo, Clamp::Lower)
    } else if value > hi {
        (hi, Clamp::Upper)
    } else {
        (value, Clamp::None)
    }
}

/// The paper's kinematic bicycle with its limits. Build with [`BicycleModel::new`], which
/// validates both parts.
#[derive(Debug, Clone, PartialEq)]
pub struct BicycleModel {
    geometry: VehicleGeometry,
    limits: VehicleLimits,
}

impl BicycleModel {
    /// Validates `geometry` (keys prefixed `params.`) and `limits` (`limits.`), all errors at
    /// once.
    pub fn new(
        geometry: VehicleGeometry,
        limits: VehicleLimits,
    ) -> Result<Self, Vec<SettingError>> {
        let mut v = Validator::new();
        if let Err(errors) = geometry.validate() {
            v.extend_prefixed("params", errors);
        }
        if let Err(errors) = limits.validate() {
            v.extend_prefixed("limits", errors);
        }
        v.finish()?;
        Ok(Self { geometry, limits })
    }

    /// The vehicle's body, owned here and borrowed by the planner.
    pub fn geometry(&self) -> &VehicleGeometry {
        &self.geometry
    }

    pub fn limits(&self) -> &VehicleLimits {
        &self.limits
    }

    /// Slip angle β at the reference point for steering `steer_rad`, rad.
    pub fn slip_angle_rad(&self, steer_rad: f64) -> f64 {
        (self.geometry.reference_ahead_of_rear_axle_m / self.geometry.wheelbase_m * steer_rad.tan())
            .atan()
    }

    /// Time derivative of `[x, y, θ, v]` for the input `u` (continuous model, see module docs).
    fn derivative(&self, s: &VehicleState, u: Input, beta_rad: f64) -> [f64; 4] {
        let course = s.heading_rad + beta_rad;
        [
            s.speed_mps * course.cos(),
            s.speed_mps * course.sin(),
            s.speed_mps * beta_rad.cos() * u.steer_rad.tan() / self.geometry.wheelbase_m,
            u.accel_mps2,
        ]
    }

    /// Advances `s` by `dt_s` seconds under `u` held constant, with one classical RK4 step
    /// (deterministic: no adaptivity, no clocks). `u` is applied as given; pass it through
    /// [`saturate`](Self::saturate) first to respect the actuator. Afterwards the speed is
    /// clamped to `[speed_min, speed_max]` (the drivetrain cannot go faster; the position
    /// over that step still uses the unclamped speed, an error below `|a| dt² / 2`), and the
    /// heading is wrapped to (-π, π].
    pub fn step(&self, s: &VehicleState, u: Input, dt_s: f64) -> VehicleState {
        let beta = self.slip_angle_rad(u.steer_rad);
        let shifted = |k: &[f64; 4], h: f64| VehicleState {
            x_m: s.x_m + h * k[0],
            y_m: s.y_m + h * k[1],
            heading_rad: s.heading_rad + h * k[2],
            speed_mps: s.speed_mps + h * k[3],
        };
        let k1 = self.derivative(s, u, beta);
        let k2 = self.derivative(&shifted(&k1, dt_s / 2.0), u, beta);
        let k3 = self.derivative(&shifted(&k2, dt_s / 2.0), u, beta);
        let k4 = self.derivative(&shifted(&k3, dt_s), u, beta);
        let incr = |i: usize| dt_s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        VehicleState {
            x_m: s.x_m + incr(0),
            y_m: s.y_m + incr(1),
            heading_rad: wrap_angle(s.heading_rad + incr(2)),
            speed_mps: (s.speed_mps + incr(3))
                .clamp(self.limits.speed_min_mps(), self.limits.speed_max_mps()),
        }
    }

    /// The actuator: turns a wanted input into one the vehicle can apply after `previous`
    /// (the input applied during the last step of `dt_s` seconds), and reports which limits
    /// were hit. Acceleration is clamped to `[accel_min, accel_max]`; steering to
    /// `|δ| <= steer_max` and to `|δ - δ_previous| <= steer_rate_max · dt_s`.
    ///
    /// If `previous.steer_rad` itself lies outside the angle limit (never the case after a
    /// saturated step) the two steering windows can be disjoint; then the angle limit wins.
    /// A NaN or infinite wanted component is replaced by 0 acceleration / the previous
    /// steering, flagged `non_finite` (braking policy is the controller's fallback, not the
    /// actuator's).
    pub fn saturate(&self, wanted: Input, previous: Input, dt_s: f64) -> (Input, Saturation) {
        let lim = &self.limits;
        let mut sat = Saturation::default();
        let steer_max = lim.steer_max_rad();
        let previous_steer = if previous.steer_rad.is_finite() {
            previous.steer_rad
        } else {
            0.0
        };

        let wanted_accel = if wanted.accel_mps2.is_finite() {
            wanted.accel_mps2
        } else {
            sat.non_finite = true;
            0.0
        };
        let (accel, accel_clamp) =
            clamp_report(wanted_accel, lim.accel_min_mps2, lim.accel_max_mps2);
        sat.accel = accel_clamp;

        let wanted_steer = if wanted.steer_rad.is_finite() {
            wanted.steer_rad
        } else {
            sat.non_finite = true;
            previous_steer
        };
        let (steer_in_box, steer_clamp) = clamp_report(wanted_steer, -steer_max, steer_max);
        sat.steer = steer_clamp;
        let step_max = lim.steer_step_max_rad(dt_s).max(0.0);
        let lo = (previous_steer - step_max).max(-steer_max);
        let hi = (previous_steer + step_max).min(steer_max);
        let steer = if lo <= hi {
            let (s, rate_clamp) = clamp_report(steer_in_box, lo, hi);
            sat.steer_rate = rate_clamp;
            s
        } else {
            // previous outside the angle limit: move as far back towards it as the rate
            // allows would still violate the limit, so the angle limit wins.
            sat.steer_rate = if previous_steer > steer_max {
                Clamp::Lower
            } else {
                Clamp::Upper
            };
            steer_in_box
        };
        (
            Input {
                accel_mps2: accel,
                steer_rad: steer,
            },
            sat,
        )
    }

    /// The collision circles at state `s` (world-frame centres, common radius).
    pub fn collision_circles(&self, s: &VehicleState) -> CollisionCircles {
        self.geometry.collision_circles(&s.pose())
    }

    /// The body box's corners at state `s`, world frame, counter-clockwise starting at the
    /// rear right: rear-right, front-right, front-left, rear-left.
    pub fn body_corners(&self, s: &VehicleState) -> [Point; 4] {
        self.geometry.body_corners(&s.pose())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use reasonable_base::geom::angle_diff;
    use std::f64::consts::FRAC_PI_2;

    const DT_S: f64 = 0.1;

    fn model(l_r_m: f64) -> BicycleModel {
        let params = VehicleGeometry {
            reference_ahead_of_rear_axle_m: l_r_m,
            ..VehicleGeometry::default()
        };
        BicycleModel::new(params, VehicleLimits::default()).expect("valid defaults")
    }

    fn state(x_m: f64, y_m: f64, heading_rad: f64, speed_mps: f64) -> VehicleState {
        VehicleState {
            x_m,
            y_m,
            heading_rad,
            speed_mps,
        }
    }

    /// Runs `steps` steps with a constant input and returns every state (incl. the first).
    fn run(m: &BicycleModel, s0: VehicleState, u: Input, steps: usize) -> Vec<VehicleState> {
        let mut out = vec![s0];
        for _ in 0..steps {
            let next = m.step(out.last().expect("non-empty"), u, DT_S);
            out.push(next);
        }
        out
    }

    #[test]
    fn defaults_validate_and_bad_values_are_all_reported() {
        assert!(VehicleGeometry::default().validate().is_ok());
        assert!(VehicleLimits::default().validate().is_ok());
        let params = VehicleGeometry {
            wheelbase_m: -1.0,
            width_m: 0.0,
            collision_circle_offsets_m: vec![],
            ..VehicleGeometry::default()
        };
        let limits = VehicleLimits {
            accel_min_mps2: 1.0,
            steer_max_deg: 90.0,
            speed_max_kmh: f64::NAN,
            ..VehicleLimits::default()
        };
        let errors = BicycleModel::new(params, limits).expect_err("invalid");
        let keys: Vec<&str> = errors.iter().map(|e| e.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "params.wheelbase_m",
                "params.width_m",
                "params.collision_circle_offsets_m",
                "limits.accel_min_mps2",
                "limits.steer_max_deg",
                "limits.speed_max_kmh",
            ]
        );
        let too_far = VehicleGeometry {
            reference_ahead_of_rear_axle_m: 3.0,
            ..VehicleGeometry::default()
        };
        let errors = too_far.validate().expect_err("l_r beyond the wheelbase");
        assert_eq!(errors[0].key, "reference_ahead_of_rear_axle_m");
    }

    #[test]
    fn settings_deserialize_with_defaults_and_reject_unknown_keys() {
        let limits: VehicleLimits =
            serde_json::from_str(r#"{"speed_max_kmh": 50}"#).expect("partial settings");
        assert_eq!(limits.speed_max_kmh, 50.0);
        assert_eq!(limits.accel_min_mps2, -10.0);
        assert!(serde_json::from_str::<VehicleGeometry>(r#"{"wheelbase": 2.8}"#).is_err());
        let limits = VehicleLimits::default();
        assert!((limits.steer_step_max_rad(DT_S) - 3f64.to_radians()).abs() < 1e-15);
        assert!((limits.speed_max_mps() - 30.0 / 3.6).abs() < 1e-15);
        assert!((limits.speed_min_mps() + 5.0 / 3.6).abs() < 1e-15);
    }

    /// Rear-axle reference (l_r = 0): with constant δ and v the rear axle runs on a circle
    /// of radius R = L / tan δ about the point R to its left, at angular rate v / R.
    #[test]
    fn rear_axle_follows_the_closed_form_arc() {
        let m = model(0.0);
        let (v_mps, steer_rad) = (3.0_f64, 0.2_f64);
        let radius_m = 2.86 / steer_rad.tan(); // 14.08 m
        let s0 = state(2.0, -22.0, FRAC_PI_2, v_mps);
        let centre = s0.pose().pos_in_world(0.0, radius_m);
        let u = Input {
            accel_mps2: 0.0,
            steer_rad,
        };
        let states = run(&m, s0, u, 300); // 30 s: more than one full circle (29.5 s)
        for (k, s) in states.iter().enumerate() {
            let t_s = k as f64 * DT_S;
            let swept_rad = v_mps / radius_m * t_s;
            // Closed form: the radius from the centre starts along +x and turns with the car.
            let x_ref = centre.x + radius_m * swept_rad.cos();
            let y_ref = centre.y + radius_m * swept_rad.sin();
            let angle = FRAC_PI_2 + swept_rad;
            assert!(
                (s.x_m - x_ref).abs() < 1e-6 && (s.y_m - y_ref).abs() < 1e-6,
                "step {k}: ({}, {}) vs ({x_ref}, {y_ref})",
                s.x_m,
                s.y_m
            );
            assert!(angle_diff(s.heading_rad, angle).abs() < 1e-9, "step {k}");
            assert_eq!(s.speed_mps, v_mps);
        }
    }

    /// Reference point l_r ahead of the rear axle: the rotation centre is still R = L / tan δ
    /// to the left of the rear axle, so the reference point runs on radius sqrt(R² + l_r²)
    /// at angular rate v / sqrt(R² + l_r²) (v is the reference point's speed).
    #[test]
    fn reference_point_ahead_of_the_axle_follows_the_wider_arc() {
        let l_r_m = 1.43;
        let m = model(l_r_m);
        let (v_mps, steer_rad) = (4.0_f64, -0.3_f64);
        let radius_m = 2.86 / steer_rad.tan(); // negative: a right turn
        let ref_radius_m = radius_m.hypot(l_r_m);
        let s0 = state(0.0, 0.0, 0.3, v_mps);
        let rear = s0.pose().pos_in_world(-l_r_m, 0.0);
        let centre = rear + s0.pose().left() * radius_m;
        let u = Input {
            accel_mps2: 0.0,
            steer_rad,
        };
        let rate_rad_per_s = -v_mps / ref_radius_m;
        for (k, s) in run(&m, s0, u, 200).iter().enumerate() {
            let t_s = k as f64 * DT_S;
            let r = (s.pose().position() - centre).norm();
            assert!((r - ref_radius_m).abs() < 1e-6, "step {k}: radius {r}");
            let heading = 0.3 + rate_rad_per_s * t_s;
            assert!(angle_diff(s.heading_rad, heading).abs() < 1e-9, "step {k}");
        }
    }

    #[test]
    fn straight_line_and_constant_acceleration_are_exact() {
        let m = model(0.0);
        let heading = 0.7_f64;
        let s0 = state(1.0, 2.0, heading, 1.0);
        let u = Input {
            accel_mps2: 0.5,
            steer_rad: 0.0,
        };
        // 10 s: v = 1 + 0.5 t stays below 30 km/h (6 m/s at the end).
        for (k, s) in run(&m, s0, u, 100).iter().enumerate() {
            let t_s = k as f64 * DT_S;
            let dist_m = 1.0 * t_s + 0.25 * t_s * t_s;
            // RK4 integrates the quadratic exactly: only rounding remains.
            assert!(
                (s.x_m - (1.0 + dist_m * heading.cos())).abs() < 1e-11,
                "{k}"
            );
            assert!(
                (s.y_m - (2.0 + dist_m * heading.sin())).abs() < 1e-11,
                "{k}"
            );
            assert!((s.speed_mps - (1.0 + 0.5 * t_s)).abs() < 1e-12, "{k}");
            assert_eq!(s.heading_rad, heading);
        }
    }

    #[test]
    fn speed_is_clamped_to_the_limits() {
        let m = model(0.0);
        let fast = run(
            &m,
            state(0.0, 0.0, 0.0, 8.0),
            Input {
                accel_mps2: 2.0,
                steer_rad: 0.0,
            },
            20,
        );
        let last = fast.last().expect("states");
        assert_eq!(last.speed_mps, 30.0 / 3.6);
        let back = run(
            &m,
            state(0.0, 0.0, 0.0, 0.0),
            Input {
                accel_mps2: -10.0,
                steer_rad: 0.0,
            },
            5,
        );
        assert_eq!(back.last().expect("states").speed_mps, -5.0 / 3.6);
    }

    #[test]
    fn step_is_deterministic() {
        let m = model(0.5);
        let s0 = state(2.0, -22.0, FRAC_PI_2, 1.389);
        let inputs = |k: usize| Input {
            accel_mps2: ((k as f64) * 0.37).sin(),
            steer_rad: 0.3 * ((k as f64) * 0.11).cos(),
        };
        let go = || {
            let mut s = s0;
            for k in 0..500 {
                s = m.step(&s, inputs(k), DT_S);
            }
            s
        };
        let (a, b) = (go(), go());
        assert_eq!(a.x_m.to_bits(), b.x_m.to_bits());
        assert_eq!(a.y_m.to_bits(), b.y_m.to_bits());
        assert_eq!(a.heading_rad.to_bits(), b.heading_rad.to_bits());
        assert_eq!(a.speed_mps.to_bits(), b.speed_mps.to_bits());
    }

    #[test]
    fn saturate_clamps_and_reports_every_bound() {
        let m = model(0.0);
        let step = 3f64.to_radians();
        let prev = Input {
            accel_mps2: 0.0,
            steer_rad: 0.1,
        };
        let (u, sat) = m.saturate(
            Input {
                accel_mps2: 5.0,
                steer_rad: 0.1 + 0.01,
            },
            prev,
            DT_S,
        );
        assert_eq!(u.accel_mps2, 2.0);
        assert_eq!(sat.accel, Clamp::Upper);
        assert_eq!(
            (u.steer_rad, sat.steer, sat.steer_rate),
            (0.11, Clamp::None, Clamp::None)
        );

        let (u, sat) = m.saturate(
            Input {
                accel_mps2: -20.0,
                steer_rad: -1.0,
            },
            prev,
            DT_S,
        );
        assert_eq!(u.accel_mps2, -10.0);
        assert_eq!(sat.accel, Clamp::Lower);
        assert_eq!(sat.steer, Clamp::Lower);
        assert_eq!(sat.steer_rate, Clamp::Lower);
        assert!((u.steer_rad - (0.1 - step)).abs() < 1e-15);

        // At the angle limit the rate window is cut by the limit.
        let at_limit = Input {
            accel_mps2: 0.0,
            steer_rad: 45f64.to_radians(),
        };
        let (u, sat) = m.saturate(
            Input {
                accel_mps2: 0.0,
                steer_rad: 2.0,
            },
            at_limit,
            DT_S,
        );
        assert_eq!(u.steer_rad, 45f64.to_radians());
        assert_eq!((sat.steer, sat.steer_rate), (Clamp::Upper, Clamp::None));

        let (u, sat) = m.saturate(
            Input {
                accel_mps2: f64::NAN,
                steer_rad: f64::INFINITY,
            },
            prev,
            DT_S,
        );
        assert!(sat.non_finite && sat.any());
        assert_eq!(u, prev);
    }

    #[test]
    fn shape_follows_the_rear_axle() {
        let m = model(0.0);
        let s = state(2.0, -22.0, FRAC_PI_2, 0.0);
        let circles = m.collision_circles(&s);
        assert_eq!(circles.radius_m, 1.414);
        let c = circles.centres();
        assert_eq!(c.len(), 2);
        assert!((c[0] - Point::new(2.0, -21.32)).norm() < 1e-12);
        assert!((c[1] - Point::new(2.0, -19.82)).norm() < 1e-12);
        // Body 2.0 x 3.5 centred 1.43 ahead: y from -22.32 to -18.82, x from 1 to 3.
        let corners = m.body_corners(&s);
        let expect = [(3.0, -22.32), (3.0, -18.82), (1.0, -18.82), (1.0, -22.32)];
        for (p, (x, y)) in corners.iter().zip(expect) {
            assert!((p.x - x).abs() < 1e-12 && (p.y - y).abs() < 1e-12, "{p}");
        }
        // With l_r > 0 the shape stays attached to the rear axle.
        let shifted = model(1.0);
        let ahead = state(2.0, -21.0, FRAC_PI_2, 0.0);
        assert!((shifted.collision_circles(&ahead).centres()[0] - c[0]).norm() < 1e-12);
    }
}
