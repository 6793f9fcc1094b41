//! The experiment design of the paper's pipeline: every number the pipeline runs with,
//! and the typed settings of the two FMUs, converted to FMU variable values in one place
//! ([`MpcTuning::fmu_settings`], [`PlantSettings::fmu_settings`]).

use crate::runs::{joint_pd, mpc_fmu_settings};
use std::f64::consts::FRAC_PI_2;
use twolink_arm::nalgebra::Vector2;
use twolink_arm::ArmParams;
use twolink_controller::DisturbanceModel;
use twolink_cosim::identification_experiment::Stabiliser;
use twolink_cosim::{Setting, Value};
use twolink_mpc_interface::{
    disturbance_model_name, Common, InputField, OutputField, Slot, TableValue,
};

/// Controller sample time (paper) = sample time of the identification data.
pub const TS: f64 = 0.05;
/// The paper's set-point.
pub const Q_SET: [f64; 2] = [-FRAC_PI_2, FRAC_PI_2];
/// The hanging pose: both links straight down (the arm's stable equilibrium, G = 0).
pub const Q_HANGING: [f64; 2] = [-FRAC_PI_2, 0.0];
/// Start pose of the set-point task: link 2 0.3 rad below horizontal, at rest.
pub const Q_START: [f64; 2] = [-FRAC_PI_2, FRAC_PI_2 - 0.3];
/// PD stabiliser of the identification experiment (N·m/rad, N·m·s/rad).
pub const STAB_KP: [f64; 2] = [1000.0, 500.0];
pub const STAB_KD: [f64; 2] = [400.0, 200.0];
/// Input-rate weight of the MPC on scaled torques (MATLAB's default).
pub const RATE_WEIGHT: f64 = 0.1;
/// Viscous joint damping of the plant in every run (N·m·s/rad).
pub const DAMPING: [f64; 2] = [200.0, 100.0];
/// PRBS of the identification experiment: amplitude per joint (N·m), clock (samples).
pub const PRBS_AMPLITUDE: [f64; 2] = [50.0, 10.0];
pub const PRBS_CLOCK: usize = 4;
/// MPC torque bounds (N·m) and rate bounds (N·m per sample).
pub const U_MAX: f64 = 3000.0;
pub const DU_MAX: f64 = 250.0;
/// Duration of the set-point and trajectory runs (s).
pub const SETPOINT_SECONDS: f64 = 15.0;
pub const TRAJECTORY_SECONDS: f64 = 20.0;
/// Task-space circle: radius (m) and period (s).
pub const CIRCLE_RADIUS: f64 = 0.15;
pub const CIRCLE_PERIOD: f64 = 10.0;
/// Swing-up from the hanging pose to q*: duration of the minimum-jerk path (s) and of
/// the run (s).
pub const SWING_UP_SECONDS: f64 = 5.0;
pub const SWING_UP_RUN_SECONDS: f64 = 15.0;
/// Straight tip line from the tip of q*, (1, −1) m, to `LINE_END` (m) at `LINE_SPEED`
/// (m/s): 0.5 m in 5 s, a welding pass; the run lasts `LINE_RUN_SECONDS`.
pub const LINE_END: (f64, f64) = (1.3, -0.6);
pub const LINE_SPEED: f64 = 0.1;
pub const LINE_RUN_SECONDS: f64 = 10.0;
/// Control horizon of the trajectory-tracking tuning ([`MpcTuning::tracking`]).
pub const TRACKING_NU: i32 = 40;
/// The last seconds of a tracking run over which "holds the final pose" is judged.
pub const HOLD_SECONDS: f64 = 2.0;
/// Where the physics model is linearised: `PHYSICS_TILT` rad below q* on joint 2. At q*
/// itself joint 2 has zero stiffness, the linearisation has a pole exactly at z = 1, and
/// with MATLAB's default output-disturbance integrators the estimator model is not
/// detectable (the MPC FMU rejects it, as MATLAB warns); 0.01 rad below, the joint-2
/// stiffness is g·m2·lc2·sin 0.01 = 11.8 N·m/rad and the model is usable.
pub const PHYSICS_TILT: f64 = 0.01;
/// Fewest samples of the identification experiment the pipeline accepts.
pub const MIN_SAMPLES: usize = 200;

/// The arm the pipeline's numbers are computed for (the plant FMU's defaults).
pub fn arm_params() -> ArmParams {
    ArmParams::default()
}

/// The operating torque τ* = G(q*).
pub fn holding_torque() -> [f64; 2] {
    let g = arm_params().gravity(&Vector2::new(Q_SET[0], Q_SET[1]));
    [g[0], g[1]]
}

/// The joint PD of the identification experiment, around q* (`STAB_KP`, `STAB_KD`).
pub fn identification_stabiliser() -> Stabiliser {
    joint_pd(Q_SET, STAB_KP, STAB_KD)
}

/// The MPC FMU's tuning parameters the pipeline sets (the rest stay at the FMU's
/// defaults: scale factors from the model file, MATLAB's default estimator).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcTuning {
    /// Prediction and control horizons (samples).
    pub np: i32,
    pub nu: i32,
    /// Sample time (s); must equal the model's.
    pub ts: f64,
    /// Weights on the scaled outputs, inputs and input changes, per joint.
    pub output_weight: [f64; 2],
    pub input_weight: [f64; 2],
    pub rate_weight: [f64; 2],
    /// Symmetric hard torque bound |τ_j| ≤ bound (N·m).
    pub torque_bound: [f64; 2],
    /// Hard bound on the torque change per sample (N·m).
    pub rate_bound: [f64; 2],
    /// Estimator: measurement and disturbance noise variances (scaled units) and where
    /// the integrated disturbances act (at the outputs, MATLAB's default, or the inputs).
    pub measurement_noise: f64,
    pub disturbance_noise: f64,
    pub disturbance_model: DisturbanceModel,
}

impl MpcTuning {
    /// Every controller of the pipeline: Np = 100, Nu = 5, MATLAB's default weights,
    /// |τ| ≤ 3000 N·m and |Δτ| ≤ 250 N·m per sample.
    pub fn paper() -> Self {
        MpcTuning {
            np: 100,
            nu: 5,
            ts: TS,
            output_weight: [1.0; 2],
            input_weight: [0.0; 2],
            rate_weight: [RATE_WEIGHT; 2],
            torque_bound: [U_MAX; 2],
            rate_bound: [DU_MAX; 2],
            measurement_noise: 1.0,
            disturbance_noise: 1.0,
            disturbance_model: DisturbanceModel::Output,
        }
    }

    /// The trajectory-tracking tuning (same horizon, weights and bounds as
    /// [`MpcTuning::paper`]), used with and without preview alike:
    /// * `Nu = 40` (moves over the first 2 s of the 5 s horizon): with move blocking the
    ///   input is held from move Nu to the end of the horizon, and a previewed reference
    ///   that moves over the horizon pulls that held move towards its average. Circle,
    ///   order-4 model, RMS error q1 / q2 with preview against held: Nu = 5: 0.054 /
    ///   0.069 rad against 0.009 / 0.025 (preview worse than none); Nu = 20: 0.0018 /
    ///   0.0034 against 0.011 / 0.019 (6×); Nu = 40: 0.00044 / 0.00093 against 0.012 /
    ///   0.020 (22×). With the active-set QP the 80-variable problem costs little more
    ///   than the paper's 10. (`twolink reference circle --out c.csv`, then `twolink
    ///   simulate --mpc FMU --steps 400` with the settings of
    ///   [`crate::tracking`]'s runs and `mpc.Nu` varied.)
    /// * input disturbances (a load torque per joint): along a path the model's error is
    ///   mostly a gravity torque it does not know; output integrators follow it only with
    ///   a lag, and from the hanging pose the loop stalls at q2 ≈ 1.06 rad;
    /// * a fast estimator (measurement noise 1e-4, disturbance noise 100): the disturbance
    ///   changes along the path.
    pub fn tracking() -> Self {
        MpcTuning {
            nu: TRACKING_NU,
            measurement_noise: 1e-4,
            disturbance_noise: 100.0,
            disturbance_model: DisturbanceModel::Input,
            ..MpcTuning::paper()
        }
    }

    /// The tuning as values of the MPC FMU's table: the one mapping from these settings
    /// to the FMU's variables (by name, [`MpcTuning::fmu_settings`]) and to the
    /// controller library's settings (`crate::scheduling::library_settings`).
    pub fn table_values(&self) -> Vec<(Slot, TableValue)> {
        let real = TableValue::Real;
        let mut v = vec![
            (Slot::Common(Common::Np), TableValue::Integer(self.np)),
            (Slot::Common(Common::Nu), TableValue::Integer(self.nu)),
            (Slot::Common(Common::Ts), real(self.ts)),
        ];
        for j in 0..2 {
            v.extend([
                (
                    Slot::Output(j, OutputField::Weight),
                    real(self.output_weight[j]),
                ),
                (
                    Slot::Input(j, InputField::Weight),
                    real(self.input_weight[j]),
                ),
                (
                    Slot::Input(j, InputField::RateWeight),
                    real(self.rate_weight[j]),
                ),
                (Slot::Input(j, InputField::Min), real(-self.torque_bound[j])),
                (Slot::Input(j, InputField::Max), real(self.torque_bound[j])),
                (
                    Slot::Input(j, InputField::RateMax),
                    real(self.rate_bound[j]),
                ),
            ]);
        }
        v.extend([
            (
                Slot::Common(Common::MeasurementNoise),
                real(self.measurement_noise),
            ),
            (
                Slot::Common(Common::DisturbanceNoise),
                real(self.disturbance_noise),
            ),
            (
                Slot::Common(Common::DisturbanceModel),
                TableValue::String(disturbance_model_name(self.disturbance_model).into()),
            ),
        ]);
        v
    }

    /// The values of the MPC FMU's variables (`Np`, `wy1`, `tau1_min`, …).
    pub fn fmu_settings(&self) -> Vec<(String, Setting)> {
        mpc_fmu_settings(self.table_values())
    }
}

/// The plant FMU's parameters the pipeline sets: damping and the initial pose (at rest).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantSettings {
    /// Viscous joint damping b1, b2 (N·m·s/rad).
    pub damping: [f64; 2],
    /// Initial joint angles q1_0, q2_0 (rad).
    pub start: [f64; 2],
}

impl PlantSettings {
    /// The damped plant of every run, at rest at `start`.
    pub fn paper(start: [f64; 2]) -> Self {
        PlantSettings {
            damping: DAMPING,
            start,
        }
    }

    /// The values of the plant FMU's variables (`b1`, `b2`, `q1_0`, `q2_0`).
    pub fn fmu_settings(&self) -> Vec<(String, Setting)> {
        let real = |v: f64| Setting::Value(Value::Real(v));
        vec![
            ("b1".to_string(), real(self.damping[0])),
            ("b2".to_string(), real(self.damping[1])),
            ("q1_0".to_string(), real(self.start[0])),
            ("q2_0".to_string(), real(self.start[1])),
        ]
    }
}
