//! The columns a read fills: sized from the first rows, written a half round at a
//! time in place, merged in file order with the time checks.

use super::lines::first_row_len;
use super::rows::{HalfRows, TimeChecks};
use super::ROW_ESTIMATE_MAX;
use crate::SysidError;

/// The requested columns read from a CSV, column-major.
pub(crate) struct Columns {
    pub t0: f64,
    pub t_last: f64,
    pub rows: usize,
    /// One buffer per side (inputs, outputs), see [`ColumnBuffer`].
    pub u: ColumnBuffer,
    pub y: ColumnBuffer,
}

/// The columns being filled and the time checks of the rows merged so far.
pub(super) struct ColumnAssembler<'a> {
    pub(super) origin: &'a str,
    pub(super) byte_len: u64,
    pub(super) u: ColumnBuffer,
    pub(super) y: ColumnBuffer,
    /// Whether the columns were sized from the file's first row.
    pub(super) sized: bool,
    pub(super) checks: TimeChecks,
}

impl ColumnAssembler<'_> {
    /// Room for `lines` more rows, the round `whole`'s lines; the file's first row also
    /// sizes the columns from its length.
    pub(super) fn reserve(&mut self, whole: &[u8], lines: usize) {
        if !self.sized {
            if let Some(first_len) = first_row_len(whole) {
                self.sized = true;
                // Size the columns from the first row's length, capped (see above).
                let per_row = first_len as u64 + 1;
                let estimate = (self.byte_len / per_row).saturating_mul(11) / 10 + 64;
                let rows =
                    usize::try_from(estimate).map_or(ROW_ESTIMATE_MAX, |r| r.min(ROW_ESTIMATE_MAX));
                self.u.size(rows);
                self.y.size(rows);
            }
        }
        self.u.reserve(self.u.rows + lines);
        self.y.reserve(self.y.rows + lines);
    }

    /// The next `a` and the `b` after them of each column's rows (inputs then outputs),
    /// reserved.
    pub(super) fn regions(&mut self, a: usize, b: usize) -> (Vec<&mut [f64]>, Vec<&mut [f64]>) {
        let (mut first, mut second) = (Vec::new(), Vec::new());
        for side in [&mut self.u, &mut self.y] {
            side.regions(a, b, &mut first, &mut second);
        }
        (first, second)
    }

    /// Merge a half's rows in file order: the time checks it left, then its bad line,
    /// which is then the file's first.
    pub(super) fn merge(&mut self, half: &mut HalfRows) -> Result<(), SysidError> {
        for &(t, line) in &half.deferred {
            self.checks.check(self.origin, t, line)?;
        }
        match half.checks {
            // Checked from the state before it: that state, advanced.
            Some(c) if half.deferred.is_empty() => self.checks = c,
            // Checked after its first row (the sample time was known).
            Some(c) => {
                self.checks.n += half.rows - half.deferred.len();
                self.checks.t_prev = c.t_prev;
            }
            None => {}
        }
        match half.stop.take() {
            None => Ok(()),
            Some(bad) => {
                if let Some((t, line)) = bad.time {
                    self.checks.check(self.origin, t, line)?;
                }
                Err(bad.error)
            }
        }
    }

    /// Count the rows of a round merged without error (see [`ColumnBuffer::commit`]).
    pub(super) fn commit(&mut self, a_rows: usize, a_len: usize, b_rows: usize) {
        self.u.commit(a_rows, a_len, b_rows);
        self.y.commit(a_rows, a_len, b_rows);
    }

    pub(super) fn finish(self) -> Result<Columns, SysidError> {
        let n = self.checks.n;
        debug_assert_eq!(n, self.u.rows);
        if n < 2 {
            return Err(SysidError::Csv {
                path: self.origin.to_string(),
                line: 1 + n as u64,
                message: format!("{n} data rows: at least 2 are needed for a sample time"),
            });
        }
        Ok(Columns {
            t0: self.checks.t0,
            t_last: self.checks.t_prev,
            rows: n,
            u: self.u,
            y: self.y,
        })
    }
}

/// Column-major storage with a fixed column stride `cap`, written a half round at a time
/// in place by the parsing threads (no per-round or whole-file per-column vectors to
/// copy: peak memory is the data itself, which matters at 1 M samples).
pub(crate) struct ColumnBuffer {
    pub(super) data: Vec<f64>,
    pub(super) cap: usize,
    pub(super) ncols: usize,
    pub(super) rows: usize,
}

impl ColumnBuffer {
    pub(super) fn new(ncols: usize, cap: usize) -> Self {
        ColumnBuffer {
            data: vec![0.0; cap * ncols],
            cap,
            ncols,
            rows: 0,
        }
    }

    /// A stride of `cap` rows before any row is written (the size estimate).
    pub(super) fn size(&mut self, cap: usize) {
        if self.rows == 0 && cap > self.cap {
            *self = ColumnBuffer::new(self.ncols, cap);
        }
    }

    /// Room for `rows` rows: the stride doubled, at least to `rows`, if it is smaller
    /// (only when the row estimate was too small).
    pub(super) fn reserve(&mut self, rows: usize) {
        if rows <= self.cap {
            return;
        }
        let new_cap = (self.cap * 2).max(1024).max(rows);
        let mut d = vec![0.0; new_cap * self.ncols];
        for j in 0..self.ncols {
            d[j * new_cap..j * new_cap + self.rows]
                .copy_from_slice(&self.data[j * self.cap..j * self.cap + self.rows]);
        }
        self.data = d;
        self.cap = new_cap;
    }

    /// Push each column's next `a` rows onto `first` and the `b` after them onto
    /// `second` (reserved).
    pub(super) fn regions<'s>(
        &'s mut self,
        a: usize,
        b: usize,
        first: &mut Vec<&'s mut [f64]>,
        second: &mut Vec<&'s mut [f64]>,
    ) {
        if self.ncols == 0 {
            return;
        }
        let start = self.rows;
        for column in self.data.chunks_exact_mut(self.cap) {
            let (x, y) = column[start..start + a + b].split_at_mut(a);
            first.push(x);
            second.push(y);
        }
    }

    /// Count the rows written into [`ColumnBuffer::regions`]: `a_rows` of the first
    /// `a_len`, then `b_rows` after them, moved up if the first had blank lines (the rows
    /// count even when there is no column: a side with no signal still has the data's
    /// length).
    pub(super) fn commit(&mut self, a_rows: usize, a_len: usize, b_rows: usize) {
        if a_rows < a_len && b_rows > 0 {
            for j in 0..self.ncols {
                let s = j * self.cap + self.rows;
                self.data
                    .copy_within(s + a_len..s + a_len + b_rows, s + a_rows);
            }
        }
        self.rows += a_rows + b_rows;
    }

    /// Compact the rows of each column in place and hand the buffer over.
    pub fn finish(mut self) -> nalgebra::DMatrix<f64> {
        let n = self.rows;
        for j in 1..self.ncols {
            self.data.copy_within(j * self.cap..j * self.cap + n, j * n);
        }
        self.data.truncate(n * self.ncols);
        nalgebra::DMatrix::from_vec(n, self.ncols, self.data)
    }
}
