//! The values a spec sets (numbers, booleans, text, files) and the fixed settings, read
//! from TOML.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// A file the spec names: as written (what the table and the fingerprint show) and
/// resolved against the spec's directory (what runs).
#[derive(Debug, Clone, PartialEq)]
pub struct FileRef {
    pub written: String,
    pub path: PathBuf,
}

/// A value for an FMU variable.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Real(f64),
    Integer(i64),
    Boolean(bool),
    Text(String),
    /// A file (`{ file = "…" }`): the FMU gets its resolved path.
    File(FileRef),
}

impl Value {
    /// The text the FMU variable is set from (`--set` style).
    pub fn fmu_text(&self) -> String {
        match self {
            Value::Real(v) => real_text(*v),
            Value::Integer(v) => v.to_string(),
            Value::Boolean(v) => v.to_string(),
            Value::Text(t) => t.clone(),
            Value::File(f) => f.path.display().to_string(),
        }
    }

    /// The text the table shows (a file as the spec wrote it).
    pub fn table_text(&self) -> String {
        match self {
            Value::File(f) => f.written.clone(),
            other => other.fmu_text(),
        }
    }

    fn kind(&self) -> &'static str {
        match self {
            Value::Real(_) => "a real number",
            Value::Integer(_) => "an integer",
            Value::Boolean(_) => "a boolean",
            Value::Text(_) => "a string",
            Value::File(_) => "a file",
        }
    }
}

/// Shortest text that reads back as the same f64 (Rust's `Debug`: `150.0`, `1e-5`).
pub fn real_text(v: f64) -> String {
    format!("{v:?}")
}

/// A fixed setting: `instance.name = value`.
#[derive(Debug, Clone, PartialEq)]
pub struct Setting {
    pub instance: String,
    pub name: String,
    pub value: Value,
}

pub(super) fn resolve(dir: &Path, written: &str) -> FileRef {
    let p = Path::new(written);
    FileRef {
        written: written.to_string(),
        path: if p.is_absolute() {
            p.to_path_buf()
        } else {
            dir.join(p)
        },
    }
}

pub(super) fn as_real(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

pub(super) fn value_of(key: &str, v: &toml::Value, dir: &Path) -> Result<Value> {
    Ok(match v {
        toml::Value::Float(f) if f.is_finite() => Value::Real(*f),
        toml::Value::Float(f) => bail!("{key}: {f} is not a finite number"),
        toml::Value::Integer(i) => Value::Integer(*i),
        toml::Value::Boolean(b) => Value::Boolean(*b),
        toml::Value::String(s) => Value::Text(s.clone()),
        toml::Value::Table(t) if t.len() == 1 && t.get("file").is_some_and(|f| f.is_str()) => {
            Value::File(resolve(dir, t["file"].as_str().unwrap_or_default()))
        }
        _ => bail!("{key}: expected a number, a boolean, a string or {{ file = \"…\" }}"),
    })
}

pub(super) fn values_of(key: &str, v: &toml::Value, dir: &Path) -> Result<Vec<Value>> {
    let items = v
        .as_array()
        .with_context(|| format!("{key}: expected a list of values"))?;
    if items.is_empty() {
        bail!("{key}: the list is empty");
    }
    let values: Vec<Value> = items
        .iter()
        .enumerate()
        .map(|(i, item)| value_of(&format!("{key}[{i}]"), item, dir))
        .collect::<Result<_>>()?;
    // Reals and integers mix (an integer list for a Real variable); nothing else does.
    let numeric = |v: &Value| matches!(v, Value::Real(_) | Value::Integer(_));
    let first = &values[0];
    if let Some(other) = values.iter().find(|v| {
        !(numeric(first) && numeric(v))
            && std::mem::discriminant(*v) != std::mem::discriminant(first)
    }) {
        bail!("{key}: mixes {} and {}", first.kind(), other.kind());
    }
    Ok(values)
}
