//! An imported FMU: the archive unpacked to a private directory, its description and
//! its loaded binary; instantiation with the collecting logger.

use crate::archive::{description_in, extraction_dirs, file_uri, open_archive, unpack, Archive};
use crate::callbacks::{
    sink_text, twolink_fmi_import_calloc, twolink_fmi_import_free, twolink_fmi_import_logger,
    LogSink,
};
use crate::error::ImportError;
use crate::functions::Functions;
use crate::instance::Instance;
use crate::model_description::ModelDescription;
use fmi_sys::fmi2 as sys;
use std::ffi::{c_void, CString};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use twolink_fmi_schema::PLATFORM;

pub(crate) struct FmuShared {
    archive: PathBuf,
    pub(crate) description: ModelDescription,
    resource_uri: String,
    pub(crate) functions: Functions,
    /// Built by PythonFMU (see [`crate::python_runtime`]): where its Python modules are
    /// looked up, for its failures' messages.
    python: Option<&'static str>,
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
    /// platform (`binaries/<platform>/<modelIdentifier>.<so|dll|dylib>`), in the first
    /// of [`extraction_dirs`] where that works.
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
        let rel = PLATFORM.binary_path(&description.model_identifier);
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
        let functions = Functions::load(&lib_path)?;
        let resource_uri = file_uri(&dir.path().join("resources"));
        Ok(Fmu {
            shared: Rc::new(FmuShared {
                archive: path.to_path_buf(),
                description: description.clone(),
                resource_uri,
                functions,
                python,
                _dir: dir,
            }),
        })
    }

    pub fn model_description(&self) -> &ModelDescription {
        &self.shared.description
    }

    /// Instantiate the FMU as `name` and initialise it at its defaults (nothing set,
    /// start time 0), then free it: the first thing any master does. The error carries
    /// the FMU's log (a controller that cannot be designed at its defaults says why).
    pub fn initialise_at_defaults(&self, name: &str) -> Result<(), ImportError> {
        let mut instance = self.instantiate(name, true)?;
        instance.enter_initialization(0.0, None, None)?;
        instance.exit_initialization()
    }

    /// The archive this FMU was loaded from.
    pub fn archive(&self) -> &Path {
        &self.shared.archive
    }

    /// The `fmuResourceLocation` passed at instantiation (a `file:` URI).
    pub fn resource_uri(&self) -> &str {
        &self.shared.resource_uri
    }

    /// `fmi2Instantiate` as co-simulation, with a logger that collects every message
    /// into the instance (see [`Instance::log`]). `logging_on` is passed through.
    pub fn instantiate(&self, name: &str, logging_on: bool) -> Result<Instance, ImportError> {
        let sink = Box::new(LogSink::default());
        let callbacks = Box::new(sys::fmi2CallbackFunctions {
            logger: Some(twolink_fmi_import_logger),
            allocateMemory: Some(twolink_fmi_import_calloc),
            freeMemory: Some(twolink_fmi_import_free),
            stepFinished: None,
            componentEnvironment: &*sink as *const LogSink as *mut c_void,
        });
        let nul = |what: &str| ImportError::NulInString {
            instance: name.to_string(),
            name: what.to_string(),
        };
        let c_name = CString::new(name).map_err(|_| nul("instanceName"))?;
        let c_guid =
            CString::new(self.shared.description.guid.as_str()).map_err(|_| nul("guid"))?;
        let c_res =
            CString::new(self.shared.resource_uri.as_str()).map_err(|_| nul("resources"))?;
        // SAFETY: all strings are NUL-terminated and live across the call; the callback
        // struct and the sink are boxed and owned by the returned Instance.
        let component = unsafe {
            (self.shared.functions.instantiate)(
                c_name.as_ptr(),
                sys::fmi2Type_fmi2CoSimulation,
                c_guid.as_ptr(),
                c_res.as_ptr(),
                &*callbacks,
                0,
                i32::from(logging_on),
            )
        };
        if component.is_null() {
            let mut log = sink_text(&sink);
            if let Some(modules_from) = self.shared.python {
                log.push('\n');
                log.push_str(&crate::python_runtime::missing_module_hint(modules_from));
            }
            return Err(ImportError::Instantiate {
                instance: name.to_string(),
                log,
            });
        }
        Ok(Instance::instantiated(
            name,
            self.clone(),
            component,
            callbacks,
            sink,
        ))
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
