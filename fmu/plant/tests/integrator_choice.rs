//! The `integrator` and `max_substep` parameters of the plant FMU select exactly the
//! `twolink-arm` integrator they name: each run over the C ABI is bit-identical to
//! `Integrator::advance` with that method and substep, and values outside the allowed
//! set are refused at initialisation.

#![allow(clippy::undocumented_unsafe_blocks)]

use twolink_testkit::fmu_host as host;

use host::{Instance, ERROR, OK};
use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmParams, ArmState, Integrator, Method};
use twolink_plant::vr::*;
use twolink_plant::INFO;

const STATE: [u32; 4] = [Q1, Q2, DQ1, DQ2];

/// 2 s of 0.05 s steps under a varying torque, from the FMU's default start; the
/// final state from the FMU and from `integrator` directly.
fn fmu_and_direct(integrator_code: Option<i32>, max_substep: Option<f64>, direct: Integrator) {
    let fmu = Instance::new(&INFO, "choice", None);
    assert_eq!(fmu.setup(0.0), OK);
    if let Some(code) = integrator_code {
        assert_eq!(fmu.set_integer(INTEGRATOR, code), OK);
    }
    if let Some(h) = max_substep {
        assert_eq!(fmu.set_real(MAX_SUBSTEP, h), OK);
    }
    assert_eq!(fmu.enter(), OK);
    assert_eq!(fmu.exit(), OK);
    let start = fmu.reals(&STATE);
    let p = ArmParams {
        b1: 200.0,
        b2: 100.0,
        ..ArmParams::default()
    };
    let mut s = ArmState::from_array([start[0], start[1], start[2], start[3]]);
    for k in 0..40 {
        let t = k as f64 * 0.05;
        let tau = [1200.0 * (0.9 * t).sin(), 300.0 * (1.7 * t).cos()];
        assert_eq!(fmu.set_real(TAU1, tau[0]), OK);
        assert_eq!(fmu.set_real(TAU2, tau[1]), OK);
        assert_eq!(fmu.step(t, 0.05), OK);
        s = direct
            .advance(&p, &s, Vector2::new(tau[0], tau[1]), 0.05)
            .unwrap();
    }
    let got = fmu.reals(&STATE);
    let want = s.to_array();
    assert_eq!(
        got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        want.map(f64::to_bits).to_vec(),
        "{integrator_code:?}, {max_substep:?}: {got:?} vs {want:?}"
    );
    assert!((start[0] - got[0]).abs() > 0.1, "the arm must move");
}

#[test]
fn defaults_are_dop853_at_its_default_substep() {
    fmu_and_direct(None, None, Integrator::default());
    fmu_and_direct(None, None, Integrator::with_method(Method::Dop853));
}

#[test]
fn integrator_0_is_rk4_and_max_substep_overrides_the_default() {
    fmu_and_direct(Some(0), None, Integrator::with_method(Method::Rk4));
    fmu_and_direct(
        Some(0),
        Some(1e-3),
        Integrator::new(Method::Rk4, 1e-3).unwrap(),
    );
    fmu_and_direct(
        Some(1),
        Some(2.5e-3),
        Integrator::new(Method::Dop853, 2.5e-3).unwrap(),
    );
}

#[test]
fn out_of_range_choices_are_refused() {
    for (code, h) in [(2, 0.0), (-1, 0.0), (1, 5e-8), (1, -1e-3)] {
        let fmu = Instance::new(&INFO, "bad", None);
        assert_eq!(fmu.setup(0.0), OK);
        let set_code = fmu.set_integer(INTEGRATOR, code);
        let set_h = fmu.set_real(MAX_SUBSTEP, h);
        // Outside the declared range: refused by fmi2Set*; inside it but below the
        // smallest nonzero substep: refused at initialisation.
        if set_code == OK && set_h == OK {
            assert_eq!(fmu.enter(), OK);
            assert_eq!(fmu.exit(), ERROR, "integrator {code}, max_substep {h}");
        } else {
            assert!(set_code == ERROR || set_h == ERROR);
        }
    }
}
