//! The reference solver: the MPC's QP in its sparse, uncondensed form (states and inputs
//! as variables, the dynamics as equality constraints), solved by Clarabel's interior-point
//! method.
//!
//! The QP is assembled once in [`SparseQp::new`] with a fixed sparsity pattern (entries that
//! vanish at some linearisation points, e.g. `Ts cos θ` at θ = π/2 or `Ts v / (L cos² δ)` at
//! v = 0, stay in the pattern as explicit zeros) and updated in place with Clarabel's
//! `update_P`, `update_q`, `update_A` and `update_b`. Those updates are refused once presolve
//! has removed rows or zero-dropping has changed the pattern (chordal decomposition only
//! exists with the `sdp` feature, which we do not enable), so both are switched off. Clarabel
//! would equilibrate the data once, at setup, and re-apply that scaling to updates; that is
//! off by default (see [`MpcSettings::equilibrate`]), and the setup data is a representative
//! tracking situation rather than zeros so that it gives a sensible scaling when it is
//! switched on.
//!
//! Clarabel's own timers allocate once per solve (valgrind: one heap allocation per step).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SupportedConeT, ZeroConeT,
};
use reasonable_base::settings::SettingError;
use reasonable_sim::vehicle::{Input, VehicleState};

use super::qp_pattern::{PatternBuilder, Slot};
use super::{
    A_PATTERN, B_PATTERN, Constants, IA, ID, ITH, IV, IX, IY, MpcSettings, MpcStatus, MpcWeights,
    NU, NX, QpOutcome, StepData,
};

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

/// The sparse QP's data, in Clarabel's layout.
struct SparseData {
    layout: Layout,
    p_nz: Vec<f64>,
    q: Vec<f64>,
    a_nz: Vec<f64>,
    b: Vec<f64>,
    /// Constant part of the objective (terms without decision variables).
    const_cost: f64,
}

/// The sparse QP and its Clarabel solver.
pub(super) struct SparseQp {
    data: SparseData,
    solver: DefaultSolver<f64>,
}

impl SparseQp {
    /// Builds the pattern, fills it with `setup` (a representative step, for the
    /// equilibration when it is on) and sets up Clarabel.
    pub(super) fn new(
        settings: &MpcSettings,
        c: &Constants,
        setup: &StepData,
    ) -> Result<Self, Vec<SettingError>> {
        let n = settings.horizon_steps;
        let (layout, p_mat, a_mat) = build_pattern(n, &settings.weights);
        let mut qp = SparseData {
            p_nz: p_mat.nzval.clone(),
            q: vec![0.0; layout.n_vars()],
            a_nz: a_mat.nzval.clone(),
            b: vec![0.0; layout.n_eq() + layout.n_ineq()],
            const_cost: 0.0,
            layout,
        };
        fill_constant_b(&qp.layout, c, &mut qp.b);
        qp.fill(c, &settings.weights, setup);

        let mut p_setup = p_mat;
        p_setup.nzval.copy_from_slice(&qp.p_nz);
        let mut a_setup = a_mat;
        a_setup.nzval.copy_from_slice(&qp.a_nz);
        let cones: [SupportedConeT<f64>; 2] = [
            ZeroConeT(qp.layout.n_eq()),
            NonnegativeConeT(qp.layout.n_ineq()),
        ];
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
        let solver =
            DefaultSolver::new(&p_setup, &qp.q, &a_setup, &qp.b, &cones, clarabel_settings)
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
        Ok(Self { data: qp, solver })
    }

    /// Updates the QP with this step's data and solves it; on success writes the predicted
    /// states `1 ..= N` and the inputs.
    pub(super) fn solve(
        &mut self,
        c: &Constants,
        w: &MpcWeights,
        data: &StepData,
        states: &mut [VehicleState],
        inputs: &mut [Input],
    ) -> QpOutcome {
        let qp = &mut self.data;
        qp.fill(c, w, data);
        let updated = self
            .solver
            .update_P(&qp.p_nz)
            .and_then(|()| self.solver.update_q(&qp.q))
            .and_then(|()| self.solver.update_A(&qp.a_nz))
            .and_then(|()| self.solver.update_b(&qp.b));
        if updated.is_err() {
            return QpOutcome::failed(MpcStatus::UpdateRejected, 0, 0.0);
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
            return QpOutcome::failed(status, iterations, solve_time_s);
        }
        let layout = &qp.layout;
        let z = &self.solver.solution.x;
        for k in 1..=layout.n {
            states[k] = VehicleState {
                x_m: z[layout.x_col(k, IX)],
                y_m: z[layout.x_col(k, IY)],
                heading_rad: z[layout.x_col(k, ITH)],
                speed_mps: z[layout.x_col(k, IV)],
            };
        }
        for (k, u) in inputs.iter_mut().enumerate() {
            *u = Input {
                accel_mps2: z[layout.u_col(k, IA)],
                steer_rad: z[layout.u_col(k, ID)],
            };
        }
        QpOutcome {
            status,
            iterations,
            solve_time_s,
            objective: self.solver.solution.obj_val + qp.const_cost,
        }
    }

    #[cfg(test)]
    pub(super) fn shape(&self) -> (usize, usize, bool, bool) {
        let qp = &self.data;
        (
            qp.layout.n_vars(),
            qp.b.len(),
            self.solver.is_data_update_allowed(),
            qp.a_nz.len() == self.solver.data.A.nzval.len()
                && qp.p_nz.len() == self.solver.data.P.nzval.len(),
        )
    }
}

impl SparseData {
    /// Writes every per-step value: the linearised dynamics into A and b, the
    /// reference-dependent cost into P and q, and the constant objective term.
    fn fill(&mut self, c: &Constants, w: &MpcWeights, data: &StepData) {
        let layout = &self.layout;
        let n = layout.n;
        // Dynamics: x_{k+1} − A_k x_k − B_k u_k = d_k  (k = 0: x_1 − B_0 u_0 = A_0 x_0 + d_0).
        for (k, lin) in data.models.iter().enumerate() {
            for (e, &(i, j)) in B_PATTERN.iter().enumerate() {
                self.a_nz[layout.b_slots[k][e]] = -lin.b[i][j];
            }
            let row = NX * k;
            if k >= 1 {
                for (e, &(i, j)) in A_PATTERN.iter().enumerate() {
                    self.a_nz[layout.a_slots[k - 1][e]] = -lin.a[i][j];
                }
                self.b[row..row + NX].copy_from_slice(&lin.d);
            } else {
                let x0 = &data.lin_x[0];
                for i in 0..NX {
                    let ax: f64 = (0..NX).map(|j| lin.a[i][j] * x0[j]).sum();
                    self.b[row + i] = ax + lin.d[i];
                }
            }
        }
        // Steering step of u_0 relative to the applied steering.
        let (steer_step, previous) = (c.steer_step, data.previous);
        self.b[layout.row_rate] = steer_step + previous.steer_rad;
        self.b[layout.row_rate + 1] = steer_step - previous.steer_rad;
        // Speed bounds, relaxed along the fastest recovery if v_0 is outside them.
        for k in 1..=n {
            let r = layout.row_speed + 2 * (k - 1);
            self.b[r] = data.speed_hi[k - 1];
            self.b[r + 1] = -data.speed_lo[k - 1];
        }

        // Objective.
        self.q.iter_mut().for_each(|q| *q = 0.0);
        let mut constant = 0.0;
        for (k, s) in (1..=n).zip(&data.costs) {
            let slots = layout.pos_slots[k - 1];
            self.p_nz[slots[0]] = 2.0 * s.mxx;
            self.p_nz[slots[1]] = 2.0 * s.mxy;
            self.p_nz[slots[2]] = 2.0 * s.myy;
            self.q[layout.x_col(k, IX)] = -2.0 * (s.mxx * s.x_m + s.mxy * s.y_m);
            self.q[layout.x_col(k, IY)] = -2.0 * (s.mxy * s.x_m + s.myy * s.y_m);
            self.q[layout.x_col(k, ITH)] = -2.0 * s.w_th * s.heading_rad;
            self.q[layout.x_col(k, IV)] = -2.0 * s.w_v * s.speed_mps;
            constant += s.constant();
        }
        // (u_0 − u_{−1})²: linear term and constant from the applied input.
        self.q[layout.u_col(0, IA)] = -2.0 * w.accel_rate * previous.accel_mps2;
        self.q[layout.u_col(0, ID)] = -2.0 * w.steer_rate * previous.steer_rad;
        self.const_cost = constant + data.input_constant(w);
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
