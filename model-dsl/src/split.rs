//! Cuts a source file into logical statements and `for ... end` blocks.
//!
//! The language is line-oriented like Autolev: a statement ends at a newline
//! unless a bracket is still open or the line ends with `,`, a binary operator,
//! `=` or `\`; `;` also ends a statement. Splitting before parsing means that a
//! syntax error costs one statement, never the rest of the file, and that the
//! pest grammar only ever sees one statement.

use crate::diag::Diagnostics;
use crate::limits::{MAX_NESTING, too_deep};
use crate::source::{FileId, Span};

/// One piece of a file.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Piece {
    /// A logical statement: byte range in the file.
    Statement(usize, usize),
    /// `for` header, body pieces, and the range of the `end`.
    Block { header: (usize, usize), body: Vec<Piece> },
    /// Statements dropped (a `for` nested too deeply, with its body), already
    /// reported.
    Skipped,
}

/// Splits `text` (the contents of `file`) into pieces. Unbalanced `for`/`end`
/// are reported into `diags`.
pub(crate) fn split(file: FileId, text: &str, diags: &mut Diagnostics) -> Vec<Piece> {
    let lines = logical_lines(text);
    let mut stack: Vec<((usize, usize), Vec<Piece>)> = Vec::new();
    let mut top: Vec<Piece> = Vec::new();
    // `for` blocks opened beyond the nesting limit: skipped, with their
    // bodies, up to their `end` (one error for the outermost of them).
    let mut skipped = 0usize;
    for (start, end) in lines {
        let s = &text[start..end];
        let word = first_word(s);
        if word == "for" {
            if skipped > 0 || stack.len() >= MAX_NESTING {
                if skipped == 0 {
                    diags.error(Span::new(file, start, start + 3), too_deep());
                    let piece = Piece::Skipped;
                    match stack.last_mut() {
                        Some((_, b)) => b.push(piece),
                        None => top.push(piece),
                    }
                }
                skipped += 1;
                continue;
            }
            stack.push(((start, end), Vec::new()));
            continue;
        }
        if skipped > 0 {
            if s == "end" {
                skipped -= 1;
            }
            continue;
        }
        if s == "end" {
            match stack.pop() {
                Some((header, body)) => {
                    let piece = Piece::Block { header, body };
                    match stack.last_mut() {
                        Some((_, b)) => b.push(piece),
                        None => top.push(piece),
                    }
                }
                None => diags.error(Span::new(file, start, start + 3), "`end` without a matching `for`"),
            }
            continue;
        }
        let piece = Piece::Statement(start, end);
        match stack.last_mut() {
            Some((_, b)) => b.push(piece),
            None => top.push(piece),
        }
    }
    while let Some((header, body)) = stack.pop() {
        diags.error(
            Span::new(file, header.0, header.1),
            "`for` without a matching `end`",
        );
        // Keep the body so its own errors are still reported.
        let piece = Piece::Block { header, body };
        match stack.last_mut() {
            Some((_, b)) => b.push(piece),
            None => top.push(piece),
        }
    }
    top
}

fn first_word(s: &str) -> &str {
    let end = s.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).unwrap_or(s.len());
    &s[..end]
}

/// Byte ranges of the logical lines of `text`, without leading blanks, trailing
/// blanks or trailing comments; empty and comment-only lines are skipped.
fn logical_lines(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut depth: i32 = 0;
    let mut start: Option<usize> = None;
    let mut last_sig: Option<(usize, u8)> = None; // last significant byte and its index
    // A UTF-8 byte order mark (Windows editors write one) is not part of the
    // first statement.
    let mut i = if text.starts_with('\u{feff}') { '\u{feff}'.len_utf8() } else { 0 };
    let mut in_string = false;
    while i < bytes.len() {
        let c = bytes[i];
        if in_string {
            if c == b'"' {
                in_string = false;
                last_sig = Some((i, c));
            } else if c == b'\n' {
                in_string = false; // unterminated string: the parser will say so
                continue;
            } else if !matches!(c, b' ' | b'\t' | b'\r') {
                // Keep an unterminated string's text in its statement, so the
                // error shows it; recorded as a quote, so that a trailing `,`
                // inside the string does not continue the statement.
                last_sig = Some((i, b'"'));
            }
            i += 1;
            continue;
        }
        match c {
            b'%' => {
                // Comment to end of line.
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
                continue;
            }
            b'\n' | b';' => {
                // A newline continues the statement after `,`, an operator, `=`,
                // `:` or `\`, or inside an open bracket when the next line is
                // indented or closes a bracket: an unclosed `(` then costs one
                // statement, not the rest of the file.
                let next = bytes.get(i + 1).copied();
                let continues = c == b'\n'
                    && (matches!(last_sig, Some((_, b',' | b'+' | b'-' | b'*' | b'/' | b'^' | b'=' | b'\\' | b':')))
                        || depth > 0 && matches!(next, Some(b' ' | b'\t' | b')' | b']' | b'}')));
                if !continues {
                    if let (Some(s), Some((e, _))) = (start, last_sig) {
                        out.push((s, e + 1));
                    }
                    start = None;
                    last_sig = None;
                    depth = 0;
                }
                i += 1;
                continue;
            }
            b' ' | b'\t' | b'\r' => {
                i += 1;
                continue;
            }
            b'"' => in_string = true,
            b'(' | b'[' | b'{' => depth += 1,
            b')' | b']' | b'}' => depth = (depth - 1).max(0),
            _ => {}
        }
        if start.is_none() {
            start = Some(i);
        }
        // A `>` closing a vector name (`N1>`) is not an operator; `-` and the
        // like are. Multi-byte UTF-8 is simply carried along.
        last_sig = Some((i, c));
        i += 1;
    }
    if let (Some(s), Some((e, _))) = (start, last_sig) {
        out.push((s, e + 1));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pieces(text: &str) -> Vec<String> {
        let mut d = Diagnostics::new();
        fn flat(text: &str, p: &[Piece], out: &mut Vec<String>) {
            for piece in p {
                match piece {
                    Piece::Statement(s, e) => out.push(text[*s..*e].to_string()),
                    Piece::Block { header, body } => {
                        out.push(format!("<{}>", &text[header.0..header.1]));
                        flat(text, body, out);
                        out.push("</>".into());
                    }
                    Piece::Skipped => out.push("<skipped>".into()),
                }
            }
        }
        let p = split(FileId(0), text, &mut d);
        let mut out = Vec::new();
        flat(text, &p, &mut out);
        out
    }

    #[test]
    fn continuation_rules() {
        let t = "frames A, B,\n  C % comment\nX = (1 +\n 2)\nY = 3 +\n 4; Z = 5\n\n% only comment\nF(a\n  b)\nG(\nH = 1\n";
        assert_eq!(
            pieces(t),
            vec!["frames A, B,\n  C", "X = (1 +\n 2)", "Y = 3 +\n 4", "Z = 5", "F(a\n  b)", "G(", "H = 1"]
        );
    }

    #[test]
    fn blocks_nest() {
        let t = "for i = 1:2\n  for j = 1:2\n    X{i}{j} = 1\n  end\nend\nY = 2\n";
        assert_eq!(pieces(t), vec!["<for i = 1:2>", "<for j = 1:2>", "X{i}{j} = 1", "</>", "</>", "Y = 2"]);
    }

    #[test]
    fn unbalanced_blocks_are_reported() {
        let mut d = Diagnostics::new();
        split(FileId(0), "end\nfor i = 1:2\n", &mut d);
        assert_eq!(d.len(), 2);
    }
}
