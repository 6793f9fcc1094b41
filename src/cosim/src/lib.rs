//! A small FMI 2.0 and 3.0 co-simulation master on the importer `twolink-fmi-import`
//! (FMI 3.0 array elements are connected as scalars, `q[1]`): connects
//! outputs to inputs by name, steps at a fixed communication step and writes
//! fmpy-compatible CSV. It also generates the seeded excitation signals of
//! identification experiments.
//!
//! The master is tested on the mock FMU of `twolink_testkit::mock_fmu`
//! (`tests/mock_fmu.rs`: exact communication points, visiting order, fmi2Discard,
//! streamed CSV) and against an independent fmpy master on the project's FMUs
//! (`tests/test_cosim_master.py` at the repository root: equal within 1e-9).
//!
//! # Modules
//! * [`master`] — [`CoSimulation`]: fixed-step loop with `t_k = t0 + k·h`, direct
//!   feed-through resolved in the order instances were added.
//! * [`excitation`] — PRBS, multisine, random steps around an operating point, seeded.
//! * [`identification_experiment`] — excitation of named inputs of any Co-Simulation
//!   FMU around an operating point, optional output-feedback stabiliser (`twolink
//!   experiment`).
//! * [`closed_loop`] — any plant + controller pair, wired by the controller's signal map
//!   (`boom.end[1]` → `boom.end[1].meas`), by names (`y` → `y_meas`, `u` → `u`) or
//!   explicitly.
//! * [`ssp`] — that loop written as an SSP 1.0 archive.
//! * [`csv`] — fmpy-compatible CSV, shortest round-trip floats, atomic write.

pub mod closed_loop;
pub mod csv;
pub mod error;
pub mod excitation;
pub mod identification_experiment;
pub mod master;
pub mod ssp;

pub use crate::csv::{write_csv, write_csv_to, CsvFileSink};
pub use error::CosimError;
pub use excitation::{Channel, Signal, Xoshiro256};
pub use master::{
    CoSimulation, Coupling, Experiment, OutputView, RowSink, RunResult, Source, SourceFn,
    Trajectory, VarRef, MAX_STEPS,
};
// The master's API takes and returns the importer's types: one name for each.
pub use twolink_fmi_import::{
    read_model_description, Causality, FmiCall, Fmu, ImportError, Instance, LogMessage,
    ModelDescription, ScalarVariable, Setting, Status, Value, VarType,
};
