//! The committed `modelDescription/twolink_mpc.xml` is the one the code generates, and
//! every entry of the table is reachable through the FMU's accessors as the XML
//! declares it.

use twolink_fmi2::{model_description_xml, Causality, ModelInfo, VarKind, Variable};
use twolink_mpc::vr;
use twolink_testkit::fmu_host::{take_messages, text as text_of, Instance, ERROR, OK};

#[test]
fn the_variable_table_follows_the_fmi_rules() {
    twolink_mpc::arm_info().check().unwrap();
}

/// The committed copy records the release (`twolink 0.1.0`), not the commit it was
/// written from; `TWOLINK_UPDATE_MODEL_DESCRIPTION=1` rewrites it.
#[test]
fn committed_model_description_is_current() {
    let info = ModelInfo {
        generation_tool: twolink_version::GENERATION_TOOL_RELEASE,
        ..*twolink_mpc::arm_info()
    };
    let generated = model_description_xml(&info);
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../modelDescription/twolink_mpc.xml"
    );
    twolink_testkit::committed::assert_current(path, &generated, "twolink-mpc-fmu");
}

/// The FMI 3.0 description, generated from the same table: committed beside the FMI 2.0
/// one under `modelDescription/fmi3/` (rewritten with the same variable).
#[test]
fn committed_fmi3_model_description_is_current() {
    let info: &'static ModelInfo = Box::leak(Box::new(ModelInfo {
        generation_tool: twolink_version::GENERATION_TOOL_RELEASE,
        ..*twolink_mpc::arm_info()
    }));
    let generated = twolink_fmi2::fmi3::model_description::model_description_xml(info).unwrap();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../modelDescription/fmi3/twolink_mpc.xml"
    );
    twolink_testkit::committed::assert_current(path, &generated, "twolink-mpc-fmu");
}

/// The `ScalarVariable` element of `v` in `xml`.
fn element<'a>(xml: &'a str, v: &Variable) -> &'a str {
    let declared = format!(r#"name="{}" valueReference="{}""#, v.name, v.vr);
    let at = xml
        .find(&declared)
        .unwrap_or_else(|| panic!("{declared} is not in the XML"));
    &xml[at..at + xml[at..].find('>').unwrap()]
}

#[test]
fn every_table_entry_round_trips_through_the_fmu_and_the_xml() {
    let info = twolink_mpc::arm_info();
    let xml = model_description_xml(info);
    let resources = format!("file://{}/resources", env!("CARGO_MANIFEST_DIR"));
    let fmu = Instance::new(info, "round trip", Some(&resources));
    assert_eq!(fmu.setup(0.0), OK);
    assert_eq!(fmu.enter(), OK);
    for v in info.variables {
        assert!(
            element(&xml, v).contains(&format!(r#"causality="{}""#, v.causality.as_str())),
            "{}",
            v.name
        );
        // A value no other variable holds (from the value reference), so that two
        // variables sharing storage would show; within every declared range. Outputs
        // are read only (setting one is an error that ends the instance: last, below).
        let settable = v.causality != Causality::Output;
        let distinct = f64::from(v.vr) + 0.25;
        match v.kind {
            VarKind::Real { start, .. } => {
                let (s, got) = fmu.get_real(v.vr);
                assert_eq!(s, OK, "{}", v.name);
                if let Some(start) = start {
                    assert_eq!(got.to_bits(), start.to_bits(), "{}", v.name);
                }
                if settable {
                    assert_eq!(fmu.set_real(v.vr, distinct), OK, "{}", v.name);
                    assert_eq!(fmu.get_real(v.vr), (OK, distinct), "{}", v.name);
                }
            }
            VarKind::Integer { start, .. } => {
                let (s, got) = fmu.get_integer(v.vr);
                assert_eq!(s, OK, "{}", v.name);
                if let Some(start) = start {
                    assert_eq!(got, start, "{}", v.name);
                }
                let distinct = v.vr as i32 + 7;
                if settable {
                    assert_eq!(fmu.set_integer(v.vr, distinct), OK, "{}", v.name);
                    assert_eq!(fmu.get_integer(v.vr), (OK, distinct), "{}", v.name);
                }
            }
            VarKind::Boolean { start } => {
                let start = start.unwrap();
                assert_eq!(fmu.get_boolean(v.vr), (OK, start), "{}", v.name);
                assert_eq!(fmu.set_boolean(v.vr, !start), OK, "{}", v.name);
                assert_eq!(fmu.get_boolean(v.vr), (OK, !start), "{}", v.name);
            }
            VarKind::String { start } => {
                assert_eq!(
                    fmu.get_string(v.vr),
                    (OK, start.unwrap().to_string()),
                    "{}",
                    v.name
                );
                let distinct = format!("text {}", v.vr);
                assert_eq!(fmu.set_string(v.vr, &distinct), OK, "{}", v.name);
                assert_eq!(fmu.get_string(v.vr), (OK, distinct), "{}", v.name);
            }
        }
    }
    // Each variable still holds its own value once all are set.
    for v in info
        .variables
        .iter()
        .filter(|v| v.causality != Causality::Output)
    {
        if let VarKind::Real { .. } = v.kind {
            assert_eq!(
                fmu.get_real(v.vr),
                (OK, f64::from(v.vr) + 0.25),
                "{}",
                v.name
            );
        }
    }
    assert!(take_messages().is_empty());
    // The glue refuses to set an output, by the table's causality.
    assert_eq!(fmu.set_real(vr::TAU1, 1.0), ERROR);
    assert!(text_of(&take_messages()).contains("it is an output"));
    // The arm's value-reference constants name the table's variables.
    let named = [
        (vr::NP, "Np"),
        (vr::NU, "Nu"),
        (vr::TS, "Ts"),
        (vr::SLACK, "slack"),
        (vr::MODEL_PATH, "model_path"),
        (vr::Q1_MEAS, "q1_meas"),
        (vr::Q2_MEAS, "q2_meas"),
        (vr::TAU1, "tau1"),
        (vr::TAU2, "tau2"),
    ];
    for (vr, name) in named {
        let v = info.variables.iter().find(|v| v.vr == vr).unwrap();
        assert_eq!(v.name, name);
    }
}
