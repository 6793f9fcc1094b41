//! A whole pipeline run: the configuration and every stage's result, what
//! [`crate::stages::run`] returns and [`crate::report`] renders.

use crate::config::Config;
use crate::results::{ClosedLoops, Controllers, ExperimentRun, Identification};
use crate::scheduling::Scheduling;
use crate::tracking::Tracking;
use std::path::PathBuf;

/// A whole pipeline run.
#[derive(Debug, Clone)]
pub struct PaperRun {
    pub config: Config,
    pub experiment: ExperimentRun,
    pub identification: Identification,
    pub controllers: Controllers,
    pub closed_loops: ClosedLoops,
    pub tracking: Tracking,
    /// The scheduled-MPC section's campaign and runs (`None` with [`crate::config::SchedulingTasks::Off`]).
    pub scheduling: Option<Scheduling>,
    /// `report.md` in the output directory.
    pub report: PathBuf,
}
