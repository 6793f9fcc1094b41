//! An FMI 2.0 and FMI 3.0 Co-Simulation importer: reads `modelDescription.xml` (the
//! version decides the rest), unpacks an `.fmu` archive to a temporary directory, loads
//! its binary and calls it through checked [`Instance`] methods (types, causality and
//! call sequence checked before the FMU is called; every error carries the instance's
//! log). FMI 3.0 arrays are seen as named elements (`q[1]`, `q[2]`: see
//! [`model_description`]) so that a master wires them as scalars, to FMI 2.0 FMUs too.
//! The co-simulation master (`twolink-cosim`) is built on it; a tool that only loads and
//! steps one FMU needs nothing else.
//!
//! # Why an importer of our own (and not the `fmi` crate's)
//!
//! The importer is a few hundred lines on `libloading` and `fmi-sys`'s FMI 2.0 types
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
//! The same holds for FMI 3.0, where `fmi` 0.8 has an importer too (`Fmi3Import`): its
//! `fmi3LogMessageCallback` forwards to the global `log` facade without the instance
//! environment and panics (`unreachable!`) inside the callback on a status it does not
//! know, as its conversion of a returned status does; arrays would still need the
//! element naming and the whole-array setting the master relies on (`instance`'s
//! FMI 3.0 layout), and the master would speak two instance types. FMI 3.0's logger is
//! not variadic, so it is a plain Rust function here; the archive, the log sink, the
//! errors, the call trace and the state machine are the FMI 2.0 ones.
//!
//! The `fmi` crate is still the reference importer the plant FMU is checked against.
//! This crate is tested on the mock FMU of `twolink_testkit::mock_fmu`
//! (`tests/mock_fmu.rs`: error logs, type and causality checks, batch buffers, call
//! traces, extraction directories).
//!
//! # Modules
//! * [`model_description`] — `modelDescription.xml`: name → value reference, causality,
//!   type, start; FMI 3.0 arrays as named elements.
//! * `archive` — the `.fmu` archive: its description read in memory, unpacking within a
//!   budget ([`UNPACK_MAX_BYTES`]), [`extraction_dirs`], [`file_uri`].
//! * [`fmu`] — [`Fmu`]: the archive unpacked, the binary loaded.
//! * `functions` — the FMI 2.0 or 3.0 functions of a loaded binary, resolved once.
//! * `callbacks` — the C logger shim and allocator (FMI 2.0), the FMI 3.0 logger, and
//!   each instance's log sink.
//! * `instance` — [`Instance`]: instantiation, call sequence, checked calls, log, call
//!   trace; a batch of scalars laid out as FMI 3.0 array calls.
//! * `value` — [`Value`]: a typed value, text parsed as a variable's type.
//! * [`python_runtime`] — the Python a PythonFMU needs in this process.
//! * [`setting`] — a parameter or start value, typed or as text, and
//!   [`Instance::apply`].
//! * [`error`] — [`ImportError`].

mod archive;
mod callbacks;
pub mod error;
pub mod fmu;
mod functions;
mod instance;
pub mod model_description;
pub mod python_runtime;
pub mod setting;
mod value;

pub use archive::{
    extraction_dirs, file_uri, read_model_description, MODEL_DESCRIPTION_MAX_BYTES,
    UNPACK_MAX_BYTES,
};
pub use callbacks::LogMessage;
pub use error::{ImportError, Status};
pub use fmu::Fmu;
pub use instance::{FmiCall, Instance};
pub use model_description::{
    ArrayVariable, Causality, FmiVersion, ModelDescription, ScalarRef, ScalarVariable, VarType,
};
pub use setting::Setting;
pub use value::Value;
