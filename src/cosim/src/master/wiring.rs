//! The resolved wiring of a co-simulation, computed from the model descriptions alone:
//! which value reference drives each input, which outputs are read at a point and which
//! after a step, where each recorded column comes from.

use super::VarRef;
use crate::error::CosimError;
use std::collections::HashMap;
use twolink_fmi_import::model_description::{Causality, ModelDescription, ScalarRef, VarType};
use twolink_fmi_import::{ImportError, Instance};

#[derive(Debug, Clone, PartialEq)]
pub(super) enum Driver {
    /// Latest value of output `output` of instance `instance` (indices into the plans).
    Output { instance: usize, output: usize },
    /// The source with this index.
    Source(usize),
}

#[derive(Debug, Clone, PartialEq)]
pub(super) enum RecordFrom {
    Output(usize),
    Input(usize),
    Real(ScalarRef),
    Integer(String),
}

/// Some of an instance's Real outputs: their scalars (value references, and for FMI 3.0
/// array elements their index) and their slots in the instance's output vector.
#[derive(Debug, Clone, PartialEq, Default)]
pub(super) struct OutputGroup {
    pub(super) vrs: Vec<ScalarRef>,
    pub(super) slots: Vec<usize>,
}

impl OutputGroup {
    /// Read the group's outputs into their slots of `values`.
    pub(super) fn read(&self, inst: &mut Instance, values: &mut [f64]) -> Result<(), CosimError> {
        if self.vrs.is_empty() {
            return Ok(());
        }
        // Read twice per step: a stack buffer for the usual few outputs, so that the
        // loop does not allocate; the heap only for larger groups.
        const ON_STACK: usize = 32;
        let n = self.vrs.len();
        let mut stack = [0.0; ON_STACK];
        let mut heap = Vec::new();
        let buffer = if n <= ON_STACK {
            &mut stack[..n]
        } else {
            heap.resize(n, 0.0);
            &mut heap[..]
        };
        inst.get_reals(&self.vrs, buffer)?;
        for (&slot, &v) in self.slots.iter().zip(buffer.iter()) {
            values[slot] = v;
        }
        Ok(())
    }
}

#[derive(Debug, Clone, PartialEq)]
pub(super) struct InstancePlan {
    pub(super) name: String,
    pub(super) output_names: Vec<String>,
    pub(super) output_vrs: Vec<ScalarRef>,
    /// Outputs with direct feed-through: read at each point after the inputs are set.
    pub(super) direct: OutputGroup,
    /// Outputs read right after each step: those without feed-through, and those with
    /// that something reads at the next point before this instance's inputs are set
    /// (see [`read_after_step`]).
    pub(super) after_step: OutputGroup,
    pub(super) input_vrs: Vec<ScalarRef>,
    pub(super) input_drivers: Vec<Driver>,
    /// `(column index, where the value comes from)`, read before the instance's step.
    pub(super) record: Vec<(usize, RecordFrom)>,
    /// The same, read right after the instance's step from `t_k` (see
    /// [`CoSimulation::record_after_step`]).
    pub(super) record_after: Vec<(usize, RecordFrom)>,
}

/// The resolved wiring of a co-simulation (pure: computed from model descriptions).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Plan {
    pub(super) instances: Vec<InstancePlan>,
    pub(super) labels: Vec<String>,
}

pub(super) fn lookup<'a>(
    descriptions: &'a [(&str, &ModelDescription)],
    r: &VarRef,
) -> Result<
    (
        usize,
        &'a twolink_fmi_import::model_description::ScalarVariable,
    ),
    CosimError,
> {
    let i = descriptions
        .iter()
        .position(|(n, _)| *n == r.instance)
        .ok_or_else(|| CosimError::Experiment {
            what: format!(
                "`{r}` names an instance `{}` that was not added",
                r.instance
            ),
        })?;
    let var = descriptions[i].1.lookup(&r.instance, &r.variable)?;
    Ok((i, var))
}

pub(super) fn require_real(r: &VarRef, t: VarType) -> Result<(), CosimError> {
    if t == VarType::Real {
        Ok(())
    } else {
        Err(ImportError::TypeMismatch {
            instance: r.instance.clone(),
            name: r.variable.clone(),
            found: t.as_str(),
            expected: "only Real variables can be connected or driven here".into(),
        }
        .into())
    }
}

/// `connections` with each one between two whole FMI 3.0 arrays of one length (`a.q` →
/// `b.q_meas`) replaced by its element connections (`a.q[1]` → `b.q_meas[1]`, …); the
/// others are kept as given (and checked as every connection is). An array joined to a
/// scalar, or to an array of another length, is an error.
pub fn element_connections(
    descriptions: &[(&str, &ModelDescription)],
    connections: &[(VarRef, VarRef)],
) -> Result<Vec<(VarRef, VarRef)>, CosimError> {
    let array = |r: &VarRef| {
        descriptions
            .iter()
            .find(|(n, _)| *n == r.instance)
            .and_then(|(_, md)| md.array(&r.variable).map(|a| md.elements(a)))
    };
    let mut out = Vec::with_capacity(connections.len());
    for (from, to) in connections {
        match (array(from), array(to)) {
            (None, None) => out.push((from.clone(), to.clone())),
            (Some(a), Some(b)) if a.len() == b.len() => {
                for (x, y) in a.iter().zip(b) {
                    out.push((
                        VarRef::new(&from.instance, &x.name),
                        VarRef::new(&to.instance, &y.name),
                    ));
                }
            }
            (a, b) => {
                let size = |e: Option<&[twolink_fmi_import::ScalarVariable]>| {
                    e.map_or("a scalar".to_string(), |e| {
                        format!("an array of {}", e.len())
                    })
                };
                return Err(CosimError::Experiment {
                    what: format!(
                        "{from} → {to} joins {} to {}: connect arrays of one length, or \
                         their elements ({from}[1] …)",
                        size(a),
                        size(b)
                    ),
                });
            }
        }
    }
    Ok(out)
}

/// The checks every connection passes, in the master and in the SSP writer alike: both
/// ends name an existing variable, it runs from an output to an input, and both are Real
/// (the master passes Real values only).
pub fn check_connection(
    descriptions: &[(&str, &ModelDescription)],
    from: &VarRef,
    to: &VarRef,
) -> Result<(), CosimError> {
    real_end(
        descriptions,
        from,
        Causality::Output,
        "a connection starts at an output",
    )?;
    real_end(
        descriptions,
        to,
        Causality::Input,
        "a connection ends at an input",
    )?;
    Ok(())
}

/// The Real variable `r` names, which must have `causality` (`wanted` says why).
pub(super) fn real_end<'a>(
    descriptions: &'a [(&str, &ModelDescription)],
    r: &VarRef,
    causality: Causality,
    wanted: &'static str,
) -> Result<
    (
        usize,
        &'a twolink_fmi_import::model_description::ScalarVariable,
    ),
    CosimError,
> {
    let (i, v) = lookup(descriptions, r)?;
    if v.causality != causality {
        return Err(ImportError::Causality {
            instance: r.instance.clone(),
            name: r.variable.clone(),
            found: v.causality.as_str(),
            wanted,
        }
        .into());
    }
    require_real(r, v.var_type)?;
    Ok((i, v))
}

/// Resolve connections, sources and recorded variables against the model descriptions.
///
/// Errors: unknown instance or variable, a connection not from an output to an input,
/// non-Real connected variables, an input driven twice. Whole FMI 3.0 arrays are
/// connected element by element ([`element_connections`]).
pub(super) fn resolve(
    descriptions: &[(&str, &ModelDescription)],
    connections: &[(VarRef, VarRef)],
    source_targets: &[VarRef],
    record: &[(String, VarRef, bool)],
) -> Result<Plan, CosimError> {
    let connections = &element_connections(descriptions, connections)?;
    let mut plans: Vec<InstancePlan> = descriptions
        .iter()
        .map(|(name, md)| {
            let outputs: Vec<_> = md
                .with_causality(Causality::Output)
                .filter(|v| v.var_type == VarType::Real)
                .collect();
            let group = |feedthrough: bool| {
                let (slots, vrs) = outputs
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| v.direct_feedthrough == feedthrough)
                    .map(|(slot, v)| (slot, v.scalar_ref()))
                    .unzip();
                OutputGroup { vrs, slots }
            };
            InstancePlan {
                name: name.to_string(),
                output_names: outputs.iter().map(|v| v.name.clone()).collect(),
                output_vrs: outputs.iter().map(|v| v.scalar_ref()).collect(),
                direct: group(true),
                after_step: group(false),
                input_vrs: Vec::new(),
                input_drivers: Vec::new(),
                record: Vec::new(),
                record_after: Vec::new(),
            }
        })
        .collect();
    let mut driven: HashMap<VarRef, String> = HashMap::new();

    let mut add_input = |plans: &mut Vec<InstancePlan>,
                         to: &VarRef,
                         driver: Driver,
                         by: String|
     -> Result<(), CosimError> {
        let (ti, tv) = real_end(
            descriptions,
            to,
            Causality::Input,
            "only an input can be driven",
        )?;
        if let Some(first) = driven.get(to) {
            return Err(CosimError::InputDrivenTwice {
                instance: to.instance.clone(),
                name: to.variable.clone(),
                first: first.clone(),
                second: by,
            });
        }
        driven.insert(to.clone(), by);
        plans[ti].input_vrs.push(tv.scalar_ref());
        plans[ti].input_drivers.push(driver);
        Ok(())
    };

    for (from, to) in connections {
        check_connection(descriptions, from, to)?;
        let (fi, _) = lookup(descriptions, from)?;
        let output = plans[fi]
            .output_names
            .iter()
            .position(|n| *n == from.variable)
            .expect("Real outputs are all in the plan");
        add_input(
            &mut plans,
            to,
            Driver::Output {
                instance: fi,
                output,
            },
            format!("connection from {from}"),
        )?;
    }
    for (s, to) in source_targets.iter().enumerate() {
        add_input(&mut plans, to, Driver::Source(s), "a source".to_string())?;
    }

    let mut labels = Vec::with_capacity(record.len());
    for (col, (label, r, after)) in record.iter().enumerate() {
        if labels.contains(label) || label == "time" {
            return Err(CosimError::Experiment {
                what: format!("column label `{label}` is used twice"),
            });
        }
        labels.push(label.clone());
        let (i, v) = lookup(descriptions, r)?;
        let from = match v.var_type {
            VarType::Real => {
                if let Some(o) = plans[i].output_names.iter().position(|n| *n == v.name) {
                    RecordFrom::Output(o)
                } else if let Some(j) = plans[i]
                    .input_vrs
                    .iter()
                    .position(|&s| s == v.scalar_ref() && v.causality == Causality::Input)
                {
                    RecordFrom::Input(j)
                } else {
                    RecordFrom::Real(v.scalar_ref())
                }
            }
            VarType::Integer | VarType::Enumeration => RecordFrom::Integer(v.name.clone()),
            other => {
                return Err(ImportError::TypeMismatch {
                    instance: r.instance.clone(),
                    name: r.variable.clone(),
                    found: other.as_str(),
                    expected: "only Real and Integer variables can be recorded".into(),
                }
                .into())
            }
        };
        if *after {
            plans[i].record_after.push((col, from));
        } else {
            plans[i].record.push((col, from));
        }
    }
    Ok(Plan {
        instances: plans,
        labels,
    })
}

/// Labels for "record every Real input and output": the bare variable name when it is
/// unique among the recorded variables, `instance.variable` otherwise.
pub(super) fn default_record(
    descriptions: &[(&str, &ModelDescription)],
) -> Vec<(String, VarRef, bool)> {
    let mut refs = Vec::new();
    for (name, md) in descriptions {
        for v in md.variables.iter().filter(|v| {
            v.var_type == VarType::Real
                && matches!(v.causality, Causality::Input | Causality::Output)
        }) {
            refs.push(VarRef::new(name, &v.name));
        }
    }
    let mut count: HashMap<&str, usize> = HashMap::new();
    for r in &refs {
        *count.entry(r.variable.as_str()).or_default() += 1;
    }
    refs.iter()
        .map(|r| {
            let label = if count[r.variable.as_str()] == 1 {
                r.variable.clone()
            } else {
                r.to_string()
            };
            (label, r.clone(), false)
        })
        .collect()
}

/// Add to each instance's `after_step` group the feed-through outputs that are read at a
/// communication point before that instance's inputs are set there: those connected to
/// an instance visited no later than it, and — when a source is a function, which may
/// read any output — all of them. The others are read only after the inputs are set, so
/// the FMU never computes them from stale inputs (for the MPC FMU: a wasted QP solve).
pub(super) fn read_after_step(plan: &mut Plan, any_function_source: bool) {
    let n = plan.instances.len();
    for j in 0..n {
        let read_early = |slot: usize| {
            any_function_source
                || plan.instances[..=j].iter().any(|p| {
                    p.input_drivers.iter().any(|d| {
                        matches!(d, Driver::Output { instance, output } if *instance == j && *output == slot)
                    })
                })
        };
        let early: Vec<(usize, ScalarRef)> = plan.instances[j]
            .direct
            .slots
            .iter()
            .zip(&plan.instances[j].direct.vrs)
            .filter(|(slot, _)| read_early(**slot))
            .map(|(slot, vr)| (*slot, *vr))
            .collect();
        let group = &mut plan.instances[j].after_step;
        for (slot, vr) in early {
            group.slots.push(slot);
            group.vrs.push(vr);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn md(identifier: &str, vars: &[(&str, u32, &str, &str)]) -> ModelDescription {
        let mut xml = format!(
            r#"<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" guid="g">
               <CoSimulation modelIdentifier="{identifier}"/><ModelVariables>"#
        );
        for (name, vr, causality, ty) in vars {
            xml.push_str(&format!(
                r#"<ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}"><{ty}/></ScalarVariable>"#
            ));
        }
        xml.push_str("</ModelVariables></fmiModelDescription>");
        ModelDescription::parse(&xml, identifier).unwrap()
    }

    fn plant() -> ModelDescription {
        md(
            "plant",
            &[
                ("tau1", 0, "input", "Real"),
                ("tau2", 1, "input", "Real"),
                ("q1", 2, "output", "Real"),
                ("q2", 3, "output", "Real"),
                ("m1", 4, "parameter", "Real"),
            ],
        )
    }

    fn mpc() -> ModelDescription {
        md(
            "mpc",
            &[
                ("q1_meas", 10, "input", "Real"),
                ("q2_meas", 11, "input", "Real"),
                ("q1_ref", 12, "input", "Real"),
                ("tau1", 13, "output", "Real"),
                ("tau2", 14, "output", "Real"),
                ("status", 15, "output", "Integer"),
            ],
        )
    }

    fn scalars(vrs: &[u32]) -> Vec<ScalarRef> {
        vrs.iter().map(|&vr| ScalarRef::from(vr)).collect()
    }

    fn conn(a: &str, b: &str) -> (VarRef, VarRef) {
        (VarRef::parse(a).unwrap(), VarRef::parse(b).unwrap())
    }

    #[test]
    fn closed_loop_wiring_resolves_to_value_references() {
        let (p, m) = (plant(), mpc());
        let d = [("mpc", &m), ("plant", &p)];
        let connections = [
            conn("plant.q1", "mpc.q1_meas"),
            conn("plant.q2", "mpc.q2_meas"),
            conn("mpc.tau1", "plant.tau1"),
            conn("mpc.tau2", "plant.tau2"),
        ];
        let sources = [VarRef::new("mpc", "q1_ref")];
        let record = default_record(&d);
        let labels: Vec<_> = record.iter().map(|(l, _, _)| l.as_str()).collect();
        // tau1/tau2 exist in both: qualified; the rest bare; Integer not recorded.
        assert_eq!(
            labels,
            [
                "q1_meas",
                "q2_meas",
                "q1_ref",
                "mpc.tau1",
                "mpc.tau2",
                "plant.tau1",
                "plant.tau2",
                "q1",
                "q2"
            ]
        );
        let plan = resolve(&d, &connections, &sources, &record).unwrap();
        let (pm, pp) = (&plan.instances[0], &plan.instances[1]);
        assert_eq!(pm.input_vrs, scalars(&[10, 11, 12]));
        assert_eq!(
            pm.input_drivers,
            [
                Driver::Output {
                    instance: 1,
                    output: 0
                },
                Driver::Output {
                    instance: 1,
                    output: 1
                },
                Driver::Source(0)
            ]
        );
        assert_eq!(pm.output_vrs, scalars(&[13, 14])); // Integer output not cached
        assert_eq!(pp.input_vrs, scalars(&[0, 1]));
        assert_eq!(pp.output_names, ["q1", "q2"]);
        assert_eq!(
            pp.record,
            [
                (5, RecordFrom::Input(0)),
                (6, RecordFrom::Input(1)),
                (7, RecordFrom::Output(0)),
                (8, RecordFrom::Output(1))
            ]
        );
    }

    #[test]
    fn record_after_step_and_label_clashes() {
        let (p, m) = (plant(), mpc());
        let d = [("mpc", &m), ("plant", &p)];
        let record = vec![
            ("tau1".to_string(), VarRef::new("plant", "tau1"), false),
            ("status".to_string(), VarRef::new("mpc", "status"), true),
            ("u".to_string(), VarRef::new("mpc", "tau1"), true),
        ];
        let plan = resolve(&d, &[conn("mpc.tau1", "plant.tau1")], &[], &record).unwrap();
        assert_eq!(plan.labels, ["tau1", "status", "u"]);
        assert_eq!(
            plan.instances[0].record_after,
            [
                (1, RecordFrom::Integer("status".into())),
                (2, RecordFrom::Output(0))
            ]
        );
        assert_eq!(plan.instances[1].record, [(0, RecordFrom::Input(0))]);
        let twice = vec![
            ("x".to_string(), VarRef::new("plant", "q1"), false),
            ("x".to_string(), VarRef::new("plant", "q2"), false),
        ];
        let e = resolve(&d, &[], &[], &twice).unwrap_err().to_string();
        assert!(e.contains("`x` is used twice"), "{e}");
        let time = vec![("time".to_string(), VarRef::new("plant", "q1"), false)];
        assert!(resolve(&d, &[], &[], &time).is_err());
    }

    #[test]
    fn wiring_errors_are_named() {
        let (p, m) = (plant(), mpc());
        let d = [("mpc", &m), ("plant", &p)];
        let err = |c: &[(VarRef, VarRef)], s: &[VarRef]| resolve(&d, c, s, &[]).unwrap_err();

        let e = err(&[conn("plant.q3", "mpc.q1_meas")], &[]);
        assert!(
            matches!(&e, CosimError::Import(ImportError::UnknownVariable { name, .. }) if name == "q3"),
            "{e}"
        );

        let e = err(&[conn("plant.tau1", "mpc.q1_meas")], &[]).to_string();
        assert!(
            e.contains("plant.tau1") && e.contains("starts at an output"),
            "{e}"
        );

        let e = err(&[conn("plant.q1", "plant.m1")], &[]).to_string();
        assert!(e.contains("plant.m1") && e.contains("parameter"), "{e}");

        let e = err(&[conn("mpc.status", "plant.tau1")], &[]).to_string();
        assert!(e.contains("Integer"), "{e}");

        let e = err(
            &[conn("mpc.tau1", "plant.tau1")],
            &[VarRef::new("plant", "tau1")],
        )
        .to_string();
        assert!(
            e.contains("plant.tau1 is driven twice") && e.contains("connection from mpc.tau1"),
            "{e}"
        );

        let e = err(&[conn("ctrl.u", "plant.tau1")], &[]).to_string();
        assert!(e.contains("`ctrl`"), "{e}");

        assert!(VarRef::parse("nodot").is_err());
        assert!(VarRef::parse(".x").is_err());
        assert_eq!(VarRef::parse("a.b.c").unwrap(), VarRef::new("a", "b.c"));
    }
}
