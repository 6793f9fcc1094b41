//! What a pipeline run is given: the output directory, the experiment's size and seed,
//! the FMUs, and which optional sections run.

use std::path::PathBuf;

/// What a pipeline run is given.
#[derive(Debug, Clone)]
pub struct Config {
    /// Output directory (created).
    pub out: PathBuf,
    /// Samples of the identification experiment (paper: 20,001).
    pub samples: usize,
    /// Seed of the excitation.
    pub seed: u64,
    /// The plant FMU, and the MPC FMU copied once per model.
    pub plant_fmu: PathBuf,
    pub mpc_fmu: PathBuf,
    /// Progress lines on stderr.
    pub progress: bool,
    /// Which tasks the scheduled-MPC section runs.
    pub scheduling: SchedulingTasks,
}

/// The tasks of the scheduled-MPC section (§5b of the report).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SchedulingTasks {
    /// All four (swing-up, circle, figure-eight, line): the report's figures.
    #[default]
    All,
    /// The swing-up only (a short run, for tests).
    SwingUp,
    /// No section.
    Off,
}
