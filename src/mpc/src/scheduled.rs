//! Gain-scheduled, linear time-varying (LTV) MPC on a [`ModelSet`]: local linear models
//! at several operating poses, sharing one state basis.
//!
//! # Prediction
//! At every sample the prediction over the horizon uses, for the transition from
//! `k+t` to `k+t+1`, a model for the pose the plant is expected at: for `t = 0` the
//! estimator's model `j` (nearest to the measured pose), for `t ≥ 1` the model at the
//! previewed reference `r[k+t]` ([`ScheduledMpc::weights`]: when the operating poses
//! form a tensor grid, as the identification campaign's, the multilinear interpolation
//! of the affine maps of the cell's corner models, continuous in the pose; otherwise the
//! nearest model, e.g. for the physics set linearised at every reference sample). In the deviation coordinates of `j` (augmented state
//! `ξ = x_abs − X_j`, `X_m = [state_offset_m; 0]`), local model `m` is affine:
//!
//! ```text
//! ξ[t+1] = Aₘ ξ[t] + Bₘ (u − u0_j) + eₘ,   eₘ = (I − Aₘ)(X_m − X_j) − Bₘ (u0_m − u0_j)
//! y[t+1] = y0_j + Cₘ ξ[t+1] + hₘ,           hₘ = (y0_m − y0_j) − Cₘ (X_m − X_j)
//! ```
//!
//! (`Aₘ`, `Bₘ`, `Cₘ` the augmented matrices of the estimator of [`crate::estimator`],
//! with the disturbance model of the settings); an interpolated step averages `Aₘ`, `Bₘ`,
//! `Cₘ`, `eₘ`, `hₘ` with the weights (the weighted mean of the affine maps). A step
//! whose weights fall on one model, or on bit-identical ones, uses that model's matrices
//! as they are. Condensing it gives the `Φ`, step responses and dynamic matrix `S` of
//! [`Mpc`]'s QP plus an offset on the free response (`None` when all offsets equal
//! `j`'s); the QP is then the single-model one (weights, bounds, soft outputs,
//! regularisation) on these matrices, condensed by the code that condenses [`Mpc::new`]'s
//! time-invariant prediction (so identical local models give moves bit-identical to
//! [`Mpc`]'s): in place by forward recursions, O(Np·Nu) block products, no allocation,
//! and the active-set solver refactorised (cold start) in its own buffers (see
//! `controller/ltv.rs`; a unit test checks it against the prediction and the Hessian
//! built densely from their definitions); an unchanged schedule reuses the QP.
//!
//! # Estimator
//! Each local model has its own steady-state Kalman filter (input or output
//! disturbance integrators, offset-free as for [`Mpc`]); the sample uses the filter of
//! the model nearest to the measured pose. On a switch from `i` to `j` the estimate is
//! carried over in the common basis, `ξ_j = ξ_i + X_i − X_j` (the disturbance part
//! unchanged): no re-initialisation, the estimate means the same thing in both models.
//!
//! Why the estimator switches (nearest model) while the prediction interpolates: each
//! local model keeps the Kalman gain designed for it, and a switch is a jump of the
//! gain only, not of the state; the prediction, whose jumps would move the whole
//! horizon at once, is continuous. Nearest-model prediction was tried first: on the 0.4 m
//! circle the piecewise-affine prediction made the moves chatter at the rate bound (the
//! measured bump is reported by the pipeline, `twolink paper`, scheduled-MPC section).
//!
//! Interpolation: multilinear on a grid rather than inverse-distance weights. Shepard /
//! Franke–Little weights (tried) are flat near each model and steep between them, so the
//! predicted dynamics changed fast along the horizon.

use crate::controller::{check_vec, LtvSteps};
use crate::{Mpc, MpcError, MpcSettings, MpcState, MpcStep};
use nalgebra::{DMatrix, DVector};
use twolink_lti::model_set::ModelSet;

/// Per prediction step: `(model, weight)` pairs.
pub type Schedule = Vec<Vec<(usize, f64)>>;

/// Operating poses that form a full tensor grid (every combination of the distinct
/// values per coordinate present once).
#[derive(Debug, Clone)]
struct Grid {
    /// Sorted distinct values per coordinate (at least two each).
    axes: Vec<Vec<f64>>,
    /// Model index of each grid node, row-major over the axes (last axis fastest).
    nodes: Vec<usize>,
}

impl Grid {
    fn of(set: &ModelSet) -> Option<Grid> {
        let dims = set.models.first()?.q.len();
        let mut axes = Vec::with_capacity(dims);
        for d in 0..dims {
            let mut values: Vec<f64> = set.models.iter().map(|m| m.q[d]).collect();
            values.sort_by(f64::total_cmp);
            values.dedup();
            if values.len() < 2 {
                return None;
            }
            axes.push(values);
        }
        let count: usize = axes.iter().map(Vec::len).product();
        if count != set.models.len() {
            return None;
        }
        let mut nodes = vec![usize::MAX; count];
        for (m, local) in set.models.iter().enumerate() {
            let mut flat = 0;
            for (d, axis) in axes.iter().enumerate() {
                let i = axis.iter().position(|&v| v == local.q[d])?;
                flat = flat * axis.len() + i;
            }
            if nodes[flat] != usize::MAX {
                return None;
            }
            nodes[flat] = m;
        }
        Some(Grid { axes, nodes })
    }

    /// Multilinear weights of the cell holding `pose` (clamped to the grid).
    fn weights(&self, pose: &[f64]) -> Vec<(usize, f64)> {
        // Per axis: lower node index and the fraction towards the upper one.
        let cells: Vec<(usize, f64)> = self
            .axes
            .iter()
            .zip(pose)
            .map(|(axis, &x)| {
                let upper = axis.partition_point(|&v| v <= x).clamp(1, axis.len() - 1);
                let (lo, hi) = (axis[upper - 1], axis[upper]);
                (upper - 1, ((x - lo) / (hi - lo)).clamp(0.0, 1.0))
            })
            .collect();
        let mut out = Vec::with_capacity(1 << cells.len());
        for corner in 0..(1usize << cells.len()) {
            let mut flat = 0;
            let mut w = 1.0;
            for (d, &(lo, t)) in cells.iter().enumerate() {
                let up = (corner >> d) & 1 == 1;
                flat = flat * self.axes[d].len() + lo + usize::from(up);
                w *= if up { t } else { 1.0 - t };
            }
            if w > 0.0 {
                out.push((self.nodes[flat], w));
            }
        }
        out
    }
}

/// The model of one prediction step: augmented matrices and offset terms `(e, h)`.
struct StepModel {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    offsets: Option<(DVector<f64>, DVector<f64>)>,
}

/// What a local controller's QP was condensed for.
#[derive(Debug, Clone, PartialEq)]
enum Prediction {
    /// The prediction of this schedule (at build: every step the controller's own model).
    For(Schedule),
    /// Nothing usable (a condensing failed): condense before the next solve.
    Stale,
}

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
    /// What each local controller's QP was condensed for.
    prediction: Vec<Prediction>,
    /// The horizon's step models and the condensing's scratch (one set of buffers).
    steps: LtvSteps,
    /// Offset terms `(eₘ, hₘ)` relative to the model `offset_terms_for`, per model
    /// (computed on first use).
    offset_terms: Vec<Option<(DVector<f64>, DVector<f64>)>>,
    offset_terms_for: usize,
    /// For each model, the first model bit-identical to it (matrices and offsets).
    canonical: Vec<usize>,
    /// The tensor grid of the operating poses, when they form one (multilinear
    /// interpolation); `None`: nearest model.
    grid: Option<Grid>,
    /// Which local controller holds the estimate.
    current: usize,
    /// The schedule of the last sample.
    last_schedule: Schedule,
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
        let same = |a: usize, b: usize| {
            let (x, y) = (&set.models[a], &set.models[b]);
            let (p, q) = (&x.model, &y.model);
            (p.a == q.a && p.b == q.b && p.c == q.c && p.u0 == q.u0 && p.y0 == q.y0)
                && x.state_offset == y.state_offset
                && local[a].estimator() == local[b].estimator()
        };
        let canonical: Vec<usize> = (0..n)
            .map(|m| (0..m).find(|&c| same(c, m)).unwrap_or(m))
            .collect();
        let np = settings.prediction_horizon;
        let prediction = (0..n)
            .map(|m| Prediction::For(vec![vec![(canonical[m], 1.0)]; np]))
            .collect();
        let grid = Grid::of(&set);
        let first = &local[0];
        let steps = LtvSteps::new(
            first.estimator().n(),
            first.model().nu(),
            first.model().ny(),
            first.settings().prediction_horizon,
            first.settings().control_horizon,
            first.qp_size().0,
        );
        Ok(ScheduledMpc {
            set,
            local,
            offsets,
            canonical,
            grid,
            prediction,
            steps,
            offset_terms: vec![None; n],
            offset_terms_for: 0,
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

    /// The weights of each prediction step of the last sample: `(model, weight)` pairs.
    pub fn last_schedule(&self) -> &[Vec<(usize, f64)>] {
        &self.last_schedule
    }

    /// Samples so far whose schedule differed from the previous sample's.
    pub fn recondensed_samples(&self) -> u64 {
        self.recondensed
    }

    /// The models of each transition of the horizon ([`ScheduledMpc::weights`]): `t = 0`
    /// at the measured pose `y`, `t ≥ 1` at the reference row `t − 1` of the stacked
    /// reference `r`.
    pub fn schedule(&self, y: &[f64], r: &[f64]) -> Schedule {
        let ny = y.len();
        let np = self.settings().prediction_horizon;
        let mut schedule = Vec::with_capacity(np);
        schedule.push(self.weights(y));
        for t in 1..np {
            schedule.push(self.weights(&r[(t - 1) * ny..t * ny]));
        }
        schedule
    }

    /// Interpolation weights at `pose` (see the module documentation), summing to 1,
    /// bit-identical models merged into the first of them, ascending model index.
    pub fn weights(&self, pose: &[f64]) -> Vec<(usize, f64)> {
        let raw = match &self.grid {
            Some(grid) => grid.weights(pose),
            None => vec![(self.set.nearest(pose), 1.0)],
        };
        let mut weights: Vec<(usize, f64)> = Vec::with_capacity(raw.len());
        for (m, w) in raw {
            let c = self.canonical[m];
            match weights.iter_mut().find(|(i, _)| *i == c) {
                Some(entry) => entry.1 += w,
                None => weights.push((c, w)),
            }
        }
        weights.retain(|&(_, w)| w > 0.0);
        if weights.len() == 1 {
            weights[0].1 = 1.0;
        }
        weights.sort_by_key(|&(m, _)| m);
        weights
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
        let j = self.set.nearest(y.as_slice());
        self.hand_over(j);
        self.prepare_prediction(j, &schedule)?;
        if schedule != self.last_schedule {
            self.recondensed += 1;
        }
        // Measurement update with j's gain, the move, and the time update with the
        // transition model of step 0 (the one the prediction starts with: the estimate
        // and the prediction agree, so tracking stays offset-free at a hold).
        let local = &self.local[j];
        let x_pred = DVector::from_column_slice(&local.state().x_predicted);
        let x_filt = local
            .estimator()
            .correct(&x_pred, &(&y - &local.model().y0));
        let u_last = DVector::from_column_slice(&local.state().u_last);
        let first = self.step_model(j, &schedule[0], true);
        self.last_schedule = schedule;
        let result = self.local[j].solve_move(&x_filt, &u_last, &r);
        let u_dev = DVector::from_column_slice(&result.u) - &self.local[j].model().u0;
        let mut x_next = &first.a * &x_filt + &first.b * u_dev;
        if let Some((e, _)) = first
            .offsets
            .as_ref()
            .filter(|(e, _)| e.iter().any(|v| *v != 0.0))
        {
            x_next += e;
        }
        let state = self.local[j].state_mut();
        state.x_predicted = x_next.iter().copied().collect();
        state.u_last = result.u.clone();
        state.steps += 1;
        Ok(result)
    }

    /// Make local controller `j`'s QP that of `schedule`, condensed in place; nothing when
    /// it already is.
    fn prepare_prediction(&mut self, j: usize, schedule: &Schedule) -> Result<(), MpcError> {
        if matches!(&self.prediction[j], Prediction::For(s) if s == schedule) {
            return Ok(());
        }
        self.prediction[j] = Prediction::Stale;
        self.fill_steps(j, schedule);
        self.local[j].set_time_varying_prediction(&mut self.steps)?;
        self.prediction[j] = Prediction::For(schedule.clone());
        Ok(())
    }

    /// Whether some model of `schedule` has another operating point (state offset, `u0`
    /// or `y0`) than model `j`, so that the prediction needs the affine offset terms.
    fn schedule_needs_offsets(&self, j: usize, schedule: &Schedule) -> bool {
        let model_j = self.local[j].model();
        let same_offsets = |m: usize| {
            let a = self.local[m].model();
            self.offsets[m] == self.offsets[j] && a.u0 == model_j.u0 && a.y0 == model_j.y0
        };
        !schedule
            .iter()
            .all(|weights| weights.iter().all(|&(m, _)| same_offsets(m)))
    }

    /// The step models of `schedule` relative to model `j` into `self.steps` (the same
    /// matrices as [`ScheduledMpc::step_model`]).
    fn fill_steps(&mut self, j: usize, schedule: &Schedule) {
        let offsets = self.schedule_needs_offsets(j, schedule);
        if self.offset_terms_for != j {
            self.offset_terms.iter_mut().for_each(|t| *t = None);
            self.offset_terms_for = j;
        }
        if offsets {
            for weights in schedule {
                for &(m, _) in weights {
                    if self.offset_terms[m].is_none() {
                        self.offset_terms[m] = Some(self.offset_terms(j, m));
                    }
                }
            }
        }
        self.steps.offsets = offsets;
        let terms = |m: usize| {
            self.offset_terms[m]
                .as_ref()
                .filter(|_| offsets)
                .map(|(e, h)| (e, h))
        };
        for (t, weights) in schedule.iter().enumerate() {
            if let [(m, _)] = weights.as_slice() {
                let k = self.local[*m].estimator();
                self.steps.set_step(t, &k.a, &k.b, &k.c, terms(*m));
            } else {
                self.steps.clear_step(t);
                for &(m, w) in weights {
                    let k = self.local[m].estimator();
                    self.steps.add_to_step(t, w, &k.a, &k.b, &k.c, terms(m));
                }
            }
        }
    }

    /// `(eₘ, hₘ)` of model `m` in the deviation coordinates of model `j` (module
    /// documentation).
    fn offset_terms(&self, j: usize, m: usize) -> (DVector<f64>, DVector<f64>) {
        let k = self.local[m].estimator();
        let dx = &self.offsets[m] - &self.offsets[j];
        let du0 = &self.local[m].model().u0 - &self.local[j].model().u0;
        let dy0 = &self.local[m].model().y0 - &self.local[j].model().y0;
        (&dx - &k.a * &dx - &k.b * du0, dy0 - &k.c * &dx)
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

    /// The augmented matrices and the offset terms `e`, `h` (relative to model `j`; `None`
    /// when `offsets` is false) of one step with `weights`.
    fn step_model(&self, j: usize, weights: &[(usize, f64)], offsets: bool) -> StepModel {
        let terms = |m: usize| self.offset_terms(j, m);
        if let [(m, _)] = weights {
            let k = self.local[*m].estimator();
            return StepModel {
                a: k.a.clone(),
                b: k.b.clone(),
                c: k.c.clone(),
                offsets: offsets.then(|| terms(*m)),
            };
        }
        let k0 = self.local[weights[0].0].estimator();
        let mut step = StepModel {
            a: DMatrix::zeros(k0.a.nrows(), k0.a.ncols()),
            b: DMatrix::zeros(k0.b.nrows(), k0.b.ncols()),
            c: DMatrix::zeros(k0.c.nrows(), k0.c.ncols()),
            offsets: offsets.then(|| (DVector::zeros(k0.a.nrows()), DVector::zeros(k0.c.nrows()))),
        };
        for &(m, w) in weights {
            let k = self.local[m].estimator();
            step.a += &k.a * w;
            step.b += &k.b * w;
            step.c += &k.c * w;
            if let Some((e, h)) = step.offsets.as_mut() {
                let (em, hm) = terms(m);
                *e += em * w;
                *h += hm * w;
            }
        }
        step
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
        // The QPs are kept (they depend on the schedule, not on the state).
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DisturbanceModel;
    use twolink_lti::model_set::LocalModel;
    use twolink_lti::StateSpaceModel;

    const TS: f64 = 0.05;

    /// A damped two-mass spring system (Euler-discretised), stiffness scaled by `k`.
    fn model(k: f64, q: &[f64]) -> StateSpaceModel {
        let (k1, k2, d1, d2, m1, m2) = (40.0 * k, 25.0 * k, 4.0, 3.0, 200.0, 80.0);
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                1.0,
                0.0,
                TS,
                0.0, //
                0.0,
                1.0,
                0.0,
                TS, //
                -k1 * TS,
                0.3 * k * TS,
                1.0 - d1 * TS,
                0.0, //
                0.2 * k * TS,
                -k2 * TS,
                0.0,
                1.0 - d2 * TS,
            ],
        );
        let b = DMatrix::from_row_slice(4, 2, &[0.0, 0.0, 0.0, 0.0, TS / m1, 0.0, 0.0, TS / m2]);
        let c = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
        let mut m = StateSpaceModel::new(TS, a, b, c, DMatrix::zeros(2, 2)).unwrap();
        m.u0 = DVector::from_vec(vec![300.0 * q[0], -120.0 * q[1]]);
        m.y0 = DVector::from_column_slice(q);
        m.inputs = vec!["tau1".into(), "tau2".into()];
        m.outputs = vec!["q1".into(), "q2".into()];
        m
    }

    /// A 2 × 3 grid of local models with different dynamics and offsets.
    fn set() -> ModelSet {
        let mut models = Vec::new();
        for (i, q1) in [-0.3, 0.3].iter().enumerate() {
            for (j, q2) in [-0.5, 0.0, 0.5].iter().enumerate() {
                let q = vec![*q1, *q2];
                models.push(LocalModel {
                    q: q.clone(),
                    tau: vec![0.0, 0.0],
                    state_offset: vec![0.01 * i as f64, -0.02 * j as f64, 0.0, 0.0],
                    fit_percent: vec![],
                    model: model(0.6 + 0.25 * (3 * i + j) as f64, &q),
                });
            }
        }
        ModelSet::new(models, None).unwrap()
    }

    fn settings(disturbance: DisturbanceModel, soft: bool) -> MpcSettings {
        let mut s = MpcSettings::defaults(2, 2);
        s.prediction_horizon = 40;
        s.control_horizon = 12;
        s.input_scale = vec![100.0, 50.0];
        s.output_scale = vec![0.5, 0.5];
        s.u_min = vec![-150.0, -120.0];
        s.u_max = vec![150.0, 120.0];
        s.du_min = vec![-20.0, -15.0];
        s.du_max = vec![20.0, 15.0];
        if soft {
            s.y_max = vec![0.6, 0.45];
            s.y_min = vec![-0.6, f64::NEG_INFINITY];
        }
        s.estimator.disturbance_model = disturbance;
        s
    }

    /// Preview rows: an ellipse through the grid (the schedule changes every sample).
    fn preview(k: usize, np: usize) -> Vec<f64> {
        (1..=np)
            .flat_map(|i| {
                let w = (k + i) as f64 * TS * 0.9;
                [0.4 * w.sin(), 0.55 * (0.7 * w).cos()]
            })
            .collect()
    }

    /// `Y − 1⊗y0_j` of the prediction along `steps` from its definition, by simulating the
    /// step models: `ξ[0] = x`, input deviation `δu_t = d + Σ_{l ≤ min(t, Nu−1)} Δu_l`,
    /// `ξ[t+1] = Aₜ ξ[t] + Bₜ δu_t + eₜ`, `y[t+1] − y0_j = Cₜ ξ[t+1] + hₜ`.
    fn simulate(
        steps: &[StepModel],
        nc: usize,
        x: &DVector<f64>,
        d: &DVector<f64>,
        dz: &DVector<f64>,
    ) -> DVector<f64> {
        let (nu, ny) = (d.len(), steps[0].c.nrows());
        let mut xi = x.clone();
        let mut du = d.clone();
        let mut y = DVector::zeros(ny * steps.len());
        for (t, step) in steps.iter().enumerate() {
            if t < nc {
                du += dz.rows(t * nu, nu);
            }
            xi = &step.a * &xi + &step.b * &du;
            let mut yt = &step.c * &xi;
            if let Some((e, h)) = &step.offsets {
                xi += e;
                yt = &step.c * &xi + h;
            }
            y.rows_mut(t * ny, ny).copy_from(&yt);
        }
        y
    }

    /// The condensed prediction and Hessian of every sample of a closed loop (schedule
    /// changing every sample, estimator switches) against the same quantities built
    /// densely from their definitions: `Φ`, the step responses, `S` and the offset column
    /// by column from [`simulate`] (the response to each unit vector), `H = SᵀQ_yS +
    /// Tᵀ(M⊗Q_u)T + I⊗Q_Δu + δI` from the explicit `Q_y`, `T`, `M`, all within 1e-10
    /// relative to their largest entry.
    #[test]
    fn condensing_matches_the_dense_definition() {
        for (disturbance, soft) in [
            (DisturbanceModel::Input, false),
            (DisturbanceModel::Output, true),
        ] {
            let mut s = settings(disturbance, soft);
            s.input_weights = vec![0.05, 0.02];
            let mut mpc = ScheduledMpc::new(set(), s.clone()).unwrap();
            let (np, nc) = (s.prediction_horizon, s.control_horizon);
            let (nu, ny) = (2, 2);
            let nz = nu * nc;
            let plant = model(1.0, &[0.0, 0.0]);
            let mut x = DVector::zeros(4);
            let (mut switches, mut last_model, mut with_offsets) = (0, 0, 0);
            for k in 0..300 {
                let y: Vec<f64> = (&plant.c * &x).iter().copied().collect();
                let r = preview(k, np);
                let step = mpc.step_with_preview(&y, &r).unwrap();
                assert!(step.status.is_solved(), "k {k}: {:?}", step.status);
                let j = mpc.current;
                let schedule = mpc.last_schedule().to_vec();
                let offsets = mpc.schedule_needs_offsets(j, &schedule);
                let models: Vec<StepModel> = schedule
                    .iter()
                    .map(|w| mpc.step_model(j, w, offsets))
                    .collect();
                let n = models[0].a.nrows();
                let zero = |len: usize| DVector::zeros(len);
                let base = simulate(&models, nc, &zero(n), &zero(nu), &zero(nz));
                let unit = |len: usize, i: usize| {
                    DVector::from_fn(len, |r, _| f64::from(u8::from(r == i)))
                };
                let phi = DMatrix::from_fn(ny * np, n, |_, _| 0.0);
                let mut phi = phi;
                for i in 0..n {
                    phi.set_column(
                        i,
                        &(simulate(&models, nc, &unit(n, i), &zero(nu), &zero(nz)) - &base),
                    );
                }
                let mut s_free = DMatrix::zeros(ny * np, nu);
                for i in 0..nu {
                    s_free.set_column(
                        i,
                        &(simulate(&models, nc, &zero(n), &unit(nu, i), &zero(nz)) - &base),
                    );
                }
                let mut dynamic = DMatrix::zeros(ny * np, nz);
                for i in 0..nz {
                    dynamic.set_column(
                        i,
                        &(simulate(&models, nc, &zero(n), &zero(nu), &unit(nz, i)) - &base),
                    );
                }
                let qy = DMatrix::from_fn(ny * np, ny * np, |r, c| {
                    if r == c {
                        (s.output_weights[r % ny] / s.output_scale[r % ny]).powi(2)
                    } else {
                        0.0
                    }
                });
                let t = DMatrix::from_fn(nz, nz, |r, c| {
                    f64::from(u8::from(r % nu == c % nu && c / nu <= r / nu))
                });
                let mult = |l: usize| {
                    if l + 1 == nc {
                        (np - nc + 1) as f64
                    } else {
                        1.0
                    }
                };
                let weighted = |w: &[f64], r: usize, c: usize| {
                    if r == c {
                        (w[r % nu] / s.input_scale[r % nu]).powi(2)
                    } else {
                        0.0
                    }
                };
                let m_qu = DMatrix::from_fn(nz, nz, |r, c| {
                    mult(r / nu) * weighted(&s.input_weights, r, c)
                });
                let q_du = DMatrix::from_fn(nz, nz, |r, c| weighted(&s.input_rate_weights, r, c));
                let local = &mpc.local[j];
                let delta = local.hessian_regularization();
                let h = dynamic.transpose() * &qy * &dynamic
                    + t.transpose() * m_qu * &t
                    + q_du
                    + DMatrix::identity(nz, nz) * delta;
                let (condensed, offset) = local.prediction_matrices();
                for (name, (p, q)) in ["phi", "s_free", "s", "h"]
                    .iter()
                    .zip(condensed.iter().zip([&phi, &s_free, &dynamic, &h]))
                {
                    let d = (*p - q).amax() / q.amax().max(f64::MIN_POSITIVE);
                    assert!(d < 1e-10, "k {k}: {name} differs by {d:e} relative");
                }
                match offset {
                    Some(o) => {
                        with_offsets += 1;
                        let d = (o - &base).amax() / base.amax().max(1e-300);
                        assert!(d < 1e-10, "k {k}: offset differs by {d:e} relative");
                    }
                    None => assert!(!offsets && base.amax() == 0.0, "k {k}: offset missing"),
                }
                switches += usize::from(j != last_model);
                last_model = j;
                let du = DVector::from_column_slice(&step.u) + DVector::from_vec(vec![10.0, -5.0]);
                x = &plant.a * &x + &plant.b * du;
            }
            assert!(switches >= 2, "{switches} estimator switches");
            assert!(with_offsets > 100, "{with_offsets} samples with offsets");
            assert!(mpc.recondensed_samples() > 100);
        }
    }
}
