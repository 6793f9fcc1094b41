//! The report of a pipeline run: `report.md` and its PNG figures (the paper's Figs 2–7
//! equivalents and the circle task), the identification and closed-loop metrics tables,
//! and the section "paper vs this implementation", whose verdicts are computed from the
//! measured numbers.

use crate::design::{
    arm_params, CIRCLE_PERIOD, CIRCLE_RADIUS, DAMPING, PRBS_AMPLITUDE, PRBS_CLOCK, Q_SET,
    SETPOINT_SECONDS, STAB_KD, STAB_KP, TRAJECTORY_SECONDS, TS,
};
use crate::paper_run::PaperRun;
use anyhow::{Context, Result};
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use twolink_arm::nalgebra::Vector2;
use twolink_cosim::Trajectory;
use twolink_plot::{Figure, Panel};

/// The paper's identification figures (docs/paper.md).
const PAPER_FIT: [(usize, &str, &str, &str); 2] = [
    (1, "85.08", "5.915e-4", "9.671e-23"),
    (2, "96.34", "4.614e-5", "−3.561e-28 (sic)"),
];

fn f(v: f64, digits: usize) -> String {
    if v.is_nan() {
        "not settled".into()
    } else {
        format!("{v:.digits$}")
    }
}

fn save(fig: &Figure, path: &Path) -> Result<()> {
    fig.save_png(path)
        .with_context(|| format!("cannot write figure {}", path.display()))
}

fn series(tr: &Trajectory, name: &str) -> Result<Vec<f64>> {
    tr.column(name)
        .map(<[f64]>::to_vec)
        .with_context(|| format!("trajectory lacks column {name}"))
}

/// Link angles vs reference. With `window`, the y axis is the reference's range widened
/// by that many radians (runs that leave it are clipped, so a diverging loop does not
/// flatten the others).
fn angle_figure(
    title: &str,
    runs: &[(&str, &Trajectory)],
    window: Option<f64>,
    path: &Path,
) -> Result<()> {
    let mut fig = Figure::new(1100, 700).with_title(title);
    for j in 1..=2 {
        let mut panel = Panel::new(
            &format!("link {j} angle"),
            "time (s)",
            &format!("q{j} (rad)"),
        );
        for (label, tr) in runs {
            panel = panel.line(
                &format!("q{j} {label}"),
                &tr.time,
                &series(tr, &format!("q{j}"))?,
            );
        }
        if let Some((_, tr)) = runs.first() {
            let r = series(tr, &format!("q{j}_ref"))?;
            if let Some(w) = window {
                let lo = r.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                panel = panel.y_range(lo - w, hi + w);
            }
            panel = panel.dashed("reference", &tr.time, &r);
        }
        fig.push(panel);
    }
    save(&fig, path)
}

/// One panel: `column` of every run (and the first run's `reference`), the y axis
/// clipped to the reference's range ± 0.5 rad for angles, or to `y_window` otherwise,
/// so that a diverging loop does not flatten the others.
fn joint_figure(
    title: &str,
    runs: &[(&str, &Trajectory)],
    column: &str,
    reference: Option<&str>,
    y_window: Option<(f64, f64)>,
    path: &Path,
) -> Result<()> {
    let unit = if reference.is_some() { "rad" } else { "N.m" };
    let mut fig = Figure::new(1100, 450).with_title(title);
    let mut panel = Panel::new(column, "time (s)", &format!("{column} ({unit})"));
    for (label, tr) in runs {
        panel = panel.line(label, &tr.time, &series(tr, column)?);
    }
    if let (Some(r), Some((_, tr))) = (reference, runs.first()) {
        let r = series(tr, r)?;
        let lo = r.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        panel = panel
            .y_range(lo - 0.5, hi + 0.5)
            .dashed("reference", &tr.time, &r);
    } else if let Some((lo, hi)) = y_window {
        panel = panel.y_range(lo, hi);
    }
    fig.push(panel);
    save(&fig, path)
}

fn torque_figure(title: &str, runs: &[(&str, &Trajectory)], path: &Path) -> Result<()> {
    let mut fig = Figure::new(1100, 700).with_title(title);
    for j in 1..=2 {
        let mut panel = Panel::new(
            &format!("joint {j} torque"),
            "time (s)",
            &format!("tau{j} (N.m)"),
        );
        for (label, tr) in runs {
            panel = panel.line(
                &format!("tau{j} {label}"),
                &tr.time,
                &series(tr, &format!("tau{j}"))?,
            );
        }
        fig.push(panel);
    }
    save(&fig, path)
}

/// Write the figures and `report.md` of `run` into its output directory; `started` is
/// when the run began (the report gives its duration). Returns the report's path.
pub fn write(run: &PaperRun, started: Instant) -> Result<PathBuf> {
    let out = &run.config.out;
    identification_figures(run)?;
    let figures = closed_loop_figures(run)?;
    let mut md = String::new();
    title(&mut md, run, started);
    experiment_section(&mut md, run);
    models_section(&mut md, run);
    controllers_section(&mut md, run);
    closed_loop_section(&mut md, run, &figures);
    md.push_str(&crate::tracking_report::section(run, out)?);
    if let Some(scheduling) = &run.scheduling {
        md.push_str(&crate::scheduling_report::section(scheduling, out)?);
    }
    comparison_section(&mut md, run);
    let report = out.join("report.md");
    twolink_files::write_atomic(&report, md.as_bytes())?;
    Ok(report)
}

/// The paper's Figs 2–3: measured vs simulated, one figure per identified model.
fn identification_figures(run: &PaperRun) -> Result<()> {
    let out = &run.config.out;
    let models = &run.identification.models;
    for m in models {
        let fig = out.join(format!("fig_identification_{}.png", m.label));
        crate::identification_report::write_validation_plot(
            &m.identified,
            &run.identification.data,
            &fig,
        )?;
    }
    Ok(())
}

/// The closed-loop figures (the paper's Figs 4–7 and the circle task), as (caption,
/// file) in the order the report shows them.
fn closed_loop_figures(run: &PaperRun) -> Result<Vec<(String, String)>> {
    let out = &run.config.out;
    let e = &run.experiment;
    let loops = &run.closed_loops.runs;
    let mut figures: Vec<(String, String)> = Vec::new();
    let sp_runs: Vec<(&str, &Trajectory)> = loops
        .iter()
        .map(|r| (r.label.as_str(), &r.setpoint))
        .collect();
    // The paper's Figs 4–7: per joint, every controller against the reference.
    for (fig, caption, column, reference) in [
        (
            "fig4_link1_angle.png",
            "Fig. 4 equivalent: link 1 angle, set-point q1 = −π/2",
            "q1",
            Some("q1_ref"),
        ),
        (
            "fig5_link2_angle.png",
            "Fig. 5 equivalent: link 2 angle, set-point q2 = π/2",
            "q2",
            Some("q2_ref"),
        ),
        (
            "fig6_joint1_torque.png",
            "Fig. 6 equivalent: joint 1 torque (G(q*) ± 800 N.m shown)",
            "tau1",
            None,
        ),
        (
            "fig7_joint2_torque.png",
            "Fig. 7 equivalent: joint 2 torque (G(q*) ± 800 N.m shown)",
            "tau2",
            None,
        ),
    ] {
        // Torques: the holding torque ± 800 N·m (loops on their ±3000 N·m bounds clipped).
        let j = usize::from(column.ends_with('2'));
        let window = Some((e.holding[j] - 800.0, e.holding[j] + 800.0));
        joint_figure(caption, &sp_runs, column, reference, window, &out.join(fig))?;
        figures.push((caption.to_string(), fig.to_string()));
    }
    let tr_runs: Vec<(&str, &Trajectory)> = loops
        .iter()
        .map(|r| (r.label.as_str(), &r.circle))
        .collect();
    angle_figure(
        "circle tracking (task space → IK), all controllers",
        &tr_runs,
        Some(0.3),
        &out.join("fig_circle_angles.png"),
    )?;
    figures.push((
        "Link angles vs reference, circle task".into(),
        "fig_circle_angles.png".into(),
    ));
    torque_figure(
        "joint torques, circle task, all controllers",
        &tr_runs,
        &out.join("fig_circle_torques.png"),
    )?;
    figures.push((
        "Joint torques, circle task".into(),
        "fig_circle_torques.png".into(),
    ));
    {
        let mut fig = Figure::new(800, 800).with_title("circle task: tip path (x, y)");
        let mut panel = Panel::new("tip path", "x (m)", "y (m)");
        for (label, tr) in &tr_runs {
            panel = panel.line(label, &series(tr, "x_tip")?, &series(tr, "y_tip")?);
        }
        let (x0, y0) = arm_params().tip_position(&Vector2::new(Q_SET[0], Q_SET[1]));
        let phi: Vec<f64> = (0..=200).map(|i| 2.0 * PI * i as f64 / 200.0).collect();
        let xs: Vec<f64> = phi
            .iter()
            .map(|p| x0 - CIRCLE_RADIUS + CIRCLE_RADIUS * p.cos())
            .collect();
        let ys: Vec<f64> = phi.iter().map(|p| y0 + CIRCLE_RADIUS * p.sin()).collect();
        // Zoom on the circle: a diverging loop would otherwise fill the plot.
        fig.push(
            panel
                .dashed("reference", &xs, &ys)
                .x_range(x0 - 2.0 * CIRCLE_RADIUS - 0.2, x0 + 0.2)
                .y_range(y0 - CIRCLE_RADIUS - 0.2, y0 + CIRCLE_RADIUS + 0.2),
        );
        save(&fig, &out.join("fig_circle_tip.png"))?;
        figures.push(("Tip path, circle task".into(), "fig_circle_tip.png".into()));
    }
    Ok(figures)
}

/// The title and how the report was made.
fn title(md: &mut String, run: &PaperRun, started: Instant) {
    let config = &run.config;
    let out = &config.out;
    let _ = writeln!(md, "# Two-link arm: identification and MPC, reproduced\n");
    let _ = writeln!(
        md,
        "Generated by `twolink paper --out {} --samples {} --seed {}` in {:.1} s. All CSVs are \
         deterministic functions of `--samples` and `--seed`.\n",
        out.display(),
        config.samples,
        config.seed,
        started.elapsed().as_secs_f64()
    );
}

/// §1: the identification experiment's design and result.
fn experiment_section(md: &mut String, run: &PaperRun) {
    let config = &run.config;
    let e = &run.experiment;
    let _ = writeln!(md, "## 1. Identification experiment\n");
    let _ = writeln!(
        md,
        "Plant: `twolink_plant.fmu`, Table 1 parameters, g = 9.81, viscous joint damping \
         b = ({}, {}) N·m·s/rad (in every run of this report). {} samples at Ts = {TS} s ({:.0} s), \
         starting at rest at the set-point q* = (−π/2, π/2).\n\n\
         * Operating torque τ* = G(q*) = ({:.1}, {:.1}) N·m.\n\
         * q* cannot be excited open loop: link 2 is horizontal, at the top of its gravity-torque \
         curve, so joint 2 has zero stiffness (∂G₂/∂q₂ = −g·m2·lc2·sin(q1+q2) = 0) and falls away \
         under τ*₂. The experiment closes a low-gain PD around q* (Kp = diag({}, {}) N·m/rad, \
         Kd = diag({}, {}) N·m·s/rad) and records the total applied torque as the input, so the \
         data are (τ, q) of the plant; noise-free data make the feedback harmless to the subspace \
         estimate. (An open-loop run 0.25 rad below q*, where gravity holds link 2, gives ~98 % \
         fits but a model of a stiff joint 2 with which no MPC held q*.)\n\
         * Damping: without it the linearisation is undamped (poles on the unit circle); b is the \
         value of the independent reference data set (`data/README.md`).\n\
         * Excitation: seeded clocked PRBS ±{} N·m (joint 1), ±{} N·m (joint 2) on top of the PD, \
         clock {} samples ({} s), flat spectrum to ≈ {:.1} Hz, covering the arm's modes.\n\
         * Result: max |q − q*| = ({:.4}, {:.4}) rad, max |τ − τ*| = ({:.1}, {:.1}) N·m. \
         Traces: `identification.csv`.\n",
        DAMPING[0],
        DAMPING[1],
        config.samples,
        (config.samples - 1) as f64 * TS,
        e.holding[0],
        e.holding[1],
        STAB_KP[0],
        STAB_KP[1],
        STAB_KD[0],
        STAB_KD[1],
        PRBS_AMPLITUDE[0],
        PRBS_AMPLITUDE[1],
        PRBS_CLOCK,
        PRBS_CLOCK as f64 * TS,
        1.0 / (2.0 * PRBS_CLOCK as f64 * TS),
        e.max_angle_deviation[0],
        e.max_angle_deviation[1],
        e.max_torque_deviation[0],
        e.max_torque_deviation[1],
    );
}

/// §2: the identified models' metrics against the paper's, and their figures.
fn models_section(md: &mut String, run: &PaperRun) {
    let models = &run.identification.models;
    let _ = writeln!(md, "## 2. Identified models\n");
    let _ = writeln!(
        md,
        "MOESP, means removed, D = 0, horizon automatic. Fit = 100·(1 − ‖y − ŷ‖/‖y − ȳ‖) of the pure \
         simulation (x0 estimated). *Paper split*: estimate on all samples, validate on the second \
         half (overlapping, as the paper); *disjoint*: estimate on the first half, validate on the \
         second.\n"
    );
    let _ = writeln!(
        md,
        "| model | order | horizon | fit q1 / q2 (%) paper split | MSE | FPE | fit q1 / q2 (%) disjoint | paper fit | paper MSE | paper FPE |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for m in models {
        let r = &m.identified.run;
        let v = &r.validation_metrics;
        let other = m
            .identified
            .other
            .as_ref()
            .map(|o| {
                format!(
                    "{:.2} / {:.2}",
                    o.validation_metrics.fit_percent[0], o.validation_metrics.fit_percent[1]
                )
            })
            .unwrap_or_else(|| "—".into());
        let paper = PAPER_FIT
            .iter()
            .find(|p| p.0 == r.order.order && m.label != "auto");
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.2} / {:.2} | {:.4e} | {:.4e} | {} | {} | {} | {} |",
            m.label,
            r.order.order,
            r.horizon,
            v.fit_percent[0],
            v.fit_percent[1],
            v.mse,
            v.fpe,
            other,
            paper.map_or("—", |p| p.1),
            paper.map_or("—", |p| p.2),
            paper.map_or("—", |p| p.3),
        );
    }
    let auto = &models[2].identified.run;
    let sv: Vec<String> = auto
        .singular_values
        .iter()
        .take(10)
        .map(|s| format!("{s:.4e}"))
        .collect();
    let _ = writeln!(
        md,
        "\nAutomatic order: {} — {}\nSingular values: {}.\n",
        auto.order.order,
        auto.order.reason,
        sv.join(", ")
    );
    for m in models {
        let _ = writeln!(
            md,
            "![{}{} model: measured vs simulated, validation data](fig_identification_{}.png)\n",
            match m.label.as_str() {
                "order1" => "Fig. 2 equivalent: ",
                "order2" => "Fig. 3 equivalent: ",
                _ => "",
            },
            m.label,
            m.label
        );
    }
}

/// §3: the MPC FMUs and their tuning.
fn controllers_section(md: &mut String, run: &PaperRun) {
    let _ = writeln!(md, "## 3. Controllers\n");
    let mpc = &run.controllers.settings;
    // Per-joint bounds: one number when both joints share it.
    let bound = |v: [f64; 2]| {
        if v[0] == v[1] {
            format!("{}", v[0])
        } else {
            format!("{} / {}", v[0], v[1])
        }
    };
    let _ = writeln!(
        md,
        "One MPC FMU per model (`fmu/twolink_mpc_<model>.fmu`, model in `resources/model.json`): \
         Np = {}, Nu = {}, Ts = {} s, output weights ({}, {}), input weights ({}, {}), input-rate \
         weights ({}, {}) — MATLAB's defaults, on variables scaled as MATLAB \
         scales them (scale factor = the span of each signal in the identification data: \
         {:.1} / {:.1} N·m, {:.4} / {:.4} rad) — |τ| ≤ {} N·m, |Δτ| ≤ {} N·m per sample, \
         MATLAB's default estimator (output-disturbance integrators driven by unit white noise \
         through 1/s discretised at Ts, steady-state Kalman filter, all in scaled units).\n",
        mpc.np,
        mpc.nu,
        mpc.ts,
        mpc.output_weight[0],
        mpc.output_weight[1],
        mpc.input_weight[0],
        mpc.input_weight[1],
        mpc.rate_weight[0],
        mpc.rate_weight[1],
        run.controllers.input_span[0],
        run.controllers.input_span[1],
        run.controllers.output_span[0],
        run.controllers.output_span[1],
        bound(mpc.torque_bound),
        bound(mpc.rate_bound),
    );
    for c in &run.controllers.controllers {
        let _ = writeln!(md, "* `{}`: {}", c.label, c.what);
    }
    md.push('\n');
}

/// §4: the closed-loop metrics of every controller and the figures.
fn closed_loop_section(md: &mut String, run: &PaperRun, figures: &[(String, String)]) {
    let loops = &run.closed_loops.runs;
    let _ = writeln!(md, "## 4. Closed loop on the nonlinear plant\n");
    let _ = writeln!(
        md,
        "Co-simulated by the `twolink-cosim` master, h = Ts = 0.05 s, MPC stepped before the plant. \
         **Set-point**: q* = (−π/2, π/2) from rest at (−π/2, π/2 − 0.3) — link 2 17° below \
         horizontal; from the hanging pose (90° away) no model linearised at q* kept the loop \
         stable — {SETPOINT_SECONDS} s. \
         **Circle**: the tip follows a circle of radius {CIRCLE_RADIUS} m through (1, −1) m, period \
         {CIRCLE_PERIOD} s, for {TRAJECTORY_SECONDS} s, joint references by inverse kinematics, from \
         rest at q*.\n\n\
         Settling: |e| stays within 2 % of the step (at least 1e-3 rad). Steady-state error: |mean e| \
         over the last second. Peak torque: max |τ| and max |τ − G(q*)|.\n"
    );
    let _ = writeln!(
        md,
        "| task | model | joint | settling time (s) | overshoot (%) | steady-state error (rad) | RMS error (rad) | peak torque (N·m) | peak deviation from G(q*) (N·m) |\n|---|---|---|---|---|---|---|---|---|"
    );
    for (task, is_circle) in [("set-point", false), ("circle", true)] {
        for r in loops {
            let metrics = if is_circle {
                &r.circle_metrics
            } else {
                &r.setpoint_metrics
            };
            for (j, jm) in (1..=2).zip(metrics) {
                let _ = writeln!(
                    md,
                    "| {task} | {} | {j} | {} | {} | {:.3e} | {:.3e} | {:.1} | {:.1} |",
                    r.label,
                    if is_circle {
                        "—".to_string()
                    } else {
                        f(jm.settling_time, 2)
                    },
                    if is_circle {
                        "—".to_string()
                    } else {
                        f(jm.overshoot_percent, 2)
                    },
                    jm.steady_state_error,
                    jm.rms_error,
                    jm.peak_torque,
                    jm.peak_torque_deviation
                );
            }
        }
    }
    md.push('\n');
    for (caption, file) in figures {
        let _ = writeln!(md, "![{caption}]({file})\n");
    }
}

/// §6: the paper's claims against the measured numbers, verdicts computed from them.
fn comparison_section(md: &mut String, run: &PaperRun) {
    let config = &run.config;
    let models = &run.identification.models;
    let _ = writeln!(md, "## 6. Paper vs this implementation\n");
    let get = |task: &str, label: &str, j: usize| {
        run.closed_loops
            .of(label)
            .map(|r| {
                if task == "circle" {
                    r.circle_metrics[j - 1]
                } else {
                    r.setpoint_metrics[j - 1]
                }
            })
            .unwrap_or_default()
    };
    let fit = |k: usize| &models[k].identified.run.validation_metrics;
    let sp = |l: &str, j: usize| get("set-point", l, j);
    let ci = |l: &str, j: usize| get("circle", l, j);
    // A model "tracks" when both joints end within 1e-3 rad.
    let tracks = |l: &str| sp(l, 1).steady_state_error < 1e-3 && sp(l, 2).steady_state_error < 1e-3;
    let verdict = |l: &str| {
        if tracks(l) {
            format!(
                "tracks (steady-state error {:.1e} / {:.1e} rad, q2 settles in {} s)",
                sp(l, 1).steady_state_error,
                sp(l, 2).steady_state_error,
                f(sp(l, 2).settling_time, 2)
            )
        } else if sp(l, 1).steady_state_error < 0.05 && sp(l, 2).steady_state_error < 0.05 {
            format!(
                "approaches q* but is not within 1e-3 rad after {SETPOINT_SECONDS} s (error {:.1e} / {:.1e} rad)",
                sp(l, 1).steady_state_error,
                sp(l, 2).steady_state_error
            )
        } else {
            format!(
                "does not track: the loop leaves q* (final error {:.2} / {:.2} rad)",
                sp(l, 1).steady_state_error,
                sp(l, 2).steady_state_error
            )
        }
    };
    let _ = writeln!(
        md,
        "| claim of the paper (§3–4) | measured here | why they differ |\n|---|---|---|"
    );
    let _ = writeln!(
        md,
        "| 20,001 samples, means removed | {} samples at Ts = 0.05 s, means removed | same protocol; the paper states neither Ts, nor the excitation, nor how an arm with zero joint-2 stiffness at q* was kept there during the experiment — ours is documented in §1 |",
        config.samples
    );
    let _ = writeln!(
        md,
        "| 1st-order model: fit 85.08 %, MSE 5.915e−4, FPE 9.671e−23 | fit {:.2} / {:.2} %, MSE {:.3e}, FPE {:.3e} | one state cannot hold the arm's dynamics (two joints, each position and velocity: order 4 at q*); and FPE ≈ det of the 2×2 error covariance ≈ MSE² for two outputs, so 1e−23 next to an MSE of 5.9e−4 is inconsistent within the paper |",
        fit(0).fit_percent[0], fit(0).fit_percent[1], fit(0).mse, fit(0).fpe
    );
    let _ = writeln!(
        md,
        "| 2nd-order model: fit 96.34 %, MSE 4.614e−5 | fit {:.2} / {:.2} %, MSE {:.3e} | two states still cannot represent two coupled second-order joints; the paper's traces are unpublished, its 96 % may come from data that excite one mode only |",
        fit(1).fit_percent[0], fit(1).fit_percent[1], fit(1).mse
    );
    let _ = writeln!(
        md,
        "| (not in the paper) automatic order | order {}, fit {:.2} / {:.2} % (disjoint split {}) | the gap in the singular values is at 4, the order of the linearisation; the fits stay moderate because the plant at q* has an integrator (zero joint-2 stiffness) whose pure simulation over {:.0} s drifts — the model still controls the arm (below) |",
        models[2].identified.run.order.order,
        fit(2).fit_percent[0],
        fit(2).fit_percent[1],
        models[2]
            .identified
            .other
            .as_ref()
            .map(|o| format!("{:.2} / {:.2} %", o.validation_metrics.fit_percent[0], o.validation_metrics.fit_percent[1]))
            .unwrap_or_else(|| "—".into()),
        (config.samples / 2) as f64 * TS
    );
    let _ = writeln!(
        md,
        "| FPE −3.561e−28 reported | FPE {:.3e} (order 2) | FPE = det(EᵀE/N)(1+d/N)/(1−d/N) is positive; a negative value is a numerical artefact (docs/paper.md) |",
        fit(1).fpe
    );
    let _ = writeln!(
        md,
        "| both identified (1st, 2nd order) models track q1 = −π/2, q2 = π/2 | order 1: {}; order 2: {}; auto (order {}): {} | low-order models mispredict the coupled, gravity-neutral joint 2; offset-free MPC removes steady-state error only when the loop is stable |",
        verdict("order1"),
        verdict("order2"),
        models[2].identified.run.order.order,
        verdict("auto")
    );
    let settle = |l: &str| f(sp(l, 2).settling_time, 2);
    let _ = writeln!(
        md,
        "| 2nd order settles faster than 1st | q2 settling time order 1: {}, order 2: {}, auto: {} (s) | {} |",
        settle("order1"),
        settle("order2"),
        settle("auto"),
        if tracks("order1") && tracks("order2") {
            "both settle; compared on the nonlinear plant from (−π/2, π/2 − 0.3)"
        } else {
            "cannot be compared where a loop does not settle"
        }
    );
    let _ = writeln!(
        md,
        "| the original (physics) model tracks the set-point | physics-model MPC: {} | linearised 0.01 rad below q* (§3): the model's joint 2 has 11.8 N·m/rad of gravity stiffness where the plant has none at q*, and the start 0.3 rad away is outside any linearisation |",
        verdict("physics")
    );
    let _ = writeln!(
        md,
        "| torque peaks of the original model ≈ 80 N·m (joint 1), a little above 20 N·m (joint 2) | physics model: peak deviation from G(q*) {:.0} / {:.0} N·m, absolute peak {:.0} / {:.0} N·m; auto model: deviation {:.0} / {:.0} N·m | the holding torque at q* is 1177 N·m per joint (docs/paper.md): the paper's peaks can only be deviations from it; ours come from a 0.3 rad step on joint 2 (the paper states no start pose) and the rate weight (§3); the paper's joint 1 > joint 2 ordering {} here |",
        sp("physics", 1).peak_torque_deviation,
        sp("physics", 2).peak_torque_deviation,
        sp("physics", 1).peak_torque,
        sp("physics", 2).peak_torque,
        sp("auto", 1).peak_torque_deviation,
        sp("auto", 2).peak_torque_deviation,
        if sp("physics", 1).peak_torque_deviation > sp("physics", 2).peak_torque_deviation {
            "holds"
        } else {
            "does not hold (our step is on joint 2)"
        }
    );
    let _ = writeln!(
        md,
        "| (set-points only in the paper) | circle task RMS error physics: {:.2e} / {:.2e}, order 1: {:.2e} / {:.2e}, order 2: {:.2e} / {:.2e}, auto: {:.2e} / {:.2e} rad | the set-point tuning of §4 holds the current reference over the horizon, so even a good model lags a moving reference; §5 tracks the same circle with reference preview |",
        ci("physics", 1).rms_error, ci("physics", 2).rms_error,
        ci("order1", 1).rms_error, ci("order1", 2).rms_error,
        ci("order2", 1).rms_error, ci("order2", 2).rms_error,
        ci("auto", 1).rms_error, ci("auto", 2).rms_error
    );
}
