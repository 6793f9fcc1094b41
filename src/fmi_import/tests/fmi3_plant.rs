//! The importer on the FMI 3.0 plant `twolink package` writes (`target/fmu/fmi3/`): it
//! reads the arrays as named elements, loads the binary from `binaries/x86_64-linux/`
//! (the FMI 3.0 platform tuple), and under the same torques steps exactly as the FMI 2.0
//! plant (the same arm behind both versions' functions): every angle and rate equal bit
//! for bit at every communication point.
//!
//! Needs `target/fmu/twolink_plant.fmu` and `target/fmu/fmi3/twolink_plant.fmu`
//! (`cargo run --release -- package` makes them).

use std::path::PathBuf;
use twolink_fmi_import::model_description::{Causality, FmiVersion, VarType};
use twolink_fmi_import::{Fmu, ImportError, Instance};

fn packaged(relative: &str) -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target"));
    let path = target.join("fmu").join(relative);
    assert!(
        path.exists(),
        "{} is missing: run `cargo run --release -- package` first",
        path.display()
    );
    path
}

fn plants() -> (Fmu, Fmu) {
    (
        Fmu::load(&packaged("twolink_plant.fmu")).unwrap(),
        Fmu::load(&packaged("fmi3/twolink_plant.fmu")).unwrap(),
    )
}

fn initialised(fmu: &Fmu, name: &str) -> Instance {
    let mut p = fmu.instantiate(name, true).unwrap();
    p.enter_initialization(0.0, Some(10.0), None).unwrap();
    p.exit_initialization().unwrap();
    p
}

#[test]
fn the_fmi3_description_reads_as_named_array_elements() {
    let (two, three) = plants();
    let md = three.model_description();
    assert_eq!(md.fmi, FmiVersion::Fmi3);
    assert_eq!(md.fmi_version, "3.0");
    assert_eq!(md.model_identifier, "twolink_plant");
    assert!(md.can_get_and_set_fmu_state);
    let shapes: Vec<(&str, Vec<usize>)> = md
        .arrays
        .iter()
        .map(|a| (a.name.as_str(), a.dimensions.clone()))
        .collect();
    for array in ["tau", "q", "dq", "der(q)", "der(dq)"] {
        assert!(shapes.contains(&(array, vec![2])), "{array}: {shapes:?}");
    }
    let outputs: Vec<&str> = md
        .with_causality(Causality::Output)
        .map(|v| v.name.as_str())
        .collect();
    assert_eq!(
        outputs,
        ["q[1]", "q[2]", "dq[1]", "dq[2]", "x_tip", "y_tip"]
    );
    let inputs: Vec<&str> = md
        .with_causality(Causality::Input)
        .map(|v| v.name.as_str())
        .collect();
    assert_eq!(inputs, ["tau[1]", "tau[2]"]);
    assert_eq!(
        md.variable("time").unwrap().causality,
        Causality::Independent
    );
    assert_eq!(
        md.variable("integrator").unwrap().var_type,
        VarType::Integer
    );
    // The FMI 2.0 plant's variables have the same defaults, element by element.
    for (flat, element) in [("q1_0", "q1_0"), ("tau1", "tau[1]"), ("m2", "m2")] {
        let a = two.model_description().variable(flat).unwrap();
        let b = md.variable(element).unwrap();
        assert_eq!(
            a.start.as_deref().map(|s| s.parse::<f64>().unwrap()),
            b.start.as_deref().map(|s| s.parse::<f64>().unwrap()),
            "{flat}"
        );
        assert_eq!(a.unit, b.unit, "{flat}");
    }
    // Neither output feeds through (ModelStructure lists no input dependency).
    assert!(md.variables.iter().all(|v| !v.direct_feedthrough));
}

#[test]
fn the_fmi3_plant_steps_as_the_fmi2_plant_bit_for_bit() {
    let (two, three) = plants();
    let mut p2 = initialised(&two, "p2");
    let mut p3 = initialised(&three, "p3");
    let md2 = two.model_description().clone();
    let md3 = three.model_description().clone();
    let refs = |md: &twolink_fmi_import::ModelDescription, names: &[&str]| {
        names
            .iter()
            .map(|n| md.variable(n).unwrap().scalar_ref())
            .collect::<Vec<_>>()
    };
    let (in2, in3) = (
        refs(&md2, &["tau1", "tau2"]),
        refs(&md3, &["tau[1]", "tau[2]"]),
    );
    let out2 = refs(&md2, &["q1", "q2", "dq1", "dq2", "x_tip", "y_tip"]);
    // Read in another order than declared: elements are picked out of their arrays.
    let out3 = refs(&md3, &["q[1]", "q[2]", "dq[1]", "dq[2]", "x_tip", "y_tip"]);
    let h = 0.01;
    let (mut y2, mut y3) = ([0.0; 6], [0.0; 6]);
    let mut moved = 0.0f64;
    for k in 0..200 {
        // A torque that changes every step, so a stale element would show.
        let t = k as f64 * h;
        let tau = [
            1300.0 + 400.0 * (3.0 * t).sin(),
            1100.0 + 300.0 * (5.0 * t).cos(),
        ];
        p2.set_reals(&in2, &tau).unwrap();
        p3.set_reals(&in3, &tau).unwrap();
        p2.do_step(t, h).unwrap();
        p3.do_step(t, h).unwrap();
        p2.get_reals(&out2, &mut y2).unwrap();
        p3.get_reals(&out3, &mut y3).unwrap();
        assert_eq!(y2, y3, "t = {}", t + h);
        moved = moved.max((y3[1] - 1.2707963267948965).abs());
    }
    // Not a trivial run: joint 2 swings by more than 0.1 rad.
    assert!(moved > 0.1, "{moved}");
    assert_eq!(p3.get_real("q[2]").unwrap(), y3[1]);
    assert_eq!(p3.get_integer("integrator").unwrap(), 1);
    p2.terminate().unwrap();
    p3.terminate().unwrap();
}

#[test]
fn one_element_set_alone_keeps_the_other_at_its_start() {
    // fmi3SetFloat64 sets the whole array `tau`; setting `tau[2]` alone passes tau[1]'s
    // start value (0) with it, as the FMI 2.0 plant keeps tau1 at its start.
    let (two, three) = plants();
    let mut p2 = initialised(&two, "p2");
    let mut p3 = initialised(&three, "p3");
    p2.set_real("tau2", 900.0).unwrap();
    p3.set_real("tau[2]", 900.0).unwrap();
    for k in 0..20 {
        p2.do_step(k as f64 * 0.05, 0.05).unwrap();
        p3.do_step(k as f64 * 0.05, 0.05).unwrap();
    }
    for (a, b) in [("q1", "q[1]"), ("q2", "q[2]"), ("dq1", "dq[1]")] {
        assert_eq!(p2.get_real(a).unwrap(), p3.get_real(b).unwrap(), "{b}");
    }
}

#[test]
fn fmi3_calls_are_traced_and_misuse_is_named() {
    let (_, three) = plants();
    let mut p = three.instantiate("p3", true).unwrap();
    // A whole array is not a scalar: the error names its elements.
    let e = p.set_real("tau", 1.0).unwrap_err().to_string();
    assert!(
        e.contains("p3.tau: an array of 2 Float64; name its elements, tau[1] … tau[2]"),
        "{e}"
    );
    let e = p.set_from_str("q[1]", "1").unwrap_err().to_string();
    assert!(e.contains("causality output"), "{e}");
    p.trace_calls(true);
    p.set_real("m2", 140.0).unwrap();
    p.enter_initialization(0.0, None, None).unwrap();
    p.exit_initialization().unwrap();
    p.do_step(0.0, 0.01).unwrap();
    let trace: Vec<String> = p.traced_calls().iter().map(|c| c.to_string()).collect();
    assert_eq!(
        trace,
        [
            "fmi3SetFloat64(vr=[11], value=[140.0]) -> fmi3OK",
            "fmi3EnterInitializationMode(tolerance=None, startTime=0.0, stopTime=None) -> fmi3OK",
            "fmi3ExitInitializationMode() -> fmi3OK",
            "fmi3DoStep(currentCommunicationPoint=0.0, communicationStepSize=0.01, noSetFMUStatePriorToCurrentPoint=true) -> fmi3OK",
        ]
    );
    // A fixed parameter after initialisation: the FMU refuses, the error says so with
    // the FMU's reason, in FMI 3.0 words.
    let e = p.set_real("m1", 60.0).unwrap_err();
    assert!(
        matches!(
            e,
            ImportError::Call {
                function: "fmi3SetFloat64",
                ..
            }
        ),
        "{e}"
    );
    let text = e.to_string();
    assert!(
        text.starts_with("fmi3SetFloat64 of p3 returned fmi3Error"),
        "{text}"
    );
    assert!(text.contains("m1"), "{text}");
    // The instance is in an error state now: no further call reaches the FMU.
    let e = p.do_step(0.01, 0.01).unwrap_err().to_string();
    assert!(e.contains("error state"), "{e}");
}
