//! [`crate::export_fmi3!`]: the FMI 3.0 symbols, each a one-line forward to the FMI 3.0
//! bodies ([`crate::fmi3::api`]) or to the FMI 2.0 ones where the C types agree, with a
//! compile-time check of every signature against the standard header's typedef.

/// Export the FMI 3.0 API for a [`crate::Model`], beside its FMI 2.0 API
/// ([`crate::export_fmi2!`]): `export_fmi3!(M)` Co-Simulation, `export_fmi3!(M,
/// model_exchange)` Model Exchange too (as for FMI 2.0). Also exports
/// `twolink_model_description_xml_fmi3()`, the FMI 3.0 `modelDescription.xml` of the
/// built-in table (NULL if the table has no FMI 3.0 view).
#[macro_export]
macro_rules! export_fmi3 {
    ($model:ty) => {
        $crate::__export_fmi3_common!($model);
        $crate::__export_fmi3_without_model_exchange!($model);
    };
    ($model:ty, model_exchange) => {
        $crate::__export_fmi3_common!($model);
        $crate::__export_fmi3_model_exchange!($model);
    };
}

/// A function this FMU does not provide, with its exact C signature.
#[doc(hidden)]
#[macro_export]
macro_rules! __fmi3_unsupported {
    ($model:ty, $name:ident, $ty:ident, $why:expr, ($($arg:ident: $t:ty),*)) => {
        #[no_mangle]
        pub extern "C" fn $name(instance: fmi3Instance, $($arg: $t),*) -> fmi3Status {
            let _ = ($($arg,)*);
            fmi3api::unsupported::<$model>(instance, stringify!($name), $why)
        }
        const _: $ty = Some($name);
    };
}

/// A getter/setter of a type the FMU has no variable of.
#[doc(hidden)]
#[macro_export]
macro_rules! __fmi3_absent_type {
    ($model:ty, $name:ident, $ty:ident, $call:ident, $type_name:literal, ($($arg:ident: $t:ty),*)) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            instance: fmi3Instance,
            vr: *const fmi3ValueReference,
            nvr: usize,
            $($arg: $t),*
        ) -> fmi3Status {
            let _ = ($($arg,)*);
            // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
            unsafe { fmi3api::no_variables_of_type::<$model>(instance, Call::$call, $type_name, vr, nvr) }
        }
        const _: $ty = Some($name);
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! __export_fmi3_common {
    ($model:ty) => {
        const _: () = {
            use ::std::ffi::c_char;
            use $crate::api as fmi2api;
            use $crate::fmi3::api as fmi3api;
            use $crate::state::Call;
            use $crate::sys3::*;

            const NO_EVENTS: &str = "the FMU has no events, clocks or event mode";

            #[no_mangle]
            pub extern "C" fn twolink_model_description_xml_fmi3() -> *const c_char {
                $crate::fmi3::model_description::cached::<$model>()
            }
            #[no_mangle]
            pub extern "C" fn fmi3GetVersion() -> *const c_char {
                fmi3api::get_version()
            }
            const _: fmi3GetVersionTYPE = Some(fmi3GetVersion);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetDebugLogging(
                c: fmi3Instance,
                on: fmi3Boolean,
                n: usize,
                cats: *const fmi3String,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract (FMI 3.0's
                // category strings are FMI 2.0's).
                unsafe { fmi2api::set_debug_logging::<$model>(c, i32::from(on), n, cats) }
            }
            const _: fmi3SetDebugLoggingTYPE = Some(fmi3SetDebugLogging);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
                name: fmi3String,
                token: fmi3String,
                resources: fmi3String,
                _visible: fmi3Boolean,
                logging_on: fmi3Boolean,
                event_mode_used: fmi3Boolean,
                _early_return_allowed: fmi3Boolean,
                _required_intermediate: *const fmi3ValueReference,
                _n_required_intermediate: usize,
                environment: fmi3InstanceEnvironment,
                log_message: fmi3LogMessageCallback,
                _intermediate_update: fmi3IntermediateUpdateCallback,
            ) -> fmi3Instance {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe {
                    fmi3api::instantiate::<$model>(
                        false,
                        name,
                        token,
                        resources,
                        logging_on,
                        event_mode_used,
                        environment,
                        log_message,
                    )
                }
            }
            const _: fmi3InstantiateCoSimulationTYPE = Some(fmi3InstantiateCoSimulation);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
                name: fmi3String,
                _token: fmi3String,
                _resources: fmi3String,
                _visible: fmi3Boolean,
                _logging_on: fmi3Boolean,
                environment: fmi3InstanceEnvironment,
                log_message: fmi3LogMessageCallback,
                _clock_update: fmi3ClockUpdateCallback,
                _lock: fmi3LockPreemptionCallback,
                _unlock: fmi3UnlockPreemptionCallback,
            ) -> fmi3Instance {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::instantiate_scheduled_execution(name, environment, log_message) }
            }
            const _: fmi3InstantiateScheduledExecutionTYPE =
                Some(fmi3InstantiateScheduledExecution);
            #[no_mangle]
            pub extern "C" fn fmi3FreeInstance(c: fmi3Instance) {
                fmi2api::free_instance::<$model>(c)
            }
            const _: fmi3FreeInstanceTYPE = Some(fmi3FreeInstance);
            #[no_mangle]
            pub extern "C" fn fmi3EnterInitializationMode(
                c: fmi3Instance,
                tol_defined: fmi3Boolean,
                tol: fmi3Float64,
                start: fmi3Float64,
                stop_defined: fmi3Boolean,
                stop: fmi3Float64,
            ) -> fmi3Status {
                fmi3api::enter_initialization_mode::<$model>(
                    c,
                    tol_defined,
                    tol,
                    start,
                    stop_defined,
                    stop,
                )
            }
            const _: fmi3EnterInitializationModeTYPE = Some(fmi3EnterInitializationMode);
            #[no_mangle]
            pub extern "C" fn fmi3ExitInitializationMode(c: fmi3Instance) -> fmi3Status {
                fmi2api::exit_initialization_mode::<$model>(c)
            }
            const _: fmi3ExitInitializationModeTYPE = Some(fmi3ExitInitializationMode);
            #[no_mangle]
            pub extern "C" fn fmi3Terminate(c: fmi3Instance) -> fmi3Status {
                fmi2api::terminate::<$model>(c)
            }
            const _: fmi3TerminateTYPE = Some(fmi3Terminate);
            #[no_mangle]
            pub extern "C" fn fmi3Reset(c: fmi3Instance) -> fmi3Status {
                fmi2api::reset::<$model>(c)
            }
            const _: fmi3ResetTYPE = Some(fmi3Reset);

            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetFloat64(
                c: fmi3Instance,
                vr: *const fmi3ValueReference,
                nvr: usize,
                v: *mut fmi3Float64,
                nv: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::get_float64::<$model>(c, vr, nvr, v, nv) }
            }
            const _: fmi3GetFloat64TYPE = Some(fmi3GetFloat64);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetInt32(
                c: fmi3Instance,
                vr: *const fmi3ValueReference,
                nvr: usize,
                v: *mut fmi3Int32,
                nv: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::get_int32::<$model>(c, vr, nvr, v, nv) }
            }
            const _: fmi3GetInt32TYPE = Some(fmi3GetInt32);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetBoolean(
                c: fmi3Instance,
                vr: *const fmi3ValueReference,
                nvr: usize,
                v: *mut fmi3Boolean,
                nv: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::get_boolean::<$model>(c, vr, nvr, v, nv) }
            }
            const _: fmi3GetBooleanTYPE = Some(fmi3GetBoolean);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetString(
                c: fmi3Instance,
                vr: *const fmi3ValueReference,
                nvr: usize,
                v: *mut fmi3String,
                nv: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::get_string::<$model>(c, vr, nvr, v, nv) }
            }
            const _: fmi3GetStringTYPE = Some(fmi3GetString);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetFloat64(
                c: fmi3Instance,
                vr: *const fmi3ValueReference,
                nvr: usize,
                v: *const fmi3Float64,
                nv: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::set_float64::<$model>(c, vr, nvr, v, nv) }
            }
            const _: fmi3SetFloat64TYPE = Some(fmi3SetFloat64);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetInt32(
                c: fmi3Instance,
                vr: *const fmi3ValueReference,
                nvr: usize,
                v: *const fmi3Int32,
                nv: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::set_int32::<$model>(c, vr, nvr, v, nv) }
            }
            const _: fmi3SetInt32TYPE = Some(fmi3SetInt32);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetBoolean(
                c: fmi3Instance,
                vr: *const fmi3ValueReference,
                nvr: usize,
                v: *const fmi3Boolean,
                nv: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::set_boolean::<$model>(c, vr, nvr, v, nv) }
            }
            const _: fmi3SetBooleanTYPE = Some(fmi3SetBoolean);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetString(
                c: fmi3Instance,
                vr: *const fmi3ValueReference,
                nvr: usize,
                v: *const fmi3String,
                nv: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::set_string::<$model>(c, vr, nvr, v, nv) }
            }
            const _: fmi3SetStringTYPE = Some(fmi3SetString);

            $crate::__fmi3_absent_type!($model, fmi3GetFloat32, fmi3GetFloat32TYPE, GetVariable, "Float32", (v: *mut fmi3Float32, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3GetInt8, fmi3GetInt8TYPE, GetVariable, "Int8", (v: *mut fmi3Int8, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3GetUInt8, fmi3GetUInt8TYPE, GetVariable, "UInt8", (v: *mut fmi3UInt8, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3GetInt16, fmi3GetInt16TYPE, GetVariable, "Int16", (v: *mut fmi3Int16, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3GetUInt16, fmi3GetUInt16TYPE, GetVariable, "UInt16", (v: *mut fmi3UInt16, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3GetUInt32, fmi3GetUInt32TYPE, GetVariable, "UInt32", (v: *mut fmi3UInt32, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3GetInt64, fmi3GetInt64TYPE, GetVariable, "Int64", (v: *mut fmi3Int64, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3GetUInt64, fmi3GetUInt64TYPE, GetVariable, "UInt64", (v: *mut fmi3UInt64, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3GetBinary, fmi3GetBinaryTYPE, GetVariable, "Binary", (sizes: *mut usize, v: *mut fmi3Binary, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3GetClock, fmi3GetClockTYPE, GetVariable, "Clock", (v: *mut fmi3Clock));
            $crate::__fmi3_absent_type!($model, fmi3SetFloat32, fmi3SetFloat32TYPE, SetVariable, "Float32", (v: *const fmi3Float32, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3SetInt8, fmi3SetInt8TYPE, SetVariable, "Int8", (v: *const fmi3Int8, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3SetUInt8, fmi3SetUInt8TYPE, SetVariable, "UInt8", (v: *const fmi3UInt8, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3SetInt16, fmi3SetInt16TYPE, SetVariable, "Int16", (v: *const fmi3Int16, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3SetUInt16, fmi3SetUInt16TYPE, SetVariable, "UInt16", (v: *const fmi3UInt16, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3SetUInt32, fmi3SetUInt32TYPE, SetVariable, "UInt32", (v: *const fmi3UInt32, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3SetInt64, fmi3SetInt64TYPE, SetVariable, "Int64", (v: *const fmi3Int64, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3SetUInt64, fmi3SetUInt64TYPE, SetVariable, "UInt64", (v: *const fmi3UInt64, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3SetBinary, fmi3SetBinaryTYPE, SetVariable, "Binary", (sizes: *const usize, v: *const fmi3Binary, nv: usize));
            $crate::__fmi3_absent_type!($model, fmi3SetClock, fmi3SetClockTYPE, SetVariable, "Clock", (v: *const fmi3Clock));

            $crate::__fmi3_unsupported!($model, fmi3GetNumberOfVariableDependencies, fmi3GetNumberOfVariableDependenciesTYPE,
                "the dependencies are declared in modelDescription.xml", (vr: fmi3ValueReference, n: *mut usize));
            $crate::__fmi3_unsupported!($model, fmi3GetVariableDependencies, fmi3GetVariableDependenciesTYPE,
                "the dependencies are declared in modelDescription.xml",
                (dependent: fmi3ValueReference, element_dependent: *mut usize, independents: *mut fmi3ValueReference,
                 element_independents: *mut usize, kinds: *mut fmi3DependencyKind, n: usize));
            $crate::__fmi3_unsupported!($model, fmi3GetDirectionalDerivative, fmi3GetDirectionalDerivativeTYPE,
                "providesDirectionalDerivatives is false",
                (unknowns: *const fmi3ValueReference, n_unknowns: usize, knowns: *const fmi3ValueReference, n_knowns: usize,
                 seed: *const fmi3Float64, n_seed: usize, sensitivity: *mut fmi3Float64, n_sensitivity: usize));
            $crate::__fmi3_unsupported!($model, fmi3GetAdjointDerivative, fmi3GetAdjointDerivativeTYPE,
                "providesAdjointDerivatives is false",
                (unknowns: *const fmi3ValueReference, n_unknowns: usize, knowns: *const fmi3ValueReference, n_knowns: usize,
                 seed: *const fmi3Float64, n_seed: usize, sensitivity: *mut fmi3Float64, n_sensitivity: usize));
            $crate::__fmi3_unsupported!($model, fmi3EnterConfigurationMode, fmi3EnterConfigurationModeTYPE,
                "the FMU has no structural parameters", ());
            $crate::__fmi3_unsupported!($model, fmi3ExitConfigurationMode, fmi3ExitConfigurationModeTYPE,
                "the FMU has no structural parameters", ());
            $crate::__fmi3_unsupported!($model, fmi3GetIntervalDecimal, fmi3GetIntervalDecimalTYPE, NO_EVENTS,
                (vr: *const fmi3ValueReference, n: usize, intervals: *mut fmi3Float64, qualifiers: *mut fmi3IntervalQualifier));
            $crate::__fmi3_unsupported!($model, fmi3GetIntervalFraction, fmi3GetIntervalFractionTYPE, NO_EVENTS,
                (vr: *const fmi3ValueReference, n: usize, counters: *mut fmi3UInt64, resolutions: *mut fmi3UInt64,
                 qualifiers: *mut fmi3IntervalQualifier));
            $crate::__fmi3_unsupported!($model, fmi3GetShiftDecimal, fmi3GetShiftDecimalTYPE, NO_EVENTS,
                (vr: *const fmi3ValueReference, n: usize, shifts: *mut fmi3Float64));
            $crate::__fmi3_unsupported!($model, fmi3GetShiftFraction, fmi3GetShiftFractionTYPE, NO_EVENTS,
                (vr: *const fmi3ValueReference, n: usize, counters: *mut fmi3UInt64, resolutions: *mut fmi3UInt64));
            $crate::__fmi3_unsupported!($model, fmi3SetIntervalDecimal, fmi3SetIntervalDecimalTYPE, NO_EVENTS,
                (vr: *const fmi3ValueReference, n: usize, intervals: *const fmi3Float64));
            $crate::__fmi3_unsupported!($model, fmi3SetIntervalFraction, fmi3SetIntervalFractionTYPE, NO_EVENTS,
                (vr: *const fmi3ValueReference, n: usize, counters: *const fmi3UInt64, resolutions: *const fmi3UInt64));
            $crate::__fmi3_unsupported!($model, fmi3SetShiftDecimal, fmi3SetShiftDecimalTYPE, NO_EVENTS,
                (vr: *const fmi3ValueReference, n: usize, shifts: *const fmi3Float64));
            $crate::__fmi3_unsupported!($model, fmi3SetShiftFraction, fmi3SetShiftFractionTYPE, NO_EVENTS,
                (vr: *const fmi3ValueReference, n: usize, counters: *const fmi3UInt64, resolutions: *const fmi3UInt64));
            $crate::__fmi3_unsupported!($model, fmi3EvaluateDiscreteStates, fmi3EvaluateDiscreteStatesTYPE,
                "the FMU has no discrete states", ());
            $crate::__fmi3_unsupported!($model, fmi3EnterStepMode, fmi3EnterStepModeTYPE,
                "hasEventMode is false: fmi3ExitInitializationMode enters Step Mode", ());
            $crate::__fmi3_unsupported!($model, fmi3GetOutputDerivatives, fmi3GetOutputDerivativesTYPE,
                "maxOutputDerivativeOrder is 0",
                (vr: *const fmi3ValueReference, n: usize, orders: *const fmi3Int32, v: *mut fmi3Float64, nv: usize));
            $crate::__fmi3_unsupported!($model, fmi3ActivateModelPartition, fmi3ActivateModelPartitionTYPE,
                "the FMU provides no Scheduled Execution", (clock: fmi3ValueReference, time: fmi3Float64));

            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetFMUState(c: fmi3Instance, s: *mut fmi3FMUState) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract (both
                // versions' FMU states are opaque pointers).
                unsafe { fmi2api::get_fmu_state::<$model>(c, s) }
            }
            const _: fmi3GetFMUStateTYPE = Some(fmi3GetFMUState);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetFMUState(c: fmi3Instance, s: fmi3FMUState) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract.
                unsafe { fmi2api::set_fmu_state::<$model>(c, s) }
            }
            const _: fmi3SetFMUStateTYPE = Some(fmi3SetFMUState);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3FreeFMUState(c: fmi3Instance, s: *mut fmi3FMUState) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract.
                unsafe { fmi2api::free_fmu_state::<$model>(c, s) }
            }
            const _: fmi3FreeFMUStateTYPE = Some(fmi3FreeFMUState);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SerializedFMUStateSize(
                c: fmi3Instance,
                s: fmi3FMUState,
                size: *mut usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract.
                unsafe { fmi2api::serialized_fmu_state_size::<$model>(c, s, size) }
            }
            const _: fmi3SerializedFMUStateSizeTYPE = Some(fmi3SerializedFMUStateSize);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SerializeFMUState(
                c: fmi3Instance,
                s: fmi3FMUState,
                buf: *mut fmi3Byte,
                size: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract (bytes
                // either way).
                unsafe { fmi2api::serialize_fmu_state::<$model>(c, s, buf.cast(), size) }
            }
            const _: fmi3SerializeFMUStateTYPE = Some(fmi3SerializeFMUState);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3DeserializeFMUState(
                c: fmi3Instance,
                buf: *const fmi3Byte,
                size: usize,
                s: *mut fmi3FMUState,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract.
                unsafe { fmi2api::deserialize_fmu_state::<$model>(c, buf.cast(), size, s) }
            }
            const _: fmi3DeserializeFMUStateTYPE = Some(fmi3DeserializeFMUState);

            #[no_mangle]
            pub unsafe extern "C" fn fmi3DoStep(
                c: fmi3Instance,
                t: fmi3Float64,
                h: fmi3Float64,
                no_prior: fmi3Boolean,
                event: *mut fmi3Boolean,
                terminate: *mut fmi3Boolean,
                early: *mut fmi3Boolean,
                last: *mut fmi3Float64,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::do_step::<$model>(c, t, h, no_prior, event, terminate, early, last) }
            }
            const _: fmi3DoStepTYPE = Some(fmi3DoStep);
        };
    };
}

/// The Model Exchange symbols of a Co-Simulation-only model: each refuses, naming why.
#[doc(hidden)]
#[macro_export]
macro_rules! __export_fmi3_without_model_exchange {
    ($model:ty) => {
        const _: () = {
            use $crate::fmi3::api as fmi3api;
            use $crate::sys3::*;
            const CS_ONLY: &str = "the FMU provides Co-Simulation only";
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateModelExchange(
                name: fmi3String,
                token: fmi3String,
                resources: fmi3String,
                _visible: fmi3Boolean,
                logging_on: fmi3Boolean,
                environment: fmi3InstanceEnvironment,
                log_message: fmi3LogMessageCallback,
            ) -> fmi3Instance {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract;
                // the request is refused (Co-Simulation only) with a message.
                unsafe {
                    fmi3api::instantiate::<$model>(
                        true, name, token, resources, logging_on, false, environment, log_message,
                    )
                }
            }
            const _: fmi3InstantiateModelExchangeTYPE = Some(fmi3InstantiateModelExchange);
            $crate::__fmi3_unsupported!($model, fmi3EnterEventMode, fmi3EnterEventModeTYPE, CS_ONLY, ());
            $crate::__fmi3_unsupported!($model, fmi3UpdateDiscreteStates, fmi3UpdateDiscreteStatesTYPE, CS_ONLY,
                (a: *mut fmi3Boolean, b: *mut fmi3Boolean, c: *mut fmi3Boolean, d: *mut fmi3Boolean, e: *mut fmi3Boolean, t: *mut fmi3Float64));
            $crate::__fmi3_unsupported!($model, fmi3EnterContinuousTimeMode, fmi3EnterContinuousTimeModeTYPE, CS_ONLY, ());
            $crate::__fmi3_unsupported!($model, fmi3CompletedIntegratorStep, fmi3CompletedIntegratorStepTYPE, CS_ONLY,
                (p: fmi3Boolean, e: *mut fmi3Boolean, t: *mut fmi3Boolean));
            $crate::__fmi3_unsupported!($model, fmi3SetTime, fmi3SetTimeTYPE, CS_ONLY, (t: fmi3Float64));
            $crate::__fmi3_unsupported!($model, fmi3SetContinuousStates, fmi3SetContinuousStatesTYPE, CS_ONLY, (x: *const fmi3Float64, n: usize));
            $crate::__fmi3_unsupported!($model, fmi3GetContinuousStateDerivatives, fmi3GetContinuousStateDerivativesTYPE, CS_ONLY, (x: *mut fmi3Float64, n: usize));
            $crate::__fmi3_unsupported!($model, fmi3GetEventIndicators, fmi3GetEventIndicatorsTYPE, CS_ONLY, (x: *mut fmi3Float64, n: usize));
            $crate::__fmi3_unsupported!($model, fmi3GetContinuousStates, fmi3GetContinuousStatesTYPE, CS_ONLY, (x: *mut fmi3Float64, n: usize));
            $crate::__fmi3_unsupported!($model, fmi3GetNominalsOfContinuousStates, fmi3GetNominalsOfContinuousStatesTYPE, CS_ONLY, (x: *mut fmi3Float64, n: usize));
            $crate::__fmi3_unsupported!($model, fmi3GetNumberOfEventIndicators, fmi3GetNumberOfEventIndicatorsTYPE, CS_ONLY, (n: *mut usize));
            $crate::__fmi3_unsupported!($model, fmi3GetNumberOfContinuousStates, fmi3GetNumberOfContinuousStatesTYPE, CS_ONLY, (n: *mut usize));
        };
    };
}

/// The Model Exchange symbols: the FMI 2.0 bodies where the C types agree.
#[doc(hidden)]
#[macro_export]
macro_rules! __export_fmi3_model_exchange {
    ($model:ty) => {
        const _: () = {
            use $crate::fmi3::api as fmi3api;
            use $crate::model_exchange as me;
            use $crate::sys3::*;
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateModelExchange(
                name: fmi3String,
                token: fmi3String,
                resources: fmi3String,
                _visible: fmi3Boolean,
                logging_on: fmi3Boolean,
                environment: fmi3InstanceEnvironment,
                log_message: fmi3LogMessageCallback,
            ) -> fmi3Instance {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe {
                    fmi3api::instantiate::<$model>(
                        true,
                        name,
                        token,
                        resources,
                        logging_on,
                        false,
                        environment,
                        log_message,
                    )
                }
            }
            const _: fmi3InstantiateModelExchangeTYPE = Some(fmi3InstantiateModelExchange);
            #[no_mangle]
            pub extern "C" fn fmi3EnterEventMode(c: fmi3Instance) -> fmi3Status {
                me::enter_event_mode::<$model>(c)
            }
            const _: fmi3EnterEventModeTYPE = Some(fmi3EnterEventMode);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3UpdateDiscreteStates(
                c: fmi3Instance,
                need_update: *mut fmi3Boolean,
                terminate: *mut fmi3Boolean,
                nominals_changed: *mut fmi3Boolean,
                values_changed: *mut fmi3Boolean,
                next_defined: *mut fmi3Boolean,
                next: *mut fmi3Float64,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe {
                    fmi3api::update_discrete_states::<$model>(
                        c,
                        need_update,
                        terminate,
                        nominals_changed,
                        values_changed,
                        next_defined,
                        next,
                    )
                }
            }
            const _: fmi3UpdateDiscreteStatesTYPE = Some(fmi3UpdateDiscreteStates);
            #[no_mangle]
            pub extern "C" fn fmi3EnterContinuousTimeMode(c: fmi3Instance) -> fmi3Status {
                me::enter_continuous_time_mode::<$model>(c)
            }
            const _: fmi3EnterContinuousTimeModeTYPE = Some(fmi3EnterContinuousTimeMode);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3CompletedIntegratorStep(
                c: fmi3Instance,
                no_prior: fmi3Boolean,
                enter_event_mode: *mut fmi3Boolean,
                terminate: *mut fmi3Boolean,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe {
                    fmi3api::completed_integrator_step::<$model>(
                        c,
                        no_prior,
                        enter_event_mode,
                        terminate,
                    )
                }
            }
            const _: fmi3CompletedIntegratorStepTYPE = Some(fmi3CompletedIntegratorStep);
            #[no_mangle]
            pub extern "C" fn fmi3SetTime(c: fmi3Instance, t: fmi3Float64) -> fmi3Status {
                me::set_time::<$model>(c, t)
            }
            const _: fmi3SetTimeTYPE = Some(fmi3SetTime);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetContinuousStates(
                c: fmi3Instance,
                x: *const fmi3Float64,
                n: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract.
                unsafe { me::set_continuous_states::<$model>(c, x, n) }
            }
            const _: fmi3SetContinuousStatesTYPE = Some(fmi3SetContinuousStates);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetContinuousStateDerivatives(
                c: fmi3Instance,
                dx: *mut fmi3Float64,
                n: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract.
                unsafe { me::get_derivatives::<$model>(c, dx, n) }
            }
            const _: fmi3GetContinuousStateDerivativesTYPE =
                Some(fmi3GetContinuousStateDerivatives);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetEventIndicators(
                c: fmi3Instance,
                z: *mut fmi3Float64,
                n: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract.
                unsafe { me::get_event_indicators::<$model>(c, z, n) }
            }
            const _: fmi3GetEventIndicatorsTYPE = Some(fmi3GetEventIndicators);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetContinuousStates(
                c: fmi3Instance,
                x: *mut fmi3Float64,
                n: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract.
                unsafe { me::get_continuous_states::<$model>(c, x, n) }
            }
            const _: fmi3GetContinuousStatesTYPE = Some(fmi3GetContinuousStates);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetNominalsOfContinuousStates(
                c: fmi3Instance,
                x: *mut fmi3Float64,
                n: usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same contract.
                unsafe { me::get_nominals_of_continuous_states::<$model>(c, x, n) }
            }
            const _: fmi3GetNominalsOfContinuousStatesTYPE =
                Some(fmi3GetNominalsOfContinuousStates);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetNumberOfEventIndicators(
                c: fmi3Instance,
                n: *mut usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::get_number_of::<$model>(c, false, n) }
            }
            const _: fmi3GetNumberOfEventIndicatorsTYPE = Some(fmi3GetNumberOfEventIndicators);
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetNumberOfContinuousStates(
                c: fmi3Instance,
                n: *mut usize,
            ) -> fmi3Status {
                // SAFETY: the host's pointers, passed on under the same FMI 3.0 contract.
                unsafe { fmi3api::get_number_of::<$model>(c, true, n) }
            }
            const _: fmi3GetNumberOfContinuousStatesTYPE = Some(fmi3GetNumberOfContinuousStates);
        };
    };
}
