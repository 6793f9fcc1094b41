//! The MPC FMU's variable table, built from a model file: one function,
//! [`table`], used both by `twolink package --mpc-model` (which writes
//! `modelDescription.xml` from it) and by the FMU at `fmi2Instantiate` (which builds it
//! again from its `resources/` and checks the host's GUID against it).
//!
//! The variables follow the model's signal names (the `outputs` / `inputs` lists of the
//! model file), any FMI names, by the rules of [`Naming`]. For each output `y`
//! (i = 1, 2, …): inputs `y_meas`, `y_ref`, discrete output `y_ref_active`, parameters
//! `y_min`, `y_max` (soft bounds), `y_scale`, `wy<i>`. For each input `u` (j = 1, 2, …):
//! discrete output `u`, parameters `u_min`, `u_max` (hard bounds), `d<u>_max` (rate
//! bound), `u_scale`, `u_start`, `wu<j>`, `wdu<j>` — or, for a structured name such as
//! `boom.end[1]`, `boom.end[1].meas`, `boom.end[1].ref`, …, declared under
//! `variableNamingConvention="structured"`. The table's vendor annotation
//! ([`controller_signals`]) maps each signal to its variables, for masters to wire by. A
//! common block holds the horizons, sample time, estimator settings, files and the QP
//! diagnostics. Value references follow [`Layout`]: the common block first (1 ‥ 99),
//! then one block of [`BLOCK_STRIDE`] per output from [`OUTPUT_BASE`], then one per input
//! from [`INPUT_BASE`].
//!
//! An optional *signal table* (`resources/interface.json`, [`InterfaceFile`]) names the
//! FMU (model identifier, name, description) and gives per-signal units, descriptions,
//! start values and default bounds; without an entry a signal gets the defaults of the
//! contract (measurement and reference start at the model's operating point y0, no
//! bounds, input start u0). The arm's `twolink_mpc` is this table for the arm's model
//! and signal table (`fmu/mpc/resources/`).
//!
//! **FMI 3.0.** The same table is the FMU's FMI 3.0 interface (the glue's
//! `twolink_fmi2::fmi3::View`): each per-signal field is one `Float64` array over the
//! signals, named by the rule of [`ArrayNaming`] (the arm's `q_meas[2]`, `q_ref[2]`,
//! `tau[2]`, `wy[2]`, `tau_max[2]`, …; the FMI 2.0 names and GUID do not change), and
//! some variables exist in FMI 3.0 only ([`twolink_fmi2::ModelInfo::fmi3_variables`]): the
//! array input [`PREVIEW`] `r_preview[PREVIEW_ROWS, ny]`, the Boolean parameter
//! [`PREVIEW_INPUT`] (default false) and the model matrices (below). With `preview_input` the controller's QP tracks
//! row i of `r_preview` at prediction step i, i.e. the reference at
//! `t_(k+i) = t0 + (k+i)·Ts` (the rows a `reference_file` gives with `preview = true`),
//! as the master set it for the sample at `t_k`; the `*_ref` inputs are then only shown as `*_ref_active`. Without it
//! `r_preview` is unused and the `*_ref` inputs are held over the horizon, as in FMI 2.0.
//! Every row starts at the references' start values, so a master that switches the
//! preview on and never sets it holds the default set-point too. The rows are fixed at
//! the default `Np` ([`PREVIEW_ROWS`]); `preview_input` with another `Np`, or with a
//! `reference_file`, fails initialisation with the reason.
//!
//! The model's matrices are FMI 3.0-only array parameters too ([`ModelMatrix`], value
//! references from [`MATRIX_BASE`]): `A[nx,nx]`, `B[nx,nu]`, `C[ny,nx]`, `D[ny,nu]`,
//! fixed, starting at the model file's matrices (row-major), their dimensions the model
//! file's. When the host changes any of them (in any bit) before initialisation ends,
//! the FMU controls the model file's model with these matrices — its ts, u0, y0, signal
//! names and spans kept, the fields of its own matrices (x0, k, noise_cov, metrics,
//! provenance) left out ([`twolink_lti::StateSpaceModel::with_matrices`]) — built and
//! checked at `fmi3ExitInitializationMode` as a `model_path` file is; a changed matrix
//! together with a `model_path` is refused (two models; beside a `model_path` the
//! matrices keep their start values, the resources model's, whatever model the file
//! holds). The table of a model set
//! declares no matrices (its local models, scheduled by pose, are the model; `model_path`
//! selects another set).
//!
//! Everything about the interface is keyed by one [`Slot`] per variable (`layout`):
//! its declaration and XML (`plan`), its name (`naming`), and where an instance holds
//! its value, with the one mapping of those values to the controller's settings
//! (`values`, [`ControllerValues`]).

mod layout;
mod naming;
mod plan;
mod values;

pub use layout::{
    Common, InputField, Layout, ModelMatrix, OutputField, Slot, BLOCK_STRIDE, DEFAULT_NP,
    INPUT_BASE, MATRIX_BASE, MATRIX_BLOCK, OUTPUT_BASE, PREVIEW_BASE, PREVIEW_INPUT_VR,
    PREVIEW_ROWS,
};
pub use naming::{
    indexed_stem, sanitise_identifier, signal_name_problem, valid_model_identifier, ArrayNaming,
    Naming, MAX_SIGNAL_NAME_BYTES, PREVIEW, PREVIEW_INPUT,
};
pub use values::{disturbance_model_name, parse_disturbance_model, ControllerValues, TableValue};

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use twolink_controller::DisturbanceModel;
use twolink_fmi2::table_store;
use twolink_fmi2::ModelInfo;
use twolink_fmi_schema::controller_signals::{ControllerSignals, Manipulated, Measured};
use twolink_lti::model_set::ModelSet;
use twolink_lti::StateSpaceModel;

/// The model file inside the FMU's `resources/`.
pub const MODEL_RESOURCE: &str = "model.json";
/// The signal table inside the FMU's `resources/`.
pub const INTERFACE_RESOURCE: &str = "interface.json";
/// Largest signal table read (bytes).
pub const MAX_INTERFACE_BYTES: u64 = 1 << 20;

/// Largest model state order supported (the Kalman filter's Riccati equation and the
/// condensed QP grow with it; the memory budget still applies at initialisation).
pub const MAX_STATES: usize = 200;
/// Largest number of model outputs and of model inputs (each).
pub const MAX_SIGNALS: usize = 32;

/// The signal table (`resources/interface.json`): how the FMU is named, and per signal
/// (by the model's signal name) what the table cannot take from the model file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InterfaceFile {
    /// The FMU's model identifier (and binary name); required in `resources/`.
    #[serde(default)]
    pub model_identifier: String,
    /// `modelName`; default: the model identifier.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_name: Option<String>,
    /// The FMU's description; default: a sentence naming the model's shape.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub signals: BTreeMap<String, SignalInfo>,
}

/// What the signal table may say about one signal. For an output: `start` is the
/// measurement's start (default y0), `ref_start` the reference's (default y0), `min` /
/// `max` the soft bounds' defaults (default none). For an input: `start` is `u_start`'s
/// default (default u0), `min` / `max` the hard bounds' defaults, `rate_max` the rate
/// bound's default (default none).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalInfo {
    /// Unit of the signal (e.g. `rad`, `N.m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit: Option<String>,
    /// What the signal is, as a noun phrase (e.g. "joint 1 angle").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ref_start: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_max: Option<f64>,
}

/// Why a model and signal table make no MPC FMU.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InterfaceError {
    #[error("model: {0}")]
    Model(String),
    #[error("signal table: {0}")]
    SignalTable(String),
    #[error("{0}")]
    Shape(String),
    #[error("{0}")]
    Name(String),
}

/// The model and signal table, parsed and checked: everything [`table`] needs, so that
/// building the table itself cannot fail.
pub struct CheckedInterface {
    pub model: StateSpaceModel,
    pub file: InterfaceFile,
    /// The model file is a model set: its FMI 3.0 interface declares no model matrices.
    pub model_set: bool,
}

/// Parse and check a model file and a signal table (the texts of `resources/model.json`
/// and `resources/interface.json`): the model passes `twolink_lti`'s checks, its shape
/// is within [`MAX_STATES`] and [`MAX_SIGNALS`], its signal names are valid and give
/// distinct variable names, the signal table names only signals of the model and its
/// starts and bounds are numbers. A model-set file (`twolink_lti::model_set`, for the
/// scheduled MPC) is checked as a whole and its first local model gives the interface
/// (every local model has the same signals and sizes).
pub fn check(model_text: &str, interface_text: &str) -> Result<CheckedInterface, InterfaceError> {
    let model_set = ModelSet::is_model_set_json(model_text);
    let model = if model_set {
        ModelSet::from_json_str(model_text, MODEL_RESOURCE)
            .map_err(|e| InterfaceError::Model(e.to_string()))?
            .models
            .swap_remove(0)
            .model
    } else {
        StateSpaceModel::from_json_str(model_text, MODEL_RESOURCE)
            .map_err(|e| InterfaceError::Model(e.to_string()))?
    };
    let file: InterfaceFile = serde_json::from_str(interface_text)
        .map_err(|e| InterfaceError::SignalTable(e.to_string()))?;
    if !valid_model_identifier(&file.model_identifier) {
        return Err(InterfaceError::Name(format!(
            "model identifier `{}` is not a C identifier (letters, digits and _, not \
             starting with a digit, at most 64 characters)",
            file.model_identifier
        )));
    }
    let (nx, ny, nu) = (model.nx(), model.ny(), model.nu());
    if nx > MAX_STATES || ny > MAX_SIGNALS || nu > MAX_SIGNALS {
        return Err(InterfaceError::Shape(format!(
            "the model has {nx} states, {ny} outputs and {nu} inputs; the MPC FMU supports \
             at most {MAX_STATES} states and {MAX_SIGNALS} outputs and {MAX_SIGNALS} inputs"
        )));
    }
    if nu == 0 {
        return Err(InterfaceError::Shape(
            "the model has no inputs: nothing to control".into(),
        ));
    }
    for name in model.outputs.iter().chain(&model.inputs) {
        if let Some(problem) = signal_name_problem(name) {
            return Err(InterfaceError::Name(format!(
                "signal name {name:?} is not valid: {problem} (the MPC FMU's variable names \
                 are built from it)"
            )));
        }
    }
    for (effect, u) in model
        .input_effect(twolink_lti::EFFECT_STEPS)
        .iter()
        .zip(&model.inputs)
    {
        if *effect < twolink_lti::NO_EFFECT {
            return Err(InterfaceError::Model(format!(
                "input `{u}` has no measurable effect on the outputs (relative effect \
                 {effect:.1e}): no controller can move the plant with it; identify with an \
                 excitation that moves the plant through it, or without it"
            )));
        }
    }
    for (name, info) in &file.signals {
        if !model.outputs.contains(name) && !model.inputs.contains(name) {
            return Err(InterfaceError::SignalTable(format!(
                "it describes `{name}`, which is neither an output nor an input of the model \
                 (outputs {:?}, inputs {:?})",
                model.outputs, model.inputs
            )));
        }
        let numbers = [
            info.start,
            info.ref_start,
            info.min,
            info.max,
            info.rate_max,
        ];
        if numbers.iter().flatten().any(|v| v.is_nan()) {
            return Err(InterfaceError::SignalTable(format!(
                "`{name}` has a NaN value"
            )));
        }
        if info.start.is_some_and(f64::is_infinite) || info.ref_start.is_some_and(f64::is_infinite)
        {
            return Err(InterfaceError::SignalTable(format!(
                "`{name}`: start values must be finite"
            )));
        }
        if info.rate_max.is_some_and(|r| r < 0.0) {
            return Err(InterfaceError::SignalTable(format!(
                "`{name}`: rate_max must be ≥ 0"
            )));
        }
    }
    let checked = CheckedInterface {
        model,
        file,
        model_set,
    };
    // Two signals whose derived names collide (e.g. output `a` and input `a_meas`).
    let mut seen: BTreeMap<String, String> = BTreeMap::new();
    for spec in checked.plan() {
        if let Some(first) = seen.insert(spec.name.clone(), spec.origin.clone()) {
            return Err(InterfaceError::Name(format!(
                "the variable `{}` would be declared twice (by {first} and by {}): rename a \
                 signal",
                spec.name, spec.origin
            )));
        }
    }
    Ok(checked)
}

/// Where the measurements and references start by default: the model's operating
/// point y0 — but for an integrating model (which rests at any level, so y0 is only the
/// record's mean) the output where the identification experiment began, `C x0 + y0`,
/// which is where the plant starts at its own defaults: its default reference is that
/// initial measurement, and the MPC holds the plant where it is.
pub fn default_output(model: &StateSpaceModel) -> Vec<f64> {
    match model.initial_output().filter(|_| model.is_integrating()) {
        Some(y) => y.iter().copied().collect(),
        None => model.y0.iter().copied().collect(),
    }
}

/// The default `disturbance_model`: MATLAB's output integrators, but input integrators
/// for an integrating model with as many inputs as outputs (an output integrator beside
/// the plant's own is not detectable — both are constants at the output — while an
/// input disturbance makes the plant's output ramp, which the estimator can tell apart).
pub fn default_disturbance_model(model: &StateSpaceModel) -> DisturbanceModel {
    if model.is_integrating() && model.nu() == model.ny() {
        DisturbanceModel::Input
    } else {
        DisturbanceModel::Output
    }
}

/// The columns a `reference_file` must have, in output order: the reference variables'
/// names (`<y>_ref`, or `<y>.ref` under the structured convention).
pub fn reference_columns(model: &StateSpaceModel) -> Vec<String> {
    let naming = Naming::of(model);
    model
        .outputs
        .iter()
        .enumerate()
        .map(|(i, y)| naming.output_variable(i, y, OutputField::Ref))
        .collect()
}

/// The model's signals a table was built for, `(outputs, inputs)`, read back from its
/// variables (an output from its measurement's name, an input from its move's): what an
/// instance checks a `model_path` model against.
pub fn signals(info: &ModelInfo) -> (Vec<String>, Vec<String>) {
    let layout = Layout::of(info);
    let naming = Naming {
        convention: info.naming_convention,
    };
    let name = |vr| {
        info.variables
            .iter()
            .find(|v| v.vr == vr)
            .map_or("", |v| v.name)
    };
    let outputs = (0..layout.ny)
        .map(|i| {
            let meas = name(Layout::output(i, OutputField::Meas));
            naming
                .output_of_measurement(meas)
                .unwrap_or_else(|| meas.to_string())
        })
        .collect();
    let inputs = (0..layout.nu)
        .map(|j| name(Layout::input(j, InputField::Value)).to_string())
        .collect();
    (outputs, inputs)
}

/// The map from the model's signals to the table's variables (the table's vendor
/// annotation, [`twolink_fmi_schema::controller_signals`]).
pub fn controller_signals(model: &StateSpaceModel) -> ControllerSignals {
    let naming = Naming::of(model);
    let measured = model
        .outputs
        .iter()
        .enumerate()
        .map(|(i, y)| {
            let name = |f| naming.output_variable(i, y, f);
            Measured {
                signal: y.clone(),
                measurement: name(OutputField::Meas),
                reference: name(OutputField::Ref),
                reference_active: name(OutputField::RefActive),
                min: name(OutputField::Min),
                max: name(OutputField::Max),
                scale: name(OutputField::Scale),
                weight: name(OutputField::Weight),
            }
        })
        .collect();
    let manipulated = model
        .inputs
        .iter()
        .enumerate()
        .map(|(j, u)| {
            let name = |f| naming.input_variable(j, u, f);
            Manipulated {
                signal: u.clone(),
                command: name(InputField::Value),
                min: name(InputField::Min),
                max: name(InputField::Max),
                rate_max: name(InputField::RateMax),
                scale: name(InputField::Scale),
                start: name(InputField::Start),
                weight: name(InputField::Weight),
                rate_weight: name(InputField::RateWeight),
            }
        })
        .collect();
    ControllerSignals {
        measured,
        manipulated,
    }
}

/// The MPC FMU's variable table for a model file and a signal table (their texts), built
/// once per distinct pair of texts and kept for the life of the library
/// ([`table_store`]). Packaging writes `modelDescription.xml` from it; the FMU builds it
/// again from its `resources/` at `fmi2Instantiate`, so the GUID (a hash of the table)
/// ties the two.
pub fn table(model_text: &str, interface_text: &str) -> Result<&'static ModelInfo, InterfaceError> {
    let key = table_store::key(&[model_text.as_bytes(), interface_text.as_bytes()]);
    let checked = check(model_text, interface_text)?;
    Ok(table_store::cached(key, |arena| checked.build(arena)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use twolink_fmi2::{Causality, NamingConvention, ValueReference, Variable, Variables};
    use twolink_fmi_schema::names;

    /// A 2-state model with outputs `y_a`, `y_b` and one input `u_a`.
    fn model(outputs: &[&str], inputs: &[&str]) -> String {
        let (ny, nu) = (outputs.len(), inputs.len());
        serde_json::json!({
            "ts": 0.5,
            "a": [[0.5, 0.0], [0.0, 0.25]],
            "b": vec![vec![1.0; nu]; 2],
            "c": vec![vec![1.0, 0.0]; ny],
            "d": vec![vec![0.0; nu]; ny],
            "u0": vec![3.0; nu],
            "y0": vec![-1.0; ny],
            "inputs": inputs,
            "outputs": outputs,
        })
        .to_string()
    }

    const NAMED: &str = r#"{"model_identifier": "c"}"#;

    #[test]
    fn a_model_set_gives_the_table_of_its_first_local_model() {
        let first = model(&["y_a", "y_b"], &["u_a"]);
        let local = |q: f64| {
            format!(r#"{{"q": [{q}, 0], "tau": [3], "state_offset": [0, 0], "model": {first}}}"#)
        };
        let set = format!(
            r#"{{"format": "twolink-model-set", "version": 1, "models": [{}, {}]}}"#,
            local(0.0),
            local(1.0)
        );
        let of_set = table(&set, NAMED).unwrap();
        assert_eq!(of_set.guid(), table(&first, NAMED).unwrap().guid());
        // A set the model-set rules refuse is refused here too.
        let bad = set.replace(r#""tau": [3]"#, r#""tau": [3, 4]"#);
        let err = table(&bad, NAMED).err().unwrap().to_string();
        assert!(err.contains("`tau` has 2 entries, expected 1"), "{err}");
    }

    #[test]
    fn every_variable_sits_where_the_layout_says() {
        let info = table(&model(&["y_a", "y_b"], &["u_a"]), NAMED).unwrap();
        info.check().unwrap();
        let layout = Layout::of(info);
        assert_eq!(
            layout,
            Layout {
                ny: 2,
                nu: 1,
                nx: 2
            }
        );
        assert_eq!(info.variables.len(), 16 + 2 * 7 + 8);
        // One variable per slot of the layout, each at its slot's value reference and
        // named by the naming rule.
        let slots: Vec<Slot> = layout.slots().collect();
        assert_eq!(slots.len(), info.variables.len());
        let (outputs, inputs) = (["y_a", "y_b"], ["u_a"]);
        let naming = Naming::for_signals(&outputs.map(String::from), &inputs.map(String::from));
        for slot in slots {
            let v = info.variables.iter().find(|v| v.vr == slot.vr()).unwrap();
            assert_eq!(layout.slot(v.vr), Some(slot), "{}", v.name);
            assert_eq!(
                naming.variable(slot, &outputs, &inputs).as_deref(),
                Some(v.name)
            );
        }
        let by_vr = |vr| info.variables.iter().find(|v| v.vr == vr).unwrap().name;
        assert_eq!(by_vr(Layout::output(1, OutputField::Meas)), "y_b_meas");
        assert_eq!(by_vr(Layout::input(0, InputField::RateMax)), "du_a_max");
        assert_eq!(by_vr(Layout::output(1, OutputField::Weight)), "wy2");
        // Outside the blocks, and past the last signal: nothing.
        assert_eq!(layout.slot(Layout::output(2, OutputField::Meas)), None);
        assert_eq!(layout.slot(OUTPUT_BASE + 7), None);
        assert_eq!(layout.slot(Layout::input(1, InputField::Value)), None);
    }

    #[test]
    fn one_table_per_distinct_resources() {
        let text = model(&["y"], &["u"]);
        let first = table(&text, NAMED).unwrap();
        assert!(std::ptr::eq(first, table(&text, NAMED).unwrap()));
        let other = table(&text, r#"{"model_identifier": "d"}"#).unwrap();
        assert_ne!(first.guid(), other.guid());
    }

    #[test]
    fn names_and_shapes_are_refused_with_the_reason() {
        let refused =
            |text: String, interface: &str| table(&text, interface).unwrap_err().to_string();
        assert!(refused(model(&["a"], &["a_meas"]), NAMED).contains("declared twice"));
        assert!(refused(model(&["y\n"], &["u"]), NAMED).contains("control character"));
        assert!(refused(model(&[" y"], &["u"]), NAMED).contains("space"));
        assert!(refused(model(&[""], &["u"]), NAMED).contains("empty"));
        assert!(refused(model(&["y"], &[]), NAMED).contains("no inputs"));
        assert!(
            refused(model(&["y"], &["u"]), r#"{"model_identifier": "a b"}"#)
                .contains("not a C identifier")
        );
        let stranger = r#"{"model_identifier": "c", "signals": {"z": {"unit": "m"}}}"#;
        assert!(refused(model(&["y"], &["u"]), stranger).contains("`z`"));
        let many: Vec<String> = (0..=MAX_SIGNALS).map(|i| format!("y{i}")).collect();
        let many: Vec<&str> = many.iter().map(String::as_str).collect();
        assert!(refused(model(&many, &["u"]), NAMED).contains("at most"));
    }

    #[test]
    fn identifiers_from_file_stems() {
        assert_eq!(sanitise_identifier("model-auto.v2"), "model_auto_v2");
        assert_eq!(sanitise_identifier("4tank"), "_4tank");
        assert!(valid_model_identifier(&sanitise_identifier("été")));
    }

    /// The variable `field` of a table, by value reference.
    fn name_at(info: &ModelInfo, vr: ValueReference) -> &'static str {
        info.variables.iter().find(|v| v.vr == vr).unwrap().name
    }

    #[test]
    fn structured_signal_names_give_structured_members() {
        let text = model(
            &["boom.end[1]", "der(boom.angle[1])", "q"],
            &["motor.v[1,2]"],
        );
        let info = table(&text, NAMED).unwrap();
        info.check().unwrap();
        assert_eq!(info.naming_convention, NamingConvention::Structured);
        let o = |i, f| name_at(info, Layout::output(i, f));
        assert_eq!(o(0, OutputField::Meas), "boom.end[1].meas");
        assert_eq!(o(0, OutputField::RefActive), "boom.end[1].ref_active");
        assert_eq!(o(1, OutputField::Ref), "'der(boom.angle[1])'.ref");
        // A C identifier keeps its suffix whatever the convention.
        assert_eq!(o(2, OutputField::Meas), "q_meas");
        let u = |f| name_at(info, Layout::input(0, f));
        assert_eq!(u(InputField::Value), "motor.v[1,2]");
        assert_eq!(u(InputField::RateMax), "motor.v[1,2].rate_max");
        assert_eq!(u(InputField::Start), "motor.v[1,2].start");
        assert_eq!(u(InputField::RateWeight), "wdu1");
        // Every name is a name of the structured grammar.
        for v in info.variables {
            assert!(names::is_structured_name(v.name), "{}", v.name);
        }
        // The measurement names invert to the signals.
        let naming = Naming::of(&StateSpaceModel::from_json_str(&text, "m").unwrap());
        for (i, y) in ["boom.end[1]", "der(boom.angle[1])", "q"]
            .iter()
            .enumerate()
        {
            assert_eq!(
                naming
                    .output_of_measurement(o(i, OutputField::Meas))
                    .as_deref(),
                Some(*y)
            );
        }
        assert_eq!(naming.output_of_measurement("boom.end[1].ref"), None);
        // The annotation maps each signal to its variables.
        let annotation = info.vendor_annotation.unwrap();
        assert!(
            annotation.contains(
                r#"<Measured signal="der(boom.angle[1])" measurement="&apos;der(boom.angle[1])&apos;.meas""#
            ),
            "{annotation}"
        );
        assert!(annotation.contains(r#"<Manipulated signal="motor.v[1,2]" command="motor.v[1,2]""#));
        assert_eq!(
            reference_columns(&StateSpaceModel::from_json_str(&text, "m").unwrap())[1],
            "'der(boom.angle[1])'.ref"
        );
    }

    #[test]
    fn a_table_knows_its_signals() {
        for (outputs, inputs) in [
            (vec!["boom.end[1]", "der(x,2)", "q"], vec!["motor.v[1]"]),
            (vec!["T in °C", "a.b"], vec!["u"]),
            (vec!["q1", "q2"], vec!["tau1", "tau2"]),
        ] {
            let info = table(&model(&outputs, &inputs), NAMED).unwrap();
            let (o, i) = signals(info);
            assert_eq!(
                (o, i),
                (
                    outputs.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
                    inputs.iter().map(|s| s.to_string()).collect::<Vec<_>>()
                )
            );
        }
    }

    #[test]
    fn plain_and_unstructurable_names_stay_flat_with_suffixes() {
        let arm = table(&model(&["q1", "q2"], &["tau1", "tau2"]), NAMED).unwrap();
        assert_eq!(arm.naming_convention, NamingConvention::Flat);
        assert_eq!(
            name_at(arm, Layout::input(1, InputField::RateMax)),
            "dtau2_max"
        );
        // No structured name holds `°`: the whole table is flat, every signal suffixed.
        let flat = table(&model(&["T in °C", "a.b"], &["u"]), NAMED).unwrap();
        assert_eq!(flat.naming_convention, NamingConvention::Flat);
        assert_eq!(
            name_at(flat, Layout::output(0, OutputField::Meas)),
            "T in °C_meas"
        );
        assert_eq!(
            name_at(flat, Layout::output(1, OutputField::Ref)),
            "a.b_ref"
        );
        // An input must be a structured name itself (the move keeps its name).
        let q_only = table(&model(&["y.z"], &["u v"]), NAMED).unwrap();
        assert_eq!(q_only.naming_convention, NamingConvention::Flat);
    }

    /// A value of `v`'s type that no other variable of a table holds (from its value
    /// reference), so that two variables sharing storage would show.
    fn distinct_value(v: &Variable) -> TableValue {
        use twolink_fmi2::VarKind;
        match v.kind {
            VarKind::Real { .. } => TableValue::Real(f64::from(v.vr) + 0.25),
            VarKind::Integer { .. } => TableValue::Integer(v.vr as i32 + 7),
            VarKind::Boolean { start } => TableValue::Boolean(!start.unwrap_or(false)),
            VarKind::String { .. } => TableValue::String(format!("text {}", v.vr)),
        }
    }

    #[test]
    fn every_table_entry_round_trips_through_the_values_and_the_xml() {
        let info = table(&model(&["y_a", "y_b"], &["u_a", "u_b"]), NAMED).unwrap();
        let xml = twolink_fmi2::model_description_xml(info);
        let mut values = ControllerValues::at_start(info);
        assert_eq!(
            values.layout(),
            Layout {
                ny: 2,
                nu: 2,
                nx: 2
            }
        );
        for v in info.variables {
            let slot = values.layout().slot(v.vr).unwrap();
            // At the start, every variable holds its declared start value.
            let start = values.get(slot).unwrap();
            match (v.kind, &start) {
                (twolink_fmi2::VarKind::Real { start: Some(s), .. }, TableValue::Real(got)) => {
                    assert_eq!(s.to_bits(), got.to_bits(), "{}", v.name)
                }
                (twolink_fmi2::VarKind::Real { start: None, .. }, TableValue::Real(got)) => {
                    assert_eq!(*got, 0.0, "{}", v.name)
                }
                (twolink_fmi2::VarKind::Integer { start, .. }, TableValue::Integer(got)) => {
                    assert_eq!(start.unwrap_or(0), *got, "{}", v.name)
                }
                (twolink_fmi2::VarKind::Boolean { start }, TableValue::Boolean(got)) => {
                    assert_eq!(start.unwrap_or(false), *got, "{}", v.name)
                }
                (twolink_fmi2::VarKind::String { start }, TableValue::String(got)) => {
                    assert_eq!(start.unwrap_or(""), got, "{}", v.name)
                }
                other => panic!("{}: the value's type is not the table's: {other:?}", v.name),
            }
            assert!(values.set(slot, distinct_value(v)), "{}", v.name);
            // The XML declares it at its value reference, with the table's causality.
            let declared = format!(
                r#"name="{}" valueReference="{}""#,
                twolink_fmi_schema::escape_xml(v.name),
                v.vr
            );
            let at = xml
                .find(&declared)
                .unwrap_or_else(|| panic!("{declared} not in the XML"));
            let element = &xml[at..at + xml[at..].find('>').unwrap()];
            assert!(
                element.contains(&format!(r#"causality="{}""#, v.causality.as_str())),
                "{element}"
            );
        }
        // Every variable reads back its own value through the FMU's accessors.
        for v in info.variables {
            let got = match distinct_value(v) {
                TableValue::Real(_) => values.get_real(v.vr).map(TableValue::Real),
                TableValue::Integer(_) => values.get_integer(v.vr).map(TableValue::Integer),
                TableValue::Boolean(_) => values.get_boolean(v.vr).map(TableValue::Boolean),
                TableValue::String(_) => values.get_string(v.vr).map(TableValue::String),
            };
            assert_eq!(got, Some(distinct_value(v)), "{}", v.name);
        }
        // Another type, or a value reference the table does not have, is refused.
        assert!(!values.set_integer(Common::Ts.vr(), 1));
        assert_eq!(values.get_real(Common::Np.vr()), None);
        assert_eq!(values.get_real(Layout::output(2, OutputField::Meas)), None);
        assert_eq!(values.get_real(99), None);
        assert!(!values.set_real(Layout::input(2, InputField::Min), 1.0));
    }

    #[test]
    fn the_values_map_onto_the_controller_settings() {
        let text = model(&["y_a", "y_b"], &["u_a", "u_b"]);
        let info = table(&text, NAMED).unwrap();
        let m = StateSpaceModel::from_json_str(&text, "m").unwrap();
        let mut values = ControllerValues::at_start(info);
        values.du_max = vec![2.0, 3.0];
        values.u_scale = vec![0.0, 4.0];
        values.noise = [0.5, 0.25, 0.125];
        let s = values.controller_settings(&m).unwrap();
        assert_eq!(
            (s.prediction_horizon, s.control_horizon, s.ts),
            (100, 5, Some(0.5))
        );
        assert_eq!(
            (s.du_min.clone(), s.du_max.clone()),
            (vec![-2.0, -3.0], vec![2.0, 3.0])
        );
        // 0: the model's span (none here: 1); a positive factor is kept.
        assert_eq!(s.input_scale, vec![1.0, 4.0]);
        let e = &s.estimator;
        assert_eq!(
            (
                e.input_noise_variance,
                e.disturbance_noise_variance,
                e.measurement_noise_variance
            ),
            (0.5, 0.25, 0.125)
        );
        assert_eq!(e.disturbance_model, DisturbanceModel::Output);
        values.disturbance_model = "inputs".into();
        let err = values.controller_settings(&m).unwrap_err();
        assert_eq!(
            err,
            r#"disturbance_model `inputs`: must be "output" or "input""#
        );
    }

    /// The FMI 3.0 view of a table: `(name, first value reference, dimensions)` of each
    /// variable after `time`.
    fn fmi3_shape(info: &'static ModelInfo) -> Vec<(String, ValueReference, Vec<usize>)> {
        twolink_fmi2::fmi3::View::new(info)
            .unwrap()
            .variables
            .into_iter()
            .skip(1)
            .map(|v| (v.name.to_string(), v.vr, v.dimensions))
            .collect()
    }

    fn arrays(info: &'static ModelInfo) -> Vec<(String, Vec<usize>)> {
        fmi3_shape(info)
            .into_iter()
            .filter(|(_, _, d)| !d.is_empty())
            .map(|(n, _, d)| (n, d))
            .collect()
    }

    fn array_names(info: &'static ModelInfo) -> Vec<String> {
        arrays(info).into_iter().map(|(n, _)| n).collect()
    }

    #[test]
    fn fmi3_arrays_follow_the_naming_rule() {
        // Indexed signals: the FMI 2.0 names without the index.
        let info = table(&model(&["q1", "q2"], &["tau1", "tau2"]), NAMED).unwrap();
        let expected = [
            "q_meas",
            "q_ref",
            "tau",
            "q_ref_active",
            "q_min",
            "q_max",
            "q_scale",
            "wy",
            "tau_min",
            "tau_max",
            "dtau_max",
            "tau_scale",
            "tau_start",
            "wu",
            "wdu",
            PREVIEW,
            "A",
            "B",
            "C",
            "D",
        ];
        assert_eq!(array_names(info), expected);
        let shapes = arrays(info);
        assert!(shapes[..15].iter().all(|(_, d)| *d == [2]));
        assert_eq!(shapes[15].1, [PREVIEW_ROWS, 2]);
        // The 2-state model with 2 inputs and 2 outputs: four 2 × 2 matrices.
        assert!(shapes[16..].iter().all(|(_, d)| *d == [2, 2]));
        // The arrays' references are their first elements'; the scalars keep theirs.
        let view = fmi3_shape(info);
        let vr_of = |name: &str| view.iter().find(|(n, _, _)| n == name).unwrap().1;
        assert_eq!(vr_of("q_ref"), Layout::output(0, OutputField::Ref));
        assert_eq!(vr_of("dtau_max"), Layout::input(0, InputField::RateMax));
        assert_eq!(vr_of(PREVIEW), PREVIEW_BASE);
        assert_eq!(vr_of(PREVIEW_INPUT), PREVIEW_INPUT_VR);
        assert_eq!(vr_of("Np"), Common::Np.vr());
        // Structured names, other names and a single output: the roles' stems, and one
        // output is an array of one element.
        let structured = table(
            &model(&["boom.end[1]", "boom.end[2]"], &["motor.v[1]"]),
            NAMED,
        );
        let names = array_names(structured.unwrap());
        assert!(
            names.starts_with(&["y_meas".into(), "y_ref".into(), "u".into()]),
            "{names:?}"
        );
        assert!(names.contains(&"du_max".to_string()), "{names:?}");
        let single = table(&model(&["theta"], &["v1"]), NAMED).unwrap();
        assert_eq!(arrays(single)[0], ("y_meas".to_string(), vec![1]));
        assert_eq!(arrays(single)[2], ("v".to_string(), vec![1]));
        // A stem whose names would collide (the outputs' measurements `x_meas` and the
        // inputs' moves `x_meas`, distinct in FMI 2.0) falls back to the role for the
        // later side.
        let clash = table(&model(&["x1", "x2"], &["x_meas1", "x_meas2"]), NAMED).unwrap();
        let names = array_names(clash);
        assert!(
            names.starts_with(&["x_meas".into(), "x_ref".into(), "u".into()]),
            "{names:?}"
        );
        // Signals of different units keep their fields with a unit as scalars (the
        // weights, unitless, are still arrays).
        let units = r#"{"model_identifier": "c", "signals": {"y_a": {"unit": "m"}, "y_b": {"unit": "rad"}}}"#;
        let mixed = table(&model(&["y_a", "y_b"], &["u_a"]), units).unwrap();
        let names = array_names(mixed);
        assert!(names.contains(&"wy".to_string()) && !names.contains(&"y_meas".to_string()));
        assert!(fmi3_shape(mixed)
            .iter()
            .any(|(n, _, d)| n == "y_a_meas" && d.is_empty()));
        // The FMI 2.0 interface is the same whatever the grouping: FMI 3.0 adds variables
        // FMI 2.0 does not see.
        assert_eq!(info.variables.len(), 16 + 2 * 7 + 2 * 8);
        assert_eq!(info.fmi3_variables.len(), 1 + PREVIEW_ROWS * 2 + 4 * 4);
        assert!(info.variables.iter().all(|v| !v.name.starts_with(PREVIEW)));
    }

    #[test]
    fn the_preview_rows_round_trip_and_start_at_the_references() {
        let interface = r#"{"model_identifier": "c", "signals": {"y_b": {"ref_start": 2.5}}}"#;
        let info = table(&model(&["y_a", "y_b"], &["u_a"]), interface).unwrap();
        let mut values = ControllerValues::at_start(info);
        assert!(!values.preview_input);
        // Every row starts at the references' start values (y0 = -1, the table's 2.5).
        assert_eq!(values.preview_rows(), [-1.0, 2.5].repeat(PREVIEW_ROWS));
        assert_eq!(values.references(), [-1.0, 2.5]);
        let layout = values.layout();
        for slot in layout.fmi3_slots() {
            let v = info
                .fmi3_variables
                .iter()
                .find(|v| v.vr == slot.vr())
                .unwrap();
            assert_eq!(layout.slot(v.vr), Some(slot), "{}", v.name);
            assert!(values.set(slot, distinct_value(v)), "{}", v.name);
        }
        for v in info.fmi3_variables {
            let got = match distinct_value(v) {
                TableValue::Real(_) => values.get_real(v.vr).map(TableValue::Real),
                TableValue::Boolean(_) => values.get_boolean(v.vr).map(TableValue::Boolean),
                other => panic!("{}: {other:?}", v.name),
            };
            assert_eq!(got, Some(distinct_value(v)), "{}", v.name);
        }
        // Row k, column i lands at inputs[2 ny + k ny + i]; a column past ny is nothing.
        assert_eq!(
            values.preview_rows()[2 * 2 + 1],
            f64::from(Layout::preview(2, 1)) + 0.25
        );
        assert_eq!(values.get_real(Layout::preview(0, 2)), None);
        assert_eq!(values.get_real(Layout::preview(PREVIEW_ROWS, 0)), None);
        assert_eq!(values.measurements().len(), 2);
    }

    #[test]
    fn the_model_matrices_are_fmi3_parameters_starting_at_the_model_files() {
        let text = model(&["y_a", "y_b"], &["u_a"]);
        let info = table(&text, NAMED).unwrap();
        let m = StateSpaceModel::from_json_str(&text, "m").unwrap();
        let layout = Layout::of(info);
        assert_eq!(layout.nx, m.nx());
        let view = twolink_fmi2::fmi3::View::new(info).unwrap();
        for (matrix, source, shape) in [
            (ModelMatrix::A, &m.a, [2, 2]),
            (ModelMatrix::B, &m.b, [2, 1]),
            (ModelMatrix::C, &m.c, [2, 2]),
            (ModelMatrix::D, &m.d, [2, 1]),
        ] {
            let v = view.variable(matrix.base()).unwrap();
            assert_eq!(
                (v.name, v.dimensions.as_slice()),
                (matrix.name(), &shape[..])
            );
            let head = v.head().unwrap();
            assert_eq!(
                (head.causality, head.variability),
                (Causality::Parameter, twolink_fmi2::Variability::Fixed)
            );
            // Row-major starts: the model file's entries.
            let starts: Vec<f64> = v
                .elements
                .iter()
                .map(|e| match e.kind {
                    twolink_fmi2::VarKind::Real { start, .. } => start.unwrap(),
                    _ => panic!("{} is not Float64", e.name),
                })
                .collect();
            let rows: Vec<f64> = (0..shape[0])
                .flat_map(|r| (0..shape[1]).map(move |c| source[(r, c)]))
                .collect();
            assert_eq!(starts, rows, "{}", matrix.name());
        }
        let xml = twolink_fmi2::fmi3::model_description::model_description_xml(info).unwrap();
        assert!(
            xml.contains(r#"<Float64 name="B" valueReference="50000""#)
                && xml.contains(
                    r#"causality="parameter" variability="fixed" initial="exact" start="1.0 1.0">"#
                ),
            "{xml}"
        );
        // Each element at its own reference, rows MAX_STATES apart; nothing past the shape.
        assert_eq!(
            layout.slot(Layout::matrix(ModelMatrix::B, 1, 0)),
            Some(Slot::Matrix(ModelMatrix::B, 1, 0))
        );
        assert_eq!(
            Layout::matrix(ModelMatrix::C, 1, 1),
            MATRIX_BASE + 2 * MATRIX_BLOCK + MAX_STATES as ValueReference + 1
        );
        assert_eq!(layout.slot(Layout::matrix(ModelMatrix::B, 0, 1)), None);
        assert_eq!(layout.slot(Layout::matrix(ModelMatrix::A, 2, 0)), None);
        assert_eq!(layout.slot(MATRIX_BASE + 4 * MATRIX_BLOCK), None);
        // The values: the starts, the host's changes (any bit), and the model they make.
        let start = ControllerValues::at_start(info);
        let mut values = start.clone();
        assert!(values.matrices_changed_from(&start).is_empty());
        assert!(values.set_real(Layout::matrix(ModelMatrix::B, 1, 0), 1.0)); // its start
        assert!(values.matrices_changed_from(&start).is_empty());
        assert!(values.set_real(Layout::matrix(ModelMatrix::B, 1, 0), 0.75));
        assert!(values.set_real(Layout::matrix(ModelMatrix::D, 0, 0), -0.0));
        assert_eq!(
            values.matrices_changed_from(&start),
            [ModelMatrix::B, ModelMatrix::D]
        );
        assert_eq!(
            values.get_real(Layout::matrix(ModelMatrix::B, 1, 0)),
            Some(0.75)
        );
        let other = values.model_with_matrices(&m).unwrap();
        assert_eq!((other.b[(0, 0)], other.b[(1, 0)]), (1.0, 0.75));
        assert_eq!(
            (other.a.clone(), other.c.clone()),
            (m.a.clone(), m.c.clone())
        );
        assert_eq!((&other.u0, &other.y0, other.ts), (&m.u0, &m.y0, m.ts));
        // A model set's FMU declares none (its local models are the model).
        let local =
            format!(r#"{{"q": [0, 0], "tau": [3], "state_offset": [0, 0], "model": {text}}}"#);
        let set = format!(
            r#"{{"format": "twolink-model-set", "version": 1, "models": [{local}, {local}]}}"#
        );
        let of_set = table(&set, NAMED).unwrap();
        assert_eq!(
            Layout::of(of_set),
            Layout {
                ny: 2,
                nu: 1,
                nx: 0
            }
        );
        let names = array_names(of_set);
        assert!(names.ends_with(&[PREVIEW.to_string()]), "{names:?}");
        let values = ControllerValues::at_start(of_set);
        assert!(values.matrices.iter().all(Vec::is_empty));
        assert_eq!(values.get_real(ModelMatrix::A.base()), None);
    }
}
