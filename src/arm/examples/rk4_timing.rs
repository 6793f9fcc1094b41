//! Timing of the plant's integrator for the C comparison in `benches/plant/bench_plant.py`
//! (`benches/plant/rk4.c` integrates the same ODE with the same RK4 and the same run).
//!
//! Run: 10 s, 1000 communication steps of 0.01 s (40 RK4 substeps each, the plant
//! FMU's RK4 default), torque τ = (150 sin 0.7t + 400, −60 cos 1.3t) held over each step,
//! from q = (−1.2, 0.4), q̇ = (0.8, −1.5), b = (10, 5). Prints the best wall time of
//! `REPEATS` runs (default 20) in seconds and the final state, as JSON.
//!
//! `cargo run --release -p twolink-arm --example rk4_timing [REPEATS]`

use std::hint::black_box;
use std::time::Instant;
use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmParams, ArmState, Integrator, Method};

fn run(p: &ArmParams, integrator: &Integrator) -> ArmState {
    let mut s = ArmState::new(Vector2::new(-1.2, 0.4), Vector2::new(0.8, -1.5));
    for k in 0..1000 {
        let t = k as f64 * 0.01;
        let tau = Vector2::new(150.0 * (0.7 * t).sin() + 400.0, -60.0 * (1.3 * t).cos());
        s = integrator
            .advance(black_box(p), &s, tau, 0.01)
            .expect("finite run");
    }
    s
}

fn main() {
    let repeats: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("REPEATS"))
        .unwrap_or(20);
    let p = ArmParams {
        b1: 10.0,
        b2: 5.0,
        ..ArmParams::default()
    };
    // RK4 at its default substep: the method rk4.c implements.
    let integrator = Integrator::with_method(Method::Rk4);
    let mut best = f64::INFINITY;
    let mut last = run(&p, &integrator);
    for _ in 0..repeats {
        let t0 = Instant::now();
        last = run(&p, &integrator);
        best = best.min(t0.elapsed().as_secs_f64());
    }
    let x = last.to_array();
    println!(
        "{{\"best_seconds\": {best:e}, \"final_state\": [{:.17e}, {:.17e}, {:.17e}, {:.17e}]}}",
        x[0], x[1], x[2], x[3]
    );
}
