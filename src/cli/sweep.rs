//! `twolink sweep`: many closed loops of one plant + controller pair, their parameters
//! drawn from a TOML spec (`twolink_sweep::spec`), run on every core into a CSV table
//! sorted by sample id; resumable (a rerun skips the ids done); the robustness report.
//!
//! ```text
//! twolink sweep examples/sweep_payload.toml --out results.csv --report report/
//! ```
//!
//! The same sweep on a dask.distributed cluster is `python -m twolink.sweep`, which
//! drives the three batch modes below: `--plan` (what is left to do), `--batch` (run
//! `--ids` and write their rows to standard output) and `--collect` (batches from
//! standard input into `--out`).

use crate::cli::say;
use anyhow::{bail, Result};
use std::path::PathBuf;
use twolink_sweep::session::{self, parse_ranges};
use twolink_sweep::{Prepared, Spec};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The sweep spec (TOML): loop, task, parameters and distributions, samples, seed,
    /// metrics, criteria
    pub spec: PathBuf,
    /// Results table (CSV, one row per sample sorted by id); its journal
    /// `OUT.journal` holds the rows while the sweep runs
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Threads running samples [default: every core]
    #[arg(long)]
    pub threads: Option<usize>,
    /// Only these sample ids (`0-99,150`)
    #[arg(long)]
    pub ids: Option<String>,
    /// Run `--ids` and write their rows to standard output (a worker's batch), no table
    #[arg(long, conflicts_with_all = ["collect", "plan", "report"])]
    pub batch: bool,
    /// Append the rows of batches read from standard input to `--out`'s journal; write
    /// the table when every sample is there
    #[arg(long, conflicts_with_all = ["plan", "ids"])]
    pub collect: bool,
    /// Print the sweep's plan as JSON (fingerprint, samples, the ids `--out` lacks, the
    /// files the spec names) and run nothing
    #[arg(long, conflicts_with = "report")]
    pub plan: bool,
    /// Write the robustness report (summary.md, histograms, error envelopes) into this
    /// directory once the table is complete
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// No progress lines on standard error
    #[arg(long, short)]
    pub quiet: bool,
}

/// Most threads: far more than any machine's cores (each holds a loaded FMU pair).
const MAX_THREADS: usize = 1024;

pub fn run(args: Args) -> Result<()> {
    let threads = match args.threads {
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
        Some(n) if (1..=MAX_THREADS).contains(&n) => n,
        Some(n) => bail!("--threads {n}: must be in 1..={MAX_THREADS}"),
    };
    twolink_files::declare_input("SPEC", &args.spec)?;
    let spec = Spec::read(&args.spec)?;
    for f in spec.files() {
        twolink_files::declare_input(&format!("{} ({})", args.spec.display(), f.written), &f.path)?;
    }
    let ids = args
        .ids
        .as_deref()
        .map(|text| parse_ranges(text, spec.samples))
        .transpose()?;
    if args.batch {
        let Some(ids) = ids else {
            bail!("--batch: give the sample ids with --ids")
        };
        if args.out.is_some() {
            bail!("--batch writes to standard output; --out is for a table");
        }
        let prepared = Prepared::new(spec)?;
        let stdout = std::io::stdout();
        return session::run_to(
            &prepared,
            &ids,
            threads,
            std::io::BufWriter::new(stdout.lock()),
        );
    }
    if args.plan {
        let prepared = Prepared::new(spec)?;
        let plan = session::plan(&prepared, args.out.as_deref())?;
        say!("{}", serde_json::to_string_pretty(&plan)?)?;
        return Ok(());
    }
    let Some(out) = args.out else {
        bail!("--out: required (the results table), except with --batch or --plan");
    };
    // The journal is declared by its own rule when opened; the table and timing file
    // are outputs.
    twolink_files::declare_output("--out", &out)?;
    twolink_files::declare_output("--out (timing)", &twolink_sweep::table::timing_path(&out))?;
    if let Some(dir) = &args.report {
        twolink_files::declare_output_dir("--report", dir)?;
    }
    let prepared = Prepared::new(spec)?;
    let outcome = if args.collect {
        session::collect(&prepared, &out, std::io::stdin().lock(), args.quiet)?
    } else {
        session::run_into_table(&prepared, &out, ids.as_deref(), threads, args.quiet)?
    };
    if outcome.complete {
        say!(
            "wrote {} ({} samples: {} ran now in {:.1} s, {} failed, {} stopped with an error)",
            out.display(),
            outcome.samples,
            outcome.ran,
            outcome.seconds,
            outcome.failed,
            outcome.errors
        )?;
    } else {
        say!(
            "{} of {} samples done (journal {}); rerun to continue",
            outcome.done,
            outcome.samples,
            twolink_sweep::table::journal_path(&out).display()
        )?;
    }
    if let Some(dir) = &args.report {
        if !outcome.complete {
            bail!(
                "--report: the table is not complete yet ({} of {} samples)",
                outcome.done,
                outcome.samples
            );
        }
        let written = twolink_sweep::report::write(&prepared, &out, dir)?;
        for f in written {
            say!("wrote {}", f.display())?;
        }
    }
    Ok(())
}
