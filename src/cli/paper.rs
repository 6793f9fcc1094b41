//! `twolink paper --out DIR`: the paper's pipeline end to end.
//!
//! 1. **Identification experiment** on the plant FMU (Table 1 arm, viscous joint
//!    damping b = (200, 100) N·m·s/rad) at the MPC set-point q* = (−π/2, π/2) — link 1
//!    hanging, link 2 horizontal — sampled at the controller's Ts = 0.05 s (the MPC
//!    requires model ts = Ts), `--samples` rows (paper: 20,001, i.e. 1000 s). Design
//!    and why:
//!    * *Operating torque* τ* = G(q*) = (1177.2, 1177.2) N·m (g·m2·lc2 at both joints,
//!      docs/paper.md): the data are centred where the controller works.
//!    * *Stabilised experiment.* q* cannot be excited open loop: joint 2 has zero gravity
//!      stiffness there (∂G₂/∂q₂ = −g·m2·lc2·sin(q1+q2) = 0, link 2 at the top of its
//!      gravity-torque curve), and under τ*₂ any deviation of q1+q2 lowers the gravity
//!      torque below τ*₂, so link 2 drifts upward and falls over. The experiment closes a
//!      low-gain joint PD around q* (Kp = diag(1000, 500) N·m/rad, Kd = diag(400, 200)
//!      N·m·s/rad), as a servo holding the arm would, and records the *total* applied
//!      torque τ as the input: the data are (τ, q) of the plant itself, and as the
//!      simulation is noise-free the feedback does not bias the subspace estimate
//!      (closed-loop bias comes from noise correlated with future inputs). We tried the
//!      alternative — an open-loop run 0.25 rad below q*, where gravity holds link 2: it
//!      gives ~98 % simulation fits, but a model of a stiff joint 2 that no MPC tuning
//!      could use to hold link 2 at q* (the loop diverged from every start pose).
//!    * *Why damping*: without it the arm's linearisation is undamped (poles on the unit
//!      circle); b is the value of the independent reference data set
//!      (`data/README.md`), a realistic geared joint. Every run uses this plant.
//!    * *Excitation*: seeded clocked PRBS ±50 N·m (joint 1), ±10 N·m (joint 2), one bit
//!      per 4 samples (0.2 s): flat spectrum to ≈ 2.5 Hz, covering the arm's modes and
//!      the closed-loop bandwidth; deviations stay ≈ 0.1 rad, close to linear.
//!    * *Consequence for the fits*: the model of the plant at q* has an integrator
//!      (zero stiffness), so its pure simulation over 500 s drifts and MATLAB's
//!      simulation fit is low even for a model that controls well — reported as is.
//! 2. **Identification** (in process, `twolink-sysid`, MOESP, means removed) at orders
//!    1, 2 and the automatically chosen one; both the paper's split and a disjoint one.
//! 3. **One MPC FMU per model**: a copy of `target/fmu/twolink_mpc.fmu` with the model in
//!    `resources/model.json`; Np = 100, Nu = 5, Ts = 0.05 s, output weights (1, 1),
//!    input weights (0, 0), input-rate weights 0.1 — MATLAB's defaults, acting as in
//!    MATLAB on variables scaled by the spans of the identification data (each model
//!    file records them; the physics model gets the same), MATLAB's default estimator —
//!    torque bounds
//!    [−3000, 3000] N·m and rate bounds ±250 N·m per sample (5 kN·m/s) — about 2.5× the
//!    holding torque, what a geared industrial joint of this size provides. A fourth
//!    controller uses the paper's "original model": the physics linearisation
//!    ([`physics_model`], 0.01 rad below q*, see [`PHYSICS_TILT`] for why not at q*).
//! 4. **Closed loop** on the nonlinear plant FMU, every controller: the set-point q*
//!    from rest at (−π/2, π/2 − 0.3) — link 2 17° below horizontal (from the hanging
//!    pose, 90° away, no model linearised at q* kept the loop stable) — for 15 s, and a
//!    time-varying task: the tip follows a circle of radius 0.15 m through the
//!    set-point's tip position (1, −1) m, period 10 s, twice, converted to joint
//!    references by inverse kinematics (elbow q2 > 0), starting at rest at q*.
//! 5. **Report** `DIR/report.md` with PNG figures (the paper's Figs 2–3: measured vs
//!    simulated per model; Figs 4–7: link angles and joint torques per joint, all
//!    controllers; plus the circle task), the identification and closed-loop metrics
//!    tables and the section "paper vs this implementation", whose verdicts are computed
//!    from the measured numbers.
//!
//! Every CSV is a pure function of `--samples` and `--seed` (seeded excitation, fixed-step
//! master, deterministic FMUs), so re-running gives byte-identical files.

use crate::cli::package::{default_fmu_path, with_resource};
use crate::cli::simulate::{closed_loop, plant_experiment, progress_printer, Stabilizer};
use anyhow::{bail, Context, Result};
use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmParams, Elbow};
use twolink_cosim::{excitation, write_csv, Channel, Experiment, Signal, Source, Trajectory};
use twolink_plot::{Figure, Panel};
use twolink_sysid::{identify, Dataset, Identified, Options, OrderSelection};

#[derive(clap::Args)]
pub struct Args {
    /// Output directory (created)
    #[arg(long)]
    pub out: PathBuf,
    /// Samples of the identification experiment (paper: 20,001)
    #[arg(long, default_value_t = 20_001)]
    pub samples: usize,
    /// Seed of the excitation
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Plant FMU [default: <target>/fmu/twolink_plant.fmu]
    #[arg(long)]
    pub plant: Option<PathBuf>,
    /// MPC FMU to copy per model [default: <target>/fmu/twolink_mpc.fmu]
    #[arg(long)]
    pub mpc: Option<PathBuf>,
}

/// Controller sample time (paper) = sample time of the identification data.
pub const TS: f64 = 0.05;
/// The paper's set-point.
pub const Q_SET: [f64; 2] = [-FRAC_PI_2, FRAC_PI_2];
/// Start pose of the set-point task: link 2 0.3 rad below horizontal, at rest.
pub const Q_START: [f64; 2] = [-FRAC_PI_2, FRAC_PI_2 - 0.3];
/// PD stabiliser of the identification experiment (N·m/rad, N·m·s/rad).
pub const STAB_KP: [f64; 2] = [1000.0, 500.0];
pub const STAB_KD: [f64; 2] = [400.0, 200.0];
/// Input-rate weight of the MPC on scaled torques (MATLAB's default).
pub const RATE_WEIGHT: f64 = 0.1;
/// Viscous joint damping of the plant in every run (N·m·s/rad).
pub const DAMPING: [f64; 2] = [200.0, 100.0];
/// PRBS of the identification experiment: amplitude per joint (N·m), clock (samples).
pub const PRBS_AMPLITUDE: [f64; 2] = [50.0, 10.0];
pub const PRBS_CLOCK: usize = 4;
/// MPC torque bounds (N·m) and rate bounds (N·m per sample).
pub const U_MAX: f64 = 3000.0;
pub const DU_MAX: f64 = 250.0;
/// Duration of the set-point and trajectory runs (s).
pub const SETPOINT_SECONDS: f64 = 15.0;
pub const TRAJECTORY_SECONDS: f64 = 20.0;
/// Task-space circle: radius (m) and period (s).
pub const CIRCLE_RADIUS: f64 = 0.15;
pub const CIRCLE_PERIOD: f64 = 10.0;

/// Parameters of every MPC FMU instance in the pipeline (FMU variable names).
pub fn mpc_parameters() -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = vec![
        ("Np".into(), "100".into()),
        ("Nu".into(), "5".into()),
        ("Ts".into(), format!("{TS:?}")),
    ];
    for j in 1..=2 {
        v.push((format!("wy{j}"), "1.0".into()));
        v.push((format!("wu{j}"), "0.0".into()));
        v.push((format!("wdu{j}"), format!("{RATE_WEIGHT:?}")));
        v.push((format!("tau{j}_min"), format!("{:?}", -U_MAX)));
        v.push((format!("tau{j}_max"), format!("{U_MAX:?}")));
        v.push((format!("dtau{j}_max"), format!("{DU_MAX:?}")));
    }
    v
}

/// The paper's identification figures (docs/paper.md).
const PAPER_FIT: [(usize, &str, &str, &str); 2] = [
    (1, "85.08", "5.915e-4", "9.671e-23"),
    (2, "96.34", "4.614e-5", "−3.561e-28 (sic)"),
];

struct ModelRun {
    label: String,
    id: Identified,
    json: PathBuf,
}

/// One MPC FMU of the pipeline: its model's label and file, and the FMU.
struct Controller {
    label: String,
    /// Short description for the report, e.g. "identified, order 4".
    what: String,
    fmu: PathBuf,
}

/// Where the physics model is linearised: `PHYSICS_TILT` rad below q* on joint 2. At q*
/// itself joint 2 has zero stiffness, the linearisation has a pole exactly at z = 1, and
/// with MATLAB's default output-disturbance integrators the estimator model is not
/// detectable (the MPC FMU rejects it, as MATLAB warns); 0.01 rad below, the joint-2
/// stiffness is g·m2·lc2·sin 0.01 = 11.8 N·m/rad and the model is usable.
pub const PHYSICS_TILT: f64 = 0.01;

/// The paper's "original model": the arm's linearisation (eq. 24–30 corrected, with the
/// plant's damping) at q_lin = (−π/2, π/2 − `PHYSICS_TILT`), discretised with a
/// zero-order hold at `TS`: `[A_d B_d; 0 I] = exp([A B; 0 0]·Ts)` (exact for
/// piecewise-constant torque), output q = the first two states, offsets u0 = G(q_lin),
/// y0 = q_lin.
pub fn physics_model(params: &ArmParams) -> Result<twolink_lti::StateSpaceModel> {
    use twolink_arm::nalgebra::DMatrix;
    let q_lin = [Q_SET[0], Q_SET[1] - PHYSICS_TILT];
    let q = Vector2::new(q_lin[0], q_lin[1]);
    let (a, b) = params.linearise(&q);
    let mut m = DMatrix::zeros(6, 6);
    for i in 0..4 {
        for j in 0..4 {
            m[(i, j)] = a[(i, j)] * TS;
        }
        for j in 0..2 {
            m[(i, 4 + j)] = b[(i, j)] * TS;
        }
    }
    let phi = m.exp();
    let ad = phi.view((0, 0), (4, 4)).into_owned();
    let bd = phi.view((0, 4), (4, 2)).into_owned();
    let c = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
    let mut model = twolink_lti::StateSpaceModel::new(TS, ad, bd, c, DMatrix::zeros(2, 2))?;
    let g = params.gravity(&q);
    model.u0 = twolink_arm::nalgebra::DVector::from_column_slice(&[g[0], g[1]]);
    model.y0 = twolink_arm::nalgebra::DVector::from_column_slice(&q_lin);
    model.inputs = vec!["tau1".into(), "tau2".into()];
    model.outputs = vec!["q1".into(), "q2".into()];
    model.provenance = Some(serde_json::json!({
        "tool": "twolink paper",
        "method": "zero-order-hold discretisation of the arm's linearisation",
        "linearisation_point": q_lin,
        "damping": [params.b1, params.b2],
    }));
    Ok(model)
}

/// Per joint metrics of one closed-loop run.
#[derive(Debug, Clone, Copy, Default)]
pub struct JointMetrics {
    /// Time after which |e| stays within 2 % of the step (set-point task), s; NaN when
    /// it never settles.
    pub settling_time: f64,
    /// Overshoot beyond the reference in the direction of the step, % of the step.
    pub overshoot_percent: f64,
    /// |mean error| over the last second, rad.
    pub steady_state_error: f64,
    /// RMS of the tracking error over the run, rad.
    pub rms_error: f64,
    /// max |τ|, N·m.
    pub peak_torque: f64,
    /// max |τ − G(q*)|, N·m (the paper's torque peaks are deviations).
    pub peak_torque_deviation: f64,
}

/// Metrics of joint `j` in a closed-loop trajectory (columns q<j>, q<j>_ref, tau<j>).
pub fn joint_metrics(tr: &Trajectory, j: usize, holding: f64) -> Result<JointMetrics> {
    let col = |n: String| {
        tr.column(&n)
            .map(<[f64]>::to_vec)
            .with_context(|| format!("closed-loop trajectory lacks column {n}"))
    };
    let q = col(format!("q{j}"))?;
    let r = col(format!("q{j}_ref"))?;
    let tau = col(format!("tau{j}"))?;
    let t = &tr.time;
    let n = q.len();
    let e: Vec<f64> = q.iter().zip(&r).map(|(q, r)| r - q).collect();
    let step = r[n - 1] - q[0];
    let band = (0.02 * step.abs()).max(1e-3);
    let settling_time = match e.iter().rposition(|e| e.abs() > band) {
        None => 0.0,
        Some(i) if i + 1 < n => t[i + 1] - t[0],
        Some(_) => f64::NAN,
    };
    let overshoot_percent = if step.abs() > 1e-9 {
        let worst = q
            .iter()
            .zip(&r)
            .map(|(q, r)| (q - r) * step.signum())
            .fold(0.0f64, f64::max);
        100.0 * worst / step.abs()
    } else {
        0.0
    };
    let last = ((1.0 / (t[1] - t[0])).round() as usize).clamp(1, n);
    let steady_state_error = (e[n - last..].iter().sum::<f64>() / last as f64).abs();
    let rms_error = (e.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
    let peak_torque = tau.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let peak_torque_deviation = tau.iter().fold(0.0f64, |a, v| a.max((v - holding).abs()));
    Ok(JointMetrics {
        settling_time,
        overshoot_percent,
        steady_state_error,
        rms_error,
        peak_torque,
        peak_torque_deviation,
    })
}

/// Joint references of the circle task: tip on a circle of radius `CIRCLE_RADIUS`
/// through the tip position of q*, centred `CIRCLE_RADIUS` to its left, by inverse
/// kinematics with the elbow of q* (q2 > 0).
pub fn circle_references(p: &ArmParams, experiment: &Experiment) -> Result<[Vec<f64>; 2]> {
    let (x0, y0) = p.tip_position(&Vector2::new(Q_SET[0], Q_SET[1]));
    let (cx, cy) = (x0 - CIRCLE_RADIUS, y0);
    let mut r1 = Vec::with_capacity(experiment.n_steps + 1);
    let mut r2 = Vec::with_capacity(experiment.n_steps + 1);
    for k in 0..=experiment.n_steps {
        let phi = 2.0 * PI * (experiment.time(k) - experiment.start_time) / CIRCLE_PERIOD;
        let (x, y) = (
            cx + CIRCLE_RADIUS * phi.cos(),
            cy + CIRCLE_RADIUS * phi.sin(),
        );
        let (q1, q2) = p.inverse_kinematics(x, y, Elbow::Positive)?;
        r1.push(q1);
        r2.push(q2);
    }
    Ok([r1, r2])
}

fn f(v: f64, digits: usize) -> String {
    if v.is_nan() {
        "not settled".into()
    } else {
        format!("{v:.digits$}")
    }
}

fn save(fig: &Figure, path: &Path) -> Result<()> {
    fig.save_png(path)
        .with_context(|| format!("cannot write figure {}", path.display()))
}

fn series(tr: &Trajectory, name: &str) -> Result<Vec<f64>> {
    tr.column(name)
        .map(<[f64]>::to_vec)
        .with_context(|| format!("trajectory lacks column {name}"))
}

/// Link angles vs reference. With `window`, the y axis is the reference's range widened
/// by that many radians (runs that leave it are clipped, so a diverging loop does not
/// flatten the others).
fn angle_figure(
    title: &str,
    runs: &[(&str, &Trajectory)],
    window: Option<f64>,
    path: &Path,
) -> Result<()> {
    let mut fig = Figure::new(1100, 700).with_title(title);
    for j in 1..=2 {
        let mut panel = Panel::new(
            &format!("link {j} angle"),
            "time (s)",
            &format!("q{j} (rad)"),
        );
        for (label, tr) in runs {
            panel = panel.line(
                &format!("q{j} {label}"),
                &tr.time,
                &series(tr, &format!("q{j}"))?,
            );
        }
        if let Some((_, tr)) = runs.first() {
            let r = series(tr, &format!("q{j}_ref"))?;
            if let Some(w) = window {
                let lo = r.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                panel = panel.y_range(lo - w, hi + w);
            }
            panel = panel.dashed("reference", &tr.time, &r);
        }
        fig.push(panel);
    }
    save(&fig, path)
}

/// One panel: `column` of every run (and the first run's `reference`), the y axis
/// clipped to the reference's range ± 0.5 rad for angles, or to `y_window` otherwise,
/// so that a diverging loop does not flatten the others.
fn joint_figure(
    title: &str,
    runs: &[(&str, &Trajectory)],
    column: &str,
    reference: Option<&str>,
    y_window: Option<(f64, f64)>,
    path: &Path,
) -> Result<()> {
    let unit = if reference.is_some() { "rad" } else { "N.m" };
    let mut fig = Figure::new(1100, 450).with_title(title);
    let mut panel = Panel::new(column, "time (s)", &format!("{column} ({unit})"));
    for (label, tr) in runs {
        panel = panel.line(label, &tr.time, &series(tr, column)?);
    }
    if let (Some(r), Some((_, tr))) = (reference, runs.first()) {
        let r = series(tr, r)?;
        let lo = r.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        panel = panel
            .y_range(lo - 0.5, hi + 0.5)
            .dashed("reference", &tr.time, &r);
    } else if let Some((lo, hi)) = y_window {
        panel = panel.y_range(lo, hi);
    }
    fig.push(panel);
    save(&fig, path)
}

fn torque_figure(title: &str, runs: &[(&str, &Trajectory)], path: &Path) -> Result<()> {
    let mut fig = Figure::new(1100, 700).with_title(title);
    for j in 1..=2 {
        let mut panel = Panel::new(
            &format!("joint {j} torque"),
            "time (s)",
            &format!("tau{j} (N.m)"),
        );
        for (label, tr) in runs {
            panel = panel.line(
                &format!("tau{j} {label}"),
                &tr.time,
                &series(tr, &format!("tau{j}"))?,
            );
        }
        fig.push(panel);
    }
    save(&fig, path)
}

fn step(label: &str) {
    eprintln!("==> {label}");
}

pub fn run(args: Args) -> Result<()> {
    let started = Instant::now();
    let out = &args.out;
    if args.samples < 200 {
        bail!(
            "--samples {} is too few for identification (≥ 200)",
            args.samples
        );
    }
    std::fs::create_dir_all(out.join("fmu"))
        .with_context(|| format!("cannot create {}", out.display()))?;
    if args.plant.is_none() || args.mpc.is_none() {
        // The default FMUs are (re)built from this source tree, so the report always
        // describes the code it came with (a no-op build when nothing changed).
        eprintln!("==> 0/5 packaging the FMUs");
        crate::cli::package::run(crate::cli::package::Args {
            fmu: vec!["plant".into(), "mpc".into()],
            out_dir: None,
            no_build: false,
            update_model_description: false,
        })?;
    }
    let plant_fmu = args
        .plant
        .clone()
        .unwrap_or_else(|| default_fmu_path("twolink_plant"));
    let mpc_fmu = args
        .mpc
        .clone()
        .unwrap_or_else(|| default_fmu_path("twolink_mpc"));
    let require = |p: &Path| -> Result<()> {
        if !p.is_file() {
            bail!(
                "{} not found: run `cargo run --release -- package` first",
                p.display()
            );
        }
        Ok(())
    };
    require(&plant_fmu)?;
    let params = ArmParams::default();
    let holding = params.gravity(&Vector2::new(Q_SET[0], Q_SET[1]));
    let q_id = Q_SET;
    let prbs = PRBS_AMPLITUDE;
    let id_holding = holding;
    let plant_common = vec![
        ("b1".to_string(), format!("{:?}", DAMPING[0])),
        ("b2".to_string(), format!("{:?}", DAMPING[1])),
    ];

    // 1. Identification experiment.
    step(&format!(
        "1/5 identification experiment: {} samples at Ts = {TS} s around q* = (−π/2, π/2), seed {}",
        args.samples, args.seed
    ));
    let exp_id = Experiment {
        start_time: 0.0,
        step_size: TS,
        n_steps: args.samples - 1,
        tolerance: None,
    };
    let channels = [
        Channel {
            offset: id_holding[0],
            signal: Signal::Prbs {
                amplitude: prbs[0],
                clock: PRBS_CLOCK,
            },
        },
        Channel {
            offset: id_holding[1],
            signal: Signal::Prbs {
                amplitude: prbs[1],
                clock: PRBS_CLOCK,
            },
        },
    ];
    let mut torque = excitation::generate(&channels, args.samples, TS, args.seed)?;
    let t2 = torque.pop().context("channel 2")?;
    let t1 = torque.pop().context("channel 1")?;
    let pose = |q: [f64; 2]| {
        let mut v = plant_common.clone();
        v.push(("q1_0".to_string(), format!("{:?}", q[0])));
        v.push(("q2_0".to_string(), format!("{:?}", q[1])));
        v
    };
    let id_traj = plant_experiment(
        &plant_fmu,
        &pose(q_id),
        [t1, t2],
        Some(Stabilizer {
            q_op: q_id,
            kp: STAB_KP,
            kd: STAB_KD,
        }),
        &exp_id,
        progress_printer("plant"),
    )?;
    let id_csv = out.join("identification.csv");
    write_csv(&id_csv, &id_traj)?;
    let dev = |name: &str, c: f64| -> Result<f64> {
        Ok(series(&id_traj, name)?
            .iter()
            .fold(0.0f64, |a, v| a.max((v - c).abs())))
    };
    let (dq1, dq2) = (dev("q1", q_id[0])?, dev("q2", q_id[1])?);
    let (dt1, dt2) = (dev("tau1", id_holding[0])?, dev("tau2", id_holding[1])?);
    eprintln!(
        "  wrote {} (max |q − q*| = {dq1:.4}, {dq2:.4} rad)",
        id_csv.display()
    );

    // 2. Identification.
    step("2/5 identification: orders 1, 2 and auto (MOESP, means removed)");
    let data = Dataset::from_csv(&id_csv, &["tau1", "tau2"], &["q1", "q2"])?;
    let mut models: Vec<ModelRun> = Vec::new();
    for (label, order) in [
        ("order1", OrderSelection::Fixed(1)),
        ("order2", OrderSelection::Fixed(2)),
        ("auto", OrderSelection::default()),
    ] {
        let opts = Options {
            order,
            ..Options::default()
        };
        let id = identify(&data, &opts)
            .with_context(|| format!("identification of the {label} model"))?;
        let json = out.join(format!("model_{label}.json"));
        id.model.save(&json)?;
        let fig = out.join(format!("fig_identification_{label}.png"));
        twolink_sysid::write_validation_plot(&id, &data, &fig)?;
        eprintln!(
            "  {label}: order {}, fit {:.2} / {:.2} % (paper split), {:.2} s",
            id.run.order.order,
            id.run.validation_metrics.fit_percent[0],
            id.run.validation_metrics.fit_percent[1],
            id.run.seconds
        );
        models.push(ModelRun {
            label: label.to_string(),
            id,
            json,
        });
    }

    // 3. One MPC FMU per model.
    step("3/5 MPC FMUs (one per model)");
    require(&mpc_fmu)?;
    let mut physics_params = params;
    physics_params.b1 = DAMPING[0];
    physics_params.b2 = DAMPING[1];
    let physics_json = out.join("model_physics.json");
    // The same scale factors as the identified models: the spans of the experiment.
    let identified = &models.last().context("no identified model")?.id.model;
    let spans = (
        identified
            .input_span
            .clone()
            .context("identification data without input spans")?,
        identified
            .output_span
            .clone()
            .context("identification data without output spans")?,
    );
    let mut physics = physics_model(&physics_params)?;
    physics.input_span = Some(spans.0.clone());
    physics.output_span = Some(spans.1.clone());
    physics.save(&physics_json)?;
    let mut controllers = Vec::new();
    let sources = std::iter::once((
        "physics".to_string(),
        "physics linearisation 0.01 rad below q*, ZOH-discretised (the paper's original model; at q* itself the linearisation has a pole at z = 1 that makes the default disturbance estimator undetectable)".to_string(),
        physics_json,
    ))
    .chain(models.iter().map(|m| {
        (
            m.label.clone(),
            format!("identified, order {}", m.id.run.order.order),
            m.json.clone(),
        )
    }));
    for (label, what, json) in sources {
        let bytes =
            std::fs::read(&json).with_context(|| format!("cannot read {}", json.display()))?;
        let fmu = out.join("fmu").join(format!("twolink_mpc_{label}.fmu"));
        with_resource(&mpc_fmu, &fmu, "model.json", &bytes)?;
        eprintln!("  wrote {}", fmu.display());
        controllers.push(Controller { label, what, fmu });
    }
    let mpc_settings = mpc_parameters();

    // 4. Closed loop.
    step("4/5 closed loop on the nonlinear plant FMU");
    let exp_sp = Experiment {
        start_time: 0.0,
        step_size: TS,
        n_steps: (SETPOINT_SECONDS / TS).round() as usize,
        tolerance: None,
    };
    let exp_tr = Experiment {
        start_time: 0.0,
        step_size: TS,
        n_steps: (TRAJECTORY_SECONDS / TS).round() as usize,
        tolerance: None,
    };
    let [c1, c2] = circle_references(&params, &exp_tr)?;
    let mut setpoint_runs = Vec::new();
    let mut trajectory_runs = Vec::new();
    for m in &controllers {
        let tr = closed_loop(
            &plant_fmu,
            &m.fmu,
            &pose(Q_START),
            &mpc_settings,
            [
                Some(Source::Constant(Q_SET[0])),
                Some(Source::Constant(Q_SET[1])),
            ],
            &exp_sp,
            progress_printer(&format!("set-point, {}", m.label)),
        )?;
        write_csv(
            &out.join(format!("closed_loop_setpoint_{}.csv", m.label)),
            &tr,
        )?;
        setpoint_runs.push(tr);
        let tr = closed_loop(
            &plant_fmu,
            &m.fmu,
            &pose(Q_SET),
            &mpc_settings,
            [
                Some(Source::Samples(c1.clone())),
                Some(Source::Samples(c2.clone())),
            ],
            &exp_tr,
            progress_printer(&format!("circle, {}", m.label)),
        )?;
        write_csv(
            &out.join(format!("closed_loop_circle_{}.csv", m.label)),
            &tr,
        )?;
        trajectory_runs.push(tr);
    }

    // 5. Figures and report.
    step("5/5 figures and report");
    let mut figures: Vec<(String, String)> = Vec::new();
    let labels: Vec<String> = controllers.iter().map(|m| m.label.clone()).collect();
    let sp_runs: Vec<(&str, &Trajectory)> = labels
        .iter()
        .map(String::as_str)
        .zip(setpoint_runs.iter())
        .collect();
    // The paper's Figs 4–7: per joint, every controller against the reference.
    for (fig, caption, column, reference) in [
        (
            "fig4_link1_angle.png",
            "Fig. 4 equivalent: link 1 angle, set-point q1 = −π/2",
            "q1",
            Some("q1_ref"),
        ),
        (
            "fig5_link2_angle.png",
            "Fig. 5 equivalent: link 2 angle, set-point q2 = π/2",
            "q2",
            Some("q2_ref"),
        ),
        (
            "fig6_joint1_torque.png",
            "Fig. 6 equivalent: joint 1 torque (G(q*) ± 800 N.m shown)",
            "tau1",
            None,
        ),
        (
            "fig7_joint2_torque.png",
            "Fig. 7 equivalent: joint 2 torque (G(q*) ± 800 N.m shown)",
            "tau2",
            None,
        ),
    ] {
        // Torques: the holding torque ± 800 N·m (loops on their ±3000 N·m bounds clipped).
        let j = usize::from(column.ends_with('2'));
        let window = Some((holding[j] - 800.0, holding[j] + 800.0));
        joint_figure(caption, &sp_runs, column, reference, window, &out.join(fig))?;
        figures.push((caption.to_string(), fig.to_string()));
    }
    let tr_runs: Vec<(&str, &Trajectory)> = labels
        .iter()
        .map(String::as_str)
        .zip(trajectory_runs.iter())
        .collect();
    angle_figure(
        "circle tracking (task space → IK), all controllers",
        &tr_runs,
        Some(0.3),
        &out.join("fig_circle_angles.png"),
    )?;
    figures.push((
        "Link angles vs reference, circle task".into(),
        "fig_circle_angles.png".into(),
    ));
    torque_figure(
        "joint torques, circle task, all controllers",
        &tr_runs,
        &out.join("fig_circle_torques.png"),
    )?;
    figures.push((
        "Joint torques, circle task".into(),
        "fig_circle_torques.png".into(),
    ));
    {
        let mut fig = Figure::new(800, 800).with_title("circle task: tip path (x, y)");
        let mut panel = Panel::new("tip path", "x (m)", "y (m)");
        for (label, tr) in &tr_runs {
            panel = panel.line(label, &series(tr, "x_tip")?, &series(tr, "y_tip")?);
        }
        let (x0, y0) = params.tip_position(&Vector2::new(Q_SET[0], Q_SET[1]));
        let phi: Vec<f64> = (0..=200).map(|i| 2.0 * PI * i as f64 / 200.0).collect();
        let xs: Vec<f64> = phi
            .iter()
            .map(|p| x0 - CIRCLE_RADIUS + CIRCLE_RADIUS * p.cos())
            .collect();
        let ys: Vec<f64> = phi.iter().map(|p| y0 + CIRCLE_RADIUS * p.sin()).collect();
        // Zoom on the circle: a diverging loop would otherwise fill the plot.
        fig.push(
            panel
                .dashed("reference", &xs, &ys)
                .x_range(x0 - 2.0 * CIRCLE_RADIUS - 0.2, x0 + 0.2)
                .y_range(y0 - CIRCLE_RADIUS - 0.2, y0 + CIRCLE_RADIUS + 0.2),
        );
        save(&fig, &out.join("fig_circle_tip.png"))?;
        figures.push(("Tip path, circle task".into(), "fig_circle_tip.png".into()));
    }

    let mut md = String::new();
    let _ = writeln!(md, "# Two-link arm: identification and MPC, reproduced\n");
    let _ = writeln!(
        md,
        "Generated by `twolink paper --out {} --samples {} --seed {}` in {:.1} s. All CSVs are \
         deterministic functions of `--samples` and `--seed`.\n",
        out.display(),
        args.samples,
        args.seed,
        started.elapsed().as_secs_f64()
    );
    let _ = writeln!(md, "## 1. Identification experiment\n");
    let _ = writeln!(
        md,
        "Plant: `twolink_plant.fmu`, Table 1 parameters, g = 9.81, viscous joint damping \
         b = ({}, {}) N·m·s/rad (in every run of this report). {} samples at Ts = {TS} s ({:.0} s), \
         starting at rest at the set-point q* = (−π/2, π/2).\n\n\
         * Operating torque τ* = G(q*) = ({:.1}, {:.1}) N·m.\n\
         * q* cannot be excited open loop: link 2 is horizontal, at the top of its gravity-torque \
         curve, so joint 2 has zero stiffness (∂G₂/∂q₂ = −g·m2·lc2·sin(q1+q2) = 0) and falls away \
         under τ*₂. The experiment closes a low-gain PD around q* (Kp = diag({}, {}) N·m/rad, \
         Kd = diag({}, {}) N·m·s/rad) and records the total applied torque as the input, so the \
         data are (τ, q) of the plant; noise-free data make the feedback harmless to the subspace \
         estimate. (An open-loop run 0.25 rad below q*, where gravity holds link 2, gives ~98 % \
         fits but a model of a stiff joint 2 with which no MPC held q*.)\n\
         * Damping: without it the linearisation is undamped (poles on the unit circle); b is the \
         value of the independent reference data set (`data/README.md`).\n\
         * Excitation: seeded clocked PRBS ±{} N·m (joint 1), ±{} N·m (joint 2) on top of the PD, \
         clock {} samples ({} s), flat spectrum to ≈ {:.1} Hz, covering the arm's modes.\n\
         * Result: max |q − q*| = ({dq1:.4}, {dq2:.4}) rad, max |τ − τ*| = ({dt1:.1}, {dt2:.1}) N·m. \
         Traces: `identification.csv`.\n",
        DAMPING[0],
        DAMPING[1],
        args.samples,
        (args.samples - 1) as f64 * TS,
        holding[0],
        holding[1],
        STAB_KP[0],
        STAB_KP[1],
        STAB_KD[0],
        STAB_KD[1],
        PRBS_AMPLITUDE[0],
        PRBS_AMPLITUDE[1],
        PRBS_CLOCK,
        PRBS_CLOCK as f64 * TS,
        1.0 / (2.0 * PRBS_CLOCK as f64 * TS),
    );
    let _ = writeln!(md, "## 2. Identified models\n");
    let _ = writeln!(
        md,
        "MOESP, means removed, D = 0, horizon automatic. Fit = 100·(1 − ‖y − ŷ‖/‖y − ȳ‖) of the pure \
         simulation (x0 estimated). *Paper split*: estimate on all samples, validate on the second \
         half (overlapping, as the paper); *disjoint*: estimate on the first half, validate on the \
         second.\n"
    );
    let _ = writeln!(
        md,
        "| model | order | horizon | fit q1 / q2 (%) paper split | MSE | FPE | fit q1 / q2 (%) disjoint | paper fit | paper MSE | paper FPE |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for m in &models {
        let r = &m.id.run;
        let v = &r.validation_metrics;
        let other =
            m.id.other
                .as_ref()
                .map(|o| {
                    format!(
                        "{:.2} / {:.2}",
                        o.validation_metrics.fit_percent[0], o.validation_metrics.fit_percent[1]
                    )
                })
                .unwrap_or_else(|| "—".into());
        let paper = PAPER_FIT
            .iter()
            .find(|p| p.0 == r.order.order && m.label != "auto");
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.2} / {:.2} | {:.4e} | {:.4e} | {} | {} | {} | {} |",
            m.label,
            r.order.order,
            r.horizon,
            v.fit_percent[0],
            v.fit_percent[1],
            v.mse,
            v.fpe,
            other,
            paper.map_or("—", |p| p.1),
            paper.map_or("—", |p| p.2),
            paper.map_or("—", |p| p.3),
        );
    }
    let auto = &models[2].id.run;
    let sv: Vec<String> = auto
        .singular_values
        .iter()
        .take(10)
        .map(|s| format!("{s:.4e}"))
        .collect();
    let _ = writeln!(
        md,
        "\nAutomatic order: {} — {}\nSingular values: {}.\n",
        auto.order.order,
        auto.order.reason,
        sv.join(", ")
    );
    for m in &models {
        let _ = writeln!(
            md,
            "![{}{} model: measured vs simulated, validation data](fig_identification_{}.png)\n",
            match m.label.as_str() {
                "order1" => "Fig. 2 equivalent: ",
                "order2" => "Fig. 3 equivalent: ",
                _ => "",
            },
            m.label,
            m.label
        );
    }
    let _ = writeln!(md, "## 3. Controllers\n");
    let _ = writeln!(
        md,
        "One MPC FMU per model (`fmu/twolink_mpc_<model>.fmu`, model in `resources/model.json`): \
         Np = 100, Nu = 5, Ts = 0.05 s, output weights (1, 1), input weights (0, 0), input-rate \
         weights ({RATE_WEIGHT}, {RATE_WEIGHT}) — MATLAB's defaults, on variables scaled as MATLAB \
         scales them (scale factor = the span of each signal in the identification data: \
         {:.1} / {:.1} N·m, {:.4} / {:.4} rad) — |τ| ≤ {U_MAX} N·m, |Δτ| ≤ {DU_MAX} N·m per sample, \
         MATLAB's default estimator (output-disturbance integrators driven by unit white noise \
         through 1/s discretised at Ts, steady-state Kalman filter, all in scaled units).\n",
        spans.0[0],
        spans.0[1],
        spans.1[0],
        spans.1[1]
    );
    for c in &controllers {
        let _ = writeln!(md, "* `{}`: {}", c.label, c.what);
    }
    md.push('\n');
    let _ = writeln!(md, "## 4. Closed loop on the nonlinear plant\n");
    let _ = writeln!(
        md,
        "Co-simulated by the `twolink-cosim` master, h = Ts = 0.05 s, MPC stepped before the plant. \
         **Set-point**: q* = (−π/2, π/2) from rest at (−π/2, π/2 − 0.3) — link 2 17° below \
         horizontal; from the hanging pose (90° away) no model linearised at q* kept the loop \
         stable — {SETPOINT_SECONDS} s. \
         **Circle**: the tip follows a circle of radius {CIRCLE_RADIUS} m through (1, −1) m, period \
         {CIRCLE_PERIOD} s, for {TRAJECTORY_SECONDS} s, joint references by inverse kinematics, from \
         rest at q*.\n\n\
         Settling: |e| stays within 2 % of the step (at least 1e-3 rad). Steady-state error: |mean e| \
         over the last second. Peak torque: max |τ| and max |τ − G(q*)|.\n"
    );
    let _ = writeln!(
        md,
        "| task | model | joint | settling time (s) | overshoot (%) | steady-state error (rad) | RMS error (rad) | peak torque (N·m) | peak deviation from G(q*) (N·m) |\n|---|---|---|---|---|---|---|---|---|"
    );
    let mut all_metrics = Vec::new();
    for (task, runs) in [("set-point", &setpoint_runs), ("circle", &trajectory_runs)] {
        for (m, tr) in controllers.iter().zip(runs.iter()) {
            for j in 1..=2 {
                let jm = joint_metrics(tr, j, holding[j - 1])?;
                let _ = writeln!(
                    md,
                    "| {task} | {} | {j} | {} | {} | {:.3e} | {:.3e} | {:.1} | {:.1} |",
                    m.label,
                    if task == "circle" {
                        "—".to_string()
                    } else {
                        f(jm.settling_time, 2)
                    },
                    if task == "circle" {
                        "—".to_string()
                    } else {
                        f(jm.overshoot_percent, 2)
                    },
                    jm.steady_state_error,
                    jm.rms_error,
                    jm.peak_torque,
                    jm.peak_torque_deviation
                );
                all_metrics.push((task, m.label.clone(), j, jm));
            }
        }
    }
    md.push('\n');
    for (caption, file) in &figures {
        let _ = writeln!(md, "![{caption}]({file})\n");
    }

    let _ = writeln!(md, "## 5. Paper vs this implementation\n");
    let get = |task: &str, label: &str, j: usize| {
        all_metrics
            .iter()
            .find(|(t, l, jj, _)| *t == task && l == label && *jj == j)
            .map(|x| x.3)
            .unwrap_or_default()
    };
    let fit = |k: usize| &models[k].id.run.validation_metrics;
    let sp = |l: &str, j: usize| get("set-point", l, j);
    let ci = |l: &str, j: usize| get("circle", l, j);
    // A model "tracks" when both joints end within the 1e-3 rad.
    let tracks = |l: &str| sp(l, 1).steady_state_error < 1e-3 && sp(l, 2).steady_state_error < 1e-3;
    let verdict = |l: &str| {
        if tracks(l) {
            format!(
                "tracks (steady-state error {:.1e} / {:.1e} rad, q2 settles in {} s)",
                sp(l, 1).steady_state_error,
                sp(l, 2).steady_state_error,
                f(sp(l, 2).settling_time, 2)
            )
        } else if sp(l, 1).steady_state_error < 0.05 && sp(l, 2).steady_state_error < 0.05 {
            format!(
                "approaches q* but is not within 1e-3 rad after {SETPOINT_SECONDS} s (error {:.1e} / {:.1e} rad)",
                sp(l, 1).steady_state_error,
                sp(l, 2).steady_state_error
            )
        } else {
            format!(
                "does not track: the loop leaves q* (final error {:.2} / {:.2} rad)",
                sp(l, 1).steady_state_error,
                sp(l, 2).steady_state_error
            )
        }
    };
    let _ = writeln!(
        md,
        "| claim of the paper (§3–4) | measured here | why they differ |\n|---|---|---|"
    );
    let _ = writeln!(
        md,
        "| 20,001 samples, means removed | {} samples at Ts = 0.05 s, means removed | same protocol; the paper states neither Ts, nor the excitation, nor how an arm with zero joint-2 stiffness at q* was kept there during the experiment — ours is documented in §1 |",
        args.samples
    );
    let _ = writeln!(
        md,
        "| 1st-order model: fit 85.08 %, MSE 5.915e−4, FPE 9.671e−23 | fit {:.2} / {:.2} %, MSE {:.3e}, FPE {:.3e} | one state cannot hold the arm's dynamics (two joints, each position and velocity: order 4 at q*); and FPE ≈ det of the 2×2 error covariance ≈ MSE² for two outputs, so 1e−23 next to an MSE of 5.9e−4 is inconsistent within the paper |",
        fit(0).fit_percent[0], fit(0).fit_percent[1], fit(0).mse, fit(0).fpe
    );
    let _ = writeln!(
        md,
        "| 2nd-order model: fit 96.34 %, MSE 4.614e−5 | fit {:.2} / {:.2} %, MSE {:.3e} | two states still cannot represent two coupled second-order joints; the paper's traces are unpublished, its 96 % may come from data that excite one mode only |",
        fit(1).fit_percent[0], fit(1).fit_percent[1], fit(1).mse
    );
    let _ = writeln!(
        md,
        "| (not in the paper) automatic order | order {}, fit {:.2} / {:.2} % (disjoint split {}) | the gap in the singular values is at 4, the order of the linearisation; the fits stay moderate because the plant at q* has an integrator (zero joint-2 stiffness) whose pure simulation over {:.0} s drifts — the model still controls the arm (below) |",
        models[2].id.run.order.order,
        fit(2).fit_percent[0],
        fit(2).fit_percent[1],
        models[2]
            .id
            .other
            .as_ref()
            .map(|o| format!("{:.2} / {:.2} %", o.validation_metrics.fit_percent[0], o.validation_metrics.fit_percent[1]))
            .unwrap_or_else(|| "—".into()),
        (args.samples / 2) as f64 * TS
    );
    let _ = writeln!(
        md,
        "| FPE −3.561e−28 reported | FPE {:.3e} (order 2) | FPE = det(EᵀE/N)(1+d/N)/(1−d/N) is positive; a negative value is a numerical artefact (docs/paper.md) |",
        fit(1).fpe
    );
    let _ = writeln!(
        md,
        "| both identified (1st, 2nd order) models track q1 = −π/2, q2 = π/2 | order 1: {}; order 2: {}; auto (order {}): {} | low-order models mispredict the coupled, gravity-neutral joint 2; offset-free MPC removes steady-state error only when the loop is stable |",
        verdict("order1"),
        verdict("order2"),
        models[2].id.run.order.order,
        verdict("auto")
    );
    let settle = |l: &str| f(sp(l, 2).settling_time, 2);
    let _ = writeln!(
        md,
        "| 2nd order settles faster than 1st | q2 settling time order 1: {}, order 2: {}, auto: {} (s) | {} |",
        settle("order1"),
        settle("order2"),
        settle("auto"),
        if tracks("order1") && tracks("order2") {
            "both settle; compared on the nonlinear plant from (−π/2, π/2 − 0.3)"
        } else {
            "cannot be compared where a loop does not settle"
        }
    );
    let _ = writeln!(
        md,
        "| the original (physics) model tracks the set-point | physics-model MPC: {} | linearised 0.01 rad below q* (§3): the model's joint 2 has 11.8 N·m/rad of gravity stiffness where the plant has none at q*, and the start 0.3 rad away is outside any linearisation |",
        verdict("physics")
    );
    let _ = writeln!(
        md,
        "| torque peaks of the original model ≈ 80 N·m (joint 1), a little above 20 N·m (joint 2) | physics model: peak deviation from G(q*) {:.0} / {:.0} N·m, absolute peak {:.0} / {:.0} N·m; auto model: deviation {:.0} / {:.0} N·m | the holding torque at q* is 1177 N·m per joint (docs/paper.md): the paper's peaks can only be deviations from it; ours come from a 0.3 rad step on joint 2 (the paper states no start pose) and the rate weight (§3); the paper's joint 1 > joint 2 ordering {} here |",
        sp("physics", 1).peak_torque_deviation,
        sp("physics", 2).peak_torque_deviation,
        sp("physics", 1).peak_torque,
        sp("physics", 2).peak_torque,
        sp("auto", 1).peak_torque_deviation,
        sp("auto", 2).peak_torque_deviation,
        if sp("physics", 1).peak_torque_deviation > sp("physics", 2).peak_torque_deviation {
            "holds"
        } else {
            "does not hold (our step is on joint 2)"
        }
    );
    let _ = writeln!(
        md,
        "| (set-points only in the paper) | circle task RMS error physics: {:.2e} / {:.2e}, order 1: {:.2e} / {:.2e}, order 2: {:.2e} / {:.2e}, auto: {:.2e} / {:.2e} rad | the MPC FMU sees only the current reference (held over the horizon, no preview), so even a good model lags a moving reference |",
        ci("physics", 1).rms_error, ci("physics", 2).rms_error,
        ci("order1", 1).rms_error, ci("order1", 2).rms_error,
        ci("order2", 1).rms_error, ci("order2", 2).rms_error,
        ci("auto", 1).rms_error, ci("auto", 2).rms_error
    );
    let report = out.join("report.md");
    let tmp = out.join("report.md.partial");
    std::fs::write(&tmp, md).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, &report).with_context(|| format!("cannot write {}", report.display()))?;
    eprintln!(
        "wrote {} in {:.1} s",
        report.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trajectory(q1: Vec<f64>, r1: f64, tau1: Vec<f64>) -> Trajectory {
        let n = q1.len();
        Trajectory {
            names: ["q1", "q1_ref", "tau1"].map(String::from).to_vec(),
            time: (0..n).map(|k| k as f64 * 0.05).collect(),
            columns: vec![q1, vec![r1; n], tau1],
        }
    }

    #[test]
    fn metrics_of_a_known_step_response() {
        // First-order approach q = 1 − e^{−t/τ}, τ = 0.5 s, to a unit step: settles into
        // the 2 % band at t = τ ln 50 = 1.956 s (first sample after: 2.0 s); no overshoot.
        let n = 200;
        let q: Vec<f64> = (0..n)
            .map(|k| 1.0 - (-(k as f64 * 0.05) / 0.5).exp())
            .collect();
        let tau: Vec<f64> = (0..n).map(|k| 1000.0 + (k as f64).sin() * 50.0).collect();
        let m = joint_metrics(&trajectory(q, 1.0, tau), 1, 1000.0).unwrap();
        assert!((m.settling_time - 2.0).abs() < 1e-12, "{}", m.settling_time);
        assert_eq!(m.overshoot_percent, 0.0);
        assert!(m.steady_state_error < 1e-7);
        assert!(m.peak_torque <= 1050.0 && m.peak_torque > 1049.0);
        // max |50 sin k| over k < 200 is within 0.1 % of 50 (k = 11: sin 11 = −0.99999).
        assert!(m.peak_torque_deviation <= 50.0 && m.peak_torque_deviation > 49.9);

        // 20 % overshoot, then on the reference.
        let q: Vec<f64> = (0..n)
            .map(|k| match k {
                0 => 0.0,
                1..=9 => 1.2,
                _ => 1.0,
            })
            .collect();
        let m = joint_metrics(&trajectory(q, 1.0, vec![0.0; n]), 1, 0.0).unwrap();
        assert!((m.overshoot_percent - 20.0).abs() < 1e-9);
        assert!((m.settling_time - 0.5).abs() < 1e-12);
        // RMS over 200 samples: one sample of error 1, nine of 0.2.
        let rms = ((1.0 + 9.0 * 0.04) / 200.0f64).sqrt();
        assert!((m.rms_error - rms).abs() < 1e-12);

        // Never settles: reported as NaN.
        let q: Vec<f64> = (0..n).map(|k| if k % 2 == 0 { 0.0 } else { 2.0 }).collect();
        assert!(joint_metrics(&trajectory(q, 1.0, vec![0.0; n]), 1, 0.0)
            .unwrap()
            .settling_time
            .is_nan());
    }

    #[test]
    fn circle_references_put_the_tip_on_the_circle() {
        let p = ArmParams::default();
        let e = Experiment {
            start_time: 0.0,
            step_size: TS,
            n_steps: 200,
            tolerance: None,
        };
        let [r1, r2] = circle_references(&p, &e).unwrap();
        // Starts at the set-point (the tip of q* is on the circle at phase 0).
        assert!((r1[0] - Q_SET[0]).abs() < 1e-12 && (r2[0] - Q_SET[1]).abs() < 1e-12);
        let (x0, y0) = p.tip_position(&Vector2::new(Q_SET[0], Q_SET[1]));
        for k in 0..=e.n_steps {
            let (x, y) = p.tip_position(&Vector2::new(r1[k], r2[k]));
            let radius = ((x - (x0 - CIRCLE_RADIUS)).powi(2) + (y - y0).powi(2)).sqrt();
            assert!(
                (radius - CIRCLE_RADIUS).abs() < 1e-12,
                "k {k}: radius {radius}"
            );
            assert!(r2[k] > 0.0, "elbow q2 > 0 kept");
        }
    }

    #[test]
    fn mpc_parameters_are_the_documented_ones() {
        let p = mpc_parameters();
        let get = |n: &str| p.iter().find(|(k, _)| k == n).map(|(_, v)| v.as_str());
        assert_eq!(get("Np"), Some("100"));
        assert_eq!(get("Nu"), Some("5"));
        assert_eq!(get("Ts"), Some("0.05"));
        assert_eq!(get("wdu2"), Some("0.1"));
        assert_eq!(get("tau1_min"), Some("-3000.0"));
        assert_eq!(get("dtau2_max"), Some("250.0"));
    }
}

#[cfg(test)]
mod physics_tests {
    use super::*;
    use twolink_arm::nalgebra::DMatrix;

    #[test]
    fn physics_model_is_the_zoh_of_the_linearisation() {
        let p = ArmParams {
            b1: DAMPING[0],
            b2: DAMPING[1],
            ..ArmParams::default()
        };
        let m = physics_model(&p).unwrap();
        let q_lin = Vector2::new(Q_SET[0], Q_SET[1] - PHYSICS_TILT);
        let (a, b) = p.linearise(&q_lin);
        let a = DMatrix::from_fn(4, 4, |i, j| a[(i, j)]);
        let b = DMatrix::from_fn(4, 2, |i, j| b[(i, j)]);
        // Independent ZOH by the power series Ad = Σ (A Ts)^k / k!,
        // Bd = Σ A^k Ts^(k+1) / (k+1)! B (converges fast: ‖A Ts‖ < 1 here).
        let mut ad = DMatrix::identity(4, 4);
        let mut bd = DMatrix::zeros(4, 2);
        let mut term = DMatrix::identity(4, 4); // (A Ts)^k / k!
        for k in 0..30 {
            bd += &term * &b * (TS / (k as f64 + 1.0));
            term = &term * &a * (TS / (k as f64 + 1.0));
            ad += &term;
        }
        assert!((&m.a - &ad).amax() < 1e-13, "A: {}", (&m.a - &ad).amax());
        assert!((&m.b - &bd).amax() < 1e-13, "B: {}", (&m.b - &bd).amax());
        // Offsets: the holding torque at the linearisation point (≈ 1177 N·m each).
        let g = p.gravity(&q_lin);
        assert_eq!(m.u0.as_slice(), &[g[0], g[1]]);
        assert!((m.u0[1] - 1177.2 * PHYSICS_TILT.cos()).abs() < 1e-9);
        assert_eq!(m.y0.as_slice(), &[q_lin[0], q_lin[1]]);
        // Stable but slow: joint 2's gravity stiffness is only g·m2·lc2·sin 0.01.
        let rho =
            m.a.complex_eigenvalues()
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max);
        assert!(rho < 1.0 && rho > 0.99, "spectral radius {rho}");
    }
}
