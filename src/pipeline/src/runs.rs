//! The two co-simulations every run is made of: the plant alone under given torques
//! (optionally PD-stabilised), and the closed loop plant + MPC, both on the
//! `twolink-cosim` master. `twolink simulate` and the pipeline's stages call these.

use crate::design::Stabilizer;
use anyhow::Result;
use std::io::{IsTerminal, Write};
use std::path::Path;
use twolink_cosim::{CoSimulation, Experiment, Fmu, RowSink, Setting, Source, Trajectory};

/// Plant-alone experiment: `τ_j[k] = torque[j][k] (− PD)`, recorded columns
/// `tau1,tau2,q1,q2,dq1,dq2,x_tip,y_tip`. `settings` are the plant's parameters and start values.
pub fn plant_experiment(
    plant_fmu: &Path,
    settings: &[(String, Setting)],
    torque: [Vec<f64>; 2],
    stabilizer: Option<Stabilizer>,
    experiment: &Experiment,
    progress: impl FnMut(usize, usize),
) -> Result<Trajectory> {
    let sim = plant_cosimulation(plant_fmu, settings, torque, stabilizer)?;
    Ok(sim.run(experiment, progress)?.trajectory)
}

/// As [`plant_experiment`], the rows streamed to `sink` (e.g. a CSV file) instead of
/// collected: memory does not grow with the number of steps.
pub fn plant_experiment_into(
    plant_fmu: &Path,
    settings: &[(String, Setting)],
    torque: [Vec<f64>; 2],
    stabilizer: Option<Stabilizer>,
    experiment: &Experiment,
    sink: &mut dyn RowSink,
    progress: impl FnMut(usize, usize),
) -> Result<()> {
    let sim = plant_cosimulation(plant_fmu, settings, torque, stabilizer)?;
    sim.run_into(experiment, sink, progress)?;
    Ok(())
}

/// The plant-alone co-simulation of [`plant_experiment`], ready to run.
fn plant_cosimulation(
    plant_fmu: &Path,
    settings: &[(String, Setting)],
    torque: [Vec<f64>; 2],
    stabilizer: Option<Stabilizer>,
) -> Result<CoSimulation> {
    let fmu = Fmu::load(plant_fmu)?;
    let mut plant = fmu.instantiate("plant", false)?;
    plant.apply(settings)?;
    let mut sim = CoSimulation::new();
    sim.add_instance(plant)?;
    let [t1, t2] = torque;
    for (j, samples) in [t1, t2].into_iter().enumerate() {
        let target = format!("plant.tau{}", j + 1);
        let source = match stabilizer {
            None => Source::Samples(samples),
            Some(s) => {
                let (q, dq) = (format!("q{}", j + 1), format!("dq{}", j + 1));
                Source::Function(Box::new(move |k, _t, out| {
                    let qj = out.get("plant", &q).unwrap_or(f64::NAN);
                    let dqj = out.get("plant", &dq).unwrap_or(f64::NAN);
                    samples[k] + s.kp[j] * (s.q_op[j] - qj) - s.kd[j] * dqj
                }))
            }
        };
        sim.set_source(&target, source)?;
    }
    for v in ["tau1", "tau2", "q1", "q2", "dq1", "dq2", "x_tip", "y_tip"] {
        sim.record(v, &format!("plant.{v}"))?;
    }
    Ok(sim)
}

/// Closed loop plant + MPC: columns `tau1,tau2,q1,q2,dq1,dq2,x_tip,y_tip,q1_ref,q2_ref`
/// and every other Real or Integer output of the MPC (its diagnostics, e.g. QP status)
/// under its own name, read with the move on the same row — except `solve_time`
/// (wall-clock, it would make CSVs irreproducible).
pub fn closed_loop(
    plant_fmu: &Path,
    mpc_fmu: &Path,
    plant_settings: &[(String, Setting)],
    mpc_settings: &[(String, Setting)],
    references: [Option<Source>; 2],
    experiment: &Experiment,
    progress: impl FnMut(usize, usize),
) -> Result<Trajectory> {
    let sim =
        closed_loop_cosimulation(plant_fmu, mpc_fmu, plant_settings, mpc_settings, references)?;
    Ok(sim.run(experiment, progress)?.trajectory)
}

/// As [`closed_loop`], the rows streamed to `sink` (e.g. a CSV file) instead of
/// collected: memory does not grow with the number of steps.
#[allow(clippy::too_many_arguments)]
pub fn closed_loop_into(
    plant_fmu: &Path,
    mpc_fmu: &Path,
    plant_settings: &[(String, Setting)],
    mpc_settings: &[(String, Setting)],
    references: [Option<Source>; 2],
    experiment: &Experiment,
    sink: &mut dyn RowSink,
    progress: impl FnMut(usize, usize),
) -> Result<()> {
    let sim =
        closed_loop_cosimulation(plant_fmu, mpc_fmu, plant_settings, mpc_settings, references)?;
    sim.run_into(experiment, sink, progress)?;
    Ok(())
}

/// The closed-loop co-simulation of [`closed_loop`], ready to run.
fn closed_loop_cosimulation(
    plant_fmu: &Path,
    mpc_fmu: &Path,
    plant_settings: &[(String, Setting)],
    mpc_settings: &[(String, Setting)],
    references: [Option<Source>; 2],
) -> Result<CoSimulation> {
    let mpc_import = Fmu::load(mpc_fmu)?;
    let plant_import = Fmu::load(plant_fmu)?;
    let mut mpc = mpc_import.instantiate("mpc", false)?;
    mpc.apply(mpc_settings)?;
    let mut plant = plant_import.instantiate("plant", false)?;
    plant.apply(plant_settings)?;
    let diagnostics: Vec<String> = mpc
        .model_description()
        .with_causality(twolink_cosim::Causality::Output)
        .filter(|v| {
            // solve_time is wall-clock: excluded so that CSVs are reproducible bit for bit.
            matches!(
                v.var_type,
                twolink_cosim::VarType::Real | twolink_cosim::VarType::Integer
            ) && !["tau1", "tau2", "solve_time"].contains(&v.name.as_str())
        })
        .map(|v| v.name.clone())
        .collect();
    let mut sim = CoSimulation::new();
    sim.add_instance(mpc)?; // visited first: its move from q(t_k) reaches the plant at t_k
    sim.add_instance(plant)?;
    sim.connect("plant.q1", "mpc.q1_meas")?;
    sim.connect("plant.q2", "mpc.q2_meas")?;
    sim.connect("mpc.tau1", "plant.tau1")?;
    sim.connect("mpc.tau2", "plant.tau2")?;
    for (input, source) in ["mpc.q1_ref", "mpc.q2_ref"].into_iter().zip(references) {
        if let Some(source) = source {
            sim.set_source(input, source)?;
        }
    }
    for v in ["tau1", "tau2", "q1", "q2", "dq1", "dq2", "x_tip", "y_tip"] {
        sim.record(v, &format!("plant.{v}"))?;
    }
    sim.record("q1_ref", "mpc.q1_ref")?;
    sim.record("q2_ref", "mpc.q2_ref")?;
    for d in &diagnostics {
        // Read at the point, after the MPC's inputs are set: the move on the same row.
        sim.record(d, &format!("mpc.{d}"))?;
    }
    Ok(sim)
}

/// A terminal progress line, redrawn at most 50 times per run.
pub fn progress_printer(label: &str) -> impl FnMut(usize, usize) + '_ {
    // On a terminal: one line redrawn every 2 %; in a log: one line when done.
    let interactive = std::io::stderr().is_terminal();
    let mut last = usize::MAX;
    move |k, n| {
        let pct = (k * 100).checked_div(n).unwrap_or(100);
        if interactive && pct / 2 != last {
            last = pct / 2;
            eprint!("\r  {label}: {pct:3}% ({k}/{n} steps)");
            if k == n {
                eprintln!();
            }
            let _ = std::io::stderr().flush();
        } else if !interactive && k == n {
            eprintln!("  {label}: {n} steps");
        }
    }
}
