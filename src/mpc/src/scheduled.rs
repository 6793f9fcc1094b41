//! Gain-scheduled, linear time-varying (LTV) MPC on a [`ModelSet`]: local linear models
//! at several operating poses, sharing one state basis.
//!
//! # Prediction
//! At every sample the prediction over the horizon uses, for the transition from
//! `k+t` to `k+t+1`, the local model nearest to the pose the plant is expected at:
//! the measured pose for `t = 0`, the previewed reference `r[k+t]` for `t ≥ 1`
//! ([`ScheduledMpc::schedule`]). In the deviation coordinates of the estimator's model
//! `j` (augmented state `ξ = x_abs − X_j`, `X_m = [state_offset_m; 0]`), local model `m`
//! is affine:
//!
//! ```text
//! ξ[t+1] = Aₘ ξ[t] + Bₘ (u − u0_j) + eₘ,   eₘ = (I − Aₘ)(X_m − X_j) − Bₘ (u0_m − u0_j)
//! y[t+1] = y0_j + Cₘ ξ[t+1] + hₘ,           hₘ = (y0_m − y0_j) − Cₘ (X_m − X_j)
//! ```
//!
//! (`Aₘ`, `Bₘ`, `Cₘ` the augmented matrices of the estimator of [`crate::estimator`],
//! with the disturbance model of the settings). Condensing it gives the same `Φ`, step
//! responses and dynamic matrix `S` as [`Mpc`] — built by a recursion that, when every
//! step uses one model, performs exactly the operations of the single-model recursion —
//! plus an offset on the free response (`None` when all offsets equal `j`'s). The QP is
//! then the single-model one (weights, bounds, soft outputs, regularisation) on these
//! matrices, built by the same code: with identical local models the moves are
//! bit-identical to [`Mpc`]'s. The Hessian changes when the schedule does, so the
//! active-set solver is refactorised then (cold start); an unchanged schedule reuses it.
//!
//! # Estimator
//! Each local model has its own steady-state Kalman filter (input or output
//! disturbance integrators, offset-free as for [`Mpc`]); the sample uses the filter of
//! the model nearest to the measured pose. On a switch from `i` to `j` the estimate is
//! carried over in the common basis, `ξ_j = ξ_i + X_i − X_j` (the disturbance part
//! unchanged): no re-initialisation, the estimate means the same thing in both models.
//!
//! Why nearest-model (piecewise-constant) scheduling and not interpolated matrices: each
//! local model keeps its own estimator gain designed for it, and the switch is a jump of
//! the model only, not of the state; the measured bump on the move at a switch is
//! reported by the pipeline (`twolink paper`, section on scheduled MPC).

use crate::controller::{check_vec, Condensed};
use crate::{Mpc, MpcError, MpcSettings, MpcState, MpcStep};
use nalgebra::{DMatrix, DVector};
use twolink_lti::model_set::ModelSet;

/// The scheduled controller's dynamic state: which local model holds the estimate and
/// that model's [`MpcState`] (estimate in its deviation coordinates).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScheduledState {
    pub model: usize,
    pub local: MpcState,
}

/// A gain-scheduled LTV MPC (see the module documentation).
pub struct ScheduledMpc {
    set: ModelSet,
    /// One controller per local model: its estimator, and the QP of the last schedule
    /// it was the estimator's model for.
    local: Vec<Mpc>,
    /// `X_m`: the augmented state at each model's operating point in the common basis.
    offsets: Vec<DVector<f64>>,
    /// The schedule each local controller's QP was condensed for (`None`: its own LTI
    /// prediction, as built).
    condensed_for: Vec<Option<Vec<usize>>>,
    /// Which local controller holds the estimate.
    current: usize,
    /// The schedule of the last sample.
    last_schedule: Vec<usize>,
    /// Samples whose schedule differed from the previous one (QP recondensed).
    recondensed: u64,
}

impl std::fmt::Debug for ScheduledMpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ScheduledMpc")
            .field("models", &self.local.len())
            .field("current", &self.current)
            .finish_non_exhaustive()
    }
}

impl ScheduledMpc {
    /// One [`Mpc`] per local model with the same `settings` (scale factors, weights,
    /// bounds, estimator). The models must share a state basis (see
    /// [`twolink_lti::model_set`]); the set is validated again here.
    pub fn new(set: ModelSet, settings: MpcSettings) -> Result<Self, MpcError> {
        set.validate()?;
        let local = set
            .models
            .iter()
            .map(|l| Mpc::new(l.model.clone(), settings.clone()))
            .collect::<Result<Vec<_>, _>>()?;
        let offsets = set
            .models
            .iter()
            .zip(&local)
            .map(|(l, mpc)| {
                let mut x = DVector::zeros(mpc.estimator().n());
                x.rows_mut(0, l.state_offset.len())
                    .copy_from_slice(&l.state_offset);
                x
            })
            .collect();
        let n = local.len();
        Ok(ScheduledMpc {
            set,
            local,
            offsets,
            condensed_for: vec![None; n],
            current: 0,
            last_schedule: Vec::new(),
            recondensed: 0,
        })
    }

    /// The model set.
    pub fn model_set(&self) -> &ModelSet {
        &self.set
    }

    /// The settings (those of every local controller).
    pub fn settings(&self) -> &MpcSettings {
        self.local[0].settings()
    }

    /// Sample time (s).
    pub fn ts(&self) -> f64 {
        self.local[0].ts()
    }

    /// The local model of each prediction step of the last sample (index into the set).
    pub fn last_schedule(&self) -> &[usize] {
        &self.last_schedule
    }

    /// Samples so far whose schedule differed from the previous sample's.
    pub fn recondensed_samples(&self) -> u64 {
        self.recondensed
    }

    /// The local model of each transition of the horizon: `t = 0` at the measured pose
    /// `y`, `t ≥ 1` at the reference row `t − 1` of the stacked reference `r`.
    pub fn schedule(&self, y: &[f64], r: &[f64]) -> Vec<usize> {
        let ny = y.len();
        let np = self.settings().prediction_horizon;
        let mut schedule = Vec::with_capacity(np);
        schedule.push(self.set.nearest(y));
        for t in 1..np {
            schedule.push(self.set.nearest(&r[(t - 1) * ny..t * ny]));
        }
        schedule
    }

    /// One sample with the reference held over the horizon (as [`Mpc::step`]).
    pub fn step(&mut self, measured_y: &[f64], reference: &[f64]) -> Result<MpcStep, MpcError> {
        let m = &self.local[self.current];
        check_vec("reference", reference, &m.model().outputs, m.model().ny())?;
        self.step_with_preview(measured_y, reference)
    }

    /// One sample with reference preview (rows `r[k+1], r[k+2], …`, as
    /// [`Mpc::step_with_preview`]): the estimator of the model at the measured pose,
    /// the LTV prediction along the schedule, the move, the time update. Errors (nothing
    /// changes) on wrong lengths or non-finite values.
    pub fn step_with_preview(
        &mut self,
        measured_y: &[f64],
        reference: &[f64],
    ) -> Result<MpcStep, MpcError> {
        let m = &self.local[self.current];
        let y = check_vec("measured_y", measured_y, &m.model().outputs, m.model().ny())?;
        let r = m.checked_reference_stack(reference)?;
        let schedule = self.schedule(y.as_slice(), r.as_slice());
        let j = schedule[0];
        self.hand_over(j);
        if self.condensed_for[j].as_deref() != Some(&schedule[..]) {
            let (qp, offset) = self.condense(j, &schedule);
            self.local[j].set_prediction(qp, offset)?;
            self.condensed_for[j] = Some(schedule.clone());
        }
        if schedule != self.last_schedule {
            self.recondensed += 1;
        }
        self.last_schedule = schedule;
        Ok(self.local[j].step_stacked(&y, &r))
    }

    /// Move the estimate to local model `j`: `ξ_j = ξ_i + X_i − X_j`.
    fn hand_over(&mut self, j: usize) {
        let i = self.current;
        if i == j {
            return;
        }
        let mut state = self.local[i].state().clone();
        let shift = &self.offsets[i] - &self.offsets[j];
        for (x, d) in state.x_predicted.iter_mut().zip(shift.iter()) {
            *x += d;
        }
        *self.local[j].state_mut() = state;
        self.current = j;
    }

    /// The LTV prediction along `schedule` in the deviation coordinates of model `j`, and
    /// the offset of its free response (see the module documentation).
    fn condense(&self, j: usize, schedule: &[usize]) -> (Condensed, Option<DVector<f64>>) {
        let settings = self.local[j].settings();
        let (np, nc) = (settings.prediction_horizon, settings.control_horizon);
        let model_j = self.local[j].model();
        let (nu, ny) = (model_j.nu(), model_j.ny());
        let n = self.local[j].estimator().n();
        let same_offsets = |m: usize| {
            let a = self.local[m].model();
            self.offsets[m] == self.offsets[j] && a.u0 == model_j.u0 && a.y0 == model_j.y0
        };
        let offsets = !schedule.iter().all(|&m| same_offsets(m));
        // e_t and h_t of each step (zero when every offset equals j's).
        let (e, h): (Vec<DVector<f64>>, Vec<DVector<f64>>) = if offsets {
            schedule
                .iter()
                .map(|&m| {
                    let k = self.local[m].estimator();
                    let dx = &self.offsets[m] - &self.offsets[j];
                    let du0 = &self.local[m].model().u0 - &model_j.u0;
                    let dy0 = &self.local[m].model().y0 - &model_j.y0;
                    let e = &dx - &k.a * &dx - &k.b * du0;
                    let h = dy0 - &k.c * &dx;
                    (e, h)
                })
                .unzip()
        } else {
            (Vec::new(), Vec::new())
        };
        let mut phi = DMatrix::zeros(ny * np, n);
        let mut s_free = DMatrix::zeros(ny * np, nu);
        let mut s = DMatrix::zeros(ny * np, nu * nc);
        let mut offset = offsets.then(|| DVector::zeros(ny * np));
        for i in 0..np {
            // G = Cᵢ Aᵢ Aᵢ₋₁ … (p factors); the running sum Σ G B over p is the effect of
            // a move at step i − p on y[k+i+1]. With one model: C A^p and s_(p+1), in the
            // single-model recursion's order of operations.
            let mut g = self.local[schedule[i]].estimator().c.clone();
            let mut run = DMatrix::zeros(ny, nu);
            let mut affine = offset.as_ref().map(|_| h[i].clone());
            for p in 0..=i {
                let m = i - p;
                let k = self.local[schedule[m]].estimator();
                run += &g * &k.b;
                if m < nc {
                    s.view_mut((i * ny, m * nu), (ny, nu)).copy_from(&run);
                }
                if let Some(a) = affine.as_mut() {
                    *a += &g * &e[m];
                }
                g = &g * &k.a;
            }
            phi.view_mut((i * ny, 0), (ny, n)).copy_from(&g);
            s_free.view_mut((i * ny, 0), (ny, nu)).copy_from(&run);
            if let (Some(o), Some(a)) = (offset.as_mut(), affine) {
                o.rows_mut(i * ny, ny).copy_from(&a);
            }
        }
        (
            Condensed::from_prediction(phi, s_free, s, settings, nu, ny),
            offset.take(),
        )
    }

    /// Start from rest at the measured pose under `u_last` (as [`Mpc::start_at_rest`],
    /// with the local model nearest to `measured_y`).
    pub fn start_at_rest(&mut self, measured_y: &[f64], u_last: &[f64]) -> Result<(), MpcError> {
        let ny = self.local[0].model().ny();
        if measured_y.len() == ny && measured_y.iter().all(|v| v.is_finite()) {
            let j = self.set.nearest(measured_y);
            self.local[j].start_at_rest(measured_y, u_last)?;
            self.current = j;
            Ok(())
        } else {
            // The local controller's checks name the problem.
            self.local[self.current].start_at_rest(measured_y, u_last)
        }
    }

    /// Let samples pass with no measurement (as [`Mpc::advance_without_measurement`],
    /// with the model that holds the estimate).
    pub fn advance_without_measurement(&mut self, samples: u64) -> Result<(), MpcError> {
        self.local[self.current].advance_without_measurement(samples)
    }

    /// Back to the initial state (model 0's nominal point).
    pub fn reset(&mut self) {
        for m in &mut self.local {
            m.reset();
        }
        self.current = 0;
        self.last_schedule.clear();
    }

    /// The dynamic state (serialisable).
    pub fn state(&self) -> ScheduledState {
        ScheduledState {
            model: self.current,
            local: self.local[self.current].state().clone(),
        }
    }

    /// Restore a state from [`ScheduledMpc::state`] (index and lengths checked).
    pub fn set_state(&mut self, state: ScheduledState) -> Result<(), MpcError> {
        if state.model >= self.local.len() {
            return Err(MpcError::InvalidState {
                reason: format!(
                    "local model {} of a set of {}",
                    state.model,
                    self.local.len()
                ),
            });
        }
        self.local[state.model].set_state(state.local)?;
        self.current = state.model;
        Ok(())
    }
}
