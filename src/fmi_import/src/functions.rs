//! The FMI functions of a loaded binary, resolved once with the standard header's
//! signatures: the FMI 2.0 set or the FMI 3.0 set, as the description's version says.

use crate::error::ImportError;
use crate::model_description::FmiVersion;
use fmi_sys::fmi2 as sys;
use fmi_sys::fmi3 as sys3;
use std::path::Path;

/// The function-pointer type inside one of fmi-sys's `Option<fn>` typedefs, so the
/// master calls each symbol with the standard header's signature and declares none.
pub(crate) trait Typedef {
    type Fn: Copy;
}
impl<F: Copy> Typedef for Option<F> {
    type Fn = F;
}
pub(crate) type Fn<T> = <T as Typedef>::Fn;

/// The functions of one binary, in the version its description declares.
pub(crate) enum Functions {
    Fmi2(Fmi2Functions),
    Fmi3(Fmi3Functions),
}

/// The FMI 2.0 functions this master calls, resolved once at load time (a missing
/// symbol is an error here, never a panic later). Holds the library so the pointers
/// stay valid.
pub(crate) struct Fmi2Functions {
    pub(crate) instantiate: Fn<sys::fmi2InstantiateTYPE>,
    pub(crate) free_instance: Fn<sys::fmi2FreeInstanceTYPE>,
    pub(crate) setup_experiment: Fn<sys::fmi2SetupExperimentTYPE>,
    pub(crate) enter_initialization_mode: Fn<sys::fmi2EnterInitializationModeTYPE>,
    pub(crate) exit_initialization_mode: Fn<sys::fmi2ExitInitializationModeTYPE>,
    pub(crate) terminate: Fn<sys::fmi2TerminateTYPE>,
    pub(crate) get_real: Fn<sys::fmi2GetRealTYPE>,
    pub(crate) set_real: Fn<sys::fmi2SetRealTYPE>,
    pub(crate) get_integer: Fn<sys::fmi2GetIntegerTYPE>,
    pub(crate) set_integer: Fn<sys::fmi2SetIntegerTYPE>,
    pub(crate) set_boolean: Fn<sys::fmi2SetBooleanTYPE>,
    pub(crate) set_string: Fn<sys::fmi2SetStringTYPE>,
    pub(crate) do_step: Fn<sys::fmi2DoStepTYPE>,
    pub(crate) get_real_status: Option<Fn<sys::fmi2GetRealStatusTYPE>>,
    // Boxed: a binding holds every symbol of its header, thousands of bytes.
    _binding: Box<sys::Fmi2Binding>,
}

/// The FMI 3.0 Co-Simulation functions this master calls (`fmi3GetInt64`/`SetInt64`
/// for enumerations), resolved once at load time.
pub(crate) struct Fmi3Functions {
    pub(crate) instantiate: Fn<sys3::fmi3InstantiateCoSimulationTYPE>,
    pub(crate) free_instance: Fn<sys3::fmi3FreeInstanceTYPE>,
    pub(crate) enter_initialization_mode: Fn<sys3::fmi3EnterInitializationModeTYPE>,
    pub(crate) exit_initialization_mode: Fn<sys3::fmi3ExitInitializationModeTYPE>,
    pub(crate) terminate: Fn<sys3::fmi3TerminateTYPE>,
    pub(crate) get_float64: Fn<sys3::fmi3GetFloat64TYPE>,
    pub(crate) set_float64: Fn<sys3::fmi3SetFloat64TYPE>,
    pub(crate) get_int32: Fn<sys3::fmi3GetInt32TYPE>,
    pub(crate) set_int32: Fn<sys3::fmi3SetInt32TYPE>,
    pub(crate) get_int64: Fn<sys3::fmi3GetInt64TYPE>,
    pub(crate) set_int64: Fn<sys3::fmi3SetInt64TYPE>,
    pub(crate) set_boolean: Fn<sys3::fmi3SetBooleanTYPE>,
    pub(crate) set_string: Fn<sys3::fmi3SetStringTYPE>,
    pub(crate) do_step: Fn<sys3::fmi3DoStepTYPE>,
    _binding: Box<sys3::Fmi3Binding>,
}

/// Resolves `$field` of a binding, or the error naming the missing symbol.
macro_rules! sym {
    ($binding:ident, $display:ident, $field:ident) => {
        *$binding
            .$field
            .as_ref()
            .map_err(|_| ImportError::MissingSymbol {
                path: $display.clone(),
                symbol: stringify!($field),
            })?
    };
}

impl Functions {
    pub(crate) fn load(path: &Path, version: FmiVersion) -> Result<Self, ImportError> {
        let display = path.display().to_string();
        let library = |source| ImportError::Library {
            path: display.clone(),
            source,
        };
        Ok(match version {
            FmiVersion::Fmi2 => {
                // SAFETY: loading a shared library runs its initialisers; an FMU binary
                // is trusted code by the nature of co-simulation.
                let b = unsafe { sys::Fmi2Binding::new(path) }.map_err(library)?;
                Functions::Fmi2(Fmi2Functions {
                    instantiate: sym!(b, display, fmi2Instantiate),
                    free_instance: sym!(b, display, fmi2FreeInstance),
                    setup_experiment: sym!(b, display, fmi2SetupExperiment),
                    enter_initialization_mode: sym!(b, display, fmi2EnterInitializationMode),
                    exit_initialization_mode: sym!(b, display, fmi2ExitInitializationMode),
                    terminate: sym!(b, display, fmi2Terminate),
                    get_real: sym!(b, display, fmi2GetReal),
                    set_real: sym!(b, display, fmi2SetReal),
                    get_integer: sym!(b, display, fmi2GetInteger),
                    set_integer: sym!(b, display, fmi2SetInteger),
                    set_boolean: sym!(b, display, fmi2SetBoolean),
                    set_string: sym!(b, display, fmi2SetString),
                    do_step: sym!(b, display, fmi2DoStep),
                    get_real_status: b.fmi2GetRealStatus.as_ref().ok().copied(),
                    _binding: Box::new(b),
                })
            }
            FmiVersion::Fmi3 => {
                // SAFETY: as above.
                let b = unsafe { sys3::Fmi3Binding::new(path) }.map_err(library)?;
                Functions::Fmi3(Fmi3Functions {
                    instantiate: sym!(b, display, fmi3InstantiateCoSimulation),
                    free_instance: sym!(b, display, fmi3FreeInstance),
                    enter_initialization_mode: sym!(b, display, fmi3EnterInitializationMode),
                    exit_initialization_mode: sym!(b, display, fmi3ExitInitializationMode),
                    terminate: sym!(b, display, fmi3Terminate),
                    get_float64: sym!(b, display, fmi3GetFloat64),
                    set_float64: sym!(b, display, fmi3SetFloat64),
                    get_int32: sym!(b, display, fmi3GetInt32),
                    set_int32: sym!(b, display, fmi3SetInt32),
                    get_int64: sym!(b, display, fmi3GetInt64),
                    set_int64: sym!(b, display, fmi3SetInt64),
                    set_boolean: sym!(b, display, fmi3SetBoolean),
                    set_string: sym!(b, display, fmi3SetString),
                    do_step: sym!(b, display, fmi3DoStep),
                    _binding: Box::new(b),
                })
            }
        })
    }
}
