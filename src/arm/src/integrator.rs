//! Fixed-step integration of the arm under zero-order-hold torques.

use nalgebra::Vector2;

use crate::{dop853, ArmError, ArmParams};

/// Default largest substep of [`Method::Rk4`], in seconds.
///
/// Chosen from measurements of classical RK4 on this arm (Table 1 values), over 10 s
/// on a 0.01 s communication grid:
///
/// | max substep | multisine run, max \|Δq\| vs. 1e-4 s | free swing, max \|ΔE\|/\|E0\| |
/// | --- | --- | --- |
/// | 2e-3 | 5.3e-8 rad | – |
/// | 1e-3 | 3.4e-9 rad | 8.5e-10 |
/// | 5e-4 | 2.1e-10 rad | 5.4e-11 |
/// | 2.5e-4 | 1.3e-11 rad | 3.4e-12 |
///
/// (multisine: [`crate::reference_run::multisine_torque`] from the hanging pose, swinging
/// up to 1.17 rad and 7.4 rad/s; free swing: released at rest from (−π/4, π/3).)
/// The plant FMU must meet 1e-8 rad and 1e-9 relative drift; 2.5e-4 s keeps both
/// about three orders of magnitude inside, so a harsher excitation than ours still
/// passes, at a cost of 40 substeps (160 evaluations of q̈) per 0.01 s step.
pub const RK4_MAX_SUBSTEP: f64 = 2.5e-4;

/// Default largest substep of [`Method::Dop853`], in seconds.
///
/// Measured over 10 s against RK4 at 2.5e-6 s (whose own error, ~1e-12 rad, is the floor
/// of these numbers), on communication grids h = 0.001 / 0.01 / 0.05 / 0.1 s, with RK4's
/// two substeps for comparison (`cargo run --release -p twolink-arm --example
/// integrator_accuracy`; cost on a quiet 2-core x86_64):
///
/// | method, max substep | q̈ evaluations per 0.05 s | µs per 0.05 s | multisine max \|Δq\| (rad), h = 0.001 / 0.01 / 0.05 / 0.1 | free swing max \|Δq\| | free swing max \|ΔE\|/\|E0\| |
/// | --- | --- | --- | --- | --- | --- |
/// | RK4, 2.5e-4 | 800 | 88.8 | 1.5e-11 / 1.3e-11 / 1.1e-11 / 1.1e-11 | 1.9e-12 | 3.4e-12 |
/// | RK4, 1e-3 | 200 | 15.0 | 3.4e-9 / 3.4e-9 / 3.4e-9 / 2.8e-9 | 1.3e-9 | 8.8e-10 |
/// | DOP853, 5e-3 | 120 | 14.1 | 1.3e-12 / 3.4e-13 / 3.2e-12 / 1.1e-13 | 2.8e-12 | 3.7e-14 |
/// | DOP853, 1e-2 | 60 | 7.0 | 1.3e-12 / 4.4e-13 / 3.2e-12 / 1.3e-13 | 5.2e-12 | 1.1e-11 |
/// | DOP853, 1.25e-2 | 48 | 4.9 | 1.3e-12 / 4.4e-13 / 3.7e-12 / 1.6e-13 | 3.8e-11 | 6.9e-11 |
/// | DOP853, 2.5e-2 | 24 | 2.2 | 1.3e-12 / 4.4e-13 / 3.7e-10 / 1.2e-10 | 3.4e-9 | 1.5e-9 |
/// | DOP853, 5e-2 | 12 | 1.2 | 1.3e-12 / 4.4e-13 / 1.2e-9 / 1.2e-8 | 2.3e-8 | 7.1e-9 |
///
/// (Grids finer than the max substep take one substep per step, so their columns agree.)
/// At 1e-2 s DOP853 is as accurate as RK4 at its default (≤ 5.2e-12 rad, three orders
/// inside 1e-8 rad; energy drift 1.1e-11, two orders inside 1e-9) for 1/13 of the
/// evaluations: 60 instead of 800 per 0.05 s step, 12.7× faster.
pub const DOP853_MAX_SUBSTEP: f64 = 1e-2;

/// Largest h·ρ of an RK4 substep, ρ = [`ArmParams::stiffness`]. Classical RK4 is stable
/// for h·|λ| up to 2.785 on the negative real axis (damping) and 2.828 on the imaginary
/// axis (swinging); 2 keeps every eigenvalue of that size inside with a margin, since ρ
/// is only an estimate along the step.
pub const RK4_STABLE_STEP_RATIO: f64 = 2.0;

/// Largest h·ρ of a DOP853 substep (its stability region reaches 5.96 or more on every
/// ray of the left half-plane; 4 keeps RK4's ~1.4× margin).
pub const DOP853_STABLE_STEP_RATIO: f64 = dop853::STABLE_STEP_RATIO;

/// The one-step method of an [`Integrator`]: both are explicit, fixed-step and
/// deterministic; they differ in order and cost per substep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Classical fourth-order Runge–Kutta, 4 evaluations of q̈ per substep.
    Rk4,
    /// Dormand–Prince 8th order (DOP853's propagating solution) at a fixed step,
    /// 12 evaluations of q̈ per substep: the default, for its larger substeps.
    #[default]
    Dop853,
}

impl Method {
    /// Default largest substep in seconds ([`RK4_MAX_SUBSTEP`], [`DOP853_MAX_SUBSTEP`]).
    pub fn default_max_substep(self) -> f64 {
        match self {
            Method::Rk4 => RK4_MAX_SUBSTEP,
            Method::Dop853 => DOP853_MAX_SUBSTEP,
        }
    }

    /// Largest h·ρ of a substep for stability.
    pub fn stable_step_ratio(self) -> f64 {
        match self {
            Method::Rk4 => RK4_STABLE_STEP_RATIO,
            Method::Dop853 => DOP853_STABLE_STEP_RATIO,
        }
    }

    /// Most substeps one [`Integrator::advance`] may take:
    /// [`MAX_EVALUATIONS_PER_ADVANCE`] / [`Method::evaluations_per_substep`].
    pub fn max_substeps_per_advance(self) -> u64 {
        MAX_EVALUATIONS_PER_ADVANCE / u64::from(self.evaluations_per_substep())
    }

    /// Evaluations of q̈ per substep.
    pub fn evaluations_per_substep(self) -> u32 {
        match self {
            Method::Rk4 => 4,
            Method::Dop853 => dop853::STAGES as u32,
        }
    }
}

/// Upper bound on the evaluations of q̈ one [`Integrator::advance`] call may make, so
/// that an absurd step size is an error instead of a hang: 4e7 evaluations, a few
/// seconds of CPU time (1e7 RK4 substeps, 2500 s of simulated time at its default
/// substep; 3.3e6 DOP853 substeps, 33,000 s at its default).
pub const MAX_EVALUATIONS_PER_ADVANCE: u64 = 40_000_000;

/// Relative slack of the energy check of [`Integrator::advance`]: the energy error of
/// either method on this arm is ~1e-12 of the energies involved per step at its default
/// substep; an unstable integration gains energy exponentially, so 1e-6 separates the two.
pub const ENERGY_CHECK_TOLERANCE: f64 = 1e-6;

/// Joint positions (rad) and velocities (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState {
    /// Joint angles (q1 from horizontal, q2 relative to link 1), rad.
    pub q: Vector2<f64>,
    /// Joint velocities, rad/s.
    pub dq: Vector2<f64>,
}

impl ArmState {
    /// State from positions and velocities.
    pub fn new(q: Vector2<f64>, dq: Vector2<f64>) -> Self {
        Self { q, dq }
    }

    /// At rest at `q`.
    pub fn at_rest(q: Vector2<f64>) -> Self {
        Self {
            q,
            dq: Vector2::zeros(),
        }
    }

    /// The plant FMU's default initial state: hanging straight down at rest,
    /// q = (−π/2, 0).
    pub fn hanging() -> Self {
        Self::at_rest(Vector2::new(-std::f64::consts::FRAC_PI_2, 0.0))
    }

    /// `[q1, q2, dq1, dq2]`.
    pub fn to_array(&self) -> [f64; 4] {
        [self.q[0], self.q[1], self.dq[0], self.dq[1]]
    }

    /// Inverse of [`ArmState::to_array`].
    pub fn from_array(x: [f64; 4]) -> Self {
        Self::new(Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]))
    }

    /// # Errors
    /// [`ArmError::NonFiniteState`] naming the first NaN/∞ component.
    pub fn check_finite(&self) -> Result<(), ArmError> {
        match first_non_finite(self) {
            None => Ok(()),
            Some((name, value)) => Err(ArmError::NonFiniteState { name, value }),
        }
    }
}

const STATE_NAMES: [&str; 4] = ["q1", "q2", "dq1", "dq2"];

fn first_non_finite(s: &ArmState) -> Option<(&'static str, f64)> {
    STATE_NAMES
        .iter()
        .zip(s.to_array())
        .find(|(_, v)| !v.is_finite())
        .map(|(n, v)| (*n, v))
}

/// A fixed-step one-step [`Method`] (DOP853 by default, or classical RK4) with equal
/// substeps inside each communication step and the torque held constant over the step
/// (zero-order hold).
///
/// A step of length h is split into n = max(⌈h / max_substep⌉, ⌈h·ρ / r⌉) equal
/// substeps, ρ the stiffness estimate of [`ArmParams::stiffness`] at the step's start and
/// r the method's [`Method::stable_step_ratio`]: the second term keeps the method inside
/// its stability region when the damping is stiff (b1 = 1e6 N·m·s/rad needs RK4 substeps
/// of 1.4e-4 s, below its default 2.5e-4 s) and is inactive for the default arm (ρ ≈ 30
/// 1/s at rest). After the step the energy is checked: with constant torques it can rise
/// by at most τ·Δq, and a step that gains more is refused as [`ArmError::Unstable`]
/// rather than returned. (For the accuracy term, a ratio within 1e-9 of an integer is
/// taken as that integer, so a step that is a multiple of the substep in decimal but not
/// quite in binary does not get one extra substep.) Because n depends only on h, and the
/// arithmetic is a fixed sequence of IEEE operations, the result is bit-for-bit
/// reproducible for given inputs — a property the FMU's get/set-state round trip relies
/// on. No step-size control means no hidden history: the outcome of a step depends only
/// on (method, max_substep, params, state, τ, h).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Integrator {
    method: Method,
    max_substep: f64,
}

impl Default for Integrator {
    /// The default method at its default substep.
    fn default() -> Self {
        Self::with_method(Method::default())
    }
}

impl Integrator {
    /// `method` at its [`Method::default_max_substep`].
    pub fn with_method(method: Method) -> Self {
        Self {
            method,
            max_substep: method.default_max_substep(),
        }
    }

    /// `method` with a custom largest substep in seconds.
    ///
    /// # Errors
    /// [`ArmError::InvalidMaxSubstep`] unless `max_substep` is finite and > 0.
    pub fn new(method: Method, max_substep: f64) -> Result<Self, ArmError> {
        if max_substep.is_finite() && max_substep > 0.0 {
            Ok(Self {
                method,
                max_substep,
            })
        } else {
            Err(ArmError::InvalidMaxSubstep { max_substep })
        }
    }

    /// The one-step method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// The largest substep in seconds.
    pub fn max_substep(&self) -> f64 {
        self.max_substep
    }

    /// Number of equal substeps for a step of `h` seconds from velocity `dq`: the
    /// accuracy count of [`Integrator::substeps`], raised when the stiffness needs more.
    fn stable_substeps(
        &self,
        params: &ArmParams,
        dq: &Vector2<f64>,
        h: f64,
    ) -> Result<u64, ArmError> {
        let accurate = self.substeps(h)?;
        let stiffness = params.stiffness(dq);
        let stable = (h * stiffness / self.method.stable_step_ratio()).ceil();
        if stable.is_nan() || stable > self.method.max_substeps_per_advance() as f64 {
            return Err(ArmError::TooStiff {
                h,
                stiffness,
                substeps: stable,
                limit: self.method.max_substeps_per_advance(),
            });
        }
        // stable ≤ 1e7 is an exact integer in f64.
        Ok(accurate.max(stable as u64))
    }

    /// Number of equal substeps used for a step of `h` seconds (h must be valid), for
    /// accuracy alone.
    fn substeps(&self, h: f64) -> Result<u64, ArmError> {
        let ratio = h / self.max_substep;
        let nearest = ratio.round();
        let n = if (ratio - nearest).abs() <= 1e-9 * nearest {
            nearest
        } else {
            ratio.ceil()
        };
        let n = n.max(1.0);
        if n > self.method.max_substeps_per_advance() as f64 {
            return Err(ArmError::TooManySubsteps {
                h,
                max_substep: self.max_substep,
                substeps: n,
                limit: self.method.max_substeps_per_advance(),
            });
        }
        // n ≤ 1e7 is an exact integer in f64.
        Ok(n as u64)
    }

    /// Advances `state` by `h` seconds under the constant torque `tau` (N·m).
    ///
    /// All inputs are validated on every call (a dozen comparisons, negligible next to
    /// the 4·n or 12·n evaluations of the dynamics), so an error never leaves a half-updated
    /// state: on `Err` the caller simply keeps its previous state.
    ///
    /// # Errors
    /// - [`ArmError::InvalidParameter`] if `params.validate()` fails,
    /// - [`ArmError::NonFiniteTorque`] naming the joint of a NaN/∞ torque,
    /// - [`ArmError::NonFiniteState`] for a NaN/∞ input state,
    /// - [`ArmError::InvalidStepSize`] unless h is finite and > 0,
    /// - [`ArmError::TooManySubsteps`] if h needs more than [`Method::max_substeps_per_advance`],
    /// - [`ArmError::Diverged`] if the result is not finite (e.g. τ = 1e300).
    ///
    /// ```
    /// use nalgebra::Vector2;
    /// use twolink_arm::{ArmParams, ArmState, Integrator};
    /// let p = ArmParams::default();
    /// let s0 = ArmState::at_rest(Vector2::new(-1.0, 0.5));
    /// // Gravity compensation holds the arm still.
    /// let s1 = Integrator::default().advance(&p, &s0, p.holding_torque(&s0.q), 0.01).unwrap();
    /// assert!((s1.q - s0.q).norm() < 1e-12);
    /// ```
    pub fn advance(
        &self,
        params: &ArmParams,
        state: &ArmState,
        tau: Vector2<f64>,
        h: f64,
    ) -> Result<ArmState, ArmError> {
        params.validate()?;
        for (j, &value) in tau.iter().enumerate() {
            if !value.is_finite() {
                return Err(ArmError::NonFiniteTorque {
                    joint: j + 1,
                    value,
                });
            }
        }
        state.check_finite()?;
        if !(h.is_finite() && h > 0.0) {
            return Err(ArmError::InvalidStepSize { h });
        }
        let n = self.stable_substeps(params, &state.dq, h)?;
        let dt = h / n as f64;
        let mut s = *state;
        // The match outside the loop keeps each loop a plain sequence of its method's steps.
        match self.method {
            Method::Rk4 => (0..n).for_each(|_| s = rk4_step(params, &s, &tau, dt)),
            Method::Dop853 => (0..n).for_each(|_| s = dop853::step(params, &s, &tau, dt)),
        }
        if let Some((name, value)) = first_non_finite(&s) {
            return Err(ArmError::Diverged { name, value, h });
        }
        check_energy(params, state, &s, &tau, h)?;
        Ok(s)
    }
}

/// With τ constant over the step, E(end) − E(start) = τ·Δq − ∫ bᵢ·q̇ᵢ² dt ≤ τ·Δq
/// (Coriolis forces do no work). A numerical solution that gains more than that, beyond
/// [`ENERGY_CHECK_TOLERANCE`] of the energies involved, has gone unstable.
fn check_energy(
    p: &ArmParams,
    start: &ArmState,
    end: &ArmState,
    tau: &Vector2<f64>,
    h: f64,
) -> Result<(), ArmError> {
    let (k0, k1) = (
        p.kinetic_energy(&start.q, &start.dq),
        p.kinetic_energy(&end.q, &end.dq),
    );
    let (p0, p1) = (p.potential_energy(&start.q), p.potential_energy(&end.q));
    let work = tau.dot(&(end.q - start.q));
    let excess = (k1 + p1) - (k0 + p0) - work;
    let scale = k0 + k1 + p0.abs() + p1.abs() + work.abs();
    if excess > ENERGY_CHECK_TOLERANCE * scale {
        return Err(ArmError::Unstable { excess, h });
    }
    Ok(())
}

/// One classical RK4 step of the first-order system ẋ = (q̇, q̈(q, q̇, τ)).
#[inline]
fn rk4_step(p: &ArmParams, s: &ArmState, tau: &Vector2<f64>, dt: f64) -> ArmState {
    let half = 0.5 * dt;
    let (q, v) = (s.q, s.dq);
    let a1 = p.acceleration(&q, &v, tau);
    let (q2, v2) = (q + v * half, v + a1 * half);
    let a2 = p.acceleration(&q2, &v2, tau);
    let (q3, v3) = (q + v2 * half, v + a2 * half);
    let a3 = p.acceleration(&q3, &v3, tau);
    let (q4, v4) = (q + v3 * dt, v + a3 * dt);
    let a4 = p.acceleration(&q4, &v4, tau);
    let sixth = dt / 6.0;
    ArmState {
        q: q + (v + (v2 + v3) * 2.0 + v4) * sixth,
        dq: v + (a1 + (a2 + a3) * 2.0 + a4) * sixth,
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::{FRAC_PI_2, PI};

    use super::*;
    use crate::testing::{multisine_torque, run_zoh};

    fn v(a: f64, b: f64) -> Vector2<f64> {
        Vector2::new(a, b)
    }

    fn max_dq(a: &[ArmState], b: &[ArmState]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x.q - y.q).abs().max())
            .fold(0.0, f64::max)
    }

    /// Both methods at their default substeps: the properties every method must have.
    const METHODS: [Method; 2] = [Method::Rk4, Method::Dop853];

    fn rk4() -> Integrator {
        Integrator::with_method(Method::Rk4)
    }

    #[test]
    fn substep_count_rounds_near_integers() {
        let i = rk4();
        assert_eq!(i.substeps(0.01).unwrap(), 40);
        assert_eq!(i.substeps(0.05).unwrap(), 200);
        assert_eq!(i.substeps(1e-4).unwrap(), 1);
        assert_eq!(i.substeps(0.0101).unwrap(), 41);
        assert_eq!(i.substeps(1.0).unwrap(), 4000);
        // 0.0015 / 3e-4 = 5.000000000000001 in binary: 5 substeps, not 6.
        let odd = Integrator::new(Method::Rk4, 3e-4).unwrap();
        assert_eq!(odd.substeps(0.0015).unwrap(), 5);
        let dop = Integrator::default();
        assert_eq!(dop.method(), Method::Dop853);
        assert_eq!(dop.substeps(0.05).unwrap(), 5);
        assert_eq!(dop.substeps(0.001).unwrap(), 1);
        assert_eq!(dop.substeps(0.1).unwrap(), 10);
        assert!(matches!(
            i.substeps(1e5),
            Err(ArmError::TooManySubsteps { .. })
        ));
    }

    #[test]
    fn gravity_compensation_holds_the_arm_still() {
        let p = ArmParams::default();
        for i in METHODS.map(Integrator::with_method) {
            gravity_compensation_holds(&p, &i);
        }
    }

    fn gravity_compensation_holds(p: &ArmParams, i: &Integrator) {
        // A stable pose for 10 s, and the paper's (unstable) linearisation point and
        // MPC set-point for 1 s: any spurious acceleration would show.
        for (q0, t_end) in [
            (v(-1.0, -0.3), 10.0),
            (v(0.0, FRAC_PI_2), 1.0),
            (v(-FRAC_PI_2, FRAC_PI_2), 1.0),
        ] {
            let mut s = ArmState::at_rest(q0);
            let tau = p.holding_torque(&q0);
            let steps = (t_end / 0.01f64).round() as usize;
            for _ in 0..steps {
                s = i.advance(p, &s, tau, 0.01).unwrap();
            }
            assert!((s.q - q0).abs().max() < 1e-12, "{q0}: drift {}", s.q - q0);
            assert!(s.dq.abs().max() < 1e-12);
        }
    }

    #[test]
    fn energy_is_conserved_without_torque_and_damping() {
        // Released from rest at q = (−π/4, π/3): E0 = P0 ≈ −909 J, the hanging minimum
        // is −2894 J, so ~2000 J swing between kinetic and potential energy.
        let p = ArmParams::default();
        for i in METHODS.map(Integrator::with_method) {
            let mut s = ArmState::at_rest(v(-PI / 4.0, PI / 3.0));
            let e0 = p.total_energy(&s.q, &s.dq);
            let e_min = p.potential_energy(&v(-FRAC_PI_2, 0.0));
            let mut worst: f64 = 0.0;
            let mut k_max: f64 = 0.0;
            for _ in 0..1000 {
                s = i.advance(&p, &s, Vector2::zeros(), 0.01).unwrap();
                worst = worst.max((p.total_energy(&s.q, &s.dq) - e0).abs());
                k_max = k_max.max(p.kinetic_energy(&s.q, &s.dq));
            }
            assert!(
                k_max > 1000.0,
                "the pose must exchange energy: K_max = {k_max}"
            );
            assert!(
                worst / e0.abs() < 1e-9,
                "relative drift {}",
                worst / e0.abs()
            );
            assert!(
                worst / (e0 - e_min) < 1e-9,
                "drift vs. free energy {}",
                worst / (e0 - e_min)
            );
        }
    }

    #[test]
    fn damping_dissipates_exactly_the_viscous_work() {
        // dE/dt = −b1·q̇1² − b2·q̇2² (τ = 0). E must decrease at every step, and the
        // total loss must equal ∫(b1·q̇1² + b2·q̇2²) dt (Simpson's rule on 1 ms samples).
        let p = ArmParams {
            b1: 30.0,
            b2: 10.0,
            ..ArmParams::default()
        };
        for i in METHODS.map(Integrator::with_method) {
            let h = 1e-3;
            let n = 4000;
            let mut s = ArmState::at_rest(v(0.2, 0.5));
            let e0 = p.total_energy(&s.q, &s.dq);
            let mut e_prev = e0;
            let power = |s: &ArmState| p.b1 * s.dq[0] * s.dq[0] + p.b2 * s.dq[1] * s.dq[1];
            let mut samples = vec![power(&s)];
            for _ in 0..n {
                s = i.advance(&p, &s, Vector2::zeros(), h).unwrap();
                let e = p.total_energy(&s.q, &s.dq);
                assert!(e <= e_prev, "energy rose from {e_prev} to {e}");
                e_prev = e;
                samples.push(power(&s));
            }
            let simpson: f64 = (0..n / 2)
                .map(|k| samples[2 * k] + 4.0 * samples[2 * k + 1] + samples[2 * k + 2])
                .sum::<f64>()
                * h
                / 3.0;
            let lost = e0 - e_prev;
            assert!(lost > 500.0, "lost only {lost} J");
            assert!(
                (lost - simpson).abs() < 1e-6 * lost,
                "lost {lost} vs dissipated {simpson}"
            );
        }
    }

    #[test]
    fn multisine_run_matches_a_four_times_finer_integration() {
        // Self-check of the accuracy claim behind RK4_MAX_SUBSTEP: RK4 at h/4 has
        // 256 times less error, so default − fine estimates the default's error; the
        // halving ratio confirms we are in the asymptotic O(h⁴) regime where this holds.
        let p = ArmParams::default();
        let t_end = 10.0;
        let ts = 0.01;
        let coarse = run_zoh(&rk4(), &p, ts, t_end, multisine_torque);
        let half = run_zoh(
            &Integrator::new(Method::Rk4, RK4_MAX_SUBSTEP / 2.0).unwrap(),
            &p,
            ts,
            t_end,
            multisine_torque,
        );
        let fine = run_zoh(
            &Integrator::new(Method::Rk4, RK4_MAX_SUBSTEP / 4.0).unwrap(),
            &p,
            ts,
            t_end,
            multisine_torque,
        );
        let swing = coarse
            .iter()
            .map(|s| (s.q - ArmState::hanging().q).abs().max())
            .fold(0.0, f64::max);
        assert!(swing > 0.1, "excitation too weak: max |q − q0| = {swing}");
        let err = max_dq(&coarse, &fine);
        let err_half = max_dq(&half, &fine);
        assert!(err < 1e-10, "estimated global error {err} rad");
        let ratio = err / err_half;
        // For an O(h⁴) method: (1 − 1/256)/(1/16 − 1/256) = 17 (measured: 13.3, the
        // half-step error of 1e-12 rad being close to accumulated rounding); an O(h³)
        // method would give (1 − 1/64)/(1/8 − 1/64) = 9.
        assert!(
            (11.0..24.0).contains(&ratio),
            "halving ratio {ratio}, error {err}"
        );
    }

    #[test]
    fn dop853_matches_a_fine_rk4_on_every_communication_grid() {
        // The accuracy claim behind DOP853_MAX_SUBSTEP (measured ≤ 3.2e-12 rad, the
        // reference's own rounding): on grids from 0.001 s to 0.1 s the default DOP853
        // stays within 1e-10 rad of RK4 at 1/10 of its default substep (error ~1e-15 by
        // RK4's h⁴ scaling) and within 1e-10 relative energy drift on the free swing.
        let p = ArmParams::default();
        let dop = Integrator::default();
        let fine = Integrator::new(Method::Rk4, RK4_MAX_SUBSTEP / 10.0).unwrap();
        for ts in [0.001, 0.01, 0.05, 0.1] {
            let t_end = 10.0;
            let coarse = run_zoh(&dop, &p, ts, t_end, multisine_torque);
            let reference = run_zoh(&fine, &p, ts, t_end, multisine_torque);
            let err = max_dq(&coarse, &reference);
            assert!(err < 1e-10, "h = {ts}: error {err} rad");
        }
        // Free swing at the coarsest grid: the most substeps' worth of error per step.
        let s0 = ArmState::at_rest(v(-PI / 4.0, PI / 3.0));
        let e0 = p.total_energy(&s0.q, &s0.dq);
        let mut s = s0;
        let mut worst: f64 = 0.0;
        for _ in 0..100 {
            s = dop.advance(&p, &s, Vector2::zeros(), 0.1).unwrap();
            worst = worst.max((p.total_energy(&s.q, &s.dq) - e0).abs() / e0.abs());
        }
        assert!(worst < 1e-10, "relative drift {worst}");
    }

    #[test]
    fn any_communication_step_gives_the_same_trajectory() {
        // Constant torque, so every grid holds the same input; the trajectories at
        // t = 1 s must agree to integration accuracy whatever the step.
        let p = ArmParams {
            b1: 5.0,
            ..ArmParams::default()
        };
        for i in METHODS.map(Integrator::with_method) {
            let tau = v(300.0, -150.0);
            let s0 = ArmState::at_rest(v(-1.2, 0.4));
            let end = |h: f64, n: usize| {
                let mut s = s0;
                for _ in 0..n {
                    s = i.advance(&p, &s, tau, h).unwrap();
                }
                s
            };
            let reference = end(1e-4, 10_000);
            for (h, n) in [(1e-3, 1000), (0.0125, 80), (0.1, 10), (0.25, 4), (1.0, 1)] {
                let s = end(h, n);
                let d = (s.q - reference.q)
                    .abs()
                    .max()
                    .max((s.dq - reference.dq).abs().max());
                assert!(d < 1e-10, "h = {h}: |Δx| = {d}");
            }
            assert!((reference.q - s0.q).abs().max() > 0.1);
        }
    }

    #[test]
    fn stiff_damping_stays_stable_and_matches_a_fine_integration() {
        // b1 = 1e6 N·m·s/rad is stiff: RK4 at a fixed default substep blows up (q1
        // reaches 119 rad in 10 s, every step "ok"). The stiffness bound picks
        // the substeps; the result must match an integration 16 times finer and obey
        // the physics: no torque, so energy never rises and the locked joint 1 hardly
        // moves while joint 2 falls.
        let p = ArmParams {
            b1: 1e6,
            b2: 100.0,
            ..ArmParams::default()
        };
        let s0 = ArmState::at_rest(v(-FRAC_PI_2, FRAC_PI_2 - 0.3));
        let run = |i: &Integrator| {
            let mut s = s0;
            let mut e_prev = p.total_energy(&s.q, &s.dq);
            for _ in 0..1000 {
                s = i.advance(&p, &s, Vector2::zeros(), 0.01).unwrap();
                let e = p.total_energy(&s.q, &s.dq);
                assert!(
                    e <= e_prev + 1e-9 * e_prev.abs(),
                    "energy rose {e_prev} -> {e}"
                );
                e_prev = e;
            }
            s
        };
        // RK4 16 times finer than its default: below the stiffness bound of either.
        let fine = run(&Integrator::new(Method::Rk4, RK4_MAX_SUBSTEP / 16.0).unwrap());
        // Each method's real-axis stability limit of h·|λ|.
        for (method, limit) in [(Method::Rk4, 2.785), (Method::Dop853, 6.39)] {
            let coarse = run(&Integrator::with_method(method));
            assert!(
                (coarse.q - fine.q).abs().max() < 1e-9,
                "{method:?}: {coarse:?} vs {fine:?}"
            );
            assert!(
                (coarse.q[0] + FRAC_PI_2).abs() < 1e-3,
                "q1 = {}",
                coarse.q[0]
            );
            assert!(coarse.q[1] < 0.5, "link 2 fell: q2 = {}", coarse.q[1]);
            // The bound is what forced the smaller substeps.
            let rho = p.stiffness(&Vector2::zeros());
            let h = method.default_max_substep();
            assert!(h * rho > limit, "{method:?}: h·ρ = {}", h * rho);
        }
    }

    #[test]
    fn the_stiffness_estimate_bounds_the_damping_eigenvalues() {
        // At every q2 the eigenvalues of M⁻¹·diag(b) are at most the estimate's damping
        // part (here the whole estimate minus the gravity and Coriolis parts at rest).
        let p = ArmParams {
            b1: 3e4,
            b2: 7e3,
            ..ArmParams::default()
        };
        let rho = p.stiffness(&Vector2::zeros());
        let mut worst: f64 = 0.0;
        for k in 0..=360 {
            let m = p.mass_matrix(k as f64 * PI / 180.0);
            let d = nalgebra::Matrix2::new(p.b1, 0.0, 0.0, p.b2);
            let eig = (m.try_inverse().unwrap() * d).complex_eigenvalues();
            worst = worst.max(eig.iter().map(|z| z.norm()).fold(0.0, f64::max));
        }
        assert!(worst <= rho, "{worst} > {rho}");
        assert!(worst > 0.9 * rho, "estimate too loose: {worst} vs {rho}");
    }

    #[test]
    fn damping_too_stiff_for_any_substep_is_an_error() {
        let p = ArmParams {
            b1: 1e300,
            ..ArmParams::default()
        };
        let e = Integrator::default()
            .advance(&p, &ArmState::hanging(), Vector2::zeros(), 0.01)
            .unwrap_err();
        assert!(matches!(e, ArmError::TooStiff { .. }), "{e}");
        assert!(e.to_string().contains("too stiff"), "{e}");
    }

    #[test]
    fn an_energy_gain_beyond_the_torques_work_is_refused() {
        let p = ArmParams::default();
        let start = ArmState::at_rest(v(-1.0, 0.5));
        let tau = v(100.0, 0.0);
        // Moving 0.01 rad against τ = 100 N·m is worth at most 1 J plus gravity's share;
        // a state at 10 rad/s afterwards is hundreds of joules out of nowhere.
        let jump = ArmState::new(v(-0.99, 0.5), v(10.0, 0.0));
        assert!(matches!(
            check_energy(&p, &start, &jump, &tau, 0.01),
            Err(ArmError::Unstable { .. })
        ));
        let honest = Integrator::default()
            .advance(&p, &start, tau, 0.01)
            .unwrap();
        assert_eq!(check_energy(&p, &start, &honest, &tau, 0.01), Ok(()));
    }

    #[test]
    fn advance_is_deterministic() {
        let p = ArmParams::default();
        for i in METHODS.map(Integrator::with_method) {
            let a = run_zoh(&i, &p, 0.0137, 3.0, multisine_torque);
            let b = run_zoh(&i, &p, 0.0137, 3.0, multisine_torque);
            let bits = |s: &[ArmState]| {
                s.iter()
                    .flat_map(|x| x.to_array().map(f64::to_bits))
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&a), bits(&b));
        }
    }

    #[test]
    fn bad_inputs_are_rejected_with_typed_errors() {
        let p = ArmParams::default();
        let i = Integrator::default();
        let s = ArmState::hanging();
        let z = Vector2::zeros();
        assert_eq!(
            i.advance(&p, &s, v(0.0, f64::NAN), 0.01)
                .unwrap_err()
                .to_string(),
            "joint torque tau2 = NaN is not finite"
        );
        assert!(matches!(
            i.advance(&p, &s, v(f64::INFINITY, 0.0), 0.01),
            Err(ArmError::NonFiniteTorque { joint: 1, .. })
        ));
        for h in [0.0, -0.01, f64::NAN, f64::INFINITY] {
            assert!(
                matches!(
                    i.advance(&p, &s, z, h),
                    Err(ArmError::InvalidStepSize { .. })
                ),
                "h = {h}"
            );
        }
        assert!(matches!(
            i.advance(&p, &s, z, 1e5),
            Err(ArmError::TooManySubsteps { .. })
        ));
        let bad = ArmParams { i2: -1.0, ..p };
        assert!(matches!(
            i.advance(&bad, &s, z, 0.01),
            Err(ArmError::InvalidParameter { name: "I2", .. })
        ));
        let nan_state = ArmState::new(v(0.0, 0.0), v(0.0, f64::NAN));
        assert!(matches!(
            i.advance(&p, &nan_state, z, 0.01),
            Err(ArmError::NonFiniteState { name: "dq2", .. })
        ));
        assert!(matches!(
            i.advance(&p, &s, v(1e300, 0.0), 1.0),
            Err(ArmError::Diverged { .. })
        ));
        for m in [0.0, -1e-3, f64::NAN] {
            assert!(matches!(
                Integrator::new(Method::Dop853, m),
                Err(ArmError::InvalidMaxSubstep { .. })
            ));
        }
    }
}
