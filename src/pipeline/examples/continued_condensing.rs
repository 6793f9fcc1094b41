//! The scheduled-MPC section's tasks (`twolink paper`, §5b) with the data-based scheduled
//! and the physics LTV MPC, each run twice in lockstep on the same measurements: once
//! condensing a changed schedule from the last condensing when the horizon has moved on
//! by one sample (the default), once always from scratch
//! ([`Mpc::set_continued_condensing`]). Prints, per task and controller, the step
//! medians and p99 of both, the largest difference of their moves, and for scale the
//! largest difference the from-scratch controller shows when its preview is sampled at
//! `t + i·Ts` instead of `(k + i)·Ts` (a change in the last bits of the preview).
//!
//!     cargo run --release -p twolink-pipeline --example continued_condensing

use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmState, Integrator};
use twolink_controller::Mpc;
use twolink_pipeline::campaign::{self, CampaignOptions};
use twolink_pipeline::design::{MpcTuning, Q_SET, TS};
use twolink_pipeline::scheduling::{library_settings, physics_set, tasks, PHYSICS_EVERY};

fn main() -> anyhow::Result<()> {
    let p = campaign::damped_arm();
    let campaign = campaign::run(&CampaignOptions::default(), &p)?;
    let single = &campaign.set.models[campaign.set.nearest(&Q_SET)].model;
    let settings = library_settings(&MpcTuning::tracking(), single)?;
    let np = settings.prediction_horizon;
    println!("task, controller: step median / p99 (ms) continued | from scratch; max |Δu| continued − scratch; max |Δu| of a last-bits preview change (N·m); condensings continued");
    for task in tasks(&p) {
        let n_steps = (task.seconds / TS).round() as usize;
        let rows = n_steps + np + 1;
        let table = task.trajectory.table(&p, 0.0, TS, rows)?;
        for kind in ["data-based scheduled", "physics LTV"] {
            let set = || match kind {
                "physics LTV" => physics_set(&p, &task.trajectory, rows, PHYSICS_EVERY),
                _ => Ok(campaign.set.clone()),
            };
            let mut continued = Mpc::scheduled(set()?, settings.clone())?;
            let [mut scratch, mut other_preview] =
                [(); 2].map(|_| Mpc::scheduled(set().unwrap(), settings.clone()).unwrap());
            scratch.set_continued_condensing(false);
            other_preview.set_continued_condensing(false);
            let start = task.trajectory.start(&p)?;
            let g = p.gravity(&Vector2::new(start[0], start[1]));
            let torque = [g[0], g[1]];
            for mpc in [&mut continued, &mut scratch, &mut other_preview] {
                mpc.start_at_rest(&start, &torque)?;
            }
            let mut state = ArmState::at_rest(Vector2::new(start[0], start[1]));
            let (mut times_continued, mut times_scratch) = (Vec::new(), Vec::new());
            let (mut difference, mut preview_difference) = (0.0f64, 0.0f64);
            for k in 0..=n_steps {
                let t = k as f64 * TS;
                let y = [state.q[0], state.q[1]];
                let preview = table.preview_rows(0.0, TS, k as u64, np);
                let t0 = std::time::Instant::now();
                let a = continued.step_with_preview(&y, &preview)?;
                let t1 = std::time::Instant::now();
                let b = scratch.step_with_preview(&y, &preview)?;
                times_continued.push((t1 - t0).as_secs_f64() * 1e3);
                times_scratch.push(t1.elapsed().as_secs_f64() * 1e3);
                let last_bits: Vec<f64> = (1..=np)
                    .flat_map(|i| table.sample(t + i as f64 * TS))
                    .collect();
                let c = other_preview.step_with_preview(&y, &last_bits)?;
                for j in 0..2 {
                    difference = difference.max((a.u[j] - b.u[j]).abs());
                    preview_difference = preview_difference.max((c.u[j] - b.u[j]).abs());
                }
                // All three on the continued controller's history.
                scratch.set_state(continued.state().clone())?;
                other_preview.set_state(continued.state().clone())?;
                state =
                    Integrator::default().advance(&p, &state, Vector2::new(a.u[0], a.u[1]), TS)?;
            }
            let pick = |v: &mut Vec<f64>, q: f64| {
                v.sort_by(f64::total_cmp);
                v[((v.len() - 1) as f64 * q).round() as usize]
            };
            println!(
                "{}, {kind}: {:.3} / {:.3} | {:.3} / {:.3}; {difference:.1e}; {preview_difference:.1e}; {} of {}",
                task.name,
                pick(&mut times_continued, 0.5),
                pick(&mut times_continued, 0.99),
                pick(&mut times_scratch, 0.5),
                pick(&mut times_scratch, 0.99),
                continued.shifted_condensings(),
                continued.recondensed_samples(),
            );
        }
    }
    Ok(())
}
