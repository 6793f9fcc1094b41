//! A typed value to set on a variable, and text parsed as a variable's declared type.

use crate::model_description::{ScalarVariable, VarType};

/// A number as FMI and SSP write them (xs:double: `INF`, `-INF`) or as Rust reads them.
pub(crate) fn parse_real(text: &str) -> Option<f64> {
    match text {
        "INF" | "+INF" => Some(f64::INFINITY),
        "-INF" => Some(f64::NEG_INFINITY),
        _ => text.parse().ok(),
    }
}

/// A typed value to set on a variable.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(String),
}

impl Value {
    /// `text` as a value of `var`'s declared type, within its declared `min`/`max`: a
    /// Real is a number other than NaN (±INF are numbers), an Integer or Enumeration a
    /// 32-bit integer, a Boolean `true`/`false`/`1`/`0`, a String any text without a NUL
    /// byte. The error says what is wrong, for a message naming the variable.
    pub fn parse_for(var: &ScalarVariable, text: &str) -> Result<Value, String> {
        let trimmed = text.trim();
        let value = match var.var_type {
            VarType::Real => {
                let v: f64 = parse_real(trimmed)
                    .ok_or_else(|| "the variable is a Real: expected a number".to_string())?;
                if v.is_nan() {
                    return Err("NaN is no value a Real variable can be set to".into());
                }
                Value::Real(v)
            }
            VarType::Integer | VarType::Enumeration => {
                Value::Integer(trimmed.parse().map_err(|_| {
                    format!(
                        "the variable is an {}: expected a whole number within ±2147483647",
                        var.var_type.as_str()
                    )
                })?)
            }
            VarType::Boolean => match trimmed {
                "true" | "1" => Value::Boolean(true),
                "false" | "0" => Value::Boolean(false),
                _ => return Err("the variable is a Boolean: expected true or false".into()),
            },
            VarType::String => {
                if text.contains('\0') {
                    return Err("a String cannot hold a NUL byte".into());
                }
                Value::String(text.to_string())
            }
        };
        let number = match value {
            Value::Real(v) => v,
            Value::Integer(i) => f64::from(i),
            _ => return Ok(value),
        };
        let bound = |text: &Option<String>| text.as_deref().and_then(|b| parse_real(b.trim()));
        if let Some(min) = bound(&var.min).filter(|&m| number < m) {
            return Err(format!("below the variable's declared min {min}"));
        }
        if let Some(max) = bound(&var.max).filter(|&m| number > m) {
            return Err(format!("above the variable's declared max {max}"));
        }
        Ok(value)
    }

    pub(crate) fn type_name(&self) -> &'static str {
        match self {
            Value::Real(_) => "Real",
            Value::Integer(_) => "Integer",
            Value::Boolean(_) => "Boolean",
            Value::String(_) => "String",
        }
    }
}
