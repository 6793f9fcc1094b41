//! Offset-free tracking: closed loop on the model itself and on a deliberately
//! mismatched plant (±25 % input gain error, a different damping, constant input
//! disturbance) must reach the reference with zero steady-state error.

mod common;

use common::{arm_continuous, arm_model, zoh, Plant, TS};
use nalgebra::DVector;
use twolink_controller::{Mpc, MpcSettings};

const REF: [f64; 2] = [-1.3, 0.4];

/// MATLAB's defaults, but a rate weight suited to torques in N·m and angles in rad:
/// with the default 0.1 (no scale factors) the loop on this arm settles only after
/// minutes (a Δu of 100 N·m costs as much as 10 rad of error), so a test waiting for
/// a 1e-6 steady state would take far too long.
fn settings(model: &twolink_lti::StateSpaceModel) -> MpcSettings {
    let mut s = MpcSettings::for_model(model);
    s.input_rate_weights = vec![1e-3, 1e-3];
    s
}

fn final_error(ys: &[Vec<f64>], r: &[f64]) -> f64 {
    let y = ys.last().unwrap();
    y.iter()
        .zip(r)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

#[test]
fn nominal_plant_tracks_without_offset() {
    let model = arm_model();
    let mut mpc = Mpc::new(model.clone(), settings(&model)).unwrap();
    let mut plant = Plant::new(model);
    let (steps, ys) = common::run_loop(&mut mpc, &mut plant, &REF, 600);
    assert!(steps
        .iter()
        .all(|s| s.status.is_solved() && s.warning.is_none()));
    let err = final_error(&ys, &REF);
    assert!(err < 1e-6, "steady-state error {err:e}");
    // The loop actually moved: from the hanging angles to the reference.
    assert!((ys[0][0] - REF[0]).abs() > 0.2);
}

#[test]
fn mismatched_plant_with_input_disturbance_tracks_without_offset() {
    let model = arm_model();
    // Plant: input gains +25 % / −20 %, 30 % less damping on joint 1, disturbance.
    let (mut ac, mut bc) = arm_continuous();
    for r in 0..4 {
        bc[(r, 0)] *= 1.25;
        bc[(r, 1)] *= 0.8;
    }
    // Scale the q̇1 column of the damping part (−M⁻¹D) by 0.7.
    for r in 2..4 {
        ac[(r, 2)] *= 0.7;
    }
    let (a, b) = zoh(&ac, &bc, TS);
    let mut plant_model = model.clone();
    plant_model.a = a;
    plant_model.b = b;
    let mut plant = Plant::new(plant_model);
    plant.input_disturbance = DVector::from_vec(vec![40.0, -15.0]);

    let mut mpc = Mpc::new(model.clone(), settings(&model)).unwrap();
    let (steps, ys) = common::run_loop(&mut mpc, &mut plant, &REF, 2500);
    assert!(steps.iter().all(|s| s.status.is_solved()));
    let err = final_error(&ys, &REF);
    assert!(err < 1e-6, "steady-state error {err:e}");
    // At steady state the inputs settle too (no drift), and the disturbance states
    // carry the model error: they are far from zero.
    let (a_, b_) = (&steps[steps.len() - 2], &steps[steps.len() - 1]);
    for i in 0..2 {
        assert!(
            (a_.u[i] - b_.u[i]).abs() < 1e-8 * a_.u[i].abs(),
            "{:?} {:?}",
            a_.u,
            b_.u
        );
    }
    let dist = &b_.x_filtered[4..];
    assert!(dist.iter().any(|d| d.abs() > 1e-3), "{dist:?}");
}

#[test]
fn reference_change_and_bounds_still_offset_free() {
    let model = arm_model();
    let mut s = settings(&model);
    // Holding q1 = −1.3 needs about 1270 N·m: bounds that bind in the transient only.
    s.u_min = vec![-2000.0, -1000.0];
    s.u_max = vec![2000.0, 1000.0];
    s.du_min = vec![-50.0, -25.0];
    s.du_max = vec![50.0, 25.0];
    let mut mpc = Mpc::new(model.clone(), s).unwrap();
    let mut plant = Plant::new(model);
    plant.input_disturbance = DVector::from_vec(vec![-25.0, 10.0]);
    let (first, _) = common::run_loop(&mut mpc, &mut plant, &REF, 300);
    // The rate bound of joint 2 binds in the transient (so the bounds matter here).
    let max_du2 = first.iter().map(|s| s.du[1].abs()).fold(0.0, f64::max);
    assert!((max_du2 - 25.0).abs() < 1e-6, "max |Δu2| = {max_du2}");
    let r2 = [-1.7, -0.1];
    let (_, ys) = common::run_loop(&mut mpc, &mut plant, &r2, 2500);
    let err = final_error(&ys, &r2);
    assert!(err < 1e-6, "steady-state error {err:e}");
}
