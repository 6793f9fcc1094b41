//! Subspace identification of discrete linear state-space models (N4SID family), with
//! the weightings MATLAB's `n4sid` offers (MOESP, CVA, N4SID's unit weighting and SSARX),
//! from uniformly sampled input/output traces.
//!
//! The identified model is, in the convention of [`twolink_lti`],
//!
//! ```text
//! x[k+1] = A x[k] + B (u[k] − u0)
//! y[k]   = C x[k] + D (u[k] − u0) + y0
//! ```
//!
//! with `u0` the input means removed from the estimation data and `y0` the output means
//! plus the output offset estimated with B (the model's output at u = u0 at rest).
//!
//! # Pipeline
//!
//! 1. **Decompose** ([`decompose`]): the R factor of the block-Hankel matrix of the
//!    estimation data, streamed so memory is O((2i(m+l))²) whatever N (see
//!    [`subspace`] for the Gram/Cholesky vs. QR choice), and the SVD of the weighted
//!    projection (small: i·l rows). The singular values are returned for inspection.
//! 2. **Realise** ([`realise`]) an order n: Γᵢ = W₁⁻¹U₁S₁^½, A and C by shift invariance,
//!    then B, D (D = 0 unless [`Options::estimate_d`]) and x0 by linear least squares on
//!    the *simulation* error ([`estimate`]), as SLICOT IB01CD does after MOESP. Optionally
//!    the Kalman gain K and the innovation covariance ([`kalman`]).
//! 3. **Evaluate** with MATLAB's measures on estimation and validation data
//!    ([`ModelMetrics`]): per-output fit `100 (1 − ‖y − ŷ‖/‖y − ȳ‖)` of the pure simulation
//!    with the initial state estimated by least squares on that data, MSE, FPE =
//!    det(EᵀE/N)(1 + d/N)/(1 − d/N), AIC = N ln det(EᵀE/N) + N·l(ln 2π + 1) + 2d and
//!    BIC = N ln det(EᵀE/N) + N·l(ln 2π + 1) + d ln N. `d` is counted by
//!    [`parameter_count`]: n² + n·m + l·n (+ l·m with D, + n·l with K), MATLAB's count
//!    for a free parametrisation; x0 is not counted.
//!
//! [`identify`] runs all of it for a [`Split`] and, by default, also for the other split
//! so a report can show both (the paper validates on data it also estimated on).
//!
//! # Automatic choices
//!
//! * **Horizon** ([`Horizon::Auto`], [`auto_horizon`]): `i = max(10, 2⌈(n_max + 1)/l⌉)`
//!   where n_max is the requested order (or [`AUTO_ORDER_MAX`]): twice the minimum
//!   `i` that lets A be estimated from Γ (n ≤ (i−1)l) so the noise is averaged over
//!   several block rows, and at least 10 (MATLAB's and SLICOT's typical value for
//!   mechanical systems sampled ~20× faster than their modes). Then `i` is reduced, if
//!   necessary, until the Hankel matrix has at least 10·q columns (q = 2i(m+l)) so that
//!   the covariance estimates in L are averaged over many samples.
//! * **Order** ([`OrderSelection::Auto`], [`choose_order`]): the largest gap in the
//!   singular values on a log scale, `n = argmax_k log10(σ_k/σ_{k+1})` over
//!   `1 ≤ k ≤ n_max` — the "knee" a user looks for in MATLAB's order plot — but among
//!   gaps within a factor 2 (0.3 decades) of the largest, the largest order is taken,
//!   because a dominant mode pair often shows a gap at k = 2 as large as the true one
//!   at k = 4 and under-modelling costs far more fit than one spurious state. n_max is
//!   the given bound, else every order the horizon supports, `(i − 1)·l` (22 for two
//!   outputs at i = 12: a 2 × 2 plant with dead times of order 14 is found).
//! * **Warnings** ([`warnings`], [`Identified::warnings`], also in the provenance and the
//!   report): an automatic order at the top of its search, a validation fit below
//!   [`POOR_FIT_PERCENT`], an input with no measurable effect, data that look like an
//!   integrator. For an integrator the record's input means are not the input that
//!   holds the plant (the output ramps about them, which only a second integrating
//!   state explains): the model is identified again about the balancing input estimated
//!   from the output increments.
//!
//! # Example
//!
//! ```
//! use nalgebra::DMatrix;
//! use twolink_sysid::{identify, Dataset, MeanRemoval, Options, OrderSelection};
//! // A first-order system y[k] = x[k], x[k+1] = 0.9 x[k] + u[k], under a square wave.
//! let n = 600;
//! let u = DMatrix::from_fn(n, 1, |k, _| if (k / 7) % 3 == 0 { 1.0 } else { -0.5 });
//! let mut y = DMatrix::zeros(n, 1);
//! let mut x = 0.0;
//! for k in 0..n {
//!     y[(k, 0)] = x;
//!     x = 0.9 * x + u[(k, 0)];
//! }
//! let data = Dataset::new(0.1, vec!["u".into()], vec!["y".into()], u, y).unwrap();
//! // Exact data: no offsets to remove (a sample mean is not an equilibrium of the system).
//! let opts = Options {
//!     order: OrderSelection::Fixed(1),
//!     means: MeanRemoval::None,
//!     ..Options::default()
//! };
//! let id = identify(&data, &opts).unwrap();
//! assert!((id.model.a[(0, 0)] - 0.9).abs() < 1e-8);
//! assert!(id.run.validation_metrics.fit_percent[0] > 99.9);
//! ```

mod csv_read;
pub mod data;
pub mod estimate;
pub mod kalman;
pub mod linalg;
pub mod subspace;

pub use csv_read::{CSV_LINE_MAX_BYTES, VALUE_MAX_ABS};
pub use data::Dataset;
pub use estimate::parameter_count;
use subspace::GramCache;
pub use subspace::{Decomposition, FactorisationUsed};
pub use twolink_lti::{FileMetrics, ModelMetrics, StateSpaceModel, EFFECT_STEPS, NO_EFFECT};

use data::{column_means, Segment};
use nalgebra::{DMatrix, DVector};
use std::ops::Range;

/// Everything that can go wrong in identification. Data errors name the file, the line
/// (1-based, header = line 1) and the column.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SysidError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: line {line}: malformed CSV: {message}")]
    Csv {
        path: String,
        line: u64,
        message: String,
    },
    #[error("{path}: the first column is `{found}`, expected `time` (fmpy result format)")]
    NoTimeColumn { path: String, found: String },
    #[error("{path}: no column named `{column}` (the header has: {available})")]
    MissingColumn {
        path: String,
        column: String,
        available: String,
    },
    #[error("{path}: line {line}, column `{column}`: `{text}` is not a number")]
    NotNumeric {
        path: String,
        line: u64,
        column: String,
        text: String,
    },
    #[error("{path}: line {line}, column `{column}`: value {value} is not finite")]
    NonFinite {
        path: String,
        line: u64,
        column: String,
        value: f64,
    },
    #[error(
        "{path}: line {line}, column `time`: time step {step} s differs from the sample \
         time {ts} s by more than 1 % (sampling must be uniform)"
    )]
    NonUniform {
        path: String,
        line: u64,
        step: f64,
        ts: f64,
    },
    #[error(
        "{path}: line {line}, column `time`: time {t} s does not increase (the row before \
         is at {t_prev} s)"
    )]
    NonIncreasing {
        path: String,
        line: u64,
        t: f64,
        t_prev: f64,
    },
    #[error(
        "{what}: value {value:e} is beyond ±1e100, the range identification accepts (the \
         R factor sums products of values over all samples; larger values overflow f64)"
    )]
    OutOfRange { what: String, value: f64 },
    #[error("invalid data: {0}")]
    InvalidData(String),
    #[error(
        "{what}: {samples} samples are too few for horizon {horizon}: at least {needed} \
         are needed"
    )]
    TooFewSamples {
        what: String,
        samples: usize,
        horizon: usize,
        needed: usize,
    },
    #[error(
        "input `{column}` is constant ({value}) in the estimation data: it is not \
         persistently exciting, so its effect cannot be identified"
    )]
    ConstantInput { column: String, value: f64 },
    #[error("output `{column}` is constant ({value}) in the {what} data: nothing to identify")]
    ConstantOutput {
        column: String,
        value: f64,
        what: String,
    },
    #[error(
        "the inputs are not persistently exciting of order {order} (horizon {horizon}): \
         input `{column}` at lag {lag} is a linear combination of the other input samples \
         (relative pivot {ratio:.1e}); use a richer excitation or a shorter horizon"
    )]
    NotExciting {
        order: usize,
        horizon: usize,
        column: String,
        lag: usize,
        ratio: f64,
    },
    #[error(
        "order {order} is not possible: with horizon {horizon} and {outputs} outputs the \
         order must be in 1..={max}"
    )]
    OrderOutOfRange {
        order: usize,
        horizon: usize,
        outputs: usize,
        max: usize,
    },
    #[error("invalid option: {0}")]
    InvalidOption(String),
    #[error(
        "the identified A is unstable (spectral radius {radius:.6}) and its simulation over \
         {samples} samples diverges; enable stability enforcement"
    )]
    Diverged { radius: f64, samples: usize },
    #[error("numerical failure: {0}")]
    Numerical(String),
    #[error(transparent)]
    Model(#[from] twolink_lti::ModelError),
}

/// The weighting of the subspace step (VODM Table 3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// W₁ = I, W₂ = Π_Uf⊥ (Verhaegen's PO-MOESP); SLICOT IB01 METH = 'M'.
    #[default]
    Moesp,
    /// Canonical variate analysis: W₁ = (Yf Π_Uf⊥ Yfᵀ)^-½, W₂ = Π_Uf⊥ (Larimore).
    Cva,
    /// Unit weighting of the oblique projection (Van Overschee & De Moor's N4SID).
    N4sid,
    /// Jansson's SSARX: a high-order ARX predictor removes the future noise's
    /// correlation with the future outputs first (consistent under feedback), then
    /// canonical-correlation weighting.
    Ssarx,
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Method::Moesp => "MOESP",
            Method::Cva => "CVA",
            Method::N4sid => "N4SID",
            Method::Ssarx => "SSARX",
        })
    }
}

impl std::str::FromStr for Method {
    type Err = SysidError;
    fn from_str(s: &str) -> Result<Self, SysidError> {
        match s.to_ascii_lowercase().as_str() {
            "moesp" => Ok(Method::Moesp),
            "cva" => Ok(Method::Cva),
            "n4sid" => Ok(Method::N4sid),
            "ssarx" => Ok(Method::Ssarx),
            _ => Err(SysidError::InvalidOption(format!(
                "unknown method `{s}` (expected moesp, cva, n4sid or ssarx)"
            ))),
        }
    }
}

/// How the order is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OrderSelection {
    Fixed(usize),
    /// Largest singular-value gap (see the crate docs) up to `max`, or, with `None`, up
    /// to the largest order the horizon supports, `(i − 1)·l` (the horizon, automatic or
    /// given, is itself bounded by the data length).
    Auto {
        max: Option<usize>,
    },
}

/// The order the automatic horizon is sized for when no upper bound is given: the
/// search then still covers every order that horizon supports (for two outputs and
/// horizon 12, up to 22).
pub const AUTO_ORDER_MAX: usize = 10;

/// Below this validation fit (%) on an output, the identification warns.
pub const POOR_FIT_PERCENT: f64 = 90.0;

impl Default for OrderSelection {
    fn default() -> Self {
        OrderSelection::Auto { max: None }
    }
}

/// Horizon i (number of block rows of the past and of the future).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Horizon {
    Fixed(usize),
    /// See [`auto_horizon`].
    #[default]
    Auto,
}

/// Which samples are used for estimation and which for validation. With N samples and
/// h = ⌊N/2⌋:
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Split {
    /// The paper's: estimate on all samples, validate on the second half `h..N`
    /// (the validation data overlap the estimation data).
    #[default]
    Paper,
    /// Estimate on the first half `0..h`, validate on `h..N`.
    Disjoint,
    /// Estimate on the first `round(f·N)` samples, validate on the rest (0 < f < 1).
    Fraction(f64),
}

impl Split {
    /// (estimation, validation) sample ranges for N samples.
    pub fn ranges(&self, n: usize) -> Result<(Range<usize>, Range<usize>), SysidError> {
        let h = n / 2;
        match *self {
            Split::Paper => Ok((0..n, h..n)),
            Split::Disjoint => Ok((0..h, h..n)),
            Split::Fraction(f) => {
                if !(f > 0.0 && f < 1.0) {
                    return Err(SysidError::InvalidOption(format!(
                        "split fraction {f} must be in (0, 1)"
                    )));
                }
                let e = ((f * n as f64).round() as usize).clamp(1, n.saturating_sub(1));
                Ok((0..e, e..n))
            }
        }
    }

    /// The split a report compares against: disjoint for the paper's, else the paper's.
    pub fn counterpart(&self) -> Split {
        match self {
            Split::Paper => Split::Disjoint,
            _ => Split::Paper,
        }
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Split::Paper => f.write_str("paper (estimate on all, validate on 2nd half)"),
            Split::Disjoint => f.write_str("disjoint (estimate on 1st half, validate on 2nd)"),
            Split::Fraction(x) => write!(f, "disjoint fraction {x} (estimate on first {x})"),
        }
    }
}

impl std::str::FromStr for Split {
    type Err = SysidError;
    fn from_str(s: &str) -> Result<Self, SysidError> {
        match s.to_ascii_lowercase().as_str() {
            "paper" => Ok(Split::Paper),
            "disjoint" => Ok(Split::Disjoint),
            other => match other.parse::<f64>() {
                Ok(f) if f > 0.0 && f < 1.0 => Ok(Split::Fraction(f)),
                _ => Err(SysidError::InvalidOption(format!(
                    "split `{s}`: expected paper, disjoint or a fraction in (0, 1)"
                ))),
            },
        }
    }
}

/// How the R factor of the Hankel matrix is computed (see [`subspace`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Factorisation {
    /// Gram + Cholesky when every pivot keeps ≥ 1e-9 of its diagonal, else streamed QR.
    #[default]
    Auto,
    /// Gram + Cholesky always (fails on numerically singular data).
    Cholesky,
    /// Streamed Householder QR always (slow, backward stable).
    Qr,
}

/// Identification options. `Options::default()` is MATLAB-like: MOESP, automatic order
/// and horizon, means removed, D = 0, no stability enforcement, no K, paper's split.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    pub method: Method,
    pub order: OrderSelection,
    pub horizon: Horizon,
    pub split: Split,
    /// Which offsets are removed (stored as u0, y0).
    pub means: MeanRemoval,
    /// Estimate the feed-through D (default: D = 0, as MATLAB's n4sid).
    pub estimate_d: bool,
    /// Reflect unstable eigenvalues of A into the unit disc (λ → 1/λ̄) before B, D, x0
    /// are estimated (see [`subspace`]).
    pub enforce_stability: bool,
    /// Estimate the Kalman gain K and the innovation covariance.
    pub estimate_k: bool,
    pub factorisation: Factorisation,
    /// Also identify with [`Split::counterpart`] for the report.
    pub compare_splits: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            method: Method::Moesp,
            order: OrderSelection::default(),
            horizon: Horizon::Auto,
            split: Split::Paper,
            means: MeanRemoval::Record,
            estimate_d: false,
            enforce_stability: false,
            estimate_k: false,
            factorisation: Factorisation::Auto,
            compare_splits: true,
        }
    }
}

/// Which offsets u0, y0 are removed before identification.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MeanRemoval {
    /// The means of the whole record, before splitting (MATLAB's `detrend(data)` then
    /// split; the paper's protocol and the one of the reference results in
    /// `data/README.md`). With a disjoint split the validation data then inform
    /// the offsets, but not the dynamics.
    #[default]
    Record,
    /// The means of the estimation samples only (strictly out-of-sample validation).
    Estimation,
    /// No offsets (u0 = y0 = 0).
    None,
}

impl std::str::FromStr for MeanRemoval {
    type Err = SysidError;
    fn from_str(s: &str) -> Result<Self, SysidError> {
        match s.to_ascii_lowercase().as_str() {
            "record" => Ok(MeanRemoval::Record),
            "estimation" => Ok(MeanRemoval::Estimation),
            "none" => Ok(MeanRemoval::None),
            _ => Err(SysidError::InvalidOption(format!(
                "means `{s}`: expected record, estimation or none"
            ))),
        }
    }
}

/// The order that was used and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OrderChoice {
    pub order: usize,
    pub automatic: bool,
    /// One-sentence justification, e.g. the gap that selected it.
    pub reason: String,
    /// The largest order the automatic search considered.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub searched: Option<usize>,
}

/// One estimation/validation run.
#[derive(Debug, Clone)]
pub struct SplitRun {
    pub split: Split,
    pub estimation: Range<usize>,
    pub validation: Range<usize>,
    pub horizon: usize,
    pub method: Method,
    pub factorisation: FactorisationUsed,
    /// Smallest Cholesky pivot ratio of the Gram route, when it was tried.
    pub gram_pivot_ratio: Option<f64>,
    /// The Hankel rows were centred (see [`run_split`]).
    pub rows_centred: bool,
    pub singular_values: Vec<f64>,
    pub order: OrderChoice,
    /// True when A was replaced by the stability-enforcing estimate.
    pub stabilised: bool,
    pub model: StateSpaceModel,
    pub estimation_metrics: ModelMetrics,
    pub validation_metrics: ModelMetrics,
    /// Initial state estimated on the validation data (for the fit).
    pub validation_x0: DVector<f64>,
    /// Simulated outputs on the validation data, absolute units (N_val × ny).
    pub validation_simulated: DMatrix<f64>,
    /// Wall-clock seconds of this run (decompose + realise + metrics, both row centrings).
    pub seconds: f64,
}

/// Result of [`identify`]: the model of the requested split (with its metrics and
/// provenance filled in) and the runs.
#[derive(Debug, Clone)]
pub struct Identified {
    pub model: StateSpaceModel,
    /// The run of [`Options::split`].
    pub run: SplitRun,
    /// The run of [`Split::counterpart`] when [`Options::compare_splits`].
    pub other: Option<SplitRun>,
    /// Why the counterpart run failed, if it did (it does not fail the identification:
    /// e.g. the first half of a record may hold a constant input).
    pub other_error: Option<String>,
    /// What the user should know about the model (see [`warnings`]); also in the model
    /// file's provenance and the report.
    pub warnings: Vec<String>,
    pub options: Options,
    pub source: String,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    pub ts: f64,
    pub samples: usize,
}

/// The automatic horizon rule (see the crate docs) for an upper order bound, outputs `l`,
/// inputs `m` and `n_samples` estimation samples.
pub fn auto_horizon(n_max: usize, m: usize, l: usize, n_samples: usize) -> usize {
    let min_i = n_max.div_ceil(l) + 1;
    let mut i = (2 * (n_max + 1).div_ceil(l)).max(10).max(min_i);
    while i > min_i {
        let q = 2 * i * (m + l);
        if n_samples + 1 >= 2 * i + 10 * q {
            break;
        }
        i -= 1;
    }
    i
}

/// The automatic order rule (see the crate docs) on singular values sorted decreasingly.
pub fn choose_order(sv: &[f64], n_max: usize) -> OrderChoice {
    let kmax = n_max.min(sv.len().saturating_sub(1)).max(1);
    let floor = sv.first().copied().unwrap_or(0.0) * 1e-15;
    let gap = |k: usize| -> f64 {
        // log10(σ_k / σ_{k+1}), k 1-based
        (sv[k - 1].max(floor) / sv.get(k).copied().unwrap_or(0.0).max(floor)).log10()
    };
    if sv.len() < 2 {
        return OrderChoice {
            order: 1,
            automatic: true,
            reason: "only one singular value".into(),
            searched: Some(1),
        };
    }
    let gaps: Vec<f64> = (1..=kmax).map(gap).collect();
    let best = gaps.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let order = (1..=kmax)
        .rev()
        .find(|&k| gaps[k - 1] >= best - 0.3)
        .unwrap_or(1);
    let kbest = (1..=kmax).find(|&k| gaps[k - 1] == best).unwrap_or(order);
    let reason = if order == kbest {
        format!(
            "largest singular-value gap: σ{order}/σ{} = {:.3} ({:.2} decades), searched 1..={kmax}",
            order + 1,
            10f64.powf(gaps[order - 1]),
            gaps[order - 1]
        )
    } else {
        format!(
            "σ{order}/σ{} = {:.3} ({:.2} decades) is within 0.3 decades of the largest gap \
             (at {kbest}: {:.2} decades); the larger order is taken, searched 1..={kmax}",
            order + 1,
            10f64.powf(gaps[order - 1]),
            gaps[order - 1],
            best
        )
    };
    OrderChoice {
        order,
        automatic: true,
        reason,
        searched: Some(kmax),
    }
}

/// The offsets removed: the means `means` asks for, the input's replaced by
/// `input_offset` when given (the balancing input of an integrating plant).
fn offsets(
    data: &Dataset,
    est: &Range<usize>,
    means: MeanRemoval,
    input_offset: Option<&[f64]>,
) -> (Vec<f64>, Vec<f64>) {
    let (u0, y0) = match means {
        MeanRemoval::Record => (
            column_means(&data.u, 0..data.len()),
            column_means(&data.y, 0..data.len()),
        ),
        MeanRemoval::Estimation => (
            column_means(&data.u, est.clone()),
            column_means(&data.y, est.clone()),
        ),
        MeanRemoval::None => (vec![0.0; data.nu()], vec![0.0; data.ny()]),
    };
    (input_offset.map_or(u0, <[f64]>::to_vec), y0)
}

fn check_range(data: &Dataset, r: &Range<usize>) -> Result<(), SysidError> {
    if r.start >= r.end || r.end > data.len() {
        return Err(SysidError::InvalidOption(format!(
            "sample range {}..{} is empty or outside the {} samples",
            r.start,
            r.end,
            data.len()
        )));
    }
    Ok(())
}

fn check_signals(data: &Dataset, r: &Range<usize>, what: &str) -> Result<(), SysidError> {
    let n = data.len();
    let spread = |m: &DMatrix<f64>, j: usize| {
        let s = &m.as_slice()[j * n + r.start..j * n + r.end];
        let (lo, hi) = data::min_max(s);
        (
            s[0],
            hi - lo <= 1e-12 * lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE),
        )
    };
    if what == "estimation" {
        for (j, name) in data.inputs.iter().enumerate() {
            let (v, constant) = spread(&data.u, j);
            if constant {
                return Err(SysidError::ConstantInput {
                    column: name.clone(),
                    value: v,
                });
            }
        }
    }
    for (j, name) in data.outputs.iter().enumerate() {
        let (v, constant) = spread(&data.y, j);
        if constant {
            return Err(SysidError::ConstantOutput {
                column: name.clone(),
                value: v,
                what: what.into(),
            });
        }
    }
    Ok(())
}

/// Phase 1 on the samples `estimation` of `data`: offsets, horizon, R factor (of the
/// Hankel matrix with its rows centred, see [`subspace`]), SVD.
/// Checks that the inputs vary and are persistently exciting of order i.
pub fn decompose(
    data: &Dataset,
    estimation: Range<usize>,
    options: &Options,
) -> Result<(Decomposition, Vec<f64>, Vec<f64>), SysidError> {
    decompose_rows(data, estimation, options, true, &GramCache::default(), None)
}

/// [`decompose`], with the Hankel rows centred or not; `grams` is shared by calls on the
/// same data, samples and options (the Gram pass is then done once).
fn decompose_rows(
    data: &Dataset,
    estimation: Range<usize>,
    options: &Options,
    centre: bool,
    grams: &GramCache,
    input_offset: Option<&[f64]>,
) -> Result<(Decomposition, Vec<f64>, Vec<f64>), SysidError> {
    check_range(data, &estimation)?;
    check_signals(data, &estimation, "estimation")?;
    let (m, l) = (data.nu(), data.ny());
    let ne = estimation.end - estimation.start;
    let n_max = match options.order {
        OrderSelection::Fixed(n) => n,
        OrderSelection::Auto { max } => max.unwrap_or(AUTO_ORDER_MAX),
    };
    if n_max == 0 {
        return Err(SysidError::InvalidOption("the order must be ≥ 1".into()));
    }
    let i = match options.horizon {
        Horizon::Fixed(i) => i,
        Horizon::Auto => auto_horizon(n_max, m, l, ne),
    };
    if i < 2 {
        return Err(SysidError::InvalidOption(format!(
            "horizon {i} must be ≥ 2"
        )));
    }
    let q = 2 * i * (m + l);
    let needed = q + 2 * i - 1;
    if ne < needed {
        return Err(SysidError::TooFewSamples {
            what: format!(
                "{} (estimation samples {}..{})",
                data.source, estimation.start, estimation.end
            ),
            samples: ne,
            horizon: i,
            needed,
        });
    }
    let (u0, y0) = offsets(data, &estimation, options.means, input_offset);
    let seg = Segment::new(data, estimation, &u0, &y0);
    let dec = Decomposition::compute(
        &seg,
        i,
        options.method,
        options.factorisation,
        centre,
        grams,
    )?;
    if m > 0 {
        let (ratio, k) = dec.input_excitation();
        if ratio < 1e-7 {
            return Err(SysidError::NotExciting {
                order: i,
                horizon: i,
                column: data.inputs[k % m].clone(),
                lag: k / m,
                ratio,
            });
        }
    }
    Ok((dec, u0, y0))
}

/// Phase 2: realise `order` from a decomposition of `data[estimation]` whose offsets are
/// `u0`, `y0`. Returns the model (x0 = the estimated initial state of the estimation
/// data; no metrics) and whether stability was enforced.
pub fn realise(
    dec: &Decomposition,
    data: &Dataset,
    estimation: Range<usize>,
    (u0, y0): (&[f64], &[f64]),
    order: usize,
    options: &Options,
) -> Result<(StateSpaceModel, bool), SysidError> {
    if order == 0 || order > dec.max_order() {
        return Err(SysidError::OrderOutOfRange {
            order,
            horizon: dec.horizon,
            outputs: dec.ny,
            max: dec.max_order(),
        });
    }
    let gamma = dec.observability(order);
    let (a, c, stabilised) = match &dec.ssarx_theta {
        None => subspace::a_c_from_gamma(&gamma, dec.ny, options.enforce_stability),
        Some(theta) => {
            // SSARX: Γ̃ is the predictor's; A and C come from the state sequence.
            let (a, c) = subspace::ssarx_a_c(dec, &gamma, theta);
            let (a, s) = subspace::stabilise(a, options.enforce_stability);
            (a, c, s)
        }
    };
    let seg = Segment::new(data, estimation, u0, y0);
    let (b, d, x0, offset) = estimate::estimate_b_d_x0(&a, &c, &seg, options.estimate_d)?;
    let mut model = StateSpaceModel::new(data.ts, a, b, c, d)?;
    model.u0 = DVector::from_column_slice(u0);
    // The removed means plus the estimated offset: the model's output at u = u0, x = 0.
    model.y0 = DVector::from_column_slice(y0) + offset;
    model.inputs = data.inputs.clone();
    model.outputs = data.outputs.clone();
    let (input_span, output_span) = seg.spans();
    model.input_span = input_span;
    model.output_span = output_span;
    model.x0 = Some(x0);
    if options.estimate_k {
        let (k, cov) = kalman::innovation_model(dec, &model.a, &model.b, &model.c, &model.d)?;
        model.k = Some(k);
        model.noise_cov = Some(cov);
    }
    Ok((model, stabilised))
}

/// Decompose, choose the order, realise and evaluate on one split.
///
/// Done twice, with the Hankel rows centred and without (see [`subspace`]: centring
/// makes data whose removed means are not an equilibrium exact, but takes signal from a
/// mode that is nearly constant over the horizon); the run whose model simulates the
/// estimation data with the smaller MSE is kept (`SplitRun::rows_centred` says which).
/// The two share one pass over the data for the Gram matrix (`subspace::GramCache`) and
/// run on two threads.
pub fn run_split(data: &Dataset, split: Split, options: &Options) -> Result<SplitRun, SysidError> {
    run_split_with(data, split, options, None)
}

/// [`run_split`] with the input offset u0 given instead of the inputs' means.
fn run_split_with(
    data: &Dataset,
    split: Split,
    options: &Options,
    input_offset: Option<&[f64]>,
) -> Result<SplitRun, SysidError> {
    let start = std::time::Instant::now();
    let (est, val) = split.ranges(data.len())?;
    check_range(data, &val)?;
    let grams = GramCache::default();
    // The two candidates are independent computations on shared, read-only data: run on
    // two threads (the machine's two cores), each does exactly the arithmetic it would do
    // alone, so the result does not depend on scheduling. The Gram pass is done once by
    // whichever thread needs it first (the other waits for it, `GramCache`).
    let (centred, plain) = std::thread::scope(|scope| {
        let plain =
            scope.spawn(|| realise_candidate(data, &est, options, false, &grams, input_offset));
        let centred = realise_candidate(data, &est, options, true, &grams, input_offset);
        (centred, plain.join())
    });
    let plain = plain.unwrap_or_else(|panic| std::panic::resume_unwind(panic));
    let c = match (centred, plain) {
        (Ok(c), Ok(p)) => {
            if p.estimation_metrics.mse < c.estimation_metrics.mse {
                p
            } else {
                c
            }
        }
        (Ok(c), Err(_)) => c,
        (Err(_), Ok(p)) => p,
        (Err(e), Err(_)) => return Err(e),
    };
    let model = c.model;
    // The model's own offsets (y0 includes the estimated output offset) for its metrics.
    let (u0, y0): (Vec<f64>, Vec<f64>) = (
        model.u0.iter().copied().collect(),
        model.y0.iter().copied().collect(),
    );
    let flat = estimate::Flat::new(&model.a, &model.b, &model.c, &model.d);
    check_signals(data, &val, "validation")?;
    let val_seg = Segment::new(data, val.clone(), &u0, &y0);
    let x0v = estimate::estimate_x0(&flat, &val_seg)?;
    let x0v_s: Vec<f64> = x0v.iter().copied().collect();
    let (val_m, sim) = estimate::metrics(
        &flat,
        &val_seg,
        &x0v_s,
        c.estimation_metrics.n_parameters,
        format!("validation samples {}..{}", val.start, val.end),
        (true, true), // kept for the plot; the candidates' threads have ended
    );
    let dec = c.decomposition;
    Ok(SplitRun {
        split,
        estimation: est,
        validation: val,
        horizon: dec.horizon,
        method: dec.method,
        factorisation: dec.factorisation,
        gram_pivot_ratio: dec.gram_pivot_ratio,
        rows_centred: dec.rows_centred,
        singular_values: dec.singular_values().to_vec(),
        order: c.order,
        stabilised: c.stabilised,
        model,
        estimation_metrics: c.estimation_metrics,
        validation_metrics: val_m,
        validation_x0: x0v,
        validation_simulated: sim.unwrap_or_else(|| DMatrix::zeros(0, 0)),
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// One of the two realisations [`run_split`] chooses from, with its estimation metrics.
struct Candidate {
    decomposition: Decomposition,
    order: OrderChoice,
    model: StateSpaceModel,
    stabilised: bool,
    estimation_metrics: ModelMetrics,
}

/// Decompose (Hankel rows centred or not), choose the order, realise, and simulate the
/// estimation samples.
fn realise_candidate(
    data: &Dataset,
    est: &Range<usize>,
    options: &Options,
    centre: bool,
    grams: &GramCache,
    input_offset: Option<&[f64]>,
) -> Result<Candidate, SysidError> {
    let (dec, u0, y0) = decompose_rows(data, est.clone(), options, centre, grams, input_offset)?;
    let order = match options.order {
        OrderSelection::Fixed(n) => OrderChoice {
            order: n,
            automatic: false,
            reason: "given".into(),
            searched: None,
        },
        OrderSelection::Auto { max } => choose_order(
            dec.singular_values(),
            max.unwrap_or(usize::MAX).min(dec.max_order()),
        ),
    };
    let (model, stabilised) = realise(&dec, data, est.clone(), (&u0, &y0), order.order, options)?;
    let (u0, y0): (Vec<f64>, Vec<f64>) = (
        model.u0.iter().copied().collect(),
        model.y0.iter().copied().collect(),
    );
    let flat = estimate::Flat::new(&model.a, &model.b, &model.c, &model.d);
    let dpar = parameter_count(
        model.nx(),
        model.nu(),
        model.ny(),
        options.estimate_d,
        options.estimate_k,
    );
    let est_seg = Segment::new(data, est.clone(), &u0, &y0);
    let x0e: Vec<f64> = model
        .x0
        .as_ref()
        .map(|v| v.iter().copied().collect())
        .unwrap_or_default();
    let (estimation_metrics, _) = estimate::metrics(
        &flat,
        &est_seg,
        &x0e,
        dpar,
        format!("estimation samples {}..{}", est.start, est.end),
        (false, false), // one candidate per core already
    );
    Ok(Candidate {
        decomposition: dec,
        order,
        model,
        stabilised,
        estimation_metrics,
    })
}

/// How close to z = 1 a pole of a model identified in `run` is an integrator: 1/N for N
/// estimation samples (such a mode does not decay over the record).
fn integrator_tolerance(run: &SplitRun) -> f64 {
    1.0 / (run.estimation.end - run.estimation.start).max(1) as f64
}

/// The constant input that holds an integrating plant at rest, from the estimation
/// samples of `run`: per output, an ARX regression of the output increments,
/// `Δy[k] = Σ_l θ_l (u[k−l] − ū) + Σ_l a_l Δy[k−l] + c` (l = 1..i, the run's horizon),
/// whose steady state `Δy = 0` under a constant input `ū + δ` gives `(Σ_l θ_l) δ = −c`;
/// solved over the outputs by least squares (minimum norm; an output that does not
/// integrate gives `Σ θ ≈ 0`, `c ≈ 0` and adds nothing). `ū` is the run's u0. `None`
/// when the regression is singular or no input moves the increments.
fn estimate_balancing_input(data: &Dataset, run: &SplitRun) -> Option<Vec<f64>> {
    let (m, l) = (data.nu(), data.ny());
    let lags = run.horizon.max(2);
    let est = run.estimation.clone();
    let u_ref: Vec<f64> = run.model.u0.iter().copied().collect();
    let n = data.len();
    let u = |k: usize, j: usize| data.u.as_slice()[j * n + k] - u_ref[j];
    let y = |k: usize, i: usize| data.y.as_slice()[i * n + k];
    let p = m * lags + lags + 1;
    if est.end - est.start <= lags + 1 + 2 * p {
        return None;
    }
    let mut steady = DMatrix::<f64>::zeros(l, m);
    let mut constant = DVector::<f64>::zeros(l);
    let mut row = vec![0.0; p];
    for i in 0..l {
        let mut gram = DMatrix::<f64>::zeros(p, p);
        let mut rhs = DVector::<f64>::zeros(p);
        for k in est.start + lags + 1..est.end {
            for lag in 1..=lags {
                for j in 0..m {
                    row[(lag - 1) * m + j] = u(k - lag, j);
                }
                row[m * lags + lag - 1] = y(k - lag, i) - y(k - lag - 1, i);
            }
            row[p - 1] = 1.0;
            let target = y(k, i) - y(k - 1, i);
            for a in 0..p {
                rhs[a] += row[a] * target;
                for b in a..p {
                    gram[(a, b)] += row[a] * row[b];
                }
            }
        }
        gram.fill_lower_triangle_with_upper_triangle();
        let svd = gram.svd(true, true);
        let cut = svd.singular_values.max() * 1e-12;
        let theta = svd.solve(&rhs, cut).ok()?;
        for lag in 0..lags {
            for j in 0..m {
                steady[(i, j)] += theta[lag * m + j];
            }
        }
        constant[i] = theta[p - 1];
    }
    let svd = steady.clone().svd(true, true);
    let largest: f64 = svd.singular_values.max();
    if !(largest > 0.0 && largest.is_finite()) {
        return None;
    }
    let delta = svd.solve(&(-constant), largest * 1e-9).ok()?;
    let u_bal: Vec<f64> = u_ref.iter().zip(delta.iter()).map(|(r, d)| r + d).collect();
    u_bal.iter().all(|v| v.is_finite()).then_some(u_bal)
}

/// What the user should be told about the model of `run`, and whether it integrates:
///
/// - an automatic order at the top of its search range (a larger horizon may find more);
/// - a poor fit: an output's validation fit below [`POOR_FIT_PERCENT`];
/// - an input with no measurable effect ([`NO_EFFECT`]): the MPC could not use it;
/// - the data look like an integrator: a pole within 1/N of z = 1 (N the estimation
///   samples; such a mode does not decay over the record), so the record's means are
///   no operating point (the MPC then starts from the measured output). [`identify`]
///   then identifies again about the input that holds the plant
///   (`estimate_balancing_input`) and says so.
pub fn warnings(run: &SplitRun, outputs: &[String], inputs: &[String]) -> (Vec<String>, bool) {
    let mut warnings = Vec::new();
    let model = &run.model;
    if run.order.automatic && run.order.searched == Some(run.order.order) {
        warnings.push(format!(
            "the automatic order {n} is the top of the orders searched (1..={n}, horizon \
             {}): the plant may have more states; search further with a larger --max-order \
             or --horizon (and enough samples)",
            run.horizon,
            n = run.order.order
        ));
    }
    let poor: Vec<String> = run
        .validation_metrics
        .fit_percent
        .iter()
        .zip(outputs)
        // A NaN fit is poor too.
        .filter(|(f, _)| f.is_nan() || **f < POOR_FIT_PERCENT)
        .map(|(f, y)| format!("{y} {f:.1} %"))
        .collect();
    if !poor.is_empty() {
        warnings.push(format!(
            "poor fit: validation fit {} (below {POOR_FIT_PERCENT} %): the model misses part \
             of the plant's behaviour (too low an order, a nonlinear plant, noise, too short \
             or too weak an excitation)",
            poor.join(", ")
        ));
    }
    for (effect, u) in model.input_effect(EFFECT_STEPS).iter().zip(inputs) {
        if *effect < NO_EFFECT {
            warnings.push(format!(
                "input `{u}` has no measurable effect on the outputs (relative effect \
                 {effect:.1e}): nothing can be controlled with it; check the input column \
                 and the experiment"
            ));
        }
    }
    let samples = (run.estimation.end - run.estimation.start).max(1);
    let integrating = model.integrating_poles(integrator_tolerance(run));
    if !integrating.is_empty() {
        let poles: Vec<String> = integrating.iter().map(|z| format!("{:.9}", z.re)).collect();
        warnings.push(format!(
            "the data look like an integrator: pole(s) {} within 1/{samples} of z = 1 (such \
             a mode does not decay over the record); the record's means are no operating \
             point, so the MPC FMU starts from the measured output and its reference \
             defaults to the initial measurement",
            poles.join(", ")
        ));
    }
    (warnings, !integrating.is_empty())
}

/// Identify a model from `data` with `options`: the run of `options.split` gives the
/// model (metrics and provenance filled in); with `compare_splits`, the counterpart split
/// is run too for the report.
pub fn identify(data: &Dataset, options: &Options) -> Result<Identified, SysidError> {
    // The comparison split is independent of the main one: run alongside it (each run is
    // the same arithmetic on its own thread, so the results do not depend on scheduling).
    let (run, other) = std::thread::scope(|scope| {
        let other = options
            .compare_splits
            .then(|| scope.spawn(|| run_split(data, options.split.counterpart(), options)));
        let run = run_split(data, options.split, options);
        let other = other.map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
        (run, other)
    });
    let mut run = run?;
    let mut other = other;
    // Integrating data: the record's input means leave the integrator drifting (a ramp
    // the model can only explain with an extra integrating state, and an MPC then has no
    // detectable estimator). Identify again with the input that holds the plant.
    let mut balancing_input = None;
    if !run
        .model
        .integrating_poles(integrator_tolerance(&run))
        .is_empty()
    {
        if let Some(u_bal) = estimate_balancing_input(data, &run) {
            let (again, again_other) = std::thread::scope(|scope| {
                let other = options.compare_splits.then(|| {
                    scope.spawn(|| {
                        run_split_with(data, options.split.counterpart(), options, Some(&u_bal))
                    })
                });
                let again = run_split_with(data, options.split, options, Some(&u_bal));
                let other =
                    other.map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
                (again, other)
            });
            // Kept when it fits the validation data about as well (every output within
            // one point of fit): it is the structurally right model, usually of lower
            // order, but a slow stable mode read as an integrator must not lose its fit.
            if let Ok(again) = again {
                let as_good = again
                    .validation_metrics
                    .fit_percent
                    .iter()
                    .zip(&run.validation_metrics.fit_percent)
                    .all(|(a, b)| *a >= b - 1.0);
                if as_good {
                    run = again;
                    other = again_other;
                    balancing_input = Some(u_bal);
                }
            }
        }
    }
    let (other, other_error) = match other {
        Some(Ok(r)) => (Some(r), None),
        Some(Err(e)) => (None, Some(e.to_string())),
        None => (None, None),
    };
    let (mut warnings, integrating) =
        warnings(&run, data.outputs.as_slice(), data.inputs.as_slice());
    if let Some(u_bal) = &balancing_input {
        warnings.push(format!(
            "the input that holds the plant was estimated from the output increments, u0 = \
             [{}], and the model identified about it (the record's input means would leave \
             the integrator drifting)",
            u_bal
                .iter()
                .map(|v| format!("{v:.6e}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let mut model = run.model.clone();
    model.metrics = Some(FileMetrics {
        estimation: Some(run.estimation_metrics.clone()),
        validation: Some(run.validation_metrics.clone()),
    });
    model.provenance = Some(serde_json::json!({
        "tool": "twolink identify",
        "data": data.source,
        "method": run.method,
        "horizon": run.horizon,
        "order": run.order,
        "split": run.split.to_string(),
        "estimation_samples": [run.estimation.start, run.estimation.end],
        "validation_samples": [run.validation.start, run.validation.end],
        "means_removed": options.means,
        "d_estimated": options.estimate_d,
        "stability_enforced": run.stabilised,
        "factorisation": run.factorisation,
        "hankel_rows_centred": run.rows_centred,
        "singular_values": run.singular_values,
        "integrating": integrating,
        "balancing_input_estimated": balancing_input.is_some(),
        "warnings": warnings,
    }));
    Ok(Identified {
        model,
        run,
        other,
        other_error,
        warnings,
        options: options.clone(),
        source: data.source.clone(),
        inputs: data.inputs.clone(),
        outputs: data.outputs.clone(),
        ts: data.ts,
        samples: data.len(),
    })
}
