//! The FMI 2.0 call-sequence state machines of Co-Simulation (FMI 2.0.4, section 4.2.4)
//! and Model Exchange (section 3.2.3), as one enum: an instance is of one type, so it
//! only ever reaches the states of its own machine (`StepComplete`/`StepFailed` for
//! Co-Simulation, `EventMode`/`ContinuousTimeMode` for Model Exchange), and a call of
//! the other type is refused in every state it can be in.
//!
//! This FMU steps synchronously, so `StepInProgress` and `StepCanceled` never occur;
//! `StepFailed` follows an `fmi2Discard` from `fmi2DoStep`.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FmiState {
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    /// Model Exchange: after initialisation and at events.
    EventMode,
    /// Model Exchange: while the importer integrates the states.
    ContinuousTimeMode,
    Terminated,
    Error,
}

/// Every entry point that takes an instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Call {
    SetDebugLogging,
    FreeInstance,
    SetupExperiment,
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetVariable,
    SetVariable,
    GetFmuState,
    SetFmuState,
    FreeFmuState,
    SerializedFmuStateSize,
    SerializeFmuState,
    DeserializeFmuState,
    GetDirectionalDerivative,
    SetRealInputDerivatives,
    GetRealOutputDerivatives,
    DoStep,
    CancelStep,
    GetStatus,
    EnterEventMode,
    NewDiscreteStates,
    EnterContinuousTimeMode,
    CompletedIntegratorStep,
    SetTime,
    SetContinuousStates,
    GetDerivatives,
    GetEventIndicators,
    GetContinuousStates,
    GetNominalsOfContinuousStates,
}

/// The FMI version whose functions created the instance: its messages name that
/// version's functions, and its variables are seen through that version's view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Standard {
    Fmi2,
    Fmi3,
}

impl Call {
    /// Whether the standard allows this call in `state`.
    pub fn allowed_in(self, state: FmiState) -> bool {
        use FmiState::*;
        match self {
            Call::SetDebugLogging
            | Call::FreeInstance
            | Call::Reset
            | Call::GetFmuState
            | Call::SetFmuState
            | Call::FreeFmuState
            | Call::SerializedFmuStateSize
            | Call::SerializeFmuState
            | Call::DeserializeFmuState => true,
            Call::SetupExperiment | Call::EnterInitializationMode => state == Instantiated,
            Call::ExitInitializationMode => state == InitializationMode,
            Call::Terminate => {
                matches!(
                    state,
                    StepComplete | StepFailed | EventMode | ContinuousTimeMode
                )
            }
            Call::GetVariable | Call::GetDirectionalDerivative => {
                matches!(
                    state,
                    InitializationMode
                        | StepComplete
                        | StepFailed
                        | EventMode
                        | ContinuousTimeMode
                        | Terminated
                        | Error
                )
            }
            // Which variables may be set in EventMode / ContinuousTimeMode (inputs; tunable
            // parameters in EventMode) is checked per variable.
            Call::SetVariable => matches!(
                state,
                Instantiated | InitializationMode | StepComplete | EventMode | ContinuousTimeMode
            ),
            Call::SetRealInputDerivatives => {
                matches!(state, Instantiated | InitializationMode | StepComplete)
            }
            Call::GetRealOutputDerivatives => {
                matches!(state, StepComplete | StepFailed | Terminated | Error)
            }
            Call::DoStep => state == StepComplete,
            // Only meaningful while an asynchronous step runs, which never happens here.
            Call::CancelStep => false,
            Call::GetStatus => matches!(state, StepComplete | StepFailed | Terminated),
            Call::EnterEventMode | Call::SetTime => matches!(state, EventMode | ContinuousTimeMode),
            Call::NewDiscreteStates | Call::EnterContinuousTimeMode => state == EventMode,
            Call::CompletedIntegratorStep | Call::SetContinuousStates => {
                state == ContinuousTimeMode
            }
            Call::GetDerivatives | Call::GetEventIndicators | Call::GetContinuousStates => {
                matches!(
                    state,
                    InitializationMode | EventMode | ContinuousTimeMode | Terminated | Error
                )
            }
            Call::GetNominalsOfContinuousStates => matches!(
                state,
                Instantiated
                    | InitializationMode
                    | EventMode
                    | ContinuousTimeMode
                    | Terminated
                    | Error
            ),
        }
    }

    /// The C name in the FMI version that created the instance, for messages.
    pub(crate) fn c_name_in(self, standard: Standard) -> &'static str {
        match standard {
            Standard::Fmi2 => self.c_name(),
            Standard::Fmi3 => self.fmi3_name(),
        }
    }

    /// The FMI 3.0 function (or functions) a call stands for.
    fn fmi3_name(self) -> &'static str {
        match self {
            Call::SetDebugLogging => "fmi3SetDebugLogging",
            Call::FreeInstance => "fmi3FreeInstance",
            Call::SetupExperiment | Call::EnterInitializationMode => "fmi3EnterInitializationMode",
            Call::ExitInitializationMode => "fmi3ExitInitializationMode",
            Call::Terminate => "fmi3Terminate",
            Call::Reset => "fmi3Reset",
            Call::GetVariable => "fmi3Get{Float64,Int32,Boolean,String}",
            Call::SetVariable => "fmi3Set{Float64,Int32,Boolean,String}",
            Call::GetFmuState => "fmi3GetFMUState",
            Call::SetFmuState => "fmi3SetFMUState",
            Call::FreeFmuState => "fmi3FreeFMUState",
            Call::SerializedFmuStateSize => "fmi3SerializedFMUStateSize",
            Call::SerializeFmuState => "fmi3SerializeFMUState",
            Call::DeserializeFmuState => "fmi3DeserializeFMUState",
            Call::GetDirectionalDerivative => "fmi3GetDirectionalDerivative",
            Call::SetRealInputDerivatives => "fmi3SetRealInputDerivatives",
            Call::GetRealOutputDerivatives => "fmi3GetOutputDerivatives",
            Call::DoStep => "fmi3DoStep",
            Call::CancelStep => "fmi3CancelStep",
            Call::GetStatus => "fmi3GetNumberOf*",
            Call::EnterEventMode => "fmi3EnterEventMode",
            Call::NewDiscreteStates => "fmi3UpdateDiscreteStates",
            Call::EnterContinuousTimeMode => "fmi3EnterContinuousTimeMode",
            Call::CompletedIntegratorStep => "fmi3CompletedIntegratorStep",
            Call::SetTime => "fmi3SetTime",
            Call::SetContinuousStates => "fmi3SetContinuousStates",
            Call::GetDerivatives => "fmi3GetContinuousStateDerivatives",
            Call::GetEventIndicators => "fmi3GetEventIndicators",
            Call::GetContinuousStates => "fmi3GetContinuousStates",
            Call::GetNominalsOfContinuousStates => "fmi3GetNominalsOfContinuousStates",
        }
    }

    /// The FMI 2.0 C name, for messages.
    pub fn c_name(self) -> &'static str {
        match self {
            Call::SetDebugLogging => "fmi2SetDebugLogging",
            Call::FreeInstance => "fmi2FreeInstance",
            Call::SetupExperiment => "fmi2SetupExperiment",
            Call::EnterInitializationMode => "fmi2EnterInitializationMode",
            Call::ExitInitializationMode => "fmi2ExitInitializationMode",
            Call::Terminate => "fmi2Terminate",
            Call::Reset => "fmi2Reset",
            Call::GetVariable => "fmi2Get{Real,Integer,Boolean,String}",
            Call::SetVariable => "fmi2Set{Real,Integer,Boolean,String}",
            Call::GetFmuState => "fmi2GetFMUstate",
            Call::SetFmuState => "fmi2SetFMUstate",
            Call::FreeFmuState => "fmi2FreeFMUstate",
            Call::SerializedFmuStateSize => "fmi2SerializedFMUstateSize",
            Call::SerializeFmuState => "fmi2SerializeFMUstate",
            Call::DeserializeFmuState => "fmi2DeSerializeFMUstate",
            Call::GetDirectionalDerivative => "fmi2GetDirectionalDerivative",
            Call::SetRealInputDerivatives => "fmi2SetRealInputDerivatives",
            Call::GetRealOutputDerivatives => "fmi2GetRealOutputDerivatives",
            Call::DoStep => "fmi2DoStep",
            Call::CancelStep => "fmi2CancelStep",
            Call::GetStatus => "fmi2Get*Status",
            Call::EnterEventMode => "fmi2EnterEventMode",
            Call::NewDiscreteStates => "fmi2NewDiscreteStates",
            Call::EnterContinuousTimeMode => "fmi2EnterContinuousTimeMode",
            Call::CompletedIntegratorStep => "fmi2CompletedIntegratorStep",
            Call::SetTime => "fmi2SetTime",
            Call::SetContinuousStates => "fmi2SetContinuousStates",
            Call::GetDerivatives => "fmi2GetDerivatives",
            Call::GetEventIndicators => "fmi2GetEventIndicators",
            Call::GetContinuousStates => "fmi2GetContinuousStates",
            Call::GetNominalsOfContinuousStates => "fmi2GetNominalsOfContinuousStates",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_normal_sequence_is_allowed_and_steps_need_initialisation() {
        assert!(Call::SetupExperiment.allowed_in(FmiState::Instantiated));
        assert!(Call::EnterInitializationMode.allowed_in(FmiState::Instantiated));
        assert!(Call::ExitInitializationMode.allowed_in(FmiState::InitializationMode));
        assert!(Call::DoStep.allowed_in(FmiState::StepComplete));
        assert!(Call::Terminate.allowed_in(FmiState::StepComplete));
        assert!(!Call::DoStep.allowed_in(FmiState::Instantiated));
        assert!(!Call::DoStep.allowed_in(FmiState::InitializationMode));
        assert!(!Call::DoStep.allowed_in(FmiState::Terminated));
        assert!(!Call::DoStep.allowed_in(FmiState::Error));
        assert!(!Call::GetVariable.allowed_in(FmiState::Instantiated));
        assert!(!Call::SetVariable.allowed_in(FmiState::Terminated));
        assert!(!Call::ExitInitializationMode.allowed_in(FmiState::StepComplete));
    }

    #[test]
    fn model_exchange_calls_need_their_modes() {
        use FmiState::*;
        assert!(Call::NewDiscreteStates.allowed_in(EventMode));
        assert!(Call::EnterContinuousTimeMode.allowed_in(EventMode));
        assert!(Call::SetContinuousStates.allowed_in(ContinuousTimeMode));
        assert!(Call::CompletedIntegratorStep.allowed_in(ContinuousTimeMode));
        assert!(Call::EnterEventMode.allowed_in(ContinuousTimeMode));
        assert!(Call::GetDerivatives.allowed_in(InitializationMode));
        assert!(Call::GetNominalsOfContinuousStates.allowed_in(Instantiated));
        assert!(!Call::SetContinuousStates.allowed_in(EventMode));
        assert!(!Call::NewDiscreteStates.allowed_in(ContinuousTimeMode));
        assert!(!Call::GetDerivatives.allowed_in(Instantiated));
        assert!(!Call::SetTime.allowed_in(InitializationMode));
        // The two machines do not mix: no co-simulation step in a Model Exchange mode,
        // no Model Exchange call in a co-simulation state.
        assert!(!Call::DoStep.allowed_in(EventMode));
        assert!(!Call::DoStep.allowed_in(ContinuousTimeMode));
        assert!(!Call::SetContinuousStates.allowed_in(StepComplete));
        assert!(!Call::EnterEventMode.allowed_in(StepComplete));
    }
}
