//! The regularisation decision of [`Mpc::hessian_regularization`] for a condensed
//! Hessian `H` (see `controller/ltv.rs`): with `ρ` the largest absolute row sum of `H`
//! (`λ_max ≤ ρ`), `δ̄ = 10√ε·max(1, ρ) ≥ δ`; if `H − δ̄ I` has a Cholesky factor then
//! `λ_min > δ̄ ≥ δ` and nothing is added; if not and `ρ ≤ 1`, `δ̄ = δ` exactly and `δ`
//! is added; otherwise `λ_max` comes from Lanczos ([`largest_eigenvalue`]: a settled
//! Ritz value, no factorisation), and a Cholesky of `H − δI` decides (an
//! eigen-decomposition only if Lanczos accepts no value). Each step is a function of
//! `H` alone, so the moves do not depend on how `H` was formed.

#[cfg(doc)]
use super::Mpc;
use crate::active_set::{cholesky_factor, lane_dot, lane_sum};
use multiversion::multiversion;
use nalgebra::DMatrix;

/// The `δ` of [`Mpc::hessian_regularization`] for `h` (see the module documentation);
/// `scratch` holds at least `h`'s entries, `lanczos` [`lanczos_len`] of its order.
pub(super) fn regularization(h: &DMatrix<f64>, scratch: &mut [f64], lanczos: &mut [f64]) -> f64 {
    let n = h.nrows();
    // The rows' sums as the columns' (`H` is symmetric bit for bit; columns are
    // contiguous), in four lanes.
    let row_sum = h
        .as_slice()
        .chunks_exact(n.max(1))
        .map(|column| lane_sum(column, column, |v, _| v.abs()))
        .fold(0.0, f64::max);
    let delta_bound = 10.0 * f64::EPSILON.sqrt() * row_sum.max(1.0);
    let shifted = &mut scratch[..n * n];
    if cholesky_of_shift(h, delta_bound, shifted) {
        return 0.0;
    }
    if row_sum <= 1.0 {
        return delta_bound;
    }
    if let Some(largest) = largest_eigenvalue(h, lanczos, shifted) {
        // λ_max within 1e-11 (relative): δ as from the eigenvalues, and λ_min < δ
        // decided by whether H − δI has a Cholesky factor.
        let delta = 10.0 * f64::EPSILON.sqrt() * largest.max(1.0);
        return if cholesky_of_shift(h, delta, shifted) {
            0.0
        } else {
            delta
        };
    }
    // Bounded: eigenvalues that do not converge regularise as for a singular H.
    let Ok(eig) = twolink_lti::bounded::symmetric_eigenvalues(h) else {
        return delta_bound;
    };
    let delta = 10.0 * f64::EPSILON.sqrt() * eig.max().max(1.0);
    if eig.min() < delta {
        delta
    } else {
        0.0
    }
}

/// Whether `h − shift·I` has a Cholesky factor.
fn cholesky_of_shift(h: &DMatrix<f64>, shift: f64, scratch: &mut [f64]) -> bool {
    has_cholesky(h, 1.0, -shift, scratch)
}

/// Whether `sign·h + shift·I` has a Cholesky factor (computed in `scratch`, n² entries).
fn has_cholesky(h: &DMatrix<f64>, sign: f64, shift: f64, scratch: &mut [f64]) -> bool {
    let n = h.nrows();
    cholesky_factor(h.as_slice(), sign, shift, &mut scratch[..n * n], n)
}

/// Entries of the Lanczos buffer for a matrix of order `n`: the basis (n + 1 columns),
/// the coefficients α and β.
pub(crate) fn lanczos_len(n: usize) -> usize {
    n * (n + 1) + 2 * n
}

/// Relative accuracy of [`largest_eigenvalue`]'s certified value, and its slack against
/// the largest diagonal entry.
const LARGEST_EIGENVALUE_TOLERANCE: f64 = 1e-11;

/// `λ_max` of the symmetric `h` by Lanczos with full reorthogonalisation, O(k·n²) for k
/// steps instead of an eigen-decomposition's O(n³) with its large constant. The top
/// Ritz value `θ ≤ λ_max` is accepted once it has settled (two successive values within
/// 1e-13 relative) at no less than `h`'s largest diagonal entry (a lower bound on
/// `λ_max`: a value settled below it belongs to another eigenvalue, e.g. for a start
/// with no weight on the top eigenvector); at an invariant subspace or the last step
/// only if `θ(1 + tol)·I − h` has a Cholesky factor (then `λ_max ≤ θ(1 + tol)`). A
/// settled value costs no factorisation: on the 2,151 decisions of `twolink paper` it
/// was the value that factorisation certified, every time. `None` if no value is
/// accepted within n steps (the caller decomposes).
#[multiversion(targets("x86_64+avx2"))]
fn largest_eigenvalue(h: &DMatrix<f64>, lanczos: &mut [f64], scratch: &mut [f64]) -> Option<f64> {
    let n = h.nrows();
    let (basis, coefficients) = lanczos[..lanczos_len(n)].split_at_mut(n * (n + 1));
    let (alpha, beta) = coefficients.split_at_mut(n);
    let hs = h.as_slice();
    // A fixed start with no structure the Hessian's blocks could be orthogonal to.
    let mut norm = 0.0;
    for (i, v) in basis[..n].iter_mut().enumerate() {
        *v = 1.0 + ((i * 7919 + 13) % 101) as f64 / 101.0;
        norm += *v * *v;
    }
    let norm = norm.sqrt();
    basis[..n].iter_mut().for_each(|v| *v /= norm);
    let mut previous = f64::NEG_INFINITY;
    let largest_diagonal = (0..n)
        .map(|d| hs[d * n + d])
        .fold(f64::NEG_INFINITY, f64::max);
    for k in 0..n {
        let (done, next) = basis.split_at_mut((k + 1) * n);
        let q = &done[k * n..];
        let w = &mut next[..n];
        symmetric_product(hs, q, w);
        // The dot products in four lanes ([`lane_dot`]), not one chain of n dependent
        // additions each.
        alpha[k] = lane_dot(w, q);
        // Classical Gram–Schmidt against every basis vector, twice.
        for _ in 0..2 {
            for j in 0..=k {
                let qj = &done[j * n..(j + 1) * n];
                let c = lane_dot(w, qj);
                w.iter_mut().zip(qj).for_each(|(a, b)| *a -= c * b);
            }
        }
        beta[k] = lane_dot(w, w).sqrt();
        let theta = largest_tridiagonal_eigenvalue(&alpha[..=k], &beta[..k]);
        let invariant = beta[k] <= f64::EPSILON * theta.abs().max(f64::MIN_POSITIVE);
        let settled = theta - previous <= 1e-13 * theta.abs();
        if settled && theta * (1.0 + LARGEST_EIGENVALUE_TOLERANCE) >= largest_diagonal {
            return Some(theta);
        }
        // (a Cholesky, n³/6)
        if (invariant || k + 1 == n) && certified_upper_bound(h, theta, scratch) {
            return Some(theta);
        }
        if invariant {
            return None;
        }
        previous = theta;
        w.iter_mut().for_each(|v| *v /= beta[k]);
    }
    None
}

/// `w ← H q` for `H` (column-major, order `q.len()`): each entry summed over the
/// columns in ascending order, four columns a pass over `w` (a quarter of the loads and
/// stores of one column a pass; the same sums).
#[inline(always)] // into the AVX2 copy of `largest_eigenvalue`
fn symmetric_product(h: &[f64], q: &[f64], w: &mut [f64]) {
    let n = q.len();
    w.fill(0.0);
    let mut columns = h.chunks_exact(n).zip(q);
    let blocks = n / 4;
    for _ in 0..blocks {
        let mut next = || columns.next().expect("four columns left");
        let ((c0, &q0), (c1, &q1), (c2, &q2), (c3, &q3)) = (next(), next(), next(), next());
        let entries = w.iter_mut().zip(c0).zip(c1).zip(c2).zip(c3);
        for ((((wi, a0), a1), a2), a3) in entries {
            *wi = (((*wi + a0 * q0) + a1 * q1) + a2 * q2) + a3 * q3;
        }
    }
    for (column, &qj) in columns {
        for (wi, hij) in w.iter_mut().zip(column) {
            *wi += hij * qj;
        }
    }
}

/// Whether `θ(1 + tol)·I − h` has a Cholesky factor, i.e. `λ_max(h) < θ(1 + tol)`.
fn certified_upper_bound(h: &DMatrix<f64>, theta: f64, scratch: &mut [f64]) -> bool {
    has_cholesky(
        h,
        -1.0,
        theta * (1.0 + LARGEST_EIGENVALUE_TOLERANCE),
        scratch,
    )
}

/// The largest eigenvalue of the symmetric tridiagonal matrix with diagonal `alpha` and
/// off-diagonal `beta`, by bisection on Sturm counts (to the last bits of its scale).
fn largest_tridiagonal_eigenvalue(alpha: &[f64], beta: &[f64]) -> f64 {
    let k = alpha.len();
    // Gershgorin's interval holds every eigenvalue.
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..k {
        let radius = if i > 0 { beta[i - 1].abs() } else { 0.0 }
            + if i + 1 < k { beta[i].abs() } else { 0.0 };
        lo = lo.min(alpha[i] - radius);
        hi = hi.max(alpha[i] + radius);
    }
    let scale = lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE);
    // Eigenvalues below x: the negative pivots of T − xI's LDLᵀ.
    let below = |x: f64| {
        let mut count = 0;
        let mut d = 1.0;
        for i in 0..k {
            let off = if i > 0 {
                beta[i - 1] * beta[i - 1] / d
            } else {
                0.0
            };
            d = alpha[i] - x - off;
            if d == 0.0 {
                d = -f64::EPSILON * scale;
            }
            if d < 0.0 {
                count += 1;
            }
        }
        count
    };
    // Invariant: fewer than k eigenvalues below `lo`, all k below `hi`.
    lo -= f64::EPSILON * scale;
    hi += f64::EPSILON * scale;
    for _ in 0..128 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi || hi - lo <= 2.0 * f64::EPSILON * scale {
            break;
        }
        if below(mid) == k {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

#[cfg(test)]
mod tests {
    use super::{largest_eigenvalue, regularization, LARGEST_EIGENVALUE_TOLERANCE};
    use nalgebra::DMatrix;

    /// A symmetric positive semi-definite matrix with a wide spectrum: GᵀG for a fixed
    /// pseudo-random G of rank `rank` (rank < n: singular), plus `ridge`·I.
    fn gram(n: usize, rank: usize, ridge: f64, seed: u64) -> DMatrix<f64> {
        let mut rng = twolink_testkit::Rng::new(seed);
        let g = DMatrix::from_fn(rank, n, |i, _| {
            rng.uniform(-0.5, 0.5) * 10f64.powi((i % 7) as i32 - 3)
        });
        g.transpose() * &g + DMatrix::identity(n, n) * ridge
    }

    fn eigen_max(h: &DMatrix<f64>) -> f64 {
        twolink_lti::bounded::symmetric_eigenvalues(h)
            .unwrap()
            .max()
    }

    #[test]
    fn lanczos_largest_eigenvalue_matches_the_decomposition() {
        for (n, rank, ridge, seed) in [
            (80, 80, 1e-3, 1),
            (80, 30, 0.0, 2),
            (40, 40, 1.0, 3),
            (10, 3, 1e-9, 4),
            (1, 1, 0.0, 5),
        ] {
            let h = gram(n, rank, ridge, seed);
            let mut lanczos = vec![0.0; super::lanczos_len(n)];
            let mut scratch = vec![0.0; n * n];
            let got = largest_eigenvalue(&h, &mut lanczos, &mut scratch).unwrap();
            let want = eigen_max(&h);
            assert!(
                (got - want).abs() <= 2.0 * LARGEST_EIGENVALUE_TOLERANCE * want,
                "n {n} rank {rank}: {got} vs {want}"
            );
        }
    }

    /// A top eigenvector orthogonal to the start vector: in exact arithmetic Lanczos stays
    /// in an invariant subspace below λ_max (θ = 1 here, λ_max = 10). Whatever rounding
    /// makes of it, no value below λ_max is certified: the answer is λ_max or `None`
    /// (the caller decomposes).
    #[test]
    fn no_ritz_value_below_the_largest_eigenvalue_is_certified() {
        let n = 6;
        let mut lanczos = vec![0.0; super::lanczos_len(n)];
        let mut scratch = vec![0.0; n * n];
        // The start vector's first two entries (see `largest_eigenvalue`).
        let start = |i: usize| 1.0 + ((i * 7919 + 13) % 101) as f64 / 101.0;
        let mut u = nalgebra::DVector::zeros(n);
        u[0] = start(1);
        u[1] = -start(0);
        u /= u.norm();
        let h = DMatrix::identity(n, n) + &u * u.transpose() * 9.0;
        if let Some(got) = largest_eigenvalue(&h, &mut lanczos, &mut scratch) {
            assert!(
                (got - 10.0).abs() <= 2.0 * LARGEST_EIGENVALUE_TOLERANCE * 10.0,
                "{got}"
            );
        }
        // θ = 1 itself is refused by the certificate.
        assert!(!super::certified_upper_bound(&h, 1.0, &mut scratch));
        // The rule still gives the decomposition's answer: λ_min = 1 > δ, nothing added.
        assert_eq!(regularization(&h, &mut scratch, &mut lanczos), 0.0);
    }

    /// The regularisation rule against its definition on singular and regular
    /// Hessians: δ = 10√ε·max(1, λ_max) when λ_min < δ, else 0.
    #[test]
    fn regularization_follows_the_eigenvalue_rule() {
        for (n, rank, ridge, seed) in [(80, 30, 0.0, 7), (80, 80, 1e-2, 8), (20, 19, 0.0, 9)] {
            let h = gram(n, rank, ridge, seed);
            let eig = twolink_lti::bounded::symmetric_eigenvalues(&h).unwrap();
            let delta = 10.0 * f64::EPSILON.sqrt() * eig.max().max(1.0);
            let want = if eig.min() < delta { delta } else { 0.0 };
            let mut lanczos = vec![0.0; super::lanczos_len(n)];
            let mut scratch = vec![0.0; n * n];
            let got = regularization(&h, &mut scratch, &mut lanczos);
            assert!(
                (got - want).abs() <= 2.0 * LARGEST_EIGENVALUE_TOLERANCE * want,
                "n {n} rank {rank}: {got} vs {want}"
            );
        }
    }
}
