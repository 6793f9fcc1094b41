//! `twolink_mpc`: the linear MPC of `twolink-mpc` as an FMI 2.0 co-simulation FMU.
//!
//! A thin adapter over `twolink-mpc` (imported as `controller`). Timing: the controller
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

use controller::{DisturbanceModel, Mpc, MpcSettings, MpcState, ReferenceTable};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;
use twolink_fmi2::{
    read_resource, DefaultExperiment, FmuError, InstanceContext, Logger, Model, ModelInfo,
    RestoredState,
};
use twolink_lti::StateSpaceModel;

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;
/// The plant FMU's default start pose (link 2 0.3 rad below horizontal), so that an
/// unconnected first read at t0 measures where the default plant is.
const Q2_START: f64 = HALF_PI - 0.3;
const CONTROLLER_INPUTS: &[&str] = &["q1_meas", "q2_meas", "q1_ref", "q2_ref"];
/// Memory budget of one instance's controller (README, "twolink_mpc"): settings or a
/// restored state whose condensed QP would need more are refused with fmi2Error.
pub const MEMORY_BUDGET_BYTES: u64 = controller::DEFAULT_MEMORY_BUDGET_BYTES;
/// Largest model text an instance keeps (and accepts in a restored state).
pub const MAX_MODEL_TEXT_BYTES: usize = 16 << 20;

twolink_fmi2::fmi2_variables! {
    /// The one declaration of the controller's interface.
    pub static VARIABLES: ControllerFmu;
    Q1_MEAS = 1 real("q1_meas") {
        .input()
        .start(-HALF_PI)
        .unit("rad")
        .describe("Measured joint 1 angle")
    } field(inputs[0]),
    Q2_MEAS = 2 real("q2_meas") {
        .input()
        .start(Q2_START)
        .unit("rad")
        .describe("Measured joint 2 angle")
    } field(inputs[1]),
    Q1_REF = 3 real("q1_ref") {
        .input()
        .start(-HALF_PI)
        .unit("rad")
        .describe("Reference for joint 1 (held over the prediction horizon); unused when reference_file is set")
    } field(inputs[2]),
    Q2_REF = 4 real("q2_ref") {
        .input()
        .start(HALF_PI)
        .unit("rad")
        .describe("Reference for joint 2 (held over the prediction horizon); unused when reference_file is set")
    } field(inputs[3]),
    TAU1 = 5 real("tau1") {
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .unit("N.m")
        .describe("Joint 1 torque command (absolute: u0 + deviation), held between samples")
    } field(tau[0]),
    TAU2 = 6 real("tau2") {
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .unit("N.m")
        .describe("Joint 2 torque command (absolute: u0 + deviation), held between samples")
    } field(tau[1]),
    SOLVE_TIME = 7 real("solve_time") {
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .unit("s")
        .describe("Wall time of the last QP solve")
    } field(solve_time),
    SLACK = 8 real("slack") {
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .describe("Slack of the soft output bounds in the last QP (0: bounds met)")
    } field(slack),
    QP_STATUS = 9 integer("qp_status") {
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .describe("Last QP status: 1 solved, 2 reduced accuracy, < 0 failed and the last move held (-1 primal infeasible, -5 max iterations, ...), 0 none yet")
    } field(qp_status),
    QP_ITERATIONS = 10 integer("qp_iterations") {
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .describe("Interior-point iterations of the last QP")
    } field(qp_iterations),
    NP = 20 integer("Np") {
        .parameter()
        .start_integer(100)
        .range_integer(1, 10_000)
        .describe("Prediction horizon (samples)")
    } field(np),
    NU = 21 integer("Nu") {
        .parameter()
        .start_integer(5)
        .range_integer(1, 10_000)
        .describe("Control horizon (free moves; the last is held to the end of the horizon)")
    } field(nu),
    TS = 22 real("Ts") {
        .parameter()
        .start(0.05)
        .unit("s")
        .min(1e-6)
        .describe("Controller sample time; must equal the model's ts")
    } field(ts),
    WY1 = 23 real("wy1") {
        .parameter()
        .start(1.0)
        .min(0.0)
        .describe("Output weight on the scaled q1 (MATLAB default 1)")
    } field(wy[0]),
    WY2 = 24 real("wy2") {
        .parameter()
        .start(1.0)
        .min(0.0)
        .describe("Output weight on the scaled q2 (MATLAB default 1)")
    } field(wy[1]),
    WU1 = 25 real("wu1") {
        .parameter()
        .start(0.0)
        .min(0.0)
        .describe("Input weight on the scaled tau1 - u0 (MATLAB default 0)")
    } field(wu[0]),
    WU2 = 26 real("wu2") {
        .parameter()
        .start(0.0)
        .min(0.0)
        .describe("Input weight on the scaled tau2 - u0 (MATLAB default 0)")
    } field(wu[1]),
    WDU1 = 27 real("wdu1") {
        .parameter()
        .start(0.1)
        .min(0.0)
        .describe("Input-rate weight on the scaled tau1 (MATLAB default 0.1)")
    } field(wdu[0]),
    WDU2 = 28 real("wdu2") {
        .parameter()
        .start(0.1)
        .min(0.0)
        .describe("Input-rate weight on the scaled tau2 (MATLAB default 0.1)")
    } field(wdu[1]),
    TAU1_SCALE = 44 real("tau1_scale") {
        .parameter()
        .start(0.0)
        .unit("N.m")
        .min(0.0)
        .describe("Scale factor of tau1 (MATLAB's ScaleFactor: weights and noise act on tau1/tau1_scale); 0: the model file's input_span, 1 if it has none")
    } field(scale[0]),
    TAU2_SCALE = 45 real("tau2_scale") {
        .parameter()
        .start(0.0)
        .unit("N.m")
        .min(0.0)
        .describe("Scale factor of tau2; 0: the model file's input_span, 1 if it has none")
    } field(scale[1]),
    Q1_SCALE = 46 real("q1_scale") {
        .parameter()
        .start(0.0)
        .unit("rad")
        .min(0.0)
        .describe("Scale factor of q1 (weights, noise and soft-bound slack act on q1/q1_scale); 0: the model file's output_span, 1 if it has none")
    } field(scale[2]),
    Q2_SCALE = 47 real("q2_scale") {
        .parameter()
        .start(0.0)
        .unit("rad")
        .min(0.0)
        .describe("Scale factor of q2; 0: the model file's output_span, 1 if it has none")
    } field(scale[3]),
    TAU1_MIN = 29 real("tau1_min") {
        .parameter()
        .start(-4000.0)
        .unit("N.m")
        .accepts_infinity()
        .describe("Hard lower bound on tau1 (-INF: none)")
    } field(tau_min[0]),
    TAU1_MAX = 30 real("tau1_max") {
        .parameter()
        .start(4000.0)
        .unit("N.m")
        .accepts_infinity()
        .describe("Hard upper bound on tau1 (INF: none)")
    } field(tau_max[0]),
    TAU2_MIN = 31 real("tau2_min") {
        .parameter()
        .start(-4000.0)
        .unit("N.m")
        .accepts_infinity()
        .describe("Hard lower bound on tau2 (-INF: none)")
    } field(tau_min[1]),
    TAU2_MAX = 32 real("tau2_max") {
        .parameter()
        .start(4000.0)
        .unit("N.m")
        .accepts_infinity()
        .describe("Hard upper bound on tau2 (INF: none)")
    } field(tau_max[1]),
    DTAU1_MAX = 33 real("dtau1_max") {
        .parameter()
        .start(f64::INFINITY)
        .unit("N.m")
        .min(0.0)
        .accepts_infinity()
        .describe("Hard bound on |change of tau1| per sample (INF: none)")
    } field(dtau_max[0]),
    DTAU2_MAX = 34 real("dtau2_max") {
        .parameter()
        .start(f64::INFINITY)
        .unit("N.m")
        .min(0.0)
        .accepts_infinity()
        .describe("Hard bound on |change of tau2| per sample (INF: none)")
    } field(dtau_max[1]),
    Q1_MIN = 35 real("q1_min") {
        .parameter()
        .start(f64::NEG_INFINITY)
        .unit("rad")
        .accepts_infinity()
        .describe("Soft lower bound on predicted q1 (-INF: none)")
    } field(q_min[0]),
    Q1_MAX = 36 real("q1_max") {
        .parameter()
        .start(f64::INFINITY)
        .unit("rad")
        .accepts_infinity()
        .describe("Soft upper bound on predicted q1 (INF: none)")
    } field(q_max[0]),
    Q2_MIN = 37 real("q2_min") {
        .parameter()
        .start(f64::NEG_INFINITY)
        .unit("rad")
        .accepts_infinity()
        .describe("Soft lower bound on predicted q2 (-INF: none)")
    } field(q_min[1]),
    Q2_MAX = 38 real("q2_max") {
        .parameter()
        .start(f64::INFINITY)
        .unit("rad")
        .accepts_infinity()
        .describe("Soft upper bound on predicted q2 (INF: none)")
    } field(q_max[1]),
    ECR_WEIGHT = 39 real("ecr_weight") {
        .parameter()
        .start(1e5)
        .min(0.0)
        .describe("Weight of the squared slack of the soft output bounds (MATLAB's ECR)")
    } field(ecr_weight),
    INPUT_NOISE = 41 real("input_noise_var") {
        .parameter()
        .start(1.0)
        .min(0.0)
        .describe("Estimator: variance of the white noise on each scaled torque (enters through B); MATLAB default 1")
    } field(noise[0]),
    DISTURBANCE_NOISE = 42 real("disturbance_noise_var") {
        .parameter()
        .start(1.0)
        .min(1e-300)
        .describe("Estimator: variance of the unit white noise driving each output-disturbance integrator (1/s discretised at Ts: noise gain Ts), scaled units; MATLAB default 1")
    } field(noise[1]),
    MEASUREMENT_NOISE = 43 real("measurement_noise_var") {
        .parameter()
        .start(1.0)
        .min(1e-300)
        .describe("Estimator: variance of the measurement noise on each scaled angle; MATLAB default 1 (a smaller value trusts the measurements more: faster offset removal)")
    } field(noise[2]),
    REFERENCE_FILE = 48 string("reference_file") {
        .parameter()
        .start_string("")
        .describe("CSV of the reference trajectory (fmpy's format: columns time, q1_ref, q2_ref; absolute simulation time), read at initialisation and interpolated linearly at the sample times, held before its first and after its last row; replaces the q1_ref/q2_ref inputs. Empty: the inputs are the reference")
    } field(reference_file),
    PREVIEW = 49 boolean("preview") {
        .parameter()
        .start_boolean(true)
        .describe("With a reference_file: the cost at prediction step i uses the table at t_k + i*Ts (MATLAB's signal previewing); false: the table's value at t_k, held over the horizon")
    } field(preview),
    Q1_REF_ACTIVE = 11 real("q1_ref_active") {
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .unit("rad")
        .describe("Reference for joint 1 at the last sample instant (the table's value with a reference_file, else q1_ref)")
    } field(reference_now[0]),
    Q2_REF_ACTIVE = 12 real("q2_ref_active") {
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .unit("rad")
        .describe("Reference for joint 2 at the last sample instant (the table's value with a reference_file, else q2_ref)")
    } field(reference_now[1]),
    DISTURBANCE_MODEL = 50 string("disturbance_model") {
        .parameter()
        .start_string("output")
        .describe("Estimator: where the integrated disturbances act, \"output\" (MATLAB's default: an offset on each measured angle) or \"input\" (a load torque on each joint, MATLAB's setindist: follows gravity-torque errors along a path without the lag of output integrators)")
    } field(disturbance_model),
    START_AT_REST = 51 boolean("start_at_rest") {
        .parameter()
        .start_boolean(false)
        .describe("At the first sample, start the estimate at the model's steady state that explains the first measurement under the torques tau1_start, tau2_start (the arm at rest where it is, e.g. hanging below a model identified elsewhere); false: MATLAB's nominal initial state (the plant at the model's operating point under u0)")
    } field(start_at_rest),
    TAU1_START = 52 real("tau1_start") {
        .parameter()
        .start(0.0)
        .unit("N.m")
        .describe("With start_at_rest: the joint 1 torque holding the arm before the first sample (the last move)")
    } field(tau_start[0]),
    TAU2_START = 53 real("tau2_start") {
        .parameter()
        .start(0.0)
        .unit("N.m")
        .describe("With start_at_rest: the joint 2 torque holding the arm before the first sample (the last move)")
    } field(tau_start[1]),
    MODEL_PATH = 40 string("model_path") {
        .parameter()
        .start_string("")
        .describe("Model JSON written by `twolink identify`; empty: resources/model.json")
    } field(model_path),
}

/// See [`stdout_buffer`]: std's stdout buffer, which Clarabel makes std allocate, is
/// given back when the host unloads the library.
#[global_allocator]
static ALLOCATOR: stdout_buffer::ReclaimingAllocator = stdout_buffer::ReclaimingAllocator;

pub static INFO: ModelInfo = ModelInfo {
    model_identifier: "twolink_mpc",
    model_name: "twolink_mpc",
    description: "Linear MPC (MATLAB MPC Toolbox semantics) for the two-link arm: condensed QP \
                  solved with Clarabel, steady-state Kalman filter with output-disturbance \
                  integrators for offset-free tracking",
    version: env!("CARGO_PKG_VERSION"),
    variables: VARIABLES,
    default_experiment: DefaultExperiment {
        start_time: 0.0,
        stop_time: 5.0,
        step_size: 0.05,
        tolerance: 1e-6,
    },
};

/// The controller object is rebuilt (not cloned) after an FMU state is restored: it
/// holds a Clarabel workspace. Its dynamic state lives in `ControllerFmu::mpc_state`.
#[derive(Default)]
struct Runtime(Option<Box<Mpc>>);

impl Clone for Runtime {
    fn clone(&self) -> Self {
        Runtime(None)
    }
}

/// Largest reference file read (bytes): a table of 10 million rows of three numbers.
const MAX_REFERENCE_FILE_BYTES: u64 = 512 << 20;

/// The reference columns a `reference_file` must have, in output order.
const REFERENCE_COLUMNS: [&str; 2] = ["q1_ref", "q2_ref"];

/// Read `path` as a reference table: a regular file of bounded size (a FIFO or a device
/// would block or never end).
fn read_reference_file(path: &str) -> Result<String, FmuError> {
    twolink_lti::file::read_to_string_bounded(std::path::Path::new(path), MAX_REFERENCE_FILE_BYTES)
        .map_err(|e| FmuError::error(format!("reference_file `{path}`: cannot read it: {e}")))
}

/// The move computed for the current sample instant, not yet committed.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Pending {
    inputs: [f64; 4],
    /// The estimator state before this sample, to recompute if the inputs change.
    state_before: MpcState,
}

#[derive(Clone, Serialize, Deserialize)]
pub struct ControllerFmu {
    // parameters
    np: i32,
    nu: i32,
    ts: f64,
    wy: [f64; 2],
    wu: [f64; 2],
    wdu: [f64; 2],
    tau_min: [f64; 2],
    tau_max: [f64; 2],
    dtau_max: [f64; 2],
    q_min: [f64; 2],
    q_max: [f64; 2],
    ecr_weight: f64,
    /// [input, disturbance, measurement] noise variances of the estimator.
    noise: [f64; 3],
    /// Scale factors [tau1, tau2, q1, q2]; 0 takes the model file's span.
    scale: [f64; 4],
    model_path: String,
    reference_file: String,
    preview: bool,
    disturbance_model: String,
    start_at_rest: bool,
    tau_start: [f64; 2],
    // inputs [q1_meas, q2_meas, q1_ref, q2_ref]
    inputs: [f64; 4],
    // outputs
    tau: [f64; 2],
    solve_time: f64,
    slack: f64,
    qp_status: i32,
    qp_iterations: i32,
    reference_now: [f64; 2],
    // timing and controller state
    start_time: f64,
    samples_done: u64,
    pending: Option<Pending>,
    mpc_state: Option<MpcState>,
    /// The model text as loaded, so a restored state can rebuild the controller.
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
        s.output_weights = self.wy.to_vec();
        s.input_weights = self.wu.to_vec();
        s.input_rate_weights = self.wdu.to_vec();
        s.u_min = self.tau_min.to_vec();
        s.u_max = self.tau_max.to_vec();
        s.du_min = self.dtau_max.iter().map(|d| -d).collect();
        s.du_max = self.dtau_max.to_vec();
        s.y_min = self.q_min.to_vec();
        s.y_max = self.q_max.to_vec();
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
            .zip(&self.scale)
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
        let (model, settings) = self.checked_settings(json, origin)?;
        // Before the solver's print target initialises std's stdout (stdout_buffer).
        stdout_buffer::initialise();
        Mpc::new(model, settings).map_err(|e| FmuError::error(format!("{origin}: {e}")))
    }

    /// The model in `json` and the controller settings for it, checked (shapes, the
    /// settings' rules, the memory budget) without building anything large.
    fn checked_settings(
        &self,
        json: &str,
        origin: &str,
    ) -> Result<(StateSpaceModel, MpcSettings), FmuError> {
        if !["input", "output"].contains(&self.disturbance_model.as_str()) {
            return Err(FmuError::error(format!(
                "disturbance_model `{}`: must be \"output\" or \"input\"",
                self.disturbance_model
            )));
        }
        let model = StateSpaceModel::from_json_str(json, origin)
            .map_err(|e| FmuError::error(format!("model: {e}")))?;
        if model.nu() != 2 || model.ny() != 2 {
            return Err(FmuError::error(format!(
                "model {origin} has {} inputs and {} outputs; this controller needs 2 and 2 \
                 (tau1, tau2 → q1, q2)",
                model.nu(),
                model.ny()
            )));
        }
        let settings = self.settings(&model);
        // Size the condensed QP before building it: an allocation that cannot succeed
        // aborts the host, which no error handling can catch.
        settings
            .check_memory_budget(model.nx(), model.nu(), model.ny(), MEMORY_BUDGET_BYTES)
            .map_err(|e| FmuError::error(format!("{origin}: {e}")))?;
        settings
            .validate(model.nu(), model.ny())
            .map_err(|e| FmuError::error(format!("{origin}: {e}")))?;
        Ok((model, settings))
    }

    /// The controller, rebuilt from the stored model text and state after a restore.
    fn controller(&mut self) -> Result<&mut Mpc, FmuError> {
        if self.runtime.0.is_none() {
            let json = self
                .model_json
                .clone()
                .ok_or_else(|| FmuError::error("no model loaded"))?;
            let mut mpc = self.build(&json, "restored model")?;
            if let Some(state) = self.mpc_state.clone() {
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
            if let Some(text) = &self.reference_text {
                let table =
                    ReferenceTable::from_csv_str(text, &REFERENCE_COLUMNS).map_err(|e| {
                        FmuError::error(format!("reference_file `{}`: {e}", self.reference_file))
                    })?;
                self.reference_table = Some(Arc::new(table));
            }
        }
        Ok(self.reference_table.clone())
    }

    /// The references of the sample at `time`: the reference at `t_k` (shown as
    /// `q*_ref_active`) and the rows the QP tracks — the table at `t_k + i·Ts`,
    /// i = 1..Np, with preview; its value at `t_k`, held, without; the q*_ref inputs,
    /// held, without a table.
    fn references(&mut self, time: f64) -> Result<([f64; 2], Vec<f64>), FmuError> {
        let Some(table) = self.table()? else {
            let now = [self.inputs[2], self.inputs[3]];
            return Ok((now, now.to_vec()));
        };
        let sampled = table.sample(time);
        let now = [sampled[0], sampled[1]];
        if self.preview {
            let np = usize::try_from(self.np).unwrap_or(1).max(1);
            Ok((now, table.preview_rows(time, self.ts, np)))
        } else {
            Ok((now, sampled))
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
        self.tau = [step.u[0], step.u[1]];
        self.solve_time = step.solve_time;
        self.slack = step.slack;
        self.qp_status = step.status.code();
        self.qp_iterations = i32::try_from(step.iterations).unwrap_or(i32::MAX);
    }

    /// Compute (or recompute) the move of the current sample from the current inputs.
    fn ensure_pending(&mut self, log: &Logger) -> Result<(), FmuError> {
        let inputs = self.inputs;
        if self.pending.as_ref().is_some_and(|p| p.inputs == inputs) {
            return Ok(());
        }
        let restore = self.pending.take().map(|p| p.state_before);
        let mpc = self.controller()?;
        if let Some(state) = restore {
            mpc.set_state(state)
                .map_err(|e| FmuError::error(format!("controller state: {e}")))?;
        }
        let state_before = mpc.state().clone();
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
        let (inputs, sample) = (self.inputs, self.samples_done);
        let (now, reference) = self.references(self.sample_time(sample))?;
        self.reference_now = now;
        let (start_at_rest, tau_start) = (sample == 0 && self.start_at_rest, self.tau_start);
        let mpc = self.controller()?;
        if start_at_rest {
            mpc.start_at_rest(&inputs[..2], &tau_start)
                .map_err(|e| FmuError::error(format!("start_at_rest: {e}")))?;
        }
        let step = mpc
            .step_with_preview(&inputs[..2], &reference)
            .map_err(|e| FmuError::error(e.to_string()))?;
        if let Some(warning) = &step.warning {
            log.warning(&format!("sample {sample}: {warning}"));
        }
        self.mpc_state = Some(mpc.state().clone());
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
            if self.samples_done != 0 || self.pending.is_some() || self.mpc_state.is_some() {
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
        let (model, _) = self
            .checked_settings(json, "restored model")
            .map_err(|e| e.message)?;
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
            ReferenceTable::from_csv_str(text, &REFERENCE_COLUMNS)
                .map_err(|e| format!("the reference table: {e}"))?;
        }
        if let Some(v) = self.reference_now.iter().find(|v| !v.is_finite()) {
            return Err(format!("the active reference {v} is not finite"));
        }
        let check_state = |what: &str, state: &MpcState, steps: u64| {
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
        let Some(state) = &self.mpc_state else {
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

impl Model for ControllerFmu {
    const INFO: &'static ModelInfo = &INFO;

    fn instantiate(_context: &InstanceContext, _log: &Logger) -> Result<Self, FmuError> {
        // Every parameter and input is overwritten by the table's start values.
        Ok(ControllerFmu {
            np: 0,
            nu: 0,
            ts: 0.0,
            wy: [0.0; 2],
            wu: [0.0; 2],
            wdu: [0.0; 2],
            tau_min: [0.0; 2],
            tau_max: [0.0; 2],
            dtau_max: [0.0; 2],
            q_min: [0.0; 2],
            q_max: [0.0; 2],
            ecr_weight: 0.0,
            noise: [0.0; 3],
            scale: [0.0; 4],
            model_path: String::new(),
            reference_file: String::new(),
            preview: true,
            disturbance_model: String::new(),
            start_at_rest: false,
            tau_start: [0.0; 2],
            inputs: [0.0; 4],
            tau: [0.0; 2],
            solve_time: 0.0,
            slack: 0.0,
            qp_status: 0,
            qp_iterations: 0,
            reference_now: [0.0; 2],
            start_time: 0.0,
            samples_done: 0,
            pending: None,
            mpc_state: None,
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
            let text = read_resource(context, "model.json")?;
            (text, "resources/model.json".to_string())
        } else {
            let path = PathBuf::from(&self.model_path);
            // Bounded: a regular file of at most MODEL_FILE_MAX_BYTES (a FIFO or a device
            // as model_path would block the host or exhaust its memory).
            let text = twolink_lti::read_model_text(&path)
                .map_err(|e| FmuError::error(format!("model_path: {e}")))?;
            (text, path.display().to_string())
        };
        let mpc = self.build(&json, &origin)?;
        self.reference_table = None;
        self.reference_text = if self.reference_file.is_empty() {
            None
        } else {
            Some(read_reference_file(&self.reference_file)?)
        };
        if let Some(table) = self.table()? {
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
        log.debug(&format!(
            "loaded {origin}: {} states, Np = {}, Nu = {}, Ts = {} s, scale factors {} N.m \
             (torques) and {} rad (angles)",
            mpc.model().nx(),
            self.np,
            self.nu,
            self.ts,
            list(&settings.input_scale),
            list(&settings.output_scale),
        ));
        self.tau = [mpc.model().u0[0], mpc.model().u0[1]];
        self.reference_now = [self.inputs[2], self.inputs[3]];
        self.mpc_state = Some(mpc.state().clone());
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
        self.mpc_state = Some(mpc.state().clone());
        self.samples_done += inside;
        Ok(())
    }
}

twolink_fmi2::export_fmi2!(ControllerFmu);
