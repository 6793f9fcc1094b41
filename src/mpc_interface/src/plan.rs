//! The table's variables for a checked model and signal table: each variable's type,
//! causality, start value, unit and description ([`CheckedInterface::plan`]), and the
//! table with its strings stored ([`CheckedInterface::build`]).

use crate::*;
use std::collections::HashMap;
use twolink_fmi2::table_store::{Arena, BuiltTable};
use twolink_fmi2::{Causality, DefaultExperiment, Variable};

/// One variable of the table before its strings are stored: the `Variable` with
/// empty texts, and the texts.
pub(crate) struct Planned {
    pub(crate) var: Variable,
    pub(crate) name: String,
    pub(crate) unit: Option<String>,
    pub(crate) description: String,
    /// An output that depends directly on every input (the controller's moves).
    pub(crate) feedthrough: bool,
    /// What declared it, for the collision message.
    pub(crate) origin: String,
    /// FMI 3.0: the array it is an element of ([`ArrayNaming`]), and its columns (0: a
    /// vector).
    pub(crate) array: Option<String>,
    pub(crate) columns: u32,
    /// Declared for FMI 3.0 only ([`twolink_fmi2::ModelInfo::fmi3_variables`]).
    pub(crate) fmi3_only: bool,
}

fn planned(var: Variable, name: impl Into<String>, origin: &str) -> Planned {
    Planned {
        var,
        name: name.into(),
        unit: None,
        description: String::new(),
        feedthrough: false,
        origin: origin.to_string(),
        array: None,
        columns: 0,
        fmi3_only: false,
    }
}

impl Planned {
    fn unit(mut self, unit: Option<&String>) -> Self {
        self.unit = unit.cloned();
        self
    }
    fn describe(mut self, text: impl Into<String>) -> Self {
        self.description = text.into();
        self
    }
    fn feedthrough(mut self) -> Self {
        self.feedthrough = true;
        self
    }
}

impl CheckedInterface {
    fn signal(&self, name: &str) -> SignalInfo {
        self.file.signals.get(name).cloned().unwrap_or_default()
    }

    /// The common block's variable `c`, for this model.
    fn common_variable(&self, c: Common) -> Planned {
        const ORIGIN: &str = "the common block";
        let m = &self.model;
        match c {
            Common::Np => planned(
                Variable::integer("", c.vr())
                    .parameter()
                    .start_integer(DEFAULT_NP)
                    .range_integer(1, 10_000),
                c.name(),
                ORIGIN,
            )
            .describe("Prediction horizon (samples)"),
            Common::Nu => planned(
                Variable::integer("", c.vr())
                    .parameter()
                    .start_integer(5)
                    .range_integer(1, 10_000),
                c.name(),
                ORIGIN,
            )
            .describe("Control horizon (free moves; the last is held to the end of the horizon)"),
            Common::Ts => planned(
                Variable::real("", c.vr()).parameter().start(m.ts).min(1e-6),
                c.name(),
                ORIGIN,
            )
            .unit(Some(&"s".to_string()))
            .describe("Controller sample time; must equal the model's ts"),
            Common::EcrWeight => planned(
                Variable::real("", c.vr()).parameter().start(1e5).min(0.0),
                c.name(),
                ORIGIN,
            )
            .describe("Weight of the squared slack of the soft output bounds (MATLAB's ECR)"),
            Common::InputNoise => planned(
                Variable::real("", c.vr()).parameter().start(1.0).min(0.0),
                c.name(),
                ORIGIN,
            )
            .describe(
                "Estimator: variance of the white noise on each scaled input (enters through \
                 B); MATLAB default 1",
            ),
            Common::DisturbanceNoise => planned(
                Variable::real("", c.vr())
                    .parameter()
                    .start(1.0)
                    .min(1e-300),
                c.name(),
                ORIGIN,
            )
            .describe(
                "Estimator: variance of the unit white noise driving each disturbance \
                 integrator (1/s discretised at Ts: noise gain Ts), scaled units; MATLAB \
                 default 1",
            ),
            Common::MeasurementNoise => planned(
                Variable::real("", c.vr())
                    .parameter()
                    .start(1.0)
                    .min(1e-300),
                c.name(),
                ORIGIN,
            )
            .describe(
                "Estimator: variance of the measurement noise on each scaled output; MATLAB \
                 default 1 (a smaller value trusts the measurements more: faster offset \
                 removal)",
            ),
            Common::SolveTime => planned(
                Variable::real("", c.vr()).discrete_output(),
                c.name(),
                ORIGIN,
            )
            .unit(Some(&"s".to_string()))
            .describe("Wall time of the last QP solve")
            .feedthrough(),
            Common::Slack => planned(
                Variable::real("", c.vr()).discrete_output(),
                c.name(),
                ORIGIN,
            )
            .describe("Slack of the soft output bounds in the last QP (0: bounds met)")
            .feedthrough(),
            Common::QpStatus => planned(
                Variable::integer("", c.vr()).discrete_output(),
                c.name(),
                ORIGIN,
            )
            .describe(
                "Last QP status: 1 solved, 2 reduced accuracy, < 0 failed and the last move \
                     held (-1 primal infeasible, -5 max iterations, ...), 0 none yet",
            )
            .feedthrough(),
            Common::QpIterations => planned(
                Variable::integer("", c.vr()).discrete_output(),
                c.name(),
                ORIGIN,
            )
            .describe("Iterations of the last QP")
            .feedthrough(),
            Common::ReferenceFile => planned(
                Variable::string("", c.vr()).parameter().start_string(""),
                c.name(),
                ORIGIN,
            )
            .describe(format!(
                "CSV of the reference trajectory (fmpy's format: columns time, {}; absolute \
                 simulation time), read at initialisation and interpolated linearly at the \
                 sample times, held before its first and after its last row; replaces the \
                 *_ref inputs. Empty: the inputs are the reference",
                reference_columns(m).join(", ")
            )),
            Common::Preview => planned(
                Variable::boolean("", c.vr())
                    .parameter()
                    .start_boolean(true),
                c.name(),
                ORIGIN,
            )
            .describe(
                "With a reference_file: the cost at prediction step i uses the table at t_k + \
                 i*Ts (MATLAB's signal previewing); false: the table's value at t_k, held over \
                 the horizon",
            ),
            Common::DisturbanceModel => planned(
                Variable::string("", c.vr())
                    .parameter()
                    .start_string(disturbance_model_name(default_disturbance_model(m))),
                c.name(),
                ORIGIN,
            )
            .describe(
                "Estimator: where the integrated disturbances act, \"output\" (MATLAB's \
                 default: an offset on each measured output) or \"input\" (a disturbance on \
                 each input, MATLAB's setindist; the default for an integrating model)",
            ),
            Common::StartAtRest => planned(
                Variable::boolean("", c.vr())
                    .parameter()
                    .start_boolean(false),
                c.name(),
                ORIGIN,
            )
            .describe(
                "At the first sample, start the estimate at the model's steady state that \
                 explains the first measurement under the inputs *_start (the plant at rest \
                 where it is); false: MATLAB's nominal initial state (the plant at the model's \
                 operating point under u0)",
            ),
            Common::ModelPath => planned(
                Variable::string("", c.vr()).parameter().start_string(""),
                c.name(),
                ORIGIN,
            )
            .describe(
                "Model JSON written by `twolink identify` (same signals as \
                 resources/model.json); empty: resources/model.json",
            ),
        }
    }

    /// The table's variables in order: the common block, the outputs', the inputs'.
    pub(crate) fn plan(&self) -> Vec<Planned> {
        let m = &self.model;
        let naming = Naming::of(m);
        let operating_output = default_output(m);
        let mut out: Vec<Planned> = Common::ALL
            .into_iter()
            .map(|c| self.common_variable(c))
            .collect();
        for (i, y) in m.outputs.iter().enumerate() {
            let s = self.signal(y);
            let unit = s.unit.as_ref();
            let what = s
                .description
                .clone()
                .unwrap_or_else(|| format!("output {y}"));
            let vr = |f| Layout::output(i, f);
            let name = |f| naming.output_variable(i, y, f);
            let (ref_name, scale_name) = (name(OutputField::Ref), name(OutputField::Scale));
            let origin = format!("output `{y}`");
            let o = origin.as_str();
            out.extend([
                planned(
                    Variable::real("", vr(OutputField::Meas))
                        .input()
                        .start(s.start.unwrap_or(operating_output[i])),
                    name(OutputField::Meas),
                    o,
                )
                .unit(unit)
                .describe(format!("Measured {what}")),
                planned(
                    Variable::real("", vr(OutputField::Ref))
                        .input()
                        .start(s.ref_start.unwrap_or(operating_output[i])),
                    name(OutputField::Ref),
                    o,
                )
                .unit(unit)
                .describe(format!(
                    "Reference for {what} (held over the prediction horizon); unused when \
                     reference_file is set"
                )),
                planned(
                    Variable::real("", vr(OutputField::RefActive)).discrete_output(),
                    name(OutputField::RefActive),
                    o,
                )
                .unit(unit)
                .describe(format!(
                    "Reference for {what} at the last sample instant (the table's value with a \
                     reference_file, else {ref_name})"
                ))
                .feedthrough(),
                planned(
                    Variable::real("", vr(OutputField::Min))
                        .parameter()
                        .start(s.min.unwrap_or(f64::NEG_INFINITY))
                        .accepts_infinity(),
                    name(OutputField::Min),
                    o,
                )
                .unit(unit)
                .describe(format!("Soft lower bound on predicted {y} (-INF: none)")),
                planned(
                    Variable::real("", vr(OutputField::Max))
                        .parameter()
                        .start(s.max.unwrap_or(f64::INFINITY))
                        .accepts_infinity(),
                    name(OutputField::Max),
                    o,
                )
                .unit(unit)
                .describe(format!("Soft upper bound on predicted {y} (INF: none)")),
                planned(
                    Variable::real("", vr(OutputField::Scale))
                        .parameter()
                        .start(0.0)
                        .min(0.0),
                    name(OutputField::Scale),
                    o,
                )
                .unit(unit)
                .describe(format!(
                    "Scale factor of {y} (weights, noise and soft-bound slack act on \
                     {y}/{scale_name}); 0: the model file's output_span, 1 if it has none"
                )),
                planned(
                    Variable::real("", vr(OutputField::Weight))
                        .parameter()
                        .start(1.0)
                        .min(0.0),
                    name(OutputField::Weight),
                    o,
                )
                .describe(format!(
                    "Output weight on the scaled {y} (MATLAB default 1)"
                )),
            ]);
        }
        for (j, u) in m.inputs.iter().enumerate() {
            let s = self.signal(u);
            let unit = s.unit.as_ref();
            let what = s
                .description
                .clone()
                .unwrap_or_else(|| format!("input {u}"));
            let vr = |f| Layout::input(j, f);
            let name = |f| naming.input_variable(j, u, f);
            let scale_name = name(InputField::Scale);
            let origin = format!("input `{u}`");
            let o = origin.as_str();
            out.extend([
                planned(
                    Variable::real("", vr(InputField::Value)).discrete_output(),
                    u,
                    o,
                )
                .unit(unit)
                .describe(format!(
                    "Command for {what} (absolute: u0 + deviation), held between samples"
                ))
                .feedthrough(),
                planned(
                    Variable::real("", vr(InputField::Min))
                        .parameter()
                        .start(s.min.unwrap_or(f64::NEG_INFINITY))
                        .accepts_infinity(),
                    name(InputField::Min),
                    o,
                )
                .unit(unit)
                .describe(format!("Hard lower bound on {u} (-INF: none)")),
                planned(
                    Variable::real("", vr(InputField::Max))
                        .parameter()
                        .start(s.max.unwrap_or(f64::INFINITY))
                        .accepts_infinity(),
                    name(InputField::Max),
                    o,
                )
                .unit(unit)
                .describe(format!("Hard upper bound on {u} (INF: none)")),
                planned(
                    Variable::real("", vr(InputField::RateMax))
                        .parameter()
                        .start(s.rate_max.unwrap_or(f64::INFINITY))
                        .min(0.0)
                        .accepts_infinity(),
                    name(InputField::RateMax),
                    o,
                )
                .unit(unit)
                .describe(format!(
                    "Hard bound on |change of {u}| per sample (INF: none)"
                )),
                planned(
                    Variable::real("", vr(InputField::Scale))
                        .parameter()
                        .start(0.0)
                        .min(0.0),
                    name(InputField::Scale),
                    o,
                )
                .unit(unit)
                .describe(format!(
                    "Scale factor of {u} (MATLAB's ScaleFactor: weights and noise act on \
                     {u}/{scale_name}); 0: the model file's input_span, 1 if it has none"
                )),
                planned(
                    Variable::real("", vr(InputField::Start))
                        .parameter()
                        .start(s.start.unwrap_or(m.u0[j])),
                    name(InputField::Start),
                    o,
                )
                .unit(unit)
                .describe(format!(
                    "With start_at_rest: the value of {u} holding the plant before the first \
                     sample (the last move)"
                )),
                planned(
                    Variable::real("", vr(InputField::Weight))
                        .parameter()
                        .start(0.0)
                        .min(0.0),
                    name(InputField::Weight),
                    o,
                )
                .describe(format!(
                    "Input weight on the scaled {u} - u0 (MATLAB default 0)"
                )),
                planned(
                    Variable::real("", vr(InputField::RateWeight))
                        .parameter()
                        .start(0.1)
                        .min(0.0),
                    name(InputField::RateWeight),
                    o,
                )
                .describe(format!(
                    "Input-rate weight on the scaled {u} (MATLAB default 0.1)"
                )),
            ]);
        }
        // Table order (what importers list): the controller's connections first — the
        // measurements, the references, the moves — then the diagnostics, the common
        // parameters and each signal's parameters. (Value references do not depend on it.)
        let layout = Layout {
            ny: m.ny(),
            nu: m.nu(),
            nx: if self.model_set { 0 } else { m.nx() },
        };
        let rank = |p: &Planned| match layout.slot(p.var.vr) {
            Some(Slot::Output(_, OutputField::Meas)) => 0,
            Some(Slot::Output(_, OutputField::Ref)) => 1,
            Some(Slot::Input(_, InputField::Value)) => 2,
            _ if p.var.causality == Causality::Output => 3,
            _ => 4,
        };
        out.sort_by_key(rank);
        let arrays = self.array_naming(&out, layout);
        for p in &mut out {
            p.array = arrays.array_of(layout.slot(p.var.vr));
        }
        out.extend(self.fmi3_only_variables(layout));
        out
    }

    /// The FMI 3.0-only variables: `preview_input`, then `r_preview` (row-major), then
    /// the model matrices (each row-major).
    fn fmi3_only_variables(&self, layout: Layout) -> Vec<Planned> {
        const ORIGIN: &str = "the FMI 3.0 preview";
        const MATRIX_ORIGIN: &str = "the FMI 3.0 model matrices";
        let m = &self.model;
        let naming = Naming::of(m);
        let reference_start: Vec<f64> = m
            .outputs
            .iter()
            .zip(default_output(m))
            .map(|(y, y0)| self.signal(y).ref_start.unwrap_or(y0))
            .collect();
        let ref_names: Vec<String> = m
            .outputs
            .iter()
            .enumerate()
            .map(|(i, y)| naming.output_variable(i, y, OutputField::Ref))
            .collect();
        // One unit for the whole array: the outputs' when they share one.
        let unit = self.shared_unit(&m.outputs).flatten();
        layout
            .fmi3_slots()
            .map(|slot| {
                let name = naming
                    .variable(slot, &m.outputs, &m.inputs)
                    .expect("the layout's own slots");
                let planned = match slot {
                    Slot::Preview(_, i) => planned(
                        Variable::real("", slot.vr()).input().start(reference_start[i]),
                        name,
                        ORIGIN,
                    )
                    .unit(unit.as_ref())
                    .describe(format!(
                        "With {PREVIEW_INPUT}: row i is the reference for prediction step i, at \
                         t0 + (k+i)*Ts for the sample at t_k = t0 + k*Ts (columns {}), set by \
                         the master at every sample. Start: the references' start values",
                        ref_names.join(", ")
                    )),
                    Slot::Matrix(matrix, row, column) => {
                        let source = match matrix {
                            ModelMatrix::A => &m.a,
                            ModelMatrix::B => &m.b,
                            ModelMatrix::C => &m.c,
                            ModelMatrix::D => &m.d,
                        };
                        let planned = planned(
                            Variable::real("", slot.vr())
                                .parameter()
                                .start(source[(row, column)]),
                            name,
                            MATRIX_ORIGIN,
                        )
                        .describe(matrix_description(matrix, layout));
                        return Planned {
                            array: Some(matrix.name().to_string()),
                            columns: matrix.shape(&layout).1 as u32,
                            fmi3_only: true,
                            ..planned
                        };
                    }
                    _ => planned(
                        Variable::boolean("", slot.vr())
                            .parameter()
                            .start_boolean(false),
                        name,
                        ORIGIN,
                    )
                    .describe(format!(
                        "Track {PREVIEW} (the references of the horizon's {PREVIEW_ROWS} steps, set \
                         by the master) instead of holding the *_ref inputs; requires Np = \
                         {PREVIEW_ROWS} and no reference_file"
                    )),
                };
                Planned {
                    array: matches!(slot, Slot::Preview(..)).then(|| PREVIEW.to_string()),
                    columns: layout.ny as u32,
                    fmi3_only: true,
                    ..planned
                }
            })
            .collect()
    }

    /// `Some(unit)` when the signals share one unit (`Some(None)`: none has one),
    /// `None` when they differ.
    fn shared_unit(&self, signals: &[String]) -> Option<Option<String>> {
        let units: Vec<Option<String>> = signals.iter().map(|s| self.signal(s).unit).collect();
        match units.split_first() {
            Some((first, rest)) if rest.iter().any(|u| u != first) => None,
            Some((first, _)) => Some(first.clone()),
            None => Some(None),
        }
    }

    /// The stems of the FMI 3.0 arrays ([`ArrayNaming`]): the signals' indexed stems,
    /// else the roles, else (a side whose names would collide) none; a side whose
    /// signals differ in unit keeps its fields with a unit as scalars.
    fn array_naming(&self, planned: &[Planned], layout: Layout) -> ArrayNaming {
        let m = &self.model;
        let candidates = [
            (indexed_stem(&m.outputs), indexed_stem(&m.inputs)),
            (Some("y".to_string()), Some("u".to_string())),
        ];
        let (outputs_unit, inputs_unit) = (
            self.shared_unit(&m.outputs).is_some(),
            self.shared_unit(&m.inputs).is_some(),
        );
        let mut chosen = ArrayNaming {
            output_stem: None,
            input_stem: None,
            outputs_share_unit: outputs_unit,
            inputs_share_unit: inputs_unit,
        };
        // Each side independently: the first stem under which the side's arrays collide
        // with no other FMI 3.0 name.
        for side in [true, false] {
            for (y, u) in &candidates {
                let stem = if side { y } else { u };
                let Some(stem) = stem else { continue };
                let mut trial = chosen.clone();
                if side {
                    trial.output_stem = Some(stem.clone());
                } else {
                    trial.input_stem = Some(stem.clone());
                }
                let variables = planned
                    .iter()
                    .map(|p| (layout.slot(p.var.vr), p.name.as_str()));
                if trial.names_are_distinct(variables) {
                    chosen = trial;
                    break;
                }
            }
        }
        chosen
    }

    /// The table, its strings stored in `arena`.
    pub(crate) fn build(&self, arena: &mut Arena) -> BuiltTable {
        let m = &self.model;
        let planned = self.plan();
        // The controller's (FMI 2.0) inputs, on which every feed-through output depends;
        // FMI 3.0 adds its own inputs to them (ModelInfo::fmi3_variables).
        let inputs: Vec<&'static str> = planned
            .iter()
            .filter(|p| p.var.causality == Causality::Input && !p.fmi3_only)
            .map(|p| arena.str(p.name.clone()))
            .collect();
        let inputs = arena.names(inputs);
        let (mut variables, mut fmi3_variables) = (Vec::new(), Vec::new());
        // The elements of an array share their description, unit and array name: stored
        // once (a large model's A alone has tens of thousands of elements).
        let mut shared: HashMap<String, &'static str> = HashMap::new();
        let mut store = |arena: &mut Arena, text: String| -> &'static str {
            match shared.get(&text) {
                Some(stored) => stored,
                None => {
                    let stored = arena.str(text.clone());
                    shared.insert(text, stored);
                    stored
                }
            }
        };
        for p in planned {
            let mut var = p.var;
            var.name = arena.str(p.name);
            var.description = store(arena, p.description);
            if let Some(unit) = p.unit {
                var = var.unit(store(arena, unit));
            }
            if p.feedthrough {
                var = var.depends_on(inputs);
            }
            if let Some(array) = p.array {
                var = var.element_of_matrix(store(arena, array), p.columns);
            }
            if p.fmi3_only {
                fmi3_variables.push(var);
            } else {
                variables.push(var);
            }
        }
        let description = self.file.description.clone().unwrap_or_else(|| {
            format!(
                "Linear MPC (MATLAB MPC Toolbox semantics) for an identified model with {} \
                 states, inputs {} and outputs {}: condensed QP, steady-state Kalman filter \
                 with disturbance integrators for offset-free tracking",
                m.nx(),
                m.inputs.join(", "),
                m.outputs.join(", ")
            )
        });
        BuiltTable {
            model_identifier: arena.str(self.file.model_identifier.clone()),
            model_name: arena.str(
                self.file
                    .model_name
                    .clone()
                    .unwrap_or_else(|| self.file.model_identifier.clone()),
            ),
            description: arena.str(description),
            version: twolink_version::VERSION,
            generation_tool: twolink_version::GENERATION_TOOL,
            default_experiment: DefaultExperiment {
                start_time: 0.0,
                stop_time: 100.0 * m.ts,
                step_size: m.ts,
                tolerance: 1e-6,
            },
            naming_convention: Naming::of(m).convention,
            vendor_annotation: Some(arena.str(controller_signals(m).to_xml())),
            variables,
            fmi3_variables,
        }
    }
}

/// The description of a model matrix's FMI 3.0 array (one for all its elements).
fn matrix_description(matrix: ModelMatrix, layout: Layout) -> String {
    let (rows, columns) = matrix.shape(&layout);
    let role = match matrix {
        ModelMatrix::A => "State matrix A of x[k+1] = A x[k] + B (u[k] - u0)",
        ModelMatrix::B => "Input matrix B of x[k+1] = A x[k] + B (u[k] - u0)",
        ModelMatrix::C => "Output matrix C of y[k] = C x[k] + D (u[k] - u0) + y0",
        ModelMatrix::D => "Feed-through matrix D of y[k] = C x[k] + D (u[k] - u0) + y0",
    };
    format!(
        "{role}, {rows} x {columns}, row-major; start: resources/{MODEL_RESOURCE}'s. Changing \
         any of A, B, C, D makes the controller use resources/{MODEL_RESOURCE}'s model with \
         these matrices (its ts, u0, y0, signals and spans), checked at initialisation as a \
         model file is; refused with a model_path"
    )
}
