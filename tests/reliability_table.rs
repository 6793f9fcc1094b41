//! The file and size rules of every `twolink` command, as a table: each command × {output
//! = input, device, FIFO, directory, read-only directory, /dev/zero as input, huge size
//! options, SIGINT mid-run}. Every case must end (under a deadline) with rc ≠ 0 and one
//! line on stderr starting with `error: `, the inputs byte-identical afterwards, the
//! device and the FIFO still what they were, and nothing of the run left behind: no
//! temporary file next to the output, no `twolink-*-<pid>-*` unpack directory in
//! /dev/shm or the temporary directory. A cell that does not apply says why (`Skip`).
//! The rules: docs/reliability.md ("Files, paths and sizes").

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use twolink_testkit::csv::good_csv;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_twolink")
}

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

const MODEL: &str = r#"{"ts": 0.05, "a": [[0.9, 0.0], [0.0, 0.8]], "b": [[0.1], [0.2]],
 "c": [[1.0, 0.0], [0.0, 1.0]], "d": [[0.0], [0.0]], "u0": [0.0], "y0": [0.0, 0.0],
 "inputs": ["u"], "outputs": ["y1", "y2"]}"#;

/// The fixtures every case gets in its own directory.
fn fixtures(dir: &Path) {
    std::fs::copy(fmu("twolink_plant"), dir.join("plant.fmu")).unwrap();
    std::fs::copy(fmu("twolink_mpc"), dir.join("mpc.fmu")).unwrap();
    std::fs::write(dir.join("data.csv"), good_csv(2000)).unwrap();
    std::fs::write(dir.join("model.json"), MODEL).unwrap();
    std::fs::write(dir.join("signals.json"), r#"{"model_identifier": "mpc_t"}"#).unwrap();
    std::fs::write(
        dir.join("ref.csv"),
        "\"time\",\"q1_ref\",\"q2_ref\"\n0,-1.5,1.5\n100,-1.5,1.6\n",
    )
    .unwrap();
}

/// How a cell is run: arguments (with `OUT` for the output), or why it does not apply.
enum Cell {
    Run(Vec<String>),
    Skip(&'static str),
}

/// One command of the table.
struct Row {
    name: &'static str,
    /// The arguments of a good run, `OUT` standing for the output.
    args: &'static [&'static str],
    /// The input files and their options (`OUT` may not be any of them).
    inputs: &'static [(&'static str, &'static str)],
    /// The output writes a directory (`paper`, `package --out-dir`).
    writes_dir: bool,
    /// Huge size options (replacing or added to `args`), or why there are none.
    huge: fn(&Path) -> Cell,
    /// A run long enough to be interrupted (SIGINT after the delay, s), or why not.
    long: Result<(&'static [&'static str], f64), &'static str>,
}

fn args(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| s.to_string()).collect()
}

fn with_out(list: &[&str], out: &str) -> Vec<String> {
    list.iter()
        .map(|s| if *s == "OUT" { out } else { s }.to_string())
        .collect()
}

fn table() -> Vec<Row> {
    vec![
        Row {
            name: "package --mpc-model",
            args: &[
                "package",
                "--mpc-model",
                "model.json",
                "--signals",
                "signals.json",
                "--out-fmu",
                "OUT",
            ],
            inputs: &[("--mpc-model", "model.json"), ("--signals", "signals.json")],
            writes_dir: false,
            huge: |dir| {
                // A sparse 1 GiB model file: refused from its size (16 MiB budget).
                let f = std::fs::File::create(dir.join("big.json")).unwrap();
                f.set_len(1 << 30).unwrap();
                Cell::Run(args(&[
                    "package",
                    "--mpc-model",
                    "big.json",
                    "--out-fmu",
                    "c.fmu",
                ]))
            },
            long: Err("finishes in well under a second"),
        },
        Row {
            name: "package --out-dir",
            args: &["package", "--fmu", "plant", "--out-dir", "OUT"],
            inputs: &[],
            writes_dir: true,
            huge: |_| Cell::Skip("no size option"),
            long: Err("finishes in well under a second"),
        },
        Row {
            name: "experiment",
            args: &[
                "experiment",
                "--fmu",
                "plant.fmu",
                "--inputs",
                "tau1,tau2",
                "--outputs",
                "q1,q2",
                "--amplitude",
                "10",
                "--input-op",
                "2000,1177",
                "--step",
                "0.05",
                "--duration",
                "1",
                "-o",
                "OUT",
            ],
            inputs: &[("--fmu", "plant.fmu")],
            writes_dir: false,
            huge: |_| {
                Cell::Run(args(&[
                    "experiment",
                    "--fmu",
                    "plant.fmu",
                    "--inputs",
                    "tau1",
                    "--outputs",
                    "q1",
                    "--amplitude",
                    "1",
                    "--step",
                    "1e-12",
                    "--duration",
                    "1",
                    "-o",
                    "e.csv",
                ]))
            },
            long: Ok((
                &[
                    "experiment",
                    "--fmu",
                    "plant.fmu",
                    "--inputs",
                    "tau1,tau2",
                    "--outputs",
                    "q1,q2",
                    "--amplitude",
                    "10",
                    "--input-op",
                    "2000,1177",
                    "--step",
                    "0.05",
                    "--duration",
                    "100000",
                    "-o",
                    "e.csv",
                ],
                1.0,
            )),
        },
        Row {
            name: "identify",
            args: &[
                "identify",
                "--data",
                "data.csv",
                "--inputs",
                "tau1,tau2",
                "--outputs",
                "q1,q2",
                "--order",
                "2",
                "--out",
                "OUT",
            ],
            inputs: &[("--data", "data.csv")],
            writes_dir: false,
            huge: |dir| {
                let f = std::fs::File::create(dir.join("nul.csv")).unwrap();
                f.set_len(1 << 30).unwrap();
                Cell::Run(args(&[
                    "identify",
                    "--data",
                    "nul.csv",
                    "--inputs",
                    "tau1,tau2",
                    "--outputs",
                    "q1,q2",
                    "--out",
                    "m.json",
                ]))
            },
            long: Err("identifies the test data in well under a second"),
        },
        Row {
            name: "simulate",
            args: &[
                "simulate",
                "--plant",
                "plant.fmu",
                "--mpc",
                "mpc.fmu",
                "--reference-csv",
                "ref.csv",
                "--steps",
                "20",
                "--out",
                "OUT",
            ],
            inputs: &[
                ("--plant", "plant.fmu"),
                ("--mpc", "mpc.fmu"),
                ("--reference-csv", "ref.csv"),
            ],
            writes_dir: false,
            huge: |_| {
                Cell::Run(args(&[
                    "simulate",
                    "--plant",
                    "plant.fmu",
                    "--steps",
                    "10000000",
                    "--excitation",
                    "multisine",
                    "--lines",
                    "10000",
                    "--out",
                    "s.csv",
                ]))
            },
            long: Ok((
                &[
                    "simulate",
                    "--plant",
                    "plant.fmu",
                    "--steps",
                    "5000000",
                    "--out",
                    "s.csv",
                ],
                1.0,
            )),
        },
        Row {
            name: "ssp",
            args: &[
                "ssp",
                "--plant",
                "plant.fmu",
                "--mpc",
                "mpc.fmu",
                "-o",
                "OUT",
            ],
            inputs: &[("--plant", "plant.fmu"), ("--mpc", "mpc.fmu")],
            writes_dir: false,
            huge: |dir| {
                // A plant whose modelDescription.xml is 100 MB of blanks (64 MiB budget).
                let f = std::fs::File::create(dir.join("huge.fmu")).unwrap();
                let mut zip = zip::ZipWriter::new(f);
                let deflated = zip::write::SimpleFileOptions::default()
                    .compression_method(zip::CompressionMethod::Deflated);
                zip.start_file("modelDescription.xml", deflated).unwrap();
                let blanks = vec![b' '; 1 << 20];
                for _ in 0..100 {
                    zip.write_all(&blanks).unwrap();
                }
                zip.finish().unwrap();
                Cell::Run(args(&[
                    "ssp", "--plant", "huge.fmu", "--mpc", "mpc.fmu", "-o", "l.ssp",
                ]))
            },
            long: Err("finishes in well under a second"),
        },
        Row {
            name: "paper",
            args: &[
                "paper",
                "--plant",
                "plant.fmu",
                "--mpc",
                "mpc.fmu",
                "--out",
                "OUT",
            ],
            inputs: &[("--plant", "plant.fmu"), ("--mpc", "mpc.fmu")],
            writes_dir: true,
            huge: |_| {
                Cell::Run(args(&[
                    "paper",
                    "--plant",
                    "plant.fmu",
                    "--mpc",
                    "mpc.fmu",
                    "--samples",
                    "1000000000000",
                    "--out",
                    "p",
                ]))
            },
            long: Ok((
                &[
                    "paper",
                    "--plant",
                    "plant.fmu",
                    "--mpc",
                    "mpc.fmu",
                    "--out",
                    "p",
                ],
                2.0,
            )),
        },
        Row {
            name: "campaign",
            args: &["campaign", "--out", "OUT"],
            inputs: &[],
            writes_dir: false,
            huge: |_| Cell::Skip("no size option"),
            long: Err("finishes in a fraction of a second"),
        },
        Row {
            name: "reference",
            args: &["reference", "circle", "--out", "OUT"],
            inputs: &[],
            writes_dir: false,
            huge: |_| {
                Cell::Run(args(&[
                    "reference",
                    "circle",
                    "--seconds",
                    "1e12",
                    "--out",
                    "r.csv",
                ]))
            },
            long: Ok((
                &[
                    "reference",
                    "circle",
                    "--seconds",
                    "499990",
                    "--out",
                    "r.csv",
                ],
                1.0,
            )),
        },
        Row {
            name: "plot",
            args: &[
                "plot", "--data", "data.csv", "--panel", "q1,q2", "-o", "OUT",
            ],
            inputs: &[("--data", "data.csv")],
            writes_dir: false,
            huge: |_| {
                Cell::Run(args(&[
                    "plot",
                    "--data",
                    "data.csv",
                    "--panel",
                    "q1",
                    "--size",
                    "100000,100000",
                    "-o",
                    "p.png",
                ]))
            },
            long: Err("draws the test data in well under a second"),
        },
    ]
}

/// FNV-1a of the bytes (to compare contents without printing them).
fn fingerprint(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Length and fingerprint of every file under `dir` (recursively), by relative path.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Option<(u64, u64)>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let e = e.unwrap();
            let t = e.file_type().unwrap();
            let rel = e.path().strip_prefix(dir).unwrap().to_path_buf();
            if t.is_dir() {
                stack.push(e.path());
                out.insert(rel, None);
            } else if t.is_file() {
                let len = e.metadata().unwrap().len();
                // Sparse test files are compared by size only.
                let hash = if len > 1 << 26 {
                    0
                } else {
                    fingerprint(&std::fs::read(e.path()).unwrap())
                };
                out.insert(rel, Some((len, hash)));
            } else {
                out.insert(rel, None);
            }
        }
    }
    out
}

/// Unpack directories a process `pid` left in the temporary directories.
fn leftovers(pid: u32) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for parent in [PathBuf::from("/dev/shm"), std::env::temp_dir()] {
        let Ok(entries) = std::fs::read_dir(&parent) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with("twolink-") && name.contains(&format!("-{pid}-")) {
                found.push(e.path());
            }
        }
    }
    found
}

struct Outcome {
    code: Option<i32>,
    stderr: String,
    pid: u32,
}

/// Run `twolink args` in `dir`; SIGINT after `interrupt` seconds if given; killed (and
/// the test failed) after the deadline.
fn run(dir: &Path, args: &[String], interrupt: Option<f64>) -> Outcome {
    let err_path = dir.join("..").join(format!(
        "stderr-{}-{}.txt",
        dir.file_name().unwrap().to_string_lossy(),
        std::process::id()
    ));
    let err_file = std::fs::File::create(&err_path).unwrap();
    let started = Instant::now();
    let mut child = Command::new(bin())
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(err_file)
        .spawn()
        .unwrap();
    let pid = child.id();
    let mut interrupted = false;
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if let Some(after) = interrupt {
            if !interrupted && started.elapsed().as_secs_f64() > after {
                // SAFETY: kill(2) on our own child's pid, which has not been reaped.
                let sent = unsafe { libc::kill(pid as i32, libc::SIGINT) };
                assert_eq!(sent, 0);
                interrupted = true;
            }
        }
        if started.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("`twolink {}` still running after 60 s", args.join(" "));
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    if interrupt.is_some() {
        assert!(
            interrupted,
            "`twolink {}` ended before the SIGINT",
            args.join(" ")
        );
    }
    let stderr = std::fs::read_to_string(&err_path).unwrap();
    std::fs::remove_file(&err_path).unwrap();
    use std::os::unix::process::ExitStatusExt;
    Outcome {
        code: status.code().or(status.signal().map(|s| 128 + s)),
        stderr,
        pid,
    }
}

/// Check one failed run: rc ≠ 0, one error line (the last line), `needle` in it.
fn check_failure(what: &str, o: &Outcome, needle: &str, only_line: bool) {
    assert_ne!(o.code, Some(0), "{what}: rc 0; stderr: {}", o.stderr);
    let lines: Vec<&str> = o.stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    let errors: Vec<&&str> = lines.iter().filter(|l| l.starts_with("error: ")).collect();
    assert_eq!(errors.len(), 1, "{what}: not one error line: {}", o.stderr);
    assert!(
        lines.last().is_some_and(|l| l.starts_with("error: ")),
        "{what}: the error is not the last line: {}",
        o.stderr
    );
    if only_line {
        assert_eq!(lines.len(), 1, "{what}: more than the error: {}", o.stderr);
    }
    assert!(
        errors[0].contains(needle),
        "{what}: `{needle}` not in: {}",
        o.stderr
    );
    assert!(
        leftovers(o.pid).is_empty(),
        "{what}: left {:?}",
        leftovers(o.pid)
    );
}

/// The temporary files of the output rule left anywhere under `dir`.
fn partial_files(dir: &Path) -> Vec<PathBuf> {
    snapshot(dir)
        .into_keys()
        .filter(|p| p.to_string_lossy().contains(".twolink-"))
        .collect()
}

/// Run `case` for every row in a fresh directory with the fixtures; the inputs must be
/// byte-identical afterwards and no temporary file left.
fn for_every_row(case: &str, body: impl Fn(&Row, &Path) -> Option<(Vec<String>, String)>) {
    let root = tempfile::tempdir().unwrap();
    let mut ran = 0;
    for (i, row) in table().iter().enumerate() {
        let dir = root.path().join(format!("{i}"));
        std::fs::create_dir(&dir).unwrap();
        fixtures(&dir);
        let Some((arguments, needle)) = body(row, &dir) else {
            continue;
        };
        let before = snapshot(&dir);
        let what = format!("{case}: twolink {}", arguments.join(" "));
        let o = run(&dir, &arguments, None);
        check_failure(&what, &o, &needle, true);
        assert_eq!(snapshot(&dir), before, "{what}: files changed");
        ran += 1;
    }
    assert!(ran >= 3, "{case}: only {ran} commands");
}

#[test]
fn an_output_that_is_an_input_is_refused_under_its_name_and_others() {
    for_every_row("output = input", |row, dir| {
        let (flag, input) = row.inputs.first()?;
        // The input under another name: a symbolic link for the second input, if any.
        let target = match row.inputs.get(1) {
            Some((_, second)) => {
                std::os::unix::fs::symlink(second, dir.join("alias")).unwrap();
                "alias".to_string()
            }
            None => format!("./{input}"),
        };
        let _ = flag;
        Some((
            with_out(row.args, &target),
            "refusing to overwrite an input".into(),
        ))
    });
}

#[test]
fn a_device_as_output_is_refused_and_stays_a_device() {
    use std::os::unix::fs::FileTypeExt;
    for_every_row("device", |row, _| {
        Some((
            with_out(row.args, "/dev/null"),
            "/dev/null: a character device, not a".into(),
        ))
    });
    assert!(std::fs::metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
}

#[test]
fn a_fifo_as_output_is_refused_without_blocking_and_stays_a_fifo() {
    use std::os::unix::fs::FileTypeExt;
    for_every_row("FIFO", |row, dir| {
        let made = Command::new("mkfifo")
            .arg(dir.join("out.fifo"))
            .status()
            .unwrap();
        assert!(made.success());
        Some((
            with_out(row.args, "out.fifo"),
            "out.fifo: a FIFO (named pipe), not a".into(),
        ))
    });
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("f");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let o = run(
        dir.path(),
        &args(&["reference", "circle", "--out", "f"]),
        None,
    );
    check_failure("FIFO", &o, "a FIFO", true);
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
}

#[test]
fn a_directory_as_output_file_is_refused() {
    for_every_row("directory", |row, dir| {
        if row.writes_dir {
            return None; // its output is a directory
        }
        std::fs::create_dir(dir.join("outdir")).unwrap();
        Some((
            with_out(row.args, "outdir"),
            "outdir: a directory, not a regular file".into(),
        ))
    });
}

/// A directory no file can be created in, even by root: `chattr +i` where the file
/// system has it, else `/sys` (sysfs takes no new files).
fn read_only_dir(dir: &Path) -> PathBuf {
    let ro = dir.join("ro");
    std::fs::create_dir(&ro).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    if std::fs::write(ro.join("probe"), "x").is_err() {
        return ro;
    }
    std::fs::remove_file(ro.join("probe")).unwrap();
    let immutable = Command::new("chattr")
        .arg("+i")
        .arg(&ro)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if immutable && std::fs::write(ro.join("probe"), "x").is_err() {
        return ro;
    }
    PathBuf::from("/sys")
}

fn release_read_only(dir: &Path) {
    let _ = Command::new("chattr")
        .arg("-i")
        .arg(dir.join("ro"))
        .stderr(Stdio::null())
        .status();
}

#[test]
fn a_read_only_directory_fails_before_any_work() {
    let root = tempfile::tempdir().unwrap();
    let mut ran = 0;
    for (i, row) in table().iter().enumerate() {
        let dir = root.path().join(format!("{i}"));
        std::fs::create_dir(&dir).unwrap();
        fixtures(&dir);
        let ro = read_only_dir(&dir);
        let target = ro.join(if row.writes_dir { "sub" } else { "out.x" });
        let arguments = with_out(row.args, target.to_str().unwrap());
        let before = snapshot(&dir);
        let o = run(&dir, &arguments, None);
        release_read_only(&dir);
        let what = format!("read-only: twolink {}", arguments.join(" "));
        check_failure(&what, &o, "cannot", true);
        assert_eq!(snapshot(&dir), before, "{what}");
        assert!(!target.exists(), "{what}");
        ran += 1;
    }
    assert_eq!(ran, table().len());
}

#[test]
fn dev_zero_as_an_input_is_refused_without_reading_it() {
    for_every_row("/dev/zero", |row, _| {
        let (_, input) = row.inputs.first()?;
        let arguments: Vec<String> = with_out(row.args, "out.x")
            .into_iter()
            .map(|a| if a == *input { "/dev/zero".into() } else { a })
            .collect();
        Some((
            arguments,
            "/dev/zero: a character device, not a regular file".into(),
        ))
    });
}

#[test]
fn huge_size_options_are_refused_before_any_work() {
    let root = tempfile::tempdir().unwrap();
    let needles: BTreeMap<&str, &str> = [
        (
            "package --mpc-model",
            "1 GiB, more than the limit of 16 MiB",
        ),
        ("experiment", "at most 10000000 communication steps"),
        ("identify", "longer than 1048576 bytes"),
        ("simulate", "sines per channel"),
        ("ssp", "more than the limit of 64 MiB"),
        ("paper", "--samples 1000000000000: at most 10000000"),
        ("reference", "rows; at most"),
        ("plot", "each side may be 16..=16384 pixels"),
    ]
    .into_iter()
    .collect();
    let mut ran = 0;
    for (i, row) in table().iter().enumerate() {
        let dir = root.path().join(format!("{i}"));
        std::fs::create_dir(&dir).unwrap();
        fixtures(&dir);
        let arguments = match (row.huge)(&dir) {
            Cell::Run(arguments) => arguments,
            Cell::Skip(why) => {
                assert!(!needles.contains_key(row.name) && !why.is_empty());
                continue;
            }
        };
        let before = snapshot(&dir);
        let started = Instant::now();
        let o = run(&dir, &arguments, None);
        let what = format!("huge: twolink {}", arguments.join(" "));
        check_failure(&what, &o, needles[row.name], true);
        assert!(started.elapsed() < Duration::from_secs(20), "{what}");
        assert_eq!(snapshot(&dir), before, "{what}");
        ran += 1;
    }
    assert_eq!(ran, needles.len());
}

#[test]
fn sigint_mid_run_leaves_no_output_and_no_temporaries() {
    let root = tempfile::tempdir().unwrap();
    let mut ran = 0;
    for (i, row) in table().iter().enumerate() {
        let Ok((list, delay)) = row.long else {
            continue;
        };
        let dir = root.path().join(format!("{i}"));
        std::fs::create_dir(&dir).unwrap();
        fixtures(&dir);
        let before = snapshot(&dir);
        let arguments = args(list);
        let o = run(&dir, &arguments, Some(delay));
        let what = format!("SIGINT: twolink {}", arguments.join(" "));
        // Killed by the signal itself, after the one-line note of what was removed.
        assert_eq!(o.code, Some(128 + libc::SIGINT), "{what}: {}", o.stderr);
        check_failure(&what, &o, "stopped by SIGINT", false);
        assert!(
            partial_files(&dir).is_empty(),
            "{what}: {:?}",
            partial_files(&dir)
        );
        let after = snapshot(&dir);
        for (path, bytes) in &before {
            assert_eq!(
                after.get(path),
                Some(bytes),
                "{what}: {} changed",
                path.display()
            );
        }
        // The output file itself was never written (paper's directory may hold the
        // complete files of the stages done before the signal).
        let out = list[list.len() - 1];
        if row.name != "paper" {
            assert!(!dir.join(out).exists(), "{what}: {out} written");
        }
        ran += 1;
    }
    assert_eq!(ran, 4);
}
