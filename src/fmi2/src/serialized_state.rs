//! The byte format of a serialized FMU state (`fmi2SerializeFMUstate`) and everything
//! checked before such bytes become a state again (`fmi2DeSerializeFMUstate`).
//!
//! ```text
//! offset  size  field
//! 0       8     magic "TWLKSTAT"
//! 8       4     format version (u32, little-endian), FORMAT_VERSION
//! 12      8     payload length n (u64, little-endian)
//! 20      n     payload: MessagePack of { guid, snapshot } (every f64 bit-exact, ±∞ too)
//! 20 + n  4     CRC-32 (IEEE) of bytes 0 .. 20 + n (u32, little-endian)
//! ```
//!
//! A buffer is refused, with a message saying why, unless all of these hold: the magic
//! and version match; the length field equals the buffer's length (no truncation, no
//! trailing bytes); the checksum matches (CRC-32 detects every single-byte, and every
//! burst of up to 32 bits, corruption); the payload parses completely; the GUID is this
//! FMU's; the glue's own fields are consistent (finite times, start ≤ now ≤ stop);
//! every variable of the table reads back a value its declaration allows (finite unless
//! declared to accept ±∞, inside `min`/`max`); and the model's own
//! [`crate::Model::check_restored`] accepts the rest (hidden fields, counters, lengths,
//! memory budgets). Parsing borrows from the buffer, so arbitrary bytes cannot make it
//! allocate more than their own size.

use crate::instance::Snapshot;
use crate::state::FmiState;
use crate::variables::VarKind;
use crate::{instant_tolerance, FmuError, Model, ModelInfo, RestoredState};

const MAGIC: &[u8; 8] = b"TWLKSTAT";
/// Bumped whenever the payload's layout changes; older states are then refused by name
/// (2: the MPC FMU's controller state carries the local model of a model set; 3: its
/// values carry the FMI 3.0 model matrices).
pub const FORMAT_VERSION: u32 = 3;
const HEADER_LEN: usize = 8 + 4 + 8;
const CRC_LEN: usize = 4;

fn refused(reason: impl std::fmt::Display) -> FmuError {
    FmuError::error(format!("serialized FMU state refused: {reason}"))
}

#[derive(serde::Serialize)]
#[serde(bound = "M: Model")]
struct Borrowed<'a, M: Model> {
    guid: &'a str,
    snapshot: &'a Snapshot<M>,
}

#[derive(serde::Deserialize)]
#[serde(bound = "M: Model")]
struct Owned<M: Model> {
    guid: String,
    snapshot: Snapshot<M>,
}

fn payload_of<M: Model>(guid: &str, snapshot: &Snapshot<M>) -> Result<Vec<u8>, FmuError> {
    rmp_serde::to_vec_named(&Borrowed { guid, snapshot })
        .map_err(|e| FmuError::error(format!("cannot serialise the FMU state: {e}")))
}

/// The bytes of `snapshot` in the format above.
pub(crate) fn encode<M: Model>(
    info: &ModelInfo,
    snapshot: &Snapshot<M>,
) -> Result<Vec<u8>, FmuError> {
    let payload = payload_of(&info.guid(), snapshot)?;
    let mut bytes = Vec::with_capacity(HEADER_LEN + payload.len() + CRC_LEN);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&payload);
    let crc = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    Ok(bytes)
}

/// The snapshot in `bytes`, after every check of the module documentation.
pub(crate) fn decode<M: Model>(info: &ModelInfo, bytes: &[u8]) -> Result<Snapshot<M>, FmuError> {
    if bytes.len() < HEADER_LEN + CRC_LEN {
        return Err(refused(format!(
            "{} bytes is shorter than the {}-byte frame",
            bytes.len(),
            HEADER_LEN + CRC_LEN
        )));
    }
    if &bytes[..8] != MAGIC {
        return Err(refused("it does not start with this FMU's state marker"));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(refused(format!(
            "format version {version}, this FMU reads version {FORMAT_VERSION}"
        )));
    }
    let declared = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let actual = (bytes.len() - HEADER_LEN - CRC_LEN) as u64;
    if declared != actual {
        return Err(refused(format!(
            "the payload is {declared} bytes by its header but {actual} bytes were given \
             (truncated, or trailing bytes)"
        )));
    }
    let (framed, crc) = bytes.split_at(bytes.len() - CRC_LEN);
    let stored = u32::from_le_bytes(crc.try_into().expect("4 bytes"));
    let computed = crc32fast::hash(framed);
    if stored != computed {
        return Err(refused(format!(
            "checksum mismatch (stored {stored:#010x}, computed {computed:#010x}): the bytes \
             were changed"
        )));
    }
    let payload = &framed[HEADER_LEN..];
    let parsed: Owned<M> = rmp_serde::from_slice(payload).map_err(refused)?;
    // The payload must be exactly what this FMU writes for the state it describes: no
    // bytes after its end, no alternative encodings of the same values.
    if payload_of(&parsed.guid, &parsed.snapshot)? != payload {
        return Err(refused(
            "the payload is not this FMU's encoding of the state it holds (trailing or \
             re-encoded bytes)",
        ));
    }
    let guid = info.guid();
    if parsed.guid != guid {
        return Err(refused(format!(
            "it comes from GUID {}, this FMU is {guid}",
            parsed.guid
        )));
    }
    check_glue_fields(&parsed.snapshot).map_err(refused)?;
    check_table_values(info, &parsed.snapshot.model).map_err(refused)?;
    let restored = RestoredState {
        start_time: parsed.snapshot.start_time,
        time: parsed.snapshot.clock.now(),
        initialized: match parsed.snapshot.state {
            FmiState::Instantiated | FmiState::InitializationMode => Some(false),
            FmiState::StepComplete
            | FmiState::StepFailed
            | FmiState::EventMode
            | FmiState::ContinuousTimeMode
            | FmiState::Terminated => Some(true),
            FmiState::Error => None,
        },
    };
    parsed
        .snapshot
        .model
        .check_restored(&restored)
        .map_err(refused)?;
    Ok(parsed.snapshot)
}

/// Times finite and in order: start ≤ now ≤ stop (within the instant tolerance).
fn check_glue_fields<M: Model>(s: &Snapshot<M>) -> Result<(), String> {
    let now = s.clock.now();
    if !(s.start_time.is_finite() && now.is_finite() && s.clock.is_finite()) {
        return Err(format!(
            "start time {} and time {now} must be finite",
            s.start_time
        ));
    }
    let tolerance = instant_tolerance(s.start_time, now);
    if now < s.start_time - tolerance {
        return Err(format!(
            "time {now} is before the start time {}",
            s.start_time
        ));
    }
    if let Some(stop) = s.stop_time {
        if !(stop.is_finite() && stop >= s.start_time) {
            return Err(format!(
                "stop time {stop} must be finite and ≥ the start time {}",
                s.start_time
            ));
        }
        if now > stop + tolerance {
            return Err(format!("time {now} is after the stop time {stop}"));
        }
    }
    if matches!(
        s.state,
        FmiState::Instantiated | FmiState::InitializationMode
    ) && now != s.start_time
    {
        return Err(format!(
            "time {now} differs from the start time {} before initialisation",
            s.start_time
        ));
    }
    Ok(())
}

/// Every variable of the table (of both views) reads back a value its declaration allows.
fn check_table_values<M: Model>(info: &ModelInfo, model: &M) -> Result<(), String> {
    for var in info.all_variables() {
        let name = var.name;
        match var.kind {
            VarKind::Real {
                min,
                max,
                accepts_infinity,
                ..
            } => {
                let v = model
                    .get_real(var.vr)
                    .ok_or_else(|| format!("`{name}` cannot be read"))?;
                if v.is_nan() || (v.is_infinite() && !accepts_infinity) {
                    return Err(format!("`{name}` = {v} must be a finite number"));
                }
                if min.is_some_and(|m| v < m) || max.is_some_and(|m| v > m) {
                    return Err(format!("`{name}` = {v} is outside its declared range"));
                }
            }
            VarKind::Integer { min, max, .. } => {
                let v = model
                    .get_integer(var.vr)
                    .ok_or_else(|| format!("`{name}` cannot be read"))?;
                if min.is_some_and(|m| v < m) || max.is_some_and(|m| v > m) {
                    return Err(format!("`{name}` = {v} is outside its declared range"));
                }
            }
            VarKind::Boolean { .. } => {
                model
                    .get_boolean(var.vr)
                    .ok_or_else(|| format!("`{name}` cannot be read"))?;
            }
            VarKind::String { .. } => {
                model
                    .get_string(var.vr)
                    .ok_or_else(|| format!("`{name}` cannot be read"))?;
            }
        }
    }
    Ok(())
}
