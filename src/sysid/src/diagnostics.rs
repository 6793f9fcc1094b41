//! What the user is told about an identified model, and the input that holds an
//! integrating plant at rest.

use crate::data::Dataset;
use crate::options::POOR_FIT_PERCENT;
use crate::results::SplitRun;
use nalgebra::{DMatrix, DVector};
use twolink_lti::{EFFECT_STEPS, NO_EFFECT};

/// How close to z = 1 a pole of a model identified in `run` is an integrator: 1/N for N
/// estimation samples (such a mode does not decay over the record).
pub(crate) fn integrator_tolerance(run: &SplitRun) -> f64 {
    1.0 / (run.estimation.end - run.estimation.start).max(1) as f64
}

/// The constant input that holds an integrating plant at rest, from the estimation
/// samples of `run`: per output, an ARX regression of the output increments,
/// `Δy[k] = Σ_l θ_l (u[k−l] − ū) + Σ_l a_l Δy[k−l] + c` (l = 1..i, the run's horizon),
/// whose steady state `Δy = 0` under a constant input `ū + δ` gives `(Σ_l θ_l) δ = −c`;
/// solved over the outputs by least squares (minimum norm; an output that does not
/// integrate gives `Σ θ ≈ 0`, `c ≈ 0` and adds nothing). `ū` is the run's u0. `None`
/// when the regression is singular or no input moves the increments.
pub(crate) fn estimate_balancing_input(data: &Dataset, run: &SplitRun) -> Option<Vec<f64>> {
    let (m, l) = (data.nu(), data.ny());
    let lags = run.horizon.max(2);
    let est = run.estimation.clone();
    let u_ref: Vec<f64> = run.model.u0.iter().copied().collect();
    let n = data.len();
    let u = |k: usize, j: usize| data.u.as_slice()[j * n + k] - u_ref[j];
    let y = |k: usize, i: usize| data.y.as_slice()[i * n + k];
    let p = m * lags + lags + 1;
    if est.end - est.start <= lags + 1 + 2 * p {
        return None;
    }
    let mut steady = DMatrix::<f64>::zeros(l, m);
    let mut constant = DVector::<f64>::zeros(l);
    let mut row = vec![0.0; p];
    for i in 0..l {
        let mut gram = DMatrix::<f64>::zeros(p, p);
        let mut rhs = DVector::<f64>::zeros(p);
        for k in est.start + lags + 1..est.end {
            for lag in 1..=lags {
                for j in 0..m {
                    row[(lag - 1) * m + j] = u(k - lag, j);
                }
                row[m * lags + lag - 1] = y(k - lag, i) - y(k - lag - 1, i);
            }
            row[p - 1] = 1.0;
            let target = y(k, i) - y(k - 1, i);
            for a in 0..p {
                rhs[a] += row[a] * target;
                for b in a..p {
                    gram[(a, b)] += row[a] * row[b];
                }
            }
        }
        gram.fill_lower_triangle_with_upper_triangle();
        let svd = gram.svd(true, true);
        let cut = svd.singular_values.max() * 1e-12;
        let theta = svd.solve(&rhs, cut).ok()?;
        for lag in 0..lags {
            for j in 0..m {
                steady[(i, j)] += theta[lag * m + j];
            }
        }
        constant[i] = theta[p - 1];
    }
    let svd = steady.clone().svd(true, true);
    let largest: f64 = svd.singular_values.max();
    if !(largest > 0.0 && largest.is_finite()) {
        return None;
    }
    let delta = svd.solve(&(-constant), largest * 1e-9).ok()?;
    let u_bal: Vec<f64> = u_ref.iter().zip(delta.iter()).map(|(r, d)| r + d).collect();
    u_bal.iter().all(|v| v.is_finite()).then_some(u_bal)
}

/// What the user should be told about the model of `run`, and whether it integrates:
///
/// - an automatic order at the top of its search range (a larger horizon may find more);
/// - a poor fit: an output's validation fit below [`POOR_FIT_PERCENT`];
/// - an input with no measurable effect ([`NO_EFFECT`]): the MPC could not use it;
/// - the data look like an integrator: a pole within 1/N of z = 1 (N the estimation
///   samples; such a mode does not decay over the record), so the record's means are
///   no operating point (the MPC then starts from the measured output). [`crate::identify`]
///   then identifies again about the input that holds the plant
///   (`estimate_balancing_input`) and says so.
pub fn warnings(run: &SplitRun, outputs: &[String], inputs: &[String]) -> (Vec<String>, bool) {
    let mut warnings = Vec::new();
    let model = &run.model;
    if run.order.automatic && run.order.searched == Some(run.order.order) {
        warnings.push(format!(
            "the automatic order {n} is the top of the orders searched (1..={n}, horizon \
             {}): the plant may have more states; search further with a larger --max-order \
             or --horizon (and enough samples)",
            run.horizon,
            n = run.order.order
        ));
    }
    let poor: Vec<String> = run
        .validation_metrics
        .fit_percent
        .iter()
        .zip(outputs)
        // A NaN fit is poor too.
        .filter(|(f, _)| f.is_nan() || **f < POOR_FIT_PERCENT)
        .map(|(f, y)| format!("{y} {f:.1} %"))
        .collect();
    if !poor.is_empty() {
        warnings.push(format!(
            "poor fit: validation fit {} (below {POOR_FIT_PERCENT} %): the model misses part \
             of the plant's behaviour (too low an order, a nonlinear plant, noise, too short \
             or too weak an excitation)",
            poor.join(", ")
        ));
    }
    for (effect, u) in model.input_effect(EFFECT_STEPS).iter().zip(inputs) {
        if *effect < NO_EFFECT {
            warnings.push(format!(
                "input `{u}` has no measurable effect on the outputs (relative effect \
                 {effect:.1e}): nothing can be controlled with it; check the input column \
                 and the experiment"
            ));
        }
    }
    let samples = (run.estimation.end - run.estimation.start).max(1);
    let integrating = model.integrating_poles(integrator_tolerance(run));
    if !integrating.is_empty() {
        let poles: Vec<String> = integrating.iter().map(|z| format!("{:.9}", z.re)).collect();
        warnings.push(format!(
            "the data look like an integrator: pole(s) {} within 1/{samples} of z = 1 (such \
             a mode does not decay over the record); the record's means are no operating \
             point, so the MPC FMU starts from the measured output and its reference \
             defaults to the initial measurement",
            poles.join(", ")
        ));
    }
    (warnings, !integrating.is_empty())
}
