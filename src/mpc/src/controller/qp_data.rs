//! The per-sample QP data of a [`Local`] controller: the right-hand sides, the free
//! response and the linear term, from the small constant products refreshed whenever
//! the prediction changes.

use super::{Local, LtvSteps, PREDICTION_BLOCK};
use crate::active_set::lane_dot;
use multiversion::multiversion;
use nalgebra::DVector;

/// `m[start .. start + W]` as an array (fixed-length loops over it vectorise).
#[inline(always)]
fn block_of<const W: usize>(m: &[f64], start: usize) -> &[f64; W] {
    m[start..start + W]
        .try_into()
        .expect("block inside the slice")
}

/// Whether the stacked reference `r` (rows of `ny`) is the same row over the horizon
/// (set-point tracking: the linear term from the small map of the condensing).
pub(super) fn held_over_horizon(r: &[f64], ny: usize) -> bool {
    r[ny..]
        .iter()
        .zip(&r[..r.len() - ny])
        .fold(true, |same, (a, b)| same & (a == b))
}

/// `g ← Sᵀw` for the dynamic matrix `S` (column-major, `w.len()` rows), each entry a
/// [`lane_dot`] from the first row of the column's move rounded down to a multiple of
/// four: the rows before are zero in `S` (move `m` enters at step `m / nu`), and
/// dropping exact zero terms from the start of a lane keeps every bit. Compiled for
/// AVX2 as well, chosen at run time (the same operations in the same order, so the same
/// bits).
#[multiversion(targets("x86_64+avx2"))]
fn transposed_product(s: &[f64], w: &[f64], g: &mut [f64], nu: usize, ny: usize) {
    let rows = w.len();
    for (m, (gi, column)) in g.iter_mut().zip(s.chunks_exact(rows)).enumerate() {
        let first = ((m / nu) * ny).min(rows) / 4 * 4;
        *gi = lane_dot(&column[first..], &w[first..]);
    }
}

/// The free response `f` (one row per prediction row, `r.len()` rows) from the panels of
/// [`Local::refresh_prediction_maps`] and their input `v`, and `c₀ = (f − R)ᵀQy(f − R)`,
/// one block of [`PREDICTION_BLOCK`] rows at a time in registers. Compiled for AVX2 as
/// well, chosen at run time: the same operations in the same order, so the same bits.
#[multiversion(targets("x86_64+avx2"))]
fn free_response(panels: &[f64], v: &[f64], r: &[f64], qy: &[f64], f: &mut [f64]) -> f64 {
    let rows = r.len();
    // c₀ in PREDICTION_BLOCK partial sums (independent additions).
    let mut c0_partial = [0.0; PREDICTION_BLOCK];
    let mut c0 = 0.0;
    let panel_len = v.len() * PREDICTION_BLOCK;
    for (p, panel) in panels.chunks_exact(panel_len).enumerate() {
        let mut columns = panel.chunks_exact(PREDICTION_BLOCK).zip(v.iter());
        let mut fb = [0.0; PREDICTION_BLOCK];
        if let Some((column, &v0)) = columns.next() {
            let column: &[f64; PREDICTION_BLOCK] = column.try_into().expect("whole block");
            for l in 0..PREDICTION_BLOCK {
                fb[l] = column[l] * v0;
            }
        }
        for (column, &vj) in columns {
            let column: &[f64; PREDICTION_BLOCK] = column.try_into().expect("whole block");
            for l in 0..PREDICTION_BLOCK {
                fb[l] += column[l] * vj;
            }
        }
        let i0 = p * PREDICTION_BLOCK;
        if i0 + PREDICTION_BLOCK <= rows {
            let rb: &[f64; PREDICTION_BLOCK] = block_of(r, i0);
            let qb: &[f64; PREDICTION_BLOCK] = block_of(qy, i0);
            for l in 0..PREDICTION_BLOCK {
                let e = fb[l] - rb[l];
                c0_partial[l] += e * (qb[l] * e);
            }
            f[i0..i0 + PREDICTION_BLOCK].copy_from_slice(&fb);
        } else {
            // The rows of the last, partial block, one by one.
            for (l, &fk) in fb.iter().enumerate().take(rows - i0) {
                let e = fk - r[i0 + l];
                c0 += e * (qy[i0 + l] * e);
                f[i0 + l] = fk;
            }
        }
    }
    c0 += c0_partial.iter().sum::<f64>();
    c0
}

/// `c₀ = (f − R)ᵀQy(f − R)`, from exact squares, in four lanes (`k mod 4`).
fn cost_constant(f: &[f64], r: &[f64], qy: &[f64]) -> f64 {
    let mut lanes = [0.0f64; 4];
    for (k, ((fk, rk), q)) in f.iter().zip(r).zip(qy).enumerate() {
        let e = fk - rk;
        lanes[k % 4] += e * (q * e);
    }
    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3])
}

impl Local {
    /// Whether the QP's gradient map is that of its prediction (see
    /// [`held_over_horizon`]).
    pub(crate) fn has_gradient_map(&self) -> bool {
        self.qp.gradient_map_current
    }

    /// Whether the QP's free response comes from the steps of its prediction (see
    /// [`Local::fill_qp_data`]).
    pub(crate) fn has_time_varying_prediction(&self) -> bool {
        self.qp.time_varying
    }

    /// The panels of the free response `f = [Φ, s, 1⊗y0, offset] [x̂; u[k−1] − u0; 1; 1]`
    /// (`prediction_panels`), refreshed whenever a prediction with one model throughout
    /// or its offset changes (construction, [`Local::set_time_varying_prediction`]; a
    /// time-varying prediction's free response comes from its steps). The small
    /// constant products behind the linear term, `g = G [x̂; u[k−1] − u0; y0 − r] + g₀`
    /// with `G = SᵀQy [Φ, s, 1⊗I]` (nz × (n + nu + ny), about 10 × 10) and `g₀ = SᵀQy
    /// offset` for a reference held over the horizon, come with the condensing: per
    /// sample an nz × (n + nu + ny) product instead of one over all ny·Np prediction
    /// rows. Each of their entries is one sum over the prediction rows in row order, as
    /// `SᵀQy(f − R)` would be formed, so `g` agrees with the direct product to rounding
    /// (a few ulps of the largest term).
    pub(crate) fn refresh_prediction_maps(&mut self) {
        let qp = &self.qp;
        let rows = qp.s.nrows();
        let n = qp.phi.ncols();
        let nu = qp.s_free.ncols();
        let offset = self.free_offset.as_ref().map(|o| o.as_slice());
        // The panels of [Φ, s, 1⊗y0, offset] (sized once; the offset column comes and
        // goes with the offset).
        let columns = n + nu + 1 + usize::from(offset.is_some());
        let padded = rows.div_ceil(PREDICTION_BLOCK) * PREDICTION_BLOCK;
        self.prediction_panels.resize(padded * columns, 0.0);
        self.prediction_input.resize(columns, 1.0);
        // Column j of the panels from its source column (contiguous), a block of
        // PREDICTION_BLOCK rows at a time; the rows past the last zero.
        let y0 = self.y0_stacked.as_slice();
        for j in 0..columns {
            let source: &[f64] = if j < n {
                &qp.phi.as_slice()[j * rows..(j + 1) * rows]
            } else if j < n + nu {
                &qp.s_free.as_slice()[(j - n) * rows..(j - n + 1) * rows]
            } else if j == n + nu {
                &y0[..rows]
            } else {
                offset.map_or(&[][..], |o| &o[..rows])
            };
            let panels = self
                .prediction_panels
                .chunks_exact_mut(columns * PREDICTION_BLOCK);
            for (block, panel) in panels.enumerate() {
                let target = &mut panel[j * PREDICTION_BLOCK..(j + 1) * PREDICTION_BLOCK];
                let first = block * PREDICTION_BLOCK;
                let from = source.get(first..).unwrap_or(&[]);
                let len = from.len().min(PREDICTION_BLOCK);
                target[..len].copy_from_slice(&from[..len]);
                target[len..].fill(0.0);
            }
        }
    }

    /// Per-sample QP data: fills `q_vec`, `b_vec`, the free response `f` (in
    /// `row_sources`) and the linear term `g` (`linear_term`); returns the constant `c₀`
    /// of the cost. Work O(Np·ny·(nx + ny + nu)) plus one multiply-add per constraint row;
    /// no allocation. One pass over the prediction rows, [`PREDICTION_BLOCK`] at a time,
    /// with each block in registers: the free response `f = Φ x̂ + s (u[k−1] − u0) + 1⊗y0
    /// (+ offset)` and `c₀ = (f − R)ᵀQy(f − R)` from it (exact squares, no cancellation);
    /// `g` from the small constant products of [`Local::refresh_prediction_maps`] when the
    /// reference is held over the horizon (set-point tracking) and the condensing formed
    /// them, else with a pass over the rows of `S` ([`transposed_product`]). A
    /// time-varying prediction's free response comes from its steps instead
    /// ([`LtvSteps::free_response`]; `steps` must then hold this controller's
    /// prediction: `Scheduling::steps_holding`).
    pub(super) fn fill_qp_data(
        &mut self,
        x: &DVector<f64>,
        u_last: &DVector<f64>,
        r: &DVector<f64>,
        steps: Option<&mut LtvSteps>,
    ) -> f64 {
        let ny = self.model.ny();
        debug_assert_eq!(r.len(), ny * self.settings.prediction_horizon);
        let nu = self.model.nu();
        let nc = self.settings.control_horizon;
        let qp = &self.qp;
        for ((d, u), u0) in self
            .input_deviation
            .iter_mut()
            .zip(u_last.iter())
            .zip(self.model.u0.iter())
        {
            *d = u - u0;
        }
        let n = x.len();
        let v = &mut self.prediction_input;
        v[..n].copy_from_slice(x.as_slice());
        v[n..n + nu].copy_from_slice(&self.input_deviation);
        // (the entries for 1⊗y0 and the offset stay 1)
        let (qy, r) = (qp.qy.as_slice(), r.as_slice());
        let (sources_u, f) = self.row_sources.split_at_mut(nu);
        sources_u.copy_from_slice(u_last.as_slice());
        let mut c0 = match (qp.time_varying, steps) {
            (false, _) => free_response(&self.prediction_panels, v, r, qy, f),
            (true, Some(steps)) => {
                steps.free_response(
                    x.as_slice(),
                    &self.input_deviation,
                    self.model.y0.as_slice(),
                    f,
                );
                cost_constant(f, r, qy)
            }
            // A stale prediction (its condensing failed; `Mpc::compute_move` before the
            // next sample condenses again): no free response, and a QP on NaN data
            // fails instead of answering for another prediction.
            (true, None) => {
                f.fill(f64::NAN);
                f64::NAN
            }
        };
        // g: the small map on [x̂; u[k−1] − u0; y0 − r] when the reference is held and
        // the condensing formed it (y0 − r first: no cancellation between two large
        // terms of g), else SᵀQy(f − R) in one pass over the rows of S.
        let g = self.linear_term.as_mut_slice();
        if qp.gradient_map_current && held_over_horizon(r, ny) {
            let input = &mut self.gradient_input;
            input[..n].copy_from_slice(x.as_slice());
            input[n..n + nu].copy_from_slice(&self.input_deviation);
            for ((v, &ri), &y0) in input[n + nu..].iter_mut().zip(&r[..ny]).zip(&self.model.y0) {
                *v = y0 - ri;
            }
            g.copy_from_slice(&qp.gradient_constant);
            for (column, &v) in qp
                .gradient_map
                .as_slice()
                .chunks_exact(g.len())
                .zip(input.iter())
            {
                for (gi, mi) in g.iter_mut().zip(column) {
                    *gi += mi * v;
                }
            }
        } else {
            let weighted_error = &mut self.weighted_error;
            for ((w, (fk, rk)), q) in weighted_error.iter_mut().zip(f.iter().zip(r)).zip(qy) {
                *w = q * (fk - rk);
            }
            transposed_product(qp.s.as_slice(), weighted_error, g, nu, ny);
        }
        let total_mult: f64 = qp.mult.iter().sum();
        for i in 0..nu {
            let du_t = u_last[i] - self.u_target[i];
            c0 += total_mult * qp.qu[i] * du_t * du_t;
            let mut w = total_mult;
            for l in 0..nc {
                g[l * nu + i] += w * qp.qu[i] * du_t;
                w -= qp.mult[l];
            }
        }
        for (q, v) in self.q_vec.iter_mut().zip(g.iter()) {
            *q = 2.0 * v / qp.objective_scale;
        }
        let sources = &self.row_sources;
        for (b, m) in self.b_vec.iter_mut().zip(&qp.row_maps) {
            *b = m.constant + m.coef * sources[m.index];
        }
        c0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::LtvSteps;
    use crate::MpcSettings;
    use nalgebra::DMatrix;
    use twolink_lti::StateSpaceModel;

    /// `fill_qp_data` against the direct nalgebra products: `f = Φx̂ + s(u[k−1] − u0) +
    /// 1⊗y0 + offset` bit for bit (the block pass sums in `gemv`'s order),
    /// `g = SᵀQy(f − R)` — formed from the small constant products — to within a rounding
    /// bound (64 ε times the same sums of absolute values), and `c₀ = (f − R)ᵀQy(f − R)`
    /// to 1e-14 relative: for a reference held over the horizon (the small-product path)
    /// and a ramp (the preview path), also for a row count that is not a multiple of the
    /// block (2 outputs × 13 steps = 26 rows: a tail of 2) and with a free-response
    /// offset.
    #[test]
    fn qp_data_match_the_direct_products() {
        let a = DMatrix::from_row_slice(3, 3, &[0.9, 0.1, 0.0, -0.05, 0.8, 0.2, 0.0, 0.1, 0.7]);
        let b = DMatrix::from_row_slice(3, 2, &[0.1, 0.0, 0.3, 0.2, -0.1, 0.4]);
        let c = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.5, 0.0, 1.0, -0.3]);
        let mut model = StateSpaceModel::new(0.1, a, b, c, DMatrix::zeros(2, 2)).unwrap();
        model.u0 = DVector::from_vec(vec![0.3, -1.1]);
        model.y0 = DVector::from_vec(vec![2.0, -0.7]);
        let mut s = MpcSettings::for_model(&model);
        s.prediction_horizon = 13;
        s.control_horizon = 3;
        s.y_max = vec![1.5, f64::INFINITY];
        let mut mpc = Local::new(model, s).unwrap();
        let rows = 26;
        // The same model at every step, with offsets eₜ, hₜ: a free-response offset.
        let (a, b, c) = {
            let k = mpc.estimator();
            (k.a.clone(), k.b.clone(), k.c.clone())
        };
        let n = a.nrows();
        let mut steps = LtvSteps::new(n, 2, 2, 13, 3, mpc.qp_variables());
        for t in 0..13 {
            let e = DVector::from_fn(n, |i, _| 1e-3 * ((t * n + i) as f64).sin());
            let h = DVector::from_fn(2, |i, _| 1e-3 * ((t * 2 + i) as f64).cos());
            steps.set_step(t, &a, &b, &c, Some((&e, &h)));
        }
        steps.offsets = true;
        let kind = crate::controller::ltv::PredictionKind {
            mode: crate::controller::ltv::Condensing::Full,
            with_map: true,
            time_varying: false,
        };
        mpc.set_time_varying_prediction(&mut steps, kind, None)
            .unwrap();
        let x = DVector::from_vec(vec![0.31, -0.72, 1.3, 0.05, -0.4]);
        let u_last = DVector::from_vec(vec![0.9, -0.2]);
        let ramp = DVector::from_fn(rows, |i, _| 0.1 * i as f64 - 0.6);
        let held = DVector::from_fn(rows, |i, _| [1.7, -0.4][i % 2]);
        for r in [ramp, held] {
            let c0 = mpc.fill_qp_data(&x, &u_last, &r, None);
            let qp = &mpc.qp;
            let du = &u_last - &mpc.model.u0;
            let y0 = DVector::from_fn(rows, |i, _| mpc.model.y0[i % 2]);
            let offset = mpc.free_offset.as_ref().unwrap();
            let mut f = DVector::zeros(rows);
            f.gemv(1.0, &qp.phi, &x, 0.0);
            f.gemv(1.0, &qp.s_free, &du, 1.0);
            f += &y0;
            f += offset;
            let w = DVector::from_fn(rows, |i, _| qp.qy[i] * (f[i] - r[i]));
            let mut g = DVector::zeros(qp.s.view().ncols());
            g.gemv_tr(1.0, &qp.s.view(), &w, 0.0);
            // Σ|terms| of each entry of g, the scale of its rounding error.
            let terms = qp.phi.abs() * x.abs()
                + qp.s_free.abs() * du.abs()
                + y0.abs()
                + r.abs()
                + offset.abs();
            let scale = qp.s.view().abs().tr_mul(&terms.component_mul(&qp.qy));
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&mpc.row_sources[2..]), bits(f.as_slice()));
            assert_eq!(&mpc.row_sources[..2], u_last.as_slice());
            // `linear_term` is g plus the input-weight term (zero input weights by default).
            assert!(qp.qu.iter().all(|&q| q == 0.0));
            for k in 0..g.len() {
                let error = (mpc.linear_term[k] - g[k]).abs();
                assert!(
                    error <= 64.0 * f64::EPSILON * scale[k],
                    "g[{k}] = {} vs {} (bound {})",
                    mpc.linear_term[k],
                    g[k],
                    64.0 * f64::EPSILON * scale[k]
                );
            }
            let c0_direct = (&f - &r).dot(&w);
            assert!(
                (c0 - c0_direct).abs() <= 1e-14 * c0_direct.abs(),
                "{c0} vs {c0_direct}"
            );
        }
    }
}
