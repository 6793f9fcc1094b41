//! The files a command names, declared before it does any work: its inputs must be
//! regular files, its outputs must be none of its inputs (under any name: compared by
//! device and inode), none of each other, and replaceable ([`crate::output`]).
//!
//! The declarations are process-wide: every [`crate::OutputFile`] refuses a target that
//! is a declared input, including the files a command writes inside an output directory
//! (`twolink paper --out DIR`) or that a library decides to write.

use crate::kind::identity;
use crate::FileError;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

/// One declared file: what the messages call it (`--plant p.fmu`), its path and its
/// identity (when it exists).
#[derive(Debug, Clone)]
struct Named {
    label: String,
    canonical: Option<PathBuf>,
    identity: Option<(u64, u64)>,
}

impl Named {
    fn new(flag: &str, path: &Path) -> Named {
        let meta = std::fs::metadata(path).ok();
        Named {
            label: label(flag, path),
            canonical: location(path),
            identity: meta.as_ref().and_then(identity),
        }
    }

    fn same_file(&self, other: &Named) -> bool {
        (self.identity.is_some() && self.identity == other.identity)
            || (self.canonical.is_some() && self.canonical == other.canonical)
    }
}

/// The canonical path of `path`, or of its directory joined with its name when nothing
/// is there yet (two outputs `m.json` and `./m.json` are one file to be).
fn location(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = std::fs::canonicalize(path) {
        return Some(p);
    }
    let name = path.file_name()?;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::canonicalize(dir).ok().map(|d| d.join(name))
}

fn label(flag: &str, path: &Path) -> String {
    if flag.is_empty() {
        path.display().to_string()
    } else {
        format!("{flag} {}", path.display())
    }
}

/// The declarations of one command (the process-wide one is [`declare_input`] & co.).
#[derive(Debug, Default)]
pub struct Declared {
    inputs: Vec<Named>,
    outputs: Vec<Named>,
}

impl Declared {
    /// An input the command reads: it must be a regular file.
    pub fn input(&mut self, flag: &str, path: &Path) -> Result<(), FileError> {
        crate::input::check_regular(path).map_err(|e| e.with_flag(flag))?;
        self.inputs.push(Named::new(flag, path));
        Ok(())
    }

    /// A file that must not be overwritten if it exists, whatever it is (a value that
    /// may name a file, such as `--set mpc.reference_file=…`).
    pub fn protect(&mut self, flag: &str, path: &Path) {
        if path.exists() {
            self.inputs.push(Named::new(flag, path));
        }
    }

    /// An output file: replaceable, none of the inputs, none of the other outputs; its
    /// directory must exist.
    pub fn output(&mut self, flag: &str, path: &Path) -> Result<(), FileError> {
        let named = Named::new(flag, path);
        self.check_not_input(&named)?;
        // (The identity with the inputs is checked above, on `self`.)
        crate::kind::check_kind(path).map_err(|e| FileError::write(path, e).with_flag(flag))?;
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        if !dir.is_dir() {
            let e = std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("the directory {} does not exist", dir.display()),
            );
            return Err(FileError::write(path, e).with_flag(flag));
        }
        self.check_distinct(&named)?;
        // Writable? A temporary file created and removed says so now, before any work
        // (a read-only directory would otherwise fail only when the result is ready).
        drop(crate::OutputFile::create_unchecked(path).map_err(|e| e.with_flag(flag))?);
        self.outputs.push(named);
        Ok(())
    }

    /// A directory the command writes files into: not an input, not something other
    /// than a directory; created now if missing, and probed for writing.
    pub fn output_dir(&mut self, flag: &str, path: &Path) -> Result<(), FileError> {
        let named = Named::new(flag, path);
        self.check_not_input(&named)?;
        if let Some(kind) = crate::input::kind_of(path).filter(|k| *k != "a directory") {
            let e = std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("{kind}, not a directory"),
            );
            return Err(FileError::write(path, e).with_flag(flag));
        }
        self.check_distinct(&named)?;
        std::fs::create_dir_all(path).map_err(|e| FileError::write(path, e).with_flag(flag))?;
        drop(
            crate::OutputFile::create_unchecked(&path.join("write-probe"))
                .map_err(|e| e.with_flag(flag))?,
        );
        self.outputs.push(Named::new(flag, path));
        Ok(())
    }

    fn check_not_input(&self, named: &Named) -> Result<(), FileError> {
        match self.inputs.iter().find(|i| i.same_file(named)) {
            Some(input) => Err(FileError::OutputIsInput {
                what: named.label.clone(),
                input: input.label.clone(),
            }),
            None => Ok(()),
        }
    }

    fn check_distinct(&self, named: &Named) -> Result<(), FileError> {
        let same = self.outputs.iter().find(|o| o.same_file(named));
        match same {
            Some(other) => Err(FileError::SameOutput {
                what: named.label.clone(),
                other: other.label.clone(),
            }),
            None => Ok(()),
        }
    }

    /// The declared input that `path` (of identity `id`) is, if any.
    fn input_for(&self, id: Option<(u64, u64)>, path: &Path) -> Option<String> {
        let probe = Named {
            label: String::new(),
            canonical: location(path),
            identity: id,
        };
        self.inputs
            .iter()
            .find(|i| i.same_file(&probe))
            .map(|i| i.label.clone())
    }
}

static DECLARED: Mutex<Option<Declared>> = Mutex::new(None);

fn declared() -> MutexGuard<'static, Option<Declared>> {
    DECLARED.lock().unwrap_or_else(|e| e.into_inner())
}

fn with<T>(f: impl FnOnce(&mut Declared) -> T) -> T {
    f(declared().get_or_insert_with(Declared::default))
}

/// Declare an input of this process's command ([`Declared::input`]).
pub fn declare_input(flag: &str, path: &Path) -> Result<(), FileError> {
    with(|d| d.input(flag, path))
}

/// Declare a file that must not be overwritten ([`Declared::protect`]).
pub fn protect(flag: &str, path: &Path) {
    with(|d| d.protect(flag, path))
}

/// Declare an output file ([`Declared::output`]).
pub fn declare_output(flag: &str, path: &Path) -> Result<(), FileError> {
    with(|d| d.output(flag, path))
}

/// Declare an output directory ([`Declared::output_dir`]).
pub fn declare_output_dir(flag: &str, path: &Path) -> Result<(), FileError> {
    with(|d| d.output_dir(flag, path))
}

/// The declared input `path` is, for the output rule's last check.
pub(crate) fn input_with_identity(id: Option<(u64, u64)>, path: &Path) -> Option<String> {
    declared().as_ref().and_then(|d| d.input_for(id, path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_may_be_no_input_under_any_name() {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data.csv");
        std::fs::write(&data, "x").unwrap();
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        std::fs::hard_link(&data, dir.path().join("hard.csv")).unwrap();
        #[cfg(unix)]
        std::os::unix::fs::symlink("data.csv", dir.path().join("sym.csv")).unwrap();
        let mut d = Declared::default();
        d.input("--data", &data).unwrap();
        for name in ["data.csv", "sub/../data.csv", "hard.csv", "sym.csv"] {
            let e = d
                .output("--out", &dir.path().join(name))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("is the input --data") && e.contains("refusing to overwrite"),
                "{e}"
            );
        }
        d.output("--out", &dir.path().join("m.json")).unwrap();
        let e = d
            .output("--report", &dir.path().join("m.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("are the same file"), "{e}");
        let e = d
            .output("--out", &dir.path().join("nodir/x.csv"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not exist"), "{e}");
        let e = d.input("--plant", dir.path()).unwrap_err().to_string();
        assert!(
            e.starts_with("cannot read --plant ") && e.contains("a directory"),
            "{e}"
        );
        let e = d
            .input("--plant", &dir.path().join("none.fmu"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("No such file"), "{e}");
        assert!(d.output_dir("--out", &data).is_err());
        d.output_dir("--out", &dir.path().join("new")).unwrap();
    }
}
