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
//! * **Temporaries** ([`temp`]): every temporary file and directory (output files in
//!   progress, unpacked FMUs) is in one process-wide registry, removed on drop, on a
//!   panic's unwinding and, with [`signals`], on SIGINT, SIGTERM and SIGHUP; unpacked
//!   directories a killed process left (SIGKILL, abort) are swept by the next run.

mod error;
mod kind;

pub mod declared;
pub mod input;
pub mod output;
#[cfg(feature = "signals")]
pub mod signals;
pub mod temp;

pub use declared::{declare_input, declare_output, declare_output_dir, protect};
pub use error::FileError;
pub use input::{open_regular, read_bounded, read_to_string_bounded};
pub use output::{write_atomic, OutputFile};
pub use temp::TempDir;

/// A number for a message, short: the shortest digits that read back to `x` when they
/// are few (`0.05`, `1177.2`, `20`), else exponent notation (`1e17`, `1e308`, `2.5e-7`)
/// instead of the hundreds of digits `{}` prints for `1e300`.
pub fn short(x: f64) -> String {
    let plain = format!("{x}");
    let a = x.abs();
    if x == 0.0 || !x.is_finite() || ((1e-4..1e15).contains(&a) && plain.len() <= 20) {
        plain
    } else {
        format!("{x:e}")
    }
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
    if value >= 100.0 || value.fract() == 0.0 {
        format!("{value:.0} {}", UNITS[unit])
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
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
        assert_eq!(short(0.1 + 0.2), "0.30000000000000004");
    }

    #[test]
    fn byte_counts_are_short() {
        assert_eq!(super::bytes(512), "512 B");
        assert_eq!(super::bytes(256 << 20), "256 MiB");
        assert_eq!(super::bytes((256 << 20) / 960), "273 KiB");
        assert_eq!(super::bytes(3 << 29), "1.5 GiB");
        assert_eq!(super::bytes(16 << 20), "16 MiB");
    }
}
