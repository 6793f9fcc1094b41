//! Opening input files a user names (`--data`, a model file, `model_path`, a reference
//! CSV) without being hung or flooded by what the name turns out to be.
//!
//! * Only **regular files** are read. A FIFO blocks `open` until some writer appears (for
//!   ever, if none does), `/dev/zero` and `/dev/urandom` never end, a directory is not
//!   data: all are refused by name before they are opened.
//! * Whole-file reads are **bounded** ([`read_to_string_bounded`]): the size is checked
//!   on the open file, and at most `limit + 1` bytes are read whatever the size claimed
//!   (a file that grows while it is read is caught too). A sparse 1 GB file is refused
//!   from its size alone, without reading it.
//!
//! Streaming readers (the identification CSV) open with [`open_regular`] and bound each
//! line themselves.

use std::fs::File;
use std::io::Read;
use std::path::Path;

/// What a path names, in words, for messages ("a FIFO", "a directory", ...).
fn kind(file_type: std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if file_type.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if file_type.is_char_device() {
            return "a character device";
        }
        if file_type.is_block_device() {
            return "a block device";
        }
        if file_type.is_socket() {
            return "a socket";
        }
    }
    if file_type.is_dir() {
        "a directory"
    } else {
        "something else"
    }
}

/// The error texts leave the path out: every caller names it ("cannot read PATH: …").
fn not_regular(file_type: std::fs::FileType) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!(
            "{}, not a regular file (only regular files are read)",
            kind(file_type)
        ),
    )
}

/// Open `path` for reading if it is a regular file (symbolic links are followed).
///
/// The type is checked *before* `open` (opening a FIFO would block) and again on the
/// open file, so a path swapped for something else in between is caught too.
pub fn open_regular(path: &Path) -> std::io::Result<File> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(not_regular(meta.file_type()));
    }
    let file = File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(not_regular(meta.file_type()));
    }
    Ok(file)
}

/// The whole text of the regular file `path`, refused when it is larger than `limit`
/// bytes (or not UTF-8). At most `limit + 1` bytes are ever read.
pub fn read_to_string_bounded(path: &Path, limit: u64) -> std::io::Result<String> {
    let file = open_regular(path)?;
    let too_large = |size: String| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{size} bytes, more than the limit of {limit} bytes"),
        )
    };
    let size = file.metadata()?.len();
    if size > limit {
        return Err(too_large(size.to_string()));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(size).unwrap_or(0));
    file.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_large(format!("more than {limit}")));
    }
    String::from_utf8(bytes).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

/// Check that an output may be written to `path` by the atomic "temporary file, then
/// rename over it" every writer here uses: nothing there yet, or a regular file. A
/// rename over `/dev/null` or a FIFO would replace the device node by a regular file
/// (as root, for every other process on the machine).
pub fn check_replaceable(path: &Path) -> std::io::Result<()> {
    match std::fs::metadata(path) {
        Ok(meta) if !meta.is_file() => Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "{}, not a regular file: outputs are written to a temporary file renamed \
                 over the target, which would replace it",
                kind(meta.file_type())
            ),
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regular_files_are_read_and_others_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        std::fs::write(&p, "hello").unwrap();
        assert_eq!(read_to_string_bounded(&p, 5).unwrap(), "hello");
        let e = read_to_string_bounded(&p, 4).unwrap_err().to_string();
        assert!(e.contains("5 bytes, more than the limit of 4"), "{e}");
        let e = open_regular(dir.path()).unwrap_err().to_string();
        assert!(e.contains("a directory, not a regular file"), "{e}");
        #[cfg(unix)]
        {
            let e = open_regular(Path::new("/dev/zero"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("character device"), "{e}");
        }
        assert!(check_replaceable(&p).is_ok());
        assert!(check_replaceable(&dir.path().join("new")).is_ok());
        #[cfg(unix)]
        {
            let e = check_replaceable(Path::new("/dev/null"))
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with("a character device, not a regular file"),
                "{e}"
            );
        }
        std::fs::write(&p, [b'a', 0xff, b'b']).unwrap();
        let e = read_to_string_bounded(&p, 10).unwrap_err().to_string();
        assert!(e.contains("not UTF-8") && e.contains("offset 1"), "{e}");
    }
}
