//! `twolink ssp`: write the closed loop of a plant and a controller FMU as an SSP 1.0
//! archive (`twolink_cosim::ssp`): both FMUs, the connections (by names, or
//! `--connect`) and the `--set` values as parameter bindings.

use crate::cli::pair;
use crate::cli::simulate::parse_settings;
use anyhow::Result;
use std::path::{Path, PathBuf};
use twolink_bundle::fmu_file;
use twolink_cosim::closed_loop::{CONTROLLER, PLANT};
use twolink_cosim::ssp::{write_ssp, Component};

#[derive(clap::Args)]
pub struct Args {
    /// Plant FMU [default: the twolink_plant this twolink carries]
    #[arg(long)]
    pub plant: Option<PathBuf>,
    /// Controller FMU [default: the twolink_mpc this twolink carries]
    #[arg(long)]
    pub mpc: Option<PathBuf>,
    /// Output archive (.ssp)
    #[arg(long, short)]
    pub out: PathBuf,
    /// Connection A.output=B.input (instances: plant, mpc), repeatable; replaces the
    /// wiring by names (plant output y → mpc input y_meas, mpc output u → plant input u)
    #[arg(long = "connect", value_name = "A.x=B.y")]
    pub connect: Vec<String>,
    /// Parameter binding INSTANCE.NAME=VALUE (instances: plant, mpc), repeatable
    #[arg(long = "set", value_name = "INSTANCE.NAME=VALUE")]
    pub set: Vec<String>,
    /// Stop time of the SSD's DefaultExperiment (s)
    #[arg(long, default_value_t = 20.0)]
    pub stop: f64,
}

pub fn run(args: Args) -> Result<()> {
    let plant = fmu_file(&twolink_bundle::PLANT, "--plant", args.plant.as_deref())?;
    let mpc = fmu_file(&twolink_bundle::MPC, "--mpc", args.mpc.as_deref())?;
    // The file rules, before any work: the FMUs regular files, the archive none of them.
    twolink_files::declare_input("--plant", &plant)?;
    twolink_files::declare_input("--mpc", &mpc)?;
    let settings = parse_settings(&args.set)?;
    crate::cli::protect_setting_files(&settings);
    twolink_files::declare_output("--out", &args.out)?;
    let explicit = pair::connections(&args.connect)?;
    let connections = pair::wiring(&plant, &mpc, &explicit)?;
    let component = |name: &str, fmu: &Path| Component {
        name: name.to_string(),
        fmu: fmu.to_path_buf(),
        parameters: settings
            .iter()
            .filter(|(instance, _, _)| instance == name)
            .map(|(_, n, v)| (n.clone(), v.clone()))
            .collect(),
    };
    let components = [component(PLANT, &plant), component(CONTROLLER, &mpc)];
    write_ssp(
        &args.out,
        "closed_loop",
        &components,
        &connections,
        args.stop,
    )?;
    for (from, to) in &connections {
        eprintln!("  {from} -> {to}");
    }
    eprintln!("wrote {}", args.out.display());
    Ok(())
}
