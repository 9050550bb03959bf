//! Source files, spans and the loader that resolves `include`.
//!
//! Every span in the AST points into a [`SourceMap`] file by byte offset; line and
//! column are computed only when a diagnostic is rendered. Keeping offsets (not
//! line/column pairs) makes spans cheap to copy and compare, and lets pest's byte
//! positions be used unchanged.

use crate::limits::{MAX_FILE_BYTES, MAX_MODEL_BYTES};
use std::io::Read as _;
use std::path::{Path, PathBuf};

/// Identifies one loaded file in a [`SourceMap`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FileId(pub u32);

/// A byte range in one source file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Span {
    /// The file the range is in.
    pub file: FileId,
    /// First byte.
    pub start: u32,
    /// One past the last byte.
    pub end: u32,
}

impl Span {
    /// A span covering `start..end` in `file`.
    pub fn new(file: FileId, start: usize, end: usize) -> Span {
        Span { file, start: start as u32, end: end as u32 }
    }

    /// The smallest span covering both (they must be in the same file).
    pub fn to(self, other: Span) -> Span {
        debug_assert_eq!(self.file, other.file);
        Span { file: self.file, start: self.start.min(other.start), end: self.end.max(other.end) }
    }
}

/// One loaded source file.
#[derive(Debug)]
pub struct SourceFile {
    /// The path as the user (or the including file) wrote it, used in diagnostics.
    pub path: PathBuf,
    /// The canonical path, used to detect include cycles and double includes.
    pub canonical: PathBuf,
    /// The text. A lone carriage return (old Mac line ends) is stored as a
    /// newline: one byte for one, so offsets are those of the file.
    pub text: String,
    /// Byte offset and value of the first byte that was not UTF-8, if any:
    /// the text then has U+FFFD in its place and is not parsed.
    pub invalid_utf8: Option<(usize, u8)>,
    line_starts: Vec<usize>,
}

impl SourceFile {
    fn new(path: PathBuf, canonical: PathBuf, mut text: String) -> SourceFile {
        if text.contains('\r') {
            text = lone_cr_to_lf(&text);
        }
        let mut line_starts = vec![0];
        line_starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        SourceFile { path, canonical, text, invalid_utf8: None, line_starts }
    }

    /// 1-based line and column (in characters) of a byte offset.
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let line = self.line_starts.partition_point(|&s| s <= offset) - 1;
        let start = self.line_starts[line];
        let mut col = self.text[start..floor_char_boundary(&self.text, offset)].chars().count();
        // A byte order mark is invisible in an editor: columns on line 1 count
        // from after it.
        if line == 0 && self.text.starts_with('\u{feff}') {
            col = col.saturating_sub(1);
        }
        (line + 1, col + 1)
    }

    /// The text of 1-based line `line`, without its newline.
    pub fn line_text(&self, line: usize) -> &str {
        let start = self.line_starts[line - 1];
        let end = self.line_starts.get(line).copied().unwrap_or(self.text.len());
        let text = self.text[start..end].trim_end_matches(['\n', '\r']);
        // Without the byte order mark, to match `line_col`.
        if line == 1 { text.strip_prefix('\u{feff}').unwrap_or(text) } else { text }
    }
}

/// `\r` not followed by `\n` becomes `\n` (same length).
fn lone_cr_to_lf(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '\r' && chars.peek() != Some(&'\n') {
            out.push('\n');
        } else {
            out.push(c);
        }
    }
    out
}

/// Reads a model file: a regular file (not a folder, FIFO or device, which
/// could block or never end) of at most `limit` bytes, read through a
/// bounded reader so that a file growing meanwhile cannot exceed it.
fn read_bounded(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    use std::io::{Error, ErrorKind};
    let not_file = |m: &std::fs::Metadata| -> Option<Error> {
        if m.is_file() {
            return None;
        }
        let what = if m.is_dir() { "a folder" } else { "not a regular file (a device, FIFO or socket)" };
        Some(Error::new(ErrorKind::InvalidInput, format!("is {what}; only regular files can be models")))
    };
    let too_large = |n: u64| {
        let at_most = if limit < MAX_FILE_BYTES { "the model's files together may have at most" } else { "a model file may have at most" };
        Error::new(ErrorKind::InvalidData, format!("too large ({n} bytes; {at_most} {} MiB)", limit_mib(limit)))
    };
    // Checked before opening: opening a FIFO blocks until a writer comes.
    let meta = std::fs::metadata(path)?;
    if let Some(e) = not_file(&meta) {
        return Err(e);
    }
    if meta.len() > limit {
        return Err(too_large(meta.len()));
    }
    let file = std::fs::File::open(path)?;
    if let Some(e) = not_file(&file.metadata()?) {
        return Err(e);
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// A byte count in MiB, for messages.
fn limit_mib(n: u64) -> String {
    let mib = n as f64 / f64::from(1 << 20);
    if mib.fract() == 0.0 { format!("{mib}") } else { format!("{mib:.1}") }
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// All files loaded for one model, in load order. File 0 is the root model.
#[derive(Debug, Default)]
pub struct SourceMap {
    files: Vec<SourceFile>,
    /// Bytes of all files so far, against [`MAX_MODEL_BYTES`].
    total: u64,
}

impl SourceMap {
    /// An empty map.
    pub fn new() -> SourceMap {
        SourceMap::default()
    }

    /// Adds a file from text (no file system access); used for the root of
    /// in-memory models and by tests.
    pub fn add(&mut self, path: impl Into<PathBuf>, text: impl Into<String>) -> FileId {
        let path = path.into();
        let canonical = std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
        let text = text.into();
        self.total += text.len() as u64;
        self.files.push(SourceFile::new(path, canonical, text));
        FileId(self.files.len() as u32 - 1)
    }

    /// Reads a file from disk and adds it: a regular file within the size
    /// limits ([`MAX_FILE_BYTES`], and [`MAX_MODEL_BYTES`] for all files of the
    /// map together). Text that is not UTF-8 is added with U+FFFD in place of
    /// the bad bytes and [`SourceFile::invalid_utf8`] set, so that the error
    /// can point at the first bad byte.
    pub fn load(&mut self, path: &Path) -> std::io::Result<FileId> {
        let left = MAX_MODEL_BYTES.saturating_sub(self.total);
        let bytes = read_bounded(path, MAX_FILE_BYTES.min(left))?;
        let (text, invalid) = match String::from_utf8(bytes) {
            Ok(t) => (t, None),
            Err(e) => {
                let at = e.utf8_error().valid_up_to();
                let byte = e.as_bytes()[at];
                (String::from_utf8_lossy(e.as_bytes()).into_owned(), Some((at, byte)))
            }
        };
        let id = self.add(path.to_path_buf(), text);
        self.files[id.0 as usize].invalid_utf8 = invalid;
        Ok(id)
    }

    /// The file with this id.
    pub fn file(&self, id: FileId) -> &SourceFile {
        &self.files[id.0 as usize]
    }

    /// All files, in load order.
    pub fn files(&self) -> impl Iterator<Item = (FileId, &SourceFile)> {
        self.files.iter().enumerate().map(|(i, f)| (FileId(i as u32), f))
    }

    /// The file already loaded from this canonical path, if any.
    pub fn find_canonical(&self, canonical: &Path) -> Option<FileId> {
        self.files.iter().position(|f| f.canonical == canonical).map(|i| FileId(i as u32))
    }

    /// The text a span covers.
    pub fn snippet(&self, span: Span) -> &str {
        let text = &self.file(span.file).text;
        let start = floor_char_boundary(text, (span.start as usize).min(text.len()));
        let end = floor_char_boundary(text, (span.end as usize).min(text.len()));
        &text[start..end]
    }

    /// `PATH:LINE:COL` of the start of a span.
    pub fn location(&self, span: Span) -> String {
        let file = self.file(span.file);
        let (line, col) = file.line_col(span.start as usize);
        format!("{}:{}:{}", crate::diag::escape(&file.path.display().to_string()), line, col)
    }
}
