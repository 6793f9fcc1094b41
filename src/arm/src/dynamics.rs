//! Euler–Lagrange dynamics of the two-link arm.
//!
//! Conventions (paper §2 with the corrections of `docs/paper.md`): angles are measured from
//! the horizontal x axis, y points up, q2 is the elbow angle relative to link 1, and
//!
//! ```text
//! M(q) q̈ + c(q, q̇) + G(q) + diag(b) q̇ = τ                                   (eq. 15)
//! ```
//!
//! with the mass matrix of eq. 10–12, the Coriolis/centrifugal vector of eq. 14 and
//! the gravity vector of eq. 13 (its first entry corrected to
//! g·cos q1·(m1·lc1 + m2·l1)). All functions assume [`ArmParams::validate`] passed; on
//! such parameters M(q) is symmetric positive definite for every q and nothing here
//! can fail. Viscous damping `b` is the plant FMU's optional addition, not the paper's.

use nalgebra::{Matrix2, Matrix4, Matrix4x2, Vector2};

use crate::ArmParams;

/// Solves `m x = r` for a symmetric positive definite 2×2 `m` by an LDLᵀ
/// factorisation (no pivoting is needed for SPD matrices, and no inverse is formed).
#[inline]
fn solve_spd2(m: &Matrix2<f64>, r: &Vector2<f64>) -> Vector2<f64> {
    let d1 = m[(0, 0)];
    let l = m[(1, 0)] / d1;
    let d2 = m[(1, 1)] - l * m[(1, 0)];
    let y2 = r[1] - l * r[0];
    let x2 = y2 / d2;
    let x1 = r[0] / d1 - l * x2;
    Vector2::new(x1, x2)
}

/// Column-wise [`solve_spd2`]: returns `m⁻¹ r` without forming `m⁻¹`.
fn solve_spd2_columns(m: &Matrix2<f64>, r: &Matrix2<f64>) -> Matrix2<f64> {
    let c0 = solve_spd2(m, &r.column(0).into_owned());
    let c1 = solve_spd2(m, &r.column(1).into_owned());
    Matrix2::from_columns(&[c0, c1])
}

impl ArmParams {
    /// Mass matrix M(q) (eq. 10–12); it depends on the elbow angle only.
    ///
    /// ```text
    /// m11 = m1·lc1² + m2·(l1² + lc2² + 2·l1·lc2·cos q2) + I1 + I2
    /// m12 = m21 = m2·(lc2² + l1·lc2·cos q2) + I2
    /// m22 = m2·lc2² + I2
    /// ```
    pub fn mass_matrix(&self, q2: f64) -> Matrix2<f64> {
        self.mass_matrix_at_cos(q2.cos())
    }

    /// [`Self::mass_matrix`] from `cos q2`, so that callers which already have it
    /// (see [`Self::acceleration`]) do not evaluate the cosine again.
    #[inline]
    fn mass_matrix_at_cos(&self, cos_q2: f64) -> Matrix2<f64> {
        let k = self.m2 * self.l1 * self.lc2 * cos_q2;
        let m22 = self.m2 * self.lc2 * self.lc2 + self.i2;
        let m12 = m22 + k;
        let m11 =
            self.m1 * self.lc1 * self.lc1 + self.m2 * self.l1 * self.l1 + self.i1 + m22 + 2.0 * k;
        Matrix2::new(m11, m12, m12, m22)
    }

    /// Coriolis and centrifugal torques c(q, q̇) (eq. 14), with h = m2·l1·lc2·sin q2:
    /// `c = [−h·(2·q̇1·q̇2 + q̇2²), h·q̇1²]`.
    pub fn coriolis(&self, q: &Vector2<f64>, dq: &Vector2<f64>) -> Vector2<f64> {
        self.coriolis_at_sin(q[1].sin(), dq)
    }

    /// [`Self::coriolis`] from `sin q2`.
    #[inline]
    fn coriolis_at_sin(&self, sin_q2: f64, dq: &Vector2<f64>) -> Vector2<f64> {
        let h = self.m2 * self.l1 * self.lc2 * sin_q2;
        Vector2::new(
            -h * (2.0 * dq[0] * dq[1] + dq[1] * dq[1]),
            h * dq[0] * dq[0],
        )
    }

    /// Gravity torques G(q) = ∂P/∂q (eq. 13 corrected):
    /// `G = [g·(m1·lc1 + m2·l1)·cos q1 + g·m2·lc2·cos(q1+q2), g·m2·lc2·cos(q1+q2)]`.
    pub fn gravity(&self, q: &Vector2<f64>) -> Vector2<f64> {
        self.gravity_at_cos(q[0].cos(), (q[0] + q[1]).cos())
    }

    /// [`Self::gravity`] from `cos q1` and `cos(q1+q2)`.
    #[inline]
    fn gravity_at_cos(&self, cos_q1: f64, cos_q12: f64) -> Vector2<f64> {
        let a = self.g * (self.m1 * self.lc1 + self.m2 * self.l1);
        let b = self.g * self.m2 * self.lc2;
        Vector2::new(a * cos_q1 + b * cos_q12, b * cos_q12)
    }

    /// Jacobian ∂G/∂q (the 2×2 matrix eq. 30 should print); symmetric, being the
    /// Hessian of the potential energy.
    pub fn gravity_jacobian(&self, q: &Vector2<f64>) -> Matrix2<f64> {
        let a = self.g * (self.m1 * self.lc1 + self.m2 * self.l1);
        let b = self.g * self.m2 * self.lc2;
        let s12 = b * (q[0] + q[1]).sin();
        Matrix2::new(-a * q[0].sin() - s12, -s12, -s12, -s12)
    }

    /// Joint torques that hold the arm at rest at `q`: τ = G(q).
    pub fn holding_torque(&self, q: &Vector2<f64>) -> Vector2<f64> {
        self.gravity(q)
    }

    /// Joint accelerations q̈ = M(q)⁻¹ (τ − c(q, q̇) − G(q) − b∘q̇), computed by an
    /// LDLᵀ solve of the 2×2 system (eq. 15 solved for q̈).
    ///
    /// This is the integrator's inner loop, and its trigonometry costs more than the
    /// arithmetic: it takes two `sin_cos` calls (of q1 and q2) and forms
    /// cos(q1+q2) = cos q1·cos q2 − sin q1·sin q2 from them, instead of separate calls
    /// for cos q1, cos q2, sin q2 and cos(q1+q2). The result differs from
    /// [`Self::gravity`]'s direct cos(q1+q2) only in the last bits.
    pub fn acceleration(
        &self,
        q: &Vector2<f64>,
        dq: &Vector2<f64>,
        tau: &Vector2<f64>,
    ) -> Vector2<f64> {
        let (sin_q1, cos_q1) = q[0].sin_cos();
        let (sin_q2, cos_q2) = q[1].sin_cos();
        let cos_q12 = cos_q1 * cos_q2 - sin_q1 * sin_q2;
        let m = self.mass_matrix_at_cos(cos_q2);
        let damping = Vector2::new(self.b1 * dq[0], self.b2 * dq[1]);
        let rhs =
            tau - self.coriolis_at_sin(sin_q2, dq) - self.gravity_at_cos(cos_q1, cos_q12) - damping;
        solve_spd2(&m, &rhs)
    }

    /// An upper estimate (1/s) of the spectral radius of the Jacobian of the first-order
    /// dynamics ẋ = (q̇, q̈) at velocity `dq`, valid for every pose: what limits an
    /// explicit integrator's step. The sum of
    ///
    /// - damping: the largest eigenvalue of M(q)⁻¹·diag(b) over all q2. M is affine in
    ///   cos q2, so the Rayleigh quotient xᵀDx / xᵀM(q2)x is largest at cos q2 = ±1, where
    ///   the 2×2 generalised eigenvalue has a closed form;
    /// - gravity: √(‖∂G/∂q‖ / λ_min(M)), the frequency of the stiffest pendulum mode,
    ///   with ‖∂G/∂q‖ ≤ |g|·(m1·lc1 + m2·l1 + 2·m2·lc2);
    /// - Coriolis: ‖∂c/∂q̇‖_F / λ_min(M) at `dq` (it grows with the speed);
    ///
    /// λ_min(M) taken over all q2, again at cos q2 = ±1 (λ_min is concave in the entries).
    pub fn stiffness(&self, dq: &Vector2<f64>) -> f64 {
        let (mut damping, mut lambda_min) = (0.0_f64, f64::INFINITY);
        for c in [1.0, -1.0] {
            let m = self.mass_matrix(if c > 0.0 { 0.0 } else { std::f64::consts::PI });
            let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(0, 1)];
            let trace = m[(0, 0)] + m[(1, 1)];
            let gap = ((m[(0, 0)] - m[(1, 1)]).powi(2) + 4.0 * m[(0, 1)].powi(2)).sqrt();
            lambda_min = lambda_min.min(0.5 * (trace - gap));
            // det(D − λM) = 0: λ²·det M − λ·(b1·m22 + b2·m11) + b1·b2 = 0.
            let p = self.b1 * m[(1, 1)] + self.b2 * m[(0, 0)];
            let disc = (p * p - 4.0 * det * self.b1 * self.b2).max(0.0);
            damping = damping.max((p + disc.sqrt()) / (2.0 * det));
        }
        let gravity_gradient =
            self.g.abs() * (self.m1 * self.lc1 + self.m2 * self.l1 + 2.0 * self.m2 * self.lc2);
        let gravity = (gravity_gradient / lambda_min).sqrt();
        let h = self.m2 * self.l1 * self.lc2;
        let coriolis =
            2.0 * h * (dq[1] * dq[1] + (dq[0] + dq[1]).powi(2) + dq[0] * dq[0]).sqrt() / lambda_min;
        damping + gravity + coriolis
    }

    /// Kinetic energy K = ½·q̇ᵀ M(q) q̇ (eq. 3–4) in J.
    pub fn kinetic_energy(&self, q: &Vector2<f64>, dq: &Vector2<f64>) -> f64 {
        0.5 * dq.dot(&(self.mass_matrix(q[1]) * dq))
    }

    /// Potential energy P = g·m1·lc1·sin q1 + g·m2·(l1·sin q1 + lc2·sin(q1+q2))
    /// (eq. 7 corrected), zero when both links are horizontal, in J.
    pub fn potential_energy(&self, q: &Vector2<f64>) -> f64 {
        self.g
            * (self.m1 * self.lc1 * q[0].sin()
                + self.m2 * (self.l1 * q[0].sin() + self.lc2 * (q[0] + q[1]).sin()))
    }

    /// Total mechanical energy K + P in J; conserved when τ = 0 and b = 0, and
    /// non-increasing (dE/dt = −b1·q̇1² − b2·q̇2²) when τ = 0.
    pub fn total_energy(&self, q: &Vector2<f64>, dq: &Vector2<f64>) -> f64 {
        self.kinetic_energy(q, dq) + self.potential_energy(q)
    }

    /// Continuous-time linearisation ẋ = A x + B u (eq. 24–30) about the static point
    /// x = (q_eq, 0), u = τ − G(q_eq), with state x = (q1, q2, q̇1, q̇2) − (q_eq, 0).
    ///
    /// ```text
    /// A = [ 0            I          ]      B = [ 0   ]
    ///     [ −M⁻¹·∂G/∂q   −M⁻¹·diag(b) ]          [ M⁻¹ ]
    /// ```
    ///
    /// At rest the Coriolis terms have zero derivatives (they are quadratic in q̇) and
    /// the derivative of M⁻¹ multiplies τ − G = 0, so these blocks are exact. The
    /// products with M⁻¹ are computed by solves, not by inverting M.
    pub fn linearise(&self, q_eq: &Vector2<f64>) -> (Matrix4<f64>, Matrix4x2<f64>) {
        let m = self.mass_matrix(q_eq[1]);
        let k = solve_spd2_columns(&m, &self.gravity_jacobian(q_eq));
        let d = solve_spd2_columns(&m, &Matrix2::new(self.b1, 0.0, 0.0, self.b2));
        let minv = solve_spd2_columns(&m, &Matrix2::identity());
        let mut a = Matrix4::zeros();
        a.fixed_view_mut::<2, 2>(0, 2)
            .copy_from(&Matrix2::identity());
        a.fixed_view_mut::<2, 2>(2, 0).copy_from(&(-k));
        a.fixed_view_mut::<2, 2>(2, 2).copy_from(&(-d));
        let mut b = Matrix4x2::zeros();
        b.fixed_view_mut::<2, 2>(2, 0).copy_from(&minv);
        (a, b)
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::{FRAC_PI_2, PI};

    use super::*;

    fn v(a: f64, b: f64) -> Vector2<f64> {
        Vector2::new(a, b)
    }

    /// A non-default parameter set (all terms distinct and nonzero) so that tests
    /// cannot pass by a coincidence of Table 1 values.
    fn odd_params() -> ArmParams {
        ArmParams {
            m1: 7.0,
            m2: 3.0,
            l1: 1.3,
            lc1: 0.4,
            lc2: 0.55,
            i1: 0.7,
            i2: 0.2,
            g: 9.7,
            b1: 1.5,
            b2: 0.8,
            l2: 0.9,
        }
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite_over_q2() {
        for p in [ArmParams::default(), odd_params()] {
            for k in 0..=720 {
                let q2 = -2.0 * PI + k as f64 * (4.0 * PI / 720.0);
                let m = p.mass_matrix(q2);
                assert_eq!(m[(0, 1)], m[(1, 0)]);
                let eig = m.symmetric_eigenvalues();
                assert!(eig.min() > 0.0, "q2 = {q2}: eigenvalues {eig}");
            }
        }
        // Closed form at q2 = 0 with Table 1: m22 = 150·0.64 + 50 = 146,
        // m12 = 146 + 150·0.8 = 266, m11 = 12.5 + 150 + 5 + 146 + 240 = 553.5.
        let m = ArmParams::default().mass_matrix(0.0);
        assert!((m - Matrix2::new(553.5, 266.0, 266.0, 146.0)).abs().max() < 1e-12);
    }

    #[test]
    fn gravity_closed_forms() {
        let p = ArmParams::default();
        // Hanging straight down: no gravity torque.
        assert!(p.gravity(&v(-FRAC_PI_2, 0.0)).abs().max() < 1e-12);
        // Outstretched horizontally: G1 = g·(25 + 150 + 120), G2 = g·120.
        let g0 = p.gravity(&v(0.0, 0.0));
        assert!((g0 - v(9.81 * 295.0, 9.81 * 120.0)).abs().max() < 1e-10);
        // docs/paper.md: holding torque at (−π/2, π/2) is g·m2·lc2 ≈ 1177 N·m at both joints.
        let hold = p.holding_torque(&v(-FRAC_PI_2, FRAC_PI_2));
        assert!((hold - v(1177.2, 1177.2)).abs().max() < 1e-9);
    }

    #[test]
    fn gravity_is_gradient_of_potential_and_jacobian_matches_differences() {
        let p = odd_params();
        let e = 1e-6;
        for q in [v(0.3, -1.1), v(-2.0, 2.5), v(1.0, 0.0)] {
            let gq = p.gravity(&q);
            let jac = p.gravity_jacobian(&q);
            for j in 0..2 {
                let mut dq = Vector2::zeros();
                dq[j] = e;
                let dp =
                    (p.potential_energy(&(q + dq)) - p.potential_energy(&(q - dq))) / (2.0 * e);
                assert!((dp - gq[j]).abs() < 1e-7 * (1.0 + gq[j].abs()), "dP/dq{j}");
                let dg = (p.gravity(&(q + dq)) - p.gravity(&(q - dq))) / (2.0 * e);
                assert!((dg - jac.column(j)).abs().max() < 1e-6, "dG/dq{j}");
            }
            assert_eq!(jac[(0, 1)], jac[(1, 0)]);
        }
    }

    #[test]
    fn power_balance_de_dt_equals_input_minus_damping() {
        // dE/dt = q̇ᵀ(τ − b∘q̇) follows from the Euler–Lagrange equations only when M, c
        // and G are mutually consistent (skew-symmetry of Ṁ − 2C): a strong check of
        // the Coriolis vector against the mass matrix.
        let p = odd_params();
        let q = v(0.4, -0.9);
        let dq = v(1.7, -2.3);
        let tau = v(5.0, -3.0);
        let ddq = p.acceleration(&q, &dq, &tau);
        let e = 1e-6;
        let energy = |s: f64| p.total_energy(&(q + dq * s), &(dq + ddq * s));
        let de_dt = (energy(e) - energy(-e)) / (2.0 * e);
        let power = dq.dot(&(tau - Vector2::new(p.b1 * dq[0], p.b2 * dq[1])));
        assert!(
            (de_dt - power).abs() < 1e-6 * (1.0 + power.abs()),
            "{de_dt} vs {power}"
        );
    }

    #[test]
    fn acceleration_satisfies_the_equation_of_motion() {
        let p = odd_params();
        let q = v(-0.7, 1.9);
        let dq = v(-0.4, 3.1);
        let tau = v(12.0, 4.0);
        let ddq = p.acceleration(&q, &dq, &tau);
        let residual = p.mass_matrix(q[1]) * ddq
            + p.coriolis(&q, &dq)
            + p.gravity(&q)
            + Vector2::new(p.b1 * dq[0], p.b2 * dq[1])
            - tau;
        assert!(residual.abs().max() < 1e-12, "residual {residual}");
    }

    #[test]
    fn linearise_matches_finite_differences_of_acceleration() {
        for p in [
            ArmParams {
                b1: 20.0,
                b2: 7.0,
                ..ArmParams::default()
            },
            odd_params(),
        ] {
            for q_eq in [
                v(0.0, FRAC_PI_2),
                v(-FRAC_PI_2, 0.0),
                v(-FRAC_PI_2, FRAC_PI_2),
                v(0.3, -2.0),
            ] {
                let (a, b) = p.linearise(&q_eq);
                let tau0 = p.holding_torque(&q_eq);
                // Equilibrium: zero acceleration.
                assert!(p.acceleration(&q_eq, &Vector2::zeros(), &tau0).abs().max() < 1e-12);
                let f = |x: &[f64; 4], u: &[f64; 2]| {
                    p.acceleration(
                        &(q_eq + v(x[0], x[1])),
                        &v(x[2], x[3]),
                        &(tau0 + v(u[0], u[1])),
                    )
                };
                let e = 1e-6;
                for j in 0..4 {
                    let mut xp = [0.0; 4];
                    let mut xm = [0.0; 4];
                    xp[j] = e;
                    xm[j] = -e;
                    let col = (f(&xp, &[0.0; 2]) - f(&xm, &[0.0; 2])) / (2.0 * e);
                    for i in 0..2 {
                        assert!(
                            (a[(2 + i, j)] - col[i]).abs() < 1e-6,
                            "A[{},{j}] at {q_eq}",
                            2 + i
                        );
                    }
                }
                for j in 0..2 {
                    let mut up = [0.0; 2];
                    let mut um = [0.0; 2];
                    up[j] = 1.0;
                    um[j] = -1.0;
                    let col = (f(&[0.0; 4], &up) - f(&[0.0; 4], &um)) / 2.0;
                    for i in 0..2 {
                        assert!((b[(2 + i, j)] - col[i]).abs() < 1e-12, "B[{},{j}]", 2 + i);
                    }
                }
                // Kinematic rows: q̇ = q̇ exactly.
                assert_eq!(a.fixed_view::<2, 2>(0, 0), Matrix2::zeros());
                assert_eq!(a.fixed_view::<2, 2>(0, 2), Matrix2::identity());
                assert_eq!(b.fixed_view::<2, 2>(0, 0), Matrix2::zeros());
            }
        }
    }

    #[test]
    fn hanging_linearisation_has_the_documented_modes() {
        // data/README.md: the linearisation at q0 = (−π/2, 0) with b = (200, 100)
        // has modes near 0.36 Hz (ζ ≈ 0.06) and 1.0 Hz. Undamped, the natural
        // frequencies are the generalised eigenvalues of (∂G/∂q, M).
        let p = ArmParams::default();
        let (a, _) = p.linearise(&v(-FRAC_PI_2, 0.0));
        let k = -a.fixed_view::<2, 2>(2, 0).into_owned();
        let tr = k.trace();
        let det = k.determinant();
        let disc = (tr * tr - 4.0 * det).sqrt();
        let f_lo = ((tr - disc) / 2.0).sqrt() / (2.0 * PI);
        let f_hi = ((tr + disc) / 2.0).sqrt() / (2.0 * PI);
        assert!((f_lo - 0.36).abs() < 0.01, "f_lo = {f_lo}");
        assert!((f_hi - 1.0).abs() < 0.05, "f_hi = {f_hi}");
    }
}
