//! The crate's one error type.

use thiserror::Error;

/// Everything that can go wrong when configuring or simulating the arm.
///
/// Every variant carries the offending value so that an FMU can forward a message that
/// names the variable (FMI hosts only see the log line).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ArmError {
    /// A physical parameter is out of its admissible range.
    #[error("invalid parameter {name} = {}: {requirement}", twolink_files::short(*value))]
    InvalidParameter {
        /// Parameter name as used in the FMU variable table (`m1`, `lc2`, `b1`, …).
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// The violated requirement, in words (e.g. "must be > 0").
        requirement: &'static str,
    },
    /// A joint torque is NaN or infinite.
    #[error("joint torque tau{joint} = {value} is not finite")]
    NonFiniteTorque {
        /// 1-based joint index (1 = shoulder, 2 = elbow).
        joint: usize,
        /// The rejected value.
        value: f64,
    },
    /// A state component is NaN or infinite.
    #[error("state component {name} = {value} is not finite")]
    NonFiniteState {
        /// `q1`, `q2`, `dq1` or `dq2`.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The step size is not a finite positive number.
    #[error("step size h = {h} must be finite and > 0")]
    InvalidStepSize {
        /// The rejected step size in seconds.
        h: f64,
    },
    /// The integrator's maximum substep is not a finite positive number.
    #[error("maximum substep {max_substep} must be finite and > 0")]
    InvalidMaxSubstep {
        /// The rejected value in seconds.
        max_substep: f64,
    },
    /// The step would need more substeps than [`crate::Method::max_substeps_per_advance`].
    #[error(
        "step h = {h} s needs {substeps} substeps of at most {max_substep} s, more than the limit {limit}"
    )]
    TooManySubsteps {
        /// The requested step in seconds.
        h: f64,
        /// The integrator's maximum substep in seconds.
        max_substep: f64,
        /// Substeps that would be needed.
        substeps: f64,
        /// The limit.
        limit: u64,
    },
    /// The dynamics are too stiff for this step: the substeps RK4 needs to stay stable
    /// ([`crate::Integrator`] chooses them from [`crate::ArmParams::stiffness`]) exceed
    /// [`crate::Method::max_substeps_per_advance`]. A smaller step, or less damping or more
    /// inertia, is needed.
    #[error(
        "step h = {h} s is too stiff: the dynamics' fastest rate is {stiffness:.3e} 1/s, so \
         RK4 needs {substeps:.3e} substeps to stay stable, more than the limit {limit}"
    )]
    TooStiff {
        /// The requested step in seconds.
        h: f64,
        /// The estimate of the Jacobian's spectral radius, 1/s.
        stiffness: f64,
        /// Substeps that would be needed.
        substeps: f64,
        /// The limit.
        limit: u64,
    },
    /// The integration gained energy that no torque supplied (with constant torques the
    /// energy can rise by at most τ·Δq): the numerical solution is not the arm's, and
    /// the step is rejected.
    #[error(
        "integration unstable: during a step of h = {h} s the energy rose {excess:.6e} J more \
         than the torques' work allows"
    )]
    Unstable {
        /// Energy gained beyond the torques' work, J.
        excess: f64,
        /// The step size in seconds.
        h: f64,
    },
    /// The integration produced a non-finite state (e.g. an absurdly large torque):
    /// the step is rejected and the caller keeps its previous state.
    #[error("integration diverged: {name} became {value} during a step of h = {h} s")]
    Diverged {
        /// State component that became non-finite.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The step size in seconds.
        h: f64,
    },
    /// Inverse kinematics: the target is outside the annulus the tip can reach.
    #[error(
        "target ({x}, {y}) at distance {distance} m is out of reach: the tip reaches {min_reach} … {max_reach} m"
    )]
    OutOfReach {
        /// Target x in metres.
        x: f64,
        /// Target y in metres.
        y: f64,
        /// Distance of the target from the shoulder.
        distance: f64,
        /// |l1 − l2|.
        min_reach: f64,
        /// l1 + l2.
        max_reach: f64,
    },
    /// Inverse kinematics: the target is NaN or infinite.
    #[error("target ({x}, {y}) is not finite")]
    NonFiniteTarget {
        /// Target x.
        x: f64,
        /// Target y.
        y: f64,
    },
}
