//! `twolink sweep` end to end on the carried FMUs: the table is one function of the
//! spec (any thread count, any order of batches, interrupted and resumed), the report
//! is written, bad input is refused in one line.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_twolink")
}

/// 24 short set-point runs: masses ±20 %, a damping grid, a criterion some runs fail.
const SPEC: &str = r#"
samples = 24
seed = 11
task = "set-point"
duration = 6.0
metrics = ["rms_error", "max_error", "settling_time", "peak_input", "qp_failures"]
[set]
"mpc.disturbance_model" = "input"
"mpc.measurement_noise_var" = 1e-4
"mpc.disturbance_noise_var" = 100.0
[parameters]
"plant.m2" = { uniform = [120.0, 180.0] }
"plant.b1" = { grid = [180.0, 220.0] }
"plant.q2_0" = { normal = [1.27, 0.05], min = 1.17, max = 1.37 }
[criteria]
settling_time = 2.0
"#;

fn sweep(dir: &Path, args: &[&str]) -> Output {
    Command::new(bin())
        .current_dir(dir)
        .arg("sweep")
        .args(args)
        .output()
        .unwrap()
}

fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn setup() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("spec.toml");
    std::fs::write(&spec, SPEC).unwrap();
    (dir, spec)
}

#[test]
fn the_table_is_the_same_for_any_threads_order_and_interruption() {
    let (dir, _) = setup();
    let d = dir.path();
    ok(sweep(
        d,
        &["spec.toml", "--out", "two.csv", "--threads", "2", "-q"],
    ));
    ok(sweep(
        d,
        &["spec.toml", "--out", "one.csv", "--threads", "1", "-q"],
    ));
    let table = std::fs::read_to_string(d.join("two.csv")).unwrap();
    assert_eq!(table, std::fs::read_to_string(d.join("one.csv")).unwrap());
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 25);
    assert!(lines[0].starts_with("sample_id,status,plant.m2,plant.b1,plant.q2_0,rms_error_q1,"));
    // Every row ran; the grid alternates; the draws stay within their supports; the
    // criterion is applied as written.
    for (id, line) in lines[1..].iter().enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f[0], id.to_string());
        assert_eq!(f[3], if id % 2 == 0 { "180.0" } else { "220.0" });
        let m2: f64 = f[2].parse().unwrap();
        let q2: f64 = f[4].parse().unwrap();
        assert!(
            (120.0..180.0).contains(&m2) && (1.17..=1.37).contains(&q2),
            "{line}"
        );
        let settle: Vec<f64> = f[9..11].iter().map(|v| v.parse().unwrap()).collect();
        let fails = settle.iter().any(|s| s.is_nan() || *s > 2.0);
        assert_eq!(f[1], if fails { "fail" } else { "ok" }, "{line}");
        assert!(f[5].parse::<f64>().unwrap() < 0.05, "{line}");
    }
    assert!(d.join("two.timing.csv").is_file());

    // Interrupted: 10 ids done, the last journal line torn; the rerun runs the rest only.
    ok(sweep(
        d,
        &["spec.toml", "--out", "part.csv", "--ids", "3-12", "-q"],
    ));
    assert!(!d.join("part.csv").exists());
    let journal = d.join("part.csv.journal");
    let text = std::fs::read_to_string(&journal).unwrap();
    assert_eq!(text.lines().count(), 12);
    std::fs::write(&journal, format!("{text}13,ok,1")).unwrap();
    let out = ok(sweep(d, &["spec.toml", "--out", "part.csv"]));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("14 of 24 samples to run (10 done)"), "{err}");
    assert_eq!(std::fs::read_to_string(d.join("part.csv")).unwrap(), table);
    assert!(!journal.exists());
    // Done: a rerun runs nothing and leaves the table alone.
    let out = ok(sweep(d, &["spec.toml", "--out", "part.csv"]));
    assert!(String::from_utf8_lossy(&out.stdout).contains("0 ran now"));

    // Batches (what dask workers run), collected in another order, one of them twice.
    let batch = |ids: &str| ok(sweep(d, &["spec.toml", "--batch", "--ids", ids, "-q"])).stdout;
    let mut input = batch("12-23");
    input.extend(batch("0-11"));
    input.extend(batch("5-6"));
    let mut collect = Command::new(bin())
        .current_dir(d)
        .args([
            "sweep",
            "spec.toml",
            "--out",
            "collected.csv",
            "--collect",
            "-q",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    collect.stdin.take().unwrap().write_all(&input).unwrap();
    ok(collect.wait_with_output().unwrap());
    assert_eq!(
        std::fs::read_to_string(d.join("collected.csv")).unwrap(),
        table
    );

    // The plan of a partly done table names what is left.
    ok(sweep(
        d,
        &["spec.toml", "--out", "p.csv", "--ids", "0-19", "-q"],
    ));
    let plan: serde_json::Value =
        serde_json::from_slice(&ok(sweep(d, &["spec.toml", "--out", "p.csv", "--plan"])).stdout)
            .unwrap();
    assert_eq!(plan["pending"], "20-23");
    assert_eq!(plan["done"], 20);
}

#[test]
fn a_batch_of_another_spec_is_refused() {
    let (dir, _) = setup();
    let d = dir.path();
    std::fs::write(d.join("other.toml"), SPEC.replace("seed = 11", "seed = 12")).unwrap();
    let batch = ok(sweep(d, &["other.toml", "--batch", "--ids", "0-1", "-q"])).stdout;
    let mut collect = Command::new(bin())
        .current_dir(d)
        .args(["sweep", "spec.toml", "--out", "t.csv", "--collect"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    collect.stdin.take().unwrap().write_all(&batch).unwrap();
    let out = collect.wait_with_output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("a batch of fingerprint"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

#[test]
fn the_report_summarises_the_table() {
    let (dir, _) = setup();
    let d = dir.path();
    ok(sweep(
        d,
        &["spec.toml", "--out", "t.csv", "--report", "report", "-q"],
    ));
    let table = std::fs::read_to_string(d.join("t.csv")).unwrap();
    let rows: Vec<Vec<String>> = table
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    let summary = std::fs::read_to_string(d.join("report/summary.md")).unwrap();
    // The worst RMS error of q1 and its sample, recomputed from the table.
    let (worst_id, worst) = rows
        .iter()
        .map(|r| (r[0].clone(), r[5].parse::<f64>().unwrap()))
        .fold(
            (String::new(), f64::MIN),
            |a, b| if b.1 > a.1 { b } else { a },
        );
    let line = summary
        .lines()
        .find(|l| l.starts_with("| rms_error_q1 |"))
        .unwrap();
    let cells: Vec<&str> = line.split('|').map(str::trim).collect();
    assert_eq!(cells[5], worst_id, "{line}");
    // Six significant digits in the summary.
    let shown: f64 = cells[4].parse().unwrap();
    assert!((shown - worst).abs() <= 1e-5 * worst, "{line}: {worst}");
    // p95 of 24 values by nearest rank: the 23rd smallest.
    let mut sorted: Vec<f64> = rows.iter().map(|r| r[5].parse().unwrap()).collect();
    sorted.sort_by(f64::total_cmp);
    let p95: f64 = cells[6].parse().unwrap();
    assert!((p95 - sorted[22]).abs() <= 1e-5 * sorted[22], "{line}");
    let failing = rows.iter().filter(|r| r[1] == "fail").count();
    assert!(
        summary.contains(&format!("{failing} failed a criterion")),
        "{summary}"
    );
    let failures = std::fs::read_to_string(d.join("report/failures.csv")).unwrap();
    assert_eq!(failures.lines().count(), failing + 1);
    for png in ["histograms.png", "envelopes.png"] {
        let bytes = std::fs::read(d.join("report").join(png)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
    }
}

#[test]
fn bad_input_is_one_line_naming_the_problem() {
    let (dir, _) = setup();
    let d = dir.path();
    std::fs::write(
        d.join("bad.toml"),
        "samples = 3\n[parameters]\n\"plant.mass\" = { uniform = [1.0, 2.0] }\n",
    )
    .unwrap();
    let cases: [(&[&str], &str); 4] = [
        (
            &["bad.toml", "--out", "x.csv"],
            "plant (twolink_plant) has no variable named `mass`",
        ),
        (&["missing.toml", "--out", "x.csv"], "missing.toml"),
        (
            &["spec.toml", "--batch"],
            "--batch: give the sample ids with --ids",
        ),
        (
            &["spec.toml", "--out", "x.csv", "--ids", "20-30"],
            "not within 0-23",
        ),
    ];
    for (args, expected) in cases {
        let out = sweep(d, args);
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expected), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
}
