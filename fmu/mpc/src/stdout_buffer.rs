//! Give back, when the host unloads this library, the one allocation std would
//! otherwise lose: its stdout line buffer.
//!
//! Clarabel's `DefaultSolver::new` creates its default print target with
//! `std::io::stdout()`, which makes this library's own copy of std allocate a 1 KiB
//! line buffer, kept in a static of the library. std frees it only when a Rust `main`
//! returns — never when a host `dlclose`s a cdylib — so each load and unload of the MPC
//! FMU lost 1,024 bytes (valgrind: "definitely lost"). Nothing here prints to stdout
//! (the solver is silent), so the buffer is never used.
//!
//! The fix: a thin global allocator over `System` records the allocations made on one
//! thread while [`initialise`] calls `std::io::stdout()` for the first time (which is
//! exactly that buffer; none if stdout was already initialised), forgets any that are
//! freed normally, and an entry in the library's `.fini_array` — run by the dynamic
//! loader when the library is unloaded, or at process exit — frees what remains. After
//! that no code of this library runs again, so the stale pointer in std's static is
//! never read.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Once;

/// Allocations recorded during the first `stdout()` call: (address, size, align); 0 is
/// an empty slot. A few slots: std's stdout makes one allocation.
const SLOTS: usize = 4;
static RECORDED: [[AtomicUsize; 3]; SLOTS] = [const { [const { AtomicUsize::new(0) }; 3] }; SLOTS];

thread_local! {
    /// Set only on the thread running [`initialise`], only during the `stdout()` call.
    static RECORDING: Cell<bool> = const { Cell::new(false) };
}

/// `System`, plus recording while [`RECORDING`] is set.
pub struct ReclaimingAllocator;

// SAFETY: every allocation and deallocation is `System`'s, with the caller's arguments;
// the recording only stores addresses and never affects what is handed out.
unsafe impl GlobalAlloc for ReclaimingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded under the caller's contract.
        let ptr = unsafe { System.alloc(layout) };
        if !ptr.is_null() && RECORDING.with(Cell::get) {
            if let Some(slot) = RECORDED.iter().find(|s| s[0].load(Ordering::Relaxed) == 0) {
                slot[1].store(layout.size(), Ordering::Relaxed);
                slot[2].store(layout.align(), Ordering::Relaxed);
                slot[0].store(ptr as usize, Ordering::Release);
            }
        }
        ptr
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        for slot in &RECORDED {
            // Freed normally after all: forget it, so it is not freed twice. (A plain
            // load first: this runs on every free.)
            if slot[0].load(Ordering::Relaxed) == ptr as usize {
                let _ =
                    slot[0].compare_exchange(ptr as usize, 0, Ordering::AcqRel, Ordering::Relaxed);
            }
        }
        // SAFETY: forwarded under the caller's contract.
        unsafe { System.dealloc(ptr, layout) }
    }
}

static INIT: Once = Once::new();

/// Initialise std's stdout once, recording its buffer. Call before anything that may
/// touch stdout (the first solver build).
pub fn initialise() {
    INIT.call_once(|| {
        RECORDING.with(|r| r.set(true));
        let _ = std::io::stdout();
        RECORDING.with(|r| r.set(false));
    });
}

/// Run by the dynamic loader when the library is unloaded (or the process exits). Only
/// ELF has a finaliser section this library can name; elsewhere the buffer stays until exit.
#[cfg(target_os = "linux")]
extern "C" fn reclaim() {
    for slot in &RECORDED {
        let address = slot[0].swap(0, Ordering::AcqRel);
        if address == 0 {
            continue;
        }
        let size = slot[1].load(Ordering::Relaxed);
        let align = slot[2].load(Ordering::Relaxed);
        if let Ok(layout) = Layout::from_size_align(size, align) {
            // SAFETY: `address` came from `System.alloc` with this layout (recorded in
            // `alloc`) and has not been freed (a free clears the slot); nothing of this
            // library runs after its finalisers, so the pointer std keeps is never used.
            unsafe { System.dealloc(address as *mut u8, layout) };
        }
    }
}

#[cfg(target_os = "linux")]
#[used]
#[link_section = ".fini_array"]
static RECLAIM_AT_UNLOAD: extern "C" fn() = reclaim;
