//! With the feature `mock-fmu`: compiles the mock FMU binary (`csrc/mock_fmu.c`) that
//! [`mock_fmu`](src/mock_fmu.rs) packages, so the importer's and the master's tests run
//! a whole FMU (Discard, call sequence, exact communication points) without the
//! project's FMUs. Its path reaches the crate as `TWOLINK_TESTKIT_MOCK_FMU_SO` (empty
//! when it could not be built, which the tests report).

fn main() {
    #[cfg(feature = "mock-fmu")]
    build_mock_fmu();
}

#[cfg(feature = "mock-fmu")]
fn build_mock_fmu() {
    println!("cargo:rerun-if-changed=csrc/mock_fmu.c");
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let so = out.join("mock_fmu.so");
    let target_os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    let mut built = false;
    if target_os == "linux" {
        let compiler = cc::Build::new().get_compiler();
        let status = compiler
            .to_command()
            .args(["-shared", "-fPIC", "-O1", "-o"])
            .arg(&so)
            .arg("csrc/mock_fmu.c")
            .status();
        built = matches!(status, Ok(s) if s.success());
        if !built {
            println!("cargo:warning=could not build the mock FMU for the tests ({status:?})");
        }
    }
    let path = if built {
        so.display().to_string()
    } else {
        String::new()
    };
    println!("cargo:rustc-env=TWOLINK_TESTKIT_MOCK_FMU_SO={path}");
}
