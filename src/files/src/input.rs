//! The input rule: only regular files are read, opened without blocking, read with a
//! budget.
//!
//! The type is checked on the path before `open` (opening a device can have effects)
//! and again on the open descriptor, which is opened with `O_NONBLOCK`: a FIFO put in
//! place between the two checks opens at once instead of waiting for a writer, and is
//! then refused. (`O_NONBLOCK` has no effect on reads of a regular file.) Symbolic links
//! are followed. No command reads standard input.

use crate::kind::{describe, not_regular};
use crate::FileError;
use std::fs::File;
use std::io::Read;
use std::path::Path;

const RULE: &str = "only regular files are read";

/// Open `path` for reading if it is a regular file.
pub fn open_regular(path: &Path) -> Result<File, FileError> {
    open(path).map_err(|e| FileError::read(path, e))
}

fn open(path: &Path) -> std::io::Result<File> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(not_regular(meta.file_type(), RULE));
    }
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NONBLOCK);
    }
    let file = options.open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(not_regular(meta.file_type(), RULE));
    }
    Ok(file)
}

/// Check, without opening it, that `path` is a regular file (for an input a library
/// opens later, so that the command fails before any work with the reason).
pub fn check_regular(path: &Path) -> Result<(), FileError> {
    match std::fs::metadata(path) {
        Ok(meta) if meta.is_file() => Ok(()),
        Ok(meta) => Err(FileError::read(path, not_regular(meta.file_type(), RULE))),
        Err(e) => Err(FileError::read(path, e)),
    }
}

fn too_large(size: &str, limit: u64) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidData,
        format!(
            "{size}, more than the limit of {} for this file",
            crate::bytes(limit)
        ),
    )
}

/// Read at most `limit` bytes from `reader` (an entry of an archive, a file): an error
/// naming the limit when there are more. At most `limit + 1` bytes are read.
pub fn read_limited(reader: impl Read, limit: u64, size_hint: u64) -> std::io::Result<Vec<u8>> {
    if size_hint > limit {
        return Err(too_large(&crate::bytes(size_hint), limit));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(size_hint).unwrap_or(0));
    reader
        .take(limit.saturating_add(1))
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_large(
            &format!("more than {}", crate::bytes(limit)),
            limit,
        ));
    }
    Ok(bytes)
}

/// The bytes of the regular file `path`, refused when it holds more than `limit` bytes
/// (from its size, without reading it; a file that grows while it is read is caught
/// too).
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>, FileError> {
    let file = open_regular(path)?;
    let size = file.metadata().map_err(|e| FileError::read(path, e))?.len();
    read_limited(file, limit, size).map_err(|e| FileError::read(path, e))
}

/// [`read_bounded`] as UTF-8 text.
pub fn read_to_string_bounded(path: &Path, limit: u64) -> Result<String, FileError> {
    let bytes = read_bounded(path, limit)?;
    String::from_utf8(bytes).map_err(|e| {
        FileError::read(
            path,
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "not UTF-8 text (invalid byte at offset {})",
                    e.utf8_error().valid_up_to()
                ),
            ),
        )
    })
}

/// What `path` is, in words ("a FIFO (named pipe)"), or `None` if nothing is there.
pub fn kind_of(path: &Path) -> Option<&'static str> {
    std::fs::metadata(path)
        .ok()
        .map(|m| describe(m.file_type()))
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
        assert!(e.contains("5 B, more than the limit of 4 B"), "{e}");
        let e = open_regular(dir.path()).unwrap_err().to_string();
        assert!(e.contains("a directory, not a regular file"), "{e}");
        #[cfg(unix)]
        {
            let e = read_bounded(Path::new("/dev/zero"), 10)
                .unwrap_err()
                .to_string();
            assert_eq!(
                e,
                "cannot read /dev/zero: a character device, not a regular file (only \
                 regular files are read)"
            );
            let fifo = dir.path().join("f");
            let made = std::process::Command::new("mkfifo")
                .arg(&fifo)
                .status()
                .unwrap();
            assert!(made.success());
            let e = read_bounded(&fifo, 10).unwrap_err().to_string();
            assert!(e.contains("a FIFO (named pipe), not a regular file"), "{e}");
            assert!(check_regular(&fifo).is_err());
        }
        std::fs::write(&p, [b'a', 0xff, b'b']).unwrap();
        let e = read_to_string_bounded(&p, 10).unwrap_err().to_string();
        assert!(e.contains("not UTF-8") && e.contains("offset 1"), "{e}");
        // A sparse gigabyte is refused from its size.
        let big = dir.path().join("big");
        std::fs::File::create(&big)
            .unwrap()
            .set_len(1 << 30)
            .unwrap();
        let e = read_bounded(&big, 1 << 20).unwrap_err().to_string();
        assert!(e.contains("1 GiB, more than the limit of 1 MiB"), "{e}");
    }
}
