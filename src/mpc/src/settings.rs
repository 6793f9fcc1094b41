//! Controller settings with MATLAB MPC Toolbox defaults, and their validation.

use crate::MpcError;

const TOL_ENV: f64 = 1e-10;

/// Where the estimator's integrated disturbances act (see [`crate::estimator`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DisturbanceModel {
    /// An integrated white-noise disturbance added to each measured output: MATLAB's
    /// default. Right for a constant output offset (sensor bias, model gain error on a
    /// stable plant).
    #[default]
    Output,
    /// An integrated white-noise disturbance added to each manipulated variable
    /// (MATLAB's `setindist`, requires as many inputs as outputs here): right for a load
    /// torque — a gravity or friction torque the model does not know — on a plant with
    /// integrating or lightly damped modes, where a constant torque error makes the
    /// output error grow and an output integrator can only follow it with a lag.
    Input,
}

/// Which QP solver computes the move (see [`crate::Mpc`]).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub enum QpSolver {
    /// The dense dual active-set solver of [`crate::active_set`] (Goldfarb–Idnani, Hessian
    /// factorised once, warm-started from the previous sample's active set), with
    /// Clarabel as the fallback when it reaches `qp_max_iter` or reports a numerical
    /// problem. The default.
    #[default]
    ActiveSet,
    /// Clarabel's interior-point method only (built once, `q` and `b` updated per sample).
    Clarabel,
}

/// Noise model of the default state estimator (see [`crate::estimator`]).
///
/// All three are variances of mutually uncorrelated, zero-mean white noise in *scaled*
/// units (each signal divided by its scale factor), as MATLAB's; MATLAB's default is 1
/// for each.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorSettings {
    /// Variance of the white noise added to each scaled manipulated variable (enters the
    /// plant through `B`). Default 1.
    pub input_noise_variance: f64,
    /// Variance of the unit white noise driving each output-disturbance integrator. The
    /// integrator is MATLAB's default, the continuous `1/s` discretised at `Ts`, so the
    /// noise enters with gain `Ts`: the per-sample increment has variance
    /// `Ts² · this · output_scale²`. Default 1.
    pub disturbance_noise_variance: f64,
    /// Variance of the white measurement noise on each scaled measured output. Default 1.
    pub measurement_noise_variance: f64,
    /// Where the integrated disturbances act. Default: on the outputs (MATLAB's).
    pub disturbance_model: DisturbanceModel,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        EstimatorSettings {
            input_noise_variance: 1.0,
            disturbance_noise_variance: 1.0,
            measurement_noise_variance: 1.0,
            disturbance_model: DisturbanceModel::Output,
        }
    }
}

/// Everything that configures an [`crate::Mpc`]. Vectors are per input (`nu`) or per
/// output (`ny`); all input and output values and bounds are absolute (engineering
/// units, offsets `u0`, `y0` included), like MATLAB's. Weights and the estimator's noise
/// act on *scaled* variables (a signal divided by its scale factor), as MATLAB's do.
///
/// Build with [`MpcSettings::defaults`] (or [`MpcSettings::for_model`]) and change fields.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcSettings {
    /// Controller sample time in seconds. `None`: take the model's. `Some(ts)` must equal
    /// the model's `ts` (relative tolerance 1e-9), else [`MpcError::SampleTimeMismatch`]:
    /// this crate does not resample models.
    pub ts: Option<f64>,
    /// Prediction horizon `Np` (steps). Default 100.
    pub prediction_horizon: usize,
    /// Control horizon `Nu` (number of free moves, `1 ≤ Nu ≤ Np`). Default 5. As in
    /// MATLAB, moves `0..Nu-1` are free and the input is held after the last one.
    pub control_horizon: usize,
    /// Scale factor of each input (MATLAB's `ScaleFactor`, > 0; it "should be the
    /// span"). Default: the model's `input_span`, 1 where the model has none.
    pub input_scale: Vec<f64>,
    /// Scale factor of each output (> 0). Default: the model's `output_span`, else 1.
    pub output_scale: Vec<f64>,
    /// Output weights `W_y` on the scaled outputs `y / output_scale` (one per output,
    /// ≥ 0). Default 1 (MATLAB's).
    pub output_weights: Vec<f64>,
    /// Input weights `W_u` on the scaled `(u − u_target) / input_scale` (≥ 0). Default 0.
    pub input_weights: Vec<f64>,
    /// Input-rate weights `W_Δu` on the scaled `Δu / input_scale` (≥ 0). Default 0.1
    /// (MATLAB's). With scale factors equal to the signals' spans this is a loop that
    /// settles in seconds; on raw N·m and rad (scale 1) it is far too heavy for the arm.
    pub input_rate_weights: Vec<f64>,
    /// Absolute input target for the input-weight term. `None`: the model's `u0`
    /// (MATLAB's nominal MV).
    pub input_target: Option<Vec<f64>>,
    /// Hard lower bound on each absolute input. Default −∞.
    pub u_min: Vec<f64>,
    /// Hard upper bound on each absolute input. Default +∞.
    pub u_max: Vec<f64>,
    /// Hard lower bound on each input change per sample, `≤ 0`. Default −∞.
    pub du_min: Vec<f64>,
    /// Hard upper bound on each input change per sample, `≥ 0`. Default +∞.
    pub du_max: Vec<f64>,
    /// Soft lower bound on each absolute output over the prediction horizon. Default −∞.
    pub y_min: Vec<f64>,
    /// Soft upper bound on each absolute output over the prediction horizon. Default +∞.
    pub y_max: Vec<f64>,
    /// Weight `ρ_ε` of the squared slack of the soft output bounds. Default 1e5 (MATLAB's
    /// `Weights.ECR`). The slack `ε` is in scaled units: an output may exceed its bound
    /// by `ε · output_scale`.
    pub ecr_weight: f64,
    /// Noise model of the default Kalman estimator.
    pub estimator: EstimatorSettings,
    /// QP solver. Default [`QpSolver::ActiveSet`] (Clarabel as its fallback).
    pub qp_solver: QpSolver,
    /// Iteration limit per sample of each QP solver (active-set iterations: rows added or
    /// dropped; Clarabel: interior-point iterations). Default 200 (Clarabel's).
    pub qp_max_iter: u32,
    /// Clarabel's absolute and relative duality-gap and feasibility tolerances
    /// (`tol_gap_abs`, `tol_gap_rel`, `tol_feas`). Default 1e-10 (Clarabel's own 1e-8
    /// leaves moves ~1e-3 N·m apart between equivalent solves of this flat QP). The
    /// active-set solver is exact up to rounding and ignores this.
    pub qp_tolerance: f64,
    /// Clarabel wall-time limit per sample in seconds (`f64::INFINITY`: none). Default ∞.
    pub qp_time_limit: f64,
    /// Reuse the Clarabel solver built at construction and only update `q`/`b` per
    /// sample, and warm-start the active-set solver from the previous sample's active set
    /// (default `true`). `false` builds a fresh Clarabel solver every sample and starts
    /// the active-set solver cold: slower, provided for verification.
    pub reuse_solver: bool,
}

impl MpcSettings {
    /// MATLAB defaults for `nu` inputs and `ny` outputs, with the paper's horizons
    /// (`Np` = 100, `Nu` = 5), unbounded inputs and outputs.
    pub fn defaults(nu: usize, ny: usize) -> Self {
        MpcSettings {
            ts: None,
            prediction_horizon: 100,
            control_horizon: 5,
            input_scale: vec![1.0; nu],
            output_scale: vec![1.0; ny],
            output_weights: vec![1.0; ny],
            input_weights: vec![0.0; nu],
            input_rate_weights: vec![0.1; nu],
            input_target: None,
            u_min: vec![f64::NEG_INFINITY; nu],
            u_max: vec![f64::INFINITY; nu],
            du_min: vec![f64::NEG_INFINITY; nu],
            du_max: vec![f64::INFINITY; nu],
            y_min: vec![f64::NEG_INFINITY; ny],
            y_max: vec![f64::INFINITY; ny],
            ecr_weight: 1e5,
            estimator: EstimatorSettings::default(),
            qp_solver: QpSolver::default(),
            qp_max_iter: 200,
            qp_tolerance: TOL_ENV,
            qp_time_limit: f64::INFINITY,
            reuse_solver: true,
        }
    }

    /// [`MpcSettings::defaults`] sized for `model`, with its spans as scale factors.
    pub fn for_model(model: &twolink_lti::StateSpaceModel) -> Self {
        let mut s = Self::defaults(model.nu(), model.ny());
        if let Some(span) = &model.input_span {
            s.input_scale = span.iter().copied().collect();
        }
        if let Some(span) = &model.output_span {
            s.output_scale = span.iter().copied().collect();
        }
        s
    }

    /// True when any soft output bound is finite (the QP then carries a slack variable).
    pub fn has_output_bounds(&self) -> bool {
        self.y_min.iter().chain(&self.y_max).any(|v| v.is_finite())
    }

    /// Check the settings against a model with `nu` inputs and `ny` outputs.
    pub fn validate(&self, nu: usize, ny: usize) -> Result<(), MpcError> {
        let bad = |field: &'static str, reason: String| MpcError::InvalidSettings { field, reason };
        if self.prediction_horizon == 0 {
            return Err(bad("prediction_horizon", "must be ≥ 1".into()));
        }
        if self.control_horizon == 0 || self.control_horizon > self.prediction_horizon {
            return Err(bad(
                "control_horizon",
                format!(
                    "must satisfy 1 ≤ Nu ≤ Np = {}, got {}",
                    self.prediction_horizon, self.control_horizon
                ),
            ));
        }
        let len = |field: &'static str, v: &[f64], n: usize| {
            if v.len() == n {
                Ok(())
            } else {
                Err(MpcError::Dimension {
                    what: field,
                    expected: n,
                    found: v.len(),
                })
            }
        };
        // Scale factors divide: > 0; weights may be 0.
        for (field, v, n, zero_allowed) in [
            ("input_scale", &self.input_scale, nu, false),
            ("output_scale", &self.output_scale, ny, false),
            ("output_weights", &self.output_weights, ny, true),
            ("input_weights", &self.input_weights, nu, true),
            ("input_rate_weights", &self.input_rate_weights, nu, true),
        ] {
            len(field, v, n)?;
            let ok = |w: f64| w.is_finite() && (w > 0.0 || (zero_allowed && w == 0.0));
            if let Some((i, w)) = v.iter().enumerate().find(|(_, w)| !ok(**w)) {
                let rule = if zero_allowed { "≥ 0" } else { "> 0" };
                return Err(bad(
                    field,
                    format!("entry {i} = {w} must be finite and {rule}"),
                ));
            }
        }
        if self.output_weights.iter().all(|&w| w == 0.0) {
            return Err(bad("output_weights", "all zero: nothing to track".into()));
        }
        if let Some(t) = &self.input_target {
            len("input_target", t, nu)?;
            if let Some((i, v)) = t.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(bad(
                    "input_target",
                    format!("entry {i} = {v} is not finite"),
                ));
            }
        }
        for (lo_name, lo, hi_name, hi, n) in [
            ("u_min", &self.u_min, "u_max", &self.u_max, nu),
            ("du_min", &self.du_min, "du_max", &self.du_max, nu),
            ("y_min", &self.y_min, "y_max", &self.y_max, ny),
        ] {
            len(lo_name, lo, n)?;
            len(hi_name, hi, n)?;
            for i in 0..n {
                let (l, h) = (lo[i], hi[i]);
                if l.is_nan() || l == f64::INFINITY {
                    return Err(bad(lo_name, format!("entry {i} = {l} (use −∞ for none)")));
                }
                if h.is_nan() || h == f64::NEG_INFINITY {
                    return Err(bad(hi_name, format!("entry {i} = {h} (use +∞ for none)")));
                }
                if l > h {
                    return Err(bad(
                        lo_name,
                        format!("entry {i}: {lo_name} = {l} > {hi_name} = {h}"),
                    ));
                }
            }
        }
        // Holding the input (Δu = 0) must be allowed, as after the control horizon.
        for i in 0..nu {
            if self.du_min[i] > 0.0 || self.du_max[i] < 0.0 {
                return Err(bad(
                    "du_min",
                    format!(
                        "entry {i}: the rate bounds [{}, {}] must contain 0",
                        self.du_min[i], self.du_max[i]
                    ),
                ));
            }
        }
        if !(self.ecr_weight.is_finite() && self.ecr_weight > 0.0) {
            return Err(bad(
                "ecr_weight",
                format!("{} must be finite and > 0", self.ecr_weight),
            ));
        }
        for (field, v) in [
            (
                "estimator.input_noise_variance",
                self.estimator.input_noise_variance,
            ),
            (
                "estimator.disturbance_noise_variance",
                self.estimator.disturbance_noise_variance,
            ),
            (
                "estimator.measurement_noise_variance",
                self.estimator.measurement_noise_variance,
            ),
        ] {
            let ok = if field == "estimator.input_noise_variance" {
                v.is_finite() && v >= 0.0
            } else {
                v.is_finite() && v > 0.0
            };
            if !ok {
                return Err(bad(
                    field,
                    format!("{v} must be finite and > 0 (input noise ≥ 0)"),
                ));
            }
        }
        if !(self.qp_tolerance.is_finite() && self.qp_tolerance > 0.0 && self.qp_tolerance < 1.0) {
            return Err(bad(
                "qp_tolerance",
                format!("{} must be in (0, 1)", self.qp_tolerance),
            ));
        }
        if self.qp_max_iter == 0 {
            return Err(bad("qp_max_iter", "must be ≥ 1".into()));
        }
        if self.qp_time_limit.is_nan() || self.qp_time_limit <= 0.0 {
            return Err(bad(
                "qp_time_limit",
                format!("{} must be > 0 (∞ for none)", self.qp_time_limit),
            ));
        }
        if let Some(ts) = self.ts {
            if !(ts.is_finite() && ts > 0.0) {
                return Err(bad("ts", format!("{ts} must be finite and > 0")));
            }
        }
        Ok(())
    }
}

/// Memory budget of one controller: [`MpcSettings::check_memory_budget`] refuses
/// settings whose [`MpcSettings::memory_estimate`] exceeds it (the MPC FMU applies it
/// at `fmi2ExitInitializationMode` and to every deserialized state). 256 MiB holds the
/// paper's Np = 100, Nu = 5 (estimated 1 MB on the arm's model with torque bounds)
/// about 250 times over, Np up to about 1,800 with Nu = 5, or Np = Nu up to about 385;
/// it keeps a host from being aborted by an allocation that cannot succeed (an
/// out-of-memory abort is not a panic: nothing can catch it).
pub const DEFAULT_MEMORY_BUDGET_BYTES: u64 = 256 << 20;

impl MpcSettings {
    /// An upper estimate of the heap bytes [`crate::Mpc::new`] needs at its peak for a
    /// model with `nx` states, `nu` inputs and `ny` outputs, computed from the sizes
    /// alone before anything is allocated (`None` only if it does not fit in a `u64`).
    ///
    /// It counts, in f64 (8 bytes; sparse entries 16 with their row index): the
    /// condensed prediction matrices Φ (ny·Np × (nx+ny)), the step responses and the
    /// dynamic matrix S (ny·Np × nu·Nu); the dense ny·Np square the output weights are
    /// applied through while forming the Hessian H = SᵀQS, twice (the matrix product
    /// packs a copy), and the products; SᵀQS, H and the
    /// copies its symmetrisation and eigenvalues take (7·(nu·Nu)²); the constraint rows
    /// (dense, twice, and their sparse copies); and Clarabel's copies of P and A, its
    /// KKT matrix and a dense bound on its LDLᵀ factor ((nvar + rows)² / 2 entries).
    /// `tests/memory_budget.rs` checks it against the peak measured by a counting
    /// allocator.
    pub fn memory_estimate(&self, nx: usize, nu: usize, ny: usize) -> Option<u64> {
        let (nx, nu, ny) = (nx as u128, nu as u128, ny as u128);
        let np = self.prediction_horizon as u128;
        let nc = self.control_horizon as u128;
        let finite = |v: &[f64]| v.iter().filter(|x| x.is_finite()).count() as u128;
        let soft = u128::from(self.has_output_bounds());
        let p = ny * np; // stacked outputs
        let nz = nu * nc; // moves
        let nvar = nz + soft;
        let hard_rows = nc
            * (finite(&self.u_min)
                + finite(&self.u_max)
                + finite(&self.du_min)
                + finite(&self.du_max));
        let soft_rows = soft * (np * (finite(&self.y_min) + finite(&self.y_max)) + 1);
        let m = hard_rows + soft_rows;
        let kkt = nvar + m;
        let dense = p * (nx + ny + nu + nz + 1) // Φ, step responses, S, Q_y
            + 2 * p * p + 2 * p * nz // diag(Q_y), its packed copy in the product SᵀQS
            + 7 * nz * nz // SᵀQS, H, its symmetrisation, the eigenvalue copy and workspace
            + 2 * m * nvar // constraint rows (row vectors and the dense matrix)
            + nvar * nvar; // P before conversion
        let sparse = nvar * (nvar + 1) / 2 + m * nvar; // P (upper) and A in CSC
        let clarabel = 2 * sparse + (nvar * (nvar + 1) / 2 + m * nvar + kkt) + kkt * kkt / 2;
        let counted = 8 * dense + 16 * (sparse + clarabel) + 64 * (kkt + p) + (1 << 16);
        // A quarter more for what the count does not itemise (vector headers, solver
        // scratch); the measured peak stays below the count alone.
        let bytes = counted + counted / 4;
        u64::try_from(bytes).ok()
    }

    /// Refuse settings whose [`MpcSettings::memory_estimate`] exceeds `budget` bytes,
    /// naming the sizes and the figure, before anything is allocated.
    pub fn check_memory_budget(
        &self,
        nx: usize,
        nu: usize,
        ny: usize,
        budget: u64,
    ) -> Result<(), MpcError> {
        let estimate = self.memory_estimate(nx, nu, ny);
        if estimate.is_some_and(|b| b <= budget) {
            return Ok(());
        }
        let needs = estimate.map_or_else(
            || "more than 2^64 bytes".to_string(),
            |b| format!("about {}", twolink_lti::message::bytes(b)),
        );
        Err(MpcError::InvalidSettings {
            field: "prediction_horizon",
            reason: format!(
                "Np = {}, Nu = {} on a model with {nx} states, {nu} inputs and {ny} outputs \
                 needs {needs} for the condensed QP, more than the budget of {}; \
                 use shorter horizons",
                self.prediction_horizon,
                self.control_horizon,
                twolink_lti::message::bytes(budget)
            ),
        })
    }
}
