//! The FMI functions of a loaded binary, resolved once with the standard header's
//! signatures.

use crate::error::ImportError;
use fmi_sys::fmi2 as sys;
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

/// The FMI functions this master calls, resolved once at load time (a missing symbol is
/// an error here, never a panic later). Holds the library so the pointers stay valid.
pub(crate) struct Functions {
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
    _binding: sys::Fmi2Binding,
}

impl Functions {
    pub(crate) fn load(path: &Path) -> Result<Self, ImportError> {
        let display = path.display().to_string();
        // SAFETY: loading a shared library runs its initialisers; an FMU binary is
        // trusted code by the nature of co-simulation.
        let binding =
            unsafe { sys::Fmi2Binding::new(path) }.map_err(|source| ImportError::Library {
                path: display.clone(),
                source,
            })?;
        macro_rules! sym {
            ($field:ident, $name:literal) => {
                *binding
                    .$field
                    .as_ref()
                    .map_err(|_| ImportError::MissingSymbol {
                        path: display.clone(),
                        symbol: $name,
                    })?
            };
        }
        Ok(Functions {
            instantiate: sym!(fmi2Instantiate, "fmi2Instantiate"),
            free_instance: sym!(fmi2FreeInstance, "fmi2FreeInstance"),
            setup_experiment: sym!(fmi2SetupExperiment, "fmi2SetupExperiment"),
            enter_initialization_mode: sym!(
                fmi2EnterInitializationMode,
                "fmi2EnterInitializationMode"
            ),
            exit_initialization_mode: sym!(
                fmi2ExitInitializationMode,
                "fmi2ExitInitializationMode"
            ),
            terminate: sym!(fmi2Terminate, "fmi2Terminate"),
            get_real: sym!(fmi2GetReal, "fmi2GetReal"),
            set_real: sym!(fmi2SetReal, "fmi2SetReal"),
            get_integer: sym!(fmi2GetInteger, "fmi2GetInteger"),
            set_integer: sym!(fmi2SetInteger, "fmi2SetInteger"),
            set_boolean: sym!(fmi2SetBoolean, "fmi2SetBoolean"),
            set_string: sym!(fmi2SetString, "fmi2SetString"),
            do_step: sym!(fmi2DoStep, "fmi2DoStep"),
            get_real_status: binding.fmi2GetRealStatus.as_ref().ok().copied(),
            _binding: binding,
        })
    }
}
