//! The paper's pipeline in process (a short run, asserting on the typed results), the
//! MPC settings as the packaged MPC FMU reads them back, and the `twolink` binary run
//! outside its cargo target directory.
//!
//! Needs the packaged FMUs (`cargo run --release -- package`; `tests/run_all.sh` does it).

use std::path::{Path, PathBuf};
use std::process::Command;
use twolink_cosim::Fmu;
use twolink_pipeline::design::{Q_SET, TS};
use twolink_pipeline::{Config, MpcTuning};

fn fmu_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target"))
        .join("fmu")
}

fn fmu(id: &str) -> PathBuf {
    let p = fmu_dir().join(format!("{id}.fmu"));
    assert!(
        p.is_file(),
        "{} missing: run `cargo run --release -- package` first",
        p.display()
    );
    p
}

#[test]
fn short_pipeline_run_gives_the_expected_models_and_loops() {
    let dir = tempfile::tempdir().unwrap();
    let config = Config {
        out: dir.path().join("paper"),
        samples: 2001,
        seed: 3,
        plant_fmu: fmu("twolink_plant"),
        mpc_fmu: fmu("twolink_mpc"),
        progress: false,
        scheduling: twolink_pipeline::SchedulingTasks::SwingUp,
    };
    let run = twolink_pipeline::run(&config).unwrap();

    // Experiment: 2001 samples at Ts, near q*.
    let e = &run.experiment;
    assert_eq!(e.trajectory.len(), 2001);
    assert!((e.trajectory.time[1] - TS).abs() < 1e-15);
    assert!(e.max_angle_deviation.iter().all(|d| *d > 1e-3 && *d < 0.3));
    assert!((e.holding[1] - 9.81 * 150.0 * 0.8).abs() < 1e-9);

    // Identification: orders 1, 2 and the automatic one, with the fits of this run.
    let id = &run.identification;
    let labels: Vec<&str> = id.models.iter().map(|m| m.label.as_str()).collect();
    assert_eq!(labels, ["order1", "order2", "auto"]);
    let orders: Vec<usize> = id
        .models
        .iter()
        .map(|m| m.identified.run.order.order)
        .collect();
    assert_eq!(orders, [1, 2, EXPECTED_AUTO_ORDER]);
    for (m, expected) in id.models.iter().zip(EXPECTED_FITS) {
        let fit = &m.identified.run.validation_metrics.fit_percent;
        for (f, x) in fit.iter().zip(expected) {
            assert!(
                (f - x).abs() < 0.05,
                "{}: fit {fit:?}, expected {expected:?}",
                m.label
            );
        }
        assert!(m.json.is_file());
    }

    // Controllers: physics first, then one per identified model, all with the spans.
    let c = &run.controllers;
    let labels: Vec<&str> = c.controllers.iter().map(|c| c.label.as_str()).collect();
    assert_eq!(labels, ["physics", "order1", "order2", "auto"]);
    assert!(c.controllers.iter().all(|c| c.fmu.is_file()));
    assert!(c.input_span.iter().chain(&c.output_span).all(|s| *s > 0.0));

    // Closed loops: the automatic model and the physics model hold q* within 1e-3 rad.
    let loops = &run.closed_loops;
    assert_eq!(loops.runs.len(), 4);
    for label in ["auto", "physics"] {
        let r = loops.of(label).unwrap();
        for (j, m) in r.setpoint_metrics.iter().enumerate() {
            assert!(
                m.steady_state_error < 1e-3,
                "{label} joint {}: {}",
                j + 1,
                m.steady_state_error
            );
            assert!(m.peak_torque <= 3000.0 + 1e-9);
        }
        let q = r.setpoint.column("q2").unwrap();
        assert!((q.last().unwrap() - Q_SET[1]).abs() < 1e-3);
    }

    // Tracking: 3 tasks × 4 controllers × (held, preview). The automatic and the physics
    // model: preview at least 4× better on the circle and the line, the swing-up from
    // hanging reaches q* and holds it within 1e-3 rad, bounds held in every run; on the
    // circle the order-4 model with preview is at least 10× better than held (the
    // tracking target).
    let t = &run.tracking;
    assert_eq!(t.runs.len(), 24);
    for label in ["auto", "physics"] {
        let m =
            |task: &str, preview: bool| *t.run(task, label, preview).unwrap().metrics().unwrap();
        for task in ["circle", "line"] {
            let (held, previewed) = (m(task, false), m(task, true));
            assert!(
                previewed.worst_rms() * 4.0 < held.worst_rms(),
                "{label} {task}: preview {:?} vs held {:?}",
                previewed.rms_joint,
                held.rms_joint
            );
            assert!(previewed.rms_tip_mm < held.rms_tip_mm / 4.0);
        }
        if label == "auto" {
            let (held, previewed) = (m("circle", false), m("circle", true));
            for j in 0..2 {
                assert!(
                    previewed.rms_joint[j] * 10.0 < held.rms_joint[j],
                    "circle joint {j}"
                );
            }
        }
        let swing = m("swing-up", true);
        assert!(
            swing.hold_error.iter().all(|e| *e < 1e-3),
            "{label}: {:?}",
            swing.hold_error
        );
        for r in t.runs.iter().filter(|r| r.controller == label) {
            let m = r.metrics().unwrap();
            assert!(
                m.peak_torque.iter().all(|v| *v <= 3000.0 + 1e-9),
                "{}",
                r.task
            );
            assert!(m.peak_rate.iter().all(|v| *v <= 250.0 + 1e-6), "{}", r.task);
        }
    }
    let report = std::fs::read_to_string(&run.report).unwrap();
    assert!(report.contains("## 5. Trajectory tracking with reference preview"));
    assert!(report.contains("## 6. Paper vs this implementation"));
}

/// The automatic order and the validation fits (paper split, q1 / q2, %) of the short
/// run `--samples 2001 --seed 3` (to 0.05 points: the linear algebra may round
/// differently on another CPU, not more).
const EXPECTED_AUTO_ORDER: usize = 4;
const EXPECTED_FITS: [[f64; 2]; 3] = [[14.42, 5.69], [17.77, 36.70], [97.20, 80.42]];

#[test]
fn the_mpc_fmu_reads_back_the_pipeline_settings() {
    let import = Fmu::load(&fmu("twolink_mpc")).unwrap();
    let mut mpc = import.instantiate("mpc", false).unwrap();
    let settings = MpcTuning::paper();
    mpc.apply(&settings.fmu_settings()).unwrap();
    mpc.enter_initialization(0.0, None, None).unwrap();
    assert_eq!(mpc.get_integer("Np").unwrap(), 100);
    assert_eq!(mpc.get_integer("Nu").unwrap(), 5);
    let expected = [
        ("Ts", 0.05),
        ("wy1", 1.0),
        ("wy2", 1.0),
        ("wu1", 0.0),
        ("wu2", 0.0),
        ("wdu1", 0.1),
        ("wdu2", 0.1),
        ("tau1_min", -3000.0),
        ("tau1_max", 3000.0),
        ("tau2_min", -3000.0),
        ("tau2_max", 3000.0),
        ("dtau1_max", 250.0),
        ("dtau2_max", 250.0),
    ];
    for (name, value) in expected {
        assert_eq!(mpc.get_real(name).unwrap(), value, "{name}");
    }
    // And the FMU accepts them together with its packaged model.
    mpc.exit_initialization().unwrap();
}

/// Run a freshly copied binary. While the copy's write descriptor is briefly inherited
/// by a process another test thread is forking, exec fails with ETXTBSY ("Text file
/// busy"); that race is the test harness's, so retry it.
fn output(command: &mut Command) -> std::process::Output {
    for _ in 0..100 {
        match command.output() {
            Err(e) if e.kind() == std::io::ErrorKind::ExecutableFileBusy => {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            result => return result.unwrap(),
        }
    }
    panic!("the copied binary stayed busy for 2 s");
}

/// The binary copied out of the target directory, as `cargo install` would put it.
fn installed_twolink(dir: &Path) -> PathBuf {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let exe = bin.join("twolink");
    std::fs::copy(env!("CARGO_BIN_EXE_twolink"), &exe).unwrap();
    exe
}

/// Copied anywhere, the binary runs and packages the FMUs it carries: no source tree,
/// no target directory.
#[test]
fn an_installed_binary_runs_and_packages_the_fmus_it_carries() {
    let dir = tempfile::tempdir().unwrap();
    let exe = installed_twolink(dir.path());
    let run = |args: &[&str]| {
        let out = output(Command::new(&exe).current_dir(dir.path()).args(args));
        assert!(
            out.status.success(),
            "twolink {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    run(&["simulate", "--steps", "5", "-o", "x.csv"]);
    let csv = std::fs::read_to_string(dir.path().join("x.csv")).unwrap();
    assert_eq!(csv.lines().count(), 7, "header and 6 rows");
    // Outside a cargo target directory, `package` writes into the current directory,
    // the same archives as the packaged ones of this build.
    let stdout = run(&["package"]);
    assert_eq!(
        stdout,
        "wrote ./twolink_plant.fmu\nwrote ./twolink_mpc.fmu\n\
         wrote ./fmi3/twolink_plant.fmu (FMI 3.0)\nwrote ./fmi3/twolink_mpc.fmu (FMI 3.0)\n"
    );
    for name in ["fmi3/twolink_plant.fmu", "fmi3/twolink_mpc.fmu"] {
        let written = std::fs::read(dir.path().join(name)).unwrap();
        assert!(
            written == std::fs::read(fmu_dir().join(name)).unwrap(),
            "{name} differs"
        );
    }
    for id in ["twolink_plant", "twolink_mpc"] {
        let written = std::fs::read(dir.path().join(format!("{id}.fmu"))).unwrap();
        assert!(
            written == std::fs::read(fmu(id)).unwrap(),
            "{id}.fmu differs"
        );
    }
    // A given FMU that is not there is named.
    let out = output(Command::new(&exe).current_dir(dir.path()).args([
        "paper",
        "--out",
        "paper",
        "--plant",
        "nowhere.fmu",
    ]));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--plant nowhere.fmu: No such file"), "{err}");
    assert!(!dir.path().join("paper").exists(), "nothing written");
}
