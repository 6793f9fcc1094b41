//! The MPC FMU: the linear MPC of `twolink-controller` as an FMI 2.0 co-simulation FMU
//! for any identified model, and from the same binary and table an FMI 3.0 one (arrays,
//! the reference preview as the input `r_preview`, the model matrices `A`, `B`, `C`, `D`
//! as parameters); the arm's `twolink_mpc` is one instance of it.
//!
//! A thin adapter over `twolink-controller`, holding its `Mpc`: on one model for a model
//! file, gain-scheduled for a model-set file. Its variable table is not declared here:
//! [`twolink_mpc_interface::table`] builds it from the model file and signal table in
//! the FMU's `resources/` at `fmi2Instantiate` (the same function `twolink package
//! --mpc-model` writes `modelDescription.xml` from), so the variables follow the model's
//! signals (`<y>_meas`, `<y>_ref`, `<u>`, …), the instance holds their values in the
//! table's [`twolink_mpc_interface::ControllerValues`] (its get/set are the FMU's), with
//! vectors sized from it. The binary's built-in table is the arm's (the model and signal
//! table of `fmu/mpc/resources/`, compiled in), used when the resources hold no model.
//! Files: this one the FMI adapter, `instance.rs` the instance and one sample,
//! `sampling.rs` the sample instants, `resources.rs` what it reads, `restore.rs` the
//! checks of a restored state.
//!
//! Timing: the controller samples at `t0 + k·Ts`; every output is a function of the
//! instance's state and the current input values only, never of whether or when an
//! input was set:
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

mod instance;
mod resources;
mod restore;
mod sampling;
mod stdout_buffer;

pub use instance::ControllerFmu;

use instance::Runtime;
use std::path::Path;
use std::sync::Arc;
use twolink_fmi2::{FmuError, InstanceContext, Logger, Model, ModelInfo, RestoredState};
use twolink_mpc_interface::{ControllerValues, Layout};

/// Memory budget of one instance's controller (README, "twolink_mpc"): settings or a
/// restored state whose condensed QP would need more are refused with fmi2Error.
pub const MEMORY_BUDGET_BYTES: u64 = twolink_controller::DEFAULT_MEMORY_BUDGET_BYTES;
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

/// Value references of the arm's `twolink_mpc` that the tests address directly: the
/// table's slots ([`twolink_mpc_interface::Slot`]) for the arm's signals (outputs q1,
/// q2; inputs tau1, tau2). `tests/model_description.rs` checks each against the table's
/// name for it.
pub mod vr {
    use twolink_fmi2::ValueReference;
    use twolink_mpc_interface::{Common, InputField as I, OutputField as O, Slot};
    pub const NP: ValueReference = Slot::Common(Common::Np).vr();
    pub const NU: ValueReference = Slot::Common(Common::Nu).vr();
    pub const TS: ValueReference = Slot::Common(Common::Ts).vr();
    pub const SLACK: ValueReference = Slot::Common(Common::Slack).vr();
    pub const MODEL_PATH: ValueReference = Slot::Common(Common::ModelPath).vr();
    pub const Q1_MEAS: ValueReference = Slot::Output(0, O::Meas).vr();
    pub const Q2_MEAS: ValueReference = Slot::Output(1, O::Meas).vr();
    pub const TAU1: ValueReference = Slot::Input(0, I::Value).vr();
    pub const TAU2: ValueReference = Slot::Input(1, I::Value).vr();
}

/// See [`stdout_buffer`]: std's stdout buffer, which Clarabel makes std allocate, is
/// given back when the host unloads the library.
#[global_allocator]
static ALLOCATOR: stdout_buffer::ReclaimingAllocator = stdout_buffer::ReclaimingAllocator;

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
        resources::info_from_resources(resources, log)
    }

    fn instantiate(context: &InstanceContext, _log: &Logger) -> Result<Self, FmuError> {
        // Every parameter and input is overwritten by the table's start values; the
        // vectors take the table's shape.
        Ok(ControllerFmu {
            values: ControllerValues::new(Layout::of(context.info)),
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
        self.check_preview_input().map_err(FmuError::error)?;
        let (json, origin) = resources::model_to_load(context, &self.values)?;
        let json = resources::in_signal_order(json, &origin, context.info)?;
        let mpc = self.build(&json, &origin)?;
        self.reference_table = None;
        self.reference_text = if self.values.reference_file.is_empty() {
            None
        } else {
            Some(resources::read_reference_file(&self.values.reference_file)?)
        };
        if let Some(text) = &self.reference_text {
            let table = Arc::new(resources::parse_reference_table(
                text,
                mpc.model(),
                &self.values.reference_file,
            )?);
            self.reference_table = Some(table.clone());
            log.debug(&format!(
                "reference_file `{}`: {} rows from t = {} s to {} s, preview {}",
                self.values.reference_file,
                table.times().len(),
                table.times()[0],
                table.times()[table.times().len() - 1],
                if self.values.preview { "on" } else { "off" }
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
            self.values.np,
            self.values.nu,
            self.values.ts,
            list(&settings.input_scale),
            list(&settings.output_scale),
        ));
        self.values.u = mpc.model().u0.iter().copied().collect();
        self.values.reference_now = self.values.references().to_vec();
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
// The same binary is the FMI 3.0 FMU: the per-signal variables as arrays, and the
// reference preview as the array input `r_preview` (twolink_mpc_interface::ArrayNaming).
twolink_fmi2::export_fmi3!(ControllerFmu);
