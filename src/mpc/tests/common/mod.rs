//! Fixtures shared by the integration tests: the two-link arm linearised at the
//! hanging equilibrium (docs/paper.md dynamics, Table 1 values, viscous damping as in
//! data/README.md), discretised exactly (zero-order hold), and a plain
//! closed-loop simulator.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use twolink_controller::{Mpc, MpcSettings, MpcStep};
use twolink_lti::StateSpaceModel;

/// `exp(M)` by scaling and squaring with a 24-term Taylor series (ample for the small,
/// well-scaled matrices used here: ‖M/2^s‖ ≤ 0.5).
pub fn expm(m: &DMatrix<f64>) -> DMatrix<f64> {
    let n = m.nrows();
    let norm = m.norm();
    let s = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let ms = m / 2f64.powi(s);
    let mut term = DMatrix::identity(n, n);
    let mut sum = DMatrix::identity(n, n);
    for k in 1..=24 {
        term = &term * &ms / k as f64;
        sum += &term;
    }
    for _ in 0..s {
        sum = &sum * &sum;
    }
    sum
}

/// Exact ZOH discretisation of `ẋ = Ac x + Bc u` via the block exponential.
pub fn zoh(ac: &DMatrix<f64>, bc: &DMatrix<f64>, ts: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (ac.nrows(), bc.ncols());
    let mut blk = DMatrix::zeros(n + m, n + m);
    blk.view_mut((0, 0), (n, n)).copy_from(&(ac * ts));
    blk.view_mut((0, n), (n, m)).copy_from(&(bc * ts));
    let e = expm(&blk);
    (
        e.view((0, 0), (n, n)).clone_owned(),
        e.view((0, n), (n, m)).clone_owned(),
    )
}

/// Continuous linearisation of the arm at q = (−π/2, 0) with damping (200, 100) N·m·s:
/// `M q̈ + D q̇ + K q = τ`, states (q1, q2, q̇1, q̇2) as deviations.
pub fn arm_continuous() -> (DMatrix<f64>, DMatrix<f64>) {
    let (m1, m2, l1, lc1, lc2, i1, i2, g) = (50.0, 150.0, 1.0, 0.5, 0.8, 5.0, 50.0, 9.81);
    // cos q2 = 1 at q2 = 0.
    let m11 = m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2) + i1 + i2;
    let m12 = m2 * (lc2 * lc2 + l1 * lc2) + i2;
    let m22 = m2 * lc2 * lc2 + i2;
    let mass = DMatrix::from_row_slice(2, 2, &[m11, m12, m12, m22]);
    // ∂G/∂q at q1 = −π/2, q1 + q2 = −π/2 (sin = −1).
    let k11 = g * (m1 * lc1 + m2 * l1) + g * m2 * lc2;
    let k = DMatrix::from_row_slice(2, 2, &[k11, g * m2 * lc2, g * m2 * lc2, g * m2 * lc2]);
    let damping = DMatrix::from_row_slice(2, 2, &[200.0, 0.0, 0.0, 100.0]);
    let minv = mass.try_inverse().expect("mass matrix is invertible");
    let mut ac = DMatrix::zeros(4, 4);
    ac.view_mut((0, 2), (2, 2)).fill_with_identity();
    ac.view_mut((2, 0), (2, 2)).copy_from(&(-&minv * k));
    ac.view_mut((2, 2), (2, 2)).copy_from(&(-&minv * damping));
    let mut bc = DMatrix::zeros(4, 2);
    bc.view_mut((2, 0), (2, 2)).copy_from(&minv);
    (ac, bc)
}

pub const TS: f64 = 0.05;

/// The arm model at Ts = 0.05 s with non-zero offsets (u0 = holding torque plus an
/// arbitrary bias, y0 = the hanging angles) to exercise the absolute-unit boundary.
pub fn arm_model() -> StateSpaceModel {
    let (ac, bc) = arm_continuous();
    let (a, b) = zoh(&ac, &bc, TS);
    let mut c = DMatrix::zeros(2, 4);
    c[(0, 0)] = 1.0;
    c[(1, 1)] = 1.0;
    let mut m = StateSpaceModel::new(TS, a, b, c, DMatrix::zeros(2, 2)).unwrap();
    m.u0 = DVector::from_vec(vec![15.0, -4.0]);
    m.y0 = DVector::from_vec(vec![-std::f64::consts::FRAC_PI_2, 0.0]);
    m.inputs = vec!["tau1".into(), "tau2".into()];
    m.outputs = vec!["q1".into(), "q2".into()];
    m
}

/// A plant to close the loop around: deviation state-space with its own offsets and an
/// additive constant input disturbance (absolute units at the boundary).
#[derive(Clone, Debug)]
pub struct Plant {
    pub model: StateSpaceModel,
    pub x: DVector<f64>,
    pub input_disturbance: DVector<f64>,
}

impl Plant {
    pub fn new(model: StateSpaceModel) -> Plant {
        let (nx, nu) = (model.nx(), model.nu());
        Plant {
            model,
            x: DVector::zeros(nx),
            input_disturbance: DVector::zeros(nu),
        }
    }
    pub fn output(&self) -> Vec<f64> {
        (&self.model.c * &self.x + &self.model.y0)
            .iter()
            .copied()
            .collect()
    }
    pub fn advance(&mut self, u: &[f64]) {
        let du = DVector::from_column_slice(u) + &self.input_disturbance - &self.model.u0;
        self.x = &self.model.a * &self.x + &self.model.b * du;
    }
}

/// Run `steps` samples of the loop; returns every step result and the outputs measured
/// at each sample (before the move of that sample).
pub fn run_loop(
    mpc: &mut Mpc,
    plant: &mut Plant,
    reference: &[f64],
    steps: usize,
) -> (Vec<MpcStep>, Vec<Vec<f64>>) {
    let mut results = Vec::with_capacity(steps);
    let mut ys = Vec::with_capacity(steps);
    for _ in 0..steps {
        let y = plant.output();
        let r = mpc.step(&y, reference).expect("step");
        plant.advance(&r.u);
        ys.push(y);
        results.push(r);
    }
    (results, ys)
}

pub fn settings_small(model: &StateSpaceModel) -> MpcSettings {
    let mut s = MpcSettings::for_model(model);
    s.prediction_horizon = 30;
    s.control_horizon = 4;
    s
}
