//! nalgebra's iterative decompositions with an iteration cap: `complex_eigenvalues`,
//! `symmetric_eigenvalues`, `svd` and `schur` iterate until convergence with no limit,
//! and a matrix the iteration cycles on (nalgebra's Francis QR has none of LAPACK's
//! exceptional shifts; a NaN never converges) hangs the caller. Every decomposition in
//! the project's non-test code goes through these, which give up with [`NotConverged`].

use nalgebra::{Complex, DMatrix, DVector};

/// Sweeps allowed per row (of the smaller dimension) of the matrix: the QR iterations converge in a few per
/// eigenvalue (LAPACK allows 30); 1000 is far beyond any well-posed case.
pub const SWEEPS_PER_ROW: usize = 1000;

/// An iterative decomposition that did not converge within its cap.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the {what} of a {n} × {n} matrix did not converge in {sweeps} iterations{}", if *finite { "" } else { " (the matrix has non-finite entries)" })]
pub struct NotConverged {
    pub what: &'static str,
    pub n: usize,
    pub sweeps: usize,
    pub finite: bool,
}

fn cap(m: &DMatrix<f64>) -> usize {
    SWEEPS_PER_ROW * m.nrows().min(m.ncols()).max(1)
}

fn fail(what: &'static str, m: &DMatrix<f64>) -> NotConverged {
    NotConverged {
        what,
        n: m.nrows(),
        sweeps: cap(m),
        finite: m.iter().all(|v| v.is_finite()),
    }
}

/// The eigenvalues of a square matrix (bounded Schur decomposition).
pub fn eigenvalues(m: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, NotConverged> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(fail("eigenvalues", m));
    }
    let form = nalgebra::Schur::try_new(m.clone(), f64::EPSILON, cap(m))
        .ok_or_else(|| fail("eigenvalues", m))?;
    Ok(form.complex_eigenvalues().iter().copied().collect())
}

/// The real Schur form `(Q, T)`, `M = Q T Qᵀ` (bounded).
pub fn schur(m: &DMatrix<f64>) -> Result<(DMatrix<f64>, DMatrix<f64>), NotConverged> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(fail("Schur decomposition", m));
    }
    nalgebra::Schur::try_new(m.clone(), f64::EPSILON, cap(m))
        .map(|s| s.unpack())
        .ok_or_else(|| fail("Schur decomposition", m))
}

/// The largest eigenvalue modulus (bounded).
pub fn spectral_radius(m: &DMatrix<f64>) -> Result<f64, NotConverged> {
    Ok(eigenvalues(m)?.iter().map(|z| z.norm()).fold(0.0, f64::max))
}

/// The eigenvalues of a symmetric matrix (bounded).
pub fn symmetric_eigenvalues(m: &DMatrix<f64>) -> Result<DVector<f64>, NotConverged> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(fail("symmetric eigenvalues", m));
    }
    nalgebra::SymmetricEigen::try_new(m.clone(), f64::EPSILON, cap(m))
        .map(|e| e.eigenvalues)
        .ok_or_else(|| fail("symmetric eigenvalues", m))
}

/// The singular value decomposition (bounded).
pub fn svd(
    m: &DMatrix<f64>,
    compute_u: bool,
    compute_v: bool,
) -> Result<nalgebra::SVD<f64, nalgebra::Dyn, nalgebra::Dyn>, NotConverged> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(fail("singular value decomposition", m));
    }
    m.clone()
        .try_svd(compute_u, compute_v, f64::EPSILON, cap(m))
        .ok_or_else(|| fail("singular value decomposition", m))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_spectra_and_refusals() {
        let m = DMatrix::from_row_slice(2, 2, &[0.0, -2.0, 2.0, 0.0]);
        let e = eigenvalues(&m).unwrap();
        assert!(e
            .iter()
            .all(|z| z.re.abs() < 1e-15 && (z.im.abs() - 2.0).abs() < 1e-15));
        assert!((spectral_radius(&m).unwrap() - 2.0).abs() < 1e-15);
        let s = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
        let mut v: Vec<f64> = symmetric_eigenvalues(&s).unwrap().iter().copied().collect();
        v.sort_by(f64::total_cmp);
        assert!((v[0] - 1.0).abs() < 1e-15 && (v[1] - 3.0).abs() < 1e-15);
        let sv = svd(&s, false, false).unwrap().singular_values;
        assert!((sv.max() - 3.0).abs() < 1e-14);
        let nan = DMatrix::from_element(3, 3, f64::NAN);
        let e = eigenvalues(&nan).unwrap_err().to_string();
        assert!(e.contains("non-finite"), "{e}");
        assert!(svd(&nan, true, true).is_err() && symmetric_eigenvalues(&nan).is_err());
    }
}
