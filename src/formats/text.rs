//! Small pieces shared by the text readers (OBJ, OFF, PLY ASCII, STL ASCII).

use std::collections::HashSet;

/// A token for an error message: at most 40 bytes, in backquotes, lossily decoded.
pub(crate) fn quote(token: &[u8]) -> String {
    const MAX: usize = 40;
    let shown = String::from_utf8_lossy(&token[..token.len().min(MAX)]);
    if token.len() > MAX {
        format!("`{shown}...`")
    } else {
        format!("`{shown}`")
    }
}

/// The whitespace-separated tokens of a line.
pub(crate) fn tokens(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|b| b.is_ascii_whitespace())
        .filter(|t| !t.is_empty())
}

/// A decimal floating-point token (Rust's grammar: also `nan`, `inf`, which callers reject).
pub(crate) fn parse_f64(token: &[u8]) -> Option<f64> {
    std::str::from_utf8(token).ok()?.parse().ok()
}

/// A decimal integer token.
pub(crate) fn parse_int(token: &[u8]) -> Option<i64> {
    std::str::from_utf8(token).ok()?.parse().ok()
}

/// The first vertex of `polygon` that repeats an earlier one.
pub(crate) fn first_repeat(polygon: &[u32]) -> Option<u32> {
    if polygon.len() <= 32 {
        (1..polygon.len())
            .find(|&j| polygon[..j].contains(&polygon[j]))
            .map(|j| polygon[j])
    } else {
        let mut seen = HashSet::with_capacity(polygon.len());
        polygon.iter().copied().find(|&v| !seen.insert(v))
    }
}

/// The non-blank lines of a text, with their 1-based numbers; with `comment`, everything from
/// that byte to the end of a line is dropped first.
pub(crate) struct Records<'a> {
    text: &'a [u8],
    pos: usize,
    /// Number of the line last returned (the line before the text at first).
    line: usize,
    comment: Option<u8>,
}

impl<'a> Records<'a> {
    /// Records of `text`, whose first line is numbered `first_line`.
    pub(crate) fn new(text: &'a [u8], first_line: usize, comment: Option<u8>) -> Self {
        Self {
            text,
            pos: 0,
            line: first_line - 1,
            comment,
        }
    }

    /// Number of the line last returned.
    pub(crate) fn line(&self) -> usize {
        self.line
    }

    /// Bytes consumed so far.
    pub(crate) fn position(&self) -> usize {
        self.pos
    }

    /// The next non-blank line (comment removed) and its number.
    pub(crate) fn next_record(&mut self) -> Option<(&'a [u8], usize)> {
        while self.pos < self.text.len() {
            let rest = &self.text[self.pos..];
            let len = memchr::memchr(b'\n', rest).unwrap_or(rest.len());
            self.pos += (len + 1).min(rest.len());
            self.line += 1;
            let line = &rest[..len];
            let data = match self.comment {
                Some(c) => &line[..memchr::memchr(c, line).unwrap_or(line.len())],
                None => line,
            };
            if data.iter().any(|b| !b.is_ascii_whitespace()) {
                return Some((data, self.line));
            }
        }
        None
    }
}
