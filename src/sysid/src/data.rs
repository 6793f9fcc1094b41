//! Input/output traces: the [`Dataset`] type and the CSV reader (fmpy's result format).

use crate::SysidError;
use nalgebra::{DMatrix, DVector};
use std::io::{BufRead, BufReader, Read};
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
    /// be uniform to 1 % of a sample period on every row.
    ///
    /// Errors name the file, the line (1-based, the header is line 1) and the column.
    pub fn from_csv(path: &Path, inputs: &[&str], outputs: &[&str]) -> Result<Self, SysidError> {
        let origin = path.display().to_string();
        let io = |source| SysidError::Io {
            path: origin.clone(),
            source,
        };
        // First pass: count lines so the columns can be allocated once (a 1 M-sample
        // file then needs no reallocation and no second copy of the data).
        let mut lines = 0usize;
        {
            let mut r = BufReader::with_capacity(1 << 16, std::fs::File::open(path).map_err(io)?);
            loop {
                let buf = r.fill_buf().map_err(io)?;
                if buf.is_empty() {
                    break;
                }
                lines += buf.iter().filter(|&&b| b == b'\n').count();
                let n = buf.len();
                r.consume(n);
            }
        }
        let file = std::fs::File::open(path).map_err(io)?;
        Self::from_csv_reader(file, &origin, inputs, outputs, lines + 1)
    }

    /// As [`Dataset::from_csv`] from any reader; `origin` names the source in errors and
    /// `capacity_hint` is the expected number of rows (0 if unknown).
    pub fn from_csv_reader<R: Read>(
        reader: R,
        origin: &str,
        inputs: &[&str],
        outputs: &[&str],
        capacity_hint: usize,
    ) -> Result<Self, SysidError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .flexible(true)
            .buffer_capacity(1 << 16)
            .from_reader(reader);
        let csv_err = |e: csv::Error| match e.kind() {
            csv::ErrorKind::Io(_) => SysidError::Io {
                path: origin.to_string(),
                source: std::io::Error::other(e.to_string()),
            },
            _ => SysidError::Csv {
                path: origin.to_string(),
                line: e.position().map_or(0, |p| p.line()),
                message: e.to_string(),
            },
        };
        let header: Vec<String> = rdr
            .headers()
            .map_err(csv_err)?
            .iter()
            .map(|s| s.trim().to_string())
            .collect();
        if header.first().map(String::as_str) != Some("time") {
            return Err(SysidError::NoTimeColumn {
                path: origin.to_string(),
                found: header.first().cloned().unwrap_or_default(),
            });
        }
        if inputs.is_empty() && outputs.is_empty() {
            return Err(SysidError::InvalidOption(
                "no input or output columns were requested".into(),
            ));
        }
        let requested: Vec<&str> = inputs.iter().chain(outputs.iter()).copied().collect();
        if let Some((_, dup)) = requested
            .iter()
            .enumerate()
            .find(|(k, n)| requested[..*k].contains(n))
        {
            return Err(SysidError::InvalidOption(format!(
                "column `{dup}` is requested more than once among the inputs and outputs"
            )));
        }
        let find = |name: &str| -> Result<usize, SysidError> {
            header
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| SysidError::MissingColumn {
                    path: origin.to_string(),
                    column: name.to_string(),
                    available: header.join(", "),
                })
        };
        let cols: Vec<usize> = inputs
            .iter()
            .chain(outputs.iter())
            .map(|n| find(n))
            .collect::<Result<_, _>>()?;
        let nc = cols.len();
        let nu = inputs.len();
        let mut ubuf = ColumnBuffer::new(nu, capacity_hint);
        let mut ybuf = ColumnBuffer::new(nc - nu, capacity_hint);
        let mut record = csv::ByteRecord::new();
        let (mut t0, mut t_prev, mut ts) = (0.0f64, 0.0f64, 0.0f64);
        let mut n = 0usize;
        let parse = |record: &csv::ByteRecord, idx: usize, line: u64| -> Result<f64, SysidError> {
            let field = record.get(idx).unwrap_or(b"");
            let text = std::str::from_utf8(field).unwrap_or("").trim();
            let name = &header[idx];
            let v: f64 = text.parse().map_err(|_| SysidError::NotNumeric {
                path: origin.to_string(),
                line,
                column: name.clone(),
                text: String::from_utf8_lossy(field).into_owned(),
            })?;
            if !v.is_finite() {
                return Err(SysidError::NonFinite {
                    path: origin.to_string(),
                    line,
                    column: name.clone(),
                    value: v,
                });
            }
            Ok(v)
        };
        while rdr.read_byte_record(&mut record).map_err(csv_err)? {
            let line = record.position().map_or(0, |p| p.line());
            if record.len() == 1 && record.get(0).is_some_and(|f| f.is_empty()) {
                continue; // blank line
            }
            if record.len() != header.len() {
                return Err(SysidError::Csv {
                    path: origin.to_string(),
                    line,
                    message: format!(
                        "{} fields, but the header has {} columns",
                        record.len(),
                        header.len()
                    ),
                });
            }
            let t = parse(&record, 0, line)?;
            match n {
                0 => t0 = t,
                1 => {
                    ts = t - t0;
                    if ts.is_nan() || ts <= 0.0 {
                        return Err(SysidError::NonUniform {
                            path: origin.to_string(),
                            line,
                            step: ts,
                            ts,
                        });
                    }
                }
                _ => {
                    let step = t - t_prev;
                    if (step - ts).abs() > 0.01 * ts {
                        return Err(SysidError::NonUniform {
                            path: origin.to_string(),
                            line,
                            step,
                            ts,
                        });
                    }
                }
            }
            t_prev = t;
            if n == ubuf.cap {
                ubuf.grow();
                ybuf.grow();
            }
            for (k, &c) in cols.iter().enumerate() {
                let v = parse(&record, c, line)?;
                if k < nu {
                    ubuf.set(n, k, v);
                } else {
                    ybuf.set(n, k - nu, v);
                }
            }
            n += 1;
        }
        if n < 2 {
            return Err(SysidError::Csv {
                path: origin.to_string(),
                line: 1 + n as u64,
                message: format!("{n} data rows: at least 2 are needed for a sample time"),
            });
        }
        // The sample time over the whole record is more accurate than the first step
        // when times are printed with few digits.
        let ts = (t_prev - t0) / (n - 1) as f64;
        let u = ubuf.finish(n);
        let y = ybuf.finish(n);
        Ok(Dataset {
            ts,
            t0,
            inputs: inputs.iter().map(|s| s.to_string()).collect(),
            outputs: outputs.iter().map(|s| s.to_string()).collect(),
            u,
            y,
            source: origin.to_string(),
        })
    }
}

/// Column-major storage filled row by row with a fixed column stride `cap`, so the
/// parsed values are written once into their final place (no per-column vectors to
/// concatenate: peak memory is the data itself, which matters at 1 M samples).
struct ColumnBuffer {
    data: Vec<f64>,
    cap: usize,
    ncols: usize,
}

impl ColumnBuffer {
    fn new(ncols: usize, cap: usize) -> Self {
        let cap = cap.max(16);
        ColumnBuffer {
            data: vec![0.0; cap * ncols],
            cap,
            ncols,
        }
    }

    #[inline]
    fn set(&mut self, row: usize, col: usize, v: f64) {
        self.data[col * self.cap + row] = v;
    }

    /// Double the column stride (only when the row-count hint was too small).
    fn grow(&mut self) {
        let new_cap = self.cap * 2;
        let mut d = vec![0.0; new_cap * self.ncols];
        for j in 0..self.ncols {
            d[j * new_cap..j * new_cap + self.cap]
                .copy_from_slice(&self.data[j * self.cap..(j + 1) * self.cap]);
        }
        self.data = d;
        self.cap = new_cap;
    }

    /// Compact the first `n` rows of each column in place and hand the buffer over.
    fn finish(mut self, n: usize) -> DMatrix<f64> {
        for j in 1..self.ncols {
            self.data.copy_within(j * self.cap..j * self.cap + n, j * n);
        }
        self.data.truncate(n * self.ncols);
        DMatrix::from_vec(n, self.ncols, self.data)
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
