//! Opening a model for simulation: a `.gmodel` file is checked, its equations
//! derived, and the fastest faithful back end chosen for it.
//!
//! **The rule:** compiled code is used only for the very text it was compiled
//! from. A bundled model (compiled into this binary by `models/build.rs`) is
//! found by the hash of the file's text and everything it includes, never by
//! its name, so a file named like a bundled one but edited, or a model that
//! happens to share a name, runs interpreted. [`BackendChoice::Auto`] takes
//! the compiled code when it matches and the interpreter otherwise;
//! [`BackendChoice::Interpreted`] always interprets.

use gsim_system::System;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Which back end evaluates a model's equations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// Compiled into this binary (a bundled model whose text matches).
    Bundled,
    /// The tape interpreter: any model, no compilation.
    Interpreted,
}

impl Backend {
    /// The name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Bundled => "compiled (bundled)",
            Backend::Interpreted => "interpreted",
        }
    }
}

/// What the caller asks for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BackendChoice {
    /// Compiled code when some matches the file's text, else the interpreter.
    #[default]
    Auto,
    /// Always the interpreter.
    Interpreted,
    /// Compiled code; an error when none matches.
    Compiled,
}

/// How to open a model.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Back end wanted (default [`BackendChoice::Auto`]).
    pub backend: BackendChoice,
}

/// A model ready to simulate.
pub struct LoadedModel {
    /// The file it was read from (`None` for a bundled model opened by name).
    pub path: Option<PathBuf>,
    /// The checked model, when read from a file.
    pub compiled: Option<model_dsl::Compiled>,
    /// Its equations.
    pub system: Arc<dyn System>,
    /// Which back end they run on.
    pub backend: Backend,
    /// Hash of the model's text and its includes ([`codegen::emit::source_hash`]).
    pub source_hash: u64,
}

impl std::fmt::Debug for LoadedModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedModel").field("path", &self.path).field("backend", &self.backend).field("source_hash", &self.source_hash).finish()
    }
}

/// Why a model could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The model text has errors (render with [`model_dsl::CompileError::render`]).
    #[error("{0}")]
    Model(model_dsl::CompileError),
    /// The equations could not be derived.
    #[error("{path}: {message}")]
    Derive {
        /// The model file.
        path: String,
        /// Why.
        message: String,
    },
    /// Compiled code was asked for and none matches the file.
    #[error("{path} has no compiled code for its current text ({reason})")]
    NotCompiled {
        /// The model file.
        path: String,
        /// What was found instead.
        reason: String,
    },
    /// No bundled model has that name.
    #[error("no bundled model `{name}` (bundled: {bundled})")]
    UnknownBundled {
        /// The name asked for.
        name: String,
        /// The names there are.
        bundled: String,
    },
}

/// Opens the model file `path` with the back end `options` ask for.
pub fn open(path: &Path, options: &LoadOptions) -> Result<LoadedModel, LoadError> {
    let compiled = model_dsl::compile_path(path).map_err(LoadError::Model)?;
    let texts: Vec<&str> = compiled.sources.files().map(|(_, f)| f.text.as_str()).collect();
    let source_hash = codegen::emit::source_hash(&texts);
    let bundled = models::bundled().iter().find(|b| b.hash == source_hash);
    let (system, backend): (Arc<dyn System>, Backend) = match (options.backend, bundled) {
        (BackendChoice::Auto | BackendChoice::Compiled, Some(b)) => (Arc::new(Static(b.system)), Backend::Bundled),
        (BackendChoice::Compiled, None) => {
            return Err(LoadError::NotCompiled {
                path: path.display().to_string(),
                reason: "no bundled model has this text".to_string(),
            });
        }
        (BackendChoice::Auto | BackendChoice::Interpreted, _) => {
            let interp = codegen::Interpreter::new(&compiled.model)
                .map_err(|e| LoadError::Derive { path: path.display().to_string(), message: e.to_string() })?;
            (Arc::new(interp), Backend::Interpreted)
        }
    };
    Ok(LoadedModel { path: Some(path.to_path_buf()), compiled: Some(compiled), system, backend, source_hash })
}

/// Opens the bundled model compiled from `name` (its path relative to
/// `models/`, e.g. `golfer6.gmodel`), without reading any file.
pub fn open_bundled(name: &str) -> Result<LoadedModel, LoadError> {
    let b = models::bundled().iter().find(|b| b.file == name).ok_or_else(|| LoadError::UnknownBundled {
        name: name.to_string(),
        bundled: models::bundled().iter().map(|b| b.file).collect::<Vec<_>>().join(", "),
    })?;
    Ok(LoadedModel { path: None, compiled: None, system: Arc::new(Static(b.system)), backend: Backend::Bundled, source_hash: b.hash })
}

/// A `'static` system behind an [`Arc`], like every other back end.
struct Static(&'static dyn System);

impl System for Static {
    fn info(&self) -> &gsim_system::ModelInfo {
        self.0.info()
    }
    fn scratch_len(&self) -> usize {
        self.0.scratch_len()
    }
    fn rhs(&self, variant: usize, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        self.0.rhs(variant, x, scratch, out);
    }
    fn full(&self, variant: usize, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        self.0.full(variant, x, scratch, out);
    }
    fn aux(&self, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        self.0.aux(x, scratch, out);
    }
    fn kinematic(&self, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        self.0.kinematic(x, scratch, out);
    }
    fn backend(&self) -> &'static str {
        self.0.backend()
    }
}
