//! Hard input and rate bounds hold on every step of a closed-loop run, soft output
//! bounds are respected up to the reported slack, and an infeasible QP holds the last
//! move with a warning instead of producing NaN.

#![allow(clippy::needless_range_loop)] // per-joint loops read clearer with an index

mod common;

use common::{arm_model, Plant};
use nalgebra::DVector;
use twolink_controller::{Mpc, MpcSettings, MpcWarning};

fn bounded_settings(model: &twolink_lti::StateSpaceModel) -> MpcSettings {
    let mut s = MpcSettings::for_model(model);
    s.input_rate_weights = vec![1e-3, 1e-3];
    s.u_min = vec![-200.0, -900.0];
    s.u_max = vec![1300.0, 900.0];
    s.du_min = vec![-60.0, -30.0];
    s.du_max = vec![80.0, 30.0];
    s
}

#[test]
fn input_and_rate_bounds_hold_on_every_step() {
    let model = arm_model();
    let s = bounded_settings(&model);
    let mut mpc = Mpc::new(model.clone(), s.clone()).unwrap();
    let mut plant = Plant::new(model);
    plant.input_disturbance = DVector::from_vec(vec![60.0, -20.0]);
    let mut u_prev = vec![15.0, -4.0]; // u0: the controller's initial last move
    let mut active = [false; 4];
    for (k, r) in [[-1.25, 0.5], [-1.9, -0.3], [-1.0, 0.8]].iter().enumerate() {
        let (steps, _) = common::run_loop(&mut mpc, &mut plant, r, 250);
        for (j, st) in steps.iter().enumerate() {
            assert!(st.status.is_solved(), "ref {k} step {j}: {:?}", st.status);
            for i in 0..2 {
                let du = st.u[i] - u_prev[i];
                assert!(
                    st.u[i] >= s.u_min[i] && st.u[i] <= s.u_max[i],
                    "u bound, step {j}"
                );
                // Exact up to the rounding of u_prev + Δu.
                assert!(
                    du >= s.du_min[i] - 1e-9 && du <= s.du_max[i] + 1e-9,
                    "rate, step {j}"
                );
                active[0] |= st.u[i] >= s.u_max[i] - 1e-6;
                active[1] |= du >= s.du_max[i] - 1e-6;
                active[2] |= du <= s.du_min[i] + 1e-6;
                active[3] |= st.u[i] <= s.u_min[i] + 1e-6;
            }
            u_prev = st.u.clone();
        }
    }
    // The run is not vacuous: the upper input bound and both rate bounds were reached.
    assert!(active[0] && active[1] && active[2], "{active:?}");
}

#[test]
fn soft_output_bound_is_respected_up_to_slack() {
    let model = arm_model();
    let mut s = MpcSettings::for_model(&model);
    s.input_rate_weights = vec![1e-3, 1e-3];
    s.prediction_horizon = 40;
    s.y_max = vec![f64::INFINITY, 0.3];
    let mut mpc = Mpc::new(model.clone(), s).unwrap();
    let mut plant = Plant::new(model);
    // Reference beyond the soft bound on q2: the output settles at the bound, not at
    // the reference, and the slack stays small (ECR weight 1e5).
    let (steps, ys) = common::run_loop(&mut mpc, &mut plant, &[-1.3, 0.5], 800);
    let y = ys.last().unwrap();
    assert!(steps.iter().all(|s| s.status.is_solved()));
    assert!(
        (y[1] - 0.3).abs() < 5e-3,
        "q2 = {} should sit near the soft bound 0.3",
        y[1]
    );
    let max_slack = steps.iter().map(|s| s.slack).fold(0.0, f64::max);
    assert!(max_slack > 0.0 && max_slack < 0.05, "slack {max_slack}");
    for (st, y) in steps.iter().zip(&ys).skip(1) {
        assert!(st.slack >= 0.0);
        // Measured output may exceed the bound only by about the predicted slack
        // (plus the estimator's transient); it never runs off to the reference.
        assert!(y[1] < 0.3 + 0.05, "q2 = {}", y[1]);
    }
}

#[test]
fn infeasible_qp_holds_last_move() {
    let model = arm_model();
    let mut s = MpcSettings::for_model(&model);
    s.u_min = vec![0.0, -10.0];
    s.u_max = vec![100.0, 10.0];
    s.du_min = vec![-1.0, -1.0];
    s.du_max = vec![1.0, 1.0];
    let mut mpc = Mpc::new(model, s).unwrap();
    // Last move far above u_max with |Δu| ≤ 1: no feasible move exists.
    let x = [0.0; 6];
    let step = mpc.compute_move(&x, &[500.0, 0.0], &[-1.3, 0.2]).unwrap();
    assert!(!step.status.is_solved(), "{:?}", step.status);
    // The held move is kept within the hard bounds as far as the rate bound allows: tau1
    // steps back toward u_max by the largest allowed change, tau2 (inside) is held.
    assert_eq!(step.u, vec![499.0, 0.0]);
    assert_eq!(step.du, vec![-1.0, 0.0]);
    assert!(matches!(step.warning, Some(MpcWarning::QpFailed { .. })));
    assert!(step.u.iter().all(|v| v.is_finite()));
    // And the controller recovers on a feasible problem afterwards (same solver).
    let ok = mpc.compute_move(&x, &[50.0, 0.0], &[-1.3, 0.2]).unwrap();
    assert!(ok.status.is_solved() && ok.warning.is_none());
}
