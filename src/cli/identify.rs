//! `twolink identify`: a discrete state-space model from CSV traces (N4SID family).
//!
//! ```text
//! twolink identify --data trace.csv --inputs tau1,tau2 --outputs q1,q2 \
//!     [--order 4|auto] [--max-order N] [--method moesp|cva|n4sid|ssarx] [--horizon 20|auto] \
//!     [--split paper|disjoint|0.7] [--means record|estimation|none] [--estimate-d] \
//!     [--estimate-k] [--enforce-stability] [--factorisation auto|cholesky|qr] \
//!     [--no-compare] --out model.json [--report report.md] [--plot fit.png]
//! ```
//!
//! | flag | meaning (default) |
//! |---|---|
//! | `--data` | CSV in fmpy's result format: header of names (quoted or not), first column `time`, uniform sampling; a regular file, lines ≤ 1 MiB, values within ±1e100 |
//! | `--inputs`, `--outputs` | comma-separated column names |
//! | `--order` | model order, or `auto`: largest singular-value gap up to `--max-order` (default: every order the horizon supports, (i − 1)·l) (auto) |
//! | `--method` | weighting: `moesp` (default), `cva`, `n4sid`, `ssarx` |
//! | `--horizon` | block rows i, or `auto`: max(10, 2⌈(n_max+1)/l⌉), reduced for short records (auto) |
//! | `--split` | `paper`: estimate on all, validate on the 2nd half (default); `disjoint`: 1st half / 2nd half; a fraction f: first f / rest |
//! | `--means` | offsets removed: means of the whole `record` (default, as MATLAB's detrend-then-split), of the `estimation` samples, or `none`; the output offset is then corrected by least squares with B (the model's y0 is its output at rest under u0) |
//! | `--estimate-d` | estimate the feed-through D (default D = 0) |
//! | `--estimate-k` | also estimate the Kalman gain K and the innovation covariance |
//! | `--enforce-stability` | reflect unstable eigenvalues of A into the unit disc |
//! | `--factorisation` | R factor of the Hankel matrix: `auto` (Gram/Cholesky, QR if ill-conditioned), `cholesky`, `qr` |
//! | `--no-compare` | do not also identify on the other split for the report |
//! | `--out` | model JSON (schema: `twolink_lti::ModelFile`) |
//! | `--report`, `--plot` | Markdown report, PNG of measured vs simulated validation outputs |
//!
//! `--out`, `--report` and `--plot` must be files other than `--data` (compared by
//! device and inode, so another path, a hard link or a symbolic link to the data is
//! refused too) and other than each other; this is checked before anything is read.
//!
//! Warnings (stderr, and `provenance.warnings` of the model, and the report): an
//! automatic order at the top of its search, a validation fit below 90 %, an input with
//! no measurable effect, data that look like an integrator (see
//! `twolink_sysid::warnings`).
//!
//! Every output file is written atomically (temporary file, then rename); if any of them
//! cannot be written, the ones already written by this run are removed, so a failure
//! never leaves partial output. Errors exit non-zero with a message naming the file,
//! line and column of bad data.

use crate::cli::say;
use anyhow::Context;
use std::path::PathBuf;
use twolink_sysid::{
    identify, Dataset, Factorisation, Horizon, MeanRemoval, Method, Options, OrderSelection, Split,
};

#[derive(clap::Args, Debug)]
#[command(after_help = format!("Names of --inputs and --outputs: {}.", crate::cli::NAME_LIST_HELP))]
pub struct Args {
    /// CSV file with a `time` column (fmpy result format)
    #[arg(long)]
    pub data: PathBuf,
    /// Input column names, comma separated (e.g. tau1,tau2; names: see below)
    #[arg(long, required = true)]
    pub inputs: Vec<String>,
    /// Output column names, comma separated (e.g. q1,q2)
    #[arg(long, required = true)]
    pub outputs: Vec<String>,
    /// Model order, or `auto`
    #[arg(long, default_value = "auto")]
    pub order: String,
    /// Upper bound of the automatic order [default: the largest the horizon supports,
    /// (horizon − 1) × outputs]
    #[arg(long)]
    pub max_order: Option<usize>,
    /// Weighting: moesp, cva, n4sid or ssarx
    #[arg(long, default_value = "moesp")]
    pub method: String,
    /// Horizon (block rows of past and future), or `auto`
    #[arg(long, default_value = "auto")]
    pub horizon: String,
    /// paper | disjoint | a fraction in (0, 1)
    #[arg(long, default_value = "paper")]
    pub split: String,
    /// Offsets removed: record | estimation | none
    #[arg(long, default_value = "record")]
    pub means: String,
    /// Estimate the feed-through D (default D = 0)
    #[arg(long)]
    pub estimate_d: bool,
    /// Estimate the Kalman gain K and the innovation covariance
    #[arg(long)]
    pub estimate_k: bool,
    /// Reflect unstable eigenvalues of A into the unit disc
    #[arg(long)]
    pub enforce_stability: bool,
    /// R factor: auto | cholesky | qr
    #[arg(long, default_value = "auto")]
    pub factorisation: String,
    /// Do not identify on the other split for comparison
    #[arg(long)]
    pub no_compare: bool,
    /// Model JSON to write
    #[arg(long)]
    pub out: PathBuf,
    /// Markdown report to write
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// PNG plot of measured vs simulated validation outputs
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

fn parse_count(flag: &str, v: &str) -> anyhow::Result<Option<usize>> {
    if v.eq_ignore_ascii_case("auto") {
        return Ok(None);
    }
    match v.parse::<usize>() {
        Ok(n) if n > 0 => Ok(Some(n)),
        _ => anyhow::bail!("--{flag} `{v}`: expected a positive integer or `auto`"),
    }
}

/// The library options from the command line.
pub fn options(args: &Args) -> anyhow::Result<Options> {
    let order = match parse_count("order", &args.order)? {
        Some(n) => OrderSelection::Fixed(n),
        None => OrderSelection::Auto {
            max: args.max_order,
        },
    };
    let horizon = match parse_count("horizon", &args.horizon)? {
        Some(i) => Horizon::Fixed(i),
        None => Horizon::Auto,
    };
    let factorisation = match args.factorisation.to_ascii_lowercase().as_str() {
        "auto" => Factorisation::Auto,
        "cholesky" => Factorisation::Cholesky,
        "qr" => Factorisation::Qr,
        f => anyhow::bail!("--factorisation `{f}`: expected auto, cholesky or qr"),
    };
    Ok(Options {
        method: args.method.parse::<Method>()?,
        order,
        horizon,
        split: args.split.parse::<Split>()?,
        means: args.means.parse::<MeanRemoval>()?,
        estimate_d: args.estimate_d,
        enforce_stability: args.enforce_stability,
        estimate_k: args.estimate_k,
        factorisation,
        compare_splits: !args.no_compare,
    })
}

fn check_names(flag: &str, names: &[String]) -> anyhow::Result<()> {
    if names.iter().any(|n| n.trim().is_empty()) {
        anyhow::bail!("--{flag}: empty column name in `{}`", names.join(","));
    }
    Ok(())
}

/// The file rules (`twolink_files`), before anything is read or written: `--data` a
/// regular file, the outputs none of it under any path and none of each other.
fn declare_files(args: &Args) -> anyhow::Result<()> {
    twolink_files::declare_input("--data", &args.data)?;
    twolink_files::declare_output("--out", &args.out)?;
    if let Some(r) = &args.report {
        twolink_files::declare_output("--report", r)?;
    }
    if let Some(p) = &args.plot {
        twolink_files::declare_output("--plot", p)?;
    }
    Ok(())
}

pub fn run(mut args: Args) -> anyhow::Result<()> {
    args.inputs = crate::cli::name_list(&args.inputs);
    args.outputs = crate::cli::name_list(&args.outputs);
    check_names("inputs", &args.inputs)?;
    check_names("outputs", &args.outputs)?;
    declare_files(&args)?;
    let opts = options(&args)?;
    let inputs: Vec<&str> = args.inputs.iter().map(|s| s.trim()).collect();
    let outputs: Vec<&str> = args.outputs.iter().map(|s| s.trim()).collect();
    let data = Dataset::from_csv(&args.data, &inputs, &outputs)?;
    let id = identify(&data, &opts)
        .with_context(|| format!("identification from {} failed", args.data.display()))?;
    // Also in the model file's provenance and the report.
    for w in &id.warnings {
        eprintln!("warning: {w}");
    }

    // Write everything; on the first failure remove what this run wrote.
    let mut written: Vec<PathBuf> = Vec::new();
    let result = (|| -> anyhow::Result<()> {
        match (&args.report, &args.plot) {
            (Some(report), plot) => {
                // Writes the PNG first (if any), then the report that links it.
                if let Some(p) = plot {
                    written.push(p.clone());
                }
                twolink_pipeline::identification_report::write_report(
                    &id,
                    &data,
                    report,
                    plot.as_deref(),
                )?;
                written.push(report.clone());
            }
            (None, Some(plot)) => {
                twolink_pipeline::identification_report::write_validation_plot(&id, &data, plot)?;
                written.push(plot.clone());
            }
            (None, None) => {}
        }
        id.model.save(&args.out)?;
        written.push(args.out.clone());
        Ok(())
    })();
    if let Err(e) = result {
        for p in &written {
            let _ = std::fs::remove_file(p);
        }
        return Err(e);
    }

    let run = &id.run;
    say!(
        "{} order {} ({}), horizon {}, {}: validation fit {} %, MSE {:.4e}",
        run.method,
        run.order.order,
        if run.order.automatic { "auto" } else { "given" },
        run.horizon,
        run.split,
        run.validation_metrics
            .fit_percent
            .iter()
            .zip(&id.outputs)
            .map(|(f, n)| format!("{n} {f:.2}"))
            .collect::<Vec<_>>()
            .join(" / "),
        run.validation_metrics.mse
    )?;
    if let Some(o) = &id.other {
        say!(
            "  comparison, {}: validation fit {} %",
            o.split,
            o.validation_metrics
                .fit_percent
                .iter()
                .map(|f| format!("{f:.2}"))
                .collect::<Vec<_>>()
                .join(" / ")
        )?;
    }
    say!("wrote {}", args.out.display())?;
    Ok(())
}
