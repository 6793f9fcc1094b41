//! Accuracy and cost of the plant's integration methods, the measurement behind
//! [`twolink_arm::DOP853_MAX_SUBSTEP`] and [`twolink_arm::RK4_MAX_SUBSTEP`].
//!
//! For each method and largest substep, and each communication step h of 0.001–0.1 s,
//! over 10 s:
//! - multisine: the reference run ([`twolink_arm::reference_run`]) from the hanging pose,
//!   max |Δq| on the grid against RK4 at 2.5e-6 s (≈ 1e-15 rad from the true ZOH solution,
//!   by RK4's h⁴ scaling of the measured 1.3e-11 rad at 2.5e-4 s);
//! - free swing: released at rest from (−π/4, π/3), no torque and no damping, the max
//!   relative energy drift |E − E0| / |E0| on the grid, and max |Δq| against the same
//!   kind of reference;
//! - the CPU time of one `advance` of 0.05 s (the closed loop's step), best of 5 runs.
//!
//! `cargo run --release -p twolink-arm --example integrator_accuracy`

use std::hint::black_box;
use std::time::Instant;

use twolink_arm::nalgebra::Vector2;
use twolink_arm::reference_run::{multisine_torque, simulate_zoh};
use twolink_arm::{ArmParams, ArmState, Integrator, Method};

const T_END: f64 = 10.0;
const STEPS: [f64; 4] = [0.001, 0.01, 0.05, 0.1];

fn max_dq(a: &[ArmState], b: &[ArmState]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x.q - y.q).abs().max())
        .fold(0.0, f64::max)
}

fn run(i: &Integrator, p: &ArmParams, x0: &ArmState, h: f64, free: bool) -> Vec<ArmState> {
    let n = (T_END / h).round() as usize;
    simulate_zoh(i, p, x0, h, n, |t| {
        if free {
            Vector2::zeros()
        } else {
            multisine_torque(p, t)
        }
    })
    .expect("finite run")
}

fn drift(p: &ArmParams, x: &[ArmState]) -> f64 {
    let e0 = p.total_energy(&x[0].q, &x[0].dq);
    x.iter()
        .map(|s| (p.total_energy(&s.q, &s.dq) - e0).abs() / e0.abs())
        .fold(0.0, f64::max)
}

fn micros_per_step(i: &Integrator) -> f64 {
    let p = ArmParams {
        b1: 200.0,
        b2: 100.0,
        ..ArmParams::default()
    };
    let s = ArmState::new(Vector2::new(-1.2, 0.4), Vector2::new(0.8, -1.5));
    let tau = Vector2::new(400.0, -60.0);
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t0 = Instant::now();
        for _ in 0..2000 {
            black_box(i.advance(black_box(&p), black_box(&s), tau, 0.05).unwrap());
        }
        best = best.min(t0.elapsed().as_secs_f64() / 2000.0);
    }
    best * 1e6
}

fn main() {
    let p = ArmParams::default();
    let hanging = ArmState::hanging();
    let swing = ArmState::at_rest(Vector2::new(
        -std::f64::consts::FRAC_PI_4,
        1.0471975511965976,
    ));
    let reference = Integrator::new(Method::Rk4, 2.5e-6).unwrap();
    let refs: Vec<_> = STEPS
        .iter()
        .map(|&h| {
            (
                run(&reference, &p, &hanging, h, false),
                run(&reference, &p, &swing, h, true),
            )
        })
        .collect();
    println!("| method | max substep (s) | q̈ evaluations per 0.05 s | µs per 0.05 s step | multisine max |Δq| (rad), h = 0.001 / 0.01 / 0.05 / 0.1 s | free swing max |Δq| (rad) | free swing max |ΔE|/|E0| |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    let cases = [
        (Method::Rk4, 2.5e-4),
        (Method::Rk4, 1e-3),
        (Method::Dop853, 2.5e-3),
        (Method::Dop853, 5e-3),
        (Method::Dop853, 1e-2),
        (Method::Dop853, 1.25e-2),
        (Method::Dop853, 2.5e-2),
        (Method::Dop853, 5e-2),
    ];
    for (method, substep) in cases {
        let i = Integrator::new(method, substep).unwrap();
        let (mut ms, mut fs, mut de) = (Vec::new(), 0.0_f64, 0.0_f64);
        for (&h, (r_ms, r_fs)) in STEPS.iter().zip(&refs) {
            ms.push(format!(
                "{:.1e}",
                max_dq(&run(&i, &p, &hanging, h, false), r_ms)
            ));
            let x = run(&i, &p, &swing, h, true);
            fs = fs.max(max_dq(&x, r_fs));
            de = de.max(drift(&p, &x));
        }
        let evals = (0.05 / substep).round().max(1.0) as u32 * method.evaluations_per_substep();
        println!(
            "| {method:?} | {substep:e} | {evals} | {:.2} | {} | {fs:.1e} | {de:.1e} |",
            micros_per_step(&i),
            ms.join(" / ")
        );
    }
}
