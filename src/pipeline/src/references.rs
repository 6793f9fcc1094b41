//! Joint references read from a CSV file (`twolink simulate --reference-csv`); the
//! tasks' references are in [`crate::trajectories`].

use anyhow::{bail, Context, Result};
use std::path::Path;
use twolink_cosim::Experiment;

/// Largest reference CSV read: 64 MiB (about 2 M rows; the rows are held in memory).
pub const REFERENCE_CSV_MAX_BYTES: u64 = 64 << 20;

/// Samples of a `time,q1_ref,q2_ref` CSV at `t_k = t0 + k·h`, linear interpolation,
/// held constant outside the file's time range.
pub fn reference_from_csv(path: &Path, experiment: &Experiment) -> Result<[Vec<f64>; 2]> {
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
    let (ct, c1, c2) = (col("time")?, col("q1_ref")?, col("q2_ref")?);
    let mut rows: Vec<[f64; 3]> = Vec::new();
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
        rows.push([get(ct)?, get(c1)?, get(c2)?]);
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
            let (a, b) = (rows[i - 1], rows[i]);
            a[j] + (b[j] - a[j]) * (t - a[0]) / (b[0] - a[0])
        }
    };
    let n = experiment.n_steps + 1;
    Ok([
        (0..n).map(|k| at(experiment.time(k), 1)).collect(),
        (0..n).map(|k| at(experiment.time(k), 2)).collect(),
    ])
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
        let [a, b] = reference_from_csv(&p, &e).unwrap();
        assert_eq!(a, [0.0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.0]);
        assert_eq!(b, [1.0, 1.5, 2.0, 2.5, 3.0, 3.0, 3.0]);
    }
}
