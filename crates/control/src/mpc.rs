//! The paper's MPC tracker: a time-varying linearisation of the kinematic bicycle, a QP with
//! the paper's cost, solved every step by one of two solvers ([`MpcSolver`]).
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
//! # Solvers
//!
//! Both solve the same QP from the same [`StepData`] (linearisation, stage models, costs and
//! bounds), so they differ only by how exactly they solve it:
//!
//! - `active_set` (the default, [`condensed`]): the states are eliminated through the
//!   dynamics, leaving a dense QP over the 2N inputs with the input, steering-step and speed
//!   bounds as inequalities; it is solved by a dual active-set method ([`crate::active_set`])
//!   whose answer is the exact minimiser of its active set (to rounding), warm-started with
//!   the previous step's active set.
//! - `clarabel` (the reference, [`sparse`]): the uncondensed sparse problem (states and inputs
//!   as variables, the dynamics as equalities) solved by Clarabel's interior-point method to
//!   `tol_gap`/`tol_feas`.
//!
//! A step allocates nothing on our side (all buffers are sized in `new`); Clarabel's own
//! timers allocate once per solve (valgrind: one heap allocation per step).

use std::fmt;

use clarabel::solver::SolverStatus;
use serde::{Deserialize, Serialize};

use condensed::CondensedQp;
use reasonable_base::geom::angle_diff;
use reasonable_base::settings::{SettingError, Validator};
use reasonable_sim::vehicle::{BicycleModel, Input, VehicleState};
use sparse::SparseQp;

mod condensed;
mod qp_pattern;
mod sparse;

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

/// Which solver solves the MPC's QP (the same problem either way; see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MpcSolver {
    /// The condensed QP over the inputs, by a dual active-set method: exact to rounding.
    #[default]
    ActiveSet,
    /// The sparse QP by Clarabel's interior-point method, to `tol_gap` and `tol_feas`: the
    /// reference the active set is checked against.
    Clarabel,
}

/// MPC settings: horizon, weights, the fallback, the solver and its stopping criteria.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcSettings {
    /// The QP's solver. Default `active_set`.
    pub solver: MpcSolver,
    /// Prediction horizon N, steps of the control period. Default 13 (1.3 s at 0.1 s).
    pub horizon_steps: usize,
    pub weights: MpcWeights,
    /// Deceleration of the fallback applied when a solve fails, m/s² (positive; a firm but
    /// comfortable stop, clamped to the vehicle's limits and never past standstill).
    /// Default 3.
    pub fallback_decel_mps2: f64,
    /// The solver's iteration limit: Clarabel's interior-point iterations (a solve takes 5 to
    /// 20), or the active set's changes, each a constraint added or dropped (a solve takes 0
    /// to about 30). Default 100.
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
            solver: MpcSolver::default(),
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
        if self.solver == MpcSolver::ActiveSet {
            // Strictly convex whatever the tracking weights: Σ (u_k − u_{k−1})² with u_{−1}
            // fixed is positive definite, and so is Σ u_k².
            let w = &self.weights;
            for (key, own, rate) in [
                ("weights.accel", w.accel, w.accel_rate),
                ("weights.steer", w.steer, w.steer_rate),
            ] {
                if !(own > 0.0 || rate > 0.0) {
                    v.push(SettingError::new(
                        key,
                        "the active-set solver needs a positive weight on this input or on \
                         its rate (a strictly convex QP); or set solver = \"clarabel\"",
                    ));
                }
            }
        }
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
    /// The solver found the constraints to have no common point (Clarabel: a certificate
    /// of primal infeasibility; the active set: a violated bound no step can meet). Cannot
    /// happen with valid data; kept so that it would be reported rather than hidden.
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
    /// The solver's iteration count: Clarabel's interior-point iterations, or the active
    /// set's changes (0 when no solve was attempted, and for the active set when the
    /// unconstrained minimum meets every bound).
    pub iterations: u32,
    /// The solve's time, s: Clarabel's own `info.solve_time`, or the active set's
    /// condensation and solve as measured around them (0 when no solve was attempted).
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

/// The tracking cost of one predicted state: `(p − p_r)ᵀ M (p − p_r) + w_θ (θ − θ_r)² +
/// w_v (v − v_r)²`, `M = [[mxx, mxy], [mxy, myy]]` in world axes.
#[derive(Debug, Clone, Copy, Default)]
struct StageCost {
    mxx: f64,
    mxy: f64,
    myy: f64,
    w_th: f64,
    w_v: f64,
    x_m: f64,
    y_m: f64,
    /// The reference heading unwrapped to within π of the linearisation heading.
    heading_rad: f64,
    speed_mps: f64,
}

impl StageCost {
    /// The cost at the origin of the state (the QP's constant term of this stage).
    fn constant(&self) -> f64 {
        self.mxx * self.x_m * self.x_m
            + 2.0 * self.mxy * self.x_m * self.y_m
            + self.myy * self.y_m * self.y_m
            + self.w_th * self.heading_rad * self.heading_rad
            + self.w_v * self.speed_mps * self.speed_mps
    }
}

/// One step's problem, shared by both solvers: the linearisation, each stage's model and
/// cost, the speed bounds and the input applied before.
#[derive(Debug, Clone)]
struct StepData {
    /// Linearisation states x̄_0 ..= x̄_N (`[x, y, v, θ]`); x̄_0 is the measured state.
    lin_x: Vec<[f64; NX]>,
    /// Linearisation inputs ū_0 .. ū_{N-1}.
    lin_u: Vec<[f64; NU]>,
    /// Stage k's model, k = 0 .. N-1 (x_{k+1} = A_k x_k + B_k u_k + d_k).
    models: Vec<LinearModel>,
    /// The cost of predicted state k at index k - 1, k = 1 ..= N.
    costs: Vec<StageCost>,
    /// Speed bounds of predicted state k at index k - 1.
    speed_lo: Vec<f64>,
    speed_hi: Vec<f64>,
    /// The input applied before, clamped into the bounds: u_{−1}.
    previous: Input,
}

impl StepData {
    fn new(n: usize) -> Self {
        Self {
            lin_x: vec![[0.0; NX]; n + 1],
            lin_u: vec![[0.0; NU]; n],
            models: vec![
                LinearModel {
                    a: [[0.0; NX]; NX],
                    b: [[0.0; NU]; NX],
                    d: [0.0; NX],
                };
                n
            ],
            costs: vec![StageCost::default(); n],
            speed_lo: vec![0.0; n],
            speed_hi: vec![0.0; n],
            previous: Input::default(),
        }
    }

    /// The objective's constant from `(u_0 − u_{−1})²`.
    fn input_constant(&self, w: &MpcWeights) -> f64 {
        w.accel_rate * self.previous.accel_mps2.powi(2)
            + w.steer_rate * self.previous.steer_rad.powi(2)
    }
}

/// What a QP solve gave (the solution itself is written into the prediction).
#[derive(Debug, Clone, Copy)]
struct QpOutcome {
    status: MpcStatus,
    iterations: u32,
    solve_time_s: f64,
    objective: f64,
}

impl QpOutcome {
    fn failed(status: MpcStatus, iterations: u32, solve_time_s: f64) -> Self {
        Self {
            status,
            iterations,
            solve_time_s,
            objective: f64::NAN,
        }
    }
}

/// The QP solver behind the MPC ([`MpcSolver`]).
enum Qp {
    Clarabel(Box<SparseQp>),
    ActiveSet(Box<CondensedQp>),
}

/// The MPC tracker. Build once with [`Mpc::new`]; call [`Mpc::step`] every control period.
pub struct Mpc {
    n: usize,
    c: Constants,
    w: MpcWeights,
    model: BicycleModel,
    data: StepData,
    qp: Qp,
    /// Whether `pred_*` hold the last successful solution (used to linearise the next step).
    warm: bool,
    has_prediction: bool,
    pred_states: Vec<VehicleState>,
    pred_inputs: Vec<Input>,
}

impl fmt::Debug for Mpc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Mpc")
            .field("horizon_steps", &self.n)
            .field("dt_s", &self.c.dt_s)
            .field(
                "solver",
                &match self.qp {
                    Qp::Clarabel(_) => MpcSolver::Clarabel,
                    Qp::ActiveSet(_) => MpcSolver::ActiveSet,
                },
            )
            .field("warm", &self.warm)
            .finish_non_exhaustive()
    }
}

impl Mpc {
    /// Validates `settings` and `dt_s` (all errors at once; `dt_s` under key `dt_s`) and
    /// sets up the chosen solver. `model`'s limits become the QP's bounds.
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
        let w = settings.weights.clone();
        let mut data = StepData::new(n);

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
        let qp = match settings.solver {
            MpcSolver::Clarabel => {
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
                linearisation_trajectory(&c, &start, held, None, &mut data);
                fill_step_data(&c, &w, held, &reference, &mut data);
                Qp::Clarabel(Box::new(SparseQp::new(settings, &c, &data)?))
            }
            MpcSolver::ActiveSet => Qp::ActiveSet(Box::new(CondensedQp::new(settings, &c))),
        };

        Ok(Self {
            n,
            c,
            w,
            model: model.clone(),
            data,
            qp,
            warm: false,
            has_prediction: false,
            pred_states: vec![start; n + 1],
            pred_inputs: vec![held; n],
        })
    }

    pub fn horizon_steps(&self) -> usize {
        self.n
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
            return self.fail(
                state,
                applied,
                QpOutcome::failed(MpcStatus::InvalidState, 0, 0.0),
            );
        }
        if reference.len() != self.n || !reference.iter().all(ReferencePoint::is_finite) {
            return self.fail(
                state,
                applied,
                QpOutcome::failed(MpcStatus::InvalidReference, 0, 0.0),
            );
        }
        let c = self.c;
        // The applied steering is clamped into the angle limit so that the steering-rate
        // window of u_0 always intersects it (otherwise the QP could be infeasible).
        let previous = Input {
            accel_mps2: applied.accel_mps2.clamp(c.accel_min, c.accel_max),
            steer_rad: applied.steer_rad.clamp(-c.steer_max, c.steer_max),
        };
        if self.warm {
            linearisation_trajectory(&c, state, previous, Some(&self.pred_inputs), &mut self.data);
        } else {
            reference_linearisation(&c, state, previous, reference, &mut self.data);
        }
        fill_step_data(&c, &self.w, previous, reference, &mut self.data);

        self.pred_states[0] = *state;
        let solved = match &mut self.qp {
            Qp::Clarabel(qp) => qp.solve(
                &c,
                &self.w,
                &self.data,
                &mut self.pred_states,
                &mut self.pred_inputs,
            ),
            Qp::ActiveSet(qp) => qp.solve(
                &c,
                &self.w,
                &self.data,
                &mut self.pred_states,
                &mut self.pred_inputs,
            ),
        };
        if !solved.status.is_success() {
            return self.fail(state, applied, solved);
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
            status: solved.status,
            input,
            fallback_used: false,
            iterations: solved.iterations,
            solve_time_s: solved.solve_time_s,
            objective: solved.objective,
        }
    }

    /// The fallback: brake towards standstill at `fallback_decel` (not past it within the
    /// step), hold the steering (clamped into its limit). The prediction becomes the vehicle
    /// model's rollout of that input, and the next step starts cold.
    fn fail(&mut self, state: &VehicleState, applied: Input, failed: QpOutcome) -> MpcOutcome {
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
            for k in 1..=self.n {
                self.pred_states[k] = self.model.step(&self.pred_states[k - 1], input, c.dt_s);
            }
            self.pred_inputs.iter_mut().for_each(|u| *u = input);
            self.has_prediction = true;
        } else {
            self.has_prediction = false;
        }
        MpcOutcome {
            status: failed.status,
            input,
            fallback_used: true,
            iterations: failed.iterations,
            solve_time_s: failed.solve_time_s,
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
        if self.n != other.n {
            self.reset();
            return;
        }
        self.warm = other.warm;
        self.has_prediction = other.has_prediction;
        self.pred_states.clone_from(&other.pred_states);
        self.pred_inputs.clone_from(&other.pred_inputs);
        if let (Qp::ActiveSet(mine), Qp::ActiveSet(theirs)) = (&mut self.qp, &other.qp) {
            mine.continue_from(theirs);
        }
    }

    /// Forgets the previous solution (after a new path: it tracked the old one): the next step
    /// linearises about the reference.
    pub fn reset(&mut self) {
        self.warm = false;
        self.has_prediction = false;
    }
}

/// Fills `data.lin_u` (the previous solution's inputs shifted by one step, last repeated, or
/// `held` throughout) and `data.lin_x` (their Euler rollout from `state`).
fn linearisation_trajectory(
    c: &Constants,
    state: &VehicleState,
    held: Input,
    previous_solution: Option<&[Input]>,
    data: &mut StepData,
) {
    let n = data.lin_u.len();
    for k in 0..n {
        let u = match previous_solution {
            Some(prev) => prev[(k + 1).min(n - 1)],
            None => held,
        };
        // Linearise within the bounds the QP enforces.
        data.lin_u[k] = [
            u.accel_mps2.clamp(c.accel_min, c.accel_max),
            u.steer_rad.clamp(-c.steer_max, c.steer_max),
        ];
    }
    data.lin_x[0] = [state.x_m, state.y_m, state.speed_mps, state.heading_rad];
    for k in 0..n {
        data.lin_x[k + 1] = euler_step(
            c.wheelbase_m,
            c.l_r_m,
            &data.lin_x[k],
            &data.lin_u[k],
            c.dt_s,
        );
    }
}

/// The cold-start linearisation point: `data.lin_x` is the measured state, then the reference
/// points (headings unwrapped along the horizon, so the point never turns a full circle);
/// `data.lin_u` holds the applied steering for u_0 (it can only move `δ̇_max Ts` from it), and
/// for later stages the reference's speed change and the steering of its curvature
/// (`atan(L κ)`, exact for the rear-axle reference; straight where the points coincide).
fn reference_linearisation(
    c: &Constants,
    state: &VehicleState,
    held: Input,
    reference: &[ReferencePoint],
    data: &mut StepData,
) {
    data.lin_x[0] = [state.x_m, state.y_m, state.speed_mps, state.heading_rad];
    for (k, r) in reference.iter().enumerate() {
        let th_prev_rad = data.lin_x[k][ITH];
        data.lin_x[k + 1] = [
            r.x_m,
            r.y_m,
            r.speed_mps,
            th_prev_rad + angle_diff(r.heading_rad, th_prev_rad),
        ];
    }
    for k in 0..data.lin_u.len() {
        let (from, to) = (data.lin_x[k], data.lin_x[k + 1]);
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
        data.lin_u[k] = [
            accel_mps2.clamp(c.accel_min, c.accel_max),
            steer_rad.clamp(-c.steer_max, c.steer_max),
        ];
    }
}

/// Everything of the step's problem past the linearisation point: each stage's model, the
/// speed bounds, each state's cost.
fn fill_step_data(
    c: &Constants,
    w: &MpcWeights,
    previous: Input,
    reference: &[ReferencePoint],
    data: &mut StepData,
) {
    let n = data.models.len();
    for k in 0..n {
        data.models[k] = discrete_linearisation(
            c.wheelbase_m,
            c.l_r_m,
            &data.lin_x[k],
            &data.lin_u[k],
            c.dt_s,
        );
    }
    data.previous = previous;
    // Speed bounds, relaxed along the fastest recovery if v_0 is outside them.
    let v0 = data.lin_x[0][IV];
    for k in 1..=n {
        let reach_s = k as f64 * c.dt_s;
        data.speed_lo[k - 1] = c
            .speed_min
            .min(v0 + reach_s * c.accel_max - SPEED_BOUND_MARGIN_MPS);
        data.speed_hi[k - 1] = c
            .speed_max
            .max(v0 + reach_s * c.accel_min + SPEED_BOUND_MARGIN_MPS);
    }
    for k in 1..=n {
        let r = &reference[k - 1];
        // Unwrap the reference heading to within π of the linearisation heading.
        let th_lin = data.lin_x[k][ITH];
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
        data.costs[k - 1] = StageCost {
            mxx,
            mxy,
            myy,
            w_th,
            w_v,
            x_m: r.x_m,
            y_m: r.y_m,
            heading_rad: th_ref,
            speed_mps: r.speed_mps,
        };
    }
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

    /// The active set needs a strictly convex QP: each input weighed itself or by its rate.
    #[test]
    fn the_active_set_refuses_an_unweighted_input() {
        let mut settings = MpcSettings::default();
        settings.weights.steer = 0.0;
        settings.weights.steer_rate = 0.0;
        let errors = settings.validate().unwrap_err();
        assert_eq!(errors.len(), 1);
        assert_eq!(errors[0].key, "weights.steer");
        assert!(
            errors[0].message.contains("clarabel"),
            "{}",
            errors[0].message
        );
        settings.solver = MpcSolver::Clarabel;
        assert!(settings.validate().is_ok());
        // The rate alone is enough.
        let mut settings = MpcSettings::default();
        settings.weights.accel = 0.0;
        assert!(settings.validate().is_ok());
        let s: MpcSettings = toml::from_str("solver = \"clarabel\"\n").unwrap();
        assert_eq!(s.solver, MpcSolver::Clarabel);
        assert!(toml::from_str::<MpcSettings>("solver = \"osqp\"\n").is_err());
    }

    fn clarabel() -> MpcSettings {
        MpcSettings {
            solver: MpcSolver::Clarabel,
            ..MpcSettings::default()
        }
    }

    #[test]
    fn the_problem_has_the_stated_shape_and_accepts_updates() {
        let mpc = Mpc::new(&clarabel(), &model(), 0.1).unwrap();
        let n = 13;
        let Qp::Clarabel(qp) = &mpc.qp else {
            panic!("the sparse QP")
        };
        let (vars, rows, updates, fixed_pattern) = qp.shape();
        assert_eq!((vars, rows), (6 * n, 12 * n));
        assert!(updates);
        // The pattern keeps entries that vanish at θ = π/2, δ = 0, v = 0.
        assert!(fixed_pattern);
        assert!(mpc.predicted_states().is_empty());
    }

    /// A straight lane ahead of (2, -22) at `speed_mps`, heading north.
    fn lane(speed_mps: f64, n: usize) -> Vec<ReferencePoint> {
        (1..=n)
            .map(|k| ReferencePoint {
                x_m: 2.0,
                y_m: -22.0 + speed_mps * 0.1 * k as f64,
                heading_rad: std::f64::consts::FRAC_PI_2,
                speed_mps,
            })
            .collect()
    }

    /// The reported objective is the cost J evaluated independently at the predicted
    /// trajectory, with either solver.
    #[test]
    fn objective_is_the_papers_cost_at_the_solution() {
        for settings in [MpcSettings::default(), clarabel()] {
            let mut mpc = Mpc::new(&settings, &model(), 0.1).unwrap();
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
            let reference = lane(1.4, 13);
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
                "{:?}: {} vs {j}",
                settings.solver,
                out.objective
            );
            assert!(out.solve_time_s > 0.0);
            if settings.solver == MpcSolver::Clarabel {
                assert!(out.iterations > 0);
            }
        }
    }

    /// The two solvers solve the same QP: on situations that put every kind of bound to
    /// work (hard braking at the acceleration limit, speeds above the limit, a steering step
    /// at its rate limit, reversing, at rest), cold and warm, the inputs applied (u_0) agree
    /// to 1e-3 (measured: 5.2e-4 at most) and the whole input sequences to 5e-2 (2.4e-2); the
    /// objectives agree to 1e-4 relative (2.1e-5), and the active set's is above Clarabel's
    /// by at most 1e-7 relative (9e-9). Clarabel is the looser one: it stops at a duality
    /// gap of 1e-8 relative to its own objective, which carries the positions' large constant
    /// (|p_r|² terms), so where the cost is flat (the inputs weigh 0.01) its inputs wander
    /// by up to 1e-2 and its objective is the higher one in every case that differs by more
    /// than 1e-7; it meets the bounds to ~4e-9, which with multipliers in the thousands (a
    /// steering step at its limit 3.5 m off the lane) buys it ~1e-8 of the objective. The
    /// active set's solution meets every bound to 1e-9.
    #[test]
    fn both_solvers_give_the_same_solution() {
        let limits = model().limits().clone();
        let mut situations = Vec::new();
        let north = std::f64::consts::FRAC_PI_2;
        for (speed_mps, target_mps, x_m, heading_rad, steer_rad) in [
            (5.0, 5.0, 2.0, north, 0.0),
            (8.0, 0.0, 2.0, north, 0.0), // brake to a stop: a at its limit
            (8.4, 8.33, 2.0, north, 0.0), // above the speed limit
            (5.0, 5.0, -1.5, north, 0.05), // 3.5 m off: steering-step limited
            (3.0, 6.0, 2.5, 1.2, -0.3),  // askew and steering the other way
            (-1.0, 0.0, 2.0, north, 0.0), // reversing
            (0.0, 1.4, 2.0, north, 0.7), // at rest, the wheel near its limit
        ] {
            let state = VehicleState {
                x_m,
                y_m: -22.0,
                heading_rad,
                speed_mps,
            };
            let applied = Input {
                accel_mps2: 0.0,
                steer_rad,
            };
            situations.push((state, applied, lane(target_mps, 13)));
        }
        let (mut worst_u0, mut worst_seq, mut worst_gap) = (0.0f64, 0.0f64, 0.0f64);
        for (state, applied, reference) in &situations {
            let mut fast = Mpc::new(&MpcSettings::default(), &model(), 0.1).unwrap();
            let mut reference_mpc = Mpc::new(&clarabel(), &model(), 0.1).unwrap();
            let (mut s, mut u) = (*state, *applied);
            // Five closed-loop steps from each: the first cold, the rest warm, both
            // linearised about the active set's last solution (so the QPs are the same).
            for step in 0..5 {
                reference_mpc.continue_from(&fast);
                let a = fast.step(&s, u, reference);
                let b = reference_mpc.step(&s, u, reference);
                assert_eq!(a.status, MpcStatus::Solved, "{state:?} step {step}");
                assert!(b.status.is_success(), "{state:?} step {step}");
                let diff = |x: &Input, y: &Input| {
                    (x.accel_mps2 - y.accel_mps2)
                        .abs()
                        .max((x.steer_rad - y.steer_rad).abs())
                };
                worst_u0 = worst_u0.max(diff(&a.input, &b.input));
                for (x, y) in fast
                    .predicted_inputs()
                    .iter()
                    .zip(reference_mpc.predicted_inputs())
                {
                    worst_seq = worst_seq.max(diff(x, y));
                }
                let scale = b.objective.abs().max(1.0);
                assert!(
                    a.objective <= b.objective + 1e-7 * scale,
                    "{state:?} step {step}: {} above {}",
                    a.objective,
                    b.objective
                );
                worst_gap = worst_gap.max((b.objective - a.objective) / scale);
                for x in fast.predicted_inputs() {
                    assert!(x.accel_mps2 <= limits.accel_max_mps2 + 1e-9);
                    assert!(x.accel_mps2 >= limits.accel_min_mps2 - 1e-9);
                    assert!(x.steer_rad.abs() <= limits.steer_max_rad() + 1e-9);
                }
                u = model().saturate(a.input, u, 0.1).0;
                s = model().step(&s, u, 0.1);
            }
        }
        eprintln!("u_0 {worst_u0:e}, sequences {worst_seq:e}, objective gap {worst_gap:e}");
        assert!(worst_u0 < 1e-3, "u_0 differs by {worst_u0}");
        assert!(worst_seq < 5e-2, "inputs differ by {worst_seq}");
        assert!(
            worst_gap < 1e-4,
            "Clarabel's objective above by {worst_gap}"
        );
    }
}
