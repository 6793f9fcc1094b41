//! Subspace identification of discrete linear state-space models (N4SID family), with
//! the weightings MATLAB's `n4sid` offers (MOESP, CVA, N4SID's unit weighting and SSARX),
//! from uniformly sampled input/output traces.
//!
//! The identified model is, in the convention of [`twolink_lti`],
//!
//! ```text
//! x[k+1] = A x[k] + B (u[k] − u0)
//! y[k]   = C x[k] + D (u[k] − u0) + y0
//! ```
//!
//! with `u0` the input means removed from the estimation data and `y0` the output means
//! plus the output offset estimated with B (the model's output at u = u0 at rest).
//!
//! # Pipeline
//!
//! 1. **Decompose** ([`decompose`]): the R factor of the block-Hankel matrix of the
//!    estimation data, streamed so memory is O((2i(m+l))²) whatever N (see
//!    [`subspace`] for the Gram/Cholesky vs. QR choice), and the SVD of the weighted
//!    projection (small: i·l rows). The singular values are returned for inspection.
//! 2. **Realise** ([`realise`]) an order n: Γᵢ = W₁⁻¹U₁S₁^½, A and C by shift invariance,
//!    then B, D (D = 0 unless [`Options::estimate_d`]) and x0 by linear least squares on
//!    the *simulation* error ([`estimate`]), as SLICOT IB01CD does after MOESP. Optionally
//!    the Kalman gain K and the innovation covariance ([`kalman`]).
//! 3. **Evaluate** with MATLAB's measures on estimation and validation data
//!    ([`ModelMetrics`]): per-output fit `100 (1 − ‖y − ŷ‖/‖y − ȳ‖)` of the pure simulation
//!    with the initial state estimated by least squares on that data, MSE, FPE =
//!    det(EᵀE/N)(1 + d/N)/(1 − d/N), AIC = N ln det(EᵀE/N) + N·l(ln 2π + 1) + 2d and
//!    BIC = N ln det(EᵀE/N) + N·l(ln 2π + 1) + d ln N. `d` is counted by
//!    [`parameter_count`]: n² + n·m + l·n (+ l·m with D, + n·l with K), MATLAB's count
//!    for a free parametrisation; x0 is not counted.
//!
//! [`identify`] runs all of it for a [`Split`] and, by default, also for the other split
//! so a report can show both (the paper validates on data it also estimated on).
//!
//! # Automatic choices
//!
//! * **Horizon** ([`Horizon::Auto`], [`auto_horizon`]): `i = max(10, 2⌈(n_max + 1)/l⌉)`
//!   where n_max is the requested order (or [`AUTO_ORDER_MAX`]): twice the minimum
//!   `i` that lets A be estimated from Γ (n ≤ (i−1)l) so the noise is averaged over
//!   several block rows, and at least 10 (MATLAB's and SLICOT's typical value for
//!   mechanical systems sampled ~20× faster than their modes). Then `i` is reduced, if
//!   necessary, until the Hankel matrix has at least 10·q columns (q = 2i(m+l)) so that
//!   the covariance estimates in L are averaged over many samples.
//! * **Order** ([`OrderSelection::Auto`], [`choose_order`]): the largest gap in the
//!   singular values on a log scale, `n = argmax_k log10(σ_k/σ_{k+1})` over
//!   `1 ≤ k ≤ n_max` — the "knee" a user looks for in MATLAB's order plot — but among
//!   gaps within a factor 2 (0.3 decades) of the largest, the largest order is taken,
//!   because a dominant mode pair often shows a gap at k = 2 as large as the true one
//!   at k = 4 and under-modelling costs far more fit than one spurious state. n_max is
//!   the given bound, else every order the horizon supports, `(i − 1)·l` (22 for two
//!   outputs at i = 12: a 2 × 2 plant with dead times of order 14 is found).
//! * **Warnings** ([`warnings`], [`Identified::warnings`], also in the provenance and the
//!   report): an automatic order at the top of its search, a validation fit below
//!   [`POOR_FIT_PERCENT`], an input with no measurable effect, data that look like an
//!   integrator. For an integrator the record's input means are not the input that
//!   holds the plant (the output ramps about them, which only a second integrating
//!   state explains): the model is identified again about the balancing input estimated
//!   from the output increments.
//!
//! # Example
//!
//! ```
//! use nalgebra::DMatrix;
//! use twolink_sysid::{identify, Dataset, MeanRemoval, Options, OrderSelection};
//! // A first-order system y[k] = x[k], x[k+1] = 0.9 x[k] + u[k], under a square wave.
//! let n = 600;
//! let u = DMatrix::from_fn(n, 1, |k, _| if (k / 7) % 3 == 0 { 1.0 } else { -0.5 });
//! let mut y = DMatrix::zeros(n, 1);
//! let mut x = 0.0;
//! for k in 0..n {
//!     y[(k, 0)] = x;
//!     x = 0.9 * x + u[(k, 0)];
//! }
//! let data = Dataset::new(0.1, vec!["u".into()], vec!["y".into()], u, y).unwrap();
//! // Exact data: no offsets to remove (a sample mean is not an equilibrium of the system).
//! let opts = Options {
//!     order: OrderSelection::Fixed(1),
//!     means: MeanRemoval::None,
//!     ..Options::default()
//! };
//! let id = identify(&data, &opts).unwrap();
//! assert!((id.model.a[(0, 0)] - 0.9).abs() < 1e-8);
//! assert!(id.run.validation_metrics.fit_percent[0] > 99.9);
//! ```

mod csv_read;
pub mod data;
mod diagnostics;
mod error;
pub mod estimate;
pub mod kalman;
pub mod linalg;
mod options;
mod order;
mod results;
pub mod subspace;

pub use csv_read::{CSV_LINE_MAX_BYTES, VALUE_MAX_ABS};
pub use data::Dataset;
pub use diagnostics::warnings;
use diagnostics::{estimate_balancing_input, integrator_tolerance};
pub use error::SysidError;
pub use estimate::parameter_count;
pub use options::{
    Factorisation, Horizon, MeanRemoval, Method, Options, OrderSelection, Split, AUTO_ORDER_MAX,
    POOR_FIT_PERCENT,
};
pub use order::{auto_horizon, choose_order, OrderChoice};
pub use results::{Identified, SplitRun};
use subspace::GramCache;
pub use subspace::{Decomposition, FactorisationUsed};
pub use twolink_lti::{FileMetrics, ModelMetrics, StateSpaceModel, EFFECT_STEPS, NO_EFFECT};

use data::{column_means, Segment};
use nalgebra::{DMatrix, DVector};
use std::ops::Range;

/// The offsets removed: the means `means` asks for, the input's replaced by
/// `input_offset` when given (the balancing input of an integrating plant).
fn offsets(
    data: &Dataset,
    est: &Range<usize>,
    means: MeanRemoval,
    input_offset: Option<&[f64]>,
) -> (Vec<f64>, Vec<f64>) {
    let (u0, y0) = match means {
        MeanRemoval::Record => (
            column_means(&data.u, 0..data.len()),
            column_means(&data.y, 0..data.len()),
        ),
        MeanRemoval::Estimation => (
            column_means(&data.u, est.clone()),
            column_means(&data.y, est.clone()),
        ),
        MeanRemoval::None => (vec![0.0; data.nu()], vec![0.0; data.ny()]),
    };
    (input_offset.map_or(u0, <[f64]>::to_vec), y0)
}

fn check_range(data: &Dataset, r: &Range<usize>) -> Result<(), SysidError> {
    if r.start >= r.end || r.end > data.len() {
        return Err(SysidError::InvalidOption(format!(
            "sample range {}..{} is empty or outside the {} samples",
            r.start,
            r.end,
            data.len()
        )));
    }
    Ok(())
}

fn check_signals(data: &Dataset, r: &Range<usize>, what: &str) -> Result<(), SysidError> {
    let n = data.len();
    let spread = |m: &DMatrix<f64>, j: usize| {
        let s = &m.as_slice()[j * n + r.start..j * n + r.end];
        let (lo, hi) = data::min_max(s);
        (
            s[0],
            hi - lo <= 1e-12 * lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE),
        )
    };
    if what == "estimation" {
        for (j, name) in data.inputs.iter().enumerate() {
            let (v, constant) = spread(&data.u, j);
            if constant {
                return Err(SysidError::ConstantInput {
                    column: name.clone(),
                    value: v,
                });
            }
        }
    }
    for (j, name) in data.outputs.iter().enumerate() {
        let (v, constant) = spread(&data.y, j);
        if constant {
            return Err(SysidError::ConstantOutput {
                column: name.clone(),
                value: v,
                what: what.into(),
            });
        }
    }
    Ok(())
}

/// Phase 1 on the samples `estimation` of `data`: offsets, horizon, R factor (of the
/// Hankel matrix with its rows centred, see [`subspace`]), SVD.
/// Checks that the inputs vary and are persistently exciting of order i.
pub fn decompose(
    data: &Dataset,
    estimation: Range<usize>,
    options: &Options,
) -> Result<(Decomposition, Vec<f64>, Vec<f64>), SysidError> {
    decompose_rows(data, estimation, options, true, &GramCache::default(), None)
}

/// [`decompose`], with the Hankel rows centred or not; `grams` is shared by calls on the
/// same data, samples and options (the Gram pass is then done once).
fn decompose_rows(
    data: &Dataset,
    estimation: Range<usize>,
    options: &Options,
    centre: bool,
    grams: &GramCache,
    input_offset: Option<&[f64]>,
) -> Result<(Decomposition, Vec<f64>, Vec<f64>), SysidError> {
    check_range(data, &estimation)?;
    check_signals(data, &estimation, "estimation")?;
    let (m, l) = (data.nu(), data.ny());
    let ne = estimation.end - estimation.start;
    let n_max = match options.order {
        OrderSelection::Fixed(n) => n,
        OrderSelection::Auto { max } => max.unwrap_or(AUTO_ORDER_MAX),
    };
    if n_max == 0 {
        return Err(SysidError::InvalidOption("the order must be ≥ 1".into()));
    }
    let i = match options.horizon {
        Horizon::Fixed(i) => i,
        Horizon::Auto => auto_horizon(n_max, m, l, ne),
    };
    if i < 2 {
        return Err(SysidError::InvalidOption(format!(
            "horizon {i} must be ≥ 2"
        )));
    }
    let q = 2 * i * (m + l);
    let needed = q + 2 * i - 1;
    if ne < needed {
        return Err(SysidError::TooFewSamples {
            what: format!(
                "{} (estimation samples {}..{})",
                data.source, estimation.start, estimation.end
            ),
            samples: ne,
            horizon: i,
            needed,
        });
    }
    let (u0, y0) = offsets(data, &estimation, options.means, input_offset);
    let seg = Segment::new(data, estimation, &u0, &y0);
    let dec = Decomposition::compute(
        &seg,
        i,
        options.method,
        options.factorisation,
        centre,
        grams,
    )?;
    if m > 0 {
        let (ratio, k) = dec.input_excitation();
        if ratio < 1e-7 {
            return Err(SysidError::NotExciting {
                order: i,
                horizon: i,
                column: data.inputs[k % m].clone(),
                lag: k / m,
                ratio,
            });
        }
    }
    Ok((dec, u0, y0))
}

/// Phase 2: realise `order` from a decomposition of `data[estimation]` whose offsets are
/// `u0`, `y0`. Returns the model (x0 = the estimated initial state of the estimation
/// data; no metrics) and whether stability was enforced.
pub fn realise(
    dec: &Decomposition,
    data: &Dataset,
    estimation: Range<usize>,
    (u0, y0): (&[f64], &[f64]),
    order: usize,
    options: &Options,
) -> Result<(StateSpaceModel, bool), SysidError> {
    if order == 0 || order > dec.max_order() {
        return Err(SysidError::OrderOutOfRange {
            order,
            horizon: dec.horizon,
            outputs: dec.ny,
            max: dec.max_order(),
        });
    }
    let gamma = dec.observability(order);
    let (a, c, stabilised) = match &dec.ssarx_theta {
        None => subspace::a_c_from_gamma(&gamma, dec.ny, options.enforce_stability),
        Some(theta) => {
            // SSARX: Γ̃ is the predictor's; A and C come from the state sequence.
            let (a, c) = subspace::ssarx_a_c(dec, &gamma, theta);
            let (a, s) = subspace::stabilise(a, options.enforce_stability);
            (a, c, s)
        }
    };
    let seg = Segment::new(data, estimation, u0, y0);
    let (b, d, x0, offset) = estimate::estimate_b_d_x0(&a, &c, &seg, options.estimate_d)?;
    let mut model = StateSpaceModel::new(data.ts, a, b, c, d)?;
    model.u0 = DVector::from_column_slice(u0);
    // The removed means plus the estimated offset: the model's output at u = u0, x = 0.
    model.y0 = DVector::from_column_slice(y0) + offset;
    model.inputs = data.inputs.clone();
    model.outputs = data.outputs.clone();
    let (input_span, output_span) = seg.spans();
    model.input_span = input_span;
    model.output_span = output_span;
    model.x0 = Some(x0);
    if options.estimate_k {
        let (k, cov) = kalman::innovation_model(dec, &model.a, &model.b, &model.c, &model.d)?;
        model.k = Some(k);
        model.noise_cov = Some(cov);
    }
    Ok((model, stabilised))
}

/// Decompose, choose the order, realise and evaluate on one split.
///
/// Done twice, with the Hankel rows centred and without (see [`subspace`]: centring
/// makes data whose removed means are not an equilibrium exact, but takes signal from a
/// mode that is nearly constant over the horizon); the run whose model simulates the
/// estimation data with the smaller MSE is kept (`SplitRun::rows_centred` says which).
/// The two share one pass over the data for the Gram matrix (`subspace::GramCache`) and
/// run on two threads.
pub fn run_split(data: &Dataset, split: Split, options: &Options) -> Result<SplitRun, SysidError> {
    run_split_with(data, split, options, None)
}

/// [`run_split`] with the input offset u0 given instead of the inputs' means.
fn run_split_with(
    data: &Dataset,
    split: Split,
    options: &Options,
    input_offset: Option<&[f64]>,
) -> Result<SplitRun, SysidError> {
    let start = std::time::Instant::now();
    let (est, val) = split.ranges(data.len())?;
    check_range(data, &val)?;
    let grams = GramCache::default();
    // The two candidates are independent computations on shared, read-only data: run on
    // two threads (the machine's two cores), each does exactly the arithmetic it would do
    // alone, so the result does not depend on scheduling. The Gram pass is done once by
    // whichever thread needs it first (the other waits for it, `GramCache`).
    let (centred, plain) = std::thread::scope(|scope| {
        let plain =
            scope.spawn(|| realise_candidate(data, &est, options, false, &grams, input_offset));
        let centred = realise_candidate(data, &est, options, true, &grams, input_offset);
        (centred, plain.join())
    });
    let plain = plain.unwrap_or_else(|panic| std::panic::resume_unwind(panic));
    let c = match (centred, plain) {
        (Ok(c), Ok(p)) => {
            if p.estimation_metrics.mse < c.estimation_metrics.mse {
                p
            } else {
                c
            }
        }
        (Ok(c), Err(_)) => c,
        (Err(_), Ok(p)) => p,
        (Err(e), Err(_)) => return Err(e),
    };
    let model = c.model;
    // The model's own offsets (y0 includes the estimated output offset) for its metrics.
    let (u0, y0): (Vec<f64>, Vec<f64>) = (
        model.u0.iter().copied().collect(),
        model.y0.iter().copied().collect(),
    );
    let flat = estimate::Flat::new(&model.a, &model.b, &model.c, &model.d);
    check_signals(data, &val, "validation")?;
    let val_seg = Segment::new(data, val.clone(), &u0, &y0);
    let x0v = estimate::estimate_x0(&flat, &val_seg)?;
    let x0v_s: Vec<f64> = x0v.iter().copied().collect();
    let (val_m, sim) = estimate::metrics(
        &flat,
        &val_seg,
        &x0v_s,
        c.estimation_metrics.n_parameters,
        format!("validation samples {}..{}", val.start, val.end),
        (true, true), // kept for the plot; the candidates' threads have ended
    );
    let dec = c.decomposition;
    Ok(SplitRun {
        split,
        estimation: est,
        validation: val,
        horizon: dec.horizon,
        method: dec.method,
        factorisation: dec.factorisation,
        gram_pivot_ratio: dec.gram_pivot_ratio,
        rows_centred: dec.rows_centred,
        singular_values: dec.singular_values().to_vec(),
        order: c.order,
        stabilised: c.stabilised,
        model,
        estimation_metrics: c.estimation_metrics,
        validation_metrics: val_m,
        validation_x0: x0v,
        validation_simulated: sim.unwrap_or_else(|| DMatrix::zeros(0, 0)),
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// One of the two realisations [`run_split`] chooses from, with its estimation metrics.
struct Candidate {
    decomposition: Decomposition,
    order: OrderChoice,
    model: StateSpaceModel,
    stabilised: bool,
    estimation_metrics: ModelMetrics,
}

/// Decompose (Hankel rows centred or not), choose the order, realise, and simulate the
/// estimation samples.
fn realise_candidate(
    data: &Dataset,
    est: &Range<usize>,
    options: &Options,
    centre: bool,
    grams: &GramCache,
    input_offset: Option<&[f64]>,
) -> Result<Candidate, SysidError> {
    let (dec, u0, y0) = decompose_rows(data, est.clone(), options, centre, grams, input_offset)?;
    let order = match options.order {
        OrderSelection::Fixed(n) => OrderChoice {
            order: n,
            automatic: false,
            reason: "given".into(),
            searched: None,
        },
        OrderSelection::Auto { max } => choose_order(
            dec.singular_values(),
            max.unwrap_or(usize::MAX).min(dec.max_order()),
        ),
    };
    let (model, stabilised) = realise(&dec, data, est.clone(), (&u0, &y0), order.order, options)?;
    let (u0, y0): (Vec<f64>, Vec<f64>) = (
        model.u0.iter().copied().collect(),
        model.y0.iter().copied().collect(),
    );
    let flat = estimate::Flat::new(&model.a, &model.b, &model.c, &model.d);
    let dpar = parameter_count(
        model.nx(),
        model.nu(),
        model.ny(),
        options.estimate_d,
        options.estimate_k,
    );
    let est_seg = Segment::new(data, est.clone(), &u0, &y0);
    let x0e: Vec<f64> = model
        .x0
        .as_ref()
        .map(|v| v.iter().copied().collect())
        .unwrap_or_default();
    let (estimation_metrics, _) = estimate::metrics(
        &flat,
        &est_seg,
        &x0e,
        dpar,
        format!("estimation samples {}..{}", est.start, est.end),
        (false, false), // one candidate per core already
    );
    Ok(Candidate {
        decomposition: dec,
        order,
        model,
        stabilised,
        estimation_metrics,
    })
}

/// Identify a model from `data` with `options`: the run of `options.split` gives the
/// model (metrics and provenance filled in); with `compare_splits`, the counterpart split
/// is run too for the report.
pub fn identify(data: &Dataset, options: &Options) -> Result<Identified, SysidError> {
    // The comparison split is independent of the main one: run alongside it (each run is
    // the same arithmetic on its own thread, so the results do not depend on scheduling).
    let (run, other) = std::thread::scope(|scope| {
        let other = options
            .compare_splits
            .then(|| scope.spawn(|| run_split(data, options.split.counterpart(), options)));
        let run = run_split(data, options.split, options);
        let other = other.map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
        (run, other)
    });
    let mut run = run?;
    let mut other = other;
    // Integrating data: the record's input means leave the integrator drifting (a ramp
    // the model can only explain with an extra integrating state, and an MPC then has no
    // detectable estimator). Identify again with the input that holds the plant.
    let mut balancing_input = None;
    if !run
        .model
        .integrating_poles(integrator_tolerance(&run))
        .is_empty()
    {
        if let Some(u_bal) = estimate_balancing_input(data, &run) {
            let (again, again_other) = std::thread::scope(|scope| {
                let other = options.compare_splits.then(|| {
                    scope.spawn(|| {
                        run_split_with(data, options.split.counterpart(), options, Some(&u_bal))
                    })
                });
                let again = run_split_with(data, options.split, options, Some(&u_bal));
                let other =
                    other.map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
                (again, other)
            });
            // Kept when it fits the validation data about as well (every output within
            // one point of fit): it is the structurally right model, usually of lower
            // order, but a slow stable mode read as an integrator must not lose its fit.
            if let Ok(again) = again {
                let as_good = again
                    .validation_metrics
                    .fit_percent
                    .iter()
                    .zip(&run.validation_metrics.fit_percent)
                    .all(|(a, b)| *a >= b - 1.0);
                if as_good {
                    run = again;
                    other = again_other;
                    balancing_input = Some(u_bal);
                }
            }
        }
    }
    let (other, other_error) = match other {
        Some(Ok(r)) => (Some(r), None),
        Some(Err(e)) => (None, Some(e.to_string())),
        None => (None, None),
    };
    let (mut warnings, integrating) =
        warnings(&run, data.outputs.as_slice(), data.inputs.as_slice());
    if let Some(u_bal) = &balancing_input {
        warnings.push(format!(
            "the input that holds the plant was estimated from the output increments, u0 = \
             [{}], and the model identified about it (the record's input means would leave \
             the integrator drifting)",
            u_bal
                .iter()
                .map(|v| format!("{v:.6e}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let mut model = run.model.clone();
    model.metrics = Some(FileMetrics {
        estimation: Some(run.estimation_metrics.clone()),
        validation: Some(run.validation_metrics.clone()),
    });
    model.provenance = Some(serde_json::json!({
        "tool": "twolink identify",
        "data": data.source,
        "method": run.method,
        "horizon": run.horizon,
        "order": run.order,
        "split": run.split.to_string(),
        "estimation_samples": [run.estimation.start, run.estimation.end],
        "validation_samples": [run.validation.start, run.validation.end],
        "means_removed": options.means,
        "d_estimated": options.estimate_d,
        "stability_enforced": run.stabilised,
        "factorisation": run.factorisation,
        "hankel_rows_centred": run.rows_centred,
        "singular_values": run.singular_values,
        "integrating": integrating,
        "balancing_input_estimated": balancing_input.is_some(),
        "warnings": warnings,
    }));
    Ok(Identified {
        model,
        run,
        other,
        other_error,
        warnings,
        options: options.clone(),
        source: data.source.clone(),
        inputs: data.inputs.clone(),
        outputs: data.outputs.clone(),
        ts: data.ts,
        samples: data.len(),
    })
}
