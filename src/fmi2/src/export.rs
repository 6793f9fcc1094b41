//! [`export_fmi2!`]: the 34 FMI 2.0 symbols of a co-simulation FMU (and, for a model
//! with continuous-time states, the 10 of Model Exchange), each a one-line forward to
//! [`crate::api`] / [`crate::model_exchange`], plus a compile-time check that each
//! signature equals the standard header's typedef (from `fmi-sys`).

/// Export the FMI 2.0 API for a [`crate::Model`].
///
/// `export_fmi2!(M)`: Co-Simulation only (the table declares no state derivatives).
/// `export_fmi2!(M, model_exchange)`: Co-Simulation and Model Exchange in one binary;
/// `M` implements [`crate::ContinuousModel`] and its table declares the state
/// derivatives. Both forms check at compile time that the table agrees.
///
/// (That a table with state derivatives is exported with `model_exchange`, and only
/// then, is each model's to check: the plant asserts it on its static table at compile
/// time; tables built at run time declare no derivatives.)
///
/// Also exports `twolink_model_description_xml()`, which returns the
/// `modelDescription.xml` of the binary's built-in table ([`crate::Model::built_in_info`]),
/// so packaging can take the XML from the very binary it ships, and registers
/// [`crate::table_store::release_all`] in the library's `.fini_array`, so the tables
/// built at run time are freed when the host unloads the library.
#[macro_export]
macro_rules! export_fmi2 {
    ($model:ty) => {
        $crate::__export_fmi2_common!($model);
    };
    ($model:ty, model_exchange) => {
        $crate::__export_fmi2_common!($model);
        $crate::__export_fmi2_model_exchange!($model);
    };
}

/// The Co-Simulation and common symbols of [`export_fmi2!`].
#[doc(hidden)]
#[macro_export]
macro_rules! __export_fmi2_common {
    ($model:ty) => {
        const _: () = {
            use ::std::ffi::c_char;
            use $crate::api;
            use $crate::state::Call;
            use $crate::sys::*;

            /// Run by the dynamic loader when the library is unloaded (or the process
            /// exits): frees the variable tables built at run time.
            extern "C" fn release_built_tables() {
                // SAFETY: run from `.fini_array`, after which no code of this library
                // runs, so no reference to a built table is used again.
                unsafe { $crate::table_store::release_all() }
            }
            #[cfg(target_os = "linux")]
            #[used]
            #[link_section = ".fini_array"]
            static RELEASE_BUILT_TABLES_AT_UNLOAD: extern "C" fn() = release_built_tables;

            #[no_mangle]
            pub extern "C" fn twolink_model_description_xml() -> *const c_char {
                api::model_description::<$model>()
            }
            #[no_mangle]
            pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
                api::get_types_platform()
            }
            const _: fmi2GetTypesPlatformTYPE = Some(fmi2GetTypesPlatform);
            #[no_mangle]
            pub extern "C" fn fmi2GetVersion() -> *const c_char {
                api::get_version()
            }
            const _: fmi2GetVersionTYPE = Some(fmi2GetVersion);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetDebugLogging(
                c: fmi2Component,
                on: fmi2Boolean,
                n: usize,
                cats: *const fmi2String,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::set_debug_logging::<$model>(c, on, n, cats) }
            }
            const _: fmi2SetDebugLoggingTYPE = Some(fmi2SetDebugLogging);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2Instantiate(
                name: fmi2String,
                ty: fmi2Type,
                guid: fmi2String,
                resources: fmi2String,
                functions: *const fmi2CallbackFunctions,
                visible: fmi2Boolean,
                logging_on: fmi2Boolean,
            ) -> fmi2Component {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe {
                    api::instantiate::<$model>(
                        name, ty, guid, resources, functions, visible, logging_on,
                    )
                }
            }
            const _: fmi2InstantiateTYPE = Some(fmi2Instantiate);
            #[no_mangle]
            pub extern "C" fn fmi2FreeInstance(c: fmi2Component) {
                api::free_instance::<$model>(c)
            }
            const _: fmi2FreeInstanceTYPE = Some(fmi2FreeInstance);
            #[no_mangle]
            pub extern "C" fn fmi2SetupExperiment(
                c: fmi2Component,
                tol_defined: fmi2Boolean,
                tol: fmi2Real,
                start: fmi2Real,
                stop_defined: fmi2Boolean,
                stop: fmi2Real,
            ) -> fmi2Status {
                api::setup_experiment::<$model>(c, tol_defined, tol, start, stop_defined, stop)
            }
            const _: fmi2SetupExperimentTYPE = Some(fmi2SetupExperiment);
            #[no_mangle]
            pub extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
                api::enter_initialization_mode::<$model>(c)
            }
            const _: fmi2EnterInitializationModeTYPE = Some(fmi2EnterInitializationMode);
            #[no_mangle]
            pub extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
                api::exit_initialization_mode::<$model>(c)
            }
            const _: fmi2ExitInitializationModeTYPE = Some(fmi2ExitInitializationMode);
            #[no_mangle]
            pub extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
                api::terminate::<$model>(c)
            }
            const _: fmi2TerminateTYPE = Some(fmi2Terminate);
            #[no_mangle]
            pub extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
                api::reset::<$model>(c)
            }
            const _: fmi2ResetTYPE = Some(fmi2Reset);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetReal(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *mut fmi2Real,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::get_real::<$model>(c, vr, n, v) }
            }
            const _: fmi2GetRealTYPE = Some(fmi2GetReal);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetInteger(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *mut fmi2Integer,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::get_integer::<$model>(c, vr, n, v) }
            }
            const _: fmi2GetIntegerTYPE = Some(fmi2GetInteger);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetBoolean(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *mut fmi2Boolean,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::get_boolean::<$model>(c, vr, n, v) }
            }
            const _: fmi2GetBooleanTYPE = Some(fmi2GetBoolean);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetString(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *mut fmi2String,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::get_string::<$model>(c, vr, n, v) }
            }
            const _: fmi2GetStringTYPE = Some(fmi2GetString);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetReal(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *const fmi2Real,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::set_real::<$model>(c, vr, n, v) }
            }
            const _: fmi2SetRealTYPE = Some(fmi2SetReal);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetInteger(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *const fmi2Integer,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::set_integer::<$model>(c, vr, n, v) }
            }
            const _: fmi2SetIntegerTYPE = Some(fmi2SetInteger);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetBoolean(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *const fmi2Boolean,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::set_boolean::<$model>(c, vr, n, v) }
            }
            const _: fmi2SetBooleanTYPE = Some(fmi2SetBoolean);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetString(
                c: fmi2Component,
                vr: *const fmi2ValueReference,
                n: usize,
                v: *const fmi2String,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::set_string::<$model>(c, vr, n, v) }
            }
            const _: fmi2SetStringTYPE = Some(fmi2SetString);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetFMUstate(
                c: fmi2Component,
                s: *mut fmi2FMUstate,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::get_fmu_state::<$model>(c, s) }
            }
            const _: fmi2GetFMUstateTYPE = Some(fmi2GetFMUstate);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetFMUstate(
                c: fmi2Component,
                s: fmi2FMUstate,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::set_fmu_state::<$model>(c, s) }
            }
            const _: fmi2SetFMUstateTYPE = Some(fmi2SetFMUstate);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2FreeFMUstate(
                c: fmi2Component,
                s: *mut fmi2FMUstate,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::free_fmu_state::<$model>(c, s) }
            }
            const _: fmi2FreeFMUstateTYPE = Some(fmi2FreeFMUstate);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
                c: fmi2Component,
                s: fmi2FMUstate,
                size: *mut usize,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::serialized_fmu_state_size::<$model>(c, s, size) }
            }
            const _: fmi2SerializedFMUstateSizeTYPE = Some(fmi2SerializedFMUstateSize);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SerializeFMUstate(
                c: fmi2Component,
                s: fmi2FMUstate,
                buf: *mut fmi2Byte,
                size: usize,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::serialize_fmu_state::<$model>(c, s, buf, size) }
            }
            const _: fmi2SerializeFMUstateTYPE = Some(fmi2SerializeFMUstate);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
                c: fmi2Component,
                buf: *const fmi2Byte,
                size: usize,
                s: *mut fmi2FMUstate,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::deserialize_fmu_state::<$model>(c, buf, size, s) }
            }
            const _: fmi2DeSerializeFMUstateTYPE = Some(fmi2DeSerializeFMUstate);
            #[no_mangle]
            pub extern "C" fn fmi2GetDirectionalDerivative(
                c: fmi2Component,
                _u: *const fmi2ValueReference,
                _nu: usize,
                _z: *const fmi2ValueReference,
                _nz: usize,
                _dz: *const fmi2Real,
                _du: *mut fmi2Real,
            ) -> fmi2Status {
                api::unsupported::<$model>(
                    c,
                    Call::GetDirectionalDerivative,
                    "providesDirectionalDerivative is false",
                )
            }
            const _: fmi2GetDirectionalDerivativeTYPE = Some(fmi2GetDirectionalDerivative);
            #[no_mangle]
            pub extern "C" fn fmi2SetRealInputDerivatives(
                c: fmi2Component,
                _vr: *const fmi2ValueReference,
                _n: usize,
                _order: *const fmi2Integer,
                _v: *const fmi2Real,
            ) -> fmi2Status {
                api::unsupported::<$model>(
                    c,
                    Call::SetRealInputDerivatives,
                    "canInterpolateInputs is false",
                )
            }
            const _: fmi2SetRealInputDerivativesTYPE = Some(fmi2SetRealInputDerivatives);
            #[no_mangle]
            pub extern "C" fn fmi2GetRealOutputDerivatives(
                c: fmi2Component,
                _vr: *const fmi2ValueReference,
                _n: usize,
                _order: *const fmi2Integer,
                _v: *mut fmi2Real,
            ) -> fmi2Status {
                api::unsupported::<$model>(
                    c,
                    Call::GetRealOutputDerivatives,
                    "maxOutputDerivativeOrder is 0",
                )
            }
            const _: fmi2GetRealOutputDerivativesTYPE = Some(fmi2GetRealOutputDerivatives);
            #[no_mangle]
            pub extern "C" fn fmi2DoStep(
                c: fmi2Component,
                t: fmi2Real,
                h: fmi2Real,
                no_prior: fmi2Boolean,
            ) -> fmi2Status {
                api::do_step::<$model>(c, t, h, no_prior)
            }
            const _: fmi2DoStepTYPE = Some(fmi2DoStep);
            #[no_mangle]
            pub extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
                api::cancel_step::<$model>(c)
            }
            const _: fmi2CancelStepTYPE = Some(fmi2CancelStep);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetStatus(
                c: fmi2Component,
                k: fmi2StatusKind,
                v: *mut fmi2Status,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::get_unavailable_status::<$model, _>(c, k, v) }
            }
            const _: fmi2GetStatusTYPE = Some(fmi2GetStatus);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetRealStatus(
                c: fmi2Component,
                k: fmi2StatusKind,
                v: *mut fmi2Real,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::get_real_status::<$model>(c, k, v) }
            }
            const _: fmi2GetRealStatusTYPE = Some(fmi2GetRealStatus);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetIntegerStatus(
                c: fmi2Component,
                k: fmi2StatusKind,
                v: *mut fmi2Integer,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::get_unavailable_status::<$model, _>(c, k, v) }
            }
            const _: fmi2GetIntegerStatusTYPE = Some(fmi2GetIntegerStatus);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetBooleanStatus(
                c: fmi2Component,
                k: fmi2StatusKind,
                v: *mut fmi2Boolean,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::get_boolean_status::<$model>(c, k, v) }
            }
            const _: fmi2GetBooleanStatusTYPE = Some(fmi2GetBooleanStatus);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetStringStatus(
                c: fmi2Component,
                k: fmi2StatusKind,
                v: *mut fmi2String,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { api::get_unavailable_status::<$model, _>(c, k, v) }
            }
            const _: fmi2GetStringStatusTYPE = Some(fmi2GetStringStatus);
        };
    };
}

/// The 10 Model Exchange symbols of [`export_fmi2!`]`(M, model_exchange)`.
#[doc(hidden)]
#[macro_export]
macro_rules! __export_fmi2_model_exchange {
    ($model:ty) => {
        const _: () = {
            use $crate::model_exchange as me;
            use $crate::sys::*;

            #[no_mangle]
            pub extern "C" fn fmi2EnterEventMode(c: fmi2Component) -> fmi2Status {
                me::enter_event_mode::<$model>(c)
            }
            const _: fmi2EnterEventModeTYPE = Some(fmi2EnterEventMode);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2NewDiscreteStates(
                c: fmi2Component,
                info: *mut fmi2EventInfo,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { me::new_discrete_states::<$model>(c, info) }
            }
            const _: fmi2NewDiscreteStatesTYPE = Some(fmi2NewDiscreteStates);
            #[no_mangle]
            pub extern "C" fn fmi2EnterContinuousTimeMode(c: fmi2Component) -> fmi2Status {
                me::enter_continuous_time_mode::<$model>(c)
            }
            const _: fmi2EnterContinuousTimeModeTYPE = Some(fmi2EnterContinuousTimeMode);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2CompletedIntegratorStep(
                c: fmi2Component,
                no_prior: fmi2Boolean,
                enter_event_mode: *mut fmi2Boolean,
                terminate: *mut fmi2Boolean,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe {
                    me::completed_integrator_step::<$model>(
                        c,
                        no_prior,
                        enter_event_mode,
                        terminate,
                    )
                }
            }
            const _: fmi2CompletedIntegratorStepTYPE = Some(fmi2CompletedIntegratorStep);
            #[no_mangle]
            pub extern "C" fn fmi2SetTime(c: fmi2Component, time: fmi2Real) -> fmi2Status {
                me::set_time::<$model>(c, time)
            }
            const _: fmi2SetTimeTYPE = Some(fmi2SetTime);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2SetContinuousStates(
                c: fmi2Component,
                x: *const fmi2Real,
                nx: usize,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { me::set_continuous_states::<$model>(c, x, nx) }
            }
            const _: fmi2SetContinuousStatesTYPE = Some(fmi2SetContinuousStates);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetDerivatives(
                c: fmi2Component,
                dx: *mut fmi2Real,
                nx: usize,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { me::get_derivatives::<$model>(c, dx, nx) }
            }
            const _: fmi2GetDerivativesTYPE = Some(fmi2GetDerivatives);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetEventIndicators(
                c: fmi2Component,
                z: *mut fmi2Real,
                nz: usize,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { me::get_event_indicators::<$model>(c, z, nz) }
            }
            const _: fmi2GetEventIndicatorsTYPE = Some(fmi2GetEventIndicators);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetContinuousStates(
                c: fmi2Component,
                x: *mut fmi2Real,
                nx: usize,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { me::get_continuous_states::<$model>(c, x, nx) }
            }
            const _: fmi2GetContinuousStatesTYPE = Some(fmi2GetContinuousStates);
            #[no_mangle]
            pub unsafe extern "C" fn fmi2GetNominalsOfContinuousStates(
                c: fmi2Component,
                x: *mut fmi2Real,
                nx: usize,
            ) -> fmi2Status {
                // SAFETY: the host's pointers, passed on under the same FMI 2.0 contract.
                unsafe { me::get_nominals_of_continuous_states::<$model>(c, x, nx) }
            }
            const _: fmi2GetNominalsOfContinuousStatesTYPE =
                Some(fmi2GetNominalsOfContinuousStates);
        };
    };
}
