//! The committed `modelDescription/twolink_plant.xml` is the one the code generates.

use twolink_fmi2::{model_description_xml, ModelInfo};

#[test]
fn the_variable_table_follows_the_fmi_rules() {
    twolink_plant::INFO.check().unwrap();
}

/// The committed copy records the release (`twolink 0.1.0`), not the commit it was
/// written from; `TWOLINK_UPDATE_MODEL_DESCRIPTION=1` rewrites it.
#[test]
fn committed_model_description_is_current() {
    let info = ModelInfo {
        generation_tool: twolink_version::GENERATION_TOOL_RELEASE,
        ..twolink_plant::INFO
    };
    let generated = model_description_xml(&info);
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../modelDescription/twolink_plant.xml"
    );
    twolink_testkit::committed::assert_current(path, &generated, "twolink-plant-fmu");
}

/// The FMI 3.0 description, generated from the same table: committed beside the FMI 2.0
/// one under `modelDescription/fmi3/` (rewritten with the same variable).
#[test]
fn committed_fmi3_model_description_is_current() {
    static INFO: ModelInfo = ModelInfo {
        generation_tool: twolink_version::GENERATION_TOOL_RELEASE,
        ..twolink_plant::INFO
    };
    let generated = twolink_fmi2::fmi3::model_description::model_description_xml(&INFO).unwrap();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../modelDescription/fmi3/twolink_plant.xml"
    );
    twolink_testkit::committed::assert_current(path, &generated, "twolink-plant-fmu");
}
