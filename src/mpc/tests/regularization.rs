//! A singular or near-singular Hessian (zero input and rate weights, redundant inputs)
//! is regularised, so the QP stays solvable; MATLAB's defaults need no regularisation.

mod common;

use common::{arm_model, Plant};
use twolink_controller::{Mpc, MpcSettings};

#[test]
fn default_weights_need_no_regularisation() {
    let model = arm_model();
    let mpc = Mpc::new(model.clone(), MpcSettings::for_model(&model)).unwrap();
    assert_eq!(mpc.hessian_regularization(), 0.0);
}

#[test]
fn redundant_inputs_are_regularised_and_solved() {
    // Two identical input columns: H is exactly singular (Δu₁ − Δu₂ costs nothing)
    // once the rate weights are zero.
    let mut model = arm_model();
    let b0 = model.b.column(0).clone_owned();
    model.b.set_column(1, &b0);
    let mut s = MpcSettings::for_model(&model);
    s.input_rate_weights = vec![0.0, 0.0];
    s.u_min = vec![-500.0, -500.0];
    s.u_max = vec![500.0, 500.0];
    let mut mpc = Mpc::new(model.clone(), s).unwrap();
    let delta = mpc.hessian_regularization();
    assert!(delta > 0.0 && delta < 1e-3, "δ = {delta}");
    let mut plant = Plant::new(model);
    let (steps, ys) = common::run_loop(&mut mpc, &mut plant, &[-1.45, 0.0], 200);
    assert!(steps.iter().all(|s| s.status.is_solved()));
    assert!(steps.iter().all(|s| s.u.iter().all(|v| v.is_finite())));
    // The regularised problem splits the redundant torque evenly (minimum-norm move).
    let last = steps.last().unwrap();
    assert!((last.du[0] - last.du[1]).abs() < 1e-6, "{:?}", last.du);
    assert!(ys.iter().all(|y| y.iter().all(|v| v.is_finite())));
}

#[test]
fn zero_rate_weight_on_full_rank_model_solves() {
    let model = arm_model();
    let mut s = MpcSettings::for_model(&model);
    s.input_rate_weights = vec![0.0, 0.0];
    s.u_min = vec![-2000.0, -2000.0];
    s.u_max = vec![2000.0, 2000.0];
    let mut mpc = Mpc::new(model.clone(), s).unwrap();
    let step = mpc
        .compute_move(&[0.0; 6], &[15.0, -4.0], &[-1.4, 0.1])
        .unwrap();
    assert!(step.status.is_solved(), "{:?}", step.status);
}
