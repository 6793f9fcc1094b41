//! Messages to the host through its `fmi2CallbackLogger` (FMI 2.0) or
//! `fmi3LogMessageCallback` (FMI 3.0).
//!
//! FMI 2.0's logger is C-variadic; it is always called with `"%s"` as the format and
//! the message as the one argument, so a `%` in a message can never be read as a
//! conversion. Errors and warnings always reach the host, whatever logging state and
//! categories the host chose: a refused call must always say why. Debug messages
//! (`logEvents`) are sent only when logging is on (`loggingOn` at instantiation or
//! `fmi2SetDebugLogging`), and a list of categories given to `fmi2SetDebugLogging`
//! narrows the debug messages to those categories. Nothing is ever printed to stdout or
//! stderr.

use crate::model_description::LOG_CATEGORIES;
use crate::Status;
use fmi_sys::fmi2 as sys;
use std::cell::Cell;
use std::ffi::CString;

pub(crate) const CATEGORY_ERROR: &str = "logStatusError";
pub(crate) const CATEGORY_WARNING: &str = "logStatusWarning";
pub(crate) const CATEGORY_EVENTS: &str = "logEvents";

/// The host's callbacks plus the filter state. Models get a `&Logger` to report
/// warnings and debug messages; the glue reports errors.
pub struct Logger {
    callback: Callback,
    instance_name: CString,
    logging_on: bool,
    /// `None`: every category; `Some(list)`: only those (set by fmi2SetDebugLogging).
    /// Filters debug messages only: errors and warnings are always sent.
    enabled: Option<Vec<&'static str>>,
    /// The worst status reported during the current call ("worst status wins").
    worst: Cell<Status>,
}

/// The host's callback, of the version that created the instance.
enum Callback {
    Fmi2(sys::fmi2CallbackLogger, sys::fmi2ComponentEnvironment),
    Fmi3(
        fmi_sys::fmi3::fmi3LogMessageCallback,
        fmi_sys::fmi3::fmi3InstanceEnvironment,
    ),
}

impl Logger {
    pub(crate) fn new(
        callback: sys::fmi2CallbackLogger,
        environment: sys::fmi2ComponentEnvironment,
        instance_name: CString,
        logging_on: bool,
    ) -> Self {
        Self::with_callback(
            Callback::Fmi2(callback, environment),
            instance_name,
            logging_on,
        )
    }

    /// A logger sending to FMI 3.0's `logMessage` (which carries no instance name).
    pub(crate) fn new_fmi3(
        callback: fmi_sys::fmi3::fmi3LogMessageCallback,
        environment: fmi_sys::fmi3::fmi3InstanceEnvironment,
        instance_name: CString,
        logging_on: bool,
    ) -> Self {
        Self::with_callback(
            Callback::Fmi3(callback, environment),
            instance_name,
            logging_on,
        )
    }

    fn with_callback(callback: Callback, instance_name: CString, logging_on: bool) -> Self {
        Logger {
            callback,
            instance_name,
            logging_on,
            enabled: None,
            worst: Cell::new(Status::Ok),
        }
    }

    /// Switch debug logging; unknown category names are an error naming them.
    pub(crate) fn set_debug_logging(
        &mut self,
        on: bool,
        categories: &[String],
    ) -> Result<(), String> {
        let mut enabled = Vec::new();
        for name in categories {
            match LOG_CATEGORIES.iter().find(|(c, _)| c == name) {
                Some((c, _)) => enabled.push(*c),
                None => {
                    let known: Vec<&str> = LOG_CATEGORIES.iter().map(|(c, _)| *c).collect();
                    return Err(format!(
                        "unknown log category `{name}` (known: {})",
                        known.join(", ")
                    ));
                }
            }
        }
        self.logging_on = on;
        self.enabled = if categories.is_empty() {
            None
        } else {
            Some(enabled)
        };
        Ok(())
    }

    fn category_enabled(&self, category: &str) -> bool {
        self.enabled
            .as_ref()
            .is_none_or(|list| list.contains(&category))
    }

    pub(crate) fn begin_call(&self) {
        self.worst.set(Status::Ok);
    }

    pub(crate) fn worst(&self) -> Status {
        self.worst.get()
    }

    fn raise(&self, status: Status) {
        if status > self.worst.get() {
            self.worst.set(status);
        }
    }

    /// A warning: sent to the host, and the current call returns at least `fmi2Warning`.
    pub fn warning(&self, message: &str) {
        self.raise(Status::Warning);
        self.send(Status::Warning, CATEGORY_WARNING, message);
    }

    /// A debug message, sent only when logging is on.
    pub fn debug(&self, message: &str) {
        if self.logging_on && self.category_enabled(CATEGORY_EVENTS) {
            self.send(Status::Ok, CATEGORY_EVENTS, message);
        }
    }

    /// An error (or discard): always sent, whatever categories the host enabled.
    pub(crate) fn error(&self, status: Status, message: &str) {
        self.raise(status);
        self.send(status, CATEGORY_ERROR, message);
    }

    fn send(&self, status: Status, category: &str, message: &str) {
        let live = match self.callback {
            Callback::Fmi2(callback, _) => callback.is_some(),
            Callback::Fmi3(callback, _) => callback.is_some(),
        };
        if !live {
            return;
        }
        let message = bounded(message);
        // Interior NULs cannot cross a C string; replace them rather than drop the text.
        let message = CString::new(message.replace('\0', "\\0")).unwrap_or_default();
        let category = CString::new(category).unwrap_or_default();
        match self.callback {
            Callback::Fmi2(Some(callback), environment) => {
                // SAFETY: the host gave us this callback for this purpose; every pointer
                // is a valid NUL-terminated string alive for the duration of the call,
                // and the format "%s" consumes exactly the one string argument passed.
                unsafe {
                    callback(
                        environment,
                        self.instance_name.as_ptr(),
                        status.raw(),
                        category.as_ptr(),
                        c"%s".as_ptr(),
                        message.as_ptr(),
                    );
                }
            }
            Callback::Fmi3(Some(callback), environment) => {
                // SAFETY: the host gave us this callback for this purpose; both strings
                // are valid and NUL-terminated for the duration of the call.
                unsafe {
                    callback(
                        environment,
                        status.raw(),
                        category.as_ptr(),
                        message.as_ptr(),
                    )
                }
            }
            _ => {}
        }
    }
}

/// Longest message sent to the host, in bytes: a message quoting a hostile input (a
/// huge file name, a model text) is cut here instead of flooding the host's log.
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024;

/// `message`, cut at a character boundary to at most [`MAX_MESSAGE_BYTES`] with a note
/// of how much was left out.
fn bounded(message: &str) -> std::borrow::Cow<'_, str> {
    if message.len() <= MAX_MESSAGE_BYTES {
        return message.into();
    }
    let mut end = MAX_MESSAGE_BYTES;
    while !message.is_char_boundary(end) {
        end -= 1;
    }
    format!(
        "{} … ({} more bytes not shown)",
        &message[..end],
        message.len() - end
    )
    .into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_messages_are_cut_at_a_character_boundary() {
        let long = "é".repeat(MAX_MESSAGE_BYTES);
        let cut = bounded(&long);
        assert!(cut.len() < MAX_MESSAGE_BYTES + 64);
        assert!(cut.ends_with(&format!("({} more bytes not shown)", MAX_MESSAGE_BYTES)));
        assert_eq!(bounded("short"), "short");
    }
}
