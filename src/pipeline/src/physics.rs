//! The paper's "original model": the physics linearisation of the arm, discretised.

use crate::design::{PHYSICS_TILT, Q_SET, TS};
use anyhow::Result;
use twolink_arm::nalgebra::Vector2;
use twolink_arm::ArmParams;

/// The paper's "original model": the arm's linearisation (eq. 24–30 corrected, with the
/// plant's damping) at q_lin = (−π/2, π/2 − `PHYSICS_TILT`), discretised with a
/// zero-order hold at `TS`: `[A_d B_d; 0 I] = exp([A B; 0 0]·Ts)` (exact for
/// piecewise-constant torque), output q = the first two states, offsets u0 = G(q_lin),
/// y0 = q_lin.
pub fn physics_model(params: &ArmParams) -> Result<twolink_lti::StateSpaceModel> {
    physics_model_at(params, [Q_SET[0], Q_SET[1] - PHYSICS_TILT])
}

/// The ZOH discretisation of the arm's linearisation at rest at `q_lin` under the torque
/// holding it there (every pose at rest is an equilibrium), as [`physics_model`] does at
/// its point: states (q, q̇) as deviations, u0 = G(q_lin), y0 = q_lin.
pub fn physics_model_at(
    params: &ArmParams,
    q_lin: [f64; 2],
) -> Result<twolink_lti::StateSpaceModel> {
    use twolink_arm::nalgebra::DMatrix;
    let q = Vector2::new(q_lin[0], q_lin[1]);
    let (a, b) = params.linearise(&q);
    let mut m = DMatrix::zeros(6, 6);
    for i in 0..4 {
        for j in 0..4 {
            m[(i, j)] = a[(i, j)] * TS;
        }
        for j in 0..2 {
            m[(i, 4 + j)] = b[(i, j)] * TS;
        }
    }
    let phi = m.exp();
    let ad = phi.view((0, 0), (4, 4)).into_owned();
    let bd = phi.view((0, 4), (4, 2)).into_owned();
    let c = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]);
    let mut model = twolink_lti::StateSpaceModel::new(TS, ad, bd, c, DMatrix::zeros(2, 2))?;
    let g = params.gravity(&q);
    model.u0 = twolink_arm::nalgebra::DVector::from_column_slice(&[g[0], g[1]]);
    model.y0 = twolink_arm::nalgebra::DVector::from_column_slice(&q_lin);
    model.inputs = vec!["tau1".into(), "tau2".into()];
    model.outputs = vec!["q1".into(), "q2".into()];
    model.provenance = Some(serde_json::json!({
        "tool": "twolink paper",
        "method": "zero-order-hold discretisation of the arm's linearisation",
        "linearisation_point": q_lin,
        "damping": [params.b1, params.b2],
    }));
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::DAMPING;
    use twolink_arm::nalgebra::DMatrix;

    #[test]
    fn physics_model_is_the_zoh_of_the_linearisation() {
        let p = ArmParams {
            b1: DAMPING[0],
            b2: DAMPING[1],
            ..ArmParams::default()
        };
        let m = physics_model(&p).unwrap();
        let q_lin = Vector2::new(Q_SET[0], Q_SET[1] - PHYSICS_TILT);
        let (a, b) = p.linearise(&q_lin);
        let a = DMatrix::from_fn(4, 4, |i, j| a[(i, j)]);
        let b = DMatrix::from_fn(4, 2, |i, j| b[(i, j)]);
        // Independent ZOH by the power series Ad = Σ (A Ts)^k / k!,
        // Bd = Σ A^k Ts^(k+1) / (k+1)! B (converges fast: ‖A Ts‖ < 1 here).
        let mut ad = DMatrix::identity(4, 4);
        let mut bd = DMatrix::zeros(4, 2);
        let mut term = DMatrix::identity(4, 4); // (A Ts)^k / k!
        for k in 0..30 {
            bd += &term * &b * (TS / (k as f64 + 1.0));
            term = &term * &a * (TS / (k as f64 + 1.0));
            ad += &term;
        }
        assert!((&m.a - &ad).amax() < 1e-13, "A: {}", (&m.a - &ad).amax());
        assert!((&m.b - &bd).amax() < 1e-13, "B: {}", (&m.b - &bd).amax());
        // Offsets: the holding torque at the linearisation point (≈ 1177 N·m each).
        let g = p.gravity(&q_lin);
        assert_eq!(m.u0.as_slice(), &[g[0], g[1]]);
        assert!((m.u0[1] - 1177.2 * PHYSICS_TILT.cos()).abs() < 1e-9);
        assert_eq!(m.y0.as_slice(), &[q_lin[0], q_lin[1]]);
        // Stable but slow: joint 2's gravity stiffness is only g·m2·lc2·sin 0.01.
        let rho =
            m.a.complex_eigenvalues()
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max);
        assert!(rho < 1.0 && rho > 0.99, "spectral radius {rho}");
    }
}
