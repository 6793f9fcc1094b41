//! Small dense linear-algebra kernels the identification needs and nalgebra does not
//! offer in streaming form: a row-streamed Householder QR (the R factor of a tall
//! matrix whose rows arrive one at a time), a Cholesky factorisation that reports its
//! weakest pivot, sorted SVDs and least squares by SVD.

use nalgebra::DMatrix;

/// Which code the SIMD-sensitive kernels (the Householder sweeps of a [`StreamingQr`],
/// the Gram pass's lagged products) run: the portable loops; the same loops compiled
/// for AVX2, which the compiler vectorises four wide without changing an operation (Rust
/// never fuses a multiply and an add, nor reassociates a sum); or hand-written AVX-512
/// ones doing the same operations in the same order. Chosen at run time
/// (`Kernel::detect`); tests compare every kernel the CPU runs with the portable one bit
/// for bit. The field is private, so a kernel exists only where the CPU runs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kernel {
    simd: Simd,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))] // SIMD kernels: x86_64 only
enum Simd {
    Portable,
    Avx2,
    Avx512,
}

impl Kernel {
    /// The fastest kernel this CPU runs.
    pub fn detect() -> Self {
        *Self::available().last().expect("the portable kernel")
    }

    /// The portable build (every CPU).
    pub fn portable() -> Self {
        Kernel {
            simd: Simd::Portable,
        }
    }

    /// Every kernel this CPU runs, slowest (the portable one) first.
    pub fn available() -> Vec<Self> {
        #[allow(unused_mut)] // pushed to on x86_64 only
        let mut kernels = vec![Self::portable()];
        #[cfg(target_arch = "x86_64")]
        for (simd, present) in [
            (Simd::Avx2, std::arch::is_x86_feature_detected!("avx2")),
            (Simd::Avx512, std::arch::is_x86_feature_detected!("avx512f")),
        ] {
            if present {
                kernels.push(Kernel { simd });
            }
        }
        kernels
    }

    /// Whether this is the AVX-512 build.
    pub fn is_avx512(self) -> bool {
        self.simd == Simd::Avx512
    }

    /// Whether this is the AVX2 build of the portable loops.
    pub fn is_avx2(self) -> bool {
        self.simd == Simd::Avx2
    }
}

/// The upper-triangular factor `R` of a tall matrix `Φ = Q R` whose rows arrive one at
/// a time, kept in O(p²) memory whatever the number of rows.
///
/// Rows are buffered in blocks of [`StreamingQr::BLOCK`] and each block is folded into
/// `R` by `p` Householder reflections of `[R; block]` (Golub & Van Loan, *Matrix
/// Computations*, 4th ed., §5.2.2 and §6.5.3 "updating the QR factorisation by adding
/// rows"). This never forms `ΦᵀΦ`, so the accuracy of `R` is that of a backward-stable QR
/// of `Φ`: the squaring of the condition number that the Gram matrix suffers is avoided.
/// Cost: `2 p²` flops per row.
#[derive(Debug, Clone)]
pub struct StreamingQr {
    p: usize,
    /// `R`, p × p, column-major; only the upper triangle is meaningful.
    r: Vec<f64>,
    /// Buffered rows, column-major `BLOCK × p` (column j holds entry j of each row).
    buf: Vec<f64>,
    nbuf: usize,
    rows: usize,
    kernel: Kernel,
}

impl StreamingQr {
    /// Rows folded in per Householder sweep: large enough to amortise the sweep over
    /// `R`, small enough for the block to stay in the L2 cache for p ≲ 200.
    pub const BLOCK: usize = 64;

    pub fn new(p: usize) -> Self {
        Self::with_kernel(p, Kernel::detect())
    }

    /// [`StreamingQr::new`] whose sweeps run on `kernel` (the same bits on every kernel).
    pub fn with_kernel(p: usize, kernel: Kernel) -> Self {
        StreamingQr {
            p,
            r: vec![0.0; p * p],
            buf: vec![0.0; Self::BLOCK * p],
            nbuf: 0,
            rows: 0,
            kernel,
        }
    }

    /// Number of rows added so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Append one row of length `p`.
    pub fn push_row(&mut self, row: &[f64]) {
        debug_assert_eq!(row.len(), self.p);
        let b = Self::BLOCK;
        for (j, &v) in row.iter().enumerate() {
            self.buf[j * b + self.nbuf] = v;
        }
        self.nbuf += 1;
        self.rows += 1;
        if self.nbuf == b {
            self.flush();
        }
    }

    /// Append `count` rows that `fill(cols, stride)` writes straight into the block
    /// buffer, entry j of row i at `cols[j * stride + i]`, without a copy of each row. A
    /// group of rows is never split between two blocks, so this is `count` calls of
    /// [`StreamingQr::push_row`] bit for bit when the block length is a multiple of
    /// `count` (the regressions push the l rows of a sample together: l = 1, 2, 4, …);
    /// a group longer than a block (more than 64 outputs) is staged and pushed row by
    /// row.
    pub fn push_rows_with(&mut self, count: usize, fill: impl FnOnce(&mut [f64], usize)) {
        let (b, p) = (Self::BLOCK, self.p);
        if count > b {
            let mut staged = vec![0.0; count * p];
            fill(&mut staged, count);
            let mut row = vec![0.0; p];
            for i in 0..count {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = staged[j * count + i];
                }
                self.push_row(&row);
            }
            return;
        }
        if self.nbuf + count > b {
            self.flush();
        }
        fill(&mut self.buf[self.nbuf..], b);
        self.nbuf += count;
        self.rows += count;
        if self.nbuf == b {
            self.flush();
        }
    }

    /// Fold the buffered rows into `R`.
    fn flush(&mut self) {
        let (p, nb) = (self.p, self.nbuf);
        if nb == 0 {
            return;
        }
        self.nbuf = 0;
        #[cfg(target_arch = "x86_64")]
        match self.kernel.simd {
            // SAFETY: an AVX-512 `Kernel` is only made where the CPU has AVX-512F
            // (`Kernel::available`; its field is private).
            Simd::Avx512 => unsafe { avx512::householder_sweep(p, nb, &mut self.r, &mut self.buf) },
            // SAFETY: likewise, an AVX2 `Kernel` only where the CPU has AVX2.
            Simd::Avx2 => unsafe { householder_sweep_avx2(p, nb, &mut self.r, &mut self.buf) },
            Simd::Portable => householder_sweep(p, nb, &mut self.r, &mut self.buf),
        }
        #[cfg(not(target_arch = "x86_64"))]
        householder_sweep(p, nb, &mut self.r, &mut self.buf);
    }
}

/// [`householder_sweep`] compiled for AVX2: the same source, vectorised four wide.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn householder_sweep_avx2(p: usize, nb: usize, r: &mut [f64], buf: &mut [f64]) {
    householder_sweep(p, nb, r, buf)
}

/// The reflector of column k of a sweep: given `r_kk` = α, the block's part `vk` of the
/// column and its squared norm, turns `vk` into the reflector's tail and `r_kk` into β
/// and returns τ, or `None` (nothing to reflect) when `norm2` is 0. H = I − τ v vᵀ with
/// v = [1; vk / (α − β)] maps [α; vk] to [β; 0]. Shared by both sweeps (the same bits).
#[inline(always)]
fn reflector(r_kk: &mut f64, vk: &mut [f64], norm2: f64) -> Option<f64> {
    if norm2 == 0.0 {
        return None;
    }
    let alpha = *r_kk;
    let beta = -alpha.signum_nonzero() * (alpha * alpha + norm2).sqrt();
    let scale = 1.0 / (alpha - beta);
    for x in vk.iter_mut() {
        *x *= scale;
    }
    *r_kk = beta;
    Some((beta - alpha) / beta)
}

/// Fold `nb` rows, buffered column-major in `buf` (`BLOCK` entries a column), into the
/// p × p column-major `r` by one Householder reflector per column. Always inlined, with
/// [`dot`] and [`axpy`], so that [`householder_sweep_avx2`] compiles all of it for AVX2.
#[inline(always)]
fn householder_sweep(p: usize, nb: usize, r: &mut [f64], buf: &mut [f64]) {
    let b = StreamingQr::BLOCK;
    for k in 0..p {
        let (head, tail) = buf.split_at_mut((k + 1) * b);
        let vk = &mut head[k * b..k * b + nb];
        // Eight partial sums ([`dot`]): a single running sum is a chain of BLOCK
        // dependent additions per column, which dominated the sweep.
        let Some(tau) = reflector(&mut r[k * p + k], vk, dot(vk, vk)) else {
            continue;
        };
        for j in (k + 1)..p {
            let cj = &mut tail[(j - k - 1) * b..(j - k - 1) * b + nb];
            let dot = r[j * p + k] + dot(vk, cj);
            let t = tau * dot;
            r[j * p + k] -= t;
            axpy(-t, vk, cj);
        }
    }
}

impl StreamingQr {
    /// The R factor (p × p upper triangular), with rows signed so that the diagonal is
    /// non-negative (this fixes the sign freedom of QR, making R equal to the transposed
    /// Cholesky factor of ΦᵀΦ).
    pub fn finish(mut self) -> DMatrix<f64> {
        self.flush();
        let p = self.p;
        let mut r = DMatrix::from_column_slice(p, p, &self.r);
        for i in 0..p {
            for j in 0..i {
                r[(i, j)] = 0.0;
            }
            if r[(i, i)] < 0.0 {
                for j in i..p {
                    r[(i, j)] = -r[(i, j)];
                }
            }
        }
        r
    }
}

trait SignumNonzero {
    fn signum_nonzero(self) -> f64;
}
impl SignumNonzero for f64 {
    /// `signum` with `+1` for `±0` (Householder picks the sign that avoids cancellation).
    fn signum_nonzero(self) -> f64 {
        if self < 0.0 {
            -1.0
        } else {
            1.0
        }
    }
}

/// Set the entries smaller in magnitude than the smallest normal double (2.2e-308) to
/// zero, as a CPU's flush-to-zero mode would.
///
/// The free response of a stable system (the x0 regressors C Aᵏ, a state whose input is
/// zero) decays into subnormal numbers and stays there: rounding keeps a few units of the
/// smallest subnormal alive instead of reaching 0, and every arithmetic operation on a
/// subnormal costs ~100 cycles on x86. On the 1 M-sample bench data that made the B/x0
/// pass several times slower. A value below 2.2e-308 next to signals of order 1e-300
/// or more changes no sum, product or norm it enters, so results are unaffected.
#[inline(always)]
pub fn flush_subnormals(values: &mut [f64]) {
    for v in values {
        // Branch-free (a compare and a mask), so the loop vectorises.
        *v = if v.abs() < f64::MIN_POSITIVE { 0.0 } else { *v };
    }
}

/// Dot product with eight independent accumulators, so the compiler vectorises it
/// without fast-math and the rounding error grows like √(n/8) rather than n.
#[inline(always)]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// `y += alpha x`.
#[inline(always)]
pub fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// `out = Σ_q coef[q] · rows[q]` for the rows (each `out.len()` long, row-major in `rows`)
/// whose coefficient is non-zero, summed in the order q = 0, 1, … exactly like repeated
/// [`axpy`] into a zeroed `out` (so the result is bit for bit the same), but with each
/// block of 8 outputs accumulated in registers instead of stored and reloaded per row:
/// the kernel of the B/x0 regressors (`estimate::estimate_b_d_x0`), where `out` is short
/// (n(1 + m) entries) and the reload latency dominated.
// Always inlined: it is the whole step of the simulation loops, called once or a few
// times per sample, and the call dominated its ~50 flops.
#[inline(always)]
pub fn combine_rows(coef: &[f64], rows: &[f64], out: &mut [f64]) {
    let width = out.len();
    // A width up to 8 (the simulation's n + l) is one block: one pass over the
    // coefficients instead of one per block of 4, 2, 1.
    match width {
        3 => return combine_block::<3>(coef, rows, width, 0, out),
        5 => return combine_block::<5>(coef, rows, width, 0, out),
        6 => return combine_block::<6>(coef, rows, width, 0, out),
        7 => return combine_block::<7>(coef, rows, width, 0, out),
        _ => {}
    }
    let mut c0 = 0;
    // Blocks of 8, then 4, 2, 1: every block is a fixed-size array the compiler keeps in
    // registers (a width of 12, the arm's n(1 + m), is one block of 8 and one of 4).
    while c0 + 8 <= width {
        combine_block::<8>(coef, rows, width, c0, out);
        c0 += 8;
    }
    for b in [4, 2, 1] {
        if c0 + b <= width {
            match b {
                4 => combine_block::<4>(coef, rows, width, c0, out),
                2 => combine_block::<2>(coef, rows, width, c0, out),
                _ => combine_block::<1>(coef, rows, width, c0, out),
            }
            c0 += b;
        }
    }
}

/// Entries `c0 .. c0 + B` of [`combine_rows`].
#[inline(always)]
fn combine_block<const B: usize>(
    coef: &[f64],
    rows: &[f64],
    width: usize,
    c0: usize,
    out: &mut [f64],
) {
    let mut acc = [0.0f64; B];
    for (q, &a) in coef.iter().enumerate() {
        if a != 0.0 {
            let src: &[f64; B] = rows[q * width + c0..q * width + c0 + B]
                .try_into()
                .expect("B entries");
            for (sum, &v) in acc.iter_mut().zip(src) {
                *sum += a * v;
            }
        }
    }
    out[c0..c0 + B].copy_from_slice(&acc);
}

/// [`householder_sweep`] with AVX-512 dot products: the dot products of one reflector
/// with four columns at a time share each load of the reflector and are four
/// independent chains of additions (one [`dot`] at a time waits on its own chain, the
/// sweep's bottleneck). Each is still [`dot`] operation for operation — lane k of its
/// accumulator is that function's `acc[k]`, reduced by the same tree, the tail added in
/// index order, no fused multiply-add — and the element-wise scaling and updates are the
/// portable loops (same operations, compiled for AVX-512 here).
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512 {
    use super::StreamingQr;
    use std::arch::x86_64::{
        __m512d, _mm256_add_pd, _mm256_castpd256_pd128, _mm256_extractf128_pd, _mm512_add_pd,
        _mm512_castpd512_pd256, _mm512_extractf64x4_pd, _mm512_mul_pd, _mm512_setr_pd,
        _mm512_setzero_pd, _mm_add_sd, _mm_cvtsd_f64, _mm_hadd_pd, _mm_unpackhi_pd,
    };

    /// Columns whose dot products with the reflector are computed together.
    const TILE: usize = 4;

    /// [`super::householder_sweep`], the same bits.
    #[target_feature(enable = "avx512f")]
    pub(crate) fn householder_sweep(p: usize, nb: usize, r: &mut [f64], buf: &mut [f64]) {
        let b = StreamingQr::BLOCK;
        for k in 0..p {
            let (head, tail) = buf.split_at_mut((k + 1) * b);
            let vk = &mut head[k * b..k * b + nb];
            let [norm2] = dots::<1>(vk, [&*vk]);
            let Some(tau) = super::reflector(&mut r[k * p + k], vk, norm2) else {
                continue;
            };
            let vk = &*vk;
            let mut j = k + 1;
            while j < p {
                let width = if j + TILE <= p { TILE } else { 1 };
                let col = |j: usize| (j - k - 1) * b..(j - k - 1) * b + nb;
                let sums: [f64; TILE] = if width == TILE {
                    dots::<TILE>(vk, std::array::from_fn(|t| &tail[col(j + t)]))
                } else {
                    let [s] = dots::<1>(vk, [&tail[col(j)]]);
                    [s, 0.0, 0.0, 0.0]
                };
                for (t, sum) in sums.iter().enumerate().take(width) {
                    let dot = r[(j + t) * p + k] + sum;
                    let step = tau * dot;
                    r[(j + t) * p + k] -= step;
                    // `axpy` written out: compiled here with AVX-512 (same bits).
                    let alpha = -step;
                    for (yi, xi) in tail[col(j + t)].iter_mut().zip(vk) {
                        *yi += alpha * xi;
                    }
                }
                j += width;
            }
        }
    }

    /// `[dot(v, cols[0]), …]`, each exactly [`super::dot`].
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn dots<const T: usize>(v: &[f64], cols: [&[f64]; T]) -> [f64; T] {
        let n = v.len();
        let vc = v.as_chunks::<8>().0;
        let cc: [&[[f64; 8]]; T] = std::array::from_fn(|t| cols[t][..n].as_chunks::<8>().0);
        let mut acc = [_mm512_setzero_pd(); T];
        for (c, vb) in vc.iter().enumerate() {
            let a = load(vb);
            for t in 0..T {
                acc[t] = _mm512_add_pd(acc[t], _mm512_mul_pd(a, load(&cc[t][c])));
            }
        }
        std::array::from_fn(|t| {
            let mut s = reduce(acc[t]);
            for i in 8 * vc.len()..n {
                s += v[i] * cols[t][i];
            }
            s
        })
    }

    /// Eight values into a register (one unaligned load once compiled).
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(crate) fn load(v: &[f64; 8]) -> __m512d {
        _mm512_setr_pd(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7])
    }

    /// `((c0 + c4) + (c1 + c5)) + ((c2 + c6) + (c3 + c7))`: [`super::dot`]'s reduction.
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(crate) fn reduce(c: __m512d) -> f64 {
        // [c0 + c4, c1 + c5, c2 + c6, c3 + c7]
        let v = _mm256_add_pd(_mm512_castpd512_pd256(c), _mm512_extractf64x4_pd::<1>(c));
        // [v0 + v1, v2 + v3]
        let h = _mm_hadd_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd::<1>(v));
        _mm_cvtsd_f64(_mm_add_sd(h, _mm_unpackhi_pd(h, h)))
    }
}

/// Lower Cholesky factor of a symmetric positive (semi)definite matrix, `G = L Lᵀ`,
/// together with the smallest ratio `d_k / G_kk` of a pivot to its diagonal entry.
///
/// That ratio is `1 − R²_k`, one minus the squared multiple correlation of row k of the
/// data with the rows before it; it measures how many digits the Gram route has lost in
/// row k. Returns `None` when a pivot is not positive (G numerically singular).
pub fn cholesky_with_pivot_ratio(g: &DMatrix<f64>) -> Option<(DMatrix<f64>, f64)> {
    let n = g.nrows();
    let mut l = DMatrix::<f64>::zeros(n, n);
    let mut min_ratio = f64::INFINITY;
    for j in 0..n {
        let mut d = g[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return None;
        }
        let gjj = g[(j, j)];
        min_ratio = min_ratio.min(d / gjj);
        let djj = d.sqrt();
        l[(j, j)] = djj;
        for i in (j + 1)..n {
            let mut s = g[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / djj;
        }
    }
    Some((l, min_ratio))
}

/// Thin SVD `M = U diag(s) Vᵀ` with singular values sorted in decreasing order.
///
/// Never hangs: nalgebra's `svd()` iterates until convergence, which a matrix with a NaN
/// or ±inf entry never reaches. Such a matrix (or one that does not converge within
/// [`twolink_lti::bounded::SWEEPS_PER_ROW`] sweeps per row) gives all-NaN factors, which the callers check
/// (`Decomposition::compute` refuses non-finite singular values by name).
pub fn sorted_svd(m: &DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>, DMatrix<f64>) {
    let k = m.nrows().min(m.ncols());
    let failed = || {
        (
            DMatrix::from_element(m.nrows(), k, f64::NAN),
            vec![f64::NAN; k],
            DMatrix::from_element(m.ncols(), k, f64::NAN),
        )
    };
    let Ok(svd) = twolink_lti::bounded::svd(m, true, true) else {
        return failed();
    };
    let u = svd.u.expect("requested U");
    let vt = svd.v_t.expect("requested Vᵀ");
    let s = svd.singular_values;
    let mut idx: Vec<usize> = (0..s.len()).collect();
    idx.sort_by(|&a, &b| s[b].total_cmp(&s[a]));
    let us = DMatrix::from_fn(u.nrows(), idx.len(), |i, j| u[(i, idx[j])]);
    let vs = DMatrix::from_fn(vt.ncols(), idx.len(), |i, j| vt[(idx[j], i)]);
    (us, idx.iter().map(|&k| s[k]).collect(), vs)
}

/// Minimum-norm least-squares solution of `A X = B` by SVD, discarding singular values
/// below `rcond · σ_max` (a pseudo-inverse, Golub & Van Loan §5.5.4).
pub fn lstsq(a: &DMatrix<f64>, b: &DMatrix<f64>, rcond: f64) -> DMatrix<f64> {
    let (u, s, v) = sorted_svd(a);
    let smax = s.first().copied().unwrap_or(0.0);
    let mut x = DMatrix::zeros(a.ncols(), b.ncols());
    for (k, &sk) in s.iter().enumerate() {
        if sk <= rcond * smax || sk == 0.0 {
            break;
        }
        let coef = u.column(k).transpose() * b / sk;
        x += v.column(k) * coef;
    }
    x
}

/// Pseudo-inverse by SVD with relative cut-off `rcond`.
pub fn pinv(a: &DMatrix<f64>, rcond: f64) -> DMatrix<f64> {
    lstsq(a, &DMatrix::identity(a.nrows(), a.nrows()), rcond)
}

/// Solve the upper-triangular least-squares system left by a [`StreamingQr`] of the
/// augmented matrix `[Φ | y₁ … y_r]`: the leading p × p block `R₁₁` and the next r
/// columns `R₁₂` give `θ = R₁₁⁻¹ R₁₂` (by SVD of R₁₁, so a rank-deficient Φ gets the
/// minimum-norm solution instead of a division by zero).
pub fn solve_augmented(r: &DMatrix<f64>, p: usize, rcond: f64) -> DMatrix<f64> {
    let r11 = r.view((0, 0), (p, p)).into_owned();
    let r12 = r.view((0, p), (p, r.ncols() - p)).into_owned();
    lstsq(&r11, &r12, rcond)
}

/// Spectral radius (largest eigenvalue modulus) of a square matrix; NaN when the
/// (bounded) eigenvalue iteration does not converge.
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    twolink_lti::bounded::spectral_radius(a).unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streaming_qr_matches_gram_cholesky() {
        // Φ: 300 × 5 deterministic, well conditioned. RᵀR must equal ΦᵀΦ.
        let phi = DMatrix::from_fn(300, 5, |i, j| {
            ((i * 7 + j * 13) % 17) as f64 - 8.0 + 0.1 * (i as f64).sin() * (j + 1) as f64
        });
        let mut qr = StreamingQr::new(5);
        for i in 0..300 {
            let row: Vec<f64> = phi.row(i).iter().copied().collect();
            qr.push_row(&row);
        }
        let r = qr.finish();
        let gram = phi.transpose() * &phi;
        let diff = (r.transpose() * &r - &gram).abs().max();
        assert!(diff < 1e-9 * gram.abs().max(), "RᵀR - ΦᵀΦ = {diff}");
        let (l, ratio) = cholesky_with_pivot_ratio(&gram).unwrap();
        assert!(ratio > 0.0 && ratio <= 1.0);
        // Same factor up to rounding (both have non-negative diagonals).
        assert!((l.transpose() - &r).abs().max() < 1e-8 * r.abs().max());
    }

    #[test]
    fn rows_pushed_in_groups_are_the_rows_pushed_one_by_one() {
        // Groups of 1, 2 and 4 rows (block boundaries fall between groups): the same
        // bits as push_row; groups of 3 and of 100 (longer than a block): the same R to
        // rounding.
        let mut rng = twolink_testkit::Rng::new(0x9E37_79B9_7F4A_7C15u64);
        let mut next = move || rng.uniform(-0.5, 0.5);
        let p = 7;
        let rows: Vec<Vec<f64>> = (0..600).map(|_| (0..p).map(|_| next()).collect()).collect();
        let mut one_by_one = StreamingQr::new(p);
        for row in &rows {
            one_by_one.push_row(row);
        }
        let reference = one_by_one.finish();
        for group in [1, 2, 4, 3, 100] {
            let mut grouped = StreamingQr::new(p);
            for chunk in rows.chunks(group) {
                grouped.push_rows_with(chunk.len(), |cols, stride| {
                    for (i, row) in chunk.iter().enumerate() {
                        for (j, &v) in row.iter().enumerate() {
                            cols[j * stride + i] = v;
                        }
                    }
                });
            }
            assert_eq!(grouped.rows(), rows.len());
            let r = grouped.finish();
            if StreamingQr::BLOCK.is_multiple_of(group) {
                assert_eq!(r, reference, "group of {group}");
            } else {
                let err = (&r - &reference).abs().max() / reference.abs().max();
                assert!(err < 1e-13, "group of {group}: relative difference {err:e}");
            }
        }
    }

    #[test]
    fn streaming_qr_simd_sweeps_give_the_portable_bits() {
        // 1000 random rows of 15 (15 full blocks and a partial one, columns of very
        // different scales, one column zero as a decayed x0 column): R must have the
        // same bits on every kernel this CPU runs.
        let kernels = Kernel::available();
        if kernels.len() == 1 {
            eprintln!("no AVX2 or AVX-512 on this CPU: only the portable kernel exists");
        }
        let mut rng = twolink_testkit::Rng::new(0x2545_F491_4F6C_DD1Du64);
        let mut next = move || rng.uniform(-0.5, 0.5);
        let p = 15;
        let rows: Vec<Vec<f64>> = (0..1000)
            .map(|_| {
                (0..p)
                    .map(|j| {
                        if j == 2 {
                            0.0
                        } else {
                            next() * 10f64.powi(j as i32 % 5 - 2)
                        }
                    })
                    .collect()
            })
            .collect();
        let bits = |kernel: Kernel| {
            let mut qr = StreamingQr::with_kernel(p, kernel);
            for row in &rows {
                qr.push_row(row);
            }
            qr.finish().iter().map(|f| f.to_bits()).collect::<Vec<_>>()
        };
        let portable = bits(Kernel::portable());
        for kernel in &kernels[1..] {
            assert_eq!(bits(*kernel), portable, "{kernel:?}");
        }
    }

    #[test]
    fn combine_rows_is_bit_identical_to_repeated_axpy() {
        // Every width with a block of its own (3, 5, 6, 7) and those split into blocks,
        // zero coefficients skipped: every entry must have the same bits as the
        // zero-filled `axpy` loop it replaces.
        let mut rng = twolink_testkit::Rng::new(0x9E37_79B9_7F4A_7C15u64);
        let mut next = move || rng.uniform(-0.5, 0.5);
        for width in 1..=17 {
            let nrows = 5;
            let rows: Vec<f64> = (0..nrows * width).map(|_| next() * 1e3).collect();
            let coef: Vec<f64> = (0..nrows)
                .map(|q| if q == 2 { 0.0 } else { next() })
                .collect();
            let mut expected = vec![0.0; width];
            for (q, &a) in coef.iter().enumerate() {
                if a != 0.0 {
                    axpy(a, &rows[q * width..(q + 1) * width], &mut expected);
                }
            }
            let mut got = vec![f64::NAN; width];
            combine_rows(&coef, &rows, &mut got);
            let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&expected), "width {width}");
        }
    }

    #[test]
    fn only_subnormals_are_flushed() {
        let tiny = f64::MIN_POSITIVE;
        let mut v = [
            tiny,
            -tiny,
            tiny / 2.0,
            -5e-324,
            1e-300,
            0.0,
            f64::INFINITY,
            f64::NAN,
        ];
        flush_subnormals(&mut v);
        assert_eq!(&v[..6], &[tiny, -tiny, 0.0, 0.0, 1e-300, 0.0]);
        assert!(
            v[6] == f64::INFINITY && v[7].is_nan(),
            "non-finite values are kept"
        );
    }

    #[test]
    fn lstsq_solves_overdetermined_exactly() {
        let a = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 1.0, 1.0, 1.0, 2.0, 1.0, 3.0]);
        let x_true = DMatrix::from_row_slice(2, 1, &[0.5, -2.0]);
        let b = &a * &x_true;
        let x = lstsq(&a, &b, 1e-12);
        assert!((x - x_true).abs().max() < 1e-12);
    }
}
