//! Linear model predictive control with MATLAB MPC Toolbox semantics.
//!
//! No FMI knowledge here: the FMU adapter (`fmu/mpc`) wraps [`Mpc`], on one model or
//! gain-scheduled on a model set (one type, see [`Mpc::scheduled`]).
//!
//! # Model
//! A [`twolink_lti::StateSpaceModel`] in absolute units at its boundary:
//! `x[k+1] = A x + B (u − u0)`, `y = C x + D (u − u0) + y0`, with `D = 0` (MATLAB, too,
//! requires no direct feed-through from manipulated to measured variables).
//!
//! # Controller (see [`Mpc`] for the QP)
//! Prediction horizon `Np`, control horizon `Nu` with MATLAB's move blocking (moves
//! `0..Nu−1` free, the input held after the last one), cost
//!
//! ```text
//! J = Σ_{i=1..Np} ‖W_y S_y⁻¹ (y[k+i] − r)‖² + Σ_{i=0..Np−1} ‖W_u S_u⁻¹ (u[k+i] − u_t)‖²
//!   + Σ_{i=0..Nu−1} ‖W_Δu S_u⁻¹ Δu[k+i]‖² + ρ_ε ε²                           (C1)
//! ```
//!
//! where `S_u`, `S_y` are the diagonal scale factors (MATLAB's `ScaleFactor`; by default
//! the spans the model file records, else 1): weights, noise and slack act on scaled
//! variables, as MATLAB's do, so MATLAB's default weights mean what they mean there.
//! Hard bounds on `u` and `Δu`, soft bounds on `y` with one slack `ε ≥ 0`, and the
//! default estimator of [`estimator`] (output-disturbance integrators, steady-state
//! Kalman filter, filtered estimate `x[k|k]`).
//!
//! # Example
//! ```
//! use nalgebra::DMatrix;
//! use twolink_lti::StateSpaceModel;
//! use twolink_controller::{Mpc, MpcSettings};
//!
//! // First-order plant y[k+1] = 0.9 y[k] + 0.1 u[k] (unit DC gain).
//! let model = StateSpaceModel::new(
//!     0.05,
//!     DMatrix::from_element(1, 1, 0.9),
//!     DMatrix::from_element(1, 1, 0.1),
//!     DMatrix::from_element(1, 1, 1.0),
//!     DMatrix::zeros(1, 1),
//! )?;
//! let mut settings = MpcSettings::for_model(&model);
//! settings.prediction_horizon = 20;
//! settings.control_horizon = 3;
//! settings.u_max = vec![2.0];
//! let mut mpc = Mpc::new(model, settings)?;
//! let step = mpc.step(&[0.0], &[1.0])?;
//! assert!(step.status.is_solved());
//! assert!(step.u[0] > 0.0 && step.u[0] <= 2.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod active_set;
mod controller;
pub mod dare;
pub mod estimator;
mod model_file;
pub mod reference;
mod settings;

pub use controller::Schedule;
pub use controller::{Mpc, MpcState, MpcStep, MpcWarning, QpStatus};
pub use estimator::SteadyStateKalman;
pub use model_file::ModelFileContent;
pub use reference::{ReferenceError, ReferenceTable};
pub use settings::{
    DisturbanceModel, EstimatorSettings, MpcSettings, QpSolver, DEFAULT_MEMORY_BUDGET_BYTES,
};

/// Everything that can go wrong building or running an [`Mpc`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MpcError {
    #[error("invalid MPC setting `{field}`: {reason}")]
    InvalidSettings { field: &'static str, reason: String },
    #[error("`{what}` has {found} entries, expected {expected}")]
    Dimension {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("`{what}`[{index}] ({name}) is not finite ({value})")]
    NonFinite {
        what: &'static str,
        index: usize,
        name: String,
        value: f64,
    },
    #[error(
        "controller sample time Ts = {controller_ts} s differs from the model's ts = {model_ts} s \
         (re-identify or resample the model)"
    )]
    SampleTimeMismatch { model_ts: f64, controller_ts: f64 },
    #[error(
        "model has direct feed-through from inputs to outputs (max |D| = {max_abs:e}); \
         the MPC needs D = 0"
    )]
    DirectFeedthrough { max_abs: f64 },
    #[error("model is invalid: {0}")]
    Model(#[from] twolink_lti::ModelError),
    #[error("state estimator design failed: {reason}: {source}")]
    Estimator {
        reason: String,
        source: dare::DareError,
    },
    #[error("QP solver setup failed: {reason}")]
    Solver { reason: String },
    #[error("invalid controller state: {reason}")]
    InvalidState { reason: String },
}
