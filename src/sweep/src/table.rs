//! The results table and its journal.
//!
//! **Table** (`--out results.csv`): CSV, one row per sample sorted by id, columns
//! `sample_id, status, <parameters…>, <metrics…>, reason`. Every value is text that
//! reads back as the value that ran (shortest round-trip floats), so the table is a
//! pure function of the spec and the build: byte-identical whatever the threads, the
//! order or the machines. Wall times are not: they go to `results.timing.csv`
//! (`sample_id, wall_time_s`).
//!
//! **Journal** (`results.csv.journal`, a `twolink_files::journal`): the rows in the order
//! they finished, each with its wall time, under a first line naming the spec's
//! fingerprint and the table's header. A run appends to it as samples finish; a rerun
//! reads it and skips the ids it holds; when every id is there the table and the timing
//! file are written (output rule) and the journal removed.

use crate::metrics::Column;
use crate::run::{Prepared, Row, Status};
use crate::spec::Metric;
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The journal's first line for a sweep of this fingerprint.
pub fn journal_header(fingerprint: &str) -> String {
    format!("# twolink sweep journal {fingerprint}")
}

/// Where the journal and the timing file of table `out` are.
pub fn journal_path(out: &Path) -> PathBuf {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(".journal");
    out.with_file_name(name)
}

pub fn timing_path(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .unwrap_or_default()
        .to_string_lossy()
        .into_owned();
    let ext = out
        .extension()
        .map_or("csv".to_string(), |e| e.to_string_lossy().into_owned());
    out.with_file_name(format!("{stem}.timing.{ext}"))
}

/// The table's header fields.
pub fn header(prepared: &Prepared) -> Vec<String> {
    let mut h = vec!["sample_id".to_string(), "status".to_string()];
    h.extend(prepared.spec.parameters.iter().map(|p| p.column()));
    h.extend(prepared.metric_columns.iter().map(|c| c.name.clone()));
    h.push("reason".into());
    h
}

/// One CSV record as a line (no line end), fields quoted where needed.
pub fn csv_line(fields: &[String]) -> String {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    // Writing to memory cannot fail; a field is any text.
    let _ = w.write_record(fields);
    let bytes = w.into_inner().unwrap_or_default();
    let text = String::from_utf8_lossy(&bytes).into_owned();
    text.strip_suffix('\n').unwrap_or(&text).to_string()
}

fn parse_line(line: &str) -> Result<Vec<String>> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(line.as_bytes());
    let record = r
        .records()
        .next()
        .context("an empty line")?
        .context("not a CSV record")?;
    Ok(record.iter().map(str::to_string).collect())
}

fn metric_text(c: &Column, v: f64, status: Status) -> String {
    if status == Status::Error {
        return String::new();
    }
    match c.metric {
        Metric::BoundViolations | Metric::QpFailures if v.is_finite() => format!("{}", v as u64),
        _ => format!("{v:?}"),
    }
}

/// The table fields of `row`.
pub fn row_fields(prepared: &Prepared, row: &Row) -> Vec<String> {
    let mut f = vec![row.id.to_string(), row.status.as_str().to_string()];
    f.extend(row.parameters.iter().cloned());
    for (c, v) in prepared.metric_columns.iter().zip(&row.metrics) {
        f.push(metric_text(c, *v, row.status));
    }
    f.push(row.reason.clone());
    f
}

/// The journal line of `row`: its table fields and its wall time.
pub fn journal_line(prepared: &Prepared, row: &Row) -> String {
    let mut f = row_fields(prepared, row);
    f.push(format!("{:.6}", row.wall_time));
    csv_line(&f)
}

/// The journal's CSV header line.
pub fn journal_columns(prepared: &Prepared) -> String {
    let mut h = header(prepared);
    h.push("wall_time_s".into());
    csv_line(&h)
}

/// A row read back from a table or journal line (`with_wall_time`: the journal's
/// extra field), checked against the spec: its id in range, its parameters the draws.
pub fn parse_row(prepared: &Prepared, line: &str, with_wall_time: bool) -> Result<Row> {
    let fields = parse_line(line)?;
    let n_params = prepared.spec.parameters.len();
    let n_metrics = prepared.metric_columns.len();
    let expected = 3 + n_params + n_metrics + usize::from(with_wall_time);
    if fields.len() != expected {
        bail!("{} fields, the table has {expected}", fields.len());
    }
    let id: u64 = fields[0]
        .parse()
        .with_context(|| format!("sample id {:?}", fields[0]))?;
    if id >= prepared.spec.samples {
        bail!(
            "sample id {id}: the spec has {} samples",
            prepared.spec.samples
        );
    }
    let status = Status::parse(&fields[1]).with_context(|| format!("status {:?}", fields[1]))?;
    let parameters = fields[2..2 + n_params].to_vec();
    let drawn = prepared.parameter_text(id)?;
    if parameters != drawn {
        bail!(
            "sample {id} ran with {} where the spec draws {}: the rows are from another spec",
            parameters.join(", "),
            drawn.join(", ")
        );
    }
    let metrics = fields[2 + n_params..2 + n_params + n_metrics]
        .iter()
        .map(|t| {
            if t.is_empty() {
                Ok(f64::NAN)
            } else {
                t.parse::<f64>()
            }
        })
        .collect::<Result<Vec<f64>, _>>()
        .context("a metric that is not a number")?;
    let reason = fields[2 + n_params + n_metrics].clone();
    let wall_time = if with_wall_time {
        fields[expected - 1].parse().unwrap_or(f64::NAN)
    } else {
        f64::NAN
    };
    Ok(Row {
        id,
        status,
        parameters,
        metrics,
        reason,
        wall_time,
    })
}

/// Rows by id. A sample that ran twice (a retried batch) must have given the same row.
#[derive(Debug, Default)]
pub struct Rows {
    pub by_id: BTreeMap<u64, Row>,
}

impl Rows {
    /// Add `row`; an error if the same id gave another row before (the runs would not be
    /// deterministic).
    pub fn insert(&mut self, prepared: &Prepared, row: Row) -> Result<bool> {
        match self.by_id.get(&row.id) {
            Some(old) => {
                if row_fields(prepared, old) != row_fields(prepared, &row) {
                    bail!(
                        "sample {} ran twice with different results ({} and {})",
                        row.id,
                        csv_line(&row_fields(prepared, old)),
                        csv_line(&row_fields(prepared, &row))
                    );
                }
                Ok(false)
            }
            None => {
                self.by_id.insert(row.id, row);
                Ok(true)
            }
        }
    }

    pub fn len(&self) -> usize {
        self.by_id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.by_id.is_empty()
    }

    /// Every id of the spec is here.
    pub fn complete(&self, samples: u64) -> bool {
        self.by_id.len() as u64 == samples
    }
}

/// What a finished table and its timing file hold (`None`: no table).
pub fn read_table(prepared: &Prepared, out: &Path) -> Result<Option<Rows>> {
    if !out.exists() {
        return Ok(None);
    }
    let text =
        twolink_files::read_to_string_bounded(out, twolink_files::journal::MAX_JOURNAL_BYTES)?;
    let mut lines = text.lines();
    let head = lines.next().unwrap_or_default();
    if head != csv_line(&header(prepared)) {
        bail!(
            "{} is not this sweep's table (its columns differ); write to another --out",
            out.display()
        );
    }
    let mut wall = BTreeMap::new();
    let timing = timing_path(out);
    if timing.is_file() {
        let t = twolink_files::read_to_string_bounded(
            &timing,
            twolink_files::journal::MAX_JOURNAL_BYTES,
        )?;
        for line in t.lines().skip(1) {
            if let Some((id, w)) = line.split_once(',') {
                if let (Ok(id), Ok(w)) = (id.parse::<u64>(), w.parse::<f64>()) {
                    wall.insert(id, w);
                }
            }
        }
    }
    let mut rows = Rows::default();
    for (i, line) in lines.enumerate() {
        let mut row = parse_row(prepared, line, false)
            .with_context(|| format!("{} line {}", out.display(), i + 2))?;
        row.wall_time = wall.get(&row.id).copied().unwrap_or(f64::NAN);
        rows.insert(prepared, row)?;
    }
    Ok(Some(rows))
}

/// Write the sorted table and timing file of `rows` (complete) by the output rule.
pub fn write_table(prepared: &Prepared, out: &Path, rows: &Rows) -> Result<()> {
    let mut text = csv_line(&header(prepared));
    text.push('\n');
    let mut timing = String::from("sample_id,wall_time_s\n");
    for row in rows.by_id.values() {
        text.push_str(&csv_line(&row_fields(prepared, row)));
        text.push('\n');
        if row.wall_time.is_finite() {
            timing.push_str(&format!("{},{:.6}\n", row.id, row.wall_time));
        } else {
            timing.push_str(&format!("{},\n", row.id));
        }
    }
    twolink_files::write_atomic(out, text.as_bytes())?;
    twolink_files::write_atomic(&timing_path(out), timing.as_bytes())?;
    Ok(())
}
