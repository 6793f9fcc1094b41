//! FMI 2.0 Co-Simulation glue shared by every FMU of this project.
//!
//! A model implements [`Model`] (safe Rust: get/set by value reference, initialise, step)
//! and declares its variables once in a [`ModelInfo`] table. [`export_fmi2!`] expands to
//! the 34 `extern "C"` functions of FMI 2.0 (common + co-simulation), each a one-line
//! forward to the generic code in [`api`]. The glue owns everything the standard asks of
//! an FMU and a model should not repeat:
//!
//! - the call-sequence state machine ([`state::FmiState`]): an illegal call returns
//!   `fmi2Error`, logs which call was illegal in which state and moves the instance to
//!   the Error state;
//! - one guard around every entry point: the instance pointer looked up in a registry
//!   of live instances before it is dereferenced, null checks, `catch_unwind` so no panic crosses the C boundary, "worst status wins";
//! - value-reference, type, causality and variability checks against the table
//!   (setting an output, or a fixed parameter after initialisation, is an error naming
//!   the variable), NaN/±∞ rejected with a message naming the variable;
//! - the GUID (a hash of the table) and `modelDescription.xml` generation;
//! - time kept as t0 + the compensated sum of the steps taken;
//! - FMU state get/set/free and serialisation (the model is `Clone + Serialize`).

pub mod api;
mod export;
mod instance;
pub mod logger;
pub mod model_description;
pub mod state;
pub mod variables;

pub use fmi_sys::fmi2 as sys;
pub use logger::Logger;
pub use model_description::model_description_xml;
pub use twolink_fmi_schema::Status;
pub use variables::{
    Causality, DefaultExperiment, Initial, ModelInfo, ValueReference, VarKind, VarType,
    Variability, Variable,
};

use serde::{de::DeserializeOwned, Serialize};
use std::path::Path;

/// An error a model reports; the glue logs `message` and returns `status`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct FmuError {
    pub status: Status,
    pub message: String,
}

impl FmuError {
    /// An `fmi2Error`: the instance cannot continue (until reset or a restored state).
    pub fn error(message: impl Into<String>) -> Self {
        FmuError {
            status: Status::Error,
            message: message.into(),
        }
    }
    /// An `fmi2Discard` from `fmi2DoStep`: the step was not taken, the master may retry
    /// with a smaller step after restoring state.
    pub fn discard(message: impl Into<String>) -> Self {
        FmuError {
            status: Status::Discard,
            message: message.into(),
        }
    }
}

/// Where the FMU was unpacked, as far as the host told us.
#[derive(Debug, Clone, Default)]
pub struct InstanceContext {
    /// The instance name given to `fmi2Instantiate`.
    pub instance_name: String,
    /// `fmuResourceLocation` decoded to a local path, when the host gave a `file:` URI.
    pub resources: Option<std::path::PathBuf>,
}

/// A co-simulation model. The glue has already checked, before calling any of these,
/// that `vr` names a variable of the right type and that the call is allowed now.
pub trait Model: Clone + Send + Serialize + DeserializeOwned + 'static {
    /// The one declaration of the FMU's variables and metadata.
    const INFO: &'static ModelInfo;

    /// A fresh instance. Start values from the table are applied by the glue right
    /// after this, through the `set_*` functions.
    fn instantiate(context: &InstanceContext, log: &Logger) -> Result<Self, FmuError>;

    fn get_real(&self, vr: ValueReference) -> f64;
    fn set_real(&mut self, vr: ValueReference, value: f64) -> Result<(), FmuError>;

    fn get_integer(&self, vr: ValueReference) -> i32 {
        let _ = vr;
        0
    }
    fn set_integer(&mut self, vr: ValueReference, value: i32) -> Result<(), FmuError> {
        let _ = (vr, value);
        Err(FmuError::error("this FMU has no Integer variables"))
    }
    fn get_boolean(&self, vr: ValueReference) -> bool {
        let _ = vr;
        false
    }
    fn set_boolean(&mut self, vr: ValueReference, value: bool) -> Result<(), FmuError> {
        let _ = (vr, value);
        Err(FmuError::error("this FMU has no Boolean variables"))
    }
    fn get_string(&self, vr: ValueReference) -> String {
        let _ = vr;
        String::new()
    }
    fn set_string(&mut self, vr: ValueReference, value: &str) -> Result<(), FmuError> {
        let _ = (vr, value);
        Err(FmuError::error("this FMU has no String variables"))
    }

    /// Validate parameters and compute the initial outputs (`fmi2ExitInitializationMode`).
    fn exit_initialization_mode(
        &mut self,
        context: &InstanceContext,
        start_time: f64,
        log: &Logger,
    ) -> Result<(), FmuError>;

    /// Bring outputs up to date before the host reads them (called before every
    /// `fmi2Get*` after initialisation). Outputs with direct feed-through from inputs
    /// compute here; the default does nothing.
    fn update_outputs(&mut self, time: f64, log: &Logger) -> Result<(), FmuError> {
        let _ = (time, log);
        Ok(())
    }

    /// Advance from `time` by `step` (> 0, already checked). On error the glue restores
    /// nothing: a model must leave itself consistent (e.g. compute into a temporary).
    fn do_step(&mut self, time: f64, step: f64, log: &Logger) -> Result<(), FmuError>;
}

/// The resource directory from a `fmuResourceLocation` URI (`file:///…`, `file:/…`,
/// percent-encoded). `None` for NULL, empty or non-`file:` locations.
pub fn resource_path(location: &str) -> Option<std::path::PathBuf> {
    let url = url::Url::parse(location).ok()?;
    if url.scheme() != "file" {
        return None;
    }
    url.to_file_path().ok()
}

/// Read a file from the resource directory with an error that says where it looked.
pub fn read_resource(context: &InstanceContext, name: &str) -> Result<String, FmuError> {
    let dir: &Path = context.resources.as_deref().ok_or_else(|| {
        FmuError::error(format!(
            "resource `{name}` needed, but the host gave no file: fmuResourceLocation"
        ))
    })?;
    let path = dir.join(name);
    std::fs::read_to_string(&path)
        .map_err(|e| FmuError::error(format!("cannot read {}: {e}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uris_decode() {
        assert_eq!(
            resource_path("file:///tmp/a%20b/resources"),
            Some("/tmp/a b/resources".into())
        );
        assert_eq!(
            resource_path("file:/tmp/x/resources/"),
            Some("/tmp/x/resources/".into())
        );
        assert_eq!(resource_path("http://example.invalid/r"), None);
        assert_eq!(resource_path("not a uri"), None);
    }
}
