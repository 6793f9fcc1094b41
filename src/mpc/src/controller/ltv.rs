//! The condensing of a prediction into an [`Mpc`]'s QP, in place: the linear
//! time-varying (LTV) one of [`Mpc::scheduled`], recondensed every sample the
//! schedule changes, and the time-invariant one of [`Mpc::new`] (every step the same).
//!
//! Cost per condensing, O(Np·Nu) small block products and one (nu·Nu)² Cholesky:
//! * `Φ` by the forward recursion `P ← Aₜ P`, `Φₜ = Cₜ P` (Np products n × n), for a
//!   prediction with one model throughout only: a time-varying one ([`PredictionKind`])
//!   is condensed again at almost every sample, and its free response costs less by a
//!   vector recursion over the steps at each sample ([`LtvSteps::free_response`],
//!   O(Np·n²)) than by `Φ` (O(Np·n³) a condensing);
//! * the dynamic matrix `S` by one forward state recursion per move `m < Nu`:
//!   `Wₘ ← Aₜ Wₘ + Bₜ` from `t = m` (the state response to a unit step of the input
//!   from step `m` on), `S(t, m) = Cₜ Wₘ`: only the Np·Nu blocks the QP uses, instead of
//!   the O(Np²) products of the backward sums; `S(·, 0)` is the step-response stack;
//! * with `Φ`, the free-response offset: the same recursion from zero, before the pass
//!   ([`LtvSteps::offset_response`]);
//! * `H = SᵀQ_yS + Tᵀ(M⊗Q_u)T + I⊗Q_Δu` on the block lower-triangular `S` (upper
//!   triangle only, each entry summed over the prediction rows in ascending order, kept
//!   apart from `H`; then mirrored), and, for a reference held over the horizon only
//!   (the time-invariant condensing always), the small map of the linear term
//!   `SᵀQ_y[Φ, s, 1⊗I, offset]` (a matrixmultiply product; otherwise the sample forms
//!   `g = SᵀQ_y(f − R)` in one pass, `qp_data.rs`), both from `SᵀQ_y` filled during the
//!   recursions;
//! * the regularisation decision of [`Mpc::hessian_regularization`], without an
//!   eigen-decomposition when possible (`controller/regularization.rs`);
//! * the soft output rows of `A` (they hold `S`), and for a controller already built the
//!   active-set solver refactorised in its own buffers; Clarabel's `P` is formed from
//!   `H` when Clarabel is next built (its `A` rebuilt now only when soft output rows
//!   exist).
//!
//! A **continued** condensing ([`Condensing::Shifted`]), when the horizon has moved on by
//! one sample since the last condensing (steps `1 … Np−2` carry the models the last
//! one's steps `2 … Np−1` had): the columns of the moves `1 … Nu−2` enter step `m` no
//! earlier than step 1, so `S(t, m)` is the last condensing's `S(t+1, m+1)`, and their
//! state responses are its `W_{m+1}(Np)`. Only the first move (through the new first
//! step) and the last move are recursed over the horizon, the interior moves over the
//! new last step; `Φ` and the offset as above. The interior moves' entries of `SᵀQ_yS`
//! are the last condensing's entries of the moves one later plus the new last step's
//! terms: with every entry summed in ascending order of the prediction rows, those are
//! the sums a full condensing forms; only the first move's rows and the last move's
//! columns are summed anew, O(Np·Nu) instead of O(Np·Nu²). `S`, `SᵀQ_yS` and so `H`
//! are the ones a full condensing computes, bit for bit.
//!
//! No matrix is allocated per condensing. Identical local models give moves
//! bit-identical to [`Mpc`]'s: they are condensed by this same code (the gradient map
//! formed by both for a held reference, by neither for a previewed one).
//!
//! The steps' models are a ring ([`LtvSteps::move_on`]); the recursions' products go
//! through small kernels ([`add_product`]) that the compiler specialises for the usual
//! state dimensions (the same operations, so the same bits, for every dimension).

use super::regularization::{lanczos_len, regularization};
use super::sliding::SlidingMatrix;
#[cfg(doc)]
use super::Mpc;
use super::{Condensed, Local, Row, RowMap};
use crate::active_set::lane_dot;
use crate::{MpcError, MpcSettings};
use multiversion::multiversion;
use nalgebra::{DMatrix, DVector};
use std::ops::Range;

/// The models of the horizon's transitions (`ξ[t+1] = Aₜ ξ[t] + Bₜ δu + eₜ`,
/// `y[t+1] = y0 + Cₜ ξ[t+1] + hₜ`, blocks column-major as nalgebra stores them) and the
/// scratch the condensing needs, allocated once per controller.
#[derive(Debug, Clone)]
pub(crate) struct LtvSteps {
    n: usize,
    nu: usize,
    ny: usize,
    np: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    e: Vec<f64>,
    h: Vec<f64>,
    /// The slot of step 0 (see [`LtvSteps::move_on`]).
    head: usize,
    /// Whether the steps carry offsets (`e`, `h`); false: all zero, no free-response
    /// offset.
    pub(crate) offsets: bool,
    /// The steps' offsets are in the coordinates of another model than the controller
    /// whose QP is condensed (see [`LtvSteps::set_coordinate_shift`]): the free response
    /// ([`LtvSteps::free_response`]) then adds `start_state` to its start,
    /// `input_shift` to its held input and `output_shift` to each step's outputs.
    coordinate_shift: bool,
    start_state: Vec<f64>,
    input_shift: Vec<f64>,
    output_shift: Vec<f64>,
    transition: DMatrix<f64>,
    product: DMatrix<f64>,
    /// State responses `Wₘ` of the moves, column-major n × nu·Nu (a move's response to
    /// one input contiguous), and the next ones.
    responses: Vec<f64>,
    responses_next: Vec<f64>,
    /// `SᵀQ_y`, nu·Nu × ny·Np (the rows of `S` weighted, as columns).
    weighted_rows: SlidingMatrix,
    /// The first move's rows of `SᵀQ_y` (nu × ny·Np, row-major).
    first_weights: Vec<f64>,
    /// `[Φ, s, 1⊗I, offset]`, ny·Np × (n + nu + ny + 1).
    blocks: DMatrix<f64>,
    /// `SᵀQ_y [Φ, s, 1⊗I, offset]`.
    gradient: DMatrix<f64>,
    /// The state of [`LtvSteps::free_response`]'s recursion, the next one, and its input
    /// deviation and output operating point.
    free_state: Vec<f64>,
    free_state_next: Vec<f64>,
    free_input: Vec<f64>,
    free_output: Vec<f64>,
    solver_p: DMatrix<f64>,
    cholesky: Vec<f64>,
    /// The Lanczos basis of [`largest_eigenvalue`] (nz columns) and its coefficients.
    lanczos: Vec<f64>,
}

impl LtvSteps {
    /// Buffers for `np` steps of a model with `n` augmented states; `nvar` QP variables.
    pub(crate) fn new(
        n: usize,
        nu: usize,
        ny: usize,
        np: usize,
        nc: usize,
        nvar: usize,
    ) -> LtvSteps {
        LtvSteps {
            n,
            nu,
            ny,
            np,
            a: vec![0.0; np * n * n],
            b: vec![0.0; np * n * nu],
            c: vec![0.0; np * ny * n],
            e: vec![0.0; np * n],
            h: vec![0.0; np * ny],
            head: 0,
            offsets: false,
            coordinate_shift: false,
            start_state: vec![0.0; n],
            input_shift: vec![0.0; nu],
            output_shift: vec![0.0; ny],
            transition: DMatrix::zeros(n, n),
            product: DMatrix::zeros(n, n),
            responses: vec![0.0; n * nu * nc],
            responses_next: vec![0.0; n * nu * nc],
            weighted_rows: SlidingMatrix::zeros(nu * nc, np * ny),
            first_weights: vec![0.0; np * ny * nu],
            blocks: DMatrix::zeros(np * ny, n + nu + ny + 1),
            gradient: DMatrix::zeros(nu * nc, n + nu + ny + 1),
            free_state: vec![0.0; n],
            free_state_next: vec![0.0; n],
            free_input: vec![0.0; nu],
            free_output: vec![0.0; ny],
            solver_p: DMatrix::zeros(nvar, nvar),
            cholesky: vec![0.0; nvar * nvar],
            lanczos: vec![0.0; lanczos_len(nu * nc)],
        }
    }

    /// Step `t` ← the matrices of one model (weight 1), offsets `(e, h)` if given.
    pub(crate) fn set_step(
        &mut self,
        t: usize,
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        c: &DMatrix<f64>,
        offsets: Option<(&DVector<f64>, &DVector<f64>)>,
    ) {
        self.clear_step(t);
        self.add_to_step(t, 1.0, a, b, c, offsets);
    }

    /// Every step ← one model's matrices, no offsets: the time-invariant prediction.
    pub(crate) fn set_constant(&mut self, a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) {
        for t in 0..self.np {
            self.set_step(t, a, b, c, None);
        }
        self.offsets = false;
        self.coordinate_shift = false;
    }

    /// Step `t` ← zero (before [`LtvSteps::add_to_step`]).
    pub(crate) fn clear_step(&mut self, t: usize) {
        let (n, nu, ny) = (self.n, self.nu, self.ny);
        let slot = self.slot(t);
        self.a[slot * n * n..(slot + 1) * n * n].fill(0.0);
        self.b[slot * n * nu..(slot + 1) * n * nu].fill(0.0);
        self.c[slot * ny * n..(slot + 1) * ny * n].fill(0.0);
        self.clear_offsets(t);
    }

    /// Step `t`'s offsets ← zero (before [`LtvSteps::add_offsets`]).
    pub(crate) fn clear_offsets(&mut self, t: usize) {
        let (n, ny) = (self.n, self.ny);
        let t = self.slot(t);
        self.e[t * n..(t + 1) * n].fill(0.0);
        self.h[t * ny..(t + 1) * ny].fill(0.0);
    }

    /// Step `t` += `w` × one model's matrices and offsets (the weighted mean of the
    /// affine maps). A weight of exactly 1 on a cleared step copies the model bit for
    /// bit.
    pub(crate) fn add_to_step(
        &mut self,
        t: usize,
        w: f64,
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        c: &DMatrix<f64>,
        offsets: Option<(&DVector<f64>, &DVector<f64>)>,
    ) {
        let (n, nu, ny) = (self.n, self.nu, self.ny);
        let slot = self.slot(t);
        add_scaled(
            &mut self.a[slot * n * n..(slot + 1) * n * n],
            w,
            a.as_slice(),
        );
        add_scaled(
            &mut self.b[slot * n * nu..(slot + 1) * n * nu],
            w,
            b.as_slice(),
        );
        add_scaled(
            &mut self.c[slot * ny * n..(slot + 1) * ny * n],
            w,
            c.as_slice(),
        );
        self.add_offsets(t, w, offsets);
    }

    /// Step `t`'s offsets += `w` × one model's (the offset part of
    /// [`LtvSteps::add_to_step`]).
    pub(crate) fn add_offsets(
        &mut self,
        t: usize,
        w: f64,
        offsets: Option<(&DVector<f64>, &DVector<f64>)>,
    ) {
        let (n, ny) = (self.n, self.ny);
        if let Some((e, h)) = offsets {
            let t = self.slot(t);
            add_scaled(&mut self.e[t * n..(t + 1) * n], w, e.as_slice());
            add_scaled(&mut self.h[t * ny..(t + 1) * ny], w, h.as_slice());
        }
    }

    /// Steps `1 … Np−2` ← steps `2 … Np−1` (the horizon moved on by one sample: the
    /// models a shifted condensing's steps carry, without forming them again); steps 0
    /// and `Np−1` are left for the caller.
    ///
    /// The steps are a ring (step `t` in slot `(head + t) mod Np`), so moving on is
    /// advancing `head`: nothing is copied.
    pub(crate) fn move_on(&mut self) {
        if self.np >= 3 {
            self.head = (self.head + 1) % self.np;
        }
    }

    /// The steps' offsets (`eₜ`, `hₜ`) are those of the deviation coordinates of a base
    /// model `b` and the QP's of model `j`: `Some` of the pairs `(X_j, X_b)`, `(u0_j,
    /// u0_b)`, `(y0_b, y0_j)` (augmented state, input and output operating points), whose
    /// differences the shift is. The free response in `j`'s coordinates is then the
    /// response from `ξ₀ + X_j − X_b` under the held input deviation plus `u0_j − u0_b`,
    /// plus `y0_b − y0_j` (the prediction in `b`'s coordinates, `ξ_b = ξ_j + X_j − X_b`,
    /// written in `j`'s). `None`: the offsets are `j`'s own.
    pub(crate) fn set_coordinate_shift(&mut self, shift: Option<[(&[f64], &[f64]); 3]>) {
        self.coordinate_shift = shift.is_some();
        if let Some(pairs) = shift {
            let buffers = [
                &mut self.start_state,
                &mut self.input_shift,
                &mut self.output_shift,
            ];
            for (buffer, (a, b)) in buffers.into_iter().zip(pairs) {
                for ((d, x), y) in buffer.iter_mut().zip(a).zip(b) {
                    *d = x - y;
                }
            }
        }
    }

    /// The free response `f` (`ny·Np` rows) of the prediction from the estimate `x` and
    /// the held input deviation `du` (in the QP's deviation coordinates, output
    /// operating point `y0`): `ξ₀ = x`, `ξ ← Aₜ ξ + Bₜ du + eₜ`, `fₜ = Cₜ ξ + hₜ + y0`, in
    /// the steps' own coordinates when they carry a coordinate shift (`ξ₀ = x + X_j −
    /// X_b`, `du + u0_j − u0_b`, `y0 + y0_b − y0_j`: the prediction in `b`'s coordinates
    /// written in `j`'s). O(Np·n²) a sample, where `Φ` costs O(Np·n³) a condensing: a
    /// time-varying prediction's at each sample, a function of the steps and the
    /// sample's data alone, however the QP was condensed.
    pub(crate) fn free_response(&mut self, x: &[f64], du: &[f64], y0: &[f64], f: &mut [f64]) {
        self.free_state.copy_from_slice(x);
        self.free_input.copy_from_slice(du);
        self.free_output.copy_from_slice(y0);
        free_response_of(self, f);
    }

    /// The free-response offset (`ny·Np` rows): [`LtvSteps::free_response`] from zero
    /// (the response to the steps' offsets and to the coordinate shift), which a
    /// prediction with one model throughout adds to `Φ x + s du + 1⊗y0`.
    pub(crate) fn offset_response(&mut self, f: &mut [f64]) {
        self.free_state.fill(0.0);
        self.free_input.fill(0.0);
        self.free_output.fill(0.0);
        free_response_of(self, f);
    }

    /// Room for the continued condensing to slide `SᵀQ_y` into (see
    /// [`SlidingMatrix::reserve_room`]).
    pub(crate) fn reserve_sliding_room(&mut self) {
        self.weighted_rows.reserve_room();
    }

    /// The slot of step `t` in the ring.
    fn slot(&self, t: usize) -> usize {
        (self.head + t) % self.np
    }
}

/// `dst += w · src`, entry by entry.
fn add_scaled(dst: &mut [f64], w: f64, src: &[f64]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d += w * s;
    }
}

/// [`LtvSteps::free_response`] from the start in the steps' `free_state`, `free_input`
/// and `free_output`, compiled for AVX2 as well (chosen at run time: the same operations
/// in the same order, so the same bits) and with the usual state dimensions known, as
/// the condensing's pass.
#[multiversion(targets("x86_64+avx2"))]
fn free_response_of(steps: &mut LtvSteps, f: &mut [f64]) {
    match (steps.n, steps.ny) {
        (4, 2) => free_response_with(steps, 4, 2, f),
        (5, 2) => free_response_with(steps, 5, 2, f),
        (6, 2) => free_response_with(steps, 6, 2, f),
        (8, 2) => free_response_with(steps, 8, 2, f),
        (n, ny) => free_response_with(steps, n, ny, f),
    }
}

/// [`free_response_of`] for `n` states and `ny` outputs.
#[inline(always)] // into each dimension's arm of `free_response_of`
fn free_response_with(steps: &mut LtvSteps, n: usize, ny: usize, f: &mut [f64]) {
    let LtvSteps {
        nu,
        np,
        head,
        offsets,
        coordinate_shift,
        ..
    } = *steps;
    let LtvSteps {
        a,
        b,
        c,
        e,
        h,
        start_state,
        input_shift,
        output_shift,
        free_state,
        free_state_next,
        free_input,
        free_output,
        ..
    } = steps;
    let (mut state, mut next) = (&mut free_state[..n], &mut free_state_next[..n]);
    // The start, input deviation and output operating point in the steps' coordinates.
    let (input, output) = (&mut free_input[..], &mut free_output[..]);
    if coordinate_shift {
        let shifts = [
            (&mut *state, &start_state[..]),
            (&mut *input, &input_shift[..]),
            (&mut *output, &output_shift[..]),
        ];
        for (values, shift) in shifts {
            for (v, d) in values.iter_mut().zip(shift) {
                *v += d;
            }
        }
    }
    for t in 0..np {
        let slot = (head + t) % np;
        product(next, &a[slot * n * n..(slot + 1) * n * n], state);
        add_product(next, &b[slot * n * nu..(slot + 1) * n * nu], input);
        if offsets {
            for (v, et) in next.iter_mut().zip(&e[slot * n..(slot + 1) * n]) {
                *v += et;
            }
        }
        // (the buffers' roles, not their entries)
        std::mem::swap(&mut state, &mut next);
        let rows = &mut f[t * ny..(t + 1) * ny];
        product(rows, &c[slot * ny * n..(slot + 1) * ny * n], state);
        if offsets {
            for (v, ht) in rows.iter_mut().zip(&h[slot * ny..(slot + 1) * ny]) {
                *v += ht;
            }
        }
        for (v, y) in rows.iter_mut().zip(output.iter()) {
            *v += y;
        }
    }
}

impl Condensed {
    /// The solvers' Hessian `P = 2H/σ`, with the slack's entry 2 when there is one.
    pub(super) fn solver_hessian(&self) -> DMatrix<f64> {
        let nvar = self.a.ncols();
        let mut p = &self.h * (2.0 / self.objective_scale);
        if nvar > self.h.ncols() {
            p = p.resize(nvar, nvar, 0.0);
            p[(nvar - 1, nvar - 1)] = 2.0; // 2ρ/(σκ²) with κ = slack_scale
        }
        p
    }

    /// The parts of the QP that do not depend on the prediction: the weights, the
    /// multiplicities of the moves and the constraint rows (only finite bounds get a
    /// row; the set is fixed at build). `Φ`, `S`, `H` and the soft output rows of `A`
    /// are zero until [`Condensed::condense`] fills them from a prediction.
    pub(super) fn layout(n: usize, settings: &MpcSettings, nu: usize, ny: usize) -> Condensed {
        let np = settings.prediction_horizon;
        let nc = settings.control_horizon;
        let nz = nu * nc;
        let soft = settings.has_output_bounds();
        let nvar = nz + usize::from(soft);
        // Weights act on scaled variables (MATLAB): W/s in engineering units.
        let qy = DVector::from_fn(ny * np, |r, _| {
            (settings.output_weights[r % ny] / settings.output_scale[r % ny]).powi(2)
        });
        let qu: Vec<f64> = (0..nu)
            .map(|i| (settings.input_weights[i] / settings.input_scale[i]).powi(2))
            .collect();
        let mut mult = vec![1.0; nc];
        mult[nc - 1] = (np - nc + 1) as f64;
        let mut rows = Vec::new();
        let mut a_rows: Vec<Vec<f64>> = Vec::new();
        for j in 0..nc {
            for i in 0..nu {
                let mut t_row = vec![0.0; nvar];
                for l in 0..=j {
                    t_row[l * nu + i] = 1.0;
                }
                if settings.u_max[i].is_finite() {
                    rows.push(Row::UMax { i });
                    a_rows.push(t_row.clone());
                }
                if settings.u_min[i].is_finite() {
                    rows.push(Row::UMin { i });
                    a_rows.push(t_row.iter().map(|v| -v).collect());
                }
                let mut e = vec![0.0; nvar];
                e[j * nu + i] = 1.0;
                if settings.du_max[i].is_finite() {
                    rows.push(Row::DuMax { i });
                    a_rows.push(e.clone());
                }
                if settings.du_min[i].is_finite() {
                    rows.push(Row::DuMin { i });
                    a_rows.push(e.iter().map(|v| -v).collect());
                }
            }
        }
        if soft {
            // The rows of S and the slack coefficient come with the prediction.
            for t in 0..np {
                for i in 0..ny {
                    if settings.y_max[i].is_finite() {
                        rows.push(Row::YMax { t, i });
                        a_rows.push(vec![0.0; nvar]);
                    }
                    if settings.y_min[i].is_finite() {
                        rows.push(Row::YMin { t, i });
                        a_rows.push(vec![0.0; nvar]);
                    }
                }
            }
            rows.push(Row::Slack);
            let mut r = vec![0.0; nvar];
            r[nz] = -1.0; // ε' ≥ 0 ⇔ ε ≥ 0
            a_rows.push(r);
        }
        let a = DMatrix::from_fn(a_rows.len(), nvar, |r, c| a_rows[r][c]);
        let row_maps = rows
            .iter()
            .map(|&r| RowMap::of(r, settings, nu, ny))
            .collect();
        let soft_rows = rows
            .iter()
            .enumerate()
            .filter_map(|(index, row)| match *row {
                Row::YMax { t, i } => Some((index, t * ny + i, 1.0)),
                Row::YMin { t, i } => Some((index, t * ny + i, -1.0)),
                _ => None,
            })
            .collect();
        Condensed {
            phi: DMatrix::zeros(ny * np, n),
            s_free: DMatrix::zeros(ny * np, nu),
            s: SlidingMatrix::zeros(ny * np, nz),
            qy,
            qu,
            sqs: SlidingMatrix::zeros(nz, nz),
            h: DMatrix::zeros(nz, nz),
            gradient_map: DMatrix::zeros(nz, n + nu + ny),
            gradient_constant: vec![0.0; nz],
            gradient_map_current: false,
            time_varying: false,
            mult,
            regularization: 0.0,
            objective_scale: 1.0,
            slack_scale: 1.0,
            rows,
            soft_rows,
            row_maps,
            a,
        }
    }
}

impl Condensed {
    /// The prediction-dependent part of the QP from `steps` (the one condensing of every
    /// prediction, time-invariant or not): `Φ`, `S`, the step-response stack, `H`
    /// (regularised), `σ`, `κ` and the soft output rows; the gradient map's `g₀` from
    /// the free-response `offset` when given. Returns whether `A` changed.
    pub(crate) fn condense(
        &mut self,
        steps: &mut LtvSteps,
        settings: &crate::MpcSettings,
        offset: Option<&DVector<f64>>,
        mode: Condensing,
        with_map: bool,
    ) -> bool {
        let nc = settings.control_horizon;
        let mode = if nc >= 3 { mode } else { Condensing::Full };
        condense_ltv(self, steps, nc, offset, mode, with_map);
        self.refresh_hessian(steps, settings)
    }

    /// `H` (regularised), `σ`, `κ` and the soft output rows of `A` from `SᵀQ_yS` (in the
    /// upper triangle of `h`) and the current `S` (the rest of the QP does not depend on
    /// the prediction). Returns whether `A` changed.
    fn refresh_hessian(&mut self, steps: &mut LtvSteps, settings: &crate::MpcSettings) -> bool {
        let (nu, ny) = (steps.nu, steps.ny);
        let nc = settings.control_horizon;
        let nz = nu * nc;
        // H ← SᵀQ_yS from its upper triangle: column `c` of H is column `c` of `sqs` down
        // to the diagonal, then row `c` of `sqs` (the mirror image) below it.
        let (h, sqs) = (self.h.as_mut_slice(), self.sqs.as_slice());
        for (c, column) in h.chunks_exact_mut(nz).enumerate() {
            let (upper, lower) = column.split_at_mut(c + 1);
            upper.copy_from_slice(&sqs[c * nz..=c * nz + c]);
            for (k, x) in lower.iter_mut().enumerate() {
                *x = sqs[(c + 1 + k) * nz + c];
            }
        }
        // Tᵀ(M⊗Qu)T + I⊗QΔu for block lower-triangular ones T: block (l, m) =
        // Σ_{j ≥ max(l,m)} mult_j Qu, from the suffix sums of the multiplicities (nothing
        // for zero input weights); then QΔu on the diagonal.
        if self.qu.iter().any(|&q| q != 0.0) {
            let suffix: Vec<f64> = (0..nc).map(|j| self.mult[j..].iter().sum()).collect();
            for m in 0..nc {
                for l in 0..nc {
                    let w = suffix[l.max(m)];
                    for i in 0..nu {
                        h[(m * nu + i) * nz + l * nu + i] += w * self.qu[i];
                    }
                }
            }
        }
        for i in 0..nu {
            let qdu = (settings.input_rate_weights[i] / settings.input_scale[i]).powi(2);
            for l in 0..nc {
                let d = l * nu + i;
                h[d * nz + d] += qdu;
            }
        }
        self.regularization = regularization(&self.h, &mut steps.cholesky, &mut steps.lanczos);
        for d in 0..nz {
            self.h[(d, d)] += self.regularization;
        }
        self.objective_scale = self.h.diagonal().max().max(f64::MIN_POSITIVE);
        self.slack_scale = (settings.ecr_weight / self.objective_scale).sqrt();
        // The soft output rows of A hold rows of S: column by column (both contiguous).
        let a_changed = !self.soft_rows.is_empty();
        if a_changed {
            let (rows, ld) = (self.a.nrows(), self.s.nrows());
            let (a, s) = (self.a.as_mut_slice(), self.s.as_slice());
            for c in 0..nz {
                let (a_column, s_column) = (&mut a[c * rows..(c + 1) * rows], &s[c * ld..]);
                for &(index, source, sign) in &self.soft_rows {
                    a_column[index] = sign * s_column[source];
                }
            }
            for &(index, source, _) in &self.soft_rows {
                self.a[(index, nz)] = -settings.output_scale[source % ny] / self.slack_scale;
            }
        }
        a_changed
    }
}

/// `Φ`, `S`, the step-response stack, `SᵀQ_yS` (the upper triangle of `qp.sqs`) and,
/// when `with_map`, the gradient map `SᵀQ_y[Φ, s, 1⊗I]` with `g₀ = SᵀQ_y offset` (the
/// free-response offset, length ny·Np, zero when `None`) from `steps`: one forward
/// pass over the horizon (module documentation) forms each step's rows of `S` once,
/// from the state responses kept column-major (each move's response to one input an
/// axpy per column of `Aₜ`, the outputs one per column of `Cₜ`), and
/// writes them to `S` and, weighted, to `SᵀQ_y` (a column per prediction row,
/// contiguous); then `SᵀQ_yS` by the ascending sums of [`Products::sum`] and the
/// gradient map with `g₀` as a matrixmultiply product on `SᵀQ_y`. Plain loops for the
/// products with `Aₜ` and `Cₜ`: through matrixmultiply (packing, edge kernels) the
/// recursion takes more instructions. Compiled for AVX2 as well, chosen at run time:
/// the same operations in the same order on twice as many lanes, so the same bits.
#[multiversion(targets("x86_64+avx2"))]
fn condense_ltv(
    qp: &mut Condensed,
    steps: &mut LtvSteps,
    nc: usize,
    offset: Option<&DVector<f64>>,
    mode: Condensing,
    with_map: bool,
) {
    let LtvSteps {
        n,
        nu,
        ny,
        np,
        head,
        ..
    } = *steps;
    let nz = nu * nc;
    let shifted = mode == Condensing::Shifted;
    let LtvSteps {
        a,
        b,
        c,
        transition,
        product,
        responses,
        responses_next,
        weighted_rows,
        first_weights,
        blocks,
        gradient,
        ..
    } = steps;
    let ld = np * ny;
    let columns = n + nu + ny;
    let time_varying = qp.time_varying;
    debug_assert!(!(time_varying && with_map), "the gradient map needs Φ");
    // P = I, W = 0 before the first step.
    let transition = transition.as_mut_slice();
    transition.fill(0.0);
    for d in 0..n {
        transition[d * n + d] = 1.0;
    }
    let product = product.as_mut_slice();
    // The interior moves 1 … Nu−2 of a shifted condensing (module documentation).
    let interior = nu..nz - nu;
    if shifted {
        // Wₘ(Np) of the last condensing's moves 2 … Nu−1 are the interior moves'
        // W(Np−1) now; in both buffers, since only the last step updates them.
        responses.copy_within(2 * nu * n..nz * n, nu * n);
        responses[..nu * n].fill(0.0);
        responses[(nz - nu) * n..].fill(0.0);
        responses_next.copy_from_slice(responses);
        // S(t, m) ← S(t + 1, m + 1) of the last condensing for the interior moves: in
        // column-major storage one constant distance (a column and a step), so one
        // slide of the whole matrix ([`SlidingMatrix::slide`]). What else it moves, the
        // first move's columns and each interior column's last step's rows (the next
        // column's first), the pass computes anew; the last move's columns it computes
        // from the step the move starts at, zero before.
        qp.s.slide(nu * ld + ny);
        // `SᵀQ_y` likewise (a column per prediction row: a step and a move apart; Q_y is
        // the same every step, so these are the products a full condensing forms). The
        // pass writes the first and last moves' entries anew from the steps they start
        // at; the last move's before it starts are zero again (the gradient map
        // multiplies all of `SᵀQ_y`).
        weighted_rows.slide(ny * nz + nu);
    } else {
        // Both response buffers from zero: a move's columns join with their state zero.
        responses.fill(0.0);
        responses_next.fill(0.0);
    }
    let (phi, s_free, s) = (
        qp.phi.as_mut_slice(),
        qp.s_free.as_mut_slice(),
        qp.s.as_mut_slice(),
    );
    let weighted = weighted_rows.as_mut_slice();
    if shifted {
        // The last move's entries before the move starts (the slides moved in what
        // followed the matrices).
        for column in s[(nz - nu) * ld..].chunks_exact_mut(ld) {
            column[..(nc - 1) * ny].fill(0.0);
        }
        for k in 0..(nc - 1) * ny {
            weighted[k * nz + nz - nu..(k + 1) * nz].fill(0.0);
        }
    }
    let qy = qp.qy.as_slice();
    debug_assert!(
        (ny..ld).all(|k| qy[k] == qy[k - ny]),
        "Q_y the same every step"
    );
    let mut pass = Pass {
        head,
        a,
        b,
        c,
        qy,
        transition: &mut *transition,
        product: &mut *product,
        responses: &mut *responses,
        responses_next: &mut *responses_next,
        phi: (!time_varying).then_some(&mut *phi),
        s_free: &mut *s_free,
        s: &mut *s,
        weighted: &mut *weighted,
    };
    // The state dimensions of the identified and physics models with their disturbance
    // states, and two outputs (the joint angles), compiled with the dimensions known
    // (fixed-length loops the compiler unrolls); any other through the same code with
    // the dimensions at run time.
    let dims = (nu, np, nc, shifted);
    match (n, ny) {
        (4, 2) => pass.run(4, 2, dims),
        (5, 2) => pass.run(5, 2, dims),
        (6, 2) => pass.run(6, 2, dims),
        (8, 2) => pass.run(8, 2, dims),
        _ => pass.run(n, ny, dims),
    }
    // SᵀQ_yS (upper triangle). The rows of the moves after the first: every entry
    // summed over the prediction rows in ascending order, so that a continued
    // condensing can take the interior moves' sums from the last condensing and add
    // the new last step: the same bits as summing them anew. The first move's rows,
    // formed anew by every condensing, as dot products down the columns of `S` in
    // four lanes ([`lane_dot`]; the same function in both kinds of condensing).
    let geometry = Products { nz, ld, nu, ny };
    let later_rows = |m2: usize| nu.min(m2 + 1)..m2 + 1;
    if shifted {
        // Interior entries (both moves interior): the last condensing's entry of the
        // moves one later (a move apart in both indices: one slide of the whole matrix,
        // which also moves the lower triangle, never read, the first move's rows and the
        // last move's columns, formed anew below), plus the new last step's rows.
        qp.sqs.slide(nu * nz + nu);
    }
    let (sqs, weighted, s) = (
        qp.sqs.as_mut_slice(),
        weighted_rows.as_slice(),
        qp.s.as_slice(),
    );
    if shifted {
        for k in ld - ny..ld {
            let w = &weighted[k * nz..(k + 1) * nz];
            for m2 in interior.clone() {
                let column = &mut sqs[m2 * nz + nu..m2 * nz + m2 + 1];
                add_row_products(column, &w[nu..=m2], s[m2 * ld + k]);
            }
        }
        // The last move's columns anew.
        for m2 in nz - nu..nz {
            geometry.sum(sqs, weighted, s, m2, later_rows(m2));
        }
    } else {
        for m2 in nu..nz {
            geometry.sum(sqs, weighted, s, m2, later_rows(m2));
        }
    }
    // The first move's weights by prediction row (nu rows of length ny·Np).
    for (k, w) in weighted.chunks_exact(nz).enumerate() {
        for (m1, &v) in w[..nu].iter().enumerate() {
            first_weights[m1 * ld + k] = v;
        }
    }
    for m2 in 0..nz {
        let first = (m2 / nu) * ny;
        let column = &s[m2 * ld + first..(m2 + 1) * ld];
        for m1 in 0..nu.min(m2 + 1) {
            sqs[m2 * nz + m1] = lane_dot(column, &first_weights[m1 * ld + first..(m1 + 1) * ld]);
        }
    }
    qp.gradient_map_current = with_map;
    if !with_map {
        return;
    }
    // The gradient map SᵀQy[Φ, s, 1⊗I] and g₀ = SᵀQy offset in one product on
    // `[Φ, s, 1⊗I, offset]`.
    let blocks_slice = blocks.as_mut_slice();
    blocks_slice[..n * ld].copy_from_slice(phi);
    blocks_slice[n * ld..(n + nu) * ld].copy_from_slice(s_free);
    for (j, column) in blocks_slice[(n + nu) * ld..columns * ld]
        .chunks_exact_mut(ld)
        .enumerate()
    {
        for (k, v) in column.iter_mut().enumerate() {
            *v = f64::from(u8::from(k % ny == j));
        }
    }
    let last = &mut blocks_slice[columns * ld..(columns + 1) * ld];
    match offset {
        Some(offset) => last.copy_from_slice(offset.as_slice()),
        None => last.fill(0.0),
    }
    gradient.gemm(1.0, &weighted_rows.view(), &*blocks, 0.0);
    qp.gradient_map.copy_from(&gradient.columns(0, columns));
    qp.gradient_constant
        .copy_from_slice(gradient.column(columns).as_slice());
}

/// The forward pass over the horizon of a condensing (module documentation): the
/// steps' models in, `Φ` and the rows of `S` (and, weighted, of `SᵀQ_y`) out, with the
/// recursions' state in the scratch buffers.
struct Pass<'a> {
    /// The slot of step 0 in the steps' ring.
    head: usize,
    a: &'a [f64],
    b: &'a [f64],
    c: &'a [f64],
    qy: &'a [f64],
    transition: &'a mut [f64],
    product: &'a mut [f64],
    responses: &'a mut Vec<f64>,
    responses_next: &'a mut Vec<f64>,
    /// `None` for a time-varying prediction ([`Condensed::time_varying`]).
    phi: Option<&'a mut [f64]>,
    s_free: &'a mut [f64],
    s: &'a mut [f64],
    weighted: &'a mut [f64],
}

impl Pass<'_> {
    /// Steps `0 … Np−1` for `n` states and `ny` outputs; `(nu, np, nc, shifted)`.
    #[inline(always)] // into each dimension's arm of `condense_ltv`
    fn run(&mut self, n: usize, ny: usize, (nu, np, nc, shifted): (usize, usize, usize, bool)) {
        let (nz, ld) = (nu * nc, np * ny);
        for t in 0..np {
            let slot = (self.head + t) % np;
            let a_t = &self.a[slot * n * n..(slot + 1) * n * n];
            let b_t = &self.b[slot * n * nu..(slot + 1) * n * nu];
            let c_t = &self.c[slot * ny * n..(slot + 1) * ny * n];
            // Φ: P ← Aₜ P, Φₜ = Cₜ P (column-major blocks).
            if let Some(phi) = self.phi.as_deref_mut() {
                for (out, p) in self
                    .product
                    .chunks_exact_mut(n)
                    .zip(self.transition.chunks_exact(n))
                {
                    product(out, a_t, p);
                }
                // (the buffers' roles, not their entries)
                std::mem::swap(&mut self.transition, &mut self.product);
                for (j, p) in self.transition.chunks_exact(n).enumerate() {
                    product(&mut phi[j * ld + t * ny..j * ld + (t + 1) * ny], c_t, p);
                }
            }
            // The moves whose response this step computes: every started one, or for a
            // shifted condensing the first and the last move and, at the last step, the
            // interior ones.
            let active = (t + 1).min(nc) * nu;
            let ranges = step_columns(shifted, t, np, nc, nu, active);
            for col in ranges.iter().flatten().flat_map(|r| r.clone()) {
                // Wₘ ← Aₜ Wₘ + Bₜ (the columns of a move join, from 0, when it starts).
                let out = &mut self.responses_next[col * n..(col + 1) * n];
                out.copy_from_slice(&b_t[(col % nu) * n..(col % nu + 1) * n]);
                add_product(out, a_t, &self.responses[col * n..(col + 1) * n]);
                // Rows t of S: Cₜ Wₘ, to S, the step responses and, weighted, `SᵀQ_y`
                // (column k = q_k × row k of S).
                let s_column = &mut self.s[col * ld + t * ny..col * ld + (t + 1) * ny];
                product(s_column, c_t, out);
                for (o, v) in s_column.iter().enumerate() {
                    let k = t * ny + o;
                    self.weighted[k * nz + col] = self.qy[k] * v;
                }
                if col < nu {
                    self.s_free[col * ld + t * ny..col * ld + (t + 1) * ny]
                        .copy_from_slice(s_column);
                }
            }
            std::mem::swap(self.responses, self.responses_next);
        }
    }
}

/// `out += A x` for `A` (`out.len() × x.len()`, column-major), each entry summed over
/// the columns of `A` in ascending order: four, then two, then one entries at a time in
/// a register-sized accumulator (forms the compiler vectorises whatever the length).
#[inline(always)]
pub(super) fn add_product(out: &mut [f64], a: &[f64], x: &[f64]) {
    products::<false>(out, a, x);
}

/// `out ← A x`: [`add_product`] onto zero, the zeros in the accumulators (the same sums,
/// so the same bits, as clearing `out` first; no call to clear a short slice).
#[inline(always)]
pub(super) fn product(out: &mut [f64], a: &[f64], x: &[f64]) {
    products::<true>(out, a, x);
}

/// [`add_product`] (`FROM_ZERO` false) or [`product`] (true).
#[inline(always)]
fn products<const FROM_ZERO: bool>(out: &mut [f64], a: &[f64], x: &[f64]) {
    let n = out.len();
    let mut start = 0;
    while n - start >= 4 {
        accumulate::<4, FROM_ZERO>(out, a, x, start);
        start += 4;
    }
    if n - start >= 2 {
        accumulate::<2, FROM_ZERO>(out, a, x, start);
        start += 2;
    }
    if n > start {
        accumulate::<1, FROM_ZERO>(out, a, x, start);
    }
}

/// Entries `start .. start + W` of [`products`].
#[inline(always)]
fn accumulate<const W: usize, const FROM_ZERO: bool>(
    out: &mut [f64],
    a: &[f64],
    x: &[f64],
    start: usize,
) {
    let n = out.len();
    let mut acc = [0.0; W];
    if !FROM_ZERO {
        acc.copy_from_slice(&out[start..start + W]);
    }
    for (a_k, &xk) in a.chunks_exact(n).zip(x) {
        let a_k = &a_k[start..start + W];
        for l in 0..W {
            acc[l] += a_k[l] * xk;
        }
    }
    out[start..start + W].copy_from_slice(&acc);
}

/// The shape of `SᵀQ_yS`'s operands: `S` (`ld × nz`, column-major) and `SᵀQ_y`
/// (`nz × ld`, a column per prediction row).
struct Products {
    nz: usize,
    ld: usize,
    nu: usize,
    ny: usize,
}

impl Products {
    /// Entries `rows` of column `m2` of `SᵀQ_yS`: `Σₖ (q_k S(k, m1)) S(k, m2)` over the
    /// prediction rows `k` in ascending order, from the first step move `m2` reaches
    /// (the rows before it are zero in `S`, and skipping a zero term keeps every bit:
    /// a sum started from +0 is never −0).
    #[inline(always)] // into the AVX2 copy of `condense_ltv`
    fn sum(&self, sqs: &mut [f64], weighted: &[f64], s: &[f64], m2: usize, rows: Range<usize>) {
        let Products { nz, ld, nu, ny } = *self;
        let column = &mut sqs[m2 * nz + rows.start..m2 * nz + rows.end];
        column.fill(0.0);
        for k in (m2 / nu) * ny..ld {
            let w = &weighted[k * nz + rows.start..k * nz + rows.end];
            add_row_products(column, w, s[m2 * ld + k]);
        }
    }
}

/// `column += w · s_k`: one prediction row's terms of a column of `SᵀQ_yS` (the one
/// product every sum of [`Products::sum`] and the continued condensing adds).
#[inline(always)] // into the AVX2 copy of `condense_ltv`
fn add_row_products(column: &mut [f64], w: &[f64], s_k: f64) {
    if s_k == 0.0 {
        return;
    }
    for (h, wk) in column.iter_mut().zip(w) {
        *h += wk * s_k;
    }
}

/// What a condensing of [`Local::set_time_varying_prediction`] forms: how
/// (`mode`), whether with the gradient map (`with_map`, for a reference held over the
/// horizon, see `qp_data.rs`), and whether the steps differ over the horizon
/// (`time_varying`: no `Φ` and no free-response offset; each sample forms the free
/// response from the steps, [`LtvSteps::free_response`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PredictionKind {
    pub(crate) mode: Condensing,
    pub(crate) with_map: bool,
    pub(crate) time_varying: bool,
}

/// How a prediction is condensed: from scratch, or from the last condensing of the same
/// controller when the horizon has moved on by one sample (its steps `1 … Np−2` are the
/// last condensing's `2 … Np−1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Condensing {
    Full,
    Shifted,
}

/// The column ranges of `S` step `t` computes: the started moves `[0, active)`, or for a
/// shifted condensing the first move, the last one once it has started, and the
/// interior ones at the last step (adjacent ranges merged).
fn step_columns(
    shifted: bool,
    t: usize,
    np: usize,
    nc: usize,
    nu: usize,
    active: usize,
) -> [Option<std::ops::Range<usize>>; 2] {
    let nz = nc * nu;
    if !shifted || t + 1 == np {
        return [Some(0..active), None];
    }
    let last = (t + 1 >= nc).then_some(nz - nu..nz);
    [Some(0..nu), last]
}

impl Local {
    /// Room for the continued condensing to slide `S` and `SᵀQ_yS` into (see
    /// [`SlidingMatrix::reserve_room`]): a scheduled controller's local controllers.
    pub(crate) fn reserve_sliding_room(&mut self) {
        self.qp.s.reserve_room();
        self.qp.sqs.reserve_room();
    }

    /// Condense the LTV prediction `steps` into this controller's QP in place (see the
    /// module documentation) and refactorise the solvers, as `prediction` says
    /// ([`PredictionKind`]); the active-set solver's working set from `start` when given (ascending rows, e.g.
    /// the last sample's active set in another local controller's QP). On an error
    /// (the Hessian not numerically positive definite) the QP is left inconsistent: the
    /// caller must condense again before the next solve (the scheduled MPC marks the QP
    /// stale).
    pub(crate) fn set_time_varying_prediction(
        &mut self,
        steps: &mut LtvSteps,
        prediction: PredictionKind,
        start: Option<&[usize]>,
    ) -> Result<(), MpcError> {
        let (nu, ny) = (self.model.nu(), self.model.ny());
        let (np, nc) = (
            self.settings.prediction_horizon,
            self.settings.control_horizon,
        );
        let PredictionKind {
            mode,
            with_map,
            time_varying,
        } = prediction;
        self.qp.time_varying = time_varying;
        // The free-response offset of a prediction with one model throughout: the
        // steps' free response from zero (the same recursion as a time-varying
        // prediction's at each sample).
        let offset = (steps.offsets && !time_varying).then(|| {
            let mut offset = self
                .free_offset
                .take()
                .filter(|o| o.len() == ny * np)
                .unwrap_or_else(|| DVector::zeros(ny * np));
            steps.offset_response(offset.as_mut_slice());
            offset
        });
        let a_changed = self
            .qp
            .condense(steps, &self.settings, offset.as_ref(), mode, with_map);
        self.free_offset = offset;
        if !time_varying {
            self.refresh_prediction_maps();
        }
        // P = 2H/σ, the slack's entry 2 (as `Condensed::solver_hessian`).
        let nz = nu * nc;
        let nvar = self.qp.a.ncols();
        let p = &mut steps.solver_p;
        if p.shape() != (nvar, nvar) {
            *p = DMatrix::zeros(nvar, nvar);
        }
        let scale = 2.0 / self.qp.objective_scale;
        let h = self.qp.h.as_slice();
        for (c, column) in p.as_mut_slice().chunks_exact_mut(nvar).take(nz).enumerate() {
            for (pr, hr) in column[..nz].iter_mut().zip(&h[c * nz..(c + 1) * nz]) {
                *pr = hr * scale;
            }
        }
        if nvar > nz {
            p[(nvar - 1, nvar - 1)] = 2.0;
        }
        if let Some(solver) = self.active_set.as_mut() {
            if !solver.refactor(p, a_changed.then_some(&self.qp.a), start) {
                return Err(MpcError::Solver {
                    reason: "the time-varying QP Hessian is not numerically positive definite"
                        .into(),
                });
            }
        }
        // Clarabel's P from the new H when Clarabel is next built (`fresh_solver`).
        self.p_csc_current = false;
        if a_changed {
            self.a_csc = super::csc::sparse_csc(&self.qp.a);
        }
        self.solver = None;
        Ok(())
    }
}

impl Local {
    /// `other`'s QP workspace (same settings and dimensions: the QP's rows, weights and
    /// sizes are the same), for a condensing that continues from `other`'s last one:
    /// its `S` and `SᵀQ_yS`, which the condensing continues from, and every other
    /// buffer of the QP and its solvers, which the condensing overwrites. Swapped with
    /// this controller's (`other`'s are then this one's old ones, its prediction stale):
    /// along a physics set's reference the estimator's model changes every sample, and
    /// the sample then works in the buffers the last one left in the caches instead of
    /// in a local controller's untouched since it was built.
    pub(crate) fn take_qp_workspace_from(&mut self, other: &mut Local) {
        // Every field named, so that one added to `Local` is placed on a side.
        let Local {
            // The local model's own.
            model: _,
            settings: _,
            kalman: _,
            u_target: _,
            clarabel_settings: _,
            cones: _,
            state: _,
            y0_stacked: _,
            input_deviation: _,
            gradient_input: _,
            prediction_input: _,
            sample_vectors: _,
            // The QP workspace.
            qp,
            p_csc,
            p_csc_current,
            a_csc,
            solver,
            active_set,
            q_vec,
            b_vec,
            row_sources,
            free_offset,
            linear_term,
            weighted_error,
            prediction_panels,
        } = self;
        std::mem::swap(qp, &mut other.qp);
        std::mem::swap(p_csc, &mut other.p_csc);
        std::mem::swap(p_csc_current, &mut other.p_csc_current);
        std::mem::swap(a_csc, &mut other.a_csc);
        std::mem::swap(solver, &mut other.solver);
        std::mem::swap(active_set, &mut other.active_set);
        std::mem::swap(q_vec, &mut other.q_vec);
        std::mem::swap(b_vec, &mut other.b_vec);
        std::mem::swap(row_sources, &mut other.row_sources);
        std::mem::swap(free_offset, &mut other.free_offset);
        std::mem::swap(linear_term, &mut other.linear_term);
        std::mem::swap(weighted_error, &mut other.weighted_error);
        std::mem::swap(prediction_panels, &mut other.prediction_panels);
    }
}

#[cfg(test)]
impl Local {
    /// Tests only: `Φ` (`phi`, formed for a time-invariant prediction only), the
    /// step-response stack (`s_free`), `S` (`s`), `H` (`h`) and the free-response
    /// offset.
    pub(crate) fn prediction_matrices(
        &self,
    ) -> (
        std::collections::HashMap<&'static str, DMatrix<f64>>,
        Option<&DVector<f64>>,
    ) {
        let qp = &self.qp;
        let matrices = [
            ("phi", qp.phi.clone()),
            ("s_free", qp.s_free.clone()),
            ("s", qp.s.view().into_owned()),
            ("h", qp.h.clone()),
        ];
        (matrices.into_iter().collect(), self.free_offset.as_ref())
    }

    /// Tests only: the free response of the last sample's QP data.
    pub(crate) fn free_response(&self) -> &[f64] {
        &self.row_sources[self.model.nu()..]
    }
}
