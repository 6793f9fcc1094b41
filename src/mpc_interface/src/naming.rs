//! How the MPC FMU's variable names derive from the model's signal names, and which
//! signal names and model identifiers are accepted.

use crate::{InputField, ModelMatrix, OutputField, Slot};
use std::collections::HashMap;
use twolink_fmi2::NamingConvention;
use twolink_fmi_schema::names;
use twolink_lti::StateSpaceModel;

/// Longest signal name accepted (bytes).
pub const MAX_SIGNAL_NAME_BYTES: usize = 256;

/// Whether `name` can be a model identifier: a C identifier of at most 64 characters
/// (it names the binary and prefixes the C functions).
pub fn valid_model_identifier(name: &str) -> bool {
    name.len() <= 64 && names::is_plain_identifier(name)
}

/// Why `name` cannot be a signal name, if it cannot: any FMI variable name is accepted
/// (the plant's own, under either naming convention) but an empty one, one longer than
/// [`MAX_SIGNAL_NAME_BYTES`], one with control characters (XML attributes cannot keep
/// them) or with spaces at either end (command lines and CSV headers trim them).
pub fn signal_name_problem(name: &str) -> Option<&'static str> {
    if name.is_empty() {
        Some("it is empty")
    } else if name.len() > MAX_SIGNAL_NAME_BYTES {
        Some("it is longer than 256 bytes")
    } else if name.chars().any(char::is_control) {
        Some("it holds a control character")
    } else if name.trim() != name {
        Some("it starts or ends with a space")
    } else {
        None
    }
}

/// How the MPC FMU's variable names derive from the model's signal names (README,
/// "An MPC FMU for your model"). Each input signal `u` gives the move variable `u`
/// itself (so it connects to the plant input of the same name); every other variable
/// adds its role to the signal's name:
///
/// - a signal whose name is a C identifier takes a suffix, under either convention:
///   `y_meas`, `y_ref`, `y_ref_active`, `y_min`, `y_max`, `y_scale`; `u_min`, `u_max`,
///   `du_max`, `u_scale`, `u_start` (the arm's `q1_meas`, `dtau1_max`);
/// - under the structured convention any other signal takes its role as a member,
///   `boom.end[1].meas`, `….ref`, `….ref_active`, `….min`, `….max`, `….scale`;
///   `motor.v[1].min`, `….max`, `….rate_max`, `….scale`, `….start`, the signal quoted as
///   a Q-name when it is not an identifier of the grammar (`der(x)` → `'der(x)'.meas`);
/// - under the flat convention (a signal no structured name can hold, e.g. `T in °C`)
///   the suffixes apply to every signal.
///
/// The weights are numbered, under every convention: `wy<i>`, `wu<j>`, `wdu<j>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Naming {
    pub convention: NamingConvention,
}

impl Naming {
    /// The flat convention: suffixes on every signal.
    pub const FLAT: Naming = Naming {
        convention: NamingConvention::Flat,
    };

    /// The naming of a table with these signals: flat when every signal is a C
    /// identifier (nothing to structure) or when one cannot be written in the
    /// structured grammar (an input must be a structured name itself, the move keeps
    /// it; an output a structured name or a Q-name's text); structured otherwise.
    pub fn for_signals<'a>(
        outputs: impl IntoIterator<Item = &'a String>,
        inputs: impl IntoIterator<Item = &'a String>,
    ) -> Naming {
        let outputs: Vec<&String> = outputs.into_iter().collect();
        let inputs: Vec<&String> = inputs.into_iter().collect();
        let all_plain = outputs
            .iter()
            .chain(&inputs)
            .all(|s| names::is_plain_identifier(s));
        let representable = inputs.iter().all(|u| names::is_structured_name(u))
            && outputs
                .iter()
                .all(|y| names::is_structured_name(y) || names::q_name(y).is_some());
        Naming {
            convention: if !all_plain && representable {
                NamingConvention::Structured
            } else {
                NamingConvention::Flat
            },
        }
    }

    /// The naming of a model's signals.
    pub fn of(model: &StateSpaceModel) -> Naming {
        Naming::for_signals(&model.outputs, &model.inputs)
    }

    /// `signal` with `role` added: a suffix, or a member under the structured convention
    /// (see the type's docs).
    fn derive(&self, signal: &str, member: &str, suffix: impl FnOnce(&str) -> String) -> String {
        if self.convention == NamingConvention::Structured && !names::is_plain_identifier(signal) {
            let base = if names::is_structured_identifier(signal) {
                signal.to_string()
            } else {
                names::q_name(signal)
                    .expect("a structured naming quotes every output (for_signals)")
            };
            format!("{base}.{member}")
        } else {
            suffix(signal)
        }
    }

    /// The name of output `i`'s (0-based) variable `field`, the output being `y`.
    pub fn output_variable(&self, i: usize, y: &str, field: OutputField) -> String {
        let (member, suffix) = match field {
            OutputField::Meas => ("meas", "_meas"),
            OutputField::Ref => ("ref", "_ref"),
            OutputField::RefActive => ("ref_active", "_ref_active"),
            OutputField::Min => ("min", "_min"),
            OutputField::Max => ("max", "_max"),
            OutputField::Scale => ("scale", "_scale"),
            OutputField::Weight => return format!("wy{}", i + 1),
        };
        self.derive(y, member, |s| format!("{s}{suffix}"))
    }

    /// The name of input `j`'s (0-based) variable `field`, the input being `u`.
    pub fn input_variable(&self, j: usize, u: &str, field: InputField) -> String {
        let (member, suffix) = match field {
            InputField::Value => return u.to_string(),
            InputField::Min => ("min", "_min"),
            InputField::Max => ("max", "_max"),
            InputField::RateMax => return self.derive(u, "rate_max", |s| format!("d{s}_max")),
            InputField::Scale => ("scale", "_scale"),
            InputField::Start => ("start", "_start"),
            InputField::Weight => return format!("wu{}", j + 1),
            InputField::RateWeight => return format!("wdu{}", j + 1),
        };
        self.derive(u, member, |s| format!("{s}{suffix}"))
    }

    /// The name of the variable in `slot` of a table with these signals (`None`: a
    /// signal index past them): what a host sets or reads.
    pub fn variable<S: AsRef<str>>(
        &self,
        slot: Slot,
        outputs: &[S],
        inputs: &[S],
    ) -> Option<String> {
        Some(match slot {
            Slot::Common(c) => c.name().to_string(),
            Slot::Output(i, f) => self.output_variable(i, outputs.get(i)?.as_ref(), f),
            Slot::Input(j, f) => self.input_variable(j, inputs.get(j)?.as_ref(), f),
            Slot::PreviewInput => PREVIEW_INPUT.to_string(),
            Slot::Preview(k, i) => {
                outputs.get(i)?;
                format!("{PREVIEW}[{},{}]", k + 1, i + 1)
            }
            Slot::Matrix(m, row, column) => format!("{}[{},{}]", m.name(), row + 1, column + 1),
        })
    }

    /// The output signal whose measurement variable is `name` (the inverse of
    /// [`Naming::output_variable`] for [`OutputField::Meas`]), if it is one.
    pub fn output_of_measurement(&self, name: &str) -> Option<String> {
        let candidate = match name.strip_suffix(".meas") {
            Some(base) if self.convention == NamingConvention::Structured => {
                names::unquote_q_name(base).unwrap_or_else(|| base.to_string())
            }
            _ => name.strip_suffix("_meas")?.to_string(),
        };
        (self.output_variable(0, &candidate, OutputField::Meas) == name).then_some(candidate)
    }
}

/// The FMI 3.0 array input of the reference preview, `r_preview[Np, ny]`.
pub const PREVIEW: &str = "r_preview";
/// The FMI 3.0 Boolean parameter that makes the controller track `r_preview`.
pub const PREVIEW_INPUT: &str = "preview_input";

/// The FMI 3.0 arrays of the per-signal variables. Each field of the outputs' blocks is
/// one `Float64` array over the outputs (in model order), each field of the inputs'
/// blocks one over the inputs; the elements keep their FMI 2.0 names (in messages and in
/// the array's description). The arrays are named by a *stem* per side:
///
/// - when a side's signals are `<stem>1`, `<stem>2`, … `<stem>n` in order, with `<stem>`
///   a C identifier (the arm's `q1, q2` and `tau1, tau2`), the stem is `<stem>`: `q_meas`,
///   `q_ref`, `q_ref_active`, `q_min`, `q_max`, `q_scale`; `tau`, `tau_min`, `tau_max`,
///   `dtau_max`, `tau_scale`, `tau_start` — the FMI 2.0 names without the index;
/// - otherwise (other names, structured names such as `boom.end[1]`, a single signal
///   without an index) the stem is the role: `y` for the outputs (`y_meas`, `y_ref`, …),
///   `u` for the inputs (`u`, `u_min`, …, `du_max`);
/// - the weights are `wy`, `wu`, `wdu` under both;
/// - one signal gives arrays of one element (a tool's code is the same for any model);
/// - a field whose signals have different units (from the signal table) stays scalars,
///   with the FMI 2.0 names (an FMI 3.0 array has one unit); so does a side whose array
///   names would collide with another FMI 3.0 name under both stems.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ArrayNaming {
    /// The outputs' stem; `None`: their fields stay scalars.
    pub output_stem: Option<String>,
    /// The inputs' stem; `None`: their fields stay scalars.
    pub input_stem: Option<String>,
    /// Whether the outputs share one unit (else their fields with a unit stay scalars).
    pub outputs_share_unit: bool,
    /// Whether the inputs share one unit.
    pub inputs_share_unit: bool,
}

/// `<stem>` when `signals` are `<stem>1` … `<stem>n` in order, `<stem>` a C identifier.
pub fn indexed_stem(signals: &[String]) -> Option<String> {
    let first = signals.first()?.strip_suffix('1')?;
    let all = signals
        .iter()
        .enumerate()
        .all(|(i, s)| s.strip_prefix(first) == Some(&(i + 1).to_string()));
    (all && names::is_plain_identifier(first)).then(|| first.to_string())
}

impl ArrayNaming {
    /// The FMI 3.0 array holding the variable in `slot`, if it is an element of one.
    pub fn array_of(&self, slot: Option<Slot>) -> Option<String> {
        match slot? {
            Slot::Output(_, field) => {
                let unitless = field == OutputField::Weight;
                let stem = self.output_stem.as_ref()?;
                (unitless || self.outputs_share_unit).then(|| Self::output_array(stem, field))
            }
            Slot::Input(_, field) => {
                let unitless = matches!(field, InputField::Weight | InputField::RateWeight);
                let stem = self.input_stem.as_ref()?;
                (unitless || self.inputs_share_unit).then(|| Self::input_array(stem, field))
            }
            _ => None,
        }
    }

    /// Whether the FMI 3.0 names of a table's FMI 2.0 variables (`(slot, name)`) under
    /// this naming are distinct from each other and from `time`, [`PREVIEW`],
    /// [`PREVIEW_INPUT`] and the model matrices' names: each array one name, each scalar
    /// its own.
    pub fn names_are_distinct<'a>(
        &self,
        variables: impl IntoIterator<Item = (Option<Slot>, &'a str)>,
    ) -> bool {
        // name → the array's field (side, offset), or None for a scalar.
        let mut owners: HashMap<String, Option<(bool, usize)>> = ["time", PREVIEW, PREVIEW_INPUT]
            .into_iter()
            .chain(ModelMatrix::ALL.map(ModelMatrix::name))
            .map(|n| (n.to_string(), None))
            .collect();
        for (slot, name) in variables {
            let field = match slot {
                Some(Slot::Output(_, f)) => Some((true, f as usize)),
                Some(Slot::Input(_, f)) => Some((false, f as usize)),
                _ => None,
            };
            let (fmi3_name, field) = match self.array_of(slot) {
                Some(array) => (array, field),
                None => (name.to_string(), None),
            };
            match owners.get(&fmi3_name) {
                Some(owner) if field.is_none() || *owner != field => return false,
                _ => {
                    owners.insert(fmi3_name, field);
                }
            }
        }
        true
    }

    /// The FMI 3.0 array of output field `field` under the stem `stem`.
    pub fn output_array(stem: &str, field: OutputField) -> String {
        match field {
            OutputField::Weight => "wy".to_string(),
            f => Naming::FLAT.output_variable(0, stem, f),
        }
    }

    /// The FMI 3.0 array of input field `field` under the stem `stem`.
    pub fn input_array(stem: &str, field: InputField) -> String {
        match field {
            InputField::Weight => "wu".to_string(),
            InputField::RateWeight => "wdu".to_string(),
            f => Naming::FLAT.input_variable(0, stem, f),
        }
    }
}

/// `name` turned into a C identifier (for a model identifier from a file stem): every
/// other character becomes `_`, and a leading digit gets a `_` in front.
pub fn sanitise_identifier(name: &str) -> String {
    let mut out: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if !out.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') {
        out.insert(0, '_');
    }
    out
}
