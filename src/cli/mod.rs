//! One module per subcommand; each exposes `Args` (clap) and `run(args)`, parses its
//! arguments and calls the libraries.

pub mod campaign;
pub mod excitation_args;
pub mod experiment;
pub mod identify;
pub mod package;
pub mod pair;
pub mod paper;
pub mod plot;
pub mod reference;
pub mod simulate;
pub mod ssp;

/// `--help` text of the subcommands that run the FMUs.
pub const FMU_LOOKUP_HELP: &str = "\
Where the FMUs come from: --plant / --mpc if given, else the twolink_plant and
twolink_mpc FMUs this twolink carries (the ones `twolink package` writes).";
