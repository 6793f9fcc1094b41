//! How every `twolink` command treats the files it names: one rule each.
//!
//! * **Inputs** ([`input`]): regular files only (a FIFO would block `open` for ever,
//!   `/dev/zero` never ends, a directory is not data), opened without blocking and
//!   checked on the open descriptor, read with a size budget the error states.
//! * **Outputs** ([`output`]): written to a temporary file in the target's directory and
//!   renamed over the target on success, so a failure or a signal never leaves half a
//!   file. A target that is a directory, a device, a FIFO or a socket is refused (the
//!   rename would replace `/dev/null` by a regular file for every process of the
//!   machine), and so is a target that is one of the command's inputs under any name
//!   ([`declared`]: by device and inode, so `./x`, `d/../x`, a hard or symbolic link).
//! * **Journals** ([`journal`]): append-only files that outlive the run (a long
//!   command's resume point), one whole line per `write`, a torn last line cut off on
//!   reopening; never a directory, a device or an input.
//! * **Temporaries** ([`temp`]): every temporary file and directory (output files in
//!   progress, unpacked FMUs) is in one process-wide registry, removed on drop, on a
//!   panic's unwinding and, with [`signals`], on SIGINT, SIGTERM and SIGHUP; unpacked
//!   directories a killed process left (SIGKILL, abort) are swept by the next run.

mod error;
mod kind;

pub mod declared;
pub mod input;
pub mod journal;
pub mod output;
#[cfg(feature = "signals")]
pub mod signals;
pub mod temp;

pub use declared::{declare_input, declare_output, declare_output_dir, protect};
pub use error::FileError;
pub use input::{open_regular, read_bounded, read_to_string_bounded};
pub use journal::Journal;
pub use output::{write_atomic, OutputFile};
pub use temp::TempDir;

/// A number for a message, short, like C's `%g`: six significant digits, trailing
/// zeros dropped, exponent notation outside [1e-4, 1e6) (`0.05`, `1177.2`, `1.5708`,
/// `1e17`, `1e308`, `2.5e-7`) instead of the hundreds of digits `{}` prints for `1e300`.
pub fn short(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    // Round to six significant digits first: the exponent is the rounded value's.
    let rounded: f64 = format!("{x:.5e}").parse().unwrap_or(x);
    let exponent = rounded.abs().log10().floor() as i32;
    if (-4..6).contains(&exponent) {
        let decimals = (5 - exponent).max(0) as usize;
        let fixed = format!("{rounded:.decimals$}");
        if fixed.contains('.') {
            fixed
                .trim_end_matches('0')
                .trim_end_matches('.')
                .to_string()
        } else {
            fixed
        }
    } else {
        let text = format!("{rounded:.5e}");
        let (mantissa, exp) = text.split_once('e').unwrap_or((&text, "0"));
        let mantissa = if mantissa.contains('.') {
            mantissa.trim_end_matches('0').trim_end_matches('.')
        } else {
            mantissa
        };
        format!("{mantissa}e{exp}")
    }
}

/// A value the user gave, quoted for a message: at most 80 characters, control
/// characters escaped.
pub fn quote(text: &str) -> String {
    let mut shown: String = text.chars().take(80).flat_map(char::escape_debug).collect();
    if text.chars().count() > 80 {
        shown.push('…');
    }
    format!("\"{shown}\"")
}

/// `n` bytes in words a user can read: `512 B`, `273 KiB`, `1.5 MiB`, `3.0 GiB`.
pub fn bytes(n: u64) -> String {
    const UNITS: [&str; 4] = ["KiB", "MiB", "GiB", "TiB"];
    if n < 1024 {
        return format!("{n} B");
    }
    let mut value = n as f64 / 1024.0;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    let digits = if value >= 100.0 { 0 } else { 1 };
    let text = format!("{value:.digits$}");
    let text = text.strip_suffix(".0").unwrap_or(&text);
    format!("{text} {}", UNITS[unit])
}

#[cfg(test)]
mod tests {
    #[test]
    fn numbers_are_short() {
        use super::short;
        assert_eq!(short(0.05), "0.05");
        assert_eq!(short(1177.2), "1177.2");
        assert_eq!(short(20.0), "20");
        assert_eq!(short(1e17), "1e17");
        assert_eq!(short(1e308), "1e308");
        assert_eq!(short(-1e300), "-1e300");
        assert_eq!(short(2.5e-7), "2.5e-7");
        assert_eq!(short(0.0), "0");
        assert_eq!(short(f64::NAN), "NaN");
        assert_eq!(short(f64::INFINITY), "inf");
        assert_eq!(short(0.1 + 0.2), "0.3");
        assert_eq!(short(std::f64::consts::FRAC_PI_2), "1.5708");
        assert_eq!(short(-2.3540877074473), "-2.35409");
        assert_eq!(short(22517998136.85248), "2.2518e10");
        assert_eq!(short(999999.7), "1e6");
        assert_eq!(short(123456.0), "123456");
        assert_eq!(short(1e-5), "1e-5");
    }

    #[test]
    fn byte_counts_are_short() {
        assert_eq!(super::bytes(512), "512 B");
        assert_eq!(super::bytes(256 << 20), "256 MiB");
        assert_eq!(super::bytes((256 << 20) / 960), "273 KiB");
        assert_eq!(super::bytes(3 << 29), "1.5 GiB");
        assert_eq!(super::bytes(16 << 20), "16 MiB");
        assert_eq!(super::bytes((64 << 10) + 4), "64 KiB");
    }
}
