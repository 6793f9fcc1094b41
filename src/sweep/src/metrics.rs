//! The metrics of one run and the pass criteria.
//!
//! Which signals a pair has is read from the loop's wiring and the controller's signal
//! map (the MPC FMU's `ControllerSignals` annotation, or the suffix convention for a
//! controller without one: `twolink_cosim::closed_loop::signal_map`): a plant output
//! wired to a measurement is *tracked* when the controller has that signal's reference
//! in use (an output) or else its reference input; a plant input wired from a controller
//! output is *controlled*, its hard bounds the command's min, max and rate bound
//! parameters (per communication point), a tracked output's soft bounds the signal's
//! min and max parameters; `qp_status < 0` marks a failed QP. The tracking metrics are
//! the pipeline's (`twolink_pipeline::metrics::output_metrics`).

use crate::spec::{Criterion, Metric, Spec};
use anyhow::{bail, Context, Result};
use twolink_cosim::closed_loop::{signal_map, CONTROLLER, PLANT};
use twolink_cosim::{Causality, ModelDescription, Trajectory, VarRef, VarType};

/// A tracked output: the plant's output and the controller's reference for it.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracked {
    pub output: String,
    pub reference: String,
    pub min: Option<String>,
    pub max: Option<String>,
}

/// A controlled input: the plant's input and the controller's bounds on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Controlled {
    pub input: String,
    pub min: Option<String>,
    pub max: Option<String>,
    pub rate_max: Option<String>,
}

/// The signals the metrics read.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Signals {
    pub tracked: Vec<Tracked>,
    pub controlled: Vec<Controlled>,
    pub qp_status: bool,
}

fn has(md: &ModelDescription, name: &str, causality: Causality) -> bool {
    md.variable(name).is_some_and(|v| {
        v.causality == causality && matches!(v.var_type, VarType::Real | VarType::Integer)
    })
}

fn real_parameter(md: &ModelDescription, name: &str) -> Option<String> {
    md.variable(name)
        .filter(|v| v.causality == Causality::Parameter && v.var_type == VarType::Real)
        .map(|v| v.name.clone())
}

impl Signals {
    /// The signals of a plant and controller wired by `connections`, each role taken
    /// from the controller's signal map (`twolink_cosim::closed_loop::signal_map`).
    pub fn of(
        plant: &ModelDescription,
        controller: &ModelDescription,
        connections: &[(VarRef, VarRef)],
    ) -> Signals {
        let map = signal_map(controller);
        let mut s = Signals::default();
        for (from, to) in connections {
            if from.instance == PLANT && to.instance == CONTROLLER {
                let Some(m) = map.measured.iter().find(|m| m.measurement == to.variable) else {
                    continue;
                };
                let reference = if has(controller, &m.reference_active, Causality::Output) {
                    &m.reference_active
                } else if has(controller, &m.reference, Causality::Input) {
                    &m.reference
                } else {
                    continue;
                };
                s.tracked.push(Tracked {
                    output: from.variable.clone(),
                    reference: reference.clone(),
                    min: real_parameter(controller, &m.min),
                    max: real_parameter(controller, &m.max),
                });
            } else if from.instance == CONTROLLER
                && to.instance == PLANT
                && has(plant, &to.variable, Causality::Input)
            {
                let m = map.manipulated.iter().find(|m| m.command == from.variable);
                let bound =
                    |name: Option<&String>| name.and_then(|n| real_parameter(controller, n));
                s.controlled.push(Controlled {
                    input: to.variable.clone(),
                    min: bound(m.map(|m| &m.min)),
                    max: bound(m.map(|m| &m.max)),
                    rate_max: bound(m.map(|m| &m.rate_max)),
                });
            }
        }
        s.qp_status = has(controller, "qp_status", Causality::Output);
        s
    }

    /// The variables recorded for the metrics: (column label, `instance.variable`).
    pub fn records(&self) -> Vec<(String, String)> {
        let mut out = Vec::new();
        for t in &self.tracked {
            out.push((
                format!("sweep:y:{}", t.output),
                format!("plant.{}", t.output),
            ));
            out.push((
                format!("sweep:r:{}", t.output),
                format!("mpc.{}", t.reference),
            ));
            for (kind, var) in [("min", &t.min), ("max", &t.max)] {
                if let Some(v) = var {
                    out.push((format!("sweep:y{kind}:{}", t.output), format!("mpc.{v}")));
                }
            }
        }
        for c in &self.controlled {
            out.push((format!("sweep:u:{}", c.input), format!("plant.{}", c.input)));
            for (kind, var) in [("min", &c.min), ("max", &c.max), ("rate", &c.rate_max)] {
                if let Some(v) = var {
                    out.push((format!("sweep:u{kind}:{}", c.input), format!("mpc.{v}")));
                }
            }
        }
        if self.qp_status {
            out.push(("sweep:qp".into(), "mpc.qp_status".into()));
        }
        out
    }

    fn any_bounds(&self) -> bool {
        self.tracked
            .iter()
            .any(|t| t.min.is_some() || t.max.is_some())
            || self
                .controlled
                .iter()
                .any(|c| c.min.is_some() || c.max.is_some() || c.rate_max.is_some())
    }
}

/// One metric column of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// `rms_error_q1`, `peak_input_tau2`, `qp_failures`.
    pub name: String,
    pub metric: Metric,
    /// The tracked output's or controlled input's index, for per-signal metrics.
    pub signal: Option<usize>,
}

impl Column {
    /// The signal the column is about (`q1`, `tau2`), if any.
    pub fn signal_name<'s>(&self, signals: &'s Signals) -> Option<&'s str> {
        let i = self.signal?;
        if self.metric.per_output() {
            signals.tracked.get(i).map(|t| t.output.as_str())
        } else {
            signals.controlled.get(i).map(|c| c.input.as_str())
        }
    }
}

/// The metric columns of `spec` for a pair with `signals`; every criterion must name one.
pub fn columns(spec: &Spec, signals: &Signals) -> Result<Vec<Column>> {
    let chosen: Vec<Metric> = match &spec.metrics {
        Some(m) => m.clone(),
        None => [
            Metric::RmsError,
            Metric::MaxError,
            Metric::SettlingTime,
            Metric::PeakInput,
            Metric::PeakRate,
            Metric::BoundViolations,
            Metric::QpFailures,
        ]
        .into_iter()
        .filter(|m| match m {
            m if m.per_output() => !signals.tracked.is_empty(),
            m if m.per_input() => !signals.controlled.is_empty(),
            Metric::BoundViolations => signals.any_bounds(),
            _ => signals.qp_status,
        })
        .collect(),
    };
    let mut out = Vec::new();
    for m in chosen {
        if m.per_output() {
            if signals.tracked.is_empty() {
                bail!(
                    "metric {}: no tracked output (a plant output wired to a measurement of \
                     the controller's signal map that has a reference; without a map, y to \
                     y_meas with y_ref_active or y_ref)",
                    m.name()
                );
            }
            for (i, t) in signals.tracked.iter().enumerate() {
                out.push(Column {
                    name: format!("{}_{}", m.name(), t.output),
                    metric: m,
                    signal: Some(i),
                });
            }
        } else if m.per_input() {
            if signals.controlled.is_empty() {
                bail!(
                    "metric {}: no controlled input (a plant input wired from a controller output)",
                    m.name()
                );
            }
            for (i, c) in signals.controlled.iter().enumerate() {
                out.push(Column {
                    name: format!("{}_{}", m.name(), c.input),
                    metric: m,
                    signal: Some(i),
                });
            }
        } else {
            if m == Metric::QpFailures && !signals.qp_status {
                bail!("metric qp_failures: the controller has no output qp_status");
            }
            out.push(Column {
                name: m.name().into(),
                metric: m,
                signal: None,
            });
        }
    }
    for c in &spec.criteria {
        if !out
            .iter()
            .any(|col| col.name == c.key || col.metric.name() == c.key)
        {
            bail!(
                "criteria.{}: no such metric or column (columns: {})",
                c.key,
                out.iter()
                    .map(|c| c.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    Ok(out)
}

/// Values outside a bound by more than this share of it (at least 1e-9 absolute) count
/// as violations: the QP's own tolerance is far below, rounding is not a violation.
const BOUND_TOLERANCE: f64 = 1e-9;

fn outside(v: f64, lo: Option<f64>, hi: Option<f64>) -> bool {
    let tol = |b: f64| BOUND_TOLERANCE * b.abs().max(1.0);
    lo.is_some_and(|lo| v < lo - tol(lo)) || hi.is_some_and(|hi| v > hi + tol(hi))
}

/// The values of `columns` for the run `tr`; errors (RMS, max) over `t − t0 ≥ errors_from`.
pub fn evaluate(
    columns: &[Column],
    signals: &Signals,
    tr: &Trajectory,
    errors_from: f64,
) -> Result<Vec<f64>> {
    let col = |label: String| -> Result<&[f64]> {
        tr.column(&label)
            .with_context(|| format!("the run lacks column {label}"))
    };
    let t = &tr.time;
    let n = t.len();
    if n < 2 {
        bail!("a run of {n} communication points has no metrics");
    }
    let h = t[1] - t[0];
    let from = t
        .iter()
        .position(|&tk| tk - t[0] >= errors_from - 1e-9 * h)
        .unwrap_or(n - 1);
    let optional = |label: String| tr.column(&label);
    let mut values = Vec::with_capacity(columns.len());
    for c in columns {
        let v = match (c.metric, c.signal) {
            (m, Some(i)) if m.per_output() => {
                let name = &signals.tracked[i].output;
                let (y, r) = (
                    col(format!("sweep:y:{name}"))?,
                    col(format!("sweep:r:{name}"))?,
                );
                let window = || y[from..].iter().zip(&r[from..]).map(|(y, r)| r - y);
                match m {
                    Metric::RmsError => {
                        (window().map(|e| e * e).sum::<f64>() / (n - from) as f64).sqrt()
                    }
                    Metric::MaxError => window().fold(0.0f64, |a, e| a.max(e.abs())),
                    _ => {
                        let o = twolink_pipeline::metrics::output_metrics(t, y, r);
                        match m {
                            Metric::SettlingTime => o.settling_time,
                            Metric::Overshoot => o.overshoot_percent,
                            _ => o.steady_state_error,
                        }
                    }
                }
            }
            (Metric::PeakInput, Some(i)) => {
                let u = col(format!("sweep:u:{}", signals.controlled[i].input))?;
                u.iter().fold(0.0f64, |a, v| a.max(v.abs()))
            }
            (Metric::PeakRate, Some(i)) => {
                let u = col(format!("sweep:u:{}", signals.controlled[i].input))?;
                u.windows(2).fold(0.0f64, |a, w| a.max((w[1] - w[0]).abs()))
            }
            (Metric::BoundViolations, _) => {
                let mut bad = vec![false; n];
                for tk in &signals.tracked {
                    let y = col(format!("sweep:y:{}", tk.output))?;
                    let lo = optional(format!("sweep:ymin:{}", tk.output));
                    let hi = optional(format!("sweep:ymax:{}", tk.output));
                    for k in 0..n {
                        bad[k] |= outside(y[k], lo.map(|l| l[k]), hi.map(|h| h[k]));
                    }
                }
                for ck in &signals.controlled {
                    let u = col(format!("sweep:u:{}", ck.input))?;
                    let lo = optional(format!("sweep:umin:{}", ck.input));
                    let hi = optional(format!("sweep:umax:{}", ck.input));
                    let rate = optional(format!("sweep:urate:{}", ck.input));
                    for k in 0..n {
                        bad[k] |= outside(u[k], lo.map(|l| l[k]), hi.map(|h| h[k]));
                        if let (Some(rate), true) = (rate, k > 0) {
                            let du = u[k] - u[k - 1];
                            bad[k] |= outside(du, Some(-rate[k]), Some(rate[k]));
                        }
                    }
                }
                bad.iter().filter(|b| **b).count() as f64
            }
            (Metric::QpFailures, _) => {
                col("sweep:qp".into())?.iter().filter(|s| **s < 0.0).count() as f64
            }
            (m, _) => bail!("metric {} has no signal", m.name()),
        };
        values.push(v);
    }
    Ok(values)
}

/// `v` fails a criterion of `limit`: above it, or NaN.
fn exceeds(v: f64, limit: f64) -> bool {
    v.is_nan() || v > limit
}

/// The criteria `values` exceed (a NaN exceeds every limit), one text each.
pub fn failed_criteria(criteria: &[Criterion], columns: &[Column], values: &[f64]) -> Vec<String> {
    let mut out = Vec::new();
    for crit in criteria {
        for (c, v) in columns.iter().zip(values) {
            if (c.name == crit.key || c.metric.name() == crit.key) && exceeds(*v, crit.limit) {
                out.push(format!(
                    "{} = {} > {}",
                    c.name,
                    twolink_files::short(*v),
                    twolink_files::short(crit.limit)
                ));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signals() -> Signals {
        Signals {
            tracked: vec![Tracked {
                output: "y".into(),
                reference: "y_ref".into(),
                min: None,
                max: Some("y_max".into()),
            }],
            controlled: vec![Controlled {
                input: "u".into(),
                min: Some("u_min".into()),
                max: Some("u_max".into()),
                rate_max: Some("du_max".into()),
            }],
            qp_status: true,
        }
    }

    /// A description with `vars` (name, causality, type) and, if given, a signal map.
    fn description(vars: &[(&str, &str, &str)], map: &str) -> ModelDescription {
        let mut xml = format!(
            r#"<fmiModelDescription fmiVersion="2.0" modelName="m" guid="g" variableNamingConvention="structured"><CoSimulation modelIdentifier="m"/>{map}<ModelVariables>"#
        );
        for (i, (name, causality, ty)) in vars.iter().enumerate() {
            let start = if *causality == "output" {
                ""
            } else {
                r#" start="0""#
            };
            xml.push_str(&format!(
                r#"<ScalarVariable name="{name}" valueReference="{i}" causality="{causality}"><{ty}{start}/></ScalarVariable>"#
            ));
        }
        xml.push_str("</ModelVariables></fmiModelDescription>");
        ModelDescription::parse(&xml, "m").unwrap()
    }

    #[test]
    fn the_signal_map_names_each_role_and_the_convention_stands_in_for_none() {
        let plant = description(
            &[
                ("boom.end[1]", "output", "Real"),
                ("motor.v", "input", "Real"),
            ],
            "",
        );
        // Names that no suffix rule gives: only the map says which variable is what.
        let map = r#"<VendorAnnotations><Tool name="twolink"><ControllerSignals>
            <Measured signal="boom.end[1]" measurement="sensor" reference="target" referenceActive="target.used" min="low" max="high" scale="k" weight="k"/>
            <Manipulated signal="motor.v" command="drive" min="low" max="high" rateMax="slew" scale="k" start="k" weight="k" rateWeight="k"/>
            </ControllerSignals></Tool></VendorAnnotations>"#;
        let controller = description(
            &[
                ("sensor", "input", "Real"),
                ("target", "input", "Real"),
                ("target.used", "output", "Real"),
                ("drive", "output", "Real"),
                ("low", "parameter", "Real"),
                ("high", "parameter", "Real"),
                ("slew", "parameter", "Real"),
                ("k", "parameter", "Real"),
                ("qp_status", "output", "Integer"),
            ],
            map,
        );
        let wiring = [
            (
                VarRef::new(PLANT, "boom.end[1]"),
                VarRef::new(CONTROLLER, "sensor"),
            ),
            (
                VarRef::new(CONTROLLER, "drive"),
                VarRef::new(PLANT, "motor.v"),
            ),
        ];
        let s = Signals::of(&plant, &controller, &wiring);
        assert_eq!(
            s.tracked,
            [Tracked {
                output: "boom.end[1]".into(),
                reference: "target.used".into(),
                min: Some("low".into()),
                max: Some("high".into()),
            }]
        );
        assert_eq!(
            s.controlled,
            [Controlled {
                input: "motor.v".into(),
                min: Some("low".into()),
                max: Some("high".into()),
                rate_max: Some("slew".into()),
            }]
        );
        assert!(s.qp_status);
        // Without a map: y → y_meas with the input reference y_ref, bounds by suffix.
        let plant = description(&[("y", "output", "Real"), ("u", "input", "Real")], "");
        let controller = description(
            &[
                ("y_meas", "input", "Real"),
                ("y_ref", "input", "Real"),
                ("u", "output", "Real"),
                ("u_max", "parameter", "Real"),
                ("du_max", "parameter", "Real"),
            ],
            "",
        );
        let wiring = [
            (VarRef::new(PLANT, "y"), VarRef::new(CONTROLLER, "y_meas")),
            (VarRef::new(CONTROLLER, "u"), VarRef::new(PLANT, "u")),
        ];
        let s = Signals::of(&plant, &controller, &wiring);
        assert_eq!(
            (s.tracked[0].reference.as_str(), s.tracked[0].max.as_deref()),
            ("y_ref", None)
        );
        assert_eq!(
            (
                s.controlled[0].min.as_deref(),
                s.controlled[0].max.as_deref()
            ),
            (None, Some("u_max"))
        );
        assert_eq!(s.controlled[0].rate_max.as_deref(), Some("du_max"));
        assert!(!s.qp_status);
    }

    fn run(y: Vec<f64>, u: Vec<f64>, qp: Vec<f64>) -> Trajectory {
        let n = y.len();
        let c = |v: f64| vec![v; n];
        Trajectory {
            names: [
                "sweep:y:y",
                "sweep:r:y",
                "sweep:ymax:y",
                "sweep:u:u",
                "sweep:umin:u",
                "sweep:umax:u",
                "sweep:urate:u",
                "sweep:qp",
            ]
            .map(String::from)
            .to_vec(),
            time: (0..n).map(|k| k as f64 * 0.5).collect(),
            columns: vec![y, c(1.0), c(1.1), u, c(-2.0), c(2.0), c(1.0), qp],
        }
    }

    #[test]
    fn metrics_of_a_known_run() {
        let s = signals();
        let spec = crate::spec::Spec::parse(
            "samples = 1\nmetrics = [\"rms_error\", \"max_error\", \"peak_input\", \"peak_rate\", \"bound_violations\", \"qp_failures\", \"settling_time\"]\n[criteria]\nmax_error = 0.5\nqp_failures = 0",
            std::path::Path::new("s"),
            std::path::Path::new("/"),
        )
        .unwrap();
        let cols = columns(&spec, &s).unwrap();
        let names: Vec<&str> = cols.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "rms_error_y",
                "max_error_y",
                "peak_input_u",
                "peak_rate_u",
                "bound_violations",
                "qp_failures",
                "settling_time_y"
            ]
        );
        // y: 0, 1.2 (above y_max 1.1), 1, 1, 1, 1; u: 0, 2.5 (above u_max, and a rate of 2.5 > 1), 2, 1.5, 1, 1.
        let tr = run(
            vec![0.0, 1.2, 1.0, 1.0, 1.0, 1.0],
            vec![0.0, 2.5, 2.0, 1.5, 1.0, 1.0],
            vec![1.0, 1.0, -1.0, 1.0, -2.0, 1.0],
        );
        let v = evaluate(&cols, &s, &tr, 0.0).unwrap();
        let rms = ((1.0 + 0.04) / 6.0f64).sqrt();
        assert!((v[0] - rms).abs() < 1e-15);
        assert_eq!(v[1], 1.0);
        assert_eq!((v[2], v[3]), (2.5, 2.5));
        // Point 1 violates three bounds at once: one point. Nothing else is outside.
        assert_eq!(v[4], 1.0);
        assert_eq!(v[5], 2.0);
        // |e| ≤ 2 % band (0.02) from t = 1.0 s on: the last sample outside is t = 0.5.
        assert_eq!(v[6], 1.0);
        // From t = 1 s on the error is 0.
        let late = evaluate(&cols, &s, &tr, 1.0).unwrap();
        assert_eq!((late[0], late[1]), (0.0, 0.0));
        let failed = failed_criteria(&spec.criteria, &cols, &v);
        assert_eq!(failed, ["max_error_y = 1 > 0.5", "qp_failures = 2 > 0"]);
        assert_eq!(
            failed_criteria(&spec.criteria, &cols, &late),
            ["qp_failures = 2 > 0"]
        );
        let nan = failed_criteria(
            &spec.criteria[..1],
            &cols,
            &[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(nan, ["max_error_y = NaN > 0.5"]);
    }

    #[test]
    fn columns_need_the_signals_they_read() {
        let spec = |m: &str| {
            crate::spec::Spec::parse(
                &format!("samples = 1\n{m}"),
                std::path::Path::new("s"),
                std::path::Path::new("/"),
            )
            .unwrap()
        };
        let none = Signals::default();
        let e = columns(&spec("metrics = [\"rms_error\"]"), &none)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no tracked output"), "{e}");
        let e = columns(&spec("metrics = [\"qp_failures\"]"), &none)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no output qp_status"), "{e}");
        let e = columns(&spec("[criteria]\nrms = 1"), &signals())
            .unwrap_err()
            .to_string();
        assert!(e.contains("criteria.rms: no such metric or column"), "{e}");
        // By default: every metric the pair supports.
        assert!(columns(&spec(""), &none).unwrap().is_empty());
        assert_eq!(columns(&spec(""), &signals()).unwrap().len(), 7);
    }
}
