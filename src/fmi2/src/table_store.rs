//! Variable tables built at run time ([`crate::Model::info_from_resources`]): kept for
//! the life of the loaded library, one per distinct resources, and given back when the
//! host unloads the library.
//!
//! The glue refers to a table as `&'static ModelInfo` (an instance keeps one; its
//! variables' names are `&'static str`), so a built table must outlive every instance.
//! [`cached`] builds a table once per key (a hash of the resources it came from): the
//! same library loaded from one unpacked FMU has one table, however many instances it
//! creates. Nothing is freed while the library is loaded; [`release_all`], run from the
//! library's `.fini_array` (emitted by [`crate::export_fmi2!`]), frees every table when
//! the library is unloaded, so a host that `dlopen`s and `dlclose`s the FMU loses
//! nothing (valgrind: 0 bytes definitely lost).

use crate::{ModelInfo, Variable};
use sha2::{Digest, Sha256};
use std::sync::{Mutex, PoisonError};

/// One heap allocation behind a `&'static` reference handed out by an [`Arena`].
enum Allocation {
    Str(*mut str),
    Names(*mut [&'static str]),
    Variables(*mut [Variable]),
    Info(*mut ModelInfo),
}

/// The built tables (by key) and every allocation they refer to.
struct Store {
    tables: Vec<([u8; 32], &'static ModelInfo)>,
    allocations: Vec<Allocation>,
}

// SAFETY: the raw pointers are owned boxes of `Sync` data (`str`, `&'static str`,
// `Variable`, `ModelInfo`) that are only read through shared references; the store
// itself is only touched under its mutex.
unsafe impl Send for Store {}

static STORE: Mutex<Store> = Mutex::new(Store {
    tables: Vec::new(),
    allocations: Vec::new(),
});

fn store() -> std::sync::MutexGuard<'static, Store> {
    // Updated by single pushes after a table is complete: a panic elsewhere while the
    // lock was held cannot have left it inconsistent.
    STORE.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Where a table's strings and lists are allocated while it is built; they join the
/// store (and live until the library is unloaded) when the table does.
pub struct Arena {
    allocations: Vec<Allocation>,
}

impl Arena {
    /// A string that lives as long as the table.
    pub fn str(&mut self, text: impl Into<String>) -> &'static str {
        let ptr = Box::into_raw(text.into().into_boxed_str());
        self.allocations.push(Allocation::Str(ptr));
        // SAFETY: the box is freed only by `release_all`, after which no code of this
        // library runs, so the reference never dangles while it can be used.
        unsafe { &*ptr }
    }

    /// A list of names (e.g. an output's `dependencies`) that lives as long as the table.
    pub fn names(&mut self, names: Vec<&'static str>) -> &'static [&'static str] {
        let ptr = Box::into_raw(names.into_boxed_slice());
        self.allocations.push(Allocation::Names(ptr));
        // SAFETY: as in `str`.
        unsafe { &*ptr }
    }

    fn variables(&mut self, variables: Vec<Variable>) -> &'static [Variable] {
        let ptr = Box::into_raw(variables.into_boxed_slice());
        self.allocations.push(Allocation::Variables(ptr));
        // SAFETY: as in `str`.
        unsafe { &*ptr }
    }

    fn info(&mut self, info: ModelInfo) -> &'static ModelInfo {
        let ptr = Box::into_raw(Box::new(info));
        self.allocations.push(Allocation::Info(ptr));
        // SAFETY: as in `str`.
        unsafe { &*ptr }
    }
}

/// What a table builder returns: the table's metadata and its variables (in table
/// order); [`cached`] stores both.
pub struct BuiltTable {
    pub model_identifier: &'static str,
    pub model_name: &'static str,
    pub description: &'static str,
    pub version: &'static str,
    pub generation_tool: &'static str,
    pub default_experiment: crate::DefaultExperiment,
    pub naming_convention: crate::NamingConvention,
    /// See [`ModelInfo::vendor_annotation`].
    pub vendor_annotation: Option<&'static str>,
    pub variables: Vec<Variable>,
    /// See [`ModelInfo::fmi3_variables`].
    pub fmi3_variables: Vec<Variable>,
}

/// The key of a table built from `parts` (e.g. the texts of the resource files it is
/// built from): SHA-256 over each part's length and bytes.
pub fn key(parts: &[&[u8]]) -> [u8; 32] {
    let mut hasher = Sha256::new();
    for part in parts {
        hasher.update((part.len() as u64).to_le_bytes());
        hasher.update(part);
    }
    hasher.finalize().into()
}

/// The table for `key`, built by `build` the first time it is asked for. `build` gets
/// an [`Arena`] for the table's strings; it must not fail (validate its inputs first),
/// so that nothing half built is ever kept.
pub fn cached(key: [u8; 32], build: impl FnOnce(&mut Arena) -> BuiltTable) -> &'static ModelInfo {
    if let Some(&(_, info)) = store().tables.iter().find(|(k, _)| *k == key) {
        return info;
    }
    // Built outside the lock (a large model takes a moment); if another thread built
    // the same table meanwhile, its copy is used and this one is kept alongside
    // (rare, bounded by the number of threads racing).
    let mut arena = Arena {
        allocations: Vec::new(),
    };
    let built = build(&mut arena);
    let variables = arena.variables(built.variables);
    let fmi3_variables = arena.variables(built.fmi3_variables);
    let info = arena.info(ModelInfo {
        model_identifier: built.model_identifier,
        model_name: built.model_name,
        description: built.description,
        version: built.version,
        generation_tool: built.generation_tool,
        variables,
        fmi3_variables,
        default_experiment: built.default_experiment,
        naming_convention: built.naming_convention,
        vendor_annotation: built.vendor_annotation,
    });
    let mut store = store();
    store.allocations.append(&mut arena.allocations);
    if let Some(&(_, existing)) = store.tables.iter().find(|(k, _)| *k == key) {
        return existing;
    }
    store.tables.push((key, info));
    info
}

/// Free every table built so far.
///
/// # Safety
/// No reference to a built table may be used afterwards: call it only when the library
/// is unloaded (its `.fini_array`), after which none of its code runs.
pub unsafe fn release_all() {
    let taken = std::mem::replace(
        &mut *store(),
        Store {
            tables: Vec::new(),
            allocations: Vec::new(),
        },
    );
    // Each pointer came from `Box::into_raw` in an `Arena` and is freed once, here,
    // since the store was emptied above; the caller guarantees that no reference to it
    // is used again.
    for allocation in taken.allocations {
        match allocation {
            // SAFETY: see above.
            Allocation::Str(ptr) => drop(unsafe { Box::from_raw(ptr) }),
            // SAFETY: see above.
            Allocation::Names(ptr) => drop(unsafe { Box::from_raw(ptr) }),
            // SAFETY: see above.
            Allocation::Variables(ptr) => drop(unsafe { Box::from_raw(ptr) }),
            // SAFETY: see above.
            Allocation::Info(ptr) => drop(unsafe { Box::from_raw(ptr) }),
        }
    }
}
