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
pub mod sweep;

/// A line of the command's result on stdout, as `println!` but returning the failure:
/// `say!(…)?`. A closed stdout (`twolink identify … | head -1`) becomes [`StdoutClosed`],
/// on which `main` ends quietly as Unix filters do; any other write error is reported.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*).map_err(crate::cli::stdout_error)
    }};
}
pub(crate) use say;

/// The reader of stdout went away (`EPIPE`): nothing to report to anyone.
#[derive(Debug)]
pub struct StdoutClosed;

impl std::fmt::Display for StdoutClosed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("stdout was closed")
    }
}

impl std::error::Error for StdoutClosed {}

/// What [`say!`] returns for a failed write.
pub fn stdout_error(err: std::io::Error) -> anyhow::Error {
    if err.kind() == std::io::ErrorKind::BrokenPipe {
        anyhow::Error::new(StdoutClosed)
    } else {
        anyhow::Error::new(err).context("cannot write to stdout")
    }
}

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

/// `--help` text of the subcommands that run the FMUs.
pub const FMU_LOOKUP_HELP: &str = "\
Where the FMUs come from: --plant / --mpc if given, else the twolink_plant and
twolink_mpc FMUs this twolink carries (the ones `twolink package` writes).";

/// Numeric options checked before any work: `values` of `flag` must be finite.
pub fn finite(flag: &str, values: &[f64]) -> anyhow::Result<()> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(v) => anyhow::bail!("{flag} {}: not a finite number", twolink_files::short(*v)),
        None => Ok(()),
    }
}

/// `values` of `flag` must lie within ±`max_abs` (`what` says in which unit and why).
pub fn within(flag: &str, values: &[f64], max_abs: f64, what: &str) -> anyhow::Result<()> {
    finite(flag, values)?;
    match values.iter().find(|v| v.abs() > max_abs) {
        Some(v) => anyhow::bail!(
            "{flag} {}: outside ±{} ({what})",
            twolink_files::short(*v),
            twolink_files::short(max_abs)
        ),
        None => Ok(()),
    }
}

/// `--set INSTANCE.NAME=VALUE` values that name an existing file (`mpc.reference_file`,
/// `mpc.model_path`): protected from being overwritten by the command's outputs.
pub fn protect_setting_files(settings: &[(String, String, String)]) {
    for (instance, name, value) in settings {
        let path = std::path::Path::new(value.trim());
        if !value.trim().is_empty() && path.is_file() {
            twolink_files::protect(&format!("--set {instance}.{name}"), path);
        }
    }
}
