//! Loading a model and its includes into one statement list.
//!
//! `include "other.gmodel"` is replaced by the statements of that file (paths
//! are relative to the including file). A file is included at most once, so a
//! diamond of includes does not define things twice; an include cycle is an
//! error naming the chain.

use crate::ast::{Stmt, StmtKind};
use crate::diag::Diagnostics;
use crate::parse::parse_file;
use crate::source::{FileId, SourceMap, Span};
use std::path::{Path, PathBuf};

/// Everything read for one model.
#[derive(Debug)]
pub struct Loaded {
    /// All files read; file 0 is the root.
    pub sources: SourceMap,
    /// The statements of all files, includes inlined in place.
    pub statements: Vec<Stmt>,
}

/// Reads `path` and everything it includes. I/O problems with the root file are
/// returned as `Err` (there is no file to point into); all other problems are
/// diagnostics.
pub fn load_path(path: &Path, diags: &mut Diagnostics) -> Result<Loaded, String> {
    let mut sources = SourceMap::new();
    let root = sources.load(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let statements = load_file(&mut sources, root, &mut vec![root], diags);
    Ok(Loaded { sources, statements })
}

/// Loads a model from text; includes are resolved relative to `path`'s folder.
pub fn load_text(path: &Path, text: &str, diags: &mut Diagnostics) -> Loaded {
    let mut sources = SourceMap::new();
    let root = sources.add(path.to_path_buf(), text.to_string());
    let statements = load_file(&mut sources, root, &mut vec![root], diags);
    Loaded { sources, statements }
}

fn load_file(sources: &mut SourceMap, file: FileId, stack: &mut Vec<FileId>, diags: &mut Diagnostics) -> Vec<Stmt> {
    let text = sources.file(file).text.clone();
    let stmts = parse_file(file, &text, diags);
    let dir = sources.file(file).path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut out = Vec::with_capacity(stmts.len());
    inline(sources, &dir, stmts, stack, diags, &mut out);
    out
}

fn inline(
    sources: &mut SourceMap,
    dir: &Path,
    stmts: Vec<Stmt>,
    stack: &mut Vec<FileId>,
    diags: &mut Diagnostics,
    out: &mut Vec<Stmt>,
) {
    for stmt in stmts {
        match stmt.kind {
            StmtKind::Include(ref rel) => include(sources, dir, rel, stmt.span, stack, diags, out),
            StmtKind::For { var, lo, hi, body } => {
                let mut inner = Vec::new();
                inline(sources, dir, body, stack, diags, &mut inner);
                out.push(Stmt { kind: StmtKind::For { var, lo, hi, body: inner }, ..stmt });
            }
            _ => out.push(stmt),
        }
    }
}

fn include(
    sources: &mut SourceMap,
    dir: &Path,
    rel: &str,
    span: Span,
    stack: &mut Vec<FileId>,
    diags: &mut Diagnostics,
    out: &mut Vec<Stmt>,
) {
    let path: PathBuf = dir.join(rel);
    let canonical = match std::fs::canonicalize(&path) {
        Ok(c) => c,
        Err(e) => {
            diags.error(span, format!("cannot include `{rel}`: {}", io_reason(&e)));
            return;
        }
    };
    if let Some(existing) = sources.find_canonical(&canonical) {
        if let Some(pos) = stack.iter().position(|f| *f == existing) {
            let chain: Vec<String> = stack[pos..]
                .iter()
                .chain(std::iter::once(&existing))
                .map(|f| sources.file(*f).path.display().to_string())
                .collect();
            diags.error(span, format!("include cycle: {}", chain.join(" -> ")));
        }
        // Already included elsewhere: include-once.
        return;
    }
    let id = match sources.load(&path) {
        Ok(id) => id,
        Err(e) => {
            diags.error(span, format!("cannot include `{rel}`: {}", io_reason(&e)));
            return;
        }
    };
    stack.push(id);
    let stmts = load_file(sources, id, stack, diags);
    stack.pop();
    out.extend(stmts);
}

fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".to_string(),
        _ => e.to_string(),
    }
}
