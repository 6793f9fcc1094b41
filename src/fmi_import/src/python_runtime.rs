//! The Python runtime a PythonFMU plant needs in the process that loads it.
//!
//! A PythonFMU (pip `pythonfmu`) binary embeds CPython: it calls `Py_Initialize` and runs
//! the plant's module from its `resources/`, but does not link `libpython` itself (its
//! `Py*` symbols are left for the host; a Python host such as fmpy has them). So before
//! such a binary is loaded, this master loads the interpreter's shared library with its
//! symbols global, and — unless `PYTHONPATH` is set — tells the embedded interpreter the
//! module path of that interpreter (the embedded one would otherwise see only the base
//! installation's packages, not a virtual environment's: `No module named 'numpy'`).
//!
//! Which interpreter: `$TWOLINK_PYTHON` if set, else `$VIRTUAL_ENV/bin/python` (an
//! activated environment), else `python3` on `PATH`. It is asked once per process for
//! `sysconfig`'s `LIBDIR`/`LDLIBRARY` and its `sys.path`. A process that already has
//! Python (`LD_PRELOAD` of libpython) keeps it, and only the module path is supplied.
//! When no interpreter with a shared library is found the load fails with the recipe.

use crate::error::ImportError;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Whether the extracted FMU in `dir` was built by PythonFMU (its resources hold the
/// plant's module name and the `pythonfmu` package).
pub fn is_python_fmu(dir: &Path) -> bool {
    let resources = dir.join("resources");
    resources.join("slavemodule.txt").is_file() && resources.join("pythonfmu").is_dir()
}

/// What the interpreter said about itself.
struct Interpreter {
    program: PathBuf,
    library: PathBuf,
    module_path: Vec<String>,
    /// `major.minor.`
    version: String,
}

/// The interpreter to ask, and how it was chosen (for messages).
fn interpreter_program() -> (PathBuf, &'static str) {
    if let Some(p) = std::env::var_os("TWOLINK_PYTHON").filter(|p| !p.is_empty()) {
        return (PathBuf::from(p), "TWOLINK_PYTHON");
    }
    if let Some(venv) = std::env::var_os("VIRTUAL_ENV").filter(|p| !p.is_empty()) {
        return (
            PathBuf::from(venv).join("bin").join("python"),
            "VIRTUAL_ENV",
        );
    }
    (PathBuf::from("python3"), "python3 on PATH")
}

/// How to run a PythonFMU plant by hand, for the error messages.
pub const RECIPE: &str = "a PythonFMU plant runs Python inside twolink: set TWOLINK_PYTHON \
to the python of the environment that has the plant's packages (or activate that \
environment), or start twolink with LD_PRELOAD=<that python's libpython, \
sysconfig LIBDIR/LDLIBRARY> and PYTHONPATH=<its sys.path>";

const QUERY: &str = "import sys, sysconfig, os\n\
lib = os.path.join(sysconfig.get_config_var('LIBDIR') or '', sysconfig.get_config_var('LDLIBRARY') or '')\n\
print(lib)\n\
print(os.pathsep.join(p for p in sys.path if p))\n\
print('%d.%d.' % sys.version_info[:2])";

fn ask(program: &Path, chosen_by: &str) -> Result<Interpreter, String> {
    let out = std::process::Command::new(program)
        .args(["-c", QUERY])
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| format!("cannot run {} ({chosen_by}): {e}", program.display()))?;
    if !out.status.success() {
        return Err(format!(
            "{} ({chosen_by}) failed: {}",
            program.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let mut lines = text.lines();
    let library = PathBuf::from(lines.next().unwrap_or_default());
    if !library.is_file() || library.extension().is_some_and(|e| e == "a") {
        return Err(format!(
            "{} ({chosen_by}) has no shared libpython (LIBDIR/LDLIBRARY is {:?}; a \
             static build cannot be loaded into another program)",
            program.display(),
            library
        ));
    }
    let module_path = lines
        .next()
        .unwrap_or_default()
        .split(':')
        .filter(|p| !p.is_empty())
        .map(str::to_string)
        .collect();
    Ok(Interpreter {
        program: program.to_path_buf(),
        library,
        module_path,
        version: lines.next().unwrap_or_default().to_string(),
    })
}

/// The version of the Python C API the process has already (a preloaded libpython),
/// as `Py_GetVersion` gives it ("3.11.7 (main, …"), if any.
fn python_in_process() -> Option<String> {
    let this = libloading::os::unix::Library::this();
    // SAFETY: the symbol, if present, is CPython's `const char *Py_GetVersion(void)`.
    let version = unsafe {
        this.get::<unsafe extern "C" fn() -> *const std::ffi::c_char>(b"Py_GetVersion\0")
    }
    .ok()?;
    // SAFETY: it takes no arguments and may be called before the interpreter is
    // initialised.
    let text = unsafe { version() };
    if text.is_null() {
        return None;
    }
    // SAFETY: non-NULL, it is a static NUL-terminated string.
    let text = unsafe { std::ffi::CStr::from_ptr(text) };
    Some(text.to_string_lossy().into_owned())
}

/// Make the process ready for a PythonFMU binary (see the module docs); returns where
/// the plant's modules are looked up (for messages). Done once; the library is never
/// unloaded (CPython cannot be unloaded safely).
pub fn ensure() -> Result<&'static str, ImportError> {
    static READY: OnceLock<Result<String, String>> = OnceLock::new();
    READY
        .get_or_init(|| {
            let preloaded = python_in_process();
            let path_given = std::env::var_os("PYTHONPATH").is_some();
            if preloaded.is_some() && path_given {
                return Ok("PYTHONPATH (as set)".into());
            }
            let (program, chosen_by) = interpreter_program();
            let own_path = "the preloaded libpython's own module path";
            let interpreter = match (ask(&program, chosen_by), &preloaded) {
                (Ok(i), Some(v)) if !v.starts_with(&i.version) => return Ok(own_path.into()),
                (Ok(i), _) => i,
                // With the library preloaded, the plant may still find its modules.
                (Err(_), Some(_)) => return Ok(own_path.into()),
                (Err(e), None) => return Err(e),
            };
            let preloaded = preloaded.is_some();
            if !preloaded {
                // SAFETY: loading libpython runs its initialisers only; RTLD_GLOBAL makes
                // its symbols available to the PythonFMU binary and to the extension
                // modules the plant imports.
                let library = unsafe {
                    libloading::os::unix::Library::open(
                        Some(&interpreter.library),
                        libloading::os::unix::RTLD_NOW | libloading::os::unix::RTLD_GLOBAL,
                    )
                }
                .map_err(|e| {
                    format!(
                        "cannot load {} (the libpython of {}): {e}",
                        interpreter.library.display(),
                        interpreter.program.display()
                    )
                })?;
                std::mem::forget(library);
            }
            if path_given {
                return Ok("PYTHONPATH (as set)".into());
            }
            // Read by the embedded interpreter when the FMU initialises it, on this
            // thread (the master loads and instantiates FMUs on one thread).
            std::env::set_var("PYTHONPATH", interpreter.module_path.join(":"));
            Ok(format!(
                "the module path of {} ({chosen_by})",
                interpreter.program.display()
            ))
        })
        .as_deref()
        .map_err(|reason| ImportError::PythonRuntime {
            reason: format!("{reason}; {RECIPE}"),
        })
}

/// Whether this process has loaded a PythonFMU binary (see [`exit`]).
static PYTHON_FMU_LOADED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Record that a PythonFMU binary is (about to be) loaded into this process.
pub fn mark_loaded() {
    PYTHON_FMU_LOADED.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// End the process with `code`. After a PythonFMU binary was loaded, without the exit
/// handlers: PythonFMU 0.7's library destructor (`finalizePythonInterpreter`, run by
/// `_dl_fini`) reads an object that a static destructor run earlier by
/// `__run_exit_handlers` has freed (valgrind: an invalid read in
/// `finalizePythonInterpreter` of a block freed in `exit`), which aborts the process
/// ("free(): corrupted unsorted chunks", exit 134) after all its work is done — as often
/// as not, depending on the heap's layout. So the caller flushes what it wrote, and the
/// process leaves by `_exit`, as fmpy's own test process does (tests/conftest.py).
/// Files are complete by then: every writer of this crate closes (and syncs) before it
/// returns. Otherwise a normal exit.
pub fn exit(code: i32) -> ! {
    if PYTHON_FMU_LOADED.load(std::sync::atomic::Ordering::SeqCst) {
        use std::io::Write;
        let _ = std::io::stdout().flush();
        let _ = std::io::stderr().flush();
        extern "C" {
            fn _exit(status: std::ffi::c_int) -> !;
        }
        // SAFETY: `_exit` ends the process at once; nothing of it runs afterwards.
        unsafe { _exit(code) }
    }
    std::process::exit(code)
}

/// The note added to a PythonFMU plant's instantiation failure.
pub fn missing_module_hint(modules_from: &str) -> String {
    format!(
        "(twolink: the plant's Python modules are looked up in {modules_from}; if one is \
         missing, set TWOLINK_PYTHON to the python of the environment that has it)"
    )
}
