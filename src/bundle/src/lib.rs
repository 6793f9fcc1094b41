//! The FMUs the `twolink` tool carries, and the writing of FMU archives.
//!
//! The build script compiles both FMU crates for this program's own platform and this
//! crate embeds the binaries, with the `modelDescription.xml` each binary returns and the
//! arm MPC's default resources. So an installed `twolink` needs no source tree and no
//! Rust toolchain: `twolink package` writes the two archives from these bytes, `package
//! --mpc-model` puts the carried MPC binary under a new model identifier, and the
//! commands that run the default FMUs write them to a temporary directory for the run.

pub mod archive;

use anyhow::Result;
use std::path::{Path, PathBuf};
use twolink_fmi_schema::{Platform, PLATFORM};

/// An FMU binary for one platform.
#[derive(Debug, Clone, Copy)]
pub struct Binary {
    pub platform: Platform,
    pub bytes: &'static [u8],
}

/// An FMU this program carries: all its archive holds but the generated documentation.
#[derive(Debug)]
pub struct CarriedFmu {
    pub model_identifier: &'static str,
    pub binaries: &'static [Binary],
    pub model_description: &'static str,
    /// Its FMI 3.0 `modelDescription.xml` (the same binary exports FMI 3.0 too); empty
    /// for an FMU without FMI 3.0.
    pub model_description_fmi3: &'static str,
    /// Files of `resources/` (name, bytes).
    pub resources: &'static [(&'static str, &'static [u8])],
}

/// The nonlinear two-link arm.
pub static PLANT: CarriedFmu = CarriedFmu {
    model_identifier: "twolink_plant",
    binaries: include!(concat!(env!("OUT_DIR"), "/twolink_plant.binaries.rs")),
    model_description: include_str!(concat!(env!("OUT_DIR"), "/twolink_plant.xml")),
    model_description_fmi3: include_str!(concat!(env!("OUT_DIR"), "/twolink_plant.fmi3.xml")),
    resources: &[],
};

/// The MPC with the arm's identified model and signal table.
pub static MPC: CarriedFmu = CarriedFmu {
    model_identifier: "twolink_mpc",
    binaries: include!(concat!(env!("OUT_DIR"), "/twolink_mpc.binaries.rs")),
    model_description: include_str!(concat!(env!("OUT_DIR"), "/twolink_mpc.xml")),
    model_description_fmi3: include_str!(concat!(env!("OUT_DIR"), "/twolink_mpc.fmi3.xml")),
    resources: &[
        (
            "model.json",
            include_bytes!(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../fmu/mpc/resources/model.json"
            )),
        ),
        (
            "interface.json",
            include_bytes!(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../fmu/mpc/resources/interface.json"
            )),
        ),
    ],
};

/// Every carried FMU, in the order `twolink package` writes them.
pub const CARRIED: [&CarriedFmu; 2] = [&PLANT, &MPC];

impl CarriedFmu {
    /// The carried FMU named by its model identifier or its short name (`plant`, `mpc`).
    pub fn named(name: &str) -> Result<&'static CarriedFmu> {
        CARRIED
            .into_iter()
            .find(|fmu| {
                fmu.model_identifier == name
                    || fmu.model_identifier.strip_prefix("twolink_") == Some(name)
            })
            .ok_or_else(|| anyhow::anyhow!("unknown FMU `{name}` (known: plant, mpc)"))
    }

    /// The archive file name, `<model identifier>.fmu`.
    pub fn file_name(&self) -> String {
        format!("{}.fmu", self.model_identifier)
    }

    /// Write this FMU's archive to `out`.
    pub fn write(&self, out: &Path) -> Result<()> {
        let resources: Vec<(String, Vec<u8>)> = self
            .resources
            .iter()
            .map(|(name, bytes)| (name.to_string(), bytes.to_vec()))
            .collect();
        archive::write_fmu(
            out,
            self.model_identifier,
            self.model_description,
            self.binaries,
            &resources,
        )
    }

    /// Whether the FMU is carried as FMI 3.0 too.
    pub fn has_fmi3(&self) -> bool {
        !self.model_description_fmi3.is_empty()
    }

    /// Write this FMU's FMI 3.0 archive to `out` (same binary, FMI 3.0 layout); an error
    /// for an FMU without FMI 3.0.
    pub fn write_fmi3(&self, out: &Path) -> Result<()> {
        if !self.has_fmi3() {
            anyhow::bail!("`{}` is not carried as FMI 3.0", self.model_identifier);
        }
        let resources: Vec<(String, Vec<u8>)> = self
            .resources
            .iter()
            .map(|(name, bytes)| (name.to_string(), bytes.to_vec()))
            .collect();
        let bytes = archive::fmu3_archive(
            self.model_identifier,
            self.model_description_fmi3,
            self.binaries,
            &resources,
        )?;
        twolink_files::write_atomic(out, &bytes)?;
        Ok(())
    }
}

/// An FMU file for a run: one the user named, or a carried FMU written to a temporary
/// directory that is removed when this value is dropped.
#[derive(Debug)]
pub struct FmuFile {
    path: PathBuf,
    _temporary: Option<twolink_files::TempDir>,
}

impl FmuFile {
    /// The archive's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// How messages name it: the path given, or the carried FMU's identifier.
    pub fn label(&self) -> String {
        match &self._temporary {
            None => self.path.display().to_string(),
            Some(_) => format!(
                "{} (built in)",
                self.path.file_stem().unwrap_or_default().to_string_lossy()
            ),
        }
    }
}

impl std::ops::Deref for FmuFile {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

/// The FMU for a run: `given` (from the option `flag`) if there is one, else the
/// carried `default`.
pub fn fmu_file(default: &CarriedFmu, flag: &str, given: Option<&Path>) -> Result<FmuFile> {
    if let Some(path) = given {
        // The input rule: a FIFO or a directory is named as such, not "no such file".
        twolink_files::input::check_regular(path).map_err(|e| e.with_flag(flag))?;
        return Ok(FmuFile {
            path: path.to_path_buf(),
            _temporary: None,
        });
    }
    // Registered with the temporaries removed on drop and at SIGINT/SIGTERM.
    let dir = twolink_files::TempDir::new_in(&std::env::temp_dir(), "default")?;
    let path = dir.path().join(default.file_name());
    default.write(&path)?;
    Ok(FmuFile {
        path,
        _temporary: Some(dir),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn carries_both_fmus_with_their_own_descriptions() {
        for fmu in CARRIED {
            let md = twolink_fmi_import::ModelDescription::parse(fmu.model_description, "carried")
                .unwrap();
            assert_eq!(md.model_name, fmu.model_identifier);
            // This platform's own binary first; more only with TWOLINK_EXTRA_FMU_BINARIES.
            assert_eq!(fmu.binaries[0].platform.folder, PLATFORM.folder);
            let folders: Vec<&str> = fmu.binaries.iter().map(|b| b.platform.folder).collect();
            let plant: Vec<&str> = PLANT.binaries.iter().map(|b| b.platform.folder).collect();
            assert_eq!(folders, plant, "both FMUs carry the same platforms");
            for (i, binary) in fmu.binaries.iter().enumerate() {
                assert!(!folders[..i].contains(&binary.platform.folder));
                // An ELF/PE/Mach-O shared library, not an empty placeholder.
                assert!(binary.bytes.len() > 100_000, "{}", fmu.model_identifier);
            }
        }
        assert_eq!(
            CarriedFmu::named("plant").unwrap().model_identifier,
            "twolink_plant"
        );
        assert_eq!(
            CarriedFmu::named("twolink_mpc").unwrap().model_identifier,
            "twolink_mpc"
        );
        let e = CarriedFmu::named("valve").unwrap_err().to_string();
        assert_eq!(e, "unknown FMU `valve` (known: plant, mpc)");
    }

    #[test]
    fn a_default_fmu_file_lives_as_long_as_its_value() {
        let file = fmu_file(&PLANT, "--plant", None).unwrap();
        let path = file.path().to_path_buf();
        assert!(path.is_file());
        let archive = zip::ZipArchive::new(std::fs::File::open(&path).unwrap()).unwrap();
        assert!(archive.index_for_name("modelDescription.xml").is_some());
        drop(file);
        assert!(!path.exists());
        let e = fmu_file(&PLANT, "--plant", Some(Path::new("/nowhere.fmu")))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("cannot read --plant /nowhere.fmu: No such file"),
            "{e}"
        );
    }
}
