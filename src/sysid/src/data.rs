//! Input/output traces: the [`Dataset`] type and the CSV reader (fmpy's result format).

use crate::SysidError;
use nalgebra::{DMatrix, DVector};
use std::io::Read;
use std::path::Path;

/// Uniformly sampled input/output traces, in absolute units (means not removed).
///
/// `u` is N × nu and `y` is N × ny, one row per sample; both are column-major, so each
/// signal is a contiguous slice.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Sample time in seconds.
    pub ts: f64,
    /// Time of the first sample in seconds.
    pub t0: f64,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    pub u: DMatrix<f64>,
    pub y: DMatrix<f64>,
    /// Where the data came from (a file name), for messages and reports.
    pub source: String,
}

impl Dataset {
    /// Build a data set from matrices (rows are samples), checking shapes and values.
    pub fn new(
        ts: f64,
        inputs: Vec<String>,
        outputs: Vec<String>,
        u: DMatrix<f64>,
        y: DMatrix<f64>,
    ) -> Result<Self, SysidError> {
        if !(ts.is_finite() && ts > 0.0) {
            return Err(SysidError::InvalidData(format!(
                "sample time {ts} must be finite and > 0"
            )));
        }
        if u.nrows() != y.nrows() {
            return Err(SysidError::InvalidData(format!(
                "u has {} samples but y has {}",
                u.nrows(),
                y.nrows()
            )));
        }
        if inputs.len() != u.ncols() || outputs.len() != y.ncols() {
            return Err(SysidError::InvalidData(format!(
                "{} input names for {} input columns, {} output names for {} output columns",
                inputs.len(),
                u.ncols(),
                outputs.len(),
                y.ncols()
            )));
        }
        if outputs.is_empty() {
            return Err(SysidError::InvalidData("no outputs".into()));
        }
        for (m, names) in [(&u, &inputs), (&y, &outputs)] {
            for (j, name) in names.iter().enumerate() {
                if let Some(k) = m.column(j).iter().position(|v| !v.is_finite()) {
                    return Err(SysidError::InvalidData(format!(
                        "sample {k} of `{name}` is not finite ({})",
                        m[(k, j)]
                    )));
                }
                if let Some(k) = m
                    .column(j)
                    .iter()
                    .position(|v| v.abs() > crate::VALUE_MAX_ABS)
                {
                    return Err(SysidError::OutOfRange {
                        what: format!("sample {k} (row {k}) of `{name}`"),
                        value: m[(k, j)],
                    });
                }
            }
        }
        Ok(Dataset {
            ts,
            t0: 0.0,
            inputs,
            outputs,
            u,
            y,
            source: "in-memory data".into(),
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.u.nrows()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn nu(&self) -> usize {
        self.u.ncols()
    }

    pub fn ny(&self) -> usize {
        self.y.ncols()
    }

    /// Read the columns named `inputs` and `outputs` from a CSV file in fmpy's result
    /// format: a header row of names (quoted or not), first column `time`, one row per
    /// sample, `,` separated. The sample time is taken from the time column, which must
    /// increase on every row and be uniform to 1 % of a sample period.
    ///
    /// Only a regular file is read (a FIFO or a device is refused before it is opened),
    /// as a stream: a line longer than [`crate::CSV_LINE_MAX_BYTES`] is an error, and
    /// memory is the requested columns plus a fixed buffer. Values beyond
    /// ±[`crate::VALUE_MAX_ABS`] are refused. Errors name the file, the line (1-based,
    /// the header is line 1) and the column.
    pub fn from_csv(path: &Path, inputs: &[&str], outputs: &[&str]) -> Result<Self, SysidError> {
        let origin = path.display().to_string();
        let io = |source| SysidError::Io {
            path: origin.clone(),
            source,
        };
        let file = twolink_files::open_regular(path).map_err(|e| io(e.into_reason()))?;
        let byte_len = file.metadata().map_err(io)?.len();
        Self::from_csv_reader(file, &origin, inputs, outputs, byte_len)
    }

    /// As [`Dataset::from_csv`] from any reader; `origin` names the source in errors and
    /// `byte_len` is the reader's length in bytes when known (0 if not), used to size
    /// the columns once (capped, so a wrong length costs at most one reallocation).
    pub fn from_csv_reader<R: Read>(
        reader: R,
        origin: &str,
        inputs: &[&str],
        outputs: &[&str],
        byte_len: u64,
    ) -> Result<Self, SysidError> {
        let c = crate::csv_read::read_columns(reader, origin, inputs, outputs, byte_len)?;
        // The sample time over the whole record is more accurate than the first step
        // when times are printed with few digits.
        let ts = (c.t_last - c.t0) / (c.rows - 1) as f64;
        Ok(Dataset {
            ts,
            t0: c.t0,
            inputs: inputs.iter().map(|s| s.to_string()).collect(),
            outputs: outputs.iter().map(|s| s.to_string()).collect(),
            u: c.u.finish(),
            y: c.y.finish(),
            source: origin.to_string(),
        })
    }
}

/// A contiguous range of samples of a [`Dataset`] with offsets to subtract: the view
/// the algorithms work on, so no copy of the data is ever made.
#[derive(Debug, Clone)]
pub(crate) struct Segment<'a> {
    pub u: Vec<&'a [f64]>,
    pub y: Vec<&'a [f64]>,
    pub u0: Vec<f64>,
    pub y0: Vec<f64>,
}

impl<'a> Segment<'a> {
    pub fn new(data: &'a Dataset, range: std::ops::Range<usize>, u0: &[f64], y0: &[f64]) -> Self {
        let n = data.len();
        let col =
            |m: &'a DMatrix<f64>, j: usize| &m.as_slice()[j * n + range.start..j * n + range.end];
        Segment {
            u: (0..data.nu()).map(|j| col(&data.u, j)).collect(),
            y: (0..data.ny()).map(|j| col(&data.y, j)).collect(),
            u0: u0.to_vec(),
            y0: y0.to_vec(),
        }
    }

    pub fn len(&self) -> usize {
        self.y[0].len()
    }
    pub fn nu(&self) -> usize {
        self.u.len()
    }
    pub fn ny(&self) -> usize {
        self.y.len()
    }
    /// Input `j` at sample `k`, offset removed.
    #[inline]
    pub fn u(&self, k: usize, j: usize) -> f64 {
        self.u[j][k] - self.u0[j]
    }
    /// Output `j` at sample `k`, offset removed.
    #[inline]
    pub fn y(&self, k: usize, j: usize) -> f64 {
        self.y[j][k] - self.y0[j]
    }
    /// Signal `p` of w = [u; y] at sample k (offset removed).
    #[inline]
    pub fn w(&self, k: usize, p: usize) -> f64 {
        let m = self.u.len();
        if p < m {
            self.u(k, p)
        } else {
            self.y(k, p - m)
        }
    }
    /// Span (max − min) of each input and each output over the segment, stored in the
    /// model file as the MPC's default scale factors. `None` for a side on which some
    /// signal is constant (a span of 0 cannot scale anything).
    pub fn spans(&self) -> (Option<DVector<f64>>, Option<DVector<f64>>) {
        let side = |cols: &[&[f64]]| {
            let spans: Vec<f64> = cols
                .iter()
                .map(|c| {
                    let (lo, hi) = c
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                            (lo.min(v), hi.max(v))
                        });
                    hi - lo
                })
                .collect();
            spans
                .iter()
                .all(|s| s.is_finite() && *s > 0.0)
                .then(|| DVector::from_vec(spans))
        };
        (side(&self.u), side(&self.y))
    }
    /// Raw slice and offset of signal `p` of w = [u; y].
    pub fn w_col(&self, p: usize) -> (&'a [f64], f64) {
        let m = self.u.len();
        if p < m {
            (self.u[p], self.u0[p])
        } else {
            (self.y[p - m], self.y0[p - m])
        }
    }
}

/// Mean of each column over a row range.
pub(crate) fn column_means(m: &DMatrix<f64>, range: std::ops::Range<usize>) -> Vec<f64> {
    let n = m.nrows();
    let len = (range.end - range.start) as f64;
    (0..m.ncols())
        .map(|j| {
            // Chunked summation keeps the rounding error small for 1 M samples.
            let s: f64 = m.as_slice()[j * n + range.start..j * n + range.end]
                .chunks(4096)
                .map(|c| c.iter().sum::<f64>())
                .sum();
            s / len
        })
        .collect()
}

/// The least and the greatest of `values` (NaNs ignored, as by `f64::min`/`f64::max`;
/// ±∞ for no value). Eight running minima and maxima, one per lane, with `<`/`>`
/// comparisons the compiler turns into SIMD min/max (`f64::min` in a fold is one serial
/// chain): this scan runs over every estimation sample before each identification.
pub(crate) fn min_max(values: &[f64]) -> (f64, f64) {
    const LANES: usize = 8;
    let mut lo = [f64::INFINITY; LANES];
    let mut hi = [f64::NEG_INFINITY; LANES];
    let chunks = values.chunks_exact(LANES);
    let tail = chunks.remainder();
    for chunk in chunks {
        for k in 0..LANES {
            lo[k] = if chunk[k] < lo[k] { chunk[k] } else { lo[k] };
            hi[k] = if chunk[k] > hi[k] { chunk[k] } else { hi[k] };
        }
    }
    let lo = tail.iter().chain(&lo).fold(f64::INFINITY, |a, &v| a.min(v));
    let hi = tail
        .iter()
        .chain(&hi)
        .fold(f64::NEG_INFINITY, |a, &v| a.max(v));
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_max_is_the_folds_result_at_every_length_and_ignores_nan() {
        let mut rng = twolink_testkit::Rng::new(0x9E37_79B9_7F4A_7C15u64);
        let mut next = move || rng.uniform(-0.5, 0.5);
        let mut values = Vec::new();
        for len in 0..40 {
            for _ in values.len()..len {
                values.push(next());
            }
            let fold = values
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                    (a.min(v), b.max(v))
                });
            assert_eq!(min_max(&values), fold, "{len} values");
        }
        let mut with_nan = values.clone();
        with_nan[3] = f64::NAN;
        with_nan[37] = f64::NAN;
        let finite: Vec<f64> = with_nan.iter().copied().filter(|v| !v.is_nan()).collect();
        assert_eq!(min_max(&with_nan), min_max(&finite));
        assert_eq!(min_max(&[]), (f64::INFINITY, f64::NEG_INFINITY));
        assert_eq!(min_max(&[2.0; 17]), (2.0, 2.0));
    }
}
