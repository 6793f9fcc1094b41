//! The independent reference data set `data/twolink_hanging_id.csv` (made by a
//! Python/scipy simulator, not this project's code). Its README lists what SLICOT
//! reaches with means removed, estimation on the first 10 000 samples, validation on
//! the last 10 001, horizon 20, order 4: fit 98.39 % / 97.80 %, MSE 9.5e-6.

use std::path::PathBuf;
use twolink_sysid::{identify, Dataset, Horizon, Method, Options, OrderSelection, Split};

fn data() -> Dataset {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/twolink_hanging_id.csv");
    Dataset::from_csv(&path, &["tau1", "tau2"], &["q1", "q2"])
        .unwrap_or_else(|e| panic!("the reference data must be present: {e}"))
}

fn run(d: &Dataset, method: Method, order: usize, split: Split) -> twolink_sysid::Identified {
    let o = Options {
        method,
        order: OrderSelection::Fixed(order),
        horizon: Horizon::Fixed(20),
        split,
        compare_splits: false,
        ..Options::default()
    };
    identify(d, &o).unwrap()
}

#[test]
fn reads_the_reference_file() {
    let d = data();
    assert_eq!(d.len(), 20_001);
    assert!((d.ts - 0.01).abs() < 1e-12, "ts = {}", d.ts);
}

#[test]
fn order_4_disjoint_fit_reaches_slicot() {
    let d = data();
    let id = run(&d, Method::Moesp, 4, Split::Disjoint);
    assert_eq!(
        (id.run.estimation.clone(), id.run.validation.clone()),
        (0..10_000, 10_000..20_001)
    );
    let fit = &id.run.validation_metrics.fit_percent;
    // SLICOT IB01 (MOESP, then B and x0 by least squares), rounded to 0.01 %.
    assert!(
        fit[0] >= 98.39 && fit[1] >= 97.80,
        "MOESP order 4 fit {fit:?}"
    );
    assert!(
        id.run.validation_metrics.mse <= 9.55e-6,
        "MSE {}",
        id.run.validation_metrics.mse
    );
    // The modes of the true linearisation: ≈ 0.36 Hz (ζ ≈ 0.06) and ≈ 1.0 Hz.
    let mut wn: Vec<f64> = id
        .model
        .a
        .complex_eigenvalues()
        .iter()
        .map(|z| (z.ln() / d.ts).norm() / (2.0 * std::f64::consts::PI))
        .collect();
    wn.sort_by(f64::total_cmp);
    assert!(
        (wn[0] - 0.36).abs() < 0.02 && (wn[1] - 0.36).abs() < 0.02,
        "{wn:?}"
    );
    assert!(
        (wn[2] - 1.0).abs() < 0.05 && (wn[3] - 1.0).abs() < 0.05,
        "{wn:?}"
    );
    // CVA and N4SID weightings land within 0.15 % of it, SSARX (which spends part of
    // the information on its ARX pre-estimate) within 0.5 %; the SIPPY/nfoursid results
    // in the README are 97.73 / 97.76.
    for (m, lo) in [
        (Method::Cva, [98.2, 97.7]),
        (Method::N4sid, [98.2, 97.7]),
        (Method::Ssarx, [97.9, 97.7]),
    ] {
        let f = run(&d, m, 4, Split::Disjoint)
            .run
            .validation_metrics
            .fit_percent;
        assert!(f[0] > lo[0] && f[1] > lo[1], "{m} order 4 fit {f:?}");
    }
}

#[test]
fn low_orders_fit_poorly_as_the_readme_says() {
    // README: orders 1 and 2 fit far worse (−8 … 36 %) because both modes show in both
    // joints. Reported here (run with --nocapture), and bounded loosely.
    let d = data();
    for order in [1, 2] {
        for split in [Split::Disjoint, Split::Paper] {
            let f = run(&d, Method::Moesp, order, split)
                .run
                .validation_metrics
                .fit_percent;
            eprintln!("order {order}, {split}: fit {f:?}");
            assert!(
                f.iter().all(|&x| x > -20.0 && x < 50.0),
                "order {order} fit {f:?}"
            );
        }
    }
}
