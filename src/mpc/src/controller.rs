//! The controller object [`Mpc`] (one model, or gain-scheduled on a model set), its
//! public types, and the data of its local controllers and their condensed QPs (the
//! work is in `controller/local.rs`, `qp_data.rs` and `ltv.rs`).

use crate::active_set::DualActiveSetQp;
use crate::estimator::{KalmanScratch, SteadyStateKalman};
use crate::{MpcError, MpcSettings, QpSolver};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use twolink_lti::model_set::ModelSet;
use twolink_lti::StateSpaceModel;

mod csc;
mod local;
mod ltv;
mod qp_data;
mod regularization;
mod schedule;
mod sliding;
use ltv::LtvSteps;
pub use schedule::Schedule;
use schedule::Scheduling;
use sliding::SlidingMatrix;

/// Outcome of one QP solve (Clarabel's status, owned here so callers need no Clarabel).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[non_exhaustive]
pub enum QpStatus {
    Solved,
    AlmostSolved,
    PrimalInfeasible,
    AlmostPrimalInfeasible,
    DualInfeasible,
    AlmostDualInfeasible,
    MaxIterations,
    MaxTime,
    NumericalError,
    InsufficientProgress,
    /// The solver returned a non-finite solution although it reported success.
    NonFiniteSolution,
    /// Anything else (not run, callback-terminated, solver setup failure).
    Other,
}

impl QpStatus {
    fn from_clarabel(s: SolverStatus) -> Self {
        match s {
            SolverStatus::Solved => QpStatus::Solved,
            SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
            SolverStatus::PrimalInfeasible => QpStatus::PrimalInfeasible,
            SolverStatus::AlmostPrimalInfeasible => QpStatus::AlmostPrimalInfeasible,
            SolverStatus::DualInfeasible => QpStatus::DualInfeasible,
            SolverStatus::AlmostDualInfeasible => QpStatus::AlmostDualInfeasible,
            SolverStatus::MaxIterations => QpStatus::MaxIterations,
            SolverStatus::MaxTime => QpStatus::MaxTime,
            SolverStatus::NumericalError => QpStatus::NumericalError,
            SolverStatus::InsufficientProgress => QpStatus::InsufficientProgress,
            _ => QpStatus::Other,
        }
    }

    /// True when the move was computed by the QP (full or reduced accuracy); false when
    /// the last move was held.
    pub fn is_solved(self) -> bool {
        matches!(self, QpStatus::Solved | QpStatus::AlmostSolved)
    }

    /// Integer code for diagnostics outputs: 1 solved, 2 almost solved, negative codes
    /// for failures (−1 primal infeasible, −2 almost primal infeasible, −3 dual
    /// infeasible, −4 almost dual infeasible, −5 max iterations, −6 max time,
    /// −7 numerical error, −8 insufficient progress, −9 non-finite solution, −10 other).
    pub fn code(self) -> i32 {
        match self {
            QpStatus::Solved => 1,
            QpStatus::AlmostSolved => 2,
            QpStatus::PrimalInfeasible => -1,
            QpStatus::AlmostPrimalInfeasible => -2,
            QpStatus::DualInfeasible => -3,
            QpStatus::AlmostDualInfeasible => -4,
            QpStatus::MaxIterations => -5,
            QpStatus::MaxTime => -6,
            QpStatus::NumericalError => -7,
            QpStatus::InsufficientProgress => -8,
            QpStatus::NonFiniteSolution => -9,
            QpStatus::Other => -10,
        }
    }
}

impl std::fmt::Display for QpStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Debug::fmt(self, f)
    }
}

/// A non-fatal problem in one controller step (the step still returns a finite input).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MpcWarning {
    #[error(
        "QP not solved (status {status}, {iterations} iterations): last move held, kept within \
         the hard input bounds (an input outside them moves back as fast as its rate bound allows)"
    )]
    QpFailed { status: QpStatus, iterations: u32 },
    #[error("QP solved to reduced accuracy only (status {status})")]
    ReducedAccuracy { status: QpStatus },
    #[error("QP solver could not be rebuilt ({reason}): last move held")]
    SolverRebuild { reason: String },
}

/// Result of one controller step: the absolute input to apply and diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcStep {
    /// Absolute input `u[k]` to apply until the next sample (never NaN).
    pub u: Vec<f64>,
    /// Applied move `Δu[k] = u[k] − u[k−1]`.
    pub du: Vec<f64>,
    /// QP outcome (of the solver in `solver`).
    pub status: QpStatus,
    /// The solver whose result this is: the active-set solver, or Clarabel when it was
    /// selected or the active-set solver fell back to it.
    pub solver: QpSolver,
    /// Iterations of that solver (active set: rows added or dropped; Clarabel:
    /// interior-point iterations).
    pub iterations: u32,
    /// Wall time in seconds of the QP solve (every solver tried; for Clarabel including
    /// `update_q`/`update_b`, or the rebuild when `reuse_solver` is false).
    pub solve_time: f64,
    /// Slack `ε` of the soft output bounds (0 without soft bounds or on failure).
    pub slack: f64,
    /// Optimal value of the full cost (C1), constant terms included (NaN on failure).
    pub cost: f64,
    /// Set when the QP failed (last move held) or was solved to reduced accuracy.
    pub warning: Option<MpcWarning>,
    /// Filtered augmented estimate `x[k|k]` the move was computed from (plant deviation
    /// states, then output-disturbance states).
    pub x_filtered: Vec<f64>,
}

/// The controller's dynamic state, enough to resume exactly (FMU get/set FMU state).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcState {
    /// Predicted augmented estimate `x[k|k−1]` (plant deviation states, then the
    /// output-disturbance states), length `nx + ny`.
    pub x_predicted: Vec<f64>,
    /// Last applied absolute input `u[k−1]`.
    pub u_last: Vec<f64>,
    /// Number of steps taken since construction or [`Mpc::reset`].
    pub steps: u64,
    /// The local model whose deviation coordinates `x_predicted` is in (0 for one model;
    /// see [`Mpc::scheduled`]).
    #[serde(default)]
    pub model: usize,
}

/// What a constraint row bounds; `b` of each row is recomputed from it per sample.
#[derive(Debug, Clone, Copy)]
enum Row {
    /// `u_j,i ≤ u_max_i`, `j` the move index.
    UMax {
        i: usize,
    },
    UMin {
        i: usize,
    },
    DuMax {
        i: usize,
    },
    DuMin {
        i: usize,
    },
    /// `y_t,i − ε ≤ y_max_i`, `t` the prediction step (0-based: y[k+t+1]).
    YMax {
        t: usize,
        i: usize,
    },
    YMin {
        t: usize,
        i: usize,
    },
    /// `ε ≥ 0`.
    Slack,
}

/// What one QP solver returned; the solution `[Δu; ε']` (in the solvers' variables)
/// stays in that solver ([`Mpc::solution_of`]).
struct QpOutcome {
    solver: QpSolver,
    status: QpStatus,
    iterations: u32,
}

/// `b = constant + coef · sources[index]` of one row, `sources = [u[k−1]; f]` (the last
/// input, then the free response; see [`Mpc::row_sources`]): the input-bound rows read
/// `u[k−1]`, the soft output rows `f`, the rate and slack rows nothing (`coef` 0).
#[derive(Debug, Clone, Copy)]
struct RowMap {
    constant: f64,
    coef: f64,
    index: usize,
}

impl RowMap {
    fn of(row: Row, settings: &MpcSettings, nu: usize, ny: usize) -> RowMap {
        let map = |constant, coef, index| RowMap {
            constant,
            coef,
            index,
        };
        match row {
            Row::UMax { i } => map(settings.u_max[i], -1.0, i),
            Row::UMin { i } => map(-settings.u_min[i], 1.0, i),
            Row::DuMax { i } => map(settings.du_max[i], 0.0, 0),
            Row::DuMin { i } => map(-settings.du_min[i], 0.0, 0),
            Row::YMax { t, i } => map(settings.y_max[i], -1.0, nu + t * ny + i),
            Row::YMin { t, i } => map(-settings.y_min[i], 1.0, nu + t * ny + i),
            Row::Slack => map(0.0, 0.0, 0),
        }
    }
}

/// The condensed QP data (built once, in O(Np): the prediction matrices by recursion,
/// `H` from row-scaled `S`; no matrix of size (ny·Np)²).
#[derive(Debug, Clone)]
struct Condensed {
    /// `Φ`: free response to the state, (ny·Np) × (nx+ny), block i = Cₐ Aₐ^(i+1).
    phi: DMatrix<f64>,
    /// Step-response stack, (ny·Np) × nu, block i = s_(i+1) = Σ_{m=1..i+1} Cₐ Aₐ^(m−1) Bₐ.
    s_free: DMatrix<f64>,
    /// Dynamic matrix, (ny·Np) × (nu·Nu), block (i, l) = s_(i+1−l).
    s: SlidingMatrix,
    /// `Qy` diagonal, length ny·Np (squared output weights over squared scale factors).
    qy: DVector<f64>,
    /// `Qu` diagonal, length nu (squared input weights over squared scale factors).
    qu: Vec<f64>,
    /// `SᵀQ_yS` (upper triangle), kept for the next condensing to continue from.
    sqs: SlidingMatrix,
    /// Hessian `H` of `zᵀHz + 2gᵀz` over the moves (regularised).
    h: DMatrix<f64>,
    /// The linear term as a small map: `g = G [x̂; u[k−1] − u0; y0 − r] + g₀` when the
    /// reference `r` is held over the horizon, `G = SᵀQy [Φ, s, 1⊗I]`,
    /// nz × (n + nu + ny), column-major (formed while condensing).
    gradient_map: DMatrix<f64>,
    /// `g₀ = SᵀQy offset` (zeros without an offset), length nz.
    gradient_constant: Vec<f64>,
    /// Whether the last condensing formed `gradient_map` and `gradient_constant` (the
    /// time-invariant one always; a time-varying one for a held reference on a schedule
    /// constant over the horizon only, where the QP serves several samples: otherwise
    /// `g = SᵀQy(f − R)` directly, one pass over `S`).
    gradient_map_current: bool,
    /// Whether the prediction's steps differ over the horizon (a scheduled MPC's
    /// schedule that is not one model throughout): then the condensing forms neither
    /// `Φ` nor the free-response offset, and each sample forms the free response from
    /// the steps by recursion (`LtvSteps::free_response`: O(Np·n²) a sample against
    /// `Φ`'s O(Np·n³) a condensing, which a time-varying schedule repeats each sample).
    time_varying: bool,
    /// Multiplicity of each move in the input-weight term: 1, …, 1, Np − Nu + 1.
    mult: Vec<f64>,
    /// Diagonal regularisation added to `H`.
    regularization: f64,
    /// `σ = max diag(H)`: Clarabel gets `P = 2H/σ`, `q = 2g/σ` (same minimiser). With
    /// torques in N·m and angles in rad `H` is ~1e-5, and Clarabel's absolute gap
    /// tolerance would otherwise leave active bounds ~1e-4 N·m inside.
    objective_scale: f64,
    /// `κ = √(ρ_ε/σ)`: Clarabel's slack variable is `ε' = κ ε`, so its Hessian entry is
    /// 2 like the moves' instead of ~1e10 (beyond what equilibration can even out).
    slack_scale: f64,
    rows: Vec<Row>,
    /// The soft output rows: `(row of A, row of S, sign)` (`Row::YMax` +1, `YMin` −1).
    soft_rows: Vec<(usize, usize, f64)>,
    /// `b` of each row as an affine function of the last input and the free response.
    row_maps: Vec<RowMap>,
    /// Constraint matrix (dense, converted to CSC for Clarabel).
    a: DMatrix<f64>,
}

/// A linear MPC (MATLAB MPC Toolbox semantics) on a [`StateSpaceModel`] ([`Mpc::new`]),
/// or gain-scheduled on a [`ModelSet`] of local models ([`Mpc::scheduled`], the
/// prediction along a schedule of the models: see `controller/schedule.rs`); one type, one sample
/// step.
///
/// # QP
/// Decision `z = [Δu₀; …; Δu_(Nu−1); ε]` (Clarabel sees scaled `σ`, `κ`, see below) (ε only with soft output bounds). With the
/// filtered estimate `x̂ = x[k|k]` of the augmented model (see [`crate::estimator`]),
/// the predictions are `Y = S z_Δu + f`, `f = Φ x̂ + s (u[k−1] − u0) + 1⊗y0`, where `s_m`
/// are step-response coefficients, and the inputs are `u_j = u[k−1] + Σ_{l≤j} Δu_l`
/// (`j < Nu`; `u_j = u_(Nu−1)` afterwards). Hence (C1) is `zᵀHz + 2gᵀz + c₀ + ρ_ε ε²`:
///
/// ```text
/// H = SᵀQ_yS + Tᵀ(M⊗Q_u)T + I⊗Q_Δu,     g = SᵀQ_y(f − R) + Tᵀ(M⊗Q_u)(1⊗(u[k−1] − u_t))
/// ```
///
/// with `R = [r[k+1]; …; r[k+Np]]` the reference over the horizon (the current one held
/// without preview), `T` block lower-triangular ones and `M = diag(1, …, 1, Np − Nu + 1)` counting how
/// often each move is applied. Clarabel gets `P = 2H/σ` (upper triangle) and `q = 2g/σ`, `σ = max diag H`;
/// only `q` and `b` change per sample. Bounds: `u_min ≤ u_j ≤ u_max` and
/// `Δu_min ≤ Δu_j ≤ Δu_max` for `j < Nu` — exactly the horizon's constraints, since
/// `u` is held (and `Δu = 0`) after the control horizon; soft
/// `y_min − ε s_y ≤ y ≤ y_max + ε s_y` at every prediction step (ECR vector 1 on the
/// scaled outputs, MATLAB's default), `ε ≥ 0`. `Q_y`, `Q_u`, `Q_Δu` are the squared
/// weights divided by the squared scale factors: the weights act on scaled variables.
///
/// # Condensing
/// One construction for every prediction: the time-invariant model is the time-varying
/// prediction of a schedule with every step the same, condensed by the forward
/// recursions of `controller/ltv.rs`.
///
/// # Regularisation
/// With zero input weights and a small rate weight, `H` can be near-singular. Like
/// MATLAB (which adds a small multiple of the identity when the Hessian is not
/// numerically positive definite) we add `δ I`, `δ = 10 √ε_mach · max(1, λ_max(H))`,
/// only when `λ_min(H) < δ`; with MATLAB's default rate weight 0.1 nothing is added.
/// The decision is made without an eigen-decomposition when a Cholesky factor of a
/// shifted `H` settles it (`controller/ltv.rs`). See [`Mpc::hessian_regularization`].
///
/// # Solvers
/// [`MpcSettings::qp_solver`] selects the solver. The default is the dense dual
/// active-set solver of [`crate::active_set`] on exactly the data Clarabel gets (`P`,
/// `q`, `A`, `b` above): `P` is factorised once in [`Mpc::new`], each sample starts from
/// the previous sample's active set. When it reaches `qp_max_iter` or reports a
/// numerical problem, Clarabel solves the same sample (built on first use); an
/// infeasible QP is a result, not a reason to fall back. [`MpcStep::solver`] tells which
/// solver produced the step.
///
/// # Failure handling
/// The QP status is checked every sample; unless the solver reports `Solved` or
/// `AlmostSolved` (with a finite solution) the last move is held, and the step carries
/// an [`MpcWarning`]. Every applied move — solved or held — is finally projected onto the
/// hard bounds (a move of at most the solver tolerance after a solve), so `u_min ≤ u ≤
/// u_max` and `Δu_min ≤ Δu ≤ Δu_max` hold exactly. Where both cannot hold (the last input
/// lies outside `[u_min, u_max]` by more than one rate step, e.g. a model whose `u0` is
/// outside the bounds; the QP is then infeasible) the rate bound is kept and the input
/// moves toward `[u_min, u_max]` as fast as it allows, with [`MpcWarning::QpFailed`],
/// until it is back inside (an input so far out that a rate step is lost to rounding,
/// e.g. `u0 = 1.7e308`, is set to the bound instead).
pub struct Mpc {
    /// One controller per local model (one for [`Mpc::new`]): its estimator, and the QP
    /// of the last prediction it was the estimator's model for.
    local: Vec<Local>,
    /// How the prediction follows the operating point; `None`: one model, its QP fixed
    /// at build.
    scheduling: Option<Box<Scheduling>>,
    /// Which local controller holds the estimate.
    current: usize,
    /// The reference stacked over the horizon (reused each sample; empty only inside
    /// `step_with_preview`).
    reference_buffer: DVector<f64>,
}

/// The parts of [`Mpc`] of one local model: model, estimator, condensed QP and solvers,
/// the per-sample scratch, and the dynamic state while it holds the estimate.
struct Local {
    model: StateSpaceModel,
    settings: MpcSettings,
    kalman: SteadyStateKalman,
    qp: Condensed,
    u_target: DVector<f64>,
    clarabel_settings: DefaultSettings<f64>,
    /// Clarabel's `P` (upper triangle), when `p_csc_current`: the time-varying
    /// condensing leaves it to Clarabel's first use after it (the active-set solver,
    /// the default, does not read it).
    p_csc: CscMatrix<f64>,
    p_csc_current: bool,
    a_csc: CscMatrix<f64>,
    cones: Vec<SupportedConeT<f64>>,
    solver: Option<DefaultSolver<f64>>,
    /// The active-set solver (`None` with [`QpSolver::Clarabel`]).
    active_set: Option<DualActiveSetQp>,
    state: MpcState,
    // Scratch vectors for the per-sample data.
    q_vec: Vec<f64>,
    b_vec: Vec<f64>,
    /// `[u[k−1]; f]`: the last input, then the free response `f` (length ny·Np) of the
    /// sample; the right-hand sides `b` read their inputs from here ([`RowMap`]).
    row_sources: Vec<f64>,
    /// Added to the free response: the operating-point offsets of a scheduled
    /// prediction with one model throughout whose offsets are not zero ([`Mpc::scheduled`];
    /// a time-varying one's free response comes from its steps, offsets included);
    /// `None` otherwise.
    free_offset: Option<DVector<f64>>,
    linear_term: DVector<f64>,
    /// `1 ⊗ y0` (length ny·Np), added to the free response.
    y0_stacked: Vec<f64>,
    /// `u[k−1] − u0` of the sample (scratch).
    input_deviation: Vec<f64>,
    /// `[x̂; u[k−1] − u0; y0 − r]` of the sample (scratch), length n + nu + ny.
    gradient_input: Vec<f64>,
    /// `Qy (f − R)` of the sample (scratch), length ny·Np.
    weighted_error: Vec<f64>,
    /// The columns of `[Φ, s, 1⊗y0, offset]` (the offset column only with an offset) in
    /// panels of [`PREDICTION_BLOCK`] rows, column after column inside a panel (rows
    /// padded with zeros to whole panels): `f = [Φ, s, 1⊗y0, offset] [x̂; u[k−1] − u0;
    /// 1; 1]` is then one pass over contiguous memory with each block in registers,
    /// summed in the order of nalgebra's `gemv` (first column, then each further one).
    prediction_panels: Vec<f64>,
    /// `[x̂; u[k−1] − u0; 1; 1]` of the sample (scratch), one entry per panel column.
    prediction_input: Vec<f64>,
    /// The estimator's vectors of one sample (`None` only inside `sample`).
    sample_vectors: Option<SampleVectors>,
}

/// The vectors [`Local::sample`] fills each sample (allocated once).
#[derive(Debug, Clone)]
struct SampleVectors {
    x_predicted: DVector<f64>,
    x_filtered: DVector<f64>,
    u_last: DVector<f64>,
    u: DVector<f64>,
    kalman: KalmanScratch,
}

impl SampleVectors {
    fn new(kalman: &SteadyStateKalman) -> Self {
        let (n, nu) = (kalman.n(), kalman.b.ncols());
        SampleVectors {
            x_predicted: DVector::zeros(n),
            x_filtered: DVector::zeros(n),
            u_last: DVector::zeros(nu),
            u: DVector::zeros(nu),
            kalman: KalmanScratch::new(kalman),
        }
    }
}

/// Rows of the prediction handled together in [`Local::fill_qp_data`]: a block of eight
/// rows of `f` and the partial sums of `c₀` stay in registers (two 4-lane AVX2 or four
/// 2-lane SSE2 registers each).
const PREDICTION_BLOCK: usize = 8;

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc")
            .field("models", &self.local.len())
            .field("settings", self.settings())
            .field("state", self.state())
            .finish_non_exhaustive()
    }
}

pub(crate) fn check_vec(
    what: &'static str,
    v: &[f64],
    names: &[String],
    expected: usize,
) -> Result<DVector<f64>, MpcError> {
    check_slice(what, v, names, expected)?;
    Ok(DVector::from_column_slice(v))
}

/// The checks of [`check_vec`] (length, finiteness) without the copy.
fn check_slice(
    what: &'static str,
    v: &[f64],
    names: &[String],
    expected: usize,
) -> Result<(), MpcError> {
    if v.len() != expected {
        return Err(MpcError::Dimension {
            what,
            expected,
            found: v.len(),
        });
    }
    if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(MpcError::NonFinite {
            what,
            index,
            name: names.get(index).cloned().unwrap_or_default(),
            value,
        });
    }
    Ok(())
}

/// `out` ← the reference rows (`ny` values each, at least one row) stacked over the
/// horizon (`out.len()` = ny·Np), the last given row held, rows beyond the horizon ignored.
fn stack_reference(reference: &[f64], ny: usize, out: &mut [f64]) {
    let given = (reference.len() / ny).min(out.len() / ny) * ny;
    out[..given].copy_from_slice(&reference[..given]);
    // Hold the last given row: copy the held part onto itself, doubling it each time
    // (a few copies instead of one per prediction step).
    let held = given - ny;
    let mut filled = given;
    while filled < out.len() {
        let take = (filled - held).min(out.len() - filled);
        out.copy_within(held..held + take, filled);
        filled += take;
    }
}

impl Mpc {
    /// A controller on one model: validate `settings` against `model`, design the
    /// estimator, condense the QP and build the solvers once.
    pub fn new(model: StateSpaceModel, settings: MpcSettings) -> Result<Mpc, MpcError> {
        Ok(Mpc::of(vec![Local::new(model, settings)?], None))
    }

    /// A gain-scheduled, linear time-varying controller on a model set: one local
    /// controller per model with the same `settings` (scale factors, weights, bounds,
    /// estimator), the prediction along the schedule of `controller/schedule.rs`. The models must
    /// share a state basis (see [`twolink_lti::model_set`]); the set is validated again
    /// here.
    pub fn scheduled(set: ModelSet, settings: MpcSettings) -> Result<Mpc, MpcError> {
        set.validate()?;
        let mut local = set
            .models
            .iter()
            .map(|l| Local::new(l.model.clone(), settings.clone()))
            .collect::<Result<Vec<_>, _>>()?;
        for (m, l) in local.iter_mut().enumerate() {
            l.state_mut().model = m;
            l.reserve_sliding_room();
        }
        let scheduling = Scheduling::new(set, &local);
        Ok(Mpc::of(local, Some(Box::new(scheduling))))
    }

    fn of(local: Vec<Local>, scheduling: Option<Box<Scheduling>>) -> Mpc {
        Mpc {
            local,
            scheduling,
            current: 0,
            reference_buffer: DVector::zeros(0),
        }
    }

    /// One controller sample: measurement update of the estimator with the measured
    /// outputs (absolute), QP solve for the reference (absolute, held over the horizon),
    /// time update with the applied input. Errors (nothing changes) on a wrong length or
    /// a non-finite value in `measured_y` or `reference`.
    pub fn step(&mut self, measured_y: &[f64], reference: &[f64]) -> Result<MpcStep, MpcError> {
        let model = self.model();
        check_slice("reference", reference, &model.outputs, model.ny())?;
        self.step_with_preview(measured_y, reference)
    }

    /// One controller sample with reference preview (MATLAB's signal previewing):
    /// `reference` holds the rows `r[k+1], r[k+2], …` of the absolute reference, `ny`
    /// values each, row after row. Row `i` is the target of the prediction `y[k+i]`;
    /// with fewer than `Np` rows the last one is held to the end of the horizon (as
    /// `mpcmove` does), rows beyond `Np` are ignored. One row is exactly [`Mpc::step`].
    /// A scheduled controller first moves the estimate to the model nearest to the
    /// measured pose and condenses the prediction along the schedule. Errors (nothing
    /// changes) on a length that is not a positive multiple of `ny` or a non-finite
    /// value.
    pub fn step_with_preview(
        &mut self,
        measured_y: &[f64],
        reference: &[f64],
    ) -> Result<MpcStep, MpcError> {
        let local = &self.local[self.current];
        let ny = local.model.ny();
        let y = check_vec("measured_y", measured_y, &local.model.outputs, ny)?;
        local.check_reference(reference)?;
        // The stacked reference lives in `self` (taken out while the sample borrows it):
        // no allocation per sample.
        let rows = ny * local.settings.prediction_horizon;
        let mut r = std::mem::take(&mut self.reference_buffer);
        if r.len() != rows {
            r = DVector::zeros(rows);
        }
        stack_reference(reference, ny, r.as_mut_slice());
        let step = match self.scheduling.as_deref_mut() {
            None => Ok(self.local[self.current].sample(&y, &r, None, None)),
            Some(scheduling) => scheduling
                .prepare(&mut self.local, &mut self.current, &y, &r)
                .map(|first| {
                    self.local[self.current].sample(&y, &r, Some(&first), Some(scheduling.steps()))
                }),
        };
        self.reference_buffer = r;
        step
    }

    /// The move for a given filtered augmented estimate `x[k|k]` (length `nx + ny`),
    /// last applied absolute input and reference rows (as in [`Mpc::step_with_preview`];
    /// one row = held), without touching the estimator or the stored state: the QP alone
    /// (used to check it against an independent solution).
    pub fn compute_move(
        &mut self,
        x_filtered: &[f64],
        u_last: &[f64],
        reference: &[f64],
    ) -> Result<MpcStep, MpcError> {
        let (local, j) = (&mut self.local, self.current);
        let steps = match self.scheduling.as_deref_mut() {
            Some(s) if local[j].has_time_varying_prediction() => s.steps_holding(local, j),
            _ => None,
        };
        local[j].compute_move(x_filtered, u_last, reference, steps)
    }

    /// Let `samples` samples pass with no measurement (see
    /// [`Mpc::step_with_preview`] for a measured sample): the estimate of the model that
    /// holds it is propagated open loop under the last input, `x[k+1|k] = Aₐ x[k|k−1] +
    /// Bₐ (u[k−1] − u0)`. Used by the FMU for the samples inside one long communication
    /// step, which no new input can reach. Cost O(log samples) matrix products; an error
    /// (nothing changes) if the propagated estimate is not finite.
    pub fn advance_without_measurement(&mut self, samples: u64) -> Result<(), MpcError> {
        self.local[self.current].advance_without_measurement(samples)
    }

    /// Start from rest: the last move becomes `u_last` (absolute) and the estimate the
    /// model's steady state under it that best explains the measured outputs (for a model
    /// set, of the local model nearest to `measured_y`) — the least-squares solution of
    /// `(I − Aₐ) x = Bₐ (u_last − u0)`, `Cₐ x = y − y0`. With input disturbances (and no
    /// plant zero at z = 1) the solution is exact: the disturbance estimate is the torque
    /// the model lacks to hold the arm where it is, so a controller started far from its
    /// operating point (the arm hanging below a model identified at the top) does not
    /// kick. MATLAB's default is the nominal state ([`Mpc::reset`]), which starts as if
    /// the plant were at `y0` under `u0`. Errors (nothing changes) on wrong lengths,
    /// non-finite values or a non-finite solution.
    pub fn start_at_rest(&mut self, measured_y: &[f64], u_last: &[f64]) -> Result<(), MpcError> {
        let ny = self.model().ny();
        let j = match &self.scheduling {
            Some(s) if measured_y.len() == ny && measured_y.iter().all(|v| v.is_finite()) => {
                s.nearest(measured_y)
            }
            // The local controller's checks name the problem.
            _ => self.current,
        };
        self.local[j].start_at_rest(measured_y, u_last)?;
        self.current = j;
        Ok(())
    }

    /// Start an integrating model from the measured output: the estimate moves along the
    /// model's integrating modes (the right singular vectors of `A − I` whose singular
    /// value is within [`StateSpaceModel::integrator_tolerance`]), by the least-squares
    /// amount that makes the predicted output equal `measured_y`. An integrating plant
    /// rests at any level, so its model's operating point y0 says nothing about where
    /// it is: without this, the first samples would treat the whole difference as a
    /// disturbance and move the plant towards y0. Nothing else changes (the rest of the
    /// estimate, the last move). No-op for a model without integrating modes.
    pub fn start_from_measurement(&mut self, measured_y: &[f64]) -> Result<(), MpcError> {
        self.local[self.current].start_from_measurement(measured_y)
    }

    /// Back to the initial state: estimate zero (nominal operating point of the first
    /// model, no disturbance), last input `u0` (MATLAB's default `mpcstate`). The QPs are
    /// kept (they depend on the prediction, not on the state).
    pub fn reset(&mut self) {
        for l in &mut self.local {
            l.reset();
        }
        self.current = 0;
        if let Some(s) = self.scheduling.as_deref_mut() {
            s.forget_last_schedule();
        }
    }

    /// The dynamic state (serialisable).
    pub fn state(&self) -> &MpcState {
        self.local[self.current].state()
    }

    /// Restore a state obtained from [`Mpc::state`] (model index, lengths and finiteness
    /// checked).
    pub fn set_state(&mut self, state: MpcState) -> Result<(), MpcError> {
        let j = state.model;
        if j >= self.local.len() {
            return Err(MpcError::InvalidState {
                reason: format!("local model {j} of a set of {}", self.local.len()),
            });
        }
        self.local[j].set_state(state)?;
        self.current = j;
        Ok(())
    }

    /// The model of the local controller holding the estimate (the only one for
    /// [`Mpc::new`]; the local models of a set share names, dimensions and sample time).
    pub fn model(&self) -> &StateSpaceModel {
        &self.local[self.current].model
    }

    /// The model set of a scheduled controller (`None` for one model).
    pub fn model_set(&self) -> Option<&ModelSet> {
        self.scheduling.as_deref().map(Scheduling::model_set)
    }

    pub fn settings(&self) -> &MpcSettings {
        &self.local[0].settings
    }

    /// The estimator of the model holding the estimate (augmented model, noise
    /// covariances, DARE solution, gain).
    pub fn estimator(&self) -> &SteadyStateKalman {
        &self.local[self.current].kalman
    }

    /// Sample time in seconds (the model's).
    pub fn ts(&self) -> f64 {
        self.model().ts
    }

    /// The diagonal regularisation `δ` added to the Hessian of the current QP (0 when
    /// none was needed).
    pub fn hessian_regularization(&self) -> f64 {
        self.local[self.current].qp.regularization
    }

    /// Number of QP variables and constraint rows.
    pub fn qp_size(&self) -> (usize, usize) {
        let qp = &self.local[self.current].qp;
        (qp.a.ncols(), qp.rows.len())
    }

    /// The weights of each prediction step of the last sample, `(model, weight)` pairs
    /// (empty for one model and before the first sample).
    pub fn last_schedule(&self) -> &[Vec<(usize, f64)>] {
        self.scheduling
            .as_deref()
            .map_or(&[], Scheduling::last_schedule)
    }

    /// Samples so far whose schedule differed from the previous sample's (QP
    /// recondensed; 0 for one model).
    pub fn recondensed_samples(&self) -> u64 {
        self.scheduling
            .as_deref()
            .map_or(0, Scheduling::recondensed_samples)
    }

    /// Of the condensings so far, those that continued from the previous one because
    /// the horizon had moved on by one sample (only the first move, the last move and
    /// the new last step computed anew; 0 for one model).
    pub fn shifted_condensings(&self) -> u64 {
        self.scheduling
            .as_deref()
            .map_or(0, Scheduling::shifted_condensings)
    }

    /// Whether a changed schedule's condensing may continue from the previous one when
    /// the horizon has moved on by one sample (on by default; off: every changed
    /// schedule is condensed from scratch, e.g. to check one against the other). The
    /// moves agree to the QP's rounding. No effect for one model.
    pub fn set_continued_condensing(&mut self, on: bool) {
        if let Some(scheduling) = self.scheduling.as_deref_mut() {
            scheduling.set_continue_condensing(on);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_send<T: Send>() {}

    #[test]
    fn mpc_is_send() {
        assert_send::<Mpc>();
        assert_send::<MpcStep>();
    }
}
