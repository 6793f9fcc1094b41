//! Bad input gives typed errors naming what is wrong; nothing panics.

mod common;

use common::arm_model;
use nalgebra::DMatrix;
use twolink_controller::{Mpc, MpcError, MpcSettings, MpcState};

fn new_err(f: impl FnOnce(&mut MpcSettings)) -> MpcError {
    let model = arm_model();
    let mut s = MpcSettings::for_model(&model);
    f(&mut s);
    Mpc::new(model, s).unwrap_err()
}

#[test]
fn measurement_errors_name_the_signal() {
    let model = arm_model();
    let mut mpc = Mpc::new(model.clone(), MpcSettings::for_model(&model)).unwrap();
    let err = mpc.step(&[0.0, f64::NAN], &[0.0, 0.0]).unwrap_err();
    assert!(
        matches!(&err, MpcError::NonFinite { what: "measured_y", index: 1, name, .. } if name == "q2"),
        "{err:?}"
    );
    assert!(err.to_string().contains("q2"), "{err}");
    let err = mpc.step(&[0.0], &[0.0, 0.0]).unwrap_err();
    assert!(matches!(
        err,
        MpcError::Dimension {
            what: "measured_y",
            expected: 2,
            found: 1
        }
    ));
    let err = mpc.step(&[0.0, 0.0], &[f64::INFINITY, 0.0]).unwrap_err();
    assert!(matches!(
        err,
        MpcError::NonFinite {
            what: "reference",
            index: 0,
            ..
        }
    ));
    // A failed step changes nothing.
    assert_eq!(mpc.state().steps, 0);
    let err = mpc
        .compute_move(&[0.0; 5], &[0.0, 0.0], &[0.0, 0.0])
        .unwrap_err();
    assert!(matches!(
        err,
        MpcError::Dimension {
            what: "x_filtered",
            expected: 6,
            found: 5
        }
    ));
}

#[test]
fn settings_errors_are_typed() {
    let e = new_err(|s| s.control_horizon = 101);
    assert!(
        matches!(
            e,
            MpcError::InvalidSettings {
                field: "control_horizon",
                ..
            }
        ),
        "{e}"
    );
    let e = new_err(|s| s.control_horizon = 0);
    assert!(matches!(
        e,
        MpcError::InvalidSettings {
            field: "control_horizon",
            ..
        }
    ));
    let e = new_err(|s| s.prediction_horizon = 0);
    assert!(matches!(
        e,
        MpcError::InvalidSettings {
            field: "prediction_horizon",
            ..
        }
    ));
    let e = new_err(|s| s.output_weights = vec![1.0]);
    assert!(matches!(
        e,
        MpcError::Dimension {
            what: "output_weights",
            expected: 2,
            found: 1
        }
    ));
    let e = new_err(|s| s.input_rate_weights = vec![0.1, -1.0]);
    assert!(matches!(
        e,
        MpcError::InvalidSettings {
            field: "input_rate_weights",
            ..
        }
    ));
    let e = new_err(|s| s.input_weights = vec![f64::NAN, 0.0]);
    assert!(matches!(
        e,
        MpcError::InvalidSettings {
            field: "input_weights",
            ..
        }
    ));
    let e = new_err(|s| {
        s.u_min = vec![10.0, 0.0];
        s.u_max = vec![5.0, 1.0];
    });
    assert!(
        matches!(e, MpcError::InvalidSettings { field: "u_min", .. }),
        "{e}"
    );
    let e = new_err(|s| s.du_min = vec![1.0, -1.0]);
    assert!(
        matches!(
            e,
            MpcError::InvalidSettings {
                field: "du_min",
                ..
            }
        ),
        "{e}"
    );
    let e = new_err(|s| s.y_max = vec![f64::NAN, 1.0]);
    assert!(matches!(
        e,
        MpcError::InvalidSettings { field: "y_max", .. }
    ));
    let e = new_err(|s| s.ecr_weight = 0.0);
    assert!(matches!(
        e,
        MpcError::InvalidSettings {
            field: "ecr_weight",
            ..
        }
    ));
    let e = new_err(|s| s.estimator.measurement_noise_variance = 0.0);
    assert!(matches!(
        e,
        MpcError::InvalidSettings {
            field: "estimator.measurement_noise_variance",
            ..
        }
    ));
    let e = new_err(|s| s.ts = Some(0.1));
    assert!(
        matches!(e, MpcError::SampleTimeMismatch { model_ts, controller_ts } if model_ts == 0.05 && controller_ts == 0.1),
        "{e}"
    );
}

#[test]
fn matching_ts_is_accepted() {
    let model = arm_model();
    let mut s = MpcSettings::for_model(&model);
    s.ts = Some(0.05);
    assert!(Mpc::new(model, s).is_ok());
}

#[test]
fn model_errors_are_typed() {
    let mut model = arm_model();
    model.d = DMatrix::from_element(2, 2, 1e-3);
    let s = MpcSettings::for_model(&model);
    let e = Mpc::new(model, s).unwrap_err();
    assert!(matches!(e, MpcError::DirectFeedthrough { .. }), "{e}");

    let mut model = arm_model();
    model.a[(1, 2)] = f64::NAN;
    let s = MpcSettings::for_model(&model);
    let e = Mpc::new(model, s).unwrap_err();
    assert!(
        matches!(
            e,
            MpcError::NonFinite {
                what: "model.a",
                ..
            }
        ),
        "{e}"
    );

    // An integrating plant (pole at z = 1) with output integrators is not detectable.
    let model = twolink_lti::StateSpaceModel::new(
        0.05,
        DMatrix::from_element(1, 1, 1.0),
        DMatrix::from_element(1, 1, 0.1),
        DMatrix::from_element(1, 1, 1.0),
        DMatrix::zeros(1, 1),
    )
    .unwrap();
    let s = MpcSettings::for_model(&model);
    let e = Mpc::new(model, s).unwrap_err();
    assert!(matches!(e, MpcError::Estimator { .. }), "{e}");
}

#[test]
fn bad_state_is_rejected() {
    let model = arm_model();
    let mut mpc = Mpc::new(model.clone(), MpcSettings::for_model(&model)).unwrap();
    let e = mpc
        .set_state(MpcState {
            x_predicted: vec![0.0; 4],
            u_last: vec![0.0; 2],
            steps: 0,
            model: 0,
        })
        .unwrap_err();
    assert!(matches!(e, MpcError::InvalidState { .. }));
    let e = mpc
        .set_state(MpcState {
            x_predicted: vec![0.0; 6],
            u_last: vec![f64::NAN, 0.0],
            steps: 0,
            model: 0,
        })
        .unwrap_err();
    assert!(matches!(e, MpcError::InvalidState { .. }));
    // A valid estimate, but of a local model a single-model controller does not have.
    let mut other_model = mpc.state().clone();
    other_model.model = 1;
    let e = mpc.set_state(other_model).unwrap_err();
    assert!(matches!(e, MpcError::InvalidState { .. }));
}

/// An unstable mode the outputs cannot see makes a stable estimator impossible: the
/// design must fail with a reason instead of running a diverging filter.
#[test]
fn an_undetectable_model_is_refused_by_the_estimator_design() {
    use twolink_lti::StateSpaceModel;
    let model = StateSpaceModel::new(
        0.05,
        DMatrix::from_row_slice(2, 2, &[0.5, 0.0, 0.0, 1.2]),
        DMatrix::from_row_slice(2, 1, &[1.0, 1.0]),
        DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        DMatrix::zeros(1, 1),
    )
    .unwrap();
    let mut settings = MpcSettings::for_model(&model);
    // Per-sample disturbance increments of unit variance (not MATLAB's Ts²): the case
    // where the doubling iteration converges instead of breaking down.
    settings.estimator.disturbance_noise_variance = 1.0 / (0.05 * 0.05);
    let err = Mpc::new(model, settings).unwrap_err();
    // The doubling iteration does converge here, to a non-stabilising solution (spectral
    // radius 1.99): only the check of the closed loop in solve_dare catches it.
    assert!(
        matches!(
            err,
            MpcError::Estimator {
                source: twolink_controller::dare::DareError::NotStabilizing { .. },
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("spectral radius"), "{err}");
}
