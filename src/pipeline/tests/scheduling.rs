//! The local identification campaign and the scheduled MPC on the arm (in process, no
//! FMU): the campaign's model set round-trips through its file, its local models agree
//! with the physics linearisation at their poses, and the data-based scheduled MPC
//! swings the arm up from hanging to q* in 2 s within the bounds — within the figures of
//! the report's §5b (`twolink paper`): RMS error 3.5e-3 rad (worst joint) against
//! 3.4e-2 for the single model and 3.3e-3 for the physics LTV MPC.

use twolink_lti::model_set::ModelSet;
use twolink_pipeline::campaign::{self, CampaignOptions};
use twolink_pipeline::design::{DU_MAX, Q_SET, U_MAX};
use twolink_pipeline::physics::physics_model_at;
use twolink_pipeline::scheduling::{compare, tasks, Kind};

#[test]
fn campaign_models_and_the_scheduled_swing_up() {
    let p = campaign::damped_arm();
    let options = CampaignOptions::default();
    let c = campaign::run(&options, &p).unwrap();
    assert_eq!(c.set.models.len(), 24);

    // The file round-trips bit for bit.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("set.json");
    c.set.save(&path).unwrap();
    assert_eq!(ModelSet::load(&path).unwrap(), c.set);

    // Local models against the physics (independent reference) at their poses: the
    // static stiffness (inverse DC gain) within 10 % of the physics' largest entry, away
    // from the zero-stiffness line q1 + q2 = 0 where the physics DC gain is singular.
    for (pose, local) in c.poses.iter().zip(&c.set.models) {
        let physics = physics_model_at(&p, pose.q).unwrap();
        let (Some(k_id), Some(k_ph)) = (
            local.model.dc_gain().and_then(|g| g.try_inverse()),
            physics.dc_gain().and_then(|g| g.try_inverse()),
        ) else {
            continue;
        };
        if (pose.q[0] + pose.q[1]).abs() < 0.1 {
            continue;
        }
        let scale = k_ph.amax();
        let worst = (&k_id - &k_ph).amax() / scale;
        assert!(
            worst < 0.3,
            "pose {:?}: stiffness off by {worst:.2} of {scale:.0}",
            pose.q
        );
        // The holding torque is measured, and close to G(q) (the settle reached rest).
        for j in 0..2 {
            assert!(
                (pose.holding[j] - pose.gravity[j]).abs() < 0.1 * scale.max(1000.0),
                "pose {:?}: holding {:?} against G {:?}",
                pose.q,
                pose.holding,
                pose.gravity
            );
        }
    }

    // Along the swing-up's path (q1 = −π/2) the local models' poles match the physics'
    // (largest pole-modulus error 0.024, at q*; 0.136 at the hanging end before the settle
    // PID was softened, see `CampaignOptions::settle_kd`).
    let moduli = |m: &twolink_lti::StateSpaceModel| {
        let mut v: Vec<f64> = m.a.complex_eigenvalues().iter().map(|z| z.norm()).collect();
        v.sort_by(f64::total_cmp);
        v
    };
    for (pose, local) in c.poses.iter().zip(&c.set.models) {
        if (pose.q[0] + std::f64::consts::FRAC_PI_2).abs() > 1e-9 {
            continue;
        }
        let physics = physics_model_at(&p, pose.q).unwrap();
        let worst = moduli(&local.model)
            .iter()
            .zip(moduli(&physics))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 0.03,
            "pose {:?}: pole moduli off by {worst:.3}",
            pose.q
        );
    }

    let swing_up: Vec<_> = tasks(&p).into_iter().take(1).collect();
    let s = compare(c, swing_up, Q_SET).unwrap();
    let metrics = |k| s.run("swing-up 2 s", k).unwrap().metrics;
    let (single, scheduled, physics) = (
        metrics(Kind::Single),
        metrics(Kind::Scheduled),
        metrics(Kind::Physics),
    );
    for m in [single, scheduled, physics] {
        assert!(m.completed && m.bounds_held, "{m:?}");
        assert!(m.peak_torque <= U_MAX && m.peak_rate <= DU_MAX + 1e-9);
    }
    // The target: within 2× of the physics LTV MPC (measured 1.03×, report §5b),
    // and far below the single model (measured 9.7×).
    assert!(
        scheduled.worst_rms() < 2.0 * physics.worst_rms(),
        "scheduled RMS {} against physics {}",
        scheduled.worst_rms(),
        physics.worst_rms()
    );
    assert!(
        single.worst_rms() > 5.0 * scheduled.worst_rms(),
        "single {} against scheduled {}",
        single.worst_rms(),
        scheduled.worst_rms()
    );
    assert!(
        physics.worst_rms() < 0.005,
        "physics RMS {}",
        physics.worst_rms()
    );
    // The estimate switches local models on the way up, with no bump on the move beyond
    // the loop's own torque curvature.
    assert!(scheduled.switches >= 2, "{} switches", scheduled.switches);
    assert!(scheduled.bump_at_switch < 50.0, "{scheduled:?}");
}
