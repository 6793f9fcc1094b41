//! Identification of known 2-input 2-output systems of order 1, 2 and 4 (seeded), with
//! and without noise. Assertions are on similarity-invariant quantities: the eigenvalues
//! of A, the Markov parameters D, CB, CAB, CA²B, … and the simulation fit on held-out data.

use nalgebra::{Complex, DMatrix};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use twolink_sysid::{
    identify, Dataset, Factorisation, Horizon, MeanRemoval, Method, Options, OrderSelection, Split,
    StateSpaceModel,
};

/// Standard normal by Box–Muller (keeps the test independent of rand_distr).
fn randn(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// A true system with given eigenvalues (real, or (re, im) pairs), hidden behind a
/// random similarity transform, with random B and C.
fn true_system(eigs: &[(f64, f64)], seed: u64) -> StateSpaceModel {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n: usize = eigs
        .iter()
        .map(|&(_, im)| if im == 0.0 { 1 } else { 2 })
        .sum();
    let mut a = DMatrix::zeros(n, n);
    let mut k = 0;
    for &(re, im) in eigs {
        if im == 0.0 {
            a[(k, k)] = re;
            k += 1;
        } else {
            a[(k, k)] = re;
            a[(k, k + 1)] = im;
            a[(k + 1, k)] = -im;
            a[(k + 1, k + 1)] = re;
            k += 2;
        }
    }
    let t = DMatrix::from_fn(n, n, |i, j| {
        randn(&mut rng) * 0.3 + if i == j { 1.0 } else { 0.0 }
    });
    let ti = t.clone().try_inverse().unwrap();
    let a = &t * a * &ti;
    let b = &t * DMatrix::from_fn(n, 2, |_, _| randn(&mut rng));
    let c = DMatrix::from_fn(2, n, |_, _| randn(&mut rng)) * &ti;
    StateSpaceModel::new(0.1, a, b, c, DMatrix::zeros(2, 2)).unwrap()
}

/// White Gaussian inputs (plus offsets), the system's response from a random initial
/// state, and output noise of standard deviation `noise` times the output's.
///
/// With `noise > 0`, offsets are added to u and y (so mean removal is exercised); the
/// noise-free data are zero-mean trajectories of the true system, because removing a
/// sample mean from an exact trajectory leaves data that no linear model reproduces
/// exactly (ȳ ≠ G(1)ū for a finite record).
fn simulate(sys: &StateSpaceModel, n: usize, noise: f64, seed: u64) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let off = if noise > 0.0 { 1.0 } else { 0.0 };
    let u = DMatrix::from_fn(n, 2, |_, j| randn(&mut rng) + off * [3.0, -1.0][j]);
    let x0 = nalgebra::DVector::from_fn(sys.nx(), |_, _| randn(&mut rng));
    let mut y = sys.simulate(&u, Some(&x0));
    for j in 0..2 {
        let col = y.column(j);
        let mean = col.mean();
        let sd = (col.map(|v| (v - mean).powi(2)).sum() / n as f64).sqrt();
        for k in 0..n {
            y[(k, j)] += off * 5.0 * (j as f64 + 1.0) + noise * sd * randn(&mut rng);
        }
    }
    Dataset::new(
        sys.ts,
        vec!["u1".into(), "u2".into()],
        vec!["y1".into(), "y2".into()],
        u,
        y,
    )
    .unwrap()
}

/// Largest distance between the true eigenvalues and their nearest identified ones
/// (greedy one-to-one matching).
fn eig_error(truth: &StateSpaceModel, model: &StateSpaceModel) -> f64 {
    let et: Vec<Complex<f64>> = truth.a.complex_eigenvalues().iter().copied().collect();
    let mut em: Vec<Complex<f64>> = model.a.complex_eigenvalues().iter().copied().collect();
    assert_eq!(et.len(), em.len());
    let mut worst: f64 = 0.0;
    for z in et {
        let (k, d) = em
            .iter()
            .enumerate()
            .map(|(k, w)| (k, (w - z).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        worst = worst.max(d);
        em.remove(k);
    }
    worst
}

/// Markov parameters D, CB, CAB, …, CA^(count−2)B stacked.
fn markov(m: &StateSpaceModel, count: usize) -> Vec<DMatrix<f64>> {
    let mut out = vec![m.d.clone()];
    let mut ak_b = m.b.clone();
    for _ in 1..count {
        out.push(&m.c * &ak_b);
        ak_b = &m.a * ak_b;
    }
    out
}

/// max_k ‖G_k − Ĝ_k‖ / max_k ‖G_k‖ over the first `count` Markov parameters.
fn markov_error(truth: &StateSpaceModel, model: &StateSpaceModel, count: usize) -> f64 {
    let (gt, gm) = (markov(truth, count), markov(model, count));
    let scale = gt.iter().map(|g| g.norm()).fold(0.0, f64::max);
    gt.iter()
        .zip(&gm)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max)
        / scale
}

fn systems() -> Vec<(&'static str, StateSpaceModel)> {
    vec![
        ("order 1", true_system(&[(0.8, 0.0)], 11)),
        ("order 2", true_system(&[(0.7, 0.4)], 12)),
        (
            "order 4",
            true_system(&[(0.9, 0.3), (0.5, 0.0), (-0.3, 0.0)], 13),
        ),
    ]
}

fn options(n: usize, method: Method) -> Options {
    Options {
        means: MeanRemoval::None,
        method,
        order: OrderSelection::Fixed(n),
        horizon: Horizon::Fixed(6),
        split: Split::Disjoint,
        compare_splits: false,
        ..Options::default()
    }
}

#[test]
fn noise_free_systems_are_recovered_exactly() {
    // Tolerances: noise-free data determine the system exactly; what is left is rounding
    // in the QR and SVD of a well-conditioned problem (κ ~ 1e3) → 1e-7 is ample.
    for (name, sys) in systems() {
        let data = simulate(&sys, 2000, 0.0, 7);
        for method in [Method::Moesp, Method::Cva, Method::N4sid, Method::Ssarx] {
            let id = identify(&data, &options(sys.nx(), method)).unwrap();
            let e = eig_error(&sys, &id.model);
            let g = markov_error(&sys, &id.model, 10);
            let fit = &id.run.validation_metrics.fit_percent;
            assert!(e < 1e-7, "{name} {method}: eigenvalue error {e:e}");
            assert!(g < 1e-7, "{name} {method}: Markov parameter error {g:e}");
            assert!(
                fit.iter().all(|&f| f > 99.9),
                "{name} {method}: fit {fit:?}"
            );
            // Noise-free data are rank deficient: the Gram route must not have been used.
            assert_eq!(
                id.run.factorisation,
                twolink_sysid::FactorisationUsed::StreamedQr
            );
        }
    }
}

#[test]
fn a_constant_validation_output_is_refused_by_name() {
    // Both candidates validate their model speculatively on their own thread; the data
    // check of the validation samples must still come first and name the output (the
    // estimation half is ordinary data, so both candidates are realised).
    let (_, sys) = systems().remove(0);
    let mut data = simulate(&sys, 2000, 0.0, 7);
    for k in 1000..2000 {
        data.y[(k, 1)] = 0.25;
    }
    match identify(&data, &options(1, Method::Moesp)) {
        Err(twolink_sysid::SysidError::ConstantOutput {
            column,
            value,
            what,
        }) => {
            assert_eq!(
                (column.as_str(), value, what.as_str()),
                ("y2", 0.25, "validation")
            );
        }
        other => panic!(
            "expected a constant validation output, got {:?}",
            other.map(|_| ())
        ),
    }
}

#[test]
fn noisy_systems_are_recovered_within_stated_tolerances() {
    // 10 % output noise (std relative to each output's), 20 000 samples. Subspace
    // estimates are consistent with errors ~ σ/√N·(a few tens): 0.05 on the eigenvalues
    // (the weakly excited fast real modes of the order-4 system move most) and 3 % on the Markov parameters hold with margin; the fit on fresh data is
    // bounded by the noise: 100(1 − 0.1) = 90 % at best, and must exceed 88 %.
    for (name, sys) in systems() {
        let data = simulate(&sys, 20_000, 0.1, 8);
        for method in [Method::Moesp, Method::Cva, Method::N4sid, Method::Ssarx] {
            let mut o = options(sys.nx(), method);
            o.means = MeanRemoval::Record;
            let id = identify(&data, &o).unwrap();
            let e = eig_error(&sys, &id.model);
            let g = markov_error(&sys, &id.model, 10);
            let fit = &id.run.validation_metrics.fit_percent;
            assert!(e < 0.05, "{name} {method}: eigenvalue error {e}");
            assert!(g < 0.03, "{name} {method}: Markov parameter error {g}");
            assert!(
                fit.iter().all(|&f| f > 88.0 && f < 90.5),
                "{name} {method}: fit {fit:?}"
            );
        }
    }
}

#[test]
fn automatic_order_finds_the_true_order() {
    for (name, sys) in systems() {
        let data = simulate(&sys, 5000, 0.01, 9);
        let opts = Options {
            order: OrderSelection::Auto { max: Some(8) },
            horizon: Horizon::Auto,
            ..Options::default()
        };
        let id = identify(&data, &opts).unwrap();
        assert_eq!(
            id.run.order.order,
            sys.nx(),
            "{name}: {}",
            id.run.order.reason
        );
    }
}

#[test]
fn gram_and_qr_routes_agree_on_noisy_data() {
    // Same L up to rounding ⇒ same model: compare the Markov parameters (1e-8 relative,
    // far above the ~1e-12 rounding of either route on this κ ~ 1e2 problem).
    let sys = &systems()[2].1;
    let data = simulate(sys, 6000, 0.05, 10);
    let mut o = options(4, Method::Moesp);
    o.factorisation = Factorisation::Cholesky;
    let a = identify(&data, &o).unwrap();
    o.factorisation = Factorisation::Qr;
    let b = identify(&data, &o).unwrap();
    assert_eq!(
        a.run.factorisation,
        twolink_sysid::FactorisationUsed::GramCholesky
    );
    assert_eq!(
        b.run.factorisation,
        twolink_sysid::FactorisationUsed::StreamedQr
    );
    for (x, y) in a.run.singular_values.iter().zip(&b.run.singular_values) {
        assert!(
            (x - y).abs() < 1e-9 * a.run.singular_values[0],
            "{x} vs {y}"
        );
    }
    let g = markov_error(&a.model, &b.model, 10);
    assert!(g < 1e-8, "Gram vs QR Markov parameters differ by {g:e}");
}

#[test]
fn feedthrough_is_estimated_when_asked() {
    let mut sys = systems()[1].1.clone();
    sys.d = DMatrix::from_row_slice(2, 2, &[0.5, 0.0, -0.25, 1.0]);
    let data = simulate(&sys, 2000, 0.0, 12);
    let mut o = options(2, Method::Moesp);
    o.estimate_d = true;
    let id = identify(&data, &o).unwrap();
    assert!((&id.model.d - &sys.d).abs().max() < 1e-7, "{}", id.model.d);
    assert!(markov_error(&sys, &id.model, 8) < 1e-7);
}

#[test]
fn kalman_gain_matches_the_true_innovation_model() {
    // An innovation-form system x+ = A x + B u + K e, y = C x + e with known K: the
    // estimated K must reproduce the predictor's eigenvalues eig(A − K C) to 0.03 and the
    // innovation covariance to 5 % (20 000 samples). K = ½ A C⁻¹ makes the predictor
    // A − K C = ½ A stable, so e is the true innovation (the minimum-phase factor the
    // data determine).
    let sys = systems()[1].1.clone();
    let k_true = &sys.a * sys.c.clone().try_inverse().unwrap() * 0.5;
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let n = 20_000;
    let u = DMatrix::from_fn(n, 2, |_, _| randn(&mut rng));
    let mut y = DMatrix::zeros(n, 2);
    let mut x = nalgebra::DVector::zeros(2);
    let sd = 0.2;
    for kk in 0..n {
        let e = nalgebra::DVector::from_fn(2, |_, _| sd * randn(&mut rng));
        let uk = u.row(kk).transpose();
        let yk = &sys.c * &x + &e;
        y.set_row(kk, &yk.transpose());
        x = &sys.a * &x + &sys.b * uk + &k_true * e;
    }
    let data = Dataset::new(
        0.1,
        vec!["a".into(), "b".into()],
        vec!["c".into(), "d".into()],
        u,
        y,
    )
    .unwrap();
    let mut o = options(2, Method::N4sid);
    o.horizon = Horizon::Fixed(10);
    o.estimate_k = true;
    o.split = Split::Paper;
    let id = identify(&data, &o).unwrap();
    let m = &id.model;
    let k = m.k.as_ref().unwrap();
    let pred = |a: &DMatrix<f64>, k: &DMatrix<f64>, c: &DMatrix<f64>| {
        StateSpaceModel::new(
            0.1,
            a - k * c,
            DMatrix::zeros(2, 1),
            c.clone(),
            DMatrix::zeros(2, 1),
        )
        .unwrap()
    };
    let e = eig_error(&pred(&sys.a, &k_true, &sys.c), &pred(&m.a, k, &m.c));
    assert!(e < 0.03, "predictor eigenvalue error {e}");
    let cov = m.noise_cov.as_ref().unwrap();
    let cov_true = DMatrix::identity(2, 2) * sd * sd;
    let rel = (cov - &cov_true).norm() / cov_true.norm();
    assert!(rel < 0.05, "innovation covariance {cov} vs {cov_true}");
}

#[test]
fn stability_enforcement_yields_a_stable_model() {
    // A truth with an integrator-like mode (0.9995) identified from short noisy data.
    // Without enforcement this seed gives an unstable A (ρ ≈ 1.12; checked, so the test
    // keeps testing something) whose simulation diverges (fit ≈ −450 %); with it, ρ(A) < 1
    // and the fit recovers to > 35 %. (The bound is low because 1 500 samples of a mode
    // with a time constant of 2 000 samples and 30 % output noise leave its gain and
    // offset poorly determined; the point is the divergence that is removed.)
    let sys = true_system(&[(0.9995, 0.0), (0.6, 0.3)], 14);
    let data = simulate(&sys, 1500, 0.3, 3);
    let mut o = options(3, Method::Moesp);
    let free = identify(&data, &o).unwrap();
    let rho_free = free
        .model
        .a
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    o.enforce_stability = true;
    let id = identify(&data, &o).unwrap();
    let rho = id
        .model
        .a
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    assert!(rho_free > 1.0, "free spectral radius {rho_free}");
    assert!(id.run.stabilised);
    assert!(rho < 1.0, "spectral radius {rho}");
    let fit = &id.run.validation_metrics.fit_percent;
    let free_fit = &free.run.validation_metrics.fit_percent;
    assert!(fit.iter().all(|&f| f > 35.0), "fit {fit:?}");
    assert!(free_fit.iter().all(|&f| f < 0.0), "free fit {free_fit:?}");
}

#[test]
fn ssarx_is_consistent_in_closed_loop() {
    // Innovation-form system under output feedback u = r − F y (r white): the future
    // inputs are correlated with the past noise, which biases the open-loop weightings;
    // SSARX's ARX pre-step removes that correlation. Stated tolerance: eigenvalues of A
    // within 0.005 with 40 000 samples, and closer than MOESP's (measured: 4e-4 vs 8e-3).
    let sys = systems()[1].1.clone();
    let k_true = &sys.a * sys.c.clone().try_inverse().unwrap() * 0.5;
    let f = DMatrix::from_row_slice(2, 2, &[0.1, 0.0, 0.0, 0.1]);
    let a_cl = &sys.a - &sys.b * &f * &sys.c;
    let rho_cl = a_cl
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    assert!(rho_cl < 0.95, "closed loop must be stable: {rho_cl}");
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let n = 40_000;
    let mut u = DMatrix::zeros(n, 2);
    let mut y = DMatrix::zeros(n, 2);
    let mut x = nalgebra::DVector::zeros(2);
    for kk in 0..n {
        let e = nalgebra::DVector::from_fn(2, |_, _| 0.5 * randn(&mut rng));
        let yk = &sys.c * &x + &e;
        let r = nalgebra::DVector::from_fn(2, |_, _| randn(&mut rng));
        let uk = r - &f * &yk;
        y.set_row(kk, &yk.transpose());
        u.set_row(kk, &uk.transpose());
        x = &sys.a * &x + &sys.b * &uk + &k_true * e;
    }
    let data = Dataset::new(
        0.1,
        vec!["a".into(), "b".into()],
        vec!["c".into(), "d".into()],
        u,
        y,
    )
    .unwrap();
    let mut o = options(2, Method::Ssarx);
    o.horizon = Horizon::Fixed(10);
    let id = identify(&data, &o).unwrap();
    let e_ssarx = eig_error(&sys, &id.model);
    o.method = Method::Moesp;
    let e_moesp = eig_error(&sys, &identify(&data, &o).unwrap().model);
    assert!(e_ssarx < 0.005, "SSARX eigenvalue error {e_ssarx}");
    assert!(e_ssarx < e_moesp, "SSARX {e_ssarx} vs MOESP {e_moesp}");
}

#[test]
fn exact_first_order_process_away_from_equilibrium_is_recovered_exactly() {
    // The thermal process of tests/fmus/thermal_process.py, sampled exactly (zero-order
    // hold, h = 1 s): T[k+1] = a T[k] + (1 − a)(ambient + gain·u[k]), a = exp(−h/30),
    // started at ambient while the PRBS is around 20 W (equilibrium 30 °C), so the record
    // means are not an equilibrium: ȳ ≠ ambient + gain·ū. The removed means then leave a
    // constant in the deviation data; before the Hankel rows were centred and the output
    // offset estimated, order 1 gave pole 0.96870 for 0.96722 and a validation fit of 64 %
    // on this kind of record. Noise-free exact data must give the exact system.
    let (a, gain, ambient, n) = ((-1.0f64 / 30.0).exp(), 0.5, 20.0, 600);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut level = 10.0;
    let u = DMatrix::from_fn(n, 1, |k, _| {
        if k % 7 == 0 && rng.random::<bool>() {
            level = -level;
        }
        20.0 + level
    });
    let mut y = DMatrix::zeros(n, 1);
    let mut t = ambient;
    for k in 0..n {
        y[(k, 0)] = t;
        t = a * t + (1.0 - a) * (ambient + gain * u[(k, 0)]);
    }
    let data = Dataset::new(1.0, vec!["heater".into()], vec!["temperature".into()], u, y).unwrap();
    let opts = Options {
        order: OrderSelection::Fixed(1),
        horizon: Horizon::Fixed(10),
        ..Options::default()
    };
    let id = identify(&data, &opts).unwrap();
    let m = &id.model;
    let pole = m.a[(0, 0)];
    let dc_gain = m.c[(0, 0)] * m.b[(0, 0)] / (1.0 - pole);
    assert!((pole - a).abs() < 1e-9, "pole {pole} vs {a}");
    assert!((dc_gain - gain).abs() < 1e-8, "gain {dc_gain}");
    // y0 is the model's output at rest at u0: the plant's equilibrium there.
    let equilibrium = ambient + gain * m.u0[0];
    assert!(
        (m.y0[0] - equilibrium).abs() < 1e-8,
        "y0 {} vs {equilibrium}",
        m.y0[0]
    );
    for f in id
        .run
        .estimation_metrics
        .fit_percent
        .iter()
        .chain(&id.run.validation_metrics.fit_percent)
    {
        assert!(*f > 99.9999, "fit {f}");
    }
    assert!(id.run.rows_centred);
}

#[test]
fn the_default_order_search_covers_every_order_the_horizon_supports() {
    // Order 14 (seven modes), two outputs: the automatic horizon 12 supports orders up
    // to (12 − 1)·2 = 22, and the default search (no --max-order) finds 14; bounded at
    // 10 it cannot, says so, and fits worse.
    let eigs: Vec<(f64, f64)> = (0..7)
        .map(|k| (0.9 - 0.12 * k as f64, 0.05 + 0.04 * k as f64))
        .collect();
    let sys = true_system(&eigs, 21);
    let data = simulate(&sys, 4000, 0.0, 22);
    let opts = |max| Options {
        order: OrderSelection::Auto { max },
        means: MeanRemoval::None,
        split: Split::Disjoint,
        compare_splits: false,
        ..Options::default()
    };
    let id = identify(&data, &opts(None)).unwrap();
    assert_eq!(id.run.horizon, 12);
    assert_eq!(id.run.order.order, 14, "{}", id.run.order.reason);
    assert_eq!(id.run.order.searched, Some(22));
    let fit = &id.run.validation_metrics.fit_percent;
    assert!(fit.iter().all(|&f| f > 99.99), "{fit:?}");
    assert!(id.warnings.is_empty(), "{:?}", id.warnings);
    let bounded = identify(&data, &opts(Some(10))).unwrap();
    assert!(bounded.run.order.order <= 10);
    let fit10 = &bounded.run.validation_metrics.fit_percent;
    assert!(fit10.iter().zip(fit).any(|(a, b)| a < b), "{fit10:?}");
}

#[test]
fn an_input_without_effect_and_a_poor_fit_are_warned_about() {
    // u2 does not reach the outputs (B's second column zero; noise-free data): the model
    // says so (its relative effect is round-off), and u1 is not named.
    let mut sys = true_system(&[(0.8, 0.0), (0.5, 0.0)], 31);
    sys.b.column_mut(1).fill(0.0);
    let exact = Options {
        means: MeanRemoval::None,
        ..Options::default()
    };
    let id = identify(&simulate(&sys, 3000, 0.0, 32), &exact).unwrap();
    let text = id.warnings.join("\n");
    assert!(
        text.contains("input `u2` has no measurable effect"),
        "{text}"
    );
    assert!(
        !text.contains("input `u1`") && !text.contains("poor fit"),
        "{text}"
    );
    let provenance = id.model.provenance.as_ref().unwrap();
    assert_eq!(
        provenance["warnings"].as_array().unwrap().len(),
        id.warnings.len()
    );
    assert_eq!(provenance["integrating"], false);
    // Outputs under 100 % noise: a poor fit, named per output.
    let noisy = identify(
        &simulate(&systems()[1].1, 3000, 1.0, 33),
        &Options::default(),
    )
    .unwrap();
    let text = noisy.warnings.join("\n");
    assert!(text.contains("poor fit: validation fit y1"), "{text}");
}

#[test]
fn an_integrator_is_identified_about_the_input_that_holds_it() {
    // A tank: level[k+1] = level[k] + 0.5 (q[k] − 0.2), from 2.0, under a PRBS-like input
    // whose mean is not 0.2: the level drifts (the record's input mean leaves the
    // integrator ramping). The default identification flags the integrator, estimates
    // the balancing input 0.2 and gives the exact first-order model, with the
    // experiment's initial level as C x0 + y0.
    let n = 600;
    let q: Vec<f64> = (0..n)
        .map(|k| {
            0.21 + if (k / 7 + k / 3) % 2 == 0 {
                0.05
            } else {
                -0.05
            }
        })
        .collect();
    let mut level = vec![2.0; n];
    for k in 1..n {
        level[k] = level[k - 1] + 0.5 * (q[k - 1] - 0.2);
    }
    let data = Dataset::new(
        1.0,
        vec!["inflow".into()],
        vec!["level".into()],
        DMatrix::from_column_slice(n, 1, &q),
        DMatrix::from_column_slice(n, 1, &level),
    )
    .unwrap();
    assert!(level[n - 1] - level[0] > 2.0, "the record drifts");
    let id = identify(&data, &Options::default()).unwrap();
    let m = &id.model;
    assert_eq!(m.nx(), 1, "{} {:?}", id.run.order.reason, id.warnings);
    assert!((m.a[(0, 0)] - 1.0).abs() < 1e-9, "{}", m.a);
    assert!((m.u0[0] - 0.2).abs() < 1e-9, "u0 {}", m.u0);
    assert!((m.c[(0, 0)] * m.b[(0, 0)] - 0.5).abs() < 1e-9);
    assert!((m.initial_output().unwrap()[0] - 2.0).abs() < 1e-9);
    assert!(m.is_integrating());
    let text = id.warnings.join("\n");
    assert!(text.contains("the data look like an integrator"), "{text}");
    assert!(text.contains("u0 = [2.000000e-1]"), "{text}");
    assert_eq!(m.provenance.as_ref().unwrap()["integrating"], true);
}
