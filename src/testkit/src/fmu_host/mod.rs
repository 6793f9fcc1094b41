//! A host for in-process tests of an FMU's C ABI, shared by the FMU crates' tests
//! (`fmu/*/tests/*.rs`). The test links the FMU crate as an rlib, so its `#[no_mangle]`
//! `fmi2*` symbols are the test binary's; they are declared here and called exactly as
//! a C host calls them. Messages the FMU logs are captured per thread.
//!
//! [`random_sequences`] is the reliability property test: random call sequences with
//! random value references, NaN/±∞/huge values, zero/negative/huge steps, repeated
//! terminate/reset/free, and corrupted, truncated, extended and random serialized
//! states, each call checked against a shadow of the FMI 2.0 state machine.

// This module plays the host: every FMI call goes through an `extern "C"` declaration
// with arguments it builds itself (valid C strings, buffers of the stated length,
// pointers from fmi2Instantiate), so one argument covers every block here. The FMU's
// state handles and strings it takes are the FMU's own opaque pointers, handed back to
// it as a C host does (the FMU, not this host, must check them).
#![allow(
    clippy::undocumented_unsafe_blocks,
    clippy::multiple_unsafe_ops_per_block,
    clippy::not_unsafe_ptr_arg_deref,
    dead_code
)]

use std::cell::RefCell;
use std::ffi::{CStr, CString};
use twolink_fmi2::sys::*;
use twolink_fmi2::{ModelInfo, VarKind, VarType, Variability, Variable};

pub const OK: fmi2Status = fmi2Status_fmi2OK;
pub const WARNING: fmi2Status = fmi2Status_fmi2Warning;
pub const DISCARD: fmi2Status = fmi2Status_fmi2Discard;
pub const ERROR: fmi2Status = fmi2Status_fmi2Error;

pub mod abi;
use abi::*;

// --- messages ------------------------------------------------------------------------

thread_local! {
    /// (instance name, level, message) of everything logged on this thread.
    static MESSAGES: RefCell<Vec<(String, log::Level, String)>> = const { RefCell::new(Vec::new()) };
}

struct Capture;
impl log::Log for Capture {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }
    fn log(&self, record: &log::Record) {
        MESSAGES.with(|m| {
            m.borrow_mut().push((
                record.target().to_string(),
                record.level(),
                record.args().to_string(),
            ))
        });
    }
    fn flush(&self) {}
}

/// Take what was logged on this thread since the last call.
pub fn take_messages() -> Vec<(String, log::Level, String)> {
    MESSAGES.with(|m| std::mem::take(&mut *m.borrow_mut()))
}

fn callbacks() -> Box<fmi2CallbackFunctions> {
    let _ = log::set_logger(&Capture);
    log::set_max_level(log::LevelFilter::Trace);
    Box::new(fmi2CallbackFunctions {
        logger: Some(twolink_fmi2::sys::logger::callback_logger_handler),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: std::ptr::null_mut(),
    })
}

// --- one instance --------------------------------------------------------------------

/// One live instance, freed on drop (unless already freed).
pub struct Instance {
    pub c: fmi2Component,
    pub name: String,
    _callbacks: Box<fmi2CallbackFunctions>,
    freed: bool,
}

impl Instance {
    /// Instantiate `info`'s FMU with its resources in `resources` (a `file:` URI) or none.
    pub fn new(info: &ModelInfo, name: &str, resources: Option<&str>) -> Instance {
        let callbacks = callbacks();
        let cname = CString::new(name).unwrap();
        let guid = CString::new(info.guid()).unwrap();
        let uri = resources.map(|r| CString::new(r).unwrap());
        let c = unsafe {
            fmi2Instantiate(
                cname.as_ptr(),
                fmi2Type_fmi2CoSimulation,
                guid.as_ptr(),
                uri.as_ref().map_or(std::ptr::null(), |u| u.as_ptr()),
                &*callbacks,
                0,
                0,
            )
        };
        assert!(!c.is_null(), "{:?}", take_messages());
        Instance {
            c,
            name: name.to_string(),
            _callbacks: callbacks,
            freed: false,
        }
    }

    pub fn setup(&self, t0: f64) -> fmi2Status {
        unsafe { fmi2SetupExperiment(self.c, 0, 0.0, t0, 0, 0.0) }
    }
    pub fn enter(&self) -> fmi2Status {
        unsafe { fmi2EnterInitializationMode(self.c) }
    }
    pub fn exit(&self) -> fmi2Status {
        unsafe { fmi2ExitInitializationMode(self.c) }
    }
    /// setup(t0), enter, exit, each asserted OK.
    pub fn init(&self, t0: f64) {
        assert_eq!(self.setup(t0), OK);
        assert_eq!(self.enter(), OK);
        assert_eq!(self.exit(), OK, "{:?}", take_messages());
    }
    pub fn terminate(&self) -> fmi2Status {
        unsafe { fmi2Terminate(self.c) }
    }
    pub fn reset(&self) -> fmi2Status {
        unsafe { fmi2Reset(self.c) }
    }
    pub fn step(&self, t: f64, h: f64) -> fmi2Status {
        unsafe { fmi2DoStep(self.c, t, h, 1) }
    }
    pub fn set_real(&self, vr: u32, v: f64) -> fmi2Status {
        unsafe { fmi2SetReal(self.c, &vr, 1, &v) }
    }
    pub fn set_integer(&self, vr: u32, v: i32) -> fmi2Status {
        unsafe { fmi2SetInteger(self.c, &vr, 1, &v) }
    }
    pub fn set_string(&self, vr: u32, v: &str) -> fmi2Status {
        let owned = CString::new(v).unwrap();
        let ptr: fmi2String = owned.as_ptr();
        unsafe { fmi2SetString(self.c, &vr, 1, &ptr) }
    }
    pub fn get_real(&self, vr: u32) -> (fmi2Status, f64) {
        let mut v = f64::NAN;
        let s = unsafe { fmi2GetReal(self.c, &vr, 1, &mut v) };
        (s, v)
    }
    pub fn get_integer(&self, vr: u32) -> (fmi2Status, i32) {
        let mut v = 0;
        let s = unsafe { fmi2GetInteger(self.c, &vr, 1, &mut v) };
        (s, v)
    }
    pub fn set_boolean(&self, vr: u32, v: bool) -> fmi2Status {
        let v = fmi2Boolean::from(v);
        unsafe { fmi2SetBoolean(self.c, &vr, 1, &v) }
    }
    pub fn get_boolean(&self, vr: u32) -> (fmi2Status, bool) {
        let mut v = 0;
        let s = unsafe { fmi2GetBoolean(self.c, &vr, 1, &mut v) };
        (s, v != 0)
    }
    /// The string as the FMU returns it (copied: the FMU owns the buffer).
    pub fn get_string(&self, vr: u32) -> (fmi2Status, String) {
        let mut v: fmi2String = std::ptr::null();
        let s = unsafe { fmi2GetString(self.c, &vr, 1, &mut v) };
        if v.is_null() {
            return (s, String::new());
        }
        (
            s,
            unsafe { CStr::from_ptr(v) }.to_string_lossy().into_owned(),
        )
    }
    /// Reals by value reference, asserting OK (or Warning).
    pub fn reals(&self, vrs: &[u32]) -> Vec<f64> {
        let mut out = vec![f64::NAN; vrs.len()];
        let s = unsafe { fmi2GetReal(self.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()) };
        assert!(s == OK || s == WARNING, "status {s}: {:?}", take_messages());
        out
    }
    pub fn time(&self) -> (fmi2Status, f64) {
        let mut t = f64::NAN;
        let s = unsafe { fmi2GetRealStatus(self.c, fmi2StatusKind_fmi2LastSuccessfulTime, &mut t) };
        (s, t)
    }
    pub fn get_state(&self) -> (fmi2Status, fmi2FMUstate) {
        let mut s: fmi2FMUstate = std::ptr::null_mut();
        let status = unsafe { fmi2GetFMUstate(self.c, &mut s) };
        (status, s)
    }
    pub fn set_state(&self, s: fmi2FMUstate) -> fmi2Status {
        unsafe { fmi2SetFMUstate(self.c, s) }
    }
    pub fn free_state(&self, mut s: fmi2FMUstate) -> fmi2Status {
        unsafe { fmi2FreeFMUstate(self.c, &mut s) }
    }
    /// The serialized bytes of state `s`.
    pub fn serialize(&self, s: fmi2FMUstate) -> (fmi2Status, Vec<u8>) {
        let mut size = 0usize;
        let status = unsafe { fmi2SerializedFMUstateSize(self.c, s, &mut size) };
        if status != OK {
            return (status, Vec::new());
        }
        let mut bytes = vec![0u8; size];
        let status =
            unsafe { fmi2SerializeFMUstate(self.c, s, bytes.as_mut_ptr().cast(), bytes.len()) };
        (status, bytes)
    }
    pub fn deserialize(&self, bytes: &[u8]) -> (fmi2Status, fmi2FMUstate) {
        let mut s: fmi2FMUstate = std::ptr::null_mut();
        let status =
            unsafe { fmi2DeSerializeFMUstate(self.c, bytes.as_ptr().cast(), bytes.len(), &mut s) };
        (status, s)
    }
    pub fn set_debug_logging(&self, on: bool, categories: &[&str]) -> fmi2Status {
        let owned: Vec<CString> = categories
            .iter()
            .map(|c| CString::new(*c).unwrap())
            .collect();
        let ptrs: Vec<fmi2String> = owned.iter().map(|c| c.as_ptr()).collect();
        unsafe { fmi2SetDebugLogging(self.c, i32::from(on), ptrs.len(), ptrs.as_ptr()) }
    }
    pub fn cancel(&self) -> fmi2Status {
        unsafe { fmi2CancelStep(self.c) }
    }
    pub fn free(&mut self) {
        unsafe { fmi2FreeInstance(self.c) };
        self.freed = true;
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if !self.freed {
            unsafe { fmi2FreeInstance(self.c) };
        }
    }
}

// --- deterministic randomness ---------------------------------------------------------

pub use crate::Rng;

mod checks;
mod sequences;

pub use checks::*;
pub use sequences::*;
