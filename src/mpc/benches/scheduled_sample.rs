//! Plain timing of one scheduled [`Mpc`] sample (estimator, LTV condensing, QP) with the
//! tracking tuning of the pipeline (Np = 100, Nu = 40, input disturbances, torque and
//! rate bounds: 80 variables, 320 rows) on a 3 × 3 grid of local models whose dynamics
//! differ (the arm's stiffness scaled per pose), while the previewed reference sweeps
//! across the grid so that the schedule changes at every sample.
//!
//! `cargo bench -p twolink-controller --bench scheduled_sample` prints the median and p99 of
//! the whole sample and how many samples recondensed. `SCHEDULED_SAMPLES=n` sets the
//! number of samples (default 400): on a loaded machine the CPU time per sample is the
//! difference of two runs' `perf stat -e task-clock` over the difference of samples.
//! `SCHEDULED_NP=n` sets the prediction horizon (default 100: the scaling in Np).
//! `SCHEDULED_MOVES=path` writes the applied inputs (one sample a line, `%.17e`) to
//! compare two builds' moves.

#[path = "../tests/common/mod.rs"]
mod common;

use common::{arm_continuous, zoh, Plant, TS};
use nalgebra::{DMatrix, DVector};
use std::f64::consts::FRAC_PI_2;
use std::time::Instant;
use twolink_controller::{DisturbanceModel, Mpc, MpcSettings};
use twolink_lti::model_set::{LocalModel, ModelSet};
use twolink_lti::StateSpaceModel;

/// The arm model with its stiffness (the lower-left block of Ac) scaled by `k`.
fn arm_with_stiffness(k: f64) -> StateSpaceModel {
    let (mut ac, bc) = arm_continuous();
    for r in 2..4 {
        for c in 0..2 {
            ac[(r, c)] *= k;
        }
    }
    let (a, b) = zoh(&ac, &bc, TS);
    let mut c = DMatrix::zeros(2, 4);
    c[(0, 0)] = 1.0;
    c[(1, 1)] = 1.0;
    let mut m = StateSpaceModel::new(TS, a, b, c, DMatrix::zeros(2, 2)).unwrap();
    m.inputs = vec!["tau1".into(), "tau2".into()];
    m.outputs = vec!["q1".into(), "q2".into()];
    m
}

fn model_set() -> ModelSet {
    let mut models = Vec::new();
    for (i, d1) in [-0.4, 0.0, 0.4].iter().enumerate() {
        for (j, d2) in [-0.5, 0.0, 0.5].iter().enumerate() {
            let mut m = arm_with_stiffness(0.7 + 0.1 * (3 * i + j) as f64);
            let q = vec![-FRAC_PI_2 + d1, *d2];
            m.u0 = DVector::from_vec(vec![100.0 * d1, 50.0 * d2]);
            m.y0 = DVector::from_column_slice(&q);
            models.push(LocalModel {
                q,
                tau: m.u0.iter().copied().collect(),
                state_offset: vec![d1 * 0.1, d2 * 0.1, 0.0, 0.0],
                fit_percent: vec![],
                model: m,
            });
        }
    }
    ModelSet::new(models, None).unwrap()
}

fn tracking_settings(model: &StateSpaceModel) -> MpcSettings {
    let mut s = MpcSettings::for_model(model);
    s.prediction_horizon = 100;
    s.control_horizon = 40;
    s.input_scale = vec![500.0, 200.0];
    s.output_scale = vec![0.5, 0.5];
    s.u_min = vec![-3000.0, -3000.0];
    s.u_max = vec![3000.0, 3000.0];
    s.du_min = vec![-250.0, -250.0];
    s.du_max = vec![250.0, 250.0];
    s.estimator.disturbance_model = DisturbanceModel::Input;
    s
}

/// Preview rows `r[k+1..k+Np]`: a slow ellipse through the grid.
fn preview(k: usize, np: usize) -> Vec<f64> {
    (1..=np)
        .flat_map(|i| {
            let t = (k + i) as f64 * TS;
            let w = 2.0 * std::f64::consts::PI * t / 10.0;
            [-FRAC_PI_2 + 0.35 * w.sin(), 0.45 * w.cos()]
        })
        .collect()
}

fn main() {
    let set = model_set();
    let mut settings = tracking_settings(&set.models[4].model);
    if let Some(np) = std::env::var("SCHEDULED_NP")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        settings.prediction_horizon = np;
    }
    let np = settings.prediction_horizon;
    let mut mpc = Mpc::scheduled(set.clone(), settings).unwrap();
    let mut plant = Plant::new(set.models[4].model.clone());
    let samples = std::env::var("SCHEDULED_SAMPLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(400);
    let mut times = Vec::with_capacity(samples);
    let mut moves = String::new();
    for k in 0..samples {
        let y = plant.output();
        let r = preview(k, np);
        let t0 = Instant::now();
        let step = mpc.step_with_preview(&y, &r).unwrap();
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        moves.push_str(&format!("{:.17e} {:.17e}\n", step.u[0], step.u[1]));
        plant.advance(&step.u);
    }
    if let Ok(path) = std::env::var("SCHEDULED_MOVES") {
        std::fs::write(&path, moves).expect("SCHEDULED_MOVES is a writable path");
    }
    times.sort_by(f64::total_cmp);
    let pick = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
    println!(
        "scheduled Mpc sample, Np = {np}, Nu = 40, 9 local models: median {:.3} ms, p99 {:.3} ms, \
         {} of {samples} samples recondensed ({} continued from the previous condensing)",
        pick(0.5),
        pick(0.99),
        mpc.recondensed_samples(),
        mpc.shifted_condensings()
    );
}
