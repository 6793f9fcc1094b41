//! One task of the scheduled-MPC section (`twolink paper`, §5b) with one controller in
//! closed loop on the arm, for profiling a sample: `TASK` (a part of the task's name,
//! default `line`) and `KIND` (`data`: the data-based scheduled MPC, the default;
//! `physics`: the physics LTV MPC); `NP` another prediction horizon than the tuning's
//! 100; `REPEAT` runs of the task (default 1: more for a sampling profiler such as
//! `perf record`, whose samples should fall in the controller rather than in the set's
//! identification); `MOVES` a file to write the moves to (one line per sample, the two
//! torques in N·m to 17 significant digits: two builds' moves compared entry by entry).
//! Prints the step median and p99 and the QP iterations. Every sample goes
//! through `controller_step`, so that callgrind can count exactly the samples:
//!
//!     cargo build --release -p twolink-pipeline --example scheduled_step
//!     TASK=line KIND=data valgrind --tool=callgrind --toggle-collect='*controller_step*' \
//!         target/release/examples/scheduled_step

use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmState, Integrator};
use twolink_controller::Mpc;
use twolink_pipeline::campaign::{self, CampaignOptions};
use twolink_pipeline::design::{MpcTuning, Q_SET, TS};
use twolink_pipeline::scheduling::{library_settings, physics_set, tasks, PHYSICS_EVERY};

/// One sample of the controller (kept out of line: callgrind's toggle).
#[inline(never)]
fn controller_step(mpc: &mut Mpc, y: &[f64], preview: &[f64]) -> anyhow::Result<([f64; 2], u32)> {
    let step = mpc.step_with_preview(y, preview)?;
    Ok(([step.u[0], step.u[1]], step.iterations))
}

fn main() -> anyhow::Result<()> {
    let task_name = std::env::var("TASK").unwrap_or_else(|_| "line".into());
    let kind = std::env::var("KIND").unwrap_or_else(|_| "data".into());
    anyhow::ensure!(
        kind == "data" || kind == "physics",
        "KIND={kind}: data or physics"
    );
    let p = campaign::damped_arm();
    let campaign = campaign::run(&CampaignOptions::default(), &p)?;
    let single = &campaign.set.models[campaign.set.nearest(&Q_SET)].model;
    let mut settings = library_settings(&MpcTuning::tracking(), single)?;
    if let Ok(np) = std::env::var("NP") {
        settings.prediction_horizon = np.parse()?;
    }
    let np = settings.prediction_horizon;
    let task = tasks(&p)
        .into_iter()
        .find(|t| t.name.contains(&task_name))
        .ok_or_else(|| anyhow::anyhow!("TASK={task_name}: no such task"))?;
    let n_steps = (task.seconds / TS).round() as usize;
    let rows = n_steps + np + 1;
    let table = task.trajectory.table(&p, 0.0, TS, rows)?;
    let set = match kind.as_str() {
        "physics" => physics_set(&p, &task.trajectory, rows, PHYSICS_EVERY)?,
        _ => campaign.set.clone(),
    };
    let repeat: usize = match std::env::var("REPEAT") {
        Ok(r) => r.parse()?,
        Err(_) => 1,
    };
    let mut mpc = Mpc::scheduled(set, settings)?;
    let start = task.trajectory.start(&p)?;
    let g = p.gravity(&Vector2::new(start[0], start[1]));
    let mut moves = String::new();
    let mut times = Vec::with_capacity(repeat * (n_steps + 1));
    let mut iterations = Vec::with_capacity(repeat * (n_steps + 1));
    for _ in 0..repeat {
        mpc.start_at_rest(&start, &[g[0], g[1]])?;
        let mut state = ArmState::at_rest(Vector2::new(start[0], start[1]));
        for k in 0..=n_steps {
            let y = [state.q[0], state.q[1]];
            let preview = table.preview_rows(0.0, TS, k as u64, np);
            let t0 = std::time::Instant::now();
            let (u, qp_iterations) = controller_step(&mut mpc, &y, &preview)?;
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            iterations.push(qp_iterations);
            moves.push_str(&format!("{:.17e} {:.17e}\n", u[0], u[1]));
            state = Integrator::default().advance(&p, &state, Vector2::new(u[0], u[1]), TS)?;
        }
    }
    if let Ok(path) = std::env::var("MOVES") {
        std::fs::write(path, moves)?;
    }
    times.sort_by(f64::total_cmp);
    let pick = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
    let total: u32 = iterations.iter().sum();
    println!(
        "{}, {kind}: {} samples, step median {:.3} ms, p99 {:.3} ms, QP iterations mean {:.2}, max {}",
        task.name,
        times.len(),
        pick(0.5),
        pick(0.99),
        f64::from(total) / iterations.len() as f64,
        iterations.iter().max().unwrap_or(&0)
    );
    Ok(())
}
