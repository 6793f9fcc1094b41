//! The gain-scheduled LTV MPC against the single-model MPC on systems where both must
//! agree: identical local models (bit for bit, while the schedule switches between
//! them), and one linear system described at several operating points (different
//! offsets, the same affine dynamics: equal up to rounding — this checks the offset
//! algebra of the LTV prediction and the estimate's hand-over).

mod common;

use common::{arm_model, Plant};
use nalgebra::{DMatrix, DVector};
use twolink_controller::{DisturbanceModel, Mpc, MpcSettings};
use twolink_lti::model_set::{LocalModel, ModelSet};
use twolink_lti::StateSpaceModel;

fn settings(model: &StateSpaceModel, disturbance: DisturbanceModel) -> MpcSettings {
    let mut s = MpcSettings::for_model(model);
    s.prediction_horizon = 30;
    s.control_horizon = 6;
    s.input_scale = vec![500.0, 200.0];
    s.output_scale = vec![0.5, 0.5];
    s.u_min = vec![-600.0, -300.0];
    s.u_max = vec![600.0, 300.0];
    s.du_max = vec![80.0, 40.0];
    s.du_min = vec![-80.0, -40.0];
    s.estimator.disturbance_model = disturbance;
    s
}

/// Preview rows over the horizon: q2 ramps from −0.5 to 0.5 rad over 4 s and back, so
/// the schedule crosses the local models' poses and comes back.
fn preview(k: usize, np: usize) -> Vec<f64> {
    let q2 = |t: f64| {
        let s = (t / 4.0).min(2.0);
        if s <= 1.0 {
            -0.5 + s
        } else {
            1.5 - s
        }
    };
    (1..=np)
        .flat_map(|i| {
            let t = (k + i) as f64 * common::TS;
            [-std::f64::consts::FRAC_PI_2 + 0.1 * q2(t), q2(t)]
        })
        .collect()
}

fn local(model: &StateSpaceModel, q2: f64, state_offset: Vec<f64>) -> LocalModel {
    LocalModel {
        q: vec![-std::f64::consts::FRAC_PI_2, q2],
        tau: model.u0.iter().copied().collect(),
        state_offset,
        fit_percent: vec![],
        model: model.clone(),
    }
}

#[test]
fn identical_local_models_give_bit_identical_moves_while_switching() {
    let model = arm_model();
    for disturbance in [DisturbanceModel::Output, DisturbanceModel::Input] {
        let s = settings(&model, disturbance);
        let offset = vec![0.25, -0.5, 0.0, 0.0];
        let set = ModelSet::new(
            [-0.4, 0.0, 0.4]
                .iter()
                .map(|&q2| local(&model, q2, offset.clone()))
                .collect(),
            None,
        )
        .unwrap();
        let mut single = Mpc::new(model.clone(), s.clone()).unwrap();
        let mut scheduled = Mpc::scheduled(set, s.clone()).unwrap();
        let mut plant_a = Plant::new(model.clone());
        plant_a.input_disturbance = DVector::from_vec(vec![40.0, -25.0]);
        let mut plant_b = plant_a.clone();
        let mut used = std::collections::BTreeSet::new();
        let (mut used_estimator, mut switches) = (Vec::new(), 0);
        for k in 0..200 {
            let r = preview(k, s.prediction_horizon);
            let a = single.step_with_preview(&plant_a.output(), &r).unwrap();
            let b = scheduled.step_with_preview(&plant_b.output(), &r).unwrap();
            used.extend(scheduled.last_schedule().iter().flatten().map(|&(m, _)| m));
            if scheduled.state().model != *used_estimator.last().unwrap_or(&0) {
                switches += 1;
            }
            used_estimator.push(scheduled.state().model);
            used.insert(scheduled.state().model);
            assert!(
                a.status.is_solved(),
                "{disturbance:?} k {k}: {:?}",
                a.status
            );
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.u), bits(&b.u), "{disturbance:?} move at k = {k}");
            assert_eq!(
                bits(&a.x_filtered),
                bits(&b.x_filtered),
                "estimate, k = {k}"
            );
            assert_eq!(a.cost.to_bits(), b.cost.to_bits(), "cost, k = {k}");
            plant_a.advance(&a.u);
            plant_b.advance(&b.u);
        }
        assert_eq!(used.len(), 3, "the estimate visited every local model");
        assert!(switches >= 4, "the estimator switched {switches} times");
    }
}

#[test]
fn one_linear_system_at_several_operating_points_gives_the_single_model_moves() {
    let base = arm_model();
    let nx = base.nx();
    // Local model i: the same dynamics around the equilibrium under u_op_i; its
    // deviation state is the base model's state minus x_op_i.
    let i_minus_a = DMatrix::identity(nx, nx) - &base.a;
    let at = |q2: f64, u_op: [f64; 2]| {
        let du = DVector::from_column_slice(&u_op) - &base.u0;
        let x_op = i_minus_a.clone().lu().solve(&(&base.b * du)).unwrap();
        let mut m = base.clone();
        m.u0 = DVector::from_column_slice(&u_op);
        m.y0 = &base.y0 + &base.c * &x_op;
        local(&m, q2, x_op.iter().copied().collect())
    };
    let set = ModelSet::new(
        // The base model first: both controllers start from its nominal state.
        vec![
            local(&base, 0.0, vec![0.0; nx]),
            at(-0.4, [15.0 - 300.0, -4.0 - 150.0]),
            at(0.4, [15.0 + 300.0, -4.0 + 150.0]),
        ],
        None,
    )
    .unwrap();
    for disturbance in [DisturbanceModel::Output, DisturbanceModel::Input] {
        let s = settings(&base, disturbance);
        let mut single = Mpc::new(base.clone(), s.clone()).unwrap();
        let mut scheduled = Mpc::scheduled(set.clone(), s.clone()).unwrap();
        let mut plant_a = Plant::new(base.clone());
        plant_a.input_disturbance = DVector::from_vec(vec![40.0, -25.0]);
        let mut plant_b = plant_a.clone();
        let mut worst = 0.0f64;
        for k in 0..200 {
            let r = preview(k, s.prediction_horizon);
            let a = single.step_with_preview(&plant_a.output(), &r).unwrap();
            let b = scheduled.step_with_preview(&plant_b.output(), &r).unwrap();
            for (x, y) in a.u.iter().zip(&b.u) {
                worst = worst.max((x - y).abs());
            }
            plant_a.advance(&a.u);
            plant_b.advance(&b.u);
        }
        // Moves of hundreds of N·m; rounding of the offsets (≈ 1e-13 rad) amplified by
        // the controller gain stays far below 1e-6 N·m.
        assert!(
            worst < 1e-6,
            "{disturbance:?}: moves differ by {worst:e} N·m"
        );
        assert!(scheduled.recondensed_samples() > 10);
    }
}

/// The scheduled MPC with Clarabel as its QP solver against the same controller with
/// the active-set solver, on a set whose prediction is recondensed along the preview:
/// Clarabel's `P` follows every condensing (it is formed from the new Hessian when
/// Clarabel is next built), so both solve the same QPs (moves equal to Clarabel's
/// tolerance; a stale `P` would move them by far more).
#[test]
fn clarabel_solves_the_recondensed_qps_of_the_active_set() {
    let base = arm_model();
    let stiffer = {
        let mut m = base.clone();
        m.a = &m.a * 0.98 + DMatrix::identity(m.nx(), m.nx()) * 0.02;
        m.u0 = DVector::from_vec(vec![25.0, -10.0]);
        m
    };
    let set = ModelSet::new(
        vec![
            local(&base, -0.4, vec![0.0; base.nx()]),
            local(&stiffer, 0.4, vec![0.01; base.nx()]),
        ],
        None,
    )
    .unwrap();
    let s = settings(&base, DisturbanceModel::Input);
    let mut clarabel_settings = s.clone();
    clarabel_settings.qp_solver = twolink_controller::QpSolver::Clarabel;
    let mut active_set = Mpc::scheduled(set.clone(), s.clone()).unwrap();
    let mut clarabel = Mpc::scheduled(set, clarabel_settings).unwrap();
    let mut plant = Plant::new(base.clone());
    let mut worst = 0.0f64;
    for k in 0..120 {
        let r = preview(k, s.prediction_horizon);
        let y = plant.output();
        let a = active_set.step_with_preview(&y, &r).unwrap();
        let b = clarabel.step_with_preview(&y, &r).unwrap();
        assert!(b.status.is_solved(), "k {k}: {:?}", b.status);
        for (x, y) in a.u.iter().zip(&b.u) {
            worst = worst.max((x - y).abs());
        }
        plant.advance(&a.u);
    }
    assert!(clarabel.recondensed_samples() > 10);
    assert!(worst < 1e-3, "moves differ by {worst:e} N·m");
}
