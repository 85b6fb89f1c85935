//! Helpers shared by the text readers: line iteration and number parsing.

use crate::{Location, ReadError};

/// The bytes as text; invalid UTF-8 is an error at the byte where it starts.
pub fn as_text(bytes: &[u8]) -> Result<&str, ReadError> {
    std::str::from_utf8(bytes).map_err(|e| {
        ReadError::new(
            Location::Byte(e.valid_up_to()),
            "the file is not valid UTF-8 text",
        )
    })
}

/// Lines with their 1-based numbers; `\r\n` and `\n` both end a line.
pub fn lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.split('\n')
        .enumerate()
        .map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)))
}

/// Parses a number token, naming the line on failure.
pub fn number<T: std::str::FromStr>(tok: &str, line: usize, what: &str) -> Result<T, ReadError> {
    tok.parse::<T>().map_err(|_| {
        ReadError::new(
            Location::Line(line),
            format!("expected {what}, found {tok:?}"),
        )
    })
}

/// A whitespace-separated token stream over a text that remembers line numbers.
pub struct Tokens<'a> {
    text: &'a str,
    pos: usize,
    line: usize,
}

impl<'a> Tokens<'a> {
    pub fn new(text: &'a str, first_line: usize) -> Self {
        Self {
            text,
            pos: 0,
            line: first_line,
        }
    }

    /// The line of the last token returned (or where the stream stands).
    pub fn line(&self) -> usize {
        self.line
    }

    /// The next token, or an error naming what was expected at the end of the file.
    pub fn expect(&mut self, what: &str) -> Result<&'a str, ReadError> {
        self.next().ok_or_else(|| {
            ReadError::new(
                Location::Line(self.line),
                format!("unexpected end of file: expected {what}"),
            )
        })
    }
}

impl<'a> Iterator for Tokens<'a> {
    type Item = &'a str;
    fn next(&mut self) -> Option<&'a str> {
        let b = self.text.as_bytes();
        let line_before = self.line;
        while self.pos < b.len() && b[self.pos].is_ascii_whitespace() {
            if b[self.pos] == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        if self.pos >= b.len() {
            self.line = line_before; // report the end at the last line that had data
            return None;
        }
        let start = self.pos;
        while self.pos < b.len() && !b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        Some(&self.text[start..self.pos])
    }
}

/// A cursor over binary data that reports byte offsets.
pub struct Bytes<'a> {
    pub data: &'a [u8],
    pub pos: usize,
    /// Added to `pos` in messages, so offsets are those of the whole file.
    pub base: usize,
}

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8], base: usize) -> Self {
        Self { data, pos: 0, base }
    }

    pub fn at(&self) -> Location {
        Location::Byte(self.base + self.pos)
    }

    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    /// The next `n` bytes, or an error naming what was being read.
    pub fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], ReadError> {
        if self.remaining() < n {
            return Err(ReadError::new(
                self.at(),
                format!(
                    "unexpected end of file reading {what}: {n} bytes needed, {} left",
                    self.remaining()
                ),
            ));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
}
