//! What an instance reads: the model file (from `resources/`, with the FMI 3.0 matrices
//! the host set, or `model_path`), the variable table of its resources, and the
//! reference file.

use crate::{arm_info, ARM_INTERFACE};
use std::path::{Path, PathBuf};
use twolink_controller::{ModelFileContent, ReferenceTable};
use twolink_fmi2::{read_resource, FmuError, InstanceContext, Logger, ModelInfo};
use twolink_lti::StateSpaceModel;
use twolink_mpc_interface::{
    ControllerValues, INTERFACE_RESOURCE, MAX_INTERFACE_BYTES, MODEL_RESOURCE,
};

/// Largest reference file read (bytes): a table of 10 million rows of three numbers.
pub(crate) const MAX_REFERENCE_FILE_BYTES: u64 = 512 << 20;

/// Read `path` as a reference table: a regular file of bounded size (a FIFO or a device
/// would block or never end).
pub(crate) fn read_reference_file(path: &str) -> Result<String, FmuError> {
    twolink_files::read_to_string_bounded(std::path::Path::new(path), MAX_REFERENCE_FILE_BYTES)
        .map_err(|e| {
            FmuError::error(format!(
                "reference_file `{path}`: cannot read it: {}",
                e.into_reason()
            ))
        })
}

/// A reference table's text as a table with the model's columns `time, <y>_ref, …`.
pub(crate) fn parse_reference_table(
    text: &str,
    model: &StateSpaceModel,
    file: &str,
) -> Result<ReferenceTable, FmuError> {
    let columns = twolink_mpc_interface::reference_columns(model);
    let columns: Vec<&str> = columns.iter().map(String::as_str).collect();
    ReferenceTable::from_csv_str(text, &columns)
        .map_err(|e| FmuError::error(format!("reference_file `{file}`: {e}")))
}

/// The model text with its signals in this FMU's order, matched by name: a model file
/// that lists the FMU's signals in another order is reordered (its B, C, … follow their
/// names), one with other names is refused, naming both lists. A model set must list
/// them in the FMU's order (its local models share a state basis built on that order). A
/// model with other numbers of signals is left to the shape check, which says so.
pub(crate) fn in_signal_order(
    json: String,
    origin: &str,
    info: &ModelInfo,
) -> Result<String, FmuError> {
    let (outputs, inputs) = twolink_mpc_interface::signals(info);
    let Ok(content) = ModelFileContent::from_json(&json, origin) else {
        return Ok(json); // the parse error is reported by the build, with its reason
    };
    let model = content.model();
    if (&model.outputs, &model.inputs) == (&outputs, &inputs)
        || model.ny() != outputs.len()
        || model.nu() != inputs.len()
    {
        return Ok(json);
    }
    let refused = |why: &str| {
        FmuError::error(format!(
            "{origin} lists inputs {:?} and outputs {:?}; this FMU's are {inputs:?} and \
             {outputs:?} (resources/model.json): {why}",
            model.inputs, model.outputs
        ))
    };
    match &content {
        ModelFileContent::Set(_) => Err(refused(
            "a model set must list the FMU's signals in its order",
        )),
        ModelFileContent::Single(m) => m
            .with_signal_order(&inputs, &outputs)
            .map(|reordered| reordered.to_json())
            .map_err(|_| refused("the MPC matches signals by name, and these are others")),
    }
}

/// The table of `resources/model.json` and `resources/interface.json` (the arm's signal
/// table when the resources have none); the built-in arm table when there are no
/// resources or they hold no model (then `model_path` must name one).
pub(crate) fn info_from_resources(
    resources: Option<&Path>,
    log: &Logger,
) -> Result<&'static ModelInfo, FmuError> {
    let Some(dir) = resources else {
        return Ok(arm_info());
    };
    let model_path = dir.join(MODEL_RESOURCE);
    if !model_path.exists() {
        log.debug(&format!(
            "no {}: the built-in table (the arm's twolink_mpc)",
            model_path.display()
        ));
        return Ok(arm_info());
    }
    let model = twolink_lti::read_model_text(&model_path)
        .map_err(|e| FmuError::error(format!("resources/{MODEL_RESOURCE}: {e}")))?;
    let interface_path = dir.join(INTERFACE_RESOURCE);
    let interface = if interface_path.exists() {
        twolink_files::read_to_string_bounded(&interface_path, MAX_INTERFACE_BYTES)
            .map_err(|e| FmuError::error(e.to_string()))?
    } else {
        ARM_INTERFACE.to_string()
    };
    twolink_mpc_interface::table(&model, &interface).map_err(|e| {
        FmuError::error(format!(
            "the resources in {} make no MPC interface: {e}",
            dir.display()
        ))
    })
}

/// The model text an instance initialises with and where it comes from (for messages):
/// `resources/model.json`'s model with the FMI 3.0 matrices A, B, C, D when the host
/// changed any of them from its start values, else [`model_text`]. Changed matrices and
/// a `model_path` are two models: refused, naming both.
pub(crate) fn model_to_load(
    context: &InstanceContext,
    values: &ControllerValues,
) -> Result<(String, String), FmuError> {
    let changed = values.matrices_changed_from(&ControllerValues::at_start(context.info));
    if changed.is_empty() {
        return model_text(context, &values.model_path);
    }
    let names: Vec<&str> = changed.iter().map(|m| m.name()).collect();
    let names = names.join(", ");
    if !values.model_path.is_empty() {
        return Err(FmuError::error(format!(
            "model_path `{}` and the model matrices {names} (changed from their start \
             values, resources/{MODEL_RESOURCE}'s) are two models: set model_path or the \
             matrices, not both",
            values.model_path
        )));
    }
    let (text, file) = model_text(context, "")?;
    let resources_model = StateSpaceModel::from_json_str(&text, &file)
        .map_err(|e| FmuError::error(format!("{file}: {e}")))?;
    let origin = format!("model parameters {names} (set on {file}'s model)");
    let model = values
        .model_with_matrices(&resources_model)
        .map_err(|e| FmuError::error(format!("{origin}: {e}")))?;
    Ok((model.to_json(), origin))
}

/// The model text an instance initialises with and where it comes from: `model_path`,
/// or `resources/model.json` when it is empty.
pub(crate) fn model_text(
    context: &InstanceContext,
    model_path: &str,
) -> Result<(String, String), FmuError> {
    Ok(if model_path.is_empty() {
        let text = read_resource(context, MODEL_RESOURCE)?;
        (text, format!("resources/{MODEL_RESOURCE}"))
    } else {
        let path = PathBuf::from(model_path);
        // Bounded: a regular file of at most MODEL_FILE_MAX_BYTES (a FIFO or a device
        // as model_path would block the host or exhaust its memory).
        let text = twolink_lti::read_model_text(&path)
            .map_err(|e| FmuError::error(format!("model_path: {e}")))?;
        (text, path.display().to_string())
    })
}
