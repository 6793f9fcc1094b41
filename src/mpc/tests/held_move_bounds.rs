//! A move that is not the QP's (failed or infeasible QP) never leaves the hard bounds:
//! the last input is projected onto them, and an input outside them (a model whose `u0`
//! lies outside `[u_min, u_max]`) moves back as fast as its rate bound allows.

mod common;

use common::{arm_model, Plant};
use twolink_controller::{Mpc, MpcSettings, MpcWarning};

/// tau1_max = 1000, |Δtau1| ≤ 1 and u0 = 1177: tau1 comes down by exactly 1 per sample
/// (177 samples), then stays within the bound, and the QP is solved again from there.
#[test]
fn an_input_outside_its_bound_returns_at_the_rate_limit_and_stays() {
    let mut model = arm_model();
    model.u0[0] = 1177.0;
    let mut s = MpcSettings::for_model(&model);
    s.u_min = vec![-100.0, -700.0];
    s.u_max = vec![1000.0, 700.0];
    s.du_min = vec![-1.0, -20.0];
    s.du_max = vec![1.0, 20.0];
    let mut mpc = Mpc::new(model.clone(), s).unwrap();
    let mut plant = Plant::new(model);
    let mut u_last = 1177.0;
    for k in 0..400 {
        let y = plant.output();
        let step = mpc.step(&y, &[-1.5, 0.1]).unwrap();
        let tau1 = step.u[0];
        assert!(
            (tau1 - u_last).abs() <= 1.0,
            "sample {k}: rate bound broken"
        );
        assert!(step.u[1].abs() <= 700.0);
        if k < 177 {
            // As fast as the rate allows, with the failure reported.
            assert_eq!(tau1, 1177.0 - (k + 1) as f64, "sample {k}");
            if k < 176 {
                assert!(!step.status.is_solved(), "sample {k}: {:?}", step.status);
                assert!(matches!(step.warning, Some(MpcWarning::QpFailed { .. })));
            }
        } else {
            assert!(tau1 <= 1000.0, "sample {k}: tau1 = {tau1}");
            assert!(step.status.is_solved(), "sample {k}: {:?}", step.status);
        }
        plant.advance(&step.u);
        u_last = tau1;
    }
}

/// u0 = 1.7e308 (rate steps are lost to rounding at that magnitude): the inputs are at
/// or inside the bounds from the first sample on and stay finite.
#[test]
fn an_absurd_u0_does_not_reach_the_output() {
    for rate_bounded in [false, true] {
        let mut model = arm_model();
        model.u0[0] = 1.7e308;
        let mut s = MpcSettings::for_model(&model);
        s.prediction_horizon = 20;
        s.control_horizon = 3;
        s.u_min = vec![-100.0, -700.0];
        s.u_max = vec![1000.0, 700.0];
        if rate_bounded {
            s.du_min = vec![-50.0, -20.0];
            s.du_max = vec![50.0, 20.0];
        }
        let mut mpc = Mpc::new(model.clone(), s).unwrap();
        let y = model.y0.iter().copied().collect::<Vec<_>>();
        for k in 0..20 {
            let step = mpc.step(&y, &[-1.5, 0.1]).unwrap();
            for (i, (&u, (lo, hi))) in step
                .u
                .iter()
                .zip([(-100.0, 1000.0), (-700.0, 700.0)])
                .enumerate()
            {
                assert!(
                    u.is_finite() && (lo..=hi).contains(&u),
                    "rate bounded {rate_bounded}, sample {k}: u[{i}] = {u}"
                );
            }
        }
    }
}
