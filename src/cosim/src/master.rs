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

mod experiment;
mod trajectory;
mod wiring;

use crate::error::CosimError;
pub use experiment::{Experiment, MAX_STEPS};
pub use trajectory::{RowSink, RunResult, Trajectory};
use twolink_fmi_import::model_description::{Causality, ModelDescription};
use twolink_fmi_import::{Instance, LogMessage};
pub use wiring::{check_connection, element_connections};
use wiring::{default_record, read_after_step, resolve, Driver, InstancePlan, Plan, RecordFrom};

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
        experiment.check()?;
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
                let scalar = p.input_vrs[j];
                let name = self.instances[i]
                    .model_description()
                    .variables
                    .iter()
                    .find(|v| v.scalar_ref() == scalar && v.causality == Causality::Input)
                    .map_or_else(|| format!("vr {scalar}"), |v| v.name.clone());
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
