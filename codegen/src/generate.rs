//! The one entry point every user of the code generator calls: `build.rs`
//! scripts, the `gmodel!` proc-macro, `gsim codegen` and the tests.

use crate::emit::{emit_module, source_hash};
use proc_macro2::TokenStream;
use std::path::{Path, PathBuf};

/// Generated code for one model file.
#[derive(Debug)]
pub struct Generated {
    /// `pub mod <module> { ... }`.
    pub tokens: TokenStream,
    /// Every file the model was read from (the model and its includes), for
    /// rebuild tracking.
    pub sources: Vec<PathBuf>,
    /// Hash of those files' texts.
    pub hash: u64,
}

/// Why code could not be generated.
#[derive(Debug)]
pub enum GenerateError {
    /// The model has errors (rendered `PATH:LINE:COL: error: ...` lines).
    Model(String),
    /// The equations could not be derived.
    Derive(String),
}

impl std::fmt::Display for GenerateError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GenerateError::Model(m) => f.write_str(m.trim_end()),
            GenerateError::Derive(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for GenerateError {}

/// Compiles the model at `path`, derives its equations and emits them as
/// module `module` (default: the file stem, made a Rust identifier).
pub fn generate(path: &Path, module: Option<&str>) -> Result<Generated, GenerateError> {
    let c = model_dsl::compile_path(path).map_err(|e| GenerateError::Model(e.render()))?;
    let eq = crate::derive(&c.model).map_err(|e| GenerateError::Derive(format!("{}: {e}", path.display())))?;
    let texts: Vec<&str> = c.sources.files().map(|(_, f)| f.text.as_str()).collect();
    let hash = source_hash(&texts);
    let sources: Vec<PathBuf> = c.sources.files().map(|(_, f)| f.canonical.clone()).collect();
    let stem = path.file_stem().map_or_else(|| "model".to_string(), |s| s.to_string_lossy().into_owned());
    let tokens = emit_module(&eq, module.unwrap_or(&stem), hash).map_err(|e| GenerateError::Derive(e.0))?;
    Ok(Generated { tokens, sources, hash })
}

/// For `build.rs`: generates `path` into `out_file`, and tells cargo to rerun
/// when the model or anything it includes changes. A model error is printed
/// with its file, line and column and fails the build.
pub fn build_rs(path: &Path, out_file: &Path) {
    println!("cargo::rerun-if-changed={}", path.display());
    match generate(path, None) {
        Ok(g) => {
            for s in &g.sources {
                println!("cargo::rerun-if-changed={}", s.display());
            }
            if let Err(e) = std::fs::write(out_file, g.tokens.to_string()) {
                println!("cargo::error=cannot write {}: {e}", out_file.display());
                std::process::exit(1);
            }
        }
        Err(e) => {
            for line in e.to_string().lines().filter(|l| !l.starts_with(' ') && !l.contains(" | ")) {
                println!("cargo::error={line}");
            }
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}
