//! Without constraints the MPC move must equal the least-squares solution of the
//! normal equations, built here independently by simulating the augmented model
//! (plant + constant output disturbance) over the horizon for each unit move.

mod common;

use common::{arm_model, settings_small};
use nalgebra::{DMatrix, DVector};
use twolink_controller::{Mpc, MpcSettings};
use twolink_lti::StateSpaceModel;

/// Weighted residual vector of the cost (C1) for the moves `z`, by plain simulation.
fn residual(
    m: &StateSpaceModel,
    s: &MpcSettings,
    x_aug: &[f64],
    u_last: &[f64],
    r: &[f64],
    z: &DVector<f64>,
) -> DVector<f64> {
    let (nx, nu, ny) = (m.nx(), m.nu(), m.ny());
    let (np, nc) = (s.prediction_horizon, s.control_horizon);
    let ut = s
        .input_target
        .clone()
        .unwrap_or_else(|| m.u0.iter().copied().collect());
    let mut x = DVector::from_column_slice(&x_aug[..nx]);
    let d = DVector::from_column_slice(&x_aug[nx..]);
    let mut u = DVector::from_column_slice(u_last);
    let mut out = Vec::new();
    let mut u_terms = Vec::new();
    for j in 0..np {
        if j < nc {
            for i in 0..nu {
                u[i] += z[j * nu + i];
            }
        }
        for i in 0..nu {
            u_terms.push(s.input_weights[i] * (u[i] - ut[i]));
        }
        x = &m.a * &x + &m.b * (&u - &m.u0);
        let y = &m.c * &x + &d + &m.y0;
        // Reference rows r[k+1], r[k+2], …; the last one held (preview semantics).
        let row = j.min(r.len() / ny - 1);
        for i in 0..ny {
            out.push(s.output_weights[i] * (y[i] - r[row * ny + i]));
        }
    }
    out.extend(u_terms);
    for l in 0..nc {
        for i in 0..nu {
            out.push(s.input_rate_weights[i] * z[l * nu + i]);
        }
    }
    DVector::from_vec(out)
}

/// Returns (optimal first move Δu₀, optimal cost).
fn closed_form(
    m: &StateSpaceModel,
    s: &MpcSettings,
    x: &[f64],
    u_last: &[f64],
    r: &[f64],
) -> (DVector<f64>, f64) {
    let nz = m.nu() * s.control_horizon;
    let rho0 = residual(m, s, x, u_last, r, &DVector::zeros(nz));
    let mut jac = DMatrix::zeros(rho0.len(), nz);
    for c in 0..nz {
        let mut e = DVector::zeros(nz);
        e[c] = 1.0;
        jac.set_column(c, &(residual(m, s, x, u_last, r, &e) - &rho0));
    }
    // Normal equations JᵀJ z = −Jᵀρ₀ solved by Cholesky.
    let z = (jac.transpose() * &jac)
        .cholesky()
        .expect("JᵀJ positive definite (rate weights > 0)")
        .solve(&(-jac.transpose() * &rho0));
    let cost = residual(m, s, x, u_last, r, &z).norm_squared();
    (z.rows(0, m.nu()).clone_owned(), cost)
}

fn check(settings: MpcSettings, label: &str) {
    check_reference(settings, &[-1.4, 0.25], label);
}

fn check_reference(settings: MpcSettings, r: &[f64], label: &str) {
    let model = arm_model();
    let mut mpc = Mpc::new(model.clone(), settings.clone()).unwrap();
    assert_eq!(mpc.hessian_regularization(), 0.0, "{label}");
    let x = [0.02, -0.01, 0.1, -0.3, 0.004, -0.002];
    let u_last = [20.0, -7.0];
    let step = mpc.compute_move(&x, &u_last, r).unwrap();
    assert!(step.status.is_solved(), "{label}: {:?}", step.status);
    let (du, cost) = closed_form(&model, &settings, &x, &u_last, r);
    for i in 0..2 {
        let tol = 1e-7 * du[i].abs().max(1.0);
        assert!(
            (step.du[i] - du[i]).abs() < tol,
            "{label}: Δu[{i}] {} vs closed form {}",
            step.du[i],
            du[i]
        );
        assert!((step.u[i] - (u_last[i] + du[i])).abs() < tol, "{label}");
    }
    assert!(
        (step.cost - cost).abs() < 1e-7 * cost.max(1.0),
        "{label}: cost {} vs {cost}",
        step.cost
    );
}

#[test]
fn default_weights_match_normal_equations() {
    check(settings_small(&arm_model()), "Np=30 Nu=4 defaults");
}

#[test]
fn paper_horizons_match_normal_equations() {
    check(MpcSettings::for_model(&arm_model()), "Np=100 Nu=5");
}

#[test]
fn input_weights_and_target_match_normal_equations() {
    let mut s = settings_small(&arm_model());
    s.output_weights = vec![2.0, 0.5];
    s.input_weights = vec![0.05, 0.02];
    s.input_rate_weights = vec![0.3, 0.07];
    s.input_target = Some(vec![10.0, 3.0]);
    check(s, "weighted, target");
}

#[test]
fn control_horizon_extremes_match_normal_equations() {
    let mut s = settings_small(&arm_model());
    s.control_horizon = 1;
    check(s.clone(), "Nu=1");
    s.prediction_horizon = 12;
    s.control_horizon = 12;
    check(s, "Nu=Np=12");
}

/// A ramp over the whole horizon (one row per prediction step) and a short preview of
/// 7 rows (the last held): both against the normal equations with the same rows.
#[test]
fn previewed_reference_matches_normal_equations() {
    let settings = settings_small(&arm_model());
    let np = settings.prediction_horizon;
    let ramp: Vec<f64> = (1..=np)
        .flat_map(|i| [-1.4 + 0.01 * i as f64, 0.25 - 0.004 * i as f64])
        .collect();
    check_reference(settings.clone(), &ramp, "ramp over Np rows");
    check_reference(settings.clone(), &ramp[..14], "7 rows, last held");
    let mut longer = ramp.clone();
    longer.extend([9.0, 9.0, 9.0, 9.0]);
    let mut mpc = Mpc::new(arm_model(), settings).unwrap();
    let x = [0.02, -0.01, 0.1, -0.3, 0.004, -0.002];
    let a = mpc.compute_move(&x, &[20.0, -7.0], &ramp).unwrap();
    let b = mpc.compute_move(&x, &[20.0, -7.0], &longer).unwrap();
    assert_eq!(a.u, b.u, "rows beyond Np are ignored");
}

#[test]
fn one_preview_row_is_the_held_reference_and_bad_rows_are_refused() {
    let settings = settings_small(&arm_model());
    let np = settings.prediction_horizon;
    let mut held = Mpc::new(arm_model(), settings.clone()).unwrap();
    let mut previewed = Mpc::new(arm_model(), settings).unwrap();
    let rows: Vec<f64> = (0..np).flat_map(|_| [-1.5, 0.1]).collect();
    for k in 0..20 {
        let y = [-1.57 + 0.001 * k as f64, 0.0];
        let a = held.step(&y, &[-1.5, 0.1]).unwrap();
        let b = previewed.step_with_preview(&y, &rows).unwrap();
        let c = previewed.state().clone();
        assert_eq!(a.u, b.u, "sample {k}");
        assert_eq!(held.state(), &c, "sample {k}");
    }
    let before = previewed.state().clone();
    assert!(previewed
        .step_with_preview(&[0.0, 0.0], &[1.0, 2.0, 3.0])
        .is_err());
    assert!(previewed.step_with_preview(&[0.0, 0.0], &[]).is_err());
    assert!(previewed
        .step_with_preview(&[0.0, 0.0], &[1.0, 2.0, f64::NAN, 0.0])
        .is_err());
    assert!(
        held.step(&[0.0, 0.0], &[1.0, 2.0, 3.0, 4.0]).is_err(),
        "step takes one row"
    );
    assert_eq!(previewed.state(), &before, "a refused call changes nothing");
}
