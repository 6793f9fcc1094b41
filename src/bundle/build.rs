//! Builds the two FMU cdylibs (`fmu/plant`, `fmu/mpc`) for the target this crate is
//! compiled for, and leaves in `OUT_DIR` what `src/lib.rs` embeds: each binary and the
//! `modelDescription.xml` that binary returns (`twolink_model_description_xml()`), so the
//! archive's description is the shipped binary's own.
//!
//! The FMU crates are built by a second cargo in a target directory of their own (cargo
//! holds a lock on the outer one while this script runs), always in release mode: an
//! FMU's speed is the product, whatever profile the tool itself is built in. The same
//! directory serves every profile and `cargo check`/`clippy`, so after the first build it
//! is a no-op unless the FMUs' sources changed.
//!
//! `TWOLINK_EXTRA_FMU_BINARIES=<dir>` adds binaries built elsewhere for other platforms
//! (`dist/platforms.sh` cross-builds them): `<dir>/<platform folder>/<model
//! identifier>.<ext>`, the layout of an archive's `binaries/`. Every FMU then carries
//! them, so `twolink package` and `package --mpc-model` write multi-platform archives.
//! The binary for the target itself is always the one built here.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use twolink_fmi_schema::PLATFORMS;

/// The variable naming the directory of other platforms' binaries.
const EXTRA_BINARIES: &str = "TWOLINK_EXTRA_FMU_BINARIES";

/// The FMU crates: (cargo package, library name = model identifier).
const FMUS: [(&str, &str); 2] = [
    ("twolink-plant-fmu", "twolink_plant"),
    ("twolink-mpc-fmu", "twolink_mpc"),
];

fn env(name: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| panic!("cargo sets {name} for build scripts"))
}

/// The file name cargo gives a cdylib on the target (`lib<name>.so`, `<name>.dll`, …).
fn cdylib_file(name: &str, target_os: &str) -> String {
    match target_os {
        "windows" => format!("{name}.dll"),
        "macos" | "ios" => format!("lib{name}.dylib"),
        _ => format!("lib{name}.so"),
    }
}

/// `<target dir>/embedded-fmus` for an `OUT_DIR` of `<target dir>/[<triple>/]<profile>/
/// build/<package>-<hash>/out`: beside the outer build, shared by all its profiles.
fn nested_target_dir(out_dir: &Path) -> PathBuf {
    let profile_parent = out_dir
        .ancestors()
        .nth(4)
        .expect("OUT_DIR is <target>/<profile>/build/<package>/out");
    profile_parent.join("embedded-fmus")
}

/// Runs the nested `cargo build --release` of the FMU crates for `triple`; returns the
/// directory holding the cdylibs.
fn build_fmus(workspace: &Path, target_dir: &Path, triple: &str) -> PathBuf {
    let mut cargo = Command::new(env("CARGO"));
    cargo
        .arg("build")
        .arg("--release")
        .arg("--manifest-path")
        .arg(workspace.join("Cargo.toml"))
        .arg("--target")
        .arg(triple)
        .arg("--target-dir")
        .arg(target_dir);
    for (package, _) in FMUS {
        cargo.args(["-p", package]);
    }
    // `cargo clippy` runs build scripts with clippy as the workspace's rustc wrapper: the
    // FMU binaries are built by rustc itself, so clippy and build share them.
    cargo.env_remove("RUSTC_WORKSPACE_WRAPPER");
    // Cargo reads this script's stdout for its directives: the nested build's output
    // goes to stderr (shown by cargo if this script fails).
    cargo.stdout(Stdio::from(std::io::stderr()));
    let status = cargo
        .status()
        .unwrap_or_else(|e| panic!("cannot run cargo for the FMU crates: {e}"));
    assert!(
        status.success(),
        "cargo build --release of the FMU crates failed ({status})"
    );
    target_dir.join(triple).join("release")
}

/// The `modelDescription.xml` a built FMU binary returns from `symbol`
/// (`twolink_model_description_xml` for FMI 2.0, `…_fmi3` for FMI 3.0); `None` when the
/// binary does not export the symbol or returns NULL. Loading our own cdylib runs
/// nothing but Rust's static initialisers.
fn model_description_of(binary: &Path, symbol: &[u8]) -> Option<String> {
    // SAFETY: the library is one of this workspace's FMU crates, built just above.
    let library = unsafe { libloading::Library::new(binary) }
        .unwrap_or_else(|e| panic!("cannot load {}: {e}", binary.display()));
    // SAFETY: export_fmi2!/export_fmi3! define the symbols as
    // `extern "C" fn() -> *const c_char`.
    let describe: libloading::Symbol<unsafe extern "C" fn() -> *const std::ffi::c_char> =
        unsafe { library.get(symbol) }.ok()?;
    // SAFETY: no arguments; returns a static NUL-terminated string or NULL.
    let ptr = unsafe { describe() };
    if ptr.is_null() {
        return None;
    }
    // SAFETY: non-NULL, NUL-terminated and static in the still-loaded library.
    let xml = unsafe { std::ffi::CStr::from_ptr(ptr) };
    Some(
        xml.to_str()
            .unwrap_or_else(|e| panic!("{}: description is not UTF-8: {e}", binary.display()))
            .to_string(),
    )
}

/// Source files of the workspace (outside any target directory) that `dep_info` (a
/// cargo `.d` file) lists: what the built binary depends on. Registry sources never
/// change; files under a target directory are generated by the build itself.
fn workspace_sources(dep_info: &Path, workspace: &Path) -> Vec<PathBuf> {
    let text = std::fs::read_to_string(dep_info)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dep_info.display()));
    let mut files = Vec::new();
    for line in text.lines() {
        let Some((_, deps)) = line.split_once(": ") else {
            continue;
        };
        // Make escapes a space inside a path as `\ `.
        let deps = deps.replace("\\ ", "\u{0}");
        for dep in deps.split_whitespace() {
            let path = PathBuf::from(dep.replace('\u{0}', " "));
            let in_workspace = path.starts_with(workspace);
            let generated = path
                .strip_prefix(workspace)
                .is_ok_and(|rel| rel.components().any(|c| c.as_os_str() == "target"));
            if in_workspace && !generated && !files.contains(&path) {
                files.push(path);
            }
        }
    }
    files
}

fn main() {
    let manifest_dir = PathBuf::from(env("CARGO_MANIFEST_DIR"));
    let workspace = manifest_dir
        .join("../..")
        .canonicalize()
        .expect("the workspace holds this crate");
    let out_dir = PathBuf::from(env("OUT_DIR"));
    let target = env("TARGET");
    let host = env("HOST");
    let target_os = env("CARGO_CFG_TARGET_OS");
    let nested = nested_target_dir(&out_dir);

    let built = build_fmus(&workspace, &nested, &target);
    // The description is the same on every platform; it is read from a build this
    // machine can load.
    let loadable = if target == host {
        built.clone()
    } else {
        build_fmus(&workspace, &nested, &host)
    };
    let host_os = match host.as_str() {
        h if h.contains("windows") => "windows",
        h if h.contains("apple") => "macos",
        _ => "linux",
    };
    let own_folder = platform_folder(&target);
    let extra = extra_binaries(own_folder);
    for (_, name) in FMUS {
        let file = cdylib_file(name, &target_os);
        std::fs::copy(built.join(&file), out_dir.join(format!("{name}.bin")))
            .unwrap_or_else(|e| panic!("cannot copy {}: {e}", built.join(&file).display()));
        write_binaries_table(&out_dir, name, &extra);
        let loadable_binary = loadable.join(cdylib_file(name, host_os));
        let xml = model_description_of(&loadable_binary, b"twolink_model_description_xml\0")
            .unwrap_or_else(|| panic!("{} exports no description", loadable_binary.display()));
        std::fs::write(out_dir.join(format!("{name}.xml")), xml)
            .unwrap_or_else(|e| panic!("cannot write {name}.xml: {e}"));
        // Empty for an FMU without FMI 3.0.
        let xml3 = model_description_of(&loadable_binary, b"twolink_model_description_xml_fmi3\0");
        std::fs::write(
            out_dir.join(format!("{name}.fmi3.xml")),
            xml3.unwrap_or_default(),
        )
        .unwrap_or_else(|e| panic!("cannot write {name}.fmi3.xml: {e}"));
        let sources = workspace_sources(&built.join(format!("{}.d", file_stem(&file))), &workspace);
        for watched in with_manifests(sources, &workspace) {
            println!("cargo:rerun-if-changed={}", watched.display());
        }
    }
    for file in ["Cargo.lock", "Cargo.toml"] {
        println!("cargo:rerun-if-changed={}", workspace.join(file).display());
    }
    // The FMUs record the commit they are built from (twolink-version): a new commit
    // must rebuild them, as it rebuilds the tool, or the two would name different ones.
    let git_dir = Command::new("git")
        .arg("-C")
        .arg(&workspace)
        .args(["rev-parse", "--absolute-git-dir"])
        .output()
        .ok()
        .filter(|out| out.status.success())
        .and_then(|out| String::from_utf8(out.stdout).ok());
    if let Some(git_dir) = git_dir.as_deref().map(str::trim).filter(|d| !d.is_empty()) {
        for file in ["HEAD", "logs/HEAD"] {
            println!("cargo:rerun-if-changed={}/{file}", git_dir);
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed={EXTRA_BINARIES}");
}

/// The `binaries/` folder of a target triple, as `twolink_fmi_schema::PLATFORM` names it
/// for the program compiled for that triple.
fn platform_folder(triple: &str) -> &'static str {
    let bits64 = !["i686", "i586", "i386", "arm-", "armv7"]
        .iter()
        .any(|arch| triple.starts_with(arch));
    if triple.contains("windows") {
        if bits64 {
            "win64"
        } else {
            "win32"
        }
    } else if triple.contains("apple") {
        "darwin64"
    } else if triple.starts_with("aarch64") {
        "aarch64-linux"
    } else if bits64 {
        "linux64"
    } else {
        "linux32"
    }
}

/// The other platforms' binaries in `$TWOLINK_EXTRA_FMU_BINARIES`: (index into
/// `PLATFORMS`, model identifier, file). Each platform folder there must hold a binary
/// of every FMU, so both FMUs carry the same platforms; the target's own folder is
/// skipped (its binary is built here).
fn extra_binaries(own_folder: &str) -> Vec<(usize, &'static str, PathBuf)> {
    let Some(dir) = std::env::var_os(EXTRA_BINARIES).filter(|dir| !dir.is_empty()) else {
        return Vec::new();
    };
    let dir = PathBuf::from(dir);
    let entries = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{EXTRA_BINARIES}={}: {e}", dir.display()));
    let mut folders: Vec<String> = entries
        .map(|entry| {
            let entry = entry.unwrap_or_else(|e| panic!("{EXTRA_BINARIES}={}: {e}", dir.display()));
            entry.file_name().to_string_lossy().into_owned()
        })
        .collect();
    folders.sort();
    let mut found = Vec::new();
    for folder in folders
        .iter()
        .filter(|folder| folder.as_str() != own_folder)
    {
        let Some(index) = PLATFORMS.iter().position(|p| p.folder == folder) else {
            let known: Vec<&str> = PLATFORMS.iter().map(|p| p.folder).collect();
            panic!(
                "{EXTRA_BINARIES}={}: `{folder}` is not a platform folder (known: {})",
                dir.display(),
                known.join(", ")
            );
        };
        for (_, name) in FMUS {
            let file = dir
                .join(folder)
                .join(format!("{name}.{}", PLATFORMS[index].library_extension));
            assert!(
                file.is_file(),
                "{EXTRA_BINARIES}: {} is missing (every platform folder holds every FMU's binary)",
                file.display()
            );
            println!("cargo:rerun-if-changed={}", file.display());
            found.push((index, name, file));
        }
    }
    found
}

/// `<name>.binaries.rs`: the `&[Binary]` expression `src/lib.rs` includes, the target's
/// own binary first, then the extra platforms' copied beside it.
fn write_binaries_table(out_dir: &Path, name: &str, extra: &[(usize, &str, PathBuf)]) {
    let mut table = String::from("&[\n");
    let mut entry = |platform: String, file: &Path| {
        table.push_str(&format!(
            "    Binary {{ platform: {platform}, bytes: include_bytes!({:?}) }},\n",
            file.display().to_string()
        ));
    };
    entry("PLATFORM".into(), &out_dir.join(format!("{name}.bin")));
    for (index, _, file) in extra.iter().filter(|(_, fmu, _)| *fmu == name) {
        let copy = out_dir.join(format!("{name}.{}.bin", PLATFORMS[*index].folder));
        std::fs::copy(file, &copy)
            .unwrap_or_else(|e| panic!("cannot copy {}: {e}", file.display()));
        entry(format!("twolink_fmi_schema::PLATFORMS[{index}]"), &copy);
    }
    table.push(']');
    std::fs::write(out_dir.join(format!("{name}.binaries.rs")), table)
        .unwrap_or_else(|e| panic!("cannot write {name}.binaries.rs: {e}"));
}

/// `sources` and the `Cargo.toml` of every crate they belong to (a changed dependency
/// or feature changes the binary too).
fn with_manifests(sources: Vec<PathBuf>, workspace: &Path) -> Vec<PathBuf> {
    let mut watched = sources.clone();
    for source in &sources {
        let manifest = source
            .ancestors()
            .skip(1)
            .take_while(|dir| dir.starts_with(workspace))
            .map(|dir| dir.join("Cargo.toml"))
            .find(|manifest| manifest.is_file());
        if let Some(manifest) = manifest.filter(|m| !watched.contains(m)) {
            watched.push(manifest);
        }
    }
    watched
}

/// `libtwolink_plant.so` → `libtwolink_plant` (cargo names the dep-info file so).
fn file_stem(file: &str) -> &str {
    file.rsplit_once('.').map_or(file, |(stem, _)| stem)
}
