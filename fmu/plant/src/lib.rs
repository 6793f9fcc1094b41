//! `twolink_plant`: the nonlinear two-link arm as an FMI 2.0 co-simulation FMU.
//!
//! A thin adapter: the physics is `twolink-arm`, the FMI machinery `twolink-fmi2`. This
//! file holds the one variable table and the mapping of value references to fields.

use serde::{Deserialize, Serialize};
use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmParams, ArmState, Integrator, DEFAULT_MAX_SUBSTEP};
use twolink_fmi2::{
    DefaultExperiment, FmuError, InstanceContext, Logger, Model, ModelInfo, ValueReference,
    Variable,
};

/// Value references (one per variable, all Real).
pub mod vr {
    use twolink_fmi2::ValueReference;
    pub const TAU1: ValueReference = 1;
    pub const TAU2: ValueReference = 2;
    pub const Q1: ValueReference = 3;
    pub const Q2: ValueReference = 4;
    pub const DQ1: ValueReference = 5;
    pub const DQ2: ValueReference = 6;
    pub const X_TIP: ValueReference = 7;
    pub const Y_TIP: ValueReference = 8;
    pub const M1: ValueReference = 10;
    pub const M2: ValueReference = 11;
    pub const L1: ValueReference = 12;
    pub const LC1: ValueReference = 13;
    pub const LC2: ValueReference = 14;
    pub const I1: ValueReference = 15;
    pub const I2: ValueReference = 16;
    pub const G: ValueReference = 17;
    pub const B1: ValueReference = 18;
    pub const B2: ValueReference = 19;
    pub const L2: ValueReference = 20;
    pub const Q1_0: ValueReference = 21;
    pub const Q2_0: ValueReference = 22;
    pub const DQ1_0: ValueReference = 23;
    pub const DQ2_0: ValueReference = 24;
    pub const MAX_SUBSTEP: ValueReference = 25;
}

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;
/// Default joint damping (N·m·s/rad): the plant the packaged MPC model was identified on,
/// so the two FMUs at their defaults are a matching pair.
const DEFAULT_DAMPING: [f64; 2] = [200.0, 100.0];
/// Default start of joint 2: 0.3 rad below the MPC's default set-point q* = (−π/2, π/2),
/// so the default pair runs the paper's set-point task.
const DEFAULT_Q2_0: f64 = HALF_PI - 0.3;

/// The one declaration of the plant's interface. Defaults are the paper's Table 1.
pub static VARIABLES: &[Variable] = &[
    Variable::real("tau1", vr::TAU1)
        .input()
        .start(0.0)
        .unit("N.m")
        .describe("Joint 1 (shoulder) torque, held constant over a communication step"),
    Variable::real("tau2", vr::TAU2)
        .input()
        .start(0.0)
        .unit("N.m")
        .describe("Joint 2 (elbow) torque, held constant over a communication step"),
    Variable::real("q1", vr::Q1)
        .output()
        .depends_on(&[])
        .initially_depends_on(&["q1_0"])
        .unit("rad")
        .describe("Joint 1 angle from the horizontal axis (y up)"),
    Variable::real("q2", vr::Q2)
        .output()
        .depends_on(&[])
        .initially_depends_on(&["q2_0"])
        .unit("rad")
        .describe("Joint 2 angle relative to link 1"),
    Variable::real("dq1", vr::DQ1)
        .output()
        .depends_on(&[])
        .initially_depends_on(&["dq1_0"])
        .unit("rad/s")
        .describe("Joint 1 angular velocity"),
    Variable::real("dq2", vr::DQ2)
        .output()
        .depends_on(&[])
        .initially_depends_on(&["dq2_0"])
        .unit("rad/s")
        .describe("Joint 2 angular velocity"),
    Variable::real("x_tip", vr::X_TIP)
        .output()
        .depends_on(&[])
        .initially_depends_on(&["l1", "l2", "q1_0", "q2_0"])
        .unit("m")
        .describe("End-effector x position (tip of link 2, length l2)"),
    Variable::real("y_tip", vr::Y_TIP)
        .output()
        .depends_on(&[])
        .initially_depends_on(&["l1", "l2", "q1_0", "q2_0"])
        .unit("m")
        .describe("End-effector y position (tip of link 2, length l2)"),
    Variable::real("m1", vr::M1)
        .parameter()
        .start(50.0)
        .unit("kg")
        .describe("Mass of link 1"),
    Variable::real("m2", vr::M2)
        .parameter()
        .start(150.0)
        .unit("kg")
        .describe("Mass of link 2"),
    Variable::real("l1", vr::L1)
        .parameter()
        .start(1.0)
        .unit("m")
        .describe("Length of link 1"),
    Variable::real("lc1", vr::LC1)
        .parameter()
        .start(0.5)
        .unit("m")
        .describe("Joint 1 to centre of mass of link 1 (<= l1)"),
    Variable::real("lc2", vr::LC2)
        .parameter()
        .start(0.8)
        .unit("m")
        .describe("Joint 2 to centre of mass of link 2 (<= l2)"),
    Variable::real("I1", vr::I1)
        .parameter()
        .start(5.0)
        .unit("kg.m2")
        .describe("Moment of inertia of link 1 about its centre of mass"),
    Variable::real("I2", vr::I2)
        .parameter()
        .start(50.0)
        .unit("kg.m2")
        .describe("Moment of inertia of link 2 about its centre of mass"),
    Variable::real("g", vr::G)
        .parameter()
        .start(9.81)
        .unit("m/s2")
        .describe("Gravitational acceleration (along -y)"),
    Variable::real("b1", vr::B1)
        .parameter()
        .start(DEFAULT_DAMPING[0])
        .unit("N.m.s/rad")
        .describe("Viscous damping of joint 1 (default: the geared joint the MPC FMU's model was identified on)"),
    Variable::real("b2", vr::B2)
        .parameter()
        .start(DEFAULT_DAMPING[1])
        .unit("N.m.s/rad")
        .describe("Viscous damping of joint 2 (default: the geared joint the MPC FMU's model was identified on)"),
    Variable::real("l2", vr::L2)
        .parameter()
        .start(1.0)
        .unit("m")
        .describe("Length of link 2 (tip position only; not in the paper's Table 1)"),
    Variable::real("q1_0", vr::Q1_0)
        .parameter()
        .start(-HALF_PI)
        .unit("rad")
        .describe("Initial joint 1 angle (default: link 1 hanging)"),
    Variable::real("q2_0", vr::Q2_0)
        .parameter()
        .start(DEFAULT_Q2_0)
        .unit("rad")
        .describe("Initial joint 2 angle (default: link 2 0.3 rad below horizontal, the paper's set-point task)"),
    Variable::real("dq1_0", vr::DQ1_0)
        .parameter()
        .start(0.0)
        .unit("rad/s")
        .describe("Initial joint 1 angular velocity"),
    Variable::real("dq2_0", vr::DQ2_0)
        .parameter()
        .start(0.0)
        .unit("rad/s")
        .describe("Initial joint 2 angular velocity"),
    Variable::real("max_substep", vr::MAX_SUBSTEP)
        .parameter()
        .start(DEFAULT_MAX_SUBSTEP)
        .unit("s")
        .min(1e-7)
        .max(1.0)
        .describe(
            "Largest internal RK4 step; each communication step is split into equal substeps",
        ),
];

pub static INFO: ModelInfo = ModelInfo {
    model_identifier: "twolink_plant",
    model_name: "twolink_plant",
    description: "Nonlinear planar two-link robot arm (Euler-Lagrange, Table 1 of the paper), \
                  fixed-step RK4 under zero-order-hold joint torques",
    version: env!("CARGO_PKG_VERSION"),
    variables: VARIABLES,
    default_experiment: DefaultExperiment {
        start_time: 0.0,
        stop_time: 10.0,
        step_size: 0.01,
        tolerance: 1e-6,
    },
};

/// The plant instance: parameters, initial and current state, held torques.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Plant {
    params: ArmParams,
    /// [q1, q2, dq1, dq2] at the start (parameters q1_0 …).
    initial: [f64; 4],
    /// [q1, q2, dq1, dq2] now. Before initialisation it mirrors `initial`.
    state: [f64; 4],
    tau: [f64; 2],
    max_substep: f64,
    initialized: bool,
}

impl Plant {
    fn arm_state(&self) -> ArmState {
        ArmState::from_array(self.state)
    }
}

impl Model for Plant {
    const INFO: &'static ModelInfo = &INFO;

    fn instantiate(_context: &InstanceContext, _log: &Logger) -> Result<Self, FmuError> {
        // Every field is overwritten by the table's start values right after this.
        Ok(Plant {
            params: ArmParams::default(),
            initial: [0.0; 4],
            state: [0.0; 4],
            tau: [0.0; 2],
            max_substep: DEFAULT_MAX_SUBSTEP,
            initialized: false,
        })
    }

    fn get_real(&self, r: ValueReference) -> f64 {
        let p = &self.params;
        match r {
            vr::TAU1 => self.tau[0],
            vr::TAU2 => self.tau[1],
            vr::Q1 => self.state[0],
            vr::Q2 => self.state[1],
            vr::DQ1 => self.state[2],
            vr::DQ2 => self.state[3],
            vr::X_TIP => {
                p.tip_position(&Vector2::new(self.state[0], self.state[1]))
                    .0
            }
            vr::Y_TIP => {
                p.tip_position(&Vector2::new(self.state[0], self.state[1]))
                    .1
            }
            vr::M1 => p.m1,
            vr::M2 => p.m2,
            vr::L1 => p.l1,
            vr::LC1 => p.lc1,
            vr::LC2 => p.lc2,
            vr::I1 => p.i1,
            vr::I2 => p.i2,
            vr::G => p.g,
            vr::B1 => p.b1,
            vr::B2 => p.b2,
            vr::L2 => p.l2,
            vr::Q1_0 => self.initial[0],
            vr::Q2_0 => self.initial[1],
            vr::DQ1_0 => self.initial[2],
            vr::DQ2_0 => self.initial[3],
            vr::MAX_SUBSTEP => self.max_substep,
            _ => f64::NAN, // unreachable: the glue checks vr against the table
        }
    }

    fn set_real(&mut self, r: ValueReference, value: f64) -> Result<(), FmuError> {
        let p = &mut self.params;
        let initial_index = match r {
            vr::Q1_0 => Some(0),
            vr::Q2_0 => Some(1),
            vr::DQ1_0 => Some(2),
            vr::DQ2_0 => Some(3),
            _ => None,
        };
        if let Some(i) = initial_index {
            self.initial[i] = value;
            if !self.initialized {
                self.state[i] = value; // outputs show the start pose during initialisation
            }
            return Ok(());
        }
        match r {
            vr::TAU1 => self.tau[0] = value,
            vr::TAU2 => self.tau[1] = value,
            vr::M1 => p.m1 = value,
            vr::M2 => p.m2 = value,
            vr::L1 => p.l1 = value,
            vr::LC1 => p.lc1 = value,
            vr::LC2 => p.lc2 = value,
            vr::I1 => p.i1 = value,
            vr::I2 => p.i2 = value,
            vr::G => p.g = value,
            vr::B1 => p.b1 = value,
            vr::B2 => p.b2 = value,
            vr::L2 => p.l2 = value,
            vr::MAX_SUBSTEP => self.max_substep = value,
            _ => return Err(FmuError::error(format!("vr {r} is not settable"))),
        }
        Ok(())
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
        Integrator::new(self.max_substep)
            .map_err(|e| FmuError::error(format!("max_substep: {e}")))?;
        self.state = self.initial;
        self.initialized = true;
        log.debug(&format!(
            "initialised at q = ({}, {}) rad, dq = ({}, {}) rad/s",
            self.state[0], self.state[1], self.state[2], self.state[3]
        ));
        Ok(())
    }

    fn do_step(&mut self, _time: f64, step: f64, _log: &Logger) -> Result<(), FmuError> {
        let integrator = Integrator::new(self.max_substep)
            .map_err(|e| FmuError::error(format!("max_substep: {e}")))?;
        let next = integrator
            .advance(
                &self.params,
                &self.arm_state(),
                Vector2::new(self.tau[0], self.tau[1]),
                step,
            )
            .map_err(|e| FmuError::error(e.to_string()))?;
        self.state = next.to_array();
        Ok(())
    }
}

twolink_fmi2::export_fmi2!(Plant);
