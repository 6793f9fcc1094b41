//! The stages of the pipeline, each a function returning a typed result:
//! [`experiment`] → [`identification`] → [`controllers`] → [`closed_loops`]; [`run`]
//! chains them and renders the report ([`crate::report`]). Every CSV, model file and
//! FMU a stage writes goes to the output directory of the [`Config`]; the results are
//! the types of [`crate::results`].

use crate::config::{Config, SchedulingTasks};
use crate::design::{
    arm_params, holding_torque, identification_stabiliser, MpcTuning, PlantSettings, MIN_SAMPLES,
    PRBS_AMPLITUDE, PRBS_CLOCK, Q_SET, Q_START, SETPOINT_SECONDS, TRAJECTORY_SECONDS, TS,
};
use crate::metrics::{joint_metrics, JointMetrics};
use crate::paper_run::PaperRun;
use crate::physics::physics_model;
use crate::results::{
    ClosedLoopRun, ClosedLoops, Controller, Controllers, ExperimentRun, Identification,
    IdentifiedModel,
};
use crate::runs::{mpc_loop, plant_experiment, progress_printer};
use crate::trajectories::ReferenceTrajectory;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::time::Instant;
use twolink_bundle::archive::with_resource;
use twolink_cosim::{
    closed_loop, write_csv, Channel, Experiment, Setting, Signal, Source, Trajectory,
};
use twolink_sysid::{identify, Dataset, Options, OrderSelection};

fn step(config: &Config, label: &str) {
    if config.progress {
        eprintln!("==> {label}");
    }
}

fn note(config: &Config, text: &str) {
    if config.progress {
        eprintln!("  {text}");
    }
}

fn progress<'a>(config: &Config, label: &'a str) -> Box<dyn FnMut(usize, usize) + 'a> {
    if config.progress {
        Box::new(progress_printer(label))
    } else {
        Box::new(|_, _| {})
    }
}

fn column<'a>(tr: &'a Trajectory, name: &str) -> Result<&'a [f64]> {
    tr.column(name)
        .with_context(|| format!("trajectory lacks column {name}"))
}

fn max_deviation(values: &[f64], centre: f64) -> f64 {
    values.iter().fold(0.0f64, |a, v| a.max((v - centre).abs()))
}

/// The whole pipeline: every stage, then the report. Same `samples` and `seed` ⇒
/// byte-identical CSVs.
pub fn run(config: &Config) -> Result<PaperRun> {
    let started = Instant::now();
    let experiment = experiment(config)?;
    let identification = identification(config, &experiment)?;
    let controllers = controllers(config, &identification)?;
    let closed_loops = closed_loops(config, &controllers)?;
    step(
        config,
        "5/6 trajectory tracking: circle, swing-up, line; preview off and on",
    );
    let tracking = crate::tracking::tracking(config, &controllers)?;
    let scheduling = scheduling(config)?;
    let mut run = PaperRun {
        config: config.clone(),
        experiment,
        identification,
        controllers,
        closed_loops,
        tracking,
        scheduling,
        report: PathBuf::new(),
    };
    step(config, "6/6 figures and report");
    run.report = crate::report::write(&run, started)?;
    Ok(run)
}

/// Stage 5b: the identification campaign and the scheduled, physics LTV and
/// single-model MPC on the tasks of [`Config::scheduling`].
pub fn scheduling(config: &Config) -> Result<Option<crate::scheduling::Scheduling>> {
    let p = crate::campaign::damped_arm();
    let mut tasks = crate::scheduling::tasks(&p);
    match config.scheduling {
        SchedulingTasks::Off => return Ok(None),
        SchedulingTasks::SwingUp => tasks.truncate(1),
        SchedulingTasks::All => {}
    }
    step(
        config,
        "5b/6 scheduled MPC: identification campaign, then single-model, scheduled and physics LTV MPC",
    );
    let campaign = crate::campaign::run(&crate::campaign::CampaignOptions::default(), &p)?;
    let result = crate::scheduling::compare(campaign, tasks, Q_SET)?;
    for r in &result.runs {
        note(
            config,
            &format!(
                "{} {}: RMS {:.2e} / {:.2e} rad, step median {:.2} ms",
                r.task,
                r.kind.label(),
                r.metrics.rms_joint[0],
                r.metrics.rms_joint[1],
                r.metrics.step_median_ms
            ),
        );
    }
    Ok(Some(result))
}

/// Stage 1: the PD-stabilised PRBS experiment on the plant FMU at q* (the master's
/// generic identification experiment, the PD its output feedback), written to
/// `identification.csv`.
pub fn experiment(config: &Config) -> Result<ExperimentRun> {
    if config.samples < MIN_SAMPLES {
        bail!(
            "--samples {} is too few for identification (≥ {MIN_SAMPLES})",
            config.samples
        );
    }
    let out = &config.out;
    std::fs::create_dir_all(out.join("fmu"))
        .with_context(|| format!("cannot create {}", out.display()))?;
    step(
        config,
        &format!(
            "1/6 identification experiment: {} samples at Ts = {TS} s around q* = (−π/2, π/2), seed {}",
            config.samples, config.seed
        ),
    );
    let holding = holding_torque();
    let exp = Experiment {
        start_time: 0.0,
        step_size: TS,
        n_steps: config.samples - 1,
        tolerance: None,
    };
    let channel = |j: usize| Channel {
        offset: holding[j],
        signal: Signal::Prbs {
            amplitude: PRBS_AMPLITUDE[j],
            clock: PRBS_CLOCK,
        },
    };
    let trajectory = plant_experiment(
        PlantSettings::paper(Q_SET).fmu_settings(),
        [channel(0), channel(1)],
        Some(identification_stabiliser()),
        config.seed,
    )
    .run(&config.plant_fmu, &exp, progress(config, "plant"))?;
    let csv = out.join("identification.csv");
    write_csv(&csv, &trajectory)?;
    let max_angle_deviation = [
        max_deviation(column(&trajectory, "q1")?, Q_SET[0]),
        max_deviation(column(&trajectory, "q2")?, Q_SET[1]),
    ];
    let max_torque_deviation = [
        max_deviation(column(&trajectory, "tau1")?, holding[0]),
        max_deviation(column(&trajectory, "tau2")?, holding[1]),
    ];
    note(
        config,
        &format!(
            "wrote {} (max |q − q*| = {:.4}, {:.4} rad)",
            csv.display(),
            max_angle_deviation[0],
            max_angle_deviation[1]
        ),
    );
    Ok(ExperimentRun {
        csv,
        trajectory,
        holding,
        max_angle_deviation,
        max_torque_deviation,
    })
}

/// Stage 2: MOESP, means removed, at orders 1, 2 and the automatic order; each model
/// saved as `model_<label>.json`.
pub fn identification(config: &Config, experiment: &ExperimentRun) -> Result<Identification> {
    step(
        config,
        "2/6 identification: orders 1, 2 and auto (MOESP, means removed)",
    );
    let data = Dataset::from_csv(&experiment.csv, &["tau1", "tau2"], &["q1", "q2"])?;
    let mut models = Vec::new();
    for (label, order) in [
        ("order1", OrderSelection::Fixed(1)),
        ("order2", OrderSelection::Fixed(2)),
        ("auto", OrderSelection::default()),
    ] {
        let opts = Options {
            order,
            ..Options::default()
        };
        let identified = identify(&data, &opts)
            .with_context(|| format!("identification of the {label} model"))?;
        let json = config.out.join(format!("model_{label}.json"));
        identified.model.save(&json)?;
        let run = &identified.run;
        note(
            config,
            &format!(
                "{label}: order {}, fit {:.2} / {:.2} % (paper split), {:.2} s",
                run.order.order,
                run.validation_metrics.fit_percent[0],
                run.validation_metrics.fit_percent[1],
                run.seconds
            ),
        );
        models.push(IdentifiedModel {
            label: label.to_string(),
            identified,
            json,
        });
    }
    Ok(Identification { data, models })
}

/// Stage 3: the physics model (`model_physics.json`, with the identification data's
/// spans as scale factors) and one MPC FMU per model in `fmu/`.
pub fn controllers(config: &Config, identification: &Identification) -> Result<Controllers> {
    step(config, "3/6 MPC FMUs (one per model)");
    let mut physics_params = arm_params();
    physics_params.b1 = crate::design::DAMPING[0];
    physics_params.b2 = crate::design::DAMPING[1];
    // The same scale factors as the identified models: the spans of the experiment.
    let identified = &identification
        .models
        .last()
        .context("no identified model")?
        .identified
        .model;
    let input_span = identified
        .input_span
        .clone()
        .context("identification data without input spans")?;
    let output_span = identified
        .output_span
        .clone()
        .context("identification data without output spans")?;
    let mut physics = physics_model(&physics_params)?;
    physics.input_span = Some(input_span.clone());
    physics.output_span = Some(output_span.clone());
    let physics_json = config.out.join("model_physics.json");
    physics.save(&physics_json)?;
    let sources = std::iter::once((
        "physics".to_string(),
        "physics linearisation 0.01 rad below q*, ZOH-discretised (the paper's original model; at q* itself the linearisation has a pole at z = 1 that makes the default disturbance estimator undetectable)".to_string(),
        physics_json,
    ))
    .chain(identification.models.iter().map(|m| {
        (
            m.label.clone(),
            format!("identified, order {}", m.identified.run.order.order),
            m.json.clone(),
        )
    }));
    let mut controllers = Vec::new();
    for (label, what, json) in sources {
        let bytes = twolink_files::read_bounded(&json, twolink_lti::MODEL_FILE_MAX_BYTES)?;
        let fmu = config
            .out
            .join("fmu")
            .join(format!("twolink_mpc_{label}.fmu"));
        with_resource(&config.mpc_fmu, &fmu, "model.json", &bytes)?;
        note(config, &format!("wrote {}", fmu.display()));
        controllers.push(Controller { label, what, fmu });
    }
    Ok(Controllers {
        settings: MpcTuning::paper(),
        input_span: input_span.iter().copied().collect(),
        output_span: output_span.iter().copied().collect(),
        controllers,
    })
}

/// Stage 4: every controller on the nonlinear plant FMU, the set-point task from
/// [`Q_START`] and the circle task from rest at q*; CSVs
/// `closed_loop_{setpoint,circle}_<label>.csv`.
pub fn closed_loops(config: &Config, controllers: &Controllers) -> Result<ClosedLoops> {
    step(config, "4/6 closed loop on the nonlinear plant FMU");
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
    let [c1, c2] = ReferenceTrajectory::circle().sample(&arm_params(), TS, exp_tr.n_steps)?;
    let mpc_settings = controllers.settings.fmu_settings();
    let holding = holding_torque();
    let metrics = |tr: &Trajectory| -> Result<[JointMetrics; 2]> {
        Ok([
            joint_metrics(tr, 1, holding[0])?,
            joint_metrics(tr, 2, holding[1])?,
        ])
    };
    let mut runs = Vec::new();
    for c in &controllers.controllers {
        let setpoint = run_task(
            config,
            c,
            &mpc_settings,
            ClosedLoopTask {
                name: "setpoint",
                title: "set-point",
                start: Q_START,
                references: [Source::Constant(Q_SET[0]), Source::Constant(Q_SET[1])],
                experiment: &exp_sp,
            },
        )?;
        let circle = run_task(
            config,
            c,
            &mpc_settings,
            ClosedLoopTask {
                name: "circle",
                title: "circle",
                start: Q_SET,
                references: [Source::Samples(c1.clone()), Source::Samples(c2.clone())],
                experiment: &exp_tr,
            },
        )?;
        runs.push(ClosedLoopRun {
            label: c.label.clone(),
            setpoint_metrics: metrics(&setpoint)?,
            circle_metrics: metrics(&circle)?,
            setpoint,
            circle,
        });
    }
    Ok(ClosedLoops { runs })
}

/// One closed-loop task: the plant at rest at `start`, the MPC's references.
struct ClosedLoopTask<'a> {
    /// In the CSV's name, `closed_loop_<name>_<label>.csv`.
    name: &'static str,
    /// In progress lines.
    title: &'static str,
    start: [f64; 2],
    references: [Source; 2],
    experiment: &'a Experiment,
}

/// Run `task` with `controller` on the plant and write its CSV.
fn run_task(
    config: &Config,
    controller: &Controller,
    mpc_settings: &[(String, Setting)],
    task: ClosedLoopTask,
) -> Result<Trajectory> {
    let [r1, r2] = task.references;
    let tr = closed_loop::run(
        mpc_loop(
            &config.plant_fmu,
            &controller.fmu,
            &PlantSettings::paper(task.start).fmu_settings(),
            mpc_settings,
            Some([r1, r2]),
        ),
        task.experiment,
        progress(config, &format!("{}, {}", task.title, controller.label)),
    )?;
    let csv = config.out.join(format!(
        "closed_loop_{}_{}.csv",
        task.name, controller.label
    ));
    write_csv(&csv, &tr)?;
    Ok(tr)
}
