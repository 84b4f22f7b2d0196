//! A small dense QP, `min ½ uᵀ H u + gᵀ u` subject to `n_iᵀ u ≥ b_i`, solved by the dual
//! active-set method of Goldfarb and Idnani (*A numerically stable dual method for solving
//! strictly convex quadratic programs*, Math. Programming 27, 1983).
//!
//! Why this method for the MPC: it starts from the unconstrained minimum (no feasible point
//! to find first), adds one violated constraint at a time, and ends at the exact minimiser of
//! its final active set, so the answer is the QP's solution to rounding rather than to a
//! stopping tolerance; each change of the active set updates the factors by Givens rotations
//! in O(n²). On the MPC's condensed problem (26 inputs, about 100 bounds, a handful active)
//! a solve is a Cholesky factorisation and a few such changes.
//!
//! The factors: `H = L Lᵀ`; `J = L⁻ᵀ Q` for an orthogonal `Q` chosen so that `Jᵀ N = [R; 0]`,
//! `N` the active constraints' normals (columns) and `R` upper triangular. Then `J₂ J₂ᵀ` (the
//! columns of `J` past the active count) is the reduced inverse Hessian: the primal step of a
//! constraint is `z = J₂ J₂ᵀ n_p`, the change of the active multipliers `R⁻¹ J₁ᵀ n_p`.
//!
//! Constraint rows are sparse (a bound has one entry); everything is allocated in
//! [`DualActiveSet::new`], a solve allocates nothing.

/// Constraint normals as sparse rows (compressed rows: `start[i] .. start[i + 1]` index
/// `col` and `val`).
#[derive(Debug, Clone, Default)]
pub(crate) struct SparseRows {
    start: Vec<usize>,
    col: Vec<usize>,
    val: Vec<f64>,
}

impl SparseRows {
    pub(crate) fn new() -> Self {
        Self {
            start: vec![0],
            col: Vec::new(),
            val: Vec::new(),
        }
    }

    /// Appends a row with the given `(column, value)` entries.
    pub(crate) fn push(&mut self, entries: impl IntoIterator<Item = (usize, f64)>) {
        for (c, v) in entries {
            self.col.push(c);
            self.val.push(v);
        }
        self.start.push(self.col.len());
    }

    pub(crate) fn len(&self) -> usize {
        self.start.len() - 1
    }

    fn row(&self, i: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let r = self.start[i]..self.start[i + 1];
        self.col[r.clone()]
            .iter()
            .copied()
            .zip(self.val[r].iter().copied())
    }

    fn dot(&self, i: usize, x: &[f64]) -> f64 {
        self.row(i).map(|(c, v)| v * x[c]).sum()
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QpStatus {
    Solved,
    /// More active-set changes than allowed.
    MaxIterations,
    /// A violated constraint that no step can satisfy: the constraints have no common point.
    Infeasible,
    /// `H` is not (numerically) positive definite.
    NotConvex,
}

/// The solver's workspace for `n` variables and `m` constraints.
#[derive(Debug, Clone)]
pub(crate) struct DualActiveSet {
    n: usize,
    /// `J`, column-major n × n (column c at `j[c * n..][..n]`: the rotations and the
    /// primal step work on whole columns).
    j: Vec<f64>,
    /// `R`, column-major: column `c` (active position c) at `r[c * n ..][..=c]`.
    r: Vec<f64>,
    /// The current iterate; the solution after [`solve`](Self::solve).
    x: Vec<f64>,
    z: Vec<f64>,
    d: Vec<f64>,
    /// `R⁻¹ d₁`.
    step_u: Vec<f64>,
    /// Multipliers of the active constraints, by active position.
    mult: Vec<f64>,
    /// Constraint index at each active position.
    active: Vec<usize>,
    in_active: Vec<bool>,
    /// Constraints to add first when violated (the previous solution's active set).
    preferred: Vec<bool>,
    /// `‖n_i‖`, to compare violations of differently scaled rows.
    row_norm: Vec<f64>,
}

impl DualActiveSet {
    /// A workspace for `n` variables and the constraint normals `rows` (fixed; their
    /// right-hand sides are given to each solve).
    pub(crate) fn new(n: usize, rows: &SparseRows) -> Self {
        let m = rows.len();
        let row_norm = (0..m)
            .map(|i| rows.row(i).map(|(_, v)| v * v).sum::<f64>().sqrt())
            .collect();
        Self {
            n,
            j: vec![0.0; n * n],
            r: vec![0.0; n * n],
            x: vec![0.0; n],
            z: vec![0.0; n],
            d: vec![0.0; n],
            step_u: vec![0.0; n],
            mult: Vec::with_capacity(n),
            active: Vec::with_capacity(n),
            in_active: vec![false; m],
            preferred: vec![false; m],
            row_norm,
        }
    }

    /// The solution of the last solve.
    pub(crate) fn solution(&self) -> &[f64] {
        &self.x
    }

    /// The constraints active at the last solution.
    pub(crate) fn active(&self) -> &[usize] {
        &self.active
    }

    /// Marks the constraints to add first, among the violated ones, in the next solve (a
    /// warm start: the active set a similar problem ended with).
    pub(crate) fn prefer(&mut self, constraints: impl IntoIterator<Item = usize>) {
        self.preferred.iter_mut().for_each(|p| *p = false);
        for i in constraints {
            self.preferred[i] = true;
        }
    }

    /// Minimises `½ uᵀ H u + gᵀ u` subject to `n_iᵀ u ≥ b_i` (`rows` as given to `new`).
    /// `h` is row-major n × n, symmetric; it is overwritten (its Cholesky factor). A
    /// constraint counts as violated when it is short by more than `tol` × its row norm.
    /// Returns the status and the number of active-set changes.
    pub(crate) fn solve(
        &mut self,
        h: &mut [f64],
        g: &[f64],
        rows: &SparseRows,
        b: &[f64],
        tol: f64,
        max_changes: u32,
    ) -> (QpStatus, u32) {
        let n = self.n;
        debug_assert_eq!(h.len(), n * n);
        debug_assert_eq!(b.len(), rows.len());
        self.active.clear();
        self.mult.clear();
        self.in_active.iter_mut().for_each(|a| *a = false);
        if !cholesky_in_place(h, n) {
            return (QpStatus::NotConvex, 0);
        }
        self.set_j_from_factor(h);
        // The unconstrained minimum: x = −J Jᵀ g (J upper triangular: column c is zero
        // below row c).
        self.x.iter_mut().for_each(|x| *x = 0.0);
        for (c, col) in self.j.chunks_exact(n).enumerate() {
            let d = dot(&col[..=c], &g[..=c]);
            for (x, j) in self.x[..=c].iter_mut().zip(&col[..=c]) {
                *x -= d * j;
            }
        }

        let mut changes = 0u32;
        loop {
            let Some(p) = self.most_violated(rows, b, tol) else {
                return (QpStatus::Solved, changes);
            };
            let mut mult_p = 0.0;
            loop {
                if changes >= max_changes {
                    return (QpStatus::MaxIterations, changes);
                }
                self.directions(rows, p);
                let q = self.active.len();
                // Partial step: the largest step before an active multiplier reaches zero.
                let mut t_partial = f64::INFINITY;
                let mut drop_at = 0;
                for k in 0..q {
                    if self.step_u[k] > 0.0 {
                        let t = self.mult[k] / self.step_u[k];
                        if t < t_partial {
                            (t_partial, drop_at) = (t, k);
                        }
                    }
                }
                let zn: f64 = rows.row(p).map(|(c, v)| v * self.z[c]).sum();
                // zᵀ n_p = ‖J₂ᵀ n_p‖²: zero (to rounding) when n_p lies in the span of the
                // active normals, and then only a step in the multipliers is possible.
                let full_possible = zn > 1e-14 * self.row_norm[p] * self.row_norm[p];
                if !full_possible {
                    if t_partial.is_infinite() {
                        return (QpStatus::Infeasible, changes);
                    }
                    self.step_multipliers(t_partial, &mut mult_p);
                    self.drop(drop_at);
                    changes += 1;
                    continue;
                }
                let slack_p = rows.dot(p, &self.x) - b[p];
                let t_full = -slack_p / zn;
                let t = t_full.min(t_partial);
                for (x, z) in self.x.iter_mut().zip(&self.z) {
                    *x += t * z;
                }
                self.step_multipliers(t, &mut mult_p);
                changes += 1;
                if t_full <= t_partial {
                    self.add(p, mult_p);
                    break;
                }
                self.drop(drop_at);
            }
        }
    }

    /// The violated constraint to add next: the most violated (relative to its row norm)
    /// among the preferred ones, else among all.
    fn most_violated(&self, rows: &SparseRows, b: &[f64], tol: f64) -> Option<usize> {
        // The most violated preferred one, and the most violated of all.
        let (mut preferred, mut any) = ((tol, None), (tol, None));
        for (i, b_i) in b.iter().enumerate() {
            if self.in_active[i] {
                continue;
            }
            let short = (b_i - rows.dot(i, &self.x)) / self.row_norm[i];
            if short > any.0 {
                any = (short, Some(i));
            }
            if self.preferred[i] && short > preferred.0 {
                preferred = (short, Some(i));
            }
        }
        preferred.1.or(any.1)
    }

    /// `d = Jᵀ n_p`, the primal step `z = J₂ d₂` and the multipliers' step `R⁻¹ d₁`.
    fn directions(&mut self, rows: &SparseRows, p: usize) {
        let (n, q) = (self.n, self.active.len());
        for (d, col) in self.d.iter_mut().zip(self.j.chunks_exact(n)) {
            *d = rows.row(p).map(|(r, v)| v * col[r]).sum();
        }
        self.z.iter_mut().for_each(|z| *z = 0.0);
        for (d, col) in self.d[q..].iter().zip(self.j.chunks_exact(n).skip(q)) {
            for (z, j) in self.z.iter_mut().zip(col) {
                *z += d * j;
            }
        }
        for i in (0..q).rev() {
            let mut s = self.d[i];
            for c in i + 1..q {
                s -= self.r[c * n + i] * self.step_u[c];
            }
            self.step_u[i] = s / self.r[i * n + i];
        }
    }

    fn step_multipliers(&mut self, t: f64, mult_p: &mut f64) {
        let q = self.active.len();
        for (m, s) in self.mult.iter_mut().zip(&self.step_u[..q]) {
            *m -= t * s;
        }
        *mult_p += t;
    }

    /// Adds constraint `p` (its `d = Jᵀ n_p` computed): rotates `d`'s tail into its first
    /// entry past the active ones, turning `J` alike, and appends that column to `R`.
    fn add(&mut self, p: usize, mult_p: f64) {
        let (n, q) = (self.n, self.active.len());
        for c in (q + 1..n).rev() {
            let (a, b) = (self.d[c - 1], self.d[c]);
            if b == 0.0 {
                continue;
            }
            let h = a.hypot(b);
            let (cs, sn) = (a / h, b / h);
            self.d[c - 1] = h;
            self.d[c] = 0.0;
            rotate_columns(&mut self.j, n, c - 1, cs, sn);
        }
        self.r[q * n..q * n + q + 1].copy_from_slice(&self.d[..=q]);
        self.active.push(p);
        self.mult.push(mult_p);
        self.in_active[p] = true;
    }

    /// Drops the constraint at active position `k`: removes its column of `R` and restores
    /// the triangle by rotations of the rows below, turning `J`'s columns alike.
    fn drop(&mut self, k: usize) {
        let (n, q) = (self.n, self.active.len());
        self.in_active[self.active[k]] = false;
        self.active.remove(k);
        self.mult.remove(k);
        for c in k..q - 1 {
            self.r.copy_within((c + 1) * n..(c + 2) * n, c * n);
        }
        for c in k..q - 1 {
            let (a, b) = (self.r[c * n + c], self.r[c * n + c + 1]);
            if b == 0.0 {
                continue;
            }
            let h = a.hypot(b);
            let (cs, sn) = (a / h, b / h);
            for col in c..q - 1 {
                let (x, y) = (self.r[col * n + c], self.r[col * n + c + 1]);
                self.r[col * n + c] = cs * x + sn * y;
                self.r[col * n + c + 1] = -sn * x + cs * y;
            }
            rotate_columns(&mut self.j, n, c, cs, sn);
        }
    }

    /// `J = L⁻ᵀ` from the Cholesky factor `L` (lower triangle of `l`).
    fn set_j_from_factor(&mut self, l: &[f64]) {
        let n = self.n;
        // Column i of J is row i of X = L⁻¹ (zero past i): from L X = I,
        // X_i = (e_i − Σ_{m<i} L_im X_m) / L_ii, each X_m zero past m.
        for i in 0..n {
            let (done, rest) = self.j.split_at_mut(i * n);
            let col = &mut rest[..n];
            col.iter_mut().for_each(|j| *j = 0.0);
            for (m, prev) in done.chunks_exact(n).enumerate() {
                let a = l[i * n + m];
                for (x, p) in col[..=m].iter_mut().zip(&prev[..=m]) {
                    *x -= a * p;
                }
            }
            col[i] = 1.0;
            let inv = 1.0 / l[i * n + i];
            col[..=i].iter_mut().for_each(|x| *x *= inv);
        }
    }
}

/// Rotates columns `c` and `c + 1` of the column-major n × n matrix `m`.
fn rotate_columns(m: &mut [f64], n: usize, c: usize, cs: f64, sn: f64) {
    let (left, right) = m.split_at_mut((c + 1) * n);
    let first = &mut left[c * n..];
    for (a, b) in first.iter_mut().zip(&mut right[..n]) {
        let (x, y) = (*a, *b);
        *a = cs * x + sn * y;
        *b = -sn * x + cs * y;
    }
}

/// Cholesky factor of the row-major symmetric `m` in its lower triangle (the upper one is
/// left as it was); false if a pivot is not positive.
fn cholesky_in_place(m: &mut [f64], n: usize) -> bool {
    for i in 0..n {
        for j in 0..=i {
            let s = m[i * n + j] - dot(&m[i * n..i * n + j], &m[j * n..j * n + j]);
            if i == j {
                // Not positive, or NaN.
                if s.is_nan() || s <= 0.0 {
                    return false;
                }
                m[i * n + i] = s.sqrt();
            } else {
                m[i * n + j] = s / m[j * n + j];
            }
        }
    }
    true
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bounds_rows(n: usize) -> SparseRows {
        let mut rows = SparseRows::new();
        for i in 0..n {
            rows.push([(i, 1.0)]);
            rows.push([(i, -1.0)]);
        }
        rows
    }

    /// A box-constrained QP with a diagonal H: the solution is the clipped unconstrained
    /// minimum, exactly.
    #[test]
    fn box_constraints_clip_the_unconstrained_minimum() {
        let n = 4;
        let rows = bounds_rows(n);
        // u_i ≥ -1, -u_i ≥ -1 (|u_i| ≤ 1).
        let b = vec![-1.0; 2 * n];
        let mut qp = DualActiveSet::new(n, &rows);
        let diag = [1.0, 2.0, 4.0, 0.5];
        let g = [-3.0, 1.0, 0.5, 0.2];
        let mut h = vec![0.0; n * n];
        for i in 0..n {
            h[i * n + i] = diag[i];
        }
        let (status, changes) = qp.solve(&mut h, &g, &rows, &b, 1e-12, 100);
        assert_eq!(status, QpStatus::Solved);
        let expected: Vec<f64> = (0..n).map(|i| (-g[i] / diag[i]).clamp(-1.0, 1.0)).collect();
        for (x, e) in qp.solution().iter().zip(&expected) {
            assert!((x - e).abs() < 1e-14, "{x} vs {e}");
        }
        assert_eq!(changes, 1, "only u_0 = 3 is outside");
        assert_eq!(qp.active(), [1]);
    }

    /// A coupled QP checked against its KKT conditions: stationarity, feasibility, signs of
    /// the multipliers and complementarity (to 1e-12), with a constraint dropped on the way
    /// (the first one added is not active at the end).
    #[test]
    fn the_solution_meets_the_kkt_conditions() {
        let n = 3;
        // H = [[4,1,0],[1,3,1],[0,1,2]], g = (-8, -6, -4)
        let h0 = [4.0, 1.0, 0.0, 1.0, 3.0, 1.0, 0.0, 1.0, 2.0];
        let g = [-8.0, -6.0, -4.0];
        let mut rows = SparseRows::new();
        rows.push([(0, -1.0), (1, -1.0), (2, -1.0)]); // u0 + u1 + u2 ≤ 2
        rows.push([(0, -1.0)]); // u0 ≤ 0.5
        rows.push([(1, 1.0), (2, -1.0)]); // u1 ≥ u2
        let b = [-2.0, -0.5, 0.0];
        let mut qp = DualActiveSet::new(n, &rows);
        let mut h = h0;
        let (status, _) = qp.solve(&mut h, &g, &rows, &b, 1e-12, 100);
        assert_eq!(status, QpStatus::Solved);
        let x = qp.solution().to_vec();
        // Multipliers from the active set: H x + g = Σ λ_i n_i, solved by least squares on
        // the active normals (here they are independent).
        let grad: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| h0[i * n + j] * x[j]).sum::<f64>() + g[i])
            .collect();
        let active = qp.active().to_vec();
        assert!(!active.is_empty());
        for (i, b_i) in b.iter().enumerate() {
            let slack = rows.dot(i, &x) - b_i;
            assert!(slack >= -1e-12, "constraint {i} violated by {slack}");
            if active.contains(&i) {
                assert!(slack.abs() < 1e-12, "active {i} has slack {slack}");
            }
        }
        // Solve for λ on the active set with the normal equations.
        let na: Vec<Vec<f64>> = active
            .iter()
            .map(|&i| {
                let mut v = vec![0.0; n];
                for (c, val) in rows.row(i) {
                    v[c] = val;
                }
                v
            })
            .collect();
        let q = na.len();
        let mut m = vec![0.0; q * q];
        let mut rhs = vec![0.0; q];
        for a in 0..q {
            for bb in 0..q {
                m[a * q + bb] = (0..n).map(|c| na[a][c] * na[bb][c]).sum();
            }
            rhs[a] = (0..n).map(|c| na[a][c] * grad[c]).sum();
        }
        assert!(cholesky_in_place(&mut m, q));
        let mut y = rhs.clone();
        for i in 0..q {
            for k in 0..i {
                y[i] -= m[i * q + k] * y[k];
            }
            y[i] /= m[i * q + i];
        }
        for i in (0..q).rev() {
            for k in i + 1..q {
                y[i] -= m[k * q + i] * y[k];
            }
            y[i] /= m[i * q + i];
        }
        for (a, lambda) in y.iter().enumerate() {
            assert!(*lambda >= -1e-12, "multiplier {a}: {lambda}");
        }
        for c in 0..n {
            let combo: f64 = (0..q).map(|a| y[a] * na[a][c]).sum();
            assert!((grad[c] - combo).abs() < 1e-10, "stationarity {c}");
        }
    }

    #[test]
    fn infeasible_and_non_convex_problems_are_reported() {
        let mut rows = SparseRows::new();
        rows.push([(0, 1.0)]); // u ≥ 1
        rows.push([(0, -1.0)]); // u ≤ 0
        let mut qp = DualActiveSet::new(1, &rows);
        let (status, _) = qp.solve(&mut [1.0], &[0.0], &rows, &[1.0, 0.0], 1e-12, 100);
        assert_eq!(status, QpStatus::Infeasible);
        let (status, _) = qp.solve(&mut [-1.0], &[0.0], &rows, &[1.0, 0.0], 1e-12, 100);
        assert_eq!(status, QpStatus::NotConvex);
        let (status, changes) = qp.solve(&mut [1.0], &[-5.0], &rows, &[-9.0, -2.0], 1e-12, 0);
        assert_eq!((status, changes), (QpStatus::MaxIterations, 0));
    }
}
