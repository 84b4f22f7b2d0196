//! The MPC in closed loop with the bicycle model (RK4 plant, 0.1 s), tracking a path through
//! a projection-based reference: the current rear-axle position is projected onto the path
//! at arc length s₀ and reference point k sits at s₀ + v_ref · k · dt (clamped to the path's
//! end, where the reference speed is 0).
//!
//! Every loop checks that the applied inputs never violate the bounds (acceleration, steering
//! angle, steering step; tolerance 1e-9), that the MPC's own output already meets them (the
//! actuator never has to clamp), and that the speed stays within its bounds.

use std::f64::consts::{FRAC_PI_2, PI};
use std::time::Instant;

use reasonable_base::body::VehicleGeometry;
use reasonable_control::{Mpc, MpcSettings, MpcSolver, MpcStatus, ReferencePoint};
use reasonable_sim::vehicle::{BicycleModel, Input, VehicleLimits, VehicleState};

const DT_S: f64 = 0.1;
const TOL: f64 = 1e-9;

/// A path densely sampled (≤ 5 cm spacing) with cumulative arc length.
struct Path {
    points: Vec<(f64, f64)>,
    s_m: Vec<f64>,
}

impl Path {
    fn from_fn(samples: usize, f: impl Fn(f64) -> (f64, f64)) -> Self {
        let points: Vec<(f64, f64)> = (0..=samples)
            .map(|i| f(i as f64 / samples as f64))
            .collect();
        let mut s_m = vec![0.0];
        for w in points.windows(2) {
            let last = *s_m.last().unwrap();
            s_m.push(last + (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1));
        }
        Self { points, s_m }
    }

    fn length_m(&self) -> f64 {
        *self.s_m.last().unwrap()
    }

    /// Arc length of the nearest point and the signed lateral distance (left positive).
    fn project(&self, x: f64, y: f64) -> (f64, f64) {
        let mut best = (f64::INFINITY, 0.0, 0.0);
        for i in 0..self.points.len() - 1 {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len2 = dx * dx + dy * dy;
            let t = (((x - a.0) * dx + (y - a.1) * dy) / len2).clamp(0.0, 1.0);
            let (px, py) = (a.0 + t * dx, a.1 + t * dy);
            let d = (x - px).hypot(y - py);
            if d < best.0 {
                let side = (dx * (y - a.1) - dy * (x - a.0)).signum();
                best = (d, self.s_m[i] + t * len2.sqrt(), side * d);
            }
        }
        (best.1, best.2)
    }

    /// Point and heading at arc length `s` (clamped to the path).
    fn at(&self, s: f64) -> (f64, f64, f64) {
        let s = s.clamp(0.0, self.length_m());
        let i = match self.s_m.binary_search_by(|v| v.total_cmp(&s)) {
            Ok(i) => i.min(self.points.len() - 2),
            Err(i) => (i - 1).min(self.points.len() - 2),
        };
        let (a, b) = (self.points[i], self.points[i + 1]);
        let t = (s - self.s_m[i]) / (self.s_m[i + 1] - self.s_m[i]);
        (
            a.0 + t * (b.0 - a.0),
            a.1 + t * (b.1 - a.1),
            (b.1 - a.1).atan2(b.0 - a.0),
        )
    }

    fn reference(&self, state: &VehicleState, speed_mps: f64, n: usize) -> Vec<ReferencePoint> {
        let (s0, _) = self.project(state.x_m, state.y_m);
        (1..=n)
            .map(|k| {
                let s = s0 + speed_mps * DT_S * k as f64;
                let (x, y, heading) = self.at(s);
                ReferencePoint {
                    x_m: x,
                    y_m: y,
                    heading_rad: heading,
                    speed_mps: if s < self.length_m() { speed_mps } else { 0.0 },
                }
            })
            .collect()
    }
}

fn model() -> BicycleModel {
    BicycleModel::new(VehicleGeometry::default(), VehicleLimits::default()).unwrap()
}

/// One closed-loop run: every state (from the initial one) and every applied input.
struct Run {
    states: Vec<VehicleState>,
    inputs: Vec<Input>,
    max_solve_iterations: u32,
}

fn closed_loop(path: &Path, start: VehicleState, speed_mps: f64, steps: usize) -> Run {
    closed_loop_with(MpcSolver::default(), path, start, speed_mps, steps)
}

fn closed_loop_with(
    solver: MpcSolver,
    path: &Path,
    start: VehicleState,
    speed_mps: f64,
    steps: usize,
) -> Run {
    let model = model();
    let lim = model.limits().clone();
    let settings = MpcSettings {
        solver,
        ..MpcSettings::default()
    };
    let mut mpc = Mpc::new(&settings, &model, DT_S).unwrap();
    let mut state = start;
    let mut applied = Input::default();
    let mut run = Run {
        states: vec![start],
        inputs: Vec::new(),
        max_solve_iterations: 0,
    };
    let step_max = lim.steer_step_max_rad(DT_S);
    for step in 0..steps {
        let reference = path.reference(&state, speed_mps, mpc.horizon_steps());
        let started = Instant::now();
        let out = mpc.step(&state, applied, &reference);
        let wall_s = started.elapsed().as_secs_f64();
        assert_eq!(out.status, MpcStatus::Solved, "step {step}");
        // The solve time is this solve's, not an accumulation over the run (Clarabel's own
        // timer needs resetting for that).
        assert!(
            out.solve_time_s > 0.0 && out.solve_time_s <= wall_s,
            "step {step}: solve time {} s, step took {wall_s} s",
            out.solve_time_s
        );
        assert!(!out.fallback_used);
        run.max_solve_iterations = run.max_solve_iterations.max(out.iterations);
        let (u, sat) = model.saturate(out.input, applied, DT_S);
        assert!(
            !sat.any(),
            "step {step}: the MPC output needed clamping: {sat:?}"
        );
        assert!(
            u.accel_mps2 >= lim.accel_min_mps2 - TOL && u.accel_mps2 <= lim.accel_max_mps2 + TOL
        );
        assert!(
            u.steer_rad.abs() <= lim.steer_max_rad() + TOL,
            "step {step}"
        );
        assert!(
            (u.steer_rad - applied.steer_rad).abs() <= step_max + TOL,
            "step {step}"
        );
        state = model.step(&state, u, DT_S);
        assert!(
            state.speed_mps >= lim.speed_min_mps() - TOL
                && state.speed_mps <= lim.speed_max_mps() + TOL,
            "step {step}"
        );
        applied = u;
        run.states.push(state);
        run.inputs.push(u);
    }
    run
}

fn state(x_m: f64, y_m: f64, heading_rad: f64, speed_mps: f64) -> VehicleState {
    VehicleState {
        x_m,
        y_m,
        heading_rad,
        speed_mps,
    }
}

fn straight(length_m: f64) -> Path {
    Path::from_fn((length_m / 0.05) as usize, |t| (2.0, -22.0 + t * length_m))
}

/// Start 0.5 m to the right of a straight line at 1.389 m/s (the scenario's 5 km/h), track
/// 5 m/s: the lateral error falls below 5 cm within 3 s and stays there (measured: 2.0 s,
/// overshoot 3.9 cm; final value below 1e-6 m), the heading settles within 0.5° by 4 s, and
/// the speed is within 0.05 m/s of 5 m/s from 3 s on (measured: 2.0 s, accelerating at the
/// 2 m/s² limit).
#[test]
fn tracks_a_straight_line_from_a_lateral_offset() {
    let path = straight(200.0);
    let run = closed_loop(&path, state(2.5, -22.0, FRAC_PI_2, 1.389), 5.0, 150);
    for (k, s) in run.states.iter().enumerate() {
        let t_s = k as f64 * DT_S;
        let (_, lateral_m) = path.project(s.x_m, s.y_m);
        if t_s >= 3.0 {
            assert!(
                lateral_m.abs() < 0.05,
                "t = {t_s:.1} s: lateral error {lateral_m}"
            );
        }
        if t_s >= 4.0 {
            assert!(
                (s.heading_rad - FRAC_PI_2).abs() < 0.5f64.to_radians(),
                "t = {t_s:.1}"
            );
        }
        if t_s >= 3.0 {
            assert!(
                (s.speed_mps - 5.0).abs() < 0.05,
                "t = {t_s:.1} s: speed {}",
                s.speed_mps
            );
        }
    }
    let last = run.states.last().unwrap();
    assert!(path.project(last.x_m, last.y_m).1.abs() < 1e-6);
    // The offset is to the right, so the car must first steer left (positive δ).
    assert!(run.inputs[..5].iter().all(|u| u.steer_rad >= 0.0));
}

/// A 4 m lane change to the left over 25 m (half-cosine lateral profile, peak curvature
/// 0.032 1/m) between straights, at 5 m/s, starting on the path at speed: the lateral error
/// stays below 5 cm throughout (measured: 1.5 cm) and is below 1 mm 10 m into the straight
/// after it (measured: 1e-6 m).
#[test]
fn tracks_a_lane_change() {
    let (before_m, change_m, after_m) = (10.0, 25.0, 30.0);
    let total = before_m + change_m + after_m;
    let path = Path::from_fn((total / 0.05) as usize, |t| {
        let y = t * total;
        let x = if y < before_m {
            2.0
        } else if y < before_m + change_m {
            2.0 - 4.0 * (1.0 - (PI * (y - before_m) / change_m).cos()) / 2.0
        } else {
            -2.0
        };
        (x, -22.0 + y)
    });
    // 9 s at 5 m/s: 45 m, i.e. 10 m into the final straight.
    let run = closed_loop(&path, state(2.0, -22.0, FRAC_PI_2, 5.0), 5.0, 90);
    let mut max_err: f64 = 0.0;
    for s in &run.states {
        max_err = max_err.max(path.project(s.x_m, s.y_m).1.abs());
    }
    let last = run.states.last().unwrap();
    let (s_end, final_err) = path.project(last.x_m, last.y_m);
    assert!(
        s_end > before_m + change_m + 5.0,
        "still in the manoeuvre at s = {s_end}"
    );
    assert!(max_err < 0.05, "max lateral error {max_err}");
    assert!(final_err.abs() < 1e-3, "final lateral error {final_err}");
    assert!((last.heading_rad - FRAC_PI_2).abs() < 1e-3);
}

/// A 15 m straight whose reference ends at its last point (there the reference points
/// coincide and their speed is 0), approached at 5 km/h and at 5 m/s: the car comes to rest
/// (|v| < 0.01 m/s after 20 s) within 2 cm of the end, never passes it by more than 5 cm
/// (5 km/h) / 10 cm (5 m/s), and reverses at most that much from the farthest point it
/// reached. Measured: overshoot and reverse 1.2 cm / 4.2 cm, final position error < 1e-4 m.
#[test]
fn stops_at_the_end_of_the_reference() {
    let path = straight(15.0);
    let end_y = -22.0 + 15.0;
    for (speed_mps, overshoot_m) in [(1.389, 0.05), (5.0, 0.10)] {
        let run = closed_loop(
            &path,
            state(2.0, -22.0, FRAC_PI_2, speed_mps),
            speed_mps,
            200,
        );
        let last = run.states.last().unwrap();
        let farthest = run
            .states
            .iter()
            .map(|s| s.y_m)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            last.speed_mps.abs() < 0.01,
            "{speed_mps}: speed at the end {}",
            last.speed_mps
        );
        assert!(
            (last.y_m - end_y).abs() < 0.02,
            "{speed_mps}: rest at y = {}",
            last.y_m
        );
        assert!(
            farthest - end_y < overshoot_m,
            "{speed_mps}: passed the end by {}",
            farthest - end_y
        );
        assert!(
            farthest - last.y_m < overshoot_m,
            "{speed_mps}: reversed {}",
            farthest - last.y_m
        );
        assert!((last.x_m - 2.0).abs() < 1e-3);
    }
}

/// The whole loop is deterministic with either solver: same inputs, bit-identical
/// trajectory. Iterations: Clarabel's interior point takes at most 20; the active set's
/// cold start askew on the lane makes 25 changes, bounded here at 40.
#[test]
fn closed_loop_is_deterministic() {
    let path = straight(50.0);
    for (solver, most) in [(MpcSolver::Clarabel, 20), (MpcSolver::ActiveSet, 40)] {
        let a = closed_loop_with(solver, &path, state(2.3, -22.0, 1.5, 1.0), 3.0, 40);
        let b = closed_loop_with(solver, &path, state(2.3, -22.0, 1.5, 1.0), 3.0, 40);
        for (sa, sb) in a.states.iter().zip(&b.states) {
            assert_eq!(sa.x_m.to_bits(), sb.x_m.to_bits());
            assert_eq!(sa.y_m.to_bits(), sb.y_m.to_bits());
            assert_eq!(sa.heading_rad.to_bits(), sb.heading_rad.to_bits());
            assert_eq!(sa.speed_mps.to_bits(), sb.speed_mps.to_bits());
        }
        assert!(
            a.max_solve_iterations <= most,
            "{solver:?}: {} iterations",
            a.max_solve_iterations
        );
    }
}
