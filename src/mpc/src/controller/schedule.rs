//! The schedule of a gain-scheduled, linear time-varying (LTV) [`Mpc`] on a [`ModelSet`]
//! ([`Mpc::scheduled`]): local linear models at several operating poses, sharing one
//! state basis.
//!
//! # Prediction
//! At every sample the prediction over the horizon uses, for the transition from
//! `k+t` to `k+t+1`, a model for the pose the plant is expected at: for `t = 0` the
//! estimator's model `j` (nearest to the measured pose), for `t ≥ 1` the model at the
//! previewed reference `r[k+t]` ([`Scheduling::weights`]: when the operating poses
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
//! `Cₘ`, `eₘ`, `hₘ` with the weights (the weighted mean of the affine maps). The steps
//! carry `eₘ`, `hₘ` of a fixed base model's coordinates (`OFFSET_BASE`), formed once
//! per model, and the condensing writes the free response in `j`'s: the same
//! prediction, without forming the terms of the whole horizon again whenever the
//! estimator's model changes (every sample along a physics set's reference). A step
//! whose weights fall on one model, or on bit-identical ones, uses that model's matrices
//! as they are. Condensing it gives the `Φ`, step responses and dynamic matrix `S` of
//! [`Mpc`]'s QP plus an offset on the free response (`None` when all offsets equal
//! `j`'s); the QP is then the single-model one (weights, bounds, soft outputs,
//! regularisation) on these matrices, condensed by the code that condenses [`Mpc::new`]'s
//! time-invariant prediction (so identical local models give moves bit-identical to
//! [`Mpc`]'s): in place by forward recursions, O(Np·Nu) block products, no allocation,
//! and the active-set solver refactorised (cold start) in its own buffers (see
//! `controller/ltv.rs`; a unit test checks it against the prediction and the Hessian
//! built densely from their definitions); an unchanged schedule reuses the QP, and a
//! schedule that has moved on by one sample (the preview's next sample: its steps
//! `1 … Np−2` are the last condensing's `2 … Np−1`, bit for bit) continues
//! from the last condensing, whichever local controller it was for: only the first and
//! last move and the new last step are recursed (`controller/ltv.rs`).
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

use super::ltv::{product, Condensing, PredictionKind};
use super::{Local, LtvSteps};
#[cfg(doc)]
use crate::Mpc;
use crate::MpcError;
use nalgebra::{DMatrix, DVector};
use twolink_lti::model_set::{nearest_row, ModelSet};

/// The model in whose deviation coordinates the steps' offset terms are formed (see
/// `Scheduling::offset_terms`).
const OFFSET_BASE: usize = 0;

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
pub(crate) struct StepModel {
    pub(crate) a: DMatrix<f64>,
    pub(crate) b: DMatrix<f64>,
    c: DMatrix<f64>,
    offsets: Option<(DVector<f64>, DVector<f64>)>,
}

impl StepModel {
    /// The state offset `e` of the step, when it is not zero.
    pub(crate) fn state_offset(&self) -> Option<&DVector<f64>> {
        self.offsets
            .as_ref()
            .map(|(e, _)| e)
            .filter(|e| e.iter().any(|v| *v != 0.0))
    }
}

/// What a local controller's QP was condensed for.
#[derive(Debug, Clone, PartialEq)]
enum Prediction {
    /// The prediction of this schedule (at build: every step the controller's own model).
    For(Schedule),
    /// Nothing usable (a condensing failed, or another controller continued from this
    /// one's condensing and took its `S`): condense before the next solve. The record's
    /// buffers are kept for the next one (a physics set's local controllers hand their
    /// records on at almost every sample: no freeing and allocating of a schedule each
    /// time).
    Stale(Schedule),
}

impl Prediction {
    /// The record's buffers (the schedule it was for, or the kept buffers of a stale one).
    fn into_record(self) -> Schedule {
        match self {
            Prediction::For(s) | Prediction::Stale(s) => s,
        }
    }
}

/// What the scheduling's steps hold ([`LtvSteps`]: the horizon's models and the
/// condensing's scratch).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StepsHold {
    /// Nothing usable (at build; a condensing under way or failed).
    Nothing,
    /// Local controller `j`'s prediction, filled again from its schedule record
    /// ([`Scheduling::steps_holding`]): the steps only, not the scratch of a condensing.
    Prediction(usize),
    /// The last condensing, local controller `j`'s: its prediction and the scratch a
    /// shifted condensing continues from.
    Condensing(usize),
}

impl StepsHold {
    /// The local controller whose prediction the steps hold (the free response of a
    /// time-varying one is formed from them each sample).
    fn prediction(self) -> Option<usize> {
        match self {
            StepsHold::Prediction(j) | StepsHold::Condensing(j) => Some(j),
            StepsHold::Nothing => None,
        }
    }

    /// The local controller whose condensing last filled the buffers (a shifted
    /// condensing continues from it).
    fn condensing(self) -> Option<usize> {
        match self {
            StepsHold::Condensing(j) => Some(j),
            _ => None,
        }
    }
}

/// How a scheduled [`Mpc`]'s prediction follows the operating point (see the module
/// documentation); the local controllers are the [`Mpc`]'s.
pub(crate) struct Scheduling {
    set: ModelSet,
    /// The models' operating poses, row after row (the set's, contiguous: a physics
    /// set has a model per reference sample, and the nearest one is searched several
    /// times a sample).
    poses: Vec<f64>,
    /// `X_m`: the augmented state at each model's operating point in the common basis.
    offsets: Vec<DVector<f64>>,
    /// What each local controller's QP was condensed for.
    prediction: Vec<Prediction>,
    /// The horizon's step models and the condensing's scratch (one set of buffers).
    steps: LtvSteps,
    /// Offset terms `(eₘ, hₘ)` per model in the deviation coordinates of the base model
    /// [`OFFSET_BASE`] (computed on first use, then fixed): the steps carry these
    /// whichever local controller is condensed, and the condensing shifts the free
    /// response to that controller's coordinates ([`LtvSteps::set_coordinate_shift`]).
    /// Along a physics set's reference the estimator's model changes every sample;
    /// terms relative to it would have to be formed again for the whole horizon each
    /// time.
    offset_terms: Vec<Option<(DVector<f64>, DVector<f64>)>>,
    /// For each model, the first model bit-identical to it (matrices and offsets).
    canonical: Vec<usize>,
    /// The tensor grid of the operating poses, when they form one (multilinear
    /// interpolation); `None`: nearest model.
    grid: Option<Grid>,
    /// What `steps`' buffers hold.
    steps_hold: StepsHold,
    /// The schedule of the last sample, and the pose each of its steps was scheduled at
    /// (row-major, one pose per step).
    last_schedule: Schedule,
    last_poses: Vec<f64>,
    /// The buffers the next sample's schedule and poses are formed in.
    next_schedule: Schedule,
    next_poses: Vec<f64>,
    /// Samples whose schedule differed from the previous one (QP recondensed).
    recondensed: u64,
    /// Condensings that continued from the last one ([`Condensing::Shifted`]).
    shifted: u64,
    /// Whether a condensing may continue from the last one (else always from scratch).
    continue_condensing: bool,
    /// The active set handed from one local controller's solver to another's (scratch).
    start_rows: Vec<usize>,
}

impl Scheduling {
    /// The schedule of `set` (validated) for its local controllers `local` (one per
    /// model, built with the same settings).
    pub(crate) fn new(set: ModelSet, local: &[Local]) -> Scheduling {
        let offsets = set
            .models
            .iter()
            .zip(local)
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
        let np = local[0].settings().prediction_horizon;
        let prediction = (0..n)
            .map(|m| Prediction::For(vec![vec![(canonical[m], 1.0)]; np]))
            .collect();
        let grid = Grid::of(&set);
        let first = &local[0];
        let mut steps = LtvSteps::new(
            first.estimator().n(),
            first.model().nu(),
            first.model().ny(),
            first.settings().prediction_horizon,
            first.settings().control_horizon,
            first.qp_variables(),
        );
        steps.reserve_sliding_room();
        let poses = set
            .models
            .iter()
            .flat_map(|l| l.q.iter().copied())
            .collect();
        Scheduling {
            set,
            poses,
            offsets,
            canonical,
            grid,
            prediction,
            steps,
            offset_terms: vec![None; n],
            steps_hold: StepsHold::Nothing,
            last_schedule: Vec::new(),
            last_poses: Vec::new(),
            next_schedule: Vec::new(),
            next_poses: Vec::new(),
            recondensed: 0,
            shifted: 0,
            continue_condensing: true,
            start_rows: Vec::new(),
        }
    }

    /// The horizon's steps, which hold the prediction of the local controller the last
    /// successful [`Scheduling::prepare`] chose (for its sample's free response).
    pub(crate) fn steps(&mut self) -> &mut LtvSteps {
        &mut self.steps
    }

    /// The steps holding local controller `j`'s prediction (a time-varying QP's free
    /// response comes from them): filled again from `j`'s schedule record when another
    /// controller's condensing has been in them since (the last condensing's buffers
    /// are then no longer the steps': the next condensing starts afresh). `None` when
    /// `j`'s prediction is stale.
    pub(crate) fn steps_holding(&mut self, local: &[Local], j: usize) -> Option<&mut LtvSteps> {
        if self.steps_hold.prediction() != Some(j) {
            let record =
                match std::mem::replace(&mut self.prediction[j], Prediction::Stale(Vec::new())) {
                    Prediction::For(schedule) => schedule,
                    stale => {
                        self.prediction[j] = stale;
                        return None;
                    }
                };
            self.fill_steps(local, j, &record, None);
            self.prediction[j] = Prediction::For(record);
            self.steps_hold = StepsHold::Prediction(j);
        }
        Some(&mut self.steps)
    }

    pub(crate) fn model_set(&self) -> &ModelSet {
        &self.set
    }

    pub(crate) fn last_schedule(&self) -> &[Vec<(usize, f64)>] {
        &self.last_schedule
    }

    pub(crate) fn recondensed_samples(&self) -> u64 {
        self.recondensed
    }

    pub(crate) fn shifted_condensings(&self) -> u64 {
        self.shifted
    }

    pub(crate) fn set_continue_condensing(&mut self, on: bool) {
        self.continue_condensing = on;
    }

    /// After a reset: the next sample counts as a new schedule.
    pub(crate) fn forget_last_schedule(&mut self) {
        self.last_schedule.clear();
        self.last_poses.clear();
    }

    /// The model nearest to `pose` (the estimator's): [`ModelSet::nearest`] (the same
    /// distances, the first model on a tie) on the contiguous copy of the poses.
    pub(crate) fn nearest(&self, pose: &[f64]) -> usize {
        nearest_row(&self.poses, pose)
    }

    /// The models of each transition of the horizon ([`Scheduling::weights`]): `t = 0`
    /// at the measured pose `y`, `t ≥ 1` at the reference row `t − 1` of the stacked
    /// reference `r` (`np` rows); with the poses of the steps (`poses`, row-major).
    /// Weights are a function of the pose alone (equal poses, ±0 included, give the same
    /// bits), so a step at a pose equal to the one a step of the last schedule had — one
    /// step later when the preview has moved on by one sample, the same step when the
    /// reference is held — takes that step's weights instead of searching the set again.
    fn schedule(
        &self,
        y: &[f64],
        r: &[f64],
        np: usize,
        poses: &mut Vec<f64>,
        schedule: &mut Schedule,
    ) {
        let ny = y.len();
        poses.clear();
        poses.extend_from_slice(y);
        poses.extend_from_slice(&r[..(np - 1) * ny]);
        let last = &self.last_poses;
        let known = |t: usize| {
            let pose = &poses[t * ny..(t + 1) * ny];
            [t + 1, t]
                .into_iter()
                .find(|&s| s < self.last_schedule.len() && &last[s * ny..(s + 1) * ny] == pose)
        };
        schedule.resize_with(np, Vec::new);
        for (t, weights) in schedule.iter_mut().enumerate() {
            match known(t) {
                Some(s) => weights.clone_from(&self.last_schedule[s]),
                None => *weights = self.weights(&poses[t * ny..(t + 1) * ny]),
            }
        }
    }

    /// Interpolation weights at `pose` (see the module documentation), summing to 1,
    /// bit-identical models merged into the first of them, ascending model index.
    fn weights(&self, pose: &[f64]) -> Vec<(usize, f64)> {
        let raw = match &self.grid {
            Some(grid) => grid.weights(pose),
            None => vec![(self.nearest(pose), 1.0)],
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

    /// Before a sample at the measured pose `y` with the stacked reference `r`: the
    /// estimate moved to the model nearest to `y` (`current` ← it), its QP condensed for
    /// the schedule; returns the model of the first step (the time update's).
    pub(crate) fn prepare(
        &mut self,
        local: &mut [Local],
        current: &mut usize,
        y: &DVector<f64>,
        r: &DVector<f64>,
    ) -> Result<StepModel, MpcError> {
        let np = local[0].settings().prediction_horizon;
        // The schedule and poses into the buffers of the sample before last (their
        // allocations reused).
        let mut schedule = std::mem::take(&mut self.next_schedule);
        let mut poses = std::mem::take(&mut self.next_poses);
        self.schedule(y.as_slice(), r.as_slice(), np, &mut poses, &mut schedule);
        let j = self.nearest(y.as_slice());
        let previous = *current;
        self.hand_over(local, previous, j);
        *current = j;
        // The gradient map (`qp_data.rs`) pays for its product over the horizon only when
        // the QP serves several samples: for a reference held over the horizon on a
        // schedule constant over it (identical local models; a nearest-model set whose
        // measured and reference poses share their model). A schedule
        // that moves on each sample is recondensed each sample, and the sample's own
        // pass `SᵀQ_y(f − R)` is the cheaper way to its linear term.
        let time_varying = schedule.iter().any(|weights| *weights != schedule[0]);
        let with_map = !time_varying && super::qp_data::held_over_horizon(r.as_slice(), y.len());
        let kind = (with_map, time_varying);
        if let Err(e) = self.prepare_prediction(local, j, &schedule, kind, previous) {
            self.next_schedule = schedule;
            self.next_poses = poses;
            return Err(e);
        }
        if schedule != self.last_schedule {
            self.recondensed += 1;
        }
        let first = self.step_model(local, j, &schedule[0], true);
        self.next_schedule = std::mem::replace(&mut self.last_schedule, schedule);
        self.next_poses = std::mem::replace(&mut self.last_poses, poses);
        Ok(first)
    }

    /// Make local controller `j`'s QP that of `schedule`, condensed in place (with the
    /// gradient map when `with_map`); nothing when it already is. When the last
    /// sample was solved by another local controller (`previous`), `j`'s active-set
    /// solver starts from that one's active set (the QPs have the same rows): the
    /// estimate's model changes from sample to sample along a physics set's reference.
    fn prepare_prediction(
        &mut self,
        local: &mut [Local],
        j: usize,
        schedule: &Schedule,
        (with_map, time_varying): (bool, bool),
        previous: usize,
    ) -> Result<(), MpcError> {
        if matches!(&self.prediction[j], Prediction::For(s) if s == schedule)
            && (!with_map || local[j].has_gradient_map())
        {
            // The QP serves another sample; a time-varying one's free response comes
            // from the steps.
            if time_varying {
                self.steps_holding(local, j);
            }
            return Ok(());
        }
        // The horizon moved on by one sample since the last condensing (of any local
        // controller: `S` and `SᵀQ_yS` depend on the steps' models, not on whose
        // deviation coordinates): its steps 2 … Np−1 are steps 1 … Np−2 now.
        let continued = self.steps_hold.condensing().filter(|&i| {
            self.continue_condensing
                && matches!(&self.prediction[i], Prediction::For(s) if moved_on(s, schedule))
        });
        let mode = match continued {
            Some(_) => Condensing::Shifted,
            None => Condensing::Full,
        };
        // Stale until the condensing succeeds (the record's allocations kept for it).
        let mut record =
            std::mem::replace(&mut self.prediction[j], Prediction::Stale(Vec::new())).into_record();
        let donor = continued.filter(|&i| i != j);
        // The solver `j` works with starts from the last sample's active set, given
        // explicitly when the last sample's solver is not that one: another local
        // controller's, or `j`'s own when `j` takes the donor's (read before the
        // workspaces move).
        let start_from_previous = previous != j || donor.is_some();
        if start_from_previous {
            local[previous].active_rows(&mut self.start_rows);
        }
        if let Some(i) = donor {
            // `j` continues from `i`'s condensing: `i`'s QP workspace (`S`, `SᵀQ_yS` and
            // every buffer of its QP and solvers, warm in the caches) moves to `j` (a
            // swap, nothing copied), and `i`'s schedule record with it (its allocations
            // for `j`'s, `j`'s old ones kept in `i`'s stale record); `i`'s prediction is
            // stale from now on.
            let (from, to) = pair_mut(local, i, j);
            to.take_qp_workspace_from(from);
            let mine = Prediction::Stale(std::mem::take(&mut record));
            record = std::mem::replace(&mut self.prediction[i], mine).into_record();
        }
        self.steps_hold = StepsHold::Nothing;
        self.fill_steps(local, j, schedule, continued);
        let start = start_from_previous.then_some(&self.start_rows[..]);
        let kind = PredictionKind {
            mode,
            with_map,
            time_varying,
        };
        local[j].set_time_varying_prediction(&mut self.steps, kind, start)?;
        record.clone_from(schedule);
        self.prediction[j] = Prediction::For(record);
        self.steps_hold = StepsHold::Condensing(j);
        self.shifted += u64::from(mode == Condensing::Shifted);
        Ok(())
    }

    /// Whether some model of `schedule` has another operating point (state offset, `u0`
    /// or `y0`) than model `j`, so that the prediction needs the affine offset terms.
    fn schedule_needs_offsets(&self, local: &[Local], j: usize, schedule: &Schedule) -> bool {
        let model_j = local[j].model();
        let same_offsets = |m: usize| {
            let a = local[m].model();
            self.offsets[m] == self.offsets[j] && a.u0 == model_j.u0 && a.y0 == model_j.y0
        };
        !schedule
            .iter()
            .all(|weights| weights.iter().all(|&(m, _)| same_offsets(m)))
    }

    /// The step models of `schedule` into `self.steps` for local controller `j` (the
    /// matrices of [`Scheduling::step_model`]; the offset terms, when the schedule needs
    /// them, relative to [`OFFSET_BASE`] with the shift to `j`'s coordinates). For a
    /// condensing that continues from local controller `continued`'s, whose fill the
    /// buffers still hold: steps `1 … Np−2` are that fill's steps `2 … Np−1` moved (the
    /// same weights, so the same bits), their offset terms written again only when the
    /// offsets come or go.
    fn fill_steps(
        &mut self,
        local: &[Local],
        j: usize,
        schedule: &Schedule,
        continued: Option<usize>,
    ) {
        let offsets = self.schedule_needs_offsets(local, j, schedule);
        if offsets {
            for weights in schedule {
                for &(m, _) in weights {
                    if self.offset_terms[m].is_none() {
                        self.offset_terms[m] = Some(self.offset_terms(local, OFFSET_BASE, m));
                    }
                }
            }
        }
        self.set_coordinate_shift(local, j, offsets);
        let same_offsets = continued.is_some() && self.steps.offsets == offsets;
        if continued.is_some() {
            self.steps.move_on();
        }
        self.steps.offsets = offsets;
        let terms = |m: usize| {
            self.offset_terms[m]
                .as_ref()
                .filter(|_| offsets)
                .map(|(e, h)| (e, h))
        };
        let np = schedule.len();
        for (t, weights) in schedule.iter().enumerate() {
            if continued.is_some() && t >= 1 && t + 1 < np {
                if !same_offsets {
                    self.steps.clear_offsets(t);
                    for &(m, w) in weights {
                        self.steps.add_offsets(t, w, terms(m));
                    }
                }
                continue;
            }
            if let [(m, _)] = weights.as_slice() {
                let k = local[*m].estimator();
                self.steps.set_step(t, &k.a, &k.b, &k.c, terms(*m));
            } else {
                self.steps.clear_step(t);
                for &(m, w) in weights {
                    let k = local[m].estimator();
                    self.steps.add_to_step(t, w, &k.a, &k.b, &k.c, terms(m));
                }
            }
        }
    }

    /// The steps' coordinate shift from [`OFFSET_BASE`] to local controller `j`'s
    /// ([`LtvSteps::set_coordinate_shift`]) when they carry offsets and `j`'s operating
    /// point is another than the base's.
    fn set_coordinate_shift(&mut self, local: &[Local], j: usize, offsets: bool) {
        let (model_j, model_b) = (local[j].model(), local[OFFSET_BASE].model());
        let (xj, xb) = (&self.offsets[j], &self.offsets[OFFSET_BASE]);
        if !offsets || (xj == xb && model_j.u0 == model_b.u0 && model_j.y0 == model_b.y0) {
            self.steps.set_coordinate_shift(None);
            return;
        }
        self.steps.set_coordinate_shift(Some([
            (xj.as_slice(), xb.as_slice()),
            (model_j.u0.as_slice(), model_b.u0.as_slice()),
            (model_b.y0.as_slice(), model_j.y0.as_slice()),
        ]));
    }

    /// `(eₘ, hₘ)` of model `m` in the deviation coordinates of model `j` (module
    /// documentation).
    fn offset_terms(&self, local: &[Local], j: usize, m: usize) -> (DVector<f64>, DVector<f64>) {
        let k = local[m].estimator();
        let (mut e, mut h) = (DVector::zeros(k.a.nrows()), DVector::zeros(k.c.nrows()));
        write_offset_terms(
            &self.offsets,
            local,
            j,
            m,
            (&mut e, &mut h),
            &mut Vec::new(),
        );
        (e, h)
    }

    /// Move the estimate from local model `i` to `j`: `ξ_j = ξ_i + X_i − X_j`.
    fn hand_over(&self, local: &mut [Local], i: usize, j: usize) {
        if i == j {
            return;
        }
        let mut state = local[i].state().clone();
        let shift = &self.offsets[i] - &self.offsets[j];
        for (x, d) in state.x_predicted.iter_mut().zip(shift.iter()) {
            *x += d;
        }
        state.model = j;
        *local[j].state_mut() = state;
    }

    /// The augmented matrices and the offset terms `e`, `h` (relative to model `j`; `None`
    /// when `offsets` is false) of one step with `weights`.
    fn step_model(
        &self,
        local: &[Local],
        j: usize,
        weights: &[(usize, f64)],
        offsets: bool,
    ) -> StepModel {
        let terms = |m: usize| self.offset_terms(local, j, m);
        if let [(m, _)] = weights {
            let k = local[*m].estimator();
            return StepModel {
                a: k.a.clone(),
                b: k.b.clone(),
                c: k.c.clone(),
                offsets: offsets.then(|| terms(*m)),
            };
        }
        let k0 = local[weights[0].0].estimator();
        let mut step = StepModel {
            a: DMatrix::zeros(k0.a.nrows(), k0.a.ncols()),
            b: DMatrix::zeros(k0.b.nrows(), k0.b.ncols()),
            c: DMatrix::zeros(k0.c.nrows(), k0.c.ncols()),
            offsets: offsets.then(|| (DVector::zeros(k0.a.nrows()), DVector::zeros(k0.c.nrows()))),
        };
        for &(m, w) in weights {
            let k = local[m].estimator();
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
}

/// `(e, h) ← (eₘ, hₘ)` of model `m` relative to model `j` (module documentation):
/// `eₘ = (Δx − AₘΔx) − BₘΔu0`, `hₘ = Δy0 − CₘΔx`, with `Δ` model `m`'s operating point
/// minus model `j`'s (`offsets` the state offsets `X`; `Δx`, `Δu0` and `BₘΔu0` into
/// `scratch`); the products through the condensing's kernel (each entry summed over the
/// columns in ascending order, from 0), into the given vectors. Formed once per model
/// for the steps (relative to [`OFFSET_BASE`]) and for the first step's model of each
/// sample (relative to the estimator's).
fn write_offset_terms(
    offsets: &[DVector<f64>],
    local: &[Local],
    j: usize,
    m: usize,
    (e, h): (&mut DVector<f64>, &mut DVector<f64>),
    scratch: &mut Vec<f64>,
) {
    let k = local[m].estimator();
    let (model_m, model_j) = (local[m].model(), local[j].model());
    let (xm, xj) = (offsets[m].as_slice(), offsets[j].as_slice());
    let (um, uj) = (model_m.u0.as_slice(), model_j.u0.as_slice());
    // [Δx, Δu0, BₘΔu0 (scratch)]
    scratch.clear();
    scratch.extend(xm.iter().zip(xj).map(|(x, y)| x - y));
    scratch.extend(um.iter().zip(uj).map(|(x, y)| x - y));
    scratch.resize(2 * xm.len() + um.len(), 0.0);
    let model = OffsetModel {
        a: k.a.as_slice(),
        b: k.b.as_slice(),
        c: k.c.as_slice(),
        dy0: (model_m.y0.as_slice(), model_j.y0.as_slice()),
    };
    model.terms(scratch, e.as_mut_slice(), h.as_mut_slice(), um.len());
}

/// Model `m`'s matrices (column-major) and its output operating point with model `j`'s
/// (`(m's, j's)`), for [`write_offset_terms`].
struct OffsetModel<'a> {
    a: &'a [f64],
    b: &'a [f64],
    c: &'a [f64],
    dy0: (&'a [f64], &'a [f64]),
}

impl OffsetModel<'_> {
    /// `e ← (Δx − AₘΔx) − BₘΔu0`, `h ← Δy0 − CₘΔx` from `[Δx, Δu0, scratch]` (`Δx` as
    /// long as `e`, `inputs` entries of `Δu0`).
    fn terms(&self, scratch: &mut [f64], e: &mut [f64], h: &mut [f64], inputs: usize) {
        let states = e.len();
        let (dx, rest) = scratch.split_at_mut(states);
        let (du, bu) = rest.split_at_mut(inputs);
        let bu = &mut bu[..states];
        product(e, &self.a[..states * states], dx);
        product(h, &self.c[..h.len() * states], dx);
        product(bu, &self.b[..states * inputs], du);
        for ((v, x), u) in e.iter_mut().zip(&*dx).zip(&*bu) {
            *v = (x - *v) - u;
        }
        let (ym, yj) = self.dy0;
        for ((v, a), b) in h.iter_mut().zip(ym).zip(yj) {
            *v = (a - b) - *v;
        }
    }
}

/// Whether `next` is `last` moved on by one sample: steps `1 … Np−2` of `next` are steps
/// `2 … Np−1` of `last`, models and weights bit for bit (so that the continued
/// condensing is the one from scratch, bit for bit: a run's moves do not depend on its
/// history of condensings, e.g. after an FMU state is set back).
fn moved_on(last: &Schedule, next: &Schedule) -> bool {
    last.len() == next.len() && next.len() >= 3 && next[1..next.len() - 1] == last[2..]
}

/// `(&mut local[i], &mut local[j])` for `i ≠ j`.
fn pair_mut(local: &mut [Local], i: usize, j: usize) -> (&mut Local, &mut Local) {
    if i < j {
        let (head, tail) = local.split_at_mut(j);
        (&mut head[i], &mut tail[0])
    } else {
        let (head, tail) = local.split_at_mut(i);
        (&mut tail[0], &mut head[j])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DisturbanceModel, Mpc, MpcSettings};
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
    /// relative to their largest entry; without soft bounds also the move of the QP
    /// built densely from these definitions and solved cold, within 1e-9 N·m. Most
    /// samples take the shifted condensing, so this checks it as well as the full one.
    #[test]
    fn condensing_matches_the_dense_definition() {
        for (disturbance, soft) in [
            (DisturbanceModel::Input, false),
            (DisturbanceModel::Output, true),
        ] {
            let mut s = settings(disturbance, soft);
            s.input_weights = vec![0.05, 0.02];
            let mut mpc = Mpc::scheduled(set(), s.clone()).unwrap();
            let (np, nc) = (s.prediction_horizon, s.control_horizon);
            let (nu, ny) = (2, 2);
            let nz = nu * nc;
            let plant = model(1.0, &[0.0, 0.0]);
            let mut x = DVector::zeros(4);
            let (mut switches, mut last_model, mut with_offsets) = (0, 0, 0);
            let mut time_varying_samples = 0;
            let (mut max_move_difference, mut constrained): (f64, usize) = (0.0, 0);
            for k in 0..300 {
                let y: Vec<f64> = (&plant.c * &x).iter().copied().collect();
                let r = preview(k, np);
                let u_last = DVector::from_column_slice(&mpc.state().u_last);
                let step = mpc.step_with_preview(&y, &r).unwrap();
                assert!(step.status.is_solved(), "k {k}: {:?}", step.status);
                let j = mpc.state().model;
                let schedule = mpc.last_schedule().to_vec();
                let scheduling = mpc.scheduling.as_deref().unwrap();
                let offsets = scheduling.schedule_needs_offsets(&mpc.local, j, &schedule);
                let models: Vec<StepModel> = schedule
                    .iter()
                    .map(|w| scheduling.step_model(&mpc.local, j, w, offsets))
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
                // The free response the sample used, `f = Φx̂ + s(u[k−1] − u0_j) + 1⊗y0_j +
                // offset`: from the steps for a time-varying schedule, from `Φ` and the
                // offset for one model throughout (`condensed` then holds both).
                let model_j = local.model();
                let x_hat = DVector::from_column_slice(&step.x_filtered);
                let du_last = &u_last - &model_j.u0;
                let y0 = DVector::from_fn(ny * np, |i, _| model_j.y0[i % ny]);
                let f = &phi * &x_hat + &s_free * &du_last + y0 + &base;
                let free = DVector::from_column_slice(local.free_response());
                let d = (&free - &f).amax() / f.amax().max(f64::MIN_POSITIVE);
                assert!(d < 1e-10, "k {k}: free response differs by {d:e} relative");
                let (condensed, offset) = local.prediction_matrices();
                let time_varying = schedule.iter().any(|w| *w != schedule[0]);
                time_varying_samples += usize::from(time_varying);
                let mut compared = vec![("s_free", &s_free), ("s", &dynamic), ("h", &h)];
                if !time_varying {
                    compared.push(("phi", &phi));
                }
                for (name, q) in compared {
                    let p = &condensed[name];
                    let d = (p - q).amax() / q.amax().max(f64::MIN_POSITIVE);
                    assert!(d < 1e-10, "k {k}: {name} differs by {d:e} relative");
                }
                with_offsets += usize::from(offsets);
                match offset {
                    Some(o) => {
                        let d = (o - &base).amax() / base.amax().max(1e-300);
                        assert!(d < 1e-10, "k {k}: offset differs by {d:e} relative");
                    }
                    None => assert!(
                        time_varying || (!offsets && base.amax() == 0.0),
                        "k {k}: offset missing"
                    ),
                }
                if !soft {
                    // The move of the QP built densely from these definitions, solved
                    // cold, against the controller's: `g = SᵀQ_y(f − R) + Tᵀ(M⊗Q_u)(1⊗(u[k−1]
                    // − u0_j))`, rows `u_min ≤ u_j ≤ u_max`, `Δu_min ≤ Δu_j ≤ Δu_max`.
                    let reference = DVector::from_column_slice(&r);
                    let suffix = |l: usize| (l..nc).map(mult).sum::<f64>();
                    let input_term = DVector::from_fn(nz, |i, _| {
                        suffix(i / nu) * weighted(&s.input_weights, i, i) * du_last[i % nu]
                    });
                    let g = dynamic.transpose() * &qy * (f - reference) + input_term;
                    let sigma = h.diagonal().max();
                    let mut a_rows: Vec<DVector<f64>> = Vec::new();
                    let mut b_rows = Vec::new();
                    for row in 0..nz {
                        let (i, e) = (row % nu, unit(nz, row));
                        let t_row = t.row(row).transpose();
                        a_rows.extend([t_row.clone(), -t_row, e.clone(), -e]);
                        b_rows.extend([
                            s.u_max[i] - u_last[i],
                            u_last[i] - s.u_min[i],
                            s.du_max[i],
                            -s.du_min[i],
                        ]);
                    }
                    let a = DMatrix::from_fn(a_rows.len(), nz, |r, c| a_rows[r][c]);
                    let mut qp =
                        crate::active_set::DualActiveSetQp::new(&(&h * (2.0 / sigma)), &a, 1000)
                            .unwrap();
                    let q: Vec<f64> = g.iter().map(|v| 2.0 * v / sigma).collect();
                    let (status, _) = qp.solve(&q, &b_rows, false);
                    assert_eq!(status, crate::active_set::ActiveSetStatus::Solved, "k {k}");
                    constrained += usize::from(!qp.working_set().is_empty());
                    for i in 0..nu {
                        let d = (qp.solution()[i] - step.du[i]).abs();
                        max_move_difference = max_move_difference.max(d);
                        assert!(d <= 1e-9, "k {k}: move {i} differs by {d:e} N·m");
                    }
                }
                switches += usize::from(j != last_model);
                last_model = j;
                let du = DVector::from_column_slice(&step.u) + DVector::from_vec(vec![10.0, -5.0]);
                x = &plant.a * &x + &plant.b * du;
            }
            assert!(switches >= 2, "{switches} estimator switches");
            // Bounds active in most samples (the check covers the constrained QP).
            assert!(
                soft || constrained > 100,
                "{constrained} samples with active bounds"
            );
            assert!(with_offsets > 100, "{with_offsets} samples with offsets");
            assert!(
                time_varying_samples > 100,
                "{time_varying_samples} samples with a time-varying schedule"
            );
            assert!(mpc.recondensed_samples() > 100);
            // Almost every condensing continues from the previous one (the preview moves
            // on by one sample; across estimator switches too).
            let shifted = mpc.shifted_condensings();
            assert!(
                shifted + 2 >= mpc.recondensed_samples(),
                "{shifted} shifted of {} condensings",
                mpc.recondensed_samples()
            );
        }
    }

    /// A condensing continued from the last one (the preview moved on by one sample,
    /// estimator switches included) is the condensing from scratch bit for bit: two
    /// controllers in lockstep, one of them always condensing from scratch, give the same
    /// moves, with and without soft output bounds.
    #[test]
    fn continued_condensing_equals_condensing_from_scratch() {
        for (disturbance, soft) in [
            (DisturbanceModel::Input, false),
            (DisturbanceModel::Output, true),
        ] {
            let s = settings(disturbance, soft);
            let np = s.prediction_horizon;
            let mut continued = Mpc::scheduled(set(), s.clone()).unwrap();
            let mut scratch = Mpc::scheduled(set(), s).unwrap();
            scratch.set_continued_condensing(false);
            let plant = model(1.0, &[0.0, 0.0]);
            let mut x = DVector::zeros(4);
            let mut switches = 0;
            for k in 0..300 {
                let y: Vec<f64> = (&plant.c * &x).iter().copied().collect();
                let r = preview(k, np);
                let model_before = continued.state().model;
                let a = continued.step_with_preview(&y, &r).unwrap();
                let b = scratch.step_with_preview(&y, &r).unwrap();
                assert_eq!(a.u, b.u, "k {k}");
                switches += usize::from(continued.state().model != model_before);
                let du = DVector::from_column_slice(&a.u) + DVector::from_vec(vec![10.0, -5.0]);
                x = &plant.a * &x + &plant.b * du;
            }
            assert!(switches >= 2, "{switches} estimator switches");
            assert_eq!(scratch.shifted_condensings(), 0);
            assert!(
                continued.shifted_condensings() + 2 >= continued.recondensed_samples(),
                "{} of {} condensings continued",
                continued.shifted_condensings(),
                continued.recondensed_samples()
            );
        }
    }

    /// A time-varying QP that serves another sample after another local controller's
    /// condensing was in the steps (no continued condensing: the QPs stay their own
    /// controllers') gets its steps back: its free response is the dense definition's,
    /// `f − 1⊗y0_j` the simulation of the step models from `x̂` under the held input.
    #[test]
    fn a_reused_time_varying_qp_takes_its_steps_back() {
        let s = settings(DisturbanceModel::Input, false);
        let mut mpc = Mpc::scheduled(set(), s.clone()).unwrap();
        mpc.scheduling
            .as_deref_mut()
            .unwrap()
            .set_continue_condensing(false);
        let (np, nc) = (s.prediction_horizon, s.control_horizon);
        // A held reference between the models; the arm near two models in turn.
        let r = [0.05, 0.1];
        let poses = [[-0.25, -0.45], [0.25, 0.45], [-0.25, -0.45], [-0.25, -0.45]];
        let mut reused = 0;
        for (k, y) in poses.iter().enumerate() {
            let u_last = DVector::from_column_slice(&mpc.state().u_last);
            let step = mpc.step(y, &r).unwrap();
            assert!(step.status.is_solved(), "k {k}: {:?}", step.status);
            let j = mpc.state().model;
            let scheduling = mpc.scheduling.as_deref().unwrap();
            let schedule = scheduling.last_schedule().to_vec();
            assert!(
                schedule.iter().any(|w| *w != schedule[0]),
                "k {k}: time-varying"
            );
            // Reused with its steps back: no condensing since (the steps hold the
            // prediction, not a condensing to continue from).
            if k == 2 {
                assert_eq!(
                    scheduling.steps_hold,
                    StepsHold::Prediction(j),
                    "k {k}: served again"
                );
                reused += 1;
            }
            assert_eq!(scheduling.steps_hold.prediction(), Some(j), "k {k}");
            let models: Vec<StepModel> = schedule
                .iter()
                .map(|w| scheduling.step_model(&mpc.local, j, w, true))
                .collect();
            let local = &mpc.local[j];
            let x_hat = DVector::from_column_slice(&step.x_filtered);
            let du_last = &u_last - &local.model().u0;
            let y0 = DVector::from_fn(2 * np, |i, _| local.model().y0[i % 2]);
            let f = simulate(&models, nc, &x_hat, &du_last, &DVector::zeros(2 * nc)) + y0;
            let free = DVector::from_column_slice(local.free_response());
            let d = (&free - &f).amax() / f.amax();
            assert!(d < 1e-12, "k {k}: free response differs by {d:e} relative");
        }
        assert_eq!(reused, 1);
        // `compute_move` on the same QP after another controller's condensing took the
        // steps (a sample near the other model, then the controller moved back without
        // a sample): the move it gave before.
        let x = mpc.state().x_predicted.clone();
        let u_last = mpc.state().u_last.clone();
        let before = mpc.compute_move(&x, &u_last, &r).unwrap();
        mpc.step(&poses[1], &r).unwrap();
        let u = mpc.state().u_last.clone();
        mpc.start_at_rest(&poses[0], &u).unwrap();
        let after = mpc.compute_move(&x, &u_last, &r).unwrap();
        let d = (before.u[0] - after.u[0])
            .abs()
            .max((before.u[1] - after.u[1]).abs());
        assert!(d < 1e-9, "compute_move differs by {d:e} N·m");
    }
}
