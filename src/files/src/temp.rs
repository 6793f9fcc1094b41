//! The process-wide registry of temporary files and directories.
//!
//! Everything a command creates only for the time it runs (an output file before its
//! rename, an unpacked FMU) is registered here when it is created and unregistered when
//! it is removed or renamed into place. [`remove_all`] removes what is registered: the
//! signal thread of [`crate::signals`] calls it before the process dies of SIGINT or
//! SIGTERM. Creation and removal take the registry's lock, and `remove_all` keeps it
//! for the rest of the process's life, so nothing is created after the sweep.
//!
//! A process killed outright (SIGKILL, an abort) cannot clean up: its unpack
//! directories carry its process id (`twolink-<what>-<pid>-<random>`), and
//! [`TempDir::new_in`] removes, once per parent directory and process, those of this
//! user whose process no longer exists.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

#[derive(Default)]
struct Registry {
    next_id: u64,
    entries: BTreeMap<u64, (PathBuf, bool)>,
    swept: Vec<PathBuf>,
}

static REGISTRY: Mutex<Option<Registry>> = Mutex::new(None);

fn lock() -> MutexGuard<'static, Option<Registry>> {
    // A panic while the lock was held leaves the map consistent (every operation is a
    // single insert or remove), so a poisoned lock is still usable.
    REGISTRY.lock().unwrap_or_else(|e| e.into_inner())
}

/// Run `create` under the registry's lock and register the path it returns.
pub(crate) fn register<T>(
    is_dir: bool,
    create: impl FnOnce() -> std::io::Result<(T, PathBuf)>,
) -> std::io::Result<(T, u64)> {
    let mut guard = lock();
    let registry = guard.get_or_insert_with(Registry::default);
    let (value, path) = create()?;
    registry.next_id += 1;
    let id = registry.next_id;
    registry.entries.insert(id, (path, is_dir));
    Ok((value, id))
}

/// Run `finish` (a rename into place, a removal) under the lock, then forget entry `id`.
pub(crate) fn unregister<T>(id: u64, finish: impl FnOnce() -> T) -> T {
    let mut guard = lock();
    let value = finish();
    if let Some(registry) = guard.as_mut() {
        registry.entries.remove(&id);
    }
    value
}

/// Number of registered temporaries (for tests and diagnostics).
pub fn registered() -> usize {
    lock().as_ref().map_or(0, |r| r.entries.len())
}

/// Remove every registered temporary and keep the registry locked for good: what the
/// signal thread does just before the process dies. Returns how many were removed.
pub fn remove_all() -> usize {
    let mut guard = lock();
    let mut removed = 0;
    if let Some(registry) = guard.as_mut() {
        for (path, is_dir) in registry.entries.values() {
            if remove(path, *is_dir) {
                removed += 1;
            }
        }
        registry.entries.clear();
    }
    // Never unlocked: a thread still running cannot create anything after the sweep.
    std::mem::forget(guard);
    removed
}

/// Remove a file or a directory tree; a directory still being filled by another
/// thread is retried until it is gone (once it is, nothing can be created inside).
fn remove(path: &Path, is_dir: bool) -> bool {
    for _ in 0..100 {
        let result = if is_dir {
            std::fs::remove_dir_all(path)
        } else {
            std::fs::remove_file(path)
        };
        match result {
            Ok(()) => return true,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return false,
            Err(_) => continue,
        }
    }
    false
}

/// A private temporary directory (an unpacked FMU), removed with everything in it on
/// drop, on unwinding and on a handled signal.
#[derive(Debug)]
pub struct TempDir {
    path: PathBuf,
    id: u64,
}

impl TempDir {
    /// A new directory `twolink-<what>-<pid>-<random>` in `parent`.
    pub fn new_in(parent: &Path, what: &str) -> std::io::Result<TempDir> {
        sweep_once(parent);
        let prefix = format!("twolink-{what}-{}-", std::process::id());
        let (path, id) = register(true, || {
            let path = tempfile::Builder::new()
                .prefix(&prefix)
                .tempdir_in(parent)?
                .keep();
            Ok((path.clone(), path))
        })?;
        Ok(TempDir { path, id })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let path = std::mem::take(&mut self.path);
        unregister(self.id, || remove(&path, true));
    }
}

/// Remove, once per `parent` and process, the `twolink-*-<pid>-*` directories of this
/// user that a process killed outright left behind.
fn sweep_once(parent: &Path) {
    {
        let mut guard = lock();
        let registry = guard.get_or_insert_with(Registry::default);
        if registry.swept.iter().any(|p| p == parent) {
            return;
        }
        registry.swept.push(parent.to_path_buf());
    }
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(owner_pid) else {
            continue;
        };
        if pid == std::process::id() || process_exists(pid) || !owned_by_me(&entry.path()) {
            continue;
        }
        let _ = std::fs::remove_dir_all(entry.path());
    }
}

/// The process id in a name `twolink-<what>-<pid>-<random>`.
fn owner_pid(name: &str) -> Option<u32> {
    let rest = name.strip_prefix("twolink-")?;
    let mut parts = rest.split('-');
    let _what = parts.next()?;
    let pid = parts.next()?.parse().ok()?;
    parts.next()?;
    Some(pid)
}

fn process_exists(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        Path::new("/proc").join(pid.to_string()).exists()
    } else {
        true // no cheap test: never remove another process's directory
    }
}

#[cfg(unix)]
fn owned_by_me(path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    std::fs::symlink_metadata(path).is_ok_and(|m| m.is_dir() && m.uid() == me)
}

#[cfg(not(unix))]
fn owned_by_me(_path: &Path) -> bool {
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_temporary_directory_is_removed_on_drop() {
        let parent = tempfile::tempdir().unwrap();
        let dir = TempDir::new_in(parent.path(), "test").unwrap();
        std::fs::write(dir.path().join("x"), "x").unwrap();
        let path = dir.path().to_path_buf();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        assert_eq!(owner_pid(&name), Some(std::process::id()), "{name}");
        drop(dir);
        assert!(!path.exists());
    }

    #[test]
    fn directories_of_dead_processes_are_swept() {
        let parent = tempfile::tempdir().unwrap();
        // Process ids above the kernel's maximum (4194304) never exist.
        let stale = parent.path().join("twolink-fmu-4194305-abcdef");
        let other = parent.path().join("twolink-fmu-notapid-abcdef");
        std::fs::create_dir_all(stale.join("binaries")).unwrap();
        std::fs::create_dir(&other).unwrap();
        let fresh = TempDir::new_in(parent.path(), "fmu").unwrap();
        assert!(!stale.exists());
        assert!(other.exists() && fresh.path().exists());
    }
}
