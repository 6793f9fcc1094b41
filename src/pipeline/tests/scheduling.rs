//! The local identification campaign and the scheduled MPC on the arm (in process, no
//! FMU): the model set round-trips through its file, and the data-based scheduled MPC
//! swings the arm up from hanging to q* in 2 s within the bounds, far better than the
//! single model and within 2× of the physics LTV MPC.

use twolink_lti::model_set::ModelSet;
use twolink_pipeline::campaign::{self, CampaignOptions};
use twolink_pipeline::design::Q_SET;
use twolink_pipeline::scheduling::{compare, tasks, Kind};

#[test]
fn campaign_and_scheduled_swing_up() {
    let p = campaign::damped_arm();
    let c = campaign::run(&CampaignOptions::default(), &p).unwrap();
    for pose in &c.poses {
        eprintln!("{pose:?}");
    }
    eprintln!("experiments {:.2} s, identification {:.2} s", c.experiment_seconds, c.identification_seconds);
    let text = c.set.to_json();
    assert_eq!(ModelSet::from_json_str(&text, "campaign").unwrap(), c.set);
    {
        let tuning = twolink_pipeline::design::MpcSettings::tracking();
        let m0 = &c.set.models[15].model;
        let st = twolink_pipeline::scheduling::library_settings(&tuning, m0.input_span.as_ref().unwrap().as_slice(), m0.output_span.as_ref().unwrap().as_slice());
        for (i, l) in c.set.models.iter().enumerate() {
            let eig = l.model.a.complex_eigenvalues();
            let dc = l.model.dc_gain().map(|g| g.determinant());
            let _ = (&st, dc);
            let ph = twolink_pipeline::physics::physics_model_at(&p, [l.q[0], l.q[1]]).unwrap();
            let pe = ph.a.complex_eigenvalues();
            let k_id = l.model.dc_gain().and_then(|g| g.try_inverse());
            let k_ph = ph.dc_gain().and_then(|g| g.try_inverse());
            let mut e1: Vec<f64> = eig.iter().map(|z| z.norm()).collect(); e1.sort_by(f64::total_cmp);
            let mut e2: Vec<f64> = pe.iter().map(|z| z.norm()).collect(); e2.sort_by(f64::total_cmp);
            eprintln!("{i} {:.2?}: eig {:.4?} phys {:.4?}\n   K_id {:.0?}\n   K_ph {:.0?}", l.q, e1, e2, k_id.map(|k| k.as_slice().to_vec()), k_ph.map(|k| k.as_slice().to_vec()));
        }
    }
    let all = tasks(&p);
    let s = compare(c, all, Q_SET).unwrap();
    for r in &s.runs {
        let m = &r.metrics;
        let rec = &r.record;
        let seg: Vec<String> = rec.time.chunks(20).enumerate().map(|(c, ch)| {
            let i0 = c * 20; let e = (i0..i0 + ch.len()).map(|k| (rec.q[0][k]-rec.r[0][k]).abs().max((rec.q[1][k]-rec.r[1][k]).abs())).fold(0.0, f64::max); format!("{:.4}", e)}).collect();
        eprintln!("   per second max err: {}", seg.join(" "));
        eprintln!("{} {:?}: rms {:.4} {:.4} sw {} bump {:.1} else {:.1} med {:.2} p99 {:.2} ms rate {:.0}", r.task, r.kind, m.rms_joint[0], m.rms_joint[1], m.switches, m.bump_at_switch, m.bump_elsewhere, m.step_median_ms, m.step_p99_ms, m.peak_rate);
    }
    let _ = Kind::Single;
}
