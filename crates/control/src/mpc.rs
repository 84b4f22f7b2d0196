//! The paper's MPC tracker: a time-varying linearisation of the kinematic bicycle, a sparse
//! QP with the paper's cost, solved by Clarabel every step.
//!
//! # The problem solved at each step
//!
//! Decision variables (state order `[x, y, v, θ]`, as the paper's `A_d` columns):
//! predicted states `x_1 ..= x_N` and inputs `u_0 .. u_{N-1}` (`[a, δ]`). With `r_k` the
//! reference for state `k`:
//!
//! ```text
//! J = Σ_{k=1}^{N-1} [ w⊥ e⊥_k² + w∥ e∥_k² + w_θ (θ_k − θr_k)² + w_v (v_k − vr_k)² ]
//!   + Σ_{k=0}^{N-1} [ w_a a_k² + w_δ δ_k² + w_Δa (a_k − a_{k−1})² + w_Δδ (δ_k − δ_{k−1})² ]
//!   + w_fp ‖p_N − pr_N‖² + w_fθ (θ_N − θr_N)² + w_fv (v_N − vr_N)²
//! ```
//!
//! `e⊥`, `e∥` are the position error perpendicular / parallel to the reference heading at that
//! stage; `u_{−1}` is the input applied during the previous step; the reference heading is
//! unwrapped to within π of the linearisation heading. The paper sums stage costs from
//! `k = 0`; `x_0` is the measured state, so that term is a constant and is left out of the QP
//! (it is not in the reported objective either).
//!
//! Constraints: `x_{k+1} = A_k x_k + B_k u_k + d_k` (the paper's `A_d`, `B_d`, `d_d` at stage
//! k's own linearisation point), `a_min <= a_k <= a_max`, `|δ_k| <= δ_max`,
//! `|δ_k − δ_{k−1}| <= δ̇_max Ts`, and the speed bounds `lo_k <= v_k <= hi_k` on predicted
//! states. The speed obeys `v_{k+1} = v_k + Ts a_k` exactly (in the model and in every
//! linearisation), so the bounds are made feasible from any measured speed `v_0` by relaxing
//! them along the fastest recovery: `lo_k = min(v_min, v_0 + k Ts a_max − ε)`,
//! `hi_k = max(v_max, v_0 + k Ts a_min + ε)`, ε = [`SPEED_BOUND_MARGIN_MPS`]. Inside the
//! bounds they are the plain `[v_min, v_max]` (up to ε); outside, the relaxed bound still forces the
//! fastest return, and ε keeps the feasible set's interior non-empty (an interior-point
//! method needs it). The other constraints are satisfiable from any state because the
//! applied steering is first clamped into `|δ| <= δ_max`. (This replaces a penalised
//! slack: hard bounds need no extra variables and no penalty weight to tune.)
//!
//! # Linearisation
//!
//! About the rollout of the previous solution's inputs shifted by one step (the last input
//! repeated) from the measured state, through the same forward-Euler model the QP uses. On the
//! first step (or after [`Mpc::reset`] or a failed solve) there is no previous solution, and
//! the point is the reference itself: the measured state, then the reference points, with the
//! inputs that would drive along them. (Holding the applied input instead is a poor point over
//! a long horizon: a braking car's rollout reverses, and at `v̄ ≈ 0` the model loses the
//! steering, `∂θ/∂δ = Ts v̄ / (L cos² δ̄)`, and the heading's effect on position.)
//! For the rear-axle reference (`l_r = 0`) the matrices are exactly the paper's; for `l_r > 0`
//! they are the exact Jacobians of the same discretisation (see [`discrete_linearisation`]).
//!
//! # Solver use
//!
//! The QP is assembled once in [`Mpc::new`] with a fixed sparsity pattern (entries that vanish
//! at some linearisation points, e.g. `Ts cos θ` at θ = π/2 or `Ts v / (L cos² δ)` at v = 0,
//! stay in the pattern as explicit zeros) and updated in place with Clarabel's `update_P`,
//! `update_q`, `update_A` and `update_b`. Those updates are refused once presolve has removed
//! rows or zero-dropping has changed the pattern (chordal decomposition only exists with the
//! `sdp` feature, which we do not enable), so both are switched off. Clarabel would equilibrate
//! the data once, at setup, and re-apply that scaling to updates; that is off by default (see
//! [`MpcSettings::equilibrate`]), and the setup data is a representative tracking situation
//! rather than zeros so that it gives a sensible scaling when it is switched on.
//!
//! A step allocates nothing on our side (all buffers are sized in `new`); Clarabel's own
//! timers allocate once per solve (valgrind: one heap allocation per step).

use std::fmt;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use serde::{Deserialize, Serialize};

use crate::qp_pattern::{PatternBuilder, Slot};
use reasonable_base::geom::angle_diff;
use reasonable_base::settings::{SettingError, Validator};
use reasonable_sim::vehicle::{BicycleModel, Input, VehicleState};

/// State indices in the QP (`[x, y, v, θ]`, the paper's `A_d` column order).
const IX: usize = 0;
const IY: usize = 1;
const IV: usize = 2;
const ITH: usize = 3;
const NX: usize = 4;
const NU: usize = 2;
/// Input indices.
const IA: usize = 0;
const ID: usize = 1;

/// How far the speed bounds are relaxed beyond the fastest recovery from an out-of-bounds
/// measured speed, m/s (see the module docs).
pub const SPEED_BOUND_MARGIN_MPS: f64 = 1e-3;

/// Entries of `A_d` that can be non-zero (the rest of the 4x4 is always 0).
const A_PATTERN: [(usize, usize); 9] = [
    (IX, IX),
    (IX, IV),
    (IX, ITH),
    (IY, IY),
    (IY, IV),
    (IY, ITH),
    (IV, IV),
    (ITH, IV),
    (ITH, ITH),
];
/// Entries of `B_d` that can be non-zero (`∂x/∂δ`, `∂y/∂δ` only for `l_r > 0`).
const B_PATTERN: [(usize, usize); 4] = [(IX, ID), (IY, ID), (IV, IA), (ITH, ID)];

/// Cost weights; each multiplies a squared error (units: per m², per rad², per (m/s)², per
/// (m/s²)², per (m/s² per step)², per (rad per step)²).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcWeights {
    /// Position error perpendicular to the reference heading, per m². Default 20.
    pub perpendicular: f64,
    /// Position error along the reference heading, per m². Default 1.
    pub parallel: f64,
    /// Heading error, per rad². Default 0.5.
    pub heading: f64,
    /// Speed error, per (m/s)². Default 0 (speed is tracked through the parallel error).
    pub speed: f64,
    /// Acceleration, per (m/s²)². Default 0.01.
    pub accel: f64,
    /// Steering angle, per rad². Default 0.01.
    pub steer: f64,
    /// Acceleration change between steps, per (m/s²)². Default 0.01.
    pub accel_rate: f64,
    /// Steering change between steps, per rad². Default 1.0.
    pub steer_rate: f64,
    /// Terminal position error (both axes), per m². Default 13.
    pub terminal_position: f64,
    /// Terminal heading error, per rad². Default 6.5.
    pub terminal_heading: f64,
    /// Terminal speed error, per (m/s)². Default 0.
    pub terminal_speed: f64,
}

impl Default for MpcWeights {
    fn default() -> Self {
        Self {
            perpendicular: 20.0,
            parallel: 1.0,
            heading: 0.5,
            speed: 0.0,
            accel: 0.01,
            steer: 0.01,
            accel_rate: 0.01,
            steer_rate: 1.0,
            terminal_position: 13.0,
            terminal_heading: 6.5,
            terminal_speed: 0.0,
        }
    }
}

impl MpcWeights {
    fn validate_into(&self, v: &mut Validator) {
        let all = [
            ("weights.perpendicular", self.perpendicular),
            ("weights.parallel", self.parallel),
            ("weights.heading", self.heading),
            ("weights.speed", self.speed),
            ("weights.accel", self.accel),
            ("weights.steer", self.steer),
            ("weights.accel_rate", self.accel_rate),
            ("weights.steer_rate", self.steer_rate),
            ("weights.terminal_position", self.terminal_position),
            ("weights.terminal_heading", self.terminal_heading),
            ("weights.terminal_speed", self.terminal_speed),
        ];
        for (key, w) in all {
            v.check_range(key, w, 0.0, 1e8);
        }
    }
}

/// MPC settings: horizon, weights, the fallback and the solver's
/// stopping criteria.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcSettings {
    /// Prediction horizon N, steps of the control period. Default 13 (1.3 s at 0.1 s).
    pub horizon_steps: usize,
    pub weights: MpcWeights,
    /// Deceleration of the fallback applied when a solve fails, m/s² (positive; a firm but
    /// comfortable stop, clamped to the vehicle's limits and never past standstill).
    /// Default 3.
    pub fallback_decel_mps2: f64,
    /// Clarabel's iteration limit. Default 100 (a solve takes 10 to 20).
    pub max_iterations: u32,
    /// Clarabel's wall-clock limit per solve, s; `None` (default) for none. A limit makes
    /// the outcome depend on the machine's load, i.e. no longer deterministic.
    pub time_limit_s: Option<f64>,
    /// Clarabel's absolute and relative duality-gap tolerance. Default 1e-8.
    pub tol_gap: f64,
    /// Clarabel's primal/dual feasibility tolerance. Default 1e-8.
    pub tol_feas: f64,
    /// Clarabel's iterative refinement of every KKT solve. Default off: on this small,
    /// well-conditioned QP it leaves the iteration count unchanged and u_0 within 2e-4 of the
    /// refined solution (7e-3 m/s² in a degenerate case at the speed limit; 750 closed-loop
    /// steps compared), while costing a third of the solve time.
    pub iterative_refinement: bool,
    /// Clarabel's (Ruiz) equilibration of the problem data. Default off: the data are O(1) in
    /// SI units, and a scaling computed once at setup (Clarabel re-applies it to every
    /// update) cost iterations here (8.5 on average over 750 closed-loop steps, 7.4 without,
    /// same inputs within 1e-3). Turn it on if the weights span many orders of magnitude.
    pub equilibrate: bool,
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self {
            horizon_steps: 13,
            weights: MpcWeights::default(),
            fallback_decel_mps2: 3.0,
            max_iterations: 100,
            time_limit_s: None,
            tol_gap: 1e-8,
            tol_feas: 1e-8,
            iterative_refinement: false,
            equilibrate: false,
        }
    }
}

impl MpcSettings {
    /// Every problem, keys relative to this struct (`horizon_steps`, `weights.heading`, ...).
    pub fn validate(&self) -> Result<(), Vec<SettingError>> {
        let mut v = Validator::new();
        v.check_count("horizon_steps", self.horizon_steps, 1, 200);
        self.weights.validate_into(&mut v);
        v.check_range("fallback_decel_mps2", self.fallback_decel_mps2, 0.1, 100.0);
        v.check_count("max_iterations", self.max_iterations as usize, 1, 10_000);
        if let Some(limit) = self.time_limit_s {
            v.check_positive("time_limit_s", limit);
        }
        v.check_range("tol_gap", self.tol_gap, 1e-14, 1e-2);
        v.check_range("tol_feas", self.tol_feas, 1e-14, 1e-2);
        v.finish()
    }
}

/// The target for one predicted state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReferencePoint {
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub speed_mps: f64,
}

impl ReferencePoint {
    fn is_finite(&self) -> bool {
        self.x_m.is_finite()
            && self.y_m.is_finite()
            && self.heading_rad.is_finite()
            && self.speed_mps.is_finite()
    }
}

/// How a step went. Only `Solved` and `AlmostSolved` use the QP's input; every other status
/// applies the fallback.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MpcStatus {
    Solved,
    /// Solved to Clarabel's reduced accuracy.
    AlmostSolved,
    MaxIterations,
    MaxTime,
    /// Clarabel found (a certificate of) primal infeasibility; cannot happen with valid
    /// data, kept so that it would be reported rather than hidden.
    Infeasible,
    /// Dual infeasible (unbounded); likewise impossible with non-negative weights.
    Unbounded,
    InsufficientProgress,
    NumericalError,
    /// The reference does not have `horizon_steps` points, or one is NaN/infinite.
    InvalidReference,
    /// The measured state or the applied input is NaN/infinite.
    InvalidState,
    /// Clarabel refused the in-place data update (a bug if it ever happens).
    UpdateRejected,
}

impl MpcStatus {
    pub fn is_success(self) -> bool {
        matches!(self, MpcStatus::Solved | MpcStatus::AlmostSolved)
    }

    fn from_clarabel(status: SolverStatus) -> Self {
        match status {
            SolverStatus::Solved => MpcStatus::Solved,
            SolverStatus::AlmostSolved => MpcStatus::AlmostSolved,
            SolverStatus::MaxIterations => MpcStatus::MaxIterations,
            SolverStatus::MaxTime => MpcStatus::MaxTime,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                MpcStatus::Infeasible
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                MpcStatus::Unbounded
            }
            SolverStatus::InsufficientProgress => MpcStatus::InsufficientProgress,
            SolverStatus::NumericalError
            | SolverStatus::Unsolved
            | SolverStatus::CallbackTerminated => MpcStatus::NumericalError,
        }
    }
}

/// The result of one MPC step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcOutcome {
    pub status: MpcStatus,
    /// The input to apply now: the QP's `u_0` (projected onto the input bounds, which it
    /// meets to solver tolerance anyway) or, if `fallback_used`, the fallback.
    pub input: Input,
    pub fallback_used: bool,
    /// Clarabel's iteration count (0 when no solve was attempted).
    pub iterations: u32,
    /// Clarabel's own `info.solve_time` for this solve, s (0 when no solve was attempted).
    pub solve_time_s: f64,
    /// The QP's objective `J` at its solution, including the constant terms (so it is the
    /// paper's cost without the constant `k = 0` stage term); NaN on failure.
    pub objective: f64,
}

/// One stage's discrete model `x⁺ = A x + B u + d` (state `[x, y, v, θ]`, input `[a, δ]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearModel {
    pub a: [[f64; NX]; NX],
    pub b: [[f64; NU]; NX],
    pub d: [f64; NX],
}

/// Forward-Euler step of the bicycle (the model the QP predicts with), state `[x, y, v, θ]`.
fn euler_step(wheelbase_m: f64, l_r_m: f64, s: &[f64; NX], u: &[f64; NU], dt_s: f64) -> [f64; NX] {
    let beta = (l_r_m / wheelbase_m * u[ID].tan()).atan();
    let course = s[ITH] + beta;
    [
        s[IX] + dt_s * s[IV] * course.cos(),
        s[IY] + dt_s * s[IV] * course.sin(),
        s[IV] + dt_s * u[IA],
        s[ITH] + dt_s * s[IV] * beta.cos() * u[ID].tan() / wheelbase_m,
    ]
}

/// Linearises the forward-Euler bicycle about `(s, u)`: `A = ∂f/∂x`, `B = ∂f/∂u`,
/// `d = f(s, u) − A s − B u`. For `l_r = 0` this is exactly the paper's `A_d`, `B_d`, `d_d`
/// (`β = 0`, so `∂x/∂δ = ∂y/∂δ = 0`); for `l_r > 0` the slip angle's derivative
/// `β' = (l_r / L) sec²δ / (1 + (l_r tan δ / L)²)` enters.
pub fn discrete_linearisation(
    wheelbase_m: f64,
    l_r_m: f64,
    s: &[f64; NX],
    u: &[f64; NU],
    dt_s: f64,
) -> LinearModel {
    let (v, th, delta) = (s[IV], s[ITH], u[ID]);
    let ratio = l_r_m / wheelbase_m;
    let tan_d = delta.tan();
    let sec2_d = 1.0 + tan_d * tan_d;
    let beta = (ratio * tan_d).atan();
    let dbeta = ratio * sec2_d / (1.0 + (ratio * tan_d).powi(2));
    let (sin_c, cos_c) = (th + beta).sin_cos();
    let (sin_b, cos_b) = beta.sin_cos();

    let mut a = [[0.0; NX]; NX];
    a[IX][IX] = 1.0;
    a[IY][IY] = 1.0;
    a[IV][IV] = 1.0;
    a[ITH][ITH] = 1.0;
    a[IX][IV] = dt_s * cos_c;
    a[IX][ITH] = -dt_s * v * sin_c;
    a[IY][IV] = dt_s * sin_c;
    a[IY][ITH] = dt_s * v * cos_c;
    a[ITH][IV] = dt_s * cos_b * tan_d / wheelbase_m;

    let mut b = [[0.0; NU]; NX];
    b[IX][ID] = -dt_s * v * sin_c * dbeta;
    b[IY][ID] = dt_s * v * cos_c * dbeta;
    b[IV][IA] = dt_s;
    b[ITH][ID] = dt_s * v * (cos_b * sec2_d - sin_b * dbeta * tan_d) / wheelbase_m;

    let f = euler_step(wheelbase_m, l_r_m, s, u, dt_s);
    let mut d = [0.0; NX];
    for i in 0..NX {
        let ax: f64 = (0..NX).map(|j| a[i][j] * s[j]).sum();
        let bu: f64 = (0..NU).map(|j| b[i][j] * u[j]).sum();
        d[i] = f[i] - ax - bu;
    }
    LinearModel { a, b, d }
}

/// Column and row layout of the QP, and where every per-step value lives.
#[derive(Debug, Clone)]
struct Layout {
    n: usize,
    /// Per stage k = 1 .. N-1: slots of `−A_k` (pattern order) in the constraint matrix.
    a_slots: Vec<[Slot; 9]>,
    /// Per stage k = 0 .. N-1: slots of `−B_k` (pattern order).
    b_slots: Vec<[Slot; 4]>,
    /// Per predicted state k = 1 ..= N: P's slots of (x,x), (x,y), (y,y).
    pos_slots: Vec<[Slot; 3]>,
    /// First rows of the steering-step and speed inequality blocks.
    row_rate: usize,
    row_speed: usize,
}

impl Layout {
    fn x_col(&self, k: usize, i: usize) -> usize {
        debug_assert!((1..=self.n).contains(&k));
        (k - 1) * NX + i
    }
    fn u_col(&self, k: usize, j: usize) -> usize {
        NX * self.n + NU * k + j
    }
    fn n_vars(&self) -> usize {
        (NX + NU) * self.n
    }
    fn n_eq(&self) -> usize {
        NX * self.n
    }
    fn n_ineq(&self) -> usize {
        // inputs 4, steering step 2, speed 2 per stage
        8 * self.n
    }
}

/// Limits in SI units and the fixed problem constants.
#[derive(Debug, Clone, Copy)]
struct Constants {
    dt_s: f64,
    wheelbase_m: f64,
    l_r_m: f64,
    accel_min: f64,
    accel_max: f64,
    steer_max: f64,
    steer_step: f64,
    speed_min: f64,
    speed_max: f64,
    fallback_decel: f64,
}

/// The per-step data handed to Clarabel, and the linearisation trajectory.
#[derive(Debug, Clone)]
struct Buffers {
    p_nz: Vec<f64>,
    q: Vec<f64>,
    a_nz: Vec<f64>,
    b: Vec<f64>,
    /// Linearisation states x̄_0 ..= x̄_N (`[x, y, v, θ]`).
    lin_x: Vec<[f64; NX]>,
    /// Linearisation inputs ū_0 .. ū_{N-1}.
    lin_u: Vec<[f64; NU]>,
    /// Constant part of the objective (terms without decision variables).
    const_cost: f64,
}

/// The MPC tracker. Build once with [`Mpc::new`]; call [`Mpc::step`] every control period.
pub struct Mpc {
    layout: Layout,
    c: Constants,
    w: MpcWeights,
    model: BicycleModel,
    buf: Buffers,
    solver: DefaultSolver<f64>,
    /// Whether `pred_*` hold the last successful solution (used to linearise the next step).
    warm: bool,
    has_prediction: bool,
    pred_states: Vec<VehicleState>,
    pred_inputs: Vec<Input>,
}

impl fmt::Debug for Mpc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Mpc")
            .field("horizon_steps", &self.layout.n)
            .field("dt_s", &self.c.dt_s)
            .field("warm", &self.warm)
            .finish_non_exhaustive()
    }
}

impl Mpc {
    /// Validates `settings` and `dt_s` (all errors at once; `dt_s` under key `dt_s`), builds
    /// the QP and sets up Clarabel. `model`'s limits become the QP's bounds.
    pub fn new(
        settings: &MpcSettings,
        model: &BicycleModel,
        dt_s: f64,
    ) -> Result<Self, Vec<SettingError>> {
        let mut v = Validator::new();
        if let Err(errors) = settings.validate() {
            v.errors.extend(errors);
        }
        v.check_range("dt_s", dt_s, 1e-4, 10.0);
        v.finish()?;

        let lim = model.limits();
        let c = Constants {
            dt_s,
            wheelbase_m: model.geometry().wheelbase_m,
            l_r_m: model.geometry().reference_ahead_of_rear_axle_m,
            accel_min: lim.accel_min_mps2,
            accel_max: lim.accel_max_mps2,
            steer_max: lim.steer_max_rad(),
            steer_step: lim.steer_step_max_rad(dt_s),
            speed_min: lim.speed_min_mps(),
            speed_max: lim.speed_max_mps(),
            fallback_decel: settings.fallback_decel_mps2,
        };
        let n = settings.horizon_steps;
        let (layout, p_mat, a_mat) = build_pattern(n, &settings.weights);
        let mut buf = Buffers {
            p_nz: p_mat.nzval.clone(),
            q: vec![0.0; layout.n_vars()],
            a_nz: a_mat.nzval.clone(),
            b: vec![0.0; layout.n_eq() + layout.n_ineq()],
            lin_x: vec![[0.0; NX]; n + 1],
            lin_u: vec![[0.0; NU]; n],
            const_cost: 0.0,
        };
        fill_constant_b(&layout, &c, &mut buf.b);

        // Representative setup data (mid-range speed, diagonal heading, some steering) so that
        // Clarabel's one-off equilibration (if enabled) sees every entry at a typical magnitude.
        let v0 = 0.5 * c.speed_max;
        let th0 = std::f64::consts::FRAC_PI_4;
        let start = VehicleState {
            x_m: 0.0,
            y_m: 0.0,
            heading_rad: th0,
            speed_mps: v0,
        };
        let held = Input {
            accel_mps2: 0.0,
            steer_rad: 0.25 * c.steer_max,
        };
        let reference: Vec<ReferencePoint> = (1..=n)
            .map(|k| {
                let s_m = v0 * dt_s * k as f64;
                ReferencePoint {
                    x_m: s_m * th0.cos(),
                    y_m: s_m * th0.sin(),
                    heading_rad: th0,
                    speed_mps: v0,
                }
            })
            .collect();
        let w = settings.weights.clone();
        linearisation_trajectory(&c, &start, held, None, &mut buf);
        fill_step_data(&layout, &c, &w, held, &reference, &mut buf);

        let mut p_setup = p_mat;
        p_setup.nzval.copy_from_slice(&buf.p_nz);
        let mut a_setup = a_mat;
        a_setup.nzval.copy_from_slice(&buf.a_nz);
        let cones: [SupportedConeT<f64>; 2] =
            [ZeroConeT(layout.n_eq()), NonnegativeConeT(layout.n_ineq())];
        let clarabel_settings = DefaultSettings::<f64> {
            verbose: false,
            max_iter: settings.max_iterations,
            time_limit: settings.time_limit_s.unwrap_or(f64::INFINITY),
            tol_gap_abs: settings.tol_gap,
            tol_gap_rel: settings.tol_gap,
            tol_feas: settings.tol_feas,
            iterative_refinement_enable: settings.iterative_refinement,
            equilibrate_enable: settings.equilibrate,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            ..DefaultSettings::default()
        };
        // Clarabel's other settings (infeasibility tolerances, regularisation) keep their
        // defaults.
        let solver = DefaultSolver::new(
            &p_setup,
            &buf.q,
            &a_setup,
            &buf.b,
            &cones,
            clarabel_settings,
        )
        .map_err(|e| {
            vec![SettingError::new(
                "solver",
                format!("Clarabel setup failed: {e}"),
            )]
        })?;
        if !solver.is_data_update_allowed() {
            return Err(vec![SettingError::new(
                "solver",
                "Clarabel would not accept in-place data updates",
            )]);
        }

        Ok(Self {
            layout,
            c,
            w,
            model: model.clone(),
            buf,
            solver,
            warm: false,
            has_prediction: false,
            pred_states: vec![start; n + 1],
            pred_inputs: vec![held; n],
        })
    }

    pub fn horizon_steps(&self) -> usize {
        self.layout.n
    }

    pub fn dt_s(&self) -> f64 {
        self.c.dt_s
    }

    /// One control step: linearise, update the QP, solve, and return the input to apply.
    ///
    /// `applied` is the input applied during the previous step (for the input-rate cost and
    /// the steering-rate bound); `reference[k - 1]` is the target for predicted state k,
    /// k = 1 ..= N, so `reference.len()` must equal [`horizon_steps`](Self::horizon_steps).
    /// A wrong length or a non-finite reference gives [`MpcStatus::InvalidReference`], a
    /// non-finite state or applied input [`MpcStatus::InvalidState`]; both, like every failed
    /// solve, return the fallback: brake at `fallback_decel_mps2` towards standstill (never
    /// past it) and hold the steering.
    pub fn step(
        &mut self,
        state: &VehicleState,
        applied: Input,
        reference: &[ReferencePoint],
    ) -> MpcOutcome {
        if !state.is_finite() || !applied.accel_mps2.is_finite() || !applied.steer_rad.is_finite() {
            return self.fail(state, applied, MpcStatus::InvalidState, 0, 0.0);
        }
        if reference.len() != self.layout.n || !reference.iter().all(ReferencePoint::is_finite) {
            return self.fail(state, applied, MpcStatus::InvalidReference, 0, 0.0);
        }
        let c = self.c;
        // The applied steering is clamped into the angle limit so that the steering-rate
        // window of u_0 always intersects it (otherwise the QP could be infeasible).
        let previous = Input {
            accel_mps2: applied.accel_mps2.clamp(c.accel_min, c.accel_max),
            steer_rad: applied.steer_rad.clamp(-c.steer_max, c.steer_max),
        };
        let warm_inputs = if self.warm {
            Some(&self.pred_inputs[..])
        } else {
            None
        };
        match warm_inputs {
            Some(inputs) => {
                linearisation_trajectory(&c, state, previous, Some(inputs), &mut self.buf);
            }
            None => reference_linearisation(&c, state, previous, reference, &mut self.buf),
        }
        fill_step_data(
            &self.layout,
            &c,
            &self.w,
            previous,
            reference,
            &mut self.buf,
        );

        let updated = self
            .solver
            .update_P(&self.buf.p_nz)
            .and_then(|()| self.solver.update_q(&self.buf.q))
            .and_then(|()| self.solver.update_A(&self.buf.a_nz))
            .and_then(|()| self.solver.update_b(&self.buf.b));
        if updated.is_err() {
            return self.fail(state, applied, MpcStatus::UpdateRejected, 0, 0.0);
        }
        // Clarabel 0.11 reports as `info.solve_time` the sum of its root timers, of which only
        // "solve" restarts with each solve: "setup" (the construction) and "post-process"
        // (accumulating over every solve so far) inflate it without bound on a reused solver,
        // and the time limit compares against that sum (oxfordcontrol/Clarabel.rs#233).
        // Zeroing both makes `solve_time` this solve's time and the limit a per-solve limit.
        if let Some(timers) = self.solver.timers.as_mut() {
            timers.reset_timer("setup");
            timers.reset_timer("post-process");
        }
        self.solver.solve();
        let status = MpcStatus::from_clarabel(self.solver.solution.status);
        let iterations = self.solver.info.iterations;
        let solve_time_s = self.solver.info.solve_time;
        if !status.is_success() {
            return self.fail(state, applied, status, iterations, solve_time_s);
        }

        let layout = &self.layout;
        let z = &self.solver.solution.x;
        self.pred_states[0] = *state;
        for k in 1..=layout.n {
            self.pred_states[k] = VehicleState {
                x_m: z[layout.x_col(k, IX)],
                y_m: z[layout.x_col(k, IY)],
                heading_rad: z[layout.x_col(k, ITH)],
                speed_mps: z[layout.x_col(k, IV)],
            };
        }
        for k in 0..layout.n {
            self.pred_inputs[k] = Input {
                accel_mps2: z[layout.u_col(k, IA)],
                steer_rad: z[layout.u_col(k, ID)],
            };
        }
        self.warm = true;
        self.has_prediction = true;

        // An interior-point solution meets the bounds to its tolerance (~1e-8); project u_0
        // onto them so that what leaves the controller is exactly admissible.
        let u0 = self.pred_inputs[0];
        let steer_lo = (previous.steer_rad - c.steer_step).max(-c.steer_max);
        let steer_hi = (previous.steer_rad + c.steer_step).min(c.steer_max);
        let input = Input {
            accel_mps2: u0.accel_mps2.clamp(c.accel_min, c.accel_max),
            steer_rad: u0.steer_rad.clamp(steer_lo, steer_hi),
        };
        MpcOutcome {
            status,
            input,
            fallback_used: false,
            iterations,
            solve_time_s,
            objective: self.solver.solution.obj_val + self.buf.const_cost,
        }
    }

    /// The fallback: brake towards standstill at `fallback_decel` (not past it within the
    /// step), hold the steering (clamped into its limit). The prediction becomes the vehicle
    /// model's rollout of that input, and the next step starts cold.
    fn fail(
        &mut self,
        state: &VehicleState,
        applied: Input,
        status: MpcStatus,
        iterations: u32,
        solve_time_s: f64,
    ) -> MpcOutcome {
        let c = self.c;
        let v = state.speed_mps;
        let brake = if !v.is_finite() {
            -c.fallback_decel
        } else if v > 0.0 {
            -c.fallback_decel.min(v / c.dt_s)
        } else {
            c.fallback_decel.min(-v / c.dt_s)
        };
        let steer = if applied.steer_rad.is_finite() {
            applied.steer_rad.clamp(-c.steer_max, c.steer_max)
        } else {
            0.0
        };
        let input = Input {
            accel_mps2: brake.clamp(c.accel_min, c.accel_max),
            steer_rad: steer,
        };
        self.warm = false;
        if state.is_finite() {
            self.pred_states[0] = *state;
            for k in 1..=self.layout.n {
                self.pred_states[k] = self.model.step(&self.pred_states[k - 1], input, c.dt_s);
            }
            self.pred_inputs.iter_mut().for_each(|u| *u = input);
            self.has_prediction = true;
        } else {
            self.has_prediction = false;
        }
        MpcOutcome {
            status,
            input,
            fallback_used: true,
            iterations,
            solve_time_s,
            objective: f64::NAN,
        }
    }

    /// The last prediction, `N + 1` states starting with the measured one (so index k is the
    /// state `reference[k - 1]` targets), from the QP's linear model; headings continue from
    /// the measured one without wrapping. After a fallback, the vehicle model's rollout of
    /// the fallback input. Empty before the first step and after [`reset`](Self::reset).
    pub fn predicted_states(&self) -> &[VehicleState] {
        if self.has_prediction {
            &self.pred_states
        } else {
            &[]
        }
    }

    /// The last predicted inputs `u_0 .. u_{N-1}` (unprojected QP values); empty like
    /// [`predicted_states`](Self::predicted_states).
    pub fn predicted_inputs(&self) -> &[Input] {
        if self.has_prediction {
            &self.pred_inputs
        } else {
            &[]
        }
    }

    /// Continues from `other`'s last solution, as `other` would at its next step: a rollout
    /// from a copy of the state then tracks as the run does. A tracker of another horizon
    /// starts cold instead.
    pub fn continue_from(&mut self, other: &Mpc) {
        if self.layout.n != other.layout.n {
            self.reset();
            return;
        }
        self.warm = other.warm;
        self.has_prediction = other.has_prediction;
        self.pred_states.clone_from(&other.pred_states);
        self.pred_inputs.clone_from(&other.pred_inputs);
    }

    /// Forgets the previous solution (after a new path: it tracked the old one): the next step
    /// linearises about the reference.
    pub fn reset(&mut self) {
        self.warm = false;
        self.has_prediction = false;
    }
}

/// Builds the layout and the two matrix patterns, with every constant entry already set.
fn build_pattern(n: usize, w: &MpcWeights) -> (Layout, CscMatrix<f64>, CscMatrix<f64>) {
    let mut layout = Layout {
        n,
        a_slots: Vec::with_capacity(n.saturating_sub(1)),
        b_slots: Vec::with_capacity(n),
        pos_slots: Vec::with_capacity(n),
        row_rate: 0,
        row_speed: 0,
    };
    let nv = layout.n_vars();

    // Objective (upper triangle; Clarabel minimises ½ zᵀPz + qᵀz, so P holds 2 × weight).
    let mut p = PatternBuilder::new(nv, nv);
    let mut pos_ids = Vec::with_capacity(n);
    for k in 1..=n {
        let (xc, yc) = (layout.x_col(k, IX), layout.x_col(k, IY));
        pos_ids.push([p.add(xc, xc, 0.0), p.add(xc, yc, 0.0), p.add(yc, yc, 0.0)]);
        let (w_th, w_v) = if k < n {
            (w.heading, w.speed)
        } else {
            (w.terminal_heading, w.terminal_speed)
        };
        p.add(layout.x_col(k, ITH), layout.x_col(k, ITH), 2.0 * w_th);
        p.add(layout.x_col(k, IV), layout.x_col(k, IV), 2.0 * w_v);
    }
    for k in 0..n {
        for (j, (w_u, w_du)) in [(w.accel, w.accel_rate), (w.steer, w.steer_rate)]
            .into_iter()
            .enumerate()
        {
            let col = layout.u_col(k, j);
            // (u_k − u_{k−1})² puts w_du on u_k's diagonal, and on u_{k−1}'s for k >= 1.
            let rate_diag = if k + 1 < n { 2.0 * w_du } else { w_du };
            p.add(col, col, 2.0 * w_u + 2.0 * rate_diag);
            if k >= 1 {
                p.add(layout.u_col(k - 1, j), col, -2.0 * w_du);
            }
        }
    }
    let (p_mat, p_slots) = p.build();
    layout.pos_slots = pos_ids
        .iter()
        .map(|ids| [p_slots[ids[0]], p_slots[ids[1]], p_slots[ids[2]]])
        .collect();

    // Constraints: rows 0 .. 4N dynamics (= 0), then inputs, steering step, speed (>= 0).
    let m = layout.n_eq() + layout.n_ineq();
    let mut a = PatternBuilder::new(m, nv);
    let mut a_ids = Vec::with_capacity(n);
    let mut b_ids = Vec::with_capacity(n);
    for k in 0..n {
        let row = |i: usize| NX * k + i;
        for i in 0..NX {
            a.add(row(i), layout.x_col(k + 1, i), 1.0);
        }
        if k >= 1 {
            let ids: Vec<usize> = A_PATTERN
                .iter()
                .map(|&(i, j)| a.add(row(i), layout.x_col(k, j), 0.0))
                .collect();
            a_ids.push(ids);
        }
        let ids: Vec<usize> = B_PATTERN
            .iter()
            .map(|&(i, j)| a.add(row(i), layout.u_col(k, j), 0.0))
            .collect();
        b_ids.push(ids);
    }
    let row_inputs = layout.n_eq();
    for k in 0..n {
        let r = row_inputs + 4 * k;
        a.add(r, layout.u_col(k, IA), 1.0);
        a.add(r + 1, layout.u_col(k, IA), -1.0);
        a.add(r + 2, layout.u_col(k, ID), 1.0);
        a.add(r + 3, layout.u_col(k, ID), -1.0);
    }
    layout.row_rate = row_inputs + 4 * n;
    for k in 0..n {
        let r = layout.row_rate + 2 * k;
        a.add(r, layout.u_col(k, ID), 1.0);
        a.add(r + 1, layout.u_col(k, ID), -1.0);
        if k >= 1 {
            a.add(r, layout.u_col(k - 1, ID), -1.0);
            a.add(r + 1, layout.u_col(k - 1, ID), 1.0);
        }
    }
    layout.row_speed = layout.row_rate + 2 * n;
    for k in 1..=n {
        let r = layout.row_speed + 2 * (k - 1);
        a.add(r, layout.x_col(k, IV), 1.0);
        a.add(r + 1, layout.x_col(k, IV), -1.0);
    }
    let (a_mat, a_slots) = a.build();
    layout.a_slots = a_ids
        .iter()
        .map(|ids| std::array::from_fn(|e| a_slots[ids[e]]))
        .collect();
    layout.b_slots = b_ids
        .iter()
        .map(|ids| std::array::from_fn(|e| a_slots[ids[e]]))
        .collect();
    (layout, p_mat, a_mat)
}

/// The right-hand sides that never change: the input bounds and the steering step of
/// u_1 .. u_{N-1}.
fn fill_constant_b(layout: &Layout, c: &Constants, b: &mut [f64]) {
    let row_inputs = layout.n_eq();
    for k in 0..layout.n {
        let r = row_inputs + 4 * k;
        b[r] = c.accel_max;
        b[r + 1] = -c.accel_min;
        b[r + 2] = c.steer_max;
        b[r + 3] = c.steer_max;
    }
    for k in 1..layout.n {
        let r = layout.row_rate + 2 * k;
        b[r] = c.steer_step;
        b[r + 1] = c.steer_step;
    }
}

/// Fills `buf.lin_u` (the previous solution's inputs shifted by one step, last repeated, or
/// `held` throughout) and `buf.lin_x` (their Euler rollout from `state`).
fn linearisation_trajectory(
    c: &Constants,
    state: &VehicleState,
    held: Input,
    previous_solution: Option<&[Input]>,
    buf: &mut Buffers,
) {
    let n = buf.lin_u.len();
    for k in 0..n {
        let u = match previous_solution {
            Some(prev) => prev[(k + 1).min(n - 1)],
            None => held,
        };
        // Linearise within the bounds the QP enforces.
        buf.lin_u[k] = [
            u.accel_mps2.clamp(c.accel_min, c.accel_max),
            u.steer_rad.clamp(-c.steer_max, c.steer_max),
        ];
    }
    buf.lin_x[0] = [state.x_m, state.y_m, state.speed_mps, state.heading_rad];
    for k in 0..n {
        buf.lin_x[k + 1] = euler_step(c.wheelbase_m, c.l_r_m, &buf.lin_x[k], &buf.lin_u[k], c.dt_s);
    }
}

/// The cold-start linearisation point: `buf.lin_x` is the measured state, then the reference
/// points (headings unwrapped along the horizon, so the point never turns a full circle);
/// `buf.lin_u` holds the applied steering for u_0 (it can only move `δ̇_max Ts` from it), and
/// for later stages the reference's speed change and the steering of its curvature
/// (`atan(L κ)`, exact for the rear-axle reference; straight where the points coincide).
fn reference_linearisation(
    c: &Constants,
    state: &VehicleState,
    held: Input,
    reference: &[ReferencePoint],
    buf: &mut Buffers,
) {
    buf.lin_x[0] = [state.x_m, state.y_m, state.speed_mps, state.heading_rad];
    for (k, r) in reference.iter().enumerate() {
        let th_prev_rad = buf.lin_x[k][ITH];
        buf.lin_x[k + 1] = [
            r.x_m,
            r.y_m,
            r.speed_mps,
            th_prev_rad + angle_diff(r.heading_rad, th_prev_rad),
        ];
    }
    for k in 0..buf.lin_u.len() {
        let (from, to) = (buf.lin_x[k], buf.lin_x[k + 1]);
        let accel_mps2 = (to[IV] - from[IV]) / c.dt_s;
        let steer_rad = if k == 0 {
            held.steer_rad
        } else {
            let step_m = (to[IX] - from[IX]).hypot(to[IY] - from[IY]);
            if step_m > 1e-9 {
                (c.wheelbase_m * (to[ITH] - from[ITH]) / step_m).atan()
            } else {
                0.0
            }
        };
        buf.lin_u[k] = [
            accel_mps2.clamp(c.accel_min, c.accel_max),
            steer_rad.clamp(-c.steer_max, c.steer_max),
        ];
    }
}

/// Writes every per-step value: the linearised dynamics into A and b, the
/// reference-dependent cost into P and q, and the constant objective term.
fn fill_step_data(
    layout: &Layout,
    c: &Constants,
    w: &MpcWeights,
    previous: Input,
    reference: &[ReferencePoint],
    buf: &mut Buffers,
) {
    let n = layout.n;
    // Dynamics: x_{k+1} − A_k x_k − B_k u_k = d_k  (k = 0: x_1 − B_0 u_0 = A_0 x_0 + d_0).
    for k in 0..n {
        let lin =
            discrete_linearisation(c.wheelbase_m, c.l_r_m, &buf.lin_x[k], &buf.lin_u[k], c.dt_s);
        for (e, &(i, j)) in B_PATTERN.iter().enumerate() {
            buf.a_nz[layout.b_slots[k][e]] = -lin.b[i][j];
        }
        let row = NX * k;
        if k >= 1 {
            for (e, &(i, j)) in A_PATTERN.iter().enumerate() {
                buf.a_nz[layout.a_slots[k - 1][e]] = -lin.a[i][j];
            }
            buf.b[row..row + NX].copy_from_slice(&lin.d);
        } else {
            let x0 = &buf.lin_x[0];
            for i in 0..NX {
                let ax: f64 = (0..NX).map(|j| lin.a[i][j] * x0[j]).sum();
                buf.b[row + i] = ax + lin.d[i];
            }
        }
    }
    // Steering step of u_0 relative to the applied steering.
    buf.b[layout.row_rate] = c.steer_step + previous.steer_rad;
    buf.b[layout.row_rate + 1] = c.steer_step - previous.steer_rad;
    // Speed bounds, relaxed along the fastest recovery if v_0 is outside them.
    let v0 = buf.lin_x[0][IV];
    for k in 1..=n {
        let reach_s = k as f64 * c.dt_s;
        let lo = c
            .speed_min
            .min(v0 + reach_s * c.accel_max - SPEED_BOUND_MARGIN_MPS);
        let hi = c
            .speed_max
            .max(v0 + reach_s * c.accel_min + SPEED_BOUND_MARGIN_MPS);
        let r = layout.row_speed + 2 * (k - 1);
        buf.b[r] = hi;
        buf.b[r + 1] = -lo;
    }

    // Objective.
    buf.q.iter_mut().for_each(|q| *q = 0.0);
    let mut constant = 0.0;
    for k in 1..=n {
        let r = &reference[k - 1];
        // Unwrap the reference heading to within π of the linearisation heading.
        let th_lin = buf.lin_x[k][ITH];
        let th_ref = th_lin + angle_diff(r.heading_rad, th_lin);
        // Position weight matrix M (2x2) in world axes: rotate diag(w∥, w⊥) by the
        // reference heading; the terminal weight is isotropic.
        let (mxx, mxy, myy, w_th, w_v) = if k < n {
            let (s, co) = r.heading_rad.sin_cos();
            (
                w.parallel * co * co + w.perpendicular * s * s,
                (w.parallel - w.perpendicular) * co * s,
                w.parallel * s * s + w.perpendicular * co * co,
                w.heading,
                w.speed,
            )
        } else {
            (
                w.terminal_position,
                0.0,
                w.terminal_position,
                w.terminal_heading,
                w.terminal_speed,
            )
        };
        let slots = layout.pos_slots[k - 1];
        buf.p_nz[slots[0]] = 2.0 * mxx;
        buf.p_nz[slots[1]] = 2.0 * mxy;
        buf.p_nz[slots[2]] = 2.0 * myy;
        buf.q[layout.x_col(k, IX)] = -2.0 * (mxx * r.x_m + mxy * r.y_m);
        buf.q[layout.x_col(k, IY)] = -2.0 * (mxy * r.x_m + myy * r.y_m);
        buf.q[layout.x_col(k, ITH)] = -2.0 * w_th * th_ref;
        buf.q[layout.x_col(k, IV)] = -2.0 * w_v * r.speed_mps;
        constant += mxx * r.x_m * r.x_m
            + 2.0 * mxy * r.x_m * r.y_m
            + myy * r.y_m * r.y_m
            + w_th * th_ref * th_ref
            + w_v * r.speed_mps * r.speed_mps;
    }
    // (u_0 − u_{−1})²: linear term and constant from the applied input.
    buf.q[layout.u_col(0, IA)] = -2.0 * w.accel_rate * previous.accel_mps2;
    buf.q[layout.u_col(0, ID)] = -2.0 * w.steer_rate * previous.steer_rad;
    constant +=
        w.accel_rate * previous.accel_mps2.powi(2) + w.steer_rate * previous.steer_rad.powi(2);
    buf.const_cost = constant;
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use reasonable_base::body::VehicleGeometry;
    use reasonable_sim::vehicle::VehicleLimits;

    fn model() -> BicycleModel {
        BicycleModel::new(VehicleGeometry::default(), VehicleLimits::default()).unwrap()
    }

    /// The paper's printed matrices, for comparison.
    fn paper_matrices(s: &[f64; 4], u: &[f64; 2], ts: f64, l: f64) -> LinearModel {
        let (v, th, d) = (s[IV], s[ITH], u[ID]);
        let (st, ct) = th.sin_cos();
        let cos2 = d.cos().powi(2);
        LinearModel {
            a: [
                [1.0, 0.0, ts * ct, -ts * v * st],
                [0.0, 1.0, ts * st, ts * v * ct],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, ts * d.tan() / l, 1.0],
            ],
            b: [
                [0.0, 0.0],
                [0.0, 0.0],
                [ts, 0.0],
                [0.0, ts * v / (l * cos2)],
            ],
            d: [
                ts * v * st * th,
                -ts * v * ct * th,
                0.0,
                -ts * v * d / (l * cos2),
            ],
        }
    }

    #[test]
    fn rear_axle_linearisation_is_the_papers() {
        for (s, u) in [
            ([2.0, -22.0, 1.389, std::f64::consts::FRAC_PI_2], [0.5, 0.0]),
            ([-3.0, 7.0, 6.0, -2.5], [-4.0, 0.6]),
            ([0.0, 0.0, 0.0, 0.3], [2.0, -0.2]),
        ] {
            let ours = discrete_linearisation(2.86, 0.0, &s, &u, 0.1);
            let paper = paper_matrices(&s, &u, 0.1, 2.86);
            for i in 0..4 {
                for j in 0..4 {
                    assert!((ours.a[i][j] - paper.a[i][j]).abs() < 1e-14, "A[{i}][{j}]");
                }
                for j in 0..2 {
                    assert!((ours.b[i][j] - paper.b[i][j]).abs() < 1e-14, "B[{i}][{j}]");
                }
                assert!((ours.d[i] - paper.d[i]).abs() < 1e-12, "d[{i}]");
            }
        }
    }

    /// With l_r > 0, A and B are the Jacobians of the Euler model: compare with central
    /// differences (step 1e-6, agreement to 1e-7), and the model is exact at the point.
    #[test]
    fn general_linearisation_matches_finite_differences() {
        let (l, lr, ts) = (2.86, 1.2, 0.1);
        let s = [1.0, 2.0, 4.0, 0.7];
        let u = [0.3, 0.25];
        let lin = discrete_linearisation(l, lr, &s, &u, ts);
        let f = euler_step(l, lr, &s, &u, ts);
        let h = 1e-6;
        for j in 0..4 {
            let (mut sp, mut sm) = (s, s);
            sp[j] += h;
            sm[j] -= h;
            let (fp, fm) = (
                euler_step(l, lr, &sp, &u, ts),
                euler_step(l, lr, &sm, &u, ts),
            );
            for i in 0..4 {
                assert!(
                    ((fp[i] - fm[i]) / (2.0 * h) - lin.a[i][j]).abs() < 1e-7,
                    "A[{i}][{j}]"
                );
            }
        }
        for j in 0..2 {
            let (mut up, mut um) = (u, u);
            up[j] += h;
            um[j] -= h;
            let (fp, fm) = (
                euler_step(l, lr, &s, &up, ts),
                euler_step(l, lr, &s, &um, ts),
            );
            for i in 0..4 {
                assert!(
                    ((fp[i] - fm[i]) / (2.0 * h) - lin.b[i][j]).abs() < 1e-7,
                    "B[{i}][{j}]"
                );
            }
        }
        for (i, f_i) in f.iter().enumerate() {
            let at_point: f64 = (0..4).map(|j| lin.a[i][j] * s[j]).sum::<f64>()
                + (0..2).map(|j| lin.b[i][j] * u[j]).sum::<f64>()
                + lin.d[i];
            assert!((at_point - f_i).abs() < 1e-12);
        }
        // Every non-zero lies inside the fixed pattern.
        for i in 0..4 {
            for j in 0..4 {
                if !A_PATTERN.contains(&(i, j)) {
                    assert_eq!(lin.a[i][j], 0.0);
                }
            }
            for j in 0..2 {
                if !B_PATTERN.contains(&(i, j)) {
                    assert_eq!(lin.b[i][j], 0.0);
                }
            }
        }
    }

    #[test]
    fn settings_validate_every_field_and_deserialize_partially() {
        assert!(MpcSettings::default().validate().is_ok());
        let bad = MpcSettings {
            horizon_steps: 0,
            weights: MpcWeights {
                heading: -1.0,
                terminal_speed: f64::NAN,
                ..MpcWeights::default()
            },
            fallback_decel_mps2: 0.0,
            time_limit_s: Some(0.0),
            ..MpcSettings::default()
        };
        let errors = Mpc::new(&bad, &model(), -0.1).unwrap_err();
        let keys: Vec<&str> = errors.iter().map(|e| e.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "horizon_steps",
                "weights.heading",
                "weights.terminal_speed",
                "fallback_decel_mps2",
                "time_limit_s",
                "dt_s"
            ]
        );
        let s: MpcSettings =
            toml::from_str("horizon_steps = 10\n[weights]\nheading = 2.0\n").unwrap();
        assert_eq!(
            (s.horizon_steps, s.weights.heading, s.weights.perpendicular),
            (10, 2.0, 20.0)
        );
        assert!(toml::from_str::<MpcSettings>("horizon = 10\n").is_err());
    }

    #[test]
    fn the_problem_has_the_stated_shape_and_accepts_updates() {
        let mpc = Mpc::new(&MpcSettings::default(), &model(), 0.1).unwrap();
        let n = 13;
        assert_eq!(mpc.layout.n_vars(), 6 * n);
        assert_eq!(mpc.buf.b.len(), 12 * n);
        assert!(mpc.solver.is_data_update_allowed());
        // The pattern keeps entries that vanish at θ = π/2, δ = 0, v = 0.
        assert_eq!(mpc.buf.a_nz.len(), mpc.solver.data.A.nzval.len());
        assert_eq!(mpc.buf.p_nz.len(), mpc.solver.data.P.nzval.len());
        assert!(mpc.predicted_states().is_empty());
    }

    /// The reported objective is the cost J evaluated independently at the predicted
    /// trajectory.
    #[test]
    fn objective_is_the_papers_cost_at_the_solution() {
        let mut mpc = Mpc::new(&MpcSettings::default(), &model(), 0.1).unwrap();
        let w = MpcWeights::default();
        let state = VehicleState {
            x_m: 2.3,
            y_m: -22.0,
            heading_rad: 1.5,
            speed_mps: 1.0,
        };
        let applied = Input {
            accel_mps2: 0.2,
            steer_rad: 0.01,
        };
        let reference: Vec<ReferencePoint> = (1..=13)
            .map(|k| ReferencePoint {
                x_m: 2.0,
                y_m: -22.0 + 1.4 * 0.1 * k as f64,
                heading_rad: std::f64::consts::FRAC_PI_2,
                speed_mps: 1.4,
            })
            .collect();
        let out = mpc.step(&state, applied, &reference);
        assert_eq!(out.status, MpcStatus::Solved);
        let xs = mpc.predicted_states();
        let us = mpc.predicted_inputs();
        let mut j = 0.0;
        for k in 1..=13 {
            let r = &reference[k - 1];
            let (ex, ey) = (xs[k].x_m - r.x_m, xs[k].y_m - r.y_m);
            let (s, c) = r.heading_rad.sin_cos();
            let eth = xs[k].heading_rad - r.heading_rad;
            let ev = xs[k].speed_mps - r.speed_mps;
            if k < 13 {
                let par = c * ex + s * ey;
                let perp = -s * ex + c * ey;
                j += w.parallel * par * par
                    + w.perpendicular * perp * perp
                    + w.heading * eth * eth
                    + w.speed * ev * ev;
            } else {
                j += w.terminal_position * (ex * ex + ey * ey)
                    + w.terminal_heading * eth * eth
                    + w.terminal_speed * ev * ev;
            }
        }
        let mut prev = applied;
        for u in us {
            j += w.accel * u.accel_mps2.powi(2) + w.steer * u.steer_rad.powi(2);
            j += w.accel_rate * (u.accel_mps2 - prev.accel_mps2).powi(2)
                + w.steer_rate * (u.steer_rad - prev.steer_rad).powi(2);
            prev = *u;
        }
        assert!(
            (out.objective - j).abs() < 1e-6 * j.max(1.0),
            "{} vs {j}",
            out.objective
        );
        assert!(out.iterations > 0 && out.solve_time_s > 0.0);
    }
}
