//! The closed loop of any plant and controller FMU, wired by names or explicitly.
//!
//! By names (the convention of the project's MPC FMU): each Real output `y` of the
//! plant feeds the controller's Real input `y_meas`, and each Real output `u` of the
//! controller feeds the plant's Real input `u`. Explicit connections (`A.x=B.y`: output
//! `x` of instance `A` to input `y` of instance `B`) replace that rule. The same
//! wiring serves the master ([`run`]) and the SSP writer ([`crate::ssp`]).

use crate::error::CosimError;
use crate::fmu::Fmu;
use crate::master::{CoSimulation, Coupling, Experiment, Trajectory, VarRef};
use crate::model_description::{Causality, ModelDescription, VarType};
use std::path::Path;

/// Instance names of the two FMUs (in `--connect`, `--set` and CSV labels).
pub const PLANT: &str = "plant";
pub const CONTROLLER: &str = "mpc";

fn real_names(md: &ModelDescription, causality: Causality) -> impl Iterator<Item = &str> {
    md.with_causality(causality)
        .filter(|v| v.var_type == VarType::Real)
        .map(|v| v.name.as_str())
}

/// The by-name wiring: `plant.y → mpc.y_meas` and `mpc.u → plant.u`, in the
/// declaration order of the plant's outputs, then the controller's outputs.
pub fn connect_by_name(
    plant: &ModelDescription,
    controller: &ModelDescription,
) -> Vec<(VarRef, VarRef)> {
    let controller_inputs: Vec<&str> = real_names(controller, Causality::Input).collect();
    let plant_inputs: Vec<&str> = real_names(plant, Causality::Input).collect();
    let measurements = real_names(plant, Causality::Output).filter_map(|y| {
        let meas = format!("{y}_meas");
        controller_inputs
            .contains(&meas.as_str())
            .then(|| (VarRef::new(PLANT, y), VarRef::new(CONTROLLER, &meas)))
    });
    let moves = real_names(controller, Causality::Output)
        .filter(|u| plant_inputs.contains(u))
        .map(|u| (VarRef::new(CONTROLLER, u), VarRef::new(PLANT, u)));
    measurements.chain(moves).collect()
}

/// Parse `A.x=B.y` (output `A.x` drives input `B.y`).
pub fn parse_connection(text: &str) -> Result<(VarRef, VarRef), CosimError> {
    let (from, to) = text.split_once('=').ok_or_else(|| CosimError::Experiment {
        what: format!("connection `{text}` is not of the form A.output=B.input"),
    })?;
    Ok((VarRef::parse(from.trim())?, VarRef::parse(to.trim())?))
}

/// The wiring to use: `explicit` if any, else by names; an error when that leaves a
/// direction of the loop open.
pub fn wiring(
    plant: &ModelDescription,
    controller: &ModelDescription,
    explicit: &[(VarRef, VarRef)],
) -> Result<Vec<(VarRef, VarRef)>, CosimError> {
    let connections = if explicit.is_empty() {
        connect_by_name(plant, controller)
    } else {
        explicit.to_vec()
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
    /// `(instance, name, value as text)`, set before initialisation.
    pub settings: Vec<(String, String, String)>,
    pub coupling: Coupling,
}

/// Run the loop: the controller is visited first at each point (with
/// [`Coupling::FeedThrough`] its move from the plant's output at `t_k` reaches the
/// plant at `t_k`). Columns: the plant's Real inputs and outputs, then the controller's
/// Real inputs that no connection drives (its references), each under its bare name
/// (`instance.name` if taken).
pub fn run(
    closed_loop: &ClosedLoop<'_>,
    experiment: &Experiment,
    progress: impl FnMut(usize, usize),
) -> Result<Trajectory, CosimError> {
    let controller_import = Fmu::load(closed_loop.controller)?;
    let plant_import = Fmu::load(closed_loop.plant)?;
    let sim = cosimulation(&plant_import, &controller_import, closed_loop)?;
    Ok(sim.run(experiment, progress)?.trajectory)
}

/// The co-simulation [`run`] runs, on FMUs already loaded (a caller that runs many loops
/// of one pair loads it once): instances made, `closed_loop.settings` applied, wired and
/// its columns recorded; the caller may record more before running it.
pub fn cosimulation(
    plant_import: &Fmu,
    controller_import: &Fmu,
    closed_loop: &ClosedLoop<'_>,
) -> Result<CoSimulation, CosimError> {
    let connections = wiring(
        plant_import.model_description(),
        controller_import.model_description(),
        &closed_loop.connections,
    )?;
    let mut controller = controller_import.instantiate(CONTROLLER, false)?;
    let mut plant = plant_import.instantiate(PLANT, false)?;
    for (instance, name, value) in &closed_loop.settings {
        match instance.as_str() {
            PLANT => plant.set_from_str(name, value)?,
            CONTROLLER => controller.set_from_str(name, value)?,
            other => {
                return Err(CosimError::Experiment {
                    what: format!(
                        "setting for unknown instance `{other}` ({PLANT} or {CONTROLLER})"
                    ),
                })
            }
        }
    }
    let mut columns: Vec<(String, String)> = Vec::new();
    let pmd = plant_import.model_description();
    for v in real_names(pmd, Causality::Input).chain(real_names(pmd, Causality::Output)) {
        columns.push((v.to_string(), format!("{PLANT}.{v}")));
    }
    let cmd = controller_import.model_description();
    for v in real_names(cmd, Causality::Input) {
        let driven = connections
            .iter()
            .any(|(_, to)| to.instance == CONTROLLER && to.variable == v);
        if !driven {
            let label = if columns.iter().any(|(l, _)| l == v) {
                format!("{CONTROLLER}.{v}")
            } else {
                v.to_string()
            };
            columns.push((label, format!("{CONTROLLER}.{v}")));
        }
    }
    let mut sim = CoSimulation::new();
    sim.set_coupling(closed_loop.coupling);
    sim.add_instance(controller)?;
    sim.add_instance(plant)?;
    for (from, to) in &connections {
        sim.connect(&from.to_string(), &to.to_string())?;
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
    }
}
