//! fmpy-compatible result CSV (`fmpy.util.write_csv`): a header of quoted names starting
//! with `"time"`, then one row per communication point.
//!
//! Values are written in shortest round-trip form laid out as Rust's `{:?}` of `f64`
//! (see [`push_literal`] for the one digit where it may differ), so reading the file
//! back gives every value bit for bit — what makes "same seed ⇒ byte-identical CSV" and
//! the 1e-9 comparisons against fmpy meaningful. (fmpy writes `str(float)`, also
//! shortest round-trip; the two differ only in exponent spelling, e.g. `1e-7` vs
//! `1e-07`, which every CSV reader parses alike.)

use crate::error::CosimError;
use crate::master::{RowSink, Trajectory};
use std::io::Write;
use std::path::{Path, PathBuf};
use twolink_fmi_import::ImportError;

/// `ryu`'s text of a tiny nonzero `v` (|v| < 1e-5) when it is in scientific notation,
/// which it then lays out as `Debug` does ("1.5e-7", "1e-300"); `None` otherwise.
fn exponential(buffer: &mut ryu::Buffer, v: f64) -> Option<&str> {
    if v == 0.0 || v.abs() >= 1e-5 {
        return None;
    }
    let text = buffer.format_finite(v);
    text.contains('e').then_some(text)
}

/// Append `v` to `line` in the layout of `format!("{v:?}")` (`nan`, `inf`, `-inf` aside),
/// shortest round-trip digits.
///
/// Where Rust's `Debug` prints positional notation (1e-4 ≤ |v| < 1e16) the text comes
/// from `ryu`, several times faster than `core::fmt` (formatting was the master's largest
/// cost per row) and laid out alike there ("12.5", "0.00125", "1250.0"). The two pick
/// the same shortest digits except when the exact value lies halfway between two
/// shortest candidates: `ryu` then rounds half to even, as Python's `repr` (so fmpy)
/// does, where `Debug` rounds half up (602268257439215.25: "…215.2", not "…215.3"). Both
/// read back to the same f64. Tiny values in scientific notation come from `ryu` too
/// ([`exponential`]); elsewhere (zero, huge, 1e-5 ≤ |v| < 1e-4) `Debug` writes it.
/// `debug_layout_and_round_trip_are_kept` checks all of this.
fn push_literal(line: &mut String, v: f64) {
    use std::fmt::Write as _;
    if v.is_nan() {
        line.push_str("nan");
    } else if v.is_infinite() {
        line.push_str(if v > 0.0 { "inf" } else { "-inf" });
    } else if (1e-4..1e16).contains(&v.abs()) {
        line.push_str(ryu::Buffer::new().format_finite(v));
    } else if let Some(text) = exponential(&mut ryu::Buffer::new(), v) {
        line.push_str(text);
    } else {
        // Writing into a String cannot fail.
        let _ = write!(line, "{v:?}");
    }
}

fn header_line(names: &[String]) -> String {
    let mut header = String::from("\"time\"");
    for name in names {
        header.push_str(",\"");
        header.push_str(&name.replace('"', "\"\""));
        header.push('"');
    }
    header.push('\n');
    header
}

/// Lays out data rows. Each column keeps the text of its previous value and reuses it
/// when the value repeats bit for bit: in a closed loop most columns (set-points, QP
/// status, flags) hold the same value for the whole run, and formatting them anew was
/// most of the cost of a row. The text is the same either way.
#[derive(Default)]
struct RowFormatter {
    line: String,
    /// Per column: the bits of the previous value and its text (empty: none yet).
    previous: Vec<(u64, String)>,
}

impl RowFormatter {
    /// The row `time, values…` with its newline.
    fn format(&mut self, time: f64, values: &[f64]) -> &str {
        self.line.clear();
        push_literal(&mut self.line, time);
        self.previous.resize_with(values.len(), Default::default);
        for (&v, (bits, text)) in values.iter().zip(&mut self.previous) {
            if text.is_empty() || *bits != v.to_bits() {
                text.clear();
                push_literal(text, v);
                *bits = v.to_bits();
            }
            self.line.push(',');
            self.line.push_str(text);
        }
        self.line.push('\n');
        &self.line
    }
}

/// Write `trajectory` as CSV text.
pub fn write_csv_to(out: &mut impl Write, trajectory: &Trajectory) -> std::io::Result<()> {
    out.write_all(header_line(&trajectory.names).as_bytes())?;
    let mut rows = RowFormatter::default();
    let mut values = vec![0.0; trajectory.columns.len()];
    for (k, t) in trajectory.time.iter().enumerate() {
        for (v, c) in values.iter_mut().zip(&trajectory.columns) {
            *v = c[k];
        }
        out.write_all(rows.format(*t, &values).as_bytes())?;
    }
    Ok(())
}

/// A CSV file written row by row as a co-simulation produces them
/// ([`crate::CoSimulation::run_into`]) by the output rule of `twolink_files`: rows go to
/// a temporary file in the target's directory, which [`CsvFileSink::finish`] renames to
/// the target; dropped unfinished (an error, a panic) or at a handled signal, the
/// temporary file is removed, so a failed run never leaves a partial CSV behind. Memory:
/// one buffered writer, whatever the number of rows.
pub struct CsvFileSink {
    path: PathBuf,
    out: Option<twolink_files::OutputFile>,
    formatter: RowFormatter,
    rows: usize,
}

impl CsvFileSink {
    /// Create the temporary file next to `path` (refused: a directory, a device, a
    /// FIFO, a declared input).
    pub fn create(path: &Path) -> Result<Self, CosimError> {
        let out = twolink_files::OutputFile::create(path).map_err(CosimError::from)?;
        Ok(CsvFileSink {
            path: path.to_path_buf(),
            out: Some(out),
            formatter: RowFormatter::default(),
            rows: 0,
        })
    }

    fn write_error(&self, source: std::io::Error) -> CosimError {
        ImportError::Write {
            path: self.path.display().to_string(),
            source,
        }
        .into()
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), CosimError> {
        write_to(&mut self.out, bytes).map_err(|e| self.write_error(e))
    }

    /// Flush, sync and rename the temporary file to the final path; returns the number
    /// of data rows written.
    pub fn finish(mut self) -> Result<usize, CosimError> {
        let out = self.out.take().expect("finish is called once");
        out.commit().map_err(CosimError::from)?;
        Ok(self.rows)
    }
}

fn write_to(out: &mut Option<twolink_files::OutputFile>, bytes: &[u8]) -> std::io::Result<()> {
    match out {
        Some(w) => w.write_all(bytes),
        None => Err(std::io::Error::other("the CSV file was already finished")),
    }
}

impl RowSink for CsvFileSink {
    fn begin(&mut self, names: &[String]) -> Result<(), CosimError> {
        self.write(header_line(names).as_bytes())
    }

    fn row(&mut self, time: f64, values: &[f64]) -> Result<(), CosimError> {
        // Fields borrowed apart: the row's text lives in the formatter.
        let line = self.formatter.format(time, values);
        let result = write_to(&mut self.out, line.as_bytes());
        self.rows += 1;
        result.map_err(|e| self.write_error(e))
    }
}

/// Write `trajectory` to `path` atomically (a sibling temporary file, then rename), so a
/// failed write never leaves a partial CSV behind.
pub fn write_csv(path: &Path, trajectory: &Trajectory) -> Result<(), CosimError> {
    let mut sink = CsvFileSink::create(path)?;
    sink.begin(&trajectory.names)?;
    let mut values = vec![0.0; trajectory.columns.len()];
    for (k, t) in trajectory.time.iter().enumerate() {
        for (v, c) in values.iter_mut().zip(&trajectory.columns) {
            *v = c[k];
        }
        sink.row(*t, &values)?;
    }
    sink.finish().map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A column's cached text is reused only for the very same bits: each row of a
    /// reused formatter equals the row written from scratch, through repeats, 0.0 vs
    /// −0.0, NaN payloads and a change of the column count.
    #[test]
    fn repeated_values_give_the_same_text_as_fresh_formatting() {
        let other_nan = f64::from_bits(f64::NAN.to_bits() ^ 1);
        let rows: [&[f64]; 8] = [
            &[1.5, 0.0, f64::NAN, 2.0],
            &[1.5, -0.0, f64::NAN, 2.0],
            &[1.5, -0.0, other_nan, 2.0],
            &[1.5000000000000002, 0.0, 1e-7, 2.0],
            &[1.5000000000000002, 0.0, 1e-7, 2.0],
            &[1.5, 0.0],
            &[1.5, 0.0, 3.0, 4.0, 5.0],
            &[f64::INFINITY, 0.0, 3.0, 4.0, 5.0],
        ];
        let mut reused = RowFormatter::default();
        for (k, values) in rows.iter().enumerate() {
            let t = 0.05 * k as f64;
            let mut expected = String::new();
            push_literal(&mut expected, t);
            for v in *values {
                expected.push(',');
                push_literal(&mut expected, *v);
            }
            expected.push('\n');
            assert_eq!(reused.format(t, values), expected, "row {k}");
        }
        assert_eq!(reused.format(0.0, &[-0.0]), "0.0,-0.0\n");
    }

    #[test]
    fn debug_layout_and_round_trip_are_kept() {
        let mut line = String::new();
        let mut check = |v: f64| {
            line.clear();
            push_literal(&mut line, v);
            if v.is_nan() {
                assert_eq!(line, "nan");
                return;
            }
            let debug = format!("{v:?}");
            let back: f64 = line.parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{line} does not read back");
            if line != debug {
                // Only a tie may differ, in its last digit: same length, both exact.
                let (a, b) = (line.as_bytes(), debug.as_bytes());
                let last = a.len() - 1;
                assert!(
                    a.len() == b.len() && a[..last] == b[..last] && a[last].abs_diff(b[last]) == 1,
                    "{line} vs Debug {debug}"
                );
                assert_eq!(debug.parse::<f64>().unwrap().to_bits(), v.to_bits());
            }
        };
        // The ends of the positional range, either side, and round numbers.
        let edges: [f64; 6] = [
            1e-4,
            1e16,
            1.0,
            0.1 + 0.2,
            123456789012345.6,
            9007199254740993.0,
        ];
        for e in edges {
            for v in [e, e.next_up(), e.next_down()] {
                check(v);
                check(-v);
            }
        }
        for k in -30..=30 {
            check(10f64.powi(k));
            check(-2.5 * 10f64.powi(k));
        }
        for v in [
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            5e-324,
            f64::MAX,
            f64::INFINITY,
            f64::NAN,
        ] {
            check(v);
            check(-v);
        }
        // Either side of ryu's switch to scientific notation, near 1e-5.
        for k in 0..2000 {
            check(9.9e-6 + k as f64 * 1e-10);
        }
        // Any bit pattern, and magnitudes spread evenly in log scale over 1e-12 … 1e18.
        let mut rng = crate::Xoshiro256::seed_from_u64(11);
        for _ in 0..200_000 {
            check(f64::from_bits(rng.next_u64()));
            let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            let v = 10f64.powf(-12.0 + 30.0 * u);
            check(v);
            check(-(v * 7.0).round() / 7.0);
        }
        // The tie: exactly 602268257439215.25, half to even as Python's repr.
        let mut tie = String::new();
        let halfway = 602_268_257_439_215.0 + 0.25; // exact in f64
        push_literal(&mut tie, halfway);
        assert_eq!(tie, "602268257439215.2");
        assert_eq!(format!("{halfway:?}"), "602268257439215.3");
    }

    fn traj() -> Trajectory {
        Trajectory {
            names: vec!["q1".into(), "tau \"1\"".into()],
            time: vec![0.0, 0.05, 0.1],
            columns: vec![
                vec![-std::f64::consts::FRAC_PI_2, 1e-7, 0.1 + 0.2],
                vec![1177.2, -0.0, 1.5e300],
            ],
        }
    }

    #[test]
    fn header_quoted_rows_round_trip_exactly() {
        let mut buf = Vec::new();
        write_csv_to(&mut buf, &traj()).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], r#""time","q1","tau ""1""""#);
        assert_eq!(lines[1], "0.0,-1.5707963267948966,1177.2");
        assert_eq!(lines[2], "0.05,1e-7,-0.0");
        assert_eq!(lines[3], "0.1,0.30000000000000004,1.5e300");
        assert_eq!(lines.len(), 4);
        let t = traj();
        for (k, line) in lines[1..].iter().enumerate() {
            let v: Vec<f64> = line.split(',').map(|s| s.parse().unwrap()).collect();
            assert_eq!(v[0].to_bits(), t.time[k].to_bits());
            assert_eq!(v[1].to_bits(), t.columns[0][k].to_bits());
            assert_eq!(v[2].to_bits(), t.columns[1][k].to_bits());
        }
    }

    #[test]
    fn file_write_is_atomic_and_errors_name_the_path() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.csv");
        write_csv(&p, &traj()).unwrap();
        assert!(std::fs::read_to_string(&p).unwrap().starts_with("\"time\""));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let bad = dir.path().join("no/such/dir/out.csv");
        let e = write_csv(&bad, &traj()).unwrap_err().to_string();
        assert!(e.contains("no/such/dir/out.csv"), "{e}");
        assert!(e.starts_with("cannot write"), "{e}");
    }

    #[test]
    fn a_fifo_is_never_replaced_by_the_rename() {
        // Stands for /dev/null & co. (a FIFO of our own: the shared machine's /dev/null
        // was seen replaced by other processes).
        use std::os::unix::fs::FileTypeExt;
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("out.fifo");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        let e = write_csv(&fifo, &traj()).unwrap_err().to_string();
        assert!(
            e.contains("out.fifo: a FIFO (named pipe), not a regular file"),
            "{e}"
        );
        assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    }
}
