//! The QP's dense matrices in Clarabel's compressed-column form: `P` by its upper
//! triangle (every entry, so that it can be updated in place), `A` by its non-zeros.

use clarabel::algebra::CscMatrix;
use nalgebra::DMatrix;

/// The upper triangle of `m`, every entry stored (zeros too).
pub(super) fn upper_csc(m: &DMatrix<f64>) -> CscMatrix<f64> {
    let n = m.ncols();
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..n {
        for i in 0..=j {
            rowval.push(i);
            nzval.push(m[(i, j)]);
        }
        colptr.push(nzval.len());
    }
    CscMatrix::new(m.nrows(), n, colptr, rowval, nzval)
}

/// The non-zero entries of `m`.
pub(super) fn sparse_csc(m: &DMatrix<f64>) -> CscMatrix<f64> {
    let n = m.ncols();
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..n {
        for i in 0..m.nrows() {
            if m[(i, j)] != 0.0 {
                rowval.push(i);
                nzval.push(m[(i, j)]);
            }
        }
        colptr.push(nzval.len());
    }
    CscMatrix::new(m.nrows(), n, colptr, rowval, nzval)
}
