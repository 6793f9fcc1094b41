//! One FMU instance: the model plus what the glue keeps beside it.

use crate::logger::Logger;
use crate::state::{FmiState, Standard};
use crate::{InstanceContext, Model};
use serde::{Deserialize, Serialize};
use std::any::TypeId;
use std::collections::BTreeSet;
use std::ffi::CString;
use std::ptr::NonNull;
use std::sync::{Mutex, PoisonError};

/// Every instance this library created and has not freed: its address and model type.
/// A pointer from the host is looked up here before it is dereferenced, so a foreign,
/// freed or mistyped pointer is refused without its memory ever being read.
static LIVE_INSTANCES: Mutex<BTreeSet<(usize, TypeId)>> = Mutex::new(BTreeSet::new());

fn live_instances() -> std::sync::MutexGuard<'static, BTreeSet<(usize, TypeId)>> {
    // The set is updated by single inserts and removes, so a panic elsewhere while the
    // lock was held cannot have left it inconsistent.
    LIVE_INSTANCES
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
}

/// Hand an instance to the host: its address becomes the `fmi2Component`.
pub(crate) fn register<M: Model>(instance: Box<Instance<M>>) -> *mut Instance<M> {
    let ptr = Box::into_raw(instance);
    live_instances().insert((ptr as usize, TypeId::of::<M>()));
    ptr
}

/// The instance behind `c` if this library created it (for model `M`) and has not freed
/// it. Only the address is compared; nothing is read through `c`.
pub(crate) fn live<M: Model>(c: *mut std::ffi::c_void) -> Option<NonNull<Instance<M>>> {
    let key = (c as usize, TypeId::of::<M>());
    if live_instances().contains(&key) {
        NonNull::new(c.cast())
    } else {
        None
    }
}

/// Take back ownership of a registered instance (at `fmi2FreeInstance`); `None`, and
/// nothing freed, if `c` is not a live instance.
pub(crate) fn unregister<M: Model>(c: *mut std::ffi::c_void) -> Option<Box<Instance<M>>> {
    let removed = {
        let mut live = live_instances();
        let removed = live.remove(&(c as usize, TypeId::of::<M>()));
        if live.is_empty() {
            // An emptied BTreeSet keeps its root node; a new one owns nothing. Without
            // this the node (280 bytes) is lost when the host dlcloses the library.
            drop(std::mem::take(&mut *live));
        }
        removed
    };
    // SAFETY: `c` was in the registry, so it came from `Box::into_raw` in `register` and
    // was not reclaimed since; removing it first means it is reclaimed exactly once.
    removed.then(|| unsafe { Box::from_raw(c.cast::<Instance<M>>()) })
}

/// Time as t0 plus the Neumaier-compensated sum of the steps taken: after a million
/// steps of 1e-3 s the time is still the correctly rounded sum, with no drift.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct Clock {
    sum: f64,
    compensation: f64,
}

impl Clock {
    pub(crate) fn starting_at(t0: f64) -> Self {
        Clock {
            sum: t0,
            compensation: 0.0,
        }
    }

    pub(crate) fn is_finite(&self) -> bool {
        self.sum.is_finite() && self.compensation.is_finite()
    }

    pub(crate) fn now(&self) -> f64 {
        self.sum + self.compensation
    }

    pub(crate) fn advance(&mut self, h: f64) {
        let t = self.sum + h;
        if self.sum.abs() >= h.abs() {
            self.compensation += (self.sum - t) + h;
        } else {
            self.compensation += (h - t) + self.sum;
        }
        self.sum = t;
    }
}

/// What `fmi2GetFMUstate` saves: the whole model and the glue's own state.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(bound = "M: Model")]
pub(crate) struct Snapshot<M: Model> {
    pub(crate) model: M,
    pub(crate) state: FmiState,
    pub(crate) clock: Clock,
    pub(crate) start_time: f64,
    pub(crate) stop_time: Option<f64>,
}

/// The FMI interface an instance was created for (`fmuType` of `fmi2Instantiate`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Interface {
    CoSimulation,
    ModelExchange,
}

pub(crate) struct Instance<M: Model> {
    pub(crate) interface: Interface,
    pub(crate) standard: Standard,
    /// FMI 3.0: the table seen as FMI 3.0 variables (arrays, `time`); `None` for FMI 2.0.
    pub(crate) fmi3: Option<crate::fmi3::View>,
    pub(crate) logger: Logger,
    pub(crate) context: InstanceContext,
    pub(crate) state: FmiState,
    pub(crate) model: M,
    pub(crate) start_time: f64,
    pub(crate) stop_time: Option<f64>,
    pub(crate) clock: Clock,
    /// Strings handed out by the last `fmi2GetString`; valid until the next call.
    pub(crate) string_buffer: Vec<CString>,
    /// Addresses of the snapshots this instance created and has not freed.
    pub(crate) snapshots: Vec<usize>,
}

impl<M: Model> Drop for Instance<M> {
    fn drop(&mut self) {
        for &address in &self.snapshots {
            // SAFETY: every address in the list came from `Box::into_raw` when the
            // snapshot was stored, and leaves the list when the snapshot is freed.
            drop(unsafe { Box::from_raw(address as *mut Snapshot<M>) });
        }
    }
}

impl<M: Model> Instance<M> {
    pub(crate) fn snapshot(&self) -> Snapshot<M> {
        Snapshot {
            model: self.model.clone(),
            state: self.state,
            clock: self.clock,
            start_time: self.start_time,
            stop_time: self.stop_time,
        }
    }

    pub(crate) fn restore(&mut self, snapshot: Snapshot<M>) {
        self.model = snapshot.model;
        self.state = snapshot.state;
        self.clock = snapshot.clock;
        self.start_time = snapshot.start_time;
        self.stop_time = snapshot.stop_time;
    }
}

#[cfg(test)]
mod tests {
    use super::Clock;

    #[test]
    fn clock_does_not_drift() {
        let mut clock = Clock::starting_at(0.0);
        let mut naive = 0.0_f64;
        for _ in 0..1_000_000 {
            clock.advance(1e-3);
            naive += 1e-3;
        }
        assert_eq!(clock.now(), 1000.0);
        assert!((naive - 1000.0).abs() > 1e-10, "naive sum drifts: {naive}");
    }
}
