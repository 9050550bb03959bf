//! Opening a model for simulation: a `.gmodel` file is checked, its equations
//! derived, and the fastest faithful back end chosen for it.
//!
//! **The rule:** compiled code is used only for the very text it was compiled
//! from. A bundled model (compiled into this binary by `models/build.rs`) is
//! found by the hash of the file's text and everything it includes, never by
//! its name, so a file named like a bundled one but edited, or a model that
//! happens to share a name, is not taken for it. Any other model file can be
//! compiled on demand into a cache ([`compile_cached`], or
//! [`BackendChoice::Compiled`]) and is found there by content on later runs.
//!
//! | [`BackendChoice`] | bundled code matches | cached entry for the key | otherwise |
//! |---|---|---|---|
//! | `Auto` (default) | [`Backend::Bundled`] | [`Backend::Cached`] | interpreter (never compiles) |
//! | `Compiled` | [`Backend::Bundled`] | [`Backend::Cached`] | compiles now, then [`Backend::Cached`] |
//! | `Interpreted` | interpreter | interpreter | interpreter |
//!
//! # The cache
//!
//! The folder is [`LoadOptions::cache_dir`] if set, else `$GSIM_CACHE_DIR`,
//! else `$XDG_CACHE_HOME/gsim`, else `$HOME/.cache/gsim` ([`cache_dir`]).
//! Each compiled model is a folder `models/<stem>-<source hash>-<key>/` with
//! the shared library, the Rust source it was built from and a `manifest`
//! (`name = value` lines: model path, source hash, key, build time and
//! duration, rustc version, and the library's file name, size and hash).
//! `system/<key>/` holds `gsim_system` built as an rlib (once per compiler),
//! `tmp/` the builds in progress. A folder is built in `tmp/` and renamed into
//! place, so two processes compiling the same model at once each build, one
//! rename wins, and neither ever sees a half-written entry.
//!
//! **Clearing it:** delete the folder (`rm -rf ~/.cache/gsim`), or one entry
//! (`rm -rf ~/.cache/gsim/models/golfer6-*`); anything missing is rebuilt on
//! demand. Old entries are never removed automatically: an edited model gets a
//! new entry and the old one stays until deleted.
//!
//! # The key
//!
//! A 128-bit FNV-1a hash (stable across builds, not cryptographic) of
//! everything the compiled result depends on: the **generated Rust text** (so
//! a change of `codegen` is a new key even for the same model text; the text
//! embeds the model's source hash), the shim's ABI version and source, the
//! `gsim-system` source, the output of `rustc -vV` and the compiler flags.
//! Computing it means deriving and emitting the model's code: for golfer6
//! about 0.2 s (derive 20 ms, emission 175 ms, its text 25 ms), so `Auto`
//! first looks for any entry built from the same model text (a folder name
//! with its source hash) and goes straight to the interpreter when there is
//! none; `rustc -vV` runs once per process. A computed key is remembered in
//! `keys/`, by the running executable's identity, the source hash and
//! `rustc -vV` (what the key is a function of), so opening a compiled model
//! again skips the code generation; a build always computes its key afresh.
//!
//! # Building
//!
//! [`compile_cached`] writes the shim (`shim/shim.rs`, embedded in this
//! binary) followed by the generated module and runs `rustc` directly, no
//! cargo and no network: first `gsim_system` as an rlib (its source embedded
//! with `include_str!`), then the model as a `cdylib` against it, with
//! `-C opt-level=3 -C codegen-units=16 -C debuginfo=0 -C strip=debuginfo
//! -C panic=unwind`, edition 2024. The compiler is [`LoadOptions::rustc`],
//! else `$RUSTC`, else `rustc` on `PATH`, else `$HOME/.cargo/bin/rustc`.
//! [`LoadOptions::progress`] prints what is compiled and how long it took.
//!
//! # The ABI
//!
//! The library has its own copy of `std` and of `gsim_system`, so no Rust type
//! crosses the boundary. It exports `extern "C"` functions only:
//! `gsim_abi_version() -> u32` (read first; its signature never changes),
//! `gsim_source_hash() -> u64`, `gsim_n_inputs()` and `gsim_n_variants()`,
//! and per evaluation (`rhs`, `full`, `aux`, `kinematic`)
//! `gsim_<name>(variant, x, x_len, out, out_len) -> status` and
//! `gsim_<name>_len(variant) -> length`. The host derives the model's
//! [`gsim_system::ModelInfo`] itself from the same text and refuses a library
//! whose source hash or sizes differ from it. Inside, each evaluation checks
//! the lengths, builds slices, calls the generated `System` method with a
//! thread-local `Scratch`, and catches any panic (status 5; the message goes
//! to stderr), so no panic crosses the boundary. The host panics on a nonzero
//! status, as the other back ends panic on a misuse.
//!
//! # Safety
//!
//! This crate is the one place in the workspace with `unsafe` code (its
//! `[lints]` deny it; the module `ffi` allows it), and the argument is:
//! only libraries this crate built from its own shim and `codegen`'s output
//! are loaded, from an entry whose manifest names the current key and whose
//! library has the recorded size and hash (so a stale, truncated or otherwise
//! damaged entry is rebuilt or skipped, never loaded); the ABI version is read
//! through the one signature that never changes before any other symbol is
//! read; every call passes pointers and lengths of live, distinct slices,
//! which the library checks and does not keep; the library catches its
//! panics; and the function pointers live in the same struct as the
//! [`libloading::Library`] they came from, so they are never called after it
//! is closed. A library that a thread has called stays mapped after its
//! [`DylibSystem`] is dropped, until the process exits: the thread-local
//! scratch has a destructor, and glibc does not unmap a library while such
//! destructors may still run. Hence the cache never writes a file in place:
//! entries are added by renaming folders and replaced by moving the old one
//! aside and deleting it, which is safe for a library some process has
//! mapped (overwriting one in place would crash that process, as for any
//! shared library). What this does not guard against is someone who can
//! write to the cache folder: loading a library runs its code, so the cache
//! must be as trusted as the user's own files (it is under their home by
//! default).

/// A progress line on standard error; a failure there is ignored (nobody is
/// left to tell, and the command's result does not depend on it).
macro_rules! note {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

mod cache;
mod compile;
mod dylib;
mod ffi;
mod hash;
mod shim;

pub use cache::{CacheEntry, cache_dir};
pub use dylib::DylibSystem;
pub use shim::ABI_VERSION;

use cache::{BuildRequest, Rejected};
use gsim_system::System;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Which back end evaluates a model's equations.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Backend {
    /// Compiled into this binary (a bundled model whose text matches).
    Bundled,
    /// Compiled on demand into the cache: the entry's folder.
    Cached(PathBuf),
    /// The tape interpreter: any model, no compilation.
    Interpreted,
}

impl Backend {
    /// The name used in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Backend::Bundled => "compiled (bundled)",
            Backend::Cached(_) => "compiled (cached)",
            Backend::Interpreted => "interpreted",
        }
    }
}

/// What the caller asks for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BackendChoice {
    /// Compiled code when some matches the file's text (bundled or already
    /// cached), else the interpreter. Never compiles.
    #[default]
    Auto,
    /// Always the interpreter.
    Interpreted,
    /// Compiled code: bundled, else cached, else compiled now into the cache.
    Compiled,
}

/// How to open a model.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Back end wanted (default [`BackendChoice::Auto`]).
    pub backend: BackendChoice,
    /// The cache folder (default: see [`cache_dir`]).
    pub cache_dir: Option<PathBuf>,
    /// The Rust compiler (default: `$RUSTC`, else `rustc` on `PATH`, else
    /// `$HOME/.cargo/bin/rustc`).
    pub rustc: Option<PathBuf>,
    /// Print to stderr what is compiled and how long it took.
    pub progress: bool,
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
    /// The cache entry the system was loaded from ([`Backend::Cached`] only).
    pub entry: Option<CacheEntry>,
}

impl std::fmt::Debug for LoadedModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedModel")
            .field("path", &self.path)
            .field("backend", &self.backend)
            .field("source_hash", &self.source_hash)
            .field("entry", &self.entry)
            .finish()
    }
}

/// Why a model could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The model text has errors (render with [`model_dsl::CompileError::render`]).
    #[error("{0}")]
    Model(model_dsl::CompileError),
    /// The equations could not be derived (or emitted as Rust).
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
    /// No cache folder: neither the option nor `$GSIM_CACHE_DIR`,
    /// `$XDG_CACHE_HOME` or `$HOME` is set.
    #[error("no folder to cache compiled models in: set $GSIM_CACHE_DIR (or $HOME)")]
    NoCacheDir,
    /// No working Rust compiler.
    #[error(
        "compiling a model needs the Rust compiler, and none works ({tried}); install Rust (https://rustup.rs) or set $RUSTC, or run the model interpreted"
    )]
    NoRustc {
        /// What was tried, and why each failed.
        tried: String,
    },
    /// `rustc` failed.
    #[error("compiling {what} failed: {message}")]
    Build {
        /// What was being compiled (the model's name, or `gsim_system`).
        what: String,
        /// Why, with the tail of rustc's messages.
        message: String,
    },
    /// A freshly built entry cannot be used (a bug: please report it).
    #[error("compiled model in {dir} cannot be used: {reason}")]
    BadEntry {
        /// The entry's folder.
        dir: PathBuf,
        /// Why.
        reason: String,
    },
    /// Reading or writing the cache failed.
    #[error("{path}: {message}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The error.
        message: String,
    },
}

impl LoadError {
    pub(crate) fn io(path: &Path, e: std::io::Error) -> LoadError {
        LoadError::Io { path: path.to_path_buf(), message: e.to_string() }
    }
}

/// A checked model with its equations derived.
struct Prepared<'a> {
    path: &'a Path,
    compiled: model_dsl::Compiled,
    source_hash: u64,
    equations: codegen::Equations,
}

/// The generated module and its text.
struct Emitted {
    tokens: proc_macro2::TokenStream,
    text: String,
}

impl Prepared<'_> {
    fn new(path: &Path, compiled: model_dsl::Compiled, source_hash: u64) -> Result<Prepared<'_>, LoadError> {
        let equations = codegen::derive(&compiled.model).map_err(|e| derive_error(path, e))?;
        Ok(Prepared { path, compiled, source_hash, equations })
    }

    fn name(&self) -> &str {
        &self.equations.info.name
    }

    fn emit(&self) -> Result<Emitted, LoadError> {
        let tokens = codegen::emit::emit_module(&self.equations, "model", self.source_hash)
            .map_err(|e| LoadError::Derive { path: self.path.display().to_string(), message: e.0 })?;
        let text = tokens.to_string();
        Ok(Emitted { tokens, text })
    }

    fn interpreter(&self) -> Result<Arc<dyn System>, LoadError> {
        let interp = codegen::Interpreter::from_equations(&self.equations).map_err(|e| derive_error(self.path, e))?;
        Ok(Arc::new(interp))
    }

    fn load(&self, entry: &CacheEntry) -> Result<DylibSystem, String> {
        DylibSystem::load(entry, self.equations.info.clone())
    }

    /// The model's cache key: remembered ([`cache::key_memo`]), else
    /// computed from the generated code (0.2 s for golfer6) and remembered.
    /// The flag says whether it was remembered.
    fn key(&self, cache: &Path, rustc: &compile::Rustc) -> Result<(String, bool), LoadError> {
        let memo = cache::key_memo(cache, self.source_hash, rustc);
        if let Some(key) = memo.as_deref().and_then(cache::read_key_memo) {
            return Ok((key, true));
        }
        let key = cache::model_key(&self.emit()?.text, rustc);
        if let Some(memo) = &memo {
            cache::write_key_memo(memo, &key);
        }
        Ok((key, false))
    }

    /// A usable cached entry for the current key, without compiling; `None`
    /// when there is none (or no cache, or no compiler to compute the key).
    fn find_cached(&self, options: &LoadOptions) -> Option<(CacheEntry, DylibSystem)> {
        let cache = cache_dir(options)?;
        if !cache::any_entry_for(&cache, self.source_hash) {
            if options.progress && cache::compiled_from_other_text(&cache, self.path, self.source_hash) {
                note!(
                    "note: {} has changed since it was compiled: running it interpreted (`gsim compile {}` compiles the new text)",
                    self.path.display(),
                    self.path.display()
                );
            }
            return None;
        }
        let rustc = compile::find_rustc(options.rustc.as_deref(), &cache).ok()?;
        let attempt = |key: &str| {
            let dir = cache::entry_dir(&cache, self.path, self.source_hash, key);
            let found = cache::read_entry(&dir, key, self.source_hash).and_then(|e| self.load(&e).map(|s| (e, s)));
            (dir, found)
        };
        let (remembered, from_memo) = self.key(&cache, &rustc).ok()?;
        let (mut dir, mut found) = attempt(&remembered);
        if found.is_err() && from_memo {
            // A remembered key without a usable entry: the code decides.
            let key = cache::model_key(&self.emit().ok()?.text, &rustc);
            if key != remembered {
                if let Some(memo) = cache::key_memo(&cache, self.source_hash, &rustc) {
                    cache::write_key_memo(&memo, &key);
                }
                (dir, found) = attempt(&key);
            }
        }
        match found {
            Ok(found) => Some(found),
            Err(why) => {
                if options.progress && dir.exists() {
                    note!("not using the compiled {} in {}: {why}", self.name(), dir.display());
                }
                None
            }
        }
    }

    /// The cached entry for the current key, built now if there is none or
    /// it is unusable.
    fn ensure_cached(&self, options: &LoadOptions) -> Result<(CacheEntry, DylibSystem), LoadError> {
        let cache = cache_dir(options).ok_or(LoadError::NoCacheDir)?;
        std::fs::create_dir_all(&cache).map_err(|e| LoadError::io(&cache, e))?;
        let rustc = compile::find_rustc(options.rustc.as_deref(), &cache)?;
        let (remembered, _) = self.key(&cache, &rustc)?;
        let dir = cache::entry_dir(&cache, self.path, self.source_hash, &remembered);
        if let Ok(entry) = cache::read_entry(&dir, &remembered, self.source_hash)
            && let Ok(system) = self.load(&entry)
        {
            return Ok((entry, system));
        }
        // Building: the key from the code itself, whatever the memo said.
        let emitted = self.emit()?;
        let key = cache::model_key(&emitted.text, &rustc);
        if let Some(memo) = cache::key_memo(&cache, self.source_hash, &rustc) {
            cache::write_key_memo(&memo, &key);
        }
        let dir = cache::entry_dir(&cache, self.path, self.source_hash, &key);
        let replacing = match cache::read_entry(&dir, &key, self.source_hash) {
            Ok(entry) => match self.load(&entry) {
                Ok(system) => return Ok((entry, system)),
                Err(reason) => Some(Rejected { reason, library: Some(entry.library) }),
            },
            Err(reason) if dir.exists() => Some(Rejected { reason, library: None }),
            Err(_) => None,
        };
        let request = BuildRequest {
            model: self.path,
            name: self.name(),
            source_hash: self.source_hash,
            generated: &emitted.text,
            formatted: codegen::emit::format(&emitted.tokens).ok(),
            key: &key,
            replacing,
        };
        let entry = cache::build_entry(&cache, &rustc, &request, options.progress)?;
        let system = self.load(&entry).map_err(|reason| LoadError::BadEntry { dir: entry.dir.clone(), reason })?;
        Ok((entry, system))
    }
}

fn derive_error(path: &Path, e: codegen::DeriveError) -> LoadError {
    LoadError::Derive { path: path.display().to_string(), message: e.to_string() }
}

/// Checks `path` and hashes its texts.
fn check(path: &Path) -> Result<(model_dsl::Compiled, u64), LoadError> {
    let compiled = model_dsl::compile_path(path).map_err(LoadError::Model)?;
    let texts: Vec<&str> = compiled.sources.files().map(|(_, f)| f.text.as_str()).collect();
    let source_hash = codegen::emit::source_hash(&texts);
    Ok((compiled, source_hash))
}

/// Opens the model file `path` with the back end `options` ask for (see the
/// table in the crate docs).
pub fn open(path: &Path, options: &LoadOptions) -> Result<LoadedModel, LoadError> {
    let (compiled, source_hash) = check(path)?;
    let done = |compiled, system, backend, entry| LoadedModel {
        path: Some(path.to_path_buf()),
        compiled: Some(compiled),
        system,
        backend,
        source_hash,
        entry,
    };
    if options.backend != BackendChoice::Interpreted
        && let Some(b) = models::bundled().iter().find(|b| b.hash == source_hash)
    {
        return Ok(done(compiled, Arc::new(Static(b.system)), Backend::Bundled, None));
    }
    let p = Prepared::new(path, compiled, source_hash)?;
    let cached = match options.backend {
        BackendChoice::Interpreted => None,
        BackendChoice::Auto => p.find_cached(options),
        BackendChoice::Compiled => Some(p.ensure_cached(options)?),
    };
    match cached {
        Some((entry, system)) => {
            let backend = Backend::Cached(entry.dir.clone());
            Ok(done(p.compiled, Arc::new(system), backend, Some(entry)))
        }
        None => {
            let system = p.interpreter()?;
            Ok(done(p.compiled, system, Backend::Interpreted, None))
        }
    }
}

/// Compiles the model file `path` into the cache, or finds it there; the
/// entry's library has been loaded and checked against the model. This does
/// not look at the bundled models: it is what `gsim compile FILE.gmodel` runs.
pub fn compile_cached(path: &Path, options: &LoadOptions) -> Result<CacheEntry, LoadError> {
    let (compiled, source_hash) = check(path)?;
    let p = Prepared::new(path, compiled, source_hash)?;
    p.ensure_cached(options).map(|(entry, _)| entry)
}

/// Opens the bundled model compiled from `name` (its path relative to
/// `models/`, e.g. `golfer6.gmodel`), without reading any file.
pub fn open_bundled(name: &str) -> Result<LoadedModel, LoadError> {
    let b = models::bundled().iter().find(|b| b.file == name).ok_or_else(|| LoadError::UnknownBundled {
        name: name.to_string(),
        bundled: models::bundled().iter().map(|b| b.file).collect::<Vec<_>>().join(", "),
    })?;
    Ok(LoadedModel {
        path: None,
        compiled: None,
        system: Arc::new(Static(b.system)),
        backend: Backend::Bundled,
        source_hash: b.hash,
        entry: None,
    })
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
    fn constraints(&self, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        self.0.constraints(x, scratch, out);
    }
    fn energy(&self, x: &[f64], scratch: &mut gsim_system::Scratch, out: &mut [f64]) {
        self.0.energy(x, scratch, out);
    }
    fn backend(&self) -> &'static str {
        self.0.backend()
    }
}
