//! The local identification campaign: a short experiment at each pose of a grid over
//! the workspace, each identified by N4SID (MOESP, `twolink-sysid`, the engine of
//! `twolink identify`) and realised in output coordinates, giving a
//! [`ModelSet`] for the gain-scheduled MPC ([`twolink_controller::Mpc::scheduled`]).
//!
//! Each experiment runs the arm (the plant FMU's integrator, `twolink-arm`, with the
//! pipeline's damping) in process, in two phases:
//! 1. **settle** ([`CampaignOptions::settle_seconds`]): a joint PID around the pose
//!    from rest there — the servo holding the arm — until the torque is constant; the
//!    *holding torque* `tau` of the local model is the mean applied torque over the last
//!    second, measured, not the physics `G(q)`;
//! 2. **excite** ([`CampaignOptions::excite_seconds`]): the holding torque plus the
//!    pipeline's PRBS (±50 / ±10 N·m, one bit per 4 samples), under a *static* joint
//!    stiffness `τ = τ_exc + Kp (q_pose − q)` (Kp = (3000, 2000) N·m/rad, more than the
//!    largest negative gravity stiffness, 1177 N·m/rad of link 2 upright; the arm's own
//!    viscous damping damps the loop).
//!
//! Why a static stabiliser, and the loop identified rather than the arm: where link 2
//! is above horizontal the arm is open-loop unstable, and an unstable model's
//! simulation-error estimate of B (how `twolink-sysid` estimates B) is meaningless (the
//! regressors grow like 1.1^600: we measured DC gains of determinant 1e-60 from those
//! poses identified on the total torque). So N4SID identifies the *stable* loop from
//! `τ_exc` to `q`, `x⁺ = A_cl x + B_cl δτ_exc`, and the arm follows exactly from the
//! known output feedback `δτ = δτ_exc − Kp C x`: `A = A_cl + B_cl Kp C`, `B = B_cl`, with
//! `u0` the mean applied torque. The fits reported are those of the loop.
//!
//! The default grid ([`CampaignOptions::default`]): q1 = −π/2 + (−0.8, −0.4, 0, 0.4),
//! q2 = π/2 + (−1.5, −1, −0.5, 0, 0.4, 0.8) rad — 24 poses covering the four tracking
//! tasks of the scheduled-MPC section (the swing-up from hanging, the 0.4 m circle, the
//! figure-eight and the line), q* itself among them.

use crate::design::{DAMPING, PRBS_AMPLITUDE, PRBS_CLOCK, TS};
use anyhow::{Context, Result};
use std::f64::consts::FRAC_PI_2;
use std::time::Instant;
use twolink_arm::nalgebra::{DMatrix, Vector2};
use twolink_arm::{ArmParams, ArmState, Integrator};
use twolink_cosim::{excitation, Channel, Signal};
use twolink_lti::model_set::{to_output_coordinates, validation_fit, LocalModel, ModelSet};
use twolink_lti::StateSpaceModel;
use twolink_sysid::{identify, Dataset, Options, OrderSelection};

/// What the campaign runs (every field documented with its default).
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignOptions {
    /// Grid values of q1 and q2 (rad); the poses are their product.
    pub q1: Vec<f64>,
    pub q2: Vec<f64>,
    /// Settle phase (s). Default 10.
    pub settle_seconds: f64,
    /// Excitation phase (s), the identification data. Default 30 (600 samples).
    pub excite_seconds: f64,
    /// PRBS amplitude per joint (N·m) and clock (samples). Default the pipeline's.
    pub prbs_amplitude: [f64; 2],
    pub prbs_clock: usize,
    /// PID of the settle phase (N·m/rad, N·m·s/rad, N·m/(rad·s)). Default Kp = (5000,
    /// 2500), Kd = (500, 250), Ki = (2500, 1250): stiff enough that the arm, started
    /// at rest under no torque, sags less than ~0.5 rad before the integrator holds it,
    /// and a sampled derivative gentle enough for the hanging poses. There (cos q2 ≈ 1)
    /// the mass matrix is nearly singular — smallest eigenvalue ≈ 15 kg·m² at q2 = 0,
    /// against ≈ 61 at q2 = π/2 — so Kd·Ts over that inertia is of order 1: with the
    /// former Kd = (1000, 500), Ki = (5000, 2500) the sampled PID oscillated at the
    /// hanging pose (−π/2, 0.07), the excitation started from a swing of 0.3 / 0.6 rad
    /// and the local model was the campaign's worst (pole-modulus error 0.136, its value
    /// depending on the PRBS realisation); with these gains the swing stays below
    /// 0.06 rad and the error is below 0.001 (`examples/swing_up_campaign.rs`).
    pub settle_kp: [f64; 2],
    pub settle_kd: [f64; 2],
    pub settle_ki: [f64; 2],
    /// Static stiffness of the excitation phase (N·m/rad). Default (3000, 2000).
    pub excite_kp: [f64; 2],
    /// Model order. Default 4 (the order the pipeline chooses at q*).
    pub order: usize,
    /// Seed of the PRBS (pose `i` uses `seed + i`).
    pub seed: u64,
}

impl Default for CampaignOptions {
    fn default() -> Self {
        CampaignOptions {
            q1: [-0.8, -0.4, 0.0, 0.4]
                .iter()
                .map(|d| -FRAC_PI_2 + d)
                .collect(),
            q2: [-1.5, -1.0, -0.5, 0.0, 0.4, 0.8]
                .iter()
                .map(|d| FRAC_PI_2 + d)
                .collect(),
            settle_seconds: 10.0,
            excite_seconds: 30.0,
            prbs_amplitude: PRBS_AMPLITUDE,
            prbs_clock: PRBS_CLOCK,
            settle_kp: [5000.0, 2500.0],
            settle_kd: [500.0, 250.0],
            settle_ki: [2500.0, 1250.0],
            excite_kp: [3000.0, 2000.0],
            order: 4,
            seed: 1,
        }
    }
}

impl CampaignOptions {
    /// The grid's poses, q2 fastest.
    pub fn poses(&self) -> Vec<[f64; 2]> {
        self.q1
            .iter()
            .flat_map(|&a| self.q2.iter().map(move |&b| [a, b]))
            .collect()
    }
}

/// What one pose's experiment and identification gave.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseResult {
    pub q: [f64; 2],
    /// Measured holding torque (N·m) and the physics `G(q)` for comparison.
    pub holding: [f64; 2],
    pub gravity: [f64; 2],
    /// max |q − q_pose| during the excitation (rad).
    pub max_deviation: [f64; 2],
    /// Validation simulation fit (%), per joint.
    pub fit_percent: Vec<f64>,
    /// Condition number of the observability matrix of the output-coordinates basis.
    pub basis_condition: f64,
}

/// The campaign's result: the model set and per-pose figures.
#[derive(Debug, Clone)]
pub struct Campaign {
    pub set: ModelSet,
    pub poses: Vec<PoseResult>,
    /// Wall time of the experiments and of the identifications (s).
    pub experiment_seconds: f64,
    pub identification_seconds: f64,
}

/// The arm of every run: Table 1 with the pipeline's damping.
pub fn damped_arm() -> ArmParams {
    ArmParams {
        b1: DAMPING[0],
        b2: DAMPING[1],
        ..ArmParams::default()
    }
}

/// Run the campaign on `params`.
pub fn run(options: &CampaignOptions, params: &ArmParams) -> Result<Campaign> {
    let mut models = Vec::new();
    let mut poses = Vec::new();
    let (mut experiment_seconds, mut identification_seconds) = (0.0, 0.0);
    for (i, q) in options.poses().into_iter().enumerate() {
        let t0 = Instant::now();
        let PoseData {
            data,
            applied,
            holding,
            max_deviation,
        } = experiment(options, params, q, i as u64)?;
        experiment_seconds += t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let opts = Options {
            order: OrderSelection::Fixed(options.order),
            compare_splits: false,
            ..Options::default()
        };
        let identified = identify(&data, &opts)
            .with_context(|| format!("identification at pose ({:.3}, {:.3})", q[0], q[1]))?;
        let arm = open_loop(&identified.model, &options.excite_kp, &applied);
        let (model, state_offset, basis_condition) = to_output_coordinates(&arm)
            .with_context(|| format!("output coordinates at pose ({:.3}, {:.3})", q[0], q[1]))?;
        identification_seconds += t1.elapsed().as_secs_f64();
        let fit_percent = validation_fit(&model);
        let g = params.gravity(&Vector2::new(q[0], q[1]));
        poses.push(PoseResult {
            q,
            holding,
            gravity: [g[0], g[1]],
            max_deviation,
            fit_percent: fit_percent.clone(),
            basis_condition,
        });
        models.push(LocalModel {
            q: q.to_vec(),
            tau: holding.to_vec(),
            state_offset,
            fit_percent,
            model,
        });
    }
    let provenance = serde_json::json!({
        "tool": "twolink paper (scheduled MPC section)",
        "grid_q1": options.q1,
        "grid_q2": options.q2,
        "settle_seconds": options.settle_seconds,
        "excite_seconds": options.excite_seconds,
        "prbs_amplitude": options.prbs_amplitude,
        "prbs_clock": options.prbs_clock,
        "excite_kp": options.excite_kp,
        "identified": "the loop tau_exc -> q, the arm recovered as A = A_cl + B Kp C",
        "order": options.order,
        "seed": options.seed,
        "basis": "output coordinates [C; CA], state offset [y0; y0]",
        "damping": [params.b1, params.b2],
    });
    Ok(Campaign {
        set: ModelSet::new(models, Some(provenance))?,
        poses,
        experiment_seconds,
        identification_seconds,
    })
}

/// The arm from the identified loop `model` (input τ_exc, output q) under the static
/// stiffness `kp`: `A = A_cl + B Kp C`, `B` and `C` unchanged; `u0` and the input span
/// those of the applied torque (rows of `applied`).
fn open_loop(model: &StateSpaceModel, kp: &[f64; 2], applied: &DMatrix<f64>) -> StateSpaceModel {
    let mut arm = model.clone();
    let kp = DMatrix::from_diagonal(&twolink_arm::nalgebra::DVector::from_column_slice(kp));
    arm.a = &model.a + &model.b * kp * &model.c;
    let n = applied.nrows() as f64;
    arm.u0 = applied.row_sum().transpose() / n;
    arm.input_span = Some(twolink_arm::nalgebra::DVector::from_fn(2, |j, _| {
        let col = applied.column(j);
        col.max() - col.min()
    }));
    arm
}

/// What one pose's experiment gives: the identification data (τ_exc, q), the applied
/// torques (rows), the measured holding torque and the largest deviations.
struct PoseData {
    data: Dataset,
    applied: DMatrix<f64>,
    holding: [f64; 2],
    max_deviation: [f64; 2],
}

/// One pose: settle under the PID, measure the holding torque, excite under the static
/// stiffness; returns the identification data (τ_exc, q), the applied torques, the
/// holding torque and the largest deviations.
fn experiment(
    options: &CampaignOptions,
    params: &ArmParams,
    q_pose: [f64; 2],
    index: u64,
) -> Result<PoseData> {
    let integrator = Integrator::default();
    let mut state = ArmState::at_rest(Vector2::new(q_pose[0], q_pose[1]));
    let settle = (options.settle_seconds / TS).round() as usize;
    let last_second = (1.0 / TS).round() as usize;
    let mut integral = [0.0; 2];
    let mut holding = [0.0; 2];
    for k in 0..settle {
        let mut tau = [0.0; 2];
        for j in 0..2 {
            let e = q_pose[j] - state.q[j];
            integral[j] += e * TS;
            tau[j] = options.settle_kp[j] * e - options.settle_kd[j] * state.dq[j]
                + options.settle_ki[j] * integral[j];
            if k + last_second >= settle {
                holding[j] += tau[j] / last_second as f64;
            }
        }
        state = integrator.advance(params, &state, Vector2::new(tau[0], tau[1]), TS)?;
    }
    let n = (options.excite_seconds / TS).round() as usize;
    let channel = |j: usize| Channel {
        offset: holding[j],
        signal: Signal::Prbs {
            amplitude: options.prbs_amplitude[j],
            clock: options.prbs_clock,
        },
    };
    let excitation = excitation::generate(
        &[channel(0), channel(1)],
        n,
        TS,
        options.seed.wrapping_add(index),
    )?;
    let mut u = DMatrix::zeros(n, 2);
    let mut applied = DMatrix::zeros(n, 2);
    let mut y = DMatrix::zeros(n, 2);
    let mut max_deviation = [0.0f64; 2];
    for k in 0..n {
        let mut tau = [0.0; 2];
        for j in 0..2 {
            tau[j] = excitation[j][k] + options.excite_kp[j] * (q_pose[j] - state.q[j]);
            u[(k, j)] = excitation[j][k];
            applied[(k, j)] = tau[j];
            y[(k, j)] = state.q[j];
            max_deviation[j] = max_deviation[j].max((state.q[j] - q_pose[j]).abs());
        }
        state = integrator.advance(params, &state, Vector2::new(tau[0], tau[1]), TS)?;
    }
    let data = Dataset::new(
        TS,
        vec!["tau1".into(), "tau2".into()],
        vec!["q1".into(), "q2".into()],
        u,
        y,
    )?;
    Ok(PoseData {
        data,
        applied,
        holding,
        max_deviation,
    })
}
