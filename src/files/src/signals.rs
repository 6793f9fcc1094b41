//! SIGINT, SIGTERM and SIGHUP remove the registered temporaries ([`crate::temp`]) before
//! the process dies of the signal.
//!
//! The signals are delivered to a thread of their own (signal-hook's iterator), where
//! removing files is safe (nothing of that may run inside a signal handler). It says in
//! one line what happened, removes the temporaries with the registry locked for good,
//! then re-raises the signal with its default action, so the parent sees the process
//! killed by it (a shell's exit status 130 for Ctrl-C), as without the handler.

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
use signal_hook::iterator::Signals;

/// Install the handler thread. Only for a program's `main`: never from a library that
/// runs inside someone else's process (an FMU).
pub fn remove_temporaries_on_signal() -> std::io::Result<()> {
    let mut signals = Signals::new([SIGINT, SIGTERM, SIGHUP])?;
    std::thread::Builder::new()
        .name("twolink-signals".into())
        .spawn(move || {
            if let Some(signal) = signals.forever().next() {
                let name = match signal {
                    SIGINT => "SIGINT",
                    SIGTERM => "SIGTERM",
                    _ => "SIGHUP",
                };
                let removed = crate::temp::remove_all();
                eprintln!("error: stopped by {name} ({removed} temporary file(s) removed)");
                let _ = signal_hook::low_level::emulate_default_handler(signal);
                std::process::exit(128 + signal);
            }
        })?;
    Ok(())
}
