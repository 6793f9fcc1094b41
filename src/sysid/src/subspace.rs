//! The subspace step: the R factor of the block-Hankel data matrix (streamed), the
//! weighted SVD that exposes the extended observability matrix Γᵢ, and the shift-invariance
//! estimate of A and C.
//!
//! Notation (Van Overschee & De Moor, *Subspace Identification for Linear Systems*,
//! 1996, hereafter VODM): horizon `i` block rows for the past and `i` for the future,
//! `m` inputs, `l` outputs, `M = N − 2i + 1` Hankel columns. The rows of the data matrix
//! are ordered
//!
//! ```text
//!     H = [ Uf ; Up ; Yp ; Yf ]       (i·m, i·m, i·l, i·l rows; Wp = [Up; Yp])
//! ```
//!
//! and factored `H / √M = L Q` with `L` lower triangular (q × q, q = 2i(m+l)) and `Q`
//! with orthonormal rows. Every projection of rows of H is then a small computation on
//! blocks of `L` (VODM §6.1.1), because `Q Qᵀ = I`:
//!
//! ```text
//!     L = [ L11  0    0  ]   rows Uf
//!         [ L21  L22  0  ]   rows Wp
//!         [ L31  L32  L33]   rows Yf
//! ```
//!
//! The matrix whose column space is Γᵢ (VODM Theorem 2, eq. 3.35; the unifying
//! theorem for N4SID, MOESP and CVA, Table 3.1):
//!
//! | method | W₁ O W₂ in L coordinates                                    | Γᵢ         |
//! |--------|--------------------------------------------------------------|------------|
//! | N4SID  | `Oᵢ = L32 L22⁺ [L21 L22]` (oblique projection Yf /_Uf Wp)     | `U₁ S₁^½`  |
//! | MOESP  | `Oᵢ Π_Uf⊥ = L32` (Verhaegen's PO-MOESP)                      | `U₁ S₁^½`  |
//! | CVA    | `(Yf Π_Uf⊥ Yfᵀ)^-½ L32`, with `Yf Π_Uf⊥ Yfᵀ = L32 L32ᵀ + L33 L33ᵀ` | `W₁⁻¹ U₁ S₁^½` |
//! | SSARX  | `(Ỹf Ỹfᵀ)^-½ (Ỹf / Wp)`, Ỹf the future outputs minus the high-order ARX predictor's known terms (Jansson 2003) | Γ̃ of Ã = A − KC |
//!
//! For SSARX, Γ̃ (of the predictor) gives the state map; A and C come from the
//! state-sequence regression of [`ssarx_a_c`]; B, D, x0 then follow by the same least
//! squares as for the other weightings.
//!
//! ## Computing L without storing H: the choice made
//!
//! Two routes give the same `L` (up to rounding):
//!
//! * **Gram + Cholesky** (the default, `Factorisation::Auto`): `G = H Hᵀ / M` is
//!   built from the lagged products Σₜ w(t) w(t+δ)ᵀ of the signals w = [u; y]
//!   (δ = 0…2i−1), exploiting the Hankel structure, plus O(i²) boundary corrections.
//!   This costs 2i(m+l)² multiply-adds per sample (640 for i = 20, m = l = 2) and is what
//!   makes 1 M samples take well under a second. Then `G = L Lᵀ`.
//! * **Streamed QR** (`Factorisation::Qr`): each Hankel column (a row of Hᵀ) is folded
//!   into R by Householder reflections ([`crate::linalg::StreamingQr`]); `L = Rᵀ`.
//!   Backward stable, 2q² flops per sample (51 200 for q = 160): ~80× slower.
//!
//! The Gram route squares the condition number of H: in the Cholesky factorisation the
//! pivot of row k equals `G_kk (1 − R²_k)`, where `R²_k` is the squared multiple
//! correlation of that row with the rows before it, and the pivot loses about
//! `log10(1/(1 − R²_k))` of the 16 digits. `Auto` therefore accepts the Cholesky factor
//! only when every pivot ratio is ≥ 1e-9 (so at least ~7 digits remain in the weakest
//! direction, which is far below the noise in any measured data) and otherwise falls back
//! to the streamed QR. Noise-free simulated data, where Yf is an exact linear function of
//! the other rows, always takes the QR route. This mirrors SLICOT IB01MD, which uses a
//! Cholesky factorisation of the correlation matrix and switches to QR when it fails.
//! Both routes need O(q²) memory, independent of N.

use crate::data::Segment;
use crate::linalg::{cholesky_with_pivot_ratio, lstsq, pinv, sorted_svd, Kernel, StreamingQr};
use crate::{Factorisation, Method, SysidError};
use nalgebra::DMatrix;

/// Smallest Cholesky pivot ratio `d_k / G_kk` that the `Auto` factorisation accepts.
pub const GRAM_PIVOT_RATIO_MIN: f64 = 1e-9;

/// Which factorisation actually produced the R factor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FactorisationUsed {
    GramCholesky,
    StreamedQr,
}

impl std::fmt::Display for FactorisationUsed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FactorisationUsed::GramCholesky => "Gram matrix (Hankel-structured) + Cholesky",
            FactorisationUsed::StreamedQr => "streamed Householder QR",
        })
    }
}

/// Phase 1 of the identification: the R factor and the weighted SVD.
///
/// Call [`Decomposition::singular_values`] to inspect the spectrum, then
/// [`Decomposition::observability`] / [`crate::realise`] for a chosen order.
#[derive(Debug, Clone)]
pub struct Decomposition {
    /// Horizon i (block rows of the past and of the future).
    pub horizon: usize,
    pub method: Method,
    pub nu: usize,
    pub ny: usize,
    /// Number of Hankel columns M = N − 2i + 1.
    pub columns: usize,
    pub factorisation: FactorisationUsed,
    /// Smallest Cholesky pivot ratio (when the Gram route was tried).
    pub gram_pivot_ratio: Option<f64>,
    /// Every Hankel row centred (a constant projected out), see `hankel_row_means`.
    pub rows_centred: bool,
    /// L (q × q lower triangular), rows ordered [Uf; Up; Yp; Yf].
    pub(crate) l: DMatrix<f64>,
    /// Left singular vectors U of W₁ O W₂ (i·l × i·l).
    u_svd: DMatrix<f64>,
    /// Singular values in decreasing order.
    sv: Vec<f64>,
    /// W₁⁻¹ (CVA) or None (identity).
    w1_inv: Option<DMatrix<f64>>,
    /// SSARX only: Θ with `Ỹf / Wp = Θ Wp` (i·l × i(m+l)); the state map is Γ̃⁺ Θ.
    pub(crate) ssarx_theta: Option<DMatrix<f64>>,
}

/// Rows of L for the time blocks `blocks` of the inputs (`inputs` = true) or outputs.
pub(crate) fn rows_of(
    lmat: &DMatrix<f64>,
    blocks: std::ops::Range<usize>,
    inputs: bool,
    (i, m, l): (usize, usize, usize),
) -> DMatrix<f64> {
    let (p0, np) = if inputs { (0, m) } else { (m, l) };
    let idx: Vec<usize> = blocks
        .flat_map(|a| (0..np).map(move |p| row_pos(a, p0 + p, i, m, l)))
        .collect();
    DMatrix::from_fn(idx.len(), lmat.ncols(), |r, c| lmat[(idx[r], c)])
}

/// `(X Xᵀ)^(±½)` of a row block by eigen/SVD, with eigenvalues floored at 1e-14 of the
/// largest (CVA and SSARX weightings).
fn sqrt_pair(cov: &DMatrix<f64>, what: &str) -> Result<(DMatrix<f64>, DMatrix<f64>), SysidError> {
    let (uc, sc, _) = sorted_svd(cov);
    let smax = sc.first().copied().unwrap_or(0.0);
    if smax.is_nan() || smax <= 0.0 {
        return Err(SysidError::Numerical(format!(
            "{what} weighting: the weighted future outputs are zero"
        )));
    }
    let floor = smax * 1e-14;
    let f = |p: f64| {
        DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            sc.len(),
            sc.iter().map(|&x| x.max(floor).powf(p)),
        ))
    };
    Ok((
        &uc * f(-0.5) * uc.transpose(),
        &uc * f(0.5) * uc.transpose(),
    ))
}

/// Position of signal `p` of w = [u; y] at block (time lag) `a` in the row order
/// [Uf; Up; Yp; Yf] of H.
#[inline]
pub(crate) fn row_pos(a: usize, p: usize, i: usize, m: usize, l: usize) -> usize {
    if p < m {
        if a >= i {
            (a - i) * m + p
        } else {
            i * m + a * m + p
        }
    } else {
        let c = p - m;
        if a < i {
            2 * i * m + a * l + c
        } else {
            2 * i * m + i * l + (a - i) * l + c
        }
    }
}

/// Chunk of samples processed at once by the Gram kernel (fits the L2 cache).
const CHUNK: usize = 4096;

/// The uncentred Gram matrix of one segment and horizon, accumulated once (the O(N) pass)
/// and shared by `run_split`'s two candidates: the centred Gram is derived from it
/// (`G − μ μᵀ`), so realising both row centrings reads the data once. Thread-safe (the
/// candidates run on two threads): the first caller computes, a concurrent one waits.
#[derive(Default)]
pub(crate) struct GramCache {
    gram: std::sync::OnceLock<(usize, usize, DMatrix<f64>)>,
}

impl GramCache {
    /// `G = H Hᵀ / M` with every row of H centred when `centre`. A cache serves one
    /// segment and horizon (checked by length and horizon).
    fn gram(&self, seg: &Segment, i: usize, centre: bool) -> DMatrix<f64> {
        let (len, horizon, g) = self
            .gram
            .get_or_init(|| (seg.len(), i, hankel_gram_uncentred(seg, i)));
        debug_assert!(
            *len == seg.len() && *horizon == i,
            "GramCache reused for another segment or horizon"
        );
        let mut g = g.clone();
        if centre {
            // Centre every Hankel row (G ← G − μ μᵀ): see `hankel_row_means`.
            let mu = hankel_row_means(seg, i);
            g -= &mu * mu.transpose();
        }
        g
    }
}

/// `G = H Hᵀ / M` in the row order [Uf; Up; Yp; Yf], from lagged products.
fn hankel_gram_uncentred(seg: &Segment, i: usize) -> DMatrix<f64> {
    let (m, l) = (seg.nu(), seg.ny());
    let s = m + l;
    let n = seg.len();
    let two_i = 2 * i;
    let cols = n - two_i + 1;
    // S[δ][p][r] = Σ_{t=0}^{M−1} w_p(t) w_r(t+δ), the lags δ < i on this thread and
    // δ ≥ i on a second one: every sum is accumulated chunk by chunk in the same order
    // either way, so the split changes no bit, only halves the wall time on two cores.
    let mut sdel = vec![0.0f64; two_i * s * s];
    let (low, high) = sdel.split_at_mut(i * s * s);
    std::thread::scope(|scope| {
        scope.spawn(|| lagged_products(seg, two_i, i..two_i, high));
        lagged_products(seg, two_i, 0..i, low);
    });
    let q = two_i * s;
    let mut g = DMatrix::<f64>::zeros(q, q);
    // S_δ(a) = Σ_{j<M} w(j+a) w(j+a+δ)ᵀ, by the recursion
    // S_δ(a) = S_δ(a−1) − w(a−1) w(a−1+δ)ᵀ + w(a−1+M) w(a−1+M+δ)ᵀ.
    for d in 0..two_i {
        let mut cur: Vec<f64> = sdel[d * s * s..(d + 1) * s * s].to_vec();
        for a in 0..(two_i - d) {
            if a > 0 {
                for p in 0..s {
                    for r in 0..s {
                        cur[p * s + r] += seg.w(a - 1 + cols, p) * seg.w(a - 1 + cols + d, r)
                            - seg.w(a - 1, p) * seg.w(a - 1 + d, r);
                    }
                }
            }
            let b = a + d;
            for p in 0..s {
                for r in 0..s {
                    let (ri, ci) = (row_pos(a, p, i, m, l), row_pos(b, r, i, m, l));
                    let v = cur[p * s + r] / cols as f64;
                    g[(ri, ci)] = v;
                    g[(ci, ri)] = v;
                }
            }
        }
    }
    g
}

/// `out[((δ − lags.start)·s + p)·s + r] = Σ_{t<M} w_p(t) w_r(t+δ)` for δ in `lags`, in
/// chunks of [`CHUNK`] samples (M = N − 2i + 1 Hankel columns, `two_i` = 2i).
///
/// Every sum is accumulated as `out[…] += linalg::dot(w_p, w_r shifted by δ)` per chunk
/// ([`add_lag_dots`]); on a CPU with AVX-512 the same operations in the same order run
/// several dot products at once ([`avx512::add_lag_dots`]), with AVX2 the same loops are
/// compiled four wide ([`add_lag_dots_avx2`]); the same bits either way, tested.
fn lagged_products(seg: &Segment, two_i: usize, lags: std::ops::Range<usize>, out: &mut [f64]) {
    lagged_products_with(Kernel::detect(), seg, two_i, lags, out)
}

/// [`lagged_products`] on a given kernel.
fn lagged_products_with(
    kernel: Kernel,
    seg: &Segment,
    two_i: usize,
    lags: std::ops::Range<usize>,
    out: &mut [f64],
) {
    let s = seg.nu() + seg.ny();
    let cols = seg.len() - two_i + 1;
    let mut work: Vec<Vec<f64>> = vec![vec![0.0; CHUNK + two_i]; s];
    let mut t0 = 0;
    while t0 < cols {
        let len = CHUNK.min(cols - t0);
        let span = len + two_i - 1;
        for (p, w) in work.iter_mut().enumerate() {
            let (x, off) = seg.w_col(p);
            for (dst, src) in w[..span].iter_mut().zip(&x[t0..t0 + span]) {
                *dst = src - off;
            }
        }
        for (k, d) in lags.clone().enumerate() {
            let block = &mut out[k * s * s..(k + 1) * s * s];
            #[cfg(target_arch = "x86_64")]
            if kernel.is_avx512() {
                // SAFETY: an AVX-512 `Kernel` exists only where the CPU has AVX-512F.
                unsafe { avx512::add_lag_dots(block, &work, d, len) };
                continue;
            } else if kernel.is_avx2() {
                // SAFETY: an AVX2 `Kernel` exists only where the CPU has AVX2.
                unsafe { add_lag_dots_avx2(block, &work, d, len) };
                continue;
            }
            add_lag_dots(block, &work, d, len);
        }
        t0 += len;
    }
}

/// `block[p·s + r] += dot(work[p][..len], work[r][d..d + len])` for every pair (p, r) of
/// the s signals: one lag's share of a chunk (the reference the SIMD kernels match).
/// Always inlined (with `linalg::dot`) so that [`add_lag_dots_avx2`] compiles it all.
#[inline(always)]
fn add_lag_dots(block: &mut [f64], work: &[Vec<f64>], d: usize, len: usize) {
    let s = work.len();
    for p in 0..s {
        for r in 0..s {
            block[p * s + r] += crate::linalg::dot(&work[p][..len], &work[r][d..d + len]);
        }
    }
}

/// [`add_lag_dots`] compiled for AVX2: the same source, vectorised four wide.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn add_lag_dots_avx2(block: &mut [f64], work: &[Vec<f64>], d: usize, len: usize) {
    add_lag_dots(block, work, d, len)
}

/// The lagged products' kernel in AVX-512 registers: a tile of dot products shares
/// each load (2 signals p × 4 signals r: 8 accumulators of 8 lanes, enough independent
/// additions to hide their latency, where one dot product at a time waits on its own),
/// and every dot product is still [`crate::linalg::dot`] operation for operation —
/// lane k of its accumulator is that function's `acc[k]`, reduced by the same tree, the
/// tail added in index order (no fused multiply-add, nothing reassociated).
#[cfg(target_arch = "x86_64")]
mod avx512 {
    use crate::linalg::avx512::{load, reduce};
    use std::arch::x86_64::{__m512d, _mm512_add_pd, _mm512_mul_pd, _mm512_setzero_pd};

    /// [`super::add_lag_dots`], by tiles (edges of the s × s block in smaller ones).
    #[target_feature(enable = "avx512f")]
    pub(super) fn add_lag_dots(block: &mut [f64], work: &[Vec<f64>], d: usize, len: usize) {
        const TP: usize = 2;
        const TR: usize = 4;
        let s = work.len();
        let mut p0 = 0;
        while p0 < s {
            let tp = if p0 + TP <= s { TP } else { 1 };
            let mut r0 = 0;
            while r0 < s {
                let tr = if r0 + TR <= s { TR } else { 1 };
                let tile = (&mut *block, work, p0, r0, d, len);
                match (tp, tr) {
                    (TP, TR) => add_tile::<TP, TR>(tile),
                    (TP, _) => add_tile::<TP, 1>(tile),
                    (_, TR) => add_tile::<1, TR>(tile),
                    _ => add_tile::<1, 1>(tile),
                }
                r0 += tr;
            }
            p0 += tp;
        }
    }

    /// One tile: `block[p·s + r] += dot(…)` for p ∈ p0..p0+NP, r ∈ r0..r0+NR.
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn add_tile<const NP: usize, const NR: usize>(
        (block, work, p0, r0, d, len): (&mut [f64], &[Vec<f64>], usize, usize, usize, usize),
    ) {
        let s = work.len();
        let a: [&[f64]; NP] = std::array::from_fn(|x| &work[p0 + x][..len]);
        let b: [&[f64]; NR] = std::array::from_fn(|y| &work[r0 + y][d..d + len]);
        let ac: [&[[f64; 8]]; NP] = std::array::from_fn(|x| a[x].as_chunks::<8>().0);
        let bc: [&[[f64; 8]]; NR] = std::array::from_fn(|y| b[y].as_chunks::<8>().0);
        let blocks = len / 8;
        let mut acc = [[_mm512_setzero_pd(); NR]; NP];
        for c in 0..blocks {
            let bv: [__m512d; NR] = std::array::from_fn(|y| load(&bc[y][c]));
            for x in 0..NP {
                let av = load(&ac[x][c]);
                for y in 0..NR {
                    acc[x][y] = _mm512_add_pd(acc[x][y], _mm512_mul_pd(av, bv[y]));
                }
            }
        }
        for x in 0..NP {
            for y in 0..NR {
                let mut sum = reduce(acc[x][y]);
                for t in 8 * blocks..len {
                    sum += a[x][t] * b[y][t];
                }
                block[(p0 + x) * s + r0 + y] += sum;
            }
        }
    }
}

/// μ = H 1 / M: the mean of every row of H (row (a, p) is w_p(a … a + M − 1)).
///
/// Why rows are centred: the offsets removed before identification (record means) are
/// not the plant's equilibrium — a transient, or a gain that maps ū to another ȳ, leaves
/// a constant c in the deviation data, y = LTI(u) + c. A constant is not in the row space
/// of Uf, so uncentred it leaks into the projection and biases Γᵢ, hence A (on exact
/// first-order data from a thermal process: pole 0.96870 for 0.96722, fit 64 %).
/// Centring each row removes it exactly (it is the projection orthogonal to the
/// constant, i.e. a constant extra input); the constant itself is then estimated with
/// B, D, x0 (`estimate::estimate_b_d_x0`). The price: a mode so slow that it is nearly
/// constant over a Hankel row loses the part of its signal that the constant explains,
/// so `run_split` realises both and keeps the one that simulates the estimation data
/// better.
fn hankel_row_means(seg: &Segment, i: usize) -> nalgebra::DVector<f64> {
    let (m, l) = (seg.nu(), seg.ny());
    let s = m + l;
    let cols = seg.len() - 2 * i + 1;
    let mut mu = nalgebra::DVector::<f64>::zeros(2 * i * s);
    for p in 0..s {
        // Window sums by a running sum: Σ_{j<M} w(j + a) for a = 0 … 2i − 1.
        let mut sum: f64 = (0..cols).map(|j| seg.w(j, p)).sum();
        for a in 0..2 * i {
            if a > 0 {
                sum += seg.w(a - 1 + cols, p) - seg.w(a - 1, p);
            }
            mu[row_pos(a, p, i, m, l)] = sum / cols as f64;
        }
    }
    mu
}

/// `L` from the streamed QR of Hᵀ (rows of Hᵀ are Hankel columns). With `centre`, every
/// row of H is centred like the Gram route: a constant first column is folded in with
/// the data and its row and column dropped from R, which leaves the R factor of the data
/// projected orthogonally to the constant (`hankel_row_means` says why); without, that
/// column is zero and R is the plain one.
fn hankel_qr(seg: &Segment, i: usize, centre: bool) -> DMatrix<f64> {
    let (m, l) = (seg.nu(), seg.ny());
    let s = m + l;
    let q = 2 * i * s;
    let cols = seg.len() - 2 * i + 1;
    let mut qr = StreamingQr::new(q + 1);
    let mut row = vec![0.0; q + 1];
    row[0] = if centre { 1.0 } else { 0.0 };
    let pos: Vec<usize> = (0..2 * i)
        .flat_map(|a| (0..s).map(move |p| (a, p)))
        .map(|(a, p)| 1 + row_pos(a, p, i, m, l))
        .collect();
    for j in 0..cols {
        for a in 0..2 * i {
            for p in 0..s {
                row[pos[a * s + p]] = seg.w(j + a, p);
            }
        }
        qr.push_row(&row);
    }
    let r = qr.finish();
    r.view((1, 1), (q, q)).transpose() / (cols as f64).sqrt()
}

impl Decomposition {
    /// Phase 1: factor the data and compute the weighted SVD.
    pub(crate) fn compute(
        seg: &Segment,
        horizon: usize,
        method: Method,
        factorisation: Factorisation,
        centre: bool,
        grams: &GramCache,
    ) -> Result<Self, SysidError> {
        let (m, l) = (seg.nu(), seg.ny());
        let i = horizon;
        let q = 2 * i * (m + l);
        let cols = seg.len() + 1 - 2 * i;
        let (lmat, used, ratio) = match factorisation {
            Factorisation::Qr => (
                hankel_qr(seg, i, centre),
                FactorisationUsed::StreamedQr,
                None,
            ),
            Factorisation::Cholesky | Factorisation::Auto => {
                let g = grams.gram(seg, i, centre);
                match cholesky_with_pivot_ratio(&g) {
                    Some((lm, ratio))
                        if ratio >= GRAM_PIVOT_RATIO_MIN
                            || factorisation == Factorisation::Cholesky =>
                    {
                        (lm, FactorisationUsed::GramCholesky, Some(ratio))
                    }
                    Some((_, ratio)) => (
                        hankel_qr(seg, i, centre),
                        FactorisationUsed::StreamedQr,
                        Some(ratio),
                    ),
                    None if factorisation == Factorisation::Cholesky => {
                        return Err(SysidError::Numerical(
                            "the Hankel Gram matrix is not numerically positive definite \
                             (noise-free or collinear data); use the QR factorisation"
                                .into(),
                        ))
                    }
                    None => (
                        hankel_qr(seg, i, centre),
                        FactorisationUsed::StreamedQr,
                        Some(0.0),
                    ),
                }
            }
        };
        debug_assert_eq!(lmat.nrows(), q);
        // Data within ±VALUE_MAX_ABS keep L finite; this is the last line of defence
        // before any SVD (data given in memory, or a sum that overflowed anyway).
        if lmat.iter().any(|v| !v.is_finite()) {
            return Err(SysidError::Numerical(format!(
                "the R factor of the data ({}) has non-finite entries: the data overflow \
                 f64 in the products over {cols} samples; scale the signals",
                used
            )));
        }
        let (im, il) = (i * m, i * l);
        let iw = i * (m + l);
        let l21 = lmat.view((im, 0), (iw, im)).into_owned();
        let l22 = lmat.view((im, im), (iw, iw)).into_owned();
        let l32 = lmat.view((im + iw, im), (il, iw)).into_owned();
        let l33 = lmat.view((im + iw, im + iw), (il, il)).into_owned();
        let mut ssarx_theta = None;
        let (target, w1_inv) = match method {
            Method::Moesp => (l32, None),
            Method::N4sid => {
                // Oᵢ = L32 L22⁺ [L21 L22]
                let coef = &l32 * pinv(&l22, 1e-12);
                let mut o = DMatrix::zeros(il, im + iw);
                o.view_mut((0, 0), (il, im)).copy_from(&(&coef * &l21));
                o.view_mut((0, im), (il, iw)).copy_from(&(&coef * &l22));
                (o, None)
            }
            Method::Cva => {
                let cov = &l32 * l32.transpose() + &l33 * l33.transpose();
                let (w1, w1i) = sqrt_pair(&cov, "CVA")?;
                (w1 * l32, Some(w1i))
            }
            Method::Ssarx => {
                // Jansson's SSARX (2003), in L coordinates. (1) High-order ARX predictor
                // yᵢ = Σⱼ C Ãʲ⁻¹ K y(i−j) + C Ãʲ⁻¹ B̃ u(i−j) + e by least squares on the
                // past Wp (Ã = A − K C, B̃ = B − K D; D = 0).
                let dims = (i, m, l);
                let z = lmat.rows(im, iw).into_owned();
                let zt = z.transpose();
                let yii = rows_of(&lmat, i..i + 1, false, dims);
                let theta = lstsq(&zt, &yii.transpose(), 1e-12).transpose(); // l × iw
                let mu = |j: usize| theta.columns((i - j) * m, m).into_owned();
                let my = |j: usize| theta.columns(im + (i - j) * l, l).into_owned();
                // (2) Future outputs with the predictor's known future terms removed:
                // ỹ(i+s) = y(i+s) − Σ_{j=1..s} [C Ãʲ⁻¹ K y(i+s−j) + C Ãʲ⁻¹ B̃ u(i+s−j)]
                // = C Ãˢ x(i) + e(i+s), so Ỹf = Γ̃ Xᵢ + Ef with Xᵢ a function of the past.
                let q = lmat.ncols();
                let mut yt = DMatrix::zeros(il, q);
                for s in 0..i {
                    let mut r = rows_of(&lmat, i + s..i + s + 1, false, dims);
                    for j in 1..=s {
                        r -= my(j) * rows_of(&lmat, i + s - j..i + s - j + 1, false, dims);
                        if m > 0 {
                            r -= mu(j) * rows_of(&lmat, i + s - j..i + s - j + 1, true, dims);
                        }
                    }
                    yt.rows_mut(s * l, l).copy_from(&r);
                }
                // (3) Ỹf / Wp with the canonical-correlation weighting W₁ = (Ỹf Ỹfᵀ)^-½
                // (the right weighting (Wp Wpᵀ)^-½ is implicit in L coordinates).
                let theta_o = lstsq(&zt, &yt.transpose(), 1e-12).transpose();
                let o = &theta_o * &z;
                let (w1, w1i) = sqrt_pair(&(&yt * yt.transpose()), "SSARX")?;
                ssarx_theta = Some(theta_o);
                (w1 * o, Some(w1i))
            }
        };
        let (u_svd, sv, _) = sorted_svd(&target);
        if sv.iter().any(|v| !v.is_finite()) {
            return Err(SysidError::Numerical(format!(
                "the SVD of the {method} weighted projection failed (non-finite entries or \
                 no convergence)"
            )));
        }
        Ok(Decomposition {
            horizon,
            method,
            nu: m,
            ny: l,
            columns: cols,
            factorisation: used,
            gram_pivot_ratio: ratio,
            rows_centred: centre,
            l: lmat,
            u_svd,
            sv,
            w1_inv,
            ssarx_theta,
        })
    }

    /// Singular values of W₁ O W₂ in decreasing order (i·l of them).
    pub fn singular_values(&self) -> &[f64] {
        &self.sv
    }

    /// Largest order this decomposition can realise: A is estimated from the
    /// (i−1)·l × n shifted observability matrix, which needs n ≤ (i−1)·l.
    pub fn max_order(&self) -> usize {
        (self.horizon - 1) * self.ny
    }

    /// Γᵢ = W₁⁻¹ U₁ S₁^½ for order n (i·l × n).
    pub fn observability(&self, n: usize) -> DMatrix<f64> {
        let u1 = self.u_svd.columns(0, n).into_owned();
        let s_half = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            n,
            self.sv[..n].iter().map(|s| s.sqrt()),
        ));
        let g = u1 * s_half;
        match &self.w1_inv {
            Some(w) => w * g,
            None => g,
        }
    }

    /// The L factor (q × q), rows ordered [Uf; Up; Yp; Yf].
    pub fn l_factor(&self) -> &DMatrix<f64> {
        &self.l
    }

    /// Smallest pivot of the future-input block L11 relative to the largest: a
    /// measure of persistent excitation of order i of the inputs (0 = not exciting).
    pub(crate) fn input_excitation(&self) -> (f64, usize) {
        let im = self.horizon * self.nu;
        let d: Vec<f64> = (0..im).map(|k| self.l[(k, k)].abs()).collect();
        let dmax = d.iter().copied().fold(0.0, f64::max);
        let (kmin, dmin) = d
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |acc, (k, v)| if v < acc.1 { (k, v) } else { acc },
            );
        (if dmax > 0.0 { dmin / dmax } else { 0.0 }, kmin)
    }
}

/// A and C from Γᵢ by shift invariance (VODM eq. 4.3–4.4): `Γ_up A = Γ_down` in least
/// squares, `C` the first block row. With `enforce_stability`, the eigenvalues of an
/// unstable least-squares A are reflected into the unit disc, λ → 1/λ̄ (the reflection
/// keeps the magnitude of the frequency response up to a constant; B, D and x0 are then
/// fitted to the data for the new A by the least squares of [`crate::estimate`]). It is
/// done on the real Schur form A = Z T Zᵀ: a 1×1 block t becomes 1/t, a 2×2 block of a
/// complex pair is scaled by 1/|λ|², and eigenvalues on the unit circle are pulled to
/// modulus 1 − 1e-6. (Maciejowski's zero-padded Γ, the other classic fix, is always
/// stable but biases slow modes strongly towards 0 for short horizons.)
pub(crate) fn a_c_from_gamma(
    gamma: &DMatrix<f64>,
    l: usize,
    enforce_stability: bool,
) -> (DMatrix<f64>, DMatrix<f64>, bool) {
    let rows = gamma.nrows();
    let up = gamma.rows(0, rows - l).into_owned();
    let down = gamma.rows(l, rows - l).into_owned();
    let c = gamma.rows(0, l).into_owned();
    let a = lstsq(&up, &down, 1e-12);
    let (a, stabilised) = stabilise(a, enforce_stability);
    (a, c, stabilised)
}

/// SSARX realisation (Jansson 2003, final step): states x̂(t) = Γ̃⁺ Θ z_p(t) from the
/// past window at t = i and t = i + 1 (blocks 0…i−1 and 1…i), then C by least squares
/// from y(i) = C x̂(i) + e, and [A B K] from x̂(i+1) = A x̂(i) + B u(i) + K e(i), all in
/// L coordinates. Returns (A, C); B, D, x0 are re-estimated on the simulation error
/// afterwards like for the other weightings.
pub(crate) fn ssarx_a_c(
    dec: &Decomposition,
    gamma: &DMatrix<f64>,
    theta: &DMatrix<f64>,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (i, m, l) = (dec.horizon, dec.nu, dec.ny);
    let dims = (i, m, l);
    let n = gamma.ncols();
    let lx = pinv(gamma, 1e-12) * theta; // n × i(m+l)
    let past = |a: usize| {
        let u = rows_of(&dec.l, a..a + i, true, dims);
        let y = rows_of(&dec.l, a..a + i, false, dims);
        let mut z = DMatrix::zeros(u.nrows() + y.nrows(), dec.l.ncols());
        z.rows_mut(0, u.nrows()).copy_from(&u);
        z.rows_mut(u.nrows(), y.nrows()).copy_from(&y);
        z
    };
    let x0 = &lx * past(0);
    let x1 = &lx * past(1);
    let yi = rows_of(&dec.l, i..i + 1, false, dims);
    let ui = rows_of(&dec.l, i..i + 1, true, dims);
    let c = lstsq(&x0.transpose(), &yi.transpose(), 1e-12).transpose();
    let e = &yi - &c * &x0;
    let mut reg = DMatrix::zeros(n + m + l, dec.l.ncols());
    reg.rows_mut(0, n).copy_from(&x0);
    reg.rows_mut(n, m).copy_from(&ui);
    reg.rows_mut(n + m, l).copy_from(&e);
    let abk = lstsq(&reg.transpose(), &x1.transpose(), 1e-12).transpose();
    (abk.columns(0, n).into_owned(), c)
}

/// With `enforce`, reflect the unstable eigenvalues of `a` (see [`a_c_from_gamma`]).
pub(crate) fn stabilise(a: DMatrix<f64>, enforce: bool) -> (DMatrix<f64>, bool) {
    if enforce && crate::linalg::spectral_radius(&a) >= 1.0 {
        (reflect_unstable(&a), true)
    } else {
        (a, false)
    }
}

/// Reflect the eigenvalues of `a` outside the open unit disc to 1/λ̄ (see
/// [`a_c_from_gamma`]).
fn reflect_unstable(a: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    // Bounded: a Schur form that does not converge leaves `a` as it is.
    let Ok((z, mut t)) = twolink_lti::bounded::schur(a) else {
        return a.clone();
    };
    let mut k = 0;
    while k < n {
        let pair = k + 1 < n && t[(k + 1, k)].abs() > 0.0;
        let size = if pair { 2 } else { 1 };
        let modulus = if pair {
            let blk = t.view((k, k), (2, 2));
            (blk[(0, 0)] * blk[(1, 1)] - blk[(0, 1)] * blk[(1, 0)])
                .abs()
                .sqrt()
        } else {
            t[(k, k)].abs()
        };
        if modulus >= 1.0 {
            let target = if modulus > 1.0 + 1e-6 {
                1.0 / modulus
            } else {
                1.0 - 1e-6
            };
            let f = target / modulus;
            // Scaling the diagonal block scales its eigenvalues; the off-diagonal part of
            // its block rows is scaled too so the Schur vectors stay invariant subspaces.
            for i in k..k + size {
                for j in k..n {
                    t[(i, j)] *= f;
                }
            }
        }
        k += size;
    }
    &z * t * z.transpose()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lagged products as first written (one `linalg::dot` per chunk, lag and pair):
    /// the reference every kernel variant must match bit for bit.
    fn lagged_products_reference(
        seg: &Segment,
        two_i: usize,
        lags: std::ops::Range<usize>,
    ) -> Vec<f64> {
        let s = seg.nu() + seg.ny();
        let cols = seg.len() - two_i + 1;
        let mut out = vec![0.0; lags.len() * s * s];
        let mut t0 = 0;
        while t0 < cols {
            let len = CHUNK.min(cols - t0);
            let w: Vec<Vec<f64>> = (0..s)
                .map(|p| {
                    let (x, off) = seg.w_col(p);
                    x[t0..t0 + len + two_i - 1]
                        .iter()
                        .map(|v| v - off)
                        .collect()
                })
                .collect();
            for (k, d) in lags.clone().enumerate() {
                for p in 0..s {
                    for r in 0..s {
                        out[(k * s + p) * s + r] +=
                            crate::linalg::dot(&w[p][..len], &w[r][d..d + len]);
                    }
                }
            }
            t0 += len;
        }
        out
    }

    #[test]
    fn lagged_products_are_bit_identical_to_one_dot_per_chunk() {
        // Signal counts 1…5 (tiles of 2 × 4 leave edges for 1, 3, 5), a length that
        // leaves a partial last chunk and a tail of j mod 8 ≠ 0, and offsets.
        let mut rng = twolink_testkit::Rng::new(0x9E37_79B9_7F4A_7C15u64);
        let mut next = move || rng.uniform(-0.3, 0.7);
        let n = 2 * CHUNK + 1237;
        let cols: Vec<Vec<f64>> = (0..5).map(|_| (0..n).map(|_| next()).collect()).collect();
        for (nu, ny) in [(0, 1), (1, 1), (1, 2), (2, 2), (2, 3)] {
            let seg = Segment {
                u: cols[..nu].iter().map(Vec::as_slice).collect(),
                y: cols[nu..nu + ny].iter().map(Vec::as_slice).collect(),
                u0: (0..nu).map(|k| 0.1 * k as f64).collect(),
                y0: (0..ny).map(|k| -0.05 * k as f64).collect(),
            };
            let s = nu + ny;
            for (two_i, lags) in [(6, 0..3), (6, 3..6), (40, 0..20), (40, 20..40)] {
                let reference = lagged_products_reference(&seg, two_i, lags.clone());
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                for kernel in Kernel::available() {
                    let mut out = vec![0.0; lags.len() * s * s];
                    lagged_products_with(kernel, &seg, two_i, lags.clone(), &mut out);
                    assert_eq!(
                        bits(&out),
                        bits(&reference),
                        "{kernel:?}, s = {s}, lags {lags:?}"
                    );
                }
                assert!(reference.iter().all(|v| v.is_finite() && *v != 0.0));
            }
        }
    }

    #[test]
    fn unstable_eigenvalues_are_reflected() {
        // Γ of an exactly unstable system (eigenvalues 1.2 and 0.5): the LS shift
        // estimate recovers ρ(A) = 1.2 to rounding; the enforced one has 1/1.2 and 0.5.
        let a = DMatrix::from_row_slice(2, 2, &[1.2, 0.3, 0.0, 0.5]);
        let c = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.4, 1.0]);
        let i = 5;
        let mut gamma = DMatrix::zeros(2 * i, 2);
        let mut cak = c.clone();
        for k in 0..i {
            gamma.rows_mut(2 * k, 2).copy_from(&cak);
            cak = &cak * &a;
        }
        let (a_ls, c_ls, stab) = a_c_from_gamma(&gamma, 2, false);
        assert!(!stab);
        assert!((crate::linalg::spectral_radius(&a_ls) - 1.2).abs() < 1e-10);
        assert_eq!(c_ls, c);
        let (a_s, _, stab) = a_c_from_gamma(&gamma, 2, true);
        assert!(stab);
        let mut e: Vec<f64> = a_s.complex_eigenvalues().iter().map(|z| z.re).collect();
        e.sort_by(f64::total_cmp);
        assert!(
            (e[0] - 0.5).abs() < 1e-12 && (e[1] - 1.0 / 1.2).abs() < 1e-12,
            "{e:?}"
        );
    }

    #[test]
    fn complex_unstable_pair_is_reflected() {
        // Rotation-scaling block with |λ| = 1.25 plus a stable real mode.
        let a = DMatrix::from_row_slice(3, 3, &[1.0, -0.75, 0.2, 0.75, 1.0, 0.1, 0.0, 0.0, 0.3]);
        let s = reflect_unstable(&a);
        let mut m: Vec<f64> = s.complex_eigenvalues().iter().map(|z| z.norm()).collect();
        m.sort_by(f64::total_cmp);
        assert!((m[0] - 0.3).abs() < 1e-12, "{m:?}");
        assert!(
            (m[1] - 0.8).abs() < 1e-12 && (m[2] - 0.8).abs() < 1e-12,
            "{m:?}"
        );
        // The argument of the pair is kept: λ = 1.25 e^{±iφ} → 0.8 e^{±iφ}.
        let phi = 0.75f64.atan2(1.0);
        let e = s.complex_eigenvalues();
        assert!(e.iter().any(|z| (z.arg().abs() - phi).abs() < 1e-12));
    }

    #[test]
    fn row_positions_are_a_permutation() {
        let (i, m, l) = (3, 2, 1);
        let mut seen = vec![false; 2 * i * (m + l)];
        for a in 0..2 * i {
            for p in 0..m + l {
                let r = row_pos(a, p, i, m, l);
                assert!(!seen[r]);
                seen[r] = true;
            }
        }
        assert!(seen.iter().all(|&s| s));
        assert_eq!(row_pos(i, 0, i, m, l), 0); // first future input leads
        assert_eq!(row_pos(2 * i - 1, m, i, m, l), 2 * i * (m + l) - 1); // last future output ends
    }
}
