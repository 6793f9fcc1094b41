//! `twolink experiment`: an identification experiment on any Co-Simulation FMU
//! (`twolink_cosim::identification_experiment`): the named inputs excited around an
//! operating point (PRBS, multisine, random steps, seeded), optionally closed by an
//! output-feedback stabiliser `u = u_op + e + K (y_op − y)`; writes fmpy's CSV (`time`,
//! the inputs as applied, the outputs), which `twolink identify` reads.

use crate::cli::excitation_args::{ExcitationArgs, ExcitationKind};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use twolink_cosim::identification_experiment::{IdentificationExperiment, Stabiliser};
use twolink_cosim::{read_model_description, write_csv, Channel, Experiment};
use twolink_pipeline::runs::progress_printer;

#[derive(clap::Args)]
#[command(after_help = format!("Names of --inputs and --outputs: {}.", crate::cli::NAME_LIST_HELP))]
pub struct Args {
    /// The Co-Simulation FMU to excite [default: the twolink_plant this twolink carries]
    #[arg(long)]
    pub fmu: Option<PathBuf>,
    /// Real inputs to excite (names: see below)
    #[arg(long, required = true)]
    pub inputs: Vec<String>,
    /// Real outputs to record (names: see below)
    #[arg(long, required = true)]
    pub outputs: Vec<String>,
    /// Output CSV (fmpy format)
    #[arg(long, short)]
    pub out: PathBuf,
    #[command(flatten)]
    pub shape: ExcitationArgs,
    /// Excitation amplitude per input (one value: the same for all)
    #[arg(long, value_delimiter = ',')]
    pub amplitude: Vec<f64>,
    /// Operating point of the inputs, u_op [default: their start values, else 0]
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub input_op: Option<Vec<f64>>,
    /// Operating point of the outputs for the stabiliser, y_op [default: their values at the start]
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub output_op: Option<Vec<f64>>,
    /// Stabiliser gain K of u = u_op + e + K (y_op − y): one value per input (diagonal,
    /// inputs = outputs) or inputs × outputs values row by row
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub feedback_gain: Option<Vec<f64>>,
    /// Set a parameter or start value of the FMU: NAME=VALUE, repeatable
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// Start time (s) [default: the FMU's DefaultExperiment, else 0]
    #[arg(long)]
    pub start: Option<f64>,
    /// Communication step h (s) [default: the FMU's DefaultExperiment stepSize]
    #[arg(long)]
    pub step: Option<f64>,
    /// Duration (s), a whole number of steps [default: the FMU's DefaultExperiment]
    #[arg(long)]
    pub duration: Option<f64>,
}

/// One value per item: `values` as given, or one value repeated.
fn per_item(values: &[f64], n: usize, what: &str) -> Result<Vec<f64>> {
    match values.len() {
        1 => Ok(vec![values[0]; n]),
        len if len == n => Ok(values.to_vec()),
        len => bail!("{what} needs 1 or {n} values, got {len}"),
    }
}

/// The gain matrix from `--feedback-gain`: diagonal or row-major full.
fn gain_matrix(values: &[f64], nu: usize, ny: usize) -> Result<Vec<Vec<f64>>> {
    if nu == ny && values.len() == nu {
        return Ok((0..nu)
            .map(|i| {
                (0..ny)
                    .map(|j| if i == j { values[i] } else { 0.0 })
                    .collect()
            })
            .collect());
    }
    if values.len() == nu * ny {
        return Ok(values.chunks(ny).map(<[f64]>::to_vec).collect());
    }
    bail!(
        "--feedback-gain needs {} (inputs × outputs, row by row){} values, got {}",
        nu * ny,
        if nu == ny {
            format!(" or {nu} (diagonal)")
        } else {
            String::new()
        },
        values.len()
    )
}

/// Number of steps of `duration` at `step`, which must divide it, at most
/// [`twolink_cosim::MAX_STEPS`] (checked before anything is allocated).
fn steps_in(duration: f64, step: f64) -> Result<usize> {
    let short = twolink_files::short;
    if !(step.is_finite() && step > 0.0 && duration.is_finite() && duration > 0.0) {
        bail!(
            "--step {} and --duration {} must be finite and > 0",
            short(step),
            short(duration)
        );
    }
    let n = (duration / step).round();
    if n > twolink_cosim::MAX_STEPS as f64 {
        bail!(
            "--duration {} / --step {} = {} steps: at most {} communication steps per run \
             (a longer step, or a shorter experiment)",
            short(duration),
            short(step),
            short(n),
            twolink_cosim::MAX_STEPS
        );
    }
    if (n * step - duration).abs() > 1e-9 * duration.max(1.0) {
        bail!(
            "the duration {} s is not a whole number of steps of {} s",
            short(duration),
            short(step)
        );
    }
    Ok(n as usize)
}

pub fn run(mut args: Args) -> Result<()> {
    args.inputs = crate::cli::name_list(&args.inputs);
    args.outputs = crate::cli::name_list(&args.outputs);
    let fmu = twolink_bundle::fmu_file(&twolink_bundle::PLANT, "--fmu", args.fmu.as_deref())?;
    // The file rules, before any work: the FMU a regular file, the CSV not the FMU.
    twolink_files::declare_input("--fmu", &fmu)?;
    twolink_files::declare_output("--out", &args.out)?;
    for (flag, values) in [
        ("--amplitude", Some(&args.amplitude)),
        ("--input-op", args.input_op.as_ref()),
        ("--output-op", args.output_op.as_ref()),
        ("--feedback-gain", args.feedback_gain.as_ref()),
    ] {
        if let Some(v) = values {
            crate::cli::finite(flag, v)?;
        }
    }
    let md = read_model_description(&fmu)?;
    let nu = args.inputs.len();
    let default = md.default_experiment;
    let start = args.start.or(default.start_time).unwrap_or(0.0);
    let step = args
        .step
        .or(default.step_size)
        .context("the FMU's modelDescription.xml has no DefaultExperiment stepSize: give --step")?;
    let duration = match (args.duration, default.stop_time) {
        (Some(d), _) => d,
        (None, Some(stop)) => stop - start,
        (None, None) => bail!("the FMU has no DefaultExperiment stopTime: give --duration"),
    };
    let experiment = Experiment {
        start_time: start,
        step_size: step,
        n_steps: steps_in(duration, step)?,
        tolerance: None,
    };
    experiment
        .check()
        .map_err(|e| anyhow::anyhow!("--start/--step/--duration: {e}"))?;
    let u_op = match &args.input_op {
        Some(v) => per_item(v, nu, "--input-op")?,
        // The start values of the inputs (names are checked when the experiment runs).
        None => args
            .inputs
            .iter()
            .map(|name| {
                md.variable(name)
                    .and_then(|v| v.start.as_deref())
                    .and_then(|s| s.trim().parse().ok())
                    .unwrap_or(0.0)
            })
            .collect(),
    };
    let amplitude = if args.shape.excitation == ExcitationKind::Zero {
        vec![0.0; nu]
    } else if args.amplitude.is_empty() {
        bail!("give --amplitude (one value, or one per input)");
    } else {
        per_item(&args.amplitude, nu, "--amplitude")?
    };
    let channels = u_op
        .iter()
        .zip(&amplitude)
        .map(|(&offset, &a)| Channel {
            offset,
            signal: args.shape.signal(a),
        })
        .collect();
    let stabiliser = match (&args.feedback_gain, &args.output_op) {
        (Some(k), y_op) => Some(Stabiliser {
            gain: gain_matrix(k, nu, args.outputs.len())?,
            output_operating_point: y_op.clone(),
        }),
        (None, Some(_)) => bail!("--output-op is the stabiliser's: give --feedback-gain too"),
        (None, None) => None,
    };
    let settings = args
        .set
        .iter()
        .map(|s| {
            twolink_fmi_schema::names::split_assignment(s)
                .map(|(n, v)| (n, v.to_string()))
                .with_context(|| format!("--set {s:?}: expected NAME=VALUE"))
        })
        .collect::<Result<Vec<_>>>()?;
    let design = IdentificationExperiment {
        inputs: args.inputs.clone(),
        outputs: args.outputs.clone(),
        channels,
        stabiliser,
        settings,
        seed: args.shape.seed,
    };
    eprintln!(
        "experiment on {} ({:?} excitation of {}, seed {}{})",
        fmu.label(),
        args.shape.excitation,
        args.inputs.join(","),
        args.shape.seed,
        if design.stabiliser.is_some() {
            ", output feedback"
        } else {
            ""
        }
    );
    let trajectory = design.run(&fmu, &experiment, progress_printer("experiment"))?;
    write_csv(&args.out, &trajectory)?;
    eprintln!("wrote {} ({} rows)", args.out.display(), trajectory.len());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gains_and_per_item_values() {
        assert_eq!(
            gain_matrix(&[2.0, 3.0], 2, 2).unwrap(),
            [[2.0, 0.0], [0.0, 3.0]]
        );
        assert_eq!(
            gain_matrix(&[1.0, 2.0, 3.0, 4.0], 2, 2).unwrap(),
            [[1.0, 2.0], [3.0, 4.0]]
        );
        assert_eq!(gain_matrix(&[1.0, 2.0], 1, 2).unwrap(), [[1.0, 2.0]]);
        let e = gain_matrix(&[1.0, 2.0, 3.0], 2, 2).unwrap_err().to_string();
        assert!(
            e.contains("4 (inputs × outputs") && e.contains("or 2 (diagonal)"),
            "{e}"
        );
        assert_eq!(per_item(&[5.0], 3, "x").unwrap(), [5.0; 3]);
        assert!(per_item(&[1.0, 2.0], 3, "x").is_err());
        assert_eq!(steps_in(10.0, 0.05).unwrap(), 200);
        assert!(steps_in(1.0, 0.3).is_err());
    }
}
