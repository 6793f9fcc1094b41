//! The fixed-step co-simulation master.
//!
//! # Algorithm (fixed communication step, outputs resolved in order at each point)
//!
//! Communication points are `t_k = t0 + k·h`, `k = 0 … N`, each computed from `k`
//! (never by accumulating `t += h`, which drifts by up to `k` ulps). At every `t_k` the
//! instances are visited in the order they were added; for each one the master
//!
//! 1. sets its driven inputs: a connected input takes the *latest* value of its source
//!    output at `t_k` (an instance visited earlier at `t_k` has already been given its
//!    inputs and read, so a direct feed-through output passes on the value computed from
//!    them — with the controller added before the plant, the plant applies over
//!    `[t_k, t_k + h)` the move the controller computed from the measurement at `t_k`,
//!    the usual sampled-data loop without an artificial one-step delay), and an input
//!    with a [`Source`] takes the source's value at `(k, t_k)`;
//! 2. reads its outputs with direct feed-through (per `ModelStructure/Outputs`) at `t_k`,
//!    now that its inputs are set, checks that all its outputs are finite, and records
//!    its recorded variables (outputs at `t_k` and the inputs it applies over the coming
//!    step).
//!
//! Then (except at the last point `t_N`) every instance, in order, takes
//! `fmi2DoStep(t_k, h)` and its outputs *without* feed-through are read back; those with
//! feed-through are read only after the next inputs are set (reading them first would
//! make the FMU compute them from stale inputs — for the MPC FMU, a wasted QP solve),
//! unless something reads them earlier at the next point (a connection to an instance
//! visited before, or a function source). Variables recorded with
//! [`CoSimulation::record_after_step`] are read now.
//!
//! The result has one row per communication point including `t0` (N + 1 rows), the
//! layout fmpy writes.
//!
//! # Jacobi coupling (optional, [`Coupling`])
//!
//! Masters that ignore direct feed-through (fmpy's SSP runner, the container's parallel
//! mode, Ecos) read every output right after each step and give it to the inputs at
//! the next point: every connection is one communication step late. With
//! [`Coupling::Jacobi`] this master does the same (all outputs join the after-step
//! group, none is read at a point), and [`Coupling::JacobiFromZero`] also starts every
//! connection at 0 before the first step, as fmpy's SSP runner does; sources are
//! unaffected.

use crate::error::CosimError;
use std::collections::HashMap;
use twolink_fmi_import::{Instance, LogMessage};
use twolink_fmi_import::model_description::{Causality, ModelDescription, VarType};
use twolink_fmi_import::ImportError;

/// A variable of one instance, written `instance.variable`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct VarRef {
    pub instance: String,
    pub variable: String,
}

impl VarRef {
    pub fn new(instance: &str, variable: &str) -> Self {
        VarRef {
            instance: instance.to_string(),
            variable: variable.to_string(),
        }
    }

    /// Parse `instance.variable` (split at the first dot; variable names may contain dots).
    pub fn parse(text: &str) -> Result<Self, CosimError> {
        match text.split_once('.') {
            Some((i, v)) if !i.is_empty() && !v.is_empty() => Ok(VarRef::new(i, v)),
            _ => Err(CosimError::Experiment {
                what: format!("`{text}` is not of the form instance.variable"),
            }),
        }
    }
}

impl std::fmt::Display for VarRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.instance, self.variable)
    }
}

/// Read access to every instance's latest Real outputs, given to [`Source::Function`].
pub struct OutputView<'a> {
    plans: &'a [InstancePlan],
    values: &'a [Vec<f64>],
}

impl OutputView<'_> {
    /// The latest value of `instance.output` at the current communication point `t_k`
    /// (for an instance visited earlier at `t_k`, read after its inputs were set), or
    /// `None` when there is no such Real output.
    pub fn get(&self, instance: &str, output: &str) -> Option<f64> {
        let i = self.plans.iter().position(|p| p.name == instance)?;
        let j = self.plans[i]
            .output_names
            .iter()
            .position(|n| n == output)?;
        Some(self.values[i][j])
    }
}

/// A feedback law `(k, t_k, outputs) -> value` for [`Source::Function`].
pub type SourceFn = Box<dyn FnMut(usize, f64, &OutputView<'_>) -> f64>;

/// A signal feeding an input that no connection drives.
pub enum Source {
    /// The same value at every communication point.
    Constant(f64),
    /// `samples[k]` at `t_k`; must hold at least N + 1 values.
    Samples(Vec<f64>),
    /// Any function of `(k, t_k, outputs)` — e.g. a feedback law around the plant.
    Function(SourceFn),
}

impl std::fmt::Debug for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Source::Constant(v) => write!(f, "Constant({v})"),
            Source::Samples(s) => write!(f, "Samples(len {})", s.len()),
            Source::Function(_) => f.write_str("Function"),
        }
    }
}

/// How connected inputs get their values at a communication point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Coupling {
    /// The latest value: outputs with direct feed-through are read after the inputs of
    /// their instance are set at the point (instances visited in order).
    #[default]
    FeedThrough,
    /// The value read right after the previous step (at `t0`: after initialisation).
    Jacobi,
    /// As `Jacobi`, but every connection carries 0 at `t0` (fmpy's SSP runner).
    JacobiFromZero,
}

/// Start time, fixed communication step and number of steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Experiment {
    pub start_time: f64,
    pub step_size: f64,
    pub n_steps: usize,
    /// Passed to `fmi2SetupExperiment` when given.
    pub tolerance: Option<f64>,
}

impl Experiment {
    /// The communication point `t_k = t0 + k·h`.
    pub fn time(&self, k: usize) -> f64 {
        self.start_time + k as f64 * self.step_size
    }

    pub fn stop_time(&self) -> f64 {
        self.time(self.n_steps)
    }

    fn validate(&self) -> Result<(), CosimError> {
        self.check()
    }

    /// Whether the experiment can run as meant, checked before anything is loaded: a
    /// finite start time, a finite positive step, at most [`MAX_STEPS`] steps, and
    /// every communication point exact to a ten-thousandth of a step (a step of
    /// 0.05 s after t0 = 1e17 s, where consecutive doubles are 16 s apart, would make
    /// every time equal to t0).
    pub fn check(&self) -> Result<(), CosimError> {
        let short = twolink_files::short;
        let bad = |what: String| Err(CosimError::Experiment { what });
        if !(self.step_size.is_finite() && self.step_size > 0.0) {
            return bad(format!(
                "step size h = {} must be finite and > 0",
                short(self.step_size)
            ));
        }
        if !self.start_time.is_finite() {
            return bad(format!(
                "start time {} is not finite",
                short(self.start_time)
            ));
        }
        // N + 1 communication points must be countable (N = usize::MAX wrapped to 0
        // points and then indexed out of bounds).
        if self.n_steps == usize::MAX {
            return bad(format!(
                "{} steps: the number of communication points (steps + 1) overflows",
                self.n_steps
            ));
        }
        if !self.stop_time().is_finite() {
            return bad(format!(
                "the stop time t0 + N·h = {} + {}·{} is not finite",
                short(self.start_time),
                self.n_steps,
                short(self.step_size)
            ));
        }
        if self.n_steps > MAX_STEPS {
            return bad(format!(
                "{} steps: at most {MAX_STEPS} communication steps per run (split a longer \
                 experiment into runs, or take a longer step)",
                short(self.n_steps as f64)
            ));
        }
        let latest = self.start_time.abs().max(self.stop_time().abs());
        let spacing = next_up(latest) - latest;
        if spacing > self.step_size * 1e-4 {
            // Doubles near t are at most t·2⁻⁵² apart: 1e-4·h holds for |t| ≤ 4.5e11·h.
            let limit = self.step_size * 1e-4 * 2f64.powi(52);
            return bad(format!(
                "at t = {} s consecutive times are {} s apart, so a step of {} s cannot be \
                 told apart (times within ±{} s can, for this step)",
                short(latest),
                short(spacing),
                short(self.step_size),
                short(limit)
            ));
        }
        Ok(())
    }
}

/// Most communication steps one run may have: 10⁷ (at h = 0.01 s, 28 hours of simulated
/// time). What a run allocates up front grows with the steps (sources, recorded
/// trajectories): 8 bytes per value and step, within memory at this limit.
pub const MAX_STEPS: usize = 10_000_000;

/// The next double above a finite non-negative `x`.
fn next_up(x: f64) -> f64 {
    f64::from_bits(x.to_bits() + 1)
}

/// The recorded trajectory: one row per communication point (N + 1 rows).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Column labels (without `time`).
    pub names: Vec<String>,
    pub time: Vec<f64>,
    /// One vector per column, each as long as `time`.
    pub columns: Vec<Vec<f64>>,
}

impl Trajectory {
    /// The column called `name`.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        if name == "time" {
            return Some(&self.time);
        }
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.columns[i].as_slice())
    }

    pub fn len(&self) -> usize {
        self.time.len()
    }

    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }
}

/// Where [`CoSimulation::run_into`] puts the recorded rows, as they are produced: a
/// run of 10⁹ steps to a CSV file ([`crate::CsvFileSink`]) then needs memory for one
/// row, not for the trajectory. [`Trajectory`] is the in-memory sink.
pub trait RowSink {
    /// Called once, before the first row, with the column labels (without `time`).
    fn begin(&mut self, names: &[String]) -> Result<(), CosimError>;
    /// One row: the communication point `t_k` and the recorded values in label order.
    fn row(&mut self, time: f64, values: &[f64]) -> Result<(), CosimError>;
}

impl RowSink for Trajectory {
    fn begin(&mut self, names: &[String]) -> Result<(), CosimError> {
        self.names = names.to_vec();
        self.time.clear();
        self.columns = vec![Vec::new(); names.len()];
        Ok(())
    }

    fn row(&mut self, time: f64, values: &[f64]) -> Result<(), CosimError> {
        self.time.push(time);
        for (c, v) in self.columns.iter_mut().zip(values) {
            c.push(*v);
        }
        Ok(())
    }
}

/// The trajectory and every instance's log after a successful run.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub trajectory: Trajectory,
    /// `(instance name, its log messages)` in step order.
    pub logs: Vec<(String, Vec<LogMessage>)>,
}

#[derive(Debug, Clone, PartialEq)]
enum Driver {
    /// Latest value of output `output` of instance `instance` (indices into the plans).
    Output { instance: usize, output: usize },
    /// The source with this index.
    Source(usize),
}

#[derive(Debug, Clone, PartialEq)]
enum RecordFrom {
    Output(usize),
    Input(usize),
    Real(u32),
    Integer(String),
}

/// Some of an instance's Real outputs: their value references and their slots in the
/// instance's output vector.
#[derive(Debug, Clone, PartialEq, Default)]
struct OutputGroup {
    vrs: Vec<u32>,
    slots: Vec<usize>,
}

impl OutputGroup {
    /// Read the group's outputs into their slots of `values`.
    fn read(&self, inst: &mut Instance, values: &mut [f64]) -> Result<(), CosimError> {
        if self.vrs.is_empty() {
            return Ok(());
        }
        // Read twice per step: a stack buffer for the usual few outputs, so that the
        // loop does not allocate; the heap only for larger groups.
        const ON_STACK: usize = 32;
        let n = self.vrs.len();
        let mut stack = [0.0; ON_STACK];
        let mut heap = Vec::new();
        let buffer = if n <= ON_STACK {
            &mut stack[..n]
        } else {
            heap.resize(n, 0.0);
            &mut heap[..]
        };
        inst.get_reals(&self.vrs, buffer)?;
        for (&slot, &v) in self.slots.iter().zip(buffer.iter()) {
            values[slot] = v;
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq)]
struct InstancePlan {
    name: String,
    output_names: Vec<String>,
    output_vrs: Vec<u32>,
    /// Outputs with direct feed-through: read at each point after the inputs are set.
    direct: OutputGroup,
    /// Outputs read right after each step: those without feed-through, and those with
    /// that something reads at the next point before this instance's inputs are set
    /// (see [`read_after_step`]).
    after_step: OutputGroup,
    input_vrs: Vec<u32>,
    input_drivers: Vec<Driver>,
    /// `(column index, where the value comes from)`, read before the instance's step.
    record: Vec<(usize, RecordFrom)>,
    /// The same, read right after the instance's step from `t_k` (see
    /// [`CoSimulation::record_after_step`]).
    record_after: Vec<(usize, RecordFrom)>,
}

/// The resolved wiring of a co-simulation (pure: computed from model descriptions).
#[derive(Debug, Clone, PartialEq)]
struct Plan {
    instances: Vec<InstancePlan>,
    labels: Vec<String>,
}

fn lookup<'a>(
    descriptions: &'a [(&str, &ModelDescription)],
    r: &VarRef,
) -> Result<
    (
        usize,
        &'a twolink_fmi_import::model_description::ScalarVariable,
    ),
    CosimError,
> {
    let i = descriptions
        .iter()
        .position(|(n, _)| *n == r.instance)
        .ok_or_else(|| CosimError::Experiment {
            what: format!(
                "`{r}` names an instance `{}` that was not added",
                r.instance
            ),
        })?;
    let var =
        descriptions[i]
            .1
            .variable(&r.variable)
            .ok_or_else(|| ImportError::UnknownVariable {
                instance: r.instance.clone(),
                name: r.variable.clone(),
            })?;
    Ok((i, var))
}

fn require_real(r: &VarRef, t: VarType) -> Result<(), CosimError> {
    if t == VarType::Real {
        Ok(())
    } else {
        Err(ImportError::TypeMismatch {
            instance: r.instance.clone(),
            name: r.variable.clone(),
            found: t.as_str(),
            expected: "only Real variables can be connected or driven here".into(),
        }
        .into())
    }
}

/// The checks every connection passes, in the master and in the SSP writer alike: both
/// ends name an existing variable, it runs from an output to an input, and both are Real
/// (the master passes Real values only).
pub fn check_connection(
    descriptions: &[(&str, &ModelDescription)],
    from: &VarRef,
    to: &VarRef,
) -> Result<(), CosimError> {
    real_end(
        descriptions,
        from,
        Causality::Output,
        "a connection starts at an output",
    )?;
    real_end(
        descriptions,
        to,
        Causality::Input,
        "a connection ends at an input",
    )?;
    Ok(())
}

/// The Real variable `r` names, which must have `causality` (`wanted` says why).
fn real_end<'a>(
    descriptions: &'a [(&str, &ModelDescription)],
    r: &VarRef,
    causality: Causality,
    wanted: &'static str,
) -> Result<
    (
        usize,
        &'a twolink_fmi_import::model_description::ScalarVariable,
    ),
    CosimError,
> {
    let (i, v) = lookup(descriptions, r)?;
    if v.causality != causality {
        return Err(ImportError::Causality {
            instance: r.instance.clone(),
            name: r.variable.clone(),
            found: v.causality.as_str(),
            wanted,
        }
        .into());
    }
    require_real(r, v.var_type)?;
    Ok((i, v))
}

/// Resolve connections, sources and recorded variables against the model descriptions.
///
/// Errors: unknown instance or variable, a connection not from an output to an input,
/// non-Real connected variables, an input driven twice.
fn resolve(
    descriptions: &[(&str, &ModelDescription)],
    connections: &[(VarRef, VarRef)],
    source_targets: &[VarRef],
    record: &[(String, VarRef, bool)],
) -> Result<Plan, CosimError> {
    let mut plans: Vec<InstancePlan> = descriptions
        .iter()
        .map(|(name, md)| {
            let outputs: Vec<_> = md
                .with_causality(Causality::Output)
                .filter(|v| v.var_type == VarType::Real)
                .collect();
            let group = |feedthrough: bool| {
                let (slots, vrs) = outputs
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| v.direct_feedthrough == feedthrough)
                    .map(|(slot, v)| (slot, v.value_reference))
                    .unzip();
                OutputGroup { vrs, slots }
            };
            InstancePlan {
                name: name.to_string(),
                output_names: outputs.iter().map(|v| v.name.clone()).collect(),
                output_vrs: outputs.iter().map(|v| v.value_reference).collect(),
                direct: group(true),
                after_step: group(false),
                input_vrs: Vec::new(),
                input_drivers: Vec::new(),
                record: Vec::new(),
                record_after: Vec::new(),
            }
        })
        .collect();
    let mut driven: HashMap<VarRef, String> = HashMap::new();

    let mut add_input = |plans: &mut Vec<InstancePlan>,
                         to: &VarRef,
                         driver: Driver,
                         by: String|
     -> Result<(), CosimError> {
        let (ti, tv) = real_end(
            descriptions,
            to,
            Causality::Input,
            "only an input can be driven",
        )?;
        if let Some(first) = driven.get(to) {
            return Err(CosimError::InputDrivenTwice {
                instance: to.instance.clone(),
                name: to.variable.clone(),
                first: first.clone(),
                second: by,
            });
        }
        driven.insert(to.clone(), by);
        plans[ti].input_vrs.push(tv.value_reference);
        plans[ti].input_drivers.push(driver);
        Ok(())
    };

    for (from, to) in connections {
        check_connection(descriptions, from, to)?;
        let (fi, _) = lookup(descriptions, from)?;
        let output = plans[fi]
            .output_names
            .iter()
            .position(|n| *n == from.variable)
            .expect("Real outputs are all in the plan");
        add_input(
            &mut plans,
            to,
            Driver::Output {
                instance: fi,
                output,
            },
            format!("connection from {from}"),
        )?;
    }
    for (s, to) in source_targets.iter().enumerate() {
        add_input(&mut plans, to, Driver::Source(s), "a source".to_string())?;
    }

    let mut labels = Vec::with_capacity(record.len());
    for (col, (label, r, after)) in record.iter().enumerate() {
        if labels.contains(label) || label == "time" {
            return Err(CosimError::Experiment {
                what: format!("column label `{label}` is used twice"),
            });
        }
        labels.push(label.clone());
        let (i, v) = lookup(descriptions, r)?;
        let from = match v.var_type {
            VarType::Real => {
                if let Some(o) = plans[i].output_names.iter().position(|n| *n == v.name) {
                    RecordFrom::Output(o)
                } else if let Some(j) = plans[i]
                    .input_vrs
                    .iter()
                    .position(|&vr| vr == v.value_reference && v.causality == Causality::Input)
                {
                    RecordFrom::Input(j)
                } else {
                    RecordFrom::Real(v.value_reference)
                }
            }
            VarType::Integer | VarType::Enumeration => RecordFrom::Integer(v.name.clone()),
            other => {
                return Err(ImportError::TypeMismatch {
                    instance: r.instance.clone(),
                    name: r.variable.clone(),
                    found: other.as_str(),
                    expected: "only Real and Integer variables can be recorded".into(),
                }
                .into())
            }
        };
        if *after {
            plans[i].record_after.push((col, from));
        } else {
            plans[i].record.push((col, from));
        }
    }
    Ok(Plan {
        instances: plans,
        labels,
    })
}

/// Labels for "record every Real input and output": the bare variable name when it is
/// unique among the recorded variables, `instance.variable` otherwise.
fn default_record(descriptions: &[(&str, &ModelDescription)]) -> Vec<(String, VarRef, bool)> {
    let mut refs = Vec::new();
    for (name, md) in descriptions {
        for v in md.variables.iter().filter(|v| {
            v.var_type == VarType::Real
                && matches!(v.causality, Causality::Input | Causality::Output)
        }) {
            refs.push(VarRef::new(name, &v.name));
        }
    }
    let mut count: HashMap<&str, usize> = HashMap::new();
    for r in &refs {
        *count.entry(r.variable.as_str()).or_default() += 1;
    }
    refs.iter()
        .map(|r| {
            let label = if count[r.variable.as_str()] == 1 {
                r.variable.clone()
            } else {
                r.to_string()
            };
            (label, r.clone(), false)
        })
        .collect()
}

/// A set of FMU instances, their connections and input sources.
///
/// ```no_run
/// use twolink_cosim::{CoSimulation, Experiment, Fmu, Source};
/// # fn main() -> Result<(), twolink_cosim::CosimError> {
/// let plant = Fmu::load("target/fmu/twolink_plant.fmu".as_ref())?;
/// let mut sim = CoSimulation::new();
/// sim.add_instance(plant.instantiate("plant", false)?)?;
/// sim.set_source("plant.tau1", Source::Constant(1177.2))?;
/// sim.set_source("plant.tau2", Source::Constant(1177.2))?;
/// let exp = Experiment { start_time: 0.0, step_size: 0.01, n_steps: 100, tolerance: None };
/// let result = sim.run(&exp, |_, _| {})?;
/// assert_eq!(result.trajectory.len(), 101);
/// # Ok(()) }
/// ```
#[derive(Default)]
pub struct CoSimulation {
    instances: Vec<Instance>,
    connections: Vec<(VarRef, VarRef)>,
    sources: Vec<(VarRef, Source)>,
    record: Vec<(String, VarRef, bool)>,
    coupling: Coupling,
}

impl CoSimulation {
    pub fn new() -> Self {
        Self::default()
    }

    /// How connections pass values (default [`Coupling::FeedThrough`]).
    pub fn set_coupling(&mut self, coupling: Coupling) {
        self.coupling = coupling;
    }

    /// Add an instance (stepped in the order of addition). Its parameters and start
    /// values may be set before or after adding it, until [`CoSimulation::run`].
    pub fn add_instance(&mut self, instance: Instance) -> Result<(), CosimError> {
        if instance.name().contains('.') || instance.name().is_empty() {
            return Err(CosimError::Experiment {
                what: format!(
                    "instance name {:?} must be non-empty and contain no dot",
                    instance.name()
                ),
            });
        }
        if self.instances.iter().any(|i| i.name() == instance.name()) {
            return Err(CosimError::DuplicateInstance {
                name: instance.name().to_string(),
            });
        }
        self.instances.push(instance);
        Ok(())
    }

    /// The instance called `name`, e.g. to set parameters.
    pub fn instance_mut(&mut self, name: &str) -> Option<&mut Instance> {
        self.instances.iter_mut().find(|i| i.name() == name)
    }

    /// Connect output `from` to input `to`, both written `instance.variable`.
    /// Checked when the co-simulation runs (names, causality, type, single driver).
    pub fn connect(&mut self, from: &str, to: &str) -> Result<(), CosimError> {
        self.connections
            .push((VarRef::parse(from)?, VarRef::parse(to)?));
        Ok(())
    }

    /// Drive input `to` (`instance.variable`) by a source.
    pub fn set_source(&mut self, to: &str, source: Source) -> Result<(), CosimError> {
        self.sources.push((VarRef::parse(to)?, source));
        Ok(())
    }

    /// Record `var` (`instance.variable`) as column `label`. When nothing is recorded
    /// explicitly, every Real input and output is (see the module docs for the labels).
    pub fn record(&mut self, label: &str, var: &str) -> Result<(), CosimError> {
        self.record
            .push((label.to_string(), VarRef::parse(var)?, false));
        Ok(())
    }

    /// Record `var` as column `label`, read right *after* its instance stepped from
    /// `t_k` (at the last point, where nothing steps, its current value). For the
    /// diagnostics of a controller stepped before the plant, this puts them on the row
    /// of the move they describe.
    pub fn record_after_step(&mut self, label: &str, var: &str) -> Result<(), CosimError> {
        self.record
            .push((label.to_string(), VarRef::parse(var)?, true));
        Ok(())
    }

    /// Initialise every instance at `t0`, step to `t_N`, terminate, and return the
    /// trajectory. `progress(k, N)` is called after each communication point.
    ///
    /// Any FMU error stops the run with an error carrying the FMU's log; `fmi2Discard`
    /// stops it with [`ImportError::Discard`]. The trajectory is held in memory: for long
    /// runs, [`CoSimulation::run_into`] a file sink.
    pub fn run(
        self,
        experiment: &Experiment,
        progress: impl FnMut(usize, usize),
    ) -> Result<RunResult, CosimError> {
        let mut trajectory = Trajectory {
            names: Vec::new(),
            time: Vec::new(),
            columns: Vec::new(),
        };
        let logs = self.run_into(experiment, &mut trajectory, progress)?;
        Ok(RunResult { trajectory, logs })
    }

    /// As [`CoSimulation::run`], handing each recorded row to `sink` as soon as it is
    /// complete (memory independent of the number of steps); returns every instance's
    /// log. A sink error stops the run.
    pub fn run_into(
        mut self,
        experiment: &Experiment,
        sink: &mut dyn RowSink,
        mut progress: impl FnMut(usize, usize),
    ) -> Result<Vec<(String, Vec<LogMessage>)>, CosimError> {
        let plan = self.plan(experiment)?;
        let n = experiment.n_steps;
        let mut outputs = self.initialise(&plan, experiment)?;
        let n_cols = plan.labels.len();
        sink.begin(&plan.labels)?;
        let mut row = vec![0.0; n_cols];
        let mut inputs: Vec<Vec<f64>> = plan
            .instances
            .iter()
            .map(|p| vec![0.0; p.input_vrs.len()])
            .collect();

        for k in 0..=n {
            let t = experiment.time(k);
            for (i, p) in plan.instances.iter().enumerate() {
                self.drive_inputs(&plan, i, k, t, &outputs, &mut inputs[i])?;
                let inst = &mut self.instances[i];
                p.direct.read(inst, &mut outputs[i])?;
                check_finite(p, &outputs[i], t)?;
                for (col, from) in &p.record {
                    row[*col] = recorded(inst, p, from, &outputs[i], &inputs[i], false)?;
                }
            }
            for (i, p) in plan.instances.iter().enumerate() {
                let inst = &mut self.instances[i];
                if k < n {
                    inst.do_step(t, experiment.step_size)?;
                    p.after_step.read(inst, &mut outputs[i])?;
                }
                for (col, from) in &p.record_after {
                    row[*col] = recorded(inst, p, from, &outputs[i], &inputs[i], true)?;
                }
            }
            sink.row(t, &row)?;
            progress(k, n);
        }
        for inst in &mut self.instances {
            inst.terminate()?;
        }
        Ok(self
            .instances
            .iter()
            .map(|i| (i.name().to_string(), i.log()))
            .collect())
    }

    /// Check the experiment and resolve connections, sources and recorded variables.
    fn plan(&self, experiment: &Experiment) -> Result<Plan, CosimError> {
        experiment.validate()?;
        let descriptions: Vec<(&str, &ModelDescription)> = self
            .instances
            .iter()
            .map(|i| (i.name(), i.model_description()))
            .collect();
        let record = if self.record.is_empty() {
            default_record(&descriptions)
        } else {
            self.record.clone()
        };
        let targets: Vec<VarRef> = self.sources.iter().map(|(r, _)| r.clone()).collect();
        let mut plan = resolve(&descriptions, &self.connections, &targets, &record)?;
        let any_function_source = self
            .sources
            .iter()
            .any(|(_, s)| matches!(s, Source::Function(_)));
        if self.coupling == Coupling::FeedThrough {
            read_after_step(&mut plan, any_function_source);
        } else {
            // Jacobi: every output is read right after the step, none at a point.
            for p in &mut plan.instances {
                let direct = std::mem::take(&mut p.direct);
                p.after_step.slots.extend(direct.slots);
                p.after_step.vrs.extend(direct.vrs);
            }
        }
        let n = experiment.n_steps;
        for (r, s) in &self.sources {
            if let Source::Samples(v) = s {
                if v.len() <= n {
                    return Err(CosimError::Experiment {
                        what: format!(
                            "the samples driving {r} hold {} values, {} communication points need {}",
                            v.len(),
                            n + 1,
                            n + 1
                        ),
                    });
                }
            }
        }
        Ok(plan)
    }

    /// Initialise every instance at `t0` and read the outputs that are read after a
    /// step; returns every instance's output buffer.
    fn initialise(
        &mut self,
        plan: &Plan,
        experiment: &Experiment,
    ) -> Result<Vec<Vec<f64>>, CosimError> {
        let t0 = experiment.start_time;
        let stop = Some(experiment.stop_time());
        for inst in &mut self.instances {
            inst.enter_initialization(t0, stop, experiment.tolerance)?;
        }
        for inst in &mut self.instances {
            inst.exit_initialization()?;
        }
        let mut outputs: Vec<Vec<f64>> = plan
            .instances
            .iter()
            .map(|p| vec![0.0; p.output_vrs.len()])
            .collect();
        for (i, p) in plan.instances.iter().enumerate() {
            p.after_step.read(&mut self.instances[i], &mut outputs[i])?;
        }
        Ok(outputs)
    }

    /// Step 1 of the algorithm for instance `i` at `(k, t)`: compute its driven inputs
    /// from the latest outputs and its sources, check them, and set them.
    fn drive_inputs(
        &mut self,
        plan: &Plan,
        i: usize,
        k: usize,
        t: f64,
        outputs: &[Vec<f64>],
        inputs: &mut [f64],
    ) -> Result<(), CosimError> {
        let p = &plan.instances[i];
        for (j, driver) in p.input_drivers.iter().enumerate() {
            let value = match driver {
                Driver::Output { .. } if k == 0 && self.coupling == Coupling::JacobiFromZero => 0.0,
                Driver::Output { instance, output } => outputs[*instance][*output],
                Driver::Source(s) => {
                    let view = OutputView {
                        plans: &plan.instances,
                        values: outputs,
                    };
                    match &mut self.sources[*s].1 {
                        Source::Constant(v) => *v,
                        Source::Samples(v) => v[k],
                        Source::Function(f) => f(k, t, &view),
                    }
                }
            };
            if !value.is_finite() {
                let vr = p.input_vrs[j];
                let name = self.instances[i]
                    .model_description()
                    .variables
                    .iter()
                    .find(|v| v.value_reference == vr && v.causality == Causality::Input)
                    .map_or_else(|| format!("vr {vr}"), |v| v.name.clone());
                return Err(CosimError::NonFinite {
                    instance: p.name.clone(),
                    name,
                    time: t,
                    value,
                });
            }
            inputs[j] = value;
        }
        Ok(self.instances[i].set_reals(&p.input_vrs, inputs)?)
    }
}

/// The value of one recorded variable. `after_step`: read after the step, when an
/// output with feed-through must be read again (it is not refreshed after a step).
fn recorded(
    inst: &mut Instance,
    p: &InstancePlan,
    from: &RecordFrom,
    outputs: &[f64],
    inputs: &[f64],
    after_step: bool,
) -> Result<f64, CosimError> {
    let mut scratch = [0.0];
    Ok(match from {
        RecordFrom::Output(o) if after_step => {
            inst.get_reals(&[p.output_vrs[*o]], &mut scratch)?;
            scratch[0]
        }
        RecordFrom::Output(o) => outputs[*o],
        RecordFrom::Input(j) => inputs[*j],
        RecordFrom::Real(vr) => {
            inst.get_reals(&[*vr], &mut scratch)?;
            scratch[0]
        }
        RecordFrom::Integer(name) => f64::from(inst.get_integer(name)?),
    })
}

/// Add to each instance's `after_step` group the feed-through outputs that are read at a
/// communication point before that instance's inputs are set there: those connected to
/// an instance visited no later than it, and — when a source is a function, which may
/// read any output — all of them. The others are read only after the inputs are set, so
/// the FMU never computes them from stale inputs (for the MPC FMU: a wasted QP solve).
fn read_after_step(plan: &mut Plan, any_function_source: bool) {
    let n = plan.instances.len();
    for j in 0..n {
        let read_early = |slot: usize| {
            any_function_source
                || plan.instances[..=j].iter().any(|p| {
                    p.input_drivers.iter().any(|d| {
                        matches!(d, Driver::Output { instance, output } if *instance == j && *output == slot)
                    })
                })
        };
        let early: Vec<(usize, u32)> = plan.instances[j]
            .direct
            .slots
            .iter()
            .zip(&plan.instances[j].direct.vrs)
            .filter(|(slot, _)| read_early(**slot))
            .map(|(slot, vr)| (*slot, *vr))
            .collect();
        let group = &mut plan.instances[j].after_step;
        for (slot, vr) in early {
            group.slots.push(slot);
            group.vrs.push(vr);
        }
    }
}

fn check_finite(p: &InstancePlan, values: &[f64], time: f64) -> Result<(), CosimError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(j) => Err(CosimError::NonFinite {
            instance: p.name.clone(),
            name: p.output_names[j].clone(),
            time,
            value: values[j],
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn md(identifier: &str, vars: &[(&str, u32, &str, &str)]) -> ModelDescription {
        let mut xml = format!(
            r#"<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" guid="g">
               <CoSimulation modelIdentifier="{identifier}"/><ModelVariables>"#
        );
        for (name, vr, causality, ty) in vars {
            xml.push_str(&format!(
                r#"<ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}"><{ty}/></ScalarVariable>"#
            ));
        }
        xml.push_str("</ModelVariables></fmiModelDescription>");
        ModelDescription::parse(&xml, identifier).unwrap()
    }

    fn plant() -> ModelDescription {
        md(
            "plant",
            &[
                ("tau1", 0, "input", "Real"),
                ("tau2", 1, "input", "Real"),
                ("q1", 2, "output", "Real"),
                ("q2", 3, "output", "Real"),
                ("m1", 4, "parameter", "Real"),
            ],
        )
    }

    fn mpc() -> ModelDescription {
        md(
            "mpc",
            &[
                ("q1_meas", 10, "input", "Real"),
                ("q2_meas", 11, "input", "Real"),
                ("q1_ref", 12, "input", "Real"),
                ("tau1", 13, "output", "Real"),
                ("tau2", 14, "output", "Real"),
                ("status", 15, "output", "Integer"),
            ],
        )
    }

    fn conn(a: &str, b: &str) -> (VarRef, VarRef) {
        (VarRef::parse(a).unwrap(), VarRef::parse(b).unwrap())
    }

    #[test]
    fn closed_loop_wiring_resolves_to_value_references() {
        let (p, m) = (plant(), mpc());
        let d = [("mpc", &m), ("plant", &p)];
        let connections = [
            conn("plant.q1", "mpc.q1_meas"),
            conn("plant.q2", "mpc.q2_meas"),
            conn("mpc.tau1", "plant.tau1"),
            conn("mpc.tau2", "plant.tau2"),
        ];
        let sources = [VarRef::new("mpc", "q1_ref")];
        let record = default_record(&d);
        let labels: Vec<_> = record.iter().map(|(l, _, _)| l.as_str()).collect();
        // tau1/tau2 exist in both: qualified; the rest bare; Integer not recorded.
        assert_eq!(
            labels,
            [
                "q1_meas",
                "q2_meas",
                "q1_ref",
                "mpc.tau1",
                "mpc.tau2",
                "plant.tau1",
                "plant.tau2",
                "q1",
                "q2"
            ]
        );
        let plan = resolve(&d, &connections, &sources, &record).unwrap();
        let (pm, pp) = (&plan.instances[0], &plan.instances[1]);
        assert_eq!(pm.input_vrs, [10, 11, 12]);
        assert_eq!(
            pm.input_drivers,
            [
                Driver::Output {
                    instance: 1,
                    output: 0
                },
                Driver::Output {
                    instance: 1,
                    output: 1
                },
                Driver::Source(0)
            ]
        );
        assert_eq!(pm.output_vrs, [13, 14]); // Integer output not cached
        assert_eq!(pp.input_vrs, [0, 1]);
        assert_eq!(pp.output_names, ["q1", "q2"]);
        assert_eq!(
            pp.record,
            [
                (5, RecordFrom::Input(0)),
                (6, RecordFrom::Input(1)),
                (7, RecordFrom::Output(0)),
                (8, RecordFrom::Output(1))
            ]
        );
    }

    #[test]
    fn record_after_step_and_label_clashes() {
        let (p, m) = (plant(), mpc());
        let d = [("mpc", &m), ("plant", &p)];
        let record = vec![
            ("tau1".to_string(), VarRef::new("plant", "tau1"), false),
            ("status".to_string(), VarRef::new("mpc", "status"), true),
            ("u".to_string(), VarRef::new("mpc", "tau1"), true),
        ];
        let plan = resolve(&d, &[conn("mpc.tau1", "plant.tau1")], &[], &record).unwrap();
        assert_eq!(plan.labels, ["tau1", "status", "u"]);
        assert_eq!(
            plan.instances[0].record_after,
            [
                (1, RecordFrom::Integer("status".into())),
                (2, RecordFrom::Output(0))
            ]
        );
        assert_eq!(plan.instances[1].record, [(0, RecordFrom::Input(0))]);
        let twice = vec![
            ("x".to_string(), VarRef::new("plant", "q1"), false),
            ("x".to_string(), VarRef::new("plant", "q2"), false),
        ];
        let e = resolve(&d, &[], &[], &twice).unwrap_err().to_string();
        assert!(e.contains("`x` is used twice"), "{e}");
        let time = vec![("time".to_string(), VarRef::new("plant", "q1"), false)];
        assert!(resolve(&d, &[], &[], &time).is_err());
    }

    #[test]
    fn wiring_errors_are_named() {
        let (p, m) = (plant(), mpc());
        let d = [("mpc", &m), ("plant", &p)];
        let err = |c: &[(VarRef, VarRef)], s: &[VarRef]| resolve(&d, c, s, &[]).unwrap_err();

        let e = err(&[conn("plant.q3", "mpc.q1_meas")], &[]);
        assert!(
            matches!(&e, CosimError::Import(ImportError::UnknownVariable { name, .. }) if name == "q3"),
            "{e}"
        );

        let e = err(&[conn("plant.tau1", "mpc.q1_meas")], &[]).to_string();
        assert!(
            e.contains("plant.tau1") && e.contains("starts at an output"),
            "{e}"
        );

        let e = err(&[conn("plant.q1", "plant.m1")], &[]).to_string();
        assert!(e.contains("plant.m1") && e.contains("parameter"), "{e}");

        let e = err(&[conn("mpc.status", "plant.tau1")], &[]).to_string();
        assert!(e.contains("Integer"), "{e}");

        let e = err(
            &[conn("mpc.tau1", "plant.tau1")],
            &[VarRef::new("plant", "tau1")],
        )
        .to_string();
        assert!(
            e.contains("plant.tau1 is driven twice") && e.contains("connection from mpc.tau1"),
            "{e}"
        );

        let e = err(&[conn("ctrl.u", "plant.tau1")], &[]).to_string();
        assert!(e.contains("`ctrl`"), "{e}");

        assert!(VarRef::parse("nodot").is_err());
        assert!(VarRef::parse(".x").is_err());
        assert_eq!(VarRef::parse("a.b.c").unwrap(), VarRef::new("a", "b.c"));
    }

    #[test]
    fn communication_points_do_not_drift() {
        let e = Experiment {
            start_time: 0.3,
            step_size: 0.1,
            n_steps: 1_000_000,
            tolerance: None,
        };
        // Accumulating t += h drifts away from t0 + k h.
        let mut t = e.start_time;
        for _ in 0..e.n_steps {
            t += e.step_size;
        }
        assert!(
            (t - 100_000.3).abs() > 1e-9,
            "accumulation drift {}",
            t - 100_000.3
        );
        assert!((e.stop_time() - 100_000.3).abs() <= 1.5e-11);
        assert_eq!(e.time(0), 0.3);
        assert!(Experiment {
            step_size: 0.0,
            ..e
        }
        .validate()
        .is_err());
        assert!(Experiment {
            step_size: f64::NAN,
            ..e
        }
        .validate()
        .is_err());
        // N = usize::MAX (N + 1 points wrap to 0) and an infinite stop
        // time are refused by name instead of indexing out of bounds later.
        let e_max = Experiment {
            n_steps: usize::MAX,
            ..e
        };
        let msg = e_max.validate().unwrap_err().to_string();
        assert!(
            msg.contains("18446744073709551615 steps") && msg.contains("overflows"),
            "{msg}"
        );
        let far = Experiment {
            step_size: 1e300,
            n_steps: usize::MAX - 1,
            ..e
        };
        assert!(far
            .validate()
            .unwrap_err()
            .to_string()
            .contains("not finite"));
    }

    #[test]
    fn a_trajectory_sink_collects_rows_in_order() {
        let mut t = Trajectory {
            names: vec![],
            time: vec![9.0],
            columns: vec![],
        };
        t.begin(&["a".into(), "b".into()]).unwrap();
        t.row(0.0, &[1.0, 2.0]).unwrap();
        t.row(0.5, &[3.0, 4.0]).unwrap();
        assert_eq!(t.time, [0.0, 0.5]);
        assert_eq!(t.column("b").unwrap(), [2.0, 4.0]);
    }
}
