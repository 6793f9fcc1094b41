//! The condensed MPC quadratic program and the controller object.

use crate::active_set::{ActiveSetStatus, DualActiveSetQp};
use crate::estimator::{KalmanScratch, SteadyStateKalman};
use crate::{MpcError, MpcSettings, QpSolver};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::time::Instant;
use twolink_lti::StateSpaceModel;

mod ltv;
pub(crate) use ltv::LtvSteps;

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
pub(crate) struct Condensed {
    /// `Φ`: free response to the state, (ny·Np) × (nx+ny), block i = Cₐ Aₐ^(i+1).
    phi: DMatrix<f64>,
    /// Step-response stack, (ny·Np) × nu, block i = s_(i+1) = Σ_{m=1..i+1} Cₐ Aₐ^(m−1) Bₐ.
    s_free: DMatrix<f64>,
    /// Dynamic matrix, (ny·Np) × (nu·Nu), block (i, l) = s_(i+1−l).
    s: DMatrix<f64>,
    /// `Qy` diagonal, length ny·Np (squared output weights over squared scale factors).
    qy: DVector<f64>,
    /// `Qu` diagonal, length nu (squared input weights over squared scale factors).
    qu: Vec<f64>,
    /// Hessian `H` of `zᵀHz + 2gᵀz` over the moves (regularised).
    h: DMatrix<f64>,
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
    /// `b` of each row as an affine function of the last input and the free response.
    row_maps: Vec<RowMap>,
    /// Constraint matrix (dense, converted to CSC for Clarabel).
    a: DMatrix<f64>,
}

/// A linear MPC (MATLAB MPC Toolbox semantics) on a [`StateSpaceModel`].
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
/// # Regularisation
/// With zero input weights and a small rate weight, `H` can be near-singular. Like
/// MATLAB (which adds a small multiple of the identity when the Hessian is not
/// numerically positive definite) we add `δ I`, `δ = 10 √ε_mach · max(1, λ_max(H))`,
/// only when `λ_min(H) < δ`; with MATLAB's default rate weight 0.1 nothing is added.
/// See [`Mpc::hessian_regularization`].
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
    model: StateSpaceModel,
    settings: MpcSettings,
    kalman: SteadyStateKalman,
    qp: Condensed,
    u_target: DVector<f64>,
    clarabel_settings: DefaultSettings<f64>,
    p_csc: CscMatrix<f64>,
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
    /// Added to the free response: the operating-point offsets of a linear time-varying
    /// prediction ([`crate::ScheduledMpc`]); `None` for one model.
    free_offset: Option<DVector<f64>>,
    linear_term: DVector<f64>,
    /// `1 ⊗ y0` (length ny·Np), added to the free response.
    y0_stacked: Vec<f64>,
    /// `u[k−1] − u0` of the sample (scratch).
    input_deviation: Vec<f64>,
    /// The linear term as a small map (see [`Mpc::refresh_prediction_maps`]):
    /// `g = G [x̂; u[k−1] − u0; y0 − r] + g₀` when the reference `r` is held over the
    /// horizon, nz × (n + nu + ny), column-major.
    gradient_map: DMatrix<f64>,
    /// `g₀ = SᵀQy offset` (zeros without an offset), length nz.
    gradient_constant: Vec<f64>,
    /// `[x̂; u[k−1] − u0; y0 − r]` of the sample (scratch), length n + nu + ny.
    gradient_input: Vec<f64>,
    /// The columns of `[Φ, s, 1⊗y0, offset]` (the offset column only with an offset) in
    /// panels of [`PREDICTION_BLOCK`] rows, column after column inside a panel (rows
    /// padded with zeros to whole panels): `f = [Φ, s, 1⊗y0, offset] [x̂; u[k−1] − u0;
    /// 1; 1]` is then one pass over contiguous memory with each block in registers,
    /// summed in the order of nalgebra's `gemv` (first column, then each further one).
    prediction_panels: Vec<f64>,
    /// `[x̂; u[k−1] − u0; 1; 1]` of the sample (scratch), one entry per panel column.
    prediction_input: Vec<f64>,
    /// The reference stacked over the horizon (reused each sample; empty only inside
    /// `step_with_preview`).
    reference_buffer: DVector<f64>,
    /// The estimator's vectors of one sample (`None` only inside `step_stacked`).
    sample_vectors: Option<SampleVectors>,
}

/// The vectors [`Mpc::step_stacked`] fills each sample (allocated once).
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

/// Rows of the prediction handled together in [`Mpc::fill_qp_data`]: a block of eight
/// rows of `f` and the partial sums of `c₀` stay in registers (four 2-lane SSE2
/// registers each).
const PREDICTION_BLOCK: usize = 8;

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc")
            .field("settings", &self.settings)
            .field("state", &self.state)
            .finish_non_exhaustive()
    }
}

fn upper_csc(m: &DMatrix<f64>) -> CscMatrix<f64> {
    let n = m.ncols();
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..n {
        for i in 0..=j {
            rowval.push(i);
            nzval.push(m[(i, j)]);
        }
        colptr.push(nzval.len());
    }
    CscMatrix::new(m.nrows(), n, colptr, rowval, nzval)
}

fn sparse_csc(m: &DMatrix<f64>) -> CscMatrix<f64> {
    let n = m.ncols();
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..n {
        for i in 0..m.nrows() {
            if m[(i, j)] != 0.0 {
                rowval.push(i);
                nzval.push(m[(i, j)]);
            }
        }
        colptr.push(nzval.len());
    }
    CscMatrix::new(m.nrows(), n, colptr, rowval, nzval)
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

impl Condensed {
    /// The solvers' Hessian `P = 2H/σ`, with the slack's entry 2 when there is one.
    fn solver_hessian(&self) -> DMatrix<f64> {
        let nvar = self.a.ncols();
        let mut p = &self.h * (2.0 / self.objective_scale);
        if nvar > self.h.ncols() {
            p = p.resize(nvar, nvar, 0.0);
            p[(nvar - 1, nvar - 1)] = 2.0; // 2ρ/(σκ²) with κ = slack_scale
        }
        p
    }

    fn build(
        kalman: &SteadyStateKalman,
        settings: &MpcSettings,
        nu: usize,
        ny: usize,
    ) -> Condensed {
        let np = settings.prediction_horizon;
        let nc = settings.control_horizon;
        let n = kalman.n();
        let nz = nu * nc;

        // Φ and the step-response coefficients by one forward recursion.
        let mut phi = DMatrix::zeros(ny * np, n);
        let mut s_free = DMatrix::zeros(ny * np, nu);
        let mut ca_pow = kalman.c.clone(); // Cₐ Aₐ^(i)
        let mut step = DMatrix::zeros(ny, nu);
        for i in 0..np {
            step += &ca_pow * &kalman.b; // s_(i+1) = s_i + Cₐ Aₐ^i Bₐ
            ca_pow = &ca_pow * &kalman.a;
            phi.view_mut((i * ny, 0), (ny, n)).copy_from(&ca_pow);
            s_free.view_mut((i * ny, 0), (ny, nu)).copy_from(&step);
        }
        let mut s = DMatrix::zeros(ny * np, nz);
        for l in 0..nc {
            for i in l..np {
                // y[k+i+1] sees Δu_l through s_(i+1−l).
                for c in 0..nu {
                    for o in 0..ny {
                        s[(i * ny + o, l * nu + c)] = s_free[((i - l) * ny + o, c)];
                    }
                }
            }
        }
        Condensed::from_prediction(phi, s_free, s, settings, nu, ny)
    }

    /// Everything of the QP that follows from the prediction matrices `Φ`, the
    /// step-response stack and the dynamic matrix `S` (the linear time-varying
    /// prediction of [`crate::ScheduledMpc`] builds those differently, the rest alike).
    pub(crate) fn from_prediction(
        phi: DMatrix<f64>,
        s_free: DMatrix<f64>,
        s: DMatrix<f64>,
        settings: &MpcSettings,
        nu: usize,
        ny: usize,
    ) -> Condensed {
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
        let qdu: Vec<f64> = (0..nu)
            .map(|i| (settings.input_rate_weights[i] / settings.input_scale[i]).powi(2))
            .collect();
        let mut mult = vec![1.0; nc];
        mult[nc - 1] = (np - nc + 1) as f64;

        // H = SᵀQyS + Tᵀ(M⊗Qu)T + I⊗QΔu. Tᵀ D T for block lower-triangular ones T:
        // block (l, m) = Σ_{j ≥ max(l,m)} mult_j Qu.
        // SᵀQyS with Qy diagonal: scale the rows of S (no (ny·Np)² matrix).
        let qy_s = DMatrix::from_fn(ny * np, nz, |r, c| qy[r] * s[(r, c)]);
        let mut h = s.tr_mul(&qy_s);
        for l in 0..nc {
            for m in 0..nc {
                let w: f64 = mult[l.max(m)..].iter().sum();
                for i in 0..nu {
                    h[(l * nu + i, m * nu + i)] += w * qu[i];
                }
            }
            for i in 0..nu {
                h[(l * nu + i, l * nu + i)] += qdu[i];
            }
        }
        let h = (&h + h.transpose()) * 0.5;
        // Bounded: if the eigenvalues do not converge, regularise as for a singular H,
        // with λmax bounded by the largest absolute row sum.
        let (lmin, lmax) = match twolink_lti::bounded::symmetric_eigenvalues(&h) {
            Ok(eig) => (eig.min(), eig.max()),
            Err(_) => (
                f64::NEG_INFINITY,
                (0..nz)
                    .map(|r| h.row(r).iter().map(|v| v.abs()).sum::<f64>())
                    .fold(0.0, f64::max),
            ),
        };
        let delta = 10.0 * f64::EPSILON.sqrt() * lmax.max(1.0);
        let regularization = if lmin < delta { delta } else { 0.0 };
        let mut h = h;
        for d in 0..nz {
            h[(d, d)] += regularization;
        }
        let objective_scale = h.diagonal().max().max(f64::MIN_POSITIVE);
        let slack_scale = (settings.ecr_weight / objective_scale).sqrt();

        // Constraint rows (only finite bounds get a row; the set is fixed at build).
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
            for t in 0..np {
                for i in 0..ny {
                    let srow: Vec<f64> = (0..nz).map(|c| s[(t * ny + i, c)]).collect();
                    // The slack is in scaled units: y ≤ y_max + ε s_y (MATLAB's ECR 1).
                    let slack_coefficient = -settings.output_scale[i] / slack_scale;
                    if settings.y_max[i].is_finite() {
                        rows.push(Row::YMax { t, i });
                        let mut r = srow.clone();
                        r.push(slack_coefficient);
                        a_rows.push(r);
                    }
                    if settings.y_min[i].is_finite() {
                        rows.push(Row::YMin { t, i });
                        let mut r: Vec<f64> = srow.iter().map(|v| -v).collect();
                        r.push(slack_coefficient);
                        a_rows.push(r);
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
        Condensed {
            phi,
            s_free,
            s,
            qy,
            qu,
            h,
            mult,
            regularization,
            objective_scale,
            slack_scale,
            rows,
            row_maps,
            a,
        }
    }
}

/// `m[start .. start + W]` as an array (fixed-length loops over it vectorise).
#[inline(always)]
fn block_of<const W: usize>(m: &[f64], start: usize) -> &[f64; W] {
    m[start..start + W]
        .try_into()
        .expect("block inside the slice")
}

impl Mpc {
    /// Validate `settings` against `model`, design the estimator, condense the QP and
    /// build the Clarabel solver once.
    pub fn new(model: StateSpaceModel, settings: MpcSettings) -> Result<Mpc, MpcError> {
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
        let qp = Condensed::build(&kalman, &settings, nu, ny);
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
        let (np, nc) = (settings.prediction_horizon, settings.control_horizon);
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
        };
        let sample_vectors = SampleVectors::new(&kalman);
        let kalman_n = kalman.n();
        let mut mpc = Mpc {
            model,
            settings,
            kalman,
            qp,
            u_target,
            clarabel_settings,
            p_csc,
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
            gradient_map: DMatrix::zeros(0, 0),
            gradient_constant: Vec::new(),
            gradient_input: vec![0.0; kalman_n + nu + ny],
            prediction_panels: Vec::new(),
            prediction_input: Vec::with_capacity(kalman_n + nu + 2),
            reference_buffer: DVector::zeros(ny * np),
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
            mpc.fill_qp_data(&x0, &u0, &r0);
            mpc.solver = Some(mpc.fresh_solver()?);
        }
        Ok(mpc)
    }

    fn fresh_solver(&self) -> Result<DefaultSolver<f64>, MpcError> {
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

    /// The constant products behind the linear term `g = SᵀQy(f − R)`: with
    /// `f = Φ x̂ + s (u[k−1] − u0) + 1⊗y0 + offset` and a reference held over the horizon,
    /// `R = 1⊗r`, it is `G [x̂; u[k−1] − u0; y0 − r] + g₀` with `G = SᵀQy [Φ, s, 1⊗I]`
    /// (nz × (n + nu + ny), about 10 × 10) and `g₀ = SᵀQy offset`: per sample
    /// an nz × (n + nu + ny) product instead of one over all ny·Np prediction rows.
    /// Recomputed whenever the prediction or the offset changes (construction,
    /// [`Mpc::set_prediction`], the time-varying condensing). Each entry is one dot
    /// product over the prediction rows, as `SᵀQy(f − R)` was formed before, so `g`
    /// agrees with the direct product to rounding (a few ulps of the largest term).
    pub(crate) fn refresh_prediction_maps(&mut self) {
        let qp = &self.qp;
        let (rows, nz) = qp.s.shape();
        let n = qp.phi.ncols();
        let nu = qp.s_free.ncols();
        let ny = self.model.ny();
        // No allocation after the first call (the scheduled MPC calls this per sample).
        if self.gradient_map.shape() != (nz, n + nu + ny) {
            self.gradient_map = DMatrix::zeros(nz, n + nu + ny);
            self.gradient_constant = vec![0.0; nz];
        }
        let qy = qp.qy.as_slice();
        let offset = self.free_offset.as_ref().map(|o| o.as_slice());
        for (c, s_col) in qp.s.as_slice().chunks_exact(rows).enumerate() {
            // Column j of [Φ, s, 1⊗I] at row k.
            let block = |j: usize, k: usize| {
                if j < n {
                    qp.phi[(k, j)]
                } else if j < n + nu {
                    qp.s_free[(k, j - n)]
                } else {
                    f64::from(u8::from(k % ny == j - n - nu))
                }
            };
            for j in 0..n + nu + ny {
                self.gradient_map[(c, j)] = s_col
                    .iter()
                    .zip(qy)
                    .enumerate()
                    .map(|(k, (s, q))| s * (q * block(j, k)))
                    .sum();
            }
            self.gradient_constant[c] = offset.map_or(0.0, |o| {
                s_col
                    .iter()
                    .zip(qy)
                    .zip(o)
                    .map(|((s, q), o)| s * (q * o))
                    .sum()
            });
        }
        // The panels of [Φ, s, 1⊗y0, offset] (sized once; the offset column comes and
        // goes with the offset).
        let columns = n + nu + 1 + usize::from(offset.is_some());
        let padded = rows.div_ceil(PREDICTION_BLOCK) * PREDICTION_BLOCK;
        self.prediction_panels.resize(padded * columns, 0.0);
        self.prediction_input.resize(columns, 1.0);
        for (p, panel) in self
            .prediction_panels
            .chunks_exact_mut(columns * PREDICTION_BLOCK)
            .enumerate()
        {
            for (j, column) in panel.chunks_exact_mut(PREDICTION_BLOCK).enumerate() {
                for (l, v) in column.iter_mut().enumerate() {
                    let k = p * PREDICTION_BLOCK + l;
                    *v = if k >= rows {
                        0.0
                    } else if j < n {
                        qp.phi[(k, j)]
                    } else if j < n + nu {
                        qp.s_free[(k, j - n)]
                    } else if j == n + nu {
                        self.y0_stacked[k]
                    } else {
                        offset.map_or(0.0, |o| o[k])
                    };
                }
            }
        }
    }

    /// Per-sample QP data: fills `q_vec`, `b_vec`, the free response `f` (in
    /// `row_sources`) and the linear term `g` (`linear_term`); returns the constant `c₀`
    /// of the cost. Work O(Np·ny·(nx + ny + nu)) plus one multiply-add per constraint row;
    /// no allocation. One pass over the prediction rows, [`PREDICTION_BLOCK`] at a time,
    /// with each block in registers: the free response `f = Φ x̂ + s (u[k−1] − u0) + 1⊗y0
    /// (+ offset)` and `c₀ = (f − R)ᵀQy(f − R)` from it (exact squares, no cancellation);
    /// `g` from the small constant products of [`Mpc::refresh_prediction_maps`] when the
    /// reference is held over the horizon (set-point tracking), with a pass over the
    /// rows of `S` for the reference preview only.
    fn fill_qp_data(&mut self, x: &DVector<f64>, u_last: &DVector<f64>, r: &DVector<f64>) -> f64 {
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
        let rows = qp.phi.nrows();
        let n = x.len();
        let v = &mut self.prediction_input;
        v[..n].copy_from_slice(x.as_slice());
        v[n..n + nu].copy_from_slice(&self.input_deviation);
        // (the entries for 1⊗y0 and the offset stay 1)
        let (qy, r) = (qp.qy.as_slice(), r.as_slice());
        let (sources_u, f) = self.row_sources.split_at_mut(nu);
        sources_u.copy_from_slice(u_last.as_slice());
        // c₀ in PREDICTION_BLOCK partial sums (independent additions).
        let mut c0_partial = [0.0; PREDICTION_BLOCK];
        let mut c0 = 0.0;
        let panel_len = v.len() * PREDICTION_BLOCK;
        for (p, panel) in self.prediction_panels.chunks_exact(panel_len).enumerate() {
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
        // g: the small map on [x̂; u[k−1] − u0; y0 − r] when the reference is held
        // (y0 − r first: no cancellation between two large terms of g), else on
        // [x̂; u[k−1] − u0; y0] minus SᵀQy R over the rows.
        let held = r[ny..]
            .iter()
            .zip(&r[..rows - ny])
            .fold(true, |same, (a, b)| same & (a == b));
        let input = &mut self.gradient_input;
        input[..n].copy_from_slice(x.as_slice());
        input[n..n + nu].copy_from_slice(&self.input_deviation);
        for ((v, &ri), &y0) in input[n + nu..].iter_mut().zip(&r[..ny]).zip(&self.model.y0) {
            *v = if held { y0 - ri } else { y0 };
        }
        let g = self.linear_term.as_mut_slice();
        g.copy_from_slice(&self.gradient_constant);
        for (column, &v) in self
            .gradient_map
            .as_slice()
            .chunks_exact(g.len())
            .zip(input.iter())
        {
            for (gi, mi) in g.iter_mut().zip(column) {
                *gi += mi * v;
            }
        }
        if !held {
            for (gi, column) in g.iter_mut().zip(qp.s.as_slice().chunks_exact(rows)) {
                let weighted_reference: f64 = column
                    .iter()
                    .zip(qy)
                    .zip(r)
                    .map(|((s, q), rk)| s * (q * rk))
                    .sum();
                *gi -= weighted_reference;
            }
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

    /// One controller sample: measurement update of the estimator with the measured
    /// outputs (absolute), QP solve for the reference (absolute, held over the horizon),
    /// time update with the applied input. Errors (nothing changes) on a wrong length or
    /// a non-finite value in `measured_y` or `reference`.
    pub fn step(&mut self, measured_y: &[f64], reference: &[f64]) -> Result<MpcStep, MpcError> {
        let ny = self.model.ny();
        check_slice("reference", reference, &self.model.outputs, ny)?;
        self.step_with_preview(measured_y, reference)
    }

    /// One controller sample with reference preview (MATLAB's signal previewing):
    /// `reference` holds the rows `r[k+1], r[k+2], …` of the absolute reference, `ny`
    /// values each, row after row. Row `i` is the target of the prediction `y[k+i]`;
    /// with fewer than `Np` rows the last one is held to the end of the horizon (as
    /// `mpcmove` does), rows beyond `Np` are ignored. One row is exactly [`Mpc::step`].
    /// Errors (nothing changes) on a length that is not a positive multiple of `ny` or a
    /// non-finite value.
    pub fn step_with_preview(
        &mut self,
        measured_y: &[f64],
        reference: &[f64],
    ) -> Result<MpcStep, MpcError> {
        let ny = self.model.ny();
        let y = check_vec("measured_y", measured_y, &self.model.outputs, ny)?;
        self.check_reference(reference)?;
        // The stacked reference lives in `self` (taken out while `step_stacked` borrows
        // it): no allocation per sample.
        let mut r = std::mem::take(&mut self.reference_buffer);
        if r.len() != ny * self.settings.prediction_horizon {
            r = DVector::zeros(ny * self.settings.prediction_horizon);
        }
        stack_reference(reference, ny, r.as_mut_slice());
        let step = self.step_stacked(&y, &r);
        self.reference_buffer = r;
        Ok(step)
    }

    /// [`Mpc::step_with_preview`] on checked data: the measured outputs and the reference
    /// stacked over the horizon.
    pub(crate) fn step_stacked(&mut self, y: &DVector<f64>, r: &DVector<f64>) -> MpcStep {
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
        let result = self.solve_move(&v.x_filtered, &v.u_last, r);
        v.u.copy_from_slice(&result.u);
        self.kalman.predict_into(
            &v.x_filtered,
            &v.u,
            &self.model.u0,
            &mut v.kalman,
            &mut v.x_predicted,
        );
        self.state
            .x_predicted
            .copy_from_slice(v.x_predicted.as_slice());
        self.state.u_last.copy_from_slice(&result.u);
        self.state.steps += 1;
        self.sample_vectors = Some(v);
        result
    }

    /// Replace the prediction the QP is built on (a linear time-varying one, see
    /// [`crate::ScheduledMpc`]) and the offset added to the free response: the active-set
    /// solver is refactorised (cold start) and Clarabel rebuilt on its next use.
    pub(crate) fn set_prediction(
        &mut self,
        qp: Condensed,
        free_offset: Option<DVector<f64>>,
    ) -> Result<(), MpcError> {
        let p = qp.solver_hessian();
        if self.active_set.is_some() {
            self.active_set = Some(
                DualActiveSetQp::new(&p, &qp.a, self.settings.qp_max_iter).ok_or_else(|| {
                    MpcError::Solver {
                        reason: "the time-varying QP Hessian is not numerically positive \
                                 definite"
                            .into(),
                    }
                })?,
            );
        }
        self.p_csc = upper_csc(&p);
        self.a_csc = sparse_csc(&qp.a);
        self.solver = None;
        self.qp = qp;
        self.free_offset = free_offset;
        self.refresh_prediction_maps();
        Ok(())
    }

    /// The dynamic state, for the scheduled MPC's hand-over between local models.
    pub(crate) fn state_mut(&mut self) -> &mut MpcState {
        &mut self.state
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
        let x = check_vec("x_filtered", x_filtered, &[], self.kalman.n())?;
        let u = check_vec("u_last", u_last, &self.model.inputs, self.model.nu())?;
        let r = self.checked_reference_stack(reference)?;
        Ok(self.solve_move(&x, &u, &r))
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
    fn check_reference(&self, reference: &[f64]) -> Result<(), MpcError> {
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
    fn reference_stack(&self, reference: &[f64]) -> DVector<f64> {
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
    ) -> MpcStep {
        let nu = self.model.nu();
        let nz = nu * self.settings.control_horizon;
        let c0 = self.fill_qp_data(x, u_last, r);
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
        // zᵀHz + 2gᵀz without temporaries: column c of H (symmetric) is its row c.
        let quadratic_and_linear: f64 = self
            .qp
            .h
            .as_slice()
            .chunks_exact(nz)
            .zip(z)
            .zip(self.linear_term.iter())
            .map(|((h_col, zc), gc)| {
                let hz: f64 = h_col.iter().zip(z).map(|(h, zr)| h * zr).sum();
                zc * (hz + 2.0 * gc)
            })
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
    fn solution_of(&self, solver: QpSolver) -> &[f64] {
        match solver {
            QpSolver::ActiveSet => self.active_set.as_ref().map(|qp| qp.solution()),
            QpSolver::Clarabel => self.solver.as_ref().map(|s| s.solution.x.as_slice()),
        }
        .unwrap_or(&[])
    }

    /// Clarabel on the current `q_vec`/`b_vec` (reused, or rebuilt when `reuse_solver` is
    /// false, when there is none yet, or when an update is refused). `Err`: the rebuild
    /// failed.
    fn solve_clarabel(&mut self) -> Result<QpOutcome, String> {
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
    fn move_within_bounds(&self, u_last: &DVector<f64>, du_wanted: &[f64]) -> (Vec<f64>, Vec<f64>) {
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

    /// Let `samples` sample instants pass with no new measurement and the last move held
    /// (the plant keeps getting `u[k−1]`): the estimate is propagated open loop,
    /// `x[k+1|k] = Aₐ x[k|k−1] + Bₐ (u[k−1] − u0)`, with no measurement update. Used by
    /// the FMU for the samples inside one long communication step, which no new input can
    /// reach. Cost O(log samples) matrix products (repeated squaring of the affine map);
    /// an error (nothing changes) if the propagated estimate is not finite.
    pub fn advance_without_measurement(&mut self, samples: u64) -> Result<(), MpcError> {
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

    /// Start from rest: the last move becomes `u_last` (absolute) and the estimate the
    /// model's steady state under it that best explains the measured outputs `measured_y`
    /// — the least-squares solution of `(I − Aₐ) x = Bₐ (u_last − u0)`,
    /// `Cₐ x = y − y0`. With input disturbances (and no plant zero at z = 1) the solution
    /// is exact: the disturbance estimate is the torque the model lacks to hold the arm
    /// where it is, so a controller started far from its operating point (the arm hanging
    /// below a model identified at the top) does not kick. MATLAB's default is the
    /// nominal state ([`Mpc::reset`]), which starts as if the plant were at `y0` under
    /// `u0`. Errors (nothing changes) on wrong lengths, non-finite values or a
    /// non-finite solution.
    pub fn start_at_rest(&mut self, measured_y: &[f64], u_last: &[f64]) -> Result<(), MpcError> {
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
        };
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
    pub fn reset(&mut self) {
        self.state = MpcState {
            x_predicted: vec![0.0; self.kalman.n()],
            u_last: self.model.u0.iter().copied().collect(),
            steps: 0,
        };
    }

    /// The dynamic state (serialisable).
    pub fn state(&self) -> &MpcState {
        &self.state
    }

    /// Restore a state obtained from [`Mpc::state`] (lengths and finiteness checked).
    pub fn set_state(&mut self, state: MpcState) -> Result<(), MpcError> {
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

    pub fn model(&self) -> &StateSpaceModel {
        &self.model
    }

    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// The estimator (augmented model, noise covariances, DARE solution, gain).
    pub fn estimator(&self) -> &SteadyStateKalman {
        &self.kalman
    }

    /// Sample time in seconds (the model's).
    pub fn ts(&self) -> f64 {
        self.model.ts
    }

    /// The diagonal regularisation `δ` added to the Hessian (0 when none was needed).
    pub fn hessian_regularization(&self) -> f64 {
        self.qp.regularization
    }

    /// Number of QP variables and constraint rows.
    pub fn qp_size(&self) -> (usize, usize) {
        (self.qp.a.ncols(), self.qp.rows.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_send<T: Send>() {}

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
        let mut mpc = Mpc::new(model, s).unwrap();
        let rows = 26;
        mpc.free_offset = Some(DVector::from_fn(rows, |i, _| 1e-3 * (i as f64).sin()));
        mpc.refresh_prediction_maps();
        let x = DVector::from_vec(vec![0.31, -0.72, 1.3, 0.05, -0.4]);
        let u_last = DVector::from_vec(vec![0.9, -0.2]);
        let ramp = DVector::from_fn(rows, |i, _| 0.1 * i as f64 - 0.6);
        let held = DVector::from_fn(rows, |i, _| [1.7, -0.4][i % 2]);
        for r in [ramp, held] {
            let c0 = mpc.fill_qp_data(&x, &u_last, &r);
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
            let mut g = DVector::zeros(qp.s.ncols());
            g.gemv_tr(1.0, &qp.s, &w, 0.0);
            // Σ|terms| of each entry of g, the scale of its rounding error.
            let terms = qp.phi.abs() * x.abs()
                + qp.s_free.abs() * du.abs()
                + y0.abs()
                + r.abs()
                + offset.abs();
            let scale = qp.s.abs().tr_mul(&terms.component_mul(&qp.qy));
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

    #[test]
    fn mpc_is_send() {
        assert_send::<Mpc>();
        assert_send::<MpcStep>();
    }
}
