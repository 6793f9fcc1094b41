//! The checks of a restored FMU state beyond the table's: the hidden fields against the
//! model text the state carries.

use crate::resources::MAX_REFERENCE_FILE_BYTES;
use crate::{ControllerFmu, MAX_MODEL_TEXT_BYTES};
use twolink_controller::{DisturbanceModel, MpcState, ReferenceTable};
use twolink_fmi2::RestoredState;
use twolink_mpc_interface::ModelMatrix;

impl ControllerFmu {
    /// The hidden fields of a restored state, against the model text it carries: the
    /// counters agree with the time (samples are counted from t0), the controller
    /// states have the model's lengths and finite entries, and the controller the state
    /// implies fits the memory budget.
    pub(crate) fn check_hidden_fields(&self, restored: &RestoredState) -> Result<(), String> {
        let Some(json) = &self.model_json else {
            if restored.initialized == Some(true) {
                return Err("an initialised state without a model".into());
            }
            if self.samples_done != 0 || self.pending.is_some() || self.controller_state.is_some() {
                return Err("controller state present before initialisation".into());
            }
            return Ok(());
        };
        if restored.initialized == Some(false) {
            return Err("a model is loaded, but the state is before initialisation".into());
        }
        self.check_preview_input()?;
        if json.len() > MAX_MODEL_TEXT_BYTES {
            return Err(format!(
                "the model text is {} bytes, more than {MAX_MODEL_TEXT_BYTES}",
                json.len()
            ));
        }
        if self.start_time != restored.start_time {
            return Err(format!(
                "the controller's start time {} differs from the FMU's {}",
                self.start_time, restored.start_time
            ));
        }
        let (content, settings) = self
            .checked_settings(json, "restored model")
            .map_err(|e| e.message)?;
        let (model, local_models) = (content.model(), content.local_models());
        // One integrator per output, or per input with input disturbances.
        let disturbances = match settings.estimator.disturbance_model {
            DisturbanceModel::Input => model.nu(),
            _ => model.ny(),
        };
        let (n, nu) = (model.nx() + disturbances, model.nu());
        if let Some(text) = &self.reference_text {
            if text.len() as u64 > MAX_REFERENCE_FILE_BYTES {
                return Err(format!(
                    "the reference table is {} bytes, more than {MAX_REFERENCE_FILE_BYTES}",
                    text.len()
                ));
            }
            let columns = twolink_mpc_interface::reference_columns(model);
            let columns: Vec<&str> = columns.iter().map(String::as_str).collect();
            ReferenceTable::from_csv_str(text, &columns)
                .map_err(|e| format!("the reference table: {e}"))?;
        }
        // Every per-signal vector has the model's length (the table's variables, which
        // the glue has read back, are at most these).
        let ny = model.ny();
        // The measurements, the references and the preview rows, as a pending sample
        // keeps them too.
        let inputs = (2 + twolink_mpc_interface::PREVIEW_ROWS) * ny;
        let lengths = [
            ("wy", self.values.wy.len(), ny),
            ("y_min", self.values.y_min.len(), ny),
            ("y_max", self.values.y_max.len(), ny),
            ("y_scale", self.values.y_scale.len(), ny),
            ("reference_now", self.values.reference_now.len(), ny),
            ("inputs", self.values.inputs.len(), inputs),
            ("wu", self.values.wu.len(), nu),
            ("wdu", self.values.wdu.len(), nu),
            ("u_min", self.values.u_min.len(), nu),
            ("u_max", self.values.u_max.len(), nu),
            ("du_max", self.values.du_max.len(), nu),
            ("u_scale", self.values.u_scale.len(), nu),
            ("u_start", self.values.u_start.len(), nu),
            ("u", self.values.u.len(), nu),
        ];
        // The FMI 3.0 model matrices have the shapes of the values' own layout (the
        // table's; model_path may load a model of another order).
        let layout = self.values.layout();
        if layout.nx > twolink_mpc_interface::MAX_STATES {
            return Err(format!(
                "the model matrices are for {} states, more than {}",
                layout.nx,
                twolink_mpc_interface::MAX_STATES
            ));
        }
        let matrices = ModelMatrix::ALL.map(|m| {
            let (rows, columns) = m.shape(&layout);
            (
                m.name(),
                self.values.matrices[m as usize].len(),
                rows * columns,
            )
        });
        if let Some((what, got, want)) = lengths
            .iter()
            .chain(&matrices)
            .find(|(_, got, want)| got != want)
        {
            return Err(format!("{what} has {got} entries, the model needs {want}"));
        }
        if let Some(v) = self.values.reference_now.iter().find(|v| !v.is_finite()) {
            return Err(format!("the active reference {v} is not finite"));
        }
        let check_state = |what: &str, state: &MpcState, steps: u64| {
            if state.model >= local_models {
                return Err(format!(
                    "{what} is held by local model {}, the model file has {local_models}",
                    state.model
                ));
            }
            if state.x_predicted.len() != n || state.u_last.len() != nu {
                return Err(format!(
                    "{what} has {} + {} entries, the model needs {n} + {nu}",
                    state.x_predicted.len(),
                    state.u_last.len()
                ));
            }
            if let Some(v) = state
                .x_predicted
                .iter()
                .chain(&state.u_last)
                .find(|v| !v.is_finite())
            {
                return Err(format!("{what} has a non-finite entry {v}"));
            }
            if state.steps != steps {
                return Err(format!(
                    "{what} counts {} samples, the FMU {steps}",
                    state.steps
                ));
            }
            Ok(())
        };
        let Some(state) = &self.controller_state else {
            return Err("a model is loaded but the controller state is missing".into());
        };
        let pending = u64::from(self.pending.is_some());
        check_state(
            "the controller state",
            state,
            self.samples_done.saturating_add(pending),
        )?;
        if let Some(p) = &self.pending {
            check_state(
                "the pending sample's state",
                &p.state_before,
                self.samples_done,
            )?;
            if p.inputs.len() != inputs {
                return Err(format!(
                    "the pending sample has {} inputs, the model needs {inputs}",
                    p.inputs.len()
                ));
            }
            if let Some(v) = p.inputs.iter().find(|v| !v.is_finite()) {
                return Err(format!("the pending sample's input {v} is not finite"));
            }
        }
        if restored.initialized == Some(true) {
            let expected = self
                .sample_index_from(restored.time)
                .map_err(|e| e.message)?;
            // A step shorter than the instant tolerance after a committed sample ends at
            // the same instant as that sample: do_step has counted it (`first_sample_from`
            // never goes below samples_done), the time has not passed it.
            let (offset, tolerance) = self.offset_and_tolerance(restored.time);
            let just_committed = self.samples_done == expected + 1
                && (offset - self.sample_offset(expected)).abs() <= tolerance;
            if self.samples_done != expected && !just_committed {
                return Err(format!(
                    "{} samples done, but t = {} s is {expected} samples of Ts = {} s after \
                     the start",
                    self.samples_done, restored.time, self.values.ts
                ));
            }
        }
        Ok(())
    }
}
