//! The data rows of a half round: each field read and checked (finite, within
//! [`VALUE_MAX_ABS`]), the times checked increasing and uniform, the first bad row kept
//! for the merge.

use super::fields::{parse_f64, parse_row_fast, split_fields, unquote};
use super::lines::line_too_long;
use super::{CSV_LINE_MAX_BYTES, VALUE_MAX_ABS};
use crate::SysidError;
use twolink_lti::message::{excerpt_bytes, EXCERPT_MAX_CHARS};

/// What a data row is read with: the header and where each requested column is.
pub(super) struct RowReader<'a> {
    pub(super) origin: &'a str,
    pub(super) header: &'a [String],
    /// `slot[c] = Some(k)`: field c holds requested column k (inputs first, then outputs).
    pub(super) slot: &'a [Option<usize>],
    /// false: every row by the general path (the tests compare the two).
    pub(super) fast_rows: bool,
    /// Fewest bytes of a row and its line end (the last line may have no line end).
    pub(super) row_bytes_min: usize,
}

/// What a half round leaves to the merge (its rows are already in the columns). Kept
/// from round to round (cleared, not freed), so its memory is touched once.
#[derive(Default)]
pub(super) struct HalfRows {
    /// Rows written, from the start of the half's column slices.
    pub(super) rows: usize,
    /// Time and line of the leading rows whose time checks are left to the merge (none,
    /// the first, or every row: see [`Checks`]).
    pub(super) deferred: Vec<(f64, u64)>,
    /// The checks run on this thread, their state after the half's last row.
    pub(super) checks: Option<TimeChecks>,
    /// Number of the last line looked at.
    pub(super) last_line: u64,
    /// The bad line that ended the run, if one did (its time already checked unless
    /// that check is left to the merge too).
    pub(super) stop: Option<BadRow>,
}

/// How a half checks its times.
#[derive(Clone, Copy)]
pub(super) enum Checks {
    /// Its rows follow the rows these checks have seen: every row is checked here.
    From(TimeChecks),
    /// Its rows follow rows not checked yet (the other half's): the first row's check is
    /// left to the merge, the others' too unless the sample time is known (`Some`).
    After(Option<f64>),
}

/// A bad line. `time`: its time and line number when the time field itself parsed —
/// a plain scan checks the time (increasing, uniform) before the other fields, so those
/// checks come first in the merge too.
pub(super) struct BadRow {
    pub(super) error: SysidError,
    pub(super) time: Option<(f64, u64)>,
}

impl RowReader<'_> {
    /// Most rows `text` of `lines` lines can hold: no more than its lines, nor than
    /// its bytes can hold (so a file of blank lines reserves no room per byte).
    pub(super) fn room(&self, text: &[u8], lines: usize) -> usize {
        lines.min((text.len() + 1) / self.row_bytes_min)
    }

    /// One field as a value, or its error (not a number, not finite, out of range).
    pub(super) fn value(&self, field: &[u8], c: usize, line: u64) -> Result<f64, SysidError> {
        let (origin, header) = (self.origin, self.header);
        let text = unquote(field);
        let value = parse_f64(text).ok_or_else(|| SysidError::NotNumeric {
            path: origin.to_string(),
            line,
            column: header[c].clone(),
            text: excerpt_bytes(field, EXCERPT_MAX_CHARS),
        })?;
        if !value.is_finite() {
            return Err(SysidError::NonFinite {
                path: origin.to_string(),
                line,
                column: header[c].clone(),
                value,
            });
        }
        if value.abs() > VALUE_MAX_ABS {
            return Err(SysidError::OutOfRange {
                what: format!("{origin}: line {line}, column `{}`", header[c]),
                value,
            });
        }
        Ok(value)
    }

    /// Parse the lines of `text` (whole lines; the first is line `first_line`) into
    /// `cols` (one slice per requested column, inputs then outputs, room for a row per
    /// line), with the time checks as `checks` says; `out` is overwritten.
    pub(super) fn parse(
        &self,
        text: &[u8],
        first_line: u64,
        cols: &mut [&mut [f64]],
        checks: Checks,
        out: &mut HalfRows,
    ) {
        out.rows = 0;
        out.deferred.clear();
        out.last_line = first_line - 1;
        out.stop = None;
        let (mut own, known_ts) = match checks {
            Checks::From(c) => (Some(c), None),
            Checks::After(ts) => (None, ts),
        };
        let mut values = vec![0.0f64; cols.len()];
        let mut fields: Vec<(usize, usize)> = Vec::new();
        let mut pos = 0;
        while pos < text.len() {
            let end = memchr::memchr(b'\n', &text[pos..]).map_or(text.len(), |k| pos + k);
            let row_start = pos;
            let mut row = &text[pos..end];
            pos = end + 1;
            out.last_line += 1;
            let line = out.last_line;
            if row.len() > CSV_LINE_MAX_BYTES {
                out.stop = Some(BadRow {
                    error: line_too_long(self.origin, line),
                    time: None,
                });
                break;
            }
            if let [head @ .., b'\r'] = row {
                row = head;
            }
            if row.trim_ascii().is_empty() {
                continue; // blank line
            }
            match self.row(row, &text[row_start..], line, &mut values, &mut fields) {
                Ok(t) => {
                    match own.as_mut() {
                        Some(c) => {
                            if let Err(error) = c.check(self.origin, t, line) {
                                out.stop = Some(BadRow { error, time: None });
                                break;
                            }
                        }
                        None => {
                            out.deferred.push((t, line));
                            // Once the merge has checked this row against the rows
                            // before, the next ones follow it (any row past the second:
                            // only the step is checked).
                            own = known_ts.map(|ts| TimeChecks {
                                n: 2,
                                t0: t,
                                t_prev: t,
                                ts,
                            });
                        }
                    }
                    for (column, &v) in cols.iter_mut().zip(&values) {
                        column[out.rows] = v;
                    }
                    out.rows += 1;
                }
                Err(mut bad) => {
                    // A plain scan checks the time before the other fields.
                    if let (Some(c), Some((t, line))) = (own.as_mut(), bad.time) {
                        if let Err(error) = c.check(self.origin, t, line) {
                            bad.error = error;
                        }
                        bad.time = None;
                    }
                    out.stop = Some(bad);
                    break;
                }
            }
        }
        out.checks = own;
    }

    /// One data row `text` into `values`; returns its time. `with_tail`: the buffer
    /// from the row's start on (the row, its line end and what follows).
    #[inline]
    pub(super) fn row(
        &self,
        text: &[u8],
        with_tail: &[u8],
        line: u64,
        values: &mut [f64],
        fields: &mut Vec<(usize, usize)>,
    ) -> Result<f64, BadRow> {
        if self.fast_rows {
            if let Some(t) = parse_row_fast(with_tail, text.len(), self.slot, values) {
                return Ok(t);
            }
        }
        let early = |error| BadRow { error, time: None };
        split_fields(text, fields);
        if fields.len() != self.header.len() {
            return Err(early(SysidError::Csv {
                path: self.origin.to_string(),
                line,
                message: format!(
                    "{} fields, but the header has {} columns",
                    fields.len(),
                    self.header.len()
                ),
            }));
        }
        let t = self
            .value(&text[fields[0].0..fields[0].1], 0, line)
            .map_err(early)?;
        for (c, &(a, b)) in fields.iter().enumerate().skip(1) {
            if let Some(k) = self.slot[c] {
                values[k] = self.value(&text[a..b], c, line).map_err(|error| BadRow {
                    error,
                    time: Some((t, line)),
                })?;
            }
        }
        Ok(t)
    }
}

/// The time checks of the rows in file order (increasing, uniform).
#[derive(Clone, Copy, Default)]
pub(super) struct TimeChecks {
    /// Rows checked.
    pub(super) n: usize,
    pub(super) t0: f64,
    pub(super) t_prev: f64,
    pub(super) ts: f64,
}

impl TimeChecks {
    /// Check the next row's time `t` (at line `line`).
    #[inline]
    pub(super) fn check(&mut self, origin: &str, t: f64, line: u64) -> Result<(), SysidError> {
        match self.n {
            0 => self.t0 = t,
            _ if t <= self.t_prev => {
                return Err(SysidError::NonIncreasing {
                    path: origin.to_string(),
                    line,
                    t,
                    t_prev: self.t_prev,
                })
            }
            1 => self.ts = t - self.t0,
            _ => {
                let step = t - self.t_prev;
                if (step - self.ts).abs() > 0.01 * self.ts {
                    return Err(SysidError::NonUniform {
                        path: origin.to_string(),
                        line,
                        step,
                        ts: self.ts,
                    });
                }
            }
        }
        self.t_prev = t;
        self.n += 1;
        Ok(())
    }
}
