//! The reference run of the arm: a fixed multisine torque from the hanging pose and its
//! open-loop simulation on a communication grid. A test fixture, not an identification
//! excitation (the seeded PRBS/multisine/step signals of experiments are
//! `twolink_cosim::excitation`): the integrator tests, the benches, the examples and
//! `tests/reference_arm.py` (scipy) all simulate exactly this run, so that their
//! trajectories can be compared.

use std::f64::consts::TAU;

use nalgebra::Vector2;

use crate::{ArmError, ArmParams, ArmState, Integrator};

/// Sine components (amplitude N·m, frequency Hz, phase rad) of the reference
/// multisine, joint 1 then joint 2. Frequencies avoid the hanging pose's undamped
/// modes (≈ 0.36 Hz and ≈ 1.0 Hz) so that the response stays moderate and
/// non-chaotic, which makes a comparison of two integrators meaningful over 10 s.
pub const MULTISINE: [[(f64, f64, f64); 3]; 2] = [
    [(200.0, 0.15, 0.0), (80.0, 0.55, 1.0), (40.0, 1.7, 2.0)],
    [(100.0, 0.25, 0.5), (50.0, 0.8, 1.5), (20.0, 2.3, 2.5)],
];

/// Reference excitation: τ(t) = G(q0) + Σ a·sin(2π·f·t + φ) with q0 the hanging pose
/// (−π/2, 0) and the components of [`MULTISINE`]. For the hanging pose G(q0) = 0
/// analytically; it is included so that the definition reads "gravity compensation
/// plus deviation" like the paper's torques.
pub fn multisine_torque(params: &ArmParams, t: f64) -> Vector2<f64> {
    let mut tau = params.holding_torque(&ArmState::hanging().q);
    for (j, comps) in MULTISINE.iter().enumerate() {
        for &(a, f, phi) in comps {
            tau[j] += a * (TAU * f * t + phi).sin();
        }
    }
    tau
}

/// Simulates `n_steps` communication steps of `ts` seconds from `x0`, with the torque
/// `torque(t_k)` sampled at t_k = k·ts and held over [t_k, t_k + ts) (zero-order hold,
/// as an FMU master does). Returns the n_steps + 1 states at t_0 … t_n.
///
/// # Errors
/// The first error of [`Integrator::advance`].
pub fn simulate_zoh(
    integrator: &Integrator,
    params: &ArmParams,
    x0: &ArmState,
    ts: f64,
    n_steps: usize,
    torque: impl Fn(f64) -> Vector2<f64>,
) -> Result<Vec<ArmState>, ArmError> {
    let mut out = Vec::with_capacity(n_steps + 1);
    let mut s = *x0;
    out.push(s);
    for k in 0..n_steps {
        s = integrator.advance(params, &s, torque(k as f64 * ts), ts)?;
        out.push(s);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn multisine_is_zero_mean_deviation_from_holding_torque() {
        let p = ArmParams::default();
        // t = 0: Σ a·sin φ.
        let t0 = multisine_torque(&p, 0.0);
        let e1 = 80.0 * 1f64.sin() + 40.0 * 2f64.sin();
        let e2 = 100.0 * 0.5f64.sin() + 50.0 * 1.5f64.sin() + 20.0 * 2.5f64.sin();
        assert!((t0 - Vector2::new(e1, e2)).abs().max() < 1e-9);
        // The common period of all components is 20 s (0.05 Hz grid): the mean over
        // one period is the holding torque, here 0 up to rounding.
        let n = 20_000;
        let mean = (0..n)
            .map(|k| multisine_torque(&p, k as f64 * 1e-3))
            .sum::<Vector2<f64>>()
            / n as f64;
        assert!(mean.abs().max() < 1e-9, "mean {mean}");
    }

    #[test]
    fn simulate_zoh_returns_grid_states_and_propagates_errors() {
        let p = ArmParams::default();
        let i = Integrator::default();
        let x = simulate_zoh(&i, &p, &ArmState::hanging(), 0.01, 5, |t| {
            multisine_torque(&p, t)
        })
        .unwrap();
        assert_eq!(x.len(), 6);
        assert_eq!(x[0], ArmState::hanging());
        let mut s = ArmState::hanging();
        for k in 0..5 {
            s = i
                .advance(&p, &s, multisine_torque(&p, k as f64 * 0.01), 0.01)
                .unwrap();
        }
        assert_eq!(x[5], s);
        let err = simulate_zoh(&i, &p, &ArmState::hanging(), 0.01, 5, |t| {
            Vector2::new(if t > 0.02 { f64::NAN } else { 0.0 }, 0.0)
        });
        assert!(matches!(
            err,
            Err(ArmError::NonFiniteTorque { joint: 1, .. })
        ));
    }
}
