//! Lines of a byte stream within [`CSV_LINE_MAX_BYTES`], and the counting of lines
//! in a buffer.

use super::{CHUNK, CSV_LINE_MAX_BYTES};
use crate::SysidError;

/// Lines of a byte stream, each borrowed from one buffer (no copy per line).
pub(crate) struct Lines<R> {
    pub(super) reader: R,
    pub(super) buf: Vec<u8>,
    pub(super) start: usize,
    pub(super) end: usize,
    pub(super) eof: bool,
    /// 1-based number of the line last returned.
    pub(super) line: u64,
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

/// Lines in `text` (the last may have no line end).
pub(super) fn line_count(text: &[u8]) -> usize {
    memchr::memchr_iter(b'\n', text).count() + usize::from(text.last().is_some_and(|&b| b != b'\n'))
}

/// Length of the first line of `text` that is not blank (without its line end): the
/// file's first data row, which sizes the columns.
pub(super) fn first_row_len(text: &[u8]) -> Option<usize> {
    text.split(|&b| b == b'\n')
        .map(|l| l.strip_suffix(b"\r").unwrap_or(l))
        .find(|l| !l.trim_ascii().is_empty())
        .map(<[u8]>::len)
}

/// The error of a line longer than [`CSV_LINE_MAX_BYTES`].
pub(super) fn line_too_long(origin: &str, line: u64) -> SysidError {
    SysidError::Csv {
        path: origin.to_string(),
        line,
        message: format!(
            "the line is longer than {CSV_LINE_MAX_BYTES} bytes (the limit); \
             is this a CSV file?"
        ),
    }
}
