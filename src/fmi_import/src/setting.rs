//! A value for an FMU parameter or start value, typed or as a user wrote it, and the
//! one way of setting a list of them on an instance.

use crate::error::ImportError;
use crate::instance::Instance;
use crate::value::Value;

/// A value for an FMU parameter or start value.
#[derive(Debug, Clone, PartialEq)]
pub enum Setting {
    /// A typed value, set as is.
    Value(Value),
    /// Text as a user wrote it (`--set plant.b1=200`), converted by the variable's
    /// declared type.
    Text(String),
}

impl Instance {
    /// Set `settings` in order (a later setting of a name wins).
    pub fn apply(&mut self, settings: &[(String, Setting)]) -> Result<(), ImportError> {
        for (name, setting) in settings {
            match setting {
                Setting::Value(v) => self.set(name, v)?,
                Setting::Text(t) => self.set_from_str(name, t)?,
            }
        }
        Ok(())
    }
}
