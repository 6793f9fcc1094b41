//! How the MPC FMU's variable names derive from the model's signal names, and which
//! signal names and model identifiers are accepted.

use crate::{InputField, OutputField, Slot};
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
