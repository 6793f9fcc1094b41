//! The values of an MPC FMU's table as an instance holds them ([`ControllerValues`]),
//! the get/set dispatch by [`Slot`] (the FMU's `Variables`), and the one mapping from
//! those values to the controller library's [`MpcSettings`].

use crate::{Common, InputField, Layout, ModelMatrix, OutputField, Slot, PREVIEW_ROWS};
use serde::{Deserialize, Serialize};
use twolink_controller::{DisturbanceModel, MpcSettings, MpcStep};
use twolink_fmi2::{ValueReference, VarKind, Variables};
use twolink_lti::{ModelError, StateSpaceModel};

/// The values of `disturbance_model`, as the FMU declares them.
pub fn disturbance_model_name(model: DisturbanceModel) -> &'static str {
    match model {
        DisturbanceModel::Output => "output",
        DisturbanceModel::Input => "input",
    }
}

/// `text` as a disturbance model: one of the names of [`disturbance_model_name`].
pub fn parse_disturbance_model(text: &str) -> Option<DisturbanceModel> {
    [DisturbanceModel::Output, DisturbanceModel::Input]
        .into_iter()
        .find(|&d| disturbance_model_name(d) == text)
}

/// A value of one of the table's variables, typed as the table declares it.
#[derive(Debug, Clone, PartialEq)]
pub enum TableValue {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(String),
}

/// Every value of the table, as one instance holds it: the parameters, the inputs and
/// the outputs. The per-signal vectors have the layout's lengths (ny or nu).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerValues {
    pub np: i32,
    pub nu: i32,
    pub ts: f64,
    pub ecr_weight: f64,
    /// [input, disturbance, measurement] noise variances of the estimator.
    pub noise: [f64; 3],
    pub model_path: String,
    pub reference_file: String,
    pub preview: bool,
    /// As the host set it; [`ControllerValues::disturbance`] reads it.
    pub disturbance_model: String,
    pub start_at_rest: bool,
    /// FMI 3.0 only: track the `r_preview` rows (in `inputs`) instead of the references.
    pub preview_input: bool,
    // per output (ny each): weights, soft bounds, scale factors (0: the model's span)
    pub wy: Vec<f64>,
    pub y_min: Vec<f64>,
    pub y_max: Vec<f64>,
    pub y_scale: Vec<f64>,
    // per input (nu each): weights, hard bounds, scale factors, start_at_rest inputs
    pub wu: Vec<f64>,
    pub wdu: Vec<f64>,
    pub u_min: Vec<f64>,
    pub u_max: Vec<f64>,
    pub du_max: Vec<f64>,
    pub u_scale: Vec<f64>,
    pub u_start: Vec<f64>,
    /// The inputs: the ny measurements, the ny references, then `r_preview`
    /// ([`PREVIEW_ROWS`] × ny, row-major; FMI 3.0 only). Kept in one vector so that a
    /// move is recomputed whenever any input changed.
    pub inputs: Vec<f64>,
    /// FMI 3.0 only: the model matrices A, B, C, D (in [`ModelMatrix`] order), each
    /// row-major in the layout's shape, as the host set them (they start at the
    /// resources model's); empty when the interface declares none.
    pub matrices: [Vec<f64>; 4],
    /// The states of those matrices (the layout's `nx`; 0: none declared).
    pub nx: usize,
    // outputs
    /// The moves (absolute), nu.
    pub u: Vec<f64>,
    pub solve_time: f64,
    pub slack: f64,
    pub qp_status: i32,
    pub qp_iterations: i32,
    /// The reference at the last sample instant, ny.
    pub reference_now: Vec<f64>,
}

/// Where one slot's value lives.
enum Place<R, I, B, S> {
    Real(R),
    Integer(I),
    Boolean(B),
    String(S),
}

/// The one map from a slot to its field, written once and expanded for shared access
/// (`get`) and for mutable access (`get_mut`, `mut`); `None` for a signal index past the
/// vectors.
macro_rules! place {
    ($values:expr, $slot:expr, $get:ident, $($mut:tt)?) => {{
        let v = $values;
        let ny = v.wy.len();
        let layout = v.layout();
        Some(match $slot {
            Slot::Common(c) => match c {
                Common::Np => Place::Integer(& $($mut)? v.np),
                Common::Nu => Place::Integer(& $($mut)? v.nu),
                Common::Ts => Place::Real(& $($mut)? v.ts),
                Common::EcrWeight => Place::Real(& $($mut)? v.ecr_weight),
                Common::InputNoise => Place::Real(& $($mut)? v.noise[0]),
                Common::DisturbanceNoise => Place::Real(& $($mut)? v.noise[1]),
                Common::MeasurementNoise => Place::Real(& $($mut)? v.noise[2]),
                Common::SolveTime => Place::Real(& $($mut)? v.solve_time),
                Common::Slack => Place::Real(& $($mut)? v.slack),
                Common::QpStatus => Place::Integer(& $($mut)? v.qp_status),
                Common::QpIterations => Place::Integer(& $($mut)? v.qp_iterations),
                Common::ReferenceFile => Place::String(& $($mut)? v.reference_file),
                Common::Preview => Place::Boolean(& $($mut)? v.preview),
                Common::DisturbanceModel => Place::String(& $($mut)? v.disturbance_model),
                Common::StartAtRest => Place::Boolean(& $($mut)? v.start_at_rest),
                Common::ModelPath => Place::String(& $($mut)? v.model_path),
            },
            Slot::PreviewInput => Place::Boolean(& $($mut)? v.preview_input),
            Slot::Preview(k, i) => {
                let index = if i < ny { 2 * ny + k * ny + i } else { usize::MAX };
                Place::Real(v.inputs.$get(index)?)
            }
            Slot::Matrix(m, row, column) => {
                let (rows, columns) = m.shape(&layout);
                let index = if row < rows && column < columns {
                    row * columns + column
                } else {
                    usize::MAX
                };
                Place::Real(v.matrices[m as usize].$get(index)?)
            }
            Slot::Output(i, field) => Place::Real(match field {
                OutputField::Meas => v.inputs.$get(i)?,
                OutputField::Ref => v.inputs.$get(ny + i)?,
                OutputField::RefActive => v.reference_now.$get(i)?,
                OutputField::Min => v.y_min.$get(i)?,
                OutputField::Max => v.y_max.$get(i)?,
                OutputField::Scale => v.y_scale.$get(i)?,
                OutputField::Weight => v.wy.$get(i)?,
            }),
            Slot::Input(j, field) => Place::Real(match field {
                InputField::Value => v.u.$get(j)?,
                InputField::Min => v.u_min.$get(j)?,
                InputField::Max => v.u_max.$get(j)?,
                InputField::RateMax => v.du_max.$get(j)?,
                InputField::Scale => v.u_scale.$get(j)?,
                InputField::Start => v.u_start.$get(j)?,
                InputField::Weight => v.wu.$get(j)?,
                InputField::RateWeight => v.wdu.$get(j)?,
            }),
        })
    }};
}

type Shared<'a> = Place<&'a f64, &'a i32, &'a bool, &'a String>;
type Exclusive<'a> = Place<&'a mut f64, &'a mut i32, &'a mut bool, &'a mut String>;

impl ControllerValues {
    /// Zeros and empty texts in the layout's shape (the glue then applies the table's
    /// start values).
    pub fn new(layout: Layout) -> Self {
        let Layout { ny, nu, nx } = layout;
        ControllerValues {
            np: 0,
            nu: 0,
            ts: 0.0,
            ecr_weight: 0.0,
            noise: [0.0; 3],
            model_path: String::new(),
            reference_file: String::new(),
            preview: false,
            disturbance_model: String::new(),
            start_at_rest: false,
            preview_input: false,
            wy: vec![0.0; ny],
            y_min: vec![0.0; ny],
            y_max: vec![0.0; ny],
            y_scale: vec![0.0; ny],
            wu: vec![0.0; nu],
            wdu: vec![0.0; nu],
            u_min: vec![0.0; nu],
            u_max: vec![0.0; nu],
            du_max: vec![0.0; nu],
            u_scale: vec![0.0; nu],
            u_start: vec![0.0; nu],
            inputs: vec![0.0; (2 + PREVIEW_ROWS) * ny],
            matrices: ModelMatrix::ALL.map(|m| {
                let (rows, columns) = m.shape(&layout);
                vec![0.0; rows * columns]
            }),
            nx,
            u: vec![0.0; nu],
            solve_time: 0.0,
            slack: 0.0,
            qp_status: 0,
            qp_iterations: 0,
            reference_now: vec![0.0; ny],
        }
    }

    /// The values a table starts with: [`ControllerValues::new`] with every variable's
    /// start value (what an instance holds after `fmi2Instantiate`).
    pub fn at_start(info: &twolink_fmi2::ModelInfo) -> Self {
        let mut values = ControllerValues::new(Layout::of(info));
        for v in info.all_variables() {
            let start = match v.kind {
                VarKind::Real { start, .. } => start.map(TableValue::Real),
                VarKind::Integer { start, .. } => start.map(TableValue::Integer),
                VarKind::Boolean { start } => start.map(TableValue::Boolean),
                VarKind::String { start } => start.map(|s| TableValue::String(s.into())),
            };
            if let (Some(slot), Some(start)) = (values.layout().slot(v.vr), start) {
                values.set(slot, start);
            }
        }
        values
    }

    /// The measurements (ny).
    pub fn measurements(&self) -> &[f64] {
        &self.inputs[..self.wy.len()]
    }

    /// The reference inputs (ny).
    pub fn references(&self) -> &[f64] {
        let ny = self.wy.len();
        &self.inputs[ny..2 * ny]
    }

    /// The `r_preview` rows ([`PREVIEW_ROWS`] × ny, row-major).
    pub fn preview_rows(&self) -> &[f64] {
        &self.inputs[2 * self.wy.len()..]
    }

    /// The value-reference layout of these values (from the vectors' lengths).
    pub fn layout(&self) -> Layout {
        Layout {
            ny: self.wy.len(),
            nu: self.wu.len(),
            nx: self.nx,
        }
    }

    /// The model matrices whose values differ from `start`'s (the values the instance
    /// started with) in any bit of any element: the ones the host changed.
    pub fn matrices_changed_from(&self, start: &ControllerValues) -> Vec<ModelMatrix> {
        ModelMatrix::ALL
            .into_iter()
            .filter(|&m| {
                let (set, initial) = (&self.matrices[m as usize], &start.matrices[m as usize]);
                set.len() != initial.len()
                    || set
                        .iter()
                        .zip(initial)
                        .any(|(x, y)| x.to_bits() != y.to_bits())
            })
            .collect()
    }

    /// `model` with these values' matrices in place of its own
    /// ([`StateSpaceModel::with_matrices`]: checked as a model file is).
    pub fn model_with_matrices(
        &self,
        model: &StateSpaceModel,
    ) -> Result<StateSpaceModel, ModelError> {
        let layout = self.layout();
        let rows = |m: ModelMatrix| -> Vec<Vec<f64>> {
            let (rows, columns) = m.shape(&layout);
            // A vector of another length (only a restored state could hold one) gives
            // rows the model file's shape check refuses.
            (0..rows)
                .map(|r| {
                    self.matrices[m as usize]
                        .get(r * columns..(r + 1) * columns)
                        .map_or_else(Vec::new, <[f64]>::to_vec)
                })
                .collect()
        };
        model.with_matrices(
            rows(ModelMatrix::A),
            rows(ModelMatrix::B),
            rows(ModelMatrix::C),
            rows(ModelMatrix::D),
        )
    }

    fn place_of(&self, slot: Slot) -> Option<Shared<'_>> {
        place!(self, slot, get,)
    }

    fn place_of_mut(&mut self, slot: Slot) -> Option<Exclusive<'_>> {
        place!(self, slot, get_mut, mut)
    }

    fn place(&self, vr: ValueReference) -> Option<Shared<'_>> {
        self.place_of(self.layout().slot(vr)?)
    }

    fn place_mut(&mut self, vr: ValueReference) -> Option<Exclusive<'_>> {
        let slot = self.layout().slot(vr)?;
        self.place_of_mut(slot)
    }

    /// The value of `slot` (`None`: a signal past this layout).
    pub fn get(&self, slot: Slot) -> Option<TableValue> {
        Some(match self.place_of(slot)? {
            Place::Real(v) => TableValue::Real(*v),
            Place::Integer(v) => TableValue::Integer(*v),
            Place::Boolean(v) => TableValue::Boolean(*v),
            Place::String(v) => TableValue::String(v.clone()),
        })
    }

    /// Set `slot` to `value`; false when the slot is outside this layout or of another
    /// type. Causality is the caller's to check (the glue refuses to set an output).
    pub fn set(&mut self, slot: Slot, value: TableValue) -> bool {
        match (self.place_of_mut(slot), value) {
            (Some(Place::Real(p)), TableValue::Real(v)) => *p = v,
            (Some(Place::Integer(p)), TableValue::Integer(v)) => *p = v,
            (Some(Place::Boolean(p)), TableValue::Boolean(v)) => *p = v,
            (Some(Place::String(p)), TableValue::String(v)) => *p = v,
            _ => return false,
        }
        true
    }

    /// `disturbance_model` as the library's enum, or why it is none.
    pub fn disturbance(&self) -> Result<DisturbanceModel, String> {
        parse_disturbance_model(&self.disturbance_model).ok_or_else(|| {
            format!(
                "{} `{}`: must be \"{}\" or \"{}\"",
                Common::DisturbanceModel.name(),
                self.disturbance_model,
                disturbance_model_name(DisturbanceModel::Output),
                disturbance_model_name(DisturbanceModel::Input),
            )
        })
    }

    /// The controller library's settings these values give for `model`: the one mapping
    /// from the table to [`MpcSettings`]. A scale factor of 0 keeps the model file's span
    /// (else 1, [`MpcSettings::for_model`]); the disturbance model must be valid.
    pub fn controller_settings(&self, model: &StateSpaceModel) -> Result<MpcSettings, String> {
        let mut s = MpcSettings::for_model(model);
        s.ts = Some(self.ts);
        s.prediction_horizon = self.np.max(0) as usize;
        s.control_horizon = self.nu.max(0) as usize;
        s.output_weights = self.wy.clone();
        s.input_weights = self.wu.clone();
        s.input_rate_weights = self.wdu.clone();
        s.u_min = self.u_min.clone();
        s.u_max = self.u_max.clone();
        s.du_min = self.du_max.iter().map(|d| -d).collect();
        s.du_max = self.du_max.clone();
        s.y_min = self.y_min.clone();
        s.y_max = self.y_max.clone();
        s.ecr_weight = self.ecr_weight;
        s.estimator.input_noise_variance = self.noise[0];
        s.estimator.disturbance_noise_variance = self.noise[1];
        s.estimator.measurement_noise_variance = self.noise[2];
        s.estimator.disturbance_model = self.disturbance()?;
        for (slot, &given) in s
            .input_scale
            .iter_mut()
            .chain(s.output_scale.iter_mut())
            .zip(self.u_scale.iter().chain(&self.y_scale))
        {
            if given > 0.0 {
                *slot = given;
            }
        }
        Ok(s)
    }

    /// Store a sample's move and diagnostics as the outputs.
    pub fn show(&mut self, step: &MpcStep) {
        self.u.clone_from(&step.u);
        self.solve_time = step.solve_time;
        self.slack = step.slack;
        self.qp_status = step.status.code();
        self.qp_iterations = i32::try_from(step.iterations).unwrap_or(i32::MAX);
    }
}

/// The FMU's accessors: a value reference the layout does not know, or of another type,
/// answers `None`/`false` (the glue reports it).
impl Variables for ControllerValues {
    fn get_real(&self, vr: ValueReference) -> Option<f64> {
        match self.place(vr)? {
            Place::Real(v) => Some(*v),
            _ => None,
        }
    }
    fn set_real(&mut self, vr: ValueReference, value: f64) -> bool {
        match self.place_mut(vr) {
            Some(Place::Real(p)) => *p = value,
            _ => return false,
        }
        true
    }
    fn get_integer(&self, vr: ValueReference) -> Option<i32> {
        match self.place(vr)? {
            Place::Integer(v) => Some(*v),
            _ => None,
        }
    }
    fn set_integer(&mut self, vr: ValueReference, value: i32) -> bool {
        match self.place_mut(vr) {
            Some(Place::Integer(p)) => *p = value,
            _ => return false,
        }
        true
    }
    fn get_boolean(&self, vr: ValueReference) -> Option<bool> {
        match self.place(vr)? {
            Place::Boolean(v) => Some(*v),
            _ => None,
        }
    }
    fn set_boolean(&mut self, vr: ValueReference, value: bool) -> bool {
        match self.place_mut(vr) {
            Some(Place::Boolean(p)) => *p = value,
            _ => return false,
        }
        true
    }
    fn get_string(&self, vr: ValueReference) -> Option<String> {
        match self.place(vr)? {
            Place::String(v) => Some(v.clone()),
            _ => None,
        }
    }
    fn set_string(&mut self, vr: ValueReference, value: &str) -> bool {
        match self.place_mut(vr) {
            Some(Place::String(p)) => value.clone_into(p),
            _ => return false,
        }
        true
    }
}
