//! What can go wrong in identification.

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
