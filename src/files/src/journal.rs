//! The journal rule: an append-only text file that outlives the run, the resume point of
//! a long command (`twolink sweep` appends one line per finished sample).
//!
//! Unlike an output ([`crate::output`]) a journal is written in place and is *not* a
//! temporary: an error, a signal or `SIGKILL` leaves it as far as it got, so a rerun can
//! skip what is done. Every line goes to the kernel in one `write` on a descriptor opened
//! with `O_APPEND`: a killed process loses at most the line it was writing, and a torn
//! last line (no line end) is cut off when the journal is opened again. The target must
//! be nothing yet or a regular file that is none of the command's declared inputs.
//!
//! The first line is a header the caller chooses (what wrote the journal); a journal
//! whose first line differs is refused, so a rerun never appends to another run's lines.

use crate::FileError;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Largest journal read back on opening: 4 GiB (10 million lines of ~400 bytes).
pub const MAX_JOURNAL_BYTES: u64 = 4 << 30;

/// An open journal: [`Journal::append`] adds complete lines.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: File,
}

fn invalid(message: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidData, message)
}

impl Journal {
    /// Open (or create) the journal at `path` whose first line must be `header`; returns
    /// it with the lines already there after the header (complete lines only: a torn
    /// last line is removed from the file).
    pub fn open(path: &Path, header: &str) -> Result<(Journal, Vec<String>), FileError> {
        let fail = |e| FileError::write(path, e);
        crate::kind::check_kind(path).map_err(fail)?;
        if let Some(input) = crate::declared::input_with_identity(
            std::fs::metadata(path)
                .ok()
                .as_ref()
                .and_then(crate::kind::identity),
            path,
        ) {
            return Err(FileError::OutputIsInput {
                what: path.display().to_string(),
                input,
            });
        }
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)
            .map_err(fail)?;
        let size = file.metadata().map_err(fail)?.len();
        let mut bytes = crate::input::read_limited(&mut file, MAX_JOURNAL_BYTES, size)
            .map_err(|e| FileError::read(path, e))?;
        // A line the last run was writing when it died has no line end: cut it off.
        let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        if complete < bytes.len() {
            file.set_len(complete as u64).map_err(fail)?;
            bytes.truncate(complete);
        }
        file.seek(SeekFrom::End(0)).map_err(fail)?;
        let mut journal = Journal {
            path: path.to_path_buf(),
            file,
        };
        if bytes.is_empty() {
            journal.append(header)?;
            return Ok((journal, Vec::new()));
        }
        let text = String::from_utf8(bytes).map_err(|e| {
            FileError::read(
                path,
                invalid(format!(
                    "not a journal (not UTF-8 at byte {})",
                    e.utf8_error().valid_up_to()
                )),
            )
        })?;
        let mut lines = text.lines();
        let first = lines.next().unwrap_or_default();
        if first != header {
            return Err(FileError::read(
                path,
                invalid(format!(
                    "a journal of another run (its first line is {}, this run's {}): \
                     finish it with the run that wrote it, or remove it",
                    crate::quote(first),
                    crate::quote(header)
                )),
            ));
        }
        Ok((journal, lines.map(str::to_string).collect()))
    }

    /// Append `line` (without its line end, which is added) in one write.
    pub fn append(&mut self, line: &str) -> Result<(), FileError> {
        debug_assert!(!line.contains('\n'), "one line at a time");
        let mut bytes = Vec::with_capacity(line.len() + 1);
        bytes.extend_from_slice(line.as_bytes());
        bytes.push(b'\n');
        self.file
            .write_all(&bytes)
            .map_err(|e| FileError::write(&self.path, e))
    }

    /// The journal's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Remove the journal (its lines are safely elsewhere now).
    pub fn remove(self) -> Result<(), FileError> {
        let Journal { path, file } = self;
        drop(file);
        std::fs::remove_file(&path).map_err(|e| FileError::write(&path, e))
    }
}

/// The lines of the journal at `path` after its `header`, without opening it for
/// writing; `None` when there is no journal.
pub fn read(path: &Path, header: &str) -> Result<Option<Vec<String>>, FileError> {
    if !path.exists() {
        return Ok(None);
    }
    let mut file = crate::input::open_regular(path)?;
    let size = file.metadata().map_err(|e| FileError::read(path, e))?.len();
    let mut bytes = Vec::new();
    (&mut file)
        .take(MAX_JOURNAL_BYTES)
        .read_to_end(&mut bytes)
        .map_err(|e| FileError::read(path, e))?;
    if size > MAX_JOURNAL_BYTES {
        return Err(FileError::read(
            path,
            invalid(format!(
                "{}, more than a journal may hold ({})",
                crate::bytes(size),
                crate::bytes(MAX_JOURNAL_BYTES)
            )),
        ));
    }
    let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    bytes.truncate(complete);
    let text = String::from_utf8_lossy(&bytes);
    let mut lines = text.lines();
    match lines.next() {
        None => Ok(Some(Vec::new())),
        Some(first) if first == header => Ok(Some(lines.map(str::to_string).collect())),
        Some(first) => Err(FileError::read(
            path,
            invalid(format!(
                "a journal of another run (its first line is {}, this run's {})",
                crate::quote(first),
                crate::quote(header)
            )),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_survive_reopening_and_a_torn_line_is_cut() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.journal");
        let (mut j, old) = Journal::open(&path, "# run 1").unwrap();
        assert!(old.is_empty());
        j.append("a,1").unwrap();
        j.append("b,2").unwrap();
        drop(j);
        // A run killed in the middle of a line.
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        f.write_all(b"c,").unwrap();
        drop(f);
        assert_eq!(read(&path, "# run 1").unwrap().unwrap(), ["a,1", "b,2"]);
        let (mut j, old) = Journal::open(&path, "# run 1").unwrap();
        assert_eq!(old, ["a,1", "b,2"]);
        j.append("c,3").unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "# run 1\na,1\nb,2\nc,3\n"
        );
        let e = Journal::open(&path, "# run 2").unwrap_err().to_string();
        assert!(e.contains("a journal of another run"), "{e}");
        assert!(read(&path, "# run 2").is_err());
        j.remove().unwrap();
        assert!(!path.exists());
        assert!(read(&path, "# run 1").unwrap().is_none());
    }

    #[test]
    fn a_journal_is_never_a_directory_a_device_or_an_input() {
        let dir = tempfile::tempdir().unwrap();
        assert!(Journal::open(dir.path(), "#").is_err());
        #[cfg(unix)]
        assert!(Journal::open(Path::new("/dev/null"), "#").is_err());
        // The declarations are process-wide: the input must outlive every test (a
        // removed temporary's inode could be another test's journal next).
        let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml");
        let before = std::fs::read(&input).unwrap();
        crate::declare_input("SPEC", &input).unwrap();
        let e = Journal::open(&input, "#").unwrap_err().to_string();
        assert!(e.contains("refusing to overwrite an input"), "{e}");
        assert_eq!(std::fs::read(&input).unwrap(), before);
    }
}
