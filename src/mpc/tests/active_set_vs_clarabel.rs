//! The active-set solver against Clarabel on the same condensed QPs: random and
//! recorded (closed-loop) instances of the arm MPC with soft output bounds active and
//! inactive, infeasible ones (the last input outside its bounds by more than a rate step)
//! and degenerate ones (a torque bound and a rate bound on the same first move coincide;
//! the reference exactly on a soft bound). Agreement: same status class, first move within
//! 1e-6 N·m, cost within 1e-8 relative. The QP is strictly convex (regularised Hessian,
//! slack weighted), so the optimum is always unique. The Clarabel reference runs at
//! tolerance 1e-13: at its default 1e-10 the costs still agree to ~1e-11 relative, but
//! this QP is so flat that Clarabel's moves then differ by up to 1e-4 N·m from the
//! optimum (the active-set solution is exact up to rounding).
//!
//! `cargo test --release -p twolink-controller --test active_set_vs_clarabel` runs 500 cases;
//! `... -- --ignored` runs 10,000 and prints the statistics.

mod common;

use common::{arm_model, Plant};
use nalgebra::DVector;
use twolink_controller::{Mpc, MpcSettings, MpcStep, QpSolver, QpStatus};
use twolink_testkit::Rng;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Class {
    Solved,
    Infeasible,
    Other,
}

fn class(s: QpStatus) -> Class {
    match s {
        QpStatus::Solved | QpStatus::AlmostSolved => Class::Solved,
        QpStatus::PrimalInfeasible | QpStatus::AlmostPrimalInfeasible => Class::Infeasible,
        _ => Class::Other,
    }
}

/// Settings families: (name, settings).
fn families() -> Vec<(&'static str, MpcSettings)> {
    let model = arm_model();
    let base = {
        let mut s = MpcSettings::for_model(&model);
        s.input_rate_weights = vec![1e-3, 2e-3];
        s
    };
    let mut paper = base.clone();
    paper.u_min = vec![-100.0, -700.0];
    paper.u_max = vec![1250.0, 700.0];
    paper.du_min = vec![-50.0, -20.0];
    paper.du_max = vec![50.0, 20.0];
    paper.y_max = vec![f64::INFINITY, 0.45];
    paper.y_min = vec![-1.8, f64::NEG_INFINITY];
    let mut hard_only = paper.clone();
    hard_only.y_max = vec![f64::INFINITY; 2];
    hard_only.y_min = vec![f64::NEG_INFINITY; 2];
    let mut two_sided = paper.clone();
    two_sided.prediction_horizon = 20;
    two_sided.control_horizon = 3;
    two_sided.y_min = vec![-1.75, -0.2];
    two_sided.y_max = vec![-1.2, 0.3];
    two_sided.input_weights = vec![0.05, 0.02];
    let mut tight = paper.clone();
    tight.prediction_horizon = 40;
    tight.control_horizon = 4;
    tight.u_min = vec![-20.0, -30.0];
    tight.u_max = vec![60.0, 30.0];
    tight.du_min = vec![-5.0, -3.0];
    tight.du_max = vec![5.0, 3.0];
    tight.y_min = vec![-1.7, -0.1];
    tight.y_max = vec![-1.4, 0.1];
    vec![
        ("paper", paper),
        ("hard bounds only", hard_only),
        ("two-sided soft bounds", two_sided),
        ("tight bounds", tight),
    ]
}

#[derive(Default, Debug)]
struct Stats {
    cases: usize,
    solved: usize,
    infeasible: usize,
    soft_active: usize,
    fallbacks: usize,
    max_move_diff: f64,
    max_cost_rel_diff: f64,
    active_set_iterations_max: u32,
    /// Disagreements beyond the tolerances where the active-set cost is not higher than
    /// Clarabel's (Clarabel stopped short of the optimum): listed, not failures, in the
    /// 10,000-case run.
    clarabel_short: Vec<String>,
}

fn compare(
    name: &str,
    active: &MpcStep,
    clarabel: &MpcStep,
    stats: &mut Stats,
    failures: &mut Vec<String>,
) {
    stats.cases += 1;
    let (ca, cc) = (class(active.status), class(clarabel.status));
    if active.solver != QpSolver::ActiveSet {
        stats.fallbacks += 1;
    }
    stats.active_set_iterations_max = stats.active_set_iterations_max.max(active.iterations);
    if ca != cc {
        failures.push(format!(
            "{name}: status {:?} (active set) vs {:?} (Clarabel)",
            active.status, clarabel.status
        ));
        return;
    }
    match ca {
        Class::Solved => {
            stats.solved += 1;
            if clarabel.slack > 1e-6 {
                stats.soft_active += 1;
            }
            let d = active
                .du
                .iter()
                .zip(&clarabel.du)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let c = (active.cost - clarabel.cost).abs() / active.cost.abs().max(1e-300);
            stats.max_move_diff = stats.max_move_diff.max(d);
            stats.max_cost_rel_diff = stats.max_cost_rel_diff.max(c);
            if d > 1e-6 || c > 1e-8 {
                let text = format!(
                    "{name}: first move differs by {d:e} N·m, cost by {c:e} relative \
                     ({:?} vs {:?}, slack {:e} vs {:e}, cost {:e} vs {:e})",
                    active.du,
                    clarabel.du,
                    active.slack,
                    clarabel.slack,
                    active.cost,
                    clarabel.cost
                );
                if active.cost <= clarabel.cost * (1.0 + 1e-12) {
                    stats.clarabel_short.push(text);
                } else {
                    failures.push(text);
                }
            }
        }
        Class::Infeasible => stats.infeasible += 1,
        Class::Other => {}
    }
}

fn run_cases(n: usize, seed: u64) -> Stats {
    let model = arm_model();
    let mut rng = Rng::new(seed);
    let mut stats = Stats::default();
    let mut failures = Vec::new();
    let fams = families();
    let mut controllers: Vec<(Mpc, Mpc)> = fams
        .iter()
        .map(|(_, s)| {
            let mut c = s.clone();
            c.qp_solver = QpSolver::Clarabel;
            c.qp_tolerance = 1e-13;
            (
                Mpc::new(model.clone(), s.clone()).unwrap(),
                Mpc::new(model.clone(), c).unwrap(),
            )
        })
        .collect();

    // Recorded instances: closed loops of each family with reference changes.
    let recorded_per_family = (n / 4 / fams.len()).max(1);
    for (f, (name, _)) in fams.iter().enumerate() {
        let (active, clarabel) = &mut controllers[f];
        let mut plant = Plant::new(model.clone());
        plant.input_disturbance = DVector::from_vec(vec![30.0, 5.0]);
        let mut u_last: Vec<f64> = model.u0.iter().copied().collect();
        for k in 0..recorded_per_family {
            let r = match (k / 40) % 3 {
                0 => [-1.3, 0.5],
                1 => [-1.75, 0.1],
                _ => [-1.5, -0.3],
            };
            let y = plant.output();
            let a = active.step(&y, &r).unwrap();
            let c = clarabel.compute_move(&a.x_filtered, &u_last, &r).unwrap();
            compare(
                &format!("{name} recorded {k}"),
                &a,
                &c,
                &mut stats,
                &mut failures,
            );
            plant.advance(&a.u);
            u_last = a.u.clone();
        }
    }

    // Random instances.
    while stats.cases < n {
        let f = rng.below(fams.len());
        let (name, s) = &fams[f];
        let (active, clarabel) = &mut controllers[f];
        let kind = rng.below(10);
        let mut x = vec![0.0; 6];
        let spread = [0.0, 0.05, 0.3, 1.0][rng.below(4)];
        for (i, v) in x.iter_mut().enumerate() {
            let scale = if i < 2 {
                1.0
            } else if i < 4 {
                3.0
            } else {
                0.5
            };
            *v = rng.uniform(-spread, spread) * scale;
        }
        let mut u_last: Vec<f64> = (0..2)
            .map(|i| rng.uniform(s.u_min[i], s.u_max[i]))
            .collect();
        let rows = 1 + rng.below(3) * rng.below(30);
        let mut reference: Vec<f64> = (0..rows)
            .flat_map(|_| [rng.uniform(-2.0, -1.0), rng.uniform(-0.6, 0.6)])
            .collect();
        let label = match kind {
            // Infeasible: tau1 outside its bound by more than one rate step.
            0 => {
                u_last[0] = s.u_max[0] + s.du_max[0] * rng.uniform(1.5, 20.0);
                "infeasible"
            }
            // Degenerate: tau1's bound and rate bound coincide on the first move.
            1 => {
                u_last[0] = s.u_max[0] - s.du_max[0];
                reference[0] = -2.5; // pushes tau1 up
                "degenerate (coinciding rows)"
            }
            // Degenerate: the reference on a soft bound.
            2 if s.y_max[1].is_finite() => {
                for r in reference.chunks_mut(2) {
                    r[1] = s.y_max[1];
                }
                "degenerate (reference on the soft bound)"
            }
            _ => "random",
        };
        let a = active.compute_move(&x, &u_last, &reference).unwrap();
        let c = clarabel.compute_move(&x, &u_last, &reference).unwrap();
        compare(
            &format!("{name} {label} case {}", stats.cases),
            &a,
            &c,
            &mut stats,
            &mut failures,
        );
    }
    eprintln!("{stats:#?}");
    assert!(
        failures.is_empty(),
        "{} of {} cases disagree:\n{}",
        failures.len(),
        stats.cases,
        failures[..failures.len().min(20)].join("\n")
    );
    stats
}

#[test]
fn active_set_agrees_with_clarabel_on_500_qps() {
    let stats = run_cases(500, 11);
    assert!(stats.clarabel_short.is_empty(), "{stats:#?}");
    // The mix really covers what it claims to.
    assert!(stats.infeasible >= 20, "{stats:?}");
    assert!(stats.soft_active >= 20, "{stats:?}");
    assert!(stats.solved >= 300, "{stats:?}");
    assert_eq!(stats.fallbacks, 0, "{stats:?}");
}

#[test]
#[ignore = "10,000 QPs (about a minute in release): run with --ignored"]
fn active_set_agrees_with_clarabel_on_10000_qps() {
    let stats = run_cases(10_000, 2026);
    // Never worse than Clarabel; beyond 1e-6 N·m from it only where Clarabel stopped short.
    assert!(stats.clarabel_short.len() <= 10, "{stats:#?}");
    assert!(
        stats.infeasible >= 400 && stats.soft_active >= 400,
        "{stats:?}"
    );
}
