//! FMI 3.0 from the same glue: the same instances, state machine, guard, variable table
//! and FMU state as FMI 2.0, seen through [`View`] (the table's scalars grouped into
//! the arrays its entries name with `.element_of("q")`, plus the independent variable
//! `time` that FMI 3.0 requires). [`crate::export_fmi3!`] exports the `fmi3*` symbols
//! beside the `fmi2*` ones, so one binary serves both archives.

pub mod api;
mod export;
pub mod model_description;

use crate::variables::{ModelInfo, ValueReference, VarKind, VarType, Variable};
use sha2::{Digest, Sha256};

/// One FMI 3.0 variable: a scalar of the table, an array of its elements, or `time`.
#[derive(Debug, Clone)]
pub struct Variable3 {
    pub name: &'static str,
    /// The FMI 3.0 value reference: the scalar's, or the first element's.
    pub vr: ValueReference,
    /// The table's scalars it holds, in row-major order; empty for `time`.
    pub elements: Vec<&'static Variable>,
    /// Declared as an array (`<Dimension>`), even of one element.
    pub array: bool,
    /// The array's extents (`<Dimension start=…>`, row-major): `[n]` for a vector,
    /// `[rows, columns]` for a matrix; empty for a scalar.
    pub dimensions: Vec<usize>,
}

impl Variable3 {
    /// The first element: the causality, variability, type and unit of the whole array.
    pub fn head(&self) -> Option<&'static Variable> {
        self.elements.first().copied()
    }

    /// The name FMI 3.0 gives element `index` (row-major) of this array: `q[2]`, or
    /// `A[1,2]` for a matrix (1-based, as structured names number elements).
    pub fn element_name(&self, index: usize) -> String {
        let at = match self.dimensions[..] {
            [_, columns] => format!("{},{}", index / columns + 1, index % columns + 1),
            _ => (index + 1).to_string(),
        };
        format!("{}[{at}]", self.name)
    }

    pub fn is_time(&self) -> bool {
        self.elements.is_empty()
    }
}

/// The variable table as FMI 3.0 sees it.
#[derive(Debug, Clone)]
pub struct View {
    /// `time` first, then the table's variables in table order (an array where its first
    /// element is).
    pub variables: Vec<Variable3>,
}

/// The value reference of `time`: 0 unless the table uses it, then one past the largest.
fn time_reference(info: &ModelInfo) -> ValueReference {
    if info.variables.iter().any(|v| v.vr == 0) {
        info.variables.iter().map(|v| v.vr).max().unwrap_or(0) + 1
    } else {
        0
    }
}

impl View {
    /// Group the table; a table whose arrays mix types, causalities, variabilities or
    /// units, or whose FMI 3.0 value references collide, is refused with the reason.
    pub fn new(info: &'static ModelInfo) -> Result<View, String> {
        let mut variables = vec![Variable3 {
            name: "time",
            vr: time_reference(info),
            elements: Vec::new(),
            array: false,
            dimensions: Vec::new(),
        }];
        for v in info.all_variables() {
            match v.element_of {
                None => variables.push(Variable3 {
                    name: v.name,
                    vr: v.vr,
                    elements: vec![v],
                    array: false,
                    dimensions: Vec::new(),
                }),
                Some(array) => match variables.iter_mut().find(|a| a.array && a.name == array) {
                    Some(a) => {
                        let head = a.elements[0];
                        let unit = |x: &Variable| match x.kind {
                            VarKind::Real { unit, .. } => unit,
                            _ => None,
                        };
                        if head.var_type() != v.var_type()
                            || head.causality != v.causality
                            || head.variability != v.variability
                            || head.initial != v.initial
                            || unit(head) != unit(v)
                            || head.array_columns != v.array_columns
                        {
                            return Err(format!(
                                "`{}` and `{}` are elements of the array `{array}` but differ \
                                 in type, causality, variability, initial, unit or shape",
                                head.name, v.name
                            ));
                        }
                        a.elements.push(v);
                    }
                    None => variables.push(Variable3 {
                        name: array,
                        vr: v.vr,
                        elements: vec![v],
                        array: true,
                        dimensions: Vec::new(),
                    }),
                },
            }
        }
        for a in variables.iter_mut().filter(|a| a.array) {
            let n = a.elements.len();
            a.dimensions = match a.elements[0].array_columns as usize {
                0 => vec![n],
                columns if n % columns == 0 => vec![n / columns, columns],
                columns => {
                    return Err(format!(
                        "the matrix `{}` has {n} elements, not a multiple of its {columns} columns",
                        a.name
                    ))
                }
            };
        }
        for (i, a) in variables.iter().enumerate() {
            if let Some(b) = variables[i + 1..].iter().find(|b| b.vr == a.vr) {
                return Err(format!(
                    "`{}` and `{}` share the FMI 3.0 value reference {}",
                    a.name, b.name, a.vr
                ));
            }
            if let Some(b) = variables[i + 1..].iter().find(|b| b.name == a.name) {
                return Err(format!("the FMI 3.0 name `{}` is used twice", b.name));
            }
        }
        let view = View { variables };
        // A derivative array's elements are the derivatives of one state's elements, in
        // order (the state vector is the states' elements in the derivatives' order).
        for d in &view.variables {
            let Some(head) = d.head() else { continue };
            let Some(state_name) = head.derivative_of else {
                continue;
            };
            let state = view.containing(state_name);
            let matches = state.is_some_and(|s| {
                s.elements.len() == d.elements.len()
                    && s.elements
                        .iter()
                        .zip(&d.elements)
                        .all(|(s, e)| e.derivative_of == Some(s.name))
            });
            if !matches {
                return Err(format!(
                    "the elements of `{}` are not the derivatives of one state's elements in order",
                    d.name
                ));
            }
        }
        Ok(view)
    }

    /// The variable with FMI 3.0 value reference `vr`.
    pub fn variable(&self, vr: ValueReference) -> Option<&Variable3> {
        self.variables.iter().find(|v| v.vr == vr)
    }

    /// The FMI 3.0 variable holding the table's scalar `name`.
    pub fn containing(&self, name: &str) -> Option<&Variable3> {
        self.variables
            .iter()
            .find(|v| v.elements.iter().any(|e| e.name == name))
    }

    /// The FMI 3.0 type name of a variable.
    pub fn type_name(v: &Variable3) -> &'static str {
        match v.head().map(Variable::var_type) {
            None | Some(VarType::Real) => "Float64",
            Some(VarType::Integer) => "Int32",
            Some(VarType::Boolean) => "Boolean",
            Some(VarType::String) => "String",
            Some(VarType::Enumeration) => "Enumeration",
        }
    }
}

/// The `instantiationToken`: the FMI 2.0 GUID of the table (a hash of everything an
/// importer relies on) hashed again with the FMI 3.0 grouping, so a
/// `modelDescription.xml` of another build or another grouping is refused.
pub fn instantiation_token(info: &ModelInfo, view: &View) -> String {
    let mut hasher = Sha256::new();
    hasher.update(b"fmi3\0");
    hasher.update(info.guid().as_bytes());
    for v in &view.variables {
        hasher.update(v.name.as_bytes());
        hasher.update([0]);
        hasher.update(v.vr.to_le_bytes());
        hasher.update((v.elements.len() as u32).to_le_bytes());
        hasher.update([u8::from(v.array)]);
        // A vector's extent is its element count (hashed above); a matrix adds its shape.
        if v.dimensions.len() > 1 {
            for d in &v.dimensions {
                hasher.update((*d as u32).to_le_bytes());
            }
        }
        for e in &v.elements {
            hasher.update(e.vr.to_le_bytes());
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::variables::{DefaultExperiment, NamingConvention};

    fn info(variables: &'static [Variable]) -> &'static ModelInfo {
        Box::leak(Box::new(ModelInfo {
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
        }))
    }

    static ARM: &[Variable] = &[
        Variable::real("u1", 1).input().start(0.0).element_of("u"),
        Variable::real("u2", 2).input().start(1.0).element_of("u"),
        Variable::real("x1", 3).output().element_of("x"),
        Variable::real("x2", 4).output().element_of("x"),
        Variable::real("k", 5).parameter().start(2.0),
        Variable::real("der(x1)", 6)
            .local()
            .derivative_of("x1")
            .element_of("der(x)"),
        Variable::real("der(x2)", 7)
            .local()
            .derivative_of("x2")
            .element_of("der(x)"),
    ];

    #[test]
    fn scalars_group_into_arrays_in_table_order() {
        let view = View::new(info(ARM)).unwrap();
        let shape: Vec<(&str, u32, usize)> = view
            .variables
            .iter()
            .map(|v| (v.name, v.vr, v.elements.len()))
            .collect();
        assert_eq!(
            shape,
            [
                ("time", 0, 0),
                ("u", 1, 2),
                ("x", 3, 2),
                ("k", 5, 1),
                ("der(x)", 6, 2)
            ]
        );
        assert_eq!(view.containing("x2").unwrap().name, "x");
        let xml = model_description::model_description_xml(info(ARM)).unwrap();
        assert!(xml.contains(r#"causality="input" variability="continuous" start="0.0 1.0">"#));
        assert!(xml.contains(r#"derivative="3">"#), "{xml}");
        assert!(xml.contains(r#"<ContinuousStateDerivative valueReference="6"/>"#));
    }

    #[test]
    fn inconsistent_arrays_and_colliding_references_are_refused() {
        static MIXED: &[Variable] = &[
            Variable::real("a1", 1).input().start(0.0).element_of("a"),
            Variable::real("a2", 2).output().element_of("a"),
        ];
        let e = View::new(info(MIXED)).unwrap_err();
        assert!(
            e.contains("`a1` and `a2` are elements of the array `a`"),
            "{e}"
        );
        // FMI 2.0 value references are unique per type, FMI 3.0 ones globally.
        static SHARED: &[Variable] = &[
            Variable::real("r", 1).parameter().start(0.0),
            Variable::integer("i", 1).parameter().start_integer(0),
        ];
        let e = View::new(info(SHARED)).unwrap_err();
        assert!(e.contains("share the FMI 3.0 value reference 1"), "{e}");
        // `time` takes the first free reference when 0 is used.
        static ZERO: &[Variable] = &[Variable::real("z", 0).parameter().start(0.0)];
        assert_eq!(View::new(info(ZERO)).unwrap().variables[0].vr, 1);
    }

    #[test]
    fn the_token_changes_with_the_grouping() {
        static FLAT: &[Variable] = &[
            Variable::real("u1", 1).input().start(0.0),
            Variable::real("u2", 2).input().start(1.0),
        ];
        let grouped = info(&ARM[..2]);
        let flat = info(FLAT);
        // The same FMI 2.0 interface, two FMI 3.0 ones.
        assert_eq!(grouped.guid(), flat.guid());
        let token = |i: &'static ModelInfo| instantiation_token(i, &View::new(i).unwrap());
        assert_ne!(token(grouped), token(flat));
    }

    #[test]
    fn fmi3_only_variables_and_matrices() {
        static TWO: &[Variable] = &[
            Variable::real("m", 1).input().start(0.0),
            Variable::real("y", 2).discrete_output().depends_on(&["m"]),
        ];
        static THREE: &[Variable] = &[
            Variable::real("p11", 10)
                .input()
                .start(1.0)
                .describe("row")
                .element_of_matrix("p", 2),
            Variable::real("p12", 11)
                .input()
                .start(2.0)
                .describe("row")
                .element_of_matrix("p", 2),
            Variable::real("p21", 12)
                .input()
                .start(3.0)
                .describe("row")
                .element_of_matrix("p", 2),
            Variable::real("p22", 13)
                .input()
                .start(4.0)
                .describe("row")
                .element_of_matrix("p", 2),
        ];
        let only_two = info(TWO);
        let both: &'static ModelInfo = Box::leak(Box::new(ModelInfo {
            fmi3_variables: THREE,
            ..*only_two
        }));
        // FMI 2.0 sees none of them: the same GUID and description.
        assert_eq!(both.guid(), only_two.guid());
        assert_eq!(
            crate::model_description_xml(both),
            crate::model_description_xml(only_two)
        );
        both.check().unwrap();
        // FMI 3.0 sees a 2 × 2 matrix, one description, fed through to `y` as `m` is.
        let view = View::new(both).unwrap();
        let p = view.containing("p21").unwrap();
        assert_eq!((p.name, p.vr, p.dimensions.clone()), ("p", 10, vec![2, 2]));
        let xml = model_description::model_description_xml(both).unwrap();
        assert!(
            xml.contains(r#"<Float64 name="p" valueReference="10" description="row" causality="input" variability="continuous" start="1.0 2.0 3.0 4.0">"#),
            "{xml}"
        );
        assert!(xml.contains("<Dimension start=\"2\"/>\n      <Dimension start=\"2\"/>"));
        assert!(
            xml.contains(r#"<Output valueReference="2" dependencies="1 10"/>"#),
            "{xml}"
        );
        // The matrix shape is part of the token; a count that is no multiple of the
        // columns is refused.
        let token = |i: &'static ModelInfo| instantiation_token(i, &View::new(i).unwrap());
        static VECTOR: &[Variable] = &[
            Variable::real("p11", 10).input().start(1.0).element_of("p"),
            Variable::real("p12", 11).input().start(2.0).element_of("p"),
            Variable::real("p21", 12).input().start(3.0).element_of("p"),
            Variable::real("p22", 13).input().start(4.0).element_of("p"),
        ];
        let vector: &'static ModelInfo = Box::leak(Box::new(ModelInfo {
            fmi3_variables: VECTOR,
            ..*only_two
        }));
        assert_ne!(token(both), token(vector));
        let ragged: &'static ModelInfo = Box::leak(Box::new(ModelInfo {
            fmi3_variables: &THREE[..3],
            ..*only_two
        }));
        let e = View::new(ragged).unwrap_err();
        assert!(
            e.contains("3 elements, not a multiple of its 2 columns"),
            "{e}"
        );
    }
}
