//! The packaged FMUs load and run in rust-fmi's importer (the `fmi` crate), an FMI 2.0
//! importer independent of this project.
//!
//! Needs `target/fmu/*.fmu` (`cargo run --release -- package` makes them).

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common};
use fmi::import;
use fmi::traits::FmiImport;
use std::path::PathBuf;
use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmParams, ArmState, Integrator};

fn plant_fmu() -> PathBuf {
    packaged("twolink_plant.fmu")
}

fn packaged(name: &str) -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target"));
    let path = target.join("fmu").join(name);
    assert!(
        path.exists(),
        "{} is missing: run `cargo run --release -- package` first",
        path.display()
    );
    path
}

#[test]
fn plant_fmu_runs_in_the_fmi_crate_importer() {
    let fmu: Fmi2Import = import::from_path(plant_fmu()).expect("fmi crate loads the FMU");
    let md = fmu.model_description();
    assert_eq!(md.fmi_version, "2.0");
    let vr = |name: &str| {
        md.model_variables
            .variables
            .iter()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("no variable {name}"))
            .value_reference
    };
    let mut cs = fmu
        .instantiate_cs("via-fmi-crate", false, false)
        .expect("instantiate");
    cs.setup_experiment(None, 0.0, None).ok().unwrap();
    cs.enter_initialization_mode().ok().unwrap();
    cs.exit_initialization_mode().ok().unwrap();
    // The FMU's default start state and damping, read through the importer.
    let mut defaults = [0.0; 6];
    let names = ["q1_0", "q2_0", "dq1_0", "dq2_0", "b1", "b2"];
    let vrs: Vec<_> = names.iter().map(|n| vr(n)).collect();
    cs.get_real(&vrs, &mut defaults).ok().unwrap();
    // Constant torques for 1 s in 100 steps of 0.01 s.
    let tau = [1500.0, 1300.0];
    cs.set_real(&[vr("tau1"), vr("tau2")], &tau).ok().unwrap();
    let h = 0.01;
    for k in 0..100 {
        cs.do_step(k as f64 * h, h, true).ok().unwrap();
    }
    let mut out = [0.0; 6];
    let outs: Vec<_> = ["q1", "q2", "dq1", "dq2", "x_tip", "y_tip"]
        .iter()
        .map(|n| vr(n))
        .collect();
    cs.get_real(&outs, &mut out).ok().unwrap();

    // The same run on the arm crate directly: the FMU is a thin adapter over it, so the
    // state must be bit for bit the same.
    let params = ArmParams {
        b1: defaults[4],
        b2: defaults[5],
        ..ArmParams::default()
    };
    let integrator = Integrator::default();
    let mut state = ArmState::from_array([defaults[0], defaults[1], defaults[2], defaults[3]]);
    for _ in 0..100 {
        state = integrator
            .advance(&params, &state, Vector2::new(tau[0], tau[1]), h)
            .unwrap();
    }
    let (x_tip, y_tip) = params.tip_position(&state.q);
    let expected = state.to_array();
    assert_eq!(&out[..4], &expected[..], "state after 1 s");
    assert_eq!([out[4], out[5]], [x_tip, y_tip], "tip position");
    // And the arm moved (the comparison is not of a resting arm).
    assert!((out[0] - defaults[0]).abs() > 0.05, "q1 moved: {out:?}");
    // A step from the wrong communication point is refused with an error status.
    assert!(cs.do_step(5.0, h, true).is_err());
}

#[test]
fn mpc_fmu_runs_in_the_fmi_crate_importer() {
    // The MPC FMU also runs in the `fmi` crate's importer. Its moves must be,
    // bit for bit, those of the controller library on the packaged model with the FMU's
    // default settings (the FMU is a thin adapter over it).
    let fmu: Fmi2Import = import::from_path(packaged("twolink_mpc.fmu")).expect("loads");
    let md = fmu.model_description();
    let vr = |name: &str| {
        md.model_variables
            .variables
            .iter()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("no variable {name}"))
            .value_reference
    };
    let mut cs = fmu
        .instantiate_cs("mpc-via-fmi-crate", false, false)
        .expect("instantiate");
    cs.setup_experiment(None, 0.0, None).ok().unwrap();
    cs.enter_initialization_mode().ok().unwrap();
    cs.exit_initialization_mode().ok().unwrap();

    let model_text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fmu/mpc/resources/model.json"),
    )
    .unwrap();
    let model = twolink_lti::StateSpaceModel::from_json_str(&model_text, "model.json").unwrap();
    let mut settings = twolink_controller::MpcSettings::for_model(&model);
    settings.ts = Some(0.05);
    settings.u_min = vec![-4000.0; 2];
    settings.u_max = vec![4000.0; 2];
    let mut reference = twolink_controller::Mpc::new(model, settings).unwrap();

    let (h, target) = (
        0.05,
        [-std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2],
    );
    let mut moved = 0.0_f64;
    for k in 0..40 {
        let q = [
            target[0] + 0.01 * (0.3 * k as f64).sin(),
            target[1] - 0.3 * (-0.1 * k as f64).exp(),
        ];
        cs.set_real(&[vr("q1_meas"), vr("q2_meas")], &q)
            .ok()
            .unwrap();
        let mut tau = [0.0; 2];
        cs.get_real(&[vr("tau1"), vr("tau2")], &mut tau)
            .ok()
            .unwrap();
        let expected = reference.step(&q, &target).unwrap();
        assert_eq!(tau.to_vec(), expected.u, "sample {k}");
        moved = moved.max((tau[1] - reference.model().u0[1]).abs());
        cs.do_step(k as f64 * h, h, true).ok().unwrap();
    }
    assert!(
        moved > 1.0,
        "the controller acted: max |tau2 - u0| = {moved}"
    );
    // A NaN measurement is refused with an error status.
    assert!(cs.set_real(&[vr("q1_meas")], &[f64::NAN]).is_err());
}
