//! Joint references read from a CSV file (`twolink simulate --reference-csv`); the
//! tasks' references are in [`crate::trajectories`].

use anyhow::{bail, Context, Result};
use std::path::Path;
use twolink_cosim::Experiment;

/// Largest reference CSV read: 64 MiB (about 2 M rows; the rows are held in memory).
pub const REFERENCE_CSV_MAX_BYTES: u64 = 64 << 20;

/// Samples of the columns `names` of a CSV with a `time` column (e.g.
/// `time,q1_ref,q2_ref`) at `t_k = t0 + k·h`, linear interpolation, held constant
/// outside the file's time range; one series per name.
pub fn reference_from_csv(
    path: &Path,
    names: &[&str],
    experiment: &Experiment,
) -> Result<Vec<Vec<f64>>> {
    // Read whole (the rows are interpolated): only a regular file, bounded in size.
    let text = twolink_files::read_to_string_bounded(path, REFERENCE_CSV_MAX_BYTES)?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .with_context(|| format!("{} is empty", path.display()))?
        .split(',')
        .map(|s| s.trim().trim_matches('"').to_string())
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no column `{name}`", path.display()))
    };
    let columns = std::iter::once("time")
        .chain(names.iter().copied())
        .map(col)
        .collect::<Result<Vec<usize>>>()?;
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        let get = |c: usize| -> Result<f64> {
            f.get(c)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .with_context(|| {
                    format!(
                        "{}: line {}: column {c} is not a finite number",
                        path.display(),
                        i + 2
                    )
                })
        };
        rows.push(columns.iter().map(|&c| get(c)).collect::<Result<_>>()?);
    }
    if rows.is_empty() {
        bail!("{}: no data rows", path.display());
    }
    if rows.windows(2).any(|w| w[1][0] <= w[0][0]) {
        bail!("{}: time must increase strictly", path.display());
    }
    let at = |t: f64, j: usize| -> f64 {
        let i = rows.partition_point(|r| r[0] <= t);
        if i == 0 {
            rows[0][j]
        } else if i == rows.len() {
            rows[rows.len() - 1][j]
        } else {
            let (a, b) = (&rows[i - 1], &rows[i]);
            a[j] + (b[j] - a[j]) * (t - a[0]) / (b[0] - a[0])
        }
    };
    let n = experiment.n_steps + 1;
    Ok((1..columns.len())
        .map(|j| (0..n).map(|k| at(experiment.time(k), j)).collect())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_csv_is_interpolated_and_held() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.csv");
        std::fs::write(&p, "\"time\",\"q1_ref\",\"q2_ref\"\n0,0,1\n1,1,3\n").unwrap();
        let e = Experiment {
            start_time: 0.0,
            step_size: 0.25,
            n_steps: 6,
            tolerance: None,
        };
        let r = reference_from_csv(&p, &["q1_ref", "q2_ref"], &e).unwrap();
        assert_eq!(r[0], [0.0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.0]);
        assert_eq!(r[1], [1.0, 1.5, 2.0, 2.5, 3.0, 3.0, 3.0]);
    }
}
