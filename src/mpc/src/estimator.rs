//! MATLAB's default MPC state estimator: the plant model augmented with an integrated
//! white-noise output disturbance on each measured output, and a steady-state Kalman
//! filter giving the filtered estimate `x[k|k]`.
//!
//! Augmented model (deviation variables, `δu = u − u0`):
//!
//! ```text
//! ⎡x ⎤        ⎡A 0⎤ ⎡x ⎤   ⎡B⎤        ⎡B w_u⎤
//! ⎣xd⎦[k+1] = ⎣0 I⎦ ⎣xd⎦ + ⎣0⎦ δu  +  ⎣ w_d ⎦                               (E1)
//!
//! y[k] = [C I] [x; xd] + y0 + v
//! ```
//!
//! Noise model (MATLAB's default, documented in "Controller State Estimation"), in
//! scaled units (each signal divided by its scale factor `s_u`, `s_y`): unit white noise
//! `w_u` added to each manipulated variable (so it enters through `B`), unit white noise
//! `w_d` driving each output-disturbance integrator, and unit white measurement noise
//! `v`; all mutually uncorrelated. The integrator is the continuous `1/s` discretised at
//! `Ts` (MATLAB's `setoutdist` example: `tf(0.5, [1 0])` at Ts = 0.1 becomes B = 0.05), so
//! its noise gain is `Ts`. In engineering units, with `S_u = diag(s_u)`, `S_y = diag(s_y)`:
//!
//! ```text
//! Q = blkdiag(σ_u² B S_u² Bᵀ, σ_d² Ts² S_y²),   R = σ_v² S_y²,   N = 0        (E2)
//! ```
//!
//! with the variances of [`crate::EstimatorSettings`] (all 1 by default) and the scale
//! factors of [`crate::MpcSettings`]. The a-priori
//! error covariance `P` solves the filter DARE
//! `P = Aₐ P Aₐᵀ − Aₐ P Cₐᵀ (Cₐ P Cₐᵀ + R)⁻¹ Cₐ P Aₐᵀ + Q` (solved by
//! [`crate::dare::solve_dare`] on the dual pair), and the innovation gain is
//! `M = P Cₐᵀ (Cₐ P Cₐᵀ + R)⁻¹` (MATLAB's `M`; its `L = Aₐ M`). Per sample:
//!
//! ```text
//! x[k|k]   = x[k|k-1] + M (y[k] − Cₐ x[k|k-1] − y0)                            (E3)
//! x[k+1|k] = Aₐ x[k|k] + Bₐ (u[k] − u0)
//! ```
//!
//! The integrators make tracking offset-free: at a steady state the innovation is zero,
//! so the disturbance estimate absorbs any constant model error.
//!
//! # Input disturbances
//! With [`crate::DisturbanceModel::Input`] the integrators act on the manipulated
//! variables instead (MATLAB's `setindist` with integrated white noise), one per input:
//!
//! ```text
//! ⎡x ⎤        ⎡A B⎤ ⎡x ⎤   ⎡B⎤
//! ⎣xd⎦[k+1] = ⎣0 I⎦ ⎣xd⎦ + ⎣0⎦ δu + noise,    y = [C 0] [x; xd] + y0 + v
//! ```
//!
//! with `Q = blkdiag(σ_u² B S_u² Bᵀ, σ_d² Ts² S_u²)` (the integrator's noise in scaled
//! input units) and `R` as above. The augmented state has `nx + nu` entries; the
//! offset-free property needs `nu = ny` and no plant zero at `z = 1` (detectability).

use crate::dare::{solve_dare, DareSolution};
use crate::{DisturbanceModel, EstimatorSettings, MpcError};
use nalgebra::{DMatrix, DVector};
use twolink_lti::StateSpaceModel;

/// The augmented model (E1) and its steady-state Kalman gain.
#[derive(Debug, Clone, PartialEq)]
pub struct SteadyStateKalman {
    /// `Aₐ`, (nx+ny) × (nx+ny).
    pub a: DMatrix<f64>,
    /// `Bₐ`, (nx+ny) × nu.
    pub b: DMatrix<f64>,
    /// `Cₐ`, ny × (nx+ny).
    pub c: DMatrix<f64>,
    /// Process noise covariance `Q` of (E2).
    pub q: DMatrix<f64>,
    /// Measurement noise covariance `R` of (E2).
    pub r: DMatrix<f64>,
    /// A-priori steady-state error covariance `P` (filter DARE solution).
    pub p: DMatrix<f64>,
    /// Innovation gain `M` of (E3), (nx+ny) × ny.
    pub m: DMatrix<f64>,
    /// Doubling iterations and relative residual of the DARE solve.
    pub dare_iterations: usize,
    pub dare_relative_residual: f64,
}

impl SteadyStateKalman {
    /// Build (E1)–(E2) from `model`, the noise variances and the scale factors of each
    /// input (`input_scale`, length nu) and output (`output_scale`, length ny), and solve
    /// the filter DARE.
    pub fn design(
        model: &StateSpaceModel,
        noise: &EstimatorSettings,
        input_scale: &[f64],
        output_scale: &[f64],
    ) -> Result<Self, MpcError> {
        let (nx, nu, ny) = (model.nx(), model.nu(), model.ny());
        let input_disturbance = noise.disturbance_model == DisturbanceModel::Input;
        if input_disturbance && nu != ny {
            return Err(MpcError::InvalidSettings {
                field: "estimator.disturbance_model",
                reason: format!(
                    "input disturbances need as many inputs as outputs for offset-free \
                     tracking (the model has {nu} inputs, {ny} outputs)"
                ),
            });
        }
        // One integrator per output (default) or per input.
        let nd = if input_disturbance { nu } else { ny };
        let n = nx + nd;
        let mut a = DMatrix::zeros(n, n);
        a.view_mut((0, 0), (nx, nx)).copy_from(&model.a);
        a.view_mut((nx, nx), (nd, nd)).fill_with_identity();
        let mut b = DMatrix::zeros(n, nu);
        b.view_mut((0, 0), (nx, nu)).copy_from(&model.b);
        let mut c = DMatrix::zeros(ny, n);
        c.view_mut((0, 0), (ny, nx)).copy_from(&model.c);
        if input_disturbance {
            a.view_mut((0, nx), (nx, nu)).copy_from(&model.b);
        } else {
            c.view_mut((0, nx), (ny, ny)).fill_with_identity();
        }

        let su2 = DMatrix::from_diagonal(&DVector::from_iterator(
            nu,
            input_scale
                .iter()
                .map(|s| s * s * noise.input_noise_variance),
        ));
        let sy2 = DVector::from_iterator(ny, output_scale.iter().map(|s| s * s));
        let mut q = DMatrix::zeros(n, n);
        q.view_mut((0, 0), (nx, nx))
            .copy_from(&(&model.b * su2 * model.b.transpose()));
        let ts2 = model.ts * model.ts;
        // The integrators' noise in the units of what they disturb.
        let sd2 = if input_disturbance {
            DVector::from_iterator(nu, input_scale.iter().map(|s| s * s))
        } else {
            sy2.clone()
        };
        q.view_mut((nx, nx), (nd, nd))
            .copy_from(&DMatrix::from_diagonal(
                &(&sd2 * (ts2 * noise.disturbance_noise_variance)),
            ));
        let r = DMatrix::from_diagonal(&(&sy2 * noise.measurement_noise_variance));

        // Filter DARE = control DARE of the dual pair (Aᵀ, Cᵀ).
        let DareSolution {
            x: p,
            iterations,
            relative_residual,
            ..
        } = solve_dare(&a.transpose(), &c.transpose(), &q, &r).map_err(|source| {
            MpcError::Estimator {
                reason: if input_disturbance {
                    "the augmented model (plant + input integrators) is not detectable: \
                     does the plant have a zero at z = 1 or unobservable unstable modes?"
                } else {
                    "the augmented model (plant + output integrators) is not detectable: \
                     does the plant have a pole at z = 1 or unobservable unstable modes?"
                }
                .into(),
                source,
            }
        })?;
        let s = &c * &p * c.transpose() + &r;
        let m = s
            .cholesky()
            .ok_or(MpcError::Estimator {
                reason: "innovation covariance C P Cᵀ + R is not positive definite".into(),
                source: crate::dare::DareError::RNotPositiveDefinite,
            })?
            .solve(&(&c * &p))
            .transpose();
        Ok(SteadyStateKalman {
            a,
            b,
            c,
            q,
            r,
            p,
            m,
            dare_iterations: iterations,
            dare_relative_residual: relative_residual,
        })
    }

    /// Number of augmented states `nx + ny` (`nx + nu` with input disturbances).
    pub fn n(&self) -> usize {
        self.a.nrows()
    }

    /// Measurement update (E3): filtered estimate from the prediction and the deviation
    /// measurement `y − y0`.
    pub fn correct(&self, x_pred: &DVector<f64>, y_dev: &DVector<f64>) -> DVector<f64> {
        let mut x_filt = DVector::zeros(self.n());
        let zeros = DVector::zeros(y_dev.len());
        self.correct_into(
            x_pred,
            y_dev,
            &zeros,
            &mut KalmanScratch::new(self),
            &mut x_filt,
        );
        x_filt
    }

    /// Time update (E3) with the applied deviation input `u − u0`.
    pub fn predict(&self, x_filt: &DVector<f64>, u_dev: &DVector<f64>) -> DVector<f64> {
        let mut x_next = DVector::zeros(self.n());
        let zeros = DVector::zeros(u_dev.len());
        self.predict_into(
            x_filt,
            u_dev,
            &zeros,
            &mut KalmanScratch::new(self),
            &mut x_next,
        );
        x_next
    }

    /// [`SteadyStateKalman::correct`] without allocating, from the absolute measurement
    /// `y` and the output offset `y0` (the same operations in the same order, so the same
    /// bits as `(y − y0) − Cₐ x` and `x + M (…)` with nalgebra's products).
    pub(crate) fn correct_into(
        &self,
        x_pred: &DVector<f64>,
        y: &DVector<f64>,
        y0: &DVector<f64>,
        scratch: &mut KalmanScratch,
        x_filt: &mut DVector<f64>,
    ) {
        let KalmanScratch {
            output,
            innovation,
            state,
            ..
        } = scratch;
        output.gemv(1.0, &self.c, x_pred, 0.0);
        for (((v, yi), oi), cx) in innovation
            .iter_mut()
            .zip(y.iter())
            .zip(y0.iter())
            .zip(output.iter())
        {
            *v = (yi - oi) - cx;
        }
        state.gemv(1.0, &self.m, innovation, 0.0);
        for ((xf, xp), correction) in x_filt.iter_mut().zip(x_pred.iter()).zip(state.iter()) {
            *xf = xp + correction;
        }
    }

    /// [`SteadyStateKalman::predict`] without allocating, from the absolute input `u` and
    /// the input offset `u0` (same bits as `Aₐ x + Bₐ (u − u0)`).
    pub(crate) fn predict_into(
        &self,
        x_filt: &DVector<f64>,
        u: &DVector<f64>,
        u0: &DVector<f64>,
        scratch: &mut KalmanScratch,
        x_next: &mut DVector<f64>,
    ) {
        scratch.affine_update(&self.a, &self.b, x_filt, u, u0, x_next);
    }
}

/// Vectors of the per-sample estimator updates, allocated once.
#[derive(Debug, Clone)]
pub(crate) struct KalmanScratch {
    /// Length ny: `Cₐ x`.
    output: DVector<f64>,
    /// Length ny: the innovation.
    innovation: DVector<f64>,
    /// Length nu: `u − u0`.
    input: DVector<f64>,
    /// Length n: `M · innovation` or `Bₐ (u − u0)`.
    state: DVector<f64>,
}

impl KalmanScratch {
    /// `x_next = A x + B (u − u0)` without allocating (the time update of the estimator's
    /// model, or of the first step of a time-varying prediction).
    pub(crate) fn affine_update(
        &mut self,
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        x: &DVector<f64>,
        u: &DVector<f64>,
        u0: &DVector<f64>,
        x_next: &mut DVector<f64>,
    ) {
        let KalmanScratch { input, state, .. } = self;
        for ((v, ui), oi) in input.iter_mut().zip(u.iter()).zip(u0.iter()) {
            *v = ui - oi;
        }
        state.gemv(1.0, b, input, 0.0);
        x_next.gemv(1.0, a, x, 0.0);
        for (xn, bu) in x_next.iter_mut().zip(state.iter()) {
            *xn += bu;
        }
    }

    pub(crate) fn new(kalman: &SteadyStateKalman) -> Self {
        let (ny, nu, n) = (kalman.c.nrows(), kalman.b.ncols(), kalman.n());
        KalmanScratch {
            output: DVector::zeros(ny),
            innovation: DVector::zeros(ny),
            input: DVector::zeros(nu),
            state: DVector::zeros(n),
        }
    }
}
