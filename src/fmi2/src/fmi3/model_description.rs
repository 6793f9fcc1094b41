//! The FMI 3.0 `modelDescription.xml`, generated from the same variable table as the
//! FMI 2.0 one (through [`super::View`]): arrays with `<Dimension>`, the independent
//! variable `time`, value references in `ModelStructure`.

use super::{instantiation_token, Variable3, View};
use crate::model_description::{
    real, write_default_experiment, write_units_and_categories, write_vendor_annotation,
};
use crate::variables::{Causality, Initial, ModelInfo, VarKind};
use std::collections::HashMap;
use std::fmt::Write;
use twolink_fmi_schema::escape_xml as escape;

/// The complete FMI 3.0 `modelDescription.xml` of `info`: Co-Simulation always, Model
/// Exchange too when the table declares state derivatives. An error if the table has
/// no FMI 3.0 view ([`View::new`]).
pub fn model_description_xml(info: &'static ModelInfo) -> Result<String, String> {
    let view = View::new(info)?;
    let mut x = String::new();
    let w = &mut x;
    let _ = writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        w,
        r#"<fmiModelDescription fmiVersion="3.0" modelName="{}" instantiationToken="{}" description="{}" version="{}" generationTool="{}" variableNamingConvention="{}">"#,
        escape(info.model_name),
        instantiation_token(info, &view),
        escape(info.description),
        escape(info.version),
        escape(info.generation_tool),
        info.naming_convention.as_str(),
    );
    if info.declares_derivatives() {
        // No events: the integrator need not call fmi3CompletedIntegratorStep.
        let _ = writeln!(
            w,
            r#"  <ModelExchange modelIdentifier="{}" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" needsCompletedIntegratorStep="false"/>"#,
            escape(info.model_identifier)
        );
    }
    let _ = writeln!(
        w,
        r#"  <CoSimulation modelIdentifier="{}" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false"/>"#,
        escape(info.model_identifier)
    );
    write_units_and_categories(w, info);
    write_default_experiment(w, info);

    let _ = writeln!(w, "  <ModelVariables>");
    for v in &view.variables {
        write_variable(w, &view, v);
    }
    let _ = writeln!(w, "  </ModelVariables>");
    write_model_structure(w, info, &view);
    // FMI 3.0 puts the annotations last (FMI 2.0 before the variables).
    let annotation = info
        .vendor_annotation
        .map(|a| annotation_in_fmi3_names(a, &view));
    write_vendor_annotation(
        w,
        annotation.as_deref(),
        ("Annotations", "Annotation", "type"),
    );
    let _ = writeln!(w, "</fmiModelDescription>");
    Ok(x)
}

/// The table's vendor annotation (the controller's signal map) with every variable named
/// as FMI 3.0 names it: an attribute value that is a scalar of an array (`"q1_meas"`)
/// becomes its element's name (`"q_meas[1]"`), so that the description names only its
/// own variables. The `signal` attributes name the plant's signals, not this FMU's
/// variables (`controller_signals::Roles`), and stay as they are.
fn annotation_in_fmi3_names(annotation: &str, view: &View) -> String {
    let renamed: HashMap<String, String> =
        view.variables
            .iter()
            .filter(|v| v.array)
            .flat_map(|array| {
                array.elements.iter().enumerate().map(|(index, element)| {
                    (escape(element.name), escape(&array.element_name(index)))
                })
            })
            .collect();
    let mut out = String::with_capacity(annotation.len());
    let mut rest = annotation;
    while let Some(at) = rest.find("=\"") {
        let (before, after) = rest.split_at(at);
        let Some(length) = after[2..].find('"') else {
            break;
        };
        let value = &after[2..2 + length];
        let attribute = before.rsplit([' ', '\n', '\t', '<']).next().unwrap_or("");
        out.push_str(before);
        out.push_str("=\"");
        match renamed.get(value) {
            Some(name) if attribute != "signal" => out.push_str(name),
            _ => out.push_str(value),
        }
        out.push('"');
        rest = &after[2 + length + 1..];
    }
    out.push_str(rest);
    out
}

/// The FMI 3.0 description of `M`'s built-in table as a static C string (built once per
/// model type), or NULL if the table has no FMI 3.0 view.
pub fn cached<M: crate::Model>() -> *const std::ffi::c_char {
    use std::ffi::{CStr, CString};
    static CACHE: std::sync::Mutex<Vec<(&'static str, &'static CStr)>> =
        std::sync::Mutex::new(Vec::new());
    let info = M::built_in_info();
    let id = info.model_identifier;
    let mut cache = CACHE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some((_, s)) = cache.iter().find(|(k, _)| *k == id) {
        return s.as_ptr();
    }
    let Ok(xml) = model_description_xml(info) else {
        return std::ptr::null();
    };
    let leaked: &'static CStr = Box::leak(CString::new(xml).unwrap_or_default().into_boxed_c_str());
    cache.push((id, leaked));
    leaked.as_ptr()
}

fn write_variable(w: &mut String, view: &View, v: &Variable3) {
    let ty = View::type_name(v);
    let Some(head) = v.head() else {
        let _ = writeln!(
            w,
            r#"    <{ty} name="time" valueReference="{}" causality="independent" variability="continuous" description="Simulation time"/>"#,
            v.vr
        );
        return;
    };
    let mut attrs = format!(r#"name="{}" valueReference="{}""#, escape(v.name), v.vr);
    let shared = v.elements.iter().all(|e| e.description == head.description);
    let description = if v.array && !shared {
        v.elements
            .iter()
            .map(|e| format!("[{}] {}", e.name, e.description))
            .collect::<Vec<_>>()
            .join("; ")
    } else {
        head.description.to_string()
    };
    if !description.is_empty() {
        let _ = write!(attrs, r#" description="{}""#, escape(&description));
    }
    let _ = write!(
        attrs,
        r#" causality="{}" variability="{}""#,
        head.causality.as_str(),
        head.variability.as_str()
    );
    if let Some(init) = head.initial {
        let _ = write!(attrs, r#" initial="{}""#, init.as_str());
    }
    // The start values of every element, space-separated (row-major), if all have one.
    let starts: Option<Vec<String>> = v
        .elements
        .iter()
        .map(|e| match e.kind {
            VarKind::Real { start, .. } => start.map(real),
            VarKind::Integer { start, .. } => start.map(|s| s.to_string()),
            VarKind::Boolean { start } => start.map(|s| s.to_string()),
            VarKind::String { start } => start.map(|s| escape(s).to_string()),
        })
        .collect();
    let mut string_starts = Vec::new();
    match head.kind {
        VarKind::Real { unit, min, max, .. } => {
            if let Some(u) = unit {
                let _ = write!(attrs, r#" unit="{}""#, escape(u));
            }
            if let Some(m) = min {
                let _ = write!(attrs, r#" min="{}""#, real(m));
            }
            if let Some(m) = max {
                let _ = write!(attrs, r#" max="{}""#, real(m));
            }
        }
        VarKind::Integer { min, max, .. } => {
            if let Some(m) = min {
                let _ = write!(attrs, r#" min="{m}""#);
            }
            if let Some(m) = max {
                let _ = write!(attrs, r#" max="{m}""#);
            }
        }
        VarKind::Boolean { .. } => {}
        VarKind::String { .. } => {
            string_starts = starts.clone().unwrap_or_default();
        }
    }
    if !matches!(head.kind, VarKind::String { .. }) {
        if let Some(starts) = &starts {
            let _ = write!(attrs, r#" start="{}""#, starts.join(" "));
        }
    }
    if let Some(state) = head.derivative_of.and_then(|s| view.containing(s)) {
        let _ = write!(attrs, r#" derivative="{}""#, state.vr);
    }
    let mut children = String::new();
    for s in &string_starts {
        let _ = writeln!(children, r#"      <Start value="{s}"/>"#);
    }
    for extent in &v.dimensions {
        let _ = writeln!(children, r#"      <Dimension start="{extent}"/>"#);
    }
    if children.is_empty() {
        let _ = writeln!(w, "    <{ty} {attrs}/>");
    } else {
        let _ = write!(w, "    <{ty} {attrs}>\n{children}    </{ty}>\n");
    }
}

/// The FMI 3.0 value references of the variables holding the scalars `names`, sorted,
/// each once (`owner`: each scalar's FMI 3.0 variable).
fn references(owner: &HashMap<&str, u32>, names: &[&str]) -> String {
    let mut vrs: Vec<u32> = names.iter().filter_map(|n| owner.get(n).copied()).collect();
    vrs.sort_unstable();
    vrs.dedup();
    vrs.iter().map(u32::to_string).collect::<Vec<_>>().join(" ")
}

fn write_model_structure(w: &mut String, info: &ModelInfo, view: &View) {
    let _ = writeln!(w, "  <ModelStructure>");
    let owner: HashMap<&str, u32> = view
        .variables
        .iter()
        .flat_map(|v| v.elements.iter().map(move |e| (e.name, v.vr)))
        .collect();
    let scalars = |v: &Variable3| v.elements.clone();
    let inputs = |variables: &'static [crate::Variable]| {
        variables
            .iter()
            .filter(|v| v.causality == Causality::Input)
            .map(|v| v.name)
            .collect::<Vec<_>>()
    };
    let (fmi2_inputs, fmi3_only_inputs) = (inputs(info.variables), inputs(info.fmi3_variables));
    for v in &view.variables {
        let Some(head) = v.head() else { continue };
        if head.causality != Causality::Output {
            continue;
        }
        // An array depends on what any of its elements depends on; `None` (every
        // input) wins over any list.
        let lists: Option<Vec<&str>> = scalars(v)
            .iter()
            .map(|e| e.dependencies.map(|d| d.to_vec()))
            .collect::<Option<Vec<_>>>()
            .map(|l| l.concat());
        match lists {
            None => {
                let _ = writeln!(w, r#"    <Output valueReference="{}"/>"#, v.vr);
            }
            Some(mut names) => {
                // "Depends on every input" holds in both views (ModelInfo::fmi3_variables).
                if !fmi2_inputs.is_empty() && fmi2_inputs.iter().all(|i| names.contains(i)) {
                    names.extend(&fmi3_only_inputs);
                }
                let _ = writeln!(
                    w,
                    r#"    <Output valueReference="{}" dependencies="{}"/>"#,
                    v.vr,
                    references(&owner, &names)
                );
            }
        }
    }
    for v in &view.variables {
        if v.head().is_some_and(|h| h.derivative_of.is_some()) {
            let _ = writeln!(
                w,
                r#"    <ContinuousStateDerivative valueReference="{}"/>"#,
                v.vr
            );
        }
    }
    // The knowns of Initialization Mode: inputs and variables with initial="exact".
    let knowns: Vec<&str> = view
        .variables
        .iter()
        .flat_map(|v| v.elements.iter())
        .filter(|e| e.causality == Causality::Input || e.initial == Some(Initial::Exact))
        .map(|e| e.name)
        .collect();
    let is_state = |v: &Variable3| {
        view.variables.iter().any(|d| {
            d.head()
                .and_then(|h| h.derivative_of)
                .is_some_and(|s| v.elements.iter().any(|e| e.name == s))
        })
    };
    for v in &view.variables {
        let Some(head) = v.head() else { continue };
        let calculated = matches!(head.initial, Some(Initial::Approx | Initial::Calculated));
        let state_or_derivative = head.derivative_of.is_some() || is_state(v);
        if !((calculated && (head.causality == Causality::Output || state_or_derivative))
            || head.causality == Causality::CalculatedParameter)
        {
            continue;
        }
        let names: Vec<&str> = if v.elements.iter().all(|e| e.initial_dependencies.is_some()) {
            v.elements
                .iter()
                .flat_map(|e| e.initial_dependencies.unwrap_or(&[]).iter().copied())
                .collect()
        } else {
            knowns.clone()
        };
        let _ = writeln!(
            w,
            r#"    <InitialUnknown valueReference="{}" dependencies="{}"/>"#,
            v.vr,
            references(&owner, &names)
        );
    }
    let _ = writeln!(w, "  </ModelStructure>");
}
