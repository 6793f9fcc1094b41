//! The parts of an FMI 2.0 or 3.0 `modelDescription.xml` a co-simulation master needs.
//!
//! Parsed with `roxmltree` (a read-only DOM: entity decoding, comments and encodings are
//! handled by a maintained parser instead of a hand-written tokenizer). Only what the
//! master uses is kept: the model's identity (FMI version, name, GUID), the
//! co-simulation interface (`modelIdentifier`, capability flags), the default experiment
//! and each `ScalarVariable` (name → value reference, causality, variability, type, start),
//! the naming convention, and a controller's map from plant signals to its variables
//! (`VendorAnnotations`, [`ControllerSignals`]) when it has one.
//!
//! An FMI 3.0 description ([`fmi3`]) is read into the same shape: each element of an
//! array variable is a [`ScalarVariable`] of its own, named as FMI's structured naming
//! convention names array elements (`q[1]`, `q[2]`; `A[1,2]` row-major for more
//! dimensions, 1-based), with the array's value reference and its place in the array
//! ([`Element`]); `Float64` is read as Real, `Int32` as Integer. What the master cannot
//! access by name (other types, structural parameters, whole arrays) is kept apart
//! ([`ModelDescription::lookup`] says why).

mod fmi3;

use crate::error::ImportError;
use std::collections::HashMap;
pub use twolink_fmi_schema::controller_signals::{ControllerSignals, Manipulated, Measured, Roles};
pub use twolink_fmi_schema::{Causality, NamingConvention, VarType, Variability};

/// Which FMI standard a description follows (which functions its binary is called with).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FmiVersion {
    Fmi2,
    Fmi3,
}

/// Where an FMI 3.0 array element lives: `index` (0-based, row-major) in the array
/// `arrays[array]` of the description, whose value reference the element shares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Element {
    pub array: usize,
    pub index: usize,
}

/// A scalar as a master reads and sets it: a value reference and, for an element of an
/// FMI 3.0 array, its index in the array (0-based, row-major). A plain value reference
/// converts to the scalar it names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ScalarRef {
    pub value_reference: u32,
    pub index: Option<usize>,
}

impl From<u32> for ScalarRef {
    fn from(value_reference: u32) -> Self {
        ScalarRef {
            value_reference,
            index: None,
        }
    }
}

impl std::fmt::Display for ScalarRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.index {
            None => write!(f, "{}", self.value_reference),
            Some(i) => write!(f, "{}[{i}]", self.value_reference),
        }
    }
}

/// An FMI 3.0 array variable, as declared (its elements are in
/// [`ModelDescription::variables`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ArrayVariable {
    pub name: String,
    pub value_reference: u32,
    pub var_type: VarType,
    /// The size of each dimension: its `start`, or the start of the structural
    /// parameter it references.
    pub dimensions: Vec<usize>,
    /// Where its elements start in [`ModelDescription::variables`] (they follow in
    /// order).
    pub(crate) first: usize,
}

impl ArrayVariable {
    /// The number of elements.
    pub fn len(&self) -> usize {
        self.dimensions.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One scalar variable: an FMI 2.0 `ScalarVariable`, or an FMI 3.0 scalar variable or
/// one element of an array.
#[derive(Debug, Clone, PartialEq)]
pub struct ScalarVariable {
    pub name: String,
    pub value_reference: u32,
    /// For an element of an FMI 3.0 array: which array, and where in it.
    pub element: Option<Element>,
    pub causality: Causality,
    pub variability: Variability,
    pub var_type: VarType,
    /// The `start` attribute as written (typed parsing is the caller's business).
    pub start: Option<String>,
    /// The `min` and `max` attributes as written (Real, Integer, Enumeration).
    pub min: Option<String>,
    pub max: Option<String>,
    pub unit: Option<String>,
    pub description: Option<String>,
    /// For an output: whether its value at a communication point depends directly on
    /// inputs (`ModelStructure/Outputs`: no `dependencies` attribute, which the standard
    /// reads as "all inputs", or one that lists an input). `false` for other causalities.
    pub direct_feedthrough: bool,
}

impl ScalarVariable {
    /// How a master addresses this scalar.
    pub fn scalar_ref(&self) -> ScalarRef {
        ScalarRef {
            value_reference: self.value_reference,
            index: self.element.map(|e| e.index),
        }
    }
}

/// `DefaultExperiment` attributes, each optional.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DefaultExperiment {
    pub start_time: Option<f64>,
    pub stop_time: Option<f64>,
    pub tolerance: Option<f64>,
    pub step_size: Option<f64>,
}

/// What the master knows about an FMU after reading its model description.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelDescription {
    pub fmi_version: String,
    pub fmi: FmiVersion,
    pub model_name: String,
    /// The `guid` (FMI 2.0) or `instantiationToken` (FMI 3.0) passed at instantiation.
    pub guid: String,
    /// The model's `description` attribute (empty when absent).
    pub description: String,
    /// `CoSimulation/@modelIdentifier`: the shared library's base name.
    pub model_identifier: String,
    pub can_handle_variable_step: bool,
    pub can_get_and_set_fmu_state: bool,
    pub default_experiment: DefaultExperiment,
    /// `variableNamingConvention` (default flat).
    pub naming_convention: NamingConvention,
    /// In document order (this order defines the 1-based `ModelStructure` indices).
    pub variables: Vec<ScalarVariable>,
    /// A controller's map from the plant's signals to its variables (the twolink MPC
    /// FMU writes one), checked: every variable it names exists.
    pub controller_signals: Option<ControllerSignals>,
    /// FMI 3.0 array variables (their elements are in `variables`).
    pub arrays: Vec<ArrayVariable>,
    /// FMI 3.0 variables not accessible by name here, with the reason (their type, a
    /// structural parameter, a whole array).
    inaccessible: HashMap<String, String>,
    by_name: HashMap<String, usize>,
}

fn xml_err(origin: &str, message: impl Into<String>) -> ImportError {
    ImportError::ModelDescription {
        origin: origin.to_string(),
        message: message.into(),
    }
}

fn required<'a>(
    origin: &str,
    node: roxmltree::Node<'a, '_>,
    attr: &str,
) -> Result<&'a str, ImportError> {
    node.attribute(attr).ok_or_else(|| {
        xml_err(
            origin,
            format!(
                "element <{}> (line {}) lacks the required attribute `{attr}`",
                node.tag_name().name(),
                node.document().text_pos_at(node.range().start).row
            ),
        )
    })
}

fn optional_f64(
    origin: &str,
    node: roxmltree::Node<'_, '_>,
    attr: &str,
) -> Result<Option<f64>, ImportError> {
    node.attribute(attr)
        .map(|s| {
            s.trim().parse::<f64>().map_err(|_| {
                xml_err(
                    origin,
                    format!(
                        "<{}> attribute `{attr}` = {s:?} is not a number",
                        node.tag_name().name()
                    ),
                )
            })
        })
        .transpose()
}

fn flag(node: roxmltree::Node<'_, '_>, attr: &str) -> bool {
    node.attribute(attr) == Some("true")
}

/// `<DefaultExperiment>` (the same attributes in FMI 2.0 and 3.0).
fn default_experiment(
    origin: &str,
    root: roxmltree::Node<'_, '_>,
) -> Result<DefaultExperiment, ImportError> {
    Ok(
        match root
            .children()
            .find(|n| n.has_tag_name("DefaultExperiment"))
        {
            Some(de) => DefaultExperiment {
                start_time: optional_f64(origin, de, "startTime")?,
                stop_time: optional_f64(origin, de, "stopTime")?,
                tolerance: optional_f64(origin, de, "tolerance")?,
                step_size: optional_f64(origin, de, "stepSize")?,
            },
            None => DefaultExperiment::default(),
        },
    )
}

/// `variableNamingConvention` (default flat).
fn naming_convention(
    origin: &str,
    root: roxmltree::Node<'_, '_>,
) -> Result<NamingConvention, ImportError> {
    let text = root.attribute("variableNamingConvention").unwrap_or("flat");
    NamingConvention::parse(text).ok_or_else(|| {
        xml_err(
            origin,
            format!("variableNamingConvention {text:?} is neither flat nor structured"),
        )
    })
}

impl ModelDescription {
    /// Parse `modelDescription.xml` text. `origin` names the file in error messages.
    ///
    /// Errors: not XML, not FMI 2.0, no `CoSimulation` element, a variable without name
    /// or value reference, an unknown causality/variability, duplicate names.
    pub fn parse(xml: &str, origin: &str) -> Result<Self, ImportError> {
        let doc = roxmltree::Document::parse(xml)
            .map_err(|e| xml_err(origin, format!("not well-formed XML: {e}")))?;
        let root = doc.root_element();
        if root.tag_name().name() != "fmiModelDescription" {
            return Err(xml_err(
                origin,
                format!(
                    "root element is <{}>, expected <fmiModelDescription>",
                    root.tag_name().name()
                ),
            ));
        }
        let fmi_version = required(origin, root, "fmiVersion")?.to_string();
        if fmi_version.starts_with("3.") {
            return fmi3::parse(origin, root, fmi_version);
        }
        if !fmi_version.starts_with("2.") {
            return Err(ImportError::UnsupportedFmiVersion {
                origin: origin.to_string(),
                version: fmi_version,
            });
        }
        let model_name = required(origin, root, "modelName")?.to_string();
        let guid = required(origin, root, "guid")?.to_string();
        let description = root.attribute("description").unwrap_or("").to_string();

        let cs = root
            .children()
            .find(|n| n.has_tag_name("CoSimulation"))
            .ok_or_else(|| ImportError::NotCoSimulation {
                origin: origin.to_string(),
                offers: if root.children().any(|n| n.has_tag_name("ModelExchange")) {
                    "Model Exchange".into()
                } else {
                    String::new()
                },
            })?;
        let model_identifier = required(origin, cs, "modelIdentifier")?.to_string();

        let default_experiment = default_experiment(origin, root)?;

        let mut variables = Vec::new();
        let mut by_name = HashMap::new();
        if let Some(mv) = root.children().find(|n| n.has_tag_name("ModelVariables")) {
            for sv in mv.children().filter(|n| n.has_tag_name("ScalarVariable")) {
                let var = Self::parse_variable(origin, sv)?;
                if by_name.insert(var.name.clone(), variables.len()).is_some() {
                    return Err(xml_err(
                        origin,
                        format!("variable name `{}` appears twice", var.name),
                    ));
                }
                variables.push(var);
            }
        }
        Self::mark_feedthrough(origin, root, &mut variables)?;
        let naming_convention = naming_convention(origin, root)?;
        let controller_signals =
            Self::parse_controller_signals(origin, root, &by_name, &[], FmiVersion::Fmi2)?;

        Ok(ModelDescription {
            fmi_version,
            fmi: FmiVersion::Fmi2,
            model_name,
            guid,
            description,
            model_identifier,
            can_handle_variable_step: flag(cs, "canHandleVariableCommunicationStepSize"),
            can_get_and_set_fmu_state: flag(cs, "canGetAndSetFMUstate"),
            default_experiment,
            naming_convention,
            variables,
            controller_signals,
            arrays: Vec::new(),
            inaccessible: HashMap::new(),
            by_name,
        })
    }

    /// `VendorAnnotations/Tool[@name="twolink"]/ControllerSignals` (FMI 3.0:
    /// `Annotations/Annotation[@type="twolink"]/ControllerSignals`), if present; an entry
    /// that lacks an attribute or names a variable the FMU does not have is an error (a
    /// map that lies would wire the loop wrongly). An FMI 3.0 map may name whole arrays.
    fn parse_controller_signals(
        origin: &str,
        root: roxmltree::Node,
        by_name: &HashMap<String, usize>,
        arrays: &[ArrayVariable],
        fmi: FmiVersion,
    ) -> Result<Option<ControllerSignals>, ImportError> {
        use twolink_fmi_schema::controller_signals::{ELEMENT, TOOL};
        let (outer, inner, attribute) = match fmi {
            FmiVersion::Fmi2 => ("VendorAnnotations", "Tool", "name"),
            FmiVersion::Fmi3 => ("Annotations", "Annotation", "type"),
        };
        let Some(map) = root
            .children()
            .filter(|n| n.has_tag_name(outer))
            .flat_map(|va| va.children())
            .filter(|t| t.has_tag_name(inner) && t.attribute(attribute) == Some(TOOL))
            .flat_map(|t| t.children())
            .find(|n| n.has_tag_name(ELEMENT))
        else {
            return Ok(None);
        };
        /// The entry, and the controller variables it names (all attributes but
        /// `signal`, the plant's name).
        fn entry<'a, R: Roles>(
            node: roxmltree::Node<'a, '_>,
        ) -> Option<(R, Vec<(&'static str, String)>)> {
            let entry = R::from_attributes(node.attributes().map(|a| (a.name(), a.value())))?;
            let names = entry
                .attributes()
                .into_iter()
                .skip(1)
                .map(|(a, v)| (a, v.to_string()))
                .collect();
            Some((entry, names))
        }
        let mut signals = ControllerSignals::default();
        for node in map.children().filter(|n| n.is_element()) {
            let line = node.document().text_pos_at(node.range().start).row;
            let bad = |what: &str| {
                xml_err(
                    origin,
                    format!(
                        "<{}> of <{ELEMENT}> (line {line}) {what}",
                        node.tag_name().name()
                    ),
                )
            };
            let lacks = || bad("lacks an attribute");
            let names = match node.tag_name().name() {
                n if n == Measured::ELEMENT => {
                    let (m, names) = entry::<Measured>(node).ok_or_else(lacks)?;
                    signals.measured.push(m);
                    names
                }
                n if n == Manipulated::ELEMENT => {
                    let (m, names) = entry::<Manipulated>(node).ok_or_else(lacks)?;
                    signals.manipulated.push(m);
                    names
                }
                _ => continue,
            };
            let known = |n: &String| by_name.contains_key(n) || arrays.iter().any(|a| a.name == *n);
            if let Some((attr, name)) = names.iter().find(|(_, n)| !known(n)) {
                return Err(bad(&format!(
                    "names `{name}` as its {attr}, which is no variable"
                )));
            }
        }
        Ok(Some(signals))
    }

    fn parse_variable(
        origin: &str,
        sv: roxmltree::Node<'_, '_>,
    ) -> Result<ScalarVariable, ImportError> {
        let name = required(origin, sv, "name")?.to_string();
        let vr_text = required(origin, sv, "valueReference")?;
        let value_reference = vr_text.trim().parse::<u32>().map_err(|_| {
            xml_err(
                origin,
                format!("variable `{name}`: valueReference {vr_text:?} is not an unsigned integer"),
            )
        })?;
        // Defaults of the standard: causality "local", variability "continuous".
        let causality_text = sv.attribute("causality").unwrap_or("local");
        let causality = Causality::parse(causality_text).ok_or_else(|| {
            xml_err(
                origin,
                format!("variable `{name}`: unknown causality {causality_text:?}"),
            )
        })?;
        let variability_text = sv.attribute("variability").unwrap_or("continuous");
        let variability = Variability::parse(variability_text).ok_or_else(|| {
            xml_err(
                origin,
                format!("variable `{name}`: unknown variability {variability_text:?}"),
            )
        })?;
        let type_node = sv
            .children()
            .find(|n| n.is_element())
            .ok_or_else(|| xml_err(origin, format!("variable `{name}` has no type element")))?;
        let element = type_node.tag_name().name();
        let var_type = VarType::parse(element).ok_or_else(|| {
            xml_err(
                origin,
                format!("variable `{name}`: unknown type element <{element}>"),
            )
        })?;
        Ok(ScalarVariable {
            name,
            value_reference,
            element: None,
            causality,
            variability,
            var_type,
            start: type_node.attribute("start").map(str::to_string),
            min: type_node.attribute("min").map(str::to_string),
            max: type_node.attribute("max").map(str::to_string),
            unit: type_node.attribute("unit").map(str::to_string),
            description: sv.attribute("description").map(str::to_string),
            // An output listed nowhere in ModelStructure is assumed to feed through.
            direct_feedthrough: causality == Causality::Output,
        })
    }

    /// Read `ModelStructure/Outputs`: an `Unknown` whose `dependencies` list no input
    /// (e.g. `dependencies=""`) does not feed through.
    fn mark_feedthrough(
        origin: &str,
        root: roxmltree::Node,
        variables: &mut [ScalarVariable],
    ) -> Result<(), ImportError> {
        let Some(outputs) = root
            .children()
            .find(|n| n.has_tag_name("ModelStructure"))
            .and_then(|ms| ms.children().find(|n| n.has_tag_name("Outputs")))
        else {
            return Ok(());
        };
        let index = |text: &str| -> Result<usize, ImportError> {
            text.parse::<usize>()
                .ok()
                .filter(|i| (1..=variables.len()).contains(i))
                .map(|i| i - 1)
                .ok_or_else(|| {
                    xml_err(
                        origin,
                        format!("ModelStructure: index {text:?} names no variable"),
                    )
                })
        };
        let mut feedthrough = Vec::new();
        for unknown in outputs.children().filter(|n| n.has_tag_name("Unknown")) {
            let output = index(required(origin, unknown, "index")?)?;
            let depends = match unknown.attribute("dependencies") {
                None => true,
                Some(list) => {
                    let mut any_input = false;
                    for dep in list.split_whitespace() {
                        any_input |= variables[index(dep)?].causality == Causality::Input;
                    }
                    any_input
                }
            };
            feedthrough.push((output, depends));
        }
        for (output, depends) in feedthrough {
            variables[output].direct_feedthrough =
                depends && variables[output].causality == Causality::Output;
        }
        Ok(())
    }

    /// The variable called `name`, if any.
    pub fn variable(&self, name: &str) -> Option<&ScalarVariable> {
        self.by_name.get(name).map(|&i| &self.variables[i])
    }

    /// The variable called `name` of `instance`, or the error to report: no such
    /// variable, or one this importer cannot access as named (an FMI 3.0 whole array,
    /// whose elements are named instead; a type or a structural parameter it does not
    /// set or read).
    pub fn lookup(&self, instance: &str, name: &str) -> Result<&ScalarVariable, ImportError> {
        if let Some(v) = self.variable(name) {
            return Ok(v);
        }
        Err(match self.inaccessible.get(name) {
            Some(reason) => ImportError::Inaccessible {
                instance: instance.to_string(),
                name: name.to_string(),
                reason: reason.clone(),
            },
            None => ImportError::UnknownVariable {
                instance: instance.to_string(),
                name: name.to_string(),
            },
        })
    }

    /// The FMI 3.0 array called `name`, if there is one.
    pub fn array(&self, name: &str) -> Option<&ArrayVariable> {
        self.arrays.iter().find(|a| a.name == name)
    }

    /// The elements of `array` (one of [`Self::arrays`]), in order.
    pub fn elements(&self, array: &ArrayVariable) -> &[ScalarVariable] {
        &self.variables[array.first..array.first + array.len()]
    }

    /// The FMI 3.0 array with value reference `vr`, if there is one.
    pub fn array_with_reference(&self, vr: u32) -> Option<&ArrayVariable> {
        self.arrays.iter().find(|a| a.value_reference == vr)
    }

    /// The array `v` is an element of, if it is one.
    pub fn array_of(&self, v: &ScalarVariable) -> Option<&ArrayVariable> {
        v.element.map(|e| &self.arrays[e.array])
    }

    /// Variables of one causality, in document order.
    pub fn with_causality(&self, causality: Causality) -> impl Iterator<Item = &ScalarVariable> {
        self.variables
            .iter()
            .filter(move |v| v.causality == causality)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<!-- a comment the parser must skip -->
<fmiModelDescription fmiVersion="2.0" modelName="two &amp; link" guid="{abc-123}"
    variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="twolink_plant" canHandleVariableCommunicationStepSize="true"
      canGetAndSetFMUstate="true"/>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="1e-2"/>
  <ModelVariables>
    <ScalarVariable name="tau1" valueReference="1" causality="input" variability="continuous"
        description="joint 1 torque &lt;N.m&gt;">
      <Real start="0" unit="N.m"/>
    </ScalarVariable>
    <ScalarVariable name="q1" valueReference="3" causality="output">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="m1" valueReference="10" causality="parameter" variability="fixed">
      <Real start="50"/>
    </ScalarVariable>
    <ScalarVariable name="Np" valueReference="20" causality="parameter" variability="fixed">
      <Integer start="100"/>
    </ScalarVariable>
    <ScalarVariable name="model_path" valueReference="21" causality="parameter" variability="fixed">
      <String start=""/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2"/></Outputs></ModelStructure>
</fmiModelDescription>"#;

    #[test]
    fn parses_identity_interface_and_variables() {
        let md = ModelDescription::parse(XML, "inline").unwrap();
        assert_eq!(md.fmi_version, "2.0");
        assert_eq!(md.model_name, "two & link"); // entity decoded
        assert_eq!(md.guid, "{abc-123}");
        assert_eq!(md.model_identifier, "twolink_plant");
        assert!(md.can_handle_variable_step);
        assert!(md.can_get_and_set_fmu_state);
        assert_eq!(md.default_experiment.stop_time, Some(10.0));
        assert_eq!(md.default_experiment.step_size, Some(0.01));
        assert_eq!(md.default_experiment.tolerance, None);
        assert_eq!(md.variables.len(), 5);

        let tau1 = md.variable("tau1").unwrap();
        assert_eq!(tau1.value_reference, 1);
        assert_eq!(tau1.causality, Causality::Input);
        assert_eq!(tau1.var_type, VarType::Real);
        assert_eq!(tau1.start.as_deref(), Some("0"));
        assert_eq!(tau1.unit.as_deref(), Some("N.m"));
        assert_eq!(tau1.description.as_deref(), Some("joint 1 torque <N.m>"));

        let q1 = md.variable("q1").unwrap();
        assert_eq!(q1.causality, Causality::Output);
        assert_eq!(q1.variability, Variability::Continuous); // the standard's default
        assert_eq!(q1.start, None);

        assert_eq!(md.variable("Np").unwrap().var_type, VarType::Integer);
        assert_eq!(md.variable("model_path").unwrap().var_type, VarType::String);
        assert_eq!(md.variable("m1").unwrap().variability, Variability::Fixed);
        assert!(md.variable("nope").is_none());

        let params: Vec<_> = md
            .with_causality(Causality::Parameter)
            .map(|v| v.name.as_str())
            .collect();
        assert_eq!(params, ["m1", "Np", "model_path"]);
    }

    #[test]
    fn direct_feedthrough_follows_model_structure() {
        let with = |structure: &str| {
            let xml = XML.replace(
                r#"<ModelStructure><Outputs><Unknown index="2"/></Outputs></ModelStructure>"#,
                structure,
            );
            ModelDescription::parse(&xml, "inline").map(|md| {
                let q1 = md.variable("q1").unwrap().direct_feedthrough;
                let tau1 = md.variable("tau1").unwrap().direct_feedthrough;
                (q1, tau1)
            })
        };
        let unknown = |deps: &str| {
            format!(
                "<ModelStructure><Outputs><Unknown index=\"2\"{deps}/></Outputs></ModelStructure>"
            )
        };
        // No attribute: depends on every input (the standard's reading).
        assert_eq!(with(&unknown("")).unwrap(), (true, false));
        assert_eq!(
            with(&unknown(r#" dependencies="""#)).unwrap(),
            (false, false)
        );
        assert_eq!(
            with(&unknown(r#" dependencies="1""#)).unwrap(),
            (true, false)
        );
        // A dependency on a parameter only is no feed-through from inputs.
        assert_eq!(
            with(&unknown(r#" dependencies="3""#)).unwrap(),
            (false, false)
        );
        // Not listed at all: assumed to feed through.
        assert_eq!(with("").unwrap(), (true, false));
        let e = with(&unknown(r#" dependencies="9""#))
            .unwrap_err()
            .to_string();
        assert!(e.contains("index \"9\""), "{e}");
    }

    #[test]
    fn rejects_what_a_master_cannot_use() {
        let fmi4 = XML.replace(r#"fmiVersion="2.0""#, r#"fmiVersion="4.0""#);
        assert!(matches!(
            ModelDescription::parse(&fmi4, "x"),
            Err(ImportError::UnsupportedFmiVersion { version, .. }) if version == "4.0"
        ));

        let me_only = XML.replace("<CoSimulation", "<ModelExchange");
        assert!(matches!(
            ModelDescription::parse(&me_only, "x"),
            Err(ImportError::NotCoSimulation { .. })
        ));

        let bad_vr = XML.replace(r#"valueReference="3""#, r#"valueReference="-3""#);
        let err = ModelDescription::parse(&bad_vr, "x")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("`q1`") && err.contains("valueReference"),
            "{err}"
        );

        let dup = XML.replace(r#"name="m1""#, r#"name="q1""#);
        let err = ModelDescription::parse(&dup, "x").unwrap_err().to_string();
        assert!(err.contains("`q1` appears twice"), "{err}");

        let no_guid = XML.replace(r#"guid="{abc-123}""#, "");
        let err = ModelDescription::parse(&no_guid, "x")
            .unwrap_err()
            .to_string();
        assert!(err.contains("`guid`"), "{err}");

        let err = ModelDescription::parse("<fmiModelDescription", "broken.xml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("broken.xml") && err.contains("XML"), "{err}");
    }
}
