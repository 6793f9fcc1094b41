//! The sweep spec: a TOML file naming the loop (FMUs, task, duration), the fixed
//! settings, the parameters with their distributions, the sample count and seed, the
//! metrics and the pass criteria. Parsed into [`Spec`] with every path resolved against
//! the spec's directory; anything it does not understand is refused with the key named.
//!
//! ```toml
//! samples = 200
//! seed = 1
//! task = "set-point"                       # set-point | circle | swing-up | line | none
//!                                          # or { reference = "ref.csv" }
//! duration = 15.0                          # s (default: the task's)
//! # plant = "my_plant.fmu"                 # default: the FMUs this twolink carries
//! # mpc = "my_mpc.fmu"
//! # mpc_model = "model.json"               # the carried MPC FMU on this model file
//! metrics = ["rms_error", "max_error", "settling_time", "peak_input", "bound_violations",
//!            "qp_failures"]                # default: every metric the pair supports
//!
//! [set]                                    # fixed values, like --set
//! "mpc.Np" = 100
//!
//! [parameters]                             # one column each in the table
//! "plant.m2" = { uniform = [120.0, 180.0] }
//! "plant.b1" = { normal = [200.0, 20.0], min = 100.0 }
//! "mpc.Nu" = { list = [5, 10, 20] }
//! "plant.q2_0" = { grid = [1.17, 1.27, 1.37] }
//! "mpc.model_path" = { list = [{ file = "order4.json" }, { file = "order6.json" }] }
//!
//! [criteria]                               # a run fails when a metric exceeds its limit
//! max_error = 0.01
//! settling_time_q2 = 5.0
//! ```

use anyhow::{anyhow, bail, Context, Result};
use std::path::{Path, PathBuf};
use twolink_mpc_interface::Common;
use twolink_pipeline::design::{
    LINE_RUN_SECONDS, SETPOINT_SECONDS, SWING_UP_RUN_SECONDS, TRAJECTORY_SECONDS, TS,
};

/// Most samples one sweep may have: 10⁷ (the table then holds about a gigabyte).
pub const MAX_SAMPLES: u64 = 10_000_000;
/// Most points a grid parameter, or all of them together, may have.
pub const MAX_GRID_POINTS: u64 = MAX_SAMPLES;
/// Largest spec file read.
pub const MAX_SPEC_BYTES: u64 = 1 << 20;

/// A file the spec names: as written (what the table and the fingerprint show) and
/// resolved against the spec's directory (what runs).
#[derive(Debug, Clone, PartialEq)]
pub struct FileRef {
    pub written: String,
    pub path: PathBuf,
}

/// A value for an FMU variable.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Real(f64),
    Integer(i64),
    Boolean(bool),
    Text(String),
    /// A file (`{ file = "…" }`): the FMU gets its resolved path.
    File(FileRef),
}

impl Value {
    /// The text the FMU variable is set from (`--set` style).
    pub fn fmu_text(&self) -> String {
        match self {
            Value::Real(v) => real_text(*v),
            Value::Integer(v) => v.to_string(),
            Value::Boolean(v) => v.to_string(),
            Value::Text(t) => t.clone(),
            Value::File(f) => f.path.display().to_string(),
        }
    }

    /// The text the table shows (a file as the spec wrote it).
    pub fn table_text(&self) -> String {
        match self {
            Value::File(f) => f.written.clone(),
            other => other.fmu_text(),
        }
    }

    fn kind(&self) -> &'static str {
        match self {
            Value::Real(_) => "a real number",
            Value::Integer(_) => "an integer",
            Value::Boolean(_) => "a boolean",
            Value::Text(_) => "a string",
            Value::File(_) => "a file",
        }
    }
}

/// Shortest text that reads back as the same f64 (Rust's `Debug`: `150.0`, `1e-5`).
pub fn real_text(v: f64) -> String {
    format!("{v:?}")
}

/// How a parameter is drawn for each sample.
#[derive(Debug, Clone, PartialEq)]
pub enum Distribution {
    /// Uniform on [low, high) (reals) …
    Uniform { low: f64, high: f64 },
    /// … or on the integers low..=high (both bounds written as integers).
    UniformInteger { low: i64, high: i64 },
    /// Normal(mean, std), redrawn until within [min, max] when given.
    Normal {
        mean: f64,
        std: f64,
        min: Option<f64>,
        max: Option<f64>,
    },
    /// One of the values at random (weights optional, default equal).
    List {
        values: Vec<Value>,
        weights: Option<Vec<f64>>,
    },
    /// Every value in turn: all grid parameters form a full factorial design.
    Grid { values: Vec<Value> },
}

/// A parameter the sweep varies: `instance.name` and its distribution.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    pub instance: String,
    pub name: String,
    pub distribution: Distribution,
}

impl Parameter {
    /// `instance.name`, the table's column.
    pub fn column(&self) -> String {
        format!("{}.{}", self.instance, self.name)
    }
}

/// A fixed setting: `instance.name = value`.
#[derive(Debug, Clone, PartialEq)]
pub struct Setting {
    pub instance: String,
    pub name: String,
    pub value: Value,
}

/// What the loop does: a task of the paper's pipeline, a reference table, or the FMUs'
/// own defaults.
#[derive(Debug, Clone, PartialEq)]
pub enum Task {
    /// The pipeline's set-point task: the damped arm from 0.3 rad below q* on joint 2,
    /// the MPC tuned as in the paper (`twolink paper` §4).
    SetPoint,
    /// One of the pipeline's tracking tasks (`circle`, `swing-up`, `line`), with its
    /// tracking tuning, start pose and previewed reference table (`twolink paper` §5).
    Tracking(&'static str),
    /// `mpc.reference_file` set to this table; nothing else changed.
    Reference(FileRef),
    /// Nothing set but what the spec sets.
    None,
}

impl Task {
    pub fn name(&self) -> String {
        match self {
            Task::SetPoint => "set-point".into(),
            Task::Tracking(name) => (*name).into(),
            Task::Reference(f) => format!("reference {}", f.written),
            Task::None => "none".into(),
        }
    }

    /// The run length when the spec gives none.
    fn default_duration(&self) -> Option<f64> {
        match self {
            Task::SetPoint => Some(SETPOINT_SECONDS),
            Task::Tracking("circle") => Some(TRAJECTORY_SECONDS),
            Task::Tracking("swing-up") => Some(SWING_UP_RUN_SECONDS),
            Task::Tracking(_) => Some(LINE_RUN_SECONDS),
            Task::Reference(_) | Task::None => None,
        }
    }
}

/// How the controller reads the plant (`--coupling` of `twolink simulate`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CouplingName {
    FeedThrough,
    Jacobi,
    JacobiFromZero,
}

impl CouplingName {
    pub fn to_coupling(self) -> twolink_cosim::Coupling {
        match self {
            CouplingName::FeedThrough => twolink_cosim::Coupling::FeedThrough,
            CouplingName::Jacobi => twolink_cosim::Coupling::Jacobi,
            CouplingName::JacobiFromZero => twolink_cosim::Coupling::JacobiFromZero,
        }
    }
}

/// The metrics a run can record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Per tracked output: RMS of r − y over [errors_from, end].
    RmsError,
    /// Per tracked output: max |r − y| over [errors_from, end].
    MaxError,
    /// Per tracked output: last time |r − y| left the 2 % band (NaN: never settled).
    SettlingTime,
    /// Per tracked output: overshoot in % of the step.
    Overshoot,
    /// Per tracked output: |mean error| over the last second.
    SteadyStateError,
    /// Per controlled input: max |u|.
    PeakInput,
    /// Per controlled input: max |Δu| between communication points.
    PeakRate,
    /// Communication points where an input left the controller's hard bounds or an
    /// output its soft bounds.
    BoundViolations,
    /// Communication points where the controller's QP failed (`qp_status < 0`).
    QpFailures,
}

impl Metric {
    pub const ALL: [Metric; 9] = [
        Metric::RmsError,
        Metric::MaxError,
        Metric::SettlingTime,
        Metric::Overshoot,
        Metric::SteadyStateError,
        Metric::PeakInput,
        Metric::PeakRate,
        Metric::BoundViolations,
        Metric::QpFailures,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Metric::RmsError => "rms_error",
            Metric::MaxError => "max_error",
            Metric::SettlingTime => "settling_time",
            Metric::Overshoot => "overshoot",
            Metric::SteadyStateError => "steady_state_error",
            Metric::PeakInput => "peak_input",
            Metric::PeakRate => "peak_rate",
            Metric::BoundViolations => "bound_violations",
            Metric::QpFailures => "qp_failures",
        }
    }

    fn named(name: &str) -> Option<Metric> {
        Metric::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Per tracked output (else per input, or one column).
    pub fn per_output(self) -> bool {
        matches!(
            self,
            Metric::RmsError
                | Metric::MaxError
                | Metric::SettlingTime
                | Metric::Overshoot
                | Metric::SteadyStateError
        )
    }

    pub fn per_input(self) -> bool {
        matches!(self, Metric::PeakInput | Metric::PeakRate)
    }

    /// The unit of the metric's values, for figures (`y`: the output's).
    pub fn unit(self) -> &'static str {
        match self {
            Metric::SettlingTime => "s",
            Metric::Overshoot => "%",
            Metric::BoundViolations | Metric::QpFailures => "points",
            Metric::PeakInput | Metric::PeakRate => "input units",
            _ => "output units",
        }
    }
}

/// A pass criterion: the run fails when `key`'s value exceeds `limit` (or is NaN). `key`
/// is a metric (every column of it) or one column (`settling_time_q2`).
#[derive(Debug, Clone, PartialEq)]
pub struct Criterion {
    pub key: String,
    pub limit: f64,
}

/// A parsed sweep spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Spec {
    /// The spec file, and the directory relative paths are resolved against.
    pub file: PathBuf,
    pub dir: PathBuf,
    pub samples: u64,
    pub seed: u64,
    /// `None`: the FMU this twolink carries.
    pub plant: Option<FileRef>,
    pub mpc: Option<FileRef>,
    pub task: Task,
    pub duration: f64,
    pub step: f64,
    /// Errors (RMS, max) are taken from this time on (s from the start).
    pub errors_from: f64,
    /// `None`: every metric the pair supports.
    pub metrics: Option<Vec<Metric>>,
    pub settings: Vec<Setting>,
    pub parameters: Vec<Parameter>,
    pub criteria: Vec<Criterion>,
    pub connect: Vec<String>,
    pub coupling: CouplingName,
}

const TOP_KEYS: [&str; 16] = [
    "samples",
    "seed",
    "plant",
    "mpc",
    "mpc_model",
    "task",
    "duration",
    "step",
    "errors_from",
    "metrics",
    "set",
    "parameters",
    "criteria",
    "connect",
    "coupling",
    "description",
];

impl Spec {
    /// Read and parse the spec at `path` (the input rule: a regular file within
    /// [`MAX_SPEC_BYTES`]).
    pub fn read(path: &Path) -> Result<Spec> {
        let text = twolink_files::read_to_string_bounded(path, MAX_SPEC_BYTES)?;
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let dir = std::fs::canonicalize(dir)
            .with_context(|| format!("cannot resolve the directory of {}", path.display()))?;
        Spec::parse(&text, path, &dir).map_err(|e| anyhow!("{}: {e:#}", path.display()))
    }

    /// Parse spec `text`; relative paths are resolved against `dir`.
    pub fn parse(text: &str, file: &Path, dir: &Path) -> Result<Spec> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            // The parser's message spans lines (a caret under the spot): one line here.
            let message = e.message().to_string();
            match e.span() {
                Some(span) => {
                    let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
                    anyhow!("line {line}: {message}")
                }
                None => anyhow!("{message}"),
            }
        })?;
        for key in table.keys() {
            if !TOP_KEYS.contains(&key.as_str()) {
                bail!(
                    "unknown key `{key}` (known: {})",
                    TOP_KEYS[..TOP_KEYS.len() - 1].join(", ")
                );
            }
        }
        let file_ref = |key: &str, v: &toml::Value| -> Result<FileRef> {
            let written = v
                .as_str()
                .with_context(|| format!("{key}: expected a file name (a string)"))?;
            Ok(resolve(dir, written))
        };
        let plant = table
            .get("plant")
            .map(|v| file_ref("plant", v))
            .transpose()?;
        let mpc = table.get("mpc").map(|v| file_ref("mpc", v)).transpose()?;
        let mpc_model = table
            .get("mpc_model")
            .map(|v| file_ref("mpc_model", v))
            .transpose()?;
        if mpc.is_some() && mpc_model.is_some() {
            bail!(
                "give mpc (an FMU) or mpc_model (a model file for the carried MPC FMU), not both"
            );
        }
        let task = match table.get("task") {
            None => Task::SetPoint,
            Some(toml::Value::String(name)) => match name.as_str() {
                "set-point" => Task::SetPoint,
                "circle" => Task::Tracking("circle"),
                "swing-up" => Task::Tracking("swing-up"),
                "line" => Task::Tracking("line"),
                "none" => Task::None,
                other => bail!(
                    "task {}: one of set-point, circle, swing-up, line, none, or {{ reference = \"FILE.csv\" }}",
                    twolink_files::quote(other)
                ),
            },
            Some(toml::Value::Table(t)) => {
                let keys: Vec<&String> = t.keys().collect();
                match (t.get("reference"), keys.len()) {
                    (Some(v), 1) => Task::Reference(file_ref("task.reference", v)?),
                    _ => bail!("task: a table must be {{ reference = \"FILE.csv\" }}"),
                }
            }
            Some(_) => bail!("task: a name (set-point, circle, swing-up, line, none) or {{ reference = \"FILE.csv\" }}"),
        };
        let number = |key: &str| -> Result<Option<f64>> {
            match table.get(key) {
                None => Ok(None),
                Some(v) => Ok(Some(
                    as_real(v).with_context(|| format!("{key}: expected a number"))?,
                )),
            }
        };
        let duration = match (number("duration")?, task.default_duration()) {
            (Some(d), _) => d,
            (None, Some(d)) => d,
            (None, None) => bail!(
                "duration: required with task {} (seconds per run)",
                task.name()
            ),
        };
        if !(duration.is_finite() && duration > 0.0 && duration <= 1e6) {
            bail!(
                "duration {}: must be in (0, 1e6] s",
                twolink_files::short(duration)
            );
        }
        let step = number("step")?.unwrap_or(TS);
        if !(step.is_finite() && step > 0.0 && step <= duration) {
            bail!(
                "step {}: must be positive and at most the duration",
                twolink_files::short(step)
            );
        }
        let errors_from = number("errors_from")?.unwrap_or(0.0);
        if !(errors_from.is_finite() && (0.0..duration).contains(&errors_from)) {
            bail!(
                "errors_from {}: must be in [0, duration) s",
                twolink_files::short(errors_from)
            );
        }
        let seed = match table.get("seed") {
            None => 1,
            Some(toml::Value::Integer(s)) if *s >= 0 => *s as u64,
            Some(_) => bail!("seed: expected a non-negative integer"),
        };
        let metrics = match table.get("metrics") {
            None => None,
            Some(toml::Value::Array(items)) => {
                let mut out = Vec::new();
                for item in items {
                    let name = item.as_str().context("metrics: expected metric names")?;
                    let m = Metric::named(name).with_context(|| {
                        format!(
                            "metrics: unknown metric {} (known: {})",
                            twolink_files::quote(name),
                            Metric::ALL.map(Metric::name).join(", ")
                        )
                    })?;
                    if !out.contains(&m) {
                        out.push(m);
                    }
                }
                if out.is_empty() {
                    bail!("metrics: name at least one metric");
                }
                Some(out)
            }
            Some(_) => bail!("metrics: expected a list of metric names"),
        };
        let mut settings = Vec::new();
        if let Some(m) = &mpc_model {
            settings.push(Setting {
                instance: "mpc".into(),
                name: Common::ModelPath.name().into(),
                value: Value::File(m.clone()),
            });
        }
        if let Some(set) = table.get("set") {
            let set = set
                .as_table()
                .context("set: expected a table of INSTANCE.NAME = value")?;
            for (key, v) in set {
                let (instance, name) = split_name("set", key)?;
                let value = value_of(&format!("set.{key}"), v, dir)?;
                settings.push(Setting {
                    instance,
                    name,
                    value,
                });
            }
        }
        let mut parameters = Vec::new();
        if let Some(p) = table.get("parameters") {
            let p = p
                .as_table()
                .context("parameters: expected a table of INSTANCE.NAME = { distribution }")?;
            for (key, v) in p {
                let (instance, name) = split_name("parameters", key)?;
                let distribution = distribution_of(&format!("parameters.\"{key}\""), v, dir)?;
                parameters.push(Parameter {
                    instance,
                    name,
                    distribution,
                });
            }
        }
        let grid_points = grid_points(&parameters)?;
        let samples = match table.get("samples") {
            Some(toml::Value::Integer(n)) if *n > 0 && (*n as u64) <= MAX_SAMPLES => *n as u64,
            Some(toml::Value::Integer(n)) => {
                bail!("samples {n}: must be in 1..={MAX_SAMPLES}")
            }
            Some(_) => bail!("samples: expected a positive integer"),
            None if grid_points > 1 => grid_points,
            None => bail!("samples: required (how many runs; a grid alone defaults to its size)"),
        };
        let criteria = match table.get("criteria") {
            None => Vec::new(),
            Some(toml::Value::Table(t)) => t
                .iter()
                .map(|(key, v)| {
                    let limit = as_real(v).filter(|l| !l.is_nan()).with_context(|| {
                        format!("criteria.{key}: expected a number (the largest value that passes)")
                    })?;
                    Ok(Criterion {
                        key: key.clone(),
                        limit,
                    })
                })
                .collect::<Result<_>>()?,
            Some(_) => bail!("criteria: expected a table of METRIC = limit"),
        };
        let connect = match table.get("connect") {
            None => Vec::new(),
            Some(toml::Value::Array(items)) => items
                .iter()
                .map(|v| {
                    v.as_str()
                        .map(str::to_string)
                        .context("connect: expected strings A.output=B.input")
                })
                .collect::<Result<_>>()?,
            Some(_) => bail!("connect: expected a list of A.output=B.input"),
        };
        let coupling = match table.get("coupling").map(|v| v.as_str()) {
            None | Some(Some("feed-through")) => CouplingName::FeedThrough,
            Some(Some("jacobi")) => CouplingName::Jacobi,
            Some(Some("jacobi-from-zero")) => CouplingName::JacobiFromZero,
            Some(_) => bail!("coupling: one of feed-through, jacobi, jacobi-from-zero"),
        };
        Ok(Spec {
            file: file.to_path_buf(),
            dir: dir.to_path_buf(),
            samples,
            seed,
            plant,
            mpc,
            task,
            duration,
            step,
            errors_from,
            metrics,
            settings,
            parameters,
            criteria,
            connect,
            coupling,
        })
    }

    /// Communication steps per run.
    pub fn steps(&self) -> usize {
        (self.duration / self.step).round() as usize
    }

    /// The points of the full factorial design of the grid parameters (1 without any).
    pub fn grid_points(&self) -> u64 {
        grid_points(&self.parameters).unwrap_or(1)
    }

    /// Every file the spec names (FMUs, model files, reference tables, file values).
    pub fn files(&self) -> Vec<&FileRef> {
        let mut out: Vec<&FileRef> = Vec::new();
        for f in [&self.plant, &self.mpc].into_iter().flatten() {
            out.push(f);
        }
        if let Task::Reference(f) = &self.task {
            out.push(f);
        }
        for s in &self.settings {
            if let Value::File(f) = &s.value {
                out.push(f);
            }
        }
        for p in &self.parameters {
            let values = match &p.distribution {
                Distribution::List { values, .. } | Distribution::Grid { values } => {
                    values.as_slice()
                }
                _ => &[],
            };
            for v in values {
                if let Value::File(f) = v {
                    out.push(f);
                }
            }
        }
        let mut seen = Vec::new();
        out.retain(|f| {
            let new = !seen.contains(&f.written);
            seen.push(f.written.clone());
            new
        });
        out
    }
}

fn resolve(dir: &Path, written: &str) -> FileRef {
    let p = Path::new(written);
    FileRef {
        written: written.to_string(),
        path: if p.is_absolute() {
            p.to_path_buf()
        } else {
            dir.join(p)
        },
    }
}

fn split_name(section: &str, key: &str) -> Result<(String, String)> {
    match key.split_once('.') {
        Some((i @ ("plant" | "mpc"), n)) if !n.is_empty() => Ok((i.to_string(), n.to_string())),
        _ => bail!(
            "{section}: {} is not INSTANCE.NAME with INSTANCE plant or mpc",
            twolink_files::quote(key)
        ),
    }
}

fn as_real(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn value_of(key: &str, v: &toml::Value, dir: &Path) -> Result<Value> {
    Ok(match v {
        toml::Value::Float(f) if f.is_finite() => Value::Real(*f),
        toml::Value::Float(f) => bail!("{key}: {f} is not a finite number"),
        toml::Value::Integer(i) => Value::Integer(*i),
        toml::Value::Boolean(b) => Value::Boolean(*b),
        toml::Value::String(s) => Value::Text(s.clone()),
        toml::Value::Table(t) if t.len() == 1 && t.get("file").is_some_and(|f| f.is_str()) => {
            Value::File(resolve(dir, t["file"].as_str().unwrap_or_default()))
        }
        _ => bail!("{key}: expected a number, a boolean, a string or {{ file = \"…\" }}"),
    })
}

fn values_of(key: &str, v: &toml::Value, dir: &Path) -> Result<Vec<Value>> {
    let items = v
        .as_array()
        .with_context(|| format!("{key}: expected a list of values"))?;
    if items.is_empty() {
        bail!("{key}: the list is empty");
    }
    let values: Vec<Value> = items
        .iter()
        .enumerate()
        .map(|(i, item)| value_of(&format!("{key}[{i}]"), item, dir))
        .collect::<Result<_>>()?;
    // Reals and integers mix (an integer list for a Real variable); nothing else does.
    let numeric = |v: &Value| matches!(v, Value::Real(_) | Value::Integer(_));
    let first = &values[0];
    if let Some(other) = values.iter().find(|v| {
        !(numeric(first) && numeric(v))
            && std::mem::discriminant(*v) != std::mem::discriminant(first)
    }) {
        bail!("{key}: mixes {} and {}", first.kind(), other.kind());
    }
    Ok(values)
}

const DISTRIBUTIONS: &str = "{ uniform = [low, high] }, { normal = [mean, std] } (min, max optional), \
     { list = [values] } (weights optional) or { grid = [values] } / { grid = { from, to, points } }";

fn distribution_of(key: &str, v: &toml::Value, dir: &Path) -> Result<Distribution> {
    let t = v
        .as_table()
        .with_context(|| format!("{key}: expected {DISTRIBUTIONS}"))?;
    let kinds: Vec<&str> = ["uniform", "normal", "list", "grid"]
        .into_iter()
        .filter(|k| t.contains_key(*k))
        .collect();
    let [kind] = kinds.as_slice() else {
        bail!("{key}: expected exactly one of uniform, normal, list, grid: {DISTRIBUTIONS}");
    };
    let allowed: &[&str] = match *kind {
        "normal" => &["normal", "min", "max"],
        "list" => &["list", "weights"],
        other => std::slice::from_ref(match other {
            "uniform" => &"uniform",
            _ => &"grid",
        }),
    };
    if let Some(extra) = t.keys().find(|k| !allowed.contains(&k.as_str())) {
        bail!(
            "{key}: unknown key `{extra}` for a {kind} distribution (allowed: {})",
            allowed.join(", ")
        );
    }
    let pair = |name: &str| -> Result<(toml::Value, toml::Value)> {
        match t[name].as_array().map(Vec::as_slice) {
            Some([a, b]) => Ok((a.clone(), b.clone())),
            _ => bail!("{key}: {name} = [a, b] (two numbers)"),
        }
    };
    let real = |v: &toml::Value, what: &str| -> Result<f64> {
        as_real(v)
            .filter(|x| x.is_finite())
            .with_context(|| format!("{key}: {what} must be a finite number"))
    };
    Ok(match *kind {
        "uniform" => match pair("uniform")? {
            (toml::Value::Integer(low), toml::Value::Integer(high)) => {
                if low > high {
                    bail!("{key}: uniform = [{low}, {high}]: low must be at most high");
                }
                Distribution::UniformInteger { low, high }
            }
            (a, b) => {
                let (low, high) = (real(&a, "low")?, real(&b, "high")?);
                if low >= high {
                    bail!(
                        "{key}: uniform = [{}, {}]: low must be below high",
                        twolink_files::short(low),
                        twolink_files::short(high)
                    );
                }
                Distribution::Uniform { low, high }
            }
        },
        "normal" => {
            let (a, b) = pair("normal")?;
            let (mean, std) = (real(&a, "mean")?, real(&b, "std")?);
            if std < 0.0 {
                bail!(
                    "{key}: normal std {} must be ≥ 0",
                    twolink_files::short(std)
                );
            }
            let bound = |name: &str| t.get(name).map(|v| real(v, name)).transpose();
            let (min, max) = (bound("min")?, bound("max")?);
            if let (Some(lo), Some(hi)) = (min, max) {
                if lo > hi {
                    bail!("{key}: min must be at most max");
                }
            }
            // Redrawing needs a reasonable chance to land inside: ≥ 1e-4 of the mass.
            let inside = normal_mass(mean, std, min, max);
            if inside < 1e-4 {
                bail!(
                    "{key}: only {} of normal({}, {}) lies within [min, max]; widen the bounds",
                    twolink_files::short(inside),
                    twolink_files::short(mean),
                    twolink_files::short(std)
                );
            }
            Distribution::Normal {
                mean,
                std,
                min,
                max,
            }
        }
        "list" => {
            let values = values_of(&format!("{key}: list"), &t["list"], dir)?;
            let weights = match t.get("weights") {
                None => None,
                Some(w) => {
                    let w: Vec<f64> = w
                        .as_array()
                        .context("weights: expected a list of numbers")?
                        .iter()
                        .map(|x| real(x, "each weight"))
                        .collect::<Result<_>>()?;
                    if w.len() != values.len() {
                        bail!("{key}: {} weights for {} values", w.len(), values.len());
                    }
                    if w.iter().any(|x| *x < 0.0) || w.iter().sum::<f64>() <= 0.0 {
                        bail!("{key}: weights must be ≥ 0 with a positive sum");
                    }
                    Some(w)
                }
            };
            Distribution::List { values, weights }
        }
        _ => {
            let values = match &t["grid"] {
                toml::Value::Table(g) => {
                    for k in g.keys() {
                        if !["from", "to", "points"].contains(&k.as_str()) {
                            bail!("{key}: grid = {{ from, to, points }}: unknown key `{k}`");
                        }
                    }
                    let get = |name: &str| {
                        g.get(name)
                            .with_context(|| format!("{key}: grid needs `{name}`"))
                    };
                    let (from, to) = (real(get("from")?, "from")?, real(get("to")?, "to")?);
                    let points = match get("points")? {
                        toml::Value::Integer(n) if *n >= 2 && (*n as u64) <= MAX_GRID_POINTS => {
                            *n as usize
                        }
                        _ => {
                            bail!("{key}: grid points must be an integer in 2..={MAX_GRID_POINTS}")
                        }
                    };
                    // Each point from its index (no accumulated rounding); the ends exact.
                    (0..points)
                        .map(|i| {
                            let v = if i + 1 == points {
                                to
                            } else {
                                from + (to - from) * (i as f64 / (points - 1) as f64)
                            };
                            Value::Real(v)
                        })
                        .collect()
                }
                other => values_of(&format!("{key}: grid"), other, dir)?,
            };
            Distribution::Grid { values }
        }
    })
}

fn grid_points(parameters: &[Parameter]) -> Result<u64> {
    let mut points: u64 = 1;
    for p in parameters {
        if let Distribution::Grid { values } = &p.distribution {
            points = points
                .checked_mul(values.len() as u64)
                .filter(|n| *n <= MAX_GRID_POINTS)
                .with_context(|| {
                    format!("the grids have more than {MAX_GRID_POINTS} points together")
                })?;
        }
    }
    Ok(points)
}

/// P(min ≤ X ≤ max) for X ~ normal(mean, std) (std 0: 1 or 0).
fn normal_mass(mean: f64, std: f64, min: Option<f64>, max: Option<f64>) -> f64 {
    let cdf = |x: f64| {
        if std == 0.0 {
            if x >= mean {
                1.0
            } else {
                0.0
            }
        } else {
            0.5 * erfc(-(x - mean) / (std * std::f64::consts::SQRT_2))
        }
    };
    let hi = max.map_or(1.0, cdf);
    let lo = min.map_or(0.0, cdf);
    hi - lo
}

/// The complementary error function to ~1e-7 (Numerical Recipes' erfcc: Chebyshev fit),
/// enough to tell whether a truncation leaves a usable share of the mass.
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Spec> {
        Spec::parse(text, Path::new("s.toml"), Path::new("/specs"))
    }

    #[test]
    fn a_full_spec_parses_in_order() {
        let s = parse(
            r#"
samples = 12
seed = 7
task = "circle"
mpc_model = "m.json"
metrics = ["rms_error", "qp_failures"]
[set]
"mpc.Np" = 50
"mpc.disturbance_model" = "input"
[parameters]
"plant.m2" = { uniform = [120.0, 180.0] }
"mpc.Nu" = { uniform = [5, 40] }
"plant.b1" = { normal = [200, 20], min = 100 }
"mpc.preview" = { list = [true, false], weights = [3, 1] }
"plant.q2_0" = { grid = { from = 1.0, to = 1.5, points = 3 } }
"mpc.reference_file" = { grid = [{ file = "a.csv" }, { file = "/abs/b.csv" }] }
[criteria]
max_error = 0.01
settling_time_q2 = 5
"#,
        )
        .unwrap();
        assert_eq!((s.samples, s.seed, s.duration), (12, 7, TRAJECTORY_SECONDS));
        assert_eq!(s.task, Task::Tracking("circle"));
        assert_eq!(s.metrics, Some(vec![Metric::RmsError, Metric::QpFailures]));
        let columns: Vec<String> = s.parameters.iter().map(Parameter::column).collect();
        assert_eq!(
            columns,
            [
                "plant.m2",
                "mpc.Nu",
                "plant.b1",
                "mpc.preview",
                "plant.q2_0",
                "mpc.reference_file"
            ]
        );
        assert_eq!(
            s.parameters[1].distribution,
            Distribution::UniformInteger { low: 5, high: 40 }
        );
        assert_eq!(s.grid_points(), 6);
        let Distribution::Grid { values } = &s.parameters[4].distribution else {
            panic!()
        };
        assert_eq!(
            values,
            &[Value::Real(1.0), Value::Real(1.25), Value::Real(1.5)]
        );
        assert_eq!(s.settings[0].value.fmu_text(), "/specs/m.json");
        assert_eq!(s.settings[0].value.table_text(), "m.json");
        let files: Vec<&str> = s.files().iter().map(|f| f.written.as_str()).collect();
        assert_eq!(files, ["m.json", "a.csv", "/abs/b.csv"]);
        assert_eq!(
            s.criteria[1],
            Criterion {
                key: "settling_time_q2".into(),
                limit: 5.0
            }
        );
        assert_eq!(Value::Real(150.0).fmu_text(), "150.0");
        assert_eq!(Value::Real(1e-5).fmu_text(), "1e-5");
    }

    #[test]
    fn bad_specs_are_refused_with_the_key_named() {
        let cases = [
            ("samples = 0", "samples 0: must be in 1..="),
            ("sample = 3", "unknown key `sample`"),
            ("duration = 5", "samples: required"),
            ("samples = 2\ntask = \"spin\"", "task \"spin\": one of set-point"),
            ("samples = 2\ntask = \"none\"", "duration: required with task none"),
            ("samples = 2\n[parameters]\n\"plant.m2\" = { uniform = [2, 1] }", "low must be at most high"),
            ("samples = 2\n[parameters]\n\"plant.m2\" = { uniform = [2.0, 1.0] }", "low must be below high"),
            ("samples = 2\n[parameters]\n\"arm.m2\" = { uniform = [1.0, 2.0] }", "is not INSTANCE.NAME"),
            ("samples = 2\n[parameters]\n\"plant.m2\" = { uniform = [1.0, 2.0], normal = [1, 1] }", "exactly one of"),
            ("samples = 2\n[parameters]\n\"plant.m2\" = { normal = [0, 1], min = 10 }", "lies within [min, max]"),
            ("samples = 2\n[parameters]\n\"plant.m2\" = { list = [1, \"a\"] }", "mixes an integer and a string"),
            ("samples = 2\n[parameters]\n\"plant.m2\" = { list = [1, 2], weights = [1] }", "1 weights for 2 values"),
            ("samples = 2\nmetrics = [\"rms\"]", "unknown metric \"rms\""),
            ("samples = 2\nmpc = \"a.fmu\"\nmpc_model = \"m.json\"", "not both"),
            ("samples = 2\nstep = 0", "step 0: must be positive"),
            ("samples = [", "line 1:"),
        ];
        for (text, expected) in cases {
            let e = format!("{:#}", parse(text).unwrap_err());
            assert!(e.contains(expected), "{text:?}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
        // A grid alone sets the sample count.
        let s = parse("[parameters]\n\"plant.m2\" = { grid = [1.0, 2.0, 3.0] }").unwrap();
        assert_eq!(s.samples, 3);
    }

    #[test]
    fn erfc_matches_known_values() {
        // erfc(0) = 1, erfc(1) = 0.157299207, erfc(−1) = 1.842700793, erfc(2) = 0.004677735.
        for (x, v) in [
            (0.0, 1.0),
            (1.0, 0.157_299_207),
            (-1.0, 1.842_700_793),
            (2.0, 0.004_677_735),
        ] {
            assert!((erfc(x) - v).abs() < 2e-7, "erfc({x}) = {}", erfc(x));
        }
        assert!((normal_mass(0.0, 1.0, Some(-1.0), Some(1.0)) - 0.682_689_49).abs() < 1e-6);
    }
}
