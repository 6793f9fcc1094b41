//! The output rule: a temporary file in the target's directory, renamed over the target
//! on success.
//!
//! The target must be nothing yet or a regular file that is none of the command's
//! inputs ([`crate::declared`]); this is checked when the file is created and again just
//! before the rename. The temporary file (`.NAME.twolink-<random>.partial`) is
//! registered ([`crate::temp`]): dropped without [`OutputFile::commit`] (an error, a
//! panic) or at a handled signal it is removed, so no half-written file is ever left,
//! under the target's name or another.

use crate::kind::{check_kind, identity};
use crate::FileError;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Check that `target` may be replaced by the rename: nothing there, or a regular file
/// that is not a declared input.
fn check_target(target: &Path) -> std::io::Result<()> {
    match check_kind(target)? {
        Some(meta) => match crate::declared::input_with_identity(identity(&meta), target) {
            Some(input) => Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("it is the input {input}: refusing to overwrite an input"),
            )),
            None => Ok(()),
        },
        None => Ok(()),
    }
}

/// The directory a temporary file for `target` goes in.
fn directory_of(target: &Path) -> &Path {
    target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// An output file being written: [`Write`] and [`Seek`] (a zip archive needs both) to
/// the temporary file; [`OutputFile::commit`] puts it in place.
pub struct OutputFile {
    target: PathBuf,
    temporary: PathBuf,
    writer: Option<BufWriter<File>>,
    id: u64,
}

impl OutputFile {
    /// Check the target and create the temporary file next to it.
    pub fn create(target: &Path) -> Result<OutputFile, FileError> {
        Self::create_with_suffix(target, ".partial")
    }

    /// [`OutputFile::create`] with the temporary file's name ending in `suffix` (for a
    /// writer that picks its format from the name, e.g. `.png`).
    pub fn create_with_suffix(target: &Path, suffix: &str) -> Result<OutputFile, FileError> {
        check_target(target).map_err(|e| FileError::write(target, e))?;
        Self::create_temporary(target, suffix)
    }

    /// The temporary file alone, the target checked for its kind only (the declarations
    /// probe a directory with it while they hold their own lock).
    pub(crate) fn create_unchecked(target: &Path) -> Result<OutputFile, FileError> {
        check_kind(target).map_err(|e| FileError::write(target, e))?;
        Self::create_temporary(target, ".partial")
    }

    fn create_temporary(target: &Path, suffix: &str) -> Result<OutputFile, FileError> {
        let fail = |e| FileError::write(target, e);
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| {
                fail(std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    "the path names no file",
                ))
            })?;
        let dir = directory_of(target);
        let ((file, temporary), id) = crate::temp::register(false, || {
            let prefix = format!(".{name}.twolink-");
            let mut builder = tempfile::Builder::new();
            builder.prefix(&prefix).suffix(suffix);
            // The mode a plain `File::create` gives (0666 less the umask), not
            // tempfile's private 0600: the output is for others to read too.
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                builder.permissions(std::fs::Permissions::from_mode(0o666));
            }
            let (file, path) = builder.tempfile_in(dir)?.keep().map_err(|e| e.error)?;
            Ok(((file, path.clone()), path))
        })
        .map_err(fail)?;
        Ok(OutputFile {
            target: target.to_path_buf(),
            temporary,
            writer: Some(BufWriter::with_capacity(1 << 16, file)),
            id,
        })
    }

    /// The target's path.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The temporary file's path, for a library that insists on writing a path itself
    /// (it must create or truncate that very file).
    pub fn temporary_path(&self) -> &Path {
        &self.temporary
    }

    fn writer(&mut self) -> std::io::Result<&mut BufWriter<File>> {
        self.writer
            .as_mut()
            .ok_or_else(|| std::io::Error::other("the output was already committed"))
    }

    /// Flush, sync and rename the temporary file over the target (checked again).
    pub fn commit(mut self) -> Result<(), FileError> {
        let fail = |e| FileError::write(&self.target, e);
        let writer = self.writer.take().expect("commit is called once");
        let file = writer.into_inner().map_err(|e| fail(e.into_error()))?;
        file.sync_all().map_err(fail)?;
        drop(file);
        check_target(&self.target).map_err(fail)?;
        let (temporary, target) = (self.temporary.clone(), self.target.clone());
        crate::temp::unregister(self.id, || std::fs::rename(&temporary, &target)).map_err(fail)?;
        self.temporary.clear(); // in place: nothing for Drop to remove
        Ok(())
    }
}

impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.writer()?.write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.writer()?.write_all(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.writer()?.flush()
    }
}

impl Seek for OutputFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.writer()?.seek(pos)
    }
}

impl Drop for OutputFile {
    fn drop(&mut self) {
        if !self.temporary.as_os_str().is_empty() {
            self.writer = None; // close before removing
            let temporary = std::mem::take(&mut self.temporary);
            crate::temp::unregister(self.id, || {
                let _ = std::fs::remove_file(&temporary);
            });
        }
    }
}

/// Write `bytes` to `target` by the rule of this module.
pub fn write_atomic(target: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let mut out = OutputFile::create(target)?;
    out.write_all(bytes)
        .map_err(|e| FileError::write(target, e))?;
    out.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn writes_replace_atomically_and_failures_leave_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.csv");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        #[cfg(unix)]
        {
            // Readable by others, as `File::create` makes it (umask 022 or 002 here).
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&p).unwrap().permissions().mode();
            assert_eq!(mode & 0o644, 0o644, "{mode:o}");
        }
        {
            let mut out = OutputFile::create(&p).unwrap();
            out.write_all(b"half").unwrap();
            assert_eq!(names(dir.path()).len(), 2);
            // dropped without commit: an error or a panic
        }
        assert_eq!(names(dir.path()), ["out.csv"]);
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let e = write_atomic(&dir.path().join("no/such/x"), b"")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("cannot write "), "{e}");
    }

    #[test]
    fn devices_fifos_and_directories_are_never_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let e = write_atomic(dir.path(), b"x").unwrap_err().to_string();
        assert!(e.contains("a directory, not a regular file"), "{e}");
        #[cfg(unix)]
        {
            let e = write_atomic(Path::new("/dev/null"), b"x")
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with("cannot write /dev/null: a character device, not a regular file"),
                "{e}"
            );
            use std::os::unix::fs::FileTypeExt;
            let fifo = dir.path().join("f");
            let made = std::process::Command::new("mkfifo")
                .arg(&fifo)
                .status()
                .unwrap();
            assert!(made.success());
            assert!(write_atomic(&fifo, b"x").is_err());
            assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
        }
    }
}
