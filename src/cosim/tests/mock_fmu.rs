//! End-to-end tests of the master on the mock FMU (`twolink_testkit::mock_fmu`): an
//! integrator y(t_{k+1}) = y(t_k) + h·gain·u(t_k) that checks every communication
//! point is exactly t0 + n·h and can be told to return fmi2Discard; as FMI 3.0 too, in a
//! mixed pair with its FMI 2.0 self.
#![cfg(target_os = "linux")]

use twolink_cosim::{CoSimulation, CosimError, Experiment, Fmu, ImportError, Source, Value};
use twolink_testkit::mock_fmu::{mock_fmu, XML, XML3};

#[test]
fn outputs_at_each_point_feed_the_next_instance_exact_points_and_recording() {
    let dir = tempfile::tempdir().unwrap();
    let fmu = Fmu::load(&mock_fmu(dir.path(), XML)).unwrap();
    let a = fmu.instantiate("a", false).unwrap();
    let mut b = fmu.instantiate("b", false).unwrap();
    b.set("gain", &Value::Real(2.0)).unwrap();
    let mut sim = CoSimulation::new();
    sim.add_instance(a).unwrap();
    sim.add_instance(b).unwrap();
    sim.connect("a.y", "b.u").unwrap();
    // 0.1 is inexact in binary: accumulating t += h would fail the mock's check.
    let (t0, h, n) = (0.1, 0.1, 1000);
    let u: Vec<f64> = (0..=n).map(|k| (k as f64 * 0.37).sin()).collect();
    sim.set_source("a.u", Source::Samples(u.clone())).unwrap();
    sim.record("ya", "a.y").unwrap();
    sim.record("ub", "b.u").unwrap();
    sim.record("yb", "b.y").unwrap();
    sim.record_after_step("t_seen", "a.t_seen").unwrap();
    sim.record_after_step("steps", "a.steps").unwrap();
    let exp = Experiment {
        start_time: t0,
        step_size: h,
        n_steps: n,
        tolerance: None,
    };
    let mut calls = 0;
    let result = sim.run(&exp, |_, _| calls += 1).unwrap();
    assert_eq!(calls, n + 1);
    let tr = &result.trajectory;
    assert_eq!(tr.len(), n + 1);
    let col = |c: &str| tr.column(c).unwrap();
    // Reference recurrences, same floating-point operations as the mock.
    let (mut ya, mut yb) = (0.0f64, 0.0f64);
    for (k, &uk) in u.iter().enumerate() {
        assert_eq!(tr.time[k], t0 + k as f64 * h);
        assert_eq!(col("ya")[k], ya, "row {k}");
        assert_eq!(col("yb")[k], yb, "row {k}");
        // b's input is a's output at the same point t_k (a has no feed-through, so its
        // output after its input is set is still y(t_k)).
        assert_eq!(col("ub")[k], ya, "row {k}");
        if k < n {
            yb += h * 2.0 * ya;
            ya += h * 1.0 * uk;
            assert_eq!(col("t_seen")[k], t0 + k as f64 * h);
            assert_eq!(col("steps")[k], (k + 1) as f64);
        }
    }
    assert!(result.logs.iter().all(|(_, log)| log.is_empty()));
}

#[test]
fn feedback_source_sees_the_latest_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let fmu = Fmu::load(&mock_fmu(dir.path(), XML)).unwrap();
    let mut sim = CoSimulation::new();
    sim.add_instance(fmu.instantiate("a", false).unwrap())
        .unwrap();
    // u = 1 − y: y_k = 1 − (1 − h)^k.
    sim.set_source(
        "a.u",
        Source::Function(Box::new(|_, _, out| 1.0 - out.get("a", "y").unwrap())),
    )
    .unwrap();
    sim.record("y", "a.y").unwrap();
    let h = 0.05;
    let exp = Experiment {
        start_time: 0.0,
        step_size: h,
        n_steps: 200,
        tolerance: None,
    };
    let tr = sim.run(&exp, |_, _| {}).unwrap().trajectory;
    for (k, y) in tr.column("y").unwrap().iter().enumerate() {
        let expected = 1.0 - (1.0 - h).powi(k as i32);
        assert!((y - expected).abs() < 1e-12, "k {k}: {y} vs {expected}");
    }
}

#[test]
fn discard_stops_the_run_with_the_last_successful_time_and_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let fmu = Fmu::load(&mock_fmu(dir.path(), XML)).unwrap();
    let mut a = fmu.instantiate("a", false).unwrap();
    a.set_real("discard_at", 0.55).unwrap();
    let mut sim = CoSimulation::new();
    sim.add_instance(a).unwrap();
    sim.set_source("a.u", Source::Constant(1.0)).unwrap();
    let exp = Experiment {
        start_time: 0.0,
        step_size: 0.1,
        n_steps: 10,
        tolerance: None,
    };
    let err = sim.run(&exp, |_, _| {}).unwrap_err();
    match &err {
        CosimError::Import(ImportError::Discard {
            instance,
            function: "fmi2DoStep",
            time,
            step,
            last_successful_time,
            log,
        }) => {
            assert_eq!(instance, "a");
            assert_eq!(*time, 5.0 * 0.1);
            assert_eq!(*step, 0.1);
            assert_eq!(*last_successful_time, Some(5.0 * 0.1));
            // Formatted by the C shim from "%g" arguments.
            assert!(
                log.contains("discarding the step from t = 0.5: it would pass discard_at = 0.55"),
                "{log}"
            );
        }
        other => panic!("expected Discard, got {other}"),
    }
    let text = err.to_string();
    assert!(
        text.contains("fmi2Discard") && text.contains("last successful time 0.5"),
        "{text}"
    );
}

#[test]
fn rows_stream_to_the_csv_while_the_run_goes_on() {
    // The trajectory is not held in memory. Half-way through a 200 000-step run
    // the temporary CSV already holds most of the rows written so far (the 64 kiB
    // writer buffer aside); at the end it is renamed and complete.
    let dir = tempfile::tempdir().unwrap();
    let fmu = Fmu::load(&mock_fmu(dir.path(), XML)).unwrap();
    let mut sim = CoSimulation::new();
    sim.add_instance(fmu.instantiate("a", false).unwrap())
        .unwrap();
    sim.set_source("a.u", Source::Constant(1.0)).unwrap();
    sim.record("y", "a.y").unwrap();
    let n = 200_000;
    let exp = Experiment {
        start_time: 0.0,
        step_size: 0.5,
        n_steps: n,
        tolerance: None,
    };
    let out = dir.path().join("run.csv");
    // The output rule's temporary file next to the target: `.run.csv.twolink-*.partial`.
    let partial = || {
        std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.to_string_lossy().contains(".run.csv.twolink-"))
    };
    let mut sink = twolink_cosim::CsvFileSink::create(&out).unwrap();
    let mut size_half_way = 0;
    sim.run_into(&exp, &mut sink, |k, _| {
        if k == n / 2 {
            size_half_way = std::fs::metadata(partial().unwrap()).unwrap().len();
        }
    })
    .unwrap();
    assert_eq!(sink.finish().unwrap(), n + 1);
    assert!(partial().is_none());
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), n + 2);
    assert_eq!(lines[0], "\"time\",\"y\"");
    // y(t_k) = h·k for u = 1, gain 1: the last row is t = 100000, y = 100000.
    assert_eq!(lines[n + 1], "100000.0,100000.0");
    let half_rows = lines[..n / 2]
        .iter()
        .map(|l| l.len() as u64 + 1)
        .sum::<u64>();
    assert!(
        size_half_way + (64 << 10) >= half_rows && size_half_way > 0,
        "{size_half_way} bytes on disk half-way, {half_rows} produced"
    );
}

#[test]
fn a_failed_streamed_run_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let fmu = Fmu::load(&mock_fmu(dir.path(), XML)).unwrap();
    let mut a = fmu.instantiate("a", false).unwrap();
    a.set("discard_at", &Value::Real(5.0)).unwrap();
    let mut sim = CoSimulation::new();
    sim.add_instance(a).unwrap();
    sim.set_source("a.u", Source::Constant(1.0)).unwrap();
    let exp = Experiment {
        start_time: 0.0,
        step_size: 1.0,
        n_steps: 100,
        tolerance: None,
    };
    let out = dir.path().join("run.csv");
    let mut sink = twolink_cosim::CsvFileSink::create(&out).unwrap();
    let e = sim.run_into(&exp, &mut sink, |_, _| {}).unwrap_err();
    assert!(
        matches!(e, CosimError::Import(ImportError::Discard { .. })),
        "{e}"
    );
    drop(sink);
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, ["mock.fmu"]);
}

#[test]
fn an_fmi3_instance_and_an_fmi2_instance_run_as_one_loop() {
    // a (FMI 3.0) integrates the samples, b (FMI 2.0) integrates a's output with gain 2:
    // the same recurrences as two FMI 2.0 instances, then a's terminateSimulation at
    // t = 0.5 ends the run with that reason.
    let dir3 = tempfile::tempdir().unwrap();
    let dir2 = tempfile::tempdir().unwrap();
    let three = Fmu::load(&mock_fmu(dir3.path(), XML3)).unwrap();
    let two = Fmu::load(&mock_fmu(dir2.path(), XML)).unwrap();
    let (h, n) = (0.1, 4);
    let u: Vec<f64> = (0..=n).map(|k| 1.0 + k as f64).collect();
    let pair = |terminate_at: Option<f64>| {
        let mut a = three.instantiate("a", false).unwrap();
        if let Some(t) = terminate_at {
            a.set_real("terminate_at", t).unwrap();
        }
        let mut b = two.instantiate("b", false).unwrap();
        b.set_real("gain", 2.0).unwrap();
        let mut sim = CoSimulation::new();
        sim.add_instance(a).unwrap();
        sim.add_instance(b).unwrap();
        sim.connect("a.y", "b.u").unwrap();
        sim.set_source("a.u", Source::Samples(u.clone())).unwrap();
        sim.record("ya", "a.y").unwrap();
        sim.record("yb", "b.y").unwrap();
        sim.record_after_step("steps", "a.steps").unwrap();
        sim
    };
    let exp = Experiment {
        start_time: 0.0,
        step_size: h,
        n_steps: n,
        tolerance: None,
    };
    let tr = pair(None).run(&exp, |_, _| {}).unwrap().trajectory;
    let (mut ya, mut yb) = (0.0f64, 0.0f64);
    for (k, uk) in u.iter().enumerate() {
        assert_eq!(tr.column("ya").unwrap()[k], ya, "row {k}");
        assert_eq!(tr.column("yb").unwrap()[k], yb, "row {k}");
        yb += h * 2.0 * ya;
        ya += h * uk;
    }
    assert_eq!(tr.column("steps").unwrap()[n], n as f64);
    let e = pair(Some(0.25))
        .run(&exp, |_, _| {})
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.starts_with("fmi3DoStep of a from t = 0.2 (h = 0.1) requested the end of the simulation"),
        "{e}"
    );
}
