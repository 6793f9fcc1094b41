//! The command-line side: every case a hostile user tried on `twolink identify`
//! and `twolink simulate`, each as a regression test. Each command runs under a
//! deadline (a hang fails the test instead of blocking the suite) with stderr to a file
//! (so a flood of messages is measured, not buffered). Limits: docs/reliability.md ("Command-line tools").

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use twolink_testkit::csv::good_csv;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_twolink")
}

struct Outcome {
    success: bool,
    stderr: String,
    stderr_bytes: u64,
    seconds: f64,
}

/// Run `twolink args…` in `dir`, killed after `deadline_s` (then the test fails).
fn run(dir: &Path, args: &[&str], deadline_s: u64) -> Outcome {
    run_with_memory_limit(dir, args, deadline_s, None)
}

/// As [`run`], optionally under `ulimit -v` (KiB of address space): an allocation the
/// size of the input (e.g. pre-counting newlines) then aborts the process.
fn run_with_memory_limit(
    dir: &Path,
    args: &[&str],
    deadline_s: u64,
    limit_kib: Option<u64>,
) -> Outcome {
    let err_path = dir.join(format!("stderr-{}.txt", std::process::id()));
    let err_file = std::fs::File::create(&err_path).unwrap();
    let mut cmd = match limit_kib {
        None => Command::new(bin()),
        Some(kib) => {
            let mut c = Command::new("sh");
            c.arg("-c")
                .arg(format!("ulimit -v {kib} && exec \"$0\" \"$@\""))
                .arg(bin());
            c
        }
    };
    let t = Instant::now();
    let mut child = cmd
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(err_file)
        .spawn()
        .unwrap();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t.elapsed() > Duration::from_secs(deadline_s) {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "`twolink {}` still running after {deadline_s} s",
                args.join(" ")
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let seconds = t.elapsed().as_secs_f64();
    let stderr_bytes = std::fs::metadata(&err_path).unwrap().len();
    let bytes = std::fs::read(&err_path).unwrap();
    std::fs::remove_file(&err_path).unwrap();
    Outcome {
        success: status.success(),
        stderr: String::from_utf8_lossy(&bytes[..bytes.len().min(1 << 16)]).into_owned(),
        stderr_bytes,
        seconds,
    }
}

fn identify_args<'a>(data: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "identify",
        "--data",
        data,
        "--inputs",
        "tau1,tau2",
        "--outputs",
        "q1,q2",
        "--order",
        "2",
        "--out",
        out,
    ]
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn fails_with(o: &Outcome, needles: &[&str]) {
    assert!(!o.success, "should fail; stderr: {}", o.stderr);
    for n in needles {
        assert!(o.stderr.contains(n), "stderr lacks `{n}`: {}", o.stderr);
    }
}

// ---- huge values: nalgebra's SVD spins for ever on them unless refused first -------

#[test]
fn huge_values_are_refused_by_line_and_column_fast() {
    let dir = tempfile::tempdir().unwrap();
    for value in ["1e160", "1e200", "1.7e308", "-1e101"] {
        let mut lines: Vec<String> = good_csv(2000).lines().map(String::from).collect();
        lines[1234] = format!("12.33,1,-1,{value},0");
        std::fs::write(dir.path().join("big.csv"), lines.join("\n") + "\n").unwrap();
        for fact in ["auto", "qr"] {
            let mut args = identify_args("big.csv", "m.json");
            args.extend(["--factorisation", fact]);
            let o = run(dir.path(), &args, 60);
            fails_with(&o, &["big.csv: line 1235, column `q1`", "beyond ±1e100"]);
            assert!(o.seconds < 30.0, "{} s", o.seconds);
        }
    }
    assert_eq!(files_in(dir.path()), ["big.csv"]);
}

#[test]
fn values_just_inside_the_range_identify_or_fail_cleanly() {
    // 1e99 × the signals: inside the limit. The run must end (model or error) quickly.
    let dir = tempfile::tempdir().unwrap();
    let scaled: String = good_csv(2000)
        .lines()
        .enumerate()
        .map(|(k, l)| {
            if k == 0 {
                return format!("{l}\n");
            }
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            format!(
                "{},{},{},{:e},{:e}\n",
                f[0],
                f[1],
                f[2],
                f[3] * 1e99,
                f[4] * 1e99
            )
        })
        .collect();
    std::fs::write(dir.path().join("scaled.csv"), scaled).unwrap();
    for fact in ["auto", "qr"] {
        let mut args = identify_args("scaled.csv", "m.json");
        args.extend([
            "--factorisation",
            fact,
            "--horizon",
            "8",
            "--split",
            "disjoint",
        ]);
        let o = run(dir.path(), &args, 60);
        if o.success {
            let m = twolink_lti::StateSpaceModel::load(&dir.path().join("m.json")).unwrap();
            let mut e: Vec<f64> = m.a.complex_eigenvalues().iter().map(|z| z.re).collect();
            e.sort_by(f64::total_cmp);
            assert!(
                (e[0] - 0.7).abs() < 1e-3 && (e[1] - 0.9).abs() < 1e-3,
                "{e:?}"
            );
        } else {
            assert!(o.stderr.starts_with("error: "), "{}", o.stderr);
            assert!(o.stderr_bytes < 2000);
        }
    }
}

// ---- case 3: FIFOs, devices, huge sparse files --------------------------------------

#[test]
fn a_fifo_as_data_is_refused_without_blocking() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("data.fifo");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let o = run(dir.path(), &identify_args("data.fifo", "m.json"), 20);
    fails_with(&o, &["data.fifo", "FIFO", "not a regular file"]);
    assert!(!dir.path().join("m.json").exists());
}

#[test]
fn devices_as_data_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    for dev in ["/dev/zero", "/dev/urandom"] {
        let o = run(dir.path(), &identify_args(dev, "m.json"), 20);
        fails_with(&o, &[dev, "character device"]);
    }
}

#[test]
fn a_sparse_gigabyte_of_nul_bytes_gives_one_short_message() {
    // 1 GiB of NUL bytes (a sparse file: no disk, no time to write): the first "line" is
    // over the 1 MiB limit: neither read whole nor quoted whole on stderr.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("nul.csv");
    std::fs::File::create(&p).unwrap().set_len(1 << 30).unwrap();
    let o = run(dir.path(), &identify_args("nul.csv", "m.json"), 30);
    fails_with(&o, &["nul.csv: line 1", "longer than 1048576 bytes"]);
    assert!(o.stderr_bytes < 1000, "{} bytes on stderr", o.stderr_bytes);
    assert!(o.seconds < 10.0, "{} s", o.seconds);
}

#[test]
fn nul_lines_and_a_long_field_are_quoted_briefly() {
    let dir = tempfile::tempdir().unwrap();
    // A header of NUL bytes (with newlines: each line under the limit).
    let mut nul = vec![0u8; 500_000];
    nul.push(b'\n');
    let text: Vec<u8> = nul.repeat(20);
    std::fs::write(dir.path().join("nul.csv"), text).unwrap();
    let o = run(dir.path(), &identify_args("nul.csv", "m.json"), 30);
    fails_with(
        &o,
        &[
            "the first column is `\\u{0}\\u{0}",
            "bytes in all",
            "expected `time`",
        ],
    );
    assert!(o.stderr_bytes < 1000, "{} bytes on stderr", o.stderr_bytes);
    // A 900 kB non-numeric field.
    let mut lines: Vec<String> = good_csv(100).lines().map(String::from).collect();
    lines[10] = format!("0.09,1,{},0,0", "x".repeat(900_000));
    std::fs::write(dir.path().join("long.csv"), lines.join("\n")).unwrap();
    let o = run(dir.path(), &identify_args("long.csv", "m.json"), 30);
    fails_with(&o, &["line 11, column `tau2`", "… (900000 bytes in all)"]);
    assert!(o.stderr_bytes < 1000, "{} bytes on stderr", o.stderr_bytes);
}

#[test]
fn blank_lines_do_not_reserve_memory() {
    // 64 MiB of newlines after the header: counting them and reserving 4 columns per
    // line (a naive reader) takes 2 GiB, beyond the 1 GiB address-space limit here.
    let dir = tempfile::tempdir().unwrap();
    let mut text = b"time,tau1,tau2,q1,q2\n0,1,1,0,0\n".to_vec();
    text.resize(text.len() + (64 << 20), b'\n');
    std::fs::write(dir.path().join("blank.csv"), text).unwrap();
    let o = run_with_memory_limit(
        dir.path(),
        &identify_args("blank.csv", "m.json"),
        60,
        Some(1 << 20),
    );
    fails_with(&o, &["blank.csv", "1 data rows: at least 2 are needed"]);
}

// ---- case 9: the output must not be the input ---------------------------------------

#[test]
fn out_as_the_data_file_is_refused_under_any_name() {
    let dir = tempfile::tempdir().unwrap();
    let data = good_csv(3000);
    std::fs::write(dir.path().join("data.csv"), &data).unwrap();
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    std::fs::hard_link(dir.path().join("data.csv"), dir.path().join("hard.csv")).unwrap();
    std::os::unix::fs::symlink("data.csv", dir.path().join("sym.csv")).unwrap();
    for out in [
        "data.csv",
        "./data.csv",
        "sub/../data.csv",
        "hard.csv",
        "sym.csv",
    ] {
        let o = run(dir.path(), &identify_args("data.csv", out), 30);
        fails_with(
            &o,
            &["is the input --data data.csv", "refusing to overwrite"],
        );
        let mut args = identify_args("data.csv", "m.json");
        args.extend(["--report", out]);
        let o = run(dir.path(), &args, 30);
        fails_with(&o, &["--report", "refusing to overwrite"]);
        assert_eq!(
            std::fs::read_to_string(dir.path().join("data.csv")).unwrap(),
            data
        );
    }
    let mut args = identify_args("data.csv", "m.json");
    args.extend(["--report", "m.json"]);
    fails_with(&run(dir.path(), &args, 30), &["are the same file"]);
    assert_eq!(
        files_in(dir.path()),
        ["data.csv", "hard.csv", "sub", "sym.csv"]
    );
    // Through the symbolic link as --data, with the real name as --out: refused too.
    let o = run(dir.path(), &identify_args("sym.csv", "data.csv"), 30);
    fails_with(&o, &["refusing to overwrite"]);
    // And a distinct output still works.
    let o = run(dir.path(), &identify_args("sym.csv", "m.json"), 60);
    assert!(o.success, "{}", o.stderr);
}

// ---- case 4: simulate counts ---------------------------------------------------------

fn fmu(id: &str) -> PathBuf {
    let p = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target"))
        .join("fmu")
        .join(format!("{id}.fmu"));
    assert!(
        p.is_file(),
        "{} missing: run `cargo run --release -- package`",
        p.display()
    );
    p
}

#[test]
fn simulate_refuses_counts_it_cannot_hold() {
    let dir = tempfile::tempdir().unwrap();
    let plant = fmu("twolink_plant");
    let mpc = fmu("twolink_mpc");
    let plant = plant.to_str().unwrap();
    let mpc = mpc.to_str().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (
            &["--steps", "18446744073709551615"],
            "--steps 18446744073709551615: at most 10000000",
        ),
        (
            &["--steps", "10000001"],
            "at most 10000000 communication steps",
        ),
        (&["--steps", "1000000000", "--mpc", mpc], "at most 10000000"),
        (
            &["--excitation", "multisine", "--lines", "1000000000"],
            "at most 10000 are generated",
        ),
        (
            &["--set", "plant.m2=nan"],
            "--set plant.m2=nan: not a finite number",
        ),
        (&["--set", "plant.m2=inf"], "not a finite number"),
    ];
    for (extra, needle) in cases {
        let mut args = vec!["simulate", "--plant", plant, "--out", "run.csv"];
        args.extend_from_slice(extra);
        let o = run_with_memory_limit(dir.path(), &args, 60, Some(4 << 20));
        fails_with(&o, &[needle]);
        assert!(o.seconds < 30.0, "{} s", o.seconds);
        assert_eq!(files_in(dir.path()), Vec::<String>::new(), "{extra:?}");
    }
}

#[test]
fn simulate_streams_rows_and_leaves_no_partial_file() {
    let dir = tempfile::tempdir().unwrap();
    let plant = fmu("twolink_plant");
    let args = [
        "simulate",
        "--plant",
        plant.to_str().unwrap(),
        "--out",
        "run.csv",
        "--steps",
        "3000",
        "--stabilize",
        "2000,500,300,80",
    ];
    let o = run(dir.path(), &args, 120);
    assert!(o.success, "{}", o.stderr);
    let text = std::fs::read_to_string(dir.path().join("run.csv")).unwrap();
    assert_eq!(text.lines().count(), 3002);
    assert!(text.starts_with("\"time\",\"tau1\",\"tau2\",\"q1\""));
    assert!(o.stderr.contains("(3001 rows)"), "{}", o.stderr);
    assert_eq!(files_in(dir.path()), ["run.csv"]);
    // An unwritable output fails before the run, saying "cannot write".
    let mut bad = args.to_vec();
    bad[4] = "no/such/dir/run.csv";
    let o = run(dir.path(), &bad, 60);
    fails_with(&o, &["cannot write --out no/such/dir/run.csv"]);
}

#[test]
fn a_fifo_as_output_is_refused_and_left_a_fifo() {
    // The atomic write (temporary file renamed over the target) would replace a FIFO or a
    // device such as /dev/null by a regular file, for every process on the machine. (A
    // FIFO of our own stands for the device: /dev/null itself was found replaced on the
    // shared machine by other processes, which would make this test flaky.)
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("data.csv"), good_csv(3000)).unwrap();
    assert!(Command::new("mkfifo")
        .arg(dir.path().join("out.fifo"))
        .status()
        .unwrap()
        .success());
    for flag in ["--out", "--report", "--plot"] {
        let mut args = identify_args("data.csv", "m.json");
        if flag == "--out" {
            args[10] = "out.fifo";
        } else {
            args.extend([flag, "out.fifo"]);
        }
        let o = run(dir.path(), &args, 30);
        fails_with(
            &o,
            &[flag, "out.fifo: a FIFO (named pipe), not a regular file"],
        );
    }
    let plant = fmu("twolink_plant");
    let args = [
        "simulate",
        "--plant",
        plant.to_str().unwrap(),
        "--out",
        "out.fifo",
    ];
    fails_with(
        &run(dir.path(), &args, 30),
        &["cannot write --out out.fifo: a FIFO (named pipe), not a regular file"],
    );
    let meta = std::fs::metadata(dir.path().join("out.fifo")).unwrap();
    assert!(meta.file_type().is_fifo());
    assert_eq!(files_in(dir.path()), ["data.csv", "out.fifo"]);
}

// ---- a closed stdout ----------------------------------------------------------------

/// `twolink identify … | head -0`: the reader is gone before the summary is printed. The
/// model is written, and the process ends with the shell's SIGPIPE status and no message
/// (no "failed printing to stdout" panic, no "error:" line).
#[test]
fn a_closed_stdout_ends_quietly_after_the_work_is_done() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("data.csv"), good_csv(2000)).unwrap();
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let output = Command::new(bin())
        .args(identify_args("data.csv", "m.json"))
        .current_dir(dir.path())
        .stdin(Stdio::null())
        .stdout(writer)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(141), "stderr: {stderr}");
    assert!(stderr.is_empty(), "stderr: {stderr}");
    let text = std::fs::read_to_string(dir.path().join("m.json")).unwrap();
    serde_json::from_str::<serde_json::Value>(&text).unwrap();
    assert!(text.contains("\"ts\""), "not a model file: {text:.200}");
}
