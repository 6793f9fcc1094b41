//! The importer's one error type.

use std::fmt;

pub use twolink_fmi_schema::Status;

/// Formats an FMU's collected log for an error message (empty log → a note saying so).
pub(crate) struct LogText<'a>(pub &'a str);

impl fmt::Display for LogText<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            f.write_str("(the FMU logged nothing)")
        } else {
            write!(f, "FMU log:\n{}", self.0)
        }
    }
}

/// `status` named in the version of the FMI function that returned it: `fmi3Error` after
/// `fmi3DoStep`, `fmi2Error` after `fmi2DoStep`.
pub(crate) struct StatusOf<'a>(pub &'a str, pub Status);

impl fmt::Display for StatusOf<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = self.1.to_string();
        match (self.0.get(..4), text.strip_prefix("fmi2")) {
            (Some(prefix), Some(rest)) if prefix.starts_with("fmi") => write!(f, "{prefix}{rest}"),
            _ => f.write_str(&text),
        }
    }
}

/// "an" before a type name that starts with a vowel (Integer, Enumeration), else "a".
fn article(word: &str) -> &'static str {
    if word.starts_with(['A', 'E', 'I', 'O', 'U']) {
        "an"
    } else {
        "a"
    }
}

/// Everything that can go wrong while importing an FMU or calling its functions.
///
/// Errors raised after an FMU was instantiated carry the instance's log (every message
/// its logger callback received), so the reason the FMU gave is in the error itself.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ImportError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    /// A file rule of `twolink_files` (an output that is an input, …); the text is whole.
    #[error("{what}")]
    Refused { what: String },
    #[error("{path} is not a readable FMU (zip) archive: {source}")]
    Archive {
        path: String,
        source: zip::result::ZipError,
    },
    #[error("FMU {fmu} lacks {file}")]
    MissingFile { fmu: String, file: String },
    #[error("{origin}: {message}")]
    ModelDescription { origin: String, message: String },
    #[error(
        "{origin}: FMI version {version} is not supported (this master imports FMI 2.0 and 3.0)"
    )]
    UnsupportedFmiVersion { origin: String, version: String },
    /// `offers` lists the interfaces the FMU has instead ("Model Exchange", …).
    #[error(
        "{origin}: the FMU has no CoSimulation interface{}; this importer runs Co-Simulation FMUs",
        if offers.is_empty() { String::new() } else { format!(" (it offers {offers} only)") }
    )]
    NotCoSimulation { origin: String, offers: String },
    /// An FMI 3.0 feature the importer does not drive (clocks, …), named with the reason.
    #[error("{origin}: {what}")]
    Unsupported { origin: String, what: String },
    #[error("cannot load the FMU binary {path}: {source}")]
    Library {
        path: String,
        source: libloading::Error,
    },
    #[error("the FMU needs the Python runtime: {reason}")]
    PythonRuntime { reason: String },
    #[error("FMU binary {path} does not export {symbol}")]
    MissingSymbol { path: String, symbol: &'static str },
    #[error("{function} of {instance} returned NULL. {}", LogText(log))]
    Instantiate {
        instance: String,
        function: &'static str,
        log: String,
    },
    #[error("{instance} has no variable named `{name}`")]
    UnknownVariable { instance: String, name: String },
    /// A variable the model description declares that this importer cannot access as
    /// named; `reason` says why and what to name instead.
    #[error("{instance}.{name}: {reason}")]
    Inaccessible {
        instance: String,
        name: String,
        reason: String,
    },
    /// `expected` completes the sentence: "a Real value was given", "\"1.5\" is not an
    /// integer".
    #[error("{instance}.{name} is {} {found} variable; {expected}", article(found))]
    TypeMismatch {
        instance: String,
        name: String,
        found: &'static str,
        expected: String,
    },
    #[error("{instance}.{name} has causality {found}; {wanted}")]
    Causality {
        instance: String,
        name: String,
        found: &'static str,
        wanted: &'static str,
    },
    #[error("{instance}.{name} = {value:?}: {reason}")]
    BadValue {
        instance: String,
        name: String,
        value: String,
        reason: String,
    },
    #[error("string value for {instance}.{name} contains a NUL byte")]
    NulInString { instance: String, name: String },
    #[error(
        "{function} of {instance} returned {}{}. {}",
        StatusOf(function, *status),
        time.map(|t| format!(" at t = {t}")).unwrap_or_default(),
        LogText(log)
    )]
    Call {
        instance: String,
        function: &'static str,
        status: Status,
        time: Option<f64>,
        log: String,
    },
    #[error(
        "{function} of {instance} from t = {time} (h = {step}) returned {}{}; the co-simulation stopped there. {}",
        StatusOf(function, Status::Discard),
        last_successful_time.map(|t| format!(", last successful time {t}")).unwrap_or_default(),
        LogText(log)
    )]
    Discard {
        instance: String,
        function: &'static str,
        time: f64,
        step: f64,
        last_successful_time: Option<f64>,
        log: String,
    },
    /// `fmi3DoStep` returned with `terminateSimulation` (the FMU asks to end the run) or
    /// short of the communication point (`earlyReturn`, which this importer does not
    /// allow); `what` says which.
    #[error(
        "fmi3DoStep of {instance} from t = {time} (h = {step}) {what}{}; the co-simulation stopped there. {}",
        last_successful_time.map(|t| format!(" (last successful time {t})")).unwrap_or_default(),
        LogText(log)
    )]
    StepEnded {
        instance: String,
        time: f64,
        step: f64,
        what: &'static str,
        last_successful_time: Option<f64>,
        log: String,
    },
    #[error("{function} on {instance}: {values} values for {references} value references")]
    BufferLength {
        instance: String,
        function: &'static str,
        references: usize,
        values: usize,
    },
}

impl From<twolink_files::FileError> for ImportError {
    /// A file rule of `twolink_files` broken, or its read or write failing.
    fn from(e: twolink_files::FileError) -> Self {
        match e {
            twolink_files::FileError::Write { what, source } => {
                ImportError::Write { path: what, source }
            }
            twolink_files::FileError::Read { what, source } => {
                ImportError::Io { path: what, source }
            }
            other => ImportError::Refused {
                what: other.to_string(),
            },
        }
    }
}
