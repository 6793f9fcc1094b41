//! The master's error type: an importer error, or a rule of the co-simulation broken.

use twolink_fmi_import::ImportError;

/// Everything that can go wrong while co-simulating FMUs.
///
/// Errors of the importer (loading an FMU, a call an instance refused or failed) keep the
/// instance's log, so the reason the FMU gave is in the error itself.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CosimError {
    #[error(transparent)]
    Import(#[from] ImportError),
    #[error("instance name {name:?} is used twice in one co-simulation")]
    DuplicateInstance { name: String },
    #[error("input {instance}.{name} is driven twice (by {first} and by {second})")]
    InputDrivenTwice {
        instance: String,
        name: String,
        first: String,
        second: String,
    },
    #[error("{instance}.{name} = {value} at t = {time} is not finite")]
    NonFinite {
        instance: String,
        name: String,
        time: f64,
        value: f64,
    },
    #[error("invalid experiment: {what}")]
    Experiment { what: String },
    #[error("invalid excitation: {what}")]
    Excitation { what: String },
    #[error("an external input source produced {found} values for {expected} inputs")]
    SourceWidth { found: usize, expected: usize },
}

impl From<twolink_files::FileError> for CosimError {
    fn from(e: twolink_files::FileError) -> Self {
        CosimError::Import(e.into())
    }
}
