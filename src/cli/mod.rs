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

/// Variable names given as comma-separated lists (`--inputs`, `--outputs`, `--panel`),
/// one list per occurrence of the option, split between names only: a comma inside
/// `(…)`, `[…]`, a Q-name `'…'` or double quotes, or escaped as `\,`, is part of a name
/// (`der(boom.boom[1],2)`, `a.b[2,3]`), see [`twolink_fmi_schema::names::split_names`].
pub fn name_list(items: &[String]) -> Vec<String> {
    items
        .iter()
        .flat_map(|item| twolink_fmi_schema::names::split_names(item))
        .collect()
}

/// Help text of the options that take name lists.
pub const NAME_LIST_HELP: &str = "comma-separated; a comma inside (), [], '…' or \"…\", \
or written \\, is part of a name (der(x,2), a.b[2,3])";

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
