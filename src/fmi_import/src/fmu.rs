//! FMI 2.0 co-simulation import: unzip, read the model description, load the binary,
//! instantiate with a collecting logger, get/set values, step.

use crate::error::{ImportError, Status};
use crate::model_description::{Causality, ModelDescription, ScalarVariable, VarType};
use fmi_sys::fmi2 as sys;
use std::ffi::{c_char, c_uint, c_void, CStr, CString};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::Mutex;
use twolink_fmi_schema::PLATFORM;

extern "C" {
    /// C-variadic logger of `csrc/logger_shim.c`: formats, then calls
    /// [`twolink_fmi_import_log_message`].
    fn twolink_fmi_import_logger(
        env: sys::fmi2ComponentEnvironment,
        instance_name: sys::fmi2String,
        status: sys::fmi2Status,
        category: sys::fmi2String,
        message: sys::fmi2String,
        ...
    );
    fn twolink_fmi_import_calloc(n: usize, size: usize) -> *mut c_void;
    fn twolink_fmi_import_free(p: *mut c_void);
}

/// One message an FMU sent to its logger callback.
#[derive(Debug, Clone, PartialEq)]
pub struct LogMessage {
    pub status: Status,
    pub category: String,
    pub message: String,
}

/// Per-instance log sink; its address is the instance's `componentEnvironment`.
#[derive(Default)]
struct LogSink {
    messages: Mutex<LogBook>,
}

/// Messages kept per instance: the first [`LOG_HEAD`] (initialisation) and the last
/// [`LOG_TAIL`] (what led to an error), so an FMU that logs at every step of a long run
/// (with `loggingOn`) cannot exhaust the host; the messages in between are counted.
const LOG_HEAD: usize = 200;
const LOG_TAIL: usize = 800;

#[derive(Default, Clone)]
struct LogBook {
    head: Vec<LogMessage>,
    tail: std::collections::VecDeque<LogMessage>,
    dropped: usize,
}

impl LogBook {
    fn push(&mut self, entry: LogMessage) {
        if self.head.len() < LOG_HEAD {
            self.head.push(entry);
            return;
        }
        if self.tail.len() == LOG_TAIL {
            self.tail.pop_front();
            self.dropped += 1;
        }
        self.tail.push_back(entry);
    }

    fn messages(&self) -> Vec<LogMessage> {
        self.head.iter().chain(&self.tail).cloned().collect()
    }

    fn text(&self) -> String {
        let line = |m: &LogMessage| format!("[{}] [{}] {}", m.status, m.category, m.message);
        let mut lines: Vec<String> = self.head.iter().map(line).collect();
        if self.dropped > 0 {
            lines.push(format!("[… {} messages not kept …]", self.dropped));
        }
        lines.extend(self.tail.iter().map(line));
        lines.join("\n")
    }
}

fn lossy(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        // SAFETY: the shim passes NUL-terminated strings (or NULL, handled above).
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

/// Called by the C shim with the formatted message. Never unwinds into C.
#[no_mangle]
extern "C" fn twolink_fmi_import_log_message(
    env: *mut c_void,
    _instance_name: *const c_char,
    status: c_uint,
    category: *const c_char,
    message: *const c_char,
) {
    let _ = std::panic::catch_unwind(|| {
        if env.is_null() {
            return;
        }
        // SAFETY: env is the address of the instance's boxed LogSink, which outlives the
        // FMU instance (it is dropped after fmi2FreeInstance).
        let sink = unsafe { &*(env as *const LogSink) };
        let entry = LogMessage {
            status: Status::from_raw(status),
            category: lossy(category),
            message: lossy(message),
        };
        if let Ok(mut messages) = sink.messages.lock() {
            messages.push(entry);
        }
    });
}

/// The function-pointer type inside one of fmi-sys's `Option<fn>` typedefs, so the
/// master calls each symbol with the standard header's signature and declares none.
trait Typedef {
    type Fn: Copy;
}
impl<F: Copy> Typedef for Option<F> {
    type Fn = F;
}
type Fn<T> = <T as Typedef>::Fn;

/// The FMI functions this master calls, resolved once at load time (a missing symbol is
/// an error here, never a panic later). Holds the library so the pointers stay valid.
struct Functions {
    instantiate: Fn<sys::fmi2InstantiateTYPE>,
    free_instance: Fn<sys::fmi2FreeInstanceTYPE>,
    setup_experiment: Fn<sys::fmi2SetupExperimentTYPE>,
    enter_initialization_mode: Fn<sys::fmi2EnterInitializationModeTYPE>,
    exit_initialization_mode: Fn<sys::fmi2ExitInitializationModeTYPE>,
    terminate: Fn<sys::fmi2TerminateTYPE>,
    get_real: Fn<sys::fmi2GetRealTYPE>,
    set_real: Fn<sys::fmi2SetRealTYPE>,
    get_integer: Fn<sys::fmi2GetIntegerTYPE>,
    set_integer: Fn<sys::fmi2SetIntegerTYPE>,
    set_boolean: Fn<sys::fmi2SetBooleanTYPE>,
    set_string: Fn<sys::fmi2SetStringTYPE>,
    do_step: Fn<sys::fmi2DoStepTYPE>,
    get_real_status: Option<Fn<sys::fmi2GetRealStatusTYPE>>,
    _binding: sys::Fmi2Binding,
}

impl Functions {
    fn load(path: &Path) -> Result<Self, ImportError> {
        let display = path.display().to_string();
        // SAFETY: loading a shared library runs its initialisers; an FMU binary is
        // trusted code by the nature of co-simulation.
        let binding =
            unsafe { sys::Fmi2Binding::new(path) }.map_err(|source| ImportError::Library {
                path: display.clone(),
                source,
            })?;
        macro_rules! sym {
            ($field:ident, $name:literal) => {
                *binding
                    .$field
                    .as_ref()
                    .map_err(|_| ImportError::MissingSymbol {
                        path: display.clone(),
                        symbol: $name,
                    })?
            };
        }
        Ok(Functions {
            instantiate: sym!(fmi2Instantiate, "fmi2Instantiate"),
            free_instance: sym!(fmi2FreeInstance, "fmi2FreeInstance"),
            setup_experiment: sym!(fmi2SetupExperiment, "fmi2SetupExperiment"),
            enter_initialization_mode: sym!(
                fmi2EnterInitializationMode,
                "fmi2EnterInitializationMode"
            ),
            exit_initialization_mode: sym!(
                fmi2ExitInitializationMode,
                "fmi2ExitInitializationMode"
            ),
            terminate: sym!(fmi2Terminate, "fmi2Terminate"),
            get_real: sym!(fmi2GetReal, "fmi2GetReal"),
            set_real: sym!(fmi2SetReal, "fmi2SetReal"),
            get_integer: sym!(fmi2GetInteger, "fmi2GetInteger"),
            set_integer: sym!(fmi2SetInteger, "fmi2SetInteger"),
            set_boolean: sym!(fmi2SetBoolean, "fmi2SetBoolean"),
            set_string: sym!(fmi2SetString, "fmi2SetString"),
            do_step: sym!(fmi2DoStep, "fmi2DoStep"),
            get_real_status: binding.fmi2GetRealStatus.as_ref().ok().copied(),
            _binding: binding,
        })
    }
}

struct FmuShared {
    archive: PathBuf,
    description: ModelDescription,
    resource_uri: String,
    functions: Functions,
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
    shared: Rc<FmuShared>,
}

/// `file:` URI of a directory, percent-encoding every byte outside RFC 3986's unreserved
/// set and `/` (what fmpy passes as `fmuResourceLocation`: `Path.as_uri()`).
pub fn file_uri(path: &Path) -> String {
    let text = path.to_string_lossy();
    let mut uri = String::from("file://");
    if !text.starts_with('/') {
        uri.push('/');
    }
    for b in text.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            uri.push(b as char);
        } else if b == b'\\' {
            uri.push('/');
        } else {
            uri.push_str(&format!("%{b:02X}"));
        }
    }
    uri
}

type Archive = zip::ZipArchive<std::fs::File>;

/// Largest `modelDescription.xml` read: 64 MiB (a description of 100 000 variables is
/// about 30 MB; the DOM takes a few times the text).
pub const MODEL_DESCRIPTION_MAX_BYTES: u64 = 64 << 20;
/// Most bytes an FMU may unpack to (its binaries and resources): 512 MiB. Unpacked
/// files land in `/dev/shm` first, memory that no process limit covers.
pub const UNPACK_MAX_BYTES: u64 = 512 << 20;
/// Most entries an FMU archive may hold.
pub const UNPACK_MAX_ENTRIES: usize = 100_000;

fn open_archive(path: &Path) -> Result<Archive, ImportError> {
    let display = path.display().to_string();
    let file = twolink_files::open_regular(path).map_err(ImportError::from)?;
    zip::ZipArchive::new(file).map_err(|source| ImportError::Archive {
        path: display,
        source,
    })
}

/// `modelDescription.xml` parsed straight from the open archive (read in memory).
fn description_in(archive: &mut Archive, display: &str) -> Result<ModelDescription, ImportError> {
    let missing = || ImportError::MissingFile {
        fmu: display.to_string(),
        file: "modelDescription.xml".into(),
    };
    let mut entry = match archive.by_name("modelDescription.xml") {
        Ok(entry) if entry.is_file() => entry,
        Ok(_) | Err(zip::result::ZipError::FileNotFound) => return Err(missing()),
        Err(source) => {
            return Err(ImportError::Archive {
                path: display.to_string(),
                source,
            })
        }
    };
    let origin = format!("{display}: modelDescription.xml");
    let size = entry.size();
    let bytes = twolink_files::input::read_limited(&mut entry, MODEL_DESCRIPTION_MAX_BYTES, size)
        .map_err(|source| ImportError::Io {
        path: origin.clone(),
        source,
    })?;
    let xml = String::from_utf8(bytes).map_err(|e| ImportError::ModelDescription {
        origin: origin.clone(),
        message: format!(
            "not UTF-8 (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        ),
    })?;
    ModelDescription::parse(&xml, &format!("{display}: modelDescription.xml"))
}

/// The model description of the FMU archive at `path`, read from the archive alone:
/// nothing is extracted and no binary is loaded (what a caller that only needs the
/// variables, e.g. to wire a pair, should use instead of [`Fmu::load`]).
pub fn read_model_description(path: &Path) -> Result<ModelDescription, ImportError> {
    description_in(&mut open_archive(path)?, &path.display().to_string())
}

/// Where [`Fmu::load`] extracts an archive, in order of preference: `$TMPDIR` when it is
/// set (the user's choice, alone); else, on Linux, `/dev/shm` (memory-backed) before the
/// system's temporary directory.
///
/// Why memory first: on a disk file system the extracted binaries (4 MB for the two
/// FMUs) are real writes, and any later fsync on that file system (the CSV's) waits for
/// them in ext4's ordered mode; on `/dev/shm` extraction is a memory copy and removal
/// frees pages. That halved the wall time of a short `twolink simulate`. A directory
/// where extraction or loading fails (full, `noexec`) is skipped for the next one.
pub fn extraction_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if std::env::var_os("TMPDIR").is_none() && cfg!(target_os = "linux") {
        let shm = PathBuf::from("/dev/shm");
        if shm.is_dir() {
            dirs.push(shm);
        }
    }
    dirs.push(std::env::temp_dir());
    dirs
}

/// Unpack `archive` into `dir` within [`UNPACK_MAX_BYTES`] and [`UNPACK_MAX_ENTRIES`]:
/// the sizes the archive declares are checked before anything is written, and the bytes
/// actually inflated are counted against the same budget (a lying header stops at it).
fn unpack(archive: &mut Archive, dir: &Path, display: &str) -> Result<(), ImportError> {
    unpack_within(archive, dir, display, UNPACK_MAX_BYTES, UNPACK_MAX_ENTRIES)
}

/// [`unpack`] within `max_bytes` and `max_entries`.
fn unpack_within(
    archive: &mut Archive,
    dir: &Path,
    display: &str,
    max_bytes: u64,
    max_entries: usize,
) -> Result<(), ImportError> {
    use std::io::Read;
    let archive_error = |source| ImportError::Archive {
        path: display.to_string(),
        source,
    };
    let budget = |what: String| ImportError::Refused {
        what: format!("FMU {display}: {what}; an FMU is unpacked to memory (/dev/shm) first"),
    };
    if archive.len() > max_entries {
        return Err(budget(format!(
            "{} entries, more than the {max_entries} allowed",
            archive.len()
        )));
    }
    let mut declared: u64 = 0;
    let mut largest = (0, String::new());
    for i in 0..archive.len() {
        let entry = archive.by_index_raw(i).map_err(archive_error)?;
        declared = declared.saturating_add(entry.size());
        if entry.size() > largest.0 {
            largest = (
                entry.size(),
                entry.name().map(|n| n.to_string()).unwrap_or_default(),
            );
        }
    }
    let over = |total: &str| {
        budget(format!(
            "unpacking needs {total} (the largest entry {} is {}), more than the budget of {}",
            largest.1,
            twolink_files::bytes(largest.0),
            twolink_files::bytes(max_bytes)
        ))
    };
    if declared > max_bytes {
        return Err(over(&twolink_files::bytes(declared)));
    }
    let mut written: u64 = 0;
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i).map_err(archive_error)?;
        // Names that would leave the directory (`../x`, absolute) are skipped, as
        // zip's own extraction does.
        let Some(relative) = entry.enclosed_name() else {
            continue;
        };
        let target = dir.join(relative);
        let io = |source| ImportError::Write {
            path: target.display().to_string(),
            source,
        };
        if entry.is_dir() {
            std::fs::create_dir_all(&target).map_err(io)?;
            continue;
        }
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        let mut file = std::fs::File::create(&target).map_err(io)?;
        let left = max_bytes - written;
        let copied = std::io::copy(&mut (&mut entry).take(left + 1), &mut file).map_err(io)?;
        written += copied;
        if copied > left {
            return Err(over(&format!(
                "more than {}",
                twolink_files::bytes(max_bytes)
            )));
        }
    }
    Ok(())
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
        Ok(Instance {
            name: name.to_string(),
            fmu: self.clone(),
            component,
            state: State::Instantiated,
            _callbacks: callbacks,
            sink,
            trace: None,
        })
    }
}

fn sink_text(sink: &LogSink) -> String {
    match sink.messages.lock() {
        Ok(m) => m.text(),
        Err(poisoned) => poisoned.into_inner().text(),
    }
}

/// A number as FMI and SSP write them (xs:double: `INF`, `-INF`) or as Rust reads them.
fn parse_real(text: &str) -> Option<f64> {
    match text {
        "INF" | "+INF" => Some(f64::INFINITY),
        "-INF" => Some(f64::NEG_INFINITY),
        _ => text.parse().ok(),
    }
}

/// A typed value to set on a variable.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(String),
}

impl Value {
    /// `text` as a value of `var`'s declared type, within its declared `min`/`max`: a
    /// Real is a number other than NaN (±INF are numbers), an Integer or Enumeration a
    /// 32-bit integer, a Boolean `true`/`false`/`1`/`0`, a String any text without a NUL
    /// byte. The error says what is wrong, for a message naming the variable.
    pub fn parse_for(var: &ScalarVariable, text: &str) -> Result<Value, String> {
        let trimmed = text.trim();
        let value = match var.var_type {
            VarType::Real => {
                let v: f64 = parse_real(trimmed)
                    .ok_or_else(|| "the variable is a Real: expected a number".to_string())?;
                if v.is_nan() {
                    return Err("NaN is no value a Real variable can be set to".into());
                }
                Value::Real(v)
            }
            VarType::Integer | VarType::Enumeration => {
                Value::Integer(trimmed.parse().map_err(|_| {
                    format!(
                        "the variable is an {}: expected a whole number within ±2147483647",
                        var.var_type.as_str()
                    )
                })?)
            }
            VarType::Boolean => match trimmed {
                "true" | "1" => Value::Boolean(true),
                "false" | "0" => Value::Boolean(false),
                _ => return Err("the variable is a Boolean: expected true or false".into()),
            },
            VarType::String => {
                if text.contains('\0') {
                    return Err("a String cannot hold a NUL byte".into());
                }
                Value::String(text.to_string())
            }
        };
        let number = match value {
            Value::Real(v) => v,
            Value::Integer(i) => f64::from(i),
            _ => return Ok(value),
        };
        let bound = |text: &Option<String>| text.as_deref().and_then(|b| parse_real(b.trim()));
        if let Some(min) = bound(&var.min).filter(|&m| number < m) {
            return Err(format!("below the variable's declared min {min}"));
        }
        if let Some(max) = bound(&var.max).filter(|&m| number > m) {
            return Err(format!("above the variable's declared max {max}"));
        }
        Ok(value)
    }

    fn type_name(&self) -> &'static str {
        match self {
            Value::Real(_) => "Real",
            Value::Integer(_) => "Integer",
            Value::Boolean(_) => "Boolean",
            Value::String(_) => "String",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Instantiated,
    Initialization,
    Stepping,
    Terminated,
    /// After fmi2Error/fmi2Discard: only fmi2FreeInstance is called.
    Failed,
    /// After fmi2Fatal the standard allows no further call, not even fmi2FreeInstance.
    Fatal,
}

/// One co-simulation instance. Dropping it terminates (when stepping) and frees it.
pub struct Instance {
    name: String,
    fmu: Fmu,
    component: sys::fmi2Component,
    state: State,
    _callbacks: Box<sys::fmi2CallbackFunctions>,
    sink: Box<LogSink>,
    /// The FMI calls made while tracing is on (see [`Instance::trace_calls`]).
    trace: Option<Vec<FmiCall>>,
}

/// One traced FMI call: which function, its arguments besides the component, and the
/// status it returned. Displays as `fmi2DoStep(…) -> fmi2OK`.
#[derive(Debug, Clone, PartialEq)]
pub struct FmiCall {
    pub function: &'static str,
    pub arguments: String,
    pub status: Status,
}

impl std::fmt::Display for FmiCall {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}({}) -> {}",
            self.function, self.arguments, self.status
        )
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        let f = &self.fmu.shared.functions;
        match self.state {
            State::Fatal => return,
            State::Stepping => {
                // SAFETY: component came from fmi2Instantiate of this library, not freed.
                unsafe { (f.terminate)(self.component) };
            }
            _ => {}
        }
        // SAFETY: component came from fmi2Instantiate of this library and is freed once.
        unsafe { (f.free_instance)(self.component) };
    }
}

impl Instance {
    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn model_description(&self) -> &ModelDescription {
        &self.fmu.shared.description
    }

    /// Every message the FMU logged so far.
    pub fn log(&self) -> Vec<LogMessage> {
        match self.sink.messages.lock() {
            Ok(m) => m.messages(),
            Err(poisoned) => poisoned.into_inner().messages(),
        }
    }

    /// The log as text, one `[status] [category] message` line per message.
    pub fn log_text(&self) -> String {
        sink_text(&self.sink)
    }

    /// Look up a variable by name.
    pub fn variable(&self, name: &str) -> Result<&ScalarVariable, ImportError> {
        self.model_description()
            .variable(name)
            .ok_or_else(|| ImportError::UnknownVariable {
                instance: self.name.clone(),
                name: name.to_string(),
            })
    }

    /// Record every FMI call from now on (`true`) with its arguments and status, like
    /// fmpy's `logFMICalls`; `false` stops and discards the record.
    pub fn trace_calls(&mut self, on: bool) {
        self.trace = on.then(Vec::new);
    }

    /// The FMI calls made since [`Self::trace_calls`] was turned on, in order.
    pub fn traced_calls(&self) -> &[FmiCall] {
        self.trace.as_deref().unwrap_or(&[])
    }

    /// Every FMI call on a live instance goes through here: `raw` makes the call with
    /// the function table and the component, and the call is recorded when tracing is
    /// on (`arguments` is formatted only then).
    fn traced(
        &mut self,
        function: &'static str,
        arguments: impl FnOnce() -> String,
        raw: impl FnOnce(&Functions, sys::fmi2Component) -> sys::fmi2Status,
    ) -> Status {
        let fmu = self.fmu.clone();
        let status = Status::from_raw(raw(&fmu.shared.functions, self.component));
        if let Some(trace) = &mut self.trace {
            trace.push(FmiCall {
                function,
                arguments: arguments(),
                status,
            });
        }
        status
    }

    /// [`Self::traced`], then the status checked: anything but OK/Warning is an error.
    fn call(
        &mut self,
        function: &'static str,
        time: Option<f64>,
        arguments: impl FnOnce() -> String,
        raw: impl FnOnce(&Functions, sys::fmi2Component) -> sys::fmi2Status,
    ) -> Result<(), ImportError> {
        let status = self.traced(function, arguments, raw);
        self.check(function, status, time)
    }

    fn check(
        &mut self,
        function: &'static str,
        status: Status,
        time: Option<f64>,
    ) -> Result<(), ImportError> {
        match status {
            Status::Ok | Status::Warning => Ok(()),
            status => {
                self.state = if status == Status::Fatal {
                    State::Fatal
                } else {
                    State::Failed
                };
                Err(ImportError::Call {
                    instance: self.name.clone(),
                    function,
                    status,
                    time,
                    log: self.log_text(),
                })
            }
        }
    }

    /// A batch call needs one value per value reference; the FMU would read or write
    /// past the shorter buffer otherwise.
    fn check_lengths(
        &self,
        function: &'static str,
        references: usize,
        values: usize,
    ) -> Result<(), ImportError> {
        if references == values {
            Ok(())
        } else {
            Err(ImportError::BufferLength {
                instance: self.name.clone(),
                function,
                references,
                values,
            })
        }
    }

    fn ensure_usable(&self, function: &'static str) -> Result<(), ImportError> {
        match self.state {
            State::Failed | State::Fatal | State::Terminated => Err(ImportError::Call {
                instance: self.name.clone(),
                function,
                status: Status::Error,
                time: None,
                log: format!(
                    "(not called: the instance is {}) {}",
                    if self.state == State::Terminated {
                        "terminated"
                    } else {
                        "in an error state"
                    },
                    self.log_text()
                ),
            }),
            _ => Ok(()),
        }
    }

    /// Set a parameter, start value or input by name, with its declared type.
    pub fn set(&mut self, name: &str, value: &Value) -> Result<(), ImportError> {
        let var = self.variable(name)?.clone();
        let type_ok = matches!(
            (var.var_type, value),
            (VarType::Real, Value::Real(_))
                | (VarType::Integer | VarType::Enumeration, Value::Integer(_))
                | (VarType::Boolean, Value::Boolean(_))
                | (VarType::String, Value::String(_))
        );
        if !type_ok {
            return Err(ImportError::TypeMismatch {
                instance: self.name.clone(),
                name: name.to_string(),
                found: var.var_type.as_str(),
                expected: format!("a {} value was given", value.type_name()),
            });
        }
        if matches!(
            var.causality,
            Causality::Output | Causality::CalculatedParameter | Causality::Independent
        ) {
            return Err(ImportError::Causality {
                instance: self.name.clone(),
                name: name.to_string(),
                found: var.causality.as_str(),
                wanted: "only parameters, inputs and start values can be set",
            });
        }
        self.ensure_usable("fmi2Set*")?;
        let vr = [var.value_reference];
        let arguments = || format!("vr=[{}], value=[{value:?}]", vr[0]);
        match value {
            Value::Real(v) => self.call("fmi2SetReal", None, arguments, |f, c| {
                // SAFETY: one value reference and one value of the declared type.
                unsafe { (f.set_real)(c, vr.as_ptr(), 1, v) }
            }),
            Value::Integer(v) => self.call("fmi2SetInteger", None, arguments, |f, c| {
                // SAFETY: one value reference and one value of the declared type.
                unsafe { (f.set_integer)(c, vr.as_ptr(), 1, v) }
            }),
            Value::Boolean(v) => {
                let b = sys::fmi2Boolean::from(*v);
                self.call("fmi2SetBoolean", None, arguments, |f, c| {
                    // SAFETY: one value reference and one value of the declared type.
                    unsafe { (f.set_boolean)(c, vr.as_ptr(), 1, &b) }
                })
            }
            Value::String(s) => {
                let text = CString::new(s.as_str()).map_err(|_| ImportError::NulInString {
                    instance: self.name.clone(),
                    name: name.to_string(),
                })?;
                let p = text.as_ptr();
                self.call("fmi2SetString", None, arguments, |f, c| {
                    // SAFETY: one value reference and one NUL-terminated string that
                    // outlives the call.
                    unsafe { (f.set_string)(c, vr.as_ptr(), 1, &p) }
                })
            }
        }
    }

    /// Set a variable from text, parsed as the variable's declared type (Real: any f64
    /// literal; Integer/Enumeration: i32; Boolean: `true`/`false`/`1`/`0`; String: as is).
    pub fn set_from_str(&mut self, name: &str, text: &str) -> Result<(), ImportError> {
        let var = self.variable(name)?;
        let value = Value::parse_for(var, text).map_err(|reason| ImportError::BadValue {
            instance: self.name.clone(),
            name: name.to_string(),
            value: text.to_string(),
            reason,
        })?;
        self.set(name, &value)
    }

    /// Shorthand for `set(name, &Value::Real(value))`.
    pub fn set_real(&mut self, name: &str, value: f64) -> Result<(), ImportError> {
        self.set(name, &Value::Real(value))
    }

    /// Read one Real variable by name.
    pub fn get_real(&mut self, name: &str) -> Result<f64, ImportError> {
        let var = self.variable(name)?;
        if var.var_type != VarType::Real {
            return Err(ImportError::TypeMismatch {
                instance: self.name.clone(),
                name: name.to_string(),
                found: var.var_type.as_str(),
                expected: "only a Real variable can be read as a number here".into(),
            });
        }
        let vr = [var.value_reference];
        let mut out = [0.0];
        self.get_reals(&vr, &mut out)?;
        Ok(out[0])
    }

    /// Read one Integer (or Enumeration) variable by name.
    pub fn get_integer(&mut self, name: &str) -> Result<i32, ImportError> {
        let var = self.variable(name)?;
        if !matches!(var.var_type, VarType::Integer | VarType::Enumeration) {
            return Err(ImportError::TypeMismatch {
                instance: self.name.clone(),
                name: name.to_string(),
                found: var.var_type.as_str(),
                expected: "only an Integer or Enumeration variable can be read here".into(),
            });
        }
        let vr = [var.value_reference];
        let mut out = [0];
        self.ensure_usable("fmi2GetInteger")?;
        self.call(
            "fmi2GetInteger",
            None,
            || format!("vr={vr:?}"),
            |f, c| {
                // SAFETY: buffers of matching length.
                unsafe { (f.get_integer)(c, vr.as_ptr(), 1, out.as_mut_ptr()) }
            },
        )?;
        Ok(out[0])
    }

    /// `fmi2GetReal` on a batch of value references (`out.len() == vrs.len()`).
    pub fn get_reals(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), ImportError> {
        self.check_lengths("fmi2GetReal", vrs.len(), out.len())?;
        if vrs.is_empty() {
            return Ok(());
        }
        self.ensure_usable("fmi2GetReal")?;
        self.call(
            "fmi2GetReal",
            None,
            || format!("vr={vrs:?}"),
            |f, c| {
                // SAFETY: buffers of matching length.
                unsafe { (f.get_real)(c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()) }
            },
        )
    }

    /// `fmi2SetReal` on a batch of value references (`values.len() == vrs.len()`).
    pub fn set_reals(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), ImportError> {
        self.check_lengths("fmi2SetReal", vrs.len(), values.len())?;
        if vrs.is_empty() {
            return Ok(());
        }
        self.ensure_usable("fmi2SetReal")?;
        self.call(
            "fmi2SetReal",
            None,
            || format!("vr={vrs:?}, value={values:?}"),
            |f, c| {
                // SAFETY: buffers of matching length.
                unsafe { (f.set_real)(c, vrs.as_ptr(), vrs.len(), values.as_ptr()) }
            },
        )
    }

    /// `fmi2SetupExperiment` + `fmi2EnterInitializationMode`.
    pub fn enter_initialization(
        &mut self,
        start_time: f64,
        stop_time: Option<f64>,
        tolerance: Option<f64>,
    ) -> Result<(), ImportError> {
        self.ensure_usable("fmi2SetupExperiment")?;
        self.call(
            "fmi2SetupExperiment",
            Some(start_time),
            || format!("tolerance={tolerance:?}, startTime={start_time:?}, stopTime={stop_time:?}"),
            |f, c| {
                // SAFETY: a live component and plain values.
                unsafe {
                    (f.setup_experiment)(
                        c,
                        i32::from(tolerance.is_some()),
                        tolerance.unwrap_or(0.0),
                        start_time,
                        i32::from(stop_time.is_some()),
                        stop_time.unwrap_or(0.0),
                    )
                }
            },
        )?;
        self.call(
            "fmi2EnterInitializationMode",
            Some(start_time),
            String::new,
            |f, c| {
                // SAFETY: a live component.
                unsafe { (f.enter_initialization_mode)(c) }
            },
        )?;
        self.state = State::Initialization;
        Ok(())
    }

    /// `fmi2ExitInitializationMode`.
    pub fn exit_initialization(&mut self) -> Result<(), ImportError> {
        self.ensure_usable("fmi2ExitInitializationMode")?;
        self.call("fmi2ExitInitializationMode", None, String::new, |f, c| {
            // SAFETY: a live component.
            unsafe { (f.exit_initialization_mode)(c) }
        })?;
        self.state = State::Stepping;
        Ok(())
    }

    /// `fmi2DoStep(t, h, noSetFMUStatePriorToCurrentPoint = true)`.
    ///
    /// `fmi2Discard` (the FMU could not complete the step) becomes
    /// [`ImportError::Discard`] with the FMU's last successful time when it reports one;
    /// `fmi2Error`/`fmi2Fatal`/`fmi2Pending` (asynchronous steps are not used by this
    /// master) become [`ImportError::Call`]. Both carry the FMU's log.
    pub fn do_step(&mut self, time: f64, step: f64) -> Result<(), ImportError> {
        self.ensure_usable("fmi2DoStep")?;
        let status = self.traced(
            "fmi2DoStep",
            || format!("currentCommunicationPoint={time:?}, communicationStepSize={step:?}, noSetFMUStatePriorToCurrentPoint=1"),
            |f, c| {
                // SAFETY: a live component and plain values.
                unsafe { (f.do_step)(c, time, step, 1) }
            },
        );
        match status {
            Status::Ok | Status::Warning => Ok(()),
            Status::Discard => {
                let mut last = None;
                if let Some(get_real_status) = self.fmu.shared.functions.get_real_status {
                    let mut t = f64::NAN;
                    let s = self.traced(
                        "fmi2GetRealStatus",
                        || "s=fmi2LastSuccessfulTime".to_string(),
                        |_, c| {
                            // SAFETY: a live component and one output value.
                            unsafe {
                                get_real_status(
                                    c,
                                    sys::fmi2StatusKind_fmi2LastSuccessfulTime,
                                    &mut t,
                                )
                            }
                        },
                    );
                    if s == Status::Ok && t.is_finite() {
                        last = Some(t);
                    }
                }
                self.state = State::Failed;
                Err(ImportError::Discard {
                    instance: self.name.clone(),
                    time,
                    step,
                    last_successful_time: last,
                    log: self.log_text(),
                })
            }
            _ => self.check("fmi2DoStep", status, Some(time)),
        }
    }

    /// `fmi2Terminate` (the instance is freed on drop).
    pub fn terminate(&mut self) -> Result<(), ImportError> {
        if self.state != State::Stepping {
            return Ok(());
        }
        self.call("fmi2Terminate", None, String::new, |f, c| {
            // SAFETY: a live component.
            unsafe { (f.terminate)(c) }
        })?;
        self.state = State::Terminated;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uri_is_percent_encoded_like_fmpy() {
        assert_eq!(
            file_uri(Path::new("/tmp/a b/résumé/resources")),
            "file:///tmp/a%20b/r%C3%A9sum%C3%A9/resources"
        );
        assert_eq!(file_uri(Path::new("/x/y_z-1.2~")), "file:///x/y_z-1.2~");
    }

    #[test]
    fn logger_shim_formats_and_collects_per_instance() {
        let a = Box::new(LogSink::default());
        let b = Box::new(LogSink::default());
        let env_a = &*a as *const LogSink as *mut c_void;
        let env_b = &*b as *const LogSink as *mut c_void;
        let long = "x".repeat(3000); // longer than the shim's stack buffer
        let long_c = CString::new(long.clone()).unwrap();
        // SAFETY: calling the shim as an FMU would, with valid C strings.
        unsafe {
            twolink_fmi_import_logger(
                env_a,
                c"plant".as_ptr(),
                3,
                c"logError".as_ptr(),
                c"tau%d = %s (vr %u)".as_ptr(),
                1i32,
                c"NaN".as_ptr(),
                7u32,
            )
        };
        // SAFETY: calling the shim as an FMU would, with valid C strings.
        unsafe {
            twolink_fmi_import_logger(
                env_b,
                c"mpc".as_ptr(),
                1,
                c"logAll".as_ptr(),
                c"%s".as_ptr(),
                long_c.as_ptr(),
            )
        };
        // SAFETY: calling the shim as an FMU would, with valid C strings.
        unsafe {
            twolink_fmi_import_logger(
                std::ptr::null_mut(),
                c"none".as_ptr(),
                0,
                c"x".as_ptr(),
                c"dropped".as_ptr(),
            )
        };
        let la = a.messages.lock().unwrap().messages();
        let lb = b.messages.lock().unwrap().messages();
        assert_eq!(
            la,
            vec![LogMessage {
                status: Status::Error,
                category: "logError".into(),
                message: "tau1 = NaN (vr 7)".into(),
            }]
        );
        assert_eq!(lb.len(), 1);
        assert_eq!(lb[0].status, Status::Warning);
        assert_eq!(lb[0].message, long);
        assert_eq!(sink_text(&a), "[fmi2Error] [logError] tau1 = NaN (vr 7)");
    }

    #[test]
    fn a_long_log_keeps_its_start_and_its_end() {
        let mut book = LogBook::default();
        let n = LOG_HEAD + LOG_TAIL + 500;
        for k in 0..n {
            book.push(LogMessage {
                status: Status::Ok,
                category: "c".into(),
                message: format!("m{k}"),
            });
        }
        let kept = book.messages();
        assert_eq!(kept.len(), LOG_HEAD + LOG_TAIL);
        assert_eq!(kept[0].message, "m0");
        assert_eq!(kept[LOG_HEAD].message, format!("m{}", LOG_HEAD + 500));
        assert_eq!(kept.last().unwrap().message, format!("m{}", n - 1));
        assert!(book.text().contains("[… 500 messages not kept …]"));
    }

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

    #[test]
    fn unpacking_stops_at_its_budget_of_bytes_and_entries() {
        use std::io::Write;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.fmu");
        let mut zip = zip::ZipWriter::new(std::fs::File::create(&p).unwrap());
        let deflated = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated);
        zip.start_file("modelDescription.xml", deflated).unwrap();
        zip.write_all(b"<x/>").unwrap();
        zip.start_file("resources/big.bin", deflated).unwrap();
        zip.write_all(&vec![0u8; 64 << 10]).unwrap();
        zip.finish().unwrap();
        let out = dir.path().join("out");
        std::fs::create_dir(&out).unwrap();
        let mut archive = open_archive(&p).unwrap();
        let e = unpack_within(&mut archive, &out, "big.fmu", 16 << 10, 10)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("unpacking needs 64 KiB")
                && e.contains("resources/big.bin is 64 KiB")
                && e.contains("more than the budget of 16 KiB"),
            "{e}"
        );
        let e = unpack_within(&mut archive, &out, "big.fmu", 1 << 20, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("2 entries, more than the 1 allowed"), "{e}");
        unpack_within(&mut archive, &out, "big.fmu", 1 << 20, 10).unwrap();
        assert_eq!(
            std::fs::metadata(out.join("resources/big.bin"))
                .unwrap()
                .len(),
            64 << 10
        );
    }
}
