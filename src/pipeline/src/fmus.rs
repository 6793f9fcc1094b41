//! Where the FMU archives come from, and the per-model copies of the MPC FMU.
//!
//! The `twolink` binary does not build anything at run time. An FMU is taken from, in
//! this order:
//! 1. the path given on the command line (`--plant`, `--mpc`);
//! 2. the directory in the environment variable [`FMU_DIR_ENV`] (`TWOLINK_FMU_DIR`);
//! 3. `<dir>/fmu` when the running binary is `<dir>/release/twolink` or
//!    `<dir>/debug/twolink`, i.e. a cargo target directory, where `twolink package`
//!    writes `target/fmu/*.fmu` (`cargo run` and `./target/release/twolink` in the
//!    source tree).
//!
//! A path that is given (1, 2) and holds no FMU is an error, not a reason to look
//! further; when nothing is found the error says what to run.

use anyhow::{bail, Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Environment variable naming a directory with `twolink_plant.fmu` and `twolink_mpc.fmu`.
pub const FMU_DIR_ENV: &str = "TWOLINK_FMU_DIR";
/// Model identifiers of the two FMUs (archive `<id>.fmu`).
pub const PLANT: &str = "twolink_plant";
pub const MPC: &str = "twolink_mpc";

/// The FMU `<model_identifier>.fmu`: `explicit` if given, else as the module says.
pub fn locate(model_identifier: &str, flag: &str, explicit: Option<&Path>) -> Result<PathBuf> {
    locate_in(
        model_identifier,
        flag,
        explicit,
        std::env::var_os(FMU_DIR_ENV).map(PathBuf::from),
        std::env::current_exe().ok(),
    )
}

/// [`locate`] with the environment given (for tests).
pub fn locate_in(
    model_identifier: &str,
    flag: &str,
    explicit: Option<&Path>,
    env_dir: Option<PathBuf>,
    exe: Option<PathBuf>,
) -> Result<PathBuf> {
    let file = format!("{model_identifier}.fmu");
    if let Some(p) = explicit {
        // The input rule: a FIFO or a directory is named as such, not "no such file".
        twolink_files::input::check_regular(p).map_err(|e| e.with_flag(flag))?;
        return Ok(p.to_path_buf());
    }
    let build_it = "build the FMUs in the source tree with `cargo run --release -- package` \
                    (writes target/fmu/)";
    if let Some(dir) = env_dir.filter(|d| !d.as_os_str().is_empty()) {
        let p = dir.join(&file);
        if !p.is_file() {
            bail!(
                "{FMU_DIR_ENV}={} holds no {file}: {build_it} and point {FMU_DIR_ENV} at that \
                 directory, or pass {flag} PATH",
                dir.display()
            );
        }
        return Ok(p);
    }
    let target_fmu_dir = exe.as_deref().and_then(cargo_target_fmu_dir);
    if let Some(p) = target_fmu_dir.as_ref().map(|d| d.join(&file)) {
        if p.is_file() {
            return Ok(p);
        }
    }
    let looked = match &target_fmu_dir {
        Some(d) => format!(
            "{flag} not given, {FMU_DIR_ENV} not set, and {} has no {file}",
            d.display()
        ),
        None => format!(
            "{flag} not given, {FMU_DIR_ENV} not set, and this twolink ({}) is not in a cargo \
             target directory",
            exe.as_deref()
                .map_or("location unknown".into(), |e| e.display().to_string())
        ),
    };
    bail!(
        "{file} not found ({looked}). To fix: {build_it}, then pass {flag} PATH, or set \
         {FMU_DIR_ENV} to the directory that holds twolink_plant.fmu and twolink_mpc.fmu"
    )
}

/// `<dir>/fmu` for a binary at `<dir>/release/<exe>` or `<dir>/debug/<exe>`.
fn cargo_target_fmu_dir(exe: &Path) -> Option<PathBuf> {
    let profile_dir = exe.parent()?;
    let profile = profile_dir.file_name()?.to_str()?;
    if profile != "release" && profile != "debug" {
        return None;
    }
    Some(profile_dir.parent()?.join("fmu"))
}

/// A copy of `fmu` with `resources/<name>` replaced (or added); used to ship one MPC
/// FMU per identified model.
pub fn with_resource(fmu: &Path, out: &Path, name: &str, bytes: &[u8]) -> Result<()> {
    let file = twolink_files::open_regular(fmu)?;
    let mut archive =
        zip::ZipArchive::new(file).with_context(|| format!("{} is not a zip", fmu.display()))?;
    let replaced = format!("resources/{name}");
    let mut entries = Vec::new();
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i)?;
        let entry_name = entry.name()?.to_string();
        if entry.is_dir() || entry_name == replaced {
            continue;
        }
        let mut data = Vec::new();
        std::io::copy(&mut entry, &mut data)?;
        entries.push((entry_name, data));
    }
    entries.push((replaced, bytes.to_vec()));
    write_zip(out, &entries)
}

/// Write a zip archive of `entries` (name, bytes) to `out` by the output rule of
/// `twolink_files` (a temporary file renamed on success: a failure never leaves a
/// partial archive). Entries under `binaries/` are stored, the others deflated.
pub fn write_zip(out: &Path, entries: &[(String, Vec<u8>)]) -> Result<()> {
    let mut file = twolink_files::OutputFile::create(out)?;
    {
        let mut zip = zip::ZipWriter::new(&mut file);
        // A fixed timestamp keeps archives byte-identical across rebuilds of the same code.
        let deflated = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .last_modified_time(zip::DateTime::default());
        // Binaries are stored uncompressed: an importer extracts them at every load, and
        // inflating the MPC's 3 MB library was half of a short `twolink simulate`; a copy
        // costs almost nothing. (Stored is zip method 0, which every FMI importer reads.)
        let stored = deflated.compression_method(zip::CompressionMethod::Stored);
        for (name, data) in entries {
            let options = if name.starts_with("binaries/") {
                stored
            } else {
                deflated
            };
            zip.start_file(name.as_str(), options)?;
            zip.write_all(data)?;
        }
        zip.finish()
            .with_context(|| format!("cannot write {}", out.display()))?;
    }
    file.commit()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookup_order_and_messages() {
        let dir = tempfile::tempdir().unwrap();
        let fmu_dir = dir.path().join("target/fmu");
        std::fs::create_dir_all(&fmu_dir).unwrap();
        std::fs::create_dir_all(dir.path().join("target/release")).unwrap();
        std::fs::write(fmu_dir.join("twolink_plant.fmu"), b"zip").unwrap();
        let exe = dir.path().join("target/release/twolink");
        let found = |explicit: Option<&Path>, env: Option<PathBuf>, exe: &Path| {
            locate_in(PLANT, "--plant", explicit, env, Some(exe.to_path_buf()))
        };
        // Next to the binary in a cargo target directory.
        assert_eq!(
            found(None, None, &exe).unwrap(),
            fmu_dir.join("twolink_plant.fmu")
        );
        // The environment wins over the target directory, and a wrong one is an error.
        let e = found(None, Some(dir.path().into()), &exe)
            .unwrap_err()
            .to_string();
        assert!(e.contains("TWOLINK_FMU_DIR=") && e.contains("holds no twolink_plant.fmu"));
        assert_eq!(
            found(None, Some(fmu_dir.clone()), Path::new("/usr/bin/twolink")).unwrap(),
            fmu_dir.join("twolink_plant.fmu")
        );
        // An explicit path wins, and must exist.
        let e = found(Some(Path::new("/nowhere.fmu")), None, &exe)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("cannot read --plant /nowhere.fmu: No such file"),
            "{e}"
        );
        // Installed outside a target directory, nothing set: says what to do.
        let e = found(None, None, Path::new("/usr/local/bin/twolink"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("twolink_plant.fmu not found"), "{e}");
        assert!(e.contains("cargo run --release -- package"), "{e}");
        assert!(e.contains("TWOLINK_FMU_DIR"), "{e}");
        // In a target directory without FMUs: names the directory it looked in.
        let e = locate_in(MPC, "--mpc", None, None, Some(exe))
            .unwrap_err()
            .to_string();
        assert!(e.contains(&fmu_dir.display().to_string()), "{e}");
    }
}
