//! One co-simulation instance: its instantiation with the collecting logger, its call
//! sequence, checked calls, log and call trace, in FMI 2.0 or FMI 3.0 (the FMU's
//! description says which; the FMI 3.0 arrays' layout is [`fmi3`]'s).

mod fmi3;

use crate::callbacks::{
    sink_text, twolink_fmi3_log_message, twolink_fmi_import_calloc, twolink_fmi_import_free,
    twolink_fmi_import_logger, LogMessage, LogSink,
};
use crate::error::{ImportError, Status, StatusOf};
use crate::fmu::Fmu;
use crate::functions::Functions;
use crate::model_description::{
    Causality, FmiVersion, ModelDescription, ScalarRef, ScalarVariable, VarType,
};
use crate::value::Value;
use fmi3::{Layouts, Shadows};
use fmi_sys::fmi2 as sys;
use std::ffi::{c_void, CString};

/// The FMI 2.0 or FMI 3.0 name of a function, by the instance's version.
macro_rules! named {
    ($self:ident, $two:literal, $three:literal) => {
        match $self.fmu.shared.description.fmi {
            FmiVersion::Fmi2 => $two,
            FmiVersion::Fmi3 => $three,
        }
    };
}

impl Fmu {
    /// Instantiate the FMU as `name` and initialise it at its defaults (nothing set,
    /// start time 0), then free it: the first thing any master does. The error carries
    /// the FMU's log (a controller that cannot be designed at its defaults says why).
    pub fn initialise_at_defaults(&self, name: &str) -> Result<(), ImportError> {
        let mut instance = self.instantiate(name, true)?;
        instance.enter_initialization(0.0, None, None)?;
        instance.exit_initialization()
    }

    /// `fmi2Instantiate` as co-simulation, or `fmi3InstantiateCoSimulation` without
    /// event mode and without early return, with a logger that collects every message
    /// into the instance (see [`Instance::log`]). `logging_on` is passed through.
    pub fn instantiate(&self, name: &str, logging_on: bool) -> Result<Instance, ImportError> {
        let sink = Box::new(LogSink::default());
        let env = &*sink as *const LogSink as *mut c_void;
        let nul = |what: &str| ImportError::NulInString {
            instance: name.to_string(),
            name: what.to_string(),
        };
        let c_name = CString::new(name).map_err(|_| nul("instanceName"))?;
        let c_guid =
            CString::new(self.shared.description.guid.as_str()).map_err(|_| nul("guid"))?;
        let c_res =
            CString::new(self.shared.resource_location.as_str()).map_err(|_| nul("resources"))?;
        let (component, callbacks, function) = match &self.shared.functions {
            Functions::Fmi2(f) => {
                let callbacks = Box::new(sys::fmi2CallbackFunctions {
                    logger: Some(twolink_fmi_import_logger),
                    allocateMemory: Some(twolink_fmi_import_calloc),
                    freeMemory: Some(twolink_fmi_import_free),
                    stepFinished: None,
                    componentEnvironment: env,
                });
                // SAFETY: all strings are NUL-terminated and live across the call; the
                // callback struct and the sink are boxed and owned by the returned
                // Instance.
                let component = unsafe {
                    (f.instantiate)(
                        c_name.as_ptr(),
                        sys::fmi2Type_fmi2CoSimulation,
                        c_guid.as_ptr(),
                        c_res.as_ptr(),
                        &*callbacks,
                        0,
                        i32::from(logging_on),
                    )
                };
                (component, Some(callbacks), "fmi2Instantiate")
            }
            Functions::Fmi3(f) => {
                // SAFETY: all strings are NUL-terminated and live across the call; the
                // sink is boxed and owned by the returned Instance; no intermediate
                // variables are requested (NULL, 0) and no intermediate-update callback
                // is given (early return is not allowed).
                let component = unsafe {
                    (f.instantiate)(
                        c_name.as_ptr(),
                        c_guid.as_ptr(),
                        c_res.as_ptr(),
                        false,
                        logging_on,
                        false,
                        false,
                        std::ptr::null(),
                        0,
                        env,
                        Some(twolink_fmi3_log_message),
                        None,
                    )
                };
                (component, None, "fmi3InstantiateCoSimulation")
            }
        };
        if component.is_null() {
            let mut log = sink_text(&sink);
            if let Some(modules_from) = self.shared.python {
                log.push('\n');
                log.push_str(&crate::python_runtime::missing_module_hint(modules_from));
            }
            return Err(ImportError::Instantiate {
                instance: name.to_string(),
                function,
                log,
            });
        }
        Ok(Instance {
            name: name.to_string(),
            fmu: self.clone(),
            component,
            state: State::Instantiated,
            _callbacks: callbacks,
            sink,
            trace: None,
            shadows: Shadows::default(),
            layouts: Layouts::default(),
            scratch_vrs: Vec::new(),
            scratch_values: Vec::new(),
        })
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
    /// `fmi2Component` or `fmi3Instance` (both `void*`).
    component: sys::fmi2Component,
    state: State,
    /// FMI 2.0: the callbacks the FMU holds the address of until it is freed.
    _callbacks: Option<Box<sys::fmi2CallbackFunctions>>,
    sink: Box<LogSink>,
    /// The FMI calls made while tracing is on (see [`Instance::trace_calls`]).
    trace: Option<Vec<FmiCall>>,
    /// FMI 3.0: the values last set on each Float64 array set by element (an
    /// `fmi3SetFloat64` sets a whole array).
    shadows: Shadows,
    /// FMI 3.0: how each batch of scalars maps onto a call, built once per batch.
    layouts: Layouts,
    /// Reused buffers of the batch calls (no allocation per step).
    scratch_vrs: Vec<u32>,
    scratch_values: Vec<f64>,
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
            self.function,
            self.arguments,
            StatusOf(self.function, self.status)
        )
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if self.state == State::Fatal {
            return;
        }
        let stepping = self.state == State::Stepping;
        match &self.fmu.shared.functions {
            Functions::Fmi2(f) => {
                if stepping {
                    // SAFETY: component came from fmi2Instantiate of this library, not
                    // freed.
                    unsafe { (f.terminate)(self.component) };
                }
                // SAFETY: component came from fmi2Instantiate of this library and is
                // freed once.
                unsafe { (f.free_instance)(self.component) };
            }
            Functions::Fmi3(f) => {
                if stepping {
                    // SAFETY: the instance came from fmi3InstantiateCoSimulation of this
                    // library, not freed.
                    unsafe { (f.terminate)(self.component) };
                }
                // SAFETY: as above, freed once.
                unsafe { (f.free_instance)(self.component) };
            }
        }
    }
}

impl Instance {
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

    /// Look up a variable by name ([`ModelDescription::lookup`]'s errors).
    pub fn variable(&self, name: &str) -> Result<&ScalarVariable, ImportError> {
        self.model_description().lookup(&self.name, name)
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
        if var.element.is_some() && !matches!(value, Value::Real(_)) {
            return Err(ImportError::Inaccessible {
                instance: self.name.clone(),
                name: name.to_string(),
                reason: format!(
                    "this importer sets single elements of Float64 arrays only, not of {} \
                     arrays",
                    var.var_type.as_str()
                ),
            });
        }
        self.ensure_usable(named!(self, "fmi2Set*", "fmi3Set*"))?;
        let vr = [var.value_reference];
        let arguments = || format!("vr=[{}], value=[{value:?}]", vr[0]);
        let fmi = self.fmu.shared.description.fmi;
        match value {
            // One way of setting Reals, FMI 3.0 array elements included.
            Value::Real(v) => self.set_reals(&[var.scalar_ref()], &[*v]),
            Value::Integer(v) if fmi == FmiVersion::Fmi2 => {
                self.call("fmi2SetInteger", None, arguments, |f, c| match f {
                    // SAFETY: one value reference and one value of the declared type.
                    Functions::Fmi2(f) => unsafe { (f.set_integer)(c, vr.as_ptr(), 1, v) },
                    Functions::Fmi3(_) => unreachable!("version checked"),
                })
            }
            Value::Integer(v) if var.var_type == VarType::Integer => {
                self.call("fmi3SetInt32", None, arguments, |f, c| match f {
                    // SAFETY: one value reference and one Int32 value.
                    Functions::Fmi3(f) => unsafe { (f.set_int32)(c, vr.as_ptr(), 1, v, 1) },
                    Functions::Fmi2(_) => unreachable!("version checked"),
                })
            }
            Value::Integer(v) => {
                // FMI 3.0 enumerations are Int64.
                let wide = i64::from(*v);
                self.call("fmi3SetInt64", None, arguments, |f, c| match f {
                    // SAFETY: one value reference and one Int64 value.
                    Functions::Fmi3(f) => unsafe { (f.set_int64)(c, vr.as_ptr(), 1, &wide, 1) },
                    Functions::Fmi2(_) => unreachable!("version checked"),
                })
            }
            Value::Boolean(v) => self.call(
                named!(self, "fmi2SetBoolean", "fmi3SetBoolean"),
                None,
                arguments,
                |f, c| match f {
                    Functions::Fmi2(f) => {
                        let b = sys::fmi2Boolean::from(*v);
                        // SAFETY: one value reference and one value of the declared type.
                        unsafe { (f.set_boolean)(c, vr.as_ptr(), 1, &b) }
                    }
                    // SAFETY: one value reference and one Boolean value.
                    Functions::Fmi3(f) => unsafe { (f.set_boolean)(c, vr.as_ptr(), 1, v, 1) },
                },
            ),
            Value::String(s) => {
                let text = CString::new(s.as_str()).map_err(|_| ImportError::NulInString {
                    instance: self.name.clone(),
                    name: name.to_string(),
                })?;
                let p = text.as_ptr();
                self.call(
                    named!(self, "fmi2SetString", "fmi3SetString"),
                    None,
                    arguments,
                    |f, c| match f {
                        // SAFETY: one value reference and one NUL-terminated string that
                        // outlives the call.
                        Functions::Fmi2(f) => unsafe { (f.set_string)(c, vr.as_ptr(), 1, &p) },
                        // SAFETY: as above.
                        Functions::Fmi3(f) => unsafe { (f.set_string)(c, vr.as_ptr(), 1, &p, 1) },
                    },
                )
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
        let scalar = [var.scalar_ref()];
        let mut out = [0.0];
        self.get_reals(&scalar, &mut out)?;
        Ok(out[0])
    }

    /// Read one Integer (or Enumeration) variable by name.
    pub fn get_integer(&mut self, name: &str) -> Result<i32, ImportError> {
        let var = self.variable(name)?.clone();
        if !matches!(var.var_type, VarType::Integer | VarType::Enumeration) {
            return Err(ImportError::TypeMismatch {
                instance: self.name.clone(),
                name: name.to_string(),
                found: var.var_type.as_str(),
                expected: "only an Integer or Enumeration variable can be read here".into(),
            });
        }
        let vr = [var.value_reference];
        // An FMI 3.0 array is read whole and the element picked.
        let len = self
            .model_description()
            .array_of(&var)
            .map_or(1, |a| a.len());
        let index = var.element.map_or(0, |e| e.index);
        let function = match (self.fmu.shared.description.fmi, var.var_type) {
            (FmiVersion::Fmi2, _) => "fmi2GetInteger",
            (FmiVersion::Fmi3, VarType::Integer) => "fmi3GetInt32",
            (FmiVersion::Fmi3, _) => "fmi3GetInt64",
        };
        self.ensure_usable(function)?;
        let mut narrow = vec![0i32; len];
        let mut wide = vec![0i64; len];
        self.call(
            function,
            None,
            || format!("vr={vr:?}"),
            |f, c| match f {
                // SAFETY: one value reference and a buffer of one value.
                Functions::Fmi2(f) => unsafe {
                    (f.get_integer)(c, vr.as_ptr(), 1, narrow.as_mut_ptr())
                },
                Functions::Fmi3(f) if function == "fmi3GetInt32" => {
                    // SAFETY: one value reference and a buffer of all its elements.
                    unsafe { (f.get_int32)(c, vr.as_ptr(), 1, narrow.as_mut_ptr(), len) }
                }
                // SAFETY: as above, Int64.
                Functions::Fmi3(f) => unsafe {
                    (f.get_int64)(c, vr.as_ptr(), 1, wide.as_mut_ptr(), len)
                },
            },
        )?;
        if function != "fmi3GetInt64" {
            return Ok(narrow[index]);
        }
        i32::try_from(wide[index]).map_err(|_| ImportError::BadValue {
            instance: self.name.clone(),
            name: name.to_string(),
            value: wide[index].to_string(),
            reason: "the enumeration value does not fit in 32 bits".into(),
        })
    }

    /// `call` with the value references of `refs` in the instance's reusable buffer (no
    /// allocation per batch once it has grown).
    fn with_value_references<R: Copy + Into<ScalarRef>, T>(
        &mut self,
        refs: &[R],
        call: impl FnOnce(&mut Self, &[u32]) -> T,
    ) -> T {
        let mut vrs = std::mem::take(&mut self.scratch_vrs);
        vrs.clear();
        vrs.extend(refs.iter().map(|&r| r.into().value_reference));
        let result = call(self, &vrs);
        self.scratch_vrs = vrs;
        result
    }

    /// `fmi2GetReal` / `fmi3GetFloat64` on a batch of scalars (`out.len() ==
    /// refs.len()`); FMI 3.0 array elements are read in one call with their arrays.
    pub fn get_reals<R: Copy + Into<ScalarRef>>(
        &mut self,
        refs: &[R],
        out: &mut [f64],
    ) -> Result<(), ImportError> {
        let function = named!(self, "fmi2GetReal", "fmi3GetFloat64");
        self.check_lengths(function, refs.len(), out.len())?;
        if refs.is_empty() {
            return Ok(());
        }
        self.ensure_usable(function)?;
        match self.fmu.shared.description.fmi {
            FmiVersion::Fmi2 => self.with_value_references(refs, |this, vrs| {
                this.call(
                    function,
                    None,
                    || format!("vr={vrs:?}"),
                    |f, c| match f {
                        // SAFETY: buffers of matching length.
                        Functions::Fmi2(f) => unsafe {
                            (f.get_real)(c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr())
                        },
                        Functions::Fmi3(_) => unreachable!("version checked"),
                    },
                )
            }),
            FmiVersion::Fmi3 => {
                let fmu = self.fmu.clone();
                let mut layouts = std::mem::take(&mut self.layouts);
                let layout = layouts.of(&fmu.shared.description, refs.iter().map(|&r| r.into()));
                let vrs = layout.references();
                let mut values = std::mem::take(&mut self.scratch_values);
                values.clear();
                values.resize(layout.values(), 0.0);
                let result = self.call(
                    function,
                    None,
                    || format!("vr={vrs:?}"),
                    |f, c| match f {
                        // SAFETY: `values` holds every element of the arrays named.
                        Functions::Fmi3(f) => unsafe {
                            (f.get_float64)(
                                c,
                                vrs.as_ptr(),
                                vrs.len(),
                                values.as_mut_ptr(),
                                values.len(),
                            )
                        },
                        Functions::Fmi2(_) => unreachable!("version checked"),
                    },
                );
                if result.is_ok() {
                    layout.pick(&values, out);
                }
                self.scratch_values = values;
                self.layouts = layouts;
                result
            }
        }
    }

    /// `fmi2SetReal` / `fmi3SetFloat64` on a batch of scalars (`values.len() ==
    /// refs.len()`). An FMI 3.0 array is set whole: the elements not in the batch keep
    /// the values last set, or their start values.
    pub fn set_reals<R: Copy + Into<ScalarRef>>(
        &mut self,
        refs: &[R],
        values: &[f64],
    ) -> Result<(), ImportError> {
        let function = named!(self, "fmi2SetReal", "fmi3SetFloat64");
        self.check_lengths(function, refs.len(), values.len())?;
        if refs.is_empty() {
            return Ok(());
        }
        self.ensure_usable(function)?;
        match self.fmu.shared.description.fmi {
            FmiVersion::Fmi2 => self.with_value_references(refs, |this, vrs| {
                this.call(
                    function,
                    None,
                    || format!("vr={vrs:?}, value={values:?}"),
                    |f, c| match f {
                        // SAFETY: buffers of matching length.
                        Functions::Fmi2(f) => unsafe {
                            (f.set_real)(c, vrs.as_ptr(), vrs.len(), values.as_ptr())
                        },
                        Functions::Fmi3(_) => unreachable!("version checked"),
                    },
                )
            }),
            FmiVersion::Fmi3 => {
                let fmu = self.fmu.clone();
                let md = &fmu.shared.description;
                let mut layouts = std::mem::take(&mut self.layouts);
                let layout = layouts.of(md, refs.iter().map(|&r| r.into()));
                let mut all = std::mem::take(&mut self.scratch_values);
                let filled = self
                    .shadows
                    .fill(md, layout, refs.iter().map(|&r| r.into()), values, &mut all)
                    .map_err(|reason| ImportError::Inaccessible {
                        instance: self.name.clone(),
                        name: reason.0,
                        reason: reason.1,
                    });
                let vrs = layout.references();
                let result = match filled {
                    Err(e) => Err(e),
                    Ok(()) => self.call(
                        function,
                        None,
                        || format!("vr={vrs:?}, value={all:?}"),
                        |f, c| match f {
                            // SAFETY: `all` holds every element of the arrays named.
                            Functions::Fmi3(f) => unsafe {
                                (f.set_float64)(c, vrs.as_ptr(), vrs.len(), all.as_ptr(), all.len())
                            },
                            Functions::Fmi2(_) => unreachable!("version checked"),
                        },
                    ),
                };
                self.scratch_values = all;
                self.layouts = layouts;
                result
            }
        }
    }

    /// `fmi2SetupExperiment` + `fmi2EnterInitializationMode`, or
    /// `fmi3EnterInitializationMode` (which takes the experiment itself).
    pub fn enter_initialization(
        &mut self,
        start_time: f64,
        stop_time: Option<f64>,
        tolerance: Option<f64>,
    ) -> Result<(), ImportError> {
        let experiment =
            || format!("tolerance={tolerance:?}, startTime={start_time:?}, stopTime={stop_time:?}");
        match self.fmu.shared.description.fmi {
            FmiVersion::Fmi2 => {
                self.ensure_usable("fmi2SetupExperiment")?;
                self.call(
                    "fmi2SetupExperiment",
                    Some(start_time),
                    experiment,
                    |f, c| match f {
                        // SAFETY: a live component and plain values.
                        Functions::Fmi2(f) => unsafe {
                            (f.setup_experiment)(
                                c,
                                i32::from(tolerance.is_some()),
                                tolerance.unwrap_or(0.0),
                                start_time,
                                i32::from(stop_time.is_some()),
                                stop_time.unwrap_or(0.0),
                            )
                        },
                        Functions::Fmi3(_) => unreachable!("version checked"),
                    },
                )?;
                self.call(
                    "fmi2EnterInitializationMode",
                    Some(start_time),
                    String::new,
                    |f, c| match f {
                        // SAFETY: a live component.
                        Functions::Fmi2(f) => unsafe { (f.enter_initialization_mode)(c) },
                        Functions::Fmi3(_) => unreachable!("version checked"),
                    },
                )?;
            }
            FmiVersion::Fmi3 => {
                self.ensure_usable("fmi3EnterInitializationMode")?;
                self.call(
                    "fmi3EnterInitializationMode",
                    Some(start_time),
                    experiment,
                    |f, c| match f {
                        // SAFETY: a live instance and plain values.
                        Functions::Fmi3(f) => unsafe {
                            (f.enter_initialization_mode)(
                                c,
                                tolerance.is_some(),
                                tolerance.unwrap_or(0.0),
                                start_time,
                                stop_time.is_some(),
                                stop_time.unwrap_or(0.0),
                            )
                        },
                        Functions::Fmi2(_) => unreachable!("version checked"),
                    },
                )?;
            }
        }
        self.state = State::Initialization;
        Ok(())
    }

    /// `fmi2ExitInitializationMode` / `fmi3ExitInitializationMode`.
    pub fn exit_initialization(&mut self) -> Result<(), ImportError> {
        let function = named!(
            self,
            "fmi2ExitInitializationMode",
            "fmi3ExitInitializationMode"
        );
        self.ensure_usable(function)?;
        self.call(function, None, String::new, |f, c| match f {
            // SAFETY: a live component.
            Functions::Fmi2(f) => unsafe { (f.exit_initialization_mode)(c) },
            // SAFETY: a live instance.
            Functions::Fmi3(f) => unsafe { (f.exit_initialization_mode)(c) },
        })?;
        self.state = State::Stepping;
        Ok(())
    }

    /// `fmi2DoStep(t, h, noSetFMUStatePriorToCurrentPoint = true)`, or `fmi3DoStep`
    /// with the same arguments and its results checked.
    ///
    /// `Discard` (the FMU could not complete the step) becomes [`ImportError::Discard`]
    /// with the FMU's last successful time when it reports one; `Error`/`Fatal`/`Pending`
    /// (asynchronous steps are not used by this master) become [`ImportError::Call`].
    /// FMI 3.0: a step that asks to end the simulation (`terminateSimulation`) or that
    /// returned short of `t + h` (`earlyReturn`, which this importer does not allow at
    /// instantiation) becomes [`ImportError::StepEnded`]. All carry the FMU's log.
    pub fn do_step(&mut self, time: f64, step: f64) -> Result<(), ImportError> {
        match self.fmu.shared.description.fmi {
            FmiVersion::Fmi2 => self.do_step2(time, step),
            FmiVersion::Fmi3 => self.do_step3(time, step),
        }
    }

    fn do_step2(&mut self, time: f64, step: f64) -> Result<(), ImportError> {
        self.ensure_usable("fmi2DoStep")?;
        let status = self.traced(
            "fmi2DoStep",
            || format!("currentCommunicationPoint={time:?}, communicationStepSize={step:?}, noSetFMUStatePriorToCurrentPoint=1"),
            |f, c| match f {
                // SAFETY: a live component and plain values.
                Functions::Fmi2(f) => unsafe { (f.do_step)(c, time, step, 1) },
                Functions::Fmi3(_) => unreachable!("version checked"),
            },
        );
        match status {
            Status::Ok | Status::Warning => Ok(()),
            Status::Discard => {
                let mut last = None;
                let get_real_status = match &self.fmu.shared.functions {
                    Functions::Fmi2(f) => f.get_real_status,
                    Functions::Fmi3(_) => None,
                };
                if let Some(get_real_status) = get_real_status {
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
                    function: "fmi2DoStep",
                    time,
                    step,
                    last_successful_time: last,
                    log: self.log_text(),
                })
            }
            _ => self.check("fmi2DoStep", status, Some(time)),
        }
    }

    fn do_step3(&mut self, time: f64, step: f64) -> Result<(), ImportError> {
        self.ensure_usable("fmi3DoStep")?;
        let mut event_handling_needed = false;
        let mut terminate = false;
        let mut early_return = false;
        let mut last = f64::NAN;
        let status = self.traced(
            "fmi3DoStep",
            || format!("currentCommunicationPoint={time:?}, communicationStepSize={step:?}, noSetFMUStatePriorToCurrentPoint=true"),
            |f, c| match f {
                // SAFETY: a live instance, plain values and four out-arguments that
                // outlive the call.
                Functions::Fmi3(f) => unsafe {
                    (f.do_step)(
                        c,
                        time,
                        step,
                        true,
                        &mut event_handling_needed,
                        &mut terminate,
                        &mut early_return,
                        &mut last,
                    )
                },
                Functions::Fmi2(_) => unreachable!("version checked"),
            },
        );
        // Without event mode (instantiated with eventModeUsed = false) the FMU handles
        // its events inside the step; eventHandlingNeeded has no meaning then.
        let _ = event_handling_needed;
        let last_successful_time = last.is_finite().then_some(last);
        match status {
            Status::Ok | Status::Warning => {
                let ended = if terminate {
                    Some("requested the end of the simulation (terminateSimulation)")
                } else if early_return && last_successful_time.is_none_or(|t| t < time + step) {
                    Some("returned early (earlyReturn), which this importer does not allow")
                } else {
                    None
                };
                match ended {
                    None => Ok(()),
                    Some(what) => Err(ImportError::StepEnded {
                        instance: self.name.clone(),
                        time,
                        step,
                        what,
                        last_successful_time,
                        log: self.log_text(),
                    }),
                }
            }
            Status::Discard => {
                self.state = State::Failed;
                Err(ImportError::Discard {
                    instance: self.name.clone(),
                    function: "fmi3DoStep",
                    time,
                    step,
                    last_successful_time,
                    log: self.log_text(),
                })
            }
            _ => self.check("fmi3DoStep", status, Some(time)),
        }
    }

    /// `fmi2Terminate` / `fmi3Terminate` (the instance is freed on drop).
    pub fn terminate(&mut self) -> Result<(), ImportError> {
        if self.state != State::Stepping {
            return Ok(());
        }
        let function = named!(self, "fmi2Terminate", "fmi3Terminate");
        self.call(function, None, String::new, |f, c| match f {
            // SAFETY: a live component.
            Functions::Fmi2(f) => unsafe { (f.terminate)(c) },
            // SAFETY: a live instance.
            Functions::Fmi3(f) => unsafe { (f.terminate)(c) },
        })?;
        self.state = State::Terminated;
        Ok(())
    }
}
