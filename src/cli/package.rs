//! `twolink package`: write the FMUs this tool carries, or an MPC FMU for any identified
//! model.
//!
//! Nothing is built here: the FMU binaries and their `modelDescription.xml` are part of
//! the `twolink` executable (`twolink-bundle`), so an installed tool packages with no
//! source tree and no Rust toolchain. An FMU carried as FMI 3.0 too (its binary exports
//! both versions) is also written as FMI 3.0 under the same name in `fmi3/`.
//!
//! `--mpc-model MODEL.json --out-fmu C.fmu` writes one MPC FMU for any identified model:
//! the carried MPC binary under a new model identifier, the model and its signal table
//! as `resources/model.json` and `resources/interface.json`, and the
//! `modelDescription.xml` generated from [`twolink_mpc_interface::table`] — the function
//! the binary calls on those resources at `fmi2Instantiate`, so the GUID ties them. The
//! same FMU as FMI 3.0 (its description from the same table) goes to `fmi3/` beside
//! the archive, under the same name.

use crate::cli::say;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use twolink_bundle::archive::{fmu3_archive, fmu_archive};
use twolink_bundle::{CarriedFmu, MPC};
use twolink_mpc_interface::{
    sanitise_identifier, InterfaceFile, INTERFACE_RESOURCE, MODEL_RESOURCE,
};

#[derive(clap::Args)]
pub struct Args {
    /// Which FMUs to write (model identifiers or short names: plant, mpc)
    #[arg(long, value_delimiter = ',', default_value = "plant,mpc")]
    pub fmu: Vec<String>,
    /// Output directory for the .fmu archives (FMI 3.0 ones in its `fmi3/`) [default:
    /// <target>/fmu when this twolink is <target>/release/twolink (a cargo build), else
    /// the current directory]
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// Write an MPC FMU for this model file (written by `twolink identify`) instead of
    /// the project's FMUs; its variables follow the model's signal names
    #[arg(long, requires = "out_fmu")]
    pub mpc_model: Option<PathBuf>,
    /// With --mpc-model: the archive to write
    #[arg(long, requires = "mpc_model")]
    pub out_fmu: Option<PathBuf>,
    /// With --mpc-model: the FMU's model identifier [default: mpc_ + the model file's
    /// stem, made a C identifier]
    #[arg(long, requires = "mpc_model")]
    pub model_identifier: Option<String>,
    /// With --mpc-model: a signal table (JSON: units, descriptions, start values and
    /// default bounds per signal; see docs/own-fmu.md)
    #[arg(long, requires = "mpc_model")]
    pub signals: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    if let (Some(model), Some(out)) = (&args.mpc_model, &args.out_fmu) {
        return package_mpc_for_model(
            model,
            out,
            args.model_identifier.as_deref(),
            args.signals.as_deref(),
        );
    }
    let selected: Vec<&CarriedFmu> = args
        .fmu
        .iter()
        .map(|name| CarriedFmu::named(name))
        .collect::<Result<_>>()?;
    let out_dir = match args.out_dir {
        Some(dir) => dir,
        None => default_out_dir()?,
    };
    twolink_files::declare_output_dir("--out-dir", &out_dir)?;
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    for fmu in &selected {
        let out = out_dir.join(fmu.file_name());
        fmu.write(&out)?;
        say!("wrote {}", out.display())?;
    }
    // FMI 3.0 under the same names in `fmi3/` (the same binaries).
    let fmi3_dir = out_dir.join("fmi3");
    for fmu in selected.iter().filter(|fmu| fmu.has_fmi3()) {
        std::fs::create_dir_all(&fmi3_dir)
            .with_context(|| format!("cannot create {}", fmi3_dir.display()))?;
        let out = fmi3_dir.join(fmu.file_name());
        fmu.write_fmi3(&out)?;
        say!("wrote {} (FMI 3.0)", out.display())?;
    }
    Ok(())
}

/// `<target>/fmu` for a `twolink` at `<target>/release/twolink` or `<target>/debug/
/// twolink` (a cargo build in a source tree: where the tests look), else the current
/// directory.
fn default_out_dir() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot tell where this twolink is")?;
    let profile_dir = exe.parent();
    let in_cargo_target = profile_dir
        .and_then(|d| d.file_name())
        .is_some_and(|name| name == "release" || name == "debug");
    match profile_dir.and_then(Path::parent) {
        Some(target) if in_cargo_target => Ok(target.join("fmu")),
        _ => Ok(PathBuf::from(".")),
    }
}

/// `twolink package --mpc-model MODEL --out-fmu OUT`: the MPC FMU for any identified
/// model. The model and signal table are checked by the very function the FMU runs at
/// instantiation ([`twolink_mpc_interface::table`]): a model it refuses is refused here.
fn package_mpc_for_model(
    model_path: &Path,
    out: &Path,
    identifier: Option<&str>,
    signals: Option<&Path>,
) -> Result<()> {
    // The file rules, before any work: inputs regular files, the archive none of them.
    twolink_files::declare_input("--mpc-model", model_path)?;
    if let Some(path) = signals {
        twolink_files::declare_input("--signals", path)?;
    }
    twolink_files::declare_output("--out-fmu", out)?;
    let model_text = twolink_lti::read_model_text(model_path)
        .with_context(|| format!("--mpc-model {}", model_path.display()))?;
    let mut interface: InterfaceFile = match signals {
        Some(path) => {
            let text = twolink_files::read_to_string_bounded(
                path,
                twolink_mpc_interface::MAX_INTERFACE_BYTES,
            )
            .map_err(|e| e.with_flag("--signals"))?;
            serde_json::from_str(&text)
                .with_context(|| format!("--signals {}: not a signal table", path.display()))?
        }
        None => InterfaceFile::default(),
    };
    let stem = model_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    interface.model_identifier = match identifier {
        Some(id) => id.to_string(),
        None if !interface.model_identifier.is_empty() => interface.model_identifier.clone(),
        None => format!("mpc_{}", sanitise_identifier(&stem)),
    };
    let interface_text = serde_json::to_string_pretty(&interface)? + "\n";
    // The FMU names its resource `model.json` in messages; here the file is the user's.
    let named = |e: &dyn std::fmt::Display| {
        let text = e.to_string().replace(
            &format!("model file {MODEL_RESOURCE} "),
            &format!("model file {} ", model_path.display()),
        );
        anyhow::anyhow!("--mpc-model {}: {text}", model_path.display())
    };
    let info = twolink_mpc_interface::table(&model_text, &interface_text).map_err(|e| named(&e))?;
    info.check()
        .map_err(|e| anyhow::anyhow!("--mpc-model {}: {e}", model_path.display()))?;
    let xml = twolink_fmi2::model_description_xml(info);
    let xml3 = twolink_fmi2::fmi3::model_description::model_description_xml(info).map_err(|e| {
        anyhow::anyhow!("--mpc-model {}: no FMI 3.0 view: {e}", model_path.display())
    })?;
    let resources = vec![
        (MODEL_RESOURCE.to_string(), model_text.into_bytes()),
        (INTERFACE_RESOURCE.to_string(), interface_text.into_bytes()),
    ];
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    // The controller is designed (the FMU initialised at its defaults, as any master
    // will) before the archive is written to `out`: a model no MPC can be built for (an
    // estimator that is not detectable, a horizon beyond the memory budget) is refused
    // with the FMU's reason and leaves nothing behind.
    let archive = fmu_archive(info.model_identifier, &xml, MPC.binaries, &resources)?;
    let check = twolink_files::TempDir::new_in(&std::env::temp_dir(), "check")?;
    let unchecked = check.path().join(format!("{}.fmu", info.model_identifier));
    std::fs::write(&unchecked, &archive)
        .with_context(|| format!("cannot write {}", unchecked.display()))?;
    twolink_cosim::Fmu::load(&unchecked)
        .and_then(|fmu| fmu.initialise_at_defaults("mpc"))
        .map_err(|e| {
            anyhow::anyhow!(
                "--mpc-model {}: no MPC can be designed for this model at the FMU's defaults: \
                 {e}",
                model_path.display()
            )
        })?;
    let archive3 = fmu3_archive(info.model_identifier, &xml3, MPC.binaries, &resources)?;
    twolink_files::write_atomic(out, &archive)?;
    say!(
        "wrote {} (model identifier {}, {} variables, GUID {})",
        out.display(),
        info.model_identifier,
        info.variables.len(),
        info.guid()
    )?;
    // Its folder exists only now, so the output rule checks the copy here.
    let out3 = fmi3_path(out);
    if let Some(dir) = out3.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    twolink_files::declare_output("--out-fmu (its FMI 3.0 copy)", &out3)?;
    twolink_files::write_atomic(&out3, &archive3)?;
    say!("wrote {} (FMI 3.0)", out3.display())?;
    Ok(())
}

/// Where the FMI 3.0 copy of the archive `out` goes: `fmi3/` beside it, same name (as
/// `twolink package` writes the carried FMUs).
fn fmi3_path(out: &Path) -> PathBuf {
    let dir = out.parent().unwrap_or(Path::new(""));
    dir.join("fmi3")
        .join(out.file_name().unwrap_or(std::ffi::OsStr::new("mpc.fmu")))
}
