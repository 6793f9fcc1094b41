//! A reference trajectory known in advance: a table of times and one value per output,
//! read from fmpy's CSV format, linearly interpolated at sample times and held constant
//! before its first and after its last row. The MPC FMU reads one for reference preview
//! ([`ReferenceTable::preview_rows`] feeds [`crate::Mpc::step_with_preview`]); the
//! pipeline writes and reads the same format.

use std::fmt::Write as _;

/// Largest reference table accepted (rows), so a table can never exhaust the host's
/// memory: 10 million rows = 24 h at 100 Hz with two outputs is 240 MB of values.
pub const MAX_REFERENCE_ROWS: usize = 10_000_000;

/// Why a reference table was refused (the message names the line and column).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("reference table: {0}")]
pub struct ReferenceError(String);

/// Times (strictly increasing) and rows of one value per named column.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceTable {
    columns: Vec<String>,
    times: Vec<f64>,
    /// Row-major: `values[i * width + j]` is column `j` at `times[i]`.
    values: Vec<f64>,
}

impl ReferenceTable {
    /// A table from rows; `columns` names the value columns. Errors on no rows, a row of
    /// the wrong width, non-finite numbers or times that do not increase strictly.
    pub fn new(
        columns: Vec<String>,
        times: Vec<f64>,
        rows: &[Vec<f64>],
    ) -> Result<Self, ReferenceError> {
        let width = columns.len();
        if width == 0 {
            return Err(ReferenceError("no value columns".into()));
        }
        if times.is_empty() || times.len() != rows.len() {
            return Err(ReferenceError(format!(
                "{} times for {} rows (at least one row needed)",
                times.len(),
                rows.len()
            )));
        }
        let mut values = Vec::with_capacity(rows.len() * width);
        for (i, row) in rows.iter().enumerate() {
            if row.len() != width {
                return Err(ReferenceError(format!(
                    "row {i} has {} values, expected {width}",
                    row.len()
                )));
            }
            values.extend_from_slice(row);
        }
        let table = ReferenceTable {
            columns,
            times,
            values,
        };
        table.check()?;
        Ok(table)
    }

    fn check(&self) -> Result<(), ReferenceError> {
        if let Some(i) = self.times.iter().position(|t| !t.is_finite()) {
            return Err(ReferenceError(format!("time of row {i} is not finite")));
        }
        if let Some(k) = self.values.iter().position(|v| !v.is_finite()) {
            let width = self.columns.len();
            return Err(ReferenceError(format!(
                "row {}, column `{}` is not finite",
                k / width,
                self.columns[k % width]
            )));
        }
        if let Some(i) = self.times.windows(2).position(|w| w[1] <= w[0]) {
            return Err(ReferenceError(format!(
                "time must increase strictly: row {} has t = {} after t = {}",
                i + 1,
                self.times[i + 1],
                self.times[i]
            )));
        }
        Ok(())
    }

    /// Parse fmpy's CSV: a header with `time` and the named `columns` (in any order,
    /// names optionally in double quotes; other columns ignored), then one row per time.
    /// Blank lines are skipped. Errors name the line and column.
    pub fn from_csv_str(text: &str, columns: &[&str]) -> Result<Self, ReferenceError> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines
            .next()
            .ok_or_else(|| ReferenceError("the file is empty".into()))?;
        // Quoted or not (fmpy and twolink quote every name); a comma inside quotes,
        // brackets or a Q-name belongs to the name.
        let names: Vec<String> = twolink_fmi_schema::names::split_names(header);
        let find = |name: &str| {
            names.iter().position(|h| *h == name).ok_or_else(|| {
                ReferenceError(format!(
                    "no column `{name}` in the header (found: {})",
                    truncated(&names.join(", "), 200)
                ))
            })
        };
        let time_col = find("time")?;
        let value_cols = columns
            .iter()
            .map(|c| find(c))
            .collect::<Result<Vec<_>, _>>()?;
        let mut times = Vec::new();
        let mut values = Vec::new();
        for (line_index, line) in lines {
            if times.len() >= MAX_REFERENCE_ROWS {
                return Err(ReferenceError(format!(
                    "more than {MAX_REFERENCE_ROWS} rows"
                )));
            }
            let fields: Vec<&str> = line.split(',').collect();
            let number = |c: usize| -> Result<f64, ReferenceError> {
                let field = fields.get(c).map(|s| s.trim()).unwrap_or("");
                field
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        ReferenceError(format!(
                            "line {}, column `{}`: `{}` is not a finite number",
                            line_index + 1,
                            names[c],
                            truncated(field, 40)
                        ))
                    })
            };
            times.push(number(time_col)?);
            for &c in &value_cols {
                values.push(number(c)?);
            }
        }
        if times.is_empty() {
            return Err(ReferenceError("no data rows after the header".into()));
        }
        let table = ReferenceTable {
            columns: columns.iter().map(|c| c.to_string()).collect(),
            times,
            values,
        };
        table.check()?;
        Ok(table)
    }

    /// fmpy's CSV of this table (`"time","<col>",…`), full precision (round-trips).
    pub fn to_csv(&self) -> String {
        let mut out = String::from("\"time\"");
        for c in &self.columns {
            let _ = write!(out, ",\"{c}\"");
        }
        out.push('\n');
        let width = self.columns.len();
        for (i, t) in self.times.iter().enumerate() {
            let _ = write!(out, "{t:?}");
            for v in &self.values[i * width..(i + 1) * width] {
                let _ = write!(out, ",{v:?}");
            }
            out.push('\n');
        }
        out
    }

    /// Value columns, in order.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// Times of the rows.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// Number of value columns.
    pub fn width(&self) -> usize {
        self.columns.len()
    }

    /// The row at `time`: linear interpolation between the neighbouring rows, the first
    /// row before the table's start, the last row after its end. Appends to `out`.
    pub fn sample_into(&self, time: f64, out: &mut Vec<f64>) {
        let width = self.width();
        let i = self.times.partition_point(|&t| t <= time);
        if i == 0 {
            out.extend_from_slice(&self.values[..width]);
        } else if i == self.times.len() {
            out.extend_from_slice(&self.values[(i - 1) * width..]);
        } else {
            let (t0, t1) = (self.times[i - 1], self.times[i]);
            let w = (time - t0) / (t1 - t0);
            let (a, b) = (
                &self.values[(i - 1) * width..i * width],
                &self.values[i * width..(i + 1) * width],
            );
            out.extend(a.iter().zip(b).map(|(a, b)| a + (b - a) * w));
        }
    }

    /// The row at `time` (see [`ReferenceTable::sample_into`]).
    pub fn sample(&self, time: f64) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.width());
        self.sample_into(time, &mut out);
        out
    }

    /// The rows `r(t0 + (k + i)·ts)`, `i = 1..=rows`, one after the other: the preview
    /// of the samples after sample `k` of a controller that samples at `t0 + k·ts`
    /// ([`crate::Mpc::step_with_preview`]'s argument). Each row is sampled at the very
    /// instant that later sample computes for itself, so the preview of sample `k + 1`
    /// is, bit for bit, the preview of sample `k` moved on by one row (its instants as
    /// `t + i·ts` would differ in the last bits, and a scheduled controller could then
    /// not continue its last condensing).
    pub fn preview_rows(&self, t0: f64, ts: f64, sample: u64, rows: usize) -> Vec<f64> {
        let mut out = Vec::with_capacity(rows * self.width());
        for i in 1..=rows as u64 {
            self.sample_into(t0 + (sample + i) as f64 * ts, &mut out);
        }
        out
    }
}

/// `text` cut to at most `max` characters, with "…" when cut (error messages quote
/// user input, and input can be huge).
fn truncated(text: &str, max: usize) -> String {
    match text.char_indices().nth(max) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> ReferenceTable {
        ReferenceTable::from_csv_str(
            "\"time\",\"b\",\"a\"\n0,10,1\n\n1,20,3\n3,20,-1\n",
            &["a", "b"],
        )
        .unwrap()
    }

    #[test]
    fn interpolates_between_rows_and_holds_outside() {
        let t = table();
        assert_eq!(t.columns(), ["a", "b"]);
        assert_eq!(t.sample(-5.0), [1.0, 10.0]);
        assert_eq!(t.sample(0.0), [1.0, 10.0]);
        assert_eq!(t.sample(0.25), [1.5, 12.5]);
        assert_eq!(t.sample(1.0), [3.0, 20.0]);
        assert_eq!(t.sample(2.0), [1.0, 20.0]);
        assert_eq!(t.sample(3.0), [-1.0, 20.0]);
        assert_eq!(t.sample(1e9), [-1.0, 20.0]);
    }

    #[test]
    fn column_names_may_hold_commas() {
        let text = "\"time\",\"'der(x,2)'.ref\",b.c[1,2].ref\n0,1,2\n1,3,4\n";
        let t = ReferenceTable::from_csv_str(text, &["b.c[1,2].ref", "'der(x,2)'.ref"]).unwrap();
        assert_eq!(t.sample(0.5), [3.0, 2.0]);
    }

    #[test]
    fn preview_rows_are_the_following_samples() {
        let t = table();
        assert_eq!(
            t.preview_rows(0.0, 0.5, 0, 3),
            [2.0, 15.0, 3.0, 20.0, 2.0, 20.0]
        );
        // Sample 2 of a controller started at t0 = −0.5: its preview is the samples at
        // 1.0, 1.5, 2.0, and the preview of sample 3 is the same moved on by one row.
        let two = t.preview_rows(-0.5, 0.5, 2, 3);
        assert_eq!(two, [3.0, 20.0, 2.0, 20.0, 1.0, 20.0]);
        assert_eq!(t.preview_rows(-0.5, 0.5, 3, 2), two[2..]);
    }

    #[test]
    fn csv_round_trips_bit_for_bit() {
        let t = ReferenceTable::new(
            vec!["q1_ref".into(), "q2_ref".into()],
            vec![0.0, 0.05, 0.1],
            &[
                vec![-std::f64::consts::FRAC_PI_2, 0.1 + 0.2],
                vec![1e-300, -0.0],
                vec![1.0 / 3.0, 7e12],
            ],
        )
        .unwrap();
        let back = ReferenceTable::from_csv_str(&t.to_csv(), &["q1_ref", "q2_ref"]).unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn bad_tables_are_refused_with_the_place() {
        let err = |text: &str| {
            ReferenceTable::from_csv_str(text, &["a"])
                .unwrap_err()
                .to_string()
        };
        assert!(err("").contains("empty"));
        assert!(err("time,b\n0,1\n").contains("no column `a`"));
        assert!(err("time,a\n").contains("no data rows"));
        assert!(err("time,a\n0,1\n1,x\n").contains("line 3, column `a`: `x`"));
        assert!(err("time,a\n0,1\n1,nan\n").contains("not a finite number"));
        assert!(err("time,a\n0,1\n0,2\n").contains("increase strictly"));
        assert!(err("time,a\n0,1\n1\n").contains("line 3, column `a`"));
        let long = format!("time,a\n0,{}\n", "9".repeat(100_000) + "x");
        assert!(err(&long).len() < 300, "quoted input is truncated");
        assert!(ReferenceTable::new(vec![], vec![0.0], &[vec![]]).is_err());
        assert!(ReferenceTable::new(vec!["a".into()], vec![], &[]).is_err());
    }
}
