//! An imported FMU: the archive unpacked to a private directory, its description and
//! its loaded binary (instantiation is the instance's: [`crate::instance`]).

use crate::archive::{description_in, extraction_dirs, file_uri, open_archive, unpack, Archive};
use crate::error::ImportError;
use crate::functions::Functions;
use crate::model_description::{FmiVersion, ModelDescription};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use twolink_fmi_schema::PLATFORM;

pub(crate) struct FmuShared {
    archive: PathBuf,
    pub(crate) description: ModelDescription,
    pub(crate) resource_uri: String,
    /// What instantiation is given: the `file:` URI (FMI 2.0) or the absolute path with
    /// a trailing separator (FMI 3.0 `resourcePath`) of `resources/`.
    pub(crate) resource_location: String,
    pub(crate) functions: Functions,
    /// Built by PythonFMU (see [`crate::python_runtime`]): where its Python modules are
    /// looked up, for its failures' messages.
    pub(crate) python: Option<&'static str>,
    // Last field: the extracted files are removed only after the library is unloaded.
    _dir: twolink_files::TempDir,
}

/// An imported FMU: the archive extracted to a private temporary directory (removed on
/// drop), its model description, and its loaded co-simulation binary.
///
/// Cheap to clone; instances keep the FMU alive.
#[derive(Clone)]
pub struct Fmu {
    pub(crate) shared: Rc<FmuShared>,
}

impl Fmu {
    /// Extract `path` (a `.fmu` archive) and load its co-simulation binary for this
    /// platform (`binaries/<platform>/<modelIdentifier>.<so|dll|dylib>`, the platform
    /// named as the description's FMI version names it: `linux64` for FMI 2.0,
    /// `x86_64-linux` for FMI 3.0), in the first of [`extraction_dirs`] where that
    /// works.
    pub fn load(path: &Path) -> Result<Self, ImportError> {
        Self::load_in(path, &extraction_dirs())
    }

    /// [`Fmu::load`], extracting into a private directory under the first of `parents`
    /// where extraction and loading succeed; the error is the last directory's.
    pub fn load_in(path: &Path, parents: &[PathBuf]) -> Result<Self, ImportError> {
        let display = path.display().to_string();
        let mut archive = open_archive(path)?;
        let description = description_in(&mut archive, &display)?;
        let mut last_error = None;
        for parent in parents {
            match Self::extract_and_bind(path, &mut archive, &description, parent) {
                Ok(fmu) => return Ok(fmu),
                // The archive or the description is at fault, wherever it is extracted.
                Err(e @ (ImportError::MissingFile { .. } | ImportError::PythonRuntime { .. })) => {
                    return Err(e)
                }
                Err(e) => last_error = Some(e),
            }
        }
        Err(last_error.unwrap_or_else(|| ImportError::Io {
            path: display,
            source: std::io::Error::other("no directory to extract the FMU into"),
        }))
    }

    fn extract_and_bind(
        path: &Path,
        archive: &mut Archive,
        description: &ModelDescription,
        parent: &Path,
    ) -> Result<Self, ImportError> {
        let display = path.display().to_string();
        let dir =
            twolink_files::TempDir::new_in(parent, "fmu").map_err(|source| ImportError::Write {
                path: parent.display().to_string(),
                source,
            })?;
        unpack(archive, dir.path(), &display)?;
        let rel = match description.fmi {
            FmiVersion::Fmi2 => PLATFORM.binary_path(&description.model_identifier),
            FmiVersion::Fmi3 => PLATFORM.fmi3_binary_path(&description.model_identifier),
        };
        let lib_path = dir.path().join(&rel);
        if !lib_path.is_file() {
            return Err(ImportError::MissingFile {
                fmu: display,
                file: rel,
            });
        }
        let python = if crate::python_runtime::is_python_fmu(dir.path()) {
            let modules_from = crate::python_runtime::ensure()?;
            crate::python_runtime::mark_loaded();
            Some(modules_from)
        } else {
            None
        };
        let functions = Functions::load(&lib_path, description.fmi)?;
        let resources = dir.path().join("resources");
        let resource_uri = file_uri(&resources);
        let resource_location = match description.fmi {
            FmiVersion::Fmi2 => resource_uri.clone(),
            FmiVersion::Fmi3 => format!("{}{}", resources.display(), std::path::MAIN_SEPARATOR),
        };
        Ok(Fmu {
            shared: Rc::new(FmuShared {
                archive: path.to_path_buf(),
                description: description.clone(),
                resource_uri,
                resource_location,
                functions,
                python,
                _dir: dir,
            }),
        })
    }

    pub fn model_description(&self) -> &ModelDescription {
        &self.shared.description
    }

    /// The archive this FMU was loaded from.
    pub fn archive(&self) -> &Path {
        &self.shared.archive
    }

    /// The `fmuResourceLocation` passed at instantiation (a `file:` URI).
    pub fn resource_uri(&self) -> &str {
        &self.shared.resource_uri
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::archive::read_model_description;

    #[test]
    fn loading_a_non_archive_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("broken.fmu");
        std::fs::write(&p, b"not a zip").unwrap();
        let err = Fmu::load(&p).err().unwrap().to_string();
        assert!(err.contains("broken.fmu") && err.contains("zip"), "{err}");
        let err = Fmu::load(&dir.path().join("missing.fmu"))
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("missing.fmu"), "{err}");
    }

    #[test]
    fn archive_without_binary_names_the_missing_file() {
        use std::io::Write;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("nobin.fmu");
        let mut zip = zip::ZipWriter::new(std::fs::File::create(&p).unwrap());
        zip.start_file(
            "modelDescription.xml",
            zip::write::SimpleFileOptions::default(),
        )
        .unwrap();
        zip.write_all(
            br#"<fmiModelDescription fmiVersion="2.0" modelName="m" guid="g">
                <CoSimulation modelIdentifier="nobin"/><ModelVariables/></fmiModelDescription>"#,
        )
        .unwrap();
        zip.finish().unwrap();
        let err = Fmu::load(&p).err().unwrap().to_string();
        assert!(err.contains(&PLATFORM.binary_path("nobin")), "{err}");
        // The description alone is read from the archive, binary or not.
        let md = read_model_description(&p).unwrap();
        assert_eq!(
            (md.model_identifier.as_str(), md.guid.as_str()),
            ("nobin", "g")
        );
    }

    #[test]
    fn archive_without_model_description_names_it() {
        use std::io::Write;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("nomd.fmu");
        let mut zip = zip::ZipWriter::new(std::fs::File::create(&p).unwrap());
        zip.start_file("resources/x.txt", zip::write::SimpleFileOptions::default())
            .unwrap();
        zip.write_all(b"x").unwrap();
        zip.finish().unwrap();
        for err in [
            read_model_description(&p).err().unwrap().to_string(),
            Fmu::load(&p).err().unwrap().to_string(),
        ] {
            assert!(
                err.contains("nomd.fmu") && err.contains("lacks modelDescription.xml"),
                "{err}"
            );
        }
    }
}
