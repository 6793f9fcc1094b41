//! Running samples: [`Prepared`] is the sweep made ready once per process (FMU files,
//! the task's settings and reference table, the signals the metrics read, the columns,
//! the fingerprint); a [`Worker`] holds one thread's loaded FMU pair and runs samples on
//! it, each a fresh pair of instances through the master's closed loop
//! (`twolink_cosim::closed_loop`, what `twolink simulate --mpc` runs).

use crate::draw::Design;
use crate::metrics::{self, Signals};
use crate::spec::{real_text, Distribution, Spec, SweepTask, Value};
use anyhow::{bail, Context, Result};
use sha2::{Digest, Sha256};
use std::path::Path;
use std::time::Instant;
use twolink_bundle::{fmu_file, FmuFile, MPC, PLANT};
use twolink_cosim::closed_loop::{self, ClosedLoop};
use twolink_cosim::Setting;
use twolink_cosim::{
    read_model_description, Causality, Experiment, Fmu, ModelDescription, Trajectory, VarRef,
    VarType,
};
use twolink_mpc_interface::{Common, OutputField, Slot, TableValue};
use twolink_pipeline::design::{MpcTuning, PlantSettings, Q_SET, Q_START};
use twolink_pipeline::runs::mpc_fmu_settings;

/// A setting as the master takes it: (instance, name, value text).
type FmuSetting = (String, String, String);
/// A task's setting before it is text: (instance, name, value).
type TypedSetting = (String, String, Setting);
/// The temporary directory of a task's reference table, if it has one.
type TaskTables = Option<twolink_files::TempDir>;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Ran and met every criterion.
    Ok,
    /// Ran, but a metric exceeded its criterion.
    Fail,
    /// Did not run to the end (an FMU error, a non-finite value, a refused setting).
    Error,
}

impl Status {
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Fail => "fail",
            Status::Error => "error",
        }
    }

    pub fn parse(text: &str) -> Option<Status> {
        [Status::Ok, Status::Fail, Status::Error]
            .into_iter()
            .find(|s| s.as_str() == text)
    }
}

/// One finished sample: what the table holds, and its wall time (which it does not).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub id: u64,
    pub status: Status,
    /// The parameters' values as set (table text), in the spec's order.
    pub parameters: Vec<String>,
    /// One value per metric column (NaN where not computed).
    pub metrics: Vec<f64>,
    /// Why the run failed (the criteria exceeded) or stopped (the error); empty when ok.
    pub reason: String,
    /// Seconds from instantiation to the metrics.
    pub wall_time: f64,
}

/// A sweep ready to run.
pub struct Prepared {
    pub spec: Spec,
    pub design: Design,
    plant: FmuFile,
    controller: FmuFile,
    /// The task's reference table (named tracking tasks), removed at the end.
    tables: TaskTables,
    /// The task's settings, then the spec's fixed ones: (instance, name, text).
    base: Vec<FmuSetting>,
    connections: Vec<(VarRef, VarRef)>,
    pub signals: Signals,
    /// The metric columns, in table order.
    pub metric_columns: Vec<metrics::Column>,
    experiment: Experiment,
    fingerprint: String,
}

fn setting_text(s: &Setting) -> String {
    match s {
        Setting::Text(t) => t.clone(),
        Setting::Value(twolink_cosim::Value::Real(v)) => real_text(*v),
        Setting::Value(twolink_cosim::Value::Integer(v)) => v.to_string(),
        Setting::Value(twolink_cosim::Value::Boolean(v)) => v.to_string(),
        Setting::Value(twolink_cosim::Value::String(v)) => v.clone(),
    }
}

/// Whether `value` may be set on `var` (its declared type), with the reason if not.
fn check_type(var: &twolink_cosim::ScalarVariable, value: &Value) -> Result<(), String> {
    let ok = matches!(
        (var.var_type, value),
        (VarType::Real, Value::Real(_) | Value::Integer(_))
            | (VarType::Integer | VarType::Enumeration, Value::Integer(_))
            | (VarType::Boolean, Value::Boolean(_))
            | (VarType::String, Value::Text(_) | Value::File(_))
    );
    if ok {
        Ok(())
    } else {
        Err(format!(
            "is {} {} variable; {} was given",
            if var.var_type == VarType::Integer || var.var_type == VarType::Enumeration {
                "an"
            } else {
                "a"
            },
            var.var_type.as_str(),
            value.table_text()
        ))
    }
}

fn check_settable(md: &ModelDescription, instance: &str, name: &str, origin: &str) -> Result<()> {
    let var = md.variable(name).with_context(|| {
        format!(
            "{origin}: {instance} ({}) has no variable named `{name}`",
            md.model_name
        )
    })?;
    if !matches!(var.causality, Causality::Parameter | Causality::Input) {
        bail!(
            "{origin}: {instance}.{name} has causality {}; only parameters and inputs are set",
            var.causality.as_str()
        );
    }
    Ok(())
}

impl Prepared {
    /// Make `spec` ready: the FMU files (the carried ones written to a temporary
    /// directory), every setting and parameter checked against the FMUs' variables, the
    /// task's settings, the metric columns, the fingerprint.
    pub fn new(spec: Spec) -> Result<Prepared> {
        for f in spec.files() {
            twolink_files::input::check_regular(&f.path)
                .map_err(|e| anyhow::anyhow!("{}: {e}", spec.file.display()))?;
        }
        let plant = fmu_file(
            &PLANT,
            "plant",
            spec.plant.as_ref().map(|f| f.path.as_path()),
        )?;
        let controller = fmu_file(&MPC, "mpc", spec.mpc.as_ref().map(|f| f.path.as_path()))?;
        let pmd = read_model_description(&plant)?;
        let cmd = read_model_description(&controller)?;
        let explicit = spec
            .connect
            .iter()
            .map(|c| closed_loop::parse_connection(c))
            .collect::<Result<Vec<_>, _>>()?;
        let connections = closed_loop::wiring(&pmd, &cmd, &explicit)?;
        let (base_typed, tables) = task_settings(&spec)?;
        let mut base = Vec::new();
        for (instance, name, setting) in base_typed {
            let md = if instance == "plant" { &pmd } else { &cmd };
            check_settable(md, &instance, &name, &format!("task {}", spec.task.name())).map_err(
                |e| {
                    e.context("the named tasks are the arm's; use task = \"none\" for another pair")
                },
            )?;
            base.push((instance, name, setting_text(&setting)));
        }
        for s in &spec.settings {
            let md = if s.instance == "plant" { &pmd } else { &cmd };
            let origin = format!("set.\"{}.{}\"", s.instance, s.name);
            check_settable(md, &s.instance, &s.name, &origin)?;
            if let Some(var) = md.variable(&s.name) {
                check_type(var, &s.value)
                    .map_err(|e| anyhow::anyhow!("{origin}: {}.{} {e}", s.instance, s.name))?;
            }
            base.push((s.instance.clone(), s.name.clone(), s.value.fmu_text()));
        }
        for p in &spec.parameters {
            let md = if p.instance == "plant" { &pmd } else { &cmd };
            let origin = format!("parameters.\"{}\"", p.column());
            check_settable(md, &p.instance, &p.name, &origin)?;
            let var = md.variable(&p.name).context("checked above")?;
            let sample = match &p.distribution {
                Distribution::Uniform { low, .. } | Distribution::Normal { mean: low, .. } => {
                    vec![Value::Real(*low)]
                }
                Distribution::UniformInteger { low, .. } => vec![Value::Integer(*low)],
                Distribution::List { values, .. } | Distribution::Grid { values } => values.clone(),
            };
            for v in &sample {
                check_type(var, v).map_err(|e| {
                    anyhow::anyhow!(
                        "{origin}: {} {e}{}",
                        p.column(),
                        if matches!(p.distribution, Distribution::Normal { .. } | Distribution::Uniform { .. })
                            && var.var_type != VarType::Real
                        {
                            " (draws of an Integer variable: uniform with integer bounds, list or grid)"
                        } else {
                            ""
                        }
                    )
                })?;
            }
        }
        let signals = Signals::of(&pmd, &cmd, &connections);
        let metric_columns = metrics::columns(&spec, &signals)?;
        let experiment = Experiment {
            start_time: 0.0,
            step_size: spec.step,
            n_steps: spec.steps(),
            tolerance: None,
        };
        experiment
            .check()
            .map_err(|e| anyhow::anyhow!("duration/step: {e}"))?;
        let fingerprint = fingerprint(&spec, &plant, &controller, &base, tables.as_ref())?;
        Ok(Prepared {
            design: Design::new(&spec),
            spec,
            plant,
            controller,
            tables,
            base,
            connections,
            signals,
            metric_columns,
            experiment,
            fingerprint,
        })
    }

    /// A hash of everything that decides a row but the sample count: the build, the
    /// spec's settings, parameters, metrics and criteria, and the bytes of every file.
    pub fn fingerprint(&self) -> &str {
        &self.fingerprint
    }

    /// The settings of sample `id` (the base, then its parameters) and its parameters'
    /// table text.
    fn sample_settings(&self, id: u64) -> Result<(Vec<FmuSetting>, Vec<String>)> {
        let values = self.design.values(id)?;
        let mut settings = self.base.clone();
        let mut shown = Vec::with_capacity(values.len());
        for (p, v) in self.spec.parameters.iter().zip(&values) {
            settings.push((p.instance.clone(), p.name.clone(), v.fmu_text()));
            shown.push(v.table_text());
        }
        Ok((settings, shown))
    }

    /// The parameters' table text of sample `id`.
    pub fn parameter_text(&self, id: u64) -> Result<Vec<String>> {
        Ok(self.sample_settings(id)?.1)
    }

    /// What every run sets before its parameters, as (instance, name, text): the task's
    /// settings, then the spec's fixed ones. A named tracking task's reference table is
    /// shown as `<task table>` (a temporary file of this process).
    pub fn base_settings(&self) -> Vec<FmuSetting> {
        let table_dir = self.tables.as_ref().map(|t| t.path().display().to_string());
        self.base
            .iter()
            .map(|(i, n, v)| {
                let v = match &table_dir {
                    Some(t) => v.replace(t.as_str(), "<task table>"),
                    None => v.clone(),
                };
                (i.clone(), n.clone(), v)
            })
            .collect()
    }

    /// The loop's connections as `from_instance.variable=to_instance.variable`.
    pub fn connection_texts(&self) -> Vec<String> {
        self.connections
            .iter()
            .map(|(a, b)| {
                format!(
                    "{}.{}={}.{}",
                    a.instance, a.variable, b.instance, b.variable
                )
            })
            .collect()
    }

    /// The carried or given FMU files (for messages).
    pub fn labels(&self) -> (String, String) {
        (self.plant.label(), self.controller.label())
    }
}

/// The settings a task makes (before the spec's own), and the temporary directory of
/// its reference table.
fn task_settings(spec: &Spec) -> Result<(Vec<TypedSetting>, TaskTables)> {
    let mut out = Vec::new();
    let mut push = |instance: &str, settings: Vec<(String, Setting)>| {
        for (name, s) in settings {
            out.push((instance.to_string(), name, s));
        }
    };
    let mut tables = None;
    match &spec.task {
        SweepTask::SetPoint => {
            push("plant", PlantSettings::paper(Q_START).fmu_settings());
            let mut mpc = MpcTuning::paper().table_values();
            for (j, q) in Q_SET.iter().enumerate() {
                mpc.push((Slot::Output(j, OutputField::Ref), TableValue::Real(*q)));
            }
            push("mpc", mpc_fmu_settings(mpc));
        }
        SweepTask::Tracking(name) => {
            let task = twolink_pipeline::tracking::tasks()
                .into_iter()
                .find(|t| t.name == *name)
                .with_context(|| format!("no tracking task {name}"))?;
            let p = twolink_pipeline::design::arm_params();
            let dir = twolink_files::TempDir::new_in(&std::env::temp_dir(), "sweep")?;
            let table = dir.path().join(format!("reference_{name}.csv"));
            // A horizon's worth of rows past the end (Np ≤ 2000), so the last previews
            // read the task, not its held last row.
            task.trajectory.write_table(
                &table,
                &p,
                0.0,
                twolink_pipeline::design::TS,
                spec.steps() + 2001,
            )?;
            let start = task.trajectory.start(&p)?;
            let torque = p.gravity(&twolink_arm::nalgebra::Vector2::new(start[0], start[1]));
            push("plant", PlantSettings::paper(start).fmu_settings());
            push(
                "mpc",
                twolink_pipeline::tracking::run_settings(
                    &MpcTuning::tracking(),
                    &table,
                    true,
                    [torque[0], torque[1]],
                ),
            );
            tables = Some(dir);
        }
        SweepTask::Reference(f) => push(
            "mpc",
            vec![(
                Common::ReferenceFile.name().into(),
                Setting::Text(f.path.display().to_string()),
            )],
        ),
        SweepTask::None => {}
    }
    Ok((out, tables))
}

fn sha256_file(path: &Path) -> Result<String> {
    let bytes = twolink_files::read_bounded(path, twolink_fmi_import::UNPACK_MAX_BYTES)?;
    Ok(hex(&Sha256::digest(&bytes)))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn fingerprint(
    spec: &Spec,
    plant: &Path,
    controller: &Path,
    base: &[FmuSetting],
    tables: Option<&twolink_files::TempDir>,
) -> Result<String> {
    let mut text = String::new();
    let mut line = |s: String| {
        text.push_str(&s);
        text.push('\n');
    };
    line(format!("twolink sweep 1 {}", twolink_version::BUILD));
    line(format!("plant {}", sha256_file(plant)?));
    line(format!("mpc {}", sha256_file(controller)?));
    for f in spec.files() {
        line(format!("file {} {}", f.written, sha256_file(&f.path)?));
    }
    line(format!(
        "seed {} task {} duration {:?} step {:?} errors_from {:?} coupling {:?}",
        spec.seed,
        spec.task.name(),
        spec.duration,
        spec.step,
        spec.errors_from,
        spec.coupling
    ));
    line(format!(
        "metrics {:?} connect {:?}",
        spec.metrics, spec.connect
    ));
    // Paths as written: the same spec in another directory (a worker's) is the same.
    let dir = spec.dir.display().to_string();
    let table_dir = tables.map(|t| t.path().display().to_string());
    for (i, n, v) in base {
        let v = match &table_dir {
            Some(t) => v.replace(t.as_str(), "<task table>"),
            None => v.clone(),
        };
        line(format!("set {i}.{n}={}", v.replace(&dir, "<spec>")));
    }
    for p in &spec.parameters {
        line(format!(
            "parameter {} {}",
            p.column(),
            format!("{:?}", p.distribution).replace(&dir, "<spec>")
        ));
    }
    for c in &spec.criteria {
        line(format!("criterion {} {:?}", c.key, c.limit));
    }
    // (The task's table is a function of the build and the duration, both hashed.)
    Ok(hex(&Sha256::digest(text.as_bytes()))[..16].to_string())
}

/// One thread's FMU pair, loaded once and instantiated afresh for every sample.
pub struct Worker<'p> {
    prepared: &'p Prepared,
    plant: Fmu,
    controller: Fmu,
    /// (text, replacement): this worker's extraction directories and file paths, which
    /// an error message may quote and which differ from machine to machine.
    scrub: Vec<(String, String)>,
}

impl<'p> Worker<'p> {
    pub fn new(prepared: &'p Prepared) -> Result<Self> {
        let controller = Fmu::load(&prepared.controller)?;
        let plant = Fmu::load(&prepared.plant)?;
        let mut scrub = Vec::new();
        for (fmu, name) in [(&plant, "plant"), (&controller, "mpc")] {
            let uri = fmu.resource_uri().to_string();
            let dir = uri
                .trim_start_matches("file://")
                .trim_end_matches("/resources")
                .to_string();
            scrub.push((uri, format!("<{name} resources>")));
            scrub.push((dir, format!("<{name} unpacked>")));
        }
        for (path, name) in [(&prepared.plant, "plant"), (&prepared.controller, "mpc")] {
            scrub.push((path.display().to_string(), format!("<{name} fmu>")));
        }
        scrub.push((prepared.spec.dir.display().to_string(), "<spec>".into()));
        scrub.push((std::env::temp_dir().display().to_string(), "<tmp>".into()));
        Ok(Worker {
            prepared,
            plant,
            controller,
            scrub,
        })
    }

    /// The closed loop of sample `id`, its trajectory with the signals' columns.
    pub fn trajectory(&mut self, id: u64) -> Result<Trajectory> {
        let (settings, _) = self.prepared.sample_settings(id)?;
        self.simulate(settings)
    }

    fn simulate(&mut self, settings: Vec<FmuSetting>) -> Result<Trajectory> {
        let p = self.prepared;
        let closed_loop = ClosedLoop {
            plant: &p.plant,
            controller: &p.controller,
            connections: p.connections.clone(),
            settings: settings
                .into_iter()
                .map(|(instance, name, value)| (instance, name, Setting::Text(value)))
                .collect(),
            // The references keep the values the settings give them.
            references: Vec::new(),
            // Wall-clock diagnostics never enter the table.
            unrecorded: vec!["solve_time".into()],
            coupling: p.spec.coupling.to_coupling(),
        };
        let mut sim = closed_loop::cosimulation(&self.plant, &self.controller, closed_loop)?;
        for (label, var) in p.signals.records() {
            sim.record(&label, &var)?;
        }
        Ok(sim.run(&p.experiment, |_, _| {})?.trajectory)
    }

    /// Run sample `id`: its row.
    pub fn run(&mut self, id: u64) -> Row {
        let started = Instant::now();
        let p = self.prepared;
        let (settings, parameters) = match p.sample_settings(id) {
            Ok(s) => s,
            Err(e) => {
                return Row {
                    id,
                    status: Status::Error,
                    parameters: vec![String::new(); p.spec.parameters.len()],
                    metrics: vec![f64::NAN; p.metric_columns.len()],
                    reason: self.one_line(&format!("{e:#}")),
                    wall_time: started.elapsed().as_secs_f64(),
                }
            }
        };
        let outcome = self.simulate(settings).and_then(|tr| {
            metrics::evaluate(&p.metric_columns, &p.signals, &tr, p.spec.errors_from)
        });
        let (status, metrics, reason) = match outcome {
            Ok(values) => {
                let failed = metrics::failed_criteria(&p.spec.criteria, &p.metric_columns, &values);
                if failed.is_empty() {
                    (Status::Ok, values, String::new())
                } else {
                    (Status::Fail, values, failed.join("; "))
                }
            }
            Err(e) => (
                Status::Error,
                vec![f64::NAN; p.metric_columns.len()],
                self.one_line(&format!("{e:#}")),
            ),
        };
        Row {
            id,
            status,
            parameters,
            metrics,
            reason,
            wall_time: started.elapsed().as_secs_f64(),
        }
    }

    /// An error as one line without this machine's paths, at most 2000 bytes.
    fn one_line(&self, text: &str) -> String {
        let mut t = text.to_string();
        for (from, to) in &self.scrub {
            if !from.is_empty() {
                t = t.replace(from.as_str(), to);
            }
        }
        let joined: Vec<&str> = t.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
        let mut line = joined.join(" | ");
        if line.len() > 2000 {
            let mut end = 2000;
            while !line.is_char_boundary(end) {
                end -= 1;
            }
            line.truncate(end);
            line.push('…');
        }
        line
    }
}

/// Run `ids` on `threads` threads, each with its own [`Worker`]; `on_row` gets every row
/// as it finishes (in the calling thread). An error of `on_row` or of loading the FMUs
/// stops the run; a sample's own failure is its row.
pub fn run_ids(
    prepared: &Prepared,
    ids: &[u64],
    threads: usize,
    mut on_row: impl FnMut(Row) -> Result<()>,
) -> Result<()> {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    let threads = threads.clamp(1, ids.len().max(1));
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<Result<Row>>();
    std::thread::scope(|scope| {
        for _ in 0..threads {
            let tx = tx.clone();
            let (next, stop) = (&next, &stop);
            scope.spawn(move || {
                let mut worker = match Worker::new(prepared) {
                    Ok(w) => w,
                    Err(e) => {
                        stop.store(true, Ordering::SeqCst);
                        let _ = tx.send(Err(e));
                        return;
                    }
                };
                while !stop.load(Ordering::SeqCst) {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&id) = ids.get(i) else { break };
                    if tx.send(Ok(worker.run(id))).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut first_error = None;
        for message in rx {
            let result = message.and_then(&mut on_row);
            if let Err(e) = result {
                stop.store(true, Ordering::SeqCst);
                first_error.get_or_insert(e);
            }
        }
        first_error.map_or(Ok(()), Err)
    })
}
