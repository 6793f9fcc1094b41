//! A *model set*: local linear models identified at several operating points, in one
//! JSON file, for a gain-scheduled (linear time-varying) MPC.
//!
//! Each entry holds a [`StateSpaceModel`] (the file schema of [`ModelFile`]), its
//! operating point — the pose `q` (the outputs) and the torque `tau` measured holding the
//! plant there — the state at that operating point in the set's common state basis
//! (`state_offset`) and the validation fit of the local identification.
//!
//! # Common state basis
//! A scheduled controller switches between the local models along a path, and its state
//! estimate must mean the same thing in every one of them. Identified models have
//! arbitrary state bases, so [`to_output_coordinates`] realises each one in *output
//! coordinates*: `x̃ = O x` with `O = [C; CA; …]` (the first `nx` rows of the
//! observability matrix, square when `nx` is a multiple of `ny`), `C̃ = [I 0 …]`, with
//! the absolute state `w = x̃ + state_offset`, block `i` of the offset
//! `y0 − Σ_{l<i} C A^l B u0`. Then block `i` of `w` is the output `i` samples ahead if
//! the *absolute* input were zero from now on — `y[k]`, `y[k+1] − CB u[k]`, … — the same
//! physical quantity in every local model (to first order), so the estimate carries over
//! when the schedule switches. (The offset `[y0; y0; …]` alone would make block 1 the
//! output under each model's own `u0`: two models' estimates of one arm state would then
//! differ by `CB (u0_m − u0_j)`, ≈ 3e-3 rad for 500 N·m on the arm — a velocity error
//! of 0.06 rad/s at every switch.)
//!
//! ```text
//! { "format": "twolink-model-set", "version": 1,
//!   "models": [ { "q": [..], "tau": [..], "state_offset": [..], "fit_percent": [..],
//!                 "model": { <model file> } }, … ],
//!   "provenance": { … } }
//! ```

use crate::{message, read_model_text, FileMetrics, ModelError, ModelFile, StateSpaceModel};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The `format` tag of a model-set file (what tells it from a single model file).
pub const MODEL_SET_FORMAT: &str = "twolink-model-set";
/// Largest condition number of the observability matrix [`to_output_coordinates`]
/// accepts: beyond it the transformed matrices lose more than ~8 of 16 digits.
pub const MAX_OUTPUT_BASIS_CONDITION: f64 = 1e8;

/// One local model of a set and where it holds.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalModel {
    /// Operating pose (one value per output), the scheduling variable.
    pub q: Vec<f64>,
    /// Torque measured holding the plant at `q` (one value per input).
    pub tau: Vec<f64>,
    /// The absolute state at the operating point in the set's common basis (length nx):
    /// the model's deviation state is `x_abs − state_offset`.
    pub state_offset: Vec<f64>,
    /// Validation simulation fit of the local identification (%, per output; may be
    /// empty).
    pub fit_percent: Vec<f64>,
    pub model: StateSpaceModel,
}

/// Local models sharing one state basis, sample time and signal names.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSet {
    pub models: Vec<LocalModel>,
    pub provenance: Option<serde_json::Value>,
}

#[derive(Serialize, Deserialize)]
struct LocalModelFile {
    q: Vec<f64>,
    tau: Vec<f64>,
    state_offset: Vec<f64>,
    #[serde(default)]
    fit_percent: Vec<f64>,
    model: ModelFile,
}

#[derive(Serialize, Deserialize)]
struct ModelSetFile {
    format: String,
    version: u32,
    models: Vec<LocalModelFile>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    provenance: Option<serde_json::Value>,
}

fn invalid(what: String) -> ModelError {
    ModelError::Invalid { what }
}

impl ModelSet {
    /// A set from its models, validated (see [`ModelSet::validate`]).
    pub fn new(
        models: Vec<LocalModel>,
        provenance: Option<serde_json::Value>,
    ) -> Result<Self, ModelError> {
        let set = ModelSet { models, provenance };
        set.validate()?;
        Ok(set)
    }

    /// At least one model; every model with the first one's sample time, sizes and signal
    /// names; operating points and state offsets of the right lengths and finite.
    pub fn validate(&self) -> Result<(), ModelError> {
        let first = &self
            .models
            .first()
            .ok_or_else(|| invalid("no local models in the model set".into()))?
            .model;
        for (i, local) in self.models.iter().enumerate() {
            let m = &local.model;
            if m.ts != first.ts
                || m.nx() != first.nx()
                || m.nu() != first.nu()
                || m.ny() != first.ny()
                || m.inputs != first.inputs
                || m.outputs != first.outputs
            {
                return Err(invalid(format!(
                    "local model {i} differs from model 0 in sample time, sizes or signal names"
                )));
            }
            let lengths = [
                ("q", local.q.len(), m.ny()),
                ("tau", local.tau.len(), m.nu()),
                ("state_offset", local.state_offset.len(), m.nx()),
            ];
            for (what, found, expected) in lengths {
                if found != expected {
                    return Err(invalid(format!(
                        "local model {i}: `{what}` has {found} entries, expected {expected}"
                    )));
                }
            }
            let values = local.q.iter().chain(&local.tau).chain(&local.state_offset);
            if values.clone().any(|v| !v.is_finite()) {
                return Err(invalid(format!(
                    "local model {i}: a non-finite operating point or state offset"
                )));
            }
        }
        Ok(())
    }

    /// Parse and validate model-set JSON (`origin` names it in errors).
    pub fn from_json_str(text: &str, origin: &str) -> Result<Self, ModelError> {
        let file: ModelSetFile = serde_json::from_str(text).map_err(|e| ModelError::Json {
            path: origin.to_string(),
            message: message::elide_middle(&e.to_string(), 3 * message::EXCERPT_MAX_CHARS),
        })?;
        if file.format != MODEL_SET_FORMAT || file.version != 1 {
            return Err(invalid(format!(
                "format `{}` version {} (expected `{MODEL_SET_FORMAT}` version 1)",
                message::elide_middle(&file.format, 80),
                file.version
            )));
        }
        let models = file
            .models
            .into_iter()
            .map(|l| {
                Ok(LocalModel {
                    q: l.q,
                    tau: l.tau,
                    state_offset: l.state_offset,
                    fit_percent: l.fit_percent,
                    model: StateSpaceModel::try_from(l.model)?,
                })
            })
            .collect::<Result<Vec<_>, ModelError>>()?;
        Self::new(models, file.provenance)
    }

    /// Whether `text` is a model-set file (its `format` tag), not a single model.
    pub fn is_model_set_json(text: &str) -> bool {
        #[derive(Deserialize)]
        struct Tag {
            format: Option<String>,
        }
        serde_json::from_str::<Tag>(text)
            .ok()
            .and_then(|t| t.format)
            .is_some_and(|f| f == MODEL_SET_FORMAT)
    }

    /// Read a model-set file (a regular file of bounded size, as a model file).
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let text = read_model_text(path)?;
        Self::from_json_str(&text, &path.display().to_string())
    }

    /// Pretty JSON (round-trips every f64 bit for bit).
    pub fn to_json(&self) -> String {
        let file = ModelSetFile {
            format: MODEL_SET_FORMAT.into(),
            version: 1,
            models: self
                .models
                .iter()
                .map(|l| LocalModelFile {
                    q: l.q.clone(),
                    tau: l.tau.clone(),
                    state_offset: l.state_offset.clone(),
                    fit_percent: l.fit_percent.clone(),
                    model: ModelFile::from(&l.model),
                })
                .collect(),
            provenance: self.provenance.clone(),
        };
        serde_json::to_string_pretty(&file).expect("model set serialises")
    }

    /// Write the JSON atomically (temporary file, then rename).
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let io = |source| ModelError::Write {
            path: path.display().to_string(),
            source,
        };
        twolink_files::write_atomic(path, self.to_json().as_bytes())
            .map_err(|e| io(e.into_reason()))
    }

    /// Index of the model whose operating pose is nearest to `pose` (Euclidean; the
    /// first one on a tie).
    pub fn nearest(&self, pose: &[f64]) -> usize {
        nearest_pose(self.models.iter().map(|l| &l.q[..]), pose)
    }
}

/// Index of the pose of `poses` nearest to `pose` (Euclidean; the first one on a tie; 0
/// when there is none or every distance is NaN): [`ModelSet::nearest`] on poses stored
/// elsewhere, e.g. contiguously.
pub fn nearest_pose<'a>(poses: impl Iterator<Item = &'a [f64]>, pose: &[f64]) -> usize {
    let distance = |q: &[f64]| -> f64 { q.iter().zip(pose).map(|(a, b)| (a - b).powi(2)).sum() };
    let mut best = (0, f64::INFINITY);
    for (i, q) in poses.enumerate() {
        let d = distance(q);
        if d < best.1 {
            best = (i, d);
        }
    }
    best.0
}

/// [`nearest_pose`] on poses stored row after row in `rows` (`pose.len()` entries each):
/// the same distances and the same tie rule, with a loop for two coordinates (the
/// joint angles) that keeps both in registers; a physics model set has a pose per
/// reference sample and is searched several times a sample.
pub fn nearest_row(rows: &[f64], pose: &[f64]) -> usize {
    if let [p0, p1] = *pose {
        let mut best = (0, f64::INFINITY);
        for (i, q) in rows.chunks_exact(2).enumerate() {
            // (a − b)² summed from the first coordinate on, as `nearest_pose`.
            let d = (q[0] - p0).powi(2) + (q[1] - p1).powi(2);
            if d < best.1 {
                best = (i, d);
            }
        }
        return best.0;
    }
    nearest_pose(rows.chunks_exact(pose.len().max(1)), pose)
}

/// `model` realised in output coordinates `x̃ = O x`, `O = [C; CA; …]` (first nx rows),
/// with the state offset of [`LocalModel::state_offset`] (block `i`: `y0 − Σ_{l<i} C A^l
/// B u0`, see the module documentation), and the condition
/// number of `O`. Errors when `nx` is not a multiple of `ny` (`O` not square) or `O` is
/// singular or worse conditioned than [`MAX_OUTPUT_BASIS_CONDITION`]. `x0` and the
/// innovation gain are transformed along; D, offsets, spans and metrics are unchanged.
pub fn to_output_coordinates(
    model: &StateSpaceModel,
) -> Result<(StateSpaceModel, Vec<f64>, f64), ModelError> {
    let (nx, ny) = (model.nx(), model.ny());
    if !nx.is_multiple_of(ny) {
        return Err(invalid(format!(
            "{nx} states for {ny} outputs: output coordinates need nx to be a multiple of ny"
        )));
    }
    let mut o = DMatrix::zeros(nx, nx);
    let mut block = model.c.clone();
    for i in 0..nx / ny {
        o.view_mut((i * ny, 0), (ny, nx)).copy_from(&block);
        block = &block * &model.a;
    }
    let sv = crate::bounded::svd(&o, false, false)
        .map_err(|e| invalid(format!("the observability matrix [C; CA; …]: {e}")))?
        .singular_values;
    let condition = sv.max() / sv.min();
    if !(condition.is_finite() && condition <= MAX_OUTPUT_BASIS_CONDITION) {
        return Err(invalid(format!(
            "an observability matrix [C; CA; …] of condition {condition:e}: output \
             coordinates would lose too many digits"
        )));
    }
    let o_inv = o
        .clone()
        .try_inverse()
        .ok_or_else(|| invalid("a singular observability matrix [C; CA; …]".into()))?;
    let mut out = model.clone();
    out.a = &o * &model.a * &o_inv;
    out.b = &o * &model.b;
    out.c = &model.c * &o_inv;
    out.x0 = model.x0.as_ref().map(|x| &o * x);
    out.k = model.k.as_ref().map(|k| &o * k);
    let mut offset = Vec::with_capacity(nx);
    let mut input_response = DVector::zeros(ny); // Σ_{l<i} C A^l B u0
    let mut c_a_pow = model.c.clone(); // C A^l
    for _ in 0..nx / ny {
        offset.extend((&model.y0 - &input_response).iter().copied());
        input_response += &c_a_pow * &model.b * &model.u0;
        c_a_pow = &c_a_pow * &model.a;
    }
    Ok((out, offset, condition))
}

/// The metrics' validation fit of `model` (empty when it has none).
pub fn validation_fit(model: &StateSpaceModel) -> Vec<f64> {
    model
        .metrics
        .as_ref()
        .and_then(|m: &FileMetrics| m.validation.as_ref())
        .map(|v| v.fit_percent.clone())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The two-coordinate loop of `nearest_row` picks what `nearest_pose` picks: random
    /// poses on a coarse lattice (many ties), NaN coordinates, no pose at all; and the
    /// other dimensions through `nearest_pose` itself.
    #[test]
    fn nearest_row_is_nearest_pose() {
        let mut rng = twolink_testkit::Rng::new(17);
        for dims in 1..=3 {
            for _ in 0..200 {
                let count = rng.below(12);
                let coordinate = |rng: &mut twolink_testkit::Rng| {
                    if rng.chance(0.05) {
                        f64::NAN
                    } else {
                        (rng.below(5) as f64 - 2.0) * 0.5
                    }
                };
                let rows: Vec<f64> = (0..count * dims).map(|_| coordinate(&mut rng)).collect();
                let pose: Vec<f64> = (0..dims).map(|_| coordinate(&mut rng)).collect();
                assert_eq!(
                    nearest_row(&rows, &pose),
                    nearest_pose(rows.chunks_exact(dims), &pose),
                    "{rows:?} {pose:?}"
                );
            }
        }
    }

    fn model() -> StateSpaceModel {
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                0.9, 0.1, 0.0, 0.02, -0.1, 0.8, 0.05, 0.0, 0.0, 0.03, 0.7, 0.2, 0.01, 0.0, -0.2,
                0.6,
            ],
        );
        let b = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.2, 0.5, 0.0, 1.0, 0.3, -0.1]);
        let c = DMatrix::from_row_slice(2, 4, &[1.0, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0, -0.3]);
        let mut m = StateSpaceModel::new(0.05, a, b, c, DMatrix::zeros(2, 2)).unwrap();
        m.u0 = DVector::from_column_slice(&[1177.2, 1177.2]);
        m.y0 = DVector::from_column_slice(&[
            -std::f64::consts::FRAC_PI_2,
            std::f64::consts::FRAC_PI_2,
        ]);
        m
    }

    #[test]
    fn output_coordinates_keep_the_input_output_map_and_make_c_the_identity() {
        let m = model();
        let (t, offset, condition) = to_output_coordinates(&m).unwrap();
        assert!(condition < 1e3, "{condition}");
        let identity_block = DMatrix::from_row_slice(2, 4, &[1.0, 0., 0., 0., 0., 1.0, 0., 0.]);
        assert!((&t.c - identity_block).amax() < 1e-12);
        let cbu = &m.c * &m.b * &m.u0;
        assert_eq!(
            offset,
            [m.y0[0], m.y0[1], m.y0[0] - cbu[0], m.y0[1] - cbu[1]]
        );
        // Block 1 of the absolute state is the next output under zero absolute input.
        let x = DVector::from_column_slice(&[0.01, -0.02, 0.03, 0.005]);
        let mut o = DMatrix::zeros(4, 4);
        o.view_mut((0, 0), (2, 4)).copy_from(&m.c);
        o.view_mut((2, 0), (2, 4)).copy_from(&(&m.c * &m.a));
        let w = &o * &x + DVector::from_column_slice(&offset);
        let next_under_zero = &m.c * (&m.a * &x - &m.b * &m.u0) + &m.y0;
        assert!((w.rows(2, 2) - next_under_zero).amax() < 1e-12);
        // Same outputs for the same inputs (Markov parameters C A^k B).
        let u = DMatrix::from_fn(50, 2, |k, j| ((k * 7 + j * 3) % 5) as f64 - 2.0 + m.u0[j]);
        let diff = (m.simulate(&u, None) - t.simulate(&u, None)).amax();
        assert!(diff < 1e-12, "{diff}");
    }

    #[test]
    fn the_file_round_trips_bit_for_bit_and_is_recognised() {
        let (m, offset, _) = to_output_coordinates(&model()).unwrap();
        let local = |q: f64| LocalModel {
            q: vec![-1.0, q],
            tau: vec![1000.0 / 3.0, q * 7.1],
            state_offset: offset.clone(),
            fit_percent: vec![97.5, 1.0 / 3.0],
            model: m.clone(),
        };
        let set = ModelSet::new(
            vec![local(0.1), local(0.7)],
            Some(serde_json::json!({"grid": "test"})),
        )
        .unwrap();
        let text = set.to_json();
        assert!(ModelSet::is_model_set_json(&text));
        assert!(!ModelSet::is_model_set_json(&m.to_json()));
        let back = ModelSet::from_json_str(&text, "mem").unwrap();
        assert_eq!(back, set);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("set.json");
        set.save(&path).unwrap();
        assert_eq!(ModelSet::load(&path).unwrap(), set);
        assert_eq!(set.nearest(&[-1.0, 0.5]), 1);
        assert_eq!(set.nearest(&[-1.0, 0.3]), 0);
    }

    #[test]
    fn inconsistent_sets_are_refused() {
        let (m, offset, _) = to_output_coordinates(&model()).unwrap();
        let ok = LocalModel {
            q: vec![0.0, 0.0],
            tau: vec![0.0, 0.0],
            state_offset: offset,
            fit_percent: vec![],
            model: m.clone(),
        };
        assert!(ModelSet::new(vec![], None).is_err());
        let mut short = ok.clone();
        short.state_offset.pop();
        assert!(ModelSet::new(vec![ok.clone(), short], None).is_err());
        let mut other_ts = ok.clone();
        other_ts.model.ts = 0.1;
        assert!(ModelSet::new(vec![ok.clone(), other_ts], None).is_err());
        let text = ModelSet::new(vec![ok], None).unwrap().to_json();
        let wrong = text.replace(MODEL_SET_FORMAT, "other");
        assert!(ModelSet::from_json_str(&wrong, "mem").is_err());
        let odd = StateSpaceModel::new(
            0.05,
            DMatrix::identity(3, 3),
            DMatrix::zeros(3, 2),
            DMatrix::zeros(2, 3),
            DMatrix::zeros(2, 2),
        )
        .unwrap();
        assert!(to_output_coordinates(&odd).is_err());
    }
}
