//! Stage 5: trajectory tracking with and without reference preview. Every controller
//! of stage 3 runs every task of [`crate::trajectories`] twice on the plant FMU — the
//! reference table read by the MPC FMU (`reference_file`) with `preview` off (the
//! reference at the sample instant, held over the horizon) and on (the table at
//! `t_k + i·Ts` for each prediction step) — with the same tuning
//! ([`MpcTuning::tracking`]); only the preview differs.

use crate::config::Config;
use crate::design::{
    arm_params, holding_torque, MpcTuning, PlantSettings, HOLD_SECONDS, LINE_RUN_SECONDS,
    SWING_UP_RUN_SECONDS, TRAJECTORY_SECONDS, TS,
};
use crate::results::Controllers;
use crate::runs::{mpc_fmu_settings, mpc_loop};
use crate::trajectories::ReferenceTrajectory;
use anyhow::{Context, Result};
use std::path::PathBuf;
use twolink_arm::nalgebra::Vector2;
use twolink_cosim::{closed_loop, write_csv, Experiment, Setting, Trajectory as Run};
use twolink_mpc_interface::{Common, InputField, Slot, TableValue};

/// A reference to track and the length of its run: the tracking tasks of this stage
/// and the scheduling section's (`crate::scheduling::tasks`).
#[derive(Debug, Clone, Copy)]
pub struct TrackingTask {
    /// In file names and tables: `circle`, `swing-up`, `line`.
    pub name: &'static str,
    pub trajectory: ReferenceTrajectory,
    /// Length of the run (s).
    pub seconds: f64,
}

/// The pipeline's tasks: the circle, the swing-up from hanging, the straight line.
pub fn tasks() -> Vec<TrackingTask> {
    let p = arm_params();
    vec![
        TrackingTask {
            name: "circle",
            trajectory: ReferenceTrajectory::circle(),
            seconds: TRAJECTORY_SECONDS,
        },
        TrackingTask {
            name: "swing-up",
            trajectory: ReferenceTrajectory::paper_swing_up(),
            seconds: SWING_UP_RUN_SECONDS,
        },
        TrackingTask {
            name: "line",
            trajectory: ReferenceTrajectory::paper_line(&p),
            seconds: LINE_RUN_SECONDS,
        },
    ]
}

/// Metrics of one tracking run (joint index 0: joint 1).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrackingMetrics {
    /// RMS and max |q − r| over the run (rad).
    pub rms_joint: [f64; 2],
    pub max_joint: [f64; 2],
    /// RMS and max distance of the tip from the tip of the reference (mm).
    pub rms_tip_mm: f64,
    pub max_tip_mm: f64,
    /// max |τ| and max |τ − G(q*)| (N·m).
    pub peak_torque: [f64; 2],
    pub peak_deviation: [f64; 2],
    /// max |Δτ| between samples (N·m).
    pub peak_rate: [f64; 2],
    /// max |q − r| over the last [`HOLD_SECONDS`] (rad): how well the final pose is held.
    pub hold_error: [f64; 2],
}

impl TrackingMetrics {
    /// Metrics of a closed-loop run (columns q*, q*_ref_active, tau*, x_tip, y_tip).
    pub fn of(run: &Run) -> Result<Self> {
        let col = |name: &str| {
            run.column(name)
                .with_context(|| format!("tracking run lacks column {name}"))
        };
        let p = arm_params();
        let holding = holding_torque();
        let n = run.time.len();
        let hold_from = run.time[n - 1] - HOLD_SECONDS;
        let mut m = TrackingMetrics::default();
        let (r1, r2) = (col("q1_ref_active")?, col("q2_ref_active")?);
        for j in 0..2 {
            let q = col(["q1", "q2"][j])?;
            let r = [r1, r2][j];
            let tau = col(["tau1", "tau2"][j])?;
            let e: Vec<f64> = q.iter().zip(r).map(|(q, r)| q - r).collect();
            m.rms_joint[j] = (e.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
            m.max_joint[j] = e.iter().fold(0.0, |a: f64, e| a.max(e.abs()));
            m.hold_error[j] = e
                .iter()
                .zip(&run.time)
                .filter(|(_, &t)| t >= hold_from)
                .fold(0.0, |a: f64, (e, _)| a.max(e.abs()));
            m.peak_torque[j] = tau.iter().fold(0.0, |a: f64, t| a.max(t.abs()));
            m.peak_deviation[j] = tau
                .iter()
                .fold(0.0, |a: f64, t| a.max((t - holding[j]).abs()));
            m.peak_rate[j] = tau
                .windows(2)
                .fold(0.0, |a: f64, w| a.max((w[1] - w[0]).abs()));
        }
        let (x, y) = (col("x_tip")?, col("y_tip")?);
        let mut sum = 0.0;
        for k in 0..n {
            let (xr, yr) = p.tip_position(&Vector2::new(r1[k], r2[k]));
            let d = 1e3 * (x[k] - xr).hypot(y[k] - yr);
            sum += d * d;
            m.max_tip_mm = m.max_tip_mm.max(d);
        }
        m.rms_tip_mm = (sum / n as f64).sqrt();
        Ok(m)
    }

    /// Largest of the two joints' RMS errors (rad).
    pub fn worst_rms(&self) -> f64 {
        self.rms_joint[0].max(self.rms_joint[1])
    }
}

/// One controller on one task, with or without preview.
#[derive(Debug, Clone)]
pub struct TrackingRun {
    pub task: &'static str,
    /// Controller label (`physics`, `order1`, `order2`, `auto`).
    pub controller: String,
    pub preview: bool,
    /// The run and its metrics, or why it could not run (e.g. a model whose estimator
    /// with input disturbances is not detectable).
    pub outcome: std::result::Result<(Run, TrackingMetrics), String>,
}

impl TrackingRun {
    pub fn metrics(&self) -> Option<&TrackingMetrics> {
        self.outcome.as_ref().ok().map(|(_, m)| m)
    }
}

/// Stage 5's result.
#[derive(Debug, Clone)]
pub struct Tracking {
    pub settings: MpcTuning,
    pub tasks: Vec<TrackingTask>,
    /// Per task, per controller: without preview, then with.
    pub runs: Vec<TrackingRun>,
}

impl Tracking {
    /// The run of `controller` on `task` with or without preview.
    pub fn run(&self, task: &str, controller: &str, preview: bool) -> Option<&TrackingRun> {
        self.runs
            .iter()
            .find(|r| r.task == task && r.controller == controller && r.preview == preview)
    }
}

/// Stage 5: every controller on every task, preview off and on; the reference tables
/// `reference_<task>.csv` and the runs `tracking_<task>_<label>_{held,preview}.csv`.
pub fn tracking(config: &Config, controllers: &Controllers) -> Result<Tracking> {
    let settings = MpcTuning::tracking();
    let p = arm_params();
    let mut runs = Vec::new();
    let tasks = tasks();
    for task in &tasks {
        let n_steps = (task.seconds / TS).round() as usize;
        // Rows to the end of the run plus a horizon, so the last previews are exact.
        let rows = n_steps + usize::try_from(settings.np).unwrap_or(0) + 1;
        let table = config.out.join(format!("reference_{}.csv", task.name));
        task.trajectory.write_table(&table, &p, 0.0, TS, rows)?;
        let table = std::fs::canonicalize(&table)
            .with_context(|| format!("cannot resolve {}", table.display()))?;
        let start = task.trajectory.start(&p)?;
        let start_torque = p.gravity(&Vector2::new(start[0], start[1]));
        let experiment = Experiment {
            start_time: 0.0,
            step_size: TS,
            n_steps,
            tolerance: None,
        };
        for c in &controllers.controllers {
            for preview in [false, true] {
                let mpc = run_settings(
                    &settings,
                    &table,
                    preview,
                    [start_torque[0], start_torque[1]],
                );
                let outcome = closed_loop::run(
                    mpc_loop(
                        &config.plant_fmu,
                        &c.fmu,
                        &PlantSettings::paper(start).fmu_settings(),
                        &mpc,
                        None,
                    ),
                    &experiment,
                    |_, _| {},
                )
                .map_err(anyhow::Error::from)
                .and_then(|run| {
                    let csv = csv_path(config, task.name, &c.label, preview);
                    write_csv(&csv, &run)?;
                    let metrics = TrackingMetrics::of(&run)?;
                    Ok((run, metrics))
                })
                .map_err(|e| format!("{e:#}"));
                if config.progress {
                    let what = match &outcome {
                        Ok((_, m)) => format!(
                            "RMS {:.2e} / {:.2e} rad, tip {:.1} mm",
                            m.rms_joint[0], m.rms_joint[1], m.rms_tip_mm
                        ),
                        Err(e) => format!("not run: {e}"),
                    };
                    eprintln!(
                        "  {} {} {}: {what}",
                        task.name,
                        c.label,
                        if preview { "preview" } else { "held" }
                    );
                }
                runs.push(TrackingRun {
                    task: task.name,
                    controller: c.label.clone(),
                    preview,
                    outcome,
                });
            }
        }
    }
    Ok(Tracking {
        settings,
        tasks,
        runs,
    })
}

/// `tracking_<task>_<label>_{held,preview}.csv` in the output directory.
pub fn csv_path(config: &Config, task: &str, label: &str, preview: bool) -> PathBuf {
    config.out.join(format!(
        "tracking_{task}_{label}_{}.csv",
        if preview { "preview" } else { "held" }
    ))
}

/// The MPC FMU's values for one run: the tuning, the table, preview on or off, and the
/// estimator started at rest at the task's start pose under the torque holding it there.
pub fn run_settings(
    settings: &MpcTuning,
    table: &std::path::Path,
    preview: bool,
    start_torque: [f64; 2],
) -> Vec<(String, Setting)> {
    let mut values = settings.table_values();
    values.extend([
        (
            Slot::Common(Common::ReferenceFile),
            TableValue::String(table.display().to_string()),
        ),
        (Slot::Common(Common::Preview), TableValue::Boolean(preview)),
        (Slot::Common(Common::StartAtRest), TableValue::Boolean(true)),
        (
            Slot::Input(0, InputField::Start),
            TableValue::Real(start_torque[0]),
        ),
        (
            Slot::Input(1, InputField::Start),
            TableValue::Real(start_torque[1]),
        ),
    ]);
    mpc_fmu_settings(values)
}
