use std::path::Path;

/// What went wrong with a file a command names. `what` is the path, or the option and
/// the path (`--signals /dev/zero`), as the message should name it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FileError {
    #[error("cannot read {what}: {source}")]
    Read {
        what: String,
        source: std::io::Error,
    },
    #[error("cannot write {what}: {source}")]
    Write {
        what: String,
        source: std::io::Error,
    },
    #[error("{what} is the input {input}: refusing to overwrite an input")]
    OutputIsInput { what: String, input: String },
    #[error("{what} and {other} are the same file")]
    SameOutput { what: String, other: String },
}

impl FileError {
    pub(crate) fn read(path: &Path, source: std::io::Error) -> Self {
        FileError::Read {
            what: path.display().to_string(),
            source,
        }
    }

    pub(crate) fn write(path: &Path, source: std::io::Error) -> Self {
        FileError::Write {
            what: path.display().to_string(),
            source,
        }
    }

    /// The same error naming the option too (`cannot read --signals S: …`).
    pub fn with_flag(self, flag: &str) -> Self {
        let named = |what: String| {
            if flag.is_empty() || what.starts_with(flag) {
                what
            } else {
                format!("{flag} {what}")
            }
        };
        match self {
            FileError::Read { what, source } => FileError::Read {
                what: named(what),
                source,
            },
            FileError::Write { what, source } => FileError::Write {
                what: named(what),
                source,
            },
            other => other,
        }
    }

    /// The reason alone, without the path (for a caller whose message names it).
    pub fn into_reason(self) -> std::io::Error {
        match self {
            FileError::Read { source, .. } | FileError::Write { source, .. } => source,
            other => {
                let text = other.to_string();
                std::io::Error::new(std::io::ErrorKind::InvalidInput, text)
            }
        }
    }

    /// The underlying I/O error, if any (e.g. to tell "not found" apart).
    pub fn io_kind(&self) -> Option<std::io::ErrorKind> {
        match self {
            FileError::Read { source, .. } | FileError::Write { source, .. } => Some(source.kind()),
            _ => None,
        }
    }
}
