//! A co-simulation written as an SSP 1.0 archive (System Structure and Parameterization):
//! `SystemStructure.ssd` and each FMU under `resources/`.
//!
//! The SSD declares, per component, the connectors the connections use (their kind
//! from the FMU's causality, their type from its model description) and one connector
//! of kind `parameter` per parameter binding, with the bound values inline as an SSV
//! parameter set (`ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues`).
//! Only the variables the system uses are declared: importers (fmpy's SSP runner among
//! them) need every declared input connector to be connected. No units are written
//! (the SSD would have to restate each unit's base units, which `modelDescription.xml`
//! holds and the importer reads there).

use crate::error::CosimError;
use crate::master::VarRef;
use crate::model_description::{Causality, ModelDescription, VarType};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use twolink_fmi_schema::escape_xml as escape;

const SSD: &str = "http://ssp-standard.org/SSP1/SystemStructureDescription";
const SSC: &str = "http://ssp-standard.org/SSP1/SystemStructureCommon";
const SSV: &str = "http://ssp-standard.org/SSP1/SystemStructureParameterValues";

/// One FMU of the system.
#[derive(Debug, Clone)]
pub struct Component {
    /// The element name (instance name), e.g. `plant`.
    pub name: String,
    pub fmu: PathBuf,
    /// Parameter bindings `(variable, value as text)`.
    pub parameters: Vec<(String, String)>,
}

/// What an SSD connector needs to know of its variable.
struct Connector {
    name: String,
    kind: &'static str,
    var_type: VarType,
}

fn type_element(t: VarType) -> Result<&'static str, String> {
    match t {
        VarType::Real => Ok("ssc:Real"),
        VarType::Integer => Ok("ssc:Integer"),
        VarType::Boolean => Ok("ssc:Boolean"),
        VarType::String => Ok("ssc:String"),
        other => Err(format!("{} variables are not supported", other.as_str())),
    }
}

fn experiment_error(what: String) -> CosimError {
    CosimError::Experiment { what }
}

/// The connectors of `component`: the ends of connections it takes part in, then its
/// bound parameters.
fn connectors(
    component: &Component,
    md: &ModelDescription,
    connections: &[(VarRef, VarRef)],
) -> Result<Vec<Connector>, CosimError> {
    let mut list: Vec<Connector> = Vec::new();
    let mut add = |name: &str, wanted: Option<Causality>| -> Result<(), CosimError> {
        let var = md
            .variable(name)
            .ok_or_else(|| CosimError::UnknownVariable {
                instance: component.name.clone(),
                name: name.to_string(),
            })?;
        let kind = match (wanted, var.causality) {
            (Some(Causality::Output), Causality::Output) => "output",
            (Some(Causality::Input), Causality::Input) => "input",
            (None, Causality::Parameter) => "parameter",
            (None, Causality::Input) => "input",
            (Some(w), found) => {
                return Err(experiment_error(format!(
                    "{}.{name} has causality {}; a connection needs an {} there",
                    component.name,
                    found.as_str(),
                    w.as_str()
                )))
            }
            (None, found) => {
                return Err(experiment_error(format!(
                    "{}.{name} has causality {}; only parameters and inputs can be bound",
                    component.name,
                    found.as_str()
                )))
            }
        };
        type_element(var.var_type)
            .map_err(|e| experiment_error(format!("{}.{name}: {e}", component.name)))?;
        if !list.iter().any(|c| c.name == name) {
            list.push(Connector {
                name: name.to_string(),
                kind,
                var_type: var.var_type,
            });
        }
        Ok(())
    };
    for (from, to) in connections {
        if from.instance == component.name {
            add(&from.variable, Some(Causality::Output))?;
        }
        if to.instance == component.name {
            add(&to.variable, Some(Causality::Input))?;
        }
    }
    for (name, _) in &component.parameters {
        add(name, None)?;
    }
    Ok(list)
}

/// The `SystemStructure.ssd` text.
pub fn system_structure(
    system: &str,
    components: &[(Component, ModelDescription)],
    connections: &[(VarRef, VarRef)],
    stop_time: f64,
) -> Result<String, CosimError> {
    for (from, to) in connections {
        for end in [from, to] {
            if !components.iter().any(|(c, _)| c.name == end.instance) {
                return Err(experiment_error(format!(
                    "connection end {end} names no component"
                )));
            }
        }
    }
    let mut x = String::new();
    let w = &mut x;
    // `write!` into a String cannot fail.
    let _ = writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        w,
        r#"<ssd:SystemStructureDescription xmlns:ssd="{SSD}" xmlns:ssc="{SSC}" xmlns:ssv="{SSV}" version="1.0" name="{}" generationTool="twolink {}">"#,
        escape(system),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(w, r#"  <ssd:System name="{}">"#, escape(system));
    let _ = writeln!(w, "    <ssd:Elements>");
    for (component, md) in components {
        let file = resource_name(component, md);
        let _ = writeln!(
            w,
            r#"      <ssd:Component name="{}" type="application/x-fmu-sharedlibrary" source="resources/{}">"#,
            escape(&component.name),
            escape(&file)
        );
        let list = connectors(component, md, connections)?;
        if !list.is_empty() {
            let _ = writeln!(w, "        <ssd:Connectors>");
            for c in &list {
                let ty = type_element(c.var_type).unwrap_or("ssc:Real");
                let _ = writeln!(
                    w,
                    r#"          <ssd:Connector name="{}" kind="{}"><{ty}/></ssd:Connector>"#,
                    escape(&c.name),
                    c.kind
                );
            }
            let _ = writeln!(w, "        </ssd:Connectors>");
        }
        if !component.parameters.is_empty() {
            let _ = writeln!(w, "        <ssd:ParameterBindings>");
            let _ = writeln!(w, "          <ssd:ParameterBinding>");
            let _ = writeln!(w, "            <ssd:ParameterValues>");
            let _ = writeln!(
                w,
                r#"              <ssv:ParameterSet version="1.0" name="{}">"#,
                escape(&component.name)
            );
            let _ = writeln!(w, "                <ssv:Parameters>");
            for (name, value) in &component.parameters {
                let t = list
                    .iter()
                    .find(|c| &c.name == name)
                    .map_or(VarType::Real, |c| c.var_type);
                let element = type_element(t)
                    .unwrap_or("ssc:Real")
                    .replace("ssc:", "ssv:");
                let _ = writeln!(
                    w,
                    r#"                  <ssv:Parameter name="{}"><{element} value="{}"/></ssv:Parameter>"#,
                    escape(name),
                    escape(value.trim())
                );
            }
            let _ = writeln!(w, "                </ssv:Parameters>");
            let _ = writeln!(w, "              </ssv:ParameterSet>");
            let _ = writeln!(w, "            </ssd:ParameterValues>");
            let _ = writeln!(w, "          </ssd:ParameterBinding>");
            let _ = writeln!(w, "        </ssd:ParameterBindings>");
        }
        let _ = writeln!(w, "      </ssd:Component>");
    }
    let _ = writeln!(w, "    </ssd:Elements>");
    if !connections.is_empty() {
        let _ = writeln!(w, "    <ssd:Connections>");
        for (from, to) in connections {
            let _ = writeln!(
                w,
                r#"      <ssd:Connection startElement="{}" startConnector="{}" endElement="{}" endConnector="{}"/>"#,
                escape(&from.instance),
                escape(&from.variable),
                escape(&to.instance),
                escape(&to.variable)
            );
        }
        let _ = writeln!(w, "    </ssd:Connections>");
    }
    let _ = writeln!(w, "  </ssd:System>");
    let _ = writeln!(
        w,
        r#"  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop_time:?}"/>"#
    );
    let _ = writeln!(w, "</ssd:SystemStructureDescription>");
    Ok(x)
}

/// The FMU's file name inside `resources/`: its model identifier, made unique by the
/// component name when two components share one.
fn resource_name(component: &Component, md: &ModelDescription) -> String {
    format!("{}_{}.fmu", component.name, md.model_identifier)
}

/// Write the archive: `SystemStructure.ssd` and every component's FMU.
pub fn write_ssp(
    out: &Path,
    system: &str,
    components: &[Component],
    connections: &[(VarRef, VarRef)],
    stop_time: f64,
) -> Result<(), CosimError> {
    let mut described = Vec::new();
    for c in components {
        // From the archive alone: nothing is unpacked to describe a component.
        let md = crate::read_model_description(&c.fmu)?;
        described.push((c.clone(), md));
    }
    let ssd = system_structure(system, &described, connections, stop_time)?;
    let write = |e: std::io::Error| CosimError::Write {
        path: out.display().to_string(),
        source: e,
    };
    let zip_err = |e: zip::result::ZipError| CosimError::Write {
        path: out.display().to_string(),
        source: std::io::Error::other(e),
    };
    // The output rule (temporary file renamed on success): no partial archive is left.
    let mut file = twolink_files::OutputFile::create(out).map_err(crate::csv::file_error)?;
    {
        let mut zip = zip::ZipWriter::new(&mut file);
        let options = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated);
        zip.start_file("SystemStructure.ssd", options)
            .map_err(zip_err)?;
        zip.write_all(ssd.as_bytes()).map_err(write)?;
        for (c, md) in &described {
            let mut fmu = twolink_files::open_regular(&c.fmu).map_err(crate::csv::file_error)?;
            // FMUs are zip archives already: stored, not compressed again, and copied as
            // a stream (an archive is not held in memory).
            let stored = zip::write::SimpleFileOptions::default()
                .compression_method(zip::CompressionMethod::Stored);
            zip.start_file(format!("resources/{}", resource_name(c, md)), stored)
                .map_err(zip_err)?;
            let mut buffer = vec![0u8; 1 << 16];
            loop {
                let n = std::io::Read::read(&mut fmu, &mut buffer).map_err(|e| CosimError::Io {
                    path: c.fmu.display().to_string(),
                    source: e,
                })?;
                if n == 0 {
                    break;
                }
                zip.write_all(&buffer[..n]).map_err(write)?;
            }
        }
        zip.finish().map_err(zip_err)?;
    }
    file.commit().map_err(crate::csv::file_error)?;
    Ok(())
}
