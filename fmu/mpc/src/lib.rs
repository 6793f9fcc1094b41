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

use controller::{Mpc, MpcSettings, MpcState};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use twolink_fmi2::{
    read_resource, DefaultExperiment, FmuError, InstanceContext, Logger, Model, ModelInfo,
    ValueReference, Variable,
};
use twolink_lti::StateSpaceModel;

/// Value references. Real, Integer and String have separate namespaces in FMI 2.0; all
/// are distinct here anyway for readability.
pub mod vr {
    use twolink_fmi2::ValueReference;
    pub const Q1_MEAS: ValueReference = 1;
    pub const Q2_MEAS: ValueReference = 2;
    pub const Q1_REF: ValueReference = 3;
    pub const Q2_REF: ValueReference = 4;
    pub const TAU1: ValueReference = 5;
    pub const TAU2: ValueReference = 6;
    pub const SOLVE_TIME: ValueReference = 7;
    pub const SLACK: ValueReference = 8;
    pub const QP_STATUS: ValueReference = 9;
    pub const QP_ITERATIONS: ValueReference = 10;
    pub const NP: ValueReference = 20;
    pub const NU: ValueReference = 21;
    pub const TS: ValueReference = 22;
    pub const WY1: ValueReference = 23;
    pub const WY2: ValueReference = 24;
    pub const WU1: ValueReference = 25;
    pub const WU2: ValueReference = 26;
    pub const WDU1: ValueReference = 27;
    pub const WDU2: ValueReference = 28;
    pub const TAU1_MIN: ValueReference = 29;
    pub const TAU1_MAX: ValueReference = 30;
    pub const TAU2_MIN: ValueReference = 31;
    pub const TAU2_MAX: ValueReference = 32;
    pub const DTAU1_MAX: ValueReference = 33;
    pub const DTAU2_MAX: ValueReference = 34;
    pub const Q1_MIN: ValueReference = 35;
    pub const Q1_MAX: ValueReference = 36;
    pub const Q2_MIN: ValueReference = 37;
    pub const Q2_MAX: ValueReference = 38;
    pub const ECR_WEIGHT: ValueReference = 39;
    pub const MODEL_PATH: ValueReference = 40;
    pub const INPUT_NOISE: ValueReference = 41;
    pub const DISTURBANCE_NOISE: ValueReference = 42;
    pub const MEASUREMENT_NOISE: ValueReference = 43;
    pub const TAU1_SCALE: ValueReference = 44;
    pub const TAU2_SCALE: ValueReference = 45;
    pub const Q1_SCALE: ValueReference = 46;
    pub const Q2_SCALE: ValueReference = 47;
}

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;
/// The plant FMU's default start pose (link 2 0.3 rad below horizontal), so that an
/// unconnected first read at t0 measures where the default plant is.
const Q2_START: f64 = HALF_PI - 0.3;
const CONTROLLER_INPUTS: &[&str] = &["q1_meas", "q2_meas", "q1_ref", "q2_ref"];

/// The one declaration of the controller's interface.
pub static VARIABLES: &[Variable] = &[
    Variable::real("q1_meas", vr::Q1_MEAS)
        .input()
        .start(-HALF_PI)
        .unit("rad")
        .describe("Measured joint 1 angle"),
    Variable::real("q2_meas", vr::Q2_MEAS)
        .input()
        .start(Q2_START)
        .unit("rad")
        .describe("Measured joint 2 angle"),
    Variable::real("q1_ref", vr::Q1_REF)
        .input()
        .start(-HALF_PI)
        .unit("rad")
        .describe("Reference for joint 1 (held over the prediction horizon)"),
    Variable::real("q2_ref", vr::Q2_REF)
        .input()
        .start(HALF_PI)
        .unit("rad")
        .describe("Reference for joint 2 (held over the prediction horizon)"),
    Variable::real("tau1", vr::TAU1)
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .unit("N.m")
        .describe("Joint 1 torque command (absolute: u0 + deviation), held between samples"),
    Variable::real("tau2", vr::TAU2)
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .unit("N.m")
        .describe("Joint 2 torque command (absolute: u0 + deviation), held between samples"),
    Variable::real("solve_time", vr::SOLVE_TIME)
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .unit("s")
        .describe("Wall time of the last QP solve"),
    Variable::real("slack", vr::SLACK)
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .describe("Slack of the soft output bounds in the last QP (0: bounds met)"),
    Variable::integer("qp_status", vr::QP_STATUS)
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .describe("Last QP status: 1 solved, 2 reduced accuracy, < 0 failed and the last move held (-1 primal infeasible, -5 max iterations, ...), 0 none yet"),
    Variable::integer("qp_iterations", vr::QP_ITERATIONS)
        .discrete_output()
        .depends_on(CONTROLLER_INPUTS)
        .describe("Interior-point iterations of the last QP"),
    Variable::integer("Np", vr::NP)
        .parameter()
        .start_integer(100)
        .range_integer(1, 10_000)
        .describe("Prediction horizon (samples)"),
    Variable::integer("Nu", vr::NU)
        .parameter()
        .start_integer(5)
        .range_integer(1, 10_000)
        .describe("Control horizon (free moves; the last is held to the end of the horizon)"),
    Variable::real("Ts", vr::TS)
        .parameter()
        .start(0.05)
        .unit("s")
        .min(1e-6)
        .describe("Controller sample time; must equal the model's ts"),
    Variable::real("wy1", vr::WY1).parameter().start(1.0).min(0.0).describe("Output weight on the scaled q1 (MATLAB default 1)"),
    Variable::real("wy2", vr::WY2).parameter().start(1.0).min(0.0).describe("Output weight on the scaled q2 (MATLAB default 1)"),
    Variable::real("wu1", vr::WU1).parameter().start(0.0).min(0.0).describe("Input weight on the scaled tau1 - u0 (MATLAB default 0)"),
    Variable::real("wu2", vr::WU2).parameter().start(0.0).min(0.0).describe("Input weight on the scaled tau2 - u0 (MATLAB default 0)"),
    Variable::real("wdu1", vr::WDU1).parameter().start(0.1).min(0.0).describe("Input-rate weight on the scaled tau1 (MATLAB default 0.1)"),
    Variable::real("wdu2", vr::WDU2).parameter().start(0.1).min(0.0).describe("Input-rate weight on the scaled tau2 (MATLAB default 0.1)"),
    Variable::real("tau1_scale", vr::TAU1_SCALE).parameter().start(0.0).unit("N.m").min(0.0)
        .describe("Scale factor of tau1 (MATLAB's ScaleFactor: weights and noise act on tau1/tau1_scale); 0: the model file's input_span, 1 if it has none"),
    Variable::real("tau2_scale", vr::TAU2_SCALE).parameter().start(0.0).unit("N.m").min(0.0)
        .describe("Scale factor of tau2; 0: the model file's input_span, 1 if it has none"),
    Variable::real("q1_scale", vr::Q1_SCALE).parameter().start(0.0).unit("rad").min(0.0)
        .describe("Scale factor of q1 (weights, noise and soft-bound slack act on q1/q1_scale); 0: the model file's output_span, 1 if it has none"),
    Variable::real("q2_scale", vr::Q2_SCALE).parameter().start(0.0).unit("rad").min(0.0)
        .describe("Scale factor of q2; 0: the model file's output_span, 1 if it has none"),
    Variable::real("tau1_min", vr::TAU1_MIN).parameter().start(-4000.0).unit("N.m").accepts_infinity()
        .describe("Hard lower bound on tau1 (-INF: none)"),
    Variable::real("tau1_max", vr::TAU1_MAX).parameter().start(4000.0).unit("N.m").accepts_infinity()
        .describe("Hard upper bound on tau1 (INF: none)"),
    Variable::real("tau2_min", vr::TAU2_MIN).parameter().start(-4000.0).unit("N.m").accepts_infinity()
        .describe("Hard lower bound on tau2 (-INF: none)"),
    Variable::real("tau2_max", vr::TAU2_MAX).parameter().start(4000.0).unit("N.m").accepts_infinity()
        .describe("Hard upper bound on tau2 (INF: none)"),
    Variable::real("dtau1_max", vr::DTAU1_MAX).parameter().start(f64::INFINITY).unit("N.m").min(0.0).accepts_infinity()
        .describe("Hard bound on |change of tau1| per sample (INF: none)"),
    Variable::real("dtau2_max", vr::DTAU2_MAX).parameter().start(f64::INFINITY).unit("N.m").min(0.0).accepts_infinity()
        .describe("Hard bound on |change of tau2| per sample (INF: none)"),
    Variable::real("q1_min", vr::Q1_MIN).parameter().start(f64::NEG_INFINITY).unit("rad").accepts_infinity()
        .describe("Soft lower bound on predicted q1 (-INF: none)"),
    Variable::real("q1_max", vr::Q1_MAX).parameter().start(f64::INFINITY).unit("rad").accepts_infinity()
        .describe("Soft upper bound on predicted q1 (INF: none)"),
    Variable::real("q2_min", vr::Q2_MIN).parameter().start(f64::NEG_INFINITY).unit("rad").accepts_infinity()
        .describe("Soft lower bound on predicted q2 (-INF: none)"),
    Variable::real("q2_max", vr::Q2_MAX).parameter().start(f64::INFINITY).unit("rad").accepts_infinity()
        .describe("Soft upper bound on predicted q2 (INF: none)"),
    Variable::real("ecr_weight", vr::ECR_WEIGHT).parameter().start(1e5).min(0.0)
        .describe("Weight of the squared slack of the soft output bounds (MATLAB's ECR)"),
    Variable::real("input_noise_var", vr::INPUT_NOISE).parameter().start(1.0).min(0.0)
        .describe("Estimator: variance of the white noise on each scaled torque (enters through B); MATLAB default 1"),
    Variable::real("disturbance_noise_var", vr::DISTURBANCE_NOISE).parameter().start(1.0).min(1e-300)
        .describe("Estimator: variance of the unit white noise driving each output-disturbance integrator (1/s discretised at Ts: noise gain Ts), scaled units; MATLAB default 1"),
    Variable::real("measurement_noise_var", vr::MEASUREMENT_NOISE).parameter().start(1.0).min(1e-300)
        .describe("Estimator: variance of the measurement noise on each scaled angle; MATLAB default 1 (a smaller value trusts the measurements more: faster offset removal)"),
    Variable::string("model_path", vr::MODEL_PATH)
        .parameter()
        .start_string("")
        .describe("Model JSON written by `twolink identify`; empty: resources/model.json"),
];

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
    // inputs [q1_meas, q2_meas, q1_ref, q2_ref]
    inputs: [f64; 4],
    // outputs
    tau: [f64; 2],
    solve_time: f64,
    slack: f64,
    qp_status: i32,
    qp_iterations: i32,
    // timing and controller state
    start_time: f64,
    samples_done: u64,
    pending: Option<Pending>,
    mpc_state: Option<MpcState>,
    /// The model text as loaded, so a restored state can rebuild the controller.
    model_json: Option<String>,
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

    fn build(&self, json: &str, origin: &str) -> Result<Mpc, FmuError> {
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
        Mpc::new(model, settings).map_err(|e| FmuError::error(format!("{origin}: {e}")))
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

    fn sample_time(&self, index: u64) -> f64 {
        self.start_time + index as f64 * self.ts
    }

    /// Two times closer than this are the same instant (rounding of summed steps).
    fn time_tolerance(time: f64) -> f64 {
        1e-9 * time.abs().max(1.0)
    }

    /// True when `time` is the next (not yet committed) sample instant.
    fn at_sample(&self, time: f64) -> bool {
        (time - self.sample_time(self.samples_done)).abs() <= Self::time_tolerance(time)
    }

    /// Index of the first sample instant at or after `time` (within the tolerance).
    fn first_sample_from(&self, time: f64) -> u64 {
        let tol = Self::time_tolerance(time);
        let mut index = ((time - tol - self.start_time) / self.ts).ceil().max(0.0) as u64;
        index = index.max(self.samples_done);
        while index > self.samples_done && self.sample_time(index - 1) >= time - tol {
            index -= 1;
        }
        while self.sample_time(index) < time - tol {
            index += 1;
        }
        index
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
        let sample = self.samples_done;
        let mpc = self.controller()?;
        if let Some(state) = restore {
            mpc.set_state(state)
                .map_err(|e| FmuError::error(format!("controller state: {e}")))?;
        }
        let state_before = mpc.state().clone();
        let step = mpc
            .step(&inputs[..2], &inputs[2..])
            .map_err(|e| FmuError::error(e.to_string()))?;
        if let Some(warning) = &step.warning {
            log.warning(&format!("sample {sample}: {warning}"));
        }
        self.mpc_state = Some(mpc.state().clone());
        self.show(&step);
        self.pending = Some(Pending {
            inputs,
            state_before,
        });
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
            inputs: [0.0; 4],
            tau: [0.0; 2],
            solve_time: 0.0,
            slack: 0.0,
            qp_status: 0,
            qp_iterations: 0,
            start_time: 0.0,
            samples_done: 0,
            pending: None,
            mpc_state: None,
            model_json: None,
            runtime: Runtime(None),
        })
    }

    fn get_real(&self, r: ValueReference) -> f64 {
        match r {
            vr::Q1_MEAS..=vr::Q2_REF => self.inputs[(r - vr::Q1_MEAS) as usize],
            vr::TAU1 => self.tau[0],
            vr::TAU2 => self.tau[1],
            vr::SOLVE_TIME => self.solve_time,
            vr::SLACK => self.slack,
            vr::TS => self.ts,
            vr::WY1 => self.wy[0],
            vr::WY2 => self.wy[1],
            vr::WU1 => self.wu[0],
            vr::WU2 => self.wu[1],
            vr::WDU1 => self.wdu[0],
            vr::WDU2 => self.wdu[1],
            vr::TAU1_MIN => self.tau_min[0],
            vr::TAU1_MAX => self.tau_max[0],
            vr::TAU2_MIN => self.tau_min[1],
            vr::TAU2_MAX => self.tau_max[1],
            vr::DTAU1_MAX => self.dtau_max[0],
            vr::DTAU2_MAX => self.dtau_max[1],
            vr::Q1_MIN => self.q_min[0],
            vr::Q1_MAX => self.q_max[0],
            vr::Q2_MIN => self.q_min[1],
            vr::Q2_MAX => self.q_max[1],
            vr::ECR_WEIGHT => self.ecr_weight,
            vr::INPUT_NOISE..=vr::MEASUREMENT_NOISE => self.noise[(r - vr::INPUT_NOISE) as usize],
            vr::TAU1_SCALE..=vr::Q2_SCALE => self.scale[(r - vr::TAU1_SCALE) as usize],
            _ => 0.0, // unreachable: the glue checks vr against the table
        }
    }

    fn set_real(&mut self, r: ValueReference, value: f64) -> Result<(), FmuError> {
        let slot = match r {
            vr::Q1_MEAS..=vr::Q2_REF => &mut self.inputs[(r - vr::Q1_MEAS) as usize],
            vr::TS => &mut self.ts,
            vr::WY1 => &mut self.wy[0],
            vr::WY2 => &mut self.wy[1],
            vr::WU1 => &mut self.wu[0],
            vr::WU2 => &mut self.wu[1],
            vr::WDU1 => &mut self.wdu[0],
            vr::WDU2 => &mut self.wdu[1],
            vr::TAU1_MIN => &mut self.tau_min[0],
            vr::TAU1_MAX => &mut self.tau_max[0],
            vr::TAU2_MIN => &mut self.tau_min[1],
            vr::TAU2_MAX => &mut self.tau_max[1],
            vr::DTAU1_MAX => &mut self.dtau_max[0],
            vr::DTAU2_MAX => &mut self.dtau_max[1],
            vr::Q1_MIN => &mut self.q_min[0],
            vr::Q1_MAX => &mut self.q_max[0],
            vr::Q2_MIN => &mut self.q_min[1],
            vr::Q2_MAX => &mut self.q_max[1],
            vr::ECR_WEIGHT => &mut self.ecr_weight,
            vr::INPUT_NOISE..=vr::MEASUREMENT_NOISE => {
                &mut self.noise[(r - vr::INPUT_NOISE) as usize]
            }
            vr::TAU1_SCALE..=vr::Q2_SCALE => &mut self.scale[(r - vr::TAU1_SCALE) as usize],
            _ => return Err(FmuError::error(format!("vr {r} is not settable"))),
        };
        *slot = value;
        Ok(())
    }

    fn get_integer(&self, r: ValueReference) -> i32 {
        match r {
            vr::QP_STATUS => self.qp_status,
            vr::QP_ITERATIONS => self.qp_iterations,
            vr::NP => self.np,
            vr::NU => self.nu,
            _ => 0,
        }
    }

    fn set_integer(&mut self, r: ValueReference, value: i32) -> Result<(), FmuError> {
        match r {
            vr::NP => self.np = value,
            vr::NU => self.nu = value,
            _ => return Err(FmuError::error(format!("vr {r} is not settable"))),
        }
        Ok(())
    }

    fn get_string(&self, _r: ValueReference) -> String {
        self.model_path.clone()
    }

    fn set_string(&mut self, _r: ValueReference, value: &str) -> Result<(), FmuError> {
        self.model_path = value.to_string();
        Ok(())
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
            let text = std::fs::read_to_string(&path).map_err(|e| {
                FmuError::error(format!(
                    "model_path `{}`: cannot read it: {e}",
                    path.display()
                ))
            })?;
            (text, path.display().to_string())
        };
        let mpc = self.build(&json, &origin)?;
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
        self.mpc_state = Some(mpc.state().clone());
        self.runtime = Runtime(Some(Box::new(mpc)));
        self.model_json = Some(json);
        self.start_time = start_time;
        self.samples_done = 0;
        self.pending = None;
        Ok(())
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
        let inside = self.first_sample_from(end) - self.samples_done;
        if inside == 0 {
            return Ok(());
        }
        let mut predicted = inside;
        if !sample_at_start {
            // The inputs held over this step are newer than the last sample: measure.
            let sample = self.samples_done;
            let inputs = self.inputs;
            let mpc = self.controller()?;
            let step = mpc
                .step(&inputs[..2], &inputs[2..])
                .map_err(|e| FmuError::error(e.to_string()))?;
            if let Some(warning) = &step.warning {
                log.warning(&format!("sample {sample}: {warning}"));
            }
            self.show(&step);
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
