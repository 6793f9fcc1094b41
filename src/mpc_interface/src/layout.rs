//! The keys of the MPC FMU's table and where their value references sit: the common
//! block ([`Common`], 1 ‥ 99), then one block of [`BLOCK_STRIDE`] per output from
//! [`OUTPUT_BASE`] ([`OutputField`]), then one per input from [`INPUT_BASE`]
//! ([`InputField`]), then the FMI 3.0-only preview block from [`PREVIEW_BASE`] (the
//! elements of `r_preview`, row-major) and its switch [`PREVIEW_INPUT_VR`], then the
//! FMI 3.0-only model matrices from [`MATRIX_BASE`] ([`ModelMatrix`], one block of
//! [`MATRIX_BLOCK`] each). Every other part of the interface — the variables and their XML
//! ([`crate::table`]), the instance's get/set dispatch ([`crate::ControllerValues`]) and
//! the names hosts set ([`crate::Naming::variable`]) — is keyed by a [`Slot`], so a key
//! added here is a compile error in each of them until it is handled.

use serde::{Deserialize, Serialize};
use twolink_fmi2::{ModelInfo, ValueReference};

/// The variables every MPC FMU has, whatever its model: horizons, sample time,
/// estimator settings, files and the QP diagnostics. The discriminant is the value
/// reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Common {
    Np = 1,
    Nu = 2,
    Ts = 3,
    EcrWeight = 4,
    InputNoise = 5,
    DisturbanceNoise = 6,
    MeasurementNoise = 7,
    SolveTime = 8,
    Slack = 9,
    QpStatus = 10,
    QpIterations = 11,
    ReferenceFile = 12,
    Preview = 13,
    DisturbanceModel = 14,
    StartAtRest = 15,
    ModelPath = 16,
}

impl Common {
    /// Every common variable, in value-reference order.
    pub const ALL: [Common; 16] = [
        Common::Np,
        Common::Nu,
        Common::Ts,
        Common::EcrWeight,
        Common::InputNoise,
        Common::DisturbanceNoise,
        Common::MeasurementNoise,
        Common::SolveTime,
        Common::Slack,
        Common::QpStatus,
        Common::QpIterations,
        Common::ReferenceFile,
        Common::Preview,
        Common::DisturbanceModel,
        Common::StartAtRest,
        Common::ModelPath,
    ];

    pub const fn vr(self) -> ValueReference {
        self as ValueReference
    }

    /// The common variable with value reference `vr`, if one has it.
    pub fn from_vr(vr: ValueReference) -> Option<Common> {
        let index = usize::try_from(vr.checked_sub(1)?).ok()?;
        Common::ALL.get(index).copied()
    }

    /// The variable's name (the same under every naming convention).
    pub const fn name(self) -> &'static str {
        match self {
            Common::Np => "Np",
            Common::Nu => "Nu",
            Common::Ts => "Ts",
            Common::EcrWeight => "ecr_weight",
            Common::InputNoise => "input_noise_var",
            Common::DisturbanceNoise => "disturbance_noise_var",
            Common::MeasurementNoise => "measurement_noise_var",
            Common::SolveTime => "solve_time",
            Common::Slack => "slack",
            Common::QpStatus => "qp_status",
            Common::QpIterations => "qp_iterations",
            Common::ReferenceFile => "reference_file",
            Common::Preview => "preview",
            Common::DisturbanceModel => "disturbance_model",
            Common::StartAtRest => "start_at_rest",
            Common::ModelPath => "model_path",
        }
    }
}

/// First value reference of output 1's block.
pub const OUTPUT_BASE: ValueReference = 1000;
/// First value reference of input 1's block (after [`crate::MAX_SIGNALS`] output blocks).
pub const INPUT_BASE: ValueReference = 2000;
/// Value references per signal block.
pub const BLOCK_STRIDE: ValueReference = 16;
/// The default prediction horizon (`Np`'s start value).
pub const DEFAULT_NP: i32 = 100;
/// The rows of the FMI 3.0 array input `r_preview[PREVIEW_ROWS, ny]`: fixed at the
/// default `Np` (an FMI 3.0 structural parameter cannot resize it here: fmpy sizes arrays
/// from the parameter's start value and has no Configuration Mode driver), so the preview
/// input requires `Np = PREVIEW_ROWS`.
pub const PREVIEW_ROWS: usize = DEFAULT_NP as usize;
/// First value reference of `r_preview` (FMI 3.0 only; after [`crate::MAX_SIGNALS`] input
/// blocks).
pub const PREVIEW_BASE: ValueReference = 3000;
/// The value reference of `preview_input` (FMI 3.0 only), in the common range.
pub const PREVIEW_INPUT_VR: ValueReference = 99;
/// First value reference of the model matrices' blocks (FMI 3.0 only; after the
/// preview's [`PREVIEW_ROWS`] rows of [`crate::MAX_SIGNALS`]).
pub const MATRIX_BASE: ValueReference = 10_000;
/// Value references per model matrix: rows [`crate::MAX_STATES`] apart, whatever the
/// model's size, so that A (at most `MAX_STATES` × `MAX_STATES`), B, C and D each fit.
pub const MATRIX_BLOCK: ValueReference = (crate::MAX_STATES * crate::MAX_STATES) as ValueReference;

/// The model's matrices as FMI 3.0 array parameters, in value-reference order: the
/// discrete model `x[k+1] = A x[k] + B (u[k] − u0)`, `y[k] = C x[k] + D (u[k] − u0) + y0`
/// of the model file (`twolink_lti`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ModelMatrix {
    A = 0,
    B = 1,
    C = 2,
    D = 3,
}

impl ModelMatrix {
    /// Every matrix, in value-reference order.
    pub const ALL: [ModelMatrix; 4] = [
        ModelMatrix::A,
        ModelMatrix::B,
        ModelMatrix::C,
        ModelMatrix::D,
    ];

    /// The FMI 3.0 array's name.
    pub const fn name(self) -> &'static str {
        match self {
            ModelMatrix::A => "A",
            ModelMatrix::B => "B",
            ModelMatrix::C => "C",
            ModelMatrix::D => "D",
        }
    }

    /// The value reference of element (1, 1), the array's.
    pub const fn base(self) -> ValueReference {
        MATRIX_BASE + self as ValueReference * MATRIX_BLOCK
    }

    /// `(rows, columns)` in a layout: A nx × nx, B nx × nu, C ny × nx, D ny × nu; (0, 0)
    /// for each when the layout declares no matrices (nx = 0).
    pub const fn shape(self, layout: &Layout) -> (usize, usize) {
        if layout.nx == 0 {
            return (0, 0);
        }
        match self {
            ModelMatrix::A => (layout.nx, layout.nx),
            ModelMatrix::B => (layout.nx, layout.nu),
            ModelMatrix::C => (layout.ny, layout.nx),
            ModelMatrix::D => (layout.ny, layout.nu),
        }
    }
}

/// The variables of one output's block, by offset in the block.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OutputField {
    Meas = 0,
    Ref = 1,
    RefActive = 2,
    Min = 3,
    Max = 4,
    Scale = 5,
    Weight = 6,
}

impl OutputField {
    /// Every field of an output's block, in value-reference order.
    pub const ALL: [OutputField; 7] = [
        OutputField::Meas,
        OutputField::Ref,
        OutputField::RefActive,
        OutputField::Min,
        OutputField::Max,
        OutputField::Scale,
        OutputField::Weight,
    ];
}

/// The variables of one input's block, by offset in the block.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum InputField {
    Value = 0,
    Min = 1,
    Max = 2,
    RateMax = 3,
    Scale = 4,
    Start = 5,
    Weight = 6,
    RateWeight = 7,
}

impl InputField {
    /// Every field of an input's block, in value-reference order.
    pub const ALL: [InputField; 8] = [
        InputField::Value,
        InputField::Min,
        InputField::Max,
        InputField::RateMax,
        InputField::Scale,
        InputField::Start,
        InputField::Weight,
        InputField::RateWeight,
    ];
}

/// One variable of the table: a common variable, or a field of output i / input j
/// (0-based); FMI 3.0 only: the preview switch, element (row k, output i) of
/// `r_preview`, or element (row, column) of a model matrix (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Slot {
    Common(Common),
    Output(usize, OutputField),
    Input(usize, InputField),
    PreviewInput,
    Preview(usize, usize),
    Matrix(ModelMatrix, usize, usize),
}

impl Slot {
    /// The slot's value reference ([`Layout::slot`] inverts it).
    pub const fn vr(self) -> ValueReference {
        match self {
            Slot::Common(c) => c.vr(),
            Slot::Output(i, f) => Layout::output(i, f),
            Slot::Input(j, f) => Layout::input(j, f),
            Slot::PreviewInput => PREVIEW_INPUT_VR,
            Slot::Preview(k, i) => Layout::preview(k, i),
            Slot::Matrix(m, row, column) => Layout::matrix(m, row, column),
        }
    }

    /// Whether the slot is one of the FMI 3.0 interface only.
    pub const fn fmi3_only(self) -> bool {
        matches!(
            self,
            Slot::PreviewInput | Slot::Preview(_, _) | Slot::Matrix(..)
        )
    }
}

/// The value-reference layout of a table with `ny` outputs and `nu` inputs, and in FMI
/// 3.0 the matrices of a model with `nx` states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    pub ny: usize,
    pub nu: usize,
    /// The states of the model whose matrices the FMI 3.0 interface declares; 0: it
    /// declares none (the table of a model set).
    pub nx: usize,
}

impl Layout {
    /// The value reference of output `i`'s (0-based) `field`.
    pub const fn output(i: usize, field: OutputField) -> ValueReference {
        OUTPUT_BASE + i as ValueReference * BLOCK_STRIDE + field as ValueReference
    }

    /// The value reference of input `j`'s (0-based) `field`.
    pub const fn input(j: usize, field: InputField) -> ValueReference {
        INPUT_BASE + j as ValueReference * BLOCK_STRIDE + field as ValueReference
    }

    /// The layout of a table built by [`crate::table`] (counted from its variables).
    pub fn of(info: &ModelInfo) -> Layout {
        let count = |first: ValueReference| {
            (0..crate::MAX_SIGNALS)
                .take_while(|&i| {
                    let vr = first + i as ValueReference * BLOCK_STRIDE;
                    info.variables.iter().any(|v| v.vr == vr)
                })
                .count()
        };
        let a = ModelMatrix::A.base();
        let nx = (0..crate::MAX_STATES)
            .take_while(|&column| {
                let vr = a + column as ValueReference;
                info.fmi3_variables.iter().any(|v| v.vr == vr)
            })
            .count();
        Layout {
            ny: count(Self::output(0, OutputField::Meas)),
            nu: count(Self::input(0, InputField::Value)),
            nx,
        }
    }

    /// The value reference of element (`row`, `column`) (0-based) of matrix `m`.
    pub const fn matrix(m: ModelMatrix, row: usize, column: usize) -> ValueReference {
        m.base() + (row * crate::MAX_STATES + column) as ValueReference
    }

    /// The value reference of `r_preview`'s element (row `k`, output `i`; 0-based): rows
    /// [`crate::MAX_SIGNALS`] apart, whatever ny (FMI 3.0 addresses the array by its first
    /// element's reference only).
    pub const fn preview(k: usize, i: usize) -> ValueReference {
        PREVIEW_BASE + (k * crate::MAX_SIGNALS + i) as ValueReference
    }

    /// The FMI 3.0-only slots: `preview_input`, then `r_preview` row-major, then each
    /// model matrix row-major (none when `nx` is 0).
    pub fn fmi3_slots(&self) -> impl Iterator<Item = Slot> + '_ {
        let ny = self.ny;
        let matrices = ModelMatrix::ALL.into_iter().flat_map(move |m| {
            let (rows, columns) = m.shape(self);
            (0..rows).flat_map(move |r| (0..columns).map(move |c| Slot::Matrix(m, r, c)))
        });
        std::iter::once(Slot::PreviewInput)
            .chain((0..PREVIEW_ROWS).flat_map(move |k| (0..ny).map(move |i| Slot::Preview(k, i))))
            .chain(matrices)
    }

    /// Every FMI 2.0 slot of this layout, in value-reference order.
    pub fn slots(&self) -> impl Iterator<Item = Slot> + '_ {
        let common = Common::ALL.into_iter().map(Slot::Common);
        let outputs = (0..self.ny).flat_map(|i| {
            OutputField::ALL
                .into_iter()
                .map(move |f| Slot::Output(i, f))
        });
        let inputs =
            (0..self.nu).flat_map(|j| InputField::ALL.into_iter().map(move |f| Slot::Input(j, f)));
        common.chain(outputs).chain(inputs)
    }

    /// What `vr` points to in this layout (`None`: nothing).
    pub fn slot(&self, vr: ValueReference) -> Option<Slot> {
        let block = |base: ValueReference, n: usize| {
            let offset = vr.checked_sub(base)?;
            let (i, field) = (
                (offset / BLOCK_STRIDE) as usize,
                (offset % BLOCK_STRIDE) as usize,
            );
            (i < n).then_some((i, field))
        };
        if vr == PREVIEW_INPUT_VR {
            return Some(Slot::PreviewInput);
        }
        if vr < OUTPUT_BASE {
            return Common::from_vr(vr).map(Slot::Common);
        }
        if vr >= MATRIX_BASE {
            let offset = vr - MATRIX_BASE;
            let m = *ModelMatrix::ALL.get((offset / MATRIX_BLOCK) as usize)?;
            let within = (offset % MATRIX_BLOCK) as usize;
            let (row, column) = (within / crate::MAX_STATES, within % crate::MAX_STATES);
            let (rows, columns) = m.shape(self);
            return (row < rows && column < columns).then_some(Slot::Matrix(m, row, column));
        }
        if vr >= PREVIEW_BASE {
            let offset = (vr - PREVIEW_BASE) as usize;
            let (k, i) = (offset / crate::MAX_SIGNALS, offset % crate::MAX_SIGNALS);
            return (k < PREVIEW_ROWS && i < self.ny).then_some(Slot::Preview(k, i));
        }
        if vr < INPUT_BASE {
            let (i, field) = block(OUTPUT_BASE, self.ny)?;
            return OutputField::ALL.get(field).map(|&f| Slot::Output(i, f));
        }
        let (j, field) = block(INPUT_BASE, self.nu)?;
        InputField::ALL.get(field).map(|&f| Slot::Input(j, f))
    }
}
