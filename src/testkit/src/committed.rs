//! Files committed beside the code that generates them (each FMU's
//! `modelDescription.xml` under `modelDescription/`): a test checks that the committed
//! copy is the generated one, and rewrites it when `TWOLINK_UPDATE_MODEL_DESCRIPTION=1`.

/// Panic unless the file at `path` holds `generated`; with
/// `TWOLINK_UPDATE_MODEL_DESCRIPTION=1` write it first (creating its folder). `package`
/// names the crate whose test rewrites it, for the message.
pub fn assert_current(path: &str, generated: &str, package: &str) {
    if std::env::var_os("TWOLINK_UPDATE_MODEL_DESCRIPTION").is_some_and(|v| v == "1") {
        if let Some(dir) = std::path::Path::new(path).parent() {
            std::fs::create_dir_all(dir).unwrap();
        }
        std::fs::write(path, generated).unwrap();
    }
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        committed == generated,
        "{path} is stale: run `TWOLINK_UPDATE_MODEL_DESCRIPTION=1 cargo test --release -p \
         {package} --test model_description` and commit the result"
    );
}
