//! `twolink package`: build the FMU cdylibs in release mode and write `target/fmu/*.fmu`.
//!
//! The `modelDescription.xml` inside each archive is taken from the very binary it ships
//! (each FMU exports `twolink_model_description_xml()`), so the XML and the binary can
//! never disagree. The committed copy under `modelDescription/` is compared with it: a
//! stale copy is reported (and rewritten with `--update-model-description`); the FMU
//! crates' tests fail on a stale copy too.
//!
//! `--mpc-model MODEL.json --out-fmu C.fmu` writes one MPC FMU for any identified model
//! instead (issue 14): the MPC binary under a new model identifier, the model and its
//! signal table as `resources/model.json` and `resources/interface.json`, and the
//! `modelDescription.xml` generated from [`twolink_mpc_interface::table`] — the function
//! the binary calls on those resources at `fmi2Instantiate`, so the GUID ties them.

use anyhow::{bail, Context, Result};
use std::ffi::{c_char, CStr};
use std::path::{Path, PathBuf};
use twolink_fmi_schema::{escape_xml as html, PLATFORM};
use twolink_mpc_interface::{
    sanitise_identifier, InterfaceFile, INTERFACE_RESOURCE, MODEL_RESOURCE,
};
use twolink_pipeline::fmus::write_zip;

/// The FMUs this project builds: (model identifier, cargo package).
pub const FMUS: &[(&str, &str)] = &[
    ("twolink_plant", "twolink-plant-fmu"),
    ("twolink_mpc", "twolink-mpc-fmu"),
];

#[derive(clap::Args)]
pub struct Args {
    /// Which FMUs to package (model identifiers or short names: plant, mpc)
    #[arg(long, value_delimiter = ',', default_value = "plant,mpc")]
    pub fmu: Vec<String>,
    /// Output directory for the .fmu archives [default: <target>/fmu]
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// Skip `cargo build --release` (use the cdylibs already built)
    #[arg(long)]
    pub no_build: bool,
    /// Rewrite modelDescription/<id>.xml from the built binary when it differs
    #[arg(long)]
    pub update_model_description: bool,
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
    /// default bounds per signal; see README "Use it on your own FMU")
    #[arg(long, requires = "mpc_model")]
    pub signals: Option<PathBuf>,
}

/// The repository root (where this tool was built from).
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Cargo's target directory, honouring `CARGO_TARGET_DIR`.
pub fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("target"))
}

pub fn run(args: Args) -> Result<()> {
    if let (Some(model), Some(out)) = (&args.mpc_model, &args.out_fmu) {
        return package_mpc_for_model(
            model,
            out,
            args.model_identifier.as_deref(),
            args.signals.as_deref(),
            args.no_build,
        );
    }
    let selected: Vec<(&str, &str)> = args
        .fmu
        .iter()
        .map(|name| {
            FMUS.iter()
                .copied()
                .find(|(id, _)| *id == name || id.strip_prefix("twolink_") == Some(name))
                .with_context(|| format!("unknown FMU `{name}` (known: plant, mpc)"))
        })
        .collect::<Result<_>>()?;
    if !args.no_build {
        build_release(selected.iter().map(|(_, package)| *package))?;
    }
    let out_dir = args.out_dir.unwrap_or_else(|| target_dir().join("fmu"));
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    for (id, _) in selected {
        let binary = release_binary(id);
        let xml = model_description_from_binary(&binary)?;
        check_committed_model_description(id, &xml, args.update_model_description)?;
        let resources = default_resources(id)?;
        let out = out_dir.join(format!("{id}.fmu"));
        write_fmu(&out, id, &xml, &binary, &resources)?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

fn build_release<'a>(packages: impl Iterator<Item = &'a str>) -> Result<()> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut command = std::process::Command::new(cargo);
    command
        .current_dir(repo_root())
        .args(["build", "--release", "--quiet"]);
    for p in packages {
        command.args(["-p", p]);
    }
    let status = command.status().context("cannot run cargo")?;
    if !status.success() {
        bail!("cargo build --release of the FMU crates failed ({status})");
    }
    Ok(())
}

/// Ask a built FMU binary for the `modelDescription.xml` it was built with.
pub fn model_description_from_binary(binary: &Path) -> Result<String> {
    // SAFETY: loading our own cdylib runs no code but Rust's static initialisers.
    let library = unsafe { libloading::Library::new(binary) }
        .with_context(|| format!("cannot load {}", binary.display()))?;
    // SAFETY: the symbol has the signature `extern "C" fn() -> *const c_char` (see
    // export_fmi2!).
    let describe: libloading::Symbol<unsafe extern "C" fn() -> *const c_char> =
        unsafe { library.get(b"twolink_model_description_xml\0") }
            .with_context(|| format!("{} is not a twolink FMU binary", binary.display()))?;
    // SAFETY: the function takes no arguments and returns a static string (or NULL).
    let ptr = unsafe { describe() };
    if ptr.is_null() {
        bail!("{} returned no model description", binary.display());
    }
    // SAFETY: non-NULL, NUL-terminated and static in the still-loaded library.
    let xml = unsafe { CStr::from_ptr(ptr) };
    Ok(xml.to_string_lossy().into_owned())
}

fn check_committed_model_description(id: &str, xml: &str, update: bool) -> Result<()> {
    let committed = repo_root()
        .join("modelDescription")
        .join(format!("{id}.xml"));
    let current = std::fs::read_to_string(&committed).unwrap_or_default();
    if current == xml {
        return Ok(());
    }
    if update {
        std::fs::write(&committed, xml)
            .with_context(|| format!("cannot write {}", committed.display()))?;
        println!("updated {}", committed.display());
    } else {
        eprintln!(
            "warning: {} differs from the built binary's model description; \
             rerun with --update-model-description and commit it",
            committed.display()
        );
    }
    Ok(())
}

/// Files shipped in `resources/` by default: the MPC gets the arm's model and signal
/// table (what its variable table is built from).
fn default_resources(id: &str) -> Result<Vec<(String, Vec<u8>)>> {
    if id != "twolink_mpc" {
        return Ok(Vec::new());
    }
    [MODEL_RESOURCE, INTERFACE_RESOURCE]
        .iter()
        .map(|name| {
            let path = repo_root().join("fmu/mpc/resources").join(name);
            let bytes =
                std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
            Ok((name.to_string(), bytes))
        })
        .collect()
}

/// The cdylib of an FMU crate in the release directory (`lib<id>.so` on Linux).
fn release_binary(id: &str) -> PathBuf {
    // Cargo names a cdylib with the platform's prefix (`lib` but on Windows).
    target_dir().join("release").join(format!(
        "{}{id}.{}",
        std::env::consts::DLL_PREFIX,
        PLATFORM.library_extension
    ))
}

/// `twolink package --mpc-model MODEL --out-fmu OUT`: the MPC FMU for any identified
/// model. The model and signal table are checked by the very function the FMU runs at
/// instantiation ([`twolink_mpc_interface::table`]): a model it refuses is refused here.
fn package_mpc_for_model(
    model_path: &Path,
    out: &Path,
    identifier: Option<&str>,
    signals: Option<&Path>,
    no_build: bool,
) -> Result<()> {
    let model_text = twolink_lti::read_model_text(model_path)
        .with_context(|| format!("--mpc-model {}", model_path.display()))?;
    let mut interface: InterfaceFile = match signals {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read --signals {}", path.display()))?;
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
    let info = twolink_mpc_interface::table(&model_text, &interface_text)
        .map_err(|e| anyhow::anyhow!("--mpc-model {}: {e}", model_path.display()))?;
    info.check()
        .map_err(|e| anyhow::anyhow!("--mpc-model {}: {e}", model_path.display()))?;
    if !no_build {
        build_release(std::iter::once("twolink-mpc-fmu"))?;
    }
    let xml = twolink_fmi2::model_description_xml(info);
    let resources = vec![
        (MODEL_RESOURCE.to_string(), model_text.into_bytes()),
        (INTERFACE_RESOURCE.to_string(), interface_text.into_bytes()),
    ];
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    // The controller is designed (the FMU initialised at its defaults, as any master
    // will) before the archive is called `out`: a model no MPC can be built for (an
    // estimator that is not detectable, a horizon beyond the memory budget) is refused
    // with the FMU's reason and leaves nothing behind.
    let unchecked = out.with_extension("fmu.unchecked");
    write_fmu(
        &unchecked,
        info.model_identifier,
        &xml,
        &release_binary("twolink_mpc"),
        &resources,
    )?;
    let designed = twolink_cosim::Fmu::load(&unchecked)
        .and_then(|fmu| fmu.initialise_at_defaults("mpc"))
        .map_err(|e| {
            anyhow::anyhow!(
                "--mpc-model {}: no MPC can be designed for this model at the FMU's defaults: \
                 {e}",
                model_path.display()
            )
        });
    if let Err(e) = designed {
        let _ = std::fs::remove_file(&unchecked);
        return Err(e);
    }
    std::fs::rename(&unchecked, out).with_context(|| format!("cannot write {}", out.display()))?;
    println!(
        "wrote {} (model identifier {}, {} variables, GUID {})",
        out.display(),
        info.model_identifier,
        info.variables.len(),
        info.guid()
    );
    Ok(())
}

/// Write an FMI 2.0 archive: `modelDescription.xml`, `binaries/<platform>/<id>.<ext>`,
/// `documentation/index.html` (the variable table) and `resources/*`. Written to a
/// temporary file first, so a failure never leaves a partial `.fmu`.
pub fn write_fmu(
    out: &Path,
    model_identifier: &str,
    model_description: &str,
    binary: &Path,
    resources: &[(String, Vec<u8>)],
) -> Result<()> {
    let so = std::fs::read(binary).with_context(|| format!("cannot read {}", binary.display()))?;
    let mut entries: Vec<(String, Vec<u8>)> = vec![
        (
            "modelDescription.xml".into(),
            model_description.as_bytes().to_vec(),
        ),
        (PLATFORM.binary_path(model_identifier), so),
        (
            "documentation/index.html".into(),
            documentation_html(model_description)?.into_bytes(),
        ),
    ];
    for (name, bytes) in resources {
        entries.push((format!("resources/{name}"), bytes.clone()));
    }
    write_zip(out, &entries)
}

/// The variable table as a small HTML page (FMI 2.0 `documentation/index.html`), read
/// back with the master's model-description reader.
fn documentation_html(model_description: &str) -> Result<String> {
    let md = twolink_cosim::ModelDescription::parse(model_description, "model description")?;
    let mut rows = String::new();
    for v in &md.variables {
        rows.push_str(&format!(
            "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            html(&v.name),
            v.value_reference,
            v.causality.as_str(),
            v.variability.as_str(),
            html(v.start.as_deref().unwrap_or("")),
            html(v.unit.as_deref().unwrap_or("")),
            html(v.description.as_deref().unwrap_or("")),
        ));
    }
    Ok(format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{n}</title></head><body>\n\
         <h1>{n}</h1>\n<p>{d}</p>\n<p>FMI 2.0 Co-Simulation, GUID <code>{g}</code>.</p>\n\
         <table border=\"1\" cellpadding=\"4\">\n<tr><th>name</th><th>vr</th><th>causality</th>\
         <th>variability</th><th>start</th><th>unit</th><th>description</th></tr>\n{rows}</table>\n</body></html>\n",
        n = html(&md.model_name),
        d = html(&md.description),
        g = html(&md.guid),
    ))
}
