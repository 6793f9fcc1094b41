//! The report of one identification (Markdown) and its validation plot (PNG, the
//! paper's Figs 2–3: measured vs simulated outputs on the validation data), for `twolink
//! identify` and the paper's report. `twolink-sysid` returns the numbers; this file
//! formats and draws them.

use anyhow::Result;
use std::fmt::Write as _;
use std::path::Path;
use twolink_plot::{Figure, Panel};
use twolink_sysid::{Dataset, Identified, SplitRun};

fn eig_table(run: &SplitRun, ts: f64, out: &mut String) {
    let mut e = match twolink_lti::bounded::eigenvalues(&run.model.a) {
        Ok(e) => e,
        Err(error) => {
            let _ = writeln!(out, "Eigenvalues of A: not available ({error}).\n");
            return;
        }
    };
    e.sort_by(|a, b| b.norm().total_cmp(&a.norm()).then(b.im.total_cmp(&a.im)));
    out.push_str(
        "| eigenvalue of A | modulus | frequency (Hz) | damping ratio |\n|---|---|---|---|\n",
    );
    for z in e {
        // Continuous-time equivalent s = ln(z)/Ts.
        let s = z.ln() / ts;
        let wn = s.norm();
        let (f, zeta) = if z.norm() > 0.0 {
            (wn / (2.0 * std::f64::consts::PI), -s.re / wn)
        } else {
            (f64::NAN, f64::NAN)
        };
        let _ = writeln!(
            out,
            "| {:.6} {} {:.6}i | {:.6} | {:.4} | {:.4} |",
            z.re,
            if z.im < 0.0 { "−" } else { "+" },
            z.im.abs(),
            z.norm(),
            f,
            zeta
        );
    }
}

fn metrics_rows(id: &Identified, run: &SplitRun, out: &mut String) {
    for (what, m) in [
        ("estimation", &run.estimation_metrics),
        ("validation", &run.validation_metrics),
    ] {
        let fits = m
            .fit_percent
            .iter()
            .zip(&id.outputs)
            .map(|(f, n)| format!("{n} {f:.2}"))
            .collect::<Vec<_>>()
            .join(" / ");
        let _ = writeln!(
            out,
            "| {} | {what} {} | {fits} | {:.4e} | {:.4e} | {:.5e} | {:.5e} |",
            run.split,
            m.data.split(' ').next_back().unwrap_or(""),
            m.mse,
            m.fpe,
            m.aic,
            m.bic
        );
    }
}

/// The Markdown report. `plot` is the PNG's path as the report should link it.
pub fn report_markdown(id: &Identified, plot: Option<&str>) -> String {
    let run = &id.run;
    let mut s = String::new();
    let _ = writeln!(s, "# Identification report\n");
    let _ = writeln!(
        s,
        "- data: `{}`, {} samples, Ts = {} s\n- inputs: {}; outputs: {}\n- method: {}, horizon i = {}, \
         means removed: {:?}, D estimated: {}, K estimated: {}\n- factorisation: {}{}\n- split: {} \
         (estimation samples {}..{}, validation {}..{})\n- time: {:.3} s",
        id.source,
        id.samples,
        id.ts,
        id.inputs.join(", "),
        id.outputs.join(", "),
        run.method,
        run.horizon,
        id.options.means,
        id.options.estimate_d,
        id.options.estimate_k,
        run.factorisation,
        run.gram_pivot_ratio
            .map(|r| format!(" (smallest Cholesky pivot ratio {r:.2e}, threshold {:.0e})", twolink_sysid::subspace::GRAM_PIVOT_RATIO_MIN))
            .unwrap_or_default(),
        run.split,
        run.estimation.start,
        run.estimation.end,
        run.validation.start,
        run.validation.end,
        run.seconds
    );
    if !id.warnings.is_empty() {
        let _ = writeln!(s, "\n## Warnings\n");
        for w in &id.warnings {
            let _ = writeln!(s, "- {w}");
        }
    }
    let _ = writeln!(s, "\n## Singular values\n");
    s.push_str("| k | σ_k | log10(σ_k/σ_k+1) |\n|---|---|---|\n");
    let sv = &run.singular_values;
    let shown = sv.len().min(2 * run.order.order.max(6));
    for k in 0..shown {
        let gap = sv
            .get(k + 1)
            .map(|n| format!("{:.3}", (sv[k] / n.max(f64::MIN_POSITIVE)).log10()))
            .unwrap_or_default();
        let mark = if k + 1 == run.order.order {
            " ← order"
        } else {
            ""
        };
        let _ = writeln!(s, "| {} | {:.6e} | {gap}{mark} |", k + 1, sv[k]);
    }
    let _ = writeln!(
        s,
        "\nOrder **{}** ({}).{}",
        run.order.order,
        if run.order.automatic {
            format!("automatic: {}", run.order.reason)
        } else {
            "given".to_string()
        },
        if run.stabilised {
            " The least-squares A was unstable and was replaced by the stability-enforcing estimate."
        } else {
            ""
        }
    );
    let _ = writeln!(s, "\n## Model\n");
    eig_table(run, id.ts, &mut s);
    let rho = twolink_sysid::linalg::spectral_radius(&run.model.a);
    if rho >= 1.0 {
        let _ = writeln!(
            s,
            "\n**Warning:** A is not stable (spectral radius {rho:.6}): its simulation grows \
             without bound and the fit is not meaningful; identify with stability enforcement \
             (`--enforce-stability`) or a different order/horizon."
        );
    }
    let _ = writeln!(
        s,
        "\nParameters counted in FPE/AIC/BIC: d = {} (n² + n·m + l·n{}{}).",
        run.estimation_metrics.n_parameters,
        if id.options.estimate_d { " + l·m" } else { "" },
        if id.options.estimate_k { " + n·l" } else { "" }
    );
    let _ = writeln!(s, "\n## Fit (simulation, initial state estimated)\n");
    s.push_str(
        "| split | data | fit (%) | MSE | FPE | AIC | BIC |\n|---|---|---|---|---|---|---|\n",
    );
    metrics_rows(id, run, &mut s);
    if let Some(o) = &id.other {
        metrics_rows(id, o, &mut s);
        let _ = writeln!(
            s,
            "\nThe second split is for comparison: its model (order {}, horizon {}) is not the one saved.",
            o.order.order, o.horizon
        );
    }
    if let Some(e) = &id.other_error {
        let _ = writeln!(
            s,
            "\nThe comparison split ({}) could not be identified: {e}",
            run.split.counterpart()
        );
    }
    let _ = writeln!(
        s,
        "\nfit = 100·(1 − ‖y − ŷ‖/‖y − ȳ‖) per output; MSE = (1/N) Σ e(t)ᵀe(t) (summed over the outputs, as MATLAB); \
         FPE = det(EᵀE/N)(1 + d/N)/(1 − d/N); AIC = N ln det(EᵀE/N) + N·l(ln 2π + 1) + 2d; \
         BIC = N ln det(EᵀE/N) + N·l(ln 2π + 1) + d ln N."
    );
    if let Some(p) = plot {
        let _ = writeln!(s, "\n![measured vs simulated on the validation data]({p})");
    }
    s
}

/// The paper's Figs 2–3: one panel per output, measured and simulated (validation data,
/// initial state estimated).
pub fn write_validation_plot(id: &Identified, data: &Dataset, path: &Path) -> Result<()> {
    let run = &id.run;
    let val = run.validation.clone();
    let n = data.len();
    let nv = val.end - val.start;
    // Decimate before building the series (a 1 M-sample record would otherwise be
    // copied several times): 4 points per pixel column are kept by the plot library's
    // min/max rule, which is what the full trace would look like.
    let series = |y: &[f64]| {
        let idx = twolink_plot::min_max_indices(y, 1000);
        let t: Vec<f64> = idx
            .iter()
            .map(|&k| data.t0 + (val.start + k) as f64 * data.ts)
            .collect();
        let v: Vec<f64> = idx.iter().map(|&k| y[k]).collect();
        (t, v)
    };
    let mut fig = Figure::new(1100, 320 * id.outputs.len() as u32 + 40).with_title(&format!(
        "{} order {}, validation samples {}..{}",
        run.method, run.order.order, val.start, val.end
    ));
    for (o, name) in id.outputs.iter().enumerate() {
        let (tm, meas) = series(&data.y.as_slice()[o * n + val.start..o * n + val.end]);
        let (tsim, sim) = series(&run.validation_simulated.as_slice()[o * nv..(o + 1) * nv]);
        fig.push(
            Panel::new(
                &format!("{name}: fit {:.2} %", run.validation_metrics.fit_percent[o]),
                "time (s)",
                name,
            )
            .line("measured", &tm, &meas)
            .dashed("simulated", &tsim, &sim),
        );
    }
    fig.save_png(path)?;
    Ok(())
}

/// Write the Markdown report atomically; with `plot`, also the PNG (its file name is
/// linked from the report when it sits in the same directory).
pub fn write_report(
    id: &Identified,
    data: &Dataset,
    report: &Path,
    plot: Option<&Path>,
) -> Result<()> {
    let dir = |p: &Path| {
        p.parent()
            .filter(|d| !d.as_os_str().is_empty())
            .map(Path::to_path_buf)
    };
    let link = plot.map(|p| {
        if dir(p) == dir(report) {
            p.file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default()
        } else {
            p.display().to_string()
        }
    });
    if let Some(p) = plot {
        write_validation_plot(id, data, p)?;
    }
    let text = report_markdown(id, link.as_deref());
    twolink_files::write_atomic(report, text.as_bytes())?;
    Ok(())
}
