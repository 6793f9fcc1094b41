//! Physics of the planar two-link robot arm of the paper (Table 1), with the corrected
//! Euler–Lagrange dynamics of `docs/paper.md`: mass matrix, Coriolis and gravity terms,
//! energies, forward/inverse kinematics, linearisation at a static point, and a
//! deterministic fixed-step integrator (DOP853 or RK4) under zero-order-hold torques.
//!
//! No FMI knowledge lives here: the plant FMU wraps [`ArmParams`], [`ArmState`] and
//! [`Integrator::advance`].
//!
//! ```
//! use nalgebra::Vector2;
//! use twolink_arm::{ArmParams, ArmState, Integrator};
//!
//! let p = ArmParams::default();
//! p.validate()?;
//! let mut s = ArmState::hanging();
//! let integrator = Integrator::default();
//! for _ in 0..100 {
//!     s = integrator.advance(&p, &s, Vector2::new(50.0, 0.0), 0.01)?;
//! }
//! let (x, y) = p.tip_position(&s.q);
//! assert!(x > 0.0 && y < -1.9);
//! # Ok::<(), twolink_arm::ArmError>(())
//! ```

mod dop853;
mod dynamics;
mod error;
mod integrator;
mod kinematics;
mod params;
pub mod reference_run;

pub use error::ArmError;
pub use integrator::{
    ArmState, Integrator, Method, DOP853_MAX_SUBSTEP, DOP853_STABLE_STEP_RATIO,
    ENERGY_CHECK_TOLERANCE, MAX_EVALUATIONS_PER_ADVANCE, RK4_MAX_SUBSTEP, RK4_STABLE_STEP_RATIO,
};
pub use kinematics::Elbow;
pub use params::ArmParams;

/// Re-exported so that callers use the same nalgebra version as the signatures.
pub use nalgebra;

#[cfg(test)]
pub(crate) mod testing {
    use crate::reference_run::{multisine_torque as ms, simulate_zoh};
    use crate::{ArmParams, ArmState, Integrator};
    use nalgebra::Vector2;

    /// The reference multisine for the default parameters.
    pub fn multisine_torque(p: &ArmParams, t: f64) -> Vector2<f64> {
        ms(p, t)
    }

    /// Simulates from the hanging pose on a grid of `ts` up to `t_end`.
    pub fn run_zoh(
        i: &Integrator,
        p: &ArmParams,
        ts: f64,
        t_end: f64,
        torque: fn(&ArmParams, f64) -> Vector2<f64>,
    ) -> Vec<ArmState> {
        let n = (t_end / ts).round() as usize;
        simulate_zoh(i, p, &ArmState::hanging(), ts, n, |t| torque(p, t)).unwrap()
    }
}
