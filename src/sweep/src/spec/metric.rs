//! The metrics a run can record and the pass criteria on them.

/// The metrics a run can record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Per tracked output: RMS of r − y over [errors_from, end].
    RmsError,
    /// Per tracked output: max |r − y| over [errors_from, end].
    MaxError,
    /// Per tracked output: last time |r − y| left the 2 % band (NaN: never settled).
    SettlingTime,
    /// Per tracked output: overshoot in % of the step.
    Overshoot,
    /// Per tracked output: |mean error| over the last second.
    SteadyStateError,
    /// Per controlled input: max |u|.
    PeakInput,
    /// Per controlled input: max |Δu| between communication points.
    PeakRate,
    /// Communication points where an input left the controller's hard bounds or an
    /// output its soft bounds.
    BoundViolations,
    /// Communication points where the controller's QP failed (`qp_status < 0`).
    QpFailures,
}

impl Metric {
    pub const ALL: [Metric; 9] = [
        Metric::RmsError,
        Metric::MaxError,
        Metric::SettlingTime,
        Metric::Overshoot,
        Metric::SteadyStateError,
        Metric::PeakInput,
        Metric::PeakRate,
        Metric::BoundViolations,
        Metric::QpFailures,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Metric::RmsError => "rms_error",
            Metric::MaxError => "max_error",
            Metric::SettlingTime => "settling_time",
            Metric::Overshoot => "overshoot",
            Metric::SteadyStateError => "steady_state_error",
            Metric::PeakInput => "peak_input",
            Metric::PeakRate => "peak_rate",
            Metric::BoundViolations => "bound_violations",
            Metric::QpFailures => "qp_failures",
        }
    }

    pub(super) fn named(name: &str) -> Option<Metric> {
        Metric::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Per tracked output (else per input, or one column).
    pub fn per_output(self) -> bool {
        matches!(
            self,
            Metric::RmsError
                | Metric::MaxError
                | Metric::SettlingTime
                | Metric::Overshoot
                | Metric::SteadyStateError
        )
    }

    pub fn per_input(self) -> bool {
        matches!(self, Metric::PeakInput | Metric::PeakRate)
    }

    /// The unit of the metric's values, for figures (`y`: the output's).
    pub fn unit(self) -> &'static str {
        match self {
            Metric::SettlingTime => "s",
            Metric::Overshoot => "%",
            Metric::BoundViolations | Metric::QpFailures => "points",
            Metric::PeakInput | Metric::PeakRate => "input units",
            _ => "output units",
        }
    }
}

/// A pass criterion: the run fails when `key`'s value exceeds `limit` (or is NaN). `key`
/// is a metric (every column of it) or one column (`settling_time_q2`).
#[derive(Debug, Clone, PartialEq)]
pub struct Criterion {
    pub key: String,
    pub limit: f64,
}
