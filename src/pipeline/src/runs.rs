//! The arm's two co-simulations, as `twolink-cosim`'s generic ones: the plant alone
//! under excitation channels, optionally held by a joint PD (an output-feedback
//! stabiliser with gains on q and q̇), and the closed loop plant + MPC FMU.
//! `twolink simulate` and the pipeline's stages describe their runs here.

use std::io::{IsTerminal, Write};
use std::path::Path;
use twolink_cosim::closed_loop::{ClosedLoop, CONTROLLER, PLANT};
use twolink_cosim::identification_experiment::{IdentificationExperiment, Stabiliser};
use twolink_cosim::{Channel, Coupling, Setting, Source, Value};
use twolink_mpc_interface::{Common, Naming, OutputField, Slot, TableValue};

/// The plant FMU's torque inputs, and the outputs an experiment on it records (and a
/// stabiliser reads), in column order.
pub const ARM_INPUTS: [&str; 2] = ["tau1", "tau2"];
pub const ARM_OUTPUTS: [&str; 6] = ["q1", "q2", "dq1", "dq2", "x_tip", "y_tip"];

/// The MPC FMU's outputs in the pipeline: the arm's joint angles (its inputs are the
/// arm's torques, [`ARM_INPUTS`]).
pub const MPC_OUTPUTS: [&str; 2] = ["q1", "q2"];

/// The name of the arm's MPC FMU's variable in `slot` (the table's naming rule for the
/// arm's signals).
pub fn mpc_variable(slot: Slot) -> String {
    Naming::for_signals(
        &MPC_OUTPUTS.map(String::from),
        &ARM_INPUTS.map(String::from),
    )
    .variable(slot, &MPC_OUTPUTS, &ARM_INPUTS)
    .expect("the pipeline's slots name the arm's two outputs and two inputs")
}

/// Table values as settings of the arm's MPC FMU, by name.
pub fn mpc_fmu_settings(values: Vec<(Slot, TableValue)>) -> Vec<(String, Setting)> {
    values
        .into_iter()
        .map(|(slot, value)| {
            let value = match value {
                TableValue::Real(v) => Value::Real(v),
                TableValue::Integer(v) => Value::Integer(v),
                TableValue::Boolean(v) => Value::Boolean(v),
                TableValue::String(v) => Value::String(v),
            };
            (mpc_variable(slot), Setting::Value(value))
        })
        .collect()
}

/// MPC FMU outputs left out of every CSV: the solve time is wall-clock, it would make
/// the CSVs irreproducible.
pub const UNRECORDED: [&str; 1] = [Common::SolveTime.name()];

/// A joint-space PD law around `q_op`, `τ_j = τ_exc,j + Kp_j (q_op,j − q_j) − Kd_j q̇_j`,
/// as an output feedback on [`ARM_OUTPUTS`] (gains on q_j and q̇_j, none on the tip).
pub fn joint_pd(q_op: [f64; 2], kp: [f64; 2], kd: [f64; 2]) -> Stabiliser {
    let gain = (0..2)
        .map(|j| {
            let mut row = vec![0.0; ARM_OUTPUTS.len()];
            row[j] = kp[j];
            row[2 + j] = kd[j];
            row
        })
        .collect();
    Stabiliser {
        gain,
        // At rest at q_op; the tip's values are multiplied by zero gains.
        output_operating_point: Some(vec![q_op[0], q_op[1], 0.0, 0.0, 0.0, 0.0]),
    }
}

/// The plant-alone experiment: `τ_j[k]` = channel `j` of the seeded excitation (plus
/// the stabiliser's feedback), columns `tau1,tau2,q1,q2,dq1,dq2,x_tip,y_tip`.
/// `settings` are the plant's parameters and start values.
pub fn plant_experiment(
    settings: Vec<(String, Setting)>,
    channels: [Channel; 2],
    stabiliser: Option<Stabiliser>,
    seed: u64,
) -> IdentificationExperiment {
    IdentificationExperiment {
        inputs: ARM_INPUTS.map(String::from).to_vec(),
        outputs: ARM_OUTPUTS.map(String::from).to_vec(),
        channels: channels.to_vec(),
        stabiliser,
        settings,
        seed,
    }
}

/// Closed loop plant + MPC FMU wired by names, the move from q(t_k) applied at t_k
/// ([`Coupling::FeedThrough`]): columns `tau1,tau2,q1,q2,dq1,dq2,x_tip,y_tip,q1_ref,
/// q2_ref` and the MPC's diagnostics (e.g. QP status) but [`UNRECORDED`]. `references`:
/// sources of `q1_ref`, `q2_ref`; `None`: the MPC's own (start values or its table).
pub fn mpc_loop<'a>(
    plant_fmu: &'a Path,
    mpc_fmu: &'a Path,
    plant_settings: &[(String, Setting)],
    mpc_settings: &[(String, Setting)],
    references: Option<[Source; 2]>,
) -> ClosedLoop<'a> {
    let settings = plant_settings
        .iter()
        .map(|(n, v)| (PLANT.to_string(), n.clone(), v.clone()))
        .chain(
            mpc_settings
                .iter()
                .map(|(n, v)| (CONTROLLER.to_string(), n.clone(), v.clone())),
        )
        .collect();
    ClosedLoop {
        plant: plant_fmu,
        controller: mpc_fmu,
        connections: Vec::new(),
        settings,
        references: references
            .into_iter()
            .flat_map(|r| {
                // The MPC FMU's references, in the order of the joints.
                (0..2)
                    .map(|j| mpc_variable(Slot::Output(j, OutputField::Ref)))
                    .zip(r)
            })
            .collect(),
        unrecorded: UNRECORDED.map(String::from).to_vec(),
        coupling: Coupling::FeedThrough,
    }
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
