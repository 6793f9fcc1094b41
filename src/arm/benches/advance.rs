//! Cost of the plant FMU's inner loop: one `advance` of a 0.01 s communication step
//! with RK4 (40 substeps) and with the default DOP853 (1 substep), one of 0.05 s (the
//! closed loop's step) with DOP853 (5 substeps), and one evaluation of q̈.
//!
//! `cargo bench -p twolink-arm --bench advance`

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use twolink_arm::nalgebra::Vector2;
use twolink_arm::{ArmParams, ArmState, Integrator, Method};

fn bench(c: &mut Criterion) {
    let p = ArmParams {
        b1: 10.0,
        b2: 5.0,
        ..ArmParams::default()
    };
    let s = ArmState::new(Vector2::new(-1.2, 0.4), Vector2::new(0.8, -1.5));
    let tau = Vector2::new(150.0, -60.0);
    for (name, method, h) in [
        (
            "advance 0.01 s (RK4, default max_substep)",
            Method::Rk4,
            0.01,
        ),
        (
            "advance 0.01 s (DOP853, default max_substep)",
            Method::Dop853,
            0.01,
        ),
        (
            "advance 0.05 s (DOP853, default max_substep)",
            Method::Dop853,
            0.05,
        ),
    ] {
        let integrator = Integrator::with_method(method);
        c.bench_function(name, |b| {
            b.iter(|| {
                integrator.advance(black_box(&p), black_box(&s), black_box(tau), black_box(h))
            })
        });
    }
    c.bench_function("acceleration", |b| {
        b.iter(|| p.acceleration(black_box(&s.q), black_box(&s.dq), black_box(&tau)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
