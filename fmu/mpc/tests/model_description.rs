//! The committed `modelDescription/twolink_mpc.xml` is the one the code generates.

use twolink_fmi2::model_description_xml;

#[test]
fn the_variable_table_follows_the_fmi_rules() {
    twolink_mpc::arm_info().check().unwrap();
}

#[test]
fn committed_model_description_is_current() {
    let generated = model_description_xml(twolink_mpc::arm_info());
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../modelDescription/twolink_mpc.xml"
    );
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        committed == generated,
        "{path} is stale: run `cargo run --release -- package --update-model-description` \
         and commit the result"
    );
}
