//! One local model's controller ([`Local`]): construction (estimator, condensed QP,
//! solvers), the sample step, the QP solve with its fallback and the projection onto the
//! hard bounds, and the state operations.

use super::csc::{sparse_csc, upper_csc};
use super::ltv::Condensing;
use super::schedule::StepModel;
#[cfg(doc)]
use super::Mpc;
use super::{check_vec, stack_reference, Condensed, LtvSteps};
use super::{Local, MpcState, MpcStep, MpcWarning, QpOutcome, QpStatus, SampleVectors};
use crate::active_set::{lane_dot, ActiveSetStatus, DualActiveSetQp};
use crate::estimator::SteadyStateKalman;
use crate::{MpcError, MpcSettings, QpSolver};
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
use nalgebra::{DMatrix, DVector};
use std::time::Instant;
use twolink_lti::StateSpaceModel;

impl Local {
    /// Validate `settings` against `model`, design the estimator, condense the QP and
    /// build the Clarabel solver once.
    pub(crate) fn new(model: StateSpaceModel, settings: MpcSettings) -> Result<Local, MpcError> {
        let (nx, nu, ny) = (model.nx(), model.nu(), model.ny());
        // The model's fields are public: re-validate its shapes and values.
        let shape = |what: &'static str, m: &DMatrix<f64>, r: usize, c: usize| {
            if m.shape() != (r, c) {
                return Err(MpcError::Dimension {
                    what,
                    expected: r * c,
                    found: m.nrows() * m.ncols(),
                });
            }
            if let Some((index, &value)) = m.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(MpcError::NonFinite {
                    what,
                    index,
                    name: String::new(),
                    value,
                });
            }
            Ok(())
        };
        shape("model.a", &model.a, nx, nx)?;
        shape("model.b", &model.b, nx, nu)?;
        shape("model.c", &model.c, ny, nx)?;
        shape("model.d", &model.d, ny, nu)?;
        check_vec("model.u0", model.u0.as_slice(), &model.inputs, nu)?;
        check_vec("model.y0", model.y0.as_slice(), &model.outputs, ny)?;
        if nu == 0 {
            return Err(MpcError::InvalidSettings {
                field: "model",
                reason: "the model has no inputs".into(),
            });
        }
        if !(model.ts.is_finite() && model.ts > 0.0) {
            return Err(MpcError::Model(twolink_lti::ModelError::SampleTime(
                model.ts,
            )));
        }
        let max_d = model.d.amax();
        if max_d > 0.0 {
            return Err(MpcError::DirectFeedthrough { max_abs: max_d });
        }
        settings.validate(nu, ny)?;
        if let Some(ts) = settings.ts {
            if (ts - model.ts).abs() > 1e-9 * model.ts {
                return Err(MpcError::SampleTimeMismatch {
                    model_ts: model.ts,
                    controller_ts: ts,
                });
            }
        }
        let kalman = SteadyStateKalman::design(
            &model,
            &settings.estimator,
            &settings.input_scale,
            &settings.output_scale,
        )?;
        // A time-invariant prediction is the time-varying one with every step the same.
        let (np, nc) = (settings.prediction_horizon, settings.control_horizon);
        let mut qp = Condensed::layout(kalman.n(), &settings, nu, ny);
        let mut steps = LtvSteps::new(kalman.n(), nu, ny, np, nc, qp.a.ncols());
        steps.set_constant(&kalman.a, &kalman.b, &kalman.c);
        qp.condense(&mut steps, &settings, None, Condensing::Full, true);
        let u_target = match &settings.input_target {
            Some(t) => DVector::from_column_slice(t),
            None => model.u0.clone(),
        };
        let clarabel_settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .max_iter(settings.qp_max_iter)
            .time_limit(settings.qp_time_limit)
            .tol_gap_abs(settings.qp_tolerance)
            .tol_gap_rel(settings.qp_tolerance)
            .tol_feas(settings.qp_tolerance)
            .build()
            .map_err(|e| MpcError::Solver {
                reason: e.to_string(),
            })?;
        let nvar = qp.a.ncols();
        let p = qp.solver_hessian();
        let active_set = match settings.qp_solver {
            QpSolver::ActiveSet => Some(
                DualActiveSetQp::new(&p, &qp.a, settings.qp_max_iter).ok_or_else(|| {
                    MpcError::Solver {
                        reason: "the QP Hessian is not numerically positive definite".into(),
                    }
                })?,
            ),
            QpSolver::Clarabel => None,
        };
        let p_csc = upper_csc(&p);
        let a_csc = sparse_csc(&qp.a);
        let m = qp.rows.len();
        let cones = if m > 0 {
            vec![SupportedConeT::NonnegativeConeT(m)]
        } else {
            Vec::new()
        };
        let state = MpcState {
            x_predicted: vec![0.0; kalman.n()],
            u_last: model.u0.iter().copied().collect(),
            steps: 0,
            model: 0,
        };
        let sample_vectors = SampleVectors::new(&kalman);
        let kalman_n = kalman.n();
        let mut mpc = Local {
            model,
            settings,
            kalman,
            qp,
            u_target,
            clarabel_settings,
            p_csc,
            p_csc_current: true,
            a_csc,
            cones,
            solver: None,
            active_set,
            state,
            q_vec: vec![0.0; nvar],
            b_vec: vec![0.0; m],
            row_sources: vec![0.0; nu + ny * np],
            free_offset: None,
            linear_term: DVector::zeros(nu * nc),
            y0_stacked: Vec::new(),
            input_deviation: vec![0.0; nu],
            gradient_input: vec![0.0; kalman_n + nu + ny],
            weighted_error: vec![0.0; ny * np],
            prediction_panels: Vec::new(),
            prediction_input: Vec::with_capacity(kalman_n + nu + 2),
            sample_vectors: Some(sample_vectors),
        };
        mpc.y0_stacked = mpc
            .reference_stack(mpc.model.y0.as_slice())
            .as_slice()
            .to_vec();
        mpc.refresh_prediction_maps();
        // Build Clarabel once, on data of the nominal operating point; as the active-set
        // solver's fallback it is built on first use (its setup grows with Np).
        if mpc.settings.qp_solver == QpSolver::Clarabel {
            let x0 = DVector::zeros(mpc.kalman.n());
            let u0 = mpc.model.u0.clone();
            let r0 = mpc.reference_stack(mpc.model.y0.as_slice());
            mpc.fill_qp_data(&x0, &u0, &r0, None);
            mpc.solver = Some(mpc.fresh_solver()?);
        }
        Ok(mpc)
    }

    pub(super) fn fresh_solver(&mut self) -> Result<DefaultSolver<f64>, MpcError> {
        if !self.p_csc_current {
            self.p_csc = upper_csc(&self.qp.solver_hessian());
            self.p_csc_current = true;
        }
        DefaultSolver::new(
            &self.p_csc,
            &self.q_vec,
            &self.a_csc,
            &self.b_vec,
            &self.cones,
            self.clarabel_settings.clone(),
        )
        .map_err(|e| MpcError::Solver {
            reason: e.to_string(),
        })
    }

    /// One controller sample on checked data (the measured outputs, the reference stacked
    /// over the horizon): measurement update, the move, and the time update
    /// `x[k+1|k] = A₀ x[k|k] + B₀ (u[k] − u0) + e₀` with the model of the prediction's
    /// first step (`transition`; `None`: this model's own, no offset), so that the
    /// estimate and the prediction agree and tracking stays offset-free at a hold. A
    /// scheduled MPC's local controller gets the steps of its prediction (`steps`: the
    /// free response of a time-varying one comes from them).
    pub(crate) fn sample(
        &mut self,
        y: &DVector<f64>,
        r: &DVector<f64>,
        transition: Option<&StepModel>,
        steps: Option<&mut LtvSteps>,
    ) -> MpcStep {
        // The sample's vectors live in `self` (taken out while `solve_move` borrows it).
        let mut v = self
            .sample_vectors
            .take()
            .unwrap_or_else(|| SampleVectors::new(&self.kalman));
        v.x_predicted.copy_from_slice(&self.state.x_predicted);
        self.kalman.correct_into(
            &v.x_predicted,
            y,
            &self.model.y0,
            &mut v.kalman,
            &mut v.x_filtered,
        );
        v.u_last.copy_from_slice(&self.state.u_last);
        let result = self.solve_move(&v.x_filtered, &v.u_last, r, steps);
        v.u.copy_from_slice(&result.u);
        let (a, b) = transition.map_or((&self.kalman.a, &self.kalman.b), |t| (&t.a, &t.b));
        v.kalman.affine_update(
            a,
            b,
            &v.x_filtered,
            &v.u,
            &self.model.u0,
            &mut v.x_predicted,
        );
        if let Some(e) = transition.and_then(StepModel::state_offset) {
            v.x_predicted += e;
        }
        self.state
            .x_predicted
            .copy_from_slice(v.x_predicted.as_slice());
        self.state.u_last.copy_from_slice(&result.u);
        self.state.steps += 1;
        self.sample_vectors = Some(v);
        result
    }

    /// The dynamic state, for the hand-over between local models.
    pub(crate) fn state_mut(&mut self) -> &mut MpcState {
        &mut self.state
    }

    /// [`Mpc::compute_move`] for this model (`steps` as for [`Local::sample`]).
    pub(crate) fn compute_move(
        &mut self,
        x_filtered: &[f64],
        u_last: &[f64],
        reference: &[f64],
        steps: Option<&mut LtvSteps>,
    ) -> Result<MpcStep, MpcError> {
        let x = check_vec("x_filtered", x_filtered, &[], self.kalman.n())?;
        let u = check_vec("u_last", u_last, &self.model.inputs, self.model.nu())?;
        let r = self.checked_reference_stack(reference)?;
        Ok(self.solve_move(&x, &u, &r, steps))
    }

    /// Validate reference rows (a positive multiple of `ny`, finite) and stack them over
    /// the horizon.
    pub(crate) fn checked_reference_stack(
        &self,
        reference: &[f64],
    ) -> Result<DVector<f64>, MpcError> {
        self.check_reference(reference)?;
        Ok(self.reference_stack(reference))
    }

    /// The checks of [`Mpc::checked_reference_stack`].
    pub(super) fn check_reference(&self, reference: &[f64]) -> Result<(), MpcError> {
        let ny = self.model.ny();
        if reference.is_empty() || !reference.len().is_multiple_of(ny) {
            return Err(MpcError::Dimension {
                what: "reference (rows of one value per output)",
                expected: ny * self.settings.prediction_horizon,
                found: reference.len(),
            });
        }
        if let Some((index, &value)) = reference.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(MpcError::NonFinite {
                what: "reference",
                index,
                name: self
                    .model
                    .outputs
                    .get(index % ny)
                    .cloned()
                    .unwrap_or_default(),
                value,
            });
        }
        Ok(())
    }

    /// `[r[k+1]; …; r[k+Np]]` from the given rows, the last row held.
    pub(super) fn reference_stack(&self, reference: &[f64]) -> DVector<f64> {
        let ny = self.model.ny();
        let mut stacked = DVector::zeros(ny * self.settings.prediction_horizon);
        stack_reference(reference, ny, stacked.as_mut_slice());
        stacked
    }

    pub(crate) fn solve_move(
        &mut self,
        x: &DVector<f64>,
        u_last: &DVector<f64>,
        r: &DVector<f64>,
        steps: Option<&mut LtvSteps>,
    ) -> MpcStep {
        let nu = self.model.nu();
        let nz = nu * self.settings.control_horizon;
        let c0 = self.fill_qp_data(x, u_last, r, steps);
        let t0 = Instant::now();
        let mut outcome = None;
        if let Some(qp) = self.active_set.as_mut() {
            let (status, iterations) =
                qp.solve(&self.q_vec, &self.b_vec, self.settings.reuse_solver);
            let status = match status {
                ActiveSetStatus::Solved => Some(QpStatus::Solved),
                ActiveSetStatus::PrimalInfeasible => Some(QpStatus::PrimalInfeasible),
                // Trouble: Clarabel decides.
                ActiveSetStatus::MaxIterations | ActiveSetStatus::NumericalError => None,
            };
            if let Some(status) = status {
                outcome = Some(QpOutcome {
                    solver: QpSolver::ActiveSet,
                    status,
                    iterations,
                });
            }
        }
        let outcome = match outcome {
            Some(o) => Ok(o),
            None => self.solve_clarabel(),
        };
        let solve_time = t0.elapsed().as_secs_f64();
        let hold = |status, iterations, solver, warning| {
            let (u, du) = self.move_within_bounds(u_last, &vec![0.0; nu]);
            MpcStep {
                u,
                du,
                status,
                solver,
                iterations,
                solve_time,
                slack: 0.0,
                cost: f64::NAN,
                warning: Some(warning),
                x_filtered: x.iter().copied().collect(),
            }
        };
        let outcome = match outcome {
            Ok(o) => o,
            Err(reason) => {
                return hold(
                    QpStatus::Other,
                    0,
                    QpSolver::Clarabel,
                    MpcWarning::SolverRebuild { reason },
                )
            }
        };
        let QpOutcome {
            solver,
            status,
            iterations,
        } = outcome;
        if !status.is_solved() {
            return hold(
                status,
                iterations,
                solver,
                MpcWarning::QpFailed { status, iterations },
            );
        }
        let sol = self.solution_of(solver);
        let z = &sol[..nz];
        let slack = if sol.len() > nz {
            sol[nz].max(0.0) / self.qp.slack_scale
        } else {
            0.0
        };
        // zᵀHz + 2gᵀz without temporaries: column c of H (symmetric) is its row c; each
        // (Hz)_c in four lanes (not one chain of nz dependent additions per entry).
        let quadratic_and_linear: f64 = self
            .qp
            .h
            .as_slice()
            .chunks_exact(nz)
            .zip(z)
            .zip(self.linear_term.iter())
            .map(|((h_col, zc), gc)| zc * (lane_dot(h_col, z) + 2.0 * gc))
            .sum();
        let cost = quadratic_and_linear + c0 + self.settings.ecr_weight * slack * slack;
        // Project the first move onto the hard bounds (removes solver-tolerance
        // violations; the set is non-empty whenever the QP was feasible).
        let (u, du) = self.move_within_bounds(u_last, &sol[..nu]);
        MpcStep {
            u,
            du,
            status,
            solver,
            iterations,
            solve_time,
            slack,
            cost,
            warning: (status == QpStatus::AlmostSolved)
                .then_some(MpcWarning::ReducedAccuracy { status }),
            x_filtered: x.iter().copied().collect(),
        }
    }

    /// The solution `[Δu; ε']` `solver` left (empty when it has none).
    pub(super) fn solution_of(&self, solver: QpSolver) -> &[f64] {
        match solver {
            QpSolver::ActiveSet => self.active_set.as_ref().map(|qp| qp.solution()),
            QpSolver::Clarabel => self.solver.as_ref().map(|s| s.solution.x.as_slice()),
        }
        .unwrap_or(&[])
    }

    /// Clarabel on the current `q_vec`/`b_vec` (reused, or rebuilt when `reuse_solver` is
    /// false, when there is none yet, or when an update is refused). `Err`: the rebuild
    /// failed.
    pub(super) fn solve_clarabel(&mut self) -> Result<QpOutcome, String> {
        let reuse = self.settings.reuse_solver;
        if let (true, Some(solver)) = (reuse, self.solver.as_mut()) {
            // Both updates are accepted by construction (presolve off, zeros kept,
            // same lengths); a failure would leave stale data, so rebuild instead.
            let ok = solver.update_q(&self.q_vec).is_ok() && solver.update_b(&self.b_vec).is_ok();
            if !ok {
                self.solver = None;
            }
        } else {
            self.solver = None;
        }
        if self.solver.is_none() {
            self.solver = Some(self.fresh_solver().map_err(|e| e.to_string())?);
        }
        let Some(solver) = self.solver.as_mut() else {
            return Err("no solver".into());
        };
        solver.solve();
        let sol = &solver.solution;
        let mut status = QpStatus::from_clarabel(sol.status);
        if status.is_solved() && sol.x.iter().any(|v| !v.is_finite()) {
            status = QpStatus::NonFiniteSolution;
        }
        Ok(QpOutcome {
            solver: QpSolver::Clarabel,
            status,
            iterations: sol.iterations,
        })
    }

    /// The input `u = u[k−1] + Δu` closest to the wanted move that honours the hard
    /// bounds: `u` is clamped to `[u_min, u_max] ∩ [u[k−1] + Δu_min, u[k−1] + Δu_max]`.
    /// When that set is empty (the last input lies outside `[u_min, u_max]` farther than
    /// one rate step, so the QP was infeasible) the rate bound wins: the input moves
    /// toward `[u_min, u_max]` by the largest step the rate bound allows, and reaches it
    /// as fast as possible (unless the step is lost to rounding, `u[k−1] + Δu_min ==
    /// u[k−1]`: then nothing could ever bring the input back and it is set to the bound).
    /// A held move (`Δu = 0` wanted) is thereby the last input projected onto the bounds. Returns `(u, Δu)`, `Δu = u − u[k−1]` as applied.
    pub(super) fn move_within_bounds(
        &self,
        u_last: &DVector<f64>,
        du_wanted: &[f64],
    ) -> (Vec<f64>, Vec<f64>) {
        let s = &self.settings;
        let mut u = vec![0.0; u_last.len()];
        for i in 0..u.len() {
            let reach_lo = u_last[i] + s.du_min[i];
            let reach_hi = u_last[i] + s.du_max[i];
            let lo = s.u_min[i].max(reach_lo);
            let hi = s.u_max[i].min(reach_hi);
            u[i] = if lo <= hi {
                (u_last[i] + du_wanted[i]).clamp(lo, hi)
            } else if u_last[i] > s.u_max[i] {
                // A rate step lost to rounding (|u| beyond 2⁵³ rate steps) can never
                // bring the input back: then the input bound wins.
                if reach_lo < u_last[i] {
                    reach_lo
                } else {
                    s.u_max[i]
                }
            } else if reach_hi > u_last[i] {
                reach_hi
            } else {
                s.u_min[i]
            };
        }
        let du = u.iter().zip(u_last.iter()).map(|(a, b)| a - b).collect();
        (u, du)
    }

    /// [`Mpc::advance_without_measurement`] for this model, by repeated squaring of the
    /// affine map.
    pub(crate) fn advance_without_measurement(&mut self, samples: u64) -> Result<(), MpcError> {
        if samples == 0 {
            return Ok(());
        }
        let n = self.kalman.n();
        let u_dev = DVector::from_column_slice(&self.state.u_last) - &self.model.u0;
        let drive = &self.kalman.b * u_dev;
        let mut x = DVector::from_column_slice(&self.state.x_predicted);
        // f(x) = Aₐ x + d; f^(2^j)(x) = P x + Q d with P = Aₐ^(2^j), Q = Σ_{i<2^j} Aₐ^i.
        let mut power = self.kalman.a.clone();
        let mut sum = DMatrix::<f64>::identity(n, n);
        let mut remaining = samples;
        loop {
            if remaining & 1 == 1 {
                x = &power * x + &sum * &drive;
            }
            remaining >>= 1;
            if remaining == 0 {
                break;
            }
            sum = &sum + &power * &sum;
            power = &power * &power;
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(MpcError::InvalidState {
                reason: format!(
                    "the estimate is not finite after {samples} samples without a measurement \
                     (the model is unstable over that span)"
                ),
            });
        }
        self.state.x_predicted = x.iter().copied().collect();
        self.state.steps = self.state.steps.saturating_add(samples);
        Ok(())
    }

    /// [`Mpc::start_at_rest`] for this model.
    pub(crate) fn start_at_rest(
        &mut self,
        measured_y: &[f64],
        u_last: &[f64],
    ) -> Result<(), MpcError> {
        let (nu, ny, n) = (self.model.nu(), self.model.ny(), self.kalman.n());
        let y = check_vec("measured_y", measured_y, &self.model.outputs, ny)?;
        let u = check_vec("u_last", u_last, &self.model.inputs, nu)?;
        let mut lhs = DMatrix::zeros(n + ny, n);
        lhs.view_mut((0, 0), (n, n))
            .copy_from(&(DMatrix::identity(n, n) - &self.kalman.a));
        lhs.view_mut((n, 0), (ny, n)).copy_from(&self.kalman.c);
        let mut rhs = DVector::zeros(n + ny);
        rhs.rows_mut(0, n)
            .copy_from(&(&self.kalman.b * (&u - &self.model.u0)));
        rhs.rows_mut(n, ny).copy_from(&(y - &self.model.y0));
        let svd =
            twolink_lti::bounded::svd(&lhs, true, true).map_err(|e| MpcError::InvalidState {
                reason: format!("steady state at rest: {e}"),
            })?;
        let tolerance = f64::EPSILON * (n + ny) as f64 * svd.singular_values.max();
        let x = svd
            .solve(&rhs, tolerance)
            .map_err(|e| MpcError::InvalidState {
                reason: format!("steady state at rest: {e}"),
            })?;
        if x.iter().any(|v| !v.is_finite()) {
            return Err(MpcError::InvalidState {
                reason: "the steady state at rest is not finite".into(),
            });
        }
        self.state = MpcState {
            x_predicted: x.iter().copied().collect(),
            u_last: u.iter().copied().collect(),
            steps: self.state.steps,
            model: self.state.model,
        };
        Ok(())
    }

    /// [`Mpc::start_from_measurement`] for this model.
    pub(crate) fn start_from_measurement(&mut self, measured_y: &[f64]) -> Result<(), MpcError> {
        let (nx, ny) = (self.model.nx(), self.model.ny());
        let y = check_vec("measured_y", measured_y, &self.model.outputs, ny)?;
        if !self.model.is_integrating() {
            return Ok(());
        }
        let tolerance = self.model.integrator_tolerance();
        let shifted = &self.model.a - DMatrix::identity(nx, nx);
        let svd = shifted.svd(false, true);
        let v_t = svd.v_t.as_ref().expect("computed");
        let modes: Vec<usize> = (0..svd.singular_values.len())
            .filter(|&k| svd.singular_values[k] <= tolerance)
            .collect();
        if modes.is_empty() {
            return Ok(());
        }
        let basis = DMatrix::from_fn(nx, modes.len(), |r, c| v_t[(modes[c], r)]);
        let x = DVector::from_column_slice(&self.state.x_predicted);
        let predicted = &self.kalman.c * &x + &self.model.y0;
        let residual = y - predicted;
        let cv = (&self.model.c * &basis).svd(true, true);
        let cut = f64::EPSILON * (nx + ny) as f64 * cv.singular_values.max();
        let alpha = cv
            .solve(&residual, cut)
            .map_err(|e| MpcError::InvalidState {
                reason: format!("start from the measured output: {e}"),
            })?;
        let shift = &basis * alpha;
        if shift.iter().any(|v| !v.is_finite()) {
            return Err(MpcError::InvalidState {
                reason: "the start from the measured output is not finite".into(),
            });
        }
        for (slot, d) in self.state.x_predicted.iter_mut().zip(shift.iter()) {
            *slot += d;
        }
        Ok(())
    }

    /// Back to the initial state: estimate zero (nominal operating point, no
    /// disturbance), last input `u0` (MATLAB's default `mpcstate`).
    pub(crate) fn reset(&mut self) {
        self.state = MpcState {
            x_predicted: vec![0.0; self.kalman.n()],
            u_last: self.model.u0.iter().copied().collect(),
            steps: 0,
            model: self.state.model,
        };
    }

    /// The dynamic state (serialisable).
    pub(crate) fn state(&self) -> &MpcState {
        &self.state
    }

    /// Restore a state obtained from [`Mpc::state`] (lengths and finiteness checked).
    pub(crate) fn set_state(&mut self, state: MpcState) -> Result<(), MpcError> {
        let n = self.kalman.n();
        let nu = self.model.nu();
        if state.x_predicted.len() != n || state.u_last.len() != nu {
            return Err(MpcError::InvalidState {
                reason: format!(
                    "x_predicted has {} entries (expected {n}), u_last {} (expected {nu})",
                    state.x_predicted.len(),
                    state.u_last.len()
                ),
            });
        }
        if state
            .x_predicted
            .iter()
            .chain(&state.u_last)
            .any(|v| !v.is_finite())
        {
            return Err(MpcError::InvalidState {
                reason: "non-finite entries".into(),
            });
        }
        self.state = state;
        Ok(())
    }

    pub(crate) fn model(&self) -> &StateSpaceModel {
        &self.model
    }

    pub(crate) fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    pub(crate) fn estimator(&self) -> &SteadyStateKalman {
        &self.kalman
    }

    /// The active-set solver's working set, ascending, into `rows` (empty without one).
    pub(crate) fn active_rows(&self, rows: &mut Vec<usize>) {
        rows.clear();
        if let Some(solver) = &self.active_set {
            rows.extend_from_slice(solver.working_set());
            rows.sort_unstable();
        }
    }

    /// Number of QP variables.
    pub(crate) fn qp_variables(&self) -> usize {
        self.qp.a.ncols()
    }

    #[cfg(test)]
    pub(crate) fn hessian_regularization(&self) -> f64 {
        self.qp.regularization
    }
}
