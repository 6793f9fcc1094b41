//! An FMI 3.0 `modelDescription.xml` read into the importer's [`ModelDescription`]:
//! typed variable elements (`<Float64>`, `<Int32>`, …) instead of `ScalarVariable`,
//! arrays with `<Dimension>` (a `start`, or the `valueReference` of a structural
//! parameter whose start sizes it), `instantiationToken` for the GUID, value references
//! in `ModelStructure`, `Annotations` for the vendor annotation.

use super::{
    default_experiment, flag, naming_convention, required, xml_err, ArrayVariable, Causality,
    Element, FmiVersion, ModelDescription, ScalarVariable, VarType, Variability,
};
use crate::error::ImportError;
use std::collections::{HashMap, HashSet};

/// The importer's type for an FMI 3.0 type element; `None` for the types it does not
/// read or set (it calls `fmi3GetFloat64`, `…Int32`, `…Int64` for enumerations,
/// `…Boolean`, `…String`).
fn var_type(element: &str) -> Option<VarType> {
    Some(match element {
        "Float64" => VarType::Real,
        "Int32" => VarType::Integer,
        "Boolean" => VarType::Boolean,
        "String" => VarType::String,
        "Enumeration" => VarType::Enumeration,
        _ => return None,
    })
}

/// The type elements FMI 3.0 defines besides those of [`var_type`].
const OTHER_TYPES: &[&str] = &[
    "Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64", "UInt64", "Binary",
];

/// One variable element as read, before its array is expanded.
struct Declared<'a, 'input> {
    node: roxmltree::Node<'a, 'input>,
    name: String,
    value_reference: u32,
    causality_text: &'a str,
}

pub(super) fn parse(
    origin: &str,
    root: roxmltree::Node<'_, '_>,
    fmi_version: String,
) -> Result<ModelDescription, ImportError> {
    let model_name = required(origin, root, "modelName")?.to_string();
    let token = required(origin, root, "instantiationToken")?.to_string();
    let description = root.attribute("description").unwrap_or("").to_string();
    let cs = match root.children().find(|n| n.has_tag_name("CoSimulation")) {
        Some(cs) => cs,
        None => {
            let offers: Vec<&str> = [
                ("ModelExchange", "Model Exchange"),
                ("ScheduledExecution", "Scheduled Execution"),
            ]
            .into_iter()
            .filter(|(tag, _)| root.children().any(|n| n.has_tag_name(*tag)))
            .map(|(_, what)| what)
            .collect();
            return Err(ImportError::NotCoSimulation {
                origin: origin.to_string(),
                offers: offers.join(" and "),
            });
        }
    };
    let model_identifier = required(origin, cs, "modelIdentifier")?.to_string();

    let declared = declared_variables(origin, root)?;
    // Structural parameters size arrays by their start values.
    let size_of: HashMap<u32, &Declared> =
        declared.iter().map(|d| (d.value_reference, d)).collect();
    let mut variables = Vec::new();
    let mut arrays = Vec::new();
    let mut inaccessible = HashMap::new();
    let mut by_name = HashMap::new();
    let mut names = HashSet::new();
    let mut input_vrs = HashSet::new();
    for d in &declared {
        if !names.insert(d.name.clone()) {
            return Err(xml_err(
                origin,
                format!("variable name `{}` appears twice", d.name),
            ));
        }
        if d.causality_text == "input" {
            input_vrs.insert(d.value_reference);
        }
        let element = d.node.tag_name().name();
        let dimensions = dimensions(origin, d, &size_of)?;
        if d.causality_text == "structuralParameter" {
            inaccessible.insert(
                d.name.clone(),
                "a structural parameter, which this importer leaves at its start value (it \
                 sizes arrays at their declared starts)"
                    .to_string(),
            );
            continue;
        }
        let Some(var_type) = var_type(element) else {
            inaccessible.insert(
                d.name.clone(),
                format!(
                    "a {element} variable, which this importer does not read or set (it \
                     handles Float64, Int32, Boolean, String and Enumeration)"
                ),
            );
            continue;
        };
        let causality = Causality::parse(d.causality_text).ok_or_else(|| {
            xml_err(
                origin,
                format!(
                    "variable `{}`: unknown causality {:?}",
                    d.name, d.causality_text
                ),
            )
        })?;
        // FMI 3.0's default: continuous for floating-point types, discrete for others.
        let default_variability = if var_type == VarType::Real {
            "continuous"
        } else {
            "discrete"
        };
        let variability_text = d
            .node
            .attribute("variability")
            .unwrap_or(default_variability);
        let variability = Variability::parse(variability_text).ok_or_else(|| {
            xml_err(
                origin,
                format!(
                    "variable `{}`: unknown variability {variability_text:?}",
                    d.name
                ),
            )
        })?;
        let starts = starts(d, var_type);
        let scalar =
            |name: String, element: Option<Element>, start: Option<String>| ScalarVariable {
                name,
                value_reference: d.value_reference,
                element,
                causality,
                variability,
                var_type,
                start,
                min: d.node.attribute("min").map(str::to_string),
                max: d.node.attribute("max").map(str::to_string),
                unit: d.node.attribute("unit").map(str::to_string),
                description: d.node.attribute("description").map(str::to_string),
                direct_feedthrough: causality == Causality::Output,
            };
        let Some(dimensions) = dimensions else {
            if starts.len() > 1 {
                return Err(xml_err(
                    origin,
                    format!(
                        "variable `{}` is a scalar with {} start values",
                        d.name,
                        starts.len()
                    ),
                ));
            }
            by_name.insert(d.name.clone(), variables.len());
            variables.push(scalar(d.name.clone(), None, starts.into_iter().next()));
            continue;
        };
        let array = ArrayVariable {
            name: d.name.clone(),
            value_reference: d.value_reference,
            var_type,
            dimensions,
            first: variables.len(),
        };
        let len = array.len();
        if !starts.is_empty() && starts.len() != len {
            return Err(xml_err(
                origin,
                format!(
                    "array `{}` has {len} elements and {} start values",
                    d.name,
                    starts.len()
                ),
            ));
        }
        let element_names: Vec<String> = (0..len)
            .map(|index| element_name(&d.name, &array.dimensions, index))
            .collect();
        inaccessible.insert(
            d.name.clone(),
            match (element_names.first(), element_names.last()) {
                (Some(first), Some(last)) => format!(
                    "an array of {len} {element}; name its elements, {first} … {last} \
                     (1-based, row-major)"
                ),
                _ => format!("an array of {element} with no elements"),
            },
        );
        for (index, name) in element_names.into_iter().enumerate() {
            if !names.insert(name.clone()) {
                return Err(xml_err(
                    origin,
                    format!("array element `{name}` has the name of another variable"),
                ));
            }
            by_name.insert(name.clone(), variables.len());
            let element = Element {
                array: arrays.len(),
                index,
            };
            variables.push(scalar(name, Some(element), starts.get(index).cloned()));
        }
        arrays.push(array);
    }
    mark_feedthrough(origin, root, &mut variables, &input_vrs)?;
    let controller_signals = ModelDescription::parse_controller_signals(
        origin,
        root,
        &by_name,
        &arrays,
        FmiVersion::Fmi3,
    )?;
    Ok(ModelDescription {
        fmi_version,
        fmi: FmiVersion::Fmi3,
        model_name,
        guid: token,
        description,
        model_identifier,
        can_handle_variable_step: flag(cs, "canHandleVariableCommunicationStepSize"),
        can_get_and_set_fmu_state: flag(cs, "canGetAndSetFMUState"),
        default_experiment: default_experiment(origin, root)?,
        naming_convention: naming_convention(origin, root)?,
        variables,
        controller_signals,
        arrays,
        inaccessible,
        by_name,
    })
}

/// Every variable element of `ModelVariables` with its name, value reference and
/// causality; clocks are refused (this importer has no event mode to drive them).
fn declared_variables<'a, 'input>(
    origin: &str,
    root: roxmltree::Node<'a, 'input>,
) -> Result<Vec<Declared<'a, 'input>>, ImportError> {
    let mut declared = Vec::new();
    let Some(mv) = root.children().find(|n| n.has_tag_name("ModelVariables")) else {
        return Ok(declared);
    };
    for node in mv.children().filter(|n| n.is_element()) {
        let element = node.tag_name().name();
        let name = required(origin, node, "name")?.to_string();
        if element == "Clock" {
            return Err(ImportError::Unsupported {
                origin: origin.to_string(),
                what: format!(
                    "variable `{name}` is a Clock; this importer runs FMI 3.0 Co-Simulation \
                     without event mode and drives no clocks"
                ),
            });
        }
        if var_type(element).is_none() && !OTHER_TYPES.contains(&element) {
            return Err(xml_err(
                origin,
                format!("variable `{name}`: unknown type element <{element}>"),
            ));
        }
        let vr_text = required(origin, node, "valueReference")?;
        let value_reference = vr_text.trim().parse::<u32>().map_err(|_| {
            xml_err(
                origin,
                format!("variable `{name}`: valueReference {vr_text:?} is not an unsigned integer"),
            )
        })?;
        declared.push(Declared {
            node,
            name,
            value_reference,
            causality_text: node.attribute("causality").unwrap_or("local"),
        });
    }
    Ok(declared)
}

/// The sizes of `d`'s `<Dimension>`s, `None` for a scalar. A dimension is its `start`
/// or the start of the variable its `valueReference` names (a structural parameter or
/// a constant).
fn dimensions(
    origin: &str,
    d: &Declared,
    by_vr: &HashMap<u32, &Declared>,
) -> Result<Option<Vec<usize>>, ImportError> {
    let mut sizes = Vec::new();
    for dim in d.node.children().filter(|n| n.has_tag_name("Dimension")) {
        let bad = |what: String| xml_err(origin, format!("array `{}`: {what}", d.name));
        let size_text = match (dim.attribute("start"), dim.attribute("valueReference")) {
            (Some(start), _) => start.to_string(),
            (None, Some(vr_text)) => {
                let sizer = vr_text
                    .trim()
                    .parse::<u32>()
                    .ok()
                    .and_then(|vr| by_vr.get(&vr))
                    .ok_or_else(|| {
                        bad(format!(
                            "<Dimension valueReference={vr_text:?}> names no variable"
                        ))
                    })?;
                sizer
                    .node
                    .attribute("start")
                    .ok_or_else(|| {
                        bad(format!("its dimension `{}` has no start value", sizer.name))
                    })?
                    .to_string()
            }
            (None, None) => {
                return Err(bad(
                    "a <Dimension> has neither start nor valueReference".into()
                ))
            }
        };
        let size = size_text
            .trim()
            .parse::<usize>()
            .map_err(|_| bad(format!("dimension {size_text:?} is not a size")))?;
        sizes.push(size);
    }
    Ok((!sizes.is_empty()).then_some(sizes))
}

/// The start values as written, one per element: the `start` attribute split at
/// whitespace, or for a String the `<Start value>` children.
fn starts(d: &Declared, var_type: VarType) -> Vec<String> {
    if var_type == VarType::String {
        return d
            .node
            .children()
            .filter(|n| n.has_tag_name("Start"))
            .filter_map(|n| n.attribute("value"))
            .map(str::to_string)
            .collect();
    }
    d.node
        .attribute("start")
        .map(|s| s.split_whitespace().map(str::to_string).collect())
        .unwrap_or_default()
}

/// The name of element `index` (row-major) of an array with `dimensions`, in FMI's
/// structured convention: `q[2]`, `A[1,3]`.
pub(crate) fn element_name(array: &str, dimensions: &[usize], index: usize) -> String {
    let mut subscripts = vec![0; dimensions.len()];
    let mut rest = index;
    for (k, &n) in dimensions.iter().enumerate().rev() {
        subscripts[k] = rest % n.max(1) + 1;
        rest /= n.max(1);
    }
    let list: Vec<String> = subscripts.iter().map(usize::to_string).collect();
    format!("{array}[{}]", list.join(","))
}

/// `ModelStructure/Output`: an output whose `dependencies` (value references) list no
/// input does not feed through; no attribute means every input (the standard's
/// reading). Every element of an array output shares the array's entry.
fn mark_feedthrough(
    origin: &str,
    root: roxmltree::Node,
    variables: &mut [ScalarVariable],
    input_vrs: &HashSet<u32>,
) -> Result<(), ImportError> {
    let Some(structure) = root.children().find(|n| n.has_tag_name("ModelStructure")) else {
        return Ok(());
    };
    for output in structure.children().filter(|n| n.has_tag_name("Output")) {
        let vr_text = required(origin, output, "valueReference")?;
        let vr = vr_text.trim().parse::<u32>().map_err(|_| {
            xml_err(
                origin,
                format!(
                    "ModelStructure: <Output valueReference={vr_text:?}> is not a value reference"
                ),
            )
        })?;
        let depends = match output.attribute("dependencies") {
            None => true,
            Some(list) => {
                let mut any_input = false;
                for dep in list.split_whitespace() {
                    let dep = dep.parse::<u32>().map_err(|_| {
                        xml_err(
                            origin,
                            format!("ModelStructure: dependency {dep:?} is not a value reference"),
                        )
                    })?;
                    any_input |= input_vrs.contains(&dep);
                }
                any_input
            }
        };
        for v in variables.iter_mut().filter(|v| v.value_reference == vr) {
            v.direct_feedthrough = depends && v.causality == Causality::Output;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A description with the features the importer reads: a 2-vector input and
    /// output, a matrix parameter sized by a structural parameter, a String start, a
    /// type it does not handle, feed-through by value reference.
    const XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="arrays" instantiationToken="{tok-3}"
    variableNamingConvention="structured">
  <CoSimulation modelIdentifier="arrays" canHandleVariableCommunicationStepSize="true"
      canGetAndSetFMUState="true"/>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.5"/>
  <Annotations><Annotation type="twolink"><ControllerSignals>
    <Measured signal="y[1]" measurement="u[1]" reference="u[2]" referenceActive="k"
        min="k" max="k" scale="k" weight="k"/>
  </ControllerSignals></Annotation></Annotations>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="3"/>
    <Float64 name="u" valueReference="2" causality="input" start="1.5 -2" unit="N.m">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="y" valueReference="3" causality="output">
      <Dimension start="2"/>
    </Float64>
    <Float64 name="A" valueReference="4" causality="parameter" variability="tunable"
        start="11 12 13 21 22 23">
      <Dimension start="2"/>
      <Dimension valueReference="1"/>
    </Float64>
    <Int32 name="k" valueReference="5" causality="parameter" variability="fixed" start="7" min="0"/>
    <String name="label" valueReference="6" causality="parameter" variability="fixed">
      <Start value="a b"/>
    </String>
    <UInt8 name="byte" valueReference="7" causality="parameter" variability="fixed" start="1"/>
    <Float64 name="z" valueReference="8" causality="output"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="3" dependencies="2"/>
    <Output valueReference="8" dependencies="5"/>
  </ModelStructure>
</fmiModelDescription>"#;

    #[test]
    fn arrays_become_named_elements_with_their_starts() {
        let md = ModelDescription::parse(XML, "inline").unwrap();
        assert_eq!(md.fmi, FmiVersion::Fmi3);
        assert_eq!(md.guid, "{tok-3}");
        assert_eq!(md.model_identifier, "arrays");
        assert!(md.can_get_and_set_fmu_state && md.can_handle_variable_step);
        assert_eq!(md.default_experiment.step_size, Some(0.5));
        let names: Vec<&str> = md.variables.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "time", "u[1]", "u[2]", "y[1]", "y[2]", "A[1,1]", "A[1,2]", "A[1,3]", "A[2,1]",
                "A[2,2]", "A[2,3]", "k", "label", "z"
            ]
        );
        assert_eq!(
            md.variable("time").unwrap().causality,
            Causality::Independent
        );
        let u2 = md.variable("u[2]").unwrap();
        assert_eq!(
            (
                u2.value_reference,
                u2.element,
                u2.start.as_deref(),
                u2.unit.as_deref()
            ),
            (
                2,
                Some(Element { array: 0, index: 1 }),
                Some("-2"),
                Some("N.m")
            )
        );
        // The matrix is sized by the structural parameter's start, row-major.
        let a = &md.arrays[2];
        assert_eq!(
            (a.name.as_str(), a.dimensions.as_slice(), a.len()),
            ("A", &[2, 3][..], 6)
        );
        let a21 = md.variable("A[2,1]").unwrap();
        assert_eq!(
            (a21.element.unwrap().index, a21.start.as_deref()),
            (3, Some("21"))
        );
        assert_eq!(md.array_of(a21).unwrap().value_reference, 4);
        let names: Vec<&str> = md
            .elements(md.array("u").unwrap())
            .iter()
            .map(|v| v.name.as_str())
            .collect();
        assert_eq!(names, ["u[1]", "u[2]"]);
        assert!(md.array("k").is_none());
        assert_eq!(a21.variability, Variability::Tunable);
        let k = md.variable("k").unwrap();
        assert_eq!(
            (k.var_type, k.start.as_deref(), k.min.as_deref()),
            (VarType::Integer, Some("7"), Some("0"))
        );
        assert_eq!(md.variable("label").unwrap().start.as_deref(), Some("a b"));
        // Feed-through by value reference: y depends on the input u, z on a parameter.
        assert!(md.variable("y[1]").unwrap().direct_feedthrough);
        assert!(md.variable("y[2]").unwrap().direct_feedthrough);
        assert!(!md.variable("z").unwrap().direct_feedthrough);
        // The vendor annotation names elements.
        let map = md.controller_signals.as_ref().unwrap();
        assert_eq!(map.measured[0].signal, "y[1]");
    }

    #[test]
    fn what_cannot_be_named_says_why() {
        let md = ModelDescription::parse(XML, "inline").unwrap();
        let e = md.lookup("p", "u").unwrap_err().to_string();
        assert_eq!(
            e,
            "p.u: an array of 2 Float64; name its elements, u[1] … u[2] (1-based, row-major)"
        );
        let e = md.lookup("p", "A").unwrap_err().to_string();
        assert!(e.contains("A[1,1] … A[2,3]"), "{e}");
        let e = md.lookup("p", "byte").unwrap_err().to_string();
        assert!(
            e.contains("a UInt8 variable") && e.contains("Float64, Int32"),
            "{e}"
        );
        let e = md.lookup("p", "n").unwrap_err().to_string();
        assert!(e.contains("structural parameter"), "{e}");
        let e = md.lookup("p", "nope").unwrap_err().to_string();
        assert_eq!(e, "p has no variable named `nope`");
    }

    #[test]
    fn refuses_what_this_importer_does_not_run() {
        let err = |xml: &str| {
            ModelDescription::parse(xml, "m.xml")
                .unwrap_err()
                .to_string()
        };
        let me = XML.replace("<CoSimulation", "<ModelExchange");
        assert_eq!(
            err(&me),
            "m.xml: the FMU has no CoSimulation interface (it offers Model Exchange only); \
             this importer runs Co-Simulation FMUs"
        );
        let se = XML.replace("<CoSimulation", "<ScheduledExecution");
        assert!(
            err(&se).contains("(it offers Scheduled Execution only)"),
            "{}",
            err(&se)
        );
        let clocked = XML.replace(
            "<Float64 name=\"z\"",
            "<Clock name=\"tick\" valueReference=\"9\" causality=\"input\"/><Float64 name=\"z\"",
        );
        let e = err(&clocked);
        assert!(
            e.contains("`tick` is a Clock") && e.contains("drives no clocks"),
            "{e}"
        );
        let short = XML.replace(r#"start="1.5 -2""#, r#"start="1.5""#);
        assert!(err(&short).contains("array `u` has 2 elements and 1 start values"));
        let dangling = XML.replace(
            r#"<Dimension valueReference="1"/>"#,
            r#"<Dimension valueReference="99"/>"#,
        );
        assert!(err(&dangling).contains("names no variable"));
        let clash = XML.replace(r#"name="z""#, r#"name="y[1]""#);
        assert!(err(&clash).contains("`y[1]`"), "{}", err(&clash));
        let unknown = XML
            .replace("<UInt8 name=\"byte\"", "<Float128 name=\"byte\"")
            .replace("</UInt8>", "");
        assert!(err(&unknown).contains("unknown type element <Float128>"));
        let no_token = XML.replace(r#"instantiationToken="{tok-3}""#, "");
        assert!(err(&no_token).contains("`instantiationToken`"));
    }

    #[test]
    fn element_names_are_one_based_row_major() {
        assert_eq!(element_name("q", &[2], 0), "q[1]");
        assert_eq!(element_name("q", &[2], 1), "q[2]");
        assert_eq!(element_name("A", &[2, 3], 5), "A[2,3]");
        assert_eq!(element_name("T", &[2, 2, 2], 6), "T[2,2,1]");
    }
}
