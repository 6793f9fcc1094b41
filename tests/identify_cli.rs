//! `twolink identify` end to end: a good run writes a loadable model, a report and a
//! plot; each malformed input exits non-zero with a message naming the file, line and
//! column, and leaves no output file behind.

use std::path::PathBuf;
use std::process::Command;
use twolink_testkit::csv::first_order_rows;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_twolink")
}

/// The test kit's first-order system with offsets on an input and an output and a
/// mixed second output (means to remove), in fmpy's CSV format.
fn good_csv(n: usize) -> String {
    let mut s = String::from("\"time\",\"tau1\",\"tau2\",\"q1\",\"q2\"\n");
    for (t, u, [x1, x2]) in first_order_rows(n) {
        s += &format!("{},{},{},{},{}\n", t, u[0] + 3.0, u[1], x1 + 0.5, x2 - x1);
    }
    s
}

struct Case {
    dir: tempfile::TempDir,
}

impl Case {
    fn new(csv: &str) -> Self {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("data.csv"), csv).unwrap();
        Case { dir }
    }
    fn p(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
    fn run(&self, extra: &[&str]) -> (bool, String, String) {
        let out = Command::new(bin())
            .arg("identify")
            .arg("--data")
            .arg(self.p("data.csv"))
            .args(["--inputs", "tau1,tau2", "--outputs", "q1,q2"])
            .arg("--out")
            .arg(self.p("model.json"))
            .arg("--report")
            .arg(self.p("report.md"))
            .arg("--plot")
            .arg(self.p("fit.png"))
            .args(extra)
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }
    /// Only the input file (no partial outputs, no temporary files) is left.
    fn only_input_left(&self) -> bool {
        let names: Vec<String> = std::fs::read_dir(self.dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names == ["data.csv"]
    }
}

fn fails_with(csv: &str, extra: &[&str], needles: &[&str]) {
    let c = Case::new(csv);
    let (ok, _, err) = c.run(extra);
    assert!(!ok, "should fail");
    for n in needles {
        assert!(err.contains(n), "stderr lacks `{n}`: {err}");
    }
    assert!(c.only_input_left(), "partial output left behind");
}

#[test]
fn good_run_writes_model_report_and_plot() {
    let c = Case::new(&good_csv(3000));
    let (ok, out, err) = c.run(&["--order", "2", "--horizon", "8", "--split", "disjoint"]);
    assert!(ok, "{err}");
    assert!(out.contains("validation fit"), "{out}");
    let m = twolink_lti::StateSpaceModel::load(&c.p("model.json")).unwrap();
    assert_eq!((m.nx(), m.nu(), m.ny()), (2, 2, 2));
    assert_eq!(m.inputs, ["tau1", "tau2"]);
    // Exact data of a 2nd-order system: eigenvalues 0.9 and 0.7 (to 1e-3: the removed
    // record means are not an exact equilibrium of the finite record).
    let mut e: Vec<f64> = m.a.complex_eigenvalues().iter().map(|z| z.re).collect();
    e.sort_by(f64::total_cmp);
    assert!(
        (e[0] - 0.7).abs() < 1e-3 && (e[1] - 0.9).abs() < 1e-3,
        "{e:?}"
    );
    let fit = &m
        .metrics
        .as_ref()
        .unwrap()
        .validation
        .as_ref()
        .unwrap()
        .fit_percent;
    assert!(fit.iter().all(|&f| f > 99.0), "{fit:?}");
    let report = std::fs::read_to_string(c.p("report.md")).unwrap();
    assert!(report.contains("## Singular values") && report.contains("](fit.png)"));
    assert_eq!(&std::fs::read(c.p("fit.png")).unwrap()[..4], b"\x89PNG");
}

#[test]
fn missing_column() {
    let csv = good_csv(100).replace("\"q2\"", "\"q3\"");
    fails_with(&csv, &[], &["data.csv", "no column named `q2`", "q3"]);
}

#[test]
fn non_numeric_value() {
    let mut lines: Vec<String> = good_csv(100).lines().map(String::from).collect();
    lines[7] = "0.06,1,x1y,0,0".into();
    fails_with(
        &(lines.join("\n") + "\n"),
        &[],
        &["data.csv", "line 8", "`tau2`", "x1y"],
    );
}

#[test]
fn nan_value() {
    let mut lines: Vec<String> = good_csv(100).lines().map(String::from).collect();
    lines[11] = "0.1,1,1,nan,0".into();
    fails_with(
        &(lines.join("\n") + "\n"),
        &[],
        &["data.csv", "line 12", "`q1`", "not finite"],
    );
}

#[test]
fn non_uniform_time() {
    let mut lines: Vec<String> = good_csv(100).lines().map(String::from).collect();
    lines[21] = lines[21].replacen("0.2,", "0.205,", 1);
    fails_with(
        &(lines.join("\n") + "\n"),
        &[],
        &["data.csv", "line 22", "`time`", "uniform"],
    );
}

#[test]
fn too_few_samples_for_the_horizon() {
    fails_with(
        &good_csv(60),
        &["--horizon", "10"],
        &["60 samples are too few for horizon 10"],
    );
}

#[test]
fn constant_input() {
    let mut s = String::from("time,tau1,tau2,q1,q2\n");
    for k in 0..500 {
        s += &format!(
            "{},{},4,{},{}\n",
            k as f64 * 0.01,
            (k % 7) as f64,
            (k as f64).sin(),
            (k as f64).cos()
        );
    }
    fails_with(
        &s,
        &[],
        &["input `tau2` is constant", "persistently exciting"],
    );
}

#[test]
fn bad_options_are_rejected_before_reading() {
    fails_with(
        &good_csv(100),
        &["--method", "arx"],
        &["unknown method `arx`"],
    );
    fails_with(&good_csv(100), &["--order", "0"], &["--order `0`"]);
    fails_with(&good_csv(100), &["--split", "1.5"], &["split `1.5`"]);
}

#[test]
fn unwritable_output_leaves_nothing() {
    let c = Case::new(&good_csv(2000));
    let out = Command::new(bin())
        .arg("identify")
        .arg("--data")
        .arg(c.p("data.csv"))
        .args([
            "--inputs",
            "tau1,tau2",
            "--outputs",
            "q1,q2",
            "--order",
            "2",
        ])
        .arg("--out")
        .arg(c.p("no/such/dir/model.json"))
        .arg("--report")
        .arg(c.p("report.md"))
        .arg("--plot")
        .arg(c.p("fit.png"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("model.json"), "{err}");
    assert!(
        c.only_input_left(),
        "report/plot of the failed run were left behind"
    );
}
