//! The `.fmu` archive: its model description read in memory, its unpacking within a
//! budget of bytes and entries, and the `file:` URI of what it unpacked.

use crate::error::ImportError;
use crate::model_description::ModelDescription;
use std::path::{Path, PathBuf};

/// `file:` URI of a directory, percent-encoding every byte outside RFC 3986's unreserved
/// set and `/` (what fmpy passes as `fmuResourceLocation`: `Path.as_uri()`).
pub fn file_uri(path: &Path) -> String {
    let text = path.to_string_lossy();
    let mut uri = String::from("file://");
    if !text.starts_with('/') {
        uri.push('/');
    }
    for b in text.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            uri.push(b as char);
        } else if b == b'\\' {
            uri.push('/');
        } else {
            uri.push_str(&format!("%{b:02X}"));
        }
    }
    uri
}

pub(crate) type Archive = zip::ZipArchive<std::fs::File>;

/// Largest `modelDescription.xml` read: 64 MiB (a description of 100 000 variables is
/// about 30 MB; the DOM takes a few times the text).
pub const MODEL_DESCRIPTION_MAX_BYTES: u64 = 64 << 20;
/// Most bytes an FMU may unpack to (its binaries and resources): 512 MiB. Unpacked
/// files land in `/dev/shm` first, memory that no process limit covers.
pub const UNPACK_MAX_BYTES: u64 = 512 << 20;
/// Most entries an FMU archive may hold.
pub const UNPACK_MAX_ENTRIES: usize = 100_000;

pub(crate) fn open_archive(path: &Path) -> Result<Archive, ImportError> {
    let display = path.display().to_string();
    let file = twolink_files::open_regular(path).map_err(ImportError::from)?;
    zip::ZipArchive::new(file).map_err(|source| ImportError::Archive {
        path: display,
        source,
    })
}

/// `modelDescription.xml` parsed straight from the open archive (read in memory).
pub(crate) fn description_in(
    archive: &mut Archive,
    display: &str,
) -> Result<ModelDescription, ImportError> {
    let missing = || ImportError::MissingFile {
        fmu: display.to_string(),
        file: "modelDescription.xml".into(),
    };
    let mut entry = match archive.by_name("modelDescription.xml") {
        Ok(entry) if entry.is_file() => entry,
        Ok(_) | Err(zip::result::ZipError::FileNotFound) => return Err(missing()),
        Err(source) => {
            return Err(ImportError::Archive {
                path: display.to_string(),
                source,
            })
        }
    };
    let origin = format!("{display}: modelDescription.xml");
    let size = entry.size();
    let bytes = twolink_files::input::read_limited(&mut entry, MODEL_DESCRIPTION_MAX_BYTES, size)
        .map_err(|source| ImportError::Io {
        path: origin.clone(),
        source,
    })?;
    let xml = String::from_utf8(bytes).map_err(|e| ImportError::ModelDescription {
        origin: origin.clone(),
        message: format!(
            "not UTF-8 (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        ),
    })?;
    ModelDescription::parse(&xml, &format!("{display}: modelDescription.xml"))
}

/// The model description of the FMU archive at `path`, read from the archive alone:
/// nothing is extracted and no binary is loaded (what a caller that only needs the
/// variables, e.g. to wire a pair, should use instead of [`Fmu::load`]).
pub fn read_model_description(path: &Path) -> Result<ModelDescription, ImportError> {
    description_in(&mut open_archive(path)?, &path.display().to_string())
}

/// Where [`Fmu::load`] extracts an archive, in order of preference: `$TMPDIR` when it is
/// set (the user's choice, alone); else, on Linux, `/dev/shm` (memory-backed) before the
/// system's temporary directory.
///
/// Why memory first: on a disk file system the extracted binaries (4 MB for the two
/// FMUs) are real writes, and any later fsync on that file system (the CSV's) waits for
/// them in ext4's ordered mode; on `/dev/shm` extraction is a memory copy and removal
/// frees pages. That halved the wall time of a short `twolink simulate`. A directory
/// where extraction or loading fails (full, `noexec`) is skipped for the next one.
pub fn extraction_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if std::env::var_os("TMPDIR").is_none() && cfg!(target_os = "linux") {
        let shm = PathBuf::from("/dev/shm");
        if shm.is_dir() {
            dirs.push(shm);
        }
    }
    dirs.push(std::env::temp_dir());
    dirs
}

/// Unpack `archive` into `dir` within [`UNPACK_MAX_BYTES`] and [`UNPACK_MAX_ENTRIES`]:
/// the sizes the archive declares are checked before anything is written, and the bytes
/// actually inflated are counted against the same budget (a lying header stops at it).
pub(crate) fn unpack(archive: &mut Archive, dir: &Path, display: &str) -> Result<(), ImportError> {
    unpack_within(archive, dir, display, UNPACK_MAX_BYTES, UNPACK_MAX_ENTRIES)
}

/// [`unpack`] within `max_bytes` and `max_entries`.
fn unpack_within(
    archive: &mut Archive,
    dir: &Path,
    display: &str,
    max_bytes: u64,
    max_entries: usize,
) -> Result<(), ImportError> {
    use std::io::Read;
    let archive_error = |source| ImportError::Archive {
        path: display.to_string(),
        source,
    };
    let budget = |what: String| ImportError::Refused {
        what: format!("FMU {display}: {what}; an FMU is unpacked to memory (/dev/shm) first"),
    };
    if archive.len() > max_entries {
        return Err(budget(format!(
            "{} entries, more than the {max_entries} allowed",
            archive.len()
        )));
    }
    let mut declared: u64 = 0;
    let mut largest = (0, String::new());
    for i in 0..archive.len() {
        let entry = archive.by_index_raw(i).map_err(archive_error)?;
        declared = declared.saturating_add(entry.size());
        if entry.size() > largest.0 {
            largest = (
                entry.size(),
                entry.name().map(|n| n.to_string()).unwrap_or_default(),
            );
        }
    }
    let over = |total: &str| {
        budget(format!(
            "unpacking needs {total} (the largest entry {} is {}), more than the budget of {}",
            largest.1,
            twolink_files::bytes(largest.0),
            twolink_files::bytes(max_bytes)
        ))
    };
    if declared > max_bytes {
        return Err(over(&twolink_files::bytes(declared)));
    }
    let mut written: u64 = 0;
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i).map_err(archive_error)?;
        // Names that would leave the directory (`../x`, absolute) are skipped, as
        // zip's own extraction does.
        let Some(relative) = entry.enclosed_name() else {
            continue;
        };
        let target = dir.join(relative);
        let io = |source| ImportError::Write {
            path: target.display().to_string(),
            source,
        };
        if entry.is_dir() {
            std::fs::create_dir_all(&target).map_err(io)?;
            continue;
        }
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        let mut file = std::fs::File::create(&target).map_err(io)?;
        let left = max_bytes - written;
        let copied = std::io::copy(&mut (&mut entry).take(left + 1), &mut file).map_err(io)?;
        written += copied;
        if copied > left {
            return Err(over(&format!(
                "more than {}",
                twolink_files::bytes(max_bytes)
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uri_is_percent_encoded_like_fmpy() {
        assert_eq!(
            file_uri(Path::new("/tmp/a b/résumé/resources")),
            "file:///tmp/a%20b/r%C3%A9sum%C3%A9/resources"
        );
        assert_eq!(file_uri(Path::new("/x/y_z-1.2~")), "file:///x/y_z-1.2~");
    }

    #[test]
    fn unpacking_stops_at_its_budget_of_bytes_and_entries() {
        use std::io::Write;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.fmu");
        let mut zip = zip::ZipWriter::new(std::fs::File::create(&p).unwrap());
        let deflated = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated);
        zip.start_file("modelDescription.xml", deflated).unwrap();
        zip.write_all(b"<x/>").unwrap();
        zip.start_file("resources/big.bin", deflated).unwrap();
        zip.write_all(&vec![0u8; 64 << 10]).unwrap();
        zip.finish().unwrap();
        let out = dir.path().join("out");
        std::fs::create_dir(&out).unwrap();
        let mut archive = open_archive(&p).unwrap();
        let e = unpack_within(&mut archive, &out, "big.fmu", 16 << 10, 10)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("unpacking needs 64 KiB")
                && e.contains("resources/big.bin is 64 KiB")
                && e.contains("more than the budget of 16 KiB"),
            "{e}"
        );
        let e = unpack_within(&mut archive, &out, "big.fmu", 1 << 20, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("2 entries, more than the 1 allowed"), "{e}");
        unpack_within(&mut archive, &out, "big.fmu", 1 << 20, 10).unwrap();
        assert_eq!(
            std::fs::metadata(out.join("resources/big.bin"))
                .unwrap()
                .len(),
            64 << 10
        );
    }
}
