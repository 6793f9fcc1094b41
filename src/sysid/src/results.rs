//! What an identification returns: one estimation/validation run, and the identified
//! model with its runs.

use crate::options::{Method, Options, Split};
use crate::order::OrderChoice;
use crate::subspace::FactorisationUsed;
use nalgebra::{DMatrix, DVector};
use std::ops::Range;
use twolink_lti::{ModelMetrics, StateSpaceModel};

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
    /// The Hankel rows were centred (see [`crate::run_split`]).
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

/// Result of [`crate::identify`]: the model of the requested split (with its metrics and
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
    /// What the user should know about the model (see [`crate::warnings`]); also in the model
    /// file's provenance and the report.
    pub warnings: Vec<String>,
    pub options: Options,
    pub source: String,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    pub ts: f64,
    pub samples: usize,
}
