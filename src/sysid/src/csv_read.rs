//! The streaming CSV reader behind [`crate::Dataset::from_csv`] (fmpy's result format:
//! a header of names, quoted or not, first column `time`, one row per sample).
//!
//! Written for this one format rather than on the `csv` crate, for these reasons:
//!
//! * **Bounds.** The `csv` crate grows a record without limit: a 1 GB file with no
//!   newline (or of NUL bytes) becomes a 1 GB record, and then a 1 GB error message.
//!   Here a line longer than [`CSV_LINE_MAX_BYTES`] is an error as soon as it is seen,
//!   memory is two read buffers (each ≤ 1 MiB + 256 kiB + [`BLOCK`]), the parsed
//!   columns (before a round is parsed, room is reserved for a row per line of it, or
//!   fewer if its bytes cannot hold as many: a row has the header's commas and a byte
//!   per field read; beyond the rows that is at most 4 bytes per byte of a round, never
//!   written) and the times of at most half a round's rows (see below), and quotes of
//!   bad input in messages are cut ([`twolink_lti::message::excerpt_bytes`]).
//! * **Speed.** Only the `time` column and the requested columns are converted, fields
//!   are split in place on the byte buffer (no per-record trimming copy, no UTF-8
//!   validation of whole records): 1 M rows of 5 columns parse in about a quarter of
//!   the time the `csv` crate took (BENCHMARKS.md, Identification). A plain row (no
//!   quote, no space, numbers only) is read in one pass (`parse_row_fast`); any other
//!   row takes the general path, so values and error messages are those of the general
//!   path either way (tested). Line ends are found by `memchr` (SIMD).
//! * **Two threads.** The data rows are read in rounds of [`BLOCK`] bytes of whole
//!   lines, each split at a line end near its middle (see below) and parsed as two
//!   halves on two threads straight into the final columns, each half at its offset
//!   (its lines counted first by `memchr`; blank lines leave a gap, closed after the
//!   round). Each half checks its own times (increasing, uniform); the first row of the
//!   second half is checked by the calling thread against the first half's last, and so
//!   are all the second half's rows in the first round, before the sample time is
//!   known. The calling thread then merges the halves in file order, so a half stops at
//!   its first bad line and the file's first bad line is the one named, exactly as a
//!   plain scan would (tested with rounds of a few bytes). While the second half is
//!   parsed, the calling thread reads the next round into the other buffer (and counts
//!   its lines), then parses the first half, made smaller by what the read took in the
//!   rounds before; a read error is named after the rows read before it (tested).
//!
//! Floats are parsed directly on the bytes, correctly rounded (the same f64 as
//! `str::parse::<f64>`, checked in the tests, so every value round-trips bit for bit
//! with what `twolink simulate` writes): plain decimals by the exact fast path of
//! [`decimal`], anything else by `fast-float2` (Lemire's fast_float algorithm). With
//! std's parser each field first needs a UTF-8 check, and the two together cost about
//! twice as much per value.

mod decimal;

use crate::SysidError;
use twolink_lti::message::{excerpt, excerpt_bytes, EXCERPT_MAX_CHARS};

/// Longest line read (bytes, newline excluded): 1 MiB. An fmpy result row of the arm's
/// 20 columns is ~400 bytes; a header of 20 000 long variable names still fits.
pub const CSV_LINE_MAX_BYTES: usize = 1 << 20;

/// Largest magnitude of a value accepted for identification: 1e100. The R factor sums
/// products of lagged values over every sample, and the metrics take determinants of
/// error covariances; values beyond 1e100 (squares beyond 1e200) would overflow f64 in
/// those sums, and then nalgebra's SVD — which iterates until convergence — never ends.
/// No physical signal in any unit system comes near this.
pub const VALUE_MAX_ABS: f64 = 1e100;

/// Bytes read per refill of the line buffer.
const CHUNK: usize = 256 << 10;

/// Bytes of whole lines parsed per round, in two halves on two threads: large enough
/// that a round's thread start is nothing beside its parse (~12 ms of CPU), small enough
/// that the read buffer adds little to the peak memory (the file is never held).
const BLOCK: usize = 4 << 20;

/// Below this many bytes of whole lines a round is parsed on the calling thread alone.
const PARALLEL_MIN: usize = 64 << 10;

/// Rows allocated at most from a size estimate before any are read (the columns then
/// grow by doubling): a file of blank lines or one short row followed by padding must
/// not reserve memory for rows that do not exist.
const ROW_ESTIMATE_MAX: usize = 1 << 20;

/// Lines of a byte stream, each borrowed from one buffer (no copy per line).
pub(crate) struct Lines<R> {
    reader: R,
    buf: Vec<u8>,
    start: usize,
    end: usize,
    eof: bool,
    /// 1-based number of the line last returned.
    line: u64,
}

/// A line longer than [`CSV_LINE_MAX_BYTES`] (its 1-based number) or a read error.
pub(crate) enum LineError {
    TooLong(u64),
    Io(std::io::Error),
}

impl<R: std::io::Read> Lines<R> {
    pub fn new(reader: R) -> Self {
        Lines {
            reader,
            buf: Vec::new(),
            start: 0,
            end: 0,
            eof: false,
            line: 0,
        }
    }

    /// The next line without its `\n` (and `\r`), with its 1-based number.
    pub fn next_line(&mut self) -> Result<Option<(u64, &[u8])>, LineError> {
        loop {
            let pending = &self.buf[self.start..self.end];
            let found = memchr::memchr(b'\n', pending);
            let take = match found {
                Some(pos) => Some((pos, pos + 1)),
                None if self.eof && !pending.is_empty() => Some((pending.len(), pending.len())),
                None if self.eof => return Ok(None),
                None => None,
            };
            if let Some((len, consumed)) = take {
                if len > CSV_LINE_MAX_BYTES {
                    return Err(LineError::TooLong(self.line + 1));
                }
                let s = self.start;
                self.start += consumed;
                self.line += 1;
                let mut line = &self.buf[s..s + len];
                if let [head @ .., b'\r'] = line {
                    line = head;
                }
                return Ok(Some((self.line, line)));
            }
            if pending.len() > CSV_LINE_MAX_BYTES {
                return Err(LineError::TooLong(self.line + 1));
            }
            // Keep the partial line, then read more after it.
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
            if self.buf.len() < self.end + CHUNK {
                self.buf.resize(self.end + CHUNK, 0);
            }
            match self.reader.read(&mut self.buf[self.end..]) {
                Ok(0) => self.eof = true,
                Ok(n) => self.end += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(LineError::Io(e)),
            }
        }
    }
}

impl<R> Lines<R> {
    /// The reader, the bytes read but not returned as lines, the number of the last
    /// line returned and whether the reader is at its end: to go on reading by blocks.
    pub fn into_rest(self) -> (R, Vec<u8>, u64, bool) {
        let mut buf = self.buf;
        buf.truncate(self.end);
        buf.drain(..self.start);
        (self.reader, buf, self.line, self.eof)
    }
}

/// Split `line` at the commas outside double quotes into `fields` (byte ranges).
pub(crate) fn split_fields(line: &[u8], fields: &mut Vec<(usize, usize)>) {
    fields.clear();
    let mut start = 0;
    let mut quoted = false;
    for (i, &b) in line.iter().enumerate() {
        match b {
            b'"' => quoted = !quoted,
            b',' if !quoted => {
                fields.push((start, i));
                start = i + 1;
            }
            _ => {}
        }
    }
    fields.push((start, line.len()));
}

/// A field without surrounding whitespace and, if quoted, without its quotes.
fn unquote(field: &[u8]) -> &[u8] {
    let f = field.trim_ascii();
    match f {
        [b'"', inner @ .., b'"'] => inner.trim_ascii(),
        _ => f,
    }
}

/// A decimal number, correctly rounded (the value `str::parse::<f64>` gives, checked by
/// the tests), or `None` unless the whole field is one. `inf`/`nan` parse (and are then
/// refused as non-finite by name).
#[inline]
pub(crate) fn parse_f64(text: &[u8]) -> Option<f64> {
    match decimal::parse_decimal_prefix(text) {
        Some((v, len)) if len == text.len() => Some(v),
        _ => fast_float2::parse::<f64, _>(text).ok(),
    }
}

/// The number at the start of `text` and its length (0 if none), as
/// `fast_float2::parse_partial` gives it, by the exact fast path when it applies.
#[inline]
fn parse_f64_prefix(text: &[u8]) -> Option<(f64, usize)> {
    decimal::parse_decimal_prefix(text).or_else(|| fast_float2::parse_partial::<f64, _>(text).ok())
}

/// The fast path of a data row (the first `row_len` bytes of `with_tail`, the rest is
/// what follows it in the buffer): the time and the requested fields parsed in one pass
/// over the line, each number followed directly by `,` (or the line's end for the last
/// column), into `values` (inputs then outputs, by `slot`). Returns the time, or `None`
/// for anything else — a quote, whitespace around a number, a bad or missing field, a
/// value refused by the range checks — and the caller then reads the row by the general
/// path ([`split_fields`], `unquote`, the checks), which gives the same values for the
/// rows this one accepts and the precise error for the others. Worth it because the
/// general path splits the line first and then scans every field again: one pass here is
/// about half the per-row cost on 1 M rows.
#[inline]
fn parse_row_fast(
    with_tail: &[u8],
    row_len: usize,
    slot: &[Option<usize>],
    values: &mut [f64],
) -> Option<f64> {
    let text = &with_tail[..row_len];
    let last = slot.len() - 1;
    let mut pos = 0;
    let mut time = 0.0;
    for (c, &target) in slot.iter().enumerate() {
        let rest = &text[pos..];
        if c == 0 || target.is_some() {
            // Parsed on the buffer past the row's end, so the number fast path's
            // 8-byte reads reach the row's last field too; a number ends at the line
            // end (`\r`, `\n`), and one that would not is left to the general path.
            let (v, len) = parse_f64_prefix(&with_tail[pos..])?;
            if len == 0 || pos + len > row_len || !v.is_finite() || v.abs() > VALUE_MAX_ABS {
                return None; // the general path names the error
            }
            match target {
                Some(k) => values[k] = v,
                None => time = v,
            }
            pos += len;
        } else {
            // An unread field: skip to its comma; a quote may hide a comma, so leave
            // quoted fields to the general path.
            match memchr::memchr2(b',', b'"', rest) {
                Some(k) if rest[k] == b',' => pos += k,
                Some(_) => return None,
                None => pos = text.len(),
            }
        }
        if c == last {
            return (pos == text.len()).then_some(time);
        }
        if text.get(pos) != Some(&b',') {
            return None;
        }
        pos += 1;
    }
    None
}

/// A header name: unquoted, `""` unescaped.
fn header_name(field: &[u8]) -> String {
    String::from_utf8_lossy(unquote(field)).replace("\"\"", "\"")
}

/// The requested columns read from a CSV, column-major.
pub(crate) struct Columns {
    pub t0: f64,
    pub t_last: f64,
    pub rows: usize,
    /// One buffer per side (inputs, outputs), see [`ColumnBuffer`].
    pub u: ColumnBuffer,
    pub y: ColumnBuffer,
}

/// Read `time` and the columns `inputs`, `outputs` from `reader`. `origin` names the
/// source in errors; `byte_len` is the stream's length when known (0 if not), used to
/// size the columns once.
pub(crate) fn read_columns<R: std::io::Read>(
    reader: R,
    origin: &str,
    inputs: &[&str],
    outputs: &[&str],
    byte_len: u64,
) -> Result<Columns, SysidError> {
    read_columns_with(
        reader,
        origin,
        inputs,
        outputs,
        byte_len,
        true,
        (BLOCK, PARALLEL_MIN),
    )
}

/// [`read_columns`]; `fast_rows` = false reads every row by the general path only (the
/// tests check that the fast path changes nothing, values or errors).
fn read_columns_with<R: std::io::Read>(
    reader: R,
    origin: &str,
    inputs: &[&str],
    outputs: &[&str],
    byte_len: u64,
    fast_rows: bool,
    (block, parallel_min): (usize, usize),
) -> Result<Columns, SysidError> {
    let mut lines = Lines::new(reader);
    let line_err = |e: LineError| match e {
        LineError::TooLong(line) => line_too_long(origin, line),
        LineError::Io(source) => SysidError::Io {
            path: origin.to_string(),
            source,
        },
    };
    let mut fields: Vec<(usize, usize)> = Vec::new();

    // Header: the first line that is not blank (a UTF-8 byte-order mark is dropped).
    let header: Vec<String> = loop {
        match lines.next_line().map_err(line_err)? {
            None => {
                return Err(SysidError::Csv {
                    path: origin.to_string(),
                    line: 1,
                    message: "no header line (the file is empty)".into(),
                })
            }
            Some((_, l)) if l.trim_ascii().is_empty() => continue,
            Some((_, l)) => {
                let l = l.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(l);
                split_fields(l, &mut fields);
                break fields.iter().map(|&(a, b)| header_name(&l[a..b])).collect();
            }
        }
    };
    if header.first().map(String::as_str) != Some("time") {
        return Err(SysidError::NoTimeColumn {
            path: origin.to_string(),
            found: excerpt(header.first().map_or("", String::as_str), EXCERPT_MAX_CHARS),
        });
    }
    if inputs.is_empty() && outputs.is_empty() {
        return Err(SysidError::InvalidOption(
            "no input or output columns were requested".into(),
        ));
    }
    let requested: Vec<&str> = inputs.iter().chain(outputs.iter()).copied().collect();
    if let Some((_, dup)) = requested
        .iter()
        .enumerate()
        .find(|(k, n)| requested[..*k].contains(n))
    {
        return Err(SysidError::InvalidOption(format!(
            "column `{dup}` is requested more than once among the inputs and outputs"
        )));
    }
    if requested.contains(&"time") {
        // Field 0 is read as the clock (checked increasing and uniform); as a signal it
        // would be a ramp that no linear time-invariant model of the data contains.
        return Err(SysidError::InvalidOption(
            "`time` is the sample clock (the first column), not a signal: it cannot be an \
             input or an output"
                .into(),
        ));
    }
    // slot[c] = Some(k): field c holds requested column k (inputs first, then outputs).
    let mut slot: Vec<Option<usize>> = vec![None; header.len()];
    for (k, name) in requested.iter().enumerate() {
        let c = header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| SysidError::MissingColumn {
                path: origin.to_string(),
                column: name.to_string(),
                available: excerpt(&header.join(", "), 5 * EXCERPT_MAX_CHARS),
            })?;
        slot[c] = Some(k);
    }
    let nu = inputs.len();
    // A row has the header's fields, so its commas, and at least a byte in each field
    // read (the time and the requested columns), then its line end.
    let fields_read = (0..header.len())
        .filter(|&c| c == 0 || slot[c].is_some())
        .count();
    let rows = RowReader {
        origin,
        header: &header,
        slot: &slot,
        fast_rows,
        row_bytes_min: header.len() + fields_read,
    };
    let mut columns = ColumnAssembler {
        origin,
        byte_len,
        u: ColumnBuffer::new(nu, 0),
        y: ColumnBuffer::new(requested.len() - nu, 0),
        sized: false,
        checks: TimeChecks::default(),
    };

    // The data rows: blocks of whole lines, each parsed in two halves on two threads
    // straight into the columns (each half at its offset, reserved from its count of
    // lines), then merged in order (so the first bad line is the one reported, as in a
    // plain scan). Two read buffers: while the second half of a round is parsed, the
    // calling thread reads the next round into the other buffer, then parses the first
    // half, made smaller by the time the read took in the rounds before (where a round
    // is split changes no value and no error: every row is read alone).
    let (mut reader, rest, mut line, eof) = lines.into_rest();
    let mut cur = ReadBuf {
        filled: rest.len(),
        data: rest,
        eof,
        error: None,
    };
    let mut next = ReadBuf::default();
    cur.fill(&mut reader, block);
    // The calling thread's share of a round's bytes when it also reads the next: set
    // from the times of the rounds before so that both threads end together (smoothed).
    let mut share = 0.45f64;
    // What the two halves leave to merge, reused every round.
    let mut halves = (HalfRows::default(), HalfRows::default());
    let mut plan = Plan::new(&cur, parallel_min, share);
    loop {
        let p = plan;
        let tail = &cur.data[p.whole_len..cur.filled];
        // Read and plan the next round now unless this one is the last (the end, a read
        // error or a partial line beyond the limit: the error is named after this
        // round's rows).
        let mut next_plan = None;
        let mut read_next = || {
            let start = std::time::Instant::now();
            if p.more {
                next.carry(tail);
                next.fill(&mut reader, block);
                next_plan = Some(Plan::new(&next, parallel_min, share));
            }
            start.elapsed().as_secs_f64()
        };
        let whole = &cur.data[..p.whole_len];
        let (a, b) = (&mut halves.0, &mut halves.1);
        if p.parallel {
            let (first, second) = whole.split_at(p.cut);
            // Room for a row per line, but no more than the bytes can hold.
            let (len_a, len_b) = (rows.room(first, p.len_a), rows.room(second, p.len_b));
            columns.reserve(whole, len_a + len_b);
            let checks = columns.checks;
            // The second half follows rows not checked yet: it leaves its first row's
            // checks to the merge, and checks the rest itself once the sample time is
            // known (from the rounds before).
            let after = Checks::After((checks.n >= 2).then_some(checks.ts));
            let (mut cols_a, mut cols_b) = columns.regions(len_a, len_b);
            let second_line = line + 1 + p.len_a as u64;
            let (joined, read_secs, a_secs) = std::thread::scope(|scope| {
                let b = scope.spawn(|| {
                    let start = std::time::Instant::now();
                    rows.parse(second, second_line, &mut cols_b, after, b);
                    start.elapsed().as_secs_f64()
                });
                let read_secs = read_next();
                let start = std::time::Instant::now();
                rows.parse(first, line + 1, &mut cols_a, Checks::From(checks), a);
                let parse_a = start.elapsed().as_secs_f64();
                (b.join(), read_secs, parse_a)
            });
            let b_secs = joined.unwrap_or_else(|p| std::panic::resume_unwind(p));
            if p.more && !second.is_empty() && a_secs > 0.0 && b_secs > 0.0 {
                // Seconds per byte of each thread's parse and of the read: the calling
                // thread's x bytes of W end with the other's if r W + ra x = rb (W - x).
                let (ra, rb) = (a_secs / first.len() as f64, b_secs / second.len() as f64);
                let r = read_secs / whole.len() as f64;
                let target = ((rb - r) / (ra + rb)).clamp(0.25, 0.6);
                share = 0.5 * share + 0.5 * target;
            }
            columns.merge(a)?;
            columns.merge(b)?;
            columns.commit(a.rows, len_a, b.rows);
            line = b.last_line;
        } else {
            if !whole.is_empty() {
                let len = rows.room(whole, p.len_a);
                columns.reserve(whole, len);
                let checks = Checks::From(columns.checks);
                let (mut cols, _) = columns.regions(len, 0);
                rows.parse(whole, line + 1, &mut cols, checks, a);
                columns.merge(a)?;
                columns.commit(a.rows, len, 0);
                line = a.last_line;
            }
            read_next();
        }
        if let Some(source) = cur.error.take() {
            return Err(SysidError::Io {
                path: origin.to_string(),
                source,
            });
        }
        if cur.eof {
            break;
        }
        match next_plan {
            Some(next_plan) => plan = next_plan,
            None => return Err(line_too_long(origin, line + 1)),
        }
        std::mem::swap(&mut cur, &mut next);
    }
    columns.finish()
}

/// How a round is parsed: its whole lines, split for two threads or not.
#[derive(Clone, Copy)]
struct Plan {
    /// Bytes of whole lines.
    whole_len: usize,
    /// Whether another round follows (so the next is read while this one is parsed).
    more: bool,
    /// Parsed in two halves, split at `cut`, of `len_a` and `len_b` lines (else in one
    /// of `len_a` lines).
    parallel: bool,
    cut: usize,
    len_a: usize,
    len_b: usize,
}

impl Plan {
    /// The plan of `buf`'s round: the calling thread's half is `share` of it if it also
    /// reads the next round.
    fn new(buf: &ReadBuf, parallel_min: usize, share: f64) -> Plan {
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
struct ReadBuf {
    data: Vec<u8>,
    filled: usize,
    /// The reader is at its end.
    eof: bool,
    /// The read failed (named after the rows read before it).
    error: Option<std::io::Error>,
}

impl ReadBuf {
    /// Start over with the partial line `tail` of the round before.
    fn carry(&mut self, tail: &[u8]) {
        if self.data.len() < tail.len() {
            self.data.resize(tail.len(), 0);
        }
        self.data[..tail.len()].copy_from_slice(tail);
        self.filled = tail.len();
    }

    /// Read at least `block` more bytes (a line longer than a block needs several
    /// rounds), unless the reader ends or fails first.
    fn fill(&mut self, reader: &mut impl std::io::Read, block: usize) {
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

/// Lines in `text` (the last may have no line end).
fn line_count(text: &[u8]) -> usize {
    memchr::memchr_iter(b'\n', text).count() + usize::from(text.last().is_some_and(|&b| b != b'\n'))
}

/// Length of the first line of `text` that is not blank (without its line end): the
/// file's first data row, which sizes the columns.
fn first_row_len(text: &[u8]) -> Option<usize> {
    text.split(|&b| b == b'\n')
        .map(|l| l.strip_suffix(b"\r").unwrap_or(l))
        .find(|l| !l.trim_ascii().is_empty())
        .map(<[u8]>::len)
}

/// The error of a line longer than [`CSV_LINE_MAX_BYTES`].
fn line_too_long(origin: &str, line: u64) -> SysidError {
    SysidError::Csv {
        path: origin.to_string(),
        line,
        message: format!(
            "the line is longer than {CSV_LINE_MAX_BYTES} bytes (the limit); \
             is this a CSV file?"
        ),
    }
}

/// What a data row is read with: the header and where each requested column is.
struct RowReader<'a> {
    origin: &'a str,
    header: &'a [String],
    /// `slot[c] = Some(k)`: field c holds requested column k (inputs first, then outputs).
    slot: &'a [Option<usize>],
    /// false: every row by the general path (the tests compare the two).
    fast_rows: bool,
    /// Fewest bytes of a row and its line end (the last line may have no line end).
    row_bytes_min: usize,
}

/// What a half round leaves to the merge (its rows are already in the columns). Kept
/// from round to round (cleared, not freed), so its memory is touched once.
#[derive(Default)]
struct HalfRows {
    /// Rows written, from the start of the half's column slices.
    rows: usize,
    /// Time and line of the leading rows whose time checks are left to the merge (none,
    /// the first, or every row: see [`Checks`]).
    deferred: Vec<(f64, u64)>,
    /// The checks run on this thread, their state after the half's last row.
    checks: Option<TimeChecks>,
    /// Number of the last line looked at.
    last_line: u64,
    /// The bad line that ended the run, if one did (its time already checked unless
    /// that check is left to the merge too).
    stop: Option<BadRow>,
}

/// How a half checks its times.
#[derive(Clone, Copy)]
enum Checks {
    /// Its rows follow the rows these checks have seen: every row is checked here.
    From(TimeChecks),
    /// Its rows follow rows not checked yet (the other half's): the first row's check is
    /// left to the merge, the others' too unless the sample time is known (`Some`).
    After(Option<f64>),
}

/// A bad line. `time`: its time and line number when the time field itself parsed —
/// a plain scan checks the time (increasing, uniform) before the other fields, so those
/// checks come first in the merge too.
struct BadRow {
    error: SysidError,
    time: Option<(f64, u64)>,
}

impl RowReader<'_> {
    /// Most rows `text` of `lines` lines can hold: no more than its lines, nor than
    /// its bytes can hold (so a file of blank lines reserves no room per byte).
    fn room(&self, text: &[u8], lines: usize) -> usize {
        lines.min((text.len() + 1) / self.row_bytes_min)
    }

    /// One field as a value, or its error (not a number, not finite, out of range).
    fn value(&self, field: &[u8], c: usize, line: u64) -> Result<f64, SysidError> {
        let (origin, header) = (self.origin, self.header);
        let text = unquote(field);
        let value = parse_f64(text).ok_or_else(|| SysidError::NotNumeric {
            path: origin.to_string(),
            line,
            column: header[c].clone(),
            text: excerpt_bytes(field, EXCERPT_MAX_CHARS),
        })?;
        if !value.is_finite() {
            return Err(SysidError::NonFinite {
                path: origin.to_string(),
                line,
                column: header[c].clone(),
                value,
            });
        }
        if value.abs() > VALUE_MAX_ABS {
            return Err(SysidError::OutOfRange {
                what: format!("{origin}: line {line}, column `{}`", header[c]),
                value,
            });
        }
        Ok(value)
    }

    /// Parse the lines of `text` (whole lines; the first is line `first_line`) into
    /// `cols` (one slice per requested column, inputs then outputs, room for a row per
    /// line), with the time checks as `checks` says; `out` is overwritten.
    fn parse(
        &self,
        text: &[u8],
        first_line: u64,
        cols: &mut [&mut [f64]],
        checks: Checks,
        out: &mut HalfRows,
    ) {
        out.rows = 0;
        out.deferred.clear();
        out.last_line = first_line - 1;
        out.stop = None;
        let (mut own, known_ts) = match checks {
            Checks::From(c) => (Some(c), None),
            Checks::After(ts) => (None, ts),
        };
        let mut values = vec![0.0f64; cols.len()];
        let mut fields: Vec<(usize, usize)> = Vec::new();
        let mut pos = 0;
        while pos < text.len() {
            let end = memchr::memchr(b'\n', &text[pos..]).map_or(text.len(), |k| pos + k);
            let row_start = pos;
            let mut row = &text[pos..end];
            pos = end + 1;
            out.last_line += 1;
            let line = out.last_line;
            if row.len() > CSV_LINE_MAX_BYTES {
                out.stop = Some(BadRow {
                    error: line_too_long(self.origin, line),
                    time: None,
                });
                break;
            }
            if let [head @ .., b'\r'] = row {
                row = head;
            }
            if row.trim_ascii().is_empty() {
                continue; // blank line
            }
            match self.row(row, &text[row_start..], line, &mut values, &mut fields) {
                Ok(t) => {
                    match own.as_mut() {
                        Some(c) => {
                            if let Err(error) = c.check(self.origin, t, line) {
                                out.stop = Some(BadRow { error, time: None });
                                break;
                            }
                        }
                        None => {
                            out.deferred.push((t, line));
                            // Once the merge has checked this row against the rows
                            // before, the next ones follow it (any row past the second:
                            // only the step is checked).
                            own = known_ts.map(|ts| TimeChecks {
                                n: 2,
                                t0: t,
                                t_prev: t,
                                ts,
                            });
                        }
                    }
                    for (column, &v) in cols.iter_mut().zip(&values) {
                        column[out.rows] = v;
                    }
                    out.rows += 1;
                }
                Err(mut bad) => {
                    // A plain scan checks the time before the other fields.
                    if let (Some(c), Some((t, line))) = (own.as_mut(), bad.time) {
                        if let Err(error) = c.check(self.origin, t, line) {
                            bad.error = error;
                        }
                        bad.time = None;
                    }
                    out.stop = Some(bad);
                    break;
                }
            }
        }
        out.checks = own;
    }

    /// One data row `text` into `values`; returns its time. `with_tail`: the buffer
    /// from the row's start on (the row, its line end and what follows).
    #[inline]
    fn row(
        &self,
        text: &[u8],
        with_tail: &[u8],
        line: u64,
        values: &mut [f64],
        fields: &mut Vec<(usize, usize)>,
    ) -> Result<f64, BadRow> {
        if self.fast_rows {
            if let Some(t) = parse_row_fast(with_tail, text.len(), self.slot, values) {
                return Ok(t);
            }
        }
        let early = |error| BadRow { error, time: None };
        split_fields(text, fields);
        if fields.len() != self.header.len() {
            return Err(early(SysidError::Csv {
                path: self.origin.to_string(),
                line,
                message: format!(
                    "{} fields, but the header has {} columns",
                    fields.len(),
                    self.header.len()
                ),
            }));
        }
        let t = self
            .value(&text[fields[0].0..fields[0].1], 0, line)
            .map_err(early)?;
        for (c, &(a, b)) in fields.iter().enumerate().skip(1) {
            if let Some(k) = self.slot[c] {
                values[k] = self.value(&text[a..b], c, line).map_err(|error| BadRow {
                    error,
                    time: Some((t, line)),
                })?;
            }
        }
        Ok(t)
    }
}

/// The time checks of the rows in file order (increasing, uniform).
#[derive(Clone, Copy, Default)]
struct TimeChecks {
    /// Rows checked.
    n: usize,
    t0: f64,
    t_prev: f64,
    ts: f64,
}

impl TimeChecks {
    /// Check the next row's time `t` (at line `line`).
    #[inline]
    fn check(&mut self, origin: &str, t: f64, line: u64) -> Result<(), SysidError> {
        match self.n {
            0 => self.t0 = t,
            _ if t <= self.t_prev => {
                return Err(SysidError::NonIncreasing {
                    path: origin.to_string(),
                    line,
                    t,
                    t_prev: self.t_prev,
                })
            }
            1 => self.ts = t - self.t0,
            _ => {
                let step = t - self.t_prev;
                if (step - self.ts).abs() > 0.01 * self.ts {
                    return Err(SysidError::NonUniform {
                        path: origin.to_string(),
                        line,
                        step,
                        ts: self.ts,
                    });
                }
            }
        }
        self.t_prev = t;
        self.n += 1;
        Ok(())
    }
}

/// The columns being filled and the time checks of the rows merged so far.
struct ColumnAssembler<'a> {
    origin: &'a str,
    byte_len: u64,
    u: ColumnBuffer,
    y: ColumnBuffer,
    /// Whether the columns were sized from the file's first row.
    sized: bool,
    checks: TimeChecks,
}

impl ColumnAssembler<'_> {
    /// Room for `lines` more rows, the round `whole`'s lines; the file's first row also
    /// sizes the columns from its length.
    fn reserve(&mut self, whole: &[u8], lines: usize) {
        if !self.sized {
            if let Some(first_len) = first_row_len(whole) {
                self.sized = true;
                // Size the columns from the first row's length, capped (see above).
                let per_row = first_len as u64 + 1;
                let estimate = (self.byte_len / per_row).saturating_mul(11) / 10 + 64;
                let rows =
                    usize::try_from(estimate).map_or(ROW_ESTIMATE_MAX, |r| r.min(ROW_ESTIMATE_MAX));
                self.u.size(rows);
                self.y.size(rows);
            }
        }
        self.u.reserve(self.u.rows + lines);
        self.y.reserve(self.y.rows + lines);
    }

    /// The next `a` and the `b` after them of each column's rows (inputs then outputs),
    /// reserved.
    fn regions(&mut self, a: usize, b: usize) -> (Vec<&mut [f64]>, Vec<&mut [f64]>) {
        let (mut first, mut second) = (Vec::new(), Vec::new());
        for side in [&mut self.u, &mut self.y] {
            side.regions(a, b, &mut first, &mut second);
        }
        (first, second)
    }

    /// Merge a half's rows in file order: the time checks it left, then its bad line,
    /// which is then the file's first.
    fn merge(&mut self, half: &mut HalfRows) -> Result<(), SysidError> {
        for &(t, line) in &half.deferred {
            self.checks.check(self.origin, t, line)?;
        }
        match half.checks {
            // Checked from the state before it: that state, advanced.
            Some(c) if half.deferred.is_empty() => self.checks = c,
            // Checked after its first row (the sample time was known).
            Some(c) => {
                self.checks.n += half.rows - half.deferred.len();
                self.checks.t_prev = c.t_prev;
            }
            None => {}
        }
        match half.stop.take() {
            None => Ok(()),
            Some(bad) => {
                if let Some((t, line)) = bad.time {
                    self.checks.check(self.origin, t, line)?;
                }
                Err(bad.error)
            }
        }
    }

    /// Count the rows of a round merged without error (see [`ColumnBuffer::commit`]).
    fn commit(&mut self, a_rows: usize, a_len: usize, b_rows: usize) {
        self.u.commit(a_rows, a_len, b_rows);
        self.y.commit(a_rows, a_len, b_rows);
    }

    fn finish(self) -> Result<Columns, SysidError> {
        let n = self.checks.n;
        debug_assert_eq!(n, self.u.rows);
        if n < 2 {
            return Err(SysidError::Csv {
                path: self.origin.to_string(),
                line: 1 + n as u64,
                message: format!("{n} data rows: at least 2 are needed for a sample time"),
            });
        }
        Ok(Columns {
            t0: self.checks.t0,
            t_last: self.checks.t_prev,
            rows: n,
            u: self.u,
            y: self.y,
        })
    }
}

/// Column-major storage with a fixed column stride `cap`, written a half round at a time
/// in place by the parsing threads (no per-round or whole-file per-column vectors to
/// copy: peak memory is the data itself, which matters at 1 M samples).
pub(crate) struct ColumnBuffer {
    data: Vec<f64>,
    cap: usize,
    ncols: usize,
    rows: usize,
}

impl ColumnBuffer {
    fn new(ncols: usize, cap: usize) -> Self {
        ColumnBuffer {
            data: vec![0.0; cap * ncols],
            cap,
            ncols,
            rows: 0,
        }
    }

    /// A stride of `cap` rows before any row is written (the size estimate).
    fn size(&mut self, cap: usize) {
        if self.rows == 0 && cap > self.cap {
            *self = ColumnBuffer::new(self.ncols, cap);
        }
    }

    /// Room for `rows` rows: the stride doubled, at least to `rows`, if it is smaller
    /// (only when the row estimate was too small).
    fn reserve(&mut self, rows: usize) {
        if rows <= self.cap {
            return;
        }
        let new_cap = (self.cap * 2).max(1024).max(rows);
        let mut d = vec![0.0; new_cap * self.ncols];
        for j in 0..self.ncols {
            d[j * new_cap..j * new_cap + self.rows]
                .copy_from_slice(&self.data[j * self.cap..j * self.cap + self.rows]);
        }
        self.data = d;
        self.cap = new_cap;
    }

    /// Push each column's next `a` rows onto `first` and the `b` after them onto
    /// `second` (reserved).
    fn regions<'s>(
        &'s mut self,
        a: usize,
        b: usize,
        first: &mut Vec<&'s mut [f64]>,
        second: &mut Vec<&'s mut [f64]>,
    ) {
        if self.ncols == 0 {
            return;
        }
        let start = self.rows;
        for column in self.data.chunks_exact_mut(self.cap) {
            let (x, y) = column[start..start + a + b].split_at_mut(a);
            first.push(x);
            second.push(y);
        }
    }

    /// Count the rows written into [`ColumnBuffer::regions`]: `a_rows` of the first
    /// `a_len`, then `b_rows` after them, moved up if the first had blank lines (the rows
    /// count even when there is no column: a side with no signal still has the data's
    /// length).
    fn commit(&mut self, a_rows: usize, a_len: usize, b_rows: usize) {
        if a_rows < a_len && b_rows > 0 {
            for j in 0..self.ncols {
                let s = j * self.cap + self.rows;
                self.data
                    .copy_within(s + a_len..s + a_len + b_rows, s + a_rows);
            }
        }
        self.rows += a_rows + b_rows;
    }

    /// Compact the rows of each column in place and hand the buffer over.
    pub fn finish(mut self) -> nalgebra::DMatrix<f64> {
        let n = self.rows;
        for j in 1..self.ncols {
            self.data.copy_within(j * self.cap..j * self.cap + n, j * n);
        }
        self.data.truncate(n * self.ncols);
        nalgebra::DMatrix::from_vec(n, self.ncols, self.data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_split_with_crlf_and_without_final_newline() {
        let mut l = Lines::new(&b"a,b\r\n\nc"[..]);
        let mut got = Vec::new();
        while let Ok(Some((n, t))) = l.next_line() {
            got.push((n, t.to_vec()));
        }
        assert_eq!(
            got,
            [(1, b"a,b".to_vec()), (2, b"".to_vec()), (3, b"c".to_vec())]
        );
    }

    #[test]
    fn a_line_beyond_the_limit_is_refused_after_reading_the_limit() {
        let mut l = Lines::new(std::io::repeat(0)); // endless, like /dev/zero
        assert!(matches!(l.next_line(), Err(LineError::TooLong(1))));
        assert!(l.buf.len() <= CSV_LINE_MAX_BYTES + 2 * CHUNK);
    }

    #[test]
    fn a_data_line_beyond_the_limit_is_named_whether_it_ends_or_not() {
        let head = b"time,u,y,z\n0,1,2,3\n\n0.1,1,2,3\r\n";
        let expected = format!(
            "t.csv: line 5: malformed CSV: the line is longer than {CSV_LINE_MAX_BYTES} bytes"
        );
        // Endless (like /dev/zero after the rows): refused once past the limit.
        let endless = std::io::Read::chain(&head[..], std::io::repeat(b'7'));
        let e = read_columns(endless, "t.csv", &["u"], &["y", "z"], 0)
            .err()
            .unwrap();
        assert!(e.to_string().starts_with(&expected), "{e}");
        // Ended, with rows after it: the same line is named, in one round or in many.
        let mut text = head.to_vec();
        text.extend(std::iter::repeat_n(b'1', CSV_LINE_MAX_BYTES + 1));
        text.extend(b"\n0.2,1,2,3\n");
        for blocks in [(BLOCK, PARALLEL_MIN), (100_000, 0)] {
            let e = read_columns_with(&text[..], "t.csv", &["u"], &["y", "z"], 0, true, blocks);
            let e = e.err().unwrap().to_string();
            assert!(e.starts_with(&expected), "{e}");
        }
        // One byte shorter is a line like any other (here: too many digits for a time).
        text.remove(head.len());
        let ok = read_columns(&text[..], "t.csv", &["u"], &["y", "z"], 0)
            .err()
            .unwrap();
        assert!(ok.to_string().contains("line 5"), "{ok}");
        assert!(!ok.to_string().contains("longer than"), "{ok}");
    }

    #[test]
    fn floats_parse_exactly_as_std_and_only_whole_fields() {
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        let mut texts: Vec<String> = [
            "0",
            "-0",
            "1e-7",
            "0.30000000000000004",
            "1.7976931348623157e308",
            "5e-324",
            "2.2250738585072014e-308",
            "+1.5",
            ".5",
            "5.",
            "1E5",
            "inf",
            "-inf",
            "NaN",
            "123456789012345678901234567890",
            "0.000000000000000000000000000001",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for _ in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = f64::from_bits(x);
            if v.is_finite() {
                texts.push(format!("{v:?}"));
                texts.push(format!("{v:e}"));
                texts.push(format!("{:.12}", v / 1e300));
            }
        }
        for t in &texts {
            let ours = parse_f64(t.as_bytes()).map(f64::to_bits);
            let std = t.parse::<f64>().ok().map(f64::to_bits);
            assert!(
                ours == std || t.eq_ignore_ascii_case("nan"),
                "{t}: {ours:?} vs {std:?}"
            );
        }
        for bad in [
            "", "1.5x", "1,5", "--1", "1e", "0x10", " 1", "1 ", "e5", "\0",
        ] {
            assert_eq!(parse_f64(bad.as_bytes()), None, "{bad:?}");
        }
    }

    /// What a read gives, comparable: the columns' bits, or the error message.
    fn read_outcome(bytes: &[u8], fast_rows: bool) -> Result<Vec<u64>, String> {
        read_outcome_in_blocks(bytes, fast_rows, (BLOCK, PARALLEL_MIN))
    }

    /// [`read_outcome`] with rounds of `blocks` = (block, parallel_min) bytes.
    fn read_outcome_in_blocks(
        bytes: &[u8],
        fast_rows: bool,
        blocks: (usize, usize),
    ) -> Result<Vec<u64>, String> {
        let c = read_columns_with(bytes, "t.csv", &["u"], &["y", "z"], 0, fast_rows, blocks)
            .map_err(|e| e.to_string())?;
        let mut bits = vec![c.t0.to_bits(), c.t_last.to_bits(), c.rows as u64];
        bits.extend(c.u.finish().iter().map(|v| v.to_bits()));
        bits.extend(c.y.finish().iter().map(|v| v.to_bits()));
        Ok(bits)
    }

    #[test]
    fn the_fast_row_path_gives_the_general_paths_values_and_errors() {
        // An fmpy-like file with an unread column (`w`) between the read ones, then every
        // row mutated by tokens the fast path must leave to the general one (quotes, a
        // quoted comma, spaces, bad numbers, missing or extra fields, non-finite and
        // out-of-range values, time errors): the outcome must be the same either way.
        let mut rows = vec!["\"time\",\"u\",\"w\",\"y\",\"z\"".to_string()];
        for k in 0..40 {
            let t = k as f64 * 0.05;
            rows.push(format!(
                "{t},{},{},{:e},{:?}",
                k % 3,
                k * 7,
                0.3 * t,
                -(t.sin())
            ));
        }
        let edits: &[&str] = &[
            "\"1.5\"", " 2", "3 ", "\"a,b\"", "", "1e", "nan", "-inf", "1e101", "x", "1,2", "\"\"",
            "0.05", "+.5", "1e-400", "\t4",
        ];
        let mut cases = 0;
        for (r, _) in rows.iter().enumerate().skip(1) {
            for (f, edit) in edits.iter().enumerate() {
                let mut lines = rows.clone();
                let mut fields: Vec<String> = lines[r].split(',').map(str::to_string).collect();
                fields[(r + f) % 5] = edit.to_string();
                lines[r] = fields.join(",");
                let text = lines.join("\n");
                let fast = read_outcome(text.as_bytes(), true);
                let general = read_outcome(text.as_bytes(), false);
                assert_eq!(fast, general, "row {r}, edit {edit:?}");
                // Small rounds, split in halves on two threads (blocks shorter than a
                // line too): the same outcome, so the first bad line is still the one named.
                for blocks in [(7, 0), (64, 0), (300, 0), (301, 1 << 20)] {
                    let split = read_outcome_in_blocks(text.as_bytes(), true, blocks);
                    assert_eq!(split, general, "row {r}, edit {edit:?}, blocks {blocks:?}");
                }
                cases += 1;
            }
        }
        // The unmodified file takes the fast path on every row and reads the same.
        let text = rows.join("\n");
        let ok = read_outcome(text.as_bytes(), true).unwrap();
        assert_eq!(Ok(ok), read_outcome(text.as_bytes(), false));
        assert_eq!(cases, 40 * edits.len());
        let mut values = [0.0; 3];
        let slot = [None, Some(0), None, Some(1), Some(2)];
        assert_eq!(
            parse_row_fast(rows[3].as_bytes(), rows[3].len(), &slot, &mut values),
            Some(0.1)
        );
    }

    #[test]
    fn blank_lines_and_time_errors_read_the_same_in_rounds_of_any_size() {
        // Blank and whitespace-only lines (CRLF too) between the rows, so halves have
        // fewer rows than lines and the second half's rows move up; then each row's time
        // made non-increasing, non-uniform or bad in turn, in every half of every round.
        let mut base = vec!["time,u,w,y,z".to_string()];
        for k in 0..30 {
            let t = k as f64 * 0.25;
            base.push(format!("{t},{k},0,{},{}", 0.5 * t, -t));
            match k % 4 {
                1 => base.push(String::new()),
                2 => base.push("  \r".into()),
                _ => {}
            }
        }
        let data_lines: Vec<usize> = (1..base.len())
            .filter(|&l| !base[l].trim().is_empty())
            .collect();
        let mut cases = vec![base.join("\n")];
        for &l in &data_lines {
            for time in ["0.25", "100", "x"] {
                let mut lines = base.clone();
                let rest = lines[l].split_once(',').unwrap().1.to_string();
                lines[l] = format!("{time},{rest}");
                cases.push(lines.join("\n"));
            }
        }
        for text in &cases {
            let general = read_outcome(text.as_bytes(), false);
            for blocks in [(5, 0), (23, 0), (64, 0), (150, 0), (333, 0)] {
                let split = read_outcome_in_blocks(text.as_bytes(), true, blocks);
                assert_eq!(split, general, "{text:?}, blocks {blocks:?}");
            }
        }
        let ok = read_outcome(cases[0].as_bytes(), true).unwrap();
        assert_eq!(ok[2], 30, "rows");
    }

    #[test]
    fn the_shortest_rows_fit_the_room_reserved_for_them() {
        // Rows of one byte per field read and none in the others, the last without a
        // line end: the room reserved per round is exact.
        for text in [
            "time,a,b\n0,1,\n1,2,\n2,3,\n3,4,",
            "time,a\n0,1\n1,2\n2,3\n3,4",
        ] {
            for block in 1..16 {
                let c =
                    read_columns_with(text.as_bytes(), "t.csv", &[], &["a"], 0, true, (block, 0));
                let c = c.unwrap_or_else(|e| panic!("{e}"));
                assert_eq!((c.rows, c.t_last), (4, 3.0));
                assert_eq!(c.y.finish().as_slice(), [1.0, 2.0, 3.0, 4.0]);
            }
        }
    }

    /// Gives `text` in reads of at most `step` bytes, then fails (a disk error mid-file).
    struct FailingReader<'a> {
        text: &'a [u8],
        step: usize,
    }

    impl std::io::Read for FailingReader<'_> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            if self.text.is_empty() {
                return Err(std::io::Error::other("the disk failed"));
            }
            let n = self.step.min(buf.len()).min(self.text.len());
            buf[..n].copy_from_slice(&self.text[..n]);
            self.text = &self.text[n..];
            Ok(n)
        }
    }

    #[test]
    fn a_read_error_is_named_after_the_rows_read_before_it() {
        // The next round is read while this one is parsed: a read error must still come
        // after the bad lines read before it, and only then.
        let mut text = "time,u,y,z\n".to_string();
        for k in 0..60 {
            text += &format!("{},{k},1,2\n", k as f64 * 0.5);
        }
        let bad = text.replacen("\n14.5,29,1,2\n", "\n14.5,x,1,2\n", 1);
        assert_ne!(bad, text);
        for blocks in [(7, 0), (64, 0), (300, 0), (BLOCK, PARALLEL_MIN)] {
            for step in [1, 10, 100, 1 << 20] {
                let read = |text: &str| {
                    let reader = FailingReader {
                        text: text.as_bytes(),
                        step,
                    };
                    read_columns_with(reader, "t.csv", &["u"], &["y", "z"], 0, true, blocks)
                        .err()
                        .unwrap()
                };
                let e = read(&text);
                assert!(matches!(e, SysidError::Io { .. }), "{e}");
                let e = read(&bad);
                assert!(e.to_string().starts_with("t.csv: line 31"), "{e}");
            }
        }
    }

    #[test]
    fn a_side_with_no_column_has_the_datas_rows() {
        let text = "time,y\n0,1\n0.5,2\n1,3\n";
        for blocks in [(BLOCK, PARALLEL_MIN), (7, 0)] {
            let c = read_columns_with(text.as_bytes(), "t.csv", &[], &["y"], 0, true, blocks);
            let c = c.unwrap_or_else(|e| panic!("{e}"));
            let (u, y) = (c.u.finish(), c.y.finish());
            assert_eq!((u.nrows(), u.ncols()), (3, 0));
            assert_eq!(y.as_slice(), [1.0, 2.0, 3.0]);
        }
    }

    #[test]
    fn quoted_fields_keep_their_commas() {
        let mut f = Vec::new();
        let line = br#""time","a,b" , "c""d",5"#;
        split_fields(line, &mut f);
        let names: Vec<String> = f.iter().map(|&(a, b)| header_name(&line[a..b])).collect();
        assert_eq!(names, ["time", "a,b", "c\"d", "5"]);
    }
}
