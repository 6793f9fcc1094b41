//! The generic bodies of the FMI 2.0 functions. [`crate::export_fmi2!`] forwards each
//! exported symbol to one of these; tests may call them directly.
//!
//! Every function that takes an instance goes through [`guarded`], a safe function: the
//! instance pointer is looked up in the registry of live instances before anything is
//! read through it (a foreign or freed pointer is refused with `fmi2Error`), then the
//! state-machine check, `catch_unwind`, error logging, status.
//!
//! # Safety
//! Functions that take pointers other than the instance are `unsafe`: those pointers
//! come from the host. They are checked for NULL; non-NULL pointers must be valid for
//! the sizes the FMI 2.0 standard specifies. Functions whose only pointer is the
//! instance are safe.

use crate::instance::{self, Clock, Instance, Interface, Snapshot};
use crate::logger::Logger;
use crate::serialized_state;
use crate::state::{Call, FmiState};
use crate::sys;
use crate::variables::{Causality, VarKind, VarType, Variability, Variable};
use crate::{resource_path, FmuError, InstanceContext, Model, ModelInfo, Status};
use std::cell::{Cell, RefCell};
use std::ffi::{c_char, CStr, CString};
use std::panic::{self, AssertUnwindSafe};
use std::sync::Once;
use twolink_files::short;

const OK: sys::fmi2Status = sys::fmi2Status_fmi2OK;
const ERROR: sys::fmi2Status = sys::fmi2Status_fmi2Error;
const DISCARD: sys::fmi2Status = sys::fmi2Status_fmi2Discard;

// ---------------------------------------------------------------------------------------
// Panics: caught at the boundary, their message logged, never printed.

static PANIC_HOOK: Once = Once::new();
thread_local! {
    static CAPTURING: Cell<bool> = const { Cell::new(false) };
    static PANIC_MESSAGE: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// The panic hook belongs to this library's copy of std (each cdylib has its own), so
/// it sees only panics raised by this library's code. Inside an FMU call it records the
/// message for the host's logger; elsewhere (only possible when this crate is linked
/// into a Rust program, e.g. a test) it prints what std's default hook prints.
///
/// The hook is a closure that captures nothing, so its `Box` is zero-sized and
/// allocates nothing: std keeps the hook in a static of this library, and anything the
/// hook owned on the heap would be lost when a host `dlclose`s the FMU (a hook that
/// captured the previous one would lose 16 bytes per load).
fn install_panic_hook() {
    PANIC_HOOK.call_once(|| {
        panic::set_hook(Box::new(|info| {
            if CAPTURING.with(Cell::get) {
                PANIC_MESSAGE.with(|m| *m.borrow_mut() = Some(info.to_string()));
            } else {
                let thread = std::thread::current();
                eprintln!("thread '{}' {info}", thread.name().unwrap_or("<unnamed>"));
            }
        }));
    });
}

/// Run `f`, turning a panic into `Err(message)`.
fn catch_panic<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    install_panic_hook();
    let was_capturing = CAPTURING.with(|c| c.replace(true));
    let result = panic::catch_unwind(AssertUnwindSafe(f));
    CAPTURING.with(|c| c.set(was_capturing));
    result.map_err(|_| {
        PANIC_MESSAGE
            .with(|m| m.borrow_mut().take())
            .unwrap_or_else(|| "unknown panic".into())
    })
}

// ---------------------------------------------------------------------------------------
// The guard.

/// Run `f` on the live instance behind `c`; `None` (and nothing read through `c`) if
/// this library did not create `c` or has freed it. The reference lives only as long as
/// the call to `f`.
fn with_instance<M: Model, T>(
    c: sys::fmi2Component,
    f: impl FnOnce(&mut Instance<M>) -> T,
) -> Option<T> {
    let ptr = instance::live::<M>(c)?;
    // SAFETY: `c` is registered, so it points to a live `Instance<M>` owned by the
    // registry; the standard forbids concurrent calls on one instance, so no other
    // reference to it exists during this call.
    let inst = unsafe { &mut *ptr.as_ptr() };
    Some(f(inst))
}

/// The one wrapper around every instance function: registry and state-machine checks,
/// `catch_unwind`, error logging, "worst status wins".
pub(crate) fn guarded<M: Model>(
    c: sys::fmi2Component,
    call: Call,
    f: impl FnOnce(&mut Instance<M>) -> Result<(), FmuError>,
) -> sys::fmi2Status {
    // No instance, hence no logger to tell.
    with_instance::<M, _>(c, |inst| run_guarded(inst, call, f)).unwrap_or(ERROR)
}

fn run_guarded<M: Model>(
    inst: &mut Instance<M>,
    call: Call,
    f: impl FnOnce(&mut Instance<M>) -> Result<(), FmuError>,
) -> sys::fmi2Status {
    inst.logger.begin_call();
    if !call.allowed_in(inst.state) {
        let message = format!(
            "{} is not allowed in state {:?} (see the FMI 2.0 call sequence of {})",
            call.c_name(),
            inst.state,
            match inst.interface {
                Interface::CoSimulation => "Co-Simulation",
                Interface::ModelExchange => "Model Exchange",
            }
        );
        inst.logger.error(Status::Error, &message);
        inst.state = FmiState::Error;
        return ERROR;
    }
    let outcome = catch_panic(|| f(&mut *inst));
    match outcome {
        Ok(Ok(())) => inst.logger.worst().raw(),
        Ok(Err(e)) => {
            inst.logger
                .error(e.status, &format!("{}: {}", call.c_name(), e.message));
            match e.status {
                Status::Discard if call == Call::DoStep => inst.state = FmiState::StepFailed,
                s if s >= Status::Error => inst.state = FmiState::Error,
                _ => {}
            }
            inst.logger.worst().raw()
        }
        Err(panic_message) => {
            inst.logger.error(
                Status::Error,
                &format!(
                    "{}: internal error (a bug, please report it): {panic_message}",
                    call.c_name()
                ),
            );
            inst.state = FmiState::Error;
            ERROR
        }
    }
}

/// `&[T]` from a host array, NULL allowed only when `n == 0`.
pub(crate) unsafe fn slice<'a, T>(
    ptr: *const T,
    n: usize,
    what: &str,
) -> Result<&'a [T], FmuError> {
    if n == 0 {
        return Ok(&[]);
    }
    if ptr.is_null() {
        return Err(FmuError::error(format!(
            "{what} is NULL but its length is {n}"
        )));
    }
    // SAFETY: non-null; the host promises n valid elements.
    Ok(unsafe { std::slice::from_raw_parts(ptr, n) })
}

pub(crate) unsafe fn slice_mut<'a, T>(
    ptr: *mut T,
    n: usize,
    what: &str,
) -> Result<&'a mut [T], FmuError> {
    if n == 0 {
        return Ok(&mut []);
    }
    if ptr.is_null() {
        return Err(FmuError::error(format!(
            "{what} is NULL but its length is {n}"
        )));
    }
    // SAFETY: non-null; the host promises n writable elements.
    Ok(unsafe { std::slice::from_raw_parts_mut(ptr, n) })
}

unsafe fn c_str<'a>(ptr: *const c_char, what: &str) -> Result<&'a str, FmuError> {
    if ptr.is_null() {
        return Err(FmuError::error(format!("{what} is NULL")));
    }
    // SAFETY: non-null NUL-terminated string from the host.
    unsafe { CStr::from_ptr(ptr) }
        .to_str()
        .map_err(|_| FmuError::error(format!("{what} is not valid UTF-8")))
}

/// The one rule for a value reference the table lists but the model's accessors do not
/// (impossible with `fmi2_variables!`, which generates both from one declaration).
fn undeclared(var: &Variable) -> FmuError {
    FmuError::error(format!(
        "`{}` (vr {}) has no accessor in the model (a bug, please report it)",
        var.name, var.vr
    ))
}

fn lookup(
    info: &'static ModelInfo,
    vr: sys::fmi2ValueReference,
    ty: VarType,
) -> Result<&'static Variable, FmuError> {
    info.variable(vr, ty).ok_or_else(|| {
        FmuError::error(format!(
            "there is no {} variable with value reference {vr}",
            ty.as_str()
        ))
    })
}

/// The FMI 2.0 rules on which variables may be set when (section 2.2.7).
fn check_settable(var: &Variable, state: FmiState) -> Result<(), FmuError> {
    let before_init = matches!(state, FmiState::Instantiated | FmiState::InitializationMode);
    let ok = match (var.causality, var.variability) {
        (_, Variability::Constant) => false,
        (Causality::Input, _) => true,
        // Tunable: between steps, or at events in Model Exchange (not while integrating).
        (Causality::Parameter, Variability::Tunable) => state != FmiState::ContinuousTimeMode,
        (Causality::Parameter, _) => before_init,
        (
            Causality::Output
            | Causality::CalculatedParameter
            | Causality::Local
            | Causality::Independent,
            _,
        ) => false,
    };
    if ok {
        return Ok(());
    }
    let what = match (var.causality, var.variability) {
        (Causality::Parameter, Variability::Fixed) => {
            "a fixed parameter, which can only be set before fmi2ExitInitializationMode"
        }
        (Causality::Output, _) => "an output, which the FMU computes",
        (Causality::CalculatedParameter, _) => "a calculated parameter",
        (_, Variability::Constant) => "a constant",
        _ => "not settable",
    };
    Err(FmuError::error(format!(
        "cannot set `{}` (vr {}): it is {what}",
        var.name, var.vr
    )))
}

fn check_real_value(var: &Variable, value: f64) -> Result<(), FmuError> {
    let VarKind::Real {
        accepts_infinity,
        min,
        max,
        ..
    } = var.kind
    else {
        return Ok(());
    };
    if value.is_nan() || (value.is_infinite() && !accepts_infinity) {
        return Err(FmuError::error(format!(
            "`{}` (vr {}) was set to {}; it must be a finite number",
            var.name,
            var.vr,
            short(value)
        )));
    }
    if min.is_some_and(|m| value < m) || max.is_some_and(|m| value > m) {
        return Err(FmuError::error(format!(
            "`{}` (vr {}) = {} is outside its declared range [{}, {}]",
            var.name,
            var.vr,
            short(value),
            short(min.unwrap_or(f64::NEG_INFINITY)),
            short(max.unwrap_or(f64::INFINITY))
        )));
    }
    Ok(())
}

/// Let the model update feed-through outputs before a read (only after initialisation).
fn refresh_outputs<M: Model>(inst: &mut Instance<M>) -> Result<(), FmuError> {
    if matches!(
        inst.state,
        FmiState::StepComplete | FmiState::EventMode | FmiState::ContinuousTimeMode
    ) {
        inst.model.update_outputs(inst.clock.now(), &inst.logger)?;
    }
    Ok(())
}

/// Apply the table's start values (at instantiation and reset).
fn apply_start_values<M: Model>(info: &ModelInfo, model: &mut M) -> Result<(), FmuError> {
    for var in info.variables {
        match var.kind {
            VarKind::Real { start: Some(s), .. } => model.set_real(var.vr, s),
            VarKind::Integer { start: Some(s), .. } => model.set_integer(var.vr, s),
            VarKind::Boolean { start: Some(s) } => model.set_boolean(var.vr, s),
            VarKind::String { start: Some(s) } => model.set_string(var.vr, s),
            _ => true,
        }
        .then_some(())
        .ok_or_else(|| undeclared(var))?;
    }
    Ok(())
}

fn fresh_model<M: Model>(context: &InstanceContext, logger: &Logger) -> Result<M, FmuError> {
    let mut model = M::instantiate(context, logger)?;
    apply_start_values(context.info, &mut model)?;
    Ok(model)
}

// ---------------------------------------------------------------------------------------
// Functions without an instance.

pub fn get_types_platform() -> *const c_char {
    c"default".as_ptr()
}

pub fn get_version() -> *const c_char {
    c"2.0".as_ptr()
}

/// The model description this binary was built with (a NUL-terminated static string).
pub fn model_description<M: Model>() -> *const c_char {
    // One string per model type; `Model` types are few and the string is immutable.
    static CACHE: std::sync::Mutex<Vec<(&'static str, &'static CStr)>> =
        std::sync::Mutex::new(Vec::new());
    let info = M::built_in_info();
    let id = info.model_identifier;
    let mut cache = match CACHE.lock() {
        Ok(c) => c,
        Err(poisoned) => poisoned.into_inner(),
    };
    if let Some((_, s)) = cache.iter().find(|(k, _)| *k == id) {
        return s.as_ptr();
    }
    let xml = crate::model_description_xml(info);
    let leaked: &'static CStr = Box::leak(CString::new(xml).unwrap_or_default().into_boxed_c_str());
    cache.push((id, leaked));
    leaked.as_ptr()
}

// ---------------------------------------------------------------------------------------
// Creation and destruction.

/// `fmi2Instantiate`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn instantiate<M: Model>(
    instance_name: sys::fmi2String,
    fmu_type: sys::fmi2Type,
    guid: sys::fmi2String,
    resource_location: sys::fmi2String,
    functions: *const sys::fmi2CallbackFunctions,
    _visible: sys::fmi2Boolean,
    logging_on: sys::fmi2Boolean,
) -> sys::fmi2Component {
    let result = catch_panic(|| {
        // SAFETY: checked for NULL; the host promises a valid struct otherwise.
        let callbacks = unsafe { functions.as_ref() };
        let (callback, environment) = callbacks
            .map(|f| (f.logger, f.componentEnvironment))
            .unwrap_or((None, std::ptr::null_mut()));
        // SAFETY: checked for NULL inside.
        let name = unsafe { c_str(instance_name, "instanceName") };
        let logger = Logger::new(
            callback,
            environment,
            CString::new(*name.as_ref().unwrap_or(&"?")).unwrap_or_default(),
            logging_on != 0,
        );
        let fail = |message: String| {
            logger.error(Status::Error, &format!("fmi2Instantiate: {message}"));
            None
        };
        let name = match name {
            Ok(n) => n.to_string(),
            Err(e) => return fail(e.message),
        };
        if callbacks.is_none() {
            return fail("functions (fmi2CallbackFunctions) is NULL".into());
        }
        let resources = if resource_location.is_null() {
            None
        } else {
            // SAFETY: non-null string from the host.
            match unsafe { c_str(resource_location, "fmuResourceLocation") } {
                Ok(loc) => {
                    let path = resource_path(loc);
                    if path.is_none() && !loc.is_empty() {
                        logger.debug(&format!(
                            "fmuResourceLocation `{loc}` is not a file: URI; no resources"
                        ));
                    }
                    path
                }
                Err(_) => None,
            }
        };
        // The table follows the resources (a model built from a resource file), so it
        // is built before the interface and the GUID can be checked against it.
        let info = match M::info_from_resources(resources.as_deref(), &logger) {
            Ok(info) => info,
            Err(e) => return fail(e.message),
        };
        let interface = match fmu_type {
            sys::fmi2Type_fmi2CoSimulation => Interface::CoSimulation,
            sys::fmi2Type_fmi2ModelExchange if info.declares_derivatives() => {
                Interface::ModelExchange
            }
            _ => {
                return fail(format!(
                    "fmuType {fmu_type} requested, but `{}` supports Co-Simulation only",
                    info.model_identifier
                ))
            }
        };
        // SAFETY: checked for NULL inside.
        let guid = match unsafe { c_str(guid, "fmuGUID") } {
            Ok(g) => g,
            Err(e) => return fail(e.message),
        };
        let expected = info.guid();
        if guid != expected {
            return fail(format!(
                "GUID mismatch: modelDescription.xml has {guid}, but this binary with these \
                 resources is {expected} (the XML and the binary or its resources come from \
                 different builds)"
            ));
        }
        let context = InstanceContext {
            instance_name: name,
            resources,
            info,
        };
        let model = match fresh_model::<M>(&context, &logger) {
            Ok(m) => m,
            Err(e) => return fail(e.message),
        };
        logger.debug(&format!(
            "instantiated `{}`, resources {}",
            context.info.model_identifier,
            context.resources.as_deref().map_or_else(
                || "not given (no file: fmuResourceLocation)".to_string(),
                |p| format!("in {}", p.display())
            )
        ));
        Some(Box::new(Instance {
            interface,
            logger,
            context,
            state: FmiState::Instantiated,
            model,
            start_time: 0.0,
            stop_time: None,
            clock: Clock::starting_at(0.0),
            string_buffer: Vec::new(),
            snapshots: Vec::new(),
        }))
    });
    match result {
        Ok(Some(instance)) => instance::register(instance).cast(),
        _ => std::ptr::null_mut(),
    }
}

/// `fmi2FreeInstance`. A pointer that is not a live instance is ignored.
pub fn free_instance<M: Model>(c: sys::fmi2Component) {
    let allowed = with_instance::<M, _>(c, |inst| Call::FreeInstance.allowed_in(inst.state));
    if allowed != Some(true) {
        return;
    }
    // Dropping the instance frees its snapshots too.
    let _ = catch_panic(|| drop(instance::unregister::<M>(c)));
}

/// `fmi2SetDebugLogging`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn set_debug_logging<M: Model>(
    c: sys::fmi2Component,
    logging_on: sys::fmi2Boolean,
    n_categories: usize,
    categories: *const sys::fmi2String,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SetDebugLogging, |inst| {
        // SAFETY: the module contract: `categories` is NULL or has `n_categories` readable elements.
        let names = unsafe { slice(categories, n_categories, "categories") }?;
        let mut list = Vec::with_capacity(names.len());
        for (i, &name) in names.iter().enumerate() {
            // SAFETY: the module contract: each category is NULL or a C string.
            list.push(unsafe { c_str(name, &format!("categories[{i}]")) }?.to_string());
        }
        inst.logger
            .set_debug_logging(logging_on != 0, &list)
            .map_err(FmuError::error)
    })
}

// ---------------------------------------------------------------------------------------
// Initialisation, termination, reset.

/// `fmi2SetupExperiment`.
pub fn setup_experiment<M: Model>(
    c: sys::fmi2Component,
    _tolerance_defined: sys::fmi2Boolean,
    _tolerance: sys::fmi2Real,
    start_time: sys::fmi2Real,
    stop_time_defined: sys::fmi2Boolean,
    stop_time: sys::fmi2Real,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SetupExperiment, |inst| {
        if !start_time.is_finite() {
            return Err(FmuError::error(format!(
                "startTime = {start_time} must be finite"
            )));
        }
        let stop = (stop_time_defined != 0).then_some(stop_time);
        if let Some(stop) = stop {
            if stop.is_nan() || stop < start_time {
                return Err(FmuError::error(format!(
                    "stopTime = {stop} is before startTime = {start_time}"
                )));
            }
        }
        inst.start_time = start_time;
        inst.stop_time = stop;
        inst.clock = Clock::starting_at(start_time);
        Ok(())
    })
}

/// `fmi2EnterInitializationMode`.
pub fn enter_initialization_mode<M: Model>(c: sys::fmi2Component) -> sys::fmi2Status {
    guarded::<M>(c, Call::EnterInitializationMode, |inst| {
        inst.state = FmiState::InitializationMode;
        Ok(())
    })
}

/// `fmi2ExitInitializationMode`: the model validates its parameters here.
pub fn exit_initialization_mode<M: Model>(c: sys::fmi2Component) -> sys::fmi2Status {
    guarded::<M>(c, Call::ExitInitializationMode, |inst| {
        inst.model
            .exit_initialization_mode(&inst.context, inst.start_time, &inst.logger)?;
        inst.state = match inst.interface {
            Interface::CoSimulation => FmiState::StepComplete,
            Interface::ModelExchange => FmiState::EventMode,
        };
        Ok(())
    })
}

/// `fmi2Terminate`.
pub fn terminate<M: Model>(c: sys::fmi2Component) -> sys::fmi2Status {
    guarded::<M>(c, Call::Terminate, |inst| {
        inst.state = FmiState::Terminated;
        Ok(())
    })
}

/// `fmi2Reset`: back to the state right after `fmi2Instantiate`, start values included.
pub fn reset<M: Model>(c: sys::fmi2Component) -> sys::fmi2Status {
    guarded::<M>(c, Call::Reset, |inst| {
        inst.model = fresh_model::<M>(&inst.context, &inst.logger)?;
        inst.state = FmiState::Instantiated;
        inst.start_time = 0.0;
        inst.stop_time = None;
        inst.clock = Clock::starting_at(0.0);
        inst.logger.debug("reset to the instantiated state");
        Ok(())
    })
}

// ---------------------------------------------------------------------------------------
// Getting and setting variables.

macro_rules! getter {
    ($(#[$doc:meta])* $name:ident, $c_ty:ty, $var_ty:expr, |$m:ident, $vr:ident| $get:expr) => {
        $(#[$doc])*
        ///
        /// # Safety
        /// See the module documentation.
        pub unsafe fn $name<M: Model>(
            c: sys::fmi2Component,
            vr: *const sys::fmi2ValueReference,
            nvr: usize,
            value: *mut $c_ty,
        ) -> sys::fmi2Status {
            guarded::<M>(c, Call::GetVariable, |inst| {
                // SAFETY: the module contract: `vr` is NULL or has `nvr` readable elements.
                let vrs = unsafe { slice(vr, nvr, "vr") }?;
                // SAFETY: the module contract: `value` is NULL or has `nvr` writable elements.
                let out = unsafe { slice_mut(value, nvr, "value") }?;
                refresh_outputs(inst)?;
                for (&$vr, slot) in vrs.iter().zip(out.iter_mut()) {
                    let var = lookup(inst.context.info, $vr, $var_ty)?;
                    let $m = &inst.model;
                    *slot = $get.ok_or_else(|| undeclared(var))?;
                }
                Ok(())
            })
        }
    };
}

getter!(
    /// `fmi2GetReal`.
    get_real, sys::fmi2Real, VarType::Real, |m, vr| m.get_real(vr)
);
getter!(
    /// `fmi2GetInteger`.
    get_integer, sys::fmi2Integer, VarType::Integer, |m, vr| m.get_integer(vr)
);
getter!(
    /// `fmi2GetBoolean`.
    get_boolean, sys::fmi2Boolean, VarType::Boolean, |m, vr| m.get_boolean(vr).map(sys::fmi2Boolean::from)
);

/// `fmi2GetString`: the returned pointers stay valid until the next `fmi2GetString`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_string<M: Model>(
    c: sys::fmi2Component,
    vr: *const sys::fmi2ValueReference,
    nvr: usize,
    value: *mut sys::fmi2String,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::GetVariable, |inst| {
        // SAFETY: the module contract: `vr` is NULL or has `nvr` readable elements.
        let vrs = unsafe { slice(vr, nvr, "vr") }?;
        // SAFETY: the module contract: `value` is NULL or has `nvr` writable elements.
        let out = unsafe { slice_mut(value, nvr, "value") }?;
        refresh_outputs(inst)?;
        inst.string_buffer.clear();
        for &r in vrs {
            let var = lookup(inst.context.info, r, VarType::String)?;
            let s = inst
                .model
                .get_string(r)
                .ok_or_else(|| undeclared(var))?
                .replace('\0', "");
            inst.string_buffer.push(CString::new(s).unwrap_or_default());
        }
        for (slot, s) in out.iter_mut().zip(&inst.string_buffer) {
            *slot = s.as_ptr();
        }
        Ok(())
    })
}

/// Check every (vr, value) pair first, then apply: a rejected call changes nothing.
fn set_all<M: Model, T: Copy>(
    inst: &mut Instance<M>,
    vrs: &[sys::fmi2ValueReference],
    values: &[T],
    ty: VarType,
    check: impl Fn(&Variable, T) -> Result<(), FmuError>,
    mut apply: impl FnMut(&mut M, sys::fmi2ValueReference, T) -> bool,
) -> Result<(), FmuError> {
    for (&vr, &v) in vrs.iter().zip(values) {
        let var = lookup(inst.context.info, vr, ty)?;
        check_settable(var, inst.state)?;
        check(var, v)?;
    }
    for (&vr, &v) in vrs.iter().zip(values) {
        if !apply(&mut inst.model, vr, v) {
            return Err(undeclared(lookup(inst.context.info, vr, ty)?));
        }
    }
    Ok(())
}

/// `fmi2SetReal`: NaN (and ±∞ unless the variable accepts it) is rejected.
///
/// # Safety
/// See the module documentation.
pub unsafe fn set_real<M: Model>(
    c: sys::fmi2Component,
    vr: *const sys::fmi2ValueReference,
    nvr: usize,
    value: *const sys::fmi2Real,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SetVariable, |inst| {
        // SAFETY: the module contract: `vr` is NULL or has `nvr` readable elements.
        let vrs = unsafe { slice(vr, nvr, "vr") }?;
        // SAFETY: the module contract: `value` is NULL or has `nvr` readable elements.
        let values = unsafe { slice(value, nvr, "value") }?;
        set_all(
            inst,
            vrs,
            values,
            VarType::Real,
            check_real_value,
            |m, r, v| m.set_real(r, v),
        )
    })
}

/// `fmi2SetInteger`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn set_integer<M: Model>(
    c: sys::fmi2Component,
    vr: *const sys::fmi2ValueReference,
    nvr: usize,
    value: *const sys::fmi2Integer,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SetVariable, |inst| {
        // SAFETY: the module contract: `vr` is NULL or has `nvr` readable elements.
        let vrs = unsafe { slice(vr, nvr, "vr") }?;
        // SAFETY: the module contract: `value` is NULL or has `nvr` readable elements.
        let values = unsafe { slice(value, nvr, "value") }?;
        let check = |var: &Variable, v: i32| match var.kind {
            VarKind::Integer { min, max, .. }
                if min.is_some_and(|m| v < m) || max.is_some_and(|m| v > m) =>
            {
                Err(FmuError::error(format!(
                    "`{}` (vr {}) = {v} is outside its declared range [{}, {}]",
                    var.name,
                    var.vr,
                    min.unwrap_or(i32::MIN),
                    max.unwrap_or(i32::MAX)
                )))
            }
            _ => Ok(()),
        };
        set_all(inst, vrs, values, VarType::Integer, check, |m, r, v| {
            m.set_integer(r, v)
        })
    })
}

/// `fmi2SetBoolean`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn set_boolean<M: Model>(
    c: sys::fmi2Component,
    vr: *const sys::fmi2ValueReference,
    nvr: usize,
    value: *const sys::fmi2Boolean,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SetVariable, |inst| {
        // SAFETY: the module contract: `vr` is NULL or has `nvr` readable elements.
        let vrs = unsafe { slice(vr, nvr, "vr") }?;
        // SAFETY: the module contract: `value` is NULL or has `nvr` readable elements.
        let values = unsafe { slice(value, nvr, "value") }?;
        set_all(
            inst,
            vrs,
            values,
            VarType::Boolean,
            |_, _| Ok(()),
            |m, r, v| m.set_boolean(r, v != 0),
        )
    })
}

/// `fmi2SetString`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn set_string<M: Model>(
    c: sys::fmi2Component,
    vr: *const sys::fmi2ValueReference,
    nvr: usize,
    value: *const sys::fmi2String,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SetVariable, |inst| {
        // SAFETY: the module contract: `vr` is NULL or has `nvr` readable elements.
        let vrs = unsafe { slice(vr, nvr, "vr") }?;
        // SAFETY: the module contract: `value` is NULL or has `nvr` readable elements.
        let ptrs = unsafe { slice(value, nvr, "value") }?;
        let mut strings = Vec::with_capacity(nvr);
        for (i, &p) in ptrs.iter().enumerate() {
            // SAFETY: the module contract: each value is NULL or a C string.
            strings.push(unsafe { c_str(p, &format!("value[{i}]")) }?.to_string());
        }
        for &r in vrs {
            check_settable(lookup(inst.context.info, r, VarType::String)?, inst.state)?;
        }
        for (&r, s) in vrs.iter().zip(&strings) {
            if !inst.model.set_string(r, s) {
                return Err(undeclared(lookup(inst.context.info, r, VarType::String)?));
            }
        }
        Ok(())
    })
}

// ---------------------------------------------------------------------------------------
// FMU state.

/// `*ptr` for a host out-pointer; an error naming it when it is NULL.
///
/// # Safety
/// `ptr` is NULL or valid for reads and writes for `'a`.
pub(crate) unsafe fn out<'a, T>(ptr: *mut T, what: &str) -> Result<&'a mut T, FmuError> {
    // SAFETY: the caller's contract.
    unsafe { ptr.as_mut() }.ok_or_else(|| FmuError::error(format!("{what} is NULL")))
}

/// The snapshot behind `state`, if this instance created it and has not freed it. The
/// borrow ends with the borrow of the instance, which owns the snapshot.
fn owned_snapshot<M: Model>(
    inst: &Instance<M>,
    state: sys::fmi2FMUstate,
) -> Result<&Snapshot<M>, FmuError> {
    let address = state as usize;
    if state.is_null() || !inst.snapshots.contains(&address) {
        return Err(FmuError::error(
            "FMUstate is NULL or was not created by this instance (or was freed)",
        ));
    }
    // SAFETY: the address is in the instance's list of live snapshots, each made by
    // `Box::into_raw` in `store_snapshot` and removed from the list when freed.
    Ok(unsafe { &*(address as *const Snapshot<M>) })
}

fn store_snapshot<M: Model>(inst: &mut Instance<M>, snapshot: Snapshot<M>) -> sys::fmi2FMUstate {
    let ptr = Box::into_raw(Box::new(snapshot));
    inst.snapshots.push(ptr as usize);
    ptr.cast()
}

/// `fmi2GetFMUstate`: a new snapshot, or an update of `*state` if it is one of ours.
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_fmu_state<M: Model>(
    c: sys::fmi2Component,
    state: *mut sys::fmi2FMUstate,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::GetFmuState, |inst| {
        // SAFETY: the module contract: `state` is NULL or a valid out-pointer.
        let slot = unsafe { out(state, "FMUstate (the out-pointer)") }?;
        let snapshot = inst.snapshot();
        if inst.snapshots.contains(&(*slot as usize)) {
            // SAFETY: listed, so a live snapshot owned by this instance, which is
            // borrowed mutably here: no other reference to the snapshot exists.
            unsafe { *slot.cast::<Snapshot<M>>() = snapshot };
        } else {
            *slot = store_snapshot(inst, snapshot);
        }
        Ok(())
    })
}

/// `fmi2SetFMUstate`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn set_fmu_state<M: Model>(
    c: sys::fmi2Component,
    state: sys::fmi2FMUstate,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SetFmuState, |inst| {
        let snapshot = owned_snapshot(inst, state)?.clone();
        inst.restore(snapshot);
        Ok(())
    })
}

/// `fmi2FreeFMUstate`: frees `*state` and sets it to NULL.
///
/// # Safety
/// See the module documentation.
pub unsafe fn free_fmu_state<M: Model>(
    c: sys::fmi2Component,
    state: *mut sys::fmi2FMUstate,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::FreeFmuState, |inst| {
        // SAFETY: the module contract: `state` is NULL or a valid out-pointer.
        let Some(slot) = (unsafe { state.as_mut() }) else {
            return Ok(()); // nothing to free
        };
        if slot.is_null() {
            return Ok(());
        }
        owned_snapshot(inst, *slot)?;
        let address = *slot as usize;
        inst.snapshots.retain(|&a| a != address);
        // SAFETY: it was listed (checked above), so it came from `Box::into_raw` and is
        // reclaimed once: it has just left the list.
        drop(unsafe { Box::from_raw(address as *mut Snapshot<M>) });
        *slot = std::ptr::null_mut();
        Ok(())
    })
}

/// `fmi2SerializedFMUstateSize`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn serialized_fmu_state_size<M: Model>(
    c: sys::fmi2Component,
    state: sys::fmi2FMUstate,
    size: *mut usize,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SerializedFmuStateSize, |inst| {
        // SAFETY: the module contract: `size` is NULL or a valid out-pointer.
        let size = unsafe { out(size, "size") }?;
        *size = serialized_state::encode(inst.context.info, owned_snapshot(inst, state)?)?.len();
        Ok(())
    })
}

/// `fmi2SerializeFMUstate`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn serialize_fmu_state<M: Model>(
    c: sys::fmi2Component,
    state: sys::fmi2FMUstate,
    buffer: *mut sys::fmi2Byte,
    size: usize,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SerializeFmuState, |inst| {
        let bytes = serialized_state::encode(inst.context.info, owned_snapshot(inst, state)?)?;
        if size < bytes.len() {
            return Err(FmuError::error(format!(
                "buffer of {size} bytes is too small for the {} bytes of the state \
                 (ask fmi2SerializedFMUstateSize)",
                bytes.len()
            )));
        }
        // SAFETY: the module contract: `buffer.cast::<u8>()` is NULL or has `bytes.len()` writable elements.
        let out = unsafe { slice_mut(buffer.cast::<u8>(), bytes.len(), "serializedState") }?;
        out.copy_from_slice(&bytes);
        Ok(())
    })
}

/// `fmi2DeSerializeFMUstate`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn deserialize_fmu_state<M: Model>(
    c: sys::fmi2Component,
    buffer: *const sys::fmi2Byte,
    size: usize,
    state: *mut sys::fmi2FMUstate,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::DeserializeFmuState, |inst| {
        // SAFETY: the module contract: `buffer.cast::<u8>()` is NULL or has `size` readable elements.
        let bytes = unsafe { slice(buffer.cast::<u8>(), size, "serializedState") }?;
        // SAFETY: the module contract: `state` is NULL or a valid out-pointer.
        let slot = unsafe { out(state, "FMUstate (the out-pointer)") }?;
        let snapshot = serialized_state::decode::<M>(inst.context.info, bytes)?;
        *slot = store_snapshot(inst, snapshot);
        Ok(())
    })
}

// ---------------------------------------------------------------------------------------
// Stepping.

/// `fmi2DoStep`: checks the communication point against the FMU's own time (within
/// [`crate::instant_tolerance`]: relative to the time elapsed since the start, not to
/// |t|), rejects `h <= 0` and steps past the stop time.
pub fn do_step<M: Model>(
    c: sys::fmi2Component,
    current_communication_point: sys::fmi2Real,
    communication_step_size: sys::fmi2Real,
    _no_set_fmu_state_prior: sys::fmi2Boolean,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::DoStep, |inst| {
        let h = communication_step_size;
        let t = current_communication_point;
        if !(h.is_finite() && h > 0.0) {
            return Err(FmuError::error(format!(
                "communicationStepSize = {h} must be finite and > 0"
            )));
        }
        let now = inst.clock.now();
        let tolerance = crate::instant_tolerance(inst.start_time, now);
        if !(t - now).abs().le(&tolerance) {
            return Err(FmuError::error(format!(
                "currentCommunicationPoint = {t} but the FMU is at t = {now}; \
                 to go back in time restore a state with fmi2SetFMUstate"
            )));
        }
        if let Some(stop) = inst.stop_time {
            if now + h > stop + crate::instant_tolerance(inst.start_time, stop) {
                return Err(FmuError::error(format!(
                    "a step of {h} from t = {now} goes past stopTime = {stop}"
                )));
            }
        }
        inst.model.do_step(now, h, &inst.logger)?;
        inst.clock.advance(h);
        Ok(())
    })
}

/// `fmi2CancelStep`: steps are synchronous, so there is never one to cancel.
pub fn cancel_step<M: Model>(c: sys::fmi2Component) -> sys::fmi2Status {
    // The state machine refuses the call in every state.
    guarded::<M>(c, Call::CancelStep, |_| Ok(()))
}

/// Functions this FMU does not provide (its capability flags say so); the call fails
/// with a message and the instance is unaffected.
pub fn unsupported<M: Model>(
    c: sys::fmi2Component,
    call: Call,
    why: &'static str,
) -> sys::fmi2Status {
    with_instance::<M, _>(c, |inst| {
        inst.logger.begin_call();
        inst.logger.error(
            Status::Error,
            &format!("{} is not supported: {why}", call.c_name()),
        );
    });
    ERROR
}

/// `fmi2GetStatus` and friends: only `fmi2LastSuccessfulTime` (Real) and
/// `fmi2Terminated` (Boolean) are meaningful for a synchronous FMU; other kinds return
/// `fmi2Discard` as the standard allows.
unsafe fn get_status<M: Model, T>(
    c: sys::fmi2Component,
    kind: sys::fmi2StatusKind,
    value: *mut T,
    read: impl FnOnce(&Instance<M>, sys::fmi2StatusKind) -> Option<T>,
) -> sys::fmi2Status {
    let mut discarded = false;
    let status = guarded::<M>(c, Call::GetStatus, |inst| {
        // SAFETY: the module contract: `value` is NULL or a valid out-pointer.
        let slot = unsafe { out(value, "value") }?;
        match read(inst, kind) {
            Some(v) => *slot = v,
            None => {
                inst.logger
                    .debug(&format!("status kind {kind} is not available"));
                discarded = true;
            }
        }
        Ok(())
    });
    if discarded && status == OK {
        DISCARD
    } else {
        status
    }
}

/// The value of `fmi2LastSuccessfulTime`.
pub(crate) fn last_successful_time<M: Model>(inst: &Instance<M>) -> f64 {
    inst.clock.now()
}

/// `fmi2GetRealStatus`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_real_status<M: Model>(
    c: sys::fmi2Component,
    kind: sys::fmi2StatusKind,
    value: *mut sys::fmi2Real,
) -> sys::fmi2Status {
    // SAFETY: `value` is NULL or a valid out-pointer: this function's own contract.
    unsafe {
        get_status::<M, _>(c, kind, value, |inst, k| {
            (k == sys::fmi2StatusKind_fmi2LastSuccessfulTime).then(|| last_successful_time(inst))
        })
    }
}

/// `fmi2GetBooleanStatus`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_boolean_status<M: Model>(
    c: sys::fmi2Component,
    kind: sys::fmi2StatusKind,
    value: *mut sys::fmi2Boolean,
) -> sys::fmi2Status {
    // SAFETY: `value` is NULL or a valid out-pointer: this function's own contract.
    unsafe {
        get_status::<M, _>(c, kind, value, |_, k| {
            // This FMU never asks the master to end the simulation.
            (k == sys::fmi2StatusKind_fmi2Terminated).then_some(0)
        })
    }
}

/// `fmi2GetStatus`, `fmi2GetIntegerStatus`, `fmi2GetStringStatus`: no status kind of
/// these types is available from a synchronous FMU (`fmi2Discard`).
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_unavailable_status<M: Model, T>(
    c: sys::fmi2Component,
    kind: sys::fmi2StatusKind,
    value: *mut T,
) -> sys::fmi2Status {
    // SAFETY: `value` is NULL or a valid out-pointer: this function's own contract.
    unsafe { get_status::<M, T>(c, kind, value, |_, _| None) }
}
