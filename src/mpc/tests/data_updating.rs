//! The solver built once and updated per sample (`update_q`/`update_b`) must give the
//! same moves as a solver built from scratch every sample, and a controller restored
//! from a saved state must continue exactly like the original.

mod common;

use common::{arm_model, Plant};
use nalgebra::DVector;
use twolink_controller::{Mpc, MpcSettings, MpcState};

fn constrained(model: &twolink_lti::StateSpaceModel) -> MpcSettings {
    let mut s = MpcSettings::for_model(model);
    s.input_rate_weights = vec![1e-3, 2e-3];
    s.u_min = vec![-100.0, -700.0];
    s.u_max = vec![1250.0, 700.0];
    s.du_min = vec![-50.0, -20.0];
    s.du_max = vec![50.0, 20.0];
    s.y_max = vec![f64::INFINITY, 0.45];
    s.y_min = vec![-1.8, f64::NEG_INFINITY];
    // A fast disturbance estimate (per-sample increment variance 1 instead of MATLAB's
    // Ts²): lively moves that drive the rate bound, the case this file checks.
    s.estimator.disturbance_noise_variance = 1.0 / (model.ts * model.ts);
    s
}

fn model_u0() -> Vec<f64> {
    arm_model().u0.iter().copied().collect()
}

#[test]
fn updated_solver_equals_fresh_solver() {
    let model = arm_model();
    let s = constrained(&model);
    let mut fresh_s = s.clone();
    fresh_s.reuse_solver = false;
    let mut updated = Mpc::new(model.clone(), s).unwrap();
    let mut fresh = Mpc::new(model.clone(), fresh_s).unwrap();
    let mut plant = Plant::new(model);
    plant.input_disturbance = DVector::from_vec(vec![30.0, 5.0]);
    let mut max_diff: f64 = 0.0;
    let mut active = false;
    let mut u_last = model_u0();
    for k in 0..150 {
        let r = if k < 75 { [-1.3, 0.5] } else { [-1.75, 0.1] };
        let y = plant.output();
        let a = updated.step(&y, &r).unwrap();
        // Same QP data (estimate, last move, reference) into the fresh-solver instance.
        let b = fresh.compute_move(&a.x_filtered, &u_last, &r).unwrap();
        assert!(
            a.warning.is_none() && b.warning.is_none(),
            "{:?} {:?}",
            a.status,
            b.status
        );
        for i in 0..2 {
            max_diff = max_diff.max((a.u[i] - b.u[i]).abs() / a.u[i].abs().max(1.0));
        }
        // ε is ~1e-8 (interior-point noise) while the soft bounds are inactive.
        assert!(
            (a.slack - b.slack).abs() < 1e-7,
            "k={k} slack {} vs {}",
            a.slack,
            b.slack
        );
        active |= a.du[1].abs() > 20.0 - 1e-6;
        plant.advance(&a.u);
        u_last = a.u.clone();
    }
    assert!(
        active,
        "rate bound never active: the comparison would be weak"
    );
    // Both solves stop at Clarabel's tolerance (1e-10 gap/feasibility); on this flat QP
    // (N·m against rad) that leaves moves ~1e-5 N·m apart on ~30 N·m, i.e. ~1e-7 of u.
    eprintln!("updated vs fresh: max |u difference| / max(1, |u|) = {max_diff:e}");
    assert!(max_diff < 1e-6, "updated vs fresh: {max_diff:e}");
}

#[test]
fn restored_state_continues_identically() {
    let model = arm_model();
    let s = constrained(&model);
    let mut a = Mpc::new(model.clone(), s.clone()).unwrap();
    let mut plant = Plant::new(model.clone());
    let _ = common::run_loop(&mut a, &mut plant, &[-1.3, 0.4], 40);
    // Round-trip the state through its serialised form, into a new controller.
    let json = serde_json::to_string(a.state()).unwrap();
    let state: MpcState = serde_json::from_str(&json).unwrap();
    let mut b = Mpc::new(model, s).unwrap();
    b.set_state(state).unwrap();
    for _ in 0..20 {
        let y = plant.output();
        let sa = a.step(&y, &[-1.3, 0.4]).unwrap();
        let sb = b.step(&y, &[-1.3, 0.4]).unwrap();
        for i in 0..2 {
            assert!((sa.u[i] - sb.u[i]).abs() <= 1e-9 * sa.u[i].abs().max(1.0));
        }
        plant.advance(&sa.u);
    }
    assert_eq!(a.state().steps, 60);
    a.reset();
    assert_eq!(a.state().steps, 0);
    assert_eq!(a.state().u_last, vec![15.0, -4.0]);
    assert!(a.state().x_predicted.iter().all(|&v| v == 0.0));
}
