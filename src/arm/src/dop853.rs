//! The 8th-order explicit Runge–Kutta method of Dormand and Prince (DOP853), used with a
//! fixed step: 12 evaluations of q̈ per step.
//!
//! Coefficients: E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential
//! Equations I*, 2nd ed., Springer 1993, §II.10, as published in Hairer's `dop853.f` (the
//! same digits as scipy's `dop853_coefficients.py`, which `benches/plant/bench_plant.py`
//! uses for its reference). Only the 8th-order propagating solution is needed here; the
//! embedded 5th/3rd-order error estimates and the dense output of the adaptive code are
//! not: the step is fixed, so the result depends only on (params, state, τ, dt).
//!
//! Stability (|R(z)| ≤ 1 of the method's stability polynomial, computed from this
//! tableau): to h·|λ| = 6.39 on the negative real axis and 5.96 on the imaginary axis,
//! at least 5.96 on every ray of the left half-plane.

use nalgebra::Vector2;

use crate::{ArmParams, ArmState};

/// Stages per step, = evaluations of q̈.
pub(crate) const STAGES: usize = 12;

/// Largest h·ρ of a DOP853 step, ρ = [`ArmParams::stiffness`]: 4 keeps the eigenvalues
/// inside the stability region (≥ 5.96 on every ray of the left half-plane) with the same
/// ~1.4× margin as RK4's 2 against its 2.785 / 2.828.
pub(crate) const STABLE_STEP_RATIO: f64 = 4.0;

// The published digits; the compiler rounds them to the nearest f64.
#[allow(clippy::excessive_precision)]
const A: [[f64; STAGES]; STAGES] = [
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [
        5.26001519587677318785587544488e-2,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        1.97250569845378994544595329183e-2,
        5.91751709536136983633785987549e-2,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        2.95875854768068491816892993775e-2,
        0.0,
        8.87627564304205475450678981324e-2,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        2.41365134159266685502369798665e-1,
        0.0,
        -8.84549479328286085344864962717e-1,
        9.24834003261792003115737966543e-1,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        3.7037037037037037037037037037e-2,
        0.0,
        0.0,
        1.70828608729473871279604482173e-1,
        1.25467687566822425016691814123e-1,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        3.7109375e-2,
        0.0,
        0.0,
        1.70252211019544039314978060272e-1,
        6.02165389804559606850219397283e-2,
        -1.7578125e-2,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        3.70920001185047927108779319836e-2,
        0.0,
        0.0,
        1.70383925712239993810214054705e-1,
        1.07262030446373284651809199168e-1,
        -1.53194377486244017527936158236e-2,
        8.27378916381402288758473766002e-3,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        6.24110958716075717114429577812e-1,
        0.0,
        0.0,
        -3.36089262944694129406857109825,
        -8.68219346841726006818189891453e-1,
        2.75920996994467083049415600797e1,
        2.01540675504778934086186788979e1,
        -4.34898841810699588477366255144e1,
        0.0,
        0.0,
        0.0,
        0.0,
    ],
    [
        4.77662536438264365890433908527e-1,
        0.0,
        0.0,
        -2.48811461997166764192642586468,
        -5.90290826836842996371446475743e-1,
        2.12300514481811942347288949897e1,
        1.52792336328824235832596922938e1,
        -3.32882109689848629194453265587e1,
        -2.03312017085086261358222928593e-2,
        0.0,
        0.0,
        0.0,
    ],
    [
        -9.3714243008598732571704021658e-1,
        0.0,
        0.0,
        5.18637242884406370830023853209,
        1.09143734899672957818500254654,
        -8.14978701074692612513997267357,
        -1.85200656599969598641566180701e1,
        2.27394870993505042818970056734e1,
        2.49360555267965238987089396762,
        -3.0467644718982195003823669022,
        0.0,
        0.0,
    ],
    [
        2.27331014751653820792359768449,
        0.0,
        0.0,
        -1.05344954667372501984066689879e1,
        -2.00087205822486249909675718444,
        -1.79589318631187989172765950534e1,
        2.79488845294199600508499808837e1,
        -2.85899827713502369474065508674,
        -8.87285693353062954433549289258,
        1.23605671757943030647266201528e1,
        6.43392746015763530355970484046e-1,
        0.0,
    ],
];
#[allow(clippy::excessive_precision)]
const B: [f64; STAGES] = [
    5.42937341165687622380535766363e-2,
    0.0,
    0.0,
    0.0,
    0.0,
    4.45031289275240888144113950566,
    1.89151789931450038304281599044,
    -5.8012039600105847814672114227,
    3.1116436695781989440891606237e-1,
    -1.52160949662516078556178806805e-1,
    2.01365400804030348374776537501e-1,
    4.47106157277725905176885569043e-2,
];
/// One DOP853 step of the first-order system ẋ = (q̇, q̈(q, q̇, τ)).
#[inline]
pub(crate) fn step(p: &ArmParams, s: &ArmState, tau: &Vector2<f64>, dt: f64) -> ArmState {
    // Stage i's derivative is (v[i], a[i]): the velocity and acceleration at that stage.
    let mut v = [Vector2::zeros(); STAGES];
    let mut a = [Vector2::zeros(); STAGES];
    v[0] = s.dq;
    a[0] = p.acceleration(&s.q, &s.dq, tau);
    for i in 1..STAGES {
        let (mut dq, mut ddq) = (Vector2::zeros(), Vector2::zeros());
        for j in 0..i {
            // Half of the tableau is zero; the loops unroll, so these tests vanish.
            if A[i][j] != 0.0 {
                dq += v[j] * A[i][j];
                ddq += a[j] * A[i][j];
            }
        }
        v[i] = s.dq + ddq * dt;
        a[i] = p.acceleration(&(s.q + dq * dt), &v[i], tau);
    }
    let (mut dq, mut ddq) = (Vector2::zeros(), Vector2::zeros());
    for j in 0..STAGES {
        if B[j] != 0.0 {
            dq += v[j] * B[j];
            ddq += a[j] * B[j];
        }
    }
    ArmState {
        q: s.q + dq * dt,
        dq: s.dq + ddq * dt,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tableau_satisfies_the_low_order_conditions() {
        // Σ b = 1, Σ b·c = 1/2, Σ b·c² = 1/3, … Σ b·c⁷ = 1/8 with c_i = Σ_j a_ij (the
        // quadrature conditions of order 8), and the row sums define c.
        let c: Vec<f64> = A.iter().map(|row| row.iter().sum()).collect();
        for k in 0..8 {
            let s: f64 = B.iter().zip(&c).map(|(b, c)| b * c.powi(k)).sum();
            let exact = 1.0 / (k + 1) as f64;
            assert!(
                (s - exact).abs() < 1e-14,
                "order condition c^{k}: {s} vs {exact}"
            );
        }
        // Σ b_i a_ij c_j = 1/6 (one of the order-3 tree conditions).
        let s: f64 = (0..STAGES)
            .map(|i| B[i] * (0..i).map(|j| A[i][j] * c[j]).sum::<f64>())
            .sum();
        assert!((s - 1.0 / 6.0).abs() < 1e-14, "{s}");
    }
}
