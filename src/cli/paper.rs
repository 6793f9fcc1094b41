//! `twolink paper --out DIR`: the paper's pipeline end to end (`twolink_pipeline`).

use crate::cli::FMU_LOOKUP_HELP;
use anyhow::Result;
use std::path::PathBuf;
use std::time::Instant;
use twolink_bundle::{fmu_file, MPC, PLANT};

#[derive(clap::Args)]
#[command(after_help = FMU_LOOKUP_HELP)]
pub struct Args {
    /// Output directory (created)
    #[arg(long)]
    pub out: PathBuf,
    /// Samples of the identification experiment (paper: 20,001)
    #[arg(long, default_value_t = 20_001)]
    pub samples: usize,
    /// Seed of the excitation
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Plant FMU [default: see below]
    #[arg(long)]
    pub plant: Option<PathBuf>,
    /// MPC FMU to copy per model [default: see below]
    #[arg(long)]
    pub mpc: Option<PathBuf>,
    /// Tasks of the scheduled-MPC section (§5b): all, swing-up (short), off
    #[arg(long, default_value = "all", value_parser = ["all", "swing-up", "off"])]
    pub scheduling: String,
}

pub fn run(args: Args) -> Result<()> {
    let started = Instant::now();
    if args.samples > twolink_cosim::MAX_STEPS {
        anyhow::bail!(
            "--samples {}: at most {} (the experiment's communication steps per run)",
            args.samples,
            twolink_cosim::MAX_STEPS
        );
    }
    // Held for the run: a carried FMU's temporary file lives as long as these.
    let plant = fmu_file(&PLANT, "--plant", args.plant.as_deref())?;
    let mpc = fmu_file(&MPC, "--mpc", args.mpc.as_deref())?;
    // The file rules: every file written under --out is checked against these inputs.
    twolink_files::declare_input("--plant", &plant)?;
    twolink_files::declare_input("--mpc", &mpc)?;
    twolink_files::declare_output_dir("--out", &args.out)?;
    let config = twolink_pipeline::Config {
        plant_fmu: plant.to_path_buf(),
        mpc_fmu: mpc.to_path_buf(),
        out: args.out,
        samples: args.samples,
        seed: args.seed,
        progress: true,
        scheduling: match args.scheduling.as_str() {
            "off" => twolink_pipeline::SchedulingTasks::Off,
            "swing-up" => twolink_pipeline::SchedulingTasks::SwingUp,
            _ => twolink_pipeline::SchedulingTasks::All,
        },
    };
    let run = twolink_pipeline::run(&config)?;
    eprintln!(
        "wrote {} in {:.1} s",
        run.report.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
