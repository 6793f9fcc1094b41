//! Variable names: FMI 2.0's two naming conventions (§2.2.9) and how names are written
//! on a command line.
//!
//! Under `variableNamingConvention="flat"` a name is any non-empty string. Under
//! `"structured"` it follows the grammar
//!
//! ```text
//! name         = identifier | "der(" identifier ["," unsignedInteger] ")"
//! identifier   = B-name [arrayIndices] {"." B-name [arrayIndices]}
//! B-name       = nondigit {digit | nondigit} | Q-name
//! Q-name       = "'" (Q-char | escape) {Q-char | escape} "'"
//! arrayIndices = "[" unsignedInteger {"," unsignedInteger} "]"
//! ```
//!
//! (nondigit: `_`, ASCII letters; Q-char: the printable ASCII characters but `'`, `"`,
//! `\` and the backquote, which are escaped as `\'`, `\"`, `\\`; the escapes `\?`, `\a`,
//! `\b`, `\f`, `\n`, `\r`, `\t`, `\v` too). Real FMUs use it: `boom.end[1]`,
//! `der(x)`, `a.b[2,3]`, `der(pipe[3,4].T[14],2)`.
//!
//! Names like these hold commas, dots, brackets and `=`, so the command-line forms that
//! list or assign names split only where the text cannot be part of a name
//! ([`split_names`], [`split_assignment`]).

/// Whether `name` is a C identifier (ASCII letters, digits and `_`, not starting with a
/// digit): a name that means the same under both conventions and can take a suffix.
pub fn is_plain_identifier(name: &str) -> bool {
    let mut chars = name.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// A cursor over the bytes of a candidate structured name.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn peek(&self) -> Option<u8> {
        self.bytes.get(self.at).copied()
    }
    fn eat(&mut self, b: u8) -> bool {
        if self.peek() == Some(b) {
            self.at += 1;
            true
        } else {
            false
        }
    }
    fn unsigned(&mut self) -> bool {
        let start = self.at;
        while self.peek().is_some_and(|b| b.is_ascii_digit()) {
            self.at += 1;
        }
        self.at > start
    }
    fn b_name(&mut self) -> bool {
        match self.peek() {
            Some(b'\'') => self.q_name(),
            Some(b) if b.is_ascii_alphabetic() || b == b'_' => {
                while self
                    .peek()
                    .is_some_and(|b| b.is_ascii_alphanumeric() || b == b'_')
                {
                    self.at += 1;
                }
                true
            }
            _ => false,
        }
    }
    fn q_name(&mut self) -> bool {
        if !self.eat(b'\'') {
            return false;
        }
        let mut chars = 0;
        loop {
            match self.peek() {
                None => return false,
                Some(b'\'') => {
                    self.at += 1;
                    return chars > 0;
                }
                Some(b'\\') => {
                    self.at += 1;
                    match self.peek() {
                        Some(b'\'' | b'"' | b'?' | b'\\' | b'a' | b'b' | b'f' | b'n' | b'r')
                        | Some(b't' | b'v') => self.at += 1,
                        _ => return false,
                    }
                }
                Some(b) if is_q_char(b) => self.at += 1,
                Some(_) => return false,
            }
            chars += 1;
        }
    }
    fn array_indices(&mut self) -> bool {
        if !self.eat(b'[') {
            return true;
        }
        loop {
            if !self.unsigned() {
                return false;
            }
            if self.eat(b']') {
                return true;
            }
            if !self.eat(b',') {
                return false;
            }
        }
    }
    fn identifier(&mut self) -> bool {
        loop {
            if !(self.b_name() && self.array_indices()) {
                return false;
            }
            if !self.eat(b'.') {
                return true;
            }
        }
    }
}

/// A Q-char of the grammar: printable ASCII but `'`, `"`, `\` and the backquote.
fn is_q_char(b: u8) -> bool {
    (b' '..=b'~').contains(&b) && !matches!(b, b'\'' | b'"' | b'\\' | b'`')
}

/// Whether `name` is an `identifier` of the structured grammar (no `der(…)`).
pub fn is_structured_identifier(name: &str) -> bool {
    let mut c = Cursor {
        bytes: name.as_bytes(),
        at: 0,
    };
    c.identifier() && c.at == name.len()
}

/// Whether `name` is a `name` of the structured grammar (an identifier or `der(…)`).
pub fn is_structured_name(name: &str) -> bool {
    if let Some(inner) = name.strip_prefix("der(").and_then(|s| s.strip_suffix(')')) {
        let mut c = Cursor {
            bytes: inner.as_bytes(),
            at: 0,
        };
        if !c.identifier() {
            return false;
        }
        if c.eat(b',') && !c.unsigned() {
            return false;
        }
        return c.at == inner.len();
    }
    is_structured_identifier(name)
}

/// `text` as a Q-name (`'…'`, with `'`, `"` and `\` escaped), or `None` when it holds a
/// character no Q-name can (outside printable ASCII, or the backquote) or is empty.
pub fn q_name(text: &str) -> Option<String> {
    if text.is_empty() {
        return None;
    }
    let mut out = String::with_capacity(text.len() + 2);
    out.push('\'');
    for b in text.bytes() {
        match b {
            b'\'' | b'"' | b'\\' => {
                out.push('\\');
                out.push(b as char);
            }
            b if is_q_char(b) => out.push(b as char),
            _ => return None,
        }
    }
    out.push('\'');
    Some(out)
}

/// The inverse of [`q_name`]: the text of a Q-name (`None` if `name` is not one).
pub fn unquote_q_name(name: &str) -> Option<String> {
    if !(name.len() >= 3 && name.starts_with('\'') && name.ends_with('\'')) {
        return None;
    }
    let mut c = Cursor {
        bytes: name.as_bytes(),
        at: 0,
    };
    if !(c.q_name() && c.at == name.len()) {
        return None;
    }
    let inner = &name[1..name.len() - 1];
    let mut out = String::with_capacity(inner.len());
    let mut chars = inner.chars();
    while let Some(ch) = chars.next() {
        if ch != '\\' {
            out.push(ch);
            continue;
        }
        out.push(match chars.next()? {
            'a' => '\x07',
            'b' => '\x08',
            'f' => '\x0c',
            'n' => '\n',
            'r' => '\r',
            't' => '\t',
            'v' => '\x0b',
            other => other,
        });
    }
    Some(out)
}

/// What the splitters skip over: the bytes inside balanced `()`/`[]` and quotes.
struct Scanner {
    depth: usize,
    q_name: bool,
    double: bool,
    balanced: bool,
}

/// Split `text` at each top-level `separator`: not inside `(…)`, `[…]`, a Q-name `'…'`
/// or double quotes `"…"`, and not escaped by a backslash. With `nesting` false, only
/// quotes and backslashes protect a separator (used when the brackets do not balance:
/// a flat name may hold a lone `(`). Returns the pieces' byte ranges and whether the
/// brackets and quotes balanced.
fn split_ranges(
    text: &str,
    separator: u8,
    nesting: bool,
    first_only: bool,
) -> (Vec<std::ops::Range<usize>>, bool) {
    let bytes = text.as_bytes();
    let mut s = Scanner {
        depth: 0,
        q_name: false,
        double: false,
        balanced: true,
    };
    let mut pieces = Vec::new();
    let mut start = 0;
    let mut i = 0;
    while i < bytes.len() {
        let b = bytes[i];
        if b == b'\\' && i + 1 < bytes.len() {
            i += 2;
            continue;
        }
        if s.q_name {
            s.q_name = b != b'\'';
        } else if s.double {
            s.double = b != b'"';
        } else {
            match b {
                b'\'' if nesting => s.q_name = true,
                b'"' => s.double = true,
                b'(' | b'[' if nesting => s.depth += 1,
                b')' | b']' if nesting => match s.depth.checked_sub(1) {
                    Some(d) => s.depth = d,
                    None => s.balanced = false,
                },
                b if b == separator && s.depth == 0 && (!first_only || pieces.is_empty()) => {
                    pieces.push(start..i);
                    start = i + 1;
                }
                _ => {}
            }
        }
        i += 1;
    }
    pieces.push(start..bytes.len());
    let balanced = s.balanced && s.depth == 0 && !s.q_name && !s.double;
    (pieces, balanced)
}

/// A name as written on a command line, cleaned: trimmed, surrounding double quotes
/// removed (`""` inside them is a quote), and outside Q-names a `\` before `,`, `=`,
/// `"` or `\` dropped (the escapes of [`split_names`] and [`split_assignment`]).
pub fn clean_name(piece: &str) -> String {
    let piece = piece.trim();
    if piece.len() >= 2 && piece.starts_with('"') && piece.ends_with('"') {
        return piece[1..piece.len() - 1].replace("\"\"", "\"");
    }
    let mut out = String::with_capacity(piece.len());
    let mut in_q_name = false;
    let mut chars = piece.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '\\' {
            let next = chars.peek().copied();
            if in_q_name {
                // An FMI escape: part of the name.
                out.push(c);
                if let Some(n) = next {
                    out.push(n);
                    chars.next();
                }
                continue;
            }
            if let Some(n @ (',' | '=' | '\\' | '"')) = next {
                out.push(n);
                chars.next();
                continue;
            }
        }
        if c == '\'' {
            in_q_name = !in_q_name;
        }
        out.push(c);
    }
    out
}

/// A comma-separated list of variable names as given on a command line
/// (`--inputs 'der(boom.boom[1],2),v2'`): a comma inside balanced `(…)` or `[…]`, inside a
/// Q-name `'…'` or inside double quotes does not separate names, nor does `\,`. When the
/// brackets do not balance (a flat name such as `a(b`), only quotes and `\,` protect a
/// comma. Each name is trimmed; surrounding double quotes are removed.
pub fn split_names(text: &str) -> Vec<String> {
    let (mut pieces, balanced) = split_ranges(text, b',', true, false);
    if !balanced {
        pieces = split_ranges(text, b',', false, false).0;
    }
    pieces.into_iter().map(|r| clean_name(&text[r])).collect()
}

/// `NAME=VALUE` (or `A.x=B.y`) split at the first `=` that is not inside `(…)`, `[…]`,
/// a Q-name or double quotes (a Q-name such as `'a=b'` may hold one); the name cleaned
/// as in [`split_names`], the value as written. `None` without such an `=`.
pub fn split_assignment(text: &str) -> Option<(String, &str)> {
    let (mut pieces, balanced) = split_ranges(text, b'=', true, true);
    if !balanced || pieces.len() < 2 {
        pieces = split_ranges(text, b'=', false, true).0;
    }
    if pieces.len() < 2 {
        return None;
    }
    let name = clean_name(&text[pieces[0].clone()]);
    Some((name, &text[pieces[0].end + 1..]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_structured_grammar() {
        for ok in [
            "x",
            "_a1",
            "boom.end[1]",
            "a.b[2,3]",
            "der(x)",
            "der(boom.boom[1],2)",
            "der(pipe[3,4].T[14],2)",
            "robot.axis.'motor #234'",
            "'a\\'b'",
            "v_min",
        ] {
            assert!(is_structured_name(ok), "{ok}");
        }
        for bad in [
            "",
            "1x",
            "a..b",
            "a.",
            "a[1]_meas",
            "der(x)_meas",
            "der(x).meas",
            "a[]",
            "a[1,]",
            "a[ 1]",
            "''",
            "'a`b'",
            "'é'",
            "der(x,)",
            "der(der(x))",
            "T in °C",
        ] {
            assert!(!is_structured_name(bad), "{bad}");
        }
        assert!(is_structured_identifier("boom.end[1].meas"));
        assert!(!is_structured_identifier("der(x)"));
        assert!(is_plain_identifier("q1_meas") && !is_plain_identifier("a.b"));
    }

    #[test]
    fn q_names_round_trip() {
        for text in ["der(x,2)", "a'b", "say \"hi\"", "back\\slash", "mol%"] {
            let q = q_name(text).unwrap();
            assert!(is_structured_name(&q), "{q}");
            assert_eq!(unquote_q_name(&q).as_deref(), Some(text));
        }
        assert_eq!(q_name("T in °C"), None);
        assert_eq!(q_name(""), None);
        assert_eq!(unquote_q_name("a"), None);
    }

    #[test]
    fn name_lists_split_only_between_names() {
        assert_eq!(split_names("tau1,tau2"), ["tau1", "tau2"]);
        assert_eq!(
            split_names("der(boom.boom[1],2), a.b[2,3]"),
            ["der(boom.boom[1],2)", "a.b[2,3]"]
        );
        assert_eq!(split_names("'x,y'.meas,z"), ["'x,y'.meas", "z"]);
        assert_eq!(split_names(r#""a,b",c"#), ["a,b", "c"]);
        assert_eq!(split_names(r"a\,b,c"), ["a,b", "c"]);
        // Unbalanced: a flat name with a lone parenthesis.
        assert_eq!(split_names("a(b,c"), ["a(b", "c"]);
        // An FMI escape inside a Q-name is kept.
        assert_eq!(split_names(r"'a\'b',c"), [r"'a\'b'", "c"]);
        assert_eq!(split_names("x"), ["x"]);
    }

    #[test]
    fn assignments_split_at_the_first_free_equals_sign() {
        assert_eq!(
            split_assignment("mpc.boom.end[1].ref=1.5"),
            Some(("mpc.boom.end[1].ref".to_string(), "1.5"))
        );
        assert_eq!(
            split_assignment("mpc.'a=b'.ref=2"),
            Some(("mpc.'a=b'.ref".to_string(), "2"))
        );
        assert_eq!(
            split_assignment("plant.path=/a=b"),
            Some(("plant.path".to_string(), "/a=b"))
        );
        assert_eq!(split_assignment("novalue"), None);
        assert_eq!(clean_name(r#" "a=b" "#), "a=b");
        assert_eq!(clean_name(r"a\=b"), "a=b");
    }
}
