//! One controller from a model file's text: a single model (`twolink identify`'s JSON)
//! gives an [`Mpc`], a model set (`twolink_lti::model_set`) a [`ScheduledMpc`] — so a
//! host (the MPC FMU's `model_path`) switches to the scheduled controller by pointing at
//! a different file, with nothing else changed.

use crate::{Mpc, MpcError, MpcSettings, MpcStep, ScheduledMpc, ScheduledState};
use twolink_lti::model_set::ModelSet;
use twolink_lti::StateSpaceModel;

/// What a model file holds, parsed and validated but not yet a controller: a host checks
/// it (sizes, memory budget) before building anything large.
#[derive(Debug, Clone)]
pub enum ModelFileContent {
    Single(Box<StateSpaceModel>),
    Set(ModelSet),
}

impl ModelFileContent {
    /// Parse `text` (`origin` names it in errors): a model set when its `format` tag says
    /// so, else a single model file.
    pub fn from_json(text: &str, origin: &str) -> Result<Self, MpcError> {
        Ok(if ModelSet::is_model_set_json(text) {
            ModelFileContent::Set(ModelSet::from_json_str(text, origin)?)
        } else {
            ModelFileContent::Single(Box::new(StateSpaceModel::from_json_str(text, origin)?))
        })
    }

    /// The model whose names, sizes and offsets describe the controller's boundary (the
    /// first local model of a set).
    pub fn model(&self) -> &StateSpaceModel {
        match self {
            ModelFileContent::Single(m) => m,
            ModelFileContent::Set(set) => &set.models[0].model,
        }
    }

    /// How many local models (1 for a single model): each gets its own controller.
    pub fn local_models(&self) -> usize {
        match self {
            ModelFileContent::Single(_) => 1,
            ModelFileContent::Set(set) => set.models.len(),
        }
    }
}

/// The controller a model file describes.
#[derive(Debug)]
pub enum FileController {
    Single(Box<Mpc>),
    Scheduled(Box<ScheduledMpc>),
}

impl FileController {
    /// Parse `text` (`origin` names it in errors) and build the controller with the
    /// settings `settings` returns for the (first) model — e.g. MATLAB's defaults from
    /// its spans, then the host's parameters.
    pub fn from_json(
        text: &str,
        origin: &str,
        settings: impl FnOnce(&StateSpaceModel) -> MpcSettings,
    ) -> Result<Self, MpcError> {
        let content = ModelFileContent::from_json(text, origin)?;
        let s = settings(content.model());
        Self::new(content, s)
    }

    /// The controller of parsed content: an [`Mpc`] for one model, a [`ScheduledMpc`]
    /// (every local model with `settings`) for a set.
    pub fn new(content: ModelFileContent, settings: MpcSettings) -> Result<Self, MpcError> {
        Ok(match content {
            ModelFileContent::Single(model) => {
                FileController::Single(Box::new(Mpc::new(*model, settings)?))
            }
            ModelFileContent::Set(set) => {
                FileController::Scheduled(Box::new(ScheduledMpc::new(set, settings)?))
            }
        })
    }

    /// The model whose names, sizes and offsets describe the controller's boundary (the
    /// first local model of a set).
    pub fn model(&self) -> &StateSpaceModel {
        match self {
            FileController::Single(m) => m.model(),
            FileController::Scheduled(m) => &m.model_set().models[0].model,
        }
    }

    pub fn settings(&self) -> &MpcSettings {
        match self {
            FileController::Single(m) => m.settings(),
            FileController::Scheduled(m) => m.settings(),
        }
    }

    pub fn ts(&self) -> f64 {
        match self {
            FileController::Single(m) => m.ts(),
            FileController::Scheduled(m) => m.ts(),
        }
    }

    /// See [`Mpc::step_with_preview`] / [`ScheduledMpc::step_with_preview`].
    pub fn step_with_preview(
        &mut self,
        measured_y: &[f64],
        reference: &[f64],
    ) -> Result<MpcStep, MpcError> {
        match self {
            FileController::Single(m) => m.step_with_preview(measured_y, reference),
            FileController::Scheduled(m) => m.step_with_preview(measured_y, reference),
        }
    }

    pub fn start_at_rest(&mut self, measured_y: &[f64], u_last: &[f64]) -> Result<(), MpcError> {
        match self {
            FileController::Single(m) => m.start_at_rest(measured_y, u_last),
            FileController::Scheduled(m) => m.start_at_rest(measured_y, u_last),
        }
    }

    /// See [`Mpc::start_from_measurement`]; a model set is left as it is (its local
    /// models are the arm's, none integrates).
    pub fn start_from_measurement(&mut self, measured_y: &[f64]) -> Result<(), MpcError> {
        match self {
            FileController::Single(m) => m.start_from_measurement(measured_y),
            FileController::Scheduled(_) => Ok(()),
        }
    }

    pub fn advance_without_measurement(&mut self, samples: u64) -> Result<(), MpcError> {
        match self {
            FileController::Single(m) => m.advance_without_measurement(samples),
            FileController::Scheduled(m) => m.advance_without_measurement(samples),
        }
    }

    /// The dynamic state (model index 0 for a single model).
    pub fn state(&self) -> ScheduledState {
        match self {
            FileController::Single(m) => ScheduledState {
                model: 0,
                local: m.state().clone(),
            },
            FileController::Scheduled(m) => m.state(),
        }
    }

    /// Restore a state from [`FileController::state`].
    pub fn set_state(&mut self, state: ScheduledState) -> Result<(), MpcError> {
        match self {
            FileController::Single(m) => {
                if state.model != 0 {
                    return Err(MpcError::InvalidState {
                        reason: format!("local model {} of a single model", state.model),
                    });
                }
                m.set_state(state.local)
            }
            FileController::Scheduled(m) => m.set_state(state),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;
    use twolink_lti::model_set::LocalModel;

    fn model() -> StateSpaceModel {
        StateSpaceModel::new(
            0.05,
            DMatrix::from_element(1, 1, 0.9),
            DMatrix::from_element(1, 1, 0.1),
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::zeros(1, 1),
        )
        .unwrap()
    }

    fn settings(m: &StateSpaceModel) -> MpcSettings {
        let mut s = MpcSettings::for_model(m);
        s.prediction_horizon = 10;
        s.control_horizon = 2;
        s
    }

    #[test]
    fn a_model_file_and_a_set_of_copies_give_the_same_moves() {
        let m = model();
        let local = |q: f64| LocalModel {
            q: vec![q],
            tau: vec![0.0],
            state_offset: vec![0.0],
            fit_percent: vec![],
            model: m.clone(),
        };
        let set = ModelSet::new(vec![local(-1.0), local(1.0)], None).unwrap();
        let mut single = FileController::from_json(&m.to_json(), "m", settings).unwrap();
        let mut scheduled = FileController::from_json(&set.to_json(), "s", settings).unwrap();
        assert!(matches!(single, FileController::Single(_)));
        assert!(matches!(scheduled, FileController::Scheduled(_)));
        let mut y = 0.0;
        for k in 0..40 {
            let r: Vec<f64> = (1..=10).map(|i| ((k + i) as f64 * 0.1).sin()).collect();
            let a = single.step_with_preview(&[y], &r).unwrap();
            let b = scheduled.step_with_preview(&[y], &r).unwrap();
            assert_eq!(a.u[0].to_bits(), b.u[0].to_bits(), "k = {k}");
            y = 0.9 * y + 0.1 * a.u[0];
        }
        let state = scheduled.state();
        assert!(scheduled.set_state(state.clone()).is_ok());
        let mut wrong = state;
        wrong.model = 7;
        assert!(scheduled.set_state(wrong.clone()).is_err());
        assert!(single.set_state(wrong).is_err());
    }
}
