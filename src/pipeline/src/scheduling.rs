//! Gain-scheduled MPC across the workspace: the data-based scheduled MPC (the
//! [`crate::campaign`]'s model set), the physics LTV MPC (successive linearisation of
//! the true dynamics along the reference: one physics model per reference sample, the
//! upper reference) and the single-model MPC (the campaign's local model at q*, the
//! baseline), on four tasks that leave q* — a 2 s swing-up from hanging, a 0.4 m tip
//! circle, a figure-eight and the line of stage 5 — measured in one run.
//!
//! The loops run in process: the arm's integrator (`twolink-arm`, the plant FMU's code,
//! with the pipeline's damping) and the controllers of `twolink-controller`, with the MPC
//! FMU's tracking tuning ([`MpcTuning::tracking`]) and the reference previewed as the FMU
//! does (`r(t_k + i·Ts)`, `i = 1..Np`), every controller started at rest under the torque
//! holding the start pose, as stage 5.

use crate::campaign::{damped_arm, Campaign};
use crate::design::{MpcTuning, CIRCLE_PERIOD, DU_MAX, TS, U_MAX};
use crate::physics::physics_model_at;
use crate::tracking::TrackingTask;
use crate::trajectories::ReferenceTrajectory;
use anyhow::{Context, Result};
use std::time::Instant;
use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmParams, ArmState, Integrator};
use twolink_controller::Mpc;
use twolink_lti::model_set::{to_output_coordinates, LocalModel, ModelSet};
use twolink_lti::StateSpaceModel;
use twolink_mpc_interface::ControllerValues;

/// Radius of the circle task (m).
pub const BIG_CIRCLE_RADIUS: f64 = 0.4;
/// Figure-eight: half width and half height (m), period (s).
pub const EIGHT_HALF_WIDTH: f64 = 0.4;
pub const EIGHT_HALF_HEIGHT: f64 = 0.25;
pub const EIGHT_PERIOD: f64 = 12.0;
/// Swing-up duration (s): the target "from hanging to q* in 2 s".
pub const FAST_SWING_UP_SECONDS: f64 = 2.0;
/// Samples between two physics linearisations along the reference (1: every sample).
pub const PHYSICS_EVERY: usize = 1;
/// A run stops as diverged when a joint error exceeds this (rad).
pub const DIVERGED_RAD: f64 = 1.0;

/// The four tasks: swing-up in 2 s (6 s run), the 0.4 m circle (one turn, 10 s), the
/// figure-eight (one period, 12 s), the line (8 s: 5 s moving, 3 s holding).
pub fn tasks(p: &ArmParams) -> Vec<TrackingTask> {
    vec![
        TrackingTask {
            name: "swing-up 2 s",
            trajectory: ReferenceTrajectory::swing_up(FAST_SWING_UP_SECONDS),
            seconds: 6.0,
        },
        TrackingTask {
            name: "circle 0.4 m",
            trajectory: ReferenceTrajectory::Circle {
                radius: BIG_CIRCLE_RADIUS,
                period: CIRCLE_PERIOD,
            },
            seconds: CIRCLE_PERIOD,
        },
        TrackingTask {
            name: "figure-eight",
            trajectory: ReferenceTrajectory::FigureEight {
                half_width: EIGHT_HALF_WIDTH,
                half_height: EIGHT_HALF_HEIGHT,
                period: EIGHT_PERIOD,
            },
            seconds: EIGHT_PERIOD,
        },
        TrackingTask {
            name: "line",
            trajectory: ReferenceTrajectory::paper_line(p),
            seconds: 8.0,
        },
    ]
}

/// The three controllers compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// One identified model (the campaign's at q*).
    Single,
    /// The campaign's model set, scheduled along the preview.
    Scheduled,
    /// Physics linearisations at every reference sample, scheduled the same way.
    Physics,
}

impl Kind {
    pub fn label(self) -> &'static str {
        match self {
            Kind::Single => "single model (q*)",
            Kind::Scheduled => "data-based scheduled",
            Kind::Physics => "physics LTV",
        }
    }
}

/// The library settings the MPC FMU runs with for `tuning` on `model` (scale factors
/// from its spans): the table's start values with the tuning's values set, mapped as
/// the FMU maps them ([`ControllerValues::controller_settings`]).
pub fn library_settings(
    tuning: &MpcTuning,
    model: &StateSpaceModel,
) -> Result<twolink_controller::MpcSettings> {
    // No signal table: no default bounds beyond the tuning's.
    let info = twolink_mpc_interface::table(&model.to_json(), r#"{"model_identifier": "mpc"}"#)
        .context("the MPC FMU's table for the scheduling model")?;
    let mut values = ControllerValues::at_start(info);
    for (slot, value) in tuning.table_values() {
        anyhow::ensure!(
            values.set(slot, value),
            "no variable {slot:?} in the MPC table"
        );
    }
    values
        .controller_settings(model)
        .map_err(anyhow::Error::msg)
}

/// The physics LTV model set along `trajectory`: the linearisation at the reference pose
/// of every `every`-th sample of `rows` samples, in output coordinates (consecutive
/// equal poses once).
pub fn physics_set(
    p: &ArmParams,
    trajectory: &ReferenceTrajectory,
    rows: usize,
    every: usize,
) -> Result<ModelSet> {
    let mut models: Vec<LocalModel> = Vec::new();
    for k in (0..rows).step_by(every.max(1)) {
        let q = trajectory.joints(p, k as f64 * TS)?;
        if models.last().is_some_and(|m| m.q == q) {
            continue;
        }
        let model = physics_model_at(p, q)?;
        let (model, state_offset, _) = to_output_coordinates(&model)?;
        let g = p.gravity(&Vector2::new(q[0], q[1]));
        models.push(LocalModel {
            q: q.to_vec(),
            tau: vec![g[0], g[1]],
            state_offset,
            fit_percent: vec![],
            model,
        });
    }
    Ok(ModelSet::new(models, None)?)
}

/// One closed loop, recorded at every sample.
#[derive(Debug, Clone, Default)]
pub struct Record {
    pub time: Vec<f64>,
    pub q: [Vec<f64>; 2],
    pub r: [Vec<f64>; 2],
    pub tau: [Vec<f64>; 2],
    /// Wall time of each controller step (s).
    pub step_seconds: Vec<f64>,
    /// Local model holding the estimate at each sample.
    pub estimator_model: Vec<usize>,
    /// Why the run stopped early, if it did.
    pub stopped: Option<String>,
}

/// Metrics of one run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Metrics {
    /// RMS and max |q − r| (rad), per joint.
    pub rms_joint: [f64; 2],
    pub max_joint: [f64; 2],
    /// max |τ| and max |Δτ| (N·m).
    pub peak_torque: f64,
    pub peak_rate: f64,
    /// Every torque and torque change within the MPC's hard bounds (1e-9 slack).
    pub bounds_held: bool,
    /// The run reached its end (no divergence).
    pub completed: bool,
    /// Controller step wall time: median and 99th percentile (ms).
    pub step_median_ms: f64,
    pub step_p99_ms: f64,
    /// Samples where the estimator's local model switched.
    pub switches: usize,
    /// Largest |τ[k+1] − 2τ[k] + τ[k−1]| (N·m) at switch samples and elsewhere: the bump
    /// a switch puts on the move, against the loop's own move curvature.
    pub bump_at_switch: f64,
    pub bump_elsewhere: f64,
}

impl Metrics {
    pub fn worst_rms(&self) -> f64 {
        self.rms_joint[0].max(self.rms_joint[1])
    }

    fn of(record: &Record, start_torque: [f64; 2]) -> Metrics {
        let n = record.time.len();
        let mut m = Metrics {
            completed: record.stopped.is_none(),
            bounds_held: true,
            ..Metrics::default()
        };
        for (j, &start) in start_torque.iter().enumerate() {
            let e: Vec<f64> = record.q[j]
                .iter()
                .zip(&record.r[j])
                .map(|(q, r)| q - r)
                .collect();
            m.rms_joint[j] = (e.iter().map(|e| e * e).sum::<f64>() / n.max(1) as f64).sqrt();
            m.max_joint[j] = e.iter().fold(0.0, |a: f64, e| a.max(e.abs()));
            let mut last = start;
            for &t in &record.tau[j] {
                m.peak_torque = m.peak_torque.max(t.abs());
                m.peak_rate = m.peak_rate.max((t - last).abs());
                last = t;
            }
        }
        m.bounds_held = m.peak_torque <= U_MAX + 1e-9 && m.peak_rate <= DU_MAX + 1e-9;
        let mut times = record.step_seconds.clone();
        times.sort_by(f64::total_cmp);
        let pick = |f: f64| {
            times
                .get(((times.len() as f64 - 1.0) * f).round() as usize)
                .map_or(f64::NAN, |t| 1e3 * t)
        };
        m.step_median_ms = pick(0.5);
        m.step_p99_ms = pick(0.99);
        for k in 1..n.saturating_sub(1) {
            let curvature = (0..2)
                .map(|j| {
                    let t = &record.tau[j];
                    (t[k + 1] - 2.0 * t[k] + t[k - 1]).abs()
                })
                .fold(0.0, f64::max);
            if record.estimator_model[k] != record.estimator_model[k - 1] {
                m.switches += 1;
                m.bump_at_switch = m.bump_at_switch.max(curvature);
            } else {
                m.bump_elsewhere = m.bump_elsewhere.max(curvature);
            }
        }
        m
    }
}

/// One controller on one task.
#[derive(Debug, Clone)]
pub struct Run {
    pub task: &'static str,
    pub kind: Kind,
    pub record: Record,
    pub metrics: Metrics,
}

/// The section's result.
#[derive(Debug, Clone)]
pub struct Scheduling {
    pub campaign: Campaign,
    pub tasks: Vec<TrackingTask>,
    /// Per task: single, scheduled, physics.
    pub runs: Vec<Run>,
    /// The index of the campaign's model at q* (the single model).
    pub single_index: usize,
}

impl Scheduling {
    pub fn run(&self, task: &str, kind: Kind) -> Option<&Run> {
        self.runs.iter().find(|r| r.task == task && r.kind == kind)
    }
}

/// Every task with the three controllers. `q_single` picks the single model (the local
/// model nearest to it); `tasks` as from [`tasks`] (a subset for a short run).
pub fn compare(
    campaign: Campaign,
    tasks: Vec<TrackingTask>,
    q_single: [f64; 2],
) -> Result<Scheduling> {
    let p = damped_arm();
    let tuning = MpcTuning::tracking();
    let single_index = campaign.set.nearest(&q_single);
    let single_model = &campaign.set.models[single_index].model;
    // Every controller on the scale factors of the single model's data.
    let settings = library_settings(&tuning, single_model)?;
    let np = settings.prediction_horizon;
    let mut runs = Vec::new();
    for task in &tasks {
        let n_steps = (task.seconds / TS).round() as usize;
        let rows = n_steps + np + 1;
        let table = task.trajectory.table(&p, 0.0, TS, rows)?;
        for kind in [Kind::Single, Kind::Scheduled, Kind::Physics] {
            let controller = match kind {
                Kind::Single => Mpc::new(single_model.clone(), settings.clone())?,
                Kind::Scheduled => Mpc::scheduled(campaign.set.clone(), settings.clone())?,
                Kind::Physics => Mpc::scheduled(
                    physics_set(&p, &task.trajectory, rows, PHYSICS_EVERY)?,
                    settings.clone(),
                )?,
            };
            let start = task.trajectory.start(&p)?;
            let g = p.gravity(&Vector2::new(start[0], start[1]));
            let start_torque = [g[0], g[1]];
            let record = closed_loop(&p, controller, &table, start, start_torque, n_steps, np)
                .with_context(|| format!("{} with the {}", task.name, kind.label()))?;
            let metrics = Metrics::of(&record, start_torque);
            runs.push(Run {
                task: task.name,
                kind,
                record,
                metrics,
            });
        }
    }
    Ok(Scheduling {
        campaign,
        tasks,
        runs,
        single_index,
    })
}

/// The loop: measure q, step the controller with the preview, hold the move for Ts.
fn closed_loop(
    p: &ArmParams,
    mut controller: Mpc,
    table: &twolink_controller::ReferenceTable,
    start: [f64; 2],
    start_torque: [f64; 2],
    n_steps: usize,
    np: usize,
) -> Result<Record> {
    let integrator = Integrator::default();
    let mut state = ArmState::at_rest(Vector2::new(start[0], start[1]));
    controller.start_at_rest(&start, &start_torque)?;
    let mut record = Record::default();
    for k in 0..=n_steps {
        let t = k as f64 * TS;
        let y = [state.q[0], state.q[1]];
        let r = table.sample(t);
        let preview = table.preview_rows(0.0, TS, k as u64, np);
        let t0 = Instant::now();
        let step = controller.step_with_preview(&y, &preview)?;
        record.step_seconds.push(t0.elapsed().as_secs_f64());
        record.time.push(t);
        record.estimator_model.push(controller.state().model);
        for j in 0..2 {
            record.q[j].push(y[j]);
            record.r[j].push(r[j]);
            record.tau[j].push(step.u[j]);
        }
        if (0..2).any(|j| (y[j] - r[j]).abs() > DIVERGED_RAD) {
            record.stopped = Some(format!(
                "diverged at t = {t:.2} s (joint error above {DIVERGED_RAD} rad)"
            ));
            break;
        }
        if k < n_steps {
            match integrator.advance(p, &state, Vector2::new(step.u[0], step.u[1]), TS) {
                Ok(s) => state = s,
                Err(e) => {
                    record.stopped = Some(format!("plant stopped at t = {t:.2} s: {e}"));
                    break;
                }
            }
        }
    }
    Ok(record)
}
