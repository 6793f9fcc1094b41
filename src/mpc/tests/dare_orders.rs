//! The DARE on a family that can hang a closed-loop check computing every eigenvalue with
//! nalgebra's Schur QR iteration (no iteration cap; orders 20, 30, 55 … 200 never return):
//! A = 0.5·I, B = 0.01·1, C = 0.01·1, each order solved in bounded time. The solutions
//! are checked against the Riccati residual and, for this family, against the closed form
//! below; the whole MPC is built on it too.

use nalgebra::DMatrix;
use twolink_controller::dare::{certify_stable, dare_residual, solve_dare};
use twolink_controller::{Mpc, MpcSettings};
use twolink_lti::StateSpaceModel;

/// A = a·I, B = β·1 (n × 1), Q = I, R = 1. Every direction orthogonal to 1 is
/// uncontrolled: X = x⊥ (I − P) + x₁ P with P = 11ᵀ/n, x⊥ = 1/(1 − a²) from the Stein
/// equation, and x₁ the scalar DARE of (a, β√n, 1, 1).
fn closed_form(n: usize, a: f64, beta: f64) -> DMatrix<f64> {
    let perp = 1.0 / (1.0 - a * a);
    let b2 = beta * beta * n as f64;
    let lin = 1.0 - a * a - b2;
    let along = (-lin + (lin * lin + 4.0 * b2).sqrt()) / (2.0 * b2);
    let p = DMatrix::from_element(n, n, 1.0 / n as f64);
    (DMatrix::identity(n, n) - &p) * perp + p * along
}

#[test]
fn orders_4_to_200_of_the_family_solve_with_a_small_residual() {
    for n in [4usize, 10, 20, 30, 40, 50, 55, 60, 100, 150, 200] {
        let a = DMatrix::identity(n, n) * 0.5;
        let b = DMatrix::from_element(n, 1, 0.01);
        let q = DMatrix::identity(n, n);
        let r = DMatrix::identity(1, 1);
        let sol = solve_dare(&a, &b, &q, &r).unwrap_or_else(|e| panic!("order {n}: {e}"));
        let residual = dare_residual(&a, &b, &q, &r, &sol.x);
        assert!(residual < 1e-13, "order {n}: residual {residual:e}");
        let exact = closed_form(n, 0.5, 0.01);
        let error = (&sol.x - &exact).norm() / exact.norm();
        assert!(error < 1e-12, "order {n}: relative error {error:e}");
        // The filter form, as the estimator solves it (C = 0.01·1ᵀ): the same family.
        let c = DMatrix::from_element(1, n, 0.01);
        let filter = solve_dare(&a.transpose(), &c.transpose(), &q, &r).unwrap();
        assert!(dare_residual(&a.transpose(), &c.transpose(), &q, &r, &filter.x) < 1e-13);
    }
}

#[test]
fn the_mpc_builds_on_the_family_up_to_order_200() {
    for n in [4usize, 20, 30, 55, 100, 200] {
        let model = StateSpaceModel::new(
            0.05,
            DMatrix::identity(n, n) * 0.5,
            DMatrix::from_element(n, 1, 0.01),
            DMatrix::from_element(1, n, 0.01),
            DMatrix::zeros(1, 1),
        )
        .unwrap();
        let settings = MpcSettings::for_model(&model);
        Mpc::new(model, settings).unwrap_or_else(|e| panic!("order {n}: {e}"));
    }
}

#[test]
fn stability_is_certified_or_bounded_from_above() {
    // ρ = 0.999 with a large transient (a Jordan block of size 20): certified.
    let n = 20;
    let mut m = DMatrix::identity(n, n) * 0.999;
    for i in 0..n - 1 {
        m[(i, i + 1)] = 1.0;
    }
    let bound = certify_stable(&m, 1e-9).unwrap();
    assert!((0.999..1.0).contains(&bound), "{bound}");
    // ρ = 1 (an integrator) and ρ = 1.5: refused, the bound close to ρ from above.
    let integrator = DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 0.5]);
    let e = certify_stable(&integrator, 1e-9).unwrap_err();
    assert!((1.0..1.0 + 1e-6).contains(&e), "{e}");
    let unstable = DMatrix::from_row_slice(2, 2, &[1.5, 1.0, 0.0, 0.2]);
    let e = certify_stable(&unstable, 1e-9).unwrap_err();
    assert!((e - 1.5).abs() < 1e-6, "{e}");
    assert_eq!(certify_stable(&DMatrix::zeros(3, 3), 1e-9), Ok(0.0));
}
