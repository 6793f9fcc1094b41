//! What the loop does: a task of the paper's pipeline, a reference table, or nothing.

use super::values::FileRef;
use twolink_pipeline::design::{
    LINE_RUN_SECONDS, SETPOINT_SECONDS, SWING_UP_RUN_SECONDS, TRAJECTORY_SECONDS,
};

/// What the loop does: a task of the paper's pipeline, a reference table, or the FMUs'
/// own defaults.
#[derive(Debug, Clone, PartialEq)]
pub enum SweepTask {
    /// The pipeline's set-point task: the damped arm from 0.3 rad below q* on joint 2,
    /// the MPC tuned as in the paper (`twolink paper` §4).
    SetPoint,
    /// One of the pipeline's tracking tasks (`circle`, `swing-up`, `line`), with its
    /// tracking tuning, start pose and previewed reference table (`twolink paper` §5).
    Tracking(&'static str),
    /// `mpc.reference_file` set to this table; nothing else changed.
    Reference(FileRef),
    /// Nothing set but what the spec sets.
    None,
}

impl SweepTask {
    pub fn name(&self) -> String {
        match self {
            SweepTask::SetPoint => "set-point".into(),
            SweepTask::Tracking(name) => (*name).into(),
            SweepTask::Reference(f) => format!("reference {}", f.written),
            SweepTask::None => "none".into(),
        }
    }

    /// The run length when the spec gives none.
    pub(super) fn default_duration(&self) -> Option<f64> {
        match self {
            SweepTask::SetPoint => Some(SETPOINT_SECONDS),
            SweepTask::Tracking("circle") => Some(TRAJECTORY_SECONDS),
            SweepTask::Tracking("swing-up") => Some(SWING_UP_RUN_SECONDS),
            SweepTask::Tracking(_) => Some(LINE_RUN_SECONDS),
            SweepTask::Reference(_) | SweepTask::None => None,
        }
    }
}
