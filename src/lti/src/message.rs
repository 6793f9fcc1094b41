//! Bounded error texts. Messages quote what a user fed in (a CSV field, a JSON string, a
//! header); a hostile or broken input can make that quote arbitrarily long (a 1 GB line
//! of NUL bytes), so every quote goes through [`excerpt`] and every message has a size
//! limit ([`MESSAGE_MAX_BYTES`]).

/// Longest error text the tools print or hand to an FMU host (bytes).
pub const MESSAGE_MAX_BYTES: usize = 4096;

/// Longest quote of user input inside a message (characters).
pub const EXCERPT_MAX_CHARS: usize = 80;

/// `text` cut to at most `max_chars` characters at a character boundary, with
/// "… (N bytes in all)" appended when something was cut. Control characters
/// (NUL included) are shown escaped, so a quote never garbles a terminal.
pub fn excerpt(text: &str, max_chars: usize) -> String {
    let mut out = String::new();
    let mut shown = 0; // characters in `out` (an escape counts for its length)
    let mut cut = false;
    for c in text.chars() {
        let width = if c.is_control() {
            c.escape_default().count()
        } else {
            1
        };
        if shown + width > max_chars {
            cut = true;
            break;
        }
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
        shown += width;
    }
    if cut {
        out.push_str(&format!("… ({} bytes in all)", text.len()));
    }
    out
}

/// [`excerpt`] of raw bytes (invalid UTF-8 shown as U+FFFD).
pub fn excerpt_bytes(bytes: &[u8], max_chars: usize) -> String {
    // Only the head can be shown: decode at most 4 bytes per character shown.
    let head = &bytes[..bytes.len().min(4 * max_chars + 4)];
    let shown = excerpt(&String::from_utf8_lossy(head), max_chars);
    if head.len() < bytes.len() && !shown.ends_with(" bytes in all)") {
        format!("{shown}… ({} bytes in all)", bytes.len())
    } else if head.len() < bytes.len() {
        // The count excerpt() put in is that of the head: state the real one.
        let base = shown.rsplit_once("… (").map_or(shown.as_str(), |(b, _)| b);
        format!("{base}… ({} bytes in all)", bytes.len())
    } else {
        shown
    }
}

/// `text` with its middle elided when longer than `max_chars` characters: the head
/// and the tail (where e.g. serde_json puts "at line 3 column 5") are kept.
pub fn elide_middle(text: &str, max_chars: usize) -> String {
    let n = text.chars().count();
    if n <= max_chars {
        return excerpt(text, max_chars);
    }
    let tail = max_chars / 3;
    let head = max_chars - tail;
    let head_text: String = text.chars().take(head).collect();
    let tail_text: String = text.chars().skip(n - tail).collect();
    format!(
        "{} … ({} bytes elided) … {}",
        excerpt(&head_text, head),
        text.len() - head_text.len() - tail_text.len(),
        excerpt(&tail_text, tail)
    )
}

/// Numbers in messages, short (`1e17`, not seventeen digits): one formatter for all.
pub use twolink_files::{bytes, short};

/// A whole message cut to [`MESSAGE_MAX_BYTES`] at a character boundary.
pub fn bounded(message: &str) -> String {
    if message.len() <= MESSAGE_MAX_BYTES {
        return message.to_string();
    }
    let mut end = MESSAGE_MAX_BYTES;
    while !message.is_char_boundary(end) {
        end -= 1;
    }
    format!(
        "{}… (message cut at {MESSAGE_MAX_BYTES} of {} bytes)",
        &message[..end],
        message.len()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quotes_and_messages_are_bounded() {
        assert_eq!(excerpt("abc", 5), "abc");
        assert_eq!(excerpt("a\0b", 7), "a\\u{0}b");
        assert_eq!(excerpt("a\0b", 5), "a… (3 bytes in all)");
        assert_eq!(excerpt("äöüßx", 3), "äöü… (9 bytes in all)");
        let nul = vec![0u8; 1 << 20];
        let e = excerpt_bytes(&nul, 10);
        assert_eq!(e, "\\u{0}\\u{0}… (1048576 bytes in all)"); // 5 characters each
        assert_eq!(excerpt_bytes(b"1.5x", 80), "1.5x");
        let long = "é".repeat(5000);
        let b = bounded(&long);
        assert!(b.len() < MESSAGE_MAX_BYTES + 100, "{}", b.len());
        assert!(b.ends_with("(message cut at 4096 of 10000 bytes)"), "{b}");
        assert_eq!(bounded("short"), "short");
        let m = format!(
            "invalid type: string \"{}\", at line 3 column 9",
            "x".repeat(10_000)
        );
        let e = elide_middle(&m, 90);
        assert!(e.starts_with("invalid type: string \"xxx"), "{e}");
        assert!(e.ends_with("at line 3 column 9"), "{e}");
        assert!(e.len() < 200, "{e}");
    }
}
