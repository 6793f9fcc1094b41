//! FMI 2.0 Model Exchange for models with continuous-time states, in the same binary as
//! Co-Simulation (as the Modelica Reference FMUs do). A model opts in by declaring its
//! state derivatives in the table (`.derivative_of("q1")`), implementing
//! [`ContinuousModel`] and exporting with `export_fmi2!(M, model_exchange)`; a
//! Co-Simulation-only model (the MPC) has none of this.
//!
//! The glue reads the states and their derivatives through the table's accessors (the
//! state vector is the table's states in the order of their derivatives, see
//! [`crate::ModelInfo::continuous_states`]); a model only says how to take a new state
//! vector. The models here have no events: `fmi2NewDiscreteStates` and
//! `fmi2CompletedIntegratorStep` report none, and there are no event indicators.
//!
//! Every function goes through the same guard as the rest of the API (registry of live
//! instances, call-sequence state machine, `catch_unwind`), and refuses a
//! Co-Simulation instance.
//!
//! # Safety
//! As in [`crate::api`]: pointers other than the instance come from the host, are
//! checked for NULL and must otherwise be valid for the sizes the standard specifies.

use crate::guard::{guarded, out, slice, slice_mut};
use crate::instance::{Clock, Instance, Interface};
use crate::state::{Call, FmiState};
use crate::{sys, FmuError, Model, ModelInfo};

/// A model whose state the importer may integrate (Model Exchange).
pub trait ContinuousModel: Model {
    /// Take the state vector `x` (in the order of
    /// [`crate::ModelInfo::continuous_states`]; its length and finiteness already
    /// checked). Afterwards the table's state variables read back `x`.
    fn set_continuous_states(&mut self, x: &[f64]) -> Result<(), FmuError>;
}

/// Refuse a Model Exchange call on a Co-Simulation instance.
fn require_model_exchange<M: Model>(inst: &Instance<M>, call: Call) -> Result<(), FmuError> {
    match inst.interface {
        Interface::ModelExchange => Ok(()),
        Interface::CoSimulation => Err(FmuError::error(format!(
            "{} is a Model Exchange function, but this instance was created for Co-Simulation",
            call.c_name_in(inst.standard)
        ))),
    }
}

/// The state vector's length, checked against what the host passed.
fn check_length(info: &ModelInfo, n: usize, what: &str) -> Result<usize, FmuError> {
    let expected = info.continuous_states().len();
    if n == expected {
        Ok(expected)
    } else {
        Err(FmuError::error(format!(
            "{what} has {n} elements, but the FMU has {expected} continuous states"
        )))
    }
}

/// Read the states (`derivatives == false`) or their derivatives into `values`.
fn read_states<M: Model>(
    inst: &Instance<M>,
    values: &mut [f64],
    derivatives: bool,
) -> Result<(), FmuError> {
    for ((state, derivative), slot) in inst
        .context
        .info
        .continuous_states()
        .into_iter()
        .zip(values)
    {
        let var = if derivatives { derivative } else { state };
        let value = inst.model.get_real(var.vr).ok_or_else(|| {
            FmuError::error(format!(
                "`{}` (vr {}) has no accessor in the model (a bug, please report it)",
                var.name, var.vr
            ))
        })?;
        if !value.is_finite() {
            return Err(FmuError::error(format!(
                "`{}` (vr {}) is {value} at t = {}",
                var.name,
                var.vr,
                inst.clock.now()
            )));
        }
        *slot = value;
    }
    Ok(())
}

/// A Model Exchange call: the guard, then the interface check, then `f`.
pub(crate) fn me_call<M: ContinuousModel>(
    c: sys::fmi2Component,
    call: Call,
    f: impl FnOnce(&mut Instance<M>) -> Result<(), FmuError>,
) -> sys::fmi2Status {
    guarded::<M>(c, call, |inst| {
        require_model_exchange(inst, call)?;
        f(inst)
    })
}

/// `fmi2EnterEventMode`.
pub fn enter_event_mode<M: ContinuousModel>(c: sys::fmi2Component) -> sys::fmi2Status {
    me_call::<M>(c, Call::EnterEventMode, |inst| {
        inst.state = FmiState::EventMode;
        Ok(())
    })
}

/// `fmi2NewDiscreteStates`: no discrete states, no events, no time event ahead.
///
/// # Safety
/// See the module documentation.
pub unsafe fn new_discrete_states<M: ContinuousModel>(
    c: sys::fmi2Component,
    event_info: *mut sys::fmi2EventInfo,
) -> sys::fmi2Status {
    me_call::<M>(c, Call::NewDiscreteStates, |_| {
        // SAFETY: the module contract: `event_info` is NULL or a valid out-pointer.
        let info = unsafe { out(event_info, "fmi2eventInfo") }?;
        *info = sys::fmi2EventInfo {
            newDiscreteStatesNeeded: 0,
            terminateSimulation: 0,
            nominalsOfContinuousStatesChanged: 0,
            valuesOfContinuousStatesChanged: 0,
            nextEventTimeDefined: 0,
            nextEventTime: 0.0,
        };
        Ok(())
    })
}

/// `fmi2EnterContinuousTimeMode`.
pub fn enter_continuous_time_mode<M: ContinuousModel>(c: sys::fmi2Component) -> sys::fmi2Status {
    me_call::<M>(c, Call::EnterContinuousTimeMode, |inst| {
        inst.state = FmiState::ContinuousTimeMode;
        Ok(())
    })
}

/// `fmi2CompletedIntegratorStep`: never asks for an event or the end of the simulation.
///
/// # Safety
/// See the module documentation.
pub unsafe fn completed_integrator_step<M: ContinuousModel>(
    c: sys::fmi2Component,
    _no_set_fmu_state_prior: sys::fmi2Boolean,
    enter_event_mode: *mut sys::fmi2Boolean,
    terminate_simulation: *mut sys::fmi2Boolean,
) -> sys::fmi2Status {
    me_call::<M>(c, Call::CompletedIntegratorStep, |_| {
        // SAFETY: the module contract: NULL or a valid out-pointer.
        *unsafe { out(enter_event_mode, "enterEventMode") }? = 0;
        // SAFETY: the module contract: NULL or a valid out-pointer.
        *unsafe { out(terminate_simulation, "terminateSimulation") }? = 0;
        Ok(())
    })
}

/// `fmi2SetTime`: the time the next derivatives are evaluated at.
pub fn set_time<M: ContinuousModel>(c: sys::fmi2Component, time: sys::fmi2Real) -> sys::fmi2Status {
    me_call::<M>(c, Call::SetTime, |inst| {
        if !time.is_finite() {
            return Err(FmuError::error(format!("time = {time} must be finite")));
        }
        inst.clock = Clock::starting_at(time);
        Ok(())
    })
}

/// `fmi2SetContinuousStates`: every value finite, the whole vector checked before any
/// is applied.
///
/// # Safety
/// See the module documentation.
pub unsafe fn set_continuous_states<M: ContinuousModel>(
    c: sys::fmi2Component,
    x: *const sys::fmi2Real,
    nx: usize,
) -> sys::fmi2Status {
    me_call::<M>(c, Call::SetContinuousStates, |inst| {
        check_length(inst.context.info, nx, "x")?;
        // SAFETY: the module contract: `x` is NULL or has `nx` readable elements.
        let values = unsafe { slice(x, nx, "x") }?;
        let states = inst.context.info.continuous_states();
        if let Some(((state, _), v)) = states.iter().zip(values).find(|(_, v)| !v.is_finite()) {
            return Err(FmuError::error(format!(
                "state `{}` (vr {}) was set to {v}; it must be a finite number",
                state.name, state.vr
            )));
        }
        inst.model.set_continuous_states(values)
    })
}

/// `fmi2GetDerivatives`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_derivatives<M: ContinuousModel>(
    c: sys::fmi2Component,
    derivatives: *mut sys::fmi2Real,
    nx: usize,
) -> sys::fmi2Status {
    me_call::<M>(c, Call::GetDerivatives, |inst| {
        check_length(inst.context.info, nx, "derivatives")?;
        // SAFETY: the module contract: `derivatives` is NULL or has `nx` writable elements.
        let values = unsafe { slice_mut(derivatives, nx, "derivatives") }?;
        read_states(inst, values, true)
    })
}

/// `fmi2GetContinuousStates`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_continuous_states<M: ContinuousModel>(
    c: sys::fmi2Component,
    x: *mut sys::fmi2Real,
    nx: usize,
) -> sys::fmi2Status {
    me_call::<M>(c, Call::GetContinuousStates, |inst| {
        check_length(inst.context.info, nx, "x")?;
        // SAFETY: the module contract: `x` is NULL or has `nx` writable elements.
        let values = unsafe { slice_mut(x, nx, "x") }?;
        read_states(inst, values, false)
    })
}

/// `fmi2GetNominalsOfContinuousStates`: 1 for every state (no `nominal` is declared).
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_nominals_of_continuous_states<M: ContinuousModel>(
    c: sys::fmi2Component,
    x_nominal: *mut sys::fmi2Real,
    nx: usize,
) -> sys::fmi2Status {
    me_call::<M>(c, Call::GetNominalsOfContinuousStates, |inst| {
        check_length(inst.context.info, nx, "x_nominal")?;
        // SAFETY: the module contract: `x_nominal` is NULL or has `nx` writable elements.
        let values = unsafe { slice_mut(x_nominal, nx, "x_nominal") }?;
        values.fill(1.0);
        Ok(())
    })
}

/// `fmi2GetEventIndicators`: the models here have none (`numberOfEventIndicators="0"`).
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_event_indicators<M: ContinuousModel>(
    c: sys::fmi2Component,
    _indicators: *mut sys::fmi2Real,
    ni: usize,
) -> sys::fmi2Status {
    me_call::<M>(c, Call::GetEventIndicators, |_| {
        if ni == 0 {
            Ok(())
        } else {
            Err(FmuError::error(format!(
                "ni = {ni}, but the FMU has no event indicators"
            )))
        }
    })
}
