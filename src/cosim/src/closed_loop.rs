//! The closed loop of any plant and controller FMU, wired by names or explicitly.
//!
//! By names: a controller that carries a signal map ([`ControllerSignals`], the twolink
//! MPC FMU's vendor annotation) is wired by it — plant output `signal` → controller
//! input `measurement`, controller output `command` → plant input `signal`, whatever the
//! names look like (`boom.end[1]` → `boom.end[1].meas`); every signal of the map must be
//! a Real output (measured) or input (manipulated) of the plant. Without a map, the
//! project's suffix convention stands in for one ([`signal_map`]): each Real output `y`
//! of the plant feeds the controller's Real input `y_meas`, and each Real output `u` of
//! the controller feeds the plant's Real input `u`. Explicit connections (`A.x=B.y`: output `x` of instance `A` to input
//! `y` of instance `B`) replace either, and are checked as the master checks every
//! connection ([`check_connection`]). The same wiring serves the master ([`run`]) and the
//! SSP writer ([`crate::ssp`]).

use crate::error::CosimError;
use crate::master::{
    check_connection, element_connections, CoSimulation, Coupling, Experiment, RowSink, Source,
    Trajectory, VarRef,
};
use std::path::Path;
use twolink_fmi_import::model_description::{
    Causality, ControllerSignals, Manipulated, Measured, ModelDescription, VarType,
};
use twolink_fmi_import::setting::Setting;
use twolink_fmi_import::Fmu;

/// Instance names of the two FMUs (in `--connect`, `--set` and CSV labels).
pub const PLANT: &str = "plant";
pub const CONTROLLER: &str = "mpc";

fn real_names(md: &ModelDescription, causality: Causality) -> impl Iterator<Item = &str> {
    md.with_causality(causality)
        .filter(|v| v.var_type == VarType::Real)
        .map(|v| v.name.as_str())
}

/// The plant's Real variable of `causality` that a controller's `signal` names: the one
/// of that name, else the one element of a one-dimensional FMI 3.0 array whose name
/// and 1-based index spell the signal (`q[1]` for `q1`). `None` when there is none, or
/// more than one element spells it.
pub fn plant_variable<'m>(
    plant: &'m ModelDescription,
    causality: Causality,
    signal: &str,
) -> Option<&'m str> {
    let candidates = || {
        plant
            .with_causality(causality)
            .filter(|v| v.var_type == VarType::Real)
    };
    if let Some(v) = candidates().find(|v| v.name == signal) {
        return Some(&v.name);
    }
    let mut spelled = candidates().filter(|v| {
        plant.array_of(v).is_some_and(|a| {
            a.dimensions.len() == 1
                && v.element
                    .is_some_and(|e| format!("{}{}", a.name, e.index + 1) == signal)
        })
    });
    match (spelled.next(), spelled.next()) {
        (Some(v), None) => Some(&v.name),
        _ => None,
    }
}

/// What a signal of a controller's map names on the plant: a Real variable of
/// `causality` ([`plant_variable`]), or a whole FMI 3.0 array of such (wired element by
/// element).
fn plant_signal<'m>(
    plant: &'m ModelDescription,
    causality: Causality,
    signal: &'m str,
) -> Option<&'m str> {
    plant_variable(plant, causality, signal).or_else(|| {
        let array = plant.array(signal)?;
        let elements = plant.elements(array);
        elements
            .iter()
            .all(|v| v.causality == causality && v.var_type == VarType::Real)
            .then_some(signal)
    })
}

/// The controller's signal map: its own ([`ControllerSignals`]), or for a controller
/// without one the suffix convention read off its variables: each Real input `y_meas`
/// measures signal `y` (reference `y_ref`, the reference in use `y_ref_active`, soft
/// bounds `y_min`, `y_max`, scale `y_scale`), each Real output `u` may command plant
/// input `u` (bounds `u_min`, `u_max`, rate bound `du_max`, scale `u_scale`, start
/// `u_start`). The convention names no weights (those roles are empty), and a name it
/// gives need not exist: whoever reads a role checks the controller has that variable.
pub fn signal_map(controller: &ModelDescription) -> ControllerSignals {
    if let Some(map) = &controller.controller_signals {
        return map.clone();
    }
    let measured = real_names(controller, Causality::Input)
        .filter_map(|meas| {
            let y = meas.strip_suffix("_meas")?;
            Some(Measured {
                signal: y.to_string(),
                measurement: meas.to_string(),
                reference: format!("{y}_ref"),
                reference_active: format!("{y}_ref_active"),
                min: format!("{y}_min"),
                max: format!("{y}_max"),
                scale: format!("{y}_scale"),
                weight: String::new(),
            })
        })
        .collect();
    let manipulated = real_names(controller, Causality::Output)
        .map(|u| Manipulated {
            signal: u.to_string(),
            command: u.to_string(),
            min: format!("{u}_min"),
            max: format!("{u}_max"),
            rate_max: format!("d{u}_max"),
            scale: format!("{u}_scale"),
            start: format!("{u}_start"),
            weight: String::new(),
            rate_weight: String::new(),
        })
        .collect();
    ControllerSignals {
        measured,
        manipulated,
    }
}

/// The by-name wiring, by the controller's [`signal_map`]: plant output `signal` →
/// controller input `measurement`, controller output `command` → plant input `signal`;
/// in the order of the plant's outputs (the map's measured signals), then the
/// controller's outputs (its manipulated ones). The controller's own map must fit the
/// plant; of the convention's, the signals the plant has are wired.
pub fn connect_by_name(
    plant: &ModelDescription,
    controller: &ModelDescription,
) -> Result<Vec<(VarRef, VarRef)>, CosimError> {
    if let Some(map) = &controller.controller_signals {
        return connect_by_map(plant, map);
    }
    let map = signal_map(controller);
    let measurements = real_names(plant, Causality::Output).filter_map(|y| {
        let m = map
            .measured
            .iter()
            .find(|m| plant_variable(plant, Causality::Output, &m.signal) == Some(y))?;
        Some((
            VarRef::new(PLANT, y),
            VarRef::new(CONTROLLER, &m.measurement),
        ))
    });
    let moves = map.manipulated.iter().filter_map(|m| {
        let u = plant_variable(plant, Causality::Input, &m.signal)?;
        Some((VarRef::new(CONTROLLER, &m.command), VarRef::new(PLANT, u)))
    });
    Ok(measurements.chain(moves).collect())
}

/// The wiring a controller's signal map gives; an error naming the signals the plant
/// lacks (the loop would run on a measurement or a plant input left at its start).
fn connect_by_map(
    plant: &ModelDescription,
    map: &ControllerSignals,
) -> Result<Vec<(VarRef, VarRef)>, CosimError> {
    let plant_outputs: Vec<&str> = real_names(plant, Causality::Output).collect();
    let plant_inputs: Vec<&str> = real_names(plant, Causality::Input).collect();
    let missing_outputs: Vec<&str> = map
        .measured
        .iter()
        .map(|m| m.signal.as_str())
        .filter(|y| plant_signal(plant, Causality::Output, y).is_none())
        .collect();
    let missing_inputs: Vec<&str> = map
        .manipulated
        .iter()
        .map(|m| m.signal.as_str())
        .filter(|u| plant_signal(plant, Causality::Input, u).is_none())
        .collect();
    if !missing_outputs.is_empty() || !missing_inputs.is_empty() {
        let mut what = Vec::new();
        if !missing_outputs.is_empty() {
            what.push(format!(
                "it measures {} (plant Real outputs: {})",
                quoted(&missing_outputs),
                plant_outputs.join(", ")
            ));
        }
        if !missing_inputs.is_empty() {
            what.push(format!(
                "it drives {} (plant Real inputs: {})",
                quoted(&missing_inputs),
                plant_inputs.join(", ")
            ));
        }
        return Err(CosimError::Experiment {
            what: format!(
                "the controller's signals are not the plant's: {}; connect with --connect \
                 A.x=B.y",
                what.join("; ")
            ),
        });
    }
    // Every signal was found above.
    let plant_name = |causality, signal| plant_signal(plant, causality, signal).unwrap_or(signal);
    let measurements = map.measured.iter().map(|m| {
        (
            VarRef::new(PLANT, plant_name(Causality::Output, &m.signal)),
            VarRef::new(CONTROLLER, &m.measurement),
        )
    });
    let moves = map.manipulated.iter().map(|m| {
        (
            VarRef::new(CONTROLLER, &m.command),
            VarRef::new(PLANT, plant_name(Causality::Input, &m.signal)),
        )
    });
    Ok(measurements.chain(moves).collect())
}

fn quoted(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Parse `A.x=B.y` (output `A.x` drives input `B.y`).
/// The `=` is the first one outside brackets and quotes (a Q-name such as `'a=b'` may
/// hold one); each end may be quoted or escaped as in
/// [`twolink_fmi_schema::names::split_assignment`].
pub fn parse_connection(text: &str) -> Result<(VarRef, VarRef), CosimError> {
    let (from, to) = twolink_fmi_schema::names::split_assignment(text).ok_or_else(|| {
        CosimError::Experiment {
            what: format!("connection `{text}` is not of the form A.output=B.input"),
        }
    })?;
    let to = twolink_fmi_schema::names::clean_name(to);
    Ok((VarRef::parse(&from)?, VarRef::parse(&to)?))
}

/// The wiring to use: `explicit` if any, else by names; an error when that leaves a
/// direction of the loop open.
pub fn wiring(
    plant: &ModelDescription,
    controller: &ModelDescription,
    explicit: &[(VarRef, VarRef)],
) -> Result<Vec<(VarRef, VarRef)>, CosimError> {
    let descriptions = [(PLANT, plant), (CONTROLLER, controller)];
    let connections = if explicit.is_empty() {
        element_connections(&descriptions, &connect_by_name(plant, controller)?)?
    } else {
        // Each one checked first: a name the FMUs do not have is reported as such, not
        // as an open loop.
        let connections = element_connections(&descriptions, explicit)?;
        for (from, to) in &connections {
            check_connection(&descriptions, from, to)?;
        }
        connections
    };
    let feeds = |from: &str| connections.iter().any(|(a, _)| a.instance == from);
    if !feeds(PLANT) || !feeds(CONTROLLER) {
        return Err(CosimError::Experiment {
            what: format!(
                "the loop is open: {} (plant outputs: {}; controller inputs: {}; controller \
                 outputs: {}; plant inputs: {}); connect by names (plant output y → \
                 controller input y_meas, controller output u → plant input u) or give \
                 --connect A.x=B.y",
                if feeds(PLANT) {
                    "nothing goes from the controller to the plant"
                } else {
                    "nothing goes from the plant to the controller"
                },
                real_names(plant, Causality::Output)
                    .collect::<Vec<_>>()
                    .join(", "),
                real_names(controller, Causality::Input)
                    .collect::<Vec<_>>()
                    .join(", "),
                real_names(controller, Causality::Output)
                    .collect::<Vec<_>>()
                    .join(", "),
                real_names(plant, Causality::Input)
                    .collect::<Vec<_>>()
                    .join(", "),
            ),
        });
    }
    Ok(connections)
}

/// What [`run`] co-simulates.
pub struct ClosedLoop<'a> {
    pub plant: &'a Path,
    pub controller: &'a Path,
    /// Explicit connections; empty: by names.
    pub connections: Vec<(VarRef, VarRef)>,
    /// `(instance, name, value)`, set in order before initialisation.
    pub settings: Vec<(String, String, Setting)>,
    /// Sources of the controller's references ([`references`]) by name; the others keep
    /// their start values.
    pub references: Vec<(String, Source)>,
    /// Controller outputs left out of the trajectory (a wall-clock solve time would
    /// make it irreproducible).
    pub unrecorded: Vec<String>,
    pub coupling: Coupling,
}

/// The controller's references: its Real inputs that no connection drives, in the
/// order of its model description.
pub fn references<'m>(
    controller: &'m ModelDescription,
    connections: &[(VarRef, VarRef)],
) -> Vec<&'m str> {
    real_names(controller, Causality::Input)
        .filter(|v| {
            !connections
                .iter()
                .any(|(_, to)| to.instance == CONTROLLER && to.variable == *v)
        })
        .collect()
}

/// Run the loop: the controller is visited first at each point (with
/// [`Coupling::FeedThrough`] its move from the plant's output at `t_k` reaches the
/// plant at `t_k`). Columns: the plant's Real inputs and outputs, the controller's
/// references ([`references`]), then its Real and Integer outputs that no connection
/// reads (its diagnostics, read with the move on the same row) but the unrecorded ones,
/// each under its bare name (`instance.name` if taken).
pub fn run(
    closed_loop: ClosedLoop<'_>,
    experiment: &Experiment,
    progress: impl FnMut(usize, usize),
) -> Result<Trajectory, CosimError> {
    Ok(loaded(closed_loop)?.run(experiment, progress)?.trajectory)
}

/// As [`run`], the rows streamed to `sink` (e.g. a CSV file) instead of collected:
/// memory does not grow with the number of steps.
pub fn run_into(
    closed_loop: ClosedLoop<'_>,
    experiment: &Experiment,
    sink: &mut dyn RowSink,
    progress: impl FnMut(usize, usize),
) -> Result<(), CosimError> {
    loaded(closed_loop)?.run_into(experiment, sink, progress)?;
    Ok(())
}

/// The co-simulation of [`run`] with its FMUs loaded, ready to run (the instances keep
/// their libraries loaded).
fn loaded(closed_loop: ClosedLoop<'_>) -> Result<CoSimulation, CosimError> {
    let controller_import = Fmu::load(closed_loop.controller)?;
    let plant_import = Fmu::load(closed_loop.plant)?;
    cosimulation(&plant_import, &controller_import, closed_loop)
}

/// The co-simulation [`run`] runs, on FMUs already loaded (a caller that runs many loops
/// of one pair loads it once): instances made, `closed_loop.settings` applied, wired and
/// its columns recorded; the caller may record more before running it.
pub fn cosimulation(
    plant_import: &Fmu,
    controller_import: &Fmu,
    closed_loop: ClosedLoop<'_>,
) -> Result<CoSimulation, CosimError> {
    let connections = wiring(
        plant_import.model_description(),
        controller_import.model_description(),
        &closed_loop.connections,
    )?;
    // With logging on: an FMU may send its reasons only then (PythonFMU's do), and an
    // error must carry them; the sink keeps a bounded log.
    let mut controller = controller_import.instantiate(CONTROLLER, true)?;
    let mut plant = plant_import.instantiate(PLANT, true)?;
    for (instance, name, value) in closed_loop.settings {
        let target = match instance.as_str() {
            PLANT => &mut plant,
            CONTROLLER => &mut controller,
            other => {
                return Err(CosimError::Experiment {
                    what: format!(
                        "setting for unknown instance `{other}` ({PLANT} or {CONTROLLER})"
                    ),
                })
            }
        };
        target.apply(&[(name, value)])?;
    }
    let mut columns: Vec<(String, String)> = Vec::new();
    let push = |columns: &mut Vec<(String, String)>, instance: &str, v: &str| {
        let label = if columns.iter().any(|(l, _)| l == v) {
            format!("{instance}.{v}")
        } else {
            v.to_string()
        };
        columns.push((label, format!("{instance}.{v}")));
    };
    let pmd = plant_import.model_description();
    for v in real_names(pmd, Causality::Input).chain(real_names(pmd, Causality::Output)) {
        push(&mut columns, PLANT, v);
    }
    let cmd = controller_import.model_description();
    for v in references(cmd, &connections) {
        push(&mut columns, CONTROLLER, v);
    }
    let diagnostics = cmd.with_causality(Causality::Output).filter(|v| {
        matches!(v.var_type, VarType::Real | VarType::Integer)
            && !closed_loop.unrecorded.contains(&v.name)
            && !connections
                .iter()
                .any(|(from, _)| from.instance == CONTROLLER && from.variable == v.name)
    });
    for v in diagnostics {
        push(&mut columns, CONTROLLER, &v.name);
    }
    let mut sim = CoSimulation::new();
    sim.set_coupling(closed_loop.coupling);
    sim.add_instance(controller)?;
    sim.add_instance(plant)?;
    for (from, to) in &connections {
        sim.connect(&from.to_string(), &to.to_string())?;
    }
    for (name, source) in closed_loop.references {
        sim.set_source(&format!("{CONTROLLER}.{name}"), source)?;
    }
    for (label, var) in &columns {
        sim.record(label, var)?;
    }
    Ok(sim)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn md(vars: &[(&str, &str, &str)]) -> ModelDescription {
        let mut xml = String::from(
            r#"<fmiModelDescription fmiVersion="2.0" modelName="m" guid="g"><CoSimulation modelIdentifier="m"/><ModelVariables>"#,
        );
        for (i, (name, causality, ty)) in vars.iter().enumerate() {
            xml.push_str(&format!(
                r#"<ScalarVariable name="{name}" valueReference="{i}" causality="{causality}"><{ty}/></ScalarVariable>"#
            ));
        }
        xml.push_str("</ModelVariables></fmiModelDescription>");
        ModelDescription::parse(&xml, "m").unwrap()
    }

    #[test]
    fn by_name_wiring_follows_the_meas_convention() {
        let plant = md(&[
            ("heater", "input", "Real"),
            ("temperature", "output", "Real"),
            ("flow", "output", "Real"),
            ("mode", "input", "Integer"),
        ]);
        let controller = md(&[
            ("temperature_meas", "input", "Real"),
            ("temperature_ref", "input", "Real"),
            ("heater", "output", "Real"),
            ("qp_status", "output", "Real"),
        ]);
        let c: Vec<String> = connect_by_name(&plant, &controller)
            .unwrap()
            .iter()
            .map(|(a, b)| format!("{a}={b}"))
            .collect();
        assert_eq!(
            c,
            [
                "plant.temperature=mpc.temperature_meas",
                "mpc.heater=plant.heater"
            ]
        );
        let explicit = [parse_connection("plant.flow = mpc.temperature_meas").unwrap()];
        let e = wiring(&plant, &controller, &explicit)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("nothing goes from the controller to the plant"),
            "{e}"
        );
        let open = wiring(&plant, &md(&[("x", "input", "Real")]), &[]).unwrap_err();
        assert!(open.to_string().contains("the loop is open"), "{open}");
        assert!(parse_connection("plant.y").is_err());
        // A name neither FMU has is named, not reported as an open loop.
        let unknown = [
            parse_connection("plant.temprature=mpc.temperature_meas").unwrap(),
            parse_connection("mpc.heater=plant.heater").unwrap(),
        ];
        let e = wiring(&plant, &controller, &unknown)
            .unwrap_err()
            .to_string();
        assert_eq!(e, "plant has no variable named `temprature`");
    }

    /// A controller with a signal map, as the MPC FMU writes it.
    fn mapped_controller(measured: &str, manipulated: &str) -> ModelDescription {
        let xml = format!(
            r#"<fmiModelDescription fmiVersion="2.0" modelName="c" guid="g" variableNamingConvention="structured"><CoSimulation modelIdentifier="c"/>
            <VendorAnnotations><Tool name="twolink"><ControllerSignals>
            <Measured signal="{measured}" measurement="a.meas" reference="a.ref" referenceActive="a.ref" min="a.ref" max="a.ref" scale="a.ref" weight="a.ref"/>
            <Manipulated signal="{manipulated}" command="{manipulated}" min="a.ref" max="a.ref" rateMax="a.ref" scale="a.ref" start="a.ref" weight="a.ref" rateWeight="a.ref"/>
            </ControllerSignals></Tool></VendorAnnotations>
            <ModelVariables>
            <ScalarVariable name="a.meas" valueReference="1" causality="input"><Real start="0"/></ScalarVariable>
            <ScalarVariable name="a.ref" valueReference="2" causality="input"><Real start="0"/></ScalarVariable>
            <ScalarVariable name="{manipulated}" valueReference="3" causality="output"><Real/></ScalarVariable>
            </ModelVariables></fmiModelDescription>"#
        );
        ModelDescription::parse(&xml, "c").unwrap()
    }

    #[test]
    fn a_controllers_signal_map_wires_any_names() {
        let plant = md(&[
            ("der(x,2)", "input", "Real"),
            ("boom.end[1]", "output", "Real"),
        ]);
        let controller = mapped_controller("boom.end[1]", "der(x,2)");
        let c: Vec<String> = wiring(&plant, &controller, &[])
            .unwrap()
            .iter()
            .map(|(a, b)| format!("{a}={b}"))
            .collect();
        assert_eq!(
            c,
            [
                "plant.boom.end[1]=mpc.a.meas",
                "mpc.der(x,2)=plant.der(x,2)"
            ]
        );
        // A signal the plant lacks is named (it would leave a measurement unconnected).
        let e = wiring(&plant, &mapped_controller("boom.tip[1]", "der(x,2)"), &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("it measures `boom.tip[1]` (plant Real outputs: boom.end[1])"),
            "{e}"
        );
        // A map that names a variable the controller does not have is refused on reading.
        let xml = r#"<fmiModelDescription fmiVersion="2.0" modelName="c" guid="g"><CoSimulation modelIdentifier="c"/><VendorAnnotations><Tool name="twolink"><ControllerSignals><Manipulated signal="u" command="v" min="v" max="v" rateMax="v" scale="v" start="v" weight="v" rateWeight="v"/></ControllerSignals></Tool></VendorAnnotations><ModelVariables/></fmiModelDescription>"#;
        let e = ModelDescription::parse(xml, "c").unwrap_err().to_string();
        assert!(
            e.contains("names `v` as its command, which is no variable"),
            "{e}"
        );
        // Connection text: the first free `=`, quoted ends.
        let (a, b) = parse_connection(r#"plant.'a=b'="mpc.x,y""#).unwrap();
        assert_eq!((a.variable.as_str(), b.variable.as_str()), ("'a=b'", "x,y"));
    }

    fn fmi3_plant(variables: &str) -> ModelDescription {
        let xml = format!(
            r#"<fmiModelDescription fmiVersion="3.0" modelName="p" instantiationToken="t"><CoSimulation modelIdentifier="p"/><ModelVariables>{variables}</ModelVariables></fmiModelDescription>"#
        );
        ModelDescription::parse(&xml, "p").unwrap()
    }

    #[test]
    fn a_signal_names_the_array_element_that_spells_it() {
        let plant = fmi3_plant(
            r#"<Float64 name="tau" valueReference="1" causality="input" start="0 0"><Dimension start="2"/></Float64>
               <Float64 name="q" valueReference="2" causality="output"><Dimension start="12"/></Float64>
               <Float64 name="q1" valueReference="3" causality="output"><Dimension start="2"/></Float64>
               <Float64 name="A" valueReference="4" causality="output"><Dimension start="2"/><Dimension start="2"/></Float64>
               <Float64 name="x2" valueReference="5" causality="output"/>
               <Float64 name="x" valueReference="6" causality="output"><Dimension start="2"/></Float64>"#,
        );
        let find = |causality, signal| plant_variable(&plant, causality, signal);
        assert_eq!(find(Causality::Input, "tau2"), Some("tau[2]"));
        assert_eq!(find(Causality::Input, "tau[1]"), Some("tau[1]"));
        assert_eq!(find(Causality::Output, "tau1"), None); // an input, not an output
        assert_eq!(find(Causality::Output, "q3"), Some("q[3]"));
        // q[12] and q1[2] both spell q12: neither is taken.
        assert_eq!(find(Causality::Output, "q12"), None);
        // Matrices have no flat spelling; a variable of the very name wins.
        assert_eq!(find(Causality::Output, "A12"), None);
        assert_eq!(find(Causality::Output, "x2"), Some("x2"));
        // The MPC's map for the FMI 2.0 plant wires the FMI 3.0 one.
        let controller = mapped_controller("q3", "tau2");
        let c: Vec<String> = wiring(&plant, &controller, &[])
            .unwrap()
            .iter()
            .map(|(a, b)| format!("{a}={b}"))
            .collect();
        assert_eq!(c, ["plant.q[3]=mpc.a.meas", "mpc.tau2=plant.tau[2]"]);
        let e = wiring(&plant, &mapped_controller("q12", "tau2"), &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("it measures `q12`"), "{e}");
    }

    #[test]
    fn whole_arrays_connect_element_by_element() {
        let plant = fmi3_plant(
            r#"<Float64 name="tau" valueReference="1" causality="input" start="0 0"><Dimension start="2"/></Float64>
               <Float64 name="q" valueReference="2" causality="output"><Dimension start="2"/></Float64>
               <Float64 name="x" valueReference="3" causality="output"/>"#,
        );
        let controller = ModelDescription::parse(
            r#"<fmiModelDescription fmiVersion="3.0" modelName="c" instantiationToken="t"><CoSimulation modelIdentifier="c"/>
            <ModelVariables>
            <Float64 name="q_meas" valueReference="1" causality="input" start="0 0"><Dimension start="2"/></Float64>
            <Float64 name="u" valueReference="2" causality="output"><Dimension start="2"/></Float64>
            <Float64 name="w" valueReference="3" causality="output"><Dimension start="3"/></Float64>
            </ModelVariables>
            <Annotations><Annotation type="twolink"><ControllerSignals>
            <Measured signal="q" measurement="q_meas" reference="q_meas" referenceActive="q_meas" min="q_meas" max="q_meas" scale="q_meas" weight="q_meas"/>
            <Manipulated signal="tau" command="u" min="u" max="u" rateMax="u" scale="u" start="u" weight="u" rateWeight="u"/>
            </ControllerSignals></Annotation></Annotations></fmiModelDescription>"#,
            "c",
        )
        .unwrap();
        let text = |c: Vec<(VarRef, VarRef)>| -> Vec<String> {
            c.iter().map(|(a, b)| format!("{a}={b}")).collect()
        };
        let expected = [
            "plant.q[1]=mpc.q_meas[1]",
            "plant.q[2]=mpc.q_meas[2]",
            "mpc.u[1]=plant.tau[1]",
            "mpc.u[2]=plant.tau[2]",
        ];
        // By the controller's map, which names whole arrays, and explicitly.
        assert_eq!(text(wiring(&plant, &controller, &[]).unwrap()), expected);
        let explicit = [
            parse_connection("plant.q=mpc.q_meas").unwrap(),
            parse_connection("mpc.u=plant.tau").unwrap(),
        ];
        assert_eq!(
            text(wiring(&plant, &controller, &explicit).unwrap()),
            expected
        );
        for (bad, words) in [
            (
                "mpc.w=plant.tau",
                "mpc.w → plant.tau joins an array of 3 to an array of 2",
            ),
            (
                "plant.x=mpc.q_meas",
                "plant.x → mpc.q_meas joins a scalar to an array of 2",
            ),
        ] {
            let c = [parse_connection(bad).unwrap(), explicit[0].clone()];
            let e = wiring(&plant, &controller, &c).unwrap_err().to_string();
            assert!(e.contains(words), "{e}");
        }
    }
}
