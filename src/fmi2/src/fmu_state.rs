//! FMU state: get, set, free, serialise and restore snapshots. The FMU-state and
//! instance handles of FMI 2.0 and 3.0 are both opaque `void*`, so both versions'
//! exports forward here.
//!
//! # Safety
//! As in [`crate::guard`]: pointers other than the instance come from the host, are
//! checked for NULL and must otherwise be valid for the sizes the standard specifies.

use crate::guard::{guarded, out, slice, slice_mut};
use crate::instance::{Instance, Snapshot};
use crate::serialized_state;
use crate::state::Call;
use crate::sys;
use crate::{FmuError, Model};

/// The snapshot behind `state`, if this instance created it and has not freed it. The
/// borrow ends with the borrow of the instance, which owns the snapshot.
fn owned_snapshot<M: Model>(
    inst: &Instance<M>,
    state: sys::fmi2FMUstate,
) -> Result<&Snapshot<M>, FmuError> {
    let address = state as usize;
    if state.is_null() || !inst.snapshots.contains(&address) {
        return Err(FmuError::error(
            "FMUstate is NULL or was not created by this instance (or was freed)",
        ));
    }
    // SAFETY: the address is in the instance's list of live snapshots, each made by
    // `Box::into_raw` in `store_snapshot` and removed from the list when freed.
    Ok(unsafe { &*(address as *const Snapshot<M>) })
}

fn store_snapshot<M: Model>(inst: &mut Instance<M>, snapshot: Snapshot<M>) -> sys::fmi2FMUstate {
    let ptr = Box::into_raw(Box::new(snapshot));
    inst.snapshots.push(ptr as usize);
    ptr.cast()
}

/// `fmi2GetFMUstate`: a new snapshot, or an update of `*state` if it is one of ours.
///
/// # Safety
/// See the module documentation.
pub unsafe fn get_fmu_state<M: Model>(
    c: sys::fmi2Component,
    state: *mut sys::fmi2FMUstate,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::GetFmuState, |inst| {
        // SAFETY: the module contract: `state` is NULL or a valid out-pointer.
        let slot = unsafe { out(state, "FMUstate (the out-pointer)") }?;
        let snapshot = inst.snapshot();
        if inst.snapshots.contains(&(*slot as usize)) {
            // SAFETY: listed, so a live snapshot owned by this instance, which is
            // borrowed mutably here: no other reference to the snapshot exists.
            unsafe { *slot.cast::<Snapshot<M>>() = snapshot };
        } else {
            *slot = store_snapshot(inst, snapshot);
        }
        Ok(())
    })
}

/// `fmi2SetFMUstate`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn set_fmu_state<M: Model>(
    c: sys::fmi2Component,
    state: sys::fmi2FMUstate,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SetFmuState, |inst| {
        let snapshot = owned_snapshot(inst, state)?.clone();
        inst.restore(snapshot);
        Ok(())
    })
}

/// `fmi2FreeFMUstate`: frees `*state` and sets it to NULL.
///
/// # Safety
/// See the module documentation.
pub unsafe fn free_fmu_state<M: Model>(
    c: sys::fmi2Component,
    state: *mut sys::fmi2FMUstate,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::FreeFmuState, |inst| {
        // SAFETY: the module contract: `state` is NULL or a valid out-pointer.
        let Some(slot) = (unsafe { state.as_mut() }) else {
            return Ok(()); // nothing to free
        };
        if slot.is_null() {
            return Ok(());
        }
        owned_snapshot(inst, *slot)?;
        let address = *slot as usize;
        inst.snapshots.retain(|&a| a != address);
        // SAFETY: it was listed (checked above), so it came from `Box::into_raw` and is
        // reclaimed once: it has just left the list.
        drop(unsafe { Box::from_raw(address as *mut Snapshot<M>) });
        *slot = std::ptr::null_mut();
        Ok(())
    })
}

/// `fmi2SerializedFMUstateSize`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn serialized_fmu_state_size<M: Model>(
    c: sys::fmi2Component,
    state: sys::fmi2FMUstate,
    size: *mut usize,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SerializedFmuStateSize, |inst| {
        // SAFETY: the module contract: `size` is NULL or a valid out-pointer.
        let size = unsafe { out(size, "size") }?;
        *size = serialized_state::encode(inst.context.info, owned_snapshot(inst, state)?)?.len();
        Ok(())
    })
}

/// `fmi2SerializeFMUstate`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn serialize_fmu_state<M: Model>(
    c: sys::fmi2Component,
    state: sys::fmi2FMUstate,
    buffer: *mut sys::fmi2Byte,
    size: usize,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::SerializeFmuState, |inst| {
        let bytes = serialized_state::encode(inst.context.info, owned_snapshot(inst, state)?)?;
        if size < bytes.len() {
            return Err(FmuError::error(format!(
                "buffer of {size} bytes is too small for the {} bytes of the state \
                 (ask fmi2SerializedFMUstateSize)",
                bytes.len()
            )));
        }
        // SAFETY: the module contract: `buffer.cast::<u8>()` is NULL or has `bytes.len()` writable elements.
        let out = unsafe { slice_mut(buffer.cast::<u8>(), bytes.len(), "serializedState") }?;
        out.copy_from_slice(&bytes);
        Ok(())
    })
}

/// `fmi2DeSerializeFMUstate`.
///
/// # Safety
/// See the module documentation.
pub unsafe fn deserialize_fmu_state<M: Model>(
    c: sys::fmi2Component,
    buffer: *const sys::fmi2Byte,
    size: usize,
    state: *mut sys::fmi2FMUstate,
) -> sys::fmi2Status {
    guarded::<M>(c, Call::DeserializeFmuState, |inst| {
        // SAFETY: the module contract: `buffer.cast::<u8>()` is NULL or has `size` readable elements.
        let bytes = unsafe { slice(buffer.cast::<u8>(), size, "serializedState") }?;
        // SAFETY: the module contract: `state` is NULL or a valid out-pointer.
        let slot = unsafe { out(state, "FMUstate (the out-pointer)") }?;
        let snapshot = serialized_state::decode::<M>(inst.context.info, bytes)?;
        *slot = store_snapshot(inst, snapshot);
        Ok(())
    })
}
