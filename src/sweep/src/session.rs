//! The ways a sweep runs: into a table on this machine (resumable), a batch of ids to
//! standard output (what a dask worker runs), collecting batches from standard input
//! into the table (what the dask client feeds), and the plan a client asks first.

use crate::run::{run_ids, Prepared, Row, Status};
use crate::table::{self, Rows};
use anyhow::{bail, Context, Result};
use std::io::{BufRead, Write};
use std::path::Path;
use std::time::Instant;
use twolink_files::Journal;

/// How far a sweep got.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub samples: u64,
    /// Rows in the table or journal now.
    pub done: u64,
    /// Samples run by this call.
    pub ran: u64,
    pub failed: u64,
    pub errors: u64,
    /// The table was written (every sample done).
    pub complete: bool,
    pub seconds: f64,
}

/// `a-b,c,…` for sorted ids.
pub fn format_ranges(ids: &[u64]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < ids.len() {
        let mut j = i;
        while j + 1 < ids.len() && ids[j + 1] == ids[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            ids[i].to_string()
        } else {
            format!("{}-{}", ids[i], ids[j])
        });
        i = j + 1;
    }
    parts.join(",")
}

/// The ids of `a-b,c,…` (sorted, each once), all below `samples`.
pub fn parse_ranges(text: &str, samples: u64) -> Result<Vec<u64>> {
    let mut ids = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (a, b) = match part.split_once('-') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (part, part),
        };
        let parse = |t: &str| -> Result<u64> {
            t.parse::<u64>().with_context(|| {
                format!(
                    "--ids {}: {} is not a sample id",
                    twolink_files::quote(text),
                    twolink_files::quote(t)
                )
            })
        };
        let (a, b) = (parse(a)?, parse(b)?);
        if a > b || b >= samples {
            bail!(
                "--ids {}: {part} is not within 0-{} (the spec's samples)",
                twolink_files::quote(text),
                samples - 1
            );
        }
        ids.extend(a..=b);
    }
    ids.sort_unstable();
    ids.dedup();
    if ids.is_empty() {
        bail!("--ids {}: no sample id", twolink_files::quote(text));
    }
    Ok(ids)
}

/// Prints how far the run is, at most every two seconds (and at the end).
struct Progress {
    started: Instant,
    last: Instant,
    ran: u64,
    failed: u64,
    errors: u64,
    pending: u64,
    quiet: bool,
}

impl Progress {
    fn new(pending: u64, quiet: bool) -> Self {
        let now = Instant::now();
        Progress {
            started: now,
            last: now,
            ran: 0,
            failed: 0,
            errors: 0,
            pending,
            quiet,
        }
    }

    fn row(&mut self, row: &Row) {
        self.ran += 1;
        match row.status {
            Status::Fail => self.failed += 1,
            Status::Error => self.errors += 1,
            Status::Ok => {}
        }
        if !self.quiet && (self.last.elapsed().as_secs_f64() >= 2.0 || self.ran == self.pending) {
            self.last = Instant::now();
            let rate = self.ran as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
            eprintln!(
                "  sweep: {}/{} run, {} failed, {} stopped with an error, {:.1} runs/s",
                self.ran, self.pending, self.failed, self.errors, rate
            );
        }
    }
}

fn count(rows: &Rows, status: Status) -> u64 {
    rows.by_id.values().filter(|r| r.status == status).count() as u64
}

/// The rows already done for table `out`: its journal (opened for appending), else the
/// finished table copied into a new journal when more samples are wanted.
fn resume(prepared: &Prepared, out: &Path, wanted: &[u64]) -> Result<(Option<Journal>, Rows)> {
    let journal_path = table::journal_path(out);
    let header = table::journal_header(prepared.fingerprint());
    let columns = table::journal_columns(prepared);
    let mut rows = Rows::default();
    if !journal_path.exists() {
        if let Some(done) = table::read_table(prepared, out)? {
            if wanted.iter().all(|id| done.by_id.contains_key(id)) {
                return Ok((None, done));
            }
            let (mut journal, _) = Journal::open(&journal_path, &header)?;
            journal.append(&columns)?;
            for row in done.by_id.into_values() {
                journal.append(&table::journal_line(prepared, &row))?;
                rows.insert(prepared, row)?;
            }
            return Ok((Some(journal), rows));
        }
    }
    let (mut journal, lines) = Journal::open(&journal_path, &header)?;
    match lines.first() {
        None => journal.append(&columns)?,
        Some(first) if *first == columns => {}
        Some(_) => bail!(
            "{}: its columns are not this sweep's",
            journal_path.display()
        ),
    }
    for (i, line) in lines.iter().enumerate().skip(1) {
        let row = table::parse_row(prepared, line, true)
            .with_context(|| format!("{} line {}", journal_path.display(), i + 2))?;
        rows.insert(prepared, row)?;
    }
    Ok((Some(journal), rows))
}

fn finish(
    prepared: &Prepared,
    out: &Path,
    journal: Option<Journal>,
    rows: &Rows,
    ran: u64,
    started: Instant,
) -> Result<Outcome> {
    let samples = prepared.spec.samples;
    let complete = rows.complete(samples);
    if complete {
        if let Some(journal) = journal {
            table::write_table(prepared, out, rows)?;
            journal.remove()?;
        }
    }
    Ok(Outcome {
        samples,
        done: rows.len() as u64,
        ran,
        failed: count(rows, Status::Fail),
        errors: count(rows, Status::Error),
        complete,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// Run the samples of `only` (default: all) that `out` does not hold yet on `threads`
/// threads, each row appended to the journal as it finishes; the table is written when
/// every sample is done.
pub fn run_into_table(
    prepared: &Prepared,
    out: &Path,
    only: Option<&[u64]>,
    threads: usize,
    quiet: bool,
) -> Result<Outcome> {
    let started = Instant::now();
    let all: Vec<u64>;
    let wanted = match only {
        Some(ids) => ids,
        None => {
            all = (0..prepared.spec.samples).collect();
            &all
        }
    };
    let (mut journal, mut rows) = resume(prepared, out, wanted)?;
    let pending: Vec<u64> = wanted
        .iter()
        .copied()
        .filter(|id| !rows.by_id.contains_key(id))
        .collect();
    if !pending.is_empty() && !quiet {
        eprintln!(
            "sweep: {} of {} samples to run ({} done) on {threads} threads",
            pending.len(),
            prepared.spec.samples,
            rows.len()
        );
    }
    let mut progress = Progress::new(pending.len() as u64, quiet);
    if let Some(journal) = journal.as_mut() {
        run_ids(prepared, &pending, threads, |row| {
            journal.append(&table::journal_line(prepared, &row))?;
            progress.row(&row);
            rows.insert(prepared, row)?;
            Ok(())
        })?;
    }
    finish(prepared, out, journal, &rows, pending.len() as u64, started)
}

/// Run `ids` and write the journal's lines (its first line, the columns, then a row per
/// sample as it finishes) to `sink`: a batch for [`collect`].
pub fn run_to(
    prepared: &Prepared,
    ids: &[u64],
    threads: usize,
    mut sink: impl Write,
) -> Result<()> {
    let io = |e: std::io::Error| anyhow::anyhow!("cannot write to standard output: {e}");
    writeln!(sink, "{}", table::journal_header(prepared.fingerprint())).map_err(io)?;
    writeln!(sink, "{}", table::journal_columns(prepared)).map_err(io)?;
    run_ids(prepared, ids, threads, |row| {
        writeln!(sink, "{}", table::journal_line(prepared, &row)).map_err(io)?;
        sink.flush().map_err(io)
    })
}

/// Append the rows of batches read from `input` (the output of [`run_to`], any number
/// of them one after the other) to the journal of `out`, each checked: the fingerprint
/// of its batch this sweep's, its id in range, its parameters the draws, a repeated id
/// the same row. The table is written when every sample is there.
pub fn collect(
    prepared: &Prepared,
    out: &Path,
    input: impl BufRead,
    quiet: bool,
) -> Result<Outcome> {
    let started = Instant::now();
    let (journal, mut rows) = resume(
        prepared,
        out,
        &(0..prepared.spec.samples).collect::<Vec<_>>(),
    )?;
    let header = table::journal_header(prepared.fingerprint());
    let columns = table::journal_columns(prepared);
    let mut ran = 0;
    let mut journal = journal;
    let mut progress = Progress::new(prepared.spec.samples - rows.len() as u64, quiet);
    for (i, line) in input.lines().enumerate() {
        let line = line.context("cannot read standard input")?;
        if line.is_empty() || line == columns {
            continue;
        }
        if let Some(fp) = line.strip_prefix("# twolink sweep journal ") {
            if line != header {
                bail!(
                    "standard input line {}: a batch of fingerprint {fp}, this sweep's is {} \
                     (the worker runs another build or other files)",
                    i + 1,
                    prepared.fingerprint()
                );
            }
            continue;
        }
        let row = table::parse_row(prepared, &line, true)
            .with_context(|| format!("standard input line {}", i + 1))?;
        let text = table::journal_line(prepared, &row);
        progress.row(&row);
        if rows.insert(prepared, row)? {
            ran += 1;
            if let Some(j) = journal.as_mut() {
                j.append(&text)?;
            }
        }
    }
    finish(prepared, out, journal, &rows, ran, started)
}

/// What a client needs before it runs a sweep: the fingerprint, the sample count, the
/// ids `out` does not hold yet, the files to ship, the columns; and what every run sets
/// and wires (for another master running the same loops).
pub fn plan(prepared: &Prepared, out: Option<&Path>) -> Result<serde_json::Value> {
    let samples = prepared.spec.samples;
    let mut done = std::collections::BTreeSet::new();
    if let Some(out) = out {
        let jp = table::journal_path(out);
        let header = table::journal_header(prepared.fingerprint());
        if let Some(lines) = twolink_files::journal::read(&jp, &header)? {
            for line in lines.iter().skip(1) {
                if let Ok(row) = table::parse_row(prepared, line, true) {
                    done.insert(row.id);
                }
            }
        } else if let Some(rows) = table::read_table(prepared, out)? {
            done.extend(rows.by_id.keys().copied());
        }
    }
    let pending: Vec<u64> = (0..samples).filter(|id| !done.contains(id)).collect();
    let files: Vec<serde_json::Value> = prepared
        .spec
        .files()
        .iter()
        .map(|f| serde_json::json!({ "written": f.written, "path": f.path }))
        .collect();
    Ok(serde_json::json!({
        "format": "twolink-sweep-plan",
        "version": twolink_version::BUILD,
        "fingerprint": prepared.fingerprint(),
        "spec": prepared.spec.file,
        "spec_dir": prepared.spec.dir,
        "samples": samples,
        "done": done.len(),
        "pending": format_ranges(&pending),
        "files": files,
        "columns": table::header(prepared),
        "settings": prepared
            .base_settings()
            .into_iter()
            .map(|(i, n, v)| serde_json::json!([i, n, v]))
            .collect::<Vec<_>>(),
        "connections": prepared.connection_texts(),
        "duration": prepared.spec.duration,
        "step": prepared.spec.step,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_round_trip() {
        let ids = [0, 1, 2, 5, 7, 8, 9];
        assert_eq!(format_ranges(&ids), "0-2,5,7-9");
        assert_eq!(parse_ranges("7-9, 0-2,5,1", 10).unwrap(), ids);
        assert_eq!(format_ranges(&[]), "");
        let e = parse_ranges("5-12", 10).unwrap_err().to_string();
        assert!(e.contains("not within 0-9"), "{e}");
        assert!(parse_ranges("a", 10).is_err());
        assert!(parse_ranges("", 10).is_err());
    }
}
