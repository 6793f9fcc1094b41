//! The variable-access rules both FMI versions apply through the one variable table:
//! lookup by value reference and type, which variables may be set in which state, the
//! value checks (NaN, ±∞, declared ranges), start values, and the all-or-nothing set.

use crate::instance::Instance;
use crate::logger::Logger;
use crate::state::FmiState;
use crate::variables::{Causality, ValueReference, VarKind, VarType, Variability, Variable};
use crate::{FmuError, InstanceContext, Model, ModelInfo};
use twolink_files::short;

/// The one rule for a value reference the table lists but the model's accessors do not
/// (impossible with `fmi2_variables!`, which generates both from one declaration).
pub(crate) fn undeclared(var: &Variable) -> FmuError {
    FmuError::error(format!(
        "`{}` (vr {}) has no accessor in the model (a bug, please report it)",
        var.name, var.vr
    ))
}

pub(crate) fn lookup(
    info: &'static ModelInfo,
    vr: ValueReference,
    ty: VarType,
) -> Result<&'static Variable, FmuError> {
    info.variable(vr, ty).ok_or_else(|| {
        FmuError::error(format!(
            "there is no {} variable with value reference {vr}",
            ty.as_str()
        ))
    })
}

/// The FMI 2.0 rules on which variables may be set when (section 2.2.7).
pub(crate) fn check_settable(var: &Variable, state: FmiState) -> Result<(), FmuError> {
    let before_init = matches!(state, FmiState::Instantiated | FmiState::InitializationMode);
    let ok = match (var.causality, var.variability) {
        (_, Variability::Constant) => false,
        (Causality::Input, _) => true,
        // Tunable: between steps, or at events in Model Exchange (not while integrating).
        (Causality::Parameter, Variability::Tunable) => state != FmiState::ContinuousTimeMode,
        (Causality::Parameter, _) => before_init,
        (
            Causality::Output
            | Causality::CalculatedParameter
            | Causality::Local
            | Causality::Independent,
            _,
        ) => false,
    };
    if ok {
        return Ok(());
    }
    let what = match (var.causality, var.variability) {
        (Causality::Parameter, Variability::Fixed) => {
            "a fixed parameter, which can only be set before Initialization Mode ends"
        }
        (Causality::Output, _) => "an output, which the FMU computes",
        (Causality::CalculatedParameter, _) => "a calculated parameter",
        (_, Variability::Constant) => "a constant",
        _ => "not settable",
    };
    Err(FmuError::error(format!(
        "cannot set `{}` (vr {}): it is {what}",
        var.name, var.vr
    )))
}

pub(crate) fn check_real_value(var: &Variable, value: f64) -> Result<(), FmuError> {
    let VarKind::Real {
        accepts_infinity,
        min,
        max,
        ..
    } = var.kind
    else {
        return Ok(());
    };
    if value.is_nan() || (value.is_infinite() && !accepts_infinity) {
        return Err(FmuError::error(format!(
            "`{}` (vr {}) was set to {}; it must be a finite number",
            var.name,
            var.vr,
            short(value)
        )));
    }
    if min.is_some_and(|m| value < m) || max.is_some_and(|m| value > m) {
        return Err(FmuError::error(format!(
            "`{}` (vr {}) = {} is outside its declared range [{}, {}]",
            var.name,
            var.vr,
            short(value),
            short(min.unwrap_or(f64::NEG_INFINITY)),
            short(max.unwrap_or(f64::INFINITY))
        )));
    }
    Ok(())
}

/// Let the model update feed-through outputs before a read (only after initialisation).
pub(crate) fn refresh_outputs<M: Model>(inst: &mut Instance<M>) -> Result<(), FmuError> {
    if matches!(
        inst.state,
        FmiState::StepComplete | FmiState::EventMode | FmiState::ContinuousTimeMode
    ) {
        inst.model.update_outputs(inst.clock.now(), &inst.logger)?;
    }
    Ok(())
}

/// Apply the table's start values, the FMI 3.0-only variables' too (at instantiation
/// and reset).
pub(crate) fn apply_start_values<M: Model>(
    info: &ModelInfo,
    model: &mut M,
) -> Result<(), FmuError> {
    for var in info.all_variables() {
        match var.kind {
            VarKind::Real { start: Some(s), .. } => model.set_real(var.vr, s),
            VarKind::Integer { start: Some(s), .. } => model.set_integer(var.vr, s),
            VarKind::Boolean { start: Some(s) } => model.set_boolean(var.vr, s),
            VarKind::String { start: Some(s) } => model.set_string(var.vr, s),
            _ => true,
        }
        .then_some(())
        .ok_or_else(|| undeclared(var))?;
    }
    Ok(())
}

pub(crate) fn fresh_model<M: Model>(
    context: &InstanceContext,
    logger: &Logger,
) -> Result<M, FmuError> {
    let mut model = M::instantiate(context, logger)?;
    apply_start_values(context.info, &mut model)?;
    Ok(model)
}

/// Check every (vr, value) pair first, then apply: a rejected call changes nothing.
pub(crate) fn set_all<M: Model, T: Copy>(
    inst: &mut Instance<M>,
    vrs: &[ValueReference],
    values: &[T],
    ty: VarType,
    check: impl Fn(&Variable, T) -> Result<(), FmuError>,
    mut apply: impl FnMut(&mut M, ValueReference, T) -> bool,
) -> Result<(), FmuError> {
    for (&vr, &v) in vrs.iter().zip(values) {
        let var = lookup(inst.context.info, vr, ty)?;
        check_settable(var, inst.state)?;
        check(var, v)?;
    }
    for (&vr, &v) in vrs.iter().zip(values) {
        if !apply(&mut inst.model, vr, v) {
            return Err(undeclared(lookup(inst.context.info, vr, ty)?));
        }
    }
    Ok(())
}
