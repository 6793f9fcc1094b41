//! The CSV reader (fmpy's result format) and the data checks: every malformed input is
//! a typed error naming the file, the line (header = line 1) and the column.

use std::io::Write;
use twolink_sysid::{identify, Dataset, Horizon, Options, OrderSelection, SysidError};

/// A CSV file written for one test, removed with its directory when dropped.
struct Written {
    _dir: tempfile::TempDir,
    path: std::path::PathBuf,
}

impl std::ops::Deref for Written {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.path
    }
}

fn write(name: &str, text: &str) -> Written {
    let dir = tempfile::Builder::new()
        .prefix("twolink-sysid-csv-")
        .tempdir()
        .unwrap();
    let path = dir.path().join(name);
    std::fs::File::create(&path)
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    Written { _dir: dir, path }
}

fn good_rows(n: usize) -> String {
    let mut s = String::new();
    for k in 0..n {
        let t = k as f64 * 0.05;
        let u = if (k / 3) % 2 == 0 { 1.0 } else { -1.0 };
        s += &format!(
            "{t},{u},{},{}\n",
            (0.3 * k as f64).sin(),
            (0.1 * k as f64).cos()
        );
    }
    s
}

fn read(p: &std::path::Path) -> Result<Dataset, SysidError> {
    Dataset::from_csv(p, &["u"], &["y", "z"])
}

#[test]
fn reads_quoted_and_unquoted_headers() {
    let a = write(
        "quoted.csv",
        &format!("\"time\",\"u\",\"y\",\"z\"\n{}", good_rows(50)),
    );
    let b = write("plain.csv", &format!("time, u, y, z\n{}", good_rows(50)));
    let (da, db) = (read(&a).unwrap(), read(&b).unwrap());
    assert_eq!(
        da,
        Dataset {
            source: da.source.clone(),
            ..db.clone()
        }
    );
    assert_eq!(da.len(), 50);
    assert!((da.ts - 0.05).abs() < 1e-15);
    assert_eq!(da.u[(3, 0)], -1.0);
    assert!((da.y[(10, 0)] - 3.0f64.sin()).abs() < 1e-15);
}

#[test]
fn missing_column_lists_the_header() {
    let p = write("missing.csv", &format!("time,u,y\n{}", "0,1,2\n0.1,1,2\n"));
    match read(&p) {
        Err(SysidError::MissingColumn {
            column,
            available,
            path,
        }) => {
            assert_eq!(column, "z");
            assert_eq!(available, "time, u, y");
            assert!(path.ends_with("missing.csv"));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn first_column_must_be_time() {
    let p = write("notime.csv", "t,u,y,z\n0,1,2,3\n");
    assert!(matches!(read(&p), Err(SysidError::NoTimeColumn { found, .. }) if found == "t"));
}

#[test]
fn non_numeric_value_names_line_and_column() {
    let rows = good_rows(10);
    let mut lines: Vec<String> = rows.lines().map(String::from).collect();
    lines[4] = "0.2,1,abc,3".into(); // data row 5 = line 6
    let p = write("text.csv", &format!("time,u,y,z\n{}\n", lines.join("\n")));
    match read(&p) {
        Err(e @ SysidError::NotNumeric { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("line 6") && msg.contains("`y`") && msg.contains("abc"),
                "{msg}"
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn nan_value_names_line_and_column() {
    let p = write("nan.csv", "time,u,y,z\n0,1,2,3\n0.05,1,2,NaN\n");
    match read(&p) {
        Err(SysidError::NonFinite { line, column, .. }) => {
            assert_eq!((line, column.as_str()), (3, "z"))
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn non_uniform_time_names_the_row() {
    let p = write(
        "jump.csv",
        "time,u,y,z\n0,1,2,3\n0.05,1,2,3\n0.1,1,2,3\n0.2,1,2,3\n",
    );
    match read(&p) {
        Err(SysidError::NonUniform { line, step, ts, .. }) => {
            assert_eq!(line, 5);
            assert!((step - 0.1).abs() < 1e-12 && (ts - 0.05).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    // Time that does not increase is reported as such, not as a
    // step "differing from the sample time".
    let p = write("backwards.csv", "time,u,y,z\n0,1,2,3\n0,1,2,3\n");
    assert!(matches!(
        read(&p),
        Err(SysidError::NonIncreasing { line: 3, .. })
    ));
    let p = write(
        "back.csv",
        "time,u,y,z\n0,1,2,3\n0.01,1,2,3\n0.02,1,2,3\n0.01,1,2,3\n",
    );
    let e = read(&p).unwrap_err().to_string();
    assert!(
        e.contains("line 5") && e.contains("time 0.01 s does not increase") && e.contains("0.02 s"),
        "{e}"
    );
}

#[test]
fn ragged_row_is_rejected() {
    let p = write("ragged.csv", "time,u,y,z\n0,1,2,3\n0.05,1,2\n");
    match read(&p) {
        Err(SysidError::Csv { line, message, .. }) => {
            assert_eq!(line, 3);
            assert!(message.contains("3 fields"), "{message}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_column_requested_twice_is_rejected() {
    let p = write("dup.csv", &format!("time,u,y,z\n{}", good_rows(20)));
    match Dataset::from_csv(&p, &["u"], &["y", "u"]) {
        Err(e @ SysidError::InvalidOption(_)) => assert!(e.to_string().contains("`u`"), "{e}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_time_column_cannot_be_a_signal() {
    // It is read as the clock; requested as an input or output it was never stored as
    // one, and every file failed with "time 0 s does not increase" at line 3.
    let p = write(
        "time_as_signal.csv",
        &format!("time,u,y,z\n{}", good_rows(50)),
    );
    for (inputs, outputs) in [(&["time"][..], &["y"][..]), (&["u"], &["time"])] {
        match Dataset::from_csv(&p, inputs, outputs) {
            Err(e @ SysidError::InvalidOption(_)) => {
                assert!(e.to_string().contains("`time` is the sample clock"), "{e}")
            }
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn missing_file_is_an_io_error() {
    let p = std::env::temp_dir().join("twolink-sysid-no-such-file.csv");
    assert!(matches!(read(&p), Err(SysidError::Io { .. })));
}

#[test]
fn too_few_samples_for_the_horizon() {
    let p = write("short.csv", &format!("time,u,y,z\n{}", good_rows(40)));
    let d = read(&p).unwrap();
    let o = Options {
        order: OrderSelection::Fixed(2),
        horizon: Horizon::Fixed(10),
        ..Options::default()
    };
    // q = 2·10·3 = 60 Hankel rows need ≥ 60 + 19 samples (the paper's split estimates
    // on all 40).
    match identify(&d, &o) {
        Err(SysidError::TooFewSamples {
            samples,
            horizon,
            needed,
            ..
        }) => {
            assert_eq!((samples, horizon, needed), (40, 10, 79));
        }
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("identified from too few samples"),
    }
}

#[test]
fn constant_input_is_not_exciting() {
    let mut s = String::from("time,u,y,z\n");
    for k in 0..400 {
        s += &format!(
            "{},2.5,{},{}\n",
            k as f64 * 0.05,
            (0.3 * k as f64).sin(),
            (0.1 * k as f64).cos()
        );
    }
    let d = read(&write("const.csv", &s)).unwrap();
    match identify(&d, &Options::default()) {
        Err(SysidError::ConstantInput { column, value }) => {
            assert_eq!((column.as_str(), value), ("u", 2.5))
        }
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("identified a model from a constant input"),
    }
}

#[test]
fn a_single_sinusoid_is_not_persistently_exciting_of_high_order() {
    // sin(2πk/8) spans a 2-dimensional space of sequences: it is persistently exciting of
    // order 2 only, and a horizon of 10 needs order 10 (the 10 future-input rows of the
    // Hankel matrix have rank 2).
    let mut s = String::from("time,u,y,z\n");
    for k in 0..400 {
        let u = (2.0 * std::f64::consts::PI * k as f64 / 8.0).sin();
        s += &format!(
            "{},{u},{},{}\n",
            k as f64 * 0.05,
            (0.3 * k as f64).sin(),
            (0.1 * k as f64).cos()
        );
    }
    let d = read(&write("sine.csv", &s)).unwrap();
    let o = Options {
        order: OrderSelection::Fixed(2),
        horizon: Horizon::Fixed(10),
        compare_splits: false,
        ..Options::default()
    };
    match identify(&d, &o) {
        Err(e @ SysidError::NotExciting { .. }) => assert!(e.to_string().contains("`u`"), "{e}"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("identified a model from a non-exciting input"),
    }
}
