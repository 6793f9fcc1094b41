//! Scale factors (MATLAB's `ScaleFactor`): weights, estimator noise and the soft-bound
//! slack act on scaled variables. A controller with scale factors must equal, move for
//! move, an unscaled controller whose weights and noise variances carry the scaling by
//! hand; and samples without a measurement propagate the estimate open loop.

mod common;

use common::{arm_model, Plant};
use nalgebra::DVector;
use twolink_controller::{Mpc, MpcSettings};

/// Bounds active in the run (hard torque and rate, soft output), so every term counts.
fn bounded(model: &twolink_lti::StateSpaceModel) -> MpcSettings {
    let mut s = MpcSettings::for_model(model);
    s.prediction_horizon = 40;
    s.control_horizon = 4;
    s.input_weights = vec![0.05, 0.02];
    s.u_min = vec![-400.0, -300.0];
    s.u_max = vec![400.0, 300.0];
    s.du_min = vec![-80.0, -60.0];
    s.du_max = vec![80.0, 60.0];
    s.y_max = vec![f64::INFINITY, 0.2];
    s
}

#[test]
fn scale_factors_equal_hand_scaled_weights_and_noise() {
    let model = arm_model();
    let (su, sy) = (130.0, 0.065);
    let mut scaled = bounded(&model);
    scaled.input_scale = vec![su; 2];
    scaled.output_scale = vec![sy; 2];

    // The same problem in engineering units: W/s, noise variances times s².
    let mut by_hand = bounded(&model);
    by_hand.output_weights = scaled.output_weights.iter().map(|w| w / sy).collect();
    by_hand.input_weights = scaled.input_weights.iter().map(|w| w / su).collect();
    by_hand.input_rate_weights = scaled.input_rate_weights.iter().map(|w| w / su).collect();
    by_hand.estimator.input_noise_variance = su * su;
    by_hand.estimator.disturbance_noise_variance = sy * sy;
    by_hand.estimator.measurement_noise_variance = sy * sy;
    // The slack is in scaled units: ρ ε² with ε = ε_rad / s_y.
    by_hand.ecr_weight = scaled.ecr_weight / (sy * sy);

    let mut a = Mpc::new(model.clone(), scaled).unwrap();
    let mut b = Mpc::new(model.clone(), by_hand).unwrap();
    assert_eq!(a.estimator().q, b.estimator().q);
    assert_eq!(a.estimator().r, b.estimator().r);

    let mut plant = Plant::new(model);
    plant.input_disturbance = DVector::from_vec(vec![40.0, -15.0]);
    let (mut du_active, mut slack_seen) = (false, false);
    let mut max_diff: f64 = 0.0;
    for k in 0..120 {
        let r = if k < 60 { [-1.2, 0.3] } else { [-1.9, 0.25] };
        let y = plant.output();
        let sa = a.step(&y, &r).unwrap();
        let sb = b.step(&y, &r).unwrap();
        assert!(sa.status.is_solved() && sb.status.is_solved(), "k={k}");
        for i in 0..2 {
            max_diff = max_diff.max((sa.u[i] - sb.u[i]).abs());
        }
        // ε in scaled units is the rad slack divided by s_y.
        assert!(
            (sa.slack - sb.slack / sy).abs() < 1e-6 * (1.0 + sa.slack),
            "k={k}: slack {} vs {} / {sy}",
            sa.slack,
            sb.slack
        );
        du_active |= sa
            .du
            .iter()
            .zip([80.0, 60.0])
            .any(|(d, m)| d.abs() > m - 1e-6);
        slack_seen |= sa.slack > 1e-6;
        plant.advance(&sa.u);
    }
    assert!(
        du_active,
        "no rate bound was active: the comparison would be weak"
    );
    // Two Clarabel solves of equivalent QPs (tolerance 1e-10): moves of hundreds of N·m
    // agree to ~1e-6 N·m.
    assert!(max_diff < 1e-5, "max move difference {max_diff:e} N·m");
    eprintln!("scaled vs hand-scaled: max |Δu| = {max_diff:e} N·m, slack active: {slack_seen}");
}

#[test]
fn scale_factors_must_be_positive() {
    let model = arm_model();
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let mut s = MpcSettings::for_model(&model);
        s.output_scale = vec![1.0, bad];
        let e = Mpc::new(model.clone(), s).unwrap_err().to_string();
        assert!(e.contains("output_scale") && e.contains("entry 1"), "{e}");
    }
    let mut s = MpcSettings::for_model(&model);
    s.input_scale = vec![1.0];
    let e = Mpc::new(model, s).unwrap_err().to_string();
    assert!(e.contains("input_scale"), "{e}");
}

#[test]
fn samples_without_measurement_propagate_the_estimate_open_loop() {
    let model = arm_model();
    let mut mpc = Mpc::new(model.clone(), MpcSettings::for_model(&model)).unwrap();
    // Leave the origin: a few measured samples away from the reference.
    let mut plant = Plant::new(model.clone());
    for _ in 0..5 {
        let y = plant.output();
        let s = mpc.step(&y, &[-1.4, 0.2]).unwrap();
        plant.advance(&s.u);
    }
    let start = mpc.state().clone();
    let k = mpc.estimator().clone();
    let u_dev = DVector::from_column_slice(&start.u_last) - &model.u0;
    for n in [1_u64, 2, 3, 7, 64, 1000] {
        let mut x = DVector::from_column_slice(&start.x_predicted);
        for _ in 0..n {
            x = k.predict(&x, &u_dev);
        }
        mpc.set_state(start.clone()).unwrap();
        mpc.advance_without_measurement(n).unwrap();
        let got = DVector::from_column_slice(&mpc.state().x_predicted);
        let err = (&got - &x).amax() / x.amax().max(1e-12);
        assert!(err < 1e-10, "n = {n}: relative difference {err:e}");
        assert_eq!(mpc.state().u_last, start.u_last, "the move is held");
        assert_eq!(mpc.state().steps, start.steps + n);
    }
    // Zero samples change nothing.
    mpc.set_state(start.clone()).unwrap();
    mpc.advance_without_measurement(0).unwrap();
    assert_eq!(mpc.state(), &start);
}

#[test]
fn an_open_loop_prediction_that_overflows_is_an_error() {
    // An unstable model propagated over 1e12 samples overflows: refused, state kept.
    use nalgebra::DMatrix;
    let model = twolink_lti::StateSpaceModel::new(
        0.05,
        DMatrix::from_element(1, 1, 1.05),
        DMatrix::from_element(1, 1, 1.0),
        DMatrix::from_element(1, 1, 1.0),
        DMatrix::zeros(1, 1),
    )
    .unwrap();
    let mut mpc = Mpc::new(model, {
        let mut s = MpcSettings::defaults(1, 1);
        s.prediction_horizon = 10;
        s.control_horizon = 2;
        s
    })
    .unwrap();
    mpc.step(&[1.0], &[0.0]).unwrap();
    let before = mpc.state().clone();
    let e = mpc
        .advance_without_measurement(1_000_000_000_000)
        .unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
    assert_eq!(mpc.state(), &before);
}
