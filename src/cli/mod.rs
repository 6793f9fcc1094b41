//! One module per subcommand; each exposes `Args` (clap) and `run(args)`, parses its
//! arguments and calls the libraries.

pub mod identify;
pub mod package;
pub mod paper;
pub mod simulate;

/// `--help` text of the subcommands that read the FMUs (the rule of
/// `twolink_pipeline::fmus`).
pub const FMU_LOOKUP_HELP: &str = "\
FMUs: --plant/--mpc if given; else $TWOLINK_FMU_DIR/twolink_{plant,mpc}.fmu if \
TWOLINK_FMU_DIR is set; else <target>/fmu when this binary is <target>/release/twolink \
(`cargo run`, ./target/release/twolink: where `twolink package` writes them). Nothing is \
built at run time: an installed twolink (`cargo install --path .`) needs \
`cargo run --release -- package` run once in the source tree and TWOLINK_FMU_DIR set to \
that tree's target/fmu (or --plant/--mpc).";
