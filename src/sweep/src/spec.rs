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
use twolink_pipeline::design::TS;

mod distribution;
mod metric;
mod task;
mod values;

use distribution::{distribution_of, grid_points};
pub use distribution::{Distribution, Parameter};
pub use metric::{Criterion, Metric};
pub use task::SweepTask;
use values::{as_real, resolve, value_of};
pub use values::{real_text, FileRef, Setting, Value};

/// Most samples one sweep may have: 10⁷ (the table then holds about a gigabyte).
pub const MAX_SAMPLES: u64 = 10_000_000;
/// Most points a grid parameter, or all of them together, may have.
pub const MAX_GRID_POINTS: u64 = MAX_SAMPLES;
/// Largest spec file read.
pub const MAX_SPEC_BYTES: u64 = 1 << 20;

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
    pub task: SweepTask,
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
            None => SweepTask::SetPoint,
            Some(toml::Value::String(name)) => match name.as_str() {
                "set-point" => SweepTask::SetPoint,
                "circle" => SweepTask::Tracking("circle"),
                "swing-up" => SweepTask::Tracking("swing-up"),
                "line" => SweepTask::Tracking("line"),
                "none" => SweepTask::None,
                other => bail!(
                    "task {}: one of set-point, circle, swing-up, line, none, or {{ reference = \"FILE.csv\" }}",
                    twolink_files::quote(other)
                ),
            },
            Some(toml::Value::Table(t)) => {
                let keys: Vec<&String> = t.keys().collect();
                match (t.get("reference"), keys.len()) {
                    (Some(v), 1) => SweepTask::Reference(file_ref("task.reference", v)?),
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
        if let SweepTask::Reference(f) = &self.task {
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

fn split_name(section: &str, key: &str) -> Result<(String, String)> {
    match key.split_once('.') {
        Some((i @ ("plant" | "mpc"), n)) if !n.is_empty() => Ok((i.to_string(), n.to_string())),
        _ => bail!(
            "{section}: {} is not INSTANCE.NAME with INSTANCE plant or mpc",
            twolink_files::quote(key)
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use twolink_pipeline::design::TRAJECTORY_SECONDS;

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
        assert_eq!(s.task, SweepTask::Tracking("circle"));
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
}
