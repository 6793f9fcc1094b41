//! Discrete-time linear state-space models and their JSON file format.
//!
//! This is the contract between `twolink identify` (which writes a model) and the MPC
//! (which loads one):
//!
//! ```text
//! x[k+1] = A x[k] + B (u[k] - u0)
//! y[k]   = C x[k] + D (u[k] - u0) + y0
//! ```
//!
//! `u0` and `y0` are the offsets removed before identification (the means of the
//! estimation data, or an operating point), so the model works in absolute units at its
//! boundary. Matrices are stored row-major as nested arrays.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub mod bounded;
pub mod message;
pub mod model_set;

/// Largest model file [`StateSpaceModel::load`] reads: 16 MiB. `twolink identify` writes
/// ~1 kB for an order-4 model; even an order-500 model with a Kalman gain fits in a few
/// MiB of pretty JSON. A larger file is refused from its size, without reading it.
pub const MODEL_FILE_MAX_BYTES: u64 = 16 << 20;

/// Everything that can be wrong with a model file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    #[error("cannot read model file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot write model file {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    /// `message` is serde_json's, its middle elided when long (see [`message::elide_middle`]).
    #[error("model file {path} is not valid model JSON: {message}")]
    Json { path: String, message: String },
    #[error("model matrix `{matrix}` has {found}, expected {expected}")]
    Shape {
        matrix: &'static str,
        found: String,
        expected: String,
    },
    #[error("model entry {matrix}[{row}][{col}] is not finite ({value})")]
    NonFinite {
        matrix: &'static str,
        row: usize,
        col: usize,
        value: f64,
    },
    #[error("model sample time ts = {0} must be finite and > 0")]
    SampleTime(f64),
    #[error("model has {what}")]
    Invalid { what: String },
}

/// Identification metrics as MATLAB reports them (see `twolink-sysid` for definitions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ModelMetrics {
    /// Per-output simulation fit in percent, `100 (1 - |y - ŷ| / |y - mean y|)`.
    #[serde(default)]
    pub fit_percent: Vec<f64>,
    /// Mean squared simulation error as MATLAB defines it, `(1/N) Σ e(t)ᵀ e(t)`
    /// (summed over the outputs, averaged over the N samples).
    #[serde(default)]
    pub mse: f64,
    /// Akaike's final prediction error `det(EᵀE/N) (1 + d/N) / (1 - d/N)`.
    #[serde(default)]
    pub fpe: f64,
    #[serde(default)]
    pub aic: f64,
    #[serde(default)]
    pub bic: f64,
    /// Number of estimated parameters `d` used in FPE/AIC/BIC.
    #[serde(default)]
    pub n_parameters: usize,
    /// Number of samples the metrics were computed on.
    #[serde(default)]
    pub n_samples: usize,
    /// Which data the metrics were computed on (e.g. "validation 10001..20001").
    #[serde(default)]
    pub data: String,
}

/// The model file as stored on disk (serde). Use [`StateSpaceModel`] to compute with it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelFile {
    /// Sample time in seconds.
    pub ts: f64,
    pub a: Vec<Vec<f64>>,
    pub b: Vec<Vec<f64>>,
    pub c: Vec<Vec<f64>>,
    pub d: Vec<Vec<f64>>,
    /// Input offset (removed before identification), one per input.
    pub u0: Vec<f64>,
    /// Output offset (removed before identification), one per output.
    pub y0: Vec<f64>,
    /// Input names, e.g. `["tau1", "tau2"]`.
    pub inputs: Vec<String>,
    /// Output names, e.g. `["q1", "q2"]`.
    pub outputs: Vec<String>,
    /// Span (max − min) of each input in the identification data (optional, > 0). The
    /// MPC's default scale factors: MATLAB's `ScaleFactor` "should be the span".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_span: Option<Vec<f64>>,
    /// Span (max − min) of each output in the identification data (optional, > 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_span: Option<Vec<f64>>,
    /// Initial state estimated on the estimation data (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x0: Option<Vec<f64>>,
    /// Innovation (Kalman) gain, nx × ny (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k: Option<Vec<Vec<f64>>>,
    /// Innovation covariance, ny × ny (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_cov: Option<Vec<Vec<f64>>>,
    /// Estimation and validation metrics (optional; written by `twolink identify`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub metrics: Option<FileMetrics>,
    /// Free-form provenance: method, horizon, data file, ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<serde_json::Value>,
}

/// Metrics on estimation and validation data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct FileMetrics {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimation: Option<ModelMetrics>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation: Option<ModelMetrics>,
}

/// A validated discrete-time state-space model in nalgebra form.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpaceModel {
    pub ts: f64,
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
    pub u0: DVector<f64>,
    pub y0: DVector<f64>,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    /// Span of each input / output in the identification data (see [`ModelFile`]).
    pub input_span: Option<DVector<f64>>,
    pub output_span: Option<DVector<f64>>,
    pub x0: Option<DVector<f64>>,
    pub k: Option<DMatrix<f64>>,
    pub noise_cov: Option<DMatrix<f64>>,
    pub metrics: Option<FileMetrics>,
    pub provenance: Option<serde_json::Value>,
}

fn to_matrix(
    name: &'static str,
    rows: &[Vec<f64>],
    nrows: usize,
    ncols: usize,
) -> Result<DMatrix<f64>, ModelError> {
    // An empty matrix (e.g. B of a model with no inputs) may be written as [] or [[],..].
    let shape_ok = rows.len() == nrows && rows.iter().all(|r| r.len() == ncols)
        || (nrows == 0 && rows.is_empty())
        || (ncols == 0 && rows.len() == nrows);
    if !shape_ok {
        return Err(ModelError::Shape {
            matrix: name,
            found: describe_rows(rows),
            expected: format!("{nrows} × {ncols}"),
        });
    }
    let mut m = DMatrix::zeros(nrows, ncols);
    for (i, row) in rows.iter().enumerate() {
        for (j, &v) in row.iter().enumerate() {
            if !v.is_finite() {
                return Err(ModelError::NonFinite {
                    matrix: name,
                    row: i,
                    col: j,
                    value: v,
                });
            }
            m[(i, j)] = v;
        }
    }
    Ok(m)
}

/// "3 rows × 4 columns", or for a ragged matrix the length of every row
/// ("4 rows of lengths 4, 4, 3, 4"; at most 20 listed).
fn describe_rows(rows: &[Vec<f64>]) -> String {
    let first = rows.first().map_or(0, Vec::len);
    if rows.iter().all(|r| r.len() == first) {
        return format!("{} rows × {first} columns", rows.len());
    }
    let mut lengths: Vec<String> = rows.iter().take(20).map(|r| r.len().to_string()).collect();
    if rows.len() > 20 {
        lengths.push("…".into());
    }
    format!(
        "{} rows of lengths {} (ragged)",
        rows.len(),
        lengths.join(", ")
    )
}

fn to_vector(name: &'static str, v: &[f64], n: usize) -> Result<DVector<f64>, ModelError> {
    if v.len() != n {
        return Err(ModelError::Shape {
            matrix: name,
            found: format!("{} entries", v.len()),
            expected: format!("{n} entries"),
        });
    }
    if let Some((i, &x)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(ModelError::NonFinite {
            matrix: name,
            row: i,
            col: 0,
            value: x,
        });
    }
    Ok(DVector::from_column_slice(v))
}

/// A span vector: `n` finite entries, each > 0 (a scale factor divides by it).
fn to_span(name: &'static str, v: &[f64], n: usize) -> Result<DVector<f64>, ModelError> {
    let span = to_vector(name, v, n)?;
    if let Some((i, x)) = span.iter().enumerate().find(|(_, x)| **x <= 0.0) {
        return Err(ModelError::Invalid {
            what: format!("{name}[{i}] = {x}; a span must be > 0"),
        });
    }
    Ok(span)
}

fn from_matrix(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

impl TryFrom<ModelFile> for StateSpaceModel {
    type Error = ModelError;

    fn try_from(f: ModelFile) -> Result<Self, ModelError> {
        if !(f.ts.is_finite() && f.ts > 0.0) {
            return Err(ModelError::SampleTime(f.ts));
        }
        let nx = f.a.len();
        let nu = f.u0.len();
        let ny = f.y0.len();
        if nx == 0 {
            return Err(ModelError::Invalid {
                what: "no states (A is empty)".into(),
            });
        }
        if ny == 0 {
            return Err(ModelError::Invalid {
                what: "no outputs (y0 is empty)".into(),
            });
        }
        if f.inputs.len() != nu {
            return Err(ModelError::Invalid {
                what: format!("{} input names but {nu} entries in u0", f.inputs.len()),
            });
        }
        if f.outputs.len() != ny {
            return Err(ModelError::Invalid {
                what: format!("{} output names but {ny} entries in y0", f.outputs.len()),
            });
        }
        Ok(StateSpaceModel {
            ts: f.ts,
            a: to_matrix("a", &f.a, nx, nx)?,
            b: to_matrix("b", &f.b, nx, nu)?,
            c: to_matrix("c", &f.c, ny, nx)?,
            d: to_matrix("d", &f.d, ny, nu)?,
            u0: to_vector("u0", &f.u0, nu)?,
            y0: to_vector("y0", &f.y0, ny)?,
            x0: f
                .x0
                .as_deref()
                .map(|v| to_vector("x0", v, nx))
                .transpose()?,
            k: f.k
                .as_deref()
                .map(|k| to_matrix("k", k, nx, ny))
                .transpose()?,
            noise_cov: f
                .noise_cov
                .as_deref()
                .map(|r| to_matrix("noise_cov", r, ny, ny))
                .transpose()?,
            input_span: f
                .input_span
                .as_deref()
                .map(|v| to_span("input_span", v, nu))
                .transpose()?,
            output_span: f
                .output_span
                .as_deref()
                .map(|v| to_span("output_span", v, ny))
                .transpose()?,
            inputs: f.inputs,
            outputs: f.outputs,
            metrics: f.metrics,
            provenance: f.provenance,
        })
    }
}

impl From<&StateSpaceModel> for ModelFile {
    fn from(m: &StateSpaceModel) -> Self {
        ModelFile {
            ts: m.ts,
            a: from_matrix(&m.a),
            b: from_matrix(&m.b),
            c: from_matrix(&m.c),
            d: from_matrix(&m.d),
            u0: m.u0.iter().copied().collect(),
            y0: m.y0.iter().copied().collect(),
            inputs: m.inputs.clone(),
            outputs: m.outputs.clone(),
            input_span: m.input_span.as_ref().map(|v| v.iter().copied().collect()),
            output_span: m.output_span.as_ref().map(|v| v.iter().copied().collect()),
            x0: m.x0.as_ref().map(|v| v.iter().copied().collect()),
            k: m.k.as_ref().map(from_matrix),
            noise_cov: m.noise_cov.as_ref().map(from_matrix),
            metrics: m.metrics.clone(),
            provenance: m.provenance.clone(),
        }
    }
}

impl StateSpaceModel {
    /// A model with zero offsets, default names (`u1..`, `y1..`) and no metrics.
    pub fn new(
        ts: f64,
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
    ) -> Result<Self, ModelError> {
        let nu = b.ncols();
        let ny = c.nrows();
        let file = ModelFile {
            ts,
            a: from_matrix(&a),
            b: from_matrix(&b),
            c: from_matrix(&c),
            d: from_matrix(&d),
            u0: vec![0.0; nu],
            y0: vec![0.0; ny],
            inputs: (1..=nu).map(|i| format!("u{i}")).collect(),
            outputs: (1..=ny).map(|i| format!("y{i}")).collect(),
            input_span: None,
            output_span: None,
            x0: None,
            k: None,
            noise_cov: None,
            metrics: None,
            provenance: None,
        };
        Self::try_from(file)
    }

    /// This model's boundary — sample time, offsets u0 and y0, signal names and spans —
    /// with the matrices `a`, `b`, `c`, `d` (rows, as a model file stores them), checked
    /// as a model file is: the same shapes (nx × nx, nx × nu, ny × nx, ny × nu for this
    /// model's nu and ny, nx from `a`) and finite entries. What describes this model's
    /// own matrices is left out: x0, k and noise_cov (in their state basis, of their
    /// identification), metrics and provenance (of their identification).
    pub fn with_matrices(
        &self,
        a: Vec<Vec<f64>>,
        b: Vec<Vec<f64>>,
        c: Vec<Vec<f64>>,
        d: Vec<Vec<f64>>,
    ) -> Result<Self, ModelError> {
        Self::try_from(ModelFile {
            a,
            b,
            c,
            d,
            x0: None,
            k: None,
            noise_cov: None,
            metrics: None,
            provenance: None,
            ..ModelFile::from(self)
        })
    }

    pub fn nx(&self) -> usize {
        self.a.nrows()
    }
    pub fn nu(&self) -> usize {
        self.b.ncols()
    }
    pub fn ny(&self) -> usize {
        self.c.nrows()
    }

    /// Parse and validate model JSON.
    pub fn from_json_str(text: &str, origin: &str) -> Result<Self, ModelError> {
        let file: ModelFile = serde_json::from_str(text).map_err(|e| ModelError::Json {
            path: origin.to_string(),
            // serde_json quotes offending strings in full ("invalid type: string \"…\""):
            // a 10 MB string in the file must not become a 10 MB message.
            message: message::elide_middle(&e.to_string(), 3 * message::EXCERPT_MAX_CHARS),
        })?;
        Self::try_from(file)
    }

    /// Read and validate a model JSON file: a regular file of at most
    /// [`MODEL_FILE_MAX_BYTES`] (see [`read_model_text`]).
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let text = read_model_text(path)?;
        Self::from_json_str(&text, &path.display().to_string())
    }

    /// Pretty JSON in the [`ModelFile`] schema.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&ModelFile::from(self)).expect("model serialises")
    }

    /// Write the model JSON atomically (temporary file, then rename), so a failure never
    /// leaves a partial file behind.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let io = |source| ModelError::Write {
            path: path.display().to_string(),
            source,
        };
        // JSON has no inf/NaN: serde_json would write `null`, a file that then fails to
        // load. (Matrices are finite by construction; metrics overflow for data whose
        // error covariance determinant exceeds f64, e.g. signals of magnitude 1e80.)
        if let Some((name, value)) = self.first_non_finite_metric() {
            return Err(io(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "metric {name} = {value} cannot be stored in JSON (it overflowed f64: \
                     are the signals scaled to sensible units?)"
                ),
            )));
        }
        twolink_files::write_atomic(path, self.to_json().as_bytes())
            .map_err(|e| io(e.into_reason()))
    }

    /// The first metric that is not a finite number, named as in the file.
    fn first_non_finite_metric(&self) -> Option<(String, f64)> {
        let m = self.metrics.as_ref()?;
        for (which, metrics) in [("estimation", &m.estimation), ("validation", &m.validation)] {
            let Some(x) = metrics else { continue };
            let named = [
                ("mse", x.mse),
                ("fpe", x.fpe),
                ("aic", x.aic),
                ("bic", x.bic),
            ];
            let fits = x.fit_percent.iter().map(|&f| ("fit_percent", f));
            if let Some((name, v)) = named.into_iter().chain(fits).find(|(_, v)| !v.is_finite()) {
                return Some((format!("metrics.{which}.{name}"), v));
            }
        }
        None
    }

    /// Pure simulation in absolute units: `u` is N × nu (rows are samples), returns the
    /// N × ny outputs, starting from `x0` (deviation state; zeros when `None`).
    pub fn simulate(&self, u: &DMatrix<f64>, x0: Option<&DVector<f64>>) -> DMatrix<f64> {
        assert_eq!(u.ncols(), self.nu(), "input columns");
        let mut x = x0.cloned().unwrap_or_else(|| DVector::zeros(self.nx()));
        let mut y = DMatrix::zeros(u.nrows(), self.ny());
        for k in 0..u.nrows() {
            let du = u.row(k).transpose() - &self.u0;
            let yk = &self.c * &x + &self.d * &du + &self.y0;
            y.set_row(k, &yk.transpose());
            x = &self.a * &x + &self.b * &du;
        }
        y
    }

    /// The same model with its signals in the order `inputs`, `outputs` (names), which
    /// must be the model's own in any order: the columns of B, D and the rows of C, D,
    /// the entries of u0, y0 and the spans, K's columns, the innovation covariance and
    /// the metrics' per-output fits follow their signals (the state is unchanged).
    pub fn with_signal_order(
        &self,
        inputs: &[String],
        outputs: &[String],
    ) -> Result<StateSpaceModel, ModelError> {
        let order = |wanted: &[String], own: &[String], what: &str| {
            let mut sorted_wanted = wanted.to_vec();
            let mut sorted_own = own.to_vec();
            sorted_wanted.sort();
            sorted_own.sort();
            if sorted_wanted != sorted_own {
                return Err(ModelError::Invalid {
                    what: format!("{what} {own:?}, not {wanted:?}"),
                });
            }
            Ok(wanted
                .iter()
                .map(|w| own.iter().position(|o| o == w).expect("same names"))
                .collect::<Vec<usize>>())
        };
        let (pu, py) = (
            order(inputs, &self.inputs, "inputs")?,
            order(outputs, &self.outputs, "outputs")?,
        );
        let columns = |m: &DMatrix<f64>, p: &[usize]| {
            DMatrix::from_fn(m.nrows(), p.len(), |i, j| m[(i, p[j])])
        };
        let rows = |m: &DMatrix<f64>, p: &[usize]| {
            DMatrix::from_fn(p.len(), m.ncols(), |i, j| m[(p[i], j)])
        };
        let entries = |v: &DVector<f64>, p: &[usize]| DVector::from_fn(p.len(), |i, _| v[p[i]]);
        let mut metrics = self.metrics.clone();
        for m in metrics
            .iter_mut()
            .flat_map(|f| [f.estimation.as_mut(), f.validation.as_mut()])
            .flatten()
        {
            if m.fit_percent.len() == py.len() {
                m.fit_percent = py.iter().map(|&i| m.fit_percent[i]).collect();
            }
        }
        Ok(StateSpaceModel {
            ts: self.ts,
            a: self.a.clone(),
            b: columns(&self.b, &pu),
            c: rows(&self.c, &py),
            d: columns(&rows(&self.d, &py), &pu),
            u0: entries(&self.u0, &pu),
            y0: entries(&self.y0, &py),
            inputs: inputs.to_vec(),
            outputs: outputs.to_vec(),
            input_span: self.input_span.as_ref().map(|v| entries(v, &pu)),
            output_span: self.output_span.as_ref().map(|v| entries(v, &py)),
            x0: self.x0.clone(),
            k: self.k.as_ref().map(|k| columns(k, &py)),
            noise_cov: self.noise_cov.as_ref().map(|r| columns(&rows(r, &py), &py)),
            metrics,
            provenance: self.provenance.clone(),
        })
    }

    /// The poles (eigenvalues of A) within `tolerance` of z = 1: the integrating modes
    /// (a pole at exactly 1 is an integrator; one closer than 1/N to it does not decay
    /// over N samples, so a record of N samples cannot tell it from one).
    pub fn integrating_poles(&self, tolerance: f64) -> Vec<nalgebra::Complex<f64>> {
        self.a
            .complex_eigenvalues()
            .iter()
            .copied()
            .filter(|z| (z - 1.0).norm() <= tolerance)
            .collect()
    }

    /// How close to z = 1 a pole of this model is an integrator: 1/N for the N
    /// estimation samples `twolink identify` records in the provenance
    /// (`estimation_samples`: a mode that does not decay over the record), else 1e-6.
    pub fn integrator_tolerance(&self) -> f64 {
        self.provenance
            .as_ref()
            .and_then(|p| p.get("estimation_samples")?.as_array().cloned())
            .and_then(|r| Some(r.get(1)?.as_f64()? - r.first()?.as_f64()?))
            .filter(|n| *n >= 1.0)
            .map_or(1e-6, |n| 1.0 / n)
    }

    /// Whether the model integrates: a pole within [`Self::integrator_tolerance`] of 1.
    /// Such a plant has no operating point (every output level is an equilibrium under
    /// the input that holds it), so its y0 means nothing to a controller.
    pub fn is_integrating(&self) -> bool {
        !self
            .integrating_poles(self.integrator_tolerance())
            .is_empty()
    }

    /// The output at the first sample of the estimation data, `C x0 + y0` (x0 estimated
    /// there), if the model has its x0: for an integrating plant, where the plant was
    /// when the identification experiment began.
    pub fn initial_output(&self) -> Option<DVector<f64>> {
        self.x0.as_ref().map(|x0| &self.c * x0 + &self.y0)
    }

    /// How much each input moves the outputs, relative to the data: per input j, the
    /// largest over the outputs i of `Σ_k |h_ij(k)| · span(u_j) / span(y_i)`, the
    /// impulse response `h(0) = D`, `h(k) = C A^(k−1) B` summed over `steps` samples (a
    /// bound on the peak-to-peak output that input's span can cause). Spans default to
    /// 1. An input with no effect gives ≈ 0 (round-off); an unstable model may give ∞.
    pub fn input_effect(&self, steps: usize) -> Vec<f64> {
        let span = |s: &Option<DVector<f64>>, i: usize| s.as_ref().map_or(1.0, |v| v[i]);
        (0..self.nu())
            .map(|j| {
                let mut total: DVector<f64> = self.d.column(j).abs();
                let mut x: DVector<f64> = self.b.column(j).into_owned();
                for _ in 0..steps {
                    total += (&self.c * &x).abs();
                    x = &self.a * &x;
                    if !x.iter().all(|v| v.is_finite()) {
                        return f64::INFINITY;
                    }
                }
                (0..self.ny())
                    .map(|i| total[i] * span(&self.input_span, j) / span(&self.output_span, i))
                    .fold(0.0, f64::max)
            })
            .collect()
    }

    /// Steady-state deviation gain `C (I - A)⁻¹ B + D`, or `None` when A has an
    /// eigenvalue at 1 (integrating model).
    pub fn dc_gain(&self) -> Option<DMatrix<f64>> {
        let i_minus_a = DMatrix::identity(self.nx(), self.nx()) - &self.a;
        let x = i_minus_a.lu().solve(&self.b)?;
        Some(&self.c * x + &self.d)
    }
}

/// An input whose [`StateSpaceModel::input_effect`] is below this has no measurable
/// effect on the outputs (round-off is ~1e-14; the weakest real input of a model is
/// many decades above).
pub const NO_EFFECT: f64 = 1e-6;

/// Samples of the impulse response [`StateSpaceModel::input_effect`] sums for
/// [`NO_EFFECT`].
pub const EFFECT_STEPS: usize = 200;

/// The text of a model file, bounded: only a regular file (a FIFO or a device is refused
/// before it is opened) of at most [`MODEL_FILE_MAX_BYTES`]. The MPC FMU's `model_path`
/// is read through this too.
pub fn read_model_text(path: &Path) -> Result<String, ModelError> {
    twolink_files::read_to_string_bounded(path, MODEL_FILE_MAX_BYTES).map_err(|e| ModelError::Io {
        path: path.display().to_string(),
        source: e.into_reason(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn first_order() -> StateSpaceModel {
        StateSpaceModel::new(
            0.1,
            DMatrix::from_row_slice(1, 1, &[0.5]),
            DMatrix::from_row_slice(1, 2, &[1.0, 2.0]),
            DMatrix::from_row_slice(2, 1, &[1.0, -1.0]),
            DMatrix::zeros(2, 2),
        )
        .unwrap()
    }

    #[test]
    fn reordered_signals_describe_the_same_system() {
        let mut m = first_order();
        m.inputs = vec!["a".into(), "b".into()];
        m.outputs = vec!["p".into(), "q".into()];
        m.u0 = DVector::from_column_slice(&[3.0, 4.0]);
        m.y0 = DVector::from_column_slice(&[5.0, 6.0]);
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let r = m
            .with_signal_order(&names(&["b", "a"]), &names(&["q", "p"]))
            .unwrap();
        // The same responses, signal by signal.
        let u = DMatrix::from_fn(5, 2, |k, j| (k * 3 + j) as f64);
        let swapped = DMatrix::from_fn(5, 2, |k, j| u[(k, 1 - j)]);
        let (y, yr) = (m.simulate(&u, None), r.simulate(&swapped, None));
        for k in 0..5 {
            assert_eq!((y[(k, 0)], y[(k, 1)]), (yr[(k, 1)], yr[(k, 0)]));
        }
        assert!(m
            .with_signal_order(&names(&["a", "c"]), &names(&["p", "q"]))
            .is_err());
    }

    #[test]
    fn json_round_trip_is_exact() {
        let mut m = first_order();
        m.a[(0, 0)] = 0.1 + 0.2; // a value without a short decimal form
        m.input_span = Some(DVector::from_vec(vec![130.5, 20.0]));
        m.output_span = Some(DVector::from_vec(vec![0.065, 1e-3]));
        let back = StateSpaceModel::from_json_str(&m.to_json(), "test").unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn other_matrices_keep_the_boundary_and_are_checked_as_a_file_is() {
        let mut m = first_order();
        m.u0 = DVector::from_column_slice(&[3.0, 4.0]);
        m.y0 = DVector::from_column_slice(&[5.0, 6.0]);
        m.input_span = Some(DVector::from_vec(vec![130.5, 20.0]));
        m.x0 = Some(DVector::from_vec(vec![0.25]));
        m.k = Some(DMatrix::from_row_slice(1, 2, &[0.5, 0.5]));
        m.provenance = Some(serde_json::json!({"estimation_samples": [0, 10]}));
        // A second-order system: nx follows A.
        let a = vec![vec![0.5, 0.1], vec![0.0, 0.25]];
        let b = vec![vec![1.0, 0.0], vec![0.0, 1.0]];
        let c = vec![vec![1.0, 0.0], vec![0.0, 1.0]];
        let d = vec![vec![0.0, 0.0], vec![0.0, 0.5]];
        let other = m
            .with_matrices(a.clone(), b.clone(), c.clone(), d.clone())
            .unwrap();
        assert_eq!(other.nx(), 2);
        assert_eq!(
            other.a,
            DMatrix::from_row_slice(2, 2, &[0.5, 0.1, 0.0, 0.25])
        );
        assert_eq!(other.d[(1, 1)], 0.5);
        assert_eq!((&other.u0, &other.y0, other.ts), (&m.u0, &m.y0, m.ts));
        assert_eq!(
            (&other.inputs, &other.input_span),
            (&m.inputs, &m.input_span)
        );
        // Nothing of the old matrices' basis or identification stays.
        assert!(other.x0.is_none() && other.k.is_none() && other.provenance.is_none());
        // The model file's own checks, with their messages.
        let mut ragged = b.clone();
        ragged[1].pop();
        let e = m.with_matrices(a.clone(), ragged, c.clone(), d.clone());
        assert!(e.unwrap_err().to_string().contains("matrix `b`"));
        let mut bad = c.clone();
        bad[0][1] = f64::INFINITY;
        let e = m.with_matrices(a.clone(), b.clone(), bad, d.clone());
        assert_eq!(
            e.unwrap_err().to_string(),
            "model entry c[0][1] is not finite (inf)"
        );
        // One output too few in C: the boundary's ny decides.
        let e = m.with_matrices(a, b, c[..1].to_vec(), d);
        assert!(e.unwrap_err().to_string().contains("expected 2 × 2"));
    }

    #[test]
    fn a_model_with_an_overflowed_metric_is_not_written() {
        let mut m = first_order();
        m.metrics = Some(FileMetrics {
            estimation: None,
            validation: Some(ModelMetrics {
                fpe: f64::INFINITY,
                ..ModelMetrics::default()
            }),
        });
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.json");
        let e = m.save(&p).unwrap_err().to_string();
        assert!(e.starts_with("cannot write model file"), "{e}");
        assert!(e.contains("metrics.validation.fpe = inf"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn step_response_reaches_dc_gain() {
        let m = first_order();
        let u = DMatrix::from_fn(200, 2, |_, j| if j == 0 { 1.0 } else { 0.0 });
        let y = m.simulate(&u, None);
        let g = m.dc_gain().unwrap();
        assert!((g[(0, 0)] - 2.0).abs() < 1e-12); // 1 / (1 - 0.5)
        assert!((y[(199, 0)] - g[(0, 0)]).abs() < 1e-12);
        assert!((y[(199, 1)] - g[(1, 0)]).abs() < 1e-12);
        assert_eq!(y[(0, 0)], 0.0); // strictly proper: no feed-through at k = 0
    }

    #[test]
    fn bad_shapes_and_values_are_named() {
        let mut f = ModelFile::from(&first_order());
        f.c = vec![vec![1.0, 2.0]];
        let err = StateSpaceModel::try_from(f).unwrap_err().to_string();
        assert!(err.contains("`c`"), "{err}");

        let mut f = ModelFile::from(&first_order());
        f.b[0][1] = f64::NAN;
        let err = StateSpaceModel::try_from(f).unwrap_err().to_string();
        assert!(err.contains("b[0][1]"), "{err}");

        let mut f = ModelFile::from(&first_order());
        f.output_span = Some(vec![1.0, 0.0]);
        let err = StateSpaceModel::try_from(f).unwrap_err().to_string();
        assert!(err.contains("output_span[1] = 0"), "{err}");

        let mut f = ModelFile::from(&first_order());
        f.input_span = Some(vec![1.0]);
        let err = StateSpaceModel::try_from(f).unwrap_err().to_string();
        assert!(err.contains("input_span"), "{err}");

        // A ragged matrix is reported with its row lengths.
        let mut f = ModelFile::from(&first_order());
        f.c = vec![vec![1.0], vec![]];
        let err = StateSpaceModel::try_from(f).unwrap_err().to_string();
        assert_eq!(
            err,
            "model matrix `c` has 2 rows of lengths 1, 0 (ragged), expected 2 × 1"
        );

        let mut f = ModelFile::from(&first_order());
        f.ts = 0.0;
        assert!(matches!(
            StateSpaceModel::try_from(f),
            Err(ModelError::SampleTime(_))
        ));
    }
}
