//! One MPC step in a realistic tracking situation: warm (linearised about the previous
//! solution), in the middle of a 4 m lane change at 5 m/s, default settings (N = 13), with
//! the default solver (the active set: `mpc_step`, `mpc_step_rolling`) and the reference
//! (Clarabel: `mpc_step_clarabel`, `mpc_step_rolling_clarabel`).
//!
//! Before measuring, the closed loop runs the lane change once per solver and prints the
//! median and maximum of the solver's own solve time and iteration count over its 140 steps.
//! `mpc_step_rolling` measures the steps of that closed loop one after the other;
//! `mpc_step_braking` a step whose bounds are active (hard braking for a stop point 1 m
//! ahead at 8 m/s), where the active set has changes to make.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use reasonable_base::body::VehicleGeometry;
use reasonable_control::{Mpc, MpcSettings, MpcSolver, ReferencePoint};
use reasonable_sim::vehicle::{BicycleModel, Input, VehicleLimits, VehicleState};

const DT_S: f64 = 0.1;
const SPEED_MPS: f64 = 5.0;

/// Lateral position of the path at longitudinal `y` (straight, 4 m half-cosine shift over
/// 25 m starting at y = -12, straight), and its slope dx/dy.
fn lane_change(y_m: f64) -> (f64, f64) {
    let (start, len) = (-12.0, 25.0);
    let t = ((y_m - start) / len).clamp(0.0, 1.0);
    let x = 2.0 - 2.0 * (1.0 - (std::f64::consts::PI * t).cos());
    let slope = if (0.0..1.0).contains(&t) {
        -2.0 * std::f64::consts::PI / len * (std::f64::consts::PI * t).sin()
    } else {
        0.0
    };
    (x, slope)
}

fn reference(s: &VehicleState, n: usize, out: &mut Vec<ReferencePoint>) {
    out.clear();
    for k in 1..=n {
        let y = s.y_m + SPEED_MPS * DT_S * k as f64;
        let (x, slope) = lane_change(y);
        out.push(ReferencePoint {
            x_m: x,
            y_m: y,
            heading_rad: 1f64.atan2(slope),
            speed_mps: SPEED_MPS,
        });
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn bench_mpc_step(c: &mut Criterion) {
    bench_solver(c, MpcSolver::ActiveSet, "");
    bench_solver(c, MpcSolver::Clarabel, "_clarabel");
}

fn bench_solver(c: &mut Criterion, solver: MpcSolver, suffix: &str) {
    let model = BicycleModel::new(VehicleGeometry::default(), VehicleLimits::default())
        .expect("default vehicle");
    let settings = MpcSettings {
        solver,
        ..MpcSettings::default()
    };
    let mut mpc = Mpc::new(&settings, &model, DT_S).expect("default MPC");
    let mut state = VehicleState {
        x_m: 2.0,
        y_m: -22.0,
        heading_rad: std::f64::consts::FRAC_PI_2,
        speed_mps: SPEED_MPS,
    };
    let mut applied = Input::default();
    let mut refs = Vec::with_capacity(mpc.horizon_steps());
    let (mut times, mut iters) = (Vec::new(), Vec::new());
    let mut mid_run = None;
    for step in 0..140 {
        reference(&state, mpc.horizon_steps(), &mut refs);
        if step == 40 {
            // y ≈ -2: mid-manoeuvre, steering active.
            mid_run = Some((state, applied, refs.clone()));
        }
        let out = mpc.step(&state, applied, &refs);
        assert!(out.status.is_success(), "step {step}: {:?}", out.status);
        times.push(out.solve_time_s);
        iters.push(f64::from(out.iterations));
        applied = model.saturate(out.input, applied, DT_S).0;
        state = model.step(&state, applied, DT_S);
    }
    let max_t = times.iter().copied().fold(0.0, f64::max);
    let max_i = iters.iter().copied().fold(0.0, f64::max);
    eprintln!(
        "closed-loop lane change, 140 steps, {solver:?}: solve time median {:.1} µs, max {:.1} µs; \
         iterations median {}, max {}",
        median(&mut times) * 1e6,
        max_t * 1e6,
        median(&mut iters),
        max_i
    );

    let (state, applied, mut refs) = mid_run.expect("recorded");
    // Warm the MPC on this very situation (as it would be after the previous step).
    mpc.step(&state, applied, &refs);
    c.bench_function(&format!("mpc_step{suffix}"), |b| {
        b.iter(|| mpc.step(black_box(&state), black_box(applied), black_box(&refs)))
    });

    // A step with bounds active: 8 m/s with the reference standing still 1 m ahead (a
    // stop point), so the braking meets the deceleration limit and the speed bounds; warm.
    let braking = VehicleState {
        speed_mps: 8.0,
        ..state
    };
    let stop: Vec<ReferencePoint> = (0..mpc.horizon_steps())
        .map(|_| ReferencePoint {
            x_m: braking.x_m,
            y_m: braking.y_m + 1.0,
            heading_rad: braking.heading_rad,
            speed_mps: 0.0,
        })
        .collect();
    mpc.reset();
    mpc.step(&braking, Input::default(), &stop);
    let out = mpc.step(&braking, Input::default(), &stop);
    assert!(out.status.is_success(), "braking: {:?}", out.status);
    eprintln!(
        "braking from 8 m/s, {solver:?}: {} iterations, a_0 = {:.2} m/s²",
        out.iterations, out.input.accel_mps2
    );
    c.bench_function(&format!("mpc_step_braking{suffix}"), |b| {
        b.iter(|| {
            mpc.step(
                black_box(&braking),
                black_box(Input::default()),
                black_box(&stop),
            )
        })
    });

    // The same, but every iteration is the next step of the closed loop (data change every
    // solve, as in a run); the lane change restarts every 140 steps. Includes the plant step
    // and the reference (about 1 µs).
    let start = VehicleState {
        x_m: 2.0,
        y_m: -22.0,
        heading_rad: std::f64::consts::FRAC_PI_2,
        speed_mps: SPEED_MPS,
    };
    let (mut s, mut u, mut k) = (start, Input::default(), 0usize);
    mpc.reset();
    c.bench_function(&format!("mpc_step_rolling{suffix}"), |b| {
        b.iter(|| {
            if k == 140 {
                (s, u, k) = (start, Input::default(), 0);
                mpc.reset();
            }
            reference(&s, mpc.horizon_steps(), &mut refs);
            let out = mpc.step(&s, u, &refs);
            u = model.saturate(out.input, u, DT_S).0;
            s = model.step(&s, u, DT_S);
            k += 1;
            out.iterations
        })
    });
}

criterion_group!(benches, bench_mpc_step);
criterion_main!(benches);
