//! A small FMI 2.0 co-simulation master: imports `.fmu` archives, connects outputs to
//! inputs by name, steps at a fixed communication step and writes fmpy-compatible CSV.
//! It also generates the seeded excitation signals of identification experiments.
//!
//! # Why an importer of our own (and not the `fmi` crate's)
//!
//! The importer is ~500 lines on `libloading` and `fmi-sys`'s FMI 2.0 types
//! ([`fmu`]) instead of `fmi` 0.8's `Fmi2Import`. Reading that crate's source:
//!
//! * **Logging.** `fmi` installs `fmi-sys`'s logger shim, whose Rust half forwards every
//!   message to the global `log` facade and drops the `componentEnvironment`. A master
//!   that must put *this instance's* log into its error messages would have to install a
//!   process-global logger and demultiplex by instance name; and that Rust half panics
//!   (`unreachable!`) on a status it does not expect, inside an `extern "C"` callback —
//!   an abort of the host. Our shim (`csrc/logger_shim.c`, built with `cc`) formats the
//!   C-variadic message and passes it with the `componentEnvironment` to a Rust callback
//!   that appends to the instance's own sink and never unwinds.
//! * **Dependencies.** `fmi` 0.8 pulls `fmi-schema` (a serde XML schema stack), `zip` 8
//!   next to the workspace's `zip` 9, `itertools`, `paste`, `log`, `libc`; the master
//!   needs one XML reader (`roxmltree`, read-only, no dependencies) and what the
//!   workspace already has.
//! * **Control of the call sequence.** `fmi2Discard` needs `fmi2GetRealStatus`
//!   (`fmi2LastSuccessfulTime`) right after the failed step, and an instance that
//!   returned `fmi2Fatal` must not even be freed; both are a few lines here.
//!
//! The `fmi` crate is still the reference importer the plant FMU is checked against.
//! This crate is tested on a mock FMU compiled from `csrc/mock_fmu.c`
//! (`tests/mock_fmu.rs`: exact communication points, visiting order, fmi2Discard,
//! error logs) and against an independent fmpy master on the project's FMUs
//! (`tests/test_cosim_master.py` at the repository root: equal within 1e-9).
//!
//! # Modules
//! * [`model_description`] — `modelDescription.xml`: name → value reference, causality,
//!   type, start.
//! * [`fmu`] — unzip to a temporary directory, load the binary, [`Instance`] calls.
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
//! * [`python_runtime`] — the Python a PythonFMU plant needs in this process.
//! * [`csv`] — fmpy-compatible CSV, shortest round-trip floats, atomic write.

pub mod closed_loop;
pub mod csv;
pub mod error;
pub mod excitation;
pub mod fmu;
pub mod identification_experiment;
pub mod master;
pub mod model_description;
pub mod python_runtime;
pub mod ssp;

pub use crate::csv::{write_csv, write_csv_to, CsvFileSink};
pub use error::{CosimError, Status};
pub use excitation::{Channel, Signal, Xoshiro256};
pub use fmu::{read_model_description, FmiCall, Fmu, Instance, LogMessage, Value};
pub use master::{
    CoSimulation, Coupling, Experiment, OutputView, RowSink, RunResult, Source, SourceFn,
    Trajectory, VarRef, MAX_STEPS,
};
pub use model_description::{Causality, ModelDescription, ScalarVariable, VarType};
