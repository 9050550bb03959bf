//! Diagnostics: located errors, collected rather than thrown, rendered as
//! `PATH:LINE:COL: error: MESSAGE` followed by the source line and a caret.
//!
//! Every check pushes into a [`Diagnostics`] list and carries on, so one run of
//! `gsim check` reports every problem it can find. Suggestions ("did you mean")
//! are part of the message so that the one-line form is useful on its own.

use crate::source::{SourceMap, Span};
use std::fmt::Write as _;

/// How serious a diagnostic is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    /// The model cannot be used.
    Error,
    /// The model is usable, but probably not what was meant.
    Warning,
}

/// A secondary location, such as where a duplicate name was first defined.
#[derive(Clone, Debug, PartialEq)]
pub struct Note {
    /// Where.
    pub span: Span,
    /// What is there.
    pub message: String,
}

/// One located message.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    /// Error or warning.
    pub severity: Severity,
    /// Where the problem is.
    pub span: Span,
    /// What is wrong, with the fix when it is obvious.
    pub message: String,
    /// Related locations.
    pub notes: Vec<Note>,
}

impl Diagnostic {
    /// An error at `span`. Control characters in the message (echoed from
    /// source text) are escaped, here once for every message.
    pub fn error(span: Span, message: impl Into<String>) -> Diagnostic {
        Diagnostic { severity: Severity::Error, span, message: escape(&message.into()), notes: Vec::new() }
    }

    /// A warning at `span`.
    pub fn warning(span: Span, message: impl Into<String>) -> Diagnostic {
        Diagnostic { severity: Severity::Warning, span, message: escape(&message.into()), notes: Vec::new() }
    }

    /// Adds a note pointing at another location.
    pub fn with_note(mut self, span: Span, message: impl Into<String>) -> Diagnostic {
        self.notes.push(Note { span, message: escape(&message.into()) });
        self
    }

    /// Renders the diagnostic: the located one-line form, the source line, a caret.
    pub fn render(&self, sources: &SourceMap) -> String {
        let mut out = String::new();
        let kind = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        let _ = writeln!(out, "{}: {}: {}", sources.location(self.span), kind, self.message);
        render_excerpt(&mut out, sources, self.span);
        for note in &self.notes {
            let _ = writeln!(out, "{}: note: {}", sources.location(note.span), note.message);
            render_excerpt(&mut out, sources, note.span);
        }
        out
    }
}

fn render_excerpt(out: &mut String, sources: &SourceMap, span: Span) {
    let file = sources.file(span.file);
    if file.text.is_empty() {
        return;
    }
    let (line, col) = file.line_col(span.start as usize);
    let text = file.line_text(line);
    let (end_line, end_col) = file.line_col(span.end as usize);
    let width = if end_line == line { end_col.saturating_sub(col).max(1) } else { 1 };
    let width = width.min(text.chars().count().saturating_sub(col - 1).max(1));
    let gutter = line.to_string();
    // The line as shown (control characters escaped), and the caret under
    // the same characters.
    let mut shown = String::new();
    let mut pad = String::new();
    let mut carets = 0;
    for (i, c) in text.chars().enumerate() {
        let e = if c == '\t' { "\t".to_string() } else { escape_char(c) };
        let w = e.chars().count();
        if i + 1 < col {
            pad.push_str(&if c == '\t' { "\t".to_string() } else { " ".repeat(w) });
        } else if i + 1 < col + width {
            carets += w;
        }
        shown.push_str(&e);
    }
    let _ = writeln!(out, "{gutter} | {shown}");
    let _ = writeln!(out, "{} | {}{}", " ".repeat(gutter.len()), pad, "^".repeat(carets.max(1)));
}

/// `s` with control characters (tab excepted), line separators and the
/// bidirectional overrides escaped (`\u{0}`), so that text echoed from a
/// model cannot garble or disguise a terminal's output.
pub fn escape(s: &str) -> String {
    if !s.chars().any(needs_escape) {
        return s.to_string();
    }
    s.chars().map(escape_char).collect()
}

fn needs_escape(c: char) -> bool {
    (c.is_control() && c != '\t') || matches!(c, '\u{2028}' | '\u{2029}' | '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
}

fn escape_char(c: char) -> String {
    if needs_escape(c) { format!("\\u{{{:x}}}", c as u32) } else { c.to_string() }
}

/// An ordered collection of diagnostics.
#[derive(Clone, Debug, Default)]
pub struct Diagnostics {
    items: Vec<Diagnostic>,
}

impl Diagnostics {
    /// An empty list.
    pub fn new() -> Diagnostics {
        Diagnostics::default()
    }

    /// Adds one.
    pub fn push(&mut self, d: Diagnostic) {
        self.items.push(d);
    }

    /// Adds an error.
    pub fn error(&mut self, span: Span, message: impl Into<String>) {
        self.push(Diagnostic::error(span, message));
    }

    /// Whether any error (not warning) was reported.
    pub fn has_errors(&self) -> bool {
        self.items.iter().any(|d| d.severity == Severity::Error)
    }

    /// All diagnostics in source order (file, then offset), duplicates removed.
    pub fn sorted(&self) -> Vec<Diagnostic> {
        let mut v = self.items.clone();
        v.sort_by_key(|d| (d.span.file, d.span.start, d.span.end));
        v.dedup_by(|a, b| a.span == b.span && a.message == b.message);
        v
    }

    /// Number of diagnostics.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Renders all of them in source order.
    pub fn render(&self, sources: &SourceMap) -> String {
        self.sorted().iter().map(|d| d.render(sources)).collect()
    }

    /// Moves all diagnostics of `other` into this list.
    pub fn extend(&mut self, other: Diagnostics) {
        self.items.extend(other.items);
    }
}

pub use gsim_system::suggest;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggestions_find_typos_and_case() {
        assert_eq!(suggest("TLT", ["TILT", "INTAB", "N"]), Some("TILT"));
        assert_eq!(suggest("simprot", ["SIMPROT"]), Some("SIMPROT"));
        assert_eq!(suggest("XYZW", ["N", "A"]), None);
    }

    #[test]
    fn render_has_location_line_and_caret() {
        let mut sm = SourceMap::new();
        let f = sm.add("m.gmodel", "frames A\nsimprot(N, TLT, 3, Q)\n");
        let d = Diagnostic::error(Span::new(f, 20, 23), "unknown frame `TLT`; did you mean `TILT`?");
        let r = d.render(&sm);
        assert!(r.starts_with("m.gmodel:2:12: error: unknown frame `TLT`"), "{r}");
        assert!(r.contains("2 | simprot(N, TLT, 3, Q)\n  |            ^^^\n"), "{r}");
    }
}
