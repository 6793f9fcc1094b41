//! `twolink_plant`: the nonlinear two-link arm as an FMI 2.0 FMU for Co-Simulation (fixed-step
//! DOP853 or RK4 inside) and Model Exchange (the importer integrates q1, q2, dq1, dq2), one binary.
//!
//! A thin adapter: the physics is `twolink-arm`, the FMI machinery `twolink-fmi2`. This
//! file holds the one declaration of the variables (table, value references and where
//! each value lives in [`Plant`]). The same binary is the FMI 3.0 FMU too: there the
//! scalars marked `.element_of` are the arrays `tau[2]`, `q[2]`, `dq[2]` and their
//! derivatives.

use serde::{Deserialize, Serialize};
use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmError, ArmParams, ArmState, Integrator, Method};
use twolink_fmi2::{
    ContinuousModel, DefaultExperiment, FmuError, InstanceContext, Logger, Model, ModelInfo,
    RestoredState,
};

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;
/// Default joint damping (N·m·s/rad): the plant the packaged MPC model was identified on,
/// so the two FMUs at their defaults are a matching pair.
const DEFAULT_DAMPING: [f64; 2] = [200.0, 100.0];
/// Smallest nonzero `max_substep` (s): below it one 0.01 s step would take more than
/// 1e5 substeps, and the substep limit of `twolink-arm` would let a single step run
/// for seconds. (The FMI range of `max_substep` has to admit 0, "the default".)
const MIN_MAX_SUBSTEP: f64 = 1e-7;

/// Values of the `integrator` parameter.
const METHOD_RK4: i32 = 0;
const METHOD_DOP853: i32 = 1;

/// Default start of joint 2: 0.3 rad below the MPC's default set-point q* = (−π/2, π/2),
/// so the default pair runs the paper's set-point task.
const DEFAULT_Q2_0: f64 = HALF_PI - 0.3;

twolink_fmi2::fmi2_variables! {
    /// The one declaration of the plant's interface. Defaults are the paper's Table 1.
    pub static VARIABLES: Plant;
    TAU1 = 1 real("tau1") {
        .element_of("tau")
        .input()
        .start(0.0)
        .unit("N.m")
        .describe("Joint 1 (shoulder) torque, held constant over a communication step")
    } field(tau[0]),
    TAU2 = 2 real("tau2") {
        .element_of("tau")
        .input()
        .start(0.0)
        .unit("N.m")
        .describe("Joint 2 (elbow) torque, held constant over a communication step")
    } field(tau[1]),
    Q1 = 3 real("q1") {
        .element_of("q")
        .output()
        .depends_on(&[])
        .initially_depends_on(&["q1_0"])
        .unit("rad")
        .describe("Joint 1 angle from the horizontal axis (y up)")
    } computed(|m: &Plant| m.pose()[0]),
    Q2 = 4 real("q2") {
        .element_of("q")
        .output()
        .depends_on(&[])
        .initially_depends_on(&["q2_0"])
        .unit("rad")
        .describe("Joint 2 angle relative to link 1")
    } computed(|m: &Plant| m.pose()[1]),
    DQ1 = 5 real("dq1") {
        .element_of("dq")
        .output()
        .depends_on(&[])
        .initially_depends_on(&["dq1_0"])
        .unit("rad/s")
        .describe("Joint 1 angular velocity")
    } computed(|m: &Plant| m.pose()[2]),
    DQ2 = 6 real("dq2") {
        .element_of("dq")
        .output()
        .depends_on(&[])
        .initially_depends_on(&["dq2_0"])
        .unit("rad/s")
        .describe("Joint 2 angular velocity")
    } computed(|m: &Plant| m.pose()[3]),
    X_TIP = 7 real("x_tip") {
        .output()
        .depends_on(&[])
        .initially_depends_on(&["l1", "l2", "q1_0", "q2_0"])
        .unit("m")
        .describe("End-effector x position (tip of link 2, length l2)")
    } computed(|m: &Plant| m.tip().0),
    Y_TIP = 8 real("y_tip") {
        .output()
        .depends_on(&[])
        .initially_depends_on(&["l1", "l2", "q1_0", "q2_0"])
        .unit("m")
        .describe("End-effector y position (tip of link 2, length l2)")
    } computed(|m: &Plant| m.tip().1),
    M1 = 10 real("m1") {
        .parameter()
        .start(50.0)
        .unit("kg")
        .describe("Mass of link 1")
    } field(params.m1),
    M2 = 11 real("m2") {
        .parameter()
        .start(150.0)
        .unit("kg")
        .describe("Mass of link 2")
    } field(params.m2),
    L1 = 12 real("l1") {
        .parameter()
        .start(1.0)
        .unit("m")
        .describe("Length of link 1")
    } field(params.l1),
    LC1 = 13 real("lc1") {
        .parameter()
        .start(0.5)
        .unit("m")
        .describe("Joint 1 to centre of mass of link 1 (<= l1)")
    } field(params.lc1),
    LC2 = 14 real("lc2") {
        .parameter()
        .start(0.8)
        .unit("m")
        .describe("Joint 2 to centre of mass of link 2 (<= l2)")
    } field(params.lc2),
    I1 = 15 real("I1") {
        .parameter()
        .start(5.0)
        .unit("kg.m2")
        .describe("Moment of inertia of link 1 about its centre of mass")
    } field(params.i1),
    I2 = 16 real("I2") {
        .parameter()
        .start(50.0)
        .unit("kg.m2")
        .describe("Moment of inertia of link 2 about its centre of mass")
    } field(params.i2),
    G = 17 real("g") {
        .parameter()
        .start(9.81)
        .unit("m/s2")
        .describe("Gravitational acceleration (along -y)")
    } field(params.g),
    B1 = 18 real("b1") {
        .parameter()
        .start(DEFAULT_DAMPING[0])
        .unit("N.m.s/rad")
        .describe("Viscous damping of joint 1 (default: the geared joint the MPC FMU's model was identified on)")
    } field(params.b1),
    B2 = 19 real("b2") {
        .parameter()
        .start(DEFAULT_DAMPING[1])
        .unit("N.m.s/rad")
        .describe("Viscous damping of joint 2 (default: the geared joint the MPC FMU's model was identified on)")
    } field(params.b2),
    L2 = 20 real("l2") {
        .parameter()
        .start(1.0)
        .unit("m")
        .describe("Length of link 2 (tip position only; not in the paper's Table 1)")
    } field(params.l2),
    Q1_0 = 21 real("q1_0") {
        .parameter()
        .start(-HALF_PI)
        .unit("rad")
        .describe("Initial joint 1 angle (default: link 1 hanging)")
    } field(initial[0]),
    Q2_0 = 22 real("q2_0") {
        .parameter()
        .start(DEFAULT_Q2_0)
        .unit("rad")
        .describe("Initial joint 2 angle (default: link 2 0.3 rad below horizontal, the paper's set-point task)")
    } field(initial[1]),
    DQ1_0 = 23 real("dq1_0") {
        .parameter()
        .start(0.0)
        .unit("rad/s")
        .describe("Initial joint 1 angular velocity")
    } field(initial[2]),
    DQ2_0 = 24 real("dq2_0") {
        .parameter()
        .start(0.0)
        .unit("rad/s")
        .describe("Initial joint 2 angular velocity")
    } field(initial[3]),
    MAX_SUBSTEP = 25 real("max_substep") {
        .parameter()
        .start(0.0)
        .unit("s")
        .min(0.0)
        .max(1.0)
        .describe("Largest internal integration step (Co-Simulation); each communication step is split into equal substeps. 0: the method's default (DOP853 0.01 s, RK4 2.5e-4 s)")
    } field(max_substep),
    INTEGRATOR = 26 integer("integrator") {
        .parameter()
        .start_integer(METHOD_DOP853)
        .range_integer(METHOD_RK4, METHOD_DOP853)
        .describe("Co-Simulation integration method: 1 = DOP853 (8th order, fixed step), 0 = classical RK4")
    } field(integrator),
    // The state derivatives (Model Exchange): the states are q1, q2, dq1, dq2.
    DER_Q1 = 30 real("der(q1)") {
        .element_of("der(q)")
        .local()
        .derivative_of("q1")
        .initially_depends_on(&["dq1_0"])
        .unit("rad/s")
        .describe("Time derivative of q1 (= dq1)")
    } computed(|m: &Plant| m.derivatives()[0]),
    DER_Q2 = 31 real("der(q2)") {
        .element_of("der(q)")
        .local()
        .derivative_of("q2")
        .initially_depends_on(&["dq2_0"])
        .unit("rad/s")
        .describe("Time derivative of q2 (= dq2)")
    } computed(|m: &Plant| m.derivatives()[1]),
    DER_DQ1 = 32 real("der(dq1)") {
        .element_of("der(dq)")
        .local()
        .derivative_of("dq1")
        .unit("rad/s2")
        .describe("Joint 1 angular acceleration from the equations of motion")
    } computed(|m: &Plant| m.derivatives()[2]),
    DER_DQ2 = 33 real("der(dq2)") {
        .element_of("der(dq)")
        .local()
        .derivative_of("dq2")
        .unit("rad/s2")
        .describe("Joint 2 angular acceleration from the equations of motion")
    } computed(|m: &Plant| m.derivatives()[3]),
}

// The table declares the state derivatives of Model Exchange, and the binary exports
// Model Exchange (`export_fmi2!(Plant, model_exchange)` below).
const _: () = assert!(INFO.declares_derivatives());

pub static INFO: ModelInfo = ModelInfo {
    model_identifier: "twolink_plant",
    model_name: "twolink_plant",
    description: "Nonlinear planar two-link robot arm (Euler-Lagrange, Table 1 of the paper), \
                  fixed-step DOP853 (or RK4) under zero-order-hold joint torques",
    version: twolink_version::VERSION,
    generation_tool: twolink_version::GENERATION_TOOL,
    variables: VARIABLES,
    fmi3_variables: &[],
    naming_convention: twolink_fmi2::NamingConvention::Flat,
    vendor_annotation: None,
    default_experiment: DefaultExperiment {
        start_time: 0.0,
        stop_time: 10.0,
        step_size: 0.01,
        // For Model Exchange (the importer's integrator; Co-Simulation steps with its own
        // and ignores it): at 1e-8 fmpy's CVode run stays within 2e-7 rad of the
        // Co-Simulation one over this experiment (at 1e-6: 4e-6 rad).
        tolerance: 1e-8,
    },
};

/// The plant instance: parameters, initial and current state, held torques.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Plant {
    params: ArmParams,
    /// [q1, q2, dq1, dq2] at the start (parameters q1_0 …).
    initial: [f64; 4],
    /// [q1, q2, dq1, dq2] now (from `initial` at fmi2ExitInitializationMode).
    state: [f64; 4],
    tau: [f64; 2],
    /// 0: the method's default.
    max_substep: f64,
    /// `METHOD_RK4` or `METHOD_DOP853` (the glue enforces the declared range).
    integrator: i32,
    initialized: bool,
}

impl Plant {
    fn arm_state(&self) -> ArmState {
        ArmState::from_array(self.state)
    }

    /// The integrator the parameters `integrator` and `max_substep` select.
    fn integrator(&self) -> Result<Integrator, FmuError> {
        let method = match self.integrator {
            METHOD_RK4 => Method::Rk4,
            METHOD_DOP853 => Method::Dop853,
            other => return Err(FmuError::error(format!("integrator = {other}: 0 or 1"))),
        };
        if self.max_substep == 0.0 {
            return Ok(Integrator::with_method(method));
        }
        if self.max_substep < MIN_MAX_SUBSTEP {
            return Err(FmuError::error(format!(
                "max_substep = {} s: 0 (the method's default) or at least {MIN_MAX_SUBSTEP} s",
                self.max_substep
            )));
        }
        Integrator::new(method, self.max_substep)
            .map_err(|e| FmuError::error(format!("max_substep: {e}")))
    }

    /// [q1, q2, dq1, dq2] as the outputs show it: before initialisation the start pose
    /// being set up, afterwards the simulated state.
    fn pose(&self) -> [f64; 4] {
        if self.initialized {
            self.state
        } else {
            self.initial
        }
    }

    /// d/dt [q1, q2, dq1, dq2] at the pose shown under the current torques.
    fn derivatives(&self) -> [f64; 4] {
        let [q1, q2, dq1, dq2] = self.pose();
        let tau = Vector2::new(self.tau[0], self.tau[1]);
        let ddq = self
            .params
            .acceleration(&Vector2::new(q1, q2), &Vector2::new(dq1, dq2), &tau);
        [dq1, dq2, ddq[0], ddq[1]]
    }

    /// The end-effector position of the pose shown.
    fn tip(&self) -> (f64, f64) {
        let [q1, q2, ..] = self.pose();
        self.params.tip_position(&Vector2::new(q1, q2))
    }
}

impl Model for Plant {
    fn built_in_info() -> &'static ModelInfo {
        &INFO
    }

    fn instantiate(_context: &InstanceContext, _log: &Logger) -> Result<Self, FmuError> {
        // Every field is overwritten by the table's start values right after this.
        Ok(Plant {
            params: ArmParams::default(),
            initial: [0.0; 4],
            state: [0.0; 4],
            tau: [0.0; 2],
            max_substep: 0.0,
            integrator: METHOD_DOP853,
            initialized: false,
        })
    }

    fn exit_initialization_mode(
        &mut self,
        _context: &InstanceContext,
        _start_time: f64,
        log: &Logger,
    ) -> Result<(), FmuError> {
        self.params
            .validate()
            .map_err(|e| FmuError::error(format!("non-physical parameter: {e}")))?;
        self.integrator()?;
        self.state = self.initial;
        self.initialized = true;
        log.debug(&format!(
            "initialised at q = ({}, {}) rad, dq = ({}, {}) rad/s",
            self.state[0], self.state[1], self.state[2], self.state[3]
        ));
        Ok(())
    }

    fn do_step(&mut self, _time: f64, step: f64, _log: &Logger) -> Result<(), FmuError> {
        let next = self
            .integrator()?
            .advance(
                &self.params,
                &self.arm_state(),
                Vector2::new(self.tau[0], self.tau[1]),
                step,
            )
            .map_err(|e| match e {
                // A smaller communication step needs fewer substeps: the master may retry.
                ArmError::TooStiff { .. } | ArmError::TooManySubsteps { .. } => {
                    FmuError::discard(e.to_string())
                }
                _ => FmuError::error(e.to_string()),
            })?;
        self.state = next.to_array();
        Ok(())
    }

    fn check_restored(&self, restored: &RestoredState) -> Result<(), String> {
        // Parameters, inputs and the shown pose are checked against the table by the glue;
        // the simulated state is hidden before initialisation.
        if let Some((i, v)) = self.state.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(format!("state component {i} = {v} is not finite"));
        }
        if restored
            .initialized
            .is_some_and(|done| done != self.initialized)
        {
            return Err(format!(
                "the model says initialised = {}, the FMU's state machine disagrees",
                self.initialized
            ));
        }
        if self.initialized {
            self.params
                .validate()
                .map_err(|e| format!("non-physical parameter: {e}"))?;
            self.integrator().map_err(|e| e.to_string())?;
        }
        Ok(())
    }
}

impl ContinuousModel for Plant {
    fn set_continuous_states(&mut self, x: &[f64]) -> Result<(), FmuError> {
        // The glue checked the length (4, from the table) and that every value is finite.
        self.state.copy_from_slice(x);
        Ok(())
    }
}

twolink_fmi2::export_fmi2!(Plant, model_exchange);
// FMI 3.0 from the same binary: the fmi3* symbols do not collide with the fmi2* ones.
twolink_fmi2::export_fmi3!(Plant, model_exchange);
