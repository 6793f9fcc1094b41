//! The importer on the mock FMU (`twolink_testkit::mock_fmu`): errors carry the FMU's
//! log, type and causality are checked before a call, batch buffers are checked, calls
//! can be traced, and extraction falls back from a directory where it fails; as FMI 3.0
//! (`XML3`), the ends of `fmi3DoStep` (terminateSimulation, earlyReturn, Discard with its
//! lastSuccessfulTime) stop a run with an error that says which.
#![cfg(target_os = "linux")]

use twolink_fmi_import::{Fmu, ImportError, Value};
use twolink_testkit::mock_fmu::{mock_fmu, XML, XML3};

#[test]
fn instantiation_and_call_errors_carry_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let bad_guid = XML.replace("{mock-guid}", "{other}");
    let fmu = Fmu::load(&mock_fmu(dir.path(), &bad_guid)).unwrap();
    let err = fmu.instantiate("x", false).err().unwrap().to_string();
    assert!(
        err.contains("fmi2Instantiate of x returned NULL") && err.contains("GUID {other}"),
        "{err}"
    );

    let dir = tempfile::tempdir().unwrap();
    let fmu = Fmu::load(&mock_fmu(dir.path(), XML)).unwrap();
    let mut a = fmu.instantiate("a", false).unwrap();
    // Type and causality are checked before calling the FMU.
    assert!(matches!(
        a.set("gain", &Value::Integer(2)),
        Err(ImportError::TypeMismatch { .. })
    ));
    assert!(matches!(
        a.set_real("y", 1.0),
        Err(ImportError::Causality { .. })
    ));
    assert!(a.set_from_str("gain", "two").is_err());
    a.set_from_str("gain", "3").unwrap();
    // A wrong step size after the first step is rejected by the mock: master-independent
    // check that the error status and the FMU's message reach the caller.
    a.enter_initialization(0.0, None, None).unwrap();
    a.exit_initialization().unwrap();
    a.do_step(0.0, 0.1).unwrap();
    let err = a.do_step(0.1, 0.2).unwrap_err().to_string();
    assert!(
        err.contains("fmi2DoStep of a returned fmi2Error at t = 0.1"),
        "{err}"
    );
    assert!(
        err.contains("communication point 0.10000000000000001"),
        "{err}"
    );
    // After an error the instance refuses further calls instead of calling the FMU.
    let err = a.get_real("y").unwrap_err().to_string();
    assert!(err.contains("error state"), "{err}");
}

#[test]
fn mismatched_batch_buffers_are_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let fmu = Fmu::load(&mock_fmu(dir.path(), XML)).unwrap();
    let mut a = fmu.instantiate("a", false).unwrap();
    let mut out = [0.0; 1];
    assert!(matches!(
        a.get_reals(&[1, 2], &mut out),
        Err(ImportError::BufferLength {
            references: 2,
            values: 1,
            ..
        })
    ));
    let err = a.set_reals(&[0], &[1.0, 2.0]).unwrap_err().to_string();
    assert!(err.contains("fmi2SetReal on a: 2 values for 1"), "{err}");
    // Nothing was called, so the instance is still usable.
    a.set_reals(&[0], &[1.0]).unwrap();
}

#[test]
fn traced_calls_name_the_function_arguments_and_status() {
    let dir = tempfile::tempdir().unwrap();
    let fmu = Fmu::load(&mock_fmu(dir.path(), XML)).unwrap();
    let mut a = fmu.instantiate("a", false).unwrap();
    a.set_real("gain", 2.0).unwrap();
    assert!(a.traced_calls().is_empty(), "tracing is off by default");
    a.trace_calls(true);
    a.enter_initialization(0.0, Some(1.0), None).unwrap();
    a.exit_initialization().unwrap();
    a.set_reals(&[0], &[1.5]).unwrap();
    a.do_step(0.0, 0.1).unwrap();
    assert!(a.do_step(0.1, 0.2).is_err());
    let trace: Vec<String> = a.traced_calls().iter().map(|c| c.to_string()).collect();
    assert_eq!(
        trace,
        [
            "fmi2SetupExperiment(tolerance=None, startTime=0.0, stopTime=Some(1.0)) -> fmi2OK",
            "fmi2EnterInitializationMode() -> fmi2OK",
            "fmi2ExitInitializationMode() -> fmi2OK",
            "fmi2SetReal(vr=[0], value=[1.5]) -> fmi2OK",
            "fmi2DoStep(currentCommunicationPoint=0.0, communicationStepSize=0.1, \
             noSetFMUStatePriorToCurrentPoint=1) -> fmi2OK",
            "fmi2DoStep(currentCommunicationPoint=0.1, communicationStepSize=0.2, \
             noSetFMUStatePriorToCurrentPoint=1) -> fmi2Error",
        ]
    );
    a.trace_calls(false);
    assert!(a.traced_calls().is_empty());
}

#[test]
fn extraction_skips_a_directory_where_it_fails_and_cleans_up() {
    let dir = tempfile::tempdir().unwrap();
    let fmu_path = mock_fmu(dir.path(), XML);
    let missing = dir.path().join("no-such-dir");
    let usable = dir.path().join("extract-here");
    std::fs::create_dir(&usable).unwrap();
    let fmu = Fmu::load_in(&fmu_path, &[missing.clone(), usable.clone()]).unwrap();
    // Extracted under the second directory, and the binary runs from there.
    let extracted: Vec<_> = std::fs::read_dir(&usable).unwrap().collect();
    assert_eq!(extracted.len(), 1);
    let uri = twolink_fmi_import::file_uri(&usable);
    assert!(
        fmu.resource_uri().starts_with(&uri),
        "{}",
        fmu.resource_uri()
    );
    let mut a = fmu.instantiate("a", false).unwrap();
    a.set("u", &Value::Real(3.0)).unwrap();
    // Dropping the last handle removes the extracted files.
    drop(a);
    drop(fmu);
    assert_eq!(std::fs::read_dir(&usable).unwrap().count(), 0);
    // With no usable directory the error names the last one tried.
    let err = Fmu::load_in(&fmu_path, std::slice::from_ref(&missing))
        .err()
        .unwrap();
    assert!(err.to_string().contains("no-such-dir"), "{err}");
    // The default order: $TMPDIR alone when set, the system temporary directory last.
    let dirs = twolink_fmi_import::extraction_dirs();
    assert_eq!(dirs.last(), Some(&std::env::temp_dir()));
    if std::env::var_os("TMPDIR").is_some() {
        assert_eq!(dirs.len(), 1);
    }
}

/// The FMI 3.0 mock instantiated (the mock refuses a `file:` URI or a path without a
/// trailing separator as `resourcePath`, event mode, early return), `parameter` set,
/// initialised at 0 and driven with u = 2.
fn mock3(dir: &std::path::Path, parameter: Option<(&str, f64)>) -> twolink_fmi_import::Instance {
    let fmu = Fmu::load(&mock_fmu(dir, XML3)).unwrap();
    let mut a = fmu.instantiate("a3", true).unwrap();
    if let Some((name, value)) = parameter {
        a.set_real(name, value).unwrap();
    }
    a.set_real("u", 2.0).unwrap();
    a.enter_initialization(0.0, None, None).unwrap();
    a.exit_initialization().unwrap();
    a
}

#[test]
fn fmi3_steps_read_and_set_through_the_fmi3_functions() {
    let dir = tempfile::tempdir().unwrap();
    let mut a = mock3(dir.path(), Some(("gain", 0.5)));
    a.trace_calls(true);
    for k in 0..4 {
        a.do_step(f64::from(k) * 0.25, 0.25).unwrap();
    }
    // y = gain · u · t = 0.5 · 2 · 1.
    assert_eq!(a.get_real("y").unwrap(), 1.0);
    assert_eq!(a.get_integer("steps").unwrap(), 4);
    let trace: Vec<String> = a.traced_calls().iter().map(|c| c.to_string()).collect();
    assert_eq!(trace.len(), 6);
    assert_eq!(trace[4], "fmi3GetFloat64(vr=[1]) -> fmi3OK");
    assert_eq!(trace[5], "fmi3GetInt32(vr=[4]) -> fmi3OK");
    // A type the mock does not take is refused by the FMU, and said in FMI 3.0 words.
    let fmu = Fmu::load(&mock_fmu(dir.path(), &XML3.replace(
        r#"<Float64 name="gain" valueReference="5" causality="parameter" variability="fixed" start="1"/>"#,
        r#"<Boolean name="gain" valueReference="5" causality="parameter" variability="fixed" start="true"/>"#,
    )))
    .unwrap();
    let mut b = fmu.instantiate("b3", true).unwrap();
    let e = b
        .set("gain", &Value::Boolean(false))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("fmi3SetBoolean of b3 returned fmi3Error")
            && e.contains("fmi3SetBoolean is not supported"),
        "{e}"
    );
}

#[test]
fn fmi3_terminate_early_return_and_discard_end_the_run_with_their_reason() {
    let dir = tempfile::tempdir().unwrap();
    // terminateSimulation after the step that reaches 0.5: the step itself completed.
    let mut a = mock3(dir.path(), Some(("terminate_at", 0.5)));
    a.do_step(0.0, 0.25).unwrap();
    let e = a.do_step(0.25, 0.25).unwrap_err();
    assert!(
        matches!(e, ImportError::StepEnded { last_successful_time: Some(t), .. } if t == 0.5),
        "{e}"
    );
    let text = e.to_string();
    assert!(
        text.starts_with(
            "fmi3DoStep of a3 from t = 0.25 (h = 0.25) requested the end of the simulation \
             (terminateSimulation) (last successful time 0.5); the co-simulation stopped there."
        ) && text.contains("reached terminate_at = 0.5"),
        "{text}"
    );
    // Early return at 0.4, which this importer did not allow.
    let mut a = mock3(dir.path(), Some(("early_at", 0.4)));
    a.do_step(0.0, 0.25).unwrap();
    let text = a.do_step(0.25, 0.25).unwrap_err().to_string();
    assert!(
        text.contains("returned early (earlyReturn), which this importer does not allow (last successful time 0.4)"),
        "{text}"
    );
    // Discard: the last successful time comes with the step's own out-argument.
    let mut a = mock3(dir.path(), Some(("discard_at", 0.3)));
    a.do_step(0.0, 0.25).unwrap();
    let e = a.do_step(0.25, 0.25).unwrap_err();
    assert!(
        matches!(&e, ImportError::Discard { function: "fmi3DoStep", last_successful_time: Some(t), .. } if *t == 0.25),
        "{e}"
    );
    assert!(e.to_string().contains("returned fmi3Discard"), "{e}");
    // After a discard no call reaches the FMU.
    assert!(a
        .get_real("y")
        .unwrap_err()
        .to_string()
        .contains("error state"));
}
