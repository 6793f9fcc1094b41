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

mod columns;
mod decimal;
mod fields;
mod lines;
mod rounds;
mod rows;

use crate::SysidError;
use columns::{ColumnAssembler, ColumnBuffer, Columns};
use fields::{header_name, split_fields};
use lines::{line_too_long, LineError, Lines};
use rounds::{Plan, ReadBuf};
use rows::{Checks, HalfRows, RowReader, TimeChecks};
use twolink_lti::message::{excerpt, EXCERPT_MAX_CHARS};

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

#[cfg(test)]
mod tests {
    use super::fields::{parse_f64, parse_row_fast};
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
        let mut rng = twolink_testkit::Rng::new(0x2545_F491_4F6C_DD1D);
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
            let v = f64::from_bits(rng.next_u64());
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
