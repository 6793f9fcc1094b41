//! What a path names, in words for messages, and its identity.

use std::fs::{FileType, Metadata};
use std::path::Path;

/// "a FIFO (named pipe)", "a directory", …
pub(crate) fn describe(file_type: FileType) -> &'static str {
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
    } else if file_type.is_file() {
        "a regular file"
    } else {
        "something else"
    }
}

/// The error of a path that is not a regular file; callers add the path.
pub(crate) fn not_regular(file_type: FileType, rule: &str) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!("{}, not a regular file ({rule})", describe(file_type)),
    )
}

/// Identity of an existing file: the same file under another path, a hard link or a
/// symbolic link to it has the same one.
#[cfg(unix)]
pub(crate) fn identity(meta: &Metadata) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    Some((meta.dev(), meta.ino()))
}

#[cfg(not(unix))]
pub(crate) fn identity(_meta: &Metadata) -> Option<(u64, u64)> {
    None // callers compare canonical paths as well
}

/// Check that the rename may replace `target`: nothing there, or a regular file.
pub(crate) fn check_kind(target: &Path) -> std::io::Result<Option<Metadata>> {
    match std::fs::metadata(target) {
        Ok(meta) if !meta.is_file() => Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "{}, not a regular file (an output is written to a temporary file renamed \
                 over its target, which would replace it)",
                describe(meta.file_type())
            ),
        )),
        Ok(meta) => Ok(Some(meta)),
        Err(_) => Ok(None),
    }
}
