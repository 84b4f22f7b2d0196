//! The default solver: the MPC's QP condensed onto its inputs and solved by a dual active-set
//! method.
//!
//! With `x_{k+1} = A_k x_k + B_k u_k + d_k` from the measured `x_0`, every predicted state is
//! its free response plus a linear function of the inputs, `x_k = c_k + Σ_{j<k} Y_{k,j} u_j`
//! (`Y_{j+1,j} = B_j`, `Y_{k+1,j} = A_k Y_{k,j}`). The cost becomes `½ uᵀ H u + gᵀ u +
//! const` over the 2N inputs, with
//!
//! ```text
//! H_ij = 2 B_iᵀ Λ_{i+1,j}  (i ≥ j),  Λ_{N,j} = Q_N Y_{N,j},  Λ_{k,j} = Q_k Y_{k,j} + A_kᵀ Λ_{k+1,j}
//! g_i  = 2 B_iᵀ μ_{i+1},            μ_N = Q_N e_N,            μ_k = Q_k e_k + A_kᵀ μ_{k+1}
//! ```
//!
//! (`e_k = c_k − r_k`, `Q_k` the stage's weight), plus the input and input-rate terms: an
//! O(N²) condensation rather than the O(N³) product of the prediction matrices. The speed
//! obeys `v_{k+1} = v_k + Ts a_k` exactly in every linearisation, so a speed bound is a bound
//! on a partial sum of the accelerations; the constraint rows are therefore the same every
//! step and only their right-hand sides change.
//!
//! Warm start: the linearisation is about the previous solution (the module above), and the
//! solve first adds, among the violated constraints, those that were active in the previous
//! step's solution one stage later (the horizon moved on by a step). The second saves little
//! (a lane change at 30 km/h, 140 steps: 445 changes against 457 without; at 18 km/h 164
//! either way): the method must refactor H every step anyway, and then adds each active
//! bound once, in whatever order.

use std::time::Instant;

use reasonable_sim::vehicle::{Input, VehicleState};

use super::{Constants, IA, ID, ITH, IV, IX, IY, MpcSettings, MpcStatus, MpcWeights, NU, NX};
use super::{QpOutcome, StageCost, StepData};
use crate::active_set::{DualActiveSet, QpStatus, SparseRows};

/// A constraint counts as violated when it is short by more than this (relative to its row
/// norm: m/s², rad, or m/s over `Ts`), so the solution meets every bound to this. It only
/// decides which bounds enter the active set (the answer is then the exact minimiser of
/// that set); it sits well above the rounding of a row's value (entries up to about 10 over
/// 26 inputs: about 1e-13) and far below any physical effect (1e-9 m/s² or rad). The
/// closed-loop comparison with Clarabel (`tests/it/closed_loop.rs`) holds with it.
const FEASIBILITY_TOL: f64 = 1e-9;

/// Rows per stage: acceleration ≤ max, ≥ min; steering ≤ max, ≥ −max; steering step ≤, ≥;
/// the next state's speed ≤ its upper bound, ≥ its lower one.
const ROWS_PER_STAGE: usize = 8;

/// A 4 × 2 block (a state's sensitivity to one stage's input).
type Block = [[f64; NU]; NX];

/// The condensed QP's workspace (everything sized in [`CondensedQp::new`]).
#[derive(Debug, Clone)]
pub(super) struct CondensedQp {
    n: usize,
    /// H (row-major, 2N × 2N; the lower triangle is what is filled, and the solver leaves
    /// its Cholesky factor there).
    h: Vec<f64>,
    g: Vec<f64>,
    rows: SparseRows,
    b: Vec<f64>,
    qp: DualActiveSet,
    max_changes: u32,
    /// Free response c_0 ..= c_N.
    free: Vec<[f64; NX]>,
    /// Y_{k,j} for the current j, at index k.
    y: Vec<Block>,
    /// Λ_{k,j} for the current j, at index k.
    lam: Vec<Block>,
    /// μ_k at index k.
    mu: Vec<[f64; NX]>,
    /// The active set to prefer next time (the last solution's, a stage earlier).
    hint: Vec<usize>,
}

impl CondensedQp {
    pub(super) fn new(settings: &MpcSettings, c: &Constants) -> Self {
        let n = settings.horizon_steps;
        let rows = constraint_rows(n, c.dt_s);
        Self {
            n,
            h: vec![0.0; 4 * n * n],
            g: vec![0.0; 2 * n],
            b: vec![0.0; rows.len()],
            qp: DualActiveSet::new(2 * n, &rows),
            rows,
            max_changes: settings.max_iterations,
            free: vec![[0.0; NX]; n + 1],
            y: vec![[[0.0; NU]; NX]; n + 1],
            lam: vec![[[0.0; NU]; NX]; n + 1],
            mu: vec![[0.0; NX]; n + 2],
            hint: Vec::with_capacity(2 * n),
        }
    }

    /// Condenses and solves this step's QP; on success writes the inputs and their predicted
    /// states `1 ..= N` (the linear model's rollout, as the sparse QP's states are). The
    /// reported solve time is the condensation's and the solve's, measured here.
    pub(super) fn solve(
        &mut self,
        c: &Constants,
        w: &MpcWeights,
        data: &StepData,
        states: &mut [VehicleState],
        inputs: &mut [Input],
    ) -> QpOutcome {
        let started = Instant::now();
        let constant = self.condense(w, data);
        self.fill_bounds(c, data);
        self.qp.prefer(self.hint.iter().copied());
        let (status, changes) = self.qp.solve(
            &mut self.h,
            &self.g,
            &self.rows,
            &self.b,
            FEASIBILITY_TOL,
            self.max_changes,
        );
        let status = match status {
            QpStatus::Solved => MpcStatus::Solved,
            QpStatus::MaxIterations => MpcStatus::MaxIterations,
            QpStatus::Infeasible => MpcStatus::Infeasible,
            QpStatus::NotConvex => MpcStatus::NumericalError,
        };
        if status != MpcStatus::Solved {
            self.hint.clear();
            return QpOutcome::failed(status, changes, started.elapsed().as_secs_f64());
        }
        let u = self.qp.solution();
        // J = const + gᵀu + ½ uᵀ H u, with uᵀ H u = ‖Lᵀ u‖² from the factor left in h.
        let nv = 2 * self.n;
        let mut quad = 0.0;
        for col in 0..nv {
            let s: f64 = (col..nv).map(|row| self.h[row * nv + col] * u[row]).sum();
            quad += s * s;
        }
        let linear: f64 = self.g.iter().zip(u).map(|(g, u)| g * u).sum();
        let objective = constant + linear + 0.5 * quad;

        for (k, input) in inputs.iter_mut().enumerate() {
            *input = Input {
                accel_mps2: u[2 * k + IA],
                steer_rad: u[2 * k + ID],
            };
        }
        let mut x = data.lin_x[0];
        for (k, m) in data.models.iter().enumerate() {
            let uk = [u[2 * k], u[2 * k + 1]];
            x = std::array::from_fn(|i| {
                (0..NX).map(|j| m.a[i][j] * x[j]).sum::<f64>()
                    + (0..NU).map(|j| m.b[i][j] * uk[j]).sum::<f64>()
                    + m.d[i]
            });
            states[k + 1] = VehicleState {
                x_m: x[IX],
                y_m: x[IY],
                heading_rad: x[ITH],
                speed_mps: x[IV],
            };
        }

        self.hint.clear();
        for &i in self.qp.active() {
            let (stage, kind) = (i / ROWS_PER_STAGE, i % ROWS_PER_STAGE);
            if stage >= 1 {
                self.hint.push((stage - 1) * ROWS_PER_STAGE + kind);
            }
        }
        QpOutcome {
            status,
            iterations: changes,
            solve_time_s: started.elapsed().as_secs_f64(),
            objective,
        }
    }

    /// Takes over `other`'s warm start (the tracker it continues from).
    pub(super) fn continue_from(&mut self, other: &CondensedQp) {
        self.hint.clone_from(&other.hint);
    }

    /// Fills the lower triangle of `h` and `g`; returns the objective's constant.
    // The recurrences read stage k of several arrays and k ± 1 of others: indices say it
    // more plainly than zipped iterators.
    #[allow(clippy::needless_range_loop)]
    fn condense(&mut self, w: &MpcWeights, data: &StepData) -> f64 {
        let n = self.n;
        let nv = 2 * n;
        let models = &data.models;
        let costs = &data.costs;

        // Free response and the tracking residuals' adjoint μ.
        self.free[0] = data.lin_x[0];
        for k in 0..n {
            self.free[k + 1] = affine(&models[k].a, &self.free[k], &models[k].d);
        }
        let mut constant = 0.0;
        self.mu[n + 1] = [0.0; NX];
        for k in (1..=n).rev() {
            let s = &costs[k - 1];
            let e = residual(s, &self.free[k]);
            let qe = weigh(s, &e);
            constant += (0..NX).map(|i| e[i] * qe[i]).sum::<f64>();
            let next = if k < n {
                transpose_times(&models[k].a, &self.mu[k + 1])
            } else {
                [0.0; NX]
            };
            self.mu[k] = std::array::from_fn(|i| qe[i] + next[i]);
        }
        for i in 0..n {
            let bt_mu = bt_times(&models[i].b, &self.mu[i + 1]);
            self.g[2 * i] = 2.0 * bt_mu[IA];
            self.g[2 * i + 1] = 2.0 * bt_mu[ID];
        }

        // H, one input stage j (two columns) at a time.
        for j in 0..n {
            self.y[j + 1] = models[j].b;
            for k in j + 1..n {
                self.y[k + 1] = a_times_block(&models[k].a, &self.y[k]);
            }
            self.lam[n] = weigh_block(&costs[n - 1], &self.y[n]);
            for k in (j + 1..n).rev() {
                let qy = weigh_block(&costs[k - 1], &self.y[k]);
                let atl = at_times_block(&models[k].a, &self.lam[k + 1]);
                self.lam[k] =
                    std::array::from_fn(|r| std::array::from_fn(|c| qy[r][c] + atl[r][c]));
            }
            for i in j..n {
                let b = &models[i].b;
                let l = &self.lam[i + 1];
                for a in 0..NU {
                    for bb in 0..NU {
                        let row = 2 * i + a;
                        let col = 2 * j + bb;
                        if row >= col {
                            let v: f64 = (0..NX).map(|r| b[r][a] * l[r][bb]).sum();
                            self.h[row * nv + col] = 2.0 * v;
                        }
                    }
                }
            }
        }

        // Inputs: w_u u_k² + w_du (u_k − u_{k−1})², u_{−1} the applied input.
        let prev = [data.previous.accel_mps2, data.previous.steer_rad];
        for (ch, (w_u, w_du)) in [(w.accel, w.accel_rate), (w.steer, w.steer_rate)]
            .into_iter()
            .enumerate()
        {
            for k in 0..n {
                let idx = 2 * k + ch;
                let rate_terms = if k + 1 < n { 2.0 } else { 1.0 };
                self.h[idx * nv + idx] += 2.0 * (w_u + rate_terms * w_du);
                if k >= 1 {
                    self.h[idx * nv + idx - 2] += -2.0 * w_du;
                }
            }
            self.g[ch] += -2.0 * w_du * prev[ch];
        }
        constant + data.input_constant(w)
    }

    /// The right-hand sides of this step's bounds (rows as in [`constraint_rows`]).
    fn fill_bounds(&mut self, c: &Constants, data: &StepData) {
        let prev_steer = data.previous.steer_rad;
        for k in 0..self.n {
            let r = ROWS_PER_STAGE * k;
            let (step_hi, step_lo) = if k == 0 {
                (prev_steer + c.steer_step, prev_steer - c.steer_step)
            } else {
                (c.steer_step, -c.steer_step)
            };
            let v_free = self.free[k + 1][IV];
            self.b[r..r + ROWS_PER_STAGE].copy_from_slice(&[
                -c.accel_max,
                c.accel_min,
                -c.steer_max,
                -c.steer_max,
                -step_hi,
                step_lo,
                v_free - data.speed_hi[k],
                data.speed_lo[k] - v_free,
            ]);
        }
    }
}

/// The constraint normals (`nᵀ u ≥ b`), stage by stage, in the order of [`ROWS_PER_STAGE`].
/// The speed of state k + 1 is its free response plus `Ts Σ_{j ≤ k} a_j`.
fn constraint_rows(n: usize, dt_s: f64) -> SparseRows {
    let mut rows = SparseRows::new();
    let (a, d) = (|k: usize| 2 * k + IA, |k: usize| 2 * k + ID);
    for k in 0..n {
        rows.push([(a(k), -1.0)]);
        rows.push([(a(k), 1.0)]);
        rows.push([(d(k), -1.0)]);
        rows.push([(d(k), 1.0)]);
        if k == 0 {
            rows.push([(d(0), -1.0)]);
            rows.push([(d(0), 1.0)]);
        } else {
            rows.push([(d(k - 1), 1.0), (d(k), -1.0)]);
            rows.push([(d(k - 1), -1.0), (d(k), 1.0)]);
        }
        rows.push((0..=k).map(|j| (a(j), -dt_s)));
        rows.push((0..=k).map(|j| (a(j), dt_s)));
    }
    rows
}

/// `A x + d`.
fn affine(a: &[[f64; NX]; NX], x: &[f64; NX], d: &[f64; NX]) -> [f64; NX] {
    std::array::from_fn(|i| (0..NX).map(|j| a[i][j] * x[j]).sum::<f64>() + d[i])
}

/// `Aᵀ v`.
fn transpose_times(a: &[[f64; NX]; NX], v: &[f64; NX]) -> [f64; NX] {
    std::array::from_fn(|j| (0..NX).map(|i| a[i][j] * v[i]).sum())
}

/// `Bᵀ v`.
fn bt_times(b: &Block, v: &[f64; NX]) -> [f64; NU] {
    std::array::from_fn(|j| (0..NX).map(|i| b[i][j] * v[i]).sum())
}

/// `A Y`.
fn a_times_block(a: &[[f64; NX]; NX], y: &Block) -> Block {
    std::array::from_fn(|i| std::array::from_fn(|c| (0..NX).map(|k| a[i][k] * y[k][c]).sum()))
}

/// `Aᵀ Y`.
fn at_times_block(a: &[[f64; NX]; NX], y: &Block) -> Block {
    std::array::from_fn(|j| std::array::from_fn(|c| (0..NX).map(|i| a[i][j] * y[i][c]).sum()))
}

/// The state's error from its target, `[x, y, v, θ]`.
fn residual(s: &StageCost, x: &[f64; NX]) -> [f64; NX] {
    let mut e = [0.0; NX];
    e[IX] = x[IX] - s.x_m;
    e[IY] = x[IY] - s.y_m;
    e[IV] = x[IV] - s.speed_mps;
    e[ITH] = x[ITH] - s.heading_rad;
    e
}

/// `Q e` with the stage's weight `Q`.
fn weigh(s: &StageCost, e: &[f64; NX]) -> [f64; NX] {
    let mut q = [0.0; NX];
    q[IX] = s.mxx * e[IX] + s.mxy * e[IY];
    q[IY] = s.mxy * e[IX] + s.myy * e[IY];
    q[IV] = s.w_v * e[IV];
    q[ITH] = s.w_th * e[ITH];
    q
}

/// `Q Y`.
fn weigh_block(s: &StageCost, y: &Block) -> Block {
    let mut q = [[0.0; NU]; NX];
    for c in 0..NU {
        let col = weigh(s, &std::array::from_fn(|r| y[r][c]));
        for r in 0..NX {
            q[r][c] = col[r];
        }
    }
    q
}
