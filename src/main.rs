//! `twolink`: the command-line tool of the two-link arm project.
//!
//! Each subcommand lives in its own module under `src/cli/` and only parses its
//! arguments; the work is done by the libraries (`twolink-pipeline` for `paper`/`simulate`).

mod cli;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "twolink",
    version = twolink_version::BUILD,
    about = "Two-link arm: FMUs, identification, MPC, co-simulation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write the FMUs this tool carries (or an MPC FMU for an identified model)
    Package(cli::package::Args),
    /// Excite any Co-Simulation FMU's inputs and record its outputs (CSV for `identify`)
    Experiment(cli::experiment::Args),
    /// Identify a discrete state-space model from CSV traces (N4SID family)
    Identify(cli::identify::Args),
    /// Co-simulate FMUs (plant alone under an excitation, or plant + MPC)
    Simulate(cli::simulate::Args),
    /// Write the closed loop of a plant and a controller FMU as an SSP 1.0 archive
    Ssp(cli::ssp::Args),
    /// Run the paper's pipeline end to end and write a report
    Paper(cli::paper::Args),
    /// Identify local models across the arm's workspace: the scheduled MPC's model set
    Campaign(cli::campaign::Args),
    /// Write a tracking task's reference table (the MPC FMU's reference_file)
    Reference(cli::reference::Args),
    /// Plot columns of a CSV against time (PNG)
    Plot(cli::plot::Args),
    /// Run a robustness sweep (parameters drawn from a TOML spec) into a results table
    Sweep(cli::sweep::Args),
}

/// The error and its causes, `: `-separated like `{:#}`, but without a cause that the
/// text already contains (an error type whose message embeds its `source` would
/// otherwise print it twice).
fn describe(err: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in err.chain() {
        let c = cause.to_string();
        if !text.contains(&c) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&c);
        }
    }
    text
}

/// One line: an FMU's log or a library's text may hold line breaks.
fn one_line(text: &str) -> String {
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    lines.join(" | ")
}

fn main() {
    let cli = Cli::parse();
    // Ctrl-C, SIGTERM, SIGHUP: the temporaries (outputs in progress, unpacked FMUs) are
    // removed before the process dies of the signal (twolink_files::signals).
    if let Err(e) = twolink_files::signals::remove_temporaries_on_signal() {
        eprintln!(
            "warning: cannot handle signals ({e}); an interrupted run may leave temporary files"
        );
    }
    let result = match cli.command {
        Command::Package(args) => cli::package::run(args),
        Command::Experiment(args) => cli::experiment::run(args),
        Command::Identify(args) => cli::identify::run(args),
        Command::Simulate(args) => cli::simulate::run(args),
        Command::Ssp(args) => cli::ssp::run(args),
        Command::Paper(args) => cli::paper::run(args),
        Command::Campaign(args) => cli::campaign::run(args),
        Command::Reference(args) => cli::reference::run(args),
        Command::Plot(args) => cli::plot::run(args),
        Command::Sweep(args) => cli::sweep::run(args),
    };
    let code = match result {
        Ok(()) => 0,
        // The reader of stdout left (`| head`): the shell's status for SIGPIPE, no message.
        Err(err) if err.downcast_ref::<cli::StdoutClosed>().is_some() => 128 + 13,
        Err(err) => {
            // Bounded: a message quoting hostile input must not flood stderr.
            let text = twolink_lti::message::bounded(&one_line(&describe(&err)));
            eprintln!("error: {text}");
            1
        }
    };
    // Everything the command wrote is closed; a process that ran a PythonFMU plant
    // must not run that library's exit-time teardown (see the function).
    twolink_fmi_import::python_runtime::exit(code)
}
