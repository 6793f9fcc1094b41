//! An identification experiment on any Co-Simulation FMU: named Real inputs driven by
//! seeded excitations around an operating point, optionally closed by an output-feedback
//! stabiliser, named Real outputs recorded; the trajectory is what `twolink identify`
//! reads (fmpy's CSV layout: `time`, then the inputs, then the outputs).
//!
//! Input `i` at communication point `t_k`:
//!
//! ```text
//! u_i[k] = u_op_i + e_i[k]                                  (open loop)
//! u_i[k] = u_op_i + e_i[k] + Σ_j K_ij (y_op_j − y_j(t_k))   (with a stabiliser)
//! ```
//!
//! where `e_i` is channel `i` of [`crate::excitation::generate`] (so the same seed gives
//! the same excitation as every other experiment of the project) and `y_j(t_k)` the
//! output at `t_k`. The stabiliser is for plants that drift away when run open loop
//! (an integrator, an unstable or a marginally stable pole); the recorded inputs are the
//! ones applied, feedback included, which is what identification needs.

use crate::error::CosimError;
use crate::excitation::{self, Channel};
use crate::master::{CoSimulation, Experiment, RowSink, Source, Trajectory};
use std::path::Path;
use twolink_fmi_import::model_description::{Causality, ModelDescription, VarType};
use twolink_fmi_import::setting::Setting;
use twolink_fmi_import::Fmu;

/// The instance name the FMU gets in an experiment (appears in error messages).
pub const INSTANCE: &str = "plant";

/// Output feedback `u += K (y_op − y)` around the operating point.
#[derive(Debug, Clone, PartialEq)]
pub struct Stabiliser {
    /// `gain[i][j]`: from output `j` to input `i` (`inputs × outputs`).
    pub gain: Vec<Vec<f64>>,
    /// The outputs' operating point; `None`: their values at the start time.
    pub output_operating_point: Option<Vec<f64>>,
}

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentificationExperiment {
    /// Real inputs of the FMU driven by the excitation, in channel order.
    pub inputs: Vec<String>,
    /// Real outputs recorded (and fed back by the stabiliser).
    pub outputs: Vec<String>,
    /// One per input: the operating value `u_op` (as `offset`) and the excitation.
    pub channels: Vec<Channel>,
    pub stabiliser: Option<Stabiliser>,
    /// Parameters and start values, set in order before initialisation.
    pub settings: Vec<(String, Setting)>,
    pub seed: u64,
}

fn names_of(md: &ModelDescription, causality: Causality) -> String {
    let names: Vec<&str> = md
        .with_causality(causality)
        .filter(|v| v.var_type == VarType::Real)
        .map(|v| v.name.as_str())
        .collect();
    if names.is_empty() {
        "none".into()
    } else {
        names.join(", ")
    }
}

/// Check that `name` is a Real variable of the wanted causality, with a message that
/// lists what the FMU offers otherwise.
fn check_variable(md: &ModelDescription, name: &str, wanted: Causality) -> Result<(), CosimError> {
    let role = if wanted == Causality::Input {
        "input"
    } else {
        "output"
    };
    let Some(var) = md.variable(name) else {
        return Err(CosimError::Experiment {
            what: format!(
                "`{}` has no variable `{name}`; its Real {role}s are: {}",
                md.model_name,
                names_of(md, wanted)
            ),
        });
    };
    if var.var_type != VarType::Real {
        return Err(CosimError::Experiment {
            what: format!(
                "`{name}` is of type {}; experiments drive and record Real variables only \
                 (Real {role}s: {})",
                var.var_type.as_str(),
                names_of(md, wanted)
            ),
        });
    }
    if var.causality != wanted {
        return Err(CosimError::Experiment {
            what: format!(
                "`{name}` has causality {}, not {role} (Real {role}s: {})",
                var.causality.as_str(),
                names_of(md, wanted)
            ),
        });
    }
    Ok(())
}

impl IdentificationExperiment {
    /// Shapes and names against the model description, before anything runs.
    pub fn check(&self, md: &ModelDescription) -> Result<(), CosimError> {
        let bad = |what: String| CosimError::Experiment { what };
        if self.inputs.is_empty() || self.outputs.is_empty() {
            return Err(bad("give at least one input and one output".into()));
        }
        for name in &self.inputs {
            check_variable(md, name, Causality::Input)?;
        }
        for name in &self.outputs {
            check_variable(md, name, Causality::Output)?;
        }
        for (list, what) in [(&self.inputs, "input"), (&self.outputs, "output")] {
            for (i, name) in list.iter().enumerate() {
                if list[..i].contains(name) {
                    return Err(bad(format!("{what} `{name}` is listed twice")));
                }
            }
        }
        if self.channels.len() != self.inputs.len() {
            return Err(bad(format!(
                "{} excitation channels for {} inputs",
                self.channels.len(),
                self.inputs.len()
            )));
        }
        if let Some(s) = &self.stabiliser {
            let (nu, ny) = (self.inputs.len(), self.outputs.len());
            if s.gain.len() != nu || s.gain.iter().any(|row| row.len() != ny) {
                return Err(bad(format!(
                    "the stabiliser gain must be {nu} × {ny} (inputs × outputs)"
                )));
            }
            if s.gain.iter().flatten().any(|k| !k.is_finite()) {
                return Err(bad("the stabiliser gain has a non-finite entry".into()));
            }
            if let Some(y_op) = &s.output_operating_point {
                if y_op.len() != ny || y_op.iter().any(|y| !y.is_finite()) {
                    return Err(bad(format!(
                        "the output operating point needs {ny} finite values"
                    )));
                }
            }
        }
        Ok(())
    }

    /// Run the experiment on `fmu`: one row per communication point (N + 1 rows),
    /// columns the inputs as applied, then the outputs.
    pub fn run(
        &self,
        fmu: &Path,
        experiment: &Experiment,
        progress: impl FnMut(usize, usize),
    ) -> Result<Trajectory, CosimError> {
        Ok(self
            .cosimulation(fmu, experiment)?
            .run(experiment, progress)?
            .trajectory)
    }

    /// As [`IdentificationExperiment::run`], the rows streamed to `sink` (e.g. a CSV
    /// file) instead of collected: memory does not grow with the number of steps.
    pub fn run_into(
        &self,
        fmu: &Path,
        experiment: &Experiment,
        sink: &mut dyn RowSink,
        progress: impl FnMut(usize, usize),
    ) -> Result<(), CosimError> {
        self.cosimulation(fmu, experiment)?
            .run_into(experiment, sink, progress)?;
        Ok(())
    }

    /// The co-simulation of the experiment, ready to run.
    fn cosimulation(
        &self,
        fmu: &Path,
        experiment: &Experiment,
    ) -> Result<CoSimulation, CosimError> {
        let import = Fmu::load(fmu)?;
        self.check(import.model_description())?;
        // Logging on: some FMUs (PythonFMU's) send even their error messages only then.
        // The log is kept with the instance and shown only when a call fails.
        let mut plant = import.instantiate(INSTANCE, true)?;
        plant.apply(&self.settings)?;
        let samples = excitation::generate(
            &self.channels,
            experiment.n_steps + 1,
            experiment.step_size,
            self.seed,
        )?;
        let mut sim = CoSimulation::new();
        sim.add_instance(plant)?;
        for (i, (input, u)) in self.inputs.iter().zip(samples).enumerate() {
            let source = match &self.stabiliser {
                None => Source::Samples(u),
                Some(s) => {
                    let gain = s.gain[i].clone();
                    let outputs = self.outputs.clone();
                    let mut y_op = s.output_operating_point.clone();
                    Source::Function(Box::new(move |k, _t, view| {
                        let y: Vec<f64> = outputs
                            .iter()
                            .map(|o| view.get(INSTANCE, o).unwrap_or(f64::NAN))
                            .collect();
                        // Without a given operating point, hold the outputs at t0.
                        let y_op = y_op.get_or_insert_with(|| y.clone());
                        // Summed onto u[k] term by term, in output order: a joint PD
                        // (gains on q_j and dq_j) computes u + Kp (q_op − q) − Kd q̇.
                        gain.iter()
                            .zip(y_op.iter().zip(&y))
                            .fold(u[k], |u, (k, (r, y))| u + k * (r - y))
                    }))
                }
            };
            sim.set_source(&format!("{INSTANCE}.{input}"), source)?;
        }
        for name in self.inputs.iter().chain(&self.outputs) {
            sim.record(name, &format!("{INSTANCE}.{name}"))?;
        }
        Ok(sim)
    }
}
