//! File content made safe to print in a one-line error: what every reader
//! of outside bytes uses before it names them in a message (the DBC loader
//! here; srx-log's readers through `srx_log::quote`).

/// The longest piece of file content [`quote`] shows \[chars\].
pub const QUOTE_MAX_CHARS: usize = 80;

/// `s` made safe for a one-line message: control characters (including
/// newlines and ANSI escapes) shown as `\u{..}` escapes, and cut after
/// [`QUOTE_MAX_CHARS`] characters with `...`.
pub fn quote(s: &str) -> String {
    quote_cut(s, QUOTE_MAX_CHARS)
}

/// [`quote`] with its own length: cut after `max_chars` characters.
pub fn quote_cut(s: &str, max_chars: usize) -> String {
    let mut out = String::new();
    for (n, c) in s.chars().enumerate() {
        if n == max_chars {
            out.push_str("...");
            break;
        }
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// Appends `s` to `out` with control characters escaped as [`quote`] does, but uncut and
/// without allocating: for a hot output path such as `srxcan decode --format text`, where a
/// name or label from a file must not drive the terminal.
pub fn push_escaped(out: &mut Vec<u8>, s: &str) {
    if !s.chars().any(char::is_control) {
        out.extend_from_slice(s.as_bytes());
        return;
    }
    let mut buf = [0u8; 4];
    for c in s.chars() {
        if c.is_control() {
            for e in c.escape_default() {
                out.extend_from_slice(e.encode_utf8(&mut buf).as_bytes());
            }
        } else {
            out.extend_from_slice(c.encode_utf8(&mut buf).as_bytes());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quote_escapes_control_bytes_and_cuts_long_lines() {
        assert_eq!(quote("a\x1b[31mb\n"), "a\\u{1b}[31mb\\n");
        let q = quote(&"x".repeat(100_000));
        assert_eq!(q.len(), QUOTE_MAX_CHARS + 3);
        assert_eq!(quote_cut("abcdef", 3), "abc...");
        let mut b = b"x ".to_vec();
        push_escaped(&mut b, "a\x1b[31m\u{85}\ré");
        assert_eq!(b, "x a\\u{1b}[31m\\u{85}\\ré".as_bytes());
    }
}
