//! `modelDescription.xml` generated from the variable table.
//!
//! The output is deterministic (no timestamp), so the committed copy under
//! `modelDescription/` can be compared byte for byte by a test.

use crate::variables::{Causality, Initial, ModelInfo, VarKind};
use std::fmt::Write;
use twolink_fmi_schema::escape_xml as escape;

/// SI base-unit exponents (kg, m, s, rad) of the units this project's FMUs use. fmpy's
/// validator wants each `unit` attribute to name a `<Unit>` in `<UnitDefinitions>`: a unit
/// outside this list (a signal table may name any, e.g. `mol%`) is declared without a
/// `<BaseUnit>`, which the standard allows (its meaning is then only its name).
pub(crate) const UNITS: &[(&str, [i32; 4])] = &[
    ("s", [0, 0, 1, 0]),
    ("m", [0, 1, 0, 0]),
    ("kg", [1, 0, 0, 0]),
    ("kg.m2", [1, 2, 0, 0]),
    ("m/s2", [0, 1, -2, 0]),
    ("rad", [0, 0, 0, 1]),
    ("rad/s", [0, 0, -1, 1]),
    ("rad/s2", [0, 0, -2, 1]),
    ("N.m", [1, 2, -2, 0]),
    ("N.m/s", [1, 2, -3, 0]),
    ("N.m.s/rad", [1, 2, -1, -1]),
    ("rad-2", [0, 0, 0, -2]),
    ("1/(N.m)2", [-2, -4, 4, 0]),
];

/// Log categories the glue understands (see `fmi2SetDebugLogging`).
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    (
        "logStatusError",
        "Errors: illegal calls, bad arguments, failed steps",
    ),
    (
        "logStatusWarning",
        "Warnings: recoverable problems (e.g. a QP that did not converge)",
    ),
    (
        "logEvents",
        "Debug messages: initialisation, resets, state handling",
    ),
];

/// Shortest text that parses back to the same f64 (Rust's `{}` for f64 round-trips).
pub(crate) fn real(x: f64) -> String {
    if x == f64::INFINITY {
        "INF".into()
    } else if x == f64::NEG_INFINITY {
        "-INF".into()
    } else {
        format!("{x:?}")
    }
}

/// The complete `modelDescription.xml`: Co-Simulation always; Model Exchange too (same
/// model identifier, same binary, as the Modelica Reference FMUs do) when the table
/// declares state derivatives.
pub fn model_description_xml(info: &ModelInfo) -> String {
    let mut x = String::new();
    let w = &mut x;
    // `write!` into a String cannot fail.
    let _ = writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        w,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{}" guid="{}" description="{}" version="{}" generationTool="{}" variableNamingConvention="{}" numberOfEventIndicators="0">"#,
        escape(info.model_name),
        info.guid(),
        escape(info.description),
        escape(info.version),
        escape(info.generation_tool),
        info.naming_convention.as_str(),
    );
    if info.declares_derivatives() {
        // No events: the integrator may skip fmi2CompletedIntegratorStep.
        let _ = writeln!(
            w,
            r#"  <ModelExchange modelIdentifier="{}" needsExecutionTool="false" completedIntegratorStepNotNeeded="true" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>"#,
            escape(info.model_identifier)
        );
    }
    let _ = writeln!(
        w,
        r#"  <CoSimulation modelIdentifier="{}" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>"#,
        escape(info.model_identifier)
    );

    write_units_and_categories(w, info);

    write_default_experiment(w, info);
    write_vendor_annotation(
        w,
        info.vendor_annotation,
        ("VendorAnnotations", "Tool", "name"),
    );

    // `index` (ModelStructure, `derivative`) is the 1-based position in ModelVariables,
    // not the vr.
    let index_of = |name: &str| {
        info.variables
            .iter()
            .position(|v| v.name == name)
            .map_or(0, |i| i + 1)
    };
    let _ = writeln!(w, "  <ModelVariables>");
    for (i, v) in info.variables.iter().enumerate() {
        let _ = writeln!(w, "    <!-- index {} -->", i + 1);
        let mut attrs = format!(r#"name="{}" valueReference="{}""#, escape(v.name), v.vr);
        if !v.description.is_empty() {
            let _ = write!(attrs, r#" description="{}""#, escape(v.description));
        }
        let _ = write!(
            attrs,
            r#" causality="{}" variability="{}""#,
            v.causality.as_str(),
            v.variability.as_str()
        );
        if let Some(init) = v.initial {
            let _ = write!(attrs, r#" initial="{}""#, init.as_str());
        }
        let element = match v.kind {
            VarKind::Real {
                start,
                unit,
                min,
                max,
                ..
            } => {
                let mut e = String::from("<Real");
                if let Some(u) = unit {
                    let _ = write!(e, r#" unit="{}""#, escape(u));
                }
                if let Some(m) = min {
                    let _ = write!(e, r#" min="{}""#, real(m));
                }
                if let Some(m) = max {
                    let _ = write!(e, r#" max="{}""#, real(m));
                }
                if let Some(s) = start {
                    let _ = write!(e, r#" start="{}""#, real(s));
                }
                if let Some(state) = v.derivative_of {
                    let _ = write!(e, r#" derivative="{}""#, index_of(state));
                }
                e + "/>"
            }
            VarKind::Integer { start, min, max } => {
                let mut e = String::from("<Integer");
                if let Some(m) = min {
                    let _ = write!(e, r#" min="{m}""#);
                }
                if let Some(m) = max {
                    let _ = write!(e, r#" max="{m}""#);
                }
                if let Some(s) = start {
                    let _ = write!(e, r#" start="{s}""#);
                }
                e + "/>"
            }
            VarKind::Boolean { start } => match start {
                Some(s) => format!(r#"<Boolean start="{s}"/>"#),
                None => "<Boolean/>".into(),
            },
            VarKind::String { start } => match start {
                Some(s) => format!(r#"<String start="{}"/>"#, escape(s)),
                None => "<String/>".into(),
            },
        };
        let _ = writeln!(
            w,
            "    <ScalarVariable {attrs}>\n      {element}\n    </ScalarVariable>"
        );
    }
    let _ = writeln!(w, "  </ModelVariables>");

    let states = info.continuous_states();
    let outputs: Vec<String> = info
        .variables
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(i, v)| match v.dependencies {
            None => format!(r#"index="{}""#, i + 1),
            Some(deps) => {
                let list: Vec<String> = deps.iter().map(|d| index_of(d).to_string()).collect();
                format!(r#"index="{}" dependencies="{}""#, i + 1, list.join(" "))
            }
        })
        .collect();
    // The knowns of Initialization Mode: inputs and variables with initial="exact".
    let knowns: Vec<usize> = info
        .variables
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Input || v.initial == Some(Initial::Exact))
        .map(|(i, _)| i + 1)
        .collect();
    let initial_unknowns: Vec<String> = info
        .variables
        .iter()
        .enumerate()
        .filter(|(_, v)| {
            let calculated = matches!(v.initial, Some(Initial::Approx | Initial::Calculated));
            let is_state_or_derivative = states
                .iter()
                .any(|(s, d)| s.name == v.name || d.name == v.name);
            (calculated && (v.causality == Causality::Output || is_state_or_derivative))
                || v.causality == Causality::CalculatedParameter
        })
        .map(|(i, v)| {
            let mut deps: Vec<usize> = match v.initial_dependencies {
                Some(names) => names.iter().map(|d| index_of(d)).collect(),
                None => knowns.clone(),
            };
            deps.sort_unstable();
            let deps: Vec<String> = deps.iter().map(usize::to_string).collect();
            format!(r#"index="{}" dependencies="{}""#, i + 1, deps.join(" "))
        })
        .collect();
    let _ = writeln!(w, "  <ModelStructure>");
    if !outputs.is_empty() {
        let _ = writeln!(w, "    <Outputs>");
        for attrs in &outputs {
            let _ = writeln!(w, r#"      <Unknown {attrs}/>"#);
        }
        let _ = writeln!(w, "    </Outputs>");
    }
    if !states.is_empty() {
        // No `dependencies`: each derivative may depend on every state and input.
        let _ = writeln!(w, "    <Derivatives>");
        for (_, derivative) in &states {
            let _ = writeln!(
                w,
                r#"      <Unknown index="{}"/>"#,
                index_of(derivative.name)
            );
        }
        let _ = writeln!(w, "    </Derivatives>");
    }
    if !initial_unknowns.is_empty() {
        let _ = writeln!(w, "    <InitialUnknowns>");
        for attrs in &initial_unknowns {
            let _ = writeln!(w, r#"      <Unknown {attrs}/>"#);
        }
        let _ = writeln!(w, "    </InitialUnknowns>");
    }
    let _ = writeln!(w, "  </ModelStructure>");
    let _ = writeln!(w, "</fmiModelDescription>");
    x
}

/// `<UnitDefinitions>` (every unit the table uses) and `<LogCategories>`: the same
/// elements in FMI 2.0 and 3.0.
/// `<DefaultExperiment>` from the table (the same element in FMI 2.0 and 3.0).
pub(crate) fn write_default_experiment(w: &mut String, info: &ModelInfo) {
    let d = info.default_experiment;
    let _ = writeln!(
        w,
        r#"  <DefaultExperiment startTime="{}" stopTime="{}" tolerance="{}" stepSize="{}"/>"#,
        real(d.start_time),
        real(d.stop_time),
        real(d.tolerance),
        real(d.step_size)
    );
}

/// A vendor annotation (the table's, or its FMI 3.0 names), if any, under the
/// version's elements: `(list, item, attribute)` = `("VendorAnnotations", "Tool",
/// "name")` in FMI 2.0, `("Annotations", "Annotation", "type")` in FMI 3.0.
pub(crate) fn write_vendor_annotation(
    w: &mut String,
    annotation: Option<&str>,
    (list, item, attribute): (&str, &str, &str),
) {
    let Some(annotation) = annotation else {
        return;
    };
    let tool = twolink_fmi_schema::controller_signals::TOOL;
    let _ = writeln!(w, "  <{list}>");
    let _ = writeln!(w, r#"    <{item} {attribute}="{tool}">"#);
    for line in annotation.lines() {
        let _ = writeln!(w, "      {line}");
    }
    let _ = writeln!(w, "    </{item}>");
    let _ = writeln!(w, "  </{list}>");
}

pub(crate) fn write_units_and_categories(w: &mut String, info: &ModelInfo) {
    // The known units in the table's order, then any other unit in the order of first use.
    let mut used: Vec<&str> = UNITS
        .iter()
        .map(|(u, _)| *u)
        .filter(|u| {
            info.variables
                .iter()
                .any(|v| matches!(v.kind, VarKind::Real { unit: Some(x), .. } if x == *u))
        })
        .collect();
    for v in info.variables {
        if let VarKind::Real { unit: Some(u), .. } = v.kind {
            if !used.contains(&u) {
                used.push(u);
            }
        }
    }
    if !used.is_empty() {
        let _ = writeln!(w, "  <UnitDefinitions>");
        for name in &used {
            match UNITS.iter().find(|(u, _)| u == name) {
                Some((_, [kg, m, s, rad])) => {
                    let mut base = String::new();
                    for (attr, e) in [("kg", kg), ("m", m), ("s", s), ("rad", rad)] {
                        if *e != 0 {
                            let _ = write!(base, r#" {attr}="{e}""#);
                        }
                    }
                    let _ = writeln!(
                        w,
                        r#"    <Unit name="{}">
      <BaseUnit{base}/>
    </Unit>"#,
                        escape(name)
                    );
                }
                None => {
                    let _ = writeln!(w, r#"    <Unit name="{}"/>"#, escape(name));
                }
            }
        }
        let _ = writeln!(w, "  </UnitDefinitions>");
    }

    let _ = writeln!(w, "  <LogCategories>");
    for (name, description) in LOG_CATEGORIES {
        let _ = writeln!(
            w,
            r#"    <Category name="{name}" description="{}"/>"#,
            escape(description)
        );
    }
    let _ = writeln!(w, "  </LogCategories>");
}
