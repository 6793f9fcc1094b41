//! In-process tests of the exported C ABI: a small test model is exported with
//! `export_fmi2!` into this test binary and driven through the `extern "C"` symbols,
//! with a real C-variadic logger (fmi-sys's shim) capturing what the FMU says.

// These tests play the host: every FMI call goes through an `extern "C"` declaration
// with arguments the test itself builds (valid C strings, buffers of the stated length,
// pointers from fmi2Instantiate), so one argument covers every block here.
#![allow(
    clippy::undocumented_unsafe_blocks,
    clippy::multiple_unsafe_ops_per_block
)]

use serde::{Deserialize, Serialize};
use std::ffi::{CStr, CString};
use std::sync::Mutex;
use twolink_fmi2::sys::*;
// The FMI functions this binary exports (`export_fmi2!` below), as a host declares them.
use twolink_fmi2::{
    DefaultExperiment, FmuError, InstanceContext, Logger, Model, ModelInfo, ValueReference,
};
use twolink_testkit::fmu_host::abi::*;

/// A first-order lag `dx/dt = (u - x) / tau`, solved exactly, with a `panic_now` input
/// that makes `do_step` panic (to prove panics never cross the boundary).
#[derive(Clone, Serialize, Deserialize)]
struct Lag {
    x: f64,
    u: f64,
    tau: f64,
    panic_now: f64,
    label: String,
}

twolink_fmi2::fmi2_variables! {
    static VARIABLES: Lag;
    VR_X = 0 real("x") { .output().describe("state") } field(x),
    VR_U = 1 real("u") { .input().start(0.0) } field(u),
    VR_TAU = 2 real("tau") { .parameter().start(2.0).min(1e-6) } field(tau),
    VR_PANIC = 3 real("panic_now") { .input().start(0.0) } field(panic_now),
    // String value references are a separate namespace.
    VR_LABEL = 0 string("label") { .parameter().start_string("lag") } field(label),
}
use vr::*;

static INFO: ModelInfo = ModelInfo {
    model_identifier: "lag",
    model_name: "lag",
    description: "test model",
    version: "1",
    generation_tool: "test",
    variables: VARIABLES,
    fmi3_variables: &[],
    naming_convention: twolink_fmi2::NamingConvention::Flat,
    vendor_annotation: None,
    default_experiment: DefaultExperiment {
        start_time: 0.0,
        stop_time: 1.0,
        step_size: 0.1,
        tolerance: 1e-6,
    },
};

impl Model for Lag {
    fn built_in_info() -> &'static ModelInfo {
        &INFO
    }
    fn instantiate(_: &InstanceContext, _: &Logger) -> Result<Self, FmuError> {
        Ok(Lag {
            x: 0.0,
            u: 0.0,
            tau: 1.0,
            panic_now: 0.0,
            label: String::new(),
        })
    }
    fn exit_initialization_mode(
        &mut self,
        _: &InstanceContext,
        _: f64,
        _: &Logger,
    ) -> Result<(), FmuError> {
        Ok(())
    }
    fn do_step(&mut self, _: f64, h: f64, log: &Logger) -> Result<(), FmuError> {
        if self.panic_now != 0.0 {
            panic!("deliberate panic in do_step");
        }
        if self.u > 100.0 {
            log.warning("u above 100 is clamped");
        }
        let u = self.u.min(100.0);
        self.x = u + (self.x - u) * (-h / self.tau).exp();
        Ok(())
    }
}

twolink_fmi2::export_fmi2!(Lag);

// --- a logger that records messages per instance name --------------------------------

static MESSAGES: Mutex<Vec<(String, String)>> = Mutex::new(Vec::new());

struct Capture;
impl log::Log for Capture {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }
    fn log(&self, record: &log::Record) {
        MESSAGES
            .lock()
            .unwrap()
            .push((record.target().to_string(), record.args().to_string()));
    }
    fn flush(&self) {}
}

fn messages_of(instance: &str) -> String {
    MESSAGES
        .lock()
        .unwrap()
        .iter()
        .filter(|(who, _)| who == instance)
        .map(|(_, m)| m.as_str())
        .collect::<Vec<_>>()
        .join("\n")
}

fn callbacks() -> fmi2CallbackFunctions {
    let _ = log::set_logger(&Capture);
    log::set_max_level(log::LevelFilter::Trace);
    fmi2CallbackFunctions {
        logger: Some(twolink_fmi2::sys::logger::callback_logger_handler),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: std::ptr::null_mut(),
    }
}

struct Fmu {
    c: fmi2Component,
    _callbacks: Box<fmi2CallbackFunctions>,
    name: String,
}

impl Fmu {
    fn new(name: &str) -> Fmu {
        let callbacks = Box::new(callbacks());
        let cname = CString::new(name).unwrap();
        let guid = CString::new(INFO.guid()).unwrap();
        let c = unsafe {
            fmi2Instantiate(
                cname.as_ptr(),
                fmi2Type_fmi2CoSimulation,
                guid.as_ptr(),
                std::ptr::null(),
                &*callbacks,
                0,
                0,
            )
        };
        assert!(!c.is_null(), "{}", messages_of(name));
        Fmu {
            c,
            _callbacks: callbacks,
            name: name.to_string(),
        }
    }
    fn init(&self) {
        unsafe {
            assert_eq!(fmi2SetupExperiment(self.c, 0, 0.0, 0.0, 0, 0.0), 0);
            assert_eq!(fmi2EnterInitializationMode(self.c), 0);
            assert_eq!(fmi2ExitInitializationMode(self.c), 0);
        }
    }
    fn set(&self, vr: ValueReference, value: f64) -> fmi2Status {
        unsafe { fmi2SetReal(self.c, &vr, 1, &value) }
    }
    fn get(&self, vr: ValueReference) -> f64 {
        let mut v = f64::NAN;
        assert_eq!(unsafe { fmi2GetReal(self.c, &vr, 1, &mut v) }, 0);
        v
    }
    fn log(&self) -> String {
        messages_of(&self.name)
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        unsafe { fmi2FreeInstance(self.c) };
    }
}

const ERROR: fmi2Status = fmi2Status_fmi2Error;

#[test]
fn a_normal_run_matches_the_exact_solution() {
    let fmu = Fmu::new("normal");
    fmu.init();
    assert_eq!(fmu.set(VR_U, 1.0), 0);
    for k in 0..10 {
        assert_eq!(unsafe { fmi2DoStep(fmu.c, k as f64 * 0.1, 0.1, 1) }, 0);
    }
    let expected = 1.0 - (-1.0_f64 / 2.0).exp(); // tau = 2 from the start value
    assert!((fmu.get(VR_X) - expected).abs() < 1e-14);
}

#[test]
fn a_panic_returns_error_and_is_logged_instead_of_aborting() {
    let fmu = Fmu::new("panicky");
    fmu.init();
    assert_eq!(fmu.set(VR_PANIC, 1.0), 0);
    assert_eq!(unsafe { fmi2DoStep(fmu.c, 0.0, 0.1, 1) }, ERROR);
    let log = fmu.log();
    assert!(log.contains("deliberate panic in do_step"), "{log}");
    assert!(log.contains("internal error"), "{log}");
    // The instance is in the Error state; reset recovers it.
    assert_eq!(unsafe { fmi2DoStep(fmu.c, 0.0, 0.1, 1) }, ERROR);
    assert_eq!(unsafe { fmi2Reset(fmu.c) }, 0);
    fmu.init();
    assert_eq!(unsafe { fmi2DoStep(fmu.c, 0.0, 0.1, 1) }, 0);
}

#[test]
fn null_pointers_are_refused_not_dereferenced() {
    unsafe {
        assert_eq!(fmi2DoStep(std::ptr::null_mut(), 0.0, 0.1, 1), ERROR);
        assert_eq!(fmi2EnterInitializationMode(std::ptr::null_mut()), ERROR);
        fmi2FreeInstance(std::ptr::null_mut());
        let callbacks = callbacks();
        let guid = CString::new(INFO.guid()).unwrap();
        let no_name = fmi2Instantiate(
            std::ptr::null(),
            fmi2Type_fmi2CoSimulation,
            guid.as_ptr(),
            std::ptr::null(),
            &callbacks,
            0,
            0,
        );
        assert!(no_name.is_null());
        let no_callbacks = fmi2Instantiate(
            c"x".as_ptr(),
            fmi2Type_fmi2CoSimulation,
            guid.as_ptr(),
            std::ptr::null(),
            std::ptr::null(),
            0,
            0,
        );
        assert!(no_callbacks.is_null());
    }
    let fmu = Fmu::new("nulls");
    fmu.init();
    unsafe {
        assert_eq!(
            fmi2GetReal(fmu.c, std::ptr::null(), 1, std::ptr::null_mut()),
            ERROR
        );
        assert!(fmu.log().contains("vr is NULL"), "{}", fmu.log());
        assert_eq!(fmi2Reset(fmu.c), 0);
    }
    fmu.init();
    unsafe {
        // nvr == 0 with NULL arrays is a valid no-op.
        assert_eq!(
            fmi2GetReal(fmu.c, std::ptr::null(), 0, std::ptr::null_mut()),
            0
        );
    }
}

#[test]
fn a_foreign_pointer_is_refused_without_being_read() {
    // Unmapped addresses: reading through either would crash the test, so an fmi2Error
    // here shows the pointer was compared with the registry, not dereferenced.
    for address in [0x1000_usize, 0x7] {
        let foreign = address as fmi2Component;
        let mut v = 0.0;
        let vr: ValueReference = VR_X;
        unsafe {
            assert_eq!(fmi2DoStep(foreign, 0.0, 0.1, 1), ERROR);
            assert_eq!(fmi2EnterInitializationMode(foreign), ERROR);
            assert_eq!(fmi2GetReal(foreign, &vr, 1, &mut v), ERROR);
            assert_eq!(fmi2Reset(foreign), ERROR);
            fmi2FreeInstance(foreign);
        }
    }
    // A live instance's address is not a pass for something else at another address.
    let fmu = Fmu::new("neighbour");
    let inside = fmu.c.cast::<u8>().wrapping_add(8).cast();
    assert_eq!(unsafe { fmi2EnterInitializationMode(inside) }, ERROR);
    fmu.init();
}

#[test]
fn a_freed_instance_is_refused() {
    let callbacks = Box::new(callbacks());
    let guid = CString::new(INFO.guid()).unwrap();
    let c = unsafe {
        fmi2Instantiate(
            c"freed".as_ptr(),
            fmi2Type_fmi2CoSimulation,
            guid.as_ptr(),
            std::ptr::null(),
            &*callbacks,
            0,
            0,
        )
    };
    assert!(!c.is_null());
    unsafe {
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), 0);
        fmi2FreeInstance(c);
        // The memory is gone: every call, a second free included, is refused.
        assert_eq!(fmi2EnterInitializationMode(c), ERROR);
        assert_eq!(fmi2DoStep(c, 0.0, 0.1, 1), ERROR);
        fmi2FreeInstance(c);
    }
}

#[test]
fn the_call_sequence_is_enforced() {
    let fmu = Fmu::new("sequence");
    unsafe {
        assert_eq!(fmi2ExitInitializationMode(fmu.c), ERROR);
        assert!(fmu
            .log()
            .contains("fmi2ExitInitializationMode is not allowed in state Instantiated"));
        assert_eq!(fmi2Reset(fmu.c), 0);
        fmu.init();
        assert_eq!(fmi2SetupExperiment(fmu.c, 0, 0.0, 0.0, 0, 0.0), ERROR);
        assert_eq!(fmi2Reset(fmu.c), 0);
        fmu.init();
        assert_eq!(fmi2Terminate(fmu.c), 0);
        assert_eq!(fmi2DoStep(fmu.c, 0.0, 0.1, 1), ERROR);
        assert!(fmu
            .log()
            .contains("fmi2DoStep is not allowed in state Terminated"));
    }
}

#[test]
fn guid_and_type_are_checked_at_instantiation() {
    let callbacks = callbacks();
    unsafe {
        let c = fmi2Instantiate(
            c"wrong-guid".as_ptr(),
            fmi2Type_fmi2CoSimulation,
            c"{not-the-guid}".as_ptr(),
            std::ptr::null(),
            &callbacks,
            0,
            0,
        );
        assert!(c.is_null());
        let guid = CString::new(INFO.guid()).unwrap();
        let c = fmi2Instantiate(
            c"model-exchange".as_ptr(),
            fmi2Type_fmi2ModelExchange,
            guid.as_ptr(),
            std::ptr::null(),
            &callbacks,
            0,
            0,
        );
        assert!(c.is_null());
    }
    assert!(messages_of("wrong-guid").contains("GUID mismatch"));
    assert!(messages_of("model-exchange").contains("Co-Simulation only"));
}

#[test]
fn bad_values_change_nothing_and_name_the_variable() {
    let fmu = Fmu::new("values");
    fmu.init();
    let vrs = [VR_U, VR_PANIC];
    let values = [5.0, f64::NAN];
    assert_eq!(
        unsafe { fmi2SetReal(fmu.c, vrs.as_ptr(), 2, values.as_ptr()) },
        ERROR
    );
    assert!(fmu.log().contains("`panic_now` (vr 3)"), "{}", fmu.log());
    assert_eq!(
        fmu.get(VR_U),
        0.0,
        "the valid first value must not be applied either"
    );
    unsafe { fmi2Reset(fmu.c) };
    assert_eq!(fmu.set(VR_TAU, 0.0), ERROR); // below min = 1e-6
    assert!(fmu.log().contains("outside its declared range"));
    unsafe { fmi2Reset(fmu.c) };
    assert_eq!(fmu.set(VR_X, 1.0), ERROR);
    assert!(fmu.log().contains("it is an output"));
    unsafe { fmi2Reset(fmu.c) };
    assert_eq!(fmu.set(42, 1.0), ERROR);
    assert!(fmu
        .log()
        .contains("no Real variable with value reference 42"));
}

#[test]
fn warnings_raise_the_status_but_keep_going() {
    let fmu = Fmu::new("warn");
    fmu.init();
    fmu.set(VR_U, 1000.0);
    assert_eq!(
        unsafe { fmi2DoStep(fmu.c, 0.0, 0.1, 1) },
        fmi2Status_fmi2Warning
    );
    assert!(fmu.log().contains("clamped"));
    assert_eq!(
        unsafe { fmi2DoStep(fmu.c, 0.1, 0.1, 1) },
        fmi2Status_fmi2Warning
    );
}

#[test]
fn fmu_state_restores_time_and_values() {
    let fmu = Fmu::new("state");
    fmu.init();
    fmu.set(VR_U, 1.0);
    unsafe { fmi2DoStep(fmu.c, 0.0, 0.3, 1) };
    let mut saved: fmi2FMUstate = std::ptr::null_mut();
    assert_eq!(unsafe { fmi2GetFMUstate(fmu.c, &mut saved) }, 0);
    let x_saved = fmu.get(VR_X);
    unsafe { fmi2DoStep(fmu.c, 0.3, 0.3, 1) };
    assert_ne!(fmu.get(VR_X), x_saved);
    assert_eq!(unsafe { fmi2SetFMUstate(fmu.c, saved) }, 0);
    assert_eq!(fmu.get(VR_X), x_saved);
    // Time was restored too: the next step must start at 0.3 again.
    assert_eq!(unsafe { fmi2DoStep(fmu.c, 0.3, 0.3, 1) }, 0);
    // A pointer that is not one of ours is refused.
    let mut bogus = 0x1000usize as fmi2FMUstate;
    assert_eq!(unsafe { fmi2SetFMUstate(fmu.c, bogus) }, ERROR);
    unsafe { fmi2Reset(fmu.c) };
    assert_eq!(unsafe { fmi2FreeFMUstate(fmu.c, &mut bogus) }, ERROR);
    assert_eq!(unsafe { fmi2FreeFMUstate(fmu.c, &mut saved) }, 0);
    assert!(saved.is_null());
}

#[test]
fn strings_and_metadata_are_exported() {
    let fmu = Fmu::new("strings");
    fmu.init();
    let mut out: fmi2String = std::ptr::null();
    assert_eq!(unsafe { fmi2GetString(fmu.c, &VR_LABEL, 1, &mut out) }, 0);
    assert_eq!(unsafe { CStr::from_ptr(out) }.to_str().unwrap(), "lag");
    assert_eq!(
        unsafe { CStr::from_ptr(fmi2GetVersion()) }
            .to_str()
            .unwrap(),
        "2.0"
    );
    let xml = unsafe { CStr::from_ptr(twolink_model_description_xml()) }
        .to_str()
        .unwrap();
    assert!(xml.contains(&INFO.guid()));
    assert_eq!(xml, twolink_fmi2::model_description_xml(&INFO));
}

#[test]
fn the_variable_table_is_consistent() {
    INFO.check().unwrap();
    let xml = twolink_fmi2::model_description_xml(&INFO);
    // ModelStructure indices are 1-based positions, not value references.
    assert!(xml.contains("<Outputs>\n      <Unknown index=\"1\"/>"));
}
