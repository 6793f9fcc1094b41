//! A round of whole lines: the read buffer it is read into and how it is split for two
//! threads.

use super::lines::line_count;
use super::CSV_LINE_MAX_BYTES;

/// How a round is parsed: its whole lines, split for two threads or not.
#[derive(Clone, Copy)]
pub(super) struct Plan {
    /// Bytes of whole lines.
    pub(super) whole_len: usize,
    /// Whether another round follows (so the next is read while this one is parsed).
    pub(super) more: bool,
    /// Parsed in two halves, split at `cut`, of `len_a` and `len_b` lines (else in one
    /// of `len_a` lines).
    pub(super) parallel: bool,
    pub(super) cut: usize,
    pub(super) len_a: usize,
    pub(super) len_b: usize,
}

impl Plan {
    /// The plan of `buf`'s round: the calling thread's half is `share` of it if it also
    /// reads the next round.
    pub(super) fn new(buf: &ReadBuf, parallel_min: usize, share: f64) -> Plan {
        let whole_len = if buf.eof {
            buf.filled
        } else {
            memchr::memrchr(b'\n', &buf.data[..buf.filled]).map_or(0, |k| k + 1)
        };
        let more = !buf.eof && buf.error.is_none() && buf.filled - whole_len <= CSV_LINE_MAX_BYTES;
        let whole = &buf.data[..whole_len];
        let parallel = !whole.is_empty() && parallel_min <= whole.len();
        let cut = if parallel {
            let share = if more { share } else { 0.5 };
            let mid = (whole.len() as f64 * share) as usize;
            memchr::memchr(b'\n', &whole[mid..]).map_or(whole.len(), |k| mid + k + 1)
        } else {
            whole.len()
        };
        Plan {
            whole_len,
            more,
            parallel,
            cut,
            len_a: line_count(&whole[..cut]),
            len_b: line_count(&whole[cut..]),
        }
    }
}

/// A read buffer: `filled` bytes of `data` valid (the partial line carried from the
/// round before, then what was read); zeroed when it grows only (not every round).
#[derive(Default)]
pub(super) struct ReadBuf {
    pub(super) data: Vec<u8>,
    pub(super) filled: usize,
    /// The reader is at its end.
    pub(super) eof: bool,
    /// The read failed (named after the rows read before it).
    pub(super) error: Option<std::io::Error>,
}

impl ReadBuf {
    /// Start over with the partial line `tail` of the round before.
    pub(super) fn carry(&mut self, tail: &[u8]) {
        if self.data.len() < tail.len() {
            self.data.resize(tail.len(), 0);
        }
        self.data[..tail.len()].copy_from_slice(tail);
        self.filled = tail.len();
    }

    /// Read at least `block` more bytes (a line longer than a block needs several
    /// rounds), unless the reader ends or fails first.
    pub(super) fn fill(&mut self, reader: &mut impl std::io::Read, block: usize) {
        let target = self.filled + block;
        if self.data.len() < target {
            self.data.resize(target, 0);
        }
        while !self.eof && self.error.is_none() && self.filled < target {
            match reader.read(&mut self.data[self.filled..target]) {
                Ok(0) => self.eof = true,
                Ok(n) => self.filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => self.error = Some(e),
            }
        }
    }
}
