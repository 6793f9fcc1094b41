//! The report section of the gain-scheduled MPC ([`crate::scheduling`]): the campaign's
//! local models against the physics at each pose, the three controllers on every task,
//! the targets with verdicts computed from the measured numbers, and a figure.

use crate::campaign::damped_arm;
use crate::physics::physics_model_at;
use crate::scheduling::{Kind, Scheduling};
use anyhow::{Context, Result};
use std::fmt::Write as _;
use std::path::Path;
use twolink_lti::StateSpaceModel;
use twolink_plot::{Figure, Panel};

const KINDS: [Kind; 3] = [Kind::Single, Kind::Scheduled, Kind::Physics];

/// Sorted pole moduli of a model.
fn pole_moduli(m: &StateSpaceModel) -> Vec<f64> {
    // Bounded (a local model whose eigenvalues do not converge shows NaN).
    let mut v: Vec<f64> = match twolink_lti::bounded::eigenvalues(&m.a) {
        Ok(e) => e.iter().map(|z| z.norm()).collect(),
        Err(_) => vec![f64::NAN; m.nx()],
    };
    v.sort_by(f64::total_cmp);
    v
}

/// Largest difference of the sorted pole moduli of the identified and the physics model
/// at a pose.
fn pole_error(identified: &StateSpaceModel, physics: &StateSpaceModel) -> f64 {
    pole_moduli(identified)
        .iter()
        .zip(pole_moduli(physics))
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

fn error_figure(s: &Scheduling, path: &Path) -> Result<()> {
    let mut fig = Figure::new(1200, 900).with_title(
        "Scheduled MPC: largest joint error max_j |q_j − r_j| over time, three controllers",
    );
    for task in &s.tasks {
        let mut panel = Panel::new(task.name, "time (s)", "max joint error (rad)");
        for kind in KINDS {
            let Some(run) = s.run(task.name, kind) else {
                continue;
            };
            let rec = &run.record;
            let e: Vec<f64> = (0..rec.time.len())
                .map(|k| {
                    (rec.q[0][k] - rec.r[0][k])
                        .abs()
                        .max((rec.q[1][k] - rec.r[1][k]).abs())
                })
                .collect();
            panel = panel.line(kind.label(), &rec.time, &e);
        }
        fig.push(panel);
    }
    fig.save_png(path)
        .with_context(|| format!("cannot write figure {}", path.display()))?;
    Ok(())
}

/// The markdown of the section; the figure and the model set are written into `out`.
pub fn section(s: &Scheduling, out: &Path) -> Result<String> {
    let mut md = String::new();
    let c = &s.campaign;
    let set_file = out.join("model_set.json");
    c.set.save(&set_file)?;
    let _ = writeln!(
        md,
        "## 5b. Beyond the paper: data-based gain-scheduled (LTV) MPC\n\n\
         A local identification campaign ({} poses, `src/pipeline/src/campaign.rs`: per pose \
         a PID settle and the measured holding torque, then 30 s of the pipeline's PRBS under \
         a static joint stiffness, MOESP order 4, realised in output coordinates) gives the \
         model set `model_set.json`. Three controllers with the tracking tuning of §5 (Np = \
         100, Nu = 40, input disturbances, preview) run in process on the arm (the plant \
         FMU's integrator): the **single model** (the campaign's local model at q*), the \
         **data-based scheduled MPC** (`twolink_controller::Mpc::scheduled`: at each step of the \
         horizon the multilinear interpolation of the local models at the previewed \
         reference pose, with their operating-point offsets; the estimator of the model \
         nearest to the measured pose, its estimate carried over in the common basis) and \
         the **physics LTV MPC** (the same controller on the physics linearisations at every \
         reference sample: successive linearisation along the reference, the upper \
         reference). Campaign: experiments {:.2} s, identifications {:.2} s of wall time in \
         total.\n",
        c.set.models.len(),
        c.experiment_seconds,
        c.identification_seconds
    );
    let _ = writeln!(
        md,
        "| pose q (rad) | holding τ measured (N·m) | G(q) physics (N·m) | fit of the loop (%) | max pole-modulus error vs physics | basis condition |\n|---|---|---|---|---|---|"
    );
    let p = damped_arm();
    for (pose, local) in c.poses.iter().zip(&c.set.models) {
        let physics = physics_model_at(&p, pose.q)?;
        let _ = writeln!(
            md,
            "| ({:.3}, {:.3}) | {:.1} / {:.1} | {:.1} / {:.1} | {} | {:.3} | {:.1} |",
            pose.q[0],
            pose.q[1],
            pose.holding[0],
            pose.holding[1],
            pose.gravity[0],
            pose.gravity[1],
            pose.fit_percent
                .iter()
                .map(|f| format!("{f:.1}"))
                .collect::<Vec<_>>()
                .join(" / "),
            pole_error(&local.model, &physics),
            pose.basis_condition
        );
    }
    let _ = writeln!(
        md,
        "\n| task | controller | RMS error q1 / q2 (rad) | max error q1 / q2 (rad) | peak τ (N·m) | peak Δτ (N·m) | bounds held | completed | step median / p99 (ms) | estimator switches | max torque curvature at a switch / elsewhere (N·m) |\n|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for run in &s.runs {
        let m = &run.metrics;
        let _ = writeln!(
            md,
            "| {} | {} | {:.2e} / {:.2e} | {:.2e} / {:.2e} | {:.0} | {:.0} | {} | {} | {:.2} / {:.2} | {} | {:.1} / {:.1} |",
            run.task,
            run.kind.label(),
            m.rms_joint[0],
            m.rms_joint[1],
            m.max_joint[0],
            m.max_joint[1],
            m.peak_torque,
            m.peak_rate,
            if m.bounds_held { "yes" } else { "**no**" },
            match &run.record.stopped {
                None => "yes".to_string(),
                Some(why) => format!("**no**: {why}"),
            },
            m.step_median_ms,
            m.step_p99_ms,
            m.switches,
            m.bump_at_switch,
            m.bump_elsewhere
        );
    }
    let _ = writeln!(md, "\nTargets (worst joint's RMS error):\n");
    for task in &s.tasks {
        let get = |k| s.run(task.name, k).map(|r| r.metrics);
        let (Some(single), Some(sched), Some(phys)) =
            (get(Kind::Single), get(Kind::Scheduled), get(Kind::Physics))
        else {
            continue;
        };
        let tracks = sched.completed && sched.bounds_held;
        let ratio = sched.worst_rms() / phys.worst_rms();
        let gain = single.worst_rms() / sched.worst_rms();
        let five = if single.worst_rms() > 0.05 {
            format!(
                "{:.1}× lower than the single model ({}: target 5×)",
                gain,
                if gain >= 5.0 { "met" } else { "**missed**" }
            )
        } else {
            format!(
                "the single model's RMS error is {:.3} rad ≤ 0.05, so the 5× target does not \
                 apply (single / scheduled = {gain:.2})",
                single.worst_rms()
            )
        };
        let _ = writeln!(
            md,
            "- **{}**: tracks within the bounds: {}; RMS {:.2e} rad = {ratio:.2}× the physics \
             LTV's {:.2e} (target ≤ 2×: {}); {five}.",
            task.name,
            if tracks { "yes" } else { "**no**" },
            sched.worst_rms(),
            phys.worst_rms(),
            if ratio <= 2.0 { "met" } else { "**missed**" }
        );
    }
    let _ = writeln!(
        md,
        "\nWhere the scheduled MPC misses 2× of the physics LTV, the evidence is in the pose \
         table: the local models the task crosses are compared with the physics at their pose \
         (pole moduli); the physics LTV has the exact linearisation at every reference sample. \
         The settle PID of the campaign is soft enough for the hanging poses, where the \
         nearly singular mass matrix made the former gains oscillate and the hanging model \
         the campaign's worst (`CampaignOptions::settle_kd`). The scheduled and physics \
         controllers recondense the time-varying prediction whenever the schedule changes \
         (in place, O(Np·Nu) block products, and a refactorisation of the (nu·Nu)² \
         Hessian: `src/mpc/src/controller/ltv.rs`), against the single model's QP \
         factorised once; a horizon on the estimator's own model uses that model's QP as \
         built.\n"
    );
    let figure = out.join("fig_scheduled_errors.png");
    error_figure(s, &figure)?;
    let _ = writeln!(
        md,
        "![Scheduled MPC: joint errors of the three controllers per task](fig_scheduled_errors.png)\n"
    );
    Ok(md)
}
