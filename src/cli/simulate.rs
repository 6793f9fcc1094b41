//! `twolink simulate`: co-simulate the plant FMU alone under a seeded excitation, or the
//! closed loop plant + MPC FMU, with the `twolink-cosim` master; write fmpy-style CSV.
//!
//! Plant alone (no `--mpc`): the torque is `offset + excitation`, the offset by default
//! the holding torque G(q_op) at `--operating-point` (default q*, also the initial pose), and
//! optionally a joint-space PD stabiliser around q_op (`--stabilize kp1,kp2,kd1,kd2`):
//! `τ = G(q_op) + e(t) + Kp (q_op − q) − Kd q̇`, which keeps the arm near an operating
//! point that is not open-loop stable (see `twolink paper` for why).
//!
//! Closed loop (`--mpc`, any plant and controller pair: `twolink_cosim::closed_loop`):
//! wired by names or `--connect`; with the default coupling, at every communication
//! point the controller gets the plant's outputs at t_k and its move (direct
//! feed-through) is read and given to the plant before both step, so the plant applies
//! over `[t_k, t_k + h)` the move computed from the measurement at `t_k`. The
//! controller's references (its Real inputs no connection drives; the arm's MPC:
//! `q1_ref`, `q2_ref`) keep their start values, or are constants (`--reference`, or
//! `--operating-point`, which also sets the plant's initial pose `q1_0`, `q2_0`) or a CSV
//! (`--reference-csv` with a `time` column and one per reference, linearly interpolated).
//!
//! Rows are streamed to `--out` (a `.partial` sibling renamed when the run ends; removed
//! if it fails), so memory does not grow with the trajectory; `--steps` is at most
//! [`MAX_STEPS`] and `--lines` at most `twolink_cosim::excitation::MULTISINE_LINES_MAX`.

use crate::cli::excitation_args::ExcitationArgs;
use crate::cli::pair::{self, CouplingArg};
use crate::cli::{finite, protect_setting_files, within, FMU_LOOKUP_HELP};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use twolink_arm::nalgebra::Vector2;
use twolink_arm::ArmParams;
use twolink_bundle::{fmu_file, PLANT};
use twolink_cosim::closed_loop::{self, ClosedLoop, CONTROLLER, PLANT as PLANT_INSTANCE};
use twolink_cosim::{Causality, Channel, CsvFileSink, Experiment, Setting, Source};
use twolink_pipeline::references::reference_from_csv;
use twolink_pipeline::runs::{joint_pd, plant_experiment, progress_printer, UNRECORDED};

#[derive(clap::Args)]
#[command(after_help = FMU_LOOKUP_HELP)]
pub struct Args {
    /// Plant FMU [default: see below]
    #[arg(long)]
    pub plant: Option<PathBuf>,
    /// MPC FMU: simulate the closed loop plant + MPC when given
    #[arg(long)]
    pub mpc: Option<PathBuf>,
    /// Output CSV (fmpy format)
    #[arg(long, short)]
    pub out: PathBuf,
    /// Start time (s)
    #[arg(long, default_value_t = 0.0)]
    pub start: f64,
    /// Communication step h (s)
    #[arg(long, default_value_t = 0.05)]
    pub step: f64,
    /// Number of communication steps (the CSV has steps + 1 rows), at most 10000000
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
    /// Set a parameter or start value: INSTANCE.NAME=VALUE (instances: plant, mpc), repeatable
    #[arg(long = "set", value_name = "INSTANCE.NAME=VALUE")]
    pub set: Vec<String>,
    /// Operating pose q1,q2 (rad). Plant alone: the torque offset G(q_op) and the initial
    /// pose [default: q* = -1.5707963267948966,1.5707963267948966]. Closed loop: the
    /// initial pose and the references [default: the FMUs' own defaults]
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub operating_point: Option<Vec<f64>>,
    #[command(flatten)]
    pub shape: ExcitationArgs,
    /// Plant alone: excitation amplitude per joint (N.m)
    #[arg(long, value_delimiter = ',', default_value = "40,10")]
    pub amplitude: Vec<f64>,
    /// Plant alone: torque offset per joint (N.m) [default: G(operating point)]
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub offset: Option<Vec<f64>>,
    /// Plant alone: PD stabiliser around the operating point, kp1,kp2,kd1,kd2
    #[arg(long, value_delimiter = ',')]
    pub stabilize: Option<Vec<f64>>,
    /// Closed loop: constant references, one per reference of the controller (the arm's
    /// MPC: q1_ref,q2_ref) [default: operating point]
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub reference: Option<Vec<f64>>,
    /// Closed loop: reference CSV with columns time and the controller's references (the
    /// arm's MPC: time,q1_ref,q2_ref)
    #[arg(long)]
    pub reference_csv: Option<PathBuf>,
    /// Closed loop: connection A.output=B.input (instances: plant, mpc), repeatable;
    /// replaces the wiring by names (plant output y → mpc input y_meas, mpc output u →
    /// plant input u)
    #[arg(long = "connect", value_name = "A.x=B.y")]
    pub connect: Vec<String>,
    /// Closed loop: how connections pass values
    #[arg(long, value_enum, default_value_t = CouplingArg::FeedThrough)]
    pub coupling: CouplingArg,
}

/// `INSTANCE.NAME=VALUE` settings, split at the first `=` outside brackets and quotes
/// (a name may hold one, `'a=b'`; one holding a comma or `=` may also be double-quoted or
/// escaped, see [`twolink_fmi_schema::names::split_assignment`]).
pub fn parse_settings(items: &[String]) -> Result<Vec<(String, String, String)>> {
    items
        .iter()
        .map(|s| {
            let (lhs, value) = twolink_fmi_schema::names::split_assignment(s)
                .with_context(|| format!("--set {s:?}: expected INSTANCE.NAME=VALUE"))?;
            let (inst, name) = lhs
                .split_once('.')
                .with_context(|| format!("--set {s:?}: expected INSTANCE.NAME=VALUE"))?;
            if inst != "plant" && inst != "mpc" {
                bail!("--set {s:?}: unknown instance `{inst}` (plant or mpc)");
            }
            Ok((inst.to_string(), name.to_string(), value.to_string()))
        })
        .collect()
}

/// The arm parameters the plant FMU will run with: Table 1 defaults with the plant
/// settings applied (only names of [`ArmParams`] matter; others are ignored here).
pub fn plant_params(settings: &[(String, String, String)]) -> Result<ArmParams> {
    let mut json = serde_json::to_value(ArmParams::default())?;
    let map = json
        .as_object_mut()
        .context("ArmParams serialises to an object")?;
    for (inst, name, value) in settings {
        if inst == "plant" && map.contains_key(name) {
            let v: f64 = value
                .trim()
                .parse()
                .with_context(|| format!("--set plant.{name}={value}: not a number"))?;
            if !v.is_finite() {
                // (JSON has no NaN: serde would report "invalid type: null".)
                bail!("--set plant.{name}={value}: not a finite number");
            }
            map.insert(name.clone(), serde_json::json!(v));
        }
    }
    Ok(serde_json::from_value(json)?)
}

fn two(v: &[f64], what: &str) -> Result<[f64; 2]> {
    match v {
        [a, b] => Ok([*a, *b]),
        _ => bail!("{what} needs two comma-separated values, got {}", v.len()),
    }
}

/// Most communication steps one run may have (`twolink_cosim::MAX_STEPS`, 10⁷: at
/// h = 0.01 s, 28 hours of simulated time and a CSV of about 1.5 GB). Rows are streamed
/// to the CSV as they are computed, so the trajectory takes no memory; what does grow
/// with the steps is the torque excitation (plant alone) or the reference CSV's samples
/// (closed loop), generated for every step up front: 16 bytes per step, 160 MB at this
/// limit.
pub const MAX_STEPS: usize = twolink_cosim::MAX_STEPS;

/// Joint references and operating points (rad): within two turns either way.
pub const ANGLE_MAX_ABS: f64 = 4.0 * std::f64::consts::PI;

pub fn run(args: Args) -> Result<()> {
    if args.steps > MAX_STEPS {
        bail!(
            "--steps {}: at most {MAX_STEPS} communication steps per run (split a longer \
             experiment into runs)",
            args.steps
        );
    }
    let plant_fmu = fmu_file(&PLANT, "--plant", args.plant.as_deref())?;
    // The file rules, before any work: inputs regular files, the output none of them.
    twolink_files::declare_input("--plant", &plant_fmu)?;
    if let Some(mpc) = &args.mpc {
        twolink_files::declare_input("--mpc", mpc)?;
    }
    if let Some(csv) = &args.reference_csv {
        twolink_files::declare_input("--reference-csv", csv)?;
    }
    for (flag, values) in [
        ("--reference", &args.reference),
        ("--operating-point", &args.operating_point),
    ] {
        if let Some(v) = values {
            within(flag, v, ANGLE_MAX_ABS, "rad: two turns either way")?;
        }
    }
    for (flag, values) in [
        ("--amplitude", Some(&args.amplitude)),
        ("--offset", args.offset.as_ref()),
        ("--stabilize", args.stabilize.as_ref()),
    ] {
        if let Some(v) = values {
            finite(flag, v)?;
        }
    }
    let experiment = Experiment {
        start_time: args.start,
        step_size: args.step,
        n_steps: args.steps,
        tolerance: None,
    };
    let settings = parse_settings(&args.set)?;
    protect_setting_files(&settings);
    twolink_files::declare_output("--out", &args.out)?;
    experiment
        .check()
        .map_err(|e| anyhow::anyhow!("--start/--step/--steps: {e}"))?;
    let given_op = args
        .operating_point
        .as_deref()
        .map(|v| two(v, "--operating-point"))
        .transpose()?;
    // The plant alone is excited around q* unless told otherwise; the closed loop keeps
    // the FMUs' defaults (a working pair) unless an operating point is given.
    let q_op = given_op.unwrap_or([-std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2]);
    let mut plant_settings: Vec<(String, Setting)> = Vec::new();
    if given_op.is_some() || args.mpc.is_none() {
        // The initial pose is the operating point; explicit settings win (set later).
        for (name, q) in ["q1_0", "q2_0"].into_iter().zip(q_op) {
            plant_settings.push((name.into(), Setting::Value(twolink_cosim::Value::Real(q))));
        }
    }
    let mut mpc_settings = Vec::new();
    for (inst, name, value) in &settings {
        let setting = (name.clone(), Setting::Text(value.clone()));
        if inst == "plant" {
            plant_settings.push(setting);
        } else {
            mpc_settings.push(setting);
        }
    }
    // Created before the run (an unwritable --out fails at once); removed if the run fails.
    let mut sink = CsvFileSink::create(&args.out)?;
    if let Some(mpc) = &args.mpc {
        let connections = pair::connections(&args.connect)?;
        let references = pair::references(&plant_fmu, mpc, &connections)?;
        let sources: Vec<Source> = match (&args.reference_csv, &args.reference, given_op) {
            (Some(_), Some(_), _) => bail!("give --reference or --reference-csv, not both"),
            (Some(path), None, _) => {
                let names: Vec<&str> = references.iter().map(String::as_str).collect();
                reference_from_csv(path, &names, &experiment)?
                    .into_iter()
                    .map(Source::Samples)
                    .collect()
            }
            (None, Some(r), _) => per_reference(r, &references, "--reference")?,
            (None, None, Some(op)) => per_reference(&op, &references, "--operating-point")?,
            (None, None, None) => Vec::new(), // the controller's own references
        };
        let loop_settings = plant_settings
            .into_iter()
            .map(|(name, value)| (PLANT_INSTANCE.to_string(), name, value))
            .chain(
                mpc_settings
                    .into_iter()
                    .map(|(name, value)| (CONTROLLER.to_string(), name, value)),
            )
            .collect();
        eprintln!("closed loop {} + {}", plant_fmu.label(), mpc.display());
        let closed_loop = ClosedLoop {
            plant: &plant_fmu,
            controller: mpc,
            connections,
            settings: loop_settings,
            references: references.into_iter().zip(sources).collect(),
            unrecorded: UNRECORDED.map(String::from).to_vec(),
            coupling: args.coupling.into(),
        };
        closed_loop::run_into(
            closed_loop,
            &experiment,
            &mut sink,
            progress_printer("co-simulation"),
        )?;
    } else {
        if !mpc_settings.is_empty() {
            bail!("mpc.* settings given without --mpc");
        }
        let params = plant_params(&settings)?;
        // Not validated here: the FMU checks its parameters and says why (in its log).
        let offset = match &args.offset {
            Some(o) => two(o, "--offset")?,
            None => {
                let g = params.gravity(&Vector2::new(q_op[0], q_op[1]));
                [g[0], g[1]]
            }
        };
        let amp = two(&args.amplitude, "--amplitude")?;
        let channels = [0, 1].map(|j| Channel {
            offset: offset[j],
            signal: args.shape.signal(amp[j]),
        });
        let stabiliser = match &args.stabilize {
            None => None,
            Some(v) => match v.as_slice() {
                [kp1, kp2, kd1, kd2] => Some(joint_pd(q_op, [*kp1, *kp2], [*kd1, *kd2])),
                _ => bail!("--stabilize needs kp1,kp2,kd1,kd2"),
            },
        };
        let mut plant_alone =
            plant_experiment(plant_settings, channels, stabiliser, args.shape.seed);
        // The arm's signals by the plant's names: `tau[1]` of an FMI 3.0 plant for `tau1`.
        let md = twolink_cosim::read_model_description(&plant_fmu)?;
        for (names, causality) in [
            (&mut plant_alone.inputs, Causality::Input),
            (&mut plant_alone.outputs, Causality::Output),
        ] {
            for name in names.iter_mut() {
                if let Some(own) = closed_loop::plant_variable(&md, causality, name) {
                    *name = own.to_string();
                }
            }
        }
        // Said once the run is done: a bad excitation is refused by the run itself, and
        // its error is then the only line.
        plant_alone.run_into(
            &plant_fmu,
            &experiment,
            &mut sink,
            progress_printer("co-simulation"),
        )?;
        eprintln!(
            "plant {} under {:?} excitation (seed {})",
            plant_fmu.label(),
            args.shape.excitation,
            args.shape.seed
        );
    }
    let rows = sink.finish()?;
    eprintln!("wrote {} ({rows} rows)", args.out.display());
    Ok(())
}

/// Constant sources for the controller's references from `values` of `flag`, one per
/// reference.
fn per_reference(values: &[f64], references: &[String], flag: &str) -> Result<Vec<Source>> {
    if values.len() != references.len() {
        bail!(
            "{flag} needs one value per reference of the controller ({}), got {}",
            references.join(", "),
            values.len()
        );
    }
    Ok(values.iter().map(|&v| Source::Constant(v)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn settings_and_params() {
        let s = parse_settings(&[
            "plant.m1=60".into(),
            "mpc.Np=50".into(),
            "plant.q1_0=-1".into(),
        ])
        .unwrap();
        assert_eq!(s[1], ("mpc".into(), "Np".into(), "50".into()));
        let p = plant_params(&s).unwrap();
        assert_eq!(p.m1, 60.0);
        assert_eq!(p.m2, ArmParams::default().m2);
        assert!(parse_settings(&["x.m1=1".into()]).is_err());
        // A NaN parameter is named as such.
        for bad in ["nan", "inf", "-inf"] {
            let s = parse_settings(&[format!("plant.m2={bad}")]).unwrap();
            let e = plant_params(&s).unwrap_err().to_string();
            assert_eq!(e, format!("--set plant.m2={bad}: not a finite number"));
        }
        let s = parse_settings(&["plant.m2=heavy".into()]).unwrap();
        let e = plant_params(&s).unwrap_err().to_string();
        assert_eq!(e, "--set plant.m2=heavy: not a number");
        assert!(parse_settings(&["plant.m1".into()]).is_err());
        // Holding torque at the paper's set-point: g·m2·lc2 at both joints (docs/paper.md).
        let g = ArmParams::default().gravity(&Vector2::new(-FRAC_PI_2, FRAC_PI_2));
        assert!((g[0] - 9.81 * 150.0 * 0.8).abs() < 1e-9 && (g[1] - 1177.2).abs() < 1e-9);
    }
}
