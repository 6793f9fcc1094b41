//! One co-simulation instance: its instantiation with the collecting logger, its call
//! sequence, checked calls, log and call trace.

use crate::callbacks::{
    sink_text, twolink_fmi_import_calloc, twolink_fmi_import_free, twolink_fmi_import_logger,
    LogMessage, LogSink,
};
use crate::error::{ImportError, Status};
use crate::fmu::Fmu;
use crate::functions::Functions;
use crate::model_description::{Causality, ModelDescription, ScalarVariable, VarType};
use crate::value::Value;
use fmi_sys::fmi2 as sys;
use std::ffi::{c_void, CString};

impl Fmu {
    /// Instantiate the FMU as `name` and initialise it at its defaults (nothing set,
    /// start time 0), then free it: the first thing any master does. The error carries
    /// the FMU's log (a controller that cannot be designed at its defaults says why).
    pub fn initialise_at_defaults(&self, name: &str) -> Result<(), ImportError> {
        let mut instance = self.instantiate(name, true)?;
        instance.enter_initialization(0.0, None, None)?;
        instance.exit_initialization()
    }

    /// `fmi2Instantiate` as co-simulation, with a logger that collects every message
    /// into the instance (see [`Instance::log`]). `logging_on` is passed through.
    pub fn instantiate(&self, name: &str, logging_on: bool) -> Result<Instance, ImportError> {
        let sink = Box::new(LogSink::default());
        let callbacks = Box::new(sys::fmi2CallbackFunctions {
            logger: Some(twolink_fmi_import_logger),
            allocateMemory: Some(twolink_fmi_import_calloc),
            freeMemory: Some(twolink_fmi_import_free),
            stepFinished: None,
            componentEnvironment: &*sink as *const LogSink as *mut c_void,
        });
        let nul = |what: &str| ImportError::NulInString {
            instance: name.to_string(),
            name: what.to_string(),
        };
        let c_name = CString::new(name).map_err(|_| nul("instanceName"))?;
        let c_guid =
            CString::new(self.shared.description.guid.as_str()).map_err(|_| nul("guid"))?;
        let c_res =
            CString::new(self.shared.resource_uri.as_str()).map_err(|_| nul("resources"))?;
        // SAFETY: all strings are NUL-terminated and live across the call; the callback
        // struct and the sink are boxed and owned by the returned Instance.
        let component = unsafe {
            (self.shared.functions.instantiate)(
                c_name.as_ptr(),
                sys::fmi2Type_fmi2CoSimulation,
                c_guid.as_ptr(),
                c_res.as_ptr(),
                &*callbacks,
                0,
                i32::from(logging_on),
            )
        };
        if component.is_null() {
            let mut log = sink_text(&sink);
            if let Some(modules_from) = self.shared.python {
                log.push('\n');
                log.push_str(&crate::python_runtime::missing_module_hint(modules_from));
            }
            return Err(ImportError::Instantiate {
                instance: name.to_string(),
                log,
            });
        }
        Ok(Instance::instantiated(
            name,
            self.clone(),
            component,
            callbacks,
            sink,
        ))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Instantiated,
    Initialization,
    Stepping,
    Terminated,
    /// After fmi2Error/fmi2Discard: only fmi2FreeInstance is called.
    Failed,
    /// After fmi2Fatal the standard allows no further call, not even fmi2FreeInstance.
    Fatal,
}

/// One co-simulation instance. Dropping it terminates (when stepping) and frees it.
pub struct Instance {
    name: String,
    fmu: Fmu,
    component: sys::fmi2Component,
    state: State,
    _callbacks: Box<sys::fmi2CallbackFunctions>,
    sink: Box<LogSink>,
    /// The FMI calls made while tracing is on (see [`Instance::trace_calls`]).
    trace: Option<Vec<FmiCall>>,
}

/// One traced FMI call: which function, its arguments besides the component, and the
/// status it returned. Displays as `fmi2DoStep(…) -> fmi2OK`.
#[derive(Debug, Clone, PartialEq)]
pub struct FmiCall {
    pub function: &'static str,
    pub arguments: String,
    pub status: Status,
}

impl std::fmt::Display for FmiCall {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}({}) -> {}",
            self.function, self.arguments, self.status
        )
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        let f = &self.fmu.shared.functions;
        match self.state {
            State::Fatal => return,
            State::Stepping => {
                // SAFETY: component came from fmi2Instantiate of this library, not freed.
                unsafe { (f.terminate)(self.component) };
            }
            _ => {}
        }
        // SAFETY: component came from fmi2Instantiate of this library and is freed once.
        unsafe { (f.free_instance)(self.component) };
    }
}

impl Instance {
    /// A component `fmi2Instantiate` returned, with the callbacks and sink it was given
    /// (owned here: the FMU holds their addresses until the instance is freed).
    fn instantiated(
        name: &str,
        fmu: Fmu,
        component: sys::fmi2Component,
        callbacks: Box<sys::fmi2CallbackFunctions>,
        sink: Box<LogSink>,
    ) -> Self {
        Instance {
            name: name.to_string(),
            fmu,
            component,
            state: State::Instantiated,
            _callbacks: callbacks,
            sink,
            trace: None,
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn model_description(&self) -> &ModelDescription {
        &self.fmu.shared.description
    }

    /// Every message the FMU logged so far.
    pub fn log(&self) -> Vec<LogMessage> {
        match self.sink.messages.lock() {
            Ok(m) => m.messages(),
            Err(poisoned) => poisoned.into_inner().messages(),
        }
    }

    /// The log as text, one `[status] [category] message` line per message.
    pub fn log_text(&self) -> String {
        sink_text(&self.sink)
    }

    /// Look up a variable by name.
    pub fn variable(&self, name: &str) -> Result<&ScalarVariable, ImportError> {
        self.model_description()
            .variable(name)
            .ok_or_else(|| ImportError::UnknownVariable {
                instance: self.name.clone(),
                name: name.to_string(),
            })
    }

    /// Record every FMI call from now on (`true`) with its arguments and status, like
    /// fmpy's `logFMICalls`; `false` stops and discards the record.
    pub fn trace_calls(&mut self, on: bool) {
        self.trace = on.then(Vec::new);
    }

    /// The FMI calls made since [`Self::trace_calls`] was turned on, in order.
    pub fn traced_calls(&self) -> &[FmiCall] {
        self.trace.as_deref().unwrap_or(&[])
    }

    /// Every FMI call on a live instance goes through here: `raw` makes the call with
    /// the function table and the component, and the call is recorded when tracing is
    /// on (`arguments` is formatted only then).
    fn traced(
        &mut self,
        function: &'static str,
        arguments: impl FnOnce() -> String,
        raw: impl FnOnce(&Functions, sys::fmi2Component) -> sys::fmi2Status,
    ) -> Status {
        let fmu = self.fmu.clone();
        let status = Status::from_raw(raw(&fmu.shared.functions, self.component));
        if let Some(trace) = &mut self.trace {
            trace.push(FmiCall {
                function,
                arguments: arguments(),
                status,
            });
        }
        status
    }

    /// [`Self::traced`], then the status checked: anything but OK/Warning is an error.
    fn call(
        &mut self,
        function: &'static str,
        time: Option<f64>,
        arguments: impl FnOnce() -> String,
        raw: impl FnOnce(&Functions, sys::fmi2Component) -> sys::fmi2Status,
    ) -> Result<(), ImportError> {
        let status = self.traced(function, arguments, raw);
        self.check(function, status, time)
    }

    fn check(
        &mut self,
        function: &'static str,
        status: Status,
        time: Option<f64>,
    ) -> Result<(), ImportError> {
        match status {
            Status::Ok | Status::Warning => Ok(()),
            status => {
                self.state = if status == Status::Fatal {
                    State::Fatal
                } else {
                    State::Failed
                };
                Err(ImportError::Call {
                    instance: self.name.clone(),
                    function,
                    status,
                    time,
                    log: self.log_text(),
                })
            }
        }
    }

    /// A batch call needs one value per value reference; the FMU would read or write
    /// past the shorter buffer otherwise.
    fn check_lengths(
        &self,
        function: &'static str,
        references: usize,
        values: usize,
    ) -> Result<(), ImportError> {
        if references == values {
            Ok(())
        } else {
            Err(ImportError::BufferLength {
                instance: self.name.clone(),
                function,
                references,
                values,
            })
        }
    }

    fn ensure_usable(&self, function: &'static str) -> Result<(), ImportError> {
        match self.state {
            State::Failed | State::Fatal | State::Terminated => Err(ImportError::Call {
                instance: self.name.clone(),
                function,
                status: Status::Error,
                time: None,
                log: format!(
                    "(not called: the instance is {}) {}",
                    if self.state == State::Terminated {
                        "terminated"
                    } else {
                        "in an error state"
                    },
                    self.log_text()
                ),
            }),
            _ => Ok(()),
        }
    }

    /// Set a parameter, start value or input by name, with its declared type.
    pub fn set(&mut self, name: &str, value: &Value) -> Result<(), ImportError> {
        let var = self.variable(name)?.clone();
        let type_ok = matches!(
            (var.var_type, value),
            (VarType::Real, Value::Real(_))
                | (VarType::Integer | VarType::Enumeration, Value::Integer(_))
                | (VarType::Boolean, Value::Boolean(_))
                | (VarType::String, Value::String(_))
        );
        if !type_ok {
            return Err(ImportError::TypeMismatch {
                instance: self.name.clone(),
                name: name.to_string(),
                found: var.var_type.as_str(),
                expected: format!("a {} value was given", value.type_name()),
            });
        }
        if matches!(
            var.causality,
            Causality::Output | Causality::CalculatedParameter | Causality::Independent
        ) {
            return Err(ImportError::Causality {
                instance: self.name.clone(),
                name: name.to_string(),
                found: var.causality.as_str(),
                wanted: "only parameters, inputs and start values can be set",
            });
        }
        self.ensure_usable("fmi2Set*")?;
        let vr = [var.value_reference];
        let arguments = || format!("vr=[{}], value=[{value:?}]", vr[0]);
        match value {
            Value::Real(v) => self.call("fmi2SetReal", None, arguments, |f, c| {
                // SAFETY: one value reference and one value of the declared type.
                unsafe { (f.set_real)(c, vr.as_ptr(), 1, v) }
            }),
            Value::Integer(v) => self.call("fmi2SetInteger", None, arguments, |f, c| {
                // SAFETY: one value reference and one value of the declared type.
                unsafe { (f.set_integer)(c, vr.as_ptr(), 1, v) }
            }),
            Value::Boolean(v) => {
                let b = sys::fmi2Boolean::from(*v);
                self.call("fmi2SetBoolean", None, arguments, |f, c| {
                    // SAFETY: one value reference and one value of the declared type.
                    unsafe { (f.set_boolean)(c, vr.as_ptr(), 1, &b) }
                })
            }
            Value::String(s) => {
                let text = CString::new(s.as_str()).map_err(|_| ImportError::NulInString {
                    instance: self.name.clone(),
                    name: name.to_string(),
                })?;
                let p = text.as_ptr();
                self.call("fmi2SetString", None, arguments, |f, c| {
                    // SAFETY: one value reference and one NUL-terminated string that
                    // outlives the call.
                    unsafe { (f.set_string)(c, vr.as_ptr(), 1, &p) }
                })
            }
        }
    }

    /// Set a variable from text, parsed as the variable's declared type (Real: any f64
    /// literal; Integer/Enumeration: i32; Boolean: `true`/`false`/`1`/`0`; String: as is).
    pub fn set_from_str(&mut self, name: &str, text: &str) -> Result<(), ImportError> {
        let var = self.variable(name)?;
        let value = Value::parse_for(var, text).map_err(|reason| ImportError::BadValue {
            instance: self.name.clone(),
            name: name.to_string(),
            value: text.to_string(),
            reason,
        })?;
        self.set(name, &value)
    }

    /// Shorthand for `set(name, &Value::Real(value))`.
    pub fn set_real(&mut self, name: &str, value: f64) -> Result<(), ImportError> {
        self.set(name, &Value::Real(value))
    }

    /// Read one Real variable by name.
    pub fn get_real(&mut self, name: &str) -> Result<f64, ImportError> {
        let var = self.variable(name)?;
        if var.var_type != VarType::Real {
            return Err(ImportError::TypeMismatch {
                instance: self.name.clone(),
                name: name.to_string(),
                found: var.var_type.as_str(),
                expected: "only a Real variable can be read as a number here".into(),
            });
        }
        let vr = [var.value_reference];
        let mut out = [0.0];
        self.get_reals(&vr, &mut out)?;
        Ok(out[0])
    }

    /// Read one Integer (or Enumeration) variable by name.
    pub fn get_integer(&mut self, name: &str) -> Result<i32, ImportError> {
        let var = self.variable(name)?;
        if !matches!(var.var_type, VarType::Integer | VarType::Enumeration) {
            return Err(ImportError::TypeMismatch {
                instance: self.name.clone(),
                name: name.to_string(),
                found: var.var_type.as_str(),
                expected: "only an Integer or Enumeration variable can be read here".into(),
            });
        }
        let vr = [var.value_reference];
        let mut out = [0];
        self.ensure_usable("fmi2GetInteger")?;
        self.call(
            "fmi2GetInteger",
            None,
            || format!("vr={vr:?}"),
            |f, c| {
                // SAFETY: buffers of matching length.
                unsafe { (f.get_integer)(c, vr.as_ptr(), 1, out.as_mut_ptr()) }
            },
        )?;
        Ok(out[0])
    }

    /// `fmi2GetReal` on a batch of value references (`out.len() == vrs.len()`).
    pub fn get_reals(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), ImportError> {
        self.check_lengths("fmi2GetReal", vrs.len(), out.len())?;
        if vrs.is_empty() {
            return Ok(());
        }
        self.ensure_usable("fmi2GetReal")?;
        self.call(
            "fmi2GetReal",
            None,
            || format!("vr={vrs:?}"),
            |f, c| {
                // SAFETY: buffers of matching length.
                unsafe { (f.get_real)(c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()) }
            },
        )
    }

    /// `fmi2SetReal` on a batch of value references (`values.len() == vrs.len()`).
    pub fn set_reals(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), ImportError> {
        self.check_lengths("fmi2SetReal", vrs.len(), values.len())?;
        if vrs.is_empty() {
            return Ok(());
        }
        self.ensure_usable("fmi2SetReal")?;
        self.call(
            "fmi2SetReal",
            None,
            || format!("vr={vrs:?}, value={values:?}"),
            |f, c| {
                // SAFETY: buffers of matching length.
                unsafe { (f.set_real)(c, vrs.as_ptr(), vrs.len(), values.as_ptr()) }
            },
        )
    }

    /// `fmi2SetupExperiment` + `fmi2EnterInitializationMode`.
    pub fn enter_initialization(
        &mut self,
        start_time: f64,
        stop_time: Option<f64>,
        tolerance: Option<f64>,
    ) -> Result<(), ImportError> {
        self.ensure_usable("fmi2SetupExperiment")?;
        self.call(
            "fmi2SetupExperiment",
            Some(start_time),
            || format!("tolerance={tolerance:?}, startTime={start_time:?}, stopTime={stop_time:?}"),
            |f, c| {
                // SAFETY: a live component and plain values.
                unsafe {
                    (f.setup_experiment)(
                        c,
                        i32::from(tolerance.is_some()),
                        tolerance.unwrap_or(0.0),
                        start_time,
                        i32::from(stop_time.is_some()),
                        stop_time.unwrap_or(0.0),
                    )
                }
            },
        )?;
        self.call(
            "fmi2EnterInitializationMode",
            Some(start_time),
            String::new,
            |f, c| {
                // SAFETY: a live component.
                unsafe { (f.enter_initialization_mode)(c) }
            },
        )?;
        self.state = State::Initialization;
        Ok(())
    }

    /// `fmi2ExitInitializationMode`.
    pub fn exit_initialization(&mut self) -> Result<(), ImportError> {
        self.ensure_usable("fmi2ExitInitializationMode")?;
        self.call("fmi2ExitInitializationMode", None, String::new, |f, c| {
            // SAFETY: a live component.
            unsafe { (f.exit_initialization_mode)(c) }
        })?;
        self.state = State::Stepping;
        Ok(())
    }

    /// `fmi2DoStep(t, h, noSetFMUStatePriorToCurrentPoint = true)`.
    ///
    /// `fmi2Discard` (the FMU could not complete the step) becomes
    /// [`ImportError::Discard`] with the FMU's last successful time when it reports one;
    /// `fmi2Error`/`fmi2Fatal`/`fmi2Pending` (asynchronous steps are not used by this
    /// master) become [`ImportError::Call`]. Both carry the FMU's log.
    pub fn do_step(&mut self, time: f64, step: f64) -> Result<(), ImportError> {
        self.ensure_usable("fmi2DoStep")?;
        let status = self.traced(
            "fmi2DoStep",
            || format!("currentCommunicationPoint={time:?}, communicationStepSize={step:?}, noSetFMUStatePriorToCurrentPoint=1"),
            |f, c| {
                // SAFETY: a live component and plain values.
                unsafe { (f.do_step)(c, time, step, 1) }
            },
        );
        match status {
            Status::Ok | Status::Warning => Ok(()),
            Status::Discard => {
                let mut last = None;
                if let Some(get_real_status) = self.fmu.shared.functions.get_real_status {
                    let mut t = f64::NAN;
                    let s = self.traced(
                        "fmi2GetRealStatus",
                        || "s=fmi2LastSuccessfulTime".to_string(),
                        |_, c| {
                            // SAFETY: a live component and one output value.
                            unsafe {
                                get_real_status(
                                    c,
                                    sys::fmi2StatusKind_fmi2LastSuccessfulTime,
                                    &mut t,
                                )
                            }
                        },
                    );
                    if s == Status::Ok && t.is_finite() {
                        last = Some(t);
                    }
                }
                self.state = State::Failed;
                Err(ImportError::Discard {
                    instance: self.name.clone(),
                    time,
                    step,
                    last_successful_time: last,
                    log: self.log_text(),
                })
            }
            _ => self.check("fmi2DoStep", status, Some(time)),
        }
    }

    /// `fmi2Terminate` (the instance is freed on drop).
    pub fn terminate(&mut self) -> Result<(), ImportError> {
        if self.state != State::Stepping {
            return Ok(());
        }
        self.call("fmi2Terminate", None, String::new, |f, c| {
            // SAFETY: a live component.
            unsafe { (f.terminate)(c) }
        })?;
        self.state = State::Terminated;
        Ok(())
    }
}
