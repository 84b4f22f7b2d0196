//! A cheap path tracker: the predictor the `reasons` decision policy rolls candidates out
//! with in place of a second MPC (about a microsecond a step against the MPC's ~150 µs).
//!
//! It is a stand-in for the MPC's closed loop, not a controller for the run: it reads the
//! same reference the MPC is given (built from the ego's own projection every step, so the
//! speed the MPC tracks one step ahead is `reference[0].speed_mps`) and the same path.
//!
//! - Speed: the constant acceleration (within the vehicle's limits) whose motion from now,
//!   stopping once at standstill, best meets the first `fit_steps` reference positions along
//!   the path, weighted as the MPC weighs positions (`parallel` per stage,
//!   `terminal_position` at the last); a golden-section search of the weighted squared
//!   error. Because the reference is
//!   laid out again from the ego every step, the MPC accelerates and brakes harder than the
//!   profile and anticipates a stop by its horizon; so does this fit. It never brakes past
//!   standstill within a step.
//! - Steering: pure pursuit of the path point `max(lookahead_min_m, lookahead_s · v)` ahead of
//!   the ego's projection, for the rear-axle reference: `δ = atan(2 L sin α / l_d)` with α the
//!   angle from the heading to that point (exact for the scenarios' `l_r = 0`). The MPC
//!   anticipates a turn by its horizon; the lookahead plays that part.
//!
//! The actuator limits (acceleration, steering angle and rate) are the simulator's
//! ([`reasonable_sim::vehicle::BicycleModel::saturate`]), applied by the world as for the MPC.
//! How close this is to the MPC's closed loop is checked per candidate of the paper's and the
//! oncoming-car scenario (`crates/supervisor/src/episode/decide.rs`, its tests).

use crate::mpc::{MpcWeights, ReferencePoint};
use reasonable_base::geom::angle_diff;
use reasonable_plan::Path;
use reasonable_sim::vehicle::{Input, VehicleLimits, VehicleState};

/// Pure pursuit with a speed-scaled lookahead, and an acceleration fitted to the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathTracker {
    /// The lookahead distance per unit speed, s.
    pub lookahead_s: f64,
    /// The least lookahead distance, m (at low speed).
    pub lookahead_min_m: f64,
    /// How many of the reference's points the acceleration is fitted to (the first ones).
    pub fit_steps: usize,
    /// The weight of each fitted point's position but the last (the MPC's `parallel`).
    pub stage_weight: f64,
    /// The weight of the last one (the MPC's `terminal_position`).
    pub terminal_weight: f64,
    /// The acceleration's bounds, m/s² (the vehicle's).
    pub accel_min_mps2: f64,
    pub accel_max_mps2: f64,
}

/// Golden-section iterations of the acceleration fit: the bracket shrinks to 0.618^40 of
/// the limits' span (12 m/s² → below 1e-7 m/s²).
const FIT_ITERATIONS: usize = 40;

impl PathTracker {
    /// The tracker standing in for an MPC with these weights and a vehicle with these
    /// limits. The lookahead (0.6 s, at least 3 m) and the fit over the first 4 points
    /// (0.4 s) are calibrated against the paper's MPC (N = 13, 0.1 s) on the paper's
    /// scenario's candidates: over the whole horizon the MPC's weights (every point, the 13th
    /// weighing 13) leave the predicted positions up to 2.5 m behind the MPC's, which
    /// accelerates harder than its reference (the reference is laid out again from the ego
    /// every step); the first 4 points bring that under 0.9 m. A longer lookahead cuts the
    /// passes' corners (over the road's edge where the MPC stays on it), a shorter one
    /// overshoots them.
    pub fn for_mpc(weights: &MpcWeights, limits: &VehicleLimits) -> Self {
        Self {
            lookahead_s: 0.6,
            lookahead_min_m: 3.0,
            fit_steps: 4,
            stage_weight: weights.parallel,
            terminal_weight: weights.terminal_position,
            accel_min_mps2: limits.accel_min_mps2,
            accel_max_mps2: limits.accel_max_mps2,
        }
    }
}

impl PathTracker {
    /// The input wanted at `state`, `progress_m` along `path` (the reference builder's
    /// projection), towards `reference` (the MPC's, `reference[0]` one step of `dt_s` ahead).
    /// Not yet saturated.
    pub fn input(
        &self,
        path: &Path,
        progress_m: f64,
        state: &VehicleState,
        wheelbase_m: f64,
        reference: &[ReferencePoint],
        dt_s: f64,
    ) -> Input {
        let v = state.speed_mps;
        let accel_mps2 = self.fitted_accel_mps2(path.sample_at(progress_m), v, reference, dt_s);
        let lookahead_m = (self.lookahead_s * v.abs()).max(self.lookahead_min_m);
        let ahead = path.sample_at(progress_m + lookahead_m);
        let (dx, dy) = (ahead.x_m - state.x_m, ahead.y_m - state.y_m);
        let distance_m = dx.hypot(dy);
        let steer_rad = if distance_m < 1e-6 {
            0.0
        } else {
            let alpha = angle_diff(dy.atan2(dx), state.heading_rad);
            (2.0 * wheelbase_m * alpha.sin() / distance_m).atan()
        };
        Input {
            accel_mps2,
            steer_rad,
        }
    }

    /// The constant acceleration from `from` (the ego's projection) at `speed_mps` that best
    /// meets the reference's positions, each at its distance along the path (the chords
    /// between consecutive points, which lie on the path).
    fn fitted_accel_mps2(
        &self,
        from: reasonable_plan::path::PathPoint,
        speed_mps: f64,
        reference: &[ReferencePoint],
        dt_s: f64,
    ) -> f64 {
        let mut along = [0.0; 64];
        let n = reference.len().min(along.len());
        let n = n.min(self.fit_steps);
        let (mut s, mut x, mut y) = (0.0, from.x_m, from.y_m);
        for (a, r) in along.iter_mut().zip(&reference[..n]) {
            s += (r.x_m - x).hypot(r.y_m - y);
            (x, y) = (r.x_m, r.y_m);
            *a = s;
        }
        let v0 = speed_mps.max(0.0);
        let error = |accel: f64| -> f64 {
            let mut e = 0.0;
            for (k, target) in along[..n].iter().enumerate() {
                let t = (k + 1) as f64 * dt_s;
                // Where constant `accel` takes the ego by t, standing once stopped.
                let travelled = if accel < 0.0 && v0 + accel * t < 0.0 {
                    -v0 * v0 / (2.0 * accel)
                } else {
                    v0 * t + accel * t * t / 2.0
                };
                let w = if k + 1 == n {
                    self.terminal_weight
                } else {
                    self.stage_weight
                };
                e += w * (travelled - target).powi(2);
            }
            e
        };
        let ratio = (5.0_f64.sqrt() - 1.0) / 2.0;
        // Braking harder than to standstill within a step is never better (and would leave
        // the error flat, misleading the search).
        let mut lo = self.accel_min_mps2.max(-v0 / dt_s).min(self.accel_max_mps2);
        let mut hi = self.accel_max_mps2;
        let mut c = hi - ratio * (hi - lo);
        let mut d = lo + ratio * (hi - lo);
        let (mut ec, mut ed) = (error(c), error(d));
        for _ in 0..FIT_ITERATIONS {
            if ec <= ed {
                hi = d;
                (d, ed) = (c, ec);
                c = hi - ratio * (hi - lo);
                ec = error(c);
            } else {
                lo = c;
                (c, ec) = (d, ed);
                d = lo + ratio * (hi - lo);
                ed = error(d);
            }
        }
        // Not past standstill, nor backwards: the reference never leads back.
        ((lo + hi) / 2.0).max(-speed_mps / dt_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use reasonable_base::geom::Point;
    use std::f64::consts::FRAC_PI_2;

    fn straight() -> Path {
        Path::straight(Point::new(0.0, 0.0), Point::new(0.0, 100.0), 0.25).expect("a path")
    }

    /// Thirteen points 0.1 s apart along x = 0 from y = 10, at `v0` m/s accelerating at `a`.
    fn reference(v0: f64, a: f64) -> Vec<ReferencePoint> {
        (1..=13)
            .map(|k| {
                let t = f64::from(k) * 0.1;
                ReferencePoint {
                    x_m: 0.0,
                    y_m: 10.0 + v0 * t + a * t * t / 2.0,
                    heading_rad: FRAC_PI_2,
                    speed_mps: v0 + a * t,
                }
            })
            .collect()
    }

    fn tracker() -> PathTracker {
        PathTracker::for_mpc(&MpcWeights::default(), &VehicleLimits::default())
    }

    #[test]
    fn on_the_path_it_steers_straight_and_fits_the_references_acceleration() {
        let state = VehicleState {
            x_m: 0.0,
            y_m: 10.0,
            heading_rad: FRAC_PI_2,
            speed_mps: 4.0,
        };
        // The reference accelerates at 1.5 m/s² from the ego's speed: that is the fit.
        let u = tracker().input(&straight(), 10.0, &state, 2.86, &reference(4.0, 1.5), 0.1);
        assert!(u.steer_rad.abs() < 1e-12, "{}", u.steer_rad);
        assert!((u.accel_mps2 - 1.5).abs() < 1e-6, "{}", u.accel_mps2);
        // A reference 0.2 m/s faster than the ego: it catches up over the first four points,
        // a = Σ w c r / Σ w c² with c = t²/2, r = 0.2 t (about 1.1 m/s²).
        let u = tracker().input(&straight(), 10.0, &state, 2.86, &reference(4.2, 0.0), 0.1);
        let (mut num, mut den) = (0.0, 0.0);
        for k in 1..=4 {
            let t = f64::from(k) * 0.1;
            let w = if k == 4 { 13.0 } else { 1.0 };
            num += w * t * t / 2.0 * 0.2 * t;
            den += w * (t * t / 2.0).powi(2);
        }
        assert!((u.accel_mps2 - num / den).abs() < 1e-6, "{}", u.accel_mps2);
    }

    #[test]
    fn it_never_brakes_past_standstill_within_a_step() {
        let state = VehicleState {
            x_m: 0.0,
            y_m: 10.0,
            heading_rad: FRAC_PI_2,
            speed_mps: 0.2,
        };
        // Every point at the ego: a stop right here.
        let stop = vec![
            ReferencePoint {
                x_m: 0.0,
                y_m: 10.0,
                heading_rad: FRAC_PI_2,
                speed_mps: 0.0,
            };
            13
        ];
        let u = tracker().input(&straight(), 10.0, &state, 2.86, &stop, 0.1);
        assert!((u.accel_mps2 - -2.0).abs() < 1e-6, "{}", u.accel_mps2);
    }

    #[test]
    fn off_to_the_right_it_steers_left_by_pure_pursuit() {
        // 1 m right of a path along +y, heading along it, at 5 m/s: lookahead 3 m, the point
        // (0, 13) from (1, 10): α = atan2(3, -1) − π/2, δ = atan(2 L sin α / √10).
        let state = VehicleState {
            x_m: 1.0,
            y_m: 10.0,
            heading_rad: FRAC_PI_2,
            speed_mps: 5.0,
        };
        let u = tracker().input(&straight(), 10.0, &state, 2.86, &reference(5.0, 0.0), 0.1);
        let alpha = 3.0_f64.atan2(-1.0) - FRAC_PI_2;
        let expected = (2.0 * 2.86 * alpha.sin() / 10.0_f64.sqrt()).atan();
        assert!(u.steer_rad > 0.0, "left is positive");
        assert!((u.steer_rad - expected).abs() < 1e-12);
    }
}
