//! What an identification is asked for: the weighting, the order and horizon rules, the
//! estimation/validation split, the factorisation and the offsets removed.

use crate::error::SysidError;
use std::ops::Range;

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
    /// See [`crate::auto_horizon`].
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

/// How the R factor of the Hankel matrix is computed (see [`crate::subspace`]).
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
    /// are estimated (see [`crate::subspace`]).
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
