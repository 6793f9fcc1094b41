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

/// `--help` text of the subcommands that read the FMUs (the rule of
/// `twolink_pipeline::fmus`).
pub const FMU_LOOKUP_HELP: &str = "\
Where the FMUs come from (nothing is built at run time):
  1. --plant / --mpc, if given;
  2. else $TWOLINK_FMU_DIR/twolink_plant.fmu and twolink_mpc.fmu, if TWOLINK_FMU_DIR is set;
  3. else <target>/fmu when this binary is <target>/release/twolink (`cargo run`,
     ./target/release/twolink), where `twolink package` writes them.
An installed twolink (`cargo install --path .`): run `cargo run --release -- package`
once in the source tree and set TWOLINK_FMU_DIR to that tree's target/fmu.";
