//! The generic bodies of the FMI 3.0 functions that differ from FMI 2.0's: instantiation
//! (native resource path, `instantiationToken`, `logMessage`), initialisation with the
//! experiment's times, array-aware get/set through [`super::View`], `fmi3DoStep`'s
//! out-arguments and the Model Exchange calls with new signatures. Everything else
//! (free, terminate, reset, FMU state, the other Model Exchange calls) is the FMI 2.0
//! body, whose C types are the same; [`crate::export_fmi3!`] forwards to both.
//!
//! # Safety
//! As in [`crate::api`]: pointers other than the instance come from the host, are
//! checked for NULL and must otherwise be valid for the sizes the standard specifies.

use super::{instantiation_token, Variable3, View};
use crate::access::{check_real_value, check_settable, refresh_outputs, undeclared};
use crate::api::{new_instance, set_experiment, step};
use crate::guard::{c_str, catch_panic, guarded, out, slice, slice_mut, with_instance, ERROR};
use crate::instance::{self, Instance, Interface};
use crate::logger::Logger;
use crate::model_exchange::{me_call, ContinuousModel};
use crate::state::Standard;
use crate::state::{Call, FmiState};
use crate::variables::{VarKind, VarType, Variable};
use crate::{FmuError, Model, Status};
use fmi_sys::fmi3 as sys3;
use std::ffi::{c_char, CString};

/// `fmi3InstantiateCoSimulation` and (`model_exchange`) `fmi3InstantiateModelExchange`.
///
/// # Safety
/// See the module documentation.
#[allow(clippy::too_many_arguments)]
pub unsafe fn instantiate<M: Model>(
    model_exchange: bool,
    instance_name: sys3::fmi3String,
    instantiation_token_given: sys3::fmi3String,
    resource_path: sys3::fmi3String,
    logging_on: bool,
    event_mode_used: bool,
    environment: sys3::fmi3InstanceEnvironment,
    log_message: sys3::fmi3LogMessageCallback,
) -> sys3::fmi3Instance {
    let interface = if model_exchange {
        Interface::ModelExchange
    } else {
        Interface::CoSimulation
    };
    let function = match interface {
        Interface::CoSimulation => "fmi3InstantiateCoSimulation",
        Interface::ModelExchange => "fmi3InstantiateModelExchange",
    };
    let result = catch_panic(|| {
        // SAFETY: checked for NULL inside.
        let name = unsafe { c_str(instance_name, "instanceName") };
        let logger = Logger::new_fmi3(
            log_message,
            environment,
            CString::new(*name.as_ref().unwrap_or(&"?")).unwrap_or_default(),
            logging_on,
        );
        let fail = |logger: &Logger, message: String| {
            logger.error(Status::Error, &format!("{function}: {message}"));
            None
        };
        let name = match name {
            Ok(n) => n.to_string(),
            Err(e) => return fail(&logger, e.message),
        };
        if event_mode_used {
            return fail(
                &logger,
                "eventModeUsed is true, but the FMU declares hasEventMode=\"false\"".into(),
            );
        }
        let resources = if resource_path.is_null() {
            None
        } else {
            // SAFETY: non-null string from the host.
            match unsafe { c_str(resource_path, "resourcePath") } {
                Ok("") => None,
                Ok(path) => Some(std::path::PathBuf::from(path)),
                Err(e) => return fail(&logger, e.message),
            }
        };
        let info = match M::info_from_resources(resources.as_deref(), &logger) {
            Ok(info) => info,
            Err(e) => return fail(&logger, e.message),
        };
        if interface == Interface::ModelExchange && !info.declares_derivatives() {
            return fail(
                &logger,
                format!("`{}` supports Co-Simulation only", info.model_identifier),
            );
        }
        let view = match View::new(info) {
            Ok(v) => v,
            Err(e) => return fail(&logger, e),
        };
        // SAFETY: checked for NULL inside.
        let token = match unsafe { c_str(instantiation_token_given, "instantiationToken") } {
            Ok(t) => t,
            Err(e) => return fail(&logger, e.message),
        };
        let expected = instantiation_token(info, &view);
        if token != expected {
            return fail(
                &logger,
                format!(
                    "instantiationToken mismatch: modelDescription.xml has {token}, but this \
                     binary with these resources is {expected} (the XML and the binary or its \
                     resources come from different builds)"
                ),
            );
        }
        match new_instance::<M>(logger, name, resources, info, interface, Standard::Fmi3) {
            Ok(instance) => Some(instance),
            Err((logger, message)) => fail(&logger, message),
        }
    });
    match result {
        Ok(Some(instance)) => instance::register(instance).cast(),
        _ => std::ptr::null_mut(),
    }
}

/// `fmi3InstantiateScheduledExecution`: not provided (no clocks); NULL, with a message.
///
/// # Safety
/// See the module documentation.
pub unsafe fn instantiate_scheduled_execution(
    instance_name: sys3::fmi3String,
    environment: sys3::fmi3InstanceEnvironment,
    log_message: sys3::fmi3LogMessageCallback,
) -> sys3::fmi3Instance {
    let _ = catch_panic(|| {
        // SAFETY: checked for NULL inside.
        let name = unsafe { c_str(instance_name, "instanceName") }.unwrap_or("?");
        let logger = Logger::new_fmi3(
            log_message,
            environment,
            CString::new(name).unwrap_or_default(),
            false,
        );
        logger.error(
            Status::Error,
            "fmi3InstantiateScheduledExecution: this FMU provides Co-Simulation (and Model \
             Exchange where declared) only",
        );
    });
    std::ptr::null_mut()
}

/// `fmi3EnterInitializationMode`: FMI 2.0's `fmi2SetupExperiment` and
/// `fmi2EnterInitializationMode` in one call.
pub fn enter_initialization_mode<M: Model>(
    c: sys3::fmi3Instance,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    stop_time_defined: bool,
    stop_time: f64,
) -> sys3::fmi3Status {
    guarded::<M>(c, Call::EnterInitializationMode, |inst| {
        set_experiment(inst, start_time, stop_time_defined.then_some(stop_time))?;
        inst.state = FmiState::InitializationMode;
        Ok(())
    })
}

/// The instance's FMI 3.0 view (every FMI 3.0 instance has one).
fn view<M: Model>(inst: &Instance<M>) -> Result<&View, FmuError> {
    inst.fmi3
        .as_ref()
        .ok_or_else(|| FmuError::error("an FMI 2.0 instance was passed to an FMI 3.0 function"))
}

/// The variables behind `vrs` (each of type `ty`) and their total number of values,
/// which must be `n_values`.
fn resolve<'v>(
    view: &'v View,
    vrs: &[sys3::fmi3ValueReference],
    ty: VarType,
    n_values: usize,
) -> Result<Vec<&'v Variable3>, FmuError> {
    let mut found = Vec::with_capacity(vrs.len());
    let mut total = 0usize;
    for &vr in vrs {
        let var = view
            .variable(vr)
            .filter(|v| v.head().map_or(ty == VarType::Real, |h| h.var_type() == ty))
            .ok_or_else(|| {
                FmuError::error(format!(
                    "there is no {} variable with value reference {vr}",
                    type_name(ty)
                ))
            })?;
        total += var.elements.len().max(1);
        found.push(var);
    }
    if total != n_values {
        return Err(FmuError::error(format!(
            "nValues = {n_values}, but the value references name {total} values"
        )));
    }
    Ok(found)
}

fn type_name(ty: VarType) -> &'static str {
    match ty {
        VarType::Real => "Float64",
        VarType::Integer => "Int32",
        VarType::Boolean => "Boolean",
        VarType::String => "String",
        VarType::Enumeration => "Enumeration",
    }
}

/// Read every value of `vars` into `values` (row-major, in the order given); `time`
/// reads `time(now)`.
fn read_all<M: Model, T>(
    inst: &Instance<M>,
    vars: &[&Variable3],
    values: &mut [T],
    time: impl Fn(f64) -> Option<T>,
    read: impl Fn(&M, &Variable) -> Option<T>,
) -> Result<(), FmuError> {
    let mut slots = values.iter_mut();
    for var in vars {
        if var.is_time() {
            let value = time(inst.clock.now())
                .ok_or_else(|| FmuError::error("`time` is a Float64 variable"))?;
            if let Some(slot) = slots.next() {
                *slot = value;
            }
            continue;
        }
        for element in &var.elements {
            let slot = slots.next().ok_or_else(|| undeclared(element))?;
            *slot = read(&inst.model, element).ok_or_else(|| undeclared(element))?;
        }
    }
    Ok(())
}

/// Check every value of `vars` first, then apply: a rejected call changes nothing.
fn write_all<M: Model, T: Copy>(
    inst: &mut Instance<M>,
    vars: &[&Variable3],
    values: &[T],
    check: impl Fn(&Variable, T) -> Result<(), FmuError>,
    mut apply: impl FnMut(&mut M, &Variable, T) -> bool,
) -> Result<(), FmuError> {
    let mut i = 0;
    for var in vars {
        if var.is_time() {
            return Err(FmuError::error(format!(
                "cannot set `time` (vr {}): it is the independent variable",
                var.vr
            )));
        }
        for (k, element) in var.elements.iter().enumerate() {
            check_settable(element, inst.state)
                .and_then(|()| check(element, values[i]))
                .map_err(|e| in_array(var, element, k, e))?;
            i += 1;
        }
    }
    let mut i = 0;
    for var in vars {
        for element in &var.elements {
            if !apply(&mut inst.model, element, values[i]) {
                return Err(undeclared(element));
            }
            i += 1;
        }
    }
    Ok(())
}

/// An element's error in the array's terms: the element's 1-based indices and the
/// array's value reference (FMI 3.0 users see the array) where the message names the
/// element's own variable, else as a prefix.
fn in_array(var: &Variable3, element: &Variable, index: usize, e: FmuError) -> FmuError {
    if !var.array {
        return e;
    }
    let in_terms = format!("`{}` (vr {})", var.element_name(index), var.vr);
    let own = format!("`{}` (vr {})", element.name, element.vr);
    let message = if e.message.contains(&own) {
        e.message.replace(&own, &in_terms)
    } else {
        format!("{in_terms}: {}", e.message)
    };
    FmuError { message, ..e }
}

macro_rules! getter3 {
    ($(#[$doc:meta])* $name:ident, $c_ty:ty, $var_ty:expr, $time:expr, |$m:ident, $v:ident| $get:expr) => {
        $(#[$doc])*
        ///
        /// # Safety
        /// See the module documentation.
        pub unsafe fn $name<M: Model>(
            c: sys3::fmi3Instance,
            vr: *const sys3::fmi3ValueReference,
            nvr: usize,
            value: *mut $c_ty,
            n_values: usize,
        ) -> sys3::fmi3Status {
            guarded::<M>(c, Call::GetVariable, |inst| {
                // SAFETY: the module contract: `vr` is NULL or has `nvr` readable elements.
                let vrs = unsafe { slice(vr, nvr, "valueReferences") }?;
                // SAFETY: the module contract: `value` is NULL or has `n_values` writable elements.
                let out = unsafe { slice_mut(value, n_values, "values") }?;
                refresh_outputs(inst)?;
                let vars = resolve(view(inst)?, vrs, $var_ty, n_values)?;
                read_all(inst, &vars, out, $time, |$m: &M, $v: &Variable| $get)
            })
        }
    };
}

getter3!(
    /// `fmi3GetFloat64`: arrays row-major; `time` is the FMU's time.
    get_float64, f64, VarType::Real, Some, |m, v| m.get_real(v.vr)
);
getter3!(
    /// `fmi3GetInt32`.
    get_int32, i32, VarType::Integer, |_| None, |m, v| m.get_integer(v.vr)
);
getter3!(
    /// `fmi3GetBoolean`.
    get_boolean, bool, VarType::Boolean, |_| None, |m, v| m.get_boolean(v.vr)
);

/// `fmi3GetString`: the returned pointers stay valid until the next `fmi3GetString`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_string<M: Model>(
    c: sys3::fmi3Instance,
    vr: *const sys3::fmi3ValueReference,
    nvr: usize,
    value: *mut sys3::fmi3String,
    n_values: usize,
) -> sys3::fmi3Status {
    guarded::<M>(c, Call::GetVariable, |inst| {
        // SAFETY: the module contract: `vr` is NULL or has `nvr` readable elements.
        let vrs = unsafe { slice(vr, nvr, "valueReferences") }?;
        // SAFETY: the module contract: `value` is NULL or has `n_values` writable elements.
        let out = unsafe { slice_mut(value, n_values, "values") }?;
        refresh_outputs(inst)?;
        let mut strings = vec![String::new(); n_values];
        let vars = resolve(view(inst)?, vrs, VarType::String, n_values)?;
        read_all(
            inst,
            &vars,
            &mut strings,
            |_| None,
            |m: &M, v: &Variable| m.get_string(v.vr),
        )?;
        inst.string_buffer = strings
            .into_iter()
            .map(|s| CString::new(s.replace('\0', "")).unwrap_or_default())
            .collect();
        for (slot, s) in out.iter_mut().zip(&inst.string_buffer) {
            *slot = s.as_ptr();
        }
        Ok(())
    })
}

/// The range check of an Int32 (FMI 2.0 Integer) value.
fn check_integer(var: &Variable, v: i32) -> Result<(), FmuError> {
    match var.kind {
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
    }
}

macro_rules! setter3 {
    ($(#[$doc:meta])* $name:ident, $c_ty:ty, $var_ty:expr, $check:expr, |$m:ident, $v:ident, $x:ident| $set:expr) => {
        $(#[$doc])*
        ///
        /// # Safety
        /// See the module documentation.
        pub unsafe fn $name<M: Model>(
            c: sys3::fmi3Instance,
            vr: *const sys3::fmi3ValueReference,
            nvr: usize,
            value: *const $c_ty,
            n_values: usize,
        ) -> sys3::fmi3Status {
            guarded::<M>(c, Call::SetVariable, |inst| {
                // SAFETY: the module contract: `vr` is NULL or has `nvr` readable elements.
                let vrs = unsafe { slice(vr, nvr, "valueReferences") }?;
                // SAFETY: the module contract: `value` is NULL or has `n_values` readable elements.
                let values = unsafe { slice(value, n_values, "values") }?;
                let vars: Vec<Variable3> = resolve(view(inst)?, vrs, $var_ty, n_values)?
                    .into_iter()
                    .cloned()
                    .collect();
                let vars: Vec<&Variable3> = vars.iter().collect();
                write_all(inst, &vars, values, $check, |$m: &mut M, $v: &Variable, $x| $set)
            })
        }
    };
}

setter3!(
    /// `fmi3SetFloat64`: NaN (and ±∞ unless the variable accepts it) is rejected.
    set_float64, f64, VarType::Real, check_real_value, |m, v, x| m.set_real(v.vr, x)
);
setter3!(
    /// `fmi3SetInt32`.
    set_int32, i32, VarType::Integer, check_integer, |m, v, x| m.set_integer(v.vr, x)
);
setter3!(
    /// `fmi3SetBoolean`.
    set_boolean, bool, VarType::Boolean, |_, _| Ok(()), |m, v, x| m.set_boolean(v.vr, x)
);

/// `fmi3SetString`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn set_string<M: Model>(
    c: sys3::fmi3Instance,
    vr: *const sys3::fmi3ValueReference,
    nvr: usize,
    value: *const sys3::fmi3String,
    n_values: usize,
) -> sys3::fmi3Status {
    guarded::<M>(c, Call::SetVariable, |inst| {
        // SAFETY: the module contract: `vr` is NULL or has `nvr` readable elements.
        let vrs = unsafe { slice(vr, nvr, "valueReferences") }?;
        // SAFETY: the module contract: `value` is NULL or has `n_values` readable elements.
        let ptrs = unsafe { slice(value, n_values, "values") }?;
        let mut strings = Vec::with_capacity(n_values);
        for (i, &p) in ptrs.iter().enumerate() {
            // SAFETY: the module contract: each value is NULL or a C string.
            strings.push(unsafe { c_str(p, &format!("values[{i}]")) }?.to_string());
        }
        let vars: Vec<Variable3> = resolve(view(inst)?, vrs, VarType::String, n_values)?
            .into_iter()
            .cloned()
            .collect();
        let vars: Vec<&Variable3> = vars.iter().collect();
        let indices: Vec<usize> = (0..n_values).collect();
        write_all(
            inst,
            &vars,
            &indices,
            |_, _| Ok(()),
            |m: &mut M, v: &Variable, i| m.set_string(v.vr, &strings[i]),
        )
    })
}

/// `fmi3Get/Set` of a type the FMU has no variable of (Float32, Int8 … UInt64, Binary,
/// Clock): no value reference can name one.
///
/// # Safety
/// See the module documentation.
pub unsafe fn no_variables_of_type<M: Model>(
    c: sys3::fmi3Instance,
    call: Call,
    ty: &'static str,
    vr: *const sys3::fmi3ValueReference,
    nvr: usize,
) -> sys3::fmi3Status {
    guarded::<M>(c, call, |_| {
        // SAFETY: the module contract: `vr` is NULL or has `nvr` readable elements.
        let vrs = unsafe { slice(vr, nvr, "valueReferences") }?;
        match vrs.first() {
            None => Ok(()),
            Some(vr) => Err(FmuError::error(format!(
                "there is no {ty} variable with value reference {vr} (the FMU has none of type {ty})"
            ))),
        }
    })
}

/// `fmi3DoStep`: FMI 2.0's step, with its out-arguments: never an event, never the end
/// of the simulation, never an early return; `lastSuccessfulTime` the FMU's time after
/// the call (unchanged when the step failed).
///
/// # Safety
/// See the module documentation.
#[allow(clippy::too_many_arguments)]
pub unsafe fn do_step<M: Model>(
    c: sys3::fmi3Instance,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> sys3::fmi3Status {
    guarded::<M>(c, Call::DoStep, |inst| {
        // SAFETY: the module contract: NULL or a valid out-pointer.
        let event = unsafe { out(event_handling_needed, "eventHandlingNeeded") }?;
        // SAFETY: the module contract: NULL or a valid out-pointer.
        let terminate = unsafe { out(terminate_simulation, "terminateSimulation") }?;
        // SAFETY: the module contract: NULL or a valid out-pointer.
        let early = unsafe { out(early_return, "earlyReturn") }?;
        // SAFETY: the module contract: NULL or a valid out-pointer.
        let last = unsafe { out(last_successful_time, "lastSuccessfulTime") }?;
        (*event, *terminate, *early) = (false, false, false);
        *last = inst.clock.now();
        let result = step(inst, current_communication_point, communication_step_size);
        *last = inst.clock.now();
        result
    })
}

/// `fmi3UpdateDiscreteStates`: no discrete states, no events, no time event ahead.
///
/// # Safety
/// See the module documentation.
pub unsafe fn update_discrete_states<M: ContinuousModel>(
    c: sys3::fmi3Instance,
    discrete_states_need_update: *mut bool,
    terminate_simulation: *mut bool,
    nominals_changed: *mut bool,
    values_changed: *mut bool,
    next_event_time_defined: *mut bool,
    next_event_time: *mut f64,
) -> sys3::fmi3Status {
    me_call::<M>(c, Call::NewDiscreteStates, |_| {
        for (ptr, what) in [
            (discrete_states_need_update, "discreteStatesNeedUpdate"),
            (terminate_simulation, "terminateSimulation"),
            (nominals_changed, "nominalsOfContinuousStatesChanged"),
            (values_changed, "valuesOfContinuousStatesChanged"),
            (next_event_time_defined, "nextEventTimeDefined"),
        ] {
            // SAFETY: the module contract: NULL or a valid out-pointer.
            *unsafe { out(ptr, what) }? = false;
        }
        // SAFETY: the module contract: NULL or a valid out-pointer.
        *unsafe { out(next_event_time, "nextEventTime") }? = 0.0;
        Ok(())
    })
}

/// `fmi3CompletedIntegratorStep`: never asks for an event or the end of the simulation.
///
/// # Safety
/// See the module documentation.
pub unsafe fn completed_integrator_step<M: ContinuousModel>(
    c: sys3::fmi3Instance,
    _no_set_fmu_state_prior: bool,
    enter_event_mode: *mut bool,
    terminate_simulation: *mut bool,
) -> sys3::fmi3Status {
    me_call::<M>(c, Call::CompletedIntegratorStep, |_| {
        // SAFETY: the module contract: NULL or a valid out-pointer.
        *unsafe { out(enter_event_mode, "enterEventMode") }? = false;
        // SAFETY: the module contract: NULL or a valid out-pointer.
        *unsafe { out(terminate_simulation, "terminateSimulation") }? = false;
        Ok(())
    })
}

/// `fmi3GetNumberOfContinuousStates` (`states == true`) and
/// `fmi3GetNumberOfEventIndicators` (none: the models here have no events).
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_number_of<M: ContinuousModel>(
    c: sys3::fmi3Instance,
    states: bool,
    n: *mut usize,
) -> sys3::fmi3Status {
    me_call::<M>(c, Call::GetNominalsOfContinuousStates, |inst| {
        // SAFETY: the module contract: NULL or a valid out-pointer.
        let slot = unsafe {
            out(
                n,
                if states {
                    "nContinuousStates"
                } else {
                    "nEventIndicators"
                },
            )
        }?;
        *slot = if states {
            inst.context.info.continuous_states().len()
        } else {
            0
        };
        Ok(())
    })
}

/// An FMI 3.0 function this FMU does not provide (its capability flags say so): the
/// call fails with a message naming it, and the instance is unaffected.
pub fn unsupported<M: Model>(
    c: sys3::fmi3Instance,
    function: &'static str,
    why: &'static str,
) -> sys3::fmi3Status {
    with_instance::<M, _>(c, |inst| {
        inst.logger.begin_call();
        inst.logger.error(
            Status::Error,
            &format!("{function} is not supported: {why}"),
        );
    });
    ERROR
}

/// `fmi3GetVersion`.
pub fn get_version() -> *const c_char {
    c"3.0".as_ptr()
}
