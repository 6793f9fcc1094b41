//! Records the git commit of the checkout this crate is built from (none when built from
//! a source tree without git, e.g. an unpacked source archive).

use std::path::Path;
use std::process::Command;

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let text = String::from_utf8(out.stdout).ok()?;
    let text = text.trim();
    (!text.is_empty()).then(|| text.to_string())
}

fn main() {
    let dir = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    let dir = Path::new(&dir);
    let version = std::env::var("CARGO_PKG_VERSION").expect("cargo sets CARGO_PKG_VERSION");
    // Only a checkout of this project counts: a source archive unpacked inside some
    // other repository must not report that repository's commit.
    let tracked = git(dir, &["ls-files", "--full-name", "build.rs"]).is_some();
    let commit = tracked
        .then(|| git(dir, &["rev-parse", "--short=12", "HEAD"]))
        .flatten()
        .unwrap_or_default();
    let build = match commit.as_str() {
        "" => version,
        commit => format!("{version} (git {commit})"),
    };
    println!("cargo:rustc-env=TWOLINK_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=TWOLINK_BUILD={build}");
    // HEAD moves on checkout; the reflog grows on every commit, reset and checkout.
    if let Some(git_dir) = git(dir, &["rev-parse", "--absolute-git-dir"]) {
        let git_dir = Path::new(&git_dir);
        for file in ["HEAD", "logs/HEAD"] {
            println!("cargo:rerun-if-changed={}", git_dir.join(file).display());
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
