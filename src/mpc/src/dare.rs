//! Discrete algebraic Riccati equation (DARE) by the structure-preserving doubling
//! algorithm (SDA).
//!
//! Solves the control-form DARE for the stabilising solution `X = Xᵀ ⪰ 0`
//!
//! ```text
//! X = AᵀXA − AᵀXB (R + BᵀXB)⁻¹ BᵀXA + Q                                   (1)
//! ```
//!
//! The filter (Kalman) form `P = APAᵀ − APCᵀ(CPCᵀ + R)⁻¹CPAᵀ + Q` is (1) with
//! `A → Aᵀ`, `B → Cᵀ`.
//!
//! SDA (Chu, Fan, Lin & Wang, Int. J. Control 77, 2004; convergence analysis in Lin & Xu,
//! SIAM J. Matrix Anal. Appl. 28, 2006) starts from `A₀ = A`, `G₀ = B R⁻¹ Bᵀ`, `H₀ = Q` and iterates
//!
//! ```text
//! W_k     = I + G_k H_k
//! A_{k+1} = A_k W_k⁻¹ A_k
//! G_{k+1} = G_k + A_k W_k⁻¹ G_k A_kᵀ                                         (2)
//! H_{k+1} = H_k + A_kᵀ H_k W_k⁻¹ A_k
//! ```
//!
//! `H_k → X` quadratically: the error decays like `ρ^(2^k)` with `ρ` the spectral radius
//! of the closed loop `A − B K`, so even a closed loop with `ρ = 0.999` needs only about
//! 15 doublings. No Schur decomposition is needed, and modes on the unit circle of `A`
//! (the output-disturbance integrators of the MPC estimator) are fine as long as the
//! pair is stabilisable/detectable. A final Newton (Hewer) correction step polishes the
//! result to the attainable accuracy.

use nalgebra::DMatrix;

/// Why a DARE could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DareError {
    #[error("DARE matrix `{matrix}` is {found}, expected {expected}")]
    Shape {
        matrix: &'static str,
        found: String,
        expected: String,
    },
    #[error("DARE weight R is not positive definite")]
    RNotPositiveDefinite,
    #[error("DARE data contain non-finite entries")]
    NonFinite,
    #[error(
        "DARE doubling iteration did not converge in {iterations} iterations (last relative \
         change {last_change:e}); the pair is probably not stabilisable/detectable"
    )]
    NotConverged { iterations: usize, last_change: f64 },
    #[error("DARE iteration hit a singular matrix (I + G H); the problem is ill-posed")]
    Singular,
    #[error(
        "the DARE solution is not stabilising (closed-loop spectral radius about {})",
        twolink_lti::message::short(*spectral_radius)
    )]
    NotStabilizing { spectral_radius: f64 },
}

/// Solution of a DARE with its quality measures.
#[derive(Debug, Clone, PartialEq)]
pub struct DareSolution {
    /// The stabilising solution `X` of (1).
    pub x: DMatrix<f64>,
    /// The gain `K = (R + BᵀXB)⁻¹ BᵀXA`.
    pub k: DMatrix<f64>,
    /// Number of doubling steps taken.
    pub iterations: usize,
    /// `‖X − Ric(X)‖_F / max(1, ‖X‖_F)` with `Ric` the right-hand side of (1).
    pub relative_residual: f64,
}

fn sym(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

/// Right-hand side of (1) for a given `X`, and the gain `K`.
fn riccati_map(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let xa = x * a;
    let s = r + b.transpose() * x * b;
    let k = s.cholesky()?.solve(&(b.transpose() * &xa));
    let rhs = a.transpose() * &xa - (b.transpose() * &xa).transpose() * &k + q;
    Some((sym(&rhs), k))
}

/// Relative residual `‖X − (AᵀXA − AᵀXB(R + BᵀXB)⁻¹BᵀXA + Q)‖_F / max(1, ‖X‖_F)`.
///
/// Returns `f64::INFINITY` when `R + BᵀXB` is not positive definite.
pub fn dare_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> f64 {
    match riccati_map(a, b, q, r, x) {
        Some((rhs, _)) => (x - rhs).norm() / x.norm().max(1.0),
        None => f64::INFINITY,
    }
}

/// The closed loop must have a spectral radius below `1 − STABILITY_MARGIN`.
const STABILITY_MARGIN: f64 = 1e-9;

/// Most squarings of [`certify_stable`]: `M^(2^64)`, far past any transient.
const MAX_SQUARINGS: u32 = 64;

/// Certify `ρ(M) < 1 − margin` without eigenvalues, in at most `MAX_SQUARINGS` matrix
/// products: `ρ(M) ≤ ‖M^N‖^(1/N)` for every N (Gelfand), and the right side tends to
/// `ρ(M)`, so `M^N` by repeated squaring (rescaled each time, its logarithmic scale kept
/// apart, so nothing overflows) gives a bound that falls below `1 − margin` for a
/// stable `M` and never does for an unstable one. `Ok(bound)` when certified, else
/// `Err(bound)`: an upper bound of `ρ(M)` that is close to it.
///
/// Why not the eigenvalues: nalgebra's `complex_eigenvalues` runs its Schur QR
/// iteration without an iteration cap and without the exceptional shifts LAPACK uses to
/// break cycles; on `0.5·I − b kᵀ` (order 30, 55 … 200) it never returns.
pub fn certify_stable(m: &DMatrix<f64>, margin: f64) -> Result<f64, f64> {
    let mut power = m.clone();
    let mut log_scale = 0.0_f64; // M^(2^j) = e^log_scale · power
    let mut bound = f64::INFINITY;
    for j in 0..=MAX_SQUARINGS {
        let norm = power.norm(); // Frobenius ≥ spectral norm: still a bound
        if norm == 0.0 {
            return Ok(0.0);
        }
        if !norm.is_finite() {
            return Err(bound);
        }
        let log_norm = log_scale + norm.ln();
        bound = (log_norm / 2f64.powi(j as i32)).exp();
        if bound < 1.0 - margin {
            return Ok(bound);
        }
        power /= norm;
        log_scale = 2.0 * log_norm;
        power = &power * &power;
    }
    Err(bound)
}

fn check_shape(
    matrix: &'static str,
    m: &DMatrix<f64>,
    rows: usize,
    cols: usize,
) -> Result<(), DareError> {
    if m.shape() != (rows, cols) {
        return Err(DareError::Shape {
            matrix,
            found: format!("{} × {}", m.nrows(), m.ncols()),
            expected: format!("{rows} × {cols}"),
        });
    }
    Ok(())
}

/// Solve the control-form DARE (1) by the doubling iteration (2).
///
/// `a`: n × n, `b`: n × m, `q`: n × n symmetric ⪰ 0, `r`: m × m symmetric ≻ 0.
pub fn solve_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DareSolution, DareError> {
    let n = a.nrows();
    let m = b.ncols();
    check_shape("A", a, n, n)?;
    check_shape("B", b, n, m)?;
    check_shape("Q", q, n, n)?;
    check_shape("R", r, m, m)?;
    if [a, b, q, r]
        .iter()
        .any(|x| x.iter().any(|v| !v.is_finite()))
    {
        return Err(DareError::NonFinite);
    }
    let r_chol = sym(r).cholesky().ok_or(DareError::RNotPositiveDefinite)?;

    const MAX_ITER: usize = 100;
    const TOL: f64 = 1e-14;
    let id = DMatrix::<f64>::identity(n, n);
    let mut ak = a.clone();
    let mut gk = sym(&(b * r_chol.solve(&b.transpose())));
    let mut hk = sym(q);
    let mut last_change = f64::INFINITY;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < MAX_ITER {
        iterations += 1;
        let w = (&id + &gk * &hk).lu();
        let w_inv_a = w.solve(&ak).ok_or(DareError::Singular)?;
        let w_inv_g = w.solve(&gk).ok_or(DareError::Singular)?;
        // (2): all three updates need only W⁻¹A_k and W⁻¹G_k (one LU of W).
        let h_next = sym(&(&hk + ak.transpose() * &hk * &w_inv_a));
        let g_next = sym(&(&gk + &ak * w_inv_g * ak.transpose()));
        let a_next = &ak * &w_inv_a;
        if h_next.iter().any(|v| !v.is_finite()) {
            return Err(DareError::NotConverged {
                iterations,
                last_change,
            });
        }
        last_change = (&h_next - &hk).norm() / h_next.norm().max(f64::MIN_POSITIVE);
        hk = h_next;
        gk = g_next;
        ak = a_next;
        if last_change <= TOL || ak.norm() <= TOL {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(DareError::NotConverged {
            iterations,
            last_change,
        });
    }

    // One Newton (Hewer) correction: with K from X, solve the Stein equation
    // X⁺ = (A − BK)ᵀ X⁺ (A − BK) + Q + KᵀRK by a doubling (Smith) iteration.
    let mut x = hk;
    if let Some((_, k)) = riccati_map(a, b, q, r, &x) {
        let acl = a - b * &k;
        let mut xs = sym(&(q + k.transpose() * r * &k));
        let mut ap = acl.clone();
        for _ in 0..64 {
            let inc = ap.transpose() * &xs * &ap;
            xs = sym(&(&xs + &inc));
            ap = &ap * &ap;
            if inc.norm() <= 1e-17 * xs.norm() || ap.norm() < 1e-300 {
                break;
            }
        }
        // Keep the polished value only if it really reduces the residual (it always
        // should when the closed loop is stable; this guards against a marginal loop).
        if xs.iter().all(|v| v.is_finite())
            && dare_residual(a, b, q, r, &xs) < dare_residual(a, b, q, r, &x)
        {
            x = xs;
        }
    }
    let (_, k) = riccati_map(a, b, q, r, &x).ok_or(DareError::RNotPositiveDefinite)?;
    // Without stabilisability/detectability the doubling iteration can still converge,
    // to a non-stabilising solution; only the closed loop tells.
    if let Err(spectral_radius) = certify_stable(&(a - b * &k), STABILITY_MARGIN) {
        return Err(DareError::NotStabilizing { spectral_radius });
    }
    let relative_residual = dare_residual(a, b, q, r, &x);
    Ok(DareSolution {
        x,
        k,
        iterations,
        relative_residual,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Scalar DARE `x = a²x − a²x²b²/(r + b²x) + q` has the closed form
    /// `b²x² + (r(1 − a²) − qb²) x − qr = 0`, positive root.
    #[test]
    fn scalar_matches_closed_form() {
        for &(a, b, q, r) in &[
            (0.9_f64, 1.0_f64, 1.0_f64, 1.0_f64),
            (1.0, 0.5, 2.0, 0.1), // integrator
            (1.7, 0.3, 0.5, 3.0), // unstable
            (-0.2, 2.0, 1e-3, 1e2),
        ] {
            let c2 = b * b;
            let lin = r * (1.0 - a * a) - q * c2;
            let exact = (-lin + (lin * lin + 4.0 * c2 * q * r).sqrt()) / (2.0 * c2);
            let sol = solve_dare(
                &DMatrix::from_element(1, 1, a),
                &DMatrix::from_element(1, 1, b),
                &DMatrix::from_element(1, 1, q),
                &DMatrix::from_element(1, 1, r),
            )
            .unwrap();
            let x = sol.x[(0, 0)];
            assert!(
                (x - exact).abs() <= 1e-12 * exact.max(1.0),
                "a={a} b={b}: {x} vs {exact}"
            );
            assert!(sol.relative_residual < 1e-13);
        }
    }

    /// Decoupled (block-diagonal) systems decouple the DARE: a 2-state diagonal problem
    /// must reproduce the two scalar closed forms and zero off-diagonal terms.
    #[test]
    fn diagonal_system_decouples() {
        let a = DMatrix::from_row_slice(2, 2, &[0.5, 0.0, 0.0, 1.0]);
        let b = DMatrix::identity(2, 2);
        let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 4.0]);
        let r = DMatrix::identity(2, 2);
        let sol = solve_dare(&a, &b, &q, &r).unwrap();
        let closed = |a: f64, q: f64| {
            let lin = 1.0 - a * a - q;
            (-lin + (lin * lin + 4.0 * q).sqrt()) / 2.0
        };
        assert!((sol.x[(0, 0)] - closed(0.5, 1.0)).abs() < 1e-12);
        assert!((sol.x[(1, 1)] - closed(1.0, 4.0)).abs() < 1e-12);
        assert!(sol.x[(0, 1)].abs() < 1e-14);
    }

    #[test]
    fn undetectable_unstable_mode_is_reported() {
        // Unstable mode not reachable from B and not penalised: no stabilising solution.
        let a = DMatrix::from_row_slice(2, 2, &[1.5, 0.0, 0.0, 0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
        let r = DMatrix::identity(1, 1);
        assert!(matches!(
            solve_dare(&a, &b, &q, &r),
            Err(DareError::NotConverged { .. })
        ));
    }

    #[test]
    fn shape_errors_are_typed() {
        let a = DMatrix::identity(2, 2);
        let b = DMatrix::zeros(3, 1);
        let err = solve_dare(&a, &b, &a, &DMatrix::identity(1, 1)).unwrap_err();
        assert!(matches!(err, DareError::Shape { matrix: "B", .. }), "{err}");
    }
}
