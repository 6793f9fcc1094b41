//! A dense dual active-set QP solver (Goldfarb–Idnani) for small, strictly convex QPs
//! with a constant Hessian:
//!
//! ```text
//! minimise ½ zᵀ P z + qᵀ z   subject to   A z ≤ b          (P ≻ 0, n variables, m rows)
//! ```
//!
//! Written for the condensed MPC problem (about 11 variables and a few hundred rows),
//! where only `q` and `b` change from one sample to the next. Why not a crate: the Rust
//! `quadprog` crate (0.0.x) is a port of Turlach's GPL-2 quadprog and re-factorises `P`
//! on every call with no warm start; `quadprogpp` binds a C++ library. Neither keeps the
//! factor of a constant Hessian or the previous active set, which is the whole point here.
//!
//! # Method (Goldfarb & Idnani 1983, "A numerically stable dual method for solving
//! strictly convex quadratic programs")
//! Rows are used in the `≥` form `nᵢᵀ z ≥ eᵢ` with `nᵢ = −aᵢ/‖aᵢ‖`, `eᵢ = −bᵢ/‖aᵢ‖`, so a
//! slack `nᵢᵀz − eᵢ` is a distance in `z`. With `P = L Lᵀ` Goldfarb and Idnani keep, for
//! the working set `W` (linearly independent rows, `|W| = k`), `J = L⁻ᵀ Q` with the QR
//! factorisation `L⁻¹ N_W = Q [R; 0]`, `J₁`/`J₂` its first `k` / last `n − k` columns.
//! This solver keeps the range-space part only: `L`, the thin factor `Q₁` (`n × k`,
//! orthonormal columns) and `R` (`k × k`), since `J₁ = L⁻ᵀQ₁` and
//! `J₂J₂ᵀ = L⁻ᵀ(I − Q₁Q₁ᵀ)L⁻¹`. With `mₚ = L⁻¹nₚ` (a forward substitution) for a row `p`,
//! `d₁ = Q₁ᵀmₚ` and `w = mₚ − Q₁d₁` (its part outside the span of `W`):
//!
//! * the minimiser with the rows of `W` as equalities is `z = J₁ R⁻ᵀ e_W − J₂ J₂ᵀ q`
//!   `= L⁻ᵀ(Q₁(a + c) − v)` with `v = L⁻¹q`, `c = Q₁ᵀv`, `a = R⁻ᵀe_W`, and multipliers
//!   `u = R⁻¹ (a + c)` (KKT: `P z + q = N_W u`);
//! * for a violated row `p` the primal direction is `J₂d₂ = L⁻ᵀw` (it moves along the rows
//!   of `W`; its effect on row `p` is `‖w‖²`) and the dual direction `R⁻¹ d₁`;
//! * adding `p` to `W` appends `[d₁; ‖w‖]` to `R` and `w/‖w‖` to `Q₁`; dropping a row is
//!   the Givens re-triangularisation of `R`, applied to the columns of `Q₁`: O(n²) each
//!   (two triangular substitutions and a Gram–Schmidt pass against `k` columns), never a
//!   refactorisation. A new `P` needs its Cholesky factor only: the working set is added
//!   back by the same O(n²) steps, where the full `J` would cost the O(n³) inverse `L⁻ᵀ`
//!   and `n − k` Givens rotations of `J` per row.
//!
//! Each iteration takes the most violated row (largest distance) and steps until it is
//! satisfied (full step: the row joins `W`) or a multiplier of `W` reaches zero (partial
//! step: that row leaves `W`). The dual objective grows monotonically; the QP is
//! infeasible when a violated row can be neither reached (its normal is a combination of
//! the rows of `W`) nor freed by dropping one.
//!
//! # Warm start
//! `Q₁` and `R` depend only on the working set, not on `q` or `b`: [`DualActiveSetQp::solve`]
//! with `warm_start` keeps the previous working set and its factors, computes the
//! equality-constrained minimiser for the new `q`, `b` and drops rows with negative
//! multipliers until all are ≥ 0: that pair is optimal for the QP restricted to `W`, the
//! point the dual method starts from. Every successful solve ends by rebuilding the
//! factors of the final active set in ascending row order and recomputing `z` from them
//! (O(k n²)): the answer depends on the active set and the data only, never on the path
//! or on earlier solves, and no rounding accumulates from sample to sample. Between two MPC samples
//! the active set rarely changes, so most samples need zero or one iteration.

use multiversion::multiversion;
use nalgebra::DMatrix;

/// Outcome class of one solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActiveSetStatus {
    /// KKT point found: every row satisfied to the feasibility tolerance, multipliers ≥ 0.
    Solved,
    /// No point satisfies all rows (a violated row is dependent on the working set and no
    /// working-set row can be dropped).
    PrimalInfeasible,
    /// Iteration limit reached.
    MaxIterations,
    /// Non-finite data or a numerically zero pivot.
    NumericalError,
}

/// Feasibility tolerance on a row's distance `nᵢᵀz − eᵢ` (units of `z`), relative to
/// `max(1, |eᵢ|)`.
const FEASIBILITY_TOLERANCE: f64 = 1e-10;
/// A row whose component outside the span of the working set is below this fraction of
/// its length (in the metric of `P`) counts as linearly dependent.
const DEPENDENCE_TOLERANCE: f64 = 1e-11;

/// Rows per panel of [`Panels`]: the running sums of eight rows stay in registers,
/// enough independent additions to hide the latency of each.
const PANEL_ROWS: usize = 8;

/// Solver for a fixed `P` and constraint matrix `A`; per solve only `q` and `b` change.
#[derive(Debug, Clone)]
pub struct DualActiveSetQp {
    n: usize,
    m: usize,
    /// The normalised rows `nᵢ = −aᵢ/‖aᵢ‖` by their nonzero components (row `i`'s at
    /// `support_rows[i] .. support_rows[i + 1]`: component indices ascending and
    /// values): the MPC's rows are sparse (a rate bound one nonzero, an input bound one
    /// per move up to its own; 3.4k of the 25.6k entries of the tracking tuning's 320
    /// rows), and every product with a row needs only these.
    support: Vec<usize>,
    support_values: Vec<f64>,
    support_rows: Vec<usize>,
    /// The same rows in panels ([`Panels`]).
    panels: Panels,
    /// Scratch of [`DualActiveSetQp::fill_panels`]: per component, its entry in the panel
    /// being filled (`usize::MAX`: unused by the panel's rows).
    panel_slot: Vec<usize>,
    /// `1/‖aᵢ‖`, 0 for a zero row (a constant constraint `0 ≤ bᵢ`).
    inv_norm: Vec<f64>,
    /// [`FEASIBILITY_TOLERANCE`] per row, +∞ for a zero row: the violation bound
    /// `−tolᵢ · max(1, |eᵢ|)` is then −∞ (never violated) with no branch per row.
    row_tolerance: Vec<f64>,
    /// The zero rows (constant constraints `0 ≤ bᵢ`, checked on their own in `solve`).
    zero_rows: Vec<usize>,
    /// The Cholesky factor of `P`.
    factor: Factor,
    /// `Q₁`: its first `k` columns an orthonormal basis of `L⁻¹N_W` (module
    /// documentation).
    basis: DMatrix<f64>,
    /// `R` of `L⁻¹N_W = Q₁R` (upper triangle of the leading `k × k`).
    r: DMatrix<f64>,
    /// Working set, in the order the rows were added (the columns of `R`).
    working: Vec<usize>,
    in_working: Vec<bool>,
    /// Multipliers of the working-set rows (normalised rows), same order.
    multipliers: Vec<f64>,
    z: Vec<f64>,
    /// `eᵢ`, padded with zeros to whole panels.
    e: Vec<f64>,
    /// A row is violated when its slack is below this: `−tol · max(1, |eᵢ|)`, −∞ for a
    /// zero row and the padding (never violated; zero rows are checked in `solve`).
    /// Padded like `e`.
    violation_bound: Vec<f64>,
    /// `d₁ = Q₁ᵀmₚ` of the row last projected ([`DualActiveSetQp::project_row`]; read by
    /// the next step or `add_to_working`), and `c = Q₁ᵀL⁻¹q` inside
    /// [`DualActiveSetQp::equality_point`].
    d: Vec<f64>,
    /// Its `w = mₚ − Q₁d₁`.
    residual: Vec<f64>,
    step: Vec<f64>,
    dual_step: Vec<f64>,
    /// `v = L⁻¹q` of [`DualActiveSetQp::equality_point`].
    transformed_q: Vec<f64>,
    /// Slack `nᵢᵀz − eᵢ` of every row (scratch of [`DualActiveSetQp::most_violated`]),
    /// padded like `e`.
    slacks: Vec<f64>,
    /// `Q₁`, `R`, `z` and the multipliers are what [`DualActiveSetQp::canonicalise`] would
    /// rebuild for the current working set (true after it and for the empty set; false
    /// after any row is added or dropped): a solve that ends with zero iterations then
    /// skips the rebuild, since it would reproduce the same bits.
    canonical: bool,
    /// The working set before a refactorisation, re-added after it (scratch of
    /// [`DualActiveSetQp::refactor`], capacity `n`).
    previous_working: Vec<usize>,
    max_iter: u32,
}

/// Rotation `(c, s)` with `[c s; −s c] [a; b] = [h; 0]`, and `h`. (Plain `√(a² + b²)`:
/// entries beyond 1e154 overflow to a non-finite solution, which `solve` reports.)
fn givens(a: f64, b: f64) -> (f64, f64, f64) {
    let h = (a * a + b * b).sqrt();
    if h == 0.0 {
        (1.0, 0.0, 0.0)
    } else {
        (a / h, b / h, h)
    }
}

/// [`DualActiveSetQp::row_tolerance`] and [`DualActiveSetQp::zero_rows`] from `1/‖aᵢ‖`
/// (in place: no allocation once `zero_rows` has the capacity).
fn fill_row_tolerances(inv_norm: &[f64], tolerance: &mut [f64], zero_rows: &mut Vec<usize>) {
    zero_rows.clear();
    for (i, (&inv, tol)) in inv_norm.iter().zip(tolerance.iter_mut()).enumerate() {
        *tol = if inv == 0.0 {
            zero_rows.push(i);
            f64::INFINITY
        } else {
            FEASIBILITY_TOLERANCE
        };
    }
}

/// True when every entry is finite: `Σ 0·vᵢ` is zero exactly then (an infinity or a
/// NaN makes it NaN), summed in four lanes ([`lane_sum`]) so that it vectorises.
fn all_finite(v: &[f64]) -> bool {
    lane_sum(v, v, |x, _| 0.0 * x) == 0.0
}

/// Columns `c1 < c2` of `m` ← `(c·m₁ + s·m₂, −s·m₁ + c·m₂)` (`m` column-major).
#[multiversion(targets("x86_64+avx2"))]
fn rotate_columns(m: &mut DMatrix<f64>, c1: usize, c2: usize, c: f64, s: f64) {
    debug_assert!(c1 < c2);
    let n = m.nrows();
    let (left, right) = m.as_mut_slice().split_at_mut(c2 * n);
    let x_col = &mut left[c1 * n..c1 * n + n];
    for (x, y) in x_col.iter_mut().zip(right[..n].iter_mut()) {
        let (a, b) = (*x, *y);
        *x = c * a + s * b;
        *y = -s * a + c * b;
    }
}

impl DualActiveSetQp {
    /// Factorise `P` (`n × n`, symmetric positive definite) for the rows of `A` (`m × n`).
    /// `None` when `P` is not numerically positive definite or not finite.
    pub fn new(p: &DMatrix<f64>, a: &DMatrix<f64>, max_iter: u32) -> Option<Self> {
        let n = p.nrows();
        if p.ncols() != n || a.ncols() != n {
            return None;
        }
        let m = a.nrows();
        let padded = m.div_ceil(PANEL_ROWS) * PANEL_ROWS;
        let mut qp = DualActiveSetQp {
            n,
            m,
            support: Vec::new(),
            support_values: Vec::new(),
            support_rows: vec![0; m + 1],
            panels: Panels {
                components: Vec::new(),
                values: Vec::new(),
                starts: vec![0; m.div_ceil(PANEL_ROWS) + 1],
            },
            panel_slot: vec![usize::MAX; n],
            inv_norm: vec![0.0; m],
            row_tolerance: vec![0.0; m],
            zero_rows: Vec::with_capacity(m),
            factor: Factor {
                l: DMatrix::zeros(n, n),
                inverse_pivots: vec![0.0; n],
            },
            basis: DMatrix::zeros(n, n),
            r: DMatrix::zeros(n, n),
            working: Vec::with_capacity(n),
            in_working: vec![false; m],
            multipliers: Vec::with_capacity(n),
            z: vec![0.0; n],
            e: vec![0.0; padded],
            violation_bound: vec![f64::NEG_INFINITY; padded],
            d: vec![0.0; n],
            residual: vec![0.0; n],
            step: vec![0.0; n],
            dual_step: vec![0.0; n],
            transformed_q: vec![0.0; n],
            slacks: vec![0.0; padded],
            canonical: true,
            previous_working: Vec::with_capacity(n),
            max_iter,
        };
        qp.refactor(p, Some(a), None).then_some(qp)
    }

    /// The minimiser of the last successful solve.
    pub fn solution(&self) -> &[f64] {
        &self.z
    }

    /// Rows of `A` in the working set at the end of the last solve (active at the optimum
    /// after a successful one).
    pub fn working_set(&self) -> &[usize] {
        &self.working
    }

    /// Forget the working set (the next solve starts cold even with `warm_start`).
    pub fn clear_working_set(&mut self) {
        for &i in &self.working {
            self.in_working[i] = false;
        }
        self.working.clear();
        self.multipliers.clear();
        self.canonical = true;
    }

    /// Solve for `q` (length `n`) and `b` (length `m`); returns the status and the number
    /// of iterations (rows added or dropped after the start point).
    pub fn solve(&mut self, q: &[f64], b: &[f64], warm_start: bool) -> (ActiveSetStatus, u32) {
        assert_eq!(q.len(), self.n, "q length");
        assert_eq!(b.len(), self.m, "b length");
        if !(all_finite(q) && all_finite(b)) {
            self.clear_working_set();
            return (ActiveSetStatus::NumericalError, 0);
        }
        for (((e, bound), &bi), (&inv, &tol)) in self
            .e
            .iter_mut()
            .zip(&mut self.violation_bound)
            .zip(b)
            .zip(self.inv_norm.iter().zip(&self.row_tolerance))
        {
            *e = -bi * inv;
            *bound = -tol * e.abs().max(1.0);
        }
        // A zero row is the constant constraint 0 ≤ bᵢ.
        let constant_row_violated = self
            .zero_rows
            .iter()
            .any(|&i| b[i] < -FEASIBILITY_TOLERANCE * b[i].abs().max(1.0));
        if constant_row_violated {
            self.clear_working_set();
            return (ActiveSetStatus::PrimalInfeasible, 0);
        }
        // `Q₁` and `R` depend on the working set only (A and P are fixed): a warm start
        // keeps them as the last solve left them.
        if !warm_start {
            self.clear_working_set();
        }
        // Equality-constrained start point; drop rows with negative multipliers.
        loop {
            self.equality_point(q);
            let most_negative = self
                .multipliers
                .iter()
                .enumerate()
                .filter(|(_, u)| **u < 0.0)
                .min_by(|a, b| a.1.total_cmp(b.1))
                .map(|(k, _)| k);
            match most_negative {
                Some(k) => self.drop_from_working(k),
                None => break,
            }
        }
        let status = self.dual_iterations();
        if status.0 == ActiveSetStatus::Solved && !self.canonical {
            self.canonicalise(q);
        }
        if status.0 == ActiveSetStatus::Solved && self.z.iter().any(|v| !v.is_finite()) {
            self.clear_working_set();
            return (ActiveSetStatus::NumericalError, status.1);
        }
        if status.0 != ActiveSetStatus::Solved {
            self.clear_working_set();
        }
        status
    }

    /// Rebuild `Q₁`, `R` for the final working set in ascending row order and
    /// recompute the minimiser from them: the result is then a function of the active
    /// set and the data alone, not of the path the iterations took (bit-identical
    /// answers to the same QP whatever was solved before; no rounding accumulates in the
    /// factors that the next warm start keeps).
    fn canonicalise(&mut self, q: &[f64]) {
        let mut rows = std::mem::take(&mut self.working);
        rows.sort_unstable();
        for &i in &rows {
            self.in_working[i] = false;
        }
        self.clear_working_set();
        for row in rows {
            if !self.project_row(row).dependent() {
                self.add_to_working(row, 0.0);
            }
        }
        self.equality_point(q);
        self.canonical = true;
    }

    /// Project `row` on the working set: its image `mₚ = L⁻¹nₚ` (a forward substitution
    /// from its first nonzero component), `d₁ = Q₁ᵀmₚ` into `d[..k]` and `w = mₚ − Q₁d₁`
    /// into `residual` (Gram–Schmidt against the columns of `Q₁`, [`orthogonalise`]: `w`
    /// orthogonal to them to working precision).
    fn project_row(&mut self, row: usize) -> Projection {
        let (n, k) = (self.n, self.working.len());
        let nonzero = self.support_rows[row]..self.support_rows[row + 1];
        let w = &mut self.residual;
        w.fill(0.0);
        for (&i, &v) in self.support[nonzero.clone()]
            .iter()
            .zip(&self.support_values[nonzero.clone()])
        {
            w[i] = v;
        }
        let first = self.support[nonzero].first().copied().unwrap_or(n);
        forward_substitute(&self.factor, w, first);
        orthogonalise(&self.basis.as_slice()[..k * n], w, &mut self.d[..k]);
        let outside = lane_dot(w, w);
        Projection {
            outside,
            total: lane_dot(&self.d[..k], &self.d[..k]) + outside,
        }
    }

    /// Add `row` (just projected by [`DualActiveSetQp::project_row`], independent of the
    /// working set) with multiplier `u`.
    fn add_to_working(&mut self, row: usize, u: f64) {
        let (n, k) = (self.n, self.working.len());
        let norm = lane_dot(&self.residual, &self.residual).sqrt();
        for i in 0..k {
            self.r[(i, k)] = self.d[i];
        }
        self.r[(k, k)] = norm;
        for (q, w) in self.basis.as_mut_slice()[k * n..(k + 1) * n]
            .iter_mut()
            .zip(&self.residual)
        {
            *q = w / norm;
        }
        self.working.push(row);
        self.in_working[row] = true;
        self.multipliers.push(u);
        self.canonical = false;
    }

    /// Drop the working-set row at position `pos`, re-triangularising `R`.
    fn drop_from_working(&mut self, pos: usize) {
        let k = self.working.len();
        for c in pos..k - 1 {
            for i in 0..=(c + 1) {
                self.r[(i, c)] = self.r[(i, c + 1)];
            }
        }
        for c in pos..k - 1 {
            let (cos, sin, h) = givens(self.r[(c, c)], self.r[(c + 1, c)]);
            self.r[(c, c)] = h;
            self.r[(c + 1, c)] = 0.0;
            for col in (c + 1)..(k - 1) {
                let (x, y) = (self.r[(c, col)], self.r[(c + 1, col)]);
                self.r[(c, col)] = cos * x + sin * y;
                self.r[(c + 1, col)] = -sin * x + cos * y;
            }
            rotate_columns(&mut self.basis, c, c + 1, cos, sin);
        }
        let row = self.working.remove(pos);
        self.in_working[row] = false;
        self.multipliers.remove(pos);
        self.canonical = false;
    }

    /// Minimiser with the working-set rows as equalities, and its multipliers.
    fn equality_point(&mut self, q: &[f64]) {
        let (n, k) = (self.n, self.working.len());
        if k == 0 {
            unconstrained_minimiser(&self.factor, q, &mut self.z);
            return;
        }
        // v = L⁻¹q, c = Q₁ᵀv (kept in `d`).
        let v = &mut self.transformed_q;
        v.copy_from_slice(q);
        forward_substitute(&self.factor, v, 0);
        for (c, column) in self.d[..k]
            .iter_mut()
            .zip(self.basis.as_slice().chunks_exact(n))
        {
            *c = lane_dot(column, v);
        }
        // a = R⁻ᵀ e_W (forward substitution), kept in dual_step.
        for i in 0..k {
            let mut s = self.e[self.working[i]];
            for l in 0..i {
                s -= self.r[(l, i)] * self.dual_step[l];
            }
            self.dual_step[i] = s / self.r[(i, i)];
        }
        // a + c, then z = L⁻ᵀ(Q₁(a + c) − v).
        for i in 0..k {
            self.dual_step[i] += self.d[i];
        }
        for (zi, vi) in self.z.iter_mut().zip(v.iter()) {
            *zi = -vi;
        }
        for (&coefficient, column) in self.dual_step[..k]
            .iter()
            .zip(self.basis.as_slice().chunks_exact(n))
        {
            for (zi, qi) in self.z.iter_mut().zip(column) {
                *zi += coefficient * qi;
            }
        }
        back_substitute(&self.factor, &mut self.z);
        // u = R⁻¹ (a + c) (back substitution).
        for i in (0..k).rev() {
            let mut s = self.dual_step[i];
            for l in (i + 1)..k {
                s -= self.r[(i, l)] * self.multipliers[l];
            }
            self.multipliers[i] = s / self.r[(i, i)];
        }
    }

    /// `nᵢᵀz − eᵢ` over the row's nonzero components in ascending order (the dense sum's
    /// terms without its exact zeros).
    fn slack(&self, row: usize) -> f64 {
        let nonzero = self.support_rows[row]..self.support_rows[row + 1];
        let product = self.support[nonzero.clone()]
            .iter()
            .zip(&self.support_values[nonzero])
            .fold(-0.0, |sum, (&k, &v)| sum + v * self.z[k]);
        product - self.e[row]
    }

    /// Most violated row outside the working set (by distance), if any beyond tolerance.
    /// Every slack is [`DualActiveSetQp::slack`]'s value (the same terms in the same
    /// order, plus exact zeros of the components another row of its panel uses), the
    /// rows of a panel summed side by side ([`Panels`], [`panel_slacks`]) and compared
    /// with their bounds in the same pass. Only when some row is below its bound (at
    /// most one pass per iteration; none in a sample whose working set is still
    /// optimal) is the working set excluded and the most violated row picked.
    fn most_violated(&mut self) -> Option<(usize, f64)> {
        let below = panel_slacks(
            &self.panels,
            &self.z,
            &self.e,
            &self.violation_bound,
            &mut self.slacks,
        );
        if !below {
            return None;
        }
        let mut worst: Option<(usize, f64)> = None;
        for i in 0..self.m {
            if self.in_working[i] || self.inv_norm[i] == 0.0 {
                continue;
            }
            let s = self.slacks[i];
            if s < self.violation_bound[i] && worst.is_none_or(|(_, w)| s < w) {
                worst = Some((i, s));
            }
        }
        worst
    }

    /// The Goldfarb–Idnani iterations from the current (z, working set, multipliers).
    fn dual_iterations(&mut self) -> (ActiveSetStatus, u32) {
        let mut iterations = 0u32;
        loop {
            let Some((p, _)) = self.most_violated() else {
                return (ActiveSetStatus::Solved, iterations);
            };
            let mut u_p = 0.0;
            loop {
                if iterations >= self.max_iter {
                    return (ActiveSetStatus::MaxIterations, iterations);
                }
                iterations += 1;
                let projection = self.project_row(p);
                let k = self.working.len();
                // Primal direction J₂d₂ = L⁻ᵀw and its effect on row p (‖w‖²).
                let dependent = projection.dependent();
                let curvature = projection.outside;
                if !dependent {
                    self.step.copy_from_slice(&self.residual);
                    back_substitute(&self.factor, &mut self.step);
                }
                // Dual direction R⁻¹ d₁.
                for i in (0..k).rev() {
                    let mut s = self.d[i];
                    for l in (i + 1)..k {
                        s -= self.r[(i, l)] * self.dual_step[l];
                    }
                    self.dual_step[i] = s / self.r[(i, i)];
                }
                // Partial step: the first working-set multiplier to reach zero.
                let mut partial = f64::INFINITY;
                let mut leaving = None;
                for i in 0..k {
                    let r = self.dual_step[i];
                    if r > 0.0 {
                        let t = self.multipliers[i] / r;
                        if t < partial {
                            partial = t;
                            leaving = Some(i);
                        }
                    }
                }
                let full = if dependent {
                    f64::INFINITY
                } else {
                    -self.slack(p) / curvature
                };
                if !(full.is_finite() || partial.is_finite()) {
                    return (ActiveSetStatus::PrimalInfeasible, iterations);
                }
                if full.is_nan() || partial.is_nan() {
                    return (ActiveSetStatus::NumericalError, iterations);
                }
                let t = full.min(partial).max(0.0);
                if !dependent {
                    for (zi, si) in self.z.iter_mut().zip(&self.step) {
                        *zi += t * si;
                    }
                }
                for i in 0..k {
                    self.multipliers[i] -= t * self.dual_step[i];
                }
                u_p += t;
                if full <= partial {
                    // Row p is satisfied with equality: it joins the working set.
                    self.add_to_working(p, u_p);
                    break;
                }
                let Some(leave) = leaving else {
                    return (ActiveSetStatus::NumericalError, iterations);
                };
                self.multipliers[leave] = 0.0;
                self.drop_from_working(leave);
            }
        }
    }
}

/// `m` (`n × n`, column-major) ← the Cholesky factor `L` of `sign·source + shift·I`
/// (`source` symmetric, only its lower triangle read; `L` in the lower triangle of `m`,
/// whose strict upper triangle is left as it was). Left-looking, four columns at a
/// time: the block's columns of `source` are read when the factorisation reaches them
/// (a matrix that fails early costs little), updated by the factor's columns before
/// the block in register tiles of rows × the block's columns ([`update_tile`]), then
/// column by column within the block. Every entry takes its updates in ascending order
/// of the factor's columns, each a fused multiply-add (`mul_add`: one rounding each,
/// the same bits with or without the FMA instruction), whatever the tiling. False when
/// the matrix is not numerically positive definite or not finite.
#[multiversion(targets("x86_64+avx2+fma"))]
pub(crate) fn cholesky_factor(
    source: &[f64],
    sign: f64,
    shift: f64,
    m: &mut [f64],
    n: usize,
) -> bool {
    debug_assert_eq!(m.len(), n * n);
    debug_assert_eq!(source.len(), n * n);
    for j0 in (0..n).step_by(BLOCK_COLUMNS) {
        let width = (n - j0).min(BLOCK_COLUMNS);
        for j in j0..j0 + width {
            for (x, v) in m[j * n + j..(j + 1) * n]
                .iter_mut()
                .zip(&source[j * n + j..(j + 1) * n])
            {
                *x = sign * v;
            }
            m[j * n + j] += shift;
        }
        match width {
            4 => update_block::<4>(m, n, j0),
            3 => update_block::<3>(m, n, j0),
            2 => update_block::<2>(m, n, j0),
            _ => update_block::<1>(m, n, j0),
        }
        for j in j0..j0 + width {
            let (done, rest) = m.split_at_mut(j * n);
            let col = &mut rest[j..n];
            for k in j0..j {
                let f = &done[k * n + j..k * n + n];
                let l = -f[0];
                for (x, a) in col.iter_mut().zip(f) {
                    *x = l.mul_add(*a, *x);
                }
            }
            let d = col[0];
            // `!(d > 0)` also catches NaN.
            if !(d > 0.0 && d.is_finite()) {
                return false;
            }
            // The column below the pivot scaled by its reciprocal (as LAPACK's `dpotf2`):
            // one division a column instead of one an entry.
            let pivot = d.sqrt();
            let inverse = 1.0 / pivot;
            col[0] = pivot;
            for x in col[1..].iter_mut() {
                *x *= inverse;
            }
        }
    }
    true
}

/// Columns of the factor [`cholesky_factor`] forms together.
const BLOCK_COLUMNS: usize = 4;

/// The updates of the block of `C` columns from `j0` on (rows `j0 … n`) by the factor's
/// columns `0 … j0`: the block's own `C` rows (their entries above the diagonal left
/// alone), then tiles of eight, four, two and one rows.
#[inline(always)] // into the FMA copy of `cholesky_factor`
fn update_block<const C: usize>(m: &mut [f64], n: usize, j0: usize) {
    let (done, block) = m.split_at_mut(j0 * n);
    update_tile::<C, C, true>(done, block, n, j0, j0);
    let mut i0 = j0 + C;
    while n - i0 >= 8 {
        update_tile::<8, C, false>(done, block, n, j0, i0);
        i0 += 8;
    }
    if n - i0 >= 4 {
        update_tile::<4, C, false>(done, block, n, j0, i0);
        i0 += 4;
    }
    if n - i0 >= 2 {
        update_tile::<2, C, false>(done, block, n, j0, i0);
        i0 += 2;
    }
    if i0 < n {
        update_tile::<1, C, false>(done, block, n, j0, i0);
    }
}

/// Rows `i0 … i0 + R` of the block's `C` columns (`block`, from column `j0` on) ←
/// `x_ij − Σ_k l_jk l_ik` over the factor's columns `k < j0` (`done`), in ascending `k`,
/// the `R × C` entries in registers; with `DIAGONAL`, entries above the diagonal are
/// neither read nor written.
#[inline(always)] // into the FMA copy of `cholesky_factor`
fn update_tile<const R: usize, const C: usize, const DIAGONAL: bool>(
    done: &[f64],
    block: &mut [f64],
    n: usize,
    j0: usize,
    i0: usize,
) {
    // (Lets the compiler drop the bounds checks in the loops.)
    assert!(i0 + R <= n && j0 + C <= n && block.len() >= C * n);
    let kept = |r: usize, c: usize| !DIAGONAL || i0 + r >= j0 + c;
    let mut acc = [[0.0; R]; C];
    for (c, column) in acc.iter_mut().enumerate() {
        let source = &block[c * n + i0..c * n + i0 + R];
        for (r, x) in column.iter_mut().enumerate() {
            if kept(r, c) {
                *x = source[r];
            }
        }
    }
    for factor in done.chunks_exact(n) {
        let rows: [f64; R] = factor[i0..i0 + R].try_into().expect("R rows");
        let heads: [f64; C] = factor[j0..j0 + C].try_into().expect("C columns");
        for c in 0..C {
            let l = -heads[c];
            let column = &mut acc[c];
            for r in 0..R {
                column[r] = l.mul_add(rows[r], column[r]);
            }
        }
    }
    for (c, column) in acc.iter().enumerate() {
        let target = &mut block[c * n + i0..c * n + i0 + R];
        for (r, &x) in column.iter().enumerate() {
            if kept(r, c) {
                target[r] = x;
            }
        }
    }
}

/// The Cholesky factor `L` of `P = L Lᵀ` (lower triangle of `l`) and the reciprocals
/// `1/Lₖₖ` of its pivots: the substitutions multiply by these (a division's latency on
/// every step of their dependent chains otherwise).
#[derive(Debug, Clone)]
struct Factor {
    l: DMatrix<f64>,
    inverse_pivots: Vec<f64>,
}

impl Factor {
    /// `L` of `p` (same order) and its reciprocal pivots. False when `p` is not
    /// numerically positive definite or a pivot's reciprocal overflows (every
    /// substitution would be infinite).
    fn factorise(&mut self, p: &[f64]) -> bool {
        let n = self.l.nrows();
        if !cholesky_factor(p, 1.0, 0.0, self.l.as_mut_slice(), n) {
            return false;
        }
        for (k, inverse) in self.inverse_pivots.iter_mut().enumerate() {
            *inverse = 1.0 / self.l[(k, k)];
        }
        all_finite(&self.inverse_pivots)
    }
}

/// `z = −P⁻¹ q = −L⁻ᵀ (L⁻¹ q)` for the factor `L`.
fn unconstrained_minimiser(factor: &Factor, q: &[f64], z: &mut [f64]) {
    z.copy_from_slice(q);
    forward_substitute(factor, z, 0);
    back_substitute(factor, z);
    z.iter_mut().for_each(|v| *v = -*v);
}

/// `x ← L⁻¹x` for the factor `L` (column-major) and an `x` whose entries before `first`
/// are zero (they stay zero): by columns, an axpy on each contiguous column.
#[multiversion(targets("x86_64+avx2"))]
fn forward_substitute(factor: &Factor, x: &mut [f64], first: usize) {
    let n = factor.l.nrows();
    let (l, inverse) = (factor.l.as_slice(), &factor.inverse_pivots);
    for k in first..n {
        let column = &l[k * n + k..k * n + n];
        let xk = x[k] * inverse[k];
        x[k] = xk;
        for (xi, lik) in x[k + 1..].iter_mut().zip(&column[1..]) {
            *xi -= lik * xk;
        }
    }
}

/// The constraint rows in panels of [`PANEL_ROWS`] (the last padded with zero rows), by
/// the components some row of the panel uses: panel `p`'s components are
/// `components[starts[p] .. starts[p + 1]]` (ascending), entry `c` of that range holding
/// the panel's rows' values of its component at `values[c·PANEL_ROWS ..][..PANEL_ROWS]`.
/// All slacks are then one pass with each panel's sums side by side in registers, over
/// the nonzero columns only (an MPC's panel of one move's bounds uses the moves up to
/// its own; a soft output row, dense, all).
#[derive(Debug, Clone)]
struct Panels {
    components: Vec<usize>,
    values: Vec<f64>,
    starts: Vec<usize>,
}

/// Every row's slack `A z − e` into `slacks`, the rows of a panel summed side by side
/// (each in ascending order of its components), and whether some row is below its
/// `bound`. Compiled for AVX2 as well, chosen at run time: the same operations in the
/// same order on wider registers, so the same bits.
#[multiversion(targets("x86_64+avx2"))]
fn panel_slacks(panels: &Panels, z: &[f64], e: &[f64], bound: &[f64], slacks: &mut [f64]) -> bool {
    // One flag per lane (compare-and-or over whole lanes vectorises).
    let mut below = [false; PANEL_ROWS];
    for (p, range) in panels.starts.windows(2).enumerate() {
        let mut sums = [-0.0f64; PANEL_ROWS];
        let components = &panels.components[range[0]..range[1]];
        let values = &panels.values[range[0] * PANEL_ROWS..range[1] * PANEL_ROWS];
        for (&k, column) in components.iter().zip(values.chunks_exact(PANEL_ROWS)) {
            let column: &[f64; PANEL_ROWS] = column.try_into().expect("whole panel");
            let zk = z[k];
            for l in 0..PANEL_ROWS {
                sums[l] += column[l] * zk;
            }
        }
        let rows = p * PANEL_ROWS..(p + 1) * PANEL_ROWS;
        let slacks: &mut [f64; PANEL_ROWS] =
            (&mut slacks[rows.clone()]).try_into().expect("whole panel");
        let e: &[f64; PANEL_ROWS] = e[rows.clone()].try_into().expect("whole panel");
        let bound: &[f64; PANEL_ROWS] = bound[rows].try_into().expect("whole panel");
        for l in 0..PANEL_ROWS {
            slacks[l] = sums[l] - e[l];
            below[l] |= slacks[l] < bound[l];
        }
    }
    below.iter().any(|&b| b)
}

/// `x ← L⁻ᵀx` for the factor `L` (column-major): back substitution by dot products with
/// the same contiguous columns, in four lanes ([`lane_dot`]: one long chain of dependent
/// additions per entry would bound the substitution by the adder's latency).
#[multiversion(targets("x86_64+avx2"))]
fn back_substitute(factor: &Factor, x: &mut [f64]) {
    let n = factor.l.nrows();
    let (l, inverse) = (factor.l.as_slice(), &factor.inverse_pivots);
    for k in (0..n).rev() {
        let column = &l[k * n + k..k * n + n];
        let below = lane_dot(&x[k + 1..], &column[1..]);
        x[k] = (x[k] - below) * inverse[k];
    }
}

/// `Σ aᵢ bᵢ` in four lanes ([`lane_sum`]).
#[inline(always)] // into the callers' AVX2 copies
pub(crate) fn lane_dot(a: &[f64], b: &[f64]) -> f64 {
    lane_sum(a, b, |x, y| x * y)
}

/// `Σ term(aᵢ, bᵢ)` in four lanes (`i mod 4`, each in ascending order), then the lanes
/// summed: independent additions the CPU overlaps and vectorises, in one fixed order.
#[inline(always)] // into the callers' AVX2 copies
pub(crate) fn lane_sum(a: &[f64], b: &[f64], term: impl Fn(f64, f64) -> f64) -> f64 {
    let mut lanes = [0.0f64; 4];
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (a4.remainder(), b4.remainder());
    for (x, y) in a4.zip(b4) {
        for l in 0..4 {
            lanes[l] += term(x[l], y[l]);
        }
    }
    for (l, (x, y)) in ra.iter().zip(rb).enumerate() {
        lanes[l] += term(*x, *y);
    }
    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3])
}

/// `w ← w − Q d` with `d = Qᵀw` for the orthonormal columns `Q` (`basis`, column-major,
/// `d.len()` columns of `w.len()`): modified Gram–Schmidt, and a second pass when the
/// first removed more than half of `‖w‖²` (Kahan and Parlett's "twice is enough": the
/// rounding of a pass is then no longer small against what it leaves; `d` the sum of
/// both passes).
#[multiversion(targets("x86_64+avx2"))]
fn orthogonalise(basis: &[f64], w: &mut [f64], d: &mut [f64]) {
    d.fill(0.0);
    if d.is_empty() {
        return;
    }
    let mut before = lane_dot(w, w);
    for _ in 0..2 {
        for (d, q) in d.iter_mut().zip(basis.chunks_exact(w.len())) {
            let coefficient = lane_dot(q, w);
            *d += coefficient;
            for (wi, qi) in w.iter_mut().zip(q) {
                *wi -= coefficient * qi;
            }
        }
        let after = lane_dot(w, w);
        if after > 0.5 * before {
            return;
        }
        before = after;
    }
}

/// A row's part outside the span of the working set ([`DualActiveSetQp::project_row`]):
/// `‖w‖²` and `‖mₚ‖² = ‖d₁‖² + ‖w‖²`.
#[derive(Debug, Clone, Copy)]
struct Projection {
    outside: f64,
    total: f64,
}

impl Projection {
    /// Is the row (numerically) in the span of the working set?
    fn dependent(self) -> bool {
        self.outside <= DEPENDENCE_TOLERANCE * DEPENDENCE_TOLERANCE * self.total
    }
}

impl DualActiveSetQp {
    /// The [`Panels`] from the rows' nonzero components (no allocation once the buffers
    /// have grown: rebuilt whenever `A` changes).
    fn fill_panels(&mut self) {
        self.panels.components.clear();
        self.panels.values.clear();
        for p in 0..self.panels.starts.len() - 1 {
            let rows = p * PANEL_ROWS..((p + 1) * PANEL_ROWS).min(self.m);
            let support = |i: usize| self.support_rows[i]..self.support_rows[i + 1];
            // The components the panel's rows use, ascending, and where each goes.
            self.panel_slot.fill(usize::MAX);
            for i in rows.clone() {
                for &k in &self.support[support(i)] {
                    self.panel_slot[k] = 0;
                }
            }
            let start = self.panels.components.len();
            for (k, slot) in self.panel_slot.iter_mut().enumerate() {
                if *slot != usize::MAX {
                    *slot = self.panels.components.len();
                    self.panels.components.push(k);
                }
            }
            self.panels
                .values
                .resize(self.panels.components.len() * PANEL_ROWS, 0.0);
            for (l, i) in rows.enumerate() {
                for (&k, &v) in self.support[support(i)]
                    .iter()
                    .zip(&self.support_values[support(i)])
                {
                    self.panels.values[self.panel_slot[k] * PANEL_ROWS + l] = v;
                }
            }
            debug_assert!(self.panels.components[start..]
                .windows(2)
                .all(|w| w[0] < w[1]));
            self.panels.starts[p + 1] = self.panels.components.len();
        }
    }

    /// Refactorise for a new Hessian `P` (same size) and, when given, new rows `A` (same
    /// shape), reusing every buffer: the same solver as [`DualActiveSetQp::new`] on the
    /// new data (which builds through this function). The working set
    /// is kept: its rows are added again, in ascending order, to the factors of the new
    /// `P` (skipping a row the others now span), so that a warm-started solve starts from
    /// the last sample's active set instead of from nothing (one O(n²) update per row
    /// instead of a pass over all rows to find each again). Used by the time-varying
    /// prediction of the scheduled [`crate::Mpc`], whose Hessian changes every sample.
    /// False (the solver is then unusable until a successful refactorisation, its working
    /// set empty) when `P` is not numerically positive definite or the data not finite.
    ///
    /// With `start` (rows of the QP, ascending) the working set starts as those rows
    /// instead: e.g. another solver's last active set, of a QP on the same rows. The
    /// start changes the path only: the answer is a function of the active set found.
    pub(crate) fn refactor(
        &mut self,
        p: &DMatrix<f64>,
        a: Option<&DMatrix<f64>>,
        start: Option<&[usize]>,
    ) -> bool {
        let n = self.n;
        assert_eq!(p.shape(), (n, n), "P shape");
        self.previous_working.clear();
        match start {
            Some(rows) => {
                debug_assert!(
                    rows.windows(2).all(|w| w[0] < w[1]) && rows.iter().all(|&r| r < self.m)
                );
                self.previous_working.extend_from_slice(rows);
            }
            None => {
                self.previous_working.extend_from_slice(&self.working);
                self.previous_working.sort_unstable();
            }
        }
        self.clear_working_set();
        if let Some(a) = a {
            assert_eq!(a.shape(), (self.m, n), "A shape");
            if a.iter().any(|v| !v.is_finite()) {
                return false;
            }
            self.support.clear();
            self.support_values.clear();
            for i in 0..self.m {
                let norm = a.row(i).norm();
                self.inv_norm[i] = if norm > 0.0 { 1.0 / norm } else { 0.0 };
                for k in 0..n {
                    let normal = if norm > 0.0 { -a[(i, k)] / norm } else { 0.0 };
                    if normal != 0.0 {
                        self.support.push(k);
                        self.support_values.push(normal);
                    }
                }
                self.support_rows[i + 1] = self.support.len();
            }
            self.fill_panels();
            fill_row_tolerances(&self.inv_norm, &mut self.row_tolerance, &mut self.zero_rows);
        }
        if !all_finite(p.as_slice()) {
            return false;
        }
        if !self.factor.factorise(p.as_slice()) {
            return false;
        }
        for k in 0..self.previous_working.len() {
            let row = self.previous_working[k];
            if !self.project_row(row).dependent() {
                self.add_to_working(row, 0.0);
            }
        }
        // Ascending order, as `canonicalise` adds them.
        self.canonical = true;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_finite_finds_every_infinity_and_nan() {
        assert!(all_finite(&[]));
        assert!(all_finite(&[
            f64::MAX,
            -f64::MAX,
            -0.0,
            f64::MIN_POSITIVE,
            1.0
        ]));
        for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            for len in 1..9 {
                for at in 0..len {
                    let mut v = vec![1.5; len];
                    v[at] = bad;
                    assert!(!all_finite(&v), "{bad} at {at} of {len}");
                }
            }
        }
    }

    /// The factor column by column, each entry's updates one at a time in ascending
    /// order (the definition the tiled [`cholesky_factor`] keeps bit for bit).
    fn cholesky_by_columns(source: &[f64], sign: f64, shift: f64, n: usize) -> Option<Vec<f64>> {
        let mut m = vec![0.0f64; n * n];
        for j in 0..n {
            for i in j..n {
                let mut x = sign * source[j * n + i];
                if i == j {
                    x += shift;
                }
                for k in 0..j {
                    x = (-m[k * n + j]).mul_add(m[k * n + i], x);
                }
                m[j * n + i] = x;
            }
            let d = m[j * n + j];
            if !(d > 0.0 && d.is_finite()) {
                return None;
            }
            let pivot = d.sqrt();
            m[j * n + j] = pivot;
            for i in j + 1..n {
                m[j * n + i] *= 1.0 / pivot;
            }
        }
        Some(m)
    }

    #[test]
    fn tiled_cholesky_is_the_column_by_column_factor_bit_for_bit() {
        // Orders around the tiles' widths (4 columns; 8, 4, 2, 1 rows), the paper's 81,
        // and a shifted matrix that fails part way.
        let mut rng = twolink_testkit::Rng::new(0x9e37_79b9_7f4a_7c15);
        for n in [1, 2, 3, 4, 5, 7, 8, 9, 12, 13, 17, 30, 81] {
            let g: Vec<f64> = (0..n * n).map(|_| rng.uniform(-0.5, 0.5)).collect();
            // GᵀG + I/2: symmetric positive definite, full in both triangles.
            let source: Vec<f64> = (0..n * n)
                .map(|e| {
                    let (i, j) = (e % n, e / n);
                    let dot: f64 = (0..n).map(|k| g[i * n + k] * g[j * n + k]).sum();
                    dot + if i == j { 0.5 } else { 0.0 }
                })
                .collect();
            for (sign, shift) in [(1.0, 0.0), (2.0, 0.25), (1.0, -0.6 * n as f64)] {
                let want = cholesky_by_columns(&source, sign, shift, n);
                let mut m = vec![7.0; n * n];
                let ok = cholesky_factor(&source, sign, shift, &mut m, n);
                assert_eq!(ok, want.is_some(), "n {n}, shift {shift}");
                let Some(want) = want else { continue };
                for j in 0..n {
                    for i in 0..n {
                        let got = m[j * n + i];
                        if i >= j {
                            assert_eq!(
                                got.to_bits(),
                                want[j * n + i].to_bits(),
                                "n {n} ({i}, {j})"
                            );
                        } else {
                            assert_eq!(got, 7.0, "strict upper triangle left as it was");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn box_constrained_quadratic() {
        // min ½‖z‖² − (3, −2)ᵀ z  s.t. z ≤ 1, −z ≤ 1 elementwise: z = (1, −1).
        let p = DMatrix::identity(2, 2);
        let a = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, -1.0]);
        let mut qp = DualActiveSetQp::new(&p, &a, 50).unwrap();
        let (status, _) = qp.solve(&[-3.0, 2.0], &[1.0; 4], false);
        assert_eq!(status, ActiveSetStatus::Solved);
        assert!((qp.solution()[0] - 1.0).abs() < 1e-14);
        assert!((qp.solution()[1] + 1.0).abs() < 1e-14);
        // Warm start from that working set: no iteration needed.
        let (status, iterations) = qp.solve(&[-3.0, 2.0], &[1.0; 4], true);
        assert_eq!((status, iterations), (ActiveSetStatus::Solved, 0));
    }

    #[test]
    fn contradictory_rows_are_infeasible() {
        // z ≤ −1 and −z ≤ −1 (z ≥ 1).
        let p = DMatrix::identity(1, 1);
        let a = DMatrix::from_row_slice(2, 1, &[1.0, -1.0]);
        let mut qp = DualActiveSetQp::new(&p, &a, 50).unwrap();
        let (status, _) = qp.solve(&[0.0], &[-1.0, -1.0], false);
        assert_eq!(status, ActiveSetStatus::PrimalInfeasible);
    }
}
