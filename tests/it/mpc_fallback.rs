//! The MPC's failure paths: bad references and states, a solver that stops early, and
//! measured speeds outside the bounds (which must *not* fail).

use std::f64::consts::FRAC_PI_2;

use reasonable_base::body::VehicleGeometry;
use reasonable_control::{Mpc, MpcSettings, MpcSolver, MpcStatus, ReferencePoint};
use reasonable_sim::vehicle::{BicycleModel, Input, VehicleLimits, VehicleState};

const DT_S: f64 = 0.1;
/// The default fallback deceleration, m/s².
const FALLBACK_DECEL_MPS2: f64 = 3.0;

fn model() -> BicycleModel {
    BicycleModel::new(VehicleGeometry::default(), VehicleLimits::default()).unwrap()
}

fn mpc(settings: &MpcSettings) -> Mpc {
    Mpc::new(settings, &model(), DT_S).unwrap()
}

/// The default settings with each solver.
fn both_solvers() -> [MpcSettings; 2] {
    [MpcSolver::ActiveSet, MpcSolver::Clarabel].map(|solver| MpcSettings {
        solver,
        ..MpcSettings::default()
    })
}

fn moving(speed_mps: f64) -> VehicleState {
    VehicleState {
        x_m: 2.0,
        y_m: -22.0,
        heading_rad: FRAC_PI_2,
        speed_mps,
    }
}

/// The straight-lane reference ahead of `s` at `speed_mps`.
fn lane(s: &VehicleState, speed_mps: f64, n: usize) -> Vec<ReferencePoint> {
    (1..=n)
        .map(|k| ReferencePoint {
            x_m: 2.0,
            y_m: s.y_m + speed_mps * DT_S * k as f64,
            heading_rad: FRAC_PI_2,
            speed_mps,
        })
        .collect()
}

const STEERING: Input = Input {
    accel_mps2: 0.5,
    steer_rad: 0.04,
};

#[test]
fn nan_in_the_reference_brakes_and_holds_the_steering() {
    let mut m = mpc(&MpcSettings::default());
    let s = moving(5.0);
    let mut reference = lane(&s, 5.0, 13);
    reference[6].y_m = f64::NAN;
    let out = m.step(&s, STEERING, &reference);
    assert_eq!(out.status, MpcStatus::InvalidReference);
    assert!(out.fallback_used);
    assert_eq!(out.input.accel_mps2, -FALLBACK_DECEL_MPS2);
    assert_eq!(out.input.steer_rad, STEERING.steer_rad);
    assert_eq!((out.iterations, out.solve_time_s), (0, 0.0));
    assert!(out.objective.is_nan());
    // The prediction is the rollout of the fallback: slowing down, steering held.
    let pred = m.predicted_states();
    assert_eq!(pred.len(), 14);
    assert!(pred.windows(2).all(|w| w[1].speed_mps < w[0].speed_mps));
    assert!(m.predicted_inputs().iter().all(|u| *u == out.input));
}

#[test]
fn a_reference_of_the_wrong_length_is_reported_not_a_panic() {
    let mut m = mpc(&MpcSettings::default());
    let s = moving(2.0);
    for len in [0, 12, 14] {
        let out = m.step(&s, Input::default(), &lane(&s, 2.0, len));
        assert_eq!(out.status, MpcStatus::InvalidReference, "length {len}");
        assert!(out.fallback_used && out.input.accel_mps2 < 0.0);
    }
}

#[test]
fn a_non_finite_state_or_applied_input_is_reported() {
    let mut m = mpc(&MpcSettings::default());
    let good = moving(2.0);
    let reference = lane(&good, 2.0, 13);
    let out = m.step(&moving(f64::NAN), Input::default(), &reference);
    assert_eq!(out.status, MpcStatus::InvalidState);
    assert!(out.fallback_used);
    assert_eq!(out.input.accel_mps2, -FALLBACK_DECEL_MPS2);
    assert!(m.predicted_states().is_empty());
    let nan_steer = Input {
        accel_mps2: 0.0,
        steer_rad: f64::NAN,
    };
    let out = m.step(&good, nan_steer, &reference);
    assert_eq!(out.status, MpcStatus::InvalidState);
    assert_eq!(out.input.steer_rad, 0.0);
}

/// One interior-point iteration cannot converge: MaxIterations, then the fallback.
#[test]
fn an_iteration_limit_gives_the_fallback() {
    let settings = MpcSettings {
        solver: MpcSolver::Clarabel,
        max_iterations: 1,
        ..MpcSettings::default()
    };
    let mut m = mpc(&settings);
    let s = moving(4.0);
    let out = m.step(&s, STEERING, &lane(&s, 4.0, 13));
    assert_eq!(out.status, MpcStatus::MaxIterations);
    assert!(out.fallback_used);
    assert_eq!(out.iterations, 1);
    assert!(out.solve_time_s > 0.0);
    assert_eq!(out.input.accel_mps2, -FALLBACK_DECEL_MPS2);
    assert_eq!(out.input.steer_rad, STEERING.steer_rad);
}

/// The active set with room for one change, 3.5 m beside the lane with the wheel turned
/// the wrong way: the steering-step bounds of many stages must enter, MaxIterations, then
/// the fallback; with the default limit the same step solves.
#[test]
fn an_active_set_change_limit_gives_the_fallback() {
    let settings = MpcSettings {
        max_iterations: 1,
        ..MpcSettings::default()
    };
    let s = VehicleState {
        x_m: -1.5,
        ..moving(5.0)
    };
    let reference = lane(&moving(5.0), 5.0, 13);
    let out = mpc(&settings).step(&s, STEERING, &reference);
    assert_eq!(out.status, MpcStatus::MaxIterations);
    assert!(out.fallback_used);
    assert_eq!(out.iterations, 1);
    assert_eq!(out.input.accel_mps2, -FALLBACK_DECEL_MPS2);
    assert_eq!(out.input.steer_rad, STEERING.steer_rad);
    let out = mpc(&MpcSettings::default()).step(&s, STEERING, &reference);
    assert_eq!(out.status, MpcStatus::Solved);
    assert!(out.iterations > 1, "{} changes", out.iterations);
}

/// The fallback brakes towards standstill, never through it: slow forward motion gets just
/// the deceleration that stops within the step, reversing gets a positive acceleration, a
/// car at rest gets 0, all within the acceleration limits; the steering is held but clamped into its limit.
#[test]
fn the_fallback_stops_without_reversing() {
    let mut m = mpc(&MpcSettings::default());
    let bad: Vec<ReferencePoint> = Vec::new();
    // Reversing at 1 m/s wants +3 m/s², clamped to the +2 m/s² limit.
    let cases = [(0.1, -1.0), (-1.0, 2.0), (-0.05, 0.5), (0.0, 0.0)];
    for (speed_mps, accel_mps2) in cases {
        let out = m.step(&moving(speed_mps), Input::default(), &bad);
        assert!(out.fallback_used);
        assert!(
            (out.input.accel_mps2 - accel_mps2).abs() < 1e-12,
            "v = {speed_mps}"
        );
    }
    let beyond = Input {
        accel_mps2: 0.0,
        steer_rad: 1.0,
    };
    let out = m.step(&moving(1.0), beyond, &bad);
    assert_eq!(out.input.steer_rad, 45f64.to_radians());
}

/// After a failure the next valid step solves again (cold, about the held input).
#[test]
fn recovers_after_a_failure() {
    for settings in both_solvers() {
        let mut m = mpc(&settings);
        let s = moving(3.0);
        let reference = lane(&s, 3.0, 13);
        assert!(m.step(&s, STEERING, &reference[..5]).fallback_used);
        let out = m.step(&s, STEERING, &reference);
        assert_eq!(out.status, MpcStatus::Solved);
        assert!(!out.fallback_used && out.objective.is_finite());
        // The car is on the lane at the reference speed: the MPC unwinds the held steering
        // and acceleration (not all at once: the rate weights spread it over several steps).
        assert!(out.input.steer_rad >= 0.0 && out.input.steer_rad < 0.5 * STEERING.steer_rad);
        assert!(out.input.accel_mps2.abs() < 0.5 * STEERING.accel_mps2);
    }
}

/// Measured speeds slightly (or far) outside [-5, 30] km/h, with either solver: the QP stays feasible (its speed
/// bounds are relaxed along the fastest recovery, plus 1e-3 m/s), and the MPC brings the
/// speed back: far outside, at the full deceleration (-10 m/s²) or acceleration (+2 m/s²);
/// once the recovery could have ended, the predicted speeds are back within the bounds.
#[test]
fn speeds_outside_the_bounds_are_still_solved() {
    let vmax = 30.0 / 3.6;
    let vmin = -5.0 / 3.6;
    let margin = 1e-3 + 1e-7;
    for (speed_mps, target_mps) in [
        (vmax + 0.01, vmax),
        (vmax + 3.0, vmax),
        (vmin - 0.01, 0.0),
        (vmin - 2.0, 0.0),
    ] {
        for settings in both_solvers() {
            let mut m = mpc(&settings);
            let s = moving(speed_mps);
            let out = m.step(&s, Input::default(), &lane(&s, target_mps, 13));
            assert_eq!(out.status, MpcStatus::Solved, "v = {speed_mps}");
            assert!(!out.fallback_used);
            if speed_mps > vmax {
                assert!(
                    out.input.accel_mps2 < 0.0,
                    "v = {speed_mps}: {:?}",
                    out.input
                );
            } else {
                assert!(
                    out.input.accel_mps2 > 0.0,
                    "v = {speed_mps}: {:?}",
                    out.input
                );
            }
            if speed_mps == vmax + 3.0 {
                assert!(out.input.accel_mps2 <= -9.99 + 1e-7, "{:?}", out.input);
            }
            if speed_mps == vmin - 2.0 {
                assert!(out.input.accel_mps2 >= 1.99 - 1e-7, "{:?}", out.input);
            }
            // 3 steps at -10 m/s² remove 3 m/s; 10 steps at +2 m/s² add 2 m/s.
            for (k, p) in m.predicted_states().iter().enumerate().skip(10) {
                assert!(
                    p.speed_mps <= vmax + margin && p.speed_mps >= vmin - margin,
                    "k = {k}: {p:?}"
                );
            }
        }
    }
}

/// Reset forgets the prediction; the MPC keeps working.
#[test]
fn reset_forgets_the_previous_solution() {
    for settings in both_solvers() {
        let mut m = mpc(&settings);
        let s = moving(2.0);
        let reference = lane(&s, 2.0, 13);
        assert!(m.step(&s, Input::default(), &reference).status.is_success());
        assert_eq!(m.predicted_states().len(), 14);
        assert_eq!(m.predicted_inputs().len(), 13);
        m.reset();
        assert!(m.predicted_states().is_empty() && m.predicted_inputs().is_empty());
        assert!(m.step(&s, Input::default(), &reference).status.is_success());
    }
}
