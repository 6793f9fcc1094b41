//! The streaming CSV reader behind [`crate::Dataset::from_csv`] (fmpy's result format:
//! a header of names, quoted or not, first column `time`, one row per sample).
//!
//! Written for this one format rather than on the `csv` crate, for two reasons:
//!
//! * **Bounds.** The `csv` crate grows a record without limit: a 1 GB file with no
//!   newline (or of NUL bytes) becomes a 1 GB record, and then a 1 GB error message.
//!   Here a line longer than [`CSV_LINE_MAX_BYTES`] is an error as soon as it is seen,
//!   memory is the read buffer (≤ 1 MiB + 256 kiB) plus the parsed columns, and quotes
//!   of bad input in messages are cut ([`twolink_lti::message::excerpt_bytes`]).
//! * **Speed.** Only the `time` column and the requested columns are converted, fields
//!   are split in place on the byte buffer (no per-record trimming copy, no UTF-8
//!   validation of whole records): 1 M rows of 5 columns parse in about a quarter of
//!   the time the `csv` crate took (BENCHMARKS.md, Identification). A plain row (no
//!   quote, no space, numbers only) is read in one pass (`parse_row_fast`); any other
//!   row takes the general path, so values and error messages are those of the general
//!   path either way (tested). Line ends are found by `memchr` (SIMD).
//!
//! Floats are parsed by `fast-float2` (Lemire's fast_float algorithm, correctly
//! rounded: the same f64 as `str::parse::<f64>`, checked in the tests, so every value
//! round-trips bit for bit with what `twolink simulate` writes), directly on the bytes;
//! with std's parser each field first needs a UTF-8 check, and the two together cost
//! about twice as much per value.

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
    fast_float2::parse::<f64, _>(text).ok()
}

/// The fast path of a data row: the time and the requested fields parsed in one pass
/// over the line, each number followed directly by `,` (or the line's end for the last
/// column), into `values` (inputs then outputs, by `slot`). Returns the time, or `None`
/// for anything else — a quote, whitespace around a number, a bad or missing field, a
/// value refused by the range checks — and the caller then reads the row by the general
/// path ([`split_fields`], `unquote`, the checks), which gives the same values for the
/// rows this one accepts and the precise error for the others. Worth it because the
/// general path splits the line first and then scans every field again: one pass here is
/// about half the per-row cost on 1 M rows.
#[inline]
fn parse_row_fast(text: &[u8], slot: &[Option<usize>], values: &mut [f64]) -> Option<f64> {
    let last = slot.len() - 1;
    let mut pos = 0;
    let mut time = 0.0;
    for (c, &target) in slot.iter().enumerate() {
        let rest = &text[pos..];
        if c == 0 || target.is_some() {
            let (v, len) = fast_float2::parse_partial::<f64, _>(rest).ok()?;
            if len == 0 || !v.is_finite() || v.abs() > VALUE_MAX_ABS {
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
    read_columns_with(reader, origin, inputs, outputs, byte_len, true)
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
) -> Result<Columns, SysidError> {
    let mut lines = Lines::new(reader);
    let line_err = |e: LineError| match e {
        LineError::TooLong(line) => SysidError::Csv {
            path: origin.to_string(),
            line,
            message: format!(
                "the line is longer than {CSV_LINE_MAX_BYTES} bytes (the limit); \
                 is this a CSV file?"
            ),
        },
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

    let parse = |field: &[u8], c: usize, line: u64| -> Result<f64, SysidError> {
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
    };

    let mut u = ColumnBuffer::new(nu, 0);
    let mut y = ColumnBuffer::new(requested.len() - nu, 0);
    let (mut t0, mut t_prev, mut ts) = (0.0f64, 0.0f64, 0.0f64);
    let mut n = 0usize;
    let mut values = vec![0.0f64; requested.len()];
    while let Some((line, text)) = lines.next_line().map_err(line_err)? {
        if text.trim_ascii().is_empty() {
            continue; // blank line
        }
        let fast = fast_rows
            .then(|| parse_row_fast(text, &slot, &mut values))
            .flatten();
        if fast.is_none() {
            split_fields(text, &mut fields);
        }
        if fast.is_none() && fields.len() != header.len() {
            return Err(SysidError::Csv {
                path: origin.to_string(),
                line,
                message: format!(
                    "{} fields, but the header has {} columns",
                    fields.len(),
                    header.len()
                ),
            });
        }
        let t = match fast {
            Some(t) => t,
            None => parse(&text[fields[0].0..fields[0].1], 0, line)?,
        };
        match n {
            0 => {
                t0 = t;
                // Size the columns from the first row's length, capped (see above).
                let per_row = text.len() as u64 + 1;
                let estimate = (byte_len / per_row).saturating_mul(11) / 10 + 64;
                let rows =
                    usize::try_from(estimate).map_or(ROW_ESTIMATE_MAX, |r| r.min(ROW_ESTIMATE_MAX));
                u = ColumnBuffer::new(nu, rows);
                y = ColumnBuffer::new(requested.len() - nu, rows);
            }
            _ if t <= t_prev => {
                return Err(SysidError::NonIncreasing {
                    path: origin.to_string(),
                    line,
                    t,
                    t_prev,
                })
            }
            1 => ts = t - t0,
            _ => {
                let step = t - t_prev;
                if (step - ts).abs() > 0.01 * ts {
                    return Err(SysidError::NonUniform {
                        path: origin.to_string(),
                        line,
                        step,
                        ts,
                    });
                }
            }
        }
        t_prev = t;
        if fast.is_none() {
            for (c, &(a, b)) in fields.iter().enumerate().skip(1) {
                if let Some(k) = slot[c] {
                    values[k] = parse(&text[a..b], c, line)?;
                }
            }
        }
        u.push_row(&values[..nu]);
        y.push_row(&values[nu..]);
        n += 1;
    }
    if n < 2 {
        return Err(SysidError::Csv {
            path: origin.to_string(),
            line: 1 + n as u64,
            message: format!("{n} data rows: at least 2 are needed for a sample time"),
        });
    }
    Ok(Columns {
        t0,
        t_last: t_prev,
        rows: n,
        u,
        y,
    })
}

/// Column-major storage filled row by row with a fixed column stride `cap`, so the
/// parsed values are written once into their final place (no per-column vectors to
/// concatenate: peak memory is the data itself, which matters at 1 M samples).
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

    #[inline]
    fn push_row(&mut self, row: &[f64]) {
        if self.rows == self.cap {
            self.grow();
        }
        for (j, &v) in row.iter().enumerate() {
            self.data[j * self.cap + self.rows] = v;
        }
        self.rows += 1;
    }

    /// Double the column stride (only when the row estimate was too small).
    fn grow(&mut self) {
        let new_cap = (self.cap * 2).max(1024);
        let mut d = vec![0.0; new_cap * self.ncols];
        for j in 0..self.ncols {
            d[j * new_cap..j * new_cap + self.rows]
                .copy_from_slice(&self.data[j * self.cap..j * self.cap + self.rows]);
        }
        self.data = d;
        self.cap = new_cap;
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
        let c = read_columns_with(bytes, "t.csv", &["u"], &["y", "z"], 0, fast_rows)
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
            parse_row_fast(rows[3].as_bytes(), &slot, &mut values),
            Some(0.1)
        );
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
