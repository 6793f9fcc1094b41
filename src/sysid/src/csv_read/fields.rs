//! The fields of one line split in place, and numbers parsed on the bytes; the fast
//! path of a plain data row.

use super::{decimal, VALUE_MAX_ABS};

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
pub(super) fn unquote(field: &[u8]) -> &[u8] {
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
pub(super) fn parse_f64_prefix(text: &[u8]) -> Option<(f64, usize)> {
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
pub(super) fn parse_row_fast(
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
pub(super) fn header_name(field: &[u8]) -> String {
    String::from_utf8_lossy(unquote(field)).replace("\"\"", "\"")
}
