//! The one declaration of an FMU's variables.
//!
//! Each FMU declares its variables with [`crate::fmi2_variables!`], which builds the
//! `static VARIABLES: &[Variable]` table with the `const` builders below. The glue uses
//! it for everything: checking value references, types and the FMI 2.0 rules on when a
//! variable may be set, applying start values, the GUID, and generating
//! `modelDescription.xml`. Nothing else declares a variable.

use sha2::{Digest, Sha256};
pub use twolink_fmi_schema::{Causality, Initial, NamingConvention, VarType, Variability};

pub type ValueReference = u32;

/// The scalar type and its type-specific attributes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VarKind {
    Real {
        start: Option<f64>,
        unit: Option<&'static str>,
        min: Option<f64>,
        max: Option<f64>,
        /// Whether ±∞ is an accepted value (e.g. "no bound"). NaN never is.
        accepts_infinity: bool,
    },
    Integer {
        start: Option<i32>,
        min: Option<i32>,
        max: Option<i32>,
    },
    Boolean {
        start: Option<bool>,
    },
    String {
        start: Option<&'static str>,
    },
}

/// One `ScalarVariable`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variable {
    pub name: &'static str,
    pub vr: ValueReference,
    pub kind: VarKind,
    pub causality: Causality,
    pub variability: Variability,
    pub initial: Option<Initial>,
    pub description: &'static str,
    /// For outputs: the inputs it depends on directly (FMI `dependencies`); `None`
    /// leaves the attribute out, which means "depends on every input".
    pub dependencies: Option<&'static [&'static str]>,
    /// For initial unknowns (calculated outputs): the knowns of Initialization Mode
    /// (inputs and exact parameters) its initial value depends on (`InitialUnknowns`
    /// `dependencies`). `None`: every known, listed in full.
    pub initial_dependencies: Option<&'static [&'static str]>,
    /// For the derivative of a continuous-time state (Model Exchange): the state's name
    /// (FMI `derivative` attribute). The states are the variables so named, in the order
    /// of their derivatives in the table.
    pub derivative_of: Option<&'static str>,
    /// FMI 3.0 only: the name of the array variable this scalar is an element of
    /// (`q1`, `q2` → `q[2]`); the elements of one array are the variables naming it, in
    /// table order. FMI 2.0 has no arrays and ignores it (the GUID does not hash it).
    pub element_of: Option<&'static str>,
    /// FMI 3.0 only: the number of columns of the array `element_of` names when it is a
    /// matrix (its elements row-major; the number of rows follows from the count); 0
    /// for a vector. Every element of one array gives the same number.
    pub array_columns: u32,
}

impl Variable {
    const fn new(name: &'static str, vr: ValueReference, kind: VarKind) -> Self {
        Variable {
            name,
            vr,
            kind,
            causality: Causality::Local,
            variability: Variability::Continuous,
            initial: None,
            description: "",
            dependencies: None,
            initial_dependencies: None,
            derivative_of: None,
            element_of: None,
            array_columns: 0,
        }
    }

    /// A Real variable; set causality etc. with the builders.
    pub const fn real(name: &'static str, vr: ValueReference) -> Self {
        Self::new(
            name,
            vr,
            VarKind::Real {
                start: None,
                unit: None,
                min: None,
                max: None,
                accepts_infinity: false,
            },
        )
    }
    pub const fn integer(name: &'static str, vr: ValueReference) -> Self {
        Self::new(
            name,
            vr,
            VarKind::Integer {
                start: None,
                min: None,
                max: None,
            },
        )
    }
    pub const fn boolean(name: &'static str, vr: ValueReference) -> Self {
        Self::new(name, vr, VarKind::Boolean { start: None })
    }
    pub const fn string(name: &'static str, vr: ValueReference) -> Self {
        Self::new(name, vr, VarKind::String { start: None })
    }

    /// A fixed parameter (set before initialisation only), `initial="exact"`.
    pub const fn parameter(mut self) -> Self {
        self.causality = Causality::Parameter;
        self.variability = Variability::Fixed;
        self.initial = Some(Initial::Exact);
        self
    }
    /// A tunable parameter (may also be set between steps), `initial="exact"`.
    pub const fn tunable_parameter(mut self) -> Self {
        self.causality = Causality::Parameter;
        self.variability = Variability::Tunable;
        self.initial = Some(Initial::Exact);
        self
    }
    /// A continuous input (needs a start value).
    pub const fn input(mut self) -> Self {
        self.causality = Causality::Input;
        self.variability = Variability::Continuous;
        self.initial = None;
        self
    }
    /// A continuous output, calculated by the FMU.
    pub const fn output(mut self) -> Self {
        self.causality = Causality::Output;
        self.variability = Variability::Continuous;
        self.initial = Some(Initial::Calculated);
        self
    }
    /// A discrete output (changes only at communication points), calculated.
    pub const fn discrete_output(mut self) -> Self {
        self.causality = Causality::Output;
        self.variability = Variability::Discrete;
        self.initial = Some(Initial::Calculated);
        self
    }
    /// A continuous local variable, calculated by the FMU (e.g. a state derivative).
    pub const fn local(mut self) -> Self {
        self.causality = Causality::Local;
        self.variability = Variability::Continuous;
        self.initial = Some(Initial::Calculated);
        self
    }
    /// Declare this Real variable the time derivative of the continuous-time state
    /// `state` (Model Exchange; the model implements [`crate::ContinuousModel`]).
    pub const fn derivative_of(mut self, state: &'static str) -> Self {
        self.derivative_of = Some(state);
        self
    }
    /// In FMI 3.0, make this scalar the next element of the array variable `array`.
    pub const fn element_of(mut self, array: &'static str) -> Self {
        self.element_of = Some(array);
        self
    }
    /// In FMI 3.0, make this scalar the next element (row-major) of the matrix `array`
    /// with `columns` columns.
    pub const fn element_of_matrix(mut self, array: &'static str, columns: u32) -> Self {
        self.element_of = Some(array);
        self.array_columns = columns;
        self
    }
    /// Declare the direct feed-through of an output: the inputs its value at a
    /// communication point depends on without a step (`&[]`: none).
    pub const fn depends_on(mut self, inputs: &'static [&'static str]) -> Self {
        self.dependencies = Some(inputs);
        self
    }
    /// Declare what the initial value of an output is computed from: the inputs and
    /// parameters it depends on in Initialization Mode (default: all of them).
    pub const fn initially_depends_on(mut self, knowns: &'static [&'static str]) -> Self {
        self.initial_dependencies = Some(knowns);
        self
    }
    pub const fn describe(mut self, description: &'static str) -> Self {
        self.description = description;
        self
    }
    pub const fn unit(mut self, unit: &'static str) -> Self {
        if let VarKind::Real { unit: u, .. } = &mut self.kind {
            *u = Some(unit);
        }
        self
    }
    pub const fn start(mut self, value: f64) -> Self {
        if let VarKind::Real { start, .. } = &mut self.kind {
            *start = Some(value);
        }
        self
    }
    pub const fn min(mut self, value: f64) -> Self {
        if let VarKind::Real { min, .. } = &mut self.kind {
            *min = Some(value);
        }
        self
    }
    pub const fn max(mut self, value: f64) -> Self {
        if let VarKind::Real { max, .. } = &mut self.kind {
            *max = Some(value);
        }
        self
    }
    pub const fn accepts_infinity(mut self) -> Self {
        if let VarKind::Real {
            accepts_infinity, ..
        } = &mut self.kind
        {
            *accepts_infinity = true;
        }
        self
    }
    pub const fn start_integer(mut self, value: i32) -> Self {
        if let VarKind::Integer { start, .. } = &mut self.kind {
            *start = Some(value);
        }
        self
    }
    pub const fn range_integer(mut self, lo: i32, hi: i32) -> Self {
        if let VarKind::Integer { min, max, .. } = &mut self.kind {
            *min = Some(lo);
            *max = Some(hi);
        }
        self
    }
    pub const fn start_boolean(mut self, value: bool) -> Self {
        if let VarKind::Boolean { start } = &mut self.kind {
            *start = Some(value);
        }
        self
    }
    pub const fn start_string(mut self, value: &'static str) -> Self {
        if let VarKind::String { start } = &mut self.kind {
            *start = Some(value);
        }
        self
    }

    pub fn var_type(&self) -> VarType {
        match self.kind {
            VarKind::Real { .. } => VarType::Real,
            VarKind::Integer { .. } => VarType::Integer,
            VarKind::Boolean { .. } => VarType::Boolean,
            VarKind::String { .. } => VarType::String,
        }
    }
}

/// What the whole FMU looks like from outside.
#[derive(Debug, Clone, Copy)]
pub struct ModelInfo {
    pub model_identifier: &'static str,
    pub model_name: &'static str,
    pub description: &'static str,
    pub version: &'static str,
    /// The `generationTool` attribute: the tool and build that wrote the description.
    pub generation_tool: &'static str,
    pub variables: &'static [Variable],
    /// Variables of the FMI 3.0 interface only (e.g. an array input FMI 2.0 could only
    /// spell as hundreds of scalars): FMI 2.0 — its `modelDescription.xml`, GUID and
    /// get/set — does not see them; FMI 3.0 sees them after [`ModelInfo::variables`].
    /// Their start values apply to every instance. An FMI 3.0-only input feeds every
    /// output that depends directly on all of the FMI 2.0 inputs ("depends on every
    /// input" holds in both views).
    pub fmi3_variables: &'static [Variable],
    pub default_experiment: DefaultExperiment,
    /// `variableNamingConvention`: `Structured` when the names use the structured
    /// grammar (and every name follows it).
    pub naming_convention: NamingConvention,
    /// The content of `<VendorAnnotations><Tool name="twolink">` (XML, already
    /// escaped), if any: machine-readable facts a master may use (the MPC FMU's map from
    /// the plant's signals to its variables). It is derived from the variable names, so
    /// the GUID does not hash it.
    pub vendor_annotation: Option<&'static str>,
}

/// `<DefaultExperiment>`: what `fmpy simulate` uses when nothing is given.
#[derive(Debug, Clone, Copy)]
pub struct DefaultExperiment {
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
    /// Relative tolerance for importers that integrate a Model Exchange FMU
    /// (Co-Simulation here steps with fixed steps and does not use it).
    pub tolerance: f64,
}

/// Problems in a variable table (checked by [`ModelInfo::check`] and by each FMU's tests).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    #[error("variables `{first}` and `{second}` share value reference {vr} and type {ty}")]
    DuplicateReference {
        first: &'static str,
        second: &'static str,
        vr: ValueReference,
        ty: &'static str,
    },
    #[error("variable name `{0}` is declared twice")]
    DuplicateName(&'static str),
    #[error("variable `{name}` ({causality:?}) needs a start value")]
    MissingStart {
        name: &'static str,
        causality: Causality,
    },
    #[error("variable `{name}` is an output and must not have a start value (initial=calculated)")]
    CalculatedWithStart { name: &'static str },
    #[error("output `{name}` depends on `{dependency}`, which is not an input")]
    BadDependency {
        name: &'static str,
        dependency: &'static str,
    },
    #[error(
        "the initial value of `{name}` depends on `{dependency}`, which is neither an input \
         nor an exact parameter"
    )]
    BadInitialDependency {
        name: &'static str,
        dependency: &'static str,
    },
    #[error(
        "`{name}` is declared the derivative of `{state}`, which is not a continuous Real \
         variable of the table (or is the state of another derivative too)"
    )]
    BadDerivative {
        name: &'static str,
        state: &'static str,
    },
}

impl ModelInfo {
    /// Find a variable by value reference *and* type (FMI 2.0 value references are unique
    /// per type, not globally).
    pub fn variable(&self, vr: ValueReference, ty: VarType) -> Option<&'static Variable> {
        self.variables
            .iter()
            .find(|v| v.vr == vr && v.var_type() == ty)
    }

    /// Every variable of both views: the FMI 2.0 ones, then the FMI 3.0-only ones.
    pub fn all_variables(&self) -> impl Iterator<Item = &'static Variable> {
        self.variables.iter().chain(self.fmi3_variables)
    }

    pub fn variable_by_name(&self, name: &str) -> Option<&'static Variable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// Whether the table declares continuous-time states (state derivatives): then the
    /// FMU supports Model Exchange too, and its model must implement
    /// [`crate::ContinuousModel`] (`export_fmi2!` checks this at compile time).
    pub const fn declares_derivatives(&self) -> bool {
        let mut i = 0;
        while i < self.variables.len() {
            if self.variables[i].derivative_of.is_some() {
                return true;
            }
            i += 1;
        }
        false
    }

    /// The continuous-time states as `(state, derivative)` pairs, in the order of the
    /// derivatives in the table: the order of the state vector of Model Exchange.
    /// A derivative whose state is not in the table is left out (`check` reports it).
    pub fn continuous_states(&self) -> Vec<(&'static Variable, &'static Variable)> {
        self.variables
            .iter()
            .filter_map(|d| {
                let state = self.variable_by_name(d.derivative_of?)?;
                Some((state, d))
            })
            .collect()
    }

    /// Consistency rules of FMI 2.0 that the table must follow.
    pub fn check(&self) -> Result<(), TableError> {
        let all: Vec<&'static Variable> = self.all_variables().collect();
        // Hashed, not pairwise: an FMI 3.0 matrix of a large model has tens of
        // thousands of elements.
        let mut names = std::collections::HashSet::with_capacity(all.len());
        let mut references = std::collections::HashMap::with_capacity(all.len());
        for &b in &all {
            if !names.insert(b.name) {
                return Err(TableError::DuplicateName(b.name));
            }
            let ty = b.var_type().as_str();
            if let Some(first) = references.insert((b.vr, ty), b.name) {
                return Err(TableError::DuplicateReference {
                    first,
                    second: b.name,
                    vr: b.vr,
                    ty,
                });
            }
        }
        for &a in &all {
            let has_start = match a.kind {
                VarKind::Real { start, .. } => start.is_some(),
                VarKind::Integer { start, .. } => start.is_some(),
                VarKind::Boolean { start } => start.is_some(),
                VarKind::String { start } => start.is_some(),
            };
            let needs_start = matches!(a.causality, Causality::Input | Causality::Parameter);
            if needs_start && !has_start {
                return Err(TableError::MissingStart {
                    name: a.name,
                    causality: a.causality,
                });
            }
            if a.initial == Some(Initial::Calculated) && has_start {
                return Err(TableError::CalculatedWithStart { name: a.name });
            }
            for dependency in a.dependencies.unwrap_or(&[]) {
                let is_input = self
                    .variable_by_name(dependency)
                    .is_some_and(|d| d.causality == Causality::Input);
                if !is_input {
                    return Err(TableError::BadDependency {
                        name: a.name,
                        dependency,
                    });
                }
            }
            if let Some(state) = a.derivative_of {
                let valid = |v: &Variable| {
                    v.var_type() == VarType::Real && v.variability == Variability::Continuous
                };
                let states_of_others = self
                    .variables
                    .iter()
                    .filter(|v| v.derivative_of == Some(state))
                    .count();
                if !valid(a)
                    || !self.variable_by_name(state).is_some_and(valid)
                    || states_of_others != 1
                {
                    return Err(TableError::BadDerivative {
                        name: a.name,
                        state,
                    });
                }
            }
            for dependency in a.initial_dependencies.unwrap_or(&[]) {
                let is_known = self.variable_by_name(dependency).is_some_and(|d| {
                    d.causality == Causality::Input || d.initial == Some(Initial::Exact)
                });
                if !is_known {
                    return Err(TableError::BadInitialDependency {
                        name: a.name,
                        dependency,
                    });
                }
            }
        }
        Ok(())
    }

    /// The GUID: a hash of everything an importer relies on. It changes whenever the
    /// interface changes, so a stale `modelDescription.xml` is refused at
    /// `fmi2Instantiate`.
    ///
    /// The hashed bytes (SHA-256, first 16 bytes shown as a GUID): the model identifier,
    /// then for each variable in table order its name, value reference, type,
    /// causality, variability, initial, start, unit, min, max, whether ±∞ is accepted,
    /// dependencies and initial dependencies. Encodings: text as its UTF-8 bytes and a
    /// 0 byte; integers as 4 little-endian bytes; f64 as the 8 little-endian bytes of
    /// its bit pattern; booleans as one byte 0/1; an optional value as a byte 0 (absent)
    /// or 1 followed by the value; a list as its length (4 bytes) and its items; then,
    /// for a state derivative only, the byte `d` and the state's name (so a table
    /// without derivatives hashes the same whether or not derivatives are supported). The description is left out: rewording it
    /// does not change the interface.
    pub fn guid(&self) -> String {
        let mut hasher = Sha256::new();
        let text = |h: &mut Sha256, t: &str| {
            h.update(t.as_bytes());
            h.update([0]);
        };
        text(&mut hasher, self.model_identifier);
        for v in self.variables {
            text(&mut hasher, v.name);
            hasher.update(v.vr.to_le_bytes());
            text(&mut hasher, v.var_type().as_str());
            text(&mut hasher, v.causality.as_str());
            text(&mut hasher, v.variability.as_str());
            hash_option(&mut hasher, v.initial, |h, i| text(h, i.as_str()));
            match v.kind {
                VarKind::Real {
                    start,
                    unit,
                    min,
                    max,
                    accepts_infinity,
                } => {
                    let real = |h: &mut Sha256, x: f64| h.update(x.to_bits().to_le_bytes());
                    hash_option(&mut hasher, start, real);
                    hash_option(&mut hasher, unit, |h, u| text(h, u));
                    hash_option(&mut hasher, min, real);
                    hash_option(&mut hasher, max, real);
                    hasher.update([u8::from(accepts_infinity)]);
                }
                VarKind::Integer { start, min, max } => {
                    let int = |h: &mut Sha256, x: i32| h.update(x.to_le_bytes());
                    hash_option(&mut hasher, start, int);
                    hash_option(&mut hasher, min, int);
                    hash_option(&mut hasher, max, int);
                }
                VarKind::Boolean { start } => {
                    hash_option(&mut hasher, start, |h, b| h.update([u8::from(b)]));
                }
                VarKind::String { start } => {
                    hash_option(&mut hasher, start, |h, s| text(h, s));
                }
            }
            for list in [v.dependencies, v.initial_dependencies] {
                hash_option(&mut hasher, list, |h, names| {
                    h.update((names.len() as u32).to_le_bytes());
                    for name in names {
                        text(h, name);
                    }
                });
            }
            if let Some(state) = v.derivative_of {
                hasher.update(b"d");
                text(&mut hasher, state);
            }
        }
        let digest = hasher.finalize();
        let hex: String = digest[..16].iter().map(|b| format!("{b:02x}")).collect();
        format!(
            "{{{}-{}-{}-{}-{}}}",
            &hex[0..8],
            &hex[8..12],
            &hex[12..16],
            &hex[16..20],
            &hex[20..32]
        )
    }
}

/// An optional value in the GUID's byte format: 0, or 1 and the value.
fn hash_option<T>(hasher: &mut Sha256, value: Option<T>, mut write: impl FnMut(&mut Sha256, T)) {
    match value {
        None => hasher.update([0]),
        Some(v) => {
            hasher.update([1]);
            write(hasher, v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(variables: &'static [Variable]) -> ModelInfo {
        ModelInfo {
            model_identifier: "m",
            model_name: "m",
            description: "",
            version: "1",
            generation_tool: "test",
            variables,
            fmi3_variables: &[],
            naming_convention: NamingConvention::Flat,
            vendor_annotation: None,
            default_experiment: DefaultExperiment {
                start_time: 0.0,
                stop_time: 1.0,
                step_size: 0.1,
                tolerance: 1e-6,
            },
        }
    }

    static LAG: &[Variable] = &[
        Variable::real("x", 0).output(),
        Variable::real("u", 1).input().start(0.0),
        Variable::real("der(x)", 2).local().derivative_of("x"),
    ];
    static NO_STATE: &[Variable] = &[Variable::real("der(y)", 0).local().derivative_of("y")];
    static TWICE: &[Variable] = &[
        Variable::real("x", 0).output(),
        Variable::real("d1", 1).local().derivative_of("x"),
        Variable::real("d2", 2).local().derivative_of("x"),
    ];

    #[test]
    fn every_unit_used_is_declared() {
        static VARS: [Variable; 3] = [
            Variable::real("a", 1).parameter().start(1.0).unit("mol%"),
            Variable::real("b", 2).parameter().start(1.0).unit("rad"),
            Variable::real("c", 3).parameter().start(1.0).unit("mol%"),
        ];
        let xml = crate::model_description_xml(&info(&VARS));
        assert!(xml.contains("<Unit name=\"mol%\"/>"), "{xml}");
        assert_eq!(xml.matches("<Unit name=\"mol%\"").count(), 1);
        assert!(xml.contains("<Unit name=\"rad\">\n      <BaseUnit rad=\"1\"/>"));
        assert!(xml.contains("variableNamingConvention=\"flat\""));
    }

    #[test]
    fn state_derivatives_pair_with_their_states() {
        let lag = info(LAG);
        assert!(lag.declares_derivatives());
        lag.check().unwrap();
        let states: Vec<_> = lag
            .continuous_states()
            .iter()
            .map(|(s, d)| (s.name, d.name))
            .collect();
        assert_eq!(states, [("x", "der(x)")]);
        assert!(!info(&LAG[..2]).declares_derivatives());
        for bad in [NO_STATE, TWICE] {
            let e = info(bad).check().unwrap_err();
            assert!(matches!(e, TableError::BadDerivative { .. }), "{e}");
        }
    }

    #[test]
    fn model_exchange_appears_only_with_derivatives() {
        // (That a table without derivatives keeps its GUID is checked by the MPC FMU's
        // committed modelDescription.xml.)
        assert_ne!(info(LAG).guid(), info(&LAG[..2]).guid());
        let xml = crate::model_description_xml(&info(LAG));
        assert!(
            xml.contains(r#"<ModelExchange modelIdentifier="m""#),
            "{xml}"
        );
        assert!(xml.contains(r#"<Real derivative="1"/>"#), "{xml}");
        assert!(
            xml.contains("<Derivatives>\n      <Unknown index=\"3\"/>"),
            "{xml}"
        );
        let cs_only = crate::model_description_xml(&info(&LAG[..2]));
        assert!(!cs_only.contains("ModelExchange") && !cs_only.contains("Derivatives"));
    }
}
