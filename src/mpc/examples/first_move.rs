//! JSON bridge to the MPC for tests and benchmarks in other languages.
//!
//! Reads a problem from the file given as the first argument (or stdin), writes JSON to
//! stdout:
//!
//! ```text
//! { "model": <model JSON (twolink-lti schema)>,
//!   "settings": { "prediction_horizon": 100, "control_horizon": 5,
//!                 "output_weights": [..], "input_weights": [..], "input_rate_weights": [..],
//!                 "u_min": [..], "u_max": [..], "du_min": [..], "du_max": [..],
//!                 "y_min": [..], "y_max": [..],      // null entries = unbounded
//!                 "ecr_weight": 1e5, "input_target": [..],
//!                 "qp_solver": "active_set" | "clarabel" },   // all optional
//!   "cases": [ { "x_filtered": [..], "u_last": [..], "reference": [..] } ],   // optional
//!   "closed_loop": { "steps": N, "reference": [..], "input_disturbance": [..] } } // optional
//! ```
//!
//! Output: `moves` (one per case: the first move computed from the given filtered
//! estimate), the estimator matrices, and for `closed_loop` a trajectory on the model
//! itself as plant with per-step timings (`step_time` is the whole `Mpc::step`,
//! `solve_time` the QP solve, `solver` the solver that produced the step), `init_time`
//! (seconds in `Mpc::new`) and `peak_rss_kib` (the process's high-water mark, Linux).

use nalgebra::DVector;
use serde_json::{json, Value};
use std::io::Read;
use std::time::Instant;
use twolink_controller::{Mpc, MpcSettings, MpcStep, QpSolver};
use twolink_lti::StateSpaceModel;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn vec_f64(v: &Value, what: &str, unbounded: f64) -> Res<Vec<f64>> {
    v.as_array()
        .ok_or_else(|| format!("`{what}` must be an array"))?
        .iter()
        .map(|x| {
            if x.is_null() {
                Ok(unbounded)
            } else {
                x.as_f64()
                    .ok_or_else(|| format!("`{what}` has a non-number").into())
            }
        })
        .collect()
}

fn matrix(m: &nalgebra::DMatrix<f64>) -> Value {
    json!((0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect::<Vec<_>>())
        .collect::<Vec<_>>())
}

fn step_json(s: &MpcStep) -> Value {
    json!({
        "u": s.u, "du": s.du, "status": s.status.to_string(), "iterations": s.iterations,
        "cost": if s.cost.is_finite() { json!(s.cost) } else { Value::Null },
        "slack": s.slack, "solve_time": s.solve_time, "x_filtered": s.x_filtered,
        "solver": format!("{:?}", s.solver),
    })
}

/// `VmHWM` of /proc/self/status in KiB (None off Linux).
fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() -> Res<()> {
    let mut text = String::new();
    match std::env::args().nth(1) {
        Some(path) => text = std::fs::read_to_string(path)?,
        None => {
            std::io::stdin().read_to_string(&mut text)?;
        }
    }
    let problem: Value = serde_json::from_str(&text)?;
    let model = StateSpaceModel::from_json_str(&problem["model"].to_string(), "problem.model")?;
    let mut s = MpcSettings::for_model(&model);
    let cfg = &problem["settings"];
    if let Some(v) = cfg["prediction_horizon"].as_u64() {
        s.prediction_horizon = v as usize;
    }
    if let Some(v) = cfg["control_horizon"].as_u64() {
        s.control_horizon = v as usize;
    }
    if let Some(v) = cfg["ecr_weight"].as_f64() {
        s.ecr_weight = v;
    }
    if !cfg["input_target"].is_null() {
        s.input_target = Some(vec_f64(&cfg["input_target"], "input_target", f64::NAN)?);
    }
    for (key, field, unb) in [
        ("output_weights", &mut s.output_weights, f64::NAN),
        ("input_weights", &mut s.input_weights, f64::NAN),
        ("input_rate_weights", &mut s.input_rate_weights, f64::NAN),
        ("u_min", &mut s.u_min, f64::NEG_INFINITY),
        ("u_max", &mut s.u_max, f64::INFINITY),
        ("du_min", &mut s.du_min, f64::NEG_INFINITY),
        ("du_max", &mut s.du_max, f64::INFINITY),
        ("y_min", &mut s.y_min, f64::NEG_INFINITY),
        ("y_max", &mut s.y_max, f64::INFINITY),
    ] {
        if !cfg[key].is_null() {
            *field = vec_f64(&cfg[key], key, unb)?;
        }
    }
    match cfg["qp_solver"].as_str() {
        None | Some("active_set") => s.qp_solver = QpSolver::ActiveSet,
        Some("clarabel") => s.qp_solver = QpSolver::Clarabel,
        Some(other) => return Err(format!("unknown qp_solver `{other}`").into()),
    }
    let t_init = Instant::now();
    let mut mpc = Mpc::new(model.clone(), s)?;
    let init_time = t_init.elapsed().as_secs_f64();

    let mut moves = Vec::new();
    if let Some(cases) = problem["cases"].as_array() {
        for c in cases {
            let x = vec_f64(&c["x_filtered"], "x_filtered", f64::NAN)?;
            let u = vec_f64(&c["u_last"], "u_last", f64::NAN)?;
            let r = vec_f64(&c["reference"], "reference", f64::NAN)?;
            moves.push(step_json(&mpc.compute_move(&x, &u, &r)?));
        }
    }

    let mut trajectory = Vec::new();
    let cl = &problem["closed_loop"];
    if !cl.is_null() {
        let steps = cl["steps"].as_u64().ok_or("closed_loop.steps")? as usize;
        let r = vec_f64(&cl["reference"], "closed_loop.reference", f64::NAN)?;
        let dist = if cl["input_disturbance"].is_null() {
            DVector::zeros(model.nu())
        } else {
            DVector::from_vec(vec_f64(
                &cl["input_disturbance"],
                "input_disturbance",
                f64::NAN,
            )?)
        };
        let mut x = DVector::zeros(model.nx());
        let mut u_last: Vec<f64> = mpc.state().u_last.clone();
        // The samples are kept as they are and turned into JSON after the loop: building
        // JSON between two steps put its allocations and cache misses into the next
        // step's timed window.
        let mut samples = Vec::with_capacity(steps);
        for _ in 0..steps {
            let y: Vec<f64> = (&model.c * &x + &model.y0).iter().copied().collect();
            let t0 = Instant::now();
            let st = mpc.step(&y, &r)?;
            let step_time = t0.elapsed().as_secs_f64();
            let du = DVector::from_column_slice(&st.u) + &dist - &model.u0;
            x = &model.a * &x + &model.b * du;
            let applied = st.u.clone();
            samples.push((st, step_time, std::mem::replace(&mut u_last, applied), y));
        }
        for (st, step_time, u_last, y) in &samples {
            let mut j = step_json(st);
            j["step_time"] = json!(step_time);
            j["u_last"] = json!(u_last);
            j["y"] = json!(y);
            trajectory.push(j);
        }
    }

    let k = mpc.estimator();
    let out = json!({
        "moves": moves,
        "trajectory": trajectory,
        "estimator": {
            "a": matrix(&k.a), "b": matrix(&k.b), "c": matrix(&k.c), "q": matrix(&k.q),
            "r": matrix(&k.r), "p": matrix(&k.p), "m": matrix(&k.m),
            "dare_iterations": k.dare_iterations,
            "dare_relative_residual": k.dare_relative_residual,
        },
        "hessian_regularization": mpc.hessian_regularization(),
        "qp_size": mpc.qp_size(),
        "init_time": init_time,
        "peak_rss_kib": peak_rss_kib(),
    });
    println!("{out}");
    Ok(())
}
