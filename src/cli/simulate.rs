//! `twolink simulate`: co-simulate the plant FMU alone under a seeded excitation, or the
//! closed loop plant + MPC FMU, with the `twolink-cosim` master; write fmpy-style CSV.
//!
//! Plant alone (no `--mpc`): the torque is `offset + excitation`, the offset by default
//! the holding torque G(q_op) at `--operating-point` (default q*, also the initial pose), and
//! optionally a joint-space PD stabiliser around q_op (`--stabilize kp1,kp2,kd1,kd2`):
//! `τ = G(q_op) + e(t) + Kp (q_op − q) − Kd q̇`, which keeps the arm near an operating
//! point that is not open-loop stable (see `twolink paper` for why).
//!
//! Closed loop (`--mpc`): at every communication point the MPC gets q(t_k) and its move
//! (direct feed-through) is read and given to the plant before both step, so the plant
//! applies over `[t_k, t_k + h)` the move computed from the measurement at `t_k`.
//! References are the MPC's defaults, constants (`--reference`, or `--operating-point`,
//! which also sets the plant's initial pose) or a CSV (`--reference-csv` with columns
//! `time,q1_ref,q2_ref`, linearly interpolated); with none of these both FMUs run at
//! their defaults.

use anyhow::{bail, Context, Result};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use twolink_arm::nalgebra::Vector2;
use twolink_arm::ArmParams;
use twolink_cosim::{
    excitation, write_csv, Channel, CoSimulation, Experiment, Fmu, Signal, Source, Trajectory,
};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExcitationKind {
    Zero,
    Prbs,
    Multisine,
    Steps,
}

#[derive(clap::Args)]
pub struct Args {
    /// Plant FMU [default: <target>/fmu/twolink_plant.fmu]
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
    /// Number of communication steps (the CSV has steps + 1 rows)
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
    /// Plant alone: excitation shape
    #[arg(long, value_enum, default_value_t = ExcitationKind::Prbs)]
    pub excitation: ExcitationKind,
    /// Plant alone: excitation amplitude per joint (N.m)
    #[arg(long, value_delimiter = ',', default_value = "40,10")]
    pub amplitude: Vec<f64>,
    /// Plant alone: torque offset per joint (N.m) [default: G(operating point)]
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub offset: Option<Vec<f64>>,
    /// PRBS clock (samples per bit)
    #[arg(long, default_value_t = 10)]
    pub clock: usize,
    /// Random steps: samples per level
    #[arg(long, default_value_t = 40)]
    pub hold: usize,
    /// Multisine: lowest frequency (Hz)
    #[arg(long, default_value_t = 0.02)]
    pub f_min: f64,
    /// Multisine: highest frequency (Hz), below Nyquist
    #[arg(long, default_value_t = 2.0)]
    pub f_max: f64,
    /// Multisine: number of lines (rounded to whole periods of the run, merged if equal)
    #[arg(long, default_value_t = 40)]
    pub lines: usize,
    /// Seed of the excitation (same seed ⇒ byte-identical CSV)
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Plant alone: PD stabiliser around the operating point, kp1,kp2,kd1,kd2
    #[arg(long, value_delimiter = ',')]
    pub stabilize: Option<Vec<f64>>,
    /// Closed loop: constant references q1_ref,q2_ref (rad) [default: operating point]
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub reference: Option<Vec<f64>>,
    /// Closed loop: reference CSV with columns time,q1_ref,q2_ref
    #[arg(long)]
    pub reference_csv: Option<PathBuf>,
}

/// `INSTANCE.NAME=VALUE` settings, split.
pub fn parse_settings(items: &[String]) -> Result<Vec<(String, String, String)>> {
    items
        .iter()
        .map(|s| {
            let (lhs, value) = s
                .split_once('=')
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
                .with_context(|| format!("plant.{name} = {value:?} is not a number"))?;
            map.insert(name.clone(), serde_json::json!(v));
        }
    }
    Ok(serde_json::from_value(json)?)
}

/// A joint-space PD law around `q_op`, for [`plant_experiment`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stabilizer {
    pub q_op: [f64; 2],
    pub kp: [f64; 2],
    pub kd: [f64; 2],
}

/// Plant-alone experiment: `τ_j[k] = torque[j][k] (− PD)`, recorded columns
/// `tau1,tau2,q1,q2,dq1,dq2,x_tip,y_tip`. `settings` are `(name, value)` for the plant.
pub fn plant_experiment(
    plant_fmu: &Path,
    settings: &[(String, String)],
    torque: [Vec<f64>; 2],
    stabilizer: Option<Stabilizer>,
    experiment: &Experiment,
    progress: impl FnMut(usize, usize),
) -> Result<Trajectory> {
    let fmu = Fmu::load(plant_fmu)?;
    let mut plant = fmu.instantiate("plant", false)?;
    for (name, value) in settings {
        plant.set_from_str(name, value)?;
    }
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
    Ok(sim.run(experiment, progress)?.trajectory)
}

/// Closed loop plant + MPC: columns `tau1,tau2,q1,q2,dq1,dq2,x_tip,y_tip,q1_ref,q2_ref`
/// and every other Real or Integer output of the MPC (its diagnostics, e.g. QP status)
/// under its own name, read with the move on the same row — except `solve_time`
/// (wall-clock, it would make CSVs irreproducible).
pub fn closed_loop(
    plant_fmu: &Path,
    mpc_fmu: &Path,
    plant_settings: &[(String, String)],
    mpc_settings: &[(String, String)],
    references: [Option<Source>; 2],
    experiment: &Experiment,
    progress: impl FnMut(usize, usize),
) -> Result<Trajectory> {
    let mpc_import = Fmu::load(mpc_fmu)?;
    let plant_import = Fmu::load(plant_fmu)?;
    let mut mpc = mpc_import.instantiate("mpc", false)?;
    for (name, value) in mpc_settings {
        mpc.set_from_str(name, value)?;
    }
    let mut plant = plant_import.instantiate("plant", false)?;
    for (name, value) in plant_settings {
        plant.set_from_str(name, value)?;
    }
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
    Ok(sim.run(experiment, progress)?.trajectory)
}

/// Samples of a `time,q1_ref,q2_ref` CSV at `t_k = t0 + k·h`, linear interpolation,
/// held constant outside the file's time range.
fn reference_from_csv(path: &Path, experiment: &Experiment) -> Result<[Vec<f64>; 2]> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .with_context(|| format!("{} is empty", path.display()))?
        .split(',')
        .map(|s| s.trim().trim_matches('"').to_string())
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no column `{name}`", path.display()))
    };
    let (ct, c1, c2) = (col("time")?, col("q1_ref")?, col("q2_ref")?);
    let mut rows: Vec<[f64; 3]> = Vec::new();
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        let get = |c: usize| -> Result<f64> {
            f.get(c)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .with_context(|| {
                    format!(
                        "{}: line {}: column {c} is not a finite number",
                        path.display(),
                        i + 2
                    )
                })
        };
        rows.push([get(ct)?, get(c1)?, get(c2)?]);
    }
    if rows.is_empty() {
        bail!("{}: no data rows", path.display());
    }
    if rows.windows(2).any(|w| w[1][0] <= w[0][0]) {
        bail!("{}: time must increase strictly", path.display());
    }
    let at = |t: f64, j: usize| -> f64 {
        let i = rows.partition_point(|r| r[0] <= t);
        if i == 0 {
            rows[0][j]
        } else if i == rows.len() {
            rows[rows.len() - 1][j]
        } else {
            let (a, b) = (rows[i - 1], rows[i]);
            a[j] + (b[j] - a[j]) * (t - a[0]) / (b[0] - a[0])
        }
    };
    let n = experiment.n_steps + 1;
    Ok([
        (0..n).map(|k| at(experiment.time(k), 1)).collect(),
        (0..n).map(|k| at(experiment.time(k), 2)).collect(),
    ])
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

fn two(v: &[f64], what: &str) -> Result<[f64; 2]> {
    match v {
        [a, b] => Ok([*a, *b]),
        _ => bail!("{what} needs two comma-separated values, got {}", v.len()),
    }
}

pub fn run(args: Args) -> Result<()> {
    let plant_fmu = args
        .plant
        .clone()
        .unwrap_or_else(|| crate::cli::package::default_fmu_path("twolink_plant"));
    let experiment = Experiment {
        start_time: args.start,
        step_size: args.step,
        n_steps: args.steps,
        tolerance: None,
    };
    let settings = parse_settings(&args.set)?;
    let given_op = args
        .operating_point
        .as_deref()
        .map(|v| two(v, "--operating-point"))
        .transpose()?;
    // The plant alone is excited around q* unless told otherwise; the closed loop keeps
    // the FMUs' defaults (a working pair) unless an operating point is given.
    let q_op = given_op.unwrap_or([-std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2]);
    let mut plant_settings: Vec<(String, String)> = Vec::new();
    if given_op.is_some() || args.mpc.is_none() {
        // The initial pose is the operating point; explicit settings win (set later).
        plant_settings.push(("q1_0".into(), format!("{:?}", q_op[0])));
        plant_settings.push(("q2_0".into(), format!("{:?}", q_op[1])));
    }
    let mut mpc_settings = Vec::new();
    for (inst, name, value) in &settings {
        if inst == "plant" {
            plant_settings.push((name.clone(), value.clone()));
        } else {
            mpc_settings.push((name.clone(), value.clone()));
        }
    }
    let trajectory = if let Some(mpc) = &args.mpc {
        let refs = match (&args.reference_csv, &args.reference) {
            (Some(_), Some(_)) => bail!("give --reference or --reference-csv, not both"),
            (Some(path), None) => {
                let [a, b] = reference_from_csv(path, &experiment)?;
                [Some(Source::Samples(a)), Some(Source::Samples(b))]
            }
            (None, Some(r)) => {
                let r = two(r, "--reference")?;
                [Some(Source::Constant(r[0])), Some(Source::Constant(r[1]))]
            }
            (None, None) => match given_op {
                Some(r) => [Some(Source::Constant(r[0])), Some(Source::Constant(r[1]))],
                None => [None, None], // the MPC's default references
            },
        };
        eprintln!("closed loop {} + {}", plant_fmu.display(), mpc.display());
        closed_loop(
            &plant_fmu,
            mpc,
            &plant_settings,
            &mpc_settings,
            refs,
            &experiment,
            progress_printer("co-simulation"),
        )?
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
        let signal = |a: f64| match args.excitation {
            ExcitationKind::Zero => Signal::Zero,
            ExcitationKind::Prbs => Signal::Prbs {
                amplitude: a,
                clock: args.clock,
            },
            ExcitationKind::Steps => Signal::Steps {
                amplitude: a,
                hold: args.hold,
            },
            ExcitationKind::Multisine => Signal::Multisine {
                amplitude: a,
                f_min: args.f_min,
                f_max: args.f_max,
                lines: args.lines,
            },
        };
        let channels = [
            Channel {
                offset: offset[0],
                signal: signal(amp[0]),
            },
            Channel {
                offset: offset[1],
                signal: signal(amp[1]),
            },
        ];
        let mut torque = excitation::generate(&channels, args.steps + 1, args.step, args.seed)?;
        let t2 = torque.pop().context("two channels")?;
        let t1 = torque.pop().context("two channels")?;
        let stabilizer = match &args.stabilize {
            None => None,
            Some(v) => match v.as_slice() {
                [kp1, kp2, kd1, kd2] => Some(Stabilizer {
                    q_op,
                    kp: [*kp1, *kp2],
                    kd: [*kd1, *kd2],
                }),
                _ => bail!("--stabilize needs kp1,kp2,kd1,kd2"),
            },
        };
        eprintln!(
            "plant {} under {:?} excitation (seed {})",
            plant_fmu.display(),
            args.excitation,
            args.seed
        );
        plant_experiment(
            &plant_fmu,
            &plant_settings,
            [t1, t2],
            stabilizer,
            &experiment,
            progress_printer("co-simulation"),
        )?
    };
    write_csv(&args.out, &trajectory)?;
    eprintln!("wrote {} ({} rows)", args.out.display(), trajectory.len());
    Ok(())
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
        assert!(parse_settings(&["plant.m1".into()]).is_err());
        // Holding torque at the paper's set-point: g·m2·lc2 at both joints (docs/paper.md).
        let g = ArmParams::default().gravity(&Vector2::new(-FRAC_PI_2, FRAC_PI_2));
        assert!((g[0] - 9.81 * 150.0 * 0.8).abs() < 1e-9 && (g[1] - 1177.2).abs() < 1e-9);
    }

    #[test]
    fn reference_csv_is_interpolated_and_held() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.csv");
        std::fs::write(&p, "\"time\",\"q1_ref\",\"q2_ref\"\n0,0,1\n1,1,3\n").unwrap();
        let e = Experiment {
            start_time: 0.0,
            step_size: 0.25,
            n_steps: 6,
            tolerance: None,
        };
        let [a, b] = reference_from_csv(&p, &e).unwrap();
        assert_eq!(a, [0.0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.0]);
        assert_eq!(b, [1.0, 1.5, 2.0, 2.5, 3.0, 3.0, 3.0]);
    }
}
