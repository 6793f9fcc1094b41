//! The paper's pipeline as a library (`twolink paper` calls [`stages::run`]).
//!
//! 1. **Identification experiment** on the plant FMU (Table 1 arm, viscous joint
//!    damping b = (200, 100) N·m·s/rad) at the MPC set-point q* = (−π/2, π/2) — link 1
//!    hanging, link 2 horizontal — sampled at the controller's Ts = 0.05 s (the MPC
//!    requires model ts = Ts), `--samples` rows (paper: 20,001, i.e. 1000 s). Design
//!    and why:
//!    * *Operating torque* τ* = G(q*) = (1177.2, 1177.2) N·m (g·m2·lc2 at both joints,
//!      docs/paper.md): the data are centred where the controller works.
//!    * *Stabilised experiment.* q* cannot be excited open loop: joint 2 has zero gravity
//!      stiffness there (∂G₂/∂q₂ = −g·m2·lc2·sin(q1+q2) = 0, link 2 at the top of its
//!      gravity-torque curve), and under τ*₂ any deviation of q1+q2 lowers the gravity
//!      torque below τ*₂, so link 2 drifts upward and falls over. The experiment closes a
//!      low-gain joint PD around q* (Kp = diag(1000, 500) N·m/rad, Kd = diag(400, 200)
//!      N·m·s/rad), as a servo holding the arm would, and records the *total* applied
//!      torque τ as the input: the data are (τ, q) of the plant itself, and as the
//!      simulation is noise-free the feedback does not bias the subspace estimate
//!      (closed-loop bias comes from noise correlated with future inputs). We tried the
//!      alternative — an open-loop run 0.25 rad below q*, where gravity holds link 2: it
//!      gives ~98 % simulation fits, but a model of a stiff joint 2 that no MPC tuning
//!      could use to hold link 2 at q* (the loop diverged from every start pose).
//!    * *Why damping*: without it the arm's linearisation is undamped (poles on the unit
//!      circle); b is the value of the independent reference data set
//!      (`data/README.md`), a realistic geared joint. Every run uses this plant.
//!    * *Excitation*: seeded clocked PRBS ±50 N·m (joint 1), ±10 N·m (joint 2), one bit
//!      per 4 samples (0.2 s): flat spectrum to ≈ 2.5 Hz, covering the arm's modes and
//!      the closed-loop bandwidth; deviations stay ≈ 0.1 rad, close to linear.
//!    * *Consequence for the fits*: the model of the plant at q* has an integrator
//!      (zero stiffness), so its pure simulation over 500 s drifts and MATLAB's
//!      simulation fit is low even for a model that controls well — reported as is.
//! 2. **Identification** (in process, `twolink-sysid`, MOESP, means removed) at orders
//!    1, 2 and the automatically chosen one; both the paper's split and a disjoint one.
//! 3. **One MPC FMU per model**: a copy of the MPC FMU (`twolink_bundle::archive`) with the model in
//!    `resources/model.json`; Np = 100, Nu = 5, Ts = 0.05 s, output weights (1, 1),
//!    input weights (0, 0), input-rate weights 0.1 — MATLAB's defaults, acting as in
//!    MATLAB on variables scaled by the spans of the identification data (each model
//!    file records them; the physics model gets the same), MATLAB's default estimator —
//!    torque bounds
//!    [−3000, 3000] N·m and rate bounds ±250 N·m per sample (5 kN·m/s) — about 2.5× the
//!    holding torque, what a geared industrial joint of this size provides. A fourth
//!    controller uses the paper's "original model": the physics linearisation
//!    ([`physics::physics_model`], 0.01 rad below q*, see [`design::PHYSICS_TILT`] for
//!    why not at q*).
//! 4. **Closed loop** on the nonlinear plant FMU, every controller: the set-point q*
//!    from rest at (−π/2, π/2 − 0.3) — link 2 17° below horizontal (from the hanging
//!    pose, 90° away, no model linearised at q* kept the loop stable) — for 15 s, and a
//!    time-varying task: the tip follows a circle of radius 0.15 m through the
//!    set-point's tip position (1, −1) m, period 10 s, twice, converted to joint
//!    references by inverse kinematics (elbow q2 > 0), starting at rest at q*.
//! 5. **Trajectory tracking** ([`tracking`]): every controller on the circle, a swing-up
//!    from the hanging pose to q* (minimum-jerk, 5 s) and a straight tip line (0.5 m at
//!    0.1 m/s), each with the reference table held and previewed by the MPC FMU
//!    (`reference_file`, `preview`), with the tracking tuning of
//!    [`design::MpcTuning::tracking`] (why: its documentation).
//! 6. **Report** `DIR/report.md` with PNG figures (the paper's Figs 2–3: measured vs
//!    simulated per model; Figs 4–7: link angles and joint torques per joint, all
//!    controllers; plus the circle task), the identification and closed-loop metrics
//!    tables and the section "paper vs this implementation", whose verdicts are computed
//!    from the measured numbers.
//!
//! Every CSV is a pure function of `--samples` and `--seed` (seeded excitation, fixed-step
//! master, deterministic FMUs), so re-running gives byte-identical files.

//!
//! # Modules
//! * [`design`] — the numbers above, and the typed settings of both FMUs
//!   ([`MpcTuning`], [`PlantSettings`]) converted to FMU variable values in one place.
//! * [`config`], [`results`], [`paper_run`] — what a run is given, what each stage
//!   returns, and the whole run.
//! * [`stages`] — one function per stage, each returning a typed result; [`stages::run`]
//!   chains them.
//! * [`runs`] — the two co-simulations (plant alone, plant + MPC) as the master's
//!   generic experiment and closed loop.
//! * [`physics`], [`metrics`], [`references`] — the physics model, the closed-loop
//!   metrics, joint references read from a CSV.
//! * [`trajectories`] — the tracking tasks as reference trajectories (circle, swing-up,
//!   line) and the reference tables the MPC FMU previews.
//! * [`tracking`], [`tracking_report`] — stage 5 and its report section.
//! * [`identification_report`] — one identification's Markdown report and validation
//!   plot (`twolink identify --report/--plot`, the paper's Figs 2–3).
//! * [`report`] — `report.md` and its figures.

pub mod campaign;
pub mod config;
pub mod design;
pub mod identification_report;
pub mod metrics;
pub mod paper_run;
pub mod physics;
pub mod references;
pub mod report;
pub mod results;
pub mod runs;
pub mod scheduling;
pub mod scheduling_report;
pub mod stages;
pub mod tracking;
pub mod tracking_report;
pub mod trajectories;

pub use config::{Config, SchedulingTasks};
pub use design::{MpcTuning, PlantSettings};
pub use paper_run::PaperRun;
pub use stages::run;
