//! The guard every entry point of both FMI versions goes through: the instance pointer
//! looked up in the registry of live instances before anything is read through it (a
//! foreign or freed pointer is refused with an error status), the call-sequence check,
//! `catch_unwind` so no panic crosses the C boundary, error logging and "worst status
//! wins"; and the checked views of the host's pointers (arrays, strings, out-pointers).
//!
//! # Safety
//! The `unsafe` helpers take pointers from the host: NULL is refused with a message,
//! a non-NULL pointer must be valid for the size the caller names.

use crate::instance::{self, Instance, Interface};
use crate::state::Standard;
use crate::state::{Call, FmiState};
use crate::sys;
use crate::{FmuError, Model, Status};
use std::cell::{Cell, RefCell};
use std::ffi::{c_char, CStr};
use std::panic::{self, AssertUnwindSafe};
use std::sync::Once;

pub(crate) const OK: sys::fmi2Status = sys::fmi2Status_fmi2OK;
pub(crate) const ERROR: sys::fmi2Status = sys::fmi2Status_fmi2Error;
pub(crate) const DISCARD: sys::fmi2Status = sys::fmi2Status_fmi2Discard;

// ---------------------------------------------------------------------------------------
// Panics: caught at the boundary, their message logged, never printed.

static PANIC_HOOK: Once = Once::new();
thread_local! {
    static CAPTURING: Cell<bool> = const { Cell::new(false) };
    static PANIC_MESSAGE: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// The panic hook belongs to this library's copy of std (each cdylib has its own), so
/// it sees only panics raised by this library's code. Inside an FMU call it records the
/// message for the host's logger; elsewhere (only possible when this crate is linked
/// into a Rust program, e.g. a test) it prints what std's default hook prints.
///
/// The hook is a closure that captures nothing, so its `Box` is zero-sized and
/// allocates nothing: std keeps the hook in a static of this library, and anything the
/// hook owned on the heap would be lost when a host `dlclose`s the FMU (a hook that
/// captured the previous one would lose 16 bytes per load).
fn install_panic_hook() {
    PANIC_HOOK.call_once(|| {
        panic::set_hook(Box::new(|info| {
            if CAPTURING.with(Cell::get) {
                PANIC_MESSAGE.with(|m| *m.borrow_mut() = Some(info.to_string()));
            } else {
                let thread = std::thread::current();
                eprintln!("thread '{}' {info}", thread.name().unwrap_or("<unnamed>"));
            }
        }));
    });
}

/// Run `f`, turning a panic into `Err(message)`.
pub(crate) fn catch_panic<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    install_panic_hook();
    let was_capturing = CAPTURING.with(|c| c.replace(true));
    let result = panic::catch_unwind(AssertUnwindSafe(f));
    CAPTURING.with(|c| c.set(was_capturing));
    result.map_err(|_| {
        PANIC_MESSAGE
            .with(|m| m.borrow_mut().take())
            .unwrap_or_else(|| "unknown panic".into())
    })
}

// ---------------------------------------------------------------------------------------
// The guard.

/// Run `f` on the live instance behind `c`; `None` (and nothing read through `c`) if
/// this library did not create `c` or has freed it. The reference lives only as long as
/// the call to `f`.
pub(crate) fn with_instance<M: Model, T>(
    c: sys::fmi2Component,
    f: impl FnOnce(&mut Instance<M>) -> T,
) -> Option<T> {
    let ptr = instance::live::<M>(c)?;
    // SAFETY: `c` is registered, so it points to a live `Instance<M>` owned by the
    // registry; the standard forbids concurrent calls on one instance, so no other
    // reference to it exists during this call.
    let inst = unsafe { &mut *ptr.as_ptr() };
    Some(f(inst))
}

/// The one wrapper around every instance function: registry and state-machine checks,
/// `catch_unwind`, error logging, "worst status wins".
pub(crate) fn guarded<M: Model>(
    c: sys::fmi2Component,
    call: Call,
    f: impl FnOnce(&mut Instance<M>) -> Result<(), FmuError>,
) -> sys::fmi2Status {
    // No instance, hence no logger to tell.
    with_instance::<M, _>(c, |inst| run_guarded(inst, call, f)).unwrap_or(ERROR)
}

fn run_guarded<M: Model>(
    inst: &mut Instance<M>,
    call: Call,
    f: impl FnOnce(&mut Instance<M>) -> Result<(), FmuError>,
) -> sys::fmi2Status {
    inst.logger.begin_call();
    if !call.allowed_in(inst.state) {
        let message = format!(
            "{} is not allowed in state {:?} (see the FMI {} call sequence of {})",
            call.c_name_in(inst.standard),
            inst.state,
            match inst.standard {
                Standard::Fmi2 => "2.0",
                Standard::Fmi3 => "3.0",
            },
            match inst.interface {
                Interface::CoSimulation => "Co-Simulation",
                Interface::ModelExchange => "Model Exchange",
            }
        );
        inst.logger.error(Status::Error, &message);
        inst.state = FmiState::Error;
        return ERROR;
    }
    let outcome = catch_panic(|| f(&mut *inst));
    match outcome {
        Ok(Ok(())) => inst.logger.worst().raw(),
        Ok(Err(e)) => {
            inst.logger.error(
                e.status,
                &format!("{}: {}", call.c_name_in(inst.standard), e.message),
            );
            match e.status {
                Status::Discard if call == Call::DoStep => inst.state = FmiState::StepFailed,
                s if s >= Status::Error => inst.state = FmiState::Error,
                _ => {}
            }
            inst.logger.worst().raw()
        }
        Err(panic_message) => {
            inst.logger.error(
                Status::Error,
                &format!(
                    "{}: internal error (a bug, please report it): {panic_message}",
                    call.c_name_in(inst.standard)
                ),
            );
            inst.state = FmiState::Error;
            ERROR
        }
    }
}

/// `&[T]` from a host array, NULL allowed only when `n == 0`.
pub(crate) unsafe fn slice<'a, T>(
    ptr: *const T,
    n: usize,
    what: &str,
) -> Result<&'a [T], FmuError> {
    if n == 0 {
        return Ok(&[]);
    }
    if ptr.is_null() {
        return Err(FmuError::error(format!(
            "{what} is NULL but its length is {n}"
        )));
    }
    // SAFETY: non-null; the host promises n valid elements.
    Ok(unsafe { std::slice::from_raw_parts(ptr, n) })
}

pub(crate) unsafe fn slice_mut<'a, T>(
    ptr: *mut T,
    n: usize,
    what: &str,
) -> Result<&'a mut [T], FmuError> {
    if n == 0 {
        return Ok(&mut []);
    }
    if ptr.is_null() {
        return Err(FmuError::error(format!(
            "{what} is NULL but its length is {n}"
        )));
    }
    // SAFETY: non-null; the host promises n writable elements.
    Ok(unsafe { std::slice::from_raw_parts_mut(ptr, n) })
}

pub(crate) unsafe fn c_str<'a>(ptr: *const c_char, what: &str) -> Result<&'a str, FmuError> {
    if ptr.is_null() {
        return Err(FmuError::error(format!("{what} is NULL")));
    }
    // SAFETY: non-null NUL-terminated string from the host.
    unsafe { CStr::from_ptr(ptr) }
        .to_str()
        .map_err(|_| FmuError::error(format!("{what} is not valid UTF-8")))
}

/// `*ptr` for a host out-pointer; an error naming it when it is NULL.
///
/// # Safety
/// `ptr` is NULL or valid for reads and writes for `'a`.
pub(crate) unsafe fn out<'a, T>(ptr: *mut T, what: &str) -> Result<&'a mut T, FmuError> {
    // SAFETY: the caller's contract.
    unsafe { ptr.as_mut() }.ok_or_else(|| FmuError::error(format!("{what} is NULL")))
}

/// Functions this FMU does not provide (its capability flags say so); the call fails
/// with a message and the instance is unaffected.
pub fn unsupported<M: Model>(
    c: sys::fmi2Component,
    call: Call,
    why: &'static str,
) -> sys::fmi2Status {
    with_instance::<M, _>(c, |inst| {
        inst.logger.begin_call();
        inst.logger.error(
            Status::Error,
            &format!("{} is not supported: {why}", call.c_name_in(inst.standard)),
        );
    });
    ERROR
}
