//! The typed results of the pipeline's stages ([`crate::stages`]): what each stage
//! returns and the next stages, the tracking runs and the report read.

use crate::design::MpcTuning;
use crate::metrics::JointMetrics;
use std::path::PathBuf;
use twolink_cosim::Trajectory;
use twolink_sysid::{Dataset, Identified};

/// Stage 1: the identification experiment.
#[derive(Debug, Clone)]
pub struct ExperimentRun {
    /// `identification.csv` in the output directory.
    pub csv: PathBuf,
    pub trajectory: Trajectory,
    /// Operating torque τ* = G(q*) (N·m), the offset of the excitation.
    pub holding: [f64; 2],
    /// max |q − q*| (rad) and max |τ − τ*| (N·m) over the run.
    pub max_angle_deviation: [f64; 2],
    pub max_torque_deviation: [f64; 2],
}

/// One identified model.
#[derive(Debug, Clone)]
pub struct IdentifiedModel {
    /// `order1`, `order2` or `auto`.
    pub label: String,
    pub identified: Identified,
    /// `model_<label>.json` in the output directory.
    pub json: PathBuf,
}

/// Stage 2: the identified models, orders 1, 2 and the automatic one (in that order).
#[derive(Debug, Clone)]
pub struct Identification {
    /// The experiment's data as identification read them.
    pub data: Dataset,
    pub models: Vec<IdentifiedModel>,
}

impl Identification {
    /// The model of `label`.
    pub fn model(&self, label: &str) -> Option<&IdentifiedModel> {
        self.models.iter().find(|m| m.label == label)
    }
}

/// One MPC FMU of the pipeline.
#[derive(Debug, Clone)]
pub struct Controller {
    /// `physics`, `order1`, `order2` or `auto`.
    pub label: String,
    /// Short description for the report, e.g. "identified, order 4".
    pub what: String,
    /// `fmu/twolink_mpc_<label>.fmu` in the output directory.
    pub fmu: PathBuf,
}

/// Stage 3: one MPC FMU per model, physics model first.
#[derive(Debug, Clone)]
pub struct Controllers {
    pub settings: MpcTuning,
    /// Scale factors of every controller: the spans of the identification data.
    pub input_span: Vec<f64>,
    pub output_span: Vec<f64>,
    pub controllers: Vec<Controller>,
}

/// Closed-loop runs of one controller.
#[derive(Debug, Clone)]
pub struct ClosedLoopRun {
    pub label: String,
    /// Set-point task and circle task; their CSVs in the output directory.
    pub setpoint: Trajectory,
    pub circle: Trajectory,
    /// Per joint (index 0: joint 1).
    pub setpoint_metrics: [JointMetrics; 2],
    pub circle_metrics: [JointMetrics; 2],
}

/// Stage 4: the closed loops of every controller, in the order of [`Controllers`].
#[derive(Debug, Clone)]
pub struct ClosedLoops {
    pub runs: Vec<ClosedLoopRun>,
}

impl ClosedLoops {
    /// The runs of controller `label`.
    pub fn of(&self, label: &str) -> Option<&ClosedLoopRun> {
        self.runs.iter().find(|r| r.label == label)
    }
}
