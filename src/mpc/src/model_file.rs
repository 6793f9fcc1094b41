//! One controller from a model file's text: a single model (`twolink identify`'s JSON)
//! gives an [`Mpc`] on it, a model set (`twolink_lti::model_set`) a gain-scheduled
//! [`Mpc`] ([`Mpc::scheduled`]) — so a host (the MPC FMU's `model_path`) switches to the
//! scheduled controller by pointing at a different file, with nothing else changed.

use crate::{Mpc, MpcError, MpcSettings};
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

impl Mpc {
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
        Self::from_content(content, s)
    }

    /// The controller of parsed content: [`Mpc::new`] for one model, [`Mpc::scheduled`]
    /// (every local model with `settings`) for a set. The one dispatch on what a model
    /// file holds.
    pub fn from_content(
        content: ModelFileContent,
        settings: MpcSettings,
    ) -> Result<Self, MpcError> {
        match content {
            ModelFileContent::Single(model) => Mpc::new(*model, settings),
            ModelFileContent::Set(set) => Mpc::scheduled(set, settings),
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
        let mut single = Mpc::from_json(&m.to_json(), "m", settings).unwrap();
        let mut scheduled = Mpc::from_json(&set.to_json(), "s", settings).unwrap();
        assert!(single.model_set().is_none());
        assert_eq!(scheduled.model_set().map(|s| s.models.len()), Some(2));
        let mut y = 0.0;
        for k in 0..40 {
            let r: Vec<f64> = (1..=10).map(|i| ((k + i) as f64 * 0.1).sin()).collect();
            let a = single.step_with_preview(&[y], &r).unwrap();
            let b = scheduled.step_with_preview(&[y], &r).unwrap();
            assert_eq!(a.u[0].to_bits(), b.u[0].to_bits(), "k = {k}");
            y = 0.9 * y + 0.1 * a.u[0];
        }
        let state = scheduled.state().clone();
        assert!(scheduled.set_state(state.clone()).is_ok());
        let mut wrong = state;
        wrong.model = 7;
        assert!(scheduled.set_state(wrong.clone()).is_err());
        assert!(single.set_state(wrong).is_err());
    }
}
