//! The MPC FMU: the linear MPC of `twolink-mpc` as an FMI 2.0 co-simulation FMU for any
//! identified model; the arm's `twolink_mpc` is one instance of it.
//!
//! A thin adapter over `twolink-mpc` (imported as `controller`), holding its `Mpc`: on
//! one model for a model file, gain-scheduled for a model-set file. Its variable table is
//! not declared here: [`twolink_mpc_interface::table`] builds it from the model file and
//! signal table in the FMU's `resources/` at `fmi2Instantiate` (the same function
//! `twolink package --mpc-model` writes `modelDescription.xml` from), so the variables
//! follow the model's signals (`<y>_meas`, `<y>_ref`, `<u>`, …) and the fields below are
//! vectors sized from it. The binary's built-in table is the arm's (the model and signal
//! table of `fmu/mpc/resources/`, compiled in), used when the resources hold no model. Timing: the controller
//! samples at `t0 + k·Ts`; every output is a function of the instance's state and the
//! current input values only, never of whether or when an input was set:
//!
//! - **at a communication point that is a sample instant** the torque outputs depend
//!   directly on the inputs (declared as `dependencies`): reading `tau*` returns the move
//!   computed from the current `q*_meas` / `q*_ref`, and `fmi2DoStep` from that point
//!   commits exactly that move (the estimator advances);
//! - **between sample instants** the committed move is held (zero-order hold);
//! - **a sample instant strictly inside a communication step** runs on the inputs held
//!   over the step (FMI inputs are constant over a step): the first such sample of a step
//!   that started after the previous sample takes them as a new measurement; any later
//!   sample inside the same step has no new measurement to use and is an estimator time
//!   update with the move held. A move computed inside a step is the output at its end.
//!
//! So any positive step size works: h dividing Ts samples at communication points;
//! h = k·Ts measures every k-th sample and predicts the others; other h measure each
//! sample on inputs at most h old.

mod stdout_buffer;

use controller::{DisturbanceModel, ModelFileContent, Mpc, MpcSettings, MpcState, ReferenceTable};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use twolink_fmi2::{
    read_resource, FmuError, InstanceContext, Logger, Model, ModelInfo, RestoredState,
    ValueReference, Variables,
};
use twolink_lti::StateSpaceModel;
use twolink_mpc_interface::{
    common, InputField, Layout, OutputField, Slot, INTERFACE_RESOURCE, MAX_INTERFACE_BYTES,
    MODEL_RESOURCE,
};

/// Memory budget of one instance's controller (README, "twolink_mpc"): settings or a
/// restored state whose condensed QP would need more are refused with fmi2Error.
pub const MEMORY_BUDGET_BYTES: u64 = controller::DEFAULT_MEMORY_BUDGET_BYTES;
/// Largest model text an instance keeps (and accepts in a restored state).
pub const MAX_MODEL_TEXT_BYTES: usize = 16 << 20;

/// The arm's model and signal table, compiled in: the built-in table
/// ([`arm_info`]), and what `twolink package` ships in `twolink_mpc.fmu`'s resources.
const ARM_MODEL: &str = include_str!("../resources/model.json");
const ARM_INTERFACE: &str = include_str!("../resources/interface.json");

/// The arm's variable table (`twolink_mpc`): [`twolink_mpc_interface::table`] of the
/// arm's model (outputs q1, q2; inputs tau1, tau2) and signal table.
pub fn arm_info() -> &'static ModelInfo {
    twolink_mpc_interface::table(ARM_MODEL, ARM_INTERFACE)
        .expect("the compiled-in arm model and signal table make a table (tested)")
}

/// Value references of the arm's `twolink_mpc` (by the layout of
/// [`twolink_mpc_interface::Layout`]), for tests and hosts that address it directly.
pub mod vr {
    use twolink_fmi2::ValueReference;
    pub use twolink_mpc_interface::common::*;
    use twolink_mpc_interface::{InputField as I, Layout, OutputField as O};
    pub const Q1_MEAS: ValueReference = Layout::output(0, O::Meas);
    pub const Q2_MEAS: ValueReference = Layout::output(1, O::Meas);
    pub const Q1_REF: ValueReference = Layout::output(0, O::Ref);
    pub const Q2_REF: ValueReference = Layout::output(1, O::Ref);
    pub const Q1_REF_ACTIVE: ValueReference = Layout::output(0, O::RefActive);
    pub const Q2_REF_ACTIVE: ValueReference = Layout::output(1, O::RefActive);
    pub const Q1_MIN: ValueReference = Layout::output(0, O::Min);
    pub const Q1_MAX: ValueReference = Layout::output(0, O::Max);
    pub const Q2_MIN: ValueReference = Layout::output(1, O::Min);
    pub const Q2_MAX: ValueReference = Layout::output(1, O::Max);
    pub const Q1_SCALE: ValueReference = Layout::output(0, O::Scale);
    pub const Q2_SCALE: ValueReference = Layout::output(1, O::Scale);
    pub const WY1: ValueReference = Layout::output(0, O::Weight);
    pub const WY2: ValueReference = Layout::output(1, O::Weight);
    pub const TAU1: ValueReference = Layout::input(0, I::Value);
    pub const TAU2: ValueReference = Layout::input(1, I::Value);
    pub const TAU1_MIN: ValueReference = Layout::input(0, I::Min);
    pub const TAU1_MAX: ValueReference = Layout::input(0, I::Max);
    pub const TAU2_MIN: ValueReference = Layout::input(1, I::Min);
    pub const TAU2_MAX: ValueReference = Layout::input(1, I::Max);
    pub const DTAU1_MAX: ValueReference = Layout::input(0, I::RateMax);
    pub const DTAU2_MAX: ValueReference = Layout::input(1, I::RateMax);
    pub const TAU1_SCALE: ValueReference = Layout::input(0, I::Scale);
    pub const TAU2_SCALE: ValueReference = Layout::input(1, I::Scale);
    pub const TAU1_START: ValueReference = Layout::input(0, I::Start);
    pub const TAU2_START: ValueReference = Layout::input(1, I::Start);
    pub const WU1: ValueReference = Layout::input(0, I::Weight);
    pub const WU2: ValueReference = Layout::input(1, I::Weight);
    pub const WDU1: ValueReference = Layout::input(0, I::RateWeight);
    pub const WDU2: ValueReference = Layout::input(1, I::RateWeight);
}

/// See [`stdout_buffer`]: std's stdout buffer, which Clarabel makes std allocate, is
/// given back when the host unloads the library.
#[global_allocator]
static ALLOCATOR: stdout_buffer::ReclaimingAllocator = stdout_buffer::ReclaimingAllocator;

/// The controller object (an `Mpc` on one model or on a model set) is
/// rebuilt (not cloned) after an FMU state is restored: it holds Clarabel workspaces. Its
/// dynamic state lives in `ControllerFmu::controller_state`.
#[derive(Default)]
struct Runtime(Option<Box<Mpc>>);

impl Clone for Runtime {
    fn clone(&self) -> Self {
        Runtime(None)
    }
}

/// Largest reference file read (bytes): a table of 10 million rows of three numbers.
const MAX_REFERENCE_FILE_BYTES: u64 = 512 << 20;

/// Read `path` as a reference table: a regular file of bounded size (a FIFO or a device
/// would block or never end).
fn read_reference_file(path: &str) -> Result<String, FmuError> {
    twolink_files::read_to_string_bounded(std::path::Path::new(path), MAX_REFERENCE_FILE_BYTES)
        .map_err(|e| {
            FmuError::error(format!(
                "reference_file `{path}`: cannot read it: {}",
                e.into_reason()
            ))
        })
}

/// A reference table's text as a table with the model's columns `time, <y>_ref, …`.
fn parse_reference_table(
    text: &str,
    model: &StateSpaceModel,
    file: &str,
) -> Result<ReferenceTable, FmuError> {
    let columns = twolink_mpc_interface::reference_columns(model);
    let columns: Vec<&str> = columns.iter().map(String::as_str).collect();
    ReferenceTable::from_csv_str(text, &columns)
        .map_err(|e| FmuError::error(format!("reference_file `{file}`: {e}")))
}

/// The model text with its signals in this FMU's order, matched by name: a model file
/// that lists the FMU's signals in another order is reordered (its B, C, … follow their
/// names), one with other names is refused, naming both lists. A model set must list
/// them in the FMU's order (its local models share a state basis built on that order). A
/// model with other numbers of signals is left to the shape check, which says so.
fn in_signal_order(json: String, origin: &str, info: &ModelInfo) -> Result<String, FmuError> {
    let (outputs, inputs) = twolink_mpc_interface::signals(info);
    let Ok(content) = ModelFileContent::from_json(&json, origin) else {
        return Ok(json); // the parse error is reported by the build, with its reason
    };
    let model = content.model();
    if (&model.outputs, &model.inputs) == (&outputs, &inputs)
        || model.ny() != outputs.len()
        || model.nu() != inputs.len()
    {
        return Ok(json);
    }
    let refused = |why: &str| {
        FmuError::error(format!(
            "{origin} lists inputs {:?} and outputs {:?}; this FMU's are {inputs:?} and \
             {outputs:?} (resources/model.json): {why}",
            model.inputs, model.outputs
        ))
    };
    match &content {
        ModelFileContent::Set(_) => Err(refused(
            "a model set must list the FMU's signals in its order",
        )),
        ModelFileContent::Single(m) => m
            .with_signal_order(&inputs, &outputs)
            .map(|reordered| reordered.to_json())
            .map_err(|_| refused("the MPC matches signals by name, and these are others")),
    }
}

/// The move computed for the current sample instant, not yet committed.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Pending {
    inputs: Vec<f64>,
    /// The controller state before this sample, to recompute if the inputs change.
    state_before: MpcState,
}

#[derive(Clone, Serialize, Deserialize)]
pub struct ControllerFmu {
    // parameters
    np: i32,
    nu: i32,
    ts: f64,
    ecr_weight: f64,
    /// [input, disturbance, measurement] noise variances of the estimator.
    noise: [f64; 3],
    model_path: String,
    reference_file: String,
    preview: bool,
    disturbance_model: String,
    start_at_rest: bool,
    // per output (ny each): weights, soft bounds, scale factors (0: the model's span)
    wy: Vec<f64>,
    y_min: Vec<f64>,
    y_max: Vec<f64>,
    y_scale: Vec<f64>,
    // per input (nu each): weights, hard bounds, scale factors, start_at_rest inputs
    wu: Vec<f64>,
    wdu: Vec<f64>,
    u_min: Vec<f64>,
    u_max: Vec<f64>,
    du_max: Vec<f64>,
    u_scale: Vec<f64>,
    u_start: Vec<f64>,
    /// The inputs: the ny measurements, then the ny references.
    inputs: Vec<f64>,
    // outputs
    /// The moves (absolute), nu.
    u: Vec<f64>,
    solve_time: f64,
    slack: f64,
    qp_status: i32,
    qp_iterations: i32,
    /// The reference at the last sample instant, ny.
    reference_now: Vec<f64>,
    // timing and controller state
    start_time: f64,
    samples_done: u64,
    pending: Option<Pending>,
    /// Which local model holds the estimate (always 0 for a single model file) and its
    /// estimator state.
    controller_state: Option<MpcState>,
    /// The model (or model-set) text as loaded, so a restored state can rebuild the
    /// controller.
    model_json: Option<String>,
    /// The reference table's text as read (`reference_file`), so a restored state can
    /// rebuild the table.
    reference_text: Option<String>,
    #[serde(skip)]
    reference_table: Option<Arc<ReferenceTable>>,
    #[serde(skip)]
    runtime: Runtime,
}

impl ControllerFmu {
    fn settings(&self, model: &StateSpaceModel) -> MpcSettings {
        let mut s = MpcSettings::for_model(model);
        s.ts = Some(self.ts);
        s.prediction_horizon = self.np.max(0) as usize;
        s.control_horizon = self.nu.max(0) as usize;
        s.output_weights = self.wy.clone();
        s.input_weights = self.wu.clone();
        s.input_rate_weights = self.wdu.clone();
        s.u_min = self.u_min.clone();
        s.u_max = self.u_max.clone();
        s.du_min = self.du_max.iter().map(|d| -d).collect();
        s.du_max = self.du_max.clone();
        s.y_min = self.y_min.clone();
        s.y_max = self.y_max.clone();
        s.ecr_weight = self.ecr_weight;
        s.estimator.input_noise_variance = self.noise[0];
        s.estimator.disturbance_noise_variance = self.noise[1];
        s.estimator.measurement_noise_variance = self.noise[2];
        s.estimator.disturbance_model = self.disturbance();
        // 0 keeps the default of `for_model`: the model file's span, else 1.
        for (slot, &given) in s
            .input_scale
            .iter_mut()
            .chain(s.output_scale.iter_mut())
            .zip(self.u_scale.iter().chain(&self.y_scale))
        {
            if given > 0.0 {
                *slot = given;
            }
        }
        s
    }

    /// `disturbance_model` as the library's enum (validated by [`Self::build`]).
    fn disturbance(&self) -> DisturbanceModel {
        if self.disturbance_model == "input" {
            DisturbanceModel::Input
        } else {
            DisturbanceModel::Output
        }
    }

    fn build(&self, json: &str, origin: &str) -> Result<Mpc, FmuError> {
        let (content, settings) = self.checked_settings(json, origin)?;
        // Before the solver's print target initialises std's stdout (stdout_buffer).
        stdout_buffer::initialise();
        Mpc::from_content(content, settings).map_err(|e| FmuError::error(format!("{origin}: {e}")))
    }

    /// The model file or model set in `json` and the controller settings for it (from
    /// its first local model), checked (shapes, the settings' rules, the memory budget)
    /// without building anything large.
    fn checked_settings(
        &self,
        json: &str,
        origin: &str,
    ) -> Result<(ModelFileContent, MpcSettings), FmuError> {
        if !["input", "output"].contains(&self.disturbance_model.as_str()) {
            return Err(FmuError::error(format!(
                "disturbance_model `{}`: must be \"output\" or \"input\"",
                self.disturbance_model
            )));
        }
        let content = ModelFileContent::from_json(json, origin).map_err(|e| {
            // Every refusal names the file (a parse error does already).
            let reason = e.to_string();
            if reason.contains(origin) {
                FmuError::error(format!("model: {reason}"))
            } else {
                FmuError::error(format!("model {origin}: {reason}"))
            }
        })?;
        let (model, local_models) = (content.model(), content.local_models());
        let layout = self.layout();
        if model.nu() != layout.nu || model.ny() != layout.ny {
            let what = match content {
                ModelFileContent::Set(_) => "model set",
                ModelFileContent::Single(_) => "model",
            };
            return Err(FmuError::error(format!(
                "{what} {origin} has {} inputs and {} outputs; this FMU's variables are for {} \
                 and {} (the model of its resources/model.json)",
                model.nu(),
                model.ny(),
                layout.nu,
                layout.ny
            )));
        }
        let settings = self.settings(model);
        // Size the condensed QP before building it: an allocation that cannot succeed
        // aborts the host, which no error handling can catch. A model set builds one
        // controller per local model, so each gets its share of the budget.
        let budget = MEMORY_BUDGET_BYTES / local_models as u64;
        settings
            .check_memory_budget(model.nx(), model.nu(), model.ny(), budget)
            .map_err(|e| {
                let share = if local_models > 1 {
                    format!(
                        " (the share of each of the set's {local_models} local controllers \
                         in the instance's budget of {})",
                        twolink_lti::message::bytes(MEMORY_BUDGET_BYTES)
                    )
                } else {
                    String::new()
                };
                FmuError::error(format!("{origin}: {e}{share}"))
            })?;
        settings
            .validate(model.nu(), model.ny())
            .map_err(|e| FmuError::error(format!("{origin}: {e}")))?;
        Ok((content, settings))
    }

    /// The controller, rebuilt from the stored model text and state after a restore.
    fn controller(&mut self) -> Result<&mut Mpc, FmuError> {
        if self.runtime.0.is_none() {
            let json = self
                .model_json
                .clone()
                .ok_or_else(|| FmuError::error("no model loaded"))?;
            let mut mpc = self.build(&json, "restored model")?;
            if let Some(state) = self.controller_state.clone() {
                mpc.set_state(state)
                    .map_err(|e| FmuError::error(format!("restored controller state: {e}")))?;
            }
            self.runtime.0 = Some(Box::new(mpc));
        }
        Ok(self.runtime.0.as_mut().expect("just built"))
    }

    /// The reference table, parsed again from its stored text after a restore.
    fn table(&mut self) -> Result<Option<Arc<ReferenceTable>>, FmuError> {
        if self.reference_table.is_none() {
            if let Some(text) = self.reference_text.clone() {
                let model = self.controller()?.model().clone();
                let table = parse_reference_table(&text, &model, &self.reference_file)?;
                self.reference_table = Some(Arc::new(table));
            }
        }
        Ok(self.reference_table.clone())
    }

    /// The value-reference layout of this instance's table (from its vectors, which
    /// `instantiate` sizes from the table).
    fn layout(&self) -> Layout {
        Layout {
            ny: self.wy.len(),
            nu: self.wu.len(),
        }
    }

    /// The references of the sample at `time`: writes the reference at `t_k` (shown as
    /// `q*_ref_active`) into `reference_now` and returns the rows the QP tracks — the
    /// table at `t_k + i·Ts`, i = 1..Np, with preview; its value at `t_k`, held,
    /// without; `None` without a table, where the QP tracks `reference_now` (the q*_ref
    /// inputs), held.
    fn references(&mut self, time: f64) -> Result<Option<Vec<f64>>, FmuError> {
        let ny = self.layout().ny;
        let Some(table) = self.table()? else {
            // No table: the reference is the input, copied into the existing buffer
            // (this runs every sample; no allocation).
            let (inputs, now) = (&self.inputs, &mut self.reference_now);
            now.clear();
            now.extend_from_slice(&inputs[ny..]);
            return Ok(None);
        };
        let sampled = table.sample(time);
        self.reference_now.clear();
        self.reference_now.extend_from_slice(&sampled[..ny]);
        if self.preview {
            let np = usize::try_from(self.np).unwrap_or(1).max(1);
            Ok(Some(table.preview_rows(time, self.ts, np)))
        } else {
            Ok(Some(sampled))
        }
    }

    /// Simulation time of sample `index` (for the reference table).
    fn sample_time(&self, index: u64) -> f64 {
        self.start_time + self.sample_offset(index)
    }

    /// Offset of sample `index` from the start time: samples are counted from t0 as
    /// integers, so only this one product is rounded, whatever t0 is.
    fn sample_offset(&self, index: u64) -> f64 {
        index as f64 * self.ts
    }

    /// `time` as an offset from the start time, and how close two offsets must be to
    /// be the same instant ([`twolink_fmi2::instant_tolerance`]: relative to the time
    /// elapsed, not to |t|, so t0 = 1.7e9 s samples exactly as t0 = 0 does).
    fn offset_and_tolerance(&self, time: f64) -> (f64, f64) {
        (
            time - self.start_time,
            twolink_fmi2::instant_tolerance(self.start_time, time),
        )
    }

    /// True when `time` is the next (not yet committed) sample instant.
    fn at_sample(&self, time: f64) -> bool {
        let (offset, tolerance) = self.offset_and_tolerance(time);
        (offset - self.sample_offset(self.samples_done)).abs() <= tolerance
    }

    /// Index (from t0) of the first sample instant at or after `time`, within the
    /// tolerance. An error beyond 2^53 samples, where indices stop being exact.
    fn sample_index_from(&self, time: f64) -> Result<u64, FmuError> {
        const EXACT: f64 = (1u64 << 53) as f64;
        let (offset, tolerance) = self.offset_and_tolerance(time);
        let from = offset - tolerance;
        if from <= 0.0 {
            return Ok(0);
        }
        let estimate = (from / self.ts).ceil();
        if estimate.is_nan() || estimate >= EXACT {
            return Err(FmuError::error(format!(
                "t = {time} s is {estimate:e} samples of Ts = {} s after the start: more \
                 than 2^53, beyond exact counting",
                self.ts
            )));
        }
        // Correct the division's rounding so that exactly the products index·Ts decide.
        let mut index = estimate as u64;
        while index > 0 && self.sample_offset(index - 1) >= from {
            index -= 1;
        }
        while self.sample_offset(index) < from {
            index += 1;
        }
        Ok(index)
    }

    /// Index of the first sample instant at or after `time` not yet committed.
    fn first_sample_from(&self, time: f64) -> Result<u64, FmuError> {
        Ok(self.sample_index_from(time)?.max(self.samples_done))
    }

    /// Store a step's move and diagnostics as the outputs.
    fn show(&mut self, step: &controller::MpcStep) {
        self.u.clone_from(&step.u);
        self.solve_time = step.solve_time;
        self.slack = step.slack;
        self.qp_status = step.status.code();
        self.qp_iterations = i32::try_from(step.iterations).unwrap_or(i32::MAX);
    }

    /// Compute (or recompute) the move of the current sample from the current inputs.
    fn ensure_pending(&mut self, log: &Logger) -> Result<(), FmuError> {
        if self
            .pending
            .as_ref()
            .is_some_and(|p| p.inputs == self.inputs)
        {
            return Ok(());
        }
        let restore = self.pending.take();
        let mpc = self.controller()?;
        // The previous sample's input buffer is reused: this runs once per sample.
        let mut inputs = Vec::new();
        if let Some(previous) = restore {
            mpc.set_state(previous.state_before)
                .map_err(|e| FmuError::error(format!("controller state: {e}")))?;
            inputs = previous.inputs;
        }
        let state_before = mpc.state().clone();
        inputs.clone_from(&self.inputs);
        self.run_sample(log)?;
        self.pending = Some(Pending {
            inputs,
            state_before,
        });
        Ok(())
    }

    /// One controller sample on the current inputs: the estimator advances and the move
    /// becomes the output.
    fn run_sample(&mut self, log: &Logger) -> Result<(), FmuError> {
        let sample = self.samples_done;
        let table_reference = self.references(self.sample_time(sample))?;
        let start_at_rest = sample == 0 && self.start_at_rest;
        let ny = self.layout().ny;
        // Moved out for the call (the controller borrows `self` mutably) and put back
        // below whatever the outcome, instead of cloned every sample.
        let (inputs, u_start) = (
            std::mem::take(&mut self.inputs),
            std::mem::take(&mut self.u_start),
        );
        let reference_now = std::mem::take(&mut self.reference_now);
        let reference = table_reference.as_deref().unwrap_or(&reference_now);
        let stepped = self.controller().and_then(|mpc| {
            if start_at_rest {
                mpc.start_at_rest(&inputs[..ny], &u_start)
                    .map_err(|e| FmuError::error(format!("start_at_rest: {e}")))?;
            } else if sample == 0 {
                // An integrating plant rests wherever it is (no-op for other models).
                mpc.start_from_measurement(&inputs[..ny])
                    .map_err(|e| FmuError::error(format!("start: {e}")))?;
            }
            mpc.step_with_preview(&inputs[..ny], reference)
                .map_err(|e| FmuError::error(e.to_string()))
        });
        (self.inputs, self.u_start, self.reference_now) = (inputs, u_start, reference_now);
        let step = stepped?;
        let mpc = self.controller()?;
        let state = mpc.state().clone();
        if let Some(warning) = &step.warning {
            log.warning(&format!("sample {sample}: {warning}"));
        }
        self.controller_state = Some(state);
        self.show(&step);
        Ok(())
    }
}

impl ControllerFmu {
    /// The hidden fields of a restored state, against the model text it carries: the
    /// counters agree with the time (samples are counted from t0), the controller
    /// states have the model's lengths and finite entries, and the controller the state
    /// implies fits the memory budget.
    fn check_hidden_fields(&self, restored: &RestoredState) -> Result<(), String> {
        let Some(json) = &self.model_json else {
            if restored.initialized == Some(true) {
                return Err("an initialised state without a model".into());
            }
            if self.samples_done != 0 || self.pending.is_some() || self.controller_state.is_some() {
                return Err("controller state present before initialisation".into());
            }
            return Ok(());
        };
        if restored.initialized == Some(false) {
            return Err("a model is loaded, but the state is before initialisation".into());
        }
        if json.len() > MAX_MODEL_TEXT_BYTES {
            return Err(format!(
                "the model text is {} bytes, more than {MAX_MODEL_TEXT_BYTES}",
                json.len()
            ));
        }
        if self.start_time != restored.start_time {
            return Err(format!(
                "the controller's start time {} differs from the FMU's {}",
                self.start_time, restored.start_time
            ));
        }
        let (content, _) = self
            .checked_settings(json, "restored model")
            .map_err(|e| e.message)?;
        let (model, local_models) = (content.model(), content.local_models());
        // One integrator per output, or per input with input disturbances.
        let disturbances = match self.disturbance() {
            DisturbanceModel::Input => model.nu(),
            _ => model.ny(),
        };
        let (n, nu) = (model.nx() + disturbances, model.nu());
        if let Some(text) = &self.reference_text {
            if text.len() as u64 > MAX_REFERENCE_FILE_BYTES {
                return Err(format!(
                    "the reference table is {} bytes, more than {MAX_REFERENCE_FILE_BYTES}",
                    text.len()
                ));
            }
            let columns = twolink_mpc_interface::reference_columns(model);
            let columns: Vec<&str> = columns.iter().map(String::as_str).collect();
            ReferenceTable::from_csv_str(text, &columns)
                .map_err(|e| format!("the reference table: {e}"))?;
        }
        // Every per-signal vector has the model's length (the table's variables, which
        // the glue has read back, are at most these).
        let ny = model.ny();
        let lengths = [
            ("wy", self.wy.len(), ny),
            ("y_min", self.y_min.len(), ny),
            ("y_max", self.y_max.len(), ny),
            ("y_scale", self.y_scale.len(), ny),
            ("reference_now", self.reference_now.len(), ny),
            ("inputs", self.inputs.len(), 2 * ny),
            ("wu", self.wu.len(), nu),
            ("wdu", self.wdu.len(), nu),
            ("u_min", self.u_min.len(), nu),
            ("u_max", self.u_max.len(), nu),
            ("du_max", self.du_max.len(), nu),
            ("u_scale", self.u_scale.len(), nu),
            ("u_start", self.u_start.len(), nu),
            ("u", self.u.len(), nu),
        ];
        if let Some((what, got, want)) = lengths.iter().find(|(_, got, want)| got != want) {
            return Err(format!("{what} has {got} entries, the model needs {want}"));
        }
        if let Some(v) = self.reference_now.iter().find(|v| !v.is_finite()) {
            return Err(format!("the active reference {v} is not finite"));
        }
        let check_state = |what: &str, state: &MpcState, steps: u64| {
            if state.model >= local_models {
                return Err(format!(
                    "{what} is held by local model {}, the model file has {local_models}",
                    state.model
                ));
            }
            if state.x_predicted.len() != n || state.u_last.len() != nu {
                return Err(format!(
                    "{what} has {} + {} entries, the model needs {n} + {nu}",
                    state.x_predicted.len(),
                    state.u_last.len()
                ));
            }
            if let Some(v) = state
                .x_predicted
                .iter()
                .chain(&state.u_last)
                .find(|v| !v.is_finite())
            {
                return Err(format!("{what} has a non-finite entry {v}"));
            }
            if state.steps != steps {
                return Err(format!(
                    "{what} counts {} samples, the FMU {steps}",
                    state.steps
                ));
            }
            Ok(())
        };
        let Some(state) = &self.controller_state else {
            return Err("a model is loaded but the controller state is missing".into());
        };
        let pending = u64::from(self.pending.is_some());
        check_state(
            "the controller state",
            state,
            self.samples_done.saturating_add(pending),
        )?;
        if let Some(p) = &self.pending {
            check_state(
                "the pending sample's state",
                &p.state_before,
                self.samples_done,
            )?;
            if p.inputs.len() != 2 * ny {
                return Err(format!(
                    "the pending sample has {} inputs, the model needs {}",
                    p.inputs.len(),
                    2 * ny
                ));
            }
            if let Some(v) = p.inputs.iter().find(|v| !v.is_finite()) {
                return Err(format!("the pending sample's input {v} is not finite"));
            }
        }
        if restored.initialized == Some(true) {
            let expected = self
                .sample_index_from(restored.time)
                .map_err(|e| e.message)?;
            // A step shorter than the instant tolerance after a committed sample ends at
            // the same instant as that sample: do_step has counted it (`first_sample_from`
            // never goes below samples_done), the time has not passed it.
            let (offset, tolerance) = self.offset_and_tolerance(restored.time);
            let just_committed = self.samples_done == expected + 1
                && (offset - self.sample_offset(expected)).abs() <= tolerance;
            if self.samples_done != expected && !just_committed {
                return Err(format!(
                    "{} samples done, but t = {} s is {expected} samples of Ts = {} s after \
                     the start",
                    self.samples_done, restored.time, self.ts
                ));
            }
        }
        Ok(())
    }
}

/// Where each variable of the table lives: the table's value-reference layout
/// ([`Layout`]) mapped to the fields. A value reference the layout does not know, or of
/// another type, answers `None`/`false` (the glue reports it).
impl ControllerFmu {
    fn real_slot(&self, vr: ValueReference) -> Option<&f64> {
        let ny = self.layout().ny;
        Some(match self.layout().slot(vr)? {
            Slot::Common(common::TS) => &self.ts,
            Slot::Common(common::ECR_WEIGHT) => &self.ecr_weight,
            Slot::Common(common::INPUT_NOISE) => &self.noise[0],
            Slot::Common(common::DISTURBANCE_NOISE) => &self.noise[1],
            Slot::Common(common::MEASUREMENT_NOISE) => &self.noise[2],
            Slot::Common(common::SOLVE_TIME) => &self.solve_time,
            Slot::Common(common::SLACK) => &self.slack,
            Slot::Common(_) => return None,
            Slot::Output(i, field) => match field {
                OutputField::Meas => self.inputs.get(i)?,
                OutputField::Ref => self.inputs.get(ny + i)?,
                OutputField::RefActive => self.reference_now.get(i)?,
                OutputField::Min => self.y_min.get(i)?,
                OutputField::Max => self.y_max.get(i)?,
                OutputField::Scale => self.y_scale.get(i)?,
                OutputField::Weight => self.wy.get(i)?,
            },
            Slot::Input(j, field) => match field {
                InputField::Value => self.u.get(j)?,
                InputField::Min => self.u_min.get(j)?,
                InputField::Max => self.u_max.get(j)?,
                InputField::RateMax => self.du_max.get(j)?,
                InputField::Scale => self.u_scale.get(j)?,
                InputField::Start => self.u_start.get(j)?,
                InputField::Weight => self.wu.get(j)?,
                InputField::RateWeight => self.wdu.get(j)?,
            },
        })
    }

    fn real_slot_mut(&mut self, vr: ValueReference) -> Option<&mut f64> {
        let ny = self.layout().ny;
        Some(match self.layout().slot(vr)? {
            Slot::Common(common::TS) => &mut self.ts,
            Slot::Common(common::ECR_WEIGHT) => &mut self.ecr_weight,
            Slot::Common(common::INPUT_NOISE) => &mut self.noise[0],
            Slot::Common(common::DISTURBANCE_NOISE) => &mut self.noise[1],
            Slot::Common(common::MEASUREMENT_NOISE) => &mut self.noise[2],
            // Outputs are computed, never set (the glue refuses before asking).
            Slot::Common(_) | Slot::Output(_, OutputField::RefActive) => return None,
            Slot::Input(_, InputField::Value) => return None,
            Slot::Output(i, field) => match field {
                OutputField::Meas => self.inputs.get_mut(i)?,
                OutputField::Ref => self.inputs.get_mut(ny + i)?,
                OutputField::Min => self.y_min.get_mut(i)?,
                OutputField::Max => self.y_max.get_mut(i)?,
                OutputField::Scale => self.y_scale.get_mut(i)?,
                OutputField::Weight => self.wy.get_mut(i)?,
                OutputField::RefActive => return None,
            },
            Slot::Input(j, field) => match field {
                InputField::Min => self.u_min.get_mut(j)?,
                InputField::Max => self.u_max.get_mut(j)?,
                InputField::RateMax => self.du_max.get_mut(j)?,
                InputField::Scale => self.u_scale.get_mut(j)?,
                InputField::Start => self.u_start.get_mut(j)?,
                InputField::Weight => self.wu.get_mut(j)?,
                InputField::RateWeight => self.wdu.get_mut(j)?,
                InputField::Value => return None,
            },
        })
    }
}

impl Variables for ControllerFmu {
    fn get_real(&self, vr: ValueReference) -> Option<f64> {
        self.real_slot(vr).copied()
    }
    fn set_real(&mut self, vr: ValueReference, value: f64) -> bool {
        self.real_slot_mut(vr).map(|slot| *slot = value).is_some()
    }
    fn get_integer(&self, vr: ValueReference) -> Option<i32> {
        match vr {
            common::NP => Some(self.np),
            common::NU => Some(self.nu),
            common::QP_STATUS => Some(self.qp_status),
            common::QP_ITERATIONS => Some(self.qp_iterations),
            _ => None,
        }
    }
    fn set_integer(&mut self, vr: ValueReference, value: i32) -> bool {
        let slot = match vr {
            common::NP => &mut self.np,
            common::NU => &mut self.nu,
            _ => return false,
        };
        *slot = value;
        true
    }
    fn get_boolean(&self, vr: ValueReference) -> Option<bool> {
        match vr {
            common::PREVIEW => Some(self.preview),
            common::START_AT_REST => Some(self.start_at_rest),
            _ => None,
        }
    }
    fn set_boolean(&mut self, vr: ValueReference, value: bool) -> bool {
        let slot = match vr {
            common::PREVIEW => &mut self.preview,
            common::START_AT_REST => &mut self.start_at_rest,
            _ => return false,
        };
        *slot = value;
        true
    }
    fn get_string(&self, vr: ValueReference) -> Option<String> {
        match vr {
            common::REFERENCE_FILE => Some(self.reference_file.clone()),
            common::DISTURBANCE_MODEL => Some(self.disturbance_model.clone()),
            common::MODEL_PATH => Some(self.model_path.clone()),
            _ => None,
        }
    }
    fn set_string(&mut self, vr: ValueReference, value: &str) -> bool {
        let slot = match vr {
            common::REFERENCE_FILE => &mut self.reference_file,
            common::DISTURBANCE_MODEL => &mut self.disturbance_model,
            common::MODEL_PATH => &mut self.model_path,
            _ => return false,
        };
        value.clone_into(slot);
        true
    }
}

impl Model for ControllerFmu {
    fn built_in_info() -> &'static ModelInfo {
        arm_info()
    }

    /// The table of `resources/model.json` and `resources/interface.json` (the arm's
    /// signal table when the resources have none); the built-in arm table when there are
    /// no resources or they hold no model (then `model_path` must name one).
    fn info_from_resources(
        resources: Option<&Path>,
        log: &Logger,
    ) -> Result<&'static ModelInfo, FmuError> {
        let Some(dir) = resources else {
            return Ok(arm_info());
        };
        let model_path = dir.join(MODEL_RESOURCE);
        if !model_path.exists() {
            log.debug(&format!(
                "no {}: the built-in table (the arm's twolink_mpc)",
                model_path.display()
            ));
            return Ok(arm_info());
        }
        let model = twolink_lti::read_model_text(&model_path)
            .map_err(|e| FmuError::error(format!("resources/{MODEL_RESOURCE}: {e}")))?;
        let interface_path = dir.join(INTERFACE_RESOURCE);
        let interface = if interface_path.exists() {
            twolink_files::read_to_string_bounded(&interface_path, MAX_INTERFACE_BYTES)
                .map_err(|e| FmuError::error(e.to_string()))?
        } else {
            ARM_INTERFACE.to_string()
        };
        twolink_mpc_interface::table(&model, &interface).map_err(|e| {
            FmuError::error(format!(
                "the resources in {} make no MPC interface: {e}",
                dir.display()
            ))
        })
    }

    fn instantiate(context: &InstanceContext, _log: &Logger) -> Result<Self, FmuError> {
        // Every parameter and input is overwritten by the table's start values; the
        // vectors take the table's shape.
        let Layout { ny, nu } = Layout::of(context.info);
        Ok(ControllerFmu {
            np: 0,
            nu: 0,
            ts: 0.0,
            ecr_weight: 0.0,
            noise: [0.0; 3],
            model_path: String::new(),
            reference_file: String::new(),
            preview: true,
            disturbance_model: String::new(),
            start_at_rest: false,
            wy: vec![0.0; ny],
            y_min: vec![0.0; ny],
            y_max: vec![0.0; ny],
            y_scale: vec![0.0; ny],
            wu: vec![0.0; nu],
            wdu: vec![0.0; nu],
            u_min: vec![0.0; nu],
            u_max: vec![0.0; nu],
            du_max: vec![0.0; nu],
            u_scale: vec![0.0; nu],
            u_start: vec![0.0; nu],
            inputs: vec![0.0; 2 * ny],
            u: vec![0.0; nu],
            solve_time: 0.0,
            slack: 0.0,
            qp_status: 0,
            qp_iterations: 0,
            reference_now: vec![0.0; ny],
            start_time: 0.0,
            samples_done: 0,
            pending: None,
            controller_state: None,
            model_json: None,
            reference_text: None,
            reference_table: None,
            runtime: Runtime(None),
        })
    }

    fn exit_initialization_mode(
        &mut self,
        context: &InstanceContext,
        start_time: f64,
        log: &Logger,
    ) -> Result<(), FmuError> {
        let (json, origin) = if self.model_path.is_empty() {
            let text = read_resource(context, MODEL_RESOURCE)?;
            (text, format!("resources/{MODEL_RESOURCE}"))
        } else {
            let path = PathBuf::from(&self.model_path);
            // Bounded: a regular file of at most MODEL_FILE_MAX_BYTES (a FIFO or a device
            // as model_path would block the host or exhaust its memory).
            let text = twolink_lti::read_model_text(&path)
                .map_err(|e| FmuError::error(format!("model_path: {e}")))?;
            (text, path.display().to_string())
        };
        let json = in_signal_order(json, &origin, context.info)?;
        let mpc = self.build(&json, &origin)?;
        self.reference_table = None;
        self.reference_text = if self.reference_file.is_empty() {
            None
        } else {
            Some(read_reference_file(&self.reference_file)?)
        };
        if let Some(text) = &self.reference_text {
            let table = Arc::new(parse_reference_table(
                text,
                mpc.model(),
                &self.reference_file,
            )?);
            self.reference_table = Some(table.clone());
            log.debug(&format!(
                "reference_file `{}`: {} rows from t = {} s to {} s, preview {}",
                self.reference_file,
                table.times().len(),
                table.times()[0],
                table.times()[table.times().len() - 1],
                if self.preview { "on" } else { "off" }
            ));
        }
        let settings = mpc.settings();
        let list = |v: &[f64]| v.iter().map(f64::to_string).collect::<Vec<_>>().join(", ");
        let kind = match mpc.model_set() {
            None => "one model".to_string(),
            Some(set) => format!("a model set of {} local models", set.models.len()),
        };
        log.debug(&format!(
            "loaded {origin} ({kind}): {} states, Np = {}, Nu = {}, Ts = {} s, scale factors {} \
             (inputs) and {} (outputs)",
            mpc.model().nx(),
            self.np,
            self.nu,
            self.ts,
            list(&settings.input_scale),
            list(&settings.output_scale),
        ));
        self.u = mpc.model().u0.iter().copied().collect();
        self.reference_now = self.inputs[self.layout().ny..].to_vec();
        self.controller_state = Some(mpc.state().clone());
        self.runtime = Runtime(Some(Box::new(mpc)));
        self.model_json = Some(json);
        self.start_time = start_time;
        self.samples_done = 0;
        self.pending = None;
        Ok(())
    }

    fn check_restored(&self, restored: &RestoredState) -> Result<(), String> {
        self.check_hidden_fields(restored)
    }

    fn update_outputs(&mut self, time: f64, log: &Logger) -> Result<(), FmuError> {
        if self.at_sample(time) {
            self.ensure_pending(log)?;
        }
        Ok(())
    }

    fn do_step(&mut self, time: f64, step: f64, log: &Logger) -> Result<(), FmuError> {
        let end = time + step;
        let sample_at_start = self.at_sample(time);
        if sample_at_start {
            self.ensure_pending(log)?;
            self.pending = None; // committed: the estimator has advanced
            self.samples_done += 1;
        }
        // Sample instants strictly inside (time, end); one at `end` is the next point's.
        let inside = self.first_sample_from(end)? - self.samples_done;
        if inside == 0 {
            return Ok(());
        }
        let mut predicted = inside;
        if !sample_at_start {
            // The inputs held over this step are newer than the last sample: measure.
            self.run_sample(log)?;
            predicted -= 1;
        }
        let mpc = self.controller()?;
        mpc.advance_without_measurement(predicted)
            .map_err(|e| FmuError::error(format!("step from t = {time} s: {e}")))?;
        self.controller_state = Some(mpc.state().clone());
        self.samples_done += inside;
        Ok(())
    }
}

twolink_fmi2::export_fmi2!(ControllerFmu);
