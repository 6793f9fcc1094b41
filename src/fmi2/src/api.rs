//! The generic bodies of the FMI 2.0 functions. [`crate::export_fmi2!`] forwards each
//! exported symbol to one of these; tests may call them directly.
//!
//! Every function that takes an instance goes through [`crate::guard`]'s `guarded`: the
//! instance pointer is looked up in the registry of live instances before anything is
//! read through it (a foreign or freed pointer is refused with `fmi2Error`), then the
//! state-machine check, `catch_unwind`, error logging, status. The variable rules are
//! [`crate::access`]'s and the FMU-state functions [`crate::fmu_state`]'s (re-exported
//! here, as the FMI 3.0 exports use them too).
//!
//! # Safety
//! Functions that take pointers other than the instance are `unsafe`: those pointers
//! come from the host. They are checked for NULL; non-NULL pointers must be valid for
//! the sizes the FMI 2.0 standard specifies. Functions whose only pointer is the
//! instance are safe.

use crate::access::{
    check_real_value, check_settable, fresh_model, lookup, refresh_outputs, set_all, undeclared,
};
use crate::guard::{
    c_str, catch_panic, guarded, out, slice, slice_mut, with_instance, DISCARD, OK,
};
use crate::instance::{self, Clock, Instance, Interface};
use crate::logger::Logger;
use crate::state::Standard;
use crate::state::{Call, FmiState};
use crate::sys;
use crate::variables::{VarKind, VarType, Variable};
use crate::{resource_path, FmuError, InstanceContext, Model, ModelInfo, Status};
use std::ffi::{c_char, CStr, CString};

pub use crate::fmu_state::{
    deserialize_fmu_state, free_fmu_state, get_fmu_state, serialize_fmu_state,
    serialized_fmu_state_size, set_fmu_state,
};
pub use crate::guard::unsupported;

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
        match new_instance::<M>(logger, name, resources, info, interface, Standard::Fmi2) {
            Ok(instance) => Some(instance),
            Err((logger, message)) => {
                logger.error(Status::Error, &format!("fmi2Instantiate: {message}"));
                None
            }
        }
    });
    match result {
        Ok(Some(instance)) => instance::register(instance).cast(),
        _ => std::ptr::null_mut(),
    }
}

/// The instance of a checked request (name, resources, table, interface and token
/// already checked by the version's instantiate function): the model with the table's
/// start values. On error the logger comes back with the message, to report it.
pub(crate) fn new_instance<M: Model>(
    logger: Logger,
    name: String,
    resources: Option<std::path::PathBuf>,
    info: &'static ModelInfo,
    interface: Interface,
    standard: Standard,
) -> Result<Box<Instance<M>>, (Logger, String)> {
    let fmi3 = match standard {
        Standard::Fmi2 => None,
        Standard::Fmi3 => match crate::fmi3::View::new(info) {
            Ok(view) => Some(view),
            Err(e) => return Err((logger, e)),
        },
    };
    let context = InstanceContext {
        instance_name: name,
        resources,
        info,
    };
    let model = match fresh_model::<M>(&context, &logger) {
        Ok(m) => m,
        Err(e) => return Err((logger, e.message)),
    };
    logger.debug(&format!(
        "instantiated `{}`, resources {}",
        context.info.model_identifier,
        context.resources.as_deref().map_or_else(
            || match standard {
                Standard::Fmi2 => "not given (no file: fmuResourceLocation)".to_string(),
                Standard::Fmi3 => "not given (no resourcePath)".to_string(),
            },
            |p| format!("in {}", p.display())
        )
    ));
    Ok(Box::new(Instance {
        interface,
        standard,
        fmi3,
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
        set_experiment(
            inst,
            start_time,
            (stop_time_defined != 0).then_some(stop_time),
        )
    })
}

/// The experiment's start and stop time (`fmi2SetupExperiment`, and FMI 3.0's
/// `fmi3EnterInitializationMode`), checked.
pub(crate) fn set_experiment<M: Model>(
    inst: &mut Instance<M>,
    start_time: f64,
    stop: Option<f64>,
) -> Result<(), FmuError> {
    if !start_time.is_finite() {
        return Err(FmuError::error(format!(
            "startTime = {start_time} must be finite"
        )));
    }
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
        step(inst, current_communication_point, communication_step_size)
    })
}

/// One communication step from `t` by `h`, checked against the FMU's own time (both
/// versions' `DoStep`).
pub(crate) fn step<M: Model>(inst: &mut Instance<M>, t: f64, h: f64) -> Result<(), FmuError> {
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
             to go back in time restore a state with {}",
            Call::SetFmuState.c_name_in(inst.standard)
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
}

/// `fmi2CancelStep`: steps are synchronous, so there is never one to cancel.
pub fn cancel_step<M: Model>(c: sys::fmi2Component) -> sys::fmi2Status {
    // The state machine refuses the call in every state.
    guarded::<M>(c, Call::CancelStep, |_| Ok(()))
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
