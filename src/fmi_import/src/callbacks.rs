//! The callbacks an instance is given: the C shim's variadic logger and allocator
//! (`csrc/logger_shim.c`) for FMI 2.0, the FMI 3.0 logger (not variadic: defined here),
//! and the per-instance sink that collects what the FMU logs in either version.

use crate::error::Status;
use fmi_sys::fmi2 as sys;
use std::ffi::{c_char, c_uint, c_void, CStr};
use std::sync::Mutex;

extern "C" {
    /// C-variadic logger of `csrc/logger_shim.c`: formats, then calls
    /// [`twolink_fmi_import_log_message`].
    pub(crate) fn twolink_fmi_import_logger(
        env: sys::fmi2ComponentEnvironment,
        instance_name: sys::fmi2String,
        status: sys::fmi2Status,
        category: sys::fmi2String,
        message: sys::fmi2String,
        ...
    );
    pub(crate) fn twolink_fmi_import_calloc(n: usize, size: usize) -> *mut c_void;
    pub(crate) fn twolink_fmi_import_free(p: *mut c_void);
}

/// One message an FMU sent to its logger callback.
#[derive(Debug, Clone, PartialEq)]
pub struct LogMessage {
    pub status: Status,
    pub category: String,
    pub message: String,
}

/// Per-instance log sink; its address is the instance's `componentEnvironment`.
#[derive(Default)]
pub(crate) struct LogSink {
    pub(crate) messages: Mutex<LogBook>,
}

/// Messages kept per instance: the first [`LOG_HEAD`] (initialisation) and the last
/// [`LOG_TAIL`] (what led to an error), so an FMU that logs at every step of a long run
/// (with `loggingOn`) cannot exhaust the host; the messages in between are counted.
const LOG_HEAD: usize = 200;
const LOG_TAIL: usize = 800;

#[derive(Default, Clone)]
pub(crate) struct LogBook {
    head: Vec<LogMessage>,
    tail: std::collections::VecDeque<LogMessage>,
    dropped: usize,
}

impl LogBook {
    fn push(&mut self, entry: LogMessage) {
        if self.head.len() < LOG_HEAD {
            self.head.push(entry);
            return;
        }
        if self.tail.len() == LOG_TAIL {
            self.tail.pop_front();
            self.dropped += 1;
        }
        self.tail.push_back(entry);
    }

    pub(crate) fn messages(&self) -> Vec<LogMessage> {
        self.head.iter().chain(&self.tail).cloned().collect()
    }

    fn text(&self) -> String {
        let line = |m: &LogMessage| format!("[{}] [{}] {}", m.status, m.category, m.message);
        let mut lines: Vec<String> = self.head.iter().map(line).collect();
        if self.dropped > 0 {
            lines.push(format!("[… {} messages not kept …]", self.dropped));
        }
        lines.extend(self.tail.iter().map(line));
        lines.join("\n")
    }
}

fn lossy(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        // SAFETY: the shim passes NUL-terminated strings (or NULL, handled above).
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

/// Called by the C shim with the formatted message. Never unwinds into C.
#[no_mangle]
extern "C" fn twolink_fmi_import_log_message(
    env: *mut c_void,
    _instance_name: *const c_char,
    status: c_uint,
    category: *const c_char,
    message: *const c_char,
) {
    record(env, status, category, message);
}

/// The FMI 3.0 `fmi3LogMessageCallback`: the message arrives formatted. Never unwinds
/// into C.
pub(crate) extern "C" fn twolink_fmi3_log_message(
    env: *mut c_void,
    status: fmi_sys::fmi3::fmi3Status,
    category: *const c_char,
    message: *const c_char,
) {
    record(env, status, category, message);
}

/// Append one message to the sink at `env` (the instance's environment pointer).
fn record(env: *mut c_void, status: c_uint, category: *const c_char, message: *const c_char) {
    let _ = std::panic::catch_unwind(|| {
        if env.is_null() {
            return;
        }
        // SAFETY: env is the address of the instance's boxed LogSink, which outlives the
        // FMU instance (it is dropped after fmi2FreeInstance).
        let sink = unsafe { &*(env as *const LogSink) };
        let entry = LogMessage {
            status: Status::from_raw(status),
            category: lossy(category),
            message: lossy(message),
        };
        if let Ok(mut messages) = sink.messages.lock() {
            messages.push(entry);
        }
    });
}

pub(crate) fn sink_text(sink: &LogSink) -> String {
    match sink.messages.lock() {
        Ok(m) => m.text(),
        Err(poisoned) => poisoned.into_inner().text(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CString;

    #[test]
    fn logger_shim_formats_and_collects_per_instance() {
        let a = Box::new(LogSink::default());
        let b = Box::new(LogSink::default());
        let env_a = &*a as *const LogSink as *mut c_void;
        let env_b = &*b as *const LogSink as *mut c_void;
        let long = "x".repeat(3000); // longer than the shim's stack buffer
        let long_c = CString::new(long.clone()).unwrap();
        // SAFETY: calling the shim as an FMU would, with valid C strings.
        unsafe {
            twolink_fmi_import_logger(
                env_a,
                c"plant".as_ptr(),
                3,
                c"logError".as_ptr(),
                c"tau%d = %s (vr %u)".as_ptr(),
                1i32,
                c"NaN".as_ptr(),
                7u32,
            )
        };
        // SAFETY: calling the shim as an FMU would, with valid C strings.
        unsafe {
            twolink_fmi_import_logger(
                env_b,
                c"mpc".as_ptr(),
                1,
                c"logAll".as_ptr(),
                c"%s".as_ptr(),
                long_c.as_ptr(),
            )
        };
        // SAFETY: calling the shim as an FMU would, with valid C strings.
        unsafe {
            twolink_fmi_import_logger(
                std::ptr::null_mut(),
                c"none".as_ptr(),
                0,
                c"x".as_ptr(),
                c"dropped".as_ptr(),
            )
        };
        let la = a.messages.lock().unwrap().messages();
        let lb = b.messages.lock().unwrap().messages();
        assert_eq!(
            la,
            vec![LogMessage {
                status: Status::Error,
                category: "logError".into(),
                message: "tau1 = NaN (vr 7)".into(),
            }]
        );
        assert_eq!(lb.len(), 1);
        assert_eq!(lb[0].status, Status::Warning);
        assert_eq!(lb[0].message, long);
        assert_eq!(sink_text(&a), "[fmi2Error] [logError] tau1 = NaN (vr 7)");
    }

    #[test]
    fn a_long_log_keeps_its_start_and_its_end() {
        let mut book = LogBook::default();
        let n = LOG_HEAD + LOG_TAIL + 500;
        for k in 0..n {
            book.push(LogMessage {
                status: Status::Ok,
                category: "c".into(),
                message: format!("m{k}"),
            });
        }
        let kept = book.messages();
        assert_eq!(kept.len(), LOG_HEAD + LOG_TAIL);
        assert_eq!(kept[0].message, "m0");
        assert_eq!(kept[LOG_HEAD].message, format!("m{}", LOG_HEAD + 500));
        assert_eq!(kept.last().unwrap().message, format!("m{}", n - 1));
        assert!(book.text().contains("[… 500 messages not kept …]"));
    }
}
