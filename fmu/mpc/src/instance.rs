//! One MPC FMU instance: the table's values, the controller built from the model file,
//! and one controller sample on the current inputs (timing in `sampling`, restored
//! states in `restore`).

use crate::{resources, stdout_buffer, MEMORY_BUDGET_BYTES};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use twolink_controller::{ModelFileContent, Mpc, MpcSettings, MpcState, ReferenceTable};
use twolink_fmi2::{FmuError, Logger, ValueReference, Variables};
use twolink_mpc_interface::{ControllerValues, PREVIEW, PREVIEW_INPUT, PREVIEW_ROWS};

/// The controller object (an `Mpc` on one model or on a model set) is
/// rebuilt (not cloned) after an FMU state is restored: it holds Clarabel workspaces. Its
/// dynamic state lives in `ControllerFmu::controller_state`.
#[derive(Default)]
pub(crate) struct Runtime(pub(crate) Option<Box<Mpc>>);

impl Clone for Runtime {
    fn clone(&self) -> Self {
        Runtime(None)
    }
}

/// The move computed for the current sample instant, not yet committed.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct Pending {
    pub(crate) inputs: Vec<f64>,
    /// The controller state before this sample, to recompute if the inputs change.
    pub(crate) state_before: MpcState,
}

#[derive(Clone, Serialize, Deserialize)]
pub struct ControllerFmu {
    /// Every value of the table: parameters, inputs and outputs.
    pub(crate) values: ControllerValues,
    // timing and controller state
    pub(crate) start_time: f64,
    pub(crate) samples_done: u64,
    pub(crate) pending: Option<Pending>,
    /// Which local model holds the estimate (always 0 for a single model file) and its
    /// estimator state.
    pub(crate) controller_state: Option<MpcState>,
    /// The model (or model-set) text as loaded, so a restored state can rebuild the
    /// controller.
    pub(crate) model_json: Option<String>,
    /// The reference table's text as read (`reference_file`), so a restored state can
    /// rebuild the table.
    pub(crate) reference_text: Option<String>,
    #[serde(skip)]
    pub(crate) reference_table: Option<Arc<ReferenceTable>>,
    #[serde(skip)]
    pub(crate) runtime: Runtime,
}

impl ControllerFmu {
    /// The FMI 3.0 preview input's requirements: the `Np` its rows are sized for, and no
    /// second preview source.
    pub(crate) fn check_preview_input(&self) -> Result<(), String> {
        if !self.values.preview_input {
            return Ok(());
        }
        if !self.values.reference_file.is_empty() {
            return Err(format!(
                "{PREVIEW_INPUT} = true and reference_file `{}` are two reference previews: \
                 set one",
                self.values.reference_file
            ));
        }
        if usize::try_from(self.values.np) != Ok(PREVIEW_ROWS) {
            return Err(format!(
                "{PREVIEW_INPUT} = true needs Np = {PREVIEW_ROWS} ({PREVIEW} has {PREVIEW_ROWS} \
                 rows, one per prediction step), but Np = {}: set Np = {PREVIEW_ROWS} or \
                 {PREVIEW_INPUT} = false",
                self.values.np
            ));
        }
        Ok(())
    }

    pub(crate) fn build(&self, json: &str, origin: &str) -> Result<Mpc, FmuError> {
        let (content, settings) = self.checked_settings(json, origin)?;
        // Before the solver's print target initialises std's stdout (stdout_buffer).
        stdout_buffer::initialise();
        Mpc::from_content(content, settings).map_err(|e| FmuError::error(format!("{origin}: {e}")))
    }

    /// The model file or model set in `json` and the controller settings for it (from
    /// its first local model), checked (shapes, the settings' rules, the memory budget)
    /// without building anything large.
    pub(crate) fn checked_settings(
        &self,
        json: &str,
        origin: &str,
    ) -> Result<(ModelFileContent, MpcSettings), FmuError> {
        self.values.disturbance().map_err(FmuError::error)?;
        let content = ModelFileContent::from_json(json, origin).map_err(|e| {
            // Every refusal names the file (a parse error does already).
            let reason = e.to_string();
            if reason.contains(origin) {
                FmuError::error(format!("model: {reason}"))
            } else {
                FmuError::error(format!("model {origin}: {reason}"))
            }
        })?;
        let (model, local_models) = (content.model(), content.local_models());
        let layout = self.values.layout();
        if model.nu() != layout.nu || model.ny() != layout.ny {
            let what = match content {
                ModelFileContent::Set(_) => "model set",
                ModelFileContent::Single(_) => "model",
            };
            return Err(FmuError::error(format!(
                "{what} {origin} has {} inputs and {} outputs; this FMU's variables are for {} \
                 and {} (the model of its resources/model.json)",
                model.nu(),
                model.ny(),
                layout.nu,
                layout.ny
            )));
        }
        let settings = self
            .values
            .controller_settings(model)
            .map_err(FmuError::error)?;
        // Size the condensed QP before building it: an allocation that cannot succeed
        // aborts the host, which no error handling can catch. A model set builds one
        // controller per local model, so each gets its share of the budget.
        let budget = MEMORY_BUDGET_BYTES / local_models as u64;
        settings
            .check_memory_budget(model.nx(), model.nu(), model.ny(), budget)
            .map_err(|e| {
                let share = if local_models > 1 {
                    format!(
                        " (the share of each of the set's {local_models} local controllers \
                         in the instance's budget of {})",
                        twolink_lti::message::bytes(MEMORY_BUDGET_BYTES)
                    )
                } else {
                    String::new()
                };
                FmuError::error(format!("{origin}: {e}{share}"))
            })?;
        settings
            .validate(model.nu(), model.ny())
            .map_err(|e| FmuError::error(format!("{origin}: {e}")))?;
        Ok((content, settings))
    }

    /// The controller, rebuilt from the stored model text and state after a restore.
    pub(crate) fn controller(&mut self) -> Result<&mut Mpc, FmuError> {
        if self.runtime.0.is_none() {
            let json = self
                .model_json
                .clone()
                .ok_or_else(|| FmuError::error("no model loaded"))?;
            let mut mpc = self.build(&json, "restored model")?;
            if let Some(state) = self.controller_state.clone() {
                mpc.set_state(state)
                    .map_err(|e| FmuError::error(format!("restored controller state: {e}")))?;
            }
            self.runtime.0 = Some(Box::new(mpc));
        }
        Ok(self.runtime.0.as_mut().expect("just built"))
    }

    /// The reference table, parsed again from its stored text after a restore.
    pub(crate) fn table(&mut self) -> Result<Option<Arc<ReferenceTable>>, FmuError> {
        if self.reference_table.is_none() {
            if let Some(text) = self.reference_text.clone() {
                let model = self.controller()?.model().clone();
                let table =
                    resources::parse_reference_table(&text, &model, &self.values.reference_file)?;
                self.reference_table = Some(Arc::new(table));
            }
        }
        Ok(self.reference_table.clone())
    }

    /// The references of sample `k`: writes the reference at `t_k` (shown as
    /// `q*_ref_active`) into `reference_now` and returns the rows the QP tracks — the
    /// table at `t_(k+i)`, i = 1..Np, with preview; its value at `t_k`, held, without;
    /// the `r_preview` rows with `preview_input` (FMI 3.0: row i for `t_(k+i)` too, as
    /// the master set them; `reference_now` is then the q*_ref inputs); `None` otherwise,
    /// where the QP tracks `reference_now` (the q*_ref inputs), held.
    pub(crate) fn references(&mut self, sample: u64) -> Result<Option<Vec<f64>>, FmuError> {
        let time = self.sample_time(sample);
        let ny = self.values.layout().ny;
        let Some(table) = self.table()? else {
            // No table: the reference is the input, copied into the existing buffer
            // (this runs every sample; no allocation).
            let (inputs, now) = (&self.values.inputs, &mut self.values.reference_now);
            now.clear();
            now.extend_from_slice(&inputs[ny..2 * ny]);
            return Ok(self
                .values
                .preview_input
                .then(|| self.values.preview_rows().to_vec()));
        };
        let sampled = table.sample(time);
        self.values.reference_now.clear();
        self.values.reference_now.extend_from_slice(&sampled[..ny]);
        if self.values.preview {
            let np = usize::try_from(self.values.np).unwrap_or(1).max(1);
            Ok(Some(table.preview_rows(
                self.start_time,
                self.values.ts,
                sample,
                np,
            )))
        } else {
            Ok(Some(sampled))
        }
    }
}

impl ControllerFmu {
    /// Compute (or recompute) the move of the current sample from the current inputs.
    pub(crate) fn ensure_pending(&mut self, log: &Logger) -> Result<(), FmuError> {
        if self
            .pending
            .as_ref()
            .is_some_and(|p| p.inputs == self.values.inputs)
        {
            return Ok(());
        }
        let restore = self.pending.take();
        let mpc = self.controller()?;
        // The previous sample's input buffer is reused: this runs once per sample.
        let mut inputs = Vec::new();
        if let Some(previous) = restore {
            mpc.set_state(previous.state_before)
                .map_err(|e| FmuError::error(format!("controller state: {e}")))?;
            inputs = previous.inputs;
        }
        let state_before = mpc.state().clone();
        inputs.clone_from(&self.values.inputs);
        self.run_sample(log)?;
        self.pending = Some(Pending {
            inputs,
            state_before,
        });
        Ok(())
    }

    /// One controller sample on the current inputs: the estimator advances and the move
    /// becomes the output.
    pub(crate) fn run_sample(&mut self, log: &Logger) -> Result<(), FmuError> {
        let sample = self.samples_done;
        let table_reference = self.references(sample)?;
        let start_at_rest = sample == 0 && self.values.start_at_rest;
        let ny = self.values.layout().ny;
        // Moved out for the call (the controller borrows `self` mutably) and put back
        // below whatever the outcome, instead of cloned every sample.
        let (inputs, u_start) = (
            std::mem::take(&mut self.values.inputs),
            std::mem::take(&mut self.values.u_start),
        );
        let reference_now = std::mem::take(&mut self.values.reference_now);
        let reference = table_reference.as_deref().unwrap_or(&reference_now);
        let stepped = self.controller().and_then(|mpc| {
            if start_at_rest {
                mpc.start_at_rest(&inputs[..ny], &u_start)
                    .map_err(|e| FmuError::error(format!("start_at_rest: {e}")))?;
            } else if sample == 0 {
                // An integrating plant rests wherever it is (no-op for other models).
                mpc.start_from_measurement(&inputs[..ny])
                    .map_err(|e| FmuError::error(format!("start: {e}")))?;
            }
            mpc.step_with_preview(&inputs[..ny], reference)
                .map_err(|e| FmuError::error(e.to_string()))
        });
        (
            self.values.inputs,
            self.values.u_start,
            self.values.reference_now,
        ) = (inputs, u_start, reference_now);
        let step = stepped?;
        let mpc = self.controller()?;
        let state = mpc.state().clone();
        if let Some(warning) = &step.warning {
            log.warning(&format!("sample {sample}: {warning}"));
        }
        self.controller_state = Some(state);
        self.values.show(&step);
        Ok(())
    }
}

/// The table's accessors are the values' ([`ControllerValues`]).
impl Variables for ControllerFmu {
    fn get_real(&self, vr: ValueReference) -> Option<f64> {
        self.values.get_real(vr)
    }
    fn set_real(&mut self, vr: ValueReference, value: f64) -> bool {
        self.values.set_real(vr, value)
    }
    fn get_integer(&self, vr: ValueReference) -> Option<i32> {
        self.values.get_integer(vr)
    }
    fn set_integer(&mut self, vr: ValueReference, value: i32) -> bool {
        self.values.set_integer(vr, value)
    }
    fn get_boolean(&self, vr: ValueReference) -> Option<bool> {
        self.values.get_boolean(vr)
    }
    fn set_boolean(&mut self, vr: ValueReference, value: bool) -> bool {
        self.values.set_boolean(vr, value)
    }
    fn get_string(&self, vr: ValueReference) -> Option<String> {
        self.values.get_string(vr)
    }
    fn set_string(&mut self, vr: ValueReference, value: &str) -> bool {
        self.values.set_string(vr, value)
    }
}
