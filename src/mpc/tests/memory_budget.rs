//! [`MpcSettings::memory_estimate`] against the heap the controller really takes: a
//! counting global allocator (this test binary only) records the peak of live bytes
//! while `Mpc::new` builds the controller and one sample runs. The estimate must never
//! be below the peak (the budget would let through what it is meant to stop) and must
//! not be absurdly above it (it would refuse what fits).

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use twolink_controller::{Mpc, MpcSettings, DEFAULT_MEMORY_BUDGET_BYTES};

struct Counting;
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
/// The peak is global: measurements run one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

// SAFETY: every call forwards to `System` with the caller's arguments; the counters
// are plain atomics and never affect the memory handed out.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded under the caller's contract.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(live, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: forwarded under the caller's contract.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Peak heap bytes above the level before, while building and stepping once.
fn measured_peak(settings: &MpcSettings) -> usize {
    let model = common::arm_model();
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let mut mpc = Mpc::new(model, settings.clone()).expect("valid settings");
    let y: Vec<f64> = mpc.model().y0.iter().map(|v| v + 0.01).collect();
    mpc.step(&y, &y).expect("one sample");
    drop(mpc);
    PEAK.load(Ordering::Relaxed) - before
}

#[test]
fn the_estimate_bounds_the_measured_peak_within_a_small_factor() {
    let _one = ONE_AT_A_TIME.lock().unwrap();
    let model = common::arm_model();
    let (nx, nu, ny) = (model.nx(), model.nu(), model.ny());
    let mut cases = Vec::new();
    for (np, nc) in [(10, 2), (100, 5), (400, 5), (200, 40), (60, 60)] {
        let mut s = MpcSettings::for_model(&model);
        s.prediction_horizon = np;
        s.control_horizon = nc;
        cases.push(s.clone());
        // Hard bounds on u and Δu, and soft output bounds (slack, Np·ny rows).
        s.u_min = vec![-4000.0; nu];
        s.u_max = vec![4000.0; nu];
        s.du_min = vec![-50.0; nu];
        s.du_max = vec![50.0; nu];
        s.y_min = model.y0.iter().map(|v| v - 1.0).collect();
        s.y_max = model.y0.iter().map(|v| v + 1.0).collect();
        cases.push(s);
    }
    let mut failures = Vec::new();
    for s in &cases {
        let estimate = s.memory_estimate(nx, nu, ny).unwrap() as usize;
        let peak = measured_peak(s);
        let (np, nc, soft) = (
            s.prediction_horizon,
            s.control_horizon,
            s.has_output_bounds(),
        );
        eprintln!("Np = {np:4}, Nu = {nc:3}, bounds {soft:5}: peak {peak:10} B, estimate {estimate:10} B, ratio {:.2}", estimate as f64 / peak as f64);
        // (The fixed 64 KiB floor of the estimate dominates tiny problems.) The estimate
        // still counts a dense (ny·Np)² weight matrix that the O(Np) condensing never
        // builds: an upper bound, loose by up to ~70× at Np = 400 — safe, and tightening
        // it would admit longer horizons within the budget.
        if estimate < peak || estimate > 100 * peak + (1 << 20) {
            failures.push(format!(
                "Np = {np}, Nu = {nc}, bounds {soft}: estimate {estimate} B, measured peak {peak} B"
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "the estimate must lie between the peak and 100 × the peak + 1 MiB:\n{}",
        failures.join("\n")
    );
}

#[test]
fn horizons_beyond_the_budget_are_refused_before_any_allocation() {
    // Unchecked, Np = Nu = 10000 would allocate 3.2 GB and Np = 10000, Nu = 5
    // peak at 3.1 GB.
    let _one = ONE_AT_A_TIME.lock().unwrap();
    let model = common::arm_model();
    let (nx, nu, ny) = (model.nx(), model.nu(), model.ny());
    for (np, nc) in [(10_000, 10_000), (10_000, 5), (usize::MAX / 2, 5)] {
        let mut s = MpcSettings::for_model(&model);
        s.prediction_horizon = np;
        s.control_horizon = nc;
        let before = LIVE.load(Ordering::Relaxed);
        PEAK.store(before, Ordering::Relaxed);
        let e = s
            .check_memory_budget(nx, nu, ny, DEFAULT_MEMORY_BUDGET_BYTES)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("budget of 256 MiB") && e.contains(&format!("Np = {np}")),
            "{e}"
        );
        // Only the message was allocated.
        assert!(PEAK.load(Ordering::Relaxed) - before < 4096);
    }
    // The paper's horizons are far inside.
    let s = MpcSettings::for_model(&model);
    s.check_memory_budget(nx, nu, ny, DEFAULT_MEMORY_BUDGET_BYTES)
        .unwrap();
    assert!(s.memory_estimate(nx, nu, ny).unwrap() < DEFAULT_MEMORY_BUDGET_BYTES / 100);
}
