//! The report's trajectory-tracking section (stage 5): the table of every controller on
//! every task with and without preview, the targets with verdicts computed from the
//! measured numbers, and the figures (tip paths, joint errors).

use crate::design::arm_params;
use crate::design::{DU_MAX, HOLD_SECONDS, TS, U_MAX};
use crate::paper_run::PaperRun;
use crate::tracking::{Tracking, TrackingMetrics};
use anyhow::{Context, Result};
use std::fmt::Write as _;
use std::path::Path;
use twolink_cosim::Trajectory as Run;
use twolink_plot::{Figure, Panel};

/// The model the targets are judged on (the order-4 model of the paper's data).
const JUDGED: &str = "auto";

fn column<'a>(run: &'a Run, name: &str) -> Result<&'a [f64]> {
    run.column(name)
        .with_context(|| format!("tracking run lacks column {name}"))
}

/// Tip path of the reference and of the judged model (held, preview) and the physics
/// model (preview), zoomed on the reference's extent.
fn tip_figure(tracking: &Tracking, task: &str, path: &Path) -> Result<bool> {
    let p = arm_params();
    let mut panel = Panel::new(&format!("{task}: tip path"), "x (m)", "y (m)");
    let mut reference = None;
    for (label, preview) in [(JUDGED, false), (JUDGED, true), ("physics", true)] {
        let Some(Ok((run, _))) = tracking.run(task, label, preview).map(|r| &r.outcome) else {
            continue;
        };
        let name = format!("{label}, {}", if preview { "preview" } else { "held" });
        panel = panel.line(&name, column(run, "x_tip")?, column(run, "y_tip")?);
        if reference.is_none() {
            let (r1, r2) = (column(run, "q1_ref_active")?, column(run, "q2_ref_active")?);
            let tips: Vec<(f64, f64)> = r1
                .iter()
                .zip(r2)
                .map(|(a, b)| p.tip_position(&twolink_arm::nalgebra::Vector2::new(*a, *b)))
                .collect();
            reference = Some(tips);
        }
    }
    let Some(tips) = reference else {
        return Ok(false);
    };
    let xs: Vec<f64> = tips.iter().map(|t| t.0).collect();
    let ys: Vec<f64> = tips.iter().map(|t| t.1).collect();
    let range = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    let ((x0, x1), (y0, y1)) = (range(&xs), range(&ys));
    let margin = 0.1 * (x1 - x0).max(y1 - y0).max(0.1);
    let mut fig = Figure::new(800, 800).with_title(&format!("{task}: tip path (x, y)"));
    fig.push(
        panel
            .dashed("reference", &xs, &ys)
            .x_range(x0 - margin, x1 + margin)
            .y_range(y0 - margin, y1 + margin),
    );
    fig.save_png(path)
        .with_context(|| format!("cannot write figure {}", path.display()))?;
    Ok(true)
}

/// Joint errors q − r over time of the judged model, held against preview.
fn error_figure(tracking: &Tracking, task: &str, path: &Path) -> Result<bool> {
    let mut fig = Figure::new(1100, 700).with_title(&format!(
        "{task}: joint errors q − r, model {JUDGED}, held reference vs preview"
    ));
    let mut any = false;
    for j in 1..=2 {
        let mut panel = Panel::new(
            &format!("joint {j} error"),
            "time (s)",
            &format!("q{j} − r{j} (rad)"),
        );
        for preview in [false, true] {
            let Some(Ok((run, _))) = tracking.run(task, JUDGED, preview).map(|r| &r.outcome) else {
                continue;
            };
            let q = column(run, &format!("q{j}"))?;
            let r = column(run, &format!("q{j}_ref_active"))?;
            let e: Vec<f64> = q.iter().zip(r).map(|(q, r)| q - r).collect();
            panel = panel.line(if preview { "preview" } else { "held" }, &run.time, &e);
            any = true;
        }
        fig.push(panel);
    }
    if any {
        fig.save_png(path)
            .with_context(|| format!("cannot write figure {}", path.display()))?;
    }
    Ok(any)
}

/// A failure for a table cell: the innermost reason (after the last ": " of the FMU's
/// message chain is too terse, so from its log message on), one line, at most 240 chars.
fn short(error: &str) -> String {
    let from_log = error
        .find("fmi2ExitInitializationMode: ")
        .map_or(error, |i| {
            &error[i + "fmi2ExitInitializationMode: ".len()..]
        });
    let line: String = from_log
        .chars()
        .map(|c| if c == '|' || c == '\n' { ' ' } else { c })
        .collect();
    match line.char_indices().nth(240) {
        Some((cut, _)) => format!("{}…", &line[..cut]),
        None => line,
    }
}

fn pair(v: [f64; 2], digits: usize) -> String {
    format!("{:.digits$e} / {:.digits$e}", v[0], v[1])
}

/// The markdown of the section (figures written into `out`).
pub fn section(run: &PaperRun, out: &Path) -> Result<String> {
    let tracking = &run.tracking;
    let s = &tracking.settings;
    let mut md = String::new();
    let _ = writeln!(md, "## 5. Trajectory tracking with reference preview\n");
    let _ = writeln!(
        md,
        "Every controller of §3 on three tasks, each run twice on the plant FMU with the MPC FMU \
         reading the task's reference table (`reference_<task>.csv`, rows every Ts, written by the \
         same code as `twolink reference`): **held** — `preview = false`, the reference at the \
         sample instant held over the horizon (what a controller without look-ahead sees) — and \
         **preview** — `preview = true`, the cost at prediction step i uses r(t_k + i·Ts) \
         (MATLAB's signal previewing). Nothing else differs. Tuning (both): Np = {}, Nu = {}, \
         the weights and bounds of §3, input-disturbance estimator (one integrated load torque \
         per joint), measurement noise {:e}, disturbance noise {:e} (scaled units); the \
         estimator starts at rest at the task's start pose under the torque holding it there \
         (`start_at_rest`). Why this tuning and not the set-point one: see `MpcTuning::tracking` \
         (with the paper's Nu = 5 the input is held for 95 of the 100 predicted steps and a \
         moving preview pulls that one move towards its average: preview then tracks worse \
         than none).\n",
        s.np, s.nu, s.measurement_noise, s.disturbance_noise
    );
    let _ = writeln!(
        md,
        "Tasks: **circle** — the tip on the circle of §4 (radius 0.15 m, period 10 s), from rest \
         at q*; **swing-up** — from the hanging pose (−π/2, 0) to q* along a minimum-jerk path \
         in {} s, then held; **line** — the tip along a straight line from (1, −1) m to \
         (1.3, −0.6) m at 0.1 m/s (5 s), then held. Errors are q − r per joint; the tip error \
         is the distance of the tip from the tip of the reference pose. \"hold\" is max |q − r| \
         over the last {HOLD_SECONDS} s. Peak |Δτ| is the largest change between samples \
         (bound {DU_MAX} N·m).\n",
        crate::design::SWING_UP_SECONDS
    );
    let _ = writeln!(
        md,
        "| task | model | reference | RMS error q1 / q2 (rad) | max error q1 / q2 (rad) | tip RMS / max (mm) | peak abs(τ) (N·m) | peak abs(τ − G(q*)) (N·m) | peak abs(Δτ) (N·m) | hold (rad) |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in &tracking.runs {
        let reference = if r.preview { "preview" } else { "held" };
        match &r.outcome {
            Ok((_, m)) => {
                let _ = writeln!(
                    md,
                    "| {} | {} | {reference} | {} | {} | {:.2} / {:.2} | {:.0} / {:.0} | {:.0} / {:.0} | {:.0} / {:.0} | {} |",
                    r.task,
                    r.controller,
                    pair(m.rms_joint, 2),
                    pair(m.max_joint, 2),
                    m.rms_tip_mm,
                    m.max_tip_mm,
                    m.peak_torque[0],
                    m.peak_torque[1],
                    m.peak_deviation[0],
                    m.peak_deviation[1],
                    m.peak_rate[0],
                    m.peak_rate[1],
                    pair(m.hold_error, 1),
                );
            }
            Err(e) => {
                let _ = writeln!(
                    md,
                    "| {} | {} | {reference} | not run: {} | | | | | | |",
                    r.task,
                    r.controller,
                    short(e)
                );
            }
        }
    }
    md.push('\n');
    md.push_str(&targets(tracking));
    for task in &tracking.tasks {
        let tip = format!("fig_tracking_{}_tip.png", task.name);
        if tip_figure(tracking, task.name, &out.join(&tip))? {
            let _ = writeln!(md, "![Tip path, {} task]({tip})\n", task.name);
        }
        let err = format!("fig_tracking_{}_errors.png", task.name);
        if error_figure(tracking, task.name, &out.join(&err))? {
            let _ = writeln!(md, "![Joint errors, {} task]({err})\n", task.name);
        }
    }
    Ok(md)
}

/// Whether a run kept the hard bounds (tolerance: the FMU projects moves exactly).
fn bounds_held(m: &TrackingMetrics) -> bool {
    m.peak_torque.iter().all(|&t| t <= U_MAX + 1e-6)
        && m.peak_rate.iter().all(|&r| r <= DU_MAX + 1e-6)
}

/// The tracking targets, each with the measured numbers and a verdict.
fn targets(tracking: &Tracking) -> String {
    let mut md = String::new();
    let get = |task: &str, preview: bool| {
        tracking
            .run(task, JUDGED, preview)
            .and_then(|r| r.metrics().copied())
    };
    let _ = writeln!(
        md,
        "### Targets (model `{JUDGED}`, the order-4 model)\n\n| target | measured | verdict |\n|---|---|---|"
    );
    match (get("circle", false), get("circle", true)) {
        (Some(held), Some(prev)) => {
            let ratio = [
                prev.rms_joint[0] / held.rms_joint[0],
                prev.rms_joint[1] / held.rms_joint[1],
            ];
            let worst = ratio[0].max(ratio[1]);
            let physics = tracking
                .run("circle", "physics", true)
                .and_then(|r| r.metrics().copied());
            let _ = writeln!(
                md,
                "| circle: RMS joint error with preview ≤ 1/10 of held | held {} rad, preview {} rad: ratio {:.3} / {:.3}; tip RMS {:.2} mm (held {:.2} mm) | {} |",
                pair(held.rms_joint, 2),
                pair(prev.rms_joint, 2),
                ratio[0],
                ratio[1],
                prev.rms_tip_mm,
                held.rms_tip_mm,
                if worst <= 0.1 {
                    "reached".to_string()
                } else {
                    format!(
                        "missed by {:.1}× ({:.1}× better instead of 10×): preview removes the lag \
                         of chasing a moving reference; what remains is error the linear model of \
                         q* cannot predict along the path (inertia and gravity stiffness vary \
                         along the circle; the disturbance estimate follows the changing load \
                         torque){}",
                        worst / 0.1,
                        1.0 / worst,
                        physics
                            .map(|m| format!(
                                " (the physics linearisation with preview: {} rad)",
                                pair(m.rms_joint, 2)
                            ))
                            .unwrap_or_default()
                    )
                }
            );
        }
        _ => {
            let _ = writeln!(
                md,
                "| circle | a run did not complete (see the table) | missed |"
            );
        }
    }
    match get("swing-up", true) {
        Some(m) => {
            let held = get("swing-up", false);
            let ok = m.hold_error.iter().all(|&e| e <= 1e-3) && bounds_held(&m);
            let _ = writeln!(
                md,
                "| swing-up from hanging with preview: reaches q*, holds it within 1e-3 rad, torques within bounds | hold {} rad; peak abs(τ) {:.0} / {:.0} N·m (bound {U_MAX}), peak abs(Δτ) {:.0} / {:.0} N·m (bound {DU_MAX}); RMS {} rad against {} rad held | {} |",
                pair(m.hold_error, 1),
                m.peak_torque[0],
                m.peak_torque[1],
                m.peak_rate[0],
                m.peak_rate[1],
                pair(m.rms_joint, 2),
                held.map(|h| pair(h.rms_joint, 2)).unwrap_or_else(|| "—".into()),
                if ok { "reached" } else { "missed" }
            );
        }
        None => {
            let _ = writeln!(
                md,
                "| swing-up | the run did not complete (see the table) | missed |"
            );
        }
    }
    match (get("line", false), get("line", true)) {
        (Some(held), Some(prev)) => {
            let _ = writeln!(
                md,
                "| line: tip RMS error, with and without preview | held {:.2} mm (max {:.2}), preview {:.2} mm (max {:.2}) | reported |",
                held.rms_tip_mm, held.max_tip_mm, prev.rms_tip_mm, prev.max_tip_mm
            );
        }
        _ => {
            let _ = writeln!(
                md,
                "| line | a run did not complete (see the table) | missed |"
            );
        }
    }
    let _ = writeln!(
        md,
        "\nSample time of every run: Ts = {TS} s; the master steps at h = Ts.\n"
    );
    md
}
