//! Diagnosis of the scheduled MPC's swing-up: run the local identification campaign with
//! some options changed, print the pole moduli of the local models along the swing-up's
//! path (q1 = −π/2) against the physics, and the swing-up's RMS errors of the single,
//! scheduled and physics LTV MPC (as `twolink paper` §5b, in process).
//!
//! `cargo run --release -p twolink-pipeline --example swing_up_campaign -- \
//!     [--q2 -1.5,-1,-0.5,0,0.4,0.8] [--excite-kp 3000,2000] [--excite-seconds 30] \
//!     [--amplitude 50,10] [--settle-seconds 10] [--settle-kp 5000,2500]
//!     [--settle-kd 1000,500] [--settle-ki 5000,2500] [--q1 -0.8,-0.4,0,0.4]`
//!
//! (q1 as offsets from −π/2, q2 from π/2, rad; a single q1 value: the campaign only.)

use anyhow::{bail, Context, Result};
use std::f64::consts::FRAC_PI_2;
use twolink_pipeline::campaign::{self, CampaignOptions};
use twolink_pipeline::design::Q_SET;
use twolink_pipeline::physics::physics_model_at;
use twolink_pipeline::scheduling::{compare, tasks, Kind};

fn numbers(text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .with_context(|| format!("number `{v}`"))
        })
        .collect()
}

fn pair(text: &str) -> Result<[f64; 2]> {
    match numbers(text)?.as_slice() {
        [a, b] => Ok([*a, *b]),
        _ => bail!("two numbers expected: `{text}`"),
    }
}

fn moduli(m: &twolink_lti::StateSpaceModel) -> Vec<f64> {
    let mut v: Vec<f64> = m.a.complex_eigenvalues().iter().map(|z| z.norm()).collect();
    v.sort_by(f64::total_cmp);
    v
}

fn main() -> Result<()> {
    let mut options = CampaignOptions::default();
    let args: Vec<String> = std::env::args().skip(1).collect();
    for flag in args.chunks(2) {
        let [name, value] = flag else {
            bail!("flags come with a value")
        };
        match name.as_str() {
            "--q1" => options.q1 = numbers(value)?.iter().map(|d| -FRAC_PI_2 + d).collect(),
            "--settle-ki" => options.settle_ki = pair(value)?,
            "--settle-kd" => options.settle_kd = pair(value)?,
            "--settle-kp" => options.settle_kp = pair(value)?,
            "--settle-seconds" => options.settle_seconds = value.parse()?,
            "--q2" => options.q2 = numbers(value)?.iter().map(|d| FRAC_PI_2 + d).collect(),
            "--excite-kp" => options.excite_kp = pair(value)?,
            "--excite-seconds" => options.excite_seconds = value.parse()?,
            "--amplitude" => options.prbs_amplitude = pair(value)?,
            _ => bail!("unknown flag {name}"),
        }
    }
    let p = campaign::damped_arm();
    let c = campaign::run(&options, &p)?;
    println!(
        "campaign: {} poses, experiments {:.2} s, identifications {:.2} s",
        c.set.models.len(),
        c.experiment_seconds,
        c.identification_seconds
    );
    for (pose, local) in c.poses.iter().zip(&c.set.models) {
        if (pose.q[0] + FRAC_PI_2).abs() > 1e-9 {
            continue;
        }
        let physics = physics_model_at(&p, pose.q)?;
        let (id, ph) = (moduli(&local.model), moduli(&physics));
        let worst = id
            .iter()
            .zip(&ph)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!(
            "pose ({:.3}, {:.3}): fit {:?} %, max deviation {:.3?} rad, pole moduli {:.3?} \
             against physics {:.3?}: error {worst:.3}",
            pose.q[0], pose.q[1], pose.fit_percent, pose.max_deviation, id, ph
        );
    }
    for pose in &c.poses {
        println!(
            "pose ({:.3}, {:.3}): holding {:.1?} against G {:.1?}",
            pose.q[0], pose.q[1], pose.holding, pose.gravity
        );
    }
    if options.q1.len() < 2 {
        return Ok(());
    }
    let swing_up: Vec<_> = tasks(&p).into_iter().take(1).collect();
    let s = compare(c, swing_up, Q_SET)?;
    let rms = |k| s.run("swing-up 2 s", k).map(|r| r.metrics);
    let (Some(single), Some(scheduled), Some(physics)) =
        (rms(Kind::Single), rms(Kind::Scheduled), rms(Kind::Physics))
    else {
        bail!("a run is missing");
    };
    for (label, m) in [
        ("single", single),
        ("scheduled", scheduled),
        ("physics", physics),
    ] {
        println!(
            "{label:>9}: RMS {:.2e} / {:.2e} rad, peak τ {:.0}, peak Δτ {:.0}, step median {:.2} ms, \
             p99 {:.2} ms, completed {}",
            m.rms_joint[0],
            m.rms_joint[1],
            m.peak_torque,
            m.peak_rate,
            m.step_median_ms,
            m.step_p99_ms,
            m.completed
        );
    }
    println!(
        "scheduled / physics (worst joint) = {:.2}",
        scheduled.worst_rms() / physics.worst_rms()
    );
    Ok(())
}
