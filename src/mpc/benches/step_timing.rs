//! Plain timing of `Mpc::step` (no criterion): the arm model of the tests, Np = 100,
//! Nu = 5, 2 inputs, 2 outputs, nx = 4 (+2 disturbance states), closed loop on the
//! model with a constant input disturbance, for increasingly constrained QPs.
//!
//! `cargo bench -p twolink-controller --bench step_timing` prints median and p99 per step.

#[path = "../tests/common/mod.rs"]
mod common;

use common::{arm_model, Plant};
use nalgebra::DVector;
use std::time::Instant;
use twolink_controller::{Mpc, MpcSettings};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let idx = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[idx]
}

fn run(label: &str, s: MpcSettings, steps: usize) {
    let model = arm_model();
    let mut mpc = Mpc::new(model.clone(), s).expect("settings");
    let (nvar, nrows) = mpc.qp_size();
    let mut plant = Plant::new(model);
    plant.input_disturbance = DVector::from_vec(vec![30.0, 5.0]);
    let mut step_t = Vec::with_capacity(steps);
    let mut solve_t = Vec::with_capacity(steps);
    let mut iters = Vec::with_capacity(steps);
    let mut failures = 0;
    for k in 0..steps {
        let r = if k < steps / 2 {
            [-1.3, 0.5]
        } else {
            [-1.75, 0.1]
        };
        let y = plant.output();
        let t0 = Instant::now();
        let st = mpc.step(&y, &r).expect("step");
        step_t.push(t0.elapsed().as_secs_f64() * 1e6);
        solve_t.push(st.solve_time * 1e6);
        iters.push(st.iterations as f64);
        failures += usize::from(!st.status.is_solved());
        plant.advance(&st.u);
    }
    for v in [&mut step_t, &mut solve_t, &mut iters] {
        v.sort_by(f64::total_cmp);
    }
    println!(
        "{label:<44} QP {nvar:>2} vars {nrows:>3} rows | step median {:>8.1} µs p99 {:>8.1} µs | \
         solve median {:>8.1} µs | iterations median {:>3} | failures {failures}",
        percentile(&step_t, 0.5),
        percentile(&step_t, 0.99),
        percentile(&solve_t, 0.5),
        percentile(&iters, 0.5),
    );
}

fn main() {
    let model = arm_model();
    let steps = 1000;
    let mut s = MpcSettings::for_model(&model);
    s.input_rate_weights = vec![1e-3, 2e-3];
    run("unconstrained", s.clone(), steps);
    s.u_min = vec![-100.0, -700.0];
    s.u_max = vec![1250.0, 700.0];
    s.du_min = vec![-50.0, -20.0];
    s.du_max = vec![50.0, 20.0];
    run("torque + rate bounds", s.clone(), steps);
    s.y_max = vec![f64::INFINITY, 0.45];
    s.y_min = vec![-1.8, f64::NEG_INFINITY];
    run("torque + rate + soft output bounds", s.clone(), steps);
    s.qp_tolerance = 1e-8;
    run("same, Clarabel default tolerance 1e-8", s, steps);
}
