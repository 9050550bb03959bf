//! Loading a model and its includes into one statement list.
//!
//! `include "other.gmodel"` is replaced by the statements of that file (paths
//! are relative to the including file). A file is included at most once, so a
//! diamond of includes does not define things twice; an include cycle is an
//! error naming the chain.
//!
//! What may be included (`docs/language.md`, *Composition and repetition*),
//! so that a service checking untrusted models can rely on it: a relative
//! path (absolute ones are refused before the file system is touched) that
//! names a `.gmodel` file, and that is still a regular `.gmodel` file after
//! symbolic links are resolved. `..` is allowed (models include
//! `../golfer6.gmodel`); no other file is ever opened, so an error can show
//! the text of no file but a model's. Sizes and include depth are limited
//! ([`crate::limits`]).

use crate::ast::{Stmt, StmtKind};
use crate::diag::{Diagnostics, escape};
use crate::limits::MAX_INCLUDE_DEPTH;
use crate::parse::parse_file_counting;
use crate::source::{FileId, SourceMap, Span};
use std::path::{Component, Path, PathBuf};

/// Everything read for one model.
#[derive(Debug)]
pub struct Loaded {
    /// All files read; file 0 is the root.
    pub sources: SourceMap,
    /// The statements of all files, includes inlined in place.
    pub statements: Vec<Stmt>,
    /// Whether statements were lost (syntax errors, unreadable includes):
    /// the checker then does not report what they might have defined as
    /// missing.
    pub lost: bool,
}

/// Reads `path` and everything it includes. I/O problems with the root file are
/// returned as `Err` (there is no file to point into); all other problems are
/// diagnostics.
pub fn load_path(path: &Path, diags: &mut Diagnostics) -> Result<Loaded, String> {
    let mut sources = SourceMap::new();
    let root = sources.load(path).map_err(|e| format!("cannot read {}: {}", path.display(), io_reason(&e)))?;
    let mut lost = false;
    let statements = load_file(&mut sources, root, &mut vec![root], diags, &mut lost);
    Ok(Loaded { sources, statements, lost })
}

/// Loads a model from text; includes are resolved relative to `path`'s folder.
pub fn load_text(path: &Path, text: &str, diags: &mut Diagnostics) -> Loaded {
    let mut sources = SourceMap::new();
    let limit = crate::limits::MAX_FILE_BYTES;
    if text.len() as u64 > limit {
        // Not kept: only its size is reported.
        let root = sources.add(path.to_path_buf(), String::new());
        diags.error(
            Span::new(root, 0, 0),
            format!("the model is too large ({} bytes; a model file may have at most {} MiB)", text.len(), limit >> 20),
        );
        return Loaded { sources, statements: Vec::new(), lost: true };
    }
    let root = sources.add(path.to_path_buf(), text.to_string());
    let mut lost = false;
    let statements = load_file(&mut sources, root, &mut vec![root], diags, &mut lost);
    Loaded { sources, statements, lost }
}

fn load_file(
    sources: &mut SourceMap,
    file: FileId,
    stack: &mut Vec<FileId>,
    diags: &mut Diagnostics,
    lost: &mut bool,
) -> Vec<Stmt> {
    let f = sources.file(file);
    if let Some((at, byte)) = f.invalid_utf8 {
        // The replacement character stands where the bad byte was.
        let end = at + f.text[at..].chars().next().map_or(0, char::len_utf8);
        diags.error(Span::new(file, at, end), format!("not UTF-8 text (invalid byte 0x{byte:02X} at offset {at}); save the file as UTF-8"));
        *lost = true;
        return Vec::new();
    }
    let text = f.text.clone();
    let (stmts, dropped) = parse_file_counting(file, &text, diags);
    *lost |= dropped > 0;
    let dir = sources.file(file).path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut out = Vec::with_capacity(stmts.len());
    inline(sources, &dir, stmts, stack, diags, &mut out, lost);
    out
}

fn inline(
    sources: &mut SourceMap,
    dir: &Path,
    stmts: Vec<Stmt>,
    stack: &mut Vec<FileId>,
    diags: &mut Diagnostics,
    out: &mut Vec<Stmt>,
    lost: &mut bool,
) {
    for stmt in stmts {
        match stmt.kind {
            StmtKind::Include(ref rel) => {
                if !include(sources, dir, rel, stmt.span, stack, diags, out, lost) {
                    *lost = true;
                }
            }
            StmtKind::For { var, lo, hi, body } => {
                let mut inner = Vec::new();
                inline(sources, dir, body, stack, diags, &mut inner, lost);
                out.push(Stmt { kind: StmtKind::For { var, lo, hi, body: inner }, ..stmt });
            }
            _ => out.push(stmt),
        }
    }
}

/// Why `rel` may not be included, judged on the text alone.
fn refused(rel: &str) -> Option<&'static str> {
    let p = Path::new(rel);
    if rel.is_empty() {
        return Some("the file name is empty");
    }
    if p.is_absolute() || p.components().any(|c| matches!(c, Component::RootDir | Component::Prefix(_))) || rel.starts_with('~') {
        return Some("include paths must be relative to the including file");
    }
    if p.extension().is_none_or(|x| x != "gmodel") {
        return Some("only `.gmodel` files can be included");
    }
    None
}

/// Inlines one include; whether its statements were all read.
#[allow(clippy::too_many_arguments)]
fn include(
    sources: &mut SourceMap,
    dir: &Path,
    rel: &str,
    span: Span,
    stack: &mut Vec<FileId>,
    diags: &mut Diagnostics,
    out: &mut Vec<Stmt>,
    lost: &mut bool,
) -> bool {
    let shown = escape(rel);
    if let Some(why) = refused(rel) {
        diags.error(span, format!("cannot include `{shown}`: {why}"));
        return false;
    }
    let path: PathBuf = dir.join(rel);
    let canonical = match std::fs::canonicalize(&path) {
        Ok(c) => c,
        Err(e) => {
            diags.error(span, format!("cannot include `{shown}`: {}", io_reason(&e)));
            return false;
        }
    };
    // A link named `.gmodel` must lead to a `.gmodel` file too.
    if canonical.extension().is_none_or(|x| x != "gmodel") {
        diags.error(span, format!("cannot include `{shown}`: it links to a file that is not a `.gmodel` file"));
        return false;
    }
    if let Some(existing) = sources.find_canonical(&canonical) {
        if let Some(pos) = stack.iter().position(|f| *f == existing) {
            let chain: Vec<String> = stack[pos..]
                .iter()
                .chain(std::iter::once(&existing))
                .map(|f| escape(&sources.file(*f).path.display().to_string()))
                .collect();
            diags.error(span, format!("include cycle: {}", chain.join(" -> ")));
            return false;
        }
        // Already included elsewhere: include-once.
        return true;
    }
    if stack.len() >= MAX_INCLUDE_DEPTH {
        diags.error(span, format!("cannot include `{shown}`: includes are nested too deeply (more than {MAX_INCLUDE_DEPTH} files)"));
        return false;
    }
    let id = match sources.load(&path) {
        Ok(id) => id,
        Err(e) => {
            diags.error(span, format!("cannot include `{shown}`: {}", io_reason(&e)));
            return false;
        }
    };
    stack.push(id);
    let stmts = load_file(sources, id, stack, diags, lost);
    stack.pop();
    out.extend(stmts);
    true
}

fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".to_string(),
        _ => e.to_string(),
    }
}
