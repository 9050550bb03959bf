//! The `.gmodel` modelling language.
//!
//! Pipeline, one function per step, chained by [`compile_path`]:
//! text → [`parse`] (spanned AST, one statement at a time) → [`load`]
//! (includes: include-once, cycle detection) → [`expand`] (for-loops, name
//! interpolation, declaration ranges) → [`check`](crate::check) (names, types,
//! units, structure, physics; every error collected) → [`Model`], the span-free
//! semantic model that `codegen` consumes, plus [`ModelSpans`] and the
//! [`SourceMap`] to locate anything in it again.

pub mod ast;
mod check;
pub mod diag;
pub mod expand;
pub mod limits;
pub mod load;
pub mod model;
pub mod parse;
pub mod source;
mod split;
mod summary;
pub mod units;

pub use check::{Checked, check, check_with};
pub use diag::{Diagnostic, Diagnostics, Severity};
pub use model::{Model, ModelSpans};
pub use source::{FileId, SourceMap, Span};
pub use summary::summary;

use std::path::Path;

/// A model that passed every check.
#[derive(Debug)]
pub struct Compiled {
    /// The semantic model.
    pub model: Model,
    /// Where its entities were written.
    pub spans: ModelSpans,
    /// The files it was read from.
    pub sources: SourceMap,
    /// Warnings (the model is usable).
    pub warnings: Diagnostics,
}

/// Why a model could not be compiled.
#[derive(Debug)]
pub enum CompileError {
    /// The root file could not be read.
    Io(String),
    /// The model has errors.
    Invalid {
        /// The files read.
        sources: SourceMap,
        /// Every problem found.
        diagnostics: Diagnostics,
    },
}

impl CompileError {
    /// The errors as `gsim` prints them.
    pub fn render(&self) -> String {
        match self {
            CompileError::Io(m) => format!("error: {m}\n"),
            CompileError::Invalid { sources, diagnostics } => diagnostics.render(sources),
        }
    }

    /// Number of errors (1 for an I/O failure).
    pub fn error_count(&self) -> usize {
        match self {
            CompileError::Io(_) => 1,
            CompileError::Invalid { diagnostics, .. } => {
                diagnostics.sorted().iter().filter(|d| d.severity == Severity::Error).count()
            }
        }
    }
}

impl std::fmt::Display for CompileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.render().trim_end())
    }
}

impl std::error::Error for CompileError {}

/// Reads, checks and lowers the model at `path` (and what it includes).
pub fn compile_path(path: &Path) -> Result<Compiled, CompileError> {
    let mut diags = Diagnostics::new();
    let loaded = load::load_path(path, &mut diags).map_err(CompileError::Io)?;
    finish(path, loaded, diags)
}

/// Checks model text as if it were the file `path` (includes resolve relative
/// to it).
pub fn compile_str(path: &Path, text: &str) -> Result<Compiled, CompileError> {
    let mut diags = Diagnostics::new();
    let loaded = load::load_text(path, text, &mut diags);
    finish(path, loaded, diags)
}

fn finish(path: &Path, loaded: load::Loaded, mut diags: Diagnostics) -> Result<Compiled, CompileError> {
    let before = diags.len();
    let stmts = expand::expand(loaded.statements, &mut diags);
    // A loop or name that did not expand is lost too.
    let lost = loaded.lost || diags.len() > before;
    let name = path.file_stem().map_or_else(|| "model".to_string(), |s| s.to_string_lossy().into_owned());
    let checked = check_with(&loaded.sources, &stmts, &name, lost);
    diags.extend(checked.diagnostics);
    match checked.model {
        Some(model) if !diags.has_errors() => {
            Ok(Compiled { model, spans: checked.spans, sources: loaded.sources, warnings: diags })
        }
        _ => Err(CompileError::Invalid { sources: loaded.sources, diagnostics: diags }),
    }
}
