//! The mock FMU of the importer's and the master's tests: the integrator of
//! `csrc/mock_fmu.c` (y(t_{k+1}) = y(t_k) + h·gain·u(t_k)), which checks that every
//! communication point is exactly t0 + n·h and can be told to return fmi2Discard,
//! packaged as an FMU archive with a model description the test chooses.

use std::io::Write;
use std::path::{Path, PathBuf};

/// The mock's `modelDescription.xml` (the variables of `csrc/mock_fmu.c`).
pub const XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="mock" guid="{mock-guid}">
  <CoSimulation modelIdentifier="mock" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="t_seen" valueReference="2" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="discard_at" valueReference="3" causality="parameter" variability="fixed"><Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="steps" valueReference="4" causality="output" variability="discrete"><Integer/></ScalarVariable>
    <ScalarVariable name="gain" valueReference="5" causality="parameter" variability="fixed"><Real start="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2"/><Unknown index="3"/><Unknown index="5"/></Outputs></ModelStructure>
</fmiModelDescription>"#;

/// The same mock as FMI 3.0 (its fmi3* functions), with the parameters only its FMI 3.0
/// `fmi3DoStep` reads: `terminate_at` (terminateSimulation) and `early_at` (earlyReturn).
pub const XML3: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="mock" instantiationToken="{mock-guid}">
  <CoSimulation modelIdentifier="mock" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <Float64 name="u" valueReference="0" causality="input" start="0"/>
    <Float64 name="y" valueReference="1" causality="output"/>
    <Float64 name="t_seen" valueReference="2" causality="output"/>
    <Float64 name="discard_at" valueReference="3" causality="parameter" variability="fixed" start="1e300"/>
    <Int32 name="steps" valueReference="4" causality="output" variability="discrete"/>
    <Float64 name="gain" valueReference="5" causality="parameter" variability="fixed" start="1"/>
    <Float64 name="terminate_at" valueReference="6" causality="parameter" variability="fixed" start="1e300"/>
    <Float64 name="early_at" valueReference="7" causality="parameter" variability="fixed" start="1e300"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1" dependencies=""/>
    <Output valueReference="2" dependencies=""/>
    <Output valueReference="4" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>"#;

/// Package the mock binary as `mock.fmu` in `dir` with the given model description
/// (FMI 2.0 or 3.0: the binary is filed under both versions' platform folders).
pub fn mock_fmu(dir: &Path, xml: &str) -> PathBuf {
    let so = env!("TWOLINK_TESTKIT_MOCK_FMU_SO");
    assert!(
        !so.is_empty(),
        "twolink-testkit's build.rs could not compile csrc/mock_fmu.c (see its warning)"
    );
    let path = dir.join("mock.fmu");
    let mut zip = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
    let opts = zip::write::SimpleFileOptions::default();
    zip.start_file("modelDescription.xml", opts).unwrap();
    zip.write_all(xml.as_bytes()).unwrap();
    let binary = std::fs::read(so).unwrap();
    let platform = twolink_fmi_schema::PLATFORM;
    for path in [
        platform.binary_path("mock"),
        platform.fmi3_binary_path("mock"),
    ] {
        zip.start_file(path, opts).unwrap();
        zip.write_all(&binary).unwrap();
    }
    zip.finish().unwrap();
    path
}
