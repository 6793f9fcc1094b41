//! The default estimator: its DARE solution satisfies the Riccati equation, the gain is
//! the Kalman gain of that solution, the observer is stable, and a constant output
//! offset is absorbed by the disturbance states.

mod common;

use common::arm_model;
use nalgebra::{DMatrix, DVector};
use twolink_controller::dare::dare_residual;
use twolink_controller::{Mpc, MpcSettings};

#[test]
fn dare_solution_satisfies_riccati_equation() {
    let model = arm_model();
    for noise in [1.0, 1e-2, 1e2] {
        let mut s = MpcSettings::for_model(&model);
        s.estimator.disturbance_noise_variance = noise;
        let mpc = Mpc::new(model.clone(), s).unwrap();
        let k = mpc.estimator();
        // Filter DARE P = A P Aᵀ − A P Cᵀ (C P Cᵀ + R)⁻¹ C P Aᵀ + Q, residual computed
        // here directly (not via the library's residual function).
        let p = &k.p;
        let s_inn = &k.c * p * k.c.transpose() + &k.r;
        let apc = &k.a * p * k.c.transpose();
        let rhs = &k.a * p * k.a.transpose()
            - &apc * s_inn.clone().try_inverse().unwrap() * apc.transpose()
            + &k.q;
        let res = (p - rhs).norm() / p.norm().max(1.0);
        assert!(res < 1e-9, "noise {noise}: Riccati residual {res:e}");
        assert!(
            dare_residual(&k.a.transpose(), &k.c.transpose(), &k.q, &k.r, p) < 1e-9,
            "library residual"
        );
        // P symmetric positive semi-definite.
        assert!((p - p.transpose()).norm() < 1e-12 * p.norm());
        assert!(p.clone().symmetric_eigenvalues().min() > -1e-12 * p.norm());
        // M = P Cᵀ (C P Cᵀ + R)⁻¹.
        let m = p * k.c.transpose() * s_inn.try_inverse().unwrap();
        assert!((&m - &k.m).norm() < 1e-10 * m.norm().max(1.0));
        // Observer x[k+1|k] = A (I − M C) x[k|k−1] + …: spectral radius < 1.
        let n = k.n();
        let obs = &k.a * (DMatrix::<f64>::identity(n, n) - &k.m * &k.c);
        let rho = obs
            .complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max);
        assert!(rho < 1.0 - 1e-6, "observer spectral radius {rho}");
    }
}

#[test]
fn noise_model_is_matlab_default() {
    let model = arm_model();
    let mpc = Mpc::new(model.clone(), MpcSettings::for_model(&model)).unwrap();
    let k = mpc.estimator();
    // Scale factors 1 (the model records no spans): Q = blkdiag(B Bᵀ, Ts² I), R = I —
    // the integrator 1/s discretised at Ts has noise gain Ts.
    let ts2 = model.ts * model.ts;
    let bbt = &model.b * model.b.transpose();
    assert!((k.q.view((0, 0), (4, 4)) - &bbt).norm() < 1e-15);
    assert!((k.q.view((4, 4), (2, 2)) - DMatrix::<f64>::identity(2, 2) * ts2).norm() == 0.0);
    assert!(k.q.view((0, 4), (4, 2)).norm() == 0.0);
    assert_eq!(k.r, DMatrix::<f64>::identity(2, 2));
}

#[test]
fn noise_is_in_scaled_units() {
    // Scale factors s_u, s_y: Q = blkdiag(B S_u² Bᵀ, Ts² S_y²), R = S_y², the spans
    // coming from the model file by default.
    let mut model = arm_model();
    let (su, sy) = ([130.0, 40.0], [0.065, 0.02]);
    model.input_span = Some(DVector::from_row_slice(&su));
    model.output_span = Some(DVector::from_row_slice(&sy));
    let settings = MpcSettings::for_model(&model);
    assert_eq!(settings.input_scale, su);
    assert_eq!(settings.output_scale, sy);
    let mpc = Mpc::new(model.clone(), settings).unwrap();
    let k = mpc.estimator();
    let su2 = DMatrix::from_diagonal(&DVector::from_row_slice(&[su[0] * su[0], su[1] * su[1]]));
    let expected_q = &model.b * su2 * model.b.transpose();
    assert!((k.q.view((0, 0), (4, 4)) - &expected_q).norm() < 1e-12 * expected_q.norm());
    let ts2 = model.ts * model.ts;
    for (i, s) in sy.iter().enumerate() {
        assert_eq!(k.q[(4 + i, 4 + i)], ts2 * s * s);
        assert_eq!(k.r[(i, i)], s * s);
    }
    assert_eq!(k.q[(4, 5)], 0.0);
    assert_eq!(k.r[(0, 1)], 0.0);
}

#[test]
fn constant_output_offset_goes_into_disturbance_states() {
    // Estimator alone (E3) with the input held at u0 and a constant measurement
    // y0 + offset: the unique fixed point is x = 0 (A is stable), d = offset.
    let model = arm_model();
    let mpc = Mpc::new(model.clone(), MpcSettings::for_model(&model)).unwrap();
    let k = mpc.estimator();
    let offset = DVector::from_vec(vec![0.01, -0.02]);
    let mut x = DVector::zeros(6);
    let mut xf = x.clone();
    for _ in 0..3000 {
        xf = k.correct(&x, &offset);
        x = k.predict(&xf, &DVector::zeros(2));
    }
    for i in 0..2 {
        assert!((xf[4 + i] - offset[i]).abs() < 1e-9, "{xf:?}");
    }
    assert!(xf.rows(0, 4).amax() < 1e-9, "{xf:?}");
}
