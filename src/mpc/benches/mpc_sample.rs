//! Criterion benches of one MPC sample (`Mpc::step`: estimator + QP data + QP solve) on
//! the paper's QP (arm model, Np = 100, Nu = 5, torque, rate and soft output bounds:
//! 11 variables, 241 rows) with each solver, and the scaling in the prediction horizon
//! (Np = 100, 1,000, 10,000 with Nu = 5: `Mpc::new` and one sample).
//!
//! `cargo bench -p twolink-controller --bench mpc_sample` (the table in BENCHMARKS.md comes
//! from `benches/mpc/bench_mpc.py`, which records per-sample medians and p99).

#[path = "../tests/common/mod.rs"]
mod common;

use common::{arm_model, Plant};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::DVector;
use std::hint::black_box;
use twolink_controller::{Mpc, MpcSettings, QpSolver};

fn paper_settings(np: usize, solver: QpSolver) -> MpcSettings {
    let mut s = MpcSettings::for_model(&arm_model());
    s.prediction_horizon = np;
    s.control_horizon = 5;
    s.input_rate_weights = vec![1e-3, 2e-3];
    s.u_min = vec![-100.0, -700.0];
    s.u_max = vec![1250.0, 700.0];
    s.du_min = vec![-50.0, -20.0];
    s.du_max = vec![50.0, 20.0];
    s.y_max = vec![f64::INFINITY, 0.45];
    s.y_min = vec![-1.8, f64::NEG_INFINITY];
    s.qp_solver = solver;
    s
}

/// A controller 200 samples into the closed loop (soft bound active), and its plant.
fn warmed_up(np: usize, solver: QpSolver) -> (Mpc, Plant) {
    let model = arm_model();
    let mut mpc = Mpc::new(model.clone(), paper_settings(np, solver)).unwrap();
    let mut plant = Plant::new(model);
    plant.input_disturbance = DVector::from_vec(vec![30.0, 5.0]);
    for _ in 0..200 {
        let step = mpc.step(&plant.output(), &[-1.3, 0.5]).unwrap();
        plant.advance(&step.u);
    }
    (mpc, plant)
}

fn sample(c: &mut Criterion) {
    let mut group = c.benchmark_group("mpc_sample_paper_qp");
    for (name, solver) in [
        ("active_set", QpSolver::ActiveSet),
        ("clarabel", QpSolver::Clarabel),
    ] {
        let (mut mpc, mut plant) = warmed_up(100, solver);
        group.bench_function(name, |b| {
            b.iter(|| {
                let step = mpc.step(black_box(&plant.output()), &[-1.3, 0.5]).unwrap();
                plant.advance(&step.u);
            })
        });
    }
    group.finish();
}

fn horizon(c: &mut Criterion) {
    let mut group = c.benchmark_group("mpc_horizon");
    group.sample_size(10);
    for np in [100, 1_000, 10_000] {
        group.bench_with_input(BenchmarkId::new("init", np), &np, |b, &np| {
            b.iter(|| Mpc::new(arm_model(), paper_settings(np, QpSolver::ActiveSet)).unwrap())
        });
        let (mut mpc, mut plant) = warmed_up(np, QpSolver::ActiveSet);
        group.bench_with_input(BenchmarkId::new("sample", np), &np, |b, _| {
            b.iter(|| {
                let step = mpc.step(black_box(&plant.output()), &[-1.3, 0.5]).unwrap();
                plant.advance(&step.u);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, sample, horizon);
criterion_main!(benches);
