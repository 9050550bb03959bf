//! Where a value is in a JSON text: a path of keys and array indices →
//! `line:column`, so that a scenario's problems are reported as
//! `FILE:LINE:COL: error: ...` like a model's.
//!
//! serde_json keeps no positions for values it has parsed, and a position is
//! all a message needs, so this is a small scanner over text already known
//! to be valid JSON (it is only called after a successful parse); it never
//! fails, it only finds nothing.

/// One step of a path: an object key or an array index.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Step {
    /// `"key"` in an object.
    Key(String),
    /// Element `i` of an array.
    Index(usize),
}

impl From<&str> for Step {
    fn from(s: &str) -> Step {
        Step::Key(s.to_string())
    }
}

impl From<usize> for Step {
    fn from(i: usize) -> Step {
        Step::Index(i)
    }
}

/// 1-based line and column (in characters) of the value at `path` in
/// `text` — of its key, for the last step of an object path, so the
/// message points at the name — or of the deepest step found.
pub fn locate(text: &str, path: &[Step]) -> (usize, usize) {
    find(text, path).0
}

/// Whether the whole of `path` is in `text`.
pub fn contains(text: &str, path: &[Step]) -> bool {
    find(text, path).1
}

/// The position of the deepest step of `path` found in `text`, and whether
/// every step was.
fn find(text: &str, path: &[Step]) -> ((usize, usize), bool) {
    let bytes = text.as_bytes();
    let mut s = Scanner { b: bytes, i: 0 };
    let mut best = 0usize;
    let mut reached = 0usize;
    s.skip_ws();
    for (depth, step) in path.iter().enumerate() {
        let last = depth + 1 == path.len();
        match (step, s.peek()) {
            (Step::Key(k), Some(b'{')) => {
                s.i += 1;
                let mut found = false;
                loop {
                    s.skip_ws();
                    if s.peek() != Some(b'"') {
                        break;
                    }
                    let key_at = s.i;
                    let key = s.string();
                    s.skip_ws();
                    s.i += 1; // ':'
                    s.skip_ws();
                    if key == *k {
                        best = if last { key_at } else { s.i };
                        found = true;
                        break;
                    }
                    s.value();
                    s.skip_ws();
                    if s.peek() == Some(b',') {
                        s.i += 1;
                    }
                }
                if !found {
                    break;
                }
                reached = depth + 1;
            }
            (Step::Index(n), Some(b'[')) => {
                s.i += 1;
                let mut found = false;
                for i in 0.. {
                    s.skip_ws();
                    if s.peek() == Some(b']') || s.peek().is_none() {
                        break;
                    }
                    if i == *n {
                        best = s.i;
                        found = true;
                        break;
                    }
                    s.value();
                    s.skip_ws();
                    if s.peek() == Some(b',') {
                        s.i += 1;
                    }
                }
                if !found {
                    break;
                }
                reached = depth + 1;
            }
            _ => break,
        }
    }
    (line_col(text, best), reached == path.len())
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

struct Scanner<'a> {
    b: &'a [u8],
    i: usize,
}

impl Scanner<'_> {
    fn peek(&self) -> Option<u8> {
        self.b.get(self.i).copied()
    }

    fn skip_ws(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\t' | b'\r' | b'\n')) {
            self.i += 1;
        }
    }

    /// A string at `i` (which is `"`), unescaped well enough to compare keys.
    fn string(&mut self) -> String {
        self.i += 1;
        let mut out = Vec::new();
        while let Some(c) = self.peek() {
            self.i += 1;
            match c {
                b'"' => break,
                b'\\' => {
                    if let Some(e) = self.peek() {
                        self.i += 1;
                        out.push(match e {
                            b'n' => b'\n',
                            b't' => b'\t',
                            other => other,
                        });
                    }
                }
                other => out.push(other),
            }
        }
        String::from_utf8_lossy(&out).into_owned()
    }

    /// Skips one value.
    fn value(&mut self) {
        self.skip_ws();
        match self.peek() {
            Some(b'"') => {
                self.string();
            }
            Some(open @ (b'{' | b'[')) => {
                let close = if open == b'{' { b'}' } else { b']' };
                self.i += 1;
                loop {
                    self.skip_ws();
                    match self.peek() {
                        None => return,
                        Some(c) if c == close => {
                            self.i += 1;
                            return;
                        }
                        Some(b',' | b':') => self.i += 1,
                        Some(_) => self.value(),
                    }
                }
            }
            Some(_) => {
                while matches!(self.peek(), Some(c) if !matches!(c, b',' | b'}' | b']' | b' ' | b'\t' | b'\r' | b'\n')) {
                    self.i += 1;
                }
            }
            None => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_and_indices_are_found_where_they_are_written() {
        let text = "{\n  \"a\": 1,\n  \"b\": {\"c\": [10, {\"d\": \"x\"}], \"e\": true},\n  \"f\": \"q\\\"r\"\n}";
        assert_eq!(locate(text, &["a".into()]), (2, 3));
        assert_eq!(locate(text, &["b".into(), "e".into()]), (3, 32));
        assert_eq!(locate(text, &["b".into(), "c".into(), 1.into(), "d".into()]), (3, 20));
        assert_eq!(locate(text, &["b".into(), "c".into(), 0.into()]), (3, 15));
        assert_eq!(locate(text, &["f".into()]), (4, 3));
        // A step not there: the deepest found.
        assert_eq!(locate(text, &["b".into(), "zz".into()]), (3, 8));
        assert_eq!(locate(text, &["nope".into()]), (1, 1));
    }
}
