//! A co-simulation written as an SSP 1.0 archive (System Structure and Parameterization):
//! `SystemStructure.ssd` and each FMU under `resources/`.
//!
//! The SSD declares, per component, the connectors the connections use (their kind
//! from the FMU's causality, their type from its model description) and one connector
//! of kind `parameter` per bound parameter, with the bound values inline as an SSV
//! parameter set (`ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues`).
//! The SSD schema's own words: a binding parametrises "the FMU's parameters and start
//! values of other variables", matched by the FMU's variable names. So a bound input
//! (a controller's reference) is a binding only, never an input connector: every runner
//! feeds each input connector from its connection (fmpy's gives an unconnected one the
//! value of another connection), which would override the binding.
//!
//! Everything is checked before the archive is written, as `twolink simulate` checks it:
//! each connection as the master's ([`check_connection`]: outputs to inputs, Real only),
//! each bound value against its variable's declared type and range
//! ([`Value::parse_for`]: no NaN for a Real, no `1.5` for an Integer, no `maybe` for a
//! Boolean), the stop time finite and positive. Booleans are written `true`/`false` and
//! infinities `INF`/`-INF` (SSV's xs:boolean and xs:double). Only the variables the
//! system uses are declared: importers (fmpy's SSP runner among them) need every
//! declared input connector to be connected. No units are written (the SSD would have
//! to restate each unit's base units, which `modelDescription.xml` holds and the
//! importer reads there). The FMUs are read as archives, never loaded: writing the
//! system runs none of their code (a PythonFMU plant needs no Python here).

use crate::error::CosimError;
use crate::master::{check_connection, element_connections, VarRef};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use twolink_fmi_import::model_description::{Causality, ModelDescription, VarType};
use twolink_fmi_import::ImportError;
use twolink_fmi_import::{read_model_description, Value};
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
/// bound parameters (a bound input that no connection drives gets none: see the module
/// docs).
fn connectors(
    component: &Component,
    md: &ModelDescription,
    connections: &[(VarRef, VarRef)],
) -> Vec<Connector> {
    let mut list: Vec<Connector> = Vec::new();
    let mut add = |name: &str, kind: &'static str| {
        if let Some(var) = md.variable(name) {
            if !list.iter().any(|c| c.name == name) {
                list.push(Connector {
                    name: name.to_string(),
                    kind,
                    var_type: var.var_type,
                });
            }
        }
    };
    for (from, to) in connections {
        if from.instance == component.name {
            add(&from.variable, "output");
        }
        if to.instance == component.name {
            add(&to.variable, "input");
        }
    }
    for (name, _) in &component.parameters {
        if md
            .variable(name)
            .is_some_and(|v| v.causality == Causality::Parameter)
        {
            add(name, "parameter");
        }
    }
    list
}

/// Each binding of `component`: a parameter or input of the FMU, its value as SSV
/// writes it (checked against the variable's declared type and range).
fn bindings(
    component: &Component,
    md: &ModelDescription,
) -> Result<Vec<(String, VarType, String)>, CosimError> {
    component
        .parameters
        .iter()
        .map(|(name, text)| {
            let var = md.lookup(&component.name, name)?;
            if !matches!(var.causality, Causality::Parameter | Causality::Input) {
                return Err(experiment_error(format!(
                    "{}.{name} has causality {}; only parameters and inputs can be bound",
                    component.name,
                    var.causality.as_str()
                )));
            }
            type_element(var.var_type)
                .map_err(|e| experiment_error(format!("{}.{name}: {e}", component.name)))?;
            let value = Value::parse_for(var, text).map_err(|reason| ImportError::BadValue {
                instance: component.name.clone(),
                name: name.clone(),
                value: text.clone(),
                reason,
            })?;
            let written = match value {
                Value::Real(v) if v == f64::INFINITY => "INF".to_string(),
                Value::Real(v) if v == f64::NEG_INFINITY => "-INF".to_string(),
                Value::Boolean(b) => b.to_string(),
                Value::String(s) => s,
                Value::Real(_) | Value::Integer(_) => text.trim().to_string(),
            };
            Ok((name.clone(), var.var_type, written))
        })
        .collect()
}

/// The `SystemStructure.ssd` text.
pub fn system_structure(
    system: &str,
    components: &[(Component, ModelDescription)],
    connections: &[(VarRef, VarRef)],
    stop_time: f64,
) -> Result<String, CosimError> {
    if !(stop_time.is_finite() && stop_time > 0.0) {
        return Err(experiment_error(format!(
            "stop time {stop_time} s: the DefaultExperiment needs a finite time after the \
             start at 0 s"
        )));
    }
    let descriptions: Vec<(&str, &ModelDescription)> = components
        .iter()
        .map(|(c, md)| (c.name.as_str(), md))
        .collect();
    // SSP 1.0 has no arrays: an FMI 3.0 array's connectors are its elements.
    let connections = &element_connections(&descriptions, connections)?;
    for (from, to) in connections {
        check_connection(&descriptions, from, to)?;
    }
    let bound: Vec<Vec<(String, VarType, String)>> = components
        .iter()
        .map(|(c, md)| bindings(c, md))
        .collect::<Result<_, _>>()?;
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
    for ((component, md), bound) in components.iter().zip(&bound) {
        let file = resource_name(component, md);
        let _ = writeln!(
            w,
            r#"      <ssd:Component name="{}" type="application/x-fmu-sharedlibrary" source="resources/{}">"#,
            escape(&component.name),
            escape(&file)
        );
        let list = connectors(component, md, connections);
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
        if !bound.is_empty() {
            let _ = writeln!(w, "        <ssd:ParameterBindings>");
            let _ = writeln!(w, "          <ssd:ParameterBinding>");
            let _ = writeln!(w, "            <ssd:ParameterValues>");
            let _ = writeln!(
                w,
                r#"              <ssv:ParameterSet version="1.0" name="{}">"#,
                escape(&component.name)
            );
            let _ = writeln!(w, "                <ssv:Parameters>");
            for (name, var_type, value) in bound {
                let element = type_element(*var_type)
                    .unwrap_or("ssc:Real")
                    .replace("ssc:", "ssv:");
                let _ = writeln!(
                    w,
                    r#"                  <ssv:Parameter name="{}"><{element} value="{}"/></ssv:Parameter>"#,
                    escape(name),
                    escape(value)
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
        described.push((c.clone(), read_model_description(&c.fmu)?));
    }
    let ssd = system_structure(system, &described, connections, stop_time)?;
    let write = |e: std::io::Error| -> CosimError {
        ImportError::Write {
            path: out.display().to_string(),
            source: e,
        }
        .into()
    };
    let zip_err = |e: zip::result::ZipError| write(std::io::Error::other(e));
    // The output rule (temporary file renamed on success): no partial archive is left.
    let mut file = twolink_files::OutputFile::create(out).map_err(CosimError::from)?;
    {
        let mut zip = zip::ZipWriter::new(&mut file);
        let options = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated);
        zip.start_file("SystemStructure.ssd", options)
            .map_err(zip_err)?;
        zip.write_all(ssd.as_bytes()).map_err(write)?;
        for (c, md) in &described {
            let mut fmu = twolink_files::open_regular(&c.fmu).map_err(CosimError::from)?;
            // FMUs are zip archives already: stored, not compressed again, and copied as
            // a stream (an archive is not held in memory).
            let stored = zip::write::SimpleFileOptions::default()
                .compression_method(zip::CompressionMethod::Stored);
            zip.start_file(format!("resources/{}", resource_name(c, md)), stored)
                .map_err(zip_err)?;
            let mut buffer = vec![0u8; 1 << 16];
            loop {
                let n = std::io::Read::read(&mut fmu, &mut buffer).map_err(|e| {
                    CosimError::from(ImportError::Io {
                        path: c.fmu.display().to_string(),
                        source: e,
                    })
                })?;
                if n == 0 {
                    break;
                }
                zip.write_all(&buffer[..n]).map_err(write)?;
            }
        }
        zip.finish().map_err(zip_err)?;
    }
    file.commit().map_err(CosimError::from)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn md(vars: &[(&str, &str, &str, &str)]) -> ModelDescription {
        let mut xml = String::from(
            r#"<fmiModelDescription fmiVersion="2.0" modelName="m" guid="g"><CoSimulation modelIdentifier="m"/><ModelVariables>"#,
        );
        for (i, (name, causality, ty, extra)) in vars.iter().enumerate() {
            xml.push_str(&format!(
                r#"<ScalarVariable name="{name}" valueReference="{i}" causality="{causality}"><{ty} {extra}/></ScalarVariable>"#
            ));
        }
        xml.push_str("</ModelVariables></fmiModelDescription>");
        ModelDescription::parse(&xml, "m").unwrap()
    }

    fn system(
        parameters: &[(&str, &str)],
        connections: &[(&str, &str)],
        stop: f64,
    ) -> Result<String, CosimError> {
        let plant = md(&[
            ("u", "input", "Real", ""),
            ("y", "output", "Real", ""),
            ("k", "parameter", "Real", r#"start="1" min="0""#),
            ("mode", "output", "Integer", ""),
        ]);
        let controller = md(&[
            ("y_meas", "input", "Real", ""),
            ("y_ref", "input", "Real", r#"start="0""#),
            ("u", "output", "Real", ""),
            ("Np", "parameter", "Integer", r#"start="10" min="1""#),
            ("preview", "parameter", "Boolean", r#"start="true""#),
            ("mode_in", "input", "Real", ""),
        ]);
        let component = |name: &str| Component {
            name: name.into(),
            fmu: PathBuf::from(format!("{name}.fmu")),
            parameters: parameters
                .iter()
                .filter_map(|(k, v)| {
                    let (instance, var) = k.split_once('.')?;
                    (instance == name).then(|| (var.to_string(), v.to_string()))
                })
                .collect(),
        };
        let links: Vec<(VarRef, VarRef)> = connections
            .iter()
            .map(|(a, b)| (VarRef::parse(a).unwrap(), VarRef::parse(b).unwrap()))
            .collect();
        system_structure(
            "s",
            &[(component("plant"), plant), (component("mpc"), controller)],
            &links,
            stop,
        )
    }

    const LOOP: &[(&str, &str)] = &[("plant.y", "mpc.y_meas"), ("mpc.u", "plant.u")];

    #[test]
    fn a_bound_input_is_a_binding_not_an_input_connector() {
        let ssd = system(
            &[
                ("mpc.y_ref", "1.5"),
                ("mpc.preview", "0"),
                ("plant.k", "inf"),
            ],
            LOOP,
            10.0,
        )
        .unwrap();
        assert!(!ssd.contains(r#"<ssd:Connector name="y_ref""#), "{ssd}");
        assert!(ssd.contains(r#"<ssv:Parameter name="y_ref"><ssv:Real value="1.5"/>"#));
        // Booleans and infinities as SSV writes them.
        assert!(ssd.contains(r#"<ssv:Parameter name="preview"><ssv:Boolean value="false"/>"#));
        assert!(ssd.contains(r#"<ssv:Parameter name="k"><ssv:Real value="INF"/>"#));
        assert!(ssd.contains(r#"<ssd:Connector name="k" kind="parameter"><ssc:Real/>"#));
        assert!(ssd.contains(r#"stopTime="10.0""#));
    }

    #[test]
    fn values_types_connections_and_times_are_checked_as_the_master_checks_them() {
        let refused = |parameters: &[(&str, &str)], connections: &[(&str, &str)], stop: f64| {
            system(parameters, connections, stop)
                .unwrap_err()
                .to_string()
        };
        let e = refused(&[("mpc.y_ref", "nan")], LOOP, 10.0);
        assert!(e.contains("mpc.y_ref = \"nan\": NaN"), "{e}");
        let e = refused(&[("mpc.Np", "1.5")], LOOP, 10.0);
        assert!(
            e.contains("mpc.Np = \"1.5\": the variable is an Integer"),
            "{e}"
        );
        let e = refused(&[("mpc.Np", "0")], LOOP, 10.0);
        assert!(e.contains("below the variable's declared min 1"), "{e}");
        let e = refused(&[("mpc.preview", "maybe")], LOOP, 10.0);
        assert!(e.contains("expected true or false"), "{e}");
        let e = refused(&[("mpc.u", "1")], LOOP, 10.0);
        assert!(e.contains("only parameters and inputs can be bound"), "{e}");
        let e = refused(&[("mpc.nope", "1")], LOOP, 10.0);
        assert!(e.contains("mpc has no variable named `nope`"), "{e}");
        let e = refused(&[], &[("plant.mode", "mpc.mode_in"), LOOP[1]], 10.0);
        assert!(
            e.contains("plant.mode is an Integer variable; only Real variables can be connected"),
            "{e}"
        );
        let e = refused(&[], LOOP, f64::INFINITY);
        assert!(e.contains("stop time inf s"), "{e}");
    }
}
