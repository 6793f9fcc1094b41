//! The robustness report of a finished table: `summary.md` (per metric column the worst
//! value, 95th percentile, median, and which sample was worst; the failure and error
//! counts with every failing sample's id, parameters and reason), `failures.csv` (those
//! rows), `histograms.png` (one panel per metric column) and `envelopes.png` (the
//! tracking error over time of the worst, 95th-percentile and median runs by the first
//! criterion's metric ([`ranked_runs`]), re-run from their sample ids, which give the
//! same run on any machine). Figures are drawn by
//! `twolink-plot`, the project's one plotting library.

use crate::metrics::Column;
use crate::run::{Prepared, Row, Status, Worker};
use crate::spec::Metric;
use crate::table::{self, csv_line, Rows};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use twolink_plot::{Figure, Panel};

/// Bars of each histogram.
pub const HISTOGRAM_BINS: usize = 20;
/// Failing samples listed in `summary.md` (all of them are in `failures.csv`).
pub const LISTED_FAILURES: usize = 50;

/// The statistics of one metric column over the runs that finished.
#[derive(Debug, Clone, PartialEq)]
pub struct ColumnSummary {
    pub name: String,
    /// Runs with a finite value.
    pub finite: usize,
    /// Runs that finished with NaN (e.g. a settling time: never settled).
    pub nan: usize,
    pub worst: f64,
    pub worst_id: Option<u64>,
    pub p95: f64,
    pub median: f64,
}

/// The `q`-quantile (0 ≤ q ≤ 1) of ascending `sorted` by nearest rank: the smallest
/// value with at least `q·n` values at or below it (NaN for none).
pub fn nearest_rank(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Worst (largest), p95 and median of every metric column over the rows that ran.
pub fn summarise(columns: &[Column], rows: &Rows) -> Vec<ColumnSummary> {
    columns
        .iter()
        .enumerate()
        .map(|(j, c)| {
            let ran = rows.by_id.values().filter(|r| r.status != Status::Error);
            let mut values: Vec<(f64, u64)> = Vec::new();
            let mut nan = 0;
            for r in ran {
                let v = r.metrics[j];
                if v.is_finite() {
                    values.push((v, r.id));
                } else {
                    nan += 1;
                }
            }
            // Ties: the smallest id is the worst, so the report is one function of the table.
            values.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
            let sorted: Vec<f64> = values.iter().map(|v| v.0).collect();
            ColumnSummary {
                name: c.name.clone(),
                finite: sorted.len(),
                nan,
                worst: sorted.last().copied().unwrap_or(f64::NAN),
                worst_id: values.last().map(|v| v.1),
                p95: nearest_rank(&sorted, 0.95),
                median: nearest_rank(&sorted, 0.5),
            }
        })
        .collect()
}

/// The histogram of `values` (finite) as a staircase outline: (x, y) points over
/// `bins` equal bins spanning their range (one bin of width 1 around a single value).
pub fn histogram_outline(values: &[f64], bins: usize) -> (Vec<f64>, Vec<f64>) {
    let (lo, hi) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(*v), h.max(*v))
        });
    if values.is_empty() {
        return (Vec::new(), Vec::new());
    }
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    };
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0usize; bins];
    for v in values {
        let k = (((v - lo) / width) as usize).min(bins - 1);
        counts[k] += 1;
    }
    let (mut x, mut y) = (vec![lo], vec![0.0]);
    for (k, c) in counts.iter().enumerate() {
        let (a, b) = (lo + k as f64 * width, lo + (k + 1) as f64 * width);
        x.extend([a, b]);
        y.extend([*c as f64, *c as f64]);
    }
    x.push(hi);
    y.push(0.0);
    (x, y)
}

/// A power of ten to divide an axis by when its values are too small or too large for
/// the tick labels (which show a few decimals), and the axis label saying so.
fn axis_scale(values: &[f64], unit: &str) -> (f64, String) {
    let largest = values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if largest > 0.0 && largest.is_finite() && !(1e-2..1e5).contains(&largest) {
        let scale = 10f64.powi(largest.log10().floor() as i32);
        (scale, format!("{unit} × {}", number(scale)))
    } else {
        (1.0, unit.to_string())
    }
}

fn number(v: f64) -> String {
    if v.is_nan() {
        "–".into()
    } else {
        twolink_files::short(v)
    }
}

/// The runs that rank worst, at the 95th percentile and at the median by the report's
/// score, among the runs that finished: (label, id), and what the score is. The score is
/// the sum of the columns of the first criterion (what the spec judges runs by), else
/// of the RMS errors, else of the max errors, else the first metric column.
pub fn ranked_runs(
    columns: &[Column],
    rows: &Rows,
    criteria: &[crate::spec::Criterion],
) -> (Vec<(&'static str, u64)>, String) {
    let pick = |f: &dyn Fn(&Column) -> bool| -> Vec<usize> {
        columns
            .iter()
            .enumerate()
            .filter(|(_, c)| f(c))
            .map(|(j, _)| j)
            .collect()
    };
    let mut by = Vec::new();
    if let Some(first) = criteria.first() {
        by = pick(&|c: &Column| c.name == first.key || c.metric.name() == first.key);
    }
    for m in [Metric::RmsError, Metric::MaxError] {
        if by.is_empty() {
            by = pick(&|c: &Column| c.metric == m);
        }
    }
    if by.is_empty() && !columns.is_empty() {
        by = vec![0];
    }
    let label = by
        .iter()
        .map(|j| columns[*j].name.as_str())
        .collect::<Vec<_>>()
        .join(" + ");
    let score = |r: &Row| by.iter().map(|j| r.metrics[*j]).sum::<f64>();
    let mut ranked: Vec<(f64, u64)> = rows
        .by_id
        .values()
        .filter(|r| r.status != Status::Error)
        .map(|r| (score(r), r.id))
        .filter(|(s, _)| s.is_finite())
        .collect();
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
    if by.is_empty() || ranked.is_empty() {
        return (Vec::new(), label);
    }
    let at = |q: f64| {
        let rank = (q * ranked.len() as f64).ceil() as usize;
        ranked[rank.clamp(1, ranked.len()) - 1].1
    };
    let mut out = vec![("worst", at(1.0)), ("p95", at(0.95)), ("median", at(0.5))];
    out.dedup_by_key(|(_, id)| *id);
    (out, label)
}

fn summary_text(prepared: &Prepared, out: &Path, rows: &Rows, stats: &[ColumnSummary]) -> String {
    let spec = &prepared.spec;
    let count = |s: Status| rows.by_id.values().filter(|r| r.status == s).count();
    let mut t = String::new();
    t.push_str(&format!(
        "# Robustness sweep: {}\n\n",
        spec.file.file_name().unwrap_or_default().to_string_lossy()
    ));
    t.push_str(&format!(
        "{} samples (seed {}, task {}, {} s at h = {} s), table `{}`, fingerprint `{}`.\n\n",
        spec.samples,
        spec.seed,
        spec.task.name(),
        number(spec.duration),
        number(spec.step),
        out.file_name().unwrap_or_default().to_string_lossy(),
        prepared.fingerprint()
    ));
    t.push_str(&format!(
        "**{} ok, {} failed a criterion, {} stopped with an error.**\n\n",
        count(Status::Ok),
        count(Status::Fail),
        count(Status::Error)
    ));
    if !spec.criteria.is_empty() {
        let c: Vec<String> = spec
            .criteria
            .iter()
            .map(|c| format!("{} ≤ {}", c.key, number(c.limit)))
            .collect();
        t.push_str(&format!("Criteria: {}.\n\n", c.join(", ")));
    }
    t.push_str("| metric | runs | NaN | worst | worst sample | p95 | median |\n|---|---|---|---|---|---|---|\n");
    for s in stats {
        t.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} |\n",
            s.name,
            s.finite,
            s.nan,
            number(s.worst),
            s.worst_id.map_or("–".into(), |i| i.to_string()),
            number(s.p95),
            number(s.median)
        ));
    }
    let failing: Vec<&Row> = rows
        .by_id
        .values()
        .filter(|r| r.status != Status::Ok)
        .collect();
    if !failing.is_empty() {
        t.push_str(&format!(
            "\n## Failing samples ({}{})\n\n| sample | status | {} | reason |\n|---|---|{}---|\n",
            failing.len(),
            if failing.len() > LISTED_FAILURES {
                format!(", the first {LISTED_FAILURES}; all in failures.csv")
            } else {
                String::new()
            },
            spec.parameters
                .iter()
                .map(|p| p.column())
                .collect::<Vec<_>>()
                .join(" | "),
            "---|".repeat(spec.parameters.len())
        ));
        for r in failing.iter().take(LISTED_FAILURES) {
            t.push_str(&format!(
                "| {} | {} | {} | {} |\n",
                r.id,
                r.status.as_str(),
                r.parameters.join(" | "),
                r.reason.replace('|', "\\|")
            ));
        }
    }
    t
}

/// Write the report of the complete table `out` into `dir`; the files written.
pub fn write(prepared: &Prepared, out: &Path, dir: &Path) -> Result<Vec<PathBuf>> {
    let rows = table::read_table(prepared, out)?
        .with_context(|| format!("{}: no table", out.display()))?;
    let columns = &prepared.metric_columns;
    let stats = summarise(columns, &rows);
    let mut written = Vec::new();

    let summary = dir.join("summary.md");
    twolink_files::write_atomic(
        &summary,
        summary_text(prepared, out, &rows, &stats).as_bytes(),
    )?;
    written.push(summary);

    let failures = dir.join("failures.csv");
    let mut text = csv_line(&table::header(prepared));
    text.push('\n');
    for r in rows.by_id.values().filter(|r| r.status != Status::Ok) {
        text.push_str(&csv_line(&table::row_fields(prepared, r)));
        text.push('\n');
    }
    twolink_files::write_atomic(&failures, text.as_bytes())?;
    written.push(failures);

    if !columns.is_empty() {
        let mut figure = Figure::new(1000, (220 * columns.len() as u32).clamp(300, 4000))
            .with_title(&format!("Metric distributions over {} samples", rows.len()));
        for (j, c) in columns.iter().enumerate() {
            let values: Vec<f64> = rows
                .by_id
                .values()
                .filter(|r| r.status != Status::Error)
                .map(|r| r.metrics[j])
                .filter(|v| v.is_finite())
                .collect();
            let (x, y) = histogram_outline(&values, HISTOGRAM_BINS);
            let s = &stats[j];
            let title = format!(
                "{} ({}): worst {}, p95 {}, median {}",
                c.name,
                c.metric.unit(),
                number(s.worst),
                number(s.p95),
                number(s.median)
            );
            let (scale, x_label) = axis_scale(&x, c.metric.unit());
            let x: Vec<f64> = x.iter().map(|v| v / scale).collect();
            figure.push(Panel::new(&title, &x_label, "runs").line(&c.name, &x, &y));
        }
        let path = dir.join("histograms.png");
        figure.save_png(&path)?;
        written.push(path);
    }

    let (runs, score) = ranked_runs(columns, &rows, &prepared.spec.criteria);
    if !runs.is_empty() && !prepared.signals.tracked.is_empty() {
        let mut worker = Worker::new(prepared)?;
        let mut trajectories = Vec::new();
        for (label, id) in &runs {
            let tr = worker
                .trajectory(*id)
                .with_context(|| format!("re-running sample {id} ({label})"))?;
            trajectories.push((format!("{label} (sample {id})"), tr));
        }
        let tracked = &prepared.signals.tracked;
        let mut figure = Figure::new(1000, (300 * tracked.len() as u32).clamp(300, 4000))
            .with_title(&format!(
                "Error r − y: worst, p95 and median runs by {score}"
            ));
        for t in tracked {
            let mut panel = Panel::new(&format!("error of {}", t.output), "time (s)", "r − y");
            for (label, tr) in &trajectories {
                let y = tr
                    .column(&format!("sweep:y:{}", t.output))
                    .context("recorded")?;
                let r = tr
                    .column(&format!("sweep:r:{}", t.output))
                    .context("recorded")?;
                let e: Vec<f64> = r.iter().zip(y).map(|(r, y)| r - y).collect();
                panel = panel.line(label, &tr.time, &e);
            }
            figure.push(panel);
        }
        let path = dir.join("envelopes.png");
        figure.save_png(&path)?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(nearest_rank(&v, 0.95), 95.0);
        assert_eq!(nearest_rank(&v, 0.5), 50.0);
        assert_eq!(nearest_rank(&v, 1.0), 100.0);
        assert_eq!(nearest_rank(&[7.0], 0.95), 7.0);
        assert!(nearest_rank(&[], 0.5).is_nan());
    }

    #[test]
    fn histogram_counts_every_value_once() {
        // 0..100 in 20 bins of width 99/20: five values in each of the first bins.
        let v: Vec<f64> = (0..100).map(f64::from).collect();
        let (x, y) = histogram_outline(&v, 20);
        assert_eq!(x.len(), 2 * 20 + 2);
        let counts: Vec<f64> = y[1..y.len() - 1].chunks(2).map(|c| c[0]).collect();
        assert_eq!(counts.iter().sum::<f64>(), 100.0);
        assert_eq!((x[0], *x.last().unwrap()), (0.0, 99.0));
        // One value: one bar of its count.
        let (_, y) = histogram_outline(&[3.0, 3.0], 4);
        assert_eq!(y.iter().copied().fold(0.0, f64::max), 2.0);
    }
}
